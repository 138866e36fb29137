"""Partial ZoomOut on SHREC'16 cuts: accuracy of knn / regularized ZoomOut, speed vs pyFM.

Usage::

    SPFC_DATA=/work/shared/data OMP_NUM_THREADS=1 python benchmarks/bench_zoomout.py \
        [--parts dog_shape_3 david_shape_2 ...] [--no-pyfm] [--k-full-eigs 200]

For every part (matched against its class's null shape, both normalised together so that
area(null) = 1):

* ``gt-C``: the ground-truth point map projected to a small ``C_{Y→X}`` of size
  10 x ceil(10·k/r), then refined (init_C);
* ``noisy``: the ground-truth map with 30 % of the part vertices sent to random full vertices
  (init_p2p).

Each start is refined by knn ZoomOut and regularized ZoomOut (SPFC defaults, sampled
intermediate steps), by knn ZoomOut at full resolution every step, and — on identical inputs
and the identical (k_part, k_full) schedule — by pyFM's ``zoomout_iteration`` (bench-only
dependency ``pyfmaps``). Errors are heat-method geodesic distances on the null shape divided by
sqrt(area) (= 1), reported ×100 as mean and fraction below 0.05. Research data: nothing derived
is written into the repository.
"""

from __future__ import annotations

import argparse
import gzip
import logging
import os
import time
from pathlib import Path

import numpy as np

from spfc_core import load_mesh, normalize_together
from spfc_core.zoomout import ZoomOutConfig, estimate_rank, fit_C, zoomout

log = logging.getLogger("bench_zoomout")
K = 90


def gt_vertices(path: Path, null_faces: np.ndarray) -> np.ndarray:
    """(n_part,) int64 null vertex of every part vertex (face corner of largest weight)."""
    with gzip.open(path, "rt") as fh:
        g = np.loadtxt(fh)
    tri = g[:, 0].astype(np.int64) - 1
    corner = np.argmax(g[:, 1:4], axis=1)
    return null_faces[tri, corner].astype(np.int64)


