"""Tests of spfc_core.descriptors (SHOT, HKS, WKS, projection)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
import trimesh

from spfc_core import InputError, Shape, load_mesh, normalize_together
from spfc_core import descriptors as D

NB = 10
NB1 = NB + 1


def bumpy_sphere(subdivisions: int = 3, noise: float = 0.05, seed: int = 0) -> Shape:
    """Icosphere with random radial noise: generic neighbourhoods (no symmetric ties)."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    rng = np.random.default_rng(seed)
    v = m.vertices * (1.0 + noise * rng.standard_normal((len(m.vertices), 1)))
    return Shape.from_arrays(v, m.faces, name="bumpy")


def rotation(seed: int) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def spherical(r: float, elev_deg: float, az_deg: float) -> np.ndarray:
    """Local point at distance r, angle elev from +z, azimuth az."""
    e, a = math.radians(elev_deg), math.radians(az_deg)
    return np.array(
        [[r * math.sin(e) * math.cos(a), r * math.sin(e) * math.sin(a), r * math.cos(e)]]
    )


def vol(sector: int, outer: int, up: int) -> int:
    return 4 * sector + 2 * outer + up


@pytest.fixture(scope="module")
def bumpy() -> Shape:
    return bumpy_sphere()


# --------------------------------------------------------------------------------------------
# SHOT on meshes
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("variant", ["official", "pfm"])
def test_shot_shape_unit_norm_no_nan(bumpy, variant):
    d, valid = D.shot(bumpy, 0.4, variant=variant, return_valid=True)
    assert d.shape == (bumpy.n_vertices, 352)
    assert np.isfinite(d).all()
    assert valid.all()
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    assert (d >= -1e-12).all()  # all SHOT contributions are non-negative
    # descriptors vary over the surface (not one constant vector)
    assert np.linalg.norm(d - d.mean(0), axis=1).mean() > 0.1


def test_shot_bins_and_dtype(bumpy):
    d = D.shot(bumpy, 0.4, n_bins=5, dtype=np.float32)
    assert d.shape == (bumpy.n_vertices, 32 * 6)
    assert d.dtype == np.float32


def test_shot_official_rigid_motion_invariant(bumpy):
    rot, shift = rotation(1), np.array([3.0, -1.0, 2.0])
    moved = Shape.from_arrays(bumpy.vertices @ rot.T + shift, bumpy.faces)
    a = D.shot(bumpy, 0.4, variant="official")
    b = D.shot(moved, 0.4, variant="official")
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_shot_pfm_rigid_motion_mostly_invariant(bumpy):
    """The port has no tie-break: rows whose sign counts tie depend on the eigensolver's sign."""
    rot = rotation(1)
    moved = Shape.from_arrays(bumpy.vertices @ rot.T + 5.0, bumpy.faces)
    a = D.shot(bumpy, 0.4, variant="pfm")
    b = D.shot(moved, 0.4, variant="pfm")
    same = np.abs(a - b).max(axis=1) < 1e-9
    assert same.mean() > 0.8


def test_shot_scale_invariance_official_not_pfm(bumpy):
    """Official SHOT is scale-free (R scaled too); the port's R - d^2 weight is not."""
    big = bumpy.scaled(7.0)
    a = D.shot(bumpy, 0.4, variant="official")
    np.testing.assert_allclose(D.shot(big, 2.8, variant="official"), a, atol=1e-9)
    p = D.shot(bumpy, 0.4, variant="pfm")
    q = D.shot(big, 2.8, variant="pfm")
    assert (np.abs(p - q).max(axis=1) > 1e-3).mean() > 0.5


def test_shot_variants_differ(bumpy):
    a = D.shot(bumpy, 0.4, variant="official")
    b = D.shot(bumpy, 0.4, variant="pfm")
    assert np.abs(a - b).max() > 0.05


def test_shot_degenerate_isolated_component_is_zero():
    base = bumpy_sphere(2)
    far = np.array([[50.0, 0, 0], [50.1, 0, 0], [50.0, 0.1, 0]])
    v = np.vstack([base.vertices, far])
    f = np.vstack([base.faces, [[base.n_vertices, base.n_vertices + 1, base.n_vertices + 2]]])
    with pytest.warns(UserWarning):
        s = Shape.from_arrays(v, f)
    d, valid = D.shot(s, 0.5, return_valid=True)
    assert np.isfinite(d).all()
    assert not valid[-3:].any()
    np.testing.assert_array_equal(d[-3:], 0.0)
    assert valid[:-3].all()
    np.testing.assert_allclose(np.linalg.norm(d[:-3], axis=1), 1.0, atol=1e-12)


