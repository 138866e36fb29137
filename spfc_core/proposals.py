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


def labels_to_masks(labels: NDArray, m: int) -> NDArray[np.bool_]:
    """(n,) labels (0 = null) → (m, n) part masks."""
    return np.asarray(labels)[None, :] == np.arange(1, m + 1)[:, None]


def propose_regions(
    full: Shape,
    parts: list[Shape],
    g: NDArray,
    fs: list[NDArray],
    evals_full: NDArray,
    evecs_full: NDArray,
    knn: int = 3,
    heat_t: float = 0.01,
    min_density: float = 0.05,
    joint: bool = True,
    area_factor: float = 1.0,
) -> tuple[NDArray[np.bool_], FloatArray]:
    """Descriptor-vote region proposals for all parts.

    Returns
    -------
    masks : (m, n) bool ndarray
        Proposed region of every part (disjoint when ``joint``).
    scores : (m, n) ndarray
        Smoothed vote densities.
    """
    scores = np.array(
        [
            vote_density(full, p, g, f, evals_full, evecs_full, knn, heat_t)
            for p, f in zip(parts, fs, strict=True)
        ]
    )
    return regions_from_scores(
        scores, np.array([p.area for p in parts]), full.mass, min_density, joint, area_factor
    ), scores


def select_regions(
    full: Shape,
    parts: list[Shape],
    g: NDArray,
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
    for f in fs:
        check()
        neighbours.append(descriptor_neighbours(g, f, max_k))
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
