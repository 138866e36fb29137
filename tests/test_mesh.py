import dataclasses
import gzip
import pickle
import warnings

import numpy as np
import pytest
import trimesh

from spfc_core import MeshError, MeshWarning, Shape, load_mesh, normalize_together
from tests.meshgen import grid, icosphere, write_off


@pytest.fixture
def tetra():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    return v, f


def _roundtrip(tmp_path, suffix, v, f):
    m = trimesh.Trimesh(v, f, process=False)
    path = tmp_path / f"mesh{suffix}"
    m.export(path)
    return path


@pytest.mark.parametrize("suffix", [".off", ".ply", ".obj", ".stl"])
def test_formats_keep_vertex_order(tmp_path, suffix):
    src = icosphere(2)
    rng = np.random.default_rng(0)
    perm = rng.permutation(src.n_vertices)
    inv = np.argsort(perm)
    v, f = src.vertices[perm], inv[src.faces]
    path = _roundtrip(tmp_path, suffix, v, f)
    shape = load_mesh(path)
    assert shape.n_vertices == len(v)
    if suffix == ".stl":
        # STL stores a soup: corners are merged by first occurrence in face order.
        first_seen = np.unique(f.ravel(), return_index=True)[1]
        order = f.ravel()[np.sort(first_seen)]
        np.testing.assert_allclose(shape.vertices, v[order], atol=1e-5)
    else:
        np.testing.assert_allclose(shape.vertices, v, atol=1e-6)
        np.testing.assert_array_equal(shape.faces, f)


def test_gzip_and_name(tmp_path, tetra):
    v, f = tetra
    write_off(tmp_path / "t.off", v, f)
    data = (tmp_path / "t.off").read_bytes()
    (tmp_path / "t.off.gz").write_bytes(gzip.compress(data))
    s = load_mesh(tmp_path / "t.off.gz")
    assert s.name == "t"
    np.testing.assert_allclose(s.vertices, v)


def test_empty_file(tmp_path):
    p = tmp_path / "empty.off"
    p.write_text("")
    with pytest.raises(MeshError, match="empty.off: file is empty"):
        load_mesh(p)


@pytest.mark.parametrize(
    "content, message",
    [
        ("hello world\n", "not an OFF file"),
        ("OFF\n3 1 0\n0 0 0\n1 0 0\n", "truncated"),
        ("OFF\nx y 0\n", "not integers"),
        ("OFF\n3 1 0\n0 0 0\n1 0 a\n0 1 0\n3 0 1 2\n", "non-numeric"),
        ("OFF\n0 0 0\n", "empty"),
    ],
)
def test_unparsable_off(tmp_path, content, message):
    p = tmp_path / "bad.off"
    p.write_text(content)
    with pytest.raises(MeshError, match=message) as err:
        load_mesh(p)
    assert "bad.off" in str(err.value)


def test_garbage_binary_ply(tmp_path):
    p = tmp_path / "bad.ply"
    p.write_bytes(b"\x00\x01garbage" * 50)
    with pytest.raises(MeshError, match="bad.ply"):
        load_mesh(p)


def test_missing_file_and_bad_suffix(tmp_path):
    with pytest.raises(MeshError, match="does not exist"):
        load_mesh(tmp_path / "nope.off")
    p = tmp_path / "x.abc"
    p.write_text("1 2 3")
    with pytest.raises(MeshError, match="unsupported mesh format"):
        load_mesh(p)


