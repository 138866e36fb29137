"""Checks the app makes before it writes or runs: export folders, the problem's sizes."""

from __future__ import annotations

import numpy as np
import pytest
from PySide6.QtWidgets import QMessageBox

from spfc_core.pipeline import MatchResult, PartResult
from spfc_gui._qt.main_window import MainWindow
from spfc_gui.components import ProblemModel

from .meshgen import icosphere

pytestmark = [pytest.mark.timeout(180), pytest.mark.usefixtures("private_settings")]


@pytest.fixture
def dialogs(monkeypatch: pytest.MonkeyPatch) -> dict[str, list]:
    """Record QMessageBox.critical / question calls; ``answer`` is what question returns."""
    seen: dict[str, list] = {"critical": [], "question": [], "answer": [None]}

    def critical(parent, title, text, *args, **kwargs):
        seen["critical"].append((title, text))
        return QMessageBox.StandardButton.Ok

    def question(parent, title, text, *args, **kwargs):
        seen["question"].append((title, text))
        return seen["answer"][0]

    monkeypatch.setattr(QMessageBox, "critical", staticmethod(critical))
    monkeypatch.setattr(QMessageBox, "question", staticmethod(question))
    return seen


def _cap_problem():
    full = icosphere(2)
    part, _ = full.submesh(full.vertices[:, 2] > 0.3)
    return full, part


def _result(full, part) -> MatchResult:
    n = full.n_vertices
    p2p = np.arange(part.n_vertices, dtype=np.int64)
    res = PartResult(
        name=part.name,
        p2p=p2p,
        p2p_solver=p2p,
        eta=np.zeros(n, np.float32),
        C=np.eye(2),
        Q=np.eye(2),
        r=2,
    )
    return MatchResult(parts=[res], eta_null=np.ones(n, np.float32), labels=np.zeros(n, np.int64))


def _window(qtbot, full, parts) -> MainWindow:
    model = ProblemModel()
    model.set_problem(full, parts)
    window = MainWindow(model)
    qtbot.addWidget(window)
    return window


def test_export_asks_before_replacing_an_earlier_run(qtbot, tmp_path, dialogs) -> None:
    full, part = _cap_problem()
    window = _window(qtbot, full, [part])
    window.model.set_result(_result(full, part))
    out = tmp_path / "run"
    assert window.export_correspondences(out)
    assert dialogs["question"] == []  # a new folder: no question
    first = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}

    dialogs["answer"][0] = QMessageBox.StandardButton.No
    assert window.export_correspondences(out) is None
    assert len(dialogs["question"]) == 1 and "earlier" in dialogs["question"][0][0].lower()
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == first  # left as it was
    assert dialogs["critical"] == []

    dialogs["answer"][0] = QMessageBox.StandardButton.Yes
    written = window.export_correspondences(out)
    assert written and len(dialogs["question"]) == 2
    assert {p.name for p in out.iterdir()} == set(first)
    assert dialogs["critical"] == []


def test_export_refuses_a_folder_with_other_files(qtbot, tmp_path, dialogs) -> None:
    full, part = _cap_problem()
    window = _window(qtbot, full, [part])
    window.model.set_result(_result(full, part))
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    dialogs["answer"][0] = QMessageBox.StandardButton.Yes
    assert window.export_correspondences(out) is None
    assert dialogs["question"] == []  # never offered: replacing would delete notes.txt
    assert len(dialogs["critical"]) == 1
    title, text = dialogs["critical"][0]
    assert title == "Export failed" and "notes.txt" in text
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    assert (out / "notes.txt").read_text() == "keep me"


def test_a_closed_part_is_refused_before_the_child_starts(qtbot, dialogs, monkeypatch) -> None:
    full = icosphere(2)
    window = _window(qtbot, full, [full])  # the full sphere itself as its part: closed
    starts: list = []
    monkeypatch.setattr(window.runner, "start", lambda *a, **k: starts.append(a))
    assert not window.start_match()
    assert starts == [] and not window.is_running
    assert len(dialogs["critical"]) == 1
    title, text = dialogs["critical"][0]
    assert title == "Cannot match" and "closed" in text.lower()
    assert window.match_button.isEnabled()


def test_too_few_vertices_for_k_is_refused_with_the_panel_config(qtbot, dialogs, monkeypatch):
    full, part = _cap_problem()
    window = _window(qtbot, full, [part])
    starts: list = []
    monkeypatch.setattr(window.runner, "start", lambda *a, **k: starts.append(a))
    config = window.params.config()
    config.solver.k = part.n_vertices + 5  # more eigenpairs than the part has vertices
    monkeypatch.setattr(window.params, "config", lambda: config)
    assert not window.start_match()
    assert starts == []
    assert len(dialogs["critical"]) == 1 and "too few for k" in dialogs["critical"][0][1]


def test_a_low_confidence_part_is_shown_as_a_warning(qtbot) -> None:
    from spfc_gui._qt.inspection import COLUMNS, FLAG_BACKGROUND

    full = icosphere(2)
    caps = [full.submesh(full.vertices[:, 2] > 0.3)[0], full.submesh(full.vertices[:, 2] < -0.3)[0]]
    window = _window(qtbot, full, caps)
    result = _result(full, caps[0])
    result.parts.append(_result(full, caps[1]).parts[0])
    for part, (conf, signals) in zip(
        result.parts,
        [(0.22, {"descriptor": 0.8, "orientation": 0.1}), (0.9, {"descriptor": 0.9})],
        strict=True,
    ):
        object.__setattr__(part, "confidence", conf)
        object.__setattr__(part, "confidence_signals", signals)
    window.model.set_result(result)  # no ground truth: the table shows the confidences
    table = window.iou_table
    conf_col = COLUMNS.index("Conf.")
    assert table.rowCount() == 2 and window.inspection_dock.isEnabled()
    assert table.cell_text(0, conf_col) == "0.22" and table.cell_text(1, conf_col) == "0.90"
    warn = table.item(0, 0)
    assert warn.background().color().name() == FLAG_BACKGROUND
    assert "weakest signal orientation" in warn.toolTip()
    assert "mirrored" in table.item(0, conf_col).toolTip()
    ok = table.item(1, 0)
    assert ok.background().color().name() != FLAG_BACKGROUND
    assert "no warning" in ok.toolTip()
