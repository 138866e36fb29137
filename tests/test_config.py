"""Every config field is checked on construction and on load, naming the key and the rule."""

from __future__ import annotations

import dataclasses
import json
import re
import time

import numpy as np
import pytest

from spfc_core import cli
from spfc_core.config import (
    REFINE_METHODS,
    SHOT_VARIANTS,
    DescriptorConfig,
    MatchConfig,
    RefineConfig,
    SolverConfig,
)
from spfc_core.errors import ConfigError, InputError
from spfc_core.hamiltonian import HamiltonianConfig
from spfc_core.madmm import DataTermConfig
from spfc_core.rpmr import RPMRConfig
from spfc_core.segmentation import SegmentationConfig
from spfc_core.validation import CheckedConfig
from spfc_core.zoomout import ZoomOutConfig

INT_GE1 = "an integer >= 1"
INT_GE0 = "an integer >= 0"
POS = "a finite number > 0"
NONNEG = "a finite number >= 0"
FLAG = "true or false"

#: (dotted key, bad value, what the message says is allowed). Every field of every config
#: appears at least once (test_every_field_is_in_the_table).
BAD = [
    ("blas_threads", "x", "an integer >= 1 or None"),
    ("blas_threads", 0, "an integer >= 1 or None"),
    ("working_vertices", 500, "0 (match at input resolution) or an integer >= 1000"),
    ("working_vertices", "big", "0 (match at input resolution) or an integer >= 1000"),
    ("solver.k", 0, INT_GE1),
    ("solver.k", 40.0, INT_GE1),
    ("solver.gamma1", -1.0, NONNEG),
    ("solver.gamma1", "1", NONNEG),
    ("solver.joint", 1, FLAG),
    ("solver.max_outer", 1.5, INT_GE0),
    ("solver.z_maxiter", 0, INT_GE1),
    ("solver.tol", float("nan"), NONNEG),
    ("solver.init", "random", "'proposal', 'transport' or 'ones'"),
    ("solver.seed", -1, INT_GE0),
    ("solver.proposal_knn", 0, INT_GE1),
    ("solver.proposal_heat_t", 0.0, POS),
    ("solver.proposal_select", "yes", FLAG),
    ("solver.proposal_select_knn", [], "a non-empty list of integers >= 1"),
    ("solver.proposal_select_knn", [3, 0], "a non-empty list of integers >= 1"),
    ("solver.proposal_select_heat_t", [0.1, -1], "a non-empty list of finite numbers > 0"),
    ("solver.proposal_select_k", 0, INT_GE1),
    ("solver.proposal_select_min_parts", 0, INT_GE1),
    ("solver.proposal_geodesic", 1, FLAG),
    ("solver.proposal_geodesic_min_parts", 0, INT_GE1),
    ("solver.proposal_geodesic_anchors", 2, "an integer >= 3"),
    ("solver.proposal_geodesic_candidates", 0, INT_GE1),
    ("solver.proposal_geodesic_tolerance", 0.0, POS),
    ("solver.proposal_geodesic_min_score", 1.5, "a number in [0, 1]"),
    ("solver.proposal_geodesic_fallback", "no", FLAG),
    ("solver.proposal_geodesic_spectral_margin", -1.0, POS),
    ("solver.proposal_geodesic_ensemble", [16, 2], "a list of integers >= 3"),
    ("solver.proposal_geodesic_agree", 1.5, "a number in [-1, 1]"),
    ("solver.proposal_radius", "thin", "'fixed', 'area' or 'boundary'"),
    ("solver.proposal_radius_ref", 0.0, POS),
    ("solver.proposal_radius_floor", 0.0, "a number in (0, 1]"),
    ("solver.proposal_adjacency", -1.0, "a finite number >= 0"),
    ("solver.proposal_adjacency_min_score", 1.5, "a number in [0, 1]"),
    ("solver.reloc_blend_placed", 2.0, "a number in [0, 1]"),
    ("solver.init_z", 0.0, POS),
    ("solver.q_maxiter_warm", -1, INT_GE0),
    ("solver.final_q_step", "no", FLAG),
    ("solver.relocalise", 0, FLAG),
    ("solver.reloc_heat_t", -0.01, POS),
    ("solver.reloc_rings", -3, INT_GE0),
    ("solver.reloc_blend", 2.0, "a number in [0, 1]"),
    ("solver.reloc_zoomout", None, FLAG),
    ("solver.reloc_zoomout_step", 0, INT_GE1),
    ("solver.reloc_z", float("inf"), NONNEG),
    ("solver.hint_weight", -1.0, NONNEG),
    ("solver.descriptors.kind", "bogus", "'shot' or 'wks'"),
    ("solver.descriptors.shot_radius", 0.0, POS),
    ("solver.descriptors.shot_bins", 0, INT_GE1),
    ("solver.descriptors.shot_variant", "fast", "'official' or 'pfm'"),
    ("solver.descriptors.shot_sign", "both", "'auto', 'signed' or 'unsigned'"),
    ("solver.descriptors.wks_energies", 1, "an integer >= 2"),
    ("solver.data.alpha", -0.1, NONNEG),
    ("solver.data.rho0", 0.0, POS),
    ("solver.data.max_outer", 0, INT_GE1),
    ("solver.data.inner_iters", 0, INT_GE1),
    ("solver.data.tol", 0.0, POS),
    ("solver.data.adapt_rho", "true", FLAG),
    ("solver.data.balance_factor", 0.5, "a finite number >= 1"),
    ("solver.data.min_outer", -1, INT_GE0),
    ("solver.data.energy_tol", -1e-3, NONNEG),
    ("solver.data.patience", 2.5, INT_GE0),
    ("solver.hamiltonian.k_h", 0, INT_GE1),
    ("solver.hamiltonian.tau_factor", 0.0, POS),
    ("solver.hamiltonian.tau_reference", "mean", "'part' or 'full'"),
    ("solver.hamiltonian.basis_size", 0, INT_GE1),
    ("solver.hamiltonian.basis_size", 10, "must be >= k_h = 20 in reduced mode"),
    ("solver.hamiltonian.mode", "fast", "'reduced' or 'exact'"),
    ("solver.hamiltonian.exact_tol", 0.0, POS),
    ("solver.hamiltonian.resolve_band", -0.4, NONNEG),
    ("solver.hamiltonian.min_k_h", -1, INT_GE0),
    ("solver.hamiltonian.sharpness", float("nan"), POS),
    ("solver.hamiltonian.calibrate", 1, FLAG),
    ("solver.segmentation.ms_weight", -1.0, NONNEG),
    ("solver.segmentation.partition_weight", "1e3", NONNEG),
    ("solver.segmentation.area_weight", -1.0, NONNEG),
    ("solver.segmentation.ms_sigma", 0.0, POS),
    ("solver.segmentation.ms_delta", -1e-6, NONNEG),
    ("refine.method", "bogus", "'regzoomout', 'zoomout', 'icp' or 'none'"),
    ("refine.non_colliding", "yes", FLAG),
    ("refine.grow_rings", -3, INT_GE0),
    ("refine.icp_iters", 0, INT_GE1),
    ("refine.orientation", "yes", FLAG),
    ("refine.placement_start", "yes", FLAG),
    ("refine.zoomout.k0", 0, INT_GE1),
    ("refine.zoomout.k_end", 0, "an integer >= 1 or None"),
    ("refine.zoomout.step", 0, INT_GE1),
    ("refine.zoomout.method", "rpmr", "'regularized' or 'knn'"),
    ("refine.zoomout.rpmr_every", 0, INT_GE1),
    ("refine.zoomout.rpmr_k", 0, INT_GE1),
    ("refine.zoomout.rpmr.w", 1.0, "a number in [0, 1)"),
    ("refine.zoomout.rpmr.rho", -1.0, NONNEG),
    ("refine.zoomout.rpmr.max_iter", -1, INT_GE0),
    ("refine.zoomout.rpmr.tol", -1.0, NONNEG),
    ("refine.zoomout.rpmr.knn", 0, INT_GE1),
    ("refine.zoomout.rpmr.knn_every", 0, INT_GE1),
    ("refine.zoomout.rpmr.n_samples", 0, "an integer >= 1 or None"),
    ("refine.zoomout.rpmr.seed", -2, INT_GE0),
    ("refine.zoomout.rpmr.backend", "kdtree", "'auto', 'faiss', 'blas' or 'blas32'"),
    ("refine.zoomout.auto_w", "on", FLAG),
    ("refine.zoomout.k_full_max", 0, "an integer >= 1 or None"),
    ("refine.zoomout.n_samples_part", -5, "an integer >= 1 or None"),
    ("refine.zoomout.n_samples_full", 1.5, "an integer >= 1 or None"),
    ("refine.zoomout.full_every", -1, INT_GE0),
    ("refine.zoomout.backend", "kdtree", "'auto', 'faiss', 'blas' or 'blas32'"),
    ("refine.zoomout.seed", 0.5, INT_GE0),
    ("refine.zoomout.n_final_full", 0, INT_GE1),
    ("refine.zoomout.n_extra_final", -1, INT_GE0),
    ("refine.zoomout.sampling", "fps", "'area' or 'random'"),
    ("refine.zoomout.rpmr_steps", "last", "an integer or None"),
]

