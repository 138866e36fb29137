"""The ``spfc`` command line: match, demo, make-multipart, exit codes and Ctrl-C."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from spfc_core import cli, evaluate, load_mesh
from spfc_core import export as ex
from spfc_core.datasets import load_ground_truth, read_map
from spfc_core.demo import demo_paths
from spfc_core.evaluate import GeodesicEvaluator, gt_region, indicator_iou, summarize_errors
from spfc_core.export import read_result, read_segmentation_ply

from .meshgen import write_off
from .test_bench import capsule, fast_config_file, write_capsule_problem

OUT_FILES = {"report.json", "result.npz", "segmentation.ply"}


class _SharedEvaluators:
    """Stand-in for GeodesicEvaluator that reuses one evaluator per geometry (row cache).

    The demo's evaluation dominates the test time; sharing the distance rows between the
    command and the test's recomputation keeps the values identical and the test fast.
    """

    def __init__(self):
        self.cache: dict[bytes, GeodesicEvaluator] = {}

    def __call__(self, full, *args, **kwargs):
        key = full.vertices.tobytes() + full.faces.tobytes()
        if key not in self.cache:
            self.cache[key] = GeodesicEvaluator(full, *args, **kwargs)
        return self.cache[key]


@pytest.fixture(scope="module")
def shared_evaluators():
    shared = _SharedEvaluators()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(evaluate, "GeodesicEvaluator", shared)
        yield shared


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory, shared_evaluators):
    """``spfc match`` on the bundled demo (fast config, no refinement), with ground truth."""
    tmp = tmp_path_factory.mktemp("demo_match")
    full, parts, gts = demo_paths()
    out = tmp / "out"
    argv = [
        "match",
        str(full),
        *map(str, parts),
        "--gt",
        *map(str, gts),
        "-o",
        str(out),
        "--config",
        str(fast_config_file(tmp)),
        "--seed",
        "1",
        "--quiet",
    ]
    rc = cli.main(argv)
    return rc, out, full, parts, gts


def test_match_demo_writes_every_file_and_they_parse(demo_run):
    rc, out, full_path, part_paths, _ = demo_run
    assert rc == 0
    stems = [p.stem for p in part_paths]
    assert {p.name for p in out.iterdir()} == OUT_FILES | {f"{s}.map" for s in stems}
    full = load_mesh(full_path)
    parts = [load_mesh(p) for p in part_paths]
    res = read_result(out / "result.npz")
    assert res["part_names"] == stems
    assert res["eta"].shape == (len(parts) + 1, full.n_vertices)
    for part, p2p, pv in zip(parts, res["p2p"], res["part_vertex_ids"], strict=True):
        assert p2p.shape == (part.n_vertices,) and p2p.max() < full.n_vertices
        np.testing.assert_array_equal(pv, part.vertex_ids)
    for s, p2p in zip(stems, res["p2p"], strict=True):
        np.testing.assert_array_equal(read_map(out / f"{s}.map"), full.to_file_index(p2p))
    v, f, labels, colors = read_segmentation_ply(out / "segmentation.ply")
    assert v.shape == (full.n_vertices, 3) and f.shape == (full.n_faces, 3)
    np.testing.assert_array_equal(labels, res["labels"])
    assert labels.min() >= 0 and labels.max() <= len(parts) and colors.dtype == np.uint8
    report = json.loads((out / "report.json").read_text())
    assert report["parameters"]["solver"]["seed"] == 1
    assert report["parameters"]["refine"]["method"] == "none"
    assert {"numpy", "scipy", "spfc", "python", "platform"} <= set(report["versions"])
    assert {"load", "match", "evaluate", "solver", "total"} <= set(report["timings"])
    assert report["command"].startswith("spfc match ")
    for row in report["parts"]:
        assert 0.0 <= row["confidence"] <= 1.0
        assert isinstance(row["flagged"], bool)
        assert all(0.0 <= v <= 1.0 for v in row["confidence_signals"].values())


def test_match_demo_report_agrees_with_map_files(demo_run, shared_evaluators):
    _, out, full_path, part_paths, gt_paths = demo_run
    full = load_mesh(full_path)
    ev = shared_evaluators(full)
    report = json.loads((out / "report.json").read_text())
    eta = read_result(out / "result.npz")["eta"]
    rows = report["evaluation"]["parts"]
    assert len(rows) == len(part_paths)
    for i, (pp, gp, row) in enumerate(zip(part_paths, gt_paths, rows, strict=True), start=1):
        part = load_mesh(pp)
        pred = load_ground_truth(out / f"{pp.stem}.map", full, part).vertex_map
        gt = load_ground_truth(gp, full, part).vertex_map
        s = summarize_errors(ev.errors(pred, gt))
        assert row["mean_geodesic_error"] == pytest.approx(s["mean_geodesic_error"], abs=1e-9)
        assert row["frac_below_0.05"] == pytest.approx(s["frac_below_0.05"])
        assert row["frac_below_0.075"] == pytest.approx(s["frac_below_0.075"])
        iou = indicator_iou(full, eta[i], gt_region(full, gt))
        assert row["iou"] == pytest.approx(iou, abs=1e-9)


def test_demo_command_prints_summary(shared_evaluators, tmp_path, capsys):
    assert cli.main(["demo", "--config", str(fast_config_file(tmp_path)), "-q"]) == 0
    text = capsys.readouterr().out
    assert "demo: full 7302 vertices, 3 parts" in text
    for name in ("part_1", "part_2", "part_3"):
        assert f"{name}: mean geodesic error" in text
    assert "IoU" in text and "match" in text
    for name in ("part_1", "part_2", "part_3"):
        assert f"{name}: confidence " in text


@pytest.fixture
def small_problem(tmp_path):
    full, parts, gts = write_capsule_problem(tmp_path / "data", 0.5, 0)
    return full, parts, gts, fast_config_file(tmp_path)


def test_match_small_problem_quiet_and_progress(small_problem, tmp_path, capsys):
    full, parts, gts, cfg = small_problem
    out = tmp_path / "out"
    assert (
        cli.main(
            [
                "match",
                str(full),
                *map(str, parts),
                "-o",
                str(out),
                "--config",
                str(cfg),
                "--refine",
                "none",
                "--quiet",
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out == ""
    assert {p.name for p in out.iterdir()} == OUT_FILES | {"p_part1.map", "p_part2.map"}
    assert "evaluation" not in json.loads((out / "report.json").read_text())
    assert (
        cli.main(
            [
                "match",
                str(full),
                *map(str, parts),
                "-o",
                str(out),
                "--config",
                str(cfg),
                "--refine",
                "none",
                "--gt",
                *map(str, gts),
            ]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert "steps |" in captured.err  # tqdm progress on stderr (drawn at once, then updated)
    assert "p_part1: mean geodesic error" in captured.out


def test_garbage_mesh_exit_2_without_traceback(tmp_path):
    bad = tmp_path / "garbage.off"
    bad.write_bytes(bytes(range(256)) * 4)
    good = tmp_path / "good.off"
    sph = capsule()
    write_off(good, sph.vertices, sph.faces)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "spfc_core.cli", "match", str(good), str(bad), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert f"{bad}: not a text OFF file" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    "case", ["missing", "gt_count", "bad_gt", "config", "config_value", "larger_part"]
)
def test_bad_input_exit_2(small_problem, tmp_path, capsys, case):
    full, parts, gts, cfg = small_problem
    argv = ["match", str(full), *map(str, parts), "-o", str(tmp_path / "out"), "-q"]
    expect = {
        "missing": "nope.off: file does not exist",
        "gt_count": "--gt: got 1 ground-truth files for 2 parts",
        "bad_gt": "bad.map: line 2 is not numeric",
        "config": "cfg.toml: unknown config key 'solverr'",
        "config_value": "cfg.toml: invalid solver: SolverConfig.gamma1: must be a finite number",
        "larger_part": "larger part",
    }[case]
    if case == "missing":
        argv[2] = str(tmp_path / "nope.off")
    elif case == "gt_count":
        argv += ["--gt", str(gts[0])]
    elif case == "bad_gt":
        (tmp_path / "bad.map").write_text("1\nx\n")
        argv += ["--gt", str(tmp_path / "bad.map"), str(gts[1])]
    elif case == "config":
        (tmp_path / "cfg.toml").write_text("[solverr]\nk = 3\n")
        argv += ["--config", str(tmp_path / "cfg.toml")]
    elif case == "config_value":
        (tmp_path / "cfg.toml").write_text("[solver]\ngamma1 = -1.0\n")
        argv += ["--config", str(tmp_path / "cfg.toml")]
    elif case == "larger_part":
        big = capsule()
        write_off(tmp_path / "big.off", big.vertices * 3, big.faces)
        argv[2] = str(tmp_path / "big.off")
        expect = "big.off: part 'big' has a larger area"
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert expect in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_ctrl_c_exit_130_and_no_output(small_problem, tmp_path, monkeypatch):
    full, parts, gts, cfg = small_problem
    calls = {"n": 0}

    def interrupt(self, snap):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt

    monkeypatch.setattr(cli._Progress, "__call__", interrupt)
    out = tmp_path / "run" / "out"
    out.parent.mkdir()
    assert (
        cli.main(
            [
                "match",
                str(full),
                *map(str, parts),
                "-o",
                str(out),
                "--config",
                str(cfg),
                "--gt",
                *map(str, gts),
            ]
        )
        == 130
    )
    assert calls["n"] == 3
    assert list(out.parent.iterdir()) == [], "Ctrl-C left files behind"


def test_ctrl_c_during_export_keeps_previous_output(small_problem, tmp_path, monkeypatch):
    full, parts, gts, cfg = small_problem
    out = tmp_path / "run" / "out"
    argv = [
        "match",
        str(full),
        *map(str, parts),
        "-o",
        str(out),
        "--config",
        str(cfg),
        "--refine",
        "none",
        "-q",
    ]
    assert cli.main(argv) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(ex, "write_segmentation_ply", interrupted)
    assert cli.main([*argv, "--seed", "5"]) == 130
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert [p.name for p in out.parent.iterdir()] == ["out"]


def test_make_multipart_writes_pieces_and_maps(tmp_path, capsys):
    full, src = capsule(), capsule(0.5)
    write_off(tmp_path / "full.off", full.vertices, full.faces)
    write_off(tmp_path / "shape.off", src.vertices, src.faces)
    (tmp_path / "shape.map").write_text("\n".join(map(str, range(src.n_vertices))) + "\n")
    out = tmp_path / "pieces"
    assert (
        cli.main(
            [
                "make-multipart",
                str(tmp_path / "shape.off"),
                "--gt",
                str(tmp_path / "shape.map"),
                "--full",
                str(tmp_path / "full.off"),
                "--parts",
                "3",
                "--seed",
                "0",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    assert sorted(p.name for p in out.iterdir()) == [
        "part_1.map",
        "part_1.off",
        "part_2.map",
        "part_2.off",
        "part_3.map",
        "part_3.off",
    ]
    fullm = load_mesh(tmp_path / "full.off")
    total = 0
    for i in (1, 2, 3):
        part = load_mesh(out / f"part_{i}.off")
        gt = load_ground_truth(out / f"part_{i}.map", fullm, part)
        # identity ground truth on the source: a piece vertex is source vertex gt[v]
        np.testing.assert_allclose(part.vertices, src.vertices[gt.vertex_map], atol=1e-6)
        assert gt.coverage == 1.0
        total += part.n_vertices
    assert total >= src.n_vertices
    assert "part_1.off" in capsys.readouterr().out


def test_progress_bar_counts_milestones(capsys):
    from spfc_core.cli import _Progress
    from spfc_core.progress import Snapshot

    bar = _Progress(quiet=False, n_solver=3, n_parts=2)
    seen = []
    for snap in [
        Snapshot("setup", message="eigen-decompositions"),
        Snapshot("q-step", inner=4),
        Snapshot("solver", outer=0),
        Snapshot("z-step", outer=1, inner=3),
        Snapshot("z-step", outer=1, inner=4),
        Snapshot("solver", outer=1),
        # the solver stopped early (tolerance): refinement starts
        Snapshot("zoomout", outer=0, inner=1, k_full=20),
        Snapshot("zoomout", outer=5, inner=1, k_full=40),
        Snapshot("zoomout", outer=0, inner=2, k_full=20),
        Snapshot("done", outer=2),
    ]:
        bar(snap)
        seen.append(bar.bar.n)
    assert seen == [0, 0, 1, 1, 1, 2, 3, 3, 4, 5]
    assert bar.bar.total == 5
    bar.close()
    quiet = _Progress(quiet=True, n_solver=3, n_parts=2)
    quiet(Snapshot("solver"))  # no bar, no error
    assert quiet.bar is None
