"""``BGTLSPosterior.interval(method="structural")`` (distributions/_structural_interval.py).

The interval is checked to be exactly the quantiles of the structural model's draws built
from the posterior's own rows, noise and prior (same generator: equal to round-off);
the pseudo-rows of a common-noise posterior give the structural density of the real rows
to 1e-10 (before and after ``update``); where it does not apply the error says why. Its
coverage, marked slow, over 200 simulated data sets is within 5 binomial SE of 0.95
(false-failure rate below 1e-6 per coefficient if the coverage is 0.95).
"""

import numpy as np
import pytest

from bingham_bayes import BGTLSPosterior, Normal, _validate
from bingham_bayes.distributions import _structural_interval
from bingham_bayes.distributions._structural import StructuralEIV

THETA = np.array([1.5, 0.5])


def simulate(rng, n, rel, rows):
    """Line y = 1.5 x + 0.5, x ~ N(1, 1), reliability ``rel``; per-point sd factors
    uniform(0.5, 1.5) with ``rows``. Returns D (N, 2) and the variances (N, 2)."""
    x = 1.0 + rng.standard_normal(n)
    sd = np.sqrt((1.0 - rel) / rel)
    f = rng.uniform(0.5, 1.5, (n, 2)) if rows else np.ones((n, 2))
    s = sd * f
    D = np.column_stack([x + s[:, 0] * rng.standard_normal(n),
                         THETA[0] * x + THETA[1] + s[:, 1] * rng.standard_normal(n)])  # fmt: skip
    return D, s**2


def with_ones(D):
    return np.column_stack([D[:, :-1], np.ones(len(D)), D[:, -1]])


def rows_sigma(V):
    S = np.zeros((len(V), 3, 3))
    S[:, 0, 0], S[:, 2, 2] = V[:, 0], V[:, 1]
    return S


def test_common_noise_pseudo_rows_give_the_density_of_the_rows():
    rng = np.random.default_rng(0)
    D, V = simulate(rng, 40, 0.5, rows=False)
    Sigma = np.diag(V[0])
    post = BGTLSPosterior.from_data(D, Sigma, intercept=True)
    S3 = np.diag([V[0, 0], 0.0, V[0, 1]])
    ref = StructuralEIV(with_ones(D), S3)
    Dp, Sp = _structural_interval.structural_data(post)
    assert Dp.shape == (40, 3)
    np.testing.assert_array_equal(Dp[:, 1], 1.0)
    pseudo = StructuralEIV(Dp, Sp)
    P = ref.initial_point() + rng.normal(0, 0.2, (5, ref.dim))
    np.testing.assert_allclose(pseudo.logpdf(P), ref.logpdf(P), rtol=1e-10)
    # after update(): the stacked rows
    D2, _ = simulate(rng, 15, 0.5, rows=False)
    up = post.update(D2)
    ref2 = StructuralEIV(with_ones(np.vstack([D, D2])), S3)
    Dp2, Sp2 = _structural_interval.structural_data(up)
    assert Dp2.shape == (55, 3)
    np.testing.assert_allclose(StructuralEIV(Dp2, Sp2).logpdf(P), ref2.logpdf(P), rtol=1e-10)


