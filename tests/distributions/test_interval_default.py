"""The default interval of the B-(G)TLS posteriors: EIV, its fallback and its coverage.

Deterministic: the default is ``eiv_normal(post).interval`` exactly (computed
independently of the interval table), ``"exact"`` where the regressors are noise-free
(and there ``"eiv"`` equals it: no EIV term); where the EIV covariance does not exist
(a Normal prior far from the likelihood's maximum, or data with a degenerate largest
eigenvalue) the default warns with ``EIVFallbackWarning`` and equals the named fallback,
a named ``"eiv"`` raises ``EIVUnavailableError`` (a ValueError) listing the other
methods, and without a Normal prior (no fallback) the error says what to do.

Statistical (slow): at reliability 1/2 (two correlated regressors, error-free
intercept, N = 200, flat prior) the default 95 % interval covers every coefficient
within 5 binomial SE of 0.95 over 1000 data sets (false-failure rate about 6e-7 per
coefficient for a calibrated interval), while the Laplace interval of the noisy slope
x2 falls short by more than 5 SE (the check has power).
"""

import warnings

import numpy as np
import pytest

import bingham_bayes.distributions._eiv as eiv_mod
from bingham_bayes import (
    BGTLSPosterior,
    BTLSPosterior,
    EIVFallbackWarning,
    EIVUnavailableError,
    Normal,
    NormalPriorTLSPosterior,
    eiv_normal,
)
from bingham_bayes.simulate import simulate_eiv


def _data(m=2, N=80, s2=0.4, seed=0):
    return simulate_eiv(np.linspace(0.8, 1.6, m), N, Sigma=s2, rng=seed)


def _posteriors():
    D = _data()
    S = 0.4 * np.eye(3)
    S[0, 1] = S[1, 0] = 0.1
    weak = Normal(np.zeros(2), 100.0 * np.eye(2))
    return {
        "bgtls-flat": BGTLSPosterior.from_data(D, S),
        "bgtls-normal": BGTLSPosterior.from_data(D, S, prior=weak),
        "bgtls-rows": BGTLSPosterior.from_data(D, row_var=np.full(D.shape, 0.4)),
        "bgtls-intercept": BGTLSPosterior.from_data(D[:, [0, 2]], 0.4 * np.eye(2), intercept=True),
        "btls": BTLSPosterior.from_data(D, 0.4),
        "normal-prior": NormalPriorTLSPosterior.from_data(D, 0.4, prior=weak),
    }


@pytest.mark.parametrize("name", list(_posteriors()))
def test_default_is_the_eiv_normal_interval(name):
    post = _posteriors()[name]
    assert post._default_interval_method() == "eiv"
    assert post.interval_methods[0] == "eiv"
    with warnings.catch_warnings():
        warnings.simplefilter("error", EIVFallbackWarning)
        lo, hi = post.interval(0.9)
    q = eiv_normal(post)
    rlo, rhi = q.interval(0.9)
    np.testing.assert_array_equal(lo, rlo)
    np.testing.assert_array_equal(hi, rhi)
    np.testing.assert_array_equal(post.interval(0.9, method="eiv")[0], lo)
    # the normal quantiles by hand: mean -+ z sd, z = Phi^-1(0.95)
    np.testing.assert_allclose(hi - q.mean, 1.6448536269514722 * q.std, rtol=1e-12)
    # a normal's HDI is its central interval
    np.testing.assert_array_equal(post.interval(0.9, kind="hdi")[1], hi)
    # wider than the Laplace curvature on the noisy coefficients
    llo, lhi = post.interval(0.9, method="laplace")
    assert np.all(hi - lo > (lhi - llo) * (1 - 1e-12))


def test_noise_free_regressors_default_exact_and_eiv_equals_it():
    rng = np.random.default_rng(5)
    X = rng.normal(size=(40, 2))
    D = np.column_stack([X, X @ [1.0, -2.0] + 0.5 * rng.normal(size=40)])
    p = BGTLSPosterior.from_data(D, np.diag([0.0, 0.0, 0.25]))
    assert p._default_interval_method() == "exact"
    lo, hi = p.interval(0.9)
    elo, ehi = p.interval(0.9, method="eiv")
    np.testing.assert_allclose(elo, lo, rtol=1e-10)
    np.testing.assert_allclose(ehi, hi, rtol=1e-10)


