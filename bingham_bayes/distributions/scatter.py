r"""Line and hyperplane fits with intrinsic scatter: ``from_data(..., scatter=True)``.

Model
-----
Rows :math:`d_i = [x_i; y_i] = \bar d_i + e_i`, :math:`e_i \sim \mathcal N(0, \Sigma_i)`
known (the measurement errors, common or per point), and an *intrinsic scatter*
(equation error) :math:`\epsilon_i \sim \mathcal N(0, \tau^2)` on the output:
:math:`\bar y_i = \bar x_i^T\theta + \epsilon_i`. ``sigsqr`` :math:`= \tau^2 \ge 0` is
unknown (the name of linmix; roxy's ``sig`` is :math:`\tau`). With
:math:`t = [\theta; -1]` the residual :math:`r_i = d_i^T t` has variance

.. math:: s_i(\theta, \tau^2) = t^T\Sigma_i t + \tau^2,

i.e. the row covariance is :math:`\Sigma_i + \tau^2 e_y e_y^T`.

The log-determinant term
------------------------
The B-GTLS kernel :math:`-\tfrac12\sum_i r_i^2/s_i` is the functional likelihood with the
true regressors :math:`\bar x_i` maximised out (Lemma 1); the term it drops,
:math:`-\tfrac12\sum_i\log|\Sigma_i + \tau^2 e_y e_y^T|`, is constant in :math:`\theta`.
With :math:`\tau^2` unknown it is not constant, and neither of the two candidate terms is
right:

* the *profile* determinant :math:`|\Sigma_i + \tau^2 e_ye_y^T|` gives the score
  :math:`\tfrac12\sum_i (r_i^2/s_i^2 - 1/(\sigma^2_{i,y\mid x}+\tau^2))`
  (:math:`\sigma^2_{i,y\mid x}` the output error variance given the regressor errors,
  :math:`\Sigma_{i,yy}` for independent errors; the determinant taken on the noisy
  columns), whose expectation
  :math:`\tfrac12\sum_i(1/s_i - 1/(\sigma^2_{i,y\mid x}+\tau^2))` is not zero when the
  regressors are noisy (a Neyman-Scott bias: the N incidental :math:`\bar x_i` are
  fitted, and :math:`\tau^2` is under-estimated);
* *integrating* :math:`\bar x_i` out under Lebesgue measure,
  :math:`\int \mathcal N(d_i; A\bar x_i, \Sigma_i + \tau^2 e_ye_y^T)\,d\bar x_i =
  \mathcal N(r_i; 0, s_i)` with :math:`A = [I; \theta^T]` (because
  :math:`|S|\,|A^TS^{-1}A| = t^TSt` for :math:`t \perp A`, :math:`|A^TA| = t^Tt`),
  gives :math:`-\tfrac12\sum_i (r_i^2/s_i + \log s_i)`: its :math:`\tau^2`-score
  :math:`U = \tfrac12\sum_i (r_i^2/s_i^2 - 1/s_i)` has expectation zero at the truth,
  but its :math:`\theta`-score gains :math:`-\sum_i g_i/s_i`,
  :math:`g_i = (\Sigma_i t)_{1:m}`, which does not vanish: the integrated functional
  likelihood is inconsistent in :math:`\theta` (the structural module's Jacobian
  remark), which is why the B-GTLS kernel drops it.

No single kernel in :math:`(\theta, \tau^2)` has both unbiased scores (the mixed partial
derivatives of the two would have to differ). This module therefore combines the two
unbiased estimating functions, each where it belongs:

* :math:`\theta \mid \tau^2`: the B-GTLS kernel with :math:`\Sigma_i + \tau^2 e_ye_y^T`,
  its MAP :math:`\hat\theta(\tau^2)` and its EIV-corrected normal
  :math:`\mathcal N(\hat\theta(\tau^2), V(\tau^2))` (the calibrated default interval of
  :class:`~bingham_bayes.distributions.bgtls.BGTLSPosterior`, Fuller's sandwich);
* :math:`\tau^2`: the integrated-likelihood score :math:`U` at
  :math:`\hat\theta(\tau^2)`, with the residual degrees of freedom restored
  (REML-type: :math:`1/s_i` weighted by :math:`1 - h_i`, :math:`h_i =
  \hat x_i^T H^{-1}\hat x_i / s_i` the leverage of row i, :math:`\sum_i h_i \approx m`),
  integrated to a quasi log likelihood
  :math:`Q(\tau^2) = \int_0^{\tau^2} U(u)\,du`. Its curvature equals the variance of
  :math:`U` (:math:`\sum_i 1/(2s_i^2)`; the cross terms vanish in expectation), so
  :math:`e^{Q}` behaves as a likelihood (Godambe). For noise-free regressors it is
  exactly the REML likelihood of the residual variance.

The posterior is :math:`p(\tau^2 \mid D) \propto p(\tau^2)\,e^{Q(\tau^2)}` on
:math:`[0, \infty)` (one-dimensional quadrature) and
:math:`p(\theta \mid \tau^2, D) = \mathcal N(\hat\theta(\tau^2), V(\tau^2))`; the
marginal of :math:`\theta` is their normal mixture, so the uncertainty of
:math:`\tau^2` widens the interval of :math:`\theta`. It is a deterministic
quasi-posterior, not the posterior of a generative model; its agreement with the
latent-variable (structural) model sampled by NUTS is measured in
``benchmarks/bench_scatter.py``.

Space and measure: :meth:`ScatterPosterior.log_kernel` is a normalised log density of
``[theta, sigsqr]`` on :math:`\mathbb R^m \times [0, \infty)` w.r.t. Lebesgue measure;
``scatter()`` (:class:`ScatterMarginal`) is the marginal of ``sigsqr`` on
:math:`[0, \infty)`, Lebesgue.

Numerics: :math:`U` is evaluated at 41 nodes, equispaced in
:math:`y = \log(1 + \tau/\tau_s)` (:math:`\tau_s^2` the median of
:math:`t^T\Sigma_it` at :math:`\tau = 0`) up to the :math:`\tau` at which the residual
chi-square pivot leaves a tail of :math:`10^{-9}`; a cubic spline of
:math:`U\,d\tau^2/dy` is integrated for :math:`Q`, and the density is tabulated on
2001 points (trapezoid CDF) spanning where it is within :math:`e^{-60}` of its maximum.
Each node costs one damped-Newton MAP (warm-started).
"""

