"""Point descriptors: SHOT, and what descriptors share (projection, ground-truth ranks).

SHOT (Tombari, Salti, Di Stefano 2010) is implemented from its mathematical description, with two
selectable behaviours (``variant=``):

``"official"``
    The algorithm as fixed in the reference implementation in 2017: local reference frame (LRF)
    weights ``R - ||q||``, cosine-bin interpolation wrapping modulo ``n_bins + 1`` (that is, no
    wrap at all, the bin centres are ``0..n_bins``), azimuth interpolation wrapping over all 32
    volumes, and a tie-break for the LRF sign disambiguation on the 5 neighbours of median
    distance.
``"pfm"``
    The port used by PFM / Non-Rigid Puzzles / FSPM: LRF weights ``R - ||q||**2`` (squared
    distance, so the frame depends on the units), cosine neighbour bin modulo ``n_bins``
    (contributions above the last-but-one centre leak into bin 0), azimuth neighbour modulo 28
    (the old PCL bug: sector 7 leaks into sector 1, sector 0 into sector 6), no tie-break.

Neighbourhoods are Euclidean balls of one **absolute** radius ``R`` (use the same ``R`` for a part
and its full shape, e.g. :func:`shot_radius` of the full shape) found with a kd-tree; the query
vertex itself is excluded. Descriptors have ``32 * (n_bins + 1)`` entries (352 for 10 bins),
volume-major: entry ``v * (n_bins + 1) + b`` is cosine bin ``b`` of volume ``v``, where
``v = 4 * azimuth_sector + 2 * outer + up``.

Degenerate vertices
-------------------
A vertex whose ball holds fewer than ``max(min_neighbors, 5)`` other vertices, or whose LRF is not
defined (collinear neighbourhood, non-positive total LRF weight), gets the **all-zero**
descriptor (never NaN). All other descriptors have unit L2 norm. ``shot(..., return_valid=True)``
also returns the mask of non-degenerate vertices. An all-zero row is at distance 1 from every
unit descriptor and projects to zero with :func:`project`, so it carries no information into the
data term.

HKS and WKS, the spectral descriptors, are in :mod:`spfc_core.spectral_descriptors` and are
importable from here too.
"""

from __future__ import annotations

import logging
import math

import numba as nb
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .errors import InputError
from .mesh import Shape
from .spectral_descriptors import hks, hks_times, wks, wks_energies  # noqa: F401 (re-exported)

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: Number of spatial volumes of SHOT (8 azimuth x 2 elevation x 2 radial).
N_VOLUMES = 32
#: Minimum number of neighbours for the local reference frame (as in the port and in PCL).
LRF_MIN_NEIGHBORS = 5
#: Size of the median-distance subset used by the official tie-break.
_TIE_BREAK_K = 5
_VARIANTS = ("official", "pfm")


# --------------------------------------------------------------------------------------------
# Radius helpers
# --------------------------------------------------------------------------------------------


def shot_radius(full: Shape, fraction: float = 0.05) -> float:
    """SHOT support radius ``fraction * sqrt(area(full))``.

    Use the value of the **full** shape for the full shape and all its parts. Reference codes use
    0.04–0.06 (PFM 0.04, PFM legacy 0.05, a multi-part demo 0.06).

    Parameters
    ----------
    full : Shape
    fraction : float

    Returns
    -------
    float
        Radius in the shape's units.
    """
    if not np.isfinite(fraction) or fraction <= 0:
        raise InputError("fraction", f"must be a positive number, got {fraction!r}")
    return float(fraction * math.sqrt(full.area))


