"""Inspection widgets shown when ground truth is loaded: IoU table, cumulative error curve and
the legends of the inspection display modes."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PySide6.QtCore import QSize, Qt, QTimer, Signal
from PySide6.QtGui import QBrush, QColor, QImage, QPainter
from PySide6.QtWidgets import (
    QHeaderView,
    QSizePolicy,
    QTableWidget,
    QTableWidgetItem,
    QWidget,
)

from .. import coloring, palette
from ..components.inspection import MEAN_LABEL, InspectionRow

log = logging.getLogger(__name__)

COLUMNS = ("Part", "IoU", "Mean err.", "≤ 0.05", "≤ 0.075", "Conf.")

FLAG_BACKGROUND = "#f2b84b"
"""Background of a flagged part's row (its confidence is below the threshold)."""
FLAG_FOREGROUND = "#1a1a1a"

SUMMARY_TEXT = {"pooled": "all points\n(pooled)", "mean": "mean over\nparts"}
"""The summary rows' labels as shown: on two lines, so that the narrow dock keeps the numbers."""

SUMMARY_TOOLTIPS = {
    "pooled": "Every evaluated point of every part counts once (as `spfc match` reports)",
    "mean": "Mean of the per-part values: every part counts the same",
}

CURVE_DPI = 90
"""Dots per inch of the error-curve figure (at device pixel ratio 1)."""

RESIZE_DELAY_MS = 120
"""The curves are drawn again this long after the last resize."""


def _fmt(x: float, pct: bool = False, digits: int = 3) -> str:
    if x is None or not np.isfinite(x):
        return "–"
    return f"{100 * x:.1f}%" if pct else f"{x:.{digits}f}"


class IouTable(QTableWidget):
    """One row per evaluated part (IoU, mean geodesic error, fractions below 0.05 and 0.075,
    confidence), then the pooled row and the mean over parts
    (:func:`~spfc_gui.components.inspection_rows`). A flagged part's row is painted in
    :data:`FLAG_BACKGROUND`, its tooltip saying why.

    Parameters
    ----------
    parent : QWidget, optional
    """

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(0, len(COLUMNS), parent)
        self.setHorizontalHeaderLabels(COLUMNS)
        self.verticalHeader().setVisible(False)
        self.verticalHeader().setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        header = self.horizontalHeader()
        header.setSectionResizeMode(QHeaderView.ResizeMode.ResizeToContents)
        header.setSectionResizeMode(0, QHeaderView.ResizeMode.Stretch)  # names elide
        self.setEditTriggers(QTableWidget.EditTrigger.NoEditTriggers)
        self.setAlternatingRowColors(True)
        self.rows: list[InspectionRow] = []

    def set_rows(self, rows: Sequence[InspectionRow]) -> None:
        """Show these rows (summary rows in italics, with a tooltip saying what they mean)."""
        self.rows = list(rows)
        self.setRowCount(len(self.rows))
        for r, row in enumerate(self.rows):
            v = row.values
            label = SUMMARY_TEXT.get(row.kind, row.label)
            texts = (
                label,
                _fmt(v[0]),
                _fmt(v[1]),
                _fmt(v[2], True),
                _fmt(v[3], True),
                _fmt(row.confidence, digits=2),
            )
            for c, text in enumerate(texts):
                item = QTableWidgetItem(text)
                if row.kind != "part":
                    font = item.font()
                    font.setItalic(True)
                    item.setFont(font)
                    item.setToolTip(SUMMARY_TOOLTIPS[row.kind])
                elif row.tooltip:
                    item.setToolTip(row.tooltip)
                if row.flagged:
                    item.setBackground(QBrush(QColor(FLAG_BACKGROUND)))
                    item.setForeground(QBrush(QColor(FLAG_FOREGROUND)))
                self.setItem(r, c, item)

    def cell_text(self, row: int, col: int) -> str:
        """Text of one cell ("" when empty)."""
        item = self.item(row, col)
        return "" if item is None else item.text()


