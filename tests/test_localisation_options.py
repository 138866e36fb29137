"""Localisation options of the initial proposal: per-part SHOT radii
(``SolverConfig.proposal_radius``), the adjacency prior (``proposal_adjacency``) and the
ensemble of placement runs (``proposal_geodesic_ensemble``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import spfc_core.placement as loc
from spfc_core import descriptors as dsc
from spfc_core.config import DescriptorConfig, SolverConfig
from spfc_core.errors import InputError
from spfc_core.evaluate import indicator_iou
from spfc_core.proposals import (
    RADIUS_STEP,
    adjacency_prior,
    localisation_descriptors,
    part_radius_factors,
    per_part,
    propose_regions,
)
from spfc_core.solver import eta_of, solve

from .meshgen import icosphere
from .test_solver import _cheap_config, _generated_problem


@pytest.fixture(scope="module")
def sphere_caps():
    """An icosphere and three caps of decreasing size."""
    full = icosphere(3)
    z = full.vertices[:, 2]
    parts = [full.submesh(z > t)[0] for t in (-0.2, 0.6, 0.9)]
    return full, parts


def test_radius_factors_shrink_with_the_area(sphere_caps) -> None:
    full, parts = sphere_caps
    fac = part_radius_factors(full, parts, "area", ref=0.3, floor=0.5)
    assert fac[0] == 1.0  # 60 % of the area: above the reference
    assert fac[0] >= fac[1] >= fac[2] == 0.5  # the smallest cap sits at the floor
    for f, p in zip(fac, parts, strict=True):
        assert 0.5 <= f <= 1.0
        assert abs(f / RADIUS_STEP - round(f / RADIUS_STEP)) < 1e-12
        raw = np.sqrt(p.area / (0.3 * full.area))
        assert abs(f - min(max(raw, 0.5), 1.0)) <= RADIUS_STEP / 2 + 1e-12
    assert part_radius_factors(full, parts, "area", ref=1e-6, floor=0.5) == [1.0] * 3
    assert part_radius_factors(full, parts, "fixed", ref=0.3, floor=0.5) == [1.0] * 3
    with pytest.raises(InputError):
        part_radius_factors(full, parts, "area", ref=0.3, floor=0.0)
    with pytest.raises(InputError):
        part_radius_factors(full, parts, "area", ref=0.0, floor=0.5)
    with pytest.raises(InputError, match="mode"):
        part_radius_factors(full, parts, "thin", ref=0.3, floor=0.5)


def test_boundary_factors_keep_the_share_near_the_cut(sphere_caps) -> None:
    full, parts = sphere_caps
    base = 0.3
    fac = part_radius_factors(full, parts, "boundary", ref=0.5, floor=0.25, base_radius=base)
    graph = loc.edge_graph
    for f, p in zip(fac, parts, strict=True):
        to_bnd = loc.graph_geodesics(graph(p), p.boundary_vertices).min(axis=0)
        if f > 0.25:  # the share near the boundary is within the limit ...
            assert np.mean(to_bnd < f * base) <= 0.5
        if f < 1.0:  # ... and one step up it is not
            assert np.mean(to_bnd < (f + RADIUS_STEP) * base) > 0.5
    assert fac[0] == 1.0 and fac[2] < 1.0  # the large cap keeps it, the small one shrinks
    closed = part_radius_factors(full, [full], "boundary", ref=0.5, floor=0.25)
    assert closed == [1.0]  # no boundary: nothing is cut


def test_per_part_shares_or_checks_the_descriptors() -> None:
    g = np.zeros((5, 2))
    assert all(x is g for x in per_part(g, 3))
    lst = [g, g + 1]
    assert per_part(lst, 2)[1] is lst[1]
    with pytest.raises(InputError, match="2 full-shape descriptor sets for 3 parts"):
        per_part(lst, 3)


def test_localisation_descriptors_use_the_scaled_radius(sphere_caps) -> None:
    full, parts = sphere_caps
    cfg = DescriptorConfig()
    r = dsc.shot_radius(full, cfg.shot_radius)
    g = dsc.shot(full, r)
    fs = [dsc.shot(p, r) for p in parts]
    gs, fs2 = localisation_descriptors(full, parts, g, fs, cfg, [1.0, 0.5, 0.5])
    assert gs[0] is g and fs2[0] is fs[0]  # factor 1: the default descriptors
    assert gs[1] is gs[2]  # one full-shape SHOT per distinct factor
    np.testing.assert_allclose(gs[1], dsc.shot(full, 0.5 * r))
    np.testing.assert_allclose(fs2[2], dsc.shot(parts[2], 0.5 * r))
    with pytest.raises(InputError, match="SHOT"):
        localisation_descriptors(full, parts, g, fs, DescriptorConfig(kind="wks"), [1.0] * 3)


def test_per_part_descriptors_equal_to_the_shared_ones_give_the_same_regions(sphere_caps):
    full, parts = sphere_caps
    rng = np.random.default_rng(0)
    g = rng.standard_normal((full.n_vertices, 8))
    fs = [g[full.submesh(m)[1]] for m in (full.vertices[:, 2] > -0.2, full.vertices[:, 2] > 0.6)]
    ev, evec = full.eigenpairs(20)
    a_masks, a_scores = propose_regions(full, parts[:2], g, fs, ev, evec)
    b_masks, b_scores = propose_regions(full, parts[:2], [g, g.copy()], fs, ev, evec)
    np.testing.assert_array_equal(a_masks, b_masks)
    np.testing.assert_allclose(a_scores, b_scores)


def test_placement_margins_are_per_part(monkeypatch) -> None:
    prob = _generated_problem()
    seen = []
    orig = loc.place_part

    def spy(*args, **kwargs):
        seen.append(kwargs["margin"])
        return orig(*args, **kwargs)

    monkeypatch.setattr(loc, "place_part", spy)
    g = np.eye(prob.full.n_vertices, 4)
    fs = [g[np.asarray(gt.vertex_map)] for gt in prob.gts]
    ev, evec = prob.full.eigenpairs(10)
    loc.placement_densities(prob.full, prob.parts, g, fs, ev, evec, margins=[0.1, 0.2, 0.3])
    assert seen == [0.1, 0.2, 0.3]


def test_solver_with_per_part_radii_localises_the_generated_problem() -> None:
    prob = _generated_problem()
    cfg = dataclasses.replace(
        _cheap_config(),
        max_outer=0,
        proposal_radius="area",
        proposal_radius_ref=0.6,
        proposal_radius_floor=0.5,
    )
    state = solve(prob.full, prob.parts, cfg)
    regs = prob.part_regions()
    init = [indicator_iou(prob.full, eta_of(state.Z_init[i + 1]), regs[i]) for i in range(3)]
    assert np.mean(init) > 0.8, init
    assert all(p is not None for p in state.proposal_placements)


@pytest.mark.parametrize(
    "field, value",
    [
        ("proposal_radius", "thin"),
        ("proposal_radius_ref", 0.0),
        ("proposal_radius_floor", 0.0),
        ("proposal_adjacency", -1.0),
        ("proposal_adjacency_min_score", 1.5),
    ],
)
def test_config_rejects_bad_radius_values(field, value) -> None:
    with pytest.raises(InputError, match=field):
        SolverConfig(**{field: value})


def test_adjacency_prior_pulls_the_weak_part_next_to_the_strong_one(sphere_caps) -> None:
    full, _ = sphere_caps
    z = full.vertices[:, 2]
    top, band, bottom = z > 0.6, (z > 0.2) & (z <= 0.6), z < -0.6
    parts = [full.submesh(top)[0], full.submesh(band)[0]]
    # part 0 sure on the top cap; part 1 votes equally for the band (next to it) and the
    # bottom cap (far from it)
    scores = np.vstack([top * 1.0, (band | bottom) * 0.5])
    new, weak = adjacency_prior(full, parts, scores, [0.9, 0.2], 0.5, 0.3)
    assert weak == [1]
    np.testing.assert_array_equal(new[0], scores[0])
    assert new[1][band].mean() > 2 * new[1][bottom].mean()
    assert np.all(new[1] <= scores[1] + 1e-12)
    same, none = adjacency_prior(full, parts, scores, [0.9, 0.9], 0.5, 1.0)
    assert none == [] and np.array_equal(same, scores)
    same, none = adjacency_prior(full, parts, scores, [0.1, 0.1], 0.5, 1.0)
    assert none == []  # nothing to anchor on


def test_ensemble_averages_the_well_scored_runs() -> None:
    def pl(score):
        return loc.Placement(np.zeros(3, np.int64), np.zeros(3, np.int64), score, np.zeros(2))

    a, b, c = np.array([1.0, 0.0, 0.0]), np.array([0.9, 0.1, 0.0]), np.array([0.0, 0.0, 1.0])
    runs = [[[(pl(0.9), a)], []], [[(pl(0.8), b)], [(pl(0.1), c)]], [[(pl(0.2), c)], []]]
    out = loc.ensemble_placements(runs, 0.3)
    assert out[1] is None  # only a run below the minimum score
    placement, density = out[0]
    np.testing.assert_allclose(density, (a + b) / 2)  # the low-scoring run is left out
    assert placement.score in (0.9, 0.8)
    assert loc.ensemble_placements([], 0.3) == []


def test_ensemble_leaves_out_runs_that_disagree_with_the_central_one() -> None:
    """Three runs agree, one puts the part elsewhere: with ``agree`` the outlier does not
    blur the density; with −1 (every run) it does."""

    def pl(score):
        return loc.Placement(np.zeros(3, np.int64), np.zeros(3, np.int64), score, np.zeros(2))

    here = [
        np.array([1.0, 0.9, 0.0, 0.0]),
        np.array([0.9, 1.0, 0.0, 0.1]),
        np.array([1.0, 1.0, 0.1, 0.0]),
    ]
    elsewhere = np.array([0.0, 0.0, 1.0, 1.0])
    runs = [[[(pl(0.9), d)]] for d in [*here, elsewhere]]
    ((_, agreed),) = loc.ensemble_placements(runs, 0.3, agree=0.9)
    np.testing.assert_allclose(agreed, np.mean(here, axis=0))
    ((_, blurred),) = loc.ensemble_placements(runs, 0.3, agree=-1.0)
    np.testing.assert_allclose(blurred, np.mean([*here, elsewhere], axis=0))


def test_solver_ensemble_of_anchor_counts() -> None:
    prob = _generated_problem()
    cfg = dataclasses.replace(_cheap_config(), max_outer=0, proposal_geodesic_ensemble=(12, 16, 20))
    state = solve(prob.full, prob.parts, cfg)
    regs = prob.part_regions()
    init = [indicator_iou(prob.full, eta_of(state.Z_init[i + 1]), regs[i]) for i in range(3)]
    assert np.mean(init) > 0.85, init
    assert all(p is not None for p in state.proposal_placements)
    with pytest.raises(InputError, match="proposal_geodesic_ensemble"):
        SolverConfig(proposal_geodesic_ensemble=(16, 2))
