"""Exact nearest neighbours in moderate dimension (spectral embeddings, 10–300 dims).

Spectral embeddings have 10–300 coordinates, where kd-trees degenerate to brute force with a
large constant (measured on this machine: scipy cKDTree 8.7 s vs faiss 0.14 s for 10k x 100-d).
Two exact backends are provided, both brute force on BLAS:

``"faiss"``
    ``faiss.IndexFlatL2`` in float32 (fast, multi-threaded). To avoid float32 cancellation in
    ``||a||² − 2ab + ||b||²``, both sets are first centred on the database mean, faiss returns
    ``k + extra`` candidates and these are re-ranked with exact float64 distances, so near-ties
    resolve as in float64 (see ``tests/test_zoomout.py::test_knn_float32_ties``).
``"blas"``
    Chunked ``||a||² − 2ab + ||b||²`` with numpy matmul, float64 by default (``dtype`` may be
    float32); chunks keep the distance block under about 32 MiB.

``"blas32"``
    Float32 screening with a *certified* float64 decision (the default, ``"auto"``): blocks of
    ``||b||² − 2ab`` are computed in float32 (sgemm) after centring on the database mean; for
    ``k = 1`` every database row whose float32 value lies within a rigorous float32 rounding
    bound ``(d + 4)·u·(||b||²_max + 2||a||·||b||_max)`` of the row minimum is re-ranked with
    exact float64 distances, so the answer equals the float64 brute-force answer (ties → lowest
    index); for ``k > 1`` the best ``k + RERANK_EXTRA`` float32 candidates are re-ranked in
    float64 (as the faiss path). Measured on this machine (1 thread, 5485 x 10000 rows, 44-d):
    about 4x faster than faiss (whose ``IndexFlatL2.search`` with ``k = 5`` is heap-bound)
    and 2x faster than float64 BLAS.

``"auto"`` uses ``"blas32"``.
"""

from __future__ import annotations

import logging
from typing import Literal, get_args

import numpy as np
from numpy.typing import NDArray

from .errors import InputError

log = logging.getLogger(__name__)

Backend = Literal["auto", "faiss", "blas", "blas32"]
#: The backend names (``Backend``'s values).
BACKENDS: tuple[str, ...] = get_args(Backend)

#: Extra faiss candidates re-ranked in float64.
RERANK_EXTRA = 4
#: Entries of one distance block in the BLAS backend.
_BLOCK_ENTRIES = 1 << 22
#: Entries of one float32 distance block of the blas32 backend (cache-friendly, 4 MiB).
_BLOCK32_ENTRIES = 1 << 20

try:  # pragma: no cover - import guard
    import faiss  # type: ignore

    _HAVE_FAISS = True
except Exception:  # pragma: no cover
    faiss = None
    _HAVE_FAISS = False


def _check(query: NDArray, database: NDArray, k: int) -> tuple[NDArray, NDArray]:
    q = np.asarray(query)
    b = np.asarray(database)
    if q.ndim != 2 or b.ndim != 2:
        raise InputError(
            "nearest_neighbors",
            f"query and database must be 2-d arrays, got shapes {q.shape} and {b.shape}",
        )
    if q.shape[1] != b.shape[1]:
        raise InputError(
            "nearest_neighbors", f"query {q.shape} and database {b.shape} have different dimensions"
        )
    if len(b) == 0:
        raise InputError("nearest_neighbors", f"database is empty (shape {b.shape})")
    if not 1 <= k <= len(b):
        raise InputError(
            "nearest_neighbors",
            f"k must be in [1, {len(b)}] for a database of shape {b.shape}, got k = {k}",
        )
    if not (np.isfinite(q).all() and np.isfinite(b).all()):
        raise InputError("nearest_neighbors", "query or database contains NaN or inf")
    return q, b


