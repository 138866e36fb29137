"""Point clouds: readers, normals, boundary, operators, geodesics, MS term, export, matching."""

from __future__ import annotations

import dataclasses
import gzip
import math
import warnings

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spfc_core import load_mesh
from spfc_core import pointcloud as pc
from spfc_core.config import MatchConfig
from spfc_core.datasets import GroundTruth, make_multipart
from spfc_core.errors import InputError, MeshError, MeshWarning
from spfc_core.evaluate import GeodesicEvaluator, summarize_errors
from spfc_core.export import (
    export_result,
    map_in_file_indices,
    read_result,
    read_segmentation_ply,
    write_segmentation_ply,
)
from spfc_core.mesh import Shape
from spfc_core.pipeline import MatchResult, PartResult, check_problem, fast_test_config, match
from spfc_core.segmentation import MumfordShah

from .meshgen import grid, icosphere


def fibonacci_sphere(n: int = 2000, radius: float = 1.0) -> np.ndarray:
    """Near-uniform points on a sphere (golden-angle spiral)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    return radius * np.c_[r * np.cos(phi), r * np.sin(phi), z]


def jittered_patch(n: int = 40, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A gently curved unit square patch on a jittered grid; returns (points, on_edge)."""
    rng = np.random.default_rng(seed)
    u, v = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    uv = np.c_[u.ravel(), v.ravel()]
    on_edge = (uv.min(axis=1) == 0) | (uv.max(axis=1) == 1)
    h = 0.2 / (n - 1)
    uv[~on_edge] += rng.uniform(-h, h, size=(int((~on_edge).sum()), 2))
    pts = np.c_[uv, 0.1 * np.sin(2.0 * uv[:, 0]) * np.cos(1.5 * uv[:, 1])]
    return pts, on_edge


