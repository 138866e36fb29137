"""Point clouds: readers, oriented normals, boundary detection and operators.

A point cloud is a :class:`~spfc_core.mesh.Shape` with no faces (``faces`` of shape (0, 3),
:attr:`Shape.is_point_cloud`). Everything the solver needs from faces is replaced here:

* **Operators**: the point-cloud Laplacian of Sharp & Crane (2020, "A Laplacian for Nonmanifold
  Triangle Meshes"), ``robust_laplacian.point_cloud_laplacian``: a local Delaunay triangulation
  of every point's k-NN in its tangent plane, made into an intrinsic Delaunay *tufted cover*;
  its cotangent stiffness (non-negative weights) and lumped (Voronoi) mass.
* **Geodesics**: potpourri3d's point-cloud heat method (``PointCloudHeatSolver``).
* **Normals**: :mod:`spfc_core.cloud_normals` (re-exported here): PCA of every point's k nearest
  neighbours, signed consistently over the k-NN graph and outward per component; normals
  stored in the file are used as given. Their signs are unreliable on thin parts and open
  pieces, so a problem with a cloud whose normals are estimated gets sign-invariant SHOT.
* **Adjacency**: the symmetrised k-NN graph (:data:`GRAPH_NEIGHBORS` neighbours), with its
  components bridged where the robust Laplacian couples them (:func:`cloud_edges`): an
  anisotropic sampling can split a k-NN graph into pieces (a dense ear or eye) that are one
  surface; a cloud's components are those of its operator.
* **Boundary**: a point is on the boundary when the largest angular gap between its neighbours,
  projected to its tangent plane, exceeds :data:`BOUNDARY_GAP` (see :func:`detect_boundary`).
  A part needs a boundary for its Dirichlet spectrum.
* **Mumford–Shah**: :class:`PointCloudMumfordShah`, the co-area length term on the robust
  Laplacian's weights (the tufted cover's edges).
"""

from __future__ import annotations

import io
import logging
import math
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .cloud_normals import (  # noqa: F401 (re-exported: normals were defined here)
    NORMAL_NEIGHBORS,
    SIGN_SAMPLE,
    SPECTRAL_DENSE,
    _reflected_agreement,
    descriptor_agreement,
    estimate_normals,
    orient_normals,
    part_shot_oriented,
    pca_normals,
)
from .errors import InputError, MeshError, MeshWarning

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: File suffixes that always hold point clouds (a ``.ply`` is a cloud when it has no faces).
POINT_CLOUD_SUFFIXES = (".xyz", ".pts", ".npy")
#: Neighbours of the k-NN adjacency graph (symmetrised).
GRAPH_NEIGHBORS = 8
#: Neighbours of the boundary test.
BOUNDARY_NEIGHBORS = 16
#: A point whose neighbours leave an angular gap larger than this (radians) around it, in its
#: tangent plane, is a boundary point. Interior points of a uniformly sampled surface have gaps
#: well below 90° with 16 neighbours (uniformly random samples of a sphere: 0.1 % above 135°); a
#: point on a straight boundary has a gap of 180°, a point one sample spacing inside about 110°.
BOUNDARY_GAP = 0.75 * math.pi
#: Connected groups of boundary points (in the k-NN graph) smaller than this are dropped as noise.
MIN_BOUNDARY_GROUP = 4
#: Neighbours of the robust Laplacian's local triangulations (the library's default).
LAPLACIAN_NEIGHBORS = 30
#: Fewest points a cloud may have.
MIN_POINTS = 16


# --------------------------------------------------------------------------------------------
# Readers
# --------------------------------------------------------------------------------------------


def ply_has_faces(data: bytes) -> bool:
    """Whether a PLY header declares a non-empty ``face`` element (False for point clouds)."""
    end = data.find(b"end_header")
    head = data[: end if end >= 0 else 4096].decode("ascii", errors="replace")
    for line in head.splitlines():
        toks = line.split()
        if len(toks) >= 3 and toks[0] == "element" and toks[1] in ("face", "tristrips"):
            try:
                return int(toks[2]) > 0
            except ValueError:
                return True
    return False


