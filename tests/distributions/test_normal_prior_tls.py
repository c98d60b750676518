"""NormalPriorTLSPosterior (bingham_bayes/distributions/normal_prior_tls.py).

Independent references: scipy quad (normaliser, CDF, quantiles by brentq) and dblquad
(m = 2 marginals). Statistical tests: fixed seeds, 5 SE tolerances, KS at level 1e-3.
"""

import math

import numpy as np
import pytest
from scipy import integrate, optimize, stats

from bingham_bayes import Normal, NormalPriorTLSPosterior


def eiv_data(rng, N, theta, s2):
    theta = np.atleast_1d(np.asarray(theta, float))
    X = rng.standard_normal((N, theta.size))
    return np.column_stack([X, X @ theta]) + math.sqrt(s2) * rng.standard_normal(
        (N, theta.size + 1)
    )


def fig61(N, seed=0):
    rng = np.random.default_rng(seed)
    return NormalPriorTLSPosterior.from_data(
        eiv_data(rng, N, 1.8, 0.5), 0.5, prior=Normal([5.0], [[100.0]])
    )


def quad_cdf(post):
    c = float(post.map()[0])
    z = integrate.quad(lambda t: math.exp(float(post.log_kernel(t))), -np.inf, np.inf,
                       points=None, limit=500)[0]
    below = integrate.quad(lambda t: math.exp(float(post.log_kernel(t))), -np.inf, c,
                           limit=500)[0]

    def cdf(a):
        part = integrate.quad(lambda t: math.exp(float(post.log_kernel(t))), c, a, limit=200)[0]
        return (below + part) / z

    return cdf


def test_logpdf_is_normalised_and_positional_prior_still_works():
    post = fig61(50)
    val, _ = integrate.quad(lambda t: math.exp(float(post.logpdf(t))), -np.inf, np.inf,
                            limit=500, epsabs=0, epsrel=1e-12)
    assert val == pytest.approx(1.0, abs=1e-10)
    rng = np.random.default_rng(0)
    old = NormalPriorTLSPosterior.from_data(eiv_data(rng, 50, 1.8, 0.5), 0.5, [5.0], [[100.0]])
    np.testing.assert_allclose(old.log_kernel([1.0, 2.0]), post.log_kernel([1.0, 2.0]))
    with pytest.raises(TypeError, match="not both"):
        NormalPriorTLSPosterior.from_data(np.ones((3, 2)), 0.5, [0.0], [[1.0]],
                                          prior=Normal([0.0], [[1.0]]))
    with pytest.raises(TypeError, match="prior"):
        NormalPriorTLSPosterior.from_data(np.ones((3, 2)), 0.5)


def test_exact_sampler_m1_matches_quad_cdf_and_is_reported_exact():
    post = fig61(20, seed=3)  # few rows: a skewed posterior
    x = post.sample((3000,), rng=np.random.default_rng(5))[:, 0]
    cdf = quad_cdf(post)
    assert stats.kstest(x, np.vectorize(cdf)).pvalue > 1e-3
    # quantiles of the inverse-CDF sampler: the quad CDF there is the probability (quad's
    # own absolute error is about 1e-10), and brentq on it agrees in the bulk
    u = np.array([1e-6, 0.025, 0.5, 0.975, 1 - 1e-6])
    got = post._exact1d.ppf(u)
    c = float(post.map()[0])
    for ui, gi in zip(u, got, strict=True):
        assert cdf(gi) == pytest.approx(ui, abs=1e-9)
    for ui, gi in zip(u[1:-1], got[1:-1], strict=True):
        ref = optimize.brentq(lambda a, ui=ui: cdf(a) - ui, c - 50, c + 50, xtol=1e-13)
        assert gi == pytest.approx(ref, abs=1e-8)
    # equal-tailed interval by quadrature equals those quantiles
    lo, hi = post.interval(0.95, method="quadrature")
    np.testing.assert_allclose([lo[0], hi[0]], post._exact1d.ppf([0.025, 0.975]), rtol=1e-14)
    assert cdf(lo[0]) == pytest.approx(0.025, abs=1e-9)


def test_m2_quadrature_interval_vs_dblquad_and_no_exact_sampler():
    rng = np.random.default_rng(6)
    post = NormalPriorTLSPosterior.from_data(
        eiv_data(rng, 12, [1.0, -0.5], 0.3), 0.3, prior=Normal([0.0, 0.0], 4 * np.eye(2))
    )
    lo, hi = post.interval(0.8, method="quadrature")
    lap = post.laplace()
    c, s = lap.mean, lap.std
    ref = float(post.log_kernel(c))
    lz = post.log_normalizer()

    def f(y, x, j):
        t = np.empty(2)
        t[j], t[1 - j] = x, y
        return np.exp(float(post.log_kernel(t)) - lz)

    for j in range(2):
        k = 1 - j
        lim = (c[k] - 40 * s[k], c[k] + 40 * s[k])
        for a, p in ((lo[j], 0.1), (hi[j], 0.9)):
            m_, _ = integrate.dblquad(lambda y, x, j=j: f(y, x, j), c[j] - 40 * s[j], a, *lim,
                                      epsabs=0, epsrel=1e-10)
            assert m_ == pytest.approx(p, abs=1e-6)
    assert ref > -np.inf
    with pytest.raises(NotImplementedError, match="samplers.run"):
        post.sample(10)


