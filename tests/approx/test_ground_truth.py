"""Ground truth and KL divergences (bingham_bayes/approx/ground_truth.py).

Quadrature KLs are checked against Monte Carlo estimates (5 SE); the thesis's Fig. 6.1
claims (VB moves toward the heavy side, KL(VB||p) < KL(Laplace||p), both vanish with N)
are checked on the exactly normalised posterior.
"""

import math

import numpy as np
import pytest
from scipy import integrate

from bingham_bayes.approx.ground_truth import GroundTruth, ground_truth, kl
from bingham_bayes.distributions.btls import BTLSPosterior, NormalPriorTLSPosterior
from bingham_bayes.distributions.normal import Normal
from bingham_bayes.simulate import simulate_eiv


def eiv_data(rng, N, theta, s2):
    return simulate_eiv(np.atleast_1d(theta), N, Sigma=s2, rng=rng)


def fig61(N, seed=0):
    rng = np.random.default_rng(seed)
    return NormalPriorTLSPosterior.from_data(eiv_data(rng, N, 1.8, 0.5), 0.5, [5.0], [[100.0]])


def test_ground_truth_is_normalised():
    g = ground_truth(fig61(50))
    val, _ = integrate.quad(
        lambda t: math.exp(float(g.logpdf(t))),
        -100,
        100,
        limit=1000,
        points=[float(g.posterior.map()[0])],
    )
    assert val == pytest.approx(1.0, abs=1e-9)
    axes, dens = g.grid(4001, width=30.0)  # long right tail: 14 sd still miss 1e-6
    assert np.trapezoid(dens, axes[0]) == pytest.approx(1.0, abs=1e-6)


def test_fig61_vb_beats_laplace_and_moves_to_heavy_side():
    kls = {}
    for N in (50, 2000):
        post = fig61(N)
        g = ground_truth(post)
        lap, vb = post.laplace(), post.vb()
        kls[N] = (kl(lap, g).value, kl(vb, g).value)
        assert kls[N][1] < kls[N][0]
        # skew of the exact posterior about its mode, by quadrature
        c = float(lap.mean[0])

        def skew_integrand(t, c=c, g=g):
            return (t - c) ** 3 * math.exp(float(g.logpdf(t)))

        third, _ = integrate.quad(
            skew_integrand,
            c - 40 * lap.std[0],
            c + 40 * lap.std[0],
            limit=1000,
            points=[c],
        )
        assert np.sign(vb.mean[0] - lap.mean[0]) == np.sign(third)
    assert kls[2000][0] < kls[50][0] / 10 and kls[2000][1] < kls[50][1] / 10


@pytest.mark.parametrize("m", [1, 2])
def test_quadrature_kl_matches_monte_carlo(m):
    rng = np.random.default_rng(20 + m)
    theta = [1.8] if m == 1 else [1.0, -0.5]
    post = NormalPriorTLSPosterior.from_data(
        eiv_data(rng, 40, theta, 0.4), 0.4, np.zeros(m), 10 * np.eye(m)
    )
    g = ground_truth(post)
    q = post.laplace()
    # KL(q || p) by plain Monte Carlo from q
    x = q.sample((200_000,), rng=rng)
    r = q.logpdf(x) - g.logpdf(x)
    quad = kl(q, g)
    assert quad.method == "quadrature"
    assert abs(quad.value - r.mean()) < 5 * r.std() / math.sqrt(r.size)
    # KL(p || q) by importance sampling from a wide normal
    prop = Normal(q.mean, 4 * q.cov)
    y = prop.sample((400_000,), rng=rng)
    lw = g.logpdf(y) - prop.logpdf(y)
    w = np.exp(lw)
    h = w * (g.logpdf(y) - q.logpdf(y))
    fwd = kl(g, q)
    assert abs(fwd.value - h.mean()) < 5 * h.std() / math.sqrt(h.size)


def test_btls_truth_kl_directions():
    rng = np.random.default_rng(30)
    post = BTLSPosterior.from_data(eiv_data(rng, 40, 1.8, 0.5), 0.5)
    g = ground_truth(post)
    q = post.laplace()
    assert kl(g, q).value == math.inf
    back = kl(q, g)
    x = q.sample((200_000,), rng=rng)
    r = q.logpdf(x) - post.logpdf(x)
    assert abs(back.value - r.mean()) < 5 * r.std() / math.sqrt(r.size)
    assert g.sample((3,), rng=0).shape == (3, 1)


def test_higher_dimension_uses_importance_and_monte_carlo():
    rng = np.random.default_rng(31)
    post = NormalPriorTLSPosterior.from_data(
        eiv_data(rng, 200, [1.0, -0.5, 2.0], 0.2), 0.2, np.zeros(3), 10 * np.eye(3)
    )
    g = ground_truth(post, rng=1, size=100_000)
    assert g.log_z_se > 0
    lap = post.laplace()
    a = kl(lap, g, rng=2)
    assert a.method == "monte carlo" and a.se > 0 and a.value > -5 * a.se
    with pytest.raises(NotImplementedError):
        g.sample(3)
    with pytest.raises(ValueError, match="m <= 2"):
        g.grid()


