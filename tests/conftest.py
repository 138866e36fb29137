"""Test-suite set-up that works with and without a display.

* ``pytest-xvfb`` starts an Xvfb server (and sets ``DISPLAY``) when the ``Xvfb`` binary exists.
* After that, :func:`pytest_configure` checks in a **subprocess** that Qt can really open the
  display: Qt aborts the whole process when its xcb plugin cannot load (missing system
  libraries, no X server), so this must never be tried in the test process itself.
* Without a usable display, ``QT_QPA_PLATFORM=offscreen`` is set so that logic-only Qt tests
  still run, and every test marked ``gui`` (real rendering: grabs, screenshots, pixels) is
  skipped with the reason. Use the marker, or the ``gui_display`` fixture, for such tests.

``PYVISTA_OFF_SCREEN`` is removed from the environment: it leaves ``QtInteractor.iren`` unset,
which breaks picking in the Qt app (see ``shared/reference/gui-testing.md``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

os.environ.pop("PYVISTA_OFF_SCREEN", None)

_PROBE = (
    "import sys\n"
    "from PySide6.QtGui import QGuiApplication\n"
    "app = QGuiApplication(sys.argv[:1])\n"
    "print(app.platformName())\n"
)
_PROBE_TIMEOUT_S = 60

_no_display_reason: str | None = "display not probed yet"


def _probe_display() -> str | None:
    """Return why real Qt rendering is impossible here, or ``None`` when it works."""
    platform = os.environ.get("QT_QPA_PLATFORM", "")
    if platform and platform.split(":")[0] not in ("xcb", "wayland", "windows", "cocoa"):
        return f"QT_QPA_PLATFORM={platform} does not render real windows"
    on_linux = sys.platform.startswith("linux")
    if on_linux and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        if shutil.which("Xvfb") is None:
            return (
                "no X display: DISPLAY is unset and the Xvfb binary is not installed "
                "(apt-get install xvfb; pytest-xvfb then starts it)"
            )
        return "no X display: DISPLAY is unset (was pytest-xvfb disabled, e.g. --no-xvfb?)"
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=_PROBE_TIMEOUT_S
        )
    except subprocess.TimeoutExpired:
        return f"Qt did not open the display within {_PROBE_TIMEOUT_S} s"
    if proc.returncode != 0:
        lines = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip()]
        qpa = [ln for ln in lines if ln.startswith("qt.qpa")][:2]
        detail = "; ".join(qpa) or (lines[-1] if lines else f"exit code {proc.returncode}")
        if not any("could not connect" in ln for ln in qpa):
            detail += " (missing system packages? see .ci/run)"
        return f"Qt cannot open display {os.environ.get('DISPLAY', '')!r}: {detail}"
    return None


@pytest.hookimpl(trylast=True)  # after pytest-xvfb has started Xvfb and set DISPLAY
def pytest_configure(config: pytest.Config) -> None:
    global _no_display_reason
    _no_display_reason = _probe_display()
    if _no_display_reason is not None:
        os.environ["QT_QPA_PLATFORM"] = "offscreen"


def pytest_report_header(config: pytest.Config) -> str:
    if _no_display_reason is None:
        shown = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or "native"
        return f"display: {shown} (gui tests run)"
    return f"display: none, gui tests skip ({_no_display_reason}); Qt platform offscreen"


def pytest_runtest_setup(item: pytest.Item) -> None:
    if item.get_closest_marker("gui") is not None and _no_display_reason is not None:
        pytest.skip(f"needs a display for real rendering: {_no_display_reason}")


@pytest.fixture(scope="session")
def display_available() -> bool:
    """Whether Qt can render real windows in this session."""
    return _no_display_reason is None


@pytest.fixture
def gui_display(display_available: bool) -> None:
    """Skip the requesting test when no display is available (same as ``@pytest.mark.gui``)."""
    if not display_available:
        pytest.skip(f"needs a display for real rendering: {_no_display_reason}")


# ---- fixtures shared by the GUI test modules --------------------------------------------------
# Qt is imported inside the fixtures: the core tests never load it through this file.


@pytest.fixture
def private_settings(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Parameters and recent files go to a temporary INI file, not the user's settings.

    GUI modules use it with ``pytestmark = [..., pytest.mark.usefixtures("private_settings")]``.
    """
    from spfc_gui._qt.params import SETTINGS_ENV

    monkeypatch.setenv(SETTINGS_ENV, str(tmp_path / "settings.ini"))


@pytest.fixture
def small_problem(tmp_path):
    """A full icosphere and two caps of it, written as OFF files: ``(full_path, part_paths)``."""
    from .meshgen import icosphere, write_off

    full = icosphere(subdivisions=2)
    z = full.vertices[:, 2]
    paths = [tmp_path / "full.off"]
    write_off(paths[0], full.vertices, full.faces)
    for i, mask in enumerate([z > 0.3, z < -0.3]):
        part, _ = full.submesh(mask)
        paths.append(tmp_path / f"part_{i}.off")
        write_off(paths[-1], part.vertices, part.faces)
    return paths[0], paths[1:]


@pytest.fixture
def small_window(qtbot, small_problem, private_settings):
    """A shown main window holding :func:`small_problem` (no match run)."""
    from spfc_gui._qt.main_window import MainWindow
    from spfc_gui.components import ProblemModel, load_shapes

    full_path, part_paths = small_problem
    shapes, _ = load_shapes([full_path, *part_paths])
    model = ProblemModel()
    model.set_problem(shapes[0], shapes[1:])
    w = MainWindow(model)
    qtbot.addWidget(w)
    with qtbot.waitExposed(w):
        w.show()
    return w
