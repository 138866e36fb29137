"""Region hints in the app window (pytest-qt): the Hints menu, painting on the full view by
right-click and by a left-button drag, the overlay in the part's colour, clearing one part's
hint and all, undo, and the run getting the hints."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtCore import QPoint, Qt
from PySide6.QtTest import QTest

from spfc_gui._qt.hints_tool import HINTS_ACTOR
from spfc_gui.components.hints import BRUSH_RADII

pytestmark = [pytest.mark.timeout(180), pytest.mark.usefixtures("private_settings")]


@pytest.fixture
def window(small_window):
    return small_window


def _target(window, text: str):
    return next(a for a in window.hints_tool.target_group.actions() if a.text() == text)


def test_paint_clear_and_undo_hints_with_the_overlay(window):
    tool, hints = window.hints_tool, window.app_model.region_hints
    z = window.model.full.vertices[:, 2]
    top, bottom = int(np.argmax(z)), int(np.argmin(z))
    assert [a.text() for a in tool.target_group.actions()] == [
        "part_0 is here",
        "part_1 is here",
        "No part here",
    ]
    window._on_pick(window.full_view, top)  # brush off: an ordinary pick
    assert hints.count == 0 and window.last_pick is not None
    tool.action_brush.setChecked(True)
    tool.size_actions["large"].trigger()
    assert hints.radius == BRUSH_RADII["large"]
    window._on_pick(window.full_view, top)  # right-click: one dab for part_0
    first = set(np.flatnonzero(hints.here[0]))
    assert top in first and len(first) > 1
    _target(window, "No part here").trigger()
    window._on_pick(window.full_view, bottom)
    verts, targets = tool.shown
    assert set(verts[targets == 0]) == first and bottom in set(verts[targets == -1])
    assert HINTS_ACTOR in window.full_view.plotter.actors
    _target(window, "part_1 is here").trigger()
    tool.action_clear_target.trigger()  # part_1 has no hint: nothing changes
    _target(window, "part_0 is here").trigger()
    tool.action_clear_target.trigger()
    assert not hints.here[0].any() and hints.none.any()
    tool.action_undo.trigger()
    assert set(np.flatnonzero(hints.here[0])) == first
    tool.action_clear_all.trigger()
    assert hints.count == 0 and len(tool.shown[0]) == 0
    assert HINTS_ACTOR not in window.full_view.plotter.actors
    tool.action_undo.trigger()
    assert hints.count == len(verts)


def test_left_drag_paints_and_keeps_the_camera(window, qtbot):
    tool, hints = window.hints_tool, window.app_model.region_hints
    tool.action_brush.setChecked(True)
    widget = window.full_view.plotter.interactor
    camera = window.full_view.camera.position
    centre = QPoint(widget.width() // 2, widget.height() // 2)
    assert tool.vertex_at(centre.x(), centre.y()) is not None  # the sphere fills the middle
    assert tool.vertex_at(2, 2) is None  # a corner is background
    QTest.mousePress(widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, centre)
    for dx in range(0, 60, 10):
        QTest.mouseMove(widget, centre + QPoint(dx, 0))
    QTest.mouseRelease(
        widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, centre + QPoint(60, 0)
    )
    painted = hints.counts()[0]
    assert painted > 0
    assert window.full_view.camera.position == camera
    hints.undo()  # the drag was one stroke
    assert hints.count == 0


def test_match_gets_the_hints(window, monkeypatch):
    seen = {}

    def fake_start(full, parts, config, gts, pins=(), hints=()):
        seen.update(hints=hints)

    monkeypatch.setattr(window.runner, "start", fake_start)
    monkeypatch.setattr(window, "_set_running", lambda on: None)
    monkeypatch.setattr(window, "show_error", lambda *a: pytest.fail(f"error dialog: {a}"))
    monkeypatch.setattr("spfc_core.pipeline.check_problem", lambda *a, **k: None)
    window.hints_tool.action_brush.setChecked(True)
    top = int(np.argmax(window.model.full.vertices[:, 2]))
    window._on_pick(window.full_view, top)
    assert window.start_match()
    assert seen["hints"] == window.app_model.region_hints.for_match() and seen["hints"]


def test_a_saved_session_reopens_with_the_hints_shown(window, tmp_path, monkeypatch):
    monkeypatch.setattr(window, "show_error", lambda *a: pytest.fail(f"error dialog: {a}"))
    tool, hints = window.hints_tool, window.app_model.region_hints
    tool.action_brush.setChecked(True)
    tool.size_actions["large"].trigger()
    window._on_pick(window.full_view, int(np.argmax(window.model.full.vertices[:, 2])))
    _target(window, "No part here").trigger()
    window._on_pick(window.full_view, int(np.argmin(window.model.full.vertices[:, 0])))
    shown = [a.copy() for a in tool.shown]
    path = tmp_path / "hints.spfc"
    assert window.save_session(path) == path
    tool.action_clear_all.trigger()
    assert len(tool.shown[0]) == 0
    assert window.open_session(path)
    np.testing.assert_array_equal(tool.shown[0], shown[0])
    np.testing.assert_array_equal(tool.shown[1], shown[1])
    assert HINTS_ACTOR in window.full_view.plotter.actors and not hints.can_undo


def test_brush_and_pin_mode_exclude_each_other(window):
    tool = window.hints_tool
    tool.action_brush.setChecked(True)
    window.action_pin_mode.setChecked(True)
    assert not tool.brushing
    tool.action_brush.setChecked(True)
    assert not window.action_pin_mode.isChecked()
