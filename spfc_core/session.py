"""Session files (``.spfc``): a whole matching problem and its result in one plain-data file.

A session file is a zip archive of one JSON manifest and ``.npy`` arrays, nothing else:

``manifest.json``
    ``format`` (``"spfc-session"``), ``version``, the shapes' names and modes, ground-truth
    sources, the config, the result's scalars, the evaluation report, the timeline's frame
    list, ``notes`` and an ``app`` table (plain data of the app: display settings...).
    Non-finite floats are written as ``{"$float": "nan"}`` (strict JSON).
``meshes/<key>/vertices.npy`` ... (``key`` = ``full`` or ``part_<i>``)
    Embedded shapes: ``vertices`` (n, 3) float64, ``faces`` (f, 3) int64, ``vertex_ids``
    (n,) int64, ``file_to_vertex`` (n_file,) int64 and, for point clouds, ``point_normals``.
    A *referenced* shape stores instead the file's path (absolute and relative to the session)
    and the SHA-256 of its content; it is read again on open, and refused when the file is
    missing or its content changed (the result would belong to another mesh).
``gt/part_<i>/*.npy``, ``result/*.npy``, ``evaluation/*.npy``, ``timeline/*.npy``,
``pins.npy``, ``hints.npy``, ``hints_null.npy``
    Ground truth, result arrays, per-vertex errors, the timeline's stacked frames, and the
    optional pins ``(n, 3)`` int64 (part, part vertex, full vertex) and region hints
    ``(m, n_full)`` bool (one full-shape mask per part; ``hints_null`` (n_full,) "no part"),
    the app's current steering. The pins and hints the *result* was computed with are
    ``result/pins.npy`` ``(n, 3)`` and ``result/hints.npy`` ``(n, 2)`` int64 (part or −1 =
    "no part here", full vertex), checked on reading like user input.

Reading never runs code from the file and fails with one :class:`~spfc_core.errors.InputError`
naming the file and the problem: arrays are read with ``allow_pickle=False`` after their
header (dtype, shape) was checked against what the shapes allow; member sizes are checked
before anything is read and capped; member paths with ``..``, absolute paths and duplicates
are refused; member names are never taken from the manifest. Writing is atomic
(:func:`spfc_core.fileio.atomic_write_path`): a failed save leaves an earlier file intact.
"""

from __future__ import annotations

import datetime
import hashlib
import json
import posixpath
import warnings
import zipfile
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .config import MatchConfig
from .datasets.groundtruth import GroundTruth
from .errors import InputError
from .fileio import atomic_write_path
from .mesh import Shape
from .pipeline import MatchResult
from .plainzip import BOOL_KINDS as _BOOL_KINDS
from .plainzip import FLOAT_KINDS as _FLOAT_KINDS
from .plainzip import INT_KINDS as _INT_KINDS
from .plainzip import (
    MAX_MANIFEST_BYTES,
    ArchiveReader,
    from_json_hook,
    npy_bytes,
    to_json,
)
from .plainzip import ArrayWriter as _Writer
from .plainzip import check_finite as _check_finite
from .plainzip import check_range as _check_range
from .plainzip import get_field as _get
from .session_result import read_result as _read_result
from .session_result import result_entry as _result_entry

FORMAT = "spfc-session"
VERSION = 1
SUFFIX = ".spfc"
MANIFEST = "manifest.json"

MESH_MODES = ("embed", "reference")
"""How shapes are stored: their arrays in the file, or their files' paths and hashes."""

TIMELINE_LIMIT_BYTES = 50_000_000
"""The timeline is saved when its arrays take at most this much (else a note says so)."""

_UNEXPECTED = "unexpected"
"""Word in the message of the last-resort error (a reader bug the tests look for)."""


