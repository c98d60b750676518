"""Tests of bingham_bayes.approx.vb1d: closed-form 1-D Gaussian VB for the TLS posterior.

Every closed form is checked against an independent computation: mpmath or scipy
quadrature of the defining integrals, finite differences, torch autograd through
Weideman's approximation, and a brute-force minimisation of the quadrature KL.
"""

from __future__ import annotations

import math
import warnings

import mpmath
import numpy as np
import pytest
import torch
from scipy import integrate, optimize, special

from bingham_bayes.approx.vb1d import (
    VBConvergenceWarning,
    elbo_1d,
    elbo_1d_grad,
    elbo_1d_torch,
    fit_vb_1d,
    gaussian_rational_expectations,
    log_posterior_1d,
)
from bingham_bayes.distributions import _vb1d as vb1d


def _problem(n: int, theta: float, noise_var: float, prior_mean: float, prior_var: float, seed):
    """S = D'D from y = theta x with both columns noisy (x ~ N(0, 1))."""
    rng = np.random.default_rng(seed)
    xb = rng.normal(size=n)
    d = np.column_stack([xb, theta * xb]) + rng.normal(scale=math.sqrt(noise_var), size=(n, 2))
    return {"S": d.T @ d, "noise_var": noise_var, "prior_mean": prior_mean, "prior_var": prior_var}


# Thesis Fig. 6.1 setting (N = 50, noise 0.5) with theta = 1.8: a skewed posterior.
SKEWED = _problem(50, 1.8, 0.5, 0.0, 4.0, seed=1)
# Concentrated posterior.
LARGE_N = _problem(2000, 1.8, 0.5, 0.0, 4.0, seed=2)
# Negative slope, prior in conflict with the data.
CONFLICT = _problem(30, -0.7, 0.3, 2.0, 1.0, seed=3)
PROBLEMS = {"skewed": SKEWED, "large_n": LARGE_N, "conflict": CONFLICT}


def _log_p(theta, kw):
    """Unnormalised log posterior written out directly from the sums (not via Omega)."""
    s, s2 = kw["S"], kw["noise_var"]
    # t'St = theta^2 S11 - 2 theta S12 + S22 = sum_i (y_i - theta x_i)^2
    rss = theta**2 * s[0, 0] - 2.0 * theta * s[0, 1] + s[1, 1]
    return (
        -rss / (2.0 * s2 * (1.0 + theta**2))
        - (theta - kw["prior_mean"]) ** 2 / (2.0 * kw["prior_var"])
        - 0.5 * math.log(2.0 * math.pi * kw["prior_var"])
    )


def _log_z(kw) -> float:
    """log of the integral of exp(_log_p) by adaptive quadrature around the mode."""
    grid = np.linspace(-50, 50, 200_001)
    mode = float(grid[np.argmax(_log_p(grid, kw))])
    shift = float(_log_p(mode, kw))
    pieces = [-np.inf, mode - 1.0, mode, mode + 1.0, np.inf]
    val = sum(
        integrate.quad(lambda t: math.exp(_log_p(t, kw) - shift), a, b, epsabs=0, epsrel=1e-13)[0]
        for a, b in zip(pieces[:-1], pieces[1:], strict=True)
    )
    return shift + math.log(val)


def _kl_quad(mu: np.ndarray, sigma: np.ndarray, kw, log_z: float) -> np.ndarray:
    """KL(q || p) by vector quadrature in standardised u = (theta - mu) / sigma."""
    mu, sigma = np.broadcast_arrays(np.asarray(mu, float), np.asarray(sigma, float))

    def integrand(u: float) -> np.ndarray:
        log_phi = -0.5 * u * u - 0.5 * math.log(2.0 * math.pi)
        log_q = log_phi - np.log(sigma)
        return math.exp(log_phi) * (log_q - _log_p(mu + sigma * u, kw))

    val, _ = integrate.quad_vec(integrand, -14.0, 14.0, epsabs=1e-13, epsrel=1e-12)
    return val + log_z


# ---------------------------------------------------------- expectations


def _mp_gauss_expect(h, mu: float, sigma: float) -> float:
    with mpmath.workdps(30):
        m, s = mpmath.mpf(mu), mpmath.mpf(sigma)
        lo, hi = m - 40 * s, m + 40 * s
        pts = sorted({lo, hi, *[mpmath.mpf(p) for p in (-1, 0, 1) if lo < p < hi], m})

        def f(t):
            return (
                mpmath.exp(-((t - m) ** 2) / (2 * s * s)) / (s * mpmath.sqrt(2 * mpmath.pi)) * h(t)
            )

        return float(mpmath.quad(f, pts))


