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

__all__ = [
    "check_layout",
    "check_transposed",
    "parse_noise",
    "with_intercept_rows",
    "with_intercept_sigma",
]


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
        S = _check_output_variance(_diag_stack(_variances(v, "row_var")), "row_var")
        return "rows", as_row_sigmas(S, N, n, name="row_var")
    S = _validate.as_finite_array(Sigma, "Sigma")
    if S.ndim == 0:
        s2 = float(S)
        if s2 <= 0:
            raise ValueError(f"`Sigma` as a scalar must be a positive variance s^2; got {s2!r}")
        return "common", _as_sigma(s2 * np.eye(n), n, name="Sigma")
    if S.ndim == 1 and S.shape == (n,):
        S = _check_output_variance(np.diag(_variances(S, "Sigma")), "Sigma")
        return "common", _as_sigma(S, n, name="Sigma")
    if S.ndim == 2 and S.shape == (n, n):
        _check_output_variance(S, "Sigma")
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
        S = _check_output_variance(_diag_stack(_variances(S, "Sigma")), "Sigma")
        return "rows", as_row_sigmas(S, N, n, name="Sigma")
    if S.ndim == 3:
        if S.shape[1:] == (n, n):
            _check_output_variance(S, "Sigma")
        return "rows", as_row_sigmas(S, N, n, name="Sigma")
    hint = ""
    if S.ndim == 2 and N == n and S.shape[1] == n:
        hint = f"; per-row variances with N = {N} = m + 1 rows go in `row_var=`"
    raise ValueError(
        f"`Sigma` must be {_shapes(N, n)} to match `D` of shape ({N}, {n}); got shape "
        f"{S.shape}{hint}"
    )


def check_transposed(D: np.ndarray, Sigma, row_var, has_prior: bool) -> None:
    """Refuse a ``D`` that looks transposed.

    Few rows, many columns, and a noise whose shape fits ``D.T``; or, without a prior
    (where so few rows could not be fitted anyway), at least 10 columns and 5 times as
    many columns as rows.
    """
    N, n = D.shape
    if not (N < n - 1 and N <= 10):
        return
    shapes = [np.shape(a) for a in (Sigma, row_var) if a is not None]
    fits_transposed = any(sh in ((n, N), (n, N, N), (N,), (N, N)) for sh in shapes)
    wide = n >= 10 and n >= 5 * N  # far more columns than rows: no plausible layout
    if fits_transposed or (wide and not has_prior):
        raise ValueError(
            f"`D` has shape {D.shape}: {N} row(s) of {n} columns, one row per sample "
            f"with the output last, i.e. {n - 1} regressors; it looks transposed (did you "
            f"mean {n} samples of {N} columns? pass `D.T`)"
        )


def _check_output_variance(S: np.ndarray, name: str) -> np.ndarray:
    """Refuse covariances ``(..., n, n)`` that give the output zero variance, in plain words."""
    out = np.diagonal(S, axis1=-2, axis2=-1)[..., -1]
    if np.any(out == 0):
        where = f" (row {int(np.flatnonzero(np.ravel(out) == 0)[0])})" if S.ndim == 3 else ""
        raise ValueError(_zero_output_message(name, where))
    return S


def _zero_output_message(name: str, where: str) -> str:
    """Plain words for an exact output (zero variance of the last column)."""
    return (
        f"`{name}`{where} gives the output (the last column of `D`) zero variance: an exact "
        "output makes the B-GTLS kernel t'Omega t / t'Sigma t singular; give the output "
        "its measurement variance (exact regressors with a noisy output, i.e. least "
        "squares, is Sigma = diag(0, ..., 0, s^2))"
    )


def check_layout(D: np.ndarray, kind: str, S: np.ndarray, intercept: bool) -> None:
    """Plain words for natural mistakes in the columns of ``D`` (before the ones column).

    With ``intercept=True``: a column of ones (or any constant column) of ``D`` duplicates
    the intercept the fit adds; a constant regressor then has no solution (the best
    hyperplane contains the output axis) and an exact one makes the error-free block
    singular.
    """
    if not intercept or D.shape[0] < 2:
        return
    const = np.all(D[:, :-1] == D[:1, :-1], axis=0)
    if not np.any(const):
        return
    j = int(np.flatnonzero(const)[0])
    var = np.diagonal(S, axis1=-2, axis2=-1)[..., j]
    exact = bool(np.all(var == 0))
    what = "a column of ones" if np.all(D[:, j] == 1.0) else f"constant (every entry {D[0, j]:.6g})"
    raise ValueError(
        f"column {j} of `D` is {what}"
        + (" with zero variance" if exact else "")
        + ": it duplicates the intercept that `intercept=True` adds (a column of ones), so "
        "the fit has no unique solution; drop that column, or keep it and pass "
        "intercept=False"
    )


def with_intercept_rows(D: np.ndarray) -> np.ndarray:
    """``[x, 1, y]``: a column of ones before the output."""
    return np.insert(D, D.shape[-1] - 1, 1.0, axis=-1)


def with_intercept_sigma(S: np.ndarray) -> np.ndarray:
    """Covariances ``(..., n, n)`` with a zero row and column at the ones column."""
    k = S.shape[-1] - 1
    S = np.insert(S, k, 0.0, axis=-1)
    return np.insert(S, k, 0.0, axis=-2)
