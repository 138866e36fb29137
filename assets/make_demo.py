"""Generate the deterministic SPFC demo assets in ``assets/demo/``.

Run ``python assets/make_demo.py`` (needs the ``assets`` extra: ``pip install -e .[assets]``,
i.e. pymeshlab, used only here for isotropic remeshing). The committed files need nothing but
``spfc_core``.

Pipeline
--------
1. A four-legged creature is defined as an implicit surface: the smooth-min union of ellipsoids
   and round cones attached to a skeleton of 13 bones. It is asymmetric left/right (horn on the
   left only, legs of different lengths and thickness, tail swept to the right, hump off-centre)
   and front/back (head vs. tail).
2. Marching tetrahedra of the field on a regular grid, isotropic remeshing (pymeshlab) and a
   Newton projection of every vertex back onto the exact zero level give the **full** shape.
3. The same surface is sampled a second time, independently (other grid offset and spacing, other
   target edge length), which gives a mesh with different vertices and connectivity. Ground
   truth is exact up to sampling: each of its vertices maps to the nearest full-shape vertex, both
   meshes lying on the same rest-pose surface.
4. That second mesh is cut, in the rest pose, into three parts (front, middle, rear) by skinning
   bone and two oblique torso cuts (faces that straddle two parts and the tail tip are dropped:
   the null segment), then deformed by linear blend skinning, joints bent by 20-45 degrees.
5. Cylindrical UV coordinates about the torso axis are written for the full shape.

Everything is deterministic: the only random numbers come from :data:`SEED` (the phase of the
wave on the cut planes, and the random map the README compares the ground truth with).
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

log = logging.getLogger("make_demo")

SEED = 20240613
OUT_DIR = Path(__file__).resolve().parent / "demo"

FULL_EDGE = 0.026  # target edge length of the full shape (≈ 8k vertices)
PART_EDGE = 0.031  # target edge length of the independently sampled, deformed copy
BLEND = 0.06  # smooth-min blending radius
TIP_RADIUS = 0.15  # radius of the tail tip that no part contains

Array = NDArray[np.float64]


# --------------------------------------------------------------------------------------------
# Creature: skeleton and implicit surface
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Bone:
    """A skeleton bone: a segment from ``head`` (its joint) to ``tail``, with a parent bone."""

    name: str
    head: tuple[float, float, float]
    tail: tuple[float, float, float]
    radius: float
    parent: int


BONES: tuple[Bone, ...] = (
    Bone("spine", (-0.55, 0.0, 0.0), (0.55, 0.0, 0.04), 0.27, -1),
    Bone("neck", (0.60, 0.0, 0.12), (0.88, 0.05, 0.48), 0.12, 0),
    Bone("head", (0.88, 0.05, 0.48), (1.22, 0.07, 0.47), 0.12, 1),
    Bone("tail1", (-0.62, 0.0, 0.08), (-0.95, -0.09, 0.27), 0.08, 0),
    Bone("tail2", (-0.95, -0.09, 0.27), (-1.30, -0.30, 0.18), 0.06, 3),
    Bone("fl_upper", (0.42, 0.17, -0.10), (0.47, 0.22, -0.45), 0.08, 0),
    Bone("fl_lower", (0.47, 0.22, -0.45), (0.45, 0.23, -0.78), 0.065, 5),
    Bone("fr_upper", (0.40, -0.18, -0.10), (0.36, -0.21, -0.42), 0.063, 0),
    Bone("fr_lower", (0.36, -0.21, -0.42), (0.38, -0.22, -0.71), 0.05, 7),
    Bone("hl_upper", (-0.42, 0.19, -0.05), (-0.49, 0.24, -0.43), 0.11, 0),
    Bone("hl_lower", (-0.49, 0.24, -0.43), (-0.44, 0.25, -0.82), 0.08, 9),
    Bone("hr_upper", (-0.40, -0.18, -0.05), (-0.35, -0.22, -0.40), 0.09, 0),
    Bone("hr_lower", (-0.35, -0.22, -0.40), (-0.41, -0.23, -0.76), 0.07, 11),
)

# Round cones (a, b, r_a, r_b): limbs, neck, tail, snout, feet and the single (left) horn.
CONES: tuple[tuple[tuple[float, ...], tuple[float, ...], float, float], ...] = (
    ((0.60, 0.0, 0.12), (0.88, 0.05, 0.48), 0.14, 0.11),  # neck
    ((1.02, 0.06, 0.50), (1.24, 0.07, 0.45), 0.085, 0.06),  # snout
    ((0.98, 0.11, 0.58), (0.92, 0.24, 0.86), 0.055, 0.03),  # horn, left side only
    ((-0.62, 0.0, 0.08), (-0.95, -0.09, 0.27), 0.09, 0.065),  # tail
    ((-0.95, -0.09, 0.27), (-1.30, -0.30, 0.18), 0.065, 0.04),
    ((0.42, 0.17, -0.10), (0.47, 0.22, -0.45), 0.09, 0.07),  # front left (long)
    ((0.47, 0.22, -0.45), (0.45, 0.23, -0.78), 0.07, 0.055),
    ((0.45, 0.23, -0.78), (0.55, 0.23, -0.80), 0.055, 0.045),
    ((0.40, -0.18, -0.10), (0.36, -0.21, -0.42), 0.07, 0.055),  # front right (short, thin)
    ((0.36, -0.21, -0.42), (0.38, -0.22, -0.71), 0.055, 0.045),
    ((0.38, -0.22, -0.71), (0.47, -0.22, -0.73), 0.045, 0.038),
    ((-0.42, 0.19, -0.05), (-0.49, 0.24, -0.43), 0.125, 0.09),  # hind left (longest, thick)
    ((-0.49, 0.24, -0.43), (-0.44, 0.25, -0.82), 0.09, 0.065),
    ((-0.44, 0.25, -0.82), (-0.33, 0.25, -0.84), 0.065, 0.052),
    ((-0.40, -0.18, -0.05), (-0.35, -0.22, -0.40), 0.10, 0.08),  # hind right
    ((-0.35, -0.22, -0.40), (-0.41, -0.23, -0.76), 0.08, 0.058),
    ((-0.41, -0.23, -0.76), (-0.31, -0.23, -0.78), 0.058, 0.048),
)

# Ellipsoids (centre, radii): torso, off-centre hump, head.
ELLIPSOIDS: tuple[tuple[tuple[float, ...], tuple[float, ...]], ...] = (
    ((0.0, 0.0, 0.02), (0.74, 0.28, 0.27)),
    ((-0.18, 0.12, 0.18), (0.34, 0.17, 0.17)),
    ((0.98, 0.06, 0.52), (0.19, 0.13, 0.13)),
)

# Joint rotations of the deformed pose: bone name -> (axis, degrees), about the bone's head.
POSE: dict[str, tuple[tuple[float, float, float], float]] = {
    "neck": ((0.3, 0.0, 1.0), 30.0),
    "head": ((0.0, 1.0, 0.0), 25.0),
    "tail1": ((0.0, 0.0, 1.0), 35.0),
    "tail2": ((0.0, 1.0, 0.3), -40.0),
    "fl_upper": ((0.0, 1.0, 0.0), -30.0),
    "fl_lower": ((0.0, 1.0, 0.0), 45.0),
    "fr_upper": ((0.0, 1.0, 0.0), 25.0),
    "hl_upper": ((0.0, 1.0, 0.0), 30.0),
    "hl_lower": ((0.0, 1.0, 0.0), -40.0),
    "hr_upper": ((1.0, 0.0, 0.0), 20.0),
    "hr_lower": ((0.0, 1.0, 0.0), -25.0),
}

# Part of every bone: 0 = front (head, neck, front legs), 1 = torso (split by the cuts),
# 2 = rear (tail, hind legs).
GROUP = {
    "spine": 1,
    "neck": 0,
    "head": 0,
    "tail1": 2,
    "tail2": 2,
    "fl_upper": 0,
    "fl_lower": 0,
    "fr_upper": 0,
    "fr_lower": 0,
    "hl_upper": 2,
    "hl_lower": 2,
    "hr_upper": 2,
    "hr_lower": 2,
}
# Oblique torso cuts (normal, point). The front cut passes behind the front hips and the base of
# the neck; the rear one is shifted along its normal until the middle and rear areas are equal.
FRONT_CUT = ((1.0, 0.1, -0.25), (0.26, 0.0, -0.25))
REAR_CUT = ((-0.52, -0.10, -0.37), (-0.27, 0.0, -0.25))
TAIL_TIP = np.array((-1.34, -0.32, 0.18))


def smin(a: Array, b: Array, k: float) -> Array:
    """Polynomial smooth minimum with blending radius ``k`` (C1)."""
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b * (1.0 - h) + a * h - k * h * (1.0 - h)


def sdf_round_cone(p: Array, a: NDArray, b: NDArray, ra: float, rb: float) -> Array:
    """Approximate signed distance to a capsule whose radius varies linearly from a to b."""
    ab = b - a
    t = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1) - (ra + t * (rb - ra))


def sdf_ellipsoid(p: Array, c: NDArray, r: NDArray) -> Array:
    """Approximate signed distance to an axis-aligned ellipsoid (first-order bound)."""
    q = p - c
    k0 = np.linalg.norm(q / r, axis=1)
    k1 = np.linalg.norm(q / (r * r), axis=1)
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)


def field(p: Array) -> Array:
    """Implicit function of the rest-pose creature (negative inside), ``p`` : (m, 3)."""
    d = None
    for c, r in ELLIPSOIDS:
        e = sdf_ellipsoid(p, np.asarray(c), np.asarray(r))
        d = e if d is None else smin(d, e, BLEND)
    for a, b, ra, rb in CONES:
        d = smin(d, sdf_round_cone(p, np.asarray(a), np.asarray(b), ra, rb), BLEND)
    return d


def field_gradient(p: Array, eps: float = 1e-5) -> Array:
    """Central-difference gradient of :func:`field`, (m, 3)."""
    g = np.empty_like(p)
    for i in range(3):
        dp = np.zeros(3)
        dp[i] = eps
        g[:, i] = (field(p + dp) - field(p - dp)) / (2 * eps)
    return g


def project_to_surface(v: Array, iters: int = 4) -> Array:
    """Newton-project points onto the zero level of :func:`field`."""
    v = v.copy()
    for _ in range(iters):
        f = field(v)
        g = field_gradient(v)
        v -= (f / np.maximum((g * g).sum(1), 1e-12))[:, None] * g
    return v


# --------------------------------------------------------------------------------------------
# Marching tetrahedra
# --------------------------------------------------------------------------------------------

_CORNERS = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
# Kuhn/Freudenthal split of a cube into 6 tetrahedra along the main diagonal (consistent
# across neighbouring cubes, so the extracted surface is a closed 2-manifold).
_TETS = []
for _perm in ((0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)):
    _pt = np.zeros(3, dtype=int)
    _path = [0]
    for _ax in _perm:
        _pt[_ax] = 1
        _path.append(int(np.flatnonzero((_CORNERS == _pt).all(1))[0]))
    _TETS.append(_path)
_TETS = np.array(_TETS)


def marching_tetrahedra(lo: Array, h: float, shape: tuple[int, int, int]) -> tuple[Array, NDArray]:
    """Triangulate the zero level of :func:`field` on a grid.

    Parameters
    ----------
    lo : (3,) ndarray
        Position of grid node (0, 0, 0).
    h : float
        Grid spacing.
    shape : tuple of int
        Number of nodes along x, y, z.

    Returns
    -------
    vertices : (n, 3) ndarray
    faces : (f, 3) int64 ndarray
        Outward oriented triangles.
    """
    nx, ny, nz = shape
    axes = [lo[i] + h * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    val = field(grid)
    val[val == 0.0] = 1e-12
    ids = np.arange(nx * ny * nz).reshape(shape)
    base = ids[:-1, :-1, :-1].ravel()
    offs = np.array([(c[0] * ny + c[1]) * nz + c[2] for c in _CORNERS])
    cube = base[:, None] + offs[None, :]
    inside = val[cube] < 0
    mixed = inside.any(1) & ~inside.all(1)
    tets = cube[mixed][:, _TETS].reshape(-1, 4)
    tin = val[tets] < 0
    n_in = tin.sum(1)
    keep = (n_in > 0) & (n_in < 4)
    tets, tin, n_in = tets[keep], tin[keep], n_in[keep]
    order = np.argsort(~tin, axis=1, kind="stable")
    o = np.take_along_axis(tets, order, axis=1)  # inside nodes first
    edges, tri_ref = [], []
    for count, tri_edges in (
        (1, [[(0, 1), (0, 2), (0, 3)]]),
        (3, [[(0, 3), (1, 3), (2, 3)]]),
        (2, [[(0, 2), (0, 3), (1, 3)], [(0, 2), (1, 3), (1, 2)]]),
    ):
        sel = o[n_in == count]
        ref = grid[sel[:, count:]].mean(1) - grid[sel[:, :count]].mean(1)
        for te in tri_edges:
            edges.append(np.stack([np.sort(sel[:, list(e)], axis=1) for e in te], axis=1))
            tri_ref.append(ref)
    edges = np.concatenate(edges)  # (f, 3, 2) node pairs
    ref = np.concatenate(tri_ref)
    key = edges[..., 0] * (nx * ny * nz) + edges[..., 1]
    uniq, inv = np.unique(key.ravel(), return_inverse=True)
    a, b = uniq // (nx * ny * nz), uniq % (nx * ny * nz)
    t = np.clip(val[a] / (val[a] - val[b]), 0.02, 0.98)
    verts = grid[a] + t[:, None] * (grid[b] - grid[a])
    faces = inv.reshape(-1, 3)
    nrm = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    flip = (nrm * ref).sum(1) < 0
    faces[flip] = faces[flip][:, ::-1]
    return verts, faces.astype(np.int64)


def sample_surface(h: float, offset: float, edge: float) -> tuple[Array, NDArray]:
    """Mesh the creature: marching tetrahedra, isotropic remeshing, exact projection.

    Parameters
    ----------
    h : float
        Marching grid spacing.
    offset : float
        Grid offset, as a fraction of ``h`` (the same on every axis).
    edge : float
        Target edge length of the isotropic remeshing.
    """
    import pymeshlab

    lo = np.array([-1.55, -0.52, -1.02]) + offset * h * np.array([1.0, 0.7, 0.4])
    hi = np.array([1.45, 0.52, 1.02])
    shape = tuple(int(np.ceil((hi[i] - lo[i]) / h)) + 1 for i in range(3))
    verts, faces = marching_tetrahedra(lo, h, shape)
    verts = project_to_surface(verts, iters=2)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=verts, face_matrix=faces.astype(np.int32)))
    ms.meshing_remove_duplicate_vertices()
    ms.meshing_isotropic_explicit_remeshing(
        iterations=10,
        targetlen=pymeshlab.PureValue(edge),
        featuredeg=180.0,
        checksurfdist=False,
    )
    m = ms.current_mesh()
    verts = project_to_surface(np.asarray(m.vertex_matrix(), dtype=np.float64))
    faces = np.asarray(m.face_matrix(), dtype=np.int64)
    return compact(verts, faces)


def compact(verts: Array, faces: NDArray) -> tuple[Array, NDArray]:
    """Drop unreferenced vertices, keeping the relative order of the others."""
    used = np.unique(faces.ravel())
    remap = -np.ones(len(verts), dtype=np.int64)
    remap[used] = np.arange(len(used))
    return verts[used], remap[faces]


# --------------------------------------------------------------------------------------------
# Skinning
# --------------------------------------------------------------------------------------------


def rotation(axis: tuple[float, float, float], degrees: float) -> Array:
    """Rotation matrix about ``axis`` (Rodrigues)."""
    k = np.asarray(axis, dtype=np.float64)
    k /= np.linalg.norm(k)
    a = np.deg2rad(degrees)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * kx + (1 - np.cos(a)) * kx @ kx


def bone_transforms() -> list[Array]:
    """Global 4x4 transform of every bone of :data:`BONES` in the :data:`POSE`."""
    out: list[Array] = []
    for bone in BONES:
        local = np.eye(4)
        if bone.name in POSE:
            r = rotation(*POSE[bone.name])
            j = np.asarray(bone.head)
            local[:3, :3] = r
            local[:3, 3] = j - r @ j
        parent = out[bone.parent] if bone.parent >= 0 else np.eye(4)
        out.append(parent @ local)
    return out


def skin_weights(p: Array, power: float = 4.0) -> Array:
    """(m, n_bones) weights from radius-normalised distances to the bone segments."""
    d = np.stack(
        [
            sdf_round_cone(p, np.asarray(b.head), np.asarray(b.tail), 0.0, 0.0) / b.radius
            for b in BONES
        ],
        axis=1,
    )
    w = np.maximum(d, 1e-3) ** (-power)
    return w / w.sum(1, keepdims=True)


def skin(p: Array) -> Array:
    """Linear blend skinning of rest-pose points into the deformed pose."""
    w = skin_weights(p)
    out = np.zeros_like(p)
    for i, t in enumerate(bone_transforms()):
        out += w[:, i : i + 1] * (p @ t[:3, :3].T + t[:3, 3])
    return out


# --------------------------------------------------------------------------------------------
# Partition into parts
# --------------------------------------------------------------------------------------------


def vertex_areas(verts: Array, faces: NDArray) -> Array:
    """(n,) lumped vertex areas."""
    cr = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    fa = 0.5 * np.linalg.norm(cr, axis=1)
    return np.bincount(faces.ravel(), weights=np.repeat(fa / 3, 3), minlength=len(verts))


def cut_value(
    verts: Array,
    normal: tuple[float, float, float],
    point: tuple[float, float, float],
    phase: NDArray,
) -> Array:
    """Signed distance to a gently waved cut plane (positive on the side ``normal`` points to)."""
    n = np.asarray(normal) / np.linalg.norm(normal)
    wave = 0.02 * np.sin(6.0 * verts[:, 1] + phase[0]) * np.cos(5.0 * verts[:, 2] + phase[1])
    return (verts - np.asarray(point)) @ n + wave


def partition(verts: Array, faces: NDArray) -> NDArray:
    """Labels 0 (front), 1 (middle), 2 (rear), −1 (tail tip) of rest-pose vertices.

    Limb, neck, head and tail vertices (by dominant skinning bone) go to the front or rear
    part; torso vertices are split by two oblique cuts, one behind the front hips and the neck,
    one in front of the hind hips, placed so that the middle and rear parts have equal areas
    (the front part, head + neck + front legs + chest, is the largest).
    """
    dom = skin_weights(verts).argmax(1)
    group = np.array([GROUP[b.name] for b in BONES])[dom]
    phase = np.random.default_rng(SEED).uniform(0.0, 2.0 * np.pi, size=(2, 2))
    cf = cut_value(verts, *FRONT_CUT, phase[0])
    cr = cut_value(verts, *REAR_CUT, phase[1])
    area = vertex_areas(verts, faces)
    tip = np.linalg.norm(verts - TAIL_TIP, axis=1) < TIP_RADIUS
    torso = group == 1
    lab = group.copy()
    lab[torso & (cf > 0)] = 0
    target = 0.5 * area[(lab > 0) & ~tip].sum()
    tr = _balance(cr, area * (torso & ~tip & (lab == 1)), target - area[(lab == 2) & ~tip].sum())
    lab[torso & (lab == 1) & (cr > tr)] = 2
    lab[tip] = -1
    return lab


def _balance(value: Array, weight: Array, target: float) -> float:
    """Threshold t with ``weight[value > t].sum() == target`` (bisection)."""
    lo, hi = float(value.min()), float(value.max())
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if weight[value > mid].sum() > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def face_components(faces: NDArray, n: int) -> NDArray:
    """Connected-component label of each face (through shared vertices)."""
    nf = len(faces)
    rows = np.repeat(np.arange(nf), 3)
    inc = sp.csr_matrix((np.ones(3 * nf), (rows, faces.ravel())), shape=(nf, n))
    _, lab = connected_components(inc @ inc.T, directed=False)
    return lab


def clean_part(faces: NDArray, n: int) -> NDArray:
    """Largest face component without ears (faces with 2+ boundary edges) and pinches.

    Returns the kept faces (indices into the mesh); raises if more than 3 % of the area-carrying
    faces had to go, which would mean a cut crossed a limb.
    """
    n_in = len(faces)
    for _ in range(100):
        lab = face_components(faces, n)
        faces = faces[lab == np.bincount(lab).argmax()]
        e = np.sort(np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], 1), 2)
        key = e[..., 0] * n + e[..., 1]
        uniq, inv, cnt = np.unique(key.ravel(), return_inverse=True, return_counts=True)
        on_b = (cnt[inv] == 1).reshape(-1, 3)
        ear = on_b.sum(1) >= 2
        bcount = np.bincount((uniq[cnt == 1][:, None] // n).ravel(), minlength=n)
        bcount += np.bincount(uniq[cnt == 1] % n, minlength=n)
        pinch = bcount > 2
        if not ear.any() and not pinch.any():
            break
        faces = faces[~ear & ~pinch[faces].any(1)]
    else:
        raise RuntimeError("could not clean a part")
    if len(faces) < 0.97 * n_in:
        raise RuntimeError(f"cleaning removed {n_in - len(faces)} of {n_in} faces")
    return faces


def extract_parts(faces: NDArray, labels: NDArray, n: int) -> list[NDArray]:
    """Vertex index arrays (ascending) of the three cleaned parts."""
    parts = []
    for k in range(3):
        inside = labels == k
        pf = clean_part(faces[inside[faces].all(1)], n)
        parts.append(np.unique(pf.ravel()))
    return parts


# --------------------------------------------------------------------------------------------
# Output
# --------------------------------------------------------------------------------------------


def write_off(path: Path, verts: Array, faces: NDArray) -> None:
    """ASCII OFF with 6 significant digits."""
    lines = ["OFF", f"{len(verts)} {len(faces)} 0"]
    lines += [f"{x:.6g} {y:.6g} {z:.6g}" for x, y, z in verts]
    lines += [f"3 {a} {b} {c}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")


def cylindrical_uv(verts: Array) -> NDArray:
    """(n, 2) float32 UV: u = angle about the torso axis (seam on the belly), v = along x."""
    c = np.asarray(ELLIPSOIDS[0][0])
    q = verts - c
    u = (np.arctan2(q[:, 1], q[:, 2]) + np.pi) / (2 * np.pi)
    v = (verts[:, 0] - verts[:, 0].min()) / np.ptp(verts[:, 0])
    return np.stack([u, v], axis=1).astype(np.float32)


def submesh(verts: Array, faces: NDArray, keep: NDArray) -> tuple[Array, NDArray]:
    """Sub-mesh on the ascending vertex indices ``keep`` (faces fully inside)."""
    remap = -np.ones(len(verts), dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    f = remap[faces]
    return verts[keep], f[(f >= 0).all(1)]


def edge_ratios(part_v: Array, part_f: NDArray, full_v: Array, gt: NDArray) -> Array:
    """Ratio |image edge on the full shape| / |part edge| for every part edge."""
    e = np.concatenate([part_f[:, [0, 1]], part_f[:, [1, 2]], part_f[:, [2, 0]]])
    e = np.unique(np.sort(e, 1), axis=0)
    lp = np.linalg.norm(part_v[e[:, 0]] - part_v[e[:, 1]], axis=1)
    lf = np.linalg.norm(full_v[gt[e[:, 0]]] - full_v[gt[e[:, 1]]], axis=1)
    return lf / lp


def mean_edge(verts: Array, faces: NDArray) -> float:
    """Mean edge length (each interior edge counted twice)."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    return float(np.linalg.norm(verts[e[:, 0]] - verts[e[:, 1]], axis=1).mean())


