"""``spfc bench``: pairs CSV on generated shapes, summary values, resume, Ctrl-C, protocols."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from spfc_core import Shape, bench, cli
from spfc_core.datasets import GroundTruth, make_multipart, write_map
from spfc_core.evaluate import GeodesicEvaluator, gt_region, indicator_iou, summarize_errors
from spfc_core.pipeline import fast_test_config

from .meshgen import write_off

SUMMARY_KEYS = {
    "mean_geodesic_error",
    "frac_below_0.05",
    "frac_below_0.075",
    "mean_iou",
    "seconds_per_problem",
    "n_problems",
    "method",
    "protocol",
    "command",
    "problems",
}


def capsule(bend: float = 0.0, count: int = 24) -> Shape:
    """A capsule (~580 vertices), optionally bent and stretched (same connectivity)."""
    m = trimesh.creation.capsule(height=2.0, radius=0.5, count=[count, count])
    v = np.asarray(m.vertices, dtype=float).copy()
    v[:, 0] *= 1.3
    if bend:
        th = bend * v[:, 2]
        v[:, 0] = v[:, 0] * np.cos(th)
        v[:, 2] = v[:, 2] + 0.2 * bend * v[:, 2] ** 2
    return Shape.from_arrays(v, m.faces, name="capsule")


def write_capsule_problem(folder: Path, bend: float, seed: int, m: int = 2, tag: str = "p"):
    """Full capsule + ``m`` pieces of a bent copy, as OFF files with ``.map`` ground truth.

    Returns
    -------
    full_path, part_paths, gt_paths
    """
    folder.mkdir(parents=True, exist_ok=True)
    full_path = folder / "full.off"
    full = capsule()
    if not full_path.exists():
        write_off(full_path, full.vertices, full.faces)
    src = capsule(bend)
    prob = make_multipart(
        src, full, GroundTruth.from_map(np.arange(src.n_vertices)), m=m, seed=seed
    )
    parts, gts = [], []
    for i, (part, gt) in enumerate(zip(prob.parts, prob.gts, strict=True), start=1):
        pp, gp = folder / f"{tag}_part{i}.off", folder / f"{tag}_part{i}.map"
        write_off(pp, part.vertices, part.faces)
        write_map(gp, gt.vertex_map)
        parts.append(pp)
        gts.append(gp)
    return full_path, parts, gts


def fast_config_file(folder: Path) -> Path:
    path = folder / "fast.json"
    cfg = fast_test_config()
    cfg.refine.method = "none"
    path.write_text(cfg.to_json())
    return path


@pytest.fixture
def pairs_csv(tmp_path):
    data = tmp_path / "data"
    rows = ["name,full,parts,gts,format"]
    for name, bend, seed in (("bent_a", 0.4, 0), ("bent_b", 0.7, 1)):
        full, parts, gts = write_capsule_problem(data, bend, seed, tag=name)
        rel = lambda ps: ";".join(p.name for p in ps)  # noqa: E731 - paths relative to the CSV
        rows.append(f"{name},{full.name},{rel(parts)},{rel(gts)},map")
    csv_path = data / "pairs.csv"
    csv_path.write_text("\n".join(rows) + "\n")
    return csv_path


@pytest.fixture
def counting_match(monkeypatch):
    """Wrap the benchmark's pipeline call: count calls and keep the results."""
    calls = []
    real = bench._match

    def wrapped(full, parts, config, callback=None, cancel=None):
        res = real(full, parts, config, callback, cancel)
        calls.append((full, parts, res))
        return res

    monkeypatch.setattr(bench, "_match", wrapped)
    return calls


def _bench(csv_path, out, *extra):
    cfg = fast_config_file(csv_path.parent)
    return cli.main(
        [
            "bench",
            "pairs",
            "--root",
            str(csv_path),
            "-o",
            str(out),
            "--config",
            str(cfg),
            "-q",
            *extra,
        ]
    )


