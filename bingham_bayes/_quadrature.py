r"""Vectorised quadrature in one and two dimensions around a peaked integrand.

A composite Gauss-Legendre product rule in the coordinates whitened by a Gaussian
guide (the Laplace fit), :math:`x = \mu + L u`: panels in each whitened coordinate
break at :math:`u = 0, \pm 1, \pm 2, \pm 3, \pm 5, \pm 8, \pm 12, \pm 20, \pm 40, \pm 60`,
each with a 24-point rule (the error estimate is the difference to a 12-point rule on
the same panels). Mass beyond 60 guide standard deviations is neglected. Adaptive
scalar quadrature would need one Python call per node; here the integrand is
evaluated once on all nodes (about 1e5 in 2-D).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["integrate_peaked"]

_BREAKS = np.array([0.0, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 20.0, 40.0, 60.0])
_EDGES = np.concatenate([-_BREAKS[:0:-1], _BREAKS])


def _rule(k: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(k)
    lo, hi = _EDGES[:-1, None], _EDGES[1:, None]
    nodes = 0.5 * (hi - lo) * x + 0.5 * (hi + lo)
    weights = 0.5 * (hi - lo) * w
    return nodes.ravel(), weights.ravel()


_FINE = _rule(24)
_COARSE = _rule(12)


def _tensor(func, mean, L, rule, m):
    u1, w1 = rule
    grids = np.meshgrid(*([u1] * m), indexing="ij")
    u = np.stack([g.ravel() for g in grids], axis=1)
    w = np.prod(np.meshgrid(*([w1] * m), indexing="ij"), axis=0).ravel()
    x = mean + u @ L.T
    return float(np.sum(w * func(x))) * float(abs(np.prod(np.diag(L))))


def integrate_peaked(
    func: Callable[[np.ndarray], np.ndarray],
    mean: np.ndarray,
    cov: np.ndarray,
) -> tuple[float, float]:
    """Integrate a vectorised ``func`` over R^1 or R^2, guided by a Gaussian.

    Parameters
    ----------
    func : callable
        ``func(x) -> values`` for ``x`` of shape ``(n, m)``, returning shape ``(n,)``.
    mean : numpy.ndarray, shape (m,)
        Centre of the guide (e.g. the Laplace mean).
    cov : numpy.ndarray, shape (m, m)
        Covariance of the guide (positive definite).

    Returns
    -------
    value : float
        The integral.
    error : float
        Estimated absolute error (24- vs 12-point rules).

    Raises
    ------
    ValueError
        If m is not 1 or 2.
    """
    mean = np.asarray(mean, dtype=float)
    m = mean.shape[0]
    if m not in (1, 2):
        raise ValueError(f"quadrature is available for m <= 2; here m = {m}")
    L = np.linalg.cholesky(np.asarray(cov, dtype=float))
    fine = _tensor(func, mean, L, _FINE, m)
    coarse = _tensor(func, mean, L, _COARSE, m)
    return fine, abs(fine - coarse)
