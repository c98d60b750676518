"""``BGTLSPosterior`` against independent computations.

* MAP vs ``tls`` / ``gtls`` and ``scipy.optimize`` on the log kernel written out here;
* Laplace precision vs central finite differences of ``-log_kernel`` and vs torch
  autograd of the kernel re-implemented from the raw data in torch;
* the angular form: kernel identity, quadrature of the induced theta-density, and
  Monte Carlo moments of the exact Bingham samples mapped back to theta.

Random tests use fixed-seed generators; Monte Carlo tolerances are 5 standard errors.
"""

import importlib
import warnings

import numpy as np
import pytest
import torch
from scipy import integrate, optimize

from bingham_bayes.approx.eiv import eiv_normal
from bingham_bayes.distributions.bgtls import BGTLSPosterior, conjugate_prior, simulate_eiv
from bingham_bayes.distributions.bingham import Bingham
from bingham_bayes.distributions.normal import Normal
from tests._fd import second_rtol, second_step

# the module (``bingham_bayes.tls`` may be re-exported as the function of that name)
T = importlib.import_module("bingham_bayes.tls")

SIGMA_63 = np.array([[2.0, 0.3], [0.3, 0.7]])  # thesis Sec. 6.3, Sigma_1


def _spd(rng, n, scale=0.2):
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T / n + 0.2 * np.eye(n))


def _post(seed=0, m=2, N=200, Sigma=None, **kw):
    rng = np.random.default_rng(seed)
    theta = rng.normal(size=m) * 2
    S = _spd(rng, m + 1) if Sigma is None else Sigma
    D = simulate_eiv(theta, N, Sigma=S, x_cov=3 * np.eye(m), rng=rng)
    return D, S, BGTLSPosterior.from_data(D, S, **kw)


def _torch_log_kernel(D, S, Phi=None, w=None, prior=None):
    """-1/2 sum w_i (d_i't)^2 / t'S_i t (+ t'Phi t / t'S t) (+ log N prior), in torch."""
    Dt = torch.tensor(D)
    St = torch.tensor(S)
    wt = torch.ones(D.shape[0], dtype=torch.float64) if w is None else torch.tensor(w)

    def f(th):
        t = torch.cat([th, -torch.ones(1, dtype=torch.float64)])
        r = Dt @ t
        if St.dim() == 2:
            s = t @ St @ t
            out = -0.5 * torch.sum(wt * r * r) / s
            if Phi is not None:
                out = out + t @ torch.tensor(Phi) @ t / s
        else:
            s = torch.einsum("i,nij,j->n", t, St, t)
            out = -0.5 * torch.sum(wt * r * r / s)
        if prior is not None:
            mu = torch.tensor(prior.mean)
            P = torch.tensor(prior.precision)
            out = out - 0.5 * (th - mu) @ P @ (th - mu)
        return out

    return f


def _torch_hess(f, theta):
    return torch.autograd.functional.hessian(f, torch.tensor(theta)).numpy()


def _fd_hess(fun, x, scale):
    """Central second differences, steps from the error model (tests/_fd.py)."""
    m = x.size
    h = second_step(scale, abs(fun(x)))
    H = np.empty((m, m))
    E = np.diag(h)
    for i in range(m):
        for j in range(m):
            H[i, j] = (
                fun(x + E[i] + E[j])
                - fun(x + E[i] - E[j])
                - fun(x - E[i] + E[j])
                + fun(x - E[i] - E[j])
            ) / (4 * h[i] * h[j])
    return H


# ------------------------------------------------------------------------- MAP
@pytest.mark.parametrize("m", [1, 2, 4])
def test_map_equals_gtls(m):
    D, S, p = _post(seed=m, m=m)
    np.testing.assert_allclose(p.map(), T.gtls(D, S), rtol=1e-10)
    np.testing.assert_allclose(p.map(), T.gtls(D, S, method="gleser"), rtol=1e-9)


def test_map_equals_tls_for_scaled_identity():
    D, S, p = _post(seed=3, m=3, Sigma=0.4 * np.eye(4))
    np.testing.assert_allclose(p.map(), T.tls(D), rtol=1e-10)


def test_map_ls_special_case_and_proper():
    S = np.diag([0.0, 0.0, 0.5])
    D, _, p = _post(seed=4, m=2, Sigma=S)
    ref = np.linalg.lstsq(D[:, :-1], D[:, -1], rcond=None)[0]
    np.testing.assert_allclose(p.map(), ref, rtol=1e-10)
    assert p.is_proper
    # LS: kernel is Gaussian with precision X'X / sigma_y^2
    np.testing.assert_allclose(p.laplace().precision, D[:, :-1].T @ D[:, :-1] / 0.5, rtol=1e-10)


