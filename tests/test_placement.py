"""Geodesically consistent placements (spfc_core.placement) on generated shapes."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest

import spfc_core.placement as loc
from spfc_core.config import SolverConfig
from spfc_core.errors import Cancelled, InputError
from spfc_core.evaluate import indicator_iou
from spfc_core.progress import Reporter
from spfc_core.proposals import independent_masks
from spfc_core.solver import eta_of, solve

from .meshgen import grid
from .test_solver import _cheap_config as _solver_cheap_config
from .test_solver import _generated_problem, _mean_iou


def _cheap_config() -> SolverConfig:
    """The solver tests' cheap config with the placements on (set explicitly; the default)."""
    return dataclasses.replace(_solver_cheap_config(), proposal_geodesic=True)


@pytest.fixture(scope="module")
def blob():
    return _generated_problem()


def _part_and_truth(prob, i: int):
    """Part ``i`` and the full-shape vertex of every part vertex (identity ground truth)."""
    return prob.parts[i], np.asarray(prob.gts[i].vertex_map, dtype=np.int64)


def test_graph_geodesics_follow_the_edges() -> None:
    g = grid(11, size=1.0)
    d = loc.graph_geodesics(loc.edge_graph(g), np.array([0]))
    assert d.shape == (1, g.n_vertices)
    assert d[0, 0] == 0.0
    np.testing.assert_allclose(d[0, 10], 1.0)  # along the bottom edge
    assert np.isclose(d[0, 120], np.sqrt(2.0))  # along the diagonal edges
    lim = loc.graph_geodesics(loc.edge_graph(g), np.array([0]), limit=0.35)
    assert np.isinf(lim[0, 10]) and np.isfinite(lim[0, 3])


def test_anchors_keep_their_margin_from_the_boundary() -> None:
    g = grid(21, size=1.0)
    graph = loc.edge_graph(g)
    anchors, dist = loc.part_anchors(g, graph, 6, margin=0.2)
    assert len(np.unique(anchors)) == 6 and dist.shape == (6, g.n_vertices)
    to_bnd = loc.graph_geodesics(graph, g.boundary_vertices).min(axis=0)
    assert np.all(to_bnd[anchors] >= 0.2 - 1e-9)


def test_consistency_picks_the_true_candidates_among_distractors(blob) -> None:
    part, truth = _part_and_truth(blob, 0)
    full = blob.full
    pgraph = loc.edge_graph(part)
    anchors, adist = loc.part_anchors(part, pgraph, 12, margin=0.1)
    rng = np.random.default_rng(0)
    cands = []
    for a in anchors:
        verts = np.r_[truth[a], rng.choice(full.n_vertices, 3, replace=False)]
        order = rng.permutation(4)
        cands.append((verts[order], np.full(4, 0.25)))
    hyps = loc.consistent_matches(
        adist, anchors, cands, loc.edge_graph(full), limit=np.inf, rel_tol=0.1
    )
    kept, targets, score, tdist = hyps[0]
    assert len(kept) >= 10
    assert np.mean(targets == truth[anchors[kept]]) >= 0.9
    assert score > 0.7 and tdist.shape == (len(kept), full.n_vertices)


def test_exact_descriptors_place_the_part(blob) -> None:
    """With per-vertex random descriptors copied to the part, the placement recovers the
    part's region; shuffled full-shape descriptors give no usable placement."""
    full = blob.full
    rng = np.random.default_rng(1)
    g = rng.normal(size=(full.n_vertices, 16))
    graph = loc.edge_graph(full)
    for i in range(len(blob.parts)):
        part, truth = _part_and_truth(blob, i)
        places = loc.place_part(full, part, g, g[truth], graph, n_anchors=12, margin=0.05)
        assert places, "no placement"
        best = places[0]
        assert best.score > 0.8
        err = np.linalg.norm(full.vertices[best.p2p] - full.vertices[truth], axis=1)
        assert np.median(err) < 0.1 * np.sqrt(full.area)
        region = independent_masks(
            np.bincount(best.p2p, minlength=full.n_vertices)[None] > 0, [part.area], full.mass
        )[0]
        assert indicator_iou(full, region.astype(float), blob.part_regions()[i]) > 0.7
    shuffled = g[rng.permutation(full.n_vertices)]
    part, truth = _part_and_truth(blob, 0)
    bad = loc.place_part(full, part, shuffled, g[truth], graph, n_anchors=12, margin=0.05)
    if bad:
        err = np.linalg.norm(full.vertices[bad[0].p2p] - full.vertices[truth], axis=1)
        assert np.median(err) > 0.1 * np.sqrt(full.area)


def test_place_part_rejects_too_few_anchors(blob) -> None:
    part, truth = _part_and_truth(blob, 0)
    g = np.zeros((blob.full.n_vertices, 4))
    with pytest.raises(InputError, match="n_anchors"):
        loc.place_part(blob.full, part, g, g[truth], loc.edge_graph(blob.full), n_anchors=1)


