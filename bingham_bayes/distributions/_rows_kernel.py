r"""The per-row (heteroscedastic) B-GTLS log kernel, vectorised over points (private).

.. math:: F(\theta) = -\tfrac12 \sum_i w_i \frac{r_i^2}{s_i}, \qquad
          r_i = d_i^T t,\ s_i = t^T\Sigma_i t,\ t = [\theta; -1],

with gradient and Hessian (the formulas of
:func:`bingham_bayes._linalg.rows_ratio_derivatives`, there for one point). There is no
sufficient statistic: every point costs :math:`O(N (m+1)^2)`, evaluated with array
operations over blocks of points (no Python loop over points or rows).
"""

from __future__ import annotations

import numpy as np

from .. import _linalg

__all__ = ["ROWS_BLOCK", "rows_kernel"]

#: Largest number of floats of one block (points x rows x (m + 1)).
ROWS_BLOCK = 4_000_000


def rows_kernel(theta: np.ndarray, D: np.ndarray, S: np.ndarray, w: np.ndarray, order: int):
    """Value (order 0), gradient (1) and Hessian (2) of the per-row kernel.

    Parameters
    ----------
    theta : numpy.ndarray, shape (..., m)
        Points.
    D : numpy.ndarray, shape (N, m + 1)
        Rows.
    S : numpy.ndarray, shape (N, m + 1, m + 1)
        Their covariances.
    w : numpy.ndarray, shape (N,)
        Row weights.
    order : {0, 1, 2}
        Highest derivative.

    Returns
    -------
    tuple of numpy.ndarray
        Shapes ``(...)``, ``(..., m)``, ``(..., m, m)`` up to ``order``.
    """
    N, n = D.shape
    m = n - 1
    lead = theta.shape[:-1]
    flat = theta.reshape(-1, m)
    P = flat.shape[0]
    if N == 0:  # no rows: the data term and its derivatives vanish
        zeros = (np.zeros(lead), np.zeros(lead + (m,)), np.zeros(lead + (m, m)))
        return zeros[: order + 1]
    X = D[:, :-1]
    S_flat = S.reshape(N * n, n)  # rows (row i, entry a): S_i[a, :]
    S_vec = S.reshape(N, n * n)
    S11 = S[:, :-1, :-1].reshape(N, m * m)
    XX = (X[:, :, None] * X[:, None, :]).reshape(N, m * m)
    f = np.empty(P)
    g = np.empty((P, m)) if order >= 1 else None
    h = np.empty((P, m, m)) if order >= 2 else None
    per = max(1, ROWS_BLOCK // max(1, N * n))
    for s0 in range(0, P, per):
        sl = slice(s0, min(P, s0 + per))
        t = _linalg.extend(flat[sl])  # (p, n)
        r = t @ D.T  # (p, N)
        if order == 0:  # t' S_i t = vec(t t') . vec(S_i): one matrix product
            sv = (t[:, :, None] * t[:, None, :]).reshape(-1, n * n) @ S_vec.T
            f[sl] = -0.5 * ((r * r / sv) @ w)
            continue
        St = (t @ S_flat.T).reshape(-1, N, n)  # S_i t, (p, N, n)
        sv = np.sum(St * t[:, None, :], axis=2)  # t' S_i t, (p, N)
        q = w * r / sv
        f[sl] = -0.5 * np.sum(q * r, axis=1)
        if order >= 1:
            gS = St[..., :-1]  # (p, N, m)
            a2 = q * r / sv  # w r^2 / s^2
            g[sl] = -q @ X + np.sum(a2[..., None] * gS, axis=1)
        if order >= 2:
            c2 = 2.0 * q / sv  # 2 w r / s^2
            cross = np.matmul(np.swapaxes(X[None] * c2[..., None], 1, 2), gS)
            gg = np.matmul(np.swapaxes(gS * (a2 / sv)[..., None], 1, 2), gS)
            hh = (
                -((w / sv) @ XX).reshape(-1, m, m)
                + cross
                + np.swapaxes(cross, 1, 2)
                - 4.0 * gg
                + (a2 @ S11).reshape(-1, m, m)
            )
            h[sl] = 0.5 * (hh + np.swapaxes(hh, 1, 2))
    out = [f.reshape(lead)]
    if order >= 1:
        out.append(g.reshape(lead + (m,)))
    if order >= 2:
        out.append(h.reshape(lead + (m, m)))
    return tuple(out)