from __future__ import annotations

import functools
import math
import numbers

import numpy as np
from numpy.typing import ArrayLike
from scipy import interpolate, special, stats

from .. import _linalg, _validate
from . import _interface
from ._rows_kernel import rows_kernel
from .normal import Normal

__all__ = ["ScatterMarginal", "ScatterPosterior", "as_scatter_prior"]

_NODES = 41
_FINE = 2001
_MIX = 400
_TAIL = 1e-9


# ---------------------------------------------------------------------------- prior
def as_scatter_prior(prior) -> tuple:
    r"""Validate ``scatter_prior``; return ``(name, params, extra_rows)``.

    ``"flat"`` (default): uniform on ``sigsqr`` :math:`\ge 0`; ``"flat-sd"``: uniform on
    the scatter sd :math:`\tau \ge 0` (:math:`p(\tau^2) \propto \tau^{-1}`);
    ``("inverse-gamma", a, b)``: :math:`p(\tau^2) \propto (\tau^2)^{-a-1} e^{-b/\tau^2}`,
    ``a, b > 0``; ``("half-normal", scale)``: :math:`\tau \sim |\mathcal N(0,
    \text{scale}^2)|`. ``extra_rows``: how many rows beyond the ``m`` parameters the
    posterior needs to be proper (the quasi likelihood decays as
    :math:`(\tau^2)^{-(N - m)/2}`).
    """
    if isinstance(prior, str):
        if prior == "flat":
            return ("flat", (), 3)
        if prior == "flat-sd":
            return ("flat-sd", (), 2)
        if prior in ("jeffreys", "log-uniform", "1/sigsqr"):
            raise ValueError(
                f"`scatter_prior` {prior!r} (p(sigsqr) ~ 1/sigsqr) is improper at sigsqr = 0, "
                "where the likelihood stays positive, so the posterior would be improper; use "
                "'flat', 'flat-sd', ('inverse-gamma', a, b) or ('half-normal', scale)"
            )
        raise ValueError(
            "`scatter_prior` must be 'flat', 'flat-sd', ('inverse-gamma', a, b) or "
            f"('half-normal', scale); got {prior!r}"
        )
    if isinstance(prior, tuple) and prior and isinstance(prior[0], str):
        name, *par = prior
        vals = []
        for j, v in enumerate(par):
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
                raise ValueError(
                    f"`scatter_prior` {name!r} parameter {j + 1} must be a finite real; got {v!r}"
                )
            vals.append(float(v))
        if name == "inverse-gamma" and len(vals) == 2:
            if vals[0] <= 0 or vals[1] <= 0:
                raise ValueError(
                    "`scatter_prior` ('inverse-gamma', a, b) needs a > 0 and b > 0 (a = 0 or "
                    f"b = 0 is improper); got a = {vals[0]!r}, b = {vals[1]!r}"
                )
            return ("inverse-gamma", tuple(vals), 1)
        if name == "half-normal" and len(vals) == 1:
            if vals[0] <= 0:
                raise ValueError(
                    f"`scatter_prior` ('half-normal', scale) needs scale > 0; got {vals[0]!r}"
                )
            return ("half-normal", tuple(vals), 1)
    raise ValueError(
        "`scatter_prior` must be 'flat', 'flat-sd', ('inverse-gamma', a, b) or "
        f"('half-normal', scale); got {prior!r}"
    )


def _log_prior_tau(name: str, par: tuple, tau: np.ndarray) -> np.ndarray:
    """Log prior density of the sd ``tau`` (w.r.t. d tau), up to a constant."""
    with np.errstate(divide="ignore"):
        if name == "flat":
            return np.log(2.0 * tau)
        if name == "flat-sd":
            return np.zeros_like(tau)
        if name == "half-normal":
            return -0.5 * (tau / par[0]) ** 2
        a, b = par  # inverse-gamma on tau^2, times the Jacobian 2 tau
        out = -(2.0 * a + 1.0) * np.log(tau) - b / np.where(tau > 0, tau * tau, 1.0)
        return np.where(tau > 0, out, -np.inf)