def test_shot_tiny_radius_all_zero(bumpy):
    d, valid = D.shot(bumpy, 1e-6, return_valid=True)
    assert not valid.any()
    assert np.isfinite(d).all() and (d == 0).all()


def test_shot_min_neighbors_threshold(bumpy):
    counts = np.diff(D.radius_neighbors(bumpy.vertices, 0.4)[0])
    thr = int(np.median(counts))
    _, valid = D.shot(bumpy, 0.4, min_neighbors=thr, return_valid=True)
    np.testing.assert_array_equal(valid, counts >= thr)


def test_shot_input_errors(bumpy):
    with pytest.raises(InputError, match="variant"):
        D.shot(bumpy, 0.4, variant="pcl")
    with pytest.raises(InputError, match="radius"):
        D.shot(bumpy, -1.0)
    with pytest.raises(InputError, match=r"\(642, 3\)"):
        D.shot(bumpy, 0.4, normals=np.ones((5, 3)))
    with pytest.raises(InputError, match="n_bins"):
        D.shot(bumpy, 0.4, n_bins=0)


def test_normals_options(bumpy):
    n = D.face_sum_normals(bumpy)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0)
    # outward on a sphere
    assert (np.einsum("ij,ij->i", n, bumpy.vertices) > 0).all()
    a = D.shot(bumpy, 0.4)
    np.testing.assert_array_equal(a, D.shot(bumpy, 0.4, normals=n))
    b = D.shot(bumpy, 0.4, normals="area")
    assert 0 < np.abs(a - b).max() < 0.5


def test_radius_neighbors_matches_brute_force(bumpy):
    indptr, indices = D.radius_neighbors(bumpy.vertices, 0.3)
    dist = np.linalg.norm(bumpy.vertices[:, None] - bumpy.vertices[None], axis=2)
    for i in range(0, bumpy.n_vertices, 37):
        expect = np.flatnonzero((dist[i] <= 0.3) & (np.arange(bumpy.n_vertices) != i))
        np.testing.assert_array_equal(indices[indptr[i] : indptr[i + 1]], expect)


def test_radius_helpers(bumpy):
    assert D.shot_radius(bumpy, 0.05) == pytest.approx(0.05 * math.sqrt(bumpy.area))
    # sphere of radius ~1: geodesic diameter ~ pi (edge paths a little longer)
    diam = D.geodesic_diameter(bumpy)
    assert 2.9 < diam < 3.6
    assert D.radius_from_geodesic_diameter(bumpy, 0.09) == pytest.approx(0.09 * diam)


# --------------------------------------------------------------------------------------------
# SHOT core on raw arrays (hand-computed)
# --------------------------------------------------------------------------------------------


def test_histogram_hard_binning():
    R = 1.0
    # azimuth 10 deg -> sector floor((10 + 180) / 45) = 4; elevation 60 -> up; r = 0.3 -> inner
    # cos 0 -> t = 5 -> bin 5
    h = D.shot_histogram(spherical(0.3, 60, 10), [0.0], R, interpolate=False)
    expect = np.zeros(352)
    expect[vol(4, 0, 1) * NB1 + 5] = 1.0
    np.testing.assert_array_equal(h, expect)
    # several points: below (elev 120), outer (r 0.8), azimuth -100 -> sector 1, cos -1 -> bin 0
    pts = np.vstack([spherical(0.8, 120, -100), spherical(0.2, 30, 100)])
    h = D.shot_histogram(pts, [-1.0, 1.0], R, interpolate=False)
    expect = np.zeros(352)
    expect[vol(1, 1, 0) * NB1 + 0] = 1.0
    expect[vol(6, 0, 1) * NB1 + 10] = 1.0  # 100 deg -> sector floor(280/45) = 6, cos 1 -> 10
    np.testing.assert_array_equal(h, expect)


def test_histogram_quadrilinear_interpolation():
    R = 1.0
    h = D.shot_histogram(spherical(0.3, 60, 10), [0.13], R)
    # cos 0.13: t = 5.65, s = 6, delta = -0.35 -> bin 5 gets 0.35, base 0.65
    # radial r = 0.3 >= R/4: delta = 0.1 -> base 0.9, inner->outer volume gets 0.1
    # elevation 60 >= 45: delta = 1/6 -> base 5/6, lower volume gets 1/6
    # azimuth 10, sector 4 centre 22.5: delta = -12.5/45 -> base 1 + delta, sector 3 gets -delta
    d = vol(4, 0, 1)
    da = 12.5 / 45.0
    expect = np.zeros(352)
    expect[d * NB1 + 5] = 0.35
    expect[vol(4, 1, 1) * NB1 + 6] = 0.1
    expect[vol(4, 0, 0) * NB1 + 6] = 1 / 6
    expect[vol(3, 0, 1) * NB1 + 6] = da
    expect[d * NB1 + 6] = 0.65 + 0.9 + 5 / 6 + (1 - da)
    np.testing.assert_allclose(h, expect, atol=1e-12)
    assert h.sum() == pytest.approx(4.0)


