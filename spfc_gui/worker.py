"""The match worker: :func:`spfc_core.pipeline.match` (and the evaluation) in a ``QThread``.

The worker never touches Qt widgets or VTK. It forwards each solver
:class:`~spfc_core.progress.Snapshot` (whose arrays are already copies) through a queued
signal, and at the end emits a :class:`RunOutput` with the result and, when ground truth is
given, the evaluation (geodesic errors, IoU, cumulative curves). Cancellation is cooperative:
:meth:`MatchWorker.cancel` sets the :class:`threading.Event` passed to the solver as
``cancel``.
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from PySide6.QtCore import QObject, Qt, QThread, Signal, Slot

from spfc_core import Cancelled, Shape, SPFCError
from spfc_core import pipeline as _pipeline
from spfc_core.config import MatchConfig
from spfc_core.datasets import GroundTruth
from spfc_core.pipeline import MatchResult
from spfc_core.progress import Snapshot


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
        The part's row of :func:`spfc_core.export.evaluate_result` (``mean_geodesic_error``,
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
        :func:`spfc_core.export.evaluate_result` (what ``report.json`` records); passed on to
        the exporter so that it does not evaluate again.
    """

    result: MatchResult
    evaluation: list[PartEvaluation | None] = field(default_factory=list)
    thresholds: NDArray[np.float64] | None = None
    report: dict | None = None


def evaluate_result(
    full: Shape,
    parts: Sequence[Shape],
    result: MatchResult,
    gts: Sequence[GroundTruth | None],
    cancel: threading.Event | None = None,
) -> tuple[list[PartEvaluation | None], dict]:
    """Evaluate every part that has ground truth.

    Per-vertex errors come first (cancellable, they fill the evaluator's distance cache), then
    :func:`spfc_core.export.evaluate_result` reuses the cached rows, so the table and
    ``report.json`` show the same numbers.

    Returns
    -------
    evaluation : list of PartEvaluation or None
    report : dict
        :func:`spfc_core.export.evaluate_result`.
    """
    from spfc_core.evaluate import GeodesicEvaluator, gt_region
    from spfc_core.export import evaluate_result as report_evaluation

    evaluator = GeodesicEvaluator(full)
    cancel_fn = cancel.is_set if cancel is not None else None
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


class MatchWorker(QObject):
    """Runs one match; move it to a ``QThread`` and connect ``thread.started`` to :meth:`run`.

    Parameters
    ----------
    full : Shape
    parts : list of Shape
        The model's shapes (read only: the solver normalises copies).
    config : MatchConfig
    gts : list of GroundTruth or None
        One entry per part; evaluation runs for parts with ground truth.

    Signals
    -------
    snapshot(object)
        A :class:`~spfc_core.progress.Snapshot` (arrays are copies).
    finished(object)
        A :class:`RunOutput`.
    failed(str)
        A message for the user (no traceback).
    cancelled()
    done()
        Emitted last, whatever the outcome.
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
    ) -> None:
        super().__init__()
        self._full, self._parts, self._config = full, list(parts), config
        self._gts = list(gts)
        self._cancel = threading.Event()
        self.traceback: str | None = None

    def cancel(self) -> None:
        """Ask the run to stop (thread-safe; the solver raises ``Cancelled`` soon after)."""
        self._cancel.set()

    @property
    def config(self) -> MatchConfig:
        """The config of this run."""
        return self._config

    @property
    def is_cancelled(self) -> bool:
        return self._cancel.is_set()

    @Slot()
    def run(self) -> None:
        """Match, evaluate, emit; runs in the worker thread."""
        try:
            self._run()
        except Cancelled:
            self.cancelled.emit()
        except SPFCError as exc:
            self.failed.emit(str(exc))
        except MemoryError:
            self.failed.emit("out of memory: try a smaller k or decimated meshes")
        except Exception as exc:  # noqa: BLE001 (any solver bug must reach the user as a dialog)
            self.traceback = traceback.format_exc()
            self.failed.emit(f"{type(exc).__name__}: {exc}")
        finally:
            self.done.emit()

    def _run(self) -> None:
        result = _pipeline.match(
            self._full, self._parts, self._config, callback=self.snapshot.emit, cancel=self._cancel
        )
        output = RunOutput(result=result)
        if any(g is not None for g in self._gts):
            from spfc_core.evaluate import THRESHOLDS

            self.snapshot.emit(
                Snapshot(
                    stage="evaluate",
                    message="evaluating against the ground truth (geodesic errors, IoU)…",
                )
            )
            output.evaluation, output.report = evaluate_result(
                self._full, self._parts, result, self._gts, self._cancel
            )
            output.thresholds = np.asarray(THRESHOLDS, dtype=np.float64)
        else:
            output.evaluation = [None] * len(self._parts)
        if self._cancel.is_set():
            raise Cancelled("cancelled by the user")
        self.finished.emit(output)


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
