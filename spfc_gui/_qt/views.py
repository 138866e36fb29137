"""3D views: one :class:`ShapeView` per shape, and the :class:`PartsGrid` of part views.

A view draws a :class:`~spfc_core.Shape` as a ``pyvista.PolyData`` built from the shape's own
arrays (same vertex order, no merging), with the shape's area-weighted vertex normals, so a
per-vertex array written later into :attr:`ShapeView.mesh` (η, colour transfer, errors) lines
up with the solver's vertex indices. All methods must run in the GUI thread.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Callable, Sequence
from html import escape

import numpy as np
import pyvista as pv
from PySide6.QtCore import QEvent, Qt, QTimer
from PySide6.QtGui import QGuiApplication
from PySide6.QtWidgets import QFrame, QGridLayout, QLabel, QVBoxLayout, QWidget

from spfc_core import Shape

from .. import coloring, palette

MESH_ACTOR = "shape"
"""Actor name of the shape's surface in its plotter."""
POINT_SIZE = 7
"""Diameter in pixels of the splat drawn for each point of a point cloud."""

MARKER_ACTOR = "marker"
"""Actor name of the picked-vertex marker."""
PINS_ACTOR = "pins"
"""Actor name of the numbered pin markers."""
PIN_COLOR = "#ffd400"
"""Colour of pins (and of a part vertex waiting for its match)."""

VIEW_BACKEND_ENV = "SPFC_GUI_VIEWS"
"""Environment variable choosing the 3D views' widget: ``native`` or ``opengl``."""

VIEW_BACKENDS = ("native", "opengl")
"""``native``: :class:`~spfc_gui._qt.native_view.NativeInteractor`, VTK draws into a native child
window (the default on X11: no whole-window composition per frame, see that module).
``opengl``: pyvistaqt's ``QtInteractor``, a ``QOpenGLWidget`` that Qt composites (works on
every platform, Wayland included)."""

FIT_MARGIN = 0.05
"""Space left around a fitted shape, as a fraction of its bounding sphere's radius."""

NATIVE_PLATFORMS = ("xcb",)
"""Qt platforms where ``native`` is the default (the only one tested)."""

log = logging.getLogger(__name__)


def view_backend() -> str:
    """The backend of new views: :data:`VIEW_BACKEND_ENV` if set, else ``native`` on the
    platforms of :data:`NATIVE_PLATFORMS` and ``opengl`` elsewhere (needs a ``QApplication``)."""
    value = os.environ.get(VIEW_BACKEND_ENV, "").strip().lower()
    if value in VIEW_BACKENDS:
        return value
    if value:
        log.warning(
            "%s=%r is not one of %s; using the default", VIEW_BACKEND_ENV, value, VIEW_BACKENDS
        )
    platform = QGuiApplication.platformName() if QGuiApplication.instance() else ""
    return "native" if platform.split(":")[0] in NATIVE_PLATFORMS else "opengl"


def make_plotter(parent: QWidget, backend: str | None = None):
    """A plotter widget of ``backend`` (:func:`view_backend` by default): no MSAA (about 4x per
    frame on software GL), one headlight instead of the light kit, no auto-render timer."""
    backend = backend or view_backend()
    if backend == "native":
        from .native_view import NativeInteractor

        plotter = NativeInteractor(parent, multi_samples=0, lighting="none")
    else:
        from pyvistaqt import QtInteractor

        plotter = QtInteractor(parent, auto_update=False, multi_samples=0, lighting="none")
    plotter.add_light(pv.Light(light_type="headlight", intensity=1.0))
    return plotter


def fit_distance(
    radius: float, view_angle: float, aspect: float, margin: float = FIT_MARGIN
) -> float:
    """Camera distance at which a sphere of ``radius`` fills the view, with ``margin``.

    The sphere must fit the narrower of the two view angles: ``view_angle`` (degrees) is the
    vertical one (VTK's default), the horizontal one follows from ``aspect`` = width / height.
    A sphere looks the same from every direction, so a view fitted this way keeps its shape
    inside whatever way it is turned (linked cameras included).
    """
    half_v = math.radians(view_angle) / 2
    half_h = math.atan(math.tan(half_v) * max(aspect, 1e-6))
    return radius * (1 + margin) / math.sin(min(half_v, half_h))


