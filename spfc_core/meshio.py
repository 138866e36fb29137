"""Mesh input: reading mesh files and validating, repairing and triangulating raw arrays.

:func:`load_mesh` reads OFF, PLY, OBJ and STL (optionally gzip-compressed; point clouds go to
:mod:`spfc_core.pointcloud`) and :func:`validate_arrays` turns raw arrays into a valid triangle
mesh, warning (:class:`~spfc_core.errors.MeshWarning`) about every repair. The conventions
(file vertex order, merged and removed vertices, polygons) are in :mod:`spfc_core.mesh`, whose
:class:`~spfc_core.mesh.Shape` this module builds; ``spfc_core.mesh`` re-exports every name here.
"""

from __future__ import annotations

import gzip
import io
import logging
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .errors import MeshError, MeshWarning
from .pointcloud import POINT_CLOUD_SUFFIXES, load_point_cloud, ply_has_faces

if TYPE_CHECKING:
    from .mesh import Shape

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SUPPORTED_SUFFIXES = (".off", ".ply", ".obj", ".stl")

#: Vertices closer than this fraction of the bounding-box diagonal (of the referenced
#: vertices) are one vertex: far below any edge of a usable mesh, and above the float32
#: rounding (6e-8 relative) of coordinates about the size of the shape, so soups written in
#: float32 (binary STL/PLY) or with 7+ significant digits weld.
MERGE_TOLERANCE = 1e-6


# --------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------


def mesh_format(path: str | Path) -> tuple[str, bool]:
    """Return ``(suffix, gzipped)`` for a mesh path such as ``cat.off.gz``."""
    p = Path(path)
    suffixes = [s.lower() for s in p.suffixes]
    gz = bool(suffixes) and suffixes[-1] == ".gz"
    if gz:
        suffixes = suffixes[:-1]
    ext = suffixes[-1] if suffixes else ""
    return ext, gz


def read_bytes(path: str | Path) -> bytes:
    """Read a file, transparently decompressing ``.gz``; raise :class:`MeshError` on failure."""
    p = Path(path)
    if not p.exists():
        raise MeshError(p, "file does not exist")
    if p.is_dir():
        raise MeshError(p, "is a directory, not a file")
    try:
        data = p.read_bytes()
        if p.suffix.lower() == ".gz":
            data = gzip.decompress(data)
    except (OSError, EOFError, gzip.BadGzipFile) as exc:
        raise MeshError(p, f"cannot read file ({exc})") from None
    return data


def load_mesh(path: str | Path, name: str | None = None) -> Shape:
    """Load a triangle mesh from OFF, PLY, OBJ or STL, optionally gzip-compressed.

    Point clouds (``.xyz``, ``.pts``, ``.npy`` and ``.ply`` without faces) load as point-cloud
    shapes, see :mod:`spfc_core.pointcloud`.

    Parameters
    ----------
    path : str or Path
        Mesh file, e.g. ``part.off`` or ``cat.off.gz``.
    name : str, optional
        Shape name; defaults to the file name without its mesh suffixes.

    Returns
    -------
    Shape
        The validated shape, vertices in file order.

    Raises
    ------
    MeshError
        For unreadable, empty or invalid files; the message names the file and the problem.
    """
    p = Path(path)
    ext, _ = mesh_format(p)
    if ext not in SUPPORTED_SUFFIXES + POINT_CLOUD_SUFFIXES:
        raise MeshError(
            p,
            f"unsupported mesh format {ext or '(none)'!r}; expected one of "
            + ", ".join(SUPPORTED_SUFFIXES + POINT_CLOUD_SUFFIXES)
            + " (optionally .gz)",
        )
    data = read_bytes(p)
    if not data.strip():
        raise MeshError(p, "file is empty")
    if ext in POINT_CLOUD_SUFFIXES or (ext == ".ply" and not ply_has_faces(data)):
        return load_point_cloud(p, name, data)
    if ext == ".off":
        verts, faces = _parse_off(data, p)  # polygons are triangulated (and warned) later
    else:
        verts, faces, n_polygons = _parse_with_trimesh(data, ext, p)
        if n_polygons:
            _warn(str(p), f"triangulated {n_polygons} polygon faces (more than 3 vertices)")
    if name is None:
        name = p.name
        for _ in range(2):
            stem, dot, suf = name.rpartition(".")
            if dot and ("." + suf.lower()) in (*SUPPORTED_SUFFIXES, ".gz"):
                name = stem
    from .mesh import Shape  # mesh imports this module

    return Shape.from_arrays(verts, faces, name=name, source=str(p))


