"""The FSPM data term of SPFC (paper Eq. 15, Algorithm 1): energies, η-gradient, Q → maps.

For one part X and the full shape Y (``k`` Neumann eigenpairs each, mass-orthonormal)::

    A    = Phi_X^T S_X F                  (k, d)   part descriptor coefficients
    B(η) = Phi_Y^T S_Y diag(η) G          (k, d)   masked full-shape coefficients
    E(Q) = α ||W A - Q^T B||_{2,1} + off(Q^T Λ Q),     Q in St(k, r),

with ``W A = A[:r]``, ``||E||_{2,1} = Σ_j ||E[:, j]||_2`` over descriptor columns and
``off(M) = Σ_{i≠j} M_ij²``.

Normalisation (so that one default α works at any scale and for any descriptor)
--------------------------------------------------------------------------------
Every function here takes the *raw* A, B and eigenvalues and normalises internally:

* ``Λ = diag(λ_1..λ_k) / λ_max`` with ``λ_max = max_j λ_j(Y)`` (so Λ ⊂ [0, 1]): the off term is
  invariant to the length unit (eigenvalues scale like 1/length²).
* ``A`` and ``B`` are divided by ``s = ||A||_F / sqrt(d)`` (the RMS column norm of A; it depends
  only on A, not on η, so the Q-step and the η-step see the same energy). Coefficients scale like
  length · descriptor magnitude, so s removes both, and the data term is a *relative* residual:
  per descriptor column it is ~1 for a useless Q and 0 for a perfect one.

Under this normalisation :data:`DEFAULT_ALPHA` = 0.05 was chosen on SHREC'16 development cuts,
where the point map's error hardly depends on α (``benchmarks/bench_dataterm.py``). All
energies reported
(``energy_history``, :func:`data_energy`, :func:`q_energy`) are in these normalised units.

Rank (paper Eq. 35, PFM convention): ``r = max{i : λ_i(X) < max_{j≤k} λ_j(Y)}`` with the
Neumann eigenvalues of the part and of the full shape, both in the problem's common scale
(:func:`spfc_core.mesh.normalize_together`). See :func:`estimate_rank`.

The Q-step solver (MADMM) is :mod:`spfc_core.madmm`; its names are importable from here too.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from .errors import InputError

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Default weight of the L2,1 data term in the normalised units described in the module notes.
DEFAULT_ALPHA = 0.05

#: Smoothing of column norms in the η-gradient: ||R_j|| -> sqrt(||R_j||² + ε²), in normalised
#: units (columns of A have RMS norm 1).
DEFAULT_EPS = 1e-6


# --------------------------------------------------------------------------------------------
# Inputs and normalisation
# --------------------------------------------------------------------------------------------


def _as2d(name: str, a: NDArray, shape: tuple[int | None, int | None]) -> FloatArray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 2:
        raise InputError(name, f"expected a 2-D array, got shape {arr.shape}")
    for i, want in enumerate(shape):
        if want is not None and arr.shape[i] != want:
            raise InputError(name, f"expected shape {shape} (None = any), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InputError(name, f"contains NaN or inf (shape {arr.shape})")
    return arr


def _check_r(r: int, k: int) -> int:
    r = int(r)
    if not 1 <= r <= k:
        raise InputError("r", f"rank must satisfy 1 <= r <= k = {k}, got {r}")
    return r


def coefficient_scale(a: NDArray) -> float:
    """Normalisation ``s = ||A||_F / sqrt(d)`` of the coefficients (RMS column norm of A).

    Parameters
    ----------
    a : (k, d) ndarray

    Returns
    -------
    float
    """
    a = np.asarray(a, dtype=np.float64)
    s = float(np.linalg.norm(a)) / np.sqrt(max(a.shape[1], 1))
    if not s > 0:
        raise InputError("A", f"part descriptor coefficients are all zero (shape {a.shape})")
    return s


def normalized_evals(evals_full: NDArray, k: int) -> FloatArray:
    """``λ_j(Y) / max_j λ_j(Y)`` for the first ``k`` eigenvalues, shape (k,)."""
    lam = np.asarray(evals_full, dtype=np.float64).ravel()
    if lam.shape[0] < k:
        raise InputError("evals_full", f"need {k} eigenvalues (k = rows of A), got {lam.shape[0]}")
    lam = lam[:k]
    top = float(lam.max())
    if not top > 0:
        raise InputError("evals_full", "all eigenvalues are <= 0")
    return lam / top


def part_coefficients(evecs_part: NDArray, mass_part: NDArray, f: NDArray) -> FloatArray:
    """``A = Phi_X^T S_X F``.

    Parameters
    ----------
    evecs_part : (n_X, k) ndarray
    mass_part : (n_X,) ndarray
        Lumped mass.
    f : (n_X, d) ndarray
        Part descriptors.

    Returns
    -------
    (k, d) ndarray
    """
    phi = _as2d("evecs_part", evecs_part, (None, None))
    m = np.asarray(mass_part, dtype=np.float64).ravel()
    f = _as2d("F", f, (phi.shape[0], None))
    if m.shape[0] != phi.shape[0]:
        raise InputError("mass_part", f"length {m.shape[0]} != {phi.shape[0]} rows of evecs_part")
    return phi.T @ (m[:, None] * f)


def full_coefficients(
    evecs_full: NDArray, mass_full: NDArray, g: NDArray, eta: NDArray | None = None
) -> FloatArray:
    """``B(η) = Phi_Y^T S_Y diag(η) G``.

    Parameters
    ----------
    evecs_full : (n, k) ndarray
    mass_full : (n,) ndarray
    g : (n, d) ndarray
        Full-shape descriptors.
    eta : (n,) ndarray, optional
        Soft indicator of the part's region on Y (default all ones).

    Returns
    -------
    (k, d) ndarray
    """
    phi = _as2d("evecs_full", evecs_full, (None, None))
    n = phi.shape[0]
    m = np.asarray(mass_full, dtype=np.float64).ravel()
    g = _as2d("G", g, (n, None))
    if m.shape[0] != n:
        raise InputError("mass_full", f"length {m.shape[0]} != {n} rows of evecs_full")
    w = m if eta is None else m * _check_eta(eta, n)
    return phi.T @ (w[:, None] * g)


def _check_eta(eta: NDArray, n: int) -> FloatArray:
    e = np.asarray(eta, dtype=np.float64).ravel()
    if e.shape[0] != n:
        raise InputError("eta", f"length {e.shape[0]} != {n} full-shape vertices")
    if not np.all(np.isfinite(e)):
        raise InputError("eta", "contains NaN or inf")
    return e


def estimate_rank(evals_part: NDArray, evals_full: NDArray) -> int:
    """Rank of the partial functional map, paper Eq. (35).

    ``r = max{i : λ_i(X) < max_{j≤k} λ_j(Y)}``, i.e. the number of (ascending) Neumann
    eigenvalues of the part below the largest of the ``k`` full-shape eigenvalues (the PFM
    convention, ``optimize_C.m``). Both spectra must be in the same scale (normalise the
    problem with :func:`spfc_core.mesh.normalize_together`, never a part by its own area).

    Parameters
    ----------
    evals_part : (k_X,) ndarray
        Neumann eigenvalues of the part.
    evals_full : (k,) ndarray
        Eigenvalues of the full shape.

    Returns
    -------
    int
        ``r`` in ``[1, min(k_X, k)]`` (at least 1: the constant function is always shared).
    """
    lp = np.sort(np.asarray(evals_part, dtype=np.float64).ravel())
    lf = np.asarray(evals_full, dtype=np.float64).ravel()
    if lp.size == 0 or lf.size == 0:
        raise InputError("evals", f"empty spectrum (part {lp.size}, full {lf.size})")
    r = int(np.count_nonzero(lp < lf.max()))
    return int(min(max(r, 1), lp.size, lf.size))


# --------------------------------------------------------------------------------------------
# Energies
# --------------------------------------------------------------------------------------------


def _offdiag(m: FloatArray) -> FloatArray:
    o = m.copy()
    np.fill_diagonal(o, 0.0)
    return o


def off_energy(q: FloatArray, lam: FloatArray) -> float:
    """``off(Q^T diag(lam) Q)`` for ``q`` (k, r) and ``lam`` (k,) (already normalised)."""
    m = q.T @ (lam[:, None] * q)
    return float(np.sum(m * m) - np.sum(np.diag(m) ** 2))


def _l21(e: FloatArray) -> float:
    return float(np.sum(np.linalg.norm(e, axis=0)))


def data_energy(q: NDArray, a: NDArray, b: NDArray, r: int, alpha: float = DEFAULT_ALPHA) -> float:
    """Data term ``α ||W A - Q^T B||_{2,1}`` in normalised units (A, B divided by s(A)).

    Parameters
    ----------
    q : (k, r) ndarray
    a : (k, d) ndarray
        Raw part coefficients.
    b : (k, d) ndarray
        Raw (masked) full coefficients.
    r : int
    alpha : float

    Returns
    -------
    float
    """
    a = _as2d("A", a, (None, None))
    k, d = a.shape
    r = _check_r(r, k)
    b = _as2d("B", b, (k, d))
    q = _as2d("Q", q, (k, r))
    s = coefficient_scale(a)
    return float(alpha) * _l21((a[:r] - q.T @ b) / s)


def q_energy(
    q: NDArray, a: NDArray, b: NDArray, evals_full: NDArray, r: int, alpha: float = DEFAULT_ALPHA
) -> float:
    """Total Q-step energy ``α ||W A - Q^T B||_{2,1} + off(Q^T Λ Q)`` (normalised units)."""
    a = _as2d("A", a, (None, None))
    lam = normalized_evals(evals_full, a.shape[0])
    return data_energy(q, a, b, r, alpha) + off_energy(np.asarray(q, dtype=np.float64), lam)


# --------------------------------------------------------------------------------------------
# Gradient with respect to the soft indicator η (for the z-step)
# --------------------------------------------------------------------------------------------


class EtaDataTerm:
    """The data term as a function of η for fixed Q, with cached products.

    ``D(η) = α Σ_j sqrt(||R_j(η)||² + ε²)``, ``R(η) = (W A - Q^T Phi_Y^T S_Y diag(η) G) / s``,
    s = :func:`coefficient_scale` (A). With ``P = Phi_Y Q`` (n, r) and
    ``R̂_j = R_j / sqrt(||R_j||² + ε²)``::

        ∂D/∂η_v = -(α / s) S_v Σ_j (P R̂)_{v j} G_{v j}

    Each evaluation costs two (n, r) x (r, d)-sized products: the residual in float64
    (``(P ⊙ η)ᵀ S G``), the gradient in float32 (``(S G R̂ᵀ ⊙ P) 1``; relative error ~1e-7).
    Neither product builds an (n, d) temporary; together about 2x faster than the float64
    version with one (measured at n = 10k, r = 40, d = 352).

    Parameters
    ----------
    q : (k, r) ndarray
    a : (k, d) ndarray
        Raw part coefficients.
    evecs_full : (n, >= k) ndarray
    mass_full : (n,) ndarray
    g : (n, d) ndarray
    r : int
    alpha : float
    eps : float
        Column-norm smoothing, normalised units (see :data:`DEFAULT_EPS`).
    """

    def __init__(
        self,
        q: NDArray,
        a: NDArray,
        evecs_full: NDArray,
        mass_full: NDArray,
        g: NDArray,
        r: int,
        alpha: float = DEFAULT_ALPHA,
        eps: float = DEFAULT_EPS,
    ):
        a = _as2d("A", a, (None, None))
        k, d = a.shape
        r = _check_r(r, k)
        phi = _as2d("evecs_full", evecs_full, (None, None))
        if phi.shape[1] < k:
            raise InputError("evecs_full", f"has {phi.shape[1]} columns, A has k = {k} rows")
        n = phi.shape[0]
        g = _as2d("G", g, (n, d))
        m = np.asarray(mass_full, dtype=np.float64).ravel()
        if m.shape[0] != n:
            raise InputError("mass_full", f"length {m.shape[0]} != {n} rows of evecs_full")
        q = _as2d("Q", q, (k, r))
        self.s = coefficient_scale(a)
        self.alpha = float(alpha)
        self.eps = float(eps)
        self.n = n
        self.wa = a[:r] / self.s
        self.p = phi[:, :k] @ q  # (n, r)
        self.sg = (m / self.s)[:, None] * g  # (n, d)
        self._p32 = self.p.astype(np.float32)
        self._sg32 = self.sg.astype(np.float32)

    def residual(self, eta: NDArray) -> FloatArray:
        """``R(η)`` (r, d), normalised."""
        e = _check_eta(eta, self.n)
        return self.wa - (self.p * e[:, None]).T @ self.sg

    def __call__(self, eta: NDArray) -> tuple[float, FloatArray]:
        """Value and gradient ``(n,)`` with respect to η."""
        res = self.residual(eta)
        nrm = np.sqrt(np.sum(res * res, axis=0) + self.eps**2)
        value = self.alpha * float(np.sum(nrm))
        unit = (res / nrm[None, :]).T.astype(np.float32)  # (d, r)
        h = self._sg32 @ unit  # (n, r)
        grad = np.einsum("ij,ij->i", h, self._p32).astype(np.float64)
        grad *= -self.alpha
        return value, grad


def data_term_eta_grad(
    q: NDArray,
    a: NDArray,
    evecs_full: NDArray,
    mass_full: NDArray,
    g: NDArray,
    eta: NDArray,
    r: int,
    alpha: float = DEFAULT_ALPHA,
    eps: float = DEFAULT_EPS,
) -> tuple[float, FloatArray]:
    """Smoothed data term and its gradient with respect to η.

    One-shot wrapper of :class:`EtaDataTerm` (build that object once per Q when evaluating
    many η, e.g. inside the z-step's line search).

    Parameters
    ----------
    q : (k, r) ndarray
    a : (k, d) ndarray
    evecs_full : (n, k) ndarray
    mass_full : (n,) ndarray
    g : (n, d) ndarray
    eta : (n,) ndarray
    r : int
    alpha : float
    eps : float

    Returns
    -------
    value : float
        ``α Σ_j sqrt(||R_j||² + ε²)`` (normalised units; equals :func:`data_energy` up to ε·α·d).
    grad : (n,) ndarray
    """
    return EtaDataTerm(q, a, evecs_full, mass_full, g, r, alpha, eps)(eta)


# --------------------------------------------------------------------------------------------
# From Q to maps
# --------------------------------------------------------------------------------------------


def functional_map_from_q(q: NDArray, k_part: int | None = None) -> FloatArray:
    """Functional map in the original bases, ``C_{X->Y} = Q W_{r x k}``.

    Parameters
    ----------
    q : (k, r) ndarray
    k_part : int, optional
        Number of part basis functions (columns of C); default k.

    Returns
    -------
    (k, k_part) ndarray
        Maps part coefficients to full coefficients; columns r.. are zero.
    """
    q = _as2d("Q", q, (None, None))
    k, r = q.shape
    kp = k if k_part is None else int(k_part)
    if kp < r:
        raise InputError("k_part", f"must be >= r = {r}, got {kp}")
    c = np.zeros((k, kp))
    c[:, :r] = q
    return c


def _nearest_rows(source: NDArray, target: NDArray) -> IntArray:
    """Exact Euclidean nearest neighbour of every source row (see :mod:`spfc_core.knn`).

    Parameters
    ----------
    source : (n_s, m) ndarray
    target : (n_t, m) ndarray

    Returns
    -------
    (n_s,) int64 ndarray
        Row index into ``target``.
    """
    from .knn import nearest_neighbors

    return np.asarray(nearest_neighbors(source, target), dtype=np.int64)


def pointmap_from_q(
    q: NDArray,
    evecs_part: NDArray,
    evecs_full: NDArray,
    r: int,
    target_mask: NDArray | None = None,
    embedding: str = "rows",
    mass_part: NDArray | None = None,
    mass_full: NDArray | None = None,
) -> IntArray:
    """Point map part → full from the Stiefel solution.

    ``embedding="rows"`` (default): part vertex p ↦ ``Phi_X[p, :r]``, full vertex q ↦
    ``(Phi_Y Q)[q, :]``; ``"delta"``: both rows multiplied by the vertex's lumped mass
    (the area-weighted delta coefficients of PFM/FSPM; needs ``mass_part`` and ``mass_full``).
    Nearest neighbour from part to full, exact brute force. On SHREC'16 dog/3, david/3, horse/3
    (SHOT, α = 0.05) the mean geodesic errors were rows 0.073 vs delta 0.079 with the oracle η
    and 0.242 vs 0.240 with η = 1, so "rows" is the default (it also needs no masses).

    Parameters
    ----------
    q : (k, r) ndarray
    evecs_part : (n_X, >= r) ndarray
    evecs_full : (n, >= k) ndarray
    r : int
    target_mask : (n,) bool ndarray, optional
        Restrict matches to these full-shape vertices.
    embedding : {"rows", "delta"}
    mass_part, mass_full : (n_X,), (n,) ndarray, optional

    Returns
    -------
    (n_X,) int64 ndarray
        Full-shape vertex index for every part vertex.
    """
    q = _as2d("Q", q, (None, None))
    k, rq = q.shape
    r = _check_r(r, k)
    if rq != r:
        raise InputError("Q", f"has {rq} columns but r = {r}")
    phx = _as2d("evecs_part", evecs_part, (None, None))
    phy = _as2d("evecs_full", evecs_full, (None, None))
    if phx.shape[1] < r or phy.shape[1] < k:
        raise InputError(
            "evecs",
            f"need >= {r} part and >= {k} full eigenvectors, got {phx.shape[1]} and {phy.shape[1]}",
        )
    emb_x = phx[:, :r]
    emb_y = phy[:, :k] @ q
    if embedding == "delta":
        if mass_part is None or mass_full is None:
            raise InputError("embedding", "'delta' needs mass_part and mass_full")
        mx = np.asarray(mass_part, dtype=np.float64).ravel()
        my = np.asarray(mass_full, dtype=np.float64).ravel()
        if mx.shape[0] != phx.shape[0] or my.shape[0] != phy.shape[0]:
            raise InputError(
                "mass",
                f"lengths {mx.shape[0]}, {my.shape[0]} do not match "
                f"{phx.shape[0]}, {phy.shape[0]} vertices",
            )
        emb_x = mx[:, None] * emb_x
        emb_y = my[:, None] * emb_y
    elif embedding != "rows":
        raise InputError("embedding", f"expected 'rows' or 'delta', got {embedding!r}")
    idx = np.arange(phy.shape[0])
    if target_mask is not None:
        mask = np.asarray(target_mask, dtype=bool).ravel()
        if mask.shape[0] != phy.shape[0]:
            raise InputError("target_mask", f"length {mask.shape[0]} != {phy.shape[0]} vertices")
        if not mask.any():
            raise InputError("target_mask", "selects no vertex")
        idx = np.flatnonzero(mask)
        emb_y = emb_y[idx]
    return idx[_nearest_rows(emb_x, emb_y)].astype(np.int64)


__all__ = [
    "DEFAULT_ALPHA",
    "DEFAULT_EPS",
    "EtaDataTerm",
    "coefficient_scale",
    "data_energy",
    "data_term_eta_grad",
    "estimate_rank",
    "full_coefficients",
    "functional_map_from_q",
    "normalized_evals",
    "off_energy",
    "part_coefficients",
    "pointmap_from_q",
    "q_energy",
]


#: The Q-step solver's names, which moved to :mod:`spfc_core.madmm`, still importable from here.
_MOVED_TO_MADMM = ("DataTermConfig", "QSolution", "QStepObjective", "shrink_columns", "solve_q")


def __getattr__(name: str) -> object:
    # Lazy (PEP 562): madmm imports this module, so a module-level import would cycle.
    if name in _MOVED_TO_MADMM:
        from . import madmm

        return getattr(madmm, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
