r"""Batch point solvers for errors-in-variables regression: LS, TLS, GTLS.

Data convention (thesis eq. 2.27): ``D`` has one row :math:`d_i = [x_i; y_i]` per
sample, the output last, shape ``(N, m + 1)``; the parameters :math:`\theta` (shape
``(m,)``) define the hyperplane :math:`d^T t = 0` with :math:`t = [\theta; -1]`.

- :func:`ls` -- ordinary least squares, ``y ~ X theta``;
- :func:`tls` -- total least squares by SVD (Theorem 2);
- :func:`gtls` -- generalized TLS for a noise covariance ``Sigma`` that may be singular
  (zero-variance columns: LS and mixed LS-TLS are special cases), by the generalized
  eigenproblem (Theorem 3, eq. 2.38) or Gleser's transformation (Theorem 4); with one
  covariance per row (heteroscedastic, York-type regression) by damped Newton;
- :func:`corrected_data` -- the corrected data, i.e. the expectation of the hidden
  variables given the data and :math:`\theta` (Lemma 1, eq. 4.14);
- :func:`nearest_pd` -- nearest positive-definite matrix to a numerically semi-definite
  one (for Gleser's transformation).

No-solution cases raise :class:`NoSolutionError` (a :class:`ValueError`); non-unique
solutions warn with :class:`NonUniqueSolutionWarning`; a noise variance too small to
matter (below ``VARIANCE_RTOL`` of the others, unit-free) is set to zero with a
:class:`NegligibleVarianceWarning`.

The module is callable: ``bingham_bayes.tls(D)`` is ``bingham_bayes.tls.tls(D)`` (the
issue's public name), while ``bingham_bayes.tls.gtls`` etc. stay module attributes.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
from numpy.typing import ArrayLike

from . import _callable_module, _linalg, _validate

__all__ = [
    "ls",
    "tls",
    "gtls",
    "corrected_data",
    "nearest_pd",
    "NoSolutionError",
    "NonUniqueSolutionWarning",
    "NegligibleVarianceWarning",
]

#: ``|t_{m+1}| / |t|`` at or below this counts as "no solution" (hyperplane contains
#: the output axis).
EXISTENCE_TOL = 1e-12


class NoSolutionError(ValueError):
    """The (G)TLS problem has no solution: the last entry of the minimising vector is 0.

    Examples
    --------
    A vertical line has no slope: the best-fitting hyperplane contains the output axis.

    >>> import numpy as np
    >>> from bingham_bayes import NoSolutionError, tls
    >>> D = np.array([[0.0, 1.0], [0.0, -1.0], [0.0, 2.0]])  # x = 0 for every y
    >>> try:
    ...     tls(D)
    ... except NoSolutionError as exc:
    ...     print(type(exc).__name__, "is a ValueError:", isinstance(exc, ValueError))
    NoSolutionError is a ValueError: True
    """


class NonUniqueSolutionWarning(UserWarning):
    """The solution is not unique (a repeated smallest (generalized) singular value).

    Examples
    --------
    Points spread equally in every direction determine no line:

    >>> import warnings
    >>> import numpy as np
    >>> from bingham_bayes import NonUniqueSolutionWarning, tls
    >>> D = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     theta = tls(D)
    >>> caught[0].category is NonUniqueSolutionWarning
    True
    """


class NegligibleVarianceWarning(UserWarning):
    """A noise variance is negligible next to the others and is treated as exactly zero.

    Examples
    --------
    A variance 1e-20 next to a unit variance makes its column error-free: the fit is then
    exactly least squares.

    >>> import warnings
    >>> import numpy as np
    >>> from bingham_bayes import gtls, ls
    >>> from bingham_bayes.tls import NegligibleVarianceWarning
    >>> rng = np.random.default_rng(0)
    >>> x = rng.standard_normal(50)
    >>> D = np.column_stack([x, 2.0 * x + 0.1 * rng.standard_normal(50)])
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     theta = gtls(D, np.diag([1e-20, 1.0]))
    >>> caught[0].category is NegligibleVarianceWarning
    True
    >>> bool(np.allclose(theta, ls(D[:, :1], D[:, 1]), rtol=1e-12))
    True
    """


#: A noise variance counts as zero (its column as error-free) when, measured relative to
#: the mean square of its data column (a unit-free noise-to-signal ratio), it is below
#: this fraction of the largest such ratio.
VARIANCE_RTOL = 1e-12


# ---------------------------------------------------------------------- validation
def _as_data(D: ArrayLike, *, min_rows: int | None = None, name: str = "D") -> np.ndarray:
    D = _validate.as_finite_array(D, name, ndim=2)
    if D.shape[1] < 2:
        raise ValueError(
            f"`{name}` must have at least 2 columns (m >= 1 regressors and the output "
            f"last); got shape {D.shape}"
        )
    m = D.shape[1] - 1
    need = m if min_rows is None else min_rows
    if D.shape[0] < need:
        raise ValueError(
            f"`{name}` has {D.shape[0]} row(s), fewer than the {need} needed for "
            f"{m} parameter(s); got shape {D.shape}"
        )
    return D


def _as_sigma(Sigma: ArrayLike, n: int, *, name: str = "Sigma") -> np.ndarray:
    """Validate a PSD, non-zero noise covariance of shape (n, n)."""
    S = _validate.as_finite_array(Sigma, name)
    if S.shape != (n, n):
        raise ValueError(f"`{name}` must have shape ({n}, {n}) to match `D`; got {S.shape}")
    S = _validate.as_psd_matrix(S, name)
    if not np.any(S):
        raise ValueError(f"`{name}` must not be the zero matrix")
    _check_psd_unit_free(S[None], name)
    return S


def _check_psd_unit_free(S: np.ndarray, name: str) -> None:
    """Raise unless every ``S[i]`` is PSD after equilibration (units-independent test).

    The same test as ``_validate.as_psd_matrix`` (which now equilibrates too), for a
    stack of per-row covariances at once.
    """
    d = np.diagonal(S, axis1=1, axis2=2)
    bad = np.argwhere(d < 0)
    if bad.size:
        i, j = (int(v) for v in bad[0])
        where = f"`{name}[{i}]`" if S.shape[0] > 1 else f"`{name}`"
        raise ValueError(
            f"{where} must be positive semi-definite; diagonal entry {j} is {d[i, j]:.3g}"
        )
    sc = _linalg.equilibrate(S)
    w = np.linalg.eigvalsh(S * sc[:, :, None] * sc[:, None, :])
    top = np.maximum(np.max(np.abs(w), axis=1), np.finfo(float).tiny)
    bad = np.flatnonzero(w[:, 0] < -1e-10 * top)
    if bad.size:
        i = int(bad[0])
        where = f"`{name}[{i}]`" if S.shape[0] > 1 else f"`{name}`"
        raise ValueError(
            f"{where} must be positive semi-definite; with its diagonal scaled to 1 its "
            f"smallest eigenvalue is {w[i, 0]:.3g}"
        )


def as_row_sigmas(Sigma: ArrayLike, N: int, n: int, *, name: str = "Sigma") -> np.ndarray:
    """Validate per-row covariances ``(N, n, n)``: symmetric, PSD, ``t'S_i t > 0``.

    Parameters
    ----------
    Sigma : array_like, shape (N, n, n)
        One covariance per row of the data.
    N, n : int
        Expected number of rows and size ``m + 1``.
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    numpy.ndarray, shape (N, n, n)
        The symmetrised covariances.

    Raises
    ------
    ValueError
        If a covariance is of the wrong shape, non-symmetric, indefinite, or vanishes
        on some ``t = [theta; -1]`` (its null space has a vector with non-zero last
        entry, so ``t' Sigma_i t = 0`` for some theta).
    """
    S = _validate.as_finite_array(Sigma, name, ndim=3)
    if S.shape != (N, n, n):
        raise ValueError(f"`{name}` must have shape ({N}, {n}, {n}) to match `D`; got {S.shape}")
    scale = np.max(np.abs(S), axis=(1, 2))
    asym = np.max(np.abs(S - np.swapaxes(S, 1, 2)), axis=(1, 2))
    bad = np.flatnonzero(asym > _validate.SYMMETRY_RTOL * np.maximum(scale, np.finfo(float).tiny))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"`{name}[{i}]` must be symmetric; largest |a_jk - a_kj| is {asym[i]:.3g}")
    S = 0.5 * (S + np.swapaxes(S, 1, 2))
    w = np.linalg.eigvalsh(S)
    top = np.maximum(np.max(np.abs(w), axis=1), np.finfo(float).tiny)
    neg = np.flatnonzero(w[:, 0] < -1e-10 * top)
    if neg.size:
        i = int(neg[0])
        raise ValueError(
            f"`{name}[{i}]` must be positive semi-definite; smallest eigenvalue is {w[i, 0]:.3g}"
        )
    _check_psd_unit_free(S, name)
    # null-space test in unit-free (equilibrated) coordinates
    sc = _linalg.equilibrate(S)
    w, U = np.linalg.eigh(S * sc[:, :, None] * sc[:, None, :])
    top = np.maximum(np.max(np.abs(w), axis=1), np.finfo(float).tiny)
    null = w <= _linalg.NULL_RTOL * top[:, None]
    # squared length of the projection of e_{m+1} on the null space of each Sigma_i
    last_in_null = np.sum(np.where(null, U[:, -1, :] ** 2, 0.0), axis=1)
    bad = np.flatnonzero(last_in_null > 1e-12)
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"`{name}[{i}]` vanishes on some t = [theta; -1] (t' Sigma t = 0): its null "
            "space must lie in the regressor coordinates (an exact output would make the "
            "kernel singular)"
        )
    return S


def _as_rtol(rtol: object) -> float:
    val = _validate.as_real_scalar(rtol, "rtol")
    if not 0.0 <= val < 1.0:
        raise ValueError(f"`rtol` must lie in [0, 1); got {rtol!r}")
    return val


def _check_unique(lo: float, hi: float, scale: float, rtol: float, what: str) -> None:
    if np.isfinite(hi) and hi - lo <= rtol * max(abs(scale), np.finfo(float).tiny):
        warnings.warn(
            f"the solution is not unique: the two smallest {what} are equal within "
            f"rtol={rtol:g} ({lo:.6g} and {hi:.6g})",
            NonUniqueSolutionWarning,
            stacklevel=3,
        )


def _theta_from_t(t: np.ndarray, what: str, last_ratio: float | None = None) -> np.ndarray:
    """``-t[:-1] / t[-1]``, or NoSolutionError when the last entry vanishes.

    ``last_ratio`` is ``|t_last| / |t|`` measured in unit-free (whitened or
    equilibrated) coordinates; default: measured on ``t`` itself.
    """
    ratio = abs(t[-1]) / np.linalg.norm(t) if last_ratio is None else last_ratio
    if ratio <= EXISTENCE_TOL:
        raise NoSolutionError(
            f"no {what} solution: the last entry of the minimising vector is "
            f"{t[-1]:.3g} (the best-fitting hyperplane contains the output axis)"
        )
    return -t[:-1] / t[-1]


# ---------------------------------------------------------------------- solvers
def ls(X: ArrayLike, y: ArrayLike) -> np.ndarray:
    r"""Ordinary least squares :math:`\hat\theta = \arg\min |y - X\theta|^2`.

    Parameters
    ----------
    X : array_like, shape (N, m)
        Regressors (assumed noise-free).
    y : array_like, shape (N,)
        Outputs.

    Returns
    -------
    numpy.ndarray, shape (m,)
        The least-squares solution (minimum-norm when ``X`` is rank deficient).

    Raises
    ------
    ValueError
        For non-finite input, mismatched shapes or fewer rows than parameters.

    Warns
    -----
    NonUniqueSolutionWarning
        If ``X`` is numerically rank deficient.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import ls
    >>> X = np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 2.0]])
    >>> np.round(ls(X, [1.0, 3.0, 5.0]), 12)
    array([1., 2.])
    """
    X = _validate.as_finite_array(X, "X", ndim=2)
    y = _validate.as_finite_array(y, "y", ndim=1)
    if y.shape[0] != X.shape[0]:
        raise ValueError(f"`y` must have {X.shape[0]} entries to match `X`; got shape {y.shape}")
    if X.shape[0] < X.shape[1]:
        raise ValueError(f"`X` has {X.shape[0]} row(s), fewer than its {X.shape[1]} parameter(s)")
    theta, _, rank, _ = np.linalg.lstsq(X, y, rcond=None)
    if rank < X.shape[1]:
        warnings.warn(
            f"the least-squares solution is not unique: `X` has rank {rank} < {X.shape[1]}",
            NonUniqueSolutionWarning,
            stacklevel=2,
        )
    return theta


def tls(D: ArrayLike, *, rtol: float = 1e-10) -> np.ndarray:
    r"""Total least squares by SVD (Theorem 2).

    Parameters
    ----------
    D : array_like, shape (N, m + 1)
        Data, one row :math:`[x_i; y_i]` per sample, output last; ``N >= m``.
    rtol : float, optional
        The solution is reported non-unique when
        :math:`\sigma_m - \sigma_{m+1} \le \mathrm{rtol}\,\sigma_1`.

    Returns
    -------
    numpy.ndarray, shape (m,)
        :math:`\hat\theta = -v_{12} / v_{22}` for the right singular vector
        :math:`v = [v_{12}; v_{22}]` of the smallest singular value.

    Raises
    ------
    NoSolutionError
        If :math:`v_{22} = 0` (a ``ValueError``).
    ValueError
        For non-finite data or fewer rows than parameters.

    Warns
    -----
    NonUniqueSolutionWarning
        If :math:`\sigma_m = \sigma_{m+1}` within ``rtol``.

    Notes
    -----
    Theorem 2 prints :math:`D = V \Sigma V^T`; the SVD is :math:`D = U \Sigma V^T`, and
    the correction is :math:`D - \hat D = \sigma_{m+1} u_{m+1} v_{m+1}^T`
    (:func:`corrected_data` with ``Sigma=None`` gives :math:`\hat D`).

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import tls
    >>> rng = np.random.default_rng(0)
    >>> x = rng.standard_normal(500)
    >>> D = np.column_stack([x, 2.0 * x]) + 0.1 * rng.standard_normal((500, 2))
    >>> np.round(tls(D), 3)
    array([2.006])
    """
    D = _as_data(D)
    rtol = _as_rtol(rtol)
    n = D.shape[1]
    D = _pow2_rescaled(D)  # exact rescaling: no over- or underflow
    _, s, Vt = np.linalg.svd(D, full_matrices=D.shape[0] < n)
    s = np.concatenate([s, np.zeros(n - s.shape[0])])
    _check_unique(s[-1], s[-2], s[0], rtol, "singular values")
    return _theta_from_t(Vt[-1], "TLS")


def nearest_pd(A: ArrayLike, *, rtol: float = 1e-10) -> np.ndarray:
    r"""Nearest symmetric positive-definite matrix (Frobenius norm, eigenvalue floor).

    Parameters
    ----------
    A : array_like, shape (n, n)
        Symmetric (within ``1e-10``) matrix, typically a numerically semi-definite
        covariance.
    rtol : float, optional
        Eigenvalues are raised to at least ``rtol * max|eig(A)|``.

    Returns
    -------
    numpy.ndarray, shape (n, n)
        :math:`U \max(\Lambda, \delta) U^T`, the closest matrix to ``A`` in Frobenius
        norm among symmetric matrices with eigenvalues :math:`\ge \delta`
        (Higham 1988, with the floor :math:`\delta = \mathrm{rtol} \max|\lambda|`).

    Raises
    ------
    ValueError
        If ``A`` is not a finite symmetric matrix, ``A`` is zero, or ``rtol`` is not
        in (0, 1).

    Notes
    -----
    The thesis suggests this for Gleser's transformation of a semi-definite covariance
    (Sec. 2.8, ref. [130]). The result is only an approximation of the singular problem
    and :math:`E^{-1}` grows like :math:`\delta^{-1/2}`; :func:`gtls` with
    ``method="eig"`` solves the singular problem exactly instead.

    References
    ----------
    .. [1] N. J. Higham, "Computing a nearest symmetric positive semidefinite matrix",
       Linear Algebra Appl. 103, 103-118, 1988.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import nearest_pd
    >>> A = np.ones((2, 2))  # positive semi-definite, singular
    >>> bool(np.linalg.eigvalsh(nearest_pd(A))[0] > 0.0)
    True
    """
    A = _validate.as_symmetric_matrix(A, "A")
    if not (0.0 < _validate.as_real_scalar(rtol, "rtol") < 1.0):
        raise ValueError(f"`rtol` must lie in (0, 1); got {rtol!r}")
    top = float(np.max(np.abs(np.linalg.eigvalsh(A))))
    if top == 0.0:
        raise ValueError("`A` must not be the zero matrix")
    return _linalg.nearest_pd(A, rtol * top)


def gtls(
    D: ArrayLike,
    Sigma: ArrayLike,
    *,
    method: str = "eig",
    weights: ArrayLike | None = None,
    rtol: float = 1e-10,
) -> np.ndarray:
    r"""Generalized total least squares for noise covariance ``Sigma``.

    Parameters
    ----------
    D : array_like, shape (N, m + 1)
        Data, one row :math:`[x_i; y_i]` per sample, output last.
    Sigma : array_like, shape (m + 1, m + 1) or (N, m + 1, m + 1)
        Noise covariance of a row (symmetric positive **semi**-definite, up to scale),
        or one per row (heteroscedastic). Zero-variance (error-free) columns are
        allowed: ``diag(0, ..., 0, s^2)`` is least squares, ``diag(0, I)`` mixed LS-TLS,
        and a constant column of ones with zero variance fits an intercept.
    method : {"eig", "gleser"}, optional
        ``"eig"``: the smallest generalized eigenpair of :math:`(D^T D, \Sigma)`
        (Theorem 3, eq. 2.38), singular ``Sigma`` handled by exact elimination of its
        null space. ``"gleser"``: Gleser's transformation (Theorem 4): TLS of
        :math:`D E` with :math:`E^{-T} E^{-1} = \Sigma`, ``E`` upper triangular;
        needs ``Sigma > 0`` (see :func:`nearest_pd`). Per-row ``Sigma``: ``"eig"`` only.
    weights : array_like, shape (N,), optional
        Non-negative row weights (e.g. forgetting), default 1, not all zero: the
        objective is :math:`\sum_i w_i (d_i^T t)^2 / t^T \Sigma_i t`.
    rtol : float, optional
        Relative gap below which the two smallest generalized eigenvalues count as
        equal (non-unique solution).

    Returns
    -------
    numpy.ndarray, shape (m,)
        :math:`\hat\theta = -z_{12} / z_{22}` for the minimiser ``z`` of
        :math:`z^T D^T D z / z^T \Sigma z`; for per-row covariances the minimiser of
        :math:`\sum_i w_i (d_i^T t)^2 / (t^T \Sigma_i t)` found by damped Newton from the
        GTLS solution of the average covariance.

    Raises
    ------
    NoSolutionError
        If the minimiser has a zero last entry (a ``ValueError``).
    ValueError
        For non-finite data, shape mismatches, a non-symmetric, indefinite or zero
        ``Sigma``, ``method="gleser"`` with a singular ``Sigma``, collinear error-free
        columns, all-zero ``weights`` or fewer positive weights than parameters, or
        (per-row) a ``Sigma_i`` with ``t' Sigma_i t = 0`` for some theta.

    Warns
    -----
    NonUniqueSolutionWarning
        If the two smallest generalized eigenvalues coincide within ``rtol``, or the
        heteroscedastic objective is flat at its maximiser.
    NegligibleVarianceWarning
        If a noise variance is negligible (``method="eig"``, one ``Sigma``; see Notes)
        and its column is treated as error-free.

    Notes
    -----
    Gleser (Theorem 4): with :math:`v'` the smallest right singular vector of
    :math:`DE`, :math:`v = E v'` and :math:`\hat\theta = -v_{12}/v_{22}` (eq. 2.39).
    Both methods give the same :math:`\hat\theta` for ``Sigma > 0``.

    Scale first, then decide: ``D``, ``Sigma`` and ``weights`` are each rescaled by a
    power of two (exact) so that nothing over- or underflows (``gtls(1e200 * D, S)``
    is ``gtls(D, S)``), and the columns are equilibrated (noisy ones to unit noise
    variance, error-free ones to unit norm) before any rank or null-space decision.
    With ``method="eig"`` the solution is then computed from the data by one QR
    factorisation (:func:`bingham_bayes._linalg.min_generalized_eig_data`), never from
    :math:`D^T D`, so it does not depend on the units or offsets of the columns
    (affine equivariance: ``gtls(D M', M Sigma M')`` is ``A^-T gtls(D, Sigma)`` for
    ``M = blockdiag(A, 1)``); eigenvalues of the equilibrated ``Sigma`` below ``1e-10``
    times its largest count as exact zeros (error-free directions, solved by least
    squares). A variance :math:`\Sigma_{jj} > 0` whose noise-to-signal ratio
    :math:`\Sigma_{jj} / \overline{d_j^2}` is below ``VARIANCE_RTOL`` (1e-12) times the
    largest ratio is set to zero with a warning: the exact solution with that variance
    differs from the zero-variance one by that order, while whitening by it would cost
    up to half the digits. On both sides of the threshold the result agrees with the
    exact (50-digit) solution of the pencil to about 1e-13 (``tests/test_tls.py``), so
    it is continuous in the variance.

    Examples
    --------
    A line :math:`y = 0.8 x + 1` with noise on x and y: the intercept is the coefficient of
    a column of ones with zero variance, inserted before the output.

    >>> import numpy as np
    >>> from bingham_bayes import gtls, simulate_eiv
    >>> D = simulate_eiv([0.8, 1.0], 400, Sigma=np.diag([0.25, 0.25]), intercept=True, rng=0)
    >>> D1 = np.column_stack([D[:, 0], np.ones(len(D)), D[:, 1]])  # [x, 1, y]
    >>> np.round(gtls(D1, np.diag([0.25, 0.0, 0.25])), 3)  # [slope, intercept]
    array([0.773, 1.018])
    """
    D = _as_data(D)
    N, n = D.shape
    S_raw = _validate.as_finite_array(Sigma, "Sigma")
    w = _as_weights(weights, N, m=n - 1)
    rtol = _as_rtol(rtol)
    if method not in ("eig", "gleser"):
        raise ValueError(f"`method` must be 'eig' or 'gleser'; got {method!r}")
    # scale first (exact powers of two: the solution is unchanged)
    Ds = _pow2_rescaled(D)
    ws = _pow2_rescaled(w)
    X = Ds if weights is None else Ds * np.sqrt(ws)[:, None]
    if S_raw.ndim == 3:
        if method != "eig":
            raise ValueError(f"per-row `Sigma` supports only method='eig'; got {method!r}")
        S = as_row_sigmas(S_raw, N, n)
        S = np.ldexp(S, _linalg.pow2_exponent(np.diagonal(S, axis1=1, axis2=2)))
        return _gtls_rows(Ds, S, ws, X, rtol=rtol)
    S = _as_sigma(S_raw, n)
    if method == "eig":
        return _gtls_common(X, S, rtol=rtol)
    S = np.ldexp(S, _linalg.pow2_exponent(np.diagonal(S)))
    # Gleser: TLS of the equilibrated, whitened data
    sc = 1.0 / np.sqrt(np.maximum(np.diagonal(S), np.finfo(float).tiny))
    try:
        E = _linalg.gleser_factor(S * sc[:, None] * sc[None, :])
    except np.linalg.LinAlgError:
        raise ValueError(
            "`Sigma` must be positive definite for method='gleser'; use "
            "method='eig' (exact for singular Sigma) or nearest_pd(Sigma)"
        ) from None
    Dp = (X * sc[None, :]) @ E
    _, s, Vt = np.linalg.svd(Dp, full_matrices=N < n)
    s = np.concatenate([s, np.zeros(n - s.shape[0])])
    _check_unique(s[-1] ** 2, s[-2] ** 2, s[-2] ** 2, rtol, "generalized eigenvalues")
    # v = E v' and (E v')_last = e22 v'_last: judge existence on the whitened v'
    return _theta_from_t(sc * (E @ Vt[-1]), "GTLS", last_ratio=abs(float(Vt[-1, -1])))


def _as_weights(weights: ArrayLike | None, N: int, m: int | None = None) -> np.ndarray:
    if weights is None:
        return np.ones(N)
    w = _validate.as_finite_array(weights, "weights", ndim=1)
    if w.shape != (N,):
        raise ValueError(f"`weights` must have shape ({N},) to match `D`; got {w.shape}")
    if np.any(w < 0):
        raise ValueError(f"`weights` must be non-negative; smallest is {w.min():.3g}")
    k = int(np.count_nonzero(w))
    if k == 0:
        raise ValueError("`weights` must not all be zero")
    if m is not None and k < m:
        raise ValueError(
            f"`weights` leave {k} row(s) with positive weight, fewer than the {m} "
            f"needed for {m} parameter(s)"
        )
    return w


def _pow2_rescaled(x: np.ndarray) -> np.ndarray:
    """``x`` times a power of two (exact) if its largest entry is beyond 2^+-400, else ``x``.

    Within that range no sum of squares of N < 2^200 entries can over- or underflow.
    """
    k = _linalg.pow2_exponent(x)
    return np.ldexp(x, k) if abs(k) > 400 else x


def _drop_negligible_variances(S: np.ndarray, ms: np.ndarray, raw_diag: np.ndarray) -> np.ndarray:
    """Zero the variances below ``VARIANCE_RTOL`` (unit-free, see :func:`gtls`), warning.

    ``ms`` holds the column sums of squares of the (weighted, rescaled) data.
    """
    d = np.diagonal(S)
    ok = (d > 0) & (ms > 0)
    if not np.any(ok):
        return S
    ratio = np.where(ok, d / np.where(ok, ms, 1.0), 0.0)
    tiny = ok & (ratio < VARIANCE_RTOL * ratio.max())
    if not np.any(tiny):
        return S
    cols = [int(j) for j in np.flatnonzero(tiny)]
    what = ", ".join(f"column {j} ({raw_diag[j]:.3g})" for j in cols)
    warnings.warn(
        f"`Sigma` has negligible variance on {what}: relative to the data it is below "
        f"{VARIANCE_RTOL:g} times the largest noise-to-signal ratio, so the column is "
        "treated as error-free (the exact solution differs by that order)",
        NegligibleVarianceWarning,
        stacklevel=3,
    )
    S = S.copy()
    S[tiny, :] = 0.0
    S[:, tiny] = 0.0
    return S


def _dependent_message(S: np.ndarray) -> str:
    exact = [int(j) for j in np.flatnonzero(np.diagonal(S) == 0)]
    cols = f" (zero-variance columns {exact})" if exact else ""
    return (
        f"the error-free columns of `D`{cols} (the null space of `Sigma`) are linearly "
        "dependent (after weighting, in unit-free coordinates), so the GTLS problem is "
        "degenerate (0/0)"
    )


def _gtls_data(
    X: np.ndarray, S: np.ndarray, *, rtol: float, col_sq: np.ndarray | None = None
) -> np.ndarray:
    try:
        res = _linalg.min_generalized_eig_data(X, S, col_sq=col_sq)
    except np.linalg.LinAlgError:
        raise ValueError(_dependent_message(S)) from None
    _check_unique(res.value, res.next_value, res.next_value, rtol, "generalized eigenvalues")
    return _theta_from_t(res.vector, "GTLS", last_ratio=res.last_scaled)


def _gtls_common(X: np.ndarray, S: np.ndarray, *, rtol: float) -> np.ndarray:
    """GTLS of the (weighted, rescaled) data ``X`` for one validated covariance ``S``.

    ``X`` may also be any square-root factor with the same ``X' X`` (e.g. the triangular
    factor a posterior keeps): the answer depends on ``X' X`` only.
    """
    raw_diag = np.diagonal(S).copy()
    S = np.ldexp(S, _linalg.pow2_exponent(raw_diag))
    col_sq = np.einsum("ij,ij->j", X, X)
    S = _drop_negligible_variances(S, col_sq, raw_diag)
    return _gtls_data(X, S, rtol=rtol, col_sq=col_sq)


def _gtls_eig(C: np.ndarray, S: np.ndarray, *, rtol: float) -> np.ndarray:
    """GTLS from the Gram matrix ``C`` (for callers that hold no data).

    ``S`` is first rescaled by a power of two (exact), as :func:`gtls` does: the
    equilibration of the pencil mixes noise variances with data norms, so its existence
    test must not depend on the overall scale of ``S``.
    """
    S = np.ldexp(S, _linalg.pow2_exponent(np.diagonal(S)))
    try:
        res = _linalg.min_generalized_eig(C, S)
    except np.linalg.LinAlgError:
        raise ValueError(_dependent_message(S)) from None
    _check_unique(res.value, res.next_value, res.next_value, rtol, "generalized eigenvalues")
    return _theta_from_t(res.vector, "GTLS", last_ratio=res.last_scaled)


def _gtls_rows(
    D: np.ndarray, S: np.ndarray, w: np.ndarray, X: np.ndarray, *, rtol: float
) -> np.ndarray:
    """Heteroscedastic GTLS: maximise ``-1/2 sum w_i (d_i't)^2 / t'S_i t`` by damped Newton.

    ``D``, ``S`` and ``w`` are already rescaled (powers of two); ``X = sqrt(w) D``.
    """
    S_bar = np.einsum("n,nij->ij", w, S) / float(w.sum())
    theta0 = _gtls_data(X, S_bar, rtol=rtol)

    def fun(th):
        return _linalg.rows_ratio_derivatives(th, D, S, w)

    res = _linalg.damped_newton(fun, theta0)
    # rows of very different noise (a near-exact row) defeat Newton's Hessian: polish as a
    # sum of squares (_linalg.rows_least_squares), then let Newton confirm the point
    x_ls, ls_ok = _linalg.rows_least_squares(res.x, D, S, w)
    polished = False
    if np.all(np.isfinite(x_ls)) and float(fun(x_ls)[0]) > res.value:
        again = _linalg.damped_newton(fun, x_ls)
        if again.value >= res.value:
            res = again
        if ls_ok and not res.converged:  # MINPACK's tolerances were met
            res = dataclasses.replace(res, converged=True)
        # there the Hessian's condition number is the ratio of the variances: its
        # rounded eigenvalues cannot tell flat from steep
        polished = ls_ok
    u = _linalg.rows_infinite_mode(res.x, res.value, D, S, w)
    if u is not None:
        raise NoSolutionError(
            "no GTLS solution: the heteroscedastic objective is as low as |theta| -> inf "
            f"along the direction {np.array2string(u, precision=3)} (the best-fitting "
            "hyperplane contains the output axis)"
        )
    if not res.converged or (not polished and np.linalg.eigvalsh(-res.hess)[0] <= 0):
        warnings.warn(
            "the heteroscedastic GTLS objective is flat or not concave at the solution "
            f"found (converged={res.converged}); the solution may not be unique",
            NonUniqueSolutionWarning,
            stacklevel=3,
        )
    return res.x


def corrected_data(D: ArrayLike, theta: ArrayLike, Sigma: ArrayLike | None = None) -> np.ndarray:
    r"""Corrected data :math:`\hat D`: the expected hidden variables given ``theta``.

    Parameters
    ----------
    D : array_like, shape (N, m + 1)
        Data, output last.
    theta : array_like, shape (m,)
        Parameters; :math:`t = [\theta; -1]`.
    Sigma : array_like, shape (m + 1, m + 1) or (N, m + 1, m + 1), optional
        Noise covariance (PSD) or one per row; default the identity (TLS, eq. 2.28).

    Returns
    -------
    numpy.ndarray, shape (N, m + 1)
        :math:`\hat d_i = d_i - \Sigma t\, (d_i^T t) / (t^T \Sigma t)`, which satisfies
        :math:`\hat d_i^T t = 0`.

    Raises
    ------
    ValueError
        For bad shapes, non-finite input, an indefinite ``Sigma`` or
        :math:`t^T \Sigma t = 0`.

    Notes
    -----
    This is :math:`E[\bar d_i \mid d_i, \theta]` under a flat prior on the hidden
    variables (Lemma 1), the Lagrange solution of eq. (4.7). Corrections to the
    printed thesis:

    - eq. (4.14) drops the vector :math:`t` (printed
      :math:`d - \Sigma\, d^T t / t^T\Sigma t`); the expectation is
      :math:`d - \Sigma t\, (d^T t) / (t^T \Sigma t)`, which equals eq. (4.5);
    - eq. (2.28) gives the *projection onto* :math:`t`,
      :math:`(d_i^T t / t^T t)\, t`, i.e. the correction :math:`d_i - \hat d_i`; the
      corrected data is :math:`d_i - t\,(d_i^T t)/(t^T t)`.

    For the TLS solution this equals Theorem 2's
    :math:`\hat D = D - \sigma_{m+1} u_{m+1} v_{m+1}^T`.

    Examples
    --------
    The corrected rows lie exactly on the fitted hyperplane:

    >>> import numpy as np
    >>> from bingham_bayes import corrected_data, tls
    >>> rng = np.random.default_rng(0)
    >>> x = rng.standard_normal(100)
    >>> D = np.column_stack([x, 2.0 * x]) + 0.1 * rng.standard_normal((100, 2))
    >>> theta = tls(D)
    >>> D_hat = corrected_data(D, theta)
    >>> bool(np.allclose(D_hat @ np.append(theta, -1.0), 0.0, atol=1e-12))
    True
    """
    D = _as_data(D, min_rows=0)
    N, n = D.shape
    theta = _validate.as_finite_array(theta, "theta", ndim=1)
    if theta.shape != (n - 1,):
        raise ValueError(f"`theta` must have shape ({n - 1},) to match `D`; got {theta.shape}")
    t = _linalg.extend(theta)
    r = D @ t
    if Sigma is None:
        St = np.broadcast_to(t, (N, n))
    else:
        S = _validate.as_finite_array(Sigma, "Sigma")
        if S.ndim == 3:
            S = as_row_sigmas(S, N, n)
            St = np.einsum("nij,j->ni", S, t)
        else:
            St = np.broadcast_to(_as_sigma(S, n) @ t, (N, n))
    s = St @ t
    if np.any(s <= 0):
        i = int(np.flatnonzero(s <= 0)[0])
        raise ValueError(f"t' Sigma t must be positive; it is {s[i]:.3g} (row {i}) at `theta`")
    return D - St * (r / s)[:, None]


_callable_module.make_callable(__name__, tls)
