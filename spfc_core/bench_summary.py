"""Benchmark summaries: means over problem rows and the cumulative error curves (PNG).

Used by the runner in :mod:`spfc_core.bench`, which re-exports these names.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .export import atomic_write_bytes

# --------------------------------------------------------------------------------------------
# Summary and curves
# --------------------------------------------------------------------------------------------


def _nanmean(values: Iterable[Any]) -> float:
    arr = np.array([np.nan if v is None else float(v) for v in values], dtype=float)
    arr = arr[np.isfinite(arr)]
    return float(arr.mean()) if arr.size else float("nan")


def summarize_rows(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Benchmark means over problem rows.

    ``mean_geodesic_error`` and ``frac_below_*`` are means over problems of each problem's
    value (a problem pools the points of all its parts); ``mean_iou`` is the mean over all
    parts of all problems (undefined IoUs skipped); ``seconds_per_problem`` is the mean
    matching time (loading and evaluation excluded); ``curve`` is the mean of the problems'
    cumulative curves; ``symmetric_mean_geodesic_error`` appears when every problem has it.
    """
    from .evaluate import THRESHOLDS

    ious = [p.get("iou") for r in rows for p in r.get("parts", [])]
    out: dict[str, Any] = {
        "n_problems": len(rows),
        "mean_geodesic_error": _nanmean(r["mean_geodesic_error"] for r in rows),
        "frac_below_0.05": _nanmean(r["frac_below_0.05"] for r in rows),
        "frac_below_0.075": _nanmean(r["frac_below_0.075"] for r in rows),
        "mean_iou": _nanmean(ious),
        "seconds_per_problem": _nanmean(r["seconds"] for r in rows),
        "thresholds": THRESHOLDS.tolist(),
    }
    curves = [
        np.array([np.nan if c is None else c for c in r["curve"]], float)
        for r in rows
        if r.get("curve")
    ]
    out["curve"] = (
        np.nanmean(np.vstack(curves), axis=0).tolist() if curves else [None] * len(THRESHOLDS)
    )
    if rows and all(r.get("symmetric_mean_geodesic_error") is not None for r in rows):
        out["symmetric_mean_geodesic_error"] = _nanmean(
            r["symmetric_mean_geodesic_error"] for r in rows
        )
    return out


def plot_curves(path: str | Path, summaries: Sequence[tuple[str, dict[str, Any]]]) -> None:
    """Cumulative error curves, one line per ``(label, summary)``, as a PNG (atomic).

    Uses matplotlib's Agg canvas directly (no pyplot, no global backend change).
    """
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.0, 4.5), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(111)
    for label, s in summaries:
        t = np.asarray(s.get("thresholds", []), dtype=float)
        c = np.array([np.nan if v is None else v for v in s.get("curve", [])], dtype=float)
        if len(t) and len(t) == len(c):
            mge = s.get("mean_geodesic_error")
            extra = f" (mean {mge:.3f})" if isinstance(mge, int | float) else ""
            ax.plot(t, 100 * c, label=f"{label}{extra}", lw=1.8)
    ax.set_xlabel("geodesic error (fraction of sqrt(area))")
    ax.set_ylabel("% correspondences with error ≤ threshold")
    ax.set_xlim(0, 0.25)
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    if summaries:
        ax.legend(loc="lower right", fontsize=8)
        ax.set_title(", ".join(sorted({str(s.get("protocol", "")) for _, s in summaries})))
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    atomic_write_bytes(path, buf.getvalue())


def _summary_label(s: dict[str, Any], fallback: str) -> str:
    m = s.get("method")
    if not m:
        return fallback
    ref = (s.get("config") or {}).get("refine", {}).get("method")
    return f"{m} + {ref}" if ref else str(m)
