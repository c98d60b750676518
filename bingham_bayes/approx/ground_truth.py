r"""Ground-truth posteriors and KL divergences.

``ground_truth(posterior)`` wraps a proper posterior in :math:`\theta` (Lebesgue measure
on :math:`\mathbb R^m`) with the normaliser of its ``log_kernel``
(``posterior.log_normalizer``):

* ``BTLSPosterior``: normalised exactly by the Bingham normaliser; exact i.i.d. samples.
  Its density has Cauchy-type tails, :math:`p(\theta) \sim |\theta|^{-(m+1)}`, so
  :math:`\theta` has no mean and :math:`KL(p \,\|\, q) = \infty` for every normal
  :math:`q` (the integrand grows like :math:`|\theta|^2 p(\theta)`); :math:`KL(q\,\|\,p)`
  is finite.
* ``NormalPriorTLSPosterior``: normalised by quadrature (m <= 2) or importance sampling
  (m > 2, with a standard error); Gaussian tails, both KL directions finite.
* ``BGTLSPosterior`` where proper (a Normal prior, or noise-free regressors): exactly
  (noise-free regressors), by quadrature (m <= 2) or by importance sampling.

:func:`kl` is the one KL divergence of the package: between two ``Bingham`` (closed form
in the exact normaliser), two ``Normal`` (closed form), and between a ground truth (or a
proper posterior, wrapped by :func:`ground_truth`) and a ``Normal``, either way round: by
quadrature for m <= 2, else by Monte Carlo (with its standard error).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .. import _validate
from ..distributions._marginals import integrate
from ..distributions.bgtls import BGTLSPosterior
from ..distributions.bingham import Bingham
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
        ``"quadrature"``, ``"monte carlo"`` or ``"analytic"`` (closed form; for two
        Bingham distributions in the exact normaliser).

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import Normal, NormalPriorTLSPosterior, kl, simulate_eiv
    >>> D = simulate_eiv([1.8], 30, Sigma=0.5, rng=1)
    >>> post = NormalPriorTLSPosterior.from_data(D, 0.5, prior=Normal([1.0], [[10.0]]))
    >>> r = kl(post.laplace(), post)  # KL(Laplace || exact posterior)
    >>> r.method, round(float(r), 4), bool(r.se < 1e-10)
    ('quadrature', 0.1339, True)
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
    posterior : BTLSPosterior, NormalPriorTLSPosterior or BGTLSPosterior
        A proper posterior (a ``BGTLSPosterior`` needs :attr:`~BGTLSPosterior.is_proper`).
    rng : numpy.random.Generator or int, optional
        For an importance-sampling normaliser (m > 2).
    size : int, optional
        Importance-sampling draws.

    Attributes
    ----------
    space : str
        ``"R^m (theta), Lebesgue measure"``.
    posterior : object
        The wrapped posterior.
    log_z : float
        Log normaliser of the posterior's ``log_kernel``
        (``posterior.log_normalizer()``).
    log_z_se : float
        Its error estimate (0 where exact, the quadrature's estimate, or the Monte
        Carlo standard error).
    heavy_tailed : bool
        True for the B-TLS density (Cauchy-type tails).

    Raises
    ------
    TypeError
        If ``posterior`` is not one of the posteriors above.
    ValueError
        If it is an improper ``BGTLSPosterior``.

    Examples
    --------
    The normalised density integrates to one (checked here by scipy's adaptive quadrature):

    >>> import numpy as np
    >>> from scipy import integrate
    >>> from bingham_bayes import Normal, NormalPriorTLSPosterior, ground_truth, simulate_eiv
    >>> D = simulate_eiv([1.8], 30, Sigma=0.5, rng=1)
    >>> post = NormalPriorTLSPosterior.from_data(D, 0.5, prior=Normal([1.0], [[10.0]]))
    >>> truth = ground_truth(post)
    >>> truth.normalizer_method, truth.heavy_tailed
    ('quadrature', False)
    >>> total, _ = integrate.quad(lambda t: truth.pdf([t]), -30.0, 30.0, points=[2.0],
    ...                           limit=200, epsabs=1e-13, epsrel=1e-12)
    >>> round(total, 10)
    1.0
    """

    space = "R^m (theta), Lebesgue measure"

    def __init__(self, posterior, *, rng=None, size: int = 200_000):
        if not isinstance(posterior, BTLSPosterior | NormalPriorTLSPosterior | BGTLSPosterior):
            raise TypeError(
                "`posterior` must be a BTLSPosterior, NormalPriorTLSPosterior or "
                f"BGTLSPosterior; got {type(posterior).__name__}"
            )
        if not posterior.is_proper:
            raise ValueError(
                "`posterior` is improper in theta (a flat or conjugate B-GTLS posterior with "
                "noise on the regressors): it has no ground truth in theta"
            )
        self.log_z, self.log_z_se = posterior.log_normalizer(size=size, rng=rng, return_se=True)
        self.heavy_tailed = isinstance(posterior, BTLSPosterior)
        self.posterior = posterior

    @property
    def dim(self) -> int:
        """Number of parameters ``m``."""
        return self.posterior.dim

    @property
    def normalizer_method(self) -> str:
        """How :attr:`log_z` was obtained: ``"exact"``, ``"quadrature"`` or ``"importance"``."""
        p = self.posterior
        if isinstance(p, BTLSPosterior) or (isinstance(p, BGTLSPosterior) and p._gaussian):
            return "exact"
        return "quadrature" if p.dim <= 2 else "importance"

    def log_kernel(self, theta: ArrayLike) -> np.ndarray | float:
        """Unnormalised log density: the posterior's ``log_kernel``.

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors.

        Returns
        -------
        float or numpy.ndarray
            ``posterior.log_kernel(theta)``.
        """
        return self.posterior.log_kernel(theta)

    def logpdf(self, theta: ArrayLike) -> np.ndarray | float:
        """Normalised log density.

        Parameters
        ----------
        theta : array_like, shape (..., m)
            Parameter vectors.

        Returns
        -------
        float or numpy.ndarray
            ``posterior.log_kernel(theta) - log_z``.
        """
        return self.posterior.log_kernel(theta) - self.log_z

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
        """Exact draws, where the posterior has an exact sampler.

        Parameters
        ----------
        shape : int or tuple of int, optional
            Sample shape.
        rng : numpy.random.Generator or int, optional
            Random generator or seed.

        Returns
        -------
        numpy.ndarray, shape ``shape + (m,)``
            ``posterior.sample(shape, rng=rng)``.

        Raises
        ------
        NotImplementedError
            Where the posterior has no exact sampler (the message names
            ``samplers.run``).
        """
        return self.posterior.sample(shape, rng=rng)


