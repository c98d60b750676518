"""Tests of bingham_bayes.distributions.bingham.

Statistical tests use fixed-seed generators, Monte Carlo tolerances of 5 standard
errors, and goodness-of-fit tests at level 1e-3 (false-failure rate 0.1% per test).
Reference marginals are computed here by 1-D quadrature, independently of the package:
for d = 3 the density of ``t = a_3' x`` is proportional to
``exp(l3 t^2 + (l1+l2)(1-t^2)/2) I0((l1-l2)(1-t^2)/2)`` on [-1, 1]; for d = 4 the density
of ``u = (a_1'x)^2 + (a_2'x)^2`` is proportional to ``g12(u) g34(1-u)`` on [0, 1] with
``g_ab(u) = exp((la+lb)u/2) I0((la-lb)u/2)`` (Hopf coordinates).
"""

import math

import arviz as az
import matplotlib
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, special, stats

from bingham_bayes import Bingham
from bingham_bayes.special import normalizer as nz
from tests._fd import central_step

matplotlib.use("Agg")


def random_rotation(rng, d):
    q, r = np.linalg.qr(rng.standard_normal((d, d)))
    return q * np.sign(np.diag(r))


def bingham(conc, seed=0):
    """Bingham with the given eigenvalues in a random orientation."""
    rng = np.random.default_rng(seed)
    q = random_rotation(rng, len(conc))
    return Bingham((q * np.asarray(conc, float)) @ q.T)


# ----------------------------------------------------------------- parameters


def test_parameters_and_uniform():
    conc = [-60.0, -10.0, 0.0]
    b = bingham(np.array(conc) + 3.0)  # shifted: same distribution
    np.testing.assert_allclose(b.concentrations, conc, atol=1e-12)
    np.testing.assert_allclose(b.axes @ np.diag(np.array(conc) + 3.0) @ b.axes.T, b.A, atol=1e-12)
    np.testing.assert_allclose(b.axes.T @ b.axes, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(b.A @ b.mode, 3.0 * b.mode, atol=1e-12)
    assert b.dim == 3
    assert "surface measure" in b.space
    for d in (2, 3, 5):
        u = Bingham(np.zeros((d, d)))
        x = np.eye(d)[0]
        area = 2 * math.pi ** (d / 2) / math.gamma(d / 2)
        assert u.pdf(x) == pytest.approx(1 / area, rel=1e-12)
    assert math.exp(Bingham(np.zeros((2, 2))).log_normalizer()) == pytest.approx(2 * math.pi)
    assert math.exp(Bingham(np.zeros((3, 3))).log_normalizer()) == pytest.approx(4 * math.pi)


def test_methods_and_shift():
    b = bingham([-7.0, -2.0, -0.5, 0.0], seed=1)
    exact = b.log_normalizer()
    assert b.log_normalizer(method="contour") == exact
    for order, bound in ((1, 0.1535), (2, 0.071), (3, 0.068)):
        assert abs(b.log_normalizer(method=f"saddlepoint{order}") - exact) < bound
    est, se = nz.log_normalizer_mc(np.linalg.eigvalsh(b.A), 200_000, rng=5)
    assert abs(est - exact) < 5 * se
    shifted = Bingham(b.A + 11.0 * np.eye(4))
    assert shifted.log_normalizer() == pytest.approx(exact + 11.0, abs=1e-10)
    x = b.sample((50,), rng=2)
    np.testing.assert_allclose(shifted.logpdf(x), b.logpdf(x), atol=1e-10)
    d2 = Bingham(np.array([[1.0, 2.0], [2.0, -3.0]]))
    lam = np.linalg.eigvalsh(d2.A)
    assert d2.log_normalizer() == pytest.approx(
        math.log(2 * math.pi) + lam.mean() + math.log(special.iv(0, (lam[1] - lam[0]) / 2)),
        abs=1e-12,
    )


def test_logpdf_integrates_to_one_d3():
    # direct 2-D quadrature over spherical coordinates, surface element sin(theta)
    b = bingham([-20.0, -3.0, 0.0], seed=4)

    def f(phi, th):
        x = np.array([np.sin(th) * np.cos(phi), np.sin(th) * np.sin(phi), np.cos(th)])
        return b.pdf(x) * np.sin(th)

    val, _ = integrate.dblquad(f, 0, math.pi, 0, 2 * math.pi, epsabs=1e-11)
    assert val == pytest.approx(1.0, abs=1e-8)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    d=st.integers(2, 6),
    scale=st.floats(0.0, 1e4),
)
def test_rotation_invariance_and_antipodal(seed, d, scale):
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((d, d)) * scale
    a = 0.5 * (a + a.T)
    q = random_rotation(rng, d)
    x = rng.standard_normal((5, d))
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    b = Bingham(a)
    rb = Bingham(q @ a @ q.T)
    tol = 1e-9 * max(1.0, scale * d)
    np.testing.assert_allclose(rb.logpdf(x @ q.T), b.logpdf(x), atol=tol)
    np.testing.assert_allclose(b.logpdf(-x), b.logpdf(x), atol=tol)
    assert rb.log_normalizer() == pytest.approx(b.log_normalizer(), abs=tol)


