"""Speed of every stage of ``spfc_core.pipeline.match`` against mesh size (2k/5k/10k/20k).

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_scaling.py [--data DATA] \
        [--sizes 2000,5000,10000,20000] [--repeats 2] [--out /tmp/scaling.json]

The numbers in BENCHMARKS.md ("Stage speed vs mesh size") come from exactly::

    SPFC_DATA=/work/shared/data OMP_NUM_THREADS=1 python benchmarks/bench_scaling.py \
        --out /tmp/scaling.json

``DATA`` (default ``$SPFC_DATA``) is the folder holding ``shrec16_partial_train/``. The default
remesher needs pymeshlab (the ``assets`` extra); ``--remesher quadric`` needs only pyvista.

Problem at each size: one SHREC'16 class (default ``cuts_david_shape_2`` against the ``david``
null shape). The null shape is remeshed to ``n`` vertices and the partial to
``n · n_partial / n_null`` vertices (pymeshlab isotropic explicit remeshing, target edge length
adjusted until the vertex count is within 3 %; ``--remesher quadric`` uses pyvista linear
subdivision then quadric decimation instead). Every remeshed shape must load through
``Shape.from_arrays`` as one connected component. The ground truth is carried over by nearest
neighbours (remeshed partial vertex → nearest original partial vertex → its barycentric
ground-truth point on the original null shape → nearest remeshed null vertex). The remeshed
partial is then cut into 3 connected, area-balanced parts by
:func:`spfc_core.datasets.make_multipart` (the generator of ``spfc make-multipart`` /
``shrec16-multipart``). The size token ``native`` runs the original meshes (no remeshing); it
is left out of the exponent fit.

Measured for every repeat, on fresh :class:`~spfc_core.mesh.Shape` objects (shapes cache their
operators and eigenpairs):

* end to end: ``match(full, parts, MatchConfig())`` (defaults: k = 90, SHOT, joint solver,
  Regularized ZoomOut); ``MatchResult.timings`` (setup, proposal, q_step, z_step, solver,
  refine, total) plus the eigen-decomposition and descriptor shares of ``setup`` read from the
  progress callback's timestamps;
* standalone, on the normalised shapes: Laplacian + k = 90 eigenpairs (``Shape.eigenpairs``)
  of the full shape and of the parts, SHOT descriptors (``spfc_core.descriptors.shot``, radius
  0.05·sqrt(area)), the descriptor-vote region proposals, partial ZoomOut of every part from the
  solver's point map (the pipeline's refinement configuration and target regions), and the
  Kim-protocol geodesic errors of part 1 (``GeodesicEvaluator.errors`` with a fresh evaluator, so
  the heat-method factorisation is included).

The first size is run once untimed before its repeats (numba JIT compilation of the SHOT and
solver kernels, lazy imports). Every stage is given as wall seconds and, in brackets, CPU
seconds of this (single-threaded) process, which a loaded machine inflates much less: inside
``match`` the CPU split comes from the progress reports' timestamps (cut at the last solver
report, so the solver's final point-map extraction counts as refinement there). The table gives
the minimum over the repeats (the JSON keeps every value), the exponent of a least-squares fit
of log(seconds) against log(n_full) over the remeshed sizes, for wall and CPU time, and the
local CPU exponent between the two largest sizes. One BLAS / OpenMP / numba thread throughout.

Research data: the data is read in place; nothing derived from it is written except the JSON
given to ``--out`` (put it outside the repository, e.g. under /tmp).
"""

# ruff: noqa: E402  (thread variables are set before numpy is imported)
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import dataclasses
import gc
import json
import logging
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from threadpoolctl import threadpool_limits

from spfc_core import descriptors as dsc
from spfc_core.config import MatchConfig
from spfc_core.datasets import GroundTruth, MultiPartProblem, Shrec16Partial, make_multipart
from spfc_core.evaluate import GeodesicEvaluator
from spfc_core.mesh import Shape, normalize_together
from spfc_core.pipeline import match
from spfc_core.proposals import propose_regions
from spfc_core.zoomout import zoomout

from _common import resolve_root_or_exit

log = logging.getLogger("bench_scaling")

