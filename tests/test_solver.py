"""Algorithm 1 (spfc_core.solver): localisation, progress snapshots, cancellation.

Thresholds are set from measurements of the working solver and of a broken one (full-shape
descriptors shuffled across vertices, so the descriptor votes and the data term carry no
information; shuffling the *part* descriptors is not enough, the votes still land inside the
right part); the numbers are in the comments next to each assertion.
"""

from __future__ import annotations

import dataclasses
import os
import re
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import spfc_core.solver as solver_mod
from spfc_core.config import MatchConfig, SolverConfig
from spfc_core.datasets import GroundTruth, make_multipart
from spfc_core.demo import load_demo
from spfc_core.errors import Cancelled, InputError
from spfc_core.evaluate import indicator_iou
from spfc_core.mesh import Shape
from spfc_core.pipeline import fast_test_config
from spfc_core.progress import Reporter
from spfc_core.solver import eta_of, solve

from .meshgen import icosphere


def _mean_iou(prob, state) -> float:
    regs = prob.part_regions()
    return float(
        np.mean([indicator_iou(prob.full, state.etas[i + 1], regs[i]) for i in range(len(regs))])
    )


def _cheap_config() -> SolverConfig:
    """SHOT defaults, one outer iteration (proposal → Q → relocalise → z-step → Q), short
    z-step and MADMM, no R_part (its reduced basis is the costly setup)."""
    cfg = dataclasses.replace(SolverConfig(), max_outer=1, z_maxiter=10, gamma1=0.0)
    return dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, max_outer=60))


@pytest.fixture(scope="module")
def demo():
    return load_demo()


@pytest.fixture
def shuffled_descriptors(monkeypatch):
    """Break the solver: permute the full shape's descriptor rows (seeded)."""
    orig = solver_mod.compute_descriptors

    def broken(*args, **kwargs):
        g, f = orig(*args, **kwargs)
        rng = np.random.default_rng(0)
        return g[rng.permutation(g.shape[0])], f

    monkeypatch.setattr(solver_mod, "compute_descriptors", broken)


def test_demo_localisation(demo) -> None:
    state = solve(demo.full, demo.parts, _cheap_config())
    iou = _mean_iou(demo, state)
    # measured: 0.942 (ZoomOut-upsampled re-localisation; 0.785 without); shuffled 0.155
    assert iou > 0.8, iou
    assert state.proposal_choice == []  # γ1 = 0: no spectral choice among proposals
    assert state.etas.shape == (4, demo.full.n_vertices)
    assert len(state.Q) == len(state.r) == len(state.C) == len(state.p2p) == 3
    for i, p in enumerate(state.parts):
        assert state.Q[i].shape == (SolverConfig().k, state.r[i])
        np.testing.assert_allclose(state.Q[i].T @ state.Q[i], np.eye(state.r[i]), atol=1e-6)
        assert state.p2p[i].shape == (p.n_vertices,)
    assert state.energy_history and all(np.isfinite(h["total"]) for h in state.energy_history)


def test_demo_broken_solver_fails(demo, shuffled_descriptors) -> None:
    state = solve(demo.full, demo.parts, _cheap_config())
    # measured: 0.155 with shuffled full-shape descriptors (working solver: 0.942)
    assert _mean_iou(demo, state) < 0.4


def _generated_problem():
    """An asymmetric blob (warped icosphere), cut into 3 pieces with identical vertices."""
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
    full = Shape.from_arrays(v, s.faces, name="blob")
    gt = GroundTruth(np.arange(full.n_vertices), source="identity")
    return make_multipart(full, full, gt, m=3, seed=1, name="blob")


GENERATED_FLOOR = 0.8
"""Mean IoU the generated problem must reach; a broken localisation must fall below it."""


def test_generated_problem_localisation() -> None:
    prob = _generated_problem()
    state = solve(prob.full, prob.parts, _cheap_config())
    # measured: 0.931; shuffled full-shape descriptors 0.249
    assert _mean_iou(prob, state) > GENERATED_FLOOR


@pytest.fixture(scope="module")
def generated():
    return _generated_problem()


