"""Per-part confidence of a match, in [0, 1], computed without ground truth.

A wrong localisation or a reversed map looks as finished as a right one. The confidence
combines signals the result itself carries, each turned into a score in [0, 1] (1 = nothing
suspicious):

``descriptor``
    How much better the matched descriptors agree than random pairs in the same region:
    ``ρ = residual / residual_random`` (:func:`descriptor_ratio`), SHOT distances.
``spectral``
    The region's spectral mismatch (:func:`spfc_core.hamiltonian.region_spectral_mismatch`):
    the Dirichlet spectrum of the localised region {η_i > ½} against the part's own. A region
    of the wrong shape or size has a different spectrum.
``coverage``
    Bijectivity: the share of the localised region's area that the map's image reaches
    (a collapsed or folded map covers little of it).
``orientation``
    Share of the part's triangles whose image keeps its orientation
    (:func:`spfc_core.orientation.orientation_score`, mapped from [−1, 1] to [0, 1]).
``neighbours``
    Agreement with the segmentation and the other parts: the share of the part's area mapped
    into its own region rather than into a neighbour's or the null segment.
``continuity``
    Area distortion seen from the edges: the share of the part's edges whose endpoints land
    close together on the full shape (a noisy or torn map has long jumps).
``isometry``
    Global distortion against the other parts (:func:`geodesic_distortion`): how much more
    this part's map bends geodesic distances than the least distorted part of the same match
    (``raw = d_i − min_j d_j``). A smooth, orientation-preserving map into a wrong region, or
    with a limb on the wrong limb, passes the local signals but bends the part's distances.
    The level of a correct map depends on the shapes (their poses and meshes), which the best
    part of the same match measures; with a single part there is no reference and the signal
    is left out.
``adjacency``
    Pieces cut from one scan share the vertices of their cuts (they are given in one frame);
    both maps must send a shared vertex to the same place (:func:`adjacency_disagreement`).
    A pair that disagrees says one of the two is wrong; the disagreement is put on the part
    the other signals trust less (:func:`blamed_disagreement`). Left out for parts that share
    no vertex with another (fragments given in their own frames, a single part).

``confidence = Π_j s_j^{w_j}`` with weights summing to 1 over the signals present (a weighted
geometric mean), so one low signal lowers it. The scales that turn signals into scores and the
threshold :data:`FLAG_THRESHOLD` were chosen on development data only (BENCHMARKS.md,
confidence).

How to read it: a part below :data:`FLAG_THRESHOLD` is flagged ("check this part") and its
lowest score (:func:`weakest_signal`) names what looked wrong. A high confidence is no proof:
a piece of which one limb lands on another limb, with consistent descriptors there, can still
score above the threshold.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .mesh import Shape

FloatArray = NDArray[np.float64]

log = logging.getLogger(__name__)

#: A part whose confidence is below this is flagged ("check this part").
FLAG_THRESHOLD = 0.6

#: Weights of the signals in the geometric mean (they sum to 1).
WEIGHTS: dict[str, float] = {
    "descriptor": 0.3 / 1.6,
    "spectral": 0.25 / 1.6,
    "coverage": 0.15 / 1.6,
    "orientation": 0.1 / 1.6,
    "neighbours": 0.1 / 1.6,
    "continuity": 0.1 / 1.6,
    "isometry": 0.3 / 1.6,
    "adjacency": 0.3 / 1.6,
}


@dataclass
class ConfidenceScales:
    """Where each raw signal turns from a full score (1) to none (0), linearly between.

    Attributes
    ----------
    descriptor_good, descriptor_bad : float
        Descriptor ratio ρ (lower is better).
    spectral_scale : float
        ``s = exp(−mismatch / spectral_scale)``.
    coverage_good, coverage_bad : float
    orientation_good, orientation_bad : float
        On the orientation score in [−1, 1].
    neighbours_good, neighbours_bad : float
    continuity_good, continuity_bad : float
    isometry_good, isometry_bad : float
        Excess geodesic distortion over the match's least distorted part (lower is better).
    adjacency_good, adjacency_bad : float
        Distance (units of sqrt(area(full))) between the images of the vertices a part shares
        with a less suspicious neighbour (:func:`adjacency_disagreement`; lower is better).
    jump : float
        An edge "jumps" when its endpoints' images are further apart than ``jump`` times
        the mean edge length of the full shape plus the edge's own length.
    floor : float
        Smallest score (keeps the geometric mean finite and lets the other signals count).
    """

    descriptor_good: float = 0.7
    descriptor_bad: float = 1.0
    spectral_scale: float = 1.0
    coverage_good: float = 0.8
    coverage_bad: float = 0.3
    orientation_good: float = 0.9
    orientation_bad: float = 0.0
    neighbours_good: float = 0.95
    neighbours_bad: float = 0.5
    continuity_good: float = 0.98
    continuity_bad: float = 0.8
    isometry_good: float = 0.05
    isometry_bad: float = 0.15
    adjacency_good: float = 0.10
    adjacency_bad: float = 0.30
    jump: float = 4.0
    floor: float = 0.02


def _ramp(value: float, good: float, bad: float, floor: float) -> float:
    """1 at ``good``, 0 at ``bad`` (either order), linear between, clipped to [floor, 1]."""
    if not np.isfinite(value):
        return floor
    t = (value - bad) / (good - bad)
    return float(np.clip(t, floor, 1.0))


def descriptor_ratio(
    desc_part: NDArray,
    desc_full: NDArray,
    p2p: NDArray,
    mass_part: NDArray,
    region: NDArray,
    n_random: int = 2000,
    seed: int = 0,
) -> float:
    """Mean matched descriptor distance over the mean distance to random region vertices.

    Parameters
    ----------
    desc_part : (n_part, d) ndarray
    desc_full : (n_full, d) ndarray
    p2p : (n_part,) int64 ndarray
    mass_part : (n_part,) ndarray
    region : (n_full,) bool ndarray
        The part's localised region (random partners are drawn from it).

    Returns
    -------
    float
        About 1 for a map no better than chance, smaller for a good one.
    """
    from .orientation import descriptor_residual

    matched = descriptor_residual(desc_part, desc_full, p2p, mass_part)
    pool = np.flatnonzero(region)
    if pool.size == 0:
        return float("inf")
    rng = np.random.default_rng(seed)
    rows = rng.choice(len(desc_part), size=min(n_random, len(desc_part)), replace=False)
    partners = rng.choice(pool, size=rows.size, replace=True)
    rand = np.linalg.norm(np.asarray(desc_part)[rows] - np.asarray(desc_full)[partners], axis=1)
    w = np.asarray(mass_part)[rows]
    random_mean = float(np.sum(w * rand) / max(float(w.sum()), 1e-300))
    return matched / max(random_mean, 1e-12)


def image_coverage(full: Shape, p2p: NDArray, region: NDArray) -> float:
    """Share of ``region``'s area inside the map's image grown by one ring."""
    hit = np.zeros(full.n_vertices, dtype=bool)
    hit[np.asarray(p2p)] = True
    hit = full.grow(hit, 1)
    area = float(full.mass[region].sum())
    if area <= 0:
        return 0.0
    return float(full.mass[region & hit].sum()) / area


def own_region_share(part: Shape, p2p: NDArray, labels: NDArray, label: int) -> float:
    """Area share of the part mapped into the full-shape vertices labelled ``label``."""
    inside = np.asarray(labels)[np.asarray(p2p)] == label
    return float(np.sum(part.mass[inside]) / max(float(part.mass.sum()), 1e-300))


def edge_continuity(part: Shape, full: Shape, p2p: NDArray, jump: float) -> float:
    """Length-weighted share of part edges whose endpoints' images are close together."""
    e = part.edges
    length = np.linalg.norm(part.vertices[e[:, 0]] - part.vertices[e[:, 1]], axis=1)
    fe = full.edges
    mean_edge = float(
        np.mean(np.linalg.norm(full.vertices[fe[:, 0]] - full.vertices[fe[:, 1]], axis=1))
    )
    img = np.linalg.norm(full.vertices[p2p[e[:, 0]]] - full.vertices[p2p[e[:, 1]]], axis=1)
    ok = img <= length + jump * mean_edge
    return float(np.sum(length * ok) / max(float(length.sum()), 1e-300))


