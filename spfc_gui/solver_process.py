"""The match (and the evaluation) in a child Python process; no Qt, no VTK in this module.

The GUI process keeps its GIL for the GUI thread: :class:`SolverProcess` starts
``python -c "from spfc_gui.solver_process import child_main; child_main()"`` and talks to it
over pipes, and :class:`~spfc_gui._qt.worker.MatchWorker` (a ``QThread``) turns the messages into
signals. This module imports only the standard library, numpy and ``spfc_core``
(``spfc_gui/__init__.py`` imports nothing), so the child never loads PySide6 or VTK; the child
reports the GUI modules it has loaded and a test checks the list is empty.

Protocol (each message is ``8-byte little-endian length + pickle``):

* parent → child, on stdin: one :class:`Job` dict; afterwards any byte, or the end of stdin
  (the parent closed it or died), sets the child's cancel flag.
* child → parent, on its original stdout (the child points fd 1 at stderr, so stray prints
  of C libraries cannot corrupt the channel): ``("started", info)``, then
  ``("snapshot", Snapshot)`` messages, ``("stats", info)``, and exactly one of
  ``("finished", RunOutput)``, ``("failed", message, traceback or None)`` or
  ``("cancelled",)``. The child's stderr is forwarded to the parent's stderr; its last lines
  explain a child that died without a final message (killed, segfault).

Why not ``multiprocessing`` (spawn)? A spawned child re-imports the parent's ``__main__``
(``spfc-gui``'s console script, a benchmark, a user's script that imports Qt at the top) before
it runs anything, and a child whose parent died keeps computing. Here the child imports only
what it needs and cancels itself when its stdin closes.

Thread settings: the child inherits the environment (``OMP_NUM_THREADS`` ...), and
:func:`spfc_core.pipeline.match` caps BLAS at ``MatchConfig.blas_threads`` as in-process,
so results equal an in-process run's.
"""

from __future__ import annotations

import collections
import os
import pickle
import queue
import struct
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, BinaryIO

import numpy as np
from numpy.typing import NDArray

from spfc_core import Cancelled, Shape, SPFCError
from spfc_core import pipeline as _pipeline
from spfc_core.config import MatchConfig
from spfc_core.datasets import GroundTruth
from spfc_core.pipeline import MatchResult
from spfc_core.progress import CancelLike, Snapshot, as_cancel_fn

GUI_MODULES = (
    "PySide6",
    "shiboken6",
    "PyQt5",
    "PyQt6",
    "pyvista",
    "pyvistaqt",
    "vtk",
    "vtkmodules",
)
"""Top-level modules the child must never load (it reports the ones it has)."""

SNAPSHOT_INTERVAL_S = 1 / 25
"""The child forwards at most one ``q-step`` / ``z-step`` snapshot per interval (the latest
one is kept and sent before the next snapshot of another stage); other stages always go."""

THROTTLED_STAGES = ("q-step", "z-step")

STDERR_TAIL_LINES = 40
"""Lines of the child's stderr kept to explain an unexpected exit."""

CHILD_NICE = int(os.environ.get("SPFC_SOLVER_NICE", "10"))
"""Niceness the child adds to its own (POSIX; ``SPFC_SOLVER_NICE=0`` turns it off): when the
CPU is short the GUI process gets it first. On the 2-core test machine, shared with other jobs
(load 5–6), the demo run had 10–20 heartbeat gaps > 100 ms (max 0.4–0.56 s) at nice 0 and 2–12
(max 0.15–0.37 s) at nice 10, for about the same match time; an idle CPU is used all the same."""

OOM_MESSAGE = "out of memory: try a smaller k or decimated meshes"

_HEADER = struct.Struct("<Q")


@dataclass
class PartEvaluation:
    """Evaluation of one part against its ground truth.

    Attributes
    ----------
    iou : float
        Area-weighted IoU of ``{η_i > 0.5}`` with the ground-truth region.
    errors : (n_part,) float64 ndarray
        Geodesic error per part vertex (``nan`` not evaluated, ``inf`` unmatched).
    summary : dict
        The part's row of :func:`spfc_core.evaluate.evaluate_result` (``mean_geodesic_error``,
        ``frac_below_0.05``, ``frac_below_0.075``, ``curve``...).
    gt_mask : (n_full,) bool ndarray
        Ground-truth region on the full shape.
    pred_mask : (n_full,) bool ndarray
        Predicted region ``{η_i > 0.5}``.
    """

    iou: float
    errors: NDArray[np.float64]
    summary: dict
    gt_mask: NDArray[np.bool_]
    pred_mask: NDArray[np.bool_]


