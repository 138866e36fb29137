"""Tests of spfc_core.evaluate: geodesic errors, curves, summaries and region IoU."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from spfc_core import InputError, Shape, load_mesh
from spfc_core import evaluate as ev
from spfc_core.evaluate import (
    THRESHOLDS,
    UNMATCHED_ERROR,
    GeodesicEvaluator,
    cumulative_curve,
    gt_region,
    indicator_iou,
    multi_part_iou,
    region_iou,
    summarize_errors,
    symmetric_errors,
    symmetry_aware,
)
from tests.meshgen import grid, icosphere

N_GRID = 41  # 41 x 41 vertices on the unit square: spacing 0.025, area 1


@pytest.fixture(scope="module")
def square() -> Shape:
    return grid(N_GRID, 1.0)


@pytest.fixture(scope="module")
def square_eval(square: Shape) -> GeodesicEvaluator:
    return GeodesicEvaluator(square)


@pytest.fixture(scope="module")
def sphere() -> Shape:
    return icosphere(3, 1.0)


def _ij(shape: Shape) -> tuple[np.ndarray, np.ndarray]:
    """Grid column and row of every vertex of :func:`grid`."""
    n = N_GRID
    idx = np.arange(shape.n_vertices)
    return idx % n, idx // n


# --------------------------------------------------------------------------------------------
# Geodesic errors
# --------------------------------------------------------------------------------------------


def test_identity_map_has_zero_error_and_computes_nothing(sphere: Shape) -> None:
    e = GeodesicEvaluator(sphere)
    ident = np.arange(sphere.n_vertices)
    err = e.errors(ident, ident)
    assert err.dtype == np.float64 and err.shape == (sphere.n_vertices,)
    assert np.all(err == 0.0)
    assert e.n_rows_computed == 0 and e.n_solver_builds == 0


def test_shifted_map_on_flat_square_matches_euclidean(
    square: Shape, square_eval: GeodesicEvaluator
) -> None:
    # Vertex (i, j) is mapped to (i + k, j): distance k * h = 0.1 on a unit-area square.
    # Measured (h = 0.025): median error -0.006, interior max 0.0095, max 0.020 (boundary).
    i, j = _ij(square)
    k, h = 4, 1.0 / (N_GRID - 1)
    rng = np.random.default_rng(0)
    gt = rng.choice(np.flatnonzero(i + k < N_GRID), 150, replace=False)
    err = square_eval.errors(gt + k, gt)
    assert abs(square.area - 1.0) < 1e-12
    assert np.all(np.isfinite(err))
    assert abs(np.median(err) - k * h) < 0.008
    assert np.abs(err - k * h).max() < 0.025  # the heat method is biased low at boundaries
    inner = (j[gt] >= 5) & (j[gt] <= 35) & (i[gt] >= 5) & (i[gt] + k <= 35)
    assert inner.sum() > 30
    assert np.abs(err[inner] - k * h).max() < 0.012


def test_antipodal_map_on_sphere(sphere: Shape) -> None:
    e = GeodesicEvaluator(sphere)
    v = sphere.vertices
    antipode = np.argmin(v @ v.T, axis=1)
    assert np.allclose(v[antipode], -v)  # the icosphere is centrally symmetric
    err = e.errors(antipode, np.arange(sphere.n_vertices))
    expected = np.pi / np.sqrt(4 * np.pi)
    assert np.abs(err - expected).max() < 0.02 * expected


def test_errors_are_scale_invariant(sphere: Shape) -> None:
    rng = np.random.default_rng(3)
    gt = rng.integers(0, sphere.n_vertices, 40)
    pred = rng.integers(0, sphere.n_vertices, 40)
    e1 = GeodesicEvaluator(sphere).errors(pred, gt)
    e2 = GeodesicEvaluator(sphere.scaled(37.0)).errors(pred, gt)
    np.testing.assert_allclose(e1, e2, rtol=1e-4, atol=1e-6)


def test_unmatched_and_missing_ground_truth(square_eval: GeodesicEvaluator) -> None:
    pred = np.array([5, -1, 7, -1, 10])
    gt = np.array([5, 6, -1, -1, 12])
    err = square_eval.errors(pred, gt)
    assert err[0] == 0.0
    assert err[1] == np.inf  # gt valid, no prediction: failure
    assert np.isnan(err[2]) and np.isnan(err[3])  # no ground truth: not evaluated
    assert err[4] == pytest.approx(2.0 / (N_GRID - 1), abs=0.01)
    s = summarize_errors(err)
    assert s["n_points"] == 3 and s["n_unmatched"] == 1
    assert s["mean_geodesic_error"] == pytest.approx((0.0 + UNMATCHED_ERROR + err[4]) / 3)


def test_different_components_give_inf() -> None:
    a = trimesh.creation.icosphere(subdivisions=2)
    b = a.copy()
    b.apply_translation([5.0, 0.0, 0.0])
    m = trimesh.util.concatenate([a, b])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        two = Shape.from_arrays(m.vertices, m.faces)
    na = len(a.vertices)
    e = GeodesicEvaluator(two)
    err = e.errors(np.array([na + 3, 1]), np.array([0, 0]))
    assert err[0] == np.inf and np.isfinite(err[1]) and err[1] > 0
    d = e.distances_from([0])[0]
    assert np.all(np.isinf(d[na:])) and np.all(np.isfinite(d[:na]))


def test_distances_from_shape_dtype_and_copy(square: Shape, square_eval: GeodesicEvaluator) -> None:
    d = square_eval.distances_from(np.array([0, 10]))
    assert d.shape == (2, square.n_vertices) and d.dtype == np.float32
    assert d[0, 0] == 0.0 and d[1, 10] == 0.0 and np.all(d >= 0)
    d[:] = -1.0  # the caller owns the array: the cache must not change
    assert np.all(square_eval.distances_from(np.array([0, 10])) >= 0)
    # corner (0, 0) to corner (1, 0) along the boundary: 1; measured 0.961 (boundary bias)
    corner = square_eval.distances_from([0])[0][N_GRID - 1]
    assert corner == pytest.approx(1.0, abs=0.05)


def test_solver_built_once_and_cache_reused(monkeypatch: pytest.MonkeyPatch, sphere: Shape) -> None:
    built = []
    real = ev.pp3d.MeshHeatMethodDistanceSolver

    class Counting(real):  # type: ignore[misc, valid-type]
        def __init__(self, *args, **kwargs):
            built.append(1)
            super().__init__(*args, **kwargs)

    monkeypatch.setattr(ev.pp3d, "MeshHeatMethodDistanceSolver", Counting)
    rng = np.random.default_rng(0)
    gt = rng.integers(0, sphere.n_vertices, 60)
    pred = rng.integers(0, sphere.n_vertices, 60)
    e = GeodesicEvaluator(sphere)
    assert built == []  # lazy
    first = e.errors(pred, gt)
    computed = e.n_rows_computed
    assert 0 < computed <= len(np.unique(gt))
    second = e.errors(pred, gt)
    e.distances_from(gt[:5])
    np.testing.assert_array_equal(first, second)
    assert e.n_rows_computed == computed  # all rows came from the cache
    assert len(built) == 1 and e.n_solver_builds == 1
    # without a cache the results are the same, rows are recomputed
    nocache = GeodesicEvaluator(sphere, max_cache_bytes=0)
    np.testing.assert_array_equal(nocache.errors(pred, gt), first)
    nocache.errors(pred, gt)
    assert nocache.n_cached == 0 and nocache.n_rows_computed == 2 * computed


def test_cache_is_bounded(sphere: Shape) -> None:
    e = GeodesicEvaluator(sphere, max_cache_bytes=3 * 4 * sphere.n_vertices)
    e.distances_from(np.arange(10))
    assert e.n_cached == 3 and e.n_rows_computed == 10
    e.distances_from([9])  # most recent rows are kept
    assert e.n_rows_computed == 10
    e.clear_cache()
    assert e.n_cached == 0


def test_sources_grouped_by_ground_truth(sphere: Shape) -> None:
    e = GeodesicEvaluator(sphere)
    pred = np.arange(300, 400)
    gt = np.full(100, 321)  # one ground-truth vertex: one distance row
    err = e.errors(pred, gt)
    assert e.n_rows_computed == 1
    ref = e.distances_from([321])[0][pred] / np.sqrt(sphere.area)
    np.testing.assert_allclose(err, ref, rtol=1e-6)
    assert err[pred == 321] == [0.0]


def test_errors_do_not_depend_on_other_pairs_or_cache(square: Shape) -> None:
    rng = np.random.default_rng(5)
    gt = rng.integers(0, square.n_vertices, 80)
    pred = rng.integers(0, square.n_vertices, 80)
    e = GeodesicEvaluator(square)
    e.distances_from(pred[:20])  # warm the cache with prediction-side rows
    full = e.errors(pred, gt)
    part = GeodesicEvaluator(square).errors(pred[::3], gt[::3])
    np.testing.assert_array_equal(full[::3], part)


def test_pair_distances(square_eval: GeodesicEvaluator) -> None:
    n = N_GRID
    src = np.array([20 * n + 3, 20 * n + 3, 10 * n + 10])
    tgt = np.array([20 * n + 3, 20 * n + 37, 30 * n + 30])
    d = square_eval.pair_distances(src, tgt)
    assert d[0] == 0.0
    # measured 0.842 and 0.718
    np.testing.assert_allclose(d[1:], [34 / 40, np.sqrt(2) / 2], atol=0.02)
    with pytest.raises(InputError, match=r"\(3,\) and \(2,\)"):
        square_eval.pair_distances(src, tgt[:2])
    with pytest.raises(InputError, match="sources"):
        square_eval.pair_distances(np.array([-1]), np.array([0]))


@pytest.mark.parametrize(
    ("pred", "gt", "needle"),
    [
        (np.zeros(3, dtype=np.int64), np.zeros(4, dtype=np.int64), "(3,) and (4,)"),
        (np.zeros((2, 2), dtype=np.int64), np.zeros(4, dtype=np.int64), "(2, 2)"),
        (np.array([0, 99999]), np.array([0, 1]), "99999"),
        (np.array([0, -2]), np.array([0, 1]), "-2"),
        (np.array([0.0, 1.0]), np.array([0, 1]), "dtype float64"),
    ],
)
def test_errors_input_checks(square_eval: GeodesicEvaluator, pred, gt, needle: str) -> None:
    with pytest.raises(InputError, match=None) as info:
        square_eval.errors(pred, gt)
    assert needle in str(info.value)


def test_errors_barycentric(square: Shape, square_eval: GeodesicEvaluator) -> None:
    f = square.faces[:50]
    tri = np.arange(50)
    w = np.tile([0.2, 0.7, 0.1], (50, 1))
    pred = f[:, 0].copy()
    pred[3] = -1
    tri_m = tri.copy()
    tri_m[4] = -1
    v_err = square_eval.errors_barycentric(pred, tri_m, w)
    expected = square_eval.errors(pred, np.where(tri_m >= 0, f[:, 1], -1))
    np.testing.assert_array_equal(v_err, expected)
    i_err = square_eval.errors_barycentric(pred, tri_m, w, mode="interpolate")
    assert i_err[3] == np.inf and np.isnan(i_err[4])
    # interpolated distance from vertex 0 of the face to the point 0.2 a + 0.7 b + 0.1 c
    pts = (w[:, :, None] * square.vertices[f]).sum(axis=1)
    eu = np.linalg.norm(pts - square.vertices[f[:, 0]], axis=1)
    ok = np.isfinite(i_err)
    assert np.abs(i_err[ok] - eu[ok]).max() < 0.01
    np.testing.assert_array_equal(
        square_eval.errors_barycentric(
            f[:, 0], tri, np.tile([1.0, 0, 0], (50, 1)), mode="interpolate"
        ),
        np.zeros(50),
    )
    with pytest.raises(InputError, match="mode"):
        square_eval.errors_barycentric(pred, tri, w, mode="nearest")
    with pytest.raises(InputError, match=r"\(50, 3\)"):
        square_eval.errors_barycentric(pred, tri, w[:, :2])


def test_symmetric_and_symmetry_aware(square: Shape, square_eval: GeodesicEvaluator) -> None:
    i, j = _ij(square)
    gt = np.arange(0, square.n_vertices, 7)
    gt_sym = (N_GRID - 1 - i[gt]) + N_GRID * j[gt]  # left-right mirror
    sym_err = symmetric_errors(square_eval, gt_sym, gt, gt_sym)
    assert np.all(sym_err == 0.0)
    err, used = symmetry_aware(square_eval, gt_sym, gt, gt_sym)
    assert used and np.all(err == 0.0)
    err, used = symmetry_aware(square_eval, gt, gt, gt_sym)
    assert not used and np.all(err == 0.0)
    # a prediction shifted by one column is closer to gt than to the mirror (away from i = 20)
    sel = np.flatnonzero(i[gt] < 10)
    err, used = symmetry_aware(square_eval, gt[sel] + 1, gt[sel], gt_sym[sel])
    assert not used
    np.testing.assert_allclose(err, 1.0 / (N_GRID - 1), atol=0.01)
    m = symmetric_errors(square_eval, gt[sel] + 1, gt[sel], gt_sym[sel])
    np.testing.assert_array_equal(m, err)


# --------------------------------------------------------------------------------------------
# Curves and summaries
# --------------------------------------------------------------------------------------------


def test_thresholds() -> None:
    assert THRESHOLDS.shape == (51,)
    assert THRESHOLDS[0] == 0.0 and THRESHOLDS[-1] == 0.25
    assert THRESHOLDS[10] == 0.05 and THRESHOLDS[15] == 0.075


def test_curve_known_values() -> None:
    e = np.array([0.0, 0.01, 0.05, 0.1, np.inf, np.nan])
    c = cumulative_curve(e)
    assert c.shape == THRESHOLDS.shape
    assert np.all(np.diff(c) >= 0)
    assert c[0] == pytest.approx(1 / 5)  # 0 <= 0
    assert c[1] == pytest.approx(1 / 5)  # 0.005
    assert c[2] == pytest.approx(2 / 5)  # 0.01 (inclusive)
    assert c[10] == pytest.approx(3 / 5)  # 0.05
    assert c[20] == pytest.approx(4 / 5)  # 0.1
    assert c[-1] == pytest.approx(4 / 5)  # the unmatched point never counts
    s = summarize_errors(e)
    assert s["n_points"] == 5 and s["n_unmatched"] == 1
    assert s["frac_below_0.05"] == pytest.approx(3 / 5)
    assert s["frac_below_0.075"] == pytest.approx(3 / 5)
    assert s["mean_geodesic_error"] == pytest.approx((0.16 + UNMATCHED_ERROR) / 5)
    assert s["curve"] == pytest.approx(c.tolist())


def test_curve_and_summary_edge_cases() -> None:
    assert np.all(np.isnan(cumulative_curve(np.array([np.nan, np.nan]))))
    s = summarize_errors(np.array([]))
    assert s["n_points"] == 0 and np.isnan(s["mean_geodesic_error"])
    np.testing.assert_array_equal(cumulative_curve([0.3, 0.1], [0.0, 0.2, 1.0]), [0, 0.5, 1])
    with pytest.raises(InputError, match="negative"):
        cumulative_curve(np.array([0.1, -0.2]))
    with pytest.raises(InputError, match=r"\(2, 2\)"):
        summarize_errors(np.zeros((2, 2)))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.one_of(st.floats(0, 2), st.just(np.inf), st.just(np.nan)), max_size=60))
def test_curve_properties(values: list[float]) -> None:
    e = np.array(values, dtype=np.float64)
    c = cumulative_curve(e)
    s = summarize_errors(e)
    n = int((~np.isnan(e)).sum())
    assert s["n_points"] == n
    if n == 0:
        assert np.all(np.isnan(c))
        return
    assert np.all(np.diff(c) >= 0) and np.all((c >= 0) & (c <= 1))
    assert s["frac_below_0.05"] == c[10] and s["frac_below_0.075"] == c[15]
    fin = e[np.isfinite(e)]
    assert c[-1] == pytest.approx((fin <= 0.25).sum() / n)
    assert 0 <= s["mean_geodesic_error"] <= 2


# --------------------------------------------------------------------------------------------
# Regions and IoU
# --------------------------------------------------------------------------------------------


def test_region_iou_known_values(square: Shape) -> None:
    i, j = _ij(square)
    left = i < N_GRID // 2
    right = i > N_GRID // 2
    everything = np.ones(square.n_vertices, dtype=bool)
    assert region_iou(square, left, left) == 1.0
    assert region_iou(square, left, right) == 0.0
    # left and right are swapped by the point reflection of the grid, which keeps the
    # triangulation, so they carry equal mass
    half = region_iou(square, left, everything)
    assert half == pytest.approx(region_iou(square, right, everything), rel=1e-12)
    mid = square.mass[i == N_GRID // 2].sum()
    assert half == pytest.approx((1 - mid) / 2, rel=1e-12)
    assert 0.45 < half < 0.5
    assert np.isnan(region_iou(square, ~everything, ~everything))
    with pytest.raises(InputError, match=r"\(5,\)"):
        region_iou(square, left[:5], left)


def test_indicator_and_multi_part_iou(square: Shape) -> None:
    i, _ = _ij(square)
    left = i < N_GRID // 2
    eta = np.where(left, 0.9, 0.1)
    assert indicator_iou(square, eta, left) == 1.0
    assert indicator_iou(square, eta, left, level=0.95) is not None
    assert np.isnan(indicator_iou(square, eta, np.zeros_like(left), level=0.95))
    ious = multi_part_iou(square, [eta, 1.0 - eta], [left, ~left])
    assert ious.shape == (2,) and np.all(ious == 1.0)
    ious = multi_part_iou(square, np.stack([eta, eta]), np.stack([left, ~left]))
    np.testing.assert_array_equal(ious, [1.0, 0.0])
    with pytest.raises(InputError, match="2 indicators and 1 regions"):
        multi_part_iou(square, [eta, eta], [left])
    with pytest.raises(InputError, match=r"\(3,\)"):
        indicator_iou(square, eta[:3], left)


def test_gt_region_full_identity_is_whole_shape(sphere: Shape) -> None:
    assert gt_region(sphere, np.arange(sphere.n_vertices)).all()


def test_gt_region_closing_fills_sparse_ground_truth(square: Shape) -> None:
    i, _ = _ij(square)
    region = i < 20
    part_to_full = np.flatnonzero(region)
    # A dense map: closing changes nothing (no holes, straight border).
    np.testing.assert_array_equal(gt_region(square, part_to_full), region)
    # A sparse map (about 70 % coverage, like FAUST_r): closing restores the region.
    rng = np.random.default_rng(1)
    sparse = np.where(rng.random(len(part_to_full)) < 0.3, -1, part_to_full)
    image = np.zeros(square.n_vertices, dtype=bool)
    image[sparse[sparse >= 0]] = True
    closed = gt_region(square, sparse)
    assert np.all(closed >= image)  # closing is extensive
    assert region_iou(square, image, region) < 0.8
    assert region_iou(square, closed, region) > 0.97
    assert not np.any(closed & ~square.grow(region))  # at most a ring at the border
    dilated = gt_region(square, sparse, mode="dilate")
    assert np.all(dilated >= closed) and dilated.sum() > closed.sum()
    assert region_iou(square, dilated, region) < region_iou(square, closed, region)
    np.testing.assert_array_equal(gt_region(square, sparse, rings=0), image)
    with pytest.raises(InputError, match="mode"):
        gt_region(square, sparse, mode="open")


# --------------------------------------------------------------------------------------------
# Real data (SHREC'16, research-only, read in place)
# --------------------------------------------------------------------------------------------


def _shrec_root() -> Path:
    root = os.environ.get("SPFC_DATA")
    if not root:
        pytest.skip("SPFC_DATA is not set (folder containing shrec16_partial_train/)")
    path = Path(root) / "shrec16_partial_train"
    if not path.is_dir():
        pytest.skip(f"{path} does not exist")
    return path


@pytest.mark.data
def test_shrec_cat_nonmanifold_random_and_identity() -> None:
    root = _shrec_root()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cat = load_mesh(root / "null" / "cat.off.gz")
    assert len(cat.nonmanifold_edges) > 0  # the solver must cope with it
    e = GeodesicEvaluator(cat)
    rng = np.random.default_rng(0)
    gt = rng.choice(cat.n_vertices, 150, replace=False)
    pred = rng.integers(0, cat.n_vertices, 150)
    assert np.all(e.errors(gt, gt) == 0)
    s = summarize_errors(e.errors(pred, gt))
    # a random map on a unit-area animal: mean around 0.6 (peer baseline "random map ≈ 62")
    assert 0.4 < s["mean_geodesic_error"] < 0.8
    assert s["n_points"] == 150 and s["frac_below_0.05"] < 0.05


def test_summarize_parts_pooled_and_mean_over_parts():
    small = np.array([0.1, 0.3])  # mean 0.2
    large = np.array([0.0, 0.0, 0.0, 0.04, np.nan, np.inf])  # inf counts as UNMATCHED_ERROR
    out = ev.summarize_parts([small, None, large], ious=[0.5, None, 0.9])
    assert out["parts"][1] is None
    mean_large = (0.04 + UNMATCHED_ERROR) / 5
    assert out["parts"][2]["mean_geodesic_error"] == pytest.approx(mean_large)
    pooled = out["pooled"]
    assert pooled["n_points"] == 7 and pooled["n_unmatched"] == 1
    assert pooled["label"] == "pooled over all 7 part points"
    assert pooled["mean_geodesic_error"] == pytest.approx((0.4 + 0.04 + UNMATCHED_ERROR) / 7)
    over = out["mean_over_parts"]
    assert over["label"] == "mean over parts" and over["n_parts"] == 2
    assert over["mean_geodesic_error"] == pytest.approx((0.2 + mean_large) / 2)
    assert over["iou"] == pytest.approx(0.7)
    assert over["frac_below_0.05"] == pytest.approx((0.0 + 4 / 5) / 2)
    np.testing.assert_allclose(
        over["curve"],
        (np.array(cumulative_curve(small)) + np.array(cumulative_curve(large))) / 2,
    )


def test_summarize_parts_without_ground_truth_and_bad_lengths():
    out = ev.summarize_parts([None, None])
    assert out["pooled"]["n_points"] == 0 and np.isnan(out["pooled"]["mean_geodesic_error"])
    assert out["mean_over_parts"]["n_parts"] == 0
    assert np.isnan(out["mean_over_parts"]["mean_geodesic_error"])
    with pytest.raises(InputError, match="2 IoUs for 1 parts"):
        ev.summarize_parts([np.zeros(3)], ious=[0.1, 0.2])
