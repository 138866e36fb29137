"""Orientation step of the refinement (spfc_core.orientation) on a generated mirror-symmetric
problem: plain ZoomOut keeps a mirrored start, the orientation step undoes it."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import trimesh

from spfc_core import Shape
from spfc_core.config import RefineConfig
from spfc_core.descriptors import shot, shot_radius, wks, wks_energies
from spfc_core.orientation import (
    OrientationConfig,
    choose_orientation,
    face_orientations,
    orientation_commutativity,
    orientation_operator,
    orientation_score,
    symmetric_candidates,
)
from spfc_core.refine import refine
from spfc_core.solver import SolverState
from spfc_core.zoomout import fit_C


def mirror_symmetric_shape() -> Shape:
    """A bent, egg-shaped body symmetric only under y → −y (front ≠ back, top ≠ bottom)."""
    m = trimesh.creation.icosphere(subdivisions=4)
    x, y, z = m.vertices.T
    X = np.where(x > 0, 2.0 * x, 1.3 * x)
    Z = 0.7 * z + 0.35 * x**2
    verts = np.c_[X, 1.0 * y, Z]
    shape = Shape.from_arrays(verts, m.faces, name="mirror_body")
    return shape.scaled(1.0 / np.sqrt(shape.area))


@functools.cache
def mirror_problem():
    full = mirror_symmetric_shape()
    keep = full.vertices[:, 0] > -0.15
    part, kept = full.submesh(keep, name="front")
    gt = np.asarray(kept, dtype=np.int64)
    mirrored = full.vertices[gt] * np.array([1.0, -1.0, 1.0])
    d = np.linalg.norm(full.vertices[None, :, :] - mirrored[:, None, :], axis=2)
    mirror_map = np.argmin(d, axis=1).astype(np.int64)
    return full, part, gt, mirror_map


def map_error(full: Shape, p2p: np.ndarray, gt: np.ndarray) -> float:
    return float(np.mean(np.linalg.norm(full.vertices[p2p] - full.vertices[gt], axis=1)))


@functools.cache
def shot_descriptors() -> tuple[np.ndarray, np.ndarray]:
    full, part, _, _ = mirror_problem()
    radius = shot_radius(full, 0.05)
    return shot(full, radius), shot(part, radius)


def solver_state(full: Shape, part: Shape, gt: np.ndarray, start: np.ndarray) -> SolverState:
    """A solver state whose map is ``start``, localised on the true region, with the
    pipeline's SHOT descriptors (as the solver leaves them in ``state.descriptors``)."""
    k = 40
    evals_f, evecs_f = full.eigenpairs(k)
    evals_p, evecs_p = part.eigenpairs(k)
    G, F = shot_descriptors()
    region = np.zeros(full.n_vertices)
    region[gt] = 1.0
    etas = np.vstack([1.0 - region, region])
    r = int(np.sum(evals_p < evals_f[-1]))
    state = SolverState(full, [part], 1.0, evals_f, evecs_f, [evals_p], [evecs_p], [r])
    state.p2p = [start]
    state.etas = etas
    state.descriptors = (G, [F])
    return state


@pytest.fixture(scope="module")
def problem():
    full, part, gt, mirror = mirror_problem()
    return full, part, gt, mirror.copy()


def test_mirror_map_reverses_orientation(problem):
    full, part, gt, mirror = problem
    evecs = part.eigenpairs(30)[1]
    assert orientation_score(part, full, gt, evecs) > 0.95
    assert orientation_score(part, full, mirror, evecs) < -0.95
    assert face_orientations(part, full, gt, evecs).shape == (part.n_faces,)


def test_point_cloud_parts_are_scored_on_neighbour_fans(problem):
    """A cloud part has no triangles: the fans of its nearest neighbours, around its
    estimated normals, separate the direct map from the mirror map as the faces do; the
    consistent points of the direct map are nearly all of them, of the mirror map few."""
    from spfc_core.orientation import OrientationConfig, consistent_vertices, point_orientations
    from spfc_core.pointcloud import as_point_cloud

    full, part, gt, mirror = problem
    cloud, full_cloud = as_point_cloud(part), as_point_cloud(full)
    assert cloud.n_vertices == part.n_vertices and full_cloud.n_vertices == full.n_vertices
    evecs = cloud.eigenpairs(30)[1]
    for target in (full, full_cloud):  # a mesh or a cloud full shape
        assert orientation_score(cloud, target, gt, evecs) > 0.9
        assert orientation_score(cloud, target, mirror, evecs) < -0.9
    assert point_orientations(cloud, full_cloud, gt, evecs).shape == (cloud.n_vertices,)
    cfg = OrientationConfig()
    assert len(consistent_vertices(cloud, full_cloud, gt, evecs, cfg)) > 0.9 * cloud.n_vertices
    assert len(consistent_vertices(cloud, full_cloud, mirror, evecs, cfg)) < 0.1 * cloud.n_vertices


