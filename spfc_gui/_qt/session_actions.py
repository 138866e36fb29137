"""Saving and opening session files from the window (the file format is
:mod:`spfc_core.session`, the mapping to the app model :mod:`spfc_gui.components.session`)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QApplication

from spfc_core import InputError, SPFCError

from ..components import session as components_session

if TYPE_CHECKING:
    from .main_window import MainWindow

STATUS_MS = 15_000


def save_session(w: MainWindow, path: str | Path, mesh_mode: str = "embed") -> Path | None:
    """Save the problem, its result, evaluation and timeline as a session file.

    Atomic: a failed save shows why and leaves an earlier file at ``path`` as it was.
    Returns the path, or ``None`` when nothing was saved.
    """
    if w.is_running:
        w.show_error("Cannot save session", "a match is running: wait for its end")
        return None
    try:
        config = w.params.config()
    except InputError:
        config = None  # a panel value the config refuses: the result keeps its own
    QApplication.setOverrideCursor(Qt.CursorShape.WaitCursor)
    try:
        notes = components_session.save_session(w.app_model, path, config, mesh_mode=mesh_mode)
    except (SPFCError, OSError, ValueError, TypeError) as exc:
        w.show_error("Cannot save session", str(exc))
        return None
    finally:
        QApplication.restoreOverrideCursor()
    w.app_model.saved()
    w._last_dir = str(Path(path).resolve().parent)
    note = f" ({'; '.join(notes)})" if notes else ""
    w.statusBar().showMessage(f"Saved session {path}{note}", STATUS_MS)
    return Path(path)


def open_session(w: MainWindow, path: str | Path) -> bool:
    """Open a session file and show its finished match (nothing is run again).

    A damaged or hostile file, or one whose referenced mesh changed or is missing, is
    refused with a message naming the file; the window then keeps what it showed.
    """
    if not w.app_model.can_change_problem() or w.is_running:
        w.show_error("Match is running", "cancel the running match first")
        return False
    if w.app_model.unsaved and not w.confirm(
        "Discard the result?", "The current result is not saved. Open the session anyway?"
    ):
        return False
    QApplication.setOverrideCursor(Qt.CursorShape.WaitCursor)
    try:
        session = components_session.open_session(path)
        messages = components_session.apply_session(w.app_model, session, path)
    except (SPFCError, RuntimeError) as exc:
        w.show_error("Cannot open session", str(exc))
        return False
    finally:
        QApplication.restoreOverrideCursor()
    if session.config is not None:
        w.params.set_config(session.config)
    w._last_dir = str(Path(path).resolve().parent)
    show_finished_run(w)
    text = f"Opened session {path}" + (f": {'; '.join(messages)}" if messages else "")
    w.statusBar().showMessage(text, STATUS_MS)
    if messages:
        w.show_info("Session opened", "\n".join(messages))
    return True


def show_finished_run(w: MainWindow, render: bool = True) -> None:
    """The timeline and views of a finished run (an opened session's), at its position."""
    n = len(w.history)
    w.timeline.set_count(n, w.app_model.run.position)
    w.timeline.set_enabled(n > 0)
    if n:
        w.timeline.label.setText(w.app_model.run.frame_text(w.timeline.index))
    w._show_overlay()
    if render:
        w.render_all()