#: (key, label) of every reported stage, in table order. ``m.*`` = inside ``match``.
STAGES: list[tuple[str, str]] = [
    ("m.eig", "match: eigenpairs k=90 (full + parts)"),
    ("m.descriptors", "match: SHOT descriptors + coefficients"),
    ("m.setup", "match: setup total"),
    ("m.proposal", "match: region proposals"),
    ("m.q_step", "match: Q-steps (excl. proposals)"),
    ("m.z_step", "match: z-steps (incl. re-localisation)"),
    ("m.solver", "match: solver total (incl. setup)"),
    ("m.refine", "match: refinement (Reg. ZoomOut, all parts)"),
    ("m.total", "match: total"),
    ("eig.full", "eigenpairs k=90, full"),
    ("eig.parts", "eigenpairs k=90, parts (sum)"),
    ("shot.full", "SHOT, full"),
    ("shot.parts", "SHOT, parts (sum)"),
    ("proposals", "region proposals"),
    ("zoomout.parts", "ZoomOut, parts (sum)"),
    ("zoomout.max", "ZoomOut, slowest part"),
    ("eval.part1", "geodesic errors, part 1 (fresh evaluator)"),
]

#: Work counts shown under the times (median over the repeats, no exponent).
COUNTS: list[tuple[str, str]] = [
    ("n.q_reports", "count: Q-step iterations reported (MADMM + CG)"),
    ("n.z_evaluations", "count: z-step objective evaluations (L-BFGS)"),
]

# --------------------------------------------------------------------------------------------
# Problem construction
# --------------------------------------------------------------------------------------------


