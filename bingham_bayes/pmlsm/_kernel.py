r"""Compiled (numba) hot loop of PMLSM-RGTLS over a block of measurement samples.

Imported only when the ``"numba"`` backend first runs (numba is not loaded by
``import bingham_bayes.pmlsm``). The functions are compiled with ``cache=True``: the
machine code is written next to this file, or -- in a read-only installation -- to
numba's user cache directory (``NUMBA_CACHE_DIR`` or the platform's cache folder).

The loop does, per sample, exactly what :class:`~bingham_bayes.pmlsm.estimator.PMLSMRGTLS`
does with its numpy reference backend, with scalar loops over the small (4 x 4, 5 x 5,
25 x 25) matrices instead of numpy calls:

1. synthesize ``d_1``, ``d_2`` from the previous and the current sample (midpoint or
   Euler form, :func:`~bingham_bayes.pmlsm.synthesis.synthesize`);
2. per equation, the information step of :mod:`bingham_bayes.recursive._base`
   (Sherman-Morrison with a Cholesky resync, or the Cholesky inverse when the prior
   information is kept under forgetting) and one generalized inverse-iteration step
   ``z = P Sigma t``, ``theta = -z[:-1] / z[-1]`` (Algorithm 5; the Laplace precision at
   the iterate is computed once at the end of the block, for the B-RGTLS state);
3. the delta-method accumulators of :mod:`~bingham_bayes.pmlsm.sandwich`:
   ``M <- lam^2 M + F N F'`` with ``F`` the derivative of the Gram matrices with respect
   to the sample the new row shares with the previous one, and the second-order
   correction ``V`` on every ``SECOND_ORDER_STRIDE``-th row;
4. every ``record_every`` samples, the online and joint lag-aware posteriors
   (:func:`~bingham_bayes.pmlsm._kernel_record.record`), as means and standard
   deviations.

Small dense linear algebra lives in :mod:`._kernel_linalg`.

Non-finite samples are skipped (counted; the next row needs two consecutive finite
samples). Numerical failures return a non-zero status and the sample index; the caller
works on copies and commits nothing then. The tests compare this kernel with the numpy
reference to round-off.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._kernel_linalg import _all_finite, _chol_inv, laplace_precision
from ._kernel_record import record

__all__ = ["run_block", "finish_block", "record"]

# vech pairs of [C_1 (4 x 4); C_2 (5 x 5)] in the row layout d = [d_1; d_2] (9 entries)
_PA = np.array([a for a in range(4) for b in range(a, 4)]
               + [4 + a for a in range(5) for b in range(a, 5)], dtype=np.int64)  # fmt: skip
_PB = np.array([b for a in range(4) for b in range(a, 4)]
               + [4 + b for a in range(5) for b in range(a, 5)], dtype=np.int64)  # fmt: skip
_NG = 25
#: The second-order correction is accumulated on every ``SECOND_ORDER_STRIDE``-th row
#: (weight ``SECOND_ORDER_STRIDE``; ``sandwich.SECOND_ORDER_STRIDE``).
SECOND_ORDER_STRIDE = 8


@njit(cache=True)
def _eq_step(d, th, S, P, R, Rp, lam, forget_prior, Pd, St, L, Li, tmp):  # pragma: no cover
    """One RGTLS step (Algorithm 5 without the precision) in place; (status, resynced)."""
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
    return 0, resync and (lam == 1.0 or forget_prior)


@njit(cache=True)
def _rows(prev, cur, inv_T, k_e, midpoint, factor, d, Xp, Xc):  # pragma: no cover - compiled
    """Rows ``d = [d_1; d_2]`` and ``X = J F`` (``sandwich.row_jacobians`` times ``factor``).

    ``J`` has at most two non-zero channels per entry; the products with ``F`` are formed
    from them directly.
    """
    if midpoint:
        wp = 0.5
        wc = 0.5
        u_d = prev[2]
        u_q = prev[3]
    else:
        wp = 0.0
        wc = 1.0
        u_d = cur[2]
        u_q = cur[3]
    i_d = wp * prev[0] + wc * cur[0]
    i_q = wp * prev[1] + wc * cur[1]
    dl = cur[4] - prev[4]
    a = k_e * inv_T
    d[0] = inv_T * (cur[0] - prev[0])
    d[1] = -a * i_q * dl
    d[2] = i_d
    d[3] = u_d
    d[4] = a * i_d * dl
    d[5] = inv_T * (cur[1] - prev[1])
    d[6] = i_q
    d[7] = a * dl
    d[8] = u_q
    for c in range(5):
        f0 = factor[0, c]
        f1 = factor[1, c]
        f2 = factor[2, c]
        f3 = factor[3, c]
        f4 = factor[4, c]
        Xc[0, c] = inv_T * f0
        Xp[0, c] = -inv_T * f0
        Xc[1, c] = -a * dl * wc * f1 - a * i_q * f4
        Xp[1, c] = -a * dl * wp * f1 + a * i_q * f4
        Xc[2, c] = wc * f0
        Xp[2, c] = wp * f0
        Xc[4, c] = a * dl * wc * f0 + a * i_d * f4
        Xp[4, c] = a * dl * wp * f0 - a * i_d * f4
        Xc[5, c] = inv_T * f1
        Xp[5, c] = -inv_T * f1
        Xc[6, c] = wc * f1
        Xp[6, c] = wp * f1
        Xc[7, c] = a * f4
        Xp[7, c] = -a * f4
        if midpoint:
            Xp[3, c] = f2
            Xc[3, c] = 0.0
            Xp[8, c] = f3
            Xc[8, c] = 0.0
        else:
            Xc[3, c] = f2
            Xp[3, c] = 0.0
            Xc[8, c] = f3
            Xp[8, c] = 0.0


@njit(cache=True)
def _flush(M, pending):  # pragma: no cover - compiled
    """``M += pending pending'`` (upper triangle), ``pending = 0`` (``pending`` is ``Phi F``)."""
    for p in range(_NG):
        for q in range(p, _NG):
            s = 0.0
            for c in range(5):
                s += pending[p, c] * pending[q, c]
            M[p, q] += s
    for p in range(_NG):
        for c in range(5):
            pending[p, c] = 0.0


