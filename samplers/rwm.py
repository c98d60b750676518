r"""Random-walk Metropolis with a Haario-style adaptive proposal covariance.

The proposal is ``y = x + L z`` with ``z ~ N(0, I_m)`` and ``L L' = C``. During warm-up
(``adapt=True``) ``C`` follows the adaptive Metropolis rule of Haario, Saksman and
Tamminen (2001),

.. math::

    C_t = s_m \left(\widehat{\operatorname{Cov}}(x_{t_0}, \dots, x_{t-1})
          + \varepsilon \bar\sigma^2 I_m\right), \qquad s_m = 2.38^2 / m,

where :math:`\bar\sigma^2` is the mean of the diagonal of the empirical covariance (a
scale-free form of Haario's :math:`\varepsilon I_m`). After warm-up (``adapt=False``)
``C`` is frozen, so the draws kept by :func:`samplers.run` come from a time-homogeneous
Metropolis chain that leaves the target invariant.

Deviation from Haario et al.: the covariance is estimated from the positions after the
first ``adapt_start`` steps only (their estimate uses the whole history), so that the
transient of a chain started far from the mode does not inflate the proposal; the
adapted ``C`` is used once ``adapt_start`` of those positions have been collected, that
is from step ``2 * adapt_start`` of warm-up on. Before that ``C`` is the initial ``cov``.

References
----------
H. Haario, E. Saksman, J. Tamminen (2001), "An adaptive Metropolis algorithm",
Bernoulli 7(2), 223-242.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import numpy as np
from numpy.typing import ArrayLike

from samplers import _validate
from samplers.base import Kernel, LogDensity

__all__ = ["RWMState", "RWMInfo", "init", "step", "kernel"]

#: Haario's scale factor numerator: ``s_m = 2.38**2 / m`` (Gelman, Roberts, Gilks 1996).
HAARIO_SCALE = 2.38**2


@dataclass(frozen=True)
class RWMState:
    """State of a random-walk Metropolis chain.

    Parameters
    ----------
    position : numpy.ndarray, shape (m,)
        Current point.
    logdensity : float
        Log density at ``position``.
    chol : numpy.ndarray, shape (m, m)
        Lower Cholesky factor of the current proposal covariance.
    count : int
        Number of adaptive (warm-up) steps taken.
    n_stat : int
        Number of positions in the running mean and covariance.
    mean : numpy.ndarray, shape (m,)
        Running mean of the collected positions.
    m2 : numpy.ndarray, shape (m, m)
        Running sum of outer products of deviations from the mean (Welford).
    """

    position: np.ndarray
    logdensity: float
    chol: np.ndarray
    count: int
    n_stat: int
    mean: np.ndarray
    m2: np.ndarray

    @property
    def proposal_cov(self) -> np.ndarray:
        """Current proposal covariance ``chol @ chol.T``, shape ``(m, m)``."""
        return self.chol @ self.chol.T


@dataclass(frozen=True)
class RWMInfo:
    """What one random-walk Metropolis step did.

    Parameters
    ----------
    accepted : bool
        Whether the proposal was accepted.
    acceptance_rate : float
        Metropolis acceptance probability ``min(1, p(y) / p(x))`` of the proposal.
    """

    accepted: bool
    acceptance_rate: float


def init(position: ArrayLike, logdensity: LogDensity, *, cov: ArrayLike | None = None) -> RWMState:
    """Start a random-walk Metropolis chain.

    Parameters
    ----------
    position : array_like, shape (m,)
        Starting point; must be finite with finite log density.
    logdensity : callable
        Unnormalised log density on R^m (Lebesgue measure), ``(m,) -> float``.
    cov : array_like, shape (m, m), optional
        Initial proposal covariance, symmetric positive definite. Default
        ``2.38**2 / m * I``, optimal for a standard normal target; pass a scale that
        fits the target (e.g. a Laplace covariance times ``2.38**2 / m``).

    Returns
    -------
    RWMState
        The initial state.

    Raises
    ------
    TypeError
        If ``logdensity`` is not callable.
    ValueError
        If ``position`` is not a finite vector, ``logdensity`` is not a finite real
        scalar there, or ``cov`` is not symmetric positive definite of shape ``(m, m)``.
    """
    x = _validate.as_position(position)
    m = x.shape[0]
    if cov is None:
        chol = math.sqrt(HAARIO_SCALE / m) * np.eye(m)
    else:
        chol = _validate.as_covariance(cov, m, "cov")
    lp = _validate.initial_logdensity(logdensity, x)
    return RWMState(x, lp, chol, 0, 0, np.zeros(m), np.zeros((m, m)))


def step(
    rng: np.random.Generator,
    state: RWMState,
    logdensity: LogDensity,
    *,
    adapt: bool = False,
    adapt_start: int = 100,
    scale: float | None = None,
    eps: float = 1e-6,
) -> tuple[RWMState, RWMInfo]:
    """Make one random-walk Metropolis transition, adapting the proposal if asked.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of randomness.
    state : RWMState
        Current state.
    logdensity : callable
        Unnormalised log density on R^m, ``(m,) -> float``. NaN counts as ``-inf``.
    adapt : bool, optional
        Update the running covariance and the proposal (warm-up only). Default False.
    adapt_start : int, optional
        Adaptive steps ignored before the running covariance starts, and positions
        collected before it is used. Default 100.
    scale : float, optional
        Factor ``s`` multiplying the empirical covariance; default ``2.38**2 / m``.
    eps : float, optional
        Relative regularisation of the empirical covariance. Default ``1e-6``.

    Returns
    -------
    state : RWMState
        The new state.
    info : RWMInfo
        Whether the proposal was accepted and its acceptance probability.

    Raises
    ------
    ValueError
        If ``logdensity`` returns ``+inf`` at the proposal.
    """
    x = state.position
    m = x.shape[0]
    y = x + state.chol @ rng.standard_normal(m)
    lp_y = _validate.step_logdensity(logdensity, y)
    log_ratio = lp_y - state.logdensity
    accept_prob = 1.0 if log_ratio >= 0 else math.exp(log_ratio)
    # log(1 - U) with U in [0, 1) is finite and has the law of log U.
    accepted = True if log_ratio >= 0 else bool(math.log1p(-rng.random()) < log_ratio)
    if accepted:
        x, lp = y, lp_y
    else:
        lp = state.logdensity
    info = RWMInfo(accepted, accept_prob)
    if not adapt:
        if not accepted:
            return state, info
        return (
            RWMState(x, lp, state.chol, state.count, state.n_stat, state.mean, state.m2),
            info,
        )

    count = state.count + 1
    n_stat, mean, m2, chol = state.n_stat, state.mean, state.m2, state.chol
    if count > adapt_start:
        # Welford's update of the running mean and sum of squared deviations.
        n_stat += 1
        delta = x - mean
        mean = mean + delta / n_stat
        m2 = m2 + np.outer(delta, x - mean)
        if n_stat >= max(adapt_start, 2):
            emp = m2 / (n_stat - 1)
            level = float(np.trace(emp)) / m
            if level > 0:
                s = HAARIO_SCALE / m if scale is None else scale
                try:
                    chol = np.linalg.cholesky(s * (emp + eps * level * np.eye(m)))
                except np.linalg.LinAlgError:  # pragma: no cover - eps keeps it PD
                    chol = state.chol
    return RWMState(x, lp, chol, count, n_stat, mean, m2), info


def kernel(
    *,
    cov: ArrayLike | None = None,
    adapt_start: int = 100,
    scale: float | None = None,
    eps: float = 1e-6,
) -> Kernel:
    """Build the random-walk Metropolis kernel for :func:`samplers.run`.

    Parameters
    ----------
    cov : array_like, shape (m, m), optional
        Initial proposal covariance; see :func:`init`.
    adapt_start : int, optional
        See :func:`step`. Default 100.
    scale : float, optional
        See :func:`step`; default ``2.38**2 / m``.
    eps : float, optional
        See :func:`step`. Default ``1e-6``.

    Returns
    -------
    Kernel
        ``init`` and ``step`` with these settings bound.

    Raises
    ------
    TypeError
        If ``adapt_start`` is not an integer or ``scale`` / ``eps`` are not numbers.
    ValueError
        If ``adapt_start < 1``, ``scale <= 0`` or ``eps < 0``, or if ``cov`` is not a
        finite square symmetric positive definite matrix.

    Examples
    --------
    >>> import numpy as np
    >>> import samplers
    >>> idata = samplers.run(lambda x: -0.5 * x @ x, np.zeros(2), kernel=samplers.rwm.kernel(),
    ...                      draws=200, warmup=200, rng=0, progress=False)
    >>> idata.posterior["x0"].shape
    (4, 200)
    """
    adapt_start = _validate.as_int(adapt_start, "adapt_start", minimum=1)
    if scale is not None:
        scale = _positive(scale, "scale")
    eps = _positive(eps, "eps", allow_zero=True)
    if cov is not None:
        arr = _validate.as_finite(cov, "cov")
        if arr.ndim != 2 or arr.shape[0] != arr.shape[1] or arr.shape[0] < 1:
            raise ValueError(f"`cov` must be a square matrix of shape (m, m); got {arr.shape}")
        _validate.as_covariance(arr, arr.shape[0], "cov")
        cov = arr

    def _init(position: np.ndarray, logdensity: LogDensity) -> RWMState:
        if cov is not None and np.shape(position) != (cov.shape[0],):
            raise ValueError(
                f"`init` must have m = {cov.shape[0]} entries to match `cov`; "
                f"got shape {np.shape(position)}"
            )
        return init(position, logdensity, cov=cov)

    _step = partial(step, adapt_start=adapt_start, scale=scale, eps=eps)

    def _kernel_step(
        rng: np.random.Generator, state: RWMState, logdensity: LogDensity, adapt: bool
    ) -> tuple[RWMState, RWMInfo]:
        return _step(rng, state, logdensity, adapt=adapt)

    return Kernel("rwm", _init, _kernel_step)


def _positive(value: float, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float, raising unless it is a positive (or zero) real."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise TypeError(f"`{name}` must be a real number; got {type(value).__name__}")
    out = float(value)
    ok = out >= 0 if allow_zero else out > 0
    if not (ok and math.isfinite(out)):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"`{name}` must be finite and {bound}; got {value!r}")
    return out