# ---------------------------------------------------------------------------- the fit
def _fit_at(D, S, w, tau2, th0):
    """MAP, EIV covariance and the tau^2 quasi-score at one ``tau2`` (warm start ``th0``)."""
    St2 = S.copy()
    St2[:, -1, -1] += tau2

    def fun(th):
        return tuple(np.asarray(v) for v in rows_kernel(th, D, St2, w, 2))

    res = _linalg.damped_newton(fun, np.asarray(th0, dtype=np.float64))
    th = res.x
    H = -fun(th)[2]
    H = 0.5 * (H + H.T)
    t = _linalg.extend(th)
    St = np.einsum("nij,j->ni", St2, t)
    s = St @ t
    g = St[:, :-1]
    C = np.einsum("n,nij->ij", w / s, St2[:, :-1, :-1]) - (g * (w / s**2)[:, None]).T @ g
    Hi = _linalg.cholesky_inverse(H)
    V = Hi + Hi @ C @ Hi
    r = D @ t
    xh = D[:, :-1] - g * (r / s)[:, None]
    h = np.einsum("ni,ij,nj->n", xh, Hi, xh) * w / s
    U = 0.5 * float(np.sum(w * (r * r / s**2 - (1.0 - h) / s)))
    return th, 0.5 * (V + V.T), U, s, res.converged


