r"""The interface every distribution shares (private helpers).

**The rule for properties and methods.** A *property* is a fact of the object that needs
no argument: a parameter or flag fixed when the object is built (``dim``, ``mean``,
``Omega``, ``prior``, ``is_proper``), or a value derived from them in closed form --
linear algebra or a special function evaluated to round-off -- and cached
(``mode`` of a ``Normal`` or ``Bingham``, ``concentrations``, ``direction``). Everything
else is a *method* with keyword-only options: whatever takes an argument or an option,
solves (an iterative search from a starting point: ``map()``, ``laplace()``),
integrates numerically (``log_normalizer()`` of a posterior, ``interval()``) or draws
random numbers (``sample()``). A name has one kind on every class: a name that is a
method anywhere is a method everywhere (``log_normalizer()``, ``entropy()``, ``kl()``),
even where it is cheap. ``tests/distributions/test_conformance.py`` checks the rule on
every class (kinds, no solver / quadrature / generator behind any property,
keyword-only options, one kind per name).

**Intervals.** ``interval(confidence=0.95, *, method=None, ...)`` dispatches through one
table per class, ``_INTERVALS``: a mapping from the method name to a function
``f(obj, confidence, *, kind, size, rng) -> (lower, upper)``. Adding a method is one
entry; ``_default_interval_method`` names the default and ``_interval_reason`` says why
a method does not apply to a given object ("" when it does).

**The EIV default and its fallback.** The B-(G)TLS posteriors register ``"eiv"``
(``_eiv.interval_eiv``: the normal quantiles of
:func:`bingham_bayes.approx.eiv.eiv_normal`, computed in ``_eiv.py`` beside them) and
make it their default where the regressors are noisy. Whether it exists is known only
once the MAP and the likelihood's curvature there are computed (a method, not a
property), so ``_interval_reason("eiv")`` is structural and an
:class:`EIVUnavailableError` (a ``ValueError``) is raised at call time when the
curvature is not positive definite. With ``method="eiv"`` named, that error reaches the
caller, listing the other methods. With the default (``method=None``)
:func:`dispatch_interval` warns with :class:`EIVFallbackWarning` and returns the
interval of ``obj._interval_fallback()`` (the exact quantiles of the posterior itself,
the pre-EIV default) where there is one; where there is none (an improper posterior,
whose Laplace precision is the same singular matrix) it raises the error, naming what
works instead.
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .. import _validate

__all__ = [
    "EIVFallbackWarning",
    "EIVUnavailableError",
    "NOT_GIVEN",
    "KINDS",
    "deprecated",
    "as_confidence",
    "dispatch_interval",
    "available_interval_methods",
    "sample_interval",
    "run_mcmc",
    "mcmc_draws",
    "MCMCConvergenceWarning",
    "RHAT_MAX",
    "ESS_PER_CHAIN_MIN",
]

#: Sentinel of a deprecated keyword that was not passed.
NOT_GIVEN: Any = type("_NotGiven", (), {"__repr__": lambda self: "<not given>"})()

#: Interval kinds every ``interval`` accepts.
KINDS = ("equal-tailed", "hdi")

IntervalFn = Callable[..., tuple[np.ndarray, np.ndarray]]


class EIVUnavailableError(ValueError):
    """The EIV (sandwich) covariance does not exist for this posterior.

    Raised where the likelihood's curvature at the MAP is not positive definite (the
    data do not determine theta in some direction there); a ``ValueError``.

    Examples
    --------
    Asking for ``method="eiv"`` by name never falls back; catch the error to choose
    another method yourself:

    >>> import numpy as np
    >>> from bingham_bayes import BGTLSPosterior, EIVUnavailableError, simulate_eiv
    >>> D = simulate_eiv([1.5], 200, Sigma=0.25 * np.eye(2), rng=0)
    >>> post = BGTLSPosterior.from_data(D, 0.25 * np.eye(2))
    >>> try:
    ...     lo, hi = post.interval(0.95, method="eiv")
    ... except EIVUnavailableError:
    ...     lo, hi = post.interval(0.95, method="laplace")
    >>> np.round(post.map(), 3), np.round(lo, 3), np.round(hi, 3)
    (array([1.666]), array([1.509]), array([1.822]))
    """


class EIVFallbackWarning(UserWarning):
    """The default interval could not use the EIV covariance and fell back.

    The message names the method used instead (the exact quantiles of the posterior
    itself, which at low reliability are too narrow) and why the EIV interval does not
    exist.

    Examples
    --------
    Make the fallback an error where only the EIV-corrected interval will do:

    >>> import warnings
    >>> import numpy as np
    >>> from bingham_bayes import EIVFallbackWarning, Normal, NormalPriorTLSPosterior
    >>> from bingham_bayes import simulate_eiv
    >>> D = simulate_eiv([1.8], 50, Sigma=0.5, rng=1)
    >>> post = NormalPriorTLSPosterior.from_data(D, 0.5, prior=Normal([0.0], [[100.0]]))
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("error", EIVFallbackWarning)
    ...     lo, hi = post.interval(0.95)
    >>> np.round(lo, 3), np.round(hi, 3)
    (array([1.186]), array([2.148]))
    """


class MCMCConvergenceWarning(UserWarning):
    """MCMC draws that fail the convergence diagnostics (R-hat, effective sample size).

    Issued by ``interval(method="mcmc")`` (and every other use of the package's MCMC)
    where a parameter's rank-normalised split R-hat exceeds 1.01 or its bulk or tail
    effective sample size is below 100 per chain (the thresholds of Vehtari et al. 2021;
    ``RHAT_MAX`` and ``ESS_PER_CHAIN_MIN`` in ``bingham_bayes.distributions._interface``).
    Over 150 well-determined posteriors (m = 1 and 2, N = 20 to 200, the default 20,000
    draws) it was issued 0 times. The message names the parameter, its values and
    what to do: more draws, a proper (more informative) prior, or quadrature where it
    exists. The interval is then not to be trusted.

    Examples
    --------
    Make it an error where an unconverged interval must never pass silently:

    >>> import warnings
    >>> from bingham_bayes import MCMCConvergenceWarning
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("error", MCMCConvergenceWarning)
    ...     pass  # post.interval(0.95, method="mcmc") raises instead of warning
    """


#: Largest rank-normalised split R-hat taken as converged (Vehtari et al. 2021).
RHAT_MAX = 1.01
#: Smallest bulk and tail effective sample size per chain taken as enough.
ESS_PER_CHAIN_MIN = 100


def mcmc_diagnostics(idata: Any, *, stacklevel: int = 2) -> dict[str, Any]:
    """R-hat and ESS of every parameter of ``idata``; stored in its attributes; warns.

    Parameters
    ----------
    idata : arviz.InferenceData
        MCMC output with dims ``(chain, draw)``.
    stacklevel : int, optional
        Of the :class:`MCMCConvergenceWarning`.

    Returns
    -------
    dict
        ``rhat``, ``ess_bulk``, ``ess_tail``: dicts parameter -> value (ArviZ's
        rank-normalised split R-hat and bulk / tail ESS; a vector variable gives one
        entry per component, ``name[i]``). The worst values are also written into
        ``idata.attrs`` as ``rhat_max``, ``ess_bulk_min`` and ``ess_tail_min`` (floats,
        so that the output still saves to netCDF).

    Warns
    -----
    MCMCConvergenceWarning
        If an R-hat exceeds ``RHAT_MAX`` or an ESS is below ``ESS_PER_CHAIN_MIN``
        times the number of chains.
    """
    import arviz as az

    post = idata.posterior
    chains = int(post.sizes["chain"])
    out: dict[str, dict[str, float]] = {"rhat": {}, "ess_bulk": {}, "ess_tail": {}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # constant chains: NaN, reported
        values = {
            "rhat": az.rhat(idata),
            "ess_bulk": az.ess(idata, method="bulk"),
            "ess_tail": az.ess(idata, method="tail"),
        }
    for key, ds in values.items():
        for name in post.data_vars:
            arr = np.asarray(ds[name], dtype=float).reshape(-1)
            for i, v in enumerate(arr):
                out[key][name if arr.size == 1 else f"{name}[{i}]"] = float(v)
    # NaN (a constant chain: undefined) propagates into the summaries
    attrs = idata.attrs
    attrs["rhat_max"] = float(np.max(list(out["rhat"].values())))
    attrs["ess_bulk_min"] = float(np.min(list(out["ess_bulk"].values())))
    attrs["ess_tail_min"] = float(np.min(list(out["ess_tail"].values())))
    ess_min = ESS_PER_CHAIN_MIN * chains
    bad = []
    for name in out["rhat"]:
        r, eb, et = out["rhat"][name], out["ess_bulk"][name], out["ess_tail"][name]
        if not (r <= RHAT_MAX and eb >= ess_min and et >= ess_min):
            bad.append(f"`{name}`: R-hat {r:.3f}, ESS bulk {eb:.0f}, tail {et:.0f}")
    if bad:
        warnings.warn(
            "the MCMC draws have not converged (" + "; ".join(bad) + f"; wanted R-hat <= "
            f"{RHAT_MAX} and ESS >= {ESS_PER_CHAIN_MIN} per chain = {ess_min} over "
            f"{chains} chains): the interval is not to be trusted. Draw more (`size=` of "
            "interval(), `draws=` of compare()), give a proper, more informative prior, or "
            "use method='quadrature' where it exists (m <= 2)",
            MCMCConvergenceWarning,
            stacklevel=stacklevel + 1,
        )
    return out


def deprecated(message: str, *, stacklevel: int = 3) -> None:
    """Warn with a ``DeprecationWarning`` pointing at the caller's caller."""
    warnings.warn(message, DeprecationWarning, stacklevel=stacklevel)


def as_confidence(
    confidence: Any, prob: Any = NOT_GIVEN, *, owner: str, stacklevel: int = 5
) -> float:
    """Validate ``confidence`` in (0, 1); accept the deprecated ``prob`` keyword.

    Parameters
    ----------
    confidence : float
        Probability content.
    prob : float, optional
        The old name of ``confidence`` (deprecated; warns).
    owner : str
        Qualified method name for messages, e.g. ``"Normal.interval"``.
    stacklevel : int, optional
        Of the deprecation warning (5: called by :func:`dispatch_interval` from a
        public ``interval``).

    Returns
    -------
    float
        The confidence level.

    Raises
    ------
    TypeError
        If both names are given, or the value is not a real number.
    ValueError
        If it is not in (0, 1).
    """
    name = "confidence"
    if prob is not NOT_GIVEN:
        deprecated(
            f"`{owner}(prob=...)` is deprecated and will be removed in the next release; "
            "use `confidence=` (the scipy.stats name)",
            stacklevel=stacklevel,
        )
        if confidence != 0.95:
            raise TypeError(f"`{owner}` got both `confidence` and the deprecated `prob`")
        confidence, name = prob, "prob"
    if isinstance(confidence, bool) or not isinstance(confidence, numbers.Real):
        raise TypeError(f"`{name}` must be a real number in (0, 1); got {confidence!r}")
    c = float(confidence)
    if not (0.0 < c < 1.0):
        raise ValueError(f"`{name}` must lie in (0, 1); got {confidence!r}")
    if 0.5 * (1.0 + c) >= 1.0:  # the upper quantile level rounds to 1: an infinite bound
        raise ValueError(
            f"`{name}` = 1 - {1.0 - c:.3g} is too close to 1: the upper quantile level "
            f"1 - (1 - {name}) / 2 rounds to 1 in double precision (an infinite bound); "
            f"use at most 1 - 2**-52 = {1.0 - 2.0**-52!r}"
        )
    return c


def available_interval_methods(obj: Any) -> tuple[str, ...]:
    """Names of the interval methods of ``obj`` that apply to it, in table order."""
    return tuple(name for name in type(obj)._INTERVALS if not obj._interval_reason(name))


def dispatch_interval(
    obj: Any,
    confidence: Any,
    method: str | None,
    *,
    prob: Any = NOT_GIVEN,
    kind: str = "equal-tailed",
    size: int | None = None,
    rng: Any = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Validate the common arguments of ``interval`` and call the table entry.

    Parameters
    ----------
    obj : object
        A distribution with ``_INTERVALS``, ``_default_interval_method()``,
        ``_interval_reason(name)`` and ``dim``.
    confidence, prob : float
        See :func:`as_confidence`.
    method : str or None
        Table entry; ``None`` is the class's default for this object (with the EIV
        fallback of the module notes).
    kind : {"equal-tailed", "hdi"}
        Central or highest-density marginal intervals.
    size : int or None
        Number of draws for the sampling methods (``None``: the method's default).
    rng : numpy.random.Generator or int, optional
        For the sampling methods.

    Returns
    -------
    lower, upper : numpy.ndarray, shape (dim,)
        Interval endpoints.

    Raises
    ------
    ValueError
        For an unknown method, one that does not apply to ``obj`` (with the reason), an
        unknown ``kind`` or a bad ``size``.
    EIVUnavailableError
        For ``method="eiv"`` where the EIV covariance does not exist, or the default
        ``"eiv"`` where there is no fallback (a ``ValueError``).

    Warns
    -----
    EIVFallbackWarning
        When the default ``"eiv"`` does not exist and the fallback is used.
    """
    owner = f"{type(obj).__name__}.interval"
    c = as_confidence(confidence, prob, owner=owner)
    table: Mapping[str, IntervalFn] = type(obj)._INTERVALS
    default = method is None
    if default:
        method = obj._default_interval_method()
    if not isinstance(method, str) or method not in table:
        raise ValueError(f"`method` must be one of {tuple(table)} (or None); got {method!r}")
    reason = obj._interval_reason(method)
    if reason:
        raise ValueError(
            f"interval method {method!r} does not apply to this {type(obj).__name__}: "
            f"{reason}; available: {available_interval_methods(obj)}"
        )
    if kind not in KINDS:
        raise ValueError(f"`kind` must be one of {KINDS}; got {kind!r}")
    if size is not None:
        if isinstance(size, bool) or not isinstance(size, numbers.Integral):
            raise TypeError(f"`size` must be an integer; got {type(size).__name__}")
        if size < 100:
            raise ValueError(f"`size` must be at least 100; got {size}")
        size = int(size)
    try:
        lo, hi = table[method](obj, c, kind=kind, size=size, rng=rng)
    except EIVUnavailableError as exc:
        others = tuple(n for n in available_interval_methods(obj) if n != method)
        fallback = obj._interval_fallback() if default else None
        if fallback is None:
            tail = (
                f"other methods of this {type(obj).__name__}: {others}"
                if not default
                else "no other interval in theta exists for it (its Laplace precision is "
                "the same matrix); give it a Normal prior (the default then falls back "
                "to the exact posterior quantiles), or use its proper direction "
                "(`direction`, `angular_sample`)"
            )
            raise EIVUnavailableError(f"{exc}; {tail}") from None
        warnings.warn(
            f"{owner}: the default EIV interval does not exist here ({exc}); falling "
            f"back to method={fallback!r}, the exact quantiles of this posterior (too "
            "narrow where the regressors' reliability is low; see the docstring)",
            EIVFallbackWarning,
            stacklevel=3,
        )
        lo, hi = table[fallback](obj, c, kind=kind, size=size, rng=rng)
    m = obj.dim
    return np.asarray(lo, dtype=float).reshape(m), np.asarray(hi, dtype=float).reshape(m)


def _hdi_1d(x: np.ndarray, confidence: float) -> tuple[float, float]:
    """Shortest interval holding ``ceil(confidence * n)`` of the sorted draws ``x``."""
    n = x.shape[0]
    k = min(n - 1, max(1, math.ceil(confidence * n) - 1))
    widths = x[k:] - x[: n - k]
    i = int(np.argmin(widths))
    return float(x[i]), float(x[i + k])


def sample_interval(
    x: np.ndarray, confidence: float, kind: str
) -> tuple[np.ndarray, np.ndarray]:
    """Marginal intervals of each column of draws ``x`` (shape (n, m)).

    ``"equal-tailed"``: the ``(1 -+ confidence) / 2`` sample quantiles; ``"hdi"``: the
    shortest window holding a fraction ``confidence`` of the sorted draws of each column
    (the estimator of ``arviz.hdi``).
    """
    x = np.asarray(x, dtype=float)
    if kind == "equal-tailed":
        lo, hi = np.quantile(x, [0.5 * (1.0 - confidence), 0.5 * (1.0 + confidence)], axis=0)
        return lo, hi
    xs = np.sort(x, axis=0)
    bounds = np.array([_hdi_1d(xs[:, j], confidence) for j in range(x.shape[1])])
    return bounds[:, 0], bounds[:, 1]


def run_mcmc(
    logdensity: Callable[[np.ndarray], Any],
    laplace: Any,
    *,
    draws: int,
    chains: int = 4,
    warmup: int = 500,
    kernel: str = "independence",
    df: float = 4.0,
    rng: Any = None,
    progress: bool | None = False,
    var_names: Any = None,
    stacklevel: int = 5,
):
    """MCMC with :func:`samplers.run` guided by a Laplace fit; returns ArviZ output.

    Parameters
    ----------
    logdensity : callable
        Unnormalised log density in theta, batched: ``(chains, m) -> (chains,)`` (every
        posterior's ``log_kernel``); all chains advance together
        (``samplers.run(..., vectorized=True)``).
    laplace : Normal
        The guide: the independence kernel's Student-t proposal is centred on its mean
        with 1.5 times its covariance; the random walk's proposal covariance is
        ``2.38^2 / m`` times it. Chains start at overdispersed points (2 sd).
    draws : int
        Draws in total over the chains (rounded up to a multiple of ``chains``).
    chains, warmup : int
        Chains and warm-up steps per chain.
    kernel : {"independence", "rwm"}
        Sampler.
    df : float
        Degrees of freedom of the Student-t proposal.
    rng : numpy.random.Generator or int, optional
        Seed or generator.
    progress : bool or None
        Progress bar.
    var_names : sequence of str, optional
        Parameter names.

    Returns
    -------
    arviz.InferenceData
        Dims ``(chain, draw)``; ``attrs`` carry ``rhat_max``, ``ess_bulk_min`` and
        ``ess_tail_min`` (:func:`mcmc_diagnostics`).

    Warns
    -----
    MCMCConvergenceWarning
        Where the diagnostics fail (:func:`mcmc_diagnostics`), pointing ``stacklevel``
        frames up (5: the caller of a public ``interval``).
    """
    import samplers

    rng = _validate.as_rng(rng)
    m = laplace.dim
    if kernel == "independence":
        k = samplers.independence.kernel(laplace.mean, 1.5 * laplace.cov, df=df)
    else:
        k = samplers.rwm.kernel(cov=(2.38**2 / m) * laplace.cov)
    per_chain = max(1, -(-int(draws) // int(chains)))
    starts = laplace.mean + rng.standard_normal((chains, m)) * (2.0 * laplace.std)

    def target(x: np.ndarray) -> np.ndarray:
        return np.asarray(logdensity(x), dtype=float).reshape(x.shape[0])

    idata = samplers.run(
        target,
        starts,
        kernel=k,
        chains=chains,
        draws=per_chain,
        warmup=warmup,
        rng=rng,
        progress=progress,
        var_names=var_names,
        vectorized=True,
    )
    mcmc_diagnostics(idata, stacklevel=stacklevel)
    return idata


def mcmc_draws(idata: Any, names: Any) -> np.ndarray:
    """Flatten the ``(chain, draw)`` posterior of ``idata`` to an array ``(n, m)``."""
    return np.stack([np.asarray(idata.posterior[n]).reshape(-1) for n in names], axis=1)
