"""Localisation benchmark: SHREC'16 cuts, m = 3 parts, 8 classes × 2 shapes, seed 0.

Mean area-weighted IoU of {η_i > 0.5} against the ground-truth regions
(:meth:`MultiPartProblem.part_regions`), BEFORE refinement, and solver seconds per problem,
for the variants

* ``full``        the default :class:`~spfc_core.config.SolverConfig`;
* ``no-rpart``    γ1 = 0 (no Hamiltonian part regulariser, hence no spectral proposal choice);
* ``geodesic``    geodesically consistent placements (``proposal_geodesic = True``, the
  default, with the default ``reloc_blend_placed``); ``no-geodesic`` is the previous default
  (descriptor votes and their spectral choice alone);
* ``geo-blend-NN`` placements, whose densities re-localisations mix in at NN %
  (``reloc_blend_placed = NN / 100``);
* ``no-select``   R_part in the z-step, one proposal setting (``proposal_select = False``);
* ``independent`` joint = False (no partition of unity, independent region proposals);
* ``wks``         WKS descriptors instead of SHOT;
* ``sharp2``      R_part with the sharpened potential ``V = (τ/2)(1 − tanh 2z)``
  (:attr:`~spfc_core.hamiltonian.HamiltonianConfig.sharpness`);
* ``calibrated``  R_part with the defect-corrected reduced model
  (:attr:`~spfc_core.hamiltonian.HamiltonianConfig.calibrate`);
* ``soft``        soft z-step starts (``reloc_z = 0.3``) with R_part at sharpness 2;
* ``soft-no-rpart`` the same without R_part (γ1 = 0);
* ``proposal``    the initial descriptor-vote proposal alone (IoU of ``Z_init``, from the full run).

Every row also records, per outer iteration, the IoU at the start of the z-step (after the
re-localisation) and how many labels {η_i > ½} the z-step changed (``zsteps``; printed as
``z: IoU at start (changed labels)``).

Usage::

    SPFC_DATA=/path/to/data python benchmarks/bench_localization.py OUT.json \
        [--variants full,no-rpart,independent] [--classes dog,cat] [--per-class 2] \
        [--subset cuts|holes] [--dev | --problems cuts_cat_shape_3,cuts_dog_shape_5]

``--dev`` runs the development split (shape_1, shape_2 and every odd-numbered shape of every
class; never the even shapes from 4 up, which are the test split); ``--problems`` runs the named
partials. Both cut every partial into m = 3 pieces with seed 0, as the default list.

The JSON holds every problem's per-part IoUs and timings. The data are research-only: write
OUT.json outside the repository.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))  # _common, also when imported

from spfc_core.config import SolverConfig  # noqa: E402
from spfc_core.datasets import Shrec16Partial, make_multipart, shrec16_multipart  # noqa: E402
from spfc_core.evaluate import indicator_iou  # noqa: E402
from spfc_core.solver import eta_of, solve  # noqa: E402

from _common import resolve_root_or_exit  # noqa: E402

CLASSES = ["cat", "centaur", "david", "dog", "horse", "michael", "victoria", "wolf"]


def variant_config(name: str) -> SolverConfig:
    cfg = SolverConfig()
    if name == "default":  # gamma1 = 1 (band-limited R_part, see SolverConfig)
        return cfg
    if name in ("full", "rpart"):  # the paper's full objective, with R_part
        return dataclasses.replace(cfg, gamma1=1.0)
    if name == "no-rpart":
        return dataclasses.replace(cfg, gamma1=0.0)
    if name == "no-geodesic":  # the descriptor votes and their spectral choice alone
        return dataclasses.replace(cfg, proposal_geodesic=False)
    if name == "geodesic":  # placements first
        return dataclasses.replace(cfg, proposal_geodesic=True)
    if name.startswith("geo-blend"):  # re-localisations mix in the placement densities
        share = float(name.split("-")[-1]) / 100
        return dataclasses.replace(cfg, proposal_geodesic=True, reloc_blend_placed=share)
    if name == "no-select":
        return dataclasses.replace(cfg, proposal_select=False)
    if name == "independent":  # FSPM per part with its own localisation
        return dataclasses.replace(cfg, joint=False, gamma1=0.0)
    if name == "sharp2":
        return dataclasses.replace(
            cfg, hamiltonian=dataclasses.replace(cfg.hamiltonian, sharpness=2.0)
        )
    if name == "calibrated":
        return dataclasses.replace(
            cfg, hamiltonian=dataclasses.replace(cfg.hamiltonian, calibrate=True)
        )
    if name in ("soft", "soft-no-rpart"):
        soft = dataclasses.replace(
            cfg,
            reloc_z=0.3,
            hamiltonian=dataclasses.replace(cfg.hamiltonian, sharpness=2.0),
        )
        return soft if name == "soft" else dataclasses.replace(soft, gamma1=0.0)
    if name == "wks":
        return dataclasses.replace(
            cfg, descriptors=dataclasses.replace(cfg.descriptors, kind="wks")
        )
    raise SystemExit(f"unknown variant {name!r}")


def is_dev_partial(name: str) -> bool:
    """Development split: shape_1, shape_2 and every odd-numbered shape of every class."""
    number = int(name.rsplit("_", 1)[1])
    return number in (1, 2) or number % 2 == 1


def named_problems(root, names: list[str], m: int = 3, seed: int = 0) -> list:
    """Multi-part problems of the named partials, built as :func:`shrec16_multipart` does."""
    ds = Shrec16Partial(root)
    probs = []
    for name in names:
        part, full, gt, _ = ds.load(name)
        prob = make_multipart(part, full, gt, m=m, seed=seed, name=f"{name}_m{m}_s{seed}")
        prob.metadata.update(dataset="shrec16_partial", partial=name, cls=ds.class_of(name))
        probs.append(prob)
    return probs


def dev_names(root, subset: str, classes: list[str]) -> list[str]:
    return [n for n in Shrec16Partial(root).partials(subset, classes) if is_dev_partial(n)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", help="JSON output path (outside the repository)")
    ap.add_argument("--variants", default="full,no-rpart,independent")
    ap.add_argument("--classes", default=",".join(CLASSES))
    ap.add_argument("--per-class", type=int, default=2)
    ap.add_argument("--subset", default="cuts", choices=["cuts", "holes"])
    ap.add_argument("--data", default=None, help="data folder (default: $SPFC_DATA)")
    ap.add_argument(
        "--dev", action="store_true", help="the development split (--subset, --classes)"
    )
    ap.add_argument("--problems", default=None, help="comma-separated partial names")
    args = ap.parse_args()
    warnings.filterwarnings("ignore")
    root = resolve_root_or_exit("shrec16-multipart", args.data)
    if args.problems:
        names = args.problems.split(",")
        if args.dev and not all(is_dev_partial(n) for n in names):
            raise SystemExit("--dev: a named problem is in the test split")
        probs = named_problems(root, names)
    elif args.dev:
        probs = named_problems(root, dev_names(root, args.subset, args.classes.split(",")))
    else:
        probs = list(
            shrec16_multipart(
                root,
                args.subset,
                classes=args.classes.split(","),
                per_class=args.per_class,
                m=3,
                seed=0,
            )
        )
    report: dict = {"problems": [p.name for p in probs], "variants": {}}
    for vname in args.variants.split(","):
        cfg = variant_config(vname)
        rows = []
        for pb in probs:
            t0 = time.perf_counter()
            st = solve(pb.full, pb.parts, cfg)
            dt = time.perf_counter() - t0
            regs = pb.part_regions()
            iou = [indicator_iou(pb.full, st.etas[i + 1], regs[i]) for i in range(len(regs))]
            iou0 = [
                indicator_iou(pb.full, eta_of(st.Z_init[i + 1]), regs[i]) for i in range(len(regs))
            ]
            zsteps = [
                dict(
                    iou_start=float(
                        np.mean([indicator_iou(pb.full, eta[i + 1], r) for i, r in enumerate(regs)])
                    ),
                    label_changes=int(h.get("z_label_changes", -1)),
                )
                for eta, h in zip(st.z_starts, st.energy_history, strict=True)
            ]
            rows.append(
                dict(
                    name=pb.name,
                    iou=iou,
                    iou_init=iou0,
                    zsteps=zsteps,
                    seconds=dt,
                    n_full=int(pb.full.n_vertices),
                    timings={k: float(v) for k, v in st.timings.items()},
                )
            )
            ztrace = " ".join(f"{z['iou_start']:.3f} ({z['label_changes']})" for z in zsteps)
            print(
                f"{vname:12s} {pb.name:28s} IoU {np.mean(iou):.3f} (init {np.mean(iou0):.3f})"
                f" {dt:6.1f} s  z: {ztrace}",
                flush=True,
            )
        mean = float(np.mean([np.mean(r["iou"]) for r in rows]))
        mean0 = float(np.mean([np.mean(r["iou_init"]) for r in rows]))
        secs = float(np.mean([r["seconds"] for r in rows]))
        report["variants"][vname] = dict(
            config=dataclasses.asdict(cfg),
            rows=rows,
            mean_iou=mean,
            mean_iou_init=mean0,
            seconds_per_problem=secs,
        )
        print(
            f"== {vname}: mean IoU {mean:.3f} (initial proposal {mean0:.3f}), "
            f"{secs:.1f} s / problem",
            flush=True,
        )
        Path(args.out).write_text(json.dumps(report, indent=1))
    print("\n| variant | mean IoU | initial IoU | s / problem |\n|---|---|---|---|")
    for vname, v in report["variants"].items():
        print(
            f"| {vname} | {v['mean_iou']:.3f} | {v['mean_iou_init']:.3f} | "
            f"{v['seconds_per_problem']:.1f} |"
        )


if __name__ == "__main__":
    main()
