"""No silent wrong answer from the posteriors, and plain words for natural mistakes.

References are independent: a direct one-dimensional minimisation along the exact row's
constraint, the closed-form limit of the kernel at infinity, the Cauchy quantile.
"""

import warnings

import numpy as np
import pytest
from scipy import optimize

from bingham_bayes import BGTLSPosterior, BTLSPosterior, Normal, NormalPriorTLSPosterior, gtls
from bingham_bayes.distributions.bgtls import simulate_eiv
from bingham_bayes.tls import NoSolutionError


def _line(seed, N=40):
    rng = np.random.default_rng(seed)
    xt = np.linspace(0.0, 10.0, N)
    return np.c_[xt + 0.2 * rng.standard_normal(N), 1.5 + 0.8 * xt + 0.3 * rng.standard_normal(N)]


# ------------------------------------------------------------ one near-exact row
@pytest.mark.parametrize("seed", [3, 4, 5, 6, 7])
def test_near_exact_row_map_is_the_optimum(seed):
    D = _line(seed)
    v = np.tile([0.04, 0.09], (40, 1))
    v[0] = 1e-30
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and no misleading warning
        post = BGTLSPosterior.from_data(D, row_var=v, intercept=True)
        theta = post.map()
    # reference: the line through the exact point (x0, y0), slope by 1-D minimisation
    # of the other 39 rows' objective (row 0's own term is below 1e-30 there)
    x0, y0 = D[0]

    def rest(b):
        th = np.array([b, y0 - b * x0])
        r = D[1:, 1] - th[0] * D[1:, 0] - th[1]
        return 0.5 * np.sum(r**2 / (0.09 + th[0] ** 2 * 0.04))

    b = optimize.minimize_scalar(rest, bracket=(0.0, 2.0), tol=1e-12).x
    ref = np.array([b, y0 - b * x0])
    np.testing.assert_allclose(theta, ref, rtol=1e-7)
    assert -post.log_kernel(theta) == pytest.approx(rest(b), rel=1e-10)
    # heteroscedastic gtls shares the fix
    S = np.zeros((40, 3, 3))
    S[:, 0, 0], S[:, 2, 2] = v[:, 0], v[:, 1]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        np.testing.assert_allclose(gtls(np.c_[D[:, 0], np.ones(40), D[:, 1]], S), ref, rtol=1e-7)


# ------------------------------------------------------------ no finite mode
def _vertical(seed=1, N=50):
    # x is pure noise, y varies widely: the best "line" is the vertical x = 0
    rng = np.random.default_rng(seed)
    sx = rng.uniform(0.5, 1.5, N)
    D = np.c_[sx * rng.standard_normal(N), 10 * rng.standard_normal(N)]
    return D, np.c_[sx**2, np.full(N, 0.01)]


@pytest.mark.parametrize("intercept", [False, True])
def test_flat_prior_without_finite_mode_says_so(intercept):
    D, v = _vertical()
    post = BGTLSPosterior.from_data(D, row_var=v, intercept=intercept)
    with pytest.raises(NoSolutionError, match="no finite mode.*proper `prior`"):
        post.map()
    with pytest.raises(NoSolutionError, match="no finite mode.*proper `prior`"):
        post.interval()
    # the remedy works: a proper prior gives a finite MAP
    prior = Normal(np.zeros(post.dim), 100.0 * np.eye(post.dim))
    proper = BGTLSPosterior.from_data(D, row_var=v, intercept=intercept, prior=prior)
    assert np.all(np.abs(proper.map()) < 1e3)


def test_flat_prior_limit_at_infinity_is_the_closed_form():
    # m = 1: the kernel tends to -1/2 sum x_i^2 / sx_i^2 as |theta| -> inf
    D, v = _vertical()
    post = BGTLSPosterior.from_data(D, row_var=v)
    lim = -0.5 * np.sum(D[:, 0] ** 2 / v[:, 0])
    assert post.log_kernel([1e8]) == pytest.approx(lim, rel=1e-6)
    assert post.log_kernel([1e8]) > post.log_kernel([1.0])


def test_finite_mode_close_to_vertical_is_kept():
    # a steep but finite slope (10) is a genuine mode
    D = simulate_eiv([10.0], 200, Sigma=np.diag([0.01, 0.01]), rng=0)
    v = np.tile([0.01, 0.01], (200, 1))
    assert BGTLSPosterior.from_data(D, row_var=v).map()[0] == pytest.approx(10.0, rel=0.05)


# ------------------------------------------------------------ confidence 1 - 2**-53
def _three():
    D = simulate_eiv([1.5], 200, Sigma=0.1 * np.eye(2), rng=0)
    return [
        BGTLSPosterior.from_data(D, 0.1 * np.eye(2)),
        BTLSPosterior.from_data(D, 0.1),
        NormalPriorTLSPosterior.from_data(D, 0.1, prior=Normal([1.0], [[1.0]])),
    ]


