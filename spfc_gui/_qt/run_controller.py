"""Runs matches for a :class:`~spfc_gui.components.run.RunModel`: the worker thread and the
steps that show a run's end.

:class:`RunController` owns the :class:`~spfc_gui._qt.worker.MatchWorker` and its ``QThread``
(one run at a time) and turns the worker's signals into calls on the Qt-free run model:
snapshots are recorded (:meth:`RunModel.record`), the outcome concludes the run
(:meth:`RunModel.conclude`, whose ``concluded`` event carries the
:class:`~spfc_gui.solver_process.RunOutput`). Showing the end of a run is split into short
steps (:class:`~spfc_gui._qt.steps.StepQueue`) that the window queues with :meth:`step`;
:meth:`RunModel.end` is the last of them.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence

from PySide6.QtCore import QObject, Qt, QThread, Signal

from spfc_core import Shape
from spfc_core.config import MatchConfig
from spfc_core.datasets import GroundTruth

from ..components.run import RunModel
from ..solver_process import SolverProcess
from .steps import StepQueue
from .worker import MatchWorker, RunOutput, start_worker

log = logging.getLogger(__name__)

CLOSE_WAIT_MS = 10_000
"""A close waits this long for the worker thread before it logs a warning (and waits on)."""


class RunController(QObject):
    """One match at a time, for ``run``.

    Parameters
    ----------
    run : RunModel
        The model this controller drives.
    parent : QObject, optional

    Signals
    -------
    thread_finished()
        The worker thread has stopped (after the run concluded); the window queues the rest
        of the run's end.

    Attributes
    ----------
    worker : MatchWorker or None
    thread : QThread or None
        Both set while the worker thread exists.
    steps : StepQueue
    """

    thread_finished = Signal()

    def __init__(self, run: RunModel, parent: QObject | None = None) -> None:
        super().__init__(parent)
        self.run = run
        self.worker: MatchWorker | None = None
        self.thread: QThread | None = None
        self.steps = StepQueue(self)
        self._closed = False
        self._spare: SolverProcess | None = None

    @property
    def busy(self) -> bool:
        """True while a worker thread exists or steps of a run's end wait."""
        return self.thread is not None or self.steps.busy

    def start(
        self,
        full: Shape,
        parts: Sequence[Shape],
        config: MatchConfig,
        gts: Sequence[GroundTruth | None],
        pins: Sequence = (),
        hints: Sequence = (),
        rematch: dict | None = None,
    ) -> None:
        """Start a run in a worker thread (the previous run's end is shown first); ``pins``
        and ``hints`` go to ``match(pins=..., hints=...)``. ``rematch``
        (:func:`spfc_gui.rematch_run.rematch_entry`) re-matches one part: its frames are
        appended to the earlier run's."""
        if self.thread is None and self.steps.busy:
            self.steps.run_all()
        if self.busy or self.run.is_running:
            raise RuntimeError("a run is still on")
        if rematch is None:
            self.run.start(config)
        else:
            name = rematch["result"].parts[rematch["index"]].name
            self.run.start(config, append_as=f"re-match {name}")
        spare, self._spare = self._spare, None
        self.worker = MatchWorker(
            full, parts, config, gts, pins=pins, hints=hints, rematch=rematch, spare=spare
        )
        q = Qt.ConnectionType.QueuedConnection
        self.worker.snapshot.connect(self._on_snapshot, q)
        self.worker.finished.connect(self._on_finished, q)
        self.worker.failed.connect(self._on_failed, q)
        self.worker.cancelled.connect(self._on_cancelled, q)
        self.thread = start_worker(self.worker, self._on_thread_finished)

    def cancel(self) -> bool:
        """Ask a running match to stop (within about 0.2 s); False when none runs."""
        if self.worker is None or not self.run.cancel():
            return False
        self.worker.cancel()
        return True

    def step(self, name: str, step: Callable[[], None]) -> None:
        """Queue one step of showing a run's end; it is skipped once :meth:`close` ran."""
        self.steps.add(name, lambda: None if self._closed else step())

    def close(self, before_wait: Callable[[], None] | None = None) -> None:
        """Drop waiting steps, cancel a run and wait for its thread (never terminate it).

        The worker kills a solver process that has not stopped
        :data:`~spfc_gui._qt.worker.CANCEL_KILL_S` after the cancel, so the wait is bounded
        (normally < 0.5 s). ``before_wait`` runs just before waiting (e.g. to hide the window).
        """
        self._closed = True
        self.steps.clear()
        if self._spare is not None:
            self._spare.close()
            self._spare = None
        if self.thread is None:
            return
        self.worker.cancel()
        if before_wait is not None:
            before_wait()
        while not self.thread.wait(CLOSE_WAIT_MS):
            log.warning(
                "the match worker did not stop %d s after cancel; still waiting",
                CLOSE_WAIT_MS // 1000,
            )

    # ---- worker signals (GUI thread) -----------------------------------------------------

    def _on_snapshot(self, snap) -> None:
        if not self._closed:
            self.run.record(snap)

    def _on_finished(self, output: RunOutput) -> None:
        if not self._closed:
            self.run.conclude("finished", output)

    def _on_failed(self, message: str) -> None:
        if not self._closed:
            self.run.conclude("failed", message)

    def _on_cancelled(self) -> None:
        if not self._closed:
            self.run.conclude("cancelled")

    def _on_thread_finished(self) -> None:
        thread, worker = self.thread, self.worker
        self.thread = self.worker = None
        if thread is not None:
            thread.deleteLater()
        if worker is not None:
            worker.deleteLater()
        if not self._closed:
            if self.run.outcome == "finished":
                self.prepare_spare()
            self.thread_finished.emit()

    def prepare_spare(self) -> None:
        """Spawn a solver child ahead of the next run (after a finished one, "Match again"
        is likely): it imports the solver now, at low priority, and the next run starts
        without that second. At most one; :meth:`close` ends it."""
        if self._closed or (self._spare is not None and self._spare.is_spare):
            return
        if self._spare is not None:  # it died: reap it
            self._spare.close()
        spare = SolverProcess()
        try:
            spare.spawn()
        except OSError as exc:
            log.warning("cannot spawn a spare solver process: %s", exc)
            return
        self._spare = spare