def _parse_off(data: bytes, path: Path) -> tuple[FloatArray, list]:
    """Parse ASCII OFF (also COFF/NOFF headers); polygons are returned as lists."""
    try:
        text = data.decode("utf-8", errors="strict")
    except UnicodeDecodeError:
        raise MeshError(path, "not a text OFF file (binary OFF is not supported)") from None
    if "#" in text:
        text = "\n".join(raw.split("#", 1)[0] for raw in text.splitlines())
    lines = [ln for ln in map(str.strip, text.splitlines()) if ln]
    if not lines:
        raise MeshError(path, "file is empty")
    head = lines[0].split()
    if not head[0].upper().endswith("OFF"):
        raise MeshError(path, f"not an OFF file: first token is {head[0][:20]!r}, expected 'OFF'")
    counts = head[1:]
    idx = 1
    if not counts:
        if len(lines) < 2:
            raise MeshError(path, "OFF header has no vertex/face counts")
        counts = lines[1].split()
        idx = 2
    try:
        nv, nf = int(counts[0]), int(counts[1])
    except (ValueError, IndexError):
        raise MeshError(path, f"OFF header counts are not integers: {' '.join(counts)!r}") from None
    if nv < 0 or nf < 0:
        raise MeshError(path, f"OFF header has negative counts ({nv} vertices, {nf} faces)")
    if nv == 0 or nf == 0:
        raise MeshError(path, f"mesh is empty ({nv} vertices, {nf} faces)")
    if len(lines) < idx + nv + nf:
        raise MeshError(
            path,
            f"file is truncated: header announces {nv} vertices and {nf} faces, "
            f"but only {len(lines) - idx} data lines follow",
        )
    vlines = lines[idx : idx + nv]
    try:
        verts = np.loadtxt(io.StringIO("\n".join(vlines)), dtype=np.float64, ndmin=2)
    except ValueError:
        verts = None
    if verts is None or verts.shape[1] < 3:
        try:
            verts = np.array([[float(t) for t in ln.split()[:3]] for ln in vlines])
        except ValueError:
            raise MeshError(path, "vertex block contains non-numeric values") from None
        if verts.ndim != 2 or verts.shape[1] != 3:
            raise MeshError(path, "a vertex line has fewer than 3 coordinates")
    verts = verts[:, :3]
    flines = lines[idx + nv : idx + nv + nf]
    faces = _parse_face_lines(flines, path)
    return verts, faces


def _parse_face_lines(flines: list[str], path: Path) -> list | NDArray:
    try:
        arr = np.loadtxt(io.StringIO("\n".join(flines)), dtype=np.int64, ndmin=2)
        if arr.shape[1] >= 4 and np.all(arr[:, 0] == 3):
            return arr[:, 1:4]
    except ValueError:
        pass
    faces = []
    for i, ln in enumerate(flines):
        toks = ln.split()
        try:
            cnt = int(toks[0])
            ids = [int(t) for t in toks[1 : 1 + cnt]]
        except (ValueError, IndexError):
            raise MeshError(
                path, f"face {i} is not a list of integer indices: {ln[:60]!r}"
            ) from None
        if len(ids) != cnt:
            raise MeshError(path, f"face {i} announces {cnt} indices but has {len(ids)}")
        faces.append(ids)
    return faces


def _count_polygons(loaded: object, data: bytes, ext: str) -> int:
    """Faces with more than 3 vertices in an OBJ or PLY file (trimesh triangulates them)."""
    if ext == ".obj":
        n = 0
        for line in data.decode("utf-8", errors="replace").splitlines():
            toks = line.split()
            if len(toks) > 4 and toks[0] == "f":
                n += 1
        return n
    if ext == ".ply":
        raw = getattr(loaded, "metadata", {}).get("_ply_raw", {}).get("face", {}).get("data", {})
        lists = None
        for key in ("vertex_indices", "vertex_index"):
            if isinstance(raw, dict) and key in raw:
                lists = raw[key]
            elif isinstance(raw, np.ndarray) and raw.dtype.names and key in raw.dtype.names:
                lists = raw[key]
        if lists is None:
            return 0
        arr = np.asarray(lists, dtype=object) if not isinstance(lists, np.ndarray) else lists
        if arr.dtype.names:  # binary lists of one length: (count, indices) records
            return int((np.asarray(arr[arr.dtype.names[0]]) > 3).sum())
        if arr.dtype == object:
            return int(sum(len(f) > 3 for f in arr))
        return int(len(arr)) if arr.ndim == 2 and arr.shape[1] > 3 else 0
    return 0