def test_bench_pairs_summary_is_correct(pairs_csv, tmp_path, counting_match):
    out = tmp_path / "bench"
    assert _bench(pairs_csv, out) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(summary)
    assert summary["protocol"] == "pairs" and summary["method"] == "spfc"
    assert summary["n_problems"] == 2 and "bench pairs" in summary["command"]
    assert [r["name"] for r in summary["problems"]] == ["bent_a", "bent_b"]
    assert "symmetric_mean_geodesic_error" not in summary
    assert summary["config"]["refine"]["method"] == "none"
    # Independent recomputation from the pipeline's results.
    means, f05, f075, ious = [], [], [], []
    for (full, _parts, res), row in zip(counting_match, summary["problems"], strict=True):
        ev = GeodesicEvaluator(full)
        errs = []
        for i, pres in enumerate(res.parts, start=1):
            gt = np.loadtxt(pairs_csv.parent / f"{row['name']}_part{i}.map", dtype=np.int64)
            errs.append(ev.errors(pres.p2p, gt))
            iou = indicator_iou(full, pres.eta, gt_region(full, gt))
            assert row["parts"][i - 1]["iou"] == pytest.approx(iou)
            assert row["parts"][i - 1]["confidence"] == pytest.approx(pres.confidence)
            ious.append(iou)
        s = summarize_errors(np.concatenate(errs))
        assert row["mean_geodesic_error"] == pytest.approx(s["mean_geodesic_error"])
        means.append(s["mean_geodesic_error"])
        f05.append(s["frac_below_0.05"])
        f075.append(s["frac_below_0.075"])
        assert row["seconds"] > 0
    assert summary["mean_geodesic_error"] == pytest.approx(np.mean(means))
    assert summary["frac_below_0.05"] == pytest.approx(np.mean(f05))
    assert summary["frac_below_0.075"] == pytest.approx(np.mean(f075))
    assert summary["mean_iou"] == pytest.approx(np.mean(ious))
    assert 0 < summary["mean_geodesic_error"] < 1  # a fraction of sqrt(area), not x100
    assert (out / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in (out / "problems").iterdir()) == ["bent_a.json", "bent_b.json"]


def test_bench_resume_skips_finished_problems(pairs_csv, tmp_path, counting_match):
    out = tmp_path / "bench"
    assert _bench(pairs_csv, out) == 0
    assert len(counting_match) == 2
    first = json.loads((out / "summary.json").read_text())
    assert _bench(pairs_csv, out) == 0
    assert len(counting_match) == 2, "a rerun recomputed finished problems"
    again = json.loads((out / "summary.json").read_text())
    assert again["mean_geodesic_error"] == first["mean_geodesic_error"]
    (out / "problems" / "bent_b.json").unlink()
    assert _bench(pairs_csv, out) == 0
    assert len(counting_match) == 3
    # another method into the same folder is refused (exit 2), nothing recomputed
    assert _bench(pairs_csv, out, "--method", "no-rpart") == 2
    assert len(counting_match) == 3


