"""Part regularisation by Hamiltonian eigenvalue alignment (R_part, "FSEA").

For a part ``X`` and the full shape ``Y`` the regulariser is

.. math::

    R(z) = \\sum_{j=1}^{k_h} \\omega_j \\, (\\mu_j(H(V(z))) - \\lambda_j)^2, \\qquad
    \\omega_j = 1 / \\lambda_j^2,

where ``λ_j`` are the first ``k_h`` **Dirichlet** eigenvalues of the part, and ``μ_j`` the smallest
eigenvalues of the full-shape Hamiltonian ``H(V) ε = μ S ε`` with ``H = L_Y + S_Y diag(V)`` (``L``
cotangent stiffness, ``S`` lumped mass). The potential is

.. math::

    V(z) = \\tau \\, (1 - \\eta(z)) = \\tfrac{\\tau}{2} (1 - \\tanh z), \\qquad
    \\eta(z) = \\tfrac12 (\\tanh z + 1),

so ``V ≈ 0`` where the part indicator ``η ≈ 1`` and ``V ≈ τ`` outside (the paper writes
``σ(z) = τ η(z)``, which would confine the eigenfunctions to the *complement* of the part when
``z`` is shared with the indicator; docs/method-notes.md, "The sign of the localisation
potential").

Choice of τ
-----------
The paper (§5.3) sets ``τ = 8 μ_k``. At the optimum of R the Hamiltonian eigenvalues equal the
part's Dirichlet eigenvalues, ``μ_{k_h} = λ_{k_h}(X)``, so SPFC uses the z-independent proxy
``τ = tau_factor · λ_{k_h}^{D}(X)`` (``tau_reference="part"``, default). It is fixed per part (no
dτ/dz term), sits above every target eigenvalue by the factor 8 (the wall the paper asks for),
and scales like an eigenvalue, so R is exactly scale-invariant. ``tau_reference="full"`` uses
``λ_{k_h}(Y)`` (Neumann) instead; ``tau_factor=50`` with ``"part"`` reproduces the Hamiltonian
spectrum alignment reference code (``50 λ_k(X)``).

Scale invariance
----------------
Under ``x → c x`` all eigenvalues scale by ``c^-2``; ``ω = λ^-2`` and ``τ ∝ λ`` make R a pure
number, identical for a shape and its scaled copy at the same ``z``.

Two solver paths
----------------
``mode="exact"``
    Sparse shift-invert Lanczos on the symmetric standard form
    ``S^-1/2 L S^-1/2 + diag(V)`` (unit-area rescaled), factorised by SuperLU in symmetric
    mode with a minimum-degree ordering, warm-started from the previous eigenvectors.
``mode="reduced"``
    Rayleigh–Ritz on the first ``K = basis_size`` Neumann eigenfunctions ``Φ_K`` of ``Y``:
    ``H_red = diag(λ_Y[:K]) + Φ_Kᵀ diag(S V) Φ_K`` (K×K, assembled with one BLAS ``syrk``),
    ``μ = eig(H_red)``, ``ε = Φ_K c``. The reduced μ are upper bounds of the exact ones
    (min–max principle); the gradient is the exact gradient of the reduced model. The basis
    depends only on ``Y`` and is shared by all parts (:class:`ReducedHamiltonianBasis`).

In both paths, with ``S``-orthonormal ``ε_j``, ``∂μ_j/∂V_v = S_vv ε_j(v)^2`` (simple eigenvalues),
and ``dV/dz = -(τ/2)(1 - tanh^2 z)``.

Sharpness and calibration
-------------------------
At a binary indicator ``z = ±1.5`` (the solver's start) ``V = τ(1 − η)`` still leaves ``0.05 τ``
inside the region, far above the low targets, so R sees that offset rather than the region.
``HamiltonianConfig.sharpness = s`` uses ``V = (τ/2)(1 − tanh(s z))`` to push the offset down;
``HamiltonianConfig.calibrate`` removes the reduced model's Rayleigh–Ritz bias by a defect
correction at the start of every z-step. Both default to off (the paper's potential): neither
changed the localisation, because the z-step changes almost no label from a binary start
(BENCHMARKS.md, "Why R_part is neutral in the z-step"; ``benchmarks/bench_rpart.py``).

Localising a part by R_part alone (the Hamiltonian spectrum alignment baseline) is in
:mod:`spfc_core.localization`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar, Literal

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from numpy.typing import NDArray
from scipy.linalg.blas import dsyrk

from .errors import InputError
from .mesh import Shape
from .validation import CheckedConfig, Rule, choice, flag, integer, real

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: Shift (unit-area units) of the exact shift-invert solve; ``H`` is PSD, so any negative
#: shift keeps ``H - σ S`` positive definite.
_EXACT_SHIFT = -1e-3


@dataclass(frozen=True)
class HamiltonianConfig(CheckedConfig):
    """Parameters of the Hamiltonian part regulariser.

    Parameters
    ----------
    k_h : int
        Number of aligned eigenvalues (reference code: 20).
    tau_factor : float
        Step height ``τ = tau_factor · λ_ref`` (paper §5.3: 8).
    tau_reference : {"part", "full"}
        ``λ_ref``: ``"part"`` = k_h-th Dirichlet eigenvalue of the part (default, see module
        notes), ``"full"`` = k_h-th Neumann eigenvalue of the full shape.
    basis_size : int
        ``K``, number of full-shape Laplacian eigenfunctions of the reduced path.
    mode : {"reduced", "exact"}
        Solver path.
    exact_tol : float
        Lanczos tolerance of the exact path.
    resolve_band : float
        Reduced path only: align only the part eigenvalues ``λ_j ≤ resolve_band · λ_K(Y)``
        (``0`` = all ``k_h``). Rayleigh–Ritz in ``K`` global eigenfunctions cannot resolve a
        Hamiltonian confined to a small region: there the reduced μ_j of the higher
        eigenvalues lie far above the exact ones.
    min_k_h : int
        A part with fewer resolvable eigenvalues is left unregularised (``R ≡ 0``).
    sharpness : float
        ``s`` in the potential ``V = (τ/2)(1 − tanh(s z))``. With ``s = 1`` the potential
        inside a region at the solver's binary start ``z = init_z = 1.5`` is still
        ``0.05 τ = 0.4 λ_kh``: every μ_j is shifted by that offset, so R_part sees the offset,
        not the region. ``s = 2`` brings it to ``0.0025 τ``.
    calibrate : bool
        Reduced path only: before every z-step (:meth:`PartRegularizerSet.calibrate`) shift
        each part's targets by the reduced model's error at the current indicator,
        ``λ̃ = λ + μ_red(V_0) − μ_exact(V_0)`` (one exact solve per part), so the reduced
        energy agrees with the exact one to first order around ``V_0`` (a defect correction:
        the Rayleigh–Ritz μ are upper bounds, so without it R_part pushes every region to
        grow).
    """

    k_h: int = 20
    tau_factor: float = 8.0
    tau_reference: Literal["part", "full"] = "part"
    basis_size: int = 200
    mode: Literal["reduced", "exact"] = "reduced"
    exact_tol: float = 1e-9
    resolve_band: float = 0.4
    min_k_h: int = 3
    sharpness: float = 1.0
    calibrate: bool = False

    RULES: ClassVar[dict[str, Rule]] = {
        "k_h": integer(1),
        "tau_factor": real(0.0, lo_open=True),
        "tau_reference": choice("part", "full"),
        "basis_size": integer(1),
        "mode": choice("reduced", "exact"),
        "exact_tol": real(0.0, lo_open=True),
        "resolve_band": real(0.0),
        "min_k_h": integer(0),
        "sharpness": real(0.0, lo_open=True),
        "calibrate": flag(),
    }

    def check_combination(self) -> None:
        if self.mode == "reduced" and self.basis_size < self.k_h:
            raise self.bad(
                "basis_size",
                f"must be >= k_h = {self.k_h} in reduced mode, got {self.basis_size}",
            )


def indicator(z: FloatArray) -> FloatArray:
    """``η(z) = ½ (tanh z + 1)``, (n,) -> (n,)."""
    return 0.5 * (np.tanh(z) + 1.0)


def _check_z(z: NDArray, n: int, name: str = "z") -> FloatArray:
    z = np.asarray(z, dtype=np.float64)
    if z.shape != (n,):
        raise InputError(
            name, f"expected shape ({n},) (one value per full-shape vertex), got {z.shape}"
        )
    if not np.all(np.isfinite(z)):
        raise InputError(name, "contains NaN or inf")
    return z


# --------------------------------------------------------------------------------------------
# Eigen-solvers for H(V) = L + S diag(V)
# --------------------------------------------------------------------------------------------


class ReducedHamiltonianBasis:
    """Reduced-basis Hamiltonian solver on the first ``K`` Laplacian eigenfunctions of ``Y``.

    Parameters
    ----------
    full : Shape
        The full shape ``Y``.
    basis_size : int
        ``K``.

    Notes
    -----
    With ``B = S^½ Φ_K`` (orthonormal columns), ``H_red(V) = diag(λ_K) + Bᵀ diag(V) B``; for
    ``V ≥ 0`` it is assembled as ``Wᵀ W`` with ``W = diag(√V) B`` by one ``dsyrk``
    (``n K^2`` flops). Eigenvector ``c_j`` gives ``ε_j = Φ_K c_j`` and
    ``S_vv ε_j(v)^2 = (B c_j)_v^2``.
    """

    def __init__(self, full: Shape, basis_size: int = 200):
        n = full.n_vertices
        if basis_size < 1 or basis_size > n - 2:
            raise InputError(
                "basis_size",
                f"must be in [1, {n - 2}] for a shape with {n} vertices, got {basis_size}",
            )
        t0 = time.perf_counter()
        evals, evecs = full.eigenpairs(int(basis_size))
        self.n = n
        self.K = int(basis_size)
        self.evals: FloatArray = np.asarray(evals, dtype=np.float64)
        #: (n, K) Fortran-ordered ``S^½ Φ_K``.
        self.B: FloatArray = np.asfortranarray(evecs * np.sqrt(full.mass)[:, None])
        self._W: FloatArray | None = None
        log.debug(
            "reduced Hamiltonian basis K=%d on %d vertices in %.2f s",
            self.K,
            n,
            time.perf_counter() - t0,
        )

    def solve(self, V: FloatArray, k: int) -> tuple[FloatArray, FloatArray]:
        """Smallest ``k`` eigenpairs of the reduced Hamiltonian.

        Parameters
        ----------
        V : (n,) ndarray
            Potential, ``V >= 0``.
        k : int

        Returns
        -------
        mu : (k,) ndarray
            Ascending Ritz values (upper bounds of the exact eigenvalues).
        Y : (n, k) ndarray
            ``S^½ ε_j`` (orthonormal columns); ``Y**2`` is ``∂μ/∂V``.
        """
        if k > self.K:
            raise InputError("k", f"k = {k} exceeds the reduced basis size K = {self.K}")
        if self._W is None:
            self._W = np.empty_like(self.B)  # reused: one (n, K) buffer per basis
        W = np.multiply(self.B, np.sqrt(np.maximum(V, 0.0))[:, None], out=self._W)
        H = dsyrk(1.0, W, trans=1, lower=0)
        H[np.diag_indices(self.K)] += self.evals
        mu, C = la.eigh(
            H,
            lower=False,
            subset_by_index=[0, k - 1],
            driver="evr",
            overwrite_a=True,
            check_finite=False,
        )
        return mu, self.B @ C


class ExactHamiltonianSolver:
    """Sparse shift-invert Lanczos solver of ``(L + S diag(V)) ε = μ S ε``.

    Parameters
    ----------
    full : Shape
    tol : float
        ARPACK tolerance.

    Notes
    -----
    The problem is solved in the symmetric standard form of the unit-area rescaled problem,
    ``A = Ŝ^-½ L Ŝ^-½ + a·diag(V)`` with ``Ŝ = S / a``, ``a = area(Y)`` (cotangent weights are
    scale-free). ``A - σ I`` (σ < 0) is SPD; SuperLU in symmetric mode with ``MMD_AT_PLUS_A``
    ordering factorises it about 1.6× faster than COLAMD here and its solves are 10× faster
    (0.07 s / 2.2 ms at 10k vertices). The previous eigenvectors' sum is the next start vector.
    """

    def __init__(self, full: Shape, tol: float = 1e-9):
        self.n = full.n_vertices
        self.area = float(full.area)
        s_unit = full.mass / self.area
        self._isq = 1.0 / np.sqrt(s_unit)
        self._A0 = (sp.diags(self._isq) @ full.stiffness @ sp.diags(self._isq)).tocsc()
        self._A0.sort_indices()
        self.tol = float(tol)
        self._v0: FloatArray | None = None
        self.n_solves = 0

    def solve(self, V: FloatArray, k: int) -> tuple[FloatArray, FloatArray]:
        """Smallest ``k`` eigenpairs; same outputs as :meth:`ReducedHamiltonianBasis.solve`."""
        if k > self.n - 2:
            raise InputError("k", f"k = {k} too large for {self.n} vertices")
        A = (self._A0 + sp.diags(self.area * V - _EXACT_SHIFT)).tocsc()
        lu = sla.splu(
            A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True}
        )

        def matvec(x: FloatArray) -> FloatArray:
            self.n_solves += 1
            return lu.solve(x)

        op = sla.LinearOperator(A.shape, matvec=matvec, dtype=np.float64)
        ncv = min(self.n - 1, 2 * k + 1)
        nu, Y = sla.eigsh(op, k=k, which="LA", ncv=ncv, tol=self.tol, v0=self._v0)
        order = np.argsort(-nu)
        mu = (1.0 / nu[order] + _EXACT_SHIFT) / self.area
        Y = Y[:, order]
        self._v0 = Y.sum(axis=1)
        return mu, Y


# --------------------------------------------------------------------------------------------
# R_part
# --------------------------------------------------------------------------------------------


class PartRegularizer:
    """Hamiltonian eigenvalue alignment ``R_part`` of one part against the full shape.

    Parameters
    ----------
    full : Shape
        Full shape ``Y`` (n vertices).
    part : Shape
        Part ``X``, in the same units as ``full`` (see :func:`spfc_core.normalize_together`).
    config : HamiltonianConfig, optional
    basis : ReducedHamiltonianBasis, optional
        Shared reduced basis of ``full`` (reduced mode); built when omitted.
    part_eigenvalues : (k_h,) ndarray, optional
        Target eigenvalues; default: the part's first k_h Dirichlet eigenvalues.

    Attributes
    ----------
    lam : (k_h,) ndarray
        Target (Dirichlet) eigenvalues ``λ``.
    omega : (k_h,) ndarray
        Weights ``1/λ^2``.
    tau : float
        Step height of the potential.
    n_evals : int
        Number of eigen-solves done.
    """

    def __init__(
        self,
        full: Shape,
        part: Shape | None,
        config: HamiltonianConfig | None = None,
        basis: ReducedHamiltonianBasis | None = None,
        part_eigenvalues: FloatArray | None = None,
    ):
        self.config = config or HamiltonianConfig()
        cfg = self.config
        self.full = full
        self.n = full.n_vertices
        k = cfg.k_h
        if part_eigenvalues is None:
            if part is None:
                raise InputError("part", "either a part shape or part_eigenvalues is required")
            lam, _ = part.dirichlet_eigenpairs(k)
        else:
            lam = np.asarray(part_eigenvalues, dtype=np.float64)
            if lam.shape != (k,):
                raise InputError("part_eigenvalues", f"expected shape ({k},), got {lam.shape}")
        if np.any(lam <= 0):
            raise InputError(
                "part",
                "Dirichlet eigenvalues must be positive (part without boundary or degenerate?)",
            )
        lam = np.asarray(lam, dtype=np.float64).copy()
        if cfg.mode == "reduced":
            if basis is None:
                basis = ReducedHamiltonianBasis(full, cfg.basis_size)
            elif basis.n != self.n:
                raise InputError("basis", f"basis has {basis.n} vertices, full shape {self.n}")
            self._solver: ReducedHamiltonianBasis | ExactHamiltonianSolver = basis
            if cfg.resolve_band > 0:
                k = int(np.count_nonzero(lam <= cfg.resolve_band * basis.evals[-1]))
                if k < cfg.min_k_h:
                    k = 0
                if k < lam.size:
                    log.info(
                        "R_part: %d of %d part eigenvalues resolvable by the K=%d basis%s",
                        k,
                        lam.size,
                        basis.K,
                        " (part left unregularised)" if k == 0 else "",
                    )
                lam = lam[:k]
        else:
            self._solver = ExactHamiltonianSolver(full, tol=cfg.exact_tol)
        #: Number of aligned eigenvalues (``config.k_h``, or fewer in reduced mode).
        self.k_h = int(lam.size)
        self.lam: FloatArray = lam
        #: Targets the energy compares with: ``lam`` plus the calibration shift, if any.
        self.target: FloatArray = lam.copy()
        self.omega: FloatArray = 1.0 / lam**2
        if self.k_h == 0:
            ref = 0.0
        elif cfg.tau_reference == "part":
            ref = float(lam[-1])
        else:
            ref = float(full.eigenpairs(self.k_h)[0][-1])
        self.tau = float(cfg.tau_factor * ref)
        self.n_evals = 0
        self.seconds = 0.0

    # ---- pieces ----------------------------------------------------------------------------

    def potential(self, z: FloatArray) -> FloatArray:
        """``V(z) = (τ/2)(1 - tanh(s z))``, (n,) -> (n,)."""
        return 0.5 * self.tau * (1.0 - np.tanh(self.config.sharpness * z))

    def solve_potential(self, V: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Eigenpairs for a given potential ``V`` (n,): ``mu`` (k_h,), ``Y = S^½ ε`` (n, k_h)."""
        V = _check_z(V, self.n, "V")
        t0 = time.perf_counter()
        out = self._solver.solve(V, self.k_h)
        self.seconds += time.perf_counter() - t0
        self.n_evals += 1
        return out

    def eigenvalues(self, z: FloatArray) -> FloatArray:
        """Hamiltonian eigenvalues ``μ`` (k_h,) at ``z`` (n,)."""
        z = _check_z(z, self.n)
        if self.k_h == 0:
            return np.zeros(0)
        return self.solve_potential(self.potential(z))[0]

    def energy_from_eigenvalues(self, mu: FloatArray) -> float:
        """``Σ ω_j (μ_j - λ_j)^2`` for ``mu`` (k_h,)."""
        return float(np.sum(self.omega * (mu - self.target) ** 2))

    def energy(self, z: FloatArray) -> float:
        """R(z) for ``z`` (n,)."""
        return self.energy_from_eigenvalues(self.eigenvalues(z))

    def energy_and_grad(self, z: FloatArray) -> tuple[float, FloatArray]:
        """R(z) and its gradient.

        Parameters
        ----------
        z : (n,) ndarray

        Returns
        -------
        energy : float
        grad : (n,) ndarray
            ``∂R/∂z_v = -(s τ/2)(1 - tanh^2 s z_v) Σ_j 2 ω_j (μ_j - λ_j) S_vv ε_j(v)^2``.
        """
        z = _check_z(z, self.n)
        if self.k_h == 0:
            return 0.0, np.zeros(self.n)
        sharp = self.config.sharpness
        th = np.tanh(sharp * z)
        V = 0.5 * self.tau * (1.0 - th)
        mu, Y = self.solve_potential(V)
        r = mu - self.target
        dV = (Y**2) @ (2.0 * self.omega * r)
        grad = dV * (-0.5 * sharp * self.tau * (1.0 - th * th))
        return float(np.sum(self.omega * r * r)), grad

    def calibrate(self, z: FloatArray, exact: ExactHamiltonianSolver) -> FloatArray:
        """Shift :attr:`target` by ``μ_red(V(z)) − μ_exact(V(z))`` (see
        :attr:`HamiltonianConfig.calibrate`); returns the shift (k_h,)."""
        z = _check_z(z, self.n)
        if self.k_h == 0 or isinstance(self._solver, ExactHamiltonianSolver):
            return np.zeros(self.k_h)
        V = self.potential(z)
        mu_red = self.solve_potential(V)[0]
        t0 = time.perf_counter()
        mu_exact = exact.solve(V, self.k_h)[0]
        self.seconds += time.perf_counter() - t0
        shift = mu_red - mu_exact
        self.target = self.lam + shift
        return shift