@pytest.mark.parametrize(
    ("mu", "sigma"),
    [(0.0, 1.0), (1.8, 0.3), (-2.5, 0.05), (30.0, 0.01), (0.0, 100.0), (5.0, 3.0), (0.1, 1e-4)],
)
def test_expectations_vs_mpmath_quadrature(mu: float, sigma: float) -> None:
    e1, e_t, e_t2 = gaussian_rational_expectations(mu, sigma)
    r1 = _mp_gauss_expect(lambda t: 1 / (1 + t * t), mu, sigma)
    rt = _mp_gauss_expect(lambda t: t / (1 + t * t), mu, sigma)
    rt2 = _mp_gauss_expect(lambda t: t * t / (1 + t * t), mu, sigma)
    assert e1 == pytest.approx(r1, rel=1e-12, abs=1e-16)
    assert e_t == pytest.approx(rt, rel=1e-11, abs=1e-15)
    assert e_t2 == pytest.approx(rt2, rel=1e-11, abs=1e-15)


def test_expectations_point_mass_limit_and_broadcast() -> None:
    mu = np.array([-3.0, 0.0, 0.5, 7.0])
    e1, e_t, e_t2 = gaussian_rational_expectations(mu, 1e-7)
    np.testing.assert_allclose(e1, 1 / (1 + mu**2), rtol=1e-12)
    np.testing.assert_allclose(e_t, mu / (1 + mu**2), rtol=1e-12, atol=1e-18)
    # e_theta2 = 1 - e1 is accurate in absolute terms (about eps): at mu = 0 the value is
    # sigma^2 = 1e-14 (second-order delta method: h(mu) + sigma^2 h''(mu) / 2).
    h2 = -(6 * mu**2 - 2) / (1 + mu**2) ** 3
    np.testing.assert_allclose(e_t2, mu**2 / (1 + mu**2) + 0.5e-14 * h2, rtol=1e-12, atol=1e-15)
    assert np.shape(gaussian_rational_expectations(mu[:, None], np.ones(3))[0]) == (4, 3)


# ------------------------------------------------------------------ ELBO


def test_log_posterior_matches_sum_form() -> None:
    rng = np.random.default_rng(5)
    x = rng.normal(size=20)
    y = 1.3 * x + rng.normal(size=20)
    d = np.column_stack([x, y])
    theta = np.linspace(-4, 4, 9)
    direct = np.array([-np.sum((y - t * x) ** 2) / (2 * 0.7 * (1 + t * t)) for t in theta]) + (
        -((theta - 0.5) ** 2) / (2 * 2.0) - 0.5 * math.log(2 * math.pi * 2.0)
    )
    got = log_posterior_1d(theta, S=d.T @ d, noise_var=0.7, prior_mean=0.5, prior_var=2.0)
    np.testing.assert_allclose(got, direct, rtol=1e-13)


@pytest.mark.parametrize("name", list(PROBLEMS))
@pytest.mark.parametrize(("dmu", "fsig"), [(0.0, 1.0), (0.7, 0.4), (-1.5, 3.0)])
def test_elbo_vs_quadrature(name: str, dmu: float, fsig: float) -> None:
    kw = PROBLEMS[name]
    mu0, sig0 = fit_vb_1d(**kw)
    mu, sigma = mu0 + dmu * sig0, fsig * sig0

    def q(t: float) -> float:
        return math.exp(-((t - mu) ** 2) / (2 * sigma**2)) / (sigma * math.sqrt(2 * math.pi))

    lo, hi = mu - 40 * sigma, mu + 40 * sigma
    e_logp = integrate.quad(
        lambda t: q(t) * _log_p(t, kw), lo, hi, points=[mu], epsabs=0, epsrel=1e-13, limit=200
    )[0]
    entropy = integrate.quad(
        lambda t: -q(t) * math.log(q(t)) if q(t) > 0 else 0.0,
        lo,
        hi,
        points=[mu],
        epsabs=0,
        epsrel=1e-13,
        limit=200,
    )[0]
    ref = e_logp + entropy
    assert elbo_1d(mu, sigma, **kw) == pytest.approx(ref, rel=1e-10, abs=1e-10)


def test_elbo_is_log_evidence_minus_kl() -> None:
    kw = SKEWED
    log_z = _log_z(kw)
    mu = np.array([1.0, 2.0, 2.3, 3.0])
    sigma = np.array([0.1, 0.3, 0.3, 1.0])
    kl = _kl_quad(mu, sigma, kw, log_z)
    np.testing.assert_allclose(elbo_1d(mu, sigma, **kw), log_z - kl, rtol=0, atol=1e-9)
    assert np.all(kl > 0)


