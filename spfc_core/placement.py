"""Geodesically consistent region proposals: where on the full shape a part lies, from a few
descriptor matches that agree on geodesic distances (no ground truth).

Descriptor votes (:mod:`spfc_core.proposals`) fail on small and self-similar pieces: every
part vertex votes on its own, and a leg's votes spread over all legs. Here a part is placed as
a whole. For every part ``X``:

1. **Anchors.** ``n_anchors`` farthest-point samples of ``X`` away from its boundary (where the
   cut corrupts the descriptors).
2. **Candidates.** Every anchor ``a`` gets up to ``n_candidates`` distinct places on the full
   shape ``Y``: the part vertices within half an anchor spacing of ``a`` vote for their nearest
   descriptors, and the votes are clustered greedily (Euclidean non-maximum suppression).
3. **Consistency.** A candidate pair ``(a → c, b → d)`` is consistent when the part is mapped
   near-isometrically, ``d_X(a, b) ≈ d_Y(c, d)`` (graph geodesics, ``Y``'s only up to the
   part's diameter). The leading eigenvector of the consistency matrix (spectral matching,
   Leordeanu & Hebert 2005) with the vote weights on its diagonal ranks the candidates; a
   greedy pass keeps one candidate per anchor, consistent with those already kept.
4. **Dense map.** Every part vertex ``p`` is described by its geodesic proximity to the kept
   anchors, ``exp(−d_X(p, a_j) / h)``, every full-shape vertex by ``exp(−d_Y(v, c_j) / h)``; the
   nearest neighbour in that space maps ``p`` into ``Y``. The map's image density
   (:func:`~spfc_core.proposals.map_density`) replaces the part's descriptor-vote density.

The consistency score (the kept pairs' mean agreement times the fraction of anchors kept)
says how much to trust a part's placement; parts below ``min_score`` keep their vote density.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .errors import InputError
from .hamiltonian import farthest_point_sampling
from .knn import nearest_neighbors
from .mesh import Shape

FloatArray = NDArray[np.float64]


@dataclass
class Placement:
    """A part's placement on the full shape.

    Attributes
    ----------
    anchors : (j,) int64 ndarray
        Kept part anchors.
    targets : (j,) int64 ndarray
        Their full-shape vertices.
    score : float
        Consistency in [0, 1] (mean pair agreement × fraction of anchors kept).
    p2p : (n_X,) int64 ndarray
        Dense map part → full from the geodesic proximity to the kept anchors (−1 when no
        placement).
    """

    anchors: NDArray[np.int64]
    targets: NDArray[np.int64]
    score: float
    p2p: NDArray[np.int64]


def edge_graph(shape: Shape) -> sp.csr_matrix:
    """Symmetric (n, n) sparse graph of the mesh edges weighted by their lengths."""
    e = shape.edges
    w = np.linalg.norm(shape.vertices[e[:, 0]] - shape.vertices[e[:, 1]], axis=1)
    w = np.maximum(w, 1e-12)
    n = shape.n_vertices
    g = sp.coo_matrix((w, (e[:, 0], e[:, 1])), shape=(n, n))
    return (g + g.T).tocsr()


def graph_geodesics(graph: sp.csr_matrix, sources: NDArray, limit: float = np.inf) -> FloatArray:
    """Dijkstra distances (len(sources), n) along the mesh edges; ``inf`` beyond ``limit``."""
    src = np.asarray(sources, dtype=np.int64)
    if src.size == 0:
        return np.zeros((0, graph.shape[0]))
    return dijkstra(graph, directed=False, indices=src, limit=float(limit))


def part_anchors(
    part: Shape, graph: sp.csr_matrix, count: int, margin: float
) -> tuple[NDArray[np.int64], FloatArray]:
    """Farthest-point anchors of a part at least ``margin`` (graph distance) from its boundary
    (all vertices where none are that far), and their distances to every part vertex.

    Returns
    -------
    anchors : (s,) int64 ndarray
    dist : (s, n_X) ndarray
    """
    bnd = part.boundary_vertices
    pool = np.arange(part.n_vertices)
    if len(bnd):
        to_bnd = graph_geodesics(graph, bnd, limit=margin).min(axis=0)
        inner = np.flatnonzero(to_bnd >= margin)
        if len(inner) >= count:
            pool = inner
    pts = part.vertices[pool]
    start = int(np.argmin(np.linalg.norm(pts - pts.mean(axis=0), axis=1)))
    local = farthest_point_sampling(pts, count, seed=start)
    anchors = pool[local]
    return anchors, graph_geodesics(graph, anchors)


def anchor_candidates(
    full: Shape,
    part: Shape,
    nn: NDArray,
    d2: NDArray,
    anchor_dist: FloatArray,
    radius: float,
    cluster_radius: float,
    count: int,
) -> list[tuple[NDArray[np.int64], FloatArray]]:
    """Up to ``count`` candidate full-shape vertices per anchor, with weights.

    The part vertices within ``radius`` of the anchor vote for their descriptor neighbours
    ``nn`` (weights as in :func:`~spfc_core.proposals.density_from_neighbours`); the vote
    points are clustered greedily: the point with the most vote weight within
    ``cluster_radius`` is a candidate, its cluster is removed, and so on.

    Returns
    -------
    list of (vertices (c,), weights (c,)) per anchor, weights as fractions of its votes.
    """
    scale = float(np.mean(d2[:, -1])) + 1e-12
    w = np.exp(-d2 / scale)
    w /= w.sum(axis=1, keepdims=True)
    w *= np.asarray(part.mass)[:, None]
    out = []
    for row in anchor_dist:
        near = np.flatnonzero(row <= radius)
        q = nn[near].ravel()
        wq = w[near].ravel()
        verts, inv = np.unique(q, return_inverse=True)
        wv = np.bincount(inv, weights=wq)
        total = float(wv.sum()) + 1e-300
        pairs = cKDTree(full.vertices[verts]).query_pairs(cluster_radius, output_type="ndarray")
        nv = len(verts)
        rows = np.concatenate([np.arange(nv), pairs[:, 0], pairs[:, 1]])
        cols = np.concatenate([np.arange(nv), pairs[:, 1], pairs[:, 0]])
        groups = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(nv, nv))
        alive = np.ones(nv)
        cand, cw = [], []
        for _ in range(count):
            gain = groups @ (wv * alive)
            gain[alive == 0] = 0.0
            best = int(np.argmax(gain))
            if gain[best] <= 0:
                break
            cand.append(int(verts[best]))
            cw.append(float(gain[best]) / total)
            alive[groups[best].indices] = 0.0
        out.append((np.array(cand, dtype=np.int64), np.array(cw)))
    return out


def consistent_matches(
    anchor_dist: FloatArray,
    anchors: NDArray[np.int64],
    candidates: list[tuple[NDArray[np.int64], FloatArray]],
    full_graph: sp.csr_matrix,
    limit: float,
    rel_tol: float = 0.15,
    abs_tol: float = 0.0,
    n_hypotheses: int = 1,
) -> list[tuple[NDArray[np.int64], NDArray[np.int64], float, FloatArray]]:
    """Spectral matching of anchor candidates under geodesic consistency.

    Parameters
    ----------
    anchor_dist : (s, n_X) ndarray
        Part geodesics from every anchor.
    anchors : (s,) int64 ndarray
    candidates : list of (vertices, weights)
        From :func:`anchor_candidates`.
    full_graph : sparse (n, n)
    limit : float
        Full-shape geodesics are computed up to this distance.
    rel_tol, abs_tol : float
        A pair agrees within ``σ = rel_tol · d_X(a, b) + abs_tol`` (Gaussian).

    n_hypotheses : int
        Up to this many placements: each next one from the candidates that agree with none
        of the previous (another limb, the mirror image).

    Returns
    -------
    list of (kept, targets, score, target_dist), best first
        ``kept`` (j,): rows of ``anchors`` kept; ``targets`` (j,): their full-shape vertices;
        ``score``: mean pair agreement × fraction of anchors kept; ``target_dist`` (j, n):
        full-shape geodesics from the targets (``inf`` beyond ``limit``).
    """
    s = len(anchors)
    a_idx = np.concatenate([np.full(len(c), i) for i, (c, _) in enumerate(candidates)]).astype(
        np.int64
    )
    verts = np.concatenate([c for c, _ in candidates]).astype(np.int64)
    weights = np.concatenate([w for _, w in candidates])
    if len(verts) == 0:
        return []
    uniq, inv = np.unique(verts, return_inverse=True)
    d_uniq = graph_geodesics(full_graph, uniq, limit)
    dy = d_uniq[:, uniq][inv][:, inv]
    dx_aa = anchor_dist[:, anchors]
    dx = dx_aa[a_idx][:, a_idx]
    sigma = rel_tol * dx + abs_tol + 1e-12
    with np.errstate(invalid="ignore"):
        agree = np.exp(-0.5 * ((dx - dy) / sigma) ** 2)
    agree[~np.isfinite(dy)] = 0.0
    agree[a_idx[:, None] == a_idx[None, :]] = 0.0
    conf = np.sqrt(np.maximum(weights, 0.0))
    affinity = agree * conf[:, None] * conf[None, :]
    out = []
    alive = np.ones(len(verts), dtype=bool)
    for _ in range(n_hypotheses):
        aff = affinity * alive[:, None] * alive[None, :]
        x = _leading_vector(aff)
        kept_arr = _greedy_consistent(x, agree, a_idx, s, alive)
        if len(kept_arr) >= 2:
            sub = agree[np.ix_(kept_arr, kept_arr)]
            pair_mean = float(sub.sum() / (len(kept_arr) * (len(kept_arr) - 1)))
        else:
            pair_mean = 0.0
        score = pair_mean * len(kept_arr) / s
        out.append((a_idx[kept_arr], verts[kept_arr], score, d_uniq[inv[kept_arr]]))
        if len(kept_arr) == 0:
            break
        # the next hypothesis uses none of the candidates that agree with this one
        alive &= ~(agree[:, kept_arr].mean(axis=1) >= 0.5)
        alive[kept_arr] = False
        if not alive.any():
            break
    return out


def _leading_vector(affinity: FloatArray, iterations: int = 60) -> FloatArray:
    """Leading eigenvector of a non-negative symmetric matrix (power iteration)."""
    x = np.ones(len(affinity)) / np.sqrt(max(len(affinity), 1))
    for _ in range(iterations):
        y = affinity @ x
        norm = float(np.linalg.norm(y))
        if norm <= 0:
            break
        x = y / norm
    return x


def _greedy_consistent(
    x: FloatArray, agree: FloatArray, a_idx: NDArray, s: int, alive: NDArray
) -> NDArray[np.int64]:
    """One candidate per anchor by decreasing ``x``, each agreeing on average with the kept."""
    kept: list[int] = []
    used = np.zeros(s, dtype=bool)
    for u in np.argsort(-x, kind="stable"):
        if used[a_idx[u]] or x[u] <= 0 or not alive[u]:
            continue
        if kept and float(np.mean(agree[u, kept])) < 0.5:
            continue
        kept.append(int(u))
        used[a_idx[u]] = True
    return np.array(kept, dtype=np.int64)


def landmark_map(
    anchor_dist: FloatArray, target_dist: FloatArray, bandwidth: float
) -> NDArray[np.int64]:
    """Part → full map by nearest neighbour in geodesic-proximity coordinates.

    Parameters
    ----------
    anchor_dist : (j, n_X) ndarray
        Part geodesics from the kept anchors.
    target_dist : (j, n) ndarray
        Full-shape geodesics from their targets (``inf`` = far).
    bandwidth : float
        ``h`` of the coordinates ``exp(−d / h)``.

    Returns
    -------
    (n_X,) int64 ndarray
    """
    fx = np.exp(-anchor_dist.T / bandwidth)
    fy = np.exp(-target_dist.T / bandwidth)
    pool = np.flatnonzero(fy.max(axis=1) > 1e-4)
    if len(pool) == 0:
        return np.full(anchor_dist.shape[1], -1, dtype=np.int64)
    idx = nearest_neighbors(np.ascontiguousarray(fx), np.ascontiguousarray(fy[pool]), k=1)
    return pool[np.asarray(idx, dtype=np.int64)]


def place_part(
    full: Shape,
    part: Shape,
    g: NDArray,
    f: NDArray,
    full_graph: sp.csr_matrix,
    n_anchors: int = 16,
    n_candidates: int = 5,
    knn: int = 3,
    margin: float = 0.05,
    rel_tol: float = 0.15,
    n_hypotheses: int = 1,
) -> list[Placement]:
    """Geodesically consistent placements of one part (steps 1–4 of the module docstring),
    best first; empty when fewer than 3 anchors agree.

    Parameters
    ----------
    full, part : Shape
        In the same units (normalised, area(full) = 1).
    g : (n, d) ndarray
    f : (n_X, d) ndarray
        Full and part descriptors.
    full_graph : sparse (n, n)
        :func:`edge_graph` of ``full``.
    n_anchors, n_candidates, knn : int
    margin : float
        Anchors keep this distance from the part's boundary (the descriptor support).
    rel_tol : float
        Relative tolerance of the geodesic agreement.
    """
    from .proposals import descriptor_neighbours

    if n_anchors < 2 or n_candidates < 1:
        raise InputError("place_part", "needs n_anchors >= 2 and n_candidates >= 1")
    pgraph = edge_graph(part)
    count = min(int(n_anchors), part.n_vertices)
    anchors, adist = part_anchors(part, pgraph, count, margin)
    dx_aa = adist[:, anchors]
    off = dx_aa + np.diag(np.full(count, np.inf))
    spacing = float(np.median(np.min(off, axis=1)))
    radius = 0.5 * spacing
    near = np.flatnonzero((adist <= radius).any(axis=0))
    nn_near, d2_near = descriptor_neighbours(g, f[near], knn)
    nn = np.zeros((part.n_vertices, nn_near.shape[1]), dtype=np.int64)
    d2 = np.zeros((part.n_vertices, nn_near.shape[1]))
    nn[near], d2[near] = nn_near, d2_near
    # candidate weights need the vote scale of the voting vertices only
    sub_d2 = d2.copy()
    sub_d2[np.setdiff1d(np.arange(part.n_vertices), near)] = np.mean(d2_near[:, -1])
    cands = anchor_candidates(full, part, nn, sub_d2, adist, radius, radius, n_candidates)
    diameter = float(np.max(adist[np.isfinite(adist)]))
    edge = float(np.mean(np.linalg.norm(np.diff(full.vertices[full.edges], axis=1), axis=2)))
    hyps = consistent_matches(
        adist, anchors, cands, full_graph, 1.5 * diameter, rel_tol, 2.0 * edge, n_hypotheses
    )
    out = []
    for kept, targets, score, tdist in hyps:
        if len(kept) < 3:
            continue
        p2p = landmark_map(adist[kept], tdist, max(spacing, 1e-9))
        out.append(Placement(anchors[kept], targets, score, p2p))
    return out


def placement_densities(
    full: Shape,
    parts: list[Shape],
    g: NDArray | list[NDArray],
    fs: list[NDArray],
    evals_full: NDArray,
    evecs_full: NDArray,
    heat_t: float = 0.01,
    check: Callable[[], None] | None = None,
    margins: list[float] | None = None,
    **place_kw,
) -> list[list[tuple[Placement, FloatArray]]]:
    """Every part's placements (:func:`place_part`) with their map-image densities
    (:func:`~spfc_core.proposals.map_density`), shape (n,) each; ``check`` is called between
    parts (raise from it to cancel).

    ``g`` is the full shape's descriptors or one array per part
    (:func:`~spfc_core.proposals.per_part`); ``margins``, one anchor margin per part,
    overrides ``place_kw["margin"]`` (per-part descriptor radii)."""
    from .proposals import map_density, per_part

    check = check or (lambda: None)
    graph = edge_graph(full)
    out = []
    gs = per_part(g, len(parts))
    for i, (part, gi, f) in enumerate(zip(parts, gs, fs, strict=True)):
        check()
        hyps = []
        kw = dict(place_kw)
        if margins is not None:
            kw["margin"] = float(margins[i])
        for pl in place_part(full, part, gi, f, graph, **kw):
            hyps.append((pl, map_density(full, part, pl.p2p, evals_full, evecs_full, heat_t)))
        out.append(hyps)
    return out


def ensemble_placements(
    runs: list[list[list[tuple[Placement, FloatArray]]]], min_score: float, agree: float = -1.0
) -> list[tuple[Placement, FloatArray] | None]:
    """Combine the placements of several runs (e.g. different anchor counts) per part.

    One placement is a discrete choice of anchor matches, and a different anchor count can
    flip it; the mean of the runs' densities keeps what most runs agree on. For every part
    the best placement of every run (:func:`placement_densities`, first hypothesis) that
    scores at least ``min_score`` takes part; the part's density is their mean, and its
    placement is the one whose density correlates best with that mean (the medoid).

    Parameters
    ----------
    runs : list over runs of :func:`placement_densities` results
    min_score : float

    Returns
    -------
    list of (Placement, (n,) ndarray) or None
        Per part; ``None`` where no run placed it well enough.
    """
    if not runs:
        return []
    m = len(runs[0])
    out: list[tuple[Placement, FloatArray] | None] = []
    for i in range(m):
        good = [r[i][0] for r in runs if r[i] and r[i][0][0].score >= min_score]
        if not good:
            out.append(None)
            continue
        mean = np.mean([d for _, d in good], axis=0)
        corr = [float(np.dot(d - d.mean(), mean - mean.mean())) for _, d in good]
        centre = good[int(np.argmax(corr))]
        agreeing = [d for _, d in good if _correlation(d, centre[1]) >= agree]
        out.append((centre[0], np.mean(agreeing, axis=0)))
    return out


def _correlation(a: FloatArray, b: FloatArray) -> float:
    a, b = a - a.mean(), b - b.mean()
    den = float(np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.dot(a, b)) / den if den > 0 else 1.0


def spectrally_preferred(
    full: Shape,
    place_masks: NDArray,
    vote_masks: NDArray,
    spectra: list[NDArray | None],
    placed: list | None = None,
    check: Callable[[], None] | None = None,
    margin: float = 1.0,
) -> list[bool]:
    """Which parts keep their placement: all but those whose vote region matches the part's
    exact Dirichlet spectrum ``margin`` times better than the placement region
    (:func:`~spfc_core.hamiltonian.region_spectral_mismatch`, R_part of the binary region).

    Parameters
    ----------
    place_masks, vote_masks : (m, n) bool ndarray
    spectra : list of (k,) ndarray or None
        The parts' Dirichlet eigenvalues; a part without one keeps its placement.
    placed : list, optional
        ``None`` entries (parts without a placement) are not compared (kept = False).
    check : callable, optional
        Called before every comparison (raise to cancel).
    margin : float
        How much better (ratio of mismatches) the votes must match to replace a placement.

    Returns
    -------
    list of bool
    """
    from .hamiltonian import region_spectral_mismatch

    keep = []
    for i, lam in enumerate(spectra):
        if placed is not None and placed[i] is None:
            keep.append(False)
            continue
        if lam is None:
            keep.append(True)
            continue
        if check is not None:
            check()
        r_place = region_spectral_mismatch(full, place_masks[i], lam)
        r_votes = region_spectral_mismatch(full, vote_masks[i], lam)
        keep.append(bool(r_place <= margin * r_votes))
    return keep


__all__ = [
    "spectrally_preferred",
    "Placement",
    "edge_graph",
    "graph_geodesics",
    "part_anchors",
    "anchor_candidates",
    "consistent_matches",
    "landmark_map",
    "place_part",
    "placement_densities",
    "ensemble_placements",
]
