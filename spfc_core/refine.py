"""Point-map refinement after the solver: a table of strategies, one per ``RefineConfig.method``.

Every strategy takes the solver's state, the refinement config and the reporter and returns
one point map per part; :data:`STRATEGIES` maps the method names to them and :func:`refine`
looks the configured one up.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from . import pins as pins_mod
from .config import RefineConfig
from .errors import InputError
from .knn import nearest_neighbors
from .orientation import map_energy, orient_part
from .progress import Reporter
from .solver import SolverState
from .zoomout import ZoomOut

log = logging.getLogger(__name__)

#: ``strategy(state, config, reporter) -> maps``: one (n_i,) int64 point map per part.
Strategy = Callable[[SolverState, RefineConfig, Reporter], list[NDArray]]

#: ``refine_part(state, i, target_mask, config, reporter, maps) -> p2p`` of part ``i``;
#: ``maps`` holds every part's latest map (for progress snapshots).
PartRefiner = Callable[
    [SolverState, int, NDArray | None, RefineConfig, Reporter, list[NDArray]], NDArray
]


def target_region(state: SolverState, i: int, rings: int) -> NDArray | None:
    """Part i's localised region {η_i > 0.5} grown by ``rings`` rings, with its pins' full
    vertices, within the part's allowed vertices (``state.allowed``: a re-match keeps the
    map off the fixed parts' regions). None when empty and nothing bounds the part; a part
    with an allowed mask falls back to that mask, never to the whole shape."""
    allowed = state.allowed[i] if i < len(state.allowed) else None
    mask = state.full.grow(state.etas[i + 1] > 0.5, rings)
    if allowed is not None:
        mask &= allowed
    pins = getattr(state, "pins", None)
    if pins:
        mask[pins.targets[i]] = True
    hints = getattr(state, "hints", None)
    if hints:
        mask = hints.target(i, mask, state.full, state.parts)
    if mask.sum() >= 3:
        return mask
    return allowed.copy() if allowed is not None and allowed.sum() >= 3 else None


def icp_refine(
    evecs_part: NDArray,
    evecs_full: NDArray,
    Q: NDArray,
    iters: int,
    target_mask: NDArray | None,
    reporter: Reporter,
) -> NDArray:
    """ICP in the solver's bases (orthogonal Procrustes, as in PFM/FSPM).

    Part rows ``Φ_X[p, :r]`` are mapped by ``Dᵀ`` (r × k, orthonormal rows, initialised from
    Qᵀ) and matched to the nearest full rows ``Φ_Y[q, :k]``; D is re-fitted to the matches.

    Returns
    -------
    (n_X,) int64 ndarray
    """
    k, r = Q.shape
    ex = evecs_part[:, :r]
    targets = np.flatnonzero(target_mask) if target_mask is not None else None
    ey = evecs_full[:, :k] if targets is None else evecs_full[targets, :k]
    D = Q.copy()
    p2p = None
    for _ in range(max(iters, 1)):
        reporter.check()
        new = nearest_neighbors(ex @ D.T, ey)
        if p2p is not None and np.array_equal(new, p2p):
            break
        p2p = new
        u, _, vt = np.linalg.svd(ex.T @ ey[p2p], full_matrices=False)  # (r, k)
        D = (u @ vt).T
    return p2p if targets is None else targets[p2p]


def each_part(refine_part: PartRefiner) -> Strategy:
    """A strategy that refines the parts one after another, each within its target region
    (``non_colliding``: the localised region grown by ``grow_rings`` rings)."""

    def strategy(state: SolverState, cfg: RefineConfig, reporter: Reporter) -> list[NDArray]:
        maps = [p.copy() for p in state.p2p]
        for i in range(len(state.parts)):
            mask = target_region(state, i, cfg.grow_rings) if cfg.non_colliding else None
            maps[i] = refine_part(state, i, mask, cfg, reporter, maps)
        return maps

    return strategy


def _icp_part(
    state: SolverState,
    i: int,
    mask: NDArray | None,
    cfg: RefineConfig,
    reporter: Reporter,
    maps: list[NDArray],
) -> NDArray:
    p2p = icp_refine(
        state.evecs_parts[i], state.evecs_full, state.Q[i], cfg.icp_iters, mask, reporter
    )
    maps[i] = p2p
    reporter.emit(
        "zoomout",
        outer=i + 1,
        p2p=[m.copy() for m in maps],
        message=f"ICP part {i + 1}/{len(state.parts)}",
    )
    return p2p


def placement_start(state: SolverState, i: int) -> NDArray | None:
    """Part ``i``'s dense placement map (``SolverState.proposal_placements``), a second start
    of its refinement; ``None`` when the part has no placement or its map is incomplete."""
    placements = getattr(state, "proposal_placements", None) or []
    placement = placements[i] if i < len(placements) else None
    if placement is None:
        return None
    p2p = np.asarray(placement.p2p, dtype=np.int64)
    if p2p.shape != (state.parts[i].n_vertices,) or np.any(p2p < 0):
        return None
    return p2p


def zoomout_part(method: str) -> PartRefiner:
    """Part refiner by partial ZoomOut with point-map recovery ``method`` (``"regularized"``:
    alternating with RPMR, ``"knn"``: nearest neighbours only); a snapshot after every step."""

    def refine_part(
        state: SolverState,
        i: int,
        mask: NDArray | None,
        cfg: RefineConfig,
        reporter: Reporter,
        maps: list[NDArray],
    ) -> NDArray:
        n_parts = len(state.parts)
        # a second start (from the placement) continues the step count of the first, so the
        # timeline keeps one increasing sequence of ZoomOut steps per part
        emitted, start_label = [0], [""]

        def snapshot(info: dict) -> None:
            maps[i] = info["p2p"]
            reporter.emit(
                "zoomout",
                outer=emitted[0],
                inner=i + 1,
                k_part=int(info["k_part"]),
                k_full=int(info["k_full"]),
                p2p=[m.copy() for m in maps],
                message=f"ZoomOut part {i + 1}/{n_parts}{start_label[0]}: step "
                f"{int(info['step']) + 1}/{int(info['n_steps'])} "
                f"({int(info['k_part'])}×{int(info['k_full'])}, "
                f"{info['method']})",
            )
            emitted[0] += 1

        zcfg = dataclasses.replace(cfg.zoomout, method=method)
        refiner = ZoomOut(zcfg)
        pins = getattr(state, "pins", None)
        fixed = pins.of(i) if pins and len(pins.rows[i]) else None
        if fixed is not None:  # a pinned part stays within its pins' reach
            mask = pinned_target(state, i, mask)

        def zoom(init: NDArray) -> NDArray:
            return refiner(
                state.evecs_parts[i],
                state.parts[i].mass,
                state.evecs_full,
                state.full.mass,
                init_p2p=init,
                r=state.r[i],
                k=state.evecs_full.shape[1],
                target_mask=mask,
                callback=snapshot,
                cancel=reporter.cancelled,
                evals_part=state.evals_parts[i],
                fixed=fixed,
            ).p2p

        p2p = zoom(state.p2p[i])
        start = placement_start(state, i) if cfg.placement_start else None
        e_solver = map_energy(state, i, p2p) if start is not None else None
        if e_solver is not None:  # None without descriptors: nothing to rank the maps by
            solver_map = p2p
            start_label[0] = " (from its placement)"
            placed = zoom(start)
            e_placed = map_energy(state, i, placed)
            if e_placed is not None:
                keep = e_placed < e_solver
                log.debug(
                    "part %d: refined from the %s map (energy %.4f; the other %.4f)",
                    i + 1,
                    "placement's" if keep else "solver's",
                    min(e_solver, e_placed),
                    max(e_solver, e_placed),
                )
                p2p = placed if keep else solver_map
                maps[i] = p2p
        # enough pins fix the orientation: no symmetric candidates to try
        if cfg.orientation and (fixed is None or len(fixed[0]) < pins_mod.ORIENTATION_SKIP_PINS):
            oriented = orient_part(state, i, p2p, zcfg, mask, cancel=reporter.cancelled)
            if fixed is not None:
                oriented = keep_pinned_orientation(state, i, p2p, oriented)
            return oriented
        return p2p

    return refine_part


def pinned_target(state: SolverState, i: int, mask: NDArray | None) -> NDArray:
    """Target region of pinned part ``i``: ``mask`` (None = everywhere) within its pins'
    reach (:meth:`spfc_core.pins.PinSet.reach_masks`), with the pins' full vertices."""
    pins = state.pins
    reach = pins.reach_masks(state.full, state.parts)[i]
    if reach is None:  # a piece without a pin: no bound
        reach = np.ones(state.full.n_vertices, dtype=bool)
    out = reach.copy() if mask is None else (mask & reach)
    out[pins.targets[i]] = True
    return out


