"""SPFC desktop app (PySide6 + pyvistaqt).

The GUI only observes: shapes are loaded by :func:`spfc_core.load_mesh` and held, with the run
and the display state, by the Qt-free models of :mod:`spfc_gui.components`; the widgets of
:mod:`spfc_gui._qt` (:class:`~spfc_gui._qt.main_window.MainWindow`, the 3D views, the panels,
the worker thread) observe them. Importing this package, ``components``, ``app``,
``solver_process``, ``coloring``, ``palette`` or ``files`` does not import Qt, pyvista or VTK.
"""

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Run the app; see :func:`spfc_gui.app.main`."""
    from .app import main as _main

    return _main(argv)
