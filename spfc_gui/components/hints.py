"""Region hints the user brushes on the full shape (no Qt): "part i is here" and "no part
here"; clear one part's hint or all; undo and redo.

The model keeps the hints as masks in the full shape's vertex indices (what the views draw
and session files store: ``here`` (m, n) and ``none`` (n,) bool) and gives the run
:class:`spfc_core.hints.Hint` rows in file vertex order (:meth:`HintsModel.for_match`). A
brush dab marks the full vertices within the brush radius (Euclidean, relative to
sqrt(area(full)), so the same setting suits any units) for the brush's target; painting over
another target's vertices moves them to the new one (a vertex has one hint at most). A dab
that would make a part's hint larger than the part (:data:`spfc_core.hints.AREA_LIMIT`) is
refused with :class:`~spfc_core.hints.HintError`, leaving the hints as they were.
"""

from __future__ import annotations

import logging

import numpy as np

from spfc_core.hints import AREA_LIMIT, Hint, HintError, HintSet

from .events import Event
from .problem import ProblemModel

log = logging.getLogger(__name__)

#: Undo steps kept.
UNDO_DEPTH = 100
#: Brush radii offered by the app, relative to sqrt(area(full)).
BRUSH_RADII = {"small": 0.02, "medium": 0.05, "large": 0.1}
#: The brush target meaning "no part here".
NO_PART = None


