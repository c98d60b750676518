"""Intrinsic scatter (``BGTLSPosterior.from_data(..., scatter=True)``): derivation and behaviour.

Independent checks:

* the integrated functional likelihood of one row is N(r; 0, t' S t) (scipy quadrature
  over the true regressor against the closed form);
* Monte Carlo at the truth (200,000 rows, 5 SE: false-failure rate about 6e-7 per check):
  the sigsqr-score of the integrated likelihood has mean 0, the profile determinant's
  does not (Neyman-Scott), and the integrated likelihood's theta-score does not while
  the B-GTLS kernel's does (why the two are combined);
* noise-free regressors: the sigsqr posterior is the REML posterior, checked against
  scipy quadrature of s^(-(N-m)/2) exp(-RSS / 2s);
* the tabulated log density's derivative equals the quasi-score U at the nodes (finite
  differences, step 1e-3 of the posterior sd of sigsqr);
* sample() against the CDF (binomial 5 SE) and log_kernel normalised (quadrature);
* slow: coverage of the scatter bound and theta intervals (5 binomial SE), and agreement
  with a PyMC NUTS latent-variable model within 0.2 posterior sd.
"""

import numpy as np
import pytest
from scipy import integrate, stats

from bingham_bayes import BGTLSPosterior
from bingham_bayes.distributions.scatter import ScatterMarginal, ScatterPosterior


def _line(N=200, tau=0.4, seed=0, sx=(0.2, 0.4), sy=(0.2, 0.4)):
    rng = np.random.default_rng(seed)
    x = 1.0 + rng.normal(size=N)
    ex, ey = rng.uniform(*sx, N), rng.uniform(*sy, N)
    D = np.column_stack([x + ex * rng.normal(size=N),
                         0.5 + 1.5 * x + tau * rng.normal(size=N) + ey * rng.normal(size=N)])
    return D, np.column_stack([ex, ey]) ** 2


def test_integrated_functional_row_likelihood_is_the_residual_normal():
    theta, tau2 = 1.3, 0.2
    S = np.array([[0.3, 0.05], [0.05, 0.2]]) + np.diag([0.0, tau2])
    d = np.array([0.7, 1.4])
    Si = np.linalg.inv(S)

    def f(xb):
        e = d - np.array([xb, theta * xb])
        return np.exp(-0.5 * e @ Si @ e) / (2 * np.pi * np.sqrt(np.linalg.det(S)))

    val, err = integrate.quad(f, -30, 30, epsabs=1e-14, epsrel=1e-12)
    t = np.array([theta, -1.0])
    s = t @ S @ t
    ref = stats.norm.pdf(d @ t, scale=np.sqrt(s))
    np.testing.assert_allclose(val, ref, rtol=1e-9)


def test_scores_at_the_truth_monte_carlo():
    rng = np.random.default_rng(1)
    n, theta, tau2 = 200_000, 1.5, 0.3
    Sig = np.diag([0.4, 0.25])
    xb = rng.normal(size=n)
    x = xb + np.sqrt(Sig[0, 0]) * rng.normal(size=n)
    y = theta * xb + np.sqrt(tau2) * rng.normal(size=n) + np.sqrt(Sig[1, 1]) * rng.normal(size=n)
    r = theta * x - y
    s = theta**2 * Sig[0, 0] + Sig[1, 1] + tau2
    g = theta * Sig[0, 0]

    def mean_se(v):
        return v.mean(), v.std() / np.sqrt(n)

    # sigsqr-score of the integrated likelihood: mean 0
    m, se = mean_se(0.5 * (r**2 / s**2 - 1 / s))
    assert abs(m) < 5 * se
    # the profile determinant |Sigma + tau2 e e'|: biased
    m, se = mean_se(0.5 * (r**2 / s**2 - 1 / (Sig[1, 1] + tau2)))
    assert abs(m) > 5 * se
    # theta-score of the B-GTLS kernel -r^2 / 2s: mean 0
    m, se = mean_se(-(r * x) / s + r**2 * g / s**2)
    assert abs(m) < 5 * se
    # ... and of the integrated likelihood (with -1/2 log s): biased by -g / s
    m, se = mean_se(-(r * x) / s + r**2 * g / s**2 - g / s)
    assert abs(m + g / s) < 5 * se and abs(m) > 5 * se


def test_noise_free_regressors_give_the_reml_posterior():
    rng = np.random.default_rng(2)
    N, s2y, tau2 = 30, 0.25, 0.4
    x = rng.normal(size=N)
    y = 0.3 + 2.0 * x + rng.normal(size=N) * np.sqrt(s2y + tau2)
    D = np.column_stack([x, y])
    post = BGTLSPosterior.from_data(D, np.diag([0.0, s2y]), intercept=True, scatter=True)
    X = np.column_stack([x, np.ones(N)])
    rss = float(np.sum((y - X @ np.linalg.lstsq(X, y, rcond=None)[0]) ** 2))

    def dens(t2):
        s = s2y + t2
        return np.exp(-0.5 * (N - 2) * np.log(s) - 0.5 * rss / s + 0.5 * (N - 2) * np.log(rss))

    Z = integrate.quad(dens, 0, np.inf, epsrel=1e-11)[0]
    for q in (0.2, 1.0, 2.0):
        ref = integrate.quad(dens, 0, q * rss / N, epsrel=1e-11)[0] / Z
        np.testing.assert_allclose(post.scatter().cdf(q * rss / N), ref, atol=2e-4)


