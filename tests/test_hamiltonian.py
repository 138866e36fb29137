"""Tests of the Hamiltonian part regulariser (spfc_core.hamiltonian)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from spfc_core import InputError, Shape
from spfc_core.hamiltonian import (
    ExactHamiltonianSolver,
    HamiltonianConfig,
    PartRegularizer,
    PartRegularizerSet,
    ReducedHamiltonianBasis,
    region_spectral_mismatch,
)
from spfc_core.localization import bump_starts, localize_by_spectrum


def grid_shape(
    nx: int, ny: int, lx: float, ly: float, jitter: float = 0.0, seed: int = 0, bump: float = 0.0
) -> Shape:
    """Triangulated rectangle [0, lx] × [0, ly], interior vertices jittered, optional z-bump."""
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.linspace(0, lx, nx), np.linspace(0, ly, ny), indexing="ij")
    v = np.c_[xs.ravel(), ys.ravel(), np.zeros(nx * ny)]
    if jitter:
        inner = (xs.ravel() > 0) & (xs.ravel() < lx) & (ys.ravel() > 0) & (ys.ravel() < ly)
        h = min(lx / (nx - 1), ly / (ny - 1))
        v[inner, :2] += jitter * h * rng.uniform(-1, 1, (int(inner.sum()), 2))
    if bump:
        v[:, 2] = bump * np.sin(np.pi * v[:, 0] / lx) * np.sin(np.pi * v[:, 1] / ly)
    idx = np.arange(nx * ny).reshape(nx, ny)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    return Shape.from_arrays(v, faces, name="grid")


@pytest.fixture(scope="module")
def full() -> Shape:
    # Aspect ratio 1 : 0.62 and a bump: well-separated low eigenvalues.
    return grid_shape(30, 19, 1.0, 0.62, jitter=0.2, bump=0.15)


@pytest.fixture(scope="module")
def part(full: Shape) -> Shape:
    mask = full.vertices[:, 0] < 0.55
    sub, _ = full.submesh(mask, name="left")
    return sub


def _corner_region(full: Shape) -> tuple[Shape, np.ndarray]:
    """A sub-mesh of ``full`` and the mask (n,) of its interior vertices on ``full``."""
    mask = (full.vertices[:, 0] > 0.3) & (full.vertices[:, 1] > 0.1)
    sub, kept = full.submesh(mask)
    inside = np.zeros(full.n_vertices, dtype=bool)
    inside[kept[sub.interior_vertices]] = True
    return sub, inside


def _fd_check(reg: PartRegularizer, z: np.ndarray, seed: int = 1, h: float = 1e-5) -> float:
    rng = np.random.default_rng(seed)
    _, g = reg.energy_and_grad(z)
    worst = 0.0
    for _ in range(3):
        d = rng.standard_normal(z.shape)
        fd = (reg.energy(z + h * d) - reg.energy(z - h * d)) / (2 * h)
        worst = max(worst, abs(fd - g @ d) / max(abs(fd), 1e-12))
    return worst


@pytest.mark.parametrize("mode", ["reduced", "exact"])
def test_gradient_matches_finite_differences(full, part, mode):
    cfg = HamiltonianConfig(k_h=6, basis_size=60, mode=mode, exact_tol=1e-13, resolve_band=0)
    reg = PartRegularizer(full, part, cfg)
    z = 1.5 * np.sin(3.0 * full.vertices[:, 0]) + 0.3 * np.cos(5.0 * full.vertices[:, 1])
    assert _fd_check(reg, z) < 1e-4


def test_gradient_sign_convention(full, part):
    """V ≈ 0 where z is large (η ≈ 1) and V ≈ τ where z is very negative."""
    reg = PartRegularizer(full, part, HamiltonianConfig(k_h=4, basis_size=30, resolve_band=0))
    V = reg.potential(np.r_[np.full(3, 20.0), np.full(full.n_vertices - 3, -20.0)])
    assert np.allclose(V[:3], 0.0)
    assert np.allclose(V[3:], reg.tau)


@pytest.mark.parametrize("mode", ["reduced", "exact"])
def test_zero_potential_gives_laplacian_spectrum(full, part, mode):
    k = 8
    reg = PartRegularizer(
        full, part, HamiltonianConfig(k_h=k, basis_size=40, mode=mode, resolve_band=0)
    )
    mu = reg.eigenvalues(np.full(full.n_vertices, 30.0))  # tanh(30) == 1 -> V == 0
    lam_y, _ = full.eigenpairs(k)
    assert np.allclose(mu, lam_y, rtol=1e-7, atol=1e-7 * lam_y[-1])


def test_high_wall_gives_dirichlet_spectrum_of_region(full):
    """V = huge outside the interior of a sub-mesh: μ -> Dirichlet eigenvalues of the sub-mesh."""
    sub, inside = _corner_region(full)
    k = 6
    lam_d, _ = sub.dirichlet_eigenpairs(k)
    solver = ExactHamiltonianSolver(full, tol=1e-12)
    errs = []
    for wall in (1e2, 1e4, 1e6):
        mu, _ = solver.solve(wall * lam_d[-1] * (~inside), k)
        errs.append(np.max(np.abs(mu - lam_d) / lam_d))
    # μ(τ) increases monotonically to the Dirichlet limit, error O(1/τ)
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-4


def test_reduced_is_upper_bound_and_converges(full, part):
    k = 6
    z = 2.0 * np.cos(4.0 * full.vertices[:, 0]) * np.cos(3.0 * full.vertices[:, 1])
    exact = PartRegularizer(full, part, HamiltonianConfig(k_h=k, mode="exact", exact_tol=1e-12))
    mu_e = exact.eigenvalues(z)
    errs = []
    for K in (20, 80, full.n_vertices - 2):
        red = PartRegularizer(full, part, HamiltonianConfig(k_h=k, basis_size=K, resolve_band=0))
        mu_r = red.eigenvalues(z)
        assert np.all(mu_r >= mu_e * (1 - 1e-9))  # Rayleigh–Ritz upper bound
        errs.append(np.max((mu_r - mu_e) / mu_e))
    assert errs[0] > errs[1] > errs[2]
    # documented tolerance for a smooth potential at K = 80 (~ 15 k_h) on this mesh
    assert errs[1] < 0.05
    assert errs[2] < 1e-4


@pytest.mark.parametrize("mode", ["reduced", "exact"])
def test_scale_invariance(full, part, mode):
    cfg = HamiltonianConfig(k_h=6, basis_size=50, mode=mode, exact_tol=1e-12, resolve_band=0)
    z = np.sin(7.0 * full.vertices[:, 0] + 2.0 * full.vertices[:, 1])
    r1 = PartRegularizer(full, part, cfg)
    r10 = PartRegularizer(full.scaled(10.0), part.scaled(10.0), cfg)
    e1, g1 = r1.energy_and_grad(z)
    e10, g10 = r10.energy_and_grad(z)
    assert r10.tau == pytest.approx(r1.tau / 100.0, rel=1e-8)
    assert e1 > 1e-3
    assert e10 == pytest.approx(e1, rel=1e-7)
    assert np.allclose(g10, g1, rtol=1e-6, atol=1e-7 * np.abs(g1).max())


def test_tau_reference_full(full, part):
    reg = PartRegularizer(
        full,
        part,
        HamiltonianConfig(k_h=5, basis_size=30, tau_reference="full", tau_factor=8, resolve_band=0),
    )
    assert reg.tau == pytest.approx(8 * full.eigenpairs(5)[0][-1])
    reg_p = PartRegularizer(full, part, HamiltonianConfig(k_h=5, basis_size=30, resolve_band=0))
    assert reg_p.tau == pytest.approx(8 * part.dirichlet_eigenpairs(5)[0][-1])


def test_set_shares_basis_and_sums(full, part):
    other, _ = full.submesh(full.vertices[:, 0] > 0.5)
    cfg = HamiltonianConfig(k_h=4, basis_size=30, resolve_band=0)
    rs = PartRegularizerSet(full, [part, other], cfg)
    assert rs.regularizers[0]._solver is rs.regularizers[1]._solver
    Z = np.vstack([np.sin(5 * full.vertices[:, 0]), np.cos(5 * full.vertices[:, 0])])
    e, g, per = rs.energy_and_grad(Z)
    assert g.shape == Z.shape
    e0, g0 = rs.regularizers[0].energy_and_grad(Z[0])
    assert per[0] == pytest.approx(e0) and e == pytest.approx(per.sum())
    assert np.allclose(g[0], g0)
    with pytest.raises(InputError, match=r"\(2, 570\)"):
        rs.energy_and_grad(Z[:1])


def test_input_errors(full, part):
    reg = PartRegularizer(full, part, HamiltonianConfig(k_h=4, basis_size=30, resolve_band=0))
    with pytest.raises(InputError, match=r"\(570,\)"):
        reg.energy_and_grad(np.zeros(10))
    with pytest.raises(InputError, match="NaN"):
        reg.energy(np.full(full.n_vertices, np.nan))
    with pytest.raises(InputError, match="mode"):
        HamiltonianConfig(mode="fast")
    with pytest.raises(InputError, match="basis_size"):
        HamiltonianConfig(k_h=20, basis_size=10, resolve_band=0)
    with pytest.raises(InputError, match="basis_size"):
        ReducedHamiltonianBasis(full, 10_000)


def test_localization_aligns_spectrum(full, part):
    """L-BFGS on R_part alone drives the Hamiltonian spectrum onto the part's Dirichlet one.

    (It does not identify the region on this mirror-symmetric rectangle: R alone is
    under-determined, k_h equations for n unknowns; see the benchmark for real shapes.)
    """
    cfg = HamiltonianConfig(k_h=8, basis_size=100, resolve_band=0)
    reg = PartRegularizer(full, part, cfg)
    e0 = reg.energy(np.full(full.n_vertices, 2.0))
    res = localize_by_spectrum(full, part, cfg, maxiter=150, return_info=True)
    assert e0 > 0.1
    assert res.energy < 1e-6 * e0
    mu = reg.eigenvalues(res.z)
    assert np.allclose(mu, reg.lam, rtol=1e-3)


def test_bump_starts_shapes(full):
    starts = bump_starts(full, 0.2, n_centres=3)
    assert len(starts) == 12
    assert all(s.shape == (full.n_vertices,) for s in starts)


SPFC_DATA = os.environ.get("SPFC_DATA")


@pytest.mark.skipif(not SPFC_DATA, reason="SPFC_DATA (folder with shrec16_partial_train/) unset")
def test_reduced_vs_exact_on_shrec16_cut():
    """dog null (10k) + cut 8, gt step potential: reduced K=200 within 5 % of exact, R small."""
    from scipy.spatial import cKDTree

    from spfc_core import load_mesh
    from spfc_core.mesh import normalize_together

    base = os.path.join(SPFC_DATA, "shrec16_partial_train")
    full, parts, _ = normalize_together(
        load_mesh(os.path.join(base, "null", "dog.off.gz")),
        [load_mesh(os.path.join(base, "cuts", "cuts_dog_shape_8.off.gz"))],
    )
    gt = np.loadtxt(os.path.join(base, "cuts", "cuts_dog_shape_8.baryc_gt.gz"))
    pts = np.einsum("ij,ijk->ik", gt[:, 1:4], full.vertices[full.faces[gt[:, 0].astype(int) - 1]])
    e = full.edges
    h = np.linalg.norm(full.vertices[e[:, 0]] - full.vertices[e[:, 1]], axis=1).mean()
    region = cKDTree(pts).query(full.vertices)[0] < h
    z = np.where(region, 30.0, -30.0)
    exact = PartRegularizer(full, parts[0], HamiltonianConfig(mode="exact"))
    red = PartRegularizer(full, parts[0], HamiltonianConfig(basis_size=200, resolve_band=0))
    mu_e, mu_r = exact.eigenvalues(z), red.eigenvalues(z)
    assert np.all(mu_r >= mu_e * (1 - 1e-8))
    assert np.max((mu_r - mu_e) / mu_e) < 0.05  # measured 0.032
    # the gt region nearly aligns the spectra; the all-ones indicator does not
    assert exact.energy_from_eigenvalues(mu_e) < 0.1 * exact.energy(np.full(full.n_vertices, 30.0))


def test_reduced_path_aligns_only_resolvable_eigenvalues(full):
    """Small part, small basis: only λ_j ≤ band · λ_K(Y) are aligned, and those are accurate."""
    part, kept = full.submesh((full.vertices[:, 0] > 0.55) & (full.vertices[:, 1] > 0.2))
    cfg = HamiltonianConfig(k_h=8, basis_size=40, resolve_band=0.4, min_k_h=1)
    red = PartRegularizer(full, part, cfg)
    lam_d = part.dirichlet_eigenpairs(8)[0]
    lam_k = full.eigenpairs(40)[0][-1]
    expected = int(np.count_nonzero(lam_d <= 0.4 * lam_k))
    assert 1 <= expected < 8  # the test needs a part the basis only partly resolves
    assert red.k_h == expected and red.lam.shape == (expected,)
    assert red.tau == pytest.approx(8 * lam_d[expected - 1])
    inside = np.zeros(full.n_vertices, dtype=bool)
    inside[kept] = True
    z = np.where(inside, 3.0, -3.0)
    exact = PartRegularizer(full, part, HamiltonianConfig(k_h=expected, mode="exact"))
    exact.tau = red.tau
    mu_r, mu_e = red.eigenvalues(z), exact.eigenvalues(z)
    assert np.max((mu_r - mu_e) / mu_e) < 0.3
    e, g = red.energy_and_grad(z)
    assert np.isfinite(e) and g.shape == (full.n_vertices,)


def test_unresolvable_part_is_left_unregularised(full):
    part, _ = full.submesh((full.vertices[:, 0] > 0.6) & (full.vertices[:, 1] > 0.3))
    cfg = HamiltonianConfig(k_h=8, basis_size=10, resolve_band=0.05, min_k_h=3)
    red = PartRegularizer(full, part, cfg)
    assert red.k_h == 0 and red.tau == 0.0
    e, g = red.energy_and_grad(np.zeros(full.n_vertices))
    assert e == 0.0 and not g.any()
    assert red.eigenvalues(np.zeros(full.n_vertices)).shape == (0,)


@pytest.mark.parametrize("mode", ["reduced", "exact"])
def test_sharpened_potential_gradient_matches_finite_differences(full, part, mode):
    cfg = HamiltonianConfig(
        k_h=6, basis_size=60, mode=mode, exact_tol=1e-13, resolve_band=0, sharpness=2.0
    )
    reg = PartRegularizer(full, part, cfg)
    z = 1.5 * np.sin(3.0 * full.vertices[:, 0]) + 0.3 * np.cos(5.0 * full.vertices[:, 1])
    assert _fd_check(reg, z) < 1e-4


def test_sharpness_removes_the_inside_offset_at_a_binary_start(full):
    """At z = ±1.5 the s = 1 potential leaves 0.05 τ inside the region and lifts every μ_j
    by about that much; s = 2 leaves 0.0025 τ and μ comes close to the region's Dirichlet
    spectrum (the high-wall limit)."""
    sub, inside = _corner_region(full)
    k = 4
    lam_d, _ = sub.dirichlet_eigenpairs(k)
    z = np.where(inside, 1.5, -1.5)
    errs = {}
    for s in (1.0, 2.0):
        cfg = HamiltonianConfig(k_h=k, mode="exact", exact_tol=1e-12, sharpness=s)
        reg = PartRegularizer(full, sub, cfg)
        V = reg.potential(z)
        assert np.isclose(V[inside].max(), 0.5 * reg.tau * (1 - np.tanh(1.5 * s)))
        errs[s] = np.max(np.abs(reg.eigenvalues(z) - lam_d) / lam_d)
    assert errs[1.0] > 0.5  # the offset dominates (0.05 τ = 0.4 λ_k_h against λ_1)
    assert errs[2.0] < 0.5 * errs[1.0]


def test_calibration_matches_the_exact_energy_at_the_calibration_point(full, part):
    z = 1.5 * np.sin(3.0 * full.vertices[:, 0]) + 0.3 * np.cos(5.0 * full.vertices[:, 1])
    k = 6
    exact = PartRegularizer(full, part, HamiltonianConfig(k_h=k, mode="exact", exact_tol=1e-12))
    cfg = HamiltonianConfig(k_h=k, basis_size=20, resolve_band=0, calibrate=True)
    regs = PartRegularizerSet(full, [part], cfg)
    red = regs.regularizers[0]
    before = red.energy(z)
    shifts = regs.calibrate(z[None])
    assert shifts.shape == (1, k) and np.all(shifts > 0)  # Rayleigh–Ritz: μ_red ≥ μ_exact
    assert not np.isclose(before, exact.energy(z), rtol=1e-3)
    assert np.isclose(red.energy(z), exact.energy(z), rtol=1e-6)
    assert np.allclose(red.lam, exact.lam)  # the part's own eigenvalues are untouched
    assert _fd_check(red, z) < 1e-4
    off = PartRegularizerSet(full, [part], HamiltonianConfig(k_h=k, basis_size=20))
    assert off.calibrate(z[None]) is None


def test_region_spectral_mismatch_is_zero_at_the_part_and_grows_away(full, part) -> None:
    lam = part.dirichlet_eigenpairs(6)[0]
    at_part = full.vertices[:, 0] < 0.55  # the vertex set part was cut from
    assert region_spectral_mismatch(full, at_part, lam) == pytest.approx(0.0, abs=1e-10)
    grown = region_spectral_mismatch(full, full.grow(at_part, 3), lam)
    shrunk = region_spectral_mismatch(full, full.vertices[:, 0] < 0.4, lam)
    assert grown > 0.01 and shrunk > 0.01
    # scale-invariant: the same value in other units
    big = full.scaled(7.0)
    assert region_spectral_mismatch(big, at_part, lam / 49.0) == pytest.approx(0.0, abs=1e-10)
    assert region_spectral_mismatch(big, full.grow(at_part, 3), lam / 49.0) == pytest.approx(
        grown, rel=1e-6
    )


def test_region_spectral_mismatch_of_tiny_regions_is_infinite(full, part) -> None:
    lam = part.dirichlet_eigenpairs(6)[0]
    tiny = np.zeros(full.n_vertices, dtype=bool)
    tiny[:4] = True
    assert region_spectral_mismatch(full, tiny, lam) == np.inf
    assert region_spectral_mismatch(full, np.zeros(full.n_vertices, dtype=bool), lam) == np.inf


def test_region_spectral_mismatch_input_errors(full, part) -> None:
    lam = part.dirichlet_eigenpairs(6)[0]
    with pytest.raises(InputError, match=r"expected shape \(570,\), got \(3,\)"):
        region_spectral_mismatch(full, np.ones(3, dtype=bool), lam)
    with pytest.raises(InputError, match="positive eigenvalues"):
        region_spectral_mismatch(full, np.ones(full.n_vertices, dtype=bool), np.r_[0.0, lam])


def test_localization_names_are_still_importable_from_hamiltonian():
    import spfc_core.hamiltonian as ham
    import spfc_core.localization as loc

    for name in ("LocalizationResult", "bump_starts", "farthest_point_sampling"):
        assert getattr(ham, name) is getattr(loc, name)
    from spfc_core.hamiltonian import localize_by_spectrum as moved

    assert moved is localize_by_spectrum
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        ham.nope  # noqa: B018
