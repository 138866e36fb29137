"""How well the per-part confidence predicts a part's error, from ``spfc bench`` output folders.

Reads the per-problem rows (``row.parts[i].confidence`` and ``mean_geodesic_error``) of one or
more ``spfc bench -o`` folders and reports what the trust issue asks of the confidence:

* the Spearman rank correlation between confidence and error (lower is better; target ≤ −0.7);
* the share of parts with error > ``--bad`` (0.10) that are flagged (confidence below
  :data:`spfc_core.confidence.FLAG_THRESHOLD`; target ≥ 80 %);
* the share of parts with error < ``--good`` (0.05) that are flagged (target ≤ 20 %).

``--refit`` recomputes every part's confidence from its stored signal scores with the given
weights (``name=w,...``), so a change of the weights can be judged on stored rows without
re-running the matches. Choose weights on development-split folders only.

Usage::

    python benchmarks/bench_confidence.py OUT_DIR [OUT_DIR ...] [--plot scatter.png]
        [--threshold 0.5] [--bad 0.10] [--good 0.05] [--json stats.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy.stats import spearmanr

from spfc_core.confidence import FLAG_THRESHOLD, WEIGHTS, combine


def read_rows(folder: Path) -> list[dict]:
    """Rows of one bench output folder (``summary.json``, else ``problems/*.json``)."""
    summary = folder / "summary.json"
    if summary.is_file():
        return list(json.loads(summary.read_text())["problems"])
    files = sorted((folder / "problems").glob("*.json"))
    if not files:
        raise SystemExit(f"error: {folder}: no summary.json and no problems/*.json")
    return [json.loads(f.read_text())["row"] for f in files]


def part_records(folders: list[Path], weights: dict[str, float] | None) -> list[dict]:
    """One record per part: source folder, problem, part, error, IoU, confidence."""
    out = []
    for folder in folders:
        for row in read_rows(folder):
            for k, part in enumerate(row["parts"]):
                if "confidence" not in part:
                    raise SystemExit(
                        f"error: {folder}: problem {row['name']} has no per-part confidence "
                        "(run with a version of spfc that records it)"
                    )
                conf = float(part["confidence"])
                if weights is not None:
                    conf = combine(part.get("confidence_signals", {}), weights)
                out.append(
                    {
                        "folder": folder.name,
                        "problem": row["name"],
                        "part": k,
                        "error": float(part["mean_geodesic_error"]),
                        "iou": part.get("iou"),
                        "confidence": conf,
                    }
                )
    return out


def statistics(records: list[dict], threshold: float, bad: float, good: float) -> dict:
    """The trust issue's three figures over the parts (see the module docstring)."""
    err = np.array([r["error"] for r in records])
    conf = np.array([r["confidence"] for r in records])
    ok = np.isfinite(err) & np.isfinite(conf)
    flagged = conf < threshold
    is_bad, is_good = (err > bad) & ok, (err < good) & ok
    rho = float(spearmanr(conf[ok], err[ok]).statistic) if ok.sum() > 2 else float("nan")
    return {
        "n_parts": int(ok.sum()),
        "spearman": rho,
        "threshold": threshold,
        "n_bad": int(is_bad.sum()),
        "bad_flagged": float(flagged[is_bad].mean()) if is_bad.any() else float("nan"),
        "n_good": int(is_good.sum()),
        "good_flagged": float(flagged[is_good].mean()) if is_good.any() else float("nan"),
        "n_flagged": int((flagged & ok).sum()),
    }


def plot(records: list[dict], path: Path, threshold: float, bad: float, good: float) -> None:
    """Scatter of confidence against error (log scale), one colour per folder."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    for name in dict.fromkeys(r["folder"] for r in records):
        sub = [r for r in records if r["folder"] == name]
        ax.scatter(
            [max(r["error"], 1e-4) for r in sub],
            [r["confidence"] for r in sub],
            s=14,
            alpha=0.75,
            label=f"{name} ({len(sub)} parts)",
        )
    ax.axhline(threshold, color="0.3", lw=1, ls="--", label=f"flag threshold {threshold}")
    for x in (good, bad):
        ax.axvline(x, color="0.6", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("part mean geodesic error (fraction of sqrt(area))")
    ax.set_ylabel("confidence")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def parse_weights(text: str) -> dict[str, float]:
    out = {}
    for item in text.split(","):
        name, _, value = item.partition("=")
        if name.strip() not in WEIGHTS:
            raise SystemExit(f"error: --refit: unknown signal {name!r}; known: {sorted(WEIGHTS)}")
        out[name.strip()] = float(value)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", type=Path, help="spfc bench -o output folders")
    ap.add_argument("--threshold", type=float, default=FLAG_THRESHOLD, help="flag threshold")
    ap.add_argument("--bad", type=float, default=0.10, help="error above which a part is bad")
    ap.add_argument("--good", type=float, default=0.05, help="error below which it is good")
    ap.add_argument("--refit", help="recompute confidences with these weights: name=w,...")
    ap.add_argument("--plot", type=Path, help="write the scatter plot here (PNG)")
    ap.add_argument("--json", type=Path, help="write the statistics and records here")
    args = ap.parse_args(argv)
    weights = parse_weights(args.refit) if args.refit else None
    records = part_records(args.folders, weights)
    stats = statistics(records, args.threshold, args.bad, args.good)
    print(
        f"{stats['n_parts']} parts: Spearman(confidence, error) {stats['spearman']:.3f}; "
        f"flagged {stats['bad_flagged']:.0%} of the {stats['n_bad']} parts with error > "
        f"{args.bad} and {stats['good_flagged']:.0%} of the {stats['n_good']} with error < "
        f"{args.good} (threshold {args.threshold})"
    )
    if args.plot:
        plot(records, args.plot, args.threshold, args.bad, args.good)
    if args.json:
        args.json.write_text(json.dumps({"statistics": stats, "parts": records}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