def _shape(vertices: np.ndarray, faces: np.ndarray, name: str) -> Shape:
    """Validate remeshed arrays: one connected component, warnings logged."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        shape = Shape.from_arrays(vertices, faces, name=name, source=name)
    for w in caught:
        log.info("  %s: %s", name, w.message)
    if shape.n_components != 1:
        raise RuntimeError(f"{name}: remeshing gave {shape.n_components} components")
    return shape


def remesh_isotropic(shape: Shape, target: int, tol: float = 0.03, tries: int = 5) -> Shape:
    """pymeshlab isotropic explicit remeshing to about ``target`` vertices."""
    import pymeshlab

    # Equilateral triangles of edge L: about 2 faces per vertex of area sqrt(3)/4 L^2 each.
    length = float(np.sqrt(2.0 * shape.area / (np.sqrt(3.0) * target)))
    best = None
    for _ in range(tries):
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(shape.vertices.copy(), shape.faces.astype(np.int32)))
        ms.meshing_isotropic_explicit_remeshing(iterations=5, targetlen=pymeshlab.PureValue(length))
        mesh = ms.current_mesh()
        n = mesh.vertex_number()
        if best is None or abs(n - target) < abs(best[0] - target):
            best = (n, mesh.vertex_matrix().copy(), mesh.face_matrix().copy())
        if abs(n / target - 1.0) <= tol:
            break
        length *= float(np.sqrt(n / target))
    _, v, f = best
    return _shape(v, f, f"{shape.name}_{target}")


def remesh_quadric(shape: Shape, target: int) -> Shape:
    """pyvista: linear subdivision to >= 4x ``target`` vertices, then quadric decimation."""
    import pyvista as pv

    faces = np.hstack([np.full((shape.n_faces, 1), 3), shape.faces]).ravel()
    mesh = pv.PolyData(shape.vertices.copy(), faces)
    while mesh.n_points < 4 * target:
        mesh = mesh.subdivide(1, "linear")
    mesh = mesh.clean()
    out = mesh.decimate(1.0 - target / mesh.n_points, volume_preservation=True)
    out = out.clean().triangulate()
    return _shape(np.asarray(out.points), out.faces.reshape(-1, 4)[:, 1:], f"{shape.name}_{target}")


def transfer_gt(
    part0: Shape, full0: Shape, gt0: GroundTruth, part: Shape, full: Shape
) -> GroundTruth:
    """Ground truth of remeshed ``part`` → remeshed ``full`` by nearest neighbours."""
    near = cKDTree(part0.vertices).query(part.vertices)[1]
    img = gt0.points(full0)[near]
    ok = np.isfinite(img).all(axis=1)
    vm = np.full(part.n_vertices, -1, dtype=np.int64)
    vm[ok] = cKDTree(full.vertices).query(img[ok])[1]
    return GroundTruth.from_map(vm, source="nearest-neighbour transfer of the SHREC'16 gt")


def build_problem(
    ds: Shrec16Partial, name: str, size: str, remesher: str, seed: int, m: int
) -> MultiPartProblem:
    """The 3-part problem at one size (``size`` = vertex count of the full shape or 'native')."""
    part0, full0, gt0, _ = ds.load(name)
    if size == "native":
        part, full, gt = part0, full0, gt0
    else:
        n = int(size)
        n_part = round(n * part0.n_vertices / full0.n_vertices)
        fn = remesh_isotropic if remesher == "isotropic" else remesh_quadric
        full, part = fn(full0, n), fn(part0, n_part)
        gt = transfer_gt(part0, full0, gt0, part, full)
    return make_multipart(part, full, gt, m=m, seed=seed, name=f"{name}_{size}_m{m}_s{seed}")


# --------------------------------------------------------------------------------------------
# Timing
# --------------------------------------------------------------------------------------------


def fresh(shape: Shape) -> Shape:
    """A copy without any cached geometry or eigenpairs."""
    return Shape(shape.vertices.copy(), shape.faces.copy(), shape.name, shape.source)


class Clock:
    """Wall and CPU seconds of the code run since the last :meth:`lap` (or construction)."""

    def __init__(self) -> None:
        self.w, self.c = time.perf_counter(), time.process_time()

    def lap(self, out: dict[str, float], key: str) -> None:
        w, c = time.perf_counter(), time.process_time()
        out[key] = out.get(key, 0.0) + (w - self.w)
        out["cpu:" + key] = out.get("cpu:" + key, 0.0) + (c - self.c)
        self.w, self.c = w, c


#: Setup progress message -> the stage that ran *before* it.
_SETUP_BEFORE = {
    "eigen-decompositions": "m.setup_rest",
    "descriptors": "m.eig",
    "part regulariser": "m.descriptors",
    "region proposals": "m.setup_rest",
}


def _stage_of_interval(prev: tuple | None, nxt: tuple) -> str:
    """Stage that ran between two progress reports (``(wall, cpu, stage, message)``)."""
    if prev is not None and prev[2] == "setup" and prev[3] == "region proposals":
        return "m.proposal"  # (+ the first Q-step's coefficients, until its first report)
    stage, msg = nxt[2], nxt[3]
    if stage == "setup":
        return _SETUP_BEFORE.get(msg, "m.setup_rest")
    if stage in ("q-step", "solver"):
        return "m.q_step"
    if stage == "z-step":
        return "m.z_step"  # the first report of a z-step includes the re-localisation
    return "m.refine"  # "zoomout", "done" (includes the solver's final point maps)


def partition_events(events: list[tuple], t0: tuple[float, float]) -> dict[str, float]:
    """Wall and CPU seconds per stage from the progress reports' timestamps."""
    out: dict[str, float] = {}
    prev, (w0, c0) = None, t0
    for ev in events:
        key = _stage_of_interval(prev, ev)
        out["evt:" + key] = out.get("evt:" + key, 0.0) + ev[0] - w0
        out["cpu:" + key] = out.get("cpu:" + key, 0.0) + ev[1] - c0
        prev, w0, c0 = ev, ev[0], ev[1]
    setup = ("m.eig", "m.descriptors", "m.setup_rest")
    solver = (*setup, "m.proposal", "m.q_step", "m.z_step")
    for pre in ("evt:", "cpu:"):
        out[pre + "m.setup"] = sum(out.get(pre + k, 0.0) for k in setup)
        out[pre + "m.solver"] = sum(out.get(pre + k, 0.0) for k in solver)
    return out


