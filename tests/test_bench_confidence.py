"""benchmarks/bench_confidence.py: the confidence-vs-error statistics of the trust issue."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "bench_confidence.py"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("bench_confidence", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _write_run(folder: Path, parts: list[tuple[float, float, dict]], summary: bool) -> None:
    """A bench output folder whose one problem has the given (error, confidence, signals)."""
    row = {
        "name": "p0",
        "parts": [
            {"mean_geodesic_error": e, "iou": 0.9, "confidence": c, "confidence_signals": s}
            for e, c, s in parts
        ],
    }
    if summary:
        folder.mkdir(parents=True)
        (folder / "summary.json").write_text(json.dumps({"problems": [row]}))
    else:
        (folder / "problems").mkdir(parents=True)
        (folder / "problems" / "p0.json").write_text(json.dumps({"row": row}))


def test_statistics_count_flags_and_rank_correlation(script, tmp_path: Path) -> None:
    sig = {"descriptor": 1.0}
    _write_run(tmp_path / "a", [(0.01, 0.9, sig), (0.02, 0.8, sig), (0.2, 0.3, sig)], True)
    _write_run(tmp_path / "b", [(0.03, 0.4, sig), (0.3, 0.6, sig)], False)
    records = script.part_records([tmp_path / "a", tmp_path / "b"], None)
    stats = script.statistics(records, threshold=0.5, bad=0.10, good=0.05)
    assert stats["n_parts"] == 5 and stats["n_bad"] == 2 and stats["n_good"] == 3
    assert stats["bad_flagged"] == 0.5  # 0.2 flagged (0.3 < 0.5), 0.3 not (0.6)
    assert stats["good_flagged"] == pytest.approx(1 / 3)  # the 0.03 part at 0.4
    # ranks: confidence 0.9 0.8 0.4 0.6 0.3 against error 0.01 0.02 0.03 0.3 0.2
    assert stats["spearman"] == pytest.approx(-0.7)
    out = tmp_path / "scatter.png"
    script.plot(records, out, 0.5, 0.10, 0.05)
    assert out.stat().st_size > 2000


def test_refit_recomputes_from_the_stored_signals(script, tmp_path: Path) -> None:
    signals = {"descriptor": 0.25, "coverage": 1.0}
    _write_run(tmp_path / "a", [(0.01, 0.99, signals)], True)
    weights = script.parse_weights("descriptor=1,coverage=1")
    (rec,) = script.part_records([tmp_path / "a"], weights)
    assert rec["confidence"] == pytest.approx(0.5)  # geometric mean of 0.25 and 1
    with pytest.raises(SystemExit, match="unknown signal"):
        script.parse_weights("nonsense=1")


def test_rows_without_confidence_are_refused(script, tmp_path: Path) -> None:
    (tmp_path / "old").mkdir()
    row = {"name": "p0", "parts": [{"mean_geodesic_error": 0.1}]}
    (tmp_path / "old" / "summary.json").write_text(json.dumps({"problems": [row]}))
    with pytest.raises(SystemExit, match="no per-part confidence"):
        script.part_records([tmp_path / "old"], None)
