"""Atomic file writes shared by every writer (ground truth, exports, CLI, GUI).

A write goes to a temporary file in the destination folder, is flushed to disk and then
renamed over the destination with :func:`os.replace`, so a failed or interrupted write never
replaces a good file with half a file.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .errors import InputError


def _umask() -> int:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o022


def _check_target(p: Path) -> None:
    if p.is_dir():
        raise InputError(p, "is a directory, not a file")
    if not p.parent.is_dir():
        raise InputError(p, f"folder {p.parent} does not exist")


def _final_mode(p: Path) -> int:
    """Keep an existing file's mode, else the usual 0666 & ~umask (mkstemp makes 0600)."""
    try:
        return p.stat().st_mode & 0o777 if p.exists() else 0o666 & ~_umask()
    except OSError:
        return 0o644


def atomic_write_path(path: str | Path, write: Callable[[Path], Any], suffix: str = ".tmp") -> Path:
    """Let ``write(tmp_path)`` produce the file, then rename it over ``path``.

    For writers that need a file name (image savers, numpy). If ``write`` raises, ``path`` is
    untouched and the temporary file is removed.
    """
    p = Path(path)
    _check_target(p)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=suffix, dir=p.parent)
    except OSError as exc:
        raise InputError(p, f"cannot write ({exc.strerror or exc})") from None
    os.close(fd)
    try:
        mode = _final_mode(p)
        write(Path(tmp))
        os.chmod(tmp, mode)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def atomic_write_bytes(path: str | Path, data: bytes | Callable[[Any], None]) -> None:
    """Write a file atomically: temp file in the same folder, fsync, :func:`os.replace`.

    Parameters
    ----------
    path : str or Path
    data : bytes or callable
        The content, or a function that writes it to the binary file object it receives.

    Raises
    ------
    InputError
        When the folder does not exist or ``path`` is a directory. On any other failure the
        temporary file is removed and the exception propagates; ``path`` is untouched.
    """

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as fh:
            if callable(data):
                data(fh)
            else:
                fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())

    atomic_write_path(path, write)


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write UTF-8 text atomically; gzip-compressed when ``path`` ends in ``.gz``."""
    data = text.encode("utf-8")
    if str(path).lower().endswith(".gz"):
        import gzip

        data = gzip.compress(data, mtime=0)
    atomic_write_bytes(path, data)
