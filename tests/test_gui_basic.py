"""Basic GUI tests: window, views, screenshots, bad files, closing, ``spfc-gui`` CLI.

Tests marked ``gui`` need real rendering (Xvfb); conftest skips them without a display. The
others only exercise logic and also run on Qt's offscreen platform.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import QPoint, Qt
from PySide6.QtGui import QImage
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QFileDialog, QMessageBox

from spfc_core import load_mesh
from spfc_gui import palette
from spfc_gui._qt.main_window import MainWindow
from spfc_gui._qt.views import VIEW_BACKEND_ENV, VIEW_BACKENDS
from spfc_gui.app import build_parser, find_demo, main
from spfc_gui.components import ProblemModel, load_shapes

from .meshgen import icosphere

pytestmark = [pytest.mark.timeout(180), pytest.mark.usefixtures("private_settings")]

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MIN_VARIANCE = 50.0  # pixel variance (0..255 scale) of a window that shows shaded meshes


# ---- fixtures ------------------------------------------------------------------------------


@pytest.fixture
def demo_paths() -> tuple[Path, list[Path]]:
    """The bundled demo; the skip is only for assets that are not generated yet."""
    try:
        return find_demo()
    except FileNotFoundError as exc:
        pytest.skip(f"demo assets missing: {exc}")


@pytest.fixture
def bad_mesh(tmp_path: Path) -> Path:
    path = tmp_path / "broken.off"
    path.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n")  # truncated: 2 of 3 vertices, no face
    return path


@pytest.fixture
def errors(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, str]]:
    """Record QMessageBox.critical calls instead of opening modal dialogs."""
    calls: list[tuple[str, str]] = []

    def fake_critical(parent, title, text, *args, **kwargs):
        calls.append((title, text))
        return QMessageBox.StandardButton.Ok

    monkeypatch.setattr(QMessageBox, "critical", staticmethod(fake_critical))
    return calls


def _show(qtbot, full: Path | None, parts: list[Path]) -> MainWindow:
    model = ProblemModel()
    if full is not None:
        shapes, _ = load_shapes([full, *parts])
        model.set_problem(shapes[0], shapes[1:])
    window = MainWindow(model)
    qtbot.addWidget(window)
    with qtbot.waitExposed(window):
        window.show()
    window.render_all()
    return window


def _show_with_backend(qtbot, small_problem, backend: str, monkeypatch) -> MainWindow:
    """The small problem in a window whose 3D views use ``backend``."""
    monkeypatch.setenv(VIEW_BACKEND_ENV, backend)
    full_path, part_paths = small_problem
    return _show(qtbot, full_path, part_paths)


def _to_array(image: QImage) -> np.ndarray:
    """(h, w, 3) uint8 copy of a QImage."""
    image = image.convertToFormat(QImage.Format.Format_RGB888)
    h, w, bpl = image.height(), image.width(), image.bytesPerLine()
    buf = np.frombuffer(image.constBits(), dtype=np.uint8, count=h * bpl).reshape(h, bpl)
    return buf[:, : w * 3].reshape(h, w, 3).copy()


def _n_colors(pixels: np.ndarray) -> int:
    return len(np.unique(pixels.reshape(-1, 3), axis=0))


def _view_pixels(window: MainWindow, grab: np.ndarray, view) -> np.ndarray:
    """Crop of the window grab covering one view's 3D widget."""
    widget = view.plotter
    top_left = widget.mapTo(window, widget.rect().topLeft())
    ratio = grab.shape[1] / window.width()
    x0, y0 = int(top_left.x() * ratio), int(top_left.y() * ratio)
    x1, y1 = x0 + int(widget.width() * ratio), y0 + int(widget.height() * ratio)
    return grab[y0:y1, x0:x1]


def _assert_not_blank(pixels: np.ndarray, what: str) -> None:
    assert pixels.size, f"{what}: empty image"
    assert pixels.astype(np.float64).var() > MIN_VARIANCE, f"{what}: looks blank (low variance)"
    assert _n_colors(pixels) > 2, f"{what}: only {_n_colors(pixels)} distinct colours"


def _foreground(pixels: np.ndarray) -> np.ndarray:
    """Pixels that differ from the view background, (m, 3) float."""
    bg = np.array([int(palette.BACKGROUND[i : i + 2], 16) for i in (1, 3, 5)], dtype=np.float64)
    px = pixels.reshape(-1, 3).astype(np.float64)
    return px[np.abs(px - bg).sum(axis=1) > 40]


# ---- logic (run with or without a display) -------------------------------------------------


def test_palette_colours_are_distinct() -> None:
    colours = [palette.part_color(i) for i in range(len(palette.PART_COLORS))]
    assert len(set(colours)) == len(colours)
    assert palette.FULL_COLOR not in colours
    assert palette.part_color(len(colours)) == colours[0]
    with pytest.raises(ValueError):
        palette.part_color(-1)


