"""The main window: full shape on the left, the parts in a grid on the right.

The window owns a :class:`~spfc_gui.model.ProblemModel` and observes it; loading goes through
:func:`~spfc_gui.model.load_shapes` (that is, :func:`spfc_core.load_mesh`) and bad files are
reported in a message box, never as a traceback. Later features (parameters panel, Match,
η animation, timeline, IoU table) attach to :attr:`MainWindow.model`, the views and the menus
created here.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtGui import QAction, QCloseEvent, QKeySequence
from PySide6.QtWidgets import (
    QApplication,
    QFileDialog,
    QLabel,
    QMainWindow,
    QMessageBox,
    QSplitter,
    QWidget,
)

from spfc_core import MeshError, Shape

from . import palette
from .model import ProblemModel, load_shapes
from .views import PartsGrid, ShapeView

MESH_FILTER = "Meshes (*.off *.ply *.obj *.stl *.gz);;All files (*)"


class MainWindow(QMainWindow):
    """SPFC main window.

    Parameters
    ----------
    model : ProblemModel, optional
        The state to show; a new empty one by default.
    parent : QWidget, optional
    """

    def __init__(self, model: ProblemModel | None = None, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.model = model if model is not None else ProblemModel(self)
        self._closed = False
        self._last_dir = str(Path.cwd())
        self.setWindowTitle("SPFC")
        self.resize(1400, 850)
        self._build_views()
        self._build_menus()
        self._build_status_bar()
        self.model.full_changed.connect(self._on_full_changed)
        self.model.parts_changed.connect(self._on_parts_changed)
        self.model.changed.connect(self._update_status)
        self._show_model()

    # ---- construction --------------------------------------------------------------------

    def _build_views(self) -> None:
        self.full_view = ShapeView("Full shape: File > Open full shape", self)
        self.parts_grid = PartsGrid(self)
        self.splitter = QSplitter(Qt.Orientation.Horizontal, self)
        self.splitter.addWidget(self.full_view)
        self.splitter.addWidget(self.parts_grid)
        self.splitter.setStretchFactor(0, 1)
        self.splitter.setStretchFactor(1, 1)
        self.splitter.setSizes([1_000_000, 1_000_000])  # half and half, whatever the width
        self.splitter.setChildrenCollapsible(False)
        self.setCentralWidget(self.splitter)

    def _build_menus(self) -> None:
        file_menu = self.menuBar().addMenu("&File")
        self.action_open_full = self._action("&Open full shape…", self._ask_open_full,
                                             QKeySequence.StandardKey.Open)
        self.action_add_parts = self._action("&Add parts…", self._ask_add_parts, "Ctrl+Shift+O")
        self.action_save_screenshot = self._action("Save &screenshot…", self._ask_screenshot,
                                                   "Ctrl+Shift+S")
        self.action_quit = self._action("&Quit", self.close, QKeySequence.StandardKey.Quit)
        file_menu.addActions([self.action_open_full, self.action_add_parts])
        file_menu.addSeparator()
        file_menu.addAction(self.action_save_screenshot)
        file_menu.addSeparator()
        file_menu.addAction(self.action_quit)
        view_menu = self.menuBar().addMenu("&View")
        self.action_reset_view = self._action("&Reset view", self.reset_views, "R")
        view_menu.addAction(self.action_reset_view)
        self.file_menu, self.view_menu = file_menu, view_menu

    def _action(self, text: str, slot, shortcut=None) -> QAction:
        action = QAction(text, self)
        if shortcut is not None:
            action.setShortcut(QKeySequence(shortcut))
        action.triggered.connect(lambda _checked=False: slot())
        return action

    def _build_status_bar(self) -> None:
        self.counts_label = QLabel(self)
        self.statusBar().addPermanentWidget(self.counts_label, stretch=1)

    # ---- model -> views ------------------------------------------------------------------

    def _show_model(self) -> None:
        self._on_full_changed(self.model.full)
        if self.model.parts:
            self._on_parts_changed(list(self.model.parts))
        self._update_status()

    def _on_full_changed(self, shape: Shape | None) -> None:
        if shape is None:
            self.full_view.clear_shape()
            self.setWindowTitle("SPFC")
        else:
            self.full_view.set_shape(shape, palette.FULL_COLOR)
            self.setWindowTitle(f"SPFC — {shape.name}")

    def _on_parts_changed(self, shapes: list[Shape]) -> None:
        self.parts_grid.set_parts(shapes)

    def _update_status(self) -> None:
        self.counts_label.setText(self.model.summary())

    # ---- loading -------------------------------------------------------------------------

    def open_full(self, path: str | Path) -> bool:
        """Load ``path`` as the full shape; on a bad file show an error and change nothing."""
        loaded = self._load([path])
        if loaded is None:
            return False
        self.model.set_full(loaded[0])
        return True

    def add_parts(self, paths: Sequence[str | Path]) -> bool:
        """Load and append parts, all or nothing; on a bad file show an error."""
        loaded = self._load(paths)
        if loaded is None:
            return False
        self.model.add_parts(loaded)
        return True

    def _load(self, paths: Sequence[str | Path]) -> list[Shape] | None:
        QApplication.setOverrideCursor(Qt.CursorShape.WaitCursor)
        try:
            shapes, notes = load_shapes(paths)
        except MeshError as exc:
            self.show_error("Cannot load mesh", str(exc))
            return None
        finally:
            QApplication.restoreOverrideCursor()
        if notes:
            self.statusBar().showMessage("; ".join(notes), 15000)
        if paths:
            self._last_dir = str(Path(paths[-1]).resolve().parent)
        return shapes

    def show_error(self, title: str, message: str) -> None:
        """Show a modal error box (tests monkeypatch ``QMessageBox.critical``)."""
        QMessageBox.critical(self, title, message)

    def _ask_open_full(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open full shape", self._last_dir, MESH_FILTER)
        if path:
            self.open_full(path)

    def _ask_add_parts(self) -> None:
        paths, _ = QFileDialog.getOpenFileNames(self, "Add parts", self._last_dir, MESH_FILTER)
        if paths:
            self.add_parts(paths)

    # ---- views ---------------------------------------------------------------------------

    @property
    def shape_views(self) -> list[ShapeView]:
        """Every 3D view: the full shape's first, then the parts'."""
        return [self.full_view, *self.parts_grid.views]

    def render_all(self) -> None:
        """Render every view now."""
        for view in self.shape_views:
            view.render()

    def reset_views(self) -> None:
        """Reset the camera of every view."""
        for view in self.shape_views:
            view.reset_view()

    def save_screenshot(self, path: str | Path) -> Path:
        """Render every view and save a PNG of the whole window.

        Raises
        ------
        OSError
            If the image cannot be written.
        """
        path = Path(path)
        if path.suffix.lower() != ".png":
            path = path.with_name(path.name + ".png")
        self.render_all()
        QApplication.processEvents()
        if not self.grab().save(str(path), "PNG"):
            raise OSError(f"{path}: cannot write the screenshot")
        return path

    def _ask_screenshot(self) -> None:
        start = str(Path(self._last_dir) / "spfc.png")
        path, _ = QFileDialog.getSaveFileName(self, "Save screenshot", start, "PNG image (*.png)")
        if not path:
            return
        try:
            saved = self.save_screenshot(path)
        except OSError as exc:
            self.show_error("Cannot save screenshot", str(exc))
            return
        self.statusBar().showMessage(f"Saved {saved}", 8000)

    # ---- shutdown ------------------------------------------------------------------------

    def close_plotters(self) -> None:
        """Close every VTK plotter once; safe to call again."""
        if self._closed:
            return
        self._closed = True
        self.model.full_changed.disconnect(self._on_full_changed)
        self.model.parts_changed.disconnect(self._on_parts_changed)
        self.model.changed.disconnect(self._update_status)
        self.full_view.close_plotter()
        self.parts_grid.close_plotters()

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802 (Qt name)
        """Close the plotters before the window goes away."""
        self.close_plotters()
        super().closeEvent(event)
