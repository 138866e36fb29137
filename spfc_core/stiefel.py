"""A small Riemannian conjugate-gradient solver on the Stiefel manifold St(k, r).

St(k, r) = {Q in R^{k x r} : Q^T Q = I_r} with the metric inherited from R^{k x r}
(the "embedded" metric). The tools here are what the FSPM Q-step needs and nothing more:

* tangent projection  ``P_Q(G) = G - Q sym(Q^T G)``, which turns a Euclidean gradient into the
  Riemannian one and doubles as vector transport (projection onto the new tangent space);
* QR retraction  ``R_Q(V) = qf(Q + V)`` with the signs of ``diag(R)`` made positive (so the
  retraction is smooth and ``R_Q(0) = Q``);
* :func:`minimize`: nonlinear conjugate gradient (Hestenes–Stiefel+ by default, Polak–Ribière+
  as an option) with Armijo backtracking; the initial trial step is the previous accepted step
  doubled (and is returned, so warm-started re-solves keep it). The direction is reset to the
  negative gradient whenever it is not a descent direction.

Why an own solver rather than pymanopt 2.2.1 (``ConjugateGradient``, HS beta, backtracking):
on the first MADMM Q-step of SHREC'16 cuts (SHOT, k = 90; ``bench_dataterm.py --solver-compare``)
both need the same number of iterations (on a doubling grid) to reach an optimality gap of 1e-2
or 1e-3 of ``f(Q0) - f*``, and the own solver takes 1.4–1.8x less CPU time (dog/3, r = 27:
0.41 s vs 0.72 s at 1e-2, 1.70 s vs 2.70 s at 1e-3; david/3, r = 51: 1.42 s vs 1.95 s; horse/3,
r = 47: 1.28 s vs 1.83 s). It also warm-starts the step length across MADMM iterations, polls a
cancel flag every iteration and keeps pymanopt out of the core.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import Cancelled, InputError

FloatArray = NDArray[np.float64]


def sym(a: FloatArray) -> FloatArray:
    """Symmetric part ``(a + a^T) / 2`` of a square matrix."""
    return 0.5 * (a + a.T)


def project(q: FloatArray, g: FloatArray) -> FloatArray:
    """Project ``g`` onto the tangent space of St(k, r) at ``q``.

    Parameters
    ----------
    q : (k, r) ndarray
        Point on the manifold.
    g : (k, r) ndarray
        Ambient vector (e.g. a Euclidean gradient).

    Returns
    -------
    (k, r) ndarray
        ``g - q sym(q^T g)``.
    """
    return g - q @ sym(q.T @ g)


def retract(q: FloatArray, v: FloatArray) -> FloatArray:
    """QR retraction ``qf(q + v)`` with a positive diagonal of the R factor.

    Parameters
    ----------
    q : (k, r) ndarray
    v : (k, r) ndarray
        Tangent vector at ``q``.

    Returns
    -------
    (k, r) ndarray
        A point on St(k, r).
    """
    qq, rr = np.linalg.qr(q + v)
    s = np.sign(np.diag(rr))
    s[s == 0] = 1.0
    return qq * s[None, :]


def orthonormality_error(q: FloatArray) -> float:
    """``||q^T q - I||_F``."""
    return float(np.linalg.norm(q.T @ q - np.eye(q.shape[1])))


def random_point(k: int, r: int, rng: np.random.Generator | None = None) -> FloatArray:
    """A random point of St(k, r) (QR of a Gaussian matrix)."""
    rng = np.random.default_rng() if rng is None else rng
    return retract(np.zeros((k, r)), rng.standard_normal((k, r)))


@dataclass
class StiefelResult:
    """Result of :func:`minimize`.

    Attributes
    ----------
    q : (k, r) ndarray
        Final point.
    cost : float
        Cost at ``q``.
    grad_norm : float
        Norm of the Riemannian gradient at ``q``.
    n_iter : int
        Accepted iterations.
    step : float
        Last accepted step length (a good initial step for a warm-started re-solve).
    converged : bool
        True when a stopping tolerance (not the iteration limit) ended the run.
    """

    q: FloatArray
    cost: float
    grad_norm: float
    n_iter: int
    step: float
    converged: bool


def minimize(
    cost: Callable[[FloatArray], float],
    egrad: Callable[[FloatArray], FloatArray],
    q0: FloatArray,
    max_iter: int = 100,
    gtol: float = 1e-8,
    ftol: float = 0.0,
    step0: float | None = None,
    armijo: float = 1e-4,
    shrink: float = 0.5,
    max_backtracks: int = 40,
    callback: Callable[[int, float, float], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    beta_rule: str = "hs",
    init: str = "double",
) -> StiefelResult:
    """Riemannian conjugate gradient on St(k, r).

    Parameters
    ----------
    cost : callable
        ``cost(q) -> float`` for ``q`` of shape (k, r).
    egrad : callable
        ``egrad(q) -> (k, r) ndarray``, the Euclidean gradient.
    q0 : (k, r) ndarray
        Start point; re-orthonormalised by QR if it is not on the manifold to 1e-10.
    max_iter : int
        Maximum accepted iterations.
    gtol : float
        Stop when the Riemannian gradient norm falls below ``gtol``.
    ftol : float
        Stop when the relative decrease of the cost in one iteration is below ``ftol``
        (0 disables the test).
    step0 : float, optional
        Initial trial step; default ``1 / ||grad||``.
    armijo, shrink, max_backtracks : float, float, int
        Backtracking line search parameters (sufficient decrease constant, step factor, limit).
    callback : callable, optional
        ``callback(iteration, cost, grad_norm)`` after every accepted iteration.
    cancel : callable, optional
        Checked once per iteration; raises :class:`~spfc_core.errors.Cancelled` when true.
    beta_rule : {"hs", "pr"}
        Hestenes–Stiefel+ or Polak–Ribière+ (both clipped at 0).
    init : {"double", "quad"}
        Initial trial step: previous step × 2, or from the last decrease (quadratic model).

    Returns
    -------
    StiefelResult
    """
    q = np.array(q0, dtype=np.float64)
    if q.ndim != 2 or q.shape[0] < q.shape[1]:
        raise InputError("q0", f"expected a (k, r) matrix with k >= r, got shape {q.shape}")
    if orthonormality_error(q) > 1e-10:
        q = retract(q, np.zeros_like(q))
    f = float(cost(q))
    g = project(q, egrad(q))
    gg = float(np.vdot(g, g))
    d = -g
    t = step0 if step0 is not None and step0 > 0 else 1.0 / max(np.sqrt(gg), 1e-300)
    f_prev: float | None = None
    it = 0
    converged = False
    while it < max_iter:
        if cancel is not None and cancel():
            raise Cancelled("Stiefel conjugate gradient cancelled")
        if np.sqrt(gg) <= gtol:
            converged = True
            break
        slope = float(np.vdot(g, d))
        if slope >= 0.0:
            d = -g
            slope = -gg
        if init == "quad" and f_prev is not None and f_prev > f:
            # Initial step from the last decrease (a quadratic model of the cost along d that
            # predicts the same decrease as the previous iteration), times 2 ("optimism").
            t = 4.0 * (f_prev - f) / -slope
        # Backtracking (Armijo) from the adaptive initial step.
        accepted = False
        for _ in range(max_backtracks):
            qn = retract(q, t * d)
            fn = float(cost(qn))
            if fn <= f + armijo * t * slope:
                accepted = True
                break
            t *= shrink
        if not accepted:
            if np.array_equal(d, -g):
                converged = True  # no decrease possible along -grad at machine precision
                break
            d = -g  # restart with steepest descent
            continue
        gn = project(qn, egrad(qn))
        gt = project(qn, g)
        dt = project(qn, d)
        y = gn - gt
        if beta_rule == "hs":
            den = float(np.vdot(dt, y))
            beta = max(0.0, float(np.vdot(gn, y)) / den) if den > 1e-300 else 0.0
        else:
            beta = max(0.0, float(np.vdot(gn, y)) / max(gg, 1e-300))
        d = -gn + beta * dt
        rel = (f - fn) / max(abs(f), 1e-300)
        f_prev = f
        q, f, g = qn, fn, gn
        if init == "double":
            t *= 2.0
        gg = float(np.vdot(g, g))
        it += 1
        if callback is not None:
            callback(it, f, float(np.sqrt(gg)))
        if ftol > 0.0 and rel < ftol:
            converged = True
            break
    return StiefelResult(
        q=q, cost=f, grad_norm=float(np.sqrt(gg)), n_iter=it, step=t, converged=converged
    )


class CancelCheck:
    """Rate-limited wrapper around a cancel flag that raises :class:`Cancelled`.

    Parameters
    ----------
    cancel : callable or None
        ``cancel() -> bool``.
    what : str
        Name of the computation, used in the exception message.
    """

    def __init__(self, cancel: Callable[[], bool] | None, what: str = "computation"):
        self.cancel = cancel
        self.what = what
        self.t0 = time.perf_counter()

    def __call__(self) -> bool:
        if self.cancel is not None and self.cancel():
            raise Cancelled(f"{self.what} cancelled")
        return False

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.t0
