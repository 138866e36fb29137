"""The match result inside a session file: its arrays, scalars, and the pins and hints it used.

Split from :mod:`spfc_core.session` (which documents the file format). Writing goes through an
:class:`~spfc_core.plainzip.ArrayWriter`; reading checks every array's dtype and shape against
the session's shapes before use, and the result's pins and hints like user input.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .config import MatchConfig
from .mesh import Shape
from .pipeline import MatchResult, PartResult
from .plainzip import FLOAT_KINDS as _FLOAT_KINDS
from .plainzip import INT_KINDS as _INT_KINDS
from .plainzip import ArchiveReader, ArrayWriter
from .plainzip import check_finite as _check_finite
from .plainzip import check_range as _check_range
from .plainzip import get_field as _get

_PART_ARRAYS = {
    "p2p": np.int64,
    "p2p_solver": np.int64,
    "eta": np.float32,
    "C": np.float64,
    "Q": np.float64,
}


def result_entry(w: ArrayWriter, result: MatchResult) -> dict:
    parts = []
    for i, pr in enumerate(result.parts):
        scalars: dict[str, Any] = {}
        extra_arrays = []
        for f in dataclasses.fields(PartResult):
            value = getattr(pr, f.name)
            name = f"result/part_{i}/{f.name}.npy"
            if f.name in _PART_ARRAYS:
                w.add(name, value, _PART_ARRAYS[f.name])
            elif isinstance(value, np.ndarray):  # a field added later: stored as it is
                w.add(name, value, value.dtype if value.dtype.kind in "biuf" else float)
                extra_arrays.append(f.name)
            else:
                scalars[f.name] = value
        parts.append({"fields": scalars, "arrays": extra_arrays})
    w.add("result/eta_null.npy", result.eta_null, np.float32)
    w.add("result/labels.npy", result.labels, np.int64)
    return {
        "pins": _pins_member(w, "result/pins.npy", result.pins),
        "hints": _hints_member(w, "result/hints.npy", result.hints),
        "parts": parts,
        "energies": result.energies,
        "timings": result.timings,
        "config": result.config.to_dict(),
        "scale": result.scale,
        "working_resolution": result.working_resolution,
    }


def _pins_member(w: ArrayWriter, name: str, pins) -> str | None:
    """The pins a result used as ``(n, 3)`` int64 (part, part vertex, full vertex)."""
    if not pins:
        return None
    return w.add(name, np.array([tuple(p) for p in pins], np.int64).reshape(-1, 3), np.int64)


def _hints_member(w: ArrayWriter, name: str, hints) -> str | None:
    """The hints a result used as ``(n, 2)`` int64 (part or −1 = "no part here", full vertex)."""
    if not hints:
        return None
    rows = [(-1 if h.part is None else h.part, h.full_vertex) for h in hints]
    return w.add(name, np.array(rows, np.int64).reshape(-1, 2), np.int64)


# ---- reading -------------------------------------------------------------------------------


def read_result(r: ArchiveReader, entry: dict, full: Shape, parts: list[Shape]) -> MatchResult:
    n, m = full.n_vertices, len(parts)
    items = _get(r, entry, "parts", list, "result")
    if len(items) != m:
        r.fail(f"result: has {len(items)} parts, the session has {m} meshes")
    results = [
        _read_part_result(r, i, item, full, part)
        for i, (item, part) in enumerate(zip(items, parts, strict=True))
    ]
    eta_null = r.array("result/eta_null.npy", _FLOAT_KINDS, (n,), "result eta_null")
    labels = r.array("result/labels.npy", _INT_KINDS, (n,), "result labels")
    _check_range(r, labels, 0, m + 1, "result labels")
    energies = _get(r, entry, "energies", list, "result", optional=True) or []
    timings = _get(r, entry, "timings", dict, "result", optional=True) or {}
    if not all(isinstance(e, dict) for e in energies):
        r.fail("manifest: 'result.energies' must be a list of tables")
    if not all(isinstance(v, int | float) for v in timings.values()):
        r.fail("manifest: 'result.timings' must map stages to seconds")
    config = MatchConfig.from_dict(
        _get(r, entry, "config", dict, "result"), f"{r.path} (result config)"
    )
    scale = _get(r, entry, "scale", (int, float), "result")
    working = _get(r, entry, "working_resolution", dict, "result", optional=True)
    pins, hints = _read_result_steering(r, entry, full, parts)
    return MatchResult(
        pins=pins,
        hints=hints,
        parts=results,
        eta_null=_check_finite(r, eta_null, "result eta_null").astype(np.float32),
        labels=labels.astype(np.int64),
        energies=energies,
        timings={str(k): float(v) for k, v in timings.items()},
        config=config,
        scale=float(scale),
        working_resolution=working,
    )


def _read_result_steering(
    r: ArchiveReader, entry: dict, full: Shape, parts: list[Shape]
) -> tuple[list, list]:
    """The pins and hints the result was computed with, checked like user input."""
    from .hints import Hint, HintError, check_hints
    from .pins import PinError, check_pins

    pins: list = []
    hints: list = []
    try:
        if _get(r, entry, "pins", str, "result", optional=True) is not None:
            arr = r.array("result/pins.npy", _INT_KINDS, (None, 3), "result pins")
            pins = check_pins(arr.tolist(), full, parts, source="result pins")
        if _get(r, entry, "hints", str, "result", optional=True) is not None:
            arr = r.array("result/hints.npy", _INT_KINDS, (None, 2), "result hints")
            raw = [Hint(None if k < 0 else int(k), int(v)) for k, v in arr.tolist()]
            hints = check_hints(raw, full, parts, source="result hints", pins=pins)
    except (PinError, HintError) as exc:
        r.fail(str(exc))
    return pins, hints


def _read_part_result(r: ArchiveReader, i: int, item: Any, full: Shape, part: Shape) -> PartResult:
    where = f"result.parts[{i}]"
    scalars = _get(r, item, "fields", dict, where)
    extra = _get(r, item, "arrays", list, where, optional=True) or []
    base, what = f"result/part_{i}/", f"result of part {i + 1} ({part.name!r})"
    n_i, n = part.n_vertices, full.n_vertices
    p2p = _check_range(
        r, r.array(base + "p2p.npy", _INT_KINDS, (n_i,), what + " p2p"), -1, n, what + " p2p"
    )
    p2p_solver = r.array(base + "p2p_solver.npy", _INT_KINDS, (n_i,), what + " p2p_solver")
    _check_range(r, p2p_solver, -1, n, what + " p2p_solver")
    eta = _check_finite(
        r, r.array(base + "eta.npy", _FLOAT_KINDS, (n,), what + " eta"), what + " eta"
    )
    c = r.array(base + "C.npy", _FLOAT_KINDS, (None, None), what + " C")
    q = r.array(base + "Q.npy", _FLOAT_KINDS, (None, None), what + " Q")
    kwargs: dict[str, Any] = {
        "p2p": p2p.astype(np.int64),
        "p2p_solver": p2p_solver.astype(np.int64),
        "eta": eta.astype(np.float32),
        "C": c.astype(np.float64),
        "Q": q.astype(np.float64),
    }
    known = {f.name: f for f in dataclasses.fields(PartResult)}
    for key in extra:
        if not isinstance(key, str) or key not in known or key in kwargs:
            continue  # a field of another version: ignored
        kwargs[key] = r.array(base + f"{key}.npy", "biuf", None, f"{what} {key}")
    for key, value in scalars.items():
        if key in known and key not in kwargs:
            kwargs[key] = value
    kwargs["name"] = _get(r, scalars, "name", str, where + ".fields")
    kwargs["r"] = _get(r, scalars, "r", int, where + ".fields")
    confidence = _get(r, scalars, "confidence", (int, float), where + ".fields", optional=True)
    kwargs["confidence"] = float("nan") if confidence is None else float(confidence)
    signals = _get(r, scalars, "confidence_signals", dict, where + ".fields", optional=True) or {}
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in signals.values()):
        r.fail(f"manifest: '{where}.fields.confidence_signals' must map names to numbers")
    kwargs["confidence_signals"] = {str(k): float(v) for k, v in signals.items()}
    missing = [f.name for f in known.values() if f.name not in kwargs and _required(f)]
    if missing:
        r.fail(f"manifest: '{where}' lacks {', '.join(missing)}")
    return PartResult(**{k: v for k, v in kwargs.items() if k in known})


def _required(f: dataclasses.Field) -> bool:
    return f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
