"""Correspondence files: export_result, segmentation PLY, evaluation, atomic writes."""

from __future__ import annotations

import dataclasses
import json
import os
import warnings

import numpy as np
import pytest
import trimesh

from spfc_core import MeshError, MeshWarning, load_mesh
from spfc_core import export as ex
from spfc_core.config import MatchConfig
from spfc_core.datasets import load_ground_truth, read_map
from spfc_core.errors import InputError
from spfc_core.evaluate import evaluate_result
from spfc_core.export import (
    export_result,
    read_result,
    read_segmentation_ply,
    write_segmentation_ply,
)
from spfc_core.pipeline import MatchResult, PartResult

from .meshgen import icosphere, write_off


def _problem(tmp_path, with_unreferenced: bool = True):
    """A full icosphere, two hemispheres as parts (loaded from files), a fake result."""
    sphere = icosphere(2)
    full_path = tmp_path / "full.off"
    write_off(full_path, sphere.vertices, sphere.faces)
    full = load_mesh(full_path)
    z = full.vertices[:, 2]
    parts, gts = [], []
    for i, mask in enumerate([z > 0.05, z < -0.05], start=1):
        sub, kept = full.submesh(mask, name=f"half_{i}")
        verts, faces = sub.vertices, sub.faces
        if with_unreferenced and i == 1:  # an unreferenced vertex at file row 0
            verts = np.vstack([[9.0, 9.0, 9.0], verts])
            faces = faces + 1
        path = tmp_path / f"half_{i}.off"
        write_off(path, verts, faces)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MeshWarning)
            parts.append(load_mesh(path))
        gts.append(kept.astype(np.int64))
    return full, parts, gts


def _fake_result(full, parts, gts, noise: int = 0, k: int = 6) -> MatchResult:
    rng = np.random.default_rng(0)
    prs, etas = [], [np.ones(full.n_vertices, np.float32)]
    for part, gt in zip(parts, gts, strict=True):
        p2p = gt.copy()
        if noise:
            idx = rng.choice(len(p2p), noise, replace=False)
            p2p[idx] = rng.integers(0, full.n_vertices, noise)
        eta = np.zeros(full.n_vertices, np.float32)
        eta[gt] = 1.0
        etas[0][gt] = 0.0
        etas.append(eta)
        prs.append(
            PartResult(
                name=part.name,
                p2p=p2p,
                p2p_solver=p2p.copy(),
                eta=eta,
                C=np.eye(k),
                Q=np.eye(k)[:, :4],
                r=4,
            )
        )
    eta_all = np.vstack(etas)
    return MatchResult(
        parts=prs,
        eta_null=eta_all[0],
        labels=np.argmax(eta_all, 0),
        timings={"solver": 1.0, "refine": 0.5, "total": 1.5},
        config=MatchConfig(),
        scale=1.0,
    )


def test_export_writes_every_file_and_they_parse(tmp_path):
    full, parts, gts = _problem(tmp_path)
    res = _fake_result(full, parts, gts, noise=5)
    out = tmp_path / "out"
    files = export_result(out, full, parts, res, gts, report_extra={"command": "test"})
    assert set(files) == {"map_1", "map_2", "result", "segmentation", "report"}
    assert all(p.is_file() for p in files.values())
    assert files["map_1"].name == "half_1.map"
    # .map: one row per *file* vertex, full file indices; -1 for the unreferenced vertex.
    raw = read_map(files["map_1"])
    assert len(raw) == parts[0].n_vertices + 1 and raw[0] == -1
    np.testing.assert_array_equal(raw[parts[0].vertex_ids], full.to_file_index(res.parts[0].p2p))
    gt_back = load_ground_truth(files["map_1"], full, parts[0])
    np.testing.assert_array_equal(gt_back.vertex_map, res.parts[0].p2p)
    # result.npz
    arr = read_result(files["result"])
    assert arr["part_names"] == ["half_1", "half_2"]
    np.testing.assert_array_equal(arr["p2p"][1], res.parts[1].p2p)
    np.testing.assert_array_equal(arr["labels"], res.labels)
    assert arr["eta"].shape == (3, full.n_vertices) and arr["C"][0].shape == (6, 6)
    # segmentation.ply: our reader, trimesh, and the package's mesh loader
    v, f, lab, col = read_segmentation_ply(files["segmentation"])
    np.testing.assert_allclose(v, full.vertices, atol=1e-6)
    np.testing.assert_array_equal(f, full.faces)
    np.testing.assert_array_equal(lab, res.labels)
    np.testing.assert_array_equal(col, ex.label_colors(res.labels))
    tm = trimesh.load(files["segmentation"], process=False)
    assert tm.vertices.shape == (full.n_vertices, 3) and tm.faces.shape == (full.n_faces, 3)
    raw_ply = tm.metadata["_ply_raw"]["vertex"]["data"]
    np.testing.assert_array_equal(raw_ply["label"], res.labels)
    assert load_mesh(files["segmentation"]).n_vertices == full.n_vertices
    # report.json: strict JSON with parameters, versions, timings, evaluation
    rep = json.loads(files["report"].read_text())
    assert rep["parameters"] == MatchConfig().to_dict()
    assert {"numpy", "scipy", "spfc", "python", "platform"} <= set(rep["versions"])
    assert rep["timings"]["total"] == 1.5 and rep["command"] == "test"
    ev = rep["evaluation"]
    assert [p["name"] for p in ev["parts"]] == ["half_1", "half_2"]
    assert ev["parts"][1]["iou"] == pytest.approx(1.0)
    assert 0 < ev["parts"][0]["mean_geodesic_error"] < 0.5
    assert not list(tmp_path.glob(".out.export.*")), "staging folder left behind"
    assert oct(files["report"].stat().st_mode & 0o777) != oct(0o600)