def test_histogram_radial_and_elevation_edges():
    R = 1.0
    # outer r = 0.9 > 3R/4: base only (1 - 0.3); elevation 150 > 135: base only (1 - 1/6);
    # azimuth exactly at sector centre -157.5 (sector 0): delta 0 -> base 1; cos exactly 0
    h = D.shot_histogram(spherical(0.9, 150, -157.5), [0.0], R)
    expect = np.zeros(352)
    expect[vol(0, 1, 0) * NB1 + 5] = 1.0 + 0.7 + (1 - 15 / 90) + 1.0
    np.testing.assert_allclose(h, expect, atol=1e-12)
    # outer r = 0.6 < 3R/4: delta = -0.3 -> inner volume gets 0.3
    h = D.shot_histogram(spherical(0.6, 150, -157.5), [0.0], R)
    assert h[vol(0, 0, 0) * NB1 + 5] == pytest.approx(0.3)
    assert h[vol(0, 1, 0) * NB1 + 5] == pytest.approx(1.0 + 0.7 + (1 - 15 / 90) + 1.0)
    # elevation 100 (below, < 135): delta = -35/90 -> upper volume gets 35/90
    h = D.shot_histogram(spherical(0.1, 100, -157.5), [0.0], R)
    assert h[vol(0, 0, 1) * NB1 + 5] == pytest.approx(35 / 90)


def test_histogram_cosine_wrap_official_vs_pfm():
    R = 1.0
    # cos 0.85: t = 9.25, s = 9, delta 0.25 -> official bin 10, pfm bin (10 mod 10) = 0
    pt = spherical(0.1, 100, -157.5)
    d = vol(0, 0, 0)
    off = D.shot_histogram(pt, [0.85], R, variant="official")
    pfm = D.shot_histogram(pt, [0.85], R, variant="pfm")
    assert off[d * NB1 + 10] == pytest.approx(0.25)
    assert off[d * NB1 + 0] == 0.0
    assert pfm[d * NB1 + 0] == pytest.approx(0.25)
    assert pfm[d * NB1 + 10] == 0.0


@pytest.mark.parametrize(
    ("az", "src", "official_dst", "pfm_dst"),
    [
        (170.0, 7, 0, 1),  # sector 7, delta > 0: official wraps to 0, (d + 4) mod 28 -> 1
        (-170.0, 0, 7, 6),  # sector 0, delta < 0: official 7, (d - 4 + 28) mod 28 -> 6
        (80.0, 5, 6, 6),  # interior sectors agree
        (130.0, 6, 7, 0),  # sector 6, delta > 0: (d + 4) mod 28 -> 0 in the port
        (150.0, 7, 6, 6),
    ],
)
def test_histogram_azimuth_wrap(az, src, official_dst, pfm_dst):
    R = 1.0
    pt = spherical(0.1, 100, az)
    centre = -180 + 45 * (src + 0.5)
    w = abs(az - centre) / 45.0
    off = D.shot_histogram(pt, [0.0], R, variant="official")
    pfm = D.shot_histogram(pt, [0.0], R, variant="pfm")
    assert off[vol(official_dst, 0, 0) * NB1 + 5] == pytest.approx(w)
    assert pfm[vol(pfm_dst, 0, 0) * NB1 + 5] == pytest.approx(w)
    # cos exact -> 1; r < R/4 -> 1 + (0.1 - 0.25) / 0.5; elevation 100 -> 1 - 35/90
    base = 1.0 + (1 + (0.1 - 0.25) / 0.5) + (1 - 35 / 90) + (1 - w)
    assert off[vol(src, 0, 0) * NB1 + 5] == pytest.approx(base)