def test_quads_are_triangulated_with_warning(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    write_off(tmp_path / "q.off", v, [[0, 1, 2, 3]])
    with pytest.warns(MeshWarning, match="triangulated 1 polygon faces"):
        s = load_mesh(tmp_path / "q.off")
    assert s.n_faces == 2
    assert s.area == pytest.approx(1.0)


def test_nan_coordinates(tmp_path, tetra):
    v, f = tetra
    v = v.copy()
    v[2, 1] = np.nan
    write_off(tmp_path / "n.off", v, f)
    with pytest.raises(MeshError, match=r"n.off: 1 vertices have NaN or inf.*\[2\]"):
        load_mesh(tmp_path / "n.off")
    v[2, 1] = np.inf
    with pytest.raises(MeshError, match="NaN or inf"):
        Shape.from_arrays(v, f)


def test_face_index_out_of_range(tmp_path, tetra):
    v, f = tetra
    f = f.copy()
    f[1, 2] = 7
    write_off(tmp_path / "o.off", v, f)
    with pytest.raises(MeshError, match=r"outside \[0, 3\].*face 1"):
        load_mesh(tmp_path / "o.off")
    f[1, 2] = -1
    with pytest.raises(MeshError, match="outside"):
        Shape.from_arrays(v, f)


def test_zero_area_faces_dropped(tetra):
    v, f = tetra
    v = np.vstack([v, [[2, 0, 0], [3, 0, 0]]])
    f = np.vstack([f, [[1, 4, 5]], [[0, 0, 1]]])
    with pytest.warns(MeshWarning, match="dropped 2 zero-area faces"):
        s = Shape.from_arrays(v, f)
    assert s.n_faces == 4
    assert s.n_vertices == 4  # vertices 4, 5 became unreferenced and were removed


def test_duplicate_faces_and_unreferenced_vertices(tetra):
    v, f = tetra
    v2 = np.vstack([[[9, 9, 9]], v])  # unreferenced vertex at file index 0
    f2 = np.vstack([f + 1, (f[:1] + 1)[:, ::-1]])
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        s = Shape.from_arrays(v2, f2)
    msgs = " ".join(str(w.message) for w in rec)
    assert "dropped 1 duplicate faces" in msgs
    assert "removed 1 vertices that no face references" in msgs
    assert s.n_vertices == 4 and s.n_faces == 4
    np.testing.assert_array_equal(s.vertex_ids, [1, 2, 3, 4])
    np.testing.assert_array_equal(s.to_file_index([0, 3, -1]), [1, 4, -1])
    np.testing.assert_array_equal(s.from_file_index([0, 1, 4, -1]), [-1, 0, 3, -1])


def test_nonmanifold_edges_warn_and_operators_work():
    # Three triangles sharing the edge (0, 1), plus a closed-ish fan to make it a real mesh.
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1]], float)
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    with pytest.warns(MeshWarning, match="1 non-manifold edges"):
        s = Shape.from_arrays(v, f)
    L = s.stiffness
    assert np.allclose(L.sum(axis=1), 0)
    assert np.allclose((L - L.T).toarray(), 0)
    evals = np.linalg.eigvalsh(L.toarray())
    assert evals.min() > -1e-12


def test_several_components_warn_and_spectrum():
    a = icosphere(2)
    b = icosphere(2).vertices + [3.0, 0, 0]
    v = np.vstack([a.vertices, b])
    f = np.vstack([a.faces, a.faces + a.n_vertices])
    with pytest.warns(MeshWarning, match="2 connected components"):
        s = Shape.from_arrays(v, f)
    assert s.n_components == 2
    evals, evecs = s.eigenpairs(10)
    assert np.all(np.isfinite(evecs))
    assert np.sum(evals < 1e-8) == 2  # one constant per component
    assert evals[2] == pytest.approx(2.0, rel=0.05)


def test_k_too_large():
    s = grid(5)
    with pytest.raises(MeshError, match="mesh too small for k = 40 neumann .* 25 vertices.*k = 23"):
        s.eigenpairs(40)
    with pytest.raises(MeshError, match="9 interior vertices"):
        s.dirichlet_eigenpairs(9)


def test_shape_properties():
    s = grid(11, size=2.0)
    assert s.area == pytest.approx(4.0)
    assert s.mass.sum() == pytest.approx(4.0)
    assert len(s.boundary_vertices) == 40
    assert len(s.interior_vertices) == 81
    assert len(s.boundary_loops) == 1 and len(s.boundary_loops[0]) == 40
    loop = s.boundary_loops[0]
    # consecutive loop vertices are joined by boundary edges
    edges = {tuple(e) for e in s.boundary_edges.tolist()}
    for a, b in zip(loop, np.roll(loop, -1), strict=True):
        assert (min(a, b), max(a, b)) in edges
    assert s.n_components == 1
    assert np.allclose(s.vertex_normals[:, 2], 1.0)
    sphere = icosphere(2)
    assert len(sphere.boundary_vertices) == 0 and sphere.boundary_loops == []


