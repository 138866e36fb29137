"""3D views: one :class:`ShapeView` per shape, and the :class:`PartsGrid` of part views.

A view draws a :class:`~spfc_core.Shape` as a ``pyvista.PolyData`` built from the shape's own
arrays (same vertex order, no merging), with the shape's area-weighted vertex normals, so a
per-vertex array written later into :attr:`ShapeView.mesh` (η, colour transfer, errors) lines
up with the solver's vertex indices. All methods must run in the GUI thread.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from html import escape

import numpy as np
import pyvista as pv
from PySide6.QtCore import Qt
from PySide6.QtWidgets import QFrame, QGridLayout, QLabel, QVBoxLayout, QWidget
from pyvistaqt import QtInteractor

from spfc_core import Shape

from . import palette

MESH_ACTOR = "shape"
"""Actor name of the shape's surface in its plotter."""


def shape_to_polydata(shape: Shape) -> pv.PolyData:
    """Convert a shape to a triangle ``PolyData`` with the same vertex order.

    Parameters
    ----------
    shape : Shape
        The shape, ``n`` vertices and ``f`` triangles.

    Returns
    -------
    pyvista.PolyData
        ``n`` points, ``f`` triangles, active point normals ``"Normals"`` of shape ``(n, 3)``.
    """
    cells = np.empty((shape.n_faces, 4), dtype=np.int64)
    cells[:, 0] = 3
    cells[:, 1:] = shape.faces
    mesh = pv.PolyData(np.array(shape.vertices, dtype=np.float64), cells.ravel())
    mesh.point_data["Normals"] = np.array(shape.vertex_normals, dtype=np.float64)
    mesh.point_data.active_normals_name = "Normals"
    return mesh


class ShapeView(QFrame):
    """A titled 3D view of one shape.

    Parameters
    ----------
    placeholder : str
        Text shown in the view while no shape is set.
    parent : QWidget, optional
    """

    def __init__(self, placeholder: str = "", parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.setFrameShape(QFrame.Shape.StyledPanel)
        self.shape: Shape | None = None
        self.mesh: pv.PolyData | None = None
        self.color = palette.FULL_COLOR
        self._placeholder = placeholder
        self.title = QLabel(self)
        self.title.setTextFormat(Qt.TextFormat.RichText)
        self.plotter = QtInteractor(self, auto_update=False)
        self.plotter.set_background(palette.BACKGROUND)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.setSpacing(2)
        layout.addWidget(self.title)
        layout.addWidget(self.plotter.interactor, stretch=1)
        self._show_placeholder()

    # ---- content -------------------------------------------------------------------------

    def set_shape(self, shape: Shape, color: str) -> None:
        """Show ``shape`` in ``color`` (``#rrggbb``), replacing what was shown."""
        self.shape, self.color = shape, color
        self.mesh = shape_to_polydata(shape)
        self.plotter.clear_actors()
        self.plotter.add_mesh(
            self.mesh, color=color, name=MESH_ACTOR, interpolation="gouraud",
            smooth_shading=False, reset_camera=False,
        )
        self._set_title(shape.name, f"{shape.n_vertices:,} vertices, {shape.n_faces:,} faces")
        self.reset_view()

    def clear_shape(self) -> None:
        """Remove the shape and show the placeholder text."""
        self.shape = self.mesh = None
        self.plotter.clear_actors()
        self._show_placeholder()
        self.render()

    def _show_placeholder(self) -> None:
        self._set_title("", "")
        if self._placeholder:
            self.plotter.add_text(self._placeholder, position="upper_left", font_size=10,
                                  color=palette.TEXT_COLOR, name="placeholder")

    def _set_title(self, name: str, details: str) -> None:
        if not name:
            self.title.setText("&nbsp;")
            return
        swatch = f'<span style="color:{self.color}; font-size:14pt">&#9632;</span>'
        self.title.setText(f"{swatch} <b>{escape(name)}</b> &nbsp;<small>{escape(details)}</small>")

    # ---- camera and rendering ------------------------------------------------------------

    def reset_view(self) -> None:
        """Isometric camera fitted to the shape; renders."""
        self.plotter.view_isometric(render=False)
        self.plotter.reset_camera(render=False)
        self.render()

    def render(self) -> None:
        """Render now (GUI thread only)."""
        self.plotter.render()

    def close_plotter(self) -> None:
        """Release the VTK render window; the view must not be used afterwards."""
        self.plotter.close()

    @property
    def n_points(self) -> int:
        """Number of points drawn (0 when empty)."""
        return 0 if self.mesh is None else int(self.mesh.n_points)


class PartsGrid(QWidget):
    """The part views, in a grid of ``ceil(sqrt(n))`` columns, one colour per part.

    Parameters
    ----------
    parent : QWidget, optional
    """

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.views: list[ShapeView] = []
        self._grid = QGridLayout(self)
        self._grid.setContentsMargins(0, 0, 0, 0)
        self._grid.setSpacing(4)
        self._empty = QLabel("No parts loaded: File ▸ Add parts", self)
        self._empty.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self._grid.addWidget(self._empty, 0, 0)

    def set_parts(self, shapes: Sequence[Shape]) -> None:
        """Show one view per shape, reusing existing views (part ``i`` gets colour ``i``)."""
        while len(self.views) > len(shapes):
            view = self.views.pop()
            self._grid.removeWidget(view)
            view.close_plotter()
            view.deleteLater()
        while len(self.views) < len(shapes):
            self.views.append(ShapeView(parent=self))
        self._relayout()
        for i, (view, shape) in enumerate(zip(self.views, shapes, strict=True)):
            view.set_shape(shape, palette.part_color(i))

    def _relayout(self) -> None:
        for view in self.views:
            self._grid.removeWidget(view)
        self._empty.setVisible(not self.views)
        n_cols = max(1, math.ceil(math.sqrt(len(self.views))))
        for i, view in enumerate(self.views):
            self._grid.addWidget(view, i // n_cols, i % n_cols)
        for c in range(self._grid.columnCount()):
            self._grid.setColumnStretch(c, 1 if c < n_cols else 0)

    def reset_views(self) -> None:
        """Reset every part camera."""
        for view in self.views:
            view.reset_view()

    def close_plotters(self) -> None:
        """Close every part plotter."""
        for view in self.views:
            view.close_plotter()
