"""Point-map refinement after the solver: Regularized ZoomOut, ZoomOut, ICP or none."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
from numpy.typing import NDArray

from .config import RefineConfig
from .errors import InputError
from .knn import nearest_neighbors
from .orientation import orient_part
from .progress import Reporter
from .solver import SolverState
from .zoomout import zoomout

log = logging.getLogger(__name__)


def target_region(state: SolverState, i: int, rings: int) -> NDArray | None:
    """Part i's localised region {η_i > 0.5} grown by ``rings`` rings (None when empty)."""
    mask = state.full.grow(state.etas[i + 1] > 0.5, rings)
    return mask if mask.sum() >= 3 else None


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


def refine(
    state: SolverState, cfg: RefineConfig, reporter: Reporter | None = None
) -> list[NDArray]:
    """Refine every part's point map.

    Parameters
    ----------
    state : SolverState
    cfg : RefineConfig
    reporter : Reporter, optional

    Returns
    -------
    list of (n_i,) int64 ndarray
        Point maps part → full (vertex indices of the full shape).
    """
    reporter = reporter or Reporter()
    maps = [p.copy() for p in state.p2p]
    if cfg.method == "none":
        return maps
    if cfg.method not in ("regzoomout", "zoomout", "icp"):
        raise InputError(
            "refine.method", f"unknown method {cfg.method!r}; use regzoomout, zoomout, icp or none"
        )
    k = state.evecs_full.shape[1]
    zcfg = dataclasses.replace(
        cfg.zoomout, method="regularized" if cfg.method == "regzoomout" else "knn"
    )
    for i, part in enumerate(state.parts):
        mask = target_region(state, i, cfg.grow_rings) if cfg.non_colliding else None
        if cfg.method == "icp":
            maps[i] = icp_refine(
                state.evecs_parts[i], state.evecs_full, state.Q[i], cfg.icp_iters, mask, reporter
            )
            reporter.emit(
                "zoomout",
                outer=i + 1,
                p2p=[m.copy() for m in maps],
                message=f"ICP part {i + 1}/{len(state.parts)}",
            )
            continue

        def cb(info: dict, i: int = i) -> None:
            maps[i] = info["p2p"]
            reporter.emit(
                "zoomout",
                outer=int(info["step"]),
                inner=i + 1,
                k_part=int(info["k_part"]),
                k_full=int(info["k_full"]),
                p2p=[m.copy() for m in maps],
                message=f"ZoomOut part {i + 1}/{len(state.parts)}: step "
                f"{int(info['step']) + 1}/{int(info['n_steps'])} "
                f"({int(info['k_part'])}×{int(info['k_full'])}, "
                f"{info['method']})",
            )

        res = zoomout(
            state.evecs_parts[i],
            part.mass,
            state.evecs_full,
            state.full.mass,
            init_p2p=state.p2p[i],
            r=state.r[i],
            k=k,
            config=zcfg,
            target_mask=mask,
            callback=cb,
            cancel=reporter.cancelled,
            evals_part=state.evals_parts[i],
        )
        maps[i] = res.p2p
        if cfg.orientation:
            maps[i] = orient_part(state, i, res.p2p, zcfg, mask, cancel=reporter.cancelled)
    return maps