def test_grow_and_submesh():
    s = grid(11)
    mask = np.zeros(s.n_vertices, bool)
    mask[60] = True
    assert s.grow(mask, 1).sum() == 7  # centre + 6 neighbours of the diagonal triangulation
    sub, kept = s.submesh(s.vertices[:, 0] <= 0.5 + 1e-9)
    np.testing.assert_allclose(sub.vertices, s.vertices[kept])
    assert sub.area == pytest.approx(0.5)


def test_normalize_together_uses_full_area_for_all():
    full = icosphere(2, radius=10.0)
    part, _ = full.submesh(full.vertices[:, 2] > 0)
    nf, (npart,), factor = normalize_together(full, [part])
    assert nf.area == pytest.approx(1.0)
    assert factor == pytest.approx(1 / np.sqrt(full.area))
    assert npart.area == pytest.approx(part.area / full.area)
    assert npart.area < 0.6  # not normalised by its own area


def test_arrays_are_read_only():
    s = grid(4)
    with pytest.raises(ValueError):
        s.vertices[0, 0] = 1.0


def test_shape_is_immutable():
    s = grid(5)
    area = s.area
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.vertices = 2 * s.vertices
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "other"
    assert s.area == area
    with pytest.raises(ValueError):
        s.faces[0, 0] = 1
    with pytest.raises(ValueError):
        s.vertex_ids[0] = 3
    # cached arrays are the cache itself: an in-place write must fail, not corrupt it
    with pytest.raises(ValueError):
        s.mass[0] = 1.0
    with pytest.raises(ValueError):
        s.boundary_vertices[0] = 1
    _, evecs = s.eigenpairs(4)
    with pytest.raises(ValueError):
        evecs[0, 0] = 1.0


def test_shape_does_not_alias_callers_arrays():
    g = grid(5)
    verts = np.array(g.vertices)
    s = Shape(verts, np.array(g.faces))
    area = s.area
    verts *= 2.0  # the caller's array stays writable and the shape does not see the change
    assert s.area == area
    np.testing.assert_array_equal(s.vertices, g.vertices)


def test_replace_gives_a_fresh_shape():
    s = grid(5)
    _ = s.area, s.eigenpairs(3)
    t = dataclasses.replace(s, vertices=2 * s.vertices)
    assert t.area == pytest.approx(4 * s.area)
    assert not t._eig_cache


def test_pickled_shape_stays_read_only():
    s = grid(5)
    _ = s.mass, s.eigenpairs(3)
    t = pickle.loads(pickle.dumps(s))
    with pytest.raises(ValueError):
        t.vertices[0, 0] = 1.0
    with pytest.raises(ValueError):
        t.mass[0] = 1.0
    with pytest.raises(ValueError):
        t.eigenpairs(3)[1][0, 0] = 1.0


def _bumpy_disc() -> Shape:
    """An open mesh without symmetries, so that its eigenvalues are simple."""
    g = grid(15, size=1.0)
    x, y = g.vertices[:, 0], g.vertices[:, 1]
    z = 0.15 * np.sin(3.1 * x + 0.4) * np.cos(2.3 * y - 0.2) + 0.05 * x * y
    return Shape(np.c_[x * 1.3, y, z], g.faces, name="bumpy")