def time_match(prob: MultiPartProblem, cfg: MatchConfig) -> tuple[dict[str, float], object]:
    """One end-to-end run on fresh shapes.

    Wall seconds per stage are ``MatchResult.timings`` (``q_step`` there includes the proposals;
    here it does not); the eigen / descriptor shares of setup and every CPU time come from the
    progress reports' timestamps.
    """
    events: list[tuple] = []

    def cb(snap) -> None:
        events.append((time.perf_counter(), time.process_time(), snap.stage, snap.message))

    full, parts = fresh(prob.full), [fresh(p) for p in prob.parts]
    gc.collect()
    t0 = (time.perf_counter(), time.process_time())
    res = match(full, parts, cfg, callback=cb)
    t1 = (time.perf_counter(), time.process_time())
    tm = dict(res.timings)
    out = {f"m.{k}": float(v) for k, v in tm.items()}
    if "proposal" in tm and "q_step" in tm:
        out["m.q_step"] = float(tm["q_step"] - tm["proposal"])
    out.update(partition_events(events, t0))
    for key in ("m.eig", "m.descriptors"):
        if "evt:" + key in out:
            out[key] = out["evt:" + key]
    out["m.wall"] = t1[0] - t0[0]
    out["cpu:m.total"] = t1[1] - t0[1]
    # Work counts (not times): Q-step progress reports (one per MADMM / CG iteration) and the
    # z-steps' L-BFGS objective evaluations.
    out["n.q_reports"] = float(sum(ev[2] == "q-step" for ev in events))
    out["n.z_evaluations"] = float(sum(e.get("z_evaluations", 0.0) for e in res.energies))
    return out, res


def time_standalone(prob: MultiPartProblem, res, cfg: MatchConfig) -> dict[str, float]:
    """Eigenpairs, SHOT, proposals and per-part ZoomOut on fresh normalised shapes."""
    scfg, rcfg = cfg.solver, cfg.refine
    k = scfg.k
    full, parts, _ = normalize_together(fresh(prob.full), [fresh(p) for p in prob.parts])
    out: dict[str, float] = {}
    gc.collect()
    clk = Clock()
    evals, evecs = full.eigenpairs(k)
    clk.lap(out, "eig.full")
    eig_parts = [p.eigenpairs(k) for p in parts]
    clk.lap(out, "eig.parts")

    d = scfg.descriptors
    radius = dsc.shot_radius(full, d.shot_radius)
    kw = dict(radius=radius, n_bins=d.shot_bins, variant=d.shot_variant)
    clk = Clock()
    g = dsc.shot(full, **kw)
    clk.lap(out, "shot.full")
    fs = [dsc.shot(p, **kw) for p in parts]
    clk.lap(out, "shot.parts")

    clk = Clock()
    propose_regions(
        full,
        parts,
        g,
        fs,
        evals,
        evecs,
        knn=scfg.proposal_knn,
        heat_t=scfg.proposal_heat_t,
        joint=scfg.joint,
    )
    clk.lap(out, "proposals")

    zcfg = dataclasses.replace(
        rcfg.zoomout, method="regularized" if rcfg.method == "regzoomout" else "knn"
    )
    per_part: dict[str, float] = {}
    for i, p in enumerate(parts):
        pr = res.parts[i]
        mask = None
        if rcfg.non_colliding:
            mask = full.grow(pr.eta > 0.5, rcfg.grow_rings)
            mask = mask if mask.sum() >= 3 else None
        clk = Clock()
        zoomout(
            eig_parts[i][1],
            p.mass,
            evecs,
            full.mass,
            init_p2p=pr.p2p_solver,
            r=pr.r,
            k=k,
            config=zcfg,
            target_mask=mask,
            evals_part=eig_parts[i][0],
        )
        clk.lap(per_part, f"zoomout.part{i + 1}")
    out.update(per_part)
    for pre in ("", "cpu:"):
        vals = [v for key, v in per_part.items() if key.startswith(pre + "zoomout.")]
        out[pre + "zoomout.parts"] = float(sum(vals))
        out[pre + "zoomout.max"] = float(max(vals))
    return out