def test_logpdf_shapes_and_errors():
    b = bingham([-5.0, -1.0, 0.0])
    x = b.sample((2, 3), rng=0)
    assert b.logpdf(x).shape == (2, 3)
    assert np.ndim(b.logpdf(x[0, 0])) == 0
    with pytest.raises(ValueError, match="`x`.*unit"):
        b.logpdf([1.0, 1.0, 0.0])
    with pytest.raises(ValueError, match=r"`x`.*\(\.\.\., 3\)"):
        b.logpdf([1.0, 0.0])
    with pytest.raises(ValueError, match="`x`.*finite"):
        b.logpdf([np.nan, 0.0, 1.0])


@pytest.mark.parametrize(
    ("a", "match"),
    [
        (np.ones((2, 3)), "square"),
        (np.array([[0.0, 1.0], [0.0, 0.0]]), "symmetric"),
        (np.array([[np.inf, 0.0], [0.0, 0.0]]), "finite"),
        (np.array([[1.0]]), "d >= 2"),
        (np.ones(3), "2 dimension"),
    ],
)
def test_bad_parameters(a, match):
    with pytest.raises(ValueError, match=match):
        Bingham(a)


# ----------------------------------------------------------------- moments, entropy, KL


def test_gradient_vs_finite_differences_and_second_moment():
    b = bingham([-30.0, -4.0, -1.0, 0.0], seed=3)
    g = b.grad_log_normalizer()
    conc = b.concentrations
    # derivatives (second moments, in [0, 1]) change on a unit scale of the concentrations
    eps = float(central_step(1.0, abs(nz.log_normalizer(conc))))
    for i in range(4):
        e = np.zeros(4)
        e[i] = eps
        fd = (nz.log_normalizer(conc + e) - nz.log_normalizer(conc - e)) / (2 * eps)
        assert abs(fd - g[i]) < 1e-8
    m = b.second_moment()
    np.testing.assert_allclose(m, m.T, atol=1e-15)
    assert np.trace(m) == pytest.approx(1.0, abs=1e-13)
    np.testing.assert_allclose(b.axes.T @ m @ b.axes, np.diag(g), atol=1e-13)