@pytest.mark.parametrize("factor", [0.37, 5.0])
def test_scaled_keeps_topology_and_rescales_eigenpairs(factor, monkeypatch):
    import spfc_core.spectral as spectral

    s = _bumpy_disc()
    _ = s.boundary_loops, s.interior_vertices, s.adjacency, s.component_labels, s.edges
    ev_n, vec_n = s.eigenpairs(12)
    ev_d, vec_d = s.dirichlet_eigenpairs(10)
    t = s.scaled(factor)
    ev_t_n, vec_t_n = t.eigenpairs(12)
    ev_t_d, vec_t_d = t.dirichlet_eigenpairs(10)
    for attr in ("_edge_face_counts", "boundary_vertices", "adjacency", "component_labels"):
        assert t.__dict__[attr] is s.__dict__[attr]
    assert t.boundary_loops is s.boundary_loops
    fresh = Shape(s.vertices * factor, s.faces)
    assert t.area == fresh.area and np.array_equal(t.mass, fresh.mass)
    for got, ref in (
        ((ev_t_n, vec_t_n), fresh.eigenpairs(12)),
        ((ev_t_d, vec_t_d), fresh.dirichlet_eigenpairs(10)),
    ):
        (ev_t, vec_t), (ev_f, vec_f) = got, ref
        np.testing.assert_allclose(ev_t, ev_f, rtol=1e-8, atol=1e-8)
        signs = np.sign(np.sum(vec_t * vec_f * fresh.mass[:, None], axis=0))
        np.testing.assert_allclose(vec_t * signs, vec_f, atol=1e-8 * np.abs(vec_f).max())
        gram = vec_t.T @ (fresh.mass[:, None] * vec_t)
        np.testing.assert_allclose(gram, np.eye(gram.shape[0]), atol=1e-10)
    # the rescaled pairs were carried, not recomputed
    np.testing.assert_array_equal(ev_t_n, ev_n / factor**2)
    np.testing.assert_array_equal(vec_t_d, vec_d / factor)

    def no_solve(*args, **kwargs):
        raise AssertionError("scaled() recomputed eigenpairs")

    monkeypatch.setattr(spectral, "laplacian_eigenpairs", no_solve)
    s.scaled(factor).eigenpairs(12)
    s.scaled(factor).dirichlet_eigenpairs(10)


def test_scaled_rejects_zero_factor():
    with pytest.raises(MeshError, match="non-zero"):
        grid(4).scaled(0.0)


def _soup_arrays(shape):
    """Every face with its own three vertices: corner ``3 f + c`` is ``faces[f, c]``."""
    return shape.vertices[shape.faces].reshape(-1, 3), np.arange(3 * shape.n_faces).reshape(-1, 3)


def test_triangle_soup_is_merged_with_a_warning(tmp_path):
    sphere = icosphere(2)
    corners, tris = _soup_arrays(sphere)
    path = tmp_path / "soup.obj"
    soup_mesh = trimesh.Trimesh(corners, tris, process=False)
    path.write_text(trimesh.exchange.obj.export_obj(soup_mesh, digits=15))
    n_merged = len(corners) - sphere.n_vertices
    with pytest.warns(MeshWarning, match=f"soup.obj: merged {n_merged} coincident vertices"):
        soup = load_mesh(path)
    assert soup.n_vertices == sphere.n_vertices and soup.n_faces == sphere.n_faces
    assert soup.n_components == 1 and len(soup.boundary_vertices) == 0
    assert soup.area == pytest.approx(sphere.area, rel=1e-9)
    # indices: per file vertex (corner); a merged vertex is its lowest corner
    assert soup.n_source_vertices == len(corners) == len(soup.file_to_vertex)
    np.testing.assert_allclose(soup.vertices[soup.file_to_vertex], corners, atol=1e-6)
    first_corner = np.unique(sphere.faces.ravel(), return_index=True)[1]
    np.testing.assert_array_equal(np.sort(soup.vertex_ids), np.sort(first_corner))
    np.testing.assert_array_equal(soup.from_file_index(soup.to_file_index([0, 5])), [0, 5])
    every_corner = soup.from_file_index(np.arange(len(corners)))
    np.testing.assert_array_equal(soup.faces.ravel(), every_corner)  # same face order
    # the eigenvalues are those of the indexed mesh
    np.testing.assert_allclose(soup.eigenpairs(6)[0], sphere.eigenpairs(6)[0], rtol=1e-6, atol=1e-9)


