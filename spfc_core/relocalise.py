"""Regions from scores and the re-localisation of the solver's outer loop.

The solver's indicators start, and every outer iteration restarts, from binary part regions
(:func:`masks_to_Z`): the competitive, area-capped assignment of per-part scores
(:func:`~spfc_core.proposals.regions_from_scores`) within the pins' reach, the hints and
each part's allowed vertices (:func:`pinned_masks`). The scores are region proposals at the
start (:func:`pinned_proposal_Z` with pins) and, in every outer iteration, the heat-smoothed
image of each part's current point map (:func:`relocalised_Z`).

Why re-localise: from a binary start the z-step barely moves the labels (the Mumford–Shah
term is a barrier at η = ½ and the data-term gradient is weak), so the labels come from the
images of the maps, as PFM restarts its v-step from the transported indicator.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .config import SolverConfig
from .dataterm import pointmap_from_q

if TYPE_CHECKING:
    from .solver import SolverState


def masks_to_Z(masks: NDArray, z0: float) -> NDArray:
    """(m, n) part masks → Z (m + 1, n) with ±z0, row 0 = null (covered by no part)."""
    null = ~masks.any(axis=0)
    onehot = np.vstack([null[None], masks])
    return np.where(onehot, z0, -z0).astype(np.float64)


def masks_to_soft_Z(masks: NDArray, z0: float) -> NDArray:
    """(m, n) part masks → Z (m + 1, n): the vertex's own row at ``+z0``, the other ``m`` rows
    share the rest, ``η = (1 − η(z0)) / m`` each, so that Σ_i η_i = 1 (partition of unity).

    ``±z0`` for small ``z0`` would start far from the partition constraint (Σ η = 1.7 at
    ``z0 = 0.3`` with 4 rows), and its penalty then pulls every row below ½.
    """
    from .solver import eta_of, z_of

    null = ~masks.any(axis=0)
    onehot = np.vstack([null[None], masks])
    others = (1.0 - float(eta_of(np.array([z0]))[0])) / (onehot.shape[0] - 1)
    return np.where(onehot, z0, float(z_of(np.array([others]))[0])).astype(np.float64)


def pinned_masks(
    state: SolverState,
    scores: NDArray,
    reach: list[NDArray | None],
    areas: NDArray,
    joint: bool,
) -> NDArray:
    """Regions from scores where a pinned part's scores stay within its pins' reach and its
    pinned full vertices belong to it (:mod:`spfc_core.pins`)."""
    from .proposals import regions_from_scores

    pins, hints = state.pins, state.hints
    scores = np.array(scores, dtype=np.float64)
    for i, mask in enumerate(reach):
        if mask is not None:
            scores[i] = np.where(mask, scores[i], 0.0)
    if hints:
        scores = hints.restrict_scores(scores, hints.reach_masks(state.full, state.parts))
    for i, mask in enumerate(state.allowed):
        if mask is not None:
            scores[i] = np.where(mask, scores[i], 0.0)
    masks = regions_from_scores(scores, areas, state.full.mass, joint=joint)
    for i, mask in enumerate(state.allowed):
        if mask is not None:
            masks[i] &= mask
    if pins:
        for i, t in enumerate(pins.targets):
            masks[:, t] = False
            masks[i, t] = True
    return hints.impose(masks) if hints else masks


def pinned_proposal_Z(state: SolverState, cfg: SolverConfig) -> NDArray:
    """Initial Z with the pins: a part with at least ``LANDMARK_PROPOSAL_PINS`` pins starts
    from the density of its landmark map (:meth:`spfc_core.pins.PinSet.landmark_maps`), one
    with fewer from its proposal (``state.proposal_scores``); pinned parts stay within their
    pins' reach, and unpinned parts compete for the rest."""
    from .pins import LANDMARK_PROPOSAL_PINS
    from .proposals import map_density

    pins = state.pins
    full = state.full
    maps = pins.landmark_maps(full, state.parts)
    reach = pins.reach_masks(full, state.parts)
    scores = np.array(state.proposal_scores, dtype=np.float64)
    for i, m in enumerate(maps):
        if m is not None and len(pins.rows[i]) >= LANDMARK_PROPOSAL_PINS:
            density = map_density(
                full, state.parts[i], m, state.evals_full, state.evecs_full, cfg.proposal_heat_t
            )
            # a piece without a pin (m = −1 there) keeps its share of the proposal
            scores[i] = density if np.all(m >= 0) else np.maximum(density, scores[i])
    state.proposal_scores = scores
    masks = pinned_masks(state, scores, reach, np.array([p.area for p in state.parts]), cfg.joint)
    return masks_to_Z(masks, cfg.init_z)


