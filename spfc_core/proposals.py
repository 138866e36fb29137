"""Region proposals from descriptor votes: the solver's initial indicators (no ground truth).

For every part ``X_i`` each part vertex ``p`` votes for its ``knn`` nearest neighbours on the
full shape ``Y`` in descriptor space (exact search), with weight ``S_X[p] · w_pq`` (its area,
split over the neighbours by a Gaussian of the descriptor distance, ``Σ_q w_pq = 1``). The vote
*density* ``d_i = votes_i / S_Y`` (votes per unit area of ``Y``) is ≈ 1 inside the part's true
region when the descriptors match and ≈ 0 elsewhere, because the votes of a part add up to its
area. The density is low-pass filtered by the heat kernel in the first ``K`` Laplacian
eigenfunctions of ``Y``,

.. math::

    \\tilde d_i = \\Phi_Y \\, \\mathrm{diag}(e^{-t_i \\lambda}) \\, \\Phi_Y^\\top S_Y d_i,
    \\qquad t_i = c_t \\cdot \\mathrm{area}(X_i),

(``t`` has units of area, so the filter is scale-invariant and proportional to the part's
size), which removes isolated wrong votes (symmetric flips, flat regions).

Competitive assignment with a null label: all (part, vertex) pairs are visited by decreasing
smoothed density; a vertex goes to the first part that claims it while that part's claimed
area is below ``area(X_i)`` and the density is above ``min_density``. Unclaimed vertices form the
null segment ``X'_0``. The parts' area constraints make the labels compete for contested
vertices (e.g. two similar legs), and the null label absorbs what no part explains.

A few neighbours per vertex (``knn = 3`` by default) make a denser, less noisy vote map than
one; many blur the parts into each other (BENCHMARKS.md, "Localisation").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from .errors import InputError
from .knn import nearest_neighbors
from .mesh import Shape

FloatArray = NDArray[np.float64]

#: Radius factors of :func:`part_radius_factors` are rounded to multiples of this, so that a
#: problem needs few full-shape SHOT computations.
RADIUS_STEP = 0.125


def part_radius_factors(
    full: Shape,
    parts: Sequence[Shape],
    mode: str,
    ref: float,
    floor: float,
    base_radius: float | None = None,
) -> list[float]:
    """SHOT support radius of every part's localisation descriptors, as a factor of the
    default radius, rounded to a multiple of :data:`RADIUS_STEP` within ``[floor, 1]``.

    A small or thin piece is mostly boundary at the default radius: the support of its
    descriptors reaches over the cut, and they no longer match the full shape's. A radius
    that shrinks with the piece keeps more of them intact.

    * ``"area"``: ``sqrt(area(X_i) / (ref · area(Y)))``: pieces of at least the share ``ref``
      of the full shape's area keep the default radius.
    * ``"boundary"``: the largest factor at which at most the share ``ref`` of the piece's
      vertices lie within ``factor · base_radius`` of its boundary (graph distance), the
      vertices whose descriptors the cut corrupts.
    * ``"fixed"``: 1 for every part.

    Parameters
    ----------
    full : Shape
    parts : sequence of Shape
        In the same units as ``full``.
    mode : {"fixed", "area", "boundary"}
    ref : float
        Reference area share (``"area"``) or boundary share (``"boundary"``), > 0.
    floor : float
        Smallest factor, in (0, 1].
    base_radius : float, optional
        The default SHOT radius (``"boundary"``; default ``0.05 · sqrt(area(full))``).

    Returns
    -------
    list of float
        One factor per part.
    """
    if not 0 < floor <= 1 or ref <= 0:
        raise InputError("part_radius_factors", "needs 0 < floor <= 1 and ref > 0")
    if mode not in ("fixed", "area", "boundary"):
        raise InputError("part_radius_factors", f"unknown mode {mode!r}")
    grid = np.arange(1.0, floor - 1e-9, -RADIUS_STEP)
    grid = np.append(grid, floor) if grid[-1] > floor + 1e-9 else grid
    out = []
    for p in parts:
        if mode == "fixed":
            out.append(1.0)
        elif mode == "area":
            raw = float(np.sqrt(p.area / (ref * full.area)))
            q = round(min(max(raw, floor), 1.0) / RADIUS_STEP) * RADIUS_STEP
            out.append(float(min(max(q, floor), 1.0)))
        else:
            out.append(_boundary_factor(p, grid, ref, base_radius or 0.05 * np.sqrt(full.area)))
    return out


def _boundary_factor(part: Shape, grid: NDArray, share: float, base_radius: float) -> float:
    """The largest factor of ``grid`` (decreasing) at which at most ``share`` of the part's
    vertices lie within ``factor · base_radius`` of its boundary; the last one otherwise."""
    from .placement import edge_graph, graph_geodesics

    bnd = part.boundary_vertices
    if len(bnd) == 0:
        return float(grid[0])
    to_bnd = graph_geodesics(edge_graph(part), bnd, limit=float(base_radius)).min(axis=0)
    for fac in grid:
        if float(np.mean(to_bnd < fac * base_radius)) <= share:
            return float(fac)
    return float(grid[-1])


def localisation_descriptors(
    full: Shape,
    parts: Sequence[Shape],
    g: NDArray,
    fs: Sequence[NDArray],
    cfg,
    factors: Sequence[float],
) -> tuple[list[NDArray], list[NDArray]]:
    """SHOT descriptors for the votes and placements at per-part radii.

    Part ``i`` is described at ``factors[i] ·`` :func:`~spfc_core.descriptors.shot_radius`
    (:func:`part_radius_factors`); the full shape once per distinct factor. Factor 1 reuses
    ``g`` and ``fs`` (the data term's descriptors).

    Parameters
    ----------
    full : Shape
    parts : sequence of Shape
    g : (n, d) ndarray
    fs : sequence of (n_i, d) ndarray
        The descriptors at the default radius.
    cfg : DescriptorConfig
        SHOT settings (``kind`` must be ``"shot"``).
    factors : sequence of float

    Returns
    -------
    gs : list of (n, d) ndarray
        Full-shape descriptors per part (the same array for equal factors).
    fs : list of (n_i, d) ndarray
    """
    from . import descriptors as dsc
    from .pointcloud import part_shot_oriented

    if cfg.kind != "shot":
        raise InputError("descriptors.kind", "per-part radii need SHOT descriptors")
    base = dsc.shot_radius(full, cfg.shot_radius)
    by_factor: dict[float, NDArray] = {1.0: np.asarray(g)}
    gs, out_f = [], []
    for part, f, fac in zip(parts, fs, factors, strict=True):
        fac = float(fac)
        if fac == 1.0:
            gs.append(by_factor[1.0])
            out_f.append(np.asarray(f))
            continue
        kw = dict(radius=base * fac, n_bins=cfg.shot_bins, variant=cfg.shot_variant)
        if fac not in by_factor:
            by_factor[fac] = dsc.shot(full, **kw)
        gs.append(by_factor[fac])
        out_f.append(part_shot_oriented(part, by_factor[fac], **kw))
    return gs, out_f


def per_part(g: NDArray | Sequence[NDArray], m: int) -> list[NDArray]:
    """Full-shape descriptors for each of ``m`` parts: one (n, d) array shared by all, or a
    sequence of ``m`` arrays (per-part localisation descriptors) given as is."""
    if isinstance(g, np.ndarray):
        return [g] * m
    g = list(g)
    if len(g) != m:
        raise InputError("descriptors", f"got {len(g)} full-shape descriptor sets for {m} parts")
    return g


def vote_density(
    full: Shape,
    part: Shape,
    g: NDArray,
    f: NDArray,
    evals_full: NDArray,
    evecs_full: NDArray,
    knn: int = 3,
    heat_t: float = 0.01,
) -> FloatArray:
    """Smoothed descriptor-vote density of one part on the full shape, shape (n,).

    Parameters
    ----------
    full, part : Shape
        In the same units.
    g : (n, d) ndarray
        Full-shape descriptors.
    f : (n_X, d) ndarray
        Part descriptors.
    evals_full, evecs_full : (K,), (n, K) ndarray
        Laplacian eigenpairs of ``full`` (mass-orthonormal) for the heat filter.
    knn : int
    heat_t : float
        ``c_t``: diffusion time ``t = c_t · area(part)``.
    """
    nn, d2 = descriptor_neighbours(g, f, knn)
    return density_from_neighbours(full, part, nn, d2, evals_full, evecs_full, knn, heat_t)


def descriptor_neighbours(g: NDArray, f: NDArray, knn: int) -> tuple[NDArray, NDArray]:
    """The ``knn`` nearest full-shape descriptors of every part descriptor (exact search).

    Returns
    -------
    nn : (n_X, knn) int64 ndarray
    d2 : (n_X, knn) ndarray
        Squared distances, nearest first.
    """
    g = np.asarray(g)
    f = np.asarray(f)
    if g.ndim != 2 or f.ndim != 2 or g.shape[1] != f.shape[1]:
        raise InputError("descriptors", f"shapes {g.shape} and {f.shape} do not match")
    k_eff = int(min(knn, g.shape[0]))
    nn, d2 = nearest_neighbors(f, g, k=k_eff, return_distances=True)
    return nn.reshape(len(f), k_eff), np.maximum(d2.reshape(len(f), k_eff), 0.0)


def density_from_neighbours(
    full: Shape,
    part: Shape,
    nn: NDArray,
    d2: NDArray,
    evals_full: NDArray,
    evecs_full: NDArray,
    knn: int,
    heat_t: float,
) -> FloatArray:
    """:func:`vote_density` from precomputed neighbours (the first ``knn`` columns are used,
    so one search serves several ``knn``)."""
    k_eff = int(min(knn, nn.shape[1]))
    nn, d2 = nn[:, :k_eff], d2[:, :k_eff]
    scale = float(np.mean(d2[:, -1])) + 1e-12  # robust to exact (zero-distance) matches
    w = np.exp(-d2 / scale)
    w /= w.sum(axis=1, keepdims=True)
    w *= np.asarray(part.mass)[:, None]
    votes = np.bincount(nn.ravel(), weights=w.ravel(), minlength=full.n_vertices)
    mass = np.asarray(full.mass, dtype=np.float64)
    dens = votes / mass
    t = float(heat_t) * float(part.area)
    lam = np.asarray(evals_full, dtype=np.float64)
    phi = np.asarray(evecs_full, dtype=np.float64)
    return phi @ (np.exp(-t * lam) * (phi.T @ (mass * dens)))


def map_density(
    full: Shape,
    part: Shape,
    p2p: NDArray,
    evals_full: NDArray,
    evecs_full: NDArray,
    heat_t: float = 0.01,
) -> FloatArray:
    """Smoothed density of the image of a point map part → full, shape (n,).

    Every part vertex puts its area on its image vertex; density and heat filter as in
    :func:`vote_density` (a one-neighbour vote with known matches).
    """
    p2p = np.asarray(p2p, dtype=np.int64).ravel()
    ok = p2p >= 0
    votes = np.bincount(p2p[ok], weights=np.asarray(part.mass)[ok], minlength=full.n_vertices)
    t = float(heat_t) * float(part.area)
    lam = np.asarray(evals_full, dtype=np.float64)
    phi = np.asarray(evecs_full, dtype=np.float64)
    return phi @ (np.exp(-t * lam) * (phi.T @ votes))


def competitive_labels(
    scores: NDArray,
    part_areas: NDArray,
    mass: NDArray,
    min_density: float = 0.05,
    area_factor: float = 1.0,
) -> NDArray[np.int64]:
    """Area-capped competitive assignment, 0 = null, i = part i (1-based).

    Parameters
    ----------
    scores : (m, n) ndarray
        Smoothed vote densities.
    part_areas : (m,) ndarray
    mass : (n,) ndarray
    min_density : float
        Pairs below this density are never assigned.
    area_factor : float
        Each part may claim up to ``area_factor · area(X_i)``.
    """
    s = np.asarray(scores, dtype=np.float64)
    m, n = s.shape
    areas = float(area_factor) * np.asarray(part_areas, dtype=np.float64)
    mass = np.asarray(mass, dtype=np.float64)
    flat = s.ravel()
    keep = np.flatnonzero(flat > min_density)
    order = keep[np.argsort(-flat[keep], kind="stable")]
    labels = np.zeros(n, dtype=np.int64)
    filled = np.zeros(m)
    owned = np.zeros(n, dtype=bool)
    parts_of = (order // n).tolist()
    verts_of = (order % n).tolist()
    mass_l = mass.tolist()
    areas_l = areas.tolist()
    open_parts = m
    for p, v in zip(parts_of, verts_of, strict=True):
        if owned[v] or filled[p] >= areas_l[p]:
            continue
        owned[v] = True
        labels[v] = p + 1
        filled[p] += mass_l[v]
        if filled[p] >= areas_l[p]:
            open_parts -= 1
            if open_parts == 0:
                break
    return labels


def independent_masks(
    scores: NDArray,
    part_areas: NDArray,
    mass: NDArray,
    min_density: float = 0.05,
    area_factor: float = 1.0,
) -> NDArray[np.bool_]:
    """Per-part regions without competition (may overlap): the top-density vertices of every
    part up to ``area_factor · area(X_i)``, shape (m, n)."""
    s = np.asarray(scores, dtype=np.float64)
    mass = np.asarray(mass, dtype=np.float64)
    out = np.zeros(s.shape, dtype=bool)
    for i, a in enumerate(np.asarray(part_areas, dtype=np.float64)):
        order = np.argsort(-s[i], kind="stable")
        cum = np.cumsum(mass[order])
        cnt = int(np.searchsorted(cum, float(area_factor) * a)) + 1
        sel = order[:cnt]
        out[i, sel[s[i, sel] > min_density]] = True
    return out


def adjacency_prior(
    full: Shape,
    parts: Sequence[Shape],
    scores: NDArray,
    confidence: Sequence[float],
    min_confidence: float,
    bandwidth: float,
    mask_of: Callable[[NDArray], NDArray] | None = None,
) -> tuple[FloatArray, list[int]]:
    """Pull the weakly placed parts next to the confidently placed ones.

    All pieces are cut from one connected partial, so every part's region lies near the
    others'. Where some parts are placed confidently (``confidence ≥ min_confidence``) and
    others are not, a weak part's density is multiplied by ``exp(−d(v) / (bandwidth ·
    sqrt(area(X_i))))``, ``d`` the graph distance of ``v`` to the confident parts' regions
    (their competitive regions from ``scores``): its votes far from the rest of the
    partial (another limb, the mirror side) lose to those near it.

    Parameters
    ----------
    full : Shape
    parts : sequence of Shape
    scores : (m, n) ndarray
        Densities.
    confidence : sequence of float
        Per part, e.g. its placement's consistency score (0 = none).
    min_confidence : float
    bandwidth : float
        Decay length in units of ``sqrt(area(X_i))``.
    mask_of : callable, optional
        ``scores → (m, n) masks`` (default: :func:`regions_from_scores` with the parts'
        areas).

    Returns
    -------
    scores : (m, n) ndarray
        A copy, the weak parts' rows weighted.
    weak : list of int
        The parts that were weighted.
    """
    from scipy.sparse.csgraph import dijkstra

    from .placement import edge_graph

    s = np.array(scores, dtype=np.float64)
    conf = np.asarray(confidence, dtype=np.float64)
    strong = conf >= min_confidence
    weak = [i for i in range(len(parts)) if not strong[i]]
    if not weak or not strong.any():
        return s, []
    if mask_of is None:
        areas = np.array([p.area for p in parts])
        masks = regions_from_scores(s, areas, full.mass)
    else:
        masks = mask_of(s)
    src = np.flatnonzero(masks[strong].any(axis=0))
    if len(src) == 0:
        return s, []
    d = dijkstra(edge_graph(full), directed=False, indices=src, min_only=True)
    d = np.where(np.isfinite(d), d, np.inf)  # other components: weight 0
    for i in weak:
        h = float(bandwidth) * float(np.sqrt(parts[i].area)) + 1e-12
        s[i] *= np.exp(-d / h)
    return s, weak


def labels_to_masks(labels: NDArray, m: int) -> NDArray[np.bool_]:
    """(n,) labels (0 = null) → (m, n) part masks."""
    return np.asarray(labels)[None, :] == np.arange(1, m + 1)[:, None]


def propose_regions(
    full: Shape,
    parts: list[Shape],
    g: NDArray | Sequence[NDArray],
    fs: list[NDArray],
    evals_full: NDArray,
    evecs_full: NDArray,
    knn: int = 3,
    heat_t: float = 0.01,
    min_density: float = 0.05,
    joint: bool = True,
    area_factor: float = 1.0,
) -> tuple[NDArray[np.bool_], FloatArray]:
    """Descriptor-vote region proposals for all parts (``g``: the full shape's descriptors,
    or one array per part, :func:`per_part`).

    Returns
    -------
    masks : (m, n) bool ndarray
        Proposed region of every part (disjoint when ``joint``).
    scores : (m, n) ndarray
        Smoothed vote densities.
    """
    scores = np.array(
        [
            vote_density(full, p, gi, f, evals_full, evecs_full, knn, heat_t)
            for p, gi, f in zip(parts, per_part(g, len(parts)), fs, strict=True)
        ]
    )
    return regions_from_scores(
        scores, np.array([p.area for p in parts]), full.mass, min_density, joint, area_factor
    ), scores


def select_regions(
    full: Shape,
    parts: list[Shape],
    g: NDArray | Sequence[NDArray],
    fs: list[NDArray],
    evals_full: NDArray,
    evecs_full: NDArray,
    part_spectra: list[NDArray | None],
    knns: Sequence[int],
    heat_ts: Sequence[float],
    default: tuple[int, float],
    min_density: float = 0.05,
    joint: bool = True,
    check: Callable[[], None] | None = None,
) -> tuple[NDArray[np.bool_], FloatArray, list[tuple[int, float]]]:
    """Multi-start proposals: every part keeps the vote setting whose region's spectrum best
    matches its own.

    For every setting ``(knn, heat_t)`` in ``knns × heat_ts`` the regions of all parts are
    proposed as in :func:`propose_regions` (one neighbour search serves all ``knn``). Each part
    ``i`` then keeps the setting whose region minimises
    :func:`~spfc_core.hamiltonian.region_spectral_mismatch` against ``part_spectra[i]`` (R_part of
    the binary region, exact), and the final regions are assigned jointly from the kept
    densities. A part whose spectrum is ``None`` (no boundary) keeps ``default``.

    Parameters
    ----------
    g : (n, d) ndarray or sequence of them
        The full shape's descriptors, or one array per part (:func:`per_part`).
    part_spectra : list of (k,) ndarray or None
        Dirichlet eigenvalues of every part.
    knns, heat_ts : sequence
        The settings tried; ``default`` is always among them.
    check : callable, optional
        Called between neighbour searches and eigen-solves; raise from it to cancel.

    Returns
    -------
    masks : (m, n) bool ndarray
    scores : (m, n) ndarray
        The kept densities.
    choice : list of (knn, heat_t)
        The setting kept for every part.
    """
    from .hamiltonian import region_spectral_mismatch

    settings = [tuple(default)] + [
        (int(k), float(t)) for k in knns for t in heat_ts if (int(k), float(t)) != tuple(default)
    ]
    check = check or (lambda: None)
    max_k = max(k for k, _ in settings)
    neighbours = []
    for gi, f in zip(per_part(g, len(parts)), fs, strict=True):
        check()
        neighbours.append(descriptor_neighbours(gi, f, max_k))
    areas = np.array([p.area for p in parts])
    m = len(parts)
    best = [np.inf] * m
    choice = [settings[0]] * m
    kept = np.zeros((m, full.n_vertices))
    cache: dict[bytes, float] = {}
    for n_set, (knn, heat_t) in enumerate(settings):
        scores = np.array(
            [
                density_from_neighbours(full, p, nn, d2, evals_full, evecs_full, knn, heat_t)
                for p, (nn, d2) in zip(parts, neighbours, strict=True)
            ]
        )
        if n_set == 0:
            kept[:] = scores
        masks = regions_from_scores(scores, areas, full.mass, min_density, joint)
        for i in range(m):
            if part_spectra[i] is None:
                continue
            key = np.packbits(masks[i]).tobytes() + bytes([i])
            if key not in cache:
                check()
                cache[key] = region_spectral_mismatch(full, masks[i], part_spectra[i])
            if cache[key] < best[i]:
                best[i], choice[i] = cache[key], (knn, heat_t)
                kept[i] = scores[i]
    return regions_from_scores(kept, areas, full.mass, min_density, joint), kept, choice


def regions_from_scores(
    scores: NDArray,
    part_areas: NDArray,
    mass: NDArray,
    min_density: float = 0.05,
    joint: bool = True,
    area_factor: float = 1.0,
) -> NDArray[np.bool_]:
    """Competitive (``joint``) or independent regions (m, n) from density scores."""
    if joint:
        labels = competitive_labels(scores, part_areas, mass, min_density, area_factor)
        return labels_to_masks(labels, np.asarray(scores).shape[0])
    return independent_masks(scores, part_areas, mass, min_density, area_factor)


__all__ = [
    "RADIUS_STEP",
    "part_radius_factors",
    "per_part",
    "adjacency_prior",
    "localisation_descriptors",
    "map_density",
    "vote_density",
    "competitive_labels",
    "independent_masks",
    "labels_to_masks",
    "propose_regions",
    "select_regions",
    "descriptor_neighbours",
    "density_from_neighbours",
    "regions_from_scores",
]