def test_bench_ctrl_c_keeps_finished_problems(pairs_csv, tmp_path, monkeypatch):
    calls = {"n": 0}
    real = bench._match

    def interrupt_second(full, parts, config, callback=None, cancel=None):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(full, parts, config, callback, cancel)

    monkeypatch.setattr(bench, "_match", interrupt_second)
    out = tmp_path / "bench"
    assert _bench(pairs_csv, out) == 130
    assert [p.name for p in (out / "problems").iterdir()] == ["bent_a.json"]
    assert not (out / "summary.json").exists()
    assert not [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_bench_parallel_matches_serial(pairs_csv, tmp_path):
    assert _bench(pairs_csv, tmp_path / "serial", "--method", "fspm-independent") == 0
    assert _bench(pairs_csv, tmp_path / "par", "--method", "fspm-independent", "--jobs", "2") == 0
    a = json.loads((tmp_path / "serial" / "summary.json").read_text())
    b = json.loads((tmp_path / "par" / "summary.json").read_text())
    assert b["n_problems"] == 2 and b["jobs"] == 2
    for ra, rb in zip(a["problems"], b["problems"], strict=True):
        assert ra["name"] == rb["name"]
        assert ra["mean_geodesic_error"] == pytest.approx(rb["mean_geodesic_error"], abs=1e-6)


def test_method_configs():
    assert bench.method_config("no-rpart").solver.gamma1 == 0
    cfg = bench.method_config("fspm-independent", refine="icp", seed=3)
    assert (cfg.solver.joint, cfg.solver.gamma1, cfg.refine.method, cfg.solver.seed) == (
        False,
        0,
        "icp",
        3,
    )
    assert bench.method_config("wks").solver.descriptors.kind == "wks"
    assert bench.method_config("spfc").to_dict() == bench.MatchConfig().to_dict()


@pytest.mark.parametrize(
    "content, message",
    [
        ("full,gts\nfull.off,a.map\n", "no 'parts' column"),
        ("full,parts,gts\nfull.off,a.off;b.off,a.map\n", "line 2: 2 parts but 1"),
        ("full,parts,gts,format\nfull.off,a.off,a.map,xyz\n", "unknown format 'xyz'"),
        ("full,parts,gts\n", "no problem rows"),
    ],
)
def test_bad_pairs_csv_exit_2(tmp_path, capsys, content, message):
    path = tmp_path / "pairs.csv"
    path.write_text(content)
    assert cli.main(["bench", "pairs", "--root", str(path), "-o", str(tmp_path / "o"), "-q"]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and message in err and "Traceback" not in err


def test_bench_missing_mesh_is_reported(tmp_path, capsys):
    path = tmp_path / "pairs.csv"
    path.write_text("full,parts,gts\nnope.off,a.off,a.map\n")
    assert cli.main(["bench", "pairs", "--root", str(path), "-o", str(tmp_path / "o"), "-q"]) == 1
    captured = capsys.readouterr()
    assert "nope.off: file does not exist" in captured.err
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["n_failed"] == 1 and summary["n_problems"] == 0


def test_curve_has_one_line_per_summary(tmp_path):
    s = bench.summarize_rows(
        [
            {
                "mean_geodesic_error": 0.1,
                "frac_below_0.05": 0.5,
                "frac_below_0.075": 0.6,
                "seconds": 1.0,
                "parts": [{"iou": 0.5}],
                "curve": np.linspace(0, 1, 51).tolist(),
            }
        ]
    )
    assert s["mean_iou"] == 0.5 and len(s["curve"]) == 51
    bench.plot_curves(
        tmp_path / "c.png", [("a", {**s, "method": "a"}), ("b", {**s, "method": "b"})]
    )
    assert (tmp_path / "c.png").stat().st_size > 1000


@pytest.mark.data
def test_bench_shrec16_one_problem(tmp_path):
    root = os.environ.get("SPFC_DATA")
    if not root:
        pytest.skip("SPFC_DATA is unset (folder with shrec16_partial_train/)")
    cfg = fast_config_file(tmp_path)
    out = tmp_path / "shrec"
    assert (
        cli.main(
            [
                "bench",
                "shrec16",
                "--root",
                root,
                "--classes",
                "cat",
                "--limit",
                "1",
                "-o",
                str(out),
                "--config",
                str(cfg),
                "-q",
            ]
        )
        == 0
    )
    s = json.loads((out / "summary.json").read_text())
    assert s["n_problems"] == 1 and s["problems"][0]["name"] == "cuts_cat_shape_1"
    assert "symmetric_mean_geodesic_error" in s
    assert s["symmetric_mean_geodesic_error"] <= s["mean_geodesic_error"] + 1e-12


def test_resolve_root_names_the_callers_flag(monkeypatch, tmp_path) -> None:
    from spfc_core.errors import InputError

    monkeypatch.delenv("SPFC_DATA", raising=False)
    with pytest.raises(InputError, match=r"--root.*not given and SPFC_DATA is unset"):
        bench.resolve_root("shrec16", None)
    with pytest.raises(InputError, match=r"--data.*not given and SPFC_DATA is unset"):
        bench.resolve_root("shrec16-multipart", None, "--data")
    (tmp_path / "shrec16_partial_train").mkdir()
    assert bench.resolve_root("shrec16", tmp_path) == tmp_path / "shrec16_partial_train"


BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def test_scripts_exit_with_one_line_on_a_missing_data_folder(monkeypatch, tmp_path) -> None:
    """The SystemExit lives with the scripts (benchmarks/_common.py); the library raises."""
    import importlib.util
    import subprocess
    import sys

    assert not hasattr(bench, "resolve_root_or_exit")
    spec = importlib.util.spec_from_file_location("_common", BENCHMARKS / "_common.py")
    common = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(common)
    monkeypatch.delenv("SPFC_DATA", raising=False)
    with pytest.raises(SystemExit, match=r"error: --data: not given and SPFC_DATA is unset"):
        common.resolve_root_or_exit("shrec16-multipart", None)
    missing = tmp_path / "nowhere"
    proc = subprocess.run(
        [sys.executable, str(BENCHMARKS / "bench_solver_speed.py"), "--data", str(missing)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=120,
    )
    assert proc.returncode == 1
    assert proc.stderr.strip() == f"error: {missing}: does not exist"


@pytest.mark.data
@pytest.mark.parametrize(
    ("protocol", "folder"),
    [("shrec16-multipart", "shrec16_partial_train"), ("faust-multipart", "faust_r_5k_ren2018")],
)
def test_multipart_problems_carry_symmetric_ground_truth(protocol, folder):
    root = os.environ.get("SPFC_DATA")
    if not root:
        pytest.skip("SPFC_DATA is unset (folder with the benchmark data sets)")
    from spfc_core.bench_problems import BenchSpec, list_problems

    spec = BenchSpec(protocol, Path(root) / folder, classes=["cat"], limit=1, parts=3)
    lp = bench.load_problem(list_problems(spec)[0])
    assert lp.gts_sym is not None and len(lp.gts_sym) == len(lp.parts) == 3
    for part, gt, sym in zip(lp.parts, lp.gts, lp.gts_sym, strict=True):
        assert sym.n_part == part.n_vertices
        both = (gt.vertex_map >= 0) & (sym.vertex_map >= 0)
        assert both.mean() > 0.5
        # a left/right flip moves most points: the two ground truths must differ
        assert np.mean(gt.vertex_map[both] != sym.vertex_map[both]) > 0.5
