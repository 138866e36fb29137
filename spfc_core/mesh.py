"""The cached :class:`Shape` model (mesh files are read by :mod:`spfc_core.meshio`).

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

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .errors import MeshError
from .meshio import (  # files and raw arrays are read in meshio; re-exported here
    MERGE_TOLERANCE,
    SUPPORTED_SUFFIXES,
    _warn,
    coincident_representatives,
    load_mesh,
    mesh_format,
    read_bytes,
    validate_arrays,
)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

__all__ = [
    "MERGE_TOLERANCE",
    "SUPPORTED_SUFFIXES",
    "TOPOLOGY_CACHES",
    "Shape",
    "coincident_representatives",
    "load_mesh",
    "mesh_format",
    "normalize_together",
    "read_bytes",
    "validate_arrays",
]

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
        if self.is_point_cloud:  # k-NN graph, bridged; no boundary or non-manifold edges
            from .pointcloud import cloud_edges

            edges = cloud_edges(self.vertices, self.stiffness)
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
