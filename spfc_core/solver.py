"""Algorithm 1 of SPFC: alternate the Q-step (FSPM data term on the Stiefel manifold, MADMM)
and a joint z-step over all parts' indicators (data term, Hamiltonian part regulariser,
Mumford–Shah, partition of unity and area penalties; L-BFGS with analytic gradients).

Indicators live on the full shape: η(z_i) = ½(tanh z_i + 1), row 0 = null segment X'_0.

Schedule (:class:`~spfc_core.config.SolverConfig`)
-------------------------------------------------
1. Initial indicators without ground truth: descriptor-vote region proposals
   (:mod:`spfc_core.proposals`, ``init="proposal"``), binary ±``init_z``. With R_part
   (``gamma1 > 0``, ``proposal_select``) and at least ``proposal_select_min_parts`` parts this
   is a multi-start: every part keeps the proposal whose exact Dirichlet spectrum best
   matches its own (:func:`~spfc_core.proposals.select_regions`).
2. First Q-step (MADMM, full budget) on those indicators.
3. ``max_outer`` times: re-localise (the image of each part's current map, restricted to its
   region grown by ``reloc_rings`` rings, upsampled by a light partial ZoomOut,
   heat-smoothed, then the same competitive area-capped assignment), the joint z-step
   (L-BFGS-B, ``z_maxiter``), and a warm-started Q-step (``q_maxiter_warm``).

Why re-localise: from a binary start the z-step barely moves the labels (the Mumford–Shah
term is a barrier at η = ½ and the data-term gradient is weak), so the labels come from the
images of the maps, as PFM restarts its v-step from the transported indicator
(:mod:`spfc_core.relocalise`). The measurements are in BENCHMARKS.md, sections
"Localisation" and "Why R_part is neutral in the z-step".
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize as so
from numpy.typing import NDArray

from .config import DescriptorConfig, SolverConfig
from .dataterm import (
    EtaDataTerm,
    estimate_rank,
    full_coefficients,
    functional_map_from_q,
    part_coefficients,
)
from .errors import Cancelled, InputError
from .hints import HintSet
from .madmm import solve_q
from .mesh import Shape, normalize_together
from .pins import PinSet
from .progress import Reporter
from .relocalise import masks_to_Z, pinned_pointmap, pinned_proposal_Z, relocalised_Z

log = logging.getLogger(__name__)

#: z is clipped to this range: η(±Z_MAX) = 0.5 ± 0.5·tanh(Z_MAX) stays away from exact 0/1
#: so gradients never vanish completely.
Z_MAX = 4.0


@dataclass
class SolverState:
    """Everything the solver produced (in the problem's normalised units).

    Attributes
    ----------
    full : Shape
        Normalised full shape (area 1).
    parts : list of Shape
        Normalised parts (same factor).
    scale : float
        Length factor applied to all shapes.
    evals_full : (k,) ndarray
    evecs_full : (n, k) ndarray
    evecs_parts : list of (n_i, k) ndarray
    r : list of int
    Q : list of (k, r_i) ndarray
    C : list of (k, k) ndarray
        Functional maps part → full in the original bases.
    p2p : list of (n_i,) int64 ndarray
        Nearest-neighbour point maps in the new bases.
    Z : (m + 1, n) ndarray
    Z_init : (m + 1, n) ndarray
        Indicators of the initialisation (before the first re-localisation).
    z_starts : list of (m + 1, n) float32 ndarray
        Indicators η every z-step started from (after its re-localisation), one per outer
        iteration; with ``energy_history[i]["z_label_changes"]`` (labels {η_i > ½} the z-step
        changed) they show what the z-step itself did.
    etas : (m + 1, n) ndarray
    proposal_scores : (m, n) ndarray or None
        Vote densities of the initial proposals.
    proposal_choice : list of (knn, heat_t)
        The proposal setting every part kept (``SolverConfig.proposal_select``; empty when off).
    descriptors : ((n, d) ndarray, list of (n_i, d) ndarray) or None
        The descriptors G of the full shape and F_i of the parts (orientation and confidence
        checks after the solver read them).
    proposal_placements : list of Placement or None
        Every part's geodesically consistent placement (``SolverConfig.proposal_geodesic``;
        empty when off, ``None`` for a part without a usable placement).
    pins : PinSet or None
        The user's pins in these shapes' indices (:mod:`spfc_core.pins`); None without pins.
    hints : HintSet or None
        The user's region hints in these shapes' indices (:mod:`spfc_core.hints`).
    allowed : list of (n,) bool ndarray or None
        Where each part's region may lie (None or empty: anywhere); a re-match of one part
        (:mod:`spfc_core.rematch`) keeps it off the fixed parts' regions.
    energy_history : list of dict
    timings : dict
    """

    full: Shape
    parts: list[Shape]
    scale: float
    evals_full: NDArray
    evecs_full: NDArray
    evals_parts: list[NDArray]
    evecs_parts: list[NDArray]
    r: list[int]
    Q: list[NDArray] = field(default_factory=list)
    C: list[NDArray] = field(default_factory=list)
    p2p: list[NDArray] = field(default_factory=list)
    Z: NDArray | None = None
    etas: NDArray | None = None
    energy_history: list[dict] = field(default_factory=list)
    timings: dict = field(default_factory=dict)
    Z_init: NDArray | None = None
    z_starts: list[NDArray] = field(default_factory=list)
    proposal_scores: NDArray | None = None
    proposal_choice: list[tuple[int, float]] = field(default_factory=list)
    descriptors: tuple[NDArray, list[NDArray]] | None = None
    proposal_placements: list = field(default_factory=list)
    pins: PinSet | None = None
    hints: HintSet | None = None
    allowed: list[NDArray | None] = field(default_factory=list)


def eta_of(z: NDArray) -> NDArray:
    """η(z) = ½(tanh z + 1)."""
    return 0.5 * (np.tanh(z) + 1.0)


def z_of(eta: NDArray) -> NDArray:
    """Inverse of :func:`eta_of`, clipped to ±Z_MAX."""
    e = np.clip(eta, 0.5 - 0.5 * np.tanh(Z_MAX), 0.5 + 0.5 * np.tanh(Z_MAX))
    return np.clip(np.arctanh(2.0 * e - 1.0), -Z_MAX, Z_MAX)


def compute_descriptors(
    full: Shape,
    parts: list[Shape],
    cfg: DescriptorConfig,
    evals_full: NDArray,
    evecs_full: NDArray,
    eig_parts: list[tuple[NDArray, NDArray]],
) -> tuple[NDArray, list[NDArray]]:
    """Descriptors of the full shape and the parts (same radius / energies for all).

    Returns
    -------
    G : (n, d) ndarray
    F : list of (n_i, d) ndarray
    """
    from . import descriptors as dsc
    from .cloud_normals import part_shot_oriented, unsigned_shot_wanted

    if cfg.kind == "shot":
        radius = dsc.shot_radius(full, cfg.shot_radius)
        unsigned = unsigned_shot_wanted(full, parts, cfg.shot_sign)
        kw = dict(
            radius=radius, n_bins=cfg.shot_bins, variant=cfg.shot_variant, sign_invariant=unsigned
        )
        g = dsc.shot(full, **kw)
        # signed SHOT: a part cloud's normal sign is chosen where its descriptors agree best
        return g, [part_shot_oriented(p, g, **kw) for p in parts]
    if cfg.kind == "wks":
        energies, sigma = dsc.wks_energies(evals_full, cfg.wks_energies)
        g = dsc.wks(evals_full, evecs_full, energies=energies, sigma=sigma)
        f = [dsc.wks(ev, vec, energies=energies, sigma=sigma) for ev, vec in eig_parts]
        return g, f
    raise InputError("descriptors.kind", f"unknown descriptor {cfg.kind!r}; use 'shot' or 'wks'")


class ZStep:
    """The joint z-step objective over Z (m + 1, n), row 0 = null segment.

    Parameters
    ----------
    data_terms : list of EtaDataTerm
        One per part, built for the current Q_i.
    regularizers : PartRegularizerSet or None
        R_part (γ1 = 0 → None).
    segmentation : SegmentationTerms
    gamma1 : float
    reporter : Reporter
    """

    def __init__(self, data_terms, regularizers, segmentation, gamma1: float, reporter: Reporter):
        self.data_terms = data_terms
        self.regularizers = regularizers
        self.segmentation = segmentation
        self.gamma1 = gamma1
        self.reporter = reporter
        self.last_terms: dict[str, float] = {}
        self.n_evals = 0

    def __call__(self, zflat: NDArray) -> tuple[float, NDArray]:
        self.reporter.check()
        m1 = len(self.data_terms) + 1
        Z = zflat.reshape(m1, -1)
        th = np.tanh(Z)
        eta = 0.5 * (th + 1.0)
        deta = 0.5 * (1.0 - th * th)
        grad = np.zeros_like(Z)
        data_total = 0.0
        for i, term in enumerate(self.data_terms, start=1):
            val, g = term(eta[i])
            data_total += val
            grad[i] += g * deta[i]
        rpart = 0.0
        if self.regularizers is not None and self.gamma1 > 0:
            rpart, g_r, _ = self.regularizers.energy_and_grad(Z[1:])
            grad[1:] += self.gamma1 * g_r
        seg, g_s, seg_terms = self.segmentation.energy_and_grad(Z)
        grad += g_s
        total = data_total + self.gamma1 * rpart + seg
        self.last_terms = {"data": data_total, "rpart": rpart, **seg_terms, "z_total": total}
        self.n_evals += 1
        return total, grad.ravel()


def _dirichlet_spectrum(part: Shape, k: int) -> NDArray | None:
    """The part's first ``k`` Dirichlet eigenvalues, or None where they are not defined (no
    boundary, too few interior vertices)."""
    if len(part.boundary_vertices) == 0:
        return None
    try:
        lam = part.dirichlet_eigenpairs(k)[0]
    except InputError:
        return None
    return lam if np.all(np.isfinite(lam)) and np.all(lam > 0) else None


def proposal_Z(
    state: SolverState,
    G: NDArray,
    F: list[NDArray],
    cfg: SolverConfig,
    check: Callable[[], None] | None = None,
) -> NDArray:
    """Initial Z from region proposals: geodesically consistent placements
    (:mod:`spfc_core.placement`, ``proposal_geodesic``) and descriptor votes
    (:mod:`spfc_core.proposals`). With ``proposal_geodesic_fallback`` and the spectral choice
    on, a placed part falls back to its votes where the vote region matches the part's
    Dirichlet spectrum ``proposal_geodesic_spectral_margin`` times better (R_part of the
    binary region).
    ``check`` is called between steps (raises to cancel)."""
    from .proposals import propose_regions, regions_from_scores, select_regions

    G, F, factors = _localisation_descriptors(state, G, F, cfg)
    placed = _geodesic_placements(state, G, F, cfg, check, factors)
    select = (
        cfg.proposal_select and cfg.gamma1 > 0 and len(state.parts) >= cfg.proposal_select_min_parts
    )
    fallback = select and cfg.proposal_geodesic_fallback
    areas = np.array([p.area for p in state.parts])
    if placed is not None and all(p is not None for p in placed) and not fallback:
        scores = np.array(placed)
        masks = regions_from_scores(scores, areas, state.full.mass, joint=cfg.joint)
        scores, masks = _adjacency(state, scores, masks, cfg)
        state.proposal_scores = scores
        return masks_to_Z(masks, cfg.init_z)
    spectra: list[NDArray | None] = []
    if select:
        spectra = [_dirichlet_spectrum(p, cfg.proposal_select_k) for p in state.parts]
        masks, scores, choice = select_regions(
            state.full,
            state.parts,
            G,
            F,
            state.evals_full,
            state.evecs_full,
            spectra,
            cfg.proposal_select_knn,
            cfg.proposal_select_heat_t,
            default=(cfg.proposal_knn, cfg.proposal_heat_t),
            joint=cfg.joint,
            check=check,
        )
        state.proposal_choice = choice
        log.debug("proposal settings kept (knn, heat_t) per part: %s", choice)
    else:
        masks, scores = propose_regions(
            state.full,
            state.parts,
            G,
            F,
            state.evals_full,
            state.evecs_full,
            knn=cfg.proposal_knn,
            heat_t=cfg.proposal_heat_t,
            joint=cfg.joint,
        )
    if placed is not None:  # placed parts: their densities replace the votes
        vote_masks, vote_scores = masks, scores
        scores = np.array([v if p is None else p for p, v in zip(placed, scores, strict=True)])
        masks = regions_from_scores(scores, areas, state.full.mass, joint=cfg.joint)
        if fallback:  # R_part of the binary regions chooses between placement and votes
            from .placement import spectrally_preferred

            keep = spectrally_preferred(
                state.full,
                masks,
                vote_masks,
                spectra,
                placed,
                check,
                margin=cfg.proposal_geodesic_spectral_margin,
            )
            dropped = [i for i, k in enumerate(keep) if placed[i] is not None and not k]
            for i in dropped:
                scores[i] = vote_scores[i]
                state.proposal_placements[i] = None
            if dropped:
                masks = regions_from_scores(scores, areas, state.full.mass, joint=cfg.joint)
    scores, masks = _adjacency(state, scores, masks, cfg)
    state.proposal_scores = scores
    return masks_to_Z(masks, cfg.init_z)


def _adjacency(
    state: SolverState, scores: NDArray, masks: NDArray, cfg: SolverConfig
) -> tuple[NDArray, NDArray]:
    """``proposal_adjacency``: the weakly placed parts' densities pulled next to the
    confidently placed parts' regions (:func:`~spfc_core.proposals.adjacency_prior`)."""
    if cfg.proposal_adjacency <= 0 or not state.proposal_placements or len(state.parts) < 2:
        return scores, masks
    from .proposals import adjacency_prior, regions_from_scores

    conf = [0.0 if p is None else float(p.score) for p in state.proposal_placements]
    areas = np.array([p.area for p in state.parts])
    new, weak = adjacency_prior(
        state.full,
        state.parts,
        scores,
        conf,
        cfg.proposal_adjacency_min_score,
        cfg.proposal_adjacency,
        mask_of=lambda s: regions_from_scores(s, areas, state.full.mass, joint=cfg.joint),
    )
    if not weak:
        return scores, masks
    log.debug("adjacency prior on parts %s (placement scores %s)", weak, conf)
    return new, regions_from_scores(new, areas, state.full.mass, joint=cfg.joint)


