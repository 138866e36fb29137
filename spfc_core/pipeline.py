"""End-to-end matching: ``match(full, parts, config, callback, cancel) -> MatchResult``.

Stages: normalisation → solver (Algorithm 1: Q-step / z-step) → refinement (Regularized
ZoomOut, ZoomOut, ICP or none). Progress goes to ``callback`` as
:class:`~spfc_core.progress.Snapshot` objects; ``cancel`` (a :class:`threading.Event` or a
callable) stops the run with :class:`~spfc_core.errors.Cancelled`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from .config import MatchConfig
from .errors import InputError
from .hints import Hint, HintSet, check_hints
from .mesh import Shape
from .pins import Pin, PinSet, check_pins
from .progress import CancelLike, Reporter, Snapshot

log = logging.getLogger(__name__)


@dataclass
class PartResult:
    """Result for one part.

    Attributes
    ----------
    name : str
    p2p : (n_i,) int64 ndarray
        Final point map part vertex → full vertex (−1 = no match).
    p2p_solver : (n_i,) int64 ndarray
        The solver's initial point map (nearest neighbour in the new bases), before refinement.
    eta : (n_full,) float32 ndarray
        Indicator η(z_i) of the part's region on the full shape.
    C : (k, k) ndarray
        Functional map in the original bases, part coefficients → full coefficients.
    Q : (k, r) ndarray
        Basis transformation on the Stiefel manifold.
    r : int
        Estimated rank (Eq. 35).
    confidence : float
        How far the part's result can be trusted, in [0, 1], without ground truth
        (:mod:`spfc_core.confidence`); below :data:`spfc_core.confidence.FLAG_THRESHOLD` the
        part is flagged. nan when not computed.
    confidence_signals : dict of str to float
        The score in [0, 1] of every signal behind it (``descriptor``, ``spectral``,
        ``coverage``, ``orientation``, ``neighbours``, ``continuity``); the lowest says why
        a part is flagged.
    """

    name: str
    p2p: NDArray[np.int64]
    p2p_solver: NDArray[np.int64]
    eta: NDArray[np.float32]
    C: NDArray[np.float64]
    Q: NDArray[np.float64]
    r: int
    confidence: float = float("nan")
    confidence_signals: dict[str, float] = field(default_factory=dict)

    @property
    def flagged(self) -> bool:
        """True when the confidence is below the documented threshold."""
        from .confidence import FLAG_THRESHOLD

        return bool(self.confidence < FLAG_THRESHOLD)


@dataclass
class MatchResult:
    """Output of :func:`match`.

    Attributes
    ----------
    parts : list of PartResult
    eta_null : (n_full,) float32 ndarray
        Indicator of the null segment X'_0 (what no part covers).
    labels : (n_full,) int64 ndarray
        Segmentation of the full shape: 0 = null, i = part i (1-based), by largest η.
    energies : list of dict
        Energy terms after every outer iteration of the solver.
    timings : dict of str to float
        Seconds per stage (``setup``, ``solver``, ``refine``, ``total``).
    config : MatchConfig
    scale : float
        Length factor applied to every shape (1/sqrt(area(full))).
    working_resolution : dict or None
        The working meshes' sizes when the match ran at a working resolution
        (:mod:`spfc_core.resolution`); None at input resolution.
    pins : list of Pin
        The pins the match used (file vertex order; :mod:`spfc_core.pins`).
    hints : list of Hint
        The region hints the match used (file vertex order; :mod:`spfc_core.hints`).
    warm_start : WarmStart or None
        The solver's precomputations a re-match of one part reuses
        (:mod:`spfc_core.rematch`; ``match(keep_warm_start=True)``), else None.
    """

    parts: list[PartResult]
    eta_null: NDArray[np.float32]
    labels: NDArray[np.int64]
    energies: list[dict] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    config: MatchConfig = field(default_factory=MatchConfig)
    scale: float = 1.0
    working_resolution: dict | None = None
    pins: list[Pin] = field(default_factory=list)
    hints: list[Hint] = field(default_factory=list)
    warm_start: Any = field(default=None, repr=False, compare=False)

    @property
    def p2p(self) -> list[NDArray[np.int64]]:
        return [p.p2p for p in self.parts]

    @property
    def etas(self) -> NDArray[np.float32]:
        """(m + 1, n_full) float32: row 0 = null segment, row i = part i."""
        return np.vstack([self.eta_null[None]] + [p.eta[None] for p in self.parts])


def check_problem(full: Shape, parts: list[Shape], config: MatchConfig | None = None) -> None:
    """Validate a matching problem; raise :class:`InputError` naming the offending file.

    Checked before any solve: the shapes' types and areas, that every part is an open piece
    (each of its components has a boundary: a closed surface cannot be part of another), and,
    with ``config``, that every shape has enough vertices for the configured eigenpairs.
    """
    if not isinstance(full, Shape):
        raise InputError("full", f"expected a Shape, got {type(full).__name__}")
    if not parts:
        raise InputError("parts", "at least one part is needed")
    for p in parts:
        if not isinstance(p, Shape):
            raise InputError("parts", f"expected Shapes, got {type(p).__name__}")
        if p.area > 1.05 * full.area:
            raise InputError(
                p.source,
                f"part {p.name!r} has a larger area ({p.area:.4g}) than the full shape "
                f"{full.name!r} ({full.area:.4g}); is the full shape given first, and are both "
                "in the same units?",
            )
        _check_part_has_boundary(full, p)
    total = sum(p.area for p in parts)
    if total > 1.5 * full.area:
        raise InputError(
            "parts",
            f"the parts' total area ({total:.4g}) exceeds the full shape's "
            f"({full.area:.4g}) by more than 50 %: parts must not overlap",
        )
    if config is not None:
        _check_sizes(full, parts, config)


def _check_part_has_boundary(full: Shape, part: Shape) -> None:
    open_components = np.unique(part.component_labels[part.boundary_vertices])
    n_closed = part.n_components - len(open_components)
    if n_closed == 0:
        return
    same = " (it is the same file as the full shape)" if part.source == full.source else ""
    if len(open_components) == 0:
        what = f"part {part.name!r} is a closed surface without boundary{same}"
    else:
        what = (
            f"{n_closed} of the {part.n_components} connected components of part "
            f"{part.name!r} are closed surfaces without boundary"
        )
    raise InputError(
        part.source,
        f"{what}: a part needs a boundary, it must be an open piece cut out of the full shape "
        f"{full.name!r} (a closed part cannot be a partial shape); give the full shape once, "
        "and as parts only pieces of it",
    )


def _check_sizes(full: Shape, parts: list[Shape], config: MatchConfig) -> None:
    """Enough vertices for ``solver.k`` eigenpairs (and the Hamiltonian's), before solving."""
    solver = config.solver
    k = int(solver.k)
    for shape in (full, *parts):
        limit = shape.n_vertices - 2
        if k > limit:
            raise InputError(
                shape.source,
                f"{shape.name!r} has {shape.n_vertices} vertices, too few for k = {k} "
                f"eigenpairs: at most k = {max(limit, 0)} is possible; set a smaller k with "
                f"`spfc match --k {max(limit, 1)}` or the config key solver.k",
            )
    ham = solver.hamiltonian
    if solver.gamma1 > 0 and ham.mode == "reduced":
        limit = full.n_vertices - 2
        if ham.basis_size > limit:
            raise InputError(
                full.source,
                f"{full.name!r} has {full.n_vertices} vertices, too few for the Hamiltonian "
                f"basis of {ham.basis_size} eigenpairs (at most {max(limit, 0)}); set the "
                "config key solver.hamiltonian.basis_size",
            )
    if solver.gamma1 > 0:
        for part in parts:
            limit = len(part.interior_vertices) - 2
            if ham.k_h > limit:
                raise InputError(
                    part.source,
                    f"{part.name!r} has {len(part.interior_vertices)} interior vertices, too few "
                    f"for k_h = {ham.k_h} Dirichlet eigenpairs (at most {max(limit, 0)}); set "
                    "the config key solver.hamiltonian.k_h, or solver.gamma1 = 0 to match "
                    "without the part regulariser",
                )


def match(
    full: Shape,
    parts: list[Shape],
    config: MatchConfig | None = None,
    callback: Callable[[Snapshot], None] | None = None,
    cancel: CancelLike = None,
    pins: Sequence[Pin] | None = None,
    hints: Sequence[Hint] | None = None,
    keep_warm_start: bool = False,
) -> MatchResult:
    """Match parts to a full shape: solver then refinement.

    Parameters
    ----------
    full : Shape
        The full (reference) shape, in any units.
    parts : list of Shape
        Parts in the same units as ``full``.
    config : MatchConfig, optional
    callback : callable, optional
        Receives :class:`Snapshot` objects (stages ``"setup"``, ``"q-step"``, ``"z-step"``,
        ``"solver"``, ``"zoomout"``, ``"done"``).
    cancel : threading.Event or callable, optional
        Checked at least every 0.2 s; raises :class:`~spfc_core.errors.Cancelled`.
    pins : sequence of Pin (or (part, part_vertex, full_vertex)), optional
        Corresponding vertices given by the user, in file vertex order
        (:mod:`spfc_core.pins`): every pinned vertex maps to its pin, and the pins steer the
        descriptors, the localisation and the refinement. Bad pins raise
        :class:`~spfc_core.pins.PinError`.
    hints : sequence of Hint (or (part, full_vertex, kind)), optional
        Region hints brushed on the full shape, in file vertex order
        (:mod:`spfc_core.hints`): "part i is here" seeds part i's initial region and pulls
        its indicator up there, "no part here" keeps every part's region off. Bad hints
        raise :class:`~spfc_core.hints.HintError`.
    keep_warm_start : bool
        Keep the normalised shapes (with their eigenpairs) and descriptors in
        ``MatchResult.warm_start`` for :func:`spfc_core.rematch.rematch_part` (input
        resolution only; tens of MB for a 10k-vertex problem).

    Returns
    -------
    MatchResult
    """
    from .confidence import part_confidences
    from .refine import refine
    from .resolution import reduce_problem
    from .solver import solve

    config = config or MatchConfig()
    config.check()  # fields assigned after construction are checked before any work
    check_problem(full, parts, config)
    pins = check_pins(pins, full, parts)
    pin_set = PinSet.from_pins(pins, full, parts) if pins else None
    hints = check_hints(hints, full, parts, pins=pins)
    hint_set = HintSet.from_hints(hints, full, len(parts)) if hints else None
    reporter = Reporter(callback, cancel)
    t0 = time.perf_counter()
    with threadpool_limits(limits=config.blas_threads, user_api="blas"):
        # large inputs: solve and refine on decimated meshes, carried back below
        working = reduce_problem(full, parts, config, callback, cancel)
        inner = working.reporter if working is not None else reporter
        solve_full, solve_parts = (full, parts) if working is None else working.work_inputs
        work_pins = pin_set
        if pin_set and working is not None:
            work_pins = pin_set.mapped(
                [pp.nearest_work for pp in working.part_prolongs], working.full_prolong.nearest_work
            )
        work_hints = hint_set
        if hint_set and working is not None:
            work_hints = hint_set.mapped(working.full_prolong.nearest_work, solve_full.n_vertices)
        state = solve(
            solve_full, solve_parts, config.solver, inner, pins=work_pins, hints=work_hints
        )
        t1 = time.perf_counter()
        p2p = refine(state, config.refine, inner)
        t2 = time.perf_counter()
        confidences = part_confidences(state, p2p)
    t3 = time.perf_counter()
    results = [
        PartResult(
            name=part.name,
            p2p=p2p[i],
            p2p_solver=state.p2p[i],
            eta=state.etas[i + 1].astype(np.float32),
            C=state.C[i],
            Q=state.Q[i],
            r=int(state.r[i]),
            confidence=confidences[i][0],
            confidence_signals=confidences[i][1],
        )
        for i, part in enumerate(parts)
    ]
    timings = dict(state.timings)
    timings.update(solver=t1 - t0, refine=t2 - t1, confidence=t3 - t2, total=t3 - t0)
    result = MatchResult(
        parts=results,
        eta_null=state.etas[0].astype(np.float32),
        labels=np.argmax(state.etas, axis=0).astype(np.int64),
        energies=state.energy_history,
        timings=timings,
        config=config,
        scale=state.scale,
    )
    if working is not None:
        with threadpool_limits(limits=config.blas_threads, user_api="blas"):
            result = working.carry_back(result, config, reporter)
        if pin_set:
            for pr, p2p in zip(result.parts, pin_set.impose(result.p2p), strict=True):
                pr.p2p = p2p
        result.timings["total"] = time.perf_counter() - t0
    result.pins = list(pins)
    result.hints = list(hints)
    if keep_warm_start and working is None:
        from .rematch import WarmStart

        result.warm_start = WarmStart.from_state(state, config.solver.descriptors)
    reporter.emit(
        "done",
        outer=len(state.energy_history),
        eta=result.etas.copy(),
        p2p=[x.copy() for x in result.p2p],
        message="finished",
    )
    return result


def fast_test_config() -> MatchConfig:
    """A cheap configuration for tests and smoke runs (few iterations, WKS descriptors).

    Results are worse than with the defaults; use it to exercise the machinery, not to
    measure accuracy.
    """
    import dataclasses

    cfg = MatchConfig()
    s = cfg.solver
    s.k = 40
    s.max_outer = 1
    s.z_maxiter = 10
    s.descriptors = dataclasses.replace(s.descriptors, kind="wks", wks_energies=40)
    s.data = dataclasses.replace(s.data, max_outer=20, inner_iters=5)
    s.hamiltonian = dataclasses.replace(s.hamiltonian, basis_size=60, k_h=10)
    cfg.refine.zoomout = dataclasses.replace(cfg.refine.zoomout, k0=6)
    return cfg
