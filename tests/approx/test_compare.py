"""compare(): the table of Laplace / VB / MCMC / exact (bingham_bayes/approx/compare.py).

Reference values are independent computations: scipy.integrate.quad for the normalised
normal-prior and B-GTLS densities (moments, quantiles by brentq on the quad CDF), the
B-TLS density's quantiles by quad of its exactly normalised logpdf. Monte Carlo
quantities are compared within 5 standard errors (normal-approximation quantile SE
sqrt(p(1-p)/n)/f(q) for i.i.d. draws; sd / sqrt(ESS) for MCMC means).
"""

import json
import math

import matplotlib
import matplotlib.figure
import numpy as np
import pytest
from scipy import integrate, optimize

from bingham_bayes.approx.compare import METHODS, Comparison, compare
from bingham_bayes.approx.eiv import eiv_normal
from bingham_bayes.approx.ground_truth import ground_truth, kl
from bingham_bayes.distributions.bgtls import BGTLSPosterior
from bingham_bayes.distributions.btls import BTLSPosterior, NormalPriorTLSPosterior
from bingham_bayes.distributions.normal import Normal
from bingham_bayes.simulate import simulate_eiv

matplotlib.use("Agg")


def eiv_data(rng, N, theta, s2):
    return simulate_eiv(np.atleast_1d(theta), N, Sigma=s2, rng=rng)


def fig61(N, seed=0):
    """Thesis Fig. 6.1: 1-D normal-prior posterior, noise covariance 0.5 I, prior N(5, 100)."""
    rng = np.random.default_rng(seed)
    return NormalPriorTLSPosterior.from_data(eiv_data(rng, N, 1.8, 0.5), 0.5, [5.0], [[100.0]])


def quad_summary(logpdf, centre, prob=0.95, span=60.0):
    """Mean, sd and central quantiles of exp(logpdf) on R by scipy quad (independent)."""
    ref = float(logpdf(centre))

    def f(t):
        return math.exp(float(logpdf(t)) - ref)

    lo, hi = centre - span, centre + span
    opts = dict(limit=500, points=[centre])
    z = integrate.quad(f, lo, hi, **opts)[0]
    mean = integrate.quad(lambda t: t * f(t), lo, hi, **opts)[0] / z
    var = integrate.quad(lambda t: (t - mean) ** 2 * f(t), lo, hi, **opts)[0] / z

    def cdf(x):
        return integrate.quad(f, lo, x, limit=500)[0] / z

    qs = [
        optimize.brentq(lambda x, p=p: cdf(x) - p, lo, hi, xtol=1e-10)
        for p in (0.5 * (1 - prob), 0.5, 0.5 * (1 + prob))
    ]
    return mean, math.sqrt(var), qs


# ---------------------------------------------------------------------- contents
def test_normal_prior_exact_row_matches_scipy_quadrature():
    post = fig61(50)
    table = compare(post, methods=("exact",), rng=0)
    ex = table["exact"]
    mean, sd, (lo, med, hi) = quad_summary(post.logpdf, float(post.map()[0]))
    assert ex.mean[0] == pytest.approx(mean, rel=1e-7)
    assert ex.sd[0] == pytest.approx(sd, rel=1e-6)
    assert ex.median[0] == pytest.approx(med, abs=1e-5 * sd)
    assert ex.lower[0] == pytest.approx(lo, abs=1e-5 * sd)
    assert ex.upper[0] == pytest.approx(hi, abs=1e-5 * sd)
    assert ex.kl_q_truth.value == 0.0 and ex.kl_truth_q.value == 0.0