def _localisation_descriptors(
    state: SolverState, G: NDArray, F: list[NDArray], cfg: SolverConfig
) -> tuple[NDArray | list[NDArray], list[NDArray], list[float]]:
    """The votes' and placements' descriptors: ``G``, ``F`` unchanged (factors 1), or with
    ``proposal_radius`` other than ``"fixed"`` SHOT at per-part radii
    (:func:`~spfc_core.proposals.part_radius_factors`)."""
    m = len(state.parts)
    if cfg.proposal_radius == "fixed" or cfg.descriptors.kind != "shot":
        return G, F, [1.0] * m
    from .descriptors import shot_radius
    from .proposals import localisation_descriptors, part_radius_factors

    factors = part_radius_factors(
        state.full,
        state.parts,
        cfg.proposal_radius,
        cfg.proposal_radius_ref,
        cfg.proposal_radius_floor,
        shot_radius(state.full, cfg.descriptors.shot_radius),
    )
    log.debug("localisation SHOT radius factors per part: %s", factors)
    if all(f == 1.0 for f in factors):
        return G, F, factors
    gs, fs = localisation_descriptors(state.full, state.parts, G, F, cfg.descriptors, factors)
    return gs, fs, factors


def _geodesic_placements(
    state: SolverState,
    G: NDArray | list[NDArray],
    F: list[NDArray],
    cfg: SolverConfig,
    check: Callable[[], None] | None,
    factors: list[float] | None = None,
) -> list[NDArray | None] | None:
    """Map-image density of every part's geodesically consistent placement
    (:mod:`spfc_core.placement`), ``None`` for a part without a placement scoring at least
    ``proposal_geodesic_min_score``; ``None`` altogether when the placement is off."""
    if not cfg.proposal_geodesic or len(state.parts) < cfg.proposal_geodesic_min_parts:
        return None
    from .placement import ensemble_placements, placement_densities

    counts = tuple(cfg.proposal_geodesic_ensemble) or (cfg.proposal_geodesic_anchors,)
    runs = []
    for count in counts:
        runs.append(
            placement_densities(
                state.full,
                state.parts,
                G,
                F,
                state.evals_full,
                state.evecs_full,
                heat_t=cfg.proposal_heat_t,
                check=check,
                n_anchors=int(count),
                n_candidates=cfg.proposal_geodesic_candidates,
                knn=cfg.proposal_knn,
                margins=[
                    f * cfg.descriptors.shot_radius * float(np.sqrt(state.full.area))
                    for f in (factors or [1.0] * len(state.parts))
                ],
                rel_tol=cfg.proposal_geodesic_tolerance,
            )
        )
    combined = ensemble_placements(
        runs, cfg.proposal_geodesic_min_score, cfg.proposal_geodesic_agree
    )
    out: list[NDArray | None] = [None if c is None else c[1] for c in combined]
    state.proposal_placements = [None if c is None else c[0] for c in combined]
    log.debug(
        "geodesic placement scores (anchors %s): %s",
        counts,
        [[h[0][0].score if h else None for h in r] for r in runs],
    )
    return out


