"""Multi-part problems: cutting a shape into pieces and composing their ground truth.

:func:`split_into_pieces` labels the faces of a shape with ``m`` connected, area-balanced
pieces (additively weighted geodesic Voronoi cells on the face graph, see its docstring);
:func:`make_multipart` turns the pieces into separate :class:`~spfc_core.mesh.Shape` objects
with composed ground truth, optionally dropping one piece and punching holes.
:func:`shrec16_multipart` and :func:`faust_multipart` build such problems from the benchmark
layouts.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components, dijkstra

from ..errors import GroundTruthError, InputError, MeshError
from ..mesh import Shape
from .groundtruth import GroundTruth
from .layouts import FaustR, Shrec16Partial

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


# ============================================================================================
# Splitting into pieces
# ============================================================================================


def face_adjacency_graph(shape: Shape) -> sp.csr_matrix:
    """(f, f) symmetric graph of faces sharing an edge, weighted by centroid distance.

    Faces around a non-manifold edge are chained. If the edge graph is disconnected although
    the mesh is vertex-connected (pinched vertices), faces sharing a vertex are linked too.
    """
    f = shape.faces
    nf = len(f)
    cent = shape.vertices[f].mean(axis=1)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e.sort(axis=1)
    fid = np.tile(np.arange(nf), 3)
    _, eid = np.unique(e, axis=0, return_inverse=True)
    eid = eid.ravel()
    order = np.lexsort((fid, eid))
    eid, fid = eid[order], fid[order]
    same = eid[1:] == eid[:-1]
    a, b = fid[:-1][same], fid[1:][same]
    g = _weighted_graph(a, b, cent, nf)
    ncomp, _ = connected_components(g, directed=False)
    if ncomp > 1 and shape.n_components == 1:
        inc = sp.csr_matrix(
            (np.ones(3 * nf), (np.repeat(np.arange(nf), 3), f.ravel())),
            shape=(nf, shape.n_vertices),
        )
        share = sp.triu(inc @ inc.T, k=1).tocoo()
        g = _weighted_graph(share.row, share.col, cent, nf)
    return g


def _weighted_graph(a: NDArray, b: NDArray, cent: FloatArray, n: int) -> sp.csr_matrix:
    w = np.linalg.norm(cent[a] - cent[b], axis=1)
    w = np.maximum(w, 1e-12 * max(float(w.max(initial=0.0)), 1e-300))
    g = sp.coo_matrix((np.r_[w, w], (np.r_[a, b], np.r_[b, a])), shape=(n, n)).tocsr()
    g.sum_duplicates()
    return g


def _label_components(graph: sp.csr_matrix, labels: IntArray) -> IntArray:
    """Connected components of the subgraph of edges joining faces of the same label."""
    coo = graph.tocoo()
    keep = labels[coo.row] == labels[coo.col]
    sub = sp.coo_matrix(
        (np.ones(int(keep.sum())), (coo.row[keep], coo.col[keep])), shape=graph.shape
    )
    _, comp = connected_components(sub, directed=False)
    return comp


def _make_connected(graph: sp.csr_matrix, labels: IntArray, areas: FloatArray) -> IntArray:
    """Reassign every label's stray islands (all but its largest-area one) to a neighbour."""
    labels = labels.copy()
    coo = graph.tocoo()
    for _ in range(len(labels)):
        comp = _label_components(graph, labels)
        ncomp = int(comp.max()) + 1
        comp_label = np.zeros(ncomp, dtype=np.int64)
        comp_label[comp] = labels
        comp_area = np.bincount(comp, weights=areas, minlength=ncomp)
        main = np.full(int(labels.max()) + 1, -1)
        for c in np.argsort(comp_area):  # ascending: the largest ends up stored
            main[comp_label[c]] = c
        stray = np.ones(ncomp, dtype=bool)
        stray[main[main >= 0]] = False
        if not stray.any():
            return labels
        # Neighbour label with the most shared edges for each stray component.
        cr = comp[coo.row]
        cross = stray[cr] & (labels[coo.row] != labels[coo.col])
        votes = sp.coo_matrix(
            (np.ones(int(cross.sum())), (cr[cross], labels[coo.col][cross])),
            shape=(ncomp, int(labels.max()) + 1),
        ).tocsr()
        new_label = np.asarray(votes.argmax(axis=1)).ravel()
        has_nb = np.asarray(votes.sum(axis=1)).ravel() > 0
        move = stray & has_nb
        if not move.any():
            raise MeshError("split", "cannot make pieces connected (isolated face islands)")
        # Move one island per label at a time would be slower; moving all is safe because each
        # move merges an island into a neighbour it touches (the island count strictly drops).
        face_move = move[comp]
        labels[face_move] = new_label[comp[face_move]]
    return labels


