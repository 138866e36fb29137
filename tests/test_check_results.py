"""benchmarks/check_results_identical.py: the comparison that proves refactors change nothing."""

from __future__ import annotations

import copy
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "check_results_identical.py"


@pytest.fixture(scope="module")
def check():
    spec = importlib.util.spec_from_file_location("check_results_identical", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


ROWS = {
    "demo": [
        {
            "name": "part_1",
            "mean_geodesic_error": 0.1,
            "iou": float("nan"),
            "p2p_sha256": "a",
            "p2p_solver_sha256": "b",
        }
    ],
    "cuts_cat_shape_1": [
        {
            "name": "cat_1",
            "mean_geodesic_error": 0.02,
            "symmetric_mean_geodesic_error": 0.01,
            "iou": 0.9,
            "p2p_sha256": "c",
            "p2p_solver_sha256": "d",
        }
    ],
}


def test_identical_results_pass(check, capsys) -> None:
    assert check.compare(copy.deepcopy(ROWS), ROWS, 1e-9)
    assert "max abs difference: 0" in capsys.readouterr().out


def test_a_number_beyond_the_tolerance_fails_and_is_named(check, capsys) -> None:
    new = copy.deepcopy(ROWS)
    new["cuts_cat_shape_1"][0]["iou"] += 2e-9
    assert not check.compare(new, ROWS, 1e-9)
    assert "cuts_cat_shape_1/cat_1/iou" in capsys.readouterr().out
    assert check.compare(new, ROWS, 1e-8)


def test_a_different_map_or_a_missing_problem_fails(check, capsys) -> None:
    new = copy.deepcopy(ROWS)
    new["demo"][0]["p2p_sha256"] = "x"
    assert not check.compare(new, ROWS, 1e-9)
    assert "demo/part_1: p2p_sha256 differs" in capsys.readouterr().out
    partial = {"demo": copy.deepcopy(ROWS["demo"])}
    assert not check.compare(partial, ROWS, 1e-9)
    assert check.compare(partial, ROWS, 1e-9, common=True)


def test_map_hash_ignores_the_dtype_but_not_the_values(check) -> None:
    a = np.arange(10)
    assert check.map_hash(a.astype(np.int32)) == check.map_hash(a.astype(np.int64))
    assert check.map_hash(a[::-1]) != check.map_hash(a)


def test_no_run_compares_two_files(check, tmp_path) -> None:
    old, new = tmp_path / "old.json", tmp_path / "new.json"
    old.write_text(json.dumps(ROWS))
    new.write_text(json.dumps({"demo": ROWS["demo"]}))
    assert check.main(["--out", str(new), "--compare", str(old), "--no-run"]) == 0
    changed = copy.deepcopy(ROWS)
    changed["demo"][0]["mean_geodesic_error"] = 0.2
    new.write_text(json.dumps(changed))
    assert check.main(["--out", str(new), "--compare", str(old), "--no-run"]) == 1