def _far_prior_posteriors():
    """The prior pulls the MAP to theta ~ 10, where the likelihood is convex."""
    D = _data(m=1, N=50, s2=0.3)
    prior = Normal([10.0], [[0.01]])
    return (
        BGTLSPosterior.from_data(D, 0.3 * np.eye(2), prior=prior),
        NormalPriorTLSPosterior.from_data(D, 0.3, prior=prior),
    )


@pytest.mark.parametrize("k", [0, 1], ids=["bgtls", "normal-prior"])
def test_fallback_warns_and_returns_the_exact_quantiles(k):
    post = _far_prior_posteriors()[k]
    with pytest.warns(EIVFallbackWarning, match="falling back to method='quadrature'"):
        lo, hi = post.interval(0.9)
    qlo, qhi = post.interval(0.9, method="quadrature")
    np.testing.assert_array_equal(lo, qlo)
    np.testing.assert_array_equal(hi, qhi)
    with pytest.raises(EIVUnavailableError, match="not positive definite.*other methods") as e:
        post.interval(0.9, method="eiv")
    assert isinstance(e.value, ValueError) and "'quadrature'" in str(e.value)
    with pytest.raises(EIVUnavailableError):
        eiv_normal(post)


def test_fallback_above_m2_is_mcmc_with_the_callers_rng():
    D = _data(m=3, N=30, s2=0.3)
    far = Normal(np.full(3, 10.0), 0.01 * np.eye(3))
    post = NormalPriorTLSPosterior.from_data(D, 0.3, prior=far)
    with pytest.warns(EIVFallbackWarning, match="method='mcmc'"):
        lo, hi = post.interval(0.9, size=1000, rng=3)
    mlo, mhi = post.interval(0.9, method="mcmc", size=1000, rng=3)
    np.testing.assert_array_equal(lo, mlo)
    np.testing.assert_array_equal(hi, mhi)


def test_btls_degenerate_curvature_falls_back_to_quadrature():
    post = BTLSPosterior.from_data(np.eye(2), 1.0)  # Omega = -I/2: every direction alike
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the repeated eigenvalue
        with pytest.warns(EIVFallbackWarning, match="'quadrature'"):
            lo, hi = post.interval(0.5)
        np.testing.assert_allclose(np.c_[lo, hi], [[-1.0, 1.0]], rtol=1e-9)  # uniform angle
        with pytest.raises(EIVUnavailableError):
            post.interval(0.5, method="eiv")


def test_improper_without_a_fallback_raises_a_clear_error(monkeypatch):
    # A flat-prior MAP maximises the kernel, so its curvature is positive semi-definite
    # and singular only for degenerate data; the branch is forced here.
    post = BGTLSPosterior.from_data(_data(), 0.4 * np.eye(3))

    def singular(terms):
        raise EIVUnavailableError("the likelihood curvature H ... is not positive definite")

    monkeypatch.setattr(eiv_mod, "_fused", singular)
    with warnings.catch_warnings():
        warnings.simplefilter("error", EIVFallbackWarning)
        with pytest.raises(EIVUnavailableError, match="Normal prior.*direction"):
            post.interval(0.95)
    with pytest.raises(EIVUnavailableError, match=r"other methods.*\('laplace',\)"):
        post.interval(0.95, method="eiv")


# ---------------------------------------------------------------------- statistical
@pytest.mark.slow
def test_default_bgtls_interval_covers_at_reliability_one_half():
    rng = np.random.default_rng(2024)
    theta = np.array([1.5, -0.7, 0.5])
    reps, n, sd = 1000, 200, 1.0
    x = rng.standard_normal((reps, n, 2)) @ np.linalg.cholesky([[1.0, 0.5], [0.5, 1.0]]).T
    D = np.concatenate([x, np.ones((reps, n, 1)), (x @ theta[:2] + theta[2])[..., None]], -1)
    E = sd * rng.standard_normal(D.shape)
    E[..., 2] = 0.0
    D = D + E
    Sigma = np.diag([sd**2, sd**2, 0.0, sd**2])
    hit = np.zeros(3)
    hit_lap = np.zeros(3)
    for Dr in D:
        post = BGTLSPosterior.from_data(Dr, Sigma)
        lo, hi = post.interval(0.95)
        hit += (lo <= theta) & (theta <= hi)
        lo, hi = post.interval(0.95, method="laplace")
        hit_lap += (lo <= theta) & (theta <= hi)
    se = np.sqrt(0.95 * 0.05 / reps)
    assert np.all(np.abs(hit / reps - 0.95) < 5 * se), hit / reps
    assert hit_lap[1] / reps < 0.95 - 5 * se, hit_lap / reps