def keep_pinned_orientation(
    state: SolverState, i: int, refined: NDArray, oriented: NDArray
) -> NDArray:
    """The orientation step's map of pinned part ``i`` unless it moved the pinned vertices'
    images away from their pins (further than the refined map did), with the pins imposed."""
    rows, targets = state.pins.of(i)
    v = state.full.vertices

    def miss(m: NDArray) -> float:
        return float(np.mean(np.linalg.norm(v[m[rows]] - v[targets], axis=1)))

    keep = oriented if miss(oriented) <= miss(refined) + 1e-12 else refined
    keep = np.asarray(keep, dtype=np.int64).copy()
    keep[rows] = targets
    return keep


def keep_solver_maps(state: SolverState, cfg: RefineConfig, reporter: Reporter) -> list[NDArray]:
    """The solver's maps unchanged (copies)."""
    return [p.copy() for p in state.p2p]


#: The refinement strategies by :attr:`RefineConfig.method`.
STRATEGIES: dict[str, Strategy] = {
    "regzoomout": each_part(zoomout_part("regularized")),
    "zoomout": each_part(zoomout_part("knn")),
    "icp": each_part(_icp_part),
    "none": keep_solver_maps,
}


def polish_map(
    state: SolverState, i: int, p2p: NDArray, cfg: RefineConfig, reporter: Reporter | None = None
) -> NDArray:
    """Part ``i``'s earlier refined map polished in place of a whole refinement: ZoomOut at
    its final size only (``(r_i, k)``, nearest neighbours, ``cfg.zoomout.n_extra_final``
    extra iterations that stop at the fixed point), within the same target region as
    :func:`refine` (images outside it are recovered first), the pins fixed. No orientation
    step: the earlier map's orientation was chosen when it was refined. A re-match whose
    data and region did not change (:mod:`spfc_core.rematch`) stays in its map's basin.

    Parameters
    ----------
    state : SolverState
    i : int
    p2p : (n_i,) int64 ndarray
        The earlier refined map of part ``i`` (full vertex indices).
    cfg : RefineConfig

    Returns
    -------
    (n_i,) int64 ndarray
    """
    reporter = reporter or Reporter()
    if cfg.method == "none":
        return state.p2p[i].copy()
    mask = target_region(state, i, cfg.grow_rings) if cfg.non_colliding else None
    pins = getattr(state, "pins", None)
    fixed = pins.of(i) if pins and len(pins.rows[i]) else None
    if fixed is not None:
        mask = pinned_target(state, i, mask)
    k_end = max(1, min(int(round(state.r[i])), state.evecs_parts[i].shape[1]))
    zcfg = dataclasses.replace(cfg.zoomout, k0=k_end, k_end=k_end, method="knn")
    res = ZoomOut(zcfg)(
        state.evecs_parts[i],
        state.parts[i].mass,
        state.evecs_full,
        state.full.mass,
        init_p2p=np.asarray(p2p, dtype=np.int64),
        r=state.r[i],
        k=state.evecs_full.shape[1],
        target_mask=mask,
        cancel=reporter.cancelled,
        evals_part=state.evals_parts[i],
        fixed=fixed,
    )
    maps = [m.copy() for m in state.p2p]
    maps[i] = res.p2p
    reporter.emit(
        "zoomout",
        outer=0,
        inner=i + 1,
        k_part=k_end,
        p2p=maps,
        message=f"ZoomOut part {i + 1}/{len(state.parts)}: polish of the earlier map",
    )
    return pins.impose(maps)[i] if pins else res.p2p


def refine(
    state: SolverState, cfg: RefineConfig, reporter: Reporter | None = None
) -> list[NDArray]:
    """Refine every part's point map with the strategy ``cfg.method`` names.

    Parameters
    ----------
    state : SolverState
    cfg : RefineConfig
    reporter : Reporter, optional
        Receives ``"zoomout"`` snapshots; its cancel flag is polled.

    Returns
    -------
    list of (n_i,) int64 ndarray
        Point maps part → full (vertex indices of the full shape).
    """
    strategy = STRATEGIES.get(cfg.method)
    if strategy is None:
        raise InputError(
            "refine.method",
            f"unknown method {cfg.method!r}; expected one of " + ", ".join(STRATEGIES),
        )
    maps = strategy(state, cfg, reporter or Reporter())
    pins = getattr(state, "pins", None)
    return pins.impose(maps) if pins else maps
