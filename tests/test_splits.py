"""The evaluation regime (dev/test split) and the FAUST_r cross-subject protocol, on generated
data: :mod:`spfc_core.datasets.splits`, ``FaustR.multipart_pairs``, ``spfc bench --split`` and
``faust-multipart --cross-subject``."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from spfc_core import InputError, Shape, bench, cli
from spfc_core.datasets import (
    FaustR,
    faust_cut,
    faust_multipart,
    select_split,
    shape_split,
    split_of,
    write_baryc_gt,
    write_vts,
)
from spfc_core.pipeline import fast_test_config

# --------------------------------------------------------------------------------------------
# split_of
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("problem", "split"),
    [
        (1, "dev"),
        (2, "dev"),
        (3, "dev"),
        (4, "test"),
        (5, "dev"),
        (6, "test"),
        (14, "test"),
        (15, "dev"),
        ("cuts_cat_shape_1", "dev"),
        ("cuts_cat_shape_2", "dev"),
        ("holes_dog_shape_9", "dev"),
        ("cuts_wolf_shape_4", "test"),
        ("holes_centaur_shape_12", "test"),
        ("cuts_cat_shape_11_m3_s0", "dev"),
        ("cuts_cat_shape_10_m3_s0_h2", "test"),
        ("tr_reg_001_to_tr_reg_000_m3_s0", "test"),
        ("tr_reg_091_to_tr_reg_000_m2_drop1_s0", "test"),
        ("tr_reg_042", "test"),
    ],
)
def test_split_of(problem, split) -> None:
    assert split_of(problem) == split


@pytest.mark.parametrize(
    "bad", ["cat", "cuts_cat_shape_", "shape_4", "my_scan", "cuts_cat_shape_0"]
)
def test_split_of_unknown_names_are_refused(bad) -> None:
    with pytest.raises(InputError):
        split_of(bad)
    with pytest.raises(InputError, match="numbered from 1"):
        shape_split(0)


def test_select_split_keeps_order_and_covers_everything() -> None:
    names = [f"cuts_cat_shape_{k}" for k in range(1, 16)] + ["tr_reg_001_to_tr_reg_000_m3_s0"]
    dev, test = select_split(names, "dev"), select_split(names, "test")
    assert [split_of(n) for n in dev] == ["dev"] * len(dev)
    assert [int(n.rsplit("_", 1)[1]) for n in dev] == [1, 2, 3, 5, 7, 9, 11, 13, 15]
    assert test[:-1] == [f"cuts_cat_shape_{k}" for k in (4, 6, 8, 10, 12, 14)]
    assert test[-1].startswith("tr_reg_")
    assert sorted(dev + test) == sorted(names)
    assert select_split(names, "all") == names
    with pytest.raises(InputError, match="--split"):
        select_split(names, "train")


# --------------------------------------------------------------------------------------------
# Generated FAUST_r and SHREC'16 folders
# --------------------------------------------------------------------------------------------

SCANS = (0, 1, 10, 11, 90, 91)


def _gz_off(path: Path, verts: np.ndarray, faces: np.ndarray) -> None:
    lines = ["OFF", f"{len(verts)} {len(faces)} 0"]
    lines += [f"{a:.9f} {b:.9f} {c:.9f}" for a, b, c in verts]
    lines += [f"3 {a} {b} {c}" for a, b, c in faces]
    path.write_bytes(gzip.compress(("\n".join(lines) + "\n").encode()))


def _ellipsoid(k: int) -> Shape:
    tm = trimesh.creation.icosphere(subdivisions=3)  # 642 vertices
    v = np.asarray(tm.vertices) * [1.0 + 0.03 * (k % 7), 0.7, 0.5 + 0.02 * (k // 10)]
    return Shape.from_arrays(v, np.asarray(tm.faces), name=f"scan{k}")


@pytest.fixture(scope="module")
def faust_root(tmp_path_factory) -> Path:
    """Scans of subjects 0, 1 and 9: each a permuted ellipsoid with a 70 % template sample."""
    root = tmp_path_factory.mktemp("faust")
    corres = root / "vtx_5k" / "corres"
    corres.mkdir(parents=True)
    rng = np.random.default_rng(0)
    template = rng.choice(642, 450, replace=False)  # template vertex of every .vts row
    for k in SCANS:
        s = _ellipsoid(k)
        perm = rng.permutation(s.n_vertices)  # scan vertex q is template vertex perm[q]
        inv = np.argsort(perm)
        _gz_off(root / "vtx_5k" / f"tr_reg_{k:03d}.off.gz", s.vertices[perm], inv[s.faces])
        write_vts(corres / f"tr_reg_{k:03d}.vts", inv[template])
    return root


def test_faust_multipart_pairs(faust_root: Path) -> None:
    ds = FaustR(faust_root)
    assert ds.multipart_pairs() == [(1, 0), (11, 10), (91, 90)]
    # 10 s + 1 -> 10 ((s + 1) mod 10): subject 1's partner (scan 20) is absent, 9 wraps to 0
    assert ds.multipart_pairs(cross_subject=True) == [(1, 10), (91, 0)]


def test_faust_cut() -> None:
    assert faust_cut(3) == (3, None)
    assert faust_cut(4, 2) == (4, 2)
    assert faust_cut(1) == (2, 1)  # one partial fragment, not the whole scan
    with pytest.raises(InputError):
        faust_cut(1, 0)


def test_faust_cross_subject_problems(faust_root: Path) -> None:
    ds = FaustR(faust_root)
    probs = list(faust_multipart(ds, m=3, cross_subject=True))
    assert [p.name for p in probs] == [
        "tr_reg_001_to_tr_reg_010_m3_s0",
        "tr_reg_091_to_tr_reg_000_m3_s0",
    ]
    for prob in probs:
        i, j = prob.metadata["source_index"], prob.metadata["full_index"]
        assert prob.metadata["cross_subject"] and ds.subject(i) != ds.subject(j)
        assert prob.n_parts == 3 and prob.metadata["close_rings"] == 2  # sparse ground truth
        # the generated scans are one template permuted: the sparse map must be that permutation
        src, full = ds.shape(i), ds.shape(j)
        for gt, pos in zip(prob.gts, prob.piece_of_source, strict=True):
            ok = gt.mapped
            assert 0.55 < ok.mean() < 0.85
            np.testing.assert_allclose(
                full.vertices[gt.vertex_map[ok]] / full.vertices[gt.vertex_map[ok]].std(0),
                src.vertices[pos[ok]] / src.vertices[pos[ok]].std(0),
                atol=1e-6,
            )
    single = next(faust_multipart(ds, m=1, cross_subject=True))
    assert single.name == "tr_reg_001_to_tr_reg_010_m2_drop1_s0"
    assert single.n_parts == 1 and single.metadata["drop_piece"] == 1
    part_area = single.parts[0].area / ds.shape(1).area
    assert 0.4 < part_area < 0.6  # half the scan: a partial fragment
    null_area = single.full.mass[single.null_region].sum() / single.full.area
    assert 0.3 < null_area < 0.7


@pytest.fixture(scope="module")
def shrec_root(tmp_path_factory) -> Path:
    """A SHREC'16-like folder: class ``ball``, cuts shapes 1, 4 and 5 (each the full ball)."""
    root = tmp_path_factory.mktemp("shrec")
    for sub in ("null", "cuts", "holes"):
        (root / sub).mkdir()
    ball = _ellipsoid(3)
    _gz_off(root / "null" / "ball.off.gz", ball.vertices, ball.faces)
    vf = np.full(ball.n_vertices, -1)
    vf[ball.faces.ravel()] = np.repeat(np.arange(ball.n_faces), 3)
    w = (ball.faces[vf] == np.arange(ball.n_vertices)[:, None]).astype(float)
    for k in (1, 4, 5):
        name = f"cuts_ball_shape_{k}"
        _gz_off(root / "cuts" / f"{name}.off.gz", 1.01 * ball.vertices, ball.faces)
        write_baryc_gt(root / "cuts" / f"{name}.baryc_gt", vf, w)
    return root