def time_eval(prob: MultiPartProblem, res, accuracy: bool) -> tuple[dict[str, float], dict]:
    """Errors of part 1 with a fresh evaluator; with ``accuracy`` also every other part."""
    gc.collect()
    out: dict[str, float] = {}
    ev = GeodesicEvaluator(prob.full)
    clk = Clock()
    e1 = ev.errors(res.parts[0].p2p, prob.gts[0].vertex_map)
    clk.lap(out, "eval.part1")
    acc: dict = {}
    if accuracy:
        errs = [e1] + [
            ev.errors(res.parts[i].p2p, prob.gts[i].vertex_map) for i in range(1, prob.n_parts)
        ]
        allerr = np.concatenate(errs)
        allerr = allerr[np.isfinite(allerr)]
        acc = {
            "mean_error_x100": float(100 * allerr.mean()),
            "below_0.05": float((allerr < 0.05).mean()),
            "mean_error_x100_per_part": [float(100 * np.nanmean(e)) for e in errs],
        }
    return out, acc


# --------------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------------


def exponent(ns: list[float], ts: list[float]) -> float:
    """Slope of log t against log n (NaN with fewer than two positive points)."""
    pts = [(n, t) for n, t in zip(ns, ts, strict=True) if t is not None and t > 0]
    if len(pts) < 2:
        return float("nan")
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def _cell(wall: float | None, cpu: float | None) -> str:
    if wall is None:
        return "—"
    return f"{wall:.2f}" if cpu is None else f"{wall:.2f} ({cpu:.2f})"


