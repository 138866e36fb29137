"""A pyvista plotter in a **native** child window (VTK renders into it directly, not via Qt).

pyvistaqt's ``QtInteractor`` is a ``QOpenGLWidget``: VTK renders into a framebuffer object and
Qt then composites the whole top-level window through OpenGL on every update. On software GL
(Mesa llvmpipe, Xvfb) that composition of a 1500×920 window costs more than the render itself:
a 10k-vertex η frame took 10.5 ms to render and 34 ms until on screen, against 18 ms until
on screen here (``benchmarks/bench_gui.py --views``, load about 1).

:class:`NativeInteractor` is VTK's own ``QVTKRenderWindowInteractor`` with its ``QWidget``
base: a native child window (``WA_PaintOnScreen``) that a ``vtkXOpenGLRenderWindow`` draws
into and swaps itself, so an update costs one render plus one buffer swap of that view only,
and the rest of the window keeps Qt's raster backing store. Each view has an OpenGL context
of its own (QOpenGLWidgets share one): VTK objects holding GPU resources, such as a
``pv.Texture``, must not be shared between views. It adds the ``pyvista.BasePlotter`` API
the app uses (``add_mesh``, ``render``, ``camera``, picking, ``screenshot``), like
``QtInteractor`` does.

Limits: it needs a platform where a Qt window id is a window VTK can render into: X11 (xcb),
and, untested here, Windows and macOS. Not Wayland, not Qt's ``offscreen`` platform (see
:func:`spfc_gui._qt.views.view_backend`). ``QWidget.grab()`` of a parent cannot see what VTK drew
(it was never in Qt's backing store): :meth:`spfc_gui._qt.main_window.MainWindow.grab` paints each
view's own VTK screenshot over the grab.

All methods must run in the GUI thread.
"""

from __future__ import annotations

import ctypes
import logging

import pyvista as pv
import vtkmodules.qt

# QVTKRenderWindowInteractor picks its base class when first imported; QWidget is VTK's default
vtkmodules.qt.QVTKRWIBase = "QWidget"
from vtkmodules.qt import QVTKRenderWindowInteractor as _qvtk  # noqa: E402

if _qvtk.QVTKRWIBase != "QWidget":  # imported earlier by someone else with another base
    raise ImportError(
        f"vtkmodules.qt.QVTKRenderWindowInteractor was loaded with base {_qvtk.QVTKRWIBase!r}, "
        "not 'QWidget'"
    )

log = logging.getLogger(__name__)

_QVTKWidget = _qvtk.QVTKRenderWindowInteractor


class _EndInitChain:
    """Stops the Qt bindings' cooperative ``__init__`` chain before ``BasePlotter``.

    PySide's ``QWidget.__init__`` calls the next ``__init__`` in the MRO; ``BasePlotter`` must
    instead be initialised once, explicitly, after the widget exists.
    """

    def __init__(self, *args, **kwargs) -> None:
        pass


