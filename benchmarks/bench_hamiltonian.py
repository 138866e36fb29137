"""R_part (Hamiltonian eigenvalue alignment): reduced vs exact path, localisation, MS speed.

On a SHREC'16 null shape (normalised together with its cuts, area(Y) = 1) and on a generated
mesh it measures

1. accuracy of the reduced-basis μ against the exact shift-invert μ for the ground-truth step
   potential ``V = τ (1 - 1[gt region])`` and for a smooth potential, for several basis sizes;
2. seconds per ``energy_and_grad`` evaluation of both paths (k_h = 20);
3. stand-alone localisation (:func:`localize_by_spectrum`, R_part alone and with optional
   priors): area-weighted IoU of ``{η > 0.5}`` against the gt region, and time;
4. Mumford–Shah energy + gradient time.

The gt region of a cut is the set of full-shape vertices within one mean edge length of the
cut's vertices transported by the barycentric ground truth, with complement components of
fewer than 20 vertices (sampling holes) filled in.

Usage::

    OMP_NUM_THREADS=1 python benchmarks/bench_hamiltonian.py --root $SPFC_DATA \\
        [--shape dog] [--cuts 3 5 8] [--skip-localize]
"""

from __future__ import annotations

import argparse
import logging
import os
import time
import warnings

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from spfc_core import MeshWarning, Shape, load_mesh
from spfc_core.hamiltonian import (
    HamiltonianConfig,
    PartRegularizer,
    ReducedHamiltonianBasis,
)
from spfc_core.localization import localize_by_spectrum
from spfc_core.mesh import normalize_together
from spfc_core.segmentation import MumfordShah

log = logging.getLogger("bench_hamiltonian")


def gt_region(full: Shape, gt: np.ndarray, fill: int = 20) -> np.ndarray:
    """(n,) bool region of ``full`` covered by a part with barycentric gt rows ``tri w1 w2 w3``."""
    tri = full.faces[gt[:, 0].astype(np.int64) - 1]
    pts = np.einsum("ij,ijk->ik", gt[:, 1:4], full.vertices[tri])
    e = full.edges
    h = np.linalg.norm(full.vertices[e[:, 0]] - full.vertices[e[:, 1]], axis=1).mean()
    d, _ = cKDTree(pts).query(full.vertices)
    reg = d < h
    out = np.flatnonzero(~reg)
    _, lab = connected_components(full.adjacency[out][:, out], directed=False)
    reg[out[(np.bincount(lab) < fill)[lab]]] = True
    return reg


