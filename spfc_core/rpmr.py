"""Regularized point-wise map recovery (RPMR): EM alignment of spectral embeddings.

Model (Rodolà, Moeller, Cremers 2015/2017, built on coherent point drift; written from the
mathematics, as no public implementation exists — docs/method-notes.md, "RPMR"):

* Gaussian centroids ``t_m = s_m + v_m`` at the *source* points (the part), isotropic variance
  ``σ²``, equal mixing weights; the *target* points (the full shape) are the data. A uniform
  outlier component with weight ``w`` absorbs target points without a counterpart (the rest of
  the full shape).
* The displacement field is band-limited and Tikhonov-regularised in the source's spectral
  domain: ``V = Φ̂ Θ`` with ``Φ̂`` the first ``k_r`` Laplace–Beltrami eigenvectors of the source
  (each column scaled to unit Euclidean norm on the fitted points) and the penalty
  ``ρ/2 Σ_l λ̃_l ||Θ_l||²``, ``λ̃_l = λ_l / λ_max`` (the constant mode, a translation, is free).
* E-step (truncated, a documented approximation): for every target point only its ``knn``
  nearest centroids get a posterior; the others are treated as exactly 0. This is accurate once
  ``σ`` is below the ``knn``-th neighbour distance, which the local initialisation of ``σ²``
  below ensures. Posteriors are normalised per target point, with the outlier constant
  ``c = w/(1−w) · (M/N) · (2πσ²)^{d/2} / V``; ``V`` is the entropy volume ``(2πe s²)^{d/2}`` of
  the target (``s²`` its mean per-coordinate variance), so a target point becomes an outlier when
  its squared distance exceeds about ``d σ² log(e s²/σ²)``.
* M-step: the penalty is measured in units of the noise, ``ρ/(2σ²) · (N_P/M) Σ_l λ̃_l ||Θ_l||²``
  (a Gaussian prior on ``Θ_l`` with variance ``∝ σ²/(ρ λ̃_l)``), so its weight relative to the
  data term does not fade as ``σ²`` shrinks — with CPD's ``ρσ²`` weighting the regulariser
  vanished after a few iterations on SHREC'16 embeddings and the part was dragged onto
  unmatched full-shape points. Minimising gives the ``k_r x k_r`` system
  ``(Φ̂ᵀ diag(P1) Φ̂ + ρ (N_P/M) diag(λ̃)) Θ = Φ̂ᵀ (P Y − diag(P1) S)``; then
  ``σ² = Σ P_mn ||y_n − t_m||² / (N_P d)`` is re-estimated every iteration (as in CPD),
  starting from the median squared distance of a source point to its nearest target over ``d``.
* Scale: both point sets are centred and scaled by the source's RMS radius first (as CPD
  normalises its inputs), so ``ρ`` is dimensionless and the result does not depend on the
  shapes' units or the eigenvectors' normalisation.
* Speed: the EM runs on at most ``n_samples`` random source points and the same fraction of the
  target; the fitted field ``Φ̂ Θ`` is band-limited, hence defined on *all* source points, which
  are then moved and assigned.
* Assignment: nearest target point of every aligned source point.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .errors import Cancelled, InputError
from .knn import BACKENDS, nearest_neighbors
from .validation import CheckedConfig, Rule, choice, integer, optional, real

log = logging.getLogger(__name__)


@dataclass
class RPMRConfig(CheckedConfig):
    """Parameters of :func:`rpmr_align`.

    Attributes
    ----------
    w : float
        Outlier weight in [0, 1): prior fraction of target points without a counterpart.
    rho : float
        Tikhonov weight (dimensionless, see the module notes). Larger = smoother displacement.
    max_iter : int
        Maximum EM iterations.
    tol : float
        Stop when the relative change of ``σ²`` falls below ``tol``.
    knn : int
        Centroids per target point in the truncated E-step.
    knn_every : int
        The candidate lists are recomputed every ``knn_every`` iterations; in between, exact
        distances to the current candidates are used (centroids move smoothly).
    n_samples : int or None
        Maximum number of source points the EM is fitted on (None = all).
    seed : int
        Seed of the subsampling.
    backend : str
        Nearest-neighbour backend, see :func:`spfc_core.knn.nearest_neighbors`.
    """

    w: float = 0.1
    rho: float = 0.1
    max_iter: int = 30
    tol: float = 1e-4
    knn: int = 16
    knn_every: int = 4
    n_samples: int | None = 2000
    seed: int = 0
    backend: str = "auto"

    RULES: ClassVar[dict[str, Rule]] = {
        "w": real(0.0, 1.0, hi_open=True),
        "rho": real(0.0),
        "max_iter": integer(0),
        "tol": real(0.0),
        "knn": integer(1),
        "knn_every": integer(1),
        "n_samples": optional(integer(1), "all points"),
        "seed": integer(0),
        "backend": choice(*BACKENDS),
    }


@dataclass
class RPMRInfo:
    """Diagnostics of one :func:`rpmr_align` call."""

    n_iter: int
    sigma2: float
    n_inliers: float
    theta: NDArray


def _check_inputs(source, target, evecs_source, evals_source, config):
    s = np.asarray(source, dtype=np.float64)
    t = np.asarray(target, dtype=np.float64)
    ev = np.asarray(evecs_source, dtype=np.float64)
    la = np.asarray(evals_source, dtype=np.float64).ravel()
    if s.ndim != 2 or t.ndim != 2 or s.shape[1] != t.shape[1]:
        raise InputError(
            "rpmr_align",
            f"source (n_s, d) and target (n_t, d) must share d; got {s.shape} and {t.shape}",
        )
    if ev.ndim != 2 or ev.shape[0] != s.shape[0]:
        raise InputError(
            "rpmr_align", f"evecs_source must be (n_s, k_r) = ({s.shape[0]}, k_r), got {ev.shape}"
        )
    if la.shape[0] != ev.shape[1]:
        raise InputError(
            "rpmr_align", f"evals_source must be (k_r,) = ({ev.shape[1]},), got {la.shape}"
        )
    config.check()  # fields may have been assigned since construction
    for name, a in (("source", s), ("target", t), ("evecs_source", ev), ("evals_source", la)):
        if not np.isfinite(a).all():
            raise InputError("rpmr_align", f"{name} contains NaN or inf")
    return s, t, ev, la


def rpmr_align(
    source: NDArray,
    target: NDArray,
    evecs_source: NDArray,
    evals_source: NDArray,
    config: RPMRConfig | None = None,
    cancel: Callable[[], bool] | None = None,
    return_info: bool = False,
) -> tuple[NDArray[np.int64], NDArray[np.float64]] | tuple[NDArray, NDArray, RPMRInfo]:
    """Align source points to target points by regularised EM and assign them.

    Parameters
    ----------
    source : (n_s, d) ndarray
        Source points (the part's spectral embedding, Gaussian centroids).
    target : (n_t, d) ndarray
        Target points (the full shape's embedding, the data; may contain outliers).
    evecs_source : (n_s, k_r) ndarray
        Low-frequency basis on the source in which the displacement lives (Laplace–Beltrami
        eigenvectors of the part, any column normalisation).
    evals_source : (k_r,) ndarray
        Their eigenvalues (ascending, ``>= 0``); only ratios matter.
    config : RPMRConfig, optional
    cancel : callable, optional
        Polled every EM iteration; when it returns True, :class:`Cancelled` is raised.
    return_info : bool
        Also return an :class:`RPMRInfo`.

    Returns
    -------
    assignment : (n_s,) int64 ndarray
        Target index of every source point (nearest target to the aligned source point).
    aligned : (n_s, d) ndarray
        Aligned source points, in the input units.
    info : RPMRInfo, only if ``return_info``
    """
    cfg = config or RPMRConfig()
    s, t, ev, la = _check_inputs(source, target, evecs_source, evals_source, cfg)
    n_s, d = s.shape
    n_t = t.shape[0]
    # ---- normalisation (scale safety) -----------------------------------------------------
    center = s.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((s - center) ** 2, axis=1))))
    if scale <= 0:
        scale = 1.0
    S_all = (s - center) / scale
    Y_all = (t - center) / scale
    # ---- subsampling ----------------------------------------------------------------------
    rng = np.random.default_rng(cfg.seed)
    if cfg.n_samples is not None and n_s > cfg.n_samples:
        frac = cfg.n_samples / n_s
        si = np.sort(rng.choice(n_s, cfg.n_samples, replace=False))
        nt_s = max(1, min(n_t, int(round(frac * n_t))))
        ti = np.sort(rng.choice(n_t, nt_s, replace=False))
    else:
        si = np.arange(n_s)
        ti = np.arange(n_t)
    S = S_all[si]
    Y = Y_all[ti]
    M, N = len(si), len(ti)
    colscale = np.sqrt(np.mean(ev[si] ** 2, axis=0)) * np.sqrt(M)
    colscale[colscale <= 0] = 1.0
    B = ev[si] / colscale  # unit Euclidean columns on the fitted points
    lam = np.clip(la, 0.0, None)
    lam_t = lam / lam.max() if lam.max() > 0 else lam
    kk = min(cfg.knn, M)
    # ---- EM -------------------------------------------------------------------------------
    s2_t = float(np.mean(np.var(Y, axis=0)))
    log_vol = 0.5 * d * np.log(2 * np.pi * np.e * max(s2_t, 1e-300))
    log_w = np.log(cfg.w / (1 - cfg.w)) if cfg.w > 0 else -np.inf
    theta = np.zeros((B.shape[1], d))
    T = S.copy()
    nbr, d2 = nearest_neighbors(Y, T, k=kk, backend=cfg.backend, return_distances=True)
    nbr = nbr.reshape(N, kk)
    d2 = d2.reshape(N, kk)
    # Robust local start: median squared distance of a source point to its nearest target
    # (target points without counterpart do not inflate it).
    _, d2_src = nearest_neighbors(S, Y, k=1, backend=cfg.backend, return_distances=True)
    sigma2 = max(float(np.median(d2_src)) / d, 1e-12)
    n_p = float(N)
    it = 0
    for it in range(1, cfg.max_iter + 1):
        if cancel is not None and cancel():
            raise Cancelled("rpmr_align cancelled")
        # E-step (truncated)
        logits = -d2 / (2 * sigma2)
        log_c = log_w + np.log(M / N) + 0.5 * d * np.log(2 * np.pi * sigma2) - log_vol
        mx = np.maximum(logits.max(axis=1), log_c)
        den = np.exp(logits - mx[:, None]).sum(axis=1) + np.exp(log_c - mx)
        P = np.exp(logits - mx[:, None]) / den[:, None]  # (N, kk)
        Pm = sp.csr_matrix((P.ravel(), (nbr.ravel(), np.repeat(np.arange(N), kk))), shape=(M, N))
        P1 = np.asarray(Pm.sum(axis=1)).ravel()
        n_p = float(P1.sum())
        if n_p <= 1e-12:
            log.debug("rpmr: all target points are outliers at iteration %d", it)
            break
        PY = Pm @ Y
        # M-step
        A = B.T @ (P1[:, None] * B) + cfg.rho * (n_p / M) * np.diag(lam_t)
        A[np.diag_indices_from(A)] += 1e-10 * max(np.trace(A), 1e-300) / len(A)
        rhs = B.T @ (PY - P1[:, None] * S)
        theta = np.linalg.solve(A, rhs)
        T = S + B @ theta
        diff = Y[:, None, :] - T[nbr]
        new_s2 = float(np.einsum("nk,nkd,nkd->", P, diff, diff)) / (n_p * d)
        new_s2 = max(new_s2, 1e-12)
        rel = abs(new_s2 - sigma2) / sigma2
        sigma2 = new_s2
        if rel < cfg.tol:
            break
        if it % max(1, cfg.knn_every) == 0:
            nbr, d2 = nearest_neighbors(Y, T, k=kk, backend=cfg.backend, return_distances=True)
            nbr = nbr.reshape(N, kk)
            d2 = d2.reshape(N, kk)
        else:
            d2 = np.einsum("nkd,nkd->nk", diff, diff)
    # ---- apply the band-limited field to all source points --------------------------------
    aligned_n = S_all + (ev / colscale) @ theta
    assignment = nearest_neighbors(aligned_n, Y_all, k=1, backend=cfg.backend)
    aligned = aligned_n * scale + center
    log.debug(
        "rpmr: %d iterations, sigma2 %.3g (normalised), %.0f inliers of %d", it, sigma2, n_p, N
    )
    if return_info:
        return assignment, aligned, RPMRInfo(it, sigma2, n_p, theta)
    return assignment, aligned
