"""The window's menus and the file dialogs behind them."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QFileDialog

from ..files import MESH_SUFFIXES

if TYPE_CHECKING:
    from .main_window import MainWindow

MESH_FILTER = (
    "Meshes and point clouds ("
    + " ".join(f"*{suffix}" for suffix in MESH_SUFFIXES)
    + " *.gz);;All files (*)"
)
SESSION_FILTER = "SPFC sessions (*.spfc);;All files (*)"
OPEN_SESSION_SHORTCUT = "Ctrl+Alt+O"
GT_FILTER = "Ground truth (*.map *.baryc_gt *.baryc_gt_sym *.gz);;All files (*)"


def build_menus(w: MainWindow) -> None:
    """File, View and Run menus; their actions become attributes of ``w``
    (``action_open_full``, ``action_match``...)."""
    std = QKeySequence.StandardKey

    def action(text: str, slot, shortcut=None) -> QAction:
        a = QAction(text, w)
        if shortcut is not None:
            a.setShortcut(QKeySequence(shortcut))
        a.triggered.connect(lambda _checked=False: slot())
        return a

    file_menu = w.menuBar().addMenu("&File")
    w.action_open_full = action("&Open full shape…", lambda: ask_open_full(w), std.Open)
    w.action_add_parts = action("&Add parts…", lambda: ask_add_parts(w), "Ctrl+Shift+O")
    w.action_load_gt = action("Load &ground truth…", lambda: ask_load_gt(w), "Ctrl+G")
    w.action_open_demo = action("Open &demo", w.open_demo)
    w.action_open_session = action(
        "Open se&ssion…", lambda: ask_open_session(w), OPEN_SESSION_SHORTCUT
    )
    w.action_save_session = action("Sa&ve session…", lambda: ask_save_session(w), std.Save)
    w.recent_menu = file_menu.addMenu("&Recent problems")
    w.recent_menu.aboutToShow.connect(w._fill_recent_menu)
    w.action_export = action("&Export correspondences…", lambda: ask_export(w), "Ctrl+E")
    w.action_save_screenshot = action(
        "Save &screenshot…", lambda: ask_screenshot(w), "Ctrl+Shift+S"
    )
    w.action_quit = action("&Quit", w.close, std.Quit)
    loading = [w.action_open_full, w.action_add_parts, w.action_load_gt, w.action_open_demo]
    file_menu.insertActions(w.recent_menu.menuAction(), loading)
    file_menu.addSeparator()
    file_menu.addActions([w.action_open_session, w.action_save_session])
    file_menu.addSeparator()
    file_menu.addActions([w.action_export, w.action_save_screenshot])
    file_menu.addSeparator()
    file_menu.addAction(w.action_quit)
    view_menu = w.menuBar().addMenu("&View")
    w.action_reset_view = action("&Reset view", w.reset_views, "R")
    w.action_link = QAction("&Link cameras", w, checkable=True, checked=True)
    w.action_link.toggled.connect(w.app_model.display.set_cameras_linked)
    view_menu.addActions([w.action_reset_view, w.action_link])
    run_menu = w.menuBar().addMenu("&Run")
    w.action_match = action("&Match", w.start_match, "Ctrl+M")
    w.action_cancel = action("&Cancel", w.cancel_match, "Esc")
    run_menu.addActions([w.action_match, w.action_cancel])
    pins = w.app_model.pins
    pins_menu = w.menuBar().addMenu("&Pins")
    w.action_pin_mode = QAction("&Place pins (right-click a part, then the full shape)", w)
    w.action_pin_mode.setCheckable(True)
    w.action_pin_mode.setShortcut(QKeySequence("P"))
    w.action_pin_mode.toggled.connect(lambda on: None if on else pins.cancel())
    w.action_pin_mode.setToolTip("A pick on a pin's marker selects it; the next pick moves it")
    w.action_delete_pin = action(
        "&Delete pin (the selected one, else the last)",
        lambda: (
            pins.remove(-1 if pins.selected_index is None else pins.selected_index)
            if pins.pins
            else None
        ),
    )
    w.action_undo_pin = action("&Undo", pins.undo, std.Undo)
    w.action_redo_pin = action("&Redo", pins.redo, std.Redo)
    w.action_clear_pins = action("&Clear pins", pins.clear)
    pins_menu.addActions(
        [w.action_pin_mode, w.action_delete_pin, w.action_undo_pin, w.action_redo_pin]
    )
    pins_menu.addAction(w.action_clear_pins)
    w.file_menu, w.view_menu, w.run_menu = file_menu, view_menu, run_menu
    w.pins_menu = pins_menu


def ask_open_full(w: MainWindow) -> None:
    path, _ = QFileDialog.getOpenFileName(w, "Open full shape", w._last_dir, MESH_FILTER)
    if path:
        w.open_full(path)


def ask_add_parts(w: MainWindow) -> None:
    paths, _ = QFileDialog.getOpenFileNames(w, "Add parts", w._last_dir, MESH_FILTER)
    if paths:
        w.add_parts(paths)


def ask_load_gt(w: MainWindow) -> None:
    paths, _ = QFileDialog.getOpenFileNames(
        w, "Load ground truth (one file per part)", w._last_dir, GT_FILTER
    )
    if paths:
        w.load_ground_truth(paths)


def ask_open_session(w: MainWindow) -> None:
    path, _ = QFileDialog.getOpenFileName(w, "Open session", w._last_dir, SESSION_FILTER)
    if path:
        w.open_session(path)


def ask_save_session(w: MainWindow) -> None:
    default = Path(w._last_dir) / f"{w.model.full.name if w.model.full else 'session'}.spfc"
    path, _ = QFileDialog.getSaveFileName(w, "Save session", str(default), SESSION_FILTER)
    if not path:
        return
    if not path.lower().endswith(".spfc"):
        path += ".spfc"  # the dialog asked about the name without the suffix only
        if Path(path).exists() and not w.confirm(
            "Replace the session?", f"{path} exists. Replace it with this session?"
        ):
            return
    w.save_session(path)


def ask_screenshot(w: MainWindow) -> None:
    path, _ = QFileDialog.getSaveFileName(
        w, "Save screenshot", str(Path(w._last_dir) / "spfc.png"), "PNG images (*.png)"
    )
    if not path:
        return
    try:
        saved = w.save_screenshot(path)
    except OSError as exc:
        w.show_error("Cannot save screenshot", str(exc))
        return
    w.statusBar().showMessage(f"Saved {saved}", 8000)


def ask_export(w: MainWindow) -> None:
    outdir = QFileDialog.getExistingDirectory(w, "Export correspondences to folder", w._last_dir)
    if outdir:
        w.export_correspondences(outdir)
