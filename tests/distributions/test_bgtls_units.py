"""B-GTLS posterior: units and offsets of error-free columns, and the overall scale of the
variances, never matter (the MAP and the default interval transform exactly as the
units do, up to the rounding of the data themselves).

Reference: the same posterior in the original units, mapped by the exact linear change of
parameters; and :func:`bingham_bayes.tls.gtls` on the transformed data.
"""

import math

import numpy as np
import pytest
from scipy import stats

from bingham_bayes.approx.eiv import eiv_covariance, eiv_normal, eiv_terms
from bingham_bayes.distributions.bgtls import BGTLSPosterior
from bingham_bayes.tls import gtls

EPS = np.finfo(float).eps
N = 200


def _data():
    rng = np.random.default_rng(0)
    xt = rng.uniform(0, 10, N)
    z = rng.uniform(-1, 1, N)
    y = 1.5 * xt + 0.7 * z + 2.0 + rng.normal(0, 0.3**0.5, N)
    x = xt + rng.normal(0, 0.4**0.5, N)
    return x, z, y


SIGMA = np.diag([0.4, 0.0, 0.0, 0.3])  # [x, z, 1, y]: z and the ones column error-free


@pytest.mark.parametrize(
    "a,c", [(1e6, 0.0), (1e-3, 0.0), (1.0, 1e4), (1.0, 1e5), (1e3, 1e4), (1.0, -1e5)]
)
def test_error_free_column_units_and_offset(a, c):
    x, z, y = _data()
    base = BGTLSPosterior.from_data(np.c_[x, z, np.ones(N), y], SIGMA)
    D = np.c_[x, a * z + c, np.ones(N), y]
    post = BGTLSPosterior.from_data(D, SIGMA)
    # y = tx x + tz z + t1 = tx x + (tz / a) z' + (t1 - c tz / a): theta' = T theta
    T = np.array([[1.0, 0.0, 0.0], [0.0, 1.0 / a, 0.0], [0.0, -c / a, 1.0]])
    # the first-order EIV covariance transforms with T; the default interval's
    # small-sample correction scales each coordinate by its own quantile (an error-free
    # coefficient's mix of normal and t parts changes with the parametrisation), so only
    # the noisy coefficient's default interval is compared across units below
    mu, cov = T @ base.map(), T @ eiv_covariance(base) @ T.T
    sd = np.sqrt(np.diag(cov))
    # the data carry an absolute rounding of eps |z'| per entry: relative to the spread of
    # z that is eps * kappa; the reduction by QR adds a small multiple of it
    kappa = float(np.max(np.abs(D[:, 1])) / np.std(D[:, 1]))
    tol = 2e-13 + 30 * EPS * kappa  # 2e-13: the round-off of the base problem itself
    np.testing.assert_array_less(np.abs(post.map() - mu) / sd, tol)
    np.testing.assert_array_less(np.abs(post.map() - gtls(D, SIGMA)) / sd, tol)
    got = eiv_covariance(post)
    np.testing.assert_array_less(np.abs(got - cov) / np.outer(sd, sd), tol)
    # the Laplace approximation (the exact posterior of the noise-free block) likewise
    lap, lap0 = post.laplace(), base.laplace()
    lcov = T @ lap0.cov @ T.T
    lsd = np.sqrt(np.diag(lcov))
    np.testing.assert_array_less(np.abs(lap.cov - lcov) / np.outer(lsd, lsd), tol)
    # the default interval of the noisy coefficient (T leaves it as it is) in the new units
    lo, hi = post.interval(0.95)
    lo0, hi0 = base.interval(0.95)
    sd0 = math.sqrt(eiv_normal(base).cov[0, 0])
    np.testing.assert_array_less(abs(lo[0] - lo0[0]) / sd0, tol + 1e-14)
    np.testing.assert_array_less(abs(hi[0] - hi0[0]) / sd0, tol + 1e-14)


@pytest.mark.parametrize("scale", [1e-25, 1e-100, 1e-200])
def test_overall_scale_of_the_variances(scale):
    # the kernel t'Omega t / t'Sigma t is homogeneous of degree -1 in Sigma: the MAP is
    # unchanged, the curvature H scales with 1 / scale and the EIV term C not at all, so
    # the sandwich is scale H^-1 + scale^2 H^-1 C H^-1 with H, C of the unscaled posterior
    x, _, y = _data()
    D = np.c_[x, y]
    S = np.diag([0.4, 0.3])
    base = BGTLSPosterior.from_data(D, S, intercept=True)
    post = BGTLSPosterior.from_data(D, S * scale, intercept=True)
    np.testing.assert_allclose(post.map(), base.map(), rtol=1e-13)
    np.testing.assert_allclose(post.map(), gtls(np.c_[x, np.ones(N), y], np.diag([0.4, 0, 0.3])))
    terms = eiv_terms(base)
    Hi = np.linalg.inv(terms["H"])
    ref = scale * Hi + scale**2 * Hi @ terms["C"] @ Hi
    np.testing.assert_allclose(eiv_covariance(post), ref, rtol=1e-11)
    # the default interval: normal quantiles of the (small-sample corrected) EIV normal
    lo, hi = post.interval(0.95)
    half = stats.norm.ppf(0.975) * np.sqrt(np.diag(eiv_normal(post).cov))
    # endpoints are the MAP +- half: exact to the rounding of MAP + half
    atol = 4 * EPS * np.max(np.abs(post.map()))
    np.testing.assert_allclose(hi - lo, 2 * half, rtol=1e-9, atol=atol)


def test_map_of_a_factored_posterior_survives_updates():
    # the triangular factor is carried through update(): batch and recursive agree
    x, z, y = _data()
    D = np.c_[x, z + 1e5, np.ones(N), y]
    batch = BGTLSPosterior.from_data(D, SIGMA)
    rec = BGTLSPosterior.from_data(D[:50], SIGMA).update(D[50:])
    sd = np.sqrt(np.diag(eiv_normal(batch).cov))
    np.testing.assert_array_less(np.abs(rec.map() - batch.map()) / sd, 1e-8)