def mesh_area(verts: Array, faces: NDArray) -> float:
    """Total surface area."""
    return float(vertex_areas(verts, faces).sum())


def build(out: Path) -> dict:
    """Generate every demo file into ``out`` and return the summary statistics."""
    t0 = time.perf_counter()
    full_v, full_f = sample_surface(h=0.025, offset=0.0, edge=FULL_EDGE)
    rest_v, rest_f = sample_surface(h=0.028, offset=0.5, edge=PART_EDGE)
    log.info("sampled surfaces in %.1f s", time.perf_counter() - t0)
    check_closed(full_v, full_f, "full")
    check_closed(rest_v, rest_f, "deformed copy")
    labels = partition(rest_v, rest_f)
    parts = extract_parts(rest_f, labels, len(rest_v))
    gt_dist, gt_all = cKDTree(full_v).query(rest_v)
    gt_all = gt_all.astype(np.int64)
    deformed_v = skin(rest_v)
    out.mkdir(parents=True, exist_ok=True)
    write_off(out / "full.off", full_v, full_f)
    np.save(out / "full_uv.npy", cylindrical_uv(full_v))
    stats: dict = {
        "seed": SEED,
        "full_vertices": len(full_v),
        "full_faces": len(full_f),
        "full_area": mesh_area(full_v, full_f),
        "deformed_vertices": len(rest_v),
        "deformed_area": mesh_area(deformed_v, rest_f),
        "parts": [],
    }
    rng = np.random.default_rng(SEED)
    for k, keep in enumerate(parts, start=1):
        pv, pf = submesh(deformed_v, rest_f, keep)
        rv, _ = submesh(rest_v, rest_f, keep)
        gt = gt_all[keep]
        skin_ratio = edge_ratios(rv, pf, pv, np.arange(len(rv)))
        write_off(out / f"part_{k}.off", pv, pf)
        np.savetxt(out / f"part_{k}.map", gt, fmt="%d")
        stats["parts"].append(
            {
                "file": f"part_{k}.off",
                "vertices": len(pv),
                "faces": len(pf),
                "area": mesh_area(pv, pf),
                "rest_area": mesh_area(rv, pf),
                "edge_ratio_gt": float(np.median(edge_ratios(pv, pf, full_v, gt))),
                "edge_ratio_random": float(
                    np.median(edge_ratios(pv, pf, full_v, rng.integers(0, len(full_v), len(pv))))
                ),
                "edge_ratio_skinning": float(np.median(skin_ratio)),
                "edge_ratio_skinning_p5_p95": np.percentile(skin_ratio, [5, 95]).tolist(),
                "boundary_loops": n_boundary_loops(pf),
            }
        )
    stats["parts_area_fraction"] = sum(p["area"] for p in stats["parts"]) / stats["full_area"]
    stats["parts_rest_area_fraction"] = (
        sum(p["rest_area"] for p in stats["parts"]) / stats["full_area"]
    )
    images = [set(gt_all[keep].tolist()) for keep in parts]
    stats["image_overlap_vertices"] = sum(
        len(images[i] & images[j]) for i in range(3) for j in range(i + 1, 3)
    )
    stats["full_mean_edge"] = mean_edge(full_v, full_f)
    stats["deformed_mean_edge"] = mean_edge(rest_v, rest_f)
    used = np.concatenate(parts)
    stats["gt_distance_median"] = float(np.median(gt_dist[used]))
    stats["gt_distance_max"] = float(gt_dist[used].max())
    stats["seconds"] = time.perf_counter() - t0
    return stats


