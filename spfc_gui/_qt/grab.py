"""Window grabs that include native 3D views.

VTK draws a native view (:class:`~spfc_gui._qt.native_view.NativeInteractor`) straight into
its own window, never into Qt's backing store, so ``QWidget.grab`` has nothing there; each such
view is rendered and read back (:meth:`~spfc_gui._qt.views.ShapeView.screenshot`) and drawn at
its place in the grab.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
from PySide6.QtCore import QPoint, QRect
from PySide6.QtGui import QImage, QPainter, QPixmap
from PySide6.QtWidgets import QWidget

from .. import files
from .views import ShapeView


def write_png(image: QPixmap | QImage, path: str | Path) -> Path:
    """Save ``image`` as a PNG at ``path`` (``.png`` added when missing), atomically.

    Raises
    ------
    OSError
        If the folder does not exist or the image cannot be written.
    """
    path = Path(path)
    if path.suffix.lower() != ".png":
        path = path.with_name(path.name + ".png")

    def write(tmp: Path) -> None:
        if not image.save(str(tmp), "PNG"):
            raise OSError(f"{path}: cannot write the screenshot")

    if not path.parent.is_dir():
        raise OSError(f"{path}: folder does not exist")
    return files.atomic_write(path, write)


def grab_with_views(
    window: QWidget, views: Sequence[ShapeView], qt_grab: Callable[[], QPixmap], origin: QPoint
) -> QPixmap:
    """``qt_grab()`` (Qt's own grab of ``window``), with the native views painted in.

    Parameters
    ----------
    window : QWidget
        The grabbed widget.
    views : list of ShapeView
        Its 3D views.
    qt_grab : callable
        Returns Qt's grab (e.g. ``lambda: QMainWindow.grab(window, rect)``).
    origin : QPoint
        Top-left of the grabbed rectangle in ``window``'s coordinates.
    """
    native = [
        v
        for v in views
        if v.native and not getattr(v.plotter, "_closed", True) and v.plotter.isVisible()
    ]
    for view in native:  # Qt's grab paints them too: nothing to render for it
        view.plotter.skip_paint = True
    try:
        pixmap = qt_grab()
    finally:
        for view in native:
            view.plotter.skip_paint = False
    if not native:
        return pixmap
    painter = QPainter(pixmap)
    try:
        for view in native:
            image = np.ascontiguousarray(view.screenshot())
            h, w = image.shape[:2]
            qimage = QImage(image.data, w, h, 3 * w, QImage.Format.Format_RGB888)
            widget = view.plotter
            top_left = widget.mapTo(window, QPoint(0, 0)) - origin
            painter.drawImage(QRect(top_left, widget.size()), qimage)
    finally:
        painter.end()
    return pixmap