def test_entropy_and_kl_vs_monte_carlo():
    rng = np.random.default_rng(7)
    p = bingham([-25.0, -6.0, 0.0], seed=5)
    q = bingham([-10.0, -10.0, 0.0], seed=6)
    x = p.sample((200_000,), rng=rng)
    lp = p.logpdf(x)
    h = -lp.mean()
    assert abs(p.entropy() - h) < 5 * lp.std() / math.sqrt(lp.size)
    r = lp - q.logpdf(x)
    assert abs(p.kl(q) - r.mean()) < 5 * r.std() / math.sqrt(r.size)
    assert p.kl(p) == pytest.approx(0.0, abs=1e-12)
    assert p.kl(Bingham(p.A - 4.0 * np.eye(3))) == pytest.approx(0.0, abs=1e-10)
    u = Bingham(np.zeros((3, 3)))
    assert u.entropy() == pytest.approx(math.log(4 * math.pi), abs=1e-12)
    with pytest.raises(ValueError, match="dim"):
        p.kl(Bingham(np.zeros((4, 4))))
    with pytest.raises(TypeError, match="Bingham"):
        p.kl("not a distribution")


def test_kl_high_concentration_matches_gaussian_limit():
    # Both concentrated around the same mode: KL -> KL of the tangent-plane Gaussians.
    p = Bingham(np.diag([-1e6, -2e6, 0.0]))
    q = Bingham(np.diag([-3e6, -1e6, 0.0]))
    s_p = np.array([1 / 2e6, 1 / 4e6])
    s_q = np.array([1 / 6e6, 1 / 2e6])
    gauss = 0.5 * np.sum(s_p / s_q - 1 - np.log(s_p / s_q))
    assert p.kl(q) == pytest.approx(gauss, rel=1e-4)


# ----------------------------------------------------------------- sampling

SAMPLING_CASES = [(d, k) for d in (3, 4) for k in (10.0, 1e3, 1e6)]


@pytest.mark.parametrize(("d", "k"), SAMPLING_CASES)
def test_sample_moments_within_5_se(d, k):
    conc = np.linspace(-k, -k / 3, d - 1).tolist() + [0.0]
    b = bingham(conc, seed=d)
    x = b.sample((200_000,), rng=np.random.default_rng(11))
    assert x.shape == (200_000, d)
    np.testing.assert_allclose(np.linalg.norm(x, axis=1), 1.0, atol=1e-12)
    outer = np.einsum("ni,nj->nij", x, x)
    se = outer.std(axis=0) / math.sqrt(x.shape[0])
    diff = np.abs(outer.mean(axis=0) - b.second_moment())
    assert np.all(diff <= 5 * se + 1e-15)


def _cdf_from_density(density, lo, hi, grid=4001):
    t = np.linspace(lo, hi, grid)
    cum = integrate.cumulative_trapezoid(density(t), t, initial=0.0)
    cum /= cum[-1]
    return lambda v: np.interp(v, t, cum)


@pytest.mark.parametrize("conc", [(-3.0, -1.0, 0.0), (-40.0, -2.0, 0.0), (-0.5, -0.5, 0.0)])
def test_projection_goodness_of_fit_d3(conc):
    b = Bingham(np.diag(conc))
    x = b.sample((20_000,), rng=np.random.default_rng(12))
    l1, l2, l3 = conc

    def dens(t):
        u = 1 - t * t
        a = abs(l1 - l2) * u / 2
        return np.exp(l3 * t * t + (l1 + l2) * u / 2 + a) * special.ive(0, a)

    cdf = _cdf_from_density(dens, -1.0, 1.0)
    assert stats.kstest(x[:, 2], cdf).pvalue > 1e-3


def test_projection_goodness_of_fit_d4():
    conc = (-20.0, -5.0, -1.0, 0.0)
    b = Bingham(np.diag(conc))
    x = b.sample((20_000,), rng=np.random.default_rng(13))
    l1, l2, l3, l4 = conc

    def gab(la, lb, u):
        a = abs(la - lb) * u / 2
        return np.exp((la + lb) * u / 2 + a) * special.ive(0, a)

    cdf = _cdf_from_density(lambda u: gab(l1, l2, u) * gab(l3, l4, 1 - u), 0.0, 1.0)
    assert stats.kstest(x[:, 0] ** 2 + x[:, 1] ** 2, cdf).pvalue > 1e-3