# ------------------------------------------------------------------------- kernel
def test_log_kernel_formula_and_vectorised():
    D, S, p = _post(seed=5, m=2, N=50)
    th = np.random.default_rng(0).normal(size=(4, 3, 2))
    got = p.log_kernel(th)
    assert got.shape == (4, 3)
    t = np.concatenate([th, -np.ones((4, 3, 1))], axis=-1)
    ref = -0.5 * np.sum((t @ D.T) ** 2, axis=-1) / np.einsum("...i,ij,...j", t, S, t)
    np.testing.assert_allclose(got, ref, rtol=1e-12)
    assert np.ndim(p.log_kernel(th[0, 0])) == 0


def test_log_kernel_improper_limit():
    # m = 1: as theta -> +-inf the kernel tends to Omega_11 / Sigma_11 (no decay)
    D, S, p = _post(seed=6, m=1, N=30, Sigma=SIGMA_63)
    limit = p.Omega[0, 0] / S[0, 0]
    for big in (1e6, -1e6):
        np.testing.assert_allclose(p.log_kernel([big]), limit, rtol=1e-5)
    assert not p.is_proper
    assert p.log_kernel(p.map()) > limit


# ------------------------------------------------------------------------- Laplace
@pytest.mark.parametrize("m", [1, 2, 3])
def test_laplace_precision_vs_finite_differences_and_autograd(m):
    D, S, p = _post(seed=10 + m, m=m, N=150)
    th = p.map()
    P = p.laplace().precision
    sd = np.sqrt(np.diag(np.linalg.inv(P)))
    fd = -_fd_hess(lambda x: float(p.log_kernel(x)), th, sd)
    tol = second_rtol(abs(float(p.log_kernel(th))))
    np.testing.assert_allclose(P, fd, rtol=tol, atol=tol * np.abs(P).max())
    ag = -_torch_hess(_torch_log_kernel(D, S), th)
    np.testing.assert_allclose(P, ag, rtol=1e-9, atol=1e-12 * np.abs(P).max())
    # simplification at the MAP: 2 (f Sigma_11 - Omega_11) / b
    t = np.append(th, -1)
    f, b = t @ p.Omega @ t / (t @ S @ t), t @ S @ t
    np.testing.assert_allclose(P, 2 * (f * S[:-1, :-1] - p.Omega[:-1, :-1]) / b, rtol=1e-9)


def test_precision_away_from_map_vs_autograd_and_gradient():
    D, S, p = _post(seed=20, m=3, N=80)
    rng = np.random.default_rng(1)
    f = _torch_log_kernel(D, S)
    for th in p.map() + rng.normal(size=(3, 3)):
        np.testing.assert_allclose(-p.hess_log_kernel(th), -_torch_hess(f, th), rtol=1e-9)
        g = torch.autograd.functional.jacobian(f, torch.tensor(th)).numpy()
        np.testing.assert_allclose(p.grad_log_kernel(th), g, rtol=1e-10)
    np.testing.assert_allclose(p.grad_log_kernel(p.map()), 0, atol=1e-8)


def test_thesis_eq_4_40c_as_printed_is_wrong():
    # gamma^T - gamma (printed) vs gamma + gamma^T: only the latter is the Hessian
    D, S, p = _post(seed=21, m=2, N=60)
    th = p.map() + 0.3
    t = np.append(th, -1)
    Om = p.Omega
    a, b = t @ Om @ t, t @ S @ t
    gO, gS = Om[:-1] @ t, S[:-1] @ t
    gamma = np.outer(gO, gS)
    common = 2 * Om[:-1, :-1] / b + 8 * a * np.outer(gS, gS) / b**3 - 2 * a * S[:-1, :-1] / b**2
    printed = common - 4 * (gamma.T - gamma) / b**2
    corrected = common - 4 * (gamma.T + gamma) / b**2
    H = -_torch_hess(_torch_log_kernel(D, S), th)
    np.testing.assert_allclose(-corrected, H, rtol=1e-9)
    assert np.abs(-printed - H).max() > 1e-3 * np.abs(H).max()


# ------------------------------------------------------------------------- recursion
def test_recursive_update_equals_batch():
    D, S, p = _post(seed=30, m=2, N=300)
    q = BGTLSPosterior.from_data(D[:10], S)
    for chunk in np.array_split(D[10:], 7):
        q = q.update(chunk)
    q = q.update(np.zeros((0, 3)))
    np.testing.assert_allclose(q.Omega, p.Omega, rtol=1e-12)
    assert q.n_samples == p.n_samples == 300
    np.testing.assert_allclose(q.map(), p.map(), rtol=1e-10)
    # a single 1-D row, and immutability
    r = p.update(D[0])
    assert r.n_samples == 301 and p.n_samples == 300


