"""Point clouds against meshes: SHREC'16 cuts with the faces dropped, default configuration.

Every problem is matched as given (``mesh``) and with its shapes resampled as point clouds
(the mesh vertices, faces dropped, :func:`spfc_core.pointcloud.as_point_cloud`):

* ``clouds``       the full shape and every part as point clouds;
* ``part-clouds``  the parts as point clouds, the full shape as its mesh.

The maps of every variant go to the same full-shape vertices, so all are scored with the same
evaluator: mesh heat geodesics on the full mesh against the benchmark's ground truth
(``err``, as ``spfc bench``). For the cloud variants the table also gives the error measured
with point-cloud heat geodesics on the full cloud (``err_pc``, what a user without the mesh
gets; with ``--pc-geodesics``).

Usage::

    SPFC_DATA=/path/to/data python benchmarks/bench_pointcloud.py OUT.json \\
        [--protocol shrec16|shrec16-multipart] [--classes cat,dog] [--per-class 2] \\
        [--variants mesh,clouds] [--names cuts_cat_shape_1,...] [--pc-geodesics]

``--per-class 2`` takes shape_1 and shape_2 of every class (development split). The data are
research-only: write OUT.json outside the repository.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # _common

from spfc_core.bench import BenchSpec, evaluator_for, list_problems, load_problem  # noqa: E402
from spfc_core.config import MatchConfig  # noqa: E402
from spfc_core.errors import InputError  # noqa: E402
from spfc_core.evaluate import (  # noqa: E402
    GeodesicEvaluator,
    evaluate_result,
    summarize_errors,
)
from spfc_core.pipeline import match  # noqa: E402
from spfc_core.pointcloud import as_point_cloud  # noqa: E402

from _common import resolve_root_or_exit  # noqa: E402

CLASSES = ["cat", "centaur", "david", "dog", "horse", "michael", "victoria", "wolf"]
VARIANTS = ("mesh", "clouds", "part-clouds")


def run_variant(variant: str, lp, cfg: MatchConfig, pc_geodesics: bool) -> dict:
    full = as_point_cloud(lp.full) if variant == "clouds" else lp.full
    parts = lp.parts if variant == "mesh" else [as_point_cloud(p) for p in lp.parts]
    t0 = time.perf_counter()
    result = match(full, parts, cfg)
    seconds = time.perf_counter() - t0
    ev = evaluate_result(
        lp.full, lp.parts, result, lp.gts, evaluator=evaluator_for(lp.full), rings=lp.rings
    )
    row = dict(
        err=ev["all"]["mean_geodesic_error"],
        below_005=ev["all"]["frac_below_0.05"],
        iou=ev["all"]["mean_iou"],
        seconds=seconds,
        parts=[p["mean_geodesic_error"] for p in ev["parts"]],
        boundary=[int(len(p.boundary_vertices)) for p in parts],
    )
    if full.is_point_cloud and pc_geodesics:
        evc = GeodesicEvaluator(full)
        errs = [evc.errors(r.p2p, g.vertex_map) for r, g in zip(result.parts, lp.gts, strict=True)]
        row["err_pc"] = summarize_errors(np.concatenate(errs))["mean_geodesic_error"]
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="JSON output path (outside the repository)")
    ap.add_argument("--protocol", default="shrec16", choices=["shrec16", "shrec16-multipart"])
    ap.add_argument("--variants", default="mesh,clouds", help=f"from {', '.join(VARIANTS)}")
    ap.add_argument("--classes", default=",".join(CLASSES))
    ap.add_argument("--per-class", type=int, default=2, help="partials per class (default 2)")
    ap.add_argument("--parts", type=int, default=3, help="pieces per multi-part problem")
    ap.add_argument("--names", default=None, help="comma-separated problem names to keep")
    ap.add_argument(
        "--pc-geodesics",
        action="store_true",
        help="also score the cloud variants with point-cloud heat geodesics (slower)",
    )
    ap.add_argument("--data", default=None, help="data folder (default: $SPFC_DATA)")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    variants = args.variants.split(",")
    bad = sorted(set(variants) - set(VARIANTS))
    if bad:
        raise SystemExit(f"unknown variants {bad}; expected from {', '.join(VARIANTS)}")
    root = resolve_root_or_exit(args.protocol, args.data)
    spec = BenchSpec(
        args.protocol,
        root,
        subset="cuts",
        classes=args.classes.split(","),
        per_class=args.per_class,
        parts=args.parts,
    )
    cfg = MatchConfig()
    report: dict = {"protocol": args.protocol, "config": cfg.to_dict(), "rows": {}}
    probs = list_problems(spec)
    if args.names:
        keep = set(args.names.split(","))
        probs = [p for p in probs if p.name in keep]
    for prob in probs:
        lp = load_problem(prob)
        rows = {}
        for v in variants:
            try:
                rows[v] = run_variant(v, lp, cfg, args.pc_geodesics)
            except InputError as exc:  # a refused input is a result too: recorded, not fatal
                rows[v] = {"refused": str(exc)}
                print(f"{prob.name:32s} {v:12s} refused: {exc}", flush=True)
                continue
            extra = f" (pc geodesics {100 * rows[v]['err_pc']:.2f})" if "err_pc" in rows[v] else ""
            print(
                f"{prob.name:32s} {v:12s} err {100 * rows[v]['err']:6.2f}{extra} "
                f"<0.05 {rows[v]['below_005']:.3f} IoU {rows[v]['iou']:.3f} "
                f"{rows[v]['seconds']:6.1f} s",
                flush=True,
            )
        report["rows"][prob.name] = rows
        Path(args.out).write_text(json.dumps(report, indent=1))
    refused = [n for n, r in report["rows"].items() if any("refused" in x for x in r.values())]
    if refused:
        print(f"\nrefused (left out of the means below): {', '.join(refused)}")
    names = [n for n in report["rows"] if n not in refused]
    print(
        "\n| variant | mean error ×100 | < 0.05 | mean IoU | error, cloud geodesics | s / problem |"
    )
    print("|---|---|---|---|---|---|")
    for v in variants:
        rs = [report["rows"][n][v] for n in names]
        pc = [r["err_pc"] for r in rs if "err_pc" in r]
        print(
            f"| {v} | {100 * np.mean([r['err'] for r in rs]):.2f} | "
            f"{np.mean([r['below_005'] for r in rs]):.3f} | "
            f"{np.mean([r['iou'] for r in rs]):.3f} | "
            f"{f'{100 * np.mean(pc):.2f}' if pc else '—'} | "
            f"{np.mean([r['seconds'] for r in rs]):.1f} |"
        )
    if "mesh" in variants:
        mesh_err = np.array([report["rows"][n]["mesh"]["err"] for n in names])
        for v in variants:
            if v != "mesh":
                err = np.array([report["rows"][n][v]["err"] for n in names])
                print(
                    f"{v} / mesh: ratio of the means {err.mean() / mesh_err.mean():.2f}, "
                    f"median per-problem ratio {np.median(err / np.maximum(mesh_err, 1e-9)):.2f}"
                )
    print("\n| problem | " + " | ".join(variants) + " |")
    print("|---|" + "---|" * len(variants))
    for n in names:
        cells = " | ".join(f"{100 * report['rows'][n][v]['err']:.2f}" for v in variants)
        print(f"| {n} | {cells} |")


if __name__ == "__main__":
    main()
