"""Large inputs: time, peak memory and accuracy of matching at a working resolution.

Usage::

    SPFC_DATA=/work/shared/data OMP_NUM_THREADS=1 python benchmarks/bench_large.py \\
        [--data DATA] [--names cuts_david_shape_1,cuts_cat_shape_1] [--splits 1,2,3,4,5] \\
        [--sizes 30000,100000,200000] [--parts 3] [--workdir /tmp/large/bench] \\
        [--out /tmp/large/bench.json]

Problem: a SHREC'16 cuts partial (development split) cut into ``--parts`` pieces by
:func:`spfc_core.datasets.make_multipart` (seed 0) against its 10k null shape: the native
problem. Large versions: the null shape and every part are split uniformly, each triangle into
``s × s`` flat triangles (``s`` in ``--splits``; about 10k · s² vertices: s = 2 → 40k,
3 → 90k, 4 → 160k, 5 → 250k). The geometry is unchanged and the first vertices of every
subdivided mesh are the original ones, so the ground truth carries over: an original part
vertex keeps its own; a new vertex takes the ground truth of the original vertex with the
largest barycentric weight. The meshes are written as OFF files into ``--workdir``.

``--sizes N,...`` (instead of ``--splits``) makes full shapes of about N vertices: the null
shape decimated to N / s² vertices (fast-simplification, ``s = ceil(sqrt(N / n))``), then split
s × s; the decimated vertices are projected onto the null shape for the barycentric weights of
the evaluation. The parts are split with ``s = round(sqrt(N / n))``
(30k → parts split 2 × 2, 100k → 3 × 3, i.e. 10–30k-vertex parts, 200k → 4 × 4), not decimated,
so their first vertices stay the original ones.

Every run is a fresh child process (``--child``) that loads the OFF files, runs
``match(full, parts, MatchConfig())`` (defaults: ``working_vertices = 10000``) and writes its
maps and labels; its peak resident memory is the child's ``ru_maxrss`` and its CPU time
``ru_utime + ru_stime`` (``os.wait4``; single-threaded, so on a loaded machine the CPU seconds
are what an idle machine's wall clock would show). The native 10k problem is run with
``working_vertices = 0`` (the old path) in the same script.

Accuracy (Kim protocol on the 10k null shape, heat-method geodesics, errors in units of
sqrt(area)): a predicted vertex of a subdivided full shape is a barycentric point of a null
triangle; its error is the barycentric interpolation of the distances from the ground-truth
vertex to that triangle's corners (exactly the standard error for a native prediction).
``err_orig``: over the original part vertices (the native problem's points, same ground truth,
so directly comparable with the native row); ``err_all``: over every input part vertex with
the carried ground truth. ``iou``: area-weighted IoU of {η_i > 0.5} on the original null
vertices (the first vertices of the subdivided full shape) against the ground-truth regions.

Research data: read in place; the subdivided meshes go to ``--workdir`` (outside the
repository, e.g. /tmp), nothing derived from the data is written into the repository.
"""

# ruff: noqa: E402  (thread variables are set before numpy is imported)
from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import json
import platform
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------------------------
# Uniform flat subdivision
# --------------------------------------------------------------------------------------------