def check_closed(verts: Array, faces: NDArray, what: str) -> None:
    """Raise unless the mesh is a closed, connected, genus-0 2-manifold."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1)
    edges, cnt = np.unique(e, axis=0, return_counts=True)
    n_comp = len(np.unique(face_components(faces, len(verts))))
    euler = len(verts) - len(edges) + len(faces)
    if not (cnt == 2).all() or n_comp != 1 or euler != 2:
        raise RuntimeError(
            f"{what}: edge counts {np.unique(cnt)}, {n_comp} components, "
            f"Euler characteristic {euler}"
        )


def n_boundary_loops(faces: NDArray) -> int:
    """Number of boundary loops (components of the boundary-edge graph)."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1)
    edges, cnt = np.unique(e, axis=0, return_counts=True)
    b = edges[cnt == 1]
    if len(b) == 0:
        return 0
    ids, inv = np.unique(b.ravel(), return_inverse=True)
    inv = inv.reshape(-1, 2)
    g = sp.coo_matrix((np.ones(len(b)), (inv[:, 0], inv[:, 1])), shape=(len(ids), len(ids)))
    return int(connected_components(g, directed=False)[0])


def readme(st: dict) -> str:
    """The text of ``demo/README.md``, with the measured statistics filled in."""
    from importlib.metadata import version

    pose = "\n".join(f"  - `{k}`: {deg:+.0f}° about {tuple(ax)}" for k, (ax, deg) in POSE.items())
    rows = "\n".join(
        f"| `{p['file']}` | {p['vertices']} | {p['faces']} | {p['area']:.4f} "
        f"({p['area'] / st['full_area']:.1%}) | {p['boundary_loops']} | {p['edge_ratio_gt']:.3f} "
        f"| {p['edge_ratio_skinning']:.3f} |"
        for p in st["parts"]
    )
    null = 1.0 - st["parts_rest_area_fraction"]
    return README_TEMPLATE.format(
        st=st,
        rows=rows,
        pose=pose,
        null=null,
        pymeshlab=version("pymeshlab"),
        frac=st["parts_area_fraction"],
        rest_frac=st["parts_rest_area_fraction"],
        gt_med=st["gt_distance_median"] / st["full_mean_edge"],
        gt_max=st["gt_distance_max"] / st["full_mean_edge"],
        tip=TIP_RADIUS,
        tail=tuple(float(x) for x in TAIL_TIP),
        blend=BLEND,
        st_full_edge=FULL_EDGE,
        st_part_edge=PART_EDGE,
        ratios=", ".join(f"{p['edge_ratio_gt']:.3f}" for p in st["parts"]),
        random=", ".join(f"{p['edge_ratio_random']:.0f}" for p in st["parts"]),
        skin=", ".join(f"{p['edge_ratio_skinning']:.3f}" for p in st["parts"]),
        skin_range=", ".join(
            "{:.2f}-{:.2f}".format(*p["edge_ratio_skinning_p5_p95"]) for p in st["parts"]
        ),
    )


