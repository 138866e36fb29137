"""The GUI's Qt-free models (``spfc_gui.components``): run without a display and without Qt.

Run with ``python -m pytest -q tests/test_gui_components.py -p no:xvfb``.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from spfc_core.config import MatchConfig
from spfc_core.datasets import write_map
from spfc_core.evaluate import summarize_errors
from spfc_core.pipeline import MatchResult, PartResult
from spfc_core.progress import Snapshot
from spfc_gui.components import (
    AppModel,
    DisplayModel,
    Event,
    EventedList,
    PickModel,
    ProblemModel,
    RunModel,
    inspection_rows,
    load_shapes,
    nearest_match,
    pooled_summary,
    progress_fraction,
    snapshot_label,
)
from spfc_gui.components.inspection import MEAN_LABEL, POOLED_LABEL
from spfc_gui.solver_process import PartEvaluation

from .meshgen import grid, icosphere, write_off

FORBIDDEN = ("PySide6", "PyQt5", "PyQt6", "shiboken6", "pyvista", "pyvistaqt", "vtk", "vtkmodules")

_IMPORT_SCRIPT = """
import importlib, json, pkgutil, sys
import spfc_gui.components
names = ["spfc_gui.components"]
for info in pkgutil.walk_packages(spfc_gui.components.__path__, prefix="spfc_gui.components."):
    importlib.import_module(info.name)
    names.append(info.name)
for name in ("spfc_gui", "spfc_gui.app", "spfc_gui.solver_process", "spfc_gui.coloring",
             "spfc_gui.palette", "spfc_gui.files"):
    importlib.import_module(name)
    names.append(name)
