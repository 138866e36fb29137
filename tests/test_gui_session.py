"""Session files in the app: save / open round trip, refused sessions, the automation flags."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtGui import QImage
from PySide6.QtWidgets import QMessageBox

from spfc_core import load_mesh
from spfc_core.datasets import GroundTruth
from spfc_core.evaluate import THRESHOLDS
from spfc_core.pipeline import MatchResult, PartResult, fast_test_config
from spfc_core.progress import Snapshot
from spfc_core.session import Session, read_session, write_session
from spfc_gui._qt.main_window import MainWindow
from spfc_gui._qt.params import SETTINGS_ENV
from spfc_gui.app import find_demo
from spfc_gui.components import AppModel
from spfc_gui.components.session import apply_session, save_session
from spfc_gui.solver_process import evaluate_result

from .meshgen import icosphere, write_off
from .test_gui_basic import PNG_MAGIC, _assert_not_blank, _to_array

pytestmark = [pytest.mark.timeout(600), pytest.mark.usefixtures("private_settings")]


@pytest.fixture
def dialogs(monkeypatch: pytest.MonkeyPatch) -> dict[str, list]:
    """Record message boxes; ``answer`` is what ``question`` returns."""
    seen: dict[str, list] = {"critical": [], "information": [], "question": [], "answer": [None]}

    def record(kind):
        def box(parent, title, text, *args, **kwargs):
            seen[kind].append((title, text))
            return seen["answer"][0] if kind == "question" else QMessageBox.StandardButton.Ok

        return staticmethod(box)

    for kind in ("critical", "information", "question"):
        monkeypatch.setattr(QMessageBox, kind, record(kind))
    return seen


def _problem_files(folder: Path) -> tuple[Path, list[Path], list[np.ndarray]]:
    """An icosphere and two caps as OFF files; the caps' ground truth."""
    full = icosphere(3)
    z = full.vertices[:, 2]
    out, kept = [], []
    for name, mask in (("cap0", z > 0.3), ("cap1", z < -0.4)):
        part, k = full.submesh(mask, name=name)
        write_off(folder / f"{name}.off", part.vertices, part.faces)
        out.append(folder / f"{name}.off")
        kept.append(k)
    write_off(folder / "full.off", full.vertices, full.faces)
    return folder / "full.off", out, kept


