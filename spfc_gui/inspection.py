"""Inspection widgets shown when ground truth is loaded: IoU table and cumulative error curve."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_qtagg import FigureCanvasQTAgg
from matplotlib.figure import Figure
from PySide6.QtWidgets import QHeaderView, QTableWidget, QTableWidgetItem, QWidget

from . import palette

COLUMNS = ("Part", "IoU", "Mean err.", "≤ 0.05", "≤ 0.075")


def _fmt(x: float, pct: bool = False) -> str:
    if x is None or not np.isfinite(x):
        return "–"
    return f"{100 * x:.1f} %" if pct else f"{x:.3f}"


class IouTable(QTableWidget):
    """One row per part (IoU, mean geodesic error, fractions below 0.05 and 0.075), then the mean.

    Parameters
    ----------
    parent : QWidget, optional
    """

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(0, len(COLUMNS), parent)
        self.setHorizontalHeaderLabels(COLUMNS)
        self.verticalHeader().setVisible(False)
        self.horizontalHeader().setSectionResizeMode(QHeaderView.ResizeMode.Stretch)
        self.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        self.setAlternatingRowColors(True)

    def set_rows(self, names: Sequence[str], evaluation: Sequence) -> None:
        """Fill from :class:`~spfc_gui.worker.PartEvaluation` entries (``None`` = no GT)."""
        rows = [(n, e) for n, e in zip(names, evaluation, strict=True) if e is not None]
        self.setRowCount(len(rows) + (1 if rows else 0))
        values = []
        for r, (name, ev) in enumerate(rows):
            s = ev.summary
            v = (ev.iou, s["mean_geodesic_error"], s["frac_below_0.05"], s["frac_below_0.075"])
            values.append(v)
            self._set_row(r, name, v)
        if rows:
            self._set_row(len(rows), "mean", tuple(np.nanmean(np.array(values), axis=0)))

    def _set_row(self, r: int, name: str, v: tuple) -> None:
        texts = (name, _fmt(v[0]), _fmt(v[1]), _fmt(v[2], True), _fmt(v[3], True))
        for c, text in enumerate(texts):
            self.setItem(r, c, QTableWidgetItem(text))

    def cell_text(self, row: int, col: int) -> str:
        """Text of one cell ("" when empty)."""
        item = self.item(row, col)
        return "" if item is None else item.text()


class ErrorCurve(FigureCanvasQTAgg):
    """Cumulative geodesic-error curves (fraction of points with error ≤ threshold)."""

    def __init__(self, parent: QWidget | None = None) -> None:
        self.figure = Figure(figsize=(3.2, 2.2), dpi=90, tight_layout=True)
        super().__init__(self.figure)
        self.setParent(parent)
        self.axes = self.figure.add_subplot(111)
        self.set_curves(np.zeros(0), [], [])

    def set_curves(
        self, thresholds: np.ndarray, names: Sequence[str], curves: Sequence[np.ndarray | None]
    ) -> None:
        """Draw one curve per part in its colour (``None`` entries are skipped) and the mean."""
        ax = self.axes
        ax.clear()
        drawn = []
        for i, (name, c) in enumerate(zip(names, curves, strict=True)):
            if c is None:
                continue
            ax.plot(thresholds, c, color=palette.part_color(i), lw=1.5, label=name)
            drawn.append(c)
        if len(drawn) > 1:
            ax.plot(thresholds, np.nanmean(drawn, axis=0), "k--", lw=1.2, label="mean")
        ax.set_xlim(0, float(thresholds[-1]) if len(thresholds) else 0.25)
        ax.set_ylim(0, 1)
        ax.set_xlabel("geodesic error", fontsize=8)
        ax.set_ylabel("% correspondences", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        if drawn:
            ax.legend(fontsize=7, loc="lower right")
        self.n_curves = len(drawn)
        self.draw_idle()