def split_into_pieces(
    shape: Shape, m: int = 3, seed: int = 0, tol: float = 0.02, max_iter: int = 300
) -> IntArray:
    """Label the faces of ``shape`` with ``m`` connected pieces of roughly equal area.

    Method: ``m`` seed faces by farthest-point sampling on the face graph (geodesic
    approximation: Dijkstra over centroid distances), the first one farthest from a face drawn
    with ``seed``; then an additively weighted geodesic Voronoi partition,
    ``label(f) = argmin_i d_i(f) + b_i``, whose offsets ``b_i`` are adjusted until every cell
    holds ``area / m`` within ``tol`` (or the best partition after ``max_iter`` steps). Such
    cells are connected along shortest paths to their seed; remaining stray islands (ties)
    are merged into a neighbouring piece.

    Parameters
    ----------
    shape : Shape
        A connected mesh.
    m : int
        Number of pieces.
    seed : int
        Random seed; the result is deterministic given it.
    tol : float
        Target relative deviation of each piece's area from ``area / m``.

    Returns
    -------
    (f,) int64 ndarray
        Piece label in ``[0, m)`` of every face.
    """
    m = int(m)
    if m < 1:
        raise InputError("m", f"number of pieces must be >= 1, got {m}")
    if shape.n_faces < m:
        raise MeshError(shape.source, f"{shape.n_faces} faces cannot be split into {m} pieces")
    if shape.n_components != 1:
        raise MeshError(
            shape.source,
            f"has {shape.n_components} connected components; splitting needs a connected shape",
        )
    if m == 1:
        return np.zeros(shape.n_faces, dtype=np.int64)
    graph = face_adjacency_graph(shape)
    areas = shape.face_areas
    rng = np.random.default_rng(seed)
    start = int(rng.integers(shape.n_faces))
    d0 = dijkstra(graph, directed=False, indices=start)
    seeds = [int(np.argmax(np.where(np.isfinite(d0), d0, -1)))]
    dist = [dijkstra(graph, directed=False, indices=seeds[0])]
    while len(seeds) < m:
        dmin = np.min(dist, axis=0)
        seeds.append(int(np.argmax(np.where(np.isfinite(dmin), dmin, -1))))
        dist.append(dijkstra(graph, directed=False, indices=seeds[-1]))
    d = np.stack(dist, axis=1)  # (f, m)
    if not np.isfinite(d).all():
        raise MeshError(shape.source, "face graph is disconnected; cannot split")
    labels = _balanced_voronoi(d, areas, tol, max_iter)
    labels = _make_connected(graph, labels, areas)
    if len(np.unique(labels)) != m:
        raise MeshError(shape.source, f"splitting into {m} pieces left an empty piece")
    return labels


def _balanced_voronoi(d: FloatArray, areas: FloatArray, tol: float, max_iter: int) -> IntArray:
    """Offsets ``b`` with ``argmin_i d[:, i] + b_i`` cells of equal area (sign-adaptive steps).

    Increasing ``b_i`` shrinks cell ``i`` monotonically; each offset moves against its cell's
    area excess with its own step, which grows while the sign persists and halves on a flip.
    """
    m = d.shape[1]
    target = areas.sum() / m
    step = np.full(m, 0.05 * float(d.max()))
    b = np.zeros(m)
    best, best_dev = None, np.inf
    prev = np.zeros(m)
    for _ in range(max_iter):
        lab = np.argmin(d + b, axis=1)
        err = np.bincount(lab, weights=areas, minlength=m) / target - 1.0
        dev = float(np.abs(err).max())
        if dev < best_dev:
            best, best_dev = lab, dev
        if dev <= tol:
            break
        sign = np.sign(err)
        flip = sign * prev < 0
        step = np.where(flip, 0.5 * step, np.where(sign * prev > 0, 1.2 * step, step))
        prev = sign
        b += step * sign * np.minimum(np.abs(err), 1.0)
    log.debug("balanced Voronoi: max relative area deviation %.3f", best_dev)
    return best.astype(np.int64)