def _initial_Z(state: SolverState, A: list[NDArray], init: str) -> NDArray:
    """Initial indicators (see :class:`~spfc_core.config.SolverConfig.init`)."""
    n = state.full.n_vertices
    m = len(state.parts)
    etas = np.ones((m + 1, n))
    if init == "transport":
        for i, part in enumerate(state.parts):
            # The part's constant function carried to Y through the new basis Φ_Y Q_i.
            ones_coef = state.evecs_parts[i].T @ part.mass
            u = state.evecs_full @ (state.Q[i] @ ones_coef[: state.r[i]])
            etas[i + 1] = np.clip(u, 0.02, 0.98)
    elif init != "ones":
        raise InputError("solver.init", f"unknown init {init!r}; use 'transport' or 'ones'")
    etas[0] = np.clip(1.0 - etas[1:].sum(axis=0), 0.02, 0.98)
    return z_of(etas)


def q_step(state: SolverState, A, G, cfg: SolverConfig, reporter: Reporter, outer: int) -> float:
    """``G``: the full shape's descriptors, or one array per part (with the pins' landmarks)."""
    total = 0.0
    for i in range(len(state.parts)):
        Gi = G[i] if isinstance(G, list) else G
        B = full_coefficients(state.evecs_full, state.full.mass, Gi, state.etas[i + 1])

        def cb(info: dict, i: int = i) -> None:
            kind = "MADMM" if info.get("stage") == "q_outer" else "CG"
            reporter.emit(
                "q-step",
                outer=outer,
                inner=int(info.get("iteration", 0)),
                energies={f"q{i + 1}": float(info.get("energy", np.nan))},
                message=f"Q-step part {i + 1}/{len(state.parts)} ({kind})",
            )

        sol = solve_q(
            A[i],
            B,
            state.evals_full,
            state.r[i],
            cfg.data,
            Q0=state.Q[i],
            callback=cb,
            cancel=reporter.cancelled,
        )
        state.Q[i] = sol.Q
        total += sol.energy
    return total