@pytest.mark.parametrize("conc", [(-10.0, -10.0, 0.0), (-1e3, -10.0, 0.0), (-1e6, -1e6, -1e6, 0.0)])
def test_acceptance_rate_exact_vs_empirical(conc):
    b = Bingham(np.diag(conc))
    rng = np.random.default_rng(14)
    n = 200_000
    _, b_, log_m = b._acg
    _, y = b._acg_draw(rng, n)
    acc = np.mean(-rng.standard_exponential(n) < b._log_ratio(y, b_, log_m))
    p = b.acceptance_rate
    assert abs(acc - p) < 5 * math.sqrt(p * (1 - p) / n)
    assert 0.4 < p <= 1.0


def test_rejection_and_mh_agree():
    b = bingham([-30.0, -5.0, 0.0], seed=8)
    rng = np.random.default_rng(15)
    exact = b.sample((100_000,), rng=rng)
    chain = b.sample((100_000,), rng=rng, method="mh")
    # E[(a_i'x)^2] per axis: rejection SE is i.i.d.; MH SE from the chain's ESS
    for i in range(3):
        f_ex = (exact @ b.axes[:, i]) ** 2
        f_mh = (chain @ b.axes[:, i]) ** 2
        ess = np.asarray(az.ess(f_mh[None, :])).item()
        se = math.sqrt(f_ex.var() / f_ex.size + f_mh.var() / ess)
        assert abs(f_ex.mean() - f_mh.mean()) < 5 * se


def test_sample_shapes_and_errors():
    b = bingham([-2.0, 0.0])
    assert b.sample(rng=0).shape == (2,)
    assert b.sample(0, rng=0).shape == (0, 2)
    assert b.sample((2, 3), rng=0).shape == (2, 3, 2)
    np.testing.assert_array_equal(b.sample(5, rng=3), b.sample(5, rng=3))
    with pytest.raises(ValueError, match="non-negative"):
        b.sample(-1)
    with pytest.raises(ValueError, match="method"):
        b.sample(3, method="gibbs")
    with pytest.raises(ValueError, match="burn"):
        b.sample(3, method="mh", burn=-1)


def test_uniform_sampling_is_uniform():
    # all concentrations 0: acceptance 1, and (x_1) ~ Beta-type: x_1^2 ~ Beta(1/2, (d-1)/2)
    b = Bingham(np.zeros((5, 5)))
    assert b.acceptance_rate == pytest.approx(1.0, abs=1e-12)
    x = b.sample((20_000,), rng=16)
    assert stats.kstest(x[:, 0] ** 2, stats.beta(0.5, 2.0).cdf).pvalue > 1e-3


# ----------------------------------------------------------------- fitting


@pytest.mark.parametrize("conc", [(-50.0, -5.0, 0.0), (-2.0, -1.0, -0.5, 0.0), (-1e4, -1e3, 0.0)])
def test_fit_recovers_parameters(conc):
    true = bingham(conc, seed=9)
    n = 100_000
    x = true.sample((n,), rng=np.random.default_rng(17))
    fit = Bingham.fit(x)
    # asymptotic SE from the Fisher information (Hessian of log c in the free eigenvalues)
    h = nz.hess_log_normalizer(true.concentrations)[:-1, :-1]
    se = np.sqrt(np.diag(np.linalg.inv(h)) / n)
    assert np.all(np.abs(fit.concentrations[:-1] - true.concentrations[:-1]) < 5 * se)
    # the moment equations hold at the fit
    t = np.einsum("ni,nj->ij", x, x) / n
    np.testing.assert_allclose(fit.second_moment(), t, atol=1e-10)


