"""Re-matching one part in the solver child process (no Qt, no VTK in this module).

A re-match job is an ordinary job of :mod:`spfc_gui.solver_process` with a ``"rematch"``
entry: the part's index, the current :class:`~spfc_core.pipeline.MatchResult` (with its
:class:`~spfc_core.rematch.WarmStart`, so the child decomposes nothing again) and the
current evaluation. The child runs :func:`run_rematch` instead of the full match; messages,
throttling and cancellation are the same.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from spfc_core import Shape
from spfc_core.config import MatchConfig
from spfc_core.datasets import GroundTruth
from spfc_core.pipeline import MatchResult
from spfc_core.progress import Snapshot


def rematch_entry(index: int, result: MatchResult, evaluation: Sequence = ()) -> dict[str, Any]:
    """The ``"rematch"`` entry of a job: re-match part ``index`` of ``result``."""
    return {"index": int(index), "result": result, "evaluation": list(evaluation)}


class KnownErrors:
    """A :class:`~spfc_core.evaluate.GeodesicEvaluator` that reuses the errors of an earlier
    evaluation: where a part vertex keeps its ground truth and its prediction, the known error
    is copied; only the others' geodesic distances are computed (the fixed parts' errors, and
    the re-matched part's unchanged vertices, cost nothing).

    Parameters
    ----------
    evaluator : GeodesicEvaluator
    known : list of ((p,) int64, (p,) int64, (p,) float64) tuples
        ``(pred, gt, errors)`` of the earlier evaluation, per part.
    """

    def __init__(self, evaluator, known: list[tuple[np.ndarray, np.ndarray, np.ndarray]]):
        self._evaluator = evaluator
        self._known = known
        self.n_reused = self.n_computed = 0

    def __getattr__(self, name: str):
        return getattr(self._evaluator, name)

    def errors(self, pred, gt, cancel=None) -> np.ndarray:
        """:meth:`GeodesicEvaluator.errors <spfc_core.evaluate.GeodesicEvaluator.errors>`."""
        pred, gt = np.asarray(pred, dtype=np.int64), np.asarray(gt, dtype=np.int64)
        for old_pred, old_gt, old_err in self._known:
            if old_pred.shape == pred.shape and np.array_equal(old_gt, gt):
                out = np.array(old_err, dtype=np.float64)
                todo = old_pred != pred
                if todo.any():
                    out[todo] = self._evaluator.errors(pred[todo], gt[todo], cancel=cancel)
                self.n_reused += int((~todo).sum())
                self.n_computed += int(todo.sum())
                return out
        self.n_computed += len(pred)
        return self._evaluator.errors(pred, gt, cancel=cancel)


def _known_errors(result: MatchResult, evaluation: Sequence, gts: Sequence) -> list:
    known = []
    for pr, ev, gt in zip(result.parts, evaluation, gts, strict=False):
        if ev is not None and gt is not None:
            vmap = np.asarray(gt.vertex_map, dtype=np.int64)
            known.append((np.asarray(pr.p2p, dtype=np.int64), vmap, np.asarray(ev.errors)))
    return known


def run_rematch(
    full: Shape,
    parts: Sequence[Shape],
    config: MatchConfig,
    gts: Sequence[GroundTruth | None],
    callback: Callable[[Snapshot], Any] | None,
    cancel: threading.Event,
    pins: Sequence[Any] | None,
    hints: Sequence[Any] | None,
    rematch: dict[str, Any],
):
    """:func:`spfc_core.rematch.rematch_part`, then the evaluation when a part has ground truth
    (:func:`~spfc_gui.solver_process.evaluated_output`, reusing the known errors).

    ``pins`` and ``hints``: the session's current ones, as for
    :func:`~spfc_gui.solver_process.run_match`.

    Returns
    -------
    RunOutput
        The new result (the other parts' entries unchanged) and its evaluation.
    """
    from spfc_core.evaluate import GeodesicEvaluator
    from spfc_core.rematch import rematch_part

    from .solver_process import evaluated_output

    result = rematch_part(
        full,
        list(parts),
        rematch["result"],
        rematch["index"],
        config,
        pins=pins or None,
        callback=callback,
        cancel=cancel,
        hints=hints or None,
    )
    known = _known_errors(rematch["result"], rematch.get("evaluation") or [], gts)
    return evaluated_output(
        full,
        parts,
        result,
        gts,
        callback,
        cancel,
        evaluator=KnownErrors(GeodesicEvaluator(full), known),
        message="evaluating the re-matched part…",
    )


__all__ = ["KnownErrors", "rematch_entry", "run_rematch"]