def z_step(
    state: SolverState,
    A,
    G,
    cfg: SolverConfig,
    regularizers,
    segmentation,
    reporter: Reporter,
    outer: int,
) -> dict:
    """The joint z-step (L-BFGS-B, ``cfg.z_maxiter`` iterations) from ``state.Z``, in place;
    a part's row is held at ``-Z_MAX`` outside its ``state.allowed`` mask. Returns its terms
    at the accepted point, with ``z_iterations``, ``z_evaluations`` and ``z_label_changes``."""
    data_terms = [
        EtaDataTerm(
            state.Q[i],
            A[i],
            state.evecs_full,
            state.full.mass,
            G[i] if isinstance(G, list) else G,
            state.r[i],
            cfg.data.alpha,
        )
        for i in range(len(state.parts))
    ]
    if regularizers is not None:
        shifts = regularizers.calibrate(state.Z[1:])
        if shifts is not None:
            log.debug("R_part calibration shifts (relative): %s", shifts)
    objective = ZStep(data_terms, regularizers, segmentation, cfg.gamma1, reporter)
    it = [0]

    def cb(xk: NDArray) -> None:
        it[0] += 1
        eta = eta_of(xk.reshape(state.Z.shape)).astype(np.float32)
        reporter.emit(
            "z-step",
            outer=outer,
            inner=it[0],
            energies=dict(objective.last_terms),
            eta=eta,
            message=f"z-step {it[0]}",
        )

    lower = np.full(state.Z.shape, -Z_MAX)
    upper = np.full(state.Z.shape, Z_MAX)
    for i, mask in enumerate(state.allowed):
        if mask is not None:  # a part outside its bounds is held at η ≈ 0
            upper[i + 1, ~mask] = -Z_MAX
    bounds = so.Bounds(lower.ravel(), upper.ravel())
    res = so.minimize(
        objective,
        state.Z.ravel(),
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        callback=cb,
        options={"maxiter": cfg.z_maxiter, "maxcor": 10},
    )
    state.z_starts.append(state.etas.astype(np.float32))
    labels_before = state.etas[1:] > 0.5
    state.Z = res.x.reshape(state.Z.shape)
    state.etas = eta_of(state.Z)
    objective(res.x)  # refresh last_terms at the accepted point
    out = dict(objective.last_terms)
    out.update(
        z_iterations=float(res.nit),
        z_evaluations=float(objective.n_evals),
        z_label_changes=float(np.count_nonzero(labels_before != (state.etas[1:] > 0.5))),
    )
    log.debug(
        "z-step %d: %d iterations, %d evaluations, %s",
        outer,
        res.nit,
        objective.n_evals,
        res.message,
    )
    return out