def test_bench_lists_problems_of_a_split(shrec_root: Path, faust_root: Path) -> None:
    def names(protocol, root, **kw):
        return [
            (p.name, p.split) for p in bench.list_problems(bench.BenchSpec(protocol, root, **kw))
        ]

    assert names("shrec16", shrec_root, split="test") == [("cuts_ball_shape_4", "test")]
    assert names("shrec16-multipart", shrec_root, split="dev", per_class=1) == [
        ("cuts_ball_shape_1_m3_s0", "dev")
    ]
    assert [s for _, s in names("shrec16", shrec_root)] == ["dev", "test", "dev"]
    assert names("faust-multipart", faust_root, split="test", cross_subject=True, parts=1) == [
        ("tr_reg_001_to_tr_reg_010_m2_drop1_s0", "test"),
        ("tr_reg_091_to_tr_reg_000_m2_drop1_s0", "test"),
    ]
    with pytest.raises(InputError, match="FAUST_r problem is in the test split"):
        names("faust-multipart", faust_root, split="dev")
    with pytest.raises(InputError, match="faust-multipart protocol only"):
        names("shrec16-multipart", shrec_root, cross_subject=True)
    with pytest.raises(InputError, match="--split"):
        names("shrec16", shrec_root, split="train")


def _fast_config(folder: Path) -> Path:
    path = folder / "fast.json"
    cfg = fast_test_config()
    cfg.refine.method = "none"
    path.write_text(cfg.to_json())
    return path


