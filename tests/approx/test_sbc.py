"""Simulation-based calibration and coverage (bingham_bayes/approx/sbc.py).

Uniformity tests use a chi-square p-value threshold of 1e-3 (false-failure rate 1e-3 per
assertion when the approximation is exact); coverage is checked within 5 binomial SE of
nominal. The failing cases (least squares with large noise on the regressors) fail by
margins of tens of SE.
"""

import json
import math

import matplotlib
import numpy as np
import pytest
from scipy import stats

from bingham_bayes.approx.sbc import Approximation, EIVModel, SBCResult, coverage, sbc
from bingham_bayes.distributions.btls import BTLSPosterior
from bingham_bayes.distributions.normal import Normal

matplotlib.use("Agg")

P_MIN = 1e-3


def conj(theta0, s2):
    """Bingham prior from the virtual rows [e_j; theta0_j] (eq. 5.8), one per parameter."""
    theta0 = np.atleast_1d(np.asarray(theta0, float))
    rows = np.column_stack([np.eye(theta0.size), theta0])
    return BTLSPosterior.conjugate_prior(rows, s2)


def model_1d(**kw):
    args = dict(n_rows=30, noise_var=0.5, signal_var=2.0)
    args.update(kw)
    return EIVModel(conj(1.0, 0.25), **args)


def test_isotropic_model_likelihood_is_the_btls_likelihood():
    """Gaussian log likelihood of the rows (scipy) vs t'Omega t / t't with s^2 (module doc)."""
    rng = np.random.default_rng(0)
    model = EIVModel(np.zeros((3, 3)), n_rows=40, noise_var=0.3, signal_var=2.0)
    D = model.simulate([0.7, -1.2], rng)
    s2, t2 = 0.3, 2.0

    def loglik(theta):
        t = np.append(theta, -1.0)
        v = t / np.linalg.norm(t)
        cov = (s2 + t2) * np.eye(3) - t2 * np.outer(v, v)
        return stats.multivariate_normal(np.zeros(3), cov).logpdf(D).sum()

    def btls(theta):
        t = np.append(theta, -1.0)
        return -np.sum((D @ t) ** 2) / (t @ t) / (2 * model.likelihood_noise_var)

    assert model.likelihood_noise_var == pytest.approx(s2 * (s2 + t2) / t2)
    for a, b in (([0.7, -1.2], [0.0, 0.0]), ([3.0, 1.0], [-1.0, 2.0])):
        assert loglik(a) - loglik(b) == pytest.approx(btls(a) - btls(b), rel=1e-10)
    # the true rows lie on the hyperplane d't = 0 only in expectation of the noise
    assert D.shape == (40, 3)


def test_sbc_exact_btls_is_uniform_and_covers():
    model = model_1d()
    res = sbc(Approximation.for_model("exact", model), model, n_sims=1000, rng=1)
    assert isinstance(res, SBCResult)
    assert res.ranks.shape == (1000, 1)
    assert res.ranks.min() >= 0 and res.ranks.max() <= 199
    assert res.counts.sum() == 1000
    assert res.pvalues[0] > P_MIN
    assert np.all(np.abs(res.coverage - res.probs[:, None]) < 5 * res.coverage_se)
    # an independent uniformity test on the same ranks
    assert stats.kstest((res.ranks[:, 0] + 0.5) / 200, "uniform").pvalue > P_MIN


def test_sbc_exact_btls_m2_uniform():
    model = EIVModel(conj([1.0, 0.5], 0.25), n_rows=25, noise_var=0.4, signal_var=3.0)
    res = sbc(Approximation.for_model("exact", model), model, n_sims=500, rng=2)
    assert res.pvalue > P_MIN  # Bonferroni over the two parameters
    assert np.all(np.abs(res.coverage - res.probs[:, None]) < 5 * res.coverage_se)


def test_sbc_least_squares_fails_with_noise_on_x():
    """LS ignores the regressor noise: attenuated toward 0, ranks pile at the ends."""
    model = model_1d(n_rows=100)
    res = sbc(Approximation.for_model("ls", model), model, n_sims=500, rng=3)
    assert res.pvalues[0] < 1e-10
    i95 = int(np.flatnonzero(res.probs == 0.95)[0])
    assert res.coverage[i95, 0] < 0.95 - 10 * res.coverage_se[i95, 0]
    # extreme ranks: more than half of the truths lie outside all L draws
    assert np.mean((res.ranks == 0) | (res.ranks == 199)) > 0.5