def warm_q_config(cfg: SolverConfig) -> SolverConfig:
    """``cfg`` with the warm-started Q-step's budget (``q_maxiter_warm`` MADMM iterations;
    ``cfg`` itself when that is 0)."""
    if cfg.q_maxiter_warm <= 0:
        return cfg
    import dataclasses

    data = dataclasses.replace(
        cfg.data,
        max_outer=cfg.q_maxiter_warm,
        min_outer=min(cfg.data.min_outer, cfg.q_maxiter_warm),
    )
    return dataclasses.replace(cfg, data=data)


def outer_iteration(
    state: SolverState,
    A: list[NDArray],
    G,
    cfg: SolverConfig,
    q_cfg: SolverConfig,
    regularizers,
    segmentation,
    reporter: Reporter,
    outer: int,
    n_outer: int,
    relocalise: bool = True,
) -> dict:
    """One outer iteration of Algorithm 1, in place: the re-localisation (``cfg.relocalise``
    and ``relocalise``), the z-step (``cfg.z_maxiter``), the Q-step (``q_cfg``; none in the
    last iteration without ``cfg.final_q_step``), the energies appended to
    ``state.energy_history``, the timings and a ``"solver"`` snapshot.

    Parameters
    ----------
    A : list of (r_i, d) ndarray
        The parts' descriptor coefficients.
    G : (n, d) ndarray or list of (n, d) ndarray
        The full shape's descriptors (one array per part with the pins' landmarks).
    outer, n_outer : int
        This iteration (1-based) and the number planned (for the snapshot's message).

    Returns
    -------
    dict
        The z-step's terms with ``"q"`` (the Q-step's energy, NaN when skipped) and
        ``"total"``.
    """
    tz = time.perf_counter()
    if cfg.relocalise and relocalise:
        state.Z = relocalised_Z(state, cfg, cancel=reporter.cancelled)
        state.etas = eta_of(state.Z)
    terms = z_step(state, A, G, cfg, regularizers, segmentation, reporter, outer)
    tq = time.perf_counter()
    state.timings["z_step"] = state.timings.get("z_step", 0.0) + (tq - tz)
    if outer == n_outer and not cfg.final_q_step:
        q_energy = float("nan")
    else:
        q_energy = q_step(state, A, G, q_cfg, reporter, outer)
    state.timings["q_step"] = state.timings.get("q_step", 0.0) + (time.perf_counter() - tq)
    terms["q"] = q_energy
    terms["total"] = (
        terms["z_total"] - terms["data"] + (q_energy if np.isfinite(q_energy) else terms["data"])
    )
    state.energy_history.append(terms)
    reporter.emit(
        "solver",
        outer=outer,
        eta=state.etas.astype(np.float32),
        energies=dict(terms),
        message=f"outer iteration {outer}/{n_outer}",
    )
    return terms


