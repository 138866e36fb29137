"""Correspondence files: writing a :class:`~spfc_core.pipeline.MatchResult` to disk.

One function, :func:`export_result`, writes everything a run produces; the ``spfc match``
command and the GUI's *File ▸ Export correspondences* both call it.

Files written into ``outdir``
-----------------------------
``<part>.map``
    One line per vertex of the part's **file**: the 0-based index of the matched vertex in the
    full shape's **file** (``full.to_file_index``), ``-1`` = no match (also for file vertices
    the loader removed; every file vertex of a merged group of coincident vertices gets the
    group's match, and a merged full vertex is written as its lowest file index). Readable by
    :func:`spfc_core.datasets.read_map` and
    :func:`spfc_core.datasets.load_ground_truth`. ``<part>`` is the part's name (its file name
    without mesh suffixes, Unicode and spaces kept; see :func:`part_file_stems`), made unique.
``result.npz``
    Arrays in the loaded shapes' indices (see :func:`read_result`): ``part_names`` (m,),
    ``p2p_<i>`` / ``p2p_solver_<i>`` (n_i,) int64, ``C_<i>`` (k, k), ``Q_<i>`` (k, r_i),
    ``eta`` (m + 1, n_full) float32 (row 0 = null segment, row i = part i), ``r`` (m,) int64,
    ``labels`` (n_full,) int64, ``scale`` (), ``full_vertex_ids`` (n_full,) and
    ``part_vertex_ids_<i>`` (n_i,) (file index of every loaded vertex), ``full_file_to_vertex``
    (n_full_file,) (loaded vertex of every vertex of the full shape's file, ``-1`` = removed:
    ``eta[:, full_file_to_vertex]`` is per file vertex; :func:`read_result` gives it as
    ``eta_file`` / ``labels_file``). Parts are numbered ``i = 1 .. m`` like the labels.
``segmentation.ply``
    The full shape (loaded vertices and faces) with a per-vertex ``label`` (0 = null, i = part
    i) and ``red``/``green``/``blue`` uchar colours; binary little-endian PLY that trimesh and
    MeshLab read. A point-cloud full shape is written per input point, in file order (merged
    coincident points each get their twin's label). See :func:`write_segmentation_ply` and
    :func:`read_segmentation_ply`.
``report.json``
    ``parameters`` (``MatchConfig.to_dict()``), ``versions``, ``timings`` (seconds per stage),
    ``parts`` (name, vertices, file) and, when ground truth is given, ``evaluation``
    (:func:`spfc_core.evaluate.evaluate_result`), and ``working_resolution`` (input and working
    vertex counts) when the match ran on decimated meshes, and ``pins`` (the pins the match
    used: ``{part, part_vertex, full_vertex}``, part by name, file vertex order), and ``hints``
    (the region hints: ``{"here": [{part, full_vertices}], "none": [...]}``). Non-finite
    numbers are written as ``null``.

Output folder
-------------
An output folder holds exactly one run. :func:`export_result` writes into a new or empty
folder; a folder that holds an earlier spfc run (its ``report.json`` and only files a run
writes) is replaced **as a whole** with ``overwrite=True`` (``spfc match --overwrite``), and
refused otherwise; a folder holding anything else is always refused, so no other file is ever
lost (see :func:`check_output_folder`).

Atomicity
---------
Every file is first written into a temporary folder next to ``outdir``; only when all files
are written does that folder take the place of ``outdir``, by renames (the old folder is moved
aside, the new one moved in, then the old one deleted). If anything fails before (an
exception, a full disk, Ctrl-C), ``outdir`` is left exactly as it was and the temporary folder
is removed: a failed export never leaves half a file, a partial set of new files, or new files
mixed with an earlier run's.
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
import shutil
import struct
import sys
import tempfile
import unicodedata
import uuid
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .errors import InputError, MeshError
from .fileio import _umask, atomic_write_bytes, atomic_write_path  # noqa: F401 (re-exported)
from .plyio import read_ply_elements

if TYPE_CHECKING:
    from .datasets import GroundTruth
    from .evaluate import GeodesicEvaluator
    from .mesh import Shape
    from .pipeline import MatchResult

__all__ = [
    "DEFAULT_PALETTE",
    "atomic_write_bytes",
    "atomic_write_json",
    "check_output_folder",
    "export_result",
    "holds_run",
    "label_colors",
    "part_file_stems",
    "read_result",
    "read_segmentation_ply",
    "safe_file_stem",
    "package_versions",
    "write_map_file_indices",
    "write_segmentation_ply",
]

#: Colour of label 0 (null segment) followed by the part colours (matplotlib ``tab10``).
DEFAULT_PALETTE: NDArray[np.uint8] = np.array(
    [
        [190, 190, 190],
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ],
    dtype=np.uint8,
)


# --------------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------------


def _jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, paths and non-finite floats (→ ``None``) for JSON."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def atomic_write_json(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented, strict JSON (NaN/inf → ``null``) atomically."""
    text = json.dumps(_jsonable(obj), indent=2, allow_nan=False, ensure_ascii=False) + "\n"
    atomic_write_bytes(path, text.encode("utf-8"))


