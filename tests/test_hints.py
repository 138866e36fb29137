"""Region hints (spfc_core.hints): the CSV format, every bad-hint message, the z-step penalty,
the solver using them (a symmetric problem the unhinted match gets wrong), the "no part"
set, report.json and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from spfc_core import cli
from spfc_core.errors import InputError
from spfc_core.evaluate import gt_region
from spfc_core.hints import (
    Hint,
    HintError,
    HintPenalty,
    HintSet,
    check_hints,
    hints_report,
    read_hints_csv,
    simulate_hints,
    write_hints_csv,
)
from spfc_core.mesh import Shape, load_mesh
from spfc_core.pins import Pin
from spfc_core.pipeline import fast_test_config, match
from spfc_core.segmentation import SegmentationTerms

from .meshgen import grid
from .test_bench import capsule, fast_config_file, write_capsule_problem

NAMES = ["arm", "leg"]


def _parts() -> tuple[Shape, list[Shape]]:
    full = grid(9)  # 81 vertices, x in [0, 1]
    a, _ = full.submesh(full.vertices[:, 0] < 0.45, name="arm")
    b, _ = full.submesh(full.vertices[:, 0] > 0.55, name="leg")
    return full, [a, b]


def _csv(tmp_path, text: str):
    path = tmp_path / "hints.csv"
    path.write_text(text)
    return path


# ---- CSV format ------------------------------------------------------------------------------


def test_read_hints_csv_by_name_index_none_rows_comments_and_spaces(tmp_path):
    path = _csv(
        tmp_path,
        "# brushed\npart,full_vertex,kind\narm,5,here\n\n leg , 60 , HERE \n1,61,here\n,40,none\n",
    )
    hints = read_hints_csv(path, NAMES)
    assert hints == [Hint(0, 5), Hint(1, 60), Hint(1, 61), Hint(None, 40)]
    assert [h.line for h in hints] == [3, 5, 6, 7]
    assert [h.kind for h in hints] == ["here", "here", "here", "none"]


def test_write_then_read_round_trip(tmp_path):
    hints = [Hint(0, 2), Hint(1, 70), Hint(None, 40)]
    write_hints_csv(tmp_path / "h.csv", hints, NAMES)
    assert read_hints_csv(tmp_path / "h.csv", NAMES) == hints


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "empty hints file"),
        ("part,full_vertex,kind\n", "a header but no hints"),
        ("part,vertex,kind\narm,0,here\n", "line 1: the header must be exactly"),
        ("part,full_vertex,kind\narm,0\n", "line 2: expected 3 values"),
        ("part,full_vertex,kind\narm,x,here\n", "line 2: full_vertex must be a 0-based"),
        ("part,full_vertex,kind\narm,0,maybe\n", "line 2: kind must be 'here'"),
        ("part,full_vertex,kind\narm,0,here\narm,1,none\n", "line 3: a 'none' row"),
        ("part,full_vertex,kind\n,0,here\n", "line 2: a 'here' row needs the part"),
        ("part,full_vertex,kind\narm,0,here\nhand,2,here\n", "line 3: unknown part 'hand'"),
    ],
)
def test_malformed_csv_names_file_and_line(tmp_path, text, message):
    path = _csv(tmp_path, text)
    with pytest.raises(HintError) as err:
        read_hints_csv(path, NAMES)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value)
    assert isinstance(err.value, InputError)


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(HintError, match="hints file not found"):
        read_hints_csv(tmp_path / "nope.csv", NAMES)
    path = tmp_path / "bin.csv"
    path.write_bytes(b"\xff\xfe\x00\x81")
    with pytest.raises(HintError, match="not a text"):
        read_hints_csv(path, NAMES)


# ---- checks against the meshes ---------------------------------------------------------------


@pytest.mark.parametrize(
    "hints, message",
    [
        ([(2, 0, "here")], "hint 1: unknown part 2; there are 2 parts"),
        ([(0, 81, "here")], "full vertex 81 is out of range; 'grid' has 81 vertices"),
        ([(None, -1, "none")], "full vertex -1 is out of range"),
        ([(0, 3, "here"), (1, 3, "here")], "full vertex 3 is marked 'here' for part 'arm'"),
        ([(0, 3, "here"), (None, 3, "none")], "is marked 'here' for part 'arm' (hint 1) and no"),
        ([(None, 3, "here")], "hint 1: a 'here' hint needs a part"),
        ([(0, 3, "there")], "hint 1: kind must be 'here'"),
        ([(0, 3)], "hint 1: expected (part, full_vertex, kind)"),
        ([{"part": 0}], "hint 1: missing key 'full_vertex'"),
    ],
)
def test_bad_hints_are_named(hints, message):
    full, parts = _parts()
    with pytest.raises(HintError) as err:
        check_hints(hints, full, parts, source="my.csv")
    assert str(err.value).startswith("my.csv: ") and message in str(err.value)


def test_a_hint_larger_than_its_part_is_refused():
    full, parts = _parts()
    everything = [(0, v, "here") for v in range(full.n_vertices)]
    with pytest.raises(HintError, match="the hint of part 'arm' covers .* brush a smaller"):
        check_hints(everything, full, parts)


def test_a_hint_against_a_pin_of_another_part_is_refused():
    full, parts = _parts()
    with pytest.raises(HintError, match="marked 'here' for part 'arm' but a pin puts part 'leg'"):
        check_hints([(0, 7, "here")], full, parts, pins=[Pin(1, 0, 7)])
    assert check_hints([(0, 7, "here")], full, parts, pins=[Pin(0, 0, 7)]) == [Hint(0, 7)]


def test_file_rows_are_named_by_their_line(tmp_path):
    full, parts = _parts()
    path = _csv(tmp_path, "part,full_vertex,kind\narm,1,here\n# c\nleg,1,here\n")
    with pytest.raises(HintError, match=r"hints.csv: line 4 \(full vertex 1.*\(line 2\)"):
        check_hints(read_hints_csv(path, NAMES), full, parts, source=str(path))


def test_repeats_are_dropped_and_dicts_accepted():
    full, parts = _parts()
    got = check_hints(
        [(0, 3, "here"), {"part": 0, "full_vertex": 3}, {"full_vertex": 9, "kind": "none"}],
        full,
        parts,
    )
    assert got == [Hint(0, 3), Hint(None, 9)]
    assert check_hints(None, full, parts) == [] and check_hints([], full, parts) == []


def test_hint_set_masks_file_order_and_mapping():
    full, parts = _parts()
    hs = HintSet.from_hints([Hint(0, 3), Hint(1, 70), Hint(None, 40)], full, 2)
    assert hs.here.shape == (2, 81) and hs.here[0, 3] and hs.here[1, 70] and hs.none[40]
    assert hs.count == 3 and hs.has(0) and hs.has(1)
    assert HintSet.from_hints(hs.to_hints(full), full, 2).here.tolist() == hs.here.tolist()
    # two vertices collapsing onto one: the first part keeps it, "no part" comes last
    merged = hs.mapped(np.where(np.arange(81) == 70, 3, np.arange(81)) // 1, 81)
    assert merged.here[0, 3] and not merged.here[1].any() and merged.none[40]
    masks = hs.impose(np.ones((2, 81), dtype=bool))
    assert masks[0, 3] and not masks[1, 3] and not masks[:, 40].any()


def test_hints_report_names_parts():
    full, parts = _parts()
    hints = [Hint(1, 4), Hint(1, 2), Hint(None, 9)]
    assert hints_report(hints, parts) == {
        "here": [{"part": "leg", "full_vertices": [2, 4]}],
        "none": [9],
    }


# ---- the z-step penalty ------------------------------------------------------------------------


def test_penalty_is_area_normalised_and_its_gradient_is_exact():
    full, parts = _parts()
    hs = HintSet.from_hints([Hint(0, 3), Hint(0, 4), Hint(1, 70), Hint(None, 40)], full, 2)
    seg = SegmentationTerms(full, np.array([p.area for p in parts]))
    pen = HintPenalty(hs, full, 10.0, seg)
    rng = np.random.default_rng(0)
    Z = rng.normal(size=(3, full.n_vertices))
    e, g, terms = pen.energy_and_grad(Z)
    e0, _, _ = seg.energy_and_grad(Z)
    assert e == pytest.approx(e0 + 10.0 * terms["hints"])
    d = rng.normal(size=Z.shape)
    h = 1e-6
    fd = (pen.energy_and_grad(Z + h * d)[0] - pen.energy_and_grad(Z - h * d)[0]) / (2 * h)
    assert float(np.sum(g * d)) == pytest.approx(fd, rel=1e-5)
    # the same hints on the shape scaled by 10: the same penalty (a share of the area)
    big = full.scaled(10.0)
    pen_big = HintPenalty(hs, big, 10.0, SegmentationTerms(big, 100 * seg.part_areas))
    assert pen_big.energy_and_grad(Z)[2]["hints"] == pytest.approx(terms["hints"], rel=1e-9)
    # satisfied hints cost (almost) nothing
    good = np.full(Z.shape, -4.0)
    good[1, [3, 4]] = good[2, 70] = good[0, 40] = 4.0
    assert pen.energy_and_grad(good)[2]["hints"] < 1e-4 * terms["hints"]


# ---- hints steer the match ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def symmetric_problem():
    """The bottom half of a capsule (mirror symmetric top/bottom): without hints the match
    lands mostly on the top half (as in test_pins)."""
    full = capsule()
    part, ids = full.submesh(full.vertices[:, 2] < -0.2, name="bottom")
    return full, part, np.asarray(ids)


def _flipped_error_iou(full, gt, res):
    """Share mapped to the wrong half, mean error along the axis, vertex-set IoU.

    The capsule is also symmetric under rotations about its axis: no region hint (and no
    intrinsic descriptor) can fix that rotation, which floating-point rounding picks (it
    differs between BLAS kernels). The error is therefore measured along the axis (``z``),
    the coordinate the top/bottom symmetry a hint resolves acts on."""
    v = full.vertices
    p2p = res.p2p[0]
    flipped = float(np.mean(np.sign(v[p2p, 2]) != np.sign(v[gt, 2])))
    error = float(np.abs(v[p2p, 2] - v[gt, 2]).mean())
    # vertex-set IoU: the capsule's long band triangles give its rim vertices most of the
    # area, so an area-weighted IoU says little here
    truth = gt_region(full, gt, rings=0)
    pred = res.parts[0].eta > 0.5
    iou = np.count_nonzero(pred & truth) / np.count_nonzero(pred | truth)
    return flipped, error, float(iou)


def test_unhinted_symmetric_problem_goes_wrong(symmetric_problem):
    full, part, gt = symmetric_problem
    res = match(full, [part], fast_test_config())
    flipped, error, iou = _flipped_error_iou(full, gt, res)
    assert flipped > 0.5 and error > 1.5 and iou < 0.4  # measured 0.84, 1.97, 0.28
    assert res.hints == []


def test_one_brush_stroke_fixes_the_symmetric_problem(symmetric_problem):
    full, part, gt = symmetric_problem
    hints = simulate_hints(full, [part], [gt], strokes=1)
    assert 10 < len(hints) < part.n_vertices // 4  # a dab, not the whole region
    res = match(full, [part], fast_test_config(), hints=hints)
    flipped, error, iou = _flipped_error_iou(full, gt, res)
    assert flipped < 0.05 and error < 0.3 and iou > 0.75  # measured 0.00, 0.10-0.18, 0.86
    hinted = full.from_file_index(np.array([h.full_vertex for h in hints]))
    assert np.all(res.parts[0].eta[hinted] > 0.5)
    assert res.hints == hints
    assert res.energies and all("hints" in e for e in res.energies)


def test_no_part_hint_keeps_every_region_off(symmetric_problem):
    full, part, gt = symmetric_problem
    top = full.vertices[:, 2] > 0.5  # where the unhinted match goes
    hints = [Hint(None, int(v)) for v in full.to_file_index(np.flatnonzero(top))]
    res = match(full, [part], fast_test_config(), hints=hints)
    assert not np.any(res.labels[top])  # null there
    assert np.all(res.parts[0].eta[top] < 0.5)
    assert not np.any(top[res.p2p[0]])  # and no vertex maps there
    flipped, _, _ = _flipped_error_iou(full, gt, res)
    assert flipped < 0.05


def test_match_refuses_bad_hints_before_any_work(monkeypatch):
    import spfc_core.solver as solver

    full = capsule()
    part, _ = full.submesh(full.vertices[:, 2] < -0.2, name="bottom")
    monkeypatch.setattr(solver, "solve", lambda *a, **k: pytest.fail("solved with bad hints"))
    with pytest.raises(HintError, match="unknown part 3"):
        match(full, [part], fast_test_config(), hints=[(3, 0, "here")])


def test_working_resolution_carries_hints():
    full = capsule(count=40)  # ~1600 vertices, solved on 1000
    part, ids = full.submesh(full.vertices[:, 2] < -0.2, name="bottom")
    gt = np.asarray(ids)
    cfg = fast_test_config()
    cfg.working_vertices = 1000
    hints = simulate_hints(full, [part], [gt], strokes=1)
    res = match(full, [part], cfg, hints=hints)
    assert res.working_resolution is not None
    assert res.parts[0].eta.shape == (full.n_vertices,)
    flipped, _, _ = _flipped_error_iou(full, gt, res)
    assert flipped < 0.05


# ---- report.json and the CLI -------------------------------------------------------------------


def test_cli_match_with_hints_writes_them_to_the_report(tmp_path):
    full, parts, gts = write_capsule_problem(tmp_path / "data", 0.5, 0)
    name = load_mesh(parts[0]).name
    gt_map = np.loadtxt(gts[0], dtype=np.int64)
    csv_path = _csv(
        tmp_path, f"part,full_vertex,kind\n{name},{gt_map[0]},here\n{name},{gt_map[5]},here\n"
    )
    out = tmp_path / "out"
    argv = ["match", str(full), *map(str, parts), "-o", str(out), "--quiet", "--hints"]
    argv += [str(csv_path), "--config", str(fast_config_file(tmp_path))]
    assert cli.main(argv) == 0
    report = json.loads((out / "report.json").read_text())
    assert report["hints"] == {
        "here": [{"part": name, "full_vertices": sorted({int(gt_map[0]), int(gt_map[5])})}],
        "none": [],
    }
    assert report["inputs"]["hints"] == str(csv_path)


def test_cli_bad_hints_exit_2_with_file_and_line(tmp_path, capsys):
    full, parts, _ = write_capsule_problem(tmp_path / "data", 0.5, 0)
    csv_path = _csv(tmp_path, "part,full_vertex,kind\n,99999,none\n")
    argv = ["match", str(full), *map(str, parts), "-o", str(tmp_path / "o"), "--hints"]
    assert cli.main([*argv, str(csv_path)]) == 2
    err = capsys.readouterr().err
    assert f"{csv_path}: line 2 (full vertex 99999, no part here): full vertex 99999 is out" in err
    assert "Traceback" not in err and not (tmp_path / "o").exists()


def test_cli_match_help_describes_the_format(capsys):
    with pytest.raises(SystemExit):
        cli.main(["match", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "part,full_vertex,kind" in out


def test_report_without_hints_is_empty(tmp_path):
    full, parts, _ = write_capsule_problem(tmp_path / "data", 0.5, 0)
    out = tmp_path / "out"
    argv = ["match", str(full), *map(str, parts), "-o", str(out), "--quiet"]
    assert cli.main([*argv, "--config", str(fast_config_file(tmp_path))]) == 0
    assert json.loads((out / "report.json").read_text())["hints"] == {"here": [], "none": []}


def test_simulated_hints_lie_in_the_true_regions(symmetric_problem):
    full, part, gt = symmetric_problem
    hints = simulate_hints(full, [part], [gt], strokes=3)
    region = np.zeros(full.n_vertices, dtype=bool)
    region[gt] = True
    assert all(h.part == 0 and region[full.file_to_vertex[h.full_vertex]] for h in hints)
    assert len(hints) > len(simulate_hints(full, [part], [gt], strokes=1))


def test_bench_hints_rows_and_summary(tmp_path):
    data = tmp_path / "data"
    full, parts, gts = write_capsule_problem(data, 0.4, 0, tag="a")
    rel = lambda ps: ";".join(p.name for p in ps)  # noqa: E731
    csv_path = data / "pairs.csv"
    csv_path.write_text(f"name,full,parts,gts,format\na,{full.name},{rel(parts)},{rel(gts)},map\n")
    out = tmp_path / "bench"
    argv = ["bench", "pairs", "--root", str(csv_path), "-o", str(out), "--quiet", "--hints", "2"]
    assert cli.main([*argv, "--config", str(fast_config_file(tmp_path))]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["hints"] == 2 and summary["pins"] == 0
    assert summary["problems"][0]["n_hint_vertices"] > 0
    # another N into the same folder is another run: refused
    argv[-1] = "1"
    assert cli.main([*argv, "--config", str(fast_config_file(tmp_path))]) == 2
