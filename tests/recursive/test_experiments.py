"""The repetition functions of the thesis's section 6 experiments (small sizes)."""

import numpy as np
import pytest

from bingham_bayes.distributions.normal import Normal
from bingham_bayes.recursive import experiments as ex


def test_kl_normal_matches_normal_kl_elementwise_and_marks_bad_covariances():
    rng = np.random.default_rng(0)
    m = 3
    means0, means1 = rng.normal(size=(2, 5, m))
    A = rng.normal(size=(2, 5, m, m))
    covs = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(m)
    got = ex.kl_normal(means0, covs[0], means1, covs[1])
    for i in range(5):
        ref = Normal(means0[i], covs[0, i]).kl(Normal(means1[i], covs[1, i]))
        assert got[i] == pytest.approx(ref, rel=1e-10)
    bad = covs[1].copy()
    bad[1] = -np.eye(m)
    bad[2, 0, 0] = np.nan
    got = ex.kl_normal(means0, covs[0], means1, bad)
    assert np.isnan(got[1]) and np.isnan(got[2]) and np.isfinite(got[[0, 3, 4]]).all()


def test_iilrtls_kl_run_converges():
    kl = ex.iilrtls_kl_run(1, n=200)
    assert kl.shape == (200,)
    assert np.nanmax(kl[-50:]) < 1e-3
    assert np.nanmean(kl[-50:]) < 1e-3 * np.nanmean(kl[:5])


def test_normal_prior_kl_run_orders_the_methods_as_the_thesis_says():
    r = ex.normal_prior_kl_run(2, n=150, checkpoints=6)
    assert r["k"][0] == 1 and r["k"][-1] == 150
    # ten LM steps per sample reach the optimal VB; the Laplace family stays away from it
    assert r["VB-RTLS (i_max=10)"][-1] < 1e-10
    assert r["Laplace at exact MAP"][-1] > 1e3 * r["VB-RTLS (i_max=10)"][-1]
    # L-RTLS has converged to the exact MAP-centred Laplace approximation
    assert r["L-RTLS"][-1] == pytest.approx(r["Laplace at exact MAP"][-1], rel=1e-2)


def test_brgtls_kl_run_converges():
    kl = ex.brgtls_kl_run(3, n=200)
    assert np.isfinite(kl).all()
    # the thesis: "after 25 samples so close ... that quantization of the KL is apparent"
    assert np.max(kl[25:]) < 1e-3 and kl[-1] < 1e-4


def test_forgetting_run_small():
    r = ex.forgetting_run(4, k1=800, k2=800, forgetting=(1.0, 0.99))
    assert r["estimate"].shape == (2, 1600, 3) == r["exact"].shape
    err = np.linalg.norm(r["estimate"] - r["truth"][None], axis=-1)
    assert err[1, -200:].mean() < 0.2 * err[0, -200:].mean()
    lag = np.linalg.norm(r["estimate"] - r["exact"], axis=-1)
    assert lag[:, -200:].mean() < 0.05
