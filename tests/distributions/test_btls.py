"""Tests of the B-TLS posteriors (bingham_bayes/distributions/btls.py).

Independent references: scipy adaptive quadrature (normalisation, CDFs), finite
differences and torch autograd (Hessians), the SVD TLS solution, importance sampling.
Statistical tests: fixed seeds, 5 SE tolerances, KS at level 1e-3.
"""

import math
import warnings

import numpy as np
import pytest
import torch
from scipy import integrate, optimize, stats

from bingham_bayes import tls
from bingham_bayes.distributions.bingham import Bingham
from bingham_bayes.distributions.btls import BTLSPosterior, NormalPriorTLSPosterior
from bingham_bayes.distributions.normal import Normal
from bingham_bayes.simulate import simulate_eiv
from tests._fd import second_rtol, second_step


def eiv_data(rng, N, theta, s2):
    return simulate_eiv(np.atleast_1d(theta), N, Sigma=s2, rng=rng)


def torch_logpdf_btls(post, theta_t, jacobian=True):
    Om = torch.as_tensor(post.Omega)
    t = torch.cat([theta_t, -torch.ones(1, dtype=torch.float64)])
    f = t @ Om @ t / (t @ t)
    if jacobian:
        f = f - 0.5 * (post.dim + 1) * torch.log(1 + theta_t @ theta_t)
    return f


# ----------------------------------------------------------------- BTLSPosterior


@pytest.mark.parametrize("prior", [None, "conjugate"])
def test_btls_density_integrates_to_one_m1(prior):
    rng = np.random.default_rng(0)
    D = eiv_data(rng, 30, 1.8, 0.5)
    phi = BTLSPosterior.conjugate_prior(eiv_data(rng, 10, 1.5, 0.5), 0.5) if prior else None
    post = BTLSPosterior.from_data(D, 0.5, prior=phi)
    c = float(post.map()[0])
    val, _ = integrate.quad(
        lambda t: post.pdf(t), -np.inf, np.inf, points=None, epsabs=1e-12, limit=500
    )
    # split at the mode for robustness, then compare both
    left, _ = integrate.quad(lambda t: post.pdf(t), -np.inf, c, limit=500)
    right, _ = integrate.quad(lambda t: post.pdf(t), c, np.inf, limit=500)
    assert left + right == pytest.approx(1.0, abs=1e-9)
    assert val == pytest.approx(1.0, abs=1e-8)


def test_btls_density_integrates_to_one_m2():
    rng = np.random.default_rng(1)
    post = BTLSPosterior.from_data(eiv_data(rng, 8, [1.0, -0.5], 1.0), 1.0)
    # polar coordinates around the map cover R^2; the tails decay like r^-3
    c = post.map()

    def f(r, phi):
        th = c + r * np.array([np.cos(phi), np.sin(phi)])
        return post.pdf(th) * r

    val, _ = integrate.dblquad(f, 0, 2 * np.pi, 0, np.inf, epsabs=1e-10)
    assert val == pytest.approx(1.0, abs=1e-7)


def test_btls_map_is_tls_and_update_is_batch():
    rng = np.random.default_rng(2)
    D = eiv_data(rng, 200, [0.3, -0.4], 0.1)
    post = BTLSPosterior.from_data(D, 0.1)
    np.testing.assert_allclose(post.map(), tls.tls(D), rtol=1e-9)
    rec = BTLSPosterior.from_data(D[:50], 0.1).update(D[50:120]).update(D[120:])
    np.testing.assert_allclose(rec.Omega, post.Omega, rtol=1e-12, atol=1e-12)
    assert rec.n_samples == 200
    # conjugate prior from past data = TLS of the stacked data
    Dp = eiv_data(rng, 40, [0.3, -0.4], 0.1)
    with_prior = BTLSPosterior.from_data(D, 0.1, prior=BTLSPosterior.conjugate_prior(Dp, 0.1))
    np.testing.assert_allclose(with_prior.map(), tls.tls(np.vstack([Dp, D])), rtol=1e-9)
    # forgetting: Omega <- lam Omega - d d' / (2 s^2)
    lam = 0.9
    f = post.update(D[:3], forgetting=lam)
    np.testing.assert_allclose(f.Omega, lam * post.Omega - D[:3].T @ D[:3] / 0.2, rtol=1e-12)