class PartRegularizerSet:
    """``Σ_i R_part,i`` for several parts sharing one reduced basis of the full shape.

    Parameters
    ----------
    full : Shape
    parts : sequence of Shape
    config : HamiltonianConfig, optional
    """

    def __init__(
        self, full: Shape, parts: Sequence[Shape], config: HamiltonianConfig | None = None
    ):
        self.config = config or HamiltonianConfig()
        basis = (
            ReducedHamiltonianBasis(full, self.config.basis_size)
            if self.config.mode == "reduced"
            else None
        )
        self.regularizers = [PartRegularizer(full, p, self.config, basis=basis) for p in parts]
        self.n = full.n_vertices
        self._full = full
        self._exact: list[ExactHamiltonianSolver] = []

    def calibrate(self, Z: FloatArray) -> FloatArray | None:
        """Defect-correct every part's targets at ``Z`` (m, n) when
        :attr:`HamiltonianConfig.calibrate` is set (reduced path); returns the shifts
        (m, k_h) padded with NaN, or None when calibration is off."""
        if not (self.config.calibrate and self.config.mode == "reduced"):
            return None
        Z = np.asarray(Z, dtype=np.float64)
        if not self._exact:  # one per part: each warm-starts from its own last eigenvectors
            self._exact = [ExactHamiltonianSolver(self._full, tol=1e-6) for _ in self.regularizers]
        k = max((r.k_h for r in self.regularizers), default=0)
        out = np.full((len(self.regularizers), k), np.nan)
        for i, (reg, exact) in enumerate(zip(self.regularizers, self._exact, strict=True)):
            shift = reg.calibrate(Z[i], exact)
            out[i, : shift.size] = shift / np.maximum(reg.lam, 1e-30)
        return out

    def __len__(self) -> int:
        return len(self.regularizers)

    def energy_and_grad(self, Z: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        """Sum of the part energies.

        Parameters
        ----------
        Z : (m, n) ndarray
            One row per part (no null row).

        Returns
        -------
        energy : float
        grad : (m, n) ndarray
        per_part : (m,) ndarray
        """
        Z = np.asarray(Z, dtype=np.float64)
        m = len(self.regularizers)
        if Z.shape != (m, self.n):
            raise InputError(
                "Z", f"expected shape ({m}, {self.n}) (parts × full vertices), got {Z.shape}"
            )
        grad = np.empty_like(Z)
        per = np.empty(m)
        for i, reg in enumerate(self.regularizers):
            per[i], grad[i] = reg.energy_and_grad(Z[i])
        return float(per.sum()), grad, per


def region_spectral_mismatch(full: Shape, region: NDArray, part_evals: NDArray) -> float:
    """R_part of a *binary* region in the limit τ → ∞, computed exactly.

    With η = 1 on ``region`` and 0 elsewhere, the Hamiltonian ``L + τ(1 − η)`` tends, as τ grows,
    to the Dirichlet Laplacian of the region, so its eigenvalues are the Dirichlet eigenvalues
    ``μ_j`` of the sub-mesh of ``region``. Returns ``Σ_j ω_j (μ_j − λ_j)²`` with ``ω = 1/λ²``
    (the weights of R_part), which is scale-invariant. Used to choose among region proposals,
    where the reduced basis is least accurate (small or far-from-smooth regions).

    Parameters
    ----------
    full : Shape
    region : (n,) bool ndarray
    part_evals : (k,) ndarray
        The part's first ``k`` Dirichlet eigenvalues (all > 0).

    Returns
    -------
    float
        ``inf`` when the region is too small to carry ``k`` interior eigenfunctions, or has no
        boundary (all of a closed shape), where the Dirichlet spectrum is not defined.
    """
    region = np.asarray(region, dtype=bool)
    if region.shape != (full.n_vertices,):
        raise InputError("region", f"expected shape ({full.n_vertices},), got {region.shape}")
    lam = np.asarray(part_evals, dtype=np.float64)
    if lam.ndim != 1 or lam.size == 0 or np.any(~np.isfinite(lam)) or np.any(lam <= 0):
        raise InputError("part_evals", f"expected (k,) positive eigenvalues, got {lam[:5]}")
    k = lam.size
    if region.sum() < 2 * k + 3:
        return float("inf")
    sub, _ = full.submesh(region)
    if len(sub.interior_vertices) < 2 * k + 3 or len(sub.boundary_vertices) == 0:
        return float("inf")
    try:
        mu = sub.dirichlet_eigenpairs(k)[0]
    except (InputError, RuntimeError, ValueError, sla.ArpackError):
        return float("inf")
    return float(np.sum(((mu - lam) / lam) ** 2))


#: Names that moved to :mod:`spfc_core.localization`, still importable from here.
_MOVED_TO_LOCALIZATION = (
    "LocalizationResult",
    "bump_starts",
    "farthest_point_sampling",
    "localize_by_spectrum",
)


def __getattr__(name: str) -> object:
    # Lazy (PEP 562): localization imports this module, so a module-level import would cycle.
    if name in _MOVED_TO_LOCALIZATION:
        from . import localization

        return getattr(localization, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