forbidden = %r
loaded = sorted(m for m in sys.modules if m.split(".")[0] in forbidden)
print(json.dumps({"imported": names, "forbidden_loaded": loaded}))
"""


def test_components_import_no_qt_pyvista_or_vtk() -> None:
    proc = subprocess.run(
        [sys.executable, "-c", _IMPORT_SCRIPT % (FORBIDDEN,)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert {"spfc_gui.components.run", "spfc_gui.components.problem"} <= set(result["imported"])
    assert result["forbidden_loaded"] == [], (
        f"the GUI's models pulled in GUI modules: {result['forbidden_loaded']}"
    )


# ---- helpers -------------------------------------------------------------------------------


def _problem() -> tuple:
    """A full sphere and two parts (copies of some of its vertices, faces dropped)."""
    full = icosphere(2)
    part_a, part_b = grid(5), grid(4)
    return full, [part_a, part_b]


def _result(full, parts, p2p) -> MatchResult:
    n = full.n_vertices
    res = [
        PartResult(
            name=p.name,
            p2p=np.asarray(m, np.int64),
            p2p_solver=np.asarray(m, np.int64),
            eta=np.zeros(n, np.float32),
            C=np.eye(2),
            Q=np.eye(2),
            r=2,
        )
        for p, m in zip(parts, p2p, strict=True)
    ]
    labels = np.zeros(n, np.int64)
    labels[:10] = 1
    return MatchResult(parts=res, eta_null=np.ones(n, np.float32), labels=labels)


def _evaluation(errors: np.ndarray, iou: float) -> PartEvaluation:
    s = summarize_errors(errors)
    return PartEvaluation(
        iou=iou, errors=errors, summary=s, gt_mask=np.zeros(3, bool), pred_mask=np.zeros(3, bool)
    )


def _config() -> MatchConfig:
    cfg = MatchConfig()
    cfg.solver.max_outer = 4
    cfg.solver.z_maxiter = 10
    return cfg


# ---- events --------------------------------------------------------------------------------


def test_event_calls_each_callback_once_in_order_and_can_be_blocked() -> None:
    event = Event("test")
    seen: list = []
    first = event.connect(lambda x: seen.append(("a", x)))
    event.connect(first)  # connected twice: called once
    event.connect(lambda x: seen.append(("b", x)))
    event.emit(1)
    assert seen == [("a", 1), ("b", 1)]
    with event.blocked():
        event.emit(2)
    assert len(seen) == 2
    event.disconnect(first)
    event.emit(3)
    assert seen[-1] == ("b", 3) and len(seen) == 3
    event.disconnect()
    event.emit(4)
    assert len(seen) == 3
    with pytest.raises(TypeError):
        event.connect(3)


def test_a_callback_may_disconnect_itself_while_the_event_runs() -> None:
    event = Event()
    seen = []

    def once(x):
        seen.append(x)
        event.disconnect(once)

    event.connect(once)
    event.connect(seen.append)
    event.emit(1)
    event.emit(2)
    assert seen == [1, 1, 2]


def test_evented_list_reports_every_change() -> None:
    items = EventedList([1, 2], name="pins")
    log: list = []
    items.inserted.connect(lambda i, v: log.append(("ins", i, v)))
    items.removed.connect(lambda i, v: log.append(("del", i, v)))
    items.replaced.connect(lambda i, old, new: log.append(("set", i, old, new)))
    items.reset.connect(lambda v: log.append(("reset", v)))
    items.changed.connect(lambda: log.append("changed"))
    items.append(3)
    items[0] = 10
    del items[1]
    items.set_items([7])
    assert log == [
        ("ins", 2, 3),
        "changed",
        ("set", 0, 1, 10),
        "changed",
        ("del", 1, 2),
        "changed",
        ("reset", [7]),
        "changed",
    ]
    assert items == [7] and len(items) == 1
    with pytest.raises(IndexError):
        items[5] = 1


# ---- problem -------------------------------------------------------------------------------


def test_problem_keeps_ground_truth_of_parts_that_stay(tmp_path) -> None:
    full = icosphere(2)
    paths = []
    for name, shape in (("full", full), ("part_a", grid(4)), ("part_b", grid(3))):
        path = tmp_path / f"{name}.off"
        write_off(path, shape.vertices, shape.faces)
        paths.append(path)
    shapes, notes = load_shapes(paths)
    assert notes == []
    problem = ProblemModel()
    seen: list[str] = []
    problem.full_changed.connect(lambda s: seen.append("full"))
    problem.parts_changed.connect(lambda s: seen.append("parts"))
    problem.gts_changed.connect(lambda: seen.append("gts"))
    problem.set_problem(shapes[0], shapes[1:])
    assert seen == ["full", "parts"] and problem.is_complete
    # ground truth by name, whatever the order of the files
    gt_b, gt_a = tmp_path / "part_b.map", tmp_path / "part_a.map"
    write_map(gt_b, np.arange(shapes[2].n_vertices))
    write_map(gt_a, np.arange(shapes[1].n_vertices))
    assert problem.load_ground_truth([gt_b, gt_a]) == 2
    assert problem.gt_paths == (str(gt_a), str(gt_b))
    assert problem.recent_entry()["gts"] == [str(gt_a), str(gt_b)]
    # a part that stays keeps its ground truth; a new full shape drops all of it
    problem.set_parts([shapes[2]])
    assert problem.gts[0] is not None and problem.gt_paths == (str(gt_b),)
    problem.set_full(shapes[0])
    assert problem.gts == (None,) and not problem.has_ground_truth


def test_problem_ground_truth_is_all_or_nothing(tmp_path) -> None:
    full, parts = _problem()
    problem = ProblemModel()
    with pytest.raises(ValueError, match="load the full shape"):
        problem.load_ground_truth([tmp_path / "x.map"])
    problem.set_problem(full, parts)
    good = tmp_path / "a.map"
    write_map(good, np.arange(parts[0].n_vertices))
    bad = tmp_path / "b.map"
    bad.write_text("not a map\n")
    with pytest.raises(Exception) as info:  # noqa: PT011 (the loader's own error type)
        problem.load_ground_truth([good, bad])
    assert "b.map" in str(info.value)
    assert problem.gts == (None, None)


def test_result_and_evaluation_switch_the_inspection_modes() -> None:
    full, parts = _problem()
    app = AppModel()
    app.problem.set_problem(full, parts)
    assert not app.display.evaluated
    result = _result(full, parts, [np.zeros(p.n_vertices, int) for p in parts])
    app.problem.set_result(result, [_evaluation(np.zeros(parts[0].n_vertices), 0.5), None])
    assert app.display.evaluated
    app.display.set_overlay("error")
    app.display.set_only_part(1)
    app.problem.set_parts(parts[:1])  # a new problem: no result, back to the timeline
    assert app.problem.result is None
    assert not app.display.evaluated and app.display.overlay == "timeline"
    assert app.display.only_part is None


# ---- run -----------------------------------------------------------------------------------


def test_run_records_frames_reports_progress_and_ends() -> None:
    run = RunModel()
    progress: list[tuple] = []
    log: list = []
    run.progress.connect(lambda f, stage, detail: progress.append((f, stage, detail)))
    run.started.connect(lambda: log.append("started"))
    run.concluded.connect(lambda outcome, detail: log.append((outcome, detail)))
    run.ended.connect(lambda outcome: log.append(("ended", outcome)))
    eta = np.full((3, 5), 1 / 3, np.float32)
    assert run.record(Snapshot("z-step", eta=eta)) is None  # no run: ignored
    run.start(_config())
    assert run.is_running and run.phase == "running" and log == ["started"]
    with pytest.raises(RuntimeError):
        run.start(_config())
    run.record(Snapshot("setup", message="reading"))
    assert run.take_live_frame() is None  # no frame yet
    for outer in (1, 2):
        for inner in (0, 5):
            run.record(Snapshot("z-step", outer=outer, inner=inner, eta=eta, energies={"total": 2}))
    assert run.take_live_frame() == 3 and run.take_live_frame() is None
    maps = [np.arange(4), np.arange(2)]
    frame = run.record(Snapshot("zoomout", outer=0, inner=1, p2p=maps, k_part=20, k_full=20))
    assert frame.is_map and frame.eta_ref == 3
    assert len(run.history) == 5 and run.take_live_frame() == 4
    fractions = [f for f, _, _ in progress]
    assert fractions == sorted(fractions) and 0 < fractions[0] < fractions[-1] <= 1
    assert progress[1][2].startswith("solver z-step · outer 1 · it 0 · E = 2")
    assert run.cancel() and run.phase == "cancelling" and not run.cancel()
    run.conclude("cancelled")
    assert run.phase == "ending" and run.is_running
    assert run.end() == "cancelled" and not run.is_running
    assert log[1:] == [("cancelled", None), ("ended", "cancelled")]
    with pytest.raises(ValueError):
        run.conclude("exploded")


def test_a_run_without_an_outcome_ends_failed_and_a_new_run_starts_afresh() -> None:
    run = RunModel()
    resets = []
    run.history_reset.connect(lambda: resets.append(len(run.history)))
    run.start(None)
    run.record(Snapshot("z-step", eta=np.ones((2, 3), np.float32)))
    assert run.end() == "failed"
    run.start(None)
    assert len(run.history) == 0 and run.outcome == "" and resets == [0, 0]


def test_timeline_position_is_clamped_and_labelled() -> None:
    run = RunModel()
    moves = []
    run.position_changed.connect(moves.append)
    run.start(None)
    for i in range(3):
        run.record(Snapshot("z-step", outer=1, inner=i, eta=np.ones((2, 3), np.float32)))
    assert run.set_position(10) == 2 and run.set_position(-4) == 0
    run.set_position(0)  # unchanged: no event
    assert moves == [2, 0]
    assert run.frame_text(1) == "2 / 3 · solver z-step · outer 1 · it 1"
    run.reset()
    assert run.position == 0 and len(run.history) == 0


def test_progress_fraction_covers_each_stage() -> None:
    cfg = _config()
    assert progress_fraction(Snapshot("setup"), cfg) == pytest.approx(0.02)
    assert progress_fraction(Snapshot("z-step", outer=1), None) == pytest.approx(0.02)
    solver = [
        progress_fraction(Snapshot("z-step", outer=o, inner=i), cfg)
        for o in range(1, 5)
        for i in (0, 5, 10)
    ]
    assert solver == sorted(solver) and 0.05 <= solver[0] and solver[-1] <= 0.7
    k0, k_end = cfg.refine.zoomout.k0, cfg.refine.zoomout.k_end or cfg.solver.k
    zoom = [progress_fraction(Snapshot("zoomout", k_part=k), cfg) for k in (k0, k_end)]
    assert zoom == [pytest.approx(0.7), pytest.approx(1.0)]
    assert progress_fraction(Snapshot("evaluate"), cfg) == pytest.approx(0.99)
    assert progress_fraction(Snapshot("done"), cfg) == 1.0


def test_snapshot_labels() -> None:
    assert snapshot_label(Snapshot("q-step", outer=2, inner=3)) == "solver q-step · outer 2 · it 3"
    assert snapshot_label(Snapshot("solver", outer=0)) == "solver · initial η"
    assert snapshot_label(Snapshot("solver", outer=2)) == "solver · outer 2 done"
    assert (
        snapshot_label(Snapshot("zoomout", outer=1, inner=2, k_part=30, k_full=40))
        == "ZoomOut part 2 step 2 · k 30→40"
    )
    assert snapshot_label(Snapshot("done")) == "final result"
    assert snapshot_label(Snapshot("setup", message="descriptors")) == "descriptors"


# ---- picks ---------------------------------------------------------------------------------


def test_nearest_match_finds_the_closest_matched_part_vertex() -> None:
    vertices = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    p2p = [np.array([3, -1]), np.array([-1, 1, 2])]
    assert nearest_match(vertices, p2p, 0) == (1, 1)  # full vertex 1 is nearest to 0
    assert nearest_match(vertices, p2p, 3) == (0, 0)
    assert nearest_match(vertices, [np.array([-1, -1])], 0) == (None, None)


def test_picks_give_the_correspondence_both_ways() -> None:
    full, parts = _problem()
    problem = ProblemModel()
    problem.set_problem(full, parts)
    picks = PickModel(problem)
    seen = []
    picks.picked.connect(seen.append)
    before = picks.pick_part_vertex(0, 3)
    assert before.full_vertex is None and "run Match" in before.text
    p2p = [np.arange(parts[0].n_vertices) + 5, np.full(parts[1].n_vertices, -1)]
    p2p[0][4] = -1
    problem.set_result(_result(full, parts, p2p))
    pick = picks.pick_part_vertex(0, 3)
    assert (pick.on, pick.part, pick.part_vertex, pick.full_vertex) == ("part", 0, 3, 8)
    assert pick.text == f"{parts[0].name} vertex 3 → full vertex 8"
    assert picks.pick_part_vertex(0, 4).full_vertex is None
    assert picks.pick_part_vertex(1, 0).text.endswith(": no match")
    back = picks.pick_full_vertex(8)
    assert (back.part, back.part_vertex, back.segment) == (0, 3, 1)
    assert "segment of" in back.text and "matched by" in back.text
    assert picks.last is back and seen[-1] is back and len(seen) == 5
    assert back.as_dict()["full_vertex"] == 8
    picks.clear()
    assert picks.last is None and seen[-1] is None


def test_a_new_problem_forgets_the_pick_and_the_frames() -> None:
    full, parts = _problem()
    app = AppModel()
    app.problem.set_problem(full, parts)
    app.picks.pick_full_vertex(2)
    app.run.start(None)
    app.run.record(Snapshot("z-step", eta=np.ones((3, full.n_vertices), np.float32)))
    app.run.conclude("finished")
    app.run.end()
    assert app.can_change_problem()
    app.problem.set_parts(parts[:1])
    assert app.picks.last is None and len(app.run.history) == 0


# ---- display mode ------------------------------------------------------------------------


def test_display_model_checks_values_and_round_trips_as_plain_data() -> None:
    display = DisplayModel()
    changes: list[str] = []
    display.changed.connect(changes.append)
    with pytest.raises(ValueError):
        display.set_overlay("bogus")
    with pytest.raises(ValueError):
        display.set_transfer("sound")
    display.set_transfer("colour")  # unchanged: no event
    assert changes == []
    display.set_evaluated(True)
    display.set_overlay("tpfpfn")
    display.set_only_part(1)
    display.set_transfer("texture")
    display.set_cameras_linked(False)
    state = json.loads(json.dumps(display.to_dict()))
    other = DisplayModel()
    other.set_evaluated(True)
    other.update_from(state)
    assert (
        other.to_dict()
        == state
        == {
            "overlay": "tpfpfn",
            "transfer": "texture",
            "only_part": 1,
            "cameras_linked": False,
        }
    )
    with pytest.raises(ValueError, match="unknown"):
        other.update_from({"zoom": 2})
    display.set_evaluated(False)
    assert display.overlay == "timeline" and not display.available("error")
    assert changes[-2:] == ["evaluated", "overlay"]


# ---- inspection ----------------------------------------------------------------------------


def test_inspection_rows_show_pooled_and_mean_over_parts() -> None:
    small = np.array([0.2, 0.2])  # 2 points, mean 0.2
    large = np.r_[np.zeros(8), np.nan]  # 8 evaluated points, mean 0; one not evaluated
    evaluation = [_evaluation(small, 0.4), None, _evaluation(large, 0.8)]
    rows = inspection_rows(["a", "b", "c"], evaluation)
    assert [r.label for r in rows] == ["a", "c", POOLED_LABEL, MEAN_LABEL]
    assert [r.kind for r in rows] == ["part", "part", "pooled", "mean"]
    pooled, mean = rows[2], rows[3]
    assert pooled.mean_error == pytest.approx(0.4 / 10)  # every point once
    assert mean.mean_error == pytest.approx(0.1)  # every part once
    assert pooled.frac_below_005 == pytest.approx(0.8) and mean.frac_below_005 == 0.5
    assert np.isnan(pooled.iou) and mean.iou == pytest.approx(0.6)
    assert pooled_summary(evaluation)["n_points"] == 10
    assert inspection_rows(["a"], [None]) == []


def test_inspection_rows_are_the_core_summaries() -> None:
    """The table shows spfc_core.evaluate.summarize_parts' numbers (as report.json / CLI)."""
    from spfc_core.evaluate import summarize_parts

    errs = [np.array([0.01, np.inf, 0.3]), np.array([0.02, 0.06, np.nan, 0.0])]
    ious = [0.5, 0.9]
    evaluation = [_evaluation(e, iou) for e, iou in zip(errs, ious, strict=True)]
    core = summarize_parts(errs, ious)
    rows = inspection_rows(["a", "b"], evaluation)
    keys = ("mean_geodesic_error", "frac_below_0.05", "frac_below_0.075")
    for row, part in zip(rows[:2], core["parts"], strict=True):
        assert row.values == pytest.approx((part["iou"], *(part[k] for k in keys)))
    assert rows[2].values[1:] == pytest.approx(tuple(core["pooled"][k] for k in keys))
    mean = core["mean_over_parts"]
    assert rows[3].values == pytest.approx((mean["iou"], *(mean[k] for k in keys)))
    with pytest.raises(ValueError, match="2 part names for 1"):
        inspection_rows(["a", "b"], evaluation[:1])