def test_model_events(small_problem) -> None:
    full_path, part_paths = small_problem
    shapes, _ = load_shapes([full_path, *part_paths])
    model = ProblemModel()
    seen: list[tuple] = []
    model.full_changed.connect(lambda s: seen.append(("full", s)))
    model.parts_changed.connect(lambda s: seen.append(("parts", s)))
    model.changed.connect(lambda: seen.append(("changed",)))
    model.set_full(shapes[0])
    assert seen == [("full", shapes[0]), ("changed",)]
    model.add_parts(shapes[1:])
    assert seen[2:] == [("parts", shapes[1:]), ("changed",)]
    assert model.parts == tuple(shapes[1:])
    assert f"{shapes[0].n_vertices:,} vertices" in model.summary()


def test_window_shows_one_view_per_shape(qtbot, small_problem) -> None:
    full_path, part_paths = small_problem
    window = _show(qtbot, full_path, part_paths)
    views = window.shape_views
    assert len(views) == 1 + len(part_paths)
    for view, path in zip(views, [full_path, *part_paths], strict=True):
        expected = load_mesh(path).n_vertices
        assert view.n_points == expected
        assert window.model.full is not None
        assert view.plotter.mesh.n_points == expected
    colours = [v.color for v in window.parts_grid.views]
    assert colours == [palette.part_color(i) for i in range(len(part_paths))]
    status = window.counts_label.text()
    assert f"{load_mesh(full_path).n_vertices:,} vertices" in status
    # the closed full sphere culls its back faces; the open caps cannot
    assert window.full_view.culling and not any(v.culling for v in window.parts_grid.views)
    assert window.full_view.plotter.actors["shape"].prop.culling == "back"
    assert window.parts_grid.views[0].plotter.actors["shape"].prop.culling == "none"


def test_back_face_culling_only_for_closed_outward_shapes() -> None:
    from spfc_core import Shape
    from spfc_gui._qt.views import is_closed_outward

    sphere = icosphere(2)
    assert is_closed_outward(sphere)
    assert not is_closed_outward(Shape(sphere.vertices, sphere.faces[:, ::-1]))  # inward
    flipped = sphere.faces.copy()
    flipped[0] = flipped[0, ::-1]  # one face against its neighbours
    assert not is_closed_outward(Shape(sphere.vertices, flipped))
    cap, _ = sphere.submesh(sphere.vertices[:, 2] > 0.3)
    assert not is_closed_outward(cap)  # open
    two = Shape(
        np.vstack([sphere.vertices, sphere.vertices + 3.0]),
        np.vstack([sphere.faces, sphere.faces[:, ::-1] + sphere.n_vertices]),
    )
    assert not is_closed_outward(two)  # the second sphere faces inward


def test_bad_mesh_shows_error_and_app_stays_usable(
    qtbot, small_problem, bad_mesh, errors, monkeypatch
) -> None:
    full_path, part_paths = small_problem
    window = _show(qtbot, None, [])
    # via the menu action, with the file dialog answered by a monkeypatch
    monkeypatch.setattr(
        QFileDialog, "getOpenFileName", staticmethod(lambda *a, **k: (str(bad_mesh), ""))
    )
    window.action_open_full.trigger()
    assert len(errors) == 1
    title, text = errors[0]
    assert "broken.off" in text and "truncated" in text
    assert "Traceback" not in text
    assert window.model.full is None
    # still usable: a good file loads, a list with a bad part adds nothing
    assert window.open_full(full_path)
    assert window.full_view.n_points == load_mesh(full_path).n_vertices
    assert not window.add_parts([part_paths[0], bad_mesh])
    assert len(errors) == 2 and window.model.n_parts == 0
    assert window.add_parts(part_paths)
    assert len(window.parts_grid.views) == len(part_paths)


@pytest.mark.parametrize(
    "backend",
    [pytest.param(b, marks=[pytest.mark.gui] if b == "native" else []) for b in VIEW_BACKENDS],
)
def test_close_releases_every_plotter(qtbot, small_problem, backend, monkeypatch) -> None:
    window = _show_with_backend(qtbot, small_problem, backend, monkeypatch)
    assert all(v.backend == backend for v in window.shape_views)
    plotters = [v.plotter for v in window.shape_views]
    assert window.close()
    assert all(p._closed for p in plotters)
    if backend == "native":  # VTK's render window (and its own X connection) is released
        assert all(p._RenderWindow is None and p.render_window is None for p in plotters)
    window.close_plotters()  # idempotent
    shapes, _ = load_shapes(small_problem[1])
    window.model.add_parts(shapes)  # the closed window no longer observes the model


def test_cli_parser_and_bad_file(bad_mesh, capsys) -> None:
    with pytest.raises(SystemExit):
        main(["--demo", str(bad_mesh)])
    args = build_parser().parse_args(["full.off", "a.off", "b.off", "--quit"])
    assert args.full == "full.off" and args.parts == ["a.off", "b.off"] and args.quit
    assert main([str(bad_mesh), "--quit"]) == 2
    err = capsys.readouterr().err
    assert "broken.off" in err and "Traceback" not in err


# ---- real rendering (Xvfb) -----------------------------------------------------------------