class ScatterMarginal:
    r"""Posterior of the intrinsic scatter variance ``sigsqr`` :math:`= \tau^2 \ge 0`.

    Built by :class:`ScatterPosterior` (its ``scatter()``); tabulated on a grid (module
    notes). Space: :math:`[0, \infty)`, Lebesgue measure in ``sigsqr``.

    Attributes
    ----------
    space : str
        Where :meth:`logpdf` lives.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import BGTLSPosterior
    >>> rng = np.random.default_rng(0)
    >>> x = rng.normal(size=200)
    >>> D = np.column_stack([x + 0.3 * rng.normal(size=200),
    ...                      1 + 2 * x + 0.5 * rng.normal(size=200)])  # 0.4^2 scatter on y
    >>> post = BGTLSPosterior.from_data(D, row_var=np.full((200, 2), 0.09),
    ...                                 intercept=True, scatter=True)
    >>> lo, hi = post.scatter().interval(0.95)
    >>> bool(lo < 0.16 < hi), bool(post.scatter().upper_bound(0.95) > 0.16)
    (True, True)
    """

    space = "[0, inf) (sigsqr, the intrinsic scatter variance), Lebesgue measure; normalised"

    def __init__(self, tau: np.ndarray, log_dens_tau: np.ndarray):
        self._tau = tau
        lp = log_dens_tau - np.max(log_dens_tau)
        dens = np.exp(lp)
        z = float(np.trapezoid(dens, tau))
        self._dens_tau = dens / z
        self._log_dens_tau = lp - math.log(z)
        cdf = np.concatenate(
            [[0.0], np.cumsum(0.5 * (self._dens_tau[1:] + self._dens_tau[:-1]) * np.diff(tau))]
        )
        self._cdf = cdf / cdf[-1]
        self._mean = float(np.trapezoid(tau**2 * self._dens_tau, tau))

    @property
    def dim(self) -> int:
        """One (a scalar)."""
        return 1

    def _as_x(self, x) -> np.ndarray:
        x = _validate.as_finite_array(x, "x")
        if np.any(x < 0):
            raise ValueError("`x` (sigsqr) must be non-negative (a variance)")
        return x

    def logpdf(self, x: ArrayLike) -> np.ndarray | float:
        r"""Log density of ``sigsqr`` (w.r.t. Lebesgue on :math:`[0, \infty)`).

        Parameters
        ----------
        x : array_like
            Scatter variances, non-negative.

        Returns
        -------
        float or numpy.ndarray
            Interpolated from the tabulated density of :math:`\tau` (divided by the
            Jacobian :math:`2\tau`; ``+inf`` at 0 where the density of :math:`\tau` is
            positive there, e.g. ``"flat-sd"``); ``-inf`` beyond the tabulated range.
        """
        x = self._as_x(x)
        tau = np.sqrt(x)
        lt = np.interp(tau, self._tau, self._log_dens_tau, left=-np.inf, right=-np.inf)
        with np.errstate(divide="ignore"):
            out = lt - np.log(2.0 * tau)
        return out[()] if out.ndim == 0 else out

    def log_kernel(self, x: ArrayLike) -> np.ndarray | float:
        """Return :meth:`logpdf` (the density is normalised).

        Parameters
        ----------
        x : array_like
            Scatter variances.

        Returns
        -------
        float or numpy.ndarray
            :meth:`logpdf`.
        """
        return self.logpdf(x)

    def pdf(self, x: ArrayLike) -> np.ndarray | float:
        """Density; ``exp(logpdf)``.

        Parameters
        ----------
        x : array_like
            Scatter variances.

        Returns
        -------
        float or numpy.ndarray
            The density.
        """
        return np.exp(self.logpdf(x))

    def cdf(self, x: ArrayLike) -> np.ndarray | float:
        """Posterior probability of ``[0, sigsqr]``.

        Parameters
        ----------
        x : array_like
            Scatter variances.

        Returns
        -------
        float or numpy.ndarray
            The CDF (trapezoid rule on the tabulated density).
        """
        x = self._as_x(x)
        out = np.interp(np.sqrt(x), self._tau, self._cdf, right=1.0)
        return out[()] if out.ndim == 0 else out

    def ppf(self, q: ArrayLike) -> np.ndarray | float:
        """Quantile function of ``sigsqr``.

        Parameters
        ----------
        q : array_like
            Probabilities in [0, 1].

        Returns
        -------
        float or numpy.ndarray
            The quantiles (inverse of :meth:`cdf` by interpolation).
        """
        p = _validate.as_finite_array(q, "q")
        if np.any((p < 0) | (p > 1)):
            raise ValueError("`q` must lie in [0, 1]")
        tau = np.interp(p, self._cdf, self._tau)
        out = tau * tau
        return out[()] if out.ndim == 0 else out

    @functools.cached_property
    def median(self) -> float:
        """Posterior median of ``sigsqr``: ``ppf(0.5)`` of the stored grid (cached)."""
        return float(self.ppf(0.5))

    @property
    def mean(self) -> float:
        """Posterior mean of ``sigsqr`` (trapezoid rule on the grid, computed when built)."""
        return self._mean

    def upper_bound(self, confidence: float = 0.95) -> float:
        """One-sided upper credible bound: ``P(sigsqr <= bound) = confidence``.

        Use it where the scatter may be zero (an equal-tailed interval cannot cover 0).

        Parameters
        ----------
        confidence : float, optional
            In (0, 1).

        Returns
        -------
        float
            ``ppf(confidence)``.
        """
        c = _interface.as_confidence(confidence, owner="ScatterMarginal.upper_bound")
        return float(self.ppf(c))

    def lower_bound(self, confidence: float = 0.95) -> float:
        """One-sided lower credible bound: ``P(sigsqr >= bound) = confidence``.

        A lower bound above 0 is evidence of scatter.

        Parameters
        ----------
        confidence : float, optional
            In (0, 1).

        Returns
        -------
        float
            ``ppf(1 - confidence)``.
        """
        c = _interface.as_confidence(confidence, owner="ScatterMarginal.lower_bound")
        return float(self.ppf(1.0 - c))

    def interval(self, confidence: float = 0.95, *, kind: str = "equal-tailed"):
        """Credible interval of ``sigsqr``.

        Parameters
        ----------
        confidence : float, optional
            Probability content in (0, 1).
        kind : {"equal-tailed", "upper"}, optional
            Central quantiles, or ``[0, upper_bound(confidence)]`` (the one-sided
            interval to report where the scatter may be zero).

        Returns
        -------
        lower, upper : float
            Endpoints.
        """
        c = _interface.as_confidence(confidence, owner="ScatterMarginal.interval")
        if kind == "upper":
            return 0.0, float(self.ppf(c))
        if kind != "equal-tailed":
            raise ValueError(f"`kind` must be 'equal-tailed' or 'upper'; got {kind!r}")
        lo, hi = self.ppf([0.5 * (1.0 - c), 0.5 * (1.0 + c)])
        return float(lo), float(hi)

    def sample(self, shape: int | tuple[int, ...] = (), *, rng=None) -> np.ndarray:
        """Draws of ``sigsqr`` by inverse CDF.

        Parameters
        ----------
        shape : int or tuple of int, optional
            Sample shape.
        rng : numpy.random.Generator or int, optional
            Seed or generator.

        Returns
        -------
        numpy.ndarray, shape ``shape``
            Draws.
        """
        shape = _validate.as_shape(shape)
        u = _validate.as_rng(rng).uniform(size=shape)
        return np.asarray(self.ppf(u), dtype=float).reshape(shape)

    def __repr__(self) -> str:
        return f"ScatterMarginal(median={self.median:.4g}, upper95={self.upper_bound():.4g})"