def test_sbc_accepts_inference_data_and_thins():
    """An approximation returning MCMC-shaped output (2 chains x 500) is thinned to L."""
    import arviz as az

    model = model_1d()
    exact = Approximation.for_model("exact", model)

    def as_idata(D, rng):
        x = exact(D).sample((2, 500), rng=rng)
        return az.from_dict(posterior={"theta": x[..., 0]})

    res = sbc(as_idata, model, n_sims=300, rng=4, bins=10)
    assert res.pvalues[0] > P_MIN

    def as_array(D):
        return exact(D).sample((150,), rng=0)

    with pytest.raises(ValueError, match="fewer than `draws`"):
        sbc(as_array, model, n_sims=100, bins=10, rng=0)


def test_sbc_parallel_equals_serial():
    model = model_1d()
    f = Approximation.for_model("laplace", model)
    a = sbc(f, model, n_sims=100, bins=10, rng=5)
    b = sbc(f, model, n_sims=100, bins=10, rng=5, n_jobs=2)
    np.testing.assert_array_equal(a.ranks, b.ranks)
    np.testing.assert_array_equal(a.theta, b.theta)


def test_coverage_ls_under_covers_btls_nominal():
    """Fixed theta (battery-like): LS covers ~never, exact B-TLS within 5 SE of nominal."""
    model = EIVModel(n_rows=300, noise_var=0.5, x_range=(-1.0, 1.0))
    apx = {
        "ls": Approximation("ls", 0.5),
        "exact": Approximation("exact", 0.5),
        "laplace": Approximation("laplace", 0.5, Normal([5.0], [[100.0]])),
    }
    res = coverage(apx, model, theta=[3.0], reps=300, rng=6)
    nominal = res.probs[:, None]
    se = np.sqrt(nominal * (1 - nominal) / res.reps)
    assert np.all(np.abs(res.coverage("exact") - nominal) < 5 * se)
    assert np.all(np.abs(res.coverage("laplace") - nominal) < 5 * se)
    assert np.all(res.coverage("ls") < nominal - 10 * se)
    d = res.to_dict()
    json.dumps(d)
    assert d["methods"]["ls"]["bias"][0] < -1.0  # attenuation 3 * (1/3) / (1/3 + 1/2) - 3
    assert "ls" in str(res)


def test_plots_and_summary():
    model = model_1d()
    res = sbc(Approximation.for_model("exact", model), model, n_sims=100, bins=10, rng=7)
    axes = res.plot()
    assert len(axes) == 1 and "p =" in axes[0].get_title()
    json.dumps(res.to_dict())
    assert "SBC: 100 simulations" in str(res)


def test_model_draws_and_shapes():
    rng = np.random.default_rng(8)
    m = EIVModel(
        Normal([1.0, 2.0], np.eye(2)),
        n_rows=7,
        noise_var=0.1,
        x_cov=np.eye(2),
        virtual_rows=[[1.0, 1.0, 3.0]],
    )
    th = m.sample_prior(rng)
    D = m.simulate(th, rng)
    assert th.shape == (2,) and D.shape == (8, 3)
    np.testing.assert_array_equal(D[-1], [1.0, 1.0, 3.0])
    # uniform Bingham prior, m = 1: theta = -v1/v2 is standard Cauchy
    u = EIVModel(np.zeros((2, 2)), n_rows=5, noise_var=1.0, signal_var=1.0)
    draws = np.array([u.sample_prior(r)[0] for r in rng.spawn(2000)])
    assert stats.kstest(draws, "cauchy").pvalue > P_MIN


