"""The ``spfc`` command line.

Subcommands: ``info``, ``match``, ``demo``, ``make-multipart``, ``bench``.

Exit codes: 0 success, 1 some benchmark problems failed (``bench``; the others are stored),
2 bad input (the message names the file and the problem), 130 Ctrl-C (``match`` then leaves no
output files and an earlier run in the folder as it was; ``bench`` keeps the problems that
finished).

``match`` and ``demo -o`` write one run per folder: a new or empty one, or with ``--overwrite``
an earlier run's folder, which is replaced as a whole once the new run is complete.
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
from .errors import Cancelled, InputError, MeshWarning

log = logging.getLogger("spfc")

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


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
            unit = evals[: min(10, args.k)] * shape.area
            info["eigenvalues_unit_area"] = unit.round(4).tolist()
        print(json.dumps(info, indent=2))
    return EXIT_OK


class _Progress:
    """tqdm progress on stderr fed by pipeline snapshots (a no-op with ``quiet``).

    The bar counts milestones, ``1 + max_outer`` solver iterations (the initialisation and
    every outer iteration of Algorithm 1) and one per refined part, and shows the current
    stage's message; an early stop of the solver jumps ahead when refinement starts.
    """

    def __init__(self, quiet: bool, n_solver: int, n_parts: int, desc: str = "spfc"):
        self.bar = None
        self.n_solver = int(n_solver)
        self._solver_seen: set[int] = set()
        self._parts_seen: set[int] = set()
        if not quiet:
            from tqdm import tqdm

            self.bar = tqdm(
                total=self.n_solver + int(n_parts),
                desc=desc,
                unit="step",
                file=sys.stderr,
                dynamic_ncols=True,
                leave=False,
                mininterval=0.5,
                bar_format="{desc}: {n_fmt}/{total_fmt} steps |{bar}| {elapsed} {postfix}",
            )

    def _milestones(self, snap) -> int:
        if snap.stage == "solver":
            self._solver_seen.add(snap.outer)
        elif snap.stage == "zoomout":
            # ZoomOut steps carry the part in ``inner``; ICP reports one snapshot per part
            self._parts_seen.add(snap.inner or snap.outer)
        started = len(self._parts_seen)
        solver = self.n_solver if started else min(len(self._solver_seen), self.n_solver)
        # a part counts once its refinement has finished (the next one started, or "done")
        return solver + (started if snap.stage == "done" else max(started - 1, 0))

    def __call__(self, snap) -> None:
        if self.bar is None:
            return
        n = self._milestones(snap)
        self.bar.set_description(snap.stage, refresh=False)
        post = {}
        if snap.energies:
            key = "total" if "total" in snap.energies else next(iter(snap.energies))
            post[key] = f"{snap.energies[key]:.4g}"
        if snap.k_full:
            post["k"] = snap.k_full
        if snap.message:
            post["at"] = snap.message[:48]
        self.bar.set_postfix(post, refresh=False)
        self.bar.update(n - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _config_from_args(args: argparse.Namespace):
    from .config import MIN_WORKING_VERTICES, MatchConfig

    cfg = MatchConfig.from_file(args.config) if getattr(args, "config", None) else MatchConfig()
    if getattr(args, "refine", None):
        cfg.refine.method = args.refine
    if getattr(args, "seed", None) is not None:
        cfg.solver.seed = int(args.seed)
    if getattr(args, "k", None) is not None:
        if args.k < 1:
            raise InputError("--k", f"must be a positive number of eigenpairs, got {args.k}")
        cfg.solver.k = int(args.k)
    if getattr(args, "working_vertices", None) is not None:
        if args.working_vertices != 0 and args.working_vertices < MIN_WORKING_VERTICES:
            raise InputError(
                "--working-vertices",
                f"must be 0 (match at input resolution) or at least {MIN_WORKING_VERTICES}, "
                f"got {args.working_vertices}",
            )
        cfg.working_vertices = int(args.working_vertices)
    cfg.check()
    return cfg


def _run_match(full, parts, cfg, quiet: bool, pins=None, hints=None):
    from .errors import Cancelled
    from .pipeline import match

    bar = _Progress(quiet, 1 + cfg.solver.max_outer, len(parts))
    try:
        return match(full, parts, cfg, callback=bar, pins=pins, hints=hints)
    except Cancelled:
        raise KeyboardInterrupt from None
    finally:
        bar.close()


def _fmt(x, spec: str = ".4f") -> str:
    return "n/a" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, spec)


def _print_evaluation(evaluation: dict, timings: dict) -> None:
    for row in evaluation["parts"]:
        print(
            f"  {row['name']}: mean geodesic error {_fmt(row['mean_geodesic_error'])}, "
            f"<0.05: {_fmt(row['frac_below_0.05'], '.1%')}, "
            f"<0.075: {_fmt(row['frac_below_0.075'], '.1%')}, IoU {_fmt(row['iou'], '.3f')}"
        )
    al = evaluation["all"]
    over = evaluation.get("mean_over_parts")
    line = (
        f"  all parts: mean geodesic error {_fmt(al['mean_geodesic_error'])} "
        f"({al.get('label', 'pooled over all part points')})"
    )
    if over is not None:
        line += f", {_fmt(over['mean_geodesic_error'])} ({over['label']})"
    print(line + f"; IoU {_fmt(al['mean_iou'], '.3f')} (mean over parts)")
    print(
        "  time: "
        + ", ".join(f"{k} {v:.2f} s" for k, v in timings.items() if isinstance(v, int | float))
    )


def _print_confidence(result) -> None:
    """One line per part: confidence, and the weakest signal of a flagged part."""
    from .confidence import FLAG_THRESHOLD, weakest_signal

    for part in result.parts:
        line = f"  {part.name}: confidence {_fmt(part.confidence, '.2f')}"
        if part.flagged:
            weak = weakest_signal(part.confidence_signals)
            line += f"  LOW (< {FLAG_THRESHOLD:g}; weakest signal: {weak})"
        print(line)


def _cmd_match(args: argparse.Namespace) -> int:
    import shlex

    from .datasets import load_ground_truth
    from .evaluate import evaluate_result
    from .export import check_output_folder, export_result
    from .mesh import load_mesh
    from .pipeline import check_problem

    t0 = time.perf_counter()
    check_output_folder(args.output, args.overwrite)  # before any work, and again at the end
    cfg = _config_from_args(args)
    full = load_mesh(args.full)
    parts = [load_mesh(p) for p in args.parts]
    gts = None
    if args.gt:
        if len(args.gt) != len(parts):
            raise InputError(
                "--gt",
                f"got {len(args.gt)} ground-truth files for {len(parts)} "
                "parts; give one per part, in the same order",
            )
        gts = [load_ground_truth(g, full, part) for g, part in zip(args.gt, parts, strict=True)]
    check_problem(full, parts, cfg)
    pins = None
    if args.pins is not None:
        from .pins import check_pins, read_pins_csv

        pins = check_pins(
            read_pins_csv(args.pins, [p.name for p in parts]), full, parts, source=str(args.pins)
        )
    hints = None
    if args.hints is not None:
        from .hints import check_hints, read_hints_csv

        hints = check_hints(
            read_hints_csv(args.hints, [p.name for p in parts]),
            full,
            parts,
            source=str(args.hints),
            pins=pins,
        )
    t1 = time.perf_counter()
    result = _run_match(full, parts, cfg, args.quiet, pins=pins, hints=hints)
    t2 = time.perf_counter()
    evaluation = evaluate_result(full, parts, result, gts) if gts is not None else None
    t3 = time.perf_counter()
    extra = {
        "command": shlex.join(["spfc", *(args.argv or [])]),
        "inputs": {
            "full": str(args.full),
            "parts": [str(p) for p in args.parts],
            "gt": [str(g) for g in args.gt or []],
            "config": str(args.config) if args.config else None,
            "pins": str(args.pins) if args.pins else None,
            "hints": str(args.hints) if args.hints else None,
        },
        "timings": {"load": t1 - t0, "match": t2 - t1, "evaluate": t3 - t2},
    }
    files = export_result(
        args.output,
        full,
        parts,
        result,
        evaluation=evaluation,
        report_extra=extra,
        overwrite=args.overwrite,
    )
    if not args.quiet:
        print(
            f"wrote {len(parts)} maps, result.npz, segmentation.ply and report.json to "
            f"{files['report'].parent}"
        )
        if evaluation is not None:
            _print_evaluation(evaluation, {"match": t2 - t1, "total": time.perf_counter() - t0})
        _print_confidence(result)
    return EXIT_OK


def _cmd_demo(args: argparse.Namespace) -> int:
    from .demo import load_demo
    from .evaluate import evaluate_result
    from .export import check_output_folder, export_result

    t0 = time.perf_counter()
    cfg = _config_from_args(args)  # a bad config fails before any mesh is read
    if args.output:
        check_output_folder(args.output, args.overwrite)
    problem = load_demo()
    print(
        f"demo: full {problem.full.n_vertices} vertices, {problem.n_parts} parts "
        f"({', '.join(f'{p.name} {p.n_vertices}' for p in problem.parts)}); "
        f"refine {cfg.refine.method}"
    )
    t1 = time.perf_counter()
    result = _run_match(problem.full, problem.parts, cfg, args.quiet)
    t2 = time.perf_counter()
    evaluation = evaluate_result(problem.full, problem.parts, result, problem.gts)
    t3 = time.perf_counter()
    _print_evaluation(evaluation, {"load": t1 - t0, "match": t2 - t1, "evaluate": t3 - t2})
    _print_confidence(result)
    if args.output:
        files = export_result(
            args.output,
            problem.full,
            problem.parts,
            result,
            evaluation=evaluation,
            report_extra={
                "command": "spfc demo",
                "timings": {"load": t1 - t0, "match": t2 - t1, "evaluate": t3 - t2},
            },
            overwrite=args.overwrite,
        )
        print(f"  wrote {files['report'].parent}")
    return EXIT_OK


def _cmd_bench(args: argparse.Namespace) -> int:
    import shlex

    from .bench import BenchSpec, method_config, resolve_root, run_bench

    base = _config_from_args(argparse.Namespace(config=args.config, refine=None, seed=None))
    cfg = method_config(args.method, base, refine=args.refine, seed=args.seed)
    spec = BenchSpec(
        protocol=args.protocol,
        root=resolve_root(args.protocol, args.root),
        subset=args.subset,
        classes=args.classes,
        limit=args.limit,
        per_class=args.per_class,
        parts=args.parts,
        split_seed=args.split_seed,
        holes=args.holes,
        split=args.split,
        cross_subject=args.cross_subject,
    )
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(
            desc=f"bench {args.protocol}", unit="problem", file=sys.stderr, dynamic_ncols=True
        )

    def progress(event: str, row: dict) -> None:
        if event == "failed":
            print(f"spfc: warning: {row['name']} failed: {row['error']}", file=sys.stderr)
        if bar is not None:
            bar.update(1)
            if event != "failed":
                bar.set_postfix(
                    last=row["name"][:30], err=_fmt(row["mean_geodesic_error"]), refresh=False
                )

    try:
        summary = run_bench(
            spec,
            method=args.method,
            config=cfg,
            outdir=args.output,
            jobs=args.jobs,
            command=shlex.join(["spfc", *(args.argv or [])]),
            compare=args.compare or (),
            progress=progress,
            pins=args.pins,
            hints=args.hints,
        )
    finally:
        if bar is not None:
            bar.close()
    line = (
        f"{args.protocol}{'' if args.split == 'all' else f' ({args.split} split)'} / "
        f"{args.method} + {cfg.refine.method}: "
        f"{summary['n_problems']} problems, mean geodesic error "
        f"{_fmt(summary['mean_geodesic_error'])}, "
        f"<0.05 {_fmt(summary['frac_below_0.05'], '.1%')}, "
        f"<0.075 {_fmt(summary['frac_below_0.075'], '.1%')}, mean IoU "
        f"{_fmt(summary['mean_iou'], '.3f')}, {_fmt(summary['seconds_per_problem'], '.1f')} s"
        "/problem" + (f", {args.pins} pins per part" if args.pins else "")
    )
    if "symmetric_mean_geodesic_error" in summary:
        line += f", symmetric error {_fmt(summary['symmetric_mean_geodesic_error'])}"
    print(line)
    print(f"wrote {Path(args.output) / 'summary.json'} and curve.png")
    if summary["n_failed"]:
        print(
            f"spfc: {summary['n_failed']} problems failed (listed in summary.json); "
            "a rerun retries them",
            file=sys.stderr,
        )
        return EXIT_FAILED
    return EXIT_OK


def _cmd_make_multipart(args: argparse.Namespace) -> int:
    from .datasets import load_ground_truth, make_multipart, write_map
    from .mesh import load_mesh

    shape = load_mesh(args.shape)
    full = load_mesh(args.full)
    gt = load_ground_truth(args.gt, full, shape)
    problem = make_multipart(
        shape, full, gt, m=args.parts, seed=args.seed, drop_piece=args.drop_piece, holes=args.holes
    )
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    for i, (part, pgt) in enumerate(zip(problem.parts, problem.gts, strict=True), start=1):
        _write_off(out / f"part_{i}.off", part.vertices, part.faces)
        write_map(out / f"part_{i}.map", full.to_file_index(pgt.vertex_map))
        print(
            f"{out / f'part_{i}.off'}: {part.n_vertices} vertices, area "
            f"{part.area / full.area:.1%} of full"
        )
    return EXIT_OK


def _write_off(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    from .fileio import atomic_write_text

    lines = ["OFF", f"{len(vertices)} {len(faces)} 0"]
    lines += [f"{x:.9g} {y:.9g} {z:.9g}" for x, y, z in vertices]
    lines += [f"3 {a} {b} {c}" for a, b, c in faces]
    atomic_write_text(path, "\n".join(lines) + "\n")


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows ``(default: X)`` after every option with a default worth showing.

    ``None`` (meaning "from the config" or "not set", said in the help text) and ``False`` of
    flags are not shown.
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "%(default)" in text or action.default in (None, False, argparse.SUPPRESS):
            return text
        if action.option_strings or action.nargs in (argparse.OPTIONAL, argparse.ZERO_OR_MORE):
            return text + " (default: %(default)s)"
        return text


def _add_run_options(p: argparse.ArgumentParser, refine_choices: tuple[str, ...]) -> None:
    from .config import MatchConfig

    defaults = MatchConfig()
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="MatchConfig as TOML or JSON (default: the built-in defaults)",
    )
    p.add_argument(
        "--refine",
        choices=refine_choices,
        default=None,
        help="refinement after the solver; overrides the config key refine.method "
        f"(default: the config's, {defaults.refine.method})",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="random seed of the solver; overrides the config key solver.seed "
        f"(default: the config's, {defaults.solver.seed})",
    )
    p.add_argument(
        "--k",
        type=int,
        default=None,
        metavar="N",
        help="number of Laplacian eigenpairs per shape; overrides the config key solver.k "
        f"(default: the config's, {defaults.solver.k}); every shape needs at least N + 2 "
        "vertices",
    )
    p.add_argument(
        "--working-vertices",
        type=int,
        default=None,
        metavar="N",
        help="working resolution for large inputs: a full shape with more vertices is matched "
        "decimated to N vertices (parts to its density) and the results are carried back to "
        "every input vertex; 0 = match at input resolution; overrides the config key "
        f"working_vertices (default: the config's, {defaults.working_vertices})",
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="spfc", description="SPFC multi-part shape matching", formatter_class=_HelpFormatter
    )
    parser.add_argument("--version", action="version", version=f"spfc {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(name: str, help_text: str) -> argparse.ArgumentParser:
        return sub.add_parser(
            name, help=help_text, description=help_text, formatter_class=_HelpFormatter
        )

    p = add("info", "validate meshes and print their statistics")
    p.add_argument("meshes", nargs="+", type=Path, help="mesh files (OFF/PLY/OBJ/STL, or .gz)")
    p.add_argument(
        "-k", type=int, default=0, help="also time k Neumann eigenpairs (0: do not compute them)"
    )
    p.set_defaults(func=_cmd_info)

    refine_choices = ("regzoomout", "zoomout", "icp", "none")

    p = add("match", "match parts to a full shape and write correspondences")
    p.add_argument("full", type=Path, help="full shape (OFF/PLY/OBJ/STL, optionally .gz)")
    p.add_argument("parts", nargs="+", type=Path, help="part meshes, open pieces of the full shape")
    p.add_argument(
        "-o",
        "--output",
        required=True,
        type=Path,
        help="output folder: must be empty or not exist, unless --overwrite",
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing output folder as a whole (the old one stays until the new "
        "run is complete)",
    )
    p.add_argument(
        "--gt",
        nargs="+",
        type=Path,
        default=None,
        metavar="FILE",
        help="ground truth per part (.map / .baryc_gt[.gz]), in part order (default: none, "
        "no evaluation)",
    )
    p.add_argument(
        "--pins",
        type=Path,
        default=None,
        metavar="CSV",
        help="pins: corresponding vertices you know, a CSV with the header "
        "part,part_vertex,full_vertex, one pin per line (part = the part's name as shown, "
        "i.e. its file name without extension, or its 0-based index; vertices 0-based in "
        "file order); every pinned vertex maps to its pin and the pins steer the whole match "
        "(default: none)",
    )
    p.add_argument(
        "--hints",
        type=Path,
        default=None,
        metavar="CSV",
        help="region hints on the full shape, a CSV with the header part,full_vertex,kind, "
        "one vertex per line: kind 'here' = the part named in 'part' covers this full vertex, "
        "'none' = no part covers it ('part' left empty); vertices 0-based in file order. A "
        "hint seeds the part's initial region and is a soft constraint (default: none)",
    )
    _add_run_options(p, refine_choices)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=_cmd_match)

    p = add("demo", "match the bundled demo headless and print its accuracy")
    _add_run_options(p, refine_choices)
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        default=None,
        help="also export the result into this folder (default: no export)",
    )
    p.add_argument(
        "--overwrite", action="store_true", help="replace an existing output folder as a whole"
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_demo)

    from .bench import METHODS, PROTOCOLS
    from .datasets.splits import SPLITS

    p = add("bench", "run a benchmark protocol (resumable, parallel)")
    p.add_argument("protocol", choices=PROTOCOLS, help="benchmark protocol")
    p.add_argument(
        "--root",
        type=Path,
        default=None,
        help="dataset folder (default: $SPFC_DATA) or, for pairs, the CSV file",
    )
    p.add_argument(
        "-o",
        "--output",
        required=True,
        type=Path,
        help="results folder (summary.json, curve.png, one row per problem); a rerun into the "
        "same folder resumes",
    )
    p.add_argument("--subset", choices=("cuts", "holes"), default="cuts", help="SHREC'16 subset")
    p.add_argument(
        "--classes", nargs="+", default=None, help="SHREC'16 classes (default: all classes)"
    )
    p.add_argument(
        "--limit", type=int, default=None, help="first N problems only (default: all problems)"
    )
    p.add_argument(
        "--per-class",
        type=int,
        default=None,
        help="at most N SHREC'16 partials per class (default: all)",
    )
    p.add_argument(
        "--parts",
        type=int,
        default=3,
        help="pieces per multi-part problem (faust-multipart: 1 = one partial fragment)",
    )
    p.add_argument("--split-seed", type=int, default=0, help="seed of the multi-part split")
    p.add_argument("--holes", type=int, default=0, help="holes per piece (multi-part)")
    p.add_argument(
        "--split",
        choices=SPLITS,
        default="all",
        help="SHREC'16 dev split (shapes 1, 2 and odd) or test split (even from 4; all FAUST_r)",
    )
    p.add_argument(
        "--cross-subject",
        action="store_true",
        help="faust-multipart: match to scan 10((s+1) mod 10), another subject",
    )
    p.add_argument(
        "--pins",
        type=int,
        default=0,
        metavar="N",
        help="simulated pins: N pins per part placed from the ground truth as a user would, "
        "far apart (farthest-point sampling among the part's vertices with a ground truth); "
        "summary.json records N (default: 0, no pins)",
    )
    p.add_argument(
        "--hints",
        type=int,
        default=0,
        metavar="N",
        help="simulated region hints: N brush dabs per part of 'part i is here', placed far "
        "apart on the part's ground-truth region (radius 0.05 sqrt(area)); summary.json "
        "records N (default: 0, no hints)",
    )
    p.add_argument("--method", choices=METHODS, default="spfc", help="method to benchmark")
    p.add_argument(
        "--refine",
        choices=refine_choices,
        default=None,
        help="refinement; overrides the config key refine.method (default: the config's)",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        metavar="FILE",
        help="MatchConfig as TOML or JSON (default: the built-in defaults)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="solver seed; overrides the config key solver.seed (default: the config's)",
    )
    p.add_argument("--jobs", type=int, default=1, help="worker processes")
    p.add_argument(
        "--compare",
        nargs="+",
        type=Path,
        default=None,
        metavar="SUMMARY",
        help="other summary.json files to draw in curve.png (default: none)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_bench)

    p = add("make-multipart", "cut a shape with ground truth into parts")
    p.add_argument("shape", type=Path, help="mesh to cut into pieces")
    p.add_argument("--gt", required=True, type=Path, help="ground truth SHAPE -> FULL (.map)")
    p.add_argument("--full", required=True, type=Path, help="full shape the ground truth maps to")
    p.add_argument("--parts", type=int, default=3, help="number of pieces")
    p.add_argument("--seed", type=int, default=0, help="seed of the random cut")
    p.add_argument(
        "--drop-piece",
        type=int,
        default=None,
        help="leave out piece N (0-based index) so that the parts do not cover the shape "
        "(default: keep every piece)",
    )
    p.add_argument("--holes", type=int, default=0, help="holes cut into each piece")
    p.add_argument("-o", "--output", required=True, help="folder for part_<i>.off and part_<i>.map")
    p.set_defaults(func=_cmd_make_multipart)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser.parse_args(argv)
    args.argv = argv
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    previous_format = warnings.formatwarning
    warnings.formatwarning = lambda msg, cat, *a, **k: f"warning: {msg}\n"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default", MeshWarning)
            return args.func(args)
    except InputError as exc:
        print(f"spfc: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (KeyboardInterrupt, Cancelled):
        print("spfc: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # output piped into e.g. `head`: not an error
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    finally:
        warnings.formatwarning = previous_format


if __name__ == "__main__":
    sys.exit(main())