def test_bench_summary_records_the_split(shrec_root: Path, tmp_path: Path) -> None:
    cfg, out = _fast_config(tmp_path), tmp_path / "out"
    base = ["bench", "shrec16", "--root", str(shrec_root), "-o", str(out)]
    base += ["--config", str(cfg), "-q"]
    assert cli.main([*base, "--split", "test"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["split"] == "test" and s["selection"]["split"] == "test"
    assert [(r["name"], r["split"]) for r in s["problems"]] == [("cuts_ball_shape_4", "test")]
    assert "by_split" not in s
    # the same folder for all problems: shape 4 is resumed, 1 and 5 are run
    assert cli.main(base) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["split"] == "all"
    assert [r["split"] for r in s["problems"]] == ["dev", "test", "dev"]
    assert s["by_split"]["dev"]["n_problems"] == 2 and s["by_split"]["test"]["n_problems"] == 1
    dev_err = np.mean([r["mean_geodesic_error"] for r in s["problems"] if r["split"] == "dev"])
    assert s["by_split"]["dev"]["mean_geodesic_error"] == pytest.approx(dev_err)


def test_bench_faust_cross_subject_pairwise(faust_root: Path, tmp_path: Path, capsys) -> None:
    cfg, out = _fast_config(tmp_path), tmp_path / "out"
    args = ["bench", "faust-multipart", "--root", str(faust_root), "-o", str(out)]
    args += ["--cross-subject", "--parts", "1", "--limit", "1", "--config", str(cfg), "-q"]
    assert cli.main(args) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["selection"]["cross_subject"] is True and s["selection"]["parts"] == 1
    (row,) = s["problems"]
    assert row["name"] == "tr_reg_001_to_tr_reg_010_m2_drop1_s0" and row["split"] == "test"
    assert row["n_parts"] == 1 and row["full"] == "tr_reg_010"
    assert cli.main([*args[:6], "--split", "dev", "-q"]) == 2
    assert "test split" in capsys.readouterr().err
