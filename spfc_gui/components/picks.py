"""Picked vertices and what they match (no Qt).

A right-click on a view picks a vertex; :class:`PickModel` works out the correspondence from
the problem's result and keeps the last pick. Pins (numbered part ↔ full vertex pairs that
steer a later run) are meant to live here too, as an
:class:`~spfc_gui.components.events.EventedList` of pairs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from .events import Event
from .problem import ProblemModel


@dataclass(frozen=True)
class Pick:
    """One picked vertex and its correspondence.

    Attributes
    ----------
    on : str
        ``"part"`` or ``"full"``: the view that was clicked.
    part : int or None
        Index of the part (clicked, or whose match is nearest to the clicked full vertex).
    part_vertex : int or None
    full_vertex : int or None
        ``None`` where there is no match (or no result yet).
    segment : int or None
        Full-shape picks with a result: the segment label there (0 = null segment).
    text : str
        Status-bar message.
    """

    on: str
    part: int | None
    part_vertex: int | None
    full_vertex: int | None
    segment: int | None
    text: str

    def as_dict(self) -> dict:
        """Plain data (sessions, tests)."""
        return asdict(self)


def nearest_match(
    vertices: np.ndarray, p2p: Sequence[np.ndarray], vertex: int
) -> tuple[int | None, int | None]:
    """Part and part vertex whose match is closest (in 3D) to full ``vertex``.

    Parameters
    ----------
    vertices : (n, 3) ndarray
        Full-shape vertices.
    p2p : list of (n_i,) int ndarray
        Point maps part → full (``-1`` = no match).
    vertex : int
        Full-shape vertex.

    Returns
    -------
    part, part_vertex : int or None
        ``(None, None)`` when no part vertex is matched at all.
    """
    best = (np.inf, None, None)
    target = vertices[vertex]
    for i, m in enumerate(p2p):
        valid = np.flatnonzero(np.asarray(m) >= 0)
        if not len(valid):
            continue
        d = np.linalg.norm(vertices[np.asarray(m)[valid]] - target, axis=1)
        j = int(np.argmin(d))
        if d[j] < best[0]:
            best = (d[j], i, int(valid[j]))
    return best[1], best[2]


class PickModel:
    """The last picked vertex of a problem.

    Events
    ------
    picked(pick)
        A :class:`Pick`, or ``None`` when cleared.
    """

    def __init__(self, problem: ProblemModel) -> None:
        self.problem = problem
        self.picked = Event("picks.picked")
        self.last: Pick | None = None

    def clear(self) -> None:
        """Forget the pick (the problem changed)."""
        if self.last is not None:
            self.last = None
            self.picked.emit(None)

    def pick_part_vertex(self, part: int, vertex: int) -> Pick:
        """Pick ``vertex`` of part ``part``: its match on the full shape, if there is a result."""
        problem = self.problem
        name = problem.parts[part].name
        result = problem.result
        target = None
        if result is None:
            text = f"{name} vertex {vertex} (run Match to see its correspondence)"
        else:
            t = int(result.parts[part].p2p[vertex])
            target = t if t >= 0 else None
            text = f"{name} vertex {vertex}" + (f" → full vertex {t}" if t >= 0 else ": no match")
        return self._set(Pick("part", part, vertex, target, None, text))

    def pick_full_vertex(self, vertex: int) -> Pick:
        """Pick full ``vertex``: its segment and the part vertex matched nearest to it."""
        problem = self.problem
        result, full = problem.result, problem.full
        if result is None or full is None:
            return self._set(Pick("full", None, None, vertex, None, f"full vertex {vertex}"))
        segment = int(result.labels[vertex])
        part, part_vertex = nearest_match(full.vertices, result.p2p, vertex)
        names = problem.part_names
        seg_name = "null segment" if segment == 0 else f"segment of {names[segment - 1]}"
        match = (
            f"matched by {names[part]} vertex {part_vertex}"
            if part is not None
            else "no part vertex matches"
        )
        text = f"full vertex {vertex}: {seg_name}; {match}"
        return self._set(Pick("full", part, part_vertex, vertex, segment, text))

    def _set(self, pick: Pick) -> Pick:
        self.last = pick
        self.picked.emit(pick)
        return pick
