"""Tests of spfc_core.knn and spfc_core.zoomout (partial, rectangular ZoomOut)."""

from __future__ import annotations

import gzip
import math
import os
from pathlib import Path

import numpy as np
import pytest

from spfc_core import Cancelled, InputError, Shape, normalize_together
from spfc_core.knn import nearest_neighbors
from spfc_core.zoomout import ZoomOut, ZoomOutConfig, estimate_rank, fit_C, schedule, zoomout

# ---- fixtures ------------------------------------------------------------------------------


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    t = (1 + 5**0.5) / 2
    v = np.array(
        [
            [-1, t, 0],
            [1, t, 0],
            [-1, -t, 0],
            [1, -t, 0],
            [0, -1, t],
            [0, 1, t],
            [0, -1, -t],
            [0, 1, -t],
            [t, 0, -1],
            [t, 0, 1],
            [-t, 0, -1],
            [-t, 0, 1],
        ],
        float,
    )
    f = np.array(
        [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ]
    )
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(level):
        e = np.sort(np.r_[f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1)
        ue, inv = np.unique(e, axis=0, return_inverse=True)
        mid = v[ue].mean(1)
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = len(v) + inv.ravel().reshape(3, -1).T
        v = np.r_[v, mid]
        a, b, c = f.T
        ab, bc, ca = m.T
        f = np.r_[np.c_[a, ab, ca], np.c_[b, bc, ab], np.c_[c, ca, bc], np.c_[ab, bc, ca]]
    return v, f


@pytest.fixture(scope="module")
def problem():
    """Asymmetric ellipsoid (642 vertices) and the submesh below a plane; gt = kept indices."""
    v, f = icosphere(3)
    v = v * [1.0, 0.7, 0.5]
    v[:, 0] += 0.3 * v[:, 1] ** 2
    full = Shape.from_arrays(v, f)
    sub, kept = full.submesh(v[:, 2] < 0.1)
    full, (sub,), _ = normalize_together(full, [sub])
    lp, ep = sub.eigenpairs(40)
    lf, ef = full.eigenpairs(80)
    r = estimate_rank(lp, lf[:40])
    return dict(full=full, sub=sub, gt=kept, lp=lp, ep=ep, lf=lf, ef=ef, r=r, k=40)


def err(P, m):
    return float(np.linalg.norm(P["full"].vertices[m] - P["full"].vertices[P["gt"]], axis=1).mean())


def run(P, cfg=None, **kw):
    return zoomout(
        P["ep"],
        P["sub"].mass,
        P["ef"],
        P["full"].mass,
        r=P["r"],
        k=P["k"],
        config=cfg or ZoomOutConfig(method="knn", k0=6, k_end=24),
        evals_part=P["lp"],
        **kw,
    )


# ---- knn -----------------------------------------------------------------------------------


def exact_reference(q, b, k):
    d = ((q[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    return np.argsort(d, axis=1, kind="stable")[:, :k], d


@pytest.mark.parametrize("backend", ["faiss", "blas", "blas32", "auto"])
@pytest.mark.parametrize("k", [1, 5])
def test_knn_matches_numpy_reference(backend, k):
    rng = np.random.default_rng(0)
    q, b = rng.standard_normal((300, 40)), rng.standard_normal((700, 40))
    ref, _ = exact_reference(q, b, k)
    got = nearest_neighbors(q, b, k=k, backend=backend)
    assert got.dtype == np.int64
    assert got.shape == ((300,) if k == 1 else (300, k))
    np.testing.assert_array_equal(got.reshape(300, k), ref)


def test_knn_float32_ties():
    """Near-ties (database pairs 1e-6 apart, large common offset) resolve as in float64.

    Plain float32 ||a||²−2ab+||b||² flips a large fraction of such ties; faiss with float64
    re-ranking must agree with the exact float64 answer on all but a tiny fraction.
    """
    rng = np.random.default_rng(1)
    base = rng.standard_normal((500, 60)) + 5.0  # offset: cancellation in float32
    b = np.r_[base, base + 1e-6 * rng.standard_normal(base.shape)]
    q = base + 1e-3 * rng.standard_normal(base.shape)
    ref, _ = exact_reference(q, b, 1)
    ref = ref[:, 0]
    flips_faiss = np.mean(nearest_neighbors(q, b, backend="faiss") != ref)
    flips_b32 = np.mean(nearest_neighbors(q, b, backend="blas", dtype=np.float32) != ref)
    flips_b64 = np.mean(nearest_neighbors(q, b, backend="blas", dtype=np.float64) != ref)
    flips_cert = np.mean(nearest_neighbors(q, b, backend="blas32") != ref)
    assert flips_b64 == 0.0
    assert flips_cert == 0.0  # float32 screening with the certified float64 re-rank is exact
    assert flips_faiss <= 0.002, flips_faiss
    # The test is meaningful: un-reranked float32 does flip ties here.
    assert flips_b32 > 0.05, flips_b32


def test_knn_blas32_exact_ties_and_large_offset():
    """Exact duplicates resolve to the lowest index; a huge common offset changes nothing."""
    rng = np.random.default_rng(3)
    base = rng.standard_normal((400, 30))
    b = np.r_[base, base]  # every row twice: exact float64 ties
    q = base + 1e-4 * rng.standard_normal(base.shape)
    got = nearest_neighbors(q + 1e3, b + 1e3, backend="blas32")
    np.testing.assert_array_equal(got, np.arange(400))
    got5, d2 = nearest_neighbors(q, b, k=2, backend="blas32", return_distances=True)
    np.testing.assert_array_equal(got5, np.c_[np.arange(400), np.arange(400, 800)])
    np.testing.assert_allclose(d2[:, 0], d2[:, 1], rtol=1e-12)


def test_knn_distances_and_errors():
    rng = np.random.default_rng(2)
    q, b = rng.standard_normal((50, 30)), rng.standard_normal((80, 30))
    idx, d2 = nearest_neighbors(q, b, k=3, return_distances=True)
    np.testing.assert_allclose(d2, ((q[:, None] - b[idx]) ** 2).sum(-1), rtol=1e-10)
    with pytest.raises(InputError, match=r"\(50, 30\).*\(80, 29\)"):
        nearest_neighbors(q, b[:, :29])
    with pytest.raises(InputError, match="k must be"):
        nearest_neighbors(q, b, k=81)


# ---- zoomout -------------------------------------------------------------------------------


def test_schedule_is_rectangular():
    s = schedule(10, 30, 1, r=60, k=90, k_full_avail=200)
    assert s[0] == (10, 15) and s[-1] == (30, 45) and len(s) == 21
    assert all(kf == math.ceil(kp * 90 / 60 - 1e-9) for kp, kf in s)
    assert schedule(10, 30, 1, r=30, k=90, k_full_avail=50)[-1] == (30, 50)  # capped


def test_fit_C_direction(problem):
    """C = C_(Y→X): pulls full-shape functions back to the part along the gt map."""
    P = problem
    C = fit_C(P["ep"][:, :20], P["sub"].mass, P["ef"][:, :30], P["gt"])
    assert C.shape == (20, 30)
    f = P["ef"][:, :30] @ np.linspace(1, 0, 30)  # smooth function on the full shape
    a = C @ np.linspace(1, 0, 30)  # its pull-back's coefficients on the part
    pulled = f[P["gt"]]
    proj = P["ep"][:, :20] @ (P["ep"][:, :20].T @ (P["sub"].mass * pulled))
    np.testing.assert_allclose(P["ep"][:, :20] @ a, proj, atol=1e-10)


def test_gt_start_does_not_get_worse(problem):
    P = problem
    res = run(P, init_p2p=P["gt"].copy())
    assert res.history[-1] == (24, math.ceil(24 * P["k"] / P["r"] - 1e-9))
    start = fit_C(P["ep"][:, :24], P["sub"].mass, P["ef"][:, : res.C.shape[1]], P["gt"])
    # map recovered directly from the gt C at the final size vs after ZoomOut
    direct = nearest_neighbors(P["ep"][:, :24], P["ef"][:, : res.C.shape[1]] @ start.T)
    assert err(P, res.p2p) <= err(P, direct) + 0.005
    assert err(P, res.p2p) < 0.02
    assert np.mean(res.p2p == P["gt"]) > 0.7


def test_gt_C_start(problem):
    P = problem
    C0 = fit_C(P["ep"][:, :6], P["sub"].mass, P["ef"][:, :10], P["gt"])
    start = nearest_neighbors(P["ep"][:, :6], P["ef"][:, :10] @ C0.T)
    res = run(P, init_C=C0)
    assert err(P, res.p2p) < 0.5 * err(P, start)
    assert err(P, res.p2p) < 0.02


@pytest.mark.parametrize("method", ["knn", "regularized"])
def test_refinement_repairs_noisy_map(problem, method):
    P = problem
    rng = np.random.default_rng(0)
    noisy = P["gt"].copy()
    bad = rng.random(len(noisy)) < 0.3
    noisy[bad] = rng.integers(0, P["full"].n_vertices, int(bad.sum()))
    cfg = ZoomOutConfig(method=method, k0=6, k_end=24)
    res = run(P, cfg, init_p2p=noisy)
    assert err(P, noisy) > 0.1
    assert err(P, res.p2p) < 0.03, err(P, res.p2p)


def test_sampled_steps_match_full_resolution(problem):
    P = problem
    noisy = P["gt"].copy()
    noisy[::3] = 0
    a = run(
        P,
        ZoomOutConfig(method="knn", k0=6, k_end=24, n_samples_part=200, n_samples_full=400),
        init_p2p=noisy,
    )
    b = run(
        P,
        ZoomOutConfig(method="knn", k0=6, k_end=24, n_samples_part=None, n_samples_full=None),
        init_p2p=noisy,
    )
    assert abs(err(P, a.p2p) - err(P, b.p2p)) < 0.01


def test_extra_final_iterations_and_rpmr_steps(problem):
    """Extra final iterations repeat the last size (stopping at a fixed point); rpmr_steps
    restricts RPMR to the first / last growth steps."""
    P = problem
    base = dict(k0=6, k_end=12, n_samples_part=200, n_samples_full=400)
    a = run(P, ZoomOutConfig(method="knn", n_extra_final=3, **base), init_p2p=P["gt"].copy())
    n_grow = 12 - 6 + 1
    assert a.history[:n_grow] == schedule(6, 12, 1, P["r"], P["k"], P["ef"].shape[1])
    assert n_grow < len(a.history) <= n_grow + 3
    assert all(h == a.history[n_grow - 1] for h in a.history[n_grow:])
    for steps, expect in ((2, [0, 1]), (-2, [n_grow - 2, n_grow - 1]), (None, list(range(n_grow)))):
        snaps = []
        run(
            P,
            ZoomOutConfig(
                method="regularized", rpmr_every=1, rpmr_steps=steps, n_extra_final=1, **base
            ),
            init_p2p=P["gt"].copy(),
            callback=snaps.append,
        )
        assert [s["step"] for s in snaps if s["method"] == "rpmr"] == expect
    with pytest.raises(InputError, match="sampling"):
        run(P, ZoomOutConfig(method="knn", sampling="fps"), init_p2p=P["gt"].copy())


def test_sampling_modes_repair_noisy_map(problem):
    """Both subsampling modes (area-weighted, uniform) repair a 25 %-corrupted map."""
    P = problem
    noisy = P["gt"].copy()
    noisy[::4] = 0
    for sampling in ("area", "random"):
        res = run(
            P,
            ZoomOutConfig(
                method="knn",
                k0=6,
                k_end=24,
                n_samples_part=150,
                n_samples_full=300,
                sampling=sampling,
            ),
            init_p2p=noisy,
        )
        assert err(P, res.p2p) < 0.03, (sampling, err(P, res.p2p))


def test_target_mask_restricts_targets(problem):
    P = problem
    mask = np.zeros(P["full"].n_vertices, bool)
    mask[P["gt"]] = True
    mask = P["full"].grow(mask, 2)
    init = np.zeros(len(P["gt"]), np.int64)  # all outside-ish; re-assigned within the mask
    init[:] = np.flatnonzero(~mask)[0]
    res = run(P, init_p2p=init, target_mask=mask)
    assert mask[res.p2p].all()


def test_callback_and_cancel(problem):
    P = problem
    snaps = []
    res = run(
        P,
        ZoomOutConfig(
            method="regularized",
            rpmr_steps=None,
            k0=6,
            k_end=12,
            full_every=2,
            n_samples_part=200,
            n_samples_full=400,
        ),
        init_p2p=P["gt"].copy(),
        callback=snaps.append,
    )
    steps = [s["step"] for s in snaps]
    assert steps == list(range(len(res.history)))
    assert [(s["k_part"], s["k_full"]) for s in snaps] == res.history
    assert [s["method"] for s in snaps[:2]] == ["knn", "rpmr"]
    assert all(s["p2p"].dtype == np.int64 and s["p2p"].shape == P["gt"].shape for s in snaps)
    snaps[0]["p2p"][:] = -5  # copies: mutating one snapshot leaves the others and the result
    assert snaps[-1]["p2p"].min() >= 0 and res.p2p.min() >= 0
    assert np.all(np.diff([s["elapsed"] for s in snaps]) >= 0)
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 3

    with pytest.raises(Cancelled):
        run(P, init_p2p=P["gt"].copy(), cancel=cancel)


def test_input_errors(problem):
    P = problem
    with pytest.raises(InputError, match="exactly one"):
        run(P)
    with pytest.raises(InputError, match=r"init_p2p.*\(\d+,\)"):
        run(P, init_p2p=np.zeros(5, np.int64))
    with pytest.raises(InputError, match="mass_part"):
        zoomout(P["ep"], P["sub"].mass[:-1], P["ef"], P["full"].mass, init_p2p=P["gt"])


# ---- real data -----------------------------------------------------------------------------

DATA = os.environ.get("SPFC_DATA")


@pytest.mark.data
@pytest.mark.skipif(not DATA, reason="SPFC_DATA not set (folder containing shrec16_partial_train/)")
def test_shrec_dog_gt_small_C_refines():
    from spfc_core import load_mesh

    root = Path(DATA) / "shrec16_partial_train"
    null_raw = load_mesh(root / "null" / "dog.off.gz")
    part_raw = load_mesh(root / "cuts" / "cuts_dog_shape_3.off.gz")
    with gzip.open(root / "cuts" / "cuts_dog_shape_3.baryc_gt.gz", "rt") as fh:
        g = np.loadtxt(fh)
    gt = null_raw.faces[g[:, 0].astype(int) - 1, np.argmax(g[:, 1:], axis=1)]
    null, (part,), _ = normalize_together(null_raw, [part_raw])
    lp, ep = part.eigenpairs(60)
    lf, ef = null.eigenpairs(120)
    r = estimate_rank(lp, lf[:90] if len(lf) >= 90 else lf)
    C0 = fit_C(ep[:, :10], part.mass, ef[:, :12], gt)
    V = null.vertices
    start = nearest_neighbors(ep[:, :10], ef[:, :12] @ C0.T)
    res = zoomout(
        ep, part.mass, ef, null.mass, init_C=C0, r=r, k=90, config=ZoomOutConfig(method="knn")
    )
    e0 = np.linalg.norm(V[start] - V[gt], axis=1).mean()
    e1 = np.linalg.norm(V[res.p2p] - V[gt], axis=1).mean()
    assert e1 < 0.7 * e0 and e1 < 0.05


def test_zoomout_object_steps_are_the_function(problem):
    """ZoomOut(config) run step by step, called whole and zoomout() agree exactly."""
    P = problem
    cfg = ZoomOutConfig(
        method="regularized", rpmr_steps=None, k0=6, k_end=14, n_samples_part=200, full_every=3
    )
    args = (P["ep"], P["sub"].mass, P["ef"], P["full"].mass)
    kw = dict(init_p2p=P["gt"].copy(), r=P["r"], k=P["k"], evals_part=P["lp"])
    snaps = []
    expected = zoomout(*args, config=cfg, callback=snaps.append, **kw)
    refiner = ZoomOut(cfg)
    np.testing.assert_array_equal(refiner(*args, **kw).p2p, expected.p2p)
    state = refiner.start(*args, **kw)
    assert state.step == 0 and state.p2p_step == -1 and not state.done
    infos = []
    while not state.done:
        infos.append(refiner.step(state))
    result = refiner.result(state)
    np.testing.assert_array_equal(result.p2p, expected.p2p)
    np.testing.assert_array_equal(result.C, expected.C)
    assert result.history == expected.history == state.history
    assert [(i["step"], i["method"], i["p2p_step"]) for i in infos] == [
        (s["step"], s["method"], s["p2p_step"]) for s in snaps
    ]
    assert [refiner.uses_rpmr(i, state.n_grow) for i in range(len(infos))] == [
        i["method"] == "rpmr" for i in infos
    ]
    with pytest.raises(RuntimeError, match="finished"):
        refiner.step(state)


def test_zoomout_object_checks_its_config_when_started(problem):
    P = problem
    refiner = ZoomOut(ZoomOutConfig())
    refiner.config.step = 0  # assigned after construction
    with pytest.raises(InputError, match=r"ZoomOutConfig\.step: must be an integer >= 1"):
        refiner.start(P["ep"], P["sub"].mass, P["ef"], P["full"].mass, init_p2p=P["gt"])