@dataclass
class TimelineFrame:
    """One recorded step of the run, as plain arrays.

    Attributes
    ----------
    stage, label : str
    eta : (m + 1, n_full) float16 ndarray or None
    p2p : list of (n_i,) int32 ndarray or None
    eta_ref : int
        For map frames, the index of the η frame shown with it (−1: none).
    """

    stage: str
    label: str
    eta: NDArray[np.float16] | None = None
    p2p: list[NDArray[np.int32]] | None = None
    eta_ref: int = -1

    @property
    def nbytes(self) -> int:
        n = 0 if self.eta is None else self.eta.nbytes
        return n + (sum(p.nbytes for p in self.p2p) if self.p2p is not None else 0)


@dataclass
class Session:
    """Everything a session file holds.

    Attributes
    ----------
    full : Shape
    parts : list of Shape
    gts : list of GroundTruth or None
        One per part (``None``: not loaded).
    config : MatchConfig or None
        The config the app shows (the result keeps the config it ran with).
    result : MatchResult or None
    report : dict or None
        :func:`spfc_core.evaluate.evaluate_result` of the result.
    errors : list of (n_i,) float64 ndarray or None
        Geodesic error per part vertex (``None`` for parts without ground truth).
    thresholds : (t,) float64 ndarray or None
        Abscissae of the report's cumulative curves.
    timeline : list of TimelineFrame or None
        ``None`` when not saved (see :attr:`notes`).
    pins : (n, 3) int64 ndarray or None
        Pins: part index, part vertex, full vertex.
    hints : (m, n_full) bool ndarray or None
        Region hints: "part i is here".
    hints_null : (n_full,) bool ndarray or None
        Region hints: "no part here".
    app : dict
        Plain data of the app (JSON values only).
    notes : list of str
        What the file says about itself (e.g. that the timeline was left out).
    """

    full: Shape
    parts: list[Shape]
    gts: list[GroundTruth | None] = field(default_factory=list)
    config: MatchConfig | None = None
    result: MatchResult | None = None
    report: dict | None = None
    errors: list[NDArray[np.float64] | None] | None = None
    thresholds: NDArray[np.float64] | None = None
    timeline: list[TimelineFrame] | None = None
    pins: NDArray[np.int64] | None = None
    hints: NDArray[np.bool_] | None = None
    hints_null: NDArray[np.bool_] | None = None
    app: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


# ---- small helpers -------------------------------------------------------------------------


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def shape_digest(shape: Shape) -> str:
    """Hex SHA-256 of a shape's vertices and faces (what a result depends on)."""
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(shape.vertices, np.float64).tobytes())
    h.update(np.ascontiguousarray(shape.faces, np.int64).tobytes())
    return h.hexdigest()


def _relative(path: Path, start: Path) -> str | None:
    try:
        return Path(posixpath.relpath(path.as_posix(), start.as_posix())).as_posix()
    except ValueError:  # another drive (Windows)
        return None


# ---- writing -------------------------------------------------------------------------------


