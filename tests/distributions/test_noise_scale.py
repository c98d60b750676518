"""Tests of the unknown noise scale (bingham_bayes/distributions/noise_scale.py).

Independent checks: the marginal kernel against quadrature over c of the joint
c^(-N/2) exp(-Q/(2c)) p(c); the scale posterior against the exact marginal of c
(quadrature over theta) for noise-free regressors; the MAP against a generic optimiser;
the Laplace precision against finite differences (step from the error model); the
InverseGamma against scipy.stats and Monte Carlo (5 SE); coverage over simulated data
sets within 5 binomial SE.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, optimize, stats

from bingham_bayes import (
    BGTLSPosterior,
    BTLSPosterior,
    InverseGamma,
    Normal,
    NormalPriorTLSPosterior,
    UnknownScalePosterior,
    simulate_eiv,
)


def _line(n, rel, rng):
    s2 = (1.0 - rel) / rel
    S = np.diag([s2, s2])
    return simulate_eiv([1.0, 0.5], n, Sigma=S, intercept=True, rng=rng), S


def _posts(rng):
    D, S = _line(25, 0.7, rng)
    rv = np.diag(S) * rng.uniform(0.5, 1.5, (25, 2))
    Db = simulate_eiv([1.2], 25, Sigma=0.4 * np.eye(2), rng=rng)
    return {
        "common": (BGTLSPosterior.from_data, (D, S), {"intercept": True}),
        "rows": (BGTLSPosterior.from_data, (D,), {"row_var": rv, "intercept": True}),
        "normal": (
            BGTLSPosterior.from_data,
            (D, S),
            {"intercept": True, "prior": Normal([0.5, 0.0], 0.3 * np.eye(2))},
        ),
        "btls": (BTLSPosterior.from_data, (Db, 0.4), {}),
        "nptls": (
            NormalPriorTLSPosterior.from_data,
            (Db, 0.4),
            {"prior": Normal([0.0], [[0.5]])},
        ),
    }


def _joint_log_marginal(base, theta, a0, b0):
    """log int_0^inf c^(-N/2) exp(-Q/(2c)) p(c) dc + (base kernel without its data term)."""
    N = base.n_samples
    q = float(UnknownScalePosterior(base).residual_statistic(theta))
    rest = float(base.log_kernel(theta)) + 0.5 * q

    def f(logc):
        c = math.exp(logc)
        lp = (-a0 - 1.0) * logc - b0 / c if a0 > 0 else -logc  # IG or 1/c (unnormalised)
        return math.exp(-0.5 * N * logc - 0.5 * q / c + lp + logc + 0.5 * N * math.log(q / N))

    val, _ = integrate.quad(f, -30, 30, limit=400, epsabs=0, epsrel=1e-12)
    return rest + math.log(val) - 0.5 * N * math.log(q / N)


@pytest.mark.parametrize("case", ["common", "rows", "normal", "btls", "nptls"])
@pytest.mark.parametrize("scale_prior", ["jeffreys", InverseGamma(3.0, 2.0)])
def test_marginal_kernel_matches_quadrature_over_c(case, scale_prior):
    rng = np.random.default_rng(0)
    build, args, kw = _posts(rng)[case]
    base = build(*args, **kw)
    post = build(*args, **kw, noise_scale="unknown", scale_prior=scale_prior)
    a0, b0 = (0.0, 0.0) if scale_prior == "jeffreys" else (3.0, 2.0)
    m = base.dim
    thetas = post.map() + 0.2 * rng.standard_normal((4, m))
    ours = np.array([float(post.log_kernel(t)) for t in thetas])
    ref = np.array([_joint_log_marginal(base, t, a0, b0) for t in thetas])
    np.testing.assert_allclose(ours - ours[0], ref - ref[0], atol=1e-9)
    np.testing.assert_allclose(post.log_kernel(thetas), ours, rtol=1e-12)  # batched


@pytest.mark.filterwarnings("ignore::bingham_bayes.NoiseModelWarning")
def test_flat_prior_map_unchanged_and_normal_prior_map_moves():
    rng = np.random.default_rng(1)
    D, S = _line(40, 0.6, rng)
    base = BGTLSPosterior.from_data(D, S / 4, intercept=True)
    us = BGTLSPosterior.from_data(D, S / 4, intercept=True, noise_scale="unknown")
    np.testing.assert_allclose(us.map(), base.map(), rtol=1e-9)
    pri = Normal([0.0, 0.0], 0.05 * np.eye(2))
    bp = BGTLSPosterior.from_data(D, S / 4, intercept=True, prior=pri)
    up = BGTLSPosterior.from_data(D, S / 4, intercept=True, prior=pri, noise_scale="unknown")
    ref = optimize.minimize(lambda t: -float(up.log_kernel(t)), bp.map(), method="Nelder-Mead",
                            options={"xatol": 1e-10, "fatol": 1e-13})
    np.testing.assert_allclose(up.map(), ref.x, atol=1e-6)
    assert np.max(np.abs(up.map() - bp.map())) > 1e-3  # it moves


@pytest.mark.parametrize("case", ["common", "rows", "normal", "btls", "nptls"])
def test_laplace_precision_matches_finite_differences(case):
    rng = np.random.default_rng(2)
    build, args, kw = _posts(rng)[case]
    post = build(*args, **kw, noise_scale="unknown")
    lap = post.laplace()
    th = lap.mean
    m = post.dim
    h = np.finfo(float).eps ** 0.25 * np.maximum(1.0, np.abs(th))  # second differences
    H = np.empty((m, m))
    f = post.log_kernel
    for i in range(m):
        for j in range(m):
            ei, ej = np.eye(m)[i] * h[i], np.eye(m)[j] * h[j]
            H[i, j] = (f(th + ei + ej) - f(th + ei - ej) - f(th - ei + ej) + f(th - ei - ej)) / (
                4 * h[i] * h[j]
            )
    scale = np.max(np.abs(lap.precision))
    np.testing.assert_allclose(-H, lap.precision, atol=1e-5 * scale)


def test_scale_posterior_exact_for_noise_free_regressors():
    """Sigma_11 = 0, flat prior: p(c | D) is IG((N - m)/2, Q/2) exactly (Jeffreys)."""
    rng = np.random.default_rng(3)
    S = np.diag([0.0, 0.5])
    D = simulate_eiv([1.3], 15, Sigma=S, rng=rng)
    post = BGTLSPosterior.from_data(D, S, noise_scale="unknown")
    cpost = post.scale_posterior()
    N, th0, qmin = 15, float(post.map()[0]), post._qmin
    sd0 = float(post.laplace().std[0]) / math.sqrt(cpost.scale / cpost.shape)

    def log_marginal(c):  # log of int c^(-N/2 - 1) exp(-Q(theta)/(2c)) dtheta
        def g(t):
            q = float(post.residual_statistic(t))
            return math.exp(-0.5 * (q - qmin) / c)

        w = 12 * sd0 * math.sqrt(c)
        val, _ = integrate.quad(g, th0 - w, th0 + w, epsabs=0, epsrel=1e-12, limit=200)
        return math.log(val) - (N / 2 + 1) * math.log(c) - 0.5 * qmin / c

    cs = cpost.ppf([0.05, 0.5, 0.95])
    ref = np.array([log_marginal(c) for c in cs])
    ours = cpost.logpdf(cs)
    np.testing.assert_allclose(ours - ours[1], ref - ref[1], atol=1e-9)


def test_inverse_gamma_against_scipy_and_monte_carlo():
    d = InverseGamma(5.5, 3.0)
    ref = stats.invgamma(5.5, scale=3.0)
    c = np.array([0.1, 0.5, 1.0, 3.0])
    np.testing.assert_allclose(d.logpdf(c), ref.logpdf(c), rtol=1e-12)
    assert d.logpdf(-1.0) == -np.inf and d.logpdf(0.0) == -np.inf
    assert d.mean == pytest.approx(ref.mean()) and d.var == pytest.approx(ref.var())
    assert d.mode == pytest.approx(3.0 / 6.5) and d.median == pytest.approx(ref.median())
    x = d.sample((200_000,), rng=0)
    se = math.sqrt(d.var / x.size)
    assert abs(x.mean() - d.mean) < 5 * se
    lo, hi = d.interval(0.9)
    assert ref.cdf(hi) - ref.cdf(lo) == pytest.approx(0.9, abs=1e-10)
    lo, hi = d.interval(0.9, kind="hdi")
    assert ref.cdf(hi) - ref.cdf(lo) == pytest.approx(0.9, abs=1e-8)
    assert d.logpdf(lo) == pytest.approx(d.logpdf(hi), abs=1e-4)  # equal density at the ends
    assert "InverseGamma(shape=5.5, scale=3)" == repr(d)


def test_scale_invariance_and_c_estimate():
    rng = np.random.default_rng(4)
    D, S = _line(50, 0.6, rng)
    a = BGTLSPosterior.from_data(D, S, intercept=True, noise_scale="unknown")
    b = BGTLSPosterior.from_data(D, 4 * S, intercept=True, noise_scale="unknown")
    np.testing.assert_allclose(a.interval(), b.interval(), rtol=1e-9)
    ca, cb = a.scale_posterior(), b.scale_posterior()
    np.testing.assert_allclose(np.array(ca.interval()) / 4, cb.interval(), rtol=1e-9)
    fc = BGTLSPosterior.from_data(D, S, intercept=True).fit_check()
    assert ca.scale / ca.shape == pytest.approx(fc.res_var, rel=1e-9)
    # the conditional posterior at c = res_var has the base interval at c * Sigma
    cond = a.conditional()
    np.testing.assert_allclose(cond.Sigma, fc.res_var * a.base.Sigma, rtol=1e-12)
    np.testing.assert_allclose(cond.map(), a.map(), rtol=1e-9)
    cond_b = BGTLSPosterior.from_data(D[:, :1].repeat(2, 1) * [1, 1.5] + [0, 0.1],
                                      np.eye(2), noise_scale="unknown").conditional(scale=2.0)
    assert cond_b.direction.dim == 2  # given c, the direction is Bingham


def test_coverage_small_scale():
    """Coverage of theta's default interval and c's interval, 300 data sets, 5 SE."""
    rng = np.random.default_rng(5)
    reps = 300
    theta = np.array([1.0, 0.5])
    hit = np.zeros(3)
    for _ in range(reps):
        D, S = _line(60, 0.7, rng)
        post = BGTLSPosterior.from_data(D, 4 * S, intercept=True, noise_scale="unknown")
        lo, hi = post.interval(0.95)
        hit[:2] += (lo <= theta) & (theta <= hi)
        clo, chi = post.scale_posterior().interval(0.95)
        hit[2] += clo <= 0.25 <= chi
    se = math.sqrt(0.95 * 0.05 / reps)
    assert np.all(np.abs(hit / reps - 0.95) < 5 * se), hit / reps


def test_sample_and_exact_intervals_with_normal_prior():
    rng = np.random.default_rng(6)
    D = simulate_eiv([1.2], 30, Sigma=0.4 * np.eye(2), rng=rng)
    post = NormalPriorTLSPosterior.from_data(
        D, 0.1, prior=Normal([0.0], [[1.0]]), noise_scale="unknown"
    )
    x = post.sample((4000,), rng=1)[:, 0]
    q = post._exact1d
    assert stats.kstest(x, lambda v: np.array([q.cdf(float(t)) for t in np.atleast_1d(v)]))\
        .pvalue > 1e-3
    lo, hi = post.interval(0.9, method="quadrature")
    assert q.cdf(float(hi[0])) - q.cdf(float(lo[0])) == pytest.approx(0.9, abs=1e-8)
    flat = BGTLSPosterior.from_data(D, 0.1 * np.eye(2), noise_scale="unknown")
    with pytest.raises(NotImplementedError, match="conditional"):
        flat.sample(3)
    with pytest.raises(ValueError, match="does not apply"):
        flat.interval(method="quadrature")


def test_bad_input():
    rng = np.random.default_rng(7)
    D, S = _line(20, 0.7, rng)
    with pytest.raises(ValueError, match="`noise_scale`"):
        BGTLSPosterior.from_data(D, S, noise_scale="free")
    with pytest.raises(ValueError, match="`scale_prior`"):
        BGTLSPosterior.from_data(D, S, noise_scale="unknown", scale_prior="flat")
    with pytest.raises(TypeError, match="`scale_prior`"):
        BGTLSPosterior.from_data(D, S, noise_scale="unknown", scale_prior=(1.0, 1.0))
    with pytest.raises(ValueError, match="`scale_prior`"):
        BGTLSPosterior.from_data(D, S, scale_prior=InverseGamma(1.0, 1.0))  # known scale
    for a, b, name in [(0.0, 1.0, "shape"), (1.0, -1.0, "scale"), (np.nan, 1.0, "shape"),
                       (1.0, np.inf, "scale")]:
        with pytest.raises(ValueError, match=f"`{name}`"):
            InverseGamma(a, b)
    with pytest.raises(TypeError, match="`shape`"):
        InverseGamma("2", 1.0)
    # too few rows for a proper posterior of c under the improper Jeffreys prior
    with pytest.raises(ValueError, match="scale_prior"):
        BGTLSPosterior.from_data(D[:2], S, intercept=True, noise_scale="unknown")
    ok = BGTLSPosterior.from_data(
        D[:2], S, intercept=True, noise_scale="unknown", scale_prior=InverseGamma(2.0, 1.0),
        prior=Normal([1.0, 0.5], np.eye(2)),
    )
    assert ok.scale_posterior().shape == pytest.approx(2.0)
    with pytest.raises(ValueError, match="forgetting"):
        BGTLSPosterior.from_data(D, S, forgetting=0.9, noise_scale="unknown")
    with pytest.raises(ValueError, match="`noise_scale`"):
        BTLSPosterior.from_data(D, 0.3, noise_scale=True)
    with pytest.raises(ValueError, match="scale_prior"):
        NormalPriorTLSPosterior.from_data(
            D[:1], 0.3, prior=Normal([0.0], [[1.0]]), noise_scale="unknown"
        )


def test_eiv_interval_composes_small_sample_and_scale_dof():
    """Slope half-width = t quantile at 1/nu = 1/(N - m) + 1/((N - m) kappa^2), recomputed."""
    from bingham_bayes.distributions._eiv import eiv_covariance

    rng = np.random.default_rng(12)
    D, S = _line(40, 0.35, rng)
    post = BGTLSPosterior.from_data(D, 4 * S, intercept=True, noise_scale="unknown")
    n, m = D.shape[0], 2
    sp = post.scale_posterior()
    c = sp.scale / sp.shape
    x = D[:, 0]
    kappa = 1.0 - c * 4 * S[0, 0] / np.mean((x - x.mean()) ** 2)
    nu = 1.0 / (1.0 / (n - m) + 1.0 / max(1.0, (n - m) * kappa**2))
    sd = np.sqrt(np.diag(eiv_covariance(post.conditional())))
    lo, hi = post.interval(0.9)
    assert 0.5 * (hi - lo)[0] == pytest.approx(stats.t.ppf(0.95, nu) * sd[0], rel=1e-6)
    # the error-free intercept: at least the scale's own t, at most the slope's t
    r = 0.5 * (hi - lo)[1] / sd[1]
    assert stats.t.ppf(0.95, n - m) <= r <= stats.t.ppf(0.95, nu)
    # a Normal prior keeps the scale's t alone
    pr = BGTLSPosterior.from_data(D, 4 * S, intercept=True, noise_scale="unknown",
                                  prior=Normal([0.0, 0.0], 100.0 * np.eye(2)))
    lo, hi = pr.interval(0.9)
    mean, cov = pr._eiv_normal_scaled()
    np.testing.assert_allclose(0.5 * (hi - lo), stats.t.ppf(0.95, n - m)
                               * np.sqrt(np.diag(cov)), rtol=1e-9)


def test_coverage_two_regressors_low_reliability():
    """Two correlated regressors, reliability 0.3, N = 50, given noise 4x: 800 sets, 5 SE.

    5 binomial SE (0.039) around 0.95 (false-failure rate about 6e-7 per slope); the
    uncorrected Student-t of the scale alone covered about 0.905 here, outside it.
    """
    rng = np.random.default_rng(31)
    reps, n, rel = 800, 50, 0.3
    theta = np.array([1.0, -0.5, 0.5])
    s2 = (1.0 - rel) / rel
    L = np.linalg.cholesky([[1.0, 0.5], [0.5, 1.0]])
    Sig = np.diag([s2, s2, 0.0, s2])
    hit = np.zeros(2)
    ok = 0
    for _ in range(reps):
        X = rng.standard_normal((n, 2)) @ L.T
        y = X @ theta[:2] + theta[2]
        D = np.column_stack([X + np.sqrt(s2) * rng.standard_normal((n, 2)),
                             np.ones(n), y + np.sqrt(s2) * rng.standard_normal(n)])
        try:
            post = BGTLSPosterior.from_data(D, 4 * Sig, noise_scale="unknown")
            lo, hi = post.interval(0.95)
        except ValueError:
            continue
        ok += 1
        hit += (lo[:2] <= theta[:2]) & (theta[:2] <= hi[:2])
    assert ok >= reps - 10
    se = math.sqrt(0.95 * 0.05 / ok)
    assert np.all(np.abs(hit / ok - 0.95) < 5 * se), hit / ok
