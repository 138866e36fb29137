"""The main window: full shape on the left, the parts in a grid on the right.

The window owns a :class:`~spfc_gui.model.ProblemModel` and observes it; loading goes through
:func:`~spfc_gui.model.load_shapes` (that is, :func:`spfc_core.load_mesh`) and every failure is
reported in a message box, never as a traceback. A run of :func:`spfc_core.pipeline.match`
happens in a child process driven by a :class:`~spfc_gui.worker.MatchWorker` thread (the GUI
thread keeps the GIL); its snapshots are recorded in a
:class:`~spfc_gui.history.History` and shown by a :class:`~spfc_gui.display.Display` at most
every :data:`LIVE_INTERVAL_MS`.
"""

from __future__ import annotations

import gc
import logging
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from PySide6.QtCore import QPoint, QRect, QSettings, QSize, Qt, QThread, QTimer, Signal
from PySide6.QtGui import QAction, QCloseEvent, QImage, QKeySequence, QPainter, QPixmap
from PySide6.QtWidgets import (
    QApplication,
    QCheckBox,
    QComboBox,
    QDockWidget,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QMessageBox,
    QProgressBar,
    QPushButton,
    QSizePolicy,
    QSplitter,
    QToolBar,
    QVBoxLayout,
    QWidget,
)

from spfc_core import InputError, MeshError, Shape, SPFCError
from spfc_core.config import MatchConfig
from spfc_core.progress import Snapshot

from . import coloring, files, palette
from .display import Display
from .history import History
from .inspection import ErrorCurve, IouTable
from .model import ProblemModel, load_shapes
from .params import ParametersPanel, make_settings
from .steps import StepQueue
from .timeline import Timeline
from .views import CameraLink, PartsGrid, ShapeView
from .worker import STARTING_MESSAGE, MatchWorker, RunOutput, start_worker

log = logging.getLogger(__name__)

MESH_FILTER = "Meshes (*.off *.ply *.obj *.stl *.gz);;All files (*)"
GT_FILTER = "Ground truth (*.map *.baryc_gt *.baryc_gt_sym *.gz);;All files (*)"
LIVE_INTERVAL_MS = 50
"""Live η display refresh: at most 20 frames per second (fewer when frames are slow)."""
CLOSE_WAIT_MS = 10_000
STAGE_LABEL_LINES = 3
"""The stage text under the progress bar has a fixed height of this many lines: a text of
another height would resize the docks, and the error-curve figure with them."""
OVERLAY_TEXT = {
    "timeline": "Timeline (η / transfer)",
    "tpfpfn": "TP / FP / FN",
    "error": "Geodesic error",
}


