"""Tests of ``fit_check()`` and ``NoiseModelWarning`` (bingham_bayes/distributions/_fit_check.py).

Independent checks: the statistic against a direct residual sum at an independently
computed minimiser (``gtls`` / ``scipy.optimize``), the exact chi-square law for
noise-free regressors, the O(1) bootstrap draw of ``D*'D*`` against simulating the rows,
the per-row bootstrap against the common-Sigma check of the scaled rows where that
reduction is exact (proportional covariances), and the uniformity of the p-values
(Kolmogorov-Smirnov at alpha = 1e-3: false-failure rate 0.1 % per test).
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from scipy import optimize, stats

from bingham_bayes import (
    BGTLSPosterior,
    BTLSPosterior,
    FitCheck,
    NoiseModelWarning,
    Normal,
    NormalPriorTLSPosterior,
    gtls,
    simulate_eiv,
)
from bingham_bayes.distributions import _fit_check as F

ALPHA = 1e-3


def _line(n, rel, rng, *, rows=False):
    s2 = (1.0 - rel) / rel
    if rows:
        rv = s2 * rng.uniform(0.5, 1.5, (n, 2))
        D = simulate_eiv([1.0, 0.5], n, row_var=rv, intercept=True, rng=rng)
        return D, rv
    S = np.diag([s2, s2])
    return simulate_eiv([1.0, 0.5], n, Sigma=S, intercept=True, rng=rng), S


def _direct_q(D, S, theta):
    t = np.append(theta, -1.0)
    r = D @ t
    s = np.einsum("i,nij,j->n", t, S, t) if S.ndim == 3 else np.full(len(D), t @ S @ t)
    return float(np.sum(r * r / s))


def test_statistic_common_sigma_matches_gtls_residual_sum():
    rng = np.random.default_rng(0)
    S = np.array([[0.2, 0.05], [0.05, 0.1]])
    D = simulate_eiv([1.5], 80, Sigma=S, rng=rng)
    fc = BGTLSPosterior.from_data(D, S).fit_check(null="chi2")
    th = gtls(D, S)
    assert fc.statistic == pytest.approx(_direct_q(D, S[None].repeat(80, 0), th), rel=1e-10)
    np.testing.assert_allclose(fc.theta, th, rtol=1e-8)
    assert fc.dof == 79
    assert fc.res_var == pytest.approx(fc.statistic / 79)
    assert fc.pvalue_upper == pytest.approx(stats.chi2.sf(fc.statistic, 79))


def test_statistic_with_intercept_and_normal_prior_is_the_likelihood_minimum():
    rng = np.random.default_rng(1)
    D, S = _line(60, 0.7, rng)
    flat = BGTLSPosterior.from_data(D, S, intercept=True)
    withp = BGTLSPosterior.from_data(D, S, intercept=True, prior=Normal([3.0, 3.0], np.eye(2)))
    Daug = np.column_stack([D[:, 0], np.ones(60), D[:, 1]])
    Saug = np.zeros((3, 3))
    Saug[0, 0], Saug[2, 2] = S[0, 0], S[1, 1]

    def q(th):
        return _direct_q(Daug, np.broadcast_to(Saug, (60, 3, 3)), th)

    ref = optimize.minimize(q, flat.map(), method="Nelder-Mead", options={"xatol": 1e-10,
                                                                         "fatol": 1e-12})
    assert flat.fit_check().statistic == pytest.approx(ref.fun, rel=1e-8)
    # the prior is left out: the same statistic, at the likelihood's minimiser
    assert withp.fit_check().statistic == pytest.approx(ref.fun, rel=1e-8)


def test_statistic_rows_matches_direct_minimisation():
    rng = np.random.default_rng(2)
    D, rv = _line(40, 0.8, rng, rows=True)
    post = BGTLSPosterior.from_data(D, row_var=rv, intercept=True)
    Daug = np.column_stack([D[:, 0], np.ones(40), D[:, 1]])
    Srows = np.zeros((40, 3, 3))
    Srows[:, 0, 0], Srows[:, 2, 2] = rv[:, 0], rv[:, 1]
    ref = optimize.minimize(
        lambda th: _direct_q(Daug, Srows, th), [1.0, 0.5], method="Nelder-Mead",
        options={"xatol": 1e-10, "fatol": 1e-12},
    )
    fc = post.fit_check(null="chi2")
    assert fc.statistic == pytest.approx(ref.fun, rel=1e-8)
    np.testing.assert_allclose(fc.theta, post.map(), rtol=1e-7)


def test_btls_statistics_are_tls_residuals():
    rng = np.random.default_rng(3)
    D = simulate_eiv([1.8], 70, Sigma=0.3 * np.eye(2), rng=rng)
    sv = np.linalg.svd(D, compute_uv=False)
    q_ref = sv[-1] ** 2 / 0.3  # TLS: the smallest singular value squared over s^2
    assert BTLSPosterior.from_data(D, 0.3).fit_check(null="chi2").statistic == pytest.approx(
        q_ref, rel=1e-10
    )
    npt = NormalPriorTLSPosterior.from_data(D, 0.3, prior=Normal([0.0], [[4.0]]))
    assert npt.fit_check(null="chi2").statistic == pytest.approx(q_ref, rel=1e-10)
    # a Bingham prior matrix is left out of the statistic
    phi = BTLSPosterior.conjugate_prior(D[:10] * 1.1, 0.3)
    assert BTLSPosterior.from_data(D, 0.3, prior=phi).fit_check().statistic == pytest.approx(
        q_ref, rel=1e-9
    )


def test_noise_free_regressors_give_the_exact_chi2_law():
    """Sigma_11 = 0: Q is the weighted LS residual sum, exactly chi2(N - m)."""
    rng = np.random.default_rng(4)
    S = np.diag([0.0, 0.5])
    p = []
    for _ in range(300):
        D = simulate_eiv([1.0, -2.0], 12, Sigma=S, intercept=True, rng=rng)
        fc = BGTLSPosterior.from_data(D, S, intercept=True).fit_check()
        assert fc.null == "chi2"  # auto: no noisy regressor
        X = np.column_stack([D[:, 0], np.ones(12)])
        res = D[:, 1] - X @ np.linalg.lstsq(X, D[:, 1], rcond=None)[0]
        assert fc.statistic == pytest.approx(res @ res / 0.5, rel=1e-9)
        p.append(fc.pvalue_lower)
    assert stats.kstest(p, "uniform").pvalue > ALPHA


def test_bootstrap_gram_draw_matches_row_simulation():
    """D*'D* drawn from (A, Wishart) has the law of (D_hat + E)'(D_hat + E)."""
    rng = np.random.default_rng(5)
    D, S = _line(15, 0.6, rng)
    d = F._ingredients(BGTLSPosterior.from_data(D, S, intercept=True))
    q, th = F._minimum(d)
    t = np.append(th, -1.0)
    fast = F._bootstrap_gram(d, t, 3000, np.random.default_rng(6))
    # rows with the same (corrected) Gram matrix, then explicit noise
    n = 3
    St = d.Sigma @ t
    P = np.eye(n) - np.outer(St, t) / (t @ St)
    G = P @ d.M @ P.T - (d.n - d.m) * (P @ d.Sigma @ P.T)
    lam, V = np.linalg.eigh(0.5 * (G + G.T))
    R = np.sqrt(np.maximum(lam, 0))[:, None] * V.T
    U, _ = np.linalg.qr(rng.standard_normal((15, n)))
    Dhat = U @ R
    Sh = F._psd_sqrt(d.Sigma)
    slow = []
    for _ in range(3000):
        Ds = Dhat + rng.standard_normal((15, n)) @ Sh.T
        slow.append(F._qmin_gram(Ds.T @ Ds, d.Sigma)[0])
    assert stats.ks_2samp(fast, slow).pvalue > ALPHA


@pytest.mark.parametrize(
    ("n", "rel", "rows"),
    [
        (300, 0.5, False),
        (10, 0.5, False),
        (20, 0.3, False),
        (10, 0.9, True),
        (20, 0.3, True),
        (300, 0.5, True),
    ],
)
def test_pvalues_are_uniform(n, rel, rows):
    rng = np.random.default_rng(7 + n)
    reps = 300
    p = []
    for _ in range(reps):
        D, S = _line(n, rel, rng, rows=rows)
        post = (
            BGTLSPosterior.from_data(D, row_var=S, intercept=True)
            if rows
            else BGTLSPosterior.from_data(D, S, intercept=True)
        )
        try:
            fc = post.fit_check()
        except ValueError:  # no finite mode (about 1 % at reliability 0.3, N = 20): no check
            continue
        assert fc.null == ("bootstrap" if n - 2 < F.BOOTSTRAP_BELOW else "chi2")
        p.append(fc.pvalue_lower)
    assert stats.kstest(p, "uniform").pvalue > ALPHA


def test_rows_bootstrap_is_the_common_sigma_bootstrap_of_the_scaled_rows():
    # per-row covariances proportional to one matrix (Sigma_i = c_i Sigma): Q of the rows
    # scaled by sqrt(w_i / mean w), w_i = 1 / t'Sigma_i t at the MAP, with the common
    # covariance sum w_i Sigma_i / sum w_i is Q itself for every theta, so the per-row
    # check must be the common-Sigma check of those rows (fitted independently here)
    rng = np.random.default_rng(21)
    n = 25
    c = rng.uniform(0.3, 3.0, n)
    rv = np.outer(c, [0.8, 1.3])
    D = simulate_eiv([1.0, 0.5], n, row_var=rv, intercept=True, rng=rng)
    rows = BGTLSPosterior.from_data(D, row_var=rv, intercept=True)
    d = F._ingredients(rows)
    t = np.append(rows.map(), -1.0)
    w = 1.0 / np.einsum("i,nij,j->n", t, d.S, t)
    Sb = np.einsum("n,nij->ij", w, d.S) / w.sum()
    common = BGTLSPosterior.from_data(d.D * np.sqrt(w / w.mean())[:, None], Sb)
    np.testing.assert_allclose(common.map(), rows.map(), rtol=1e-8)
    a = rows.fit_check(null="bootstrap", rng=5)
    b = common.fit_check(null="bootstrap", rng=5)
    assert a.null == b.null == "bootstrap"
    np.testing.assert_allclose(a.statistic, b.statistic, rtol=1e-8)
    np.testing.assert_allclose([a.null_mean, a.null_dof, a.pvalue_lower],
                               [b.null_mean, b.null_dof, b.pvalue_lower], rtol=1e-6)


def test_btls_small_n_bootstrap_pvalues_uniform():
    rng = np.random.default_rng(8)
    p = []
    for _ in range(300):
        D = simulate_eiv([1.0], 10, Sigma=0.5 * np.eye(2), rng=rng)
        p.append(BTLSPosterior.from_data(D, 0.5).fit_check().pvalue_lower)
    assert stats.kstest(p, "uniform").pvalue > ALPHA


def test_result_object_and_determinism():
    rng = np.random.default_rng(9)
    D, S = _line(30, 0.7, rng)
    post = BGTLSPosterior.from_data(D, S, intercept=True)
    a, b = post.fit_check(), post.fit_check()
    assert isinstance(a, FitCheck) and a == b  # fixed default seed
    assert a.null == "bootstrap" and a.size == 400
    assert post.fit_check(rng=1) != a
    r = repr(a)
    assert r.startswith("FitCheck(statistic=") and "res_var=" in r and "null='bootstrap'" in r
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.pvalue = 0.5
    assert 0.0 <= a.pvalue <= 1.0
    assert a.pvalue == pytest.approx(min(1.0, 2 * min(a.pvalue_lower, a.pvalue_upper)))


def test_bad_input():
    rng = np.random.default_rng(10)
    D, S = _line(30, 0.7, rng)
    post = BGTLSPosterior.from_data(D, S, intercept=True)
    with pytest.raises(ValueError, match="`null`"):
        post.fit_check(null="exact")
    with pytest.raises(ValueError, match="`size`"):
        post.fit_check(size=5)
    with pytest.raises(TypeError, match="`size`"):
        post.fit_check(size=100.0)
    with pytest.raises(TypeError):
        post.fit_check("chi2")  # keyword-only
    forget = BGTLSPosterior.from_data(D, S, intercept=True, forgetting=0.99)
    with pytest.raises(ValueError, match="forgetting"):
        forget.fit_check()
    tiny = BGTLSPosterior.from_data(D[:2], S, intercept=True)
    with pytest.raises(ValueError, match="more rows than parameters"):
        tiny.fit_check()


def _warnings_of(fn):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        fn()
    return [x for x in w if issubclass(x.category, NoiseModelWarning)]


def test_sd_given_as_variance_warns_once_on_first_map_not_on_construction():
    rng = np.random.default_rng(11)
    sd = rng.uniform(0.2, 0.3, (50, 2))
    D = simulate_eiv([1.0, 0.5], 50, row_var=sd**2, intercept=True, rng=rng)
    w = _warnings_of(lambda: BGTLSPosterior.from_data(D, row_var=sd, intercept=True))
    assert not w  # lazy construction
    post = BGTLSPosterior.from_data(D, row_var=sd, intercept=True)
    w = _warnings_of(post.map)
    assert len(w) == 1
    msg = str(w[0].message)
    for words in ("res_var", "variances", "units", "noise_scale='unknown'", "intrinsic-scatter"):
        assert words in msg
    assert "too LARGE" in msg
    assert not _warnings_of(post.map) and not _warnings_of(post.interval)  # once
    other = BGTLSPosterior.from_data(D, row_var=sd, intercept=True)
    assert len(_warnings_of(other.interval)) == 1  # interval first also warns


def test_right_noise_and_the_other_classes():
    rng = np.random.default_rng(12)
    D = simulate_eiv([1.0], 200, Sigma=0.2 * np.eye(2), rng=rng)
    assert not _warnings_of(BTLSPosterior.from_data(D, 0.2).map)
    w = _warnings_of(BTLSPosterior.from_data(D, 0.2 / 5).map)  # noise understated
    assert len(w) == 1 and "too SMALL" in str(w[0].message)
    pri = Normal([0.0], [[10.0]])
    assert len(_warnings_of(NormalPriorTLSPosterior.from_data(D, 0.2 * 5, prior=pri).interval)) == 1
    assert not _warnings_of(NormalPriorTLSPosterior.from_data(D, 0.2, prior=pri).map)


def test_warning_skips_where_the_check_does_not_apply():
    rng = np.random.default_rng(13)
    D, S = _line(30, 0.7, rng)
    # forgetting weights: no check, no warning even with a wrong Sigma
    assert not _warnings_of(BGTLSPosterior.from_data(D, S / 100, forgetting=0.95).map)
