r"""Compiled (numba) hot loop of PMLSM-RGTLS over a block of measurement samples.

The loop does, per sample, exactly what :class:`~bingham_bayes.pmlsm.identify.PMLSMRGTLS`
does with its numpy reference backend (two
:class:`~bingham_bayes.recursive.BRGTLS` steps on the synthesized rows ``d_1``, ``d_2``)
with scalar loops over the small (4 x 4, 5 x 5) matrices instead of numpy calls:

1. synthesize ``d_1``, ``d_2`` from the previous and the current sample (midpoint or
   Euler form, :func:`~bingham_bayes.pmlsm.synthesis.synthesize`);
2. per equation, the information step of :mod:`bingham_bayes.recursive._base`
   (Sherman-Morrison with a Cholesky resync, or the Cholesky inverse when the prior
   information is kept under forgetting), one generalized inverse-iteration step
   ``z = P Sigma t``, ``theta = -z[:-1] / z[-1]`` and the Laplace precision (corrected
   Lemma 4) at the new estimate;
3. every ``record_every`` samples, the fused posterior (eqs. 4.76-4.77 with the
   zero-precision padding of the first equation) and the surrogates, as means and
   standard deviations.

Non-finite samples are skipped (counted; the next row needs two consecutive finite
samples). Numerical failures return a non-zero status and the sample index; the caller
works on copies and commits nothing then. The tests compare this kernel with the numpy
reference to round-off.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["run_block", "laplace_precision", "STATUS_MESSAGES"]

#: Status codes of :func:`run_block` (0 = success).
STATUS_MESSAGES = {
    1: "the information matrix overflowed",
    2: "the information matrix lost positive definiteness (no excitation with a forgotten "
    "prior?)",
    3: "P = R^-1 overflowed",
    4: "the iterate has a zero last entry (no theta)",
    5: "the new estimate is not finite",
    6: "the Laplace precision is not finite",
}

#: Smallest Cholesky pivot of the correlation matrix of a surrogate precision for it to
#: count as positive definite (the same test as the numpy reference's ``_is_pd``).
PD_PIVOT_TOL = 1e-12


@njit(cache=True)
def _chol_inv(R, out, L, Li):  # pragma: no cover - compiled
    """``out = R^-1`` via Cholesky (symmetric); False if ``R`` is not positive definite."""
    n = R.shape[0]
    for j in range(n):
        s = R[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = R[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    for i in range(n):
        Li[i, i] = 1.0 / L[i, i]
        for j in range(i):
            s = 0.0
            for k in range(j, i):
                s -= L[i, k] * Li[k, j]
            Li[i, j] = s / L[i, i]
        for j in range(i + 1, n):
            Li[i, j] = 0.0
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for k in range(j, n):
                s += Li[k, i] * Li[k, j]
            out[i, j] = s
            out[j, i] = s
    return True


@njit(cache=True)
def _all_finite(A):  # pragma: no cover - compiled
    for v in A.flat:
        if not math.isfinite(v):
            return False
    return True


@njit(cache=True)
def laplace_precision(theta, R, S, out):  # pragma: no cover - compiled
    r"""``out = -Hess f`` of ``f = t'At / t'St`` with ``A = -R/2``, ``t = [theta; -1]``."""
    m = theta.shape[0]
    n = m + 1
    a = 0.0
    b = 0.0
    gA = np.empty(n)
    gS = np.empty(n)
    for i in range(n):
        sa = 0.0
        ss = 0.0
        for j in range(n):
            tj = theta[j] if j < m else -1.0
            sa += -0.5 * R[i, j] * tj
            ss += S[i, j] * tj
        gA[i] = sa
        gS[i] = ss
    for i in range(n):
        ti = theta[i] if i < m else -1.0
        a += ti * gA[i]
        b += ti * gS[i]
    c1 = 2.0 / b
    c2 = 4.0 / (b * b)
    c3 = 8.0 * a / (b * b * b)
    c4 = 2.0 * a / (b * b)
    for i in range(m):
        for j in range(m):
            h = (
                c1 * (-0.5 * R[i, j])
                - c2 * (gA[i] * gS[j] + gS[i] * gA[j])
                + c3 * gS[i] * gS[j]
                - c4 * S[i, j]
            )
            out[i, j] = -h
    for i in range(m):
        for j in range(i + 1, m):
            h = 0.5 * (out[i, j] + out[j, i])
            out[i, j] = h
            out[j, i] = h


@njit(cache=True)
def _eq_step(d, th, S, P, R, Rp, lam, forget_prior, prec, Pd, St, L, Li, tmp):  # pragma: no cover
    """One B-RGTLS step in place; returns (status, resynced)."""
    n = d.shape[0]
    m = n - 1
    resync = False
    if lam == 1.0 or forget_prior:
        for i in range(n):
            for j in range(n):
                R[i, j] = lam * R[i, j] + d[i] * d[j]
        den = lam
        for i in range(n):
            s = 0.0
            for j in range(n):
                s += P[i, j] * d[j]
            Pd[i] = s
            den += d[i] * s
        inv_den = 1.0 / den
        for i in range(n):
            for j in range(n):
                tmp[i, j] = (P[i, j] - inv_den * (Pd[i] * Pd[j])) / lam
        ok = den > 0.0
        for i in range(n):
            for j in range(n):
                P[i, j] = 0.5 * (tmp[i, j] + tmp[j, i])
            if not P[i, i] > 0.0:
                ok = False
        if ok and not _all_finite(P):
            ok = False
        resync = not ok
    else:
        for i in range(n):
            for j in range(n):
                R[i, j] = lam * R[i, j] + d[i] * d[j] + (1.0 - lam) * Rp[i, j]
        resync = True
    if not _all_finite(R):
        return 1, False
    if resync:
        if not _chol_inv(R, P, L, Li):
            return 2, False
        if not _all_finite(P):
            return 3, False
    # z = P Sigma t
    for i in range(n):
        s = 0.0
        for j in range(n):
            tj = th[j] if j < m else -1.0
            s += S[i, j] * tj
        St[i] = s
    zl = 0.0
    for j in range(n):
        zl += P[m, j] * St[j]
    if zl == 0.0:
        return 4, False
    for i in range(m):
        s = 0.0
        for j in range(n):
            s += P[i, j] * St[j]
        Pd[i] = -s / zl
    for i in range(m):
        if not math.isfinite(Pd[i]):
            return 5, False
    for i in range(m):
        th[i] = Pd[i]
    laplace_precision(th, R, S, prec)
    if not _all_finite(prec):
        return 6, False
    return 0, resync and (lam == 1.0 or forget_prior)


@njit(cache=True)
def _is_pd(A, C, L):  # pragma: no cover - compiled
    """Cholesky of the correlation matrix of ``A`` with pivots above ``PD_PIVOT_TOL``."""
    n = A.shape[0]
    for i in range(n):
        if not A[i, i] > 0.0:
            return False
    for i in range(n):
        for j in range(n):
            C[i, j] = A[i, j] / math.sqrt(A[i, i] * A[j, j])
    for j in range(n):
        s = C[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > PD_PIVOT_TOL:
            return False
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = C[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    return True


@njit(cache=True)
def _record(j, th1, prec1, th2, prec2, prior_prec, prior_eta, has_prior, out_mean, out_sd,
            out_s1, out_s1sd, out_s2, out_s2sd, Lam, eta, C, L, Li, cov):  # pragma: no cover
    """Fused posterior and surrogates into row ``j`` of the outputs (NaN where undefined).

    ``Lam, C, L, Li, cov`` (4, 4) and ``eta`` (4,) are scratch arrays.
    """
    informed = has_prior
    for i in range(4):
        eta[i] = prior_eta[i] if has_prior else 0.0
        for k in range(4):
            Lam[i, k] = prior_prec[i, k] if has_prior else 0.0
    for i in range(3):
        out_s1[j, i] = th1[i]
        out_s1sd[j, i] = np.nan
    for i in range(4):
        out_s2[j, i] = th2[i]
        out_s2sd[j, i] = np.nan
    C3 = C[:3, :3]
    L3 = L[:3, :3]
    if _is_pd(prec1, C3, L3):
        informed = True
        for i in range(3):
            s = 0.0
            for k in range(3):
                Lam[i, k] += prec1[i, k]
                s += prec1[i, k] * th1[k]
            eta[i] += s
        if _chol_inv(prec1, cov[:3, :3], L3, Li[:3, :3]):
            for i in range(3):
                out_s1sd[j, i] = math.sqrt(cov[i, i])
    if _is_pd(prec2, C, L):
        informed = True
        for i in range(4):
            s = 0.0
            for k in range(4):
                Lam[i, k] += prec2[i, k]
                s += prec2[i, k] * th2[k]
            eta[i] += s
        if _chol_inv(prec2, cov, L, Li):
            for i in range(4):
                out_s2sd[j, i] = math.sqrt(cov[i, i])
    for i in range(4):
        out_mean[j, i] = np.nan
        out_sd[j, i] = np.nan
    if informed and _chol_inv(Lam, cov, L, Li):
        for i in range(4):
            s = 0.0
            for k in range(4):
                s += cov[i, k] * eta[k]
            out_mean[j, i] = s
            out_sd[j, i] = math.sqrt(cov[i, i])


@njit(cache=True)
def run_block(sig, prev, has_prev, T_s, k_e, midpoint, lam, forget_prior,
              th1, S1, P1, R1, Rp1, prec1, th2, S2, P2, R2, Rp2, prec2, counts,
              prior_prec, prior_eta, has_prior, record_every,
              out_idx, out_mean, out_sd, out_s1, out_s1sd, out_s2, out_s2sd):  # pragma: no cover
    """Absorb the samples ``sig`` (M, 5) in place; see the module docstring.

    ``counts`` is ``[n_samples, n_rows, n_skipped, n_resync_1, n_resync_2]`` (int64),
    ``prev`` the last finite sample (5,), ``has_prev`` a length-1 bool array. Returns
    ``(status, index, n_recorded)``.
    """
    M = sig.shape[0]
    d1 = np.empty(4)
    d2 = np.empty(5)
    Pd = np.empty(5)
    St = np.empty(5)
    L = np.zeros((5, 5))
    Li = np.zeros((5, 5))
    tmp = np.empty((5, 5))
    w_lam = np.zeros((4, 4))
    w_eta = np.zeros(4)
    w_c = np.zeros((4, 4))
    w_l = np.zeros((4, 4))
    w_li = np.zeros((4, 4))
    w_cov = np.zeros((4, 4))
    n_rec = 0
    inv_T = 1.0 / T_s
    for k in range(M):
        finite = True
        for c in range(5):
            if not math.isfinite(sig[k, c]):
                finite = False
        counts[0] += 1
        if not finite:
            counts[2] += 1
            has_prev[0] = False
        else:
            if has_prev[0]:
                if midpoint:
                    i_d = 0.5 * (prev[0] + sig[k, 0])
                    i_q = 0.5 * (prev[1] + sig[k, 1])
                    u_d = prev[2]
                    u_q = prev[3]
                else:
                    i_d = sig[k, 0]
                    i_q = sig[k, 1]
                    u_d = sig[k, 2]
                    u_q = sig[k, 3]
                dl = sig[k, 4] - prev[4]
                d1[0] = inv_T * (sig[k, 0] - prev[0])
                d1[1] = (-k_e * inv_T) * i_q * dl
                d1[2] = i_d
                d1[3] = u_d
                d2[0] = (k_e * inv_T) * i_d * dl
                d2[1] = inv_T * (sig[k, 1] - prev[1])
                d2[2] = i_q
                d2[3] = (k_e * inv_T) * dl
                d2[4] = u_q
                st, rs = _eq_step(d1, th1, S1, P1, R1, Rp1, lam, forget_prior, prec1,
                                  Pd[:4], St[:4], L[:4, :4], Li[:4, :4], tmp[:4, :4])
                if st != 0:
                    return st, k, n_rec
                counts[3] += int(rs)
                st, rs = _eq_step(d2, th2, S2, P2, R2, Rp2, lam, forget_prior, prec2,
                                  Pd, St, L, Li, tmp)
                if st != 0:
                    return st, k, n_rec
                counts[4] += int(rs)
                counts[1] += 1
            for c in range(5):
                prev[c] = sig[k, c]
            has_prev[0] = True
        if record_every > 0 and counts[0] % record_every == 0:
            out_idx[n_rec] = counts[0]
            _record(n_rec, th1, prec1, th2, prec2, prior_prec, prior_eta, has_prior,
                    out_mean, out_sd, out_s1, out_s1sd, out_s2, out_s2sd,
                    w_lam, w_eta, w_c, w_l, w_li, w_cov)
            n_rec += 1
    return 0, -1, n_rec
