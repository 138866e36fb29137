"""Orientation of part → full point maps: extrinsic checks and multi-hypothesis refinement.

Laplacian eigenfunctions and spectral descriptors are the same on a shape and on its mirror
image, so a spectral refinement (ZoomOut) has equally good fixed points at a map and at the
map composed with a near-symmetry of the region: a left–right flip, or a tube turned about
its axis. Extrinsic cues tell them apart within a part: the surface normals (a mirror map
reverses the orientation of every triangle) and SHOT, whose local reference frames are
right-handed (a turned or mirrored map matches the wrong side of the surface).

What is here
------------
* :func:`orientation_score` — area-weighted share of the part's triangles whose image keeps
  its orientation (+1: orientation-preserving, −1: a mirror map), measured on the low-pass
  filtered image of the map so that single mismatched vertices do not count.
* :func:`orientation_operator`, :func:`orientation_commutativity` — the orientation term of
  Ren et al. 2018 (BCICP): ``f ↦ ⟨n, ∇f × ∇g⟩`` for a descriptor ``g``, reduced to the
  spectral bases; a functional map that preserves orientation commutes with it.
* :func:`symmetric_candidates` — the map composed with the region's extrinsic near-symmetries
  (reflections in, and half-turns about, the principal axes of the localised region).
* :func:`choose_orientation` — multi-hypothesis step of the refinement: score the refined map
  and its symmetric candidates by :func:`candidate_energy` (descriptor residual plus the
  orientation penalty), refine the best challengers with ZoomOut, keep the lowest energy.

All maps are ``(n_part,)`` int64 arrays of full-shape vertex indices (no ``-1``). The meshes'
faces must be consistently oriented and a part's orientation must agree with the full shape's
(true for meshes cut from, or sampled like, the same kind of surface); a part with flipped
faces would make every map look reversed.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .errors import InputError
from .knn import nearest_neighbors
from .mesh import Shape

log = logging.getLogger(__name__)


@dataclass
class OrientationConfig:
    """Parameters of the multi-hypothesis orientation step (:func:`choose_orientation`).

    Attributes
    ----------
    lowpass_k : int
        Part eigenfunctions the map's image is filtered with before triangle orientations are
        measured (:func:`orientation_score`).
    orientation_weight : float
        Weight of the orientation penalty ``(1 − o) / 2`` against the mean descriptor distance
        (SHOT rows have unit norm, so distances lie in [0, 2]).
    n_refined : int
        Challengers (best raw energy first) refined by the full ZoomOut.
    margin : float
        A refined challenger replaces the map only if its energy is lower by this much.
    polish : bool
        Run :func:`orientation_trimmed_zoomout` on the kept map (it repairs maps of which a
        patch is reversed, which no global symmetry undoes).
    polish_k0 : tuple of int
        First part sizes of that restart: one restart from each, the lowest
        :func:`candidate_energy` is kept. Where a restart ends depends on its first size (a
        reversed patch is carried back from one size and stays a fixed point from another), so
        a single size is a knife's edge; the energy tells the restarts apart.
    polish_step : int
    polish_extra : int
        Extra iterations at the final size.
    good_level : float
        A part vertex takes part in the functional-map fit when the area-weighted mean of its
        faces' orientations exceeds this.
    """

    lowpass_k: int = 30
    orientation_weight: float = 0.1
    n_refined: int = 2
    margin: float = 0.0
    polish: bool = True
    polish_k0: tuple[int, ...] = (16, 12, 10, 8)
    polish_step: int = 4
    polish_extra: int = 2
    good_level: float = 0.5


@dataclass
class OrientationChoice:
    """What :func:`choose_orientation` did for one part.

    Attributes
    ----------
    p2p : (n_part,) int64 ndarray
        The kept map.
    label : str
        ``"refined"`` (the input map) or the symmetry that won, e.g. ``"reflect(0)"``.
    energy : float
        :func:`candidate_energy` of the kept map.
    orientation : float
        :func:`orientation_score` of the kept map.
    energies : dict of str to float
        Energy of every candidate scored (raw for the ones not refined).
    """

    p2p: NDArray[np.int64]
    label: str
    energy: float
    orientation: float
    energies: dict[str, float] = field(default_factory=dict)


def _check_map(p2p: NDArray, part: Shape, full: Shape) -> NDArray[np.int64]:
    p2p = np.asarray(p2p)
    if p2p.shape != (part.n_vertices,) or not np.issubdtype(p2p.dtype, np.integer):
        raise InputError("p2p", f"must be a ({part.n_vertices},) integer array, got {p2p.shape}")
    if p2p.size and (p2p.min() < 0 or p2p.max() >= full.n_vertices):
        raise InputError("p2p", f"indices must be in [0, {full.n_vertices - 1}] (no -1)")
    return p2p.astype(np.int64, copy=False)


def face_orientations(
    part: Shape, full: Shape, p2p: NDArray, evecs_part: NDArray, lowpass_k: int = 30
) -> NDArray[np.float64]:
    """Signed orientation of every part triangle's image.

    The full-shape positions ``V_Y[T(x)]`` are projected on the part's first ``lowpass_k``
    eigenfunctions (a smooth image of the map), every part triangle is carried by that image
    and its normal compared with the full shape's normals at the targets.

    Parameters
    ----------
    part, full : Shape
    p2p : (n_part,) int64 ndarray
    evecs_part : (n_part, >= 1) ndarray
        Mass-orthonormal part eigenvectors.
    lowpass_k : int

    Returns
    -------
    (n_faces_part,) float64 ndarray
        +1 where the image keeps the triangle's orientation, −1 where it reverses it, 0 for
        degenerate images.
    """
    p2p = _check_map(p2p, part, full)
    k = int(min(max(lowpass_k, 1), evecs_part.shape[1]))
    basis = np.asarray(evecs_part[:, :k], dtype=np.float64)
    image = basis @ (basis.T @ (part.mass[:, None] * full.vertices[p2p]))
    f = part.faces
    normal_img = np.cross(image[f[:, 1]] - image[f[:, 0]], image[f[:, 2]] - image[f[:, 0]])
    normal_tgt = full.vertex_normals[p2p[f]].sum(axis=1)
    return np.sign(np.einsum("ij,ij->i", normal_img, normal_tgt))


#: Neighbours of the fan around every point of a point-cloud part (:func:`point_orientations`).
FAN_NEIGHBORS = 8


def point_orientations(
    part: Shape,
    full: Shape,
    p2p: NDArray,
    evecs_part: NDArray,
    lowpass_k: int = 30,
    k: int = FAN_NEIGHBORS,
) -> NDArray[np.float64]:
    """Signed orientation of the image of every point's neighbour fan (point-cloud parts).

    A cloud has no triangles: the ``k`` nearest neighbours of every part point, ordered by
    angle around its (estimated) normal, make a fan of triangles, counter-clockwise as a
    mesh's faces are around their normals. The fan is carried by the low-pass image of the
    map (as in :func:`face_orientations`) and its area vector compared with the sum of the
    full shape's normals at the targets of the point and its neighbours. Fan triangles
    across an angular gap larger than π (a boundary) are left out.

    Returns
    -------
    (n_part,) float64 ndarray
        +1 where the image keeps the fan's orientation, −1 where it reverses it, 0 for
        degenerate images.
    """
    from .pointcloud import knn

    p2p = _check_map(p2p, part, full)
    kk = int(min(max(lowpass_k, 1), evecs_part.shape[1]))
    basis = np.asarray(evecs_part[:, :kk], dtype=np.float64)
    image = basis @ (basis.T @ (part.mass[:, None] * full.vertices[p2p]))
    pts = part.vertices
    nrm = np.asarray(part.vertex_normals, dtype=np.float64)
    idx, _ = knn(pts, k)
    helper = np.where(np.abs(nrm[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    u = np.cross(nrm, helper)
    u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-300)
    v = np.cross(nrm, u)
    d = pts[idx] - pts[:, None, :]
    ang = np.arctan2(np.einsum("nkj,nj->nk", d, v), np.einsum("nkj,nj->nk", d, u))
    order = np.argsort(ang, axis=1)
    ring = np.take_along_axis(idx, order, axis=1)
    a_sorted = np.take_along_axis(ang, order, axis=1)
    gap = np.diff(np.c_[a_sorted, a_sorted[:, :1] + 2.0 * np.pi], axis=1)
    nxt = np.roll(ring, -1, axis=1)
    e1 = image[ring] - image[:, None, :]
    e2 = image[nxt] - image[:, None, :]
    area = (np.cross(e1, e2) * (gap < np.pi)[:, :, None]).sum(axis=1)
    fn = np.asarray(full.vertex_normals)
    target = fn[p2p] + fn[p2p[idx]].sum(axis=1)
    return np.sign(np.einsum("ij,ij->i", area, target))


def orientation_score(
    part: Shape, full: Shape, p2p: NDArray, evecs_part: NDArray, lowpass_k: int = 30
) -> float:
    """Area-weighted mean of :func:`face_orientations`, in [−1, 1] (a point-cloud part: the
    mass-weighted mean of :func:`point_orientations`).

    Correct maps measured 0.92–1.0 on the demo and SHREC'16; a mirror map is near −1, a map
    whose one half is reversed near 0.
    """
    if part.is_point_cloud:
        s = point_orientations(part, full, p2p, evecs_part, lowpass_k)
        w = part.mass
    else:
        s = face_orientations(part, full, p2p, evecs_part, lowpass_k)
        w = part.face_areas
    return float(np.sum(w * s) / max(float(w.sum()), 1e-300))


def descriptor_residual(
    desc_part: NDArray, desc_full: NDArray, p2p: NDArray, mass_part: NDArray
) -> float:
    """Area-weighted mean distance ``||F_X(x) − G_Y(T(x))||`` between matched descriptors."""
    d = np.linalg.norm(np.asarray(desc_part) - np.asarray(desc_full)[p2p], axis=1)
    m = np.asarray(mass_part, dtype=np.float64)
    return float(np.sum(m * d) / max(float(m.sum()), 1e-300))


def candidate_energy(descriptor: float, orientation: float, weight: float) -> float:
    """Energy of a candidate map: descriptor residual + ``weight · (1 − orientation) / 2``."""
    return float(descriptor + weight * 0.5 * (1.0 - orientation))


# --------------------------------------------------------------------------------------------
# BCICP orientation operator
# --------------------------------------------------------------------------------------------


def _face_gradients(shape: Shape, values: NDArray) -> NDArray:
    """Per-face gradients of vertex functions, ``(f, 3, c)`` for ``values`` ``(n, c)``."""
    v, f = shape.vertices, shape.faces
    normals = shape.face_normals
    area2 = 2.0 * np.maximum(shape.face_areas, 1e-300)
    grad = np.zeros((len(f), 3, values.shape[1]))
    for a in range(3):
        b, c = (a + 1) % 3, (a + 2) % 3
        edge = v[f[:, c]] - v[f[:, b]]  # edge opposite vertex a, counter-clockwise
        rot = np.cross(normals, edge) / area2[:, None]  # (f, 3)
        grad += rot[:, :, None] * values[f[:, a]][:, None, :]
    return grad


def orientation_operator(shape: Shape, g: NDArray, evecs: NDArray) -> NDArray[np.float64]:
    """The operator ``f ↦ ⟨n, ∇f × ∇g⟩`` of Ren et al. 2018 in a spectral basis.

    Parameters
    ----------
    shape : Shape
    g : (n,) ndarray
        A descriptor function on the shape.
    evecs : (n, k) ndarray
        Mass-orthonormal basis.

    Returns
    -------
    (k, k) ndarray
        ``Φᵀ M O(Φ)``, where ``O(φ)`` is averaged from faces to vertices by area.
    """
    g = np.asarray(g, dtype=np.float64).reshape(-1, 1)
    phi = np.asarray(evecs, dtype=np.float64)
    grad_g = _face_gradients(shape, g)[:, :, 0]  # (f, 3)
    grad_phi = _face_gradients(shape, phi)  # (f, 3, k)
    cross = np.cross(grad_phi, grad_g[:, :, None], axisa=1, axisb=1, axisc=1)
    face_val = np.einsum("fd,fdk->fk", shape.face_normals, cross)  # (f, k)
    w = shape.face_areas / 3.0
    vert = np.zeros((shape.n_vertices, phi.shape[1]))
    for a in range(3):
        np.add.at(vert, shape.faces[:, a], w[:, None] * face_val)
    vert /= np.maximum(shape.mass, 1e-300)[:, None]
    return phi.T @ (shape.mass[:, None] * vert)


def orientation_commutativity(C: NDArray, op_part: NDArray, op_full: NDArray) -> float:
    """Relative commutativity defect of ``C = C_{Y→X}`` (k_p × k_f) with the operators.

    ``||O_X C − C O_Y||² / (||O_X C||² + ||C O_Y||²)``: 0 for an orientation-preserving map
    that commutes exactly, 1 when the two sides are orthogonal, 2 when ``O_X C = −C O_Y`` (the
    orientation-reversing case).
    """
    kp, kf = C.shape
    left = op_part[:kp, :kp] @ C
    right = C @ op_full[:kf, :kf]
    den = float(np.sum(left**2) + np.sum(right**2))
    return float(np.sum((left - right) ** 2) / max(den, 1e-300))


# --------------------------------------------------------------------------------------------
# Orientation-trimmed ZoomOut
# --------------------------------------------------------------------------------------------


def consistent_vertices(
    part: Shape, full: Shape, p2p: NDArray, evecs_part: NDArray, cfg: OrientationConfig
) -> NDArray[np.int64]:
    """Part vertices whose incident faces' images keep their orientation (area-weighted mean
    of :func:`face_orientations` above ``cfg.good_level``)."""
    if part.is_point_cloud:
        po = point_orientations(part, full, p2p, evecs_part, cfg.lowpass_k)
        return np.flatnonzero(po > cfg.good_level)
    fo = face_orientations(part, full, p2p, evecs_part, cfg.lowpass_k) * part.face_areas
    acc = np.zeros(part.n_vertices)
    wsum = np.zeros(part.n_vertices)
    for a in range(3):
        np.add.at(acc, part.faces[:, a], fo)
        np.add.at(wsum, part.faces[:, a], part.face_areas)
    return np.flatnonzero(acc > cfg.good_level * np.maximum(wsum, 1e-300))


def orientation_trimmed_zoomout(
    part: Shape,
    full: Shape,
    p2p: NDArray,
    evecs_part: NDArray,
    evecs_full: NDArray,
    r: float,
    mask: NDArray | None,
    cfg: OrientationConfig | None = None,
    cancel: Callable[[], bool] | None = None,
    k0: int | None = None,
) -> NDArray[np.int64]:
    """ZoomOut restarted from ``p2p`` whose functional maps are fitted only on the vertices
    where the current map keeps the orientation (:func:`consistent_vertices`).

    A map of which one patch is reversed is a fixed point of plain ZoomOut. Fitting ``C`` on
    the consistent vertices only, from a small size up (``k0`` → ``r``, rectangular growth as
    in :func:`spfc_core.zoomout.schedule`), lets the smooth low-frequency map of the correct
    majority carry the reversed patch back into place. ``k0`` defaults to the first of
    ``cfg.polish_k0``.

    Returns
    -------
    (n_part,) int64 ndarray
    """
    from .errors import Cancelled
    from .zoomout import fit_C, schedule

    cfg = cfg or OrientationConfig()
    p2p = _check_map(p2p, part, full)
    k = evecs_full.shape[1]
    k_end = int(np.clip(round(r), 1, evecs_part.shape[1]))
    k0 = min(int(cfg.polish_k0[0] if k0 is None else k0), k_end)
    sizes = schedule(k0, k_end, max(int(cfg.polish_step), 1), float(np.clip(r, 1, k)), k, k)
    sizes += [sizes[-1]] * max(int(cfg.polish_extra), 0)
    targets = np.flatnonzero(mask) if mask is not None else np.arange(full.n_vertices)
    current = p2p
    for kp, kf in sizes:
        if cancel is not None and cancel():
            raise Cancelled("orientation refinement cancelled")
        rows = consistent_vertices(part, full, current, evecs_part, cfg)
        if rows.size < 2 * kp:
            break  # too little of the map is consistent to fit a map on it
        C = fit_C(evecs_part[:, :kp], part.mass, evecs_full[:, :kf], current[rows], rows=rows)
        current = targets[
            nearest_neighbors(evecs_part[:, :kp], evecs_full[targets, :kf] @ C.T)
        ].astype(np.int64)
    return current


# --------------------------------------------------------------------------------------------
# Candidates
# --------------------------------------------------------------------------------------------


def region_frame(full: Shape, mask: NDArray) -> tuple[NDArray, NDArray]:
    """Area-weighted centre ``(3,)`` and principal axes ``(3, 3)`` (columns, by decreasing
    variance) of the full-shape vertices in ``mask``."""
    idx = np.flatnonzero(mask)
    if idx.size < 4:
        raise InputError("mask", f"needs at least 4 vertices, got {idx.size}")
    p = full.vertices[idx]
    w = full.mass[idx]
    centre = (w[:, None] * p).sum(axis=0) / w.sum()
    d = p - centre
    cov = (w[:, None] * d).T @ d / w.sum()
    _, axes = np.linalg.eigh(cov)
    return centre, axes[:, ::-1]


def symmetric_candidates(
    full: Shape, mask: NDArray, p2p: NDArray
) -> list[tuple[str, NDArray[np.int64]]]:
    """The map composed with the region's extrinsic near-symmetries.

    For the 7 sign changes ``s ≠ (1, 1, 1)`` of the region's principal axes (3 reflections in
    a principal plane, 3 half-turns about a principal axis, the point reflection), every
    target ``T(x)`` is moved to ``c + U diag(s) Uᵀ (V_Y[T(x)] − c)`` and projected on the
    nearest vertex of the region.

    Returns
    -------
    list of (str, (n_part,) int64 ndarray)
        Label (``"reflect(a)"``, ``"turn(a)"``, ``"point"``) and candidate map.
    """
    targets = np.flatnonzero(mask)
    centre, axes = region_frame(full, mask)
    pts = full.vertices[targets]
    img = full.vertices[np.asarray(p2p)] - centre
    out = []
    for signs in itertools.product((1.0, -1.0), repeat=3):
        if all(s > 0 for s in signs):
            continue
        neg = [a for a in range(3) if signs[a] < 0]
        label = (
            f"reflect({neg[0]})"
            if len(neg) == 1
            else f"turn({({0, 1, 2} - set(neg)).pop()})"
            if len(neg) == 2
            else "point"
        )
        g = axes @ np.diag(signs) @ axes.T
        moved = centre + img @ g.T
        out.append((label, targets[nearest_neighbors(moved, pts)].astype(np.int64)))
    return out


def choose_orientation(
    part: Shape,
    full: Shape,
    p2p: NDArray,
    evecs_part: NDArray,
    desc_part: NDArray,
    desc_full: NDArray,
    mask: NDArray,
    refine_fn: Callable[[NDArray], NDArray],
    cfg: OrientationConfig | None = None,
    polish_fn: Callable[[NDArray, int], NDArray] | None = None,
) -> OrientationChoice:
    """Multi-hypothesis step: keep the refined map or a refined symmetric candidate.

    Parameters
    ----------
    part, full : Shape
    p2p : (n_part,) int64 ndarray
        The refined map.
    evecs_part : (n_part, k) ndarray
    desc_part : (n_part, d) ndarray
    desc_full : (n_full, d) ndarray
        Extrinsic descriptors (SHOT) of the part and the full shape.
    mask : (n_full,) bool ndarray
        The part's target region (its localised region, grown).
    refine_fn : callable
        ``refine_fn(init_p2p) -> p2p``, the refinement the input map came from.
    cfg : OrientationConfig, optional
    polish_fn : callable, optional
        ``polish_fn(p2p, k0) -> p2p`` run on the kept map from every first size ``k0`` of
        ``cfg.polish_k0`` (:func:`orientation_trimmed_zoomout`); the lowest energy is kept
        (a polished map when its energy is not higher than the unpolished one's).

    Returns
    -------
    OrientationChoice
    """
    cfg = cfg or OrientationConfig()
    p2p = _check_map(p2p, part, full)

    def energy(m: NDArray) -> tuple[float, float]:
        o = orientation_score(part, full, m, evecs_part, cfg.lowpass_k)
        d = descriptor_residual(desc_part, desc_full, m, part.mass)
        return candidate_energy(d, o, cfg.orientation_weight), o

    best_e, best_o = energy(p2p)
    best = OrientationChoice(p2p, "refined", best_e, best_o, {"refined": best_e})
    if int(np.count_nonzero(mask)) < 4:
        return best
    raw = []
    for label, cand in symmetric_candidates(full, mask, p2p):
        e, _ = energy(cand)
        best.energies[label] = e
        raw.append((e, label, cand))
    raw.sort(key=lambda t: t[0])
    for e_raw, label, cand in raw[: max(int(cfg.n_refined), 0)]:
        if e_raw >= best_e + 0.5 * cfg.orientation_weight:
            continue  # far worse already: refining cannot win
        refined = np.asarray(refine_fn(cand), dtype=np.int64)
        e, o = energy(refined)
        best.energies[label] = e
        if e < best.energy - cfg.margin:
            best = OrientationChoice(refined, label, e, o, best.energies)
    if polish_fn is not None:
        unpolished = best
        for k0 in cfg.polish_k0:
            polished = np.asarray(polish_fn(unpolished.p2p, int(k0)), dtype=np.int64)
            e, o = energy(polished)
            label = f"{unpolished.label}+polish({int(k0)})"
            best.energies[label] = e
            if e <= best.energy:
                best = OrientationChoice(polished, label, e, o, best.energies)
    log.debug(
        "orientation: %s kept (energy %.4f, orientation %.2f; candidates %s)",
        best.label,
        best.energy,
        best.orientation,
        {k: round(v, 4) for k, v in best.energies.items()},
    )
    return best


def map_energy(state, i: int, p2p: NDArray, cfg: OrientationConfig | None = None) -> float | None:
    """:func:`candidate_energy` of part ``i``'s map ``p2p`` in a solver state (the energy
    :func:`choose_orientation` ranks maps by); ``None`` without ``state.descriptors``."""
    descriptors = getattr(state, "descriptors", None)
    if descriptors is None:
        return None
    cfg = cfg or OrientationConfig()
    desc_full, desc_parts = descriptors
    part = state.parts[i]
    m = _check_map(p2p, part, state.full)
    o = orientation_score(part, state.full, m, state.evecs_parts[i], cfg.lowpass_k)
    d = descriptor_residual(desc_parts[i], desc_full, m, part.mass)
    return candidate_energy(d, o, cfg.orientation_weight)


def orient_part(
    state,
    i: int,
    p2p: NDArray,
    zoomout_config,
    mask: NDArray | None,
    cfg: OrientationConfig | None = None,
    cancel: Callable[[], bool] | None = None,
) -> NDArray[np.int64]:
    """:func:`choose_orientation` for part ``i`` of a solver state, refining challengers with
    the same partial ZoomOut as :func:`spfc_core.refine.refine`.

    Parameters
    ----------
    state : SolverState
        Needs ``state.descriptors`` (the solver's ``(G, F)``); without them the map is
        returned unchanged.
    i : int
    p2p : (n_i,) int64 ndarray
        Part ``i``'s refined map.
    zoomout_config : ZoomOutConfig
    mask : (n_full,) bool ndarray or None
        Target region of the refinement (None: the region {η_i > 0.5} grown by 3 rings).
    cfg : OrientationConfig, optional
    cancel : callable, optional

    Returns
    -------
    (n_i,) int64 ndarray
    """
    from .zoomout import zoomout

    descriptors = getattr(state, "descriptors", None)
    if descriptors is None:
        return np.asarray(p2p, dtype=np.int64)
    desc_full, desc_parts = descriptors
    part, full = state.parts[i], state.full
    region = mask if mask is not None else full.grow(state.etas[i + 1] > 0.5, 3)

    def refine_fn(init: NDArray) -> NDArray:
        return zoomout(
            state.evecs_parts[i],
            part.mass,
            state.evecs_full,
            full.mass,
            init_p2p=init,
            r=state.r[i],
            k=state.evecs_full.shape[1],
            config=zoomout_config,
            target_mask=mask,
            cancel=cancel,
            evals_part=state.evals_parts[i],
        ).p2p

    def polish_fn(m: NDArray, k0: int) -> NDArray:
        return orientation_trimmed_zoomout(
            part,
            full,
            m,
            state.evecs_parts[i],
            state.evecs_full,
            state.r[i],
            mask,
            cfg,
            cancel,
            k0,
        )

    cfg = cfg or OrientationConfig()
    choice = choose_orientation(
        part,
        full,
        p2p,
        state.evecs_parts[i],
        desc_parts[i],
        desc_full,
        region,
        refine_fn,
        cfg,
        polish_fn if cfg.polish else None,
    )
    return choice.p2p


__all__ = [
    "OrientationChoice",
    "OrientationConfig",
    "candidate_energy",
    "choose_orientation",
    "consistent_vertices",
    "descriptor_residual",
    "face_orientations",
    "map_energy",
    "orient_part",
    "orientation_commutativity",
    "orientation_operator",
    "orientation_score",
    "point_orientations",
    "orientation_trimmed_zoomout",
    "region_frame",
    "symmetric_candidates",
]