def test_btls_exact_draws_match_quadrature_quantiles_and_laplace_agrees_at_large_n():
    rng = np.random.default_rng(3)
    post = BTLSPosterior.from_data(eiv_data(rng, 4000, 1.8, 0.5), 0.5)
    n = 20_000
    table = compare(post, methods=("laplace", "exact"), rng=1, draws=n)
    ex, lap = table["exact"], table["laplace"]
    # the density's moments do not exist (Cauchy-type tails): reported as nan
    assert np.isnan(ex.mean).all() and np.isnan(ex.sd).all()
    centre = float(post.map(jacobian=True)[0])
    _, _, qs = quad_summary(post.logpdf, centre, span=2.0)
    sd = float(lap.sd[0])
    for p, got, ref in zip(
        (0.025, 0.5, 0.975), (ex.lower[0], ex.median[0], ex.upper[0]), qs, strict=True
    ):
        f = math.exp(float(post.logpdf(ref)))
        se = math.sqrt(p * (1 - p) / n) / f
        assert abs(got - ref) < 5 * se
    # Laplace at N = 4000: KL(q || p) is small, its endpoints are within 0.1 sd of the
    # exact quantiles (both shifted by the skewness, O(N^-1/2); 0.055 sd here) and its
    # width within 1% (the skewness cancels to first order)
    assert 0 < lap.kl_q_truth.value < 1e-3
    assert math.isinf(lap.kl_truth_q.value)
    assert abs(lap.lower[0] - qs[0]) < 0.1 * sd
    assert abs(lap.upper[0] - qs[2]) < 0.1 * sd
    assert (lap.upper[0] - lap.lower[0]) / (qs[2] - qs[0]) == pytest.approx(1.0, abs=0.01)


def test_kl_entries_are_those_of_ground_truth_kl():
    post = fig61(50)
    table = compare(post, methods=("laplace", "vb"), rng=0)
    truth = ground_truth(post)
    for name, q in (("laplace", post.laplace()), ("vb", post.vb())):
        r = table[name]
        assert r.kl_q_truth.value == pytest.approx(kl(q, truth).value, rel=1e-12)
        assert r.kl_truth_q.value == pytest.approx(kl(truth, q).value, rel=1e-12)
        assert np.isfinite(r.kl_truth_q.value) and r.kl_truth_q.value > 0
    # thesis Fig. 6.1: VB is closer to the posterior than Laplace
    assert table["vb"].kl_q_truth.value < table["laplace"].kl_q_truth.value


def test_btls_reports_vb_unavailable_and_kl_inf_in_the_table():
    rng = np.random.default_rng(0)
    post = BTLSPosterior.from_data(eiv_data(rng, 100, 1.8, 0.5), 0.5)
    table = compare(post, methods=("laplace", "vb"), rng=0)
    assert table.methods == ("laplace", "vb")
    vb = table["vb"]
    assert not vb.available and "normal prior" in vb.reason
    text = str(table)
    assert "vb: not available" in text and "inf" in text
    assert repr(table) == text
    assert math.isinf(table["laplace"].kl_truth_q.value)
    assert 0 < table["laplace"].kl_q_truth.value < math.inf


def test_exact_unavailable_for_normal_prior_m3_and_mcmc_runs():
    rng = np.random.default_rng(1)
    post = NormalPriorTLSPosterior.from_data(
        eiv_data(rng, 200, [1.0, -0.5, 2.0], 0.2), 0.2, np.zeros(3), 100 * np.eye(3)
    )
    table = compare(post, methods=("exact", "laplace", "mcmc"), rng=2, draws=2000, kl_size=20_000)
    assert not table["exact"].available and "m <= 2" in table["exact"].reason
    lap, mc = table["laplace"], table["mcmc"]
    assert lap.kl_q_truth.method == "monte carlo" and lap.kl_q_truth.se > 0
    assert mc.available and mc.diagnostics["rhat"] < 1.01
    se = mc.sd / np.sqrt(mc.diagnostics["ess_bulk"])
    # at N = 200 the posterior is close to its Laplace fit: means agree within 5 MC SE
    # plus 5% of a sd (Laplace's own error)
    assert np.all(np.abs(mc.mean - lap.mean) < 5 * se + 0.05 * lap.sd)