@dataclass
class RunOutput:
    """What a finished run hands to the GUI thread.

    Attributes
    ----------
    result : MatchResult
    evaluation : list of PartEvaluation or None
        One entry per part (``None`` without ground truth).
    thresholds : (t,) ndarray or None
        Thresholds of the cumulative curves.
    report : dict or None
        :func:`spfc_core.evaluate.evaluate_result` (what ``report.json`` records); passed on to
        the exporter so that it does not evaluate again.
    """

    result: MatchResult
    evaluation: list[PartEvaluation | None] = field(default_factory=list)
    thresholds: NDArray[np.float64] | None = None
    report: dict | None = None


# ---- the computation (same code in the child and in-process) -------------------------------


def evaluate_result(
    full: Shape,
    parts: Sequence[Shape],
    result: MatchResult,
    gts: Sequence[GroundTruth | None],
    cancel: CancelLike = None,
    evaluator=None,
) -> tuple[list[PartEvaluation | None], dict]:
    """Evaluate every part that has ground truth.

    Per-vertex errors come first (cancellable, they fill the evaluator's distance cache), then
    :func:`spfc_core.evaluate.evaluate_result` reuses the cached rows, so the table and
    ``report.json`` show the same numbers. ``evaluator``: a
    :class:`~spfc_core.evaluate.GeodesicEvaluator` (or a stand-in with its ``errors``) to use.

    Returns
    -------
    evaluation : list of PartEvaluation or None
    report : dict
        :func:`spfc_core.evaluate.evaluate_result`.
    """
    from spfc_core.evaluate import GeodesicEvaluator, gt_region
    from spfc_core.evaluate import evaluate_result as report_evaluation

    evaluator = evaluator if evaluator is not None else GeodesicEvaluator(full)
    cancel_fn = as_cancel_fn(cancel) if cancel is not None else None
    maps = [
        g.vertex_map if g is not None else np.full(p.n_vertices, -1, np.int64)
        for g, p in zip(gts, parts, strict=True)
    ]
    errors = [
        evaluator.errors(r.p2p, m, cancel=cancel_fn) if g is not None else None
        for r, m, g in zip(result.parts, maps, gts, strict=True)
    ]
    report = report_evaluation(full, parts, result, maps, evaluator=evaluator)
    out: list[PartEvaluation | None] = []
    for r, m, g, e, row in zip(result.parts, maps, gts, errors, report["parts"], strict=True):
        if g is None:
            out.append(None)
            continue
        out.append(
            PartEvaluation(
                iou=float(row["iou"]),
                errors=np.asarray(e, dtype=np.float64),
                summary=row,
                gt_mask=gt_region(full, m),
                pred_mask=np.asarray(r.eta) > 0.5,
            )
        )
    return out, report


def run_match(
    full: Shape,
    parts: Sequence[Shape],
    config: MatchConfig,
    gts: Sequence[GroundTruth | None],
    callback: Callable[[Snapshot], Any] | None,
    cancel: threading.Event,
    pins: Sequence[Any] | None = None,
    hints: Sequence[Any] | None = None,
) -> RunOutput:
    """:func:`spfc_core.pipeline.match`, then the evaluation when a part has ground truth.

    ``pins``: (part, part_vertex, full_vertex) triples in file vertex order
    (:mod:`spfc_core.pins`). Raises :class:`~spfc_core.errors.Cancelled` when ``cancel`` is
    set, even after the match. ``hints``: (part or None, full_vertex, kind) rows
    (:mod:`spfc_core.hints`).
    """
    result = _pipeline.match(
        full,
        list(parts),
        config,
        callback=callback,
        cancel=cancel,
        pins=pins or None,
        hints=hints or None,
        keep_warm_start=True,  # a later "Match again" of one part reuses the spectra
    )
    return evaluated_output(full, parts, result, gts, callback, cancel)


