r"""The Bayesian TLS posterior with a Bingham prior (thesis chapter 5, eqs. 5.13-5.18).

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

The normal-prior posterior (eq. 5.19) is
:class:`~bingham_bayes.distributions.normal_prior_tls.NormalPriorTLSPosterior`
(importable from here as well).
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
from numpy.typing import ArrayLike

from .. import _linalg, _validate
from .. import tls as _tls
from . import _btls_common as _c
from . import _dask, _eiv, _fit_check, _interface
from ._marginals import Quadrature1D
from ._vb1d import VBConvergenceWarning
from .bingham import Bingham
from .normal import Normal
from .normal_prior_tls import NormalPriorTLSPosterior

__all__ = ["BTLSPosterior", "NormalPriorTLSPosterior", "VBConvergenceWarning"]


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
    prior : array_like of shape (m + 1, m + 1) or Bingham, optional
        The prior matrix :math:`\Phi_p` already contained in ``Omega`` (recorded as
        :attr:`prior`; not added again).

    Attributes
    ----------
    space : str
        Where :meth:`logpdf` lives.

    Notes
    -----
    Use :meth:`from_data`. :attr:`direction` is the exact posterior of
    :math:`v = t/|t|` on the sphere; :meth:`logpdf` is the exactly normalised density
    of :math:`\theta` it induces (module docstring). Its tails are Cauchy-like,
    :math:`p(\theta) \sim |\theta|^{-(m+1)}`: :math:`\theta` has no mean.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import BTLSPosterior
    >>> rng = np.random.default_rng(0)
    >>> x = rng.standard_normal(200)
    >>> D = np.column_stack([x, 1.8 * x]) + 0.3 * rng.standard_normal((200, 2))
    >>> post = BTLSPosterior.from_data(D, 0.09)
    >>> lo, hi = post.interval(0.95)          # calibrated: the EIV interval (the default)
    >>> bool(lo[0] < post.map()[0] < hi[0])
    True
    >>> post.direction.dim                    # the direction: a Bingham on S^1
    2
    """

    space = "R^m (theta), Lebesgue measure; exactly normalised (induced from S^m)"

    def __init__(
        self,
        Omega: ArrayLike,
        *,
        noise_var: float,
        n_samples: int = 0,
        prior: ArrayLike | Bingham | None = None,
    ):
        Om = _validate.as_symmetric_matrix(Omega, "Omega", min_dim=2)
        self._Omega = Om
        self._s2 = _c.noise_var(noise_var)
        self._n = int(n_samples)
        if self._n < 0:
            raise ValueError(f"`n_samples` must be non-negative; got {n_samples!r}")
        self._m = Om.shape[0] - 1
        self._prior = None if prior is None else _as_prior_matrix(prior, Om.shape)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_data(
        cls,
        D: ArrayLike,
        noise_var: float,
        *,
        prior: ArrayLike | Bingham | None = None,
        intercept: bool = False,
        noise_scale: str = "known",
        scale_prior: object = "jeffreys",
    ) -> BTLSPosterior:
        r"""Posterior from data ``D`` with a Bingham prior matrix ``Phi_p`` (eq. 5.18).

        Parameters
        ----------
        D : array_like, shape (N, m + 1)
            Data rows, output last. A constant regressor column (e.g. of ones) is
            refused: B-TLS would treat it as noisy and bias the fit (see ``intercept``).
        noise_var : float
            Variance :math:`s^2 > 0` of the noise on every column (a scalar).
        prior : array_like of shape (m + 1, m + 1) or Bingham, optional
            Symmetric :math:`\Phi_p` (eq. 5.8), or a ``Bingham`` whose ``A`` it is;
            ``None`` is the uniform prior on the sphere (:math:`\Phi_p = 0`). A conjugate
            prior from past data ``D_p`` is :meth:`conjugate_prior` ``(D_p, noise_var)``.
        intercept : bool, optional
            ``True`` is refused with a ``ValueError``: the noise of this family is
            :math:`s^2 I` on every column, so an exact (noise-free) column of ones does
            not fit it. Use ``BGTLSPosterior.from_data(D, s2 * np.eye(m + 1),
            intercept=True)``.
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
        BTLSPosterior
            The posterior (an ``UnknownScalePosterior`` with ``noise_scale="unknown"``).

        Raises
        ------
        ValueError
            For non-finite or mis-shaped ``D``, a constant regressor column, a
            ``noise_var`` that is not a positive scalar, a ``prior`` of the wrong shape
            or not symmetric, or ``intercept=True``.
        """
        from . import noise_scale as _ns

        _ns.check_option(noise_scale, scale_prior)
        if _validate.as_bool(intercept, "intercept"):
            _c.refuse_intercept("BTLSPosterior")
        s2 = _c.noise_var(noise_var)
        if _dask.is_dask_array(D):  # [dask] one pass over the chunks (_dask.py)
            Om, N = _dask.data_matrix(D, s2, "BTLSPosterior")
        else:
            Om, N = _c.data_matrix(D, s2, "BTLSPosterior")
        phi = None
        if prior is not None:
            phi = _as_prior_matrix(prior, Om.shape)
            Om = Om + phi
        out = cls(Om, noise_var=s2, n_samples=N, prior=phi)
        if noise_scale == "unknown":
            return _ns.UnknownScalePosterior(out, scale_prior=scale_prior)
        return out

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
        s2 = _c.noise_var(noise_var)
        D = _tls._as_data(D_prior, name="D_prior")
        return -(D.T @ D) / (2.0 * s2)

    def update(self, D_new: ArrayLike, *, forgetting: float = 1.0) -> BTLSPosterior:
        r"""Recursive update (eq. 5.10): :math:`\Omega \leftarrow \lambda\Omega - D^T D/(2s^2)`.

        Parameters
        ----------
        D_new : array_like, shape (M, m + 1) or (m + 1,)
            New rows.
        forgetting : float, optional
            Forgetting factor :math:`\lambda \in (0, 1]` applied to the old information
            (the prior included).

        Returns
        -------
        BTLSPosterior
            A new posterior; ``self`` is unchanged.
        """
        Om, k = _c.forgotten(self._Omega, D_new, self._s2, forgetting)
        return type(self)(Om, noise_var=self._s2, n_samples=self._n + k, prior=self._prior)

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

    @property
    def prior(self) -> Bingham | None:
        r"""The Bingham prior :math:`\exp(v^T\Phi_p v)` given to :meth:`from_data`, or None.

        It is already part of :attr:`Omega` (and discounted with it by forgetting).
        """
        return None if self._prior is None else Bingham(self._prior)

    @property
    def is_proper(self) -> bool:
        """Always True: the density of theta is exactly normalised."""
        return True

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
        return f"BTLSPosterior(m={self._m}, n_samples={self._n})"

    # ------------------------------------------------------------------ density
    def log_kernel(self, theta: ArrayLike) -> np.ndarray | float:
        r"""Unnormalised log density of :math:`\theta` (Lebesgue measure on R^m).

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors (for m = 1 a scalar or shape ``(n,)`` is accepted).

        Returns
        -------
        float or numpy.ndarray, shape (...)
            :math:`t^T\Omega t/t^T t - \tfrac{m+1}{2}\log(1 + \theta^T\theta)`, i.e.
            ``logpdf(theta) + log_normalizer()``.
        """
        th = _c.as_theta(theta, self._m)
        (f,) = _c.rayleigh(th, self._Omega, 0)
        (j,) = _c.jacobian_terms(th, 0)
        return _c.out(f + j)

    def log_normalizer(
        self,
        *,
        method: str = "auto",
        size: int = 100_000,
        rng: np.random.Generator | int | None = None,
        return_se: bool = False,
    ) -> float | tuple[float, float]:
        r"""Log of :math:`\int \exp(\text{log\_kernel}(\theta))\,d\theta`, exactly.

        Parameters
        ----------
        method : {"auto", "exact"}, optional
            The Bingham normaliser: :math:`\log c(\Omega) - \log 2`.
        size, rng : optional
            Unused (the signature of the other posteriors).
        return_se : bool, optional
            Also return the error estimate (0: exact to round-off).

        Returns
        -------
        float or (float, float)
            The log normaliser (and 0).

        Raises
        ------
        ValueError
            For an unknown method.
        """
        if method not in ("auto", "exact"):
            raise ValueError(f"`method` must be 'auto' or 'exact'; got {method!r}")
        val = self.direction.log_normalizer() - math.log(2.0)
        return (val, 0.0) if return_se else val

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
        return _c.out(np.asarray(self.log_kernel(theta)) - self.log_normalizer())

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
        f, gf, hf = _c.rayleigh(theta, self._Omega, 2)
        j, gj, hj = _c.jacobian_terms(theta, 2)
        return f + j, gf + gj, hf + hj

    # ------------------------------------------------------------------ point estimates
    def map(self, *, jacobian: bool = False) -> np.ndarray:
        r"""Point estimate: the TLS solution (default) or the mode of the theta density.

        Parameters
        ----------
        jacobian : bool, optional
            ``False`` (default): the mode of :attr:`direction` mapped to :math:`\theta`
            (eq. 5.16), :math:`-v_{1:m}/v_{m+1}` for the axis :math:`v` of the largest
            eigenvalue of :math:`\Omega`; with a flat prior the TLS solution. ``True``:
            the maximiser of :meth:`logpdf`, which carries the Jacobian of
            :math:`\theta \mapsto v` (damped Newton from the TLS solution).

        Returns
        -------
        numpy.ndarray, shape (m,)
            The estimate.

        Raises
        ------
        bingham_bayes.tls.NoSolutionError
            If the last entry of the axis is 0 (no TLS solution).

        Warns
        -----
        bingham_bayes.tls.NonUniqueSolutionWarning
            If the largest eigenvalue of ``Omega`` is repeated.
        NoiseModelWarning
            On the first :meth:`map` or :meth:`interval`, when :meth:`fit_check` rejects
            the noise model (p-value below 1e-3 in either tail).
        """
        _fit_check.warn_once(self)
        if jacobian:
            return self._theta_mode.copy()
        return self._tls_map(stacklevel=3)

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

    def _tls_map(self, stacklevel: int = 4) -> np.ndarray:
        eig = np.linalg.eigvalsh(self._Omega)
        scale = max(float(np.max(np.abs(eig))), np.finfo(float).tiny)
        if eig[-1] - eig[-2] <= 1e-12 * scale:
            warnings.warn(
                "the largest eigenvalue of `Omega` is repeated: the MAP direction is not unique",
                _tls.NonUniqueSolutionWarning,
                stacklevel=stacklevel,
            )
        v = self.direction.mode
        if abs(v[-1]) <= _tls.EXISTENCE_TOL:
            raise _tls.NoSolutionError(
                "no TLS solution: the last entry of the posterior mode direction is 0 "
                f"({v[-1]:.3g})"
            )
        return -v[:-1] / v[-1]

    @functools.cached_property
    def _theta_mode(self) -> np.ndarray:
        def fun(x):
            v, g, h = self._logpdf_derivs(x)
            return float(v), g, h

        return _linalg.damped_newton(fun, self._tls_map(stacklevel=6)).x

    def mode(self) -> np.ndarray:
        """Return ``map(jacobian=True)``; deprecated (``mode`` is a property elsewhere).

        Returns
        -------
        numpy.ndarray, shape (m,)
            ``map(jacobian=True)``.
        """
        _interface.deprecated(
            "BTLSPosterior.mode() is deprecated and will be removed in the next release; "
            "use map(jacobian=True) (`mode` is a property of closed-form distributions)"
        )
        return self.map(jacobian=True)

    def laplace(self, *, jacobian: bool = True) -> Normal:
        r"""Laplace approximation in :math:`\theta`.

        Parameters
        ----------
        jacobian : bool, optional
            ``True`` (default): the Laplace approximation of the density
            :meth:`logpdf` defines, at ``map(jacobian=True)``, precision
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
            mu = self._theta_mode
            _, _, h = self._logpdf_derivs(mu)
        else:
            mu = self._tls_map(stacklevel=3)
            _, _, h = _c.rayleigh(mu, self._Omega, 2)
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

    # ------------------------------------------------------------------ intervals
    @functools.cached_property
    def _angle(self) -> Quadrature1D:
        """The m = 1 density of the angle phi, theta = tan(phi), on (-pi/2, pi/2)."""
        Om = self._Omega
        v = self.direction.mode
        phi0 = math.atan2(v[0], -v[1])
        phi0 = (phi0 + 0.5 * math.pi) % math.pi - 0.5 * math.pi
        lam = float(-self.concentrations[0])
        scale = min(1.0 / math.sqrt(max(2.0 * lam, 1e-300)), 0.5 * math.pi)

        def log_density(phi: np.ndarray) -> np.ndarray:
            s, c = np.sin(phi), -np.cos(phi)
            return Om[0, 0] * s * s + 2.0 * Om[0, 1] * s * c + Om[1, 1] * c * c

        return Quadrature1D(
            log_density,
            phi0,
            scale,
            lower=-0.5 * math.pi,
            upper=0.5 * math.pi,
            also=(phi0 - math.pi, phi0 + math.pi),
        )

    def _interval_quadrature(self, confidence, *, kind, size, rng):
        lo, hi = self._angle.interval(confidence, kind, transform=np.tan)
        return np.array([lo]), np.array([hi])

    def _interval_sample(self, confidence, *, kind, size, rng):
        x = self.sample((200_000 if size is None else size,), rng=rng)
        return _interface.sample_interval(x, confidence, kind)

    def _interval_laplace(self, confidence, *, kind, size, rng):
        return self.laplace().interval(confidence)

    #: interval methods: name -> implementation ``f(self, confidence, *, kind, size, rng)``
    _EIV_NOISE = "isotropic"  # the noise model of its EIV covariance (_eiv.py)
    _FAMILY = "btls"  # how _fit_check / noise_scale (below it) tell the class
    _INTERVALS = {
        "eiv": _eiv.interval_eiv,
        "quadrature": _interval_quadrature,
        "sample": _interval_sample,
        "laplace": _interval_laplace,
    }

    def _default_interval_method(self) -> str:
        return "eiv"

    def _interval_fallback(self) -> str:
        """Name the method of the default interval where the EIV covariance does not exist."""
        return "quadrature" if self._m == 1 else "sample"

    def _interval_reason(self, method: str) -> str:
        if method == "quadrature" and self._m != 1:
            return f"the exact quadrature of the marginals is implemented for m = 1 (m = {self._m})"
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
        method : {None, "eiv", "quadrature", "sample", "laplace"}, optional
            ``"eiv"`` (the default): the normal quantiles of
            :func:`~bingham_bayes.approx.eiv.eiv_normal` -- mean the TLS solution
            :meth:`map`, covariance the errors-in-variables sandwich (Fuller's
            covariance for noise :math:`s^2 I`; a Bingham prior matrix counts as
            noise-free pseudo-data), which adds the uncertainty of the hidden true
            regressors that the curvature misses, with the small-sample correction of
            its tails (Student-t, (N - m) kappa^2 degrees of freedom, kappa the
            estimated reliability). ``"quadrature"`` (m = 1): the exact
            quantiles of this posterior, by Gauss-Legendre quadrature of the density of
            the angle :math:`\phi = \arctan\theta` on :math:`(-\pi/2, \pi/2)` and
            Newton on its CDF (round-off accuracy). ``"sample"``: from ``size`` exact
            i.i.d. draws (:meth:`sample`; Monte Carlo error of an endpoint of order
            ``sd / sqrt(size)``). ``"laplace"``: the normal quantiles of
            :meth:`laplace`. Where the EIV covariance does not exist (the curvature at
            the TLS solution not positive definite: a degenerate, repeated largest
            eigenvalue of ``Omega``) the default warns with
            :class:`~bingham_bayes.approx.eiv.EIVFallbackWarning` and returns the exact
            quantiles (``"quadrature"`` for m = 1, else ``"sample"`` with ``size`` and
            ``rng``); a named ``method="eiv"`` raises
            :class:`~bingham_bayes.approx.eiv.EIVUnavailableError` instead.
        kind : {"equal-tailed", "hdi"}, optional
            Central quantiles, or the highest-density interval of each marginal (the
            same for the normal methods).
        size : int, optional
            Draws for ``"sample"`` (default 200,000).
        rng : numpy.random.Generator or int, optional
            For ``"sample"``.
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
            does not apply (``"quadrature"`` with m > 1).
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
        interval at a fixed truth (uniform prior), with median sd / rms error (1 when
        right); ``noise_var`` is the measurement noise. ``python
        benchmarks/bench_interval_coverage.py`` (binomial SE 0.013 with 300 data sets,
        0.011 with 400):

        * ``"eiv"`` (the default): m = 1, theta = 1.8, regressors drawn independently of
          theta (the thesis's set-up): 0.930 (N = 20, reliability 2/3), 0.943 (N = 500,
          reliability 1/2; sd / rms error 0.97), 0.950 (reliability 0.99); m = 2, two
          correlated regressors, N = 500: 0.958, 0.968 (sd / rms error 0.97, 1.01) at
          reliability 1/2 and 0.940, 0.960 at 0.9. With a weak normal prior over the
          whole calibration map (``python -m papers.thesis calibration``, reliability
          0.3-0.9, N = 50-2000) 0.91-0.98.
        * ``"quadrature"`` / ``"sample"``, the exact posterior: trustworthy at high
          reliability (0.947 at 0.99, m = 1; 0.932, 0.950 at 0.9, m = 2), too narrow
          below, where the B-TLS likelihood is a profile over the regressors: 0.907
          (N = 20, reliability 2/3), 0.913 (N = 500, reliability 1/2), and 0.917, 0.865
          (sd / rms error 0.77, 0.70) for m = 2 at reliability 1/2. It is the exact
          Bayesian answer when the true rows are isotropic, :math:`\bar d_i \sim
          \mathcal N(0, \tau^2(I - vv^T))`, and ``noise_var`` is the inflated
          :math:`s^2 = \sigma^2(\sigma^2+\tau^2)/\tau^2`
          (:class:`~bingham_bayes.approx.sbc.EIVModel`): there it covers 0.970 (N = 20)
          and 0.943 (N = 200), and ``"eiv"`` 0.950 and 0.957. Its tails are Cauchy-type;
          the EIV normal's are Gaussian.
        * ``"laplace"`` (with the Jacobian): like the exact posterior at high
          reliability; 0.887 (N = 20, reliability 2/3), 0.905, 0.880 (m = 2, reliability
          1/2), and 0.617 for isotropic rows at N = 20, where the mode of the
          Cauchy-tailed density is a poor centre.
        """
        _fit_check.warn_once(self)
        return _interface.dispatch_interval(
            self, confidence, method, prob=prob, kind=kind, size=size, rng=rng
        )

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


def _as_prior_matrix(prior: ArrayLike | Bingham, shape: tuple[int, int]) -> np.ndarray:
    phi = prior.A if isinstance(prior, Bingham) else _validate.as_symmetric_matrix(prior, "prior")
    if phi.shape != shape:
        raise ValueError(
            f"`prior` must have shape {shape} to match `D` (m = {shape[0] - 1}); got {phi.shape}"
        )
    return phi