def test_evaluate_result_perfect_and_noisy(tmp_path):
    full, parts, gts = _problem(tmp_path, with_unreferenced=False)
    ev = evaluate_result(full, parts, _fake_result(full, parts, gts), gts)
    for row in ev["parts"]:
        assert row["mean_geodesic_error"] == 0.0
        assert row["frac_below_0.05"] == 1.0 and row["frac_below_0.075"] == 1.0
        assert row["iou"] == pytest.approx(1.0)
    assert ev["all"]["mean_iou"] == pytest.approx(1.0)
    assert len(ev["all"]["curve"]) == len(ev["thresholds"])
    noisy = evaluate_result(
        full, parts, _fake_result(full, parts, gts, noise=20), gts, gts_sym=[gts[0], None]
    )
    assert noisy["parts"][0]["mean_geodesic_error"] > 0
    assert noisy["parts"][0]["symmetric_mean_geodesic_error"] == pytest.approx(
        noisy["parts"][0]["mean_geodesic_error"]
    )
    with pytest.raises(InputError, match="2 parts"):
        evaluate_result(full, parts, _fake_result(full, parts, gts), gts[:1])


def test_failed_export_keeps_old_files(tmp_path, monkeypatch):
    full, parts, gts = _problem(tmp_path)
    out = tmp_path / "out"
    files = export_result(out, full, parts, _fake_result(full, parts, gts), gts)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def half_then_fail(path, full, labels, colors=None):
        def writer(fh):
            fh.write(b"ply\nformat binary_little_endian 1.0\n")  # half a file ...
            raise OSError("disk full")  # ... then the writer fails

        ex.atomic_write_bytes(path, writer)

    monkeypatch.setattr(ex, "write_segmentation_ply", half_then_fail)
    with pytest.raises(OSError, match="disk full"):
        export_result(
            out, full, parts, _fake_result(full, parts, gts, noise=30), gts, overwrite=True
        )
    after = {p.name: p.read_bytes() for p in out.iterdir()}
    assert after == before, "a failed export changed existing files"
    assert read_segmentation_ply(files["segmentation"])[2].shape == (full.n_vertices,)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


@pytest.mark.parametrize("interrupted_rename", [1, 2])
def test_interrupt_while_swapping_folders_restores_old_run(
    tmp_path, monkeypatch, interrupted_rename
):
    full, parts, gts = _problem(tmp_path)
    out = tmp_path / "out"
    export_result(out, full, parts, _fake_result(full, parts, gts), gts)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real_rename = os.rename
    calls = {"n": 0}

    def flaky_rename(a, b):
        calls["n"] += 1
        if calls["n"] == interrupted_rename:  # 1: old run aside, 2: new run into place
            raise KeyboardInterrupt
        return real_rename(a, b)

    monkeypatch.setattr(ex.os, "rename", flaky_rename)
    with pytest.raises(KeyboardInterrupt):
        export_result(
            out, full, parts, _fake_result(full, parts, gts, noise=30), gts, overwrite=True
        )
    assert calls["n"] >= interrupted_rename
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def _renamed(parts, names):
    return [dataclasses.replace(p, name=n) for p, n in zip(parts, names, strict=True)]