def package_versions() -> dict[str, str]:
    """Versions of python, the platform, numpy, scipy, spfc and the other core dependencies."""
    import scipy

    from . import __version__

    out = {
        "spfc": __version__,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
    }
    for mod in ("trimesh", "potpourri3d", "faiss", "numba"):
        try:
            out[mod] = str(__import__(mod).__version__)
        except Exception:  # pragma: no cover - optional information only
            continue
    return out


#: Characters that no file name may hold on Linux, macOS or Windows: path separators, NUL and
#: the other control characters, and Windows' reserved ``<>:"|?*``.
_INVALID_FILENAME_CHARS = re.compile(r'[\x00-\x1f\x7f/\\<>:"|?*]+')

#: Names Windows reserves for devices, with any extension.
_WINDOWS_RESERVED = {"CON", "PRN", "AUX", "NUL"} | {
    f"{d}{i}" for d in ("COM", "LPT") for i in range(1, 10)
}

#: Longest stem in UTF-8 bytes: file names are limited to 255 bytes, and ``_<k>.map`` follows.
_MAX_STEM_BYTES = 200


def safe_file_stem(name: str, fallback: str = "part") -> str:
    """A file stem for ``name`` that is valid on every common file system.

    Only what no file name may hold is replaced by ``_`` (path separators, NUL, control
    characters, Windows' ``<>:"|?*``); Unicode letters, spaces and punctuation are kept
    (NFC-normalised). Leading and trailing dots and spaces are removed, Windows device names get
    a ``_`` appended, and the stem is cut to 200 UTF-8 bytes. ``fallback`` when nothing is left.
    """
    s = unicodedata.normalize("NFC", str(name))
    s = _INVALID_FILENAME_CHARS.sub("_", s).strip(" .")
    if s.split(".", 1)[0].upper() in _WINDOWS_RESERVED:
        s += "_"
    raw = s.encode("utf-8")
    if len(raw) > _MAX_STEM_BYTES:
        s = raw[:_MAX_STEM_BYTES].decode("utf-8", errors="ignore").rstrip(" .")
    return s or fallback


def part_file_stems(parts: Sequence[Shape]) -> list[str]:
    """File stems used for the parts' ``.map`` files: their names, made safe and unique.

    Names keep Unicode and spaces (:func:`safe_file_stem`). ``result``, ``report`` and
    ``segmentation`` are avoided (they name the other outputs); repeated names (compared
    case-insensitively, as on macOS and Windows) get ``_2``, ``_3``, ... appended.
    """
    used = {"result", "report", "segmentation"}
    out = []
    for p in parts:
        base = safe_file_stem(p.name)
        stem, k = base, 2
        while stem.casefold() in used:
            stem, k = f"{base}_{k}", k + 1
        used.add(stem.casefold())
        out.append(stem)
    return out


def _file_rows(part: Shape) -> int:
    from .datasets import file_vertex_count

    return int(file_vertex_count(part))


