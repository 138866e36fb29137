"""Tests of the FSPM data term, its MADMM solver and the Stiefel CG."""

from __future__ import annotations

import time

import numpy as np
import pytest

from spfc_core import dataterm, madmm, stiefel
from spfc_core.errors import Cancelled, InputError


def _random_problem(k=12, r=5, d=20, seed=0):
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((k, d))
    b = rng.standard_normal((k, d))
    evals = np.sort(rng.uniform(0.0, 50.0, k))
    evals[0] = 0.0
    return a, b, evals, r, rng


def _known_optimum(k=12, r=5, d=30, seed=1):
    """Q* = signed column selection (so off(Q*^T Λ Q*) = 0), A[:r] = Q*^T B (data residual 0)."""
    rng = np.random.default_rng(seed)
    evals = np.sort(rng.uniform(1.0, 40.0, k))
    cols = rng.permutation(k)[:r]
    q_star = np.zeros((k, r))
    q_star[cols, np.arange(r)] = rng.choice([-1.0, 1.0], r)
    b = rng.standard_normal((k, d))
    a = rng.standard_normal((k, d))
    a[:r] = q_star.T @ b
    return a, b, evals, r, q_star, rng


# ---- rank -------------------------------------------------------------------------------------


def test_estimate_rank_counts_part_eigenvalues_below_full_max():
    full = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    part = np.array([0.0, 2.5, 3.9, 4.0, 7.0])
    assert dataterm.estimate_rank(part, full) == 3  # 0, 2.5, 3.9 < 4 (strict)
    assert dataterm.estimate_rank(part[::-1], full) == 3  # order does not matter
    assert dataterm.estimate_rank(np.array([0.0, 9.0]), np.array([0.0, 1e-3])) == 1
    assert dataterm.estimate_rank(full * 0.1, full) == 5  # capped at k


# ---- gradients ----------------------------------------------------------------------------------


def test_qstep_euclidean_gradient_matches_finite_differences():
    a, b, evals, r, rng = _random_problem(k=14, r=6, d=9)
    lam = dataterm.normalized_evals(evals, 14)
    t = rng.standard_normal((r, 9))
    obj = madmm.QStepObjective(lam, b, t, rho=0.7)
    q = stiefel.random_point(14, r, rng)
    g = obj.egrad(q)
    for _ in range(3):
        e = rng.standard_normal(q.shape)
        h = 1e-6
        fd = (obj.cost(q + h * e) - obj.cost(q - h * e)) / (2 * h)
        assert fd == pytest.approx(float(np.vdot(g, e)), rel=1e-6, abs=1e-8)
    # Also away from the manifold (the formula is the ambient gradient).
    q2 = rng.standard_normal(q.shape)
    e = rng.standard_normal(q.shape)
    fd = (obj.cost(q2 + 1e-6 * e) - obj.cost(q2 - 1e-6 * e)) / 2e-6
    assert fd == pytest.approx(float(np.vdot(obj.egrad(q2), e)), rel=1e-6)


def test_eta_gradient_matches_finite_differences_and_value():
    rng = np.random.default_rng(3)
    n, k, d, r = 150, 10, 7, 4
    phi = rng.standard_normal((n, k))
    mass = rng.uniform(0.5, 1.5, n) / n
    g = rng.standard_normal((n, d))
    a = rng.standard_normal((k, d))
    q = stiefel.random_point(k, r, rng)
    eta = rng.uniform(0.1, 0.9, n)
    alpha = 0.3
    val, grad = dataterm.data_term_eta_grad(q, a, phi, mass, g, eta, r, alpha, eps=1e-6)
    assert grad.shape == (n,)
    b = dataterm.full_coefficients(phi, mass, g, eta)
    exact = dataterm.data_energy(q, a, b, r, alpha)
    assert val == pytest.approx(exact, abs=alpha * d * 1e-6 + 1e-12)
    term = dataterm.EtaDataTerm(q, a, phi, mass, g, r, alpha, eps=1e-6)
    h = 1e-6
    for _ in range(3):
        e = rng.standard_normal(n)
        fd = (term(eta + h * e)[0] - term(eta - h * e)[0]) / (2 * h)
        assert fd == pytest.approx(float(grad @ e), rel=1e-6)
    for v in (0, 17, n - 1):
        e = np.zeros(n)
        e[v] = 1.0
        fd = (term(eta + h * e)[0] - term(eta - h * e)[0]) / (2 * h)
        assert fd == pytest.approx(grad[v], rel=1e-5, abs=1e-9)


