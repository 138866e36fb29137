"""The app as a user meets it: every shape inside its view, and a quiet Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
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
from spfc_gui.solver_process import SolverProcess, make_job

from .meshgen import grid, icosphere

pytestmark = [pytest.mark.timeout(300), pytest.mark.usefixtures("private_settings")]

START_TIMEOUT_S = 120
"""The app and its solver child start within this (a busy 2-core machine is slow)."""
EXIT_TIMEOUT_S = 20
"""After Ctrl-C the app is gone within this (a run is cancelled, its child killed in 0.8 s)."""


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


# ---- Ctrl-C ---------------------------------------------------------------------------------


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (Linux /proc)."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid:
            out.append(int(entry.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def _start_app(args: list[str], tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    err = tmp_path / "stderr.txt"
    env = dict(os.environ, **{SETTINGS_ENV: str(tmp_path / "settings.ini")})
    proc = subprocess.Popen(
        [sys.executable, "-m", "spfc_gui.app", *args],
        stdout=subprocess.DEVNULL,
        stderr=err.open("w"),
        env=env,
        start_new_session=True,  # its own process group, as a terminal's foreground job
    )
    return proc, err


def _wait_for(predicate, proc: subprocess.Popen, err: Path, what: str) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    while not predicate():
        if proc.poll() is not None:
            raise AssertionError(f"the app ended before {what}: {err.read_text()[-2000:]}")
        if time.monotonic() > deadline:
            os.killpg(proc.pid, signal.SIGKILL)
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


def _ctrl_c(proc: subprocess.Popen, err: Path) -> float:
    """Send SIGINT to the app's process group (what Ctrl-C in a terminal does); seconds until
    it ended."""
    t0 = time.monotonic()
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(EXIT_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise AssertionError(f"the app did not end {EXIT_TIMEOUT_S} s after Ctrl-C") from None
    return time.monotonic() - t0


@pytest.mark.gui
def test_ctrl_c_on_the_idle_app_quits_quietly(tmp_path) -> None:
    shot = tmp_path / "up.png"
    proc, err = _start_app(["--demo", "--screenshot", str(shot)], tmp_path)
    _wait_for(shot.exists, proc, err, "the window (its screenshot)")
    time.sleep(0.5)  # in the event loop now
    _ctrl_c(proc, err)
    stderr = err.read_text()
    assert proc.returncode in (0, 130), stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr


@pytest.mark.gui
def test_ctrl_c_during_a_match_cancels_the_solver_and_quits_quietly(tmp_path) -> None:
    proc, err = _start_app(["--demo", "--auto-match"], tmp_path)
    children: list[int] = []

    def solver_started() -> bool:
        children[:] = _children(proc.pid)
        return bool(children)

    _wait_for(solver_started, proc, err, "the solver child process")
    time.sleep(1.0)  # the child is computing
    elapsed = _ctrl_c(proc, err)
    stderr = err.read_text()
    assert proc.returncode in (0, 130), stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    assert elapsed < EXIT_TIMEOUT_S
    deadline = time.monotonic() + 5
    while any(_alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(c) for c in children), "Ctrl-C left the solver child behind"


def _ignores_sigint(pid: int) -> bool:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigIgn:"):
            return bool(int(line.split()[1], 16) & (1 << (signal.SIGINT - 1)))
    return False


def test_the_solver_child_is_out_of_reach_of_ctrl_c() -> None:
    """A terminal's Ctrl-C goes to its foreground process group: the child has a group of its
    own (the GUI cancels it), and it ignores SIGINT before its imports (a SIGINT while it was
    importing numpy printed a KeyboardInterrupt traceback)."""
    from spfc_core.pipeline import fast_test_config

    proc = SolverProcess(make_job(icosphere(2), [grid(5)], fast_test_config(), [None]))
    proc.start()
    try:
        assert os.getpgid(proc.pid) != os.getpgid(os.getpid())
        deadline = time.monotonic() + START_TIMEOUT_S
        while not _ignores_sigint(proc.pid):
            assert time.monotonic() < deadline, "the child never ignored SIGINT"
            time.sleep(0.0005)
        maps = Path(f"/proc/{proc.pid}/maps").read_text()
        assert "_multiarray_umath" not in maps, "numpy was imported before SIGINT was ignored"
        os.kill(proc.pid, signal.SIGINT)  # during its imports now: ignored
        time.sleep(0.5)
        proc.cancel()
    finally:
        proc.close(timeout=30)
    assert "KeyboardInterrupt" not in proc.stderr_tail, proc.stderr_tail
    assert proc.returncode is not None and proc.returncode != -signal.SIGINT
