"""Pins in the app window (pytest-qt): pin mode, placing on a part then the full shape,
numbered markers in both views, delete, undo/redo, and the run getting the pins."""

from __future__ import annotations

import pytest

from spfc_core.pins import Pin

pytestmark = [pytest.mark.timeout(180), pytest.mark.usefixtures("private_settings")]


@pytest.fixture
def window(small_window):
    return small_window


def test_place_delete_undo_pins_with_markers(window):
    pins = window.app_model.pins
    part_view, other_view = window.parts_grid.views
    window._on_pick(part_view, 2)  # pin mode off: an ordinary pick
    assert len(pins.pins) == 0 and window.last_pick is not None
    window.action_pin_mode.setChecked(True)
    window._on_pick(part_view, 2)
    assert pins.waiting == (0, 2) and part_view.marked_vertex == 2
    assert "now pick its match" in window.statusBar().currentMessage()
    window._on_pick(window.full_view, 7)
    window._on_pick(other_view, 1)
    window._on_pick(window.full_view, 30)
    assert pins.for_match() == [Pin(0, 2, 7), Pin(1, 1, 30)]
    assert window.full_view.pins_shown == [(1, 7), (2, 30)]
    assert part_view.pins_shown == [(1, 2)] and other_view.pins_shown == [(2, 1)]
    window._on_pick(other_view, 3)
    window._on_pick(window.full_view, 7)  # already pinned by part 0: refused, nothing changes
    assert "already pinned" in window.statusBar().currentMessage()
    assert len(pins.pins) == 2
    window.action_delete_pin.trigger()
    assert window.full_view.pins_shown == [(1, 7)] and other_view.pins_shown == []
    window.action_undo_pin.trigger()
    assert window.full_view.pins_shown == [(1, 7), (2, 30)]
    window.action_redo_pin.trigger()
    assert pins.for_match() == [Pin(0, 2, 7)]
    window.action_clear_pins.trigger()
    assert window.full_view.pins_shown == [] and part_view.pins_shown == []


def test_match_gets_the_pins(window, monkeypatch):
    seen = {}

    def fake_start(full, parts, config, gts, pins=(), **_):
        seen.update(pins=pins)

    monkeypatch.setattr(window.runner, "start", fake_start)
    monkeypatch.setattr(window, "_set_running", lambda on: None)
    monkeypatch.setattr(window, "show_error", lambda *a: pytest.fail(f"error dialog: {a}"))
    # the icosphere's caps are too small for the default k; the size check is not tested here
    monkeypatch.setattr("spfc_core.pipeline.check_problem", lambda *a, **k: None)
    window.action_pin_mode.setChecked(True)
    window._on_pick(window.parts_grid.views[0], 2)
    window._on_pick(window.full_view, 7)
    assert window.start_match()
    assert seen["pins"] == [Pin(0, 2, 7)]
    window._live_timer.stop()


def test_new_problem_forgets_the_pins(window):
    window.action_pin_mode.setChecked(True)
    window._on_pick(window.parts_grid.views[0], 2)
    window._on_pick(window.full_view, 7)
    window.model.set_problem(window.model.full, list(window.model.parts)[:1])
    assert len(window.app_model.pins.pins) == 0 and not window.app_model.pins.can_undo