def _unit_normals_or_none(cols: FloatArray, path: Path) -> FloatArray | None:
    """Columns 4-6 of a text/array cloud as normals when they look like unit vectors."""
    nrm = np.linalg.norm(cols, axis=1)
    if np.mean(np.abs(nrm - 1.0) < 1e-2) >= 0.99:
        return cols / np.where(nrm > 0, nrm, 1.0)[:, None]
    log.debug("%s: columns 4-6 are not unit vectors; read as other data, not normals", path)
    return None


def _parse_text_cloud(data: bytes, path: Path) -> tuple[FloatArray, FloatArray | None]:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise MeshError(path, "not a text point-cloud file (expected 'x y z' per line)") from None
    lines = [ln.split("#", 1)[0].replace(",", " ").split() for ln in text.splitlines()]
    lines = [t for t in lines if t]
    if lines and len(lines[0]) == 1:  # PTS: a point count first
        lines = lines[1:]
    if not lines:
        raise MeshError(path, "point cloud is empty (no 'x y z' lines)")
    ncol = len(lines[0])
    if ncol < 3:
        raise MeshError(path, f"line 1 has {ncol} values; expected at least 'x y z'")
    bad = next((i for i, t in enumerate(lines) if len(t) != ncol), None)
    if bad is not None:
        raise MeshError(
            path, f"data line {bad + 1} has {len(lines[bad])} values, the first line {ncol}"
        )
    try:
        arr = np.array(lines, dtype=np.float64)
    except ValueError:
        raise MeshError(path, "point cloud contains non-numeric values") from None
    normals = _unit_normals_or_none(arr[:, 3:6], path) if ncol >= 6 else None
    return arr[:, :3], normals


def _parse_npy_cloud(data: bytes, path: Path) -> tuple[FloatArray, FloatArray | None]:
    try:
        arr = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise MeshError(path, f"not a NumPy .npy array ({exc})") from None
    if not isinstance(arr, np.ndarray) or arr.ndim != 2 or arr.shape[1] not in (3, 6):
        shape = getattr(arr, "shape", None)
        raise MeshError(
            path, f"expected an (n, 3) array of points or (n, 6) points + normals, got {shape}"
        )
    if not np.issubdtype(arr.dtype, np.number):
        raise MeshError(path, f"expected a numeric array, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if arr.shape[1] == 6:
        nrm = np.linalg.norm(arr[:, 3:], axis=1, keepdims=True)
        return arr[:, :3], np.divide(arr[:, 3:], nrm, out=np.zeros_like(arr[:, 3:]), where=nrm > 0)
    return arr, None


def _parse_ply_cloud(data: bytes, path: Path) -> tuple[FloatArray, FloatArray | None]:
    import trimesh

    try:
        loaded = trimesh.load(io.BytesIO(data), file_type="ply", process=False)
    except Exception as exc:  # trimesh raises many types for garbage input
        raise MeshError(path, f"cannot parse PLY file ({type(exc).__name__}: {exc})") from None
    verts = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64)
    normals = None
    try:
        vdata = loaded.metadata["_ply_raw"]["vertex"]["data"]
        names = vdata.dtype.names if hasattr(vdata, "dtype") else tuple(vdata.keys())
        if names and all(c in names for c in ("nx", "ny", "nz")):
            cols = [np.asarray(vdata[c], dtype=np.float64).reshape(-1) for c in ("nx", "ny", "nz")]
            normals = np.stack(cols, axis=1)
    except (AttributeError, KeyError, TypeError, ValueError):
        normals = None
    if normals is not None and normals.shape != verts.shape:
        normals = None
    return verts, normals


