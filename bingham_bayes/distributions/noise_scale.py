r"""Noise known up to a factor: the B-(G)TLS posteriors with the scale integrated out.

The classical errors-in-variables assumption (and the thesis's ch. 7 situation, where
the precision of the process noise is estimated from the data): the rows' noise is
:math:`c\,\Sigma_i` with :math:`\Sigma_i` given and the factor :math:`c > 0` unknown.
Build it with ``from_data(..., noise_scale="unknown")`` of ``BGTLSPosterior``,
``BTLSPosterior`` or ``NormalPriorTLSPosterior``.

Derivation
----------
The B-GTLS kernel is :math:`\exp(-Q(\theta)/2)` times the prior, with the standardised
residual sum :math:`Q(\theta) = \sum_i r_i^2 / t^T\Sigma_i t`, :math:`r_i = d_i^T t`
(thesis Corollary 1: :math:`t^T\Omega t / t^T\Sigma t = -Q/2` for
:math:`\Omega = -\tfrac12 D^TD`). With :math:`\Sigma_i \to c\Sigma_i` the residuals are
:math:`\mathcal N(0, c\,s_i)`, so the likelihood of the N residuals is
:math:`c^{-N/2}\exp(-Q/(2c))`: the kernel with the hidden true rows integrated out under a
flat prior (profiling them instead would give :math:`c^{-N(m+1)/2}`, whose maximiser
:math:`Q/(N(m+1))` is the classical inconsistent functional-model estimate). With the
prior :math:`p(c) \propto c^{-a_0-1} e^{-b_0/c}` -- inverse-gamma
:math:`\mathrm{IG}(a_0, b_0)`, or Jeffreys' :math:`1/c` (:math:`a_0 = b_0 = 0`) --

.. math::

    p(\theta \mid D) \propto p_0(\theta)\int_0^\infty c^{-a_0 - N/2 - 1}
        e^{-(b_0 + Q(\theta)/2)/c}\,dc
    \propto p_0(\theta)\,\Big(b_0 + \tfrac12 Q(\theta)\Big)^{-(a_0 + N/2)},

for Jeffreys :math:`Q(\theta)^{-N/2}`: a power of the quadratic-ratio form
:math:`t^T D^TD t / t^T\Sigma t` (tested against quadrature over :math:`c` in
``tests/distributions/test_noise_scale.py``). A conjugate / Bingham prior matrix in
:math:`\Omega` and a Normal prior on :math:`\theta` are kept as given (they do not
scale with :math:`c`). With a flat prior the maximiser is the minimiser of :math:`Q`:
the GTLS / TLS estimate, unchanged (GTLS is scale-invariant); a Normal prior weighs
:math:`-\tfrac{N}{2}\log Q` instead of :math:`-Q/2` and the MAP moves.

Given :math:`\theta`, :math:`c \sim \mathrm{IG}(a_0 + N/2, b_0 + Q(\theta)/2)`. With
:math:`\theta` integrated out by Laplace's method around :math:`\hat\theta` (each of the
m parameters takes :math:`c^{1/2}` from the Gaussian integral),

.. math:: c \mid D \;\approx\; \mathrm{IG}\big(a_0 + (N - m)/2,\; b_0 + Q(\hat\theta)/2\big),

exact for noise-free regressors and a flat prior (the normal linear model) and the
classical answer elsewhere: with Jeffreys' prior its equal-tailed interval is the
chi-square interval :math:`[Q/\chi^2_{N-m,(1+p)/2},\, Q/\chi^2_{N-m,(1-p)/2}]`.
:meth:`UnknownScalePosterior.scale_posterior` returns it as an
:class:`InverseGamma`.

The default interval of theta
-----------------------------
The EIV (sandwich) covariance of :mod:`bingham_bayes.approx.eiv` at the scale
:math:`\hat c = 1/E[1/c \mid D]` (``Q / (N - m)`` for Jeffreys, scipy.odr's
``res_var``): the curvature of the data term scales as :math:`1/c` and the EIV term
:math:`K_i` does not depend on :math:`c`, so :math:`V = \hat c H^{-1} + \hat c^2 H^{-1}
C H^{-1}` (H, C at the given :math:`\Sigma`), fused with a Normal prior as there; the
quantiles are Student-t with :math:`\nu_c = 2a_0 + N - m` degrees of freedom (the
uncertainty of :math:`\hat c`).

Without a Normal prior the small-sample correction of the known-scale default
(``_small_sample``: the uncertain denominator :math:`\hat M_{xx}` of the noisy
coefficients) is composed with it. Rule: each coefficient's known-scale correction,
evaluated at the noise :math:`\hat c\Sigma`, is a Student-t dof :math:`\nu_j`
(:math:`\max(1, (N - m)\hat\kappa_{j+}^2)` on each noisy coefficient; on an
error-free one the Welch-Satterthwaite dof of its normal and propagated parts;
:math:`\infty` where nothing is corrected), and the interval uses
:math:`t_\nu` quantiles with

.. math:: 1/\nu = 1/\nu_j + 1/\nu_c,

Satterthwaite's rule for a ratio over the product of two independent scaled
chi-square denominators (their relative variances :math:`2/\nu` add, to first
order). Deterministic, closed form. With a
Normal prior the correction is not applied (as for the known scale), so there
:math:`\nu = \nu_c`.
"""

