import numpy as np
import pytest

from tests.meshgen import grid, icosphere


def test_sphere_eigenvalues_and_multiplicities():
    radius = 2.0
    s = icosphere(4, radius=radius)
    evals, evecs = s.eigenpairs(25)
    expected = np.concatenate([[l * (l + 1)] * (2 * l + 1) for l in range(5)]) / radius**2
    assert evals[0] == pytest.approx(0.0, abs=1e-8)
    np.testing.assert_allclose(evals[1:], expected[1:], rtol=0.01)
    # multiplicities: gaps inside each band tiny, gaps between bands large
    gaps = np.diff(evals) * radius**2
    band_ends = {0, 3, 8, 15}
    for i, g in enumerate(gaps):
        if i in band_ends:
            assert g > 1.5
        else:
            assert g < 0.05
    # mass-orthonormal
    gram = evecs.T @ (s.mass[:, None] * evecs)
    np.testing.assert_allclose(gram, np.eye(25), atol=1e-8)


def test_eigenvalues_scale_with_area():
    a = icosphere(3)
    b = a.scaled(10.0)
    ea, _ = a.eigenpairs(10)
    eb, vb = b.eigenpairs(10)
    np.testing.assert_allclose(eb[1:], ea[1:] / 100.0, rtol=1e-8)
    gram = vb.T @ (b.mass[:, None] * vb)
    np.testing.assert_allclose(gram, np.eye(10), atol=1e-8)


def test_dirichlet_square_spectrum():
    s = grid(41, size=1.0)
    evals, evecs = s.dirichlet_eigenpairs(6)
    expected = np.pi**2 * np.array([2, 5, 5, 8, 10, 10])
    np.testing.assert_allclose(evals, expected, rtol=0.01)
    assert np.all(evecs[s.boundary_vertices] == 0)
    gram = evecs.T @ (s.mass[:, None] * evecs)
    np.testing.assert_allclose(gram, np.eye(6), atol=1e-8)


def test_neumann_square_spectrum():
    s = grid(41, size=1.0)
    evals, _ = s.eigenpairs(6)
    expected = np.pi**2 * np.array([0, 1, 1, 2, 4, 4])
    np.testing.assert_allclose(evals, expected, rtol=0.01, atol=1e-8)


def test_eigen_cache_reuses_larger_k():
    s = icosphere(3)
    e20, v20 = s.eigenpairs(20)
    e5, v5 = s.eigenpairs(5)
    assert np.shares_memory(v5, v20)
    np.testing.assert_array_equal(e5, e20[:5])