def read_point_cloud(
    path: str | Path, data: bytes | None = None
) -> tuple[FloatArray, FloatArray | None]:
    """Read the points (and normals, when the file has them) of a point-cloud file.

    Formats: ``.xyz`` / ``.pts`` (text, ``x y z [nx ny nz ...]`` per line; a leading line with
    a single count is skipped; columns 4-6 are normals when they are unit vectors, otherwise
    they are other data such as colours and ignored), ``.npy`` ((n, 3) or (n, 6) array) and
    ``.ply`` without faces (``nx ny nz`` vertex properties are the normals). ``.gz`` works too.

    Returns
    -------
    points : (n, 3) ndarray
    normals : (n, 3) ndarray or None
        Unit normals from the file, ``None`` when it has none.

    Raises
    ------
    MeshError
        Naming the file and the problem.
    """
    from .mesh import mesh_format, read_bytes

    p = Path(path)
    ext, _ = mesh_format(p)
    if data is None:
        data = read_bytes(p)
    if not data.strip():
        raise MeshError(p, "file is empty")
    if ext == ".npy":
        points, normals = _parse_npy_cloud(data, p)
    elif ext in (".xyz", ".pts"):
        points, normals = _parse_text_cloud(data, p)
    elif ext == ".ply":
        points, normals = _parse_ply_cloud(data, p)
    else:
        raise MeshError(p, f"not a point-cloud format: {ext or '(none)'!r}")
    return points, normals


def load_point_cloud(path: str | Path, name: str | None = None, data: bytes | None = None):
    """Load a point-cloud file as a :class:`~spfc_core.mesh.Shape` without faces.

    Parameters
    ----------
    path : str or Path
    name : str, optional
        Defaults to the file name without its suffixes (``scan.xyz.gz`` → ``scan``).
    data : bytes, optional
        The file's (decompressed) bytes when already read.

    Raises
    ------
    MeshError
        Naming the file and the problem.
    """
    p = Path(path)
    points, normals = read_point_cloud(p, data)
    if name is None:
        name = p.name
        for _ in range(2):
            stem, dot, suf = name.rpartition(".")
            if dot and ("." + suf.lower()) in (*POINT_CLOUD_SUFFIXES, ".ply", ".gz"):
                name = stem
    return point_cloud_shape(points, normals, name=name, source=str(p))


# --------------------------------------------------------------------------------------------
# Validation and construction
# --------------------------------------------------------------------------------------------


