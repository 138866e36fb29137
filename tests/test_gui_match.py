"""GUI tests of a real match on the bundled demo: animation, replay, inspection, export, picking.

One real run (``spfc_core.pipeline.fast_test_config``) is shared by the module; the
cancellation and closing tests start their own runs and stop them early. Every run goes through
the solver child process (what users get); the worker tests at the end check that process
(same result as in-process, no Qt in it, errors, crashes, cancel, kill). Tests marked ``gui``
need real rendering (Xvfb); conftest skips them without a display.
"""

from __future__ import annotations

import functools
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import QMimeData, QPoint, QPointF, QSettings, Qt, QUrl
from PySide6.QtGui import QDropEvent, QImage
from PySide6.QtWidgets import QApplication, QMessageBox

from spfc_core import Shape
from spfc_core.datasets import GroundTruth, read_map
from spfc_core.errors import MeshWarning
from spfc_core.pipeline import fast_test_config
from spfc_gui import coloring
from spfc_gui._qt import run_controller as run_controller_module
from spfc_gui._qt.main_window import MainWindow
from spfc_gui._qt.params import PARAMS, SETTINGS_ENV, ParametersPanel, get_field
from spfc_gui._qt.worker import CANCEL_KILL_S, MatchWorker, start_worker
from spfc_gui.app import find_demo
from spfc_gui.components import History
from spfc_gui.solver_process import (
    SnapshotThrottle,
    run_match,
    shape_from_dict,
    shape_to_dict,
)

from .meshgen import icosphere, write_off
from .test_gui_basic import PNG_MAGIC, _assert_not_blank, _foreground, _to_array, _view_pixels

pytestmark = [pytest.mark.timeout(600), pytest.mark.usefixtures("private_settings")]

RUN_TIMEOUT_S = 400
CANCEL_LIMIT_S = 1.5  # cancel() -> worker done (the issue: "within about 1 s")

BROKEN_MATCH = """
from spfc_core import pipeline

def broken(*args, **kwargs):
    raise RuntimeError("singular matrix in the Q-step")

pipeline.match = broken
"""
"""Run in the solver child (``child_setup``): its match raises an unexpected error."""


# ---- helpers -------------------------------------------------------------------------------


def _wait(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        QApplication.processEvents()
        time.sleep(0.005)


def _make_window(settings_path: Path, config=None) -> MainWindow:
    settings = QSettings(str(settings_path), QSettings.Format.IniFormat)
    window = MainWindow(settings=settings, base_config=config or fast_test_config())
    window.show()
    _wait(
        lambda: window.windowHandle() is not None and window.windowHandle().isExposed(),
        10,
        "the window",
    )
    return window


class Recorder:
    """Collects run_ended outcomes and live samples of the full view's colours."""

    def __init__(self, window: MainWindow) -> None:
        self.window = window
        self.outcomes: list[str] = []
        self.samples: list[np.ndarray] = []
        self.snapshots = 0
        self.seen: list[tuple[str, int, int]] = []  # (stage, outer, inner) in arrival order
        self.child_info: dict = {}
        self.output = None  # the RunOutput of run_finished
        window.run_ended.connect(self.outcomes.append)
        window.run_finished.connect(lambda output: setattr(self, "output", output))

    def sample(self) -> None:
        mesh = self.window.full_view.mesh
        if mesh is not None and self.window.full_view.mode == "rgb":
            rgb = np.array(mesh.point_data["rgb"])
            if not self.samples or not np.array_equal(rgb, self.samples[-1]):
                self.samples.append(rgb)


def _run_to_end(window: MainWindow, rec: Recorder) -> None:
    assert window.start_match()
    assert window.is_running and not window.match_button.isEnabled()
    rec.snapshots = 0
    assert not window.worker.in_process  # users get the child process
    rec.child_info = window.worker.child_info  # filled by the worker thread

    def seen(snap) -> None:
        rec.snapshots += 1
        rec.seen.append((snap.stage, snap.outer, snap.inner))

    window.worker.snapshot.connect(seen)
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while not rec.outcomes:
        assert time.monotonic() < deadline, "match did not end"
        QApplication.processEvents()
        rec.sample()
        time.sleep(0.01)


@pytest.fixture(scope="module")
def demo_run(qapp, tmp_path_factory):
    """The demo window after one finished real match (shared by the module's tests)."""
    try:
        find_demo()
    except FileNotFoundError as exc:
        pytest.skip(f"demo assets missing: {exc}")
    tmp = tmp_path_factory.mktemp("gui_run")
    window = _make_window(tmp / "settings.ini")
    errors: list[tuple[str, str]] = []
    window.show_error = lambda title, msg: errors.append((title, msg))
    assert window.open_demo()
    assert window.model.has_ground_truth
    rec = Recorder(window)
    t0 = time.monotonic()
    _run_to_end(window, rec)
    rec.elapsed = time.monotonic() - t0
    assert rec.outcomes == ["finished"], errors
    assert not errors
    del window.show_error
    yield window, rec
    window.close()


@pytest.fixture
def errors(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, str]]:
    calls: list[tuple[str, str]] = []

    def fake_critical(parent, title, text, *args, **kwargs):
        calls.append((title, text))
        return QMessageBox.StandardButton.Ok

    monkeypatch.setattr(QMessageBox, "critical", staticmethod(fake_critical))
    return calls