@njit(cache=True)
def _absorb(M, pending, d, Jpt, Jct, lam, Psi):  # pragma: no cover - compiled
    """``sandwich.accumulate`` on the upper triangle of ``M`` (``Psi`` is (5, 25) scratch).

    ``Jpt``, ``Jct`` are the row's ``X = J F`` for its two samples (:func:`_rows`).
    """
    for p in range(_NG):
        a = _PA[p]
        b = _PB[p]
        da = d[a]
        db = d[b]
        for c in range(5):
            Psi[c, p] = lam * pending[p, c] + da * Jpt[b, c] + db * Jpt[a, c]
            pending[p, c] = da * Jct[b, c] + db * Jct[a, c]
    if lam != 1.0:
        l2 = lam * lam
        for p in range(_NG):
            for q in range(p, _NG):
                M[p, q] *= l2
    for p in range(_NG):  # M += Psi' Psi, five terms per entry (faster than five passes)
        a0 = Psi[0, p]
        a1 = Psi[1, p]
        a2 = Psi[2, p]
        a3 = Psi[3, p]
        a4 = Psi[4, p]
        for q in range(p, _NG):
            M[p, q] += (a0 * Psi[0, q] + a1 * Psi[1, q] + a2 * Psi[2, q] + a3 * Psi[3, q]
                        + a4 * Psi[4, q])  # fmt: skip


@njit(cache=True)
def _second_order(V, prev_xc, Xp, Xc, lam, weight, G, Lam):  # pragma: no cover - compiled
    """``sandwich.accumulate_second_order`` on the upper triangle of ``V``; ``prev_xc = Xc``."""
    l2 = lam * lam
    if weight == 0.0:
        if l2 != 1.0:
            for p in range(_NG):
                for q in range(p, _NG):
                    V[p, q] *= l2
        for a in range(9):
            for k in range(5):
                prev_xc[a, k] = Xc[a, k]
        return
    for a in range(9):
        for c in range(a, 9):
            s = 0.0
            for k in range(5):
                s += Xp[a, k] * Xp[c, k] + Xc[a, k] * Xc[c, k]
            G[a, c] = s
            G[c, a] = s
        for c in range(9):
            s = 0.0
            for k in range(5):
                s += prev_xc[a, k] * Xp[c, k]
            Lam[a, c] = s
    for p in range(_NG):
        a = _PA[p]
        b = _PB[p]
        for q in range(p, _NG):
            c = _PA[q]
            dd = _PB[q]
            g = G[a, c] * G[b, dd] + G[a, dd] * G[b, c]
            x = (Lam[a, c] * Lam[b, dd] + Lam[a, dd] * Lam[b, c]
                 + Lam[c, a] * Lam[dd, b] + Lam[dd, a] * Lam[c, b])  # fmt: skip
            V[p, q] = l2 * V[p, q] + weight * (g + lam * x)
    for a in range(9):
        for k in range(5):
            prev_xc[a, k] = Xc[a, k]