def test_forgetting_equals_weighted_batch():
    D, S, _ = _post(seed=31, m=2, N=120)
    lam = 0.97
    Phi = conjugate_prior(D[:5] * 0.5)
    N = D.shape[0]
    w = lam ** np.arange(N - 1, -1, -1)
    ref = lam**N * Phi - 0.5 * (D * w[:, None]).T @ D
    batch = BGTLSPosterior.from_data(D, S, prior=Phi, forgetting=lam)
    np.testing.assert_allclose(batch.Omega, ref, rtol=1e-12)
    rec = BGTLSPosterior(Phi, S, forgetting=lam)
    for d in D:
        rec = rec.update(d)
    np.testing.assert_allclose(rec.Omega, ref, rtol=1e-11)
    chunked = BGTLSPosterior(Phi, S).update(D[:50], forgetting=lam).update(D[50:], forgetting=lam)
    np.testing.assert_allclose(chunked.Omega, ref, rtol=1e-11)
    np.testing.assert_allclose(batch.effective_samples, w.sum(), rtol=1e-12)
    # the prior rows act as past data weighted lam^N
    rows = np.vstack([D[:5] * 0.5, D])
    ww = np.concatenate([np.full(5, lam**N), w])
    np.testing.assert_allclose(batch.map(), T.gtls(rows, S, weights=ww), rtol=1e-10)
    # the weighted GTLS solution is the MAP with a flat prior
    flat = BGTLSPosterior.from_data(D, S, forgetting=lam)
    np.testing.assert_allclose(flat.map(), T.gtls(D, S, weights=w), rtol=1e-10)


def test_conjugate_prior_is_past_data():
    rng = np.random.default_rng(32)
    S = _spd(rng, 3)
    past = simulate_eiv([1.0, -1.0], 40, Sigma=S, x_cov=np.eye(2), rng=rng)
    D = simulate_eiv([1.0, -1.0], 60, Sigma=S, x_cov=np.eye(2), rng=rng)
    Phi = conjugate_prior(past)
    assert np.linalg.eigvalsh(Phi).max() <= 1e-12
    a = BGTLSPosterior.from_data(D, S, prior=Phi)
    b = BGTLSPosterior.from_data(np.vstack([past, D]), S)
    np.testing.assert_allclose(a.Omega, b.Omega, rtol=1e-12)
    np.testing.assert_allclose(a.map(), b.map(), rtol=1e-10)