# ---- the shared run ------------------------------------------------------------------------


def test_live_eta_changes_during_the_run(demo_run) -> None:
    window, rec = demo_run
    assert rec.snapshots > 5
    assert len(rec.samples) >= 2, "the full view's η colours never changed during the run"
    assert window.progress.value() == 1000 and not window.is_running
    assert window.match_button.isEnabled() and window.timeline.slider.isEnabled()


def test_run_happens_in_a_qt_free_child_process(demo_run) -> None:
    _, rec = demo_run
    info = rec.child_info
    assert info["pid"] != os.getpid()
    assert info["gui_modules"] == [], f"the solver child imported {info['gui_modules']}"
    assert 0 < info["startup_s"] < 60
    assert 0 < info["snapshots_out"] <= info["snapshots_in"]
    assert _process_gone(info["pid"]), "the solver child was not reaped"


def test_snapshots_arrive_in_order_and_keep_every_outer_and_zoomout_step(demo_run) -> None:
    window, rec = demo_run
    cfg = fast_test_config()
    stages = [s for s, _, _ in rec.seen]
    order = {"setup": 0, "q-step": 1, "z-step": 1, "solver": 1, "zoomout": 2, "done": 3}
    order["evaluate"] = 4
    ranks = [order[s] for s in stages]
    assert ranks == sorted(ranks), f"stages out of order: {stages}"
    solver = [(s, o, i) for s, o, i in rec.seen if s in ("q-step", "z-step", "solver")]
    outers = [o for _, o, _ in solver]
    assert outers == sorted(outers)
    # throttling may drop z-steps, never an outer iteration's snapshot
    assert [o for s, o, _ in solver if s == "solver"] == list(range(cfg.solver.max_outer + 1))
    for outer in set(outers):
        inner = [i for s, o, i in solver if s == "z-step" and o == outer]
        assert inner == sorted(set(inner)), f"z-step iterations not increasing: {inner}"
    zoom = [(o, i) for s, o, i in rec.seen if s == "zoomout"]
    for part in {i for _, i in zoom}:
        steps = [o for o, i in zoom if i == part]
        assert steps == list(range(len(steps))), f"ZoomOut steps of part {part}: {steps}"
    assert stages.count("done") == 1 and stages[-1] == "evaluate"
    n_frames = sum(1 for s, _, _ in rec.seen if s in ("z-step", "solver", "zoomout", "done"))
    assert len(window.history) + window.history.n_dropped == n_frames + 1  # done: η + map