def _thesis_5_33(mu, sigma, kw, *, abc, b_coef):
    """Thesis eq. (5.33) as printed, with the b-term coefficient as a parameter."""
    a, b, c = abc
    w = special.wofz((1j - mu) / (sigma * math.sqrt(2)))
    k = math.sqrt(math.pi) / math.sqrt(2 * sigma**2)
    return -0.5 * (
        (sigma**2 + (mu - kw["prior_mean"]) ** 2) / kw["prior_var"]
        - math.log(sigma**2 * 2 * math.pi * math.e / math.exp(a))
        + k * ((c - a) * w.real + b_coef * b * w.imag)
    )


def test_thesis_eq_5_33_differences() -> None:
    kw = SKEWED
    s, s2 = kw["S"], kw["noise_var"]
    omega = -s / (2 * s2)
    mu, sigma = 2.1, 0.35

    def q(t: float) -> float:
        return math.exp(-((t - mu) ** 2) / (2 * sigma**2)) / (sigma * math.sqrt(2 * math.pi))

    lo, hi = mu - 40 * sigma, mu + 40 * sigma
    e_logp = integrate.quad(
        lambda t: q(t) * _log_p(t, kw), lo, hi, points=[mu], epsabs=0, epsrel=1e-13, limit=200
    )[0]
    # Quadrature ELBO without the prior's constant, which (5.33) drops.
    ref = (
        e_logp
        + 0.5 * math.log(2 * math.pi * math.e * sigma**2)
        + 0.5 * math.log(2 * math.pi * kw["prior_var"])
    )
    ddn = s / s2  # D'D / sigma_n^2 = -2 Omega
    corrected = _thesis_5_33(mu, sigma, kw, abc=(ddn[0, 0], ddn[0, 1], ddn[1, 1]), b_coef=2.0)
    assert corrected == pytest.approx(ref, rel=1e-11)
    # As printed (-bL) it is wrong with either reading of a, b, c.
    printed = _thesis_5_33(mu, sigma, kw, abc=(ddn[0, 0], ddn[0, 1], ddn[1, 1]), b_coef=-1.0)
    literal = _thesis_5_33(mu, sigma, kw, abc=(omega[0, 0], omega[0, 1], omega[1, 1]), b_coef=-1.0)
    assert abs(printed - ref) > 1.0
    assert abs(literal - ref) > 1.0
    # And the package's ELBO is the corrected form minus the prior constant.
    assert elbo_1d(mu, sigma, **kw) == pytest.approx(
        corrected - 0.5 * math.log(2 * math.pi * kw["prior_var"]), rel=1e-12
    )


def test_no_data_gives_the_prior() -> None:
    kw = {"S": np.zeros((2, 2)), "noise_var": 1.0, "prior_mean": 0.7, "prior_var": 2.5}
    # Omega = 0: p is the normalised prior, KL(prior || p) = 0 and log Z = 0.
    assert elbo_1d(0.7, math.sqrt(2.5), **kw) == pytest.approx(0.0, abs=1e-14)
    mu, sigma = fit_vb_1d(**kw)
    assert mu == pytest.approx(0.7, abs=1e-9)
    assert sigma == pytest.approx(math.sqrt(2.5), rel=1e-9)


def test_elbo_batched_equals_elementwise() -> None:
    mu = np.linspace(1.0, 3.0, 5)[:, None]
    sigma = np.array([0.1, 0.5, 2.0])
    batched = elbo_1d(mu, sigma, **SKEWED)
    assert batched.shape == (5, 3)
    single = [[elbo_1d(float(m), float(s), **SKEWED) for s in sigma] for m in mu[:, 0]]
    np.testing.assert_allclose(batched, single, rtol=1e-15)


# -------------------------------------------------------------- gradient


@pytest.mark.parametrize("name", list(PROBLEMS))
@pytest.mark.parametrize(("dmu", "fsig"), [(0.0, 1.0), (0.9, 0.5), (-2.0, 2.5)])
def test_grad_vs_finite_differences(name: str, dmu: float, fsig: float) -> None:
    kw = PROBLEMS[name]
    mu0, sig0 = fit_vb_1d(**kw)
    mu, sigma = mu0 + dmu * sig0, fsig * sig0
    g_mu, g_sigma = elbo_1d_grad(mu, sigma, **kw)
    h = 1e-4 * sigma

    # Fourth-order central differences.
    def fd(f):
        return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)

    fd_mu = fd(lambda e: elbo_1d(mu + e, sigma, **kw))
    fd_sigma = fd(lambda e: elbo_1d(mu, sigma + e, **kw))
    # Round-off of the ELBO values (about eps * |ELBO|) divided by h.
    tol = 1e-9 * max(1.0, abs(elbo_1d(mu, sigma, **kw))) / sigma
    assert g_mu == pytest.approx(fd_mu, abs=tol)
    assert g_sigma == pytest.approx(fd_sigma, abs=tol)


