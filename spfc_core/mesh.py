"""Mesh loading, validation and the cached :class:`Shape` model.

Conventions
-----------
* Vertex order is the file's order. The loader changes the vertex list in three cases only:
  (a) STL files store a triangle soup: identical corners are merged and numbered by first
  occurrence (these unique corners are an STL's "file vertices"); (b) coincident vertices of
  any format, closer than :data:`MERGE_TOLERANCE` times the bounding-box diagonal (triangle
  soups as many exporters write them, duplicated seam vertices), are merged into the one with
  the lowest file index, with a :class:`MeshWarning`; (c) vertices that no valid face
  references are removed with a :class:`MeshWarning`. ``Shape.vertex_ids`` records, for every
  kept vertex, its file index (for a merged vertex: its representative, the lowest file index
  of the group), and ``Shape.file_to_vertex`` the shape's vertex of every file vertex
  (``-1`` = removed), so maps are read and written per file vertex
  (:meth:`Shape.to_file_index`, :meth:`Shape.from_file_index`).
* Polygons (faces with more than 3 vertices, in any format) are fan-triangulated with a
  :class:`MeshWarning`.
* Scale: a :class:`Shape` keeps the file's units. A matching problem normalises the full shape
  and all its parts by **one** factor, ``1 / sqrt(area(full))`` (see :func:`normalize_together`),
  never each part by its own area: partiality changes area, so a part normalised by its own area
  would have the wrong eigenvalues. Eigen-solves rescale internally for conditioning only; the
  returned eigenvalues are always in the shape's own units.
"""

from __future__ import annotations

import gzip
import io
import logging
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .errors import MeshError, MeshWarning
from .pointcloud import POINT_CLOUD_SUFFIXES, load_point_cloud, ply_has_faces

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

SUPPORTED_SUFFIXES = (".off", ".ply", ".obj", ".stl")

#: Vertices closer than this fraction of the bounding-box diagonal (of the referenced
#: vertices) are one vertex: 1e-6 is far below any edge of a usable mesh and far above the
#: rounding of coordinates written with 6 significant digits or more.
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


# --------------------------------------------------------------------------------------------
# Shape
# --------------------------------------------------------------------------------------------


#: Cached properties that depend only on the connectivity, never on the vertex positions.
#: :meth:`Shape.scaled` carries them over unchanged.
TOPOLOGY_CACHES = (
    "_edge_face_counts",
    "boundary_edges",
    "nonmanifold_edges",
    "boundary_vertices",
    "interior_vertices",
    "boundary_loops",
    "adjacency",
    "component_labels",
)


def _frozen_array(values: NDArray, dtype: type) -> NDArray:
    """A C-contiguous read-only array of ``values``, copied unless it already is one.

    An array is shared only when it and every array it views are read-only, so nobody can
    change a :class:`Shape`'s data through another reference.
    """
    arr = np.asarray(values, dtype=dtype)
    if not arr.flags.c_contiguous or _writable_somewhere(arr):
        arr = np.array(arr, dtype=dtype, order="C", copy=True)
    arr.flags.writeable = False
    return arr


def _writable_somewhere(arr: NDArray) -> bool:
    base: object = arr
    while isinstance(base, np.ndarray):
        if base.flags.writeable:
            return True
        base = base.base
    return False


def _freeze(value: object) -> object:
    """Make the arrays of a cached value read-only (arrays, sparse matrices, tuples, lists)."""
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
    elif sp.issparse(value):
        for name in ("data", "indices", "indptr"):
            arr = getattr(value, name, None)
            if isinstance(arr, np.ndarray):
                arr.flags.writeable = False
    elif isinstance(value, tuple | list):
        for item in value:
            _freeze(item)
    return value


class _ReadOnlyCachedProperty(cached_property):
    """:func:`functools.cached_property` whose cached arrays are read-only.

    Callers get the cached object itself (no copy), so an in-place write would corrupt every
    later use; read-only arrays make such a write fail instead.
    """

    def __get__(self, instance: object, owner: type | None = None) -> object:
        if instance is None:
            return self
        cache = instance.__dict__
        if self.attrname in cache:
            return cache[self.attrname]
        return _freeze(super().__get__(instance, owner))


