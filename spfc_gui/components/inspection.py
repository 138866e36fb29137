"""The numbers of the inspection table: one row per evaluated part, then two summary rows.

The two summaries answer different questions and are labelled as such:

* **all points (pooled)**: every evaluated point of every part counts once, so a large part
  weighs more. This is what ``spfc match`` prints as "all parts" and what ``report.json``
  holds under ``evaluation.all``.
* **mean over parts**: the plain mean of the per-part values, each part weighing the same.

Both come from :func:`spfc_core.evaluate.summarize_parts`, as in the CLI and ``report.json``.

Each part row also carries the part's **confidence** (:mod:`spfc_core.confidence`, computed
without ground truth), whether it is flagged and the tooltip that says why.

No Qt: the table widget only formats these rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from spfc_core.confidence import FLAG_THRESHOLD
from spfc_core.confidence import weakest_signal as core_weakest_signal
from spfc_core.evaluate import summarize_parts

POOLED_LABEL = "all points (pooled)"
MEAN_LABEL = "mean over parts"

SIGNAL_SENTENCES = {
    "descriptor": "matched descriptors agree hardly better than random pairs",
    "spectral": "the localised region's shape or size does not match the part's (spectrum)",
    "coverage": "the map folds or collapses (it reaches little of its region)",
    "orientation": "the map is mirrored or partly reversed",
    "neighbours": "the part maps into a neighbour's region or the null segment",
    "continuity": "the map tears (neighbouring vertices land far apart)",
    "isometry": "the map bends the part's geodesic distances (a wrong region, or folded)",
    "adjacency": "this piece and a neighbour map their shared cut to different places",
}
"""What a low score of each confidence signal means, for the warning's tooltip."""


@dataclass(frozen=True)
class InspectionRow:
    """One line of the inspection table.

    Attributes
    ----------
    label : str
        The part's name, :data:`POOLED_LABEL` or :data:`MEAN_LABEL`.
    kind : str
        ``"part"``, ``"pooled"`` or ``"mean"``.
    iou : float
        Area-weighted IoU of the localized region (``nan`` in the pooled row: IoU is a
        property of a region, not of points).
    mean_error : float
        Mean geodesic error (units of sqrt(area(full)), unmatched points count as
        :data:`spfc_core.evaluate.UNMATCHED_ERROR`).
    frac_below_005, frac_below_0075 : float
        Fraction of points with error ≤ 0.05 and ≤ 0.075.
    confidence : float
        The part's confidence in [0, 1] (``nan``: not computed, and in the summary rows).
    flagged : bool
        Confidence below the threshold: the table paints the row as a warning.
    tooltip : str
        Why (or why not) the part is flagged; empty without a confidence.
    """

    label: str
    kind: str
    iou: float
    mean_error: float
    frac_below_005: float
    frac_below_0075: float
    confidence: float = float("nan")
    flagged: bool = False
    tooltip: str = ""

    @property
    def values(self) -> tuple[float, float, float, float]:
        """``(iou, mean_error, frac_below_005, frac_below_0075)``."""
        return (self.iou, self.mean_error, self.frac_below_005, self.frac_below_0075)


def flag_threshold() -> float:
    """Confidence below which a part is flagged (``spfc_core.confidence.FLAG_THRESHOLD``)."""
    return float(FLAG_THRESHOLD)


def weakest_signal(signals: dict[str, float]) -> str | None:
    """Name of the lowest-scoring signal (``spfc_core.confidence.weakest_signal``)."""
    return core_weakest_signal(signals)


def confidence_cell(part_result: Any) -> tuple[float, bool, str]:
    """``(confidence, flagged, tooltip)`` of one ``PartResult`` (``nan`` when not computed).

    The tooltip of a flagged part names its weakest signal and says in one sentence what that
    signal saw, e.g. "Low confidence (0.41 < 0.5): weakest signal coverage: the map folds...".
    """
    value = float(getattr(part_result, "confidence", float("nan")))
    if not np.isfinite(value):
        return float("nan"), False, ""
    threshold = flag_threshold()
    flagged = getattr(part_result, "flagged", None)
    flagged = bool(value < threshold if flagged is None else flagged)
    if not flagged:
        return value, False, f"Confidence {value:.2f} (≥ {threshold:g}: no warning)"
    signals = dict(getattr(part_result, "confidence_signals", None) or {})
    weakest = weakest_signal(signals) if signals else None
    text = f"Low confidence ({value:.2f} < {threshold:g}): check this part"
    if weakest is not None:
        why = SIGNAL_SENTENCES.get(weakest, "this signal scored lowest")
        text = (
            f"Low confidence ({value:.2f} < {threshold:g}): weakest signal {weakest} "
            f"({signals[weakest]:.2f}): {why}"
        )
    return value, True, text


def part_summaries(evaluation: Sequence) -> dict:
    """:func:`spfc_core.evaluate.summarize_parts` of an evaluation (both mean definitions).

    Parameters
    ----------
    evaluation : list of PartEvaluation or None
        ``None`` for parts without ground truth (skipped).
    """
    errors = [None if e is None else np.asarray(e.errors, dtype=np.float64) for e in evaluation]
    ious = [None if e is None else float(e.iou) for e in evaluation]
    return summarize_parts(errors, ious)


def pooled_summary(evaluation: Sequence) -> dict:
    """Summary of every evaluated point of every part (``summarize_parts(...)["pooled"]``)."""
    return part_summaries(evaluation)["pooled"]


def inspection_rows(
    names: Sequence[str], evaluation: Sequence, result: Any = None
) -> list[InspectionRow]:
    """The rows of the inspection table: parts in order, then the pooled row and the mean over
    parts (no summary rows when no part is evaluated).

    The numbers are :func:`spfc_core.evaluate.summarize_parts`', as in ``report.json``. With
    ``result``, part rows carry the confidence (:func:`confidence_cell`), and a part without
    ground truth but with a confidence gets a row too (its error columns ``nan``).

    Parameters
    ----------
    names : list of str
        Part names.
    evaluation : list of PartEvaluation or None
        One entry per part (``None`` = no ground truth).
    result : MatchResult, optional
        The run's result (``result.parts[i]`` is part i's ``PartResult``).
    """
    if len(names) != len(evaluation):
        raise ValueError(f"{len(names)} part names for {len(evaluation)} evaluations")
    summary = part_summaries(evaluation)
    part_results = list(getattr(result, "parts", None) or [])
    rows = []
    for i, (name, s) in enumerate(zip(names, summary["parts"], strict=True)):
        cell = confidence_cell(part_results[i]) if i < len(part_results) else (np.nan, False, "")
        if s is None and not np.isfinite(cell[0]):
            continue
        s = s or dict.fromkeys(
            ("iou", "mean_geodesic_error", "frac_below_0.05", "frac_below_0.075"), np.nan
        )
        rows.append(_row(name, "part", s, *cell))
    if not any(s is not None for s in summary["parts"]):
        return rows
    pooled = dict(summary["pooled"], iou=float("nan"))  # IoU belongs to a region, not points
    return [
        *rows,
        _row(POOLED_LABEL, "pooled", pooled),
        _row(MEAN_LABEL, "mean", summary["mean_over_parts"]),
    ]


def _row(
    label: str,
    kind: str,
    s: dict,
    confidence: float = float("nan"),
    flagged: bool = False,
    tooltip: str = "",
) -> InspectionRow:
    return InspectionRow(
        label,
        kind,
        float(s["iou"]),
        float(s["mean_geodesic_error"]),
        float(s["frac_below_0.05"]),
        float(s["frac_below_0.075"]),
        float(confidence),
        bool(flagged),
        tooltip,
    )