def test_any_number_of_rows_with_a_proper_prior():
    # one row for m = 2 used to be refused ("fewer than the 2 needed"), as BGTLSPosterior
    # accepts it; zero rows is the prior itself
    mean, cov = [1.0, -1.0], [[1.0, 0.2], [0.2, 0.5]]
    one = NormalPriorTLSPosterior.from_data(np.array([[0.5, 1.0, 0.2]]), 0.1, mean, cov)
    assert one.n_samples == 1 and np.all(np.isfinite(one.map()))
    none = NormalPriorTLSPosterior.from_data(np.zeros((0, 3)), 0.1, mean, cov)
    prior = Normal(mean, cov)
    assert none.n_samples == 0
    np.testing.assert_allclose(none.map(), prior.mean, atol=1e-12)
    np.testing.assert_allclose(none.laplace().cov, prior.cov, rtol=1e-10)
    th = np.random.default_rng(0).normal(size=(4, 2))
    np.testing.assert_allclose(none.logpdf(th), prior.logpdf(th), rtol=1e-10)


def test_mcmc_interval_agrees_with_quadrature_within_mc_error():
    post = fig61(50)
    lo, hi = post.interval(0.9, method="mcmc", size=8000, rng=3)
    qlo, qhi = post.interval(0.9, method="quadrature")
    sd = post.laplace().std[0]
    # quantile SE for ESS of order 1000 (independence sampler, acceptance ~0.8)
    f_lo = math.exp(float(post.logpdf(qlo[0])))
    se = math.sqrt(0.05 * 0.95 / 1000) / f_lo
    assert abs(lo[0] - qlo[0]) < 5 * se and abs(hi[0] - qhi[0]) < 5 * se + 0.05 * sd


def test_prior_arguments_are_named_as_passed():
    D = np.random.default_rng(0).normal(size=(20, 3))
    with pytest.raises(ValueError, match="`prior_cov` must be positive definite"):
        NormalPriorTLSPosterior.from_data(D, 0.1, prior_mean=[0.0, 0.0], prior_cov=-np.eye(2))
    with pytest.raises(ValueError, match=r"`prior_cov` must have shape \(3, 3\) to match "
                                         "`prior_mean`"):  # fmt: skip
        NormalPriorTLSPosterior.from_data(D, 0.1, prior_mean=[0.0, 0.0, 0.0],
                                          prior_cov=np.eye(2))  # fmt: skip


def test_normaliser_and_kl_include_the_prior_dominated_tails():
    # The likelihood factor is bounded, so far from the data the posterior is the prior
    # times a near-constant: for this data set (Fig. 6.1's settings) about 1e-7 of the
    # mass lies beyond 60 Laplace sd. Reference: mpmath quadrature over the real line of
    # the kernel written out here (eq. 5.19, no package code). Error model: round-off of
    # the log densities, eps |log Z| per evaluation, tolerance 8x that (5.8e-14; measured:
    # log Z exact to the digit, KLs within 2e-15; the 60-sd rule was off 1e-7 in log Z).
    import mpmath as mp

    rng = np.random.default_rng(np.random.SeedSequence(60_102).spawn(103)[102])
    x_bar = rng.standard_normal(50)
    D = np.c_[x_bar, 1.8 * x_bar] + math.sqrt(0.5) * rng.standard_normal((50, 2))
    post = NormalPriorTLSPosterior.from_data(D, 0.5, prior=Normal([5.0], [[100.0]]))
    with mp.workdps(25):
        _check_prior_tails(post, D)


def _check_prior_tails(post, D):
    import mpmath as mp

    from bingham_bayes import ground_truth, kl

    col = [[mp.mpf(float(v)) for v in D[:, j]] for j in (0, 1)]
    sxx, sxy, syy = (mp.fsum(a * b for a, b in zip(col[i], col[j], strict=True))
                     for i, j in ((0, 0), (0, 1), (1, 1)))

    def log_kernel(t):
        return (-(t * t * sxx - 2 * t * sxy + syy) / (1 + t * t)  # 2 s^2 = 1
                - (t - 5) ** 2 / 200 - mp.log(200 * mp.pi) / 2)

    lap, vb = post.laplace(), post.vb()
    c, s = float(lap.mean[0]), float(lap.std[0])
    pts = [-mp.inf, -395, -95, -25, c - 60 * s, c - 8 * s, c - s, c, c + s, c + 8 * s,
           c + 60 * s, 35, 105, 405, mp.inf]
    ref = log_kernel(mp.mpf(c))
    log_z = ref + mp.log(mp.quad(lambda t: mp.exp(log_kernel(t) - ref), pts))
    tail = 1 - mp.quad(lambda t: mp.exp(log_kernel(t) - log_z), [c - 60 * s, c, c + 60 * s])
    assert tail > 5e-8  # the case: mass a +-60 Laplace-sd rule misses (its KL off 2e-4)
    tol = 8 * np.finfo(float).eps * abs(float(log_z))
    g = ground_truth(post)
    assert abs(g.log_z - float(log_z)) < tol
    for q in (lap, vb):
        mq, vq = mp.mpf(float(q.mean[0])), mp.mpf(float(q.cov[0, 0]))

        def log_q(t, mq=mq, vq=vq):
            return -(t - mq) ** 2 / (2 * vq) - mp.log(2 * mp.pi * vq) / 2

        def log_p(t):
            return log_kernel(t) - log_z

        p_q = mp.quad(lambda t, lq=log_q: mp.exp(log_p(t)) * (log_p(t) - lq(t)), pts)
        q_p = mp.quad(lambda t, lq=log_q: mp.exp(lq(t)) * (lq(t) - log_p(t)), pts)
        assert abs(kl(g, q).value - float(p_q)) < tol
        assert abs(kl(q, g).value - float(q_p)) < tol