def evaluated_output(
    full: Shape,
    parts: Sequence[Shape],
    result: MatchResult,
    gts: Sequence[GroundTruth | None],
    callback: Callable[[Snapshot], Any] | None,
    cancel: threading.Event,
    evaluator=None,
    message: str = "evaluating against the ground truth (geodesic errors, IoU)…",
) -> RunOutput:
    """The :class:`RunOutput` of a finished match or re-match: ``result`` with its
    evaluation (:func:`evaluate_result`, after an ``"evaluate"`` snapshot with ``message``)
    when a part has ground truth. Raises :class:`~spfc_core.errors.Cancelled` when
    ``cancel`` is set, even after the evaluation."""
    output = RunOutput(result=result)
    if any(g is not None for g in gts):
        from spfc_core.evaluate import THRESHOLDS

        if callback is not None:
            callback(Snapshot(stage="evaluate", message=message))
        output.evaluation, output.report = evaluate_result(
            full, parts, result, gts, cancel, evaluator=evaluator
        )
        output.thresholds = np.asarray(THRESHOLDS, dtype=np.float64)
    else:
        output.evaluation = [None] * len(parts)
    if cancel.is_set():
        raise Cancelled("cancelled by the user")
    return output


def failure_message(exc: BaseException) -> tuple[str, str | None]:
    """The user's message for a failed run, and a traceback for unexpected errors."""
    if isinstance(exc, SPFCError):
        return str(exc), None
    if isinstance(exc, MemoryError):
        return OOM_MESSAGE, None
    return f"{type(exc).__name__}: {exc}", traceback.format_exc()


# ---- job ------------------------------------------------------------------------------------


def shape_to_dict(shape: Shape) -> dict[str, Any]:
    """The arrays and names that rebuild ``shape`` exactly (:func:`shape_from_dict`)."""
    return {
        "vertices": np.asarray(shape.vertices),
        "faces": np.asarray(shape.faces),
        "name": shape.name,
        "source": shape.source,
        "vertex_ids": None if shape.vertex_ids is None else np.asarray(shape.vertex_ids),
        "n_source_vertices": shape.n_source_vertices,
        "point_normals": None if shape.point_normals is None else np.asarray(shape.point_normals),
        "file_to_vertex": None
        if shape.file_to_vertex is None
        else np.asarray(shape.file_to_vertex),
    }


def shape_from_dict(d: dict[str, Any]) -> Shape:
    """A :class:`~spfc_core.Shape` with the same vertices, faces, vertex ids and names.

    Point normals (point clouds) and the file-vertex table (merged duplicates) travel too:
    without them the child would re-estimate normals and export maps in the wrong order.
    """
    return Shape(
        d["vertices"],
        d["faces"],
        name=d["name"],
        source=d["source"],
        vertex_ids=d["vertex_ids"],
        n_source_vertices=d["n_source_vertices"],
        point_normals=d.get("point_normals"),
        file_to_vertex=d.get("file_to_vertex"),
    )