#: Where each nested table's class sits.
CLASSES = {
    "": MatchConfig,
    "solver.": SolverConfig,
    "solver.descriptors.": DescriptorConfig,
    "solver.data.": DataTermConfig,
    "solver.hamiltonian.": HamiltonianConfig,
    "solver.segmentation.": SegmentationConfig,
    "refine.": RefineConfig,
    "refine.zoomout.": ZoomOutConfig,
    "refine.zoomout.rpmr.": RPMRConfig,
}


def _table(key: str, value: object) -> dict:
    head, _, rest = key.partition(".")
    return {head: _table(rest, value) if rest else value}


def _owner(key: str) -> tuple[type, str]:
    prefix, _, name = key.rpartition(".")
    return CLASSES[prefix + "." if prefix else ""], name


def _leaf_keys(cls: type, prefix: str = "") -> list[str]:
    keys = []
    for f in dataclasses.fields(cls):
        sub = cls.RULES[f.name].config
        keys += _leaf_keys(sub, f"{prefix}{f.name}.") if sub else [prefix + f.name]
    return keys


def test_every_field_is_in_the_table() -> None:
    assert sorted(set(_leaf_keys(MatchConfig))) == sorted({k for k, _, _ in BAD})


def test_every_config_class_has_a_rule_per_field() -> None:
    for cls in CLASSES.values():
        assert issubclass(cls, CheckedConfig)
        assert set(cls.RULES) == {f.name for f in dataclasses.fields(cls)}, cls.__name__


