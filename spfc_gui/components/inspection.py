"""The numbers of the inspection table: one row per evaluated part, then two summary rows.

The two summaries answer different questions and are labelled as such:

* **all points (pooled)**: every evaluated point of every part counts once, so a large part
  weighs more. This is what ``spfc match`` prints as "all parts" and what ``report.json``
  holds under ``evaluation.all``.
* **mean over parts**: the plain mean of the per-part values, each part weighing the same.

No Qt: the table widget only formats these rows.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from spfc_core.evaluate import summarize_errors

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


def pooled_summary(evaluation: Sequence) -> dict:
    """:func:`spfc_core.evaluate.summarize_errors` of every evaluated point of every part.

    Parameters
    ----------
    evaluation : list of PartEvaluation or None
        ``None`` for parts without ground truth (skipped).
    """
    errors = [np.asarray(e.errors, dtype=np.float64) for e in evaluation if e is not None]
    return summarize_errors(np.concatenate(errors) if errors else np.zeros(0))


def inspection_rows(names: Sequence[str], evaluation: Sequence) -> list[InspectionRow]:
    """The rows of the inspection table: evaluated parts in order, then the pooled row and
    the mean over parts (no summary rows when no part is evaluated).

    Parameters
    ----------
    names : list of str
        Part names.
    evaluation : list of PartEvaluation or None
        One entry per part (``None`` = no ground truth).
    """
    rows = []
    for name, ev in zip(names, evaluation, strict=True):
        if ev is None:
            continue
        s = ev.summary
        rows.append(
            InspectionRow(
                name,
                "part",
                float(ev.iou),
                float(s["mean_geodesic_error"]),
                float(s["frac_below_0.05"]),
                float(s["frac_below_0.075"]),
            )
        )
    if not rows:
        return []
    pooled = pooled_summary(evaluation)
    means = _nanmean_columns([r.values for r in rows])
    return [
        *rows,
        InspectionRow(
            POOLED_LABEL,
            "pooled",
            float("nan"),
            pooled["mean_geodesic_error"],
            pooled["frac_below_0.05"],
            pooled["frac_below_0.075"],
        ),
        InspectionRow(MEAN_LABEL, "mean", *means),
    ]


def _nanmean_columns(values: list[tuple[float, ...]]) -> tuple[float, ...]:
    """Column means ignoring ``nan`` (``nan`` for a column that is all ``nan``)."""
    a = np.asarray(values, dtype=np.float64)
    ok = ~np.isnan(a)
    sums = np.where(ok, a, 0.0).sum(axis=0)
    counts = ok.sum(axis=0)
    return tuple(float(s / c) if c else float("nan") for s, c in zip(sums, counts, strict=True))
