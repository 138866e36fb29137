"""Benchmark runner behind ``spfc bench``: protocols, methods, resume, parallel problems.

Protocols
---------
``shrec16``
    SHREC'16 Partial: every partial shape of ``--subset`` (cuts/holes) matched to its null
    shape, one part per problem (m = 1); errors also against the ``.baryc_gt_sym`` ground
    truth (``symmetric_mean_geodesic_error``: per problem the better of the two).
``shrec16-multipart``
    Every SHREC'16 partial cut into ``--parts`` pieces (:func:`spfc_core.datasets.
    shrec16_multipart`), matched jointly to the null shape.
``faust-multipart``
    FAUST_r: scan ``10 s + 1`` cut into pieces and matched to scan ``10 s`` of every subject
    (:func:`spfc_core.datasets.faust_multipart`); with ``--cross-subject`` to scan
    ``10 ((s + 1) mod 10)``, another subject's body. ``--parts 1`` is the pairwise variant:
    one partial fragment, the scan cut in two with piece 1 dropped
    (:func:`spfc_core.datasets.faust_cut`).
``pairs``
    A CSV file (``--root FILE.csv``) with a header and the columns ``full``, ``parts``
    (``;``-separated), ``gts`` (``;``-separated, one per part) and optionally ``format``
    (``auto``/``map``/``baryc_gt``/``vts``; ``auto`` = by suffix), ``name``, ``gts_sym``
    (``;``-separated) and ``full_gt`` (for ``vts``: the full shape's ``.vts`` file; then
    ``gts`` hold the parts' ``.vts`` files). ``part`` / ``gt`` are accepted as column names
    too. Relative paths are relative to the CSV's folder.

Splits (``--split``)
--------------------
``dev``, ``test`` or ``all`` (default) as :func:`spfc_core.datasets.split_of` defines them:
SHREC'16 shapes 1, 2 and odd numbers are dev, even numbers from 4 up are test; every FAUST_r
problem is test. Each row of ``summary.json`` records its split, the summary the selection's
and, for ``all``, the means per split (``by_split``).

Methods (:data:`METHODS`)
-------------------------
``spfc`` (the defaults, with the Hamiltonian part regulariser), ``rpart`` (``solver.gamma1 =
1``, the default weight), ``no-rpart`` (``solver.gamma1 = 0``), ``fspm-independent``
(``solver.joint = False``, ``gamma1 = 0``), ``wks`` (``solver.descriptors.kind = "wks"``).

Outputs in ``OUTDIR``
---------------------
``problems/<name>.json``
    One file per finished problem, written atomically as soon as it finishes; a rerun skips
    them (resume). A rerun with another configuration into the same folder is refused.
``summary.json``
    Means over problems (see :func:`summarize_rows`) and one row per problem.
``curve.png``
    Cumulative error curves of every ``OUTDIR/summary*.json`` (one line per file, e.g. copies
    of other methods' summaries) and of ``compare`` summaries.

Errors are fractions of sqrt(area(full)) (Kim protocol), not percentages.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import logging
import os
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# The run's spec and problem listing, and the summaries, have their own modules (re-exported).
from .bench_problems import GT_FORMATS as GT_FORMATS
from .bench_problems import (
    METHODS,
    PROTOCOLS,
    BenchSpec,
    Problem,
    list_problems,
    method_config,
    read_pairs_csv,
    resolve_root,
)
from .bench_problems import REFINE_METHODS as REFINE_METHODS
from .bench_summary import _summary_label, plot_curves, summarize_rows
from .config import MatchConfig
from .errors import InputError
from .export import _jsonable, atomic_write_json, package_versions

log = logging.getLogger(__name__)

_THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMBA_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)


# --------------------------------------------------------------------------------------------
# Loading and running one problem (inside a worker)
# --------------------------------------------------------------------------------------------

#: Per-process caches: datasets (which cache their shapes), loaded meshes, evaluators.
_CACHE: dict[str, dict] = {"datasets": {}, "meshes": {}, "evaluators": {}}


def _dataset(kind: str, root: str):
    from .datasets import FaustR, Shrec16Partial

    key = f"{kind}:{root}"
    ds = _CACHE["datasets"].get(key)
    if ds is None:
        ds = (Shrec16Partial if kind == "shrec" else FaustR)(root)
        _CACHE["datasets"][key] = ds
    return ds


def _mesh(path: str):
    from .mesh import load_mesh

    m = _CACHE["meshes"].get(path)
    if m is None:
        m = load_mesh(path)
        if len(_CACHE["meshes"]) > 64:
            _CACHE["meshes"].clear()
        _CACHE["meshes"][path] = m
    return m


#: Memory budget of one evaluator's distance-row cache in a benchmark worker. Evaluation
#: reads one heat-method row per distinct ground-truth vertex (about 7 ms at 10k vertices);
#: SHREC'16 partials of a class share their null shape, so keeping every row of it (400 MB
#: at 10k vertices) makes the evaluation of later problems of the class nearly free.
EVAL_CACHE_BYTES = 1024 * 2**20

#: Evaluators (full shapes) kept per worker process.
MAX_EVALUATORS = 2


def evaluator_for(full, max_cache_bytes: int | None = None) -> Any:
    """A :class:`~spfc_core.evaluate.GeodesicEvaluator` per full shape, reused in a process.

    Shapes are cached by the dataset objects, so problems on the same null shape hit the same
    evaluator and its distance-row cache (at most :data:`MAX_EVALUATORS` are kept, least
    recently used first out).

    Parameters
    ----------
    full : Shape
    max_cache_bytes : int, optional
        Row-cache budget; default :data:`EVAL_CACHE_BYTES`, capped at what all rows need.
    """
    from .evaluate import GeodesicEvaluator

    budget = EVAL_CACHE_BYTES if max_cache_bytes is None else int(max_cache_bytes)
    budget = min(budget, 4 * full.n_vertices * full.n_vertices)
    cache = _CACHE["evaluators"]
    key = id(full)
    hit = cache.pop(key, None)
    if hit is None or hit[0] is not full:
        while len(cache) >= MAX_EVALUATORS:
            cache.pop(next(iter(cache)))
        hit = (full, GeodesicEvaluator(full, max_cache_bytes=budget))
    cache[key] = hit  # most recently used last
    return hit[1]


@dataclass
class LoadedProblem:
    full: Any
    parts: list
    gts: list
    gts_sym: list | None
    rings: int


def load_problem(prob: Problem) -> LoadedProblem:
    """Load the shapes and ground truths of a problem (uses the per-process caches)."""
    from .datasets import load_vts_pair, make_multipart

    a = prob.args
    if prob.protocol == "shrec16":
        part, full, gt, gt_sym = _dataset("shrec", prob.root).load(a["partial"])
        return LoadedProblem(full, [part], [gt], [gt_sym] if gt_sym is not None else None, 1)
    if prob.protocol == "shrec16-multipart":
        ds = _dataset("shrec", prob.root)
        part, full, gt, gt_sym = ds.load(a["partial"])
        mp = make_multipart(
            part, full, gt, m=a["m"], seed=a["seed"], holes=a["holes"], name=prob.name
        )
        return _multipart_loaded(mp, gt_sym)
    if prob.protocol == "faust-multipart":
        ds = _dataset("faust", prob.root)
        i, j = a["i"], a["j"]
        src, full = ds.shape(i), ds.shape(j)
        mp = make_multipart(
            src,
            full,
            ds.pair_gt(i, j),
            m=a["m"],
            seed=a["seed"],
            drop_piece=a.get("drop_piece"),
            holes=a["holes"],
            name=prob.name,
        )
        return _multipart_loaded(mp, _faust_sym_gt(ds, i, j))
    if prob.protocol == "pairs":
        full = _mesh(a["full"])
        parts = [_mesh(x) for x in a["parts"]]
        if a["format"] == "vts":
            gts = [
                load_vts_pair(g, a["full_gt"], part, full)
                for g, part in zip(a["gts"], parts, strict=True)
            ]
        else:
            gts = [
                _load_gt(g, a["format"], full, part)
                for g, part in zip(a["gts"], parts, strict=True)
            ]
        syms = None
        if a.get("gts_sym"):
            syms = [
                _load_gt(g, "auto", full, part) for g, part in zip(a["gts_sym"], parts, strict=True)
            ]
        cover = min((g.coverage for g in gts), default=1.0)
        return LoadedProblem(full, parts, gts, syms, 1 if cover >= 0.95 else 2)
    raise InputError("protocol", f"unknown protocol {prob.protocol!r}")


def _faust_sym_gt(ds, i: int, j: int):
    """The symmetric ground truth of a FAUST_r pair, or None when its ``.sym.vts`` file is
    absent (the direct error is then reported alone)."""
    if not any((ds.corres_dir / (ds.name(j) + ".sym.vts" + gz)).is_file() for gz in ("", ".gz")):
        return None
    return ds.pair_gt(i, j, sym=True)


def _multipart_loaded(mp, source_gt_sym) -> LoadedProblem:
    """A multi-part problem with each piece's symmetric ground truth cut from the source's."""
    syms = None
    if source_gt_sym is not None:
        syms = [source_gt_sym.restrict(rows) for rows in mp.piece_of_source]
    return LoadedProblem(mp.full, mp.parts, mp.gts, syms, int(mp.metadata.get("close_rings", 1)))


def _load_gt(path: str, fmt: str, full, part):
    from .datasets import load_ground_truth
    from .errors import GroundTruthError

    low = path.lower().removesuffix(".gz")
    if fmt == "map" and not low.endswith(".map"):
        raise GroundTruthError(path, "format is 'map' but the file does not end in .map")
    if fmt == "baryc_gt" and not (low.endswith(".baryc_gt") or low.endswith(".baryc_gt_sym")):
        raise GroundTruthError(
            path, "format is 'baryc_gt' but the file does not end in .baryc_gt or .baryc_gt_sym"
        )
    return load_ground_truth(path, full, part)


def _match(full, parts, config, callback=None, cancel=None, pins=None, hints=None):
    """Indirection so tests can count or replace calls of the pipeline."""
    from .pipeline import match

    return match(full, parts, config, callback=callback, cancel=cancel, pins=pins, hints=hints)


def run_problem(
    prob: Problem, config_dict: dict[str, Any], n_pins: int = 0, n_hints: int = 0
) -> dict[str, Any]:
    """Load, match and evaluate one problem; return its row (see :func:`summarize_rows`).

    ``n_pins`` pins per part are placed from the ground truth (:func:`spfc_core.pins.
    simulate_pins`, as a user would: far apart) and given to the match; ``n_hints`` brush
    dabs per part of "part i is here" hints likewise (:func:`spfc_core.hints.simulate_hints`)."""
    from .evaluate import evaluate_result
    from .pins import simulate_pins

    t0 = time.perf_counter()
    lp = load_problem(prob)
    t1 = time.perf_counter()
    cfg = MatchConfig.from_dict(config_dict)
    pins = simulate_pins(lp.full, lp.parts, [g.vertex_map for g in lp.gts], n_pins)
    extra: dict[str, Any] = {"pins": pins} if n_pins > 0 else {}
    if n_hints > 0:
        from .hints import simulate_hints

        extra["hints"] = simulate_hints(lp.full, lp.parts, [g.vertex_map for g in lp.gts], n_hints)
    result = _match(lp.full, lp.parts, cfg, **extra)
    t2 = time.perf_counter()
    ev = evaluate_result(
        lp.full,
        lp.parts,
        result,
        lp.gts,
        gts_sym=lp.gts_sym,
        evaluator=evaluator_for(lp.full),
        rings=lp.rings,
    )
    t3 = time.perf_counter()
    al = ev["all"]
    row = {
        "name": prob.name,
        "split": prob.split,
        "n_parts": len(lp.parts),
        "full": lp.full.name,
        "full_vertices": lp.full.n_vertices,
        "mean_geodesic_error": al["mean_geodesic_error"],
        "frac_below_0.05": al["frac_below_0.05"],
        "frac_below_0.075": al["frac_below_0.075"],
        "mean_iou": al["mean_iou"],
        "n_points": al["n_points"],
        "n_unmatched": al["n_unmatched"],
        "parts": [
            {
                k: r.get(k)
                for k in (
                    "name",
                    "mean_geodesic_error",
                    "frac_below_0.05",
                    "frac_below_0.075",
                    "iou",
                    "n_points",
                    "n_unmatched",
                    "symmetric_mean_geodesic_error",
                )
                if k in r
            }
            for r in ev["parts"]
        ],
        "curve": al["curve"],
        "seconds": t2 - t1,
        "seconds_load": t1 - t0,
        "seconds_eval": t3 - t2,
        "timings": dict(result.timings),
        "n_pins": len(pins),
    }
    if n_hints > 0:
        row["n_hint_vertices"] = len(extra["hints"])
    if "symmetric_mean_geodesic_error" in al:
        row["symmetric_mean_geodesic_error"] = al["symmetric_mean_geodesic_error"]
    for prow, pres in zip(row["parts"], result.parts, strict=True):
        prow["confidence"] = float(pres.confidence)
        prow["confidence_signals"] = dict(pres.confidence_signals)
    return row


def _worker_init() -> None:
    """Process-pool initializer: one thread per worker, Ctrl-C handled by the parent only."""
    for var in _THREAD_VARS:
        os.environ[var] = "1"
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except Exception:  # pragma: no cover - optional
        pass
    try:
        import numba

        numba.set_num_threads(1)
    except Exception:  # pragma: no cover - optional
        pass


def _run_guarded(
    prob: Problem, config_dict: dict[str, Any], n_pins: int = 0, n_hints: int = 0
) -> dict[str, Any]:
    """:func:`run_problem`, turning exceptions into a picklable failure record."""
    try:
        return run_problem(prob, config_dict, n_pins, n_hints)
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # a benchmark keeps going when one problem fails
        log.debug("problem %s failed", prob.name, exc_info=True)
        return {
            "name": prob.name,
            "failed": True,
            "error": f"{type(exc).__name__}: {exc}",
            "input_error": isinstance(exc, InputError),
        }


# --------------------------------------------------------------------------------------------
# The runner
# --------------------------------------------------------------------------------------------


def _load_done(pdir: Path, prob: Problem, fingerprint: dict[str, Any]) -> dict | None:
    f = pdir / f"{prob.name}.json"
    if not f.is_file():
        return None
    try:
        data = json.loads(f.read_text())
    except (OSError, ValueError):
        log.warning("%s: unreadable, the problem is run again", f)
        return None
    if data.get("fingerprint") != fingerprint:
        raise InputError(
            f,
            "was computed with another method, configuration or protocol than this run; "
            "use another output folder (or delete it to recompute)",
        )
    return data.get("row")


def run_bench(
    spec: BenchSpec,
    method: str = "spfc",
    config: MatchConfig | None = None,
    outdir: str | Path = "bench_out",
    jobs: int = 1,
    command: str = "",
    compare: Sequence[str | Path] = (),
    progress: Callable[[str, dict[str, Any]], None] | None = None,
    pins: int = 0,
    hints: int = 0,
) -> dict[str, Any]:
    """Run (or resume) a benchmark and write ``problems/``, ``summary.json`` and ``curve.png``.

    Parameters
    ----------
    spec : BenchSpec
    method : str
        Name recorded in the summary (the config must already be :func:`method_config`'s).
    config : MatchConfig, optional
        Defaults to ``method_config(method)``.
    outdir : str or Path
    jobs : int
        Worker processes (``1``: run in this process).
    command : str
        The command line, recorded in the summary.
    compare : list of paths
        Other ``summary.json`` files drawn in ``curve.png`` too.
    progress : callable, optional
        Called as ``progress(event, row)`` with ``event`` in ``"skip"``, ``"done"``,
        ``"failed"`` after every problem.
    pins : int
        Pins per part placed from the ground truth (``spfc bench --pins N``; 0 = none).
    hints : int
        Brush dabs of region hints per part from the ground truth (``spfc bench --hints N``).

    Returns
    -------
    dict
        The summary written to ``summary.json``.

    Raises
    ------
    InputError
        Bad protocol, dataset, CSV, or an output folder holding another run's problems.
    KeyboardInterrupt
        Finished problems stay stored; no summary is written.
    """
    config = config or method_config(method)
    out = Path(outdir)
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    problems = list_problems(spec)
    if not problems:
        raise InputError(spec.root, "no problems selected")
    cfg_dict = config.to_dict()
    if pins < 0:
        raise InputError("--pins", f"must be a number of pins per part >= 0, got {pins}")
    fingerprint = _jsonable({"spec": spec.key(), "method": method, "config": cfg_dict})
    if pins:
        fingerprint["pins"] = int(pins)
    if hints < 0:
        raise InputError("--hints", f"must be a number of brush dabs per part >= 0, got {hints}")
    if hints:
        fingerprint["hints"] = int(hints)
    pdir = out / "problems"
    try:
        pdir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(out, f"cannot create folder ({exc.strerror or exc})") from None

    rows: dict[str, dict] = {}
    todo: list[Problem] = []
    for prob in problems:
        done = _load_done(pdir, prob, fingerprint)
        if done is not None:
            rows[prob.name] = done
            if progress:
                progress("skip", done)
        else:
            todo.append(prob)
    failed: list[dict] = []

    def finish(res: dict) -> None:
        if res.get("failed"):
            failed.append(res)
            if progress:
                progress("failed", res)
            return
        atomic_write_json(pdir / f"{res['name']}.json", {"fingerprint": fingerprint, "row": res})
        rows[res["name"]] = res
        if progress:
            progress("done", res)

    if jobs <= 1 or len(todo) <= 1:
        for prob in todo:
            finish(_run_guarded(prob, cfg_dict, pins, hints))
    else:
        import multiprocessing as mp

        # Spawned workers inherit the environment at start: one BLAS/OpenMP thread each.
        saved_env = {v: os.environ.get(v) for v in _THREAD_VARS}
        os.environ.update({v: "1" for v in _THREAD_VARS})
        ex = cf.ProcessPoolExecutor(
            max_workers=min(jobs, len(todo)),
            initializer=_worker_init,
            mp_context=mp.get_context("spawn"),
        )
        try:
            try:
                futs = [ex.submit(_run_guarded, prob, cfg_dict, pins, hints) for prob in todo]
            finally:
                for v, val in saved_env.items():
                    if val is None:
                        os.environ.pop(v, None)
                    else:
                        os.environ[v] = val
            for fut in cf.as_completed(futs):
                finish(fut.result())
        except BaseException:
            procs = list(getattr(ex, "_processes", {}).values())
            ex.shutdown(wait=False, cancel_futures=True)
            for proc in procs:
                if proc.is_alive():
                    proc.terminate()
            raise
        ex.shutdown(wait=True)

    # The split comes from the problem list, so rows resumed from older runs get it too.
    ordered = [{**rows[p.name], "split": p.split} for p in problems if p.name in rows]
    summary = summarize_rows(ordered)
    if spec.split == "all":
        by_split = {}
        for name in ("dev", "test"):
            sub = [r for r in ordered if r["split"] == name]
            if sub:
                part = summarize_rows(sub)
                by_split[name] = {k: v for k, v in part.items() if k not in ("curve", "thresholds")}
        if by_split:
            summary["by_split"] = by_split
    summary.update(
        method=method,
        protocol=spec.protocol,
        split=spec.split,
        command=command,
        root=str(spec.root),
        selection=_jsonable(
            {
                "subset": spec.subset,
                "classes": spec.classes,
                "limit": spec.limit,
                "per_class": spec.per_class,
                "split": spec.split,
                **spec.key(),
            }
        ),
        config=cfg_dict,
        versions=package_versions(),
        jobs=int(jobs),
        pins=int(pins),
        hints=int(hints),
        n_failed=len(failed),
        failed=[{"name": f["name"], "error": f["error"]} for f in failed],
        problems=[{k: v for k, v in r.items() if k != "curve"} for r in ordered],
    )
    atomic_write_json(out / "summary.json", summary)

    curves: list[tuple[str, dict]] = []
    for f in sorted(out.glob("summary*.json")):
        try:
            s = summary if f.name == "summary.json" else json.loads(f.read_text())
        except (OSError, ValueError):
            log.warning("%s: unreadable, left out of curve.png", f)
            continue
        curves.append((_summary_label(s, f.stem), s))
    for f in compare:
        try:
            s = json.loads(Path(f).read_text())
        except (OSError, ValueError) as exc:
            raise InputError(f, f"cannot read summary ({exc})") from None
        curves.append((_summary_label(s, Path(f).parent.name), s))
    plot_curves(out / "curve.png", curves)
    return summary


__all__ = [
    "METHODS",
    "PROTOCOLS",
    "BenchSpec",
    "Problem",
    "evaluator_for",
    "list_problems",
    "load_problem",
    "method_config",
    "plot_curves",
    "read_pairs_csv",
    "resolve_root",
    "run_bench",
    "run_problem",
    "summarize_rows",
]