def test_eta_gradient_is_finite_at_zero_residual_columns():
    _, b, _, r, q_star, rng = _known_optimum(k=8, r=3, d=5)
    n = 60
    phi = np.linalg.qr(rng.standard_normal((n, 8)))[0]
    mass = np.ones(n)
    g = rng.standard_normal((n, 5))
    eta = np.ones(n)
    bb = dataterm.full_coefficients(phi, mass, g, eta)
    a = np.zeros((8, 5))
    a[:r] = q_star.T @ bb  # residual exactly zero at eta = 1
    val, grad = dataterm.data_term_eta_grad(q_star, a, phi, mass, g, eta, r, alpha=1.0)
    assert np.all(np.isfinite(grad))
    assert val == pytest.approx(5 * dataterm.DEFAULT_EPS, rel=1e-3)
    assert np.abs(grad).max() < 1e-6


# ---- Stiefel -------------------------------------------------------------------------------------


def test_stiefel_cg_stays_on_manifold_and_decreases():
    a, b, evals, r, rng = _random_problem(k=20, r=8, d=15)
    lam = dataterm.normalized_evals(evals, 20)
    obj = madmm.QStepObjective(lam, b, a[:r], rho=1.0)
    q0 = stiefel.random_point(20, r, rng)
    costs = []
    res = stiefel.minimize(
        obj.cost, obj.egrad, q0, max_iter=200, callback=lambda i, f, gn: costs.append(f)
    )
    assert stiefel.orthonormality_error(res.q) < 1e-10
    assert np.all(np.diff(costs) <= 1e-12)  # Armijo: monotone
    assert res.cost < 0.5 * obj.cost(q0)
    g0 = np.linalg.norm(stiefel.project(q0, obj.egrad(q0)))
    assert res.grad_norm < 1e-2 * g0
    # Projection is idempotent and yields tangent vectors: sym(Q^T V) = 0.
    v = stiefel.project(res.q, rng.standard_normal(res.q.shape))
    assert np.linalg.norm(stiefel.sym(res.q.T @ v)) < 1e-12
    assert np.allclose(stiefel.project(res.q, v), v)


def test_retraction_keeps_point_for_zero_step():
    rng = np.random.default_rng(0)
    q = stiefel.random_point(9, 4, rng)
    assert np.allclose(stiefel.retract(q, np.zeros_like(q)), q, atol=1e-13)
    q2 = stiefel.retract(q, 3.0 * rng.standard_normal(q.shape))
    assert stiefel.orthonormality_error(q2) < 1e-12


# ---- prox ----------------------------------------------------------------------------------------


def test_column_shrinkage_is_the_l21_prox():
    rng = np.random.default_rng(5)
    t = rng.standard_normal((6, 40)) * rng.uniform(0.0, 2.0, 40)[None, :]
    t[:, 3] = 0.0
    c = 1.1
    z = madmm.shrink_columns(t, c)
    nt = np.linalg.norm(t, axis=0)
    nz = np.linalg.norm(z, axis=0)
    small = nt <= c
    assert small.any() and (~small).any()
    assert np.all(nz[small] == 0.0)
    # Optimality of min_z c||z||_{2,1} + 1/2 ||z - t||^2 column by column.
    big = ~small
    resid = z[:, big] - t[:, big] + c * z[:, big] / nz[big][None, :]
    assert np.abs(resid).max() < 1e-12
    assert np.allclose(nz[big], nt[big] - c)

    # And it beats random perturbations of itself.
    def obj(zz):
        return c * np.linalg.norm(zz, axis=0).sum() + 0.5 * np.sum((zz - t) ** 2)

    for _ in range(20):
        assert obj(z) <= obj(z + 1e-3 * rng.standard_normal(z.shape))