def ground_truth(posterior, *, rng=None, size: int = 200_000) -> GroundTruth:
    """Exactly normalised version of a posterior; see :class:`GroundTruth`.

    Parameters
    ----------
    posterior : BTLSPosterior, NormalPriorTLSPosterior or BGTLSPosterior
        A proper posterior.
    rng : numpy.random.Generator or int, optional
        For an importance-sampling normaliser (m > 2).
    size : int, optional
        Importance-sampling draws.

    Returns
    -------
    GroundTruth
        The normalised posterior.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import BTLSPosterior, ground_truth, simulate_eiv
    >>> D = simulate_eiv([1.8], 100, Sigma=0.1, rng=0)
    >>> truth = ground_truth(BTLSPosterior.from_data(D, 0.1))
    >>> truth.normalizer_method, truth.heavy_tailed  # exact; Cauchy-type tails in theta
    ('exact', True)
    """
    return GroundTruth(posterior, rng=rng, size=size)


def _quad_kl(logp, logq, weight_log, guide: Normal, tails=()) -> tuple[float, float]:
    """``int exp(weight_log) (logp - logq)`` by quadrature guided by ``guide`` (and tails)."""

    def f(x):
        w = weight_log(x)
        with np.errstate(invalid="ignore"):
            return np.where(w > -745.0, np.exp(w) * (logp(x) - logq(x)), 0.0)

    return integrate(f, guide.mean, guide.cov, tails=tails)


