"""Matching at a working resolution (spfc_core.resolution): sizes, decimation, projection,
carrying the result back to every input vertex, and the option off = the old path."""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree
from threadpoolctl import threadpool_limits

from spfc_core import Shape
from spfc_core import resolution as res
from spfc_core.config import MatchConfig
from spfc_core.datasets import GroundTruth, make_multipart
from spfc_core.errors import InputError, MeshWarning
from spfc_core.export import export_result
from spfc_core.pipeline import match
from spfc_core.refine import refine
from spfc_core.solver import solve
from tests.meshgen import grid, icosphere

#: Working size of the tests: the 2562-vertex native problem's full shape.
WORKING = 2600


def _blob() -> Shape:
    """An asymmetric blob (warped icosphere, 2562 vertices), as in test_solver."""
    s = icosphere(4)
    v = s.vertices.copy()
    x, y, z = v.T
    v = (
        v
        * (
            1.0
            + 0.35 * np.exp(-((x - 0.6) ** 2 + (y - 0.5) ** 2) / 0.1)
            + 0.25 * np.exp(-((y + 0.7) ** 2 + z**2) / 0.05)
        )[:, None]
    )
    v[:, 0] *= 1.6
    v[:, 2] += 0.3 * v[:, 0] ** 2
    return Shape.from_arrays(v, s.faces, name="blob")


def _subdivided(shape: Shape) -> Shape:
    """Midpoint subdivision (4x the faces; the original vertices come first)."""
    v, f = trimesh.remesh.subdivide(shape.vertices, shape.faces)
    return Shape.from_arrays(v, f, name=shape.name, source=f"{shape.name}_x4")


@pytest.fixture(scope="module")
def problems():
    """The native 2.5k two-part problem and its 4x subdivided (10k) version."""
    full = _blob()
    gt = GroundTruth(np.arange(full.n_vertices), source="identity")
    native = make_multipart(full, full, gt, m=2, seed=1, name="blob")
    big_full = _subdivided(native.full)
    big_parts = [_subdivided(p) for p in native.parts]
    return native, big_full, big_parts


def _config(working: int) -> MatchConfig:
    """SHOT, one outer iteration, no R_part (as test_solver's cheap configuration)."""
    cfg = MatchConfig(working_vertices=working)
    s = cfg.solver
    cfg.solver = dataclasses.replace(
        s, max_outer=1, z_maxiter=10, gamma1=0.0, data=dataclasses.replace(s.data, max_outer=60)
    )
    return cfg


@pytest.fixture(scope="module")
def native_result(problems):
    native, _, _ = problems
    return match(native.full, native.parts, _config(0))


@pytest.fixture(scope="module")
def large_run(problems):
    """The 10k problem at working size 2600; also keeps the working problem and result."""
    _, big_full, big_parts = problems
    snaps, kept = [], {}
    carry_back = res.WorkingProblem.carry_back

    def keep(self, result, *args):
        kept.update(problem=self, result=result)
        return carry_back(self, result, *args)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(res.WorkingProblem, "carry_back", keep)
        result = match(big_full, big_parts, _config(WORKING), callback=snaps.append)
    return result, snaps, kept


# ---- configuration and sizes ---------------------------------------------------------------


@pytest.mark.parametrize("value", [-1, 1, 999, 2.5, True, "10000", None])
def test_working_vertices_rejects_bad_values(value) -> None:
    with pytest.raises(InputError, match="working_vertices"):
        MatchConfig(working_vertices=value)


def test_working_vertices_round_trips() -> None:
    assert MatchConfig().working_vertices == 10000
    cfg = MatchConfig.from_dict({"working_vertices": 0})
    assert cfg.working_vertices == 0
    assert MatchConfig.from_dict(cfg.to_dict()).working_vertices == 0
    assert MatchConfig(working_vertices=np.int64(5000)).working_vertices == 5000
    with pytest.raises(InputError, match="working_vertices"):
        MatchConfig.from_dict({"working_vertices": 10})