def write_session(
    path: str | Path,
    session: Session,
    mesh_mode: str = "embed",
    timeline_limit: int = TIMELINE_LIMIT_BYTES,
    compresslevel: int = 1,
) -> list[str]:
    """Write ``session`` to ``path`` atomically.

    Parameters
    ----------
    path : str or Path
    session : Session
    mesh_mode : {"embed", "reference"}
        Embed the shapes' arrays, or store each shape's file path and content hash (every
        shape must then come from a readable file).
    timeline_limit : int
        The timeline is left out (with a note) when its arrays take more bytes.
    compresslevel : int
        zlib level of the members (1 = fast).

    Returns
    -------
    list of str
        Notes about what was left out (also stored in the file).

    Raises
    ------
    InputError
        When the folder does not exist, a referenced shape has no file, or writing fails
        (an earlier file at ``path`` is then untouched).
    """
    if mesh_mode not in MESH_MODES:
        raise ValueError(f"mesh_mode must be one of {MESH_MODES}, got {mesh_mode!r}")
    target = Path(path)
    w = _Writer()
    notes = list(session.notes)
    shapes = {"full": session.full, **{f"part_{i}": p for i, p in enumerate(session.parts)}}
    manifest: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "spfc_version": _version(),
        "meshes": {
            key: _mesh_entry(w, key, s, mesh_mode, target.resolve().parent)
            for key, s in shapes.items()
        },
        "n_parts": len(session.parts),
        "ground_truth": [_gt_entry(w, i, g) for i, g in enumerate(_padded(session.gts, session))],
        "config": None if session.config is None else session.config.to_dict(),
        "result": None if session.result is None else _result_entry(w, session.result),
        "evaluation": _evaluation_entry(w, session),
        "pins": None if session.pins is None else w.add("pins.npy", session.pins, np.int64),
        "hints": None if session.hints is None else w.add("hints.npy", session.hints, bool),
        "hints_null": None
        if session.hints_null is None
        else w.add("hints_null.npy", session.hints_null, bool),
        "app": session.app,
    }
    timeline = session.timeline
    nbytes = sum(f.nbytes for f in timeline) if timeline else 0
    if timeline and nbytes > timeline_limit:
        notes.append(
            f"timeline left out: its {len(timeline)} frames take {nbytes / 1e6:.0f} MB, more "
            f"than {timeline_limit / 1e6:.0f} MB; the final result is kept"
        )
        timeline = None
    manifest["timeline"] = None if not timeline else _timeline_entry(w, timeline, session)
    manifest["notes"] = notes
    text = json.dumps(to_json(manifest), indent=1, allow_nan=False, ensure_ascii=False)

    def write(tmp: Path) -> None:
        with zipfile.ZipFile(
            tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=compresslevel
        ) as zf:
            zf.writestr(MANIFEST, text.encode("utf-8"))
            for name, arr in w.arrays.items():
                zf.writestr(name, npy_bytes(arr))

    try:
        atomic_write_path(target, write, suffix=".tmp")
    except OSError as exc:
        raise InputError(target, f"cannot write the session ({exc.strerror or exc})") from None
    return notes


def _version() -> str:
    from . import __version__

    return __version__


def _padded(gts: Sequence, session: Session) -> list:
    return list(gts) + [None] * (len(session.parts) - len(gts))


def _mesh_entry(w: _Writer, key: str, shape: Shape, mode: str, folder: Path) -> dict:
    entry: dict[str, Any] = {
        "name": shape.name,
        "source": shape.source,
        "n_vertices": shape.n_vertices,
        "n_faces": shape.n_faces,
        "n_source_vertices": shape.n_source_vertices,
        "digest": shape_digest(shape),
    }
    if mode == "reference":
        src = Path(shape.source)
        if not src.is_file():
            raise InputError(
                shape.source,
                f"shape {shape.name!r} has no file to refer to; save the session with the "
                "meshes embedded",
            )
        src = src.resolve()
        entry.update(mode="reference", path=str(src), relative=_relative(src, folder))
        entry["sha256"] = file_sha256(src)
        return entry
    entry["mode"] = "embed"
    base = f"meshes/{key}/"
    w.add(base + "vertices.npy", shape.vertices, np.float64)
    w.add(base + "faces.npy", shape.faces, np.int64)
    w.add(base + "vertex_ids.npy", shape.vertex_ids, np.int64)
    w.add(base + "file_to_vertex.npy", shape.file_to_vertex, np.int64)
    entry["point_normals"] = shape.point_normals is not None
    if shape.point_normals is not None:
        w.add(base + "point_normals.npy", shape.point_normals, np.float64)
    return entry


def _gt_entry(w: _Writer, i: int, gt: GroundTruth | None) -> dict | None:
    if gt is None:
        return None
    base = f"gt/part_{i}/"
    w.add(base + "vertex_map.npy", gt.vertex_map, np.int64)
    bary = gt.bary_faces is not None
    if bary:
        w.add(base + "bary_faces.npy", gt.bary_faces, np.int64)
        w.add(base + "bary_weights.npy", gt.bary_weights, np.float64)
    return {"source": gt.source, "barycentric": bary}


