"""Tests of spfc_core.datasets on meshes generated in code (no benchmark data)."""

from __future__ import annotations

import gzip
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from spfc_core import GroundTruthError, InputError, MeshError, MeshWarning, Shape, load_mesh
from spfc_core.datasets import (
    FaustR,
    GroundTruth,
    Shrec16Partial,
    default_data_root,
    gt_image_region,
    load_ground_truth,
    load_vts_pair,
    make_multipart,
    piece_faces_submesh,
    read_baryc_gt,
    read_map,
    read_off_faces,
    read_vts,
    split_into_pieces,
    vts_map,
    write_baryc_gt,
    write_map,
    write_vts,
)

# --------------------------------------------------------------------------------------------
# Fixtures and helpers
# --------------------------------------------------------------------------------------------


def _sphere() -> Shape:
    tm = trimesh.creation.icosphere(subdivisions=4)  # 2562 vertices, 5120 faces
    return Shape.from_arrays(tm.vertices, tm.faces, name="sphere")


def _deform(v: np.ndarray) -> np.ndarray:
    """A smooth non-rigid deformation (bend + anisotropic stretch)."""
    x, y, z = v.T
    return np.c_[1.3 * x + 0.2 * np.sin(2 * y), 0.8 * y + 0.1 * z**2, z + 0.15 * x * y]


@pytest.fixture(scope="module")
def sphere() -> Shape:
    return _sphere()


@pytest.fixture(scope="module")
def deformed(sphere: Shape) -> tuple[Shape, GroundTruth]:
    src = Shape(_deform(sphere.vertices), sphere.faces, name="deformed")
    gt = GroundTruth(np.arange(sphere.n_vertices), source="identity")
    return src, gt


def _write_off(path: Path, verts: np.ndarray, faces: np.ndarray) -> None:
    lines = ["OFF", f"{len(verts)} {len(faces)} 0"]
    lines += [f"{a:.9f} {b:.9f} {c:.9f}" for a, b, c in verts]
    lines += [f"3 {a} {b} {c}" for a, b, c in faces]
    text = "\n".join(lines) + "\n"
    if path.suffix == ".gz":
        path.write_bytes(gzip.compress(text.encode()))
    else:
        path.write_text(text)


def _grid(n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """A flat n x n vertex grid triangulated into 2 (n-1)^2 faces."""
    xs, ys = np.meshgrid(np.arange(n, dtype=float), np.arange(n, dtype=float))
    verts = np.c_[xs.ravel(), ys.ravel(), 0.1 * np.sin(xs.ravel()) * np.cos(ys.ravel())]
    faces = []
    for i in range(n - 1):
        for j in range(n - 1):
            a, b, c, d = i * n + j, i * n + j + 1, (i + 1) * n + j, (i + 1) * n + j + 1
            faces += [(a, b, d), (a, d, c)]
    return verts, np.array(faces)


# --------------------------------------------------------------------------------------------
# Round trips
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".map", ".map.gz"])
def test_map_round_trip(tmp_path: Path, suffix: str) -> None:
    m = np.array([3, -1, 0, 7, 7, -1], dtype=np.int64)
    p = tmp_path / f"x{suffix}"
    write_map(p, m)
    back = read_map(p, n_part=6, n_full=8)
    assert back.dtype == np.int64
    np.testing.assert_array_equal(back, m)
    if suffix.endswith(".gz"):
        assert p.read_bytes()[:2] == b"\x1f\x8b"
    else:
        assert p.read_text().splitlines() == [str(x) for x in m]


def test_write_map_is_atomic_and_overwrites(tmp_path: Path) -> None:
    p = tmp_path / "a.map"
    write_map(p, np.arange(5))
    write_map(p, np.array([4, 3]))
    np.testing.assert_array_equal(read_map(p), [4, 3])
    assert sorted(os.listdir(tmp_path)) == ["a.map"]  # no temp file left behind
    with pytest.raises(InputError):
        write_map(tmp_path / "missing_dir" / "a.map", np.arange(3))
    with pytest.raises(InputError):
        write_map(p, np.array([0.5, 1.0]))
    np.testing.assert_array_equal(read_map(p), [4, 3])  # failed write left the file intact