def test_fit_weights_and_errors():
    b = bingham([-10.0, -1.0, 0.0], seed=10)
    x = b.sample((4000,), rng=18)
    w = np.ones(4000)
    np.testing.assert_allclose(Bingham.fit(x, weights=2 * w).A, Bingham.fit(x).A, atol=1e-8)
    dup = np.concatenate([x, x[:1000]])
    wdup = np.concatenate([np.ones(4000), np.zeros(1000)])
    np.testing.assert_allclose(Bingham.fit(dup, weights=wdup).A, Bingham.fit(x).A, atol=1e-8)
    with pytest.raises(ValueError, match="at least 3"):
        Bingham.fit(x[:2])
    circle = np.stack([np.cos(np.arange(10)), np.sin(np.arange(10)), np.zeros(10)], axis=1)
    with pytest.raises(ValueError, match="singular"):
        Bingham.fit(circle)
    with pytest.raises(ValueError, match="weights"):
        Bingham.fit(x, weights=-w)
    with pytest.raises(ValueError, match="weights"):
        Bingham.fit(x, weights=w[:10])
    with pytest.raises(ValueError, match="unit"):
        Bingham.fit(2 * x)


# ----------------------------------------------------------------- plotting


def test_plot_sphere():
    import matplotlib.pyplot as plt

    b = Bingham(np.diag([-60.0, -10.0, 0.0]))
    ax = b.plot_sphere(samples=b.sample((200,), rng=0))
    assert ax.collections  # contour set and scatter were drawn
    plt.close(ax.figure)
    with pytest.raises(ValueError, match="dim 3"):
        Bingham(np.zeros((4, 4))).plot_sphere()


def test_plot_sphere_legend_off_the_data_and_axes_labelled():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.transforms import Bbox

    b = Bingham(np.diag([-60.0, -10.0, 0.0]))
    ax = b.plot_sphere(samples=b.sample((200,), rng=0), labels=("x", "y", "z"))
    fig = ax.figure
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    legend = ax.get_legend().get_window_extent(renderer)
    disk = Bbox.from_extents(*ax.transData.transform([-1.0, -1.0]),
                             *ax.transData.transform([1.0, 1.0]))
    assert not legend.overlaps(disk)  # below the projection disk
    texts = {t.get_text() for t in ax.texts}
    assert {"a1", "a2", "mode"} <= texts and {"x", "y", "z"} <= texts
    assert ax.get_title().startswith("view along")
    plt.close(fig)
    with pytest.raises(ValueError, match="labels"):
        b.plot_sphere(labels=("x", "y"))


def test_spread_beyond_the_normaliser_is_refused_at_construction():
    with pytest.raises(ValueError, match=r"`A` has eigenvalue spread 1e\+200"):
        Bingham(np.diag([-1e200, -1.0, 0.0]))
    with pytest.warns(RuntimeWarning, match="beyond the verified range"):
        b = Bingham(np.diag([1e300, 0.0]))  # d = 2: closed form at any spread
    assert np.isfinite(b.log_normalizer())


def test_spread_beyond_float64_is_refused_naming_a():
    # the concentrations were [-inf, 0] or NaN
    with pytest.raises(ValueError, match=r"`A` has an eigenvalue spread .* beyond float64"):
        Bingham(np.diag([1.7e308, -1.7e308]))


def test_mh_burn_must_be_an_integer():
    b = bingham([-2.0, 0.0])
    with pytest.raises(TypeError, match="`burn` must be an int; got float 2.5"):
        b.sample(3, method="mh", burn=2.5)  # was truncated to 2
    assert b.sample(3, method="mh", burn=np.int64(2), rng=0).shape == (3, 2)


def test_plot_sphere_refuses_transposed_or_off_sphere_samples():
    import matplotlib.pyplot as plt

    b = Bingham(np.diag([-60.0, -10.0, 0.0]))
    X = b.sample((200,), rng=0)
    n_figures = len(plt.get_fignums())
    with pytest.raises(ValueError, match=r"`samples` must have shape \(n, 3\).*transposed"):
        b.plot_sphere(samples=X.T)  # was reshaped into 200 wrong points
    with pytest.raises(ValueError, match="`samples` must hold unit vectors"):
        b.plot_sphere(samples=2.0 * X)
    assert len(plt.get_fignums()) == n_figures  # refused before drawing