@pytest.mark.parametrize("name", list(PROBLEMS))
def test_grad_vs_torch_autograd(name: str) -> None:
    kw = PROBLEMS[name]
    mu0, sig0 = fit_vb_1d(**kw)
    mus = mu0 + sig0 * np.array([-2.0, 0.0, 0.3, 1.5])
    sigmas = sig0 * np.array([0.5, 1.0, 1.7, 3.0])
    mu_t = torch.tensor(mus, dtype=torch.float64, requires_grad=True)
    sigma_t = torch.tensor(sigmas, dtype=torch.float64, requires_grad=True)
    elbo_1d_torch(mu_t, sigma_t, **kw).sum().backward()
    g_mu, g_sigma = elbo_1d_grad(mus, sigmas, **kw)
    # The analytic gradient's w'(z) = 2i/sqrt(pi) - 2zw cancels for large |z|: its
    # round-off scales with |Omega| / sigma^2, which bounds the comparison.
    omega = np.abs(kw["S"]).max() / (2 * kw["noise_var"])
    tol = 1e-11 * omega / sigmas**2 + 1e-10
    assert np.all(np.abs(mu_t.grad.numpy() - g_mu) <= tol)
    assert np.all(np.abs(sigma_t.grad.numpy() - g_sigma) <= tol)


def test_torch_elbo_matches_scipy_elbo_on_a_grid() -> None:
    mu = np.linspace(-30.0, 30.0, 61)[:, None]
    sigma = np.logspace(-3, 2, 41)[None, :]
    for kw in PROBLEMS.values():
        ref = elbo_1d(mu, sigma, **kw)
        got = elbo_1d_torch(torch.tensor(mu), torch.tensor(sigma), **kw).numpy()
        omega = np.abs(kw["S"]).max() / (2 * kw["noise_var"])
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * omega)


# ---------------------------------------------------------------- optimum


@pytest.mark.parametrize("name", ["skewed", "conflict"])
def test_fit_minimises_kl_vs_brute_force(name: str) -> None:
    kw = PROBLEMS[name]
    log_z = _log_z(kw)
    mu_hat, sigma_hat = fit_vb_1d(**kw)

    # Posterior moments by quadrature, to place a brute-force grid independently.
    def moment(k: int) -> float:
        return integrate.quad(
            lambda t: t**k * math.exp(_log_p(t, kw) - log_z), -np.inf, np.inf, epsrel=1e-12
        )[0]

    m1 = moment(1)
    sd = math.sqrt(moment(2) - m1**2)
    mus = m1 + sd * np.linspace(-1.0, 1.0, 41)
    sigmas = sd * np.linspace(0.5, 1.5, 41)
    kl = _kl_quad(mus[:, None], sigmas[None, :], kw, log_z)
    i, j = np.unravel_index(np.argmin(kl), kl.shape)
    # The grid minimiser is within one grid step of the fitted optimum ...
    assert abs(mus[i] - mu_hat) <= mus[1] - mus[0]
    assert abs(sigmas[j] - sigma_hat) <= sigmas[1] - sigmas[0]
    # ... which beats every grid point.
    kl_hat = float(_kl_quad(mu_hat, sigma_hat, kw, log_z))
    assert kl_hat <= kl.min() + 1e-12
    # A brute-force polish of the quadrature KL (no closed form) lands on the same point.
    res = optimize.minimize(
        lambda x: float(_kl_quad(x[0], math.exp(x[1]), kw, log_z)),
        [mus[i], math.log(sigmas[j])],
        method="Nelder-Mead",
        options={"xatol": 1e-7, "fatol": 1e-14, "maxiter": 2000},
    )
    assert res.x[0] == pytest.approx(mu_hat, abs=1e-5 * sd)
    assert math.exp(res.x[1]) == pytest.approx(sigma_hat, rel=1e-5)


def test_fit_stationary_and_positive() -> None:
    for kw in PROBLEMS.values():
        mu, sigma = fit_vb_1d(**kw)
        assert sigma > 0
        g_mu, g_sigma = elbo_1d_grad(mu, sigma, **kw)
        # Stationary to the round-off of the gradient (scale |Omega| / sigma).
        omega = np.abs(kw["S"]).max() / (2 * kw["noise_var"])
        assert abs(g_mu) * sigma < 1e-10 * omega + 1e-8
        assert abs(g_sigma) * sigma < 1e-10 * omega + 1e-8