def test_working_sizes(problems) -> None:
    native, big_full, big_parts = problems
    assert res.working_sizes(big_full, big_parts, 0) == [None] * 3
    # inputs at or below the working size are never reduced (SHREC'16 parts are up to 2.4x
    # denser than their null shapes)
    assert res.working_sizes(native.full, native.parts, WORKING) == [None] * 3
    sizes = res.working_sizes(big_full, big_parts, WORKING)
    assert sizes[0] == WORKING
    for part, size in zip(big_parts, sizes[1:], strict=True):
        expected = max(res.MIN_PART_VERTICES, int(np.ceil(WORKING * part.area / big_full.area)))
        assert size == expected and part.n_vertices > res.PART_DENSITY_SLACK * size


# ---- geometry ------------------------------------------------------------------------------


def test_surface_projection_matches_brute_force() -> None:
    shape = _blob()
    rng = np.random.default_rng(0)
    pts = shape.vertices[rng.choice(shape.n_vertices, 400)] + 0.01 * rng.standard_normal((400, 3))
    faces, weights = res.surface_projection(pts, shape)
    assert np.all(weights >= -1e-12) and np.allclose(weights.sum(axis=1), 1.0)
    proj = np.einsum("pk,pkd->pd", weights, shape.vertices[shape.faces[faces]])
    tri = shape.vertices[shape.faces]
    w_all = res._closest_on_triangles(
        np.broadcast_to(pts[:, None], (len(pts), len(tri), 3)), tri[:, 0], tri[:, 1], tri[:, 2]
    )
    best = np.linalg.norm(np.einsum("ptk,tkd->ptd", w_all, tri) - pts[:, None], axis=2).min(1)
    np.testing.assert_allclose(np.linalg.norm(proj - pts, axis=1), best, atol=1e-12)


def test_decimation_keeps_a_valid_mesh_and_its_boundary() -> None:
    flat = _subdivided(_subdivided(grid(41)))
    reduced, problems = res.decimate(flat, 1500)
    assert reduced is not None, problems
    assert abs(reduced.n_vertices - 1500) < 150
    assert res.working_mesh_problems(flat, reduced) == []
    assert len(reduced.nonmanifold_edges) == 0 and len(reduced.boundary_loops) == 1
    # the boundary stays on the square's edges (measured: within 0.17 of a working edge; a
    # corner may be cut by up to one edge, which working_mesh_problems allows)
    b = reduced.vertices[reduced.boundary_vertices]
    to_edge = np.minimum(np.minimum(b[:, 0], 1 - b[:, 0]), np.minimum(b[:, 1], 1 - b[:, 1]))
    assert to_edge.max() < 0.25 * res.mean_edge_length(reduced)


def test_decimation_retries_when_the_collapse_leaves_holes(monkeypatch) -> None:
    import fast_simplification

    # A collapse can leave zero-area triangles, i.e. holes once they are dropped (seen on
    # midpoint-subdivided meshes). Make the first collapse leave a hole for certain, so that the
    # retry with another jitter / aggressiveness is what is tested.
    real = fast_simplification.simplify
    calls = []

    def holed_first(*args, **kwargs):
        v, f = real(*args, **kwargs)
        calls.append(len(f))
        return (v, f[1:]) if len(calls) == 1 else (v, f)

    monkeypatch.setattr(fast_simplification, "simplify", holed_first)
    big = _subdivided(_blob())
    reduced, problems = res.decimate(big, WORKING)
    assert len(calls) >= 2, "the holed first collapse was accepted"
    assert reduced is not None and problems == []
    assert len(reduced.boundary_loops) == 0 and reduced.n_components == 1
    assert abs(reduced.area / big.area - 1) < 0.01


def test_working_mesh_problems_finds_a_hole_and_a_moved_boundary() -> None:
    shape = grid(21)
    holed = Shape.from_arrays(shape.vertices, shape.faces[np.arange(shape.n_faces) != 210])
    assert any("boundary loops" in p for p in res.working_mesh_problems(shape, holed))
    shrunk = Shape(0.5 + 0.97 * (shape.vertices - 0.5), shape.faces)
    problems = res.working_mesh_problems(shape, shrunk)
    assert any("boundary" in p or "area" in p for p in problems)