from __future__ import annotations

import functools
import math
import warnings
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from .. import _linalg, _validate
from . import _fit_check, _interface
from ._exact import ExactQuadrature
from .inverse_gamma import InverseGamma, _positive
from .normal import Normal

__all__ = ["UnknownScalePosterior", "NOISE_SCALES"]

#: Values of ``from_data``'s ``noise_scale``.
NOISE_SCALES = ("known", "unknown")


def _as_scale_prior(scale_prior: Any) -> tuple[float, float, str]:
    if isinstance(scale_prior, str):
        if scale_prior.lower() == "jeffreys":
            return 0.0, 0.0, "jeffreys"
        raise ValueError(
            "`scale_prior` must be 'jeffreys' (p(c) proportional to 1/c, improper) or a "
            f"proper InverseGamma(shape, scale); got {scale_prior!r}"
        )
    if isinstance(scale_prior, InverseGamma):
        return scale_prior.shape, scale_prior.scale, repr(scale_prior)
    raise TypeError(
        "`scale_prior` must be 'jeffreys' or an InverseGamma(shape, scale); got "
        f"{type(scale_prior).__name__}"
    )


def check_option(noise_scale: Any, scale_prior: Any) -> None:
    """Validate ``noise_scale`` / ``scale_prior`` of ``from_data`` before any work."""
    if not isinstance(noise_scale, str) or noise_scale not in NOISE_SCALES:
        raise ValueError(f"`noise_scale` must be one of {NOISE_SCALES}; got {noise_scale!r}")
    if noise_scale == "known":
        if not (isinstance(scale_prior, str) and scale_prior == "jeffreys"):
            raise ValueError(
                "`scale_prior` applies only with noise_scale='unknown' (the noise is taken as "
                "given otherwise)"
            )
        return
    _as_scale_prior(scale_prior)


