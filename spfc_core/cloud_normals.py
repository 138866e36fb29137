"""Normals of point clouds: PCA estimate, consistent orientation, and their sign in SHOT.

A point cloud without normals in its file gets them from :func:`estimate_normals`: PCA of every
point's k nearest neighbours (:func:`pca_normals`), signed consistently by the leading
eigenvector of the signed neighbour graph (:func:`orient_normals`), then outward per component
by a centroid test. The signs are the weak part of the estimate: on the SHREC'16 development
full shapes 1-5 % of the points (thin ears, tails, fingers, where a k-NN set spans both sides
of a sheet) get the sign opposite to the mesh normal's, on the parts 1-8 % (one part 25 %),
and an open part has no outside to go by.

SHOT bins the cosine between the neighbours' normals and the local frame's z axis (whose sign
comes from the geometry, not from the normals), so a flipped normal moves its contribution to
the mirrored cosine bin. Two remedies, both applied by the solver:

* **Sign-invariant SHOT** (:func:`unsigned_shot_wanted`): when any shape of a problem is a cloud
  with estimated normals, every shape's SHOT bins ``|cos|`` (``shot(..., sign_invariant=True)``),
  so the normal signs do not matter at all. On the SHREC'16 cuts development split (pairwise,
  shape_1 and shape_2) it took the dog shape_2 cloud from 20.9 to 1.9 (x100; mesh 1.5), where
  giving the PCA normals the mesh normals' signs only reached 10.8.
* **A part's global sign** (:func:`part_shot_oriented`, signed SHOT only): a part cloud's
  estimated normals get the sign whose descriptors agree better with the full shape's.

The orientation check of maps on a cloud part (:func:`spfc_core.orientation.point_orientations`)
still reads the signs: it is reliable where most of them are right (ground-truth maps score
0.82-0.98 on 15 of the 16 development cloud parts; michael shape_2, 25 % wrong, 0.55).
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Neighbours of the PCA normal estimate.
NORMAL_NEIGHBORS = 16
#: Part points whose descriptors are compared with the full shape's to choose the sign of the
#: part's estimated normals (:func:`part_shot_oriented`).
SIGN_SAMPLE = 500
#: Components of the orientation graph up to this size get their signs by a dense eigen-solve.
SPECTRAL_DENSE = 64


def has_estimated_normals(shape) -> bool:
    """Whether ``shape`` is a point cloud whose normals are estimated (its file gave none)."""
    return bool(shape.is_point_cloud and shape.point_normals is None)


def unsigned_shot_wanted(full, parts, mode: str = "auto") -> bool:
    """Whether the SHOT of a problem should be sign-invariant (``|cos|`` bins).

    Parameters
    ----------
    full : Shape
    parts : list of Shape
    mode : {"auto", "signed", "unsigned"}
        ``"auto"``: unsigned when any shape is a cloud with estimated normals
        (:func:`has_estimated_normals`), signed otherwise (meshes, clouds with file normals).
    """
    if mode == "signed":
        return False
    if mode == "unsigned":
        return True
    return any(has_estimated_normals(s) for s in (full, *parts))


def pca_normals(points: NDArray, k: int = NORMAL_NEIGHBORS) -> FloatArray:
    """(n, 3) unoriented unit normals: the least-variance direction of each k-NN set."""
    from .pointcloud import knn

    pts = np.asarray(points, dtype=np.float64)
    idx, _ = knn(pts, k)
    nb = pts[np.c_[np.arange(len(pts)), idx]]
    nb = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    return np.ascontiguousarray(vecs[:, :, 0])


def _reflected_agreement(pts: FloatArray, nrm: FloatArray, e: IntArray) -> FloatArray:
    """``n_i · R_e n_j`` for edges ``e = (i, j)``, ``R_e`` the reflection across the plane
    orthogonal to ``p_j - p_i``: +1 for consistently oriented normals of a circle through both
    points, however curved (where ``n_i · n_j`` alone is unreliable), and also for outward
    normals on the two sides of a thin sheet (where ``n_i · n_j = -1``)."""
    d = pts[e[:, 1]] - pts[e[:, 0]]
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    ni, nj = nrm[e[:, 0]], nrm[e[:, 1]]
    reflected = nj - 2.0 * np.einsum("ij,ij->i", nj, d)[:, None] * d
    return np.einsum("ij,ij->i", ni, reflected)


def orient_normals(points: NDArray, normals: NDArray, k: int = NORMAL_NEIGHBORS) -> FloatArray:
    """Consistently orient unit normals: signed-graph spectral signs, then outward per component.

    Two neighbours' normals agree by ``a_ij``, measured after reflecting one across the plane
    orthogonal to the edge (:func:`_reflected_agreement`, in the spirit of König & Gumhold
    2009). The signs ``s`` maximise ``Σ a_ij s_i s_j`` over the k-NN graph, relaxed to the
    leading eigenvector of the degree-normalised signed adjacency, per connected component: a
    global choice, where a propagation along a spanning tree (Hoppe et al. 1992) flips a
    whole region behind one misleading edge (coherent patches of 240-360 points on the
    SHREC'16 dog and david clouds). Each component is then flipped as a whole when its normals
    point, on average, towards its centroid.

    Parameters
    ----------
    points : (n, 3) ndarray
    normals : (n, 3) ndarray

    Returns
    -------
    (n, 3) ndarray
        ``normals`` with some rows negated.
    """
    from scipy.sparse.csgraph import connected_components
    from scipy.sparse.linalg import ArpackError, eigsh

    from .pointcloud import knn_edges

    pts = np.asarray(points, dtype=np.float64)
    nrm = np.array(normals, dtype=np.float64)
    n = len(pts)
    e = knn_edges(pts, k)
    agree = _reflected_agreement(pts, nrm, e)
    rows, cols = np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]]
    signed = sp.coo_matrix((np.r_[agree, agree], (rows, cols)), shape=(n, n)).tocsr()
    n_comp, labels = connected_components(signed, directed=False)
    for c in range(n_comp):
        members = np.flatnonzero(labels == c)
        sub = signed[members][:, members]
        deg = np.maximum(np.asarray(abs(sub).sum(axis=1)).ravel(), 1e-12)
        scale = sp.diags(1.0 / np.sqrt(deg))
        normalised = scale @ sub @ scale
        if len(members) <= SPECTRAL_DENSE:
            vec = np.linalg.eigh(normalised.toarray())[1][:, -1]
        else:
            try:
                vec = eigsh(normalised, k=1, which="LA", v0=np.ones(len(members)))[1][:, 0]
            except ArpackError:  # no convergence: the dense solve is exact, if slower
                vec = np.linalg.eigh(normalised.toarray())[1][:, -1]
        nrm[members[vec < 0]] *= -1.0
        centre = pts[members].mean(axis=0)
        if np.einsum("ij,ij->", nrm[members], pts[members] - centre) < 0:
            nrm[members] *= -1.0
    return nrm


def estimate_normals(points: NDArray, k: int = NORMAL_NEIGHBORS) -> FloatArray:
    """(n, 3) PCA normals over k-NN, consistently oriented (see :func:`orient_normals`)."""
    return orient_normals(points, pca_normals(points, k), k)


def descriptor_agreement(part_descr: NDArray, full_descr: NDArray) -> float:
    """Mean over part rows of the best cosine similarity with a full-shape row.

    Parameters
    ----------
    part_descr : (p, d) ndarray
    full_descr : (n, d) ndarray
        Unit-norm rows (SHOT); zero rows count as 0.
    """
    full = np.asarray(full_descr, dtype=np.float32)
    best = np.concatenate(
        [
            (np.asarray(chunk, dtype=np.float32) @ full.T).max(axis=1)
            for chunk in np.array_split(part_descr, max(1, len(part_descr) // 256))
        ]
    )
    return float(best.mean())


def part_shot_oriented(part, full_descr: NDArray, **shot_kwargs) -> FloatArray:
    """SHOT descriptors of a part, with the sign of its normals resolved against the full shape.

    A part cloud's estimated normals are consistent but their global sign is a guess (the
    centroid test of :func:`orient_normals` has no outside to go by on an open piece). SHOT is
    not sign-invariant, so both signs are tried and the one whose descriptors agree better
    with the full shape's (:func:`descriptor_agreement` on :data:`SIGN_SAMPLE` evenly spaced
    points) is kept. Meshes, clouds with normals from their file, and sign-invariant SHOT
    (``sign_invariant=True`` in ``shot_kwargs``) are computed as given.

    Parameters
    ----------
    part : Shape
    full_descr : (n, d) ndarray
        SHOT of the full shape, same parameters.
    **shot_kwargs
        Passed to :func:`spfc_core.descriptors.shot` (``radius``, ``n_bins``, ``variant``,
        ``sign_invariant``).

    Returns
    -------
    (n_part, d) ndarray
    """
    from .descriptors import shot

    if not has_estimated_normals(part) or shot_kwargs.get("sign_invariant", False):
        return shot(part, **shot_kwargs)
    normals = np.asarray(part.vertex_normals)
    sample = np.unique(np.linspace(0, part.n_vertices - 1, SIGN_SAMPLE).astype(np.int64))
    best, best_score = None, -np.inf
    for sign in (1.0, -1.0):
        descr = shot(part, normals=sign * normals, **shot_kwargs)
        score = descriptor_agreement(descr[sample], full_descr)
        log.debug("%s: normals x %+g, descriptor agreement %.4f", part.source, sign, score)
        if score > best_score:
            best, best_score = descr, score
    return best