class HintsModel:
    """The problem's region hints and the brush.

    Attributes
    ----------
    target : int or None
        What the brush paints: part index ("part i is here") or None ("no part here").
    radius : float
        Brush radius relative to sqrt(area(full)).

    Events
    ------
    changed()
        The hints changed (painted, cleared, undone, restored, reset).
    brush_changed()
        The brush's target or radius changed.
    """

    def __init__(self, problem: ProblemModel) -> None:
        self.problem = problem
        self.changed = Event("hints.changed")
        self.brush_changed = Event("hints.brush_changed")
        self.target: int | None = 0
        self.radius = BRUSH_RADII["medium"]
        self._here: np.ndarray | None = None  # (m, n) bool, or None for no problem
        self._none: np.ndarray | None = None
        self._undo: list[tuple[np.ndarray, np.ndarray]] = []
        self._redo: list[tuple[np.ndarray, np.ndarray]] = []
        self._in_stroke = False  # dabs of one stroke are one undo step
        self._stroke_recorded = False

    # ---- state -----------------------------------------------------------------------------

    def _arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """The masks, (re)made empty when the problem's size changed."""
        full, m = self.problem.full, self.problem.n_parts
        if full is None or m == 0:
            raise HintError("hints", "load a full shape and its parts first")
        n = full.n_vertices
        if self._here is None or self._here.shape != (m, n):
            self._here = np.zeros((m, n), dtype=bool)
            self._none = np.zeros(n, dtype=bool)
        return self._here, self._none

    @property
    def here(self) -> np.ndarray | None:
        """(m, n) bool: the vertices of every part's hint (None without a problem)."""
        try:
            return self._arrays()[0].copy()
        except HintError:
            return None

    @property
    def none(self) -> np.ndarray | None:
        """(n,) bool: the "no part here" vertices (None without a problem)."""
        try:
            return self._arrays()[1].copy()
        except HintError:
            return None

    @property
    def count(self) -> int:
        """Hinted vertices in all."""
        if self._here is None:
            return 0
        return int(self._here.sum() + self._none.sum())

    def counts(self) -> list[int]:
        """Hinted vertices per part."""
        return [] if self._here is None else [int(r.sum()) for r in self._here]

    # ---- the brush -------------------------------------------------------------------------

    def set_target(self, target: int | None) -> None:
        """Paint "part ``target`` is here" (0-based), or "no part here" with None."""
        if target is not None and not 0 <= target < self.problem.n_parts:
            raise HintError("hints", f"no part {target}; there are {self.problem.n_parts} parts")
        self.target = None if target is None else int(target)
        self.brush_changed.emit()

    def set_radius(self, radius: float) -> None:
        """Brush radius relative to sqrt(area(full)), > 0."""
        if not (np.isfinite(radius) and radius > 0):
            raise HintError("hints", f"the brush radius must be > 0, got {radius!r}")
        self.radius = float(radius)
        self.brush_changed.emit()

    def brush_vertices(self, vertex: int) -> np.ndarray:
        """(k,) int64: the full vertices a dab at ``vertex`` covers."""
        full = self.problem.full
        if full is None or not 0 <= vertex < full.n_vertices:
            raise HintError("hints", f"no vertex {vertex} on the full shape")
        r = self.radius * float(np.sqrt(full.area))
        near = np.linalg.norm(full.vertices - full.vertices[vertex], axis=1) <= r
        near[vertex] = True
        return np.flatnonzero(near)

    def begin_stroke(self) -> None:
        """Start a stroke: its dabs are undone together."""
        self._in_stroke, self._stroke_recorded = True, False

    def end_stroke(self) -> None:
        """End the stroke :meth:`begin_stroke` started."""
        self._in_stroke = self._stroke_recorded = False

    def paint(self, vertex: int, erase: bool = False) -> int:
        """A dab of the brush at full vertex ``vertex``; ``erase`` removes every hint there.

        Returns
        -------
        int
            Vertices whose hint changed.

        Raises
        ------
        HintError
            No problem, a vertex out of range, or the part's hint would outgrow the part.
        """
        here, none = self._arrays()
        verts = self.brush_vertices(vertex)
        new_here, new_none = here.copy(), none.copy()
        new_here[:, verts] = False
        new_none[verts] = False
        if not erase:
            if self.target is None:
                new_none[verts] = True
            else:
                new_here[self.target, verts] = True
                self._check_area(self.target, new_here[self.target])
        changed = int(np.count_nonzero(new_here != here) + np.count_nonzero(new_none != none))
        if changed:
            self._apply(new_here, new_none)
        return changed

    def _check_area(self, i: int, row: np.ndarray) -> None:
        full, part = self.problem.full, self.problem.parts[i]
        area = float(np.asarray(full.mass)[row].sum())
        if area > AREA_LIMIT * part.area:
            raise HintError(
                "hints",
                f"the hint of part {part.name!r} would cover {area / part.area:.2f} times the "
                "part's area: a part is here only where it fits; use a smaller brush",
            )

    # ---- clearing and undo -----------------------------------------------------------------

    def clear_part(self, i: int | None) -> None:
        """Clear part ``i``'s hint (None: the "no part here" hint); undoable."""
        here, none = self._arrays()
        new_here, new_none = here.copy(), none.copy()
        if i is None:
            new_none[:] = False
        else:
            new_here[i] = False
        self._apply(new_here, new_none, force_step=True)

    def clear(self) -> None:
        """Clear every hint (undoable)."""
        if self.count:
            here, none = self._arrays()
            self._apply(np.zeros_like(here), np.zeros_like(none), force_step=True)

    def reset(self) -> None:
        """Forget the hints and their undo history (the problem changed)."""
        self._here = self._none = None
        self._undo.clear()
        self._redo.clear()
        self.changed.emit()

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    def undo(self) -> None:
        if self._undo and self._here is not None:
            self._redo.append((self._here.copy(), self._none.copy()))
            self._here, self._none = self._undo.pop()
            self.changed.emit()

    def redo(self) -> None:
        if self._redo and self._here is not None:
            self._undo.append((self._here.copy(), self._none.copy()))
            self._here, self._none = self._redo.pop()
            self.changed.emit()

    def _apply(self, here: np.ndarray, none: np.ndarray, force_step: bool = False) -> None:
        if force_step or not self._in_stroke or not self._stroke_recorded:
            self._undo.append((self._here.copy(), self._none.copy()))
            del self._undo[:-UNDO_DEPTH]
            self._redo.clear()
            self._stroke_recorded = self._in_stroke
        self._here, self._none = here, none
        self.changed.emit()

    # ---- what the run, the views and session files read ------------------------------------

    def for_match(self) -> list[Hint]:
        """The hints to give ``match(hints=...)`` (file vertex order)."""
        if not self.count:
            return []
        return HintSet(self._here, self._none).to_hints(self.problem.full)

    def as_arrays(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``(here, none)`` for a session file; None for what is empty."""
        if self._here is None:
            return None, None
        here = self._here.copy() if self._here.any() else None
        none = self._none.copy() if self._none.any() else None
        return here, none

    def restore(self, here: np.ndarray | None, none: np.ndarray | None) -> None:
        """Replace the hints by a session's masks with no undo history. A vertex marked for
        several parts, or for a part and "no part", loses those marks (a file edited by
        hand); wrong shapes raise :class:`HintError`, changing nothing."""
        self._undo.clear()
        self._redo.clear()
        if here is None and none is None:
            self._here = self._none = None
            self.changed.emit()
            return
        full, m = self.problem.full, self.problem.n_parts
        n = 0 if full is None else full.n_vertices
        here = np.zeros((m, n), bool) if here is None else np.asarray(here, dtype=bool)
        none = np.zeros(n, bool) if none is None else np.asarray(none, dtype=bool)
        if here.shape != (m, n) or none.shape != (n,):
            raise HintError(
                "hints",
                f"hint masks of shapes {here.shape} and {none.shape} do not fit the problem "
                f"({m} parts, {n} full vertices)",
            )
        clash = (here.sum(axis=0) > 1) | (here.any(axis=0) & none)
        if clash.any():
            log.warning("%d vertices had contradicting hints; they were cleared", clash.sum())
            here = here & ~clash
            none = none & ~clash
        self._here, self._none = here.copy(), none.copy()
        self.changed.emit()

    def overlay(self) -> tuple[np.ndarray, np.ndarray]:
        """What the full view draws: the hinted vertices (k,) int64 and their targets (k,)
        int64 (part index, −1 = no part here)."""
        if not self.count:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        parts_of = np.where(self._here.any(axis=0), np.argmax(self._here, axis=0), -1)
        verts = np.flatnonzero(self._here.any(axis=0) | self._none)
        return verts.astype(np.int64), parts_of[verts].astype(np.int64)


__all__ = ["BRUSH_RADII", "HintsModel", "NO_PART", "UNDO_DEPTH"]