def piece_faces_submesh(shape: Shape, face_mask: NDArray, name: str) -> tuple[Shape, IntArray]:
    """Sub-mesh made of the selected faces.

    Returns
    -------
    shape : Shape
        Vertices in ``shape``'s relative order.
    kept : (n_sub,) int64 ndarray
        Index in ``shape`` of every sub-mesh vertex.
    """
    faces = shape.faces[np.asarray(face_mask, dtype=bool)]
    kept = np.unique(faces.ravel())
    remap = -np.ones(shape.n_vertices, dtype=np.int64)
    remap[kept] = np.arange(len(kept))
    return Shape(shape.vertices[kept], remap[faces], name, shape.source), kept


def _vertex_graph(shape: Shape) -> sp.csr_matrix:
    e = shape.edges
    w = np.linalg.norm(shape.vertices[e[:, 0]] - shape.vertices[e[:, 1]], axis=1)
    n = shape.n_vertices
    return sp.coo_matrix(
        (np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)
    ).tocsr()


def punch_holes(
    piece: Shape,
    n_holes: int,
    radius: float,
    rng: np.random.Generator,
    min_vertices: int = 30,
    max_tries: int = 20,
) -> tuple[Shape, IntArray]:
    """Remove the faces inside ``n_holes`` small geodesic balls, keeping the piece connected.

    Centres are drawn at least ``2 * radius`` (graph distance) from the current boundary, so
    holes are interior and do not merge with each other or the boundary.

    Returns
    -------
    shape : Shape
        The holed piece.
    kept : (n_new,) int64 ndarray
        Index in ``piece`` of every remaining vertex.
    """
    kept = np.arange(piece.n_vertices, dtype=np.int64)
    cur = piece
    for h in range(int(n_holes)):
        g = _vertex_graph(cur)
        bnd = cur.boundary_vertices
        if len(bnd):
            dist_b = dijkstra(g, directed=False, indices=bnd, min_only=True)
        else:
            dist_b = np.full(cur.n_vertices, np.inf)
        cand = np.flatnonzero(dist_b > 2 * radius)
        done = False
        for _ in range(max_tries if len(cand) else 0):
            c = int(cand[rng.integers(len(cand))])
            ball = dijkstra(g, directed=False, indices=c, limit=radius) <= radius
            fmask = ~ball[cur.faces].any(axis=1)
            new, sub_kept = piece_faces_submesh(cur, fmask, cur.name)
            if new.n_vertices >= min_vertices and new.n_components == 1:
                cur, kept, done = new, kept[sub_kept], True
                break
        if not done:
            log.warning(
                "%s: no room for hole %d of %d (radius %.3g); skipped",
                piece.name,
                h + 1,
                n_holes,
                radius,
            )
            break
    return cur, kept


# ============================================================================================
# Multi-part problems
# ============================================================================================


@dataclass(eq=False)
class MultiPartProblem:
    """A full shape and several parts with ground truth.

    Attributes
    ----------
    full : Shape
    parts : list of Shape
    gts : list of GroundTruth
        ``gts[i]`` maps ``parts[i]``'s vertices to ``full``'s (``-1`` = unknown).
    name : str
    null_region : (n_full,) bool ndarray
        Full vertices covered by no part (the region X'_0 of the paper): the complement of
        the union of the parts' closed ground-truth images (see :func:`gt_image_region`).
    piece_of_source : list of (n_i,) int64 ndarray
        Index of each part vertex in the source shape the parts were cut from.
    metadata : dict
        Generation parameters (``m``, ``seed``, ``drop_piece``, ``holes``, ...).
    """

    full: Shape
    parts: list[Shape]
    gts: list[GroundTruth]
    name: str
    null_region: BoolArray
    piece_of_source: list[IntArray]
    metadata: dict = field(default_factory=dict)

    @property
    def n_parts(self) -> int:
        return len(self.parts)

    def part_regions(self, rings: int | None = None) -> list[BoolArray]:
        """(n_full,) bool image region of every part (closing by ``rings`` one-rings).

        ``rings`` defaults to the value used for :attr:`null_region`.
        """
        if rings is None:
            rings = int(self.metadata.get("close_rings", 1))
        return [gt_image_region(self.full, gt.vertex_map, rings) for gt in self.gts]


def gt_image_region(full: Shape, vertex_map: NDArray, rings: int = 1) -> BoolArray:
    """Region of ``full`` covered by a vertex map: morphological closing of its image.

    Closing (dilate then erode by ``rings`` one-rings) fills sampling gaps of a sparse map
    without pushing the region past its true boundary.

    Returns
    -------
    (n_full,) bool ndarray
    """
    from ..evaluate import gt_region

    return gt_region(full, vertex_map, rings=max(int(rings), 0), mode="close")