@dataclass(frozen=True, eq=False)
class Shape:
    """An immutable triangle mesh with lazily computed, cached geometry and spectra.

    Parameters
    ----------
    vertices : (n, 3) ndarray
    faces : (f, 3) int64 ndarray
    name : str
    source : str
        Where the shape came from (file path or ``"<array>"``); used in messages.
    vertex_ids : (n,) int64 ndarray, optional
        File index of each vertex (identity unless unreferenced vertices were removed).
    n_source_vertices : int, optional
        Number of vertices in the source file (≥ n when some were removed or merged).
    file_to_vertex : (n_source_vertices,) int64 ndarray, optional
        This shape's vertex of every file vertex (``-1`` = removed); several file vertices map
        to one vertex where coincident vertices were merged. Default: the inverse of
        ``vertex_ids``.
    point_normals : (n, 3) ndarray, optional
        Normals of a point cloud, from its file or from the cloud it was cut from
        (:meth:`submesh`); estimated and oriented when ``None``.

    Notes
    -----
    Units are the input's. Use :func:`normalize_together` to put a full shape and its parts in
    the problem's common scale (the full shape's area becomes 1). Every derived quantity
    (areas, mass, stiffness, eigenpairs) is computed on first use and cached, so a Shape is
    immutable: assigning an attribute raises :class:`dataclasses.FrozenInstanceError`, and
    its arrays and the cached arrays are read-only (an in-place write raises ``ValueError``).
    A changed mesh is a new Shape (:meth:`scaled`, :meth:`submesh`, ``dataclasses.replace``).

    A shape without faces is a point cloud (:attr:`is_point_cloud`): its operators, normals,
    adjacency and boundary come from :mod:`spfc_core.pointcloud`.
    """

    vertices: FloatArray
    faces: IntArray
    name: str = "shape"
    source: str = "<array>"
    vertex_ids: IntArray | None = None
    n_source_vertices: int | None = None
    point_normals: FloatArray | None = field(default=None, repr=False)
    file_to_vertex: IntArray | None = field(default=None, repr=False)
    _eig_cache: dict = field(default_factory=dict, init=False, repr=False)

    def __post_init__(self) -> None:
        vertices = _frozen_array(self.vertices, np.float64)
        object.__setattr__(self, "vertices", vertices)
        object.__setattr__(self, "faces", _frozen_array(self.faces, np.int64))
        if self.vertex_ids is None:
            ids: NDArray = np.arange(len(vertices), dtype=np.int64)
        else:
            ids = self.vertex_ids
        ids = _frozen_array(ids, np.int64)
        object.__setattr__(self, "vertex_ids", ids)
        if self.file_to_vertex is None:
            n_file = max(int(ids.max(initial=-1)) + 1, int(self.n_source_vertices or 0))
            inverse = -np.ones(n_file, dtype=np.int64)
            inverse[ids] = np.arange(len(ids))
        else:
            inverse = self.file_to_vertex
        object.__setattr__(self, "file_to_vertex", _frozen_array(inverse, np.int64))
        if self.point_normals is not None:
            object.__setattr__(self, "point_normals", _frozen_array(self.point_normals, float))

    def __setstate__(self, state: dict) -> None:
        # Unpickled arrays come back writable: freeze them again.
        self.__dict__.update(state)
        for value in state.values():
            _freeze(value)
        for evals, evecs in state.get("_eig_cache", {}).values():
            _freeze((evals, evecs))

    # ---- construction --------------------------------------------------------------------

    @classmethod
    def from_arrays(
        cls,
        vertices: NDArray,
        faces: NDArray | list,
        name: str = "shape",
        source: str = "<array>",
        warn_topology: bool = True,
    ) -> Shape:
        """Validate raw arrays (see :func:`validate_arrays`) and build a Shape."""
        verts, tris, ids, file_to_vertex = validate_arrays(vertices, faces, source)
        shape = cls(
            verts,
            tris,
            name=name,
            source=source,
            vertex_ids=ids,
            n_source_vertices=len(file_to_vertex),
            file_to_vertex=file_to_vertex,
        )
        if warn_topology:
            shape._warn_topology()
        return shape

    def _warn_topology(self) -> None:
        n_nm = int(self.nonmanifold_edges.shape[0])
        if n_nm:
            _warn(
                self.source,
                f"{n_nm} non-manifold edges (shared by more than 2 faces); "
                "operators are still defined",
            )
        if self.n_components > 1:
            sizes = np.bincount(self.component_labels)
            _warn(
                self.source,
                f"{self.n_components} connected components "
                f"(vertex counts {sorted(sizes.tolist(), reverse=True)[:6]})",
            )

    def scaled(self, factor: float, name: str | None = None) -> Shape:
        """A copy with vertices multiplied by ``factor`` (areas scale by ``factor**2``).

        The copy keeps this shape's topology caches (:data:`TOPOLOGY_CACHES`) and its cached
        eigenpairs, rescaled analytically: with vertices times ``factor`` the mass scales by
        ``factor**2``, so Laplacian eigenvalues scale by ``1 / factor**2`` and mass-orthonormal
        eigenvectors by ``1 / |factor|``. Geometry (areas, mass, stiffness) is cheap and is
        recomputed from the scaled vertices, so it is bit-identical to a fresh Shape's.
        """
        factor = float(factor)
        if not np.isfinite(factor) or factor == 0:
            raise MeshError(self.source, f"scale factor must be finite and non-zero, got {factor}")
        out = Shape(
            self.vertices * factor,
            self.faces,
            name or self.name,
            self.source,
            self.vertex_ids,
            self.n_source_vertices,
            point_normals=self.point_normals,
            file_to_vertex=self.file_to_vertex,
        )
        for attr in TOPOLOGY_CACHES:
            if attr in self.__dict__:
                out.__dict__[attr] = self.__dict__[attr]
        for kind, (evals, evecs) in self._eig_cache.items():
            out._eig_cache[kind] = _freeze((evals / factor**2, evecs / abs(factor)))
        return out

    def submesh(self, vertex_mask: NDArray, name: str | None = None) -> tuple[Shape, IntArray]:
        """Sub-mesh of the faces whose three vertices are all in ``vertex_mask``.

        Returns
        -------
        shape : Shape
            The sub-mesh; its vertices keep this shape's relative order.
        kept : (n_sub,) int64 ndarray
            Index in this shape of every vertex of the sub-mesh.
        """
        mask = np.asarray(vertex_mask, dtype=bool)
        if self.is_point_cloud:
            kept = np.flatnonzero(mask)
            normals = self.vertex_normals[kept]  # the sub-cloud keeps this cloud's orientation
            sub = Shape(
                self.vertices[kept],
                self.faces,
                name or f"{self.name}_sub",
                self.source,
                point_normals=normals,
            )
            return sub, kept
        fmask = mask[self.faces].all(axis=1)
        faces = self.faces[fmask]
        kept = np.unique(faces.ravel())
        remap = -np.ones(self.n_vertices, dtype=np.int64)
        remap[kept] = np.arange(len(kept))
        sub = Shape(self.vertices[kept], remap[faces], name or f"{self.name}_sub", self.source)
        return sub, kept

    # ---- basic sizes ---------------------------------------------------------------------

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])

    @property
    def is_point_cloud(self) -> bool:
        """True for a shape without faces (a point cloud)."""
        return self.n_faces == 0

    def to_file_index(self, idx: NDArray) -> IntArray:
        """Map vertex indices of this shape to indices in its source file (−1 stays −1)."""
        idx = np.asarray(idx, dtype=np.int64)
        out = np.where(idx >= 0, self.vertex_ids[np.clip(idx, 0, None)], -1)
        return out.astype(np.int64)

    def from_file_index(self, idx: NDArray) -> IntArray:
        """Map file vertex indices to this shape's indices (−1 for removed or −1 input).

        Every file vertex of a merged group maps to the group's vertex.
        """
        idx = np.asarray(idx, dtype=np.int64)
        table = self.file_to_vertex
        inside = (idx >= 0) & (idx < len(table))
        return np.where(inside, table[np.clip(idx, 0, max(len(table) - 1, 0))], -1).astype(np.int64)

    # ---- geometry ------------------------------------------------------------------------

    @_ReadOnlyCachedProperty
    def face_areas(self) -> FloatArray:
        """(f,) triangle areas."""
        v, f = self.vertices, self.faces
        cr = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        return 0.5 * np.linalg.norm(cr, axis=1)

    @_ReadOnlyCachedProperty
    def area(self) -> float:
        """Total surface area."""
        if self.is_point_cloud:
            return float(self.mass.sum())
        return float(self.face_areas.sum())

    @_ReadOnlyCachedProperty
    def face_normals(self) -> FloatArray:
        """(f, 3) unit face normals (zero for degenerate faces)."""
        v, f = self.vertices, self.faces
        cr = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        nrm = np.linalg.norm(cr, axis=1, keepdims=True)
        return np.divide(cr, nrm, out=np.zeros_like(cr), where=nrm > 0)

    @_ReadOnlyCachedProperty
    def vertex_normals(self) -> FloatArray:
        """(n, 3) area-weighted unit vertex normals (point clouds: the file's or oriented PCA)."""
        if self.is_point_cloud:
            from .pointcloud import estimate_normals

            given = self.point_normals
            return estimate_normals(self.vertices) if given is None else given
        acc = np.zeros_like(self.vertices)
        weighted = self.face_normals * self.face_areas[:, None]
        for c in range(3):
            np.add.at(acc, self.faces[:, c], weighted)
        nrm = np.linalg.norm(acc, axis=1, keepdims=True)
        return np.divide(acc, nrm, out=np.zeros_like(acc), where=nrm > 0)

    @_ReadOnlyCachedProperty
    def mass(self) -> FloatArray:
        """(n,) lumped mass: one third of the area of the incident faces."""
        if self.is_point_cloud:
            return self._point_cloud_operators[1]
        m = np.bincount(
            self.faces.ravel(),
            weights=np.repeat(self.face_areas / 3.0, 3),
            minlength=self.n_vertices,
        )
        return m

    @_ReadOnlyCachedProperty
    def stiffness(self) -> sp.csr_matrix:
        """(n, n) positive semi-definite cotangent stiffness matrix (½ cot weights)."""
        from .spectral import cotangent_stiffness

        if self.is_point_cloud:
            return self._point_cloud_operators[0]

        return cotangent_stiffness(self.vertices, self.faces)

    # ---- topology ------------------------------------------------------------------------

    @_ReadOnlyCachedProperty
    def _point_cloud_operators(self) -> tuple[sp.csr_matrix, FloatArray]:
        from .pointcloud import point_cloud_operators

        return point_cloud_operators(self.vertices, self.source)

    @_ReadOnlyCachedProperty
    def _edge_face_counts(self) -> tuple[IntArray, IntArray]:
        if self.is_point_cloud:  # the symmetrised k-NN graph; no boundary or non-manifold edges
            from .pointcloud import knn_edges

            edges = knn_edges(self.vertices)
            return edges, np.full(len(edges), 2, dtype=np.int64)
        f = self.faces
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
        e.sort(axis=1)
        n = np.int64(self.n_vertices)
        keys, counts = np.unique(e[:, 0] * n + e[:, 1], return_counts=True)
        edges = np.stack([keys // n, keys % n], axis=1)
        return edges, counts

    @property
    def edges(self) -> IntArray:
        """(e, 2) unique undirected edges, sorted pairs."""
        return self._edge_face_counts[0]

    @_ReadOnlyCachedProperty
    def boundary_edges(self) -> IntArray:
        """(b, 2) edges used by exactly one face."""
        edges, counts = self._edge_face_counts
        return edges[counts == 1]

    @_ReadOnlyCachedProperty
    def nonmanifold_edges(self) -> IntArray:
        """(b, 2) edges used by more than two faces."""
        edges, counts = self._edge_face_counts
        return edges[counts > 2]

    @_ReadOnlyCachedProperty
    def boundary_vertices(self) -> IntArray:
        """(b,) sorted indices of vertices on a boundary edge (point clouds: detected)."""
        if self.is_point_cloud:
            from .pointcloud import detect_boundary

            return detect_boundary(self.vertices, self.vertex_normals)
        return np.unique(self.boundary_edges.ravel())

    @_ReadOnlyCachedProperty
    def interior_vertices(self) -> IntArray:
        """(n - b,) indices of vertices on no boundary edge."""
        mask = np.ones(self.n_vertices, dtype=bool)
        mask[self.boundary_vertices] = False
        return np.flatnonzero(mask)

    @_ReadOnlyCachedProperty
    def boundary_loops(self) -> list[IntArray]:
        """Closed boundary loops as ordered vertex arrays (longest first).

        Where the boundary is not a set of simple cycles (pinched vertices), each connected
        piece of the boundary graph is walked greedily and returned as one sequence.
        """
        be = self.boundary_edges
        if len(be) == 0:
            return []
        nb = self.n_vertices
        adj = sp.coo_matrix(
            (np.ones(len(be) * 2), (np.r_[be[:, 0], be[:, 1]], np.r_[be[:, 1], be[:, 0]])),
            shape=(nb, nb),
        ).tocsr()
        visited_edge: set[tuple[int, int]] = set()
        loops = []
        for a, b in be:
            if (a, b) in visited_edge:
                continue
            loop = [int(a)]
            prev, cur = int(a), int(b)
            visited_edge.add((min(prev, cur), max(prev, cur)))
            while cur != loop[0]:
                loop.append(cur)
                nbrs = adj.indices[adj.indptr[cur] : adj.indptr[cur + 1]]
                nxt = None
                for w in nbrs:
                    key = (min(cur, int(w)), max(cur, int(w)))
                    if key not in visited_edge:
                        nxt = int(w)
                        break
                if nxt is None:
                    break
                visited_edge.add((min(cur, nxt), max(cur, nxt)))
                prev, cur = cur, nxt
            loops.append(np.asarray(loop, dtype=np.int64))
        loops.sort(key=len, reverse=True)
        return loops

    @_ReadOnlyCachedProperty
    def adjacency(self) -> sp.csr_matrix:
        """(n, n) symmetric 0/1 vertex adjacency."""
        e = self.edges
        n = self.n_vertices
        a = sp.coo_matrix(
            (np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)
        )
        return a.tocsr()

    @_ReadOnlyCachedProperty
    def component_labels(self) -> IntArray:
        """(n,) connected-component label of each vertex (0 = largest component)."""
        from scipy.sparse.csgraph import connected_components

        _, lab = connected_components(self.adjacency, directed=False)
        sizes = np.bincount(lab)
        order = np.argsort(-sizes, kind="stable")
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        return rank[lab].astype(np.int64)

    @property
    def n_components(self) -> int:
        return int(self.component_labels.max()) + 1

    def grow(self, mask: NDArray, rings: int = 1) -> NDArray:
        """Dilate a boolean vertex mask by ``rings`` one-rings."""
        m = np.asarray(mask, dtype=bool).copy()
        for _ in range(rings):
            m = m | (self.adjacency @ m.astype(np.float64) > 0)
        return m

    # ---- spectra -------------------------------------------------------------------------

    def eigenpairs(self, k: int) -> tuple[FloatArray, FloatArray]:
        """First ``k`` Neumann (free-boundary) eigenpairs of the Laplace–Beltrami operator.

        Returns
        -------
        evals : (k,) ndarray
            Ascending eigenvalues, in this shape's units.
        evecs : (n, k) ndarray
            Mass-orthonormal eigenvectors: ``evecs.T @ diag(mass) @ evecs = I``.
        """
        return self._cached_eig("neumann", k)

    def dirichlet_eigenpairs(self, k: int) -> tuple[FloatArray, FloatArray]:
        """First ``k`` Dirichlet eigenpairs (zero on boundary vertices).

        Computed on interior vertices only; shapes without boundary give the Neumann spectrum.

        Returns
        -------
        evals : (k,) ndarray
        evecs : (n, k) ndarray
            Mass-orthonormal, exactly zero on :attr:`boundary_vertices`.
        """
        return self._cached_eig("dirichlet", k)

    def _cached_eig(self, kind: str, k: int) -> tuple[FloatArray, FloatArray]:
        from .spectral import check_k, laplacian_eigenpairs

        k = int(k)
        hit = self._eig_cache.get(kind)
        if hit is not None and hit[0].shape[0] >= k:
            return hit[0][:k], hit[1][:, :k]
        if kind == "neumann":
            idx = None
        else:
            idx = self.interior_vertices
        check_k(k, self.n_vertices if idx is None else len(idx), self.source, kind)
        evals, evecs = laplacian_eigenpairs(
            self.stiffness, self.mass, k, subset=idx, ref_area=self.area
        )
        self._eig_cache[kind] = _freeze((evals, evecs))
        return evals, evecs


def normalize_together(full: Shape, parts: list[Shape]) -> tuple[Shape, list[Shape], float]:
    """Scale a full shape and its parts by the same factor so that ``area(full) == 1``.

    Returns
    -------
    full : Shape
    parts : list of Shape
    factor : float
        The length factor ``1 / sqrt(area(full))`` applied to every shape.
    """
    factor = 1.0 / np.sqrt(full.area)
    return full.scaled(factor), [p.scaled(factor) for p in parts], float(factor)