def pinned_pointmap(state: SolverState, i: int, region: NDArray | None) -> NDArray:
    """Part ``i``'s nearest-neighbour map in the solver's bases into ``region`` (None =
    anywhere), its pins imposed."""
    p2p = pointmap_from_q(
        state.Q[i], state.evecs_parts[i], state.evecs_full, state.r[i], target_mask=region
    )
    if state.pins:
        p2p[state.pins.rows[i]] = state.pins.targets[i]
    return p2p


def relocalised_Z(state: SolverState, cfg: SolverConfig, cancel=None) -> NDArray:
    """Z from the image of the current point maps (PFM re-initialises its v-step from the
    indicator transported by the current map; this is the sharp, point-map version): every
    part's nearest-neighbour map into its current region grown by ``reloc_rings``, its
    heat-smoothed image density, then the same competitive assignment as the proposals."""
    from .proposals import map_density

    full = state.full
    pins = state.pins
    reach = pins.reach_masks(full, state.parts) if pins else [None] * len(state.parts)
    hints = state.hints
    scores = []
    for i, part in enumerate(state.parts):
        region = full.grow(state.etas[i + 1] > 0.5, cfg.reloc_rings)
        if reach[i] is not None:
            region &= reach[i]
            region[pins.targets[i]] = True
        if hints:
            region = hints.target(i, region, full, state.parts)
        if i < len(state.allowed) and state.allowed[i] is not None:
            region &= state.allowed[i]
            if pins:
                region[pins.targets[i]] = True
        if region.sum() < 3:
            region = None
        p2p = pinned_pointmap(state, i, region)
        if cfg.reloc_zoomout:
            p2p = upsampled_map(state, i, p2p, region, cfg, cancel)
        scores.append(
            map_density(full, part, p2p, state.evals_full, state.evecs_full, cfg.reloc_heat_t)
        )
    scores = np.array(scores)
    if state.proposal_scores is not None:
        # placed parts keep part of their placement density; the others mix in their votes
        placed = [
            (i < len(state.proposal_placements) and state.proposal_placements[i] is not None)
            or (pins is not None and len(pins.rows[i]) > 0)
            or (hints is not None and hints.has(i))
            for i in range(len(state.parts))
        ]
        w = np.where(placed, cfg.reloc_blend_placed, cfg.reloc_blend)[:, None]
        if np.any(w > 0):
            scores = (1.0 - w) * scores + w * state.proposal_scores
    masks = pinned_masks(state, scores, reach, np.array([p.area for p in state.parts]), cfg.joint)
    if cfg.reloc_z > 0:
        return masks_to_soft_Z(masks, cfg.reloc_z)
    return masks_to_Z(masks, cfg.init_z)


def upsampled_map(
    state: SolverState,
    i: int,
    p2p: NDArray,
    region: NDArray | None,
    cfg: SolverConfig,
    cancel=None,
) -> NDArray:
    """A light, subsampled partial ZoomOut of part ``i``'s map up to ``k_end = r_i`` (the
    nearest neighbour in the r_i-dimensional Q basis is noisy near the part's boundary)."""
    from .zoomout import ZoomOutConfig, zoomout

    zcfg = ZoomOutConfig(
        k0=min(10, state.r[i]),
        k_end=state.r[i],
        step=cfg.reloc_zoomout_step,
        n_final_full=1,
        n_extra_final=0,
        seed=cfg.seed,
    )
    part = state.parts[i]
    res = zoomout(
        state.evecs_parts[i],
        part.mass,
        state.evecs_full,
        state.full.mass,
        init_p2p=p2p,
        r=state.r[i],
        k=state.evecs_full.shape[1],
        config=zcfg,
        target_mask=region,
        evals_part=state.evals_parts[i],
        cancel=cancel,
    )
    return res.p2p


__all__ = [
    "masks_to_Z",
    "masks_to_soft_Z",
    "pinned_masks",
    "pinned_proposal_Z",
    "relocalised_Z",
    "upsampled_map",
]