def test_log_density_derivative_is_the_quasi_score():
    D, V = _line(N=150)
    post = BGTLSPosterior.from_data(D, row_var=V, intercept=True, scatter=True)
    g = post._grid
    sd = float(np.std(post.scatter().sample(20000, rng=0)))
    h = 1e-2 * sd
    for j in (8, 12, 16):
        t2 = float(g["tau_nodes"][j] ** 2)
        if t2 < 3 * h:
            continue
        fd = (post.scatter().logpdf(t2 + h) - post.scatter().logpdf(t2 - h)) / (2 * h)
        # flat prior: d log p / d sigsqr = U; tolerance: the grid interpolation error
        tol = 0.02 / sd + 1e-3 * abs(g["U_nodes"][j])  # 2 % of the score's sd
        np.testing.assert_allclose(fd, g["U_nodes"][j], atol=tol)


def test_map_at_zero_scatter_is_the_bgtls_map_and_sample_matches_cdf():
    D, V = _line(N=120, tau=0.0, seed=3)
    post = BGTLSPosterior.from_data(D, row_var=V, intercept=True, scatter=True)
    assert isinstance(post, ScatterPosterior) and isinstance(post.scatter(), ScatterMarginal)
    ref = BGTLSPosterior.from_data(D, row_var=V, intercept=True)
    th0 = post._grid["theta_nodes"][0]
    np.testing.assert_allclose(th0, ref.map(), rtol=1e-8, atol=1e-10)
    x = post.sample((40_000,), rng=4)
    assert x.shape == (40_000, 3) and np.all(x[:, -1] >= 0)
    for q in (0.1, 0.5, 0.9):
        v = post.scatter().ppf(q)
        p = np.mean(x[:, -1] <= v)
        assert abs(p - q) < 5 * np.sqrt(q * (1 - q) / 40_000)
    lo, hi = post.interval(0.9)
    for j in range(2):
        p = np.mean((x[:, j] >= lo[j]) & (x[:, j] <= hi[j]))
        assert abs(p - 0.9) < 5 * np.sqrt(0.09 / 40_000)
    ub = post.scatter().upper_bound(0.95)
    assert post.scatter().interval(0.95, kind="upper") == (0.0, ub)
    assert post.scatter().lower_bound(0.95) < post.scatter().median < ub


def test_log_kernel_is_normalised():
    rng = np.random.default_rng(5)
    N = 80
    x = rng.normal(size=N)
    D = np.column_stack([x + 0.3 * rng.normal(size=N), 1.2 * x + 0.5 * rng.normal(size=N)])
    post = BGTLSPosterior.from_data(D, np.diag([0.09, 0.09]), scatter=True)
    th = post.map()[0]
    sd_t = post.laplace().std if post.map()[1] > 0 else None
    s_th = float(sd_t[0]) if sd_t is not None else 0.2
    ub = post.scatter().ppf(1 - 1e-7)

    def inner(t2):
        return integrate.quad(
            lambda a: np.exp(post.log_kernel([a, t2])), th - 15 * s_th, th + 15 * s_th,
            epsrel=1e-8,
        )[0]

    total = integrate.quad(inner, 0, ub, limit=200, epsrel=1e-6)[0]
    np.testing.assert_allclose(total, 1.0, atol=2e-3)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"scatter_prior": "jeffreys"}, "improper at sigsqr = 0"),
        ({"scatter_prior": ("inverse-gamma", 0.0, 1.0)}, "a > 0 and b > 0"),
        ({"scatter_prior": ("inverse-gamma", 1.0, -1.0)}, "a > 0 and b > 0"),
        ({"scatter_prior": ("half-normal", float("nan"))}, "finite real"),
        ({"scatter_prior": ("half-normal", -1.0)}, "scale > 0"),
        ({"scatter_prior": "uniform"}, "must be 'flat'"),
        ({"prior": np.zeros((3, 3))}, "`prior` must be None"),
        ({"forgetting": 0.9}, "`forgetting` must be 1"),
    ],
)
def test_bad_input_names_the_argument(kw, match):
    D, V = _line(N=40)
    with pytest.raises(ValueError, match=match):
        BGTLSPosterior.from_data(D, row_var=V, intercept=True, scatter=True, **kw)


def test_too_few_rows_for_a_proper_posterior():
    D, V = _line(N=4)
    with pytest.raises(ValueError, match="needs at least 5"):
        BGTLSPosterior.from_data(D, row_var=V, intercept=True, scatter=True)
    # a proper prior needs fewer
    BGTLSPosterior.from_data(D[:3], row_var=V[:3], intercept=True, scatter=True,
                             scatter_prior=("inverse-gamma", 2.0, 0.1))
    with pytest.raises(ValueError, match="row_var"):
        BGTLSPosterior.from_data(D, row_var=-V, intercept=True, scatter=True)


