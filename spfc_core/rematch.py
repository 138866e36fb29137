"""Re-match one part of a finished match, the other parts fixed as context.

When one part came out wrong (or the user pinned it, brushed a hint, replaced its mesh or
changed the config), :func:`rematch_part` re-solves that part alone and keeps every other
part's result as it was. The fixed parts' regions stay occupied: the changed part's region is
chosen among the full-shape vertices that no fixed part claims (``{η_j > ½}`` for every
``j ≠ i``, and the other parts' "here" hints; the changed part's own pinned and hinted full
vertices are always allowed). The stages are the pipeline's, on a one-part
:class:`~spfc_core.solver.SolverState` whose ``allowed`` mask bounds the relocalisation, the
region assignment and the z-step. Three cases:

*steady* (the part's mesh, pins, hints and the config are those of its result, and the
fixed parts claim at most :data:`STEADY_MAX_LOST` of its region): the solver continues from
the previous indicators ``z_i = z(η_i)`` (soft, no re-localisation) with one z-step of
:data:`WARM_Z_MAXITER` iterations and a warm Q-step; when the region keeps an IoU of
:data:`STEADY_REFINE_IOU` the previous point map is polished
(:func:`~spfc_core.refine.polish_map`: ZoomOut at its final size) instead of a whole
refinement. A re-match with nothing changed is so (nearly) a fixed point;

*warm* (pins, hints or the config changed): the part's current region ``{η_i > ½}`` within
the allowed vertices (with pins, the pinned proposal,
:func:`~spfc_core.relocalise.pinned_proposal_Z`), a Q-step from the current ``Q_i``
(``q_maxiter_warm`` iterations), :data:`WARM_OUTER` outer iterations (re-localisation, a
:data:`WARM_Z_MAXITER` z-step, Q-step), the configured refinement; with the part's pins
unchanged the polished previous map is a second start, the one with the lower
orientation-step energy kept;

*reset* (its mesh changed, or less than :data:`WARM_MIN_AREA` of its area is left of its
current region): its descriptor-vote proposal, a Q-step from the identity (the full budget),
``solver.max_outer`` outer iterations, the configured refinement.

Then the part's confidence. What is warm-started: the region indicator ``z_i`` and the basis
change ``Q_i`` (hence the functional map ``C_i``) of the previous result, and, from a
:class:`WarmStart` that :func:`spfc_core.pipeline.match` keeps (``keep_warm_start=True``),
the normalised shapes with their eigenpairs and the descriptors, so nothing is decomposed
again. What is reset when the part's mesh changed: its eigenpairs, descriptors, ``Q_i``
(identity) and region (proposal). A changed ``solver.k`` or descriptor config recomputes
what depends on it.

The other parts' :class:`~spfc_core.pipeline.PartResult` objects are kept as they are (the
same objects); the progress snapshots carry the whole problem's ``η`` and maps (the fixed
parts' rows unchanged), so a timeline can show them next to the earlier run.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from .config import DescriptorConfig, MatchConfig
from .errors import InputError
from .hints import Hint, HintSet, check_hints
from .mesh import Shape
from .pins import Pin, PinSet, check_pins
from .progress import CancelLike, Reporter, Snapshot

log = logging.getLogger(__name__)

#: Outer iterations of a warm re-match (a reset one runs ``solver.max_outer``): the warm
#: region and Q already are a converged solver state, one more relocalisation, z-step and
#: Q-step take in the change (pins, hints, config).
WARM_OUTER = 1
#: z-step iterations of a warm re-match (a reset one runs ``solver.z_maxiter``, an upper
#: bound of this too): from a warm region the z-step of the demo's re-matches changed no
#: label in 20 iterations, it only smooths the indicator the Q-step weights by.
WARM_Z_MAXITER = 5
#: A steady re-match whose region keeps at least this IoU (by area) with the previous one
#: polishes the previous point map (:func:`spfc_core.refine.polish_map`) instead of the
#: full refinement from the solver's map.
STEADY_REFINE_IOU = 0.9
#: A re-match is steady only while the fixed parts claim at most this share of the area of
#: the part's previous region.
STEADY_MAX_LOST = 0.05
#: A part whose current region keeps less than this share of its area off the fixed parts'
#: regions is reset (region proposal, Q from the identity) rather than warm-started.
WARM_MIN_AREA = 0.5


@dataclass
class WarmStart:
    """The solver's precomputations a re-match reuses (normalised units).

    Attributes
    ----------
    full : Shape
        The normalised full shape, with its cached eigenpairs.
    parts : list of Shape
        The normalised parts, with their cached eigenpairs.
    scale : float
        The length factor of the normalisation.
    descriptors : ((n, d) ndarray, list of (n_i, d) ndarray)
        The descriptors G of the full shape and F_i of the parts (without pin landmarks).
    descriptor_config : DescriptorConfig
        The config they were computed with.
    """

    full: Shape
    parts: list[Shape]
    scale: float
    descriptors: tuple[NDArray, list[NDArray]]
    descriptor_config: DescriptorConfig

    @classmethod
    def from_state(cls, state, descriptor_config: DescriptorConfig) -> WarmStart | None:
        """From a :class:`~spfc_core.solver.SolverState` (None without descriptors)."""
        if state.descriptors is None:
            return None
        g, f = state.descriptors
        return cls(
            state.full, list(state.parts), float(state.scale), (g, list(f)), descriptor_config
        )

    def fits_full(self, full: Shape) -> bool:
        """True when ``full`` is the shape this was computed for."""
        return _same_scaled(self.full, full, self.scale)

    def fits_part(self, i: int, part: Shape) -> bool:
        """True when ``part`` is the ``i``-th part this was computed for."""
        return i < len(self.parts) and _same_scaled(self.parts[i], part, self.scale)


def _same_scaled(normalised: Shape, shape: Shape, scale: float) -> bool:
    return (
        normalised.n_vertices == shape.n_vertices
        and np.array_equal(normalised.faces, shape.faces)
        and np.array_equal(normalised.vertices, shape.vertices * scale)
    )


def available_region(result, index: int) -> NDArray[np.bool_]:
    """Full vertices no fixed part claims: not in ``{η_j > ½}`` for any ``j ≠ index``.

    Parameters
    ----------
    result : MatchResult
    index : int
        The changed part (0-based).

    Returns
    -------
    (n_full,) bool ndarray
    """
    taken = np.zeros(result.eta_null.shape[0], dtype=bool)
    for j, pr in enumerate(result.parts):
        if j != index:
            taken |= np.asarray(pr.eta) > 0.5
    return ~taken


def check_rematch(full: Shape, parts: Sequence[Shape], result, index: int, config) -> None:
    """Raise :class:`InputError` unless part ``index`` of ``result`` can be re-matched on
    this problem with ``config`` (before any work; :func:`rematch_part` calls it)."""
    from .resolution import working_sizes

    if not 0 <= index < len(parts):
        raise InputError(
            "part", f"no part {index}: there are {len(parts)} parts (0 to {len(parts) - 1})"
        )
    if len(result.parts) != len(parts) or result.eta_null.shape[0] != full.n_vertices:
        raise InputError(
            "result",
            f"the result has {len(result.parts)} parts on a full shape of "
            f"{result.eta_null.shape[0]} vertices, the problem {len(parts)} parts on "
            f"{full.n_vertices}: re-match a part of the problem the result belongs to",
        )
    for j, (pr, part) in enumerate(zip(result.parts, parts, strict=True)):
        if j != index and len(pr.p2p) != part.n_vertices:
            raise InputError(
                part.source,
                f"part {part.name!r} has {part.n_vertices} vertices, its result "
                f"{len(pr.p2p)}: only the re-matched part may change; run Match for all",
            )
    if any(s is not None for s in working_sizes(full, list(parts), config.working_vertices)):
        raise InputError(
            full.source,
            "this problem is matched on decimated working meshes (working_vertices = "
            f"{config.working_vertices}); re-matching one part works at input resolution "
            "only: run Match for all parts, or set working_vertices = 0",
        )


def _one_part_state(full, parts, result, index, cfg, warm, pins, allowed):
    """The normalised one-part SolverState of part ``index`` and whether it is reset."""
    from .dataterm import estimate_rank
    from .mesh import normalize_together
    from .solver import SolverState, compute_descriptors

    part = parts[index]
    if warm is not None and warm.fits_full(full):
        full_n, scale = warm.full, warm.scale
    else:
        full_n, _, scale = normalize_together(full, [])
    full_warm = warm is not None and warm.fits_full(full)
    part_warm = full_warm and warm.fits_part(index, part)
    # a replaced mesh: its region and Q are reset (with a warm start, any change of the mesh)
    reset = len(result.parts[index].p2p) != part.n_vertices or (full_warm and not part_warm)
    part_n = warm.parts[index] if part_warm else part.scaled(scale)
    if cfg.gamma1 > 0 and cfg.hamiltonian.mode == "reduced":
        full_n.eigenpairs(max(cfg.k, cfg.hamiltonian.basis_size))
    evals_full, evecs_full = full_n.eigenpairs(cfg.k)
    evals_p, evecs_p = part_n.eigenpairs(cfg.k)
    state = SolverState(
        full_n,
        [part_n],
        scale,
        evals_full,
        evecs_full,
        [evals_p],
        [evecs_p],
        [estimate_rank(evals_p, evals_full)],
    )
    same_descriptors = warm is not None and warm.descriptor_config == cfg.descriptors
    if part_warm and same_descriptors:
        g, f = warm.descriptors
        state.descriptors = (g, [f[index]])
    else:
        g, f = compute_descriptors(
            full_n, [part_n], cfg.descriptors, evals_full, evecs_full, [(evals_p, evecs_p)]
        )
        state.descriptors = (g, f)
    if pins:
        state.pins = PinSet([pins.rows[index]], [pins.targets[index]])
    q = np.asarray(result.parts[index].Q)
    shape = (cfg.k, state.r[0])
    if not reset:  # a region mostly on the fixed parts' is no start either
        region = (np.asarray(result.parts[index].eta) > 0.5) & allowed
        reset = float(full_n.mass[region].sum()) < WARM_MIN_AREA * part_n.area
    reset = reset or q.shape != shape
    state.Q = [np.eye(*shape) if reset else q.copy()]
    return state, reset


def _expander(result, index: int, allowed: NDArray, callback) -> Callable[[Snapshot], None]:
    """A callback that turns the one-part state's snapshots into the whole problem's."""
    etas = result.etas.astype(np.float32)
    maps = [np.asarray(p.p2p) for p in result.parts]
    name = result.parts[index].name

    def expand(snap: Snapshot) -> None:
        eta = p2p = None
        if snap.eta is not None:
            eta = etas.copy()
            eta[index + 1] = snap.eta[1]
            eta[0] = np.where(allowed, snap.eta[0], etas[0])
        if snap.p2p is not None:
            p2p = [m.copy() for m in maps]
            p2p[index] = snap.p2p[0]
        inner = index + 1 if snap.stage == "zoomout" else snap.inner
        energies = {
            (f"q{index + 1}" if k == "q1" else k): v for k, v in (snap.energies or {}).items()
        }
        message = snap.message.replace("part 1/1", f"part {index + 1}/{len(maps)}")
        callback(
            dataclasses.replace(
                snap,
                eta=eta,
                p2p=p2p,
                inner=inner,
                energies=energies,
                message=f"re-match {name}: {message}",
            )
        )

    return expand


def _steady_Z(result, index: int, allowed: NDArray) -> NDArray:
    """The one-part Z (2, n) of the previous result: row 1 ``z(η_i)`` on the allowed vertices
    (``-Z_MAX`` elsewhere), row 0 ``z(η_0)`` there and ``z(1 − η_i)`` = ``Z_MAX`` on the fixed
    parts' regions (in the one-part problem nothing else covers them)."""
    from .solver import z_of

    eta = np.where(allowed, np.asarray(result.parts[index].eta, dtype=np.float64), 0.0)
    eta0 = np.where(allowed, np.asarray(result.eta_null, dtype=np.float64), 1.0 - eta)
    return z_of(np.vstack([eta0, eta]))


