"""Benchmark of the FSPM data term (spfc_core.dataterm) on SHREC'16 cuts.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_dataterm.py [--pairs dog:3,david:3,horse:3]
        [--alphas 0.05] [--data /work/shared/data/shrec16_partial_train] [--solver-compare]

For every pair (null shape + one cut, normalised together so area(null) = 1, k = 90 Neumann
eigenpairs each) it solves the Q-step with η = ground-truth region indicator (an oracle, only
to validate the data term) and with η = 1, and reports r, solve time and the mean geodesic
error (heat method on the null shape, divided by sqrt(area) = 1) of ``pointmap_from_q`` with
the "rows" and the "delta" embedding, on a fixed random sample of part vertices.

Descriptors: SHOT from ``spfc_core.descriptors.shot`` when that module provides it, else WKS
computed here (100 energies, same energy range for part and full, rows scaled to unit norm).

``--solver-compare`` times the own Riemannian CG against pymanopt's ConjugateGradient on the
same Q-step subproblem (time to reach the same objective value).

Research data only: nothing derived from it is written into the repository.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

import numpy as np

import spfc_core
from spfc_core import dataterm, madmm, stiefel
from spfc_core.mesh import normalize_together

DATA = Path("/work/shared/data/shrec16_partial_train")
K = 90


def wks(evals: np.ndarray, evecs: np.ndarray, e_range: tuple[float, float], n_e: int = 100):
    """Wave kernel signature on a fixed log-energy range, rows scaled to unit L2 norm."""
    lo, hi = e_range
    es = np.linspace(lo, hi, n_e)
    sigma = 7.0 * (es[1] - es[0])
    lam = np.maximum(evals[1:], 1e-12)
    w = np.exp(-((es[None, :] - np.log(lam)[:, None]) ** 2) / (2 * sigma**2))  # (k-1, n_e)
    w /= w.sum(axis=0, keepdims=True)
    desc = (evecs[:, 1:] ** 2) @ w
    return desc / np.linalg.norm(desc, axis=1, keepdims=True)


def gt_vertices(path: Path, null: spfc_core.Shape) -> np.ndarray:
    tab = np.loadtxt(path)
    tri = tab[:, 0].astype(np.int64) - 1
    w = tab[:, 1:4]
    return null.faces[tri, np.argmax(w, axis=1)].astype(np.int64)


class GeoEval:
    """Geodesic errors on a fixed sample of part vertices (distances from their gt images)."""

    def __init__(self, null: spfc_core.Shape, gt: np.ndarray, n_sample: int = 400, seed: int = 0):
        import potpourri3d as pp3d

        rng = np.random.default_rng(seed)
        self.sample = np.sort(rng.choice(len(gt), size=min(n_sample, len(gt)), replace=False))
        solver = pp3d.MeshHeatMethodDistanceSolver(
            np.asarray(null.vertices), np.asarray(null.faces)
        )
        self.dist = np.stack([solver.compute_distance(int(gt[p])) for p in self.sample])
        self.scale = 1.0 / np.sqrt(null.area)

    def __call__(self, pred: np.ndarray) -> float:
        e = self.dist[np.arange(len(self.sample)), pred[self.sample]] * self.scale
        return float(e.mean())


def descriptors(full, part, ef, vf, ep, vp):
    try:
        from spfc_core import descriptors as dmod  # written concurrently by another engineer

        if hasattr(dmod, "shot"):
            rad = 0.04 * np.sqrt(full.area)
            return dmod.shot(full, rad), dmod.shot(part, rad), "SHOT"
    except ImportError:
        pass
    rng = (float(np.log(ef[1])), float(np.log(ef[-1])))
    return wks(ef, vf, rng), wks(ep, vp, rng), "WKS"


def prepare(cls: str, idx: int, data: Path, force_wks: bool = False):
    null = spfc_core.load_mesh(data / "null" / f"{cls}.off.gz")
    cut_path = data / "cuts" / f"cuts_{cls}_shape_{idx}.off.gz"
    cut = spfc_core.load_mesh(cut_path)
    gt = gt_vertices(data / "cuts" / f"cuts_{cls}_shape_{idx}.baryc_gt.gz", null)
    full, (part,), _ = normalize_together(null, [cut])
    t = time.perf_counter()
    ef, vf = full.eigenpairs(K)
    ep, vp = part.eigenpairs(K)
    t_eig = time.perf_counter() - t
    t = time.perf_counter()
    if force_wks:
        rng = (float(np.log(ef[1])), float(np.log(ef[-1])))
        g, f, dname = wks(ef, vf, rng), wks(ep, vp, rng), "WKS"
    else:
        g, f, dname = descriptors(full, part, ef, vf, ep, vp)
    t_desc = time.perf_counter() - t
    eta_gt = np.zeros(full.n_vertices)
    eta_gt[gt] = 1.0
    return dict(
        name=f"{cls}_{idx}",
        full=full,
        part=part,
        ef=ef,
        vf=vf,
        ep=ep,
        vp=vp,
        g=g,
        f=f,
        gt=gt,
        eta_gt=eta_gt,
        desc=dname,
        t_eig=t_eig,
        t_desc=t_desc,
        geo=GeoEval(null, gt),
        area_ratio=part.area / full.area,
    )


def run_pair(p: dict, alpha: float, cfg_kw: dict) -> list[dict]:
    r = dataterm.estimate_rank(p["ep"], p["ef"])
    a = dataterm.part_coefficients(p["vp"], p["part"].mass, p["f"])
    rows = []
    for eta_name, eta in (("gt", p["eta_gt"]), ("ones", None)):
        b = dataterm.full_coefficients(p["vf"], p["full"].mass, p["g"], eta)
        cfg = madmm.DataTermConfig(alpha=alpha, **cfg_kw)
        t, c = time.perf_counter(), time.process_time()
        sol = madmm.solve_q(a, b, p["ef"], r, cfg)
        t_solve, t_cpu = time.perf_counter() - t, time.process_time() - c
        q0 = np.eye(K, r)
        res = dict(
            pair=p["name"],
            eta=eta_name,
            alpha=alpha,
            r=r,
            t_solve=t_solve,
            t_cpu=t_cpu,
            n_outer=sol.n_iter,
            n_inner=sol.inner_total,
            converged=sol.converged,
            e0=sol.energy_history[0],
            e=sol.energy,
        )
        for emb in ("rows", "delta"):
            kw = dict(embedding=emb, mass_part=p["part"].mass, mass_full=p["full"].mass)
            pm = dataterm.pointmap_from_q(sol.Q, p["vp"], p["vf"], r, **kw)
            res[f"err_{emb}"] = p["geo"](pm)
            if eta_name == "gt":
                pm_m = dataterm.pointmap_from_q(
                    sol.Q, p["vp"], p["vf"], r, target_mask=p["eta_gt"] > 0.5, **kw
                )
                res[f"err_{emb}_masked"] = p["geo"](pm_m)
            res[f"err_{emb}_Q0"] = p["geo"](dataterm.pointmap_from_q(q0, p["vp"], p["vf"], r, **kw))
        rows.append(res)
    return rows


def solver_compare(p: dict, alpha: float) -> dict:
    """Same Q-step subproblem (first MADMM Q-step from [I; 0], rho = 1): own CG vs pymanopt.

    Reports, for optimality gaps 1e-2 and 1e-3 relative to ``f(Q0) - f*`` (f* from a 5000
    iteration own run), the iterations and CPU seconds each solver needs (runs with increasing
    iteration limits, each timed from scratch).
    """
    import pymanopt
    from pymanopt.manifolds import Stiefel
    from pymanopt.optimizers import ConjugateGradient

    r = dataterm.estimate_rank(p["ep"], p["ef"])
    a = dataterm.part_coefficients(p["vp"], p["part"].mass, p["f"])
    b = dataterm.full_coefficients(p["vf"], p["full"].mass, p["g"], p["eta_gt"])
    s = dataterm.coefficient_scale(a)
    lam = dataterm.normalized_evals(p["ef"], K)
    wa, bn = a[:r] / s, b / s
    q0 = np.eye(K, r)
    z = madmm.shrink_columns(wa - q0.T @ bn, alpha)
    obj = madmm.QStepObjective(lam, bn, wa - z, 1.0)
    f0 = obj.cost(q0)
    f_star = stiefel.minimize(obj.cost, obj.egrad, q0, max_iter=5000, gtol=1e-10).cost
    manifold = Stiefel(K, r)

    @pymanopt.function.numpy(manifold)
    def cost(x):
        return obj.cost(x)

    @pymanopt.function.numpy(manifold)
    def egrad(x):
        return obj.egrad(x)

    problem = pymanopt.Problem(manifold, cost, euclidean_gradient=egrad)

    def own(n):
        return stiefel.minimize(obj.cost, obj.egrad, q0, max_iter=n, gtol=1e-14).cost

    def pym(n):
        opt = ConjugateGradient(
            max_iterations=n, min_gradient_norm=1e-14, min_step_size=1e-16, verbosity=0
        )
        return float(opt.run(problem, initial_point=q0).cost)

    out = {"r": r, "f0": f0, "f_star": f_star}
    for gap in (1e-2, 1e-3):
        target = f_star + gap * (f0 - f_star)
        for name, fn in (("own", own), ("pymanopt", pym)):
            res = None
            for n in (10, 20, 40, 80, 160, 320, 640, 1280, 2560):
                c = time.process_time()
                f = fn(n)
                dt = time.process_time() - c
                if f <= target:
                    res = (n, round(dt, 3))
                    break
            out[f"{name}@{gap:g}"] = res
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--pairs", default="dog:3,david:3,horse:3")
    ap.add_argument("--alphas", default=str(dataterm.DEFAULT_ALPHA))
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument("--solver-compare", action="store_true")
    ap.add_argument("--wks", action="store_true", help="use WKS even if SHOT exists")
    ap.add_argument("--max-outer", type=int, default=None)
    ap.add_argument("--inner", type=int, default=None)
    ap.add_argument("--rho0", type=float, default=None)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    cfg_kw = {}
    if args.max_outer:
        cfg_kw["max_outer"] = args.max_outer
    if args.inner:
        cfg_kw["inner_iters"] = args.inner
    if args.rho0:
        cfg_kw["rho0"] = args.rho0
    alphas = [float(x) for x in args.alphas.split(",")]
    for spec in args.pairs.split(","):
        cls, idx = spec.split(":")
        p = prepare(cls, int(idx), Path(args.data), force_wks=args.wks)
        print(
            f"# {p['name']}: n_X={p['part'].n_vertices} area ratio {p['area_ratio']:.3f} "
            f"desc={p['desc']} d={p['g'].shape[1]} eig {p['t_eig']:.2f}s desc {p['t_desc']:.2f}s",
            flush=True,
        )
        if args.solver_compare:
            print("  solver compare:", solver_compare(p, alphas[0]), flush=True)
        for alpha in alphas:
            for res in run_pair(p, alpha, cfg_kw):
                print(
                    "  "
                    + " ".join(
                        f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in res.items()
                    ),
                    flush=True,
                )


if __name__ == "__main__":
    main()
