"""The loaded problem: full shape, parts, their ground truth and the last result (no Qt).

:class:`ProblemModel` holds the :class:`~spfc_core.Shape` objects exactly as
:func:`spfc_core.load_mesh` returned them (file vertex order, file units), so that a later
solver run and every view share the same arrays. Views never load or modify shapes; they
connect to the model's :class:`~spfc_gui.components.events.Event`\\ s.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from spfc_core import MeshWarning, Shape, load_mesh
from spfc_core.datasets import GroundTruth
from spfc_core.pipeline import MatchResult

from .. import coloring, files
from .events import Event


def load_shapes(paths: Iterable[str | Path]) -> tuple[list[Shape], list[str]]:
    """Load meshes through :func:`spfc_core.load_mesh`, all or nothing.

    Parameters
    ----------
    paths : iterable of str or Path
        Mesh files.

    Returns
    -------
    shapes : list of Shape
        One shape per path, in the given order.
    notes : list of str
        Messages of the :class:`~spfc_core.MeshWarning` repairs made while loading.

    Raises
    ------
    spfc_core.MeshError
        For the first file that cannot be used; nothing is returned then.
    """
    shapes: list[Shape] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", MeshWarning)
        for path in paths:
            shapes.append(load_mesh(path))
    notes = [str(w.message) for w in caught if issubclass(w.category, MeshWarning)]
    return shapes, notes


class ProblemModel:
    """A full shape and its parts, their ground truth and the last match result.

    Events
    ------
    full_changed(shape)
        The new full :class:`~spfc_core.Shape`, or ``None`` when cleared.
    parts_changed(shapes)
        The new list of part shapes (a copy).
    changed()
        Emitted after either of the above.
    gts_changed()
        Ground truth of a part was set.
    result_changed(result)
        A new :class:`~spfc_core.pipeline.MatchResult`, or ``None`` when cleared.

    Attributes
    ----------
    result : MatchResult or None
    evaluation : list of PartEvaluation or None
        One entry per part (:class:`~spfc_gui.solver_process.PartEvaluation`, ``None``
        without ground truth); empty without a result.
    thresholds : (t,) ndarray or None
        Abscissae of the evaluation's cumulative curves.
    report : dict or None
        :func:`spfc_core.export.evaluate_result` of the result (reused by the export).
    """

    def __init__(self) -> None:
        self.full_changed = Event("problem.full_changed")
        self.parts_changed = Event("problem.parts_changed")
        self.changed = Event("problem.changed")
        self.gts_changed = Event("problem.gts_changed")
        self.result_changed = Event("problem.result_changed")
        self._full: Shape | None = None
        self._parts: list[Shape] = []
        self._gts: list[GroundTruth | None] = []
        self._gt_paths: list[str | None] = []
        self.result: MatchResult | None = None
        self.evaluation: list = []
        self.thresholds: np.ndarray | None = None
        self.report: dict | None = None

    @property
    def full(self) -> Shape | None:
        """The full shape, or ``None``."""
        return self._full

    @property
    def parts(self) -> tuple[Shape, ...]:
        """The part shapes, in display order."""
        return tuple(self._parts)

    @property
    def n_parts(self) -> int:
        """Number of parts."""
        return len(self._parts)

    @property
    def part_names(self) -> list[str]:
        """Names of the parts, in order."""
        return [p.name for p in self._parts]

    def is_empty(self) -> bool:
        """True when neither a full shape nor parts are loaded."""
        return self._full is None and not self._parts

    @property
    def is_complete(self) -> bool:
        """A full shape and at least one part are loaded."""
        return self._full is not None and bool(self._parts)

    def set_full(self, shape: Shape | None) -> None:
        """Replace the full shape (``None`` clears it); every part's ground truth is dropped."""
        if shape is not None and not isinstance(shape, Shape):
            raise TypeError(f"expected a Shape, got {type(shape).__name__}")
        self._full = shape
        self._gts = [None] * len(self._parts)
        self._gt_paths = [None] * len(self._parts)
        self.clear_result()
        self.full_changed.emit(shape)
        self.changed.emit()

    def set_parts(self, shapes: Sequence[Shape]) -> None:
        """Replace all parts (ground truth is kept for the parts that stay)."""
        shapes = list(shapes)
        for s in shapes:
            if not isinstance(s, Shape):
                raise TypeError(f"expected Shape parts, got {type(s).__name__}")
        entries = zip(self._parts, self._gts, self._gt_paths, strict=True)
        old = {id(p): (g, path) for p, g, path in entries}
        kept = [old.get(id(s), (None, None)) for s in shapes]
        self._parts = shapes
        self._gts = [g for g, _ in kept]
        self._gt_paths = [path for _, path in kept]
        self.clear_result()
        self.parts_changed.emit(list(shapes))
        self.changed.emit()

    def add_parts(self, shapes: Sequence[Shape]) -> None:
        """Append parts after the existing ones."""
        self.set_parts([*self._parts, *shapes])

    def set_problem(self, full: Shape | None, parts: Sequence[Shape]) -> None:
        """Replace the full shape and the parts together."""
        self.set_full(full)
        self.set_parts(parts)

    def clear(self) -> None:
        """Remove everything."""
        self.set_problem(None, [])

    # ---- ground truth --------------------------------------------------------------------

    @property
    def gts(self) -> tuple[GroundTruth | None, ...]:
        """Ground truth of each part (``None`` where not loaded)."""
        return tuple(self._gts)

    @property
    def gt_paths(self) -> tuple[str | None, ...]:
        """The file each part's ground truth was read from (``None`` where not loaded)."""
        return tuple(self._gt_paths)

    @property
    def has_ground_truth(self) -> bool:
        """True when at least one part has ground truth."""
        return any(g is not None for g in self._gts)

    def set_ground_truth(self, index: int, gt: GroundTruth | None, path: str | None = None) -> None:
        """Set the ground truth of part ``index`` (checked by the loader beforehand)."""
        self._gts[index] = gt
        self._gt_paths[index] = None if gt is None else (str(path) if path else None)
        self.gts_changed.emit()

    def load_ground_truth(self, paths: Sequence[str | Path]) -> int:
        """Read ground-truth files and give each to its part (paired by name, else by order).

        All or nothing: nothing changes when a file fails.

        Returns
        -------
        int
            Number of files loaded.

        Raises
        ------
        spfc_core.SPFCError, ValueError, OSError
            No problem loaded, a file that pairs with no part, or a file that cannot be read
            or does not fit its part (the message names the file).
        """
        from spfc_core.datasets import load_ground_truth

        full, parts = self._full, self._parts
        if full is None or not parts:
            raise ValueError("load the full shape and the parts first")
        index = files.pair_ground_truth(paths, [p.source for p in parts])
        gts = [load_ground_truth(p, full, parts[i]) for p, i in zip(paths, index, strict=True)]
        for i, gt, path in zip(index, gts, paths, strict=True):
            self.set_ground_truth(i, gt, str(path))
        return len(gts)

    # ---- results -------------------------------------------------------------------------

    def set_result(
        self,
        result: MatchResult | None,
        evaluation: Sequence = (),
        thresholds: np.ndarray | None = None,
        report: dict | None = None,
    ) -> None:
        """Store a run's result and its evaluation (``None`` entries for parts without GT).

        ``report`` is :func:`spfc_core.evaluate.evaluate_result`, reused by the export.
        """
        self.result = result
        self.evaluation = list(evaluation) or [None] * len(self._parts)
        self.thresholds = thresholds
        self.report = report
        self.result_changed.emit(result)

    def clear_result(self) -> None:
        """Forget the result (the problem changed)."""
        if self.result is not None:
            self.set_result(None)

    @property
    def is_evaluated(self) -> bool:
        """True when there is a result and at least one part was evaluated against GT."""
        return self.result is not None and any(e is not None for e in self.evaluation)

    # ---- texts and exports ---------------------------------------------------------------

    def summary(self) -> str:
        """One line with names and vertex counts, for the status bar."""
        if self.is_empty():
            return "No shapes loaded: File ▸ Open full shape, then File ▸ Add parts"
        full = self._full
        unit = "points" if full is not None and full.is_point_cloud else "vertices"
        head = f"Full: {full.name} ({full.n_vertices:,} {unit})" if full else "Full: none"
        if not self._parts:
            return f"{head}  |  Parts: none"
        items = ", ".join(f"{p.name} ({p.n_vertices:,})" for p in self._parts)
        total = sum(p.n_vertices for p in self._parts)
        unit = "points" if all(p.is_point_cloud for p in self._parts) else "vertices"
        return f"{head}  |  {len(self._parts)} parts, {total:,} {unit}: {items}"

    def recent_entry(self) -> dict | None:
        """The problem as a recent-files entry (``full``, ``parts``, ``gts`` paths), or
        ``None`` when it is incomplete or the full shape has no file (the demo does)."""
        full = self._full
        if full is None or not self._parts or not Path(full.source).is_file():
            return None
        return {
            "full": str(full.source),
            "parts": [str(p.source) for p in self._parts],
            "gts": list(self._gt_paths),
        }

    def export(
        self, outdir: str | Path, command: str = "spfc-gui export", overwrite: bool = False
    ) -> list[Path]:
        """Write the files of ``spfc match`` for the result into ``outdir`` (atomically).

        ``outdir`` must be new or empty, or hold an earlier run and ``overwrite`` be true (that
        run is then replaced as a whole); a folder with other files is always refused.

        Raises
        ------
        ValueError
            When there is no result.
        spfc_core.SPFCError, OSError
            When writing fails; ``outdir`` is then as it was.
        """
        from spfc_core.export import export_result

        result, full = self.result, self._full
        if result is None or full is None:
            raise ValueError("run Match first")
        parts = list(self._parts)
        gts = (
            [
                g if g is not None else np.full(p.n_vertices, -1, np.int64)
                for g, p in zip(self._gts, parts, strict=True)
            ]
            if self.report
            else None
        )
        colors = (coloring.part_palette(len(parts)) * 255).round().astype(np.uint8)
        written = export_result(
            outdir,
            full,
            parts,
            result,
            gts=gts,
            evaluation=self.report,
            colors=colors,
            report_extra={"command": command},
            overwrite=overwrite,
        )
        return list(written.values())