def test_generated_problem_broken_solver_fails(generated, shuffled_descriptors) -> None:
    state = solve(generated.full, generated.parts, _cheap_config())
    # the floor above catches it, with a margin: measured 0.524 with the placement ensemble
    # (geodesic consistency over 5 runs places some pieces even from shuffled descriptors),
    # 0.382 with one placement run, 0.249 without placements
    assert _mean_iou(generated, state) < GENERATED_FLOOR - 0.1


def test_callback_and_shapes(generated) -> None:
    snaps = []
    cfg = dataclasses.replace(fast_test_config().solver, max_outer=2)  # WKS, small R_part
    state = solve(generated.full, generated.parts, cfg, Reporter(snaps.append))
    demo = generated
    # one z-step start and one record of changed labels per outer iteration
    assert len(state.z_starts) == len(state.energy_history) >= 1
    grid = {(k, t) for k in cfg.proposal_select_knn for t in cfg.proposal_select_heat_t}
    placed = [p is not None for p in state.proposal_placements]
    assert len(placed) in (0, 3)  # no placements unless proposal_geodesic is on
    if placed and all(placed):  # placed parts skip the vote multi-start (no spectral fallback)
        assert state.proposal_choice == []
    else:  # R_part on: the multi-start runs for every part
        assert len(state.proposal_choice) == 3 and set(state.proposal_choice) <= grid
    assert all(e.shape == state.etas.shape and e.dtype == np.float32 for e in state.z_starts)
    for start, rec in zip(state.z_starts, state.energy_history, strict=True):
        assert 0 <= rec["z_label_changes"] <= start[1:].size
    last_changed = np.count_nonzero((state.z_starts[-1][1:] > 0.5) != (state.etas[1:] > 0.5))
    assert state.energy_history[-1]["z_label_changes"] == last_changed
    stages = {s.stage for s in snaps}
    assert {"setup", "q-step", "z-step", "solver"} <= stages
    n = demo.full.n_vertices
    z = [s for s in snaps if s.stage == "z-step"]
    assert z and all(s.eta.shape == (4, n) and s.eta.dtype == np.float32 for s in z)
    by_outer: dict[int, list[int]] = {}
    for s in z:
        by_outer.setdefault(s.outer, []).append(s.inner)
    for inners in by_outer.values():
        assert inners == sorted(inners) and len(set(inners)) == len(inners)
    outers = [s.outer for s in snaps if s.stage == "solver"]
    assert outers == sorted(outers) and outers[0] == 0
    el = [s.elapsed for s in snaps]
    assert all(b >= a for a, b in zip(el, el[1:], strict=False))
    assert all(0.0 <= float(s.eta.min()) and float(s.eta.max()) <= 1.0 for s in z)


def test_cancel_stops_quickly(generated) -> None:
    ev = threading.Event()
    t_set = []

    def cb(snap) -> None:
        if snap.stage == "z-step" and not ev.is_set():
            ev.set()
            t_set.append(time.perf_counter())

    cfg = dataclasses.replace(_cheap_config(), gamma1=1.0)
    with pytest.raises(Cancelled):
        solve(generated.full, generated.parts, cfg, Reporter(cb, ev))
    lag = time.perf_counter() - t_set[0]
    assert lag < 0.5, lag  # Reporter.emit re-checks the flag right after the callback


def test_cancel_during_the_proposal_choice(generated, monkeypatch) -> None:
    import spfc_core.hamiltonian as hamiltonian

    ev = threading.Event()
    calls = []
    orig = hamiltonian.region_spectral_mismatch

    def cancel_at_first_solve(*args, **kwargs):
        calls.append(1)
        ev.set()
        return orig(*args, **kwargs)

    monkeypatch.setattr(hamiltonian, "region_spectral_mismatch", cancel_at_first_solve)
    # the vote multi-start (placed parts skip it)
    cfg = dataclasses.replace(_cheap_config(), gamma1=1.0, proposal_geodesic=False)
    with pytest.raises(Cancelled):
        solve(generated.full, generated.parts, cfg, Reporter(None, ev))
    assert len(calls) == 1  # checked before the next eigen-solve


def test_single_part_problems_keep_one_proposal_setting(generated) -> None:
    cfg = dataclasses.replace(fast_test_config().solver, max_outer=0)
    state = solve(generated.full, generated.parts[:1], cfg)
    assert state.proposal_choice == []  # proposal_select_min_parts = 2
    cfg = dataclasses.replace(cfg, proposal_select_min_parts=1)
    state = solve(generated.full, generated.parts[:1], cfg)
    assert len(state.proposal_choice) == 1