def _region_iou(a: NDArray, b: NDArray, mass: NDArray) -> float:
    """Area-weighted IoU of two vertex masks (1 when both are empty)."""
    union = float(mass[a | b].sum())
    return float(mass[a & b].sum()) / union if union > 0 else 1.0


def _lower_energy(state, refined: NDArray, polished: NDArray) -> NDArray:
    """Of the refined map and the polished previous map of the one-part state, the one with
    the lower orientation-step energy (:func:`spfc_core.orientation.map_energy`: descriptor
    residual + orientation), as the refinement ranks its placement start: the refinement
    from a moved solver map can land in a near-symmetric part's mirrored basin."""
    from .orientation import map_energy

    e_refined, e_polished = map_energy(state, 0, refined), map_energy(state, 0, polished)
    if e_refined is None or e_polished is None:
        return refined
    log.debug("re-match: refined map energy %.4f, previous map %.4f", e_refined, e_polished)
    return polished if e_polished < e_refined else refined


def _part_hints(hints: Sequence[Hint], index: int) -> set[Hint]:
    """The hints that bear on part ``index``: its "here" hints and every "no part" hint."""
    return {h for h in hints if h.part is None or h.part == index}


def rematch_part(
    full: Shape,
    parts: Sequence[Shape],
    result,
    index: int,
    config: MatchConfig | None = None,
    pins: Sequence[Pin] | None = None,
    callback: Callable[[Snapshot], None] | None = None,
    cancel: CancelLike = None,
    warm: WarmStart | None = None,
    hints: Sequence[Hint] | None = None,
):
    """Re-solve part ``index`` alone, warm-started from ``result``; the other parts fixed.

    Parameters
    ----------
    full : Shape
    parts : sequence of Shape
        The problem; only ``parts[index]`` may differ from the one ``result`` was computed
        for (a replaced mesh: its warm start is reset).
    result : MatchResult
        The current result of the whole problem.
    index : int
        The part to re-match (0-based).
    config : MatchConfig, optional
        ``result.config`` by default.
    pins : sequence of Pin, optional
        Every current pin (file vertex order; checked against the whole problem); those of
        part ``index`` are honoured, the others' pins stay as their results used them.
    callback : callable, optional
        Receives :class:`Snapshot` objects of the whole problem (``η`` (m + 1, n_full) and
        every part's map, the fixed parts' unchanged); the last has stage ``"done"``.
    cancel : threading.Event or callable, optional
        Raises :class:`~spfc_core.errors.Cancelled` when set.
    warm : WarmStart, optional
        The previous run's precomputations (``result.warm_start`` by default); without one the
        eigenpairs and descriptors are computed again.
    hints : sequence of Hint (or (part, full_vertex, kind)), optional
        Every current region hint (file vertex order; checked against the whole problem, as
        :func:`spfc_core.pipeline.match` does): part ``index``'s "here" hints and the "no
        part" hints bind the re-matched part (its "here" vertices are allowed even on a fixed
        part's region, as its pinned vertices are); the other parts' "here" vertices stay off
        its region.

    Returns
    -------
    MatchResult
        The other parts' ``PartResult`` objects unchanged, part ``index`` re-solved; ``η_0``
        changes only on the allowed vertices; ``timings`` and ``energies`` of the re-match;
        ``hints``: the other parts' hints as their results used them, the current ones of
        part ``index`` and the "no part" hints.

    Raises
    ------
    InputError
        A part index out of range, a result of another problem, a problem matched on
        decimated working meshes; :class:`~spfc_core.hints.HintError` for bad hints.
    """
    from .confidence import part_confidences
    from .pipeline import check_problem
    from .refine import polish_map, refine
    from .solver import final_maps

    config = config or result.config
    config.check()
    parts = list(parts)
    check_problem(full, parts, config)
    check_rematch(full, parts, result, index, config)
    pins = check_pins(pins, full, parts)
    pin_set = PinSet.from_pins(pins, full, parts) if pins else None
    hints = check_hints(hints, full, parts, pins=pins)
    hint_set = HintSet.from_hints(hints, full, len(parts)) if hints else None
    warm = warm if warm is not None else getattr(result, "warm_start", None)
    cfg = config.solver
    allowed = available_region(result, index)
    if hint_set:  # the other parts' "here" vertices are theirs, the part's own its
        allowed &= ~np.delete(hint_set.here, index, axis=0).any(axis=0)
        allowed |= hint_set.here[index]
    if pin_set:
        allowed[pin_set.targets[index]] = True
    same_pins = {p for p in pins if p.part == index} == {p for p in result.pins if p.part == index}
    same_data = (
        same_pins
        and config == result.config
        and _part_hints(hints, index) == _part_hints(getattr(result, "hints", []), index)
    )
    reporter = Reporter(_expander(result, index, allowed, callback) if callback else None, cancel)
    t0 = time.perf_counter()
    with threadpool_limits(limits=config.blas_threads, user_api="blas"):
        reporter.emit("setup", message="warm start")
        state, reset = _one_part_state(full, parts, result, index, cfg, warm, pin_set, allowed)
        state.allowed = [allowed]
        if hint_set:
            state.hints = HintSet(hint_set.here[[index]], hint_set.none.copy())
        region_before = np.asarray(result.parts[index].eta) > 0.5
        lost = float(state.full.mass[region_before & ~allowed].sum())
        steady = (
            same_data
            and not reset
            and lost <= STEADY_MAX_LOST * float(state.full.mass[region_before].sum())
        )
        problem = _PartProblem.build(state, cfg)
        t1 = time.perf_counter()
        state.timings["setup"] = t1 - t0
        if steady:
            _solve_steady(state, result, index, allowed, cfg, problem, reporter)
        else:
            fit_q = reset or not same_pins or config != result.config  # hints: same data
            _solve_changed(state, result, index, cfg, problem, reporter, reset, fit_q)
        state.p2p, state.C = final_maps(state)
        t2 = time.perf_counter()
        iou = _region_iou(region_before, state.etas[1] > 0.5, state.full.mass)
        previous = np.asarray(result.parts[index].p2p)
        if steady and iou >= STEADY_REFINE_IOU:
            # the data and the region barely changed: polish the previous map, in its basin
            p2p = polish_map(state, 0, previous, config.refine, reporter)
        else:
            p2p = refine(state, config.refine, reporter)[0]
            if not reset and same_pins:  # the previous map, polished, is a second start
                p2p = _lower_energy(state, p2p, polish_map(state, 0, previous, config.refine))
        t3 = time.perf_counter()
        confidence, signals = part_confidences(state, [p2p])[0]
    t4 = time.perf_counter()
    log.debug(
        "re-matched part %d (%s, region IoU %.3f with the previous) in %.2f s",
        index + 1,
        "reset" if reset else ("steady" if steady else "warm"),
        iou,
        t4 - t0,
    )
    timings = {
        "setup": t1 - t0,
        "solver": t2 - t0,
        "refine": t3 - t2,
        "confidence": t4 - t3,
        "total": t4 - t0,
    }
    out = _rematched_result(result, index, parts[index], state, p2p, (confidence, signals))
    out.timings, out.config = timings, config
    out.pins = [p for p in result.pins if p.part != index] + [p for p in pins if p.part == index]
    out.hints = [h for h in getattr(result, "hints", []) if h.part not in (None, index)]
    out.hints += [h for h in hints if h.part in (None, index)]
    if warm is not None:
        out.warm_start = _updated_warm(warm, state, index, parts, cfg.descriptors)
    reporter.emit(
        "done",  # one-part arrays, expanded to the whole problem's like every snapshot
        outer=len(state.energy_history),
        eta=state.etas.astype(np.float32),
        p2p=[p2p.copy()],
        message="finished",
    )
    return out


