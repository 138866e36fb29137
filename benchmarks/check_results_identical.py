"""Record (or compare) the exact results of the 16 dev pairs and the demo.

A regression check for refactors that must not change results: it runs the SHREC'16 cuts
``shape_1`` and ``shape_2`` of every class (the ``shrec16`` protocol, matched to the null
shape with the default config, refinement on) and the bundled demo, and writes per problem and
part the mean geodesic error (direct and symmetric), the IoU and a SHA-256 of the final and of
the solver's point map.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/check_results_identical.py --data $SPFC_DATA \\
        --out /tmp/me/before.json
    OMP_NUM_THREADS=1 python benchmarks/check_results_identical.py --data $SPFC_DATA \\
        --out /tmp/me/after.json --compare /tmp/me/before.json

``--out`` is rewritten after every problem and a rerun skips the problems it already holds, so
an interrupted run resumes. ``--compare`` reports the largest absolute difference of the
numbers and every differing map hash, and exits with status 1 when a number differs by more
than ``--tol`` (default 1e-9), a hash differs or a problem is missing; ``--no-run`` compares
two existing files on the problems both hold (while a run is still going).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import re
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from spfc_core.bench import BenchSpec, evaluator_for, list_problems, load_problem, resolve_root
from spfc_core.config import MatchConfig
from spfc_core.demo import load_demo
from spfc_core.errors import InputError
from spfc_core.pipeline import match

try:  # evaluate_result is moving from export to evaluate
    from spfc_core.evaluate import evaluate_result
except ImportError:  # pragma: no cover - older layout
    from spfc_core.export import evaluate_result

DEV_PARTIALS = re.compile(r"_shape_[12]$")
NUMBERS = ("mean_geodesic_error", "symmetric_mean_geodesic_error", "iou")


def map_hash(p2p: np.ndarray) -> str:
    """SHA-256 of a point map as little-endian int64 (independent of its dtype)."""
    return hashlib.sha256(np.ascontiguousarray(p2p, dtype="<i8").tobytes()).hexdigest()


def part_rows(result, evaluation: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for part, ev in zip(result.parts, evaluation["parts"], strict=True):
        row: dict[str, Any] = {"name": part.name}
        for key in NUMBERS:
            if key in ev:
                row[key] = ev[key]
        row["p2p_sha256"] = map_hash(part.p2p)
        row["p2p_solver_sha256"] = map_hash(part.p2p_solver)
        rows.append(row)
    return rows


def _write(path: Path, results: dict[str, Any]) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(results, indent=1, sort_keys=True))
    tmp.replace(path)


def run_all(data: str | None, limit: int | None, out: Path) -> dict[str, Any]:
    """Run the demo, then the dev pairs; ``out`` is rewritten after every problem, and
    problems already in it are not run again (resume)."""
    results: dict[str, Any] = json.loads(out.read_text()) if out.is_file() else {}
    config = MatchConfig()
    if "demo" not in results:
        demo = load_demo()
        result = match(demo.full, demo.parts, config)
        evaluation = evaluate_result(demo.full, demo.parts, result, demo.gts)
        results["demo"] = part_rows(result, evaluation)
        _write(out, results)
    print("demo: " + ", ".join(f"{r['mean_geodesic_error']:.6f}" for r in results["demo"]))
    root = resolve_root("shrec16", data, "--data")
    problems = [
        p
        for p in list_problems(BenchSpec("shrec16", root, subset="cuts"))
        if DEV_PARTIALS.search(p.name)
    ]
    if limit is not None:
        problems = problems[:limit]
    for prob in problems:
        if prob.name in results:
            continue
        t0 = time.perf_counter()
        lp = load_problem(prob)
        result = match(lp.full, lp.parts, config)
        evaluation = evaluate_result(
            lp.full,
            lp.parts,
            result,
            lp.gts,
            gts_sym=lp.gts_sym,
            evaluator=evaluator_for(lp.full),
            rings=lp.rings,
        )
        results[prob.name] = part_rows(result, evaluation)
        _write(out, results)
        print(
            f"{prob.name}: {results[prob.name][0]['mean_geodesic_error']:.6f} "
            f"({time.perf_counter() - t0:.1f} s)",
            flush=True,
        )
    return results


def compare(new: dict[str, Any], old: dict[str, Any], tol: float, common: bool = False) -> bool:
    """Print the differences; True when results are identical within ``tol``.

    ``common``: compare only the problems both hold (e.g. while one run is still going).
    """
    ok = True
    worst, where = 0.0, ""
    names = set(old) & set(new) if common else set(old) | set(new)
    print(f"comparing {len(names)} problems: {', '.join(sorted(names))}")
    for name in sorted(names):
        if name not in old or name not in new:
            print(f"{name}: only in {'new' if name in new else 'old'} results")
            ok = False
            continue
        if len(old[name]) != len(new[name]):
            print(f"{name}: {len(old[name])} parts before, {len(new[name])} now")
            ok = False
            continue
        for a, b in zip(old[name], new[name], strict=True):
            for key in sorted(set(a) | set(b)):
                va, vb = a.get(key), b.get(key)
                if key.endswith("sha256") or key == "name":
                    if va != vb:
                        print(f"{name}/{a['name']}: {key} differs")
                        ok = False
                    continue
                if va is None or vb is None:
                    if va is not vb:
                        print(f"{name}/{a['name']}: {key} is {va!r} before, {vb!r} now")
                        ok = False
                    continue
                if math.isnan(va) and math.isnan(vb):
                    continue
                diff = abs(float(va) - float(vb))
                if not diff <= worst:
                    worst, where = diff, f"{name}/{a['name']}/{key}"
    print(f"max abs difference: {worst:.3g}" + (f" ({where})" if where else ""))
    return ok and worst <= tol


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="dataset folder (default: $SPFC_DATA)")
    ap.add_argument("--out", type=Path, help="JSON file to write (resumed when it exists)")
    ap.add_argument("--compare", type=Path, default=None, help="earlier JSON to compare with")
    ap.add_argument("--tol", type=float, default=1e-9)
    ap.add_argument("--limit", type=int, default=None, help="only the first N pairs (debug)")
    ap.add_argument(
        "--no-run",
        action="store_true",
        help="only compare --out with --compare, on the problems both hold",
    )
    args = ap.parse_args(argv)
    if args.out is None:
        ap.error("--out is required")
    if os.environ.get("OMP_NUM_THREADS") != "1":
        print("warning: set OMP_NUM_THREADS=1 (the baseline was run so)", file=sys.stderr)
    try:
        old = json.loads(args.compare.read_text()) if args.compare else None
        if args.no_run:
            results = json.loads(args.out.read_text())
        else:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            results = run_all(args.data, args.limit, args.out)
    except (InputError, OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if old is None:
        return 0
    return 0 if compare(results, old, args.tol, common=args.no_run) else 1


if __name__ == "__main__":
    raise SystemExit(main())