def test_folder_with_earlier_run_refused_unless_overwrite_then_replaced_whole(tmp_path):
    full, parts, gts = _problem(tmp_path)
    out = tmp_path / "out"
    export_result(out, full, parts, _fake_result(full, parts, gts), gts)
    assert ex.holds_run(out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    new_parts = _renamed(parts, ["left", "right"])
    with pytest.raises(InputError, match=r"out: holds an earlier spfc run .*--overwrite"):
        export_result(out, full, new_parts, _fake_result(full, parts, gts))
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    export_result(out, full, new_parts, _fake_result(full, parts, gts), overwrite=True)
    # one consistent run: the old half_*.map files are gone with the old run
    assert {p.name for p in out.iterdir()} == {
        "left.map",
        "right.map",
        "result.npz",
        "segmentation.ply",
        "report.json",
    }
    assert "evaluation" not in json.loads((out / "report.json").read_text())
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_folder_with_other_files_refused_even_with_overwrite(tmp_path):
    full, parts, gts = _problem(tmp_path)
    res = _fake_result(full, parts, gts)
    for content in ("notes.txt", "report.json"):
        out = tmp_path / f"out_{content}"
        out.mkdir()
        (out / content).write_text("my own work")
        for overwrite in (False, True):
            with pytest.raises(InputError, match=f"is not an spfc run folder .*{content}"):
                export_result(out, full, parts, res, overwrite=overwrite)
        assert [p.name for p in out.iterdir()] == [content]
        assert (out / content).read_text() == "my own work"
    # an earlier run plus a file the user added is not replaced either
    out = tmp_path / "run"
    export_result(out, full, parts, res)
    (out / "notes.txt").write_text("keep me")
    with pytest.raises(InputError, match="notes.txt"):
        export_result(out, full, parts, res, overwrite=True)
    assert (out / "notes.txt").read_text() == "keep me"


def test_empty_existing_folder_and_new_parents_are_fine(tmp_path):
    full, parts, gts = _problem(tmp_path)
    res = _fake_result(full, parts, gts)
    (tmp_path / "empty").mkdir()
    export_result(tmp_path / "empty", full, parts, res)
    assert ex.holds_run(tmp_path / "empty")
    export_result(tmp_path / "a" / "b" / "c", full, parts, res)
    assert ex.holds_run(tmp_path / "a" / "b" / "c")
    # a plain folder's mode (0777 & ~umask), not mkdtemp's 0700
    mode = (tmp_path / "a" / "b" / "c").stat().st_mode & 0o777
    assert mode == 0o777 & ~ex._umask()


def test_new_outdir_removed_when_export_fails(tmp_path, monkeypatch):
    full, parts, gts = _problem(tmp_path)

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(ex, "atomic_write_json", boom)
    with pytest.raises(KeyboardInterrupt):
        export_result(tmp_path / "new", full, parts, _fake_result(full, parts, gts))
    assert not (tmp_path / "new").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".new")]
    with pytest.raises(KeyboardInterrupt):
        export_result(tmp_path / "p" / "q" / "new", full, parts, _fake_result(full, parts, gts))
    assert not (tmp_path / "p").exists(), "parents created for a failed export were left"


def test_export_rejects_mismatched_inputs(tmp_path):
    full, parts, gts = _problem(tmp_path)
    res = _fake_result(full, parts, gts)
    with pytest.raises(InputError, match="1 parts given but the result has 2"):
        export_result(tmp_path / "o", full, parts[:1], res)
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        export_result(tmp_path / "file", full, parts, res)
    assert not (tmp_path / "o").exists()


def test_segmentation_ply_ascii_palette_and_errors(tmp_path):
    full = icosphere(1)
    labels = np.arange(full.n_vertices) % 3
    path = tmp_path / "seg.ply"
    write_segmentation_ply(path, full, labels, colors=[[0, 0, 0], [1.0, 0, 0], [0, 0, 1.0]])
    _, _, lab, col = read_segmentation_ply(path)
    np.testing.assert_array_equal(lab, labels)
    assert col[labels == 1].tolist()[0] == [255, 0, 0]
    per_vertex = np.tile(np.array([[1, 2, 3]], np.uint8), (full.n_vertices, 1))
    write_segmentation_ply(path, full, labels, colors=per_vertex)
    assert (read_segmentation_ply(path)[3] == per_vertex).all()
    # an ASCII PLY with the same properties (e.g. re-saved by MeshLab)
    lines = [
        "ply",
        "format ascii 1.0",
        f"element vertex {full.n_vertices}",
        "property float x",
        "property float y",
        "property float z",
        "property int label",
        "property uchar red",
        "property uchar green",
        "property uchar blue",
        f"element face {full.n_faces}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    lines += [
        f"{x} {y} {z} {int(q)} 1 2 3" for (x, y, z), q in zip(full.vertices, labels, strict=True)
    ]
    lines += [f"3 {a} {b} {c}" for a, b, c in full.faces]
    (tmp_path / "a.ply").write_text("\n".join(lines) + "\n")
    v, f, lab, _ = read_segmentation_ply(tmp_path / "a.ply")
    np.testing.assert_array_equal(lab, labels)
    np.testing.assert_array_equal(f, full.faces)
    # errors name the file
    (tmp_path / "bad.ply").write_bytes(b"not a ply")
    with pytest.raises(MeshError, match="bad.ply: not a PLY"):
        read_segmentation_ply(tmp_path / "bad.ply")
    (tmp_path / "trunc.ply").write_bytes(path.read_bytes()[:-50])
    with pytest.raises(MeshError, match="trunc.ply"):
        read_segmentation_ply(tmp_path / "trunc.ply")
    with pytest.raises(MeshError, match="missing.ply"):
        read_segmentation_ply(tmp_path / "missing.ply")
    with pytest.raises(InputError, match="labels"):
        write_segmentation_ply(path, full, labels[:-1])