def geodesic_distortion(part: Shape, full: Shape, p2p: NDArray, n_sources: int = 24) -> float:
    """Mean of ``min(|d_full(T(x), T(y)) − d_part(x, y)| / d_part(x, y), 1)`` over pairs of
    farthest-point samples ``x, y`` of the part (edge-graph Dijkstra distances).

    Parameters
    ----------
    part, full : Shape
        Meshes (a point cloud has no edge graph: ``nan``).
    p2p : (n_part,) int64 ndarray
    n_sources : int
        Samples (``n_sources (n_sources − 1) / 2`` pairs).

    Returns
    -------
    float
        0 for an isometry; ``nan`` when it cannot be measured.
    """
    from .localization import farthest_point_sampling
    from .placement import edge_graph, graph_geodesics

    if len(part.faces) == 0 or len(full.faces) == 0 or part.n_vertices < 3:
        return float("nan")
    src = farthest_point_sampling(part.vertices, min(int(n_sources), part.n_vertices))
    d_part = graph_geodesics(edge_graph(part), src)[:, src]
    img = np.asarray(p2p, dtype=np.int64)[src]
    d_full = graph_geodesics(edge_graph(full), img)[:, img]
    iu = np.triu_indices(len(src), 1)
    a, b = d_part[iu], d_full[iu]
    ok = np.isfinite(a) & (a > 0)
    if not ok.any():
        return float("nan")
    return float(np.mean(np.minimum(np.abs(b[ok] - a[ok]) / a[ok], 1.0)))


