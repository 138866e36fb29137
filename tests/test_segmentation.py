"""Tests of the segmentation terms (spfc_core.segmentation)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import erf

from spfc_core import InputError, Shape
from spfc_core.segmentation import MumfordShah, SegmentationConfig, SegmentationTerms


def square_grid(n: int, size: float = 1.0, jitter: float = 0.0, bump: float = 0.0) -> Shape:
    """(n×n)-vertex triangulated square [0, size]^2 (interior jitter, optional z-bump)."""
    rng = np.random.default_rng(3)
    xs, ys = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n), indexing="ij")
    v = np.c_[xs.ravel(), ys.ravel(), np.zeros(n * n)]
    if jitter:
        inner = (v[:, 0] > 0) & (v[:, 0] < size) & (v[:, 1] > 0) & (v[:, 1] < size)
        v[inner, :2] += jitter * size / (n - 1) * rng.uniform(-1, 1, (int(inner.sum()), 2))
    if bump:
        v[:, 2] = bump * size * np.sin(np.pi * v[:, 0] / size) * np.sin(np.pi * v[:, 1] / size)
    idx = np.arange(n * n).reshape(n, n)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return Shape.from_arrays(v, np.r_[np.c_[a, b, c], np.c_[a, c, d]], name="square")


@pytest.fixture(scope="module")
def mesh() -> Shape:
    return square_grid(15, jitter=0.25, bump=0.2)


def _fd(fun, x: np.ndarray, g: np.ndarray, seed: int = 0, h: float = 1e-6) -> float:
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(3):
        d = rng.standard_normal(x.shape)
        fd = (fun(x + h * d) - fun(x - h * d)) / (2 * h)
        worst = max(worst, abs(fd - np.sum(g * d)) / max(abs(fd), 1e-12))
    return worst


def test_ms_gradient(mesh):
    ms = MumfordShah(mesh)
    z = 2.0 * np.random.default_rng(1).standard_normal(mesh.n_vertices)
    _, g = ms.energy_and_grad(z)
    assert _fd(lambda x: ms.energy_and_grad(x)[0], z, g) < 1e-5


def test_ms_gradient_near_flat_triangles(mesh):
    """Smoothing keeps the energy differentiable where z is locally constant."""
    ms = MumfordShah(mesh, delta=1e-3)
    z = np.where(mesh.vertices[:, 0] > 0.5, 0.3, -0.2)
    _, g = ms.energy_and_grad(z)
    assert np.all(np.isfinite(g))
    assert _fd(lambda x: ms.energy_and_grad(x)[0], z, g, h=1e-7) < 1e-4


def test_ms_sharp_indicator_axis_line():
    """v ∈ {0, 1} (z = ±3) split along a grid line: MS = ξ(0) · length exactly."""
    n = 21
    sq = square_grid(n)
    h = 1.0 / (n - 1)
    x0 = 0.5 + 0.5 * h  # between two vertex columns
    z = np.where(sq.vertices[:, 0] < x0, 3.0, -3.0)
    e, _ = MumfordShah(sq, sigma=0.2, delta=0.0).energy_and_grad(z)
    xi0 = np.exp(-0.25 / (2 * 0.2**2))
    assert e == pytest.approx(xi0 * 1.0, rel=1e-12)  # length 1 on the unit square (area 1)


def test_ms_coarea_smooth_ramp():
    """v ramps 0 -> 1 across a straight line: MS ≈ σ√(2π) erf(1/(2σ√2)) · length (co-area)."""
    sq = square_grid(81)
    sigma = 0.2
    const = sigma * np.sqrt(2 * np.pi) * erf(0.5 / (sigma * np.sqrt(2)))
    assert const == pytest.approx(0.4951, abs=1e-4)
    x, y = sq.vertices[:, 0], sq.vertices[:, 1]
    ms = MumfordShah(sq, sigma=sigma)
    t = np.linspace(0.0, 1.0, 2001)
    xi = np.exp(-((t - 0.5) ** 2) / (2 * sigma**2))
    # level set v = t of the diagonal ramp is the line x + y = 1 + 0.2√2 (t - ½), length
    # √2 (1 - |0.2√2 (t - ½)|) inside the square: co-area integral ∫ ξ(t) ℓ(t) dt
    diag_len = np.sqrt(2.0) * (1.0 - np.abs(0.2 * np.sqrt(2.0) * (t - 0.5)))
    diag_expected = float(
        np.sum(0.5 * (xi[1:] * diag_len[1:] + xi[:-1] * diag_len[:-1])) * (t[1] - t[0])
    )
    for dist, expected in ((x - 0.5, const), ((x + y - 1.0) / np.sqrt(2.0), diag_expected)):
        v = np.clip(dist / 0.2 + 0.5, 0.0, 1.0)  # ramp width 0.2 (16 edges)
        e, _ = ms.energy_and_grad(6.0 * (v - 0.5))
        assert e == pytest.approx(expected, rel=0.01)
    # ramp width does not matter (co-area), only the level-set length
    v = np.clip((x - 0.5) / 0.4 + 0.5, 0.0, 1.0)
    assert ms.energy_and_grad(6.0 * (v - 0.5))[0] == pytest.approx(const, rel=0.02)


def test_ms_scale_invariance(mesh):
    z = np.random.default_rng(2).standard_normal(mesh.n_vertices)
    e1, g1 = MumfordShah(mesh).energy_and_grad(z)
    e10, g10 = MumfordShah(mesh.scaled(10.0)).energy_and_grad(z)
    assert e10 == pytest.approx(e1, rel=1e-9)
    assert np.allclose(g10, g1, rtol=1e-7, atol=1e-12)


def _stack(mesh: Shape, m: int, seed: int = 4) -> np.ndarray:
    return 1.5 * np.random.default_rng(seed).standard_normal((m + 1, mesh.n_vertices))


def test_partition_zero_for_valid_partition(mesh):
    terms = SegmentationTerms(mesh, [0.3])
    z = np.random.default_rng(5).standard_normal(mesh.n_vertices)
    Z = np.vstack([-z, z])  # η(-z) + η(z) = 1
    p, gp = terms.partition(Z)
    assert p == pytest.approx(0.0, abs=1e-28)
    assert np.abs(gp).max() < 1e-14
    # and positive with the expected value for a uniform violation η_sum = 1 + 0.5
    Z2 = np.vstack([np.full(mesh.n_vertices, 30.0), np.zeros(mesh.n_vertices)])
    assert terms.partition(Z2)[0] == pytest.approx(0.5 * 0.25, rel=1e-12)


def test_area_zero_when_matching(mesh):
    Z = _stack(mesh, 2)
    eta = 0.5 * (np.tanh(Z) + 1)
    areas = eta[1:] @ mesh.mass
    terms = SegmentationTerms(mesh, areas)
    a, ga = terms.area_terms(Z)
    assert np.allclose(a, 0.0, atol=1e-28)
    assert np.abs(ga).max() < 1e-14
    a2, _ = SegmentationTerms(mesh, areas + 0.1 * mesh.area).area_terms(Z)
    assert np.allclose(a2, 0.01)


def test_full_energy_gradient_and_terms(mesh):
    cfg = SegmentationConfig(ms_weight=2.0, partition_weight=30.0, area_weight=5.0)
    terms = SegmentationTerms(mesh, [0.2 * mesh.area, 0.5 * mesh.area], cfg)
    Z = _stack(mesh, 2)
    e, g, parts = terms.energy_and_grad(Z)
    assert g.shape == Z.shape
    assert e == pytest.approx(
        2.0 * parts["mumford_shah"] + 30.0 * parts["partition"] + 5.0 * parts["area"]
    )
    assert parts["mumford_shah"] == pytest.approx(sum(parts[f"mumford_shah_{i}"] for i in range(3)))
    assert "area_0" not in parts  # the null segment has no area term
    assert _fd(lambda x: terms.energy_and_grad(x)[0], Z, g) < 1e-5
    # the null row gets no area gradient
    _, ga = terms.area_terms(Z)
    assert np.all(ga[0] == 0)


def test_terms_scale_invariance(mesh):
    Z = _stack(mesh, 2)
    areas = np.array([0.2, 0.4]) * mesh.area
    e1, g1, t1 = SegmentationTerms(mesh, areas).energy_and_grad(Z)
    e10, g10, t10 = SegmentationTerms(mesh.scaled(10.0), areas * 100).energy_and_grad(Z)
    assert e10 == pytest.approx(e1, rel=1e-9)
    for key in t1:
        assert t10[key] == pytest.approx(t1[key], rel=1e-8, abs=1e-15)
    assert np.allclose(g10, g1, rtol=1e-7, atol=1e-12)


def test_input_errors(mesh):
    with pytest.raises(InputError, match="part_areas"):
        SegmentationTerms(mesh, [0.2, -1.0])
    terms = SegmentationTerms(mesh, [0.2, 0.3])
    with pytest.raises(InputError, match=rf"\(3, {mesh.n_vertices}\)"):
        terms.energy_and_grad(np.zeros((2, mesh.n_vertices)))
    with pytest.raises(InputError, match="sigma"):
        MumfordShah(mesh, sigma=0.0)
    with pytest.raises(InputError, match=rf"\({mesh.n_vertices},\)"):
        MumfordShah(mesh).energy_and_grad(np.zeros(3))