def test_btls_direction_and_sampling_vs_quadrature():
    rng = np.random.default_rng(3)
    post = BTLSPosterior.from_data(eiv_data(rng, 20, 1.8, 0.5), 0.5)
    assert post.direction.dim == 2
    np.testing.assert_allclose(post.concentrations, post.direction.concentrations)
    x = post.sample((20_000,), rng=rng)[:, 0]
    c = float(post.map()[0])

    def cdf(v):
        v = np.atleast_1d(v)
        out = []
        for a in v:
            lo, hi = sorted((c, a))
            part, _ = integrate.quad(lambda t: post.pdf(t), lo, hi, limit=200)
            out.append(cdf_c + (part if a >= c else -part))
        return np.array(out)

    cdf_c, _ = integrate.quad(lambda t: post.pdf(t), -np.inf, c, limit=500)
    assert stats.kstest(x[:2000], cdf).pvalue > 1e-3
    # bounded moment (theta itself has no mean: Cauchy-type tails)
    g = np.arctan(x)
    ref, _ = integrate.quad(lambda t: np.arctan(t) * post.pdf(t), -np.inf, np.inf, limit=500)
    assert abs(g.mean() - ref) < 5 * g.std() / math.sqrt(g.size)


def test_btls_interval():
    rng = np.random.default_rng(4)
    post = BTLSPosterior.from_data(eiv_data(rng, 40, 1.8, 0.5), 0.5)
    lo, hi = post.interval(0.9, method="sample", rng=5, size=100_000)
    p_lo, _ = integrate.quad(lambda t: post.pdf(t), -np.inf, lo[0], limit=500)
    p_hi, _ = integrate.quad(lambda t: post.pdf(t), -np.inf, hi[0], limit=500)
    se = math.sqrt(0.05 * 0.95 / 100_000)
    assert abs(p_lo - 0.05) < 5 * se
    assert abs(p_hi - 0.95) < 5 * se
    hlo, hhi = post.interval(0.9, method="sample", kind="hdi", rng=5, size=100_000)
    assert hhi[0] - hlo[0] <= hi[0] - lo[0] + 1e-3
    with pytest.raises(ValueError, match="kind"):
        post.interval(0.9, kind="central")
    with pytest.raises(ValueError, match="confidence"):
        post.interval(1.5)


@pytest.mark.parametrize("jacobian", [True, False])
def test_btls_laplace_precision_vs_autograd_and_fd(jacobian):
    rng = np.random.default_rng(5)
    post = BTLSPosterior.from_data(eiv_data(rng, 60, [1.0, -0.5, 2.0], 0.3), 0.3)
    lap = post.laplace(jacobian=jacobian)
    th = torch.tensor(lap.mean, dtype=torch.float64)
    H = torch.autograd.functional.hessian(lambda v: torch_logpdf_btls(post, v, jacobian), th)
    np.testing.assert_allclose(lap.precision, -H.numpy(), rtol=1e-8, atol=1e-8)
    # gradient vanishes at the centre (mode of the density used)
    g = torch.autograd.functional.jacobian(lambda v: torch_logpdf_btls(post, v, jacobian), th)
    assert np.max(np.abs(g.numpy())) < 1e-6 * max(1.0, np.max(np.abs(lap.precision)))
    # finite differences of the package's own logpdf (jacobian=True)
    if jacobian:
        m = post.dim
        # steps from the error model (tests/_fd.py): scale = the Laplace sd
        ratio = abs(float(post.logpdf(lap.mean)))
        h = second_step(np.sqrt(np.diag(lap.cov)), ratio)
        fd = np.zeros((m, m))
        for i in range(m):
            for j in range(m):
                e_i, e_j = np.eye(m)[i] * h[i], np.eye(m)[j] * h[j]
                fd[i, j] = (
                    post.logpdf(lap.mean + e_i + e_j)
                    - post.logpdf(lap.mean + e_i - e_j)
                    - post.logpdf(lap.mean - e_i + e_j)
                    + post.logpdf(lap.mean - e_i - e_j)
                ) / (4 * h[i] * h[j])
        np.testing.assert_allclose(lap.precision, -fd, rtol=max(1e-4, second_rtol(ratio)))