@pytest.mark.gui
@pytest.mark.parametrize("backend", VIEW_BACKENDS)
def test_window_grab_is_not_blank(qtbot, small_problem, backend, monkeypatch) -> None:
    window = _show_with_backend(qtbot, small_problem, backend, monkeypatch)
    assert window.full_view.backend == backend
    grab = _to_array(window.grab().toImage())
    _assert_not_blank(grab, "window grab")
    for view in window.shape_views:
        pixels = _view_pixels(window, grab, view)
        _assert_not_blank(pixels, f"view {view.shape.name}")
        fg = _foreground(pixels)
        assert len(fg) > 0.02 * pixels.shape[0] * pixels.shape[1], f"{view.shape.name}: no mesh"
        # the view is drawn in its own colour: same dominant channel order as the palette
        want = np.array(palette.hex_to_rgb(view.color))
        got = np.median(fg, axis=0)
        assert np.argmax(got) == np.argmax(want), (view.shape.name, got, want)


@pytest.mark.gui
@pytest.mark.parametrize("backend", VIEW_BACKENDS)
def test_right_click_picks_the_visible_vertex(qtbot, small_problem, backend, monkeypatch) -> None:
    """A real right click on the full view (Qt event → VTK interactor → pyvista picking)."""
    window = _show_with_backend(qtbot, small_problem, backend, monkeypatch)
    view = window.full_view
    widget = view.plotter
    center = QPoint(widget.width() // 2, widget.height() // 2)
    QTest.mouseClick(widget, Qt.MouseButton.RightButton, Qt.KeyboardModifier.NoModifier, center)
    qtbot.waitUntil(lambda: window.last_pick is not None, timeout=5000)
    vertex = window.last_pick.full_vertex
    assert vertex is not None and view.marked_vertex == vertex
    # the sphere is centred at the origin: the picked vertex faces the camera
    cam = view.camera
    toward_camera = np.subtract(cam.position, cam.focal_point)
    point = view.mesh.points[vertex] - np.asarray(cam.focal_point)
    assert np.dot(point, toward_camera) > 0


@pytest.mark.gui
@pytest.mark.parametrize("backend", VIEW_BACKENDS)
def test_mouse_drag_rotates_the_linked_views(qtbot, small_problem, backend, monkeypatch) -> None:
    """A real left-button drag on the full view turns it, and the linked part views with it."""
    window = _show_with_backend(qtbot, small_problem, backend, monkeypatch)
    full_cam, part_cam = window.full_view.camera, window.parts_grid.views[0].camera

    def direction(cam) -> np.ndarray:
        d = np.subtract(cam.position, cam.focal_point)
        return d / np.linalg.norm(d)

    before = direction(full_cam)
    widget = window.full_view.plotter
    start = QPoint(widget.width() // 2, widget.height() // 2)
    QTest.mousePress(widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, start)
    for step in range(1, 9):
        QTest.mouseMove(widget, start + QPoint(12 * step, 4 * step))
        qtbot.wait(10)
    QTest.mouseRelease(
        widget, Qt.MouseButton.LeftButton, Qt.KeyboardModifier.NoModifier, start + QPoint(96, 32)
    )
    qtbot.wait(50)
    after = direction(full_cam)
    assert np.degrees(np.arccos(np.clip(before @ after, -1, 1))) > 5, "the drag did not rotate"
    qtbot.waitUntil(lambda: np.allclose(direction(part_cam), after, atol=1e-6), timeout=3000)


@pytest.mark.gui
def test_screenshot_action_writes_png(qtbot, small_problem, tmp_path, monkeypatch) -> None:
    full_path, part_paths = small_problem
    window = _show(qtbot, full_path, part_paths)
    target = tmp_path / "shot.png"
    monkeypatch.setattr(
        QFileDialog, "getSaveFileName", staticmethod(lambda *a, **k: (str(target), ""))
    )
    window.action_save_screenshot.trigger()
    assert target.read_bytes()[:8] == PNG_MAGIC
    image = QImage(str(target))
    assert not image.isNull() and image.width() >= window.width() // 2
    _assert_not_blank(_to_array(image), "saved screenshot")


@pytest.mark.gui
def test_demo_window(qtbot, demo_paths) -> None:
    full_path, part_paths = demo_paths
    window = _show(qtbot, full_path, part_paths)
    assert len(window.shape_views) == 1 + len(part_paths)
    for view, path in zip(window.shape_views, [full_path, *part_paths], strict=True):
        assert view.n_points == load_mesh(path).n_vertices
    _assert_not_blank(_to_array(window.grab().toImage()), "demo window grab")


@pytest.mark.gui
def test_cli_demo_screenshot_subprocess(demo_paths, tmp_path) -> None:
    target = tmp_path / "demo.png"
    proc = subprocess.run(
        [sys.executable, "-m", "spfc_gui.app", "--demo", "--screenshot", str(target), "--quit"],
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ),
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert target.read_bytes()[:8] == PNG_MAGIC
    _assert_not_blank(_to_array(QImage(str(target))), "spfc-gui --demo screenshot")
