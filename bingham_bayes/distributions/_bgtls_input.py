r"""Argument parsing of ``BGTLSPosterior.from_data`` (private).

The noise of the rows of ``D`` (shape (N, n), n = m + 1) is given as one of

* ``Sigma`` a scalar :math:`s^2` (:math:`s^2 I`), a vector of n variances (a common
  diagonal), an (n, n) covariance common to every row, (N, n) per-row variances (only
  where unambiguous, N != n) or (N, n, n) per-row covariances;
* ``row_var`` (N, n): per-row variances, whatever N.

``intercept=True`` appends an exact (noise-free) column of ones as the last regressor:
``[x, 1, y]``, with a zero row and column in every covariance.
"""

from __future__ import annotations

import numpy as np

from .. import _validate

# names, not the module: `bingham_bayes.tls` may be re-exported as the function
from ..tls import _as_sigma, as_row_sigmas

__all__ = ["parse_noise", "with_intercept_rows", "with_intercept_sigma"]


def _shapes(N: int, n: int) -> str:
    per_row = f"({N}, {n}) per-row variances, " if N != n else ""
    return (
        f"a scalar s^2, ({n},) variances or ({n}, {n}) common to every row, "
        f"{per_row}or ({N}, {n}, {n}) per-row covariances"
    )


def _diag_stack(v: np.ndarray) -> np.ndarray:
    S = np.zeros(v.shape + (v.shape[-1],))
    idx = np.arange(v.shape[-1])
    S[..., idx, idx] = v
    return S


def _variances(v: np.ndarray, name: str) -> np.ndarray:
    if np.any(v < 0):
        bad = tuple(int(i) for i in np.argwhere(v < 0)[0])
        raise ValueError(f"`{name}` must hold non-negative variances; entry {bad} is {v[bad]:.3g}")
    return v


def parse_noise(Sigma, row_var, N: int, n: int) -> tuple[str, np.ndarray]:
    """Return ``("common", (n, n))`` or ``("rows", (N, n, n))``, validated.

    Raises
    ------
    TypeError
        If neither or both of ``Sigma`` and ``row_var`` are given.
    ValueError
        For a shape that fits none of the forms (the message lists the valid shapes for
        this ``D``), negative variances, or a covariance that is not PSD or vanishes on
        some ``t = [theta; -1]``.
    """
    if (Sigma is None) == (row_var is None):
        raise TypeError(
            "give the noise of the rows of `D` as exactly one of `Sigma` (positional) and "
            "`row_var=` (per-row variances)"
        )
    if row_var is not None:
        v = _validate.as_finite_array(row_var, "row_var")
        if v.shape != (N, n):
            raise ValueError(
                f"`row_var` must have shape ({N}, {n}), one variance per entry of `D` "
                f"(shape {(N, n)}); got {v.shape}"
            )
        return "rows", as_row_sigmas(_diag_stack(_variances(v, "row_var")), N, n, name="row_var")
    S = _validate.as_finite_array(Sigma, "Sigma")
    if S.ndim == 0:
        s2 = float(S)
        if s2 <= 0:
            raise ValueError(f"`Sigma` as a scalar must be a positive variance s^2; got {s2!r}")
        return "common", _as_sigma(s2 * np.eye(n), n, name="Sigma")
    if S.ndim == 1 and S.shape == (n,):
        return "common", _as_sigma(np.diag(_variances(S, "Sigma")), n, name="Sigma")
    if S.ndim == 2 and S.shape == (n, n):
        try:
            return "common", _as_sigma(S, n, name="Sigma")
        except ValueError as exc:
            if N != n:
                raise
            raise ValueError(
                f"{exc} (an ({n}, {n}) `Sigma` is the covariance of every row; per-row "
                f"variances of N = {N} = m + 1 rows go in `row_var=`)"
            ) from None
    if S.ndim == 2 and S.shape == (N, n):  # N != n here
        return "rows", as_row_sigmas(_diag_stack(_variances(S, "Sigma")), N, n, name="Sigma")
    if S.ndim == 3:
        return "rows", as_row_sigmas(S, N, n, name="Sigma")
    hint = ""
    if S.ndim == 2 and N == n and S.shape[1] == n:
        hint = f"; per-row variances with N = {N} = m + 1 rows go in `row_var=`"
    raise ValueError(
        f"`Sigma` must be {_shapes(N, n)} to match `D` of shape ({N}, {n}); got shape "
        f"{S.shape}{hint}"
    )


def with_intercept_rows(D: np.ndarray) -> np.ndarray:
    """``[x, 1, y]``: a column of ones before the output."""
    return np.insert(D, D.shape[-1] - 1, 1.0, axis=-1)


def with_intercept_sigma(S: np.ndarray) -> np.ndarray:
    """Covariances ``(..., n, n)`` with a zero row and column at the ones column."""
    k = S.shape[-1] - 1
    S = np.insert(S, k, 0.0, axis=-1)
    return np.insert(S, k, 0.0, axis=-2)
