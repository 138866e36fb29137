"""The ``spfc`` command line: match, demo, make-multipart, exit codes and Ctrl-C."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np
import pytest

from spfc_core import InputError, MeshWarning, Shape, cli, evaluate, load_mesh
from spfc_core import export as ex
from spfc_core.config import MatchConfig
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
    # both problem means, labelled: pooled over points and mean over parts
    al, over = report["evaluation"]["all"], report["evaluation"]["mean_over_parts"]
    n_points = sum(r["n_points"] for r in rows)
    assert al["label"] == f"pooled over all {n_points} part points"
    pooled = sum(r["mean_geodesic_error"] * r["n_points"] for r in rows) / n_points
    assert al["mean_geodesic_error"] == pytest.approx(pooled, rel=1e-12)
    assert over["label"] == "mean over parts" and over["n_parts"] == len(rows)
    assert over["mean_geodesic_error"] == pytest.approx(
        np.mean([r["mean_geodesic_error"] for r in rows]), rel=1e-12
    )
    assert over["iou"] == pytest.approx(np.mean([r["iou"] for r in rows]), rel=1e-12)


def test_demo_command_prints_summary(shared_evaluators, tmp_path, capsys):
    assert cli.main(["demo", "--config", str(fast_config_file(tmp_path)), "-q"]) == 0
    text = capsys.readouterr().out
    assert "demo: full 7302 vertices, 3 parts" in text
    for name in ("part_1", "part_2", "part_3"):
        assert f"{name}: mean geodesic error" in text
    assert "IoU" in text and "match" in text
    summary = next(line for line in text.splitlines() if "all parts:" in line)
    assert "(pooled over all " in summary and " part points)" in summary
    assert "(mean over parts)" in summary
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
    rerun = [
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
    assert cli.main(rerun) == 2  # the folder holds the first run
    err = capsys.readouterr().err
    assert f"{out}: holds an earlier spfc run" in err and "--overwrite" in err
    assert cli.main([*rerun, "--overwrite"]) == 0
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
        "config_value": "cfg.toml: solver.gamma1: must be a finite number >= 0, got -1.0",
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
    assert cli.main([*argv, "--seed", "5", "--overwrite"]) == 130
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


def _never_solve(monkeypatch):
    import spfc_core.solver as solver_mod

    def fail(*args, **kwargs):
        raise AssertionError("the solver ran before the input was checked")

    monkeypatch.setattr(solver_mod, "solve", fail)


def test_same_file_as_full_and_part_names_the_file_and_the_boundary(tmp_path, capsys, monkeypatch):
    _never_solve(monkeypatch)
    full = capsule()
    path = tmp_path / "whole.off"
    write_off(path, full.vertices, full.faces)
    out = tmp_path / "out"
    assert cli.main(["match", str(path), str(path), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert f"{path}: part 'whole' is a closed surface without boundary" in err
    assert "same file as the full shape" in err and "a part needs a boundary" in err
    assert "Dirichlet" not in err and "Traceback" not in err
    assert not out.exists()


def test_part_with_a_closed_component_is_refused(tmp_path):
    from spfc_core.pipeline import check_problem

    from .meshgen import grid, icosphere

    full = capsule()
    sheet, ball = grid(6, size=0.3), icosphere(1, radius=0.1)
    verts = np.r_[sheet.vertices, ball.vertices + 2.0]
    faces = np.r_[sheet.faces, ball.faces + sheet.n_vertices]
    with pytest.warns(MeshWarning, match="2 connected components"):
        part = Shape.from_arrays(verts, faces, name="two", source="two.off")
    with pytest.raises(InputError, match="two.off: 1 of the 2 connected components .* closed"):
        check_problem(full, [part])


def test_too_small_part_says_how_to_set_k(tmp_path, capsys, monkeypatch):
    _never_solve(monkeypatch)
    from .meshgen import grid

    full, small = capsule(), grid(6, size=0.3)  # 36 vertices: at most k = 34
    write_off(tmp_path / "full.off", full.vertices, full.faces)
    write_off(tmp_path / "tiny.off", small.vertices, small.faces)
    argv = ["match", str(tmp_path / "full.off"), str(tmp_path / "tiny.off"), "-q"]
    assert cli.main([*argv, "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'tiny.off'}: 'tiny' has 36 vertices, too few for k = 90" in err
    assert "at most k = 34" in err and "spfc match --k 34" in err and "solver.k" in err
    # with --k small enough the size check passes (and the Hamiltonian's k_h is checked next)
    assert cli.main([*argv, "-o", str(tmp_path / "out"), "--k", "30"]) == 2
    err = capsys.readouterr().err
    assert "too few for k =" not in err
    assert "interior vertices, too few for k_h = 20" in err and "solver.hamiltonian.k_h" in err


def test_k_option_sets_solver_k():
    args = cli.build_parser().parse_args(["match", "a.off", "b.off", "-o", "out", "--k", "30"])
    assert cli._config_from_args(args).solver.k == 30
    bad = cli.build_parser().parse_args(["match", "a.off", "b.off", "-o", "out", "--k", "0"])
    with pytest.raises(InputError, match="--k: must be a positive"):
        cli._config_from_args(bad)


def test_working_vertices_option_sets_the_working_resolution():
    def config(*extra: str):
        args = cli.build_parser().parse_args(["match", "a.off", "b.off", "-o", "out", *extra])
        return cli._config_from_args(args)

    assert config().working_vertices == MatchConfig().working_vertices  # the config's default
    assert config("--working-vertices", "0").working_vertices == 0  # input resolution
    assert config("--working-vertices", "25000").working_vertices == 25000
    with pytest.raises(InputError, match="--working-vertices: must be 0 .* at least 1000, got 500"):
        config("--working-vertices", "500")
    help_text = cli.build_parser()._subparsers._group_actions[0].choices["match"].format_help()
    assert "--working-vertices N" in help_text
    assert "0 = match at input resolution" in " ".join(help_text.split())
    assert f"config's, {MatchConfig().working_vertices}" in " ".join(help_text.split())


def test_folder_with_other_files_refused_before_any_work(tmp_path, capsys, monkeypatch):
    _never_solve(monkeypatch)
    full, parts, _ = write_capsule_problem(tmp_path / "data", 0.5, 0)
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    for extra in ([], ["--overwrite"]):
        assert cli.main(["match", str(full), *map(str, parts), "-o", str(out), "-q", *extra]) == 2
        err = capsys.readouterr().err
        assert f"{out}: is not empty and is not an spfc run folder" in err and "thesis.tex" in err
    assert [p.name for p in out.iterdir()] == ["thesis.tex"]


def _all_parsers(parser):
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from _all_parsers(sub)


def test_every_option_of_every_command_has_help_with_its_default():
    parsers = list(_all_parsers(cli.build_parser()))
    assert {p.prog.split()[-1] for p in parsers} >= {
        "info",
        "match",
        "demo",
        "bench",
        "make-multipart",
    }
    for parser in parsers:
        assert issubclass(parser.formatter_class, argparse.ArgumentDefaultsHelpFormatter)
        formatter = parser._get_formatter()
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                continue
            where = f"{parser.prog} {action.option_strings or action.dest}"
            assert action.help and action.help.strip(), f"{where}: no help text"
            text = formatter._expand_help(action)
            if action.option_strings and action.default not in (None, False, argparse.SUPPRESS):
                assert f"(default: {action.default})" in text, f"{where}: default not shown"
    match_help = " ".join(
        cli.build_parser()._subparsers._group_actions[0].choices["match"].format_help().split()
    )
    for needle in ("--refine", "(default: the config's, regzoomout)", "--seed", "--overwrite"):
        assert needle in match_help
    bench_help = " ".join(
        cli.build_parser()._subparsers._group_actions[0].choices["bench"].format_help().split()
    )
    assert "results folder" in bench_help and "(default: 1)" in bench_help