@dataclass
class _PartProblem:
    """The one-part solver terms: descriptor coefficients ``A``, the full shape's descriptors
    (with the pins' landmarks), R_part and the segmentation terms (with the hints)."""

    A: list[NDArray]
    G: Any
    regularizers: Any
    segmentation: Any

    @classmethod
    def build(cls, state, cfg) -> _PartProblem:
        from .dataterm import part_coefficients
        from .hamiltonian import PartRegularizerSet
        from .hints import HintPenalty
        from .segmentation import SegmentationTerms

        part_n, full_n = state.parts[0], state.full
        g, f = state.descriptors
        g_data, f_data = (
            (g, f) if not state.pins else state.pins.landmark_descriptors(full_n, [part_n], g, f)
        )
        A = [part_coefficients(state.evecs_parts[0], part_n.mass, f_data[0])]
        regularizers = (
            PartRegularizerSet(full_n, [part_n], cfg.hamiltonian) if cfg.gamma1 > 0 else None
        )
        seg_cfg = cfg.segmentation
        if not cfg.joint:
            seg_cfg = dataclasses.replace(seg_cfg, partition_weight=0.0)
        segmentation = SegmentationTerms(full_n, np.array([part_n.area]), seg_cfg)
        if state.hints:
            segmentation = HintPenalty(state.hints, full_n, cfg.hint_weight, segmentation)
        return cls(A, g_data, regularizers, segmentation)