def map_in_file_indices(full: Shape, part: Shape, p2p: NDArray) -> NDArray[np.int64]:
    """A part → full map in file indices, one row per vertex of the part's file.

    Parameters
    ----------
    full, part : Shape
    p2p : (part.n_vertices,) int array
        Map in the loaded shapes' indices (``-1`` = none).

    Returns
    -------
    (n_file_part,) int64 ndarray
        Row ``r`` holds ``full.to_file_index(p2p)`` of the part vertex that file vertex ``r``
        became (``part.file_to_vertex``): every file vertex of a merged group gets its group's
        match; ``-1`` on rows of file vertices the loader removed. The full shape's indices
        are file indices; a merged full vertex is written as its representative (its lowest
        file index).
    """
    p2p = np.asarray(p2p, dtype=np.int64)
    if p2p.shape != (part.n_vertices,):
        raise InputError(
            part.source,
            f"point map has shape {p2p.shape}, expected "
            f"({part.n_vertices},) for part {part.name!r}",
        )
    out = -np.ones(_file_rows(part), dtype=np.int64)
    table = part.file_to_vertex[: len(out)]
    rows = np.flatnonzero(table >= 0)
    out[rows] = full.to_file_index(p2p)[table[rows]]
    return out


def write_map_file_indices(path: str | Path, full: Shape, part: Shape, p2p: NDArray) -> None:
    """Write a part's point map as a ``.map`` file in file indices (atomic).

    See :func:`map_in_file_indices` for the rows.
    """
    m = map_in_file_indices(full, part, p2p)
    atomic_write_bytes(path, ("\n".join(map(str, m.tolist())) + "\n").encode("ascii"))


# --------------------------------------------------------------------------------------------
# Segmentation PLY
# --------------------------------------------------------------------------------------------


def label_colors(labels: NDArray, palette: NDArray | None = None) -> NDArray[np.uint8]:
    """Per-vertex RGB colours from integer labels and a palette (cycled when too short).

    Returns
    -------
    (n, 3) uint8 ndarray
    """
    lab = np.asarray(labels, dtype=np.int64)
    pal = DEFAULT_PALETTE if palette is None else np.asarray(palette)
    if pal.ndim != 2 or pal.shape[1] != 3 or len(pal) == 0:
        raise InputError("colors", f"palette must be an (L, 3) array, got shape {pal.shape}")
    pal = _as_uint8_colors(pal)
    if len(pal) > 1:
        idx = np.where(lab <= 0, 0, 1 + (lab - 1) % (len(pal) - 1))
    else:
        idx = np.zeros_like(lab)
    return pal[idx]


def _as_uint8_colors(c: NDArray) -> NDArray[np.uint8]:
    c = np.asarray(c)
    if np.issubdtype(c.dtype, np.floating):
        if not np.isfinite(c).all():
            raise InputError("colors", "contain NaN or inf")
        if c.max(initial=0) <= 1.0:
            c = np.round(c * 255)
    return np.clip(c, 0, 255).astype(np.uint8)


