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
:math:`\theta`. Its proper form is the direction (derivation in :meth:`direction`):
for :math:`\Sigma = E^{-T} E^{-1} \succ 0` the unit vector
:math:`w = E^{-1} t / |E^{-1} t| \in S^m` is ``Bingham(E' Omega E)`` w.r.t. the surface
measure, and maps back to a proper density of :math:`\theta` (:meth:`angular_logpdf`).
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
from numpy.typing import ArrayLike

from .. import _linalg, _validate

# names, not the module: `bingham_bayes.tls` may be re-exported as the function
from ..tls import (
    NonUniqueSolutionWarning,
    _as_data,
    _as_sigma,
    _as_weights,
    _gtls_eig,
    as_row_sigmas,
)
from .bingham import Bingham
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
    """
    P = _validate.as_finite_array(samples, "samples", ndim=2)
    if P.shape[1] < 2:
        raise ValueError(f"`samples` must have at least 2 columns; got shape {P.shape}")
    w = _as_weights(weights, P.shape[0])
    return -0.5 * (P * w[:, None]).T @ P


def simulate_eiv(
    theta: ArrayLike,
    n: int,
    *,
    Sigma: ArrayLike,
    x_cov: ArrayLike,
    x_mean: ArrayLike | None = None,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    r"""Simulate ``n`` rows of the errors-in-variables model (eq. 4.2).

    Parameters
    ----------
    theta : array_like, shape (m,)
        True parameters.
    n : int
        Number of rows.
    Sigma : array_like, shape (m + 1, m + 1)
        Noise covariance (positive semi-definite).
    x_cov : array_like, shape (m, m)
        Covariance of the true regressors :math:`\bar x \sim \mathcal N(x_0, X)`.
    x_mean : array_like, shape (m,), optional
        Mean of the true regressors; default zero.
    rng : numpy.random.Generator or int, optional
        Random generator or seed.

    Returns
    -------
    numpy.ndarray, shape (n, m + 1)
        Rows :math:`[\bar x_i; \bar x_i^T\theta] + \varepsilon_i`,
        :math:`\varepsilon_i \sim \mathcal N(0, \Sigma)`.

    Raises
    ------
    ValueError
        For bad shapes, non-finite input or indefinite covariances.
    """
    theta = _validate.as_finite_array(theta, "theta", ndim=1)
    m = theta.shape[0]
    n = _validate.as_shape(n, "n")
    if len(n) != 1:
        raise ValueError(f"`n` must be a single int; got {n}")
    S = _validate.as_finite_array(Sigma, "Sigma")
    if S.shape != (m + 1, m + 1):
        raise ValueError(f"`Sigma` must have shape ({m + 1}, {m + 1}); got {S.shape}")
    S = _validate.as_psd_matrix(S, "Sigma")
    Xc = _validate.as_finite_array(x_cov, "x_cov")
    if Xc.shape != (m, m):
        raise ValueError(f"`x_cov` must have shape ({m}, {m}); got {Xc.shape}")
    Xc = _validate.as_psd_matrix(Xc, "x_cov")
    x0 = np.zeros(m) if x_mean is None else _validate.as_finite_array(x_mean, "x_mean", ndim=1)
    if x0.shape != (m,):
        raise ValueError(f"`x_mean` must have shape ({m},); got {x0.shape}")
    rng = np.random.default_rng(rng)
    xbar = x0 + rng.standard_normal((n[0], m)) @ _psd_sqrt(Xc).T
    dbar = np.column_stack([xbar, xbar @ theta])
    return dbar + rng.standard_normal((n[0], m + 1)) @ _psd_sqrt(S).T


def _psd_sqrt(S: np.ndarray) -> np.ndarray:
    w, U = np.linalg.eigh(S)
    return U * np.sqrt(np.maximum(w, 0.0))


def _check_t_sigma(S: np.ndarray, name: str = "Sigma") -> None:
    """Raise if ``t' S t = 0`` for some ``t = [theta; -1]`` (tested in unit-free scaling)."""
    sc = _linalg.equilibrate(S)
    w, U = np.linalg.eigh(S * sc[:, None] * sc[None, :])
    null = w <= _linalg.NULL_RTOL * max(float(np.max(np.abs(w))), np.finfo(float).tiny)
    if float(np.sum(U[-1, null] ** 2)) > 1e-12:
        raise ValueError(
            f"`{name}` vanishes on some t = [theta; -1] (t' Sigma t = 0): its null space "
            "must lie in the regressor coordinates (an exact output makes the kernel singular)"
        )


class BGTLSPosterior:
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

    def _init(self, *, prior, n, neff, forgetting, m):
        if prior is not None:
            if not isinstance(prior, Normal):
                raise TypeError(f"`prior` must be a Normal here; got {type(prior).__name__}")
            if prior.dim != m:
                raise ValueError(f"`prior` must have dim {m}; got {prior.dim}")
        self._prior = prior
        n = int(n)
        if n < 0:
            raise ValueError(f"`n_samples` must be non-negative; got {n}")
        self._n = n
        self._neff = float(n if neff is None else neff)
        self._forgetting = _validate.as_forgetting(forgetting)
        self._m = m

    @classmethod
    def _from_rows(cls, D, S, w, *, prior, n, neff, forgetting) -> BGTLSPosterior:
        self = cls.__new__(cls)
        self._init(prior=prior, n=n, neff=neff, forgetting=forgetting, m=D.shape[1] - 1)
        self._Omega = None
        self._Sigma = None
        self._rows = (D, S, w)
        return self

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_data(
        cls,
        D: ArrayLike,
        Sigma: ArrayLike,
        *,
        prior: Normal | ArrayLike | None = None,
        forgetting: float = 1.0,
    ) -> BGTLSPosterior:
        r"""Posterior from a batch of data.

        Parameters
        ----------
        D : array_like, shape (N, m + 1)
            Data, one row :math:`[x_i; y_i]` per sample, output last. Without a prior
            ``N >= m`` is required.
        Sigma : array_like, shape (m + 1, m + 1) or (N, m + 1, m + 1)
            Noise covariance of a row (PSD, may be singular), or one per row
            (heteroscedastic).
        prior : None, array_like of shape (m + 1, m + 1), or Normal, optional
            ``None``: flat prior :math:`p(\theta) \propto 1` (eq. 4.30). A matrix: the
            conjugate prior :math:`\Phi_p \preceq 0` of eq. (4.27)
            (:func:`conjugate_prior`; homoscedastic only). A ``Normal``: a normal prior on
            :math:`\theta` (makes the posterior proper).
        forgetting : float, optional
            Forgetting factor :math:`\lambda \in (0, 1]`: row i of N gets weight
            :math:`\lambda^{N-1-i}` and :math:`\Phi_p` weight :math:`\lambda^N`, as if the
            rows were added one at a time by :meth:`update`. Also the default of
            :meth:`update`.

        Returns
        -------
        BGTLSPosterior
            :math:`\Omega = \lambda^N\Phi_p - \tfrac12\sum_i \lambda^{N-1-i} d_i d_i^T`.

        Raises
        ------
        ValueError
            For non-finite data, shape mismatches, an indefinite or non-symmetric
            ``Sigma`` (e.g. the thesis's eq. 7.27), :math:`t^T\Sigma t = 0` for some
            :math:`\theta`, fewer rows than parameters without a prior, a non-NSD
            :math:`\Phi_p`, :math:`\Phi_p` with per-row ``Sigma``, or ``forgetting``
            outside (0, 1].
        """
        D = _as_data(D, min_rows=0)
        N, n = D.shape
        m = n - 1
        lam = _validate.as_forgetting(forgetting)
        if prior is None and N < m:
            raise ValueError(
                f"`D` has {N} row(s), fewer than the {m} parameter(s); pass a prior or more data"
            )
        normal = prior if isinstance(prior, Normal) else None
        if normal is not None or prior is None:
            Phi = np.zeros((n, n))
        else:
            Phi = _validate.as_finite_array(prior, "prior")
            if Phi.shape != (n, n):
                raise ValueError(
                    f"`prior` (Phi_p) must have shape ({n}, {n}) to match `D`; got {Phi.shape}"
                )
            Phi = -_validate.as_psd_matrix(-Phi, "-prior (Phi_p must be negative semi-definite)")
        if lam == 1.0:
            w, neff = None, float(N)
        else:
            w = lam ** np.arange(N - 1, -1, -1, dtype=np.float64)
            neff = float(w.sum())
        S_raw = _validate.as_finite_array(Sigma, "Sigma")
        if S_raw.ndim == 3:
            if prior is not None and normal is None:
                raise ValueError(
                    "a conjugate `prior` (Phi_p) needs a common Sigma; with per-row Sigma "
                    "pass a Normal prior or prepend the prior samples as rows"
                )
            S = as_row_sigmas(S_raw, N, n)
            w = np.ones(N) if w is None else w
            return cls._from_rows(D, S, w, prior=normal, n=N, neff=neff, forgetting=lam)
        Omega = lam**N * Phi - 0.5 * _linalg.weighted_gram(D, w)
        return cls(Omega, S_raw, prior=normal, n_samples=N, effective_samples=neff, forgetting=lam)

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
            New rows (a single row may be 1-D).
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
        if D.ndim == 1:
            D = D[None, :]
        if D.ndim != 2 or D.shape[1] != n:
            raise ValueError(f"`D_new` must have shape (M, {n}); got {np.shape(D_new)}")
        lam = self._forgetting if forgetting is None else _validate.as_forgetting(forgetting)
        M = D.shape[0]
        w_new = lam ** np.arange(M - 1, -1, -1, dtype=np.float64) if lam < 1.0 else np.ones(M)
        decay = lam**M
        neff = decay * self._neff + float(w_new.sum())
        if self._rows is None:
            if Sigma_new is not None:
                Sn = _validate.as_finite_array(Sigma_new, "Sigma_new")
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
            return out
        if Sigma_new is None:
            raise ValueError(
                "`Sigma_new` (the new rows' covariances) is required for a "
                "heteroscedastic posterior"
            )
        Sn = _validate.as_finite_array(Sigma_new, "Sigma_new")
        if Sn.ndim == 2:
            Sn = np.broadcast_to(Sn, (M,) + Sn.shape)
        Sn = as_row_sigmas(Sn, M, n, name="Sigma_new")
        D0, S0, w0 = self._rows
        return self._from_rows(
            np.concatenate([D0, D]),
            np.concatenate([S0, Sn]),
            np.concatenate([decay * w0, w_new]),
            prior=self._prior,
            n=self._n + M,
            neff=neff,
            forgetting=self._forgetting,
        )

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
        D, S, w = self._rows
        if np.any(S[:, :-1, :-1]):
            return False
        X = D[:, :-1]
        return bool(np.linalg.eigvalsh((X * w[:, None]).T @ X)[0] > 0)

    def __repr__(self) -> str:
        kind = "heteroscedastic" if self.heteroscedastic else "homoscedastic"
        pri = "Normal" if self._prior is not None else "flat/conjugate"
        return f"BGTLSPosterior(m={self._m}, n_samples={self._n}, {kind}, prior={pri})"

    # ------------------------------------------------------------------ kernel
    def _as_theta(self, theta: ArrayLike) -> np.ndarray:
        th = _validate.as_finite_array(theta, "theta")
        if th.ndim == 0 and self._m == 1:
            th = th.reshape(1)
        if th.ndim == 0 or th.shape[-1] != self._m:
            raise ValueError(f"`theta` must have shape (..., {self._m}); got {th.shape}")
        return th

    def _derivs(self, theta: np.ndarray, order: int):
        """Value (and derivatives) of the log kernel at one or many theta."""
        if self._rows is None:
            out = _linalg.ratio_derivatives(theta, self._Omega, self._Sigma, order=order)
        elif order == 0:
            D, S, w = self._rows
            t = _linalg.extend(theta)
            r = np.einsum("...j,nj->...n", t, D)
            s = np.einsum("...i,nij,...j->...n", t, S, t)
            out = (-0.5 * np.einsum("n,...n->...", w, r * r / s),)
        else:
            D, S, w = self._rows
            flat = theta.reshape(-1, self._m)
            parts = [_linalg.rows_ratio_derivatives(th, D, S, w) for th in flat]
            out = (
                np.array([p[0] for p in parts]).reshape(theta.shape[:-1]),
                np.array([p[1] for p in parts]).reshape(theta.shape),
                np.array([p[2] for p in parts]).reshape(theta.shape + (self._m,)),
            )[: order + 1]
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
        integrable) unless :attr:`is_proper`. Use :meth:`direction` or
        :meth:`angular_logpdf` for a proper density.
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

    def precision(self, theta: ArrayLike | None = None) -> np.ndarray:
        r"""Negative Hessian of :meth:`log_kernel`: the Laplace precision at ``theta``.

        Parameters
        ----------
        theta : array_like, shape (..., m), optional
            Where to evaluate; default the MAP.

        Returns
        -------
        numpy.ndarray, shape (..., m, m)
            :math:`-\nabla^2 f` with (corrected eq. 4.40c)

            .. math::

                \nabla^2 f = \frac{2\Omega_{11}}{b}
                - \frac{4(g_\Omega g_\Sigma^T + g_\Sigma g_\Omega^T)}{b^2}
                + \frac{8 a\, g_\Sigma g_\Sigma^T}{b^3} - \frac{2 a\Sigma_{11}}{b^2},

            :math:`a = t^T\Omega t`, :math:`b = t^T\Sigma t`,
            :math:`g_M = M_{11}\theta - m_{12}`, plus the prior precision for a Normal
            prior. At the flat-prior MAP, where :math:`g_\Omega = f g_\Sigma`, it
            reduces to :math:`2(\hat f\,\Sigma_{11} - \Omega_{11}) / \hat b`.
        """
        th = self.map() if theta is None else self._as_theta(theta)
        return -self._derivs(th, 2)[2]

    # ------------------------------------------------------------------ point estimate
    @functools.cached_property
    def _map(self) -> np.ndarray:
        m = self._m
        if self._rows is None:
            if self._prior is None:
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
            If the GTLS problem has no solution and there is no Normal prior.

        Warns
        -----
        NonUniqueSolutionWarning
            For a repeated smallest generalized eigenvalue or a Newton search that did
            not converge.
        """
        return self._map.copy()

    def laplace(self) -> Normal:
        r"""Laplace approximation :math:`\mathcal N(\hat\theta, P^{-1})` (Lemma 4, corrected).

        Returns
        -------
        Normal
            Mean :meth:`map`, precision :meth:`precision` at the MAP (the negative
            Hessian of :meth:`log_kernel`; thesis eq. 4.40c with
            :math:`\gamma + \gamma^T`, negated).

        Raises
        ------
        ValueError
            If the precision at the MAP is not positive definite (a flat direction:
            the data do not determine theta).
        """
        P = self.precision(self._map)
        try:
            return Normal.from_precision(self._map, P)
        except ValueError:
            ev = np.linalg.eigvalsh(0.5 * (P + P.T))
            raise ValueError(
                "the Laplace precision at the MAP is not positive definite (smallest "
                f"eigenvalue {ev[0]:.3g}): the posterior is flat in some direction"
            ) from None

    # ------------------------------------------------------------------ angular form
    def _check_angular(self) -> None:
        if self._rows is not None:
            raise ValueError("the angular (Bingham) form needs a common `Sigma`, not per-row")
        if self._prior is not None:
            raise ValueError(
                "with a Normal prior the posterior is not Bingham; the angular form covers "
                "flat and conjugate priors only"
            )

    @functools.cached_property
    def _E(self) -> np.ndarray:
        self._check_angular()
        try:
            return _linalg.gleser_factor(self._Sigma)
        except np.linalg.LinAlgError:
            raise ValueError(
                "the angular form needs a positive-definite `Sigma` (Gleser's E); "
                "this Sigma is singular"
            ) from None

    def direction(self) -> Bingham:
        r"""Return the proper angular form: the direction :math:`w \in S^m`, a Bingham.

        Returns
        -------
        Bingham
            ``Bingham(E' Omega E)`` w.r.t. the surface measure of :math:`S^m`, for the
            upper-triangular ``E`` with :math:`E^{-T}E^{-1} = \Sigma` (Theorem 4).

        Raises
        ------
        ValueError
            For per-row covariances, a Normal prior, or a singular ``Sigma``.

        Notes
        -----
        With :math:`u = E^{-1} t`: :math:`t^T\Sigma t = u^T u` and
        :math:`t^T\Omega t = u^T (E^T\Omega E) u`, so the kernel is
        :math:`\exp(w^T E^T\Omega E\, w)` with :math:`w = u/|u|`: a Bingham density on
        the sphere, the proper distribution of the hyperplane's normal direction in
        whitened coordinates. Map samples back with :meth:`from_direction`
        (:math:`t \propto E w`); :meth:`angular_logpdf` is the induced density of
        :math:`\theta`, which is the flat-prior kernel times the multivariate-Cauchy
        factor :math:`(t^T\Sigma t)^{-(m+1)/2}`.

        The whitening depends on ``Sigma``: ``Bingham.kl`` between the directions of two
        posteriors compares hyperplanes only when both share the same ``Sigma``.
        """
        return self._direction

    @functools.cached_property
    def _direction(self) -> Bingham:
        E = self._E
        A = E.T @ self._Omega @ E
        return Bingham(0.5 * (A + A.T))

    def to_direction(self, theta: ArrayLike) -> np.ndarray:
        r"""Map :math:`\theta` to :math:`w = E^{-1} t / |E^{-1} t|` (last entry < 0).

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameters.

        Returns
        -------
        numpy.ndarray, shape (..., m + 1)
            Unit vectors on the hemisphere :math:`w_{m+1} < 0` (``-w`` is the same
            hyperplane).
        """
        self._check_angular()
        t = _linalg.extend(self._as_theta(theta))
        L = np.linalg.cholesky(self._Sigma)  # E^-1 = L^T
        u = t @ L
        return u / np.linalg.norm(u, axis=-1, keepdims=True)

    def from_direction(self, w: ArrayLike) -> np.ndarray:
        r"""Map directions back: :math:`t \propto E w`, :math:`\theta = -t_{1:m}/t_{m+1}`.

        Parameters
        ----------
        w : array_like, shape (..., m + 1)
            Unit vectors (either antipode gives the same theta).

        Returns
        -------
        numpy.ndarray, shape (..., m)
            Parameters.

        Raises
        ------
        ValueError
            If ``w`` is not a unit vector of the right size, or
            :math:`(E w)_{m+1} = 0` (a vertical hyperplane: no theta).
        """
        self._check_angular()
        w = _validate.as_unit_vectors(w, "w", self._m + 1)
        t = w @ self._E.T
        if np.any(t[..., -1] == 0):
            raise ValueError("`w` contains a direction with (E w)_{m+1} = 0 (no theta)")
        return -t[..., :-1] / t[..., -1:]

    def angular_logpdf(self, theta: ArrayLike) -> np.ndarray | float:
        r"""Log density of :math:`\theta` induced by :math:`w \sim` :meth:`direction`.

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameters.

        Returns
        -------
        float or numpy.ndarray, shape (...)
            Normalised log density w.r.t. Lebesgue measure on :math:`\mathbb R^m`:

            .. math::

                \log 2 + \log p_B(w(\theta)) + \tfrac12\log\det\Sigma
                - \tfrac{m+1}{2}\log(t^T\Sigma t).

        Notes
        -----
        The chart :math:`\theta \mapsto u = E^{-1}[\theta; -1]` is affine onto the
        hyperplane :math:`u_{m+1} = -1/e_{22}` with Jacobian :math:`|\det E_{11}^{-1}|`;
        central projection of that hyperplane onto the sphere has surface element
        :math:`dS = h\,du / |u|^{m+1}` with :math:`h = 1/e_{22}`. Together
        :math:`dS = \det(E^{-1}) |u|^{-(m+1)} d\theta =
        \sqrt{\det\Sigma}\,(t^T\Sigma t)^{-(m+1)/2} d\theta`, and both antipodes
        :math:`\pm w` map to the same :math:`\theta` (factor 2). For
        :math:`\Sigma = I` this is the :math:`(1 + \theta^T\theta)^{-(m+1)/2}` of
        READING-NOTES.
        """
        th = self._as_theta(theta)
        b = self._direction
        w = self.to_direction(th)
        t = _linalg.extend(th)
        s = np.einsum("...i,ij,...j->...", t, self._Sigma, t)
        logdet = float(np.linalg.slogdet(self._Sigma)[1])
        out = math.log(2.0) + b.logpdf(w) + 0.5 * logdet - 0.5 * (self._m + 1) * np.log(s)
        return out[()] if np.ndim(out) == 0 else out

    def angular_sample(
        self, shape: int | tuple[int, ...] = (), *, rng: np.random.Generator | int | None = None
    ) -> np.ndarray:
        """Exact i.i.d. draws of theta from the angular form.

        Parameters
        ----------
        shape : int or tuple of int, optional
            Sample shape; the result has shape ``shape + (m,)``.
        rng : numpy.random.Generator or int, optional
            Random generator or seed.

        Returns
        -------
        numpy.ndarray, shape ``shape + (m,)``
            :meth:`from_direction` of exact Bingham draws from :meth:`direction`;
            distributed with density :meth:`angular_logpdf` (heavy, Cauchy-like tails
            when the data are few).
        """
        shape = _validate.as_shape(shape)
        rng = np.random.default_rng(rng)
        w = self.direction().sample(shape, rng=rng)
        return self.from_direction(w)
