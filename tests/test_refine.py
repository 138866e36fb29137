"""The refinement stage (spfc_core.refine): its table of strategies, on a small solver state."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest

from spfc_core import refine as refine_mod
from spfc_core.config import REFINE_METHODS, RefineConfig
from spfc_core.dataterm import estimate_rank
from spfc_core.errors import Cancelled, InputError
from spfc_core.mesh import Shape, normalize_together
from spfc_core.progress import Reporter
from spfc_core.refine import STRATEGIES, icp_refine, refine, target_region
from spfc_core.solver import SolverState
from spfc_core.zoomout import zoomout

from .meshgen import icosphere

K = 40


@pytest.fixture(scope="module")
def state() -> tuple[SolverState, list[np.ndarray]]:
    """Two parts of a deformed sphere, their true maps, the solver's maps (30 % of the vertices
    sent to random full vertices) and indicators of the true regions."""
    v, f = icosphere(3).vertices, icosphere(3).faces
    v = v * [1.0, 0.7, 0.5]
    v[:, 0] += 0.3 * v[:, 1] ** 2
    full = Shape.from_arrays(v, f)
    a, kept_a = full.submesh(v[:, 2] < -0.05)
    b, kept_b = full.submesh(v[:, 2] > 0.15)
    full, parts, scale = normalize_together(full, [a, b])
    evals_full, evecs_full = full.eigenpairs(K)
    eigs = [p.eigenpairs(K) for p in parts]
    rng = np.random.default_rng(0)
    p2p, etas = [], np.zeros((3, full.n_vertices))
    for i, kept in enumerate((kept_a, kept_b)):
        noisy = kept.copy()
        bad = rng.random(len(kept)) < 0.3
        noisy[bad] = rng.integers(0, full.n_vertices, int(bad.sum()))
        p2p.append(noisy.astype(np.int64))
        etas[i + 1, kept] = 1.0
    etas[0] = 1.0 - etas[1:].sum(axis=0)
    r = [estimate_rank(ev, evals_full[:K]) for ev, _ in eigs]
    st = SolverState(
        full=full,
        parts=parts,
        scale=scale,
        evals_full=evals_full,
        evecs_full=evecs_full,
        evals_parts=[ev for ev, _ in eigs],
        evecs_parts=[vec for _, vec in eigs],
        r=r,
        Q=[np.eye(K)[:, :ri] for ri in r],
        p2p=p2p,
        etas=etas,
    )
    return st, [kept_a, kept_b]


def _error(st: SolverState, maps, truth) -> float:
    v = st.full.vertices
    pairs = zip(maps, truth, strict=True)
    return float(np.mean([np.linalg.norm(v[m] - v[t], axis=1).mean() for m, t in pairs]))


def _config(method: str) -> RefineConfig:
    cfg = RefineConfig(method=method)
    zo = dataclasses.replace(cfg.zoomout, k0=6, n_samples_part=200, n_samples_full=400)
    return dataclasses.replace(cfg, zoomout=zo)


def test_the_table_holds_every_method() -> None:
    assert tuple(STRATEGIES) == REFINE_METHODS


@pytest.mark.parametrize("method", ["regzoomout", "zoomout", "icp"])
def test_every_strategy_refines_within_the_target_regions(state, method) -> None:
    st, truth = state
    snaps = []
    maps = refine(st, _config(method), Reporter(snaps.append))
    for i, m in enumerate(maps):
        assert m.dtype == np.int64 and m.shape == st.p2p[i].shape
        assert target_region(st, i, 3)[m].all()
    assert snaps and all(s.stage == "zoomout" and len(s.p2p) == 2 for s in snaps)
    if method != "icp":  # ICP from Q = identity (not a solver's Q) does not repair the map
        # measured: 0.099 before, 0.0080 (regzoomout) / 0.0072 (zoomout) after
        assert _error(st, maps, truth) < 0.2 * _error(st, st.p2p, truth)


def test_none_returns_copies_of_the_solver_maps(state) -> None:
    st, _ = state
    snaps = []
    maps = refine(st, RefineConfig(method="none"), Reporter(snaps.append))
    for got, solver_map in zip(maps, st.p2p, strict=True):
        np.testing.assert_array_equal(got, solver_map)
        assert got is not solver_map
    assert snaps == []


def test_zoomout_strategies_are_the_zoomout_function_per_part(state) -> None:
    st, _ = state
    cfg = _config("regzoomout")
    maps = refine(st, cfg)
    for i in range(2):
        direct = zoomout(
            st.evecs_parts[i],
            st.parts[i].mass,
            st.evecs_full,
            st.full.mass,
            init_p2p=st.p2p[i],
            r=st.r[i],
            k=st.evecs_full.shape[1],
            config=dataclasses.replace(cfg.zoomout, method="regularized"),
            target_mask=target_region(st, i, cfg.grow_rings),
            evals_part=st.evals_parts[i],
        )
        np.testing.assert_array_equal(maps[i], direct.p2p)


def test_icp_strategy_is_icp_refine_per_part(state) -> None:
    st, _ = state
    cfg = dataclasses.replace(_config("icp"), non_colliding=False)
    maps = refine(st, cfg)
    for i in range(2):
        direct = icp_refine(st.evecs_parts[i], st.evecs_full, st.Q[i], 20, None, Reporter())
        np.testing.assert_array_equal(maps[i], direct)


def test_snapshots_carry_every_part_and_the_latest_maps(state) -> None:
    st, _ = state
    snaps = []
    maps = refine(st, _config("zoomout"), Reporter(snaps.append))
    parts_seen = [s.inner for s in snaps]
    assert parts_seen == sorted(parts_seen) and set(parts_seen) == {1, 2}
    np.testing.assert_array_equal(snaps[-1].p2p[1], maps[1])
    np.testing.assert_array_equal(snaps[-1].p2p[0], maps[0])  # part 1 finished before


def test_cancel_stops_refinement(state) -> None:
    st, _ = state
    flag = threading.Event()
    flag.set()
    with pytest.raises(Cancelled):
        refine(st, _config("regzoomout"), Reporter(cancel=flag))


def test_unknown_method_assigned_after_construction(state) -> None:
    st, _ = state
    cfg = RefineConfig()
    cfg.method = "bogus"
    with pytest.raises(InputError, match="refine.method: unknown method 'bogus'; expected one of"):
        refine(st, cfg)


def test_a_registered_strategy_is_used(state, monkeypatch) -> None:
    st, _ = state
    seen = []

    def reverse(state, cfg, reporter):
        seen.append(cfg.method)
        return [p[::-1].copy() for p in state.p2p]

    monkeypatch.setitem(refine_mod.STRATEGIES, "none", reverse)
    maps = refine(st, RefineConfig(method="none"))
    assert seen == ["none"]
    np.testing.assert_array_equal(maps[0], st.p2p[0][::-1])


def _with_placements(st: SolverState, truth, solver_maps, placement_maps) -> SolverState:
    """``st`` with exact extrinsic descriptors (the vertex positions), the given solver maps
    and a placement per part carrying ``placement_maps``."""
    from spfc_core.placement import Placement

    v = st.full.vertices
    empty = np.zeros(0, dtype=np.int64)
    return dataclasses.replace(
        st,
        p2p=[np.asarray(m, dtype=np.int64) for m in solver_maps],
        descriptors=(v, [v[t] for t in truth]),
        proposal_placements=[Placement(empty, empty, 1.0, np.asarray(m)) for m in placement_maps],
    )


def _scrambled(st: SolverState, i: int, seed: int) -> np.ndarray:
    """Part ``i``'s map sent to random vertices of its target region (no structure left)."""
    region = np.flatnonzero(target_region(st, i, 3))
    rng = np.random.default_rng(seed)
    return rng.choice(region, st.parts[i].n_vertices).astype(np.int64)