def make_multipart(
    source: Shape,
    full: Shape,
    gt: GroundTruth,
    m: int = 3,
    seed: int = 0,
    drop_piece: int | None = None,
    holes: int = 0,
    name: str | None = None,
    hole_radius: float = 0.05,
    min_vertices: int = 30,
    close_rings: int | None = None,
) -> MultiPartProblem:
    """Cut ``source`` into ``m`` pieces and build a multi-part problem against ``full``.

    Parameters
    ----------
    source : Shape
        Deformed shape to cut (e.g. a SHREC'16 partial or a FAUST pose).
    full : Shape
        Target full shape.
    gt : GroundTruth
        ``source → full`` ground truth (``source.n_vertices`` rows).
    m : int
        Number of pieces (see :func:`split_into_pieces`).
    seed : int
        Seed of the split and the holes; the problem is deterministic given it.
    drop_piece : int, optional
        Index of a piece to leave out (a missing part).
    holes : int
        Number of holes punched in *each* part.
    hole_radius : float
        Hole radius as a fraction of ``sqrt(area(source))`` (graph-geodesic ball).
    min_vertices : int
        Every part must keep at least this many vertices.
    close_rings : int, optional
        Rings of the closing that turns the parts' ground-truth images into covered regions
        (see :func:`gt_image_region`). Default: 1 for dense ground truth, 2 when it covers less
        than 95 % of the source (FAUST_r .vts maps cover about 70 %; one ring leaves about 1 %
        of the full shape's area as spurious null region there, two rings about 0.1 %).

    Returns
    -------
    MultiPartProblem
        Parts keep the source's vertex order restricted to the piece.
    """
    if not isinstance(source, Shape) or not isinstance(full, Shape):
        raise InputError("make_multipart", "source and full must be Shape objects")
    if gt.n_part != source.n_vertices:
        raise GroundTruthError(
            gt.source,
            f"has {gt.n_part} rows but source {source.name!r} has {source.n_vertices} vertices",
        )
    gt.check(full)
    if drop_piece is not None and not 0 <= int(drop_piece) < int(m):
        raise InputError("drop_piece", f"must be in [0, {int(m) - 1}], got {drop_piece}")
    if int(holes) < 0:
        raise InputError("holes", f"must be >= 0, got {holes}")
    if int(seed) < 0:
        raise InputError("seed", f"must be >= 0, got {seed}")
    name = name or f"{source.name}_m{m}_s{seed}"
    labels = split_into_pieces(source, m, seed)
    radius = float(hole_radius) * float(np.sqrt(source.area))
    parts, gts, pos = [], [], []
    piece_area = np.bincount(labels, weights=source.face_areas, minlength=m)
    for i in range(m):
        if drop_piece is not None and i == int(drop_piece):
            continue
        piece, kept = piece_faces_submesh(source, labels == i, f"{name}_part{len(parts)}")
        if holes:
            rng = np.random.default_rng([int(seed), i, 7919])
            piece, sub = punch_holes(piece, holes, radius, rng, min_vertices)
            kept = kept[sub]
        if piece.n_vertices < min_vertices or piece.n_components != 1:
            raise MeshError(
                source.source,
                f"piece {i} of {name} has {piece.n_vertices} vertices and "
                f"{piece.n_components} components; need >= {min_vertices} vertices, connected",
            )
        parts.append(piece)
        gts.append(gt.restrict(kept))
        pos.append(kept)
    if close_rings is None:
        close_rings = 1 if gt.coverage >= 0.95 else 2
    covered = np.zeros(full.n_vertices, dtype=bool)
    for g in gts:
        covered |= gt_image_region(full, g.vertex_map, close_rings)
    meta = {
        "m": int(m),
        "seed": int(seed),
        "drop_piece": None if drop_piece is None else int(drop_piece),
        "holes": int(holes),
        "hole_radius": float(hole_radius),
        "close_rings": int(close_rings),
        "source_name": source.name,
        "full_name": full.name,
        "source_n_vertices": source.n_vertices,
        "piece_area_fraction": (piece_area / piece_area.sum()).tolist(),
        "gt_source": gt.source,
    }
    return MultiPartProblem(full, parts, gts, name, ~covered, pos, meta)


