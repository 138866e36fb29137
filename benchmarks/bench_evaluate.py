"""Time GeodesicEvaluator.errors for one SHREC'16 cuts partial against its null shape.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_evaluate.py [DATA] [--name cuts_cat_shape_1]

``DATA`` is the folder containing ``shrec16_partial_train/`` (default: ``$SPFC_DATA``). The
data is read in place and nothing derived from it is written. The prediction is a uniformly
random vertex of the null shape for every part vertex (the worst case: one distance row per
distinct ground-truth vertex).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from spfc_core import load_mesh
from spfc_core.evaluate import GeodesicEvaluator, summarize_errors

log = logging.getLogger("bench_evaluate")


def _vertex_gt(path: Path, full, n_part: int) -> np.ndarray:
    """Vertex map of a ``.baryc_gt`` file: the face vertex with the largest weight."""
    try:
        from spfc_core.datasets import read_baryc_gt
    except ImportError:  # datasets module not available: file faces == loaded faces assumed
        table = np.loadtxt(path, ndmin=2)
        tri = table[:, 0].astype(np.int64) - 1
        return full.faces[tri, np.argmax(table[:, 1:4], axis=1)]
    return read_baryc_gt(path, full, n_part=n_part).vertex_map


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="?", default=os.environ.get("SPFC_DATA"))
    ap.add_argument("--name", default="cuts_cat_shape_1")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    if not args.data:
        log.error("give the data folder or set SPFC_DATA")
        return 2
    root = Path(args.data) / "shrec16_partial_train"
    cls = args.name.split("_")[1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = load_mesh(root / "null" / f"{cls}.off.gz")
        part = load_mesh(root / "cuts" / f"{args.name}.off.gz")
    gt = _vertex_gt(root / "cuts" / f"{args.name}.baryc_gt.gz", full, part.n_vertices)
    gt_sym = _vertex_gt(root / "cuts" / f"{args.name}.baryc_gt_sym.gz", full, part.n_vertices)
    rng = np.random.default_rng(args.seed)
    log.info(
        "%s: %d part vertices, %d distinct gt vertices; full %s: %d vertices",
        args.name,
        part.n_vertices,
        len(np.unique(gt[gt >= 0])),
        cls,
        full.n_vertices,
    )

    ev = GeodesicEvaluator(full)
    t0 = time.perf_counter()
    ev.distances_from([0])
    log.info("solver build + first row: %.3f s", time.perf_counter() - t0)

    for label, pred, target in [
        ("random pred, cold", rng.integers(0, full.n_vertices, part.n_vertices), gt),
        ("random pred, warm (same gt)", rng.integers(0, full.n_vertices, part.n_vertices), gt),
        ("random pred, gt_sym cold", rng.integers(0, full.n_vertices, part.n_vertices), gt_sym),
    ]:
        rows0 = ev.n_rows_computed
        t0 = time.perf_counter()
        err = ev.errors(pred, target)
        dt = time.perf_counter() - t0
        s = summarize_errors(err)
        log.info(
            "%-30s %6.2f s  rows computed %5d  mean %.3f  <0.05 %.3f",
            label,
            dt,
            ev.n_rows_computed - rows0,
            s["mean_geodesic_error"],
            s["frac_below_0.05"],
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
