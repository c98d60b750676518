"""Recursive estimates against batch solutions of the same data, and forgetting.

* without forgetting each estimate converges to the batch MAP (``BGTLSPosterior``,
  ``BTLSPosterior``, ``NormalPriorTLSPosterior``, ridge regression) and its covariance
  to the batch Laplace / VB covariance;
* with forgetting each estimator tracks the parameter jump of the thesis's section 6.4
  (theta [3, 0.5, 8] -> [-2, 3, 10], x ~ N(0, 3 I), noise eq. 6.15) and its error after
  the jump falls faster than without forgetting.
"""

import warnings

import numpy as np
import pytest
from _recursive_data import SIGMA_615, THETA_2, jump_data, tls_data

from bingham_bayes import tls
from bingham_bayes.distributions.bgtls import BGTLSPosterior
from bingham_bayes.distributions.btls import BTLSPosterior, NormalPriorTLSPosterior
from bingham_bayes.recursive import BRGTLS, IILRTLS, LRTLS, RGTLS, RLS, RTLS, VBRTLS
from bingham_bayes.simulate import simulate_eiv


def _weights(n, lam):
    return lam ** np.arange(n - 1, -1, -1, dtype=float)


# ---------------------------------------------------------------------- RLS: exact
@pytest.mark.parametrize(("lam", "forget_prior"), [(1.0, False), (0.99, False), (0.99, True)])
def test_rls_equals_weighted_ridge_regression(lam, forget_prior):
    rng = np.random.default_rng(0)
    N, m = 400, 3
    X = rng.normal(size=(N, m)) * [1.0, 3.0, 0.3]
    y = X @ [1.0, -2.0, 0.5] + 0.3 * rng.normal(size=N)
    theta0 = np.array([0.5, 0.0, 2.0])
    P0 = np.diag([10.0, 0.1, 2.0])
    est = RLS(m, theta0=theta0, P0=P0, forgetting=lam, forget_prior=forget_prior, noise_var=0.09)
    for k, row in enumerate(np.column_stack([X, y]), start=1):
        est.update(row)
        if k in (1, 7, 100, N):
            w = _weights(k, lam)
            c = lam**k if forget_prior else 1.0
            R = c * np.linalg.inv(P0) + (X[:k] * w[:, None]).T @ X[:k]
            b = c * np.linalg.solve(P0, theta0) + (X[:k] * w[:, None]).T @ y[:k]
            np.testing.assert_allclose(est.estimate, np.linalg.solve(R, b), rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(est.P, np.linalg.inv(R), rtol=1e-8, atol=1e-14)
    np.testing.assert_allclose(est.posterior.cov, 0.09 * np.linalg.inv(R), rtol=1e-8)
    assert RLS(m).posterior is None


# ---------------------------------------------------------------------- inverse iteration
def _lag(est_cls, make, D, Sigma, Phi, checkpoints):
    """Distance of the recursive estimate to the batch MAP, in Laplace standard deviations."""
    est = make()
    out, k0 = [], 0
    for k in checkpoints:
        est.update_many(D[k0:k])
        k0 = k
        post = BGTLSPosterior.from_data(D[:k], Sigma, prior=Phi)
        lap = post.laplace()
        z = np.linalg.solve(np.linalg.cholesky(lap.cov), est.estimate - lap.mean)
        out.append(float(np.linalg.norm(z)))
    return est, post, out


@pytest.mark.parametrize("name", ["RTLS", "RGTLS", "BRGTLS"])
def test_inverse_iteration_estimators_converge_to_batch_map(name):
    D = jump_data(4000, 0, seed=1)
    c = 1e6
    Phi = -0.5 / c * np.eye(4)  # the regularisation P0 = c I as a conjugate prior
    Sigma = np.eye(4) if name == "RTLS" else SIGMA_615
    make = {
        "RTLS": lambda: RTLS(3, P0=c),
        "RGTLS": lambda: RGTLS(SIGMA_615, P0=c),
        "BRGTLS": lambda: BRGTLS(SIGMA_615, P0=c),
    }[name]
    est, post, lag = _lag(None, make, D, Sigma, Phi, [200, 1000, 4000])
    assert lag[-1] < 1e-2  # within 1 % of a posterior standard deviation
    assert lag[-1] < lag[0]
    # the recursively carried data matrix is the batch one
    np.testing.assert_allclose(est.Omega, post.Omega, rtol=1e-10, atol=1e-9)
    if name == "RTLS":  # the regularisation 1/c is negligible: the plain TLS solution
        assert np.all(np.abs(est.estimate - tls.tls(D)) < 1e-2 * post.laplace().std)
    if name == "BRGTLS":
        # Laplace precision at the estimate: the batch formula at the same point...
        np.testing.assert_allclose(est.precision, -post.hess_log_kernel(est.estimate), rtol=1e-9)
        # ... and close to the batch Laplace at the exact MAP (the KL of Fig. 6.5)
        assert post.laplace().kl(est.posterior) < 1e-4


def test_brgtls_with_conjugate_prior_matches_batch_posterior():
    prior_rows = jump_data(30, 0, seed=7)
    Phi = -0.5 * prior_rows.T @ prior_rows
    D = jump_data(3000, 0, seed=3)
    est = BRGTLS(SIGMA_615, prior=Phi)
    # the default start is the prior's mode
    np.testing.assert_allclose(est.estimate, tls.gtls(prior_rows, SIGMA_615), rtol=1e-10)
    est.update_many(D)
    post = BGTLSPosterior.from_data(D, SIGMA_615, prior=Phi)
    lap = post.laplace()
    assert np.all(np.abs(est.estimate - lap.mean) < 3e-2 * lap.std)
    assert lap.kl(est.posterior) < 1e-3


def test_iilrtls_converges_to_btls_map_and_laplace():
    s2 = 0.5
    D = tls_data(2000, theta=[1.8, -0.7], noise_var=s2, seed=4)
    est = IILRTLS(2, noise_var=s2, theta0=[5.0, 5.0]).update_many(D)
    post = BTLSPosterior.from_data(D, s2)
    lap = post.laplace(jacobian=False)
    assert np.all(np.abs(est.estimate - lap.mean) < 3e-2 * lap.std)
    assert lap.kl(est.posterior) < 1e-3
    # Bingham prior: the same as a prior block of data rows
    rows = tls_data(20, theta=[1.0, 0.0], noise_var=s2, seed=5)
    Phi = BTLSPosterior.conjugate_prior(rows, s2)
    est = IILRTLS(2, noise_var=s2, prior=Phi).update_many(D)
    post = BTLSPosterior.from_data(np.concatenate([rows, D]), s2)
    lap = post.laplace(jacobian=False)
    assert np.all(np.abs(est.estimate - lap.mean) < 3e-2 * lap.std)
    # the default start is the prior's mode (the TLS solution of the prior rows)
    np.testing.assert_allclose(
        IILRTLS(2, noise_var=s2, prior=Phi).estimate, tls.tls(rows), rtol=1e-9
    )


def test_lrtls_converges_to_normal_prior_map_and_laplace():
    s2 = 0.25
    D = tls_data(500, theta=1.8, noise_var=s2, seed=6)  # thesis Tab. 6.1 prior
    est = LRTLS([5.0], [[100.0]], noise_var=s2)
    post = None
    for k in (10, 100, 500):
        est.update_many(D[est.n_samples : k])
        post = NormalPriorTLSPosterior.from_data(D[:k], s2, [5.0], [[100.0]])
    lap = post.laplace()
    assert abs(est.estimate[0] - lap.mean[0]) < 1e-3 * lap.std[0]
    assert lap.kl(est.posterior) < 1e-6
    # m = 2 with a correlated prior, two LM trials per sample
    D2 = tls_data(800, theta=[1.8, -0.7], noise_var=s2, seed=7)
    mu_p, S_p = np.array([0.0, 1.0]), np.array([[4.0, 1.0], [1.0, 2.0]])
    est = LRTLS(mu_p, S_p, noise_var=s2, i_max=2).update_many(D2)
    lap = NormalPriorTLSPosterior.from_data(D2, s2, mu_p, S_p).laplace()
    assert np.all(np.abs(est.estimate - lap.mean) < 1e-3 * lap.std)
    assert lap.kl(est.posterior) < 1e-6


@pytest.mark.parametrize("i_max", [1, 10])
def test_vbrtls_converges_to_batch_vb(i_max):
    s2 = 0.25
    D = tls_data(500, theta=1.8, noise_var=s2, seed=8)
    est = VBRTLS(5.0, 100.0, noise_var=s2, i_max=i_max).update_many(D)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vb = NormalPriorTLSPosterior.from_data(D, s2, [5.0], [[100.0]]).vb()
    q = est.posterior
    assert abs(q.mean[0] - vb.mean[0]) < 1e-3 * vb.std[0]
    np.testing.assert_allclose(q.cov, vb.cov, rtol=1e-3)
    assert q.kl(vb) < 1e-6


# ---------------------------------------------------------------------- forgetting
TRACKERS = {
    "RLS": lambda lam: RLS(3, forgetting=lam),
    "RTLS": lambda lam: RTLS(3, forgetting=lam),
    "RGTLS": lambda lam: RGTLS(SIGMA_615, forgetting=lam),
    "BRGTLS": lambda lam: BRGTLS(SIGMA_615, forgetting=lam),
    "IILRTLS": lambda lam: IILRTLS(3, noise_var=1.0, forgetting=lam),
    "LRTLS": lambda lam: LRTLS(np.zeros(3), 100.0 * np.eye(3), noise_var=1.0, forgetting=lam),
}


# What each estimator converges to on one regime's data (LS, TLS and B-TLS assume a
# noise model other than eq. 6.15 and are biased; B-GTLS is consistent).
_TARGET = {
    "RLS": lambda D: tls.ls(D[:, :-1], D[:, -1]),
    "RTLS": tls.tls,
    "RGTLS": lambda D: tls.gtls(D, SIGMA_615),
    "BRGTLS": lambda D: tls.gtls(D, SIGMA_615),
    "IILRTLS": tls.tls,
    "LRTLS": tls.tls,
}


def _errors(est, D, targets, k1):
    err = np.empty(len(D))
    for k, d in enumerate(D):
        est.update(d)
        err[k] = np.linalg.norm(est.estimate - targets[k >= k1])
    return err


@pytest.mark.parametrize("name", list(TRACKERS))
def test_forgetting_tracks_the_section_6_4_jump(name):
    # B-RGTLS (the algorithm of Fig. 6.8) on the thesis's exact setting; the others on
    # half the samples with half the memory (1 / (1 - lambda)), to keep the suite fast.
    k1, lam = (5000, 0.999) if name == "BRGTLS" else (2500, 0.998)
    D = jump_data(k1, k1, seed=0)
    targets = (_TARGET[name](D[:k1]), _TARGET[name](D[k1:]))
    e_keep = _errors(TRACKERS[name](1.0), D, targets, k1)
    e_forget = _errors(TRACKERS[name](lam), D, targets, k1)
    jump = np.linalg.norm(targets[1] - targets[0])
    # after the jump the forgetting estimator's error falls faster ...
    for lo, hi in [(1.2, 1.4), (1.4, 1.6), (1.8, 2.0)]:
        w = slice(int(lo * k1), int(hi * k1))
        assert e_forget[w].mean() < 0.5 * e_keep[w].mean()
    # ... and it ends near the new regime's value (memory 1 / (1 - lambda) = k1 / 5)
    assert e_forget[-k1 // 10 :].mean() < 0.05 * jump
    # before the jump both have converged to the first regime's value
    before = slice(int(0.8 * k1), k1)
    assert e_forget[before].mean() < 0.05 * jump and e_keep[before].mean() < 0.05 * jump
    if name in ("RGTLS", "BRGTLS"):  # consistent: the target is the truth within 5 sd
        sd = BGTLSPosterior.from_data(D[k1:], SIGMA_615).laplace().std
        assert np.all(np.abs(targets[1] - THETA_2) < 5 * sd)


def test_vbrtls_forgetting_tracks_a_jump():
    s2 = 0.25
    D = np.concatenate(
        [
            tls_data(1500, theta=1.8, noise_var=s2, seed=9),
            tls_data(1500, theta=0.8, noise_var=s2, seed=10),
        ]
    )
    truth = np.where(np.arange(3000) < 1500, 1.8, 0.8)
    errs = {}
    for lam in (1.0, 0.99):
        est = VBRTLS(5.0, 100.0, noise_var=s2, forgetting=lam)
        e = np.empty(3000)
        for k, d in enumerate(D):
            est.update(d)
            e[k] = abs(est.estimate[0] - truth[k])
        errs[lam] = e
    assert errs[0.99][1800:].mean() < 0.5 * errs[1.0][1800:].mean()
    assert errs[0.99][-300:].mean() < 0.1


def test_singular_sigma_mixed_ls_tls_converges_to_gtls():
    S = np.diag([0.0, 0.5, 1.0])  # an exact first regressor (mixed LS-TLS)
    rng = np.random.default_rng(21)
    D = simulate_eiv([1.5, -0.5], 3000, Sigma=S, x_cov=np.eye(2), rng=rng)
    est = BRGTLS(S).update_many(D)
    lap = BGTLSPosterior.from_data(D, S, prior=-0.5e-6 * np.eye(3)).laplace()
    assert np.all(np.abs(est.estimate - lap.mean) < 1e-2 * lap.std)
    np.testing.assert_allclose(est.estimate, tls.gtls(D, S), rtol=1e-3)
    assert lap.kl(est.posterior) < 1e-4


def test_vbrtls_two_parameters_converges_to_cubature_vb():
    s2 = 0.25
    D = tls_data(120, theta=[1.8, -0.7], noise_var=s2, seed=22)
    mu_p, S_p = np.array([0.0, 1.0]), np.array([[4.0, 1.0], [1.0, 2.0]])
    est = VBRTLS(mu_p, S_p, noise_var=s2, i_max=3).update_many(D)
    vb = NormalPriorTLSPosterior.from_data(D, s2, mu_p, S_p).vb(method="cubature")
    q = est.posterior
    assert np.all(np.abs(q.mean - vb.mean) < 1e-3 * vb.std)
    assert vb.kl(q) < 1e-6


# ---------------------------------------------------------------------- LM far from the mode
def _far_prior_data():
    """A prior mean of 0 far from the data's line theta = [1, 2] (J not convex there)."""
    D = simulate_eiv([1.0, 2.0], 40, Sigma=0.01, rng=0)
    post = NormalPriorTLSPosterior.from_data(D, 0.01, np.zeros(2), np.eye(2))
    return D, post


def test_lrtls_leaves_a_far_prior_mean_with_default_settings():
    # The Hessian of J at the prior mean is indefinite; the default damping 1e-10 must be
    # raised at once (it was doubled once per sample, so the estimate stayed at the prior
    # for the first ~48 samples with n_accepted == 0).
    D, post = _far_prior_data()
    est = LRTLS(np.zeros(2), np.eye(2), noise_var=0.01).update(D[0])
    assert est.state_dict()["n_accepted"] == 1
    est.update_many(D[1:])
    lap = post.laplace()
    # one trial per sample lags the batch mode by far less than its posterior sd
    assert np.all(np.abs(est.estimate - lap.mean) < 0.01 * lap.std)


def test_lrtls_large_i_max_stops_at_the_mode():
    # i_max = 1e9 ran 1e9 trials per sample; the convergence rule stops each sample's
    # trials at the mode, which is then the batch MAP to optimiser accuracy
    D, post = _far_prior_data()
    est = LRTLS(np.zeros(2), np.eye(2), noise_var=0.01, i_max=10**9).update_many(D)
    mode = post.map()
    lap = post.laplace()
    assert np.all(np.abs(est.estimate - mode) < 1e-6 * lap.std)
    assert est.state_dict()["n_accepted"] < 100 * len(D)


def test_vbrtls_says_when_it_stays_at_a_far_prior_mean():
    # VBRTLS makes no step where the negative ELBO is not convex at the mean (a damped step
    # there settled at -39.3 against the batch 1.47 in the class's example); the stall,
    # silent before, is named after 10 samples
    from bingham_bayes import VBConvergenceWarning

    D = simulate_eiv([2.0], 40, Sigma=0.01, rng=0)
    est = VBRTLS([0.0], [[1.0]], noise_var=0.01)
    with pytest.warns(VBConvergenceWarning, match="no step for 10 samples"):
        est.update_many(D[:12])


def test_vbrtls_large_i_max_stops_at_the_fixed_point():
    D = simulate_eiv([2.0], 40, Sigma=0.01, rng=0)
    vb = NormalPriorTLSPosterior.from_data(D, 0.01, [0.0], [[1.0]]).vb()
    full = VBRTLS([0.0], [[1.0]], noise_var=0.01, i_max=10**9).update_many(D)
    q = full.posterior
    assert abs(q.mean[0] - vb.mean[0]) < 1e-6 * vb.std[0]
    np.testing.assert_allclose(q.cov, vb.cov, rtol=1e-6)
