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
import csv
import json
import logging
import os
import re
import signal
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .config import MatchConfig
from .errors import InputError
from .export import _jsonable, atomic_write_bytes, atomic_write_json, package_versions

log = logging.getLogger(__name__)

PROTOCOLS = ("shrec16", "shrec16-multipart", "faust-multipart", "pairs")
METHODS = ("spfc", "rpart", "no-rpart", "fspm-independent", "wks")
REFINE_METHODS = ("regzoomout", "zoomout", "icp", "none")
GT_FORMATS = ("auto", "map", "baryc_gt", "vts")

_THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "NUMBA_NUM_THREADS",
    "VECLIB_MAXIMUM_THREADS",
)


# --------------------------------------------------------------------------------------------
# Configuration of a run
# --------------------------------------------------------------------------------------------


def method_config(
    method: str, base: MatchConfig | None = None, refine: str | None = None, seed: int | None = None
) -> MatchConfig:
    """The :class:`MatchConfig` of a benchmark method.

    Parameters
    ----------
    method : str
        One of :data:`METHODS`.
    base : MatchConfig, optional
        Starting point (e.g. from ``--config``); not modified.
    refine : str, optional
        Overrides ``refine.method``.
    seed : int, optional
        Overrides ``solver.seed``.
    """
    if method not in METHODS:
        raise InputError(
            "--method", f"unknown method {method!r}; expected one of " + ", ".join(METHODS)
        )
    cfg = MatchConfig.from_dict((base or MatchConfig()).to_dict())
    if method == "rpart":
        cfg.solver.gamma1 = 1.0
    elif method == "no-rpart":
        cfg.solver.gamma1 = 0.0
    elif method == "fspm-independent":
        cfg.solver.joint = False
        cfg.solver.gamma1 = 0.0
    elif method == "wks":
        cfg.solver.descriptors.kind = "wks"
    if refine is not None:
        if refine not in REFINE_METHODS:
            raise InputError(
                "--refine",
                f"unknown refinement {refine!r}; expected one of " + ", ".join(REFINE_METHODS),
            )
        cfg.refine.method = refine
    if seed is not None:
        cfg.solver.seed = int(seed)
    return cfg


@dataclass
class BenchSpec:
    """What to run: a protocol on a data root, with selection and generator parameters.

    Attributes
    ----------
    protocol : str
        One of :data:`PROTOCOLS`.
    root : Path
        Dataset folder (or the CSV file for ``pairs``).
    subset : str
        SHREC'16 subset, ``"cuts"`` or ``"holes"``.
    classes : list of str or None
        SHREC'16 classes to keep.
    limit : int or None
        At most this many problems (the first ones in order).
    per_class : int or None
        At most this many SHREC'16 partials per class.
    parts : int
        Pieces per problem (multi-part protocols).
    split_seed : int
        Seed of the multi-part generator.
    holes : int
        Holes punched in every piece (multi-part protocols).
    split : str
        ``"dev"``, ``"test"`` or ``"all"`` (see :func:`spfc_core.datasets.split_of`).
    cross_subject : bool
        ``faust-multipart``: match to another subject's scan.
    """

    protocol: str
    root: Path
    subset: str = "cuts"
    classes: list[str] | None = None
    limit: int | None = None
    per_class: int | None = None
    parts: int = 3
    split_seed: int = 0
    holes: int = 0
    split: str = "all"
    cross_subject: bool = False

    def key(self) -> dict[str, Any]:
        """The parameters that change a problem's content (stored with every result).

        The split is not one of them: it only selects problems, so runs of the dev and the
        test split can share an output folder with a run of all.
        """
        out: dict[str, Any] = {"protocol": self.protocol}
        if self.protocol in ("shrec16-multipart", "faust-multipart"):
            out.update(parts=self.parts, split_seed=self.split_seed, holes=self.holes)
        if self.cross_subject:
            out["cross_subject"] = True
        return out


@dataclass
class Problem:
    """A picklable description of one benchmark problem (loaded inside the worker)."""

    name: str
    protocol: str
    root: str
    args: dict[str, Any] = field(default_factory=dict)
    split: str | None = None


# --------------------------------------------------------------------------------------------
# Listing problems
# --------------------------------------------------------------------------------------------