# ------------------------------------------------------------------------- Normal prior
def test_normal_prior_map_and_laplace():
    D, S, _ = _post(seed=40, m=2, N=40)
    prior = Normal([1.0, 0.0], [[0.5, 0.1], [0.1, 0.8]])
    p = BGTLSPosterior.from_data(D, S, prior=prior)
    assert p.is_proper
    f = _torch_log_kernel(D, S, prior=prior)

    def neg(x):
        return -float(f(torch.tensor(x)))

    ref = optimize.minimize(
        neg,
        np.zeros(2),
        method="Nelder-Mead",
        options={"xatol": 1e-11, "fatol": 1e-13, "maxiter": 10000},
    ).x
    np.testing.assert_allclose(p.map(), ref, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(p.grad_log_kernel(p.map()), 0, atol=1e-8)
    P = p.laplace().precision
    np.testing.assert_allclose(P, -_torch_hess(f, p.map()), rtol=1e-9)
    flat = BGTLSPosterior.from_data(D, S)
    np.testing.assert_allclose(P, -flat.hess_log_kernel(p.map()) + prior.precision, rtol=1e-10)
    with pytest.raises(ValueError, match="Normal prior"):
        _ = p.direction


@pytest.mark.parametrize("hetero", [False, True])
def test_normal_prior_map_is_unit_equivariant(hetero):
    # x -> A x with A = diag(1e6, 1e-3): theta -> A^-1 theta, the prior and the Laplace
    # covariance transform alike; the damped Newton search must not care about units
    D0, S0, _ = _post(seed=41, m=2, N=30)
    prior0 = Normal([1.0, -1.0], [[0.5, 0.1], [0.1, 0.8]])
    a = np.array([1e6, 1e-3])
    M = np.diag(np.append(a, 1.0))
    D, S = D0 @ M.T, M @ S0 @ M.T
    prior = Normal(prior0.mean / a, prior0.cov / np.outer(a, a))
    if hetero:
        S0, S = np.broadcast_to(S0, (30, 3, 3)), np.broadcast_to(S, (30, 3, 3))
    p0 = BGTLSPosterior.from_data(D0, S0, prior=prior0)
    p = BGTLSPosterior.from_data(D, S, prior=prior)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(p.map() * a, p0.map(), rtol=1e-9)
        np.testing.assert_allclose(p.laplace().cov * np.outer(a, a), p0.laplace().cov, rtol=1e-7)


def test_normal_prior_allows_no_data_and_updates():
    prior = Normal([1.0, 2.0], np.eye(2))
    p = BGTLSPosterior.from_data(np.zeros((0, 3)), np.eye(3), prior=prior)
    np.testing.assert_allclose(p.map(), prior.mean, atol=1e-10)
    D = simulate_eiv([1.5, 2.5], 20, Sigma=0.1 * np.eye(3), x_cov=np.eye(2), rng=0)
    q = p.update(D)
    r = BGTLSPosterior.from_data(D, np.eye(3), prior=prior)
    np.testing.assert_allclose(q.map(), r.map(), rtol=1e-9)


# ------------------------------------------------------------------------- angular form
def test_direction_is_bingham_of_whitened_omega():
    D, S, p = _post(seed=50, m=2, N=30)
    b = p.direction
    assert isinstance(b, Bingham)
    E = np.linalg.inv(np.linalg.cholesky(S).T)
    assert np.allclose(np.triu(E), E)  # upper triangular
    Ei = np.linalg.inv(E)
    np.testing.assert_allclose(Ei.T @ Ei, S, atol=1e-12)  # E^-T E^-1 = Sigma
    np.testing.assert_allclose(b.A, E.T @ p.Omega @ E, rtol=1e-12)
    th = np.random.default_rng(0).normal(size=(10, 2))
    w = p.to_direction(th)
    np.testing.assert_allclose(np.linalg.norm(w, axis=-1), 1, rtol=1e-14)
    # the kernel is the Bingham exponent of the direction
    np.testing.assert_allclose(np.einsum("ni,ij,nj->n", w, b.A, w), p.log_kernel(th), rtol=1e-11)
    np.testing.assert_allclose(p.from_direction(w), th, rtol=1e-11)
    np.testing.assert_allclose(p.from_direction(-w), th, rtol=1e-11)
    # the MAP's direction is the Bingham mode
    np.testing.assert_allclose(p.from_direction(b.mode), p.map(), rtol=1e-9)


def test_angular_density_integrates_to_one():
    _, _, p1 = _post(seed=51, m=1, N=15, Sigma=SIGMA_63)
    val, _ = integrate.quad(lambda x: np.exp(p1.angular_logpdf([x])), -np.inf, np.inf, limit=400)
    np.testing.assert_allclose(val, 1.0, rtol=1e-7)
    # m = 2 in polar coordinates around the MAP, radius r = tan(u), u in [0, pi/2)
    rng = np.random.default_rng(52)
    _, _, p2 = _post(seed=52, m=2, N=6, Sigma=_spd(rng, 3, 0.5))
    c = p2.map()

    def integrand(u, phi):
        r = np.tan(u)
        x = c + r * np.array([np.cos(phi), np.sin(phi)])
        return np.exp(p2.angular_logpdf(x)) * r / np.cos(u) ** 2

    val, _ = integrate.dblquad(integrand, 0, 2 * np.pi, 0, np.pi / 2, epsabs=1e-8, epsrel=1e-6)
    np.testing.assert_allclose(val, 1.0, rtol=1e-5)


def test_angular_samples_match_angular_density():
    # m = 1: E[arctan(theta)] and P(theta < MAP) by quadrature vs exact samples
    _, _, p = _post(seed=53, m=1, N=10, Sigma=SIGMA_63)
    n = 40_000
    x = p.angular_sample((n,), rng=np.random.default_rng(54))[:, 0]
    dens = lambda v: np.exp(p.angular_logpdf([v]))  # noqa: E731
    mean_atan = integrate.quad(lambda v: np.arctan(v) * dens(v), -np.inf, np.inf, limit=400)[0]
    a = np.arctan(x)
    assert abs(a.mean() - mean_atan) <= 5 * a.std() / np.sqrt(n)
    cdf = integrate.quad(dens, -np.inf, p.map()[0], limit=400)[0]
    frac = (x < p.map()[0]).mean()
    assert abs(frac - cdf) <= 5 * np.sqrt(cdf * (1 - cdf) / n)


def test_angular_samples_reproduce_laplace_covariance_as_n_grows():
    rng = np.random.default_rng(55)
    S = _spd(rng, 3, 0.5)
    D = simulate_eiv([2.0, -1.0], 20000, Sigma=S, x_cov=2 * np.eye(2), rng=rng)
    n = 20_000
    for N, allowance in ((20000, 0.0), (30, None)):
        p = BGTLSPosterior.from_data(D[:N], S)
        x = p.angular_sample((n,), rng=rng)
        lap = p.laplace()
        c = x - x.mean(0)
        prods = c[:, :, None] * c[:, None, :]
        diff = np.abs(prods.mean(0) - lap.cov)
        se = prods.std(0) / np.sqrt(n)
        if allowance is not None:
            # large N: Laplace (error O(1/N) relative) within Monte Carlo error
            assert np.all(diff <= 5 * se)
        else:
            # small N: the Cauchy-tailed angular form is visibly wider than Laplace
            assert np.all(np.diag(prods.mean(0)) > np.diag(lap.cov))


def test_angular_form_errors():
    D, _, p = _post(seed=56, m=1, N=10, Sigma=np.diag([0.0, 1.0]))
    with pytest.raises(ValueError, match="positive-definite"):
        _ = p.direction
    with pytest.raises(ValueError, match="unit"):
        BGTLSPosterior.from_data(D, np.eye(2)).from_direction([[1.0, 1.0]])


# ------------------------------------------------------------------------- heteroscedastic
def test_heteroscedastic_equal_sigmas_reduce_to_gtls():
    D, S, p = _post(seed=60, m=2, N=100)
    h = BGTLSPosterior.from_data(D, np.broadcast_to(S, (100, 3, 3)))
    assert h.heteroscedastic
    np.testing.assert_allclose(h.map(), p.map(), rtol=1e-9)
    np.testing.assert_allclose(h.laplace().cov, p.laplace().cov, rtol=1e-8)
    th = np.random.default_rng(1).normal(size=(5, 2))
    np.testing.assert_allclose(h.log_kernel(th), p.log_kernel(th), rtol=1e-12)


def test_heteroscedastic_laplace_vs_autograd_and_update():
    rng = np.random.default_rng(61)
    N = 80
    x = rng.uniform(0, 5, N)
    sx, sy = rng.uniform(0.05, 0.4, N), rng.uniform(0.1, 0.5, N)
    D = np.column_stack(
        [np.ones(N), x + sx * rng.normal(size=N), 0.5 + 2 * x + sy * rng.normal(size=N)]
    )
    S = np.zeros((N, 3, 3))
    S[:, 1, 1], S[:, 2, 2] = sx**2, sy**2  # singular: the intercept column is exact
    p = BGTLSPosterior.from_data(D, S)
    np.testing.assert_allclose(p.map(), T.gtls(D, S), rtol=1e-10)
    f = _torch_log_kernel(D, S)
    np.testing.assert_allclose(p.laplace().precision, -_torch_hess(f, p.map()), rtol=1e-9)
    q = BGTLSPosterior.from_data(D[:30], S[:30]).update(D[30:], Sigma_new=S[30:])
    np.testing.assert_allclose(q.map(), p.map(), rtol=1e-10)
    lam = 0.95
    w = lam ** np.arange(N - 1, -1, -1)
    pf = BGTLSPosterior.from_data(D[:30], S[:30], forgetting=lam).update(D[30:], Sigma_new=S[30:])
    ff = _torch_log_kernel(D, S, w=w)
    th = pf.map()
    np.testing.assert_allclose(pf.log_kernel(th), float(ff(torch.tensor(th))), rtol=1e-12)
    np.testing.assert_allclose(pf.grad_log_kernel(th), 0, atol=1e-8)
    with pytest.raises(ValueError, match="Sigma_new"):
        p.update(D[:2])
    with pytest.raises(ValueError, match="common"):
        _ = p.direction
    with pytest.raises(ValueError, match="Omega"):
        _ = p.Omega


def test_heteroscedastic_normal_prior():
    D, S, _ = _post(seed=62, m=1, N=20, Sigma=SIGMA_63)
    prior = Normal([5.0], [[100.0]])
    h = BGTLSPosterior.from_data(D, np.broadcast_to(SIGMA_63, (20, 2, 2)), prior=prior)
    p = BGTLSPosterior.from_data(D, SIGMA_63, prior=prior)
    np.testing.assert_allclose(h.map(), p.map(), rtol=1e-9)
    np.testing.assert_allclose(h.laplace().cov, p.laplace().cov, rtol=1e-8)


# ------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("Sigma", "match"),
    [
        (np.eye(3), "shape"),
        (np.array([[0.3162, 0.37], [0.37, 0.3162]]), "semi-definite"),  # eq. (7.27)
        (np.array([[1.0, 0.1], [0.0, 1.0]]), "symmetric"),
        (np.diag([1.0, 0.0]), "output .* zero variance"),
        (np.ones((2, 2)), "t' Sigma t = 0"),  # vanishes at theta = 1
        (np.zeros((2, 2)), "zero"),
        (np.full((2, 2), np.inf), "finite"),
    ],
)
def test_bad_sigma(Sigma, match):
    D = np.random.default_rng(0).normal(size=(10, 2))
    with pytest.raises(ValueError, match=match):
        BGTLSPosterior.from_data(D, Sigma)