def _with_double_fin(shape: Shape, face: int) -> Shape:
    """``shape`` with two triangles more on the first edge of ``face``: that edge becomes
    non-manifold (4 faces) and the fin's rim a new boundary loop."""
    a, b, _ = shape.faces[face]
    up = np.array([0.0, 0.0, 0.05])
    mid = 0.5 * (shape.vertices[a] + shape.vertices[b])
    n = shape.n_vertices
    v = np.r_[shape.vertices, [mid + up, mid + 2 * up]]
    f = np.r_[shape.faces, [[a, b, n], [b, a, n + 1]]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        return Shape.from_arrays(v, f, name=shape.name, warn_topology=False)


def test_defects_the_input_already_has_do_not_fail_the_checks() -> None:
    """A non-manifold input (the SHREC'16 cat null has 12 non-manifold edges) has a valid
    working mesh with as many; only defects the decimation adds count."""
    finned = _with_double_fin(grid(21), 100)
    assert len(finned.nonmanifold_edges) == 1
    assert res.working_mesh_problems(finned, finned) == []
    twice = _with_double_fin(finned, 500)
    assert any(
        "2 non-manifold edges (the input has 1)" in p
        for p in res.working_mesh_problems(finned, twice)
    )


@pytest.mark.data
def test_the_shrec16_cat_null_decimates_validly() -> None:
    import os

    from spfc_core.datasets import Shrec16Partial

    root = os.environ.get("SPFC_DATA")
    if not root:
        pytest.skip("SPFC_DATA is unset (folder with shrec16_partial_train/)")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        full = Shrec16Partial(f"{root}/shrec16_partial_train").load("cuts_cat_shape_1").full
    big = _subdivided(full)  # 40k vertices, 4x the non-manifold edges
    assert len(big.nonmanifold_edges) > 0  # premise: the input is non-manifold
    reduced, problems = res.decimate(big, full.n_vertices)
    assert reduced is not None, problems
    assert 0.8 * full.n_vertices < reduced.n_vertices < 1.25 * full.n_vertices


def test_failed_decimation_matches_at_input_resolution(problems, monkeypatch) -> None:
    _, big_full, big_parts = problems

    def broken(points, triangles, **kwargs):
        return points, triangles[: len(triangles) // 2]  # half the surface is gone

    monkeypatch.setattr("fast_simplification.simplify", broken)
    with pytest.warns(MeshWarning, match="cannot decimate"):
        assert res.reduce_problem(big_full, big_parts, _config(WORKING)) is None


def test_a_part_that_fails_at_its_working_size_is_decimated_finer(problems, monkeypatch) -> None:
    """Not left at input resolution (many times denser than the working full shape)."""
    _, big_full, big_parts = problems
    sizes = res.working_sizes(big_full, big_parts, WORKING)
    assert sizes[1] is not None  # premise: part 1 is reduced
    decimate, tried = res.decimate, []

    def fails_at_the_first_size(shape, n_vertices, seed=0):
        tried.append((shape.name, n_vertices))
        if shape is big_parts[0] and n_vertices == sizes[1]:
            return None, ["the boundary cut an input corner (simulated)"]
        return decimate(shape, n_vertices, seed)

    monkeypatch.setattr(res, "decimate", fails_at_the_first_size)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MeshWarning)  # no "input resolution" warning
        problem = res.reduce_problem(big_full, big_parts, _config(WORKING))
    assert (big_parts[0].name, round(1.5 * sizes[1])) in tried
    n_work = problem.info["parts"][0]["working_vertices"]
    assert problem.info["parts"][0]["reduced"]
    assert 1.3 * sizes[1] < n_work < 0.8 * big_parts[0].n_vertices


def test_a_part_whose_boundary_corners_are_cut_is_still_decimated(problems, monkeypatch) -> None:
    """Cut corners at every size: the working size with the corner check off, not the input."""
    _, big_full, big_parts = problems
    sizes = res.working_sizes(big_full, big_parts, WORKING)
    problems_of = res.working_mesh_problems

    def corners_always_cut(original, reduced, corners=True):
        found = problems_of(original, reduced, corners)
        if corners and original is big_parts[0]:
            found.append("the boundary cut an input corner (simulated)")
        return found

    monkeypatch.setattr(res, "working_mesh_problems", corners_always_cut)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MeshWarning)  # no "input resolution" warning
        problem = res.reduce_problem(big_full, big_parts, _config(WORKING))
    record = problem.info["parts"][0]
    assert record["reduced"] and 0.8 * sizes[1] < record["working_vertices"] < 1.3 * sizes[1]