def test_slider_replays_every_recorded_iteration(demo_run) -> None:
    window, _ = demo_run
    h = window.history
    eta_frames = [i for i in range(len(h)) if not h[i].is_map]
    map_frames = [i for i in range(len(h)) if h[i].is_map]
    assert len(eta_frames) >= 2 and len(map_frames) >= 2
    assert not np.array_equal(h[eta_frames[0]].eta, h[eta_frames[-1]].eta)
    window.set_transfer("colour")
    palette = coloring.part_palette(window.model.n_parts)
    shown = []
    for i in eta_frames[:: max(1, len(eta_frames) // 5)] + [eta_frames[-1]]:
        window.timeline.set_index(i)
        rgb = np.array(window.full_view.mesh.point_data["rgb"])
        np.testing.assert_array_equal(rgb, coloring.eta_colors(h[i].eta, palette))
        shown.append(rgb)
    assert any(not np.array_equal(shown[0], s) for s in shown[1:])
    rgb_full = coloring.smooth_rgb_field(window.model.full.vertices)
    for i in (map_frames[0], map_frames[-1]):
        window.timeline.set_index(i)
        for view, p2p in zip(window.parts_grid.views, h[i].p2p, strict=True):
            want = coloring.pull_back(rgb_full, p2p, coloring.rgb_u8(coloring.UNMATCHED_COLOR))
            np.testing.assert_array_equal(np.array(view.mesh.point_data["rgb"]), want)
    assert window.timeline.label.text().startswith(f"{map_frames[-1] + 1} / {len(h)}")


def test_texture_toggle_carries_uvs_to_the_parts(demo_run) -> None:
    window, _ = demo_run
    h = window.history
    last = len(h) - 1
    window.set_transfer("texture")
    window.timeline.set_index(last)
    uv = window.display.uv_full
    demo_uv = np.load(Path(window.model.full.source).with_name("full_uv.npy"))
    np.testing.assert_allclose(uv, demo_uv)  # the demo's own UVs
    assert window.full_view.mode == "texture"
    for view, p2p in zip(window.parts_grid.views, h[last].p2p, strict=True):
        assert view.mode == "texture"
        np.testing.assert_allclose(np.array(view.mesh.active_texture_coordinates), uv[p2p])
    window.set_transfer("colour")
    assert window.full_view.mode == "rgb"


def test_play_button_replays_to_the_end(demo_run) -> None:
    window, _ = demo_run
    window.timeline.set_index(len(window.history) - 1)
    window.timeline.play()  # from the end: restarts at 0
    assert window.timeline.playing and window.timeline.index == 0
    seen = set()
    _wait(
        lambda: seen.add(window.timeline.index) or not window.timeline.playing,
        120,
        "the replay to finish",
    )
    assert window.timeline.index == len(window.history) - 1
    assert len(seen) > len(window.history) // 2


def test_iou_table_and_error_curve(demo_run) -> None:
    window, _ = demo_run
    table, report = window.iou_table, window.model.report
    n = window.model.n_parts
    assert table.rowCount() == n + 2
    for r in range(n):
        assert table.cell_text(r, 0) == window.model.parts[r].name
        iou = float(table.cell_text(r, 1))
        assert 0.0 <= iou <= 1.0
        assert iou == pytest.approx(report["parts"][r]["iou"], abs=1e-3)
        assert float(table.cell_text(r, 2)) == pytest.approx(
            report["parts"][r]["mean_geodesic_error"], abs=1e-3
        )
    # the pooled row is what `spfc match` prints as "all parts"; the mean weighs parts equally
    assert " ".join(table.cell_text(n, 0).split()) == "all points (pooled)"
    assert float(table.cell_text(n, 2)) == pytest.approx(
        report["all"]["mean_geodesic_error"], abs=1e-3
    )
    assert " ".join(table.cell_text(n + 1, 0).split()) == "mean over parts"
    part_means = [report["parts"][r]["mean_geodesic_error"] for r in range(n)]
    assert float(table.cell_text(n + 1, 2)) == pytest.approx(np.mean(part_means), abs=1e-3)
    assert float(table.cell_text(n + 1, 1)) == pytest.approx(report["all"]["mean_iou"], abs=1e-3)
    assert window.error_curve.n_curves == n
    assert window.inspection_dock.isEnabled()


def test_tp_fp_fn_and_error_heat_map(demo_run) -> None:
    window, _ = demo_run
    ev = window.model.evaluation
    window.set_overlay("tpfpfn")
    rgb = np.array(window.full_view.mesh.point_data["rgb"])
    preds = [e.pred_mask for e in ev]
    gts = [e.gt_mask for e in ev]
    np.testing.assert_array_equal(rgb, coloring.confusion_colors(preds, gts))
    fn_only = gts[0] & ~np.any(preds, axis=0)
    if fn_only.any():
        assert (rgb[fn_only] == coloring.rgb_u8(coloring.TP_FP_FN_COLORS["FN"])).all()
    window.part_filter.setCurrentIndex(2)  # part 2 only
    rgb2 = np.array(window.full_view.mesh.point_data["rgb"])
    tp2 = preds[1] & gts[1]
    assert (rgb2[tp2] == coloring.rgb_u8(window.parts_grid.views[1].color)).all()
    window.part_filter.setCurrentIndex(0)
    window.set_overlay("error")
    for view, e in zip(window.parts_grid.views, ev, strict=True):
        np.testing.assert_array_equal(
            np.array(view.mesh.point_data["rgb"]), coloring.error_colors(e.errors)
        )
    window.timeline.set_index(0)  # moving the slider goes back to the timeline
    assert window.overlay == "timeline"


def test_picking_part_and_full_vertices(demo_run) -> None:
    window, _ = demo_run
    result = window.model.result
    part_view = window.parts_grid.views[1]
    j = part_view.mesh.n_points // 3
    # a click is a surface point: pick through the same path as the VTK callback
    vertex = part_view.pick_point(np.array(part_view.mesh.points[j]))
    assert vertex == j
    target = int(result.parts[1].p2p[j])
    pick = window.last_pick
    assert (pick.on, pick.part, pick.part_vertex, pick.full_vertex) == ("part", 1, j, target)
    assert window.full_view.marked_vertex == target and part_view.marked_vertex == j
    assert "→ full vertex" in window.statusBar().currentMessage()
    info = window.full_view.pick_point(np.array(window.full_view.mesh.points[target]))
    assert info == target
    pick = window.last_pick
    assert pick.full_vertex == target and pick.part is not None
    matched = result.parts[pick.part].p2p[pick.part_vertex]
    assert np.allclose(window.model.full.vertices[matched], window.model.full.vertices[target])
    assert pick.segment == int(result.labels[target])


def test_camera_link_and_reset(demo_run) -> None:
    window, _ = demo_run
    full_cam, part_cam = window.full_view.camera, window.parts_grid.views[0].camera

    def direction(cam):
        d = np.subtract(cam.position, cam.focal_point)
        return d / np.linalg.norm(d)

    window.set_cameras_linked(True)
    full_cam.Azimuth(40)
    np.testing.assert_allclose(direction(part_cam), direction(full_cam), atol=1e-6)
    window.link_box.setChecked(False)
    assert not window.action_link.isChecked()
    full_cam.Azimuth(40)
    assert not np.allclose(direction(part_cam), direction(full_cam), atol=1e-3)
    window.link_box.setChecked(True)
    np.testing.assert_allclose(direction(part_cam), direction(full_cam), atol=1e-6)
    window.action_reset_view.trigger()
    np.testing.assert_allclose(direction(full_cam), np.ones(3) / np.sqrt(3), atol=1e-6)


def test_export_writes_files_that_parse(demo_run, tmp_path, monkeypatch) -> None:
    from spfc_core import export

    window, _ = demo_run
    out = tmp_path / "export"
    written = window.export_correspondences(out)
    assert written
    names = {p.name for p in out.iterdir()}
    parts = window.model.parts
    for part, res in zip(parts, window.model.result.parts, strict=True):
        m = read_map(out / f"{part.name}.map")  # file indices; the demo's files need no repair
        assert len(m) == part.n_vertices
        np.testing.assert_array_equal(m, res.p2p)
    with np.load(out / "result.npz") as npz:
        np.testing.assert_array_equal(npz["labels"], window.model.result.labels)
    report = json.loads((out / "report.json").read_text())
    assert report["evaluation"]["parts"][0]["iou"] == pytest.approx(
        window.model.report["parts"][0]["iou"]
    )
    seg = export.read_segmentation_ply(out / "segmentation.ply")
    assert seg is not None
    assert {"result.npz", "report.json", "segmentation.ply"} <= names
    assert not any(n.startswith(".") for n in names)
    # a failing export shows a dialog and leaves the good files untouched
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    calls: list[tuple[str, str]] = []
    monkeypatch.setattr(window, "show_error", lambda t, m: calls.append((t, m)))

    def broken(outdir, *a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(export, "export_result", broken)
    monkeypatch.setattr(
        QMessageBox, "question", lambda *a, **k: QMessageBox.StandardButton.Yes
    )  # out holds the first export: replace it
    assert window.export_correspondences(out) is None
    assert calls and "disk full" in calls[0][1]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.gui
def test_screenshots_of_each_mode_are_not_blank(demo_run, tmp_path) -> None:
    window, _ = demo_run
    h = window.history
    modes = {
        "eta": lambda: window.timeline.set_index(h.last_eta_index()),
        "colour": lambda: (window.set_transfer("colour"), window.timeline.set_index(len(h) - 1)),
        "texture": lambda: (window.set_transfer("texture"), window.timeline.set_index(len(h) - 1)),
        "tpfpfn": lambda: window.set_overlay("tpfpfn"),
        "error": lambda: window.set_overlay("error"),
    }
    grabs = {}
    for name, apply in modes.items():
        apply()
        path = window.save_screenshot(tmp_path / f"{name}.png")
        assert path.read_bytes()[:8] == PNG_MAGIC
        grab = _to_array(QImage(str(path)))
        full = _view_pixels(window, grab, window.full_view)[::2, ::2]
        _assert_not_blank(full, f"{name}: full view")
        grabs[name] = full
        if name == "texture":  # every view shows the checkerboard (green ≥ 0.35 × red in it)
            for view in window.shape_views:
                fg = _foreground(_view_pixels(window, grab, view))
                ratio = np.median(fg[:, 1] / np.maximum(fg[:, 0], 1.0))
                assert ratio > 0.3, f"{view.shape.name}: texture not drawn (green/red {ratio:.2f})"
    assert not np.array_equal(grabs["eta"], grabs["tpfpfn"])
    assert not np.array_equal(grabs["colour"], grabs["texture"])
    window.set_transfer("colour")
    window.set_overlay("timeline")


# ---- own runs: cancel, close, errors -------------------------------------------------------


def _demo_window(tmp_path: Path, config=None) -> MainWindow:
    window = _make_window(tmp_path / "settings.ini", config)
    assert window.open_demo()
    return window


def test_cancel_stops_the_run_quickly(qapp, tmp_path) -> None:
    window = _demo_window(tmp_path)
    rec = Recorder(window)
    assert window.start_match()
    got = []
    worker = window.worker
    worker.snapshot.connect(got.append)
    done_at: list[float] = []
    direct = Qt.ConnectionType.DirectConnection
    worker.done.connect(lambda: done_at.append(time.monotonic()), direct)
    _wait(
        lambda: any(s.stage in ("q-step", "z-step") for s in got),
        RUN_TIMEOUT_S,
        "the solver to start",
    )
    pid = worker.child_info["pid"]
    t0 = time.monotonic()
    window.cancel_button.click()
    _wait(lambda: rec.outcomes, 10, "the cancelled run to end")
    elapsed = time.monotonic() - t0
    assert rec.outcomes == ["cancelled"]
    assert done_at[0] - t0 < CANCEL_LIMIT_S, f"cancel -> done took {done_at[0] - t0:.2f} s"
    assert elapsed < CANCEL_LIMIT_S + 0.5, f"cancel -> run_ended took {elapsed:.2f} s"
    assert _process_gone(pid)
    assert not window.is_running and window.match_button.isEnabled()
    assert window.model.result is None
    assert window.progress.format() == "cancelled"
    window.close()


def test_close_during_a_run_cancels_and_waits(qapp, tmp_path) -> None:
    window = _demo_window(tmp_path)
    assert window.start_match()
    got = []
    window.worker.snapshot.connect(got.append)
    thread, info = window.thread, window.worker.child_info
    _wait(
        lambda: any(s.stage in ("q-step", "z-step") for s in got),
        RUN_TIMEOUT_S,
        "the solver to start",
    )
    plotters = [v.plotter for v in window.shape_views]
    t0 = time.monotonic()
    assert window.close()
    assert time.monotonic() - t0 < 5
    assert thread.isFinished()
    assert _process_gone(info["pid"]), "closing left the solver child behind"
    assert all(p._closed for p in plotters)
    for _ in range(20):  # queued snapshots arriving after close are ignored
        QApplication.processEvents()


def _window_showing_a_finished_run(
    tmp_path: Path, output, history=None
) -> tuple[MainWindow, list[str]]:
    """A demo window handed a finished run as its worker would (result, then the thread's
    end), with the list its ``run_ended`` signal appends to."""
    window = _demo_window(tmp_path)
    run = window.app_model.run
    run.start(None)
    if history is not None:
        run.set_history(history)
    ended: list[str] = []
    window.run_ended.connect(ended.append)
    window.runner._on_finished(output)
    window.runner.thread_finished.emit()
    return window, ended


def test_the_end_of_a_run_is_shown_in_short_steps(demo_run, tmp_path) -> None:
    run_window, rec = demo_run
    # with the recorded frames of that run (numpy only)
    window, ended = _window_showing_a_finished_run(tmp_path, rec.output, run_window.history)
    # nothing is shown yet: it happens over the next event-loop turns
    assert window.steps.busy and window.is_running and window.model.result is None
    _wait(lambda: ended, 30, "the run to end")
    assert ended == ["finished"] and not window.steps.busy and not window.is_running
    assert window.model.result is rec.output.result
    assert window.iou_table.rowCount() == window.model.n_parts + 2
    assert window.match_button.isEnabled()
    names = [name for name, _ in window.steps.timings]
    assert names[:3] == ["result", "result texts", "last frame"] and names[-1] == "end of run"
    # the last frame's views render one per step (here the full view and the parts)
    assert names.count("render view") == len(window.shape_views)
    n = len(window.history)
    assert window.timeline.count == n and window.timeline.index == n - 1
    assert window.timeline.slider.isEnabled()
    window.close()


def test_close_while_the_end_of_a_run_is_shown(demo_run, tmp_path) -> None:
    _, rec = demo_run
    window, ended = _window_showing_a_finished_run(tmp_path, rec.output)
    window.steps._run_one()  # part of the sequence has run
    assert window.steps.busy
    plotters = [v.plotter for v in window.shape_views]
    assert window.close()
    assert not window.steps.busy  # the rest is dropped: it would touch closed views
    assert all(p._closed for p in plotters)
    for _ in range(20):
        QApplication.processEvents()
        time.sleep(0.005)
    assert ended == []


def test_match_while_the_end_of_a_run_is_shown(demo_run, tmp_path) -> None:
    _, rec = demo_run
    window, ended = _window_showing_a_finished_run(tmp_path, rec.output)
    assert window.steps.busy
    assert window.start_match()  # finishes showing the previous run first, then starts
    assert ended == ["finished"]
    assert window.thread is not None and window.model.result is None
    window.cancel_match()
    _wait(lambda: len(ended) == 2, 30, "the cancelled run to end")
    assert ended[1] == "cancelled"
    window.close()


def _inject_child_setup(monkeypatch, setup) -> None:
    """The window's next worker runs ``setup`` in its solver child before the match."""
    monkeypatch.setattr(
        run_controller_module, "MatchWorker", functools.partial(MatchWorker, child_setup=setup)
    )


def test_solver_error_shows_dialog_and_app_stays_usable(
    qapp, tmp_path, errors, monkeypatch
) -> None:
    window = _demo_window(tmp_path)
    rec = Recorder(window)
    _inject_child_setup(monkeypatch, functools.partial(exec, BROKEN_MATCH, {}))
    assert window.start_match()
    worker = window.worker
    _wait(lambda: rec.outcomes, 60, "the failed run to end")
    assert rec.outcomes == ["failed"]
    assert errors and errors[0][0] == "Match failed"
    assert "singular matrix" in errors[0][1] and "Traceback" not in errors[0][1]
    assert "RuntimeError" in worker.traceback and "broken" in worker.traceback
    assert window.match_button.isEnabled() and window.params.isEnabled()
    assert window.open_demo()  # still usable
    window.close()


def test_solver_process_crash_shows_dialog(qapp, tmp_path, errors, monkeypatch) -> None:
    window = _demo_window(tmp_path)
    rec = Recorder(window)
    _inject_child_setup(monkeypatch, os.abort)  # a hard crash (as a segfault would be)
    assert window.start_match()
    _wait(lambda: rec.outcomes, 60, "the crashed run to end")
    assert rec.outcomes == ["failed"]
    assert errors and errors[0][0] == "Match failed"
    assert "solver process was killed by SIGABRT" in errors[0][1]
    assert window.match_button.isEnabled() and window.params.isEnabled()
    window.close()


def test_part_larger_than_full_is_refused(qapp, tmp_path, errors) -> None:
    big, small = icosphere(2, radius=2.0), icosphere(2, radius=1.0)
    write_off(tmp_path / "small.off", small.vertices, small.faces)
    write_off(tmp_path / "big.off", big.vertices, big.faces)
    window = _make_window(tmp_path / "settings.ini")
    assert window.open_problem(tmp_path / "small.off", [tmp_path / "big.off"])
    assert not window.start_match()
    assert len(errors) == 1 and "larger area" in errors[0][1] and "big" in errors[0][1]
    assert not window.is_running and window.match_button.isEnabled()
    window.close()


def test_bad_ground_truth_shows_error(qapp, tmp_path, errors) -> None:
    window = _demo_window(tmp_path)
    bad = tmp_path / "part_1.map"
    bad.write_text("0\n1\n2\n")  # far too few rows
    assert not window.load_ground_truth([bad])
    assert errors and "part_1.map" in errors[0][1]
    assert window.model.gts[0] is not None  # the demo's ground truth is kept
    window.close()


def test_drop_files_and_recent_problems(qapp, tmp_path, errors) -> None:
    full = icosphere(2)
    z = full.vertices[:, 2]
    paths = [tmp_path / "full.off", tmp_path / "cap.off"]
    write_off(paths[0], full.vertices, full.faces)
    cap, _ = full.submesh(z > 0.3)
    write_off(paths[1], cap.vertices, cap.faces)
    window = _make_window(tmp_path / "settings.ini")
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(str(p)) for p in paths])
    pos = QPointF(window.full_view.mapTo(window, QPoint(50, 50)))
    event = QDropEvent(
        pos,
        Qt.DropAction.CopyAction,
        mime,
        Qt.MouseButton.LeftButton,
        Qt.KeyboardModifier.NoModifier,
    )
    window.dropEvent(event)
    _wait(lambda: window.model.n_parts == 1, 10, "the dropped files to load")
    assert window.model.full.n_vertices == full.n_vertices and not errors
    window.close()
    # a new window lists the problem under File > Recent problems and reopens it
    window = _make_window(tmp_path / "settings.ini")
    window._fill_recent_menu()
    actions = window.recent_menu.actions()
    assert actions and "full.off + 1 part" in actions[0].text()
    actions[0].trigger()
    assert window.model.n_parts == 1 and window.model.full.source == str(paths[0])
    window.close()


# ---- parameters and history (no run) -------------------------------------------------------


def test_parameters_defaults_settings_and_reset(qapp, tmp_path) -> None:
    from spfc_core.config import MatchConfig

    settings = QSettings(str(tmp_path / "p.ini"), QSettings.Format.IniFormat)
    panel = ParametersPanel(settings)
    defaults = MatchConfig()
    for p in PARAMS:
        assert panel.value(p.path) == get_field(defaults, p.path), p.path
    panel.editors["solver.k"].setValue(60)
    panel.editors["solver.hamiltonian.tau_factor"].setValue(4.5)
    panel.editors["refine.zoomout.k_end"].setValue(30)
    panel.editors["refine.method"].setCurrentText("icp")
    assert panel.editors["working_vertices"].value() == defaults.working_vertices
    panel.editors["working_vertices"].setValue(0)
    assert panel.editors["working_vertices"].text() == "input resolution"
    assert panel.config().working_vertices == 0
    panel.editors["working_vertices"].setValue(25000)
    cfg = panel.config()
    assert cfg.working_vertices == 25000
    assert (cfg.solver.k, cfg.solver.hamiltonian.tau_factor) == (60, 4.5)
    assert (cfg.refine.zoomout.k_end, cfg.refine.method) == (30, "icp")
    assert cfg.solver.z_maxiter == defaults.solver.z_maxiter  # other fields untouched
    settings.sync()
    again = ParametersPanel(QSettings(str(tmp_path / "p.ini"), QSettings.Format.IniFormat))
    assert again.value("solver.k") == 60 and again.value("refine.method") == "icp"
    assert again.value("working_vertices") == 25000
    again.reset_button.click()
    assert again.value("solver.k") == defaults.solver.k
    assert again.value("working_vertices") == defaults.working_vertices
    assert again.value("refine.zoomout.k_end") is None  # "auto"
    assert (
        ParametersPanel(QSettings(str(tmp_path / "p.ini"), QSettings.Format.IniFormat)).value(
            "solver.k"
        )
        == 90
    )


def test_history_is_bounded_and_compact() -> None:
    h = History(max_frames=20)
    n, m = 1000, 3
    for t in range(100):
        h.add_eta("z-step", f"it {t}", np.full((m + 1, n), t / 100, np.float32))
    for s in range(10):
        h.add_map("zoomout", f"step {s}", [np.arange(50)] * m)
    assert len(h) <= 20 and h.n_dropped > 0
    assert h[0].label == "it 0" and h[len(h) - 1].label == "step 9"
    assert all(h[i].eta.dtype == np.float16 for i in range(len(h)) if not h[i].is_map)
    for i in range(len(h)):
        if h[i].is_map:
            assert h.eta_of(i) is not None and h[i].p2p[0].dtype == np.int32
    eta_frames = sum(1 for i in range(len(h)) if not h[i].is_map)
    assert h.nbytes == eta_frames * 2 * (m + 1) * n + sum(
        sum(p.nbytes for p in h[i].p2p) for i in range(len(h)) if h[i].is_map
    )


# ---- command line --------------------------------------------------------------------------


@pytest.mark.gui
def test_cli_auto_match_screenshot(tmp_path) -> None:
    try:
        find_demo()
    except FileNotFoundError as exc:
        pytest.skip(f"demo assets missing: {exc}")
    config = tmp_path / "fast.json"
    config.write_text(fast_test_config().to_json())
    target = tmp_path / "auto.png"
    env = dict(os.environ, **{SETTINGS_ENV: str(tmp_path / "s.ini")})
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "spfc_gui.app",
            "--demo",
            "--auto-match",
            "--config",
            str(config),
            "--show",
            "tpfpfn",
            "--screenshot",
            str(target),
            "--quit",
        ],
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert target.read_bytes()[:8] == PNG_MAGIC
    _assert_not_blank(_to_array(QImage(str(target))), "--auto-match screenshot")