def test_part_file_stems_unique_and_safe():
    class P:
        def __init__(self, name):
            self.name = name

    names = ["a b", "a b", "report", "../x", "部分 1", "Part", "part", "a\x00b\nc", "CON", " . "]
    stems = ex.part_file_stems([P(n) for n in names])
    assert stems == [
        "a b",
        "a b_2",
        "report_2",
        "_x",
        "部分 1",
        "Part",
        "part_2",
        "a_b_c",
        "CON_",
        "part_3",
    ]
    long = ex.safe_file_stem("é" * 300)
    assert len(long.encode("utf-8")) <= 200 and set(long) == {"é"}


def test_unicode_part_name_kept_in_map_file_name(tmp_path):
    full, parts, gts = _problem(tmp_path)
    src = tmp_path / "部分 1.off"
    write_off(src, parts[0].vertices, parts[0].faces)
    unicode_part = load_mesh(src)
    assert unicode_part.name == "部分 1"
    files = export_result(
        tmp_path / "out", full, [unicode_part, parts[1]], _fake_result(full, parts, gts)
    )
    assert files["map_1"].name == "部分 1.map" and files["map_1"].is_file()
    report = json.loads(files["report"].read_text(encoding="utf-8"))
    assert report["parts"][0]["map"] == "部分 1.map"
    assert "部分 1" in files["report"].read_text(encoding="utf-8")  # readable, not escaped


def _write_soup(path, shape):
    """``shape`` as a triangle soup file: corner ``3 f + c`` is vertex ``faces[f, c]``."""
    write_off(
        path,
        shape.vertices[shape.faces].reshape(-1, 3),
        np.arange(3 * shape.n_faces).reshape(-1, 3),
    )


def test_soup_part_and_soup_full_maps_are_per_file_vertex(tmp_path):
    full_idx, parts_idx, gts = _problem(tmp_path, with_unreferenced=False)
    _write_soup(tmp_path / "full_soup.off", full_idx)
    _write_soup(tmp_path / "half_soup.off", parts_idx[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MeshWarning)
        full = load_mesh(tmp_path / "full_soup.off")
        part = load_mesh(tmp_path / "half_soup.off")
    assert full.n_vertices == full_idx.n_vertices and part.n_vertices == parts_idx[0].n_vertices
    # the soups keep the indexed meshes' vertex order (first corners come in face order), so
    # translate the ground truth: indexed vertex -> soup vertex, by position
    pos = {tuple(np.round(v, 6)): i for i, v in enumerate(full.vertices)}
    to_full = np.array([pos[tuple(np.round(v, 6))] for v in full_idx.vertices])
    ppos = {tuple(np.round(v, 6)): i for i, v in enumerate(part.vertices)}
    to_part = np.array([ppos[tuple(np.round(v, 6))] for v in parts_idx[0].vertices])
    p2p = np.empty(part.n_vertices, np.int64)
    p2p[to_part] = to_full[gts[0]]
    res = _fake_result(full, [part, parts_idx[1]], [p2p, to_full[gts[1]]])
    files = export_result(tmp_path / "out", full, [part, parts_idx[1]], res)
    raw = read_map(files["map_1"])
    # one line per file vertex (corner) of the soup part, each with its vertex's match ...
    assert len(raw) == 3 * part.n_faces == part.n_source_vertices
    np.testing.assert_array_equal(raw, full.to_file_index(p2p)[part.file_to_vertex])
    # ... written in the full soup's file indices: the lowest corner of the matched vertex
    assert set(raw.tolist()) <= set(full.vertex_ids.tolist())
    np.testing.assert_array_equal(full.from_file_index(raw), p2p[part.file_to_vertex])
    # and it reads back as the same map
    back = load_ground_truth(files["map_1"], full, part)
    np.testing.assert_array_equal(back.vertex_map, p2p)
    # a ground truth given per file vertex that names *other* corners of the same full vertices
    other_corner = np.array(
        [np.flatnonzero(full.file_to_vertex == v).max() for v in p2p[part.file_to_vertex]]
    )
    assert (other_corner != raw).any()
    (tmp_path / "gt_corners.map").write_text("\n".join(map(str, other_corner)) + "\n")
    gt = load_ground_truth(tmp_path / "gt_corners.map", full, part)
    np.testing.assert_array_equal(gt.vertex_map, p2p)
