"""Tests of samplers/independence.py: independence Metropolis with normal / t proposals.

Statistical checks follow sampler_targets.py: means within 5 ESS-based MCSE of exact
values; goodness-of-fit tests at ALPHA = 1e-3; fixed seeds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from sampler_targets import (
    ALPHA,
    BANANA_B,
    NORMAL_COV,
    NORMAL_MEAN,
    SKEWED_MEAN,
    SKEWED_VAR,
    assert_mc_close,
    banana_logdensity,
    chain_array,
    normal_logdensity,
    normal_rows,
    skewed_logdensity,
    skewed_rows,
)
from scipy import stats

import samplers
from samplers import independence


@pytest.mark.parametrize("df", [None, 4.0])
def test_proposal_logpdf_matches_scipy(df, rng):
    mean = np.array([0.5, -1.0, 2.0])
    a = rng.standard_normal((3, 3))
    cov = a @ a.T + 0.5 * np.eye(3)
    prop = independence.proposal(mean, cov, df=df)
    x = rng.standard_normal((7, 3)) * 2
    if df is None:
        ref = stats.multivariate_normal(mean, cov).logpdf(x)
    else:
        ref = stats.multivariate_t(mean, cov, df=df).logpdf(x)
    np.testing.assert_allclose(prop.logpdf(x), ref, rtol=1e-12)
    assert prop.logpdf(x[0]).shape == ()
    np.testing.assert_allclose(prop.logpdf(x.reshape(7, 1, 3)), ref[:, None], rtol=1e-12)
    y, lq = prop.draw(rng, 5)
    assert y.shape == (5, 3) and lq.shape == (5,)
    np.testing.assert_allclose(lq, prop.logpdf(y), rtol=1e-12)


@pytest.mark.parametrize("df", [None, 4.0])
def test_proposal_draw_is_raw_then_from_normals(df):
    prop = independence.proposal(np.array([1.0, 2.0]), NORMAL_COV, df=df)
    a, b = np.random.default_rng(1), np.random.default_rng(1)
    y, lq = prop.draw(a, 6)
    raw = prop.raw(b, 6)
    assert len(raw) == (1 if df is None else 2)
    y2, lq2 = prop.from_normals(*raw)
    np.testing.assert_array_equal(y, y2)
    np.testing.assert_array_equal(lq, lq2)
    np.testing.assert_array_equal(prop.sample(np.random.default_rng(1), 6), y)


@pytest.mark.parametrize("df", [None, 3.0])
def test_proposal_sample_goodness_of_fit(df, rng):
    # Squared Mahalanobis distance: chi2(m) for the normal, m * F(m, df) for the t.
    mean = np.array([1.0, 2.0])
    prop = independence.proposal(mean, NORMAL_COV, df=df)
    x = prop.sample(rng, 20_000)
    assert x.shape == (20_000, 2)
    d = x - mean
    q = np.einsum("ni,ij,nj->n", d, np.linalg.inv(NORMAL_COV), d)
    ref = stats.chi2(2).cdf if df is None else stats.f(2, df).cdf
    arg = q if df is None else q / 2
    assert stats.kstest(arg, ref).pvalue > ALPHA


def test_exact_proposal_accepts_every_step(rng):
    # If q is the target (up to a constant) the weight p/q is constant: every
    # proposal is accepted with probability 1 (up to rounding).
    k = independence.kernel(NORMAL_MEAN, NORMAL_COV)
    idata = samplers.run(
        normal_logdensity,
        np.zeros(2),
        kernel=k,
        chains=2,
        draws=500,
        warmup=0,
        rng=rng,
        progress=False,
    )
    assert bool(idata.sample_stats["accepted"].all())
    np.testing.assert_allclose(idata.sample_stats["acceptance_rate"], 1.0, rtol=1e-12)


def test_correlated_normal_moments_with_t_proposal():
    # Proposal: heavier tails and a wrong (inflated, uncorrelated) scale.
    k = independence.kernel(NORMAL_MEAN + 0.3, np.diag([2.0, 16.0]), df=5)
    idata = samplers.run(
        normal_logdensity, np.zeros(2), kernel=k, draws=3000, warmup=200, rng=21, progress=False
    )
    x0, x1 = chain_array(idata, "x0"), chain_array(idata, "x1")
    d0, d1 = x0 - NORMAL_MEAN[0], x1 - NORMAL_MEAN[1]
    assert_mc_close(x0, NORMAL_MEAN[0])
    assert_mc_close(x1, NORMAL_MEAN[1])
    assert_mc_close(d0 * d0, NORMAL_COV[0, 0])
    assert_mc_close(d1 * d1, NORMAL_COV[1, 1])
    assert_mc_close(d0 * d1, NORMAL_COV[0, 1])


def test_banana_moments_with_t_proposal():
    k = independence.kernel(np.zeros(2), np.diag([1.5, 1.0 + 2.0 * BANANA_B**2]), df=4)
    idata = samplers.run(
        banana_logdensity, np.zeros(2), kernel=k, draws=4000, warmup=200, rng=22, progress=False
    )
    x0, x1 = chain_array(idata, "x0"), chain_array(idata, "x1")
    assert_mc_close(x0, 0.0)
    assert_mc_close(x1, 0.0)
    assert_mc_close(x0 * x0, 1.0)
    assert_mc_close(x1 * x1, 1.0 + 2.0 * BANANA_B**2)
    assert_mc_close(x0 * x0 * x1, 2.0 * BANANA_B)


def test_skewed_1d_moments_from_quadrature():
    k = independence.kernel([0.5], [[1.0]], df=3)
    idata = samplers.run(
        skewed_logdensity, np.zeros(1), kernel=k, draws=3000, warmup=100, rng=23, progress=False
    )
    x = chain_array(idata, "x0")
    assert_mc_close(x, SKEWED_MEAN)
    assert_mc_close((x - SKEWED_MEAN) ** 2, SKEWED_VAR)


def test_acceptance_probability_is_weight_ratio(rng):
    prop = independence.proposal(np.zeros(1), np.eye(1), df=5)
    n = 40
    state = independence.init(np.full((n, 1), 0.3), skewed_rows, prop)
    random = independence.random(rng.spawn(n), state, prop)

    def w(z):
        return skewed_rows(z) - prop.logpdf(z)

    for _ in range(5):
        new, info = independence.step(random, state, skewed_rows)
        acc = info.accepted
        assert 0 < acc.sum() < n
        y = new.position[acc]
        expected = np.minimum(1.0, np.exp(w(y) - w(state.position[acc])))
        np.testing.assert_allclose(info.acceptance_rate[acc], expected, rtol=1e-10)
        np.testing.assert_allclose(new.logweight[acc], w(y), rtol=1e-12)
        np.testing.assert_array_equal(new.position[~acc], state.position[~acc])
        np.testing.assert_array_equal(new.logweight[~acc], state.logweight[~acc])
        state = new


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        (
            {"cov": [[1.0, 2.0], [2.0, 1.0]]},
            ValueError,
            "`cov` must be positive definite; smallest eigenvalue is -1",
        ),
        ({"cov": [[1.0, np.inf], [np.inf, 1.0]]}, ValueError, "`cov` must be finite"),
        ({"cov": np.eye(3)}, ValueError, r"`cov` must have shape \(2, 2\)"),
        ({"mean": [0.0, np.nan]}, ValueError, "`mean` must be finite"),
        ({"mean": [[0.0, 0.0]]}, ValueError, r"`mean` must be a vector of shape \(m,\)"),
        ({"df": 0.0}, ValueError, "`df` must be positive"),
        ({"df": -3}, ValueError, "`df` must be positive"),
        ({"df": "5"}, TypeError, "`df` must be a positive real number"),
    ],
)
def test_bad_proposal_arguments(kwargs, exc, match):
    args = {"mean": np.zeros(2), "cov": np.eye(2)} | kwargs
    with pytest.raises(exc, match=match):
        independence.kernel(args.pop("mean"), args.pop("cov"), **args)


def test_init_checks():
    prop = independence.proposal(np.zeros(2), np.eye(2))
    with pytest.raises(TypeError, match="`proposal` must be a samplers.independence.Proposal"):
        independence.init(np.zeros((1, 2)), normal_rows, {"mean": 0})
    with pytest.raises(ValueError, match=r"`positions` must have shape \(n, 2\)"):
        independence.init(np.zeros((1, 3)), normal_rows, prop)
    with pytest.raises(ValueError, match=r"`positions` must have shape \(n, m\)"):
        independence.init(np.zeros(2), normal_rows, prop)
    with pytest.raises(ValueError, match="`logdensity` must be finite at the starting point"):
        independence.init(np.zeros((1, 2)), lambda x: np.full(len(x), math.nan), prop)
    state = independence.init(np.zeros((2, 2)), normal_rows, prop)
    with pytest.raises(ValueError, match="one generator per chain"):
        independence.random(np.random.default_rng(0).spawn(1), state, prop)
    with pytest.raises(ValueError, match="`init` must have m = 2 entries"):
        samplers.run(
            normal_logdensity,
            np.zeros(3),
            kernel=independence.kernel(np.zeros(2), np.eye(2)),
            draws=1,
            warmup=0,
            progress=False,
        )


# ------------------------------------------------------- sample(): batched evaluation
@pytest.mark.parametrize("chains", [4, 64])  # the per-chain loop and the numpy scan
def test_sample_correlated_normal_moments(chains):
    q = independence.proposal(NORMAL_MEAN, 1.5 * NORMAL_COV, df=5.0)
    res = independence.sample(normal_rows, q, chains=chains, draws=80_000 // chains, rng=11)
    x = res.draws
    assert x.shape == (chains, 80_000 // chains, 2)
    for i in range(2):
        assert_mc_close(x[:, :, i], NORMAL_MEAN[i])
        assert_mc_close((x[:, :, i] - NORMAL_MEAN[i]) ** 2, NORMAL_COV[i, i])
    d = x - NORMAL_MEAN
    assert_mc_close(d[:, :, 0] * d[:, :, 1], NORMAL_COV[0, 1])
    np.testing.assert_array_equal(res.logdensity, normal_rows(x))


@pytest.mark.parametrize("chains", [4, 64])
def test_sample_skewed_1d_moments_from_quadrature(chains):
    q = independence.proposal([0.6], [[1.0]], df=4.0)
    res = independence.sample(skewed_rows, q, chains=chains, draws=40_000 // chains, rng=12)
    assert_mc_close(res.draws[:, :, 0], SKEWED_MEAN)
    assert_mc_close((res.draws[:, :, 0] - SKEWED_MEAN) ** 2, SKEWED_VAR)
    assert 0.3 < res.acceptance_rate < 1.0


def test_sample_scan_paths_agree_and_follow_the_metropolis_rule(rng):
    """The per-chain loop (<= 16 chains) and the numpy scan give the same chains, and a
    step moves exactly when log u < w(y) - w(x)."""
    lw = rng.standard_normal((40, 300))
    lw[3, :5] = -np.inf  # a start outside the support: the first finite proposal is taken
    log_u = np.log(rng.random((40, 300)))
    i_np, a_np = independence._scan(lw, log_u)
    parts = [independence._scan(lw[k : k + 8], log_u[k : k + 8]) for k in range(0, 40, 8)]
    np.testing.assert_array_equal(np.concatenate([p[0] for p in parts]), i_np)
    np.testing.assert_array_equal(np.concatenate([p[1] for p in parts]), a_np)
    assert i_np[3, 5] == 5 and a_np[3, 5]
    for c in (0, 17):
        for s in range(1, 300):
            prev = lw[c, i_np[c, s - 1]]
            assert a_np[c, s] == (log_u[c, s] < lw[c, s] - prev or lw[c, s] >= prev)


def test_sample_is_reproducible_and_converts_to_inference_data():
    q = independence.proposal(np.zeros(2), 2.0 * np.eye(2), df=4.0)
    a = independence.sample(normal_rows, q, chains=3, draws=50, rng=5)
    b = independence.sample(normal_rows, q, chains=3, draws=50, rng=5)
    np.testing.assert_array_equal(a.draws, b.draws)
    idata = a.to_inference_data(["u", "v"])
    np.testing.assert_array_equal(idata.posterior["v"].values, a.draws[:, :, 1])
    assert idata.sample_stats["accepted"].shape == (3, 50)
    assert a.to_inference_data().posterior["x"].shape == (3, 50, 2)


def test_sample_checks_its_arguments():
    q = independence.proposal(np.zeros(1), np.eye(1))
    with pytest.raises(TypeError, match="`logdensity`"):
        independence.sample(None, q)
    with pytest.raises(TypeError, match="`proposal`"):
        independence.sample(skewed_rows, "normal")
    with pytest.raises(ValueError, match="`chains` must be >= 1"):
        independence.sample(skewed_rows, q, chains=0)
    with pytest.raises(TypeError, match="`draws` must be an integer"):
        independence.sample(skewed_rows, q, draws=10.0)
    with pytest.raises(ValueError, match="`warmup` must be >= 0"):
        independence.sample(skewed_rows, q, warmup=-1)
    with pytest.raises(ValueError, match="must map points of shape"):
        independence.sample(lambda x: x, independence.proposal(np.zeros(2), np.eye(2)))
    with pytest.raises(ValueError, match=r"\+inf"):
        independence.sample(lambda x: np.full(len(x), np.inf), q)
    with pytest.raises(ValueError, match="finite `logdensity`"):
        independence.sample(lambda x: np.full(len(x), -np.inf), q, warmup=3)
    with pytest.raises(ValueError, match="m = 2 names"):
        independence.sample(normal_rows, independence.proposal(np.zeros(2), np.eye(2)),
                            draws=5).to_inference_data(["a"])  # fmt: skip
