"""Benchmark-data tests of spfc_core.datasets (SHREC'16 partial, FAUST_r).

They read ``$SPFC_DATA`` (a folder with ``shrec16_partial_train/`` and ``faust_r_5k_ren2018/``)
and skip when it is unset. The data is research-only and is never copied into the repo.
"""

from __future__ import annotations

import logging
import time
import warnings

import numpy as np
import pytest

from spfc_core import MeshWarning, Shape
from spfc_core.datasets import (
    FaustR,
    GroundTruth,
    MultiPartProblem,
    Shrec16Partial,
    default_data_root,
    faust_multipart,
    shrec16_multipart,
)

pytestmark = pytest.mark.data
log = logging.getLogger(__name__)

ROOT = default_data_root()
SKIP_REASON = "SPFC_DATA is not set (folder with shrec16_partial_train/ and faust_r_5k_ren2018/)"


def _require(sub: str):
    if ROOT is None:
        pytest.skip(SKIP_REASON)
    path = ROOT / sub
    if not path.is_dir():
        pytest.skip(f"{path} does not exist")
    return path


@pytest.fixture(scope="module")
def shrec() -> Shrec16Partial:
    return Shrec16Partial(_require("shrec16_partial_train"))


@pytest.fixture(scope="module")
def faust() -> FaustR:
    return FaustR(_require("faust_r_5k_ren2018"))


def _edge_ratio(part: Shape, gt: GroundTruth, full: Shape) -> float:
    """Median ratio of mapped to original edge length (1 for an isometric, correct map)."""
    pts = gt.points(full)
    f = part.faces
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])  # interior edges twice
    ok = gt.mapped[e[:, 0]] & gt.mapped[e[:, 1]]
    e = e[ok]
    mapped = np.linalg.norm(pts[e[:, 0]] - pts[e[:, 1]], axis=1)
    orig = np.linalg.norm(part.vertices[e[:, 0]] - part.vertices[e[:, 1]], axis=1)
    return float(np.median(mapped / orig))


def _check_problem(prob: MultiPartProblem, min_coverage: float) -> None:
    assert prob.n_parts == prob.metadata["m"] - (prob.metadata["drop_piece"] is not None)
    for part, gt, pos in zip(prob.parts, prob.gts, prob.piece_of_source, strict=True):
        assert part.n_components == 1 and part.n_vertices >= 30
        assert np.all(np.diff(pos) > 0)
        gt.check(prob.full, part)
        assert gt.coverage >= min_coverage
    assert prob.null_region.shape == (prob.full.n_vertices,)


# --------------------------------------------------------------------------------------------
# SHREC'16
# --------------------------------------------------------------------------------------------


def test_shrec_all_partials_load(shrec: Shrec16Partial) -> None:
    assert len(shrec.classes) == 8
    names = shrec.partials(None)
    assert len(names) == 199
    assert len(shrec.partials("cuts")) == 120 and len(shrec.partials("holes")) == 79
    assert "holes_wolf_shape_10" not in names
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)  # cat.off: 12 duplicate faces
        for name in names:
            part, full, gt, gt_sym = shrec.load(name)
            assert full.name == shrec.class_of(name)
            for g in (gt, gt_sym):
                assert g is not None and g.n_part == part.n_vertices
                g.check(full, part)
                assert g.coverage == 1.0
                assert (g.bary_faces >= 0).all()  # every file triangle found in the mesh
            # barycentric points of a correct gt preserve edge lengths (SOURCE.md: 0.979-1.003)
            assert 0.95 < _edge_ratio(part, gt, full) < 1.05, name
    # ~0.1 s per partial on an idle core (mostly mesh loading); logged, not asserted, because
    # the machine is shared
    log.info("loaded 199 SHREC'16 partials with gt and sym gt in %.1f s", time.perf_counter() - t0)