def _parse_with_trimesh(
    data: bytes, ext: str, path: Path
) -> tuple[FloatArray, NDArray | list, int]:
    """Vertices, triangles and the number of polygon faces trimesh triangulated."""
    import trimesh

    try:
        loaded = trimesh.load(
            io.BytesIO(data),
            file_type=ext[1:],
            process=False,
            maintain_order=True,
            force="mesh",
        )
    except Exception as exc:  # trimesh raises many types for garbage input
        if ext == ".ply":  # e.g. binary face lists of mixed lengths, which trimesh cannot read
            from .plyio import read_ply_mesh

            verts, polygons = read_ply_mesh(data, path)
            if len(verts) == 0 or len(polygons) == 0:
                raise MeshError(
                    path, f"mesh is empty ({len(verts)} vertices, {len(polygons)} faces)"
                ) from None
            return verts, polygons, 0  # validate_arrays triangulates and warns
        msg = f"cannot parse {ext[1:].upper()} file ({type(exc).__name__}: {exc})"
        raise MeshError(path, msg) from None
    verts = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64)
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), dtype=np.int64)
    if verts.size == 0 or faces.size == 0:
        raise MeshError(path, f"mesh is empty ({len(verts)} vertices, {len(faces)} faces)")
    if ext == ".stl":
        # STL is a triangle soup: merge exactly identical corners, numbered by first occurrence.
        uniq, first, inverse = np.unique(verts, axis=0, return_index=True, return_inverse=True)
        order = np.argsort(first)
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        verts = uniq[order]
        faces = rank[inverse.reshape(-1)].reshape(faces.shape)
    return verts, faces, _count_polygons(loaded, data, ext)


# --------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------


def _warn(source: str, message: str) -> None:
    full = f"{source}: {message}"
    log.debug(full)
    warnings.warn(full, MeshWarning, stacklevel=3)


def validate_arrays(
    vertices: NDArray,
    faces: NDArray | list,
    source: str = "<array>",
    merge_tolerance: float = MERGE_TOLERANCE,
) -> tuple[FloatArray, IntArray, IntArray, IntArray]:
    """Check and clean raw mesh arrays.

    Polygons are fan-triangulated, coincident vertices merged (``merge_tolerance`` times the
    bounding-box diagonal of the referenced vertices; ``0`` merges none), zero-area and
    duplicate faces dropped and unreferenced vertices removed, each with a
    :class:`MeshWarning`.

    Returns
    -------
    vertices : (n, 3) ndarray
        Kept vertices, in input order.
    faces : (f, 3) int64 ndarray
        Valid triangles indexing the kept vertices.
    vertex_ids : (n,) int64 ndarray
        Input index of every kept vertex (of a merged vertex: the lowest input index).
    file_to_vertex : (n_input,) int64 ndarray
        Kept vertex of every input vertex, ``-1`` for removed ones.

    Raises
    ------
    MeshError
        On empty input, NaN/inf coordinates or out-of-range face indices.
    """
    verts = np.asarray(vertices, dtype=np.float64)
    if verts.ndim != 2 or verts.shape[1] != 3 or len(verts) == 0:
        raise MeshError(source, f"vertices must be an (n, 3) array, got shape {verts.shape}")
    bad = ~np.isfinite(verts).all(axis=1)
    if bad.any():
        first = np.flatnonzero(bad)[:5].tolist()
        raise MeshError(
            source, f"{int(bad.sum())} vertices have NaN or inf coordinates (first: {first})"
        )
    faces = _triangulate(faces, source)
    if len(faces) == 0:
        raise MeshError(source, "mesh has no faces")
    nv = len(verts)
    if faces.min() < 0 or faces.max() >= nv:
        bad_f = np.flatnonzero((faces < 0).any(1) | (faces >= nv).any(1))
        raise MeshError(
            source,
            f"{len(bad_f)} faces have vertex indices outside [0, {nv - 1}] "
            f"(first bad face {int(bad_f[0])}: {faces[bad_f[0]].tolist()})",
        )
    representative = coincident_representatives(verts, faces, merge_tolerance)
    n_merged = int((representative != np.arange(nv)).sum())
    if n_merged:
        faces = representative[faces]
        _warn(
            source,
            f"merged {n_merged} coincident vertices into {nv - n_merged} (closer than "
            f"{merge_tolerance:g} of the bounding-box diagonal; a triangle soup?); maps are "
            "still read and written per file vertex",
        )
    # Degenerate (repeated index or zero area) faces.
    rep = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    cross = np.cross(
        verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]]
    )
    dbl_area = np.linalg.norm(cross, axis=1)
    scale = max(float(np.ptp(verts, axis=0).max()), 1e-300)
    zero = rep | (dbl_area <= 1e-14 * scale * scale)
    if zero.any():
        _warn(source, f"dropped {int(zero.sum())} zero-area faces")
        faces = faces[~zero]
        if len(faces) == 0:
            raise MeshError(source, "all faces have zero area")
    # Duplicate faces (same vertex set, any orientation).
    key = np.sort(faces, axis=1)
    flat = (key[:, 0] * nv + key[:, 1]) * nv + key[:, 2]  # exact for nv < 2**21
    _, first = np.unique(
        flat if nv < 2**21 else key, axis=0 if nv >= 2**21 else None, return_index=True
    )
    if len(first) < len(faces):
        _warn(source, f"dropped {len(faces) - len(first)} duplicate faces")
        faces = faces[np.sort(first)]
    # Unreferenced vertices (merged ones are not counted: they live on in their representative).
    used = np.zeros(nv, dtype=bool)
    used[faces.ravel()] = True
    vertex_ids = np.arange(nv, dtype=np.int64)
    file_to_vertex = vertex_ids.copy()
    if not used.all():
        n_unreferenced = int((~used[representative]).sum())
        if n_unreferenced:
            _warn(
                source,
                f"removed {n_unreferenced} vertices that no face references; "
                "Shape.vertex_ids maps kept vertices to file indices",
            )
        remap = -np.ones(nv, dtype=np.int64)
        remap[used] = np.arange(int(used.sum()))
        faces = remap[faces]
        verts = verts[used]
        vertex_ids = vertex_ids[used]
        file_to_vertex = remap[representative]
    return verts, faces.astype(np.int64), vertex_ids, file_to_vertex


