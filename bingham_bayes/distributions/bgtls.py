r"""The Bayesian generalized total least squares (B-GTLS) posterior (thesis chapter 4).

Model (eq. 4.2): rows :math:`d_i = \bar d_i + \varepsilon_i` with
:math:`\bar d_i^T t = 0`, :math:`t = [\theta; -1]` and
:math:`\varepsilon_i \sim \mathcal N(0, \Sigma)` (or :math:`\Sigma_i` per row).
With the hidden variables replaced by their expectation (Lemma 1) the posterior is
(Corollary 1, eq. 4.31)

.. math::

    p(\theta \mid D) \propto \exp\Big(\frac{t^T \Omega t}{t^T \Sigma t}\Big)\, p_0(\theta),
    \qquad \Omega = -\tfrac12 D^T D + \Phi_p,

a density on :math:`\mathbb R^m` w.r.t. Lebesgue measure, with :math:`p_0 = 1` (flat or
conjugate prior :math:`\Phi_p`) or a :class:`~bingham_bayes.distributions.normal.Normal`
prior. Heteroscedastic rows give :math:`-\tfrac12\sum_i w_i (d_i^T t)^2 / t^T\Sigma_i t`
in the exponent.

**Space and measure.** Without a Normal prior the kernel does not decay as
:math:`|\theta| \to \infty` when :math:`\Sigma_{11} \ne 0` (the ratio tends to a bounded
Rayleigh quotient), so it is an *improper* density in :math:`\theta`: it is only used
for the MAP and the Laplace approximation, never normalised, sampled or compared in
:math:`\theta`. Its proper form is the direction (derivation in :attr:`direction`):
for :math:`\Sigma = E^{-T} E^{-1} \succ 0` the unit vector
:math:`w = E^{-1} t / |E^{-1} t| \in S^m` is ``Bingham(E' Omega E)`` w.r.t. the surface
measure, and maps back to a proper density of :math:`\theta` (:meth:`angular_logpdf`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import warnings

import numpy as np
from numpy.typing import ArrayLike
from scipy import linalg

from .. import _linalg, _validate
from ..simulate import simulate_eiv  # noqa: F401 (re-exported: bingham_bayes.simulate_eiv)

# names, not the module: `bingham_bayes.tls` may be re-exported as the function
from ..tls import (
    NonUniqueSolutionWarning,
    NoSolutionError,
    _as_data,
    _as_sigma,
    _as_weights,
    _gtls_common,
    _gtls_eig,
    _pow2_rescaled,
    as_row_sigmas,
)
from . import _bgtls_input, _dask, _eiv, _fit_check, _interface, _structural_interval
from ._bgtls_angular import AngularForm
from ._btls_common import log_z_importance
from ._exact import ExactQuadrature
from ._rows_kernel import rows_kernel
from .normal import Normal

__all__ = ["BGTLSPosterior", "conjugate_prior", "simulate_eiv"]

def conjugate_prior(samples: ArrayLike, *, weights: ArrayLike | None = None) -> np.ndarray:
    r"""Conjugate prior matrix :math:`\Phi_p` from simulated or past samples (eq. 4.29).

    Parameters
    ----------
    samples : array_like, shape (N_p, m + 1)
        Rows :math:`\phi_k = [x_k; y_k]` laid out like the data: from past experiments
        or simulated from the believed process (:func:`simulate_eiv`). More rows give a
        more informative prior.
    weights : array_like, shape (N_p,), optional
        Non-negative row weights (default 1).

    Returns
    -------
    numpy.ndarray, shape (m + 1, m + 1)
        :math:`\Phi_p = -\tfrac12 \sum_k w_k \phi_k \phi_k^T`, negative semi-definite.
        The prior :math:`\exp(t^T\Phi_p t / t^T\Sigma t)` (eq. 4.27) is the likelihood
        of these rows, so it carries the same improperness as the posterior.

    Raises
    ------
    ValueError
        For non-finite samples, a bad shape or negative weights.

    Examples
    --------
    A conjugate prior from 20 past rows is the same as prepending them to the data:

    >>> import numpy as np
    >>> from bingham_bayes import BGTLSPosterior, conjugate_prior, simulate_eiv
    >>> Sigma = np.array([[0.2, 0.05], [0.05, 0.1]])
    >>> past = simulate_eiv([1.5], 20, Sigma=Sigma, rng=1)
    >>> D = simulate_eiv([1.5], 300, Sigma=Sigma, rng=0)
    >>> with_prior = BGTLSPosterior.from_data(D, Sigma, prior=conjugate_prior(past))
    >>> stacked = BGTLSPosterior.from_data(np.vstack([past, D]), Sigma)
    >>> bool(np.allclose(with_prior.map(), stacked.map(), rtol=1e-12))
    True
    """
    P = _validate.as_finite_array(samples, "samples", ndim=2)
    if P.shape[1] < 2:
        raise ValueError(f"`samples` must have at least 2 columns; got shape {P.shape}")
    w = _as_weights(weights, P.shape[0])
    return -0.5 * (P * w[:, None]).T @ P


def _psd_sqrt(S: np.ndarray) -> np.ndarray:
    w, U = np.linalg.eigh(S)
    return U * np.sqrt(np.maximum(w, 0.0))


def _triangular_factor(X: np.ndarray) -> np.ndarray:
    """Upper-triangular ``R`` (n, n) with ``R' R = X' X``, by Householder QR of ``X``.

    The posterior keeps it beside ``Omega`` so that its MAP is computed from the data, as
    :func:`~bingham_bayes.tls.gtls` does, and never from the Gram matrix (whose rounding
    squares the condition number of offset or badly scaled error-free columns).
    """
    n = X.shape[1]
    if X.shape[0] == 0:
        return np.zeros((n, n))
    R = linalg.qr(X, mode="r", check_finite=False)[0][:n]
    if R.shape[0] < n:
        R = np.vstack([R, np.zeros((n - R.shape[0], n))])
    return np.triu(R)


def _infinite_mode_message(u: np.ndarray) -> str:
    return (
        "the flat-prior posterior has no finite mode: the kernel is as high as |theta| -> inf "
        f"along the direction {np.array2string(u, precision=3)} (the best-fitting "
        "hyperplane contains the output axis), so the MAP runs off to infinity and no "
        "interval exists; give it a proper `prior` (a Normal), or more informative data "
        "or noise variances"
    )


_check_t_sigma = _validate.check_t_sigma  # shared with the recursive estimators


class BGTLSPosterior(AngularForm, ExactQuadrature):
    r"""B-GTLS posterior :math:`\exp(t^T\Omega t / t^T\Sigma t)\,p_0(\theta)` in :math:`\theta`.

    Build it with :meth:`from_data`; this constructor takes a homoscedastic state.

    Parameters
    ----------
    Omega : array_like, shape (m + 1, m + 1)
        Symmetric negative semi-definite data matrix
        :math:`\Omega = -\tfrac12 D^T D + \Phi_p` (eq. 4.31b).
    Sigma : array_like, shape (m + 1, m + 1)
        Noise covariance of a row, positive semi-definite, with
        :math:`t^T\Sigma t > 0` for every :math:`t = [\theta; -1]`.
    prior : Normal, optional
        A normal prior on :math:`\theta` (not forgotten by :meth:`update`).
    n_samples : int, optional
        Number of data rows summarised by ``Omega``.
    effective_samples : float, optional
        Sum of the rows' forgetting weights; default ``n_samples``.
    forgetting : float, optional
        Default forgetting factor of :meth:`update`, in (0, 1].

    Attributes
    ----------
    space : str
        Where :meth:`log_kernel` lives.

    Raises
    ------
    ValueError
        For bad shapes, a non-NSD ``Omega``, an indefinite ``Sigma`` or one with
        :math:`t^T \Sigma t = 0` for some :math:`\theta`.

    Notes
    -----
    :meth:`log_kernel` is an unnormalised log density w.r.t. Lebesgue measure on
    :math:`\mathbb R^m`; without a Normal prior it is improper whenever
    :math:`\Sigma_{11} \ne 0` (see the module notes and :attr:`is_proper`).

    Examples
    --------
    Correlated noise on x and y, flat prior: the MAP is the GTLS estimate. The posterior is
    improper in :math:`\theta` (noisy regressor); its proper form is the direction, a
    Bingham distribution on the circle.

    >>> import numpy as np
    >>> from bingham_bayes import BGTLSPosterior, Normal, gtls, simulate_eiv
    >>> Sigma = np.array([[0.2, 0.05], [0.05, 0.1]])
    >>> D = simulate_eiv([1.5], 300, Sigma=Sigma, rng=0)
    >>> post = BGTLSPosterior.from_data(D, Sigma)
    >>> np.round(post.map(), 4), np.round(gtls(D, Sigma), 4)
    (array([1.4871]), array([1.4871]))
    >>> post.is_proper, post.direction.dim
    (False, 2)
    >>> lo, hi = post.interval(0.95)
    >>> bool(lo[0] < post.map()[0] < hi[0])
    True

    A Normal prior makes it a proper density on :math:`\mathbb R^m` (Lebesgue), with a
    normalised ``logpdf`` and exact samples for m = 1:

    >>> proper = BGTLSPosterior.from_data(D, Sigma, prior=Normal([1.0], [[10.0]]))
    >>> proper.is_proper, proper.sample((1000,), rng=0).shape
    (True, (1000, 1))
    """

    space = "R^m (theta), Lebesgue measure; unnormalised, improper unless `is_proper`"

    def __init__(
        self,
        Omega: ArrayLike,
        Sigma: ArrayLike,
        *,
        prior: Normal | None = None,
        n_samples: int = 0,
        effective_samples: float | None = None,
        forgetting: float = 1.0,
    ):
        S = _validate.as_finite_array(Sigma, "Sigma", ndim=2)
        n = S.shape[0]
        if n < 2:
            raise ValueError(f"`Sigma` must be at least 2 x 2 (m >= 1); got shape {S.shape}")
        S = _as_sigma(S, n)
        _check_t_sigma(S)
        Om = _validate.as_finite_array(Omega, "Omega")
        if Om.shape != (n, n):
            raise ValueError(f"`Omega` must have shape ({n}, {n}) to match `Sigma`; got {Om.shape}")
        Om = -_validate.as_psd_matrix(-Om, "-Omega")
        self._init(
            prior=prior,
            n=n_samples,
            neff=effective_samples,
            forgetting=forgetting,
            m=n - 1,
        )
        self._Omega = Om
        self._Sigma = S
        self._rows = None
        self._R = None  # square-root factor of the data part (from_data / update)

    def _init(self, *, prior, n, neff, forgetting, m):
        if prior is not None:
            if not isinstance(prior, Normal):
                raise TypeError(f"`prior` must be a Normal here; got {type(prior).__name__}")
            if prior.dim != m:
                raise ValueError(
                    f"`prior` must have dim {m} (the parameters, the intercept last if "
                    f"fitted); got {prior.dim}"
                )
        self._prior = prior
        n = int(n)
        if n < 0:
            raise ValueError(f"`n_samples` must be non-negative; got {n}")
        self._n = n
        self._neff = float(n if neff is None else neff)
        self._forgetting = _validate.as_forgetting(forgetting)
        self._m = m
        self._intercept = False

    @classmethod
    def _from_rows(cls, D, S, w, *, prior, n, neff, forgetting) -> BGTLSPosterior:
        self = cls.__new__(cls)
        self._init(prior=prior, n=n, neff=neff, forgetting=forgetting, m=D.shape[1] - 1)
        self._Omega = None
        self._Sigma = None
        self._rows = (D, S, w)
        self._R = None
        return self

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_data(
        cls,
        D: ArrayLike,
        Sigma: ArrayLike | None = None,
        *,
        row_var: ArrayLike | None = None,
        prior: Normal | ArrayLike | None = None,
        forgetting: float = 1.0,
        intercept: bool = False,
        scatter: bool = False,
        scatter_prior: str | tuple = "flat",
        noise_scale: str = "known",
        scale_prior: object = "jeffreys",
    ) -> BGTLSPosterior:
        r"""Posterior from a batch of data.

        Parameters
        ----------
        D : array_like, shape (N, m + 1)
            Data, one row :math:`[x_i; y_i]` per sample, output last. Without a prior
            ``N >= m`` (``m + 1`` with ``intercept``) is required.
        Sigma : float or array_like, optional
            Noise of the rows of ``D``: a scalar :math:`s^2` (:math:`s^2 I`), shape
            (m + 1,) variances or (m + 1, m + 1) a covariance common to every row (PSD,
            may be singular: a zero variance is an exact column), (N, m + 1) per-row
            variances (only where unambiguous, N != m + 1; otherwise use ``row_var``),
            or (N, m + 1, m + 1) per-row covariances (heteroscedastic).
        row_var : array_like, shape (N, m + 1), optional
            Per-row variances of the entries of ``D`` (independent errors), instead of
            ``Sigma``: the York-type weighted fit, ``row_var = 1 / weights``.
        prior : None, array_like of shape (m + 1, m + 1), or Normal, optional
            ``None``: flat prior :math:`p(\theta) \propto 1` (eq. 4.30). A matrix: the
            conjugate prior :math:`\Phi_p \preceq 0` of eq. (4.27)
            (:func:`conjugate_prior`; homoscedastic only; with ``intercept`` in the
            layout ``[x, 1, y]``). A ``Normal``: a normal prior on :math:`\theta`
            (makes the posterior proper; with ``intercept`` of dimension m + 1).
        forgetting : float, optional
            Forgetting factor :math:`\lambda \in (0, 1]`: row i of N gets weight
            :math:`\lambda^{N-1-i}` and :math:`\Phi_p` weight :math:`\lambda^N`, as if the
            rows were added one at a time by :meth:`update`. Also the default of
            :meth:`update`.
        intercept : bool, optional
            Fit :math:`y = x^T\theta_{1:m} + \theta_{m+1}`: an exact (noise-free)
            column of ones is inserted before the output, ``[x, 1, y]``, with zero
            variance in every covariance. The intercept is the last parameter and
            :meth:`update` inserts the ones itself.
        scatter : bool, optional
            Also estimate an intrinsic scatter (an unknown extra variance ``sigsqr`` on
            the output, beside the known measurement errors): returns a
            :class:`~bingham_bayes.distributions.scatter.ScatterPosterior` (flat
            ``prior`` and no forgetting only), whose ``scatter()`` is the posterior of
            ``sigsqr`` with ``interval`` and ``upper_bound``.
        scatter_prior : str or tuple, optional
            Prior of ``sigsqr`` with ``scatter=True``: ``"flat"`` (default),
            ``"flat-sd"``, ``("inverse-gamma", a, b)`` or ``("half-normal", scale)``
            (:func:`~bingham_bayes.distributions.scatter.as_scatter_prior`).
        noise_scale : {"known", "unknown"}, optional
            ``"unknown"``: the noise is ``c`` times the one given, ``c`` unknown and
            integrated out (the classical errors-in-variables assumption); returns an
            :class:`~bingham_bayes.distributions.noise_scale.UnknownScalePosterior`
            (``scale_posterior()`` is the posterior of ``c``). Needs ``forgetting=1``.
        scale_prior : "jeffreys" or InverseGamma, optional
            Prior of ``c`` with ``noise_scale="unknown"``: Jeffreys' ``1/c`` (improper;
            needs more rows than parameters) or a proper
            :class:`~bingham_bayes.distributions.inverse_gamma.InverseGamma`.

        Returns
        -------
        BGTLSPosterior
            :math:`\Omega = \lambda^N\Phi_p - \tfrac12\sum_i \lambda^{N-1-i} d_i d_i^T`
            (per-row covariances: the rows themselves, see ``_rows``); an
            ``UnknownScalePosterior`` with ``noise_scale="unknown"``.

        Raises
        ------
        TypeError
            If neither or both of ``Sigma`` and ``row_var`` are given.
        ValueError
            For non-finite data, a noise of a shape that fits none of the forms (the
            message lists the valid shapes for this ``D``), negative variances, an
            indefinite or non-symmetric covariance (e.g. the thesis's eq. 7.27),
            :math:`t^T\Sigma t = 0` for some :math:`\theta` (a zero output variance
            said as such), fewer rows than parameters without a prior, a ``D`` that
            looks transposed (few rows, many columns), a constant column of ``D``
            (e.g. a column of ones) together with ``intercept=True``, a non-NSD
            :math:`\Phi_p`, :math:`\Phi_p` with per-row noise, or ``forgetting``
            outside (0, 1].
        TypeError
            If ``intercept`` is not a bool (``numpy.bool_`` accepted).

        Examples
        --------
        A straight line with error bars on x and y (York-type weighted fit):

        >>> import numpy as np
        >>> from bingham_bayes import BGTLSPosterior
        >>> rng = np.random.default_rng(0)
        >>> xt = np.linspace(0.0, 10.0, 40)
        >>> sx, sy = 0.2 + 0.02 * xt, 0.3 + 0.0 * xt
        >>> D = np.column_stack([xt + sx * rng.standard_normal(40),
        ...                      1.5 + 0.8 * xt + sy * rng.standard_normal(40)])
        >>> post = BGTLSPosterior.from_data(D, row_var=np.column_stack([sx, sy]) ** 2,
        ...                                 intercept=True)
        >>> slope, icept = post.map()
        >>> lo, hi = post.interval(0.95, method="laplace")
        >>> bool(lo[0] < 0.8 < hi[0])
        True
        """
        # argument checks, in order: the flags, the layout of D, the noise, the columns
        intercept = _validate.as_bool(intercept, "intercept")

        from . import noise_scale as _ns

        _ns.check_option(noise_scale, scale_prior)

        if _dask.is_dask_array(D):  # [dask] rows in chunks, never materialised (_dask.py)
            if scatter or noise_scale != "known":
                raise ValueError(
                    "`scatter=True` and `noise_scale='unknown'` take a numpy array `D`; a Dask "
                    "array's rows are never gathered (compute it, or fit with the known noise)"
                )
            return _dask.bgtls_from_data(
                cls, D, Sigma, row_var=row_var, prior=prior, forgetting=forgetting,
                intercept=intercept, check_t_sigma=_check_t_sigma,
            )
        if scatter:  # intrinsic scatter: its own posterior class
            if noise_scale != "known":
                raise ValueError(
                    "`noise_scale` must be 'known' with `scatter=True` (the scatter model "
                    "takes the measurement errors as given)"
                )
            from .scatter import ScatterPosterior

            if prior is not None:
                raise ValueError("`prior` must be None with `scatter=True` (flat prior on theta)")
            if forgetting != 1.0:
                raise ValueError("`forgetting` must be 1 with `scatter=True`")
            return ScatterPosterior.from_data(
                D, Sigma, point_family=cls, row_var=row_var, intercept=intercept,
                scatter_prior=scatter_prior,
            )
        D = _as_data(D, min_rows=0)
        N, n = D.shape
        _bgtls_input.check_transposed(D, Sigma, row_var, has_prior=prior is not None)
        kind, S = _bgtls_input.parse_noise(Sigma, row_var, N, n)
        if kind == "common":
            _check_t_sigma(S, "row_var" if row_var is not None else "Sigma")
        _bgtls_input.check_layout(D, kind, S, intercept)
        if intercept:
            D = _bgtls_input.with_intercept_rows(D)
            S = _bgtls_input.with_intercept_sigma(S)
            n += 1
        m = n - 1
        lam = _validate.as_forgetting(forgetting)
        if prior is None and N < m:
            what = f"{m} parameter(s)" + (" (the intercept included)" if intercept else "")
            raise ValueError(
                f"`D` has {N} row(s), fewer than the {what}; pass a prior or more data"
            )
        normal = prior if isinstance(prior, Normal) else None
        if normal is not None or prior is None:
            Phi = np.zeros((n, n))
        else:
            if kind == "rows":
                raise ValueError(
                    "a conjugate `prior` (Phi_p) needs a common Sigma; with per-row noise "
                    "pass a Normal prior or prepend the prior samples as rows"
                )
            Phi = _validate.as_finite_array(prior, "prior")
            if Phi.shape != (n, n):
                layout = " in the layout [x, 1, y]" if intercept else ""
                raise ValueError(
                    f"`prior` (Phi_p) must have shape ({n}, {n}) to match `D`{layout}; "
                    f"got {Phi.shape}"
                )
            try:
                Phi = -_validate.as_psd_matrix(-Phi, "prior")
            except ValueError:
                top = float(np.linalg.eigvalsh(0.5 * (Phi + Phi.T))[-1])
                raise ValueError(
                    "`prior` (Phi_p) must be symmetric negative semi-definite; "
                    + (f"its largest eigenvalue is {top:.3g}" if top > 0 else "it is not symmetric")
                ) from None
        if lam == 1.0:
            w, neff = None, float(N)
        else:
            w = lam ** np.arange(N - 1, -1, -1, dtype=np.float64)
            neff = float(w.sum())
        if kind == "rows":
            w = np.ones(N) if w is None else w
            out = cls._from_rows(D, S, w, prior=normal, n=N, neff=neff, forgetting=lam)
        else:
            Omega = lam**N * Phi - 0.5 * _linalg.weighted_gram(D, w)
            out = cls(Omega, S, prior=normal, n_samples=N, effective_samples=neff, forgetting=lam)
            out._phi = lam**N * Phi if np.any(Phi) else None
            # -Omega = R'R / 2: the prior's rows (a square root of -2 Phi) and the data's
            rows = D if w is None else D * np.sqrt(w)[:, None]
            if np.any(Phi):
                rows = np.vstack([math.sqrt(lam**N) * _psd_sqrt(-2.0 * Phi).T, rows])
            out._R = _triangular_factor(rows)
        out._intercept = bool(intercept)
        if noise_scale == "unknown":
            return _ns.UnknownScalePosterior(out, scale_prior=scale_prior)
        return out

    def update(
        self,
        D_new: ArrayLike,
        *,
        forgetting: float | None = None,
        Sigma_new: ArrayLike | None = None,
    ) -> BGTLSPosterior:
        r"""Posterior after ``M`` more rows (Theorem 5, with forgetting); a new object.

        Parameters
        ----------
        D_new : array_like, shape (M, m + 1) or (m + 1,)
            New rows (a single row may be 1-D), in the layout given to
            :meth:`from_data` (without the column of ones of an intercept fit).
        forgetting : float, optional
            :math:`\lambda \in (0, 1]`, applied once per row:
            :math:`\Omega \leftarrow \lambda\Omega - \tfrac12 d d^T` for each new row
            in order, i.e.
            :math:`\Omega \leftarrow \lambda^M\Omega - \tfrac12\sum_j \lambda^{M-1-j}
            d_j d_j^T`. Default: the posterior's :attr:`forgetting`.
        Sigma_new : array_like, shape (M, m + 1, m + 1) or (m + 1, m + 1), optional
            Covariances of the new rows; required for a heteroscedastic posterior
            (a single matrix is used for every new row), and for a homoscedastic one
            it must be omitted or equal to :attr:`Sigma` (time-invariant).

        Returns
        -------
        BGTLSPosterior
            The updated posterior (``self`` is unchanged). Batch and recursive
            construction agree to round-off.

        Raises
        ------
        ValueError
            For non-finite rows, a wrong number of columns, ``forgetting`` outside
            (0, 1], or a missing / mismatching ``Sigma_new``.
        """
        D = _validate.as_finite_array(D_new, "D_new")
        n = self._m + 1
        n_user = n - 1 if self._intercept else n
        if D.ndim == 1:
            D = D[None, :]
        if D.ndim != 2 or D.shape[1] != n_user:
            raise ValueError(f"`D_new` must have shape (M, {n_user}); got {np.shape(D_new)}")
        if self._intercept:
            D = _bgtls_input.with_intercept_rows(D)
        lam = self._forgetting if forgetting is None else _validate.as_forgetting(forgetting)
        M = D.shape[0]
        w_new = lam ** np.arange(M - 1, -1, -1, dtype=np.float64) if lam < 1.0 else np.ones(M)
        decay = lam**M
        neff = decay * self._neff + float(w_new.sum())
        if self._rows is None:
            if Sigma_new is not None:
                Sn = _validate.as_finite_array(Sigma_new, "Sigma_new")
                if self._intercept and Sn.ndim >= 2:
                    Sn = _bgtls_input.with_intercept_sigma(Sn)
                if Sn.shape != self._Sigma.shape or not np.allclose(
                    Sn, self._Sigma, rtol=1e-12, atol=0.0
                ):
                    raise ValueError(
                        "`Sigma_new` must equal `Sigma` for a homoscedastic posterior "
                        "(Theorem 5: time-invariant Sigma); build a per-row posterior instead"
                    )
            Omega = decay * self._Omega - 0.5 * _linalg.weighted_gram(D, w_new)
            out = type(self).__new__(type(self))
            out._init(
                prior=self._prior, n=self._n + M, neff=neff, forgetting=self._forgetting, m=self._m
            )
            out._Omega = 0.5 * (Omega + Omega.T)
            out._Sigma = self._Sigma
            out._rows = None
            out._R = None
            if self._R is not None:
                out._R = _triangular_factor(
                    np.vstack([math.sqrt(decay) * self._R, D * np.sqrt(w_new)[:, None]])
                )
            out._intercept = self._intercept
            phi = getattr(self, "_phi", None)
            out._phi = None if phi is None else decay * phi
            return out
        if Sigma_new is None:
            raise ValueError(
                "`Sigma_new` (the new rows' covariances) is required for a "
                "heteroscedastic posterior"
            )
        Sn = _validate.as_finite_array(Sigma_new, "Sigma_new")
        if Sn.ndim == 2:
            Sn = np.broadcast_to(Sn, (M,) + Sn.shape)
        if self._intercept and Sn.ndim == 3:
            Sn = _bgtls_input.with_intercept_sigma(Sn)
        Sn = as_row_sigmas(Sn, M, n, name="Sigma_new")
        if _dask.is_dask_rows(self._rows):  # [dask] (_dask.py)
            raise TypeError(_dask.NO_UPDATE)
        D0, S0, w0 = self._rows
        out = self._from_rows(
            np.concatenate([D0, D]),
            np.concatenate([S0, Sn]),
            np.concatenate([decay * w0, w_new]),
            prior=self._prior,
            n=self._n + M,
            neff=neff,
            forgetting=self._forgetting,
        )
        out._intercept = self._intercept
        return out

    # ------------------------------------------------------------------ state
    @property
    def dim(self) -> int:
        """Number of parameters ``m``."""
        return self._m

    @property
    def heteroscedastic(self) -> bool:
        """Whether every row has its own covariance."""
        return self._rows is not None

    @property
    def Omega(self) -> np.ndarray:  # noqa: N802 (the thesis's name)
        r"""Data matrix :math:`\Omega`, shape ``(m + 1, m + 1)`` (homoscedastic only).

        Raises
        ------
        ValueError
            For a heteroscedastic posterior (no sufficient matrix exists).
        """
        if self._rows is not None:
            raise ValueError("a heteroscedastic posterior has no single `Omega`")
        return self._Omega.copy()

    @property
    def Sigma(self) -> np.ndarray:  # noqa: N802
        """Noise covariance, ``(m + 1, m + 1)``, or ``(N, m + 1, m + 1)`` per row."""
        if _dask.is_dask_rows(self._rows):  # [dask] a lazy (N, n, n) array (_dask.py)
            return self._rows.sigma()
        return (self._Sigma if self._rows is None else self._rows[1]).copy()

    @property
    def prior(self) -> Normal | None:
        """The Normal prior on theta, if any (a conjugate prior lives in ``Omega``)."""
        return self._prior

    @property
    def n_samples(self) -> int:
        """Number of data rows incorporated."""
        return self._n

    @property
    def effective_samples(self) -> float:
        """Sum of the rows' forgetting weights (``n_samples`` without forgetting)."""
        return self._neff

    @property
    def forgetting(self) -> float:
        """Default forgetting factor of :meth:`update`."""
        return self._forgetting

    @property
    def is_proper(self) -> bool:
        r"""Whether :meth:`log_kernel` is integrable over :math:`\mathbb R^m`.

        True with a Normal prior, or when every noise covariance has
        :math:`\Sigma_{11} = 0` (least squares: the kernel is Gaussian) and the data
        determine :math:`\theta`. Otherwise the flat / conjugate posterior is improper.
        """
        if self._prior is not None:
            return True
        if self._rows is None:
            if np.any(self._Sigma[:-1, :-1]):
                return False
            return bool(np.linalg.eigvalsh(-self._Omega[:-1, :-1])[0] > 0)
        if _dask.is_dask_rows(self._rows):  # [dask] from the first pass (_dask.py)
            return self._rows.is_proper()
        D, S, w = self._rows
        if np.any(S[:, :-1, :-1]):
            return False
        X = D[:, :-1]
        return bool(np.linalg.eigvalsh((X * w[:, None]).T @ X)[0] > 0)

    @property
    def has_intercept(self) -> bool:
        """Whether :meth:`from_data` added an exact column of ones (the last parameter)."""
        return self._intercept

    @property
    def _gaussian(self) -> bool:
        """Noise-free regressors: the kernel is exactly quadratic in theta."""
        if _dask.is_dask_rows(self._rows):  # [dask] from the first pass (_dask.py)
            return not self._rows.noisy
        S = self._Sigma if self._rows is None else self._rows[1]
        return not np.any(S[..., :-1, :-1])

    @property
    def interval_methods(self) -> tuple[str, ...]:
        """Names accepted by :meth:`interval`'s ``method`` for this posterior."""
        return _interface.available_interval_methods(self)

    def __repr__(self) -> str:
        kind = "heteroscedastic" if self.heteroscedastic else "homoscedastic"
        pri = "Normal" if self._prior is not None else "flat/conjugate"
        return f"BGTLSPosterior(m={self._m}, n_samples={self._n}, {kind}, prior={pri})"

    # ------------------------------------------------------------------ kernel
    def _as_theta(self, theta: ArrayLike) -> np.ndarray:
        th = _validate.as_finite_array(theta, "theta")
        if self._m == 1 and (th.ndim == 0 or th.shape[-1] != 1):
            th = th[..., None]  # scalars / (n,) arrays of a one-parameter model
        if th.ndim == 0 or th.shape[-1] != self._m:
            raise ValueError(f"`theta` must have shape (..., {self._m}); got {th.shape}")
        return th

    def _derivs(self, theta: np.ndarray, order: int):
        """Value (and derivatives) of the log kernel at one or many theta."""
        if self._rows is None:
            out = _linalg.ratio_derivatives(theta, self._Omega, self._Sigma, order=order)
        elif _dask.is_dask_rows(self._rows):  # [dask] one pass over the chunks (_dask.py)
            out = self._rows.kernel(theta, order)
        else:
            D, S, w = self._rows
            out = rows_kernel(theta, D, S, w, order)
        if self._prior is not None:
            q = self._prior
            extra = [q.logpdf(theta)]
            if order >= 1:
                extra.append(q.grad_logpdf(theta))
            if order >= 2:
                extra.append(np.broadcast_to(-q.precision, theta.shape + (self._m,)))
            out = tuple(a + b for a, b in zip(out, extra, strict=True))
        return out

    def log_kernel(self, theta: ArrayLike) -> np.ndarray | float:
        r"""Unnormalised log posterior density in :math:`\theta`.

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors (vectorised over the leading axes).

        Returns
        -------
        float or numpy.ndarray, shape (...)
            :math:`t^T\Omega t / t^T\Sigma t` (eq. 4.31a), or
            :math:`-\tfrac12\sum_i w_i (d_i^T t)^2 / t^T\Sigma_i t` per row, plus
            ``prior.logpdf(theta)`` for a Normal prior; :math:`t = [\theta; -1]`.

        Raises
        ------
        ValueError
            If ``theta`` is non-finite or of the wrong last dimension.

        Notes
        -----
        Lebesgue measure on :math:`\mathbb R^m`, unnormalised; improper (not
        integrable) unless :attr:`is_proper`; :meth:`logpdf` is the normalised density
        where it is proper. Use :attr:`direction` or :meth:`angular_logpdf` for a proper
        density of the flat / conjugate posterior.

        Cost: homoscedastic, :math:`O((m+1)^2)` per point from the sufficient matrix
        :math:`\Omega`, whatever N. Per-row covariances have no sufficient statistic:
        :math:`O(N (m+1)^2)` per point, vectorised over the points in blocks (no Python
        loop over points or rows).
        """
        (f,) = self._derivs(self._as_theta(theta), 0)
        return f[()] if np.ndim(f) == 0 else f

    def grad_log_kernel(self, theta: ArrayLike) -> np.ndarray:
        """Gradient of :meth:`log_kernel`, shape ``(..., m)``.

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors.

        Returns
        -------
        numpy.ndarray, shape (..., m)
            The gradient (formula in :func:`bingham_bayes._linalg.ratio_derivatives`).
        """
        return self._derivs(self._as_theta(theta), 1)[1]

    def hess_log_kernel(self, theta: ArrayLike) -> np.ndarray:
        r"""Hessian of :meth:`log_kernel` (minus the Laplace precision there).

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Where to evaluate (vectorised).

        Returns
        -------
        numpy.ndarray, shape (..., m, m)
            :math:`\nabla^2 f` with (corrected eq. 4.40c)

            .. math::

                \nabla^2 f = \frac{2\Omega_{11}}{b}
                - \frac{4(g_\Omega g_\Sigma^T + g_\Sigma g_\Omega^T)}{b^2}
                + \frac{8 a\, g_\Sigma g_\Sigma^T}{b^3} - \frac{2 a\Sigma_{11}}{b^2},

            :math:`a = t^T\Omega t`, :math:`b = t^T\Sigma t`,
            :math:`g_M = M_{11}\theta - m_{12}`, minus the prior precision for a Normal
            prior. At the flat-prior MAP, where :math:`g_\Omega = f g_\Sigma`, it
            reduces to :math:`-2(\hat f\,\Sigma_{11} - \Omega_{11}) / \hat b`.
        """
        return self._derivs(self._as_theta(theta), 2)[2]

    def precision(self, theta: ArrayLike | None = None) -> np.ndarray:
        """Return ``-hess_log_kernel(theta)`` (default at the MAP); deprecated.

        Parameters
        ----------
        theta : array_like, shape (..., m), optional
            Where to evaluate; default the MAP.

        Returns
        -------
        numpy.ndarray, shape (..., m, m)
            The negative Hessian of :meth:`log_kernel`.
        """
        _interface.deprecated(
            "BGTLSPosterior.precision(theta) is deprecated and will be removed in the next "
            "release; use -hess_log_kernel(theta), or laplace().precision at the MAP "
            "(`precision` is a property of Normal)"
        )
        th = self.map() if theta is None else theta
        return -self.hess_log_kernel(th)

    def _curvature_inverse(self, theta: np.ndarray) -> tuple[np.ndarray, float] | None:
        r"""Inverse of the likelihood curvature :math:`H = -\nabla^2 f` at ``theta``.

        From the triangular factor of the data (homoscedastic, built by :meth:`from_data`).
        With :math:`-2\Omega = R^T R` and :math:`R_{11}` its leading m x m block,
        :math:`H = R_{11}^T M R_{11}` where ``M`` is :math:`H` with the data's own
        conditioning taken out (``M = I / b`` plus terms of rank <= 2 and the noise block);
        so :math:`H^{-1} = R_{11}^{-1} M^{-1} R_{11}^{-T}` by triangular solves, never from
        :math:`H` itself, whose rounding squares the condition number of offset or badly
        scaled error-free columns. Returns ``(H^-1, min eig of M scaled to a unit
        diagonal)``, or ``None`` where there is no factor or :math:`R_{11}` is singular.
        """
        if self._R is None:
            return None
        m = self._m
        R = _pow2_rescaled(self._R)
        kr = _linalg.pow2_exponent(self._R) - _linalg.pow2_exponent(R)  # R = 2^-kr R_user
        R11 = R[:m, :m]
        dg = np.abs(np.diagonal(R11))
        if not np.all(dg > np.finfo(float).eps * max(float(np.max(np.abs(R))), 1e-300)):
            return None
        ks = _linalg.pow2_exponent(np.diagonal(self._Sigma))
        S = np.ldexp(self._Sigma, ks)  # f is homogeneous of degree -1 in Sigma
        t = _linalg.extend(theta)
        u = R @ t
        a = -0.5 * float(u @ u)
        St = S @ t
        b = float(t @ St)
        p = -0.5 * u[:m]  # R11^-T g_Omega, g_Omega = (Omega t)_{1:m} = -R11' u_{1:m} / 2
        q = linalg.solve_triangular(R11, St[:m], trans="T")
        G = linalg.solve_triangular(R11, _psd_sqrt(S[:m, :m]), trans="T")
        M = (
            np.eye(m) / b
            + 4.0 * (np.outer(p, q) + np.outer(q, p)) / b**2
            - 8.0 * a * np.outer(q, q) / b**3
            + 2.0 * a * (G @ G.T) / b**2
        )
        M = 0.5 * (M + M.T)
        rel = _linalg.relative_min_eig(M)
        if not rel > 0:
            return None, rel
        X = linalg.solve_triangular(R11, _linalg.cholesky_inverse(M))
        Hi = linalg.solve_triangular(R11, X.T)
        # undo the exact rescalings: H was computed for 2^kr R and 2^ks Sigma
        Hi = np.ldexp(0.5 * (Hi + Hi.T), 2 * kr - ks)
        return Hi, rel

    # ------------------------------------------------------------------ point estimate
    @functools.cached_property
    def _map(self) -> np.ndarray:
        m = self._m
        if self._rows is None:
            if self._prior is None:
                if self._R is not None:  # from the data, as gtls: no Gram matrix
                    return _gtls_common(_pow2_rescaled(self._R), self._Sigma, rtol=1e-10)
                return _gtls_eig(-self._Omega, self._Sigma, rtol=1e-10)
            theta0 = None
            if np.any(self._Omega):
                # only a starting point: its non-uniqueness is the prior's to resolve
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", NonUniqueSolutionWarning)
                    try:
                        theta0 = _gtls_eig(-self._Omega, self._Sigma, rtol=1e-10)
                    except ValueError:
                        theta0 = None
        elif _dask.is_dask_rows(self._rows):  # [dask] from the first pass (_dask.py)
            theta0 = self._rows.newton_start(self._prior is not None)
        else:
            D, S, w = self._rows
            theta0 = None
            if D.shape[0] >= m and float(w.sum()) > 0:
                S_bar = np.einsum("n,nij->ij", w, S) / float(w.sum())
                with warnings.catch_warnings():
                    if self._prior is not None:
                        warnings.simplefilter("ignore", NonUniqueSolutionWarning)
                    try:
                        theta0 = _gtls_eig(_linalg.weighted_gram(D, w), S_bar, rtol=1e-10)
                    except ValueError:
                        if self._prior is None:
                            raise
        starts = [
            s for s in (theta0, None if self._prior is None else self._prior.mean) if s is not None
        ]
        if not starts:
            raise ValueError("no data and no prior: the MAP is undefined")

        def fun(th):
            return tuple(np.asarray(v) for v in self._derivs(th, 2))

        best = None
        for x0 in starts:
            res = _linalg.damped_newton(fun, np.asarray(x0, dtype=np.float64))
            if best is None or res.value > best.value:
                best = res
        if self._rows is not None and not _dask.is_dask_rows(self._rows):
            # (Dask rows: the damped Newton alone, each step one pass over the chunks)
            # rows of very different noise (a near-exact row) make the Hessian too
            # ill-conditioned for Newton: polish as a sum of squares (see
            # _linalg.rows_least_squares), then let Newton confirm the point
            D, S, w = self._rows
            q = self._prior
            root = None if q is None else np.linalg.cholesky(q.precision).T
            x_ls, ls_ok = _linalg.rows_least_squares(
                best.x, D, S, w, prior_root=root, prior_mean=None if q is None else q.mean
            )
            if np.all(np.isfinite(x_ls)) and float(self._derivs(x_ls, 0)[0]) > best.value:
                polished = _linalg.damped_newton(fun, x_ls)
                if polished.value >= best.value:
                    best = polished
                if ls_ok and not best.converged:  # MINPACK's tolerances were met
                    best = dataclasses.replace(best, converged=True)
            if q is None:
                u = _linalg.rows_infinite_mode(best.x, best.value, D, S, w)
                if u is not None:
                    raise NoSolutionError(_infinite_mode_message(u))
        if not best.converged:
            warnings.warn(
                f"the damped Newton MAP search stopped after {best.iterations} steps without "
                "meeting its tolerance",
                NonUniqueSolutionWarning,
                stacklevel=3,
            )
        return best.x

    def map(self) -> np.ndarray:
        r"""Maximum a posteriori :math:`\hat\theta` of :meth:`log_kernel` (a mode in theta).

        Returns
        -------
        numpy.ndarray, shape (m,)
            Homoscedastic, flat or conjugate prior: the GTLS solution of the pencil
            :math:`(-\Omega, \Sigma)` (eqs. 4.36-4.39), equal to :func:`bingham_bayes.tls.gtls`
            on the same data. With a Normal prior or per-row covariances: damped Newton
            (Levenberg-Marquardt, thesis Sec. 6.2 settings) from the GTLS solution and
            from the prior mean, keeping the higher.

        Raises
        ------
        NoSolutionError
            If the GTLS problem has no solution and there is no Normal prior; for
            per-row covariances also when the kernel is as high at infinity as at the
            best finite point found (its limit along the MAP's direction or the best
            vertical hyperplane's, within a relative 1e-8): the flat-prior posterior
            then has no finite mode, and the message names the remedy, a proper prior.

        Warns
        -----
        NonUniqueSolutionWarning
            For a repeated smallest generalized eigenvalue or a Newton search that did
            not converge.
        NoiseModelWarning
            On the first call of :meth:`map` or :meth:`interval`, when :meth:`fit_check`
            rejects the noise model (p-value below 1e-3 in either tail).
        """
        _fit_check.warn_once(self)
        return self._map.copy()

    def fit_check(
        self,
        *,
        null: str = "auto",
        size: int | None = None,
        rng: np.random.Generator | int | None = None,
    ) -> _fit_check.FitCheck:
        r"""Is the noise covariance consistent with the data? (scipy.odr's ``res_var``).

        Parameters
        ----------
        null : {"auto", "chi2", "bootstrap"}, optional
            Law of the statistic under the model: ``"chi2"``, :math:`\chi^2_{N-m}`
            (exact for noise-free regressors, asymptotic otherwise); ``"bootstrap"``, a
            scaled chi-square matched to a parametric bootstrap of the fitted model
            (calibrated at small N and low reliability, where the law depends on the
            reliability); ``"auto"`` (default): the bootstrap where the regressors are
            noisy and ``N - m < 100``, else ``"chi2"``.
        size : int, optional
            Bootstrap replicates (default 400; with a common ``Sigma`` each costs
            O((m+1)^3) whatever N, with per-row noise O(N) Newton steps, vectorised).
        rng : numpy.random.Generator or int, optional
            For the bootstrap; ``None`` is a fixed seed
            (``bingham_bayes.distributions._fit_check.DEFAULT_SEED``), so the result is
            deterministic.

        Returns
        -------
        FitCheck
            ``statistic`` :math:`\sum_i r_i^2/(t^T\Sigma_i t)` at the flat-prior MAP
            (the GTLS estimate; a conjugate or Normal prior is left out: this checks the
            data against the noise model), ``dof`` ``N - m``, ``res_var``, the two-sided
            ``pvalue`` (and both tails) and the ``null`` used.

        Raises
        ------
        ValueError
            With forgetting weights, or no more rows than parameters.

        Notes
        -----
        The first :meth:`map` or :meth:`interval` warns with
        :class:`~bingham_bayes.NoiseModelWarning` when the p-value is below 1e-3.
        Measured by ``python benchmarks/bench_noise_model.py`` (1000 data sets per cell;
        a line with an intercept, or two regressors one of them exact): the p-values are
        uniform (Kolmogorov-Smirnov p 0.07-0.95) for a common ``Sigma``, per-point
        variances and an error-free column at N = 500 (reliability 0.5, 0.9; chi-square)
        and N = 10 (reliability 0.9; bootstrap), and the warning's false-alarm rate is
        0-0.003 (0.001 expected). Where the chi-square law fails (reliability 0.3, N = 20
        and 50: KS p 1e-6 for a common ``Sigma``, 1e-9 at N = 20 for per-point
        variances) the bootstrap null is uniform: KS p 0.15 and 0.32 (common), 0.19 at
        N = 20 (per-point); at N = 50 with per-point variances KS p 0.002 with the tails
        right (1.8 % and 2.2 % of p-values below 0.025 and above 0.975, 2.5 % expected),
        a small misfit in the middle of the range (the per-point null is the
        homoscedastic equivalent at the MAP's weights, exact only for covariances
        proportional to one matrix). Standard deviations 0.2-0.3 given as variances
        (N = 50): flagged in 200 of 200 data sets; the right variances in 0 of 200.
        """
        return _fit_check.fit_check(self, null=null, size=size, rng=rng)

    def laplace(self) -> Normal:
        r"""Laplace approximation :math:`\mathcal N(\hat\theta, P^{-1})` (Lemma 4, corrected).

        Returns
        -------
        Normal
            Mean :meth:`map`, precision ``-hess_log_kernel(map())`` (the negative
            Hessian of :meth:`log_kernel`; thesis eq. 4.40c with
            :math:`\gamma + \gamma^T`, negated). Exactly a Laplace approximation (no
            correction).

        Raises
        ------
        ValueError
            If the precision at the MAP is not positive definite (a flat direction:
            the data do not determine theta).
        """
        if self._prior is None:
            # from the data's triangular factor where there is one: the covariance does
            # not depend on the units or offsets of error-free columns
            inv = self._curvature_inverse(self._map)
            if inv is not None and inv[0] is not None:
                try:
                    return Normal(self._map, inv[0])
                except ValueError:
                    pass  # the message below, from the precision itself
        P = -self._derivs(self._map, 2)[2]
        try:
            return Normal.from_precision(self._map, P)
        except ValueError:
            ev = np.linalg.eigvalsh(0.5 * (P + P.T))
            raise ValueError(
                "the Laplace precision at the MAP is not positive definite (smallest "
                f"eigenvalue {ev[0]:.3g}): the posterior is flat in some direction"
            ) from None

    # ------------------------------------------------------------------ normalised density
    def _improper_error(self) -> ValueError:
        return ValueError(
            "this B-GTLS posterior is improper in theta (flat or conjugate prior with noise "
            "on the regressors): it has no normalised density, no samples and no "
            "quadrature in theta. Use log_kernel for its shape, give it a Normal prior, or "
            "use its proper angular form (`direction`, `angular_logpdf`, `angular_sample`)"
        )

    @functools.cached_property
    def _log_z(self) -> tuple[float, float, str]:
        """(log Z, its error estimate, how) where known exactly or by quadrature."""
        if not self.is_proper:
            raise self._improper_error()
        if self._gaussian:
            lap = self.laplace()
            # a quadratic kernel: log Z = f(mode) + m/2 log(2 pi) + 1/2 log det(cov)
            val = float(self.log_kernel(lap.mean)) + lap.log_normalizer()
            return val, 0.0, "exact"
        if self._m <= 2:
            return (*self._quadrature_log_z(), "quadrature")
        raise NotImplementedError(
            f"the normaliser of this B-GTLS posterior is known exactly (noise-free "
            f"regressors) or by quadrature (m <= 2) only; here m = {self._m}: use "
            "log_kernel, and log_normalizer(method='importance', rng=..., return_se=True) "
            "for an estimate with its standard error"
        )

    def log_normalizer(
        self,
        *,
        method: str = "auto",
        size: int = 100_000,
        rng: np.random.Generator | int | None = None,
        return_se: bool = False,
    ) -> float | tuple[float, float]:
        r"""Log of :math:`Z = \int \exp(\text{log\_kernel}(\theta))\,d\theta` (proper only).

        Parameters
        ----------
        method : {"auto", "exact", "quadrature", "importance"}, optional
            ``"exact"``: noise-free regressors (:math:`\Sigma_{11} = 0`), where the
            kernel is Gaussian. ``"quadrature"`` (m <= 2): composite Gauss-Legendre
            rules guided by the Laplace fit and, beyond 60 of its sd, by the Normal prior
            (relative error about 1e-12).
            ``"importance"``: importance sampling from a Student-t (5 degrees of
            freedom) on the Laplace fit, covariance x1.5, with its standard error.
            ``"auto"``: the first that applies.
        size : int, optional
            Importance-sampling draws.
        rng : numpy.random.Generator or int, optional
            For importance sampling.
        return_se : bool, optional
            Also return the error estimate (0 for exact, the quadrature's estimate, or
            the Monte Carlo standard error).

        Returns
        -------
        float or (float, float)
            :math:`\log Z` (and its error).

        Raises
        ------
        ValueError
            For an improper posterior, an unknown method, or one that does not apply.
        """
        if not self.is_proper:
            raise self._improper_error()
        if method not in ("auto", "exact", "quadrature", "importance"):
            raise ValueError(
                "`method` must be 'auto', 'exact', 'quadrature' or 'importance'; "
                f"got {method!r}"
            )
        if method == "auto":
            method = "exact" if self._gaussian else ("quadrature" if self._m <= 2 else "importance")
        if method == "importance":
            val, err = log_z_importance(
                self.log_kernel, self.laplace(), int(size), _validate.as_rng(rng)
            )
        else:
            if method == "exact" and not self._gaussian:
                raise ValueError("the exact normaliser needs noise-free regressors (Sigma_11 = 0)")
            if method == "quadrature" and self._m > 2:
                raise ValueError(f"quadrature is available for m <= 2; here m = {self._m}")
            val, err, _ = self._log_z
        return (val, err) if return_se else val

    def logpdf(self, theta: ArrayLike) -> np.ndarray | float:
        r"""Normalised log density in :math:`\theta` (Lebesgue measure), where known.

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors.

        Returns
        -------
        float or numpy.ndarray, shape (...)
            ``log_kernel(theta) - log_normalizer()``: exact for noise-free regressors,
            by quadrature (relative error about 1e-12) for m <= 2; computed once.

        Raises
        ------
        ValueError
            For an improper posterior (:attr:`is_proper` False).
        NotImplementedError
            For a proper posterior with m > 2 and noisy regressors (the normaliser is
            then only an importance-sampling estimate; see :meth:`log_normalizer`).
        """
        lz = self._log_z[0]
        f = np.asarray(self.log_kernel(theta)) - lz
        return f[()] if np.ndim(f) == 0 else f

    def pdf(self, theta: ArrayLike) -> np.ndarray | float:
        """Normalised density; see :meth:`logpdf`.

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors.

        Returns
        -------
        float or numpy.ndarray
            ``exp(logpdf(theta))``.
        """
        return np.exp(self.logpdf(theta))

    # ------------------------------------------------------------------ sampling
    def _sampler_reason(self) -> str:
        if not self.is_proper:
            return "the posterior is improper in theta"
        if self._gaussian or self._m == 1:
            return ""
        return (
            f"no exact sampler for a B-GTLS posterior with noisy regressors and m = {self._m} "
            "(exact: noise-free regressors, or m = 1 by inverse CDF)"
        )

    def sample(
        self,
        shape: int | tuple[int, ...] = (),
        *,
        rng: np.random.Generator | int | None = None,
    ) -> np.ndarray:
        r"""Exact i.i.d. draws of :math:`\theta`, where an exact sampler exists.

        Parameters
        ----------
        shape : int or tuple of int, optional
            Sample shape; the result has shape ``shape + (m,)``.
        rng : numpy.random.Generator or int, optional
            Random generator or seed.

        Returns
        -------
        numpy.ndarray, shape ``shape + (m,)``
            Noise-free regressors: draws of the kernel, which is then exactly the
            Gaussian :meth:`laplace`. Otherwise m = 1: inverse CDF on the exact
            quadrature of :meth:`log_kernel` (Newton on the CDF; round-off accuracy).

        Raises
        ------
        ValueError
            For an improper posterior (sample its :attr:`direction` instead).
        NotImplementedError
            Where no exact sampler exists (m > 1 with noisy regressors): run MCMC on
            :meth:`log_kernel` with ``samplers.run`` (or ``compare(post,
            methods=("mcmc",))``).
        """
        shape = _validate.as_shape(shape)
        reason = self._sampler_reason()
        if reason and not self.is_proper:
            raise self._improper_error()
        if reason:
            raise NotImplementedError(
                reason + ": run MCMC on log_kernel with samplers.run, e.g. "
                "samplers.run(post.log_kernel, post.map(), "
                "kernel=samplers.independence.kernel(lap.mean, 1.5 * lap.cov, df=4)) with "
                "lap = post.laplace(), or compare(post, methods=('mcmc',))"
            )
        rng = _validate.as_rng(rng)
        if self._gaussian:
            return self.laplace().sample(shape, rng=rng)
        n = math.prod(shape)
        return self._exact1d.sample(n, rng).reshape(shape + (1,))

    # ------------------------------------------------------------------ intervals
    def _interval_exact(self, confidence, *, kind, size, rng):
        return self.laplace().interval(confidence)

    #: interval methods: name -> implementation ``f(self, confidence, *, kind, size, rng)``
    _EIV_NOISE = "sigma"  # the noise model of its EIV covariance (_eiv.py)
    _FAMILY = "bgtls"  # how _fit_check / noise_scale (below it) tell the class
    _INTERVALS = {
        "eiv": _eiv.interval_eiv,
        "exact": _interval_exact,
        "quadrature": ExactQuadrature._interval_quadrature,
        "sample": ExactQuadrature._interval_sample,
        "mcmc": ExactQuadrature._interval_mcmc,
        "laplace": ExactQuadrature._interval_laplace,
        "structural": _structural_interval.interval,
    }

    def _default_interval_method(self) -> str:
        # noise-free regressors: the kernel is the exact Gaussian posterior (and "eiv"
        # equals it: no EIV term); otherwise the calibrated EIV interval
        return "exact" if self._gaussian and self.is_proper else "eiv"

    def _interval_fallback(self) -> str | None:
        """Name the method of the default interval where the EIV covariance does not exist."""
        for name in ("quadrature", "mcmc"):
            if not self._interval_reason(name):
                return name
        return None

    def _interval_reason(self, method: str) -> str:
        if method in ("laplace", "eiv"):
            return ""
        if method == "structural":
            return _structural_interval.reason(self)
        if not self.is_proper:
            return (
                "the posterior is improper in theta (only the normal intervals 'eiv' and "
                "'laplace' apply)"
            )
        if method == "exact" and not self._gaussian:
            return "the kernel is Gaussian only for noise-free regressors (Sigma_11 = 0)"
        if method == "quadrature" and self._m > 2:
            return f"the exact quadrature is implemented for m <= 2 (m = {self._m})"
        if method == "sample":
            return self._sampler_reason()
        return ""

    def interval(
        self,
        confidence: float = 0.95,
        *,
        method: str | None = None,
        kind: str = "equal-tailed",
        size: int | None = None,
        rng: np.random.Generator | int | None = None,
        prob: float = _interface.NOT_GIVEN,
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""Marginal interval of each parameter; by default the calibrated EIV interval.

        Parameters
        ----------
        confidence : float, optional
            Probability content in (0, 1) of each marginal interval; default 0.95.
        method : {None, "eiv", "exact", "quadrature", "sample", "mcmc", "laplace", "structural"}
            ``"eiv"``: the normal quantiles of
            :func:`~bingham_bayes.approx.eiv.eiv_normal` -- mean the MAP (the GTLS
            estimate without a Normal prior), covariance the errors-in-variables
            sandwich :math:`H^{-1} + H^{-1} C H^{-1}` (Fuller's covariance; fused with a
            Normal prior by the curvature-adjusted likelihood), which adds the
            uncertainty of the hidden true regressors that the kernel's curvature
            misses; without a Normal prior its tails get a small-sample correction
            (Student-t on each noisy-regressor coefficient with (N - m) kappa_j^2
            degrees of freedom, kappa_j its column's estimated reliability, and
            Welch-Satterthwaite's dof on an error-free one such as the intercept;
            reliability 0.3, N = 50, line with intercept: slope / intercept 0.943 /
            0.931, per-point variances 0.963 / 0.962, ``benchmarks/bench_small_sample.py``;
            two correlated regressors, the calibration map: 0.97 / 0.97 / 0.99 at
            reliability 0.3, N = 50, where it is conservative, slope widths about 2.7 times
            the first order's, and 0.94-0.98 elsewhere; ``method="structural"`` is the
            better interval at low reliability and small N);
            deterministic, cheap after the MAP. ``"exact"`` (noise-free
            regressors, proper): the kernel is Gaussian, equal to :meth:`laplace`.
            ``"quadrature"`` (proper, m <= 2): exact marginal quantiles of
            :meth:`log_kernel` by Gauss-Legendre quadrature (the other coordinate
            integrated out for m = 2) and Newton on the CDF, to round-off. ``"sample"``:
            from ``size`` exact draws of :meth:`sample` (where it exists). ``"mcmc"``
            (proper): from ``size`` draws (default 20,000, four chains) of a vectorised
            independence Metropolis sampler (:func:`samplers.run`, Student-t proposal on
            the Laplace fit). ``"laplace"``: the normal quantiles of :meth:`laplace`
            (the curvature at the MAP). ``"quadrature"``, ``"sample"`` and ``"mcmc"``
            are quantiles of this posterior itself (the thesis's kernel).
            ``"structural"``: quantiles of ``size`` draws (default 4,000, four chains)
            of the structural errors-in-variables posterior of the same rows, noise
            (common or per row) and prior
            (:class:`~bingham_bayes.approx.structural.StructuralEIV`: the true
            regressors latent with a Gaussian exposure model, integrated out; the
            default weak inverse-Wishart prior on their covariance), so the hidden
            regressors' uncertainty is in it; for noisy regressors, without
            forgetting or a conjugate prior matrix, with a common ``Sigma`` only with
            ``intercept=True`` (the column sums are then in :math:`\Omega`); random
            (``rng``), a few tenths of a second at N = 50.

            Default (None): ``"exact"`` for noise-free regressors (where ``"eiv"``
            equals it: the EIV term vanishes), else ``"eiv"``. Where the EIV covariance
            does not exist -- the likelihood's curvature at the MAP is not positive
            definite, which a Normal prior that pulls the MAP off the likelihood's
            maximum can cause (30 of 400 data sets at reliability 0.3, N = 50, theta
            drawn from the prior; none in the flat-prior cells measured) -- the default
            warns with :class:`~bingham_bayes.approx.eiv.EIVFallbackWarning` and returns
            the exact quantiles of this posterior (``"quadrature"`` for m <= 2, else
            ``"mcmc"`` with ``size`` and ``rng``). Without a Normal prior there is no
            fallback (the Laplace precision is the same matrix): an
            :class:`~bingham_bayes.approx.eiv.EIVUnavailableError` says so. A named
            ``method="eiv"`` never falls back.
        kind : {"equal-tailed", "hdi"}, optional
            Central quantiles, or the highest-density interval of each marginal (the
            same for the normal methods).
        size : int, optional
            Draws for ``"sample"`` (default 200,000), ``"mcmc"`` (20,000) and
            ``"structural"`` (4,000).
        rng : numpy.random.Generator or int, optional
            For ``"sample"``, ``"mcmc"`` and ``"structural"``.
        prob : float, optional
            Deprecated name of ``confidence``.

        Returns
        -------
        lower, upper : numpy.ndarray, shape (m,)
            Interval endpoints.

        Raises
        ------
        ValueError
            If ``confidence`` is not in (0, 1), or ``method`` or ``kind`` is unknown or
            does not apply to this posterior (the message says why).
        EIVUnavailableError
            For ``method="eiv"`` where the EIV covariance does not exist (the message
            lists the other methods), or for the default without a fallback (a
            ``ValueError``).

        Warns
        -----
        EIVFallbackWarning
            When the default falls back to the exact quantiles.
        StructuralSamplerWarning
            For ``"structural"``, when its independence sampler accepts fewer than 10 %
            of its proposals (the interval is then not to be trusted).
        NoiseModelWarning
            On the first :meth:`map` or :meth:`interval`, when :meth:`fit_check` rejects
            the noise model (p-value below 1e-3 in either tail).

        Notes
        -----
        Where each method can be trusted, as frequentist coverage of the nominal 95 %
        interval at a fixed truth with a flat or weak prior (the use as "GTLS with
        error bars"), and median sd / rms error (1 when the sd is right); ``Sigma`` is
        the measurement noise. ``python benchmarks/bench_interval_coverage.py``
        (binomial SE 0.011 with 400 data sets, 0.013 with 300):

        * ``"eiv"`` (the default) -- calibrated from reliability 0.3 to 1. Two
          correlated regressors and an error-free intercept, N = 500, flat prior, 400
          data sets: coverage [x1, x2, intercept] 0.960, 0.965, 0.948 (sd / rms error
          1.03, 1.01, 0.96) at reliability 1/2 and 0.948, 0.965, 0.917 (1.02, 1.04,
          0.93) at 0.9; m = 1, theta = 1.8, 300 data sets: 0.930 (N = 20, reliability
          2/3), 0.943 (N = 500, reliability 1/2), 0.950 (reliability 0.99). Over the
          calibration map (``python -m papers.thesis calibration``; reliability 0.3-0.9,
          N = 50-2000, flat prior) the slopes cover 0.925-0.975. It is least good at
          small N and low reliability, where the GTLS error is heavy-tailed: with a
          proper prior N(theta_0, 0.5^2 I) and theta drawn from it, reliability 0.3,
          N = 50, the default (fallbacks included) covers 0.910, 0.922, 0.948.
        * ``"laplace"`` -- trustworthy only where the regressors are nearly exact
          (reliability >= 0.9: 0.940, 0.960, 0.917) and for error-free columns (the
          intercept: 0.945); too narrow for noisy slopes by a factor that does not
          shrink with N: 0.920, 0.843 (sd / rms error 0.85, 0.72) at reliability 1/2,
          N = 500, and 0.877, 0.823 at N = 2000 (``benchmarks/bench_calibration.py``).
        * ``"quadrature"`` / ``"sample"`` / ``"mcmc"`` -- exact credible intervals of the
          thesis's kernel, which replaces the hidden regressors by their conditional
          expectation (Lemma 1), so they are as narrow as Laplace where the regressors
          are noisy: N(5, 100) prior, m = 1: 0.883 (N = 20, reliability 2/3; sd / rms
          error 0.25), 0.910 (N = 500, reliability 1/2), 0.947 (reliability 0.99); m = 3,
          N(0, 10^2 I) prior, reliability 1/2, ``"mcmc"``: 0.920, 0.880, 0.930 (100 data
          sets). Use them for the posterior itself (e.g. to compare with the thesis), not
          as error bars at low reliability.
        * ``"exact"`` -- the exact posterior of least squares with known noise.
        * ``"structural"`` -- the structural model's credible interval, calibrated at
          low reliability and small N with common and per-point noise: line with an
          intercept, N = 50, flat prior, paired with the default on the same data
          (``python benchmarks/bench_structural_interval.py``, 4,000 draws): coverage
          [slope, intercept] 0.954, 0.950 (common ``Sigma``, 1000 data sets; default
          0.943, 0.931) and 0.953, 0.961 (per-point sd factors 0.5-1.5; default 0.963,
          0.962) at reliability 0.3; 0.922, 0.938 (common, 400 data sets; default
          0.945, 0.940) and 0.953, 0.948 (per-point) at reliability 0.9. Its sampler
          never warned there. It is a different model (the true regressors a Gaussian
          sample), so with regressors far from Gaussian (a design on a grid, clusters)
          its coverage is not measured.
        """
        _fit_check.warn_once(self)
        return _interface.dispatch_interval(
            self, confidence, method, prob=prob, kind=kind, size=size, rng=rng
        )