def table(results: list[dict]) -> str:
    """Markdown: wall (CPU) seconds per stage and size, exponents of wall and CPU time."""
    heads = [r["size"] for r in results]
    scal = [r for r in results if r["size"] != "native"]
    ns = [float(r["n_full"]) for r in scal]
    last = f"{scal[-2]['size']}→{scal[-1]['size']}" if len(scal) >= 2 else "last pair"
    lines = [
        "| stage | "
        + " | ".join(heads)
        + f" | exponent, wall | exponent, CPU | exponent, CPU {last} |",
        "|---|" + "---|" * (len(heads) + 3),
        "| n_full | " + " | ".join(str(r["n_full"]) for r in results) + " | | | |",
        "| n_parts (total part vertices) | "
        + " | ".join(str(r["n_parts_total"]) for r in results)
        + " | | | |",
    ]
    for key, label in STAGES:
        walls = [r["min"].get(key) for r in results]
        if all(v is None for v in walls):
            continue
        cells = [_cell(r["min"].get(key), r["min"].get("cpu:" + key)) for r in results]
        tw = [r["min"].get(key) for r in scal]
        tc = [r["min"].get("cpu:" + key) for r in scal]
        exps = [exponent(ns, tw), exponent(ns, tc), exponent(ns[-2:], tc[-2:])]
        lines.append(
            f"| {label} | "
            + " | ".join(cells)
            + " | "
            + " | ".join(f"{e:.2f}" for e in exps)
            + " |"
        )
    for key, label in COUNTS:
        vals = [r["median"].get(key) for r in results]
        if all(v is None for v in vals):
            continue
        cells = ["—" if v is None else f"{v:.0f}" for v in vals]
        lines.append(f"| {label} | " + " | ".join(cells) + " | | | |")
    if any(r.get("accuracy") for r in results):
        cells = [
            f"{r['accuracy']['mean_error_x100']:.2f}" if r.get("accuracy") else "—" for r in results
        ]
        label = "| mean error ×100, all parts (accuracy check) | "
        lines.append(label + " | ".join(cells) + " | | | |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="data folder (default: $SPFC_DATA)")
    ap.add_argument("--name", default="cuts_david_shape_2", help="SHREC'16 partial to cut")
    ap.add_argument(
        "--sizes",
        default="2000,5000,10000,20000",
        help="comma-separated full-shape vertex counts; 'native' = original meshes",
    )
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--m", type=int, default=3, help="number of parts")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--remesher", choices=("isotropic", "quadric"), default="isotropic")
    ap.add_argument("--no-eval", action="store_true", help="skip the geodesic evaluation")
    ap.add_argument("--no-accuracy", action="store_true", help="skip errors of parts 2..m")
    ap.add_argument(
        "--no-warmup", action="store_true", help="time the first size's first run as well"
    )
    ap.add_argument("--out", default=None, help="JSON with every measurement (outside the repo)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    logging.getLogger("spfc_core").setLevel(logging.WARNING)

    if args.out:
        repo = Path(__file__).resolve().parents[1]
        out = Path(args.out).resolve()
        if out.is_relative_to(repo):
            log.error("--out %s is inside the repository; the data is research-only", out)
            return 2
    sizes = [s.strip() for s in args.sizes.split(",") if s.strip()]
    for s in sizes:
        if s != "native" and not s.isdigit():
            ap.error(f"--sizes: {s!r} is neither a vertex count nor 'native'")
    ds = Shrec16Partial(resolve_root_or_exit("shrec16-multipart", args.data))
    cfg = MatchConfig()
    try:
        import numba

        numba.set_num_threads(1)
    except Exception:  # pragma: no cover - numba is a dependency
        pass
    load = os.getloadavg()
    log.info("load average at start: %.2f %.2f %.2f", *load)
    results = []
    with threadpool_limits(limits=1):
        for size in sizes:
            t = time.perf_counter()
            prob = build_problem(ds, args.name, size, args.remesher, args.seed, args.m)
            t_build = time.perf_counter() - t
            n_parts = [p.n_vertices for p in prob.parts]
            log.info(
                "size %s: full %d vertices, parts %s (build %.1f s)",
                size,
                prob.full.n_vertices,
                n_parts,
                t_build,
            )
            if not args.no_warmup and not results:
                # Untimed: numba JIT compilation of the SHOT / solver kernels, lazy imports.
                t = time.perf_counter()
                _, res = time_match(prob, cfg)
                time_standalone(prob, res, cfg)
                log.info(
                    "  warm-up run (not timed into the table): %.1f s", time.perf_counter() - t
                )
            runs, accuracy = [], {}
            for rep in range(args.repeats):
                row, res = time_match(prob, cfg)
                row.update(time_standalone(prob, res, cfg))
                if not args.no_eval:
                    ev, acc = time_eval(prob, res, accuracy=rep == 0 and not args.no_accuracy)
                    row.update(ev)
                    accuracy = acc or accuracy
                row["loadavg_1min"] = os.getloadavg()[0]
                runs.append(row)
                log.info(
                    "  repeat %d: match %.1f s (setup %.1f, solver %.1f, refine %.1f), "
                    "eval %s, load %.1f",
                    rep + 1,
                    row["m.total"],
                    row.get("m.setup", float("nan")),
                    row["m.solver"],
                    row["m.refine"],
                    f"{row['eval.part1']:.1f} s" if "eval.part1" in row else "skipped",
                    row["loadavg_1min"],
                )
            keys = sorted({k for r in runs for k in r})
            results.append(
                {
                    "size": size,
                    "n_full": prob.full.n_vertices,
                    "n_parts": n_parts,
                    "n_parts_total": int(sum(n_parts)),
                    "build_seconds": t_build,
                    "runs": runs,
                    "min": {k: float(min(r[k] for r in runs if k in r)) for k in keys},
                    "median": {k: float(np.median([r[k] for r in runs if k in r])) for k in keys},
                    "accuracy": accuracy,
                }
            )
            del prob
            gc.collect()
    text = table(results)
    print()
    print(
        f"Wall seconds (CPU seconds), minimum of {args.repeats} repeat(s); one thread; load "
        f"average at start {load[0]:.1f}, at end {os.getloadavg()[0]:.1f}."
    )
    print(text)
    if args.out:
        payload = {
            "command": " ".join(sys.argv),
            "name": args.name,
            "remesher": args.remesher,
            "repeats": args.repeats,
            "m": args.m,
            "seed": args.seed,
            "python": platform.python_version(),
            "machine": platform.machine(),
            "cpu_count": os.cpu_count(),
            "threads": {v: os.environ.get(v) for v in ("OMP_NUM_THREADS", "NUMBA_NUM_THREADS")},
            "loadavg_start": load,
            "loadavg_end": os.getloadavg(),
            "config": cfg.to_dict(),
            "results": results,
            "table": text,
        }
        Path(args.out).write_text(json.dumps(payload, indent=2))
        log.info("wrote %s", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