# ---------------------------------------------------------------------- bad input
def test_bad_input_names_the_argument():
    model = model_1d()
    f = Approximation.for_model("exact", model)
    with pytest.raises(ValueError, match="bins"):
        sbc(f, model, draws=100, bins=20)
    with pytest.raises(ValueError, match="n_sims"):
        sbc(f, model, n_sims=50, bins=20)
    with pytest.raises(TypeError, match="approximation"):
        sbc("exact", model)
    with pytest.raises(TypeError, match="model"):
        sbc(f, {"n_rows": 3})
    with pytest.raises(TypeError, match="approximation"):
        sbc(lambda D: f(D), model, n_sims=100, bins=10, n_jobs=2)
    with pytest.raises(ValueError, match="prior"):
        sbc(f, EIVModel(n_rows=5, noise_var=1.0, signal_var=1.0))
    with pytest.raises(ValueError, match="probs"):
        sbc(f, model, probs=(0.5, 1.0))
    with pytest.raises(TypeError, match="n_sims"):
        sbc(f, model, n_sims=10.0)
    with pytest.raises(ValueError, match="exactly one"):
        EIVModel(n_rows=5, noise_var=1.0, signal_var=1.0, x_range=(0, 1))
    with pytest.raises(ValueError, match="noise_var"):
        EIVModel(n_rows=5, noise_var=-1.0, signal_var=1.0)
    with pytest.raises(ValueError, match="x_range"):
        EIVModel(n_rows=5, noise_var=1.0, x_range=(1, 0))
    with pytest.raises(ValueError, match="prior"):
        Approximation("vb", 0.5)
    with pytest.raises(ValueError, match="kind"):
        Approximation("nuts", 0.5)
    with pytest.raises(ValueError, match="theta"):
        coverage({"ls": Approximation("ls", 0.5)}, model, theta=[1.0, 2.0])
    with pytest.raises(TypeError, match="approximations"):
        coverage({}, model, theta=[1.0])
    assert math.isfinite(model.likelihood_noise_var)


def test_eiv_kind_is_the_eiv_normal_and_covers_where_laplace_does_not():
    """Fixed theta, regressors independent of theta at reliability 1/2 (N = 500)."""
    from bingham_bayes.approx.eiv import eiv_normal
    from bingham_bayes.distributions.btls import NormalPriorTLSPosterior

    prior = Normal([0.0, 0.0], 100.0 * np.eye(2))
    model = EIVModel(n_rows=500, noise_var=1.0, x_cov=[[1.0, 0.5], [0.5, 1.0]])
    D = model.simulate([1.5, -0.7], rng=0)
    q = Approximation("eiv", 1.0, prior)(D)
    ref = eiv_normal(NormalPriorTLSPosterior.from_data(D, 1.0, prior=prior))
    np.testing.assert_array_equal(q.mean, ref.mean)
    np.testing.assert_array_equal(q.cov, ref.cov)
    apx = {k: Approximation(k, 1.0, prior) for k in ("eiv", "laplace")}
    res = coverage(apx, model, theta=[1.5, -0.7], reps=400, probs=(0.95,), rng=7)
    se = math.sqrt(0.95 * 0.05 / 400)
    assert np.all(np.abs(res.coverage("eiv")[0] - 0.95) < 5 * se), res.coverage("eiv")
    assert res.coverage("laplace")[0, 1] < 0.95 - 5 * se, res.coverage("laplace")


def test_mcmc_kind_runs_all_chains_together_as_the_per_chain_run():
    import samplers
    from bingham_bayes.distributions.btls import NormalPriorTLSPosterior

    prior = Normal([0.0], [[100.0]])
    model = EIVModel(n_rows=40, noise_var=0.5, x_cov=[[1.0]])
    D = model.simulate([1.8], rng=1)
    idata = Approximation("mcmc", 0.5, prior, chains=16, draws=100, warmup=50)(D, rng=3)
    x = np.asarray(idata.posterior["x0"])
    assert x.shape == (16, 100)
    post = NormalPriorTLSPosterior.from_data(D, 0.5, prior.mean, prior.cov)
    lap = post.laplace()
    per_chain = samplers.run(
        lambda t: float(post.log_kernel(t)),
        lap.mean,
        kernel=samplers.independence.kernel(lap.mean, 1.5 * lap.cov, df=4.0),
        chains=16,
        draws=100,
        warmup=50,
        rng=3,
        progress=False,
    )
    np.testing.assert_allclose(x, np.asarray(per_chain.posterior["x0"]), rtol=1e-13, atol=0)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_draws_are_refused_naming_the_argument(bad):
    # a NaN compares false with every theta: the ranks (and coverage) were silently wrong
    model = model_1d()

    def draws_with_a_nan(D):
        x = np.random.default_rng(0).normal(size=(199, 1))
        x[7, 0] = bad
        return x

    with pytest.raises(ValueError, match=r"`approximation` must give finite draws; draw 7"):
        sbc(draws_with_a_nan, model, n_sims=100, bins=10, rng=0)
    with pytest.raises(ValueError, match=r"`approximations\['odd'\]` must give finite draws"):
        coverage({"odd": draws_with_a_nan}, model, theta=[1.0], reps=5, rng=0)