def write_lines(path, rows, header: str | None = None) -> None:
    lines = [] if header is None else [header]
    lines += [" ".join(f"{x:.9g}" for x in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")


def ply_ascii(points, normals=None) -> str:
    props = "".join(f"property float {c}\n" for c in "xyz")
    if normals is not None:
        props += "".join(f"property float n{c}\n" for c in "xyz")
    head = f"ply\nformat ascii 1.0\nelement vertex {len(points)}\n{props}end_header\n"
    data = points if normals is None else np.hstack([points, normals])
    return head + "\n".join(" ".join(f"{x:.9g}" for x in r) for r in data) + "\n"


@pytest.fixture(scope="module")
def sphere_points():
    pts = fibonacci_sphere(1500)
    return pts, pts.copy()  # outward unit normals


# ---- readers -----------------------------------------------------------------------------


@pytest.mark.parametrize("with_normals", [False, True])
@pytest.mark.parametrize("fmt", ["xyz", "pts", "npy", "ply", "xyz.gz", "binary.ply"])
def test_reader_formats_with_and_without_normals(tmp_path, sphere_points, fmt, with_normals):
    pts, nrm = sphere_points
    path = tmp_path / f"ball.{fmt}"
    rows = np.hstack([pts, nrm]) if with_normals else pts
    if fmt == "binary.ply":
        path = tmp_path / "ball.ply"
        if with_normals:
            fields = [(c, "<f4") for c in ("x", "y", "z", "nx", "ny", "nz")]
            data = np.empty(len(pts), dtype=fields)
            for j, c in enumerate("xyz"):
                data[c], data["n" + c] = pts[:, j], nrm[:, j]
            head = (
                f"ply\nformat binary_little_endian 1.0\nelement vertex {len(pts)}\n"
                + "".join(f"property float {c}\n" for c in ("x", "y", "z", "nx", "ny", "nz"))
                + "end_header\n"
            )
            path.write_bytes(head.encode() + data.tobytes())
        else:
            trimesh.PointCloud(pts).export(path)
    elif fmt == "npy":
        np.save(path, rows)
    elif fmt == "ply":
        path.write_text(ply_ascii(pts, nrm if with_normals else None))
    elif fmt == "pts":  # Leica style: a count first
        write_lines(path, rows, header=str(len(pts)))
    else:
        text = "\n".join(" ".join(f"{x:.9g}" for x in r) for r in rows) + "\n"
        path.write_bytes(gzip.compress(text.encode()) if fmt.endswith(".gz") else text.encode())
    shape = load_mesh(path)
    assert shape.is_point_cloud and shape.n_faces == 0
    assert shape.name == "ball"
    np.testing.assert_allclose(shape.vertices, pts, atol=1e-6)
    if with_normals:
        np.testing.assert_allclose(shape.point_normals, nrm, atol=1e-5)
    else:
        assert shape.point_normals is None
    assert np.all(np.einsum("ij,ij->i", shape.vertex_normals, pts) > 0.9)


def test_text_reader_ignores_colour_columns(tmp_path, sphere_points):
    pts, _ = sphere_points
    rgb = np.tile([200.0, 10.0, 30.0], (len(pts), 1))
    path = tmp_path / "scan.pts"
    write_lines(path, np.hstack([pts, np.ones((len(pts), 1)), rgb]), header=str(len(pts)))
    shape = load_mesh(path)
    assert shape.point_normals is None
    np.testing.assert_allclose(shape.vertices, pts, atol=1e-6)


def test_ply_with_faces_is_still_a_mesh(tmp_path):
    m = trimesh.creation.icosphere(subdivisions=2)
    path = tmp_path / "mesh.ply"
    m.export(path)
    shape = load_mesh(path)
    assert not shape.is_point_cloud and shape.n_faces == len(m.faces)


@pytest.mark.parametrize(
    "name, content, problem",
    [
        ("empty.xyz", "", "empty"),
        ("words.xyz", "1 2 three\n" * 30, "non-numeric"),
        ("ragged.xyz", "1 2 3\n" * 20 + "1 2\n", "values"),
        ("two.xyz", "1 2\n" * 20, "at least 'x y z'"),
        ("few.xyz", "0 0 0\n1 0 0\n0 1 0\n", "at least"),
        ("nan.xyz", "".join(f"{i} {i % 7} {i % 3}\n" for i in range(30)) + "nan 0 0\n", "NaN"),
        ("same.xyz", "1 1 1\n" * 30, "coincide"),
        ("bad.ply", "ply\nformat ascii 1.0\nelement vertex 40\nend_header\n1 2\n", "PLY"),
        ("bin.xyz", b"\xff\xfe\x00garbage", "text"),
    ],
)
def test_bad_point_cloud_files_name_the_file(tmp_path, name, content, problem):
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    with pytest.raises(MeshError) as info:
        load_mesh(path)
    assert str(path) in str(info.value)
    assert problem in str(info.value)


@pytest.mark.parametrize(
    "array, problem",
    [
        (np.zeros((30, 4)), "(n, 3)"),
        (np.zeros(30), "(n, 3)"),
        (np.array([["a", "b", "c"]] * 30), "numeric"),
    ],
)
def test_bad_npy_files_name_the_file(tmp_path, array, problem):
    path = tmp_path / "cloud.npy"
    np.save(path, array)
    with pytest.raises(MeshError) as info:
        load_mesh(path)
    assert str(path) in str(info.value) and problem in str(info.value)


def test_pickled_npy_is_refused(tmp_path):
    path = tmp_path / "obj.npy"
    np.save(path, np.array([{"a": 1}] * 30, dtype=object), allow_pickle=True)
    with pytest.raises(MeshError, match="obj.npy"):
        load_mesh(path)


def test_coincident_points_are_merged_with_a_warning(tmp_path, sphere_points):
    pts, _ = sphere_points
    path = tmp_path / "twice.xyz"
    twins = np.arange(10) * 7  # file points copied at the end of the file
    write_lines(path, np.vstack([pts, pts[twins]]))
    with pytest.warns(MeshWarning, match="merged 10 coincident points"):
        shape = load_mesh(path)
    assert shape.n_vertices == len(pts) and shape.n_source_vertices == len(pts) + 10
    np.testing.assert_array_equal(shape.vertex_ids, np.arange(len(pts)))
    np.testing.assert_array_equal(shape.file_to_vertex, np.r_[np.arange(len(pts)), twins])
    # every copy gets its twin's match
    p2p = np.arange(shape.n_vertices)[::-1].copy()
    rows = map_in_file_indices(shape, shape, p2p)
    assert len(rows) == len(pts) + 10
    np.testing.assert_array_equal(rows[len(pts) :], rows[twins])
    assert np.all(rows >= 0)


def test_duplicate_points_get_their_twins_results_in_every_export(tmp_path):
    """A cloud full shape and a cloud part with copied points: .map, segmentation.ply and
    result.npz are per input point, each copy with its twin's match, indicator and label."""
    rng = np.random.default_rng(3)
    pts = fibonacci_sphere(400) + 1e-3 * rng.standard_normal((400, 3))
    full_twins, part_twins = np.array([5, 17, 300]), np.array([2, 40])
    cap = np.flatnonzero(pts[:, 2] > 0.3)
    write_lines(tmp_path / "full.xyz", np.vstack([pts, pts[full_twins]]))
    write_lines(tmp_path / "cap.xyz", np.vstack([pts[cap], pts[cap][part_twins]]))
    with pytest.warns(MeshWarning, match="coincident points"):
        full = load_mesh(tmp_path / "full.xyz")
    with pytest.warns(MeshWarning, match="coincident points"):
        part = load_mesh(tmp_path / "cap.xyz")
    assert (full.n_vertices, part.n_vertices) == (400, len(cap))
    p2p = cap[::-1].copy()  # any map; the copies must repeat their twin's row
    eta = np.zeros((2, 400), np.float32)
    eta[1, cap] = 1.0
    eta[0] = 1.0 - eta[1]
    result = MatchResult(
        parts=[PartResult("cap", p2p, p2p.copy(), eta[1], np.eye(4), np.eye(4)[:, :2], 2)],
        eta_null=eta[0],
        labels=np.argmax(eta, 0),
        config=MatchConfig(),
    )
    files = export_result(tmp_path / "out", full, [part], result)
    rows = np.loadtxt(files["map_1"], dtype=np.int64)
    assert len(rows) == len(cap) + 2
    np.testing.assert_array_equal(rows[: len(cap)], p2p)
    np.testing.assert_array_equal(rows[len(cap) :], p2p[part_twins])
    verts, _, labels, _ = read_segmentation_ply(files["segmentation"])
    assert len(verts) == 403 and len(labels) == 403  # one per input point, file order
    np.testing.assert_allclose(verts, np.vstack([pts, pts[full_twins]]), atol=1e-6)
    np.testing.assert_array_equal(labels, np.r_[result.labels, result.labels[full_twins]])
    saved = read_result(files["result"])
    np.testing.assert_array_equal(saved["eta_file"], np.c_[eta, eta[:, full_twins]])
    np.testing.assert_array_equal(saved["labels_file"], labels)


def test_unusable_file_normals_warn_and_are_estimated(tmp_path, sphere_points):
    pts, nrm = sphere_points
    nrm = nrm.copy()
    nrm[5] = 0.0
    path = tmp_path / "cloud.npy"
    np.save(path, np.hstack([pts, nrm]))
    with pytest.warns(MeshWarning, match="normals"):
        shape = load_mesh(path)
    assert shape.point_normals is None
    assert np.all(np.einsum("ij,ij->i", shape.vertex_normals, pts) > 0.9)


# ---- normals and boundary ----------------------------------------------------------------


def test_pca_normals_are_oriented_outward_on_a_sphere(sphere_points):
    pts, _ = sphere_points
    nrm = pc.estimate_normals(pts)
    np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-9)
    assert np.all(np.einsum("ij,ij->i", nrm, pts) > 0.95)


def test_orientation_survives_random_initial_signs_on_a_torus():
    m = trimesh.creation.torus(major_radius=1.0, minor_radius=0.3, major_sections=64)
    pts = np.asarray(m.vertices)
    rng = np.random.default_rng(1)
    scrambled = pc.pca_normals(pts) * rng.choice([-1.0, 1.0], size=(len(pts), 1))
    nrm = pc.orient_normals(pts, scrambled)
    ring = pts.copy()
    ring[:, 2] = 0.0
    ring /= np.linalg.norm(ring, axis=1, keepdims=True)
    outward = pts - ring  # from the tube's core circle
    assert np.all(np.einsum("ij,ij->i", nrm, outward) > 0)


def test_orientation_of_a_noisy_thin_torus_flips_no_region():
    """A thin tube sampled with noise (0.4 spacings): propagating the sign along a spanning
    tree flipped 28 % of the points behind one misleading edge; the spectral signs none."""
    t = trimesh.creation.torus(1.0, 0.12, major_sections=80, minor_sections=12)
    torus = Shape.from_arrays(t.vertices, t.faces)
    spacing = np.median(pc.knn(torus.vertices, 1)[1])
    rng = np.random.default_rng(1)
    pts = torus.vertices + rng.normal(scale=0.4 * spacing, size=torus.vertices.shape)
    nrm = pc.orient_normals(pts, pc.pca_normals(pts))
    assert np.mean(np.einsum("ij,ij->i", nrm, torus.vertex_normals) < 0) < 0.005


def test_orientation_is_consistent_on_an_open_patch():
    pts, _ = jittered_patch()
    nrm = pc.estimate_normals(pts)
    assert np.all(nrm[:, 2] > 0.9) or np.all(nrm[:, 2] < -0.9)


def test_boundary_of_an_open_patch_is_its_edge():
    pts, on_edge = jittered_patch()
    found = np.zeros(len(pts), dtype=bool)
    found[pc.detect_boundary(pts, pc.estimate_normals(pts))] = True
    np.testing.assert_array_equal(found, on_edge)


def test_closed_surfaces_have_no_boundary(sphere_points):
    pts, nrm = sphere_points
    assert len(pc.detect_boundary(pts, nrm)) == 0
    cloud = pc.point_cloud_shape(pts)
    assert len(cloud.boundary_vertices) == 0 and len(cloud.interior_vertices) == len(pts)


def test_sub_cloud_boundary_and_normals(sphere_points):
    pts, _ = sphere_points
    cloud = pc.point_cloud_shape(pts)
    sub, kept = cloud.submesh(pts[:, 2] > 0.0)
    np.testing.assert_array_equal(kept, np.flatnonzero(pts[:, 2] > 0.0))
    np.testing.assert_allclose(sub.vertex_normals, cloud.vertex_normals[kept])
    b = sub.vertices[sub.boundary_vertices]
    assert len(b) > 0.8 * 2 * math.pi / math.sqrt(4 * math.pi / len(pts))  # the equator
    assert np.all(b[:, 2] < 0.15)


def two_density_patch(gap: float, h: float = 0.05) -> np.ndarray:
    """A curved strip: a coarse half (spacing h across, h/3 along) and a fine half (h/4),
    ``gap * h`` apart. From 1.5 h up to about 3 h the 8-NN graph splits at the gap while the
    robust Laplacian's 30-neighbour triangulations still span it (one surface, sampled
    unevenly, like the SHREC'16 wolf's eyes); at 6 h the halves are two surfaces."""
    u, v = np.meshgrid(np.arange(0, 0.5, h), np.arange(0, 1 + 1e-9, h / 3))
    coarse = np.c_[u.ravel(), v.ravel()]
    start = coarse[:, 0].max() + gap * h
    u, v = np.meshgrid(np.arange(start, 1.0, h / 4), np.arange(0, 1 + 1e-9, h / 4))
    uv = np.r_[coarse, np.c_[u.ravel(), v.ravel()]]
    return np.c_[uv, 0.1 * np.sin(2 * uv[:, 0])]


def knn_components(points: np.ndarray) -> int:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    e, n = pc.knn_edges(points), len(points)
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[0]


def test_unevenly_sampled_surface_is_one_component():
    pts = two_density_patch(gap=2.0)
    assert knn_components(pts) == 2  # the k-NN graph alone falls apart
    cloud = pc.point_cloud_shape(pts)
    assert cloud.n_components == 1
    added = {tuple(e) for e in cloud.edges} - {tuple(e) for e in pc.knn_edges(pts)}
    assert len(added) == 1  # one bridge, across the gap
    (a, b) = next(iter(added))
    assert (pts[a, 0] < 0.5) != (pts[b, 0] < 0.5)


def test_separate_surfaces_stay_separate_components():
    cloud = pc.point_cloud_shape(two_density_patch(gap=6.0))
    assert cloud.n_components == 2
    np.testing.assert_array_equal(
        np.sort(cloud.edges, axis=0), np.sort(pc.knn_edges(cloud.vertices), axis=0)
    )


def test_a_cloud_part_with_a_separate_closed_piece_is_refused_naming_the_file(sphere_points):
    pts, _ = sphere_points
    patch, _ = jittered_patch()
    part = pc.point_cloud_shape(np.r_[0.3 * pts + [5.0, 0.0, 0.0], patch], source="part.xyz")
    full = pc.point_cloud_shape(pts, source="full.xyz")
    with pytest.raises(InputError, match=r"^part\.xyz: 1 of the 2 connected components"):
        check_problem(full, [part])


# ---- operators, geodesics ----------------------------------------------------------------


def test_sphere_cloud_area_and_spectrum(sphere_points):
    pts, _ = sphere_points
    cloud = pc.point_cloud_shape(pts)
    assert cloud.area == pytest.approx(4 * math.pi, rel=0.02)
    evals, evecs = cloud.eigenpairs(4)
    assert abs(evals[0]) < 1e-6
    np.testing.assert_allclose(evals[1:], 2.0, rtol=0.05)  # l(l + 1) for l = 1
    np.testing.assert_allclose(evecs.T @ (cloud.mass[:, None] * evecs), np.eye(4), atol=1e-8)


def test_dirichlet_spectrum_of_a_square_patch():
    pts, _ = jittered_patch(n=40)
    pts[:, 2] = 0.0
    cloud = pc.point_cloud_shape(pts)
    lam = cloud.dirichlet_eigenpairs(3)[0]
    # Unit square: pi^2 (a^2 + b^2) = 2 pi^2, 5 pi^2, 5 pi^2. The boundary points lie on the
    # square's edge, as mesh boundary vertices do.
    np.testing.assert_allclose(lam, math.pi**2 * np.array([2.0, 5.0, 5.0]), rtol=0.06)


def test_heat_geodesics_on_a_sphere_cloud(sphere_points):
    pts, _ = sphere_points
    cloud = pc.point_cloud_shape(pts)
    ev = GeodesicEvaluator(cloud)
    top = int(np.argmax(pts[:, 2]))
    d = ev.distances_from([top])[0]
    exact = np.arccos(np.clip(pts @ pts[top], -1, 1))
    assert np.mean(np.abs(d - exact)) < 0.05
    assert pc.heat_geodesic_diameter(cloud) == pytest.approx(math.pi, rel=0.05)


# ---- Mumford-Shah --------------------------------------------------------------------------


def test_point_cloud_mumford_shah_gradient_and_length():
    # Jittered: on an exact grid the cocircular neighbourhoods make robust-laplacian's local
    # triangulations overlap (area 1.33 instead of 1).
    square = grid(41)
    rng = np.random.default_rng(3)
    inner = (square.vertices[:, :2].min(axis=1) > 0) & (square.vertices[:, :2].max(axis=1) < 1)
    v = square.vertices.copy()
    v[inner, :2] += rng.uniform(-0.004, 0.004, size=(int(inner.sum()), 2))
    mesh = Shape.from_arrays(v, square.faces)
    cloud = pc.as_point_cloud(mesh)
    assert cloud.area == pytest.approx(1.0, rel=0.02)
    ms_cloud, ms_mesh = MumfordShah(cloud), MumfordShah(mesh)
    x = mesh.vertices[:, 0]
    z = 3.0 * np.tanh((x - 0.5) / 0.08)  # a smooth step across the line x = 0.5
    e_cloud, _ = ms_cloud.energy_and_grad(z)
    e_mesh, _ = ms_mesh.energy_and_grad(z)
    assert e_cloud == pytest.approx(e_mesh, rel=0.05)
    # Gradient at a rough z (where flat, sqrt(· + δ²) is too curved for finite differences).
    rng = np.random.default_rng(0)
    z = z + rng.normal(scale=0.5, size=z.shape)
    _, g = ms_cloud.energy_and_grad(z)
    d = rng.normal(size=z.shape)
    h = 1e-6
    fd = (ms_cloud.energy_and_grad(z + h * d)[0] - ms_cloud.energy_and_grad(z - h * d)[0]) / (2 * h)
    assert fd == pytest.approx(float(g @ d), rel=1e-5)


# ---- export, end to end --------------------------------------------------------------------


def test_segmentation_of_a_cloud_is_a_ply_point_cloud(tmp_path, sphere_points):
    pts, _ = sphere_points
    cloud = pc.point_cloud_shape(pts)
    labels = (pts[:, 2] > 0).astype(np.int64)
    path = tmp_path / "segmentation.ply"
    write_segmentation_ply(path, cloud, labels)
    assert b"element face" not in path.read_bytes()[:400]
    verts, faces, lab, rgb = read_segmentation_ply(path)
    assert faces.shape == (0, 3)
    np.testing.assert_array_equal(lab, labels)
    again = load_mesh(path)
    assert again.is_point_cloud and again.n_vertices == len(pts)


def capsule(bend: float = 0.0) -> Shape:
    """A capsule (~1600 vertices), optionally bent (same vertices).

    Subdivided to short edges: trimesh's capsule has no vertices along its cylinder, which no
    point cloud can stand for.
    """
    m = trimesh.creation.capsule(height=2.0, radius=0.5, count=[16, 16])
    m.merge_vertices()
    v, f = trimesh.remesh.subdivide_to_size(m.vertices, m.faces, max_edge=0.2)
    v = np.asarray(v, dtype=float).copy()
    v[:, 0] *= 1.3
    if bend:
        th = bend * v[:, 2]
        v[:, 0] = v[:, 0] * np.cos(th)
        v[:, 2] = v[:, 2] + 0.2 * bend * v[:, 2] ** 2
    return Shape.from_arrays(v, f, name="capsule")


def test_point_cloud_matching_end_to_end_is_close_to_the_mesh(tmp_path):
    full = capsule()
    src = capsule(0.5)
    prob = make_multipart(src, full, GroundTruth.from_map(np.arange(src.n_vertices)), m=2, seed=0)
    cfg = fast_test_config()
    ev = GeodesicEvaluator(full)
    errors = {}
    for kind in ("mesh", "cloud"):
        f = full if kind == "mesh" else pc.as_point_cloud(full)
        parts = prob.parts if kind == "mesh" else [pc.as_point_cloud(p) for p in prob.parts]
        res = match(f, parts, cfg)
        assert all(r.p2p.shape == (p.n_vertices,) for r, p in zip(res.parts, parts, strict=True))
        errs = [ev.errors(r.p2p, g.vertex_map) for r, g in zip(res.parts, prob.gts, strict=True)]
        errors[kind] = summarize_errors(np.concatenate(errs))["mean_geodesic_error"]
        if kind == "cloud":  # exports: one .map row per part point, a PLY point cloud
            files = export_result(tmp_path / "out", f, parts, res)
            for i, part in enumerate(parts, start=1):
                rows = np.loadtxt(files[f"map_{i}"], dtype=np.int64)
                np.testing.assert_array_equal(rows, res.parts[i - 1].p2p)
                assert len(rows) == part.n_vertices
            seg = load_mesh(files["segmentation"])
            assert seg.is_point_cloud and seg.n_vertices == full.n_vertices
            np.testing.assert_array_equal(
                read_segmentation_ply(files["segmentation"])[2], res.labels
            )
            # Each part's region on the full cloud has about the part's area.
            for i, part in enumerate(parts, start=1):
                region_area = f.mass[res.labels == i].sum()
                assert 0.5 * part.area < region_area < 1.5 * part.area
    # The capsule's symmetries and the fast configuration make both errors large (about 0.3
    # here); the cloud's stays close to the mesh's.
    assert errors["cloud"] < max(1.5 * errors["mesh"], 0.05), errors


# ---- fuzzing -------------------------------------------------------------------------------

CLOUD_FUZZ = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


@pytest.fixture(scope="module")
def valid_cloud_files(tmp_path_factory):
    """Valid small clouds in every format: suffix -> bytes."""
    folder = tmp_path_factory.mktemp("clouds")
    pts = fibonacci_sphere(60)
    out = {
        ".xyz": "\n".join(" ".join(f"{x:.6g}" for x in r) for r in pts).encode(),
        ".pts": (f"{len(pts)}\n" + "\n".join(" ".join(map(str, r)) for r in pts)).encode(),
        ".ply": trimesh.exchange.ply.export_ply(trimesh.PointCloud(pts), encoding="binary"),
    }
    npy = folder / "c.npy"
    np.save(npy, np.hstack([pts, pts]))
    out[".npy"] = npy.read_bytes()
    return out


@CLOUD_FUZZ
@given(data=st.data())
def test_cloud_readers_on_corrupted_files_raise_only_mesh_error(
    tmp_path_factory, valid_cloud_files, data
):
    suffix = data.draw(st.sampled_from(sorted(valid_cloud_files)))
    raw = bytearray(valid_cloud_files[suffix])
    action = data.draw(st.sampled_from(["truncate", "flip", "garbage"]))
    if action == "truncate":
        raw = raw[: data.draw(st.integers(0, len(raw)))]
    elif action == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            raw[data.draw(st.integers(0, len(raw) - 1))] = data.draw(st.integers(0, 255))
    else:
        raw = bytearray(data.draw(st.binary(max_size=300)))
    path = tmp_path_factory.mktemp("fuzz") / f"cloud{suffix}"
    path.write_bytes(bytes(raw))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            shape = load_mesh(path)
        except MeshError as exc:
            assert str(path) in str(exc)
            return
    assert shape.n_vertices >= pc.MIN_POINTS and np.isfinite(shape.vertices).all()


# ---- normal sign of a part cloud -----------------------------------------------------------


def dented_blob() -> tuple[Shape, Shape]:
    """An ellipsoid with a deep dent, and the dent as an open piece (a bowl, 251 vertices)."""
    sphere = icosphere(4)
    v = np.asarray(sphere.vertices) * [1.3, 1.0, 0.8]
    r = np.linalg.norm(v - [0.0, 0.0, 0.8], axis=1)
    v = v - 0.45 * np.exp(-((r / 0.45) ** 2))[:, None] * v / np.linalg.norm(v, axis=1)[:, None]
    mesh = Shape.from_arrays(v, sphere.faces, name="blob")
    return mesh, mesh.submesh(r < 0.7, name="dent")[0]


def test_part_cloud_normals_get_the_sign_whose_descriptors_agree_with_the_full_shape():
    """The centroid test points a bowl-shaped part's normals inwards as a whole; the solver's
    SHOT of the part must use the sign that matches the full shape (the outward one)."""
    from spfc_core import descriptors as dsc
    from spfc_core.mesh import normalize_together
    from spfc_core.solver import compute_descriptors

    mesh, dent = dented_blob()
    full, (part,), _ = normalize_together(pc.as_point_cloud(mesh), [pc.as_point_cloud(dent)])
    # premise: the estimate is flipped as a whole on the part, right on the closed full shape
    assert np.mean(np.einsum("ij,ij->i", part.vertex_normals, dent.vertex_normals)) < -0.9
    assert np.mean(np.einsum("ij,ij->i", full.vertex_normals, mesh.vertex_normals)) > 0.9
    cfg = dataclasses.replace(MatchConfig().solver.descriptors, shot_sign="signed")
    assert cfg.kind == "shot"
    G, (F,) = compute_descriptors(full, [part], cfg, None, None, None)
    kw = dict(
        radius=dsc.shot_radius(full, cfg.shot_radius),
        n_bins=cfg.shot_bins,
        variant=cfg.shot_variant,
    )
    outward = dsc.shot(part, normals=-np.asarray(part.vertex_normals), **kw)
    np.testing.assert_allclose(F, outward)
    assert pc.descriptor_agreement(outward, G) > pc.descriptor_agreement(dsc.shot(part, **kw), G)
    # meshes, and clouds whose file gave normals, are computed as given
    _, (F_mesh,) = compute_descriptors(full, [dent], cfg, None, None, None)
    np.testing.assert_allclose(F_mesh, dsc.shot(dent, **kw))
    given = Shape(part.vertices, part.faces, point_normals=part.vertex_normals)
    _, (F_given,) = compute_descriptors(full, [given], cfg, None, None, None)
    np.testing.assert_allclose(F_given, dsc.shot(given, **kw))


# ---- sign-invariant SHOT for clouds --------------------------------------------------------


def finned_blob() -> Shape:
    """A closed surface with a thin fin (an ellipsoid squashed to 0.04 along x where y > 0.3):
    a k-NN set on the fin spans both of its sides, so estimated normal signs go wrong there."""
    sphere = icosphere(5)
    v = np.asarray(sphere.vertices, dtype=np.float64).copy()
    fin = v[:, 1] > 0.3
    v[fin, 0] *= 0.04
    v[:, 1] *= 1.8
    return Shape.from_arrays(v, sphere.faces, name="finned")


def test_unsigned_shot_ignores_the_signs_of_the_normals():
    from spfc_core import descriptors as dsc

    mesh = finned_blob()
    cloud = pc.as_point_cloud(mesh)
    radius = dsc.shot_radius(mesh, 0.05)
    rng = np.random.default_rng(0)
    flips = rng.choice([-1.0, 1.0], size=(cloud.n_vertices, 1))
    nrm = np.asarray(cloud.vertex_normals)
    unsigned = dsc.shot(cloud, radius, normals=nrm, sign_invariant=True)
    np.testing.assert_allclose(
        dsc.shot(cloud, radius, normals=flips * nrm, sign_invariant=True), unsigned, atol=1e-12
    )
    signed = dsc.shot(cloud, radius, normals=nrm)
    assert np.abs(dsc.shot(cloud, radius, normals=flips * nrm) - signed).max() > 0.1
    assert np.allclose(np.linalg.norm(unsigned, axis=1), 1.0)


def test_unsigned_shot_matches_a_thin_fin_whose_estimated_signs_fail():
    """On the fin the estimated normals have both signs against the mesh's (premise), and the
    part's disagree with the full shape's: signed SHOT matches the fin's points poorly, the
    solver's default (unsigned for clouds with estimated normals) as well as elsewhere."""
    from scipy.spatial import cKDTree

    from spfc_core.mesh import normalize_together
    from spfc_core.solver import compute_descriptors

    mesh = finned_blob()
    dot = np.einsum("ij,ij->i", pc.as_point_cloud(mesh).vertex_normals, mesh.vertex_normals)
    fin = np.abs(mesh.vertices[:, 0]) < 0.05
    assert np.mean(dot[fin] < 0) > 0.02 and np.mean(dot[~fin] < 0) < 0.01  # premise
    keep = mesh.vertices[:, 1] > 0.3
    piece = mesh.submesh(keep, name="piece")[0]
    full, (part,), _ = normalize_together(pc.as_point_cloud(mesh), [pc.as_point_cloud(piece)])
    truth = full.vertices[np.flatnonzero(keep)]
    on_fin = fin[keep]
    errors = {}
    for sign in ("signed", "auto"):
        cfg = dataclasses.replace(MatchConfig().solver.descriptors, shot_sign=sign)
        G, (F,) = compute_descriptors(full, [part], cfg, None, None, None)
        nearest = cKDTree(G).query(F)[1]
        errors[sign] = np.linalg.norm(full.vertices[nearest] - truth, axis=1)[on_fin].mean()
    # measured: signed 0.091, unsigned 0.0095 (area-normalised units)
    assert errors["auto"] < 0.3 * errors["signed"], errors


def test_problems_with_an_estimated_cloud_get_unsigned_shot_everywhere():
    from spfc_core import descriptors as dsc
    from spfc_core.cloud_normals import unsigned_shot_wanted
    from spfc_core.mesh import normalize_together
    from spfc_core.solver import compute_descriptors

    mesh, dent = dented_blob()
    cfg = MatchConfig().solver.descriptors
    assert cfg.shot_sign == "auto"
    full, (part,), _ = normalize_together(mesh, [pc.as_point_cloud(dent)])
    kw = dict(radius=dsc.shot_radius(full, cfg.shot_radius), n_bins=cfg.shot_bins)
    G, (F,) = compute_descriptors(full, [part], cfg, None, None, None)
    np.testing.assert_allclose(G, dsc.shot(full, sign_invariant=True, **kw))
    np.testing.assert_allclose(F, dsc.shot(part, sign_invariant=True, **kw))
    # meshes only, or clouds whose file gave normals: signed
    given = Shape(part.vertices, part.faces, point_normals=part.vertex_normals)
    assert not unsigned_shot_wanted(full, [given]) and not unsigned_shot_wanted(full, [dent])
    assert unsigned_shot_wanted(full, [dent], "unsigned")
    assert not unsigned_shot_wanted(full, [part], "signed")
    G_mesh, _ = compute_descriptors(full, [given], cfg, None, None, None)
    np.testing.assert_allclose(G_mesh, dsc.shot(full, **kw))