def test_mcmc_mean_and_interval_match_quadrature_within_mc_error():
    post = fig61(50)
    table = compare(post, methods=("mcmc", "exact"), rng=4, draws=8000)
    mc, ex = table["mcmc"], table["exact"]
    ess = mc.diagnostics["ess_bulk"]
    assert mc.diagnostics["rhat"] < 1.01 and ess > 1000
    assert abs(mc.mean[0] - ex.mean[0]) < 5 * ex.sd[0] / math.sqrt(ess)
    # quantile SE with the ESS in place of n
    for p, got, ref in ((0.025, mc.lower[0], ex.lower[0]), (0.975, mc.upper[0], ex.upper[0])):
        f = float(post.pdf(ref))
        assert abs(got - ref) < 5 * math.sqrt(p * (1 - p) / mc.diagnostics["ess_tail"]) / f


def test_rwm_kernel_and_btls_heavy_tails_in_mcmc():
    rng = np.random.default_rng(5)
    post = BTLSPosterior.from_data(eiv_data(rng, 30, 1.0, 0.5), 0.5)
    table = compare(post, methods=("mcmc",), rng=0, kernel="rwm", draws=2000, warmup=500)
    mc = table["mcmc"]
    assert np.isnan(mc.mean).all() and "Cauchy" in mc.note
    assert mc.diagnostics["rhat"] < 1.05
    assert mc.lower[0] < mc.median[0] < mc.upper[0]


def test_bgtls_with_normal_prior_exact_mean_matches_quad():
    rng = np.random.default_rng(6)
    Sigma = np.array([[2.0, 0.3], [0.3, 0.7]])  # thesis eq. 6.9
    xbar = math.sqrt(10.0) * rng.standard_normal(50)
    D = np.column_stack([xbar, 1.5 * xbar]) + rng.multivariate_normal([0, 0], Sigma, 50)
    post = BGTLSPosterior.from_data(D, Sigma, prior=Normal([5.0], [[100.0]]))
    table = compare(post, methods=("laplace", "vb", "exact"), rng=0)
    assert not table["vb"].available
    mean, sd, _ = quad_summary(post.log_kernel, float(post.map()[0]), span=20.0)
    assert table["exact"].mean[0] == pytest.approx(mean, rel=1e-7)
    assert table["exact"].sd[0] == pytest.approx(sd, rel=1e-6)
    assert np.isfinite(table["laplace"].kl_truth_q.value)


# ---------------------------------------------------------------------- output
def test_to_dict_dataframe_and_plots():
    post = fig61(50)
    table = compare(post, rng=0, draws=1000, warmup=200)
    assert isinstance(table, Comparison) and table.methods == METHODS
    recs = table.to_dict()
    json.dumps(recs)
    assert [r["method"] for r in recs] == list(METHODS)
    df = table.to_dataframe()
    assert list(df["method"]) == list(METHODS)
    assert {"mean", "sd", "lower", "upper", "kl_q_truth", "wall_time"} <= set(df.columns)
    fig1 = table.plot()
    assert isinstance(fig1, matplotlib.figure.Figure)
    ax = fig1.axes[0]
    labels = [line.get_label() for line in ax.get_lines()]
    assert labels[:4] == ["truth", "laplace", "eiv", "vb"]
    assert max(line.get_ydata().max() for line in ax.get_lines()) == pytest.approx(1.0)

    rng = np.random.default_rng(1)
    post2 = NormalPriorTLSPosterior.from_data(
        eiv_data(rng, 50, [1.0, -0.5], 0.5), 0.5, np.zeros(2), 100 * np.eye(2)
    )
    fig = compare(post2, methods=("laplace", "exact"), rng=0).plot()
    assert isinstance(fig, matplotlib.figure.Figure) and len(fig.axes) == 4


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("kwargs", "exc", "word"),
    [
        ({"methods": ("laplace", "magic")}, ValueError, "methods"),
        ({"methods": ("laplace", "laplace")}, ValueError, "methods"),
        ({"methods": ()}, ValueError, "methods"),
        ({"methods": (1,)}, TypeError, "methods"),
        ({"confidence": 1.5}, ValueError, "confidence"),
        ({"draws": 1}, ValueError, "draws"),
        ({"draws": 2.5}, TypeError, "draws"),
        ({"chains": 0}, ValueError, "chains"),
        ({"kernel": "nuts"}, ValueError, "kernel"),
        ({"names": ("a", "b")}, ValueError, "names"),
        ({"progress": "yes"}, TypeError, "progress"),
    ],
)
def test_bad_arguments_name_themselves(kwargs, exc, word):
    with pytest.raises(exc, match=word):
        compare(fig61(20), **kwargs)