def _evaluation_entry(w: _Writer, session: Session) -> dict | None:
    if session.report is None:
        return None
    errors = session.errors or [None] * len(session.parts)
    has = []
    for i, e in enumerate(errors):
        has.append(e is not None)
        if e is not None:
            w.add(f"evaluation/errors_{i}.npy", e, np.float64)
    if session.thresholds is not None:
        w.add("evaluation/thresholds.npy", session.thresholds, np.float64)
    return {"report": session.report, "errors": has, "thresholds": session.thresholds is not None}


def _timeline_entry(w: _Writer, frames: list[TimelineFrame], session: Session) -> dict:
    etas = [f.eta for f in frames if f.eta is not None]
    maps = [f.p2p for f in frames if f.p2p is not None]
    out, n_eta, n_map = [], 0, 0
    for f in frames:
        item: dict[str, Any] = {"stage": f.stage, "label": f.label, "eta_ref": f.eta_ref}
        item["eta"] = n_eta if f.eta is not None else None
        item["map"] = n_map if f.p2p is not None else None
        n_eta += f.eta is not None
        n_map += f.p2p is not None
        out.append(item)
    if etas:
        w.add("timeline/eta.npy", np.stack(etas), np.float16)
    for i in range(len(session.parts)):
        if maps:
            w.add(f"timeline/p2p_{i}.npy", np.stack([m[i] for m in maps]), np.int32)
    return {"frames": out, "n_eta": n_eta, "n_map": n_map}


# ---- reading -------------------------------------------------------------------------------


def _manifest(r: ArchiveReader) -> dict:
    data = r.read_bytes(MANIFEST, MAX_MANIFEST_BYTES)
    try:
        manifest = json.loads(data.decode("utf-8"), object_hook=from_json_hook)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        r.fail(f"{MANIFEST} is not valid JSON ({exc})")
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        r.fail("is not an spfc session (its manifest names no 'spfc-session' format)")
    version = manifest.get("version")
    if not isinstance(version, int) or isinstance(version, bool):
        r.fail("manifest: 'version' must be an integer")
    if version > VERSION:
        r.fail(
            f"was written by a newer spfc (session format {version}); this version reads "
            f"format {VERSION}: update spfc"
        )
    return manifest


