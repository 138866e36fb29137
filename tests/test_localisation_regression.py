"""Regression test of the multi-part localisation (issue 13): a generated problem and four
SHREC'16 test-split problems (cuts, m = 3, seed 0, the default configuration).

The IoU of {η_i > 0.5} is the solver's; the refinement does not change the regions, so the
data problems run with ``refine.method = "none"``. Each floor is about 0.05 below the value
measured on the default configuration (BENCHMARKS.md, "Localisation"); a broken
localisation falls below them (shuffled full-shape descriptors on the generated problem,
tested here; the previous default's descriptor votes without placements measured 0.58–0.70
on three of the data problems). The data tests are marked ``data`` and
skip without ``$SPFC_DATA``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from spfc_core.bench_problems import BenchSpec, list_problems
from spfc_core.config import MatchConfig, SolverConfig
from spfc_core.datasets import default_data_root
from spfc_core.iou import gt_region, indicator_iou
from spfc_core.pipeline import match
from spfc_core.solver import solve

from .test_solver import _cheap_config, _generated_problem
from .test_solver import shuffled_descriptors as shuffled_descriptors  # fixture

#: About 0.05 below the worst part's measured IoU on the generated problem.
GENERATED_FLOOR = 0.87


def _generated_ious() -> list[float]:
    prob = _generated_problem()
    state = solve(prob.full, prob.parts, _cheap_config())
    regs = prob.part_regions()
    return [indicator_iou(prob.full, state.etas[i + 1], regs[i]) for i in range(3)]


def test_generated_problem_is_localised_by_the_default_proposals() -> None:
    assert SolverConfig().proposal_geodesic  # the default path is the one measured
    ious = _generated_ious()
    # measured: 0.946, 0.938, 0.926
    assert min(ious) > GENERATED_FLOOR, ious


def test_a_broken_localisation_fails_the_generated_floor(shuffled_descriptors) -> None:
    ious = _generated_ious()
    # measured: 0.187, 0.399, 0.560 with shuffled full-shape descriptors
    assert min(ious) < GENERATED_FLOOR, ious


#: (problem, floor of the mean IoU over its 3 parts); measured values in the comments.
DATA_FLOORS = [
    ("cuts_cat_shape_6_m3_s0", 0.745),  # measured 0.795; previous default 0.576 (commit 09de60f)
    ("cuts_cat_shape_10_m3_s0", 0.78),  # measured 0.829; previous default 0.589
    ("cuts_centaur_shape_6_m3_s0", 0.805),  # measured 0.855; previous default 0.698
    ("cuts_david_shape_6_m3_s0", 0.87),  # measured 0.923
]


@pytest.fixture(scope="module")
def test_problems():
    from spfc_core.bench import load_problem

    root = default_data_root()
    if root is None:
        pytest.skip("SPFC_DATA is not set (folder with shrec16_partial_train/)")
    shrec = root / "shrec16_partial_train"
    if not shrec.is_dir():
        pytest.skip(f"{shrec} does not exist")
    spec = BenchSpec(protocol="shrec16-multipart", root=shrec, parts=3, split="test")
    wanted = {name for name, _ in DATA_FLOORS}
    return {p.name: load_problem(p) for p in list_problems(spec) if p.name in wanted}


@pytest.mark.data
@pytest.mark.parametrize(("name", "floor"), DATA_FLOORS)
def test_test_split_problem_is_localised(test_problems, name: str, floor: float) -> None:
    lp = test_problems[name]
    cfg = MatchConfig()
    cfg = dataclasses.replace(cfg, refine=dataclasses.replace(cfg.refine, method="none"))
    result = match(lp.full, lp.parts, cfg)
    ious = [
        indicator_iou(lp.full, part.eta, gt_region(lp.full, gt.vertex_map, rings=lp.rings))
        for part, gt in zip(result.parts, lp.gts, strict=True)
    ]
    assert np.mean(ious) > floor, ious