def test_bad_posteriors():
    with pytest.raises(TypeError, match="posterior"):
        compare(np.eye(2))
    rng = np.random.default_rng(0)
    improper = BGTLSPosterior.from_data(eiv_data(rng, 30, 1.0, 0.5), 0.5 * np.eye(2))
    with pytest.raises(ValueError, match="improper"):
        compare(improper)


# ---------------------------------------------------------------------- ArviZ, exact rows
def test_sampling_rows_keep_inference_data_that_arviz_summarises_without_warnings():
    import warnings

    import arviz as az

    post = fig61(50)
    table = compare(post, methods=("mcmc", "exact"), rng=7, draws=2000, chains=4, warmup=200)
    mc, ex = table["mcmc"], table["exact"]
    for r in (mc, ex):
        da = r.idata.posterior["theta0"]
        assert da.dims == ("chain", "draw") and da.shape == (4, 500)
        np.testing.assert_array_equal(np.asarray(da).reshape(-1), r.draws[:, 0])
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            summ = az.summary(r.idata)
        assert not [w for w in caught if "chain" in str(w.message) or "draw" in str(w.message)]
        assert np.all(np.isfinite(summ[["mean", "sd", "ess_bulk", "r_hat"]].to_numpy()))
    # the exact row is reported as exact, with the method, beside (not as) MCMC
    assert ex.exact and not mc.exact and not table["mcmc"].exact
    assert "not MCMC" in ex.note and "inverse CDF" in ex.note
    assert ex.idata.attrs["sampler"] == "exact i.i.d."
    assert "MCMC" in mc.note and mc.diagnostics["rhat"] < 1.05
    assert "exact i.i.d. draws" in str(table)
    # i.i.d. draws: ArviZ's ESS is close to the number of draws (about 2000)
    assert float(az.ess(ex.idata)["theta0"]) > 1500


def test_btls_exact_row_idata_and_plot_returns_a_figure_for_every_m():
    import matplotlib.figure
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(8)
    post = BTLSPosterior.from_data(eiv_data(rng, 60, 1.5, 0.3), 0.3)
    table = compare(post, methods=("laplace", "exact"), rng=0, draws=400, chains=2)
    ex = table["exact"]
    assert ex.exact and ex.idata.posterior["theta0"].shape == (2, 200)
    assert "Bingham rejection sampler" in ex.note
    _, ax = plt.subplots()
    fig = table.plot(ax=ax)
    assert isinstance(fig, matplotlib.figure.Figure) and fig is ax.figure
    plt.close("all")


def test_bgtls_m3_proper_gets_an_importance_sampling_ground_truth():
    rng = np.random.default_rng(9)
    X = rng.standard_normal((80, 3))
    D = np.column_stack([X, X @ [1.0, -0.5, 0.3]]) + 0.3 * rng.standard_normal((80, 4))
    post = BGTLSPosterior.from_data(D, 0.09 * np.eye(4), prior=Normal(np.zeros(3), 10 * np.eye(3)))
    table = compare(post, methods=("laplace", "exact"), rng=0, kl_size=20_000)
    assert table.truth is not None and table.truth.normalizer_method == "importance"
    assert table["laplace"].kl_q_truth.method == "monte carlo"
    assert not table["exact"].available and "mcmc" in table["exact"].reason


def test_prob_keyword_is_deprecated():
    with pytest.warns(DeprecationWarning, match="confidence"):
        table = compare(fig61(20), methods=("laplace",), prob=0.9)
    assert table.confidence == 0.9
    with pytest.warns(DeprecationWarning):
        assert table.prob == 0.9