def make_job(
    full: Shape,
    parts: Sequence[Shape],
    config: MatchConfig,
    gts: Sequence[GroundTruth | None],
    child_setup: Callable[[], Any] | None = None,
    pins: Sequence[Any] = (),
    hints: Sequence[Any] = (),
    rematch: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """What the child needs: shapes as plain arrays, the config, the ground truths, the pins
    (plain (part, part_vertex, full_vertex) triples, file vertex order).

    ``child_setup`` (a picklable callable, e.g. ``functools.partial(exec, code)``; for tests
    and diagnostics) is called in the child before the match. ``rematch``
    (:func:`spfc_gui.rematch_run.rematch_entry`) re-matches one part instead.
    """
    return {
        "full": shape_to_dict(full),
        "parts": [shape_to_dict(p) for p in parts],
        "config": config,
        "gts": list(gts),
        "child_setup": child_setup,
        "snapshot_interval_s": SNAPSHOT_INTERVAL_S,
        "pins": [(int(a), int(b), int(c)) for a, b, c in pins],
        "hints": [
            (h.part, int(h.full_vertex), h.kind) if hasattr(h, "kind") else tuple(h) for h in hints
        ],
        "rematch": rematch,
    }


# ---- framing --------------------------------------------------------------------------------


def _read_exact(stream: BinaryIO, n: int) -> bytes | None:
    chunks, left = [], n
    while left:
        chunk = stream.read(left)
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def read_message(stream: BinaryIO) -> Any:
    """The next message, or raise ``EOFError`` at the end of the stream."""
    head = _read_exact(stream, _HEADER.size)
    if head is None:
        raise EOFError
    data = _read_exact(stream, _HEADER.unpack(head)[0])
    if data is None:
        raise EOFError
    return pickle.loads(data)


# ---- child ----------------------------------------------------------------------------------


class SnapshotThrottle:
    """Forward snapshots, at most one ``q-step`` / ``z-step`` per ``interval`` seconds.

    A throttled snapshot is kept (the latest of its stage) and sent before any snapshot of
    another stage, so the last z-step of every outer iteration, the ``solver`` (outer
    iteration), ``zoomout``, ``done`` and ``evaluate`` snapshots always reach the GUI, in order.
    """

    def __init__(self, send: Callable[[Snapshot], None], interval: float) -> None:
        self._send = send
        self._interval = float(interval)
        self._last = -np.inf
        self._pending: Snapshot | None = None
        self.n_in = self.n_out = 0

    def __call__(self, snap: Snapshot) -> None:
        self.n_in += 1
        if snap.stage in THROTTLED_STAGES:
            if self._pending is not None and self._pending.stage != snap.stage:
                self.flush()
            now = time.monotonic()
            if now - self._last >= self._interval:
                self._pending = None
                self._forward(snap, now)
            else:
                self._pending = snap
            return
        self.flush()
        self._forward(snap, time.monotonic())

    def flush(self) -> None:
        """Send the kept snapshot, if any."""
        if self._pending is not None:
            snap, self._pending = self._pending, None
            self._forward(snap, time.monotonic())

    def _forward(self, snap: Snapshot, now: float) -> None:
        if snap.stage in THROTTLED_STAGES:
            self._last = now
        self.n_out += 1
        self._send(snap)


class _Channel:
    """Child side of the message pipe: messages are pickled by the caller and written by a
    thread, so a slow reader never blocks the solver."""

    def __init__(self, fd: int, cancel: threading.Event) -> None:
        self._stream = os.fdopen(fd, "wb")
        self._queue: queue.Queue[bytes | None] = queue.Queue()
        self._cancel = cancel
        self._thread = threading.Thread(target=self._write_loop, name="spfc-writer", daemon=True)
        self._thread.start()

    def send(self, obj: Any) -> None:
        self._queue.put(pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))

    def _write_loop(self) -> None:
        while (data := self._queue.get()) is not None:
            try:
                self._stream.write(_HEADER.pack(len(data)))
                self._stream.write(data)
                self._stream.flush()
            except (OSError, ValueError):  # the parent is gone: stop computing
                self._cancel.set()
                break

    def close(self, timeout: float = 30.0) -> None:
        self._queue.put(None)
        self._thread.join(timeout)
        try:
            self._stream.close()
        except OSError:
            pass


def _watch_stdin(stream: BinaryIO, cancel: threading.Event) -> None:
    """Any byte on stdin, or its end (parent closed it or died), cancels the run."""
    try:
        stream.read(1)
    except (OSError, ValueError):
        pass
    cancel.set()


def _gui_modules_loaded() -> list[str]:
    return sorted(m for m in sys.modules if m.split(".")[0] in GUI_MODULES)


