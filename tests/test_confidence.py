"""Per-part confidence (spfc_core.confidence): lower on a deliberately broken match."""

from __future__ import annotations

import numpy as np
import pytest

import spfc_core.solver as solver_module
from spfc_core.confidence import (
    FLAG_THRESHOLD,
    adjacency_disagreement,
    blamed_disagreement,
    combine,
    geodesic_distortion,
    part_confidences,
    shared_vertices,
    weakest_signal,
)
from spfc_core.config import MatchConfig
from spfc_core.pipeline import match
from spfc_core.pointcloud import as_point_cloud
from tests.test_orientation import map_error, mirror_symmetric_shape


def asymmetric_problem():
    full = mirror_symmetric_shape()
    v = full.vertices
    part, _ = full.submesh((v[:, 0] > 0.0) & (v[:, 1] > -0.1), name="corner")
    return full, part


def config() -> MatchConfig:
    """The default pipeline (SHOT), smaller bases and no R_part to keep the test short;
    the fast test config's WKS map is itself wrong on this shape (and rightly not trusted)."""
    cfg = MatchConfig()
    cfg.solver.k = 40
    cfg.solver.gamma1 = 0.0
    return cfg


@pytest.fixture(scope="module")
def results():
    full, part = asymmetric_problem()
    good = match(full, [part], config())
    original = solver_module.compute_descriptors

    def shuffled(*args, **kwargs):
        g, f = original(*args, **kwargs)
        rng = np.random.default_rng(0)
        return g, [fi[rng.permutation(len(fi))] for fi in f]

    solver_module.compute_descriptors = shuffled
    try:
        broken = match(full, [part], config())
    finally:
        solver_module.compute_descriptors = original
    return good, broken


def test_confidence_lower_on_shuffled_descriptors(results):
    good, broken = results
    full, part = asymmetric_problem()
    v = full.vertices
    gt = np.flatnonzero((v[:, 0] > 0.0) & (v[:, 1] > -0.1))
    assert map_error(full, good.parts[0].p2p, gt) < 0.03  # the correct match is correct
    assert map_error(full, broken.parts[0].p2p, gt) > 0.1
    c_good, c_bad = good.parts[0].confidence, broken.parts[0].confidence
    assert 0.0 <= c_bad < c_good <= 1.0
    assert c_good >= FLAG_THRESHOLD > c_bad
    assert broken.parts[0].flagged and not good.parts[0].flagged


def test_signals_are_scores_in_unit_interval(results):
    good, broken = results
    for res in (good, broken):
        sig = res.parts[0].confidence_signals
        assert {"descriptor", "coverage", "orientation", "neighbours", "continuity"} <= set(sig)
        assert all(0.0 <= v <= 1.0 for v in sig.values())
    assert weakest_signal(broken.parts[0].confidence_signals) is not None


def test_combine_is_a_weighted_geometric_mean():
    assert combine({"descriptor": 1.0, "spectral": 1.0}) == pytest.approx(1.0)
    low = combine({"descriptor": 0.1, "spectral": 1.0, "coverage": 1.0})
    assert 0.1 < low < 1.0
    assert np.isnan(combine({}))
    assert weakest_signal({"a": 0.9, "b": 0.2}) == "b"


def test_part_confidences_without_descriptors(results):
    """A state without descriptors (e.g. built by hand) still gets a confidence."""
    full, part = asymmetric_problem()
    from tests.test_orientation import solver_state

    gt = np.flatnonzero((full.vertices[:, 0] > 0.0) & (full.vertices[:, 1] > -0.1))
    state = solver_state(full, part, gt, gt.copy())
    state.descriptors = None
    ((conf, sig),) = part_confidences(state, [gt])
    assert "descriptor" not in sig and 0.0 <= conf <= 1.0


def test_geodesic_distortion_separates_a_wrong_region():
    """A map onto another region of another shape bends the part's geodesic distances (the
    ``isometry`` signal); the identity map of a cut piece hardly does."""
    full, part = asymmetric_problem()
    v = full.vertices
    gt = np.flatnonzero((v[:, 0] > 0.0) & (v[:, 1] > -0.1))
    moved = full.vertices[gt] * np.array([-0.65, 1.0, 1.0])  # onto the narrower back half
    d = np.linalg.norm(v[None, :, :] - moved[:, None, :], axis=2)
    wrong = np.argmin(d, axis=1).astype(np.int64)
    assert geodesic_distortion(part, full, gt) < 0.05
    assert geodesic_distortion(part, full, wrong) > 0.15
    assert np.isnan(geodesic_distortion(part, as_point_cloud(full), gt))