def render_curves(
    thresholds: np.ndarray,
    names: Sequence[str],
    curves: Sequence[np.ndarray | None],
    width_px: int,
    height_px: int,
    dpi: float = CURVE_DPI,
) -> np.ndarray:
    """Draw the cumulative error curves into an ``(h, w, 4)`` uint8 RGBA image.

    Pure matplotlib (``Figure`` + Agg canvas, no pyplot, no Qt): safe to call from a worker
    thread, one figure per call. One curve per part in its colour (``None`` entries are
    skipped), and their mean when there are several.
    """
    width_px, height_px = max(int(width_px), 40), max(int(height_px), 40)
    figure = Figure(figsize=(width_px / dpi, height_px / dpi), dpi=dpi)
    FigureCanvasAgg(figure)
    ax = figure.add_subplot(111)
    drawn = []
    for i, (name, c) in enumerate(zip(names, curves, strict=True)):
        if c is None:
            continue
        ax.plot(thresholds, c, color=palette.part_color(i), lw=1.5, label=name)
        drawn.append(c)
    if len(drawn) > 1:
        ax.plot(thresholds, np.nanmean(drawn, axis=0), "k--", lw=1.2, label=MEAN_LABEL)
    ax.set_xlim(0, float(thresholds[-1]) if len(thresholds) else 0.25)
    ax.set_ylim(0, 1)
    ax.set_xlabel("geodesic error", fontsize=8)
    ax.set_ylabel("% correspondences", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)
    if drawn:
        ax.legend(fontsize=7, loc="lower right")
    figure.tight_layout(pad=0.4)
    figure.canvas.draw()
    return np.asarray(figure.canvas.buffer_rgba()).copy()


class ErrorCurve(QWidget):
    """Cumulative geodesic-error curves (fraction of points with error ≤ threshold).

    The figure is drawn by matplotlib's Agg renderer in a worker thread
    (:func:`render_curves`, 60–200 ms on this kind of machine, which would block the GUI
    thread) and shown as an image; a resize draws it again at the new size. The newest
    request wins: a result that arrives after a newer :meth:`set_curves` or resize is dropped.

    Attributes
    ----------
    n_curves : int
        Number of part curves of the last :meth:`set_curves` (shown or being drawn).
    """

    _rendered = Signal(int, object)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setMinimumSize(160, 120)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.n_curves = 0
        self._data: tuple = (np.zeros(0), [], [])
        self._image: QImage | None = None
        self._generation = 0
        self._pending: Future | None = None
        self._shown_generation = -1
        self._rendered.connect(self._on_rendered, Qt.ConnectionType.QueuedConnection)
        self._resize_timer = QTimer(self)
        self._resize_timer.setSingleShot(True)
        self._resize_timer.setInterval(RESIZE_DELAY_MS)
        self._resize_timer.timeout.connect(self._request)
        self.set_curves(np.zeros(0), [], [])

    def sizeHint(self) -> QSize:  # noqa: N802 (Qt name)
        return QSize(288, 198)

    def set_curves(
        self, thresholds: np.ndarray, names: Sequence[str], curves: Sequence[np.ndarray | None]
    ) -> None:
        """Show one curve per part in its colour (``None`` entries are skipped) and the mean.

        Returns at once; the picture follows when the worker thread has drawn it
        (:meth:`wait_rendered` waits for it).
        """
        names = list(names)
        curves = [None if c is None else np.array(c, dtype=np.float64) for c in curves]
        if len(names) != len(curves):
            raise ValueError(f"{len(names)} names for {len(curves)} curves")
        self._data = (np.array(thresholds, dtype=np.float64), names, curves)
        self.n_curves = sum(c is not None for c in curves)
        self._request()

    def _request(self) -> None:
        self._generation += 1
        ratio = self.devicePixelRatioF()
        size = self.size()
        w, h = round(size.width() * ratio), round(size.height() * ratio)
        job = (self._generation, *self._data, w, h, CURVE_DPI * ratio)
        self._pending = _executor().submit(_render_job, job)
        self._pending.add_done_callback(self._deliver)

    def _deliver(self, future: Future) -> None:  # worker thread
        if future.cancelled():
            return
        try:
            generation, image = future.result()
        except Exception:  # noqa: BLE001 (a failed picture must not take the app down)
            log.exception("drawing the error curves failed")
            return
        try:
            self._rendered.emit(generation, image)
        except RuntimeError:  # the widget was deleted meanwhile
            pass

    def _on_rendered(self, generation: int, image: np.ndarray) -> None:
        if generation != self._generation or generation <= self._shown_generation:
            return  # a newer picture was asked for
        self._show_image(generation, image)

    def _show_image(self, generation: int, image: np.ndarray) -> None:
        h, w = image.shape[:2]
        qimage = QImage(image.data, w, h, 4 * w, QImage.Format.Format_RGBA8888).copy()
        qimage.setDevicePixelRatio(self.devicePixelRatioF())
        self._image = qimage
        self._shown_generation = generation
        self.update()

    @property
    def rendered(self) -> bool:
        """True when the picture shown is the one of the last request."""
        return self._shown_generation == self._generation

    def wait_rendered(self, timeout_s: float = 10.0) -> bool:
        """Block until the last requested picture is drawn and shown (screenshots, tests)."""
        future = self._pending
        if future is None:
            return self.rendered
        try:
            generation, image = future.result(timeout=timeout_s)
        except Exception:  # noqa: BLE001
            return False
        if generation == self._generation and not self.rendered:
            self._show_image(generation, image)
        return self.rendered

    def image_array(self) -> np.ndarray | None:
        """The picture shown, ``(h, w, 4)`` uint8 RGBA (``None`` before the first one)."""
        if self._image is None:
            return None
        img = self._image.convertToFormat(QImage.Format.Format_RGBA8888)
        h, w, bpl = img.height(), img.width(), img.bytesPerLine()
        buf = np.frombuffer(img.constBits(), dtype=np.uint8, count=h * bpl).reshape(h, bpl)
        return buf[:, : 4 * w].reshape(h, w, 4).copy()

    def resizeEvent(self, event) -> None:  # noqa: N802 (Qt name)
        super().resizeEvent(event)
        self._resize_timer.start()  # draw again once the size settles

    def paintEvent(self, event) -> None:  # noqa: N802 (Qt name)
        painter = QPainter(self)
        try:
            painter.fillRect(self.rect(), self.palette().color(self.backgroundRole()))
            if self._image is not None:
                painter.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform)
                painter.drawImage(self.rect(), self._image)
        finally:
            painter.end()