def _prior_tails(posterior) -> tuple:
    prior = getattr(posterior, "prior", None)
    return ((prior.mean, prior.cov),) if isinstance(prior, Normal) else ()


def kl(p, q, *, size: int = 200_000, rng=None) -> KLResult:
    r"""KL divergence :math:`KL(p \,\|\, q)`.

    Parameters
    ----------
    p, q : Bingham, Normal, GroundTruth or a proper posterior
        Supported pairs: two ``Bingham`` of the same dimension (closed form in the exact
        normaliser, on the sphere with surface measure); two ``Normal`` (closed form);
        one ``GroundTruth`` and one ``Normal``, in either order. A proper posterior
        (``BTLSPosterior``, ``NormalPriorTLSPosterior``, proper ``BGTLSPosterior``) in
        place of the ground truth is wrapped by :func:`ground_truth` (with ``size`` and
        ``rng`` for an importance-sampling normaliser).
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
        For an unsupported pair.
    ValueError
        If the dimensions differ, or a posterior is improper.

    Notes
    -----
    ``KL(q || truth)``: quadrature for m <= 2 guided by ``q`` (composite Gauss-Legendre
    rules out to 60 of its sd), else Monte Carlo from ``q``. ``KL(truth || q)``
    (Gaussian tails): quadrature for m <= 2 guided by the Laplace fit and, beyond, by a
    Normal prior (whose tails the posterior's are), else
    self-normalised importance sampling with the inflated Laplace fit as proposal.
    Bingham-Bingham: :meth:`Bingham.kl`; Normal-Normal: :meth:`Normal.kl`.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes import Bingham, kl
    >>> p, q = Bingham(np.diag([-5.0, -1.0, 0.0])), Bingham(np.diag([-4.0, -2.0, 0.0]))
    >>> r = kl(p, q)
    >>> bool(r.value > 0), r.method
    (True, 'analytic')
    """
    posteriors = (BTLSPosterior, NormalPriorTLSPosterior, BGTLSPosterior)
    if (isinstance(p, Bingham) and isinstance(q, Bingham)) or (
        isinstance(p, Normal) and isinstance(q, Normal)
    ):
        if p.dim != q.dim:
            raise ValueError(
                f"`p` and `q` must have the same dimension; got `p` of dim {p.dim} and "
                f"`q` of dim {q.dim}"
            )
        return KLResult(p.kl(q), 0.0, "analytic")
    rng = _validate.as_rng(rng)
    if isinstance(p, posteriors) and isinstance(q, Normal):
        p = ground_truth(p, rng=rng, size=size)
    elif isinstance(q, posteriors) and isinstance(p, Normal):
        q = ground_truth(q, rng=rng, size=size)
    if isinstance(p, Normal) and isinstance(q, GroundTruth):
        normal, truth, forward = p, q, False
    elif isinstance(p, GroundTruth) and isinstance(q, Normal):
        truth, normal, forward = p, q, True
    else:
        raise TypeError(
            "`p` and `q` must be two Bingham, two Normal, or one GroundTruth (or proper "
            f"posterior) and one Normal; got {type(p).__name__} and {type(q).__name__}"
        )
    m = truth.dim
    if normal.dim != m:
        n_name, t_name = ("p", "q") if normal is p else ("q", "p")
        raise ValueError(
            f"`p` and `q` must have the same dimension; got `{t_name}` of dim {m} and "
            f"`{n_name}` (the Normal) of dim {normal.dim}"
        )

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
        val, err = _quad_kl(logp, logq, logp, post.laplace(), _prior_tails(post))
        return KLResult(max(val, 0.0), err + truth.log_z_se, "quadrature")
    lap = post.laplace()
    prop = Normal(lap.mean, 1.5 * lap.cov)
    x = prop.sample((size,), rng=rng)
    lw = post.log_kernel(x) - prop.logpdf(x)
    w = np.exp(lw - lw.max())
    w /= w.sum()
    r = truth.logpdf(x) - normal.logpdf(x)
    val = float(np.sum(w * r))
    se = float(math.sqrt(np.sum(w**2 * (r - val) ** 2)))
    return KLResult(val, se, "monte carlo")