def resolve_root(protocol: str, root: str | Path | None, flag: str = "--root") -> Path:
    """The dataset folder of a protocol: ``root``, its known sub-folder, or ``$SPFC_DATA``'s.

    ``flag`` is the command-line option the caller reads ``root`` from, named in the errors.
    """
    from .datasets import default_data_root

    sub = {
        "shrec16": "shrec16_partial_train",
        "shrec16-multipart": "shrec16_partial_train",
        "faust-multipart": "faust_r_5k_ren2018",
    }.get(protocol)
    if root is None:
        if protocol == "pairs":
            raise InputError(flag, f"the pairs protocol needs {flag} FILE.csv")
        env = default_data_root()
        if env is None:
            raise InputError(flag, "not given and SPFC_DATA is unset")
        root = env
    p = Path(root)
    if not p.exists():
        raise InputError(p, "does not exist")
    if sub is not None and (p / sub).is_dir():
        p = p / sub
    return p


def _name_ok(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._+-]+", "_", name).strip("._") or "problem"


def list_problems(spec: BenchSpec) -> list[Problem]:
    """All problems of a spec, in a fixed order, with ``limit``/``per_class`` applied.

    Raises
    ------
    InputError
        Unknown protocol, missing or malformed dataset folder or CSV file.
    """
    from .datasets import (
        FaustR,
        Shrec16Partial,
        check_split,
        faust_cut,
        faust_problem_name,
        select_split,
        split_of,
    )

    root = spec.root
    split = check_split(spec.split)
    if spec.cross_subject and spec.protocol != "faust-multipart":
        raise InputError("--cross-subject", "applies to the faust-multipart protocol only")
    if split != "all" and spec.protocol == "pairs":
        raise InputError("--split", "applies to the SHREC'16 and FAUST_r protocols, not pairs")
    if split == "dev" and spec.protocol == "faust-multipart":
        raise InputError("--split", "every FAUST_r problem is in the test split; dev has none")
    probs: list[Problem] = []
    if spec.protocol in ("shrec16", "shrec16-multipart"):
        ds = Shrec16Partial(root)
        counts: dict[str, int] = {}
        for name in select_split(ds.partials(spec.subset, spec.classes), split):
            cls = ds.class_of(name)
            if spec.per_class is not None and counts.get(cls, 0) >= spec.per_class:
                continue
            counts[cls] = counts.get(cls, 0) + 1
            if spec.protocol == "shrec16":
                probs.append(
                    Problem(name, spec.protocol, str(root), {"partial": name}, split_of(name))
                )
            else:
                pname = f"{name}_m{spec.parts}_s{spec.split_seed}"
                if spec.holes:
                    pname += f"_h{spec.holes}"
                probs.append(
                    Problem(
                        pname,
                        spec.protocol,
                        str(root),
                        {
                            "partial": name,
                            "m": spec.parts,
                            "seed": spec.split_seed,
                            "holes": spec.holes,
                        },
                        split_of(name),
                    )
                )
    elif spec.protocol == "faust-multipart":
        ds_f = FaustR(root)
        pieces, drop = faust_cut(spec.parts)
        for i, j in ds_f.multipart_pairs(spec.cross_subject):
            pname = faust_problem_name(i, j, spec.parts, spec.split_seed, spec.holes)
            args = {"i": i, "j": j, "m": pieces, "seed": spec.split_seed, "holes": spec.holes}
            if drop is not None:
                args["drop_piece"] = drop
            probs.append(Problem(pname, spec.protocol, str(root), args, split_of(pname)))
    elif spec.protocol == "pairs":
        probs = read_pairs_csv(root)
    else:
        raise InputError(
            "PROTOCOL",
            f"unknown protocol {spec.protocol!r}; expected one of " + ", ".join(PROTOCOLS),
        )
    if spec.limit is not None:
        probs = probs[: max(int(spec.limit), 0)]
    return probs


def _split(cell: str | None) -> list[str]:
    return [c.strip() for c in (cell or "").split(";") if c.strip()]