def _finished_app(folder: Path) -> AppModel:
    """An app model holding a finished, evaluated run with a few timeline frames (no solver:
    the result is made up, the evaluation is the real one)."""
    full_path, part_paths, kept = _problem_files(folder)
    full = load_mesh(full_path)
    parts = [load_mesh(p) for p in part_paths]
    n = full.n_vertices
    results, etas = [], [np.full(n, 0.2, np.float32)]
    for part, k in zip(parts, kept, strict=True):
        eta = np.zeros(n, np.float32)
        eta[k[: len(k) * 3 // 4]] = 0.9  # a region a bit too small: FN on the shape
        p2p = np.roll(k, 2).astype(np.int64)  # a map a bit off: visible errors
        results.append(
            PartResult(part.name, p2p, k.astype(np.int64), eta, np.eye(4), np.eye(4)[:, :3], 3)
        )
        etas.append(eta)
    etas = np.vstack(etas)
    result = MatchResult(
        parts=results,
        eta_null=etas[0],
        labels=np.argmax(etas, axis=0).astype(np.int64),
        timings={"total": 1.0, "solver": 0.5, "refine": 0.5},
        config=fast_test_config(),
    )
    gts = [GroundTruth(k, source=str(folder / f"cap{i}.map")) for i, k in enumerate(kept)]
    app = AppModel()
    app.problem.set_problem(full, parts)
    for i, gt in enumerate(gts):
        app.problem.set_ground_truth(i, gt, gt.source)
    app.run.start(fast_test_config())
    for t in np.linspace(0, 1, 5):
        app.run.record(Snapshot(stage="z-step", outer=1, inner=int(10 * t), eta=etas * t))
    app.run.record(
        Snapshot(stage="zoomout", k_part=6, k_full=6, p2p=[r.p2p_solver for r in results])
    )
    app.run.record(Snapshot(stage="done", p2p=result.p2p))
    app.run.conclude("finished")
    app.run.end()
    evaluation, report = evaluate_result(full, parts, result, gts)
    app.problem.set_result(result, evaluation, np.asarray(THRESHOLDS), report)
    app.run.set_position(3)
    return app


def _window(qtbot, app: AppModel | None = None) -> MainWindow:
    window = MainWindow(app)
    qtbot.addWidget(window)
    window.show()
    qtbot.waitExposed(window)
    return window


def _table(window: MainWindow) -> list[list[str]]:
    t = window.iou_table
    return [
        [window.iou_table.cell_text(r, c) for c in range(t.columnCount())]
        for r in range(t.rowCount())
    ]


def _colours(window: MainWindow) -> list[np.ndarray]:
    return [np.array(v.mesh.point_data["rgb"]) for v in window.shape_views if v.mode == "rgb"]


# ---- Qt-free -------------------------------------------------------------------------------


def test_app_model_round_trip(tmp_path: Path) -> None:
    app = _finished_app(tmp_path)
    app.display.set_overlay("error")
    app.pins.restore(np.array([[0, 1, 2], [1, 0, 7]]))
    assert app.unsaved
    save_session(app, tmp_path / "a.spfc", fast_test_config())
    assert not app.unsaved
    back = AppModel()
    assert apply_session(back, read_session(tmp_path / "a.spfc")) == []
    a, b = app.problem, back.problem
    assert b.part_names == a.part_names and b.gt_paths == a.gt_paths
    for ra, rb in zip(a.result.parts, b.result.parts, strict=True):
        np.testing.assert_array_equal(ra.p2p, rb.p2p)
        np.testing.assert_array_equal(ra.eta, rb.eta)
    for ea, eb in zip(a.evaluation, b.evaluation, strict=True):
        assert ea.iou == eb.iou
        np.testing.assert_array_equal(ea.errors, eb.errors)
        np.testing.assert_array_equal(ea.gt_mask, eb.gt_mask)
        np.testing.assert_array_equal(ea.pred_mask, eb.pred_mask)
    assert b.report == a.report
    assert len(back.run.history) == len(app.run.history) == 7
    assert back.run.position == 3
    for fa, fb in zip(app.run.history.frames, back.run.history.frames, strict=True):
        assert (fa.stage, fa.label, fa.eta_ref) == (fb.stage, fb.label, fb.eta_ref)
    assert back.display.to_dict() == app.display.to_dict()
    np.testing.assert_array_equal(back.pins.as_array(), [[0, 1, 2], [1, 0, 7]])
    assert [m.number for m in back.pins.markers()] == [1, 2]
    assert not back.unsaved


def test_pins_that_do_not_fit_refuse_the_session_before_anything_changes(tmp_path) -> None:
    from spfc_core.pins import PinError

    app = _finished_app(tmp_path)
    save_session(app, tmp_path / "a.spfc", fast_test_config())
    session = read_session(tmp_path / "a.spfc")
    session.pins = np.array([[0, 1, 2], [0, 1, 3]])  # the same part vertex pinned twice
    (tmp_path / "other").mkdir()
    other = _finished_app(tmp_path / "other")
    before = other.problem.result
    with pytest.raises(PinError, match="a.spfc"):
        apply_session(other, session, tmp_path / "a.spfc")
    assert other.problem.result is before and other.pins.as_array() is None


def test_saving_during_a_run_is_refused(tmp_path: Path) -> None:
    app = _finished_app(tmp_path)
    app.run.start(fast_test_config())
    with pytest.raises(ValueError, match="running"):
        save_session(app, tmp_path / "x.spfc")
    assert not (tmp_path / "x.spfc").exists()


def test_a_session_without_timeline_shows_the_final_result(tmp_path: Path) -> None:
    app = _finished_app(tmp_path)
    from spfc_gui.components.session import session_of

    write_session(tmp_path / "t.spfc", session_of(app), timeline_limit=10)
    back = AppModel()
    messages = apply_session(back, read_session(tmp_path / "t.spfc"))
    assert any("timeline left out" in m for m in messages)
    assert [f.label for f in back.run.history.frames] == ["final η", "final result"]


# ---- the window ----------------------------------------------------------------------------


def test_save_open_round_trip_shows_the_same_result(qtbot, tmp_path, dialogs) -> None:
    original = _window(qtbot, _finished_app(tmp_path))
    original.set_overlay("timeline")
    original.show_frame(3)
    path = tmp_path / "round.spfc"
    assert original.save_session(path) == path
    assert not original.app_model.unsaved
    before_table, before_colours = _table(original), _colours(original)
    assert len(before_table) == 4  # two parts, pooled, mean

    reopened = _window(qtbot)
    started = []
    reopened.run_started.connect(lambda: started.append(1))
    assert reopened.open_session(path)
    assert dialogs["critical"] == [] and started == []  # nothing runs again
    assert reopened.runner.worker is None
    m = reopened.model
    assert m.full.n_vertices == original.model.full.n_vertices and m.is_evaluated
    np.testing.assert_array_equal(m.result.etas, original.model.result.etas)
    # timeline at the saved frame, enabled, the same label
    assert reopened.timeline.count == len(original.history) == 7
    assert reopened.timeline.index == 3 and reopened.timeline.slider.isEnabled()
    assert reopened.timeline.label.text() == original.timeline.label.text()
    # the views show the same frame, the table the same numbers
    after_colours = _colours(reopened)
    assert len(after_colours) == len(before_colours) == 3
    for a, b in zip(before_colours, after_colours, strict=True):
        np.testing.assert_array_equal(a, b)
    assert _table(reopened) == before_table
    # the inspection modes work on the reopened result
    reopened.set_overlay("tpfpfn")
    original.set_overlay("tpfpfn")
    np.testing.assert_array_equal(_colours(reopened)[0], _colours(original)[0])
    # the last frame is the final result; replaying it equals the original's
    reopened.show_frame(6)
    original.show_frame(6)
    for a, b in zip(_colours(original), _colours(reopened), strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_session_with_a_changed_mesh_is_refused(qtbot, tmp_path, dialogs) -> None:
    app = _finished_app(tmp_path)
    from spfc_gui.components.session import session_of

    path = tmp_path / "ref.spfc"
    write_session(path, session_of(app), mesh_mode="reference")
    changed = tmp_path / "cap1.off"
    part = app.problem.parts[1]
    write_off(changed, part.vertices * 1.01, part.faces)
    window = _window(qtbot)
    assert not window.open_session(path)
    ((title, text),) = dialogs["critical"]
    assert title == "Cannot open session"
    assert str(changed) in text and "changed since the session was saved" in text
    assert window.model.result is None and window.model.full is None
    assert window.iou_table.rowCount() == 0 and not window.timeline.slider.isEnabled()
    assert window.full_view.mesh is None and window.parts_grid.views == []


def test_a_refused_session_leaves_the_open_problem_alone(qtbot, tmp_path, dialogs) -> None:
    window = _window(qtbot, _finished_app(tmp_path))
    window.app_model.saved()
    shown = window.model.result
    bad = tmp_path / "bad.spfc"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    assert not window.open_session(bad)
    assert (
        "not a readable zip" in dialogs["critical"][0][1] and str(bad) in dialogs["critical"][0][1]
    )
    assert window.model.result is shown and window.timeline.count == 7


def test_opening_over_an_unsaved_result_asks_first(qtbot, tmp_path, dialogs) -> None:
    app = _finished_app(tmp_path)
    save_session(app, tmp_path / "other.spfc")
    window = _window(qtbot, _finished_app(tmp_path))
    assert window.app_model.unsaved
    dialogs["answer"][0] = QMessageBox.StandardButton.No
    assert not window.open_session(tmp_path / "other.spfc")
    assert dialogs["question"] and window.app_model.unsaved
    dialogs["answer"][0] = QMessageBox.StandardButton.Yes
    assert window.open_session(tmp_path / "other.spfc")


def test_a_failed_save_keeps_the_earlier_file(qtbot, tmp_path, dialogs, monkeypatch) -> None:
    window = _window(qtbot, _finished_app(tmp_path))
    path = tmp_path / "keep.spfc"
    assert window.save_session(path)
    before = path.read_bytes()
    from spfc_core import session as session_module

    def full_disk(arr):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(session_module, "npy_bytes", full_disk)
    assert window.save_session(path) is None
    assert "No space left" in dialogs["critical"][0][1]
    assert path.read_bytes() == before and window.app_model.unsaved is False
    assert sorted(p.name for p in tmp_path.glob("*.spfc*")) == ["keep.spfc"]


def test_file_menu_has_the_session_actions(qtbot) -> None:
    window = _window(qtbot)
    texts = [a.text() for a in window.file_menu.actions()]
    assert "Open se&ssion…" in texts and "Sa&ve session…" in texts
    assert window.action_save_session.shortcut().toString() == "Ctrl+S"
    assert window.action_open_session.shortcut().toString() == "Ctrl+Alt+O"


# ---- automation flags (subprocesses) -------------------------------------------------------


def _app(*args: str, env: dict, timeout: int = 400) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "spfc_gui.app", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


@pytest.mark.gui
def test_cli_demo_auto_match_save_session_then_reopen_screenshot(tmp_path) -> None:
    try:
        find_demo()
    except FileNotFoundError as exc:
        pytest.skip(f"demo assets missing: {exc}")
    config = tmp_path / "fast.json"
    config.write_text(fast_test_config().to_json())
    env = dict(os.environ, **{SETTINGS_ENV: str(tmp_path / "s.ini")})
    target = tmp_path / "demo.spfc"
    proc = _app(
        "--demo",
        "--auto-match",
        "--config",
        str(config),
        "--save-session",
        str(target),
        "--quit",
        env=env,
    )
    assert proc.returncode == 0, proc.stderr
    session: Session = read_session(target)
    assert session.result is not None and len(session.parts) == 3
    assert session.timeline and session.report is not None
    shot = tmp_path / "reopened.png"
    proc = _app(str(target), "--screenshot", str(shot), "--quit", env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert shot.read_bytes()[:8] == PNG_MAGIC
    _assert_not_blank(_to_array(QImage(str(shot))), "reopened session screenshot")


def test_cli_refuses_a_hostile_session(tmp_path) -> None:
    bad = tmp_path / "bad.spfc"
    bad.write_bytes(b"\x00" * 100)
    env = dict(os.environ, **{SETTINGS_ENV: str(tmp_path / "s.ini")})
    proc = _app(str(bad), "--quit", env=env, timeout=120)
    assert proc.returncode == 2
    assert str(bad) in proc.stderr and "Traceback" not in proc.stderr


def test_a_problem_without_result_round_trips(tmp_path: Path) -> None:
    app = _finished_app(tmp_path)
    app.problem.clear_result()
    save_session(app, tmp_path / "p.spfc", fast_test_config())
    back = AppModel()
    apply_session(back, read_session(tmp_path / "p.spfc"))
    assert back.problem.result is None and len(back.run.history) == 0
    assert back.problem.has_ground_truth and back.problem.n_parts == 2


def test_a_dropped_session_file_is_opened(qtbot, tmp_path, dialogs) -> None:
    save_session(_finished_app(tmp_path), tmp_path / "drop.spfc")
    window = _window(qtbot)
    assert window.handle_dropped([str(tmp_path / "drop.spfc")])
    assert window.model.result is not None and window.timeline.count == 7


def test_cli_save_referenced_session_then_refuse_it_when_a_mesh_changed(tmp_path) -> None:
    full, parts, _ = _problem_files(tmp_path)
    env = dict(os.environ, **{SETTINGS_ENV: str(tmp_path / "s.ini")})
    target = tmp_path / "ref.spfc"
    proc = _app(
        str(full),
        *map(str, parts),
        "--save-session",
        str(target),
        "--session-meshes",
        "reference",
        "--quit",
        env=env,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert read_session(target).parts[1].source == str(parts[1].resolve())
    shape = load_mesh(parts[1])
    write_off(parts[1], shape.vertices + 0.01, shape.faces)
    proc = _app(str(target), "--quit", env=env, timeout=120)
    assert proc.returncode == 2
    assert str(parts[1].resolve()) in proc.stderr and "changed" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_closing_with_an_unsaved_result_asks_first(qtbot, tmp_path, dialogs) -> None:
    window = _window(qtbot, _finished_app(tmp_path))
    window.ask_before_discarding = True  # as spfc-gui sets it
    dialogs["answer"][0] = QMessageBox.StandardButton.No
    assert not window.close()
    assert dialogs["question"][0][0] == "Quit without saving?" and window.isVisible()
    assert window.save_session(tmp_path / "kept.spfc")
    assert window.close()  # saved: no second question
    assert len(dialogs["question"]) == 1
    other = _window(qtbot, _finished_app(tmp_path))
    other.ask_before_discarding = True
    dialogs["answer"][0] = QMessageBox.StandardButton.Yes
    assert other.close() and len(dialogs["question"]) == 2


def test_loading_shapes_over_an_unsaved_result_asks_first(qtbot, tmp_path, dialogs) -> None:
    app = _finished_app(tmp_path)
    window = _window(qtbot, app)
    window.ask_before_discarding = True  # as spfc-gui sets it
    mesh = tmp_path / "other.off"
    sphere = icosphere(2)
    write_off(mesh, sphere.vertices, sphere.faces)
    dialogs["answer"][0] = QMessageBox.StandardButton.No
    assert not window.open_full(mesh)
    assert dialogs["question"][-1][0] == "Discard the result?"
    assert app.problem.result is not None  # kept
    dialogs["answer"][0] = QMessageBox.StandardButton.Yes
    assert window.open_full(mesh)
    assert app.problem.result is None