def write_segmentation_ply(
    path: str | Path, full: Shape, labels: NDArray, colors: NDArray | None = None
) -> None:
    """Write the full shape with per-vertex labels and colours as binary PLY (atomic).

    Parameters
    ----------
    path : str or Path
    full : Shape
        Its loaded vertices and faces are written (vertex ``v`` of the file is ``full``'s
        vertex ``v``).
    labels : (n_full,) int array
        0 = null segment, i = part i.
    colors : array, optional
        ``(n_full, 3)`` per-vertex colours, or an ``(L, 3)`` palette indexed by label (label 0
        = first row; cycled for labels ≥ L), uint8 or floats in [0, 1]. Default
        :data:`DEFAULT_PALETTE`. An ``(n_full, 3)`` array is always taken per vertex.

    Notes
    -----
    Vertex element: ``float x, y, z``, ``int label``, ``uchar red, green, blue``; face
    element: ``list uchar int vertex_indices`` (none for a point cloud: a PLY point cloud).
    A point cloud is written per point of its file, in file order, when every file point was
    kept (the readers only merge coincident points: each copy gets its twin's label and
    colour), so the PLY lines up with the input cloud.
    """
    lab = np.asarray(labels)
    n = full.n_vertices
    if lab.shape != (n,) or (lab.size and not np.issubdtype(lab.dtype, np.integer)):
        raise InputError(path, f"labels must be ({n},) integers, got {lab.dtype} {lab.shape}")
    if colors is not None and np.shape(colors) == (n, 3):
        rgb = _as_uint8_colors(np.asarray(colors))
    else:
        rgb = label_colors(lab, colors)
    points = full.vertices
    table = full.file_to_vertex
    if full.is_point_cloud and len(table) and np.all(table >= 0):
        points, lab, rgb = points[table], lab[table], rgb[table]
        n = len(table)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by spfc\n"
        f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
        "property int label\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
        + (
            ""
            if full.is_point_cloud
            else f"element face {full.n_faces}\nproperty list uchar int vertex_indices\n"
        )
        + "end_header\n"
    ).encode("ascii")
    vdt = np.dtype(
        [
            ("x", "<f4"),
            ("y", "<f4"),
            ("z", "<f4"),
            ("label", "<i4"),
            ("red", "u1"),
            ("green", "u1"),
            ("blue", "u1"),
        ]
    )
    vert = np.empty(n, dtype=vdt)
    for j, c in enumerate("xyz"):
        vert[c] = points[:, j]
    vert["label"] = lab
    vert["red"], vert["green"], vert["blue"] = rgb[:, 0], rgb[:, 1], rgb[:, 2]
    fdt = np.dtype([("n", "u1"), ("v", "<i4", (3,))])
    face = np.empty(full.n_faces, dtype=fdt)
    face["n"] = 3
    face["v"] = full.faces

    def _write(fh: Any) -> None:
        fh.write(header)
        fh.write(vert.tobytes())
        fh.write(face.tobytes())

    atomic_write_bytes(path, _write)


