r"""Independence Metropolis-Hastings with a multivariate normal or Student-t proposal.

Proposals ``y ~ q`` are drawn independently of the current point ``x`` and accepted with
probability

.. math::

    \alpha(x, y) = \min\left(1, \frac{p(y)\, q(x)}{p(x)\, q(y)}\right)
                  = \min\left(1, \frac{w(y)}{w(x)}\right), \qquad w = p / q.

A good ``q`` is a Laplace or variational fit of the target, with heavier tails than the
target (a Student-t with a few degrees of freedom): if ``w`` is bounded the chain is
uniformly ergodic (Mengersen and Tweedie 1996); if not, it can stick in the tails. The
proposal is given by plain arrays (``mean``, ``cov``, ``df``), so this module knows
nothing of where the fit came from.

References
----------
K. L. Mengersen, R. L. Tweedie (1996), "Rates of convergence of the Hastings and
Metropolis algorithms", Annals of Statistics 24(1), 101-121.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from samplers import _validate
from samplers.base import Kernel, LogDensity

__all__ = [
    "Proposal",
    "IndependenceState",
    "IndependenceInfo",
    "proposal",
    "init",
    "step",
    "kernel",
]

_LOG_2PI = math.log(2.0 * math.pi)


@dataclass(frozen=True)
class Proposal:
    """A multivariate normal (``df = inf``) or Student-t distribution on R^m.

    Build it with :func:`proposal`, which checks the arguments.

    Parameters
    ----------
    mean : numpy.ndarray, shape (m,)
        Location.
    chol : numpy.ndarray, shape (m, m)
        Lower Cholesky factor of the scale matrix.
    df : float
        Degrees of freedom; ``inf`` for the normal distribution.
    """

    mean: np.ndarray
    chol: np.ndarray
    df: float

    @property
    def dim(self) -> int:
        """Dimension ``m``."""
        return int(self.mean.shape[0])

    @cached_property
    def _inv_chol(self) -> np.ndarray:
        return np.linalg.inv(self.chol)

    @cached_property
    def _log_norm(self) -> float:
        """Log normalising constant (everything but the quadratic-form term)."""
        m = self.dim
        half_logdet = float(np.sum(np.log(np.diag(self.chol))))
        if math.isinf(self.df):
            return -0.5 * m * _LOG_2PI - half_logdet
        nu = self.df
        return (
            math.lgamma(0.5 * (nu + m))
            - math.lgamma(0.5 * nu)
            - 0.5 * m * math.log(nu * math.pi)
            - half_logdet
        )

    def _log_kernel(self, maha2: np.ndarray | float) -> np.ndarray | float:
        """Log density as a function of the squared Mahalanobis distance."""
        if math.isinf(self.df):
            return self._log_norm - 0.5 * maha2
        return self._log_norm - 0.5 * (self.df + self.dim) * np.log1p(maha2 / self.df)

    def logpdf(self, x: ArrayLike) -> np.ndarray:
        """Log density w.r.t. Lebesgue measure on R^m.

        Parameters
        ----------
        x : array_like, shape (..., m)
            Points.

        Returns
        -------
        numpy.ndarray, shape (...)
            Log densities.
        """
        x = np.asarray(x, dtype=np.float64)
        if x.shape[-1:] != (self.dim,):
            raise ValueError(f"`x` must have shape (..., {self.dim}); got shape {x.shape}")
        z = (x - self.mean) @ self._inv_chol.T
        return np.asarray(self._log_kernel(np.sum(z * z, axis=-1)))

    def sample(self, rng: np.random.Generator, size: int) -> np.ndarray:
        """Draw independent points.

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of randomness.
        size : int
            Number of points.

        Returns
        -------
        numpy.ndarray, shape (size, m)
            The draws.
        """
        z = rng.standard_normal((size, self.dim))
        if not math.isinf(self.df):
            z = z / np.sqrt(rng.chisquare(self.df, size) / self.df)[:, None]
        return self.mean + z @ self.chol.T

    def draw_one(self, rng: np.random.Generator) -> tuple[np.ndarray, float]:
        """Draw one point together with its log density (cheaper than two calls).

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of randomness.

        Returns
        -------
        y : numpy.ndarray, shape (m,)
            The draw.
        logpdf : float
            ``self.logpdf(y)``.
        """
        z = rng.standard_normal(self.dim)
        if not math.isinf(self.df):
            z = z / math.sqrt(rng.chisquare(self.df) / self.df)
        return self.mean + self.chol @ z, float(self._log_kernel(float(z @ z)))


def proposal(mean: ArrayLike, cov: ArrayLike, *, df: float | None = None) -> Proposal:
    """Check and build a normal or Student-t proposal.

    Parameters
    ----------
    mean : array_like, shape (m,)
        Location (e.g. a posterior mode or variational mean).
    cov : array_like, shape (m, m)
        Symmetric positive definite matrix: the covariance of the normal, or the scale
        matrix of the Student-t (whose covariance is ``df / (df - 2) * cov`` for
        ``df > 2``), as in :func:`scipy.stats.multivariate_t`.
    df : float, optional
        Degrees of freedom of the Student-t; ``None`` (default) or ``inf`` give the
        normal.

    Returns
    -------
    Proposal
        The distribution.

    Raises
    ------
    TypeError
        If ``df`` is not a real number.
    ValueError
        If ``mean`` is not a finite vector, ``cov`` is not finite, of shape ``(m, m)``,
        symmetric and positive definite, or ``df <= 0``.
    """
    mu = _validate.as_mean(mean)
    chol = _validate.as_covariance(cov, mu.shape[0], "cov")
    return Proposal(mu, chol, _validate.as_df(df))


@dataclass(frozen=True)
class IndependenceState:
    """State of an independence Metropolis chain.

    Parameters
    ----------
    position : numpy.ndarray, shape (m,)
        Current point.
    logdensity : float
        Log target density at ``position``.
    logweight : float
        ``logdensity - proposal.logpdf(position)``.
    """

    position: np.ndarray
    logdensity: float
    logweight: float


@dataclass(frozen=True)
class IndependenceInfo:
    """What one independence Metropolis step did.

    Parameters
    ----------
    accepted : bool
        Whether the proposal was accepted.
    acceptance_rate : float
        Acceptance probability ``min(1, w(y) / w(x))`` of the proposal.
    """

    accepted: bool
    acceptance_rate: float


def init(position: ArrayLike, logdensity: LogDensity, proposal: Proposal) -> IndependenceState:
    """Start an independence Metropolis chain.

    Parameters
    ----------
    position : array_like, shape (m,)
        Starting point; must be finite with finite log density.
    logdensity : callable
        Unnormalised log density on R^m (Lebesgue measure), ``(m,) -> float``.
    proposal : Proposal
        The proposal distribution, from :func:`proposal`.

    Returns
    -------
    IndependenceState
        The initial state.

    Raises
    ------
    TypeError
        If ``proposal`` is not a :class:`Proposal` or ``logdensity`` is not callable.
    ValueError
        If ``position`` is not a finite vector of the proposal's dimension or
        ``logdensity`` is not finite there.
    """
    if not isinstance(proposal, Proposal):
        raise TypeError(
            f"`proposal` must be a samplers.independence.Proposal (see "
            f"samplers.independence.proposal); got {type(proposal).__name__}"
        )
    x = _validate.as_position(position)
    if x.shape != (proposal.dim,):
        raise ValueError(
            f"`position` must have shape ({proposal.dim},) to match the proposal; "
            f"got shape {x.shape}"
        )
    lp = _validate.initial_logdensity(logdensity, x)
    return IndependenceState(x, lp, lp - float(proposal.logpdf(x)))


def step(
    rng: np.random.Generator,
    state: IndependenceState,
    logdensity: LogDensity,
    proposal: Proposal,
) -> tuple[IndependenceState, IndependenceInfo]:
    """Make one independence Metropolis-Hastings transition.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness.
    state : IndependenceState
        Current state.
    logdensity : callable
        Unnormalised log density on R^m, ``(m,) -> float``. NaN counts as ``-inf``.
    proposal : Proposal
        The proposal used to build ``state``.

    Returns
    -------
    state : IndependenceState
        The new state.
    info : IndependenceInfo
        Whether the proposal was accepted and its acceptance probability.

    Raises
    ------
    ValueError
        If ``logdensity`` returns ``+inf`` at the proposal.
    """
    y, lq_y = proposal.draw_one(rng)
    lp_y = _validate.step_logdensity(logdensity, y)
    lw_y = lp_y - lq_y
    log_ratio = lw_y - state.logweight
    if log_ratio >= 0:
        return IndependenceState(y, lp_y, lw_y), IndependenceInfo(True, 1.0)
    accept_prob = math.exp(log_ratio)
    # log(1 - U) with U in [0, 1) is finite and has the law of log U.
    if math.log1p(-rng.random()) < log_ratio:
        return IndependenceState(y, lp_y, lw_y), IndependenceInfo(True, accept_prob)
    return state, IndependenceInfo(False, accept_prob)


def kernel(mean: ArrayLike, cov: ArrayLike, *, df: float | None = None) -> Kernel:
    """Build the independence Metropolis kernel for :func:`samplers.run`.

    Parameters
    ----------
    mean : array_like, shape (m,)
        Proposal location; see :func:`proposal`.
    cov : array_like, shape (m, m)
        Proposal covariance (normal) or scale matrix (Student-t); see :func:`proposal`.
    df : float, optional
        Student-t degrees of freedom; ``None`` (default) for a normal proposal.

    Returns
    -------
    Kernel
        ``init`` and ``step`` with the proposal bound; ``adapt`` is ignored.

    Raises
    ------
    TypeError, ValueError
        As :func:`proposal`.

    Examples
    --------
    >>> import numpy as np
    >>> import samplers
    >>> k = samplers.independence.kernel(np.zeros(2), np.eye(2), df=5)
    >>> idata = samplers.run(lambda x: -0.5 * x @ x, np.zeros(2), kernel=k,
    ...                      draws=200, warmup=0, rng=0, progress=False)
    >>> idata.posterior["x1"].shape
    (4, 200)
    """
    prop = proposal(mean, cov, df=df)

    def _init(position: np.ndarray, logdensity: LogDensity) -> IndependenceState:
        if np.shape(position) != (prop.dim,):
            raise ValueError(
                f"`init` must have m = {prop.dim} entries to match the proposal `mean`; "
                f"got shape {np.shape(position)}"
            )
        return init(position, logdensity, prop)

    def _step(
        rng: np.random.Generator,
        state: IndependenceState,
        logdensity: LogDensity,
        adapt: bool,
    ) -> tuple[IndependenceState, IndependenceInfo]:
        return step(rng, state, logdensity, prop)

    return Kernel("independence", _init, _step)
