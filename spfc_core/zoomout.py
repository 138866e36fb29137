"""Partial ZoomOut (part → full) with rectangular spectral growth, plain or regularized.

Conventions
-----------
X is the part (``n_x`` vertices, basis ``Φ_X``), Y the full shape (``n_y``, ``Φ_Y``); both
bases are mass-orthonormal Neumann eigenvectors (:meth:`spfc_core.Shape.eigenpairs`).

* The point map ``T : X → Y`` is an ``(n_x,)`` int64 array of Y vertex indices.
* The functional map ``C = C_{Y→X}`` is ``(k_part, k_full)``: it maps the coefficients ``b`` of
  a function ``f = Φ_Y b`` on the full shape to the coefficients ``a ≈ C b`` of its pull-back
  ``f ∘ T`` on the part. From a point map it is the mass-weighted projection
  ``C = Φ_X[:, :k_p]ᵀ S_X Φ_Y[T, :k_f]``. **This is the transpose of PFM/FSPM's convention**
  (their ``C`` maps part coefficients to full coefficients, ``k_full x k_part``); prefer
  starting from the recovered point map (``init_p2p``), as ``algorithms.md`` §7.4 recommends.
* Point-map recovery: ``T(i) = argmin_j ||Φ_X[i, :k_p] − (Φ_Y[:, :k_f] Cᵀ)[j]||``, i.e. for every
  part vertex the nearest full-shape row (partial → full is well-posed; full → part is not).
  With ``method="regularized"`` every ``rpmr_every``-th step recovers the map by RPMR instead
  (:func:`spfc_core.rpmr.rpmr_align`: the part rows are non-rigidly aligned to the full rows
  with an outlier component for unmatched full vertices; the displacement lives in the part's
  first ``rpmr_k`` eigenvectors).

Rectangular growth (``algorithms.md`` §7.3): ``k_part`` grows by ``step`` from ``k0`` to
``k_end`` and ``k_full = min(K_full, ceil(k_part · k / r))``, ``r`` being the estimated rank of
the partial functional map at size ``k`` (``r = #{λ_i(X) < λ_k(Y)}``, see :func:`estimate_rank`).
Square growth makes partial maps worse (``peer-baselines.md``).

Speed: growth steps run on an area-weighted subsample of the part's and the full shape's
vertices (``n_samples_part``, ``n_samples_full``; ``C`` is then the mass-weighted least-squares
fit on the samples, as in fast ZoomOut); the last ``n_final_full`` growth steps and
``n_extra_final`` extra iterations at the final size run at full resolution (measured on
SHREC'16 david_shape_2: a single full-resolution step at the end left 0.25 ×100 mean error vs
0.13 for full resolution throughout; 2 final + 2 extra full-resolution iterations reach 0.13).
Nearest neighbours use the certified float32 BLAS backend (:mod:`spfc_core.knn`). The callback
always receives the latest full-resolution point map.
"""