def test_refine_methods_and_shot_variants_match_their_modules() -> None:
    from spfc_core import descriptors, refine

    assert set(REFINE_METHODS) == set(refine.STRATEGIES)
    assert SHOT_VARIANTS == descriptors._VARIANTS


@pytest.mark.parametrize(("key", "value", "allowed"), BAD, ids=[f"{k}={v!r}" for k, v, _ in BAD])
def test_bad_value_is_refused_on_load(key, value, allowed) -> None:
    with pytest.raises(ConfigError) as info:
        MatchConfig.from_dict(_table(key, value), source="bad.toml")
    message = str(info.value)
    assert message.startswith(f"bad.toml: {key}: must be "), message
    assert allowed in message and f"got {value!r}" in message
    assert info.value.key == key


@pytest.mark.parametrize(("key", "value", "allowed"), BAD, ids=[f"{k}={v!r}" for k, v, _ in BAD])
def test_bad_value_is_refused_on_construction(key, value, allowed) -> None:
    cls, name = _owner(key)
    with pytest.raises(ConfigError, match=re.escape(f"{cls.__name__}.{name}: must be ")) as info:
        cls(**{name: value})
    assert allowed in str(info.value)


@pytest.mark.parametrize(("key", "value", "allowed"), BAD, ids=[f"{k}={v!r}" for k, v, _ in BAD])
def test_bad_value_assigned_later_is_refused_by_check(key, value, allowed) -> None:
    cfg = MatchConfig()
    *path, name = key.split(".")
    owner = cfg
    for p in path:
        owner = getattr(owner, p)
    object.__setattr__(owner, name, value)  # frozen configs too
    with pytest.raises(ConfigError, match=re.escape(f"MatchConfig.{key}: must be ")) as info:
        cfg.check()
    assert allowed in str(info.value)


def test_defaults_and_their_round_trip_pass() -> None:
    cfg = MatchConfig()
    cfg.check()
    assert MatchConfig.from_dict(json.loads(cfg.to_json())) == cfg


