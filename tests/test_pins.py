"""Pins (spfc_core.pins): the CSV format, every bad-pin message, the solver and refinement
using them (a symmetric problem the unpinned match gets wrong), report.json, the CLI and
``spfc bench --pins``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from spfc_core import cli
from spfc_core.errors import InputError
from spfc_core.mesh import Shape, load_mesh
from spfc_core.pins import (
    Pin,
    PinError,
    PinSet,
    check_pins,
    pins_report,
    read_pins_csv,
    simulate_pins,
    write_pins_csv,
)
from spfc_core.pipeline import fast_test_config, match
from spfc_core.zoomout import ZoomOut, ZoomOutConfig

from .meshgen import grid
from .test_bench import capsule, fast_config_file, write_capsule_problem

NAMES = ["arm", "leg"]


def _parts() -> tuple[Shape, list[Shape]]:
    full = grid(9)  # 81 vertices
    a, _ = full.submesh(full.vertices[:, 0] < 0.45, name="arm")
    b, _ = full.submesh(full.vertices[:, 0] > 0.55, name="leg")
    return full, [a, b]


def _csv(tmp_path, text: str):
    path = tmp_path / "pins.csv"
    path.write_text(text)
    return path


# ---- CSV format ------------------------------------------------------------------------------


def test_read_pins_csv_by_name_index_comments_and_spaces(tmp_path):
    path = _csv(
        tmp_path,
        "# my pins\npart,part_vertex,full_vertex\narm,0,5\n\n leg , 3 , 60\n1,4,61\n",
    )
    assert read_pins_csv(path, NAMES) == [Pin(0, 0, 5), Pin(1, 3, 60), Pin(1, 4, 61)]


def test_write_then_read_round_trip(tmp_path):
    pins = [Pin(0, 2, 7), Pin(1, 0, 70)]
    write_pins_csv(tmp_path / "p.csv", pins, NAMES)
    assert read_pins_csv(tmp_path / "p.csv", NAMES) == pins


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty pins file"),
        ("part,vertex,full\narm,0,1\n", "line 1: the header must be exactly"),
        ("part,part_vertex,full_vertex\narm,0\n", "line 2: expected 3 values"),
        ("part,part_vertex,full_vertex\narm,zero,1\n", "line 2: part_vertex must be a 0-based"),
        ("part,part_vertex,full_vertex\narm,0,1.5\n", "line 2: full_vertex must be a 0-based"),
        ("part,part_vertex,full_vertex\narm,0,1\nhand,0,2\n", "line 3: unknown part 'hand'"),
        ('part,part_vertex,full_vertex\n"arm,0,1\n', "line 2: expected 3 values"),
    ],
)
def test_malformed_csv_names_file_and_line(tmp_path, text, message):
    path = _csv(tmp_path, text)
    with pytest.raises(PinError) as err:
        read_pins_csv(path, NAMES)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value)
    assert isinstance(err.value, InputError)


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(PinError, match="pins file not found"):
        read_pins_csv(tmp_path / "nope.csv", NAMES)
    path = tmp_path / "bin.csv"
    path.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(PinError, match="not a text"):
        read_pins_csv(path, NAMES)


def test_ambiguous_part_name(tmp_path):
    path = _csv(tmp_path, "part,part_vertex,full_vertex\narm,0,1\n")
    with pytest.raises(PinError, match="'arm' is ambiguous"):
        read_pins_csv(path, ["arm", "arm"])


# ---- checks against the meshes ---------------------------------------------------------------


@pytest.mark.parametrize(
    "pins, message",
    [
        ([(2, 0, 0)], "pin 1: unknown part 2; there are 2 parts"),
        ([(0, 10_000, 0)], "pin 1 (part 'arm', part vertex 10000, full vertex 0): part vertex "),
        ([(0, 0, 81)], "full vertex 81 is out of range; 'grid' has 81 vertices"),
        ([(0, -1, 0)], "part vertex -1 is out of range"),
        ([(0, 0, 0), (0, 0, 1)], "pin 2 (part 'arm', part vertex 0, full vertex 1): part vertex 0"),
        ([(0, 0, 0), (1, 0, 0)], "full vertex 0 is already pinned by pin 1 of part 'arm'"),
        ([("a", 0, 0)], "pin 1: part must be a 0-based integer"),
        ([(0, 0)], "pin 1: expected (part, part_vertex, full_vertex)"),
        ([{"part": 0, "part_vertex": 0}], "pin 1: missing key 'full_vertex'"),
    ],
)
def test_bad_pins_are_named(pins, message):
    full, parts = _parts()
    with pytest.raises(PinError) as err:
        check_pins(pins, full, parts, source="my.csv")
    assert str(err.value).startswith("my.csv: ") and message in str(err.value)


def test_same_part_vertex_twice_message_says_what_to_do():
    full, parts = _parts()
    with pytest.raises(PinError, match="already pinned by pin 1; a vertex can have only one pin"):
        check_pins([(0, 3, 3), (0, 3, 4)], full, parts)


def test_exact_repeat_is_dropped_and_dicts_accepted():
    full, parts = _parts()
    pins = check_pins(
        [(0, 0, 0), {"part": 0, "part_vertex": 0, "full_vertex": 0}, Pin(1, 0, 80)], full, parts
    )
    assert pins == [Pin(0, 0, 0), Pin(1, 0, 80)]


def test_pins_are_in_file_order_of_a_welded_soup():
    """A soup's file has more vertices than the shape: pins are converted through
    ``file_to_vertex``, and a removed vertex is refused."""
    base = grid(5)
    corners = base.vertices[base.faces.ravel()]  # every triangle with its own corners
    soup_faces = np.arange(len(corners)).reshape(-1, 3)
    extra = np.vstack([corners, [[9.0, 9.0, 9.0]]])  # an unreferenced vertex, removed on load
    with pytest.warns(Warning):
        full = Shape.from_arrays(extra, soup_faces, name="soup")
    assert full.n_vertices == base.n_vertices < len(full.file_to_vertex)
    part, ids = full.submesh(full.vertices[:, 0] < 0.6, name="arm")
    file_vertex = len(corners) - 1  # the last corner of the last triangle
    shape_vertex = int(full.file_to_vertex[file_vertex])
    row = int(np.flatnonzero(ids == shape_vertex)[0]) if shape_vertex in ids else 0
    pins = check_pins([(0, row, file_vertex)], full, [part])
    ps = PinSet.from_pins(pins, full, [part])
    assert ps.targets[0].tolist() == [shape_vertex] and ps.rows[0].tolist() == [row]
    with pytest.raises(PinError, match=f"full vertex {len(corners)} of 'soup' was removed"):
        check_pins([(0, 0, len(corners))], full, [part])


def test_match_refuses_bad_pins_before_any_work(monkeypatch):
    import spfc_core.solver as solver

    full = capsule()
    part, _ = full.submesh(full.vertices[:, 2] < -0.2, name="bottom")
    monkeypatch.setattr(solver, "solve", lambda *a, **k: pytest.fail("solved with bad pins"))
    with pytest.raises(PinError, match="unknown part 5"):
        match(full, [part], fast_test_config(), pins=[(5, 0, 0)])


# ---- pins steer the match --------------------------------------------------------------------


@pytest.fixture(scope="module")
def symmetric_problem():
    """The bottom half of a capsule (mirror symmetric top/bottom): without pins the match
    lands mostly on the top half (measured: 84 % of the part's vertices on the wrong half,
    mean error 2.36), with one pin at the part's middle it stays at the bottom (0 %, 0.56),
    with three 0 % and 0.41."""
    full = capsule()
    part, ids = full.submesh(full.vertices[:, 2] < -0.2, name="bottom")
    return full, part, np.asarray(ids)


def _flipped_and_error(full, gt, p2p):
    v = full.vertices
    flipped = float(np.mean(np.sign(v[p2p, 2]) != np.sign(v[gt, 2])))
    return flipped, float(np.linalg.norm(v[p2p] - v[gt], axis=1).mean())


def test_unpinned_symmetric_problem_goes_wrong(symmetric_problem):
    full, part, gt = symmetric_problem
    res = match(full, [part], fast_test_config())
    flipped, error = _flipped_and_error(full, gt, res.p2p[0])
    assert flipped > 0.5 and error > 1.5  # measured 0.84, 2.36
    assert res.pins == []


@pytest.mark.parametrize("n, max_error", [(1, 0.8), (3, 0.6)])
def test_pins_fix_the_symmetric_problem(symmetric_problem, n, max_error):
    full, part, gt = symmetric_problem
    pins = simulate_pins(full, [part], [gt], n)
    assert len(pins) == n
    res = match(full, [part], fast_test_config(), pins=pins)
    flipped, error = _flipped_and_error(full, gt, res.p2p[0])
    assert flipped < 0.05 and error < max_error  # measured 0.00 and 0.56 (n = 1), 0.41 (n = 3)
    for p in pins:
        assert res.p2p[0][p.part_vertex] == p.full_vertex
    assert res.pins == pins


def test_landmark_descriptors_weigh_as_much_as_the_others(symmetric_problem):
    full, part, gt = symmetric_problem
    ps = PinSet.from_pins(simulate_pins(full, [part], [gt], 2), full, [part])
    G = np.random.default_rng(0).random((full.n_vertices, 20))
    F = [np.random.default_rng(1).random((part.n_vertices, 20))]
    gs, fs = ps.landmark_descriptors(full, [part], G, F, weight=1.0)
    extra = gs[0][:, 20:]
    assert gs[0].shape == (full.n_vertices, 26) and fs[0].shape == (part.n_vertices, 26)
    energy = lambda x: float(np.sum(full.mass @ x**2))  # noqa: E731
    assert energy(extra) == pytest.approx(energy(G), rel=1e-9)
    # each landmark column peaks at its pin
    pin_rows, pin_targets = ps.of(0)
    assert np.argmax(extra[:, 0]) == pin_targets[0]
    assert np.argmax(fs[0][:, 20]) == pin_rows[0]


def test_reach_mask_keeps_the_true_region(symmetric_problem):
    full, part, gt = symmetric_problem
    ps = PinSet.from_pins(simulate_pins(full, [part], [gt], 3), full, [part])
    reach = ps.reach_masks(full, [part])[0]
    assert reach[gt].all()
    assert reach.mean() < 0.8  # the far end of the capsule is out of reach


def test_zoomout_fixed_points_hold():
    full = capsule()
    part, ids = full.submesh(full.vertices[:, 2] < -0.2, name="bottom")
    ef = full.eigenpairs(30)[1]
    ep = part.eigenpairs(30)[1]
    rng = np.random.default_rng(0)
    init = rng.integers(0, full.n_vertices, part.n_vertices)
    rows = np.array([0, 10, 50])
    targets = np.asarray(ids)[rows]
    cfg = ZoomOutConfig(k0=5, k_end=20, step=5, n_samples_part=50, n_samples_full=100)
    res = ZoomOut(cfg)(
        ep, part.mass, ef, full.mass, init_p2p=init, r=20, k=30, fixed=(rows, targets)
    )
    assert np.array_equal(res.p2p[rows], targets)
    free = ZoomOut(cfg)(ep, part.mass, ef, full.mass, init_p2p=init, r=20, k=30)
    assert not np.array_equal(free.p2p[rows], targets)


def test_working_resolution_carries_pins():
    """Decimated meshes: the pins go to the working meshes and back; pinned input vertices
    map to their pins and the part stays on its half."""
    full = capsule(count=40)
    part, ids = full.submesh(full.vertices[:, 2] < -0.2, name="bottom")
    gt = np.asarray(ids)
    cfg = fast_test_config()
    cfg.working_vertices = 1000  # the full capsule (1602 vertices) is decimated
    pins = simulate_pins(full, [part], [gt], 3)
    res = match(full, [part], cfg, pins=pins)
    assert res.working_resolution is not None and res.working_resolution["full"]["reduced"]
    for p in pins:
        assert res.p2p[0][p.part_vertex] == p.full_vertex
    flipped, _ = _flipped_and_error(full, gt, res.p2p[0])
    assert flipped < 0.05


# ---- report.json, CLI, bench -----------------------------------------------------------------


def test_pins_report_uses_names():
    full, parts = _parts()
    assert pins_report([Pin(1, 2, 3)], parts) == [
        {"part": "leg", "part_vertex": 2, "full_vertex": 3}
    ]


def test_cli_match_with_pins_writes_them_to_the_report(tmp_path, capsys):
    full, parts, gts = write_capsule_problem(tmp_path / "data", 0.5, 0)
    part = load_mesh(parts[0])
    name = part.name
    gt_map = np.loadtxt(gts[0], dtype=np.int64)
    csv_path = _csv(
        tmp_path, f"part,part_vertex,full_vertex\n{name},0,{gt_map[0]}\n{name},5,{gt_map[5]}\n"
    )
    out = tmp_path / "out"
    argv = ["match", str(full), *map(str, parts), "-o", str(out), "--quiet", "--pins"]
    argv += [str(csv_path), "--config", str(fast_config_file(tmp_path))]
    assert cli.main(argv) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["pins"] == [
        {"part": name, "part_vertex": 0, "full_vertex": int(gt_map[0])},
        {"part": name, "part_vertex": 5, "full_vertex": int(gt_map[5])},
    ]
    assert report["inputs"]["pins"] == str(csv_path)
    mapped = np.loadtxt(out / f"{name}.map", dtype=np.int64)
    assert mapped[0] == gt_map[0] and mapped[5] == gt_map[5]


def test_cli_bad_pins_exit_2_with_the_message(tmp_path, capsys):
    full, parts, _ = write_capsule_problem(tmp_path / "data", 0.5, 0)
    csv_path = _csv(tmp_path, "part,part_vertex,full_vertex\nnobody,0,0\n")
    argv = ["match", str(full), *map(str, parts), "-o", str(tmp_path / "o"), "--pins"]
    assert cli.main([*argv, str(csv_path)]) == 2
    err = capsys.readouterr().err
    assert f"{csv_path}: line 2: unknown part 'nobody'" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_cli_match_help_describes_the_format(capsys):
    with pytest.raises(SystemExit):
        cli.main(["match", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "part,part_vertex,full_vertex" in out


def test_report_without_pins_has_an_empty_list(tmp_path):
    full, parts, _ = write_capsule_problem(tmp_path / "data", 0.5, 0)
    out = tmp_path / "out"
    argv = ["match", str(full), *map(str, parts), "-o", str(out), "--quiet"]
    assert cli.main([*argv, "--config", str(fast_config_file(tmp_path))]) == 0
    assert json.loads((out / "report.json").read_text())["pins"] == []


def test_simulated_pins_are_far_apart_and_have_ground_truth(symmetric_problem):
    full, part, gt = symmetric_problem
    gt = gt.copy()
    gt[: part.n_vertices // 2] = -1
    pins = simulate_pins(full, [part], [gt], 4)
    rows = np.array([p.part_vertex for p in pins])
    assert len(pins) == 4 and np.all(gt[rows] >= 0)
    assert all(gt[p.part_vertex] == p.full_vertex for p in pins)
    d = np.linalg.norm(part.vertices[rows][:, None] - part.vertices[rows][None], axis=2)
    assert d[np.triu_indices(4, 1)].min() > 0.3  # farthest points, not neighbours
    assert simulate_pins(full, [part], [gt], 0) == []


def test_bench_pins_rows_and_summary(tmp_path):
    from .test_bench import write_capsule_problem as write

    data = tmp_path / "data"
    full, parts, gts = write(data, 0.4, 0, tag="a")
    rel = lambda ps: ";".join(p.name for p in ps)  # noqa: E731
    csv_path = data / "pairs.csv"
    csv_path.write_text(f"name,full,parts,gts,format\na,{full.name},{rel(parts)},{rel(gts)},map\n")
    out = tmp_path / "bench"
    argv = ["bench", "pairs", "--root", str(csv_path), "-o", str(out), "--quiet", "--pins", "3"]
    assert cli.main([*argv, "--config", str(fast_config_file(tmp_path))]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["pins"] == 3
    assert summary["problems"][0]["n_pins"] == 6  # 3 per part, 2 parts
    # another N into the same folder is another run: refused
    argv[-1] = "1"
    assert cli.main([*argv, "--config", str(fast_config_file(tmp_path))]) == 2


def test_reach_of_a_two_piece_part_bounds_each_piece_by_its_own_pins():
    """A part made of both capsule caps: with a pin on one cap only, nothing bounds the
    other (no reach); with a pin on each, each cap is bounded by its own pin."""
    from .meshgen import icosphere

    full = icosphere(3)
    z = full.vertices[:, 2]
    part, ids = full.submesh((z < -0.8) | (z > 0.8), name="caps")
    gt = np.asarray(ids)
    assert part.n_components == 2
    pv = part.vertices[:, 2]
    bottom, top = int(np.argmin(pv)), int(np.argmax(pv))
    one = PinSet.from_pins(check_pins([(0, bottom, gt[bottom])], full, [part]), full, [part])
    assert one.reach_masks(full, [part]) == [None]
    lm = one.landmark_maps(full, [part])[0]
    assert np.all(lm[pv > 0] == -1) and np.all(lm[pv < 0] >= 0)
    both = [(0, bottom, gt[bottom]), (0, top, gt[top])]
    two = PinSet.from_pins(check_pins(both, full, [part]), full, [part])
    reach = two.reach_masks(full, [part])[0]
    assert reach[gt].all() and not reach[np.abs(full.vertices[:, 2]) < 0.2].any()