def iou(mass: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    return float(mass[a & b].sum() / mass[a | b].sum())


def timed(fun, *args, repeats: int = 5) -> float:
    fun(*args)
    t0 = time.perf_counter()
    for _ in range(repeats):
        fun(*args)
    return (time.perf_counter() - t0) / repeats


def accuracy_and_speed(
    full: Shape, part: Shape, region: np.ndarray, label: str, sizes: list[int], k_h: int = 20
) -> None:
    exact = PartRegularizer(full, part, HamiltonianConfig(k_h=k_h, mode="exact"))
    tau = exact.tau
    x = full.vertices
    smooth_z = (
        2.0
        * np.sin(4.0 * x[:, 0] / np.ptp(x[:, 0]) * np.pi)
        * np.cos(3.0 * x[:, 1] / np.ptp(x[:, 1]))
    )
    z_gt = np.where(region, 30.0, -30.0)  # V = τ(1 - 1[region]) to machine precision
    cases = {"gt step": z_gt, "smooth": smooth_z}
    mu_ex = {name: exact.eigenvalues(z) for name, z in cases.items()}
    t_ex = timed(exact.energy_and_grad, smooth_z, repeats=3)
    print(
        f"[{label}] n={full.n_vertices} k_h={k_h} tau={tau:.1f} (8*lambda_kh(part)); "
        f"R_exact(gt)={exact.energy_from_eigenvalues(mu_ex['gt step']):.4f}; "
        f"exact energy+grad {t_ex * 1e3:.0f} ms"
    )
    for K in sizes:
        if K > full.n_vertices - 2:
            continue
        basis = ReducedHamiltonianBasis(full, K)
        red = PartRegularizer(full, part, HamiltonianConfig(k_h=k_h, basis_size=K), basis=basis)
        t_red = timed(red.energy_and_grad, smooth_z)
        parts = []
        for name, z in cases.items():
            mu_r = red.eigenvalues(z)
            rel = np.abs(mu_r - mu_ex[name]) / mu_ex[name]
            parts.append(
                f"{name}: rel.err max {rel.max():.3g} median {np.median(rel):.3g} "
                f"R {red.energy_from_eigenvalues(mu_r):.4f}"
            )
        print(
            f"[{label}]   K={K:4d} reduced energy+grad {t_red * 1e3:6.1f} ms | " + " | ".join(parts)
        )


def localization(
    full: Shape,
    part: Shape,
    region: np.ndarray,
    label: str,
    basis: ReducedHamiltonianBasis,
    region_sym: np.ndarray | None = None,
    quick: bool = False,
) -> None:
    variants = {
        "reduced, 1 start": dict(),
        "reduced, +MS 0.1 +area 10": dict(ms_weight=0.1, area_weight=10.0),
        "reduced, 20 bump starts": dict(n_bump_centres=5),
        "reduced, bumps +MS +area": dict(n_bump_centres=5, ms_weight=0.1, area_weight=10.0),
        "reduced +exact polish 30": dict(polish_exact_iter=30),
    }
    if quick:
        variants = {
            k: variants[k]
            for k in ("reduced, 1 start", "reduced, 20 bump starts", "reduced, bumps +MS +area")
        }
    s = full.mass

    def report(name: str, res) -> None:
        found = res.z > 0
        sym = f" (sym gt {iou(s, found, region_sym):.3f})" if region_sym is not None else ""
        print(
            f"[{label}]   localize {name:28s} IoU {iou(s, found, region):.3f}{sym}  "
            f"area found {s[found].sum():.3f} gt {s[region].sum():.3f}  "
            f"E {res.energy:.4g}  evals {res.n_evals}  {res.seconds:.1f} s"
        )

    for name, kw in variants.items():
        res = localize_by_spectrum(
            full, part, HamiltonianConfig(), maxiter=200, return_info=True, basis=basis, **kw
        )
        report(name, res)
    if not quick:
        res = localize_by_spectrum(
            full, part, HamiltonianConfig(mode="exact"), maxiter=100, return_info=True
        )
        report("exact, 1 start, 100 it", res)


def generated_pair() -> tuple[Shape, Shape, np.ndarray]:
    """A closed ellipsoid (icosphere, 2562 vertices) and its cap ``x < 0.2`` (normalised)."""
    import trimesh

    sph = trimesh.creation.icosphere(subdivisions=4)
    v = np.asarray(sph.vertices) * np.array([1.6, 1.0, 0.7])
    full = Shape.from_arrays(v, np.asarray(sph.faces), name="ellipsoid")
    mask = full.vertices[:, 0] < 0.2
    part, _ = full.submesh(mask)
    full_n, parts, _ = normalize_together(full, [part])
    return full_n, parts[0], mask


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", default=os.environ.get("SPFC_DATA"))
    ap.add_argument("--shape", default="dog")
    ap.add_argument("--cuts", type=int, nargs="+", default=[3, 5, 8])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 200, 300])
    ap.add_argument("--skip-localize", action="store_true")
    ap.add_argument("--quick", action="store_true", help="3 localisation variants only")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    warnings.simplefilter("ignore", MeshWarning)

    args.sizes = sorted(args.sizes, reverse=True)
    g_full, g_part, g_mask = generated_pair()
    accuracy_and_speed(g_full, g_part, g_mask, "generated", args.sizes)

    if not args.root:
        print("SPFC_DATA not set: real-data measurements skipped")
        return
    base = os.path.join(args.root, "shrec16_partial_train")
    full_raw = load_mesh(os.path.join(base, "null", f"{args.shape}.off.gz"))
    full, _, factor = normalize_together(full_raw, [])  # one factor for the full shape and cuts
    full.eigenpairs(max(max(args.sizes), 200))  # cached for every basis size below
    ms = MumfordShah(full)
    z = np.random.default_rng(0).standard_normal(full.n_vertices)
    print(
        f"Mumford-Shah energy+grad at n={full.n_vertices}: "
        f"{timed(ms.energy_and_grad, z, repeats=20) * 1e3:.2f} ms"
    )
    basis = None
    for k in args.cuts:
        name = f"cuts_{args.shape}_shape_{k}"
        part_raw = load_mesh(os.path.join(base, "cuts", f"{name}.off.gz"))
        gt = np.loadtxt(os.path.join(base, "cuts", f"{name}.baryc_gt.gz"))
        parts = [part_raw.scaled(factor)]
        if basis is None:
            t0 = time.perf_counter()
            basis = ReducedHamiltonianBasis(full, 200)
            print(f"reduced basis K=200 built in {time.perf_counter() - t0:.1f} s")
        region = gt_region(full, gt)
        gt_sym = np.loadtxt(os.path.join(base, "cuts", f"{name}.baryc_gt_sym.gz"))
        region_sym = gt_region(full, gt_sym)
        label = f"{name} (part area {parts[0].area:.3f})"
        accuracy_and_speed(full, parts[0], region, label, args.sizes)
        if not args.skip_localize:
            localization(full, parts[0], region, label, basis, region_sym, args.quick)


if __name__ == "__main__":
    main()