def nearest_neighbors(
    query: NDArray,
    database: NDArray,
    k: int = 1,
    backend: Backend = "auto",
    dtype: type = np.float64,
    return_distances: bool = False,
) -> NDArray[np.int64] | tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Exact Euclidean nearest neighbours by brute force.

    Parameters
    ----------
    query : (q, d) ndarray
    database : (n, d) ndarray
    k : int
        Number of neighbours, ``1 <= k <= n``.
    backend : {"auto", "faiss", "blas", "blas32"}
        See the module docstring. Never a kd-tree.
    dtype : numpy dtype
        Precision of the BLAS backend (float64 or float32); faiss always searches in float32
        and re-ranks in float64.
    return_distances : bool
        Also return squared distances (float64).

    Returns
    -------
    idx : (q,) int64 ndarray when ``k == 1``, else (q, k)
        Database rows, nearest first.
    dist2 : same shape, float64, only if ``return_distances``
        Squared Euclidean distances.
    """
    q, b = _check(query, database, k)
    if backend == "auto":
        backend = "blas32"
    if backend == "blas32":
        idx, d2 = _blas32_knn(q, b, k)
    elif backend == "faiss":
        if not _HAVE_FAISS:
            raise InputError("backend", "faiss is not installed; use backend='blas'")
        idx, d2 = _faiss_knn(q, b, k)
    elif backend == "blas":
        idx, d2 = _blas_knn(q, b, k, dtype)
    else:
        raise InputError(
            "backend", f"unknown backend {backend!r}; expected auto, faiss, blas or blas32"
        )
    if k == 1:
        idx, d2 = idx[:, 0], d2[:, 0]
    return (idx, d2) if return_distances else idx


def _exact_d2(q: NDArray, b: NDArray, cand: NDArray) -> NDArray:
    """(q, c) exact float64 squared distances from each query to its candidate rows."""
    out = np.empty(cand.shape, dtype=np.float64)
    q64 = np.asarray(q, dtype=np.float64)
    b64 = np.asarray(b, dtype=np.float64)
    step = max(1, _BLOCK_ENTRIES // max(1, cand.shape[1] * q.shape[1]))
    for s in range(0, len(q), step):
        diff = b64[cand[s : s + step]] - q64[s : s + step, None, :]
        out[s : s + step] = np.einsum("ijk,ijk->ij", diff, diff)
    return out


def _faiss_knn(q: NDArray, b: NDArray, k: int) -> tuple[NDArray, NDArray]:
    center = b.mean(axis=0)
    b32 = np.ascontiguousarray(b - center, dtype=np.float32)
    q32 = np.ascontiguousarray(q - center, dtype=np.float32)
    kk = min(len(b), k + RERANK_EXTRA)
    index = faiss.IndexFlatL2(b.shape[1])
    index.add(b32)
    _, cand = index.search(q32, kk)
    cand = cand.astype(np.int64)
    # faiss returns -1 only when fewer than kk rows exist, which kk <= n excludes.
    d2 = _exact_d2(q, b, cand)
    order = np.argsort(d2, axis=1, kind="stable")[:, :k]
    return np.take_along_axis(cand, order, 1), np.take_along_axis(d2, order, 1)


def _blas_knn(q: NDArray, b: NDArray, k: int, dtype: type) -> tuple[NDArray, NDArray]:
    dt = np.dtype(dtype)
    if dt not in (np.float32, np.float64):
        raise InputError("dtype", f"dtype must be float32 or float64, got {dt}")
    center = b.mean(axis=0)
    bb = np.ascontiguousarray(b - center, dtype=dt)
    qq = np.ascontiguousarray(q - center, dtype=dt)
    bn = np.einsum("ij,ij->i", bb, bb)
    n = len(bb)
    idx = np.empty((len(qq), k), dtype=np.int64)
    d2 = np.empty((len(qq), k), dtype=np.float64)
    step = max(1, _BLOCK_ENTRIES // n)
    for s in range(0, len(qq), step):
        qs = qq[s : s + step]
        dist = bn[None, :] - 2.0 * (qs @ bb.T)  # ||q||² is constant per row: irrelevant
        if k == 1:
            part = np.argmin(dist, axis=1)[:, None]
        else:
            part = np.argpartition(dist, k - 1, axis=1)[:, :k]
            order = np.argsort(np.take_along_axis(dist, part, 1), axis=1, kind="stable")
            part = np.take_along_axis(part, order, 1)
        idx[s : s + step] = part
        qn = np.einsum("ij,ij->i", qs, qs).astype(np.float64)
        d2[s : s + step] = np.maximum(np.take_along_axis(dist, part, 1) + qn[:, None], 0.0)
    return idx, d2


def _blas32_knn(q: NDArray, b: NDArray, k: int) -> tuple[NDArray, NDArray]:
    center = b.mean(axis=0)
    b64 = np.asarray(b, dtype=np.float64) - center
    q64 = np.asarray(q, dtype=np.float64) - center
    b32 = np.ascontiguousarray(b64, dtype=np.float32)
    q32 = np.ascontiguousarray(q64, dtype=np.float32)
    bn32 = np.einsum("ij,ij->i", b32, b32)
    bm2t = np.ascontiguousarray((-2.0 * b32).T)  # exact scaling by a power of two
    n, d = b32.shape
    nq = len(q32)
    bmax2 = float(np.einsum("ij,ij->i", b64, b64).max())
    qnorm = np.sqrt(np.einsum("ij,ij->i", q64, q64))
    # Rigorous bound on |float32(||b||² − 2ab) − exact| (inputs rounded to float32, d-term dot
    # products, one multiply-add): (d + 4) u (||b||²_max + 2 ||a|| ||b||_max), u = 2^-24;
    # doubled so that comparing two such values is safe.
    u = float(np.finfo(np.float32).eps) / 2
    tol = 2.0 * (d + 4) * u * (bmax2 + 2.0 * qnorm * np.sqrt(bmax2))
    kk = k if k == 1 else min(n, k + RERANK_EXTRA)
    idx = np.empty((nq, k), dtype=np.int64)
    step = max(1, _BLOCK32_ENTRIES // n)
    for s in range(0, nq, step):
        qs = q32[s : s + step]
        dist = qs @ bm2t
        dist += bn32
        if k == 1:  # two passes (argmin, runner-up); re-rank only rows with a close rival
            j = np.argmin(dist, axis=1)
            rows = np.arange(len(qs))
            dmin = dist[rows, j]
            thr = dmin + tol[s : s + step]
            dist[rows, j] = np.inf
            multi = np.flatnonzero(dist.min(axis=1) <= thr)  # a rival within the bound
            if len(multi):
                dist[multi, j[multi]] = dmin[multi]
                close = dist[multi] <= thr[multi, None]
                rr, cc = np.nonzero(close)  # rr indexes ``multi``
                diff = b64[cc] - q64[s + multi[rr]]
                dd = np.einsum("ij,ij->i", diff, diff)
                order = np.lexsort((cc, dd, rr))
                first = np.r_[True, rr[order][1:] != rr[order][:-1]]
                j[multi[rr[order][first]]] = cc[order][first]
            idx[s : s + step, 0] = j
        else:
            if kk < n:
                part = np.argpartition(dist, kk - 1, axis=1)[:, :kk]
            else:
                part = np.broadcast_to(np.arange(n), (len(qs), n))
            dd = _exact_d2(q64[s : s + step], b64, part)
            order = np.lexsort((part, dd), axis=1)[:, :k]  # by distance, ties → lowest index
            idx[s : s + step] = np.take_along_axis(part, order, 1)
    return idx, _exact_d2(q64, b64, idx)
