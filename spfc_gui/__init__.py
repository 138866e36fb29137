"""SPFC desktop app (PySide6 + pyvistaqt).

The GUI only observes: shapes are loaded by :func:`spfc_core.load_mesh`, held by a
:class:`~spfc_gui.model.ProblemModel` and shown by the views of
:class:`~spfc_gui.main_window.MainWindow`. Importing this package does not import Qt; the
submodules do.
"""

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """Run the app; see :func:`spfc_gui.app.main`."""
    from .app import main as _main

    return _main(argv)
