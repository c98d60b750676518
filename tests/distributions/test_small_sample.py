"""The small-sample correction of the default EIV interval (distributions/_small_sample.py).

Independent checks: the degrees of freedom from the
raw data by hand (centred moments, the noise variance, (N - m) kappa^2); the slope's sd
ratio is the Student-t quantile ratio; the intercept's is the t ratio at the Welch-
Satterthwaite dof of its normal part a and its slope-propagated part b (a and b from the
covariance by hand); no correction for noise-free regressors or with a Normal prior; the
correction tends to 1 as N grows. Statistical (slow): at reliability 0.3, N = 50 the
default covers slope and intercept within 5 binomial SE of 0.95 over 1000 data sets
(false-failure rate about 6e-7 per coefficient); a data set whose GTLS estimate has no
EIV interval (EIVUnavailableError) counts as a miss.
"""

import numpy as np
import pytest
from scipy import stats

from bingham_bayes import BGTLSPosterior, EIVUnavailableError, Normal
from bingham_bayes.approx.eiv import eiv_covariance, eiv_normal
from bingham_bayes.distributions import _small_sample
from bingham_bayes.tls import NoSolutionError

Z975 = stats.norm.ppf(0.975)


def _line(N, rel, seed, rows=False):
    rng = np.random.default_rng(seed)
    x = 1.0 + rng.standard_normal(N)
    sd = np.sqrt((1 - rel) / rel)
    sx = sd * (rng.uniform(0.5, 1.5, N) if rows else np.ones(N))
    sy = sd * (rng.uniform(0.5, 1.5, N) if rows else np.ones(N))
    D = np.column_stack([x + sx * rng.standard_normal(N),
                         1.5 * x + 0.5 + sy * rng.standard_normal(N)])
    return D, np.column_stack([sx, sy]) ** 2


def test_dof_by_hand_common_sigma():
    D, V = _line(50, 0.3, 0)
    post = BGTLSPosterior.from_data(D, np.diag(V[0]), intercept=True)
    xc = D[:, 0] - D[:, 0].mean()
    mxx = xc @ xc / 50
    kappa = (mxx - V[0, 0]) / mxx
    np.testing.assert_allclose(_small_sample.dof(post), max(1.0, 48 * kappa**2), rtol=1e-10)


def test_dofs_by_hand_two_noisy_regressors():
    # each noisy coefficient's dof from its own column's reliability (centred moments,
    # its noise variance), and each slope's sd ratio its own t quantile ratio
    rng = np.random.default_rng(5)
    N, s2 = 60, 1.5
    X = rng.standard_normal((N, 2)) @ np.linalg.cholesky([[1.0, 0.5], [0.5, 1.0]]).T
    D = np.column_stack([X + np.sqrt(s2) * rng.standard_normal((N, 2)),
                         X @ [1.5, -0.7] + 0.5 + np.sqrt(s2) * rng.standard_normal(N)])
    post = BGTLSPosterior.from_data(D, s2 * np.eye(3), intercept=True)
    Xc = D[:, :2] - D[:, :2].mean(axis=0)
    kappa = 1.0 - s2 / np.mean(Xc**2, axis=0)
    nu = np.maximum(1.0, (N - 3) * kappa**2)
    np.testing.assert_allclose(_small_sample.dofs(post), nu, rtol=1e-10)
    assert _small_sample.dof(post) == pytest.approx(nu.min(), rel=1e-10)
    ratio = np.sqrt(np.diag(eiv_normal(post).cov) / np.diag(eiv_covariance(post)))
    np.testing.assert_allclose(ratio[:2], stats.t.ppf(0.975, nu) / Z975, rtol=1e-10)


def test_slope_t_ratio_and_intercept_welch_satterthwaite_dof():
    D, V = _line(50, 0.3, 1)
    post = BGTLSPosterior.from_data(D, np.diag(V[0]), intercept=True)
    V1 = eiv_covariance(post)
    V2 = eiv_normal(post).cov
    nu = _small_sample.dof(post)
    assert np.isfinite(nu)
    np.testing.assert_allclose(np.sqrt(V2[0, 0] / V1[0, 0]), stats.t.ppf(0.975, nu) / Z975,
                               rtol=1e-10)
    # the intercept: a normal part a (known) plus the slope's propagated part b (nu dof);
    # Welch-Satterthwaite: nu_eff = (a + b)^2 / (a^2 / inf + b^2 / nu)
    b = V1[1, 0] ** 2 / V1[0, 0]
    a = V1[1, 1] - b
    nu_eff = (a + b) ** 2 / (b**2 / nu)
    np.testing.assert_allclose(np.sqrt(V2[1, 1] / V1[1, 1]),
                               stats.t.ppf(0.975, nu_eff) / Z975, rtol=1e-10)
    np.testing.assert_allclose(_small_sample.equivalent_dofs(post, V1), [nu, nu_eff],
                               rtol=1e-10)
    # correlation kept
    np.testing.assert_allclose(V2[0, 1] / np.sqrt(V2[0, 0] * V2[1, 1]),
                               V1[0, 1] / np.sqrt(V1[0, 0] * V1[1, 1]), rtol=1e-12)


def test_no_correction_without_regressor_noise_or_with_a_normal_prior():
    D, V = _line(50, 0.3, 2)
    exact = BGTLSPosterior.from_data(D, np.diag([0.0, V[0, 1]]), intercept=True)
    np.testing.assert_array_equal(eiv_normal(exact).cov, eiv_covariance(exact))
    pri = BGTLSPosterior.from_data(D, np.diag(V[0]), intercept=True,
                                   prior=Normal([1.0, 0.0], 100.0 * np.eye(2)))
    np.testing.assert_array_equal(eiv_normal(pri).cov, eiv_covariance(pri))


def test_correction_vanishes_with_n():
    ratios = []
    for N in (50, 500, 5000):
        D, V = _line(N, 0.5, 3, rows=True)
        post = BGTLSPosterior.from_data(D, row_var=V, intercept=True)
        ratios.append(eiv_normal(post).cov[0, 0] / eiv_covariance(post)[0, 0] - 1)
    assert ratios[0] > ratios[1] > ratios[2] > 0
    # order 1 / nu: about (1 + z^2) / (2 nu) on the variance, nu = (N - m) kappa^2
    nu = _small_sample.dof(post)
    np.testing.assert_allclose(ratios[2], (1 + Z975**2) / (2 * nu), rtol=0.05)


@pytest.mark.slow
@pytest.mark.parametrize("rows", [False, True])
def test_default_covers_at_reliability_0_3_n_50(rows):
    rng_seed = 1234 + rows
    hits = []
    for k in range(1000):
        D, V = _line(50, 0.3, rng_seed * 10_000 + k, rows=rows)
        post = (BGTLSPosterior.from_data(D, row_var=V, intercept=True) if rows
                else BGTLSPosterior.from_data(D, np.diag(V[0]), intercept=True))
        try:
            lo, hi = post.interval(0.95)
        except (EIVUnavailableError, NoSolutionError):  # no finite mode (3 in 1000): a miss
            hits.append(np.array([False, False]))
            continue
        hits.append((lo <= [1.5, 0.5]) & ([1.5, 0.5] <= hi))
    cov = np.mean(hits, axis=0)
    assert np.all(np.abs(cov - 0.95) < 5 * np.sqrt(0.95 * 0.05 / 1000)), cov
