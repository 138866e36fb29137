"""R_part diagnostics at the ground-truth regions of shrec16-multipart (no solver run).

For every piece X_i of the 16 problems of ``bench_localization.py`` (SHREC'16 cuts, m = 3,
8 classes × 2 shapes, seed 0) and its ground-truth region G_i on the full shape, with the
binary indicator the solver starts its z-steps from (z = +init_z on G_i, −init_z elsewhere;
``init_z`` = 1.5):

* **offset**: ``μ_j / λ_j`` (exact Hamiltonian eigenvalues against the piece's Dirichlet
  eigenvalues, j = 1..10), for the potential sharpness s = 1 (the paper's
  ``V = τ(1 − η(z))``), s = 2, s = 3, and the sharp limit ``V = τ·1[outside G_i]``;
* **preference**: whether ``R_part`` (exact, first 10 eigenvalues, and the solver's reduced,
  band-limited model) is lower at G_i than at G_i grown or shrunk by ``--rings`` rings, i.e.
  whether the term prefers the right extent.

Usage::

    SPFC_DATA=/path/to/data python benchmarks/bench_rpart.py OUT.json [--classes dog,cat]

OUT.json (outside the repository: the data are research-only) holds every piece's numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from spfc_core.config import SolverConfig  # noqa: E402
from spfc_core.datasets import shrec16_multipart  # noqa: E402
from spfc_core.hamiltonian import (  # noqa: E402
    ExactHamiltonianSolver,
    HamiltonianConfig,
    PartRegularizer,
    ReducedHamiltonianBasis,
)
from spfc_core.mesh import normalize_together  # noqa: E402

from _common import resolve_root_or_exit  # noqa: E402

CLASSES = ["cat", "centaur", "david", "dog", "horse", "michael", "victoria", "wolf"]
K_EXACT = 10


def exact_energy(reg: PartRegularizer, solver: ExactHamiltonianSolver, V: np.ndarray) -> tuple:
    lam = reg.lam[:K_EXACT]
    mu = solver.solve(V, lam.size)[0]
    return float(np.sum((mu - lam) ** 2 / lam**2)), mu / lam


def piece_report(full, part, region, init_z, rings, basis, solver_cfg) -> dict:
    solver = ExactHamiltonianSolver(full, tol=1e-6)
    grown = full.grow(region, rings)
    shrunk = ~full.grow(~region, rings)
    out: dict = {"area_fraction": float(part.area / full.area)}
    for s in (1.0, 2.0, 3.0):
        cfg = HamiltonianConfig(k_h=20, mode="exact", resolve_band=0.0, sharpness=s)
        reg = PartRegularizer(full, part, cfg)
        energies = {}
        for name, mask in (("gt", region), ("grown", grown), ("shrunk", shrunk)):
            V = reg.potential(np.where(mask, init_z, -init_z))
            energies[name], ratio = exact_energy(reg, solver, V)
            if name == "gt":
                out[f"ratio_s{s:g}"] = ratio.tolist()
        out[f"exact_s{s:g}"] = energies
        red_cfg = dataclasses.replace(solver_cfg.hamiltonian, sharpness=s)
        red = PartRegularizer(full, part, red_cfg, basis=basis)
        if red.k_h:
            out[f"reduced_s{s:g}"] = {
                name: red.energy(np.where(mask, init_z, -init_z))
                for name, mask in (("gt", region), ("grown", grown), ("shrunk", shrunk))
            }
    reg = PartRegularizer(full, part, HamiltonianConfig(k_h=20, mode="exact", resolve_band=0.0))
    out["ratio_sharp"] = exact_energy(reg, solver, reg.tau * (~region).astype(float))[1].tolist()
    return out


def prefers_gt(e: dict) -> bool:
    return e["gt"] < e["grown"] and e["gt"] < e["shrunk"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="JSON output path (outside the repository)")
    ap.add_argument("--classes", default=",".join(CLASSES))
    ap.add_argument("--per-class", type=int, default=2)
    ap.add_argument("--rings", type=int, default=2)
    ap.add_argument("--data", default=None, help="data folder (default: $SPFC_DATA)")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    solver_cfg = SolverConfig()
    root = resolve_root_or_exit("shrec16-multipart", args.data)
    pieces = []
    for pb in shrec16_multipart(
        root, "cuts", classes=args.classes.split(","), per_class=args.per_class, m=3, seed=0
    ):
        full, parts, _ = normalize_together(pb.full, pb.parts)
        basis = ReducedHamiltonianBasis(full, solver_cfg.hamiltonian.basis_size)
        for i, (part, region) in enumerate(zip(parts, pb.part_regions(), strict=True)):
            rep = piece_report(full, part, region, solver_cfg.init_z, args.rings, basis, solver_cfg)
            rep["name"] = f"{pb.name}/{i + 1}"
            pieces.append(rep)
            print(
                f"{rep['name']:34s} μ1/λ1 s=1 {rep['ratio_s1'][0]:5.2f} s=2 "
                f"{rep['ratio_s2'][0]:5.2f} s=3 {rep['ratio_s3'][0]:5.2f} sharp "
                f"{rep['ratio_sharp'][0]:5.2f} | exact R prefers GT: s=1 "
                f"{prefers_gt(rep['exact_s1'])} s=2 {prefers_gt(rep['exact_s2'])} s=3 "
                f"{prefers_gt(rep['exact_s3'])}",
                flush=True,
            )
        Path(args.out).write_text(json.dumps(pieces, indent=1))

    def median_ratio(key: str, j: int) -> float:
        return float(np.median([p[key][j] for p in pieces]))

    def mean_dev(key: str) -> float:
        return float(np.mean([np.mean(np.abs(np.array(p[key]) - 1.0)) for p in pieces]))

    print(f"\n{len(pieces)} pieces, binary start z = ±{solver_cfg.init_z}")
    print("| potential | median μ1/λ1 | median μ5/λ5 | mean |μj/λj − 1|, j ≤ 10 |")
    print("|---|---|---|---|")
    for key, label in (
        ("ratio_s1", "s = 1 (default)"),
        ("ratio_s2", "s = 2"),
        ("ratio_s3", "s = 3"),
        ("ratio_sharp", "sharp limit"),
    ):
        print(
            f"| {label} | {median_ratio(key, 0):.2f} | {median_ratio(key, 4):.2f} | "
            f"{mean_dev(key):.2f} |"
        )
    rings = args.rings
    print(f"\n| R_part at the GT region below GT grown and shrunk by {rings} rings | pieces |")
    print("|---|---|")
    for key in ("exact_s1", "exact_s2", "exact_s3", "reduced_s1", "reduced_s2", "reduced_s3"):
        have = [p for p in pieces if key in p]
        n_ok = sum(prefers_gt(p[key]) for p in have)
        print(f"| {key.replace('_', ', ')} | {n_ok} / {len(have)} |")


if __name__ == "__main__":
    main()
