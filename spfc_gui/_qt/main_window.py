"""The main window: full shape on the left, the parts in a grid on the right.

The window is a thin view of an :class:`~spfc_gui.components.AppModel`: it observes the
model's events and calls the model, which holds the state and the logic (problem, run and
its frames, picks, display mode). Loading goes through
:func:`~spfc_gui.components.load_shapes` (that is, :func:`spfc_core.load_mesh`) and every
failure is reported in a message box, never as a traceback. A run of
:func:`spfc_core.pipeline.match` happens in a child process driven by a
:class:`~spfc_gui._qt.run_controller.RunController`; its frames are shown by a
:class:`~spfc_gui._qt.display.Display` at most every :data:`LIVE_INTERVAL_MS`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from PySide6.QtCore import QPoint, QRect, QSettings, QSize, Qt, QTimer, Signal
from PySide6.QtGui import QCloseEvent, QPixmap
from PySide6.QtWidgets import (
    QApplication,
    QDockWidget,
    QLabel,
    QMainWindow,
    QMessageBox,
    QSplitter,
    QWidget,
)

from spfc_core import InputError, MeshError, Shape, SPFCError
from spfc_core.config import MatchConfig

from .. import files, palette
from ..components import AppModel, History, Pick, ProblemModel, load_shapes
from . import rematch_actions, session_actions
from .display import Display
from .display_bar import DisplayBar
from .gcfreeze import freeze_long_lived_objects, is_frozen
from .grab import grab_with_views, write_png
from .hints_tool import HintsTool
from .inspection import legend_error, legend_tpfpfn
from .menus import build_menus
from .panels import InspectionPanel, RunPanel
from .params import make_settings
from .run_controller import RunController
from .views import PIN_COLOR, CameraLink, PartsGrid, ShapeView
from .worker import STARTING_MESSAGE, RunOutput

log = logging.getLogger(__name__)

DOCK_WIDTH = 340
"""Width in pixels the right-hand docks (Match, Inspection) start with."""

LIVE_INTERVAL_MS = 50
"""Live η display refresh: at most 20 frames per second (fewer when frames are slow)."""
STATUS_MS = 15_000


class MainWindow(QMainWindow):
    """SPFC main window.

    Parameters
    ----------
    model : ProblemModel or AppModel, optional
        The state to show; a new empty one by default. A ``ProblemModel`` is wrapped in a
        new :class:`~spfc_gui.components.AppModel`.
    parent : QWidget, optional
    settings : QSettings, optional
        Where parameters and recent files are kept (:func:`~spfc_gui._qt.params.make_settings`).
    base_config : MatchConfig, optional
        Config whose fields the parameters panel does not show (e.g. from ``--config``).

    Attributes
    ----------
    app_model : AppModel
    model : ProblemModel
        ``app_model.problem``.

    Signals
    -------
    run_started()
    run_finished(object)
        A :class:`~spfc_gui.solver_process.RunOutput`.
    run_failed(str)
    run_cancelled()
    run_ended(str)
        ``"finished"``, ``"failed"`` or ``"cancelled"``, after the run was shown to its end.
    """

    run_started = Signal()
    run_finished = Signal(object)
    run_failed = Signal(str)
    run_cancelled = Signal()
    run_ended = Signal(str)

    def __init__(
        self,
        model: ProblemModel | AppModel | None = None,
        parent: QWidget | None = None,
        settings: QSettings | None = None,
        base_config: MatchConfig | None = None,
    ) -> None:
        super().__init__(parent)
        self.app_model = model if isinstance(model, AppModel) else AppModel(model)
        self.model = self.app_model.problem
        self.settings = settings if settings is not None else make_settings()
        self._closed = False
        # ask before a close throws an unsaved result away (spfc-gui turns it on)
        self.ask_before_discarding = False
        self._last_dir = str(Path.cwd())
        self._connections: list[tuple] = []
        self.runner = RunController(self.app_model.run, self)
        self.setWindowTitle("SPFC")
        self.resize(1500, 920)
        self.setAcceptDrops(True)
        self._build_views()
        self.display = Display(self.full_view, lambda: self.parts_grid.views)
        self.camera_link = CameraLink()
        self.run_panel = RunPanel(self.settings, base_config, self)
        self.run_panel.match_button.clicked.connect(self.start_match)
        self.run_panel.cancel_button.clicked.connect(self.cancel_match)
        self.run_dock = self._dock("Match", self.run_panel)
        self.inspection = InspectionPanel(self)
        self.inspection_dock = self._dock("Inspection (ground truth)", self.inspection)
        # room for the table's six columns and the part names
        self.resizeDocks([self.run_dock], [DOCK_WIDTH], Qt.Orientation.Horizontal)
        self._build_display_bar()
        build_menus(self)
        self.hints_tool = HintsTool(self)
        rematch_actions.install(self)
        self.counts_label = QLabel(self)
        self.statusBar().addPermanentWidget(self.counts_label, stretch=1)
        self._live_timer = QTimer(self)
        self._live_timer.setInterval(LIVE_INTERVAL_MS)
        self._live_timer.timeout.connect(self._show_live)
        self.runner.thread_finished.connect(self._on_thread_finished)
        self._connect_model()
        self._show_model()

    # widgets of the panels, by their old names
    params = property(lambda self: self.run_panel.params)
    match_button = property(lambda self: self.run_panel.match_button)
    cancel_button = property(lambda self: self.run_panel.cancel_button)
    progress = property(lambda self: self.run_panel.progress)
    stage_label = property(lambda self: self.run_panel.stage_label)
    iou_table = property(lambda self: self.inspection.iou_table)
    error_curve = property(lambda self: self.inspection.error_curve)
    legend = property(lambda self: self.inspection.legend)

    # ---- construction --------------------------------------------------------------------

    def _build_views(self) -> None:
        self.full_view = ShapeView("Full shape: File > Open full shape", self)
        self.full_view.enable_vertex_picking(self._on_pick)
        self.parts_grid = PartsGrid(self)
        self.parts_grid.pick_callback = self._on_pick
        self.splitter = QSplitter(Qt.Orientation.Horizontal, self)
        self.splitter.addWidget(self.full_view)
        self.splitter.addWidget(self.parts_grid)
        self.splitter.setStretchFactor(0, 1)
        self.splitter.setStretchFactor(1, 1)
        self.splitter.setSizes([1_000_000, 1_000_000])  # half and half, whatever the width
        self.splitter.setChildrenCollapsible(False)
        self.setCentralWidget(self.splitter)

    def _dock(self, title: str, widget: QWidget) -> QDockWidget:
        dock = QDockWidget(title, self)
        dock.setObjectName(title)
        dock.setWidget(widget)
        dock.setFeatures(
            QDockWidget.DockWidgetFeature.DockWidgetMovable
            | QDockWidget.DockWidgetFeature.DockWidgetFloatable
        )
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, dock)
        return dock

    def _build_display_bar(self) -> None:
        self.display_bar = DisplayBar(self.app_model.display, self)
        self.addToolBar(Qt.ToolBarArea.BottomToolBarArea, self.display_bar)
        bar = self.display_bar
        self.timeline, self.overlay_box, self.transfer_box = (
            bar.timeline,
            bar.overlay_box,
            bar.transfer_box,
        )
        self.part_filter, self.link_box = bar.part_filter, bar.link_box
        self.timeline.frame_changed.connect(self._on_frame_changed)

    # ---- model -> widgets ----------------------------------------------------------------

    def _observe(self, event, callback: Callable) -> None:
        event.connect(callback)
        self._connections.append((event, callback))

    def _connect_model(self) -> None:
        m, run = self.app_model, self.app_model.run
        self._observe(m.problem.full_changed, self._on_full_changed)
        self._observe(m.problem.parts_changed, self._on_parts_changed)
        self._observe(m.problem.changed, self._update_status)
        self._observe(m.problem.gts_changed, self._update_inspection)
        self._observe(m.problem.result_changed, lambda _r: self._update_inspection())
        self._observe(m.display.changed, self._on_display_changed)
        self._observe(m.picks.picked, self._on_picked)
        self._observe(m.pins.changed, self._show_pins)
        self._observe(m.pins.pending, self._on_pin_pending)
        self._observe(m.pins.selected, self._on_pin_selected)
        self._observe(run.history_reset, self._on_history_reset)
        self._observe(run.progress, self._on_progress)
        self._observe(run.concluded, self._on_concluded)
        self._observe(run.ended, self._on_ended)

    def _disconnect_model(self) -> None:
        for event, callback in self._connections:
            event.disconnect(callback)
        self._connections.clear()

    def _show_model(self) -> None:
        self._on_full_changed(self.model.full)
        if self.model.parts:
            self._on_parts_changed(list(self.model.parts))
        self._update_status()
        self._update_inspection()
        if len(self.history) and not self.is_running:  # a model with a finished run
            self._show_session_run(render=False)

    def _on_full_changed(self, shape: Shape | None) -> None:
        if shape is None:
            self.full_view.clear_shape()
            self.setWindowTitle("SPFC")
        else:
            self.full_view.set_shape(shape, palette.FULL_COLOR)
            self.setWindowTitle(f"SPFC — {shape.name}")
        self._problem_changed()

    def _on_parts_changed(self, shapes: list[Shape]) -> None:
        self.parts_grid.set_parts(shapes)
        self.display_bar.set_parts([s.name for s in shapes])
        self._problem_changed()

    def _problem_changed(self) -> None:
        self.display.set_problem(self.model.full, self.model.n_parts)
        self.camera_link.set_views(self.shape_views)

    def _on_history_reset(self) -> None:
        self.timeline.set_enabled(False)
        self.timeline.label.setText("no run yet" if not self.is_running else STARTING_MESSAGE)

    def _update_status(self) -> None:
        self.counts_label.setText(self.model.summary())

    def _update_inspection(self) -> None:
        """IoU table, curves and the inspection modes, when ground truth is loaded."""
        has_gt = self.model.has_ground_truth
        self.inspection.show_problem(self.model)
        # without GT the table may still list the parts' confidences (tooltips need it enabled)
        self.inspection_dock.setEnabled(has_gt or self.iou_table.rowCount() > 0)
        self.inspection_dock.setWindowTitle(
            "Inspection" + ("" if has_gt else ": load ground truth to compare")
        )

    def _on_display_changed(self, name: str) -> None:
        """Draw what the display model now asks for (the bar's controls follow it alone)."""
        display = self.app_model.display
        if name == "cameras_linked":
            self.action_link.blockSignals(True)
            self.action_link.setChecked(display.cameras_linked)
            self.action_link.blockSignals(False)
            self.camera_link.enabled = display.cameras_linked
            if display.cameras_linked and self.shape_views:
                self.camera_link.sync_from(0, render=True)
        elif name == "transfer":
            self.display.transfer = display.transfer
            if display.overlay == "timeline" and not self.is_running and len(self.history):
                self.show_frame(self.timeline.index)
        elif name in ("overlay", "only_part"):
            self._show_overlay()

    # ---- loading -------------------------------------------------------------------------

    def open_full(self, path: str | Path) -> bool:
        """Load ``path`` as the full shape; on a bad file show an error and change nothing."""
        loaded = self._load([path])
        if loaded is None:
            return False
        self.model.set_full(loaded[0])
        self._remember_problem()
        return True

    def add_parts(self, paths: Sequence[str | Path]) -> bool:
        """Load and append parts, all or nothing; on a bad file show an error."""
        loaded = self._load(paths)
        if loaded is None:
            return False
        self.model.add_parts(loaded)
        self._remember_problem()
        return True

    def open_problem(
        self, full: str | Path, parts: Sequence[str | Path], gts: Sequence[str | Path | None] = ()
    ) -> bool:
        """Load a full shape, its parts and optional ground truth (all or nothing)."""
        loaded = self._load([full, *parts])
        if loaded is None:
            return False
        self.model.set_problem(loaded[0], loaded[1:])
        gt_paths = [g for g in gts if g is not None]
        if gt_paths and not self.load_ground_truth(gt_paths):
            return False
        self._remember_problem()
        return True

    def open_demo(self) -> bool:
        """Open the bundled demo problem with its ground truth."""
        from ..app import find_demo

        try:
            full, parts = find_demo()
        except FileNotFoundError as exc:
            self.show_error("Cannot open the demo", str(exc))
            return False
        gts = [p.with_suffix(".map") for p in parts]
        return self.open_problem(full, parts, [g if g.is_file() else None for g in gts])

    def load_ground_truth(self, paths: Sequence[str | Path]) -> bool:
        """Load ground-truth files for the parts (paired by name, else by order); all or nothing."""
        try:
            n = self.model.load_ground_truth(paths)
        except (SPFCError, ValueError, OSError) as exc:
            self.show_error("Cannot load ground truth", str(exc))
            return False
        self.statusBar().showMessage(f"Ground truth loaded for {n} part(s)", 8000)
        self._remember_problem()
        return True

    def _load(self, paths: Sequence[str | Path]) -> list[Shape] | None:
        if not self.app_model.can_change_problem():
            self.show_error("Match is running", "cancel the running match first")
            return None
        if (
            self.ask_before_discarding
            and self.app_model.unsaved
            and not self.confirm(
                "Discard the result?",
                "The current result is not saved in a session file (File ▸ Save session…). "
                "Load the new shapes and discard it?",
            )
        ):
            return None
        QApplication.setOverrideCursor(Qt.CursorShape.WaitCursor)
        try:
            shapes, notes = load_shapes(paths)
        except (MeshError, OSError) as exc:
            self.show_error("Cannot load mesh", str(exc))
            return None
        finally:
            QApplication.restoreOverrideCursor()
        if notes:
            self.statusBar().showMessage("; ".join(notes), STATUS_MS)
        if paths:
            self._last_dir = str(Path(paths[-1]).resolve().parent)
        return shapes

    def _remember_problem(self) -> None:
        entry = self.model.recent_entry()
        if entry is not None:
            files.add_recent(self.settings, entry["full"], entry["parts"], entry["gts"])

    def _fill_recent_menu(self) -> None:
        self.recent_menu.clear()
        entries = files.recent_problems(self.settings)
        if not entries:
            self.recent_menu.addAction("(none)").setEnabled(False)
        for entry in entries:
            action = self.recent_menu.addAction(files.recent_label(entry))
            action.triggered.connect(
                lambda _c=False, e=entry: self.open_problem(
                    e["full"], e.get("parts", []), e.get("gts", [])
                )
            )

    def show_error(self, title: str, message: str) -> None:
        """Show a modal error box (tests monkeypatch ``QMessageBox.critical``)."""
        QMessageBox.critical(self, title, message)

    def show_info(self, title: str, message: str) -> None:
        """Show a modal note (tests monkeypatch ``QMessageBox.information``)."""
        QMessageBox.information(self, title, message)

    def confirm(self, title: str, question: str) -> bool:
        """Ask a yes/no question (default No; tests monkeypatch ``QMessageBox.question``)."""
        answer = QMessageBox.question(
            self,
            title,
            question,
            QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No,
            QMessageBox.StandardButton.No,
        )
        return answer == QMessageBox.StandardButton.Yes

    # ---- sessions ------------------------------------------------------------------------

    def save_session(self, path: str | Path, mesh_mode: str = "embed") -> Path | None:
        """Save a session file (:func:`~spfc_gui._qt.session_actions.save_session`)."""
        return session_actions.save_session(self, path, mesh_mode)

    def open_session(self, path: str | Path) -> bool:
        """Open a session file (:func:`~spfc_gui._qt.session_actions.open_session`)."""
        return session_actions.open_session(self, path)

    def _show_session_run(self, render: bool = True) -> None:
        session_actions.show_finished_run(self, render)

    # ---- drag and drop -------------------------------------------------------------------

    def dragEnterEvent(self, event) -> None:  # noqa: N802 (Qt name)
        paths = _local_paths(event.mimeData())
        if paths and all(
            files.is_mesh(p) or files.is_ground_truth(p) or files.is_session(p) for p in paths
        ):
            event.acceptProposedAction()
        else:
            event.ignore()

    def dropEvent(self, event) -> None:  # noqa: N802 (Qt name)
        paths = _local_paths(event.mimeData())
        event.acceptProposedAction()
        QTimer.singleShot(0, lambda: self.handle_dropped(paths))

    def handle_dropped(self, paths: Sequence[str | Path]) -> bool:
        """Dropped files: the first mesh is the full shape if none is loaded, other meshes are
        parts; ground-truth files are loaded after them. A session file is opened alone."""
        sessions = [p for p in paths if files.is_session(p)]
        if sessions:
            return self.open_session(sessions[0])
        meshes = [p for p in paths if files.is_mesh(p)]
        gts = [p for p in paths if files.is_ground_truth(p)]
        ok = True
        if meshes and self.model.full is None:
            ok = self.open_full(meshes[0])
            meshes = meshes[1:]
        if ok and meshes:
            ok = self.add_parts(meshes)
        if ok and gts:
            ok = self.load_ground_truth(gts)
        return ok

    # ---- match ---------------------------------------------------------------------------

    @property
    def is_running(self) -> bool:
        """True from the start of a run until its end was shown (see :class:`RunModel`)."""
        return self.runner.busy or self.app_model.run.is_running

    @property
    def history(self) -> History:
        """Frames of the current or last run."""
        return self.app_model.run.history

    worker = property(lambda self: self.runner.worker)
    thread = property(lambda self: self.runner.thread)
    steps = property(lambda self: self.runner.steps)

    def start_match(self) -> bool:
        """Check the problem, then run the solver and refinement in a worker thread."""
        from spfc_core.pipeline import check_problem

        if self.runner.thread is None and self.runner.steps.busy:
            self.runner.steps.run_all()  # the previous run is still being shown: finish that
        if self.is_running:
            return False
        full, parts = self.model.full, list(self.model.parts)
        if full is None or not parts:
            self.show_error("Cannot match", "load a full shape and at least one part first")
            return False
        try:  # sizes (k vs vertices) and boundaries (a closed part) before the child starts
            config = self.params.config()
            check_problem(full, parts, config)
        except InputError as exc:
            self.show_error("Cannot match", str(exc))
            return False
        self.model.clear_result()
        self.runner.start(
            full,
            parts,
            config,
            self.model.gts,
            self.app_model.pins.for_match(),
            hints=self.app_model.region_hints.for_match(),
        )
        self._set_running(True)
        self.run_panel.set_progress(None, STARTING_MESSAGE, STARTING_MESSAGE)
        self._live_timer.setInterval(LIVE_INTERVAL_MS)
        self._live_timer.start()
        self.run_started.emit()
        return True

    def start_rematch(self, index: int) -> bool:
        """Match part ``index`` again, the other parts fixed
        (:func:`~spfc_gui._qt.rematch_actions.start_rematch`)."""
        return rematch_actions.start_rematch(self, index)

    def cancel_match(self) -> None:
        """Ask a running match to stop (it stops at its next check, within about 0.2 s)."""
        if self.runner.cancel():
            self.run_panel.set_progress(None, "cancelling…")
            self.cancel_button.setEnabled(False)

    def _set_running(self, running: bool) -> None:
        self.run_panel.set_running(running)
        for a in (
            self.action_match,
            self.action_open_full,
            self.action_add_parts,
            self.action_load_gt,
            self.action_open_demo,
            self.action_export,
            self.action_open_session,
            self.action_save_session,
        ):
            a.setEnabled(not running)
        self.timeline.set_enabled(not running and len(self.history) > 0)
        if running:
            self.set_overlay("timeline")

    def _on_progress(self, fraction: float, stage: str, detail: str) -> None:
        self.run_panel.set_progress(fraction, f"{stage} · %p%", detail)

    def _show_live(self) -> None:
        """Live timer: show the latest frame (≤ 20 fps)."""
        last = None if self._closed else self.app_model.run.take_live_frame()
        if last is None:
            return
        t0 = time.perf_counter()
        self.display.show_frame(self.history, last)
        # software GL: Qt's repaint costs about as much again as the render; keep the GUI
        # thread at least half idle by spacing frames by 3x the render time (>= 50 ms)
        cost_ms = 1e3 * (time.perf_counter() - t0)
        self._live_timer.setInterval(int(min(max(3 * cost_ms, LIVE_INTERVAL_MS), 500)))
        self.timeline.set_count(len(self.history))
        self.timeline.label.setText(f"{last + 1} frames · live")

    def _on_concluded(self, outcome: str, detail) -> None:
        """The worker's outcome: a result is shown in short steps, then the thread's end."""
        if outcome == "finished":
            output: RunOutput = detail
            self.runner.step("result", lambda: self._show_result(output))
            self.runner.step("result texts", lambda: self._show_result_texts(output))
        elif outcome == "failed":
            self.run_panel.set_progress(None, "failed")
            self.show_error("Match failed", detail)
            self.run_failed.emit(detail)
        else:
            self.run_panel.set_progress(None, "cancelled")
            self.statusBar().showMessage("Match cancelled", 8000)
            self.run_cancelled.emit()

    def _show_result(self, output: RunOutput) -> None:
        self.model.set_result(output.result, output.evaluation, output.thresholds, output.report)

    def _show_result_texts(self, output: RunOutput) -> None:
        t = {k: output.result.timings.get(k, float("nan")) for k in ("total", "solver", "refine")}
        self.statusBar().showMessage(
            f"Match finished in {t['total']:.1f} s "
            f"(solver {t['solver']:.1f} s, refinement {t['refine']:.1f} s)",
            20000,
        )
        self.run_panel.set_progress(1.0, "done", f"finished in {t['total']:.1f} s")
        self.run_finished.emit(output)

    def _on_thread_finished(self) -> None:
        self._live_timer.stop()
        self.runner.step("last frame", self._show_last_frame)

    def _show_last_frame(self) -> None:
        """Put the replay on the last frame; its views render in steps of their own, then the
        run ends."""
        n = len(self.history)
        views: list[ShapeView] = []
        if n:
            self.timeline.set_count(n)
            self.app_model.run.set_position(n - 1)
            with self.display.deferred_renders() as views:
                self.display.show_frame(self.history, n - 1)
            self.timeline.label.setText(self.app_model.run.frame_text(n - 1))
        for view in views:
            self.runner.step("render view", view.render)
        self.runner.step("end of run", self.app_model.run.end)

    def _on_ended(self, outcome: str) -> None:
        self._set_running(False)  # replay, Match and the menus enabled again
        self.run_ended.emit(outcome)

    # ---- frames and display modes --------------------------------------------------------

    @property
    def overlay(self) -> str:
        """Current display mode: ``"timeline"``, ``"tpfpfn"`` or ``"error"``."""
        return self.app_model.display.overlay

    def set_overlay(self, key: str) -> None:
        """Switch the display mode (see :data:`~spfc_gui.components.OVERLAYS`); redraws."""
        if self._closed:
            return
        if self.app_model.display.overlay == key:
            self._show_overlay()
        else:
            self.app_model.display.set_overlay(key)

    def set_transfer(self, kind: str) -> None:
        """``"colour"`` or ``"texture"`` for the ZoomOut frames."""
        self.app_model.display.set_transfer(kind)

    def show_frame(self, index: int) -> None:
        """Show recorded frame ``index`` (in timeline mode) and update the label."""
        if not len(self.history):
            return
        index = self.app_model.run.set_position(index)
        if not self.is_running and self.timeline.index != index:
            self.timeline.set_count(len(self.history), index)  # no signal: no recursion
        self.display.show_frame(self.history, index)
        self.timeline.label.setText(self.app_model.run.frame_text(index))

    def _on_frame_changed(self, index: int) -> None:
        if self.is_running or self._closed:
            return
        if self.overlay != "timeline":
            self.app_model.display.set_overlay("timeline")
        self.show_frame(index)

    def _show_overlay(self) -> None:
        if self._closed:
            return
        state = self.app_model.display
        key = state.overlay
        self.display.only_part = state.only_part
        evaluation, result = self.model.evaluation, self.model.result
        if key == "tpfpfn" and result is not None:
            self.display.show_confusion(evaluation)
            self.legend.setText(legend_tpfpfn())
        elif key == "error" and result is not None:
            self.display.show_errors(evaluation, result.etas)
            self.legend.setText(legend_error())
        else:
            self.legend.setText("")
            if len(self.history) and not self.is_running:
                self.show_frame(self.timeline.index)

    # ---- picking -------------------------------------------------------------------------

    def _on_pick(self, view: ShapeView, vertex: int) -> None:
        if self.hints_tool.brushing and view is self.full_view:
            self.hints_tool.paint(vertex)
        elif self.pin_mode:
            self.place_pin(view, vertex)
        elif view is self.full_view:
            self.pick_full_vertex(vertex)
        elif view in self.parts_grid.views:
            self.pick_part_vertex(self.parts_grid.views.index(view), vertex)

    def pick_part_vertex(self, part: int, vertex: int) -> Pick:
        """Mark ``vertex`` of part ``part`` and its match on the full shape."""
        return self.app_model.picks.pick_part_vertex(part, vertex)

    def pick_full_vertex(self, vertex: int) -> Pick:
        """Mark ``vertex`` of the full shape; show which part (and part vertex) matches there."""
        return self.app_model.picks.pick_full_vertex(vertex)

    # ---- pins ----------------------------------------------------------------------------

    pin_mode = property(lambda self: self.action_pin_mode.isChecked())

    def place_pin(self, view: ShapeView, vertex: int) -> None:
        """Pin mode: a part vertex starts a pin, the full vertex picked next finishes it; a
        pick on a pin's marker selects it, the next pick moves it
        (:meth:`~spfc_gui.components.PinsModel.pick`)."""
        from spfc_core.pins import PinError

        if view is not self.full_view and view not in self.parts_grid.views:
            return
        part = None if view is self.full_view else self.parts_grid.views.index(view)
        try:
            text = self.app_model.pins.pick(part, vertex)
        except PinError as exc:
            text = exc.problem
        self.statusBar().showMessage(text, STATUS_MS)

    def _on_pin_selected(self, index) -> None:
        """Mark the pin selected to be moved on both shapes (white), or clear the marks."""
        marker = None if index is None else self.app_model.pins.markers()[index]
        self.full_view.mark_vertex(None if marker is None else marker.full_vertex)
        for i, v in enumerate(self.parts_grid.views):
            on = marker is not None and marker.part == i
            v.mark_vertex(marker.part_vertex if on else None)

    def _on_pin_pending(self, part, vertex) -> None:
        for i, v in enumerate(self.parts_grid.views):
            v.mark_vertex(vertex if i == part else None, PIN_COLOR)
        if part is not None:
            self.statusBar().showMessage(
                f"{self.model.part_names[part]} vertex {vertex}: now pick its match on the "
                "full shape",
                STATUS_MS,
            )

    def _show_pins(self) -> None:
        """Numbered pin markers on the full shape and on every part."""
        markers = self.app_model.pins.markers()
        self.full_view.show_pins([(m.number, m.full_vertex) for m in markers])
        for i, v in enumerate(self.parts_grid.views):
            v.show_pins([(m.number, m.part_vertex) for m in markers if m.part == i])

    @property
    def last_pick(self) -> Pick | None:
        """The last :class:`~spfc_gui.components.Pick`."""
        return self.app_model.picks.last

    def _on_picked(self, pick: Pick | None) -> None:
        if pick is None:
            return
        has_result = self.model.result is not None
        if pick.on == "part":
            for i, v in enumerate(self.parts_grid.views):
                v.mark_vertex(pick.part_vertex if i == pick.part else None, "#ffffff")
            full_mark = pick.full_vertex if has_result else None
            self.full_view.mark_vertex(full_mark, palette.part_color(pick.part))
        else:
            self.full_view.mark_vertex(pick.full_vertex, "#ffffff")
            if has_result:
                for i, v in enumerate(self.parts_grid.views):
                    v.mark_vertex(pick.part_vertex if i == pick.part else None, "#ffffff")
        self.statusBar().showMessage(pick.text, STATUS_MS)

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
        """Reset the camera of every view (each fitted to its own shape)."""
        linked = self.camera_link.enabled
        self.camera_link.enabled = False
        try:
            for view in self.shape_views:
                view.reset_view()
        finally:
            self.camera_link.enabled = linked

    def set_cameras_linked(self, linked: bool) -> None:
        """Rotate all views together (on) or each on its own (off)."""
        display = self.app_model.display
        if display.cameras_linked == bool(linked):
            self._on_display_changed("cameras_linked")  # re-sync the views
        else:
            display.set_cameras_linked(linked)

    def grab(self, rectangle: QRect | None = None) -> QPixmap:
        """``QWidget.grab``, with the pictures of the native 3D views painted in
        (:func:`~spfc_gui._qt.grab.grab_with_views`)."""
        rect = QRect(QPoint(0, 0), QSize(-1, -1)) if rectangle is None else QRect(rectangle)
        origin = rect.topLeft() if rect.isValid() else QPoint(0, 0)
        return grab_with_views(self, self.shape_views, lambda: QMainWindow.grab(self, rect), origin)

    def save_screenshot(self, path: str | Path) -> Path:
        """Render every view and save a PNG of the whole window (atomically).

        Raises
        ------
        OSError
            If the image cannot be written.
        """
        self.render_all()
        self.error_curve.wait_rendered()
        QApplication.processEvents()
        image = self.grab()

        return write_png(image, path)

    # ---- export --------------------------------------------------------------------------

    def export_correspondences(self, outdir: str | Path) -> list[Path] | None:
        """Write the files of ``spfc match`` into ``outdir`` (atomically); ``None`` on error.

        A folder holding an earlier run is replaced only after a yes to "Replace the earlier
        run?"; a folder with other files is refused with the core's message (nothing deleted).
        """
        from spfc_core.export import holds_run

        if self.model.result is None or self.model.full is None:
            self.show_error("Nothing to export", "run Match first")
            return None
        overwrite = holds_run(outdir)
        if overwrite:
            answer = QMessageBox.question(
                self,
                "Replace the earlier run?",
                f"{outdir} holds an earlier spfc run. Replace that run's files with this one?",
                QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No,
                QMessageBox.StandardButton.No,
            )
            if answer != QMessageBox.StandardButton.Yes:
                self.statusBar().showMessage(f"Export cancelled: {outdir} left as it was", 8000)
                return None
        QApplication.setOverrideCursor(Qt.CursorShape.WaitCursor)
        try:  # export_result is atomic: a failure leaves outdir as it was
            written = self.model.export(outdir, overwrite=overwrite)
        except (SPFCError, OSError, ValueError) as exc:
            self.show_error("Export failed", f"{outdir}: {exc}")
            return None
        finally:
            QApplication.restoreOverrideCursor()
        self.statusBar().showMessage(f"Exported {len(written)} files to {outdir}", 10000)
        return written

    # ---- closing -------------------------------------------------------------------------

    def close_plotters(self) -> None:
        """Stop a run, stop observing the model and release every VTK render window."""
        if self._closed:
            return
        self._closed = True
        # the wait is normally < 0.2 s; if the solver is slow, do not look frozen meanwhile
        self.runner.close(before_wait=self.hide)
        self._live_timer.stop()
        self.timeline.pause()
        self._disconnect_model()
        self.display_bar.detach()
        self.camera_link.clear()
        self.full_view.close_plotter()
        self.parts_grid.close_plotters()

    def showEvent(self, event) -> None:  # noqa: N802 (Qt name)
        super().showEvent(event)
        if not is_frozen():
            QTimer.singleShot(0, freeze_long_lived_objects)

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802 (Qt name)
        """Cancel a run and wait for it, then close the plotters.

        With :attr:`ask_before_discarding` (the ``spfc-gui`` app), an unsaved result is not
        thrown away without a yes to "Quit without saving?".
        """
        if (
            self.ask_before_discarding
            and not self._closed
            and self.app_model.unsaved
            and not self.confirm(
                "Quit without saving?",
                "The result is not saved in a session file (File ▸ Save session…). Quit anyway?",
            )
        ):
            event.ignore()
            return
        self.close_plotters()
        super().closeEvent(event)


def _local_paths(mime) -> list[str]:
    if not mime.hasUrls():
        return []
    return [u.toLocalFile() for u in mime.urls() if u.isLocalFile()]
