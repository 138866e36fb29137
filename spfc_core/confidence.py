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

``confidence = Π_j s_j^{w_j}`` with weights summing to 1 (a weighted geometric mean), so one
low signal lowers it. The scales that turn signals into scores and the threshold
:data:`FLAG_THRESHOLD` were chosen on development data only (BENCHMARKS.md, confidence).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .mesh import Shape

log = logging.getLogger(__name__)

#: A part whose confidence is below this is flagged ("check this part").
FLAG_THRESHOLD = 0.6

#: Weights of the signals in the geometric mean (they sum to 1).
WEIGHTS: dict[str, float] = {
    "descriptor": 0.3,
    "spectral": 0.25,
    "coverage": 0.15,
    "orientation": 0.1,
    "neighbours": 0.1,
    "continuity": 0.1,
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

    Returns
    -------
    list of (float, dict of str to float)
        ``(confidence, scores)`` per part; ``confidence`` in [0, 1].
    """
    out = []
    for i, p2p in enumerate(maps):
        raw, scores = confidence_signals(state, i, p2p, scales)
        conf = combine(scores)
        log.debug("part %d confidence %.3f; raw %s", i + 1, conf, raw)
        out.append((conf, scores))
    return out


def weakest_signal(scores: dict[str, float]) -> str | None:
    """Name of the lowest-scoring signal (what a warning should name)."""
    return min(scores, key=scores.get) if scores else None


__all__ = [
    "FLAG_THRESHOLD",
    "WEIGHTS",
    "ConfidenceScales",
    "combine",
    "confidence_signals",
    "descriptor_ratio",
    "edge_continuity",
    "image_coverage",
    "own_region_share",
    "part_confidences",
    "weakest_signal",
]
