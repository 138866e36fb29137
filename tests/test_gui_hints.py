"""Region hints in the app's models (no Qt): HintsModel (brush, strokes, clear per part,
undo / redo, refused dabs), what the run gets, and a session file round trip."""

from __future__ import annotations

import numpy as np
import pytest

from spfc_core.hints import Hint, HintError, check_hints
from spfc_gui.components import AppModel, ProblemModel
from spfc_gui.components.hints import BRUSH_RADII, HintsModel
from spfc_gui.components.session import apply_session, open_session, save_session

from .meshgen import icosphere


@pytest.fixture
def app() -> AppModel:
    full = icosphere(subdivisions=2)  # 162 vertices
    z = full.vertices[:, 2]
    top, _ = full.submesh(z > 0.3, name="top")
    bottom, _ = full.submesh(z < -0.3, name="bottom")
    problem = ProblemModel()
    problem.set_problem(full, [top, bottom])
    return AppModel(problem)


def _pole(app: AppModel, sign: float) -> int:
    return int(np.argmax(sign * app.problem.full.vertices[:, 2]))


def test_brush_paints_the_radius_for_its_target_and_moves_repainted_vertices(app):
    hints: HintsModel = app.region_hints
    changes = []
    hints.changed.connect(lambda: changes.append(hints.count))
    top = _pole(app, 1)
    hints.set_radius(BRUSH_RADII["small"])
    assert hints.paint(top) == 1  # the small brush covers the vertex alone here
    hints.set_radius(BRUSH_RADII["large"])
    covered = hints.brush_vertices(top)
    hints.paint(top)
    assert set(np.flatnonzero(hints.here[0])) == set(covered) and len(covered) > 1
    hints.set_target(None)  # "no part here" over the same place takes those vertices over
    hints.paint(top)
    assert not hints.here[0].any() and set(np.flatnonzero(hints.none)) == set(covered)
    assert changes == [1, len(covered), len(covered)]
    hints.paint(top, erase=True)
    assert hints.count == 0


def test_stroke_is_one_undo_step_and_clear_per_part(app):
    hints = app.region_hints
    full = app.problem.full
    top, bottom = _pole(app, 1), _pole(app, -1)
    hints.begin_stroke()
    for v in full.adjacency[top].indices:  # a drag over the top's one-ring
        hints.paint(int(v))
    hints.end_stroke()
    after_stroke = hints.here
    hints.set_target(1)
    hints.paint(bottom)
    assert hints.counts()[0] > 0 and hints.counts()[1] > 0
    hints.clear_part(0)
    assert hints.counts()[0] == 0 and hints.counts()[1] > 0
    hints.undo()
    np.testing.assert_array_equal(hints.here[0], after_stroke[0])
    hints.undo()  # the dab on the bottom
    assert hints.counts()[1] == 0
    hints.undo()  # the whole stroke at once
    assert hints.count == 0 and not hints.can_undo
    hints.redo()
    np.testing.assert_array_equal(hints.here, after_stroke)
    hints.clear()
    assert hints.count == 0
    hints.undo()
    assert hints.count == after_stroke.sum()


def test_refused_dabs_change_nothing(app):
    hints = app.region_hints
    hints.set_radius(10.0)  # the whole sphere: more than the top cap's area
    with pytest.raises(HintError, match="would cover .* use a smaller brush"):
        hints.paint(_pole(app, 1))
    assert hints.count == 0 and not hints.can_undo
    with pytest.raises(HintError, match="no vertex 9999"):
        hints.paint(9999)
    with pytest.raises(HintError, match="no part 5"):
        hints.set_target(5)
    with pytest.raises(HintError, match="radius must be > 0"):
        hints.set_radius(0.0)


def test_the_run_gets_checked_hints_in_file_order(app):
    hints = app.region_hints
    hints.set_radius(BRUSH_RADII["large"])
    hints.paint(_pole(app, 1))
    hints.set_target(None)
    hints.paint(_pole(app, -1))
    rows = hints.for_match()
    full, parts = app.problem.full, app.problem.parts
    assert check_hints(rows, full, parts) == rows
    here = {h.full_vertex for h in rows if h.part == 0}
    assert here == set(full.to_file_index(np.flatnonzero(hints.here[0])).tolist())
    bottom_file = int(full.to_file_index(np.array([_pole(app, -1)]))[0])
    assert Hint(None, bottom_file) in rows


def test_a_new_problem_forgets_the_hints(app):
    app.region_hints.paint(_pole(app, 1))
    full = app.problem.full
    app.problem.set_problem(full, list(app.problem.parts[:1]))
    assert app.region_hints.count == 0 and app.hints is None and app.hints_null is None


def test_session_round_trip_keeps_the_hints(app, tmp_path):
    hints = app.region_hints
    hints.set_radius(BRUSH_RADII["large"])
    hints.paint(_pole(app, 1))
    hints.set_target(1)
    hints.paint(_pole(app, -1))
    hints.set_target(None)
    hints.paint(int(np.argmax(app.problem.full.vertices[:, 0])))
    here, none = hints.here, hints.none
    path = tmp_path / "h.spfc"
    save_session(app, path)
    other = AppModel()
    apply_session(other, open_session(path), path)
    np.testing.assert_array_equal(other.region_hints.here, here)
    np.testing.assert_array_equal(other.region_hints.none, none)
    assert other.region_hints.for_match() == hints.for_match()
    assert not other.region_hints.can_undo  # a restored state starts a fresh history


def test_contradicting_masks_from_a_file_are_cleared(app):
    n = app.problem.full.n_vertices
    here = np.zeros((2, n), bool)
    here[:, 0] = True  # vertex 0 for both parts
    here[0, 1] = True
    none = np.zeros(n, bool)
    none[1] = True  # vertex 1 both "here" and "no part"
    here[0, 2] = True
    app.region_hints.restore(here, none)
    assert app.region_hints.here[:, :2].sum() == 0 and not app.region_hints.none[1]
    assert app.region_hints.here[0, 2]
    with pytest.raises(HintError, match="do not fit the problem"):
        app.region_hints.restore(np.zeros((3, n), bool), None)


def test_the_solver_process_job_carries_the_hints():
    import pickle
    import threading

    from spfc_core.hints import simulate_hints
    from spfc_core.pipeline import fast_test_config
    from spfc_gui.solver_process import make_job, run_match

    from .test_bench import capsule

    full = capsule()
    part, ids = full.submesh(full.vertices[:, 2] < -0.2, name="bottom")
    hints = simulate_hints(full, [part], [np.asarray(ids)], 1)
    cfg = fast_test_config()
    job = pickle.loads(pickle.dumps(make_job(full, [part], cfg, [None], hints=hints)))
    assert job["hints"] == [(0, h.full_vertex, "here") for h in hints]
    out = run_match(full, [part], cfg, [None], None, threading.Event(), None, job["hints"])
    assert out.result.hints == hints
    assert np.all(
        out.result.parts[0].eta[full.from_file_index([h.full_vertex for h in hints])] > 0.5
    )
