r"""Exact MAP and Laplace trajectories of the forgotten B-GTLS posterior, vectorised.

For data rows :math:`d_1, \dots, d_N` and every :math:`k = 1, \dots, N`,

.. math::

    \Omega(k) = c_k \Phi_p - \tfrac12 G_k, \qquad
    G_k = \sum_{i \le k} \lambda^{k-i} d_i d_i^T = \lambda G_{k-1} + d_k d_k^T,

with :math:`c_k = \lambda^k` (prior forgotten, as
:meth:`~bingham_bayes.distributions.bgtls.BGTLSPosterior.from_data`) or 1 (prior kept,
the default of the recursive estimators). :math:`G_k` is a first-order linear filter
over the outer products, run along ``k`` by :func:`scipy.signal.lfilter` (no
:math:`\lambda^{-k}` scaling, so nothing overflows) in chunks of 16384 rows, the filter
state carried across chunks; every later step also works chunk by chunk, so the
temporaries are bounded by the chunk size and the memory is that of the outputs.
The MAP is the GTLS solution of the pencil :math:`(-2\Omega(k), \Sigma)`, solved for
all ``k`` at once: :math:`\Sigma` is fixed, so its eigendecomposition, the exact
elimination of its null space (as :func:`bingham_bayes._linalg.min_generalized_eig`) and
the whitening are shared, leaving one batched symmetric eigenproblem
(``numpy.linalg.eigh`` on an ``(N, r, r)`` stack). The Laplace precision is the negative
Hessian of :math:`t^T\Omega t / t^T\Sigma t` (corrected eq. 4.40c), batched.

This is what the one-step recursions (:class:`~bingham_bayes.recursive.RGTLS`,
:class:`~bingham_bayes.recursive.BRGTLS`, :class:`~bingham_bayes.recursive.IILRTLS`
with :math:`\Sigma = s^2 I`) approximate; comparing them shows their lag.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .. import _linalg, _validate
from .. import tls as _tls
from ..distributions.normal import Normal
from ._base import as_bool

__all__ = ["Trajectory", "trajectory"]

_CHUNK = 1 << 14


@dataclass(frozen=True)
class Trajectory:
    r"""Exact MAP and Laplace approximation after every sample.

    Attributes
    ----------
    theta : numpy.ndarray, shape (N, m)
        MAP :math:`\hat\theta(k)` after ``k + 1`` samples (row ``k``); NaN where it is
        not unique or does not exist, and (flat prior) for the first ``m - 1`` rows.
    precision : numpy.ndarray, shape (N, m, m)
        Laplace precision at the MAP (NaN where the MAP is NaN).
    cov : numpy.ndarray, shape (N, m, m)
        Its inverse; NaN where the precision is not positive definite.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import BGTLSPosterior, simulate_eiv
    >>> from bingham_bayes.recursive import trajectory
    >>> Sigma = np.array([[0.2, 0.05], [0.05, 0.1]])
    >>> D = simulate_eiv([1.5], 400, Sigma=Sigma, rng=0)
    >>> tr = trajectory(D, Sigma)
    >>> tr.theta.shape, tr.cov.shape
    ((400, 1), (400, 1, 1))
    >>> q = tr.laplace(99)  # after the first 100 rows
    >>> batch = BGTLSPosterior.from_data(D[:100], Sigma).laplace()
    >>> bool(np.allclose(q.mean, batch.mean) and np.allclose(q.cov, batch.cov))
    True
    """

    theta: np.ndarray
    precision: np.ndarray
    cov: np.ndarray

    def laplace(self, k: int) -> Normal:
        """Laplace approximation after sample ``k`` (0-based row index).

        Parameters
        ----------
        k : int
            Row index (negative counts from the end).

        Returns
        -------
        Normal
            ``Normal(theta[k], cov[k])``.

        Raises
        ------
        ValueError
            If the MAP or the covariance is undefined at ``k``.
        """
        th, C = self.theta[k], self.cov[k]
        if not (np.isfinite(th).all() and np.isfinite(C).all()):
            raise ValueError(f"the Laplace approximation is undefined after sample {k}")
        return Normal(th, C)


def _gram_chunks(D: np.ndarray, lam: float):
    """Yield ``(start, G)`` with ``G_k = lam G_{k-1} + d_k d_k'`` for one chunk of rows.

    ``G`` has shape ``(chunk, n, n)``; the filter state is carried across chunks, so the
    memory is bounded by the chunk size, not by ``N``.
    """
    N, n = D.shape
    zi = np.zeros((1, n * n))
    prev = np.zeros(n * n)
    for s in range(0, N, _CHUNK):
        blk = D[s : s + _CHUNK]
        outer = (blk[:, :, None] * blk[:, None, :]).reshape(blk.shape[0], n * n)
        if lam == 1.0:
            G = np.cumsum(outer, axis=0) + prev
        else:
            from scipy import signal  # on first use: keeps the package import light

            G, zi = signal.lfilter([1.0], [1.0, -lam], outer, axis=0, zi=zi)
        prev = G[-1]
        G = G.reshape(-1, n, n)
        yield s, 0.5 * (G + np.swapaxes(G, 1, 2))


def _batched_gtls(C: np.ndarray, S: np.ndarray, rtol: float) -> np.ndarray:
    """Smallest generalized eigenvectors of ``(C[k], S)`` for all k; NaN where degenerate."""
    N, n, _ = C.shape
    s, U = np.linalg.eigh(S)
    keep = s > _linalg.NULL_RTOL * s[-1]
    Ur, U0, sr = U[:, keep], U[:, ~keep], s[keep]
    Crr = Ur.T @ C @ Ur
    bad = np.zeros(N, dtype=bool)
    if U0.shape[1]:
        C00 = U0.T @ C @ U0
        C0r = U0.T @ C @ Ur
        C00 = 0.5 * (C00 + np.swapaxes(C00, 1, 2))
        e00 = np.linalg.eigvalsh(C00)
        scale = np.maximum(np.max(np.abs(np.diagonal(C, axis1=1, axis2=2)), axis=1), 1e-300)
        bad = e00[:, 0] <= _linalg.NULL_RTOL * scale
        C00 = np.where(bad[:, None, None], np.eye(U0.shape[1]), C00)
        X = np.linalg.solve(C00, C0r)  # C00^-1 C0r
        K = Crr - np.swapaxes(C0r, 1, 2) @ X
    else:
        K = Crr
    scl = 1.0 / np.sqrt(sr)
    Kt = K * scl[:, None] * scl[None, :]
    lam, Z = np.linalg.eigh(0.5 * (Kt + np.swapaxes(Kt, 1, 2)))
    a = Z[:, :, 0] * scl
    t = a @ Ur.T
    if U0.shape[1]:
        b = -np.einsum("kij,kj->ki", X, a)
        t = t + b @ U0.T
    if lam.shape[1] > 1:
        gap = lam[:, 1] - lam[:, 0]
        floor = 64 * np.finfo(float).eps * np.max(np.abs(lam), axis=1)  # round-off of eigh
        bad |= gap <= np.maximum(rtol * np.abs(lam[:, 1]), floor)
    tn = np.linalg.norm(t, axis=1)
    bad |= np.abs(t[:, -1]) <= _tls.EXISTENCE_TOL * tn
    theta = -t[:, :-1] / np.where(bad, 1.0, t[:, -1])[:, None]
    theta[bad] = np.nan
    return theta


def trajectory(
    D: ArrayLike,
    Sigma: ArrayLike,
    *,
    forgetting: float = 1.0,
    prior: ArrayLike | None = None,
    forget_prior: bool = False,
    rtol: float = 1e-10,
) -> Trajectory:
    r"""Exact MAP and Laplace covariance of the forgotten B-GTLS posterior after every sample.

    Parameters
    ----------
    D : array_like, shape (N, m + 1)
        Data rows, output last.
    Sigma : array_like, shape (m + 1, m + 1)
        Noise covariance of a row (PSD, may be singular, :math:`t^T\Sigma t > 0`).
    forgetting : float, optional
        :math:`\lambda \in (0, 1]`.
    prior : array_like, shape (m + 1, m + 1), optional
        Conjugate prior :math:`\Phi_p \preceq 0` (e.g. ``-0.5 * inv(P0)`` to match a
        recursive estimator started from ``P0``); default flat.
    forget_prior : bool, optional
        :math:`c_k = \lambda^k` instead of 1 (see the module notes).
    rtol : float, optional
        Relative gap of the two smallest generalized eigenvalues below which the MAP
        counts as non-unique (NaN), as :func:`bingham_bayes.tls.gtls`.

    Returns
    -------
    Trajectory
        ``theta`` ``(N, m)``, ``precision`` and ``cov`` ``(N, m, m)``; row ``k`` equals
        ``BGTLSPosterior.from_data(D[:k + 1], Sigma, prior=prior, forgetting=forgetting)``
        ``.map()`` and ``.laplace()`` (with ``forget_prior=True``; with the default the
        prior term is :math:`\Phi_p` instead of :math:`\lambda^{k+1}\Phi_p`).

    Raises
    ------
    ValueError
        For bad shapes, non-finite data, an invalid ``Sigma`` or ``prior``, or
        ``forgetting`` outside (0, 1].

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes.recursive import trajectory
    >>> rng = np.random.default_rng(1)
    >>> x = rng.normal(size=200); D = np.column_stack([x, 2 * x]) + 0.1 * rng.normal(size=(200, 2))
    >>> tr = trajectory(D, 0.01 * np.eye(2))
    >>> bool(abs(tr.theta[-1, 0] - 2.0) < 0.05)
    True
    """
    D = _tls._as_data(D, min_rows=1)
    N, n = D.shape
    S = _tls._as_sigma(Sigma, n)
    _validate.check_t_sigma(S)
    lam = _validate.as_forgetting(forgetting)
    forget_prior = as_bool(forget_prior, "forget_prior")
    Phi = None
    if prior is not None:
        Phi = _validate.as_finite_array(prior, "prior")
        if Phi.shape != (n, n):
            raise ValueError(f"`prior` must have shape ({n}, {n}); got {Phi.shape}")
        Phi = _validate.as_symmetric_matrix(Phi, "prior")
        try:
            Phi = -_validate.as_psd_matrix(-Phi, "prior")
        except ValueError:
            top = float(np.linalg.eigvalsh(Phi)[-1])
            raise ValueError(
                f"`prior` (Phi_p) must be negative semi-definite; its largest eigenvalue is "
                f"{top:.3g}"
            ) from None
    m = n - 1
    theta = np.full((N, m), np.nan)
    prec = np.full((N, m, m), np.nan)
    cov = np.full((N, m, m), np.nan)
    for s, G in _gram_chunks(D, lam):
        rows = slice(s, s + G.shape[0])
        Omega = -0.5 * G
        if Phi is not None:
            k = np.arange(s + 1, s + G.shape[0] + 1, dtype=np.float64)
            ck = lam**k if forget_prior else np.ones_like(k)
            Omega = Omega + ck[:, None, None] * Phi
        th = _batched_gtls(-2.0 * Omega, S, rtol)
        if Phi is None and s < n - 2:
            th[: n - 2 - s] = np.nan  # fewer rows than parameters (as BGTLSPosterior.from_data)
        theta[rows] = th
        ok = np.isfinite(th).all(axis=1)
        if not ok.any():
            continue
        h = _linalg.ratio_derivatives(th[ok], Omega[ok], S)[2]
        P = -0.5 * (h + np.swapaxes(h, 1, 2))
        idx = s + np.flatnonzero(ok)
        prec[idx] = P
        pd = np.linalg.eigvalsh(P)[:, 0] > 0
        if pd.any():
            C = np.linalg.inv(P[pd])
            cov[idx[pd]] = 0.5 * (C + np.swapaxes(C, 1, 2))
    return Trajectory(theta, prec, cov)
