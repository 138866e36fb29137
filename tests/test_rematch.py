"""Re-matching one part (spfc_core.rematch): the other parts kept bit-identical and their
regions occupied, a deliberately wrong part improved, pins honoured, the warm start reused
(no eigen-decomposition, no descriptors), a replaced mesh reset, bad input refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from spfc_core.errors import InputError
from spfc_core.pins import simulate_pins
from spfc_core.pipeline import MatchResult, PartResult, fast_test_config, match
from spfc_core.rematch import available_region, rematch_part

from .test_bench import capsule


@pytest.fixture(scope="module")
def problem():
    """A bent capsule (not mirror symmetric) and its bottom and top pieces (exact ground
    truth: the pieces' vertices are full vertices)."""
    full = capsule(bend=0.6)
    bottom, ib = full.submesh(full.vertices[:, 2] < -0.3, name="bottom")
    top, it = full.submesh(full.vertices[:, 2] > 0.3, name="top")
    return full, [bottom, top], [np.asarray(ib), np.asarray(it)]


def _error(full, p2p, gt) -> float:
    return float(np.linalg.norm(full.vertices[p2p] - full.vertices[gt], axis=1).mean())


def _indicator(full, ids) -> np.ndarray:
    return np.isin(np.arange(full.n_vertices), ids).astype(np.float32)


def _wrong_result(full, parts, gts) -> MatchResult:
    """The top part right (its ground truth), the bottom part deliberately wrong: its region
    on the top's and every vertex mapped to one top vertex."""
    k = fast_test_config().solver.k
    top = PartResult("top", gts[1].copy(), gts[1].copy(), _indicator(full, gts[1]),
                     np.eye(k), np.eye(k, 5), 5)  # fmt: skip
    wrong = np.full(parts[0].n_vertices, gts[1][0], dtype=np.int64)
    bottom = PartResult("bottom", wrong, wrong.copy(), _indicator(full, gts[1]), np.eye(k),
                        np.eye(k, 5), 5)  # fmt: skip
    eta_null = (1.0 - top.eta).astype(np.float32)
    etas = np.vstack([eta_null, bottom.eta, top.eta])
    return MatchResult([bottom, top], eta_null, np.argmax(etas, axis=0))


def test_rematch_improves_the_wrong_part_and_keeps_the_other(problem):
    full, parts, gts = problem
    before = _wrong_result(full, parts, gts)
    top_before = dataclasses.replace(before.parts[1])
    snaps = []
    after = rematch_part(full, parts, before, 0, fast_test_config(), callback=snaps.append)
    assert after.parts[1] is before.parts[1]  # the fixed part: the same object, unchanged
    for field in ("p2p", "p2p_solver", "eta", "C", "Q"):
        assert np.array_equal(getattr(after.parts[1], field), getattr(top_before, field))
    e_before, e_after = (_error(full, r.parts[0].p2p, gts[0]) for r in (before, after))
    assert e_after < 0.6 * e_before  # measured 2.31 -> 0.40 (WKS)
    # the top stays occupied: the re-matched region lies off it, η_0 changes only off it
    taken = ~available_region(before, 0)
    assert taken.any() and not np.any(after.parts[0].eta[taken] > 0.5)
    assert not taken[after.parts[0].p2p].any()  # nor does its map (the refinement's target)
    assert np.array_equal(after.eta_null[taken], before.eta_null[taken])
    assert after.parts[0].p2p.shape == (parts[0].n_vertices,)
    assert 0.0 <= after.parts[0].confidence <= 1.0
    # snapshots of the whole problem: every η (m + 1, n) keeps the top's row
    assert snaps[-1].stage == "done"
    etas = [s.eta for s in snaps if s.eta is not None]
    assert etas and all(e.shape == (3, full.n_vertices) for e in etas)
    assert all(np.array_equal(e[2], before.parts[1].eta) for e in etas)
    maps = [s.p2p for s in snaps if s.p2p is not None]
    assert all(np.array_equal(m[1], before.parts[1].p2p) for m in maps)
    assert all("re-match bottom" in s.message for s in snaps)


def test_rematch_honours_the_parts_pins(problem):
    full, parts, gts = problem
    pins = simulate_pins(full, parts, gts, 3)
    mine = [p for p in pins if p.part == 0]
    after = rematch_part(full, parts, _wrong_result(full, parts, gts), 0, fast_test_config(),
                         pins=pins)  # fmt: skip
    for p in mine:
        assert after.parts[0].p2p[p.part_vertex] == p.full_vertex
    assert after.pins == mine  # the top's pins were not part of its (earlier) result
    assert _error(full, after.parts[0].p2p, gts[0]) < 0.5  # pinned: measured 0.2


def test_rematch_reuses_the_warm_start(problem, monkeypatch):
    import spfc_core.solver as solver
    import spfc_core.spectral as spectral

    full, parts, gts = problem
    cfg = fast_test_config()
    result = match(full, parts, cfg, keep_warm_start=True)
    assert result.warm_start is not None
    sizes = []
    eig = spectral.laplacian_eigenpairs

    def recorded(stiffness, *args, **kwargs):
        sizes.append(stiffness.shape[0])
        return eig(stiffness, *args, **kwargs)

    monkeypatch.setattr(spectral, "laplacian_eigenpairs", recorded)
    fail = lambda *a, **k: pytest.fail("descriptors computed again")  # noqa: E731
    monkeypatch.setattr(solver, "compute_descriptors", fail)
    snaps = []
    after = rematch_part(full, parts, result, 1, cfg, callback=snaps.append)
    assert after.parts[0] is result.parts[0]
    # every snapshot has the whole problem's maps in order; the last one is the result
    maps = [s.p2p for s in snaps if s.p2p is not None]
    sizes = [p.n_vertices for p in parts]
    assert maps and all([len(m) for m in ms] == sizes for ms in maps)
    assert all(np.array_equal(ms[0], result.parts[0].p2p) for ms in maps)
    assert snaps[-1].stage == "done"
    assert all(np.array_equal(a, b) for a, b in zip(snaps[-1].p2p, after.p2p, strict=True))
    assert np.array_equal(snaps[-1].eta, after.etas)
    # the full shape is not decomposed again (the confidence's small region spectrum is)
    assert full.n_vertices not in sizes
    assert after.warm_start is not None and after.warm_start.full is result.warm_start.full
    assert after.timings["total"] > 0


def test_rematch_resets_a_replaced_mesh(problem):
    full, parts, gts = problem
    cfg = fast_test_config()
    result = match(full, parts, cfg, keep_warm_start=True)
    smaller, ids = full.submesh(full.vertices[:, 2] < -0.5, name="bottom")
    after = rematch_part(full, [smaller, parts[1]], result, 0, cfg)
    assert after.parts[0].p2p.shape == (smaller.n_vertices,)
    assert after.parts[1] is result.parts[1]
    assert after.warm_start.parts[0].n_vertices == smaller.n_vertices
    assert _error(full, after.parts[0].p2p, np.asarray(ids)) < 1.5


def test_rematch_refuses_bad_input(problem):
    full, parts, gts = problem
    result = _wrong_result(full, parts, gts)
    with pytest.raises(InputError, match="no part 2"):
        rematch_part(full, parts, result, 2, fast_test_config())
    with pytest.raises(InputError, match="re-match a part of the problem"):
        rematch_part(full, parts[:1], result, 0, fast_test_config())
    other, _ = full.submesh(full.vertices[:, 2] > 1.2, name="top")
    with pytest.raises(InputError, match="only the re-matched part may change"):
        rematch_part(full, [parts[0], other], result, 0, fast_test_config())
    cfg = fast_test_config()
    cfg.working_vertices = 100
    with pytest.raises(InputError, match="input resolution"):
        rematch_part(full, parts, result, 0, cfg)


def test_a_rematch_with_nothing_changed_is_nearly_a_fixed_point(problem, monkeypatch):
    import spfc_core.refine as refine_mod
    import spfc_core.solver as solver

    full, parts, gts = problem
    cfg = fast_test_config()
    result = match(full, parts, cfg, keep_warm_start=True)
    # steady: no re-localisation, no whole refinement (the previous map is polished)
    fail = lambda *a, **k: pytest.fail("a steady re-match re-localised or refined")  # noqa: E731
    monkeypatch.setattr(solver, "relocalised_Z", fail)
    monkeypatch.setattr(refine_mod, "refine", fail)
    first = rematch_part(full, parts, result, 0, cfg)
    second = rematch_part(full, parts, first, 0, cfg)
    mass = full.mass
    for before, after in ((result, first), (first, second)):
        a, b = before.parts[0].eta > 0.5, after.parts[0].eta > 0.5
        assert mass[a & b].sum() / mass[a | b].sum() > 0.97  # measured 1.000 both times
        e0, e1 = (_error(full, r.parts[0].p2p, gts[0]) for r in (before, after))
        assert abs(e1 - e0) <= 0.1 * e0 + 1e-9
        assert after.parts[1] is before.parts[1]
    assert second.warm_start is not None


def test_rematch_honours_region_hints(problem):
    from spfc_core.hints import Hint

    full, parts, gts = problem
    cfg = fast_test_config()
    result = match(full, parts, cfg, keep_warm_start=True)
    # "bottom is here" on some of its true vertices (small ones: the hint must fit in the
    # part's area), "no part here" on a few others
    small = gts[0][full.mass[gts[0]] < np.median(full.mass[gts[0]])]
    here = [Hint(0, int(v)) for v in small[::8]]
    none = [Hint(None, int(v)) for v in small[4::40]]
    after = rematch_part(full, parts, result, 0, cfg, hints=here + none)
    assert set(after.hints) == set(here + none)  # the top's result used no hint
    assert after.parts[1] is result.parts[1]
    eta = after.parts[0].eta
    assert np.all(eta[[h.full_vertex for h in here]] > 0.5)
    assert np.all(eta[[h.full_vertex for h in none]] < 0.5)
    assert np.all(after.parts[0].p2p != -1)
    # the top's hint keeps the bottom off those vertices
    top_small = gts[1][full.mass[gts[1]] < np.median(full.mass[gts[1]])]
    top_hint = [Hint(1, int(v)) for v in top_small[::30]]
    later = rematch_part(full, parts, result, 0, cfg, hints=top_hint)
    assert not np.any(later.parts[0].eta[[h.full_vertex for h in top_hint]] > 0.5)
    assert later.hints == []  # the top's hint bears on the top only (its result is kept)
