"""The numbers of the inspection table: one row per evaluated part, then two summary rows.

The two summaries answer different questions and are labelled as such:

* **all points (pooled)**: every evaluated point of every part counts once, so a large part
  weighs more. This is what ``spfc match`` prints as "all parts" and what ``report.json``
  holds under ``evaluation.all``.
* **mean over parts**: the plain mean of the per-part values, each part weighing the same.

Both come from :func:`spfc_core.evaluate.summarize_parts`, as in the CLI and ``report.json``.

No Qt: the table widget only formats these rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from spfc_core.evaluate import summarize_parts

POOLED_LABEL = "all points (pooled)"
MEAN_LABEL = "mean over parts"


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
    """

    label: str
    kind: str
    iou: float
    mean_error: float
    frac_below_005: float
    frac_below_0075: float

    @property
    def values(self) -> tuple[float, float, float, float]:
        """``(iou, mean_error, frac_below_005, frac_below_0075)``."""
        return (self.iou, self.mean_error, self.frac_below_005, self.frac_below_0075)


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


def inspection_rows(names: Sequence[str], evaluation: Sequence) -> list[InspectionRow]:
    """The rows of the inspection table: evaluated parts in order, then the pooled row and
    the mean over parts (no summary rows when no part is evaluated).

    The numbers are :func:`spfc_core.evaluate.summarize_parts`', as in ``report.json``.

    Parameters
    ----------
    names : list of str
        Part names.
    evaluation : list of PartEvaluation or None
        One entry per part (``None`` = no ground truth).
    """
    if len(names) != len(evaluation):
        raise ValueError(f"{len(names)} part names for {len(evaluation)} evaluations")
    summary = part_summaries(evaluation)
    rows = [
        _row(name, "part", s)
        for name, s in zip(names, summary["parts"], strict=True)
        if s is not None
    ]
    if not rows:
        return []
    pooled = dict(summary["pooled"], iou=float("nan"))  # IoU belongs to a region, not points
    return [
        *rows,
        _row(POOLED_LABEL, "pooled", pooled),
        _row(MEAN_LABEL, "mean", summary["mean_over_parts"]),
    ]


def _row(label: str, kind: str, s: dict) -> InspectionRow:
    return InspectionRow(
        label,
        kind,
        float(s["iou"]),
        float(s["mean_geodesic_error"]),
        float(s["frac_below_0.05"]),
        float(s["frac_below_0.075"]),
    )