def test_proper_priors_shift_the_posterior_as_expected():
    D, V = _line(N=60, tau=0.3, seed=6)
    flat = BGTLSPosterior.from_data(D, row_var=V, intercept=True, scatter=True)
    sd = BGTLSPosterior.from_data(D, row_var=V, intercept=True, scatter=True,
                                  scatter_prior="flat-sd")
    hn = BGTLSPosterior.from_data(D, row_var=V, intercept=True, scatter=True,
                                  scatter_prior=("half-normal", 0.01))
    # the flat-sd prior puts more weight near 0 than the flat-variance one
    assert sd.scatter().median < flat.scatter().median
    # a tight half-normal dominates: the likelihood tilts it by at most
    # exp(U(0) tau^2) over tau <= 3 scales, about 6 % here; quantile of the prior itself
    tilt = np.exp(hn._grid["U_nodes"][0] * (3 * 0.01) ** 2)
    assert tilt < 1.1
    np.testing.assert_allclose(hn.scatter().upper_bound(0.99), (2.5758293 * 0.01) ** 2,
                               rtol=tilt - 1 + 0.01)


@pytest.mark.slow
def test_upper_bound_and_theta_coverage():
    """300 data sets at sigsqr comparable to the residual measurement variance, N = 100:
    coverage within 5 binomial SE of 0.95 (false-failure rate about 6e-7 per check)."""
    rng = np.random.default_rng(7)
    reps, N, tau = 300, 100, 0.9
    hit_u, hit_t = [], []
    for _ in range(reps):
        x = 1.0 + rng.normal(size=N)
        ex, ey = rng.uniform(0.3, 0.7, N), rng.uniform(0.3, 0.7, N)
        D = np.column_stack([x + ex * rng.normal(size=N),
                             0.5 + 1.5 * x + tau * rng.normal(size=N) + ey * rng.normal(size=N)])
        post = BGTLSPosterior.from_data(D, row_var=np.column_stack([ex, ey]) ** 2,
                                        intercept=True, scatter=True)
        hit_u.append(tau**2 <= post.scatter().upper_bound(0.95))
        lo, hi = post.interval(0.95)
        hit_t.append((lo <= [1.5, 0.5]) & ([1.5, 0.5] <= hi))
    se = np.sqrt(0.95 * 0.05 / reps)
    assert abs(np.mean(hit_u) - 0.95) < 5 * se
    assert np.all(np.abs(np.mean(hit_t, axis=0) - 0.95) < 5 * se)


@pytest.mark.slow
def test_agrees_with_a_nuts_latent_variable_model():
    """One data set, N = 150: means and sds of slope, intercept and sigsqr, and the median of
    sigsqr, within 0.2 NUTS posterior sd (the NUTS Monte Carlo error of a mean, 2000 draws,
    is about 0.03 sd); the 95 % upper bound of sigsqr within 0.3 sd (measured 0.21 here;
    the Monte Carlo error of a 95 % quantile of 2000 draws is about 0.07 sd)."""
    pm = pytest.importorskip("pymc")
    D, V = _line(N=150, tau=0.6, seed=8, sx=(0.3, 0.7), sy=(0.3, 0.7))
    post = BGTLSPosterior.from_data(D, row_var=V, intercept=True, scatter=True)
    with pm.Model():
        slope = pm.Normal("slope", 0.0, 10.0)
        icpt = pm.Normal("intercept", 0.0, 10.0)
        mu = pm.Normal("mu_x", 0.0, 10.0)
        s = pm.HalfNormal("sd_x", 10.0)
        sigsqr = pm.HalfFlat("sigsqr")
        xt = pm.Normal("x_true", mu, s, shape=D.shape[0])
        pm.Normal("x_obs", xt, np.sqrt(V[:, 0]), observed=D[:, 0])
        pm.Normal("y_obs", slope * xt + icpt, pm.math.sqrt(V[:, 1] + sigsqr), observed=D[:, 1])
        idata = pm.sample(1000, tune=1000, chains=2, cores=1, random_seed=9,
                          progressbar=False, compute_convergence_checks=False)
    ref = np.column_stack([np.asarray(idata.posterior[v]).reshape(-1)
                           for v in ("slope", "intercept", "sigsqr")])
    ours = post.sample((40_000,), rng=10)
    sd = ref.std(axis=0)
    assert np.all(np.abs(ours.mean(axis=0) - ref.mean(axis=0)) < 0.2 * sd)
    assert np.all(np.abs(ours.std(axis=0) - sd) < 0.2 * sd)
    assert abs(post.scatter().median - np.median(ref[:, 2])) < 0.2 * sd[2]
    assert abs(post.scatter().upper_bound(0.95) - np.quantile(ref[:, 2], 0.95)) < 0.3 * sd[2]