def test_symmetric_candidates_contain_the_reflection(problem):
    full, part, gt, mirror = problem
    region = np.zeros(full.n_vertices, dtype=bool)
    region[gt] = True
    cands = dict(symmetric_candidates(full, region, mirror))
    assert len(cands) == 7
    best = min(map_error(full, c, gt) for c in cands.values())
    assert best < 0.02 < map_error(full, mirror, gt)


def test_bcicp_operator_separates_mirror_from_direct(problem):
    full, part, gt, mirror = problem
    k = 20
    evals_f, evecs_f = full.eigenpairs(k)
    evals_p, evecs_p = part.eigenpairs(k)
    energies, sigma = wks_energies(evals_f, 10)
    g_full = wks(evals_f, evecs_f, energies=energies, sigma=sigma)[:, 3]
    op_full = orientation_operator(full, g_full, evecs_f)
    op_part = orientation_operator(part, g_full[gt], evecs_p)
    direct = orientation_commutativity(fit_C(evecs_p, part.mass, evecs_f, gt), op_part, op_full)
    flipped = orientation_commutativity(
        fit_C(evecs_p, part.mass, evecs_f, mirror), op_part, op_full
    )
    assert direct < 0.5 < 1.5 < flipped


def test_old_refinement_keeps_the_flip_new_one_undoes_it(problem):
    full, part, gt, mirror = problem
    state = solver_state(full, part, gt, mirror)
    old = refine(state, RefineConfig(method="zoomout", orientation=False))[0]
    new = refine(state, RefineConfig(method="zoomout", orientation=True))[0]
    evecs = state.evecs_parts[0]
    assert map_error(full, old, gt) > 0.1  # plain ZoomOut stays at the mirrored fixed point
    assert orientation_score(part, full, old, evecs) < 0
    assert map_error(full, new, gt) < 0.02
    assert orientation_score(part, full, new, evecs) > 0.9


def test_orientation_step_keeps_a_correct_map(problem):
    full, part, gt, _ = problem
    state = solver_state(full, part, gt, gt.copy())
    new = refine(state, RefineConfig(method="zoomout", orientation=True))[0]
    assert map_error(full, new, gt) < 0.02


def test_without_descriptors_the_map_is_unchanged(problem):
    full, part, gt, mirror = problem
    state = solver_state(full, part, gt, mirror)
    state.descriptors = None
    a = refine(state, RefineConfig(method="zoomout", orientation=True))[0]
    b = refine(state, RefineConfig(method="zoomout", orientation=False))[0]
    np.testing.assert_array_equal(a, b)


def test_polish_restarts_from_every_first_size_and_keeps_the_lowest_energy(problem):
    """Where a polish restart ends depends on its first size; each size of
    ``polish_k0`` is tried and the lowest energy kept (the demo's torso: k0 = 16 left a
    reversed patch that k0 = 12 carried back)."""
    full, part, gt, mirror = problem
    G, F = shot_descriptors()
    rng = np.random.default_rng(0)
    start = np.where(rng.random(part.n_vertices) < 0.3, mirror, gt)  # a partly reversed map
    calls = []

    def polish(m, k0):
        calls.append(k0)
        return gt.copy() if k0 == 10 else start.copy()  # only one first size repairs it

    cfg = OrientationConfig(n_refined=0, polish_k0=(16, 12, 10, 8))
    _, evecs_p = part.eigenpairs(40)
    choice = choose_orientation(
        part, full, start, evecs_p, F, G, np.ones(full.n_vertices, bool), lambda m: m, cfg, polish
    )
    assert calls == [16, 12, 10, 8]
    assert choice.label == "refined+polish(10)"
    np.testing.assert_array_equal(choice.p2p, gt)
    assert choice.energy < choice.energies["refined"]
