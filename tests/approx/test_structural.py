"""Structural EIV reference posterior (bingham_bayes/distributions/_structural.py).

The density is checked against independent computations to 1e-10 (per-row Gaussian
log likelihood by scipy, the inverse-Wishart density by scipy, the Jacobian of the
log-Cholesky map by finite differences). The sampler is checked against tensor
Gauss-Hermite quadrature of the same density (3 parameters; posterior mean and sd of
theta within 5 Monte Carlo SE, false-failure rate < 1e-5 per moment) and, marked
slow, by simulation-based calibration (rank histogram chi-square p-value above 1e-3:
false-failure rate 1e-3 per parameter).
"""

import numpy as np
import pytest
from scipy import stats

from bingham_bayes.approx.structural import (
    StructuralEIV,
    StructuralHyperprior,
    StructuralSamplerWarning,
    structural_posterior,
)
from bingham_bayes.distributions.normal import Normal
from tests._fd import central_step


def data_with_covariate(rng, n=80):
    """Columns [x (noisy), w (exact covariate), 1, y]; x depends on w."""
    w = rng.normal(size=n)
    xi = 0.5 + 0.8 * w + rng.normal(size=n)
    y = 1.2 * xi - 0.5 * w + 0.3
    D = np.column_stack([xi, w, np.ones(n), y])
    D[:, 0] += 0.6 * rng.normal(size=n)
    D[:, 3] += 0.4 * rng.normal(size=n)
    Sigma = np.zeros((4, 4))
    Sigma[0, 0], Sigma[3, 3], Sigma[0, 3] = 0.36, 0.16, 0.05
    Sigma[3, 0] = 0.05
    return D, Sigma


def test_loglik_equals_per_row_gaussian():
    rng = np.random.default_rng(0)
    D, Sigma = data_with_covariate(rng)
    mod = StructuralEIV(D, Sigma)
    assert mod.dim == 3 + 2 * 1 + 1  # theta (3), Gamma (a = [1, w]) (2 x 1), L (1)
    np.testing.assert_array_equal(mod.exact_columns, [1, 2])
    for phi in (mod.initial_point(), mod.initial_point() + rng.normal(0, 0.2, mod.dim)):
        u = mod.unpack(phi)
        th, G, T = u["theta"], u["Gamma"], u["T"]
        A = np.column_stack([np.ones(len(D)), D[:, 1]])
        mx = A @ G[:, 0]
        my = th[0] * mx + th[1] * D[:, 1] + th[2]
        V = np.array([[T[0, 0], T[0, 0] * th[0]], [T[0, 0] * th[0], th[0] ** 2 * T[0, 0]]])
        V = V + Sigma[np.ix_([0, 3], [0, 3])]
        ref = sum(
            stats.multivariate_normal([a, b], V).logpdf(r)
            for a, b, r in zip(mx, my, D[:, [0, 3]], strict=True)
        )
        assert mod.loglik(phi) == pytest.approx(ref, rel=1e-11)
    # batched = element-wise
    P = mod.initial_point() + rng.normal(0, 0.1, (5, mod.dim))
    np.testing.assert_allclose(mod.logpdf(P), [mod.logpdf(p) for p in P], rtol=1e-12)


def _per_row_reference(mod, phi, D, Sigma_rows):
    """Log likelihood as a sum of scipy Gaussian log densities, one per row (general k)."""
    u = mod.unpack(phi)
    th, G, T = u["theta"], u["Gamma"], u["T"]
    noisy, exact = mod.noisy_columns, mod.exact_columns
    obs = np.append(noisy, D.shape[1] - 1)
    Z = D[:, exact]
    const = np.ptp(Z, axis=0) == 0
    A = np.column_stack([np.ones(len(D)), Z[:, ~const]])
    total = 0.0
    for i in range(len(D)):
        mx = A[i] @ G  # E[xi_i]
        my = mx @ th[noisy] + Z[i] @ th[exact]
        B = np.vstack([np.eye(noisy.size), th[noisy]])
        V = B @ T @ B.T + Sigma_rows[i][np.ix_(obs, obs)]
        total += stats.multivariate_normal(np.append(mx, my), V).logpdf(D[i, obs])
    return total