def test_shrec_cat_duplicate_faces(shrec: Shrec16Partial) -> None:
    """cat.off has 12 duplicate faces: triangle numbers must follow the file's face list."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        part, full, gt, _ = shrec.load("cuts_cat_shape_1")
    assert full.n_faces == 19928  # 19940 in the file
    assert np.median(np.linalg.norm(gt.points(full) - full.vertices[gt.vertex_map], axis=1)) < 1
    assert 0.98 < _edge_ratio(part, gt, full) < 1.02


def test_shrec16_multipart_one_per_class(shrec: Shrec16Partial) -> None:
    probs = list(shrec16_multipart(shrec, subset="cuts", per_class=1, m=3, seed=0))
    assert sorted(p.metadata["cls"] for p in probs) == shrec.classes
    for prob in probs:
        _check_problem(prob, min_coverage=1.0)
        part, full, _, _ = shrec.load(prob.metadata["partial"])
        assert sum(p.n_faces for p in prob.parts) == part.n_faces
        for p in prob.parts:  # area fractions measured on the real data: within 10 %
            assert p.area == pytest.approx(part.area / 3, rel=0.12)
        # the null region is what the benchmark cut removed (near-isometric: area preserved)
        null_area = full.mass[prob.null_region].sum() / full.area
        assert null_area == pytest.approx(1 - part.area / full.area, abs=0.05)


def test_shrec_ground_truth_scores_perfectly(shrec: Shrec16Partial) -> None:
    ev = pytest.importorskip("spfc_core.evaluate", reason="spfc_core.evaluate is not available yet")
    prob = next(shrec16_multipart(shrec, subset="holes", classes=["dog"], per_class=1, m=3))
    evaluator = ev.GeodesicEvaluator(prob.full)
    union = np.zeros(prob.full.n_vertices, dtype=bool)
    for gt, region in zip(prob.gts, prob.part_regions(), strict=True):
        err = evaluator.errors(gt.vertex_map, gt.vertex_map)
        assert np.all(err[gt.mapped] == 0)
        gtr = ev.gt_region(prob.full, gt.vertex_map, rings=1)
        assert ev.region_iou(prob.full, gtr, region) > 0.99
        union |= gtr
    assert ev.region_iou(prob.full, union, ~prob.null_region) > 0.99


# --------------------------------------------------------------------------------------------
# FAUST_r
# --------------------------------------------------------------------------------------------


def test_faust_loads_and_pairs_in_range(faust: FaustR) -> None:
    assert faust.indices == list(range(100))
    t0 = time.perf_counter()
    shapes = [faust.shape(i) for i in faust.indices]
    log.info("loaded 100 FAUST_r shapes in %.1f s", time.perf_counter() - t0)
    assert all(4990 <= s.n_vertices <= 5010 for s in shapes)
    pairs = faust.test_pairs()
    assert len(pairs) == 300
    for i, j in pairs[:60]:
        gt = faust.pair_gt(i, j)
        gt.check(faust.shape(j), faust.shape(i))
        assert 0.6 < gt.coverage < 0.75  # SOURCE.md: about 70 % of the vertices are covered
    for i, j in pairs[:5]:
        ratio = _edge_ratio(faust.shape(i), faust.pair_gt(i, j), faust.shape(j))
        assert 0.8 < ratio < 1.35  # SOURCE.md: per-pair medians 0.88-1.29


def test_faust_multipart(faust: FaustR) -> None:
    probs = list(faust_multipart(faust, pairs=[(1, 0), (11, 10)], m=3, seed=0))
    for prob in probs:
        _check_problem(prob, min_coverage=0.55)
        assert prob.metadata["subject"] == faust.subject(prob.metadata["full_index"])
        # pieces cover a complete scan: only sampling gaps could remain null
        assert prob.full.mass[prob.null_region].sum() / prob.full.area < 0.01
    drop = next(faust_multipart(faust, pairs=[(21, 20)], m=4, seed=1, drop_piece=2))
    _check_problem(drop, min_coverage=0.55)
    null_area = drop.full.mass[drop.null_region].sum() / drop.full.area
    assert 0.15 < null_area < 0.35  # one of four area-balanced pieces is missing


def test_faust_cross_subject_ground_truth_is_sane(faust: FaustR) -> None:
    """Scan 1 (subject 0) cut in 3 and matched to scan 10 (subject 1) through the template."""
    prob = next(faust_multipart(faust, m=3, seed=0, cross_subject=True))
    assert prob.name == "tr_reg_001_to_tr_reg_010_m3_s0"
    assert prob.metadata["cross_subject"] and prob.metadata["full_subject"] == 1
    _check_problem(prob, min_coverage=0.55)
    rng = np.random.default_rng(0)
    for part, gt in zip(prob.parts, prob.gts, strict=True):
        assert gt.coverage < 0.8  # sparse: about 70 % of the vertices (SOURCE.md)
        # a different body, so not isometric, but mapped edges keep their length on average
        assert 0.8 < _edge_ratio(part, gt, prob.full) < 1.35
        shuffled = gt.vertex_map.copy()
        shuffled[gt.mapped] = rng.permutation(shuffled[gt.mapped])
        assert _edge_ratio(part, GroundTruth(shuffled), prob.full) > 5
    # the three pieces cover the whole scan: only sampling gaps could remain null
    assert prob.full.mass[prob.null_region].sum() / prob.full.area < 0.02
    single = next(faust_multipart(faust, m=1, seed=0, cross_subject=True))
    assert single.n_parts == 1 and single.name == "tr_reg_001_to_tr_reg_010_m2_drop1_s0"
    assert 0.8 < _edge_ratio(single.parts[0], single.gts[0], single.full) < 1.35
    null_area = single.full.mass[single.null_region].sum() / single.full.area
    assert 0.35 < null_area < 0.65  # half the body is missing
