"""Benchmark SHOT / WKS / HKS: run time on a 10k-vertex SHREC'16 null shape and discriminativeness.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_descriptors.py /work/shared/data \
        --full dog --cuts 3,15 --fraction 0.05

Discriminativeness: for each part vertex with a ground truth, the rank of its true match among
all full-shape vertices by descriptor distance (0 = nearest). Reported as the median rank and
the fraction of part vertices whose true match is in the top 1 % of the full shape (random
descriptors: median n/2, 1 %). SHOT uses one absolute radius ``fraction * sqrt(area(full))``;
WKS / HKS use the full shape's energies / times on both shapes, after ``normalize_together``.
The data are research-only: nothing derived from them is written anywhere.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from spfc_core import Shape, load_mesh, normalize_together
from spfc_core import descriptors as D


def timed(fn, repeats: int):
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def gt_vertices(full, part, baryc_path: Path) -> np.ndarray:
    b = np.loadtxt(baryc_path, ndmin=2)
    rows = part.vertex_ids  # gt rows are file vertices
    return full.faces[b[rows, 0].astype(np.int64) - 1, np.argmax(b[rows, 1:], axis=1)]


def summary(ranks: np.ndarray, n_full: int) -> str:
    return (
        f"median rank {np.median(ranks):7.1f} ({np.median(ranks) / n_full:6.2%})  "
        f"top-1% {np.mean(ranks < n_full / 100):6.1%}  top-1 {np.mean(ranks == 0):6.1%}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "data",
        nargs="?",
        default=os.environ.get("SPFC_DATA"),
        help="folder containing shrec16_partial_train/ (default $SPFC_DATA)",
    )
    ap.add_argument("--full", default="dog")
    ap.add_argument("--cuts", default="3,15", help="cuts_<full>_shape_<k> indices")
    ap.add_argument("--fraction", type=float, default=0.05, help="SHOT R / sqrt(area(full))")
    ap.add_argument("--k", type=int, default=100, help="eigenpairs for WKS / HKS")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    if not args.data:
        ap.error("give the data folder or set SPFC_DATA")
    root = Path(args.data) / "shrec16_partial_train"

    # numba compile / cache load outside the timings
    t0 = time.perf_counter()
    import trimesh

    ico = trimesh.creation.icosphere(1)
    D.shot(Shape.from_arrays(ico.vertices, ico.faces), 0.5)
    print(f"numba warm-up (compile or cache load): {time.perf_counter() - t0:.2f} s")

    full = load_mesh(root / "null" / f"{args.full}.off.gz")
    radius = D.shot_radius(full, args.fraction)
    diam = D.geodesic_diameter(full)
    print(
        f"{args.full}: {full.n_vertices} vertices, R = {radius:.4g} "
        f"({args.fraction} sqrt(area)); approx geodesic diameter {diam:.4g} "
        f"-> paper's 9 % = {0.09 * diam:.4g} = {0.09 * diam / np.sqrt(full.area):.3f} sqrt(area)"
    )
    t, (indptr, _) = timed(lambda: D.radius_neighbors(full.vertices, radius), args.repeats)
    print(f"  neighbour search: {t:.3f} s, mean {np.diff(indptr).mean():.1f} neighbours")
    full_shot = {}
    for variant in ("official", "pfm"):
        t, full_shot[variant] = timed(
            lambda v=variant: D.shot(full, radius, variant=v), args.repeats
        )
        print(f"  SHOT {variant:8s}: {t:.3f} s (best of {args.repeats})")
    fn, _, _ = normalize_together(full, [])
    t, (evf, vecf) = timed(lambda: fn.eigenpairs(args.k), 1)
    print(f"  eigenpairs k={args.k}: {t:.2f} s")
    energies, sigma = D.wks_energies(evf, 100)
    times = D.hks_times(evf, 16)
    t, wf = timed(lambda: D.wks(evf, vecf, energies=energies, sigma=sigma), args.repeats)
    print(f"  WKS (100 energies): {t:.3f} s")
    hf = D.hks(evf, vecf, times=times)

    for k in [int(c) for c in args.cuts.split(",") if c]:
        name = f"cuts_{args.full}_shape_{k}"
        part = load_mesh(root / "cuts" / f"{name}.off.gz")
        gt = gt_vertices(full, part, root / "cuts" / f"{name}.baryc_gt.gz")
        n = full.n_vertices
        print(f"{name}: {part.n_vertices} vertices")
        for variant in ("official", "pfm"):
            ranks = D.gt_match_ranks(D.shot(part, radius, variant=variant), full_shot[variant], gt)
            print(f"  SHOT {variant:8s} {summary(ranks, n)}")
        _, (pn,), _ = normalize_together(full, [part])
        evp, vecp = pn.eigenpairs(args.k)
        ranks = D.gt_match_ranks(D.wks(evp, vecp, energies=energies, sigma=sigma), wf, gt)
        print(f"  WKS           {summary(ranks, n)}")
        ranks = D.gt_match_ranks(D.hks(evp, vecp, times=times), hf, gt)
        print(f"  HKS           {summary(ranks, n)}")


if __name__ == "__main__":
    main()