def test_thesis_eq_5_22_is_half_hessian_with_xi_equal_omega():
    rng = np.random.default_rng(6)
    post = BTLSPosterior.from_data(eiv_data(rng, 30, [0.7, 1.3], 0.2), 0.2)
    mu = post.map()
    Xi = post.Omega  # Xi read as Omega itself
    Xt, Xn = Xi[:-1, :-1], Xi[:-1, -1]
    t0 = mu @ mu + 1
    t = np.append(mu, -1.0)
    t1 = t @ Xi @ t
    T = np.outer(mu, mu)
    eq522 = (
        4 * t1 * T / t0**3
        - 2 * (T @ Xt - np.outer(mu, Xn)) / t0**2
        - 2 * (Xt @ T - np.outer(Xn, mu)) / t0**2
        - np.eye(2) * t1 / t0**2
        + Xt / t0
    )
    H = torch.autograd.functional.hessian(
        lambda v: torch_logpdf_btls(post, v, False), torch.tensor(mu)
    ).numpy()
    np.testing.assert_allclose(eq522, 0.5 * H, rtol=1e-10, atol=1e-10)


def test_btls_errors_and_warnings():
    rng = np.random.default_rng(7)
    D = eiv_data(rng, 10, 1.0, 0.1)
    with pytest.raises(ValueError, match="noise_var"):
        BTLSPosterior.from_data(D, 0.0)
    with pytest.raises(ValueError, match="prior"):
        BTLSPosterior.from_data(D, 0.1, prior=np.eye(3))
    with pytest.raises(ValueError, match="finite"):
        BTLSPosterior.from_data(np.where(D > 1, np.nan, D), 0.1)
    post = BTLSPosterior.from_data(D, 0.1)
    with pytest.raises(ValueError, match="forgetting"):
        post.update(D, forgetting=1.5)
    with pytest.raises(ValueError, match="D_new"):
        post.update(np.ones((2, 3)))
    post2 = BTLSPosterior.from_data(eiv_data(rng, 10, [1.0, 2.0], 0.1), 0.1)
    with pytest.raises(ValueError, match="theta"):
        post2.logpdf(np.ones((3, 3)))
    # no TLS solution: the data lie on the y = 0 line with x varying -> the normal is e_y
    flat = np.column_stack([np.linspace(-1, 1, 20), np.zeros(20)])
    # normal direction (0, 1): last entry is 1, fine; x constant gives (1, 0): no solution
    vert = np.column_stack([np.zeros(20), np.linspace(-1, 1, 20)])
    BTLSPosterior.from_data(flat, 0.1).map()
    with pytest.raises(tls.NoSolutionError):
        BTLSPosterior.from_data(vert, 0.1).map()
    with pytest.warns(tls.NonUniqueSolutionWarning):
        BTLSPosterior(np.zeros((2, 2)), noise_var=1.0).map()


def test_btls_plot_sphere():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(8)
    post = BTLSPosterior.from_data(eiv_data(rng, 30, [0.3, -0.4], 0.1), 0.1)
    ax = post.plot_sphere(samples=post.direction.sample((100,), rng=0))
    assert ax.collections
    plt.close(ax.figure)


