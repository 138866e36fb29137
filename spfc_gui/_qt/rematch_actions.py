""" "Match again" for one part: Run ▸ Match again ▸ <part>, and the context menu of a part
view's title. The re-match runs in the solver child process like a match
(:mod:`spfc_gui.rematch_run`); its frames are appended to the timeline after the earlier
run's, and only that part's result, IoU and confidence change."""

from __future__ import annotations

from typing import TYPE_CHECKING

from PySide6.QtCore import QPoint, Qt
from PySide6.QtWidgets import QLabel, QMenu

from spfc_core import InputError

from ..rematch_run import rematch_entry
from .views import ShapeView

if TYPE_CHECKING:
    from .main_window import MainWindow

MENU_TEXT = "Match &again"


def can_rematch(w: MainWindow) -> bool:
    """A result exists and no run is on."""
    return w.model.result is not None and not w.is_running


def start_rematch(w: MainWindow, index: int) -> bool:
    """Re-match part ``index`` alone in the solver child, the other parts fixed; False when it
    cannot start (no result, a run on, or a problem the re-match refuses: a message says why)."""
    from spfc_core.pipeline import check_problem
    from spfc_core.rematch import check_rematch

    from .main_window import LIVE_INTERVAL_MS
    from .worker import STARTING_MESSAGE

    if w.runner.thread is None and w.runner.steps.busy:
        w.runner.steps.run_all()  # the previous run is still being shown: finish that
    if w.is_running:
        return False
    result, full, parts = w.model.result, w.model.full, list(w.model.parts)
    if result is None or full is None:
        w.show_error("Cannot match again", "run Match first: a part is re-matched from a result")
        return False
    try:
        config = w.params.config()
        check_problem(full, parts, config)
        check_rematch(full, parts, result, index, config)
    except InputError as exc:
        w.show_error("Cannot match again", str(exc))
        return False
    entry = rematch_entry(index, result, w.model.evaluation)
    w.runner.start(
        full,
        parts,
        config,
        w.model.gts,
        w.app_model.pins.for_match(),
        hints=w.app_model.region_hints.for_match(),
        rematch=entry,
    )
    w._set_running(True)
    w.run_panel.set_progress(None, STARTING_MESSAGE, f"re-matching {parts[index].name}…")
    w._live_timer.setInterval(LIVE_INTERVAL_MS)
    w._live_timer.start()
    w.run_started.emit()
    return True


def _fill_menu(w: MainWindow, menu: QMenu) -> None:
    menu.clear()
    enabled = can_rematch(w)
    for i, name in enumerate(w.model.part_names):
        action = menu.addAction(name, lambda i=i: start_rematch(w, i))
        action.setEnabled(enabled)
    if not w.model.part_names:
        menu.addAction("no parts loaded").setEnabled(False)


def _part_title_menu(w: MainWindow, pos: QPoint) -> None:
    """Right-click on a part view's title (the 3D area keeps its right-click picking)."""
    grid = w.parts_grid
    child = grid.childAt(pos)
    if not isinstance(child, QLabel):
        return
    view = child.parent()
    if not isinstance(view, ShapeView) or view not in grid.views:
        return
    index = grid.views.index(view)
    menu = QMenu(grid)
    action = menu.addAction(
        f"Match again: {w.model.part_names[index]}", lambda: start_rematch(w, index)
    )
    action.setEnabled(can_rematch(w))
    menu.exec(grid.mapToGlobal(pos))


def install(w: MainWindow) -> None:
    """Add Run ▸ Match again and the part titles' context menu to the window
    (``w.rematch_menu``)."""
    w.rematch_menu = w.run_menu.addMenu(MENU_TEXT)
    w.rematch_menu.setToolTipsVisible(True)
    w.rematch_menu.aboutToShow.connect(lambda: _fill_menu(w, w.rematch_menu))
    w.run_menu.insertMenu(w.action_cancel, w.rematch_menu)
    w.parts_grid.setContextMenuPolicy(Qt.ContextMenuPolicy.CustomContextMenu)
    w.parts_grid.customContextMenuRequested.connect(lambda pos: _part_title_menu(w, pos))


__all__ = ["MENU_TEXT", "can_rematch", "install", "start_rematch"]
