"""The GUI's state: the loaded problem, observed by the views through Qt signals.

:class:`ProblemModel` holds the :class:`~spfc_core.Shape` objects exactly as
:func:`spfc_core.load_mesh` returned them (file vertex order, file units), so that a later
solver run and every view share the same arrays. Views never load or modify shapes; they
react to :attr:`ProblemModel.full_changed` and :attr:`ProblemModel.parts_changed`.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal

from spfc_core import MeshWarning, Shape, load_mesh
from spfc_core.datasets import GroundTruth
from spfc_core.pipeline import MatchResult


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


class ProblemModel(QObject):
    """A full shape and its parts, with change signals.

    Signals
    -------
    full_changed(object)
        The new full :class:`~spfc_core.Shape`, or ``None`` when cleared.
    parts_changed(list)
        The new list of part shapes (a copy).
    changed()
        Emitted after either of the above.
    gts_changed()
        Ground truth of a part was set.
    result_changed(object)
        A new :class:`~spfc_core.pipeline.MatchResult`, or ``None`` when cleared.
    """

    full_changed = Signal(object)
    parts_changed = Signal(list)
    changed = Signal()
    gts_changed = Signal()
    result_changed = Signal(object)

    def __init__(self, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._full: Shape | None = None
        self._parts: list[Shape] = []
        self._gts: list[GroundTruth | None] = []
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

    def is_empty(self) -> bool:
        """True when neither a full shape nor parts are loaded."""
        return self._full is None and not self._parts

    def set_full(self, shape: Shape | None) -> None:
        """Replace the full shape (``None`` clears it)."""
        if shape is not None and not isinstance(shape, Shape):
            raise TypeError(f"expected a Shape, got {type(shape).__name__}")
        self._full = shape
        self._gts = [None] * len(self._parts)
        self.clear_result()
        self.full_changed.emit(shape)
        self.changed.emit()

    def set_parts(self, shapes: Sequence[Shape]) -> None:
        """Replace all parts."""
        shapes = list(shapes)
        for s in shapes:
            if not isinstance(s, Shape):
                raise TypeError(f"expected Shape parts, got {type(s).__name__}")
        old = dict(zip(map(id, self._parts), self._gts, strict=True))
        self._parts = shapes
        self._gts = [old.get(id(s)) for s in shapes]  # kept for parts that stay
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

    # ---- ground truth and results --------------------------------------------------------

    @property
    def gts(self) -> tuple[GroundTruth | None, ...]:
        """Ground truth of each part (``None`` where not loaded)."""
        return tuple(self._gts)

    @property
    def has_ground_truth(self) -> bool:
        """True when at least one part has ground truth."""
        return any(g is not None for g in self._gts)

    def set_ground_truth(self, index: int, gt: GroundTruth | None) -> None:
        """Set the ground truth of part ``index`` (checked by the loader beforehand)."""
        self._gts[index] = gt
        self.gts_changed.emit()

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
    def is_complete(self) -> bool:
        """A full shape and at least one part are loaded."""
        return self._full is not None and bool(self._parts)

    def clear(self) -> None:
        """Remove everything."""
        self.set_problem(None, [])

    def summary(self) -> str:
        """One line with names and vertex counts, for the status bar."""
        if self.is_empty():
            return "No shapes loaded: File ▸ Open full shape, then File ▸ Add parts"
        full = self._full
        head = f"Full: {full.name} ({full.n_vertices:,} vertices)" if full else "Full: none"
        if not self._parts:
            return f"{head}  |  Parts: none"
        items = ", ".join(f"{p.name} ({p.n_vertices:,})" for p in self._parts)
        total = sum(p.n_vertices for p in self._parts)
        return f"{head}  |  {len(self._parts)} parts, {total:,} vertices: {items}"