def geodesic_diameter(shape: Shape, sweeps: int = 3) -> float:
    """Approximate maximal geodesic distance by repeated farthest-point Dijkstra sweeps.

    Distances are shortest paths along mesh edges (they overestimate surface geodesics by a few
    per cent on irregular meshes); each sweep restarts from the farthest vertex found so far, which
    gives a lower bound of the graph diameter that is usually tight after 2–3 sweeps. Only the
    largest connected component is used. Cost: ``sweeps`` single-source Dijkstra runs.

    Point clouds use heat-method geodesics instead of k-NN graph paths
    (:func:`spfc_core.pointcloud.heat_geodesic_diameter`).

    Returns
    -------
    float
        Approximate diameter in the shape's units.
    """
    if shape.is_point_cloud:
        from .pointcloud import heat_geodesic_diameter

        return heat_geodesic_diameter(shape, sweeps=sweeps)
    e = shape.edges
    length = np.linalg.norm(shape.vertices[e[:, 0]] - shape.vertices[e[:, 1]], axis=1)
    n = shape.n_vertices
    graph = sp.coo_matrix((length, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    start = int(np.flatnonzero(shape.component_labels == 0)[0])
    best = 0.0
    for _ in range(max(1, int(sweeps))):
        d = dijkstra(graph, directed=False, indices=start)
        d[~np.isfinite(d)] = -1.0
        far = int(np.argmax(d))
        if d[far] <= best:
            break
        best = float(d[far])
        start = far
    return best


def radius_from_geodesic_diameter(full: Shape, fraction: float = 0.09, sweeps: int = 3) -> float:
    """SHOT radius as a fraction of the (approximate) maximal geodesic distance of ``full``.

    The paper (§5.1) uses about 9 % of the maximal pairwise geodesic distance; see
    :func:`geodesic_diameter` for the approximation.
    """
    if not np.isfinite(fraction) or fraction <= 0:
        raise InputError("fraction", f"must be a positive number, got {fraction!r}")
    return float(fraction * geodesic_diameter(full, sweeps=sweeps))


def face_sum_normals(shape: Shape) -> FloatArray:
    """Vertex normals as the normalised sum of the **unit** normals of the incident faces.

    This is the (unweighted) normal of the SHOT port used by PFM. Vertices whose sum vanishes get
    a zero normal. A point cloud has no faces: its oriented PCA (or file) normals are used.

    Returns
    -------
    (n, 3) ndarray
    """
    if shape.is_point_cloud:
        return shape.vertex_normals
    fn = shape.face_normals
    acc = np.zeros((shape.n_vertices, 3))
    for c in range(3):
        acc += np.stack(
            [
                np.bincount(shape.faces[:, c], weights=fn[:, j], minlength=shape.n_vertices)
                for j in range(3)
            ],
            axis=1,
        )
    nrm = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.divide(acc, nrm, out=np.zeros_like(acc), where=nrm > 0)


# --------------------------------------------------------------------------------------------
# Numba kernels
# --------------------------------------------------------------------------------------------


@nb.njit(cache=True)
def _eigh3(mat: NDArray) -> tuple[NDArray, NDArray]:
    """Eigen-decomposition of a symmetric 3x3 matrix by cyclic Jacobi rotations.

    Returns ascending eigenvalues (3,) and the eigenvectors as columns (3, 3).
    """
    a = mat.copy()
    v = np.eye(3)
    scale = 0.0
    for i in range(3):
        for j in range(3):
            scale += a[i, j] * a[i, j]
    for _ in range(60):
        off = a[0, 1] ** 2 + a[0, 2] ** 2 + a[1, 2] ** 2
        if off <= 1e-32 * scale:
            break
        for r in range(3):
            p = 0 if r < 2 else 1
            q = 1 if r == 0 else 2
            apq = a[p, q]
            if apq == 0.0:
                continue
            theta = (a[q, q] - a[p, p]) / (2.0 * apq)
            t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
            if theta < 0.0:
                t = -t
            c = 1.0 / math.sqrt(t * t + 1.0)
            s = t * c
            for k in range(3):  # a <- a J
                akp = a[k, p]
                akq = a[k, q]
                a[k, p] = c * akp - s * akq
                a[k, q] = s * akp + c * akq
            for k in range(3):  # a <- J^T a
                apk = a[p, k]
                aqk = a[q, k]
                a[p, k] = c * apk - s * aqk
                a[q, k] = s * apk + c * aqk
            for k in range(3):
                vkp = v[k, p]
                vkq = v[k, q]
                v[k, p] = c * vkp - s * vkq
                v[k, q] = s * vkp + c * vkq
    w = np.empty(3)
    vec = np.empty((3, 3))
    order = np.empty(3, dtype=np.int64)
    for i in range(3):
        order[i] = i
    for i in range(3):  # selection sort, ascending
        for j in range(i + 1, 3):
            if a[order[j], order[j]] < a[order[i], order[i]]:
                tmp = order[i]
                order[i] = order[j]
                order[j] = tmp
    for i in range(3):
        w[i] = a[order[i], order[i]]
        for k in range(3):
            vec[k, i] = v[k, order[i]]
    return w, vec


@nb.njit(cache=True)
def _disambiguate(q: NDArray, axis: NDArray, median_set: NDArray, tie_break: bool) -> None:
    """Flip ``axis`` in place so that most offsets have a non-negative projection on it."""
    pos = 0
    neg = 0
    for k in range(q.shape[0]):
        if q[k, 0] * axis[0] + q[k, 1] * axis[1] + q[k, 2] * axis[2] >= 0.0:
            pos += 1
        else:
            neg += 1
    if tie_break and pos == neg:
        pos = 0
        neg = 0
        for t in range(median_set.shape[0]):
            k = median_set[t]
            if q[k, 0] * axis[0] + q[k, 1] * axis[1] + q[k, 2] * axis[2] >= 0.0:
                pos += 1
            else:
                neg += 1
    if pos < neg:
        for a in range(3):
            axis[a] = -axis[a]


@nb.njit(cache=True)
def _lrf_kernel(q: NDArray, dist: NDArray, radius: float, pfm: bool, frame: NDArray) -> bool:
    """Fill ``frame`` (3, 3) with rows x, y, z of the LRF of offsets ``q`` (m, 3).

    Returns False when the frame is undefined.
    """
    m = q.shape[0]
    if m < LRF_MIN_NEIGHBORS:
        return False
    cov = np.zeros((3, 3))
    wsum = 0.0
    for k in range(m):
        w = radius - dist[k] * dist[k] if pfm else radius - dist[k]
        wsum += w
        for a in range(3):
            for b in range(3):
                cov[a, b] += w * q[k, a] * q[k, b]
    if wsum == 0.0 or not np.isfinite(wsum):
        return False
    if not pfm and wsum < 0.0:
        return False
    cov /= wsum
    evals, evecs = _eigh3(cov)  # ascending: z = smallest, x = largest
    scale = max(abs(evals[0]), abs(evals[2]))
    if scale <= 0.0 or not np.isfinite(scale):
        return False
    # collinear neighbourhood (two vanishing eigenvalues) or isotropic one: axes undefined
    if abs(evals[1]) <= 1e-12 * scale and abs(evals[0]) <= 1e-12 * scale:
        return False
    if evals[2] - evals[0] <= 1e-12 * scale:
        return False
    x = evecs[:, 2].copy()
    z = evecs[:, 0].copy()
    median_set = np.empty(0, dtype=np.int64)
    if not pfm:
        order = np.argsort(dist)
        k = min(_TIE_BREAK_K, m)
        lo = min(max(0, m // 2 - k // 2), m - k)
        median_set = order[lo : lo + k]
    _disambiguate(q, x, median_set, not pfm)
    _disambiguate(q, z, median_set, not pfm)
    frame[0, :] = x
    frame[2, :] = z
    frame[1, 0] = z[1] * x[2] - z[2] * x[1]
    frame[1, 1] = z[2] * x[0] - z[0] * x[2]
    frame[1, 2] = z[0] * x[1] - z[1] * x[0]
    return True


@nb.njit(cache=True)
def _accumulate_kernel(
    local: NDArray,
    dist: NDArray,
    cosine: NDArray,
    radius: float,
    n_bins: int,
    pfm: bool,
    interpolate: bool,
    out: NDArray,
) -> None:
    """Add the contributions of neighbours to the histogram ``out`` (32 * (n_bins + 1),).

    ``local`` (m, 3) are neighbour offsets in LRF coordinates, ``dist`` (m,) their norms,
    ``cosine`` (m,) the cosines between neighbour normals and the LRF z axis.
    """
    nb1 = n_bins + 1
    wrap_cos = n_bins if pfm else nb1
    wrap_az = 28 if pfm else N_VOLUMES
    eps = 1e-15 * radius
    half = 0.5 * radius
    quarter = 0.25 * radius
    three_q = 0.75 * radius
    sector = math.pi / 4.0
    for k in range(local.shape[0]):
        r = dist[k]
        if r <= eps:
            continue  # coincident point: angles undefined
        lx = local[k, 0]
        ly = local[k, 1]
        lz = local[k, 2]
        if abs(lx) < eps:
            lx = 0.0
        if abs(ly) < eps:
            ly = 0.0
        if abs(lz) < eps:
            lz = 0.0
        c = min(1.0, max(-1.0, cosine[k]))
        t = (1.0 + c) * n_bins / 2.0
        s = int(math.floor(t + 0.5))
        if s > n_bins:
            s = n_bins
        up = 1 if lz > 0.0 else 0
        outer = 1 if r > half else 0
        has_az = not (lx == 0.0 and ly == 0.0)
        alpha = math.atan2(ly, lx) if has_az else 0.0
        if alpha >= math.pi:
            alpha = -math.pi
        a = int(math.floor((alpha + math.pi) / sector))
        if a > 7:
            a = 7
        if a < 0:
            a = 0
        d = 4 * a + 2 * outer + up
        if not interpolate:
            out[d * nb1 + s] += 1.0
            continue
        wbase = 0.0
        # cosine
        dc = t - s
        wbase += 1.0 - abs(dc)
        if dc > 0.0:
            out[d * nb1 + (s + 1) % wrap_cos] += dc
        elif dc < 0.0:
            out[d * nb1 + (s - 1 + wrap_cos) % wrap_cos] += -dc
        # radial
        if outer == 1:
            dr = (r - three_q) / half
            if r > three_q:
                wbase += 1.0 - dr
            else:
                wbase += 1.0 + dr
                out[(d - 2) * nb1 + s] += -dr
        else:
            dr = (r - quarter) / half
            if r < quarter:
                wbase += 1.0 + dr
            else:
                wbase += 1.0 - dr
                out[(d + 2) * nb1 + s] += dr
        # elevation (angle from +z, degrees)
        phi = math.degrees(math.acos(min(1.0, max(-1.0, lz / r))))
        if up == 0:
            de = (phi - 135.0) / 90.0
            if phi > 135.0:
                wbase += 1.0 - de
            else:
                wbase += 1.0 + de
                out[(d + 1) * nb1 + s] += -de
        else:
            de = (phi - 45.0) / 90.0
            if phi < 45.0:
                wbase += 1.0 + de
            else:
                wbase += 1.0 - de
                out[(d - 1) * nb1 + s] += de
        # azimuth
        if has_az:
            centre = -math.pi + sector * (a + 0.5)
            da = (alpha - centre) / sector
            da = min(0.5, max(-0.5, da))
            if da > 0.0:
                wbase += 1.0 - da
                out[((d + 4) % wrap_az) * nb1 + s] += da
            else:
                wbase += 1.0 + da
                out[((d - 4 + wrap_az) % wrap_az) * nb1 + s] += -da
        out[d * nb1 + s] += wbase


@nb.njit(cache=True)
def _shot_kernel(
    points: NDArray,
    normals: NDArray,
    indptr: NDArray,
    indices: NDArray,
    radius: float,
    n_bins: int,
    pfm: bool,
    interpolate: bool,
    min_count: int,
    fold: bool,
    out: NDArray,
    valid: NDArray,
) -> None:
    n = points.shape[0]
    frame = np.zeros((3, 3))
    for i in range(n):
        lo = indptr[i]
        hi = indptr[i + 1]
        m = hi - lo
        if m < min_count:
            continue
        q = np.empty((m, 3))
        dist = np.empty(m)
        for t in range(m):
            j = indices[lo + t]
            for a in range(3):
                q[t, a] = points[j, a] - points[i, a]
            dist[t] = math.sqrt(q[t, 0] ** 2 + q[t, 1] ** 2 + q[t, 2] ** 2)
        if not _lrf_kernel(q, dist, radius, pfm, frame):
            continue
        local = np.empty((m, 3))
        cosine = np.empty(m)
        for t in range(m):
            for a in range(3):
                local[t, a] = q[t, 0] * frame[a, 0] + q[t, 1] * frame[a, 1] + q[t, 2] * frame[a, 2]
            j = indices[lo + t]
            cosine[t] = (
                normals[j, 0] * frame[2, 0]
                + normals[j, 1] * frame[2, 1]
                + normals[j, 2] * frame[2, 2]
            )
            if fold:  # sign-invariant: |cos| stretched over all the cosine bins
                cosine[t] = 2.0 * abs(cosine[t]) - 1.0
        row = out[i]
        _accumulate_kernel(local, dist, cosine, radius, n_bins, pfm, interpolate, row)
        nrm = 0.0
        for t in range(row.shape[0]):
            nrm += row[t] * row[t]
        if nrm > 0.0 and np.isfinite(nrm):
            nrm = math.sqrt(nrm)
            for t in range(row.shape[0]):
                row[t] /= nrm
            valid[i] = True
        else:
            row[:] = 0.0


# --------------------------------------------------------------------------------------------
# SHOT: public API
# --------------------------------------------------------------------------------------------


def _check_variant(variant: str) -> bool:
    if variant not in _VARIANTS:
        raise InputError("variant", f"must be one of {_VARIANTS}, got {variant!r}")
    return variant == "pfm"


def _check_bins(n_bins: int) -> int:
    if int(n_bins) != n_bins or n_bins < 1:
        raise InputError("n_bins", f"must be a positive integer, got {n_bins!r}")
    return int(n_bins)


def _check_radius(radius: float) -> float:
    r = float(radius)
    if not np.isfinite(r) or r <= 0:
        raise InputError("radius", f"must be a positive finite number, got {radius!r}")
    return r


def local_reference_frame(offsets: NDArray, radius: float, variant: str = "official") -> FloatArray:
    """SHOT local reference frame of a neighbourhood.

    Parameters
    ----------
    offsets : (m, 3) ndarray
        Neighbour positions minus the feature point (the feature point itself excluded).
    radius : float
        Support radius ``R`` (enters the weights ``R - ||q||`` or, for ``"pfm"``, ``R - ||q||^2``).
    variant : {"official", "pfm"}

    Returns
    -------
    (3, 3) ndarray
        Rows are the unit axes x, y, z (right-handed, ``y = z x x``).

    Raises
    ------
    InputError
        If fewer than 5 neighbours are given or the frame is undefined.
    """
    pfm = _check_variant(variant)
    r = _check_radius(radius)
    q = np.ascontiguousarray(offsets, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 3:
        raise InputError("offsets", f"must be an (m, 3) array, got shape {q.shape}")
    frame = np.zeros((3, 3))
    ok = _lrf_kernel(q, np.linalg.norm(q, axis=1), r, pfm, frame)
    if not ok:
        raise InputError(
            "offsets",
            f"local reference frame undefined for {len(q)} neighbours "
            f"(needs >= {LRF_MIN_NEIGHBORS}, not collinear)",
        )
    return frame


def shot_histogram(
    local: NDArray,
    cosine: NDArray,
    radius: float,
    n_bins: int = 10,
    variant: str = "official",
    interpolate: bool = True,
) -> FloatArray:
    """Raw (unnormalised) SHOT histogram of neighbours already expressed in the LRF.

    This is the accumulation step of :func:`shot`, exposed for testing and inspection.

    Parameters
    ----------
    local : (m, 3) ndarray
        Neighbour offsets in LRF coordinates (x, y, z), all with norm <= ``radius``.
    cosine : (m,) ndarray
        Cosine between each neighbour's normal and the LRF z axis.
    radius : float
    n_bins : int
        Cosine bins; each volume holds ``n_bins + 1`` entries.
    variant : {"official", "pfm"}
    interpolate : bool
        Quadrilinear interpolation (True) or hard binning, one count per neighbour (False).

    Returns
    -------
    (32 * (n_bins + 1),) ndarray
    """
    pfm = _check_variant(variant)
    nbins = _check_bins(n_bins)
    r = _check_radius(radius)
    loc = np.ascontiguousarray(local, dtype=np.float64)
    cos = np.ascontiguousarray(cosine, dtype=np.float64).reshape(-1)
    if loc.ndim != 2 or loc.shape[1] != 3:
        raise InputError("local", f"must be an (m, 3) array, got shape {loc.shape}")
    if cos.shape[0] != loc.shape[0]:
        raise InputError("cosine", f"has {cos.shape[0]} entries but local has {loc.shape[0]} rows")
    out = np.zeros(N_VOLUMES * (nbins + 1))
    _accumulate_kernel(loc, np.linalg.norm(loc, axis=1), cos, r, nbins, pfm, bool(interpolate), out)
    return out


def radius_neighbors(points: NDArray, radius: float) -> tuple[NDArray, NDArray]:
    """Euclidean ball neighbourhoods (query point excluded) in CSR form.

    Parameters
    ----------
    points : (n, 3) ndarray
    radius : float

    Returns
    -------
    indptr : (n + 1,) int64 ndarray
    indices : (nnz,) int64 ndarray
        Neighbours of point ``i`` are ``indices[indptr[i]:indptr[i + 1]]`` (ascending).
    """
    pts = np.asarray(points, dtype=np.float64)
    n = len(pts)
    pairs = cKDTree(pts).query_pairs(radius, output_type="ndarray").astype(np.int64)
    rows = np.concatenate([pairs[:, 0], pairs[:, 1]])
    cols = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.argsort(rows * max(n, 1) + cols)
    indices = np.ascontiguousarray(cols[order])
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    return indptr, indices


def shot(
    shape: Shape,
    radius: float,
    n_bins: int = 10,
    variant: str = "official",
    min_neighbors: int = 3,
    normals: NDArray | str | None = None,
    interpolate: bool = True,
    dtype: type = np.float64,
    return_valid: bool = False,
    sign_invariant: bool = False,
) -> FloatArray | tuple[FloatArray, NDArray]:
    """SHOT descriptors of every vertex.

    Parameters
    ----------
    shape : Shape
    radius : float
        Absolute support radius (same value for a part and its full shape, see
        :func:`shot_radius`).
    n_bins : int
        Cosine bins; the descriptor has ``32 * (n_bins + 1)`` entries (352 for 10).
    variant : {"official", "pfm"}
        See the module docstring.
    min_neighbors : int
        Vertices with fewer neighbours (query excluded) get the all-zero descriptor; the LRF
        needs at least 5 in any case, so the effective minimum is ``max(min_neighbors, 5)``.
    normals : (n, 3) ndarray or {"face_sum", "area"}, optional
        Vertex normals. Default / ``"face_sum"``: normalised sum of unit face normals (as in the
        PFM port, :func:`face_sum_normals`); ``"area"``: :attr:`Shape.vertex_normals`.
    interpolate : bool
        Quadrilinear interpolation (default) or hard binning.
    dtype : numpy float type
        Output type (computation is in float64).
    return_valid : bool
        Also return the ``(n,)`` bool mask of non-degenerate vertices.
    sign_invariant : bool
        Bin ``2 |cos| - 1`` instead of the cosine between a neighbour's normal and the LRF's z
        axis: the descriptor no longer depends on the signs of the normals (for point clouds,
        whose estimated normals have unreliable signs; see :mod:`spfc_core.cloud_normals`).
        The LRF itself never depends on the normals.

    Returns
    -------
    descr : (n, 32 * (n_bins + 1)) ndarray
        Unit L2 rows; all-zero rows for degenerate vertices. Never NaN.
    valid : (n,) bool ndarray
        Only if ``return_valid``.
    """
    if not isinstance(shape, Shape):
        raise InputError("shape", f"must be a Shape, got {type(shape).__name__}")
    pfm = _check_variant(variant)
    nbins = _check_bins(n_bins)
    r = _check_radius(radius)
    if int(min_neighbors) != min_neighbors or min_neighbors < 0:
        raise InputError("min_neighbors", f"must be a non-negative integer, got {min_neighbors!r}")
    n = shape.n_vertices
    if normals is None or (isinstance(normals, str) and normals == "face_sum"):
        nrm = face_sum_normals(shape)
    elif isinstance(normals, str) and normals == "area":
        nrm = shape.vertex_normals
    elif isinstance(normals, str):
        raise InputError(
            "normals", f"must be 'face_sum', 'area' or an (n, 3) array, got {normals!r}"
        )
    else:
        nrm = np.asarray(normals, dtype=np.float64)
        if nrm.shape != (n, 3):
            raise InputError(
                "normals", f"must have shape ({n}, 3) for {shape.name}, got {nrm.shape}"
            )
        if not np.isfinite(nrm).all():
            raise InputError("normals", "contains NaN or inf")
    nrm = np.ascontiguousarray(nrm)
    indptr, indices = radius_neighbors(shape.vertices, r)
    out = np.zeros((n, N_VOLUMES * (nbins + 1)))
    valid = np.zeros(n, dtype=np.bool_)
    min_count = max(int(min_neighbors), LRF_MIN_NEIGHBORS)
    _shot_kernel(
        shape.vertices,
        nrm,
        indptr,
        indices,
        r,
        nbins,
        pfm,
        bool(interpolate),
        min_count,
        bool(sign_invariant),
        out,
        valid,
    )
    n_bad = int(n - valid.sum())
    if n_bad:
        log.info(
            "%s: %d of %d vertices have degenerate SHOT neighbourhoods (R=%.4g); "
            "their descriptors are all-zero",
            shape.name,
            n_bad,
            n,
            r,
        )
    out = out.astype(dtype, copy=False)
    return (out, valid) if return_valid else out


# --------------------------------------------------------------------------------------------
# Projection and evaluation helpers
# --------------------------------------------------------------------------------------------


def project(descr: NDArray, evecs: NDArray, mass: NDArray) -> FloatArray:
    """Spectral coefficients of descriptor functions: ``evecs.T @ (mass[:, None] * descr)``.

    Parameters
    ----------
    descr : (n, d) ndarray
    evecs : (n, k) ndarray
    mass : (n,) ndarray
        Lumped mass (vertex areas).

    Returns
    -------
    (k, d) ndarray
    """
    f = np.asarray(descr, dtype=np.float64)
    vec = np.asarray(evecs, dtype=np.float64)
    m = np.asarray(mass, dtype=np.float64).reshape(-1)
    if f.ndim == 1:
        f = f[:, None]
    if f.ndim != 2 or vec.ndim != 2 or f.shape[0] != vec.shape[0] or m.shape[0] != f.shape[0]:
        raise InputError(
            "project",
            f"descr {f.shape}, evecs {vec.shape} and mass {m.shape} "
            "must have the same number of rows n",
        )
    return vec.T @ (m[:, None] * f)


def gt_match_ranks(
    part_descr: NDArray, full_descr: NDArray, gt: NDArray, chunk: int = 512
) -> NDArray:
    """Rank of the ground-truth match among all full vertices by descriptor distance.

    Parameters
    ----------
    part_descr : (n_part, d) ndarray
    full_descr : (n_full, d) ndarray
    gt : (n_part,) int ndarray
        Full-shape vertex of each part vertex, ``-1`` = none.
    chunk : int
        Part rows per block (memory ``chunk * n_full`` floats).

    Returns
    -------
    (n_valid,) int64 ndarray
        For each part vertex with a ground truth: the number of full vertices strictly closer
        (Euclidean, in descriptor space) than its true match; 0 = the true match is nearest.
    """
    f = np.asarray(part_descr, dtype=np.float64)
    g = np.asarray(full_descr, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.int64).reshape(-1)
    if f.ndim != 2 or g.ndim != 2 or f.shape[1] != g.shape[1] or gt.shape[0] != f.shape[0]:
        raise InputError(
            "gt_match_ranks",
            f"part_descr {f.shape}, full_descr {g.shape} and gt {gt.shape} do not fit",
        )
    keep = np.flatnonzero(gt >= 0)
    g2 = np.einsum("ij,ij->i", g, g)
    ranks = np.empty(len(keep), dtype=np.int64)
    for lo in range(0, len(keep), chunk):
        rows = keep[lo : lo + chunk]
        fr = f[rows]
        d2 = g2[None, :] - 2.0 * fr @ g.T  # + |f|^2, constant per row
        ref = d2[np.arange(len(rows)), gt[rows]]
        ranks[lo : lo + len(rows)] = (d2 < ref[:, None] - 1e-12).sum(axis=1)
    return ranks