def test_bad_arguments():
    g = ground_truth(fig61(20))
    with pytest.raises(TypeError, match="GroundTruth"):
        kl(g, g)
    with pytest.raises(ValueError, match="dim"):
        kl(g, Normal([0.0, 0.0], np.eye(2)))
    with pytest.raises(TypeError, match="posterior"):
        GroundTruth(Normal([0.0], [[1.0]]))


# ---------------------------------------------------------------------- one kl for all
def test_kl_bingham_bingham_matches_monte_carlo_and_normal_normal_closed_form():
    from bingham_bayes import Bingham

    p = Bingham(np.diag([-6.0, -2.0, 0.0]))
    R = np.linalg.qr(np.random.default_rng(0).normal(size=(3, 3)))[0]
    q = Bingham(R @ np.diag([-3.0, -1.0, 0.0]) @ R.T)
    r = kl(p, q)
    assert r.method == "analytic" and r.se == 0.0
    x = p.sample((200_000,), rng=1)
    d = p.logpdf(x) - q.logpdf(x)
    assert abs(r.value - d.mean()) < 5 * d.std() / math.sqrt(d.size)
    a, b = Normal([0.0, 1.0], [[1.0, 0.3], [0.3, 2.0]]), Normal([0.5, 0.0], np.eye(2))
    y = a.sample((200_000,), rng=2)
    e = a.logpdf(y) - b.logpdf(y)
    assert abs(kl(a, b).value - e.mean()) < 5 * e.std() / math.sqrt(e.size)
    with pytest.raises(ValueError, match="dim"):
        kl(p, Bingham(np.diag([-1.0, 0.0])))
    with pytest.raises(TypeError, match="two Bingham"):
        kl(p, a)


def test_kl_accepts_a_posterior_for_its_ground_truth():
    post = fig61(50)
    q = post.laplace()
    assert kl(q, post).value == pytest.approx(kl(q, ground_truth(post)).value, rel=1e-12)
    assert kl(post, q).value == pytest.approx(kl(ground_truth(post), q).value, rel=1e-12)


def test_ground_truth_of_btls_and_of_a_proper_bgtls():
    from bingham_bayes import BGTLSPosterior

    rng = np.random.default_rng(40)
    b = BTLSPosterior.from_data(eiv_data(rng, 30, 1.8, 0.5), 0.5)
    g = ground_truth(b)
    assert g.normalizer_method == "exact" and g.log_z_se == 0
    assert g.log_z == pytest.approx(b.direction.log_normalizer() - math.log(2.0), rel=1e-14)
    th = np.linspace(0.5, 3.0, 7)
    np.testing.assert_allclose(g.logpdf(th), b.logpdf(th), rtol=1e-12)
    D = eiv_data(rng, 30, 1.8, 0.5)
    p = BGTLSPosterior.from_data(D, 0.5 * np.eye(2), prior=Normal([0.0], [[25.0]]))
    gp = ground_truth(p)
    assert gp.normalizer_method == "quadrature"
    val, _ = integrate.quad(lambda t: math.exp(float(gp.logpdf(t))), -np.inf, np.inf, limit=500)
    assert val == pytest.approx(1.0, abs=1e-9)
    s = gp.sample((500,), rng=0)
    assert s.shape == (500, 1)
    with pytest.raises(ValueError, match="improper"):
        ground_truth(BGTLSPosterior.from_data(D, 0.5 * np.eye(2)))


def test_kl_quadrature_reaches_the_prior_dominated_tails():
    # an informative data set and a wide prior: the posterior's tails beyond 60 Laplace
    # sd are the prior's; KL(p || q) by quadrature must include them (scipy quad check)
    post = NormalPriorTLSPosterior.from_data(
        eiv_data(np.random.default_rng(3), 20, 1.8, 0.5), 0.5, prior=Normal([5.0], [[100.0]])
    )
    g = ground_truth(post)
    q = post.laplace()

    def f(t):
        lp = float(g.logpdf(t))
        return math.exp(lp) * (lp - float(q.logpdf(t)))

    ref = sum(
        integrate.quad(f, a, b, limit=500, epsabs=0, epsrel=1e-12)[0]
        for a, b in ((-np.inf, -20), (-20, 0), (0, 1.9), (1.9, 4), (4, 30), (30, np.inf))
    )
    assert kl(g, q).value == pytest.approx(ref, rel=1e-8)


def test_kl_names_its_arguments_as_the_user_passed_them():
    from bingham_bayes.distributions.bingham import Bingham

    with pytest.raises(ValueError, match=r"`p` and `q` must have the same dimension.*`p` of dim 2"):
        kl(Bingham(np.diag([-1.0, 0.0])), Bingham(np.diag([-1.0, 0.0, 0.0])))  # said `other`
    with pytest.raises(ValueError, match=r"`q` of dim 2"):
        kl(Normal([0.0], [[1.0]]), Normal([0.0, 0.0], np.eye(2)))
    g = ground_truth(fig61(20))
    with pytest.raises(ValueError, match=r"`q` \(the Normal\) of dim 2"):
        kl(g, Normal([0.0, 0.0], np.eye(2)))