class NativeInteractor(_QVTKWidget, _EndInitChain, pv.BasePlotter):
    """``pyvista.BasePlotter`` drawn by VTK into a native child window.

    Parameters
    ----------
    parent : QWidget, optional
    multi_samples : int
        MSAA samples of the render window (0: none; MSAA is slow on software GL).
    **kwargs
        Passed to ``pyvista.BasePlotter`` (e.g. ``lighting="none"``).

    Attributes
    ----------
    skip_paint : bool
        While true, Qt paint events do not render (a grab of the parent paints every child).
    """

    skip_paint = False

    def __init__(self, parent=None, multi_samples: int = 0, **kwargs) -> None:
        _QVTKWidget.__init__(self, parent)
        pv.BasePlotter.__init__(self, **kwargs)
        self.interactor = self  # the widget, as pyvistaqt's QtInteractor names it
        self._window_id = int(self.winId())
        render_window = self.GetRenderWindow()
        self.ren_win = render_window
        render_window.SetMultiSamples(multi_samples)
        for renderer in self.renderers:
            render_window.AddRenderer(renderer)
        self.iren = pv.RenderWindowInteractor(self, interactor=render_window.GetInteractor())
        self.iren.interactor.RemoveObservers("MouseMoveEvent")  # as QtInteractor: no re-render
        self.iren.initialize()
        self.enable_trackball_style()
        self._first_time = False  # BasePlotter: render() may render

    # ---- BasePlotter / QWidget name clashes: the plotter's meaning wins ----------------------

    def render(self) -> None:  # QWidget.render(target, ...) is something else
        """Render now (synchronous; draws into the native window and swaps)."""
        if getattr(self, "_closed", True):
            return
        pv.BasePlotter.render(self)

    def close(self) -> None:
        """Release the VTK render window, then close the widget (idempotent).

        Every reference to the render window and its interactor is dropped, so that VTK
        destroys them now: a ``vtkXOpenGLRenderWindow`` keeps an X connection of its own until
        it is destroyed, and one still open when the process exits after its X server (as
        pytest-xvfb does) makes Xlib end the process with status 1.
        """
        if getattr(self, "_closed", True):
            return
        interactor = self._Iren
        pv.BasePlotter.close(self)  # EnableRenderOff, Finalize, ren_win = None, _closed
        _QVTKWidget.close(self)  # Qt's close: closeEvent (nothing left to do)
        interactor.RemoveAllObservers()  # VTK's widget observes it with bound methods
        interactor.SetRenderWindow(None)
        self._Iren = _ClosedInteractor()  # Qt input events after close go nowhere
        self._RenderWindow = None

    def _check_has_ren_win(self) -> None:
        # screenshot/image read back this window's pixels: its context must be current (with
        # several views, the last one rendered is)
        if self.render_window is not None:
            self.render_window.MakeCurrent()
        pv.BasePlotter._check_has_ren_win(self)

    # ---- Qt events ---------------------------------------------------------------------------

    def _is_open(self) -> bool:
        # Qt calls the event overrides from inside __init__ (winId() sends WinIdChange) when
        # nothing is set yet: look in __dict__, never through VTK's __getattr__ (which forwards
        # to self._Iren and recurses until it crashes while _Iren does not exist)
        return self.__dict__.get("_closed", True) is False and "_window_id" in self.__dict__

    def paintEvent(self, event) -> None:  # noqa: N802 (Qt name)
        """Expose / resize: VTK redraws the window (never after :meth:`close`)."""
        if self._is_open() and not self.skip_paint:
            self._Iren.Render()

    def closeEvent(self, event) -> None:  # noqa: N802 (Qt name)
        self.close()
        event.accept()

    def resizeEvent(self, event) -> None:  # noqa: N802 (Qt name)
        if self._is_open():
            super().resizeEvent(event)

    def event(self, event) -> bool:
        # a native window recreated by Qt (e.g. reparenting to another top-level) gets a new
        # id: VTK must let go of the old one and draw into the new one
        if event.type() == event.Type.WinIdChange and self._is_open():
            new_id = int(self.winId())
            if new_id != self._window_id:
                log.debug("native view window id changed: %#x -> %#x", self._window_id, new_id)
                self._window_id = new_id
                self.ren_win.Finalize()
                self.ren_win.SetWindowInfo(str(new_id))
        return super().event(event)

    # ---- on-screen synchronisation (benchmarks, tests) ---------------------------------------

    def x_display_address(self) -> int | None:
        """Address of the X ``Display`` VTK draws with (its own connection), or ``None``."""
        rw = self.render_window
        if rw is None or not hasattr(rw, "GetGenericDisplayId"):
            return None
        text = rw.GetGenericDisplayId()  # e.g. "_00005583f0d1c2a0_p_void"
        if not text or not text.startswith("_"):
            return None
        try:
            return int(text[1:].split("_", 1)[0], 16) or None
        except ValueError:
            return None


class _ClosedInteractor:
    """Stands in for the interactor of a closed view: every VTK interactor call is a no-op
    (VTK's widget forwards Qt's input events to ``self._Iren``)."""

    def __getattr__(self, name: str):
        return _ignore


def _ignore(*args, **kwargs) -> None:
    return None


_xlib = None


def x_sync(display_address: int) -> None:
    """``XSync(display, False)``: returns once the X server has handled every request VTK sent
    on that connection (the swapped image included)."""
    global _xlib
    if _xlib is None:
        _xlib = ctypes.CDLL("libX11.so.6")
        _xlib.XSync.argtypes = [ctypes.c_void_p, ctypes.c_int]
        _xlib.XSync.restype = ctypes.c_int
    _xlib.XSync(ctypes.c_void_p(display_address), 0)