# ---- MADMM ---------------------------------------------------------------------------------------


def test_madmm_reaches_known_optimum():
    a, b, evals, r, q_star, rng = _known_optimum()
    v = stiefel.project(q_star, rng.standard_normal(q_star.shape))
    q0 = stiefel.retract(q_star, 0.4 * v / np.linalg.norm(v))
    cfg = madmm.DataTermConfig(alpha=0.5, rho0=1.0, max_outer=400, inner_iters=20, tol=1e-7)
    sol = madmm.solve_q(a, b, evals, r, cfg, Q0=q0)
    e0 = dataterm.q_energy(q0, a, b, evals, r, 0.5)
    assert sol.energy_history[0] == pytest.approx(e0)
    assert sol.energy < 1e-4 * e0
    assert stiefel.orthonormality_error(sol.Q) < 1e-10
    # Q = Q* up to signs (distinct eigenvalues: eigenspaces are one-dimensional).
    overlap = np.abs(sol.Q.T @ q_star)
    assert np.abs(overlap - np.eye(r)).max() < 1e-2
    s = dataterm.coefficient_scale(a)
    assert np.linalg.norm(a[:r] - sol.Q.T @ b) / s < 1e-2


def test_madmm_energy_decreases_overall():
    a, b, evals, r, _ = _random_problem(k=16, r=6, d=25, seed=7)
    sol = madmm.solve_q(a, b, evals, r, madmm.DataTermConfig(max_outer=80))
    h = np.asarray(sol.energy_history)
    assert sol.energy == pytest.approx(h.min())
    assert h[-1] < 0.8 * h[0]
    assert stiefel.orthonormality_error(sol.Q) < 1e-10
    assert sol.n_iter == len(h) - 1


def test_solution_is_scale_invariant():
    """TOSCA units vs normalised: lengths x c scale A, B by c and eigenvalues by 1/c^2."""
    a, b, evals, r, _ = _random_problem(seed=11)
    cfg = madmm.DataTermConfig(max_outer=30)
    s1 = madmm.solve_q(a, b, evals, r, cfg)
    c = 120.0
    s2 = madmm.solve_q(c * a, c * b, evals / c**2, r, cfg)
    assert np.allclose(s1.energy_history, s2.energy_history, rtol=1e-6)
    assert np.allclose(s1.Q, s2.Q, atol=1e-6)
    assert dataterm.q_energy(s1.Q, a, b, evals, r, 0.1) == pytest.approx(
        dataterm.q_energy(s1.Q, c * a, c * b, evals / c**2, r, 0.1)
    )


def test_callback_iterations_increase_per_stage():
    a, b, evals, r, _ = _random_problem(seed=2)
    snaps = []
    cfg = madmm.DataTermConfig(max_outer=6, inner_iters=3, min_outer=10)
    sol = madmm.solve_q(a, b, evals, r, cfg, callback=snaps.append)
    outer = [s for s in snaps if s["stage"] == "q_outer"]
    inner = [s for s in snaps if s["stage"] == "q_inner"]
    assert [s["iteration"] for s in outer] == list(range(1, 7))
    its = [s["iteration"] for s in inner]
    assert its == list(range(1, len(its) + 1)) and len(its) == sol.inner_total >= 6
    el = [s["elapsed"] for s in snaps]
    assert np.all(np.diff(el) >= 0)
    for s in outer:
        assert {"total", "data", "off"} <= set(s["energies"]) and s["rho"] > 0


def test_cancel_raises_within_bound():
    rng = np.random.default_rng(0)
    k, r, d = 90, 40, 352
    a = rng.standard_normal((k, d))
    b = rng.standard_normal((k, d))
    evals = np.sort(rng.uniform(0, 100, k))
    cfg = madmm.DataTermConfig(max_outer=100000, tol=1e-14)
    t_cancel = time.perf_counter() + 0.3
    with pytest.raises(Cancelled):
        madmm.solve_q(a, b, evals, r, cfg, cancel=lambda: time.perf_counter() > t_cancel)
    assert time.perf_counter() - t_cancel < 0.2