def read_pairs_csv(path: str | Path) -> list[Problem]:
    """Problems of a ``pairs`` CSV file (see the module docstring for the columns).

    Raises
    ------
    InputError
        Unreadable file, missing columns, a row whose number of ground truths differs from
        its number of parts, an unknown format, or duplicate problem names; the message names
        the file and the line.
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(p, "the pairs protocol needs --root FILE.csv, got a folder")
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(p, f"cannot read CSV file ({exc})") from None
    reader = csv.DictReader(text.splitlines())
    if reader.fieldnames is None:
        raise InputError(p, "CSV file is empty")
    fields = {f.strip().lower(): f for f in reader.fieldnames if f}
    alias = {"parts": ("parts", "part"), "gts": ("gts", "gt"), "full": ("full",)}
    col: dict[str, str | None] = {}
    for key, names in alias.items():
        col[key] = next((fields[n] for n in names if n in fields), None)
        if col[key] is None:
            raise InputError(
                p, f"CSV header has no {key!r} column (found: {', '.join(reader.fieldnames)})"
            )
    for opt in ("format", "name", "gts_sym", "full_gt"):
        col[opt] = fields.get(opt)
    base = p.parent
    probs, seen = [], set()
    for lineno, row in enumerate(reader, start=2):

        def get(key: str, row: dict = row) -> str:
            c = col.get(key)
            return (row.get(c) or "").strip() if c else ""

        full = get("full")
        if not full and not any((v or "").strip() for v in row.values() if isinstance(v, str)):
            continue
        parts, gts, syms = _split(get("parts")), _split(get("gts")), _split(get("gts_sym"))
        fmt = get("format").lower() or "auto"
        where = f"{p}, line {lineno}"
        if not full or not parts:
            raise InputError(where, "needs a full shape and at least one part")
        if fmt not in GT_FORMATS:
            raise InputError(
                where, f"unknown format {fmt!r}; expected one of " + ", ".join(GT_FORMATS)
            )
        if len(gts) != len(parts):
            raise InputError(
                where,
                f"{len(parts)} parts but {len(gts)} ground-truth files; "
                "give one per part, ';'-separated",
            )
        if syms and len(syms) != len(parts):
            raise InputError(where, f"{len(parts)} parts but {len(syms)} gts_sym files")
        if fmt == "vts" and not get("full_gt"):
            raise InputError(
                where, "format vts needs a full_gt column with the full shape's .vts file"
            )

        def absp(s: str) -> str:
            q = Path(s).expanduser()
            return str(q if q.is_absolute() else base / q)

        name = get("name") or (_stem(full) + "__" + "+".join(_stem(x) for x in parts))
        name = _name_ok(name)
        if len(name) > 120:
            name = f"{name[:100]}_{lineno}"
        if name in seen:
            name = f"{name}_{lineno}"
        if name in seen:
            raise InputError(where, f"duplicate problem name {name!r}")
        seen.add(name)
        probs.append(
            Problem(
                name,
                "pairs",
                str(p),
                {
                    "full": absp(full),
                    "parts": [absp(x) for x in parts],
                    "gts": [absp(x) for x in gts],
                    "gts_sym": [absp(x) for x in syms],
                    "format": fmt,
                    "full_gt": absp(get("full_gt")) if get("full_gt") else None,
                },
            )
        )
    if not probs:
        raise InputError(p, "CSV file has no problem rows")
    return probs


def _stem(path: str) -> str:
    name = Path(path).name
    for suf in (".gz", ".off", ".ply", ".obj", ".stl"):
        if name.lower().endswith(suf):
            name = name[: -len(suf)]
    return name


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
        part, full, gt, _ = ds.load(a["partial"])
        mp = make_multipart(
            part, full, gt, m=a["m"], seed=a["seed"], holes=a["holes"], name=prob.name
        )
        return LoadedProblem(
            mp.full, mp.parts, mp.gts, None, int(mp.metadata.get("close_rings", 1))
        )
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
        return LoadedProblem(
            mp.full, mp.parts, mp.gts, None, int(mp.metadata.get("close_rings", 1))
        )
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


def _match(full, parts, config, callback=None, cancel=None):
    """Indirection so tests can count or replace calls of the pipeline."""
    from .pipeline import match

    return match(full, parts, config, callback=callback, cancel=cancel)


def run_problem(prob: Problem, config_dict: dict[str, Any]) -> dict[str, Any]:
    """Load, match and evaluate one problem; return its row (see :func:`summarize_rows`)."""
    from .evaluate import evaluate_result

    t0 = time.perf_counter()
    lp = load_problem(prob)
    t1 = time.perf_counter()
    cfg = MatchConfig.from_dict(config_dict)
    result = _match(lp.full, lp.parts, cfg)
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
    }
    if "symmetric_mean_geodesic_error" in al:
        row["symmetric_mean_geodesic_error"] = al["symmetric_mean_geodesic_error"]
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


def _run_guarded(prob: Problem, config_dict: dict[str, Any]) -> dict[str, Any]:
    """:func:`run_problem`, turning exceptions into a picklable failure record."""
    try:
        return run_problem(prob, config_dict)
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
# Summary and curves
# --------------------------------------------------------------------------------------------


def _nanmean(values: Iterable[Any]) -> float:
    arr = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else float("nan")


def summarize_rows(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Benchmark means over problem rows.

    ``mean_geodesic_error`` and ``frac_below_*`` are means over problems of each problem's
    value (a problem pools the points of all its parts); ``mean_iou`` is the mean over all
    parts of all problems (undefined IoUs skipped); ``seconds_per_problem`` is the mean
    matching time (loading and evaluation excluded); ``curve`` is the mean of the problems'
    cumulative curves; ``symmetric_mean_geodesic_error`` appears when every problem has it.
    """
    from .evaluate import THRESHOLDS

    ious = [p.get("iou") for r in rows for p in r.get("parts", [])]
    out: dict[str, Any] = {
        "n_problems": len(rows),
        "mean_geodesic_error": _nanmean(r["mean_geodesic_error"] for r in rows),
        "frac_below_0.05": _nanmean(r["frac_below_0.05"] for r in rows),
        "frac_below_0.075": _nanmean(r["frac_below_0.075"] for r in rows),
        "mean_iou": _nanmean(ious),
        "seconds_per_problem": _nanmean(r["seconds"] for r in rows),
        "thresholds": THRESHOLDS.tolist(),
    }
    curves = [
        np.array([np.nan if c is None else c for c in r["curve"]], float)
        for r in rows
        if r.get("curve")
    ]
    out["curve"] = (
        np.nanmean(np.vstack(curves), axis=0).tolist() if curves else [None] * len(THRESHOLDS)
    )
    if rows and all(r.get("symmetric_mean_geodesic_error") is not None for r in rows):
        out["symmetric_mean_geodesic_error"] = _nanmean(
            r["symmetric_mean_geodesic_error"] for r in rows
        )
    return out


