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

from spfc_core import Cancelled, Shape
from spfc_core.config import MatchConfig
from spfc_core.datasets import GroundTruth
from spfc_core.pipeline import MatchResult
from spfc_core.progress import Snapshot


def rematch_entry(index: int, result: MatchResult, evaluation: Sequence = ()) -> dict[str, Any]:
    """The ``"rematch"`` entry of a job: re-match part ``index`` of ``result``."""
    return {"index": int(index), "result": result, "evaluation": list(evaluation)}


def run_rematch(
    full: Shape,
    parts: Sequence[Shape],
    config: MatchConfig,
    gts: Sequence[GroundTruth | None],
    callback: Callable[[Snapshot], Any] | None,
    cancel: threading.Event,
    pins: Sequence[Any] | None,
    rematch: dict[str, Any],
):
    """:func:`spfc_core.rematch.rematch_part`, then the evaluation when a part has ground truth.

    Returns
    -------
    RunOutput
        The new result (the other parts' entries unchanged) and its evaluation.
    """
    from spfc_core.rematch import rematch_part

    from .solver_process import RunOutput, evaluate_result

    result = rematch_part(
        full,
        list(parts),
        rematch["result"],
        rematch["index"],
        config,
        pins=pins or None,
        callback=callback,
        cancel=cancel,
    )
    output = RunOutput(result=result)
    if any(g is not None for g in gts):
        from spfc_core.evaluate import THRESHOLDS

        if callback is not None:
            callback(Snapshot(stage="evaluate", message="evaluating the re-matched part…"))
        output.evaluation, output.report = evaluate_result(full, parts, result, gts, cancel)
        output.thresholds = np.asarray(THRESHOLDS, dtype=np.float64)
    else:
        output.evaluation = [None] * len(parts)
    if cancel.is_set():
        raise Cancelled("cancelled by the user")
    return output


__all__ = ["rematch_entry", "run_rematch"]