def _solve_steady(state, result, index, allowed, cfg, problem: _PartProblem, reporter) -> None:
    """The part's data are those of its result: from its previous indicators (soft, no
    re-localisation) one short z-step (:data:`WARM_Z_MAXITER`) and a warm Q-step."""
    from .solver import eta_of, outer_iteration, warm_q_config

    state.Z = _steady_Z(result, index, allowed)
    state.etas = eta_of(state.Z)
    state.Z_init = state.Z.copy()
    state.proposal_scores = np.asarray(result.parts[index].eta, dtype=np.float64)[None]
    reporter.emit("solver", outer=0, eta=state.etas.astype(np.float32), message="initialised")
    z_cfg = dataclasses.replace(cfg, z_maxiter=min(cfg.z_maxiter, WARM_Z_MAXITER))
    p = problem
    outer_iteration(
        state, p.A, p.G, z_cfg, warm_q_config(cfg), p.regularizers, p.segmentation, reporter,
        1, 1, relocalise=False,
    )  # fmt: skip


def _solve_changed(state, result, index, cfg, problem, reporter, reset, fit_q) -> None:
    """The part's data changed (pins, hints, config) or it is reset: its initial region (the
    current one, or its proposal), a Q-step (``fit_q``: the data term changed), then
    :data:`WARM_OUTER` (reset: ``solver.max_outer``) outer iterations with re-localisation
    (warm: a :data:`WARM_Z_MAXITER` z-step)."""
    from .proposals import propose_regions
    from .relocalise import masks_to_Z, pinned_masks, pinned_proposal_Z
    from .solver import eta_of, outer_iteration, q_step, warm_q_config

    full_n, part_n = state.full, state.parts[0]
    if reset:
        g, f = state.descriptors
        _, scores = propose_regions(
            full_n, [part_n], g, [f[0]], state.evals_full, state.evecs_full,
            knn=cfg.proposal_knn, heat_t=cfg.proposal_heat_t, joint=cfg.joint,
        )  # fmt: skip
    else:
        scores = np.asarray(result.parts[index].eta, dtype=np.float64)[None]
    state.proposal_scores = np.asarray(scores, dtype=np.float64)
    reach = state.pins.reach_masks(full_n, [part_n]) if state.pins else [None]
    areas = np.array([part_n.area])
    state.Z = masks_to_Z(pinned_masks(state, scores, reach, areas, cfg.joint), cfg.init_z)
    if state.pins:
        state.Z = pinned_proposal_Z(state, cfg)
    state.etas = eta_of(state.Z)
    state.Z_init = state.Z.copy()
    q_cfg = warm_q_config(cfg)
    q_energy = float("nan")
    p = problem
    if fit_q:  # a warm Q with the same data term (hints changed only) needs no fit here
        q_energy = q_step(state, p.A, p.G, cfg if reset else q_cfg, reporter, outer=0)
    reporter.emit(
        "solver",
        outer=0,
        eta=state.etas.astype(np.float32),
        energies={"q": q_energy},
        message="initialised",
    )
    n_outer = cfg.max_outer if reset else min(cfg.max_outer, WARM_OUTER)
    z_cfg = cfg if reset else dataclasses.replace(cfg, z_maxiter=min(cfg.z_maxiter, WARM_Z_MAXITER))
    for outer in range(1, n_outer + 1):
        outer_iteration(
            state, p.A, p.G, z_cfg, q_cfg, p.regularizers, p.segmentation, reporter, outer, n_outer
        )