# ---------------------------------------------------------------------- eiv row
def test_eiv_row_is_the_eiv_normal_with_its_kl_to_the_posterior():
    post = fig61(50)
    table = compare(post, methods=("eiv", "laplace"), rng=0)
    r = table["eiv"]
    q = eiv_normal(post)
    np.testing.assert_array_equal(r.mean, q.mean)
    np.testing.assert_array_equal(r.sd, q.std)
    np.testing.assert_array_equal(np.c_[r.lower, r.upper], np.c_[q.interval(0.95)])
    assert r.kl_q_truth.value == pytest.approx(kl(q, ground_truth(post)).value, rel=1e-12)
    assert r.approximation is not None and r.reference_coverage is None
    assert table.reference == "posterior"


def test_eiv_row_unavailable_with_the_reason_where_no_sandwich_exists():
    rng = np.random.default_rng(0)
    post = NormalPriorTLSPosterior.from_data(
        eiv_data(rng, 50, 1.0, 0.3), 0.3, prior=Normal([10.0], [[0.01]])
    )
    r = compare(post, methods=("eiv", "laplace"), rng=0)["eiv"]
    assert not r.available and "not positive definite" in r.reason


def test_mcmc_runs_vectorised_on_the_batched_log_kernel(monkeypatch):
    import samplers

    seen = {}
    run = samplers.run

    def spy(logdensity, init, **kw):
        seen["vectorized"] = kw.get("vectorized")

        def batched(x):
            seen.setdefault("shapes", set()).add(np.shape(x))
            return logdensity(x)

        return run(batched, init, **kw)

    monkeypatch.setattr(samplers, "run", spy)
    post = NormalPriorTLSPosterior.from_data(
        eiv_data(np.random.default_rng(2), 40, [1.0, -0.5], 0.3), 0.3, np.zeros(2), 10 * np.eye(2)
    )
    table = compare(post, methods=("mcmc",), rng=0, draws=400, chains=8, warmup=50)
    # (1, 2): samplers.run checks the batched form on one point first
    assert seen["vectorized"] is True and seen["shapes"] == {(1, 2), (8, 2)}
    assert table["mcmc"].idata.posterior["theta0"].shape == (8, 50)


