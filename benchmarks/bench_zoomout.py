"""Partial ZoomOut on SHREC'16 cuts: accuracy and speed of SPFC's refinement vs pyFM and ICP.

Usage::

    SPFC_DATA=/work/shared/data OMP_NUM_THREADS=1 python benchmarks/bench_zoomout.py \
        [--parts dog_shape_3 david_shape_2 ...] [--all-parts] \
        [--starts gt lowrank noisy] [--variants knn reg knn-fullres pyfm icp ...] \
        [--k-full-eigs 90] [--mask] [--cache /tmp/spfc_bench_eigs]

For every part (matched against its class's null shape, both normalised together so that
area(null) = 1) the first 90 eigenpairs of both shapes are computed (as the pipeline does; cached
outside the repository under ``--cache``), ``r`` is estimated, and start point maps are built:

* ``gt``: the ground-truth map projected to a 10 x ceil(10·k/r) ``C_{Y→X}`` and recovered by NN
  (what ``init_C`` would give);
* ``lowrank``: the ground-truth ``C`` at 20 x ceil(20·k/r) with Gaussian noise of
  ``--noise`` x the RMS of its diagonal band added, then recovered (a smoothly distorted map, like
  a solver's);
* ``noisy``: the ground-truth map with 30 % of the part vertices sent to random full vertices;
* ``sym``: the ``_sym`` ground truth projected like ``gt`` (errors measured against ``_sym``).

Every start is refined by each variant (see ``VARIANTS``), by ICP
(:func:`spfc_core.refine.icp_refine`, Q from the start map by orthogonal Procrustes) and by pyFM's
ZoomOut (the loop body of ``pyFM.refine.zoomout.zoomout_refine``, i.e. ``zoomout_iteration``,
run on the identical (k_part, k_full) schedule, full resolution, from the identical start map;
bench-only dependency ``pyfmaps``) — all in this process with the same thread settings. Errors
are heat-method geodesic distances on the null shape divided by sqrt(area) (= 1), reported ×100
as mean and fraction below 0.05. Research data: nothing derived is written into the repository.
"""

from __future__ import annotations

import argparse
import dataclasses
import gzip
import logging
import os
import time
from pathlib import Path

import numpy as np

from spfc_core import load_mesh, normalize_together
from spfc_core.knn import nearest_neighbors
from spfc_core.zoomout import ZoomOutConfig, estimate_rank, fit_C, schedule, zoomout

log = logging.getLogger("bench_zoomout")
K = 90

#: Named ZoomOutConfig overrides (on top of the library defaults).
VARIANTS: dict[str, dict] = {
    "knn": {"method": "knn"},
    "reg": {"method": "regularized"},
    "knn-fullres": {"method": "knn", "n_samples_part": None, "n_samples_full": None},
    "reg-fullres": {"method": "regularized", "n_samples_part": None, "n_samples_full": None},
    "knn-old": {
        "method": "knn",
        "n_final_full": 1,
        "sampling": "random",
        "n_extra_final": 0,
        "full_every": 10,
        "backend": "faiss",
    },
    "reg-old": {
        "method": "regularized",
        "n_final_full": 1,
        "sampling": "random",
        "n_extra_final": 0,
        "rpmr_every": 2,
        "rpmr_steps": None,
        "full_every": 10,
        "backend": "faiss",
    },
    "reg-all": {"method": "regularized", "rpmr_every": 2, "rpmr_steps": None},
    "reg-first": {"method": "regularized", "rpmr_every": 1, "rpmr_steps": 3},
    "reg-last": {"method": "regularized", "rpmr_every": 1, "rpmr_steps": -1},
    "knn-ff0": {"method": "knn", "n_final_full": 1, "n_extra_final": 0},
    "knn-ff3": {"method": "knn", "n_final_full": 3, "n_extra_final": 0},
    "knn-ff1x1": {"method": "knn", "n_final_full": 1, "n_extra_final": 1},
    "knn-ff3x2": {"method": "knn", "n_final_full": 3, "n_extra_final": 2},
    "knn-fe10": {"method": "knn", "full_every": 10},
    "knn-x2": {"method": "knn", "n_final_full": 1, "n_extra_final": 2},
    "knn-rand": {"method": "knn", "sampling": "random"},
    "knn-big": {"method": "knn", "n_samples_part": 3000, "n_samples_full": 6000},
    "knn-kend+5": {"method": "knn", "k_end_offset": 5},
    "knn-kend+10": {"method": "knn", "k_end_offset": 10},
    "knn-kend-5": {"method": "knn", "k_end_offset": -5},
}


def gt_vertices(path: Path, null_faces: np.ndarray) -> np.ndarray:
    """(n_part,) int64 null vertex of every part vertex (face corner of largest weight)."""
    with gzip.open(path, "rt") as fh:
        g = np.loadtxt(fh)
    tri = g[:, 0].astype(np.int64) - 1
    corner = np.argmax(g[:, 1:4], axis=1)
    return null_faces[tri, corner].astype(np.int64)


