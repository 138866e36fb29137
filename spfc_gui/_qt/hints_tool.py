"""The region-hint brush of the window: the Hints menu, painting on the full view, the overlay.

With Hints ▸ Brush on, a left-button drag on the full shape paints the brush's target ("part
i is here" or "no part here", Hints ▸ Brush paints) on the vertices within the brush radius
(the camera does not turn meanwhile; Shift + drag erases), and a right-click paints one dab.
Painted vertices show as dots in the part's colour ("no part here": black). The state lives
in :class:`spfc_gui.components.hints.HintsModel`; this module only turns mouse events into
its calls and draws what it holds. The next Match gets the hints.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pyvista as pv
from PySide6.QtCore import QEvent, QObject, Qt
from PySide6.QtGui import QAction, QActionGroup, QKeySequence

from spfc_core.hints import HintError

from .. import palette
from ..components.hints import BRUSH_RADII

if TYPE_CHECKING:
    from .main_window import MainWindow

HINTS_ACTOR = "hints"
"""Actor name of the hint overlay on the full view."""
NO_PART_COLOR = "#111111"
"""Colour of "no part here" hints."""
HINT_POINT_SIZE = 9
STATUS_MS = 6000


class HintsTool(QObject):
    """The Hints menu and the brush on ``window``'s full view.

    Attributes
    ----------
    action_brush : QAction
        Brush mode on / off (``H``).
    action_clear_target, action_clear_all, action_undo, action_redo : QAction
    target_menu : QMenu
        "Part i is here" per part and "No part here" (exclusive).
    shown : tuple of (k,) int64 ndarray
        The vertices the overlay draws and their targets (−1 = no part), for tests.
    """

    def __init__(self, window: MainWindow) -> None:
        super().__init__(window)
        self.w = window
        self.model = window.app_model.region_hints
        self.shown = (np.zeros(0, np.int64), np.zeros(0, np.int64))
        self._painting = False
        self._erasing = False
        self._build_menu()
        window._observe(self.model.changed, self._on_hints_changed)
        window._observe(self.model.brush_changed, self._sync_menu)
        window._observe(window.model.parts_changed, lambda _shapes: self._fill_targets())
        window._observe(window.model.full_changed, lambda _shape: self._on_hints_changed())
        window.full_view.plotter.interactor.installEventFilter(self)
        window.action_pin_mode.toggled.connect(
            lambda on: self.action_brush.setChecked(False) if on else None
        )
        self._fill_targets()
        self._on_hints_changed()

    # ---- menu --------------------------------------------------------------------------------

    def _build_menu(self) -> None:
        w = self.w
        menu = w.menuBar().addMenu("&Hints")
        self.action_brush = QAction("&Brush hints on the full shape (drag; Shift erases)", w)
        self.action_brush.setCheckable(True)
        self.action_brush.setShortcut(QKeySequence("H"))
        self.action_brush.toggled.connect(self._on_brush_toggled)
        menu.addAction(self.action_brush)
        self.target_menu = menu.addMenu("Brush &paints")
        self.target_group = QActionGroup(self)
        self.target_group.setExclusive(True)
        size_menu = menu.addMenu("Brush &size")
        self.size_group = QActionGroup(self)
        self.size_actions: dict[str, QAction] = {}
        for name, radius in BRUSH_RADII.items():
            a = QAction(name, w, checkable=True)
            a.setChecked(radius == self.model.radius)
            a.triggered.connect(lambda _c=False, r=radius: self.model.set_radius(r))
            self.size_group.addAction(a)
            size_menu.addAction(a)
            self.size_actions[name] = a
        menu.addSeparator()
        self.action_clear_target = QAction("&Clear the brushed part's hint", w)
        self.action_clear_target.triggered.connect(self._clear_target)
        self.action_clear_all = QAction("Clear &all hints", w)
        self.action_clear_all.triggered.connect(self.model.clear)
        self.action_undo = QAction("&Undo hint", w)
        self.action_undo.setShortcut(QKeySequence("Ctrl+Alt+Z"))
        self.action_undo.triggered.connect(self.model.undo)
        self.action_redo = QAction("&Redo hint", w)
        self.action_redo.setShortcut(QKeySequence("Ctrl+Alt+Y"))
        self.action_redo.triggered.connect(self.model.redo)
        menu.addActions(
            [self.action_clear_target, self.action_clear_all, self.action_undo, self.action_redo]
        )
        self.menu = menu

    def _fill_targets(self) -> None:
        """One "part i is here" entry per part, then "No part here"."""
        for a in self.target_group.actions():
            self.target_group.removeAction(a)
            a.deleteLater()
        self.target_menu.clear()
        names = self.w.model.part_names
        if self.model.target is not None and self.model.target >= len(names):
            self.model.target = 0 if names else None
        entries = [(i, f"{name} is here") for i, name in enumerate(names)]
        entries.append((None, "No part here"))
        for target, text in entries:
            a = QAction(text, self.w, checkable=True)
            a.setData(-1 if target is None else target)
            a.triggered.connect(lambda _c=False, t=target: self.model.set_target(t))
            self.target_group.addAction(a)
            self.target_menu.addAction(a)
        self._sync_menu()

    def _sync_menu(self) -> None:
        target = -1 if self.model.target is None else self.model.target
        for a in self.target_group.actions():
            a.setChecked(a.data() == target)
        for name, a in self.size_actions.items():
            a.setChecked(BRUSH_RADII[name] == self.model.radius)
        self.action_undo.setEnabled(self.model.can_undo)
        self.action_redo.setEnabled(self.model.can_redo)
        self.action_clear_all.setEnabled(self.model.count > 0)

    def _clear_target(self) -> None:
        try:
            self.model.clear_part(self.model.target)
        except HintError as exc:
            self.w.statusBar().showMessage(exc.problem, STATUS_MS)

    def _on_brush_toggled(self, on: bool) -> None:
        if on and self.w.action_pin_mode.isChecked():
            self.w.action_pin_mode.setChecked(False)  # one tool on the full view at a time
        if on:
            self.w.statusBar().showMessage(
                "Brush: drag on the full shape to paint the hint (Hints > Brush paints); "
                "Shift + drag erases",
                STATUS_MS,
            )

    @property
    def brushing(self) -> bool:
        """True while the brush is on."""
        return self.action_brush.isChecked()

    # ---- painting ----------------------------------------------------------------------------

    def paint(self, vertex: int, erase: bool = False) -> int:
        """One dab at full vertex ``vertex``; a refused dab says why in the status bar."""
        try:
            return self.model.paint(vertex, erase=erase)
        except HintError as exc:
            self.w.statusBar().showMessage(exc.problem, STATUS_MS)
            return 0

    def vertex_at(self, x: float, y: float) -> int | None:
        """The full-shape vertex under the widget position ``(x, y)`` (Qt's logical pixels,
        origin top left), or None off the shape."""
        from vtkmodules.vtkRenderingCore import vtkCellPicker

        view = self.w.full_view
        if view.mesh is None:
            return None
        widget = view.plotter.interactor
        ratio = widget.devicePixelRatioF()
        picker = vtkCellPicker()
        picker.SetTolerance(0.0005)
        height = widget.height() * ratio
        if not picker.Pick(x * ratio, height - y * ratio - 1, 0, view.plotter.renderer):
            return None
        if picker.GetCellId() < 0:
            return None
        return int(view.mesh.find_closest_point(picker.GetPickPosition()))

    def eventFilter(self, watched, event) -> bool:  # noqa: N802 (Qt name)
        """Left-button drags on the full view paint while the brush is on (the camera stays)."""
        if not self.brushing:
            return False
        kind = event.type()
        if kind == QEvent.Type.MouseButtonPress and event.button() == Qt.MouseButton.LeftButton:
            self._painting = True
            self._erasing = bool(event.modifiers() & Qt.KeyboardModifier.ShiftModifier)
            self.model.begin_stroke()
            self._dab(event)
            return True
        if kind == QEvent.Type.MouseMove and self._painting:
            self._dab(event)
            return True
        if kind == QEvent.Type.MouseButtonRelease and self._painting:
            self._painting = False
            self.model.end_stroke()
            return True
        return False

    def _dab(self, event) -> None:
        pos = event.position()
        vertex = self.vertex_at(pos.x(), pos.y())
        if vertex is not None:
            self.paint(vertex, erase=self._erasing)

    # ---- overlay -----------------------------------------------------------------------------

    def _on_hints_changed(self) -> None:
        view = self.w.full_view
        view.plotter.remove_actor(HINTS_ACTOR, render=False)
        verts, targets = self.model.overlay()
        if view.mesh is None or view.shape is not self.w.model.full:
            verts, targets = verts[:0], targets[:0]
        self.shown = (verts, targets)
        if len(verts):
            colors = [NO_PART_COLOR if t < 0 else palette.part_color(int(t)) for t in targets]
            rgb = np.array(
                [[round(255 * c) for c in palette.hex_to_rgb(h)] for h in colors], dtype=np.uint8
            )
            cloud = pv.PolyData(np.asarray(view.mesh.points)[verts])
            cloud.point_data["rgb"] = rgb
            view.plotter.add_mesh(
                cloud,
                scalars="rgb",
                rgb=True,
                name=HINTS_ACTOR,
                point_size=HINT_POINT_SIZE,
                render_points_as_spheres=True,
                pickable=False,
                reset_camera=False,
            )
        self._sync_menu()
        counts = self.model.counts()
        if self.model.count:
            parts = ", ".join(
                f"{n} {c}" for n, c in zip(self.w.model.part_names, counts, strict=False) if c
            )
            none = int(self.model.count - sum(counts))
            text = parts + (f"; no part: {none}" if none else "")
            self.menu.setToolTip(f"hinted vertices: {text}")
        view.render()