def shared_vertices(parts, tol: float = 1e-6) -> dict[tuple[int, int], tuple[NDArray, NDArray]]:
    """Boundary vertices that two parts share in space: pieces cut from one scan.

    Parameters
    ----------
    parts : sequence of Shape
        In one coordinate frame (as given: the pieces of one scan keep their placement).
    tol : float
        Coincidence distance, relative to the diagonal of all parts' bounding box.

    Returns
    -------
    dict
        ``(i, j) -> (vi, vj)`` for ``i < j``: (s,) int64 vertex indices of part ``i`` and
        part ``j`` at the same place; pairs that share nothing are absent.
    """
    from scipy.spatial import cKDTree

    if len(parts) < 2:
        return {}
    pts = np.vstack([p.vertices for p in parts])
    radius = float(tol) * float(np.linalg.norm(np.ptp(pts, axis=0)))
    bnd = [np.asarray(p.boundary_vertices, dtype=np.int64) for p in parts]
    trees = [cKDTree(p.vertices[b]) if len(b) else None for p, b in zip(parts, bnd, strict=True)]
    out = {}
    for i in range(len(parts)):
        for j in range(i + 1, len(parts)):
            if trees[i] is None or trees[j] is None:
                continue
            d, k = trees[j].query(parts[i].vertices[bnd[i]], distance_upper_bound=radius)
            hit = np.isfinite(d)
            if hit.any():
                out[(i, j)] = (bnd[i][hit], bnd[j][k[hit]])
    return out