def geodesic_errors(null, gts: dict[str, np.ndarray], maps: dict[str, tuple[str, np.ndarray]]):
    """Heat-method distance d(map(i), gt(i)) / sqrt(area); maps name -> (gt name, map)."""
    import potpourri3d as pp3d

    solver = pp3d.MeshHeatMethodDistanceSolver(np.asarray(null.vertices), np.asarray(null.faces))
    out = {name: np.zeros(len(m)) for name, (_, m) in maps.items()}
    for gname, gt in gts.items():
        sel = {n: m for n, (g, m) in maps.items() if g == gname}
        if not sel:
            continue
        order = np.argsort(gt, kind="stable")
        uniq, start = np.unique(gt[order], return_index=True)
        bounds = np.r_[start, len(order)]
        for j, g in enumerate(uniq):
            rows = order[bounds[j] : bounds[j + 1]]
            d = solver.compute_distance(int(g))
            for name, m in sel.items():
                out[name][rows] = d[m[rows]]
    s = np.sqrt(null.area)
    return {name: e / s for name, e in out.items()}


def pyfm_zoomout(p2p0, sizes, ev_part, mass_part, ev_full):
    """pyFM ZoomOut (``zoomout_iteration`` = ``zoomout_refine``'s loop body) on SPFC's schedule.

    Mesh 1 = full, mesh 2 = part: ``FM_12`` is SPFC's ``C_{Y→X}``; pyFM's p2p_21 is the map
    part → full. Starts from the identical point map (projected at the first size).
    """
    import scipy.sparse as sp
    from pyFM.refine.zoomout import zoomout_iteration
    from pyFM.spectral import FM_to_p2p

    kp, kf = sizes[0]
    FM = ev_part[:, :kp].T @ (mass_part[:, None] * ev_full[p2p0, :kf])
    A2 = sp.diags(mass_part)
    for (kp, kf), (kp2, kf2) in zip(sizes[:-1], sizes[1:], strict=True):
        FM = zoomout_iteration(FM, ev_full, ev_part, step=(kf2 - kf, kp2 - kp), A2=A2)
    return FM_to_p2p(FM, ev_full, ev_part)


def icp_start(ev_part, ev_full, p2p, r, k):
    """ICP (spfc_core.refine.icp_refine) from a point map: Q by orthogonal Procrustes."""
    from spfc_core.progress import Reporter
    from spfc_core.refine import icp_refine

    u, _, vt = np.linalg.svd(ev_part[:, :r].T @ ev_full[p2p, :k], full_matrices=False)
    Q = (u @ vt).T  # (k, r)
    return icp_refine(ev_part, ev_full, Q, 20, None, Reporter())


def eigs(shape, k, cache: Path | None, key: str):
    if cache is not None:
        f = cache / f"{key}_{k}.npz"
        if f.exists():
            z = np.load(f)
            return z["l"], z["e"]
    lam, ev = shape.eigenpairs(k)
    if cache is not None:
        cache.mkdir(parents=True, exist_ok=True)
        np.savez(cache / f"{key}_{k}.npz", l=lam, e=ev)
    return lam, ev