class UnknownScalePosterior(ExactQuadrature):
    r"""A B-(G)TLS posterior with the noise known up to a factor, the factor integrated out.

    Built by ``BGTLSPosterior.from_data(..., noise_scale="unknown")`` (and the same option
    of ``BTLSPosterior`` / ``NormalPriorTLSPosterior``); the given noise covariance is
    :math:`\Sigma`, the model's is :math:`c\Sigma` with :math:`c` unknown (module
    docstring for the derivation).

    Parameters
    ----------
    base : BGTLSPosterior, BTLSPosterior or NormalPriorTLSPosterior
        The posterior at the given noise (:math:`c = 1`), without forgetting weights.
    scale_prior : "jeffreys" or InverseGamma, optional
        Prior of :math:`c`: Jeffreys' :math:`1/c` (default; improper, needs N > m) or a
        proper inverse-gamma.

    Attributes
    ----------
    space : str
        Where :meth:`log_kernel` lives.

    Raises
    ------
    ValueError
        For rows with forgetting weights, an exact fit (:math:`Q = 0`), or too few rows
        for a proper posterior of :math:`c` (N <= m with Jeffreys' prior, the message
        naming ``scale_prior``).

    Notes
    -----
    **What the members mean under the option.** :meth:`log_kernel` is the marginal
    :math:`p_0(\theta)(b_0 + Q(\theta)/2)^{-(a_0+N/2)}` in :math:`\theta` (Lebesgue,
    unnormalised; improper like the base posterior without a Normal prior).
    :meth:`map` is its maximiser (the GTLS / TLS estimate for a flat prior).
    :meth:`scale_posterior` is the posterior of :math:`c`. There is no ``direction``
    property: with :math:`c` integrated out the direction is not Bingham distributed;
    :meth:`conditional` gives the known-scale posterior at a fixed :math:`c` (default
    :math:`\hat c`), whose ``direction`` and ``sample`` are those given :math:`c`.
    :meth:`sample` draws :math:`\theta` from the marginal (c integrated out), exactly,
    where that is proper and m = 1 (a Normal prior: inverse CDF by quadrature).

    Examples
    --------
    Error bars too small by a factor 3 (variances by 9): the fit check flags them, the
    unknown-scale option recovers the factor and calibrated intervals.

    >>> import numpy as np
    >>> from bingham_bayes import BGTLSPosterior, simulate_eiv
    >>> Sigma = np.diag([0.09, 0.09])
    >>> D = simulate_eiv([0.8, 1.0], 100, Sigma=Sigma, intercept=True, rng=3)
    >>> given = Sigma / 9
    >>> BGTLSPosterior.from_data(D, given, intercept=True).fit_check().pvalue < 1e-3
    True
    >>> post = BGTLSPosterior.from_data(D, given, intercept=True, noise_scale="unknown")
    >>> lo, hi = post.scale_posterior().interval(0.95)
    >>> bool(lo < 9.0 < hi)
    True
    """

    space = "R^m (theta), Lebesgue measure; unnormalised, improper unless `is_proper`"

    def __init__(self, base: Any, *, scale_prior: Any = "jeffreys"):
        a0, b0, label = _as_scale_prior(scale_prior)
        d = _fit_check._ingredients(base)
        if isinstance(d, str):
            raise ValueError(f"noise_scale='unknown' does not apply here: {d}")
        N, m = d.n, d.m
        shape = a0 + 0.5 * (N - m)
        if label == "jeffreys" and N <= m:
            raise ValueError(
                f"noise_scale='unknown' with scale_prior='jeffreys' (improper) needs more rows "
                f"than parameters for a proper posterior of the scale: `D` has {N} row(s) for "
                f"{m} parameter(s); add rows or pass a proper scale_prior=InverseGamma(shape, "
                "scale)"
            )
        if shape <= 0:
            raise ValueError(
                f"too few rows for a proper posterior of the noise scale: shape a0 + (N - m)/2 "
                f"= {shape:.3g} <= 0 with {N} row(s), {m} parameter(s); add rows or give "
                "`scale_prior` a larger shape"
            )
        self._base = base
        self._d = d
        self._a0, self._b0, self._label = a0, b0, label
        self._m = m
        self._N = N
        self._prior = getattr(base, "prior", None)
        if not isinstance(self._prior, Normal):
            self._prior = None
        q, th = _fit_check._minimum(d)
        if not q > 0 and b0 == 0:
            raise ValueError(
                "the data fit the model exactly (Q = 0): the noise scale has no proper "
                "posterior under scale_prior='jeffreys'; pass a proper InverseGamma"
            )
        self._qmin, self._theta_flat = q, th

    # ------------------------------------------------------------------ state
    @property
    def dim(self) -> int:
        """Number of parameters ``m``."""
        return self._m

    @property
    def base(self) -> Any:
        """The posterior at the given noise (``c = 1``)."""
        return self._base

    @property
    def scale_prior(self) -> InverseGamma | str:
        """``"jeffreys"`` or the ``InverseGamma`` prior of ``c``."""
        return "jeffreys" if self._label == "jeffreys" else InverseGamma(self._a0, self._b0)

    @property
    def n_samples(self) -> int:
        """Number of data rows."""
        return self._N

    @property
    def prior(self) -> Any:
        """The base posterior's prior on theta."""
        return getattr(self._base, "prior", None)

    @property
    def is_proper(self) -> bool:
        """Whether :meth:`log_kernel` is integrable in theta (as the base posterior)."""
        return bool(self._base.is_proper)

    @property
    def has_intercept(self) -> bool:
        """Whether the last parameter is an intercept."""
        return bool(getattr(self._base, "_intercept", False))

    def __repr__(self) -> str:
        return (
            f"UnknownScalePosterior({type(self._base).__name__}, m={self._m}, "
            f"n_samples={self._N}, scale_prior={self._label})"
        )

    # ------------------------------------------------------------------ kernel
    def _q_derivs(self, th: np.ndarray, order: int):
        d = self._d
        if d.kind == "gram":
            return _linalg.ratio_derivatives(th, d.M, d.Sigma, order=order)
        if order == 0:
            return (-2.0 * np.asarray(_fit_check._linalg_rows_value(th, d.D, d.S)),)
        f, g, h = _linalg.rows_ratio_derivatives(th, d.D, d.S, np.ones(d.n))
        return -2.0 * f, -2.0 * g, -2.0 * h

    def _base_derivs(self, th: np.ndarray, order: int, *, jacobian: bool = True):
        from . import _btls_common as _c

        b = self._base
        if _fit_check._family(b) == "bgtls":
            return b._derivs(th, order)
        f = _c.rayleigh(th, b._Omega, order)
        if _fit_check._family(b) == "btls":
            if jacobian:
                f = tuple(x + y for x, y in zip(f, _c.jacobian_terms(th, order), strict=True))
            return f
        p = b.prior
        extra = [p.logpdf(th)]
        if order >= 1:
            extra.append(p.grad_logpdf(th))
        if order >= 2:
            extra.append(np.broadcast_to(-p.precision, th.shape + (self._m,)))
        return tuple(x + y for x, y in zip(f, extra, strict=True))

    def _kernel_derivs(self, th: np.ndarray, order: int, *, jacobian: bool = True):
        a = self._a0 + 0.5 * self._N
        base = self._base_derivs(th, order, jacobian=jacobian)
        q = self._q_derivs(th, order)
        u = np.asarray(self._b0 + 0.5 * np.asarray(q[0]))
        out = [base[0] + 0.5 * q[0] - a * np.log(u)]
        if order >= 1:
            out.append(base[1] + 0.5 * q[1] - a * (0.5 * q[1]) / u[..., None])
        if order >= 2:
            gq = 0.5 * q[1]
            out.append(
                base[2]
                + 0.5 * q[2]
                - a * (0.5 * q[2] / u[..., None, None])
                + a * gq[..., :, None] * gq[..., None, :] / (u**2)[..., None, None]
            )
        return tuple(out)

    def _as_theta(self, theta: ArrayLike) -> np.ndarray:
        th = _validate.as_finite_array(theta, "theta")
        if self._m == 1 and (th.ndim == 0 or th.shape[-1] != 1):
            th = th[..., None]
        if th.ndim == 0 or th.shape[-1] != self._m:
            raise ValueError(f"`theta` must have shape (..., {self._m}); got {th.shape}")
        return th

    def log_kernel(self, theta: ArrayLike) -> np.ndarray | float:
        r"""Unnormalised log marginal posterior of :math:`\theta` (c integrated out).

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors.

        Returns
        -------
        float or numpy.ndarray, shape (...)
            :math:`R(\theta) - (a_0 + N/2)\log(b_0 + Q(\theta)/2)`, with :math:`R` the
            base kernel without its data term (prior matrices, a Normal prior, the
            Jacobian of ``BTLSPosterior``'s density); Lebesgue measure on
            :math:`\mathbb R^m`.
        """
        (f,) = self._kernel_derivs(self._as_theta(theta), 0)
        f = np.asarray(f)
        return f[()] if f.ndim == 0 else f

    def residual_statistic(self, theta: ArrayLike) -> np.ndarray | float:
        r""":math:`Q(\theta) = \sum_i r_i^2 / t^T\Sigma_i t` at the given :math:`\Sigma`.

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors.

        Returns
        -------
        float or numpy.ndarray, shape (...)
            The statistic.
        """
        (q,) = self._q_derivs(self._as_theta(theta), 0)
        q = np.asarray(q)
        return q[()] if q.ndim == 0 else q

    # ------------------------------------------------------------------ estimates
    @functools.cached_property
    def _map(self) -> np.ndarray:
        flat = self._prior is None and not np.any(self._extra_matrix())
        if flat:
            return np.asarray(self._theta_flat, dtype=float)
        jac = _fit_check._family(self._base) != "btls"

        def fun(x):
            v, g, h = self._kernel_derivs(x, 2, jacobian=jac)
            return float(v), np.asarray(g), np.asarray(h)

        starts = [self._theta_flat] + ([] if self._prior is None else [self._prior.mean])
        best = max(
            (_linalg.damped_newton(fun, np.asarray(s, dtype=float)) for s in starts),
            key=lambda r: r.value,
        )
        return best.x

    def _extra_matrix(self) -> np.ndarray:
        """Return the prior matrix inside the base ``Omega`` (conjugate or Bingham), or 0."""
        b = self._base
        if _fit_check._family(b) == "btls":
            return 0.0 if b._prior is None else b._prior
        phi = getattr(b, "_phi", None)
        return 0.0 if phi is None else phi

    def map(self) -> np.ndarray:
        r"""Maximiser of :meth:`log_kernel` (for ``BTLSPosterior`` without the Jacobian).

        Returns
        -------
        numpy.ndarray, shape (m,)
            With a flat prior the GTLS / TLS estimate of the base posterior (unchanged:
            it minimises :math:`Q`); otherwise damped Newton from it and from the prior
            mean. For ``BTLSPosterior`` the mode of the direction's density mapped to
            theta, as its ``map()``.
        """
        return self._map.copy()

    def laplace(self) -> Normal:
        """Laplace approximation of :meth:`log_kernel` at :meth:`map`.

        Returns
        -------
        Normal
            Precision ``-hess log_kernel(map())``.
        """
        th = self._map
        h = np.asarray(self._kernel_derivs(th, 2)[2])
        return Normal.from_precision(th, -h)

    @functools.cached_property
    def _scale_post(self) -> InverseGamma:
        q = float(self.residual_statistic(self._map))
        return InverseGamma(self._a0 + 0.5 * (self._N - self._m), self._b0 + 0.5 * q)

    def scale_posterior(self) -> InverseGamma:
        r"""Posterior of the noise factor :math:`c` (the model's noise is :math:`c\Sigma`).

        Returns
        -------
        InverseGamma
            :math:`\mathrm{IG}(a_0 + (N-m)/2, b_0 + Q(\hat\theta)/2)` at :meth:`map`:
            theta integrated out by Laplace's method (exact for noise-free regressors and
            a flat prior; module docstring). With Jeffreys' prior its equal-tailed
            interval is the chi-square interval of ``res_var``.

        Notes
        -----
        Coverage of the 95 % interval of c, ``python benchmarks/bench_noise_model.py``
        (one regressor and an intercept, flat prior, Jeffreys' prior on c, 400 data sets
        per cell, binomial SE 0.011): 0.927-0.980 over the given Sigma 1/4, 1 and 4 times
        the true one, reliability 0.5 and 0.9, N = 50 and 500 (the method is
        scale-invariant, so the factor only changes the data sets drawn). It rests on the
        chi-square law of :math:`Q(\hat\theta)/c`, which is skewed at small N and low
        reliability (the ``nulls`` measurements in ``benchmarks/README.md``: at
        reliability 0.3, N = 20-50, the statistic falls below its 2.5 % chi-square
        quantile in 3.1-3.5 % of data sets and above its 97.5 % quantile in 0.6-1.1 %),
        so there the interval of c is shifted towards small values, its total coverage
        staying near nominal.
        """
        return self._scale_post

    def conditional(self, *, scale: float | None = None) -> Any:
        r"""Return the known-scale posterior at a fixed factor :math:`c` (noise :math:`c\Sigma`).

        Parameters
        ----------
        scale : float, optional
            :math:`c > 0`; default :math:`\hat c = 1/E[1/c \mid D]` (``res_var`` for
            Jeffreys' prior).

        Returns
        -------
        BGTLSPosterior, BTLSPosterior or NormalPriorTLSPosterior
            Of the base's class; its ``direction`` and ``sample`` are those given
            :math:`c`. Prior matrices are kept as given.
        """
        c = self._c_hat if scale is None else _positive(scale, "scale")
        b = self._base
        family = type(b)  # the base's class (no import of it: it imports this module)
        if _fit_check._family(b) == "bgtls":
            if b.heteroscedastic:
                D, S, w = b._rows
                out = family._from_rows(
                    D, c * S, w, prior=b.prior, n=b.n_samples, neff=b.effective_samples,
                    forgetting=b.forgetting,
                )
            else:
                phi = self._extra_matrix()
                Om = -0.5 * self._d.M + c * phi
                out = family(
                    Om, c * b._Sigma, prior=b.prior, n_samples=b.n_samples,
                    forgetting=b.forgetting,
                )
                out._phi = None if getattr(b, "_phi", None) is None else c * phi
            out._intercept = b._intercept
            return out
        if _fit_check._family(b) == "btls":
            phi = self._extra_matrix()
            Om = (b._Omega - phi) / c + phi
            return family(Om, noise_var=c * b.noise_var, n_samples=b.n_samples,
                                 prior=b._prior)
        return family(
            b._Omega / c, b.prior, noise_var=c * b.noise_var, n_samples=b._n
        )

    @property
    def _c_hat(self) -> float:
        sp = self._scale_post
        return sp.scale / sp.shape

    # ------------------------------------------------------------------ sampling
    def sample(
        self, shape: int | tuple[int, ...] = (), *, rng: np.random.Generator | int | None = None
    ) -> np.ndarray:
        r"""Exact draws of :math:`\theta` from the marginal (c integrated out), where proper.

        Parameters
        ----------
        shape : int or tuple of int, optional
            Sample shape; the result has shape ``shape + (m,)``.
        rng : numpy.random.Generator or int, optional
            Random generator or seed.

        Returns
        -------
        numpy.ndarray, shape ``shape + (m,)``
            Inverse-CDF draws on the exact quadrature of :meth:`log_kernel` (m = 1 with
            a Normal prior on theta).

        Raises
        ------
        NotImplementedError
            Elsewhere: sample ``conditional(c)`` (given c), or run MCMC on
            :meth:`log_kernel` (``samplers.run``).
        """
        shape = _validate.as_shape(shape)
        reason = self._sample_reason()
        if reason:
            raise NotImplementedError(
                f"no exact sampler of the unknown-scale marginal here ({reason}): use "
                "conditional(c).sample(...) for draws given c, or samplers.run on log_kernel"
            )
        gen = _validate.as_rng(rng)
        return self._exact1d.sample(math.prod(shape), gen).reshape(shape + (1,))

    def _sample_reason(self) -> str:
        if self._prior is None:
            return "no Normal prior on theta"
        if self._m != 1:
            return f"m = {self._m} > 1"
        return ""

    # ------------------------------------------------------------------ intervals
    def _eiv_normal_scaled(self) -> tuple[np.ndarray, np.ndarray]:
        from ._eiv import eiv_terms

        th = self._map
        terms = eiv_terms(self._base, th)
        c = self._c_hat
        q = self._q_derivs(th, 2)
        H_data = 0.5 * np.asarray(q[2])
        H = (terms["H"] - H_data) + H_data / c
        C = terms["C"]
        ev = np.linalg.eigvalsh(H)
        if not ev[0] > 1e-12 * max(abs(ev[-1]), np.finfo(float).tiny):
            raise _interface.EIVUnavailableError(
                f"the likelihood curvature at the MAP is not positive definite (smallest "
                f"eigenvalue {ev[0]:.3g}): no EIV (sandwich) covariance exists"
            )
        B = H + C
        prior = self._prior
        if prior is None:
            Hi = _linalg.cholesky_inverse(H)
            V = Hi + Hi @ C @ Hi
            return th, 0.5 * (V + V.T)
        P, mu = prior.precision, prior.mean
        BiH = np.linalg.solve(B, H)
        Qm = H @ BiH
        Qm = 0.5 * (Qm + Qm.T) + P
        g = P @ (th - mu)
        step = np.linalg.solve(Qm, BiH.T @ g - g)
        cov = _linalg.cholesky_inverse(Qm)
        return th + step, 0.5 * (cov + cov.T)

    def _interval_eiv(self, confidence, *, kind, size, rng):
        mean, cov = self._eiv_normal_scaled()
        nu = np.full(self._m, 2.0 * self._scale_post.shape)
        if self._prior is None:
            # small-sample denominator dof composed with the scale's (module docstring)
            from . import _small_sample

            nuj = _small_sample.equivalent_dofs(self._base, cov, scale=self._c_hat)
            nu = 1.0 / (1.0 / nu + 1.0 / nuj)
        z = stats.t.ppf(0.5 * (1.0 + confidence), nu)
        sd = np.sqrt(np.diag(cov))
        return mean - z * sd, mean + z * sd

    def _interval_laplace_us(self, confidence, *, kind, size, rng):
        return self.laplace().interval(confidence)

    _INTERVALS = {
        "eiv": _interval_eiv,
        "laplace": _interval_laplace_us,
        "quadrature": ExactQuadrature._interval_quadrature,
        "sample": ExactQuadrature._interval_sample,
    }

    def _default_interval_method(self) -> str:
        return "eiv"

    def _interval_fallback(self) -> str | None:
        return None

    def _interval_reason(self, method: str) -> str:
        if method in ("eiv", "laplace"):
            return ""
        if self._prior is None:
            return "the marginal is integrated exactly only with a Normal prior on theta"
        if method == "quadrature" and self._m > 2:
            return f"the exact quadrature is implemented for m <= 2 (m = {self._m})"
        if method == "sample":
            return self._sample_reason()
        return ""

    @property
    def interval_methods(self) -> tuple[str, ...]:
        """Names accepted by :meth:`interval`'s ``method``."""
        return _interface.available_interval_methods(self)

    def interval(
        self,
        confidence: float = 0.95,
        *,
        method: str | None = None,
        kind: str = "equal-tailed",
        size: int | None = None,
        rng: np.random.Generator | int | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        r"""Marginal interval of each parameter with the noise factor integrated out.

        Parameters
        ----------
        confidence : float, optional
            Probability content in (0, 1); default 0.95.
        method : {None, "eiv", "laplace", "quadrature", "sample"}, optional
            ``"eiv"`` (the default): Student-t quantiles of the EIV (sandwich) normal at
            the estimated scale :math:`\hat c`, :math:`2a_0 + N - m` degrees of freedom
            composed (flat prior) with the small-sample dof, :math:`1/\nu = 1/\nu_j +
            1/\nu_c` (module docstring). ``"laplace"``: normal quantiles of :meth:`laplace`.
            ``"quadrature"`` (Normal prior, m <= 2) / ``"sample"`` (Normal prior,
            m = 1): exact quantiles of :meth:`log_kernel`, which, like the base kernel,
            is too narrow where the regressors' reliability is low.
        kind : {"equal-tailed", "hdi"}, optional
            For the exact methods.
        size : int, optional
            Draws for ``"sample"``.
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
        EIVUnavailableError
            Where the EIV covariance does not exist.

        Notes
        -----
        Coverage of the default 95 % interval, ``python benchmarks/bench_noise_model.py``
        (``y = 1.0 x + 0.5``, true x N(0, 1), the same noise variance on x and y, flat
        prior, Jeffreys' prior on c, 400 data sets per cell, binomial SE 0.011), the
        given Sigma 1/4, 1 and 4 times the true one, reliability 0.5 and 0.9, N = 50 and
        500: slope 0.938-0.968, intercept 0.932-0.978. The method is scale-invariant (the
        same data with Sigma times any factor give the same intervals), so it inherits
        the calibration of the default EIV interval: trust it where that is calibrated
        (see ``BGTLSPosterior.interval``). Over the calibration map (``python -m
        papers.thesis calibration``, its unknown-scale rows; two correlated regressors,
        given noise 4 times the true one, 400 data sets per cell): ``BGTLSPosterior``
        with an intercept, flat prior, 0.925-0.973 in every cell of reliability 0.3-0.9
        by N = 50-2000 before the small-sample composition, which lifts the N = 50
        slopes at reliability 0.5 from 0.915, 0.927 to 0.938, 0.945 and at 0.3 from
        0.907, 0.905 to 0.932, 0.943 (intercept 0.978 at 0.5 and 0.983 at 0.3, median
        ``|err| / sd`` 0.64 and 0.48: conservative, as its first-order interval already is
        here; the map's run at commit e66fde9);
        ``NormalPriorTLSPosterior`` (weak prior, no composition) 0.935-0.968, and 0.917
        at reliability 0.3, N = 50. The interval of c covers 0.932-0.970 in every cell. The
        ``"laplace"`` and exact methods ignore the EIV term and are too narrow at low
        reliability, as for the known-scale posterior.
        """
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", _fit_check.NoiseModelWarning)
            return _interface.dispatch_interval(
                self, confidence, method, kind=kind, size=size, rng=rng
            )
