"""The ``spfc`` command line.

Exit codes: 0 success, 2 bad input (the message names the file and the problem), 130 Ctrl-C.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from . import __version__
from .errors import InputError, MeshWarning

log = logging.getLogger("spfc")

EXIT_OK, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 2, 130


def _cmd_info(args: argparse.Namespace) -> int:
    from .mesh import load_mesh

    for path in args.meshes:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", MeshWarning)
            shape = load_mesh(path)
        info = {
            "file": str(path),
            "vertices": shape.n_vertices,
            "faces": shape.n_faces,
            "area": shape.area,
            "components": shape.n_components,
            "boundary_loops": len(shape.boundary_loops),
            "boundary_vertices": int(len(shape.boundary_vertices)),
            "nonmanifold_edges": int(len(shape.nonmanifold_edges)),
            "warnings": [str(w.message) for w in caught if issubclass(w.category, MeshWarning)],
        }
        if args.k:
            t0 = time.perf_counter()
            evals, _ = shape.eigenpairs(args.k)
            info["eigen_seconds"] = round(time.perf_counter() - t0, 3)
            info["eigenvalues_unit_area"] = (evals[: min(10, args.k)] * shape.area).round(4).tolist()
        print(json.dumps(info, indent=2))
    return EXIT_OK


def _cmd_demo(args: argparse.Namespace) -> int:
    from .demo import load_demo
    from .evaluate import GeodesicEvaluator, indicator_iou, summarize_errors

    problem = load_demo()
    evaluator = GeodesicEvaluator(problem.full)
    print(f"demo: full {problem.full.n_vertices} vertices, {problem.n_parts} parts")
    regions = problem.part_regions()
    for part, gt, region in zip(problem.parts, problem.gts, regions, strict=True):
        err = evaluator.errors(gt.vertex_map, gt.vertex_map)
        summary = summarize_errors(err)
        iou = indicator_iou(problem.full, region.astype(float), region)
        print(f"  {part.name}: {part.n_vertices} vertices, ground truth vs itself: "
              f"mean error {summary['mean_geodesic_error']:.4f}, IoU {iou:.3f}")
    print("  (the solver and refinement stages are not wired into `spfc demo` yet)")
    return EXIT_OK


def _cmd_make_multipart(args: argparse.Namespace) -> int:
    from .datasets import load_ground_truth, make_multipart, write_map
    from .mesh import load_mesh

    shape = load_mesh(args.shape)
    full = load_mesh(args.full)
    gt = load_ground_truth(args.gt, full, shape)
    problem = make_multipart(shape, full, gt, m=args.parts, seed=args.seed,
                             drop_piece=args.drop_piece, holes=args.holes)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    for i, (part, pgt) in enumerate(zip(problem.parts, problem.gts, strict=True), start=1):
        _write_off(out / f"part_{i}.off", part.vertices, part.faces)
        write_map(out / f"part_{i}.map", full.to_file_index(pgt.vertex_map))
        print(f"{out / f'part_{i}.off'}: {part.n_vertices} vertices, area "
              f"{part.area / full.area:.1%} of full")
    return EXIT_OK


def _write_off(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    import os
    import tempfile

    lines = ["OFF", f"{len(vertices)} {len(faces)} 0"]
    lines += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
    lines += [f"3 {a} {b} {c}" for a, b, c in faces]
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write("\n".join(lines) + "\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spfc", description="SPFC multi-part shape matching")
    parser.add_argument("--version", action="version", version=f"spfc {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("info", help="validate meshes and print their statistics")
    p.add_argument("meshes", nargs="+", type=Path)
    p.add_argument("-k", type=int, default=0, help="also time k Neumann eigenpairs")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("demo", help="load the bundled demo and check its ground truth")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("make-multipart", help="cut a shape with ground truth into parts")
    p.add_argument("shape", type=Path)
    p.add_argument("--gt", required=True, type=Path, help="ground truth SHAPE -> FULL")
    p.add_argument("--full", required=True, type=Path)
    p.add_argument("--parts", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--drop-piece", type=int, default=None)
    p.add_argument("--holes", type=int, default=0)
    p.add_argument("-o", "--output", required=True)
    p.set_defaults(func=_cmd_make_multipart)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    warnings.simplefilter("default", MeshWarning)
    warnings.formatwarning = lambda msg, cat, *a, **k: f"warning: {msg}\n"
    try:
        return args.func(args)
    except InputError as exc:
        print(f"spfc: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("spfc: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