def child_main() -> None:
    """Entry point of the child process (see the module docstring for the protocol)."""
    import faulthandler
    import signal

    t0 = time.perf_counter()
    # Ctrl-C in the terminal reaches the whole process group: the parent decides
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if CHILD_NICE and hasattr(os, "nice"):
        os.nice(CHILD_NICE)
    msg_fd = os.dup(1)
    os.dup2(2, 1)  # stray prints (C libraries) go to stderr, not into the message pipe
    faulthandler.enable()  # a segfault prints the Python stack on the forwarded stderr
    stdin = sys.stdin.buffer
    cancel = threading.Event()
    channel = _Channel(msg_fd, cancel)
    try:
        # import what the run needs before reporting "started" (the start-up cost), and
        # before the job: a spare child spawned ahead of its run is ready when the job comes
        import spfc_core.evaluate  # noqa: F401
        import spfc_core.export  # noqa: F401
        import spfc_core.refine  # noqa: F401
        import spfc_core.rematch  # noqa: F401
        import spfc_core.solver  # noqa: F401

        channel.send(
            (
                "started",
                {"pid": os.getpid(), "gui_modules": _gui_modules_loaded(), "cpu_s": _cpu_s()},
            )
        )
        try:
            job = read_message(stdin)
        except EOFError:  # a spare never given a job: the parent closed it
            channel.close()
            _exit_now()
        threading.Thread(target=_watch_stdin, args=(stdin, cancel), daemon=True).start()
        if job.get("child_setup") is not None:
            job["child_setup"]()
        full = shape_from_dict(job["full"])
        parts = [shape_from_dict(p) for p in job["parts"]]
        throttle = SnapshotThrottle(
            lambda s: channel.send(("snapshot", s)), job["snapshot_interval_s"]
        )
        try:
            args = (full, parts, job["config"], job["gts"], throttle, cancel, job.get("pins"))
            if job.get("rematch") is not None:
                from .rematch_run import run_rematch

                output = run_rematch(*args, job.get("hints"), job["rematch"])
            else:
                output = run_match(*args, job.get("hints"))
        finally:
            throttle.flush()
            channel.send(("stats", _stats(t0, throttle)))
        final: tuple = ("finished", output)
    except Cancelled:
        final = ("cancelled",)
    except BaseException as exc:  # noqa: BLE001 (every failure must reach the GUI)
        final = ("failed", *failure_message(exc))
    try:
        channel.send(final)
    except Exception as exc:  # noqa: BLE001 (e.g. an unpicklable result)
        channel.send(("failed", *failure_message(exc)))
    channel.close()
    _exit_now()


def _exit_now() -> None:
    """End the child without interpreter finalization.

    The stdin watcher (a daemon thread) is blocked in a read of ``sys.stdin``; finalization
    closing that buffered stream while the thread holds its lock aborts the process ("Fatal
    Python error: _enter_buffered_busy: could not acquire lock for <stdin> at interpreter
    shutdown", seen once in two demo runs), after the result was sent, with a core-dump
    message on the GUI's stderr. Everything the parent needs has been sent by then.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    os._exit(0)


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process so far."""
    t = os.times()
    return t.user + t.system


