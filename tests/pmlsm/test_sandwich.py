"""Tests of bingham_bayes.pmlsm.sandwich: the lag-aware (delta-method) posteriors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bingham_bayes.distributions.bgtls import BGTLSPosterior
from bingham_bayes.pmlsm import (
    PMLSMRGTLS,
    TABLE_7_1_NOISE_COV,
    TABLE_7_1_T_S,
    PMLSMParams,
    prgs,
    simulate,
    synthesize,
    synthesized_covariance,
)
from bingham_bayes.pmlsm import sandwich as sw
from tests._fd import central_step

PARAMS = PMLSMParams.table_7_1()
THETA = PARAMS.theta


def _clean(n: int, seed: int):
    rng = np.random.default_rng(seed)
    u = prgs(n, T_s=TABLE_7_1_T_S, T_u=17.24e-3, rng=rng)
    return simulate(PARAMS, u, T_s=TABLE_7_1_T_S, noise_cov=None)


@pytest.fixture(scope="module")
def noisy():
    rng = np.random.default_rng(41)
    u = prgs(600, T_s=TABLE_7_1_T_S, T_u=5e-3, rng=rng)
    return simulate(PARAMS, u, T_s=TABLE_7_1_T_S, noise_cov=0.1 * TABLE_7_1_NOISE_COV, rng=rng)


def _vech(C, pairs):
    return np.array([C[a, b] for a, b in pairs])


def _row_vech(D, pairs):
    """``vech(d_i d_i')`` of every row, shape ``(N, len(pairs))``."""
    return np.stack([D[:, a] * D[:, b] for a, b in pairs], axis=1)


# ---------------------------------------------------------------------- derivatives
@pytest.mark.parametrize("form", ["midpoint", "euler"])
def test_row_jacobians_are_the_rows_and_their_derivatives(noisy, form):
    sig = noisy.signals()
    k_e = math.pi / noisy.pole_pitch
    D1, D2 = synthesize(noisy, form=form)
    mid = form == "midpoint"
    # step from the error model: eps^(1/3) times the size of each signal channel
    steps = central_step(np.abs(sig).max(axis=0))
    for k in (1, 77, 599):
        d, Jp, Jc = sw.row_jacobians(sig[k - 1], sig[k], noisy.T_s, k_e, mid)
        np.testing.assert_allclose(d, np.r_[D1[k - 1], D2[k - 1]], rtol=1e-13, atol=0)
        for c in range(5):
            h = steps[c]
            e = np.zeros(5)
            e[c] = h
            fd_c = (sw.row_jacobians(sig[k - 1], sig[k] + e, noisy.T_s, k_e, mid)[0]
                    - sw.row_jacobians(sig[k - 1], sig[k] - e, noisy.T_s, k_e, mid)[0]) / (2 * h)
            fd_p = (sw.row_jacobians(sig[k - 1] + e, sig[k], noisy.T_s, k_e, mid)[0]
                    - sw.row_jacobians(sig[k - 1] - e, sig[k], noisy.T_s, k_e, mid)[0]) / (2 * h)
            scale = np.abs(np.c_[Jc, Jp]).max(axis=1) + 1e-30
            np.testing.assert_allclose(fd_c / scale, Jc[:, c] / scale, rtol=0, atol=1e-7)
            np.testing.assert_allclose(fd_p / scale, Jp[:, c] / scale, rtol=0, atol=1e-7)


def test_gram_jacobians_by_finite_differences(noisy):
    sig = noisy.signals()
    k_e = math.pi / noisy.pole_pitch
    pairs = [(a, b) for a, b in sw.VECH_1] + [(4 + a, 4 + b) for a, b in sw.VECH_2]

    def vech(p, c):
        d = sw.row_jacobians(p, c, noisy.T_s, k_e, True)[0]
        return np.array([d[a] * d[b] for a, b in pairs])

    k = 300
    d, Jp, Jc = sw.row_jacobians(sig[k - 1], sig[k], noisy.T_s, k_e, True)
    Pp, Pc = sw.gram_jacobians(d, Jp, Jc)
    steps = central_step(np.abs(sig).max(axis=0))  # eps^(1/3) times each channel's size
    for c in range(5):
        h = steps[c]
        e = np.zeros(5)
        e[c] = h
        fd_c = (vech(sig[k - 1], sig[k] + e) - vech(sig[k - 1], sig[k] - e)) / (2 * h)
        fd_p = (vech(sig[k - 1] + e, sig[k]) - vech(sig[k - 1] - e, sig[k])) / (2 * h)
        scale = np.abs(np.c_[Pc, Pp]).max(axis=1) + 1e-30
        np.testing.assert_allclose(fd_c / scale, Pc[:, c] / scale, rtol=0, atol=1e-6)
        np.testing.assert_allclose(fd_p / scale, Pp[:, c] / scale, rtol=0, atol=1e-6)


@pytest.mark.parametrize("eq", [1, 2])
def test_score_matrix_is_the_gradient(noisy, eq):
    D1, D2 = synthesize(noisy)
    sc = synthesized_covariance(noisy.noise_cov, noisy, signals="measured")
    D, S, pairs, th = ((D1, sc.Sigma_1, sw.VECH_1, 1.1 * THETA[:3]) if eq == 1 else
                       (D2, sc.Sigma_2, sw.VECH_2, 1.1 * THETA))  # fmt: skip
    C = D.T @ D

    def f(x):
        t = np.append(x, -1.0)
        return -0.5 * (t @ C @ t) / (t @ S @ t)

    grad = sw.score_matrix(th, S) @ _vech(C, pairs)
    # complex-step derivative: Im f(x + i h e) / h has no subtractive cancellation, so it
    # is exact to round-off of f whatever the step (f is rational in theta, hence analytic)
    h = 1e-30 * np.abs(th)
    cs = np.array([f(th + 1j * hi * e).imag / hi for e, hi in zip(np.eye(th.size), h, strict=True)])
    # |f| / |theta f'| is up to 2e4 here, so both sides carry round-off of about
    # 2e4 eps = 5e-12 (a central difference, even at its error-model step, about 1e-8)
    np.testing.assert_allclose(grad, cs, rtol=1e-10)
    # and the sum of the per-row scores -(r/b) x + (r/b)^2 (S t)_x
    t = np.append(th, -1.0)
    b = t @ S @ t
    r = D @ t
    rows = -(r / b)[:, None] * D[:, :-1] + (r * r / b**2)[:, None] * (S @ t)[None, :-1]
    np.testing.assert_allclose(grad, rows.sum(0), rtol=1e-9)


def test_gtls_map_is_the_batch_bgtls_map(noisy):
    D1, D2 = synthesize(noisy)
    sc = synthesized_covariance(noisy.noise_cov, noisy, signals="measured")
    for D, S in ((D1, sc.Sigma_1), (D2, sc.Sigma_2)):
        n = D.shape[1]
        R = D.T @ D + 1e-6 * np.eye(n)
        ref = BGTLSPosterior.from_data(D, S, prior=-0.5e-6 * np.eye(n)).map()
        np.testing.assert_allclose(sw.gtls_map(R, S), ref, rtol=1e-9)
    with pytest.raises(ValueError, match="not positive definite"):
        sw.gtls_map(-np.eye(5), sc.Sigma_2)


# ---------------------------------------------------------------------- the accumulator
def _batch_M(sig, T_s, k_e, factor, lam, keep):
    """sum_k F_k N F_k' with explicit row weights lam^(n-1-i) (rows i where keep[i])."""
    N = factor @ factor.T
    rows = [(i, *sw.row_jacobians(sig[i], sig[i + 1], T_s, k_e, True)) for i in range(len(sig) - 1)
            if keep[i]]  # fmt: skip
    n = len(rows)
    F = np.zeros((len(sig), sw.N_GRAM, 5))  # derivative w.r.t. each sample
    for j, (i, d, Jp, Jc) in enumerate(rows):
        w = lam ** (n - 1 - j)
        Pp, Pc = sw.gram_jacobians(d, Jp, Jc)
        F[i] += w * Pp
        F[i + 1] += w * Pc
    return np.einsum("kpa,ab,kqb->pq", F, N, F)


@pytest.mark.parametrize("lam", [1.0, 0.97])
def test_streamed_accumulator_equals_the_sum_over_samples(noisy, lam):
    sig = noisy.signals()[:120].copy()
    sig[50, 3] = np.nan  # rows 49 and 50 are dropped
    keep = np.all(np.isfinite(sig[:-1]) & np.isfinite(sig[1:]), axis=1)
    sc = synthesized_covariance(noisy.noise_cov, noisy, signals="measured")
    est = PMLSMRGTLS(sc.Sigma_1, sc.Sigma_2, noise_cov=noisy.noise_cov, T_s=noisy.T_s,
                     pole_pitch=noisy.pole_pitch, theta0=THETA, forgetting=lam,
                     backend="numpy")  # fmt: skip
    est.update_many(sig)
    factor = sw.noise_factor(noisy.noise_cov)
    ref = _batch_M(np.where(np.isfinite(sig), sig, 0.0), noisy.T_s, math.pi / noisy.pole_pitch,
                   factor, lam, keep)  # fmt: skip
    got = sw._complete(est._M, est._pending)
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


# ---------------------------------------------------------------------- the variance itself
def test_delta_method_score_variance_matches_monte_carlo():
    """E[J] = Var(S) at the truth over noise replicates of one noise-free record.

    J is the plug-in delta method minus its second-order excess (Isserlis); 400
    replicates; for each of the 7 score sums the mean of ``S_j^2 - J_jj`` must be within
    5 Monte Carlo standard errors of 0 (false-failure rate about 4e-6 per check). Without
    the correction the plug-in is up to twice Var(S) (the second-order terms dominate the
    scores whose first-order part telescopes away), and the test sees that too. The
    row-independent (Laplace-like) variance of the R scores is over 100 times larger.
    """
    clean = _clean(1500, 8)
    N = 0.01 * TABLE_7_1_NOISE_COV
    sc = synthesized_covariance(N, clean, signals="true")
    A = np.zeros((7, sw.N_GRAM))
    A[:3, :10] = sw.score_matrix(THETA[:3], sc.Sigma_1)
    A[3:, 10:] = sw.score_matrix(THETA, sc.Sigma_2)
    factor = sw.noise_factor(N)
    rng = np.random.default_rng(2024)
    S, J, naive, plug = [], [], [], []
    for _ in range(400):
        sig = clean.signals() + rng.standard_normal((len(clean), 5)) @ factor.T
        est = PMLSMRGTLS(sc.Sigma_1, sc.Sigma_2, noise_cov=N, T_s=clean.T_s,
                         pole_pitch=clean.pole_pitch, theta0=THETA)  # fmt: skip
        est.update_many(sig)
        D1, D2 = synthesize(sig, T_s=clean.T_s, pole_pitch=clean.pole_pitch)
        vech = np.c_[_row_vech(D1, sw.VECH_1), _row_vech(D2, sw.VECH_2)]
        S.append(A @ vech.sum(0))
        Mc = sw._complete(est._M, est._pending)
        J.append(np.diag(A @ (Mc - est._V) @ A.T))
        plug.append(np.diag(A @ Mc @ A.T))
        naive.append(np.diag(A @ (vech.T @ vech) @ A.T))
    S, J, naive, plug = np.array(S), np.array(J), np.array(naive), np.array(plug)

    def z(diff):
        return diff.mean(0) / (diff.std(0, ddof=1) / math.sqrt(len(S)))

    assert np.all(np.abs(z(S**2 - J)) < 5), z(S**2 - J)
    assert np.max(z(plug - S**2)) > 5  # the uncorrected plug-in is biased (measured z: 12-15)
    # R of equation 1 (index 2) and of equation 2 (index 5): telescoping sums
    assert np.all(naive.mean(0)[[2, 5]] > 100 * (S**2).mean(0)[[2, 5]])


# ---------------------------------------------------------------------- posteriors
def test_online_and_joint_from_the_pieces(noisy):
    est = PMLSMRGTLS.from_noise_cov(noisy.noise_cov, noisy, theta0=1.5 * THETA,
                                    backend="numpy").update_many(noisy.signals())  # fmt: skip
    la = est.lag_aware
    L1, L2 = la.information
    # L_j = H_j (J_jj + floor)^-1 H_j by a plain inverse
    Jr = la.J + la.J_floor
    np.testing.assert_allclose(L1, la.H_1 @ np.linalg.inv(Jr[:3, :3]) @ la.H_1, rtol=1e-8)
    np.testing.assert_allclose(L2, la.H_2 @ np.linalg.inv(Jr[3:, 3:]) @ la.H_2, rtol=1e-8)
    on = est.posterior
    P = np.zeros((3, 4))
    P[:, :3] = np.eye(3)
    info = P.T @ L1 @ P + L2
    np.testing.assert_allclose(on.precision, info, rtol=1e-9)
    np.testing.assert_allclose(on.mean, np.linalg.solve(info, P.T @ L1 @ la.theta_1
                                                        + L2 @ la.theta_2), rtol=1e-9)  # fmt: skip
    # joint: [theta_1; theta_2] ~ N(A theta, W) with W = Hb^-1 Jr Hb^-1
    Hb = np.zeros((7, 7))
    Hb[:3, :3], Hb[3:, 3:] = la.H_1, la.H_2
    W = np.linalg.inv(Hb) @ Jr @ np.linalg.inv(Hb)
    A = np.r_[P, np.eye(4)]
    Wi = np.linalg.inv(W)
    jt = est.joint_posterior
    np.testing.assert_allclose(jt.precision, A.T @ Wi @ A, rtol=1e-7)
    np.testing.assert_allclose(jt.mean, np.linalg.solve(A.T @ Wi @ A, A.T @ Wi @ np.r_[
        la.theta_1, la.theta_2]), rtol=1e-7)  # fmt: skip
    # the floor is negligible where the data inform
    assert np.all(np.diag(la.J_floor) < 1e-6 * np.diag(la.J))


def test_second_order_accumulator_equals_the_isserlis_sum(noisy):
    """V = 1/2 tr(H_p N H_q N) over the rows (and each with its predecessor), sampled.

    The reference builds each row's Hessian of d_a d_b in its 10 noise coordinates
    explicitly (x_a x_b' + x_b x_a', x = J F) and takes the traces, on every
    SECOND_ORDER_STRIDE-th row with that weight as the estimator does.
    """
    sig = noisy.signals()[:60]
    sc = synthesized_covariance(noisy.noise_cov, noisy, signals="measured")
    est = PMLSMRGTLS(sc.Sigma_1, sc.Sigma_2, noise_cov=noisy.noise_cov, T_s=noisy.T_s,
                     pole_pitch=noisy.pole_pitch, theta0=THETA, backend="numpy")  # fmt: skip
    est.update_many(sig)
    F = sw.noise_factor(noisy.noise_cov)
    k_e = math.pi / noisy.pole_pitch
    pairs = [(a, b) for a, b in sw.VECH_1] + [(4 + a, 4 + b) for a, b in sw.VECH_2]
    H = []
    for r in range(len(sig) - 1):
        _, Jp, Jc = sw.row_jacobians(sig[r], sig[r + 1], noisy.T_s, k_e, True)
        X = np.c_[Jp @ F, Jc @ F]  # (9, 10)
        H.append(np.array([np.outer(X[a], X[b]) + np.outer(X[b], X[a]) for a, b in pairs]))
    ref = np.zeros((25, 25))
    s = sw.SECOND_ORDER_STRIDE
    for r, Hr in enumerate(H):
        if r % s:
            continue  # every s-th row with weight s (the estimator's sampling of the sum)
        ref += 0.5 * s * np.einsum("pij,qji->pq", Hr, Hr)
        if r > 0:
            A, B = H[r - 1][:, 5:, 5:], Hr[:, :5, :5]  # the shared sample's blocks
            C = np.einsum("pij,qji->pq", A, B)
            ref += 0.5 * s * (C + C.T)
    np.testing.assert_allclose(est._V, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())
    numba = PMLSMRGTLS(sc.Sigma_1, sc.Sigma_2, noise_cov=noisy.noise_cov, T_s=noisy.T_s,
                       pole_pitch=noisy.pole_pitch, theta0=THETA).update_many(sig)  # fmt: skip
    np.testing.assert_allclose(numba._V, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())
