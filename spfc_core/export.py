"""Correspondence files: writing a :class:`~spfc_core.pipeline.MatchResult` to disk.

One function, :func:`export_result`, writes everything a run produces; the ``spfc match``
command and the GUI's *File ▸ Export correspondences* both call it.

Files written into ``outdir``
-----------------------------
``<part>.map``
    One line per vertex of the part's **file**: the 0-based index of the matched vertex in the
    full shape's **file** (``full.to_file_index``), ``-1`` = no match (also for file vertices
    the loader removed). Readable by :func:`spfc_core.datasets.read_map` and
    :func:`spfc_core.datasets.load_ground_truth`. ``<part>`` is the part's name (its file name
    without mesh suffixes), made unique.
``result.npz``
    Arrays in the loaded shapes' indices (see :func:`read_result`): ``part_names`` (m,),
    ``p2p_<i>`` / ``p2p_solver_<i>`` (n_i,) int64, ``C_<i>`` (k, k), ``Q_<i>`` (k, r_i),
    ``eta`` (m + 1, n_full) float32 (row 0 = null segment, row i = part i), ``r`` (m,) int64,
    ``labels`` (n_full,) int64, ``scale`` (), ``full_vertex_ids`` (n_full,) and
    ``part_vertex_ids_<i>`` (n_i,) (file index of every loaded vertex). Parts are numbered
    ``i = 1 .. m`` like the labels.
``segmentation.ply``
    The full shape (loaded vertices and faces) with a per-vertex ``label`` (0 = null, i = part
    i) and ``red``/``green``/``blue`` uchar colours; binary little-endian PLY that trimesh and
    MeshLab read. See :func:`write_segmentation_ply` and :func:`read_segmentation_ply`.
``report.json``
    ``parameters`` (``MatchConfig.to_dict()``), ``versions``, ``timings`` (seconds per stage),
    ``parts`` (name, vertices, file) and, when ground truth is given, ``evaluation``
    (:func:`evaluate_result`). Non-finite numbers are written as ``null``.

Atomicity
---------
Every file is first written into a temporary folder next to ``outdir`` and moved into place
with :func:`os.replace` only after all files were written. If anything fails (an exception, a
full disk, Ctrl-C), files already in ``outdir`` are left exactly as they were: a failed export
never replaces a good file with half a file, and never leaves a partial set of new files.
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
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .errors import InputError, MeshError
from .fileio import atomic_write_bytes, atomic_write_path  # noqa: F401 (re-exported)

if TYPE_CHECKING:
    from .datasets import GroundTruth
    from .evaluate import GeodesicEvaluator
    from .mesh import Shape
    from .pipeline import MatchResult

__all__ = [
    "DEFAULT_PALETTE",
    "atomic_write_bytes",
    "atomic_write_json",
    "evaluate_result",
    "export_result",
    "label_colors",
    "part_file_stems",
    "read_result",
    "read_segmentation_ply",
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
    text = json.dumps(_jsonable(obj), indent=2, allow_nan=False) + "\n"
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


def _safe_stem(name: str) -> str:
    s = re.sub(r"[^A-Za-z0-9._+-]+", "_", str(name)).strip("._")
    return s or "part"


def part_file_stems(parts: Sequence[Shape]) -> list[str]:
    """File stems used for the parts' ``.map`` files: their names, sanitised and unique.

    ``result``, ``report`` and ``segmentation`` are avoided (they name the other outputs);
    repeated names get ``_2``, ``_3``, ... appended.
    """
    used = {"result", "report", "segmentation"}
    out = []
    for p in parts:
        base = _safe_stem(p.name)
        stem, k = base, 2
        while stem.lower() in used:
            stem, k = f"{base}_{k}", k + 1
        used.add(stem.lower())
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
        ``full.to_file_index(p2p)`` placed at ``part.vertex_ids``; ``-1`` on rows of file
        vertices the loader removed.
    """
    p2p = np.asarray(p2p, dtype=np.int64)
    if p2p.shape != (part.n_vertices,):
        raise InputError(
            part.source,
            f"point map has shape {p2p.shape}, expected "
            f"({part.n_vertices},) for part {part.name!r}",
        )
    out = -np.ones(_file_rows(part), dtype=np.int64)
    out[part.vertex_ids] = full.to_file_index(p2p)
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
    element: ``list uchar int vertex_indices``.
    """
    lab = np.asarray(labels)
    n = full.n_vertices
    if lab.shape != (n,) or (lab.size and not np.issubdtype(lab.dtype, np.integer)):
        raise InputError(path, f"labels must be ({n},) integers, got {lab.dtype} {lab.shape}")
    if colors is not None and np.shape(colors) == (n, 3):
        rgb = _as_uint8_colors(np.asarray(colors))
    else:
        rgb = label_colors(lab, colors)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment written by spfc\n"
        f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
        "property int label\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
        f"element face {full.n_faces}\nproperty list uchar int vertex_indices\nend_header\n"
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
        vert[c] = full.vertices[:, j]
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


_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}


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
    if not data.startswith(b"ply"):
        raise MeshError(p, "not a PLY file (it does not start with 'ply')")
    end = data.find(b"end_header")
    if end < 0:
        raise MeshError(p, "PLY header has no 'end_header' line")
    nl = data.find(b"\n", end)
    body_start = len(data) if nl < 0 else nl + 1
    lines = data[:end].decode("ascii").splitlines()[1:]
    fmt = None
    elements: list[tuple[str, int, list[tuple]]] = []
    for ln in lines:
        t = ln.split()
        if not t or t[0] in ("comment", "obj_info"):
            continue
        if t[0] == "format":
            fmt = t[1]
        elif t[0] == "element":
            elements.append((t[1], int(t[2]), []))
        elif t[0] == "property":
            if not elements:
                raise MeshError(p, "PLY property before any element")
            if t[1] == "list":
                elements[-1][2].append(("list", t[4], _PLY_TYPES[t[2]], _PLY_TYPES[t[3]]))
            else:
                elements[-1][2].append(("scalar", t[2], _PLY_TYPES[t[1]]))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise MeshError(p, f"unsupported PLY format {fmt!r}")
    values: dict[str, dict[str, Any]] = {}
    if fmt == "ascii":
        toks = data[body_start:].split()
        pos = 0
        for name, count, props in elements:
            cols: dict[str, list] = {pr[1]: [] for pr in props}
            for _ in range(count):
                for pr in props:
                    if pr[0] == "scalar":
                        cols[pr[1]].append(float(toks[pos]))
                        pos += 1
                    else:
                        k = int(toks[pos])
                        cols[pr[1]].append([int(x) for x in toks[pos + 1 : pos + 1 + k]])
                        if len(cols[pr[1]][-1]) != k:
                            raise MeshError(p, f"truncated PLY data in element {name!r}")
                        pos += 1 + k
            values[name] = cols
    else:
        bo = "<" if fmt == "binary_little_endian" else ">"
        pos = body_start
        for name, count, props in elements:
            if all(pr[0] == "scalar" for pr in props):
                dt = np.dtype([(pr[1], bo + pr[2]) for pr in props])
                if pos + dt.itemsize * count > len(data):
                    raise MeshError(p, f"truncated PLY data in element {name!r}")
                arr = np.frombuffer(data, dtype=dt, count=count, offset=pos)
                pos += dt.itemsize * count
                values[name] = {pr[1]: arr[pr[1]] for pr in props}
                continue
            cols = {pr[1]: [] for pr in props}
            for _ in range(count):
                for pr in props:
                    if pr[0] == "scalar":
                        dt = np.dtype(bo + pr[2])
                        cols[pr[1]].append(np.frombuffer(data, dt, 1, pos)[0])
                        pos += dt.itemsize
                    else:
                        ct, it = np.dtype(bo + pr[2]), np.dtype(bo + pr[3])
                        k = int(np.frombuffer(data, ct, 1, pos)[0])
                        pos += ct.itemsize
                        cols[pr[1]].append(np.frombuffer(data, it, k, pos).tolist())
                        pos += it.itemsize * k
            values[name] = cols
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
# Evaluation
# --------------------------------------------------------------------------------------------


def _vertex_map(gt: Any) -> NDArray[np.int64]:
    return np.asarray(getattr(gt, "vertex_map", gt), dtype=np.int64)


def evaluate_result(
    full: Shape,
    parts: Sequence[Shape],
    result: MatchResult,
    gts: Sequence[GroundTruth | NDArray],
    gts_sym: Sequence[GroundTruth | NDArray | None] | None = None,
    evaluator: GeodesicEvaluator | None = None,
    rings: int = 1,
) -> dict[str, Any]:
    """Per-part accuracy of a match against ground truth (``report.json``, the GUI IoU table).

    Parameters
    ----------
    full : Shape
    parts : list of Shape
    result : MatchResult
    gts : list of GroundTruth or (n_i,) int arrays
        Ground truth of every part (``-1`` = unknown), in the loaded shapes' indices; the
        i-th goes with the i-th part.
    gts_sym : list, optional
        Symmetric ground truths (SHREC'16 ``.baryc_gt_sym``); ``None`` entries are skipped.
        When given, each part also gets ``symmetric_mean_geodesic_error``: the mean error
        against the better of the direct and symmetric ground truth
        (:func:`spfc_core.evaluate.symmetry_aware`).
    evaluator : GeodesicEvaluator, optional
        Reused when given (its row cache carries over); must be built on ``full``.
    rings : int
        Closing rings of the ground-truth region (:func:`spfc_core.evaluate.gt_region`).

    Returns
    -------
    dict
        ``parts``: one dict per part with ``name``, ``mean_geodesic_error``,
        ``frac_below_0.05``, ``frac_below_0.075`` (errors in units of sqrt(area(full)),
        Kim protocol, see :func:`spfc_core.evaluate.summarize_errors`), ``n_points``,
        ``n_unmatched``, ``iou`` (area-weighted IoU of ``{η_i > 0.5}`` with the ground-truth
        region) and ``curve`` (cumulative curve over
        :data:`spfc_core.evaluate.THRESHOLDS`). ``all``: the same statistics pooled over
        the points of every part, and ``mean_iou`` (nan-mean over parts). ``thresholds``.

    Raises
    ------
    InputError
        When the number of ground truths differs from the number of parts, or a ground
        truth does not fit its part.
    """
    from .evaluate import (
        THRESHOLDS,
        GeodesicEvaluator,
        gt_region,
        indicator_iou,
        summarize_errors,
        symmetry_aware,
    )

    if len(gts) != len(parts) or len(result.parts) != len(parts):
        raise InputError(
            "gt",
            f"got {len(gts)} ground truths for {len(parts)} parts "
            f"({len(result.parts)} in the result); give one per part, in order",
        )
    ev = evaluator if evaluator is not None else GeodesicEvaluator(full)
    if ev.full is not full and ev.full.n_vertices != full.n_vertices:
        raise InputError("evaluator", "was built on another full shape")
    rows, all_err, all_sym = [], [], []
    for i, (part, pres, gt) in enumerate(zip(parts, result.parts, gts, strict=True)):
        vm = _vertex_map(gt)
        src = getattr(gt, "source", f"ground truth {i + 1}")
        if vm.shape != (part.n_vertices,):
            raise InputError(
                src, f"has {vm.size} rows but part {part.name!r} has {part.n_vertices} vertices"
            )
        if vm.size and vm.max() >= full.n_vertices:
            raise InputError(
                src, f"index {int(vm.max())} outside the full shape's {full.n_vertices} vertices"
            )
        err = ev.errors(pres.p2p, vm)
        s = summarize_errors(err)
        row = {
            "name": part.name,
            **{
                k: s[k]
                for k in (
                    "mean_geodesic_error",
                    "frac_below_0.05",
                    "frac_below_0.075",
                    "n_points",
                    "n_unmatched",
                    "curve",
                )
            },
        }
        row["iou"] = indicator_iou(full, pres.eta, gt_region(full, vm, rings=rings))
        sym = None if gts_sym is None else gts_sym[i]
        if sym is not None:
            e_sym, used = symmetry_aware(ev, pres.p2p, vm, _vertex_map(sym))
            row["symmetric_mean_geodesic_error"] = summarize_errors(e_sym)["mean_geodesic_error"]
            row["symmetric_used_sym"] = bool(used)
            all_sym.append(e_sym)
        rows.append(row)
        all_err.append(err)
    pooled = summarize_errors(np.concatenate(all_err) if all_err else np.zeros(0))
    ious = np.array([r["iou"] for r in rows], dtype=float)
    out_all = {
        k: pooled[k]
        for k in (
            "mean_geodesic_error",
            "frac_below_0.05",
            "frac_below_0.075",
            "n_points",
            "n_unmatched",
            "curve",
        )
    }
    out_all["mean_iou"] = float(np.nanmean(ious)) if np.isfinite(ious).any() else float("nan")
    if all_sym and len(all_sym) == len(rows):
        out_all["symmetric_mean_geodesic_error"] = summarize_errors(np.concatenate(all_sym))[
            "mean_geodesic_error"
        ]
    return {"parts": rows, "all": out_all, "thresholds": THRESHOLDS.tolist()}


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
        ``labels`` (n_full,), ``scale`` (float), ``full_vertex_ids``.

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
) -> dict[str, Path]:
    """Write the correspondence files of one match into ``outdir`` (see the module docstring).

    Parameters
    ----------
    outdir : str or Path
        Output folder; created (with its parents) when missing. Existing files of the same
        names are replaced, others are left alone.
    full : Shape
        The full shape the result was computed on (file units, as loaded).
    parts : list of Shape
        The parts, in the order given to :func:`spfc_core.pipeline.match`.
    result : MatchResult
    gts : list of GroundTruth or (n_i,) int arrays, optional
        Ground truth per part (loaded indices); adds ``evaluation`` to ``report.json``.
    evaluation : dict, optional
        A precomputed :func:`evaluate_result` (then ``gts`` is not re-evaluated).
    report_extra : dict, optional
        Merged into ``report.json`` at the top level (e.g. ``command``, ``inputs``,
        ``timings`` entries of the caller, which are merged into ``timings``).
    colors : array, optional
        Palette or per-vertex colours of ``segmentation.ply``
        (see :func:`write_segmentation_ply`).
    evaluator : GeodesicEvaluator, optional
        Reused for the evaluation.

    Returns
    -------
    dict of str to Path
        Final paths: ``"map_1"`` … ``"map_m"`` (the parts' ``.map`` files, in part order),
        ``"result"``, ``"segmentation"`` and ``"report"``.

    Raises
    ------
    InputError
        Mismatched inputs (number of parts, map lengths) or an unwritable folder; nothing in
        ``outdir`` has changed then. Other exceptions (including ``KeyboardInterrupt``) also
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
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    if gts is not None and evaluation is None:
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
    for key, value in (report_extra or {}).items():
        if key == "timings" and isinstance(value, dict):
            report["timings"].update(value)
        else:
            report[key] = value
    if evaluation is not None:
        report["evaluation"] = evaluation

    created_out = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(out, f"cannot create folder ({exc.strerror or exc})") from None
    try:
        staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.export.", dir=out.parent))
    except OSError as exc:
        raise InputError(out, f"cannot write next to the output folder ({exc})") from None

    final: dict[str, Path] = {}
    names: list[str] = []
    try:
        for part, pr, stem in zip(parts, result.parts, stems, strict=True):
            name = f"{stem}.map"
            write_map_file_indices(staging / name, full, part, pr.p2p)
            names.append(name)
        arrays = _result_arrays(full, parts, result)
        atomic_write_bytes(staging / "result.npz", lambda fh: np.savez_compressed(fh, **arrays))
        names.append("result.npz")
        write_segmentation_ply(staging / "segmentation.ply", full, result.labels, colors)
        names.append("segmentation.ply")
        atomic_write_json(staging / "report.json", report)
        names.append("report.json")
        _commit(staging, out, names)
    except BaseException:
        if created_out:
            try:
                out.rmdir()
            except OSError:
                pass
        raise
    finally:
        shutil.rmtree(staging, ignore_errors=True)

    for i, stem in enumerate(stems, start=1):
        final[f"map_{i}"] = out / f"{stem}.map"
    final["result"] = out / "result.npz"
    final["segmentation"] = out / "segmentation.ply"
    final["report"] = out / "report.json"
    return final


def _commit(staging: Path, out: Path, names: list[str]) -> None:
    """Move staged files into ``out``; on any failure restore what was there before."""
    backup = staging / ".backup"
    backup.mkdir()
    moved: list[str] = []
    saved: list[str] = []
    try:
        for name in names:
            if (out / name).exists():
                os.replace(out / name, backup / name)
                saved.append(name)
        for name in names:
            os.replace(staging / name, out / name)
            moved.append(name)
    except BaseException:
        for name in moved:
            try:
                os.unlink(out / name)
            except OSError:
                pass
        for name in saved:
            try:
                os.replace(backup / name, out / name)
            except OSError:
                pass
        raise