def test_vb_mean_moves_toward_heavy_side_and_beats_laplace() -> None:
    kw = SKEWED
    log_z = _log_z(kw)
    mode = optimize.minimize_scalar(lambda t: -_log_p(t, kw), bracket=(1.0, 2.0, 4.0)).x
    h = 1e-4
    curv = (_log_p(mode + h, kw) - 2 * _log_p(mode, kw) + _log_p(mode - h, kw)) / h**2
    sd_laplace = 1.0 / math.sqrt(-curv)
    mean = integrate.quad(lambda t: t * math.exp(_log_p(t, kw) - log_z), -np.inf, np.inf)[0]
    mu, sigma = fit_vb_1d(**kw)
    assert abs(mean - mode) > 0.05  # the posterior is visibly skewed
    assert np.sign(mu - mode) == np.sign(mean - mode)
    kl_vb = float(_kl_quad(mu, sigma, kw, log_z))
    kl_laplace = float(_kl_quad(mode, sd_laplace, kw, log_z))
    assert kl_vb < kl_laplace


def test_fit_warns_when_not_converged(monkeypatch: pytest.MonkeyPatch) -> None:
    # Make the tolerance unreachable: zero requested, zero round-off allowance.
    monkeypatch.setattr(vb1d, "_grad_roundoff", lambda *args: 0.0)
    with pytest.warns(VBConvergenceWarning, match="gradient norm"):
        fit_vb_1d(**SKEWED, gtol=0.0, maxiter=2)


def test_fit_does_not_warn_on_regular_problems() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", VBConvergenceWarning)
        for kw in PROBLEMS.values():
            fit_vb_1d(**kw)


# -------------------------------------------------------------- bad input

GOOD = {"S": SKEWED["S"], "noise_var": 0.5, "prior_mean": 0.0, "prior_var": 4.0}
BAD_OPTIONS = [
    ("S", np.eye(3)),
    ("S", np.array([[1.0, 2.0], [0.0, 1.0]])),
    ("S", np.array([[1.0, 2.0], [2.0, 1.0]])),  # eigenvalue -1
    ("S", np.array([[np.nan, 0.0], [0.0, 1.0]])),
    ("S", np.ones(2)),
    ("noise_var", 0.0),
    ("noise_var", -1.0),
    ("noise_var", np.inf),
    ("noise_var", np.nan),
    ("prior_var", 0.0),
    ("prior_var", np.nan),
    ("prior_mean", np.inf),
]


@pytest.mark.parametrize(("arg", "value"), BAD_OPTIONS)
def test_bad_options_raise_naming_the_argument(arg: str, value) -> None:
    kw = {**GOOD, arg: value}
    with pytest.raises(ValueError, match=f"`{arg}`"):
        elbo_1d(1.0, 0.5, **kw)
    with pytest.raises(ValueError, match=f"`{arg}`"):
        elbo_1d_grad(1.0, 0.5, **kw)
    with pytest.raises(ValueError, match=f"`{arg}`"):
        elbo_1d_torch(torch.tensor(1.0), torch.tensor(0.5), **kw)
    with pytest.raises(ValueError, match=f"`{arg}`"):
        fit_vb_1d(**kw)
    with pytest.raises(ValueError, match=f"`{arg}`"):
        log_posterior_1d(1.0, **kw)


@pytest.mark.parametrize(
    ("mu", "sigma", "arg"),
    [
        (1.0, 0.0, "sigma"),
        (1.0, -0.3, "sigma"),
        (1.0, np.nan, "sigma"),
        (1.0, np.inf, "sigma"),
        (np.inf, 1.0, "mu"),
        (np.nan, 1.0, "mu"),
        (np.zeros(3), np.ones(2), "mu"),
    ],
)
def test_bad_mu_sigma_raise_naming_the_argument(mu, sigma, arg: str) -> None:
    with pytest.raises(ValueError, match=f"`{arg}`"):
        elbo_1d(mu, sigma, **GOOD)
    with pytest.raises(ValueError, match=f"`{arg}`"):
        elbo_1d_grad(mu, sigma, **GOOD)
    with pytest.raises(ValueError, match=f"`{arg}`"):
        gaussian_rational_expectations(mu, sigma)
    with pytest.raises(ValueError, match=f"`{arg}`"):
        elbo_1d_torch(torch.as_tensor(mu), torch.as_tensor(sigma), **GOOD)
