"""Discrete Laplace–Beltrami operators and their eigenpairs.

The stiffness is the cotangent matrix (positive semi-definite, ½(cot α + cot β) weights), the
mass is lumped (one third of the incident triangle areas), as in PFM, FSPM and the Hamiltonian
spectrum alignment code. Eigenpairs solve ``L φ = λ M φ`` by shift-invert Lanczos.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from .errors import MeshError

log = logging.getLogger(__name__)

#: Shift used for shift-invert, in units where the shape has area 1. The first non-zero
#: eigenvalue of a unit-area surface is O(10); a shift just below 0 keeps ``L - σM``
#: positive definite (also for several components) and close to the wanted end.
UNIT_AREA_SHIFT = -1e-3


def cotangent_stiffness(vertices: NDArray, faces: NDArray) -> sp.csr_matrix:
    """Cotangent stiffness matrix.

    Parameters
    ----------
    vertices : (n, 3) ndarray
    faces : (f, 3) int ndarray

    Returns
    -------
    (n, n) csr_matrix
        Symmetric, positive semi-definite; rows sum to zero. Non-manifold edges simply
        accumulate the cotangents of all their faces.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    rows, cols, vals = [], [], []
    for i in range(3):
        a, b, c = f[:, i], f[:, (i + 1) % 3], f[:, (i + 2) % 3]
        u, w = v[b] - v[a], v[c] - v[a]
        cross = np.linalg.norm(np.cross(u, w), axis=1)
        dot = np.einsum("ij,ij->i", u, w)
        cot = np.divide(dot, cross, out=np.zeros_like(dot), where=cross > 1e-300)
        rows.append(b)
        cols.append(c)
        vals.append(0.5 * cot)
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    w = np.concatenate(vals)
    off = sp.coo_matrix((-w, (r, c)), shape=(n, n))
    off = off + off.T
    diag = -np.asarray(off.sum(axis=1)).ravel()
    return (off + sp.diags(diag)).tocsr()


def check_k(k: int, n: int, source: str = "<array>", kind: str = "neumann") -> None:
    """Raise :class:`MeshError` when ``k`` eigenpairs cannot be computed on ``n`` unknowns."""
    if k < 1:
        raise MeshError(source, f"number of eigenpairs must be >= 1, got {k}")
    limit = n - 2
    if k > limit:
        what = "interior vertices" if kind == "dirichlet" else "vertices"
        raise MeshError(
            source,
            f"mesh too small for k = {k} {kind} eigenpairs: it has {n} {what}, "
            f"so at most k = {max(limit, 0)} is possible",
        )


def laplacian_eigenpairs(
    stiffness: sp.spmatrix,
    mass: NDArray,
    k: int,
    subset: NDArray | None = None,
    ref_area: float | None = None,
    tol: float = 1e-10,
    blas_threads: int | None = None,
) -> tuple[NDArray, NDArray]:
    """Smallest ``k`` eigenpairs of ``L φ = λ diag(mass) φ``.

    Parameters
    ----------
    stiffness : (n, n) sparse matrix
    mass : (n,) ndarray
    k : int
    subset : (m,) int ndarray, optional
        Solve on these unknowns only (Dirichlet problem: interior vertices); the returned
        eigenvectors are zero elsewhere.
    ref_area : float, optional
        Area used to rescale the problem to unit area for conditioning (the result is in the
        original units). Defaults to ``mass.sum()``.
    tol : float
        Lanczos tolerance.
    blas_threads : int, optional
        BLAS threads inside ARPACK (None = leave the current setting).

    Returns
    -------
    evals : (k,) ndarray
    evecs : (n, k) ndarray
        Mass-orthonormal.
    """
    L = sp.csr_matrix(stiffness)
    m = np.asarray(mass, dtype=np.float64)
    n = len(m)
    if subset is not None:
        L = L[subset][:, subset]
        m = m[subset]
    a = float(ref_area if ref_area is not None else m.sum())
    if np.any(m <= 0):
        raise MeshError("<operator>", "mass matrix has non-positive entries (isolated vertices?)")
    # Standard symmetric form A = M^-1/2 L M^-1/2 of the unit-area problem. With a diagonal mass
    # this avoids M-products inside ARPACK; COLAMD ordering gave 7x faster triangular solves
    # than MMD on SHREC'16 shapes (1.9 ms vs 13 ms per solve at 10k vertices).
    inv_sqrt_m = 1.0 / np.sqrt(m / a)
    A = (sp.diags(inv_sqrt_m) @ L @ sp.diags(inv_sqrt_m)).tocsc()
    shifted = (A - UNIT_AREA_SHIFT * sp.identity(A.shape[0], format="csc")).tocsc()
    lu = sla.splu(shifted, permc_spec="COLAMD")
    op = sla.LinearOperator(shifted.shape, matvec=lu.solve, dtype=np.float64)
    ncv = min(A.shape[0] - 1, max(2 * k + 1, k + 32))
    v0 = np.sqrt(m / a)
    # BLAS threads: two threads gave 0.82 s vs 1.10 s (one thread) for dog at k = 90 on a quiet
    # 2-core machine, but an oversubscribed pool made it 6x slower under heavy load (2.6 s vs
    # 16 s); `match()` caps BLAS threads for the whole run (MatchConfig.blas_threads).
    with threadpool_limits(limits=blas_threads, user_api="blas"):
        mu, y = sla.eigsh(op, k=k, which="LA", ncv=ncv, tol=tol, v0=v0)
    order = np.argsort(-mu)
    evals = 1.0 / mu[order] + UNIT_AREA_SHIFT
    evals = np.clip(evals, 0.0, None) / a
    evecs = (y[:, order] * inv_sqrt_m[:, None]) / np.sqrt(a)
    if subset is not None:
        full = np.zeros((n, k))
        full[subset] = evecs
        evecs = full
    return evals, evecs
