"""A queue of short GUI-thread steps, run one per event-loop turn.

Work that would block the GUI thread for more than a frame (showing a finished run: the
result's views, tables, the last frame of four 3D views) is split into steps of a few tens of
milliseconds; between two steps Qt handles input, timers and repaints.
"""

from __future__ import annotations

import logging
import time
from collections import deque
from collections.abc import Callable

from PySide6.QtCore import QObject, QTimer

log = logging.getLogger(__name__)


class StepQueue(QObject):
    """Runs queued callables in order, one per event-loop turn (a zero-delay timer).

    Parameters
    ----------
    parent : QObject, optional
        The queue stops with its parent (the timer is its child).

    Attributes
    ----------
    timings : list of (str, float)
        Name and duration in seconds of the last :data:`KEEP_TIMINGS` steps (diagnostics).
    """

    KEEP_TIMINGS = 64

    def __init__(self, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._steps: deque[tuple[str, Callable[[], None]]] = deque()
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(0)
        self._timer.timeout.connect(self._run_one)
        self.timings: list[tuple[str, float]] = []

    def __len__(self) -> int:
        return len(self._steps)

    @property
    def busy(self) -> bool:
        """True while steps are waiting."""
        return bool(self._steps)

    def add(self, name: str, step: Callable[[], None]) -> None:
        """Queue ``step()`` after the steps already queued."""
        self._steps.append((name, step))
        if not self._timer.isActive():
            self._timer.start()

    def clear(self) -> None:
        """Drop every waiting step (e.g. when the window closes)."""
        self._steps.clear()
        self._timer.stop()

    def run_all(self) -> None:
        """Run every waiting step now, in order (steps queued meanwhile included)."""
        self._timer.stop()
        while self._steps:
            self._run_step()

    def _run_one(self) -> None:
        if self._steps:
            self._run_step()
        if self._steps:
            self._timer.start()

    def _run_step(self) -> None:
        name, step = self._steps.popleft()
        t0 = time.perf_counter()
        try:
            step()
        except Exception:  # a failed step must not leave the rest of the sequence hanging
            log.exception("GUI step %r failed", name)
        self.timings.append((name, time.perf_counter() - t0))
        del self.timings[: -self.KEEP_TIMINGS]
