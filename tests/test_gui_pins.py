"""The app's pins model (spfc_gui.components.pins, no Qt): place, move, delete, undo/redo,
numbered markers in shape indices, CSV, refused pins."""

from __future__ import annotations

import numpy as np
import pytest

from spfc_core.mesh import Shape
from spfc_core.pins import Pin, PinError
from spfc_gui.components.pins import PinsModel
from spfc_gui.components.problem import ProblemModel

from .meshgen import grid


@pytest.fixture
def model():
    full = grid(9)
    a, _ = full.submesh(full.vertices[:, 0] < 0.45, name="arm")
    b, _ = full.submesh(full.vertices[:, 0] > 0.55, name="leg")
    problem = ProblemModel()
    problem.set_problem(full, [a, b])
    return PinsModel(problem)


def test_place_two_pins_numbered_markers_and_events(model):
    changes, pending = [], []
    model.changed.connect(lambda: changes.append(len(model.pins)))
    model.pending.connect(lambda p, v: pending.append((p, v)))
    model.begin(0, 3)
    assert model.waiting == (0, 3)
    model.complete(10)
    model.begin(1, 0)
    model.complete(70)
    assert [(m.number, m.part, m.part_vertex, m.full_vertex) for m in model.markers()] == [
        (1, 0, 3, 10),
        (2, 1, 0, 70),
    ]
    assert model.for_match() == [Pin(0, 3, 10), Pin(1, 0, 70)]
    assert changes == [1, 2] and pending == [(0, 3), (None, None), (1, 0), (None, None)]


def test_move_delete_undo_redo(model):
    model.begin(0, 3)
    model.complete(10)
    model.begin(0, 4)
    model.complete(11)
    model.move(0, full_vertex=12)
    assert model.for_match()[0] == Pin(0, 3, 12)
    model.remove(0)
    assert model.for_match() == [Pin(0, 4, 11)] and model.markers()[0].number == 1
    model.undo()
    assert model.for_match() == [Pin(0, 3, 12), Pin(0, 4, 11)]
    model.undo()
    assert model.for_match() == [Pin(0, 3, 10), Pin(0, 4, 11)]
    model.redo()
    assert model.for_match() == [Pin(0, 3, 12), Pin(0, 4, 11)]
    model.clear()
    assert len(model.pins) == 0 and model.can_undo
    model.undo()
    assert len(model.pins) == 2 and model.can_redo


def test_refused_pins_change_nothing(model):
    model.begin(0, 3)
    model.complete(10)
    model.begin(1, 0)
    with pytest.raises(PinError, match="already pinned by pin 1 of part 'arm'"):
        model.complete(10)  # the arm's full vertex
    assert model.for_match() == [Pin(0, 3, 10)] and model.waiting == (1, 0)
    model.cancel()
    with pytest.raises(PinError, match="pick a part vertex first"):
        model.complete(5)
    with pytest.raises(PinError, match="no vertex 999"):
        model.begin(0, 999)
    assert not model.can_redo and model.for_match() == [Pin(0, 3, 10)]


def test_csv_round_trip_and_bad_file(model, tmp_path):
    model.begin(1, 2)
    model.complete(60)
    path = tmp_path / "pins.csv"
    model.save_csv(path)
    other = PinsModel(model.problem)
    other.load_csv(path)
    assert other.for_match() == [Pin(1, 2, 60)]
    bad = tmp_path / "bad.csv"
    bad.write_text("part,part_vertex,full_vertex\nleg,0,9999\n")
    with pytest.raises(PinError, match=f"{bad}: pin 1 .*out of range"):
        other.load_csv(bad)
    assert other.for_match() == [Pin(1, 2, 60)]


def test_pins_are_stored_in_file_order():
    """A welded soup: the view's shape vertex and the file vertex differ."""
    base = grid(5)
    corners = base.vertices[base.faces.ravel()]
    with pytest.warns(Warning):
        full = Shape.from_arrays(corners, np.arange(len(corners)).reshape(-1, 3), name="soup")
    part, _ = full.submesh(full.vertices[:, 0] < 0.6, name="arm")
    problem = ProblemModel()
    problem.set_problem(full, [part])
    model = PinsModel(problem)
    model.begin(0, 0)
    model.complete(full.n_vertices - 1)
    pin = model.for_match()[0]
    assert pin.full_vertex == int(full.vertex_ids[full.n_vertices - 1])
    assert model.markers()[0].full_vertex == full.n_vertices - 1


def test_solver_child_job_carries_the_pins_to_the_match():
    """The app's pins reach ``match(pins=...)`` in the solver child (job and run_match)."""
    import pickle
    import threading

    from spfc_core.pins import simulate_pins
    from spfc_core.pipeline import fast_test_config
    from spfc_gui.solver_process import make_job, run_match

    from .test_bench import capsule

    full = capsule()
    part, ids = full.submesh(full.vertices[:, 2] < -0.2, name="bottom")
    pins = simulate_pins(full, [part], [np.asarray(ids)], 2)
    cfg = fast_test_config()
    job = pickle.loads(pickle.dumps(make_job(full, [part], cfg, [None], pins=pins)))
    assert job["pins"] == [tuple(p) for p in pins]
    out = run_match(full, [part], cfg, [None], None, threading.Event(), job["pins"])
    assert out.result.pins == pins
    assert all(out.result.p2p[0][p.part_vertex] == p.full_vertex for p in pins)
