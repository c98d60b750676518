r"""The B-TLS posterior with a normal prior on :math:`\theta` (thesis eq. 5.19).

With noise of variance :math:`s^2` on every column of ``D`` and a prior
:math:`\mathcal N(\mu_p, \Sigma_p)` on :math:`\theta`, the posterior density on
:math:`\mathbb R^m` (Lebesgue measure) is

.. math:: p(\theta \mid D) = \frac{1}{Z}
          \exp\Big(\frac{t^T\Omega t}{t^T t}\Big)\,\mathcal N(\theta; \mu_p, \Sigma_p),
          \qquad \Omega = -\frac{D^T D}{2 s^2},\ t = [\theta; -1],

proper because the likelihood factor is bounded. :math:`Z` has no closed form: it is
computed by quadrature for m <= 2 (relative error about 1e-12) and estimated by
importance sampling above (with its standard error).
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize

from .. import _linalg, _validate
from .. import tls as _tls
from . import _btls_common as _c
from . import _dask, _eiv, _fit_check, _interface
from ._exact import ExactQuadrature
from ._vb1d import VBConvergenceWarning
from .normal import Normal

__all__ = ["NormalPriorTLSPosterior", "VBConvergenceWarning"]


class NormalPriorTLSPosterior(ExactQuadrature):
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
    :meth:`log_kernel` is :math:`t^T\Omega t / t^T t + \log\mathcal N(\theta;\mu_p,
    \Sigma_p)`, unnormalised, w.r.t. Lebesgue measure on :math:`\mathbb R^m`; its log
    normaliser is :meth:`log_normalizer` and :meth:`logpdf` is the normalised density
    (m <= 2).

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import Normal, NormalPriorTLSPosterior
    >>> rng = np.random.default_rng(1)
    >>> x = rng.standard_normal(50)
    >>> D = np.column_stack([x, 1.8 * x]) + np.sqrt(0.5) * rng.standard_normal((50, 2))
    >>> post = NormalPriorTLSPosterior.from_data(D, 0.5, prior=Normal([5.0], [[100.0]]))
    >>> lo, hi = post.interval(0.95)            # calibrated: the EIV interval (the default)
    >>> draws = post.sample((1000,), rng=0)     # exact, by inverse CDF (m = 1)
    >>> draws.shape
    (1000, 1)
    """

    space = "R^m (theta), Lebesgue measure; normalised by quadrature (m <= 2)"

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
        self._s2 = _c.noise_var(noise_var)
        self._n = int(n_samples)
        if self._n < 0:
            raise ValueError(f"`n_samples` must be non-negative; got {n_samples!r}")
        self._m = prior.dim

    @classmethod
    def from_data(
        cls,
        D: ArrayLike,
        noise_var: float,
        prior_mean: ArrayLike | None = None,
        prior_cov: ArrayLike | None = None,
        *,
        prior: Normal | None = None,
        intercept: bool = False,
        noise_scale: str = "known",
        scale_prior: object = "jeffreys",
    ) -> NormalPriorTLSPosterior:
        """Posterior from data and a normal prior.

        Parameters
        ----------
        D : array_like, shape (N, m + 1)
            Data rows, output last; any number of rows, none included (the prior is
            proper). A constant regressor column (e.g. of ones) is refused: B-TLS would
            treat it as noisy and bias the fit (see ``intercept``).
        noise_var : float
            Variance :math:`s^2 > 0` of the noise on every column (a scalar).
        prior_mean : array_like, shape (m,), optional
            Prior mean (with ``prior_cov``; or pass ``prior``).
        prior_cov : array_like, shape (m, m), optional
            Prior covariance, symmetric positive definite.
        prior : Normal, optional
            The prior as a ``Normal`` (instead of ``prior_mean`` and ``prior_cov``).
        intercept : bool, optional
            ``True`` is refused with a ``ValueError``: the noise of this family is
            :math:`s^2 I` on every column, so an exact (noise-free) column of ones does
            not fit it. Use ``BGTLSPosterior.from_data(D, s2 * np.eye(m + 1),
            prior=Normal(...), intercept=True)``.
        noise_scale : {"known", "unknown"}, optional
            ``"unknown"``: the noise variance is ``c * noise_var`` with ``c`` unknown and
            integrated out; returns an
            :class:`~bingham_bayes.distributions.noise_scale.UnknownScalePosterior`
            (``scale_posterior()`` is the posterior of ``c``).
        scale_prior : "jeffreys" or InverseGamma, optional
            Prior of ``c`` with ``noise_scale="unknown"``: Jeffreys' ``1/c`` (improper;
            needs more rows than parameters) or a proper
            :class:`~bingham_bayes.distributions.inverse_gamma.InverseGamma`.

        Returns
        -------
        NormalPriorTLSPosterior
            The posterior (an ``UnknownScalePosterior`` with ``noise_scale="unknown"``).

        Raises
        ------
        ValueError
            For bad data, a constant regressor column, a ``noise_var`` that is not a
            positive scalar, a prior covariance that is not positive definite, an ``m``
            mismatch between prior and data, or ``intercept=True``.
        TypeError
            If the prior is given twice or not at all, or ``prior`` is not a Normal.
        """
        from . import noise_scale as _ns

        _ns.check_option(noise_scale, scale_prior)
        if _validate.as_bool(intercept, "intercept"):
            _c.refuse_intercept("NormalPriorTLSPosterior")
        if prior is not None:
            if prior_mean is not None or prior_cov is not None:
                raise TypeError("pass either `prior` or `prior_mean` and `prior_cov`, not both")
            if not isinstance(prior, Normal):
                raise TypeError(f"`prior` must be a Normal; got {type(prior).__name__}")
        elif prior_mean is None or prior_cov is None:
            raise TypeError(
                "a normal prior is required: pass prior=Normal(mean, cov) (or `prior_mean` "
                "and `prior_cov`)"
            )
        else:
            try:
                prior = Normal(prior_mean, prior_cov)
            except ValueError as exc:  # name the arguments as the caller wrote them
                msg = str(exc).replace("`cov`", "`prior_cov`").replace("`mean`", "`prior_mean`")
                raise ValueError(msg) from None
        s2 = _c.noise_var(noise_var)
        if _dask.is_dask_array(D):  # [dask] one pass over the chunks (_dask.py)
            Om, N = _dask.data_matrix(D, s2, "NormalPriorTLSPosterior", min_rows=0)
        else:
            Om, N = _c.data_matrix(D, s2, "NormalPriorTLSPosterior", min_rows=0)
        out = cls(Om, prior, noise_var=s2, n_samples=N)
        if noise_scale == "unknown":
            return _ns.UnknownScalePosterior(out, scale_prior=scale_prior)
        return out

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
        Om, k = _c.forgotten(self._Omega, D_new, self._s2, forgetting)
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

    @property
    def n_samples(self) -> int:
        """Number of data rows absorbed."""
        return self._n

    @property
    def is_proper(self) -> bool:
        """Always True: the likelihood factor is bounded and the prior proper."""
        return True

    def __repr__(self) -> str:
        return f"NormalPriorTLSPosterior(m={self._m}, n_samples={self._n})"

    # ------------------------------------------------------------------ density
    def log_kernel(self, theta: ArrayLike) -> np.ndarray | float:
        r"""Unnormalised log density (Lebesgue measure on R^m), eq. (5.19).

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors (for m = 1 a scalar or shape ``(n,)`` is accepted).

        Returns
        -------
        float or numpy.ndarray, shape (...)
            :math:`t^T\Omega t/t^T t + \log\mathcal N(\theta; \mu_p, \Sigma_p)`.
        """
        th = _c.as_theta(theta, self._m)
        (f,) = _c.rayleigh(th, self._Omega, 0)
        return _c.out(f + self._prior.logpdf(th))

    @functools.cached_property
    def _log_z_quad(self) -> tuple[float, float]:
        if self._m > 2:
            raise ValueError(f"quadrature is available for m <= 2; here m = {self._m}")
        return self._quadrature_log_z()

    @property
    def _log_z_exact(self) -> float:
        return self._log_z_quad[0]

    def logpdf(self, theta: ArrayLike) -> np.ndarray | float:
        r"""Normalised log density (Lebesgue measure on R^m), m <= 2.

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors.

        Returns
        -------
        float or numpy.ndarray, shape (...)
            ``log_kernel(theta) - log_normalizer()``, the normaliser by quadrature
            (relative error about 1e-12), computed once.

        Raises
        ------
        NotImplementedError
            For m > 2, where the normaliser is only estimated (importance sampling):
            use :meth:`log_kernel`, and :meth:`log_normalizer` with
            ``return_se=True`` for the estimate and its standard error.
        """
        if self._m > 2:
            raise NotImplementedError(
                f"the normaliser of this posterior is known by quadrature for m <= 2 only "
                f"(m = {self._m}); for m > 2 it is an importance-sampling estimate: use "
                "log_kernel(theta), and log_normalizer(method='importance', rng=..., "
                "return_se=True) for the estimate and its standard error"
            )
        return _c.out(np.asarray(self.log_kernel(theta)) - self._log_z_exact)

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

    def _derivs(self, theta: np.ndarray):
        f, g, h = _c.rayleigh(theta, self._Omega, 2)
        prior = self._prior
        return f + prior.logpdf(theta), g + prior.grad_logpdf(theta), h - prior.precision

    def map(self) -> np.ndarray:
        r"""MAP by Levenberg-Marquardt damped Newton (thesis Algorithm 8 inner loop).

        Returns
        -------
        numpy.ndarray, shape (m,)
            The maximiser of :meth:`log_kernel`, best of starts at the prior mean and
            (when it exists) the TLS solution.

        Notes
        -----
        Damping as thesis Tab. 6.1: :math:`\lambda \in [10^{-10}, 10^{10}]`,
        :math:`\lambda_0 = 10^{-10}`, :math:`\iota = 2`; analytic gradient and Hessian.

        Warns
        -----
        NoiseModelWarning
            On the first :meth:`map` or :meth:`interval`, when :meth:`fit_check` rejects
            the noise model (p-value below 1e-3 in either tail).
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
        r"""Is the noise variance consistent with the data? (scipy.odr's ``res_var``).

        Parameters
        ----------
        null : {"auto", "chi2", "bootstrap"}, optional
            Law of the statistic under the model: ``"chi2"``, :math:`\chi^2_{N-m}`
            (asymptotic); ``"bootstrap"``, a scaled chi-square matched to a parametric
            bootstrap of the fitted model (calibrated at small N and low reliability);
            ``"auto"`` (default): the bootstrap for ``N - m < 100``, else ``"chi2"``.
        size : int, optional
            Bootstrap replicates (default 400).
        rng : numpy.random.Generator or int, optional
            For the bootstrap; ``None`` is a fixed seed (deterministic result).

        Returns
        -------
        FitCheck
            ``statistic`` :math:`\sum_i r_i^2/(s^2 t^T t)` at the TLS estimate (the
            flat-prior MAP; the prior is left out), ``dof`` ``N - m``, ``res_var``, the
            two-sided ``pvalue`` (and both tails) and the ``null`` used.

        Raises
        ------
        ValueError
            With no more rows than parameters.

        Notes
        -----
        The first :meth:`map` or :meth:`interval` warns with
        :class:`~bingham_bayes.NoiseModelWarning` when the p-value is below 1e-3. After
        ``update(..., forgetting < 1)`` the statistic is not chi-square: do not use it.
        Measured by ``python benchmarks/bench_noise_model.py`` (1000 data sets per cell,
        m = 1): p-values uniform (KS p 0.34-0.98) at N = 500 (reliability 0.5, 0.9) and
        N = 10 (0.9, bootstrap); false-alarm rate of the warning 0-0.002.
        """
        return _fit_check.fit_check(self, null=null, size=size, rng=rng)

    @functools.cached_property
    def _map(self) -> np.ndarray:
        def fun(x):
            v, g, h = self._derivs(x)
            return float(v), g, h

        starts = [self._prior.mean]
        eig, vec = np.linalg.eigh(self._Omega)
        if abs(vec[-1, -1]) > _tls.EXISTENCE_TOL and np.any(self._Omega):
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
        return self._laplace

    @functools.cached_property
    def _laplace(self) -> Normal:
        mu = self._map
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
        r"""Log of :math:`Z = \int \exp(\text{log\_kernel}(\theta))\,d\theta`.

        Parameters
        ----------
        method : {"auto", "quadrature", "importance"}, optional
            ``"quadrature"`` (m <= 2; composite Gauss-Legendre rules guided by the
            Laplace fit out to 60 of its standard deviations and, beyond, by the prior,
            whose tails the posterior's are; relative error about 1e-12);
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
            val, err = self._log_z_quad
        elif method == "importance":
            val, err = _c.log_z_importance(
                self.log_kernel, self.laplace(), int(size), _validate.as_rng(rng)
            )
        else:
            raise ValueError(
                f"`method` must be 'auto', 'quadrature' or 'importance'; got {method!r}"
            )
        return (val, err) if return_se else val

    # ------------------------------------------------------------------ sampling
    def sample(
        self,
        shape: int | tuple[int, ...] = (),
        *,
        rng: np.random.Generator | int | None = None,
    ) -> np.ndarray:
        r"""Exact i.i.d. draws (m = 1): inverse CDF on the exact quadrature.

        Parameters
        ----------
        shape : int or tuple of int, optional
            Sample shape; the result has shape ``shape + (m,)``.
        rng : numpy.random.Generator or int, optional
            Random generator or seed.

        Returns
        -------
        numpy.ndarray, shape ``shape + (1,)``
            Draws :math:`F^{-1}(u)`, :math:`u \sim U(0, 1)`, with the CDF :math:`F` by
            composite Gauss-Legendre quadrature of :meth:`log_kernel` (panels guided by
            the Laplace fit out to 60 of its sd, and beyond by the prior) and Newton's
            method on it: exact to round-off (about 1e-12 in :math:`F`).

        Raises
        ------
        NotImplementedError
            For m > 1 (no exact sampler): run MCMC, e.g.
            ``samplers.run(post.log_kernel, post.map(), kernel=...)`` or
            ``compare(post, methods=("mcmc",))``.
        """
        shape = _validate.as_shape(shape)
        if self._m != 1:
            raise NotImplementedError(
                f"no exact sampler for the normal-prior TLS posterior with m = {self._m} "
                "(only m = 1, by inverse CDF): run MCMC on log_kernel with samplers.run, "
                "e.g. samplers.run(post.log_kernel, post.map(), "
                "kernel=samplers.independence.kernel(lap.mean, 1.5 * lap.cov, df=4)) "
                "with lap = post.laplace(), or compare(post, methods=('mcmc',))"
            )
        rng = _validate.as_rng(rng)
        n = math.prod(shape)
        return self._exact1d.sample(n, rng).reshape(shape + (1,))

    # ------------------------------------------------------------------ intervals
    def _interval_vb(self, confidence, *, kind, size, rng):
        return self.vb().interval(confidence)

    #: interval methods: name -> implementation ``f(self, confidence, *, kind, size, rng)``
    _EIV_NOISE = "isotropic"  # the noise model of its EIV covariance (_eiv.py)
    _FAMILY = "normal_prior_tls"  # how _fit_check / noise_scale (below it) tell the class
    _INTERVALS = {
        "eiv": _eiv.interval_eiv,
        "quadrature": ExactQuadrature._interval_quadrature,
        "sample": ExactQuadrature._interval_sample,
        "mcmc": ExactQuadrature._interval_mcmc,
        "laplace": ExactQuadrature._interval_laplace,
        "vb": _interval_vb,
    }

    def _default_interval_method(self) -> str:
        return "eiv"

    def _interval_fallback(self) -> str:
        """Name the method of the default interval where the EIV covariance does not exist."""
        return "quadrature" if self._m <= 2 else "mcmc"

    def _interval_reason(self, method: str) -> str:
        if method == "quadrature" and self._m > 2:
            return f"the exact quadrature is implemented for m <= 2 (m = {self._m})"
        if method == "sample" and self._m != 1:
            return f"exact sampling is implemented for m = 1 (m = {self._m})"
        return ""

    @property
    def interval_methods(self) -> tuple[str, ...]:
        """Names accepted by :meth:`interval`'s ``method`` for this posterior."""
        return _interface.available_interval_methods(self)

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
        method : {None, "eiv", "quadrature", "sample", "mcmc", "laplace", "vb"}, optional
            ``"eiv"`` (the default): the normal quantiles of
            :func:`~bingham_bayes.approx.eiv.eiv_normal` -- the errors-in-variables
            sandwich of the likelihood (Fuller's covariance for noise :math:`s^2 I`),
            curvature-adjusted and fused with the prior (its mean one Newton step from
            the MAP), which adds the uncertainty of the hidden true regressors that the
            curvature misses. ``"quadrature"`` (m <= 2): exact marginal quantiles of this
            posterior by Gauss-Legendre quadrature (the other coordinate integrated out
            for m = 2) and Newton on the CDF, to round-off. ``"sample"`` (m = 1): from
            ``size`` exact draws of :meth:`sample`. ``"mcmc"``: from ``size`` draws
            (default 20,000, four chains) of a vectorised independence Metropolis
            sampler (:func:`samplers.run`, Student-t proposal on the Laplace fit).
            ``"laplace"``, ``"vb"``: the normal quantiles of :meth:`laplace` /
            :meth:`vb`. Where the EIV covariance does not exist (the likelihood's
            curvature at the MAP is not positive definite: a prior that pulls the MAP
            off the likelihood's maximum; 26 of 400 data sets at reliability 0.3,
            N = 50, theta drawn from the prior) the default warns with
            :class:`~bingham_bayes.approx.eiv.EIVFallbackWarning` and returns the exact
            quantiles (``"quadrature"`` for m <= 2, else ``"mcmc"`` with ``size`` and
            ``rng``); a named ``method="eiv"`` raises
            :class:`~bingham_bayes.approx.eiv.EIVUnavailableError` instead.
        kind : {"equal-tailed", "hdi"}, optional
            Central quantiles, or the highest-density interval of each marginal (the
            same for the normal methods).
        size : int, optional
            Draws for ``"sample"`` (default 200,000) and ``"mcmc"`` (20,000).
        rng : numpy.random.Generator or int, optional
            For ``"sample"`` and ``"mcmc"``.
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
            does not apply to this m.
        EIVUnavailableError
            For ``method="eiv"`` where the EIV covariance does not exist.

        Warns
        -----
        EIVFallbackWarning
            When the default falls back to the exact quantiles.
        NoiseModelWarning
            On the first :meth:`map` or :meth:`interval`, when :meth:`fit_check` rejects
            the noise model (p-value below 1e-3 in either tail).

        Notes
        -----
        Where each method can be trusted, as frequentist coverage of the nominal 95 %
        interval at a fixed truth under a weak prior, with median sd / rms error (1 when
        right); ``noise_var`` is the measurement noise. ``python
        benchmarks/bench_interval_coverage.py`` (binomial SE 0.013 with 300 data sets,
        0.011 with 400, 0.022 with 100):

        * ``"eiv"`` (the default): m = 1, theta = 1.8, prior N(5, 100), regressors
          drawn independently of theta: 0.930 (N = 20, reliability 2/3), 0.943 (N = 500,
          reliability 1/2; sd / rms error 0.97), 0.950 (reliability 0.99); m = 2, prior
          N(0, 10^2 I), N = 500: 0.958, 0.968 (0.97, 1.01) at reliability 1/2, 0.940,
          0.960 at 0.9. Over the calibration map (``python -m papers.thesis
          calibration``; reliability 0.3-0.9, N = 50-2000) 0.91-0.98. With a proper
          prior N(theta_0, 0.5^2 I) and theta drawn from it (reliability 0.3, N = 50)
          the default (fallbacks included) covers 0.912, 0.890: the small-N,
          low-reliability limit.
        * ``"quadrature"`` / ``"sample"`` / ``"mcmc"``, the exact posterior: trustworthy
          at high reliability (0.947 at 0.99, m = 1; 0.950, 0.950 at 0.9, m = 2, 100
          data sets); too narrow where the regressors are noisy, since the B-TLS
          likelihood is a profile over them: 0.883 (N = 20, reliability 2/3), 0.910
          (N = 500, reliability 1/2), 0.890, 0.880 (m = 2, reliability 1/2; sd / rms
          error 0.70, 0.71). It is the exact Bayesian answer for isotropic true rows
          with the inflated ``noise_var`` of
          :class:`~bingham_bayes.approx.sbc.EIVModel` (0.997 at N = 20, where the prior
          still counts, 0.953 at N = 200; ``"eiv"`` there 0.953, 0.957).
        * ``"laplace"`` and ``"vb"``: as narrow as the exact posterior where the
          regressors are noisy: Laplace 0.910, 0.913 (m = 1, as above), 0.912, 0.877
          (m = 2, reliability 1/2); VB 0.890, 0.910 and 0.900, 0.880 (100 data sets).
          With the truth drawn from the prior at reliability 0.3, N = 50, Laplace
          covers 0.843, 0.797.

        None of these priors is deliberately wrong; a coverage under a misplaced prior
        is a property of that prior.
        """
        _fit_check.warn_once(self)
        return _interface.dispatch_interval(
            self, confidence, method, prob=prob, kind=kind, size=size, rng=rng
        )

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
            from . import _vb1d as vb1d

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
        u = _validate.as_rng(rng).standard_normal((int(size), m))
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