@njit(cache=True)
def run_block(sig, prev, has_prev, T_s, k_e, midpoint, lam, forget_prior,
              th1, S1, P1, R1, Rp1, th2, S2, P2, R2, Rp2, M, pending, V, prev_xc, factor, counts,
              prior_prec, prior_eta, has_prior, record_every,
              out_idx, out_mean, out_sd, out_s1, out_s1sd, out_s2, out_s2sd,
              out_jmean, out_jsd):  # pragma: no cover
    """Absorb the samples ``sig`` (K, 5) in place; see the module docstring.

    ``counts`` is ``[n_samples, n_rows, n_skipped, n_resync_1, n_resync_2]`` (int64),
    ``prev`` the last finite sample (5,), ``has_prev`` a length-1 bool array, ``M`` the
    delta-method accumulator (upper triangle updated; the caller symmetrises),
    ``pending`` (25, 5) the derivative with respect to ``prev`` times ``factor`` (5, 5),
    the noise covariance's square root. Returns
    ``(status, index, n_recorded)``.
    """
    K = sig.shape[0]
    d = np.empty(9)
    Jpt = np.empty((9, 5))
    Jct = np.empty((9, 5))
    Psi = np.empty((5, _NG))
    G = np.empty((9, 9))
    Lam = np.empty((9, 9))
    Pd = np.empty(5)
    St = np.empty(5)
    L = np.zeros((5, 5))
    Li = np.zeros((5, 5))
    tmp = np.empty((5, 5))
    n_rec = 0
    inv_T = 1.0 / T_s
    for k in range(K):
        finite = True
        for c in range(5):
            if not math.isfinite(sig[k, c]):
                finite = False
        counts[0] += 1
        if not finite:
            counts[2] += 1
            if has_prev[0]:
                _flush(M, pending)
                for a in range(9):
                    for c in range(5):
                        prev_xc[a, c] = 0.0
            has_prev[0] = False
        else:
            if has_prev[0]:
                _rows(prev, sig[k], inv_T, k_e, midpoint, factor, d, Jpt, Jct)
                st, rs = _eq_step(d[:4], th1, S1, P1, R1, Rp1, lam, forget_prior,
                                  Pd[:4], St[:4], L[:4, :4], Li[:4, :4], tmp[:4, :4])
                if st != 0:
                    return st, k, n_rec
                counts[3] += int(rs)
                st, rs = _eq_step(d[4:], th2, S2, P2, R2, Rp2, lam, forget_prior,
                                  Pd, St, L, Li, tmp)
                if st != 0:
                    return st, k, n_rec
                counts[4] += int(rs)
                _absorb(M, pending, d, Jpt, Jct, lam, Psi)
                w2 = float(SECOND_ORDER_STRIDE) if counts[1] % SECOND_ORDER_STRIDE == 0 else 0.0
                _second_order(V, prev_xc, Jpt, Jct, lam, w2, G, Lam)
                counts[1] += 1
            for c in range(5):
                prev[c] = sig[k, c]
            has_prev[0] = True
        if record_every > 0 and counts[0] % record_every == 0:
            out_idx[n_rec] = counts[0]
            rp_scale = lam ** counts[1] if forget_prior else 1.0
            record(n_rec, th1, R1, S1, Rp1, th2, R2, S2, Rp2, rp_scale, M, pending, V, prior_prec,
                   prior_eta, has_prior, out_mean, out_sd, out_s1, out_s1sd, out_s2, out_s2sd,
                   out_jmean, out_jsd)
            n_rec += 1
    return 0, -1, n_rec


@njit(cache=True)
def finish_block(th1, S1, R1, prec1, th2, S2, R2, prec2, M, V):  # pragma: no cover - compiled
    """B-RGTLS Laplace precisions at the iterates; ``M``, ``V`` symmetrised. Returns a status."""
    laplace_precision(th1, R1, S1, prec1)
    laplace_precision(th2, R2, S2, prec2)
    if not (_all_finite(prec1) and _all_finite(prec2)):
        return 6
    for p in range(_NG):
        for q in range(p + 1, _NG):
            M[q, p] = M[p, q]
            V[q, p] = V[p, q]
    return 0
