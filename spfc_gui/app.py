"""``spfc-gui`` entry point: parse arguments, load the problem, show the window.

Examples
--------
::

    spfc-gui full.off part_0.off part_1.off --gt part_0.map part_1.map
    spfc-gui --demo
    spfc-gui --demo --screenshot window.png --quit     # e.g. under xvfb-run
    spfc-gui --demo --auto-match --screenshot docs/screenshot.png --quit
    spfc-gui --demo --auto-match --save-session demo.spfc --quit
    spfc-gui demo.spfc                                  # the saved match, nothing re-run
    spfc-gui demo.spfc --screenshot window.png --quit
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

from spfc_core import InputError, MeshError

from .files import is_session

EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2
EXIT_INTERRUPTED = 130
"""Exit code after Ctrl-C (128 + SIGINT, as shells report it)."""

SIGNAL_POLL_MS = 200
"""Qt's event loop runs C++ code: Python handles a signal only when it next runs some Python,
so a timer wakes it this often (Ctrl-C takes effect within this time)."""

SHOW_MODES = ("eta", "colour", "texture", "tpfpfn", "error")

_SOURCE_DEMO = Path(__file__).resolve().parent.parent / "assets" / "demo"


def demo_dirs() -> list[Path]:
    """Folders searched for the demo: the installed ``spfc_assets`` package, then the checkout.

    ``pyproject.toml`` installs the repository's ``assets/`` folder as the package
    ``spfc_assets`` (with ``demo/*`` as package data), so the demo ships with ``pip install .``;
    a plain source checkout falls back to ``<repo>/assets/demo``.
    """
    dirs = []
    try:
        import spfc_assets

        dirs.append(Path(spfc_assets.__file__).resolve().parent / "demo")
    except ImportError:
        pass
    if _SOURCE_DEMO not in dirs:
        dirs.append(_SOURCE_DEMO)
    return dirs


def _natural_key(path: Path) -> list:
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name)]


def find_demo() -> tuple[Path, list[Path]]:
    """Locate the bundled demo problem.

    Returns
    -------
    full : Path
        ``full.off``.
    parts : list of Path
        ``part_*.off`` in natural order (``part_2`` before ``part_10``).

    Raises
    ------
    FileNotFoundError
        If no folder of :func:`demo_dirs` holds ``full.off`` and at least one part.
    """
    folders = demo_dirs()
    for folder in folders:
        parts = sorted(folder.glob("part_*.off"), key=_natural_key)
        if (folder / "full.off").is_file() and parts:
            return folder / "full.off", parts
    where = " or ".join(str(d) for d in folders)
    raise FileNotFoundError(f"demo meshes not found (full.off and part_*.off in {where})")


def build_parser() -> argparse.ArgumentParser:
    """Command-line parser of ``spfc-gui``."""
    parser = argparse.ArgumentParser(
        prog="spfc-gui",
        description="Show a full shape and its parts (SPFC multi-part shape matching).",
    )
    parser.add_argument(
        "full", nargs="?", metavar="FULL", help="full shape mesh file, or a session file (.spfc)"
    )
    parser.add_argument("parts", nargs="*", metavar="PART", help="part mesh files")
    parser.add_argument(
        "--demo", action="store_true", help="load the bundled demo problem (with its ground truth)"
    )
    parser.add_argument(
        "--gt",
        nargs="+",
        metavar="GT",
        default=[],
        help="ground truth per part (.map, .baryc_gt; paired by file name)",
    )
    parser.add_argument(
        "--config",
        metavar="FILE",
        type=Path,
        help="MatchConfig file (TOML or JSON) for the fields the panel lacks",
    )
    parser.add_argument(
        "--auto-match",
        action="store_true",
        help="run Match at start; --screenshot and --quit wait for its end",
    )
    parser.add_argument(
        "--show",
        choices=SHOW_MODES,
        default=None,
        help="display mode after --auto-match (default: the final frame)",
    )
    parser.add_argument(
        "--screenshot",
        metavar="PATH",
        type=Path,
        help="save a PNG of the window after the first render (or the match)",
    )
    parser.add_argument(
        "--save-session",
        metavar="FILE",
        type=Path,
        help="save a session file (.spfc) after loading (or after --auto-match's match)",
    )
    parser.add_argument(
        "--session-meshes",
        choices=("embed", "reference"),
        default="embed",
        help="--save-session: embed the meshes (default) or refer to their files by path and "
        "content hash",
    )
    parser.add_argument(
        "--quit",
        action="store_true",
        help="exit after showing the window (and writing --screenshot)",
    )
    return parser


def _inputs(args: argparse.Namespace, parser: argparse.ArgumentParser) -> list[Path]:
    args.session = None
    if args.demo:
        if args.full:
            parser.error("--demo cannot be combined with FULL/PART files")
        full, parts = find_demo()
        if not args.gt:
            args.gt = [str(g) for g in (p.with_suffix(".map") for p in parts) if g.is_file()]
        return [full, *parts]
    if args.full and is_session(args.full):
        if args.parts or args.gt:
            parser.error("a session file (.spfc) is opened alone, without PART or --gt files")
        args.session = Path(args.full)
        return []
    if args.auto_match and not args.parts:
        parser.error("--auto-match needs a full shape and at least one part")
    return [Path(p) for p in ([args.full] if args.full else []) + args.parts]


def _display_problem() -> str | None:
    """Why Qt cannot open a window here, or ``None`` (checked before Qt would abort)."""
    if not sys.platform.startswith("linux") or os.environ.get("QT_QPA_PLATFORM"):
        return None
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    return (
        "no display (DISPLAY is not set); run under a desktop session or "
        'e.g. xvfb-run -a -s "-screen 0 1600x1200x24" spfc-gui ...'
    )


def _wait_exposed(window, timeout_s: float = 10.0) -> None:
    """Process events until the window is on screen (or the timeout passes)."""
    from PySide6.QtWidgets import QApplication

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        QApplication.processEvents()
        handle = window.windowHandle()
        if handle is not None and handle.isExposed():
            break
        time.sleep(0.01)
    QApplication.processEvents()


def main(argv: list[str] | None = None) -> int:
    """Run ``spfc-gui``.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        0 on success, 1 when no window can be shown or the screenshot fails, 2 for bad input
        files in ``--quit`` mode (the message goes to stderr), 130 after Ctrl-C (the window
        is closed as by its Quit action: a running match is cancelled, its solver process
        ended; no traceback).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        paths = _inputs(args, parser)
    except FileNotFoundError as exc:
        print(f"spfc-gui: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    problem = _display_problem()
    if problem:
        print(f"spfc-gui: {problem}", file=sys.stderr)
        return EXIT_FAILURE
    try:
        return _run(args, paths)
    except KeyboardInterrupt:  # Ctrl-C before the window existed (imports, loading)
        print("spfc-gui: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


class _Interrupt:
    """Ctrl-C (SIGINT) closes the window and quits the event loop, quietly.

    Python's default handler raises ``KeyboardInterrupt`` wherever the interpreter happens to
    be, which inside a Qt callback prints a traceback and leaves the event loop running. This
    handler instead closes the window (its ``closeEvent`` cancels a run and waits for the
    solver process) and quits the event loop; :func:`main` then returns
    :data:`EXIT_INTERRUPTED`. Before the window exists it raises ``KeyboardInterrupt``, which
    :func:`main` turns into the same exit code.
    """

    def __init__(self, app) -> None:
        import signal

        from PySide6.QtCore import QTimer

        self.app = app
        self.window = None
        self.interrupted = False
        self._previous = signal.signal(signal.SIGINT, self._handle)
        self._timer = QTimer()
        self._timer.setInterval(SIGNAL_POLL_MS)
        self._timer.timeout.connect(lambda: None)  # a turn of Python for the handler
        self._timer.start()

    def _handle(self, _signum, _frame) -> None:
        if self.window is None:
            raise KeyboardInterrupt
        if self.interrupted:
            return  # already closing
        self.interrupted = True
        from PySide6.QtCore import QTimer

        QTimer.singleShot(0, self._close)  # from the event loop, not inside this handler

    def _close(self) -> None:
        self.window.ask_before_discarding = False  # Ctrl-C quits without questions
        self.window.close()
        self.app.quit()

    def exec(self) -> None:
        """``app.exec()``, unless Ctrl-C came already (then the window is closed, and a
        ``quit`` outside the event loop would not have ended it)."""
        if not self.interrupted:
            self.app.exec()

    def restore(self) -> None:
        import signal

        self._timer.stop()
        signal.signal(signal.SIGINT, self._previous)


def _run(args: argparse.Namespace, paths: list[Path]) -> int:
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance() or QApplication([sys.argv[0] if sys.argv else "spfc-gui"])
    app.setApplicationName("SPFC")
    interrupt = _Interrupt(app)
    try:
        code = _run_app(app, args, paths, interrupt)
    finally:
        interrupt.restore()
    return EXIT_INTERRUPTED if interrupt.interrupted else code


def _run_app(app, args: argparse.Namespace, paths: list[Path], interrupt: _Interrupt) -> int:
    from PySide6.QtCore import QTimer

    from ._qt.main_window import MainWindow
    from .components import ProblemModel, load_shapes

    try:
        config = _config(args)
    except InputError as exc:
        print(f"spfc-gui: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    model = ProblemModel()
    error = None
    try:
        shapes, notes = load_shapes(paths)
    except MeshError as exc:
        if args.quit:
            print(f"spfc-gui: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        shapes, notes, error = [], [], str(exc)
    if shapes:
        model.set_problem(shapes[0], shapes[1:])
    window = MainWindow(model, base_config=config)
    window.ask_before_discarding = not args.quit  # someone is there to answer
    interrupt.window = window
    window.show()
    _wait_exposed(window)
    window.render_all()
    if notes:
        window.statusBar().showMessage("; ".join(notes), 15000)
    if shapes and args.gt and not _load_gt(window, args):
        return EXIT_BAD_INPUT
    if args.session is not None and not _open_session(window, args):
        return EXIT_BAD_INPUT
    if args.auto_match and (shapes or window.model.is_complete):
        return _auto_match(app, window, args, interrupt)
    code = EXIT_OK
    if args.save_session:
        code = _save_session(window, args)
    if args.screenshot and code == EXIT_OK:
        code = _screenshot(window, args.screenshot)
    if args.quit or interrupt.interrupted:
        _close(app, window)
        return code
    if error:
        QTimer.singleShot(0, lambda: window.show_error("Cannot load mesh", error))
    interrupt.exec()
    return code


def _config(args: argparse.Namespace):
    from spfc_core.config import MatchConfig

    return MatchConfig.from_file(args.config) if args.config else None


def _load_gt(window, args: argparse.Namespace) -> bool:
    """Load ``--gt``; in ``--quit`` mode a failure is printed instead of shown."""
    if not args.quit:
        window.load_ground_truth(args.gt)
        return True
    messages = []
    window.show_error = lambda title, msg: messages.append(msg)
    ok = window.load_ground_truth(args.gt)
    del window.show_error
    if not ok:
        print(
            f"spfc-gui: {messages[0] if messages else 'cannot load ground truth'}", file=sys.stderr
        )
    return ok


def _open_session(window, args: argparse.Namespace) -> bool:
    """Open the session file; in ``--quit`` mode its problems are printed instead of shown."""
    if not args.quit:
        return window.open_session(args.session) or True  # the dialog said why; keep going
    messages: list[str] = []
    window.show_error = lambda title, msg: messages.append(msg)
    window.show_info = lambda title, msg: print(f"spfc-gui: {msg}", file=sys.stderr)
    ok = window.open_session(args.session)
    del window.show_error, window.show_info
    if not ok:
        print(f"spfc-gui: {messages[0] if messages else 'cannot open session'}", file=sys.stderr)
    return ok


def _save_session(window, args: argparse.Namespace) -> int:
    """``--save-session``: write the session; exit code 1 when it fails (message on stderr)."""
    messages: list[str] = []
    window.show_error = lambda title, msg: messages.append(msg)
    try:
        saved = window.save_session(args.save_session, mesh_mode=args.session_meshes)
    finally:
        del window.show_error
    if saved is None:
        print(f"spfc-gui: {messages[0] if messages else 'cannot save session'}", file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_OK


def _auto_match(app, window, args: argparse.Namespace, interrupt: _Interrupt) -> int:
    """Run Match, wait for its end, then screenshot (and quit); exit code 1 if it failed."""
    state = {"code": EXIT_OK}
    if args.quit:  # no one is there to close a dialog: print instead
        window.show_error = lambda title, msg: print(f"spfc-gui: {title}: {msg}", file=sys.stderr)

    def ended(outcome: str) -> None:
        if outcome != "finished":
            state["code"] = EXIT_FAILURE
        else:
            _apply_show(window, args.show)
            if args.save_session:
                state["code"] = _save_session(window, args)
            if args.screenshot and state["code"] == EXIT_OK:
                state["code"] = _screenshot(window, args.screenshot)
        if args.quit:
            app.quit()

    window.run_ended.connect(ended)
    if not window.start_match():
        return EXIT_FAILURE
    interrupt.exec()
    if args.quit or interrupt.interrupted:
        _close(app, window)
    return state["code"]


def _apply_show(window, mode: str | None) -> None:
    """Put the window in a display mode of :data:`SHOW_MODES` (for screenshots)."""
    if mode is None:
        return
    if mode in ("colour", "texture"):
        window.set_overlay("timeline")
        window.set_transfer(mode)
        window.show_frame(len(window.history) - 1)
    elif mode == "eta":
        window.set_overlay("timeline")
        window.show_frame(window.history.last_eta_index())
    else:
        window.set_overlay(mode)
    window.render_all()


def _close(app, window) -> None:
    window.ask_before_discarding = False
    window.close()
    window.deleteLater()
    app.processEvents()


def _screenshot(window, path: Path) -> int:
    try:
        saved = window.save_screenshot(path)
    except OSError as exc:
        print(f"spfc-gui: {exc}", file=sys.stderr)
        return EXIT_FAILURE
    window.statusBar().showMessage(f"Saved {saved}", 8000)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