def test_merge_tolerance_is_relative_to_the_bounding_box():
    g = grid(5, size=1.0)
    for size, gap, merged in ((1.0, 1e-8, True), (1000.0, 1e-5, True), (1.0, 1e-4, False)):
        v = g.vertices * size
        v2 = np.r_[v, v[:1] + [gap, 0, 0]]  # a copy of vertex 0, `gap` away
        f2 = np.r_[g.faces, [[g.n_vertices, 1, 5]]]
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always")
            s = Shape.from_arrays(v2, f2)
        msgs = " ".join(str(w.message) for w in rec)
        assert ("merged 1 coincident vertices" in msgs) is merged, (size, gap, msgs)
        assert s.n_vertices == g.n_vertices + (0 if merged else 1)
        if merged:
            assert s.from_file_index([g.n_vertices])[0] == 0
            assert "dropped 1 duplicate faces" not in msgs  # [0, 1, 5] is not a face of g


def test_no_merge_keeps_arrays_bit_identical():
    s = icosphere(3)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MeshWarning)
        t = Shape.from_arrays(s.vertices, s.faces)
    np.testing.assert_array_equal(t.vertices, s.vertices)
    np.testing.assert_array_equal(t.faces, s.faces)
    np.testing.assert_array_equal(t.file_to_vertex, np.arange(s.n_vertices))


QUAD_V = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]]


@pytest.mark.parametrize("fmt", ["obj", "ascii_ply", "binary_ply", "binary_quads_ply"])
def test_polygons_in_obj_and_ply_are_triangulated_with_warning(tmp_path, fmt):
    if fmt == "obj":
        path = tmp_path / "quad.obj"
        lines = [f"v {x} {y} {z}" for x, y, z in QUAD_V] + ["f 1 2 3 4", "f 2 5 3"]
        path.write_text("\n".join(lines) + "\n")
    else:
        path = tmp_path / "quad.ply"
        encoding = fmt.split("_")[0]
        header = [
            "ply",
            f"format {'ascii' if encoding == 'ascii' else 'binary_little_endian'} 1.0",
            "element vertex 5",
            "property float x",
            "property float y",
            "property float z",
            "element face 2",
            "property list uchar int vertex_indices",
            "end_header",
        ]
        head = ("\n".join(header) + "\n").encode()
        if encoding == "ascii":
            body = "\n".join(" ".join(map(str, v)) for v in QUAD_V) + "\n4 0 1 2 3\n3 1 4 2\n"
            path.write_bytes(head + body.encode())
        elif fmt == "binary_ply":  # a quad and a triangle: trimesh cannot read this one
            body = np.asarray(QUAD_V, "<f4").tobytes()
            body += bytes([4]) + np.array([0, 1, 2, 3], "<i4").tobytes()
            body += bytes([3]) + np.array([1, 4, 2], "<i4").tobytes()
            path.write_bytes(head + body)
        else:  # binary, quads only (trimesh reads these)
            head = head.replace(b"vertex 5", b"vertex 6")
            body = np.asarray([*QUAD_V, [2, 1, 0]], "<f4").tobytes()
            body += bytes([4]) + np.array([0, 1, 2, 3], "<i4").tobytes()
            body += bytes([4]) + np.array([1, 4, 5, 2], "<i4").tobytes()
            path.write_bytes(head + body)
    n_quads = 2 if fmt == "binary_quads_ply" else 1
    with pytest.warns(MeshWarning, match=f"{path.name}: triangulated {n_quads} polygon faces"):
        s = load_mesh(path)
    assert s.n_faces == 2 + n_quads and s.area == pytest.approx(1.0 + 0.5 * n_quads)


def test_triangle_files_do_not_warn_about_polygons(tmp_path):
    m = trimesh.creation.icosphere(subdivisions=1)
    for name, data in (
        ("t.obj", trimesh.exchange.obj.export_obj(m).encode()),
        ("t.ply", trimesh.exchange.ply.export_ply(m, encoding="binary")),
    ):
        (tmp_path / name).write_bytes(data)
        with warnings.catch_warnings():
            warnings.simplefilter("error", MeshWarning)
            load_mesh(tmp_path / name)