def validate_points(
    points: NDArray, normals: NDArray | None, source: str = "<array>"
) -> tuple[FloatArray, FloatArray | None]:
    """Check raw point-cloud arrays.

    Returns
    -------
    points : (n, 3) float64 ndarray
    normals : (n, 3) float64 unit ndarray or None
        ``None`` (with a :class:`MeshWarning`) when the given normals are unusable: then they
        are estimated.

    Raises
    ------
    MeshError
        Wrong shape, too few points, NaN/inf coordinates, or all points coincident.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise MeshError(source, f"points must be an (n, 3) array, got shape {pts.shape}")
    if len(pts) < MIN_POINTS:
        raise MeshError(
            source,
            f"point cloud has {len(pts)} points; at least {MIN_POINTS} are needed "
            "(a surface sampled densely enough for its Laplacian)",
        )
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        first = np.flatnonzero(bad)[:5].tolist()
        raise MeshError(
            source, f"{int(bad.sum())} points have NaN or inf coordinates (first: {first})"
        )
    if float(np.ptp(pts, axis=0).max()) <= 0:
        raise MeshError(source, "all points coincide")
    if normals is None:
        return pts, None
    nrm = np.asarray(normals, dtype=np.float64)
    length = np.linalg.norm(nrm, axis=1) if nrm.shape == pts.shape else None
    if length is None or not np.isfinite(nrm).all() or np.any(length < 1e-12):
        msg = "normals in the file are unusable (zero, NaN or wrong count); estimated instead"
        warnings.warn(f"{source}: {msg}", MeshWarning, stacklevel=3)
        return pts, None
    return pts, nrm / length[:, None]


def unique_points(points: NDArray, source: str = "<array>") -> tuple[IntArray, IntArray]:
    """Merge coincident points: the first occurrence of every distinct point is kept.

    Coincident points get no area in the point-cloud Laplacian, so they are merged; a
    :class:`MeshWarning` says how many. Every copy keeps its twin's results: the exports are
    per input point (``Shape.file_to_vertex`` maps each copy to the kept point).

    Returns
    -------
    keep : (n_unique,) int64 ndarray
        Index of the first occurrence of every distinct point, ascending.
    inverse : (n,) int64 ndarray
        Row in ``keep`` of every input point (its own or its twin's).
    """
    pts = np.asarray(points, dtype=np.float64)
    _, first, inverse = np.unique(pts, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    keep = first[order].astype(np.int64)
    if len(keep) < len(pts):
        warnings.warn(
            f"{source}: merged {len(pts) - len(keep)} coincident points (each kept once; the "
            "copies get their twin's match, indicator and label in the exports)",
            MeshWarning,
            stacklevel=3,
        )
    return keep, rank[np.ravel(inverse)].astype(np.int64)


def point_cloud_shape(
    points: NDArray,
    normals: NDArray | None = None,
    name: str = "cloud",
    source: str = "<array>",
):
    """A validated point-cloud :class:`~spfc_core.mesh.Shape` (no faces).

    Parameters
    ----------
    points : (n, 3) ndarray
    normals : (n, 3) ndarray, optional
        Normals from the file; estimated by PCA and oriented when omitted.

    Notes
    -----
    Coincident points are merged (:func:`unique_points`); ``vertex_ids`` gives the file index
    of every kept point and ``file_to_vertex`` the kept point of every file point.
    """
    from .mesh import Shape

    pts, nrm = validate_points(points, normals, source)
    keep, inverse = unique_points(pts, source)
    if len(keep) < MIN_POINTS:
        raise MeshError(source, f"point cloud has only {len(keep)} distinct points")
    return Shape(
        pts[keep],
        np.zeros((0, 3), dtype=np.int64),
        name=name,
        source=source,
        vertex_ids=keep,
        n_source_vertices=len(pts),
        file_to_vertex=inverse,
        point_normals=None if nrm is None else nrm[keep],
    )


def as_point_cloud(shape, name: str | None = None):
    """The vertices of a mesh as a point cloud (faces dropped; same order and file ids).

    Coincident vertices (seams of generated meshes) are merged, see :func:`unique_points`;
    every file vertex of the mesh keeps a point (its own or its twin's).
    """
    from .mesh import Shape

    keep, inverse = unique_points(shape.vertices, shape.source)
    mesh_vertex = shape.file_to_vertex
    return Shape(
        shape.vertices[keep],
        np.zeros((0, 3), dtype=np.int64),
        name=name or shape.name,
        source=shape.source,
        vertex_ids=shape.vertex_ids[keep],
        n_source_vertices=shape.n_source_vertices,
        file_to_vertex=np.where(mesh_vertex >= 0, inverse[np.clip(mesh_vertex, 0, None)], -1),
    )


# --------------------------------------------------------------------------------------------
# Neighbourhoods, normals, boundary
# --------------------------------------------------------------------------------------------


def knn(points: NDArray, k: int) -> tuple[IntArray, FloatArray]:
    """The ``k`` nearest other points of every point (3-d kd-tree).

    Returns
    -------
    idx : (n, k) int64 ndarray
    dist : (n, k) ndarray
        Euclidean distances, ascending.
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64)
    k = int(min(k, len(pts) - 1))
    dist, idx = cKDTree(pts).query(pts, k=k + 1)
    # Drop the query itself (first, unless duplicates tie with it).
    self_col = idx == np.arange(len(pts))[:, None]
    keep = ~self_col
    keep[keep.sum(axis=1) > k, -1] = False
    idx = idx[keep].reshape(len(pts), k).astype(np.int64)
    dist = dist[keep].reshape(len(pts), k)
    return idx, dist


def knn_edges(points: NDArray, k: int = GRAPH_NEIGHBORS) -> IntArray:
    """(e, 2) unique undirected edges of the symmetrised k-NN graph, sorted pairs."""
    idx, _ = knn(points, k)
    n = len(idx)
    a = np.repeat(np.arange(n, dtype=np.int64), idx.shape[1])
    b = idx.ravel()
    e = np.sort(np.stack([a, b], axis=1), axis=1)
    e = e[e[:, 0] != e[:, 1]]
    keys = np.unique(e[:, 0] * np.int64(n) + e[:, 1])
    return np.stack([keys // n, keys % n], axis=1)


def bridge_components(points: NDArray, edges: IntArray, coupling: sp.spmatrix) -> IntArray:
    """Edges that join the components of a graph where a coupling matrix links them.

    The shortest coupled pair between two components is added first, and so on (Kruskal on
    the components): the fewest and shortest bridges that make every set of components joined
    by ``coupling`` one component. Components that ``coupling`` does not link stay apart.

    Parameters
    ----------
    points : (n, 3) ndarray
    edges : (e, 2) int ndarray
        The graph (undirected).
    coupling : (n, n) sparse matrix
        Nonzero off-diagonal entries are the candidate bridges (the robust Laplacian).

    Returns
    -------
    (b, 2) int64 ndarray
        Bridges, sorted pairs; empty when the graph is connected.
    """
    from scipy.sparse.csgraph import connected_components

    n = len(points)
    graph = sp.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    n_comp, lab = connected_components(graph, directed=False)
    if n_comp == 1:
        return np.zeros((0, 2), dtype=np.int64)
    c = sp.coo_matrix(coupling)
    cross = (c.data != 0) & (lab[c.row] != lab[c.col])
    pairs = np.unique(np.sort(np.stack([c.row[cross], c.col[cross]], axis=1), axis=1), axis=0)
    length = np.linalg.norm(points[pairs[:, 0]] - points[pairs[:, 1]], axis=1)
    parent = np.arange(n_comp)

    def root(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    bridges = []
    for i in np.argsort(length, kind="stable"):
        ra, rb = root(lab[pairs[i, 0]]), root(lab[pairs[i, 1]])
        if ra != rb:
            parent[ra] = rb
            bridges.append(pairs[i])
    return np.asarray(bridges, dtype=np.int64).reshape(-1, 2)


def cloud_edges(points: NDArray, coupling: sp.spmatrix, k: int = GRAPH_NEIGHBORS) -> IntArray:
    """(e, 2) edges of a cloud: the symmetrised k-NN graph plus its :func:`bridge_components`.

    An uneven sampling splits the k-NN graph of one surface into pieces (the SHREC'16 wolf's
    eyes: 289 points each, 2-3 median spacings from the head); the robust Laplacian
    (``coupling``) still links them, and its components are the cloud's components. A cloud
    whose Laplacian is disconnected stays disconnected.
    """
    pts = np.asarray(points, dtype=np.float64)
    e = knn_edges(pts, k)
    bridges = bridge_components(pts, e, coupling)
    if len(bridges) == 0:
        return e
    n = np.int64(len(pts))
    keys = np.unique(np.r_[e[:, 0] * n + e[:, 1], bridges[:, 0] * n + bridges[:, 1]])
    return np.stack([keys // n, keys % n], axis=1)


def largest_angular_gap(
    points: NDArray, normals: NDArray, k: int = BOUNDARY_NEIGHBORS
) -> FloatArray:
    """(n,) largest angle (radians) between consecutive neighbours around each point.

    The ``k`` nearest neighbours are projected to the tangent plane (normal ``normals[i]``) and
    sorted by angle; the result is the largest difference between consecutive angles, the
    wrap-around included (2π when all project to one direction).
    """
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    idx, _ = knn(pts, k)
    # Tangent basis (u, v) orthogonal to each normal.
    helper = np.where(np.abs(nrm[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(nrm, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(nrm, u)
    d = pts[idx] - pts[:, None, :]
    ang = np.sort(np.arctan2(np.einsum("nkj,nj->nk", d, v), np.einsum("nkj,nj->nk", d, u)), 1)
    gaps = np.diff(np.c_[ang, ang[:, :1] + 2.0 * math.pi], axis=1)
    return gaps.max(axis=1)


def detect_boundary(
    points: NDArray,
    normals: NDArray,
    k: int = BOUNDARY_NEIGHBORS,
    max_gap: float = BOUNDARY_GAP,
    min_group: int = MIN_BOUNDARY_GROUP,
) -> IntArray:
    """Boundary points of a point cloud by the angular-gap test.

    A point is a boundary point when its ``k`` neighbours, projected to its tangent plane,
    leave an angular gap larger than ``max_gap`` (:func:`largest_angular_gap`). Connected
    groups (in the k-NN graph) of fewer than ``min_group`` boundary points are dropped: a real
    boundary is a curve, isolated hits are sampling noise.

    Returns
    -------
    (b,) int64 ndarray
        Sorted indices of the boundary points (empty for a closed surface).
    """
    from scipy.sparse.csgraph import connected_components

    gap = largest_angular_gap(points, normals, k)
    cand = np.flatnonzero(gap > max_gap)
    if len(cand) == 0 or min_group <= 1:
        return cand.astype(np.int64)
    e = knn_edges(points, k)
    mask = np.zeros(len(gap), dtype=bool)
    mask[cand] = True
    e = e[mask[e[:, 0]] & mask[e[:, 1]]]
    n = len(gap)
    graph = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, lab = connected_components(graph, directed=False)
    sizes = np.bincount(lab[cand], minlength=lab.max() + 1)
    return cand[sizes[lab[cand]] >= min_group].astype(np.int64)


# --------------------------------------------------------------------------------------------
# Operators and geodesics
# --------------------------------------------------------------------------------------------


def point_cloud_operators(
    points: NDArray, source: str = "<array>", n_neighbors: int = LAPLACIAN_NEIGHBORS
) -> tuple[sp.csr_matrix, FloatArray]:
    """Stiffness and lumped mass of the robust point-cloud Laplacian (Sharp & Crane 2020).

    Returns
    -------
    stiffness : (n, n) csr_matrix
        Symmetric positive semi-definite, non-positive off-diagonal (intrinsic Delaunay).
    mass : (n,) ndarray
        Lumped areas; their sum approximates the surface area.
    """
    import robust_laplacian

    pts = np.ascontiguousarray(points, dtype=np.float64)
    k = int(min(n_neighbors, len(pts) - 1))
    try:
        L, M = robust_laplacian.point_cloud_laplacian(pts, n_neighbors=k)
    except Exception as exc:  # the C++ core raises RuntimeError on degenerate input
        raise MeshError(
            source, f"cannot build the point-cloud Laplacian ({type(exc).__name__}: {exc})"
        ) from None
    mass = np.asarray(M.diagonal(), dtype=np.float64)
    if not np.all(mass > 0):
        raise MeshError(source, f"{int((mass <= 0).sum())} points get no area (duplicates?)")
    return sp.csr_matrix(L, dtype=np.float64), mass


def heat_distance_solver(points: NDArray, source: str = "<array>", t_coef: float = 1.0):
    """potpourri3d's point-cloud heat-method solver (``compute_distance(i)`` → (n,))."""
    import potpourri3d as pp3d

    try:
        return pp3d.PointCloudHeatSolver(np.ascontiguousarray(points, dtype=np.float64), t_coef)
    except Exception as exc:
        raise MeshError(
            source, f"cannot build the point-cloud geodesic solver ({type(exc).__name__}: {exc})"
        ) from None


def heat_geodesic_diameter(shape, sweeps: int = 3) -> float:
    """Approximate maximal geodesic distance of a point cloud by farthest-point heat sweeps."""
    solver = heat_distance_solver(shape.vertices, shape.source)
    start = int(np.flatnonzero(shape.component_labels == 0)[0])
    best = 0.0
    for _ in range(max(1, int(sweeps))):
        d = np.asarray(solver.compute_distance(start), dtype=np.float64)
        d[(shape.component_labels != shape.component_labels[start]) | ~np.isfinite(d)] = -1.0
        far = int(np.argmax(d))
        if d[far] <= best:
            break
        best, start = float(d[far]), far
    return best


# --------------------------------------------------------------------------------------------
# Mumford–Shah on a point cloud
# --------------------------------------------------------------------------------------------


class PointCloudMumfordShah:
    """Mumford–Shah length term of :class:`~spfc_core.segmentation.MumfordShah` on a cloud.

    The mesh term integrates ``ξ(v) |∇v|`` over triangles. Here the gradient magnitude at a
    point comes from the robust Laplacian's edge weights ``w_ij`` (the tufted cover's
    cotangents): ``e_i = ½ Σ_j w_ij (v_i - v_j)²`` splits the Dirichlet energy ``vᵀLv`` over
    the points, ``|∇v|_i ≈ sqrt(e_i / s_i)``, so ``∫ ξ |∇v| ≈ Σ_i ξ_i sqrt(s_i e_i)``. For a
    smooth transition this is the co-area length of the mesh term (same weights apply);
    ``δ`` smooths ``sqrt`` at flat points as on the mesh.

    Parameters
    ----------
    full : Shape
        A point cloud (uses its ``stiffness`` and ``mass``).
    sigma, delta : float
        As in :class:`~spfc_core.segmentation.MumfordShah`.
    """

    def __init__(self, full, sigma: float = 0.2, delta: float = 1e-6):
        self.n = full.n_vertices
        off = -sp.triu(full.stiffness, k=1).tocoo()
        keep = off.data > 0
        rows, cols, w = off.row[keep], off.col[keep], off.data[keep]
        self.W = sp.coo_matrix(
            (np.r_[w, w], (np.r_[rows, cols], np.r_[cols, rows])), shape=(self.n, self.n)
        ).tocsr()
        self.deg = np.asarray(self.W.sum(axis=1)).ravel()
        self.mass = np.asarray(full.mass, dtype=np.float64)
        sqrt_area = float(np.sqrt(full.area))
        self.norm = 1.0 / sqrt_area
        self.eps2 = (self.mass * delta / sqrt_area) ** 2
        self.sigma = float(sigma)

    def energy_and_grad(self, z: FloatArray) -> tuple[float, FloatArray]:
        """MS(z) and its gradient; ``z`` : (n,) ndarray."""
        z = np.asarray(z, dtype=np.float64)
        if z.shape != (self.n,):
            raise InputError("z", f"expected shape ({self.n},), got {z.shape}")
        v = z / 6.0 + 0.5
        Wv = self.W @ v
        e = 0.5 * (self.deg * v * v - 2.0 * v * Wv + self.W @ (v * v))
        e = np.maximum(e, 0.0)
        D = np.sqrt(self.mass * e + self.eps2)
        s2 = self.sigma**2
        dv = v - 0.5
        xi = np.exp(-(dv * dv) / (2.0 * s2))
        dxi = -dv / s2 * xi
        energy = float(np.dot(xi, D))
        a = np.divide(xi * self.mass, 2.0 * D, out=np.zeros_like(D), where=D > 1e-300)
        # d/dv_k Σ_i a_i e_i = Σ_j w_kj (a_k + a_j)(v_k - v_j)
        g = a * (self.deg * v - Wv) + v * (self.W @ a) - self.W @ (a * v)
        g += dxi * D
        return energy * self.norm, g * (self.norm / 6.0)