def _render_job(job: tuple) -> tuple[int, np.ndarray]:
    generation, thresholds, names, curves, w, h, dpi = job
    return generation, render_curves(thresholds, names, curves, w, h, dpi)


_EXECUTOR: ThreadPoolExecutor | None = None


def _executor() -> ThreadPoolExecutor:
    """The one worker thread that draws figures (matplotlib objects stay in it)."""
    global _EXECUTOR
    if _EXECUTOR is None:
        _EXECUTOR = ThreadPoolExecutor(max_workers=1, thread_name_prefix="spfc-figures")
    return _EXECUTOR


# ---- legends of the display modes ------------------------------------------------------------


def _swatch(color: str, text: str) -> str:
    return f'<span style="color:{color}">&#9632;</span>&nbsp;{text}'


def legend_tpfpfn() -> str:
    """Rich text legend of the TP / FP / FN mode."""
    c = coloring.TP_FP_FN_COLORS
    return " &nbsp; ".join(
        [
            _swatch(palette.part_color(0), "TP (part colour)"),
            _swatch(c["FP"], "FP"),
            _swatch(c["FN"], "FN"),
            _swatch(c["TN"], "TN"),
        ]
    )


def legend_error() -> str:
    """Rich text legend of the geodesic-error heat map."""
    from matplotlib import colormaps

    cm = colormaps["inferno"]
    cells = "".join(
        f'<span style="color:#{_hex_rgb(r, g, b)}">&#9608;</span>'
        for r, g, b, _ in (cm(s) for s in np.linspace(0, 1, 6))
    )
    return f"geodesic error: 0 {cells} ≥ {coloring.ERROR_VMAX:g} &nbsp; (grey: no ground truth)"


def _hex_rgb(r: float, g: float, b: float) -> str:
    """``rrggbb`` hex digits of an RGB colour with components in [0, 1]."""
    return f"{int(255 * r):02x}{int(255 * g):02x}{int(255 * b):02x}"