@pytest.mark.parametrize("suffix", [".vts", ".vts.gz"])
def test_vts_round_trip(tmp_path: Path, suffix: str) -> None:
    v = np.array([0, 5, 2, 2, 9])
    p = tmp_path / f"x{suffix}"
    write_vts(p, v)
    np.testing.assert_array_equal(read_vts(p, n_vertices=10), v)
    if suffix == ".vts":
        assert p.read_text().split() == ["1", "6", "3", "3", "10"]  # 1-based on disk


@pytest.mark.parametrize("suffix", [".baryc_gt", ".baryc_gt.gz"])
def test_baryc_round_trip(tmp_path: Path, suffix: str) -> None:
    verts, faces = _grid(5)
    full = Shape.from_arrays(verts, faces)
    rng = np.random.default_rng(0)
    tri = rng.integers(0, len(faces), 40)
    w = rng.dirichlet([1, 1, 1], 40)
    p = tmp_path / f"part{suffix}"
    write_baryc_gt(p, tri, w)
    gt = read_baryc_gt(p, full, n_part=40)
    np.testing.assert_array_equal(gt.bary_faces, tri)
    np.testing.assert_allclose(gt.bary_weights, w, atol=1e-8)
    np.testing.assert_array_equal(gt.vertex_map, faces[tri, np.argmax(w, axis=1)])
    expect = np.einsum("rk,rkd->rd", w, verts[faces[tri]])
    np.testing.assert_allclose(gt.points(full), expect, atol=1e-7)
    assert gt.coverage == 1.0


# --------------------------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------------------------

GOOD_BARYC = "1 0.2 0.3 0.5\n2 1 0 0\n"
BAD_BARYC = {
    "empty": "",
    "blank": "\n \n",
    "garbage": "hello world foo bar\n1 0.2 0.3 0.5\n",
    "truncated": "1 0.2 0.3 0.5\n2 1 0",
    "out_of_range": "1 0.2 0.3 0.5\n99 1 0 0\n",
    "zero_index": "0 0.2 0.3 0.5\n1 1 0 0\n",
    "non_integer_tri": "1.5 0.2 0.3 0.5\n1 1 0 0\n",
    "nan_weights": "1 nan 0.3 0.5\n2 1 0 0\n",
    "inf_weights": "1 inf 0.3 0.5\n2 1 0 0\n",
    "bad_sum": "1 0.9 0.9 0.9\n2 1 0 0\n",
}


@pytest.fixture(scope="module")
def grid_shape() -> Shape:
    verts, faces = _grid(4)
    return Shape.from_arrays(verts, faces)


@pytest.mark.parametrize("case", sorted(BAD_BARYC))
def test_bad_baryc_raises(tmp_path: Path, grid_shape: Shape, case: str) -> None:
    p = tmp_path / f"{case}.baryc_gt"
    p.write_text(BAD_BARYC[case])
    with pytest.raises(GroundTruthError) as exc:
        read_baryc_gt(p, grid_shape)
    assert str(p) in str(exc.value)


def test_baryc_wrong_row_count(tmp_path: Path, grid_shape: Shape) -> None:
    p = tmp_path / "x.baryc_gt"
    p.write_text(GOOD_BARYC)
    assert read_baryc_gt(p, grid_shape, n_part=2).n_part == 2
    with pytest.raises(GroundTruthError, match="2 rows but the part shape has 3"):
        read_baryc_gt(p, grid_shape, n_part=3)
    part = Shape.from_arrays(*_grid(3))
    with pytest.raises(GroundTruthError, match=r"2 rows but part .* has 9 vertices"):
        load_ground_truth(p, grid_shape, part)