@pytest.mark.parametrize("prior", [None, Normal([1.0, 0.0], 4.0 * np.eye(2))])
def test_interval_is_the_quantiles_of_the_structural_draws(prior):
    rng = np.random.default_rng(1)
    D, V = simulate(rng, 30, 0.3, rows=True)
    post = BGTLSPosterior.from_data(D, row_var=V, intercept=True, prior=prior)
    assert "structural" in post.interval_methods
    lo, hi = post.interval(0.9, method="structural", rng=5, size=800)
    model = StructuralEIV(with_ones(D), rows_sigma(V), prior=prior)
    xs = model._chains(200, 4, 200, 4000, _validate.as_rng(5))[0]
    th = xs[..., :2].reshape(-1, 2)
    np.testing.assert_allclose(lo, np.quantile(th, 0.05, axis=0), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(hi, np.quantile(th, 0.95, axis=0), rtol=1e-12, atol=1e-14)
    # reproducible; another seed differs; the HDI is a narrower window of the same draws
    np.testing.assert_array_equal(post.interval(0.9, method="structural", rng=5, size=800)[0], lo)
    assert not np.array_equal(post.interval(0.9, method="structural", rng=6, size=800)[0], lo)
    hlo, hhi = post.interval(0.9, method="structural", rng=5, size=800, kind="hdi")
    assert np.all(hhi - hlo <= hi - lo + 1e-12)


def test_per_row_noise_equal_in_every_row_is_the_common_model():
    rng = np.random.default_rng(2)
    D, V = simulate(rng, 30, 0.5, rows=False)
    post = BGTLSPosterior.from_data(D, row_var=V, intercept=True)
    Dp, Sp = _structural_interval.structural_data(post)
    assert Sp.shape == (3, 3)  # collapsed: the O(k^3) common path
    np.testing.assert_array_equal(Dp, with_ones(D))


@pytest.mark.filterwarnings("ignore::bingham_bayes.NoiseModelWarning")  # (the exact-x case)
def test_where_it_does_not_apply():
    rng = np.random.default_rng(3)
    D, V = simulate(rng, 30, 0.5, rows=True)
    Sigma = np.diag(V[0])
    cases = {
        "intercept=True": BGTLSPosterior.from_data(D, Sigma),  # no column sums kept
        "no regressor is noisy": BGTLSPosterior.from_data(D, np.diag([0.0, V[0, 1]]),
                                                          intercept=True),  # fmt: skip
        "forgetting": BGTLSPosterior.from_data(D, Sigma, intercept=True, forgetting=0.99),
        "Phi_p": BGTLSPosterior.from_data(
            D, Sigma, intercept=True, prior=-0.5 * np.diag([1.0, 1.0, 1.0])
        ),
    }
    rows_forget = BGTLSPosterior.from_data(D, row_var=V, intercept=True, forgetting=0.99)
    cases["forgetting weights"] = rows_forget
    for why, post in cases.items():
        assert "structural" not in post.interval_methods, why
        with pytest.raises(ValueError, match="does not apply") as err:
            post.interval(0.95, method="structural", rng=0)
        assert why in str(err.value), why
    # per-row noise without an intercept: the rows are kept, so it applies
    assert "structural" in BGTLSPosterior.from_data(D, row_var=V).interval_methods


def test_dask_backed_posteriors():
    """Common noise: the Dask posterior's Omega gives the same structural density; per-row
    noise: its rows are never gathered, so the method is refused."""
    da = pytest.importorskip("dask.array")
    rng = np.random.default_rng(4)
    D, V = simulate(rng, 40, 0.5, rows=True)
    Sigma = np.diag(V[0])
    post = BGTLSPosterior.from_data(da.from_array(D, chunks=20), Sigma, intercept=True)
    assert "structural" in post.interval_methods
    ref = StructuralEIV(with_ones(D), np.diag([V[0, 0], 0.0, V[0, 1]]))
    pseudo = StructuralEIV(*_structural_interval.structural_data(post))
    P = ref.initial_point() + rng.normal(0, 0.2, (5, ref.dim))
    np.testing.assert_allclose(pseudo.logpdf(P), ref.logpdf(P), rtol=1e-10)
    rows = BGTLSPosterior.from_data(da.from_array(D, chunks=20), row_var=V, intercept=True)
    assert "structural" not in rows.interval_methods
    with pytest.raises(ValueError, match="Dask"):
        rows.interval(0.95, method="structural", rng=0)


@pytest.mark.slow
def test_coverage_per_point_variances():
    """Reliability 0.5, N = 30, per-point sd factors, flat prior: 200 data sets, 1000
    draws each; coverage of the 95 % interval within 5 binomial SE (0.077) of 0.95."""
    rng = np.random.default_rng(5)
    reps = 200
    hits = np.zeros(2)
    for i in range(reps):
        D, V = simulate(rng, 30, 0.5, rows=True)
        post = BGTLSPosterior.from_data(D, row_var=V, intercept=True)
        lo, hi = post.interval(0.95, method="structural", rng=i, size=1000)
        hits += (lo <= THETA) & (THETA <= hi)
    cov = hits / reps
    se = np.sqrt(0.95 * 0.05 / reps)
    assert np.all(np.abs(cov - 0.95) < 5 * se), cov


@pytest.mark.filterwarnings("ignore::bingham_bayes.NoiseModelWarning")
@pytest.mark.parametrize("kw", [{"noise_scale": "unknown"}, {"scatter": True}])
def test_unknown_scale_and_scatter_have_no_structural_interval(kw):
    rng = np.random.default_rng(6)
    D, V = simulate(rng, 40, 0.5, rows=False)
    post = BGTLSPosterior.from_data(D, np.diag(V[0]), intercept=True, **kw)
    assert "structural" not in post.interval_methods
    with pytest.raises(ValueError, match="`method` must be one of"):
        post.interval(0.95, method="structural", rng=0)
