"""Matching at a working resolution: decimate large inputs, match, carry the result back.

A 100k-vertex full shape costs minutes and gigabytes in the eigen-solves, descriptors and
region terms, while the method's accuracy is set by the k = 90 spectral bases, which a 10k
mesh resolves as well. :func:`reduce_problem` therefore decimates every mesh that is larger
than its working size (:attr:`~spfc_core.config.MatchConfig.working_vertices` for the full
shape; parts more than :data:`PART_DENSITY_SLACK` times denser than the working full shape are
brought to its density) with fast-simplification's quadric edge collapse. The solver and the
refinement then run unchanged on the working meshes, and :meth:`WorkingProblem.carry_back`
returns a :class:`~spfc_core.pipeline.MatchResult` on the input meshes:

* every input vertex gets the closest point of its working mesh (a working triangle and
  barycentric weights, :func:`surface_projection`); this linear prolongation ``P`` interpolates
  working functions to the input vertices;
* indicators η and labels: ``η_in = P η_work`` (the partition of unity is kept), labels by the
  largest η;
* point maps: every input part vertex sits on a working triangle; its image is the same
  barycentric combination of the images of the triangle's corners under the refined working
  map, and it goes to the input full vertex nearest to that point among the input full
  vertices within :data:`UPSAMPLE_RINGS` working rings of its nearest corner's image
  (:func:`barycentric_upsample`): as smooth as the working map between working vertices,
  every input full vertex reachable, at a cost linear in the input size. (A last
  nearest-neighbour step in the working eigenbases interpolated to the input vertices was
  measured worse: the k ≤ 90 bases do not resolve detail below the working edge length.)
  The solver's map and the live progress maps are composed instead (input part vertex → its
  nearest working vertex → mapped working full vertex → nearest input full vertex).

``C`` and ``Q`` of the result stay in the working meshes' bases.

Decimated meshes are checked (:func:`working_mesh_problems`): no degenerate or non-manifold
face, the same number of connected components, boundary loops and the same Euler
characteristic as the input, the area within 5 %, the working boundary on the input boundary
(within half a working edge) and the input boundary within two working edges of the working
one (a part's boundary sets its Dirichlet spectrum; the coarser polyline cuts sharp corners,
by about one working edge on SHREC'16 cuts). Exactly collinear input vertices (e.g. a flat
subdivision) make the collapse leave zero-area triangles, so the input is jittered by 1e-3 of
its mean edge length first (1e-2 on a second attempt). A mesh that still fails is decimated to
1.5x and then 2.25x its working size, and then to its working size with cut boundary corners
allowed (:func:`decimate_valid`: a part left at input resolution beside a decimated full shape
is many times denser than it, which can make the whole match fail); only a mesh that fails
every attempt is matched at input resolution, with a warning.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .errors import MeshWarning
from .mesh import Shape
from .progress import CancelLike, Reporter, Snapshot

if TYPE_CHECKING:  # pragma: no cover
    from .config import MatchConfig
    from .pipeline import MatchResult

log = logging.getLogger(__name__)

#: A part is decimated only when it has more than this many times the vertices the working
#: full shape's density gives its area (SHREC'16 parts are up to 2.4x denser than their null
#: shapes and match at their own resolution).
PART_DENSITY_SLACK = 3.0
#: A decimated part keeps at least this many vertices.
MIN_PART_VERTICES = 1000
#: fast-simplification aggressiveness, tried in order until the result has at most
#: ``_MAX_OVERSHOOT`` times the target vertex count: a low value collapses closer to the
#: quadric-error order and keeps better triangles (on a 90k SHREC'16 david the 1 % quantile of
#: the triangle quality went 0.005 → 0.19 from 7 to 3, the native mesh has 0.23, and the
#: working-resolution errors came close to the native ones) but may stop short of the target.
_AGGRESSIVENESS = (3, 5, 7)
_MAX_OVERSHOOT = 1.25
#: Jitter of the decimation attempts, in units of the input's mean edge length.
_JITTER = (1e-3, 1e-2)
#: Working sizes tried, as multiples of the first, when a decimation fails the checks.
_SIZE_GROWTH = (1.0, 1.5, 2.25)
#: Nearest working vertices whose incident triangles are the projection candidates.
_PROJECTION_NEIGHBOURS = 2
#: Points per chunk of the projection (bounds the candidate arrays to some 50 MB).
_PROJECTION_CHUNK = 20000
#: Input part vertices per chunk of the upsampling (between cancel polls).
_UPSAMPLE_CHUNK = 4000
#: Rings around a working target whose input vertices are the upsampling's candidates.
UPSAMPLE_RINGS = 1


# --------------------------------------------------------------------------------------------
# Sizes and decimation
# --------------------------------------------------------------------------------------------


def working_sizes(full: Shape, parts: list[Shape], working_vertices: int) -> list[int | None]:
    """Working vertex count of the full shape and of every part (None = keep the input).

    Parameters
    ----------
    full : Shape
    parts : list of Shape
    working_vertices : int
        :attr:`MatchConfig.working_vertices` (0 = off: all None).

    Returns
    -------
    list of int or None
        ``[full, part_1, ..., part_m]``. The full shape is reduced to ``working_vertices`` when
        it has more; a part to ``working_vertices · area(part) / area(full)`` (at least
        :data:`MIN_PART_VERTICES`) when it has more than :data:`PART_DENSITY_SLACK` times that.
    """
    if working_vertices <= 0:
        return [None] * (1 + len(parts))
    sizes: list[int | None] = [working_vertices if full.n_vertices > working_vertices else None]
    density = min(full.n_vertices, working_vertices) / full.area
    for p in parts:
        target = max(MIN_PART_VERTICES, math.ceil(density * p.area))
        sizes.append(target if p.n_vertices > PART_DENSITY_SLACK * target else None)
    return sizes


def _boundary_distance(points: NDArray, shape: Shape) -> NDArray:
    """(p,) distance of every point to the boundary polyline of ``shape`` (inf: no boundary).

    Exact over the 8 boundary edges with the nearest midpoints (enough for points near the
    boundary, which is what the checks measure).
    """
    be = shape.boundary_edges
    if len(be) == 0:
        return np.full(len(points), np.inf)
    a = shape.vertices[be[:, 0]]
    d = shape.vertices[be[:, 1]] - a
    k = min(8, len(be))
    _, idx = cKDTree(a + 0.5 * d).query(points, k=k)
    idx = idx.reshape(len(points), k)
    aa, dd = a[idx], d[idx]
    t = np.einsum("pkd,pkd->pk", points[:, None] - aa, dd) / np.maximum(
        np.einsum("pkd,pkd->pk", dd, dd), 1e-300
    )
    closest = aa + np.clip(t, 0.0, 1.0)[..., None] * dd
    return np.linalg.norm(points[:, None] - closest, axis=2).min(axis=1)


def mean_edge_length(shape: Shape) -> float:
    """Mean length of the unique edges of ``shape`` (its units)."""
    e = shape.edges
    return float(np.linalg.norm(shape.vertices[e[:, 0]] - shape.vertices[e[:, 1]], axis=1).mean())


def _pinched_boundary_vertices(shape: Shape) -> int:
    """Vertices on more than two boundary edges."""
    counts = np.bincount(shape.boundary_edges.ravel(), minlength=shape.n_vertices)
    return int((counts > 2).sum())


def working_mesh_problems(original: Shape, reduced: Shape, corners: bool = True) -> list[str]:
    """What makes ``reduced`` unusable as a working mesh of ``original`` (empty = valid).

    ``corners=False`` skips the last check (the input boundary's corners within two working
    edges), the only one a usable working mesh may fail (:func:`decimate_valid`).

    Checks: no zero-area face, no more non-manifold edges and pinched boundary vertices (on
    more than two boundary edges) than the input has, the same number of connected components
    and boundary loops, the same Euler characteristic, the area within 5 %; the working
    boundary vertices within half a working edge (the reduced mesh's mean edge length) of the
    input boundary polyline, and the input boundary vertices within two working edges of the
    working boundary (a coarser polyline cuts the input's sharp corners).
    """
    problems = []
    scale = float(np.ptp(original.vertices, axis=0).max())
    if np.any(reduced.face_areas <= 1e-12 * scale * scale):
        problems.append(
            f"{int((reduced.face_areas <= 1e-12 * scale * scale).sum())} zero-area faces"
        )
    # defects the input already has are not the decimation's (a SHREC'16 cat has 12
    # non-manifold edges); more of them than the input has are
    n_nm, n_nm_in = len(reduced.nonmanifold_edges), len(original.nonmanifold_edges)
    if n_nm > n_nm_in:
        problems.append(f"{n_nm} non-manifold edges (the input has {n_nm_in})")
    n_pinch, n_pinch_in = _pinched_boundary_vertices(reduced), _pinched_boundary_vertices(original)
    if n_pinch > n_pinch_in:
        problems.append(f"{n_pinch} pinched boundary vertices (the input has {n_pinch_in})")
    if reduced.n_components != original.n_components:
        problems.append(f"{reduced.n_components} components instead of {original.n_components}")
    n_loops, n_loops_in = len(reduced.boundary_loops), len(original.boundary_loops)
    if n_loops != n_loops_in:
        problems.append(f"{n_loops} boundary loops instead of {n_loops_in}")

    def euler(s: Shape) -> int:
        return s.n_vertices - len(s.edges) + s.n_faces

    if euler(reduced) != euler(original):
        problems.append(f"Euler characteristic {euler(reduced)} instead of {euler(original)}")
    if abs(reduced.area / original.area - 1.0) > 0.05:
        problems.append(f"area changed by {100 * (reduced.area / original.area - 1):+.1f} %")
    if n_loops and n_loops == n_loops_in and not problems:
        h = mean_edge_length(reduced)
        d_out = _boundary_distance(reduced.vertices[reduced.boundary_vertices], original).max()
        d_in = _boundary_distance(original.vertices[original.boundary_vertices], reduced).max()
        if d_out > 0.5 * h:
            problems.append(
                f"a boundary vertex left the input boundary by {d_out:.3g} (tolerance "
                f"{0.5 * h:.3g}, half a working edge)"
            )
        if corners and d_in > 2.0 * h:
            problems.append(
                f"the boundary cut an input corner by {d_in:.3g} (tolerance {2 * h:.3g}, two "
                "working edges)"
            )
    return problems


def decimate(
    shape: Shape, n_vertices: int, seed: int = 0, corners: bool = True
) -> tuple[Shape | None, list[str]]:
    """Quadric edge-collapse decimation of ``shape`` to about ``n_vertices`` vertices.

    Parameters
    ----------
    shape : Shape
    n_vertices : int
        Target vertex count (the face target is scaled from the input's face/vertex ratio).
    seed : int
        Seed of the jitter (see the module docstring).
    corners : bool
        Check that the boundary keeps the input's corners (:func:`working_mesh_problems`).

    Returns
    -------
    shape : Shape or None
        The working mesh (same units, ``source`` and name as the input), or None when no
        attempt passed :func:`working_mesh_problems`.
    problems : list of str
        What was wrong with the last failed attempt (empty on success at the first try).
    """
    import fast_simplification

    target_faces = max(4, round(shape.n_faces * n_vertices / shape.n_vertices))
    verts = np.array(shape.vertices, dtype=np.float64, order="C")
    faces = np.array(shape.faces, dtype=np.int64, order="C")
    problems: list[str] = []
    h = mean_edge_length(shape)
    for attempt, jitter in enumerate(_JITTER):
        rng = np.random.default_rng(seed + attempt)
        moved = verts + (jitter * h) * rng.standard_normal(verts.shape)
        for agg in _AGGRESSIVENESS:
            v, f = fast_simplification.simplify(moved, faces, target_count=target_faces, agg=agg)
            if len(v) <= _MAX_OVERSHOOT * n_vertices:
                break
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MeshWarning)
            try:
                reduced = Shape.from_arrays(
                    v, f, name=shape.name, source=shape.source, warn_topology=False
                )
            except Exception as exc:  # an empty or broken result: try again / give up
                problems = [f"decimation failed ({exc})"]
                continue
        problems = working_mesh_problems(shape, reduced, corners)
        if not problems:
            return reduced, []
        log.debug("decimation attempt %d of %s: %s", attempt + 1, shape.source, problems)
    return None, problems


def decimate_valid(shape: Shape, n_vertices: int, seed: int = 0) -> tuple[Shape | None, list[str]]:
    """:func:`decimate` to ``n_vertices``, or else to the first larger size of
    :data:`_SIZE_GROWTH` that passes the checks (sizes below the input's only), or else to
    ``n_vertices`` with cut boundary corners allowed.

    A working mesh whose boundary cuts some of the input's corners is still a valid mesh of
    nearly the same part; left at input resolution, the part would be many times denser than
    the working full shape, which can make the whole match fail.

    Returns
    -------
    shape : Shape or None
        None when every attempt failed.
    problems : list of str
        The first size's problems when every attempt failed (empty on success).
    """
    first: list[str] = []
    for factor in _SIZE_GROWTH:
        target = round(n_vertices * factor)
        if factor > 1 and target >= shape.n_vertices:
            break
        reduced, problems = decimate(shape, target, seed=seed)
        if reduced is not None:
            if factor > 1:
                log.info(
                    "%s: decimated to %d vertices instead of %d (%s)",
                    shape.source,
                    reduced.n_vertices,
                    n_vertices,
                    "; ".join(first),
                )
            return reduced, []
        first = first or problems
    reduced, _ = decimate(shape, n_vertices, seed=seed, corners=False)
    if reduced is not None:
        log.info("%s: decimated with cut boundary corners (%s)", shape.source, "; ".join(first))
        return reduced, []
    return None, first


# --------------------------------------------------------------------------------------------
# Prolongation
# --------------------------------------------------------------------------------------------


def _closest_on_triangles(p: NDArray, a: NDArray, b: NDArray, c: NDArray) -> NDArray:
    """(..., 3) barycentric weights of the closest point of triangles (a, b, c) to p
    (Ericson, Real-Time Collision Detection, 5.1.5), vectorised over the leading axes."""

    def dot(x: NDArray, y: NDArray) -> NDArray:
        return np.einsum("...d,...d->...", x, y)

    ab, ac, ap, bp, cp = b - a, c - a, p - a, p - b, p - c
    d1, d2, d3, d4, d5, d6 = (
        dot(ab, ap),
        dot(ac, ap),
        dot(ab, bp),
        dot(ac, bp),
        dot(ab, cp),
        dot(ac, cp),
    )
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v_in, w_in = vb / denom, vc / denom
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    w = np.stack([1.0 - v_in - w_in, v_in, w_in], axis=-1)
    # regions in reverse priority: a later assignment wins, as the early returns of the
    # scalar algorithm
    cases = [
        ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), lambda: (0 * t_bc, 1 - t_bc, t_bc)),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), lambda: (1 - t_ac, 0 * t_ac, t_ac)),
        ((d6 >= 0) & (d5 <= d6), lambda: (0 * d6, 0 * d6, 1 + 0 * d6)),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), lambda: (1 - t_ab, t_ab, 0 * t_ab)),
        ((d3 >= 0) & (d4 <= d3), lambda: (0 * d3, 1 + 0 * d3, 0 * d3)),
        ((d1 <= 0) & (d2 <= 0), lambda: (1 + 0 * d1, 0 * d1, 0 * d1)),
    ]
    for mask, value in cases:
        if mask.any():
            w[mask] = np.stack(value(), axis=-1)[mask]
    bad = ~np.isfinite(w).all(axis=-1)
    if bad.any():  # degenerate triangle: its nearest corner
        dist = np.stack(
            [np.linalg.norm(ap, axis=-1), np.linalg.norm(bp, axis=-1), np.linalg.norm(cp, axis=-1)],
            axis=-1,
        )
        w[bad] = np.eye(3)[np.argmin(dist[bad], axis=-1)]
    return w


def surface_projection(points: NDArray, shape: Shape) -> tuple[NDArray, NDArray]:
    """Closest point of ``shape``'s surface to every point.

    The candidates are the triangles around the :data:`_PROJECTION_NEIGHBOURS` nearest
    vertices (exact for points near the surface, as input vertices are near their working
    mesh; farther away it may miss a closer triangle).

    Parameters
    ----------
    points : (p, 3) ndarray
    shape : Shape

    Returns
    -------
    faces : (p,) int64 ndarray
        Triangle of ``shape.faces`` holding the closest point.
    weights : (p, 3) ndarray
        Its barycentric weights in the vertex order of ``shape.faces[faces]``.
    """
    pts = np.asarray(points, dtype=np.float64)
    V, F = shape.vertices, shape.faces
    nf = len(F)
    vf = sp.csr_matrix(
        (np.ones(3 * nf), (F.ravel(), np.repeat(np.arange(nf), 3))), shape=(len(V), nf)
    )
    tree = cKDTree(V)
    k = min(_PROJECTION_NEIGHBOURS, len(V))
    out_f = np.empty(len(pts), dtype=np.int64)
    out_w = np.empty((len(pts), 3))
    for s0 in range(0, len(pts), _PROJECTION_CHUNK):
        q = pts[s0 : s0 + _PROJECTION_CHUNK]
        _, nn = tree.query(q, k=k)
        nn = nn.reshape(-1)
        counts = vf.indptr[nn + 1] - vf.indptr[nn]
        start = np.repeat(vf.indptr[nn] - np.cumsum(counts) + counts, counts)
        cand = vf.indices[start + np.arange(int(counts.sum()))]  # flat candidate faces
        per_point = np.add.reduceat(counts, np.arange(0, len(nn), k))
        owner = np.repeat(np.arange(len(q)), per_point)
        tri = V[F[cand]]  # (c, 3, 3)
        qq = q[owner]
        w = _closest_on_triangles(qq, tri[:, 0], tri[:, 1], tri[:, 2])
        closest = np.einsum("ck,ckd->cd", w, tri)
        d2 = np.einsum("cd,cd->c", closest - qq, closest - qq)
        # the candidate of smallest distance per point: sort by (owner, distance)
        order = np.lexsort((d2, owner))
        first = order[np.r_[0, np.cumsum(per_point)[:-1]]]
        out_f[s0 : s0 + len(q)] = cand[first]
        out_w[s0 : s0 + len(q)] = w[first]
    return out_f, out_w


@dataclass
class Prolongation:
    """How an input mesh's vertices sit on its working mesh.

    Attributes
    ----------
    matrix : (n_input, n_work) sparse CSR matrix
        Barycentric interpolation: ``matrix @ f_work`` is ``f`` at the input vertices (rows sum
        to 1). The identity when the mesh was not reduced.
    nearest_work : (n_input,) int64 ndarray
        Working vertex with the largest weight of every input vertex.
    nearest_input : (n_work,) int64 ndarray
        Input vertex nearest (in space) to every working vertex.
    reduced : bool
    """

    matrix: sp.csr_matrix
    nearest_work: NDArray[np.int64]
    nearest_input: NDArray[np.int64]
    reduced: bool

    @classmethod
    def identity(cls, n: int) -> Prolongation:
        ids = np.arange(n, dtype=np.int64)
        return cls(sp.identity(n, format="csr"), ids, ids, False)

    @classmethod
    def between(cls, original: Shape, working: Shape) -> Prolongation:
        faces, weights = surface_projection(original.vertices, working)
        corners = working.faces[faces]
        n = original.n_vertices
        matrix = sp.csr_matrix(
            (weights.ravel(), (np.repeat(np.arange(n), 3), corners.ravel())),
            shape=(n, working.n_vertices),
        )
        nearest_work = corners[np.arange(n), np.argmax(weights, axis=1)].astype(np.int64)
        _, nearest_input = cKDTree(original.vertices).query(working.vertices)
        return cls(matrix, nearest_work, np.asarray(nearest_input, dtype=np.int64), True)

    def vertex_map(self, work_map: NDArray, full: Prolongation) -> NDArray[np.int64]:
        """Compose a working map (part → full) to input indices through nearest vertices."""
        m = np.asarray(work_map, dtype=np.int64)[self.nearest_work]
        return np.where(m >= 0, full.nearest_input[np.clip(m, 0, None)], -1).astype(np.int64)


# --------------------------------------------------------------------------------------------
# Carrying the maps to the input vertices
# --------------------------------------------------------------------------------------------


def candidate_matrix(work_full: Shape, full_prolong: Prolongation, rings: int) -> sp.csr_matrix:
    """(n_work, n_input) 0/1 CSR matrix: row ``t`` lists the input full vertices whose nearest
    working vertex lies within ``rings`` rings of working vertex ``t``."""
    n_w = work_full.n_vertices
    reach = sp.identity(n_w, format="csr")
    for _ in range(rings):
        reach = reach + reach @ work_full.adjacency
    n_in = len(full_prolong.nearest_work)
    member = sp.csr_matrix(
        (np.ones(n_in), (full_prolong.nearest_work, np.arange(n_in))), shape=(n_w, n_in)
    )
    out = (reach @ member).tocsr()
    out.sort_indices()
    return out


def barycentric_upsample(
    work_map: NDArray,
    work_full: Shape,
    part_prolong: Prolongation,
    full_input: Shape,
    candidates: sp.csr_matrix,
    cancel: Callable[[], bool] | None = None,
) -> NDArray[np.int64]:
    """A working map carried to the input vertices by barycentric interpolation of its image.

    An input part vertex lies on a working triangle with barycentric weights ``w``; its image is
    the point ``sum_j w_j y(T(c_j))`` of the working full shape (``T`` the working map, ``c_j``
    the triangle's corners), and it goes to the input full vertex nearest to that point among
    the input vertices around the working target of its nearest working vertex
    (``candidates``). An input vertex at a working vertex keeps that vertex's image; between
    working vertices the map is as smooth as the working map, and where the corners map far
    apart (a seam of the map) the choice stays within the candidate rings of the nearest
    corner's image.

    Parameters
    ----------
    work_map : (n_x,) int64 ndarray
        Working map part → full (−1 = no match; such corners are left out of the weights).
    work_full : Shape
        The working full shape.
    part_prolong : Prolongation
        The part's input vertices on its working mesh.
    full_input : Shape
        The input full shape.
    candidates : (n_y, n_y_input) sparse CSR matrix
        :func:`candidate_matrix`.
    cancel : callable, optional

    Returns
    -------
    (n_x_input,) int64 ndarray
        Input full vertex of every input part vertex (−1 where the nearest corner has none).
    """
    from .errors import Cancelled

    work_map = np.asarray(work_map, dtype=np.int64)
    ok_map = np.flatnonzero(work_map >= 0)
    image = sp.csr_matrix(
        (np.ones(len(ok_map)), (ok_map, work_map[ok_map])),
        shape=(len(work_map), work_full.n_vertices),
    )
    weights = (part_prolong.matrix @ image).tocsr()  # input part vertex → working full vertex
    total = np.asarray(weights.sum(axis=1)).ravel()
    points = (weights @ work_full.vertices) / np.maximum(total, 1e-300)[:, None]
    target = work_map[part_prolong.nearest_work]
    out = np.full(len(target), -1, dtype=np.int64)
    ok = np.flatnonzero(target >= 0)
    indptr, indices = candidates.indptr, candidates.indices
    verts = full_input.vertices
    for s0 in range(0, len(ok), _UPSAMPLE_CHUNK):
        if cancel is not None and cancel():
            raise Cancelled("cancelled by the user")
        qi = ok[s0 : s0 + _UPSAMPLE_CHUNK]
        t = target[qi]
        counts = indptr[t + 1] - indptr[t]
        owner = np.repeat(np.arange(len(qi)), counts)
        start = np.repeat(indptr[t] - np.cumsum(counts) + counts, counts)
        cand = indices[start + np.arange(int(counts.sum()))]
        diff = verts[cand] - points[qi][owner]
        d2 = np.einsum("cd,cd->c", diff, diff)
        first = np.r_[0, np.cumsum(counts)[:-1]]
        best = d2 == np.repeat(np.minimum.reduceat(d2, first), counts)
        hit = np.flatnonzero(best)
        _, at = np.unique(owner[hit], return_index=True)  # lowest candidate index on ties
        out[qi] = cand[hit[at]]
    return out


# --------------------------------------------------------------------------------------------
# The working problem
# --------------------------------------------------------------------------------------------


@dataclass
class WorkingProblem:
    """A matching problem at working resolution and the way back to the input meshes.

    Attributes
    ----------
    full, parts : Shape, list of Shape
        The input meshes.
    work_full, work_parts : Shape, list of Shape
        The meshes the solver runs on (the input ones where not reduced).
    full_prolong : Prolongation
    part_prolongs : list of Prolongation
    info : dict
        What ``report.json`` records under ``working_resolution``.
    reporter : Reporter
        The reporter the stages at working resolution use: it forwards snapshots with their
        η and maps carried to the input meshes, and holds back ``"done"`` (the caller reports
        the final result).
    """

    full: Shape
    parts: list[Shape]
    work_full: Shape
    work_parts: list[Shape]
    full_prolong: Prolongation
    part_prolongs: list[Prolongation]
    info: dict[str, Any] = field(default_factory=dict)
    reporter: Reporter = field(default_factory=Reporter)

    @property
    def work_inputs(self) -> tuple[Shape, list[Shape]]:
        """``(work_full, work_parts)``: what the solver runs on."""
        return self.work_full, self.work_parts

    def eta_to_input(self, eta: NDArray) -> NDArray[np.float32]:
        """(m + 1, n_work) → (m + 1, n_input) float32, by barycentric interpolation."""
        return np.asarray(self.full_prolong.matrix @ np.asarray(eta).T, dtype=np.float32).T.copy()

    def maps_to_input(self, maps: list[NDArray]) -> list[NDArray[np.int64]]:
        return [
            pp.vertex_map(m, self.full_prolong)
            for pp, m in zip(self.part_prolongs, maps, strict=True)
        ]

    def translate(self, snap: Snapshot) -> Snapshot | None:
        """A progress snapshot of the working problem, on the input meshes."""
        if snap.stage == "done":
            return None
        changes: dict[str, Any] = {}
        if snap.eta is not None:
            changes["eta"] = self.eta_to_input(snap.eta)
        if snap.p2p is not None:
            changes["p2p"] = self.maps_to_input(snap.p2p)
        return dataclasses.replace(snap, **changes) if changes else snap

    def carry_back(
        self, result: MatchResult, config: MatchConfig, reporter: Reporter
    ) -> MatchResult:
        """The working result on the input meshes (see the module docstring).

        Parameters
        ----------
        result : MatchResult
            The result on the working meshes.
        config : MatchConfig
        reporter : Reporter
            For cancellation.
        """
        from .pipeline import MatchResult

        t0 = time.perf_counter()
        reporter.emit("zoomout", message="carrying the maps to the input meshes")
        etas = self.eta_to_input(result.etas)
        new_parts = []
        candidates = None
        for i, (pr, prolong) in enumerate(zip(result.parts, self.part_prolongs, strict=True)):
            reporter.check()
            p2p_solver = prolong.vertex_map(pr.p2p_solver, self.full_prolong)
            if not (prolong.reduced or self.full_prolong.reduced):
                p2p = pr.p2p.copy()
            else:
                if candidates is None:
                    candidates = candidate_matrix(self.work_full, self.full_prolong, UPSAMPLE_RINGS)
                p2p = barycentric_upsample(
                    pr.p2p,
                    self.work_full,
                    prolong,
                    self.full,
                    candidates,
                    cancel=reporter.cancelled,
                )
            new_parts.append(
                dataclasses.replace(
                    pr, p2p=p2p, p2p_solver=p2p_solver, eta=etas[i + 1].astype(np.float32)
                )
            )
        timings = dict(result.timings)
        timings["decimate"] = float(self.info.get("seconds", 0.0))
        timings["upsample"] = time.perf_counter() - t0
        return MatchResult(
            parts=new_parts,
            eta_null=etas[0].astype(np.float32),
            labels=np.argmax(etas, axis=0).astype(np.int64),
            energies=result.energies,
            timings=timings,
            config=config,
            scale=result.scale,
            working_resolution=dict(self.info),
        )


def reduce_problem(
    full: Shape,
    parts: list[Shape],
    config: MatchConfig,
    callback: Callable[[Snapshot], None] | None = None,
    cancel: CancelLike = None,
) -> WorkingProblem | None:
    """Decimate the meshes larger than their working size (:func:`working_sizes`).

    Parameters
    ----------
    full : Shape
    parts : list of Shape
    config : MatchConfig
        ``working_vertices`` sets the sizes (0 = off).
    callback : callable, optional
        Receives ``"setup"`` snapshots naming the working resolution, then (through the
        returned problem's reporter) the working problem's snapshots on the input meshes.
    cancel : threading.Event or callable, optional

    Returns
    -------
    WorkingProblem or None
        None when no mesh is (or could be) reduced: match at input resolution.
    """
    sizes = working_sizes(full, parts, config.working_vertices)
    if all(s is None for s in sizes):
        return None
    reporter = Reporter(callback, cancel)
    t0 = time.perf_counter()
    reporter.emit("setup", message="decimating to the working resolution")
    shapes = [full, *parts]
    working: list[Shape] = []
    prolongs: list[Prolongation] = []
    records = []
    for shape, size in zip(shapes, sizes, strict=True):
        reporter.check()
        reduced = None
        if size is not None:
            reduced, problems = decimate_valid(shape, size, seed=config.solver.seed)
            if reduced is None:
                msg = (
                    f"{shape.source}: cannot decimate to {size} vertices, nor up to "
                    f"{_SIZE_GROWTH[-1]}x that ("
                    + "; ".join(problems)
                    + f"); matching it at its input resolution ({shape.n_vertices} vertices), "
                    "which is slower: remesh it to fewer vertices to avoid that"
                )
                log.warning(msg)
                warnings.warn(msg, MeshWarning, stacklevel=3)
        if reduced is None:
            working.append(shape)
            prolongs.append(Prolongation.identity(shape.n_vertices))
        else:
            working.append(reduced)
            prolongs.append(Prolongation.between(shape, reduced))
        records.append(
            {
                "name": shape.name,
                "input_vertices": shape.n_vertices,
                "working_vertices": working[-1].n_vertices,
                "reduced": reduced is not None,
            }
        )
    if not any(p.reduced for p in prolongs):
        return None
    seconds = time.perf_counter() - t0
    info = {
        "working_vertices": int(config.working_vertices),
        "method": "fast-simplification quadric decimation; barycentric carry-back of the maps",
        "full": records[0],
        "parts": records[1:],
        "seconds": seconds,
    }
    summary = ", ".join(
        f"{r['name']} {r['input_vertices']} → {r['working_vertices']}" for r in records
    )
    log.info("working resolution: %s (%.1f s)", summary, seconds)
    reporter.emit("setup", message=f"working resolution: {summary}")
    problem = WorkingProblem(full, parts, working[0], working[1:], prolongs[0], prolongs[1:], info)

    def forward(snap: Snapshot) -> None:
        out = problem.translate(snap)
        if out is not None and callback is not None:
            callback(out)

    problem.reporter = Reporter(forward, cancel)
    return problem
