"""End-to-end seconds per 3-part 10k problem (solver issue: ≤ 20 s), with and without R_part.

For SHREC'16 cuts shape_1 of ``--classes`` (default david, dog, horse, michael: 10k-vertex null
shapes), cut into m = 3 pieces (seed 0), runs :func:`spfc_core.pipeline.match` with the default
config and with γ1 = 0, and prints wall and process-CPU seconds. On the shared 2-core machine
the CPU seconds of this single-threaded process are what a quiet machine's wall time would be;
the wall seconds depend on the load.

Usage::

    SPFC_DATA=/path/to/data OMP_NUM_THREADS=1 python benchmarks/bench_solver_speed.py \
        [--classes david,dog,horse,michael]
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from spfc_core.config import MatchConfig  # noqa: E402
from spfc_core.datasets import shrec16_multipart  # noqa: E402
from spfc_core.pipeline import match  # noqa: E402

from _common import resolve_root_or_exit  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--classes", default="david,dog,horse,michael")
    ap.add_argument("--data", default=None, help="data folder (default: $SPFC_DATA)")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    root = resolve_root_or_exit("shrec16-multipart", args.data)
    probs = list(
        shrec16_multipart(root, "cuts", classes=args.classes.split(","), per_class=1, m=3, seed=0)
    )
    rows = []
    for pb in probs:
        for name, gamma1 in (("default", 1.0), ("no-rpart", 0.0)):
            cfg = MatchConfig()
            cfg.solver.gamma1 = gamma1
            w0, c0 = time.perf_counter(), time.process_time()
            res = match(pb.full, pb.parts, cfg)
            wall, cpu = time.perf_counter() - w0, time.process_time() - c0
            rows.append((name, wall, cpu))
            print(
                f"{pb.name:28s} {name:9s} n={pb.full.n_vertices} wall {wall:6.1f} s  "
                f"cpu {cpu:6.1f} s  (solver {res.timings.get('solver', 0):.1f}, "
                f"refine {res.timings.get('refine', 0):.1f} wall)",
                flush=True,
            )
    for name in ("default", "no-rpart"):
        r = [x for x in rows if x[0] == name]
        print(
            f"{name}: mean wall {np.mean([x[1] for x in r]):.1f} s, "
            f"cpu {np.mean([x[2] for x in r]):.1f} s (min {min(x[2] for x in r):.1f}, "
            f"max {max(x[2] for x in r):.1f})"
        )


if __name__ == "__main__":
    main()