def read_segmentation_ply(
    path: str | Path,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64], NDArray[np.uint8]]:
    """Read a segmentation PLY (as written by :func:`write_segmentation_ply`).

    ASCII and binary (little/big-endian) PLY with a ``vertex`` element holding ``x, y, z``,
    ``label`` and ``red, green, blue``, and a ``face`` element of vertex-index lists, are read.

    Returns
    -------
    vertices : (n, 3) float64 ndarray
    faces : (f, 3) int64 ndarray
        Polygons are fan-triangulated.
    labels : (n,) int64 ndarray
    colors : (n, 3) uint8 ndarray
        Zeros when the file has no colours.

    Raises
    ------
    MeshError
        Missing file, not a PLY file, truncated data, no ``label`` property, or indices out
        of range; the message names the file and the problem.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise MeshError(p, f"cannot read file ({exc.strerror or exc})") from None
    try:
        return _parse_ply(data, p)
    except MeshError:
        raise
    except (ValueError, IndexError, KeyError, struct.error, UnicodeDecodeError) as exc:
        raise MeshError(p, f"malformed PLY file ({type(exc).__name__}: {exc})") from None


def _parse_ply(data: bytes, p: Path):
    values = read_ply_elements(data, p)
    if "vertex" not in values:
        raise MeshError(p, "PLY file has no vertex element")
    v = values["vertex"]
    for key in ("x", "y", "z", "label"):
        if key not in v:
            raise MeshError(p, f"PLY vertex element has no {key!r} property")
    verts = np.c_[np.asarray(v["x"], float), np.asarray(v["y"], float), np.asarray(v["z"], float)]
    labels = np.asarray(v["label"], dtype=np.float64)
    if not np.all(labels == np.round(labels)):
        raise MeshError(p, "vertex labels are not integers")
    labels = labels.astype(np.int64)
    n = len(verts)
    if all(c in v for c in ("red", "green", "blue")):
        colors = np.c_[v["red"], v["green"], v["blue"]].astype(np.uint8)
    else:
        colors = np.zeros((n, 3), dtype=np.uint8)
    tris: list[list[int]] = []
    f = values.get("face", {})
    lists = f.get("vertex_indices", f.get("vertex_index", []))
    for poly in lists:
        poly = list(poly)
        if len(poly) < 3:
            raise MeshError(p, f"a face has only {len(poly)} vertices")
        tris += [[poly[0], poly[j], poly[j + 1]] for j in range(1, len(poly) - 1)]
    faces = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    if faces.size and (faces.min() < 0 or faces.max() >= n):
        raise MeshError(p, f"face vertex indices outside [0, {n - 1}]")
    return verts, faces, labels, colors


# --------------------------------------------------------------------------------------------
# Result arrays
# --------------------------------------------------------------------------------------------


def _result_arrays(full: Shape, parts: Sequence[Shape], result: MatchResult) -> dict[str, Any]:
    arrays: dict[str, Any] = {
        "part_names": np.array([p.name for p in parts]),
        "eta": np.asarray(result.etas, dtype=np.float32),
        "labels": np.asarray(result.labels, dtype=np.int64),
        "r": np.array([int(pr.r) for pr in result.parts], dtype=np.int64),
        "scale": np.float64(result.scale),
        "full_vertex_ids": np.asarray(full.vertex_ids, dtype=np.int64),
        "full_file_to_vertex": np.asarray(full.file_to_vertex, dtype=np.int64),
    }
    for i, (part, pr) in enumerate(zip(parts, result.parts, strict=True), start=1):
        arrays[f"p2p_{i}"] = np.asarray(pr.p2p, dtype=np.int64)
        arrays[f"p2p_solver_{i}"] = np.asarray(pr.p2p_solver, dtype=np.int64)
        arrays[f"C_{i}"] = np.asarray(pr.C, dtype=np.float64)
        arrays[f"Q_{i}"] = np.asarray(pr.Q, dtype=np.float64)
        arrays[f"part_vertex_ids_{i}"] = np.asarray(part.vertex_ids, dtype=np.int64)
    return arrays


def read_result(path: str | Path) -> dict[str, Any]:
    """Read a ``result.npz`` written by :func:`export_result`.

    Returns
    -------
    dict
        ``part_names`` (list of str), ``p2p`` / ``p2p_solver`` / ``C`` / ``Q`` /
        ``part_vertex_ids`` (lists over parts), ``eta`` (m + 1, n_full), ``r`` (m,),
        ``labels`` (n_full,), ``scale`` (float), ``full_vertex_ids``, and per vertex of the
        full shape's file (when the file records ``full_file_to_vertex``): ``eta_file``
        (m + 1, n_full_file) (NaN for removed vertices) and ``labels_file`` (n_full_file,)
        (``-1`` for removed vertices).

    Raises
    ------
    InputError
        When the file cannot be read or lacks an array.
    """
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as exc:
        raise InputError(p, f"cannot read result file ({exc})") from None
    try:
        m = len(data["part_names"])
        out: dict[str, Any] = {
            "part_names": [str(s) for s in data["part_names"]],
            "eta": data["eta"],
            "r": data["r"],
            "labels": data["labels"],
            "scale": float(data["scale"]),
            "full_vertex_ids": data["full_vertex_ids"],
        }
        for key in ("p2p", "p2p_solver", "C", "Q", "part_vertex_ids"):
            out[key] = [data[f"{key}_{i}"] for i in range(1, m + 1)]
        if "full_file_to_vertex" in data:
            table = data["full_file_to_vertex"]
            kept = table >= 0
            rows = np.clip(table, 0, None)
            out["eta_file"] = np.where(kept[None], data["eta"][:, rows], np.nan)
            out["labels_file"] = np.where(kept, data["labels"][rows], -1)
    except KeyError as exc:
        raise InputError(p, f"not an spfc result file: array {exc} is missing") from None
    return out


# --------------------------------------------------------------------------------------------
# Export
# --------------------------------------------------------------------------------------------


def export_result(
    outdir: str | Path,
    full: Shape,
    parts: Sequence[Shape],
    result: MatchResult,
    gts: Sequence[GroundTruth | NDArray] | None = None,
    *,
    evaluation: dict[str, Any] | None = None,
    report_extra: dict[str, Any] | None = None,
    colors: NDArray | None = None,
    evaluator: GeodesicEvaluator | None = None,
    overwrite: bool = False,
) -> dict[str, Path]:
    """Write the correspondence files of one match into ``outdir`` (see the module docstring).

    Parameters
    ----------
    outdir : str or Path
        Output folder: new (created with its parents) or empty, or, with ``overwrite``, an
        earlier run's folder, which is replaced as a whole (:func:`check_output_folder`).
    full : Shape
        The full shape the result was computed on (file units, as loaded).
    parts : list of Shape
        The parts, in the order given to :func:`spfc_core.pipeline.match`.
    result : MatchResult
    gts : list of GroundTruth or (n_i,) int arrays, optional
        Ground truth per part (loaded indices); adds ``evaluation`` to ``report.json``.
    evaluation : dict, optional
        A precomputed :func:`spfc_core.evaluate.evaluate_result` (then ``gts`` is not re-evaluated).
    report_extra : dict, optional
        Merged into ``report.json`` at the top level (e.g. ``command``, ``inputs``,
        ``timings`` entries of the caller, which are merged into ``timings``).
    colors : array, optional
        Palette or per-vertex colours of ``segmentation.ply``
        (see :func:`write_segmentation_ply`).
    evaluator : GeodesicEvaluator, optional
        Reused for the evaluation.
    overwrite : bool
        Replace a folder that holds an earlier spfc run.

    Returns
    -------
    dict of str to Path
        Final paths: ``"map_1"`` … ``"map_m"`` (the parts' ``.map`` files, in part order),
        ``"result"``, ``"segmentation"`` and ``"report"``.

    Raises
    ------
    InputError
        Mismatched inputs (number of parts, map lengths), a folder that is not empty (and not
        an earlier run with ``overwrite``) or an unwritable folder; nothing in ``outdir`` has
        changed then. Other exceptions (including ``KeyboardInterrupt``) also
        leave ``outdir`` as it was.
    """
    out = Path(outdir)
    if len(parts) != len(result.parts):
        raise InputError(
            "parts", f"{len(parts)} parts given but the result has {len(result.parts)}"
        )
    for part, pr in zip(parts, result.parts, strict=True):
        if np.shape(pr.p2p) != (part.n_vertices,):
            raise InputError(
                part.source,
                f"result map has {np.size(pr.p2p)} entries but part "
                f"{part.name!r} has {part.n_vertices} vertices",
            )
    if np.shape(result.labels) != (full.n_vertices,):
        raise InputError(
            full.source,
            f"result labels have shape {np.shape(result.labels)} "
            f"but the full shape has {full.n_vertices} vertices",
        )
    check_output_folder(out, overwrite)
    if gts is not None and evaluation is None:
        from .evaluate import evaluate_result

        evaluation = evaluate_result(full, parts, result, gts, evaluator=evaluator)

    stems = part_file_stems(parts)
    report: dict[str, Any] = {
        "spfc_report": 1,
        "full": {"name": full.name, "file": full.source, "vertices": full.n_vertices},
        "parts": [
            {
                "name": p.name,
                "file": p.source,
                "vertices": p.n_vertices,
                "map": f"{s}.map",
                "rank": int(pr.r),
                "confidence": _jsonable(float(pr.confidence)),
                "flagged": bool(pr.flagged),
                "confidence_signals": {k: float(v) for k, v in pr.confidence_signals.items()},
            }
            for p, s, pr in zip(parts, stems, result.parts, strict=True)
        ],
        "parameters": result.config.to_dict(),
        "versions": package_versions(),
        "timings": dict(result.timings),
        "scale": float(result.scale),
    }
    if getattr(result, "working_resolution", None):
        report["working_resolution"] = result.working_resolution
    from .pins import pins_report

    report["pins"] = pins_report(getattr(result, "pins", None) or [], parts)
    from .hints import hints_report

    report["hints"] = hints_report(getattr(result, "hints", None) or [], parts)
    for key, value in (report_extra or {}).items():
        if key == "timings" and isinstance(value, dict):
            report["timings"].update(value)
        else:
            report[key] = value
    if evaluation is not None:
        report["evaluation"] = evaluation

    created = _missing_parents(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.export.", dir=out.parent))
        os.chmod(staging, 0o777 & ~_umask())  # mkdtemp makes 0700; a plain mkdir would not
    except OSError as exc:
        _remove_empty(created)
        raise InputError(out, f"cannot write the output folder ({exc.strerror or exc})") from None

    try:
        for part, pr, stem in zip(parts, result.parts, stems, strict=True):
            write_map_file_indices(staging / f"{stem}.map", full, part, pr.p2p)
        arrays = _result_arrays(full, parts, result)
        atomic_write_bytes(staging / "result.npz", lambda fh: np.savez_compressed(fh, **arrays))
        write_segmentation_ply(staging / "segmentation.ply", full, result.labels, colors)
        atomic_write_json(staging / "report.json", report)
        check_output_folder(out, overwrite)  # it may have changed while we wrote
        _swap_in(staging, out)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        _remove_empty(created)
        raise

    final: dict[str, Path] = {}
    for i, stem in enumerate(stems, start=1):
        final[f"map_{i}"] = out / f"{stem}.map"
    final["result"] = out / "result.npz"
    final["segmentation"] = out / "segmentation.ply"
    final["report"] = out / "report.json"
    return final


# --------------------------------------------------------------------------------------------
# The output folder
# --------------------------------------------------------------------------------------------

#: Names of the files a run writes besides the ``<part>.map`` files.
RUN_FILES = ("result.npz", "segmentation.ply", "report.json")


def _is_run_file(name: str) -> bool:
    return name in RUN_FILES or (name.endswith(".map") and not name.startswith("."))


def holds_run(folder: str | Path) -> bool:
    """True when ``folder`` holds an spfc run and nothing else.

    That is a ``report.json`` written by :func:`export_result` (it has ``spfc_report``) and
    otherwise only files a run writes (``*.map``, ``result.npz``, ``segmentation.ply``).
    """
    d = Path(folder)
    try:
        entries = list(d.iterdir())
        report = json.loads((d / "report.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    if not isinstance(report, dict) or "spfc_report" not in report:
        return False
    return all(e.is_file() and not e.is_symlink() and _is_run_file(e.name) for e in entries)


def check_output_folder(outdir: str | Path, overwrite: bool = False) -> None:
    """Raise :class:`InputError` unless ``outdir`` can take a new run.

    A missing or empty folder is fine. A folder holding an earlier run (:func:`holds_run`) is
    fine with ``overwrite`` (it will be replaced as a whole) and refused without. Any other
    content is refused even with ``overwrite``: replacing the folder would delete files that
    no run wrote.
    """
    out = Path(outdir)
    if not out.exists() and not out.is_symlink():
        return
    if not out.is_dir() or out.is_symlink():
        raise InputError(out, "exists and is not a folder; give a new or empty folder")
    try:
        entries = sorted(e.name for e in out.iterdir())
    except OSError as exc:
        raise InputError(out, f"cannot read the output folder ({exc.strerror or exc})") from None
    if not entries:
        return
    if holds_run(out):
        if overwrite:
            return
        raise InputError(
            out,
            f"holds an earlier spfc run ({len(entries)} files: {_list(entries)}); give a new "
            "or empty folder, or --overwrite (overwrite=True) to replace that run as a whole",
        )
    others = [e for e in entries if not _is_run_file(e)] or entries
    raise InputError(
        out,
        f"is not empty and is not an spfc run folder (it holds {_list(others)}); give a new or "
        "empty folder (--overwrite replaces only an earlier spfc run, never other files)",
    )


def _list(names: list[str], n: int = 3) -> str:
    shown = ", ".join(names[:n])
    return shown + (f" and {len(names) - n} more" if len(names) > n else "")


def _swap_in(staging: Path, out: Path) -> None:
    """Put the complete folder ``staging`` in the place of ``out``, by renames.

    The old ``out`` is moved aside first and moved back if the second rename fails or is
    interrupted, so ``out`` is always either the old or the new folder, never a mix.
    """
    if not out.exists():
        os.rename(staging, out)
        return
    aside = out.parent / f".{out.name}.old.{uuid.uuid4().hex[:12]}"
    os.rename(out, aside)
    try:
        os.rename(staging, out)
    except BaseException:
        os.rename(aside, out)
        raise
    try:
        shutil.rmtree(aside)
    except BaseException:
        shutil.rmtree(aside, ignore_errors=True)
        raise


def _missing_parents(out: Path) -> list[Path]:
    """Parents of ``out`` that do not exist yet, deepest first."""
    missing = []
    for parent in out.absolute().parents:
        if parent.exists():
            break
        missing.append(parent)
    return missing


def _remove_empty(folders: list[Path]) -> None:
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            break