class ScatterPosterior:
    r"""Posterior of a line / hyperplane fit with intrinsic scatter (module docstring).

    Build it with ``BGTLSPosterior.from_data(D, Sigma or row_var=..., scatter=True)``
    (or :meth:`from_data` here, same arguments).

    Parameters
    ----------
    D : numpy.ndarray, shape (N, m + 1)
        Rows, output last (the ones column of an intercept already inserted).
    S : numpy.ndarray, shape (N, m + 1, m + 1)
        Their measurement covariances.
    scatter_prior : str or tuple, optional
        See :func:`as_scatter_prior`.
    intercept : bool, optional
        Whether the ones column was inserted (for ``repr`` and ``has_intercept``).

    Attributes
    ----------
    space : str
        Where :meth:`log_kernel` lives.

    Notes
    -----
    Where it can be trusted (``python benchmarks/bench_scatter.py``: line
    ``y = 1.5 x + 0.5``, ``x ~ N(1, 1)``, per-point error bars with sds uniform in
    0.3-0.7, 400 data sets per cell, binomial SE 0.011; true scatter sd 0, 0.5 and 1
    times the rms measurement sd of the residual). Coverage of the 95 % intervals
    [slope, intercept] / of ``scatter().upper_bound(0.95)``:

    * N = 50: 0.963, 0.963 / 1 (scatter 0: every bound >= 0 covers; the posterior
      mode of ``sigsqr`` is 0 in 54 % of the data sets); 0.970, 0.965 / 1.000
      (scatter 0.5: the bound is conservative near the boundary, the equal-tailed
      interval covers 0.968); 0.955, 0.943 / 0.963 (scatter 1).
    * N = 500: 0.945, 0.955 / 1 (mode 0 in 49 %); 0.970, 0.960 / 0.970;
      0.965, 0.950 / 0.932 (equal-tailed 0.915).

    Against a latent-variable model (true x ~ N(mu, s^2) latent, flat ``sigsqr``)
    sampled by NUTS in PyMC, on single data sets: posterior means within 0.13 and sds
    within 2.5 % of the NUTS posterior sd for slope and intercept; median and 95 %
    upper bound of ``sigsqr`` within 0.02 (scatter 1, N = 50), 0.08 (N = 500) and 0.19
    (scatter 0, N = 500) NUTS sd. The quasi-posterior is deterministic: about 40
    damped-Newton fits per data set (0.07 s at N = 50, 0.2 s at N = 500 on a loaded
    machine).

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import BGTLSPosterior
    >>> rng = np.random.default_rng(1)
    >>> N = 100
    >>> x = rng.normal(size=N)
    >>> sx, sy = rng.uniform(0.2, 0.3, N), rng.uniform(0.2, 0.3, N)
    >>> D = np.column_stack([x + sx * rng.normal(size=N),
    ...                      0.5 + 1.5 * x + sy * rng.normal(size=N)])  # no scatter
    >>> post = BGTLSPosterior.from_data(D, row_var=np.column_stack([sx, sy]) ** 2,
    ...                                 intercept=True, scatter=True)
    >>> lo, hi = post.interval(0.95)
    >>> bool(lo[0] < 1.5 < hi[0]), bool(lo[1] < 0.5 < hi[1])
    (True, True)
    >>> bool(post.scatter().upper_bound(0.95) < 0.1)
    True
    """

    space = (
        "R^m x [0, inf) ([theta, sigsqr]), Lebesgue measure; normalised (a deterministic "
        "quasi-posterior, module notes)"
    )

    def __init__(self, D, S, *, point_family, scatter_prior="flat", intercept: bool = False):
        D = _validate.as_finite_array(D, "D", ndim=2)
        S = _validate.as_finite_array(S, "Sigma", ndim=3)
        N, n = D.shape
        m = n - 1
        if S.shape != (N, n, n):
            raise ValueError(f"`Sigma` must have shape ({N}, {n}, {n}); got {S.shape}")
        name, par, extra = as_scatter_prior(scatter_prior)
        if N < m + extra:
            what = f"{m} parameter(s)" + (" (the intercept included)" if intercept else "")
            raise ValueError(
                f"`D` has {N} row(s); a scatter fit with {what} and scatter_prior "
                f"{scatter_prior!r} needs at least {m + extra} for a proper posterior"
            )
        self._D, self._S = D, S
        self._w = np.ones(N)
        self._m, self._n = m, N
        self._prior_name, self._prior_par = name, par
        self._scatter_prior = scatter_prior
        self._intercept = bool(intercept)
        # the family whose flat-prior MAP starts the fit (BGTLSPosterior, which builds this
        # class: passed in, so that this module does not import it back)
        self._point_family = point_family

    @classmethod
    def from_data(cls, D: ArrayLike, Sigma: ArrayLike | None = None, *, point_family,
                  row_var=None, intercept: bool = False,
                  scatter_prior="flat") -> ScatterPosterior:
        r"""Scatter posterior from data; the arguments of ``BGTLSPosterior.from_data``.

        Parameters
        ----------
        D : array_like, shape (N, m + 1)
            Data rows, output last.
        Sigma : float or array_like, optional
            Measurement noise, any form ``BGTLSPosterior.from_data`` takes.
        point_family : type
            The posterior family whose flat-prior MAP starts the fit
            (:class:`~bingham_bayes.BGTLSPosterior`, which calls this).
        row_var : array_like, shape (N, m + 1), optional
            Per-point variances instead of ``Sigma``.
        intercept : bool, optional
            Insert an exact column of ones (the intercept is the last parameter).
        scatter_prior : str or tuple, optional
            Prior of ``sigsqr`` (:func:`as_scatter_prior`); default ``"flat"``.

        Returns
        -------
        ScatterPosterior
            Lazy: the fit runs at the first call that needs it.

        Raises
        ------
        ValueError
            For the errors of ``BGTLSPosterior.from_data``, a bad or improper
            ``scatter_prior``, or too few rows for a proper posterior.
        TypeError
            If neither or both of ``Sigma`` and ``row_var`` are given.
        """
        from ..tls import _as_data
        from . import _bgtls_input

        Dm = _as_data(D, min_rows=0)
        N, n = Dm.shape
        as_scatter_prior(scatter_prior)  # before the work
        kind, S = _bgtls_input.parse_noise(Sigma, row_var, N, n)
        if kind == "common":
            _validate.check_t_sigma(S, "row_var" if row_var is not None else "Sigma")
            S = np.broadcast_to(S, (N, n, n)).copy()
        if intercept:
            Dm = _bgtls_input.with_intercept_rows(Dm)
            S = _bgtls_input.with_intercept_sigma(S)
        return cls(Dm, S, point_family=point_family, scatter_prior=scatter_prior,
                   intercept=intercept)

    # ------------------------------------------------------------------ state
    @property
    def dim(self) -> int:
        """Number of regression parameters ``m`` (the intercept last); ``sigsqr`` is extra."""
        return self._m

    @property
    def n_samples(self) -> int:
        """Number of data rows."""
        return self._n

    @property
    def has_intercept(self) -> bool:
        """Whether a column of ones was inserted."""
        return self._intercept

    @property
    def scatter_prior(self):
        """The prior of ``sigsqr`` as given."""
        return self._scatter_prior

    @property
    def is_proper(self) -> bool:
        """Always True: the quasi-posterior is normalised (enough rows are required)."""
        return True

    @property
    def interval_methods(self) -> tuple[str, ...]:
        """Names accepted by :meth:`interval`'s ``method``."""
        return _interface.available_interval_methods(self)

    def __repr__(self) -> str:
        return (
            f"ScatterPosterior(m={self._m}, n_samples={self._n}, "
            f"scatter_prior={self._scatter_prior!r})"
        )

    # ------------------------------------------------------------------ the grid
    @functools.cached_property
    def _grid(self) -> dict:
        import warnings

        from ..tls import NonUniqueSolutionWarning

        D, S, w, m, N = self._D, self._S, self._w, self._m, self._n
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NonUniqueSolutionWarning)
            th0 = self._point_family._from_rows(
                D, S, w, prior=None, n=N, neff=float(N), forgetting=1.0
            ).map()
        th_a, V_a, U_a, s_a, _ = _fit_at(D, S, w, 0.0, th0)
        c_bar = float(np.median(s_a - 0.0))
        tau_s = math.sqrt(c_bar)
        nu = max(N - m, 1)
        t0 = _linalg.extend(th_a)
        rss = float(np.sum((D @ t0) ** 2))
        s_max = rss / float(stats.chi2.ppf(_TAIL, nu))
        tau_max = max(3.0 * tau_s, math.sqrt(max(s_max, c_bar)))
        Y = math.log1p(tau_max / tau_s)
        y = np.linspace(0.0, Y, _NODES)
        tau = tau_s * np.expm1(y)
        ths, Vs, Us = [th_a], [V_a], [U_a]
        conv = True
        prev = th_a
        for tj in tau[1:]:
            th, V, U, _, ok = _fit_at(D, S, w, float(tj * tj), prev)
            ths.append(th)
            Vs.append(V)
            Us.append(U)
            conv = conv and ok
            prev = th
        ths, Vs, Us = np.array(ths), np.array(Vs), np.array(Us)
        if not conv:
            warnings.warn(
                "the damped Newton MAP search stopped without meeting its tolerance at some "
                "sigsqr of the grid: the scatter posterior may be inaccurate",
                NonUniqueSolutionWarning,
                stacklevel=3,
            )
        # Q(tau^2) = int U d(tau^2) = int U 2 tau tau'(y) dy
        integrand = Us * 2.0 * tau * tau_s * np.exp(y)
        Qs = interpolate.CubicSpline(y, integrand).antiderivative()
        # tabulate where the density is not negligible (a sharp peak at large N)
        yc = np.linspace(0.0, Y, 10 * _FINE)
        ld = Qs(yc) + _log_prior_tau(self._prior_name, self._prior_par, tau_s * np.expm1(yc))
        keep = np.flatnonzero(ld > np.max(ld) - 60.0)
        y_lo = yc[max(keep[0] - 1, 0)]
        y_hi = yc[min(keep[-1] + 1, yc.size - 1)]
        yf = np.linspace(y_lo, y_hi, _FINE)
        tf = tau_s * np.expm1(yf)
        log_dens = Qs(yf) + _log_prior_tau(self._prior_name, self._prior_par, tf)
        th_spline = interpolate.CubicSpline(tau, ths, axis=0)
        L = np.array([_safe_chol(V) for V in Vs])
        L_spline = interpolate.CubicSpline(tau, L, axis=0)
        return {
            "tau_nodes": tau,
            "theta_nodes": ths,
            "V_nodes": Vs,
            "U_nodes": Us,
            "tau": tf,
            "log_dens_tau": log_dens,
            "theta": th_spline,
            "L": L_spline,
            "converged": conv,
        }

    @functools.cached_property
    def _scatter(self) -> ScatterMarginal:
        g = self._grid
        return ScatterMarginal(g["tau"], g["log_dens_tau"])

    def scatter(self) -> ScatterMarginal:
        """Return the posterior of ``sigsqr`` (:class:`ScatterMarginal`).

        Returns
        -------
        ScatterMarginal
            Computed at the first call (the grid of damped-Newton fits) and kept.
        """
        return self._scatter

    def _cond(self, tau: np.ndarray):
        """Mean (..., m) and Cholesky factor (..., m, m) of theta given tau."""
        g = self._grid
        tau = np.clip(tau, 0.0, g["tau_nodes"][-1])
        L = np.tril(g["L"](tau))
        return g["theta"](tau), L

    @functools.cached_property
    def _mixture(self):
        sc = self._scatter
        p = (np.arange(_MIX) + 0.5) / _MIX  # equal-mass components (midpoint rule in the CDF)
        tau = np.sqrt(np.asarray(sc.ppf(p)))
        mu, L = self._cond(tau)
        sd = np.sqrt(np.einsum("kij,kij->ki", L, L))
        return mu, sd

    # ------------------------------------------------------------------ density
    def _as_point(self, x) -> np.ndarray:
        x = _validate.as_finite_array(x, "x")
        if x.ndim == 0 or x.shape[-1] != self._m + 1:
            raise ValueError(
                f"points must have shape (..., {self._m + 1}): [theta, sigsqr]; got {x.shape}"
            )
        if np.any(x[..., -1] < 0):
            raise ValueError("the last coordinate (sigsqr) must be non-negative")
        return x

    def log_kernel(self, x: ArrayLike) -> np.ndarray | float:
        r"""Log density of ``[theta, sigsqr]`` (normalised; module notes).

        Parameters
        ----------
        x : array_like, shape (..., m + 1)
            Points ``[theta, sigsqr]``.

        Returns
        -------
        float or numpy.ndarray, shape (...)
            :math:`\log p(\tau^2 \mid D) + \log\mathcal N(\theta;
            \hat\theta(\tau^2), V(\tau^2))`, Lebesgue on
            :math:`\mathbb R^m \times [0, \infty)`.
        """
        x = self._as_point(x)
        tau2 = x[..., -1]
        lp = np.asarray(self.scatter().logpdf(tau2))
        mu, L = self._cond(np.sqrt(tau2))
        z = np.linalg.solve(L, (x[..., :-1] - mu)[..., None])[..., 0]
        logdet = np.sum(np.log(np.abs(np.diagonal(L, axis1=-2, axis2=-1))), axis=-1)
        out = lp - 0.5 * np.sum(z * z, axis=-1) - logdet - 0.5 * self._m * math.log(2 * math.pi)
        return out[()] if np.ndim(out) == 0 else out

    def logpdf(self, x: ArrayLike) -> np.ndarray | float:
        """Return :meth:`log_kernel` (normalised).

        Parameters
        ----------
        x : array_like, shape (..., m + 1)
            Points ``[theta, sigsqr]``.

        Returns
        -------
        float or numpy.ndarray
            The log density.
        """
        return self.log_kernel(x)

    def pdf(self, x: ArrayLike) -> np.ndarray | float:
        """Density ``exp(logpdf(x))``.

        Parameters
        ----------
        x : array_like, shape (..., m + 1)
            Points.

        Returns
        -------
        float or numpy.ndarray
            The density.
        """
        return np.exp(self.log_kernel(x))

    def log_normalizer(self) -> float:
        """Zero: :meth:`log_kernel` is normalised.

        Returns
        -------
        float
            0.0.
        """
        return 0.0

    # ------------------------------------------------------------------ point estimates
    def map(self) -> np.ndarray:
        r"""Return the mode ``[theta, sigsqr]``: that of :math:`p(\tau^2 \mid D)`, MAP theta there.

        Returns
        -------
        numpy.ndarray, shape (m + 1,)
            ``sigsqr`` may be 0 (the mode on the boundary: no evidence of scatter).
        """
        g = self._grid
        tau = g["tau"][1:]
        ld = g["log_dens_tau"][1:] - np.log(2.0 * tau)  # density of sigsqr
        j = int(np.argmax(ld))
        t2 = 0.0 if j == 0 else float(tau[j] ** 2)
        th = _fit_at(self._D, self._S, self._w, t2, self._cond(np.array(math.sqrt(t2)))[0])[0]
        return np.append(th, t2)

    def laplace(self) -> Normal:
        r"""Return a normal approximation of ``[theta, sigsqr]`` at :meth:`map` (joint sandwich).

        Returns
        -------
        Normal
            Mean :meth:`map`; covariance: :math:`V(\hat\tau^2)` plus the propagated
            uncertainty of ``sigsqr`` for theta, the quasi-likelihood curvature
            :math:`\sum_i 1/(2 s_i^2)` for ``sigsqr``, and their covariance.

        Raises
        ------
        ValueError
            If the mode is on the boundary ``sigsqr = 0`` (no normal approximation
            there; use ``scatter().upper_bound``).
        """
        x = self.map()
        t2 = float(x[-1])
        if t2 <= 0:
            raise ValueError(
                "the posterior mode of sigsqr is on the boundary 0: no normal approximation "
                "exists there; use interval() for theta and scatter().upper_bound() for sigsqr"
            )
        D, S, w = self._D, self._S, self._w
        th, V, _, s, _ = _fit_at(D, S, w, t2, x[:-1])
        info = 0.5 * float(np.sum(w / s**2))
        h = 1e-4 * t2
        thp = _fit_at(D, S, w, t2 + h, th)[0]
        thm = _fit_at(D, S, w, t2 - h, th)[0]
        dth = (thp - thm) / (2 * h)
        vt = 1.0 / info
        cov = np.zeros((self._m + 1, self._m + 1))
        cov[:-1, :-1] = V + vt * np.outer(dth, dth)
        cov[:-1, -1] = cov[-1, :-1] = vt * dth
        cov[-1, -1] = vt
        return Normal(x, cov)

    # ------------------------------------------------------------------ sampling
    def sample(self, shape: int | tuple[int, ...] = (), *, rng=None) -> np.ndarray:
        """Exact draws of the quasi-posterior: ``sigsqr`` by inverse CDF, then theta.

        Parameters
        ----------
        shape : int or tuple of int, optional
            Sample shape.
        rng : numpy.random.Generator or int, optional
            Seed or generator.

        Returns
        -------
        numpy.ndarray, shape ``shape + (m + 1,)``
            Rows ``[theta, sigsqr]``.
        """
        shape = _validate.as_shape(shape)
        rng = _validate.as_rng(rng)
        n = math.prod(shape)
        t2 = self.scatter().sample((n,), rng=rng)
        mu, L = self._cond(np.sqrt(t2))
        z = rng.standard_normal((n, self._m))
        th = mu + np.einsum("nij,nj->ni", L, z)
        return np.column_stack([th, t2]).reshape(shape + (self._m + 1,))

    # ------------------------------------------------------------------ intervals
    def _interval_eiv(self, confidence, *, kind, size, rng):
        mu, sd = self._mixture
        a = 0.5 * (1.0 - confidence)
        return _mixture_ppf(mu, sd, a), _mixture_ppf(mu, sd, 1.0 - a)

    def _interval_sample(self, confidence, *, kind, size, rng):
        x = self.sample((200_000 if size is None else size,), rng=rng)[:, :-1]
        return _interface.sample_interval(x, confidence, kind)

    def _interval_laplace(self, confidence, *, kind, size, rng):
        lap = self.laplace()
        lo, hi = lap.interval(confidence)
        return lo[:-1], hi[:-1]

    _INTERVALS = {
        "eiv": _interval_eiv,
        "sample": _interval_sample,
        "laplace": _interval_laplace,
    }

    def _default_interval_method(self) -> str:
        return "eiv"

    def _interval_reason(self, method: str) -> str:
        return ""

    def _interval_fallback(self) -> str | None:
        return None

    def interval(
        self,
        confidence: float = 0.95,
        *,
        method: str | None = None,
        kind: str = "equal-tailed",
        size: int | None = None,
        rng=None,
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""Marginal intervals of theta (the scatter's are ``scatter().interval``).

        Parameters
        ----------
        confidence : float, optional
            Probability content in (0, 1); default 0.95.
        method : {None, "eiv", "sample", "laplace"}, optional
            ``"eiv"`` (default): the quantiles of the normal mixture
            :math:`\int \mathcal N(\hat\theta(\tau^2), V(\tau^2))\,p(\tau^2 \mid D)\,
            d\tau^2` (400 equal-mass components; deterministic). ``"sample"``: from
            ``size`` draws of :meth:`sample` (``rng``). ``"laplace"``: the theta block
            of :meth:`laplace` (not where the mode of ``sigsqr`` is 0).
        kind : {"equal-tailed", "hdi"}, optional
            For ``"sample"``; the others are central.
        size : int, optional
            Draws for ``"sample"`` (default 200,000).
        rng : numpy.random.Generator or int, optional
            For ``"sample"``.

        Returns
        -------
        lower, upper : numpy.ndarray, shape (m,)
            Endpoints.

        Raises
        ------
        ValueError
            For a bad ``confidence``, ``method`` or ``kind``.
        """
        return _interface.dispatch_interval(
            self, confidence, method, kind=kind, size=size, rng=rng
        )


def _safe_chol(V: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.cholesky(V)
    except np.linalg.LinAlgError:
        w, U = np.linalg.eigh(V)
        return np.linalg.cholesky((U * np.maximum(w, 1e-300)) @ U.T + 1e-300 * np.eye(len(w)))


def _mixture_ppf(mu: np.ndarray, sd: np.ndarray, q: float) -> np.ndarray:
    """Quantile ``q`` of each column of the equal-weight normal mixture (mu, sd: (K, m))."""
    lo = np.min(mu - 12 * sd, axis=0)
    hi = np.max(mu + 12 * sd, axis=0)
    for _ in range(80):  # bisection, vectorised over the columns
        mid = 0.5 * (lo + hi)
        F = np.mean(special.ndtr((mid - mu) / sd), axis=0)
        below = F < q
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return 0.5 * (lo + hi)
