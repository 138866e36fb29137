"""Eigen-decomposition speed: k Neumann eigenpairs on SHREC'16 null shapes.

Compares ``Shape.eigenpairs`` (unit-area standard form, COLAMD shift-invert) with a plain
``scipy.sparse.linalg.eigsh(L, k, M, sigma=-0.01)`` generalized solve in the file's units (the
pyFM recipe), side by side in the same run.

Usage::

    python benchmarks/bench_eigen.py [--root $SPFC_DATA] [--k 90] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from spfc_core import MeshWarning, Shape, load_mesh


def _time_ours(shape: Shape, k: int) -> tuple[float, np.ndarray]:
    fresh = Shape(shape.vertices, shape.faces, shape.name)
    _ = fresh.stiffness, fresh.mass  # operators are not part of the eigen timing
    t0 = time.perf_counter()
    evals, _ = fresh.eigenpairs(k)
    return time.perf_counter() - t0, evals


def _time_plain(shape: Shape, k: int) -> tuple[float, np.ndarray]:
    L, M = shape.stiffness, sp.diags(shape.mass)
    t0 = time.perf_counter()
    evals, _ = sla.eigsh(L, k=k, M=M, sigma=-0.01, which="LM")
    return time.perf_counter() - t0, np.sort(evals)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", default=os.environ.get("SPFC_DATA"))
    ap.add_argument("--k", type=int, default=90)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--classes", nargs="*", default=None)
    args = ap.parse_args()
    if not args.root:
        raise SystemExit("set SPFC_DATA or pass --root")
    null_dir = Path(args.root) / "shrec16_partial_train" / "null"
    files = sorted(null_dir.glob("*.off.gz"))
    if args.classes:
        files = [f for f in files if f.name.split(".")[0] in args.classes]
    print(
        f"# machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"k = {args.k}, median of {args.repeats}"
    )
    print(
        f"{'shape':10s} {'n':>6s} {'ours [s]':>9s} {'plain eigsh [s]':>16s} {'ratio':>6s} "
        f"{'max rel. diff':>13s}"
    )
    ours_all = []
    for f in files:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MeshWarning)
            shape = load_mesh(f)
        t_ours, t_plain = [], []
        for _ in range(args.repeats):
            t, e1 = _time_ours(shape, args.k)
            t_ours.append(t)
            t, e2 = _time_plain(shape, args.k)
            t_plain.append(t)
        rel = np.max(np.abs(e1[1:] - e2[1:]) / e2[1:])
        a, b = float(np.median(t_ours)), float(np.median(t_plain))
        ours_all.append(a)
        print(f"{shape.name:10s} {shape.n_vertices:6d} {a:9.2f} {b:16.2f} {b / a:6.1f} {rel:13.1e}")
    print(f"# ours: max {max(ours_all):.2f} s, mean {np.mean(ours_all):.2f} s")


if __name__ == "__main__":
    main()
