"""The committed demo assets in ``assets/demo/`` (made by ``assets/make_demo.py``)."""

from __future__ import annotations

import importlib.util
import itertools
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from spfc_core import load_mesh
from spfc_core.errors import MeshWarning
from spfc_core.mesh import Shape

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "assets" / "demo"
PARTS = ("part_1", "part_2", "part_3")


def _load(path: Path) -> Shape:
    with warnings.catch_warnings():
        warnings.simplefilter("error", MeshWarning)
        return load_mesh(path)


def _off_vertex_count(path: Path) -> int:
    with open(path) as fh:
        assert fh.readline().strip() == "OFF"
        return int(fh.readline().split()[0])


@pytest.fixture(scope="module")
def full() -> Shape:
    return _load(DEMO / "full.off")


@pytest.fixture(scope="module")
def parts() -> list[Shape]:
    return [_load(DEMO / f"{name}.off") for name in PARTS]


@pytest.fixture(scope="module")
def maps() -> list[np.ndarray]:
    return [np.loadtxt(DEMO / f"{name}.map", dtype=np.int64, ndmin=1) for name in PARTS]


def _edge_ratios(part: Shape, full: Shape, gt: np.ndarray) -> np.ndarray:
    e = part.edges
    lp = np.linalg.norm(part.vertices[e[:, 0]] - part.vertices[e[:, 1]], axis=1)
    lf = np.linalg.norm(full.vertices[gt[e[:, 0]]] - full.vertices[gt[e[:, 1]]], axis=1)
    return lf / lp


def test_files_present() -> None:
    names = ["full.off", "full_uv.npy", "README.md"]
    names += [f"{p}.{ext}" for p in PARTS for ext in ("off", "map")]
    for name in names:
        assert (DEMO / name).is_file(), name
    total = sum((DEMO / n).stat().st_size for n in names)
    assert total < 3 * 2**20


def test_full_is_a_closed_genus0_surface(full: Shape) -> None:
    assert 5000 <= full.n_vertices <= 10000
    assert full.n_vertices == _off_vertex_count(DEMO / "full.off")
    assert full.n_components == 1
    assert len(full.boundary_edges) == 0
    assert len(full.nonmanifold_edges) == 0
    assert full.n_vertices - len(full.edges) + full.n_faces == 2


def test_full_is_not_mirror_symmetric(full: Shape) -> None:
    v = full.vertices - full.vertices.mean(0)
    from scipy.spatial import cKDTree

    tree = cKDTree(v)
    scale = np.sqrt(full.area)
    for axis in (0, 1):  # front/back and left/right mirrors
        mirrored = v.copy()
        mirrored[:, axis] *= -1
        d = tree.query(mirrored)[0]
        assert np.median(d) > 0.01 * scale


def test_parts_are_connected_with_boundary(full: Shape, parts: list[Shape]) -> None:
    for name, part in zip(PARTS, parts, strict=True):
        assert part.n_vertices == _off_vertex_count(DEMO / f"{name}.off"), name
        assert 500 <= part.n_vertices < full.n_vertices, name
        assert part.n_components == 1, name
        assert len(part.boundary_edges) > 0, name
        assert len(part.nonmanifold_edges) == 0, name
        # Simple boundary loops: every boundary vertex has exactly two boundary edges.
        deg = np.bincount(part.boundary_edges.ravel())
        assert set(deg[deg > 0].tolist()) == {2}, name


def test_part_areas(full: Shape, parts: list[Shape]) -> None:
    fractions = np.array([p.area for p in parts]) / full.area
    assert 0.9 <= fractions.sum() <= 1.0
    assert fractions.min() > 0.2


def test_maps_match_parts(full: Shape, parts: list[Shape], maps: list[np.ndarray]) -> None:
    for name, part, gt in zip(PARTS, parts, maps, strict=True):
        assert gt.shape == (part.n_vertices,), name
        assert gt.min() >= -1 and gt.max() < full.n_vertices, name
        assert np.mean(gt >= 0) > 0.99, name


def test_ground_truth_is_near_isometric(
    full: Shape, parts: list[Shape], maps: list[np.ndarray]
) -> None:
    rng = np.random.default_rng(0)
    for name, part, gt in zip(PARTS, parts, maps, strict=True):
        assert np.all(gt >= 0), "ratios below assume a complete map"
        ratio = _edge_ratios(part, full, gt)
        assert 0.85 <= np.median(ratio) <= 1.15, name
        assert np.mean(ratio > 3.0) < 0.02, name
        random = _edge_ratios(part, full, rng.integers(0, full.n_vertices, part.n_vertices))
        assert np.median(random) > 10.0, name


def test_part_images_are_disjoint(maps: list[np.ndarray]) -> None:
    images = [set(gt[gt >= 0].tolist()) for gt in maps]
    for a, b in itertools.combinations(images, 2):
        assert len(a & b) <= 0.02 * min(len(a), len(b))


def test_uv(full: Shape) -> None:
    uv = np.load(DEMO / "full_uv.npy")
    assert uv.shape == (full.n_vertices, 2)
    assert uv.dtype == np.float32
    assert np.isfinite(uv).all() and uv.min() >= 0.0 and uv.max() <= 1.0
    # Smooth away from the seam: almost every edge changes UV by little.
    jump = np.abs(uv[full.edges[:, 0]] - uv[full.edges[:, 1]]).max(1)
    assert np.mean(jump < 0.1) > 0.97


def _generator():
    """Import ``assets/make_demo.py`` (not a package module) by path."""
    if "make_demo" in sys.modules:
        return sys.modules["make_demo"]
    spec = importlib.util.spec_from_file_location("make_demo", ROOT / "assets" / "make_demo.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules["make_demo"] = module  # dataclasses need the module registered
    spec.loader.exec_module(module)
    return module


def test_marching_tetrahedra_is_closed_manifold() -> None:
    md = _generator()
    lo = np.array([-1.55, -0.52, -1.02])
    verts, faces = md.marching_tetrahedra(lo, 0.06, (51, 19, 35))
    md.check_closed(verts, faces, "coarse creature")
    with warnings.catch_warnings():
        warnings.simplefilter("error", MeshWarning)
        shape = Shape.from_arrays(verts, faces)
    # Outward orientation: positive enclosed volume.
    v, f = shape.vertices, shape.faces
    vol = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6
    assert vol > 0


def test_skinning_moves_limbs_not_torso() -> None:
    md = _generator()
    torso = np.array([[0.0, 0.0, 0.29], [0.0, 0.28, 0.02]])
    foot = np.array([[0.45, 0.23, -0.84]])
    assert np.linalg.norm(md.skin(torso) - torso, axis=1).max() < 0.01
    assert np.linalg.norm(md.skin(foot) - foot) > 0.1


@pytest.mark.slow
def test_generator_reproduces_counts(tmp_path: Path, full: Shape, parts: list[Shape]) -> None:
    pytest.importorskip("pymeshlab")
    md = _generator()
    stats = md.build(tmp_path)
    assert abs(stats["full_vertices"] - full.n_vertices) <= 0.01 * full.n_vertices
    for st, part in zip(stats["parts"], parts, strict=True):
        assert abs(st["vertices"] - part.n_vertices) <= 0.02 * part.n_vertices
    _load(tmp_path / "full.off")
