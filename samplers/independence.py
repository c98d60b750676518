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

All chains of a batch advance together. The proposals do not depend on the chain's
state, so each chain draws them, with their log densities, a block of steps at a time
(:class:`samplers.base.RandomBlocks`); a step is then one batched log-density call and a
few elementwise operations.

:func:`sample` goes further: since nothing about a proposal depends on the chain, it
draws every proposal of every chain and evaluates the target on all of them in one
batched call; only the accept / reject scan, a comparison of log weights, stays
sequential. It is the fast path for a target that evaluates many points at once.

References
----------
K. L. Mengersen, R. L. Tweedie (1996), "Rates of convergence of the Hastings and
Metropolis algorithms", Annals of Statistics 24(1), 101-121.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from samplers import _validate
from samplers.base import Kernel, LogDensity, RandomBlocks, block_size, matvec, rowsum

__all__ = [
    "Proposal",
    "IndependenceState",
    "IndependenceInfo",
    "proposal",
    "init",
    "random",
    "step",
    "kernel",
    "IndependenceSample",
    "sample",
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

    Examples
    --------
    The Student-t log density agrees with scipy's:

    >>> import numpy as np
    >>> from scipy import stats
    >>> from samplers.independence import proposal
    >>> cov = np.array([[2.0, 0.5], [0.5, 1.0]])
    >>> q = proposal([1.0, -1.0], cov, df=4.0)
    >>> q.dim, q.df
    (2, 4.0)
    >>> x = np.array([[0.0, 0.0], [2.0, 1.0]])
    >>> ref = stats.multivariate_t(loc=[1.0, -1.0], shape=cov, df=4.0).logpdf(x)
    >>> bool(np.allclose(q.logpdf(x), ref, rtol=1e-12))
    True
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
            Log densities. The value at a point does not depend on the other points
            (batch-independent arithmetic, see :mod:`samplers.base`).
        """
        x = np.asarray(x, dtype=np.float64)
        if x.shape[-1:] != (self.dim,):
            raise ValueError(f"`x` must have shape (..., {self.dim}); got shape {x.shape}")
        flat = x.reshape(-1, self.dim)
        z = matvec(self._inv_chol, flat - self.mean)
        return np.asarray(self._log_kernel(rowsum(z * z))).reshape(x.shape[:-1])

    def draw(self, rng: np.random.Generator, size: int) -> tuple[np.ndarray, np.ndarray]:
        """Draw independent points together with their log densities.

        Uses ``rng.standard_normal((size, m))`` and, for the Student-t,
        ``rng.chisquare(df, size)``, in that order (see :meth:`from_normals`).

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of randomness.
        size : int
            Number of points.

        Returns
        -------
        y : numpy.ndarray, shape (size, m)
            The draws.
        logpdf : numpy.ndarray, shape (size,)
            ``self.logpdf(y)`` (computed from the normals, without a second solve).
        """
        return self.from_normals(*self.raw(rng, size))

    def raw(self, rng: np.random.Generator, size: int) -> tuple[np.ndarray, ...]:
        """Draw the random numbers behind ``size`` points (see :meth:`from_normals`).

        Parameters
        ----------
        rng : numpy.random.Generator
            Source of randomness.
        size : int
            Number of points.

        Returns
        -------
        tuple of numpy.ndarray
            ``(z,)`` with ``z = rng.standard_normal((size, m))`` for the normal; for the
            Student-t also ``rng.chisquare(df, size)``.
        """
        z = rng.standard_normal((size, self.dim))
        if math.isinf(self.df):
            return (z,)
        return z, rng.chisquare(self.df, size)

    def from_normals(
        self, z: np.ndarray, chi2: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Map standard normals (and chi-square draws) to points and their log densities.

        ``y = mean + L z / sqrt(chi2 / df)`` (``y = mean + L z`` for the normal), with
        batch-independent arithmetic (see :mod:`samplers.base`).

        Parameters
        ----------
        z : numpy.ndarray, shape (..., m)
            Standard normal draws.
        chi2 : numpy.ndarray, shape (...), optional
            Chi-square draws with ``df`` degrees of freedom; required for the Student-t.

        Returns
        -------
        y : numpy.ndarray, shape (..., m)
            The points.
        logpdf : numpy.ndarray, shape (...)
            ``self.logpdf(y)``.
        """
        if not math.isinf(self.df):
            z = z / np.sqrt(chi2 / self.df)[..., None]
        return self.mean + matvec(self.chol, z), np.asarray(self._log_kernel(rowsum(z * z)))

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
        return self.draw(rng, size)[0]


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

    Examples
    --------
    >>> import numpy as np
    >>> from samplers.independence import proposal
    >>> q = proposal(np.zeros(2), np.eye(2))  # df=None: the normal distribution
    >>> q.df, round(float(q.logpdf(np.zeros((1, 2)))[0]), 6)  # -log(2 pi)
    (inf, -1.837877)
    """
    mu = _validate.as_mean(mean)
    chol = _validate.as_covariance(cov, mu.shape[0], "cov")
    return Proposal(mu, chol, _validate.as_df(df))


@dataclass(frozen=True)
class IndependenceState:
    """State of ``n`` independence Metropolis chains.

    Parameters
    ----------
    position : numpy.ndarray, shape (n, m)
        Current points.
    logdensity : numpy.ndarray, shape (n,)
        Log target density at ``position``.
    logweight : numpy.ndarray, shape (n,)
        ``logdensity - proposal.logpdf(position)``.

    Examples
    --------
    >>> import numpy as np
    >>> from samplers import independence
    >>> def logp(x):
    ...     return -0.5 * np.sum(x**2, axis=-1)
    >>> q = independence.proposal(np.zeros(1), 2.0 * np.eye(1), df=5.0)
    >>> state = independence.init(np.zeros((4, 1)), logp, q)
    >>> state.position.shape, state.logdensity.shape, state.logweight.shape
    ((4, 1), (4,), (4,))
    >>> bool(np.allclose(state.logweight, state.logdensity - q.logpdf(state.position)))
    True
    """

    position: np.ndarray
    logdensity: np.ndarray
    logweight: np.ndarray


@dataclass(frozen=True)
class IndependenceInfo:
    """What one independence Metropolis step did, per chain.

    Parameters
    ----------
    accepted : numpy.ndarray of bool, shape (n,)
        Whether the proposal was accepted.
    acceptance_rate : numpy.ndarray, shape (n,)
        Acceptance probability ``min(1, w(y) / w(x))`` of the proposal.

    Examples
    --------
    Over many steps the mean acceptance probability estimates the acceptance rate:

    >>> import numpy as np
    >>> from samplers import independence
    >>> def logp(x):
    ...     return -0.5 * np.sum(x**2, axis=-1)
    >>> q = independence.proposal(np.zeros(1), 2.0 * np.eye(1), df=5.0)
    >>> state = independence.init(np.zeros((4, 1)), logp, q)
    >>> rand = independence.random(np.random.default_rng(0).spawn(4), state, q)
    >>> rates = []
    >>> for _ in range(500):
    ...     state, info = independence.step(rand, state, logp)
    ...     rates.append(info.acceptance_rate)
    >>> info.accepted.dtype, round(float(np.mean(rates)), 2)
    (dtype('bool'), 0.74)
    """

    accepted: np.ndarray
    acceptance_rate: np.ndarray


def init(positions: ArrayLike, logdensity: LogDensity, proposal: Proposal) -> IndependenceState:
    """Start ``n`` independence Metropolis chains.

    Parameters
    ----------
    positions : array_like, shape (n, m)
        Starting points; must be finite with finite log density.
    logdensity : callable
        Unnormalised log density on R^m (Lebesgue measure), batched:
        ``(k, m) -> (k,)``.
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
        If ``positions`` is not a finite array of shape ``(n, m)`` with the proposal's
        ``m``, or ``logdensity`` is not finite there (a
        :class:`samplers._validate.RowError` naming the row).
    """
    _check_proposal(proposal)
    x = _validate.as_batch(positions, "positions")
    if x.shape[1] != proposal.dim:
        raise ValueError(
            f"`positions` must have shape (n, {proposal.dim}) to match the proposal; "
            f"got shape {x.shape}"
        )
    lp = _validate.initial_logdensities(logdensity, x)
    return IndependenceState(x, lp, lp - proposal.logpdf(x))


def random(
    generators: Sequence[np.random.Generator], state: IndependenceState, proposal: Proposal
) -> RandomBlocks:
    """Random numbers for the chains of ``state``: per step a proposal and a log-uniform.

    Each chain draws blocks of :func:`samplers.base.block_size` steps from its generator:
    the numbers behind the proposals (:meth:`Proposal.raw`), then
    ``generator.random(size)``; they are turned into proposals, their log densities and
    log-uniforms for all chains at once.

    Parameters
    ----------
    generators : sequence of numpy.random.Generator
        One per chain.
    state : IndependenceState
        The chains (for their number).
    proposal : Proposal
        The proposal distribution.

    Returns
    -------
    RandomBlocks
        Per step: proposals ``(n, m)``, their log proposal densities ``(n,)`` and
        log-uniforms ``(n,)``.

    Raises
    ------
    ValueError
        If the number of generators is not the number of chains.
    """
    _check_proposal(proposal)
    _validate.check_generators(generators, state.position.shape[0])

    def draw(g: np.random.Generator, size: int) -> tuple[np.ndarray, ...]:
        return *proposal.raw(g, size), g.random(size)

    def transform(*raw: np.ndarray) -> tuple[np.ndarray, ...]:
        y, lq = proposal.from_normals(*raw[:-1])
        # log(1 - U) with U in [0, 1) is finite and has the law of log U.
        return y, lq, np.log1p(-raw[-1])

    return RandomBlocks(generators, draw, block_size(proposal.dim), transform=transform)


def step(
    random: RandomBlocks,
    state: IndependenceState,
    logdensity: LogDensity,
) -> tuple[IndependenceState, IndependenceInfo]:
    """Make one independence Metropolis-Hastings transition of every chain.

    Parameters
    ----------
    random : RandomBlocks
        The chains' random numbers, from :func:`random` (which binds the proposal).
    state : IndependenceState
        Current state.
    logdensity : callable
        Unnormalised log density on R^m, batched ``(k, m) -> (k,)``. NaN counts as
        ``-inf``.

    Returns
    -------
    state : IndependenceState
        The new state.
    info : IndependenceInfo
        Per chain: whether the proposal was accepted and its acceptance probability.

    Raises
    ------
    ValueError
        If ``logdensity`` returns ``+inf`` at a proposal.
    """
    y, lq_y, log_u = random.take()
    lp_y = _validate.step_logdensities(logdensity, y)
    lw_y = lp_y - lq_y
    log_ratio = lw_y - state.logweight
    accepted = (log_ratio >= 0) | (log_u < log_ratio)
    info = IndependenceInfo(accepted, np.exp(np.minimum(log_ratio, 0.0)))
    new = IndependenceState(
        np.where(accepted[:, None], y, state.position),
        np.where(accepted, lp_y, state.logdensity),
        np.where(accepted, lw_y, state.logweight),
    )
    return new, info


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
        ``init``, ``random`` and ``step`` with the proposal bound; ``adapt`` is ignored.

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

    def _init(positions: np.ndarray, logdensity: LogDensity) -> IndependenceState:
        if np.shape(positions)[-1:] != (prop.dim,):
            raise ValueError(
                f"`init` must have m = {prop.dim} entries to match the proposal `mean`; "
                f"got shape {np.shape(positions)}"
            )
        return init(positions, logdensity, prop)

    def _random(
        generators: Sequence[np.random.Generator], state: IndependenceState
    ) -> RandomBlocks:
        return random(generators, state, prop)

    def _step(
        random: RandomBlocks,
        state: IndependenceState,
        logdensity: LogDensity,
        adapt: bool,
    ) -> tuple[IndependenceState, IndependenceInfo]:
        return step(random, state, logdensity)

    return Kernel("independence", _init, _step, _random)


#: points per batched log-density call of :func:`sample` (bounds its memory, not its result)
_SAMPLE_BATCH = 1 << 18


@dataclass(frozen=True)
class IndependenceSample:
    """Draws of :func:`sample`: ``chains`` independence Metropolis chains.

    Parameters
    ----------
    draws : numpy.ndarray, shape (chains, draws, m)
        The chains' states after each kept step (warm-up discarded).
    logdensity : numpy.ndarray, shape (chains, draws)
        Log target density at ``draws``.
    accepted : numpy.ndarray of bool, shape (chains, draws)
        Whether each kept step accepted its proposal.

    Examples
    --------
    >>> import numpy as np
    >>> from samplers import independence
    >>> q = independence.proposal(np.zeros(1), 2.0 * np.eye(1), df=5.0)
    >>> res = independence.sample(lambda x: -0.5 * x[:, 0] ** 2, q, chains=2, draws=300, rng=0)
    >>> res.draws.shape, res.logdensity.shape, res.accepted.shape
    ((2, 300, 1), (2, 300), (2, 300))
    >>> idata = res.to_inference_data("theta")
    >>> idata.posterior["theta"].shape
    (2, 300, 1)
    """

    draws: np.ndarray
    logdensity: np.ndarray
    accepted: np.ndarray

    @property
    def acceptance_rate(self) -> float:
        """Fraction of accepted proposals over the kept steps of all chains."""
        return float(self.accepted.mean())

    def to_inference_data(self, var_names: str | Sequence[str] = "x") -> Any:
        """ArviZ ``InferenceData``: the draws, ``lp`` and ``accepted`` in ``sample_stats``.

        Parameters
        ----------
        var_names : str or sequence of str, optional
            One name for a vector variable of shape ``(m,)``, or ``m`` names of scalar
            variables; default ``"x"``.

        Returns
        -------
        arviz.InferenceData
            ``posterior`` and ``sample_stats`` groups.

        Raises
        ------
        ValueError
            If a sequence of names does not have ``m`` entries.
        """
        import arviz as az  # heavy: imported only here

        m = self.draws.shape[2]
        if isinstance(var_names, str):
            posterior = {var_names: self.draws}
        else:
            names = list(var_names)
            if len(names) != m:
                raise ValueError(f"`var_names` must have m = {m} names; got {len(names)}")
            posterior = {n: self.draws[:, :, i] for i, n in enumerate(names)}
        stats = {"lp": self.logdensity, "accepted": self.accepted}
        return az.from_dict(posterior=posterior, sample_stats=stats)


def sample(
    logdensity: LogDensity,
    proposal: Proposal,
    *,
    chains: int = 4,
    draws: int = 1000,
    warmup: int = 20,
    rng: np.random.Generator | int | None = None,
) -> IndependenceSample:
    """Run ``chains`` independence Metropolis chains with batched target evaluations.

    Every chain starts at a draw of the proposal. All ``chains * (1 + warmup + draws)``
    proposals are drawn first (per chain: :meth:`Proposal.raw`, then the uniforms), the
    target is evaluated on them in batched calls of up to 262,144 points, and the accept /
    reject scan runs over the log weights ``w = logdensity - proposal.logpdf``: a step
    accepts its proposal ``y`` with probability ``min(1, exp(w(y) - w(x)))``. The chains
    are those of :func:`step` (the same transition), not a different algorithm; only the
    order of the work differs.

    Parameters
    ----------
    logdensity : callable
        Unnormalised log density on R^m (Lebesgue measure), batched ``(k, m) -> (k,)``.
        NaN counts as ``-inf`` (rejected).
    proposal : Proposal
        From :func:`proposal`: a normal or Student-t with heavier tails than the target
        (a Laplace fit with 1.5 x its covariance and a few degrees of freedom).
    chains : int, optional
        Number of chains (default 4).
    draws : int, optional
        Kept steps per chain (default 1000).
    warmup : int, optional
        Discarded steps per chain after the start (default 20: a chain that starts at a
        draw of a proposal with bounded weights forgets its start geometrically fast).
    rng : numpy.random.Generator or int, optional
        Seed or generator; chain ``c`` uses the ``c``-th of ``rng.spawn(chains)``.

    Returns
    -------
    IndependenceSample
        Draws ``(chains, draws, m)``, their log densities and the acceptances;
        ``.to_inference_data()`` for ArviZ.

    Raises
    ------
    TypeError
        If ``logdensity`` is not callable, ``proposal`` is not a :class:`Proposal`, a
        count is not an integer, or ``rng`` cannot seed a generator.
    ValueError
        If ``chains`` or ``draws`` < 1 or ``warmup`` < 0, ``logdensity`` does not map
        ``(k, m)`` to ``(k,)`` real values or returns ``+inf``, or a chain finds no point
        of finite log density in its start and warm-up.

    Examples
    --------
    A standard normal target with a Student-t proposal:

    >>> import numpy as np
    >>> from samplers import independence
    >>> q = independence.proposal(np.zeros(2), 1.5 * np.eye(2), df=4.0)
    >>> res = independence.sample(lambda x: -0.5 * np.sum(x * x, axis=-1), q,
    ...                           chains=8, draws=2000, rng=1)
    >>> res.draws.shape
    (8, 2000, 2)
    >>> bool(abs(res.draws.mean()) < 0.05), round(res.acceptance_rate, 2)
    (True, 0.71)
    """
    _validate.check_callable(logdensity, "logdensity")
    _check_proposal(proposal)
    n_chains = _validate.as_int(chains, "chains", minimum=1)
    n_draws = _validate.as_int(draws, "draws", minimum=1)
    n_warm = _validate.as_int(warmup, "warmup", minimum=0)
    gens = _validate.as_generator(rng).spawn(n_chains)
    m, steps = proposal.dim, 1 + n_warm + n_draws
    raw = [(*proposal.raw(g, steps), g.random(steps)) for g in gens]
    parts = [np.stack([r[k] for r in raw]) for k in range(len(raw[0]))]
    y, lq = proposal.from_normals(*parts[:-1])  # (chains, steps, m), (chains, steps)
    log_u = np.log1p(-parts[-1])  # log(1 - U), U in [0, 1): finite, the law of log U
    flat = y.reshape(-1, m)
    lp = np.concatenate([
        _validate.step_logdensities(logdensity, flat[i : i + _SAMPLE_BATCH])
        for i in range(0, flat.shape[0], _SAMPLE_BATCH)
    ]).reshape(n_chains, steps)  # fmt: skip
    lw = lp - lq
    index, accepted = _scan(lw, log_u)
    keep = slice(1 + n_warm, None)
    rows = np.arange(n_chains)[:, None]
    idx = index[:, keep]
    out = IndependenceSample(y[rows, idx], lp[rows, idx], accepted[:, keep])
    stuck = np.flatnonzero(~np.isfinite(out.logdensity[:, 0]))
    if stuck.size:
        raise ValueError(
            f"chain {int(stuck[0])} found no point of finite `logdensity` in its start and "
            f"{n_warm} warm-up proposals: increase `warmup`, or widen the proposal"
        )
    return out


def _scan(lw: np.ndarray, log_u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Accept / reject scan: the index of each step's state, and whether it accepted.

    Step ``s`` accepts when ``log_u[s] < lw[s] - w`` or ``lw[s] >= w``, ``w`` the log
    weight of the current state; step 0 is the start. A start with ``lw = -inf`` accepts
    the next proposal (``-inf - (-inf)`` is NaN, counted as acceptance). Few chains: a
    loop over Python floats per chain (faster than numpy on tiny arrays); many: numpy over
    chains. The state's index is the running maximum of the accepted steps' indices.
    """
    n, steps = lw.shape
    accepted = np.empty((n, steps), dtype=bool)
    key = lw - log_u  # log_u < lw - w  <=>  w < key (and key >= lw: log_u <= 0)
    if n <= 16:
        for c in range(n):
            acc = [True]
            push = acc.append
            cur = float(lw[c, 0])
            for k, w in zip(key[c, 1:].tolist(), lw[c, 1:].tolist(), strict=True):
                if cur < k or w >= cur:
                    cur = w
                    push(True)
                else:
                    push(False)
            accepted[c] = acc
    else:
        accepted[:, 0] = True
        cur = lw[:, 0].copy()
        for s in range(1, steps):
            a = (cur < key[:, s]) | (lw[:, s] >= cur)
            np.copyto(cur, lw[:, s], where=a)
            accepted[:, s] = a
    index = np.maximum.accumulate(np.where(accepted, np.arange(steps), 0), axis=1)
    return index, accepted


def _check_proposal(proposal: Any) -> None:
    """Raise :class:`TypeError` unless ``proposal`` is a :class:`Proposal`."""
    if not isinstance(proposal, Proposal):
        raise TypeError(
            f"`proposal` must be a samplers.independence.Proposal (see "
            f"samplers.independence.proposal); got {type(proposal).__name__}"
        )