def adjacency_disagreement(
    full: Shape,
    parts,
    maps: list[NDArray],
    shared: dict | None = None,
    n_samples: int = 16,
    min_shared: int = 5,
) -> FloatArray:
    """How far apart two neighbouring parts map the points they share, (m, m) symmetric.

    Pieces cut from one scan meet along their cuts; a vertex on a cut belongs to both, and
    both maps must send it to the same place of the full shape. ``D[i, j]`` is the median
    full-shape geodesic distance (edge graph, in units of sqrt(area(full))) between the two
    parts' images of up to ``n_samples`` shared vertices (farthest-point samples of them);
    ``nan`` where the parts share fewer than ``min_shared`` vertices (not neighbours, or
    fragments given in their own frames).
    """
    from .localization import farthest_point_sampling
    from .placement import edge_graph, graph_geodesics

    m = len(parts)
    out = np.full((m, m), np.nan)
    shared = shared_vertices(parts) if shared is None else shared
    if not shared or len(full.faces) == 0:
        return out
    graph = edge_graph(full)
    unit = float(np.sqrt(full.area))
    for (i, j), (vi, vj) in shared.items():
        if len(vi) < min_shared:
            continue
        pick = farthest_point_sampling(parts[i].vertices[vi], min(int(n_samples), len(vi)))
        a = np.asarray(maps[i], dtype=np.int64)[vi[pick]]
        b = np.asarray(maps[j], dtype=np.int64)[vj[pick]]
        ok = (a >= 0) & (b >= 0)
        if not ok.any():
            continue
        d = graph_geodesics(graph, a[ok])[np.arange(ok.sum()), b[ok]]
        out[i, j] = out[j, i] = float(np.median(d)) / unit
    return out


def confidence_signals(
    state,
    i: int,
    p2p: NDArray,
    scales: ConfidenceScales | None = None,
    spectral_k: int = 8,
) -> tuple[dict[str, float], dict[str, float]]:
    """Raw signals and their scores for part ``i`` of a solver state.

    Parameters
    ----------
    state : SolverState
    i : int
    p2p : (n_i,) int64 ndarray
        The part's final map.
    scales : ConfidenceScales, optional
    spectral_k : int
        Dirichlet eigenvalues compared.

    Returns
    -------
    raw : dict of str to float
    scores : dict of str to float
        Each in [floor, 1]; signals that cannot be computed (no descriptors, no Dirichlet
        spectrum of the part) are left out.
    """
    from .hamiltonian import region_spectral_mismatch
    from .orientation import orientation_score

    sc = scales or ConfidenceScales()
    full, part = state.full, state.parts[i]
    p2p = np.asarray(p2p, dtype=np.int64)
    labels = np.argmax(state.etas, axis=0)
    region = labels == i + 1
    if not region.any():
        region = state.etas[i + 1] > 0.5
    raw: dict[str, float] = {}
    scores: dict[str, float] = {}
    descriptors = getattr(state, "descriptors", None)
    if descriptors is not None and region.any():
        g, f = descriptors
        raw["descriptor"] = descriptor_ratio(f[i], g, p2p, part.mass, region)
        scores["descriptor"] = _ramp(
            raw["descriptor"], sc.descriptor_good, sc.descriptor_bad, sc.floor
        )
    lam = None
    if len(part.boundary_vertices) > 0:
        try:
            lam = part.dirichlet_eigenpairs(spectral_k)[0]
        except Exception:  # noqa: BLE001 - a part without a usable spectrum just skips it
            lam = None
    if lam is not None and np.all(np.isfinite(lam)) and np.all(lam > 0):
        raw["spectral"] = region_spectral_mismatch(full, region, lam)
        scores["spectral"] = (
            float(max(np.exp(-raw["spectral"] / sc.spectral_scale), sc.floor))
            if np.isfinite(raw["spectral"])
            else sc.floor
        )
    raw["coverage"] = image_coverage(full, p2p, region) if region.any() else 0.0
    scores["coverage"] = _ramp(raw["coverage"], sc.coverage_good, sc.coverage_bad, sc.floor)
    raw["orientation"] = orientation_score(part, full, p2p, state.evecs_parts[i])
    scores["orientation"] = _ramp(
        raw["orientation"], sc.orientation_good, sc.orientation_bad, sc.floor
    )
    raw["neighbours"] = own_region_share(part, p2p, labels, i + 1)
    scores["neighbours"] = _ramp(raw["neighbours"], sc.neighbours_good, sc.neighbours_bad, sc.floor)
    raw["continuity"] = edge_continuity(part, full, p2p, sc.jump)
    scores["continuity"] = _ramp(raw["continuity"], sc.continuity_good, sc.continuity_bad, sc.floor)
    return raw, scores