def _rematched_result(result, index: int, part: Shape, state, p2p, confidence):
    """``result`` with part ``index`` replaced by the one-part state's (the other parts'
    ``PartResult`` objects kept), ``η_0`` changed on the allowed vertices only."""
    from .pipeline import MatchResult, PartResult

    new_parts = list(result.parts)
    new_parts[index] = PartResult(
        name=part.name,
        p2p=p2p,
        p2p_solver=state.p2p[0],
        eta=state.etas[1].astype(np.float32),
        C=state.C[0],
        Q=state.Q[0],
        r=int(state.r[0]),
        confidence=confidence[0],
        confidence_signals=confidence[1],
    )
    allowed = state.allowed[0]
    eta_null = np.where(allowed, state.etas[0], result.eta_null).astype(np.float32)
    etas = np.vstack([eta_null[None]] + [p.eta[None] for p in new_parts])
    return MatchResult(
        parts=new_parts,
        eta_null=eta_null,
        labels=np.argmax(etas, axis=0).astype(np.int64),
        energies=state.energy_history,
        scale=state.scale,
    )


def _updated_warm(warm: WarmStart, state, index: int, parts, descriptor_config) -> WarmStart:
    """``warm`` with part ``index``'s normalised shape and descriptors from ``state``."""
    if warm.descriptor_config != descriptor_config or warm.full is not state.full:
        return warm  # only the part changed here: a whole stale cache is not patched
    new_parts = list(warm.parts)
    g, f = warm.descriptors
    f = list(f)
    if len(new_parts) == len(parts):
        new_parts[index] = state.parts[0]
        f[index] = state.descriptors[1][0]
    return WarmStart(warm.full, new_parts, warm.scale, (g, f), warm.descriptor_config)


__all__ = ["WarmStart", "available_region", "check_rematch", "rematch_part"]
