"""Partial ZoomOut (part → full) with rectangular spectral growth, plain or regularized.

:class:`ZoomOut` is configured once by a :class:`ZoomOutConfig` and runs the whole schedule
(``__call__``) or one step at a time (:meth:`ZoomOut.start`, :meth:`ZoomOut.step`,
:meth:`ZoomOut.result`); :func:`zoomout` is its function form.

Conventions
-----------
X is the part (``n_x`` vertices, basis ``Φ_X``), Y the full shape (``n_y``, ``Φ_Y``); both
bases are mass-orthonormal Neumann eigenvectors (:meth:`spfc_core.Shape.eigenpairs`).

* The point map ``T : X → Y`` is an ``(n_x,)`` int64 array of Y vertex indices.
* The functional map ``C = C_{Y→X}`` is ``(k_part, k_full)``: it maps the coefficients ``b`` of
  a function ``f = Φ_Y b`` on the full shape to the coefficients ``a ≈ C b`` of its pull-back
  ``f ∘ T`` on the part. From a point map it is the mass-weighted projection
  ``C = Φ_X[:, :k_p]ᵀ S_X Φ_Y[T, :k_f]``. **This is the transpose of PFM/FSPM's convention**
  (their ``C`` maps part coefficients to full coefficients, ``k_full x k_part``); start from
  the recovered point map (``init_p2p``) rather than a transposed ``C``
  (docs/method-notes.md, "ZoomOut on a part").
* Point-map recovery: ``T(i) = argmin_j ||Φ_X[i, :k_p] − (Φ_Y[:, :k_f] Cᵀ)[j]||``, i.e. for every
  part vertex the nearest full-shape row (partial → full is well-posed; full → part is not).
  With ``method="regularized"`` every ``rpmr_every``-th step recovers the map by RPMR instead
  (:func:`spfc_core.rpmr.rpmr_align`: the part rows are non-rigidly aligned to the full rows
  with an outlier component for unmatched full vertices; the displacement lives in the part's
  first ``rpmr_k`` eigenvectors).

Rectangular growth: ``k_part`` grows by ``step`` from ``k0`` to ``k_end`` and
``k_full = min(K_full, ceil(k_part · k / r))``, ``r`` being the estimated rank of the partial
functional map at size ``k`` (``r = #{λ_i(X) < λ_k(Y)}``, see :func:`estimate_rank`). A part
only sees the low end of the full spectrum, so square growth makes partial maps worse
(docs/method-notes.md, "ZoomOut on a part").

Speed: growth steps run on an area-weighted subsample of the part's and the full shape's
vertices (``n_samples_part``, ``n_samples_full``; ``C`` is then the mass-weighted least-squares
fit on the samples, as in fast ZoomOut); the last ``n_final_full`` growth steps and
``n_extra_final`` extra iterations at the final size run at full resolution, which keeps the
accuracy close to that of full resolution throughout (variants ``knn`` and ``knn-fullres`` in
BENCHMARKS.md, "Refinement: partial ZoomOut vs pyFM"). Nearest neighbours use the certified
float32 BLAS backend (:mod:`spfc_core.knn`). The callback always receives the latest
full-resolution point map.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from numpy.typing import NDArray

from .dataterm import estimate_rank  # noqa: F401 (one definition, re-exported)
from .errors import Cancelled, InputError
from .knn import BACKENDS, nearest_neighbors
from .rpmr import RPMRConfig, rpmr_align
from .validation import CheckedConfig, Rule, choice, flag, integer, nested, optional

log = logging.getLogger(__name__)

#: Query-chunk size (queries x database rows) of one nearest-neighbour call between cancel polls.
_NN_CHUNK_ENTRIES = 1 << 25


@dataclass
class ZoomOutConfig(CheckedConfig):
    """Parameters of :class:`ZoomOut` (and :func:`zoomout`).

    Attributes
    ----------
    k0 : int
        Initial part size (the paper starts at 10 x 10).
    k_end : int or None
        Final part size; None = ``r`` (the estimated rank, so that ``k_full`` ends at ``k``).
    step : int
        Growth of ``k_part`` per step.
    method : {"regularized", "knn"}
        Point-map recovery: nearest neighbours only (default: as accurate and cheaper), or
        alternating with RPMR.
    rpmr_every : int
        With ``method="regularized"``, steps ``i`` with ``i % rpmr_every == rpmr_every - 1`` use
        RPMR (the paper alternates the two).
    rpmr_k : int
        Number of part eigenvectors spanning the RPMR displacement (capped at ``k_part``).
    rpmr : RPMRConfig
        RPMR parameters. With ``auto_w`` the outlier weight is raised to the unmatched area
        fraction ``1 − area(X)/area(Y[targets])``.
    auto_w : bool
    k_full_max : int or None
        Cap on ``k_full`` (besides the number of available full eigenvectors).
    n_samples_part, n_samples_full : int or None
        Subsample sizes of intermediate steps (None = all vertices).
    full_every : int
        Every ``full_every``-th step runs at full resolution (0 = never; the last
        ``n_final_full`` always do).
    backend : str
        Nearest-neighbour backend (:func:`spfc_core.knn.nearest_neighbors`).
    seed : int
    n_final_full : int
        The last ``n_final_full`` growth steps run at full resolution (>= 1; the last always does).
    n_extra_final : int
        Extra full-resolution iterations at the final size ``(k_end, k_full)`` (a fixed-point
        polish; stops early when the map no longer changes).
    sampling : {"area", "random"}
        Subsamples: without replacement with probability proportional to vertex area ("area",
        uniform on the surface) or uniform over vertices ("random").
    rpmr_steps : int or None
        With ``method="regularized"``: None = RPMR on every ``rpmr_every``-th step of the whole
        schedule; ``n > 0`` = only among the first ``n`` steps; ``n < 0`` = only among the last
        ``|n|`` growth steps (before the extra final iterations). Default -1: RPMR on more
        steps was no more accurate and costs more (BENCHMARKS.md, "Refinement: partial
        ZoomOut vs pyFM").
    """

    k0: int = 10
    k_end: int | None = None
    step: int = 1
    method: Literal["regularized", "knn"] = "knn"
    rpmr_every: int = 2
    rpmr_k: int = 20
    rpmr: RPMRConfig = field(
        default_factory=lambda: RPMRConfig(rho=10.0, max_iter=15, n_samples=1000)
    )
    auto_w: bool = True
    k_full_max: int | None = None
    n_samples_part: int | None = 1500
    n_samples_full: int | None = 4000
    full_every: int = 0
    backend: str = "auto"
    seed: int = 0
    n_final_full: int = 2
    n_extra_final: int = 2
    sampling: Literal["area", "random"] = "area"
    rpmr_steps: int | None = -1

    RULES: ClassVar[dict[str, Rule]] = {
        "k0": integer(1),
        "k_end": optional(integer(1), "the estimated rank"),
        "step": integer(1),
        "method": choice("regularized", "knn"),
        "rpmr_every": integer(1),
        "rpmr_k": integer(1),
        "rpmr": nested(RPMRConfig),
        "auto_w": flag(),
        "k_full_max": optional(integer(1), "no cap"),
        "n_samples_part": optional(integer(1), "all vertices"),
        "n_samples_full": optional(integer(1), "all vertices"),
        "full_every": integer(0),
        "backend": choice(*BACKENDS),
        "seed": integer(0),
        "n_final_full": integer(1),
        "n_extra_final": integer(0),
        "sampling": choice("area", "random"),
        "rpmr_steps": optional(integer(), "every rpmr_every-th step"),
    }


@dataclass
class ZoomOutResult:
    """Output of :func:`zoomout`.

    Attributes
    ----------
    p2p : (n_x,) int64 ndarray
        Final point map part → full (full-shape vertex indices).
    C : (k_part, k_full) ndarray
        Final ``C_{Y→X}``, projected from ``p2p`` at the last size.
    history : list of (int, int)
        ``(k_part, k_full)`` of every step.
    elapsed : float
        Seconds.
    """

    p2p: NDArray[np.int64]
    C: NDArray[np.float64]
    history: list[tuple[int, int]]
    elapsed: float


def _fixed_weight(mass_part: NDArray) -> float:
    """Least-squares weight of a fixed point (pin) in the fit of ``C``."""
    from .pins import FIT_WEIGHT

    return FIT_WEIGHT * float(np.mean(mass_part))


def schedule(
    k0: int,
    k_end: int,
    step: int,
    r: float,
    k: int,
    k_full_avail: int,
    k_full_max: int | None = None,
) -> list[tuple[int, int]]:
    """Rectangular sizes ``(k_part, ceil(k_part·k/r))`` from ``k0`` to ``k_end``.

    Returns
    -------
    list of (int, int)
        ``k_full`` is capped by ``k_full_avail`` and ``k_full_max`` and never below ``k_part``'s
        cap-free value's minimum of 1.
    """
    cap = k_full_avail if k_full_max is None else min(k_full_avail, k_full_max)
    ratio = k / r
    out = []
    kp = k0
    while True:
        kf = min(cap, max(1, math.ceil(kp * ratio - 1e-9)))
        out.append((kp, kf))
        if kp >= k_end:
            break
        kp = min(k_end, kp + step)
    return out


def _check(evecs_part, mass_part, evecs_full, mass_full, init_p2p, init_C, target_mask):
    ex = np.asarray(evecs_part, dtype=np.float64)
    ey = np.asarray(evecs_full, dtype=np.float64)
    mx = np.asarray(mass_part, dtype=np.float64).ravel()
    my = np.asarray(mass_full, dtype=np.float64).ravel()
    if ex.ndim != 2 or ey.ndim != 2:
        raise InputError("zoomout", f"evecs must be 2-d, got {ex.shape} and {ey.shape}")
    if mx.shape[0] != ex.shape[0] or my.shape[0] != ey.shape[0]:
        raise InputError(
            "zoomout",
            f"mass_part {mx.shape} / mass_full {my.shape} do not match "
            f"evecs_part {ex.shape} / evecs_full {ey.shape}",
        )
    if np.any(mx <= 0) or np.any(my <= 0):
        raise InputError("zoomout", "masses must be positive")
    if (init_p2p is None) == (init_C is None):
        raise InputError("zoomout", "give exactly one of init_p2p and init_C")
    p2p = C = None
    if init_p2p is not None:
        p2p = np.asarray(init_p2p)
        if p2p.shape != (ex.shape[0],) or not np.issubdtype(p2p.dtype, np.integer):
            raise InputError(
                "init_p2p",
                f"must be an ({ex.shape[0]},) integer array, got {p2p.shape} {p2p.dtype}",
            )
        if p2p.min() < 0 or p2p.max() >= ey.shape[0]:
            raise InputError("init_p2p", f"indices must be in [0, {ey.shape[0] - 1}] (no -1)")
        p2p = p2p.astype(np.int64)
    else:
        C = np.asarray(init_C, dtype=np.float64)
        if C.ndim != 2 or C.shape[0] > ex.shape[1] or C.shape[1] > ey.shape[1]:
            raise InputError(
                "init_C",
                f"must be (k_part, k_full) = C_(full→part) with k_part <= "
                f"{ex.shape[1]} and k_full <= {ey.shape[1]}, got {C.shape}",
            )
    mask = None
    if target_mask is not None:
        mask = np.asarray(target_mask, dtype=bool)
        if mask.shape != (ey.shape[0],):
            raise InputError("target_mask", f"must be ({ey.shape[0]},) bool, got {mask.shape}")
        if not mask.any():
            raise InputError("target_mask", "selects no full-shape vertex")
        if p2p is not None and not mask[p2p].all():
            log.info("zoomout: init_p2p has targets outside target_mask; they are re-assigned")
    return ex, mx, ey, my, p2p, C, mask


def fit_C(
    evecs_part: NDArray,
    mass_part: NDArray,
    evecs_full: NDArray,
    p2p: NDArray,
    rows: NDArray | None = None,
    weights: NDArray | None = None,
) -> NDArray:
    """Functional map ``C_{Y→X}`` of a point map.

    Parameters
    ----------
    evecs_part : (n_x, k_p) ndarray
    mass_part : (n_x,) ndarray
    evecs_full : (n_y, k_f) ndarray
    p2p : (n_x,) or (len(rows),) int64 ndarray
        Full-shape targets of all part vertices, or of ``rows`` only.
    rows : (s,) int64 ndarray, optional
        Part vertices the map is known at; then ``C`` is the mass-weighted least-squares fit
        ``argmin Σ_i m_i ||Φ_X[i] C − Φ_Y[T(i)]||²`` on these rows.
    weights : (n_x,) ndarray, optional
        Weights replacing the masses in that least-squares fit (pinned vertices weigh more);
        the fit is then least squares even on all rows.

    Returns
    -------
    (k_p, k_f) ndarray
    """
    if rows is None and weights is None:
        return evecs_part.T @ (mass_part[:, None] * evecs_full[p2p])
    if rows is None:
        rows = np.arange(evecs_part.shape[0])
    w = (mass_part if weights is None else weights)[rows]
    A = evecs_part[rows]
    G = A.T @ (w[:, None] * A)
    rhs = A.T @ (w[:, None] * evecs_full[p2p])
    return np.linalg.solve(G, rhs)


@dataclass(frozen=True)
class _Problem:
    """Checked inputs of one ZoomOut run (float64 arrays) and what is drawn from them once."""

    evecs_part: NDArray  # (n_x, K_x)
    mass_part: NDArray  # (n_x,)
    evecs_full: NDArray  # (n_y, K_y)
    mass_full: NDArray  # (n_y,)
    targets: NDArray  # (t,) allowed full vertices
    evals_part: NDArray  # (>= K_x,) RPMR regulariser weights
    rpmr: RPMRConfig  # with the outlier weight of this problem
    rows_part: NDArray | None  # part subsample of the sampled steps (None = all)
    rows_full: NDArray  # full subsample of the sampled steps (within targets)
    cancel: Callable[[], bool] | None
    fixed_rows: NDArray | None = None  # (s,) part vertices with a fixed target (pins)
    fixed_targets: NDArray | None = None  # (s,) their full vertices
    fit_weights: NDArray | None = None  # (n_x,) least-squares weights of C (pins weigh more)

    def impose(self, p2p: NDArray, rows: NDArray | None) -> NDArray:
        """``p2p`` of part ``rows`` (None = all) with the fixed vertices at their targets."""
        if self.fixed_rows is None:
            return p2p
        if rows is None:
            p2p[self.fixed_rows] = self.fixed_targets
            return p2p
        pos = np.searchsorted(rows, self.fixed_rows)
        ok = (pos < len(rows)) & (rows[np.clip(pos, 0, len(rows) - 1)] == self.fixed_rows)
        p2p[pos[ok]] = self.fixed_targets[ok]
        return p2p


@dataclass
class ZoomOutState:
    """A ZoomOut run between two steps (made by :meth:`ZoomOut.start`).

    Attributes
    ----------
    sizes : list of (int, int)
        ``(k_part, k_full)`` of every planned step: the growth steps, then the extra
        iterations at the final size.
    n_grow : int
        Number of growth steps (the first ``n_grow`` of ``sizes``).
    step : int
        Index of the next step.
    p2p : (n_x,) int64 ndarray
        Latest full-resolution point map.
    p2p_step : int
        Step ``p2p`` was computed at (-1: the start map).
    history : list of (int, int)
        ``(k_part, k_full)`` of every step run.
    done : bool
        All steps ran, or the extra final iterations reached a fixed point.
    started : float
        ``time.perf_counter()`` at the start.
    """

    sizes: list[tuple[int, int]]
    n_grow: int
    step: int
    p2p: NDArray[np.int64]
    p2p_step: int
    history: list[tuple[int, int]]
    done: bool
    started: float
    problem: _Problem = field(repr=False)
    current: NDArray[np.int64] = field(repr=False)  # map at the current resolution
    current_rows: NDArray | None = field(default=None, repr=False)  # its part rows (None = all)


class ZoomOut:
    """Partial (regularized) ZoomOut, configured once and run on any number of problems.

    ``ZoomOut(config)(evecs_part, mass_part, evecs_full, mass_full, init_p2p=...)`` runs the
    whole schedule; :meth:`start`, :meth:`step` and :meth:`result` run it one step at a time
    (e.g. to show or stop it between steps). :func:`zoomout` is the same as a function.

    Parameters
    ----------
    config : ZoomOutConfig, optional
    """

    def __init__(self, config: ZoomOutConfig | None = None):
        self.config = config or ZoomOutConfig()

    def __call__(
        self,
        evecs_part: NDArray,
        mass_part: NDArray,
        evecs_full: NDArray,
        mass_full: NDArray,
        init_p2p: NDArray | None = None,
        init_C: NDArray | None = None,
        r: float | None = None,
        k: int = 90,
        target_mask: NDArray | None = None,
        callback: Callable[[dict], None] | None = None,
        cancel: Callable[[], bool] | None = None,
        evals_part: NDArray | None = None,
        fixed: tuple[NDArray, NDArray] | None = None,
    ) -> ZoomOutResult:
        """Run every step; the parameters are :func:`zoomout`'s."""
        state = self.start(
            evecs_part,
            mass_part,
            evecs_full,
            mass_full,
            init_p2p=init_p2p,
            init_C=init_C,
            r=r,
            k=k,
            target_mask=target_mask,
            cancel=cancel,
            evals_part=evals_part,
            fixed=fixed,
        )
        while not state.done:
            info = self.step(state)
            if callback is not None:
                callback(info)
        return self.result(state)

    def start(
        self,
        evecs_part: NDArray,
        mass_part: NDArray,
        evecs_full: NDArray,
        mass_full: NDArray,
        init_p2p: NDArray | None = None,
        init_C: NDArray | None = None,
        r: float | None = None,
        k: int = 90,
        target_mask: NDArray | None = None,
        cancel: Callable[[], bool] | None = None,
        evals_part: NDArray | None = None,
        fixed: tuple[NDArray, NDArray] | None = None,
    ) -> ZoomOutState:
        """Check the inputs, plan the schedule, draw the subsamples and build the start map.

        Parameters are :func:`zoomout`'s (without ``config`` and ``callback``).

        Returns
        -------
        ZoomOutState
        """
        cfg = self.config
        cfg.check()
        started = time.perf_counter()
        ex, mx, ey, my, p2p, C, mask = _check(
            evecs_part, mass_part, evecs_full, mass_full, init_p2p, init_C, target_mask
        )
        n_x, n_y = ex.shape[0], ey.shape[0]
        targets = np.flatnonzero(mask) if mask is not None else np.arange(n_y)
        if r is None:
            r = k * float(mx.sum()) / float(my[targets].sum() if mask is not None else my.sum())
            log.info("zoomout: r not given; Weyl estimate r = %.1f", r)
        r = float(np.clip(r, 1.0, k))
        k_end = int(round(r)) if cfg.k_end is None else int(cfg.k_end)
        k_end = max(min(k_end, ex.shape[1]), cfg.k0)
        if cfg.k0 > ex.shape[1]:
            raise InputError(
                "evecs_part",
                f"k0 = {cfg.k0} needs at least that many part eigenvectors, got {ex.shape[1]}",
            )
        sizes = schedule(cfg.k0, k_end, cfg.step, r, k, ey.shape[1], cfg.k_full_max)
        n_grow = len(sizes)
        sizes = sizes + [sizes[-1]] * cfg.n_extra_final
        if evals_part is None:
            lam = np.arange(ex.shape[1], dtype=np.float64)
        else:
            lam = np.asarray(evals_part, dtype=np.float64).ravel()
            if lam.shape[0] < ex.shape[1]:
                raise InputError("evals_part", f"need ({ex.shape[1]},), got {lam.shape}")
        rp_cfg = cfg.rpmr
        if cfg.method == "regularized" and cfg.auto_w:
            unmatched = 1.0 - float(mx.sum()) / float(my[targets].sum())
            w = float(np.clip(max(rp_cfg.w, unmatched), 0.0, 0.95))
            rp_cfg = dataclasses.replace(rp_cfg, w=w)
        rng = np.random.default_rng(cfg.seed)
        rows_part = (
            self._sample(rng, np.arange(n_x), mx, cfg.n_samples_part)
            if cfg.n_samples_part is not None and n_x > cfg.n_samples_part
            else None
        )
        rows_full = (
            self._sample(rng, targets, my, cfg.n_samples_full)
            if cfg.n_samples_full is not None and len(targets) > cfg.n_samples_full
            else targets
        )
        fixed_rows = fixed_targets = weights = None
        if fixed is not None and len(fixed[0]):
            fixed_rows, order = np.unique(np.asarray(fixed[0], dtype=np.int64), return_index=True)
            fixed_targets = np.asarray(fixed[1], dtype=np.int64)[order]
            if fixed_rows.min() < 0 or fixed_rows.max() >= n_x:
                raise InputError("fixed", f"part vertices must be in [0, {n_x - 1}]")
            if fixed_targets.min() < 0 or fixed_targets.max() >= n_y:
                raise InputError("fixed", f"full vertices must be in [0, {n_y - 1}]")
            weights = mx.copy()
            weights[fixed_rows] = _fixed_weight(mx)
            if rows_part is not None:
                rows_part = np.union1d(rows_part, fixed_rows)
            if p2p is not None:
                p2p = p2p.copy()
                p2p[fixed_rows] = fixed_targets
        problem = _Problem(
            ex,
            mx,
            ey,
            my,
            targets,
            lam,
            rp_cfg,
            rows_part,
            rows_full,
            cancel,
            fixed_rows,
            fixed_targets,
            weights,
        )
        # The start map, at full resolution.
        if p2p is None:
            kp0, kf0 = C.shape
            p2p = problem.impose(self._recover(problem, C, kp0, kf0, None, targets, False), None)
        elif mask is not None and not mask[p2p].all():
            outside = ~mask[p2p]
            if fixed_rows is not None:
                outside[fixed_rows] = False
            kp, kf = sizes[0]
            C0 = fit_C(ex[:, :kp], mx, ey[:, :kf], p2p)
            p2p = p2p.copy()
            p2p[outside] = self._recover(
                problem, C0, kp, kf, np.flatnonzero(outside), targets, False
            )
        return ZoomOutState(
            sizes=sizes,
            n_grow=n_grow,
            step=0,
            p2p=p2p.copy(),
            p2p_step=-1,
            history=[],
            done=False,
            started=started,
            problem=problem,
            current=p2p,
        )

    def step(self, state: ZoomOutState) -> dict:
        """Run the next step of ``state`` (in place).

        Returns
        -------
        dict
            What :func:`zoomout`'s callback receives: ``step``, ``n_steps``, ``k_part``,
            ``k_full``, ``p2p`` (a copy of the latest full-resolution map), ``p2p_step``,
            ``method`` (``"knn"`` or ``"rpmr"``), ``elapsed``.

        Raises
        ------
        Cancelled
            When the run's cancel flag is set.
        """
        if state.done:
            raise RuntimeError("ZoomOut.step: the run is finished")
        pb = state.problem
        i = state.step
        kp, kf = state.sizes[i]
        if pb.cancel is not None and pb.cancel():
            raise Cancelled("zoomout cancelled")
        ex, ey = pb.evecs_part, pb.evecs_full
        C = fit_C(
            ex[:, :kp], pb.mass_part, ey[:, :kf], state.current, state.current_rows, pb.fit_weights
        )
        use_rpmr = self.uses_rpmr(i, state.n_grow)
        if self.full_resolution(i, state.n_grow, pb.rows_part is None):
            new = pb.impose(self._recover(pb, C, kp, kf, None, pb.targets, use_rpmr), None)
            # extra final iterations stop at the fixed point (same map ⇒ same C)
            converged = (
                i >= state.n_grow
                and state.current_rows is None
                and np.array_equal(new, state.current)
            )
            state.current, state.current_rows = new, None
            state.p2p, state.p2p_step = new, i
        else:
            state.current = pb.impose(
                self._recover(pb, C, kp, kf, pb.rows_part, pb.rows_full, use_rpmr), pb.rows_part
            )
            state.current_rows = pb.rows_part
            converged = False
        state.history.append((kp, kf))
        state.step = i + 1
        state.done = converged or state.step == len(state.sizes)
        return {
            "step": i,
            "n_steps": len(state.sizes),
            "k_part": kp,
            "k_full": kf,
            "p2p": state.p2p.astype(np.int64, copy=True),
            "p2p_step": state.p2p_step,
            "method": "rpmr" if use_rpmr else "knn",
            "elapsed": time.perf_counter() - state.started,
        }

    def result(self, state: ZoomOutState) -> ZoomOutResult:
        """The result of a run: its latest full-resolution map and that map's ``C``."""
        pb = state.problem
        kp, kf = state.sizes[-1]
        C = fit_C(
            pb.evecs_part[:, :kp],
            pb.mass_part,
            pb.evecs_full[:, :kf],
            state.p2p,
            weights=pb.fit_weights,
        )
        return ZoomOutResult(
            state.p2p.astype(np.int64),
            C,
            list(state.history),
            time.perf_counter() - state.started,
        )

    def uses_rpmr(self, i: int, n_grow: int) -> bool:
        """Whether step ``i`` recovers the map by RPMR (``method``, ``rpmr_every``,
        ``rpmr_steps``); extra final iterations never do."""
        cfg = self.config
        if cfg.method != "regularized" or i >= n_grow:
            return False
        if cfg.rpmr_steps is not None:
            if cfg.rpmr_steps >= 0 and i >= cfg.rpmr_steps:
                return False
            if cfg.rpmr_steps < 0 and i < n_grow + cfg.rpmr_steps:
                return False
        return i % cfg.rpmr_every == cfg.rpmr_every - 1 or cfg.rpmr_every == 1

    def full_resolution(self, i: int, n_grow: int, unsampled: bool) -> bool:
        """Whether step ``i`` runs on all vertices (the last ``n_final_full`` growth steps,
        the extra final ones, every ``full_every``-th, or every step without subsampling)."""
        cfg = self.config
        return (
            i >= n_grow - cfg.n_final_full
            or unsampled
            or (cfg.full_every > 0 and (i + 1) % cfg.full_every == 0)
        )

    def _sample(
        self, rng: np.random.Generator, pool: NDArray, mass: NDArray, n: int
    ) -> NDArray[np.int64]:
        """``n`` sorted vertices of ``pool`` without replacement (by area or uniformly)."""
        p = mass[pool] / mass[pool].sum() if self.config.sampling == "area" else None
        return np.sort(rng.choice(pool, n, replace=False, p=p))

    def _recover(
        self,
        pb: _Problem,
        C: NDArray,
        kp: int,
        kf: int,
        rows: NDArray | None,
        candidates: NDArray,
        use_rpmr: bool,
    ) -> NDArray[np.int64]:
        """Point map of part ``rows`` (None = all) onto full ``candidates`` given ``C``."""
        q = pb.evecs_part[:, :kp] if rows is None else pb.evecs_part[rows, :kp]
        db = pb.evecs_full[candidates, :kf] @ C.T
        if use_rpmr:
            kr = min(self.config.rpmr_k, kp)
            basis = pb.evecs_part[:, :kr] if rows is None else pb.evecs_part[rows, :kr]
            idx, _ = rpmr_align(q, db, basis, pb.evals_part[:kr], pb.rpmr, cancel=pb.cancel)
        else:
            # Query chunks keep the cancel latency of a full-resolution step short.
            chunk = max(256, _NN_CHUNK_ENTRIES // max(1, len(db)))
            idx = np.empty(len(q), dtype=np.int64)
            for s0 in range(0, len(q), chunk):
                if pb.cancel is not None and pb.cancel():
                    raise Cancelled("zoomout cancelled")
                idx[s0 : s0 + chunk] = nearest_neighbors(
                    q[s0 : s0 + chunk], db, k=1, backend=self.config.backend
                )
        return candidates[idx]


def zoomout(
    evecs_part: NDArray,
    mass_part: NDArray,
    evecs_full: NDArray,
    mass_full: NDArray,
    init_p2p: NDArray | None = None,
    init_C: NDArray | None = None,
    r: float | None = None,
    k: int = 90,
    config: ZoomOutConfig | None = None,
    target_mask: NDArray | None = None,
    callback: Callable[[dict], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    evals_part: NDArray | None = None,
    fixed: tuple[NDArray, NDArray] | None = None,
) -> ZoomOutResult:
    """Refine a part → full correspondence by partial (regularized) ZoomOut.

    The function form of :class:`ZoomOut`: ``ZoomOut(config)(...)``.

    Parameters
    ----------
    evecs_part : (n_x, K_x) ndarray
        Mass-orthonormal part eigenvectors, ``K_x >= k_end``.
    mass_part : (n_x,) ndarray
    evecs_full : (n_y, K_y) ndarray
        Mass-orthonormal full-shape eigenvectors; ``k_full`` is capped at ``K_y``.
    mass_full : (n_y,) ndarray
    init_p2p : (n_x,) int64 ndarray, optional
        Initial point map part → full (recommended start).
    init_C : (k_p0, k_f0) ndarray, optional
        Initial ``C_{Y→X}`` (full coefficients → part coefficients). Exactly one of ``init_p2p``
        and ``init_C`` is required.
    r : float, optional
        Estimated rank at size ``k`` (:func:`estimate_rank`). None: Weyl's law,
        ``r = k · area(X) / area(Y)``.
    k : int
        Basis size ``r`` refers to (90 in SPFC).
    config : ZoomOutConfig, optional
    target_mask : (n_y,) bool ndarray, optional
        Restrict the targets to these full vertices (e.g. the part's localised region).
    callback : callable, optional
        Called after every step with a dict: ``step`` (0-based), ``n_steps``, ``k_part``,
        ``k_full``, ``p2p`` (copy of the latest full-resolution map, int64), ``p2p_step`` (step it
        was computed at), ``method`` ("knn" or "rpmr"), ``elapsed`` (s).
    cancel : callable, optional
        Polled at least every step and inside RPMR; raises :class:`Cancelled` when True.
    evals_part : (K_x,) ndarray, optional
        Part eigenvalues (RPMR regulariser weights). None: Weyl's law ``λ_l ∝ l``.
    fixed : ((s,) int64 ndarray, (s,) int64 ndarray), optional
        Fixed points (pins): these part vertices always map to these full vertices, and they
        weigh :data:`spfc_core.pins.FIT_WEIGHT` mean vertex masses in the fit of ``C``.

    Returns
    -------
    ZoomOutResult
    """
    return ZoomOut(config)(
        evecs_part,
        mass_part,
        evecs_full,
        mass_full,
        init_p2p=init_p2p,
        init_C=init_C,
        r=r,
        k=k,
        target_mask=target_mask,
        callback=callback,
        cancel=cancel,
        evals_part=evals_part,
        fixed=fixed,
    )