def combine(scores: dict[str, float], weights: dict[str, float] | None = None) -> float:
    """Weighted geometric mean of the scores present (weights renormalised over them)."""
    weights = weights or WEIGHTS
    keys = [k for k in scores if k in weights and weights[k] > 0]
    if not keys:
        return float("nan")
    w = np.array([weights[k] for k in keys])
    s = np.array([max(scores[k], 1e-12) for k in keys])
    return float(np.exp(np.sum(w * np.log(s)) / w.sum()))


def part_confidences(
    state, maps: list[NDArray], scales: ConfidenceScales | None = None
) -> list[tuple[float, dict[str, float]]]:
    """Confidence and signal scores of every part.

    The ``isometry`` signal compares the parts' geodesic distortions with each other, so it
    is computed here for all parts at once (with two parts or more).

    Parameters
    ----------
    state : SolverState
    maps : list of (n_i,) int64 ndarray
        Every part's final map.
    scales : ConfidenceScales, optional

    Returns
    -------
    list of (float, dict of str to float)
        ``(confidence, scores)`` per part; ``confidence`` in [0, 1].
    """
    sc = scales or ConfidenceScales()
    distortion = np.array(
        [geodesic_distortion(state.parts[i], state.full, p2p) for i, p2p in enumerate(maps)]
    )
    finite = distortion[np.isfinite(distortion)]
    signals = []
    for i, p2p in enumerate(maps):
        raw, scores = confidence_signals(state, i, p2p, scales)
        if finite.size >= 2 and np.isfinite(distortion[i]):
            raw["isometry"] = float(distortion[i] - finite.min())
            scores["isometry"] = _ramp(raw["isometry"], sc.isometry_good, sc.isometry_bad, sc.floor)
        signals.append((raw, scores))
    blamed = blamed_disagreement(
        adjacency_disagreement(state.full, list(state.parts)[: len(maps)], maps),
        [combine(scores) for _, scores in signals],
    )
    out = []
    for i, (raw, scores) in enumerate(signals):
        if np.isfinite(blamed[i]):
            raw["adjacency"] = float(blamed[i])
            scores["adjacency"] = _ramp(
                raw["adjacency"], sc.adjacency_good, sc.adjacency_bad, sc.floor
            )
        conf = combine(scores)
        log.debug("part %d confidence %.3f; raw %s", i + 1, conf, raw)
        out.append((conf, scores))
    return out


def blamed_disagreement(disagreement: FloatArray, base: list[float]) -> FloatArray:
    """Each part's share of its neighbours' disagreement, (m,) (``nan``: no neighbour).

    A large ``D[i, j]`` says that part ``i`` or part ``j`` is wrong, not which one: it is
    put on the part the other signals already trust less (``base``, the confidence without
    this signal; ties blame both). A part's raw signal is the largest disagreement put on it,
    0 when it has neighbours and none blames it.
    """
    m = len(base)
    out = np.full(m, np.nan)
    for i in range(m):
        own = [
            disagreement[i, j]
            for j in range(m)
            if j != i and np.isfinite(disagreement[i, j]) and base[i] <= base[j]
        ]
        if own:
            out[i] = max(own)
        elif np.isfinite(disagreement[i]).any():
            out[i] = 0.0
    return out


def weakest_signal(scores: dict[str, float]) -> str | None:
    """Name of the lowest-scoring signal (what a warning should name)."""
    return min(scores, key=scores.get) if scores else None


__all__ = [
    "FLAG_THRESHOLD",
    "WEIGHTS",
    "ConfidenceScales",
    "adjacency_disagreement",
    "blamed_disagreement",
    "combine",
    "confidence_signals",
    "descriptor_ratio",
    "edge_continuity",
    "geodesic_distortion",
    "image_coverage",
    "own_region_share",
    "shared_vertices",
    "part_confidences",
    "weakest_signal",
]