class MainWindow(QMainWindow):
    """SPFC main window.

    Parameters
    ----------
    model : ProblemModel, optional
        The state to show; a new empty one by default.
    parent : QWidget, optional
    settings : QSettings, optional
        Where parameters and recent files are kept (:func:`~spfc_gui.params.make_settings`).
    base_config : MatchConfig, optional
        Config whose fields the parameters panel does not show (e.g. from ``--config``).

    Signals
    -------
    run_started()
    run_finished(object)
        A :class:`~spfc_gui.worker.RunOutput`.
    run_failed(str)
    run_cancelled()
    run_ended(str)
        ``"finished"``, ``"failed"`` or ``"cancelled"``, after the worker thread stopped.
    """

    run_started = Signal()
    run_finished = Signal(object)
    run_failed = Signal(str)
    run_cancelled = Signal()
    run_ended = Signal(str)

    def __init__(
        self,
        model: ProblemModel | None = None,
        parent: QWidget | None = None,
        settings: QSettings | None = None,
        base_config: MatchConfig | None = None,
    ) -> None:
        super().__init__(parent)
        self.model = model if model is not None else ProblemModel(self)
        self.settings = settings if settings is not None else make_settings()
        self._closed = False
        self._last_dir = str(Path.cwd())
        self.history = History()
        self.worker: MatchWorker | None = None
        self.thread: QThread | None = None
        self._outcome = ""
        self._live_dirty = False
        self.steps = StepQueue(self)
        """Steps of showing a finished run, one per event-loop turn (see :meth:`_finish_run`)."""
        self.last_pick: dict | None = None
        self._gt_paths: dict[int, str] = {}
        self.setWindowTitle("SPFC")
        self.resize(1500, 920)
        self.setAcceptDrops(True)
        self._build_views()
        self.display = Display(self.full_view, lambda: self.parts_grid.views)
        self.camera_link = CameraLink()
        self._build_run_dock(base_config)
        self._build_inspection_dock()
        self._build_timeline()
        self._build_menus()
        self._build_status_bar()
        self._live_timer = QTimer(self)
        self._live_timer.setInterval(LIVE_INTERVAL_MS)
        self._live_timer.timeout.connect(self._show_live)
        self._connect_model()
        self._show_model()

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

    def _build_run_dock(self, base_config: MatchConfig | None) -> None:
        self.params = ParametersPanel(self.settings, base_config, base_config is None, self)
        self.match_button = QPushButton("Match", self)
        self.match_button.setToolTip("Run the solver and the refinement (Ctrl+M)")
        self.match_button.clicked.connect(self.start_match)
        self.cancel_button = QPushButton("Cancel", self)
        self.cancel_button.clicked.connect(self.cancel_match)
        self.cancel_button.setEnabled(False)
        self.progress = QProgressBar(self)
        self.progress.setRange(0, 1000)
        self.progress.setValue(0)
        self.progress.setFormat("idle")
        self.progress.setTextVisible(True)
        # its size hint follows the text ("starting solver process…"): a longer text would widen
        # the dock, resize every 3D view and re-render them all at once
        self.progress.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Fixed)
        self.stage_label = QLabel("", self)
        self.stage_label.setWordWrap(True)
        self.stage_label.setAlignment(Qt.AlignmentFlag.AlignLeft | Qt.AlignmentFlag.AlignTop)
        margins = self.stage_label.contentsMargins()
        self.stage_label.setFixedHeight(
            STAGE_LABEL_LINES * self.stage_label.fontMetrics().lineSpacing()
            + margins.top()
            + margins.bottom()
        )
        self.stage_label.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Fixed)
        buttons = QHBoxLayout()
        buttons.addWidget(self.match_button)
        buttons.addWidget(self.cancel_button)
        box = QWidget(self)
        layout = QVBoxLayout(box)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addWidget(self.params)
        layout.addLayout(buttons)
        layout.addWidget(self.progress)
        layout.addWidget(self.stage_label)
        layout.addStretch(1)
        self.run_dock = self._dock("Match", box, Qt.DockWidgetArea.RightDockWidgetArea)

    def _build_inspection_dock(self) -> None:
        self.iou_table = IouTable(self)
        self.error_curve = ErrorCurve(self)
        self.legend = QLabel(self)
        self.legend.setTextFormat(Qt.TextFormat.RichText)
        self.legend.setWordWrap(True)
        box = QWidget(self)
        layout = QVBoxLayout(box)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addWidget(self.iou_table, stretch=2)
        layout.addWidget(self.error_curve, stretch=3)
        layout.addWidget(self.legend)
        self.inspection_dock = self._dock(
            "Inspection (ground truth)", box, Qt.DockWidgetArea.RightDockWidgetArea
        )

    def _dock(self, title: str, widget: QWidget, area) -> QDockWidget:
        dock = QDockWidget(title, self)
        dock.setObjectName(title)
        dock.setWidget(widget)
        dock.setFeatures(
            QDockWidget.DockWidgetFeature.DockWidgetMovable
            | QDockWidget.DockWidgetFeature.DockWidgetFloatable
        )
        self.addDockWidget(area, dock)
        return dock

    def _build_timeline(self) -> None:
        self.timeline = Timeline(self)
        self.timeline.frame_changed.connect(self._on_frame_changed)
        self.overlay_box = QComboBox(self)
        for key, text in OVERLAY_TEXT.items():
            self.overlay_box.addItem(text, key)
        self.overlay_box.currentIndexChanged.connect(lambda _i: self._on_overlay_changed())
        self.transfer_box = QComboBox(self)
        self.transfer_box.addItems(["Colour transfer", "Texture transfer"])
        self.transfer_box.setToolTip("What ZoomOut frames show: colour field or texture")
        self.transfer_box.currentIndexChanged.connect(self._on_transfer_changed)
        self.part_filter = QComboBox(self)
        self.part_filter.setToolTip("TP / FP / FN of all parts or of one part")
        self.part_filter.currentIndexChanged.connect(lambda _i: self._on_overlay_changed())
        self.link_box = QCheckBox("Link cameras", self)
        self.link_box.setChecked(True)
        self.link_box.toggled.connect(self.set_cameras_linked)
        bar = QToolBar("Timeline", self)
        bar.setObjectName("timeline")
        bar.setMovable(False)
        bar.addWidget(self.timeline)
        for w in (self.overlay_box, self.transfer_box, self.part_filter, self.link_box):
            bar.addSeparator()
            bar.addWidget(w)
        self.addToolBar(Qt.ToolBarArea.BottomToolBarArea, bar)
        self.timeline.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Preferred)

    def _build_menus(self) -> None:
        file_menu = self.menuBar().addMenu("&File")
        self.action_open_full = self._action(
            "&Open full shape…", self._ask_open_full, QKeySequence.StandardKey.Open
        )
        self.action_add_parts = self._action("&Add parts…", self._ask_add_parts, "Ctrl+Shift+O")
        self.action_load_gt = self._action("Load &ground truth…", self._ask_load_gt, "Ctrl+G")
        self.action_open_demo = self._action("Open &demo", self.open_demo)
        self.recent_menu = file_menu.addMenu("&Recent problems")
        self.recent_menu.aboutToShow.connect(self._fill_recent_menu)
        self.action_export = self._action("&Export correspondences…", self._ask_export, "Ctrl+E")
        self.action_save_screenshot = self._action(
            "Save &screenshot…", self._ask_screenshot, "Ctrl+Shift+S"
        )
        self.action_quit = self._action("&Quit", self.close, QKeySequence.StandardKey.Quit)
        file_menu.insertActions(
            self.recent_menu.menuAction(),
            [
                self.action_open_full,
                self.action_add_parts,
                self.action_load_gt,
                self.action_open_demo,
            ],
        )
        file_menu.addSeparator()
        file_menu.addActions([self.action_export, self.action_save_screenshot])
        file_menu.addSeparator()
        file_menu.addAction(self.action_quit)
        view_menu = self.menuBar().addMenu("&View")
        self.action_reset_view = self._action("&Reset view", self.reset_views, "R")
        self.action_link = QAction("&Link cameras", self, checkable=True, checked=True)
        self.action_link.toggled.connect(self.link_box.setChecked)
        self.link_box.toggled.connect(self.action_link.setChecked)
        view_menu.addActions([self.action_reset_view, self.action_link])
        run_menu = self.menuBar().addMenu("&Run")
        self.action_match = self._action("&Match", self.start_match, "Ctrl+M")
        self.action_cancel = self._action("&Cancel", self.cancel_match, "Esc")
        run_menu.addActions([self.action_match, self.action_cancel])
        self.file_menu, self.view_menu, self.run_menu = file_menu, view_menu, run_menu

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

    def _connect_model(self) -> None:
        self.model.full_changed.connect(self._on_full_changed)
        self.model.parts_changed.connect(self._on_parts_changed)
        self.model.changed.connect(self._update_status)
        self.model.gts_changed.connect(self._update_inspection)
        self.model.result_changed.connect(self._on_result_changed)

    def _disconnect_model(self) -> None:
        for signal, slot in (
            (self.model.full_changed, self._on_full_changed),
            (self.model.parts_changed, self._on_parts_changed),
            (self.model.changed, self._update_status),
            (self.model.gts_changed, self._update_inspection),
            (self.model.result_changed, self._on_result_changed),
        ):
            signal.disconnect(slot)

    def _show_model(self) -> None:
        self._on_full_changed(self.model.full)
        if self.model.parts:
            self._on_parts_changed(list(self.model.parts))
        self._update_status()
        self._update_inspection()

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
        self.part_filter.blockSignals(True)
        self.part_filter.clear()
        self.part_filter.addItem("All parts", None)
        for i, s in enumerate(shapes):
            self.part_filter.addItem(s.name, i)
        self.part_filter.blockSignals(False)
        self._problem_changed()

    def _problem_changed(self) -> None:
        self.display.set_problem(self.model.full, self.model.n_parts)
        self.camera_link.set_views(self.shape_views)
        self.history = History()
        self.timeline.set_enabled(False)
        self.timeline.label.setText("no run yet")
        self.last_pick = None

    def _update_status(self) -> None:
        self.counts_label.setText(self.model.summary())

    def _on_result_changed(self, _result) -> None:
        self._update_inspection()

    def _update_inspection(self) -> None:
        """IoU table, curves and the inspection modes, when ground truth is loaded."""
        has_gt = self.model.has_ground_truth
        evaluation = self.model.evaluation if self.model.result is not None else []
        evaluated = any(e is not None for e in evaluation)
        self.inspection_dock.setEnabled(has_gt)
        self.inspection_dock.setWindowTitle(
            "Inspection" + ("" if has_gt else ": load ground truth to compare")
        )
        for key in ("tpfpfn", "error"):
            item = self.overlay_box.model().item(self.overlay_box.findData(key))
            item.setEnabled(evaluated)
        names = [p.name for p in self.model.parts]
        if evaluated:
            self.iou_table.set_rows(names, evaluation)
            curves = [None if e is None else np.asarray(e.summary["curve"]) for e in evaluation]
            self.error_curve.set_curves(self.model.thresholds, names, curves)
        else:
            self.iou_table.setRowCount(0)
            self.error_curve.set_curves(np.zeros(0), [], [])
        if not evaluated and self.overlay in ("tpfpfn", "error"):
            self.set_overlay("timeline")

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
        if self._refuse_while_running():
            return False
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
        from .app import find_demo

        try:
            full, parts = find_demo()
        except FileNotFoundError as exc:
            self.show_error("Cannot open the demo", str(exc))
            return False
        gts = [p.with_suffix(".map") for p in parts]
        return self.open_problem(full, parts, [g if g.is_file() else None for g in gts])

    def load_ground_truth(self, paths: Sequence[str | Path]) -> bool:
        """Load ground-truth files for the parts (paired by name, else by order); all or nothing."""
        from spfc_core.datasets import load_ground_truth

        full, parts = self.model.full, self.model.parts
        if full is None or not parts:
            self.show_error("Cannot load ground truth", "load the full shape and the parts first")
            return False
        try:
            index = files.pair_ground_truth(paths, [p.source for p in parts])
            gts = [load_ground_truth(p, full, parts[i]) for p, i in zip(paths, index, strict=True)]
        except (SPFCError, ValueError, OSError) as exc:
            self.show_error("Cannot load ground truth", str(exc))
            return False
        for i, gt in zip(index, gts, strict=True):
            self.model.set_ground_truth(i, gt)
        self._gt_paths = {i: str(p) for i, p in zip(index, paths, strict=True)}
        self.statusBar().showMessage(f"Ground truth loaded for {len(gts)} part(s)", 8000)
        self._remember_problem()
        return True

    def _load(self, paths: Sequence[str | Path]) -> list[Shape] | None:
        if self._refuse_while_running():
            return None
        QApplication.setOverrideCursor(Qt.CursorShape.WaitCursor)
        try:
            shapes, notes = load_shapes(paths)
        except MeshError as exc:
            self.show_error("Cannot load mesh", str(exc))
            return None
        except OSError as exc:
            self.show_error("Cannot load mesh", str(exc))
            return None
        finally:
            QApplication.restoreOverrideCursor()
        if notes:
            self.statusBar().showMessage("; ".join(notes), 15000)
        if paths:
            self._last_dir = str(Path(paths[-1]).resolve().parent)
        return shapes

    def _refuse_while_running(self) -> bool:
        if self.is_running:
            self.show_error("Match is running", "cancel the running match first")
            return True
        return False

    def _remember_problem(self) -> None:
        full, parts = self.model.full, self.model.parts
        if full is None or not parts or not Path(full.source).is_file():
            return
        gts = [
            self._gt_paths.get(i) if g is not None else None for i, g in enumerate(self.model.gts)
        ]
        files.add_recent(self.settings, full.source, [p.source for p in parts], gts)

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

    def _ask_open_full(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open full shape", self._last_dir, MESH_FILTER)
        if path:
            self.open_full(path)

    def _ask_add_parts(self) -> None:
        paths, _ = QFileDialog.getOpenFileNames(self, "Add parts", self._last_dir, MESH_FILTER)
        if paths:
            self.add_parts(paths)

    def _ask_load_gt(self) -> None:
        paths, _ = QFileDialog.getOpenFileNames(
            self, "Load ground truth (one file per part)", self._last_dir, GT_FILTER
        )
        if paths:
            self.load_ground_truth(paths)

    # ---- drag and drop -------------------------------------------------------------------

    def dragEnterEvent(self, event) -> None:  # noqa: N802 (Qt name)
        paths = _local_paths(event.mimeData())
        if paths and all(files.is_mesh(p) or files.is_ground_truth(p) for p in paths):
            event.acceptProposedAction()
        else:
            event.ignore()

    def dropEvent(self, event) -> None:  # noqa: N802 (Qt name)
        paths = _local_paths(event.mimeData())
        event.acceptProposedAction()
        QTimer.singleShot(0, lambda: self.handle_dropped(paths))

    def handle_dropped(self, paths: Sequence[str | Path]) -> bool:
        """Dropped files: the first mesh is the full shape if none is loaded, other meshes are
        parts; ground-truth files are loaded after them."""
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
        """True while a worker thread exists, or while a finished run is being shown."""
        return self.thread is not None or self.steps.busy

    def start_match(self) -> bool:
        """Check the problem, then run the solver and refinement in a worker thread."""
        from spfc_core.pipeline import check_problem

        if self.thread is None and self.steps.busy:
            self.steps.run_all()  # the previous run is still being shown: finish that first
        if self.is_running:
            return False
        full, parts = self.model.full, list(self.model.parts)
        if full is None or not parts:
            self.show_error("Cannot match", "load a full shape and at least one part first")
            return False
        try:
            check_problem(full, parts)
            config = self.params.config()
        except InputError as exc:
            self.show_error("Cannot match", str(exc))
            return False
        self.model.clear_result()
        self.history = History()
        self._outcome = ""
        self.worker = MatchWorker(full, parts, config, self.model.gts)
        self._connect_worker(self.worker)
        self._set_running(True)
        self.progress.setFormat(STARTING_MESSAGE)
        self.stage_label.setText(STARTING_MESSAGE)
        self.thread = start_worker(self.worker, self._on_thread_finished)
        self._live_timer.setInterval(LIVE_INTERVAL_MS)
        self._live_timer.start()
        self.run_started.emit()
        return True

    def _connect_worker(self, w: MatchWorker) -> None:
        q = Qt.ConnectionType.QueuedConnection
        w.snapshot.connect(self._on_snapshot, q)
        w.finished.connect(self._on_run_finished, q)
        w.failed.connect(self._on_run_failed, q)
        w.cancelled.connect(self._on_run_cancelled, q)

    def cancel_match(self) -> None:
        """Ask a running match to stop (it stops at its next check, within about 0.2 s)."""
        if self.worker is not None:
            self.worker.cancel()
            self.progress.setFormat("cancelling…")
            self.cancel_button.setEnabled(False)

    def _set_running(self, running: bool) -> None:
        self.match_button.setEnabled(not running)
        self.action_match.setEnabled(not running)
        self.cancel_button.setEnabled(running)
        self.params.setEnabled(not running)
        for a in (
            self.action_open_full,
            self.action_add_parts,
            self.action_load_gt,
            self.action_open_demo,
            self.action_export,
        ):
            a.setEnabled(not running)
        self.timeline.set_enabled(not running and len(self.history) > 0)
        if running:
            self.progress.setValue(0)
            self.progress.setFormat("starting…")
            self.set_overlay("timeline")

    def _on_snapshot(self, snap: Snapshot) -> None:
        if self._closed:
            return
        label = _snapshot_label(snap)
        if snap.eta is not None:
            self.history.add_eta(snap.stage, label, snap.eta)
        if snap.p2p is not None:
            self.history.add_map(snap.stage, label, snap.p2p)
        self._live_dirty = self._live_dirty or snap.eta is not None or snap.p2p is not None
        self._show_progress(snap, label)

    def _show_progress(self, snap: Snapshot, label: str) -> None:
        cfg = self.worker.config if self.worker is not None else None
        # QProgressBar.setValue repaints synchronously, and with the views' QOpenGLWidgets a
        # repaint composites the whole window (about 25 ms on software GL) once per snapshot:
        # disable updates around it so that it becomes one ordinary, coalesced update
        self._set_progress(int(1000 * _progress_fraction(snap, cfg)), f"{snap.stage} · %p%")
        energy = snap.energies.get("total") if snap.energies else None
        extra = f" · E = {energy:.4g}" if energy is not None else ""
        self.stage_label.setText(f"{label}{extra}\n{snap.message}".strip())

    def _set_progress(self, value: int, text: str) -> None:
        self.progress.setUpdatesEnabled(False)  # see _show_progress
        try:
            self.progress.setValue(value)
            self.progress.setFormat(text)
        finally:
            self.progress.setUpdatesEnabled(True)

    def _show_live(self) -> None:
        """Live timer: show the latest frame (≤ 20 fps)."""
        if self._closed or not self._live_dirty or not len(self.history):
            return
        self._live_dirty = False
        last = len(self.history) - 1
        t0 = time.perf_counter()
        self.display.show_frame(self.history, last)
        # software GL: Qt's repaint costs about as much again as the render; keep the GUI
        # thread at least half idle by spacing frames by 3x the render time (>= 50 ms)
        cost_ms = 1e3 * (time.perf_counter() - t0)
        self._live_timer.setInterval(int(min(max(3 * cost_ms, LIVE_INTERVAL_MS), 500)))
        self.timeline.set_count(len(self.history))
        self.timeline.label.setText(f"{last + 1} frames · live")

    def _on_run_finished(self, output: RunOutput) -> None:
        """The result arrived: show it in short steps (the run ends in :meth:`_finish_run`)."""
        if self._closed:
            return
        self._outcome = "finished"
        self._step("result", lambda: self._show_result(output))
        self._step("result texts", lambda: self._show_result_texts(output))

    def _step(self, name: str, step) -> None:
        """Queue one step of showing a run's end; it is skipped once the window closed."""
        self.steps.add(name, lambda: None if self._closed else step())

    def _show_result(self, output: RunOutput) -> None:
        self.model.set_result(output.result, output.evaluation, output.thresholds, output.report)

    def _show_result_texts(self, output: RunOutput) -> None:
        t = output.result.timings
        self.statusBar().showMessage(
            f"Match finished in {t.get('total', float('nan')):.1f} s "
            f"(solver {t.get('solver', float('nan')):.1f} s, "
            f"refinement {t.get('refine', float('nan')):.1f} s)",
            20000,
        )
        self._set_progress(1000, "done")
        self.stage_label.setText(f"finished in {t.get('total', float('nan')):.1f} s")
        self.run_finished.emit(output)

    def _on_run_failed(self, message: str) -> None:
        if self._closed:
            return
        self._outcome = "failed"
        self.progress.setFormat("failed")
        self.show_error("Match failed", message)
        self.run_failed.emit(message)

    def _on_run_cancelled(self) -> None:
        if self._closed:
            return
        self._outcome = "cancelled"
        self.progress.setFormat("cancelled")
        self.statusBar().showMessage("Match cancelled", 8000)
        self.run_cancelled.emit()

    def _on_thread_finished(self) -> None:
        thread, worker = self.thread, self.worker
        self.thread = self.worker = None
        self._live_timer.stop()
        if thread is not None:
            thread.deleteLater()
        if worker is not None:
            worker.deleteLater()
        if self._closed:
            return
        self._step("last frame", self._show_last_frame)

    def _show_last_frame(self) -> None:
        """Put the replay on the last frame; its views render in steps of their own, then the
        run ends (:meth:`_finish_run`)."""
        n = len(self.history)
        views: list[ShapeView] = []
        if n:
            self.timeline.set_count(n)
            with self.display.deferred_renders() as views:
                frame = self.display.show_frame(self.history, n - 1)
            self.timeline.label.setText(f"{n} / {n} · {frame.label}")
        for view in views:
            self._step("render view", view.render)
        self._step("end of run", self._finish_run)

    def _finish_run(self) -> None:
        self._set_running(False)  # replay, Match and the menus enabled again
        self.run_ended.emit(self._outcome or "failed")

    # ---- frames and display modes --------------------------------------------------------

    @property
    def overlay(self) -> str:
        """Current display mode: ``"timeline"``, ``"tpfpfn"`` or ``"error"``."""
        return self.overlay_box.currentData()

    def set_overlay(self, key: str) -> None:
        """Switch the display mode (see :data:`OVERLAY_TEXT`)."""
        self.overlay_box.setCurrentIndex(self.overlay_box.findData(key))
        self._on_overlay_changed()

    def set_transfer(self, kind: str) -> None:
        """``"colour"`` or ``"texture"`` for the ZoomOut frames."""
        self.transfer_box.setCurrentIndex(0 if kind == "colour" else 1)

    def show_frame(self, index: int) -> None:
        """Show recorded frame ``index`` (in timeline mode) and update the label."""
        if not len(self.history):
            return
        index = max(0, min(index, len(self.history) - 1))
        if not self.is_running and self.timeline.index != index:
            self.timeline.set_count(len(self.history), index)  # no signal: no recursion
        frame = self.display.show_frame(self.history, index)
        self.timeline.label.setText(f"{index + 1} / {len(self.history)} · {frame.label}")

    def _on_frame_changed(self, index: int) -> None:
        if self.is_running or self._closed:
            return
        if self.overlay != "timeline":
            self.overlay_box.setCurrentIndex(self.overlay_box.findData("timeline"))
        self.show_frame(index)

    def _on_transfer_changed(self, index: int) -> None:
        self.display.transfer = "colour" if index == 0 else "texture"
        if self.overlay == "timeline" and not self.is_running and len(self.history):
            self.show_frame(self.timeline.index)

    def _on_overlay_changed(self) -> None:
        if self._closed:
            return
        key = self.overlay
        self.display.only_part = self.part_filter.currentData()
        evaluation = self.model.evaluation
        result = self.model.result
        if key == "tpfpfn" and result is not None:
            self.display.show_confusion(evaluation)
            self.legend.setText(_legend_tpfpfn())
        elif key == "error" and result is not None:
            self.display.show_errors(evaluation, result.etas)
            self.legend.setText(_legend_error())
        else:
            self.legend.setText("")
            if len(self.history) and not self.is_running:
                self.show_frame(self.timeline.index)

    # ---- picking -------------------------------------------------------------------------

    def _on_pick(self, view: ShapeView, vertex: int) -> None:
        if view is self.full_view:
            self.pick_full_vertex(vertex)
        elif view in self.parts_grid.views:
            self.pick_part_vertex(self.parts_grid.views.index(view), vertex)

    def pick_part_vertex(self, part: int, vertex: int) -> dict:
        """Mark ``vertex`` of part ``part`` and its match on the full shape."""
        for i, v in enumerate(self.parts_grid.views):
            v.mark_vertex(vertex if i == part else None, "#ffffff")
        name = self.model.parts[part].name
        info = {"part": part, "part_vertex": vertex, "full_vertex": None}
        result = self.model.result
        if result is not None:
            target = int(result.parts[part].p2p[vertex])
            info["full_vertex"] = target if target >= 0 else None
            self.full_view.mark_vertex(info["full_vertex"], palette.part_color(part))
            text = (
                f"{name} vertex {vertex} → full vertex {target}"
                if target >= 0
                else f"{name} vertex {vertex}: no match"
            )
        else:
            self.full_view.mark_vertex(None)
            text = f"{name} vertex {vertex} (run Match to see its correspondence)"
        self.last_pick = info
        self.statusBar().showMessage(text, 15000)
        return info

    def pick_full_vertex(self, vertex: int) -> dict:
        """Mark ``vertex`` of the full shape; show which part (and part vertex) matches there."""
        self.full_view.mark_vertex(vertex, "#ffffff")
        info = {"full_vertex": vertex, "part": None, "part_vertex": None, "segment": None}
        result, full = self.model.result, self.model.full
        if result is None or full is None:
            self.last_pick = info
            self.statusBar().showMessage(f"full vertex {vertex}", 15000)
            return info
        info["segment"] = int(result.labels[vertex])
        part, pv_ = _nearest_match(full.vertices, result.p2p, vertex)
        info["part"], info["part_vertex"] = part, pv_
        for i, v in enumerate(self.parts_grid.views):
            v.mark_vertex(pv_ if i == part else None, "#ffffff")
        seg = info["segment"]
        seg_name = "null segment" if seg == 0 else f"segment of {self.model.parts[seg - 1].name}"
        match = (
            f"matched by {self.model.parts[part].name} vertex {pv_}"
            if part is not None
            else "no part vertex matches"
        )
        self.last_pick = info
        self.statusBar().showMessage(f"full vertex {vertex}: {seg_name}; {match}", 15000)
        return info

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
        linked = self.camera_link.enabled
        self.camera_link.enabled = False
        try:
            for view in self.shape_views:
                view.reset_view()
        finally:
            self.camera_link.enabled = linked

    def set_cameras_linked(self, linked: bool) -> None:
        """Rotate all views together (on) or each on its own (off)."""
        self.camera_link.enabled = bool(linked)
        if linked and self.shape_views:
            self.camera_link.sync_from(0, render=True)

    def grab(self, rectangle: QRect | None = None) -> QPixmap:
        """``QWidget.grab``, with the pictures of the native 3D views painted in.

        VTK draws a native view straight into its own window, never into Qt's backing store,
        so Qt's grab has nothing there; each such view is rendered and read back
        (:meth:`~spfc_gui.views.ShapeView.screenshot`) and drawn at its place in the grab.
        """
        rect = QRect(QPoint(0, 0), QSize(-1, -1)) if rectangle is None else QRect(rectangle)
        native = [
            v
            for v in self.shape_views
            if v.native and not getattr(v.plotter, "_closed", True) and v.plotter.isVisible()
        ]
        for view in native:  # Qt's grab paints them too: nothing to render for it
            view.plotter.skip_paint = True
        try:
            pixmap = super().grab(rect)
        finally:
            for view in native:
                view.plotter.skip_paint = False
        if not native:
            return pixmap
        origin = rect.topLeft() if rect.isValid() else QPoint(0, 0)
        painter = QPainter(pixmap)
        try:
            for view in native:
                image = np.ascontiguousarray(view.screenshot())
                h, w = image.shape[:2]
                qimage = QImage(image.data, w, h, 3 * w, QImage.Format.Format_RGB888)
                widget = view.plotter
                top_left = widget.mapTo(self, QPoint(0, 0)) - origin
                painter.drawImage(QRect(top_left, widget.size()), qimage)
        finally:
            painter.end()
        return pixmap

    def save_screenshot(self, path: str | Path) -> Path:
        """Render every view and save a PNG of the whole window (atomically).

        Raises
        ------
        OSError
            If the image cannot be written.
        """
        path = Path(path)
        if path.suffix.lower() != ".png":
            path = path.with_name(path.name + ".png")
        self.render_all()
        self.error_curve.wait_rendered()
        QApplication.processEvents()
        image = self.grab()

        def write(tmp: Path) -> None:
            if not image.save(str(tmp), "PNG"):
                raise OSError(f"{path}: cannot write the screenshot")

        if not path.parent.is_dir():
            raise OSError(f"{path}: folder does not exist")
        return files.atomic_write(path, write)

    def _ask_screenshot(self) -> None:
        path, _ = QFileDialog.getSaveFileName(
            self, "Save screenshot", str(Path(self._last_dir) / "spfc.png"), "PNG images (*.png)"
        )
        if not path:
            return
        try:
            saved = self.save_screenshot(path)
        except OSError as exc:
            self.show_error("Cannot save screenshot", str(exc))
            return
        self.statusBar().showMessage(f"Saved {saved}", 8000)

    # ---- export --------------------------------------------------------------------------

    def export_correspondences(self, outdir: str | Path) -> list[Path] | None:
        """Write the files of ``spfc match`` into ``outdir`` (atomically); ``None`` on error."""
        result, full = self.model.result, self.model.full
        if result is None or full is None:
            self.show_error("Nothing to export", "run Match first")
            return None
        try:
            from spfc_core.export import export_result
        except ImportError as exc:
            self.show_error("Cannot export", f"the exporter is not available ({exc})")
            return None
        parts, gts = list(self.model.parts), list(self.model.gts)
        gts_arg = (
            [
                g if g is not None else np.full(p.n_vertices, -1, np.int64)
                for g, p in zip(gts, parts, strict=True)
            ]
            if self.model.report
            else None
        )
        colors = (coloring.part_palette(len(parts)) * 255).round().astype(np.uint8)
        QApplication.setOverrideCursor(Qt.CursorShape.WaitCursor)
        try:  # export_result is atomic: a failure leaves outdir as it was
            written = export_result(
                outdir,
                full,
                parts,
                result,
                gts=gts_arg,
                evaluation=self.model.report,
                colors=colors,
                report_extra={"command": "spfc-gui export"},
            )
        except (SPFCError, OSError, ValueError) as exc:
            self.show_error("Export failed", f"{outdir}: {exc}")
            return None
        finally:
            QApplication.restoreOverrideCursor()
        written = list(written.values())
        self.statusBar().showMessage(f"Exported {len(written)} files to {outdir}", 10000)
        return written

    def _ask_export(self) -> None:
        outdir = QFileDialog.getExistingDirectory(
            self, "Export correspondences to folder", self._last_dir
        )
        if outdir:
            self.export_correspondences(outdir)

    # ---- closing -------------------------------------------------------------------------

    def close_plotters(self) -> None:
        """Stop a run, stop observing the model and release every VTK render window."""
        if self._closed:
            return
        self._closed = True
        self.steps.clear()  # a finished run still being shown: the rest would touch closed views
        self._stop_worker()
        self._live_timer.stop()
        self.timeline.pause()
        self._disconnect_model()
        self.camera_link.clear()
        self.full_view.close_plotter()
        self.parts_grid.close_plotters()

    def _stop_worker(self) -> None:
        """Cancel the run and wait for its thread (never terminate it: that can crash).

        The worker kills a solver process that has not stopped
        :data:`~spfc_gui.worker.CANCEL_KILL_S` after the cancel, so the wait is bounded
        (normally < 0.5 s).
        """
        if self.thread is None:
            return
        self.worker.cancel()
        self.hide()  # the wait is normally < 0.2 s; if the solver is slow, do not look frozen
        while not self.thread.wait(CLOSE_WAIT_MS):
            log.warning(
                "the match worker did not stop %d s after cancel; still waiting",
                CLOSE_WAIT_MS // 1000,
            )

    def showEvent(self, event) -> None:  # noqa: N802 (Qt name)
        super().showEvent(event)
        if not _gc_state["frozen"]:
            QTimer.singleShot(0, freeze_long_lived_objects)

    def closeEvent(self, event: QCloseEvent) -> None:  # noqa: N802 (Qt name)
        """Cancel a run and wait for it, then close the plotters."""
        self.close_plotters()
        super().closeEvent(event)


# ---- helpers -------------------------------------------------------------------------------

_gc_state = {"frozen": False}


def freeze_long_lived_objects() -> None:
    """Collect garbage once, then exempt every object alive now from later collections.

    After start-up the GUI process holds about 230,000 long-lived, GC-tracked Python objects
    (Qt, VTK, pyvista, matplotlib, scipy wrappers and modules): a full collection of them
    took 75 ms at the start of a Match (``bench_gui.py --match --gaps``; 120–145 ms on a
    busier machine), in whichever thread happened to allocate, and blocked the GUI thread.
    ``gc.freeze()`` moves them to the permanent generation, so later collections only look
    at what was created since (under 1 ms). Done once per process, when the first window is
    shown (the one-time collection is part of the start-up).
    """
    if _gc_state["frozen"]:
        return
    _gc_state["frozen"] = True
    t0 = time.perf_counter()
    gc.collect()
    gc.freeze()
    log.debug(
        "gc.freeze: %d objects frozen in %.0f ms",
        gc.get_freeze_count(),
        1e3 * (time.perf_counter() - t0),
    )


def _local_paths(mime) -> list[str]:
    if not mime.hasUrls():
        return []
    return [u.toLocalFile() for u in mime.urls() if u.isLocalFile()]


def _snapshot_label(snap: Snapshot) -> str:
    if snap.stage in ("q-step", "z-step"):
        return f"solver {snap.stage} · outer {snap.outer} · it {snap.inner}"
    if snap.stage == "solver":
        return f"solver · outer {snap.outer} done" if snap.outer else "solver · initial η"
    if snap.stage == "zoomout":
        k = f" · k {snap.k_part}→{snap.k_full}" if snap.k_part is not None else ""
        part = f"part {snap.inner} " if snap.inner else ""
        return f"ZoomOut {part}step {snap.outer + 1}{k}"
    if snap.stage == "done":
        return "final result"
    return snap.message or snap.stage


def _progress_fraction(snap: Snapshot, cfg: MatchConfig | None) -> float:
    """Rough overall progress: setup 5 %, solver to 70 %, refinement to 100 %."""
    if snap.stage == "done":
        return 1.0
    if snap.stage == "setup" or cfg is None:
        return 0.02
    if snap.stage in ("q-step", "z-step", "solver"):
        n = max(cfg.solver.max_outer, 1)
        inner = min(snap.inner / max(cfg.solver.z_maxiter, 1), 1.0)
        return 0.05 + 0.65 * min((max(snap.outer - 1, 0) + 0.5 * inner) / n, 1.0)
    if snap.stage == "zoomout" and snap.k_part is not None:
        zo = cfg.refine.zoomout
        end = zo.k_end or cfg.solver.k
        return 0.7 + 0.3 * min(max((snap.k_part - zo.k0) / max(end - zo.k0, 1), 0.0), 1.0)
    if snap.stage == "evaluate":
        return 0.99
    return 0.7


def _nearest_match(
    vertices: np.ndarray, p2p: Sequence[np.ndarray], vertex: int
) -> tuple[int | None, int | None]:
    """Part and part vertex whose match is closest (in 3D) to full ``vertex``."""
    best = (np.inf, None, None)
    target = vertices[vertex]
    for i, m in enumerate(p2p):
        valid = np.flatnonzero(m >= 0)
        if not len(valid):
            continue
        d = np.linalg.norm(vertices[m[valid]] - target, axis=1)
        j = int(np.argmin(d))
        if d[j] < best[0]:
            best = (d[j], i, int(valid[j]))
    return best[1], best[2]


def _swatch(color: str, text: str) -> str:
    return f'<span style="color:{color}">&#9632;</span>&nbsp;{text}'


def _legend_tpfpfn() -> str:
    c = coloring.TP_FP_FN_COLORS
    return " &nbsp; ".join(
        [
            _swatch(palette.part_color(0), "TP (part colour)"),
            _swatch(c["FP"], "FP"),
            _swatch(c["FN"], "FN"),
            _swatch(c["TN"], "TN"),
        ]
    )


def _legend_error() -> str:
    stops = np.linspace(0, 1, 6)
    from matplotlib import colormaps

    cm = colormaps["inferno"]
    cells = "".join(
        f'<span style="color:#{_hex_rgb(r, g, b)}">&#9608;</span>'
        for r, g, b, _ in (cm(s) for s in stops)
    )
    return f"geodesic error: 0 {cells} ≥ {coloring.ERROR_VMAX:g} &nbsp; (grey: no ground truth)"


def _hex_rgb(r: float, g: float, b: float) -> str:
    """``rrggbb`` hex digits of an RGB colour with components in [0, 1]."""
    return f"{int(255 * r):02x}{int(255 * g):02x}{int(255 * b):02x}"