def test_bad_data_prior_and_forgetting():
    rng = np.random.default_rng(0)
    D = rng.normal(size=(10, 4))
    S = np.eye(4)
    bad = D.copy()
    bad[2, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        BGTLSPosterior.from_data(bad, S)
    with pytest.raises(ValueError, match="fewer"):
        BGTLSPosterior.from_data(D[:2], S)
    for lam in (0.0, 1.5, -0.1, np.nan):
        with pytest.raises(ValueError, match="forgetting"):
            BGTLSPosterior.from_data(D, S, forgetting=lam)
        with pytest.raises(ValueError, match="forgetting"):
            BGTLSPosterior.from_data(D, S).update(D, forgetting=lam)
    with pytest.raises(ValueError, match="negative semi-definite"):
        BGTLSPosterior.from_data(D, S, prior=np.eye(4))
    with pytest.raises(ValueError, match="dim"):
        BGTLSPosterior.from_data(D, S, prior=Normal([0.0], [[1.0]]))
    with pytest.raises(ValueError, match="common Sigma"):
        BGTLSPosterior.from_data(D, np.broadcast_to(S, (10, 4, 4)), prior=-np.eye(4))
    with pytest.raises(ValueError, match="D_new"):
        BGTLSPosterior.from_data(D, S).update(D[:, :3])
    with pytest.raises(ValueError, match="Sigma_new"):
        BGTLSPosterior.from_data(D, S).update(D, Sigma_new=2 * S)
    with pytest.raises(ValueError, match="theta"):
        BGTLSPosterior.from_data(D, S).log_kernel(np.zeros(2))


def test_no_solution_and_laplace_degenerate():
    D = np.array([[1.0, 0.0], [0.0, 2.0]])
    p = BGTLSPosterior.from_data(D, np.eye(2))
    with pytest.raises(T.NoSolutionError):
        p.map()
    # log kernel -(theta^2 + 4) / (2 (theta^2 + 1)) has curvature +3 at theta = 0:
    # a N(0, 0.1) prior (curvature -10) makes theta = 0 the MAP ...
    q = BGTLSPosterior.from_data(D, np.eye(2), prior=Normal([0.0], [[0.1]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(q.map(), [0.0], atol=1e-12)
        np.testing.assert_allclose(q.laplace().precision, [[10.0 - 3.0]], rtol=1e-10)
    # ... a N(0, 1) prior leaves two symmetric maxima and a minimum at the start 0
    r = BGTLSPosterior.from_data(D, np.eye(2), prior=Normal([0.0], [[1.0]]))
    with pytest.warns(T.NonUniqueSolutionWarning, match="Newton"):
        r.map()


# ------------------------------------------------------------------ noise forms, intercept
def test_sigma_shape_message_names_sigma_and_the_shape_d_needs():
    # a (2, 2) Sigma for D with 3 columns: the message names `Sigma` (as passed) and the
    # shapes D needs; it used to blame `Omega` (never passed) and expect (2, 2)
    D = np.random.default_rng(1).normal(size=(10, 3))
    with pytest.raises(ValueError, match=r"`Sigma` must be .*\(3, 3\).*\(10, 3\)") as err:
        BGTLSPosterior.from_data(D, np.eye(2))
    assert "Omega" not in str(err.value)
    with pytest.raises(ValueError, match=r"`Sigma` must have shape \(10, 3, 3\)"):
        BGTLSPosterior.from_data(D, np.ones((10, 2, 2)))
    with pytest.raises(ValueError, match=r"`row_var` must have shape \(10, 3\)"):
        BGTLSPosterior.from_data(D, row_var=np.ones((10, 2)))
    with pytest.raises(ValueError, match="non-negative"):
        BGTLSPosterior.from_data(D, row_var=-np.ones((10, 3)))
    with pytest.raises(TypeError, match="exactly one"):
        BGTLSPosterior.from_data(D, np.eye(3), row_var=np.ones((10, 3)))
    with pytest.raises(TypeError, match="exactly one"):
        BGTLSPosterior.from_data(D)
    # N = m + 1: (3, 3) is the common covariance; per-row variances go in row_var
    D3 = D[:3]
    var3 = np.array([[0.1, 0.2, 0.3], [0.2, 0.2, 0.2], [0.4, 0.1, 0.1]])
    with pytest.raises(ValueError, match="row_var"):
        BGTLSPosterior.from_data(D3, var3)  # read as a covariance: not symmetric
    p = BGTLSPosterior.from_data(D3, row_var=var3)
    assert p.heteroscedastic and p.Sigma.shape == (3, 3, 3)


def test_per_row_variances_equal_diagonal_per_row_covariances():
    rng = np.random.default_rng(2)
    D = simulate_eiv([1.0, -0.5], 60, Sigma=0.2 * np.eye(3), x_cov=np.eye(2), rng=rng)
    var = rng.uniform(0.05, 0.4, size=(60, 3))
    full = BGTLSPosterior.from_data(D, np.stack([np.diag(v) for v in var]))
    pos = BGTLSPosterior.from_data(D, var)  # (N, m + 1), N != m + 1: per-row variances
    kw = BGTLSPosterior.from_data(D, row_var=var)
    th = rng.normal(size=(5, 2))
    for p in (pos, kw):
        assert p.heteroscedastic
        np.testing.assert_allclose(p.log_kernel(th), full.log_kernel(th), rtol=1e-13)
        np.testing.assert_allclose(p.map(), full.map(), rtol=1e-10)
    # scalar and vector forms of a common Sigma
    a = BGTLSPosterior.from_data(D, 0.2)
    b = BGTLSPosterior.from_data(D, [0.2, 0.2, 0.2])
    c = BGTLSPosterior.from_data(D, 0.2 * np.eye(3))
    np.testing.assert_allclose(a.log_kernel(th), c.log_kernel(th), rtol=1e-14)
    np.testing.assert_allclose(b.log_kernel(th), c.log_kernel(th), rtol=1e-14)


@pytest.mark.parametrize("hetero", [False, True])
def test_intercept_is_an_exact_column_of_ones(hetero):
    rng = np.random.default_rng(3)
    N = 80
    xt = rng.uniform(0, 10, N)
    D = np.column_stack([xt + 0.3 * rng.normal(size=N), 2.0 + 0.5 * xt + 0.2 * rng.normal(size=N)])
    var = np.column_stack([np.full(N, 0.09), np.full(N, 0.04)])
    if hetero:
        var = var * rng.uniform(0.5, 2.0, size=(N, 1))
        p = BGTLSPosterior.from_data(D, row_var=var, intercept=True)
        S_ext = np.zeros((N, 3, 3))
        S_ext[:, 0, 0], S_ext[:, 2, 2] = var[:, 0], var[:, 1]
    else:
        p = BGTLSPosterior.from_data(D, np.diag(var[0]), intercept=True)
        S_ext = np.diag([var[0, 0], 0.0, var[0, 1]])
    D_ext = np.column_stack([D[:, 0], np.ones(N), D[:, 1]])
    q = BGTLSPosterior.from_data(D_ext, S_ext)
    assert p.has_intercept and not q.has_intercept and p.dim == 2
    th = rng.normal(size=(4, 2)) + [0.5, 2.0]
    np.testing.assert_allclose(p.log_kernel(th), q.log_kernel(th), rtol=1e-13)
    np.testing.assert_allclose(p.map(), q.map(), rtol=1e-12)
    # gtls with the exact ones column (homoscedastic) is the same line
    if not hetero:
        np.testing.assert_allclose(p.map(), T.gtls(D_ext, S_ext), rtol=1e-10)
    # update takes rows without the ones column and adds them
    first = BGTLSPosterior.from_data(D[:50], row_var=var[:50], intercept=True) if hetero else (
        BGTLSPosterior.from_data(D[:50], np.diag(var[0]), intercept=True)
    )
    if hetero:
        upd = first.update(D[50:], Sigma_new=np.stack([np.diag(v) for v in var[50:]]))
    else:
        upd = first.update(D[50:])
    assert upd.has_intercept
    np.testing.assert_allclose(upd.log_kernel(th), p.log_kernel(th), rtol=1e-11)
    with pytest.raises(ValueError, match=r"D_new` must have shape \(M, 2\)"):
        first.update(D_ext)


def test_intercept_prior_and_row_count():
    D = np.array([[0.0, 1.0], [1.0, 2.1]])
    with pytest.raises(ValueError, match="intercept included"):
        BGTLSPosterior.from_data(D[:1], np.diag([0.1, 0.1]), intercept=True)
    with pytest.raises(ValueError, match="intercept last"):
        BGTLSPosterior.from_data(D, 0.1, intercept=True, prior=Normal([0.0], [[1.0]]))
    with pytest.raises(ValueError, match=r"\[x, 1, y\]"):
        BGTLSPosterior.from_data(D, 0.1, intercept=True, prior=-np.eye(2))
    p = BGTLSPosterior.from_data(D[:1], 0.1, intercept=True, prior=Normal([1.0, 1.0], np.eye(2)))
    assert p.dim == 2 and p.is_proper


# ------------------------------------------------------------------ per-row kernel, batched
def test_heteroscedastic_kernel_vectorised_equals_row_formula():
    rng = np.random.default_rng(4)
    D, S, _ = _post(seed=4, m=2, N=50)
    S_rows = np.stack([_spd(rng, 3) for _ in range(50)])
    w = rng.uniform(0.2, 1.0, 50)
    p = BGTLSPosterior._from_rows(D, S_rows, w, prior=None, n=50, neff=w.sum(), forgetting=1.0)
    th = rng.normal(size=(3, 4, 2))
    f = p.log_kernel(th)
    g = p.grad_log_kernel(th)
    h = p.hess_log_kernel(th)
    assert f.shape == (3, 4) and g.shape == (3, 4, 2) and h.shape == (3, 4, 2, 2)
    from bingham_bayes._linalg import rows_ratio_derivatives

    for idx in np.ndindex(3, 4):
        F, G, H = rows_ratio_derivatives(th[idx], D, S_rows, w)
        assert f[idx] == pytest.approx(F, rel=1e-12)
        np.testing.assert_allclose(g[idx], G, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(h[idx], H, rtol=1e-10, atol=1e-10)
    # independent of the block size
    import bingham_bayes.distributions._rows_kernel as R

    old = R.ROWS_BLOCK
    try:
        R.ROWS_BLOCK = 1
        np.testing.assert_allclose(p.log_kernel(th), f, rtol=1e-14)
        np.testing.assert_allclose(p.hess_log_kernel(th), h, rtol=1e-13)
    finally:
        R.ROWS_BLOCK = old


# ------------------------------------------------------------------ normalised density, intervals
def test_least_squares_case_is_exactly_gaussian():
    rng = np.random.default_rng(5)
    X = rng.normal(size=(40, 2))
    y = X @ [1.0, -2.0] + 0.5 * rng.normal(size=40)
    D = np.column_stack([X, y])
    p = BGTLSPosterior.from_data(D, np.diag([0.0, 0.0, 0.25]))
    # OLS posterior with a flat prior: N(beta_hat, s^2 (X'X)^-1)
    beta = np.linalg.lstsq(X, y, rcond=None)[0]
    cov = 0.25 * np.linalg.inv(X.T @ X)
    ref = Normal(beta, cov)
    th = rng.normal(size=(5, 2))
    np.testing.assert_allclose(p.logpdf(th), ref.logpdf(th), rtol=1e-10)
    assert p._default_interval_method() == "exact"
    lo, hi = p.interval(0.9)
    rlo, rhi = ref.interval(0.9)
    np.testing.assert_allclose(lo, rlo, rtol=1e-10)
    np.testing.assert_allclose(hi, rhi, rtol=1e-10)
    qlo, qhi = p.interval(0.9, method="quadrature")
    np.testing.assert_allclose(qlo, rlo, rtol=1e-9)
    np.testing.assert_allclose(qhi, rhi, rtol=1e-9)
    assert p.log_normalizer(method="quadrature") == pytest.approx(p.log_normalizer(), abs=1e-9)


def test_improper_posterior_refuses_density_samples_and_exact_intervals():
    D, S, p = _post(seed=6, m=1, N=40)
    assert not p.is_proper
    with pytest.raises(ValueError, match="improper"):
        p.logpdf([1.0])
    with pytest.raises(ValueError, match="improper"):
        p.log_normalizer()
    with pytest.raises(ValueError, match="improper"):
        p.sample(3)
    with pytest.raises(ValueError, match="improper"):
        p.interval(0.9, method="quadrature")
    assert p.interval_methods == ("eiv", "laplace")  # the normal intervals, no other
    lo, hi = p.interval(0.9, method="laplace")
    rlo, rhi = p.laplace().interval(0.9)
    np.testing.assert_array_equal(lo, rlo)
    np.testing.assert_array_equal(hi, rhi)
    lo, hi = p.interval(0.9)  # the default: the EIV-corrected normal, wider than Laplace
    elo, ehi = eiv_normal(p).interval(0.9)
    np.testing.assert_array_equal(lo, elo)
    np.testing.assert_array_equal(hi, ehi)
    assert hi[0] - lo[0] > rhi[0] - rlo[0]


def test_normal_prior_m2_quadrature_interval_vs_scipy():
    rng = np.random.default_rng(7)
    D = simulate_eiv([0.8, -0.4], 15, Sigma=SIGMA_63[[0, 0, 1]][:, [0, 0, 1]] * 0.3
                     + 0.05 * np.eye(3), x_cov=np.eye(2), rng=rng)
    S = 0.1 * np.eye(3) + 0.02
    p = BGTLSPosterior.from_data(D, S, prior=Normal([0.0, 0.0], 4 * np.eye(2)))
    lo, hi = p.interval(0.8, method="quadrature")
    lap = p.laplace()
    c, s = lap.mean, lap.std
    ref = float(p.log_kernel(c))

    def mass(j, a):  # P(theta_j <= a) by scipy dblquad
        k = 1 - j

        def f(y, x):
            t = np.empty(2)
            t[j], t[k] = x, y
            return np.exp(float(p.log_kernel(t)) - ref)

        lim = (c[k] - 14 * s[k], c[k] + 14 * s[k])
        num = integrate.dblquad(f, c[j] - 14 * s[j], a, *lim, epsabs=0, epsrel=1e-10)[0]
        tot = integrate.dblquad(f, c[j] - 14 * s[j], c[j] + 14 * s[j], *lim, epsabs=0,
                                epsrel=1e-10)[0]
        return num / tot

    for j in range(2):
        assert mass(j, lo[j]) == pytest.approx(0.1, abs=1e-6)
        assert mass(j, hi[j]) == pytest.approx(0.9, abs=1e-6)


@pytest.mark.parametrize(("Phi", "what"), [
    (np.diag([1.0, -1.0, -1.0]), "its largest eigenvalue is 1"),
    (np.array([[-1.0, 0.5, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]]), "it is not symmetric"),
])  # fmt: skip
def test_conjugate_prior_refusal_names_prior(Phi, what):
    D = np.random.default_rng(0).normal(size=(20, 3))
    with pytest.raises(ValueError, match=r"`prior` \(Phi_p\) must be symmetric negative semi"):
        BGTLSPosterior.from_data(D, 0.1 * np.eye(3), prior=Phi)
    with pytest.raises(ValueError, match=what):
        BGTLSPosterior.from_data(D, 0.1 * np.eye(3), prior=Phi)


def test_per_row_posterior_without_rows_is_its_prior():
    # no rows: the data term vanishes (value, gradient, Hessian), the posterior is the prior
    from bingham_bayes.distributions._rows_kernel import rows_kernel

    f, g, h = rows_kernel(np.array([[0.3], [1.0]]), np.empty((0, 2)), np.empty((0, 2, 2)),
                          np.empty(0), 2)  # fmt: skip
    assert f.shape == (2,) and g.shape == (2, 1) and h.shape == (2, 1, 1)
    assert not f.any() and not g.any() and not h.any()
    prior = Normal([0.3], [[4.0]])
    post = BGTLSPosterior.from_data(np.empty((0, 2)), row_var=np.empty((0, 2)), prior=prior)
    np.testing.assert_allclose(post.map(), [0.3])
    lo, hi = post.interval(0.95)
    np.testing.assert_allclose([lo[0], hi[0]], 0.3 + np.array([-2.0, 2.0]) * 1.959963984540054,
                               rtol=1e-9)  # fmt: skip
