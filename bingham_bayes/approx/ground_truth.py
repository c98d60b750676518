r"""Ground-truth posteriors and KL divergences of approximations to them.

``ground_truth(posterior)`` wraps a proper posterior in :math:`\theta` (Lebesgue measure
on :math:`\mathbb R^m`) with its exact normalisation:

* ``BTLSPosterior``: normalised exactly by the Bingham normaliser; exact i.i.d. samples.
  Its density has Cauchy-type tails, :math:`p(\theta) \sim |\theta|^{-(m+1)}`, so
  :math:`\theta` has no mean and :math:`KL(p \,\|\, q) = \infty` for every normal
  :math:`q` (the integrand grows like :math:`|\theta|^2 p(\theta)`); :math:`KL(q\,\|\,p)`
  is finite.
* ``NormalPriorTLSPosterior``: normalised by quadrature (m <= 2) or importance sampling
  (m > 2, with a standard error); Gaussian tails, both KL directions finite.

:func:`kl` computes either direction between a ground truth and a ``Normal``: by
quadrature for m <= 2, else by Monte Carlo (with its standard error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .. import _quadrature
from ..distributions.btls import BTLSPosterior, NormalPriorTLSPosterior
from ..distributions.normal import Normal

__all__ = ["GroundTruth", "KLResult", "ground_truth", "kl"]


@dataclass(frozen=True)
class KLResult:
    """A KL divergence with its error estimate.

    Attributes
    ----------
    value : float
        The divergence (``inf`` where it diverges).
    se : float
        Standard error (Monte Carlo) or the quadrature's error estimate; 0 where exact.
    method : str
        ``"quadrature"``, ``"monte carlo"`` or ``"analytic"``.
    """

    value: float
    se: float
    method: str

    def __float__(self) -> float:
        return float(self.value)


class GroundTruth:
    r"""An exactly normalised posterior density in :math:`\theta`.

    Parameters
    ----------
    posterior : BTLSPosterior or NormalPriorTLSPosterior
        The posterior.
    rng : numpy.random.Generator or int, optional
        For the importance-sampling normaliser (m > 2, normal prior).
    size : int, optional
        Importance-sampling draws.

    Attributes
    ----------
    space : str
        ``"R^m (theta), Lebesgue measure"``.
    log_z : float
        Log normaliser of the posterior's ``logpdf`` (0 for ``BTLSPosterior``, whose
        ``logpdf`` is already normalised).
    log_z_se : float
        Standard error of ``log_z``.
    """

    space = "R^m (theta), Lebesgue measure"

    def __init__(self, posterior, *, rng=None, size: int = 200_000):
        if isinstance(posterior, BTLSPosterior):
            self.log_z, self.log_z_se = 0.0, 0.0
            self.heavy_tailed = True
        elif isinstance(posterior, NormalPriorTLSPosterior):
            self.log_z, self.log_z_se = posterior.log_normalizer(size=size, rng=rng, return_se=True)
            self.heavy_tailed = False
        else:
            raise TypeError(
                "`posterior` must be a BTLSPosterior or NormalPriorTLSPosterior; got "
                f"{type(posterior).__name__}"
            )
        self.posterior = posterior

    @property
    def dim(self) -> int:
        """Number of parameters ``m``."""
        return self.posterior.dim

    def logpdf(self, theta: ArrayLike) -> np.ndarray | float:
        """Normalised log density.

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors.

        Returns
        -------
        float or numpy.ndarray
            ``posterior.logpdf(theta) - log_z``.
        """
        return self.posterior.logpdf(theta) - self.log_z

    def grid(self, n: int = 201, *, width: float = 8.0) -> tuple[list[np.ndarray], np.ndarray]:
        """Normalised density on a grid around the Laplace fit (m <= 2), for plots.

        Parameters
        ----------
        n : int, optional
            Points per axis.
        width : float, optional
            Half-width in Laplace standard deviations.

        Returns
        -------
        axes : list of numpy.ndarray
            Grid coordinates per parameter.
        density : numpy.ndarray, shape (n,) * m
            Density values.

        Raises
        ------
        ValueError
            If m > 2.
        """
        if self.dim > 2:
            raise ValueError(f"grid is available for m <= 2; here m = {self.dim}")
        lap = self.posterior.laplace()
        axes = [
            np.linspace(c - width * s, c + width * s, n)
            for c, s in zip(lap.mean, lap.std, strict=True)
        ]
        mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)
        return axes, np.exp(self.logpdf(mesh))

    def sample(self, shape=(), *, rng=None) -> np.ndarray:
        """Exact draws (``BTLSPosterior`` only).

        Parameters
        ----------
        shape : int or tuple of int, optional
            Sample shape.
        rng : numpy.random.Generator or int, optional
            Random generator or seed.

        Returns
        -------
        numpy.ndarray, shape ``shape + (m,)``
            Draws.

        Raises
        ------
        NotImplementedError
            For the normal-prior posterior, which has no exact sampler (use
            ``samplers`` MCMC).
        """
        if isinstance(self.posterior, BTLSPosterior):
            return self.posterior.sample(shape, rng=rng)
        raise NotImplementedError(
            "the normal-prior TLS posterior has no exact sampler; use the samplers package"
        )


def ground_truth(posterior, *, rng=None, size: int = 200_000) -> GroundTruth:
    """Exactly normalised version of a posterior; see :class:`GroundTruth`.

    Parameters
    ----------
    posterior : BTLSPosterior or NormalPriorTLSPosterior
        The posterior.
    rng : numpy.random.Generator or int, optional
        For importance sampling (normal prior, m > 2).
    size : int, optional
        Importance-sampling draws.

    Returns
    -------
    GroundTruth
        The normalised posterior.
    """
    return GroundTruth(posterior, rng=rng, size=size)


def _quad_kl(logp, logq, weight_log, guide: Normal) -> tuple[float, float]:
    """``int exp(weight_log) (logp - logq)`` by quadrature guided by ``guide``."""

    def f(x):
        w = weight_log(x)
        return np.where(w > -745.0, np.exp(w) * (logp(x) - logq(x)), 0.0)

    return _quadrature.integrate_peaked(f, guide.mean, guide.cov)


def kl(p, q, *, size: int = 200_000, rng=None) -> KLResult:
    r"""KL divergence :math:`KL(p \,\|\, q)` between a ground truth and a ``Normal``.

    Parameters
    ----------
    p, q : GroundTruth or Normal
        One ground truth and one ``Normal``, in either order.
    size : int, optional
        Monte Carlo draws where quadrature is not used.
    rng : numpy.random.Generator or int, optional
        Random generator for Monte Carlo.

    Returns
    -------
    KLResult
        Value and error estimate. ``KL(truth || q)`` for a ``BTLSPosterior`` truth is
        ``inf`` (Cauchy-type tails; see the module docstring).

    Raises
    ------
    TypeError
        If the arguments are not one ``GroundTruth`` and one ``Normal``.
    ValueError
        If the dimensions differ.

    Notes
    -----
    ``KL(q || truth)``: quadrature for m <= 2 guided by ``q``
    (:mod:`bingham_bayes._quadrature`), else Monte Carlo from ``q``. ``KL(truth || q)``
    (normal prior): quadrature for m <= 2 guided by the Laplace fit, else
    self-normalised importance sampling with the inflated Laplace fit as proposal.
    """
    rng = np.random.default_rng(rng)
    if isinstance(p, Normal) and isinstance(q, GroundTruth):
        normal, truth, forward = p, q, False
    elif isinstance(p, GroundTruth) and isinstance(q, Normal):
        truth, normal, forward = p, q, True
    else:
        raise TypeError(
            "`p` and `q` must be one GroundTruth and one Normal; got "
            f"{type(p).__name__} and {type(q).__name__}"
        )
    m = truth.dim
    if normal.dim != m:
        raise ValueError(f"the Normal must have dim {m}; got {normal.dim}")

    logp, logq = truth.logpdf, normal.logpdf

    if not forward:  # KL(q || p)
        if m <= 2:
            val, err = _quad_kl(logq, logp, logq, normal)
            return KLResult(max(val, 0.0), err + truth.log_z_se, "quadrature")
        x = normal.sample((size,), rng=rng)
        r = normal.logpdf(x) - truth.logpdf(x)
        se = float(np.std(r, ddof=1) / math.sqrt(size))
        return KLResult(float(np.mean(r)), math.hypot(se, truth.log_z_se), "monte carlo")
    # KL(p || q)
    if truth.heavy_tailed:
        return KLResult(math.inf, 0.0, "analytic")
    post = truth.posterior
    if m <= 2:
        val, err = _quad_kl(logp, logq, logp, post.laplace())
        return KLResult(max(val, 0.0), err + truth.log_z_se, "quadrature")
    lap = post.laplace()
    prop = Normal(lap.mean, 1.5 * lap.cov)
    x = prop.sample((size,), rng=rng)
    lw = post.logpdf(x) - prop.logpdf(x)
    w = np.exp(lw - lw.max())
    w /= w.sum()
    r = truth.logpdf(x) - normal.logpdf(x)
    val = float(np.sum(w * r))
    se = float(math.sqrt(np.sum(w**2 * (r - val) ** 2)))
    return KLResult(val, se, "monte carlo")
