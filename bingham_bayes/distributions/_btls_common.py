r"""Helpers shared by the two B-TLS posteriors (private).

Both posteriors model noise of one variance :math:`s^2` on every column of ``D``; their
data matrix is :math:`\Omega_D = -D^T D / (2 s^2)`.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from numpy.typing import ArrayLike
from scipy import special

from .. import _linalg, _validate
from .. import tls as _tls

__all__: list[str] = []


def noise_var(value: object, name: str = "noise_var") -> float:
    """Return a positive finite scalar noise variance, or raise naming ``name``."""
    if isinstance(value, bool):
        raise ValueError(f"`{name}` must be a positive real number; got {value!r}")
    if isinstance(value, numbers.Real):
        arr = np.asarray(float(value))
    else:
        try:
            arr = np.asarray(value)
        except Exception:  # pragma: no cover - numpy accepts nearly anything
            arr = np.asarray(None)
        if arr.dtype.kind == "c":
            raise ValueError(f"`{name}` must be a real number; got complex {value!r}")
        if arr.dtype.kind not in "iuf":
            raise ValueError(
                f"`{name}` must be a positive real number; got {type(value).__name__} {value!r}"
            )
        if arr.ndim != 0:
            raise ValueError(
                f"`{name}` must be a scalar s^2 (this posterior has the same noise variance "
                f"on every column of `D`); got an array of shape {arr.shape}. For "
                "per-column or per-row variances use BGTLSPosterior.from_data(D, Sigma) "
                "or BGTLSPosterior.from_data(D, row_var=...)"
            )
    s2 = float(arr)
    if not np.isfinite(s2) or s2 <= 0:
        raise ValueError(f"`{name}` must be a positive finite number; got {value!r}")
    return s2


def refuse_intercept(cls_name: str) -> None:
    """Raise the error for ``intercept=True`` on a family whose noise is ``s^2 I``."""
    raise ValueError(
        f"{cls_name} models noise of variance s^2 on every column, so it cannot hold an "
        "exact (noise-free) column of ones: `intercept=True` is not supported here. Fit a "
        "line or hyperplane with an intercept by "
        "BGTLSPosterior.from_data(D, s2 * np.eye(m + 1), intercept=True) (add "
        "prior=Normal(...) for a proper posterior)"
    )


def check_no_constant_column(D: np.ndarray, cls_name: str) -> None:
    """Refuse a constant non-zero regressor column (a noisy 'intercept' biases B-TLS)."""
    if D.shape[0] < 2:
        return
    X = D[:, :-1]
    top = np.max(np.abs(X), axis=0)
    const = (np.ptp(X, axis=0) <= 1e-12 * top) & (top > 0)
    if np.any(const):
        j = int(np.flatnonzero(const)[0])
        raise ValueError(
            f"column {j} of `D` is constant ({X[0, j]:.6g} in every row): {cls_name} would "
            "treat it as a noisy measurement (variance s^2) and bias the fit. For an "
            "intercept drop the column and use "
            "BGTLSPosterior.from_data(D_without_it, Sigma, intercept=True), which models "
            "it as exact"
        )


def data_matrix(D: ArrayLike, s2: float, cls_name: str, *, min_rows: int | None = None):
    """``(-D'D / (2 s^2), N)`` for validated data ``D`` without a constant regressor."""
    D = _tls._as_data(D, min_rows=min_rows)
    check_no_constant_column(D, cls_name)
    return -(D.T @ D) / (2.0 * s2), D.shape[0]


def as_theta(theta: ArrayLike, m: int) -> np.ndarray:
    """Points ``(..., m)``; for m = 1 a scalar or ``(n,)`` is ``n`` points."""
    th = _validate.as_finite_array(theta, "theta")
    if m == 1 and (th.ndim == 0 or th.shape[-1] != 1):
        th = th[..., None]
    if th.ndim == 0 or th.shape[-1] != m:
        raise ValueError(f"`theta` must have shape (..., {m}); got {th.shape}")
    return th


def out(x):
    """Return a 0-d array as a Python scalar, anything else unchanged."""
    return x[()] if np.ndim(x) == 0 else x


def rayleigh(theta: np.ndarray, Omega: np.ndarray, order: int = 2):
    """``t'Omega t / t't`` with gradient and Hessian (Sigma = I of ratio_derivatives)."""
    return _linalg.ratio_derivatives(theta, Omega, np.eye(Omega.shape[0]), order=order)


def jacobian_terms(theta: np.ndarray, order: int = 2):
    """``-(m+1)/2 log(1 + |theta|^2)``, its gradient and Hessian."""
    m = theta.shape[-1]
    # 1 + |theta|^2 = 2^(2k) (2^-2k + |2^-k theta|^2): no overflow at huge theta
    k = np.maximum(np.frexp(np.max(np.abs(theta), axis=-1))[1], 0)
    ts = np.ldexp(theta, -k[..., None])
    rs = np.ldexp(1.0, -2 * k) + np.einsum("...i,...i->...", ts, ts)  # r = 2^(2k) rs
    val = -0.5 * (m + 1) * (np.log(rs) + 2.0 * k * math.log(2.0))
    if order == 0:
        return (val,)
    grad = -(m + 1) * np.ldexp(ts / rs[..., None], -k[..., None])  # theta / r
    if order == 1:
        return val, grad
    eye = np.eye(m)
    outer = ts[..., :, None] * ts[..., None, :] / (rs**2)[..., None, None]  # theta theta'/r^2
    hess = -(m + 1) * (
        np.ldexp(eye / rs[..., None, None] - 2.0 * outer, -2 * k[..., None, None])
    )
    return val, grad, hess


def forgotten(Omega: np.ndarray, D_new: ArrayLike, s2: float, forgetting: float):
    """``(lam Omega - D'D / (2 s^2), number of rows)`` for validated new rows (eq. 5.10)."""
    lam = _validate.as_forgetting(forgetting)
    D_new = np.atleast_2d(_validate.as_finite_array(D_new, "D_new"))
    n = Omega.shape[0]
    if D_new.ndim != 2 or D_new.shape[1] != n:
        raise ValueError(f"`D_new` must have shape (M, {n}); got {D_new.shape}")
    return lam * Omega - (D_new.T @ D_new) / (2.0 * s2), D_new.shape[0]


def mvt_logpdf(x: np.ndarray, mean: np.ndarray, scale: np.ndarray, df: float) -> np.ndarray:
    """Multivariate Student-t log density (rows of ``x``)."""
    m = mean.shape[0]
    L = np.linalg.cholesky(scale)
    z = np.linalg.solve(L, (x - mean).T).T
    quad = np.einsum("ij,ij->i", z, z)
    return (
        special.gammaln(0.5 * (df + m))
        - special.gammaln(0.5 * df)
        - 0.5 * m * math.log(df * math.pi)
        - float(np.log(np.diag(L)).sum())
        - 0.5 * (df + m) * np.log1p(quad / df)
    )


def log_z_importance(
    log_kernel, laplace, size: int, rng: np.random.Generator
) -> tuple[float, float]:
    """Importance-sampling log normaliser and its delta-method standard error.

    Proposal: a multivariate Student-t with 5 degrees of freedom centred on the Laplace
    fit, covariance inflated by 1.5.
    """
    if size < 2:
        raise ValueError(f"`size` must be at least 2; got {size}")
    m = laplace.dim
    df = 5.0
    scale = 1.5 * laplace.cov
    L = np.linalg.cholesky(scale)
    z = rng.standard_normal((size, m))
    w = rng.chisquare(df, size) / df
    x = laplace.mean + (z @ L.T) / np.sqrt(w)[:, None]
    lw = log_kernel(x) - mvt_logpdf(x, laplace.mean, scale, df)
    top = float(np.max(lw))
    ew = np.exp(lw - top)
    mean = float(ew.mean())
    se = float(ew.std(ddof=1) / (math.sqrt(size) * mean))
    return top + math.log(mean), se
