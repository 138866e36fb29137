"""Correspondence files: export_result, segmentation PLY, evaluation, atomic writes."""

from __future__ import annotations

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
        export_result(out, full, parts, _fake_result(full, parts, gts, noise=30), gts)
    after = {p.name: p.read_bytes() for p in out.iterdir()}
    assert after == before, "a failed export changed existing files"
    assert read_segmentation_ply(files["segmentation"])[2].shape == (full.n_vertices,)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_interrupt_while_moving_files_restores_old_ones(tmp_path, monkeypatch):
    full, parts, gts = _problem(tmp_path)
    out = tmp_path / "out"
    export_result(out, full, parts, _fake_result(full, parts, gts), gts)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real_replace = os.replace
    calls = {"n": 0}

    def flaky_replace(a, b):
        calls["n"] += 1
        if calls["n"] == 8:  # 5 old files backed up, 2 new ones moved in, then Ctrl-C
            raise KeyboardInterrupt
        return real_replace(a, b)

    monkeypatch.setattr(ex.os, "replace", flaky_replace)
    # writes inside the staging folder also use os.replace: count only _commit's calls
    staged = {"on": False}
    real_commit = ex._commit

    def commit(staging, o, names):
        calls["n"] = 0
        staged["on"] = True
        return real_commit(staging, o, names)

    monkeypatch.setattr(ex, "_commit", commit)
    with pytest.raises(KeyboardInterrupt):
        export_result(out, full, parts, _fake_result(full, parts, gts, noise=30), gts)
    assert staged["on"]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_new_outdir_removed_when_export_fails(tmp_path, monkeypatch):
    full, parts, gts = _problem(tmp_path)

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(ex, "atomic_write_json", boom)
    with pytest.raises(KeyboardInterrupt):
        export_result(tmp_path / "new", full, parts, _fake_result(full, parts, gts))
    assert not (tmp_path / "new").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".new")]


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

    stems = ex.part_file_stems([P("a b"), P("a b"), P("report"), P("../x")])
    assert stems == ["a_b", "a_b_2", "report_2", "x"]