def read_session(path: str | Path) -> Session:
    """Read a session file written by :func:`write_session`.

    Referenced shapes are read from their files (the path relative to the session first,
    then the absolute path) and must have the recorded content hash.

    Raises
    ------
    InputError
        For a file that is missing, not a session, damaged, hostile (unsafe member paths,
        huge declared sizes, pickled arrays, arrays whose dtype, shape or values do not fit
        the shapes), or whose referenced mesh is missing or changed. The message names the
        file and the problem. Nothing in the file is ever executed.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(p, "no such session file" if not p.exists() else "is not a file")
    try:
        with zipfile.ZipFile(p) as zf:
            return _read(ArchiveReader(p, zf))
    except InputError:
        raise
    except zipfile.BadZipFile as exc:
        raise InputError(p, f"is not a session file (not a readable zip archive: {exc})") from None
    except (zlib.error, EOFError) as exc:
        raise InputError(p, f"is damaged (a member cannot be decompressed: {exc})") from None
    except UnicodeDecodeError as exc:  # zipfile decodes the member names it lists
        raise InputError(p, f"is damaged (a member name is not valid UTF-8: {exc})") from None
    except NotImplementedError as exc:
        raise InputError(p, f"uses an unsupported zip feature ({exc})") from None
    except RuntimeError as exc:  # encrypted members
        raise InputError(p, f"cannot be read ({exc})") from None
    except OSError as exc:
        raise InputError(p, f"cannot be read ({exc.strerror or exc})") from None
    except MemoryError:
        raise InputError(p, "is too large to read into memory") from None
    except Exception as exc:  # noqa: BLE001 - last resort: a damaged file never crashes the app
        raise InputError(
            p, f"cannot be read ({_UNEXPECTED} {type(exc).__name__}: {exc}); is it damaged?"
        ) from None


def _read(r: ArchiveReader) -> Session:
    manifest = _manifest(r)
    n_parts = _get(r, manifest, "n_parts", int, "manifest")
    meshes = _get(r, manifest, "meshes", dict, "manifest")
    if n_parts < 1 or n_parts > 10_000:
        r.fail(f"manifest: 'n_parts' must be between 1 and 10000, got {n_parts}")
    keys = ["full", *[f"part_{i}" for i in range(n_parts)]]
    shapes = [_read_mesh(r, key, _get(r, meshes, key, dict, "meshes")) for key in keys]
    full, parts = shapes[0], shapes[1:]
    gt_list = _get(r, manifest, "ground_truth", list, "manifest")
    if len(gt_list) != n_parts:
        r.fail(f"manifest: 'ground_truth' has {len(gt_list)} entries for {n_parts} parts")
    gts = [_read_gt(r, i, e, full, parts[i]) for i, e in enumerate(gt_list)]
    session = Session(full=full, parts=parts, gts=gts)
    config = _get(r, manifest, "config", dict, "manifest", optional=True)
    if config is not None:
        session.config = MatchConfig.from_dict(config, f"{r.path} (config)")
    result = _get(r, manifest, "result", dict, "manifest", optional=True)
    if result is not None:
        session.result = _read_result(r, result, full, parts)
    evaluation = _get(r, manifest, "evaluation", dict, "manifest", optional=True)
    if evaluation is not None:
        if session.result is None:
            r.fail("manifest: an evaluation without a result")
        _read_evaluation(r, evaluation, session)
    timeline = _get(r, manifest, "timeline", dict, "manifest", optional=True)
    if timeline is not None:
        session.timeline = _read_timeline(r, timeline, full, parts)
    m, n = n_parts, full.n_vertices
    if _get(r, manifest, "pins", str, "manifest", optional=True) is not None:
        pins = r.array("pins.npy", _INT_KINDS, (None, 3), "pins").astype(np.int64)
        _check_range(r, pins[:, 0], 0, m, "pins (part)")
        for i in np.unique(pins[:, 0]):
            _check_range(r, pins[pins[:, 0] == i, 1], 0, parts[i].n_vertices, "pins (part vertex)")
        _check_range(r, pins[:, 2], 0, n, "pins (full vertex)")
        session.pins = pins
    if _get(r, manifest, "hints", str, "manifest", optional=True) is not None:
        session.hints = r.array("hints.npy", _BOOL_KINDS, (m, n), "hints")
    if _get(r, manifest, "hints_null", str, "manifest", optional=True) is not None:
        session.hints_null = r.array("hints_null.npy", _BOOL_KINDS, (n,), "hints_null")
    session.app = _get(r, manifest, "app", dict, "manifest", optional=True) or {}
    notes = _get(r, manifest, "notes", list, "manifest", optional=True) or []
    session.notes = [str(x) for x in notes if isinstance(x, str)]
    return session


def _read_mesh(r: ArchiveReader, key: str, entry: dict) -> Shape:
    where = f"meshes.{key}"
    name = _get(r, entry, "name", str, where)
    source = _get(r, entry, "source", str, where)
    mode = _get(r, entry, "mode", str, where)
    n = _get(r, entry, "n_vertices", int, where)
    n_faces = _get(r, entry, "n_faces", int, where)
    if mode == "reference":
        shape = _read_referenced(r, key, entry, name)
    elif mode == "embed":
        base = f"meshes/{key}/"
        what = f"mesh {name!r} ({key})"
        verts = r.array(base + "vertices.npy", _FLOAT_KINDS, (n, 3), f"{what} vertices")
        _check_finite(r, verts, f"{what} vertices")
        faces = r.array(base + "faces.npy", _INT_KINDS, (n_faces, 3), f"{what} faces")
        _check_range(r, faces, 0, n, f"{what} faces")
        ids = r.array(base + "vertex_ids.npy", _INT_KINDS, (n,), f"{what} vertex_ids")
        f2v = r.array(base + "file_to_vertex.npy", _INT_KINDS, (None,), f"{what} file_to_vertex")
        _check_range(r, ids, 0, max(len(f2v), 1), f"{what} vertex_ids")
        _check_range(r, f2v, -1, n, f"{what} file_to_vertex")
        normals = None
        if entry.get("point_normals") is True:
            normals = r.array(base + "point_normals.npy", _FLOAT_KINDS, (n, 3), f"{what} normals")
            _check_finite(r, normals, f"{what} normals")
        n_src = _get(r, entry, "n_source_vertices", int, where, optional=True)
        if n < 1:
            r.fail(f"{what}: has no vertices")
        shape = Shape(
            verts,
            faces,
            name=name,
            source=source,
            vertex_ids=ids,
            n_source_vertices=n_src,
            point_normals=normals,
            file_to_vertex=f2v,
        )
    else:
        r.fail(f"manifest: '{where}.mode' must be 'embed' or 'reference', got {mode!r}")
    if shape.n_vertices != n or shape.n_faces != n_faces:
        r.fail(f"mesh {name!r} ({key}): has {shape.n_vertices} vertices, the manifest says {n}")
    return shape


def _read_referenced(r: ArchiveReader, key: str, entry: dict, name: str) -> Shape:
    from .meshio import load_mesh

    where = f"meshes.{key}"
    absolute = _get(r, entry, "path", str, where)
    relative = _get(r, entry, "relative", str, where, optional=True)
    sha = _get(r, entry, "sha256", str, where)
    digest = _get(r, entry, "digest", str, where)
    candidates = []
    if relative is not None:
        candidates.append((r.path.resolve().parent / relative).resolve())
    candidates.append(Path(absolute))
    existing = [c for c in dict.fromkeys(candidates) if c.is_file()]
    if not existing:
        r.fail(
            f"the mesh file {absolute} of {name!r} is missing; the session refers to it (put "
            "it back, or open a session saved with embedded meshes)"
        )
    for candidate in existing:
        if file_sha256(candidate) == sha:
            break
    else:
        r.fail(
            f"the mesh file {existing[0]} of {name!r} changed since the session was saved (its "
            "content hash differs); the session's result belongs to the old mesh, so it is not "
            "shown: restore that file, or open the new mesh as a new problem"
        )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            shape = load_mesh(candidate)
    except InputError as exc:
        r.fail(f"the mesh file of {name!r} cannot be read: {exc}")
    if shape_digest(shape) != digest:
        r.fail(
            f"the mesh file {candidate} of {name!r} loads differently than when the session "
            "was saved; its result is not shown"
        )
    return shape


def _read_gt(r: ArchiveReader, i: int, entry: Any, full: Shape, part: Shape) -> GroundTruth | None:
    if entry is None:
        return None
    where = f"ground_truth[{i}]"
    source = _get(r, entry, "source", str, where)
    base, what = f"gt/part_{i}/", f"ground truth of {part.name!r}"
    vm = r.array(base + "vertex_map.npy", _INT_KINDS, (part.n_vertices,), what)
    _check_range(r, vm, -1, full.n_vertices, what)
    bf = bw = None
    if _get(r, entry, "barycentric", bool, where):
        bf = r.array(base + "bary_faces.npy", _INT_KINDS, (part.n_vertices,), what + " faces")
        _check_range(r, bf, -1, max(full.n_faces, 1), what + " faces")
        bw = r.array(base + "bary_weights.npy", _FLOAT_KINDS, (part.n_vertices, 3), what)
        _check_finite(r, bw, what + " weights")
    return GroundTruth(vm.astype(np.int64), bf, bw, source=source)


def _read_evaluation(r: ArchiveReader, entry: dict, session: Session) -> None:
    parts = session.parts
    report = _get(r, entry, "report", dict, "evaluation")
    rows = _get(r, report, "parts", list, "evaluation.report")
    if len(rows) != len(parts):
        r.fail(f"manifest: the evaluation has {len(rows)} parts, the session {len(parts)}")
    has = _get(r, entry, "errors", list, "evaluation")
    if len(has) != len(parts) or not all(isinstance(h, bool) for h in has):
        r.fail("manifest: 'evaluation.errors' must be one true/false per part")
    thresholds = None
    if _get(r, entry, "thresholds", bool, "evaluation"):
        thresholds = r.array("evaluation/thresholds.npy", _FLOAT_KINDS, (None,), "thresholds")
        _check_finite(r, thresholds, "thresholds")
    for i, row in enumerate(rows):
        where = f"evaluation.report.parts[{i}]"
        iou = _get(r, row, "iou", (int, float), where, optional=True)
        curve = _get(r, row, "curve", list, where, optional=True)
        if curve is not None:
            if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in curve):
                r.fail(f"manifest: '{where}.curve' must hold numbers")
            if thresholds is not None and len(curve) != len(thresholds):
                r.fail(
                    f"manifest: '{where}.curve' has {len(curve)} points for "
                    f"{len(thresholds)} thresholds"
                )
        if has[i] and (iou is None or curve is None):
            r.fail(f"manifest: '{where}' lacks 'iou' or 'curve'")
    errors = [
        r.array(
            f"evaluation/errors_{i}.npy", _FLOAT_KINDS, (p.n_vertices,), f"errors of {p.name!r}"
        ).astype(np.float64)
        if h
        else None
        for i, (p, h) in enumerate(zip(parts, has, strict=True))
    ]
    session.report, session.errors, session.thresholds = report, errors, thresholds


def _read_timeline(
    r: ArchiveReader, entry: dict, full: Shape, parts: list[Shape]
) -> list[TimelineFrame]:
    items = _get(r, entry, "frames", list, "timeline")
    n_eta = _get(r, entry, "n_eta", int, "timeline")
    n_map = _get(r, entry, "n_map", int, "timeline")
    if len(items) != n_eta + n_map or n_eta < 0 or n_map < 0:
        r.fail("manifest: the timeline's frame counts do not add up")
    m, n = len(parts), full.n_vertices
    etas = (
        _check_finite(
            r,
            r.array("timeline/eta.npy", _FLOAT_KINDS, (n_eta, m + 1, n), "timeline η"),
            "timeline η",
        ).astype(np.float16)
        if n_eta
        else None
    )
    maps = []
    if n_map:
        for i, p in enumerate(parts):
            arr = r.array(
                f"timeline/p2p_{i}.npy",
                _INT_KINDS,
                (n_map, p.n_vertices),
                f"timeline maps of {p.name!r}",
            )
            maps.append(
                _check_range(r, arr, -1, n, f"timeline maps of {p.name!r}").astype(np.int32)
            )
    frames: list[TimelineFrame] = []
    seen_eta, seen_map = 0, 0
    for k, item in enumerate(items):
        where = f"timeline.frames[{k}]"
        e = _get(r, item, "eta", int, where, optional=True)
        mp = _get(r, item, "map", int, where, optional=True)
        ref = _get(r, item, "eta_ref", int, where)
        if (e is None) == (mp is None):
            r.fail(f"manifest: '{where}' must be an η frame or a map frame")
        if e is not None and e != seen_eta or mp is not None and mp != seen_map:
            r.fail(f"manifest: '{where}' is out of order")
        if not -1 <= ref < k or (ref >= 0 and frames[ref].eta is None):
            r.fail(f"manifest: '{where}.eta_ref' = {ref} is not an earlier η frame")
        frame = TimelineFrame(
            stage=_get(r, item, "stage", str, where),
            label=_get(r, item, "label", str, where),
            eta=None if e is None else etas[e],
            p2p=None if mp is None else [a[mp] for a in maps],
            eta_ref=ref if mp is not None else -1,
        )
        seen_eta += e is not None
        seen_map += mp is not None
        frames.append(frame)
    return frames
