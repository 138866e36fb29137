"""The app as a user meets it: every shape inside its view."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtWidgets import QApplication
from vtkmodules.vtkCommonMath import vtkMatrix4x4

from spfc_gui._qt.main_window import MainWindow
from spfc_gui._qt.params import SETTINGS_ENV
from spfc_gui.app import find_demo
from spfc_gui.components import ProblemModel, load_shapes

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(autouse=True)
def _private_settings(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(SETTINGS_ENV, str(tmp_path / "settings.ini"))


@pytest.fixture
def demo_window(qtbot) -> MainWindow:
    try:
        full, parts = find_demo()
    except FileNotFoundError as exc:
        pytest.skip(f"demo assets missing: {exc}")
    shapes, _ = load_shapes([full, *parts])
    model = ProblemModel()
    model.set_problem(shapes[0], shapes[1:])
    window = MainWindow(model)
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()
    _settle()
    return window


def _settle() -> None:
    for _ in range(20):
        QApplication.processEvents()
        time.sleep(0.01)


def _ndc(view) -> np.ndarray:
    """Every vertex of the view's shape in normalized device coordinates, ``(n, 3)``: inside
    the viewport when ``|x| <= 1`` and ``|y| <= 1``, as the renderer's camera projects it."""
    renderer = view.plotter.renderer
    aspect = renderer.GetTiledAspectRatio()
    m = vtkMatrix4x4()
    m.DeepCopy(renderer.GetActiveCamera().GetCompositeProjectionTransformMatrix(aspect, -1, 1))
    matrix = np.array([[m.GetElement(i, j) for j in range(4)] for i in range(4)])
    points = np.c_[view.shape.vertices, np.ones(view.shape.n_vertices)]
    clip = points @ matrix.T
    return clip[:, :3] / clip[:, 3:4]


def _assert_inside(window: MainWindow, when: str) -> None:
    for view in window.shape_views:
        view.render()
        ndc = _ndc(view)
        outside = np.abs(ndc[:, :2]).max()
        assert outside <= 1.0, (
            f"{when}: {view.shape.name} reaches {outside:.2f} of its view's half-size "
            f"(> 1 is outside; view {view.plotter.width()}x{view.plotter.height()} px)"
        )


@pytest.mark.gui
def test_every_shape_fits_its_view_on_load_resize_rotate_and_reset(demo_window) -> None:
    window = demo_window
    _assert_inside(window, "after load")
    for size in ((900, 1000), (1500, 600), (1500, 920)):  # tall, wide and back
        window.resize(*size)
        _settle()
        _assert_inside(window, f"window {size[0]}x{size[1]}")
    window.set_cameras_linked(True)
    full_cam = window.full_view.camera
    for azimuth, elevation in ((90, 0), (45, 60), (170, -40)):
        full_cam.Azimuth(azimuth)
        full_cam.Elevation(elevation)
        full_cam.OrthogonalizeViewUp()
        _settle()
        _assert_inside(window, f"linked rotation {azimuth}/{elevation}")
    window.action_reset_view.trigger()
    _assert_inside(window, "after reset")
    # nor lost in the distance: the fit is to the bounding sphere (so that any rotation keeps
    # the shape inside), which leaves an elongated part seen end-on about half its view
    for view in window.shape_views:
        ndc = _ndc(view)
        span = (ndc[:, :2].max(axis=0) - ndc[:, :2].min(axis=0)).max()
        assert span > 0.6, f"{view.shape.name} spans only {span / 2:.0%} of its view"
