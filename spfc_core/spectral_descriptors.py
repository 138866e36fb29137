"""Spectral point descriptors: heat kernel signature (HKS) and wave kernel signature (WKS).

Both are computed from Laplace–Beltrami eigenpairs. For partial-to-full matching use the
**same** times / energies on both shapes, derived from the full shape's eigenvalues
(:func:`hks_times`, :func:`wks_energies`), and compute the shapes in common units
(:func:`spfc_core.mesh.normalize_together`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .errors import InputError

FloatArray = NDArray[np.float64]


def _check_eig(evals: NDArray, evecs: NDArray) -> tuple[FloatArray, FloatArray]:
    ev = np.asarray(evals, dtype=np.float64).reshape(-1)
    vec = np.asarray(evecs, dtype=np.float64)
    if vec.ndim != 2 or vec.shape[1] != ev.shape[0]:
        raise InputError(
            "evecs",
            f"must be an (n, k) array with k = len(evals) = {ev.shape[0]}, got shape {vec.shape}",
        )
    if not (np.isfinite(ev).all() and np.isfinite(vec).all()):
        raise InputError("evals/evecs", "contain NaN or inf")
    return ev, vec


def _positive_range(evals: FloatArray) -> tuple[float, float]:
    """First clearly non-zero and the largest eigenvalue."""
    lmax = float(np.max(evals))
    pos = evals[evals > 1e-9 * max(lmax, 1e-300)]
    if lmax <= 0 or len(pos) < 2:
        raise InputError(
            "evals", f"need at least 2 positive eigenvalues, got {len(pos)} (of {len(evals)})"
        )
    return float(pos.min()), lmax


def _unit_rows(x: FloatArray) -> FloatArray:
    nrm = np.linalg.norm(x, axis=1, keepdims=True)
    return np.divide(x, nrm, out=np.zeros_like(x), where=nrm > 0)


def hks_times(evals: NDArray, n_times: int = 16) -> FloatArray:
    """Log-spaced HKS times from ``4 ln 10 / lambda_max`` to ``4 ln 10 / lambda_2``.

    ``lambda_2`` is the first non-zero eigenvalue.

    Returns
    -------
    (n_times,) ndarray
    """
    ev = np.asarray(evals, dtype=np.float64).reshape(-1)
    if int(n_times) != n_times or n_times < 1:
        raise InputError("n_times", f"must be a positive integer, got {n_times!r}")
    l2, lmax = _positive_range(ev)
    c = 4.0 * np.log(10.0)
    return np.geomspace(c / lmax, c / l2, int(n_times))


def hks(
    evals: NDArray,
    evecs: NDArray,
    n_times: int = 16,
    times: NDArray | None = None,
    scaled: bool = True,
    unit_rows: bool = True,
) -> FloatArray:
    """Heat kernel signature ``sum_i exp(-lambda_i t) phi_i(x)^2``.

    Parameters
    ----------
    evals : (k,) ndarray
    evecs : (n, k) ndarray
        Mass-orthonormal eigenvectors.
    n_times : int
        Number of times when ``times`` is not given (see :func:`hks_times`).
    times : (t,) ndarray, optional
        Explicit times, e.g. ``hks_times(full_evals)`` for both a part and its full shape.
    scaled : bool
        Divide each time by the heat trace ``sum_i exp(-lambda_i t)`` (scale normalisation).
    unit_rows : bool
        Normalise every vertex's descriptor to unit L2 norm. With ``scaled`` and own-derived
        times this makes the descriptor exactly invariant to a global scaling of the shape.

    Returns
    -------
    (n, t) ndarray
    """
    ev, vec = _check_eig(evals, evecs)
    if times is None:
        t = hks_times(ev, n_times)
    else:
        t = np.asarray(times, dtype=np.float64).reshape(-1)
        if len(t) == 0 or not np.isfinite(t).all() or (t <= 0).any():
            raise InputError("times", "must be a non-empty array of positive finite times")
    ev = np.clip(ev, 0.0, None)
    kernel = np.exp(-np.outer(ev, t))  # (k, t)
    out = (vec**2) @ kernel
    if scaled:
        out = out / kernel.sum(axis=0)[None, :]
    return _unit_rows(out) if unit_rows else out


def wks_energies(
    evals: NDArray, n_energies: int = 100, variance: float = 6.0
) -> tuple[FloatArray, float]:
    """WKS log-energies and bandwidth (Aubry et al. 2011).

    Energies are ``n_energies`` equally spaced values from ``log lambda_2`` to
    ``log lambda_max``; ``sigma = variance * step``.

    Returns
    -------
    energies : (n_energies,) ndarray
    sigma : float
    """
    ev = np.asarray(evals, dtype=np.float64).reshape(-1)
    if int(n_energies) != n_energies or n_energies < 2:
        raise InputError("n_energies", f"must be an integer >= 2, got {n_energies!r}")
    if not np.isfinite(variance) or variance <= 0:
        raise InputError("variance", f"must be positive, got {variance!r}")
    l2, lmax = _positive_range(ev)
    e = np.linspace(np.log(l2), np.log(lmax), int(n_energies))
    return e, float(variance * (e[1] - e[0]))


def wks(
    evals: NDArray,
    evecs: NDArray,
    n_energies: int = 100,
    energies: NDArray | None = None,
    sigma: float | None = None,
    variance: float = 6.0,
    per_energy: bool = True,
    unit_rows: bool = True,
) -> FloatArray:
    """Wave kernel signature ``C_e sum_i phi_i(x)^2 exp(-(e - log lambda_i)^2 / (2 sigma^2))``.

    Parameters
    ----------
    evals : (k,) ndarray
    evecs : (n, k) ndarray
        Mass-orthonormal eigenvectors. Zero eigenvalues are ignored.
    n_energies : int
        Number of energies when ``energies`` is not given (see :func:`wks_energies`).
    energies : (e,) ndarray, optional
        Explicit log-energies, e.g. from ``wks_energies(full_evals)`` for a part and its full
        shape; then ``sigma`` should be given too (default: ``variance`` times their spacing).
    sigma : float, optional
    variance : float
        Aubry's rule ``sigma = variance * energy step``.
    per_energy : bool
        Normalise each energy by ``C_e = 1 / sum_i exp(-(e - log lambda_i)^2 / (2 sigma^2))``
        computed from **these** ``evals`` (Aubry et al.); energies with no eigenvalue nearby
        (sum below 1e-12) give a zero column.
    unit_rows : bool
        Normalise every vertex's descriptor to unit L2 norm (exact invariance to global scale
        with own-derived energies; removes the constant part/full area factor of ``C_e``).

    Returns
    -------
    (n, e) ndarray
    """
    ev, vec = _check_eig(evals, evecs)
    if energies is None:
        e, sig = wks_energies(ev, n_energies, variance)
        if sigma is not None:
            sig = float(sigma)
    else:
        e = np.asarray(energies, dtype=np.float64).reshape(-1)
        if len(e) == 0 or not np.isfinite(e).all():
            raise InputError("energies", "must be a non-empty array of finite log-energies")
        if sigma is None:
            if len(e) < 2:
                raise InputError("sigma", "must be given with a single energy")
            sig = float(variance * abs(e[1] - e[0]))
        else:
            sig = float(sigma)
    if not np.isfinite(sig) or sig <= 0:
        raise InputError("sigma", f"must be positive, got {sig!r}")
    pos = ev > 1e-9 * max(float(ev.max()), 1e-300)
    loge = np.log(ev[pos])
    g = np.exp(-((e[None, :] - loge[:, None]) ** 2) / (2.0 * sig**2))  # (k+, e)
    out = (vec[:, pos] ** 2) @ g
    if per_energy:
        tot = g.sum(axis=0)
        c = np.divide(1.0, tot, out=np.zeros_like(tot), where=tot > 1e-12)
        out = out * c[None, :]
    return _unit_rows(out) if unit_rows else out
