r"""Bayesian TLS posteriors (thesis chapter 5): Bingham prior and normal prior.

With equal, independent noise of variance :math:`s^2` on every column of the data
``D`` (rows :math:`d_i = [x_i; y_i]`, output last) the likelihood (eq. 5.7) depends on
:math:`\theta` only through the direction :math:`v = t/|t|`, :math:`t = [\theta; -1]`:

.. math:: \mathcal L \propto \exp\Big(\frac{t^T \Omega_D t}{t^T t}\Big), \qquad
          \Omega_D = -\frac{D^T D}{2 s^2}.

``BTLSPosterior`` (Bingham prior :math:`\exp(v^T\Phi_p v)`, eq. 5.13): the posterior of
``v`` is ``Bingham(Omega)`` with :math:`\Omega = \Phi_p + \Omega_D` (eq. 5.18), a proper
density on the sphere :math:`S^m` w.r.t. the surface measure. The induced density of
:math:`\theta = -v_{1:m}/v_{m+1}` (eq. 5.16) on :math:`\mathbb R^m` (Lebesgue) is

.. math:: p(\theta) = \frac{2}{c(\Omega)} \exp\Big(\frac{t^T\Omega t}{t^T t}\Big)
          (1 + \theta^T\theta)^{-(m+1)/2},

the factor 2 for the two antipodes :math:`\pm v` and :math:`(1+\theta^T\theta)^{-(m+1)/2}`
the Jacobian of :math:`\theta \mapsto t/|t|`; it is exactly normalised by the Bingham
normaliser.

``NormalPriorTLSPosterior`` (normal prior on :math:`\theta`, eq. 5.19): the
unnormalised density :math:`\exp(t^T\Omega_D t / t^T t)\,\mathcal N(\theta; \mu_p,
\Sigma_p)` on :math:`\mathbb R^m` (Lebesgue), proper because the likelihood factor is
bounded; no closed form.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize, special

from .. import _linalg, _quadrature, _validate
from .. import tls as _tls
from ..approx.vb1d import VBConvergenceWarning
from .bingham import Bingham
from .normal import Normal

__all__ = ["BTLSPosterior", "NormalPriorTLSPosterior", "VBConvergenceWarning"]


def _noise_var(noise_var: float) -> float:
    s2 = float(noise_var)
    if not np.isfinite(s2) or s2 <= 0:
        raise ValueError(f"`noise_var` must be a positive finite number; got {noise_var!r}")
    return s2


def _as_theta(theta: ArrayLike, m: int) -> np.ndarray:
    th = _validate.as_finite_array(theta, "theta")
    if m == 1 and (th.ndim == 0 or th.shape[-1] != 1):
        th = th[..., None]  # scalars / (n,) arrays of a 1-parameter model
    if th.ndim == 0 or th.shape[-1] != m:
        raise ValueError(f"`theta` must have shape (..., {m}); got {th.shape}")
    return th


def _out(x):
    return x[()] if np.ndim(x) == 0 else x


def _rayleigh(theta: np.ndarray, Omega: np.ndarray, order: int = 2):
    """``t'Omega t / t't`` with gradient and Hessian (Sigma = I of ratio_derivatives)."""
    return _linalg.ratio_derivatives(theta, Omega, np.eye(Omega.shape[0]), order=order)


def _jacobian_terms(theta: np.ndarray, order: int = 2):
    """``-(m+1)/2 log(1 + |theta|^2)``, its gradient and Hessian."""
    m = theta.shape[-1]
    r = 1.0 + np.einsum("...i,...i->...", theta, theta)
    val = -0.5 * (m + 1) * np.log(r)
    if order == 0:
        return (val,)
    grad = -(m + 1) * theta / r[..., None]
    if order == 1:
        return val, grad
    eye = np.eye(m)
    outer = theta[..., :, None] * theta[..., None, :]
    hess = -(m + 1) * (eye / r[..., None, None] - 2.0 * outer / (r**2)[..., None, None])
    return val, grad, hess


def _forgotten(Omega: np.ndarray, D_new: ArrayLike, noise_var: float, forgetting: float):
    """``(lam Omega - D'D / (2 s^2), number of rows)`` for validated new rows (eq. 5.10)."""
    lam = _validate.as_forgetting(forgetting)
    D_new = np.atleast_2d(_validate.as_finite_array(D_new, "D_new"))
    n = Omega.shape[0]
    if D_new.ndim != 2 or D_new.shape[1] != n:
        raise ValueError(f"`D_new` must have shape (M, {n}); got {D_new.shape}")
    return lam * Omega - (D_new.T @ D_new) / (2.0 * noise_var), D_new.shape[0]


def _data_matrix(D: ArrayLike, noise_var: float) -> np.ndarray:
    D = _tls._as_data(D)
    return -(D.T @ D) / (2.0 * noise_var)


class BTLSPosterior:
    r"""Posterior of B-TLS with a Bingham (conjugate) prior; thesis eqs. 5.13-5.18.

    Parameters
    ----------
    Omega : array_like, shape (m + 1, m + 1)
        Symmetric posterior matrix :math:`\Phi_p - D^T D / (2 s^2)`.
    noise_var : float
        Noise variance :math:`s^2` of every column (used by :meth:`update`).
    n_samples : int, optional
        Number of data rows summarised by ``Omega``.

    Attributes
    ----------
    space : str
        Where :meth:`logpdf` lives.

    Notes
    -----
    Use :meth:`from_data`. :attr:`direction` is the exact posterior of
    :math:`v = t/|t|` on the sphere; :meth:`logpdf` is the exactly normalised density
    of :math:`\theta` it induces (module docstring).
    """

    space = "R^m (theta), Lebesgue measure; exactly normalised (induced from S^m)"

    def __init__(self, Omega: ArrayLike, *, noise_var: float, n_samples: int = 0):
        Om = _validate.as_symmetric_matrix(Omega, "Omega", min_dim=2)
        self._Omega = Om
        self._s2 = _noise_var(noise_var)
        self._n = int(n_samples)
        if self._n < 0:
            raise ValueError(f"`n_samples` must be non-negative; got {n_samples!r}")
        self._m = Om.shape[0] - 1

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_data(
        cls, D: ArrayLike, noise_var: float, *, prior: ArrayLike | None = None
    ) -> BTLSPosterior:
        r"""Posterior from data ``D`` with a Bingham prior matrix ``Phi_p`` (eq. 5.18).

        Parameters
        ----------
        D : array_like, shape (N, m + 1)
            Data rows, output last.
        noise_var : float
            Variance :math:`s^2 > 0` of the noise on every column.
        prior : array_like, shape (m + 1, m + 1), optional
            Symmetric :math:`\Phi_p` (eq. 5.8); ``None`` is the uniform prior on the
            sphere (:math:`\Phi_p = 0`). A conjugate prior from past data ``D_p`` is
            :meth:`conjugate_prior` ``(D_p, noise_var)``.

        Returns
        -------
        BTLSPosterior
            The posterior.

        Raises
        ------
        ValueError
            For non-finite or mis-shaped ``D``, a non-positive ``noise_var``, or a
            ``prior`` of the wrong shape or not symmetric.
        """
        s2 = _noise_var(noise_var)
        Om = _data_matrix(D, s2)
        if prior is not None:
            phi = _validate.as_symmetric_matrix(prior, "prior")
            if phi.shape != Om.shape:
                raise ValueError(
                    f"`prior` must have shape {Om.shape} to match `D` (m = {Om.shape[0] - 1}); "
                    f"got {phi.shape}"
                )
            Om = Om + phi
        return cls(Om, noise_var=s2, n_samples=np.shape(D)[0])

    @staticmethod
    def conjugate_prior(D_prior: ArrayLike, noise_var: float) -> np.ndarray:
        r"""Bingham prior matrix :math:`\Phi_p = -D_p^T D_p / (2 s^2)` from past samples.

        Parameters
        ----------
        D_prior : array_like, shape (N_p, m + 1)
            Past or simulated data rows (eqs. 5.8, 4.29).
        noise_var : float
            Their noise variance.

        Returns
        -------
        numpy.ndarray, shape (m + 1, m + 1)
            The negative semi-definite prior matrix.
        """
        return _data_matrix(D_prior, _noise_var(noise_var))

    def update(self, D_new: ArrayLike, *, forgetting: float = 1.0) -> BTLSPosterior:
        r"""Recursive update (eq. 5.10): :math:`\Omega \leftarrow \lambda\Omega - D^T D/(2s^2)`.

        Parameters
        ----------
        D_new : array_like, shape (M, m + 1) or (m + 1,)
            New rows.
        forgetting : float, optional
            Forgetting factor :math:`\lambda \in (0, 1]` applied to the old information.

        Returns
        -------
        BTLSPosterior
            A new posterior; ``self`` is unchanged.
        """
        Om, k = _forgotten(self._Omega, D_new, self._s2, forgetting)
        return type(self)(Om, noise_var=self._s2, n_samples=self._n + k)

    # ------------------------------------------------------------------ parameters
    @property
    def dim(self) -> int:
        """Number of parameters ``m``."""
        return self._m

    @property
    def Omega(self) -> np.ndarray:  # noqa: N802 (the thesis's name)
        r"""Posterior matrix :math:`\Omega`, shape ``(m + 1, m + 1)``."""
        return self._Omega.copy()

    @property
    def noise_var(self) -> float:
        """Noise variance :math:`s^2`."""
        return self._s2

    @property
    def n_samples(self) -> int:
        """Number of data rows absorbed."""
        return self._n

    @functools.cached_property
    def direction(self) -> Bingham:
        """Exact posterior of :math:`v = t/|t|`: ``Bingham(Omega)`` on :math:`S^m`."""
        return Bingham(self._Omega)

    @property
    def concentrations(self) -> np.ndarray:
        """Concentrations of :attr:`direction` (thesis eqs. 7.4-7.6), ascending, max 0."""
        return self.direction.concentrations

    @property
    def axes(self) -> np.ndarray:
        """Axes of :attr:`direction` (columns), in the order of ``concentrations``."""
        return self.direction.axes

    def __repr__(self) -> str:
        return f"BTLSPosterior(m={self._m}, n_samples={self._n}, map={self.map()})"

    # ------------------------------------------------------------------ density
    def logpdf(self, theta: ArrayLike) -> np.ndarray | float:
        r"""Exactly normalised log density of :math:`\theta` (Lebesgue measure on R^m).

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors (for m = 1 a scalar or shape ``(n,)`` is accepted).

        Returns
        -------
        float or numpy.ndarray, shape (...)
            :math:`\log 2 + t^T\Omega t/t^T t - \log c(\Omega)
            - \tfrac{m+1}{2}\log(1 + \theta^T\theta)`.
        """
        th = _as_theta(theta, self._m)
        (f,) = _rayleigh(th, self._Omega, 0)
        (j,) = _jacobian_terms(th, 0)
        return _out(math.log(2.0) + f + j - self.direction.log_normalizer())

    def pdf(self, theta: ArrayLike) -> np.ndarray | float:
        r"""Density of :math:`\theta`; see :meth:`logpdf`.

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

    def _logpdf_derivs(self, theta: np.ndarray):
        f, gf, hf = _rayleigh(theta, self._Omega, 2)
        j, gj, hj = _jacobian_terms(theta, 2)
        return f + j, gf + gj, hf + hj

    # ------------------------------------------------------------------ point estimates
    def map(self) -> np.ndarray:
        r"""TLS estimate: the mode of :attr:`direction` mapped to :math:`\theta` (eq. 5.16).

        Returns
        -------
        numpy.ndarray, shape (m,)
            :math:`-v_{1:m}/v_{m+1}` for the axis :math:`v` of the largest eigenvalue of
            :math:`\Omega` (with a flat prior: the TLS solution). This is the MAP of the
            direction; the mode of the :math:`\theta` density (which carries the
            Jacobian) is :meth:`mode`.

        Raises
        ------
        bingham_bayes.tls.NoSolutionError
            If the last entry of the axis is 0 (no TLS solution).

        Warns
        -----
        bingham_bayes.tls.NonUniqueSolutionWarning
            If the largest eigenvalue of ``Omega`` is repeated.
        """
        eig = np.linalg.eigvalsh(self._Omega)
        scale = max(float(np.max(np.abs(eig))), np.finfo(float).tiny)
        if eig[-1] - eig[-2] <= 1e-12 * scale:
            warnings.warn(
                "the largest eigenvalue of `Omega` is repeated: the MAP direction is not unique",
                _tls.NonUniqueSolutionWarning,
                stacklevel=2,
            )
        v = self.direction.mode
        if abs(v[-1]) <= _tls.EXISTENCE_TOL:
            raise _tls.NoSolutionError(
                "no TLS solution: the last entry of the posterior mode direction is 0 "
                f"({v[-1]:.3g})"
            )
        return -v[:-1] / v[-1]

    def mode(self) -> np.ndarray:
        r"""Mode of the :math:`\theta` density (damped Newton from :meth:`map`).

        Returns
        -------
        numpy.ndarray, shape (m,)
            Maximiser of :meth:`logpdf`.
        """

        def fun(x):
            v, g, h = self._logpdf_derivs(x)
            return float(v), g, h

        return _linalg.damped_newton(fun, self.map()).x

    def laplace(self, *, jacobian: bool = True) -> Normal:
        r"""Laplace approximation in :math:`\theta`.

        Parameters
        ----------
        jacobian : bool, optional
            ``True`` (default): the Laplace approximation of the density
            :meth:`logpdf` defines, at its :meth:`mode`, precision
            :math:`-\nabla^2 \log p(\hat\theta)`. ``False``: the thesis's Lemma 5,
            centred at the TLS solution :meth:`map` with precision
            :math:`-\nabla^2 f(\hat\mu)`, :math:`f = t^T\Omega t/t^T t` (no Jacobian).

        Returns
        -------
        Normal
            The approximation.

        Notes
        -----
        With :math:`q = t^T\Omega t`, :math:`r = t^T t`, :math:`g = \Omega_{11}\theta -
        \omega_{12}`:

        .. math:: \nabla^2 f = \frac{2\Omega_{11}}{r} - \frac{4(g\theta^T + \theta g^T)}{r^2}
                  - \frac{2 q I}{r^2} + \frac{8 q\,\theta\theta^T}{r^3},

        and the Jacobian adds :math:`-(m+1)(I/r - 2\theta\theta^T/r^2)`. Thesis eq. (5.22)
        is garbled: read with :math:`\Xi = \Omega` itself (not :math:`\Omega^{-1}` as
        eq. 5.29 suggests) its right-hand side equals :math:`\tfrac12\nabla^2 f`, so the
        printed :math:`\hat\Sigma_B` is minus half the precision, not a covariance (tested
        in tests/distributions/test_btls.py).
        """
        if jacobian:
            mu = self.mode()
            _, _, h = self._logpdf_derivs(mu)
        else:
            mu = self.map()
            _, _, h = _rayleigh(mu, self._Omega, 2)
        return Normal.from_precision(mu, -h)

    # ------------------------------------------------------------------ sampling
    def sample(
        self,
        shape: int | tuple[int, ...] = (),
        *,
        rng: np.random.Generator | int | None = None,
    ) -> np.ndarray:
        r"""Exact i.i.d. draws of :math:`\theta` (Bingham rejection sampler, eq. 5.16).

        Parameters
        ----------
        shape : int or tuple of int, optional
            Sample shape; the result has shape ``shape + (m,)``.
        rng : numpy.random.Generator or int, optional
            Random generator or seed.

        Returns
        -------
        numpy.ndarray, shape ``shape + (m,)``
            Parameter draws.
        """
        v = self.direction.sample(shape, rng=rng)
        return -v[..., :-1] / v[..., -1:]

    def interval(
        self,
        prob: float,
        *,
        kind: str = "equal-tailed",
        size: int = 200_000,
        rng: np.random.Generator | int | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Marginal credible interval of each parameter, from exact samples.

        Parameters
        ----------
        prob : float
            Probability content in (0, 1).
        kind : {"equal-tailed", "hdi"}, optional
            Central quantiles, or the highest-density interval of each marginal
            (``arviz.hdi``).
        size : int, optional
            Number of exact draws (Monte Carlo error of an endpoint is of order
            ``sd / sqrt(size)``).
        rng : numpy.random.Generator or int, optional
            Random generator or seed.

        Returns
        -------
        lower, upper : numpy.ndarray, shape (m,)
            Interval endpoints.

        Raises
        ------
        ValueError
            If ``prob`` is not in (0, 1) or ``kind`` is unknown.
        """
        return _sample_interval(self.sample((int(size),), rng=rng), prob, kind)

    def plot_sphere(self, ax=None, **kwargs):
        """Plot the posterior direction on S^2 (m = 2; thesis Fig. 7.2).

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Axes to draw into.
        **kwargs
            Passed to :meth:`Bingham.plot_sphere`.

        Returns
        -------
        matplotlib.axes.Axes
            The axes.
        """
        return self.direction.plot_sphere(ax=ax, **kwargs)


def _sample_interval(x: np.ndarray, prob: float, kind: str) -> tuple[np.ndarray, np.ndarray]:
    p = float(prob)
    if not (0.0 < p < 1.0):
        raise ValueError(f"`prob` must lie in (0, 1); got {prob!r}")
    if kind == "equal-tailed":
        lo, hi = np.quantile(x, [0.5 * (1 - p), 0.5 * (1 + p)], axis=0)
        return lo, hi
    if kind == "hdi":
        import arviz as az

        bounds = np.array([az.hdi(x[:, j], hdi_prob=p) for j in range(x.shape[1])])
        return bounds[:, 0], bounds[:, 1]
    raise ValueError(f"`kind` must be 'equal-tailed' or 'hdi'; got {kind!r}")


class NormalPriorTLSPosterior:
    r"""B-TLS posterior with a normal prior on :math:`\theta` (thesis eq. 5.19).

    Parameters
    ----------
    Omega : array_like, shape (m + 1, m + 1)
        Data matrix :math:`-D^T D / (2 s^2)` (symmetric negative semi-definite).
    prior : Normal
        Prior :math:`\mathcal N(\mu_p, \Sigma_p)` on :math:`\theta`.
    noise_var : float
        Noise variance :math:`s^2`.
    n_samples : int, optional
        Number of data rows summarised by ``Omega``.

    Attributes
    ----------
    space : str
        Where :meth:`logpdf` lives.

    Notes
    -----
    :meth:`logpdf` is :math:`t^T\Omega t / t^T t + \log\mathcal N(\theta;\mu_p,\Sigma_p)`,
    unnormalised, w.r.t. Lebesgue measure on :math:`\mathbb R^m`; its normaliser is
    :meth:`log_normalizer`.
    """

    space = "R^m (theta), Lebesgue measure; unnormalised (see log_normalizer)"

    def __init__(self, Omega: ArrayLike, prior: Normal, *, noise_var: float, n_samples: int = 0):
        Om = -_validate.as_psd_matrix(-_validate.as_symmetric_matrix(Omega, "Omega"), "-Omega")
        if not isinstance(prior, Normal):
            raise TypeError(f"`prior` must be a Normal; got {type(prior).__name__}")
        if prior.dim != Om.shape[0] - 1:
            raise ValueError(
                f"`prior` must have dim m = {Om.shape[0] - 1} to match the data; got {prior.dim}"
            )
        self._Omega = Om
        self._prior = prior
        self._s2 = _noise_var(noise_var)
        self._n = int(n_samples)
        self._m = prior.dim

    @classmethod
    def from_data(
        cls, D: ArrayLike, noise_var: float, prior_mean: ArrayLike, prior_cov: ArrayLike
    ) -> NormalPriorTLSPosterior:
        """Posterior from data and a normal prior.

        Parameters
        ----------
        D : array_like, shape (N, m + 1)
            Data rows, output last.
        noise_var : float
            Variance :math:`s^2 > 0` of the noise on every column.
        prior_mean : array_like, shape (m,)
            Prior mean.
        prior_cov : array_like, shape (m, m)
            Prior covariance, symmetric positive definite.

        Returns
        -------
        NormalPriorTLSPosterior
            The posterior.

        Raises
        ------
        ValueError
            For bad data, a non-positive noise variance, a prior covariance that is not
            positive definite, or an ``m`` mismatch between prior and data.
        """
        s2 = _noise_var(noise_var)
        Om = _data_matrix(D, s2)
        prior = Normal(prior_mean, prior_cov)
        return cls(Om, prior, noise_var=s2, n_samples=np.shape(D)[0])

    def update(self, D_new: ArrayLike, *, forgetting: float = 1.0) -> NormalPriorTLSPosterior:
        r"""Add rows: :math:`\Omega \leftarrow \lambda\Omega - D^T D/(2s^2)` (prior kept).

        Parameters
        ----------
        D_new : array_like, shape (M, m + 1) or (m + 1,)
            New rows.
        forgetting : float, optional
            Forgetting factor in (0, 1] on the data term.

        Returns
        -------
        NormalPriorTLSPosterior
            A new posterior.
        """
        Om, k = _forgotten(self._Omega, D_new, self._s2, forgetting)
        return type(self)(Om, self._prior, noise_var=self._s2, n_samples=self._n + k)

    @property
    def dim(self) -> int:
        """Number of parameters ``m``."""
        return self._m

    @property
    def Omega(self) -> np.ndarray:  # noqa: N802
        r"""Data matrix :math:`\Omega`."""
        return self._Omega.copy()

    @property
    def prior(self) -> Normal:
        """The normal prior."""
        return self._prior

    @property
    def noise_var(self) -> float:
        """Noise variance :math:`s^2`."""
        return self._s2

    def __repr__(self) -> str:
        return f"NormalPriorTLSPosterior(m={self._m}, n_samples={self._n})"

    # ------------------------------------------------------------------ density
    def logpdf(self, theta: ArrayLike) -> np.ndarray | float:
        r"""Unnormalised log density (Lebesgue measure on R^m), eq. (5.19).

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors.

        Returns
        -------
        float or numpy.ndarray, shape (...)
            :math:`t^T\Omega t/t^T t + \log\mathcal N(\theta; \mu_p, \Sigma_p)`.
        """
        th = _as_theta(theta, self._m)
        (f,) = _rayleigh(th, self._Omega, 0)
        return _out(f + self._prior.logpdf(th))

    def _derivs(self, theta: np.ndarray):
        f, g, h = _rayleigh(theta, self._Omega, 2)
        prior = self._prior
        return f + prior.logpdf(theta), g + prior.grad_logpdf(theta), h - prior.precision

    def map(self) -> np.ndarray:
        r"""MAP by Levenberg-Marquardt damped Newton (thesis Algorithm 8 inner loop).

        Returns
        -------
        numpy.ndarray, shape (m,)
            The maximiser of :meth:`logpdf`, best of starts at the prior mean and (when
            it exists) the TLS solution.

        Notes
        -----
        Damping as thesis Tab. 6.1: :math:`\lambda \in [10^{-10}, 10^{10}]`,
        :math:`\lambda_0 = 10^{-10}`, :math:`\iota = 2`; analytic gradient and Hessian.
        """
        return self._map

    @functools.cached_property
    def _map(self) -> np.ndarray:
        def fun(x):
            v, g, h = self._derivs(x)
            return float(v), g, h

        starts = [self._prior.mean]
        eig, vec = np.linalg.eigh(self._Omega)
        if abs(vec[-1, -1]) > _tls.EXISTENCE_TOL:
            starts.append(-vec[:-1, -1] / vec[-1, -1])
        results = [_linalg.damped_newton(fun, x0) for x0 in starts]
        best = max(results, key=lambda r: r.value)
        return best.x

    def laplace(self) -> Normal:
        r"""Laplace approximation (Lemma 6, corrected): precision :math:`-\nabla^2\log p`.

        Returns
        -------
        Normal
            :math:`\mathcal N(\hat\theta, (-\nabla^2 f(\hat\theta) + \Sigma_p^{-1})^{-1})`.
        """
        mu = self.map()
        _, _, h = self._derivs(mu)
        return Normal.from_precision(mu, -h)

    # ------------------------------------------------------------------ normaliser
    def log_normalizer(
        self,
        *,
        method: str = "auto",
        size: int = 100_000,
        rng: np.random.Generator | int | None = None,
        return_se: bool = False,
    ) -> float | tuple[float, float]:
        r"""Log of :math:`Z = \int \exp(\text{logpdf}(\theta))\,d\theta`.

        Parameters
        ----------
        method : {"auto", "quadrature", "importance"}, optional
            ``"quadrature"`` (m <= 2; composite Gauss-Legendre rule in coordinates
            whitened by the Laplace fit, out to 60 of its standard deviations; relative
            error about 1e-12, see :mod:`bingham_bayes._quadrature`);
            ``"importance"`` (any m: importance sampling from a multivariate Student-t
            with 5 degrees of freedom centred on the Laplace fit, covariance inflated
            by 1.5); ``"auto"`` picks quadrature for m <= 2.
        size : int, optional
            Importance-sampling draws.
        rng : numpy.random.Generator or int, optional
            For importance sampling.
        return_se : bool, optional
            Also return the standard error (the quadrature's error estimate, or the
            delta-method Monte Carlo SE).

        Returns
        -------
        float or (float, float)
            :math:`\log Z` (and its standard error).

        Raises
        ------
        ValueError
            For an unknown method, or quadrature with m > 2.
        """
        if method == "auto":
            method = "quadrature" if self._m <= 2 else "importance"
        if method == "quadrature":
            val, err = self._log_z_quadrature()
        elif method == "importance":
            val, err = self._log_z_importance(int(size), np.random.default_rng(rng))
        else:
            raise ValueError(
                f"`method` must be 'auto', 'quadrature' or 'importance'; got {method!r}"
            )
        return (val, err) if return_se else val

    def _log_z_quadrature(self) -> tuple[float, float]:
        if self._m > 2:
            raise ValueError(f"quadrature is available for m <= 2; here m = {self._m}")
        lap = self.laplace()
        ref = float(self.logpdf(lap.mean))
        val, err = _quadrature.integrate_peaked(
            lambda x: np.exp(self.logpdf(x) - ref), lap.mean, lap.cov
        )
        return ref + math.log(val), err / val

    def _log_z_importance(self, size: int, rng: np.random.Generator) -> tuple[float, float]:
        if size < 2:
            raise ValueError(f"`size` must be at least 2; got {size}")
        lap = self.laplace()
        df = 5.0
        scale = 1.5 * lap.cov
        L = np.linalg.cholesky(scale)
        z = rng.standard_normal((size, self._m))
        w = rng.chisquare(df, size) / df
        x = lap.mean + (z @ L.T) / np.sqrt(w)[:, None]
        logq = _mvt_logpdf(x, lap.mean, scale, df)
        lw = self.logpdf(x) - logq
        top = float(np.max(lw))
        ew = np.exp(lw - top)
        mean = float(ew.mean())
        se = float(ew.std(ddof=1) / (math.sqrt(size) * mean))
        return top + math.log(mean), se

    # ------------------------------------------------------------------ variational
    def vb(self, *, method: str = "auto", tol: float = 1e-9, size: int = 4096, rng=None) -> Normal:
        r"""Fixed-form Gaussian variational approximation minimising :math:`KL(q\|p)`.

        Parameters
        ----------
        method : {"auto", "closed-form", "cubature", "mc"}, optional
            ``"closed-form"`` (m = 1): the Faddeeva-function ELBO (thesis eq. 5.33,
            re-derived in :mod:`bingham_bayes.approx.vb1d`) with its analytic gradient.
            ``"cubature"``: Gauss-Hermite tensor cubature of :math:`E_q[f]` (m <= 4),
            torch autograd gradient, L-BFGS over the mean and a log-diagonal Cholesky
            factor. ``"mc"``: the same with ``size`` fixed reparameterised Monte Carlo
            draws (common random numbers). ``"auto"``: closed form for m = 1,
            cubature for m <= 4, else Monte Carlo.
        tol : float, optional
            Gradient tolerance of the optimiser.
        size : int, optional
            Monte Carlo draws for ``"mc"``.
        rng : numpy.random.Generator or int, optional
            For ``"mc"``.

        Returns
        -------
        Normal
            The variational approximation :math:`q`.

        Warns
        -----
        VBConvergenceWarning
            If the optimiser stops before the tolerance (the message gives the reached
            gradient norm).
        """
        if method == "auto":
            method = "closed-form" if self._m == 1 else ("cubature" if self._m <= 4 else "mc")
        if method == "closed-form":
            if self._m != 1:
                raise ValueError(f"the closed-form VB needs m = 1; here m = {self._m}")
            from ..approx import vb1d

            mu, sd = vb1d.fit_vb_1d(
                S=-2.0 * self._s2 * self._Omega,
                noise_var=self._s2,
                prior_mean=float(self._prior.mean[0]),
                prior_var=float(self._prior.cov[0, 0]),
                gtol=tol,
            )
            return Normal([mu], [[sd * sd]])
        if method not in ("cubature", "mc"):
            raise ValueError(
                f"`method` must be 'auto', 'closed-form', 'cubature' or 'mc'; got {method!r}"
            )
        return _gaussian_vb(self, method=method, tol=tol, size=size, rng=rng)


def _mvt_logpdf(x: np.ndarray, mean: np.ndarray, scale: np.ndarray, df: float) -> np.ndarray:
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


def _gaussian_vb(post: NormalPriorTLSPosterior, *, method, tol, size, rng) -> Normal:
    """Gaussian VB for m >= 1 with torch autograd (cubature or fixed MC draws)."""
    import torch

    m = post.dim
    if method == "cubature":
        k = {1: 40, 2: 24, 3: 14, 4: 10}.get(m)
        if k is None:
            raise ValueError(f"cubature VB is available for m <= 4; here m = {m}")
        x1, w1 = np.polynomial.hermite_e.hermegauss(k)  # weight exp(-u^2/2)
        w1 = w1 / w1.sum()
        grids = np.meshgrid(*([x1] * m), indexing="ij")
        u = np.stack([g.ravel() for g in grids], axis=1)
        w = np.prod(np.meshgrid(*([w1] * m), indexing="ij"), axis=0).ravel()
    else:
        u = np.random.default_rng(rng).standard_normal((int(size), m))
        w = np.full(u.shape[0], 1.0 / u.shape[0])
    U = torch.as_tensor(u, dtype=torch.float64)
    W = torch.as_tensor(w, dtype=torch.float64)
    Om = torch.as_tensor(post.Omega, dtype=torch.float64)
    mu_p = torch.as_tensor(post.prior.mean, dtype=torch.float64)
    P = torch.as_tensor(post.prior.precision, dtype=torch.float64)
    lap = post.laplace()
    L0 = np.linalg.cholesky(lap.cov)
    tril = np.tril_indices(m)
    x0 = np.concatenate([lap.mean, _pack_chol(L0, tril)])

    def neg_elbo(x: np.ndarray):
        xt = torch.tensor(x, dtype=torch.float64, requires_grad=True)
        mu = xt[:m]
        L = torch.zeros((m, m), dtype=torch.float64)
        L = L.index_put((torch.as_tensor(tril[0]), torch.as_tensor(tril[1])), xt[m:])
        diag = torch.exp(torch.diagonal(L))
        L = torch.tril(L, -1) + torch.diag(diag)
        th = mu + U @ L.T
        t = torch.cat([th, -torch.ones((th.shape[0], 1), dtype=torch.float64)], dim=1)
        f = torch.einsum("ni,ij,nj->n", t, Om, t) / torch.einsum("ni,ni->n", t, t)
        e_f = torch.sum(W * f)
        cov = L @ L.T
        r = mu - mu_p
        e_prior = -0.5 * (torch.trace(P @ cov) + r @ P @ r)  # constants dropped
        entropy = torch.sum(torch.log(diag))
        val = -(e_f + e_prior + entropy)
        val.backward()
        return float(val.detach()), xt.grad.numpy().copy()

    # Tiny tensors: torch's intra-op threads only add overhead (measured ~30x slower on a
    # busy 2-core machine), so evaluate on one thread and restore the setting after.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        res = optimize.minimize(neg_elbo, x0, jac=True, method="L-BFGS-B", options={"gtol": tol})
    finally:
        torch.set_num_threads(threads)
    gnorm = float(np.max(np.abs(res.jac)))
    if not res.success and gnorm > tol:
        warnings.warn(
            f"Gaussian VB did not converge: gradient max-norm {gnorm:.3g} > tol {tol:g} "
            f"({res.message})",
            VBConvergenceWarning,
            stacklevel=3,
        )
    mu = res.x[:m]
    L = _unpack_chol(res.x[m:], m, tril)
    return Normal(mu, L @ L.T)


def _pack_chol(L: np.ndarray, tril) -> np.ndarray:
    Lc = L.copy()
    np.fill_diagonal(Lc, np.log(np.diag(L)))
    return Lc[tril]


def _unpack_chol(p: np.ndarray, m: int, tril) -> np.ndarray:
    L = np.zeros((m, m))
    L[tril] = p
    np.fill_diagonal(L, np.exp(np.diag(L)))
    return L