def _stats(t0: float, throttle: SnapshotThrottle) -> dict[str, Any]:
    info: dict[str, Any] = {
        "wall_s": time.perf_counter() - t0,
        "cpu_s": _cpu_s(),
        "snapshots_in": throttle.n_in,
        "snapshots_out": throttle.n_out,
        "gui_modules": _gui_modules_loaded(),
    }
    try:
        import resource

        info["max_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    except (ImportError, OSError):
        pass
    return info


# ---- parent ---------------------------------------------------------------------------------


_BOOT = (
    # before the imports: a Ctrl-C meant for the GUI must not break the child's start-up
    "import signal; signal.signal(signal.SIGINT, signal.SIG_IGN); "
    "import sys; sys.path[:0] = {path!r}; "
    "from spfc_gui.solver_process import child_main; child_main()"
)


class SolverProcess:
    """Parent side: start the child, read its messages, cancel, kill, reap (no Qt).

    Parameters
    ----------
    job : dict
        From :func:`make_job`.

    Messages are read by a thread and queued: :meth:`get` returns them (``("eof",)`` once the
    child's pipe closed).
    """

    def __init__(self, job: dict[str, Any] | None = None) -> None:
        self._job = job
        self._proc: subprocess.Popen | None = None
        self._messages: queue.Queue = queue.Queue()
        self._stderr_tail: collections.deque[str] = collections.deque(maxlen=STDERR_TAIL_LINES)
        self._lock = threading.Lock()
        self._threads: list[threading.Thread] = []
        self._closed = False
        self._job_sent = False
        self.t_start = 0.0

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid

    @property
    def returncode(self) -> int | None:
        return None if self._proc is None else self._proc.poll()

    @property
    def is_spare(self) -> bool:
        """Spawned, still waiting for its job, and alive (:meth:`spawn`)."""
        return self._proc is not None and not self._job_sent and self._proc.poll() is None

    def start(self, job: dict[str, Any] | None = None) -> None:
        """Start the child (unless :meth:`spawn` did) and send it the job, ``job`` or the one
        given at construction (raises ``OSError`` if it cannot start)."""
        job = job if job is not None else self._job
        self._job = None
        data = pickle.dumps(job, protocol=pickle.HIGHEST_PROTOCOL)  # fails before the start
        if self._proc is None:
            self.spawn()
        self._job_sent = True
        try:
            self._proc.stdin.write(_HEADER.pack(len(data)))
            self._proc.stdin.write(data)
            self._proc.stdin.flush()
        except OSError:  # died at once: the reader reports the end, stderr says why
            pass

    def spawn(self) -> None:
        """Start the child without a job: it imports the solver and waits (a spare, ready for
        the next run; :meth:`start` sends the job, :meth:`close` ends an unused one)."""
        path = [p for p in sys.path if p]
        self.t_start = time.perf_counter()
        self._proc = subprocess.Popen(
            [sys.executable, "-c", _BOOT.format(path=path)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            close_fds=True,
            # a process group of its own: Ctrl-C in the terminal goes to the GUI's group only,
            # and the GUI cancels (or kills) the child itself
            **({"process_group": 0} if os.name == "posix" else {}),
        )
        for target, name in ((self._read_messages, "reader"), (self._read_stderr, "stderr")):
            t = threading.Thread(target=target, name=f"spfc-solver-{name}", daemon=True)
            t.start()
            self._threads.append(t)

    def _read_messages(self) -> None:
        stream = self._proc.stdout
        try:
            while True:
                self._messages.put(read_message(stream))
        except EOFError:
            pass
        except Exception as exc:  # noqa: BLE001 (a corrupt message ends the run)
            self._messages.put(("failed", f"bad message from the solver process: {exc}", None))
        finally:
            self._messages.put(("eof",))

    def _read_stderr(self) -> None:
        for raw in iter(self._proc.stderr.readline, b""):
            line = raw.decode("utf-8", "replace")
            self._stderr_tail.append(line.rstrip("\n"))
            try:
                sys.stderr.write(line)
            except (OSError, ValueError, AttributeError):
                pass

    def get(self, timeout: float) -> tuple | None:
        """The next message, or ``None`` after ``timeout`` seconds (releases the GIL)."""
        try:
            return self._messages.get(timeout=timeout)
        except queue.Empty:
            return None

    def cancel(self) -> None:
        """Ask the child to stop (thread-safe; it raises ``Cancelled`` within about 0.2 s)."""
        with self._lock:
            if self._proc is None or self._proc.stdin is None or self._proc.stdin.closed:
                return
            try:
                self._proc.stdin.write(b"c")
                self._proc.stdin.flush()
            except (OSError, ValueError):
                pass

    def kill(self) -> None:
        """Kill the child now."""
        if self._proc is not None and self._proc.poll() is None:
            self._proc.kill()

    def describe_exit(self) -> str:
        """How the child ended, for the user (it ended without a final message)."""
        code = self.returncode
        fatal = next((ln for ln in self._stderr_tail if ln.startswith("Fatal Python error")), "")
        return self._describe_code(code) + (f" ({fatal})" if fatal else "")

    @staticmethod
    def _describe_code(code: int | None) -> str:
        if code is None:
            return "the solver process stopped answering"
        if code < 0:
            import signal

            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            hint = " (out of memory?)" if name == "SIGKILL" else ""
            return f"the solver process was killed by {name}{hint}"
        return f"the solver process exited with code {code}"

    @property
    def stderr_tail(self) -> str:
        """The last lines the child wrote to stderr."""
        return "\n".join(self._stderr_tail)

    def close(self, timeout: float = 2.0) -> None:
        """Close stdin (the child cancels itself), wait ``timeout`` s, kill, and reap it."""
        if self._proc is None or self._closed:
            return
        self._closed = True
        with self._lock:
            try:
                self._proc.stdin.close()
            except OSError:
                pass
        try:
            self._proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        for t in self._threads:
            t.join(1.0)
        # close the pipes whose reader is done (closing one a thread still reads would block)
        for t, stream in zip(self._threads, (self._proc.stdout, self._proc.stderr), strict=True):
            if not t.is_alive():
                stream.close()
