"""The Q-step of Algorithm 1: the FSPM data term minimised over St(k, r) by MADMM.

MADMM (Kovnatsky et al.): split ``Z = W A - Q^T B``; scaled augmented Lagrangian
``off(Q^T Λ Q) + α ||Z||_{2,1} + ρ/2 ||W A - Q^T B - Z + U||_F²``; Q-step = a few warm-started
Riemannian CG iterations (:mod:`spfc_core.stiefel`), Z-step = column group shrinkage, U-step =
dual ascent, ρ by residual balancing (Boyd et al. 2011, §3.4.1). MADMM is not monotone; the
returned Q is the iterate with the lowest true energy. Energies are in the normalised units of
:mod:`spfc_core.dataterm`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from . import stiefel
from .dataterm import (
    DEFAULT_ALPHA,
    FloatArray,
    _as2d,
    _check_r,
    _l21,
    _offdiag,
    coefficient_scale,
    normalized_evals,
    off_energy,
)
from .validation import CheckedConfig, Rule, flag, integer, real

log = logging.getLogger(__name__)


class QStepObjective:
    """Smooth MADMM Q-step objective ``off(Q^T Λ Q) + ρ/2 ||T - Q^T B||_F²`` on St(k, r).

    ``T = W A - Z + U`` (r, d) is fixed during a Q-step. Gradient (Euclidean)::

        ∇ = 4 Λ Q offdiag(Q^T Λ Q) + ρ (B B^T Q - B T^T)

    (the first term because ``Q^T Λ Q`` is symmetric, the second is ``-ρ B (T - Q^T B)^T``).

    Parameters
    ----------
    lam : (k,) ndarray
        Normalised eigenvalues.
    b : (k, d) ndarray
        Normalised full coefficients.
    t : (r, d) ndarray
        Target.
    rho : float
    """

    def __init__(self, lam: FloatArray, b: FloatArray, t: FloatArray, rho: float):
        self.lam = lam
        self.rho = float(rho)
        # ||T - Q^T B||^2 = ||T||^2 - 2 <Q, B T^T> + <Q, B B^T Q>: k x k and k x r products only,
        # independent of the descriptor dimension d.
        self.bbt = b @ b.T
        self.btt = b @ t.T
        self.tt = float(np.sum(t * t))
        self._key: FloatArray | None = None
        self._kq: FloatArray | None = None
        self._lq: FloatArray | None = None

    def _products(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        if self._key is not q:
            self._key, self._kq, self._lq = q, self.bbt @ q, self.lam[:, None] * q
        return self._kq, self._lq

    def cost(self, q: FloatArray) -> float:
        kq, lq = self._products(q)
        m = q.T @ lq
        off = float(np.sum(m * m) - np.sum(np.diag(m) ** 2))
        quad = self.tt - 2.0 * float(np.vdot(q, self.btt)) + float(np.vdot(q, kq))
        return off + 0.5 * self.rho * max(quad, 0.0)

    def egrad(self, q: FloatArray) -> FloatArray:
        kq, lq = self._products(q)
        m = q.T @ lq
        return 4.0 * lq @ _offdiag(m) + self.rho * (kq - self.btt)


def shrink_columns(t: NDArray, c: float) -> FloatArray:
    """Proximal operator of ``c ||·||_{2,1}`` (column group soft-thresholding).

    ``Z_j = max(0, 1 - c / ||t_j||) t_j`` for every column ``j`` (zero columns stay zero).

    Parameters
    ----------
    t : (r, d) ndarray
    c : float
        Threshold (``α / ρ`` in MADMM), >= 0.

    Returns
    -------
    (r, d) ndarray
    """
    t = np.asarray(t, dtype=np.float64)
    nrm = np.linalg.norm(t, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        fac = np.where(nrm > 0, np.maximum(0.0, 1.0 - c / nrm), 0.0)
    return t * fac[None, :]


# --------------------------------------------------------------------------------------------
# MADMM
# --------------------------------------------------------------------------------------------


@dataclass
class DataTermConfig(CheckedConfig):
    """Parameters of the Q-step (MADMM) solver.

    Attributes
    ----------
    alpha : float
        Weight of the L2,1 data term (normalised units, see module notes).
    rho0 : float
        Initial penalty ρ (adapted by residual balancing when ``adapt_rho``).
    max_outer : int
        Maximum MADMM iterations.
    inner_iters : int
        Riemannian CG iterations per Q-step (warm-started).
    tol : float
        Relative primal/dual residual tolerance (Boyd's ε_rel; ε_abs = 1e-3 ε_rel · ||W A||_F).
    adapt_rho : bool
        Residual balancing: primal > 10 dual → ρ ×2, U /2; dual > 10 primal → ρ /2, U ×2.
    balance_factor : float
        The "10" above.
    min_outer : int
        Iterations before the stopping tests are used.
    energy_tol, patience : float, int
        Also stop when the best true energy improved by less than ``energy_tol`` (relative) over
        the last ``patience`` outer iterations (0 disables): MADMM's residuals decay slowly once
        the L2,1 columns are near zero while the energy no longer moves.
    """

    alpha: float = DEFAULT_ALPHA
    rho0: float = 1.0
    max_outer: int = 200
    inner_iters: int = 10
    tol: float = 1e-4
    adapt_rho: bool = True
    balance_factor: float = 10.0
    min_outer: int = 5
    energy_tol: float = 1e-3
    patience: int = 20

    RULES: ClassVar[dict[str, Rule]] = {
        "alpha": real(0.0),
        "rho0": real(0.0, lo_open=True),
        "max_outer": integer(1),
        "inner_iters": integer(1),
        "tol": real(0.0, lo_open=True),
        "adapt_rho": flag(),
        "balance_factor": real(1.0),
        "min_outer": integer(0),
        "energy_tol": real(0.0),
        "patience": integer(0),
    }


@dataclass
class QSolution:
    """Result of :func:`solve_q`.

    Attributes
    ----------
    Q : (k, r) ndarray
        Lowest-energy iterate (on St(k, r)).
    energy_history : list of float
        True energy ``α ||W A - Q^T B||_{2,1} + off(Q^T Λ Q)`` after every outer iteration
        (normalised units); index 0 is the start point.
    n_iter : int
        Outer iterations run.
    rho : float
        Final penalty.
    converged : bool
        True when a tolerance (not ``max_outer``) stopped the run.
    energy : float
        Energy of ``Q``.
    primal, dual : float
        Last primal and dual residuals.
    inner_total : int
        Riemannian CG iterations in all Q-steps.
    elapsed : float
        Wall seconds.
    stop_reason : str
        ``"residuals"``, ``"energy"`` or ``"max_outer"``.
    """

    Q: FloatArray
    energy_history: list[float]
    n_iter: int
    rho: float
    converged: bool = False
    energy: float = float("nan")
    primal: float = float("nan")
    dual: float = float("nan")
    inner_total: int = 0
    elapsed: float = 0.0
    stop_reason: str = ""


def solve_q(
    a: NDArray,
    b: NDArray,
    evals_full: NDArray,
    r: int,
    config: DataTermConfig | None = None,
    Q0: NDArray | None = None,
    callback: Callable[[dict], None] | None = None,
    cancel: Callable[[], bool] | None = None,
) -> QSolution:
    """Minimise ``α ||W A - Q^T B||_{2,1} + off(Q^T Λ Q)`` over St(k, r) by MADMM.

    Parameters
    ----------
    a : (k, d) ndarray
        Raw part coefficients ``Phi_X^T S_X F`` (see :func:`part_coefficients`).
    b : (k, d) ndarray
        Raw full coefficients ``Phi_Y^T S_Y diag(η) G`` (see :func:`full_coefficients`).
    evals_full : (>= k,) ndarray
        Full-shape eigenvalues (first k used, normalised by their maximum).
    r : int
        Rank, e.g. from :func:`estimate_rank`.
    config : DataTermConfig, optional
    Q0 : (k, r) ndarray, optional
        Warm start; default ``[I_r; 0]``.
    callback : callable, optional
        Called with a snapshot dict after every inner CG iteration
        (``stage="q_inner"``) and every outer iteration (``stage="q_outer"``); keys
        ``stage, iteration, outer, energy / energies, primal, dual, rho, elapsed``.
        Iteration numbers increase within each stage.
    cancel : callable, optional
        Polled after every inner iteration (each well under 0.2 s); raises
        :class:`~spfc_core.errors.Cancelled`.

    Returns
    -------
    QSolution
    """
    cfg = config or DataTermConfig()
    a = _as2d("A", a, (None, None))
    k, d = a.shape
    r = _check_r(r, k)
    b = _as2d("B", b, (k, d))
    lam = normalized_evals(evals_full, k)
    s = coefficient_scale(a)
    wa = a[:r] / s
    bn = b / s
    if Q0 is None:
        q = np.eye(k, r)
    else:
        q = _as2d("Q0", Q0, (k, r))
        if stiefel.orthonormality_error(q) > 1e-10:
            q = stiefel.retract(q, np.zeros_like(q))
    alpha = float(cfg.alpha)
    t0 = time.perf_counter()
    check = stiefel.CancelCheck(cancel, "data-term Q-step")

    def energies(qq: FloatArray) -> tuple[float, float, FloatArray]:
        v = wa - qq.T @ bn
        return alpha * _l21(v), off_energy(qq, lam), v

    e_data, e_off, v = energies(q)
    history = [e_data + e_off]
    best_q, best_e = q.copy(), history[0]
    z = shrink_columns(v, alpha / cfg.rho0)
    u = np.zeros_like(z)
    rho = float(cfg.rho0)
    wa_norm = float(np.linalg.norm(wa))
    eps_abs = 1e-3 * cfg.tol * max(wa_norm, 1e-300)
    step = None
    inner_count = 0
    converged = False
    stop_reason = "max_outer"
    primal = dual = float("nan")
    n_iter = 0
    for it in range(1, cfg.max_outer + 1):
        check()
        obj = QStepObjective(lam, bn, wa - z + u, rho)

        def inner_cb(i: int, f: float, gn: float, _it: int = it, _rho: float = rho) -> None:
            nonlocal inner_count
            inner_count += 1
            if callback is not None:
                callback(
                    {
                        "stage": "q_inner",
                        "iteration": inner_count,
                        "outer": _it,
                        "energy": f,
                        "grad_norm": gn,
                        "rho": _rho,
                        "elapsed": time.perf_counter() - t0,
                    }
                )

        res = stiefel.minimize(
            obj.cost,
            obj.egrad,
            q,
            max_iter=cfg.inner_iters,
            gtol=1e-12,
            step0=step,
            callback=inner_cb,
            cancel=check,
        )
        q, step = res.q, res.step
        e_data, e_off, v = energies(q)
        z_old = z
        z = shrink_columns(v + u, alpha / rho)
        u = u + v - z
        primal = float(np.linalg.norm(v - z))
        dual = rho * float(np.linalg.norm(z - z_old))
        e = e_data + e_off
        history.append(e)
        if e < best_e:
            best_q, best_e = q.copy(), e
        n_iter = it
        if callback is not None:
            callback(
                {
                    "stage": "q_outer",
                    "iteration": it,
                    "outer": it,
                    "energies": {"total": e, "data": e_data, "off": e_off},
                    "energy": e,
                    "primal": primal,
                    "dual": dual,
                    "rho": rho,
                    "elapsed": time.perf_counter() - t0,
                }
            )
        eps_pri = eps_abs + cfg.tol * max(float(np.linalg.norm(v)), float(np.linalg.norm(z)))
        eps_dual = rho * (eps_abs + cfg.tol * float(np.linalg.norm(u)))
        if it >= cfg.min_outer and primal <= eps_pri and dual <= eps_dual:
            converged = True
            stop_reason = "residuals"
            break
        if (
            cfg.patience > 0
            and cfg.energy_tol > 0
            and it >= max(cfg.min_outer, cfg.patience)
            and min(history[: it - cfg.patience + 1]) - best_e
            < cfg.energy_tol * abs(min(history[: it - cfg.patience + 1]))
        ):
            converged = True
            stop_reason = "energy"
            break
        if cfg.adapt_rho:
            if primal > cfg.balance_factor * dual:
                rho *= 2.0
                u *= 0.5
            elif dual > cfg.balance_factor * primal:
                rho *= 0.5
                u *= 2.0
    elapsed = time.perf_counter() - t0
    log.debug(
        "solve_q: k=%d r=%d d=%d, %d outer / %d inner iterations, E %.4g -> %.4g, %.3f s",
        k,
        r,
        d,
        n_iter,
        inner_count,
        history[0],
        best_e,
        elapsed,
    )
    return QSolution(
        Q=best_q,
        energy_history=history,
        n_iter=n_iter,
        rho=rho,
        converged=converged,
        energy=best_e,
        primal=primal,
        dual=dual,
        inner_total=inner_count,
        elapsed=elapsed,
        stop_reason=stop_reason,
    )


__all__ = ["DataTermConfig", "QSolution", "QStepObjective", "shrink_columns", "solve_q"]
