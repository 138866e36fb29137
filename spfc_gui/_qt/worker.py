"""The match worker: a ``QThread`` that runs the match in a child process and emits signals.

By default :class:`MatchWorker` runs :func:`spfc_core.pipeline.match` and the ground-truth
evaluation in a separate Python process (:class:`~spfc_gui.solver_process.SolverProcess`),
so that numpy / scipy / numba code holding the GIL cannot block the GUI thread. The worker's
thread only waits on the child's message queue (``get(timeout=0.1)``, which releases the GIL)
and re-emits each :class:`~spfc_core.progress.Snapshot` and the final :class:`RunOutput`.

Cancellation: :meth:`MatchWorker.cancel` tells the child (it stops at the solver's next
cooperative check, within about 0.2 s); a child that has not ended :data:`CANCEL_KILL_S`
seconds after the cancel is killed. A child that dies without a final message (killed,
segfault) ends the run with ``failed``. The child is always reaped before ``done``.

``in_process=True`` runs the same code in the worker thread instead (the old behaviour; for
debugging and tests only, it blocks the GUI thread through the GIL).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from PySide6.QtCore import QObject, Qt, QThread, Signal, Slot

from spfc_core import Cancelled, Shape
from spfc_core.config import MatchConfig
from spfc_core.datasets import GroundTruth

from ..solver_process import (
    PartEvaluation,
    RunOutput,
    SolverProcess,
    evaluate_result,
    failure_message,
    make_job,
    run_match,
)

__all__ = [
    "CANCEL_KILL_S",
    "MatchWorker",
    "PartEvaluation",
    "RunOutput",
    "STARTING_MESSAGE",
    "evaluate_result",
    "start_worker",
]

log = logging.getLogger(__name__)

CANCEL_KILL_S = 0.8
"""Seconds after :meth:`MatchWorker.cancel` before a child that has not ended is killed. The
child polls the cancel flag at least every 0.2 s of its compute, but it runs at a lower
priority (:data:`~spfc_gui.solver_process.CHILD_NICE`): beside other busy processes its 0.2 s
can take seconds of wall time (measured 2.3 s at load 5 on 2 cores), and the issue asks for
about 1 s. Killing is safe: the child writes no files and the GUI discards its partial run."""

POLL_S = 0.1
"""The worker thread's wait on the child's messages."""

STARTING_MESSAGE = "starting solver process…"
"""What the GUI shows until the child's first snapshot (its start-up takes about 1 s)."""