def test_input_errors_name_shapes():
    a, b, evals, r, _ = _random_problem()
    with pytest.raises(InputError, match=r"\(12, 19\)"):
        madmm.solve_q(a, b[:, :19], evals, r)
    with pytest.raises(InputError, match="rank"):
        madmm.solve_q(a, b, evals, 13)
    with pytest.raises(InputError, match="eigenvalues"):
        madmm.solve_q(a, b, evals[:5], r)
    with pytest.raises(InputError, match="eta"):
        dataterm.full_coefficients(np.ones((5, 3)), np.ones(5), np.ones((5, 2)), np.ones(4))
    with pytest.raises(InputError):
        madmm.DataTermConfig(alpha=-1.0)


# ---- maps ----------------------------------------------------------------------------------------


def test_pointmap_recovers_planted_correspondence():
    rng = np.random.default_rng(4)
    n, k, r = 500, 20, 8
    phi_y = rng.standard_normal((n, k))
    q_star = stiefel.random_point(k, r, rng)
    subset = rng.choice(n, 120, replace=False)
    phi_x = np.hstack([(phi_y @ q_star)[subset], rng.standard_normal((120, k - r))])
    pm = dataterm.pointmap_from_q(q_star, phi_x, phi_y, r)
    assert pm.dtype == np.int64 and pm.shape == (120,)
    assert np.array_equal(pm, subset)
    # Delta embedding with equal masses on matching vertices recovers it too.
    my = rng.uniform(0.5, 1.5, n)
    pm_d = dataterm.pointmap_from_q(
        q_star, phi_x, phi_y, r, embedding="delta", mass_part=my[subset], mass_full=my
    )
    assert np.array_equal(pm_d, subset)
    # Target mask: only allowed vertices are returned.
    mask = np.zeros(n, dtype=bool)
    mask[subset[:60]] = True
    pm_m = dataterm.pointmap_from_q(q_star, phi_x, phi_y, r, target_mask=mask)
    assert mask[pm_m].all()
    assert np.array_equal(pm_m[:60], subset[:60])


def test_functional_map_from_q():
    q = stiefel.random_point(10, 4, np.random.default_rng(0))
    c = dataterm.functional_map_from_q(q)
    assert c.shape == (10, 10)
    assert np.allclose(c[:, :4], q) and np.all(c[:, 4:] == 0)
    coeff_part = np.zeros(10)
    coeff_part[:4] = [1.0, 2.0, 3.0, 4.0]
    assert np.allclose(c @ coeff_part, q @ coeff_part[:4])


def test_energy_stagnation_stops_early():
    a, b, evals, r, _ = _random_problem(k=16, r=6, d=25, seed=8)
    cfg = madmm.DataTermConfig(max_outer=500, tol=1e-12, energy_tol=1e-2, patience=5)
    sol = madmm.solve_q(a, b, evals, r, cfg)
    assert sol.converged and sol.stop_reason == "energy" and sol.n_iter < 500
    h = sol.energy_history
    # The criterion held: the last `patience` iterations improved the best energy by < 1 %.
    assert min(h[: sol.n_iter - 5 + 1]) - sol.energy < 1e-2 * min(h[: sol.n_iter - 5 + 1])
    full = madmm.solve_q(a, b, evals, r, madmm.DataTermConfig(max_outer=500, patience=0))
    assert full.stop_reason in ("residuals", "max_outer")
    assert sol.energy <= 1.1 * full.energy


def test_q_step_names_are_still_importable_from_dataterm() -> None:
    for name in ("DataTermConfig", "QSolution", "QStepObjective", "shrink_columns", "solve_q"):
        assert getattr(dataterm, name) is getattr(madmm, name)
    from spfc_core.dataterm import DataTermConfig

    assert DataTermConfig is madmm.DataTermConfig
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        dataterm.nope  # noqa: B018