# ---- the solver child process (worker level, small problems) -------------------------------


def _process_gone(pid: int) -> bool:
    """True once ``pid`` no longer exists (a zombie still does: it was not reaped)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def _small_problem() -> tuple[Shape, list[Shape], list[GroundTruth]]:
    """An icosphere and two caps; cap 0 has an unreferenced vertex (vertex ids != identity)."""
    full = icosphere(3)
    z = full.vertices[:, 2]
    cap0, kept0 = full.submesh(z > 0.3, name="cap0")
    cap1, kept1 = full.submesh(z < -0.3, name="cap1")
    verts = np.vstack([[[5.0, 5.0, 5.0]], cap0.vertices])  # file vertex 0 is unused
    with pytest.warns(MeshWarning, match="removed 1 vertices"):
        cap0 = Shape.from_arrays(verts, cap0.faces + 1, name="cap0", warn_topology=False)
    assert cap0.vertex_ids[0] == 1 and cap0.n_source_vertices == len(verts)
    return full, [cap0, cap1], [GroundTruth(kept0), GroundTruth(kept1)]


class _Run:
    """Start a worker in its thread and record what it emits (thread-safe appends)."""

    def __init__(self, worker: MatchWorker) -> None:
        self.worker = worker
        self.events: list[tuple[str, object]] = []
        self.done_at: list[float] = []
        d = Qt.ConnectionType.DirectConnection
        worker.snapshot.connect(lambda s: self.events.append(("snapshot", s)), d)
        worker.finished.connect(lambda o: self.events.append(("finished", o)), d)
        worker.failed.connect(lambda m: self.events.append(("failed", m)), d)
        worker.cancelled.connect(lambda: self.events.append(("cancelled", None)), d)
        worker.done.connect(lambda: self.done_at.append(time.monotonic()), d)
        self.t0 = time.monotonic()
        self.thread = start_worker(worker)

    def wait(self, timeout_s: float = RUN_TIMEOUT_S) -> tuple[str, object]:
        _wait(lambda: self.done_at, timeout_s, "the worker to be done")
        assert self.thread.wait(10_000)
        finals = [e for e in self.events if e[0] != "snapshot"]
        assert len(finals) == 1, finals
        return finals[0]

    def snapshots(self) -> list:
        return [e[1] for e in self.events if e[0] == "snapshot"]


def test_shapes_travel_to_the_child_unchanged() -> None:
    _, parts, _ = _small_problem()
    again = shape_from_dict(shape_to_dict(parts[0]))
    for name in ("vertices", "faces", "vertex_ids"):
        np.testing.assert_array_equal(getattr(again, name), getattr(parts[0], name))
    assert (again.name, again.source, again.n_source_vertices) == (
        parts[0].name,
        parts[0].source,
        parts[0].n_source_vertices,
    )


def test_child_result_equals_the_in_process_result(qapp) -> None:
    full, parts, gts = _small_problem()
    cfg = fast_test_config()
    run = _Run(MatchWorker(full, parts, cfg, gts))
    kind, out = run.wait()
    assert kind == "finished", out
    assert run.worker.child_info["gui_modules"] == []
    assert run.snapshots(), "no snapshot from the child"
    ref = run_match(full, parts, cfg, gts, None, threading.Event())
    for a, b in zip(out.result.parts, ref.result.parts, strict=True):
        np.testing.assert_array_equal(a.p2p, b.p2p)
        np.testing.assert_array_equal(a.eta, b.eta)
        np.testing.assert_array_equal(a.C, b.C)
    np.testing.assert_array_equal(out.result.labels, ref.result.labels)
    for a, b in zip(out.evaluation, ref.evaluation, strict=True):
        assert a.iou == b.iou
        np.testing.assert_array_equal(a.errors, b.errors)
        np.testing.assert_array_equal(a.gt_mask, b.gt_mask)
    assert json.dumps(out.report, default=str) == json.dumps(ref.report, default=str)
    assert _process_gone(run.worker.child_info["pid"])


def test_spfc_error_in_the_child_reaches_failed(qapp) -> None:

    full, parts, gts = _small_problem()
    bad = fast_test_config()
    bad.solver.descriptors.kind = "bogus"  # assigned after construction: match() refuses it
    run = _Run(MatchWorker(full, parts, bad, gts))
    kind, message = run.wait()
    assert kind == "failed"
    assert "descriptors.kind" in message and "'bogus'" in message
    assert run.worker.traceback is None  # an SPFCError is a message, not a bug


def test_cancel_before_the_child_has_started(qapp) -> None:
    full, parts, gts = _small_problem()
    run = _Run(MatchWorker(full, parts, fast_test_config(), gts))
    run.worker.cancel()
    t0 = time.monotonic()
    kind, _ = run.wait(30)
    assert kind == "cancelled"
    # the child stopped at its first check: no solver or refinement iteration ran (the time
    # depends on the child's start-up, about 1 s idle and several seconds on a loaded box)
    stages = {s.stage for s in run.snapshots()}
    assert not stages & {"q-step", "z-step", "solver", "zoomout", "done"}, stages
    assert run.done_at[0] - t0 < 30


def test_a_child_that_ignores_cancel_is_killed(qapp) -> None:
    full, parts, gts = _small_problem()
    worker = MatchWorker(
        full, parts, fast_test_config(), gts, child_setup=functools.partial(time.sleep, 120)
    )
    run = _Run(worker)
    _wait(lambda: worker.child_info.get("pid"), 60, "the child to start")
    t0 = time.monotonic()
    worker.cancel()
    kind, _ = run.wait(30)
    assert kind == "cancelled"
    assert run.done_at[0] - t0 < CANCEL_KILL_S + 1.5
    assert _process_gone(worker.child_info["pid"])


def test_snapshot_throttle_keeps_the_last_of_each_stage() -> None:
    from spfc_core.progress import Snapshot

    sent: list = []
    throttle = SnapshotThrottle(sent.append, interval=3600)
    stream = [Snapshot("setup")]
    stream += [Snapshot("z-step", outer=1, inner=i) for i in range(1, 6)]
    stream += [Snapshot("solver", outer=1)]
    stream += [Snapshot("q-step", outer=2, inner=i) for i in range(1, 4)]
    stream += [Snapshot("z-step", outer=2, inner=i) for i in range(1, 4)]
    stream += [Snapshot("zoomout", outer=i) for i in range(3)] + [Snapshot("done")]
    for snap in stream:
        throttle(snap)
    got = [(s.stage, s.outer, s.inner) for s in sent]
    assert got == [
        ("setup", 0, 0),
        ("z-step", 1, 1),  # first: the interval had passed
        ("z-step", 1, 5),  # the last of the outer iteration, before "solver"
        ("solver", 1, 0),
        ("q-step", 2, 3),
        ("z-step", 2, 3),
        ("zoomout", 0, 0),
        ("zoomout", 1, 0),
        ("zoomout", 2, 0),
        ("done", 0, 0),
    ]