def test_a_placed_part_is_also_refined_from_its_placement_map(state) -> None:
    """A scrambled solver map and a good placement map: with ``placement_start`` the
    refinement keeps the placement's refined map (lower energy); without it, the solver's."""
    st, truth = state
    scrambled = [_scrambled(st, i, i) for i in range(2)]
    placed = _with_placements(st, truth, scrambled, st.p2p)  # the fixture's 30 %-noise maps
    cfg = dataclasses.replace(_config("regzoomout"), orientation=False)
    with_start = refine(placed, cfg)
    without = refine(placed, dataclasses.replace(cfg, placement_start=False))
    good = refine(dataclasses.replace(st, p2p=st.p2p), cfg)
    assert _error(st, with_start, truth) <= _error(st, good, truth) + 1e-12
    assert _error(st, without, truth) > 3 * _error(st, with_start, truth)


def test_a_worse_placement_map_does_not_replace_the_solver_map(state) -> None:
    st, truth = state
    scrambled = [_scrambled(st, i, 10 + i) for i in range(2)]
    placed = _with_placements(st, truth, st.p2p, scrambled)
    cfg = dataclasses.replace(_config("regzoomout"), orientation=False)
    maps = refine(placed, cfg)
    reference = refine(dataclasses.replace(placed, proposal_placements=[]), cfg)
    for got, want in zip(maps, reference, strict=True):
        np.testing.assert_array_equal(got, want)


def test_without_a_placement_the_refinement_is_unchanged(state) -> None:
    st, _ = state
    cfg = _config("regzoomout")
    none = dataclasses.replace(st, proposal_placements=[None, None])
    for got, want in zip(refine(none, cfg), refine(st, cfg), strict=True):
        np.testing.assert_array_equal(got, want)
