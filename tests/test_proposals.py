"""Tests of the region proposals and their spectral multi-start choice (spfc_core.proposals)."""

from __future__ import annotations

import numpy as np
import pytest

from spfc_core.hamiltonian import region_spectral_mismatch
from spfc_core.proposals import (
    density_from_neighbours,
    descriptor_neighbours,
    propose_regions,
    select_regions,
    vote_density,
)

from .meshgen import icosphere

KNNS = (1, 3)
TIMES = (0.01, 0.1)


@pytest.fixture(scope="module")
def problem():
    """An icosphere and two disjoint caps cut from it, with noisy copies of random full-shape
    descriptors (the votes land near the caps' true places)."""
    full = icosphere(3)
    z = full.vertices[:, 2]
    caps = [z > 0.55, z < -0.45]
    parts, descs = [], []
    rng = np.random.default_rng(0)
    g = rng.standard_normal((full.n_vertices, 16))
    for cap in caps:
        sub, kept = full.submesh(cap)
        parts.append(sub)
        descs.append(g[kept] + 0.3 * rng.standard_normal((len(kept), 16)))
    ev, evec = full.eigenpairs(30)
    spectra = [p.dirichlet_eigenpairs(6)[0] for p in parts]
    return full, parts, g, descs, ev, evec, spectra


def test_shared_neighbour_search_matches_vote_density(problem) -> None:
    full, parts, g, descs, ev, evec, _ = problem
    nn, d2 = descriptor_neighbours(g, descs[0], 5)
    assert nn.shape == d2.shape == (parts[0].n_vertices, 5)
    for knn in (1, 3, 5):
        expected = vote_density(full, parts[0], g, descs[0], ev, evec, knn=knn, heat_t=0.03)
        got = density_from_neighbours(full, parts[0], nn, d2, ev, evec, knn, 0.03)
        np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-12)


def test_selection_keeps_the_best_matching_spectrum(problem) -> None:
    full, parts, g, descs, ev, evec, spectra = problem
    masks, scores, choice = select_regions(
        full, parts, g, descs, ev, evec, spectra, KNNS, TIMES, default=(3, 0.01)
    )
    assert masks.shape == scores.shape == (2, full.n_vertices)
    assert not np.any(masks[0] & masks[1])  # joint assignment: disjoint regions
    assert choice != [(3, 0.01)] * 2  # on this problem the choice leaves the default
    mismatch = {}
    for knn in KNNS:
        for t in TIMES:
            cand, cand_scores = propose_regions(full, parts, g, descs, ev, evec, knn=knn, heat_t=t)
            mismatch[(knn, t)] = [
                region_spectral_mismatch(full, cand[i], spectra[i]) for i in range(2)
            ]
            for i in range(2):
                if choice[i] == (knn, t):
                    np.testing.assert_allclose(scores[i], cand_scores[i])
    for i in range(2):
        assert choice[i] in mismatch
        assert mismatch[choice[i]][i] == min(v[i] for v in mismatch.values())
        assert mismatch[choice[i]][i] <= mismatch[(3, 0.01)][i]


def test_parts_without_spectrum_keep_the_default(problem) -> None:
    full, parts, g, descs, ev, evec, spectra = problem
    _, scores, choice = select_regions(
        full, parts, g, descs, ev, evec, [None, spectra[1]], KNNS, TIMES, default=(3, 0.01)
    )
    assert choice[0] == (3, 0.01)
    expected = vote_density(full, parts[0], g, descs[0], ev, evec, knn=3, heat_t=0.01)
    np.testing.assert_allclose(scores[0], expected)