def shrec16_multipart(
    root: str | Path | Shrec16Partial,
    subset: str = "cuts",
    classes: Iterable[str] | None = None,
    per_class: int | None = None,
    m: int = 3,
    seed: int = 0,
    drop_piece: int | None = None,
    holes: int = 0,
) -> Iterator[MultiPartProblem]:
    """Multi-part problems from SHREC'16: every partial cut into ``m`` pieces, matched to its
    null shape.

    The null region is every null-shape vertex not in the (closed) image of a piece, so it
    includes what the benchmark's cut removed.

    Parameters
    ----------
    per_class : int, optional
        At most this many partials per class (first ones in numeric order).
    """
    ds = root if isinstance(root, Shrec16Partial) else Shrec16Partial(root)
    counts: dict[str, int] = {}
    for name in ds.partials(subset, classes):
        cls = ds.class_of(name)
        if per_class is not None and counts.get(cls, 0) >= per_class:
            continue
        counts[cls] = counts.get(cls, 0) + 1
        part, full, gt, _ = ds.load(name)
        prob = make_multipart(
            part,
            full,
            gt,
            m=m,
            seed=seed,
            drop_piece=drop_piece,
            holes=holes,
            name=f"{name}_m{m}_s{seed}",
        )
        prob.metadata.update(dataset="shrec16_partial", partial=name, cls=cls)
        yield prob


def faust_cut(m: int, drop_piece: int | None = None) -> tuple[int, int | None]:
    """How a FAUST_r scan is cut for an ``m``-part problem: ``(pieces, drop_piece)``.

    A whole scan is not a partial shape, so ``m = 1`` (the pairwise variant) cuts the scan in
    two and drops piece 1, leaving the single partial fragment (about half the body) that
    ``spfc make-multipart --parts 2 --drop-piece 1`` gives. Other ``m`` are cut as asked.
    """
    m = int(m)
    if m != 1:
        return m, drop_piece
    if drop_piece is not None:
        raise InputError("drop_piece", "the pairwise FAUST_r variant (m = 1) already drops one")
    return 2, 1


def faust_problem_name(i: int, j: int, m: int, seed: int, holes: int = 0) -> str:
    """Name of the FAUST_r multi-part problem scan ``i`` → scan ``j`` (see :func:`faust_cut`)."""
    pieces, drop = faust_cut(m)
    cut = f"m{pieces}" if drop is None else f"m{pieces}_drop{drop}"
    name = f"{FaustR.name(i)}_to_{FaustR.name(j)}_{cut}_s{seed}"
    return name + (f"_h{holes}" if holes else "")


def faust_multipart(
    root: str | Path | FaustR,
    pairs: Iterable[tuple[int, int]] | None = None,
    m: int = 3,
    seed: int = 0,
    drop_piece: int | None = None,
    holes: int = 0,
    cross_subject: bool = False,
) -> Iterator[MultiPartProblem]:
    """Multi-part problems from FAUST_r: pieces of scan ``i`` matched to scan ``j``.

    Parameters
    ----------
    pairs : iterable of (i, j), optional
        Default: :meth:`FaustR.multipart_pairs` (for each subject ``s``, scan ``10 s + 1`` cut
        and matched to scan ``10 s``, or with ``cross_subject`` to scan ``10 ((s + 1) mod 10)``
        of the next subject).
    m : int
        Number of parts; ``1`` is the pairwise variant, one partial fragment (see
        :func:`faust_cut`).

    Notes
    -----
    The ground truth comes from the template correspondences (``.vts``) and is sparse (about
    70 % of the vertices): unmapped vertices keep ``-1``.
    """
    ds = root if isinstance(root, FaustR) else FaustR(root)
    if pairs is None:
        pairs = ds.multipart_pairs(cross_subject)
    pieces, drop = faust_cut(m, drop_piece)
    for i, j in pairs:
        src, full = ds.shape(i), ds.shape(j)
        gt = ds.pair_gt(i, j)
        if drop_piece is None:
            name = faust_problem_name(i, j, m, seed)
        else:
            name = f"{ds.name(i)}_to_{ds.name(j)}_m{m}_s{seed}"
        prob = make_multipart(
            src, full, gt, m=pieces, seed=seed, drop_piece=drop, holes=holes, name=name
        )
        prob.metadata.update(
            dataset="faust_r",
            source_index=int(i),
            full_index=int(j),
            subject=ds.subject(i),
            full_subject=ds.subject(j),
            cross_subject=ds.subject(i) != ds.subject(j),
        )
        yield prob


__all__ = [
    "MultiPartProblem",
    "face_adjacency_graph",
    "faust_cut",
    "faust_multipart",
    "faust_problem_name",
    "gt_image_region",
    "make_multipart",
    "piece_faces_submesh",
    "punch_holes",
    "shrec16_multipart",
    "split_into_pieces",
]
