"""The app's "Match again" of one part (pytest-qt, a real solver child) and moving pins.

A bent capsule and its bottom and top pieces with ground truth, matched once with
``fast_test_config``; then the bottom is matched again: the top's result and IoU stay
bit-identical, the timeline keeps the first run's frames and appends the re-match's, the
table shows the new IoU, and a cancelled re-match leaves everything as it was. Pins: a pick on
a pin's marker selects it, the next pick moves it, Undo puts it back.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from PySide6.QtCore import QSettings
from PySide6.QtWidgets import QApplication

from spfc_core.datasets import GroundTruth
from spfc_core.pins import Pin
from spfc_core.pipeline import fast_test_config
from spfc_gui._qt.inspection import COLUMNS
from spfc_gui._qt.main_window import MainWindow
from spfc_gui.components import ProblemModel

from .test_bench import capsule

pytestmark = [pytest.mark.timeout(600), pytest.mark.usefixtures("private_settings")]

RUN_TIMEOUT_S = 300


def _wait_end(window: MainWindow, outcomes: list[str], n: int) -> None:
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while len(outcomes) < n:
        assert time.monotonic() < deadline, "the run did not end"
        QApplication.processEvents()
        time.sleep(0.01)


@pytest.fixture(scope="module")
def matched(qapp, tmp_path_factory):
    """A window after one finished match of the capsule problem (shared by the module)."""
    full = capsule(bend=0.6)
    bottom, ib = full.submesh(full.vertices[:, 2] < -0.3, name="bottom")
    top, it = full.submesh(full.vertices[:, 2] > 0.3, name="top")
    model = ProblemModel()
    model.set_problem(full, [bottom, top])
    for i, ids in enumerate((ib, it)):
        model.set_ground_truth(i, GroundTruth.from_map(np.asarray(ids)))
    tmp = tmp_path_factory.mktemp("rematch")
    settings = QSettings(str(tmp / "settings.ini"), QSettings.Format.IniFormat)
    window = MainWindow(model, settings=settings, base_config=fast_test_config())
    errors: list = []
    window.show_error = lambda title, msg: errors.append((title, msg))
    outcomes: list[str] = []
    window.run_ended.connect(outcomes.append)
    window.show()
    assert window.start_match()
    _wait_end(window, outcomes, 1)
    assert outcomes == ["finished"], errors
    assert window.model.result.warm_start is not None  # the child kept it for a re-match
    yield window, outcomes, errors
    window.close()


def _labels(history) -> list[str]:
    return [f.label for f in history.frames]


def test_menu_lists_the_parts_enabled_with_a_result(matched):
    window, _, _ = matched
    window.rematch_menu.aboutToShow.emit()
    actions = window.rematch_menu.actions()
    assert [a.text() for a in actions] == ["bottom", "top"]
    assert all(a.isEnabled() for a in actions)


def test_rematch_runs_in_the_spare_child_spawned_after_the_run(matched):
    window, outcomes, errors = matched
    spare = window.runner._spare
    assert spare is not None and spare.is_spare  # spawned when the match finished
    n = len(outcomes)
    assert window.start_rematch(1)
    info = window.worker.child_info  # filled in place by the worker thread
    _wait_end(window, outcomes, n + 1)
    assert outcomes[-1] == "finished", errors
    assert info["pid"] == spare.pid and info["gui_modules"] == []
    assert window.runner._spare is not None and window.runner._spare.pid != spare.pid


def test_cancelled_rematch_leaves_result_and_timeline(matched):
    window, outcomes, errors = matched
    result, labels = window.model.result, _labels(window.history)
    n = len(outcomes)
    assert window.start_rematch(0)
    assert window.is_running and not window.action_match.isEnabled()
    window.rematch_menu.aboutToShow.emit()
    assert not any(a.isEnabled() for a in window.rematch_menu.actions())
    window.cancel_match()
    _wait_end(window, outcomes, n + 1)
    assert outcomes[-1] == "cancelled", errors
    assert window.model.result is result
    assert _labels(window.history) == labels


def test_rematch_changes_only_that_part_and_appends_to_the_timeline(matched):
    window, outcomes, errors = matched
    before, evaluation = window.model.result, list(window.model.evaluation)
    labels = _labels(window.history)
    n = len(outcomes)
    assert window.start_rematch(0)
    _wait_end(window, outcomes, n + 1)
    assert outcomes[-1] == "finished", errors
    after, new_eval = window.model.result, window.model.evaluation
    assert after is not before
    top0, top1 = before.parts[1], after.parts[1]
    for field in ("p2p", "p2p_solver", "eta", "C", "Q"):
        assert np.array_equal(getattr(top0, field), getattr(top1, field))
    assert top1.confidence == top0.confidence
    assert new_eval[1].iou == evaluation[1].iou
    assert np.array_equal(new_eval[1].errors, evaluation[1].errors)
    assert np.array_equal(new_eval[0].pred_mask, after.parts[0].eta > 0.5)
    # the table shows the re-matched part's IoU
    col = COLUMNS.index("IoU")
    assert window.iou_table.item(0, col).text() == f"{new_eval[0].iou:.3f}"
    # the timeline: the first run's frames, then the re-match's
    now = _labels(window.history)
    assert now[: len(labels)] == labels and len(now) > len(labels)
    assert all(lb.startswith("re-match bottom · ") for lb in now[len(labels) :])
    assert now[-1] == "re-match bottom · final result"
    assert window.timeline.index == len(now) - 1
    window.show_frame(len(labels) - 1)  # scrub back to the earlier run's result
    assert window.timeline.label.text() == f"{len(labels)} / {len(now)} · {labels[-1]}"
    assert labels[-1].endswith("final result") and "re-match bottom" not in labels[-1]


def test_rematch_uses_the_sessions_region_hints(matched):
    window, outcomes, errors = matched
    full = window.model.full
    ids = np.asarray(window.model.gts[0].vertex_map)
    small = ids[full.mass[ids] < np.median(full.mass[ids])][::8]  # fits in the part's area
    here = np.zeros((2, full.n_vertices), dtype=bool)
    here[0, small] = True
    window.app_model.region_hints.restore(here, None)
    try:
        n = len(outcomes)
        assert window.start_rematch(0)
        _wait_end(window, outcomes, n + 1)
        assert outcomes[-1] == "finished", errors
        result = window.model.result
        assert sorted(h.full_vertex for h in result.hints if h.part == 0) == sorted(
            int(v) for v in full.to_file_index(small)
        )
        assert np.all(result.parts[0].eta[small] > 0.5)  # the hint holds the region there
    finally:
        window.app_model.region_hints.restore(None, None)


# ---- moving pins -----------------------------------------------------------------------------


@pytest.fixture
def window(small_window):
    return small_window


def test_select_a_pin_and_move_it_then_undo(window):
    pins = window.app_model.pins
    part_view = window.parts_grid.views[0]
    window.action_pin_mode.setChecked(True)
    window._on_pick(part_view, 2)
    window._on_pick(window.full_view, 7)
    assert pins.for_match() == [Pin(0, 2, 7)]
    window._on_pick(part_view, 2)  # on the pin's marker: selected, marked on both shapes
    assert pins.selected_index == 0 and pins.waiting is None
    assert window.full_view.marked_vertex == 7 and part_view.marked_vertex == 2
    assert "pin 1 selected" in window.statusBar().currentMessage()
    window._on_pick(window.full_view, 30)  # moves its full side
    assert pins.for_match() == [Pin(0, 2, 30)] and pins.selected_index is None
    assert window.full_view.pins_shown == [(1, 30)]
    assert "moved" in window.statusBar().currentMessage()
    window.action_undo_pin.trigger()
    assert pins.for_match() == [Pin(0, 2, 7)] and window.full_view.pins_shown == [(1, 7)]
    window._on_pick(window.full_view, 7)  # selected from the full shape's marker
    window._on_pick(part_view, 5)  # moves its part side
    assert pins.for_match() == [Pin(0, 5, 7)] and part_view.pins_shown == [(1, 5)]
    window._on_pick(part_view, 5)
    window._on_pick(part_view, 5)  # its marker again: deselected, nothing moved
    assert pins.selected_index is None and pins.for_match() == [Pin(0, 5, 7)]


def test_a_refused_move_changes_nothing_and_delete_takes_the_selected(window):
    pins = window.app_model.pins
    a, b = window.parts_grid.views
    window.action_pin_mode.setChecked(True)
    for view, v, w in ((a, 2, 7), (b, 1, 30), (a, 9, 12)):
        window._on_pick(view, v)
        window._on_pick(window.full_view, w)
    assert len(pins.pins) == 3
    window._on_pick(b, 1)  # select pin 2 (part b)
    window._on_pick(window.full_view, 7)  # onto part a's pinned full vertex: refused
    assert "already pinned" in window.statusBar().currentMessage()
    assert pins.for_match()[1] == Pin(1, 1, 30)
    window._on_pick(window.full_view, 30)  # its own marker: deselect
    window._on_pick(window.full_view, 30)  # select again
    window.action_delete_pin.trigger()
    assert pins.for_match() == [Pin(0, 2, 7), Pin(0, 9, 12)]
    window.action_pin_mode.setChecked(False)  # leaving pin mode drops a selection
    assert pins.selected_index is None