# ----------------------------------------------------------------- normal prior


def fig61_posterior(N, seed=0):
    """Thesis Fig. 6.1 setting: 1-D, noise covariance 0.5 I, theta = 1.8, Tab. 6.1 prior."""
    rng = np.random.default_rng(seed)
    return NormalPriorTLSPosterior.from_data(eiv_data(rng, N, 1.8, 0.5), 0.5, [5.0], [[100.0]])


def test_normal_prior_logpdf_and_map():
    post = fig61_posterior(50)
    th = np.linspace(-3, 6, 7)
    D_omega = post.Omega
    t = np.stack([th, -np.ones_like(th)], axis=1)
    f = np.einsum("ni,ij,nj->n", t, D_omega, t) / np.einsum("ni,ni->n", t, t)
    ref = f + stats.norm(5.0, 10.0).logpdf(th)
    np.testing.assert_allclose(post.log_kernel(th), ref, rtol=1e-12)
    # logpdf is the kernel normalised by its quadrature log normaliser
    np.testing.assert_allclose(post.logpdf(th), ref - post.log_normalizer(), rtol=1e-12)
    mu = post.map()
    grid = np.linspace(-10, 20, 30001)
    assert post.log_kernel(mu) >= np.max(post.log_kernel(grid)) - 1e-9
    lap = post.laplace()
    th_t = torch.tensor(mu, dtype=torch.float64, requires_grad=True)
    tt = torch.cat([th_t, -torch.ones(1, dtype=torch.float64)])
    Om = torch.as_tensor(post.Omega)
    val = tt @ Om @ tt / (tt @ tt) - 0.5 * (th_t[0] - 5.0) ** 2 / 100.0
    (g,) = torch.autograd.grad(val, th_t, create_graph=True)
    (h,) = torch.autograd.grad(g[0], th_t)
    assert abs(float(g[0].detach())) < 1e-8
    np.testing.assert_allclose(lap.precision, [[-float(h[0])]], rtol=1e-9)


def test_normal_prior_normaliser_quadrature_vs_scipy_and_importance():
    post = fig61_posterior(50)
    ref_mode = float(post.log_kernel(post.map()))
    val, _ = integrate.quad(
        lambda t: math.exp(float(post.log_kernel(t)) - ref_mode),
        -200,
        200,
        points=[float(post.map()[0])],
        limit=1000,
        epsabs=0,
        epsrel=1e-12,
    )
    ref = ref_mode + math.log(val)
    assert post.log_normalizer() == pytest.approx(ref, abs=1e-9)
    est, se = post.log_normalizer(method="importance", rng=9, size=200_000, return_se=True)
    assert abs(est - ref) < 5 * se
    # m = 2: quadrature vs importance sampling
    rng = np.random.default_rng(10)
    post2 = NormalPriorTLSPosterior.from_data(
        eiv_data(rng, 40, [1.0, -0.5], 0.3), 0.3, [0.0, 0.0], 10 * np.eye(2)
    )
    q = post2.log_normalizer()
    est, se = post2.log_normalizer(method="importance", rng=11, return_se=True)
    assert abs(est - q) < 5 * se


def test_vb_closed_form_equals_cubature_and_mc():
    post = fig61_posterior(50)
    cf = post.vb(method="closed-form")
    cu = post.vb(method="cubature")
    assert cf.mean[0] == pytest.approx(cu.mean[0], abs=1e-5)
    assert cf.std[0] == pytest.approx(cu.std[0], rel=1e-4)
    mc = post.vb(method="mc", size=20_000, rng=12)
    assert mc.mean[0] == pytest.approx(cu.mean[0], abs=5 * cu.std[0] / math.sqrt(20_000) * 3)


