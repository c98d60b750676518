r"""The inverse-gamma distribution of a positive scale (the noise factor ``c``).

:class:`InverseGamma` is the proper prior ``scale_prior=`` of the unknown-noise-scale
option and the posterior of ``c`` that
:meth:`~bingham_bayes.distributions.noise_scale.UnknownScalePosterior.scale_posterior`
returns (:mod:`.noise_scale`).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import optimize, special, stats

from .. import _validate
from . import _interface

__all__ = ["InverseGamma"]


def _positive(x: Any, name: str) -> float:
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (numbers.Real, np.floating)):
        raise TypeError(f"`{name}` must be a positive real number; got {type(x).__name__} {x!r}")
    v = float(x)
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"`{name}` must be a positive finite number; got {x!r}")
    return v


class InverseGamma:
    r"""Inverse-gamma distribution :math:`\mathrm{IG}(a, b)` of a positive scale.

    Density :math:`p(c) = \frac{b^a}{\Gamma(a)} c^{-a-1} e^{-b/c}` on :math:`(0, \infty)`
    w.r.t. Lebesgue measure (scipy's ``invgamma(a, scale=b)``). The prior of the noise
    scale for ``scale_prior=`` and the posterior that
    :meth:`UnknownScalePosterior.scale_posterior` returns.

    Parameters
    ----------
    shape : float
        :math:`a > 0`.
    scale : float
        :math:`b > 0`.

    Raises
    ------
    TypeError
        For a non-real parameter.
    ValueError
        For a parameter that is not positive and finite (:math:`a = b = 0` is the
        improper Jeffreys prior: pass ``scale_prior="jeffreys"`` for it).

    Examples
    --------
    >>> from bingham_bayes import InverseGamma
    >>> c = InverseGamma(24.0, 24.0)
    >>> lo, hi = c.interval(0.95)
    >>> bool(lo < 1.0 < hi), round(c.mode, 4)
    (True, 0.96)
    """

    space = "(0, inf) (the scale c), Lebesgue measure; normalised"

    def __init__(self, shape: float, scale: float):
        self._a = _positive(shape, "shape")
        self._b = _positive(scale, "scale")
        self._d = stats.invgamma(self._a, scale=self._b)

    @property
    def shape(self) -> float:
        """Shape :math:`a`."""
        return self._a

    @property
    def scale(self) -> float:
        """Scale :math:`b`."""
        return self._b

    @property
    def dim(self) -> int:
        """Dimension of a point (1)."""
        return 1

    @property
    def mean(self) -> float:
        r""":math:`b/(a-1)`; ``inf`` for :math:`a \le 1` (no finite mean)."""
        return self._b / (self._a - 1.0) if self._a > 1.0 else math.inf

    @property
    def mode(self) -> float:
        """Mode of the density in ``c`` (Lebesgue): :math:`b/(a+1)`."""
        return self._b / (self._a + 1.0)

    @property
    def median(self) -> float:
        """Median (the regularised incomplete gamma inverted to round-off)."""
        return float(self._d.ppf(0.5))

    @property
    def var(self) -> float:
        r""":math:`b^2/((a-1)^2(a-2))`; ``inf`` for :math:`a \le 2`."""
        a, b = self._a, self._b
        return b * b / ((a - 1.0) ** 2 * (a - 2.0)) if a > 2.0 else math.inf

    def __repr__(self) -> str:
        return f"InverseGamma(shape={self._a:.6g}, scale={self._b:.6g})"

    def logpdf(self, x: ArrayLike) -> np.ndarray | float:
        r"""Normalised log density; ``-inf`` outside (0, inf).

        Parameters
        ----------
        x : array_like
            Values of ``c``.

        Returns
        -------
        float or numpy.ndarray
            :math:`a\log b - \log\Gamma(a) - (a+1)\log c - b/c`.
        """
        x = _validate.as_real_array(x, "x")
        a, b = self._a, self._b
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.where(
                x > 0,
                a * math.log(b) - special.gammaln(a) - (a + 1.0) * np.log(np.where(x > 0, x, 1.0))
                - b / np.where(x > 0, x, 1.0),
                -np.inf,
            )
        return out[()] if out.ndim == 0 else out

    def pdf(self, x: ArrayLike) -> np.ndarray | float:
        """Density; see :meth:`logpdf`.

        Parameters
        ----------
        x : array_like
            Values of ``c``.

        Returns
        -------
        float or numpy.ndarray
            ``exp(logpdf(x))``.
        """
        return np.exp(self.logpdf(x))

    def cdf(self, x: ArrayLike) -> np.ndarray | float:
        r"""Distribution function :math:`Q(a, b/c)` (regularised upper incomplete gamma).

        Parameters
        ----------
        x : array_like
            Values of ``c``.

        Returns
        -------
        float or numpy.ndarray
            :math:`P(C \le x)`.
        """
        return self._d.cdf(_validate.as_real_array(x, "x"))

    def ppf(self, q: ArrayLike) -> np.ndarray | float:
        """Quantile function.

        Parameters
        ----------
        q : array_like
            Probabilities in [0, 1].

        Returns
        -------
        float or numpy.ndarray
            The quantiles.
        """
        return self._d.ppf(_validate.as_real_array(q, "q"))

    def sample(
        self, shape: int | tuple[int, ...] = (), *, rng: np.random.Generator | int | None = None
    ) -> np.ndarray:
        r"""Exact i.i.d. draws (:math:`b / G`, :math:`G \sim \mathrm{Gamma}(a, 1)`).

        Parameters
        ----------
        shape : int or tuple of int, optional
            Sample shape (the result has this shape).
        rng : numpy.random.Generator or int, optional
            Random generator or seed.

        Returns
        -------
        numpy.ndarray
            Draws of ``c``.
        """
        shape = _validate.as_shape(shape)
        gen = _validate.as_rng(rng)
        return self._b / gen.gamma(self._a, 1.0, size=shape)

    def interval(
        self, confidence: float = 0.95, *, kind: str = "equal-tailed"
    ) -> tuple[float, float]:
        """Interval of ``c`` holding ``confidence`` of the mass.

        Parameters
        ----------
        confidence : float, optional
            In (0, 1).
        kind : {"equal-tailed", "hdi"}, optional
            Central quantiles, or the highest-density interval (in ``c``, Lebesgue).

        Returns
        -------
        lower, upper : float
            Endpoints.

        Raises
        ------
        ValueError
            For ``confidence`` outside (0, 1) or an unknown ``kind``.
        """
        p = _interface.as_confidence(confidence, owner="InverseGamma.interval", stacklevel=3)
        if kind not in _interface.KINDS:
            raise ValueError(f"`kind` must be one of {_interface.KINDS}; got {kind!r}")
        if kind == "equal-tailed":
            lo, hi = self._d.ppf([(1.0 - p) / 2.0, (1.0 + p) / 2.0])
            return float(lo), float(hi)

        def width(u: float) -> float:
            return float(self._d.ppf(u + p) - self._d.ppf(u))

        res = optimize.minimize_scalar(
            width, bounds=(0.0, 1.0 - p), method="bounded", options={"xatol": 1e-12}
        )
        u = float(res.x)
        return float(self._d.ppf(u)), float(self._d.ppf(u + p))
