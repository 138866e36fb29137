"""Helpers shared by the benchmark scripts (script plumbing, not library code).

The scripts import this module as ``from _common import ...``: a script's own folder is first
on ``sys.path`` when it is run as ``python benchmarks/<script>.py``.
"""

from __future__ import annotations

from pathlib import Path

from spfc_core.bench import resolve_root
from spfc_core.errors import InputError


def resolve_root_or_exit(protocol: str, root: str | Path | None, flag: str = "--data") -> Path:
    """:func:`spfc_core.bench.resolve_root` for scripts: a bad or missing data folder exits
    with the message on stderr (status 1) instead of a traceback."""
    try:
        return resolve_root(protocol, root, flag)
    except InputError as exc:
        raise SystemExit(f"error: {exc}") from None