def test_lrf_axes_and_signs():
    # elongated along x, spread along y, a thin layer with most points above z = 0 and most at x > 0
    rng = np.random.default_rng(3)
    q = np.c_[rng.uniform(-1.0, 1.5, 60), rng.uniform(-0.4, 0.4, 60), rng.uniform(-0.02, 0.05, 60)]
    q *= 0.5
    f = D.local_reference_frame(q, 1.0)
    np.testing.assert_allclose(f @ f.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(f) == pytest.approx(1.0)
    assert abs(f[0, 0]) > 0.95 and abs(f[2, 2]) > 0.95
    assert ((q @ f[0]) >= 0).sum() >= ((q @ f[0]) < 0).sum()
    assert ((q @ f[2]) >= 0).sum() >= ((q @ f[2]) < 0).sum()
    # rotating the neighbourhood rotates the frame
    rot = rotation(5)
    f2 = D.local_reference_frame(q @ rot.T, 1.0)
    np.testing.assert_allclose(f2, f @ rot.T, atol=1e-9)


def test_lrf_tie_break_official():
    """Equal sign counts along x: official resolves with the 5 median-distance points."""
    # x offsets: 3 negative far, 3 positive; the median-distance ones are mostly positive
    q = np.array(
        [
            [-0.9, 0.01, 0.001],
            [-0.85, -0.02, 0.002],
            [0.3, 0.03, -0.001],
            [0.35, -0.01, 0.003],
            [0.4, 0.02, 0.001],
            [-0.1, -0.03, 0.002],
        ]
    )
    f = D.local_reference_frame(q, 1.0, "official")
    dist = np.linalg.norm(q, axis=1)
    order = np.argsort(dist)
    med = order[1:6]  # m = 6: the 5 points around the median distance
    proj = q[med] @ f[0]
    assert (proj >= 0).sum() > (proj < 0).sum()
    # the decision does not depend on the eigensolver's sign: rotate and compare
    rot = rotation(2)
    np.testing.assert_allclose(D.local_reference_frame(q @ rot.T, 1.0), f @ rot.T, atol=1e-9)


def test_lrf_degenerate_raises():
    with pytest.raises(InputError, match="needs >= 5"):
        D.local_reference_frame(np.eye(3), 1.0)
    line = np.c_[np.linspace(-0.5, 0.5, 8), np.zeros(8), np.zeros(8)]
    with pytest.raises(InputError):
        D.local_reference_frame(line, 1.0)


# --------------------------------------------------------------------------------------------
# HKS / WKS / project
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def eig_pair():
    s = bumpy_sphere(3, noise=0.03, seed=7)
    return s, s.eigenpairs(40), s.scaled(3.0).eigenpairs(40)


def test_hks_times_range(eig_pair):
    _, (ev, _), _ = eig_pair
    t = D.hks_times(ev, 16)
    assert t.shape == (16,)
    assert t[0] == pytest.approx(4 * math.log(10) / ev[-1])
    assert t[-1] == pytest.approx(4 * math.log(10) / ev[1])
    assert np.all(np.diff(np.log(t)) > 0)
    np.testing.assert_allclose(np.diff(np.log(t)), np.diff(np.log(t))[0])


def test_hks_wks_scale_invariant(eig_pair):
    _, (ev, vec), (ev3, vec3) = eig_pair
    np.testing.assert_allclose(ev3[1:], ev[1:] / 9.0, rtol=1e-7)
    h, h3 = D.hks(ev, vec), D.hks(ev3, vec3)
    w, w3 = D.wks(ev, vec), D.wks(ev3, vec3)
    assert h.shape == (vec.shape[0], 16) and w.shape == (vec.shape[0], 100)
    np.testing.assert_allclose(h3, h, atol=1e-6)
    np.testing.assert_allclose(w3, w, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(w, axis=1), 1.0)
    # without row normalisation the raw values scale like phi^2 ~ 1 / s^2
    raw, raw3 = D.wks(ev, vec, unit_rows=False), D.wks(ev3, vec3, unit_rows=False)
    np.testing.assert_allclose(raw3 * 9.0, raw, rtol=1e-5, atol=1e-8)


def test_hks_definition(eig_pair):
    _, (ev, vec), _ = eig_pair
    t = np.array([0.01, 0.1])
    h = D.hks(ev, vec, times=t, scaled=False, unit_rows=False)
    i = 17
    expect = [(np.exp(-ev * tt) * vec[i] ** 2).sum() for tt in t]
    np.testing.assert_allclose(h[i], expect)
    hs = D.hks(ev, vec, times=t, unit_rows=False)
    np.testing.assert_allclose(hs[i], expect / np.exp(-np.outer(ev, t)).sum(0))


def test_wks_definition_and_shared_energies(eig_pair):
    s, (ev, vec), _ = eig_pair
    e, sigma = D.wks_energies(ev, 50, variance=6.0)
    assert e[0] == pytest.approx(math.log(ev[1])) and e[-1] == pytest.approx(math.log(ev[-1]))
    assert sigma == pytest.approx(6.0 * (e[1] - e[0]))
    w = D.wks(ev, vec, energies=e[:7], sigma=sigma, unit_rows=False)
    i = 5
    g = np.exp(-((e[:7][None] - np.log(ev[1:])[:, None]) ** 2) / (2 * sigma**2))
    np.testing.assert_allclose(w[i], (vec[i, 1:] ** 2) @ g / g.sum(0))
    # a part uses the full shape's energies: same columns, no NaN
    sub, _ = s.submesh(s.vertices[:, 2] > 0.0)
    evp, vecp = sub.eigenpairs(20)
    wp = D.wks(evp, vecp, energies=e, sigma=sigma)
    hp = D.hks(evp, vecp, times=D.hks_times(ev))
    assert wp.shape == (sub.n_vertices, 50) and hp.shape == (sub.n_vertices, 16)
    assert np.isfinite(wp).all() and np.isfinite(hp).all()


def test_spectral_input_errors(eig_pair):
    _, (ev, vec), _ = eig_pair
    with pytest.raises(InputError, match=r"\(n, k\)"):
        D.hks(ev, vec[:, :5])
    with pytest.raises(InputError, match="positive eigenvalues"):
        D.wks(np.zeros(3), np.ones((4, 3)))
    with pytest.raises(InputError, match="times"):
        D.hks(ev, vec, times=[-1.0])


def test_project(eig_pair):
    s, (_, vec), _ = eig_pair
    coeff = np.random.default_rng(0).standard_normal((40, 6))
    f = vec @ coeff
    np.testing.assert_allclose(D.project(f, vec, s.mass), coeff, atol=1e-8)
    with pytest.raises(InputError, match="same number of rows"):
        D.project(f[:-1], vec, s.mass)


def test_gt_match_ranks():
    g = np.array([[0.0, 0], [1, 0], [2, 0], [3, 0]])
    f = np.array([[0.1, 0], [2.9, 0], [1.2, 0]])
    ranks = D.gt_match_ranks(f, g, np.array([0, 3, 3]))
    np.testing.assert_array_equal(ranks, [0, 0, 3])  # 1.2: 1, 2 and 0 are closer than 3
    assert len(D.gt_match_ranks(f, g, np.array([0, -1, 1]))) == 2


# --------------------------------------------------------------------------------------------
# Real data (SPFC_DATA)
# --------------------------------------------------------------------------------------------


def _data_root() -> Path:
    root = os.environ.get("SPFC_DATA")
    if not root:
        pytest.skip("SPFC_DATA not set (folder containing shrec16_partial_train/)")
    p = Path(root) / "shrec16_partial_train"
    if not p.is_dir():
        pytest.skip(f"{p} does not exist")
    return p


@pytest.mark.data
def test_shot_discriminative_on_shrec16_cut():
    root = _data_root()
    name = "cuts_dog_shape_3"  # deformed pose (mean |gt(x) - x| = 0.21 bbox diagonals)
    full = load_mesh(root / "null" / "dog.off.gz")
    part = load_mesh(root / "cuts" / f"{name}.off.gz")
    b = np.loadtxt(root / "cuts" / f"{name}.baryc_gt.gz", ndmin=2)
    rows = part.vertex_ids
    gt = full.faces[b[rows, 0].astype(np.int64) - 1, np.argmax(b[rows, 1:], axis=1)]
    radius = D.shot_radius(full, 0.05)
    n_full = full.n_vertices
    for variant, max_median, min_top in (("official", 0.1, 0.25), ("pfm", 0.15, 0.2)):
        ranks = D.gt_match_ranks(
            D.shot(part, radius, variant=variant), D.shot(full, radius, variant=variant), gt
        )
        # random descriptors: median rank n/2, top-1 % fraction 0.01
        assert np.median(ranks) < max_median * n_full, variant
        assert np.mean(ranks < n_full / 100) > min_top, variant
    fn, (pn,), _ = normalize_together(full, [part])
    evf, vecf = fn.eigenpairs(60)
    evp, vecp = pn.eigenpairs(60)
    e, sigma = D.wks_energies(evf, 100)
    ranks = D.gt_match_ranks(
        D.wks(evp, vecp, energies=e, sigma=sigma), D.wks(evf, vecf, energies=e, sigma=sigma), gt
    )
    assert np.median(ranks) < 0.3 * n_full


def test_spectral_descriptors_are_importable_from_descriptors() -> None:
    from spfc_core import descriptors, spectral_descriptors

    for name in ("hks", "hks_times", "wks", "wks_energies"):
        assert getattr(descriptors, name) is getattr(spectral_descriptors, name)