def _rows_sigma(rng, Sigma, n):
    """Per-row covariances: Sigma scaled per row and column (correlations kept)."""
    f = rng.uniform(0.5, 1.5, (n, Sigma.shape[0]))
    return Sigma[None] * f[:, :, None] * f[:, None, :]


def test_per_row_loglik_equals_common_when_rows_are_equal():
    rng = np.random.default_rng(10)
    D, Sigma = data_with_covariate(rng)
    common = StructuralEIV(D, Sigma)
    rows = StructuralEIV(D, np.repeat(Sigma[None], len(D), axis=0))
    P = common.initial_point() + rng.normal(0, 0.2, (6, common.dim))
    np.testing.assert_allclose(rows.logpdf(P), common.logpdf(P), rtol=1e-13)
    np.testing.assert_allclose(rows.mode(), common.mode(), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("k", [1, 2])
def test_per_row_loglik_equals_scipy_per_row(k, monkeypatch):
    """Distinct correlated Sigma_i, one (k = 1: with an exact covariate) or two noisy
    regressors; batched, and in blocks of parameter vectors (a tiny block size)."""
    rng = np.random.default_rng(11 + k)
    if k == 1:
        D, Sigma = data_with_covariate(rng, n=40)
    else:
        n = 40
        X = rng.normal(size=(n, 2)) @ [[1.0, 0.3], [0.0, 0.8]]
        D = np.column_stack([X, np.ones(n), X @ [1.0, -0.5] + 0.2])
        D[:, [0, 1, 3]] += 0.4 * rng.normal(size=(n, 3))
        Sigma = np.zeros((4, 4))
        Sigma[np.ix_([0, 1, 3], [0, 1, 3])] = [[0.16, 0.04, 0.02], [0.04, 0.2, 0.0],
                                               [0.02, 0.0, 0.16]]  # fmt: skip
    S_rows = _rows_sigma(rng, Sigma, len(D))
    mod = StructuralEIV(D, S_rows)
    np.testing.assert_array_equal(mod.noisy_columns, np.arange(k))
    P = mod.initial_point() + rng.normal(0, 0.2, (4, mod.dim))
    for phi in P:
        assert mod.loglik(phi) == pytest.approx(_per_row_reference(mod, phi, D, S_rows),
                                                rel=1e-12)  # fmt: skip
    batched = mod.logpdf(P)
    np.testing.assert_allclose(batched, [mod.logpdf(p) for p in P], rtol=1e-13)
    from bingham_bayes.distributions import _structural

    monkeypatch.setattr(_structural, "_ROW_BLOCK", 1)  # one parameter vector per block
    np.testing.assert_allclose(mod.logpdf(P.reshape(2, 2, -1)), batched.reshape(2, 2),
                               rtol=1e-13)  # fmt: skip


def test_per_row_regressor_exact_in_some_rows():
    """A regressor without noise in some rows (but not all) stays a noisy column."""
    rng = np.random.default_rng(13)
    D, Sigma = data_with_covariate(rng, n=30)
    S_rows = _rows_sigma(rng, Sigma, 30)
    S_rows[:5, 0, :] = S_rows[:5, :, 0] = 0.0
    mod = StructuralEIV(D, S_rows)
    np.testing.assert_array_equal(mod.noisy_columns, [0])
    phi = mod.initial_point()
    assert mod.loglik(phi) == pytest.approx(_per_row_reference(mod, phi, D, S_rows), rel=1e-12)


def test_per_row_bad_input():
    rng = np.random.default_rng(14)
    D, Sigma = data_with_covariate(rng, n=30)
    S_rows = _rows_sigma(rng, Sigma, 30)
    with pytest.raises(ValueError, match=r"\(30, 4, 4\)"):
        StructuralEIV(D, S_rows[:29])
    bad = S_rows.copy()
    bad[3, 3, 3] = -0.1
    with pytest.raises(ValueError, match=r"Sigma\[3\]"):
        StructuralEIV(D, bad)
    bad = S_rows.copy()
    bad[4, 3, :] = bad[4, :, 3] = 0.0  # exact output in row 4
    with pytest.raises(ValueError, match=r"Sigma\[4\]"):
        StructuralEIV(D, bad)
    bad = S_rows.copy()
    bad[:, 0, :] = bad[:, :, 0] = 0.0  # no noisy regressor in any row
    with pytest.raises(ValueError, match="no regressor"):
        StructuralEIV(D, bad)


def test_prior_inverse_wishart_and_jacobian():
    """logprior - log IW(T) is log|dT/dphi| (finite differences) plus a constant."""
    rng = np.random.default_rng(1)
    n, k = 200, 2
    X = rng.normal(size=(n, k))
    D = np.column_stack([X, X @ [1.0, -1.0]]) + 0.3 * rng.normal(size=(n, 3))
    Psi = np.array([[2.0, 0.3], [0.3, 1.0]])
    mod = StructuralEIV(D, 0.09 * np.eye(3), hyperprior=StructuralHyperprior(T_df=5.0, T_scale=Psi))
    vals = []
    for _ in range(3):
        phi = mod.initial_point() + rng.normal(0, 0.3, mod.dim)
        T = mod.unpack(phi)["T"]
        iw = stats.invwishart(df=5.0, scale=Psi).logpdf(T)
        # Jacobian of phi[-3:] (log-Cholesky) -> (T00, T10, T11) by central differences
        J = np.empty((3, 3))
        h = float(central_step(1.0))  # log-Cholesky coordinates: unit scale (tests/_fd.py)
        for j in range(3):
            e = np.zeros(mod.dim)
            e[-3 + j] = h
            Tp, Tm = mod.unpack(phi + e)["T"], mod.unpack(phi - e)["T"]
            dT = (Tp - Tm) / (2 * h)
            J[:, j] = [dT[0, 0], dT[1, 0], dT[1, 1]]
        vals.append(mod.logprior(phi) - iw - np.log(abs(np.linalg.det(J))))
    np.testing.assert_allclose(vals, vals[0], rtol=0, atol=1e-7)


def test_sampler_matches_gauss_hermite_quadrature():
    """m = 1 (x noisy, no intercept): theta, mu, log sd of T; quadrature of the same
    density on a 40^3 Gauss-Hermite grid in coordinates whitened at the mode (the 30^3
    grid agrees to 1e-8)."""
    rng = np.random.default_rng(2)
    n = 150
    xi = 1.0 + rng.normal(size=n)
    D = np.column_stack([xi, 0.8 * xi]) + rng.normal(size=(n, 2)) * [0.6, 0.5]
    mod = StructuralEIV(D, np.diag([0.36, 0.25]))
    x0 = mod.mode()
    L = np.linalg.cholesky(np.linalg.inv(-mod.hessian(x0)))

    def moments(k):
        u1, w1 = np.polynomial.hermite_e.hermegauss(k)
        U = np.stack(np.meshgrid(u1, u1, u1, indexing="ij"), -1).reshape(-1, 3)
        W = np.prod(np.stack(np.meshgrid(w1, w1, w1, indexing="ij"), -1).reshape(-1, 3), 1)
        phi = x0 + U @ L.T
        lw = mod.logpdf(phi) + 0.5 * np.sum(U * U, 1) + np.log(W)
        p = np.exp(lw - lw.max())
        p /= p.sum()
        th = phi[:, 0]
        mean = p @ th
        return mean, np.sqrt(p @ (th - mean) ** 2)

    m40, s40 = moments(40)
    m30, s30 = moments(30)
    assert abs(m40 - m30) < 1e-8 and abs(s40 - s30) < 1e-8
    import arviz as az

    idata = mod.sample(draws=4000, chains=4, rng=3)
    th = idata.posterior["theta"].values[..., 0]  # (chain, draw)
    mean, sd = th.mean(), th.std()
    mcse_mean = sd / np.sqrt(float(az.ess(th)))
    dev2 = (th - mean) ** 2  # delta method for the sd, ESS of the squared deviations
    mcse_sd = np.sqrt(dev2.var() / float(az.ess(dev2))) / (2 * sd)
    assert abs(mean - m40) < 5 * mcse_mean
    assert abs(sd - s40) < 5 * mcse_sd
    assert idata.attrs["acceptance_rate"] > 0.5


def test_per_row_sampler_matches_gauss_hermite_quadrature():
    """As above with per-row noise variances (uniform 0.5-1.5 sd factors)."""
    rng = np.random.default_rng(9)
    n = 120
    xi = 1.0 + rng.normal(size=n)
    sd = np.column_stack([0.6 * rng.uniform(0.5, 1.5, n), 0.5 * rng.uniform(0.5, 1.5, n)])
    D = np.column_stack([xi, 0.8 * xi]) + rng.normal(size=(n, 2)) * sd
    S_rows = np.zeros((n, 2, 2))
    S_rows[:, 0, 0], S_rows[:, 1, 1] = sd[:, 0] ** 2, sd[:, 1] ** 2
    mod = StructuralEIV(D, S_rows)
    x0 = mod.mode()
    g = mod._grad(x0)
    assert np.max(np.abs(g)) < 1e-3  # a stationary point (FD gradient)
    L = np.linalg.cholesky(np.linalg.inv(-mod.hessian(x0)))
    u1, w1 = np.polynomial.hermite_e.hermegauss(30)
    U = np.stack(np.meshgrid(u1, u1, u1, indexing="ij"), -1).reshape(-1, 3)
    W = np.prod(np.stack(np.meshgrid(w1, w1, w1, indexing="ij"), -1).reshape(-1, 3), 1)
    phi = x0 + U @ L.T
    lw = mod.logpdf(phi) + 0.5 * np.sum(U * U, 1) + np.log(W)
    p = np.exp(lw - lw.max())
    p /= p.sum()
    m30 = p @ phi[:, 0]
    s30 = np.sqrt(p @ (phi[:, 0] - m30) ** 2)
    import arviz as az

    idata = mod.sample(draws=4000, chains=4, rng=3)
    th = idata.posterior["theta"].values[..., 0]
    mean, sd_ = th.mean(), th.std()
    mcse_mean = sd_ / np.sqrt(float(az.ess(th)))
    dev2 = (th - mean) ** 2
    mcse_sd = np.sqrt(dev2.var() / float(az.ess(dev2))) / (2 * sd_)
    assert abs(mean - m30) < 5 * mcse_mean
    assert abs(sd_ - s30) < 5 * mcse_sd
    assert idata.attrs["acceptance_rate"] > 0.5


def test_inference_data_shapes_and_reproducibility():
    rng = np.random.default_rng(4)
    D, Sigma = data_with_covariate(rng)
    a = structural_posterior(D, Sigma, draws=50, chains=2, warmup=10, rng=7)
    b = structural_posterior(D, Sigma, draws=50, chains=2, warmup=10, rng=7)
    assert a.posterior["theta"].shape == (2, 50, 3)
    assert a.posterior["Gamma"].shape == (2, 50, 2, 1)
    assert a.posterior["T"].shape == (2, 50, 1, 1)
    assert a.sample_stats["lp"].shape == (2, 50)
    np.testing.assert_array_equal(a.posterior["theta"].values, b.posterior["theta"].values)
    # a Normal prior on theta enters the density
    prior = Normal([1.0, 0.0, 0.0], np.eye(3))
    mod0, mod1 = StructuralEIV(D, Sigma), StructuralEIV(D, Sigma, prior=prior)
    x = mod0.initial_point()
    assert mod1.logpdf(x) - mod0.logpdf(x) == pytest.approx(prior.logpdf(x[:3]))


def test_bad_input():
    rng = np.random.default_rng(5)
    D, Sigma = data_with_covariate(rng)
    with pytest.raises(ValueError, match="Sigma"):
        StructuralEIV(D, np.eye(3))
    with pytest.raises(ValueError, match="output"):
        StructuralEIV(D, np.diag([0.36, 0.0, 0.0, 0.0]))
    with pytest.raises(ValueError, match="no regressor"):
        StructuralEIV(D, np.diag([0.0, 0.0, 0.0, 0.1]))
    S2 = np.full((4, 4), 0.1)
    S2[1, :] = S2[:, 1] = S2[2, :] = S2[:, 2] = 0.0
    with pytest.raises(ValueError, match="singular"):
        StructuralEIV(D, S2)  # x and y noise perfectly correlated
    with pytest.raises(ValueError, match="positive semi-definite"):
        StructuralEIV(D, np.diag([0.36, 0.0, 0.0, -0.1]))
    D2 = D.copy()
    D2[:, 1] = 2.0 * D2[:, 2]
    with pytest.raises(ValueError, match="linearly dependent"):
        StructuralEIV(D2, Sigma)
    with pytest.raises(TypeError, match="prior"):
        StructuralEIV(D, Sigma, prior=np.zeros(3))
    with pytest.raises(TypeError, match="hyperprior"):
        StructuralEIV(D, Sigma, hyperprior={"T_df": 3})
    with pytest.raises(ValueError, match="T_df"):
        StructuralEIV(D, Sigma, hyperprior=StructuralHyperprior(T_df=-1.0))
    with pytest.raises(ValueError, match="T_scale"):
        StructuralEIV(D, Sigma, hyperprior=StructuralHyperprior(T_scale=np.eye(2)))
    with pytest.raises(ValueError, match="rows"):
        StructuralEIV(D[:4], Sigma)
    with pytest.raises(TypeError, match="draws"):
        StructuralEIV(D, Sigma).sample(draws=10.5)
    with pytest.raises(ValueError, match="D"):
        StructuralEIV(np.full((10, 4), np.nan), Sigma)


def test_warns_when_the_proposal_is_poor(monkeypatch):
    """A proposal that misses the posterior shows as a low acceptance rate."""
    from bingham_bayes.distributions import _structural

    rng = np.random.default_rng(6)
    D, Sigma = data_with_covariate(rng)
    mod = StructuralEIV(D, Sigma)
    monkeypatch.setattr(mod, "mode", lambda x0=None: mod.initial_point() + 3.0)
    monkeypatch.setattr(_structural, "PROPOSAL_DF", 50.0)
    with pytest.warns(StructuralSamplerWarning):
        mod.sample(draws=200, chains=2, pilot=100, rng=0)


@pytest.mark.slow
@pytest.mark.parametrize("noise", ["common", "rows"])
def test_simulation_based_calibration(noise):
    """theta, Gamma, T from proper priors; data; 99 thinned posterior draws; ranks.
    ``rows``: per-row noise variances (0.5-1.5 times the common ones, fixed)."""
    rng = np.random.default_rng(7 if noise == "common" else 17)
    sims, L, n = 200, 99, 60
    prior = Normal([1.0, 0.0], 0.5**2 * np.eye(2))
    hp = StructuralHyperprior(T_df=4.0, T_scale=np.array([[3.0]]), Gamma_sd=1.0)
    Sigma = np.diag([0.5, 0.0, 0.5])
    scale = np.ones((n, 3)) if noise == "common" else rng.uniform(0.5, 1.5, (n, 3)) ** 2
    S_rows = Sigma[None] * scale[:, :, None]  # diagonal: the rows' variances
    ranks = np.empty((sims, 2), dtype=int)
    for s in range(sims):
        th = prior.sample(rng=rng)
        mu = rng.normal(0.0, 1.0)
        T = stats.invwishart(df=4.0, scale=3.0).rvs(random_state=rng)
        xi = mu + np.sqrt(T) * rng.normal(size=n)
        D = np.column_stack([xi, np.ones(n), th[0] * xi + th[1]])
        D[:, [0, 2]] += np.sqrt(0.5 * scale[:, [0, 2]]) * rng.normal(size=(n, 2))
        idata = structural_posterior(
            D, Sigma if noise == "common" else S_rows, prior=prior, hyperprior=hp,
            draws=250, chains=4, warmup=50, rng=rng,
        )
        x = idata.posterior["theta"].values.reshape(-1, 2)
        x = x[np.round(np.linspace(0, len(x) - 1, L)).astype(int)]
        ranks[s] = np.sum(x < th, axis=0)
    for j in range(2):
        counts = np.bincount(ranks[:, j] * 10 // (L + 1), minlength=10)
        assert stats.chisquare(counts).pvalue > 1e-3, counts
