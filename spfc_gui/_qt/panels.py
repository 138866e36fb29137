"""The window's side panels: the run panel (parameters, Match / Cancel, progress) and the
inspection panel (IoU table, error curves, legend)."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QSettings, Qt
from PySide6.QtWidgets import (
    QHBoxLayout,
    QLabel,
    QProgressBar,
    QPushButton,
    QSizePolicy,
    QVBoxLayout,
    QWidget,
)

from spfc_core.config import MatchConfig

from ..components.inspection import inspection_rows
from ..components.problem import ProblemModel
from .inspection import ErrorCurve, IouTable
from .params import ParametersPanel

STAGE_LABEL_LINES = 3
"""The stage text under the progress bar has a fixed height of this many lines: a text of
another height would resize the docks, and the error-curve figure with them."""

PROGRESS_STEPS = 1000
"""Resolution of the progress bar."""


class RunPanel(QWidget):
    """Parameters, the Match and Cancel buttons, a progress bar and the stage text.

    Parameters
    ----------
    settings : QSettings
    base_config : MatchConfig or None
        Config whose fields the parameters panel does not show.
    parent : QWidget, optional
    """

    def __init__(
        self, settings: QSettings, base_config: MatchConfig | None, parent: QWidget | None = None
    ) -> None:
        super().__init__(parent)
        self.params = ParametersPanel(settings, base_config, base_config is None, self)
        self.match_button = QPushButton("Match", self)
        self.match_button.setToolTip("Run the solver and the refinement (Ctrl+M)")
        self.cancel_button = QPushButton("Cancel", self)
        self.cancel_button.setEnabled(False)
        self.progress = QProgressBar(self)
        self.progress.setRange(0, PROGRESS_STEPS)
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
        layout = QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addWidget(self.params)
        layout.addLayout(buttons)
        layout.addWidget(self.progress)
        layout.addWidget(self.stage_label)
        layout.addStretch(1)

    def set_running(self, running: bool) -> None:
        """Buttons and parameters for a running (or idle) match."""
        self.match_button.setEnabled(not running)
        self.cancel_button.setEnabled(running)
        self.params.setEnabled(not running)
        if running:
            self.set_progress(0.0, "starting…")

    def set_progress(self, fraction: float | None, text: str, detail: str | None = None) -> None:
        """Bar at ``fraction`` (unchanged when ``None``) with ``text`` (``%p%`` = percent);
        ``detail`` replaces the stage text when given.

        ``QProgressBar.setValue`` repaints synchronously, and with the views'
        QOpenGLWidgets a repaint composites the whole window (about 25 ms on software GL)
        once per snapshot: updates are disabled around it so that it becomes one ordinary,
        coalesced update.
        """
        self.progress.setUpdatesEnabled(False)
        try:
            if fraction is not None:
                self.progress.setValue(round(PROGRESS_STEPS * min(max(fraction, 0.0), 1.0)))
            self.progress.setFormat(text)
        finally:
            self.progress.setUpdatesEnabled(True)
        if detail is not None:
            self.stage_label.setText(detail)


class InspectionPanel(QWidget):
    """IoU table, cumulative error curves and the legend of the display mode.

    Parameters
    ----------
    parent : QWidget, optional
    """

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.iou_table = IouTable(self)
        self.error_curve = ErrorCurve(self)
        self.legend = QLabel(self)
        self.legend.setTextFormat(Qt.TextFormat.RichText)
        self.legend.setWordWrap(True)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.addWidget(self.iou_table, stretch=1)  # room for the parts and two summary rows
        layout.addWidget(self.error_curve, stretch=1)
        layout.addWidget(self.legend)

    def show_problem(self, problem: ProblemModel) -> None:
        """Table and curves of the problem's evaluation (empty without one)."""
        names = problem.part_names
        if problem.is_evaluated:
            evaluation = problem.evaluation
            self.iou_table.set_rows(inspection_rows(names, evaluation, problem.result))
            curves = [None if e is None else np.asarray(e.summary["curve"]) for e in evaluation]
            self.error_curve.set_curves(problem.thresholds, names, curves)
        else:  # without ground truth a result still shows each part's confidence
            no_gt = [None] * len(names)
            rows = inspection_rows(names, no_gt, problem.result) if problem.result else []
            self.iou_table.set_rows(rows)
            self.error_curve.set_curves(np.zeros(0), [], [])
