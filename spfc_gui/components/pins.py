"""Pins the user places in the app (no Qt): pick a part vertex, then its match on the full
shape; move or delete pins; undo and redo.

The views work in the shapes' vertex indices; pins are kept as :class:`spfc_core.pins.Pin`
(file vertex order, what ``match(pins=...)``, the CSV and ``report.json`` use), converted
with :meth:`spfc_core.Shape.to_file_index` / :meth:`~spfc_core.Shape.from_file_index`.
Every change is checked by :func:`spfc_core.pins.check_pins`; a refused change leaves the
pins as they were and raises :class:`~spfc_core.pins.PinError` with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from spfc_core.pins import Pin, PinError, check_pins, read_pins_csv, write_pins_csv

from .events import Event, EventedList
from .problem import ProblemModel

#: Undo steps kept.
UNDO_DEPTH = 100
#: A pick selects a pin when it lands this close to the pin's marker, as a fraction of the
#: shape's bounding-box diagonal (about the marker's size on screen in a fitted view).
SELECT_RADIUS = 0.02


@dataclass(frozen=True)
class PinMarker:
    """What the views draw for one pin: its number (1-based) on both shapes.

    Attributes
    ----------
    number : int
    part : int
    part_vertex : int
        Shape vertex of the part.
    full_vertex : int
        Shape vertex of the full shape.
    """

    number: int
    part: int
    part_vertex: int
    full_vertex: int


class PinsModel:
    """The problem's pins and the pin being placed.

    Events
    ------
    changed()
        The pins changed (added, moved, removed, undone, loaded).
    pending(part, vertex)
        A part vertex waits for its full-shape match; ``(None, None)`` when cancelled or done.
    selected(index)
        Pin ``index`` (0-based) was selected to be moved; ``None`` when deselected.
    """

    def __init__(self, problem: ProblemModel) -> None:
        self.problem = problem
        self.pins: EventedList[Pin] = EventedList(name="pins")
        self.changed = Event("pins.changed")
        self.pending = Event("pins.pending")
        self.waiting: tuple[int, int] | None = None
        self.selected_index: int | None = None
        self.selected = Event("pins.selected")
        self._undo: list[list[Pin]] = []
        self._redo: list[list[Pin]] = []

    # ---- placing ---------------------------------------------------------------------------

    def begin(self, part: int, vertex: int) -> None:
        """Start a pin at shape ``vertex`` of part ``part``; :meth:`complete` finishes it."""
        parts = self.problem.parts
        if not 0 <= part < len(parts) or not 0 <= vertex < parts[part].n_vertices:
            raise PinError("pins", f"no vertex {vertex} on part {part}")
        self.waiting = (int(part), int(vertex))
        self.pending.emit(*self.waiting)

    def cancel(self) -> None:
        """Drop the pin being placed, and the selection."""
        self.select(None)
        if self.waiting is not None:
            self.waiting = None
            self.pending.emit(None, None)

    def complete(self, full_vertex: int) -> Pin:
        """Finish the pin being placed at shape vertex ``full_vertex`` of the full shape."""
        if self.waiting is None:
            raise PinError("pins", "pick a part vertex first, then its match on the full shape")
        part, vertex = self.waiting
        pin = self._to_pin(part, vertex, full_vertex)
        self._apply([*self.pins, pin])
        self.waiting = None
        self.pending.emit(None, None)
        return pin

    def move(self, index: int, part_vertex: int | None = None, full_vertex: int | None = None):
        """Move pin ``index`` (0-based) to other shape vertices on either side."""
        old = self.pins[index]
        cur = self.markers()[index]
        pin = self._to_pin(
            old.part,
            cur.part_vertex if part_vertex is None else part_vertex,
            cur.full_vertex if full_vertex is None else full_vertex,
        )
        items = list(self.pins)
        items[index] = pin
        self._apply(items)

    # ---- picking: place, select, move ----------------------------------------------------

    def select(self, index: int | None) -> None:
        """Select pin ``index`` (0-based) to be moved by the next pick (None deselects)."""
        if index is not None and not 0 <= index < len(self.pins):
            raise PinError("pins", f"no pin {index + 1}: there are {len(self.pins)} pins")
        if index != self.selected_index:
            self.selected_index = index
            self.selected.emit(index)

    def pin_at(self, part: int | None, vertex: int) -> int | None:
        """The pin (0-based) whose marker is nearest to shape ``vertex`` within
        :data:`SELECT_RADIUS`, on part ``part`` or on the full shape (``None``)."""
        shape = self.problem.full if part is None else self.problem.parts[part]
        markers = [m for m in self.markers() if part is None or m.part == part]
        if shape is None or not markers:
            return None
        v = np.asarray(shape.vertices)
        own = np.array([m.full_vertex if part is None else m.part_vertex for m in markers])
        dist = np.linalg.norm(v[own] - v[vertex], axis=1)
        radius = SELECT_RADIUS * float(np.linalg.norm(np.ptp(v, axis=0)))
        best = int(np.argmin(dist))
        return markers[best].number - 1 if dist[best] <= radius else None

    def pick(self, part: int | None, vertex: int) -> str:
        """What a pick in pin mode does, on part ``part`` or the full shape (``None``):

        * a pin is selected: the pick moves it (its own part's side, or the full side);
          a pick on its marker again deselects it;
        * a part vertex waits for its match: a full-shape pick finishes the pin;
        * a pick on a pin's marker selects that pin;
        * otherwise a part pick starts a new pin.

        Returns the text for the status bar; a refused change raises
        :class:`~spfc_core.pins.PinError` and changes nothing.
        """
        names = self.problem.part_names
        sel = self.selected_index
        if sel is not None:
            pin, marker = self.pins[sel], self.markers()[sel]
            own = marker.full_vertex if part is None else marker.part_vertex
            if part is None or part == pin.part:
                if vertex == own or self.pin_at(part, vertex) == sel:
                    self.select(None)
                    return f"pin {sel + 1} deselected"
                side = "full shape" if part is None else names[part]
                if part is None:
                    self.move(sel, full_vertex=vertex)
                else:
                    self.move(sel, part_vertex=vertex)
                return f"pin {sel + 1} moved on {side} to vertex {vertex} (Undo puts it back)"
            self.select(None)  # a pick on another part: a new pin
        if part is None:
            if self.waiting is None and (hit := self.pin_at(None, vertex)) is not None:
                self.select(hit)
                return self._selected_text(hit)
            pin = self.complete(vertex)
            return (
                f"pin {len(self.pins)}: {names[pin.part]} vertex {pin.part_vertex} ↔ full "
                f"vertex {pin.full_vertex}"
            )
        if self.waiting is None and (hit := self.pin_at(part, vertex)) is not None:
            self.select(hit)
            return self._selected_text(hit)
        self.begin(part, vertex)
        return f"{names[part]} vertex {vertex}: now pick its match on the full shape"

    def _selected_text(self, index: int) -> str:
        name = self.problem.part_names[self.pins[index].part]
        return (
            f"pin {index + 1} selected: pick its new vertex on {name} or on the full shape "
            "(its marker again deselects it)"
        )

    def remove(self, index: int) -> None:
        """Delete pin ``index`` (0-based); the later pins are renumbered."""
        items = list(self.pins)
        del items[index]
        self._apply(items)

    def reset(self) -> None:
        """Forget the pins and their undo history (the problem changed: they belonged to it)."""
        self.waiting = None
        self._undo.clear()
        self._redo.clear()
        if len(self.pins):
            self._set([])

    def clear(self) -> None:
        """Delete every pin (undoable)."""
        if len(self.pins):
            self._apply([])

    # ---- undo ------------------------------------------------------------------------------

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    def undo(self) -> None:
        if self._undo:
            self._redo.append(list(self.pins))
            self._set(self._undo.pop())

    def redo(self) -> None:
        if self._redo:
            self._undo.append(list(self.pins))
            self._set(self._redo.pop())

    # ---- what the views and the run read ---------------------------------------------------

    def markers(self) -> list[PinMarker]:
        """Numbered markers in shape vertex indices (what the views draw)."""
        full, parts = self.problem.full, self.problem.parts
        out = []
        for n, p in enumerate(self.pins, start=1):
            pv = int(parts[p.part].from_file_index(np.array([p.part_vertex]))[0])
            fv = int(full.from_file_index(np.array([p.full_vertex]))[0])
            out.append(PinMarker(n, p.part, pv, fv))
        return out

    def for_match(self) -> list[Pin]:
        """The pins to give ``match(pins=...)``."""
        return list(self.pins)

    def as_array(self) -> np.ndarray | None:
        """(n, 3) int64 rows (part, part vertex, full vertex) in file order; None without pins."""
        if not len(self.pins):
            return None
        return np.array([(p.part, p.part_vertex, p.full_vertex) for p in self.pins], np.int64)

    def restore(self, rows: np.ndarray | None, source: str = "pins") -> None:
        """Replace the pins by ``rows`` (as :meth:`as_array` gives them) with no undo history;
        they are checked against the problem first (a bad row raises, changing nothing)."""
        items = [] if rows is None else [Pin(int(a), int(b), int(c)) for a, b, c in rows]
        checked = check_pins(items, self.problem.full, self.problem.parts, source=source)
        self.waiting = None
        self._undo.clear()
        self._redo.clear()
        self._set(checked)

    def save_csv(self, path: str | Path) -> None:
        write_pins_csv(path, self.pins, self.problem.part_names)

    def load_csv(self, path: str | Path) -> None:
        """Replace the pins by a CSV's (undoable); a bad file changes nothing."""
        pins = read_pins_csv(path, self.problem.part_names)
        self._apply(pins, source=str(path))

    # ---- internals -------------------------------------------------------------------------

    def _to_pin(self, part: int, part_vertex: int, full_vertex: int) -> Pin:
        full, parts = self.problem.full, self.problem.parts
        if full is None or not 0 <= part < len(parts):
            raise PinError("pins", "load a problem first")
        if not 0 <= part_vertex < parts[part].n_vertices:
            raise PinError("pins", f"no vertex {part_vertex} on {parts[part].name!r}")
        if not 0 <= full_vertex < full.n_vertices:
            raise PinError("pins", f"no vertex {full_vertex} on {full.name!r}")
        return Pin(
            int(part),
            int(parts[part].to_file_index(np.array([part_vertex]))[0]),
            int(full.to_file_index(np.array([full_vertex]))[0]),
        )

    def _apply(self, items: list[Pin], source: str = "pins") -> None:
        checked = check_pins(items, self.problem.full, self.problem.parts, source=source)
        self._undo.append(list(self.pins))
        del self._undo[:-UNDO_DEPTH]
        self._redo.clear()
        self._set(checked)

    def _set(self, items: list[Pin]) -> None:
        self.select(None)  # the numbers may change
        self.pins.set_items(items)
        self.changed.emit()


__all__ = ["PinMarker", "PinsModel", "SELECT_RADIUS", "UNDO_DEPTH"]