def test_a_working_map_comes_back_exactly_between_working_vertices() -> None:
    """An exact working map (a shift by one working edge) is exact at every input vertex, not
    only at those on working vertices (the nearest-vertex composition rounds the others to a
    working vertex's image; the eigenbases do not resolve below the working edge)."""
    coarse, fine = grid(11), grid(41)  # fine vertices at 1/4 of a working edge
    shift = 0.1  # one working edge
    inside = coarse.vertices[:, 0] < 1.0 - 1e-9
    target = cKDTree(coarse.vertices).query(coarse.vertices + [shift, 0.0, 0.0])[1]
    work_map = np.where(inside, target, -1)
    part_prolong = res.Prolongation.between(fine, coarse)
    full_prolong = res.Prolongation.between(fine, coarse)
    candidates = res.candidate_matrix(coarse, full_prolong, res.UPSAMPLE_RINGS)
    p2p = res.barycentric_upsample(work_map, coarse, part_prolong, fine, candidates)
    x = fine.vertices
    exact = x[:, 0] < 0.9 - 1e-9  # every corner of their working triangle is mapped
    want = cKDTree(x).query(x[exact] + [shift, 0.0, 0.0])[1]
    np.testing.assert_array_equal(p2p[exact], want)
    between = exact & (np.abs(x[:, 0] / 0.1 - np.round(x[:, 0] / 0.1)) > 1e-6)
    assert between.sum() > 1000  # most fine vertices lie between working vertices
    composed = part_prolong.vertex_map(work_map, full_prolong)
    assert np.mean(composed[between] != want[between[exact]]) > 0.5  # what the old way gave
    assert np.all(p2p[x[:, 0] > 1.0 - 1e-9] == -1)  # on unmapped working edges: unmapped


# ---- the large problem ---------------------------------------------------------------------


def test_maps_and_indicators_come_back_per_input_vertex(problems, large_run) -> None:
    _, big_full, big_parts = problems
    result, _, _ = large_run
    info = result.working_resolution
    assert info["full"] == {
        "name": big_full.name,
        "input_vertices": big_full.n_vertices,
        "working_vertices": info["full"]["working_vertices"],
        "reduced": True,
    }
    assert abs(info["full"]["working_vertices"] - WORKING) < 0.1 * WORKING
    assert all(p["reduced"] for p in info["parts"])
    assert result.labels.shape == (big_full.n_vertices,)
    assert result.etas.shape == (3, big_full.n_vertices)
    np.testing.assert_allclose(result.etas.sum(axis=0), 1.0, atol=0.35)
    for part, pr in zip(big_parts, result.parts, strict=True):
        for m in (pr.p2p, pr.p2p_solver):
            assert m.shape == (part.n_vertices,) and m.dtype == np.int64
            assert m.min() >= 0 and m.max() < big_full.n_vertices
        assert pr.eta.shape == (big_full.n_vertices,)
        # finer than the working mesh: many more distinct targets than working vertices
        assert len(np.unique(pr.p2p)) > 1.5 * info["parts"][0]["working_vertices"]
    assert {"decimate", "upsample", "total"} <= set(result.timings)


