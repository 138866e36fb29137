"""File helpers of the GUI: atomic writes, recent problems, ground-truth pairing (no Qt, no VTK).

The recent-problems list is kept in any settings store with ``value(key, default)`` and
``setValue(key, value)`` (the app passes a ``QSettings``).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol

from spfc_core.fileio import atomic_write_path
from spfc_core.pointcloud import POINT_CLOUD_SUFFIXES

MESH_SUFFIXES = (".off", ".ply", ".obj", ".stl", *POINT_CLOUD_SUFFIXES)
"""Suffixes of shape files: meshes and point clouds (``.xyz``, ``.pts``, ``.npy``)."""
GT_SUFFIXES = (".map", ".baryc_gt", ".baryc_gt_sym")
SESSION_SUFFIX = ".spfc"
MAX_RECENT = 8


class SettingsStore(Protocol):
    """What the recent list needs of a settings store (``QSettings`` has it)."""

    def value(self, key: str, default: Any = ...) -> Any: ...

    def setValue(self, key: str, value: Any) -> None: ...  # noqa: N802 (QSettings' name)


def _suffix(path: str | Path) -> str:
    name = Path(path).name.lower()
    if name.endswith(".gz"):
        name = name[:-3]
    return Path(name).suffix


def stem(path: str | Path) -> str:
    """File name without ``.gz`` and the format suffix (``part_1.map.gz`` → ``part_1``)."""
    name = Path(path).name
    if name.lower().endswith(".gz"):
        name = name[:-3]
    return Path(name).stem


def is_mesh(path: str | Path) -> bool:
    return _suffix(path) in MESH_SUFFIXES


def is_session(path: str | Path) -> bool:
    return Path(path).suffix.lower() == SESSION_SUFFIX


def is_ground_truth(path: str | Path) -> bool:
    return _suffix(path) in GT_SUFFIXES


def pair_ground_truth(gt_paths: Sequence[str | Path], part_sources: Sequence[str]) -> list[int]:
    """Part index of each ground-truth file: same stem as the part's file, else file order.

    Raises
    ------
    ValueError
        When a file matches no part by name and the counts differ.
    """
    part_stems = [stem(s) for s in part_sources]
    out = []
    for i, p in enumerate(gt_paths):
        s = stem(p)
        if s in part_stems:
            out.append(part_stems.index(s))
        elif len(gt_paths) == len(part_sources):
            out.append(i)
        else:
            raise ValueError(
                f"{p}: no part is named {s!r}; name ground-truth files after their "
                "parts (part_1.off ↔ part_1.map) or give one file per part"
            )
    return out


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Write through a temporary file in the same folder, then rename over ``path``.

    ``write(tmp_path)`` produces the file; if it raises, ``path`` is untouched.
    """
    return atomic_write_path(path, write, suffix=Path(path).suffix)


# ---- recent problems -------------------------------------------------------------------------


def recent_problems(settings: SettingsStore) -> list[dict]:
    """Recent problems, newest first: dicts with ``full``, ``parts``, ``gts`` (paths)."""
    raw = settings.value("recent/problems", "[]")
    try:
        items = json.loads(raw) if isinstance(raw, str) else []
    except json.JSONDecodeError:
        return []
    return [i for i in items if isinstance(i, dict) and isinstance(i.get("full"), str)]


def add_recent(
    settings: SettingsStore, full: str, parts: Sequence[str], gts: Sequence[str | None] = ()
) -> None:
    """Put a problem at the top of the recent list (deduplicated, at most :data:`MAX_RECENT`)."""
    entry = {
        "full": str(full),
        "parts": [str(p) for p in parts],
        "gts": [None if g is None else str(g) for g in gts],
    }
    items = [
        i
        for i in recent_problems(settings)
        if (i.get("full"), i.get("parts")) != (entry["full"], entry["parts"])
    ]
    settings.setValue("recent/problems", json.dumps([entry, *items][:MAX_RECENT]))


def recent_label(entry: dict) -> str:
    """Menu text of a recent problem."""
    n = len(entry.get("parts", []))
    return f"{Path(entry['full']).name} + {n} part{'s' if n != 1 else ''}  ({entry['full']})"
