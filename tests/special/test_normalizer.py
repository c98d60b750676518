"""Bingham normaliser vs independent computations.

References are computed here, in the test, by methods that share no code with the
package:

* d = 2: mpmath quadrature over the angle, ``c = int_0^{2pi} exp(l1 cos^2 + l2 sin^2)``.
* d = 3: mpmath quadrature of the 1-D representation (x3 = t, the azimuth integrated
  by a Bessel function)
  ``c = 2 pi int_{-1}^{1} exp(l3 t^2 + (l1+l2)(1-t^2)/2) I0((l1-l2)(1-t^2)/2) dt``.
* d = 4: Hopf coordinates, ``x = (r cos a, r sin a, s cos b, s sin b)``, ``u = r^2``,
  ``c = 2 pi^2 int_0^1 g12(u) g34(1-u) du`` with
  ``g_ab(u) = exp((la+lb) u/2) I0((la-lb) u/2)``.
* d = 5..10, low concentration: the moment series
  ``E_unif[exp(q)] = sum_n E[(sum l_i z_i^2)^n] / (n! 2^n (d/2)_n)`` with Gaussian
  ``z`` (moments from the cumulants ``2^(j-1) (j-1)! sum l_i^j``), in mpmath, after
  shifting so that every eigenvalue is >= 0 (all terms positive).
* d = 5..10, high concentration: the dimension recursion
  ``c_d(l) = int_{-1}^{1} exp(l_d t^2) (1-t^2)^((d-3)/2) c_{d-1}((1-t^2) l_{1:d-1}) dt``
  by scipy quadrature, a consistency check anchored at d = 3 by the mpmath reference.
"""

import functools
import math

import mpmath as mp
import numpy as np
import pytest
from scipy import integrate

from bingham_bayes.special import normalizer as nz
from tests._fd import central_step