def test_bad_input_normal_prior():
    rng = np.random.default_rng(13)
    D = eiv_data(rng, 10, [1.0, 2.0], 0.1)
    with pytest.raises(ValueError, match="noise_var"):
        NormalPriorTLSPosterior.from_data(D, -1.0, [0, 0], np.eye(2))
    with pytest.raises(ValueError, match="cov"):
        NormalPriorTLSPosterior.from_data(D, 0.1, [0, 0], np.diag([1.0, -1.0]))
    with pytest.raises(ValueError, match="dim|shape"):
        NormalPriorTLSPosterior.from_data(D, 0.1, [0, 0, 0], np.eye(3))
    post = NormalPriorTLSPosterior.from_data(D, 0.1, [0, 0], np.eye(2))
    with pytest.raises(ValueError, match="closed-form"):
        post.vb(method="closed-form")
    with pytest.raises(ValueError, match="method"):
        post.log_normalizer(method="simpson")
    with pytest.raises(ValueError, match="m <= 2"):
        NormalPriorTLSPosterior.from_data(
            eiv_data(rng, 10, [1.0, 2.0, 3.0], 0.1), 0.1, [0, 0, 0], np.eye(3)
        ).log_normalizer(method="quadrature")
    with pytest.raises(TypeError, match="Normal"):
        NormalPriorTLSPosterior(np.zeros((2, 2)), "prior", noise_var=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert isinstance(post.vb(), Normal)


# ----------------------------------------------------------------- interface and input
def test_noise_var_must_be_a_positive_scalar_and_says_so():
    rng = np.random.default_rng(20)
    D = eiv_data(rng, 10, 1.0, 0.1)
    # used to fail with "only length-1 / 0-dimensional arrays can be converted ..."
    for bad in ([0.01, 0.02], np.array([0.1, 0.2]), np.ones((2, 2)), np.array([0.1])):
        with pytest.raises(ValueError, match="`noise_var` must be a scalar") as err:
            BTLSPosterior.from_data(D, bad)
        assert "BGTLSPosterior" in str(err.value)
        with pytest.raises(ValueError, match="`noise_var` must be a scalar"):
            NormalPriorTLSPosterior.from_data(D, bad, prior=Normal([0.0], [[1.0]]))
    for bad in ("0.1", None, 1 + 1j, True, -0.5, np.inf):
        with pytest.raises(ValueError, match="noise_var"):
            BTLSPosterior.from_data(D, bad)
    assert BTLSPosterior.from_data(D, np.float32(0.1)).noise_var == pytest.approx(0.1)
    assert BTLSPosterior.from_data(D, np.array(0.1)).noise_var == 0.1


def test_constant_column_and_intercept_are_refused_naming_bgtls():
    # y = 0.7 + 1.2 x with noise s^2 on x and y: a noisy "column of ones" in B-TLS gave
    # slope 1.118 at N = 2000; now refused, and the exact intercept fit recovers 1.2
    rng = np.random.default_rng(21)
    N, s2 = 2000, 0.25
    xt = rng.normal(size=N)
    x = xt + math.sqrt(s2) * rng.normal(size=N)
    y = 0.7 + 1.2 * xt + math.sqrt(s2) * rng.normal(size=N)
    D_ones = np.column_stack([x, np.ones(N), y])
    for make in (
        lambda: BTLSPosterior.from_data(D_ones, s2),
        lambda: NormalPriorTLSPosterior.from_data(D_ones, s2, prior=Normal([0, 0], np.eye(2))),
    ):
        with pytest.raises(ValueError, match="column 1 of `D` is constant") as err:
            make()
        assert "BGTLSPosterior" in str(err.value) and "intercept=True" in str(err.value)
    D = np.column_stack([x, y])
    for make in (
        lambda: BTLSPosterior.from_data(D, s2, intercept=True),
        lambda: NormalPriorTLSPosterior.from_data(D, s2, prior=Normal([0], [[1]]), intercept=True),
    ):
        with pytest.raises(ValueError, match="BGTLSPosterior") as err:
            make()
        assert "intercept=True" in str(err.value)
    from bingham_bayes import BGTLSPosterior

    p = BGTLSPosterior.from_data(D, s2 * np.eye(2), intercept=True)
    slope, icept = p.map()
    sd = p.laplace().std
    assert abs(slope - 1.2) < 5 * sd[0] and abs(icept - 0.7) < 5 * sd[1]
    # what B-TLS used to return here: the TLS line of [x, 1, y], the ones as noisy
    old_slope, old_icept = tls(D_ones)
    assert abs(old_slope - 1.2) > 5 * sd[0] and abs(old_icept - 0.7) > 5 * sd[1]


def test_btls_quadrature_interval_is_exact_for_m1():
    rng = np.random.default_rng(22)
    post = BTLSPosterior.from_data(eiv_data(rng, 12, 1.8, 0.5), 0.5)
    assert post._default_interval_method() == "eiv"  # the calibrated default
    lo, hi = post.interval(0.9, method="quadrature")
    p_lo, _ = integrate.quad(lambda t: post.pdf(t), -np.inf, lo[0], limit=500, epsabs=1e-13)
    p_hi, _ = integrate.quad(lambda t: post.pdf(t), hi[0], np.inf, limit=500, epsabs=1e-13)
    assert p_lo == pytest.approx(0.05, abs=1e-9) and p_hi == pytest.approx(0.05, abs=1e-9)
    # the highest-density interval: equal density at both ends, content 0.9
    hlo, hhi = post.interval(0.9, method="quadrature", kind="hdi")
    assert post.pdf(hlo[0]) == pytest.approx(post.pdf(hhi[0]), rel=1e-5)
    mass, _ = integrate.quad(lambda t: post.pdf(t), hlo[0], hhi[0], limit=500)
    assert mass == pytest.approx(0.9, abs=1e-8)
    assert hhi[0] - hlo[0] < hi[0] - lo[0]
    # a direction near the vertical (theta large): the angle quadrature wraps around
    far = BTLSPosterior.from_data(eiv_data(rng, 6, 40.0, 0.5), 0.5)
    flo, fhi = far.interval(0.5, method="quadrature")
    f_lo, _ = integrate.quad(lambda t: far.pdf(t), -np.inf, flo[0], limit=1000)
    assert f_lo == pytest.approx(0.25, abs=1e-7)


def test_btls_map_jacobian_prior_and_log_normalizer():
    rng = np.random.default_rng(23)
    Dp = eiv_data(rng, 30, 1.0, 0.1)
    phi = BTLSPosterior.conjugate_prior(Dp, 0.1)
    post = BTLSPosterior.from_data(eiv_data(rng, 20, 1.0, 0.1), 0.1, prior=phi)
    assert isinstance(post.prior, Bingham)
    np.testing.assert_array_equal(post.prior.A, phi)
    assert post.update(eiv_data(rng, 3, 1.0, 0.1)).prior is not None
    assert BTLSPosterior.from_data(Dp, 0.1).prior is None
    # map(jacobian=True) maximises logpdf; map() is the mode of the direction
    res = optimize.minimize_scalar(lambda t: -float(post.logpdf(t)), bracket=(0.5, 1.5))
    assert post.map(jacobian=True)[0] == pytest.approx(res.x, abs=1e-6)
    v = post.direction.mode
    np.testing.assert_allclose(post.map(), -v[:-1] / v[-1], rtol=1e-12)
    # log_normalizer: logpdf = log_kernel - log_normalizer, exactly normalised
    val, _ = integrate.quad(lambda t: math.exp(float(post.log_kernel(t))), -np.inf, np.inf,
                            limit=500, epsabs=0, epsrel=1e-12)
    assert post.log_normalizer() == pytest.approx(math.log(val), abs=1e-9)
    with pytest.warns(DeprecationWarning):
        np.testing.assert_array_equal(post.mode(), post.map(jacobian=True))