def split_uniform(vertices: np.ndarray, faces: np.ndarray, s: int):
    """Split every triangle into ``s²`` flat triangles.

    Returns
    -------
    V : (n', 3) ndarray
    F : (s² f, 3) int64 ndarray
        Same orientation as the input.
    W : (n', n) sparse CSR matrix
        Barycentric weights of every new vertex over the input vertices (``V = W @ vertices``);
        the first ``n`` rows are the identity.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    n = len(v)
    if s == 1:
        return v.copy(), f.copy(), sp.identity(n, format="csr")
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    keys, inv = np.unique(e[:, 0] * n + e[:, 1], return_inverse=True)
    eu, ev = keys // n, keys % n
    n_e, n_f = len(keys), len(f)
    n_int = (s - 1) * (s - 2) // 2
    lattice = [(i, j, s - i - j) for i in range(s + 1) for j in range(s + 1 - i)]
    index = {p: t for t, p in enumerate(lattice)}
    interior = [p for p in lattice if min(p) >= 1]
    rank = {p: t for t, p in enumerate(interior)}
    eid = inv.reshape(3, n_f)  # edges (a,b), (b,c), (c,a) of every face
    corner = (f[:, 0], f[:, 1], f[:, 2])
    gid = np.empty((n_f, len(lattice)), dtype=np.int64)
    for p, t in index.items():
        nz = [q for q in range(3) if p[q] > 0]
        if len(nz) == 1:
            gid[:, t] = corner[nz[0]]
        elif len(nz) == 2:
            q0, q1 = nz
            ed = eid[{(0, 1): 0, (1, 2): 1, (0, 2): 2}[(q0, q1)]]
            w_u = np.where(corner[q0] == eu[ed], p[q0], s - p[q0])  # lattice weight on u
            gid[:, t] = n + ed * (s - 1) + (s - w_u - 1)
        else:
            gid[:, t] = n + n_e * (s - 1) + np.arange(n_f) * n_int + rank[p]
    n_new = n + n_e * (s - 1) + n_f * n_int
    tt = np.arange(1, s)
    er = (n + np.arange(n_e)[:, None] * (s - 1) + (tt - 1)[None]).ravel()
    rows = [np.arange(n), er, er]
    cols = [np.arange(n), np.repeat(eu, s - 1), np.repeat(ev, s - 1)]
    vals = [np.ones(n), np.tile(1 - tt / s, n_e), np.tile(tt / s, n_e)]
    for p in interior:
        for q in range(3):
            rows.append(gid[:, index[p]])
            cols.append(corner[q])
            vals.append(np.full(n_f, p[q] / s))
    W = sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_new, n)
    )
    tris = [
        (
            index[(i + 1, j, s - 1 - i - j)],
            index[(i, j + 1, s - 1 - i - j)],
            index[(i, j, s - i - j)],
        )
        for i in range(s)
        for j in range(s - i)
    ]
    tris += [
        (
            index[(i, j + 1, s - 1 - i - j)],
            index[(i + 1, j, s - 1 - i - j)],
            index[(i + 1, j + 1, s - 2 - i - j)],
        )
        for i in range(s - 1)
        for j in range(s - 1 - i)
    ]
    F = gid[:, np.array(tris)].reshape(-1, 3)
    return W @ v, F, W


def full_of_size(full, n_target: int):
    """The null shape at about ``n_target`` vertices (``--sizes``): decimated to
    ``n_target / s²`` vertices (:func:`spfc_core.resolution.decimate`, ``s = ceil(sqrt(n_target
    / n))``), then every triangle split ``s × s``.

    Returns
    -------
    V, F : vertices and faces of the new full shape
    W : (n', n) sparse CSR matrix
        Barycentric weights of every new vertex on the null shape (split weights composed with
        the closest-point projection of the decimated vertices onto the null shape).
    """
    import fast_simplification

    from spfc_core.mesh import Shape
    from spfc_core.resolution import surface_projection, working_mesh_problems

    s = int(np.ceil(np.sqrt(n_target / full.n_vertices)))
    n_base = round(n_target / s**2)
    for agg in (3, 5, 7, 9):  # the library's order: gentlest first, until near the target
        v, f = fast_simplification.simplify(
            np.array(full.vertices, dtype=np.float64, order="C"),
            np.array(full.faces, dtype=np.int64, order="C"),
            target_count=round(full.n_faces * n_base / full.n_vertices),
            agg=agg,
        )
        if len(v) <= 1.02 * n_base:
            break
    base = Shape.from_arrays(v, f, name=full.name, warn_topology=False)
    # the null shapes' few tiny holes may close: a benchmark shape, so only defects count
    problems = [
        p for p in working_mesh_problems(full, base) if "boundary" not in p and "Euler" not in p
    ]
    if problems:
        raise SystemExit(f"cannot decimate the null shape to {n_base}: {problems}")
    tri, bary = surface_projection(base.vertices, full)
    rows = np.repeat(np.arange(base.n_vertices), 3)
    W_base = sp.csr_matrix(
        (bary.ravel(), (rows, full.faces[tri].ravel())), shape=(base.n_vertices, full.n_vertices)
    )
    V, F, W_split = split_uniform(base.vertices, base.faces, s)
    return V, F, (W_split @ W_base).tocsr()


def write_off(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(vertices)} {len(faces)} 0\n")
        np.savetxt(fh, vertices, fmt="%.9g")
        np.savetxt(fh, np.c_[np.full(len(faces), 3), faces], fmt="%d")


# --------------------------------------------------------------------------------------------
# Child: one match
# --------------------------------------------------------------------------------------------


def child(spec_path: str) -> int:
    from spfc_core.config import MatchConfig
    from spfc_core.mesh import load_mesh
    from spfc_core.pipeline import match

    spec = json.loads(Path(spec_path).read_text())
    warnings.simplefilter("ignore")
    t0 = time.perf_counter()
    full = load_mesh(spec["full"])
    parts = [load_mesh(p) for p in spec["parts"]]
    t1 = time.perf_counter()
    cfg = MatchConfig()
    cfg.working_vertices = int(spec["working_vertices"])
    messages = []

    def cb(snap) -> None:
        if snap.stage == "setup" and "working resolution" in snap.message:
            messages.append(snap.message)

    result = match(full, parts, cfg, callback=cb)
    t2 = time.perf_counter()
    arrays = {f"p2p_{i}": p.p2p for i, p in enumerate(result.parts)}
    arrays["labels"] = result.labels
    arrays["etas"] = result.etas
    np.savez(spec["result"], **arrays)
    summary = {
        "load_s": t1 - t0,
        "match_s": t2 - t1,
        "timings": result.timings,
        "working_resolution": result.working_resolution,
        "messages": messages,
        "n_full": full.n_vertices,
        "n_parts": [p.n_vertices for p in parts],
    }
    Path(spec["summary"]).write_text(json.dumps(summary, default=float))
    return 0


def run_child(spec: dict, workdir: Path, tag: str) -> dict:
    spec = dict(spec, result=str(workdir / f"{tag}.npz"), summary=str(workdir / f"{tag}.json"))
    spec_path = workdir / f"{tag}.spec.json"
    spec_path.write_text(json.dumps(spec))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "--child", str(spec_path)], env=env
    )
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    if status != 0:
        raise SystemExit(f"child {tag} failed with status {status}")
    out = json.loads(Path(spec["summary"]).read_text())
    out.update(
        wall_s=wall,
        peak_rss_mb=usage.ru_maxrss / 1024.0,
        cpu_s=usage.ru_utime + usage.ru_stime,
        load_avg=list(os.getloadavg()),
    )
    with np.load(spec["result"]) as z:
        out["arrays"] = {k: z[k] for k in z.files}
    return out


# --------------------------------------------------------------------------------------------
# Parent
# --------------------------------------------------------------------------------------------


def evaluate(problem, W_full, W_parts, arrays, ev, gt_masks, rng, full_shape=None) -> dict:
    """Errors on the null shape of a (possibly subdivided) result; see the module docstring."""
    from spfc_core.evaluate import indicator_iou

    n_null = problem.full.n_vertices
    # η on the null vertices: they are the first vertices of a split full shape; a decimated
    # one (--sizes) gives each null vertex the η of the largest weight of its closest point
    if W_full.shape[0] >= n_null and (W_full[:n_null] != sp.identity(n_null)).nnz == 0:
        null_rows = np.arange(n_null)
    else:
        from spfc_core.resolution import surface_projection

        tri, bary = surface_projection(problem.full.vertices, full_shape)
        null_rows = full_shape.faces[tri, np.argmax(bary, axis=1)]
    err_orig, err_all, ious = [], [], []
    for i, (gt, Wp) in enumerate(zip(problem.gts, W_parts, strict=True)):
        pred = arrays[f"p2p_{i}"]
        n_orig = gt.n_part
        carried = gt.vertex_map[np.asarray(Wp.argmax(axis=1)).ravel()]
        rows = np.arange(len(pred))
        sample = np.sort(rng.choice(rows, min(len(rows), 4000), replace=False))
        for sel, out in ((np.arange(n_orig), err_orig), (sample, err_all)):
            g = carried[sel]
            ok = g >= 0
            sel, g = sel[ok], g[ok]
            Wr = W_full[pred[sel]].tocoo()
            d = ev.pair_distances(g[Wr.row], Wr.col)
            e = np.bincount(Wr.row, weights=d * Wr.data, minlength=len(sel)) / ev.sqrt_area
            out.append(e)
        ious.append(indicator_iou(problem.full, arrays["etas"][i + 1][null_rows], gt_masks[i]))
    return {
        "err_orig": float(np.mean(np.concatenate(err_orig))),
        "err_all": float(np.mean(np.concatenate(err_all))),
        "iou": float(np.mean(ious)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", help="folder holding shrec16_partial_train/ (default $SPFC_DATA)")
    ap.add_argument("--names", default="cuts_david_shape_1", help="comma-separated partials")
    ap.add_argument("--splits", default="1,2,3,4,5", help="subdivision factors s (1 = native)")
    ap.add_argument(
        "--sizes",
        default=None,
        help="full-shape vertex counts instead of --splits (e.g. 30000,100000,200000; the "
        "native problem is run first unless --skip-native)",
    )
    ap.add_argument(
        "--skip-native", action="store_true", help="with --sizes: do not run the native problem"
    )
    ap.add_argument("--parts", type=int, default=3, help="parts per problem (make_multipart)")
    ap.add_argument("--workdir", default="/tmp/large/bench", help="subdivided meshes, results")
    ap.add_argument("--out", help="JSON with every measurement")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return child(args.child)

    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(ROOT / "benchmarks"))  # _common
    from spfc_core.datasets import Shrec16Partial, gt_image_region, make_multipart
    from spfc_core.evaluate import GeodesicEvaluator
    from spfc_core.mesh import Shape

    from _common import resolve_root_or_exit

    ds = Shrec16Partial(resolve_root_or_exit("shrec16", args.data))
    workdir = Path(args.workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    if args.sizes:
        # negative: a target size
        splits = [1] * (not args.skip_native) + [-int(n) for n in args.sizes.split(",")]
    else:
        splits = [int(s) for s in args.splits.split(",")]
    rows = []
    print(f"machine: {platform.node()}, {os.cpu_count()} CPUs; load {os.getloadavg()}", flush=True)
    header = (
        "| problem | s | n_full | n_parts | working | CPU s | load+match s | match s | peak MB "
        "| err_orig | err_all | IoU | load avg |"
    )
    print(header + "\n|" + "---|" * 13, flush=True)
    for name in args.names.split(","):
        warnings.simplefilter("ignore")
        pair = ds.load(name)
        problem = make_multipart(pair.part, pair.full, pair.gt, m=args.parts, seed=0)
        ev = GeodesicEvaluator(problem.full)
        gt_masks = [gt_image_region(problem.full, g.vertex_map) for g in problem.gts]
        for s in splits:
            variants = [("native", 0)] if s == 1 else [("working", 10000)]
            if s < 0:
                V, F, W_full = full_of_size(problem.full, -s)
                s_part = max(1, round(np.sqrt(-s / problem.full.n_vertices)))
                tag = f"{name}_n{-s}"
            else:
                V, F, W_full = split_uniform(problem.full.vertices, problem.full.faces, s)
                s_part = s
                tag = f"{name}_s{s}"
            files = {"full": str(workdir / f"{tag}_full.off"), "parts": []}
            write_off(Path(files["full"]), V, F)
            W_parts = []
            for i, part in enumerate(problem.parts):
                Vp, Fp, Wp = split_uniform(part.vertices, part.faces, s_part)
                W_parts.append(Wp)
                path = workdir / f"{tag}_part{i + 1}.off"
                write_off(path, Vp, Fp)
                files["parts"].append(str(path))
            for label, wv in variants:
                out = run_child(dict(files, working_vertices=wv), workdir, f"{tag}_{label}")
                acc = evaluate(
                    problem,
                    W_full,
                    W_parts,
                    out.pop("arrays"),
                    ev,
                    gt_masks,
                    np.random.default_rng(0),
                    Shape.from_arrays(V, F, warn_topology=False),
                )
                out.update(acc, problem=name, s=s, variant=label)
                rows.append(out)
                wr = out["working_resolution"]
                working = (
                    f"{wr['full']['working_vertices']} / "
                    + "+".join(str(p["working_vertices"]) for p in wr["parts"])
                    if wr
                    else "input"
                )
                print(
                    f"| {name} ({label}) | {s} | {out['n_full']} | "
                    f"{'+'.join(map(str, out['n_parts']))} | {working} | {out['cpu_s']:.1f} | "
                    f"{out['wall_s']:.1f} | {out['match_s']:.1f} | {out['peak_rss_mb']:.0f} | "
                    f"{100 * out['err_orig']:.2f} | {100 * out['err_all']:.2f} | "
                    f"{out['iou']:.3f} | {' '.join(f'{x:.1f}' for x in out['load_avg'])} |",
                    flush=True,
                )
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