def plot_curves(path: str | Path, summaries: Sequence[tuple[str, dict[str, Any]]]) -> None:
    """Cumulative error curves, one line per ``(label, summary)``, as a PNG (atomic).

    Uses matplotlib's Agg canvas directly (no pyplot, no global backend change).
    """
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.0, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(111)
    for label, s in summaries:
        t = np.asarray(s.get("thresholds", []), dtype=float)
        c = np.array([np.nan if v is None else v for v in s.get("curve", [])], dtype=float)
        if len(t) and len(t) == len(c):
            mge = s.get("mean_geodesic_error")
            extra = f" (mean {mge:.3f})" if isinstance(mge, int | float) else ""
            ax.plot(t, 100 * c, label=f"{label}{extra}", lw=1.8)
    ax.set_xlabel("geodesic error (fraction of sqrt(area))")
    ax.set_ylabel("% correspondences with error ≤ threshold")
    ax.set_xlim(0, 0.25)
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    if summaries:
        ax.legend(loc="lower right", fontsize=8)
        ax.set_title(", ".join(sorted({str(s.get("protocol", "")) for _, s in summaries})))
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    atomic_write_bytes(path, buf.getvalue())


def _summary_label(s: dict[str, Any], fallback: str) -> str:
    m = s.get("method")
    if not m:
        return fallback
    ref = (s.get("config") or {}).get("refine", {}).get("method")
    return f"{m} + {ref}" if ref else str(m)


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
    fingerprint = _jsonable({"spec": spec.key(), "method": method, "config": cfg_dict})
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
            finish(_run_guarded(prob, cfg_dict))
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
                futs = [ex.submit(_run_guarded, prob, cfg_dict) for prob in todo]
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