def _confident(part_result, confidence: float, signals: dict[str, float]):
    """``part_result`` with a confidence, as the core's confidence step leaves it."""
    object.__setattr__(part_result, "confidence", confidence)
    object.__setattr__(part_result, "confidence_signals", signals)
    return part_result


def test_confidence_rows_flag_a_low_part_and_say_why() -> None:
    from spfc_core.confidence import FLAG_THRESHOLD
    from spfc_gui.components.inspection import SIGNAL_SENTENCES, confidence_cell, flag_threshold

    full, parts = _problem()
    result = _result(full, parts, [np.zeros(p.n_vertices) for p in parts])
    low = {"descriptor": 0.9, "coverage": 0.2, "orientation": 0.7}
    _confident(result.parts[0], 0.31, low)
    _confident(result.parts[1], 0.93, {"descriptor": 0.95, "coverage": 0.9})
    assert flag_threshold() == pytest.approx(FLAG_THRESHOLD) == pytest.approx(0.6)
    value, flagged, tip = confidence_cell(result.parts[0])
    assert value == pytest.approx(0.31) and flagged
    assert tip.startswith("Low confidence (0.31 < 0.6): weakest signal coverage (0.20)")
    assert SIGNAL_SENTENCES["coverage"] in tip
    value, flagged, tip = confidence_cell(result.parts[1])
    assert not flagged and tip == "Confidence 0.93 (≥ 0.6: no warning)"

    evaluation = [_evaluation(np.array([0.01, 0.02]), 0.9), None]
    rows = inspection_rows(["a", "b"], evaluation, result)
    # part b has no ground truth but a confidence: its row shows that alone
    assert [r.label for r in rows] == ["a", "b", POOLED_LABEL, MEAN_LABEL]
    assert rows[0].flagged and not rows[1].flagged
    assert rows[0].confidence == pytest.approx(0.31) and np.isnan(rows[1].mean_error)
    assert "coverage" in rows[0].tooltip
    assert np.isnan(rows[2].confidence) and not rows[2].flagged  # summaries: no confidence
    # no ground truth at all: the confidence rows alone, no summaries
    rows = inspection_rows(["a", "b"], [None, None], result)
    assert [r.kind for r in rows] == ["part", "part"]
    # a result without confidences (older core, or not computed): as before
    plain = _result(full, parts, [np.zeros(p.n_vertices) for p in parts])
    assert inspection_rows(["a", "b"], [None, None], plain) == []
    assert confidence_cell(plain.parts[0]) == (pytest.approx(np.nan, nan_ok=True), False, "")