def _hp(fn):
    """Run an mpmath reference at 30 digits whatever the global precision is."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with mp.workdps(30):
            return fn(*args, **kwargs)

    return wrapper


# Breakpoints clustering at both ends of [0, 1] for peaked integrands.
_BREAKS = sorted(
    {0.0, 1.0, *[10.0**-k for k in range(1, 12)], *[1 - 10.0**-k for k in range(1, 12)]}
)


def _mp_quad(f):
    pts = [mp.mpf(p) for p in _BREAKS]
    return mp.quad(f, pts)


@_hp
def ref_d2(lam):
    l1, l2 = (mp.mpf(v) for v in lam)
    top = max(l1, l2)
    # symmetric in the four quadrants: 4 int_0^{pi/2}; breakpoints map [0,1] -> [0, pi/2]
    val = 4 * _mp_quad(
        lambda u: (
            mp.exp(l1 * mp.cos(u * mp.pi / 2) ** 2 + l2 * mp.sin(u * mp.pi / 2) ** 2 - top)
            * mp.pi
            / 2
        )
    )
    return float(mp.log(val) + top)


@_hp
def ref_d3(lam):
    l1, l2, l3 = (mp.mpf(v) for v in lam)
    top = max(l1, l2, l3)

    def g(t):
        u = 1 - t * t
        a = abs(l1 - l2) * u / 2
        return mp.exp(l3 * t * t + (l1 + l2) * u / 2 + a - top) * mp.besseli(0, a) * mp.exp(-a)

    return float(mp.log(4 * mp.pi * _mp_quad(g)) + top)


@_hp
def ref_d4(lam):
    l1, l2, l3, l4 = (mp.mpf(v) for v in lam)
    top = max(l1, l2, l3, l4)

    def gab(la, lb, u):
        a = abs(la - lb) * u / 2
        return mp.exp((la + lb) * u / 2 + a) * mp.besseli(0, a) * mp.exp(-a)

    val = _mp_quad(lambda u: gab(l1, l2, u) * gab(l3, l4, 1 - u) * mp.exp(-top))
    return float(mp.log(2 * mp.pi**2 * val) + top)


@_hp
def ref_series(lam):
    lam = [mp.mpf(v) for v in lam]
    terms = int(3 * (max(lam) - min(lam))) + 80  # terms decay like spread^n / n!
    d = len(lam)
    low = min(lam)
    lp = [v - low for v in lam]  # >= 0
    kappa = [
        2 ** (j - 1) * mp.factorial(j - 1) * sum(v**j for v in lp) for j in range(1, terms + 1)
    ]
    mom = [mp.mpf(1)]
    for n in range(1, terms + 1):  # moments from cumulants
        mom.append(
            sum(mp.binomial(n - 1, j - 1) * kappa[j - 1] * mom[n - j] for j in range(1, n + 1))
        )
    total = mp.mpf(0)
    for n in range(terms + 1):
        total += mom[n] / (mp.factorial(n) * mp.mpf(2) ** n * mp.rf(mp.mpf(d) / 2, n))
    log_area = mp.log(2) + mp.mpf(d) / 2 * mp.log(mp.pi) - mp.loggamma(mp.mpf(d) / 2)
    return float(log_area + mp.log(total) + low)


def ref_recursion(lam):
    """c_d from c_{d-1} (package contour) by 1-D quadrature; lam[-1] is the top eigenvalue."""
    lam = np.asarray(lam, float)
    d = lam.size
    top = lam.max()
    lam = lam - top

    def integrand(t):
        u = 1.0 - t * t
        inner = nz.log_normalizer_contour(u * lam[:-1]) if u > 0 else nz.log_sphere_area(d - 1)
        return math.exp(lam[-1] * t * t + 0.5 * (d - 3) * math.log(max(u, 1e-300)) + inner)

    pts = [1 - 10.0**-k for k in range(1, 10)]
    val, _ = integrate.quad(integrand, 0.0, 1.0, points=pts, limit=500, epsabs=0, epsrel=1e-13)
    return math.log(2 * val) + top


# ----------------------------------------------------------------- exact values

CONC = [0.0, 1e-3, 0.5, 3.0, 40.0, 1e3, 1e5, 1e7]


def test_uniform_is_sphere_area():
    for d in range(2, 11):
        area = 2 * math.pi ** (d / 2) / math.gamma(d / 2)
        assert nz.log_normalizer_contour(np.zeros(d)) == pytest.approx(math.log(area), abs=1e-12)
        assert float(nz.log_normalizer(np.zeros(d))) == pytest.approx(math.log(area), abs=1e-12)
    assert math.exp(nz.log_normalizer([0.0, 0.0])) == pytest.approx(2 * math.pi, rel=1e-14)
    assert math.exp(nz.log_normalizer([0.0, 0.0, 0.0])) == pytest.approx(4 * math.pi, rel=1e-13)


@pytest.mark.parametrize("k", CONC + [1e8])
def test_d2_bessel_and_contour_vs_mpmath(k):
    lam = [0.0, -k]
    ref = ref_d2(lam) if k <= 1e5 else None
    bessel = nz.log_normalizer_bessel(lam)
    contour = nz.log_normalizer_contour(lam)
    if ref is not None:
        assert abs(bessel - ref) < 1e-12
    # Bessel closed form in mpmath (independent of scipy's ive)
    with mp.workdps(30):
        exact = float(mp.log(2 * mp.pi * mp.besseli(0, mp.mpf(k) / 2)) - mp.mpf(k) / 2)
    assert abs(bessel - exact) < 1e-12
    assert abs(contour - exact) < 1e-10


D3_CASES = [(0.0, -a, -b) for a in CONC for b in CONC if b >= a and (a, b) != (0.0, 0.0)][::2] + [
    (0.0, -1e3, -1e3 - 1e-3),  # nearly repeated
    (0.0, 0.0, -1e7),  # repeated top eigenvalue
    (3.0, -2e6, 7.0),  # unsorted, shifted
    (0.0, -1e8, -1e8),
]


@pytest.mark.parametrize("lam", D3_CASES)
def test_d3_contour_vs_mpmath(lam):
    ref = ref_d3(lam)
    assert abs(nz.log_normalizer_contour(lam) - ref) < 1e-10
    assert abs(float(nz.log_normalizer(lam)) - ref) < 1e-10


D4_CASES = [
    (0.0, 0.0, 0.0, -1.0),
    (0.0, -0.5, -3.0, -40.0),
    (0.0, -40.0, -40.0, -40.0),
    (0.0, 0.0, -1e3, -1e5),
    (0.0, -1e7, -1e7, -1e7),
    (0.0, -1.0, -1e4, -1e7),
    (0.0, 0.0, 0.0, -1e7),
    (-5.0, 2.0, -7e5, 2.0),
]


@pytest.mark.parametrize("lam", D4_CASES)
def test_d4_contour_vs_mpmath(lam):
    ref = ref_d4(lam)
    assert abs(nz.log_normalizer_contour(lam) - ref) < 1e-10


SERIES_CASES = [
    (0.0, -1.0, -2.0, -3.0, -4.0),
    (0.0, 0.0, -10.0, -10.0, -30.0, -30.0),
    (0.0, -0.1, -0.2, -5.0, -8.0, -13.0, -21.0),
    (0.0,) * 4 + (-20.0,) * 4,
    (0.0, -1.0, -1.0, -2.0, -3.0, -5.0, -8.0, -13.0, -21.0, -34.0),
]


@pytest.mark.parametrize("lam", SERIES_CASES)
def test_higher_d_vs_series(lam):
    ref = ref_series(lam)
    assert abs(nz.log_normalizer_contour(lam) - ref) < 1e-10


RECURSION_CASES = [
    (-1e8, -1e5, -30.0, 0.0, 0.0),
    (-1e7,) * 5 + (0.0,),
    (-1e8, -1e6, -1e4, -1e2, -1.0, -0.01, 0.0),
    (-1e3, -1e3, -1e3, -1e3, -1e3, -1e3, -1e3, 0.0),
    (-1e8, -1e8, -1e8, -1e8, -5.0, -5.0, -5.0, -5.0, -1e-3, 0.0),
]


# the reference quadrature may warn about round-off at 1e-13; the 1e-8 check still holds
@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
@pytest.mark.parametrize("lam", RECURSION_CASES)
def test_higher_d_vs_recursion(lam):
    assert abs(nz.log_normalizer_contour(lam) - ref_recursion(lam)) < 1e-8


def test_shift_property_and_batching():
    rng = np.random.default_rng(1)
    lam = -(10 ** rng.uniform(-2, 7, size=(20, 5)))
    base = nz.log_normalizer_contour(lam)
    for c in (-1e3, 2.5, 1e6):
        np.testing.assert_allclose(nz.log_normalizer_contour(lam + c), base + c, rtol=0, atol=1e-9)
    each = np.array([nz.log_normalizer_contour(row) for row in lam])
    np.testing.assert_allclose(base, each, rtol=0, atol=1e-14)


def test_finite_everywhere_in_range():
    rng = np.random.default_rng(2)
    for d in range(2, 11):
        lam = -(10 ** rng.uniform(-8, 8, size=(200, d))) * (rng.random((200, d)) < 0.8)
        lam[:5] = -1e8
        lam[5:10] = 0.0
        for fn in (nz.log_normalizer_contour, nz.grad_log_normalizer, nz.hess_log_normalizer):
            assert np.all(np.isfinite(fn(lam)))
        for order in (1, 2, 3):
            assert np.all(np.isfinite(nz.log_normalizer_saddlepoint(lam, order)))


# ----------------------------------------------------------------- derivatives


@_hp
def ref_d3_moment(lam):
    """E[x3^2] for d = 3 by mpmath quadrature (same representation as ref_d3)."""
    l1, l2, l3 = (mp.mpf(v) for v in lam)
    top = max(l1, l2, l3)

    def g(t, power):
        u = 1 - t * t
        a = abs(l1 - l2) * u / 2
        return (
            t**power
            * mp.exp(l3 * t * t + (l1 + l2) * u / 2 + a - top)
            * mp.besseli(0, a)
            * mp.exp(-a)
        )

    return float(_mp_quad(lambda t: g(t, 2)) / _mp_quad(lambda t: g(t, 0)))


@pytest.mark.parametrize(
    "lam", [(0.0, -1.0, -5.0), (-40.0, 0.0, -3.0), (0.0, -1e3, -1e6), (-1e7, 0.0, -1e7)]
)
def test_gradient_is_second_moment_mpmath(lam):
    # put each eigenvalue last in turn so that E[x_i^2] is the t^2 moment
    grad = nz.grad_log_normalizer(lam)
    assert grad.sum() == pytest.approx(1.0, abs=1e-13)
    for i in range(3):
        perm = [j for j in range(3) if j != i] + [i]
        ref = ref_d3_moment([lam[j] for j in perm])
        assert abs(grad[i] - ref) < 1e-10


@pytest.mark.parametrize("d", [2, 3, 5, 8])
def test_gradient_and_hessian_vs_finite_differences(d):
    rng = np.random.default_rng(d)
    lam = np.concatenate([[0.0], -(10 ** rng.uniform(-1, 2, size=d - 1))])
    g = nz.grad_log_normalizer(lam)
    h = nz.hess_log_normalizer(lam)
    # the log normalizer's derivatives (second moments, in [0, 1]) change on a unit scale of
    # the concentrations: step from the error model (tests/_fd.py)
    eps = float(central_step(1.0, abs(nz.log_normalizer_contour(lam))))
    for i in range(d):
        e = np.zeros(d)
        e[i] = eps
        fd = (nz.log_normalizer_contour(lam + e) - nz.log_normalizer_contour(lam - e)) / (2 * eps)
        assert abs(fd - g[i]) < 1e-8
        fdg = (nz.grad_log_normalizer(lam + e) - nz.grad_log_normalizer(lam - e)) / (2 * eps)
        np.testing.assert_allclose(h[:, i], fdg, atol=1e-7)
    np.testing.assert_allclose(h.sum(axis=1), 0.0, atol=1e-12)
    assert np.linalg.eigvalsh(h)[0] > -1e-12


def test_d2_gradient_bessel_vs_contour():
    for k in (0.0, 0.3, 7.0, 1e4, 1e8):
        lam = np.array([-k, 0.0])
        gb = nz.grad_log_normalizer(lam)  # Bessel ratio for d = 2
        _, lp = nz._shifted(lam)
        f, fi, _ = nz._contour_terms(lp, 1)
        gc = 0.5 / lp - fi / f
        np.testing.assert_allclose(gb, gc, atol=1e-12)


def test_high_concentration_moments_are_gaussian_limit():
    # For kappa -> inf, E[x_i^2] -> 1 / (2 kappa_i) (tangent-plane Gaussian).
    lam = np.array([-1e8, -4e7, 0.0])
    g = nz.grad_log_normalizer(lam)
    np.testing.assert_allclose(g[:2], 0.5 / np.array([1e8, 4e7]), rtol=1e-6)


# ----------------------------------------------------------------- approximations


# documented worst-case errors of orders 2 and 3 by dimension (normalizer docstring)
SPA_BOUNDS = {
    2: (0.053, 0.045),
    3: (0.063, 0.058),
    4: (0.069, 0.066),
    5: (0.074, 0.071),
    6: (0.077, 0.074),
    7: (0.079, 0.078),
    8: (0.081, 0.080),
    9: (0.083, 0.082),
    10: (0.085, 0.083),
}


@pytest.mark.parametrize("d", [2, 3, 4, 6, 10])
def test_saddlepoint_within_documented_bounds(d):
    rng = np.random.default_rng(10 + d)
    lam = -(10 ** rng.uniform(-3, 8, size=(300, d))) * (rng.random((300, d)) < 0.9)
    # plus the worst family: one zero eigenvalue and d - 1 equal ones
    family = -np.outer(np.logspace(-3, 8, 200), np.r_[0.0, np.ones(d - 1)])
    lam = np.vstack([lam, family])
    exact = nz.log_normalizer_contour(lam)
    b2, b3 = SPA_BOUNDS[d]
    bounds = {1: 0.1534 + 0.002, 2: b2 + 0.002, 3: b3 + 0.002}
    errs = {}
    for order, bound in bounds.items():
        errs[order] = np.max(np.abs(nz.log_normalizer_saddlepoint(lam, order) - exact))
        assert errs[order] < bound
    # the bounds are attained (within 0.01): they are not loose
    assert errs[1] > 0.1534 - 0.01 and errs[2] > b2 - 0.01 and errs[3] > b3 - 0.01


def test_monte_carlo_agrees_within_5_se():
    rng = np.random.default_rng(3)
    for lam in ([0.0, -1.0, -2.0], [0.0, -0.5, -0.5, -3.0], [1.0, 0.0, 0.0, 0.0, -2.0, -2.0]):
        est, se = nz.log_normalizer_mc(lam, 200_000, rng=rng)
        assert abs(est - nz.log_normalizer_contour(lam)) < 5 * se


# ----------------------------------------------------------------- bad input


def test_bad_input():
    with pytest.raises(ValueError, match="lam"):
        nz.log_normalizer([1.0])
    with pytest.raises(ValueError, match="finite"):
        nz.log_normalizer([0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="method"):
        nz.log_normalizer([0.0, 1.0, 2.0], method="quadrature")
    with pytest.raises(ValueError, match="d = 2"):
        nz.log_normalizer_bessel([0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="order"):
        nz.log_normalizer_saddlepoint([0.0, 1.0], order=4)
    with pytest.raises(ValueError, match="`n`"):
        nz.log_normalizer_mc([0.0, 1.0], 1)


def test_saddle_shift_solves_its_equation_and_is_bounded():
    rng = np.random.default_rng(40)
    for d in (2, 3, 6, 10):
        lam = -(10 ** rng.uniform(-3, 8, size=(50, d))) * (rng.random((50, d)) < 0.8) + 1e6
        s = nz.saddle_shift(lam)
        kappa = lam.max(axis=1, keepdims=True) - lam
        np.testing.assert_allclose(np.sum(0.5 / (kappa + s[:, None]), axis=1), 1.0, rtol=1e-13)
        assert np.all((s >= 0.5) & (s <= d / 2))


# ----------------------------------------------------------------- every dimension
#
# Documented accuracy of the contour method: |error of log c| <= 1e-12 + 1e-15 |log c|
# (the second term is the round-off of assembling a large log c from its terms),
# verified for every d <= 1000; the references below are exact closed forms evaluated by
# mpmath (or, for random spectra, the inversion integral at 90 digits on a contour of
# its own) and share no code with the package.


def _tol(ref):
    return 1e-12 + 1e-15 * abs(ref)


def _mp_log_area(d):
    return mp.log(2) + mp.mpf(d) / 2 * mp.log(mp.pi) - mp.loggamma(mp.mpf(d) / 2)


def test_uniform_is_sphere_area_for_every_d_up_to_1000():
    # c(0) = |S^(d-1)|: the most spread-out case of its dimension
    worst = 0.0
    for d in range(2, 1001):
        with mp.workdps(30):
            ref = float(_mp_log_area(d))
        worst = max(worst, abs(nz.log_normalizer_contour(np.zeros(d)) - ref) / _tol(ref))
    assert worst < 1.0


@_hp
def ref_two_level(d, k, a):
    """Eigenvalues 0 (k times) and -a (d - k times).

    On the uniform sphere U = sum of the d - k squared coordinates ~ Beta((d-k)/2, k/2),
    so c = |S^(d-1)| E[exp(-a U)] = |S^(d-1)| 1F1((d-k)/2; d/2; -a).
    """
    val = mp.hyp1f1(mp.mpf(d - k) / 2, mp.mpf(d) / 2, -mp.mpf(a))
    return float(_mp_log_area(d) + mp.log(val))


# two eigenvalue levels are the extreme cases of the contour's truncation bound (see the
# module notes), hence the adversarial family
TWO_LEVEL = [
    (d, k, a)
    for d in (3, 7, 12, 20, 30, 50, 100, 200, 500, 1000)
    for k in sorted({1, 2, d // 2, d - 1})
    for a in (1e-3, 0.7, 9.0, 30.0, 150.0, 1e4, 1e8)
]


@pytest.mark.parametrize("d,k,a", TWO_LEVEL)
def test_two_level_vs_kummer_function(d, k, a):
    lam = np.r_[np.zeros(k), np.full(d - k, -a)]
    ref = ref_two_level(d, k, a)
    assert abs(nz.log_normalizer_contour(lam) - ref) < _tol(ref)


@_hp
def ref_three_level(sizes, b, g):
    """Eigenvalues 0, -b, -g with multiplicities na, nb, nc (exact 1-D integral).

    (U_A, U_B, U_C) ~ Dirichlet(na/2, nb/2, nc/2) on the uniform sphere; given U_C = u,
    U_B = (1 - u) V with V ~ Beta(nb/2, na/2), so
    E[exp(-b U_B - g U_C)] = int Beta(u; nc/2, (na+nb)/2) e^{-g u}
    1F1(nb/2; (na+nb)/2; -b (1 - u)) du; breakpoints at the peak of the Beta x exp
    factor and multiples of its width. Returns the value and the quadrature's own
    relative error estimate.
    """
    na, nb, nc = (mp.mpf(s) for s in sizes)
    b, g = mp.mpf(b), mp.mpf(g)
    p, q = nc / 2, (na + nb) / 2
    logbeta = mp.loggamma(p) + mp.loggamma(q) - mp.loggamma(p + q)

    def integrand(u):
        if u <= 0 or u >= 1:
            return mp.mpf(0)
        return mp.exp(
            (p - 1) * mp.log(u) + (q - 1) * mp.log(1 - u) - logbeta - g * u
        ) * mp.hyp1f1(nb / 2, (na + nb) / 2, -b * (1 - u))

    pts = {mp.mpf(0), mp.mpf(1)} | {mp.mpf(10) ** -k for k in range(1, 16)}
    pts |= {1 - mp.mpf(10) ** -k for k in range(1, 16)}
    if p > 1:  # peak of u^(p-1) (1-u)^(q-1) e^(-g u), the root of a quadratic
        s_ = g + p + q - 2
        top = 2 * (p - 1) / (s_ + mp.sqrt(s_ * s_ - 4 * g * (p - 1)))
        width = 1 / mp.sqrt((p - 1) / top**2 + max(q - 1, 0) / (1 - top) ** 2)
        pts |= {top + k * width for k in (-20, -10, -4, -2, -1, 0, 1, 2, 4, 10, 20, 40)}
    val, err = mp.quad(integrand, sorted(u for u in pts if 0 <= u <= 1), error=True)
    return float(_mp_log_area(int(na + nb + nc)) + mp.log(val)), float(err / val)


THREE_LEVEL = [
    ((1, 1, 1), 3.0, 40.0),
    ((2, 5, 3), 0.5, 1e3),
    ((5, 5, 20), 2.0, 8.0),
    ((10, 40, 50), 0.3, 60.0),
    ((50, 100, 150), 1.0, 3.0),
]


@pytest.mark.parametrize("sizes,b,g", THREE_LEVEL)
def test_three_level_vs_integral(sizes, b, g):
    lam = np.concatenate([np.zeros(sizes[0]), np.full(sizes[1], -b), np.full(sizes[2], -g)])
    ref, ref_err = ref_three_level(sizes, b, g)
    assert ref_err < 1e-15  # the reference itself is converged
    assert abs(nz.log_normalizer_contour(lam) - ref) < _tol(ref)


def ref_inversion_mp(lam, n=300, dps=90):
    """log c by the Laplace inversion integral in mpmath: 90 digits, Talbot's classical
    scale (rho = n, 300 nodes) instead of the package's per-row contour."""
    lam = [mp.mpf(float(v)) for v in lam]
    with mp.workdps(dps):
        top = max(lam)
        d = len(lam)
        # shift so that sum 1/(2 lp) = 1 (any shift > max lam is valid; this one is cheap)
        s = mp.findroot(lambda s: sum(1 / (2 * (top - v + s)) for v in lam) - 1, mp.mpf(d) / 4)
        lp = [top - v + s for v in lam]
        A, B, C, D = (mp.mpf(x) for x in ("0.5017", "0.6407", "-0.6122", "0.2645"))
        tot = mp.mpf(0)
        for k in range(n // 2):
            th = mp.mpf(2 * k + 1) * mp.pi / n
            cot = mp.cot(B * th)
            z = n * (A * th * cot + C + 1j * D * th)
            dz = n * (A * (cot - B * th / mp.sin(B * th) ** 2) + 1j * D)
            tot += mp.exp(z) * mp.fprod((1 + z / q) ** -0.5 for q in lp) * dz
        f = mp.im(tot) * 2 / n
        return float(top + s + mp.log(2) + mp.mpf(d) / 2 * mp.log(mp.pi)
                     - sum(mp.log(q) for q in lp) / 2 + mp.log(f))


@pytest.mark.parametrize("d,seed", [(5, 0), (20, 1), (60, 2), (200, 3), (200, 4)])
def test_random_spectra_vs_high_precision_inversion(d, seed):
    rng = np.random.default_rng(seed)
    # concentrations spread over 1e-2 .. 1e4, some exactly zero
    lam = -(10 ** rng.uniform(-2, 4, d)) * (rng.random(d) < 0.8)
    ref = ref_inversion_mp(lam)
    assert abs(nz.log_normalizer_contour(lam) - ref) < _tol(ref)


def test_batch_with_mixed_node_counts_equals_rows():
    # rows of one batch can need different contours; each must equal its own evaluation
    d = 60
    lam = np.zeros((4, d))
    lam[1, 1:] = -1e4  # concentrated: small contour
    lam[2, 30:] = -5.0
    lam[3] = -np.linspace(0, 200, d)
    batch = nz.log_normalizer_contour(lam)
    each = [nz.log_normalizer_contour(row) for row in lam]
    np.testing.assert_allclose(batch, each, rtol=0, atol=1e-13)
    each = [nz.grad_log_normalizer(row) for row in lam]
    np.testing.assert_allclose(nz.grad_log_normalizer(lam), each, rtol=0, atol=1e-13)


@pytest.mark.parametrize("d", [3, 11, 40, 150, 500])
def test_moments_at_zero_concentration_every_range(d):
    # E[x_i^2] = 1/d; Cov(x_i^2, x_j^2) = (2 delta_ij + 1) / (d (d + 2)) - 1 / d^2
    g = nz.grad_log_normalizer(np.zeros(d))
    np.testing.assert_allclose(g, 1.0 / d, rtol=1e-11, atol=0)
    h = nz.hess_log_normalizer(np.zeros(d))
    ref = (2 * np.eye(d) + 1) / (d * (d + 2)) - 1.0 / d**2
    np.testing.assert_allclose(h, ref, rtol=0, atol=1e-11 / d)


@pytest.mark.parametrize("d,k,a", [(20, 3, 9.0), (100, 10, 150.0), (500, 250, 0.7), (200, 1, 30.0)])
def test_two_level_gradient_vs_kummer_ratio(d, k, a):
    # sum over the d - k concentrated coordinates of E[x_i^2] = -d log c / da
    #   = (alpha / beta) 1F1(alpha + 1; beta + 1; -a) / 1F1(alpha; beta; -a)
    lam = np.r_[np.zeros(k), np.full(d - k, -a)]
    g = nz.grad_log_normalizer(lam)
    with mp.workdps(30):
        al, be = mp.mpf(d - k) / 2, mp.mpf(d) / 2
        ref = float(al / be * mp.hyp1f1(al + 1, be + 1, -a) / mp.hyp1f1(al, be, -a))
    assert abs(g[k:].sum() - ref) < 1e-12
    assert abs(g.sum() - 1.0) < 1e-13


def test_high_d_concentrated_is_in_range():
    # d = 5000 concentrated on 5 directions: a small contour suffices
    d = 5000
    lam = np.r_[np.zeros(5), np.full(d - 5, -1e6)]
    ref = ref_two_level(d, 5, 1e6)
    assert abs(nz.log_normalizer_contour(lam) - ref) < _tol(ref)


def test_outside_the_range_is_refused():
    lam = np.zeros((2, 5000))  # nearly uniform in 5000 dimensions
    lam[0, 5:] = -1e6
    for fn in (nz.log_normalizer_contour, nz.grad_log_normalizer, nz.hess_log_normalizer):
        with pytest.raises(ValueError, match=r"`lam` \(row \(1,\)\) is outside the range"):
            fn(lam)
    with pytest.raises(ValueError, match="`lam` is outside the range"):
        nz.log_normalizer(np.zeros(5000))


@pytest.mark.parametrize("spread", [1e2, 1.99e3, 2.01e3, 1e4, 1e8, 2e9, 1e10, 1e12, 1e20, 1e100,
                                    1e300])  # fmt: skip
def test_bessel_closed_form_at_any_spread(spread):
    """d = 2, also where scipy.special.ive returns NaN (a > ~1.07e9): finite and exact.

    Reference: mpmath's besseli at 40 + log10(spread) digits, log c = log 2 pi + max(lam)
    + log(e^-a I0(a)), a = spread / 2; the smaller moment E[x_1^2] = (1 - I1(a)/I0(a)) / 2
    (relative error about 2 a eps from the ratio below a = 1e3, the expansion above).
    """
    with mp.workdps(40 + int(math.log10(spread))):  # log I0(a) - a cancels log10(a) digits
        a = mp.mpf(spread) / 2
        i0 = mp.besseli(0, a)
        ref = float(mp.log(2 * mp.pi) + mp.log(i0) - a)
        ref_m = float((1 - mp.besseli(1, a) / i0) / 2)
    lam = np.array([-spread, 0.0])
    got = nz.log_normalizer(lam)
    assert abs(got - ref) <= 1e-12 + 1e-15 * abs(ref)
    m = nz.grad_log_normalizer(lam)
    assert np.isfinite(m).all() and abs(m[0] - ref_m) <= 3e-12 * ref_m
    assert abs(m.sum() - 1.0) < 1e-15


@pytest.mark.parametrize("spread", [1e12, 1e50, 1e100, 1e150])
def test_contour_at_huge_spread_matches_the_asymptotics(spread):
    """One concentration s -> inf on S^2: c -> sqrt(pi/s) c_2(-1, 0), error O(1/s)."""
    c2 = math.log(2 * math.pi) - 0.5 + float(mp.log(mp.besseli(0, 0.5)))
    ref = 0.5 * math.log(math.pi / spread) + c2
    got = nz.log_normalizer(np.array([-spread, -1.0, 0.0]))
    assert abs(got - ref) <= 1e-12 + 1e-15 * abs(ref) + 2.0 / spread


def test_contour_beyond_its_spread_is_refused():
    with pytest.raises(ValueError, match=r"`lam`: the eigenvalue spread 1e\+200 exceeds 1e\+150"):
        nz.log_normalizer(np.array([-1e200, -1.0, 0.0]))
    with pytest.raises(ValueError, match="exceeds"):
        nz.grad_log_normalizer(np.array([-1e200, -1.0, 0.0]))


# ----------------------------------------------- one eigenvalue apart, high d

@_hp
def ref_one_apart(d, kappa):
    """lam = (kappa, 0, ..., 0): c = |S^(d-1)| 1F1(1/2; d/2; kappa), and d log c / d kappa
    = E[x_1^2] = (1/d) 1F1(3/2; d/2 + 1; kappa) / 1F1(1/2; d/2; kappa)."""
    k = mp.mpf(kappa)
    f = mp.hyp1f1(mp.mpf(1) / 2, mp.mpf(d) / 2, k)
    g = mp.hyp1f1(mp.mpf(3) / 2, mp.mpf(d) / 2 + 1, k) / (d * f)
    return float(_mp_log_area(d) + mp.log(f)), float(g)


# the heavy branch point of the d - 1 equal eigenvalues sits near the end of the contour
# for kappa about 0.6-0.9 d: the phase rule adds nodes there (module notes); and at
# kappa ~ d the sum needs extended precision. The default run takes every seventh
# kappa of a 0.02 d grid; the full grid runs as `slow`.
_APART_GRID = [
    (d, kappa) for d in (60, 100, 150, 200) for kappa in np.linspace(0.02 * d, 2 * d, 100)
]
ONE_APART = [
    (200, 128.49372384937237),  # the reported point
    (100, 77.82),
    *_APART_GRID[::7],
    *[pytest.param(d, k, marks=pytest.mark.slow) for i, (d, k) in enumerate(_APART_GRID) if i % 7],
]


@pytest.mark.parametrize("d,kappa", ONE_APART)
def test_one_eigenvalue_apart_vs_kummer(d, kappa):
    lam = np.r_[kappa, np.zeros(d - 1)]
    ref, gref = ref_one_apart(d, kappa)
    assert abs(nz.log_normalizer_contour(lam) - ref) < _tol(ref)
    g = nz.grad_log_normalizer(lam)
    assert abs(g[0] - gref) < _tol(ref)
    assert abs(g.sum() - 1.0) < _tol(ref)  # the gradient's documented accuracy


def test_one_eigenvalue_apart_batched_equals_rows():
    # the phase rule and the extended-precision pass act per row inside a batch
    lam = np.zeros((3, 200))
    lam[0, 0], lam[1, 0], lam[2, 0] = 128.49372384937237, 188.95, 3.0
    batch = nz.log_normalizer_contour(lam)
    each = [nz.log_normalizer_contour(row) for row in lam]
    # |log c| ~ 240: batched and single-row sums round differently at 1e-15 |log c|
    np.testing.assert_allclose(batch, each, rtol=2e-15, atol=1e-13)
    np.testing.assert_allclose(
        nz.grad_log_normalizer(lam), [nz.grad_log_normalizer(r) for r in lam], rtol=0, atol=1e-13
    )