def test_solver_uses_the_placements_for_the_initial_regions(blob) -> None:
    cfg = dataclasses.replace(_cheap_config(), max_outer=0)
    state = solve(blob.full, blob.parts, cfg)
    assert len(state.proposal_placements) == 3
    assert all(p is not None and p.score > 0.3 for p in state.proposal_placements)
    regs = blob.part_regions()
    init = [indicator_iou(blob.full, eta_of(state.Z_init[i + 1]), regs[i]) for i in range(3)]
    # measured: 0.936 (0.946, 0.938, 0.924); descriptor votes alone 0.904
    assert np.mean(init) > 0.88, init
    off = solve(blob.full, blob.parts, dataclasses.replace(cfg, proposal_geodesic=False))
    assert off.proposal_placements == []
    single = solve(blob.full, blob.parts[:1], cfg)
    assert single.proposal_placements == []  # proposal_geodesic_min_parts = 2


def test_generated_problem_localisation_with_placements(blob) -> None:
    state = solve(blob.full, blob.parts, _cheap_config())
    assert state.proposal_placements
    # measured: 0.937 (0.935 without placements); shuffled full-shape descriptors 0.382
    assert _mean_iou(blob, state) > 0.88


def test_cancel_between_placements(blob, monkeypatch) -> None:
    ev = threading.Event()
    calls = []
    orig = loc.place_part

    def cancel_after_first(*args, **kwargs):
        calls.append(1)
        ev.set()
        return orig(*args, **kwargs)

    monkeypatch.setattr(loc, "place_part", cancel_after_first)
    with pytest.raises(Cancelled):
        solve(blob.full, blob.parts, _cheap_config(), Reporter(None, ev))
    assert len(calls) == 1  # checked before the next part


@pytest.mark.parametrize(
    "field, value",
    [
        ("proposal_geodesic", "yes"),
        ("proposal_geodesic_anchors", 2),
        ("proposal_geodesic_candidates", 0),
        ("proposal_geodesic_tolerance", 0.0),
        ("proposal_geodesic_min_score", 1.5),
        ("proposal_geodesic_min_parts", 0),
        ("reloc_blend_placed", 1.5),
        ("proposal_geodesic_spectral_margin", 0.0),
        ("proposal_geodesic_fallback", 1),
    ],
)
def test_config_rejects_bad_placement_values(field, value) -> None:
    with pytest.raises(InputError, match=field):
        SolverConfig(**{field: value})


def test_relocalisation_keeps_the_placement_density(blob) -> None:
    """With ``reloc_blend_placed = 1`` the re-localisation of placed parts is the placement
    itself; with 0 it comes from the point maps alone."""
    cfg = dataclasses.replace(_cheap_config(), reloc_blend_placed=1.0)
    state = solve(blob.full, blob.parts, cfg)
    start = state.z_starts[0][1:] > 0.5
    np.testing.assert_array_equal(start, eta_of(state.Z_init[1:]) > 0.5)
    plain = solve(blob.full, blob.parts, dataclasses.replace(cfg, reloc_blend_placed=0.0))
    assert np.any((plain.z_starts[0][1:] > 0.5) != start)


def test_the_spectrum_keeps_the_placement_only_where_it_matches_better(blob) -> None:
    from spfc_core.solver import _dirichlet_spectrum

    regs = np.array(blob.part_regions())
    spectra = [_dirichlet_spectrum(p, 8) for p in blob.parts]
    wrong = regs[[1, 2, 0]]  # every part's region given to the next part
    assert loc.spectrally_preferred(blob.full, regs, wrong, spectra) == [True, True, True]
    assert loc.spectrally_preferred(blob.full, wrong, regs, spectra) == [False, False, False]
    # a margin larger than every ratio keeps all placements
    assert loc.spectrally_preferred(blob.full, wrong, regs, spectra, margin=1e9) == [True] * 3
    keep = loc.spectrally_preferred(blob.full, wrong, regs, [None] * 3, placed=[1, None, 1])
    assert keep == [True, False, True]  # no spectrum: kept; no placement: not compared


def test_the_spectral_fallback_runs_the_multi_start_only_when_asked(blob) -> None:
    cfg = dataclasses.replace(_cheap_config(), max_outer=0, gamma1=1.0)
    state = solve(blob.full, blob.parts, cfg)
    assert state.proposal_choice == []  # every part placed: no vote multi-start
    assert all(p is not None for p in state.proposal_placements)
    on = solve(blob.full, blob.parts, dataclasses.replace(cfg, proposal_geodesic_fallback=True))
    assert len(on.proposal_choice) == 3


def test_benchmark_dev_split_holds_shapes_1_2_and_the_odd_ones() -> None:
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_localization.py"
    spec = importlib.util.spec_from_file_location("bench_localization", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    dev = [n for n in (f"cuts_cat_shape_{k}" for k in range(1, 16)) if mod.is_dev_partial(n)]
    assert dev == [f"cuts_cat_shape_{k}" for k in (1, 2, 3, 5, 7, 9, 11, 13, 15)]
    assert not mod.is_dev_partial("holes_wolf_shape_4")