from __future__ import annotations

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
    """Parameters of :func:`zoomout`.

    Attributes
    ----------
    k0 : int
        Initial part size (the paper starts at 10 x 10).
    k_end : int or None
        Final part size; None = ``r`` (the estimated rank, so that ``k_full`` ends at ``k``).
    step : int
        Growth of ``k_part`` per step.
    method : {"regularized", "knn"}
        Point-map recovery: nearest neighbours only (default: measured at least as accurate and
        3x cheaper), or alternating with RPMR.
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
        ``|n|`` growth steps (before the extra final iterations). Default -1: on SHREC'16 cuts
        RPMR on every 2nd step was no more accurate than on the last growth step only, at
        about 3x the CPU (``benchmarks/bench_zoomout.py``).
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

    Returns
    -------
    (k_p, k_f) ndarray
    """
    if rows is None:
        return evecs_part.T @ (mass_part[:, None] * evecs_full[p2p])
    w = mass_part[rows]
    A = evecs_part[rows]
    G = A.T @ (w[:, None] * A)
    rhs = A.T @ (w[:, None] * evecs_full[p2p])
    return np.linalg.solve(G, rhs)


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
) -> ZoomOutResult:
    """Refine a part → full correspondence by partial (regularized) ZoomOut.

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

    Returns
    -------
    ZoomOutResult
    """
    cfg = config or ZoomOutConfig()
    t0 = time.perf_counter()
    ex, mx, ey, my, p2p, C, mask = _check(
        evecs_part, mass_part, evecs_full, mass_full, init_p2p, init_C, target_mask
    )
    n_x, n_y = ex.shape[0], ey.shape[0]
    targets = np.flatnonzero(mask) if mask is not None else np.arange(n_y)
    if cfg.method not in ("regularized", "knn"):
        raise InputError(
            "ZoomOutConfig.method", f"expected 'regularized' or 'knn', got {cfg.method!r}"
        )
    if cfg.step < 1 or cfg.k0 < 1:
        raise InputError("ZoomOutConfig", f"need k0 >= 1 and step >= 1, got {cfg.k0}, {cfg.step}")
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
    sizes = sizes + [sizes[-1]] * max(0, int(cfg.n_extra_final))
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
        rp_cfg = RPMRConfig(**{**rp_cfg.__dict__, "w": w})

    if cfg.sampling not in ("area", "random"):
        raise InputError(
            "ZoomOutConfig.sampling", f"expected 'area' or 'random', got {cfg.sampling!r}"
        )
    rng = np.random.default_rng(cfg.seed)

    def sample(pool: NDArray, mass: NDArray, n: int) -> NDArray:
        p = None
        if cfg.sampling == "area":
            p = mass[pool] / mass[pool].sum()
        return np.sort(rng.choice(pool, n, replace=False, p=p))

    xs = (
        sample(np.arange(n_x), mx, cfg.n_samples_part)
        if cfg.n_samples_part is not None and n_x > cfg.n_samples_part
        else None
    )
    ys = (
        sample(targets, my, cfg.n_samples_full)
        if cfg.n_samples_full is not None and len(targets) > cfg.n_samples_full
        else targets
    )
    n_final_full = max(1, int(cfg.n_final_full))

    def rpmr_at(i: int) -> bool:
        if cfg.method != "regularized" or cfg.rpmr_every < 1 or i >= n_grow:
            return False
        if cfg.rpmr_steps is not None:
            if cfg.rpmr_steps >= 0 and i >= cfg.rpmr_steps:
                return False
            if cfg.rpmr_steps < 0 and i < n_grow + cfg.rpmr_steps:
                return False
        return i % cfg.rpmr_every == cfg.rpmr_every - 1 or cfg.rpmr_every == 1

    def recover(
        Ck: NDArray, kp: int, kf: int, rows: NDArray | None, cand: NDArray, use_rpmr: bool
    ) -> NDArray:
        q = ex[:, :kp] if rows is None else ex[rows, :kp]
        db = ey[cand, :kf] @ Ck.T
        if use_rpmr:
            kr = min(cfg.rpmr_k, kp)
            basis = ex[:, :kr] if rows is None else ex[rows, :kr]
            idx, _ = rpmr_align(q, db, basis, lam[:kr], rp_cfg, cancel=cancel)
        else:
            # Query chunks keep the cancel latency of a full-resolution step short.
            chunk = max(256, _NN_CHUNK_ENTRIES // max(1, len(db)))
            idx = np.empty(len(q), dtype=np.int64)
            for s0 in range(0, len(q), chunk):
                if cancel is not None and cancel():
                    raise Cancelled("zoomout cancelled")
                idx[s0 : s0 + chunk] = nearest_neighbors(
                    q[s0 : s0 + chunk], db, k=1, backend=cfg.backend
                )
        return cand[idx]

    # Initial point map (full resolution).
    if p2p is None:
        kp0, kf0 = C.shape
        p2p = recover(C, kp0, kf0, None, targets, False)
    elif mask is not None and not mask[p2p].all():
        bad = ~mask[p2p]
        kp, kf = sizes[0]
        C0 = fit_C(ex[:, :kp], mx, ey[:, :kf], p2p)
        p2p = p2p.copy()
        p2p[bad] = recover(C0, kp, kf, np.flatnonzero(bad), targets, False)
    full_p2p = p2p.copy()
    full_step = -1
    cur = p2p  # map at the current resolution (all vertices or xs rows)
    cur_rows: NDArray | None = None
    history: list[tuple[int, int]] = []
    n_steps = len(sizes)
    for i, (kp, kf) in enumerate(sizes):
        if cancel is not None and cancel():
            raise Cancelled("zoomout cancelled")
        C = fit_C(ex[:, :kp], mx, ey[:, :kf], cur, cur_rows)
        use_rpmr = rpmr_at(i)
        full_res = (
            i >= n_grow - n_final_full
            or xs is None
            or (cfg.full_every > 0 and (i + 1) % cfg.full_every == 0)
        )
        if full_res:
            new = recover(C, kp, kf, None, targets, use_rpmr)
            # extra final iterations stop at the fixed point (same map ⇒ same C)
            converged = i >= n_grow and cur_rows is None and np.array_equal(new, cur)
            cur, cur_rows = new, None
            full_p2p, full_step = cur, i
        else:
            cur = recover(C, kp, kf, xs, ys, use_rpmr)
            cur_rows = xs
            converged = False
        history.append((kp, kf))
        if callback is not None:
            callback(
                {
                    "step": i,
                    "n_steps": n_steps,
                    "k_part": kp,
                    "k_full": kf,
                    "p2p": full_p2p.astype(np.int64, copy=True),
                    "p2p_step": full_step,
                    "method": "rpmr" if use_rpmr else "knn",
                    "elapsed": time.perf_counter() - t0,
                }
            )
        if converged:
            break
    kp, kf = sizes[-1]
    C = fit_C(ex[:, :kp], mx, ey[:, :kf], full_p2p)
    return ZoomOutResult(full_p2p.astype(np.int64), C, history, time.perf_counter() - t0)