def test_initial_indicators_use_no_ground_truth(generated) -> None:
    cfg = dataclasses.replace(_cheap_config(), max_outer=0)
    state = solve(generated.full, generated.parts, cfg)
    eta0 = eta_of(state.Z_init)
    assert eta0.shape == (4, generated.full.n_vertices)
    # the null row is the complement of the part rows
    np.testing.assert_array_equal(eta0[0] > 0.5, ~(eta0[1:] > 0.5).any(axis=0))


DATA = os.environ.get("SPFC_DATA")


@pytest.mark.skipif(not DATA, reason="SPFC_DATA is not set (folder with shrec16_partial_train/)")
def test_shrec16_multipart_dog() -> None:
    from spfc_core.datasets import shrec16_multipart

    prob = next(
        shrec16_multipart(
            Path(DATA) / "shrec16_partial_train", "cuts", classes=["dog"], per_class=1, m=3, seed=0
        )
    )
    state = solve(prob.full, prob.parts, _cheap_config())
    iou = _mean_iou(prob, state)
    assert iou > 0.7, iou  # measured: 0.894 (12 s, loaded machine)


def test_reloc_z_sets_the_z_step_start(generated) -> None:
    cfg = dataclasses.replace(_cheap_config(), reloc_z=0.3)
    state = solve(generated.full, generated.parts, cfg)
    start = state.z_starts[0].astype(np.float64)
    label = float(eta_of(np.array([0.3]))[0])
    np.testing.assert_allclose(start.max(axis=0), label, rtol=1e-6)
    np.testing.assert_allclose(start.min(axis=0), (1 - label) / 3, rtol=1e-5)
    np.testing.assert_allclose(start.sum(axis=0), 1.0, rtol=1e-5)  # partition of unity
    # the initial proposal keeps init_z
    assert np.allclose(np.abs(state.Z_init), cfg.init_z)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("k", 0, "SolverConfig.k: must be an integer >= 1"),
        ("max_outer", 1.5, "SolverConfig.max_outer: must be an integer >= 0"),
        ("gamma1", -1.0, "SolverConfig.gamma1: must be a finite number >= 0"),
        ("reloc_z", float("nan"), "SolverConfig.reloc_z: must be a finite number >= 0"),
        ("init_z", 0.0, "SolverConfig.init_z: must be a finite number > 0"),
        ("reloc_blend", 2.0, "SolverConfig.reloc_blend: must be a number in [0, 1]"),
        ("init", "random", "SolverConfig.init: must be 'proposal', 'transport' or 'ones'"),
        ("proposal_select", "yes", "SolverConfig.proposal_select: must be true or false"),
        ("proposal_select_knn", [], "SolverConfig.proposal_select_knn: must be a non-empty list"),
        ("proposal_select_knn", [3, 0], "SolverConfig.proposal_select_knn: must be a non-empty"),
        ("proposal_select_heat_t", [0.1, -1], "SolverConfig.proposal_select_heat_t: must be a"),
        ("proposal_select_k", 0, "SolverConfig.proposal_select_k: must be an integer >= 1"),
    ],
)
def test_solver_config_rejects_bad_values(field, value, message) -> None:
    with pytest.raises(InputError, match=re.escape(message)):
        SolverConfig(**{field: value})


def test_solver_config_reads_the_proposal_grid_from_a_table() -> None:
    cfg = MatchConfig.from_dict(
        {"solver": {"proposal_select_knn": [1, 2], "proposal_select_heat_t": [0.02]}}
    ).solver
    assert cfg.proposal_select_knn == (1, 2) and cfg.proposal_select_heat_t == (0.02,)
    plain = MatchConfig().to_dict()  # what report.json and `spfc config` write
    assert plain["solver"]["proposal_select_knn"] == [1, 3, 5]
    assert MatchConfig.from_dict(plain) == MatchConfig()


def test_solver_config_accepts_numpy_scalars() -> None:
    cfg = SolverConfig(k=np.int64(40), gamma1=np.float32(0.5))
    assert cfg.k == 40 and cfg.gamma1 == 0.5