def test_snapshots_are_on_the_input_meshes(problems, large_run) -> None:
    _, big_full, big_parts = problems
    _, snaps, _ = large_run
    assert any("working resolution" in s.message for s in snaps if s.stage == "setup")
    assert [s.stage for s in snaps].count("done") == 1 and snaps[-1].stage == "done"
    with_eta = [s for s in snaps if s.eta is not None]
    with_maps = [s for s in snaps if s.p2p is not None]
    assert with_eta and with_maps
    assert all(s.eta.shape == (3, big_full.n_vertices) for s in with_eta)
    for s in with_maps:
        assert [len(m) for m in s.p2p] == [p.n_vertices for p in big_parts]


def _map_error(full: Shape, part_vertices: np.ndarray, p2p: np.ndarray) -> float:
    """Mean distance of the mapped point to the true one (the parts are pieces of the full
    shape), in units of sqrt(area(full))."""
    d = np.linalg.norm(full.vertices[p2p] - part_vertices, axis=1)
    return float(d.mean() / np.sqrt(full.area))


def test_result_is_close_to_the_native_result(problems, native_result, large_run) -> None:
    native, big_full, big_parts = problems
    result, _, kept = large_run
    work, work_result = kept["problem"], kept["result"]
    # measured (mean distance / sqrt(area)): native 0.0027 / 0.0027 (the parts are exact
    # sub-meshes of the full shape, which decimation does not keep), working 0.059 / 0.027,
    # input 0.053 / 0.026; a broken carry-back gives 0.3-0.4
    edge = res.mean_edge_length(work.work_full) / np.sqrt(work.work_full.area)
    for i, (part, big_part) in enumerate(zip(native.parts, big_parts, strict=True)):
        n = part.n_vertices  # the original vertices come first in the subdivided meshes
        e_native = _map_error(native.full, part.vertices, native_result.parts[i].p2p)
        e_work = _map_error(work.work_full, work.work_parts[i].vertices, work_result.parts[i].p2p)
        e_orig = _map_error(big_full, big_part.vertices[:n], result.parts[i].p2p[:n])
        e_all = _map_error(big_full, big_part.vertices, result.parts[i].p2p)
        # carrying the map to every input vertex loses nothing of the working match
        assert e_all <= 1.05 * e_work, (i, e_work, e_all)
        # and the working match is within a few working edges of the native one
        assert e_orig <= e_native + 3 * edge, (i, e_native, e_orig, edge)
    n_full = native.full.n_vertices
    assert np.mean(result.labels[:n_full] == native_result.labels) > 0.85  # measured 0.90


def test_report_records_the_working_resolution(problems, large_run, tmp_path) -> None:
    _, big_full, big_parts = problems
    result, _, _ = large_run
    out = export_result(tmp_path / "run", big_full, big_parts, result)
    report = json.loads(out["report"].read_text())
    assert report["working_resolution"]["full"]["input_vertices"] == big_full.n_vertices
    assert report["parameters"]["working_vertices"] == WORKING


# ---- the option off ------------------------------------------------------------------------


def test_option_off_is_the_old_path(problems, native_result, monkeypatch) -> None:
    native, big_full, big_parts = problems

    def never(*args, **kwargs):
        raise AssertionError("decimate called with working_vertices = 0")

    monkeypatch.setattr(res, "decimate", never)
    assert res.reduce_problem(big_full, big_parts, _config(0)) is None
    # the native problem: working_vertices = 0 and a working size above its size both give
    # exactly the solver + refinement result, with no working_resolution record
    cfg = _config(0)
    with threadpool_limits(limits=cfg.blas_threads, user_api="blas"):  # as match() runs them
        state = solve(native.full, native.parts, cfg.solver)
        maps = refine(state, cfg.refine)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MeshWarning)
        above = match(native.full, native.parts, dataclasses.replace(cfg, working_vertices=10000))
    for result in (native_result, above):
        assert result.working_resolution is None
        for got, want in zip(result.p2p, maps, strict=True):
            np.testing.assert_array_equal(got, want)
        np.testing.assert_array_equal(result.labels, np.argmax(state.etas, axis=0))