# ---------------------------------------------------------------------- structural reference
def _line(seed=0, N=500, sd=1.0):
    """Two correlated regressors, intercept, reliability 1/2 (noise sd 1 on x1, x2, y)."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((N, 2)) @ np.linalg.cholesky([[1.0, 0.5], [0.5, 1.0]]).T
    return np.column_stack([x, x @ [1.5, -0.7] + 0.5]) + sd * rng.standard_normal((N, 3))


def test_structural_reference_kl_and_coverage_from_its_draws():
    D = _line()
    post = BGTLSPosterior.from_data(D, np.eye(3), intercept=True)  # flat: improper
    table = compare(post, methods=("laplace", "eiv", "mcmc"), reference="structural",
                    data=D, draws=4000, rng=3)  # fmt: skip
    assert table.reference == "structural" and "structural EIV reference" in str(table)
    assert table.methods == ("laplace", "eiv", "mcmc", "structural")
    assert not table["mcmc"].available and "improper" in table["mcmc"].reason
    ref = table["structural"]
    idata = table.reference_info["idata"]
    th = np.asarray(idata.posterior["theta"])
    x = th.reshape(-1, 3)
    np.testing.assert_array_equal(ref.draws, x)
    assert ref.idata is idata and ref.diagnostics["rhat"] < 1.05
    # independent recomputation: Gaussian fit of the draws, closed-form normal KL
    mu, C = x.mean(axis=0), np.cov(x, rowvar=False)
    for name in ("laplace", "eiv"):
        r = table[name]
        q = r.approximation
        d = mu - q.mean
        Pq = np.linalg.inv(q.cov)
        kl_ref_q = 0.5 * (np.trace(Pq @ C) + d @ Pq @ d - 3
                          + np.linalg.slogdet(q.cov)[1] - np.linalg.slogdet(C)[1])  # fmt: skip
        assert r.kl_truth_q.value == pytest.approx(kl_ref_q, rel=1e-9)
        assert r.kl_truth_q.method == "gaussian fit" and r.kl_truth_q.se > 0
        inside = ((x >= r.lower) & (x <= r.upper)).mean(axis=0)
        np.testing.assert_array_equal(r.reference_coverage, inside)
    # at reliability 1/2 the EIV normal is much closer to the full Bayesian answer than
    # the Laplace curvature (calibration map, N = 500: KL 0.04 vs 0.28), and its
    # intervals hold about the nominal mass of the reference for the noisy slopes
    lap, eiv = table["laplace"], table["eiv"]
    assert eiv.kl_truth_q.value < 0.5 * lap.kl_truth_q.value
    assert np.all(eiv.reference_coverage[:2] > lap.reference_coverage[:2])
    assert np.all(np.abs(eiv.reference_coverage[:2] - 0.95) < 0.04)
    rec = table.to_dict()
    assert {r["reference_coverage"] is None for r in rec if r["method"] == "structural"} == {True}


def test_structural_reference_for_the_btls_posteriors():
    rng = np.random.default_rng(4)
    x = rng.standard_normal(300)
    D = np.column_stack([x, 1.2 * x]) + 0.7 * rng.standard_normal((300, 2))
    for post in (
        BTLSPosterior.from_data(D, 0.49),
        NormalPriorTLSPosterior.from_data(D, 0.49, prior=Normal([0.0], [[100.0]])),
    ):
        table = compare(post, methods=("eiv", "exact"), reference="structural", data=D,
                        draws=2000, rng=0)  # fmt: skip
        ex = table["exact"]
        assert ex.available and ex.reference_coverage is not None
        if isinstance(post, BTLSPosterior):  # Cauchy-type tails: no Gaussian fit, no KL
            assert ex.kl_truth_q is None and "no KL" in ex.note
        else:
            assert ex.kl_truth_q.method == "gaussian fit"
        assert table["eiv"].kl_truth_q.value < 0.05
        assert "structural" in table.methods


@pytest.mark.parametrize(
    ("make", "data", "word"),
    [
        (lambda D: BGTLSPosterior.from_data(D, np.eye(3), intercept=True), None, "needs `data`"),
        (lambda D: BGTLSPosterior.from_data(D, np.eye(3), intercept=True), "half", "match"),
        (lambda D: BGTLSPosterior.from_data(D, np.eye(3), intercept=True, forgetting=0.99),
         "same", "match"),
        (lambda D: BGTLSPosterior.from_data(D, row_var=np.ones((D.shape[0], 3)),
                                            intercept=True), "same", "per-row"),
        (lambda D: BTLSPosterior.from_data(D, 1.0, prior=-np.eye(3)), "same", "match"),
    ],
)  # fmt: skip
def test_structural_reference_refuses_what_it_cannot_mirror(make, data, word):
    D = _line(N=60)
    arg = {"same": D, "half": D[:30], None: None}[data]
    with pytest.raises(ValueError, match=word):
        compare(make(D), methods=("eiv",), reference="structural", data=arg)


def test_reference_arguments_are_checked():
    with pytest.raises(ValueError, match="reference"):
        compare(fig61(20), reference="truth")
    with pytest.raises(ValueError, match="only with reference='structural'"):
        compare(fig61(20), data=np.zeros((3, 2)))


def test_comparison_idata_holds_every_sampling_row():
    import arviz as az

    D = simulate_eiv([1.8], 30, Sigma=0.5, rng=1)
    post = NormalPriorTLSPosterior.from_data(D, 0.5, prior=Normal([1.0], [[10.0]]))
    table = compare(post, methods=("laplace", "mcmc", "exact"), draws=500, rng=0)
    assert set(table.idata) == {"mcmc", "exact"}
    assert table.idata["mcmc"] is table["mcmc"].idata
    post_ = table.idata["mcmc"].posterior
    assert post_.sizes["chain"] > 1 and post_.sizes["chain"] * post_.sizes["draw"] == 500
    assert np.isfinite(az.summary(table.idata["exact"])["mean"]).all()