class MatchWorker(QObject):
    """Runs one match; move it to a ``QThread`` and connect ``thread.started`` to :meth:`run`.

    Parameters
    ----------
    full : Shape
    parts : list of Shape
        The model's shapes (read only: the child rebuilds them from their arrays).
    config : MatchConfig
    gts : list of GroundTruth or None
        One entry per part; evaluation runs for parts with ground truth.
    in_process : bool
        Run in the worker thread instead of a child process (debugging, tests).
    child_setup : callable, optional
        Picklable, called in the child before the match (tests, diagnostics).
    rematch : dict, optional
        Re-match one part instead (:func:`spfc_gui.rematch_run.rematch_entry`).
    spare : SolverProcess, optional
        A child spawned ahead (:meth:`SolverProcess.spawn`, its start-up already done) to
        run the job in; a new child when it is gone.

    Signals
    -------
    snapshot(object)
        A :class:`~spfc_core.progress.Snapshot` (arrays are copies). The first one comes
        once the child has started (:data:`STARTING_MESSAGE` until then).
    finished(object)
        A :class:`RunOutput`.
    failed(str)
        A message for the user (no traceback; see :attr:`traceback`).
    cancelled()
    done()
        Emitted last, whatever the outcome, after the child process was reaped.

    Attributes
    ----------
    traceback : str or None
        Traceback of an unexpected error (or the child's last stderr lines if it died).
    child_info : dict
        What the child reported: ``pid``, ``startup_s`` (process start → solver modules
        imported, as seen by the parent), ``gui_modules`` (Qt / VTK modules it had loaded:
        none), ``wall_s``, ``snapshots_in`` / ``snapshots_out`` (before / after throttling),
        ``max_rss_mib``.
    """

    snapshot = Signal(object)
    finished = Signal(object)
    failed = Signal(str)
    cancelled = Signal()
    done = Signal()

    def __init__(
        self,
        full: Shape,
        parts: Sequence[Shape],
        config: MatchConfig,
        gts: Sequence[GroundTruth | None],
        in_process: bool = False,
        child_setup: Callable[[], Any] | None = None,
        pins: Sequence[Any] = (),
        hints: Sequence[Any] = (),
        rematch: dict[str, Any] | None = None,
        spare: SolverProcess | None = None,
    ) -> None:
        super().__init__()
        self._pins = list(pins)
        self._hints = list(hints)
        self._rematch = rematch
        self._spare = spare
        self._full, self._parts, self._config = full, list(parts), config
        self._gts = list(gts)
        self._in_process = bool(in_process)
        self._child_setup = child_setup
        self._cancel = threading.Event()
        self._proc: SolverProcess | None = None
        self._proc_lock = threading.Lock()
        self.traceback: str | None = None
        self.child_info: dict = {}

    def cancel(self) -> None:
        """Ask the run to stop (thread-safe; the solver raises ``Cancelled`` soon after)."""
        self._cancel.set()
        with self._proc_lock:
            proc = self._proc
        if proc is not None:
            proc.cancel()  # at once, not at the worker thread's next poll

    @property
    def config(self) -> MatchConfig:
        """The config of this run."""
        return self._config

    @property
    def in_process(self) -> bool:
        return self._in_process

    @property
    def is_cancelled(self) -> bool:
        return self._cancel.is_set()

    @Slot()
    def run(self) -> None:
        """Match, evaluate, emit; runs in the worker thread."""
        try:
            if self._in_process:
                self._run_in_process()
            else:
                self._run_child()
        except Exception as exc:  # noqa: BLE001 (a bug here must still end the run visibly)
            message, self.traceback = failure_message(exc)
            self._fail(message)
        finally:
            self.done.emit()

    # ---- in-process --------------------------------------------------------------------

    def _run_in_process(self) -> None:
        try:
            args = (self._full, self._parts, self._config, self._gts, self.snapshot.emit,
                    self._cancel, self._pins)  # fmt: skip
            if self._rematch is not None:
                from ..rematch_run import run_rematch

                output = run_rematch(*args, self._hints, self._rematch)
            else:
                output = run_match(*args, self._hints)
        except Cancelled:
            self.cancelled.emit()
        except Exception as exc:  # noqa: BLE001 (any solver bug must reach the user as a dialog)
            message, self.traceback = failure_message(exc)
            self._fail(message)
        else:
            self.finished.emit(output)

    # ---- child process -----------------------------------------------------------------

    def _run_child(self) -> None:
        job = make_job(
            self._full,
            self._parts,
            self._config,
            self._gts,
            self._child_setup,
            self._pins,
            hints=self._hints,
            rematch=self._rematch,
        )
        proc, self._spare = self._spare, None
        if proc is not None and not proc.is_spare:  # the spare died meanwhile
            proc.close()
            proc = None
        proc = proc if proc is not None else SolverProcess()
        try:
            try:
                proc.start(job)
            except OSError as exc:
                self._fail(f"cannot start the solver process: {exc}")
                return
            with self._proc_lock:
                self._proc = proc
            if self._cancel.is_set():  # cancelled before the child existed
                proc.cancel()
            self._pump(proc)
        finally:
            with self._proc_lock:
                self._proc = None
            proc.close()

    def _pump(self, proc: SolverProcess) -> None:
        """Re-emit the child's messages until its final one (or its end)."""
        kill_at: float | None = None
        while True:
            if kill_at is None and self._cancel.is_set():
                kill_at = time.monotonic() + CANCEL_KILL_S
            msg = proc.get(POLL_S)
            if msg is None:
                if kill_at is not None and time.monotonic() > kill_at:
                    proc.kill()
                    self.cancelled.emit()
                    return
                continue
            kind = msg[0]
            if kind == "snapshot":
                if not self._cancel.is_set():
                    self.snapshot.emit(msg[1])
            elif kind == "started":
                self.child_info.update(msg[1], startup_s=time.perf_counter() - proc.t_start)
            elif kind == "stats":
                self.child_info.update(msg[1])
            elif kind == "finished":
                if self._cancel.is_set():
                    self.cancelled.emit()
                else:
                    self.finished.emit(msg[1])
                return
            elif kind == "cancelled":
                self.cancelled.emit()
                return
            elif kind == "failed":
                self.traceback = msg[2]
                self._fail(msg[1])
                return
            elif kind == "eof":
                self._child_ended(proc)
                return

    def _child_ended(self, proc: SolverProcess) -> None:
        """The child closed its pipe without a final message."""
        proc.close(timeout=CANCEL_KILL_S)  # reap it to learn how it ended
        if self._cancel.is_set():
            self.cancelled.emit()
            return
        self.traceback = proc.stderr_tail or None
        self._fail(f"{proc.describe_exit()}; the run is lost")

    def _fail(self, message: str) -> None:
        if self.traceback:
            log.error("match failed: %s\n%s", message, self.traceback)
        self.failed.emit(message)


def start_worker(worker: MatchWorker, on_finished=None, parent: QObject | None = None) -> QThread:
    """Move ``worker`` to a new thread, start it, and quit the thread when the worker is done.

    ``on_finished`` is connected to ``thread.finished`` before the start (a run that fails at
    once must still be seen to end).
    """
    thread = QThread(parent)
    if on_finished is not None:
        thread.finished.connect(on_finished)
    worker.moveToThread(thread)
    thread.started.connect(worker.run)
    # direct: QThread.quit is thread-safe, and a queued call would wait for the GUI thread,
    # which may be blocked in thread.wait() (closing during a run)
    worker.done.connect(thread.quit, Qt.ConnectionType.DirectConnection)
    thread.start()
    return thread
