"""Tests of samplers/rwm.py: random-walk Metropolis with Haario adaptation.

Statistical checks follow sampler_targets.py: means within 5 ESS-based MCSE of exact
values, fixed seeds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from sampler_targets import (
    BANANA_B,
    NORMAL_COV,
    NORMAL_MEAN,
    SKEWED_MEAN,
    SKEWED_VAR,
    assert_mc_close,
    banana_logdensity,
    chain_array,
    normal_logdensity,
    skewed_logdensity,
)

import samplers
from samplers import rwm


def test_correlated_normal_moments():
    idata = samplers.run(
        normal_logdensity,
        np.array([[3.0, 3.0], [-3.0, -6.0], [0.0, 2.0], [2.0, -8.0]]),
        kernel=rwm.kernel(),
        draws=4000,
        warmup=1500,
        rng=11,
        progress=False,
    )
    x0, x1 = chain_array(idata, "x0"), chain_array(idata, "x1")
    d0, d1 = x0 - NORMAL_MEAN[0], x1 - NORMAL_MEAN[1]
    assert_mc_close(x0, NORMAL_MEAN[0])
    assert_mc_close(x1, NORMAL_MEAN[1])
    assert_mc_close(d0 * d0, NORMAL_COV[0, 0])
    assert_mc_close(d1 * d1, NORMAL_COV[1, 1])
    assert_mc_close(d0 * d1, NORMAL_COV[0, 1])


def test_banana_moments():
    idata = samplers.run(
        banana_logdensity,
        np.zeros(2),
        kernel=rwm.kernel(),
        draws=5000,
        warmup=1500,
        rng=12,
        progress=False,
    )
    x0, x1 = chain_array(idata, "x0"), chain_array(idata, "x1")
    assert_mc_close(x0, 0.0)
    assert_mc_close(x1, 0.0)
    assert_mc_close(x0 * x0, 1.0)
    assert_mc_close(x1 * x1, 1.0 + 2.0 * BANANA_B**2)
    assert_mc_close(x0 * x0 * x1, 2.0 * BANANA_B)


def test_skewed_1d_moments_from_quadrature():
    idata = samplers.run(
        skewed_logdensity,
        np.array([[-2.0], [0.0], [1.0], [3.0]]),
        kernel=rwm.kernel(),
        draws=4000,
        warmup=1000,
        rng=13,
        progress=False,
    )
    x = chain_array(idata, "x0")
    assert_mc_close(x, SKEWED_MEAN)
    assert_mc_close((x - SKEWED_MEAN) ** 2, SKEWED_VAR)


def test_support_restricted_target_never_leaves_support():
    # Gamma(3, 1) on x > 0 given as -inf outside: E x = 3, Var x = 3.
    def logp(x):
        return 2.0 * math.log(x[0]) - x[0] if x[0] > 0 else -math.inf

    idata = samplers.run(
        logp,
        np.array([1.0]),
        kernel=rwm.kernel(),
        draws=4000,
        warmup=1000,
        rng=14,
        progress=False,
    )
    x = chain_array(idata, "x0")
    assert x.min() > 0
    assert_mc_close(x, 3.0)
    assert_mc_close((x - 3.0) ** 2, 3.0)


def test_welford_statistics_match_the_visited_positions(rng):
    state = rwm.init(np.zeros(3), lambda x: -0.5 * float(x @ x))
    adapt_start = 20
    visited = []
    for _ in range(200):
        state, _ = rwm.step(
            rng, state, lambda x: -0.5 * float(x @ x), adapt=True, adapt_start=adapt_start
        )
        visited.append(state.position)
    collected = np.array(visited[adapt_start:])
    assert state.count == 200
    assert state.n_stat == len(collected)
    np.testing.assert_allclose(state.mean, collected.mean(axis=0), rtol=1e-12, atol=1e-12)
    emp = np.cov(collected, rowvar=False)
    np.testing.assert_allclose(state.m2 / (state.n_stat - 1), emp, rtol=1e-10, atol=1e-12)
    level = np.trace(emp) / 3
    expected = rwm.HAARIO_SCALE / 3 * (emp + 1e-6 * level * np.eye(3))
    np.testing.assert_allclose(state.proposal_cov, expected, rtol=1e-10)


def test_proposal_is_initial_cov_until_adaptation_starts(rng):
    cov0 = np.array([[0.3, 0.1], [0.1, 0.2]])
    state = rwm.init(np.zeros(2), lambda x: -0.5 * float(x @ x), cov=cov0)
    for _ in range(2 * 10 - 1):
        state, _ = rwm.step(rng, state, lambda x: -0.5 * float(x @ x), adapt=True, adapt_start=10)
        np.testing.assert_allclose(state.proposal_cov, cov0, rtol=1e-14)
    state, _ = rwm.step(rng, state, lambda x: -0.5 * float(x @ x), adapt=True, adapt_start=10)
    assert not np.allclose(state.proposal_cov, cov0)


def test_adaptation_frozen_without_adapt(rng):
    state = rwm.init(np.zeros(2), normal_logdensity, cov=0.01 * np.eye(2))
    for _ in range(500):
        state, _ = rwm.step(rng, state, normal_logdensity, adapt=False)
    np.testing.assert_allclose(state.proposal_cov, 0.01 * np.eye(2))
    assert state.count == 0 and state.n_stat == 0


def test_adaptation_recovers_target_covariance_from_a_bad_start(rng):
    # Start with a proposal 300x too small in sd. After 6000 adaptive steps the
    # proposal should be 2.38^2/2 * NORMAL_COV. The empirical covariance has ESS in the
    # hundreds, i.e. a relative SE of ~10 %; a factor 2 in every direction is > 5 SE.
    state = rwm.init(NORMAL_MEAN, normal_logdensity, cov=1e-5 * np.eye(2))
    for _ in range(6000):
        state, _ = rwm.step(rng, state, normal_logdensity, adapt=True)
    target = rwm.HAARIO_SCALE / 2 * NORMAL_COV
    # Eigenvalues of target^{-1/2} C target^{-1/2} all within [1/2, 2].
    w, v = np.linalg.eigh(target)
    root_inv = v @ np.diag(w**-0.5) @ v.T
    ratio = np.linalg.eigvalsh(root_inv @ state.proposal_cov @ root_inv)
    assert ratio.min() > 0.5 and ratio.max() < 2.0, ratio


def test_step_does_not_mutate_state(rng):
    state = rwm.init(np.zeros(2), normal_logdensity)
    before = (state.position.copy(), state.chol.copy(), state.mean.copy(), state.m2.copy())
    for _ in range(300):
        rwm.step(rng, state, normal_logdensity, adapt=True, adapt_start=1)
    after = (state.position, state.chol, state.mean, state.m2)
    for a, b in zip(before, after, strict=True):
        np.testing.assert_array_equal(a, b)


def test_acceptance_rate_is_metropolis_probability(rng):
    # From x = 0 on N(0, 1), the acceptance probability of a proposal y is
    # exp(-y^2/2) exactly; a rejected step returns the input state itself.
    state = rwm.init(np.zeros(1), lambda x: -0.5 * float(x @ x), cov=np.eye(1))
    for _ in range(50):
        new, info = rwm.step(rng, state, lambda x: -0.5 * float(x @ x))
        if info.accepted:
            y = new.position[0]
            assert info.acceptance_rate == pytest.approx(math.exp(-0.5 * y * y), rel=1e-12)
        else:
            assert new is state


def test_nan_at_proposal_is_rejected_and_plus_inf_raises(rng):
    state = rwm.init(np.zeros(1), lambda x: 0.0)
    new, info = rwm.step(rng, state, lambda x: math.nan)
    assert not info.accepted and info.acceptance_rate == 0.0 and new is state
    with pytest.raises(ValueError, match=r"`logdensity` returned \+inf"):
        rwm.step(rng, state, lambda x: math.inf)


@pytest.mark.parametrize(
    ("cov", "match"),
    [
        (
            np.array([[1.0, 2.0], [2.0, 1.0]]),
            r"`cov` must be positive definite; smallest eigenvalue is -1",
        ),
        (np.array([[1.0, 0.5], [0.0, 1.0]]), r"`cov` must be symmetric"),
        (np.array([[1.0, np.nan], [np.nan, 1.0]]), r"`cov` must be finite"),
        (np.eye(3), r"`cov` must have shape \(2, 2\)"),
    ],
)
def test_init_rejects_bad_cov(cov, match):
    with pytest.raises(ValueError, match=match):
        rwm.init(np.zeros(2), normal_logdensity, cov=cov)


def test_kernel_rejects_bad_settings():
    with pytest.raises(ValueError, match="`cov` must be positive definite"):
        rwm.kernel(cov=-np.eye(2))
    with pytest.raises(ValueError, match="`cov` must be a square matrix"):
        rwm.kernel(cov=np.ones((2, 3)))
    with pytest.raises(ValueError, match="`adapt_start` must be >= 1"):
        rwm.kernel(adapt_start=0)
    with pytest.raises(TypeError, match="`adapt_start` must be an integer"):
        rwm.kernel(adapt_start=1.5)
    with pytest.raises(ValueError, match="`scale` must be finite and > 0"):
        rwm.kernel(scale=-1.0)
    with pytest.raises(ValueError, match="`eps` must be finite and >= 0"):
        rwm.kernel(eps=math.nan)
    with pytest.raises(ValueError, match="`init` must have m = 2 entries"):
        samplers.run(
            lambda x: 0.0,
            np.zeros(3),
            kernel=rwm.kernel(cov=np.eye(2)),
            draws=1,
            warmup=0,
            progress=False,
        )


@pytest.mark.parametrize(
    ("logdensity", "match"),
    [
        (lambda x: math.nan, "`logdensity` must be finite at the starting point; got nan"),
        (lambda x: math.inf, "`logdensity` must be finite at the starting point; got inf"),
        (lambda x: -math.inf, "`logdensity` must be finite at the starting point; got -inf"),
        (lambda x: np.zeros(2), "`logdensity` must return a real scalar"),
        (lambda x: "a", "`logdensity` must return a real scalar"),
    ],
)
def test_init_rejects_bad_logdensity_values(logdensity, match):
    with pytest.raises(ValueError, match=match):
        rwm.init(np.zeros(2), logdensity)


def test_init_rejects_bad_position_and_callable():
    with pytest.raises(ValueError, match="`position` must be finite"):
        rwm.init(np.array([0.0, np.inf]), normal_logdensity)
    with pytest.raises(ValueError, match=r"`position` must be a vector of shape \(m,\)"):
        rwm.init(np.zeros((2, 2)), normal_logdensity)
    with pytest.raises(TypeError, match="`logdensity` must be callable"):
        rwm.init(np.zeros(2), 3.0)


def test_five_dimensional_normal_from_a_far_start():
    # Random correlated covariance (scales 0.1 to 10), chains started ~20 sd away: the
    # adaptation must still find the scale, and the kept draws must have the right
    # first and second moments.
    g = np.random.default_rng(5)
    q, _ = np.linalg.qr(g.standard_normal((5, 5)))
    cov = q @ np.diag([0.01, 0.3, 1.0, 10.0, 100.0]) @ q.T
    prec = np.linalg.inv(cov)
    mean = np.arange(5.0)

    def logp(x):
        d = x - mean
        return -0.5 * float(d @ prec @ d)

    starts = mean + 20 * g.standard_normal((4, 5)) * np.sqrt(np.diag(cov))
    idata = samplers.run(
        logp,
        starts,
        kernel=rwm.kernel(),
        draws=6000,
        warmup=4000,
        rng=15,
        progress=False,
        var_names="x",
    )
    x = idata.posterior["x"].values
    for i in range(5):
        assert_mc_close(x[:, :, i], mean[i])
        assert_mc_close((x[:, :, i] - mean[i]) ** 2, cov[i, i])
    assert_mc_close((x[:, :, 0] - mean[0]) * (x[:, :, 4] - mean[4]), cov[0, 4])
