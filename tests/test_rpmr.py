"""Tests of spfc_core.rpmr (regularized point-wise map recovery, EM in spectral embeddings)."""

from __future__ import annotations

import numpy as np
import pytest

from spfc_core import Cancelled, InputError, Shape
from spfc_core.knn import nearest_neighbors
from spfc_core.rpmr import RPMRConfig, rpmr_align


@pytest.fixture(scope="module")
def synthetic():
    """Spectral embedding of a bumpy grid; target = deformed, noisy, permuted copy + outliers."""
    n = 30
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    v = np.c_[x.ravel(), y.ravel(), 0.1 * np.sin(3 * x.ravel())]
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = (
        idx[:-1, :-1].ravel(),
        idx[1:, :-1].ravel(),
        idx[:-1, 1:].ravel(),
        idx[1:, 1:].ravel(),
    )
    shape = Shape.from_arrays(v, np.r_[np.c_[a, b, c], np.c_[b, d, c]])
    evals, evecs = shape.eigenpairs(20)
    rng = np.random.default_rng(1)
    dim = 16
    src = evecs[:, :dim]
    scale = np.sqrt((src**2).sum(1).mean())
    smooth = evecs[:, :6] @ (0.3 * rng.standard_normal((6, dim)))  # smooth deformation
    tgt = src + smooth + 0.05 * scale / np.sqrt(dim) * rng.standard_normal(src.shape)
    perm = rng.permutation(len(src))
    outliers = 1.5 * scale / np.sqrt(dim) * rng.standard_normal((200, dim))
    target = np.r_[tgt[perm], outliers]
    gt = np.argsort(perm)
    return dict(src=src, target=target, gt=gt, evecs=evecs[:, :10], evals=evals[:10])


def test_rpmr_recovers_deformed_map(synthetic):
    S = synthetic
    nn = nearest_neighbors(S["src"], S["target"])
    acc_nn = np.mean(nn == S["gt"])
    assign, aligned, info = rpmr_align(
        S["src"], S["target"], S["evecs"], S["evals"], RPMRConfig(w=0.2), return_info=True
    )
    acc = np.mean(assign == S["gt"])
    assert assign.dtype == np.int64 and assign.shape == (len(S["src"]),)
    assert aligned.shape == S["src"].shape
    assert acc_nn < 0.3
    assert acc > 0.85, (acc, acc_nn)
    assert np.mean(assign >= len(S["gt"])) < 0.01  # outliers are not matched
    assert info.n_iter >= 2
    # the aligned points are close to their true targets
    res = np.linalg.norm(aligned - S["target"][S["gt"]], axis=1).mean()
    before = np.linalg.norm(S["src"] - S["target"][S["gt"]], axis=1).mean()
    assert res < 0.3 * before


def test_rpmr_is_scale_invariant(synthetic):
    S = synthetic
    a1, al1 = rpmr_align(S["src"], S["target"], S["evecs"], S["evals"])
    a2, al2 = rpmr_align(100 * S["src"], 100 * S["target"], 7 * S["evecs"], 3 * S["evals"])
    assert np.mean(a1 == a2) > 0.99
    np.testing.assert_allclose(al2 / 100, al1, atol=1e-6 * np.abs(al1).max())


def test_rpmr_regulariser_smooths(synthetic):
    """Stronger rho gives a smaller, smoother displacement (high modes damped)."""
    S = synthetic
    _, _, weak = rpmr_align(
        S["src"], S["target"], S["evecs"], S["evals"], RPMRConfig(rho=0.1), return_info=True
    )
    _, _, strong = rpmr_align(
        S["src"], S["target"], S["evecs"], S["evals"], RPMRConfig(rho=1e4), return_info=True
    )
    hi_weak = np.linalg.norm(weak.theta[5:])
    hi_strong = np.linalg.norm(strong.theta[5:])
    assert hi_strong < 0.2 * hi_weak


def test_rpmr_subsampled_fit(synthetic):
    S = synthetic
    assign = rpmr_align(
        S["src"], S["target"], S["evecs"], S["evals"], RPMRConfig(w=0.2, n_samples=300)
    )[0]
    assert np.mean(assign == S["gt"]) > 0.8


def test_rpmr_input_errors_and_cancel(synthetic):
    S = synthetic
    with pytest.raises(InputError, match=r"\(900, 16\).*\(1100, 15\)"):
        rpmr_align(S["src"], S["target"][:, :15], S["evecs"], S["evals"])
    with pytest.raises(InputError, match="evals_source"):
        rpmr_align(S["src"], S["target"], S["evecs"], S["evals"][:5])
    with pytest.raises(InputError, match=r"RPMRConfig\.w: must be a number in \[0, 1\)"):
        RPMRConfig(w=1.0)
    assigned = RPMRConfig()
    assigned.w = 1.0  # checked again when used
    with pytest.raises(InputError, match=r"RPMRConfig\.w"):
        rpmr_align(S["src"], S["target"], S["evecs"], S["evals"], assigned)
    with pytest.raises(Cancelled):
        rpmr_align(S["src"], S["target"], S["evecs"], S["evals"], cancel=lambda: True)
