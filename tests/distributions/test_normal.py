"""``Normal`` and ``fuse`` against scipy.stats and Monte Carlo.

Random tests use fixed-seed generators and tolerances of 5 Monte Carlo standard errors.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from bingham_bayes.distributions.normal import Normal, fuse
from tests._fd import central_rtol, central_step


def _spd(rng, m, scale=1.0):
    A = rng.normal(size=(m, m))
    return scale * (A @ A.T / m + 0.3 * np.eye(m))


CASES = [
    (np.array([0.3]), np.array([[2.0]])),
    (np.array([1.0, -2.0]), np.array([[1.0, 0.6], [0.6, 2.0]])),
    (np.arange(4.0), _spd(np.random.default_rng(0), 4)),
]


@pytest.mark.parametrize(("mean", "cov"), CASES)
def test_logpdf_entropy_vs_scipy(mean, cov):
    q = Normal(mean, cov)
    ref = stats.multivariate_normal(mean, cov)
    x = np.random.default_rng(1).normal(size=(7, 3, mean.size))
    np.testing.assert_allclose(q.logpdf(x), ref.logpdf(x), rtol=1e-12)
    assert q.logpdf(x).shape == (7, 3)
    np.testing.assert_allclose(q.pdf(x[0, 0]), ref.pdf(x[0, 0]), rtol=1e-12)
    np.testing.assert_allclose(q.entropy(), ref.entropy(), rtol=1e-12)
    # log normaliser: logpdf(mean) = -log c
    np.testing.assert_allclose(q.log_normalizer(), -ref.logpdf(mean), rtol=1e-12)
    assert q.laplace() is q
    assert q.space == "R^m, Lebesgue measure"


@pytest.mark.parametrize(("mean", "cov"), CASES)
def test_sample_moments(mean, cov):
    q = Normal(mean, cov)
    n = 40_000
    x = q.sample((n,), rng=np.random.default_rng(2))
    assert x.shape == (n, mean.size)
    se = np.sqrt(np.diag(cov) / n)
    assert np.all(np.abs(x.mean(0) - mean) <= 5 * se)
    c = x - mean
    prods = c[:, :, None] * c[:, None, :]
    se_cov = prods.std(0) / np.sqrt(n)
    assert np.all(np.abs(prods.mean(0) - cov) <= 5 * se_cov)
    assert q.sample(rng=0).shape == (mean.size,)
    assert q.sample((2, 3), rng=0).shape == (2, 3, mean.size)


def test_kl_closed_form_vs_monte_carlo():
    rng = np.random.default_rng(3)
    p = Normal([0.0, 1.0, -1.0], _spd(rng, 3))
    q = Normal([0.5, 0.5, 0.0], _spd(rng, 3, 2.0))
    x = p.sample((100_000,), rng=rng)
    lr = p.logpdf(x) - q.logpdf(x)
    assert abs(p.kl(q) - lr.mean()) <= 5 * lr.std() / np.sqrt(x.shape[0])
    assert p.kl(p) == 0.0
    with pytest.raises(TypeError):
        p.kl("not a normal")
    with pytest.raises(ValueError, match="dim"):
        p.kl(Normal([0.0], [[1.0]]))


def test_interval_quantiles_and_coverage():
    q = Normal([1.0, -3.0], [[4.0, 0.5], [0.5, 0.25]])
    lo, hi = q.interval(0.9)
    np.testing.assert_allclose(lo, stats.norm.ppf(0.05, loc=q.mean, scale=q.std), rtol=1e-12)
    np.testing.assert_allclose(hi, stats.norm.ppf(0.95, loc=q.mean, scale=q.std), rtol=1e-12)
    x = q.sample((50_000,), rng=np.random.default_rng(4))
    inside = ((x >= lo) & (x <= hi)).mean(0)
    assert np.all(np.abs(inside - 0.9) <= 5 * np.sqrt(0.9 * 0.1 / x.shape[0]))
    for bad in (0.0, 1.0, 1.5, np.nan):
        with pytest.raises(ValueError, match="confidence"):
            q.interval(bad)


def test_precision_marginal_and_gradient():
    rng = np.random.default_rng(5)
    cov = _spd(rng, 3)
    q = Normal([1.0, 2.0, 3.0], cov)
    np.testing.assert_allclose(q.precision @ cov, np.eye(3), atol=1e-12)
    r = Normal.from_precision(q.mean, q.precision)
    np.testing.assert_allclose(r.cov, cov, rtol=1e-12)
    mq = q.marginal([2, 0])
    np.testing.assert_allclose(mq.mean, [3.0, 1.0])
    np.testing.assert_allclose(mq.cov, cov[np.ix_([2, 0], [2, 0])])
    x = np.array([0.3, -0.2, 1.0])
    # steps and tolerance from the error model (tests/_fd.py): scale = the marginal sd
    ratio = abs(q.logpdf(x))
    h = central_step(np.sqrt(np.diag(q.cov)), ratio)
    fd = [(q.logpdf(x + hi * e) - q.logpdf(x - hi * e)) / (2 * hi)
          for e, hi in zip(np.eye(3), h, strict=True)]  # fmt: skip
    g = q.grad_logpdf(x)
    np.testing.assert_allclose(g, fd, rtol=0, atol=central_rtol(ratio) * np.abs(g).max())
    assert q.mode.tolist() == q.mean.tolist()


@pytest.mark.parametrize(
    ("mean", "cov", "match"),
    [
        ([0.0, 1.0], np.eye(3), "shape"),
        ([0.0, np.nan], np.eye(2), "finite"),
        ([0.0, 0.0], [[1.0, 2.0], [2.0, 1.0]], "positive"),
        ([0.0, 0.0], [[1.0, 0.0], [0.0, 0.0]], "positive definite"),
        ([0.0, 0.0], [[1.0, 0.5], [0.0, 1.0]], "symmetric"),
        (np.zeros((2, 2)), np.eye(2), "mean"),
    ],
)
def test_invalid_parameters(mean, cov, match):
    with pytest.raises(ValueError, match=match):
        Normal(mean, cov)


def test_badly_scaled_units_are_accepted():
    # inductance (H^2 ~ 1e-14) next to a resistance-like variance 1e2: PD whatever the units
    cov = np.array([[1e-14, 2e-7], [2e-7, 1e2]])  # correlation 0.2
    q = Normal([4e-4, 0.38], cov)
    x = np.array([4.1e-4, 0.5])
    z = x - q.mean
    ref = -0.5 * z @ np.linalg.solve(cov, z) - 0.5 * np.log((2 * np.pi) ** 2 * np.linalg.det(cov))
    np.testing.assert_allclose(q.logpdf(x), ref, rtol=1e-12)
    np.testing.assert_allclose(Normal.from_precision(q.mean, q.precision).cov, cov, rtol=1e-10)
    with pytest.raises(ValueError, match="correlation"):
        Normal([0.0, 0.0], [[1e-14, 1e-6], [1e-6, 1e2]])  # correlation 1


def test_logpdf_bad_points():
    q = Normal([0.0, 0.0], np.eye(2))
    with pytest.raises(ValueError, match="shape"):
        q.logpdf(np.zeros(3))
    with pytest.raises(ValueError, match="finite"):
        q.logpdf([np.inf, 0.0])


# ------------------------------------------------------------------------------ fusion
def test_fuse_is_the_renormalised_product():
    rng = np.random.default_rng(6)
    qs = [Normal(rng.normal(size=3), _spd(rng, 3)) for _ in range(3)]
    f = fuse(*qs)
    x = rng.normal(size=(20, 3))
    diff = sum(q.logpdf(x) for q in qs) - f.logpdf(x)
    np.testing.assert_allclose(diff, diff[0], atol=1e-10)  # constant in x


def test_fuse_partial_terms_eqs_4_72_to_4_77():
    # q1 informs theta[0:3] only (the first motor equation lacks Psi_PM), q2 all four,
    # the prior all four: the product with q1 flat in theta[3].
    rng = np.random.default_rng(7)
    q1 = Normal(rng.normal(size=3), _spd(rng, 3, 0.1))
    q2 = Normal(rng.normal(size=4), _spd(rng, 4, 0.5))
    prior = Normal(np.ones(4), 10 * np.eye(4))
    f = fuse((q1, [0, 1, 2]), q2, prior)
    x = rng.normal(size=(25, 4))
    diff = q1.logpdf(x[:, :3]) + q2.logpdf(x) + prior.logpdf(x) - f.logpdf(x)
    np.testing.assert_allclose(diff, diff[0], atol=1e-9)
    # eq. (4.76)-(4.77) in information form, with a zero precision (not a zero
    # covariance, as printed in eq. 4.73) for the parameter q1 says nothing about
    P1 = np.zeros((4, 4))
    P1[:3, :3] = q1.precision
    Lam = P1 + q2.precision + prior.precision
    mu = np.linalg.solve(
        Lam, P1[:, :3] @ q1.mean + q2.precision @ q2.mean + prior.precision @ prior.mean
    )
    np.testing.assert_allclose(f.mean, mu, rtol=1e-10)
    np.testing.assert_allclose(f.precision, Lam, rtol=1e-10)
    # index order is respected
    g = fuse((q1.marginal([2, 0]), [2, 0]), q2)
    h = fuse((q1.marginal([0, 2]), [0, 2]), q2)
    np.testing.assert_allclose(g.mean, h.mean, rtol=1e-12)


def test_fuse_errors():
    q = Normal([0.0], [[1.0]])
    with pytest.raises(ValueError, match="informed by no term"):
        fuse((q, [0]), dim=2)
    with pytest.raises(ValueError, match="at least one"):
        fuse()
    with pytest.raises(TypeError, match="term 0"):
        fuse("x")
    with pytest.raises(ValueError, match="index"):
        fuse((q, [0, 1]), Normal([0.0, 0.0], np.eye(2)))
    with pytest.raises(ValueError, match="dim"):
        fuse(q, Normal([0.0, 0.0], np.eye(2)))
    with pytest.raises(ValueError, match=r"\[0, 2\)"):
        fuse((q, [5]), dim=2)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.permutations([0, 1, 2]))
def test_fuse_order_invariant(seed, order):
    rng = np.random.default_rng(seed)
    qs = [Normal(rng.normal(size=2), _spd(rng, 2)) for _ in range(3)]
    a = fuse(*qs)
    b = fuse(*[qs[i] for i in order])
    c = fuse(fuse(qs[0], qs[1]), qs[2])
    np.testing.assert_allclose(a.mean, b.mean, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(a.cov, c.cov, rtol=1e-9, atol=1e-12)


def test_sample_names_a_bad_rng():
    with pytest.raises(TypeError, match="`rng` must be None"):
        Normal([0.0], [[1.0]]).sample(3, rng="seed")