def two_part_state(full, part, gt):
    """A hand-built state with ``part`` twice (both localised on its true region)."""
    from spfc_core.solver import SolverState

    k = 30
    evals_f, evecs_f = full.eigenpairs(k)
    evals_p, evecs_p = part.eigenpairs(k)
    region = np.zeros(full.n_vertices)
    region[gt] = 1.0
    r = int(np.sum(evals_p < evals_f[-1]))
    state = SolverState(
        full, [part, part], 1.0, evals_f, evecs_f, [evals_p] * 2, [evecs_p] * 2, [r, r]
    )
    state.etas = np.vstack([1.0 - region, region * 0.5, region * 0.5])
    state.descriptors = None
    return state


def test_isometry_signal_compares_the_parts_distortions():
    """The part whose map bends its distances more than the other part's gets a low
    ``isometry`` score and a lower confidence; a single part has no reference (left out)."""
    full, part = asymmetric_problem()
    v = full.vertices
    gt = np.flatnonzero((v[:, 0] > 0.0) & (v[:, 1] > -0.1))
    moved = full.vertices[gt] * np.array([-0.65, 1.0, 1.0])
    wrong = np.argmin(np.linalg.norm(v[None] - moved[:, None], axis=2), axis=1).astype(np.int64)
    state = two_part_state(full, part, gt)
    (c_good, s_good), (c_bad, s_bad) = part_confidences(state, [gt, wrong])
    assert s_good["isometry"] == pytest.approx(1.0)
    assert s_bad["isometry"] < 0.5
    assert c_bad < c_good
    ((_, single),) = part_confidences(two_part_state(full, part, gt), [gt])
    assert "isometry" not in single


def cut_in_two(full):
    """Two pieces of ``full`` split by a plane, sharing the vertices of their cut."""
    from spfc_core.datasets.multipart import piece_faces_submesh

    centre = full.vertices[full.faces].mean(axis=1)
    a, ka = piece_faces_submesh(full, centre[:, 0] < 0.1, "left")
    b, kb = piece_faces_submesh(full, centre[:, 0] >= 0.1, "right")
    return [a, b], [ka.astype(np.int64), kb.astype(np.int64)]


def test_adjacency_disagreement_sees_neighbours_that_disagree():
    """Pieces of one scan share their cut: right maps send it to one place (D ~ 0), a piece
    mapped elsewhere pulls it apart; the blame goes to the part trusted less."""
    full, _ = asymmetric_problem()
    parts, kept = cut_in_two(full)
    shared = shared_vertices(parts)
    assert list(shared) == [(0, 1)] and len(shared[(0, 1)][0]) >= 5
    vi, vj = shared[(0, 1)]
    np.testing.assert_allclose(parts[0].vertices[vi], parts[1].vertices[vj])
    d_right = adjacency_disagreement(full, parts, kept)
    assert d_right[0, 1] == pytest.approx(0.0, abs=1e-12) and np.isnan(d_right[0, 0])
    v = full.vertices
    mirrored = v[kept[1]] * np.array([-1.0, 1.0, 1.0])  # the right piece onto the left side
    wrong = np.argmin(np.linalg.norm(v[None] - mirrored[:, None], axis=2), axis=1)
    d_wrong = adjacency_disagreement(full, parts, [kept[0], wrong.astype(np.int64)])
    assert d_wrong[0, 1] > 0.2
    np.testing.assert_array_equal(blamed_disagreement(d_wrong, [0.9, 0.5]), [0.0, d_wrong[0, 1]])
    both = blamed_disagreement(d_wrong, [0.7, 0.7])
    assert both[0] == both[1] == d_wrong[0, 1]
    moved = type(parts[1]).from_arrays(parts[1].vertices + 10.0, parts[1].faces, name="moved")
    apart = [parts[0], moved]
    assert np.isnan(adjacency_disagreement(full, apart, kept)).all()  # fragments in own frames