@pytest.mark.parametrize("i", [0, 1, 2])
def test_confidence_too_close_to_one_is_refused(i):
    post = _three()[i]
    with pytest.raises(ValueError, match="`confidence` = 1 - 1.11e-16 is too close to 1"):
        post.interval(1 - 2**-53)
    lo, hi = post.interval(1 - 2**-52)  # the largest level whose quantiles are finite
    assert np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))


# ------------------------------------------------------------ intercept flag
@pytest.mark.parametrize("bad", ["no", [0], 0, 1, None, "False"])
def test_intercept_must_be_a_bool(bad):
    D = _line(3)
    with pytest.raises(TypeError, match="`intercept` must be True or False"):
        BGTLSPosterior.from_data(D, [0.04, 0.09], intercept=bad)
    with pytest.raises(TypeError, match="`intercept` must be True or False"):
        BTLSPosterior.from_data(D, 0.1, intercept=bad)
    with pytest.raises(TypeError, match="`intercept` must be True or False"):
        NormalPriorTLSPosterior.from_data(D, 0.1, prior=Normal([1.0], [[1.0]]), intercept=bad)


def test_numpy_bool_intercept_is_accepted():
    D = _line(3)
    a = BGTLSPosterior.from_data(D, [0.04, 0.09], intercept=np.True_).map()
    b = BGTLSPosterior.from_data(D, [0.04, 0.09], intercept=True).map()
    np.testing.assert_array_equal(a, b)
    assert BTLSPosterior.from_data(D, 0.1, intercept=np.False_).dim == 1


# ------------------------------------------------------------ BTLS far out
def test_btls_logpdf_far_out_is_finite_and_right():
    D = simulate_eiv([1.5], 200, Sigma=0.1 * np.eye(2), rng=0)
    post = BTLSPosterior.from_data(D, 0.1)
    # far out the Rayleigh quotient tends to Omega_11 and the Jacobian to -log theta^2
    Om = post.Omega
    for th in (1e155, 1e300):
        ref = Om[0, 0] - np.log(th) * 2 - post.log_normalizer()
        assert post.logpdf([th]) == pytest.approx(ref, rel=1e-12)


def test_btls_noise_swamping_the_data_gives_an_interval_or_a_clear_error():
    x = np.linspace(0.0, 1.0, 50)
    post = BTLSPosterior.from_data(np.c_[x, x], 1e200)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the EIV fallback says why it falls back
        lo, hi = post.interval()
    # the data say nothing: the posterior is the Jacobian's, a standard Cauchy
    np.testing.assert_allclose([lo[0], hi[0]], [-12.706204736, 12.706204736], rtol=1e-6)
    with pytest.raises(ValueError, match="overflows double precision"):
        post.interval(method="eiv")


# ------------------------------------------------------------ plain words in from_data
def test_transposed_data_is_named():
    D = _line(3)
    v = np.tile([0.04, 0.09], (40, 1))
    for kw in ({"row_var": v}, {"row_var": v.T}, {"Sigma": np.eye(2)}, {"Sigma": 0.1}):
        with pytest.raises(ValueError, match=r"looks transposed.*pass `D.T`"):
            BGTLSPosterior.from_data(D.T, **kw)


def test_zero_output_variance_is_said_in_plain_words():
    D = _line(3)
    Dc = np.c_[np.full(40, 3.0), D[:, 1]]  # a constant x column as well
    with pytest.raises(ValueError, match="output .* zero variance"):
        BGTLSPosterior.from_data(Dc, row_var=np.c_[np.full(40, 0.04), np.zeros(40)])
    with pytest.raises(ValueError, match="output .* zero variance"):
        BGTLSPosterior.from_data(D, np.diag([0.04, 0.0]))


def test_constant_column_with_intercept_is_named():
    D = _line(3)
    Dc = np.c_[np.full(40, 3.0), D[:, 1]]
    with pytest.raises(ValueError, match="column 0 of `D` is constant.*duplicates the intercept"):
        BGTLSPosterior.from_data(Dc, np.diag([0.04, 0.09]), intercept=True)
    D1 = np.c_[D[:, 0], np.ones(40), D[:, 1]]
    with pytest.raises(ValueError, match="column 1 of `D` is a column of ones.*intercept"):
        BGTLSPosterior.from_data(D1, np.diag([0.04, 0.0, 0.09]), intercept=True)
    # without intercept=True the ones column is the intercept: accepted
    theta = BGTLSPosterior.from_data(D1, np.diag([0.04, 0.0, 0.09])).map()
    np.testing.assert_allclose(
        theta, BGTLSPosterior.from_data(D, [0.04, 0.09], intercept=True).map(), rtol=1e-12
    )
