"""Stand-alone localisation of a part by R_part alone (L-BFGS on the indicator variable).

Not part of the matching pipeline: the solver combines R_part with the data and segmentation
terms (:mod:`spfc_core.solver`). This is the "Hamiltonian spectrum alignment" baseline —
find the region of the full shape whose Hamiltonian spectrum matches the part's Dirichlet
spectrum — used by ``benchmarks/bench_hamiltonian.py`` and to test R_part on its own. Multiple
starts come from bumps around farthest-point-sampled centres, as in that method.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize as so
from numpy.typing import NDArray

from .errors import InputError
from .hamiltonian import (
    HamiltonianConfig,
    PartRegularizer,
    ReducedHamiltonianBasis,
    _check_z,
)
from .mesh import Shape

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


def farthest_point_sampling(vertices: FloatArray, count: int, seed: int = 0) -> NDArray[np.int64]:
    """Euclidean farthest-point sampling.

    Parameters
    ----------
    vertices : (n, 3) ndarray
    count : int
    seed : int
        First sample index.

    Returns
    -------
    (count,) int64 ndarray
    """
    n = len(vertices)
    count = min(int(count), n)
    idx = np.empty(count, dtype=np.int64)
    idx[0] = seed
    d = np.linalg.norm(vertices - vertices[seed], axis=1)
    for i in range(1, count):
        idx[i] = int(np.argmax(d))
        d = np.minimum(d, np.linalg.norm(vertices - vertices[idx[i]], axis=1))
    return idx


def bump_starts(
    full: Shape,
    part_area: float,
    n_centres: int = 10,
    widths: Sequence[float] = (1.0, 2.0),
    amplitude: float = 2.0,
    both_signs: bool = True,
) -> list[FloatArray]:
    """Initial ``z`` from Gaussian bumps at FPS centres (Rampini et al. multistart).

    For centre ``c`` and width ``σ = w·sqrt(part_area)``,
    ``g = 1 - exp(-|x - c|^2 / (2σ^2))`` and ``z = amplitude·(1 - 2g)`` (η ≈ 1 near ``c``);
    with ``both_signs`` also ``-z`` (the part is the complement of a bump).

    Returns
    -------
    list of (n,) ndarray
    """
    if not part_area > 0:
        raise InputError("part_area", f"must be > 0, got {part_area}")
    centres = farthest_point_sampling(full.vertices, n_centres)
    out = []
    for c in centres:
        d2 = np.sum((full.vertices - full.vertices[c]) ** 2, axis=1)
        for w in widths:
            sig2 = (w * w) * part_area
            g = 1.0 - np.exp(-d2 / (2.0 * sig2))
            z = amplitude * (1.0 - 2.0 * g)
            out.append(z)
            if both_signs:
                out.append(-z)
    return out


@dataclass
class LocalizationResult:
    """Outcome of :func:`localize_by_spectrum`.

    Attributes
    ----------
    z : (n,) ndarray
        Best indicator variable; the region is ``η(z) > 0.5`` i.e. ``z > 0``.
    energy : float
    n_evals : int
    seconds : float
    start_energies : (s,) ndarray
        Energy reached from every start after the screening iterations.
    """

    z: FloatArray
    energy: float
    n_evals: int
    seconds: float
    start_energies: FloatArray


def _lbfgs(fun: Callable, z0: FloatArray, maxiter: int) -> tuple[FloatArray, float]:
    res = so.minimize(
        fun,
        z0,
        jac=True,
        method="L-BFGS-B",
        options={"maxiter": int(maxiter), "maxcor": 20, "gtol": 1e-10, "ftol": 1e-12},
    )
    log.debug("L-BFGS: %d iterations, %d evaluations: %s", res.nit, res.nfev, res.message)
    return res.x, float(res.fun)


def _with_priors(
    fun: Callable, full: Shape, part_area: float, ms_weight: float, area_weight: float
) -> Callable:
    if ms_weight == 0 and area_weight == 0:
        return fun
    from .segmentation import MumfordShah

    ms = MumfordShah(full)
    s = full.mass
    a_full = float(full.area)

    def objective(z: FloatArray) -> tuple[float, FloatArray]:
        e, g = fun(z)
        if ms_weight:
            em, gm = ms.energy_and_grad(z)
            e += ms_weight * em
            g = g + ms_weight * gm
        if area_weight:
            th = np.tanh(z)
            res = (part_area - s @ (0.5 * (th + 1.0))) / a_full
            e += area_weight * res * res
            g = g - area_weight * 2.0 * res / a_full * s * 0.5 * (1.0 - th * th)
        return e, g

    return objective


def localize_by_spectrum(
    full: Shape,
    part: Shape,
    config: HamiltonianConfig | None = None,
    z0: FloatArray | None = None,
    maxiter: int = 200,
    n_bump_centres: int = 0,
    screen_iter: int = 20,
    polish_exact_iter: int = 0,
    return_info: bool = False,
    basis: ReducedHamiltonianBasis | None = None,
    ms_weight: float = 0.0,
    area_weight: float = 0.0,
) -> FloatArray | LocalizationResult:
    """Localise a part on the full shape with ``R_part`` alone (L-BFGS on ``z``).

    Parameters
    ----------
    full, part : Shape
        Same units.
    config : HamiltonianConfig, optional
    z0 : (n,) ndarray, optional
        Start; default ``z = 2`` everywhere (η ≈ 0.98, V ≈ 0).
    maxiter : int
        L-BFGS iterations of the final run.
    n_bump_centres : int
        If > 0, also start from :func:`bump_starts` (2 widths × 2 signs per centre), run
        ``screen_iter`` iterations from every start and continue the lowest-energy one.
    screen_iter : int
    polish_exact_iter : int
        If > 0 (reduced mode), finish with that many iterations of the exact path.
    return_info : bool
        Return a :class:`LocalizationResult` instead of ``z``.
    basis : ReducedHamiltonianBasis, optional
        Shared reduced basis.
    ms_weight, area_weight : float
        Optional Mumford–Shah and area terms (:mod:`spfc_core.segmentation`) added to R:
        R alone is under-determined (k_h equations for n unknowns) and reaches R ≈ 0 with a
        soft, non-binary potential; these priors make ``{z > 0}`` a compact region.

    Returns
    -------
    z : (n,) ndarray, or LocalizationResult
    """
    cfg = config or HamiltonianConfig()
    t0 = time.perf_counter()
    reg = PartRegularizer(full, part, cfg, basis=basis)
    n = full.n_vertices
    objective = _with_priors(reg.energy_and_grad, full, part.area, ms_weight, area_weight)
    starts = [np.full(n, 2.0) if z0 is None else _check_z(z0, n, "z0").copy()]
    if n_bump_centres > 0:
        starts += bump_starts(full, part.area, n_bump_centres)
    if len(starts) > 1:
        screened = [_lbfgs(objective, s, screen_iter) for s in starts]
        energies = np.array([e for _, e in screened])
        best = int(np.argmin(energies))
        z, e = _lbfgs(objective, screened[best][0], max(maxiter - screen_iter, 1))
        log.info(
            "localize_by_spectrum: best start %d of %d (screen energy %.4g)",
            best,
            len(starts),
            energies[best],
        )
    else:
        z, e = _lbfgs(objective, starts[0], maxiter)
        energies = np.array([e])
    n_evals = reg.n_evals
    if polish_exact_iter > 0 and cfg.mode == "reduced":
        exact = PartRegularizer(
            full,
            None,
            HamiltonianConfig(
                k_h=cfg.k_h,
                tau_factor=cfg.tau_factor,
                tau_reference=cfg.tau_reference,
                basis_size=cfg.basis_size,
                mode="exact",
                exact_tol=cfg.exact_tol,
            ),
            part_eigenvalues=reg.lam,
        )
        exact.tau = reg.tau
        z, e = _lbfgs(
            _with_priors(exact.energy_and_grad, full, part.area, ms_weight, area_weight),
            z,
            polish_exact_iter,
        )
        n_evals += exact.n_evals
    seconds = time.perf_counter() - t0
    log.info("localize_by_spectrum: R = %.4g after %d evaluations, %.1f s", e, n_evals, seconds)
    if return_info:
        return LocalizationResult(z, e, n_evals, seconds, energies)
    return z