def solve(
    full: Shape,
    parts: list[Shape],
    cfg: SolverConfig | None = None,
    reporter: Reporter | None = None,
    pins: PinSet | None = None,
    hints: HintSet | None = None,
) -> SolverState:
    """Run Algorithm 1.

    Parameters
    ----------
    full : Shape
    parts : list of Shape
        In the same units as ``full``; normalised together inside.
    cfg : SolverConfig, optional
    reporter : Reporter, optional
        Progress callback and cancel flag.
    pins : PinSet, optional
        The user's pins in these shapes' vertex indices: landmark descriptors, the pinned
        parts' initial regions and reach, and fixed points of every map (:mod:`spfc_core.pins`).
    hints : HintSet, optional
        The user's region hints in the full shape's vertex indices: initial regions, the
        re-localisations and a soft constraint of the z-step (:mod:`spfc_core.hints`).

    Returns
    -------
    SolverState
    """
    from .hamiltonian import PartRegularizerSet
    from .segmentation import SegmentationTerms

    cfg = cfg or SolverConfig()
    reporter = reporter or Reporter()
    t0 = time.perf_counter()
    reporter.emit("setup", message="eigen-decompositions")
    full_n, parts_n, scale = normalize_together(full, parts)
    k = cfg.k
    if cfg.gamma1 > 0 and cfg.hamiltonian.mode == "reduced":
        # one eigen-solve serves both: the reduced Hamiltonian basis and the first k pairs
        full_n.eigenpairs(max(k, cfg.hamiltonian.basis_size))
    evals_full, evecs_full = full_n.eigenpairs(k)
    eig_parts = []
    for p in parts_n:
        reporter.check()
        eig_parts.append(p.eigenpairs(k))
    state = SolverState(
        full_n,
        parts_n,
        scale,
        evals_full,
        evecs_full,
        [e for e, _ in eig_parts],
        [v for _, v in eig_parts],
        [estimate_rank(e, evals_full) for e, _ in eig_parts],
    )
    reporter.emit("setup", message="descriptors")
    G, F = compute_descriptors(full_n, parts_n, cfg.descriptors, evals_full, evecs_full, eig_parts)
    state.descriptors = (G, F)
    if pins:
        state.pins = pins
        reporter.emit("setup", message="pins")
        G_data, F_data = pins.landmark_descriptors(full_n, parts_n, G, F)
    else:
        G_data, F_data = G, F
    A = [part_coefficients(state.evecs_parts[i], p.mass, F_data[i]) for i, p in enumerate(parts_n)]
    reporter.emit("setup", message="part regulariser")
    regularizers = PartRegularizerSet(full_n, parts_n, cfg.hamiltonian) if cfg.gamma1 > 0 else None
    seg_cfg = cfg.segmentation
    if not cfg.joint:
        import dataclasses

        seg_cfg = dataclasses.replace(seg_cfg, partition_weight=0.0)
    segmentation = SegmentationTerms(full_n, np.array([p.area for p in parts_n]), seg_cfg)
    if hints:
        from .hints import HintPenalty

        state.hints = hints
        segmentation = HintPenalty(hints, full_n, cfg.hint_weight, segmentation)
    state.timings["setup"] = time.perf_counter() - t0

    # Algorithm 1. Initial indicators without ground truth (cfg.init):
    #   "proposal"  descriptor-vote regions (competitive, null label), then the first Q-step
    #               on those indicators;
    #   "transport" η = 1, first Q-step, then the part's indicator transported by Φ_Y Q_i;
    #   "ones"      η = 1, first Q-step, z-step from η = 1.
    n = full_n.n_vertices
    state.Q = [np.eye(k, r) for r in state.r]
    t1 = time.perf_counter()
    if cfg.init == "proposal":
        reporter.emit("setup", message="region proposals")
        state.Z = proposal_Z(state, G, F, cfg, check=reporter.check)
        if pins:
            state.Z = pinned_proposal_Z(state, cfg)
        if hints:
            from .hints import hinted_proposal_Z

            state.Z = hinted_proposal_Z(state, G, F, cfg, check=reporter.check)
        state.etas = eta_of(state.Z)
        state.timings["proposal"] = time.perf_counter() - t1
        q_energy = q_step(state, A, G_data, cfg, reporter, outer=0)
    else:
        state.etas = np.ones((len(parts_n) + 1, n))
        state.Z = z_of(state.etas)
        q_energy = q_step(state, A, G_data, cfg, reporter, outer=0)
        state.Z = _initial_Z(state, A, cfg.init)
        state.etas = eta_of(state.Z)
    state.timings["q_step"] = state.timings.get("q_step", 0.0) + (time.perf_counter() - t1)
    state.Z_init = state.Z.copy()
    reporter.emit(
        "solver",
        outer=0,
        eta=state.etas.astype(np.float32),
        energies={"q": q_energy},
        message="initialised",
    )
    prev = np.inf
    q_cfg = warm_q_config(cfg)
    for outer in range(1, cfg.max_outer + 1):
        terms = outer_iteration(
            state, A, G_data, cfg, q_cfg, regularizers, segmentation, reporter, outer, cfg.max_outer
        )
        total = terms["total"]
        if np.isfinite(prev) and prev - total < cfg.tol * max(abs(prev), 1e-12):
            break
        prev = total
    state.timings["solver_loop"] = time.perf_counter() - t1

    state.p2p, state.C = final_maps(state)
    return state


def final_maps(state: SolverState) -> tuple[list[NDArray], list[NDArray]]:
    """The solver's point maps (nearest neighbour in the new bases, into each part's region
    grown by 3 rings, the pins imposed) and functional maps ``C_i`` from its ``Q_i``.

    Returns
    -------
    p2p : list of (n_i,) int64 ndarray
    C : list of (k, k) ndarray
    """
    pins, hints = state.pins, state.hints
    maps, fmaps = [], []
    for i in range(len(state.parts)):
        region = state.full.grow(state.etas[i + 1] > 0.5, 3)
        if pins:
            region[pins.targets[i]] = True
        if hints:
            region = hints.target(i, region, state.full, state.parts)
        if region.sum() < 3:
            region = None
        maps.append(pinned_pointmap(state, i, region))
        fmaps.append(functional_map_from_q(state.Q[i]))
    return maps, fmaps


__all__ = [
    "Cancelled",
    "SolverState",
    "ZStep",
    "eta_of",
    "final_maps",
    "outer_iteration",
    "q_step",
    "solve",
    "warm_q_config",
    "z_of",
    "z_step",
]