def bounding_sphere(vertices: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre (of the bounding box) and radius of a sphere around ``vertices`` ``(n, 3)``."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    center = (lo + hi) / 2
    radius = float(np.sqrt(((vertices - center) ** 2).sum(axis=1).max())) if len(vertices) else 0
    return center, max(radius, 1e-9)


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
        For a point cloud (no faces) ``n`` points and one vertex cell each.
    """
    if shape.is_point_cloud:
        return pv.PolyData(np.array(shape.vertices, dtype=np.float64))
    cells = np.empty((shape.n_faces, 4), dtype=np.int64)
    cells[:, 0] = 3
    cells[:, 1:] = shape.faces
    mesh = pv.PolyData(np.array(shape.vertices, dtype=np.float64), cells.ravel())
    mesh.point_data["Normals"] = np.array(shape.vertex_normals, dtype=np.float64)
    mesh.point_data.active_normals_name = "Normals"
    return mesh


def is_closed_outward(shape: Shape) -> bool:
    """True if ``shape`` is closed, manifold and consistently oriented with outward faces.

    Then no back face can be seen from outside the shape, and culling them (about half the
    triangles) leaves the picture unchanged while the software rasterizer skips them: the
    full view of a 10k-vertex sphere renders in about 60 % of the time.
    """
    if shape.n_faces == 0 or len(shape.boundary_edges) or len(shape.nonmanifold_edges):
        return False
    f = shape.faces
    directed = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    # closed + manifold: every edge is in two faces; consistent: in opposite directions
    if len(np.unique(directed, axis=0)) != len(directed):
        return False
    v = shape.vertices
    tet = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]]))
    labels = shape.component_labels[f[:, 0]]
    volumes = np.bincount(labels, weights=tet, minlength=shape.n_components)
    return bool((volumes > 0).all())  # each closed piece faces outward


class ShapeView(QFrame):
    """A titled 3D view of one shape.

    The surface is drawn from per-vertex RGB colours (``mesh["rgb"]``, ``uint8``) or, in
    texture mode, from texture coordinates and an image. Frames update the arrays in place and
    render; the actor is rebuilt only when the mode changes.

    Parameters
    ----------
    placeholder : str
        Text shown in the view while no shape is set.
    parent : QWidget, optional
    backend : str, optional
        One of :data:`VIEW_BACKENDS` (:func:`view_backend` by default).
    """

    def __init__(
        self, placeholder: str = "", parent: QWidget | None = None, backend: str | None = None
    ) -> None:
        super().__init__(parent)
        self.setFrameShape(QFrame.Shape.StyledPanel)
        self.shape: Shape | None = None
        self.mesh: pv.PolyData | None = None
        self.color = palette.FULL_COLOR
        self.mode = "rgb"
        self.culling = False
        self.marked_vertex: int | None = None
        self.pins_shown: list[tuple[int, int]] = []  # (number, vertex) of the pin markers
        self._camera_aspect: float | None = None  # width / height the camera was fitted for
        self._texture: pv.Texture | None = None
        self._texture_source: pv.Texture | None = None
        self._placeholder = placeholder
        self._details = ""
        self._pick_callback: Callable[[ShapeView, int], None] | None = None
        self.title = QLabel(self)
        self.title.setTextFormat(Qt.TextFormat.RichText)
        self.backend = backend or view_backend()
        self.plotter = make_plotter(self, self.backend)
        self.plotter.set_background(palette.BACKGROUND)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(2, 2, 2, 2)
        layout.setSpacing(2)
        layout.addWidget(self.title)
        layout.addWidget(self.plotter.interactor, stretch=1)
        self.plotter.interactor.installEventFilter(self)
        self._show_placeholder()

    # ---- content -------------------------------------------------------------------------

    def set_shape(self, shape: Shape, color: str) -> None:
        """Show ``shape`` in ``color`` (``#rrggbb``), replacing what was shown."""
        self.shape, self.color = shape, color
        self.mesh = shape_to_polydata(shape)
        self.mesh.point_data["rgb"] = coloring.solid(shape.n_vertices, color)
        self.culling = is_closed_outward(shape)
        self.marked_vertex = None
        self.pins_shown = []
        self.plotter.clear_actors()
        self._add_surface("rgb")
        if shape.is_point_cloud:
            self._details = f"{shape.n_vertices:,} points"
        else:
            self._details = f"{shape.n_vertices:,} vertices, {shape.n_faces:,} faces"
        self._set_title(shape.name, self._details)
        self.reset_view()

    @property
    def is_point_cloud(self) -> bool:
        """True when the shown shape is a point cloud (drawn as splats)."""
        return self.shape is not None and self.shape.is_point_cloud

    def _add_surface(self, mode: str) -> None:
        if self.is_point_cloud:
            # splats: spheres of POINT_SIZE pixels, coloured per point; no faces to cull or
            # shade smoothly, and no texture (show_texture samples it per point)
            self.plotter.add_mesh(
                self.mesh,
                scalars="rgb",
                rgb=True,
                name=MESH_ACTOR,
                render_points_as_spheres=True,
                point_size=POINT_SIZE,
                reset_camera=False,
                pickable=True,
                ambient=0.2,
                diffuse=0.85,
            )
            self.mode = "rgb"
            return
        kwargs = dict(
            name=MESH_ACTOR,
            interpolation="gouraud",
            smooth_shading=False,
            reset_camera=False,
            pickable=True,
            ambient=0.2,
            diffuse=0.85,
            culling="back" if self.culling else None,
        )
        if mode == "texture":
            self.plotter.add_mesh(self.mesh, texture=self._texture, color="white", **kwargs)
        else:
            self.plotter.add_mesh(self.mesh, scalars="rgb", rgb=True, **kwargs)
        self.mode = mode

    def show_colors(self, rgb: np.ndarray, render: bool = True) -> None:
        """Colour the vertices: ``rgb`` is ``(n, 3)`` uint8, in the shape's vertex order."""
        if self.mesh is None:
            return
        if self.mode != "rgb":
            self._add_surface("rgb")
        self.mesh.point_data["rgb"][:] = rgb
        if render:
            self.render()

    def show_plain(self, render: bool = True) -> None:
        """Back to the view's own colour."""
        if self.mesh is not None:
            self.show_colors(coloring.solid(self.mesh.n_points, self.color), render)

    def show_texture(self, uv: np.ndarray, texture: pv.Texture, render: bool = True) -> None:
        """Texture the surface: ``uv`` is ``(n, 2)`` in [0, 1], ``texture`` a ``pv.Texture``."""
        if self.mesh is None:
            return
        if self.is_point_cloud:
            self.show_colors(coloring.sample_texture(texture.to_array(), uv), render)
            return
        self.mesh.active_texture_coordinates = np.asarray(uv, dtype=np.float32)
        if self.mode != "texture" or texture is not self._texture_source:
            self._texture_source = texture
            # a native view has an OpenGL context of its own (QOpenGLWidgets share one): a
            # vtkTexture uploaded by another view is not valid here and draws as flat red
            self._texture = texture.copy() if self.native else texture
            self._add_surface("texture")
        if render:
            self.render()

    def set_details(self, details: str) -> None:
        """Replace the small text after the shape's name in the title."""
        if self.shape is not None:
            self._set_title(self.shape.name, details or self._details)

    def mark_vertex(self, vertex: int | None, color: str = "#ffffff", render: bool = True) -> None:
        """Draw a marker sphere on ``vertex`` (``None`` removes it)."""
        self.plotter.remove_actor(MARKER_ACTOR, render=False)
        self.marked_vertex = vertex
        if vertex is not None and self.mesh is not None:
            point = pv.PolyData(self.mesh.points[[vertex]])
            self.plotter.add_mesh(
                point,
                color=color,
                point_size=16,
                name=MARKER_ACTOR,
                render_points_as_spheres=True,
                pickable=False,
                reset_camera=False,
            )
        if render:
            self.render()

    def show_pins(self, pins: Sequence[tuple[int, int]], render: bool = True) -> None:
        """Numbered pin markers: ``(number, vertex)`` pairs (an empty list removes them)."""
        self.plotter.remove_actor(PINS_ACTOR, render=False)
        self.pins_shown = list(pins)
        if pins and self.mesh is not None:
            points = self.mesh.points[[v for _, v in pins]]
            self.plotter.add_point_labels(
                points,
                [str(n) for n, _ in pins],
                name=PINS_ACTOR,
                point_color=PIN_COLOR,
                point_size=14,
                render_points_as_spheres=True,
                font_size=14,
                shape_opacity=0.6,
                always_visible=True,
                pickable=False,
                reset_camera=False,
            )
        if render:
            self.render()

    def clear_shape(self) -> None:
        """Remove the shape and show the placeholder text."""
        self.shape = self.mesh = None
        self.marked_vertex = None
        self.pins_shown = []
        self.plotter.clear_actors()
        self._show_placeholder()
        self.render()

    def _show_placeholder(self) -> None:
        self._set_title("", "")
        if self._placeholder:
            self.plotter.add_text(
                self._placeholder,
                position="upper_left",
                font_size=10,
                color=palette.TEXT_COLOR,
                name="placeholder",
            )

    def _set_title(self, name: str, details: str) -> None:
        if not name:
            self.title.setText("&nbsp;")
            return
        swatch = f'<span style="color:{self.color}; font-size:14pt">&#9632;</span>'
        self.title.setText(f"{swatch} <b>{escape(name)}</b> &nbsp;<small>{escape(details)}</small>")

    # ---- picking -------------------------------------------------------------------------

    def enable_vertex_picking(self, callback: Callable[[ShapeView, int], None]) -> None:
        """Right-click on the surface calls ``callback(view, vertex)`` (visible vertex)."""
        self._pick_callback = callback
        self.plotter.enable_surface_point_picking(
            callback=self._on_surface_point,
            show_message=False,
            show_point=False,
            left_clicking=False,
            clear_on_no_selection=False,
        )

    def _on_surface_point(self, point) -> None:
        if self.mesh is None or self._pick_callback is None or point is None:
            return
        self.pick_point(np.asarray(point, dtype=np.float64))

    def pick_point(self, point: np.ndarray) -> int | None:
        """Pick the vertex nearest to a 3D ``point`` (as a click would) and report it."""
        if self.mesh is None:
            return None
        vertex = int(self.mesh.find_closest_point(point))
        if self._pick_callback is not None:
            self._pick_callback(self, vertex)
        return vertex

    # ---- camera and rendering ------------------------------------------------------------

    @property
    def camera(self) -> pv.Camera:
        """The view's camera."""
        return self.plotter.renderer.camera

    def reset_view(self) -> None:
        """Isometric camera fitted to the shape (:meth:`fit_camera`); renders."""
        self.plotter.view_isometric(render=False)
        self.fit_camera()
        self.render()

    def fit_camera(self) -> None:
        """Aim at the shape's bounding sphere from the current direction, at the distance
        where it fits the view's narrower side (:func:`fit_distance`). Does not render."""
        if self.shape is None:
            self.plotter.reset_camera(render=False)
            return
        center, radius = bounding_sphere(np.asarray(self.shape.vertices, dtype=np.float64))
        cam = self.camera
        direction = np.subtract(cam.position, cam.focal_point)
        direction /= max(float(np.linalg.norm(direction)), 1e-12)
        self._camera_aspect = self._aspect()
        distance = fit_distance(radius, cam.view_angle, self._camera_aspect)
        cam.focal_point = tuple(center)
        cam.position = tuple(center + distance * direction)
        self.plotter.renderer.ResetCameraClippingRange()

    def _aspect(self, size=None) -> float:
        """Width / height of the 3D area (of ``size`` when given)."""
        size = self.plotter.interactor.size() if size is None else size
        return max(size.width(), 1) / max(size.height(), 1)

    def eventFilter(self, watched, event) -> bool:  # noqa: N802 (Qt name)
        """When the 3D area changes shape, keep the camera's distance in the same ratio to
        the fitted distance (a fitted shape stays fitted, a zoom stays a zoom)."""
        if watched is self.plotter.interactor and event.type() == QEvent.Type.Resize:
            aspect = self._aspect(event.size())
            if self.shape is not None and self._camera_aspect is not None:
                self._rescale_distance(self._camera_aspect, aspect)
            self._camera_aspect = aspect
        return False

    def _rescale_distance(self, old_aspect: float, new_aspect: float) -> None:
        cam = self.camera
        ratio = fit_distance(1.0, cam.view_angle, new_aspect) / fit_distance(
            1.0, cam.view_angle, old_aspect
        )
        if abs(ratio - 1) < 1e-9:
            return
        focal = np.asarray(cam.focal_point)
        cam.position = tuple(focal + ratio * (np.asarray(cam.position) - focal))
        self.plotter.renderer.ResetCameraClippingRange()

    def render(self) -> None:
        """Render now (GUI thread only)."""
        self.plotter.render()

    def screenshot(self) -> np.ndarray:
        """``(h, w, 3)`` uint8 image of this view (renders first)."""
        self.render()
        return self.plotter.screenshot(return_img=True)

    @property
    def native(self) -> bool:
        """True when VTK draws into a native window (Qt's grabs cannot see it)."""
        return self.backend == "native"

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
        self.pick_callback: Callable[[ShapeView, int], None] | None = None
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
            view = ShapeView(parent=self)
            if self.pick_callback is not None:
                view.enable_vertex_picking(self.pick_callback)
            self.views.append(view)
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


class CameraLink:
    """Keep the viewing direction of several views in step.

    Each view keeps its own focal point and distance (the parts are not where the full shape
    is); a rotation in any view turns the others the same way. VTK does not redraw the other
    views by itself, so they are rendered from a zero-delay timer (coalesced).
    """

    def __init__(self) -> None:
        self.enabled = True
        self._views: list[ShapeView] = []
        self._observers: list[tuple[pv.Camera, int]] = []
        self._syncing = False
        self._pending: set[int] = set()
        self._orientation: np.ndarray | None = None

    def set_views(self, views: Sequence[ShapeView]) -> None:
        """Observe these views' cameras (replaces the previous set)."""
        self.clear()
        self._views = list(views)
        for i, view in enumerate(self._views):
            cam = view.camera
            tag = cam.AddObserver("ModifiedEvent", lambda *_a, i=i: self._on_modified(i))
            self._observers.append((cam, tag))

    def clear(self) -> None:
        """Stop observing."""
        self._orientation = None
        for cam, tag in self._observers:
            cam.RemoveObserver(tag)
        self._observers.clear()
        self._views = []

    def _on_modified(self, source: int) -> None:
        if self._syncing or not self.enabled:
            return
        # every render resets the clipping range (a ModifiedEvent): sync only real rotations,
        # or the views would keep re-rendering each other
        if self._orientation is not None and np.allclose(
            _orientation(self._views[source].camera), self._orientation, atol=1e-9
        ):
            return
        self.sync_from(source)

    def sync_from(self, source: int, render: bool = False) -> None:
        """Give every other view the viewing direction of view ``source``."""
        src = self._views[source].camera
        self._orientation = _orientation(src)
        d = self._orientation[:3]
        self._syncing = True
        try:
            for i, view in enumerate(self._views):
                if i == source:
                    continue
                cam = view.camera
                dist = np.linalg.norm(np.subtract(cam.position, cam.focal_point))
                cam.position = tuple(np.asarray(cam.focal_point) + d * dist)
                cam.up = src.up
                self._pending.add(i)
        finally:
            self._syncing = False
        if render:
            self._render_pending()
        elif self._pending:
            QTimer.singleShot(0, self._render_pending)

    def _render_pending(self) -> None:
        pending, self._pending = self._pending, set()
        for i in pending:
            if i < len(self._views):
                self._views[i].render()


def _orientation(cam: pv.Camera) -> np.ndarray:
    """Unit viewing direction (focal point → position) and view-up, ``(6,)``."""
    d = np.subtract(cam.position, cam.focal_point)
    d = d / max(float(np.linalg.norm(d)), 1e-12)
    return np.r_[d, np.asarray(cam.up, dtype=np.float64)]