README_TEMPLATE = """\
# SPFC demo: a procedural creature and three parts of a deformed copy

Generated by `python assets/make_demo.py` (seed {st[seed]}, pymeshlab {pymeshlab}; deterministic,
well under a minute). Do not edit by hand: rerun the script, which also rewrites this file.
Nothing here comes from a third-party data set.

## Files
| file | content |
|---|---|
| `full.off` | full shape, {st[full_vertices]} vertices, {st[full_faces]} faces, \
area {st[full_area]:.4f}: closed, connected, genus 0, rest pose |
| `full_uv.npy` | `(n_full, 2)` float32 UV per `full.off` vertex (file order) |
| `part_1.off` | front: head, neck (horn on the left, +y), both front legs, chest |
| `part_2.off` | middle of the torso with the off-centre hump (a tube, two boundary loops) |
| `part_3.off` | rear: both hind legs and the tail without its tip (two boundary loops) |
| `part_k.map` | one line per vertex of `part_k.off` (file order): 0-based vertex index in \
`full.off`; `-1` would mean "no match" (none occurs) |

| part | vertices | faces | area (of full) | boundary loops | median GT edge ratio | \
median skinning edge ratio |
|---|---|---|---|---|---|---|
{rows}

## Conventions
- Units are the files' (the creature is about 2.6 long, +x is forward, +z up, +y its left).
- Vertex order is file order everywhere. A part's vertices are those of the deformed copy that the
  part contains, in the copy's order; the copy itself ({st[deformed_vertices]} vertices) is not
  written.
- The parts are in the deformed pose and in the frame of `full.off` (put side by side they
  reassemble the bent creature); `full.off` is in the rest pose.
- Null segment: the parts cover {frac:.1%} of the full area ({rest_frac:.1%} measured in the rest
  pose). The missing {null:.1%} is the tail tip (radius {tip} around {tail}) plus one strip of
  triangles along each cut, whose corners fall in two parts.
- UV: `u` = angle about the torso axis (x) / 2π, seam on the belly midline (between the legs, no
  limb crosses it), `v` = x normalised to [0, 1]. A texture that tiles in `u` (a checkerboard with
  an integer number of squares across) shows no seam.

## How it was made
1. Implicit surface: smooth-min union (blending radius {blend}) of 3 ellipsoids (torso, hump,
   head) and 17 round cones (neck, snout, horn, 2-segment tail, 3-segment legs). Asymmetric:
   horn on the left only, legs of different length and thickness (front right shortest and
   thinnest, hind left longest and thickest), tail swept to the right, hump left of the midline.
2. Marching tetrahedra on a regular grid (spacing 0.025), isotropic remeshing with pymeshlab
   (target edge {st_full_edge}), Newton projection of every vertex onto the exact zero level.
3. Independent second sampling of the same surface (grid spacing 0.028, shifted by half a cell,
   target edge {st_part_edge}): other vertices, other connectivity.
4. Ground truth: each vertex of the second sampling maps to the nearest `full.off` vertex in the
   rest pose. Both meshes lie on the same surface, so this is exact up to sampling: median
   distance {gt_med:.2f}, max {gt_max:.2f} mean full-edge lengths.
5. Parts: vertices are labelled in the rest pose by their dominant skinning bone (limbs, neck,
   head, tail) and, on the torso, by two oblique, gently waved cuts (behind the front hips and the
   neck, in front of the hind hips, the rear one placed so parts 2 and 3 have equal area). Each
   part keeps the triangles whose three corners share its label, then ears and pinched boundary
   vertices are removed: every part is one connected manifold with boundary.
6. Deformation: linear blend skinning with a 13-bone skeleton, weights
   ∝ (distance to bone / bone radius)^-4, joints bent by
{pose}

## Checks (measured by the script)
- Median GT edge ratio = median over part edges of |image edge on `full.off`| / |part edge|:
  {ratios} (a random map: {random}). It mixes the sampling jitter of the map with the
  stretch of the skinning, whose own median edge ratio (deformed / rest) is {skin}
  (5-95 % range {skin_range}; the stretch sits at the bent joints).
- The parts' images on `full.off` are disjoint up to {st[image_overlap_vertices]} shared vertices.
- Every file loads with `spfc_core.load_mesh` without a `MeshWarning`; `tests/test_demo_asset.py`
  checks this and the numbers above.
"""


def main(argv: list[str] | None = None) -> None:
    """Command-line entry point: ``python assets/make_demo.py [--out DIR]``."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=OUT_DIR, help="output folder")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    stats = build(args.out)
    (args.out / "README.md").write_text(readme(stats))
    log.info(json.dumps(stats, indent=1))


if __name__ == "__main__":
    main()