def geodesic_errors(null, gt: np.ndarray, maps: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Heat-method distance d(map(i), gt(i)) / sqrt(area) for several maps in one pass."""
    import potpourri3d as pp3d

    solver = pp3d.MeshHeatMethodDistanceSolver(np.asarray(null.vertices), np.asarray(null.faces))
    out = {name: np.zeros(len(gt)) for name in maps}
    order = np.argsort(gt, kind="stable")
    uniq, start = np.unique(gt[order], return_index=True)
    bounds = np.r_[start, len(order)]
    for j, g in enumerate(uniq):
        rows = order[bounds[j] : bounds[j + 1]]
        d = solver.compute_distance(int(g))
        for name, m in maps.items():
            out[name][rows] = d[m[rows]]
    s = np.sqrt(null.area)
    return {name: e / s for name, e in out.items()}


def pyfm_zoomout(C0, sizes, ev_part, mass_part, ev_full):
    """pyFM ZoomOut on the same schedule: FM_12 = C (k_part x k_full), mesh 1 = full."""
    import scipy.sparse as sp
    from pyFM.refine.zoomout import zoomout_iteration
    from pyFM.spectral import FM_to_p2p

    A2 = sp.diags(mass_part)
    FM = C0
    for (kp, kf), (kp2, kf2) in zip(sizes[:-1], sizes[1:], strict=True):
        FM = zoomout_iteration(FM, ev_full, ev_part, step=(kf2 - kf, kp2 - kp), A2=A2)
    return FM_to_p2p(FM, ev_full, ev_part)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--parts",
        nargs="+",
        default=["dog_shape_3", "david_shape_2", "horse_shape_5", "michael_shape_4"],
    )
    ap.add_argument("--k-full-eigs", type=int, default=200)
    ap.add_argument("--no-pyfm", action="store_true")
    ap.add_argument("--variants", nargs="+", default=["knn", "regularized", "knn-fullres"])
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    root = Path(os.environ.get("SPFC_DATA", "/work/shared/data")) / "shrec16_partial_train"
    rng = np.random.default_rng(0)
    rows = []
    for part_name in args.parts:
        cls = part_name.split("_")[0]
        null_raw = load_mesh(root / "null" / f"{cls}.off.gz")
        part_raw = load_mesh(root / "cuts" / f"cuts_{part_name}.off.gz")
        gt = gt_vertices(root / "cuts" / f"cuts_{part_name}.baryc_gt.gz", null_raw.faces)
        null, (part,), _ = normalize_together(null_raw, [part_raw])
        t = time.perf_counter()
        lp, ep = part.eigenpairs(K)
        lf, ef = null.eigenpairs(args.k_full_eigs)
        t_eig = time.perf_counter() - t
        r = estimate_rank(lp, lf[:K])
        mp, mf = part.mass, null.mass
        kf0 = min(ef.shape[1], int(np.ceil(10 * K / r)))
        C_gt = fit_C(ep[:, :10], mp, ef[:, :kf0], gt)
        noisy = gt.copy()
        bad = rng.random(len(gt)) < 0.3
        noisy[bad] = rng.integers(0, null.n_vertices, int(bad.sum()))
        log.info(
            "%s: n_part %d, n_full %d, r %d, start C %dx%d, eigs %.1fs",
            part_name,
            part.n_vertices,
            null.n_vertices,
            r,
            10,
            kf0,
            t_eig,
        )
        maps: dict[str, np.ndarray] = {}
        times: dict[str, float] = {}
        cpu: dict[str, float] = {}
        starts = {"gt-C": {"init_C": C_gt}, "noisy": {"init_p2p": noisy}}
        # start maps themselves
        from spfc_core.knn import nearest_neighbors

        maps["gt-C|start"] = nearest_neighbors(ep[:, :10], ef[:, :kf0] @ C_gt.T)
        maps["noisy|start"] = noisy
        for sname, init in starts.items():
            for var in args.variants:
                cfg = ZoomOutConfig(method="regularized" if var == "regularized" else "knn")
                if var == "knn-fullres":
                    cfg.n_samples_part = cfg.n_samples_full = None
                t, c = time.perf_counter(), time.process_time()
                res = zoomout(ep, mp, ef, mf, r=r, k=K, config=cfg, evals_part=lp, **init)
                times[f"{sname}|{var}"] = time.perf_counter() - t
                cpu[f"{sname}|{var}"] = time.process_time() - c
                maps[f"{sname}|{var}"] = res.p2p
                sizes = res.history
            if not args.no_pyfm:
                C0 = C_gt if sname == "gt-C" else fit_C(ep[:, :10], mp, ef[:, :kf0], noisy)
                # pyFM's schedule: from C0's size along SPFC's sizes
                sz = [C0.shape] + [s for s in sizes if s[0] > C0.shape[0]]
                t, c = time.perf_counter(), time.process_time()
                maps[f"{sname}|pyFM"] = pyfm_zoomout(C0, sz, ep, mp, ef)
                times[f"{sname}|pyFM"] = time.perf_counter() - t
                cpu[f"{sname}|pyFM"] = time.process_time() - c
        errs = geodesic_errors(null, gt, maps)
        for name, e in errs.items():
            rows.append(
                (
                    part_name,
                    name,
                    100 * e.mean(),
                    float((e < 0.05).mean()),
                    times.get(name, float("nan")),
                    cpu.get(name, float("nan")),
                )
            )
            log.info(
                "  %-22s mean %6.2f  <0.05 %.3f  wall %.2fs  cpu %.2fs",
                name,
                100 * e.mean(),
                (e < 0.05).mean(),
                times.get(name, float("nan")),
                cpu.get(name, float("nan")),
            )
        log.info("  schedule %s ... %s (%d steps)", sizes[:2], sizes[-1], len(sizes))
    print("part,variant,mean_x100,frac_lt_0.05,wall_s,cpu_s")  # noqa: T201 - benchmark output
    for r_ in rows:
        print(f"{r_[0]},{r_[1]},{r_[2]:.2f},{r_[3]:.3f},{r_[4]:.2f},{r_[5]:.2f}")  # noqa: T201
    names = sorted({r_[1] for r_ in rows})
    for n in names:
        sel = [r_ for r_ in rows if r_[1] == n]
        print(
            f"MEAN,{n},{np.mean([s[2] for s in sel]):.2f},{np.mean([s[3] for s in sel]):.3f},"
            f"{np.mean([s[4] for s in sel]):.2f},{np.mean([s[5] for s in sel]):.2f}"
        )  # noqa: T201


if __name__ == "__main__":
    main()