def make_cfg(name: str, base: dict) -> ZoomOutConfig:
    over = dict(VARIANTS[name])
    over.update(base)
    off = over.pop("k_end_offset", None)
    cfg = dataclasses.replace(ZoomOutConfig(), **over)
    return cfg, off


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--parts",
        nargs="+",
        default=["dog_shape_3", "david_shape_2", "horse_shape_5", "michael_shape_4"],
    )
    ap.add_argument("--all-parts", action="store_true", help="every cut of the training set")
    ap.add_argument("--k-full-eigs", type=int, default=K)
    ap.add_argument("--starts", nargs="+", default=["gt", "lowrank", "noisy"])
    ap.add_argument("--variants", nargs="+", default=["knn", "reg", "knn-fullres", "icp", "pyfm"])
    ap.add_argument("--noise", type=float, default=2.0)
    ap.add_argument("--mask", action="store_true", help="also run knn/reg with the gt region mask")
    ap.add_argument(
        "--cache", type=Path, default=Path(os.environ.get("TMPDIR", "/tmp")) / "spfc_bench_eigs"
    )
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    root = Path(os.environ.get("SPFC_DATA", "/work/shared/data")) / "shrec16_partial_train"
    parts = args.parts
    if args.all_parts:
        parts = sorted(
            p.name[len("cuts_") : -len(".off.gz")] for p in (root / "cuts").glob("cuts_*.off.gz")
        )
    rows = []
    for part_name in parts:
        rng = np.random.default_rng(0)
        cls = part_name.split("_")[0]
        null_raw = load_mesh(root / "null" / f"{cls}.off.gz")
        part_raw = load_mesh(root / "cuts" / f"cuts_{part_name}.off.gz")
        gt = gt_vertices(root / "cuts" / f"cuts_{part_name}.baryc_gt.gz", null_raw.faces)
        gts = {"gt": gt}
        sym_path = root / "cuts" / f"cuts_{part_name}.baryc_gt_sym.gz"
        if sym_path.exists():
            gts["sym"] = gt_vertices(sym_path, null_raw.faces)
        null, (part,), _ = normalize_together(null_raw, [part_raw])
        lp, ep = eigs(part, K, args.cache, part_name)
        lf, ef = eigs(null, args.k_full_eigs, args.cache, f"null_{cls}")
        r = estimate_rank(lp, lf[:K])
        mp, mf = part.mass, null.mass
        kf0 = min(ef.shape[1], int(np.ceil(10 * K / r)))
        starts: dict[str, tuple[str, np.ndarray]] = {}
        for s in args.starts:
            if s == "gt" or (s == "sym" and "sym" in gts):
                g = gts[s]
                C0 = fit_C(ep[:, :10], mp, ef[:, :kf0], g)
                starts[s] = (s, nearest_neighbors(ep[:, :10], ef[:, :kf0] @ C0.T))
            elif s == "lowrank":
                kp1, kf1 = 20, min(ef.shape[1], int(np.ceil(20 * K / r)))
                C1 = fit_C(ep[:, :kp1], mp, ef[:, :kf1], gt)
                band = np.sqrt(np.mean(np.max(np.abs(C1), axis=1) ** 2))
                C1 = C1 + args.noise * band / np.sqrt(kf1) * rng.standard_normal(C1.shape)
                starts[s] = ("gt", nearest_neighbors(ep[:, :kp1], ef[:, :kf1] @ C1.T))
            elif s == "noisy":
                m = gt.copy()
                bad = rng.random(len(gt)) < 0.3
                m[bad] = rng.integers(0, null.n_vertices, int(bad.sum()))
                starts[s] = ("gt", m)
        mask = null.grow(np.isin(np.arange(null.n_vertices), gt), 3)
        log.info(
            "%s: n_part %d, n_full %d, r %d, start size 10x%d",
            part_name,
            part.n_vertices,
            null.n_vertices,
            r,
            kf0,
        )
        maps: dict[str, tuple[str, np.ndarray]] = {}
        times: dict[str, tuple[float, float]] = {}
        for sname, (gname, p0) in starts.items():
            maps[f"{sname}|start"] = (gname, p0)
            runs = [(v, None) for v in args.variants if v not in ("icp", "pyfm")]
            if args.mask:
                runs += [(v, mask) for v in ("knn", "reg") if sname != "sym"]
            for var, tm in runs:
                cfg, off = make_cfg(var, {})
                if off is not None:
                    cfg.k_end = max(cfg.k0, int(round(r)) + off)
                t, c = time.perf_counter(), time.process_time()
                res = zoomout(
                    ep, mp, ef, mf, init_p2p=p0, r=r, k=K, config=cfg, evals_part=lp, target_mask=tm
                )
                name = f"{sname}|{var}" + ("+mask" if tm is not None else "")
                times[name] = (time.perf_counter() - t, time.process_time() - c)
                maps[name] = (gname, res.p2p)
            if "pyfm" in args.variants:
                # SPFC's default schedule (k_end = r), without the extra final iterations.
                sizes = schedule(10, int(round(r)), 1, r, K, ef.shape[1])
                t, c = time.perf_counter(), time.process_time()
                maps[f"{sname}|pyfm"] = (gname, pyfm_zoomout(p0, sizes, ep, mp, ef))
                times[f"{sname}|pyfm"] = (time.perf_counter() - t, time.process_time() - c)
            if "icp" in args.variants:
                t, c = time.perf_counter(), time.process_time()
                maps[f"{sname}|icp"] = (gname, icp_start(ep, ef, p0, int(round(r)), K))
                times[f"{sname}|icp"] = (time.perf_counter() - t, time.process_time() - c)
        errs = geodesic_errors(null, gts, maps)
        for name, e in errs.items():
            w, c = times.get(name, (float("nan"), float("nan")))
            s, v = name.split("|")
            rows.append((part_name, s, v, 100 * e.mean(), float((e < 0.05).mean()), w, c))
            log.info(
                "  %-26s mean %6.2f  <0.05 %.3f  wall %.2fs  cpu %.2fs",
                name,
                100 * e.mean(),
                (e < 0.05).mean(),
                w,
                c,
            )
    print("part,start,variant,mean_x100,frac_lt_0.05,wall_s,cpu_s")  # noqa: T201
    for r_ in rows:
        print(f"{r_[0]},{r_[1]},{r_[2]},{r_[3]:.2f},{r_[4]:.3f},{r_[5]:.2f},{r_[6]:.2f}")  # noqa: T201
    keys = sorted({(r_[1], r_[2]) for r_ in rows})
    print("MEAN over parts: start,variant,mean_x100,frac_lt_0.05,wall_s,cpu_s,n")  # noqa: T201
    for s, v in keys:
        sel = [r_ for r_ in rows if r_[1] == s and r_[2] == v]
        print(  # noqa: T201
            f"MEAN,{s},{v},{np.mean([x[3] for x in sel]):.2f},{np.mean([x[4] for x in sel]):.3f},"
            f"{np.mean([x[5] for x in sel]):.2f},{np.mean([x[6] for x in sel]):.2f},{len(sel)}"
        )


if __name__ == "__main__":
    main()