def coincident_representatives(
    vertices: NDArray, faces: NDArray, tolerance: float = MERGE_TOLERANCE
) -> IntArray:
    """For every vertex, the lowest-index vertex it coincides with (itself when none).

    Two vertices coincide when they are closer than ``tolerance`` times the bounding-box
    diagonal of the vertices ``faces`` references; groups are closed transitively.

    Returns
    -------
    (n,) int64 ndarray
    """
    n = len(vertices)
    identity = np.arange(n, dtype=np.int64)
    if tolerance <= 0 or n < 2:
        return identity
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    referenced = np.unique(np.asarray(faces).ravel())
    diag = float(np.linalg.norm(np.ptp(vertices[referenced], axis=0)))
    radius = tolerance * diag
    if radius > 0:
        tree = cKDTree(vertices, balanced_tree=False, compact_nodes=False)  # faster to build
        pairs = tree.query_pairs(radius, output_type="ndarray")
    else:  # every referenced vertex at one point: only exact duplicates
        _, inv = np.unique(vertices, axis=0, return_inverse=True)
        order = np.argsort(inv.ravel(), kind="stable")
        same = np.flatnonzero(np.diff(inv.ravel()[order]) == 0)
        pairs = np.c_[order[same], order[same + 1]]
    if len(pairs) == 0:
        return identity
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    lowest = np.full(labels.max() + 1, n, dtype=np.int64)
    np.minimum.at(lowest, labels, identity)
    return lowest[labels]


def _triangulate(faces: NDArray | list, source: str) -> IntArray:
    if isinstance(faces, np.ndarray) and faces.ndim == 2:
        if faces.shape[1] == 3:
            return faces.astype(np.int64)
        if faces.shape[1] < 3:
            raise MeshError(source, f"faces must have at least 3 vertices, got {faces.shape[1]}")
        faces = faces.tolist()
    tris = []
    n_poly = 0
    for i, f in enumerate(faces):
        f = list(f)
        if len(f) < 3:
            raise MeshError(source, f"face {i} has only {len(f)} vertices")
        if len(f) > 3:
            n_poly += 1
        for j in range(1, len(f) - 1):
            tris.append((f[0], f[j], f[j + 1]))
    if n_poly:
        _warn(source, f"triangulated {n_poly} polygon faces (more than 3 vertices) by fans")
    if not tris:
        return np.zeros((0, 3), dtype=np.int64)
    return np.asarray(tris, dtype=np.int64)