def test_truncated_gzip_raises(tmp_path: Path, grid_shape: Shape) -> None:
    data = gzip.compress((GOOD_BARYC * 200).encode())
    for name, reader in [
        ("x.baryc_gt.gz", lambda q: read_baryc_gt(q, grid_shape)),
        ("x.vts.gz", read_vts),
        ("x.map.gz", read_map),
    ]:
        p = tmp_path / name
        p.write_bytes(data[: len(data) // 2])
        with pytest.raises(GroundTruthError, match="cannot read") as exc:
            reader(p)
        assert str(p) in str(exc.value)


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(GroundTruthError, match="does not exist"):
        read_vts(tmp_path / "nope.vts")
    with pytest.raises(GroundTruthError, match="directory"):
        read_map(tmp_path)


BAD_INT = {
    "empty": ("", {}),
    "garbage": ("1\nabc\n", {}),
    "two_columns": ("1\n2 3\n", {}),
    "non_integer": ("1\n2.5\n", {}),
    "nan": ("1\nnan\n", {}),
}


@pytest.mark.parametrize("case", sorted(BAD_INT))
@pytest.mark.parametrize("kind", ["vts", "map"])
def test_bad_integer_files(tmp_path: Path, case: str, kind: str) -> None:
    p = tmp_path / f"{case}.{kind}"
    p.write_text(BAD_INT[case][0])
    reader = read_vts if kind == "vts" else read_map
    with pytest.raises(GroundTruthError) as exc:
        reader(p)
    assert str(p) in str(exc.value)


def test_vts_range_checks(tmp_path: Path) -> None:
    p = tmp_path / "a.vts"
    p.write_text("1\n0\n3\n")
    with pytest.raises(GroundTruthError, match="1-based"):
        read_vts(p)
    p.write_text("1\n11\n3\n")
    with pytest.raises(GroundTruthError, match="exceeds the shape's 10 vertices") as exc:
        read_vts(p, n_vertices=10)
    assert str(p) in str(exc.value)


def test_map_range_and_row_checks(tmp_path: Path) -> None:
    p = tmp_path / "a.map"
    p.write_text("0\n-2\n1\n")
    with pytest.raises(GroundTruthError, match="< -1"):
        read_map(p)
    p.write_text("0\n5\n1\n")
    with pytest.raises(GroundTruthError, match=r"outside \[-1, 4\]") as exc:
        read_map(p, n_full=5)
    assert str(p) in str(exc.value)
    with pytest.raises(GroundTruthError, match="3 rows but the part shape has 4"):
        read_map(p, n_part=4)


# --------------------------------------------------------------------------------------------
# File indices: duplicate faces and removed vertices
# --------------------------------------------------------------------------------------------


def test_baryc_with_duplicate_face_and_removed_vertex(tmp_path: Path) -> None:
    """The file's face list has a duplicate (reversed) face and an unreferenced vertex.

    The loader drops both, so naive indexing of ``full.faces`` by the file's triangle numbers
    would be shifted by one after the duplicate, and file vertex numbers by one after the
    unreferenced vertex.
    """
    verts, faces = _grid(5)
    verts_file = np.r_[[[50.0, 50.0, 50.0]], verts]  # file vertex 0 is unreferenced
    faces_file = faces + 1
    faces_file = np.r_[faces_file[:3], faces_file[2:3, ::-1], faces_file[3:]]  # dup of face 2
    off = tmp_path / "full.off"
    _write_off(off, verts_file, faces_file)
    with pytest.warns(MeshWarning):
        full = load_mesh(off)
    assert full.n_faces == len(faces_file) - 1 and full.n_vertices == len(verts)
    np.testing.assert_array_equal(read_off_faces(off), faces_file)

    rng = np.random.default_rng(1)
    tri = rng.integers(0, len(faces_file), 60)
    tri[:3] = [2, 3, len(faces_file) - 1]  # the original, its duplicate, the last face
    w = rng.dirichlet([1, 1, 1], 60)
    gt_path = tmp_path / "part.baryc_gt"
    write_baryc_gt(gt_path, tri, w)
    gt = read_baryc_gt(gt_path, full, n_part=60)

    # Expected from the FILE's face list and vertex numbering.
    fv_file = faces_file[tri]
    expect_vid_file = fv_file[np.arange(60), np.argmax(w, axis=1)]
    np.testing.assert_array_equal(full.to_file_index(gt.vertex_map), expect_vid_file)
    expect_pts = np.einsum("rk,rkd->rd", w, verts_file[fv_file])
    np.testing.assert_allclose(gt.points(full), expect_pts, atol=1e-7)
    assert (gt.bary_faces >= 0).all() and gt.bary_faces.max() < full.n_faces
    # the duplicate row refers to the same loaded face as the original
    assert gt.bary_faces[0] == gt.bary_faces[1]

    # Through load_ground_truth with a part that itself has an unreferenced vertex.
    pverts, pfaces = _grid(4)
    n_pfile = 60
    pv_file = np.r_[pverts, rng.normal(size=(n_pfile - len(pverts), 3))]  # trailing unused
    part_off = tmp_path / "part.off.gz"
    _write_off(part_off, pv_file, pfaces)
    with pytest.warns(MeshWarning):
        part = load_mesh(part_off)
    assert part.n_vertices == len(pverts)
    gt2 = load_ground_truth(gt_path, full, part)
    assert gt2.n_part == part.n_vertices
    np.testing.assert_array_equal(gt2.vertex_map, gt.vertex_map[part.vertex_ids])
    # the file's face list can also be passed explicitly (e.g. cached by a dataset)
    gt3 = read_baryc_gt(gt_path, full, full_faces=faces_file)
    np.testing.assert_array_equal(gt3.vertex_map, gt.vertex_map)


def test_map_file_indices_converted(tmp_path: Path) -> None:
    verts, faces = _grid(4)
    full_off = tmp_path / "full.off"
    _write_off(full_off, np.r_[[[9.0, 9, 9]], verts], faces + 1)  # vertex 0 unreferenced
    part_off = tmp_path / "part.off"
    _write_off(part_off, verts, faces)
    with pytest.warns(MeshWarning):
        full = load_mesh(full_off)
    part = load_mesh(part_off)
    file_map = np.arange(part.n_vertices) + 1  # identity in file indices of the full file
    file_map[3] = -1
    p = tmp_path / "gt.map"
    write_map(p, file_map)
    gt = load_ground_truth(p, full, part)
    expect = np.arange(part.n_vertices)
    expect[3] = -1
    np.testing.assert_array_equal(gt.vertex_map, expect)
    assert gt.coverage == pytest.approx(1 - 1 / part.n_vertices)


def test_load_ground_truth_dispatch_errors(tmp_path: Path, grid_shape: Shape) -> None:
    p = tmp_path / "a.vts"
    p.write_text("1\n2\n")
    with pytest.raises(GroundTruthError, match="load_vts_pair"):
        load_ground_truth(p, grid_shape, grid_shape)
    q = tmp_path / "a.txt"
    q.write_text("1\n")
    with pytest.raises(GroundTruthError, match="unsupported ground-truth format"):
        load_ground_truth(q, grid_shape, grid_shape)


def test_vts_map_and_pairs(tmp_path: Path) -> None:
    t = vts_map(np.array([0, 2, 2, 4]), np.array([5, 6, 7, 8]), 6)
    np.testing.assert_array_equal(t, [5, -1, 7, -1, 8, -1])  # later rows win
    with pytest.raises(GroundTruthError):
        vts_map(np.array([0, 1]), np.array([1]), 3)
    with pytest.raises(GroundTruthError):
        vts_map(np.array([0, 6]), np.array([1, 2]), 3)

    verts, faces = _grid(4)
    a = Shape.from_arrays(verts, faces, name="a")
    b = Shape.from_arrays(verts[::-1].copy(), (len(verts) - 1 - faces), name="b")
    template = np.array([0, 3, 5, 9, 15])
    pa, pb = tmp_path / "a.vts", tmp_path / "b.vts"
    write_vts(pa, template)
    write_vts(pb, len(verts) - 1 - template)  # b's vertex k is a's vertex n-1-k
    gt = load_vts_pair(pa, pb, a, b)
    mapped = gt.mapped
    np.testing.assert_array_equal(np.flatnonzero(mapped), template)
    np.testing.assert_allclose(b.vertices[gt.vertex_map[mapped]], a.vertices[mapped])
    assert gt.coverage == pytest.approx(len(template) / a.n_vertices)


def test_ground_truth_methods(sphere: Shape) -> None:
    gt = GroundTruth(np.array([4, -1, 2, 0]))
    assert gt.coverage == 0.75
    r = gt.restrict(np.array([2, 2, -1, 1]))
    np.testing.assert_array_equal(r.vertex_map, [2, 2, -1, -1])
    np.testing.assert_array_equal(
        gt.then(np.array([10, 11, 12, 13, 14])).vertex_map, [14, -1, 12, 10]
    )
    with pytest.raises(InputError):
        gt.restrict(np.array([4]))
    with pytest.raises(GroundTruthError, match="outside"):
        GroundTruth(np.array([sphere.n_vertices]), source="g").check(sphere)
    with pytest.raises(GroundTruthError, match="integer"):
        GroundTruth(np.array([0.5]))
    pts = gt.points(sphere)
    assert np.isnan(pts[1]).all() and np.allclose(pts[0], sphere.vertices[4])


# --------------------------------------------------------------------------------------------
# Splitting and multi-part problems
# --------------------------------------------------------------------------------------------


def _face_keys(faces_in_source: np.ndarray) -> set[tuple[int, ...]]:
    return {tuple(sorted(f)) for f in faces_in_source.tolist()}


@pytest.mark.parametrize("m", [2, 3, 5])
def test_split_pieces_partition_connected_balanced(sphere: Shape, m: int) -> None:
    src = Shape(_deform(sphere.vertices), sphere.faces)
    labels = split_into_pieces(src, m=m, seed=0)
    assert labels.shape == (src.n_faces,) and set(labels.tolist()) == set(range(m))
    all_keys: set[tuple[int, ...]] = set()
    total = 0
    for i in range(m):
        piece, kept = piece_faces_submesh(src, labels == i, f"p{i}")
        assert piece.n_components == 1
        keys = _face_keys(kept[piece.faces])
        assert not (keys & all_keys)  # disjoint in faces
        all_keys |= keys
        total += piece.n_faces
        # Balance: the balancer targets 2 %; on this uniform, branch-free sphere the
        # face granularity (5120 faces) adds well under 1 %, so 5 % is a safe bound.
        assert piece.area == pytest.approx(src.area / m, rel=0.05)
    assert total == src.n_faces and all_keys == _face_keys(src.faces)  # union covers


def test_split_deterministic_and_seed_dependent(sphere: Shape) -> None:
    a = split_into_pieces(sphere, 3, seed=4)
    b = split_into_pieces(sphere, 3, seed=4)
    c = split_into_pieces(sphere, 3, seed=5)
    np.testing.assert_array_equal(a, b)
    assert (a != c).mean() > 0.05


def test_split_elongated_shape_connected() -> None:
    tm = trimesh.creation.capsule(height=3.0, radius=0.5, count=[24, 24])
    cap = Shape.from_arrays(tm.vertices, tm.faces)
    for m in (2, 4):
        labels = split_into_pieces(cap, m, seed=1)
        for i in range(m):
            assert piece_faces_submesh(cap, labels == i, "p")[0].n_components == 1


def test_split_errors(sphere: Shape) -> None:
    with pytest.raises(InputError):
        split_into_pieces(sphere, 0)
    tri = Shape.from_arrays(np.eye(3), [[0, 1, 2]])
    with pytest.raises(MeshError, match="cannot be split"):
        split_into_pieces(tri, 2)
    np.testing.assert_array_equal(split_into_pieces(tri, 1), [0])
    two = Shape(np.r_[np.eye(3), np.eye(3) + 5], np.array([[0, 1, 2], [3, 4, 5]]))
    with pytest.raises(MeshError, match="components"):
        split_into_pieces(two, 2)


def test_make_multipart_ground_truth(sphere: Shape, deformed: tuple[Shape, GroundTruth]) -> None:
    src, gt = deformed
    prob = make_multipart(src, sphere, gt, m=3, seed=2, name="t")
    assert prob.n_parts == 3 and prob.name == "t"
    union = np.zeros(src.n_vertices, dtype=bool)
    for part, g, pos in zip(prob.parts, prob.gts, prob.piece_of_source, strict=True):
        assert part.n_components == 1 and part.n_vertices >= 30
        assert np.all(np.diff(pos) > 0)  # source vertex order kept
        np.testing.assert_array_equal(part.vertices, src.vertices[pos])
        g.check(sphere, part)
        # piece vertex -> same full vertex as the source vertex it came from
        np.testing.assert_array_equal(g.vertex_map, gt.vertex_map[pos])
        np.testing.assert_allclose(sphere.vertices[g.vertex_map], sphere.vertices[pos])
        union[pos] = True
    assert union.all()
    assert not prob.null_region.any()  # the pieces cover the full shape
    assert sum(p.n_faces for p in prob.parts) == src.n_faces


def test_make_multipart_missing_piece_and_holes(
    sphere: Shape, deformed: tuple[Shape, GroundTruth]
) -> None:
    src, gt = deformed
    prob = make_multipart(src, sphere, gt, m=3, seed=0, drop_piece=1, holes=2)
    assert prob.n_parts == 2 and prob.metadata["drop_piece"] == 1
    labels = split_into_pieces(src, 3, seed=0)
    dropped = np.zeros(src.n_vertices, dtype=bool)
    dropped[np.unique(src.faces[labels == 1])] = True
    for part, g, pos in zip(prob.parts, prob.gts, prob.piece_of_source, strict=True):
        assert part.n_components == 1
        assert len(part.boundary_loops) == 3  # the cut plus two interior holes
        np.testing.assert_array_equal(g.vertex_map, pos)
    # the null region is the dropped piece (minus its rim shared with kept pieces) and the
    # holes, which are small
    null_area = sphere.mass[prob.null_region].sum() / sphere.area
    dropped_area = src.face_areas[labels == 1].sum() / src.area
    assert dropped_area * 0.85 < null_area < dropped_area + 0.05
    in_kept = np.zeros(src.n_vertices, dtype=bool)
    in_kept[np.unique(src.faces[labels != 1])] = True
    only_dropped = dropped & ~in_kept  # the rim shared with kept pieces is covered
    assert prob.null_region[only_dropped].mean() > 0.97
    # outside the dropped piece only the holes are null: 4 holes of geodesic radius
    # 0.05 sqrt(area) cover about 4 pi 0.05^2 = 3 % of the area
    assert sphere.mass[prob.null_region & ~dropped].sum() / sphere.area < 0.05
    again = make_multipart(src, sphere, gt, m=3, seed=0, drop_piece=1, holes=2)
    for a, b in zip(prob.piece_of_source, again.piece_of_source, strict=True):
        np.testing.assert_array_equal(a, b)


def test_make_multipart_checks_inputs(sphere: Shape, deformed: tuple[Shape, GroundTruth]) -> None:
    src, gt = deformed
    with pytest.raises(GroundTruthError, match="rows"):
        make_multipart(src, sphere, gt.restrict(np.arange(10)))
    with pytest.raises(InputError, match="drop_piece"):
        make_multipart(src, sphere, gt, m=3, drop_piece=3)
    with pytest.raises(InputError, match="holes"):
        make_multipart(src, sphere, gt, holes=-1)


def test_gt_image_region_closes_sparse_maps(sphere: Shape) -> None:
    rng = np.random.default_rng(0)
    vm = np.arange(sphere.n_vertices)
    vm[rng.random(sphere.n_vertices) < 0.3] = -1  # 70 % coverage, like FAUST_r
    upper = sphere.vertices[:, 2] > 0
    vm[~upper] = -1
    reg = gt_image_region(sphere, vm, rings=2)
    inter = sphere.mass[reg & upper].sum()
    union = sphere.mass[reg | upper].sum()
    assert inter / union > 0.9
    raw = gt_image_region(sphere, vm, rings=0)
    assert sphere.mass[raw].sum() < 0.8 * sphere.mass[upper].sum()


# --------------------------------------------------------------------------------------------
# Dataset layouts on synthetic folders
# --------------------------------------------------------------------------------------------


def test_shrec_layout(tmp_path: Path, sphere: Shape) -> None:
    root = tmp_path / "shrec"
    for sub in ("null", "cuts", "holes"):
        (root / sub).mkdir(parents=True)
    _write_off(root / "null" / "ball.off.gz", sphere.vertices, sphere.faces)
    src = Shape(_deform(sphere.vertices), sphere.faces)
    keep = sphere.vertices[:, 0] < 0.3
    part, kept = src.submesh(keep)
    _write_off(root / "cuts" / "cuts_ball_shape_2.off.gz", part.vertices, part.faces)
    # barycentric gt: each part vertex = weight 1 on one corner of an incident face
    vf = np.full(sphere.n_vertices, -1)
    vf[sphere.faces.ravel()] = np.repeat(np.arange(sphere.n_faces), 3)
    tri = vf[kept]
    w = (sphere.faces[tri] == kept[:, None]).astype(float)
    write_baryc_gt(root / "cuts" / "cuts_ball_shape_2.baryc_gt.gz", tri, w)
    write_baryc_gt(root / "cuts" / "cuts_ball_shape_2.baryc_gt_sym.gz", tri, w)
    _write_off(root / "cuts" / "cuts_ball_shape_10.off", part.vertices, part.faces)

    ds = Shrec16Partial(root)
    assert ds.classes == ["ball"]
    assert ds.partials("cuts") == ["cuts_ball_shape_2", "cuts_ball_shape_10"]
    assert ds.partials("holes") == [] and len(ds.partials(None)) == 2
    p, full, gt, gt_sym = ds.load("cuts_ball_shape_2")
    assert ds.null("ball") is full
    np.testing.assert_array_equal(gt.vertex_map, kept)
    np.testing.assert_array_equal(gt_sym.vertex_map, kept)
    with pytest.raises(GroundTruthError, match="does not exist"):
        ds.load("cuts_ball_shape_10")
    with pytest.raises(InputError):
        ds.partials("nope")
    with pytest.raises(InputError):
        ds.null("cat")
    with pytest.raises(InputError, match="holes/ is missing"):
        (root / "holes").rmdir()
        Shrec16Partial(root)


def test_faust_layout(tmp_path: Path, sphere: Shape) -> None:
    root = tmp_path / "faust"
    corres = root / "vtx_5k" / "corres"
    corres.mkdir(parents=True)
    rng = np.random.default_rng(0)
    perm = rng.permutation(sphere.n_vertices)
    inv = np.argsort(perm)
    _write_off(root / "vtx_5k" / "tr_reg_010.off.gz", sphere.vertices, sphere.faces)
    _write_off(
        root / "vtx_5k" / "tr_reg_011.off.gz", _deform(sphere.vertices[perm]), inv[sphere.faces]
    )
    template = rng.choice(sphere.n_vertices, 1500, replace=False)
    write_vts(corres / "tr_reg_010.vts", template)
    write_vts(corres / "tr_reg_011.vts", inv[template])
    (root / "test_pairs.txt").write_text("tr_reg_010\ttr_reg_011\n")
    ds = FaustR(root)
    assert ds.indices == [10, 11] and ds.subject(11) == 1 and len(ds) == 2
    assert ds.test_pairs() == [(10, 11)]
    gt = ds.pair_gt(11, 10)
    assert gt.coverage == pytest.approx(1500 / sphere.n_vertices)
    ok = gt.mapped
    np.testing.assert_array_equal(gt.vertex_map[ok], perm[ok])
    with pytest.raises(InputError):
        ds.shape(12)
    with pytest.raises(GroundTruthError, match="does not exist"):
        ds.pair_gt(10, 11, sym=True)


def test_default_data_root(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("SPFC_DATA", raising=False)
    assert default_data_root() is None
    monkeypatch.setenv("SPFC_DATA", str(tmp_path))
    assert default_data_root() == tmp_path
