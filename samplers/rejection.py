"""Rejection sampling with an envelope ``M q`` that dominates the target.

Given an unnormalised target density ``p`` and a proposal density ``q`` that can be
sampled, with a bound ``M`` such that ``p(x) <= M q(x)`` everywhere, a proposal
``x ~ q`` is accepted with probability ``p(x) / (M q(x))``. Accepted points are
independent draws from ``p / Z``; the acceptance probability is ``Z / M``, so
``acceptance_rate * M`` estimates the normaliser ``Z`` of ``p``.

Everything is in log space: ``logdensity = log p``, ``proposal_logpdf = log q`` and
``log_bound = log M``. A sampled ``log p - log q - log M`` above ``ENVELOPE_TOL`` means
that the envelope does not dominate the target, and raises :class:`ValueError`
(silently accepting would sample the wrong distribution).

Two entry points share the algorithm:

- :func:`sample`: vectorised (``logdensity``, ``proposal_logpdf`` map ``(n, ...)``
  points to ``(n,)`` values), the fast way to get many exact draws;
- :func:`init` / :func:`step` / :func:`kernel`: one exact draw per step, for
  :func:`samplers.run` (``logdensity`` maps one point ``(m,)`` to a float), e.g. to put
  exact draws next to MCMC ones in the same ``InferenceData``.

Points outside the target's support (``logdensity`` returning ``-inf`` or NaN) are
rejected, so a target restricted to a region is sampled by giving ``-inf`` outside it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from samplers import _validate
from samplers.base import Kernel, LogDensity

__all__ = [
    "ENVELOPE_TOL",
    "RejectionResult",
    "RejectionState",
    "RejectionInfo",
    "EnvelopeError",
    "sample",
    "init",
    "step",
    "kernel",
]

#: Largest ``log p - log q - log M`` tolerated as rounding before the envelope is
#: declared not to dominate the target.
ENVELOPE_TOL = 1e-8

ProposalSampler = Callable[[np.random.Generator, int], np.ndarray]
BatchLogDensity = Callable[[np.ndarray], np.ndarray]


class EnvelopeError(ValueError):
    """The envelope ``M q`` is below the target ``p`` at a sampled point."""


@dataclass(frozen=True)
class RejectionResult:
    """Draws of :func:`sample` and how many proposals they took.

    Parameters
    ----------
    samples : numpy.ndarray, shape (size, ...)
        Independent draws from the normalised target.
    n_proposed : int
        Number of proposals evaluated.
    n_accepted : int
        Number of them accepted (at least ``size``; extras of the last batch are
        dropped from ``samples``).
    """

    samples: np.ndarray
    n_proposed: int
    n_accepted: int

    @property
    def acceptance_rate(self) -> float:
        """Fraction of proposals accepted, an estimate of ``Z / M``."""
        return self.n_accepted / self.n_proposed if self.n_proposed else math.nan

    @property
    def acceptance_rate_se(self) -> float:
        """Binomial standard error of :attr:`acceptance_rate`."""
        a = self.acceptance_rate
        return math.sqrt(a * (1.0 - a) / self.n_proposed) if self.n_proposed else math.nan


def _check_envelope(log_ratio: np.ndarray, x: np.ndarray) -> None:
    """Raise :class:`EnvelopeError` if a log acceptance ratio exceeds the tolerance."""
    worst = int(np.argmax(log_ratio))
    if log_ratio[worst] > ENVELOPE_TOL:
        raise EnvelopeError(
            "the envelope does not dominate the target: at the sampled point "
            f"{x[worst]} log p - log q - log_bound = {log_ratio[worst]:.6g} > 0; "
            "increase `log_bound` or use a heavier-tailed proposal"
        )


def _as_values(values: Any, n: int, name: str) -> np.ndarray:
    """Return the batch values of a log density as a float array of shape ``(n,)``."""
    arr = np.asarray(values, dtype=np.float64)
    if arr.shape != (n,):
        raise ValueError(f"`{name}` must map {n} points to shape ({n},); got shape {arr.shape}")
    return arr


def sample(
    logdensity: BatchLogDensity,
    size: int,
    *,
    proposal_sample: ProposalSampler,
    proposal_logpdf: BatchLogDensity,
    log_bound: float,
    rng: np.random.Generator | int | None = None,
    max_proposals: int | None = None,
) -> RejectionResult:
    """Draw ``size`` independent points from ``p / Z`` by vectorised rejection.

    Parameters
    ----------
    logdensity : callable
        ``log p``, unnormalised, vectorised: ``(n, ...) -> (n,)``. ``-inf`` (or NaN)
        outside the support.
    size : int
        Number of draws, ``>= 1``.
    proposal_sample : callable
        ``proposal_sample(rng, n) -> (n, ...)``, independent draws from ``q``.
    proposal_logpdf : callable
        ``log q``, normalised or not, vectorised: ``(n, ...) -> (n,)``.
    log_bound : float
        ``log M`` with ``p <= M q`` everywhere.
    rng : numpy.random.Generator or int, optional
        Seed or generator, passed to :func:`numpy.random.default_rng`.
    max_proposals : int, optional
        Give up after this many proposals; default ``max(10**7, 1000 * size)``.

    Returns
    -------
    RejectionResult
        Draws, shape ``(size, ...)``, and the acceptance rate.

    Raises
    ------
    TypeError
        If a function argument is not callable, ``size`` is not an integer, or
        ``rng`` cannot seed a generator.
    ValueError
        If ``size < 1``, ``log_bound`` is not finite, or a function returns the wrong
        shape.
    EnvelopeError
        A :class:`ValueError`: a sampled point has ``p > M q``.
    RuntimeError
        If ``max_proposals`` proposals gave fewer than ``size`` acceptances.

    Examples
    --------
    Standard normal restricted to ``x > 1``, proposing from the standard normal
    (``M = 1``; the acceptance rate estimates ``P(X > 1) = 0.159``):

    >>> import numpy as np
    >>> from samplers import rejection
    >>> res = rejection.sample(
    ...     lambda x: np.where(x[:, 0] > 1, -0.5 * x[:, 0] ** 2, -np.inf), 1000,
    ...     proposal_sample=lambda rng, n: rng.standard_normal((n, 1)),
    ...     proposal_logpdf=lambda x: -0.5 * x[:, 0] ** 2, log_bound=0.0, rng=0)
    >>> res.samples.shape, bool(res.samples.min() > 1)
    ((1000, 1), True)
    """
    for f, name in (
        (logdensity, "logdensity"),
        (proposal_sample, "proposal_sample"),
        (proposal_logpdf, "proposal_logpdf"),
    ):
        _validate.check_callable(f, name)
    size = _validate.as_int(size, "size", minimum=1)
    log_m = _as_log_bound(log_bound)
    if max_proposals is None:
        max_proposals = max(10**7, 1000 * size)
    max_proposals = _validate.as_int(max_proposals, "max_proposals", minimum=1)
    rng = _validate.as_generator(rng)

    accepted: list[np.ndarray] = []
    n_acc = n_prop = 0
    batch = size
    while n_acc < size:
        batch = min(batch, max_proposals - n_prop)
        if batch <= 0:
            raise RuntimeError(
                f"rejection sampling accepted {n_acc} of {n_prop} proposals, fewer than "
                f"`size` = {size} within `max_proposals`; the envelope is too loose"
            )
        x = np.asarray(proposal_sample(rng, batch))
        if x.ndim < 1 or x.shape[0] != batch:
            raise ValueError(
                f"`proposal_sample(rng, {batch})` must return shape ({batch}, ...); "
                f"got shape {x.shape}"
            )
        lp = _as_values(logdensity(x), batch, "logdensity")
        lq = _as_values(proposal_logpdf(x), batch, "proposal_logpdf")
        lp = np.where(np.isnan(lp), -np.inf, lp)
        with np.errstate(invalid="ignore"):
            log_ratio = lp - lq - log_m
        # -inf - (-inf) is NaN: a point outside both supports, rejected.
        log_ratio = np.where(np.isnan(log_ratio), -np.inf, log_ratio)
        _check_envelope(log_ratio, x)
        keep = np.log1p(-rng.random(batch)) < log_ratio
        n_prop += batch
        k = int(np.count_nonzero(keep))
        n_acc += k
        if k:
            accepted.append(x[keep])
        # Next batch: the expected number of proposals still needed, plus 10 %.
        rate = max(n_acc, 1) / n_prop
        batch = int(min(10**6, math.ceil(1.1 * max(size - n_acc, 1) / rate) + 16))
    samples = np.concatenate(accepted, axis=0)[:size]
    return RejectionResult(samples, n_prop, n_acc)


def _as_log_bound(log_bound: Any) -> float:
    """Return ``log_bound`` as a finite float."""
    if isinstance(log_bound, bool) or not isinstance(
        log_bound, int | float | np.integer | np.floating
    ):
        raise TypeError(f"`log_bound` must be a real number; got {type(log_bound).__name__}")
    value = float(log_bound)
    if not math.isfinite(value):
        raise ValueError(f"`log_bound` must be finite; got {log_bound!r}")
    return value


@dataclass(frozen=True)
class RejectionState:
    """State of the one-draw-per-step rejection kernel.

    Parameters
    ----------
    position : numpy.ndarray, shape (m,)
        Last exact draw (the starting point before the first step).
    logdensity : float
        Log target density at ``position``.
    """

    position: np.ndarray
    logdensity: float


@dataclass(frozen=True)
class RejectionInfo:
    """What one rejection step did.

    Parameters
    ----------
    n_proposals : int
        Proposals drawn to get this draw; ``1 / mean(n_proposals)`` estimates the
        acceptance rate.
    """

    n_proposals: int


def init(position: ArrayLike, logdensity: LogDensity) -> RejectionState:
    """Start the rejection kernel (the starting point does not affect the draws).

    Parameters
    ----------
    position : array_like, shape (m,)
        Any point with finite log density.
    logdensity : callable
        Unnormalised log density on R^m, ``(m,) -> float``.

    Returns
    -------
    RejectionState
        The initial state.

    Raises
    ------
    TypeError
        If ``logdensity`` is not callable.
    ValueError
        If ``position`` is not a finite vector or ``logdensity`` is not finite there.
    """
    x = _validate.as_position(position)
    return RejectionState(x, _validate.initial_logdensity(logdensity, x))


def step(
    rng: np.random.Generator,
    state: RejectionState,
    logdensity: LogDensity,
    *,
    proposal_sample: ProposalSampler,
    proposal_logpdf: BatchLogDensity,
    log_bound: float,
    max_proposals: int = 10**6,
) -> tuple[RejectionState, RejectionInfo]:
    """Draw one exact point by rejection, proposing one point at a time.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness.
    state : RejectionState
        Current state (only its shape is used).
    logdensity : callable
        Unnormalised log density on R^m, ``(m,) -> float``.
    proposal_sample : callable
        ``proposal_sample(rng, 1) -> (1, m)``.
    proposal_logpdf : callable
        ``(1, m) -> (1,)``, ``log q``.
    log_bound : float
        ``log M`` with ``p <= M q``.
    max_proposals : int, optional
        Give up after this many proposals. Default ``10**6``.

    Returns
    -------
    state : RejectionState
        The new draw.
    info : RejectionInfo
        Number of proposals it took.

    Raises
    ------
    EnvelopeError
        A :class:`ValueError`: a sampled point has ``p > M q``.
    RuntimeError
        If no proposal was accepted within ``max_proposals``.
    """
    for n in range(1, max_proposals + 1):
        x = np.asarray(proposal_sample(rng, 1), dtype=np.float64)
        if x.size != state.position.size:
            raise ValueError(
                f"`proposal_sample(rng, 1)` must return shape (1, {state.position.size}); "
                f"got shape {x.shape}"
            )
        x = x.reshape(state.position.shape)
        lp = _validate.step_logdensity(logdensity, x)
        if lp == -math.inf:
            continue
        lq = float(np.asarray(proposal_logpdf(x[None])).reshape(()))
        log_ratio = lp - lq - log_bound
        if log_ratio != log_ratio:  # NaN from lq = +inf etc.
            raise ValueError(f"`proposal_logpdf` returned {lq!r} at the sampled point {x}")
        _check_envelope(np.array([log_ratio]), x[None])
        if math.log1p(-rng.random()) < log_ratio:
            return RejectionState(x, lp), RejectionInfo(n)
    raise RuntimeError(
        f"no proposal accepted in `max_proposals` = {max_proposals} tries; "
        "the envelope is too loose or misses the target's support"
    )


def kernel(
    *,
    proposal_sample: ProposalSampler,
    proposal_logpdf: BatchLogDensity,
    log_bound: float,
    max_proposals: int = 10**6,
) -> Kernel:
    """Build the rejection kernel for :func:`samplers.run`: one exact draw per step.

    The chains of :func:`samplers.run` are then independent exact samples (warm-up and
    thinning are unnecessary; pass ``warmup=0``), which gives exact draws the same
    ``InferenceData`` layout as MCMC ones.

    Parameters
    ----------
    proposal_sample : callable
        ``proposal_sample(rng, n) -> (n, m)``.
    proposal_logpdf : callable
        ``(n, m) -> (n,)``, ``log q``.
    log_bound : float
        ``log M`` with ``p <= M q``.
    max_proposals : int, optional
        Give up after this many proposals for one draw. Default ``10**6``.

    Returns
    -------
    Kernel
        ``init`` and ``step`` with the envelope bound.

    Raises
    ------
    TypeError
        If a function argument is not callable.
    ValueError
        If ``log_bound`` is not finite or ``max_proposals < 1``.
    """
    _validate.check_callable(proposal_sample, "proposal_sample")
    _validate.check_callable(proposal_logpdf, "proposal_logpdf")
    log_m = _as_log_bound(log_bound)
    max_proposals = _validate.as_int(max_proposals, "max_proposals", minimum=1)

    def _step(
        rng: np.random.Generator,
        state: RejectionState,
        logdensity: LogDensity,
        adapt: bool,
    ) -> tuple[RejectionState, RejectionInfo]:
        return step(
            rng,
            state,
            logdensity,
            proposal_sample=proposal_sample,
            proposal_logpdf=proposal_logpdf,
            log_bound=log_m,
            max_proposals=max_proposals,
        )

    return Kernel("rejection", init, _step)