@pytest.mark.parametrize(
    ("key", "value", "stored"),
    [
        ("solver.k", np.int64(40), 40),
        ("solver.gamma1", np.float32(0.5), 0.5),
        ("solver.gamma1", 1, 1.0),
        ("solver.proposal_select", np.bool_(False), False),
        ("solver.proposal_select_knn", [1, 2], (1, 2)),
        ("refine.zoomout.k_end", None, None),
        ("blas_threads", None, None),
        ("working_vertices", 0, 0),
        ("working_vertices", np.int64(20000), 20000),
        ("refine.zoomout.rpmr_steps", 3, 3),
    ],
)
def test_good_values_are_normalised(key, value, stored) -> None:
    cfg = MatchConfig.from_dict(_table(key, value))
    *path, name = key.split(".")
    owner = cfg
    for p in path:
        owner = getattr(owner, p)
    got = getattr(owner, name)
    assert got == stored and type(got) is type(stored)


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"solverr": {}}, "unknown config key 'solverr'; expected one of blas_threads, refine"),
        ({"refine": {"zoomout": {"stepp": 2}}}, "unknown config key 'refine.zoomout.stepp'"),
        ({"refine": 3}, "refine: must be a table, got int"),
        ({"solver": {"hamiltonian": [1]}}, "solver.hamiltonian: must be a table, got list"),
    ],
)
def test_unknown_keys_and_non_tables(data, message) -> None:
    with pytest.raises(InputError, match=re.escape(f"bad.json: {message}")):
        MatchConfig.from_dict(data, source="bad.json")


def test_nested_config_of_the_wrong_class_is_refused() -> None:
    with pytest.raises(ConfigError, match=r"RefineConfig\.zoomout: must be a ZoomOutConfig"):
        RefineConfig(zoomout={"k0": 3})


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_files_name_the_file_and_the_key(tmp_path, suffix) -> None:
    path = tmp_path / f"bad{suffix}"
    if suffix == ".toml":
        path.write_text("[refine.zoomout]\nstep = 0\n")
    else:
        path.write_text(json.dumps({"refine": {"zoomout": {"step": 0}}}))
    with pytest.raises(ConfigError) as info:
        MatchConfig.from_file(path)
    assert str(info.value) == f"{path}: refine.zoomout.step: must be an integer >= 1, got 0"


BAD_TOML = {
    "method": '[refine]\nmethod = "bogus"\n',
    "step": "[refine.zoomout]\nstep = 0\n",
    "rings": "[refine]\ngrow_rings = -3\n",
    "kind": '[solver.descriptors]\nkind = "bogus"\n',
    "threads": 'blas_threads = "x"\n',
}


@pytest.mark.parametrize("command", ["demo", "match"])
@pytest.mark.parametrize("case", sorted(BAD_TOML))
def test_cli_refuses_a_bad_config_before_reading_any_mesh(
    tmp_path, capsys, monkeypatch, command, case
) -> None:
    import spfc_core.demo
    import spfc_core.mesh

    def no_mesh(*args, **kwargs):
        raise AssertionError("a mesh was read")

    monkeypatch.setattr(spfc_core.demo, "load_demo", no_mesh)
    monkeypatch.setattr(spfc_core.mesh, "load_mesh", no_mesh)
    cfg = tmp_path / "bad.toml"
    cfg.write_text(BAD_TOML[case])
    argv = [command, "--config", str(cfg), "-q"]
    if command == "match":
        argv[1:1] = [str(tmp_path / "full.off"), str(tmp_path / "part.off")]
        argv += ["-o", str(tmp_path / "out")]
    t0 = time.perf_counter()
    assert cli.main(argv) == 2
    assert time.perf_counter() - t0 < 5
    err = capsys.readouterr().err
    assert f"{cfg}: " in err and "must be" in err and "Traceback" not in err


def test_match_checks_assigned_fields_before_any_work(monkeypatch) -> None:
    from spfc_core import pipeline, solver

    def no_solve(*args, **kwargs):
        raise AssertionError("the solver ran")

    monkeypatch.setattr(solver, "solve", no_solve)
    cfg = MatchConfig()
    cfg.refine.method = "bogus"
    with pytest.raises(ConfigError, match=r"MatchConfig\.refine\.method: must be 'regzoomout'"):
        pipeline.match(None, [], cfg)  # type: ignore[arg-type]
