"""The run loop: several chains of a kernel, warm-up, thinning, ArviZ output."""

from __future__ import annotations

import dataclasses
import sys
import warnings
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from samplers import _validate
from samplers.base import Kernel

if TYPE_CHECKING:  # arviz is imported lazily: it is slow to import.
    import arviz

__all__ = ["run"]

#: Progress-bar refresh period in iterations (tqdm calls cost more than a kernel step).
_PROGRESS_EVERY = 50


def run(
    logdensity: Callable[[np.ndarray], Any],
    init: ArrayLike,
    *,
    kernel: Kernel,
    chains: int = 4,
    draws: int = 1000,
    warmup: int = 1000,
    thin: int = 1,
    rng: np.random.Generator | int | None = None,
    progress: bool | None = None,
    var_names: str | Sequence[str] | None = None,
    vectorized: bool = False,
) -> arviz.InferenceData:
    """Run ``chains`` chains of ``kernel`` on a log density over R^m.

    Each chain gets its own generator from ``rng.spawn(chains)``, takes ``warmup``
    adaptive steps (``adapt=True``; discarded), then ``draws * thin`` steps of which
    every ``thin``-th is kept. With ``vectorized=True`` all chains advance together and
    each step is one call of ``logdensity`` on a ``(chains, m)`` array; otherwise the
    chains run one after another, one call per point. Before the first step the log
    density is called once on the first start alone, in the form ``vectorized`` says
    (a ``(1, m)`` batch, or an ``(m,)`` point), so that a per-point density run with
    ``vectorized=True`` (or the reverse) is named as such rather than failing, or
    silently misreading the batch, inside a kernel.

    Parameters
    ----------
    logdensity : callable
        Unnormalised log density on R^m with respect to Lebesgue measure: ``(m,) ->
        float``, or with ``vectorized=True`` ``(k, m) -> (k,)`` (``k = chains``, fewer
        for the rejection kernel, which evaluates only the chains still drawing).
        ``-inf`` outside the support (NaN is treated as ``-inf`` at proposals).
    init : array_like, shape (m,) or (chains, m)
        Starting point shared by all chains, or one per chain (overdispersed starts
        make R-hat meaningful). Must be finite with finite log density.
    kernel : Kernel
        Sampling algorithm, e.g. ``samplers.rwm.kernel()``,
        ``samplers.independence.kernel(mean, cov, df=5)`` or
        ``samplers.rejection.kernel(...)``.
    chains : int, optional
        Number of chains, ``>= 1``. Default 4. With ``vectorized=True`` hundreds or
        thousands of chains cost little more per step than one (the log density's cost
        per point aside).
    draws : int, optional
        Draws kept per chain, ``>= 1``. Default 1000.
    warmup : int, optional
        Warm-up (adaptation) steps per chain, discarded, ``>= 0``. Default 1000.
    thin : int, optional
        Keep every ``thin``-th post-warm-up step, ``>= 1``. Default 1.
    rng : numpy.random.Generator or int, optional
        Seed or generator, passed to :func:`numpy.random.default_rng`; it must be able
        to spawn (a legacy ``numpy.random.RandomState`` cannot, and is refused).
    progress : bool, optional
        Show a tqdm progress bar (in chain-steps). Default (None): only if standard error
        is a terminal.
    var_names : str or sequence of str, optional
        Names of the parameters: ``m`` names give ``m`` scalar variables; one string
        gives one vector variable of length ``m``. Default ``x0, ..., x{m-1}``.
        ``"chain"`` and ``"draw"`` are refused (the output's dimensions).
    vectorized : bool, optional
        Whether ``logdensity`` takes a batch of points. Default False.

    Returns
    -------
    arviz.InferenceData
        (``xarray.DataTree``, its successor, with ArviZ >= 1.) ``posterior``: the kept
        draws, dims ``(chain, draw)`` (plus one dim for a vector variable).
        ``sample_stats``: ``lp`` (log density of each draw) and the fields of the kernel's
        ``Info`` at each kept step (``accepted``, ``acceptance_rate`` for the Metropolis
        kernels, ``n_proposals`` for rejection). Attributes: ``kernel``, ``warmup``,
        ``thin``.

    Raises
    ------
    TypeError
        If ``logdensity`` is not callable, ``kernel`` is not a :class:`Kernel`, a
        count is not an integer, ``rng`` cannot seed a generator, or ``progress`` or
        ``vectorized`` is not a bool.
    ValueError
        If ``init`` is non-finite or of the wrong shape, ``logdensity`` is not finite at
        a starting point (the message names the chain), returns the wrong shape,
        ``chains``, ``draws`` or ``thin`` is below 1, ``warmup`` is negative,
        ``var_names`` does not match ``m`` or takes a reserved name, or ``logdensity``
        fails on (or returns the wrong shape for) one point in the form ``vectorized``
        says: the message names the likely mix-up.

    Notes
    -----
    The result does not depend on ``vectorized``: bit for bit, the same seed and number
    of chains give the same draws either way, provided the batched log density's value
    at a point equals its value at that point alone. Each chain draws its random
    numbers from its own generator in blocks of steps (:class:`samplers.base.RandomBlocks`)
    and the kernels' arithmetic never mixes chains (see :mod:`samplers.base`).

    Diagnostics are ArviZ's: ``arviz.rhat(idata)``, ``arviz.ess(idata)``,
    ``arviz.summary(idata)``.

    Examples
    --------
    >>> import numpy as np
    >>> import samplers
    >>> idata = samplers.run(lambda x: -0.5 * x @ x, np.zeros(3), kernel=samplers.rwm.kernel(),
    ...                      chains=2, draws=100, warmup=100, rng=1, progress=False,
    ...                      var_names="theta")
    >>> idata.posterior["theta"].shape
    (2, 100, 3)

    Hundreds of chains, the log density evaluated once per step for all of them:

    >>> idata = samplers.run(lambda x: -0.5 * np.sum(x * x, axis=1), np.zeros(2),
    ...                      kernel=samplers.rwm.kernel(), chains=500, draws=100,
    ...                      warmup=100, rng=1, progress=False, vectorized=True)
    >>> idata.posterior["x0"].shape
    (500, 100)
    """
    _validate.check_callable(logdensity, "logdensity")
    if not isinstance(kernel, Kernel):
        raise TypeError(
            "`kernel` must be a samplers.base.Kernel (e.g. samplers.rwm.kernel()); "
            f"got {type(kernel).__name__}"
        )
    chains = _validate.as_int(chains, "chains", minimum=1)
    draws = _validate.as_int(draws, "draws", minimum=1)
    warmup = _validate.as_int(warmup, "warmup", minimum=0)
    thin = _validate.as_int(thin, "thin", minimum=1)
    starts = _validate.as_positions(init, chains, "init")
    m = starts.shape[1]
    names = _var_names(var_names, m)
    if progress is not None and not isinstance(progress, bool | np.bool_):
        raise TypeError(f"`progress` must be a bool or None; got {type(progress).__name__}")
    if not isinstance(vectorized, bool | np.bool_):
        raise TypeError(f"`vectorized` must be a bool; got {type(vectorized).__name__}")
    show = _isatty() if progress is None else bool(progress)
    rng = _validate.as_generator(rng)
    try:
        generators = rng.spawn(chains)
    except TypeError as exc:  # e.g. a Generator around a legacy RandomState's bit generator
        raise TypeError(
            f"`rng` must be able to spawn one independent stream per chain ({exc}); pass "
            "a seed or numpy.random.default_rng(seed)"
        ) from None

    if vectorized:
        batched = logdensity
        groups = [slice(0, chains)]
    else:
        batched = _validate.scalar_as_batch(logdensity)
        groups = [slice(c, c + 1) for c in range(chains)]
    probed = []

    def init_density(x: np.ndarray) -> Any:
        # the first evaluation, after the kernel's own checks of `init`, is preceded by
        # one call in the form `vectorized` says, which names a per-point / batched mix-up
        if not probed:
            probed.append(True)
            _probe(logdensity, starts, bool(vectorized))
        return batched(x)

    states = []
    for group in groups:
        try:
            states.append(kernel.init(starts[group], init_density))
        except _validate.RowError as exc:
            c = group.start + exc.row
            raise ValueError(f"chain {c}: cannot start at `init` = {starts[c]}: {exc}") from exc

    # Stored draw-major, so that each step writes one contiguous row; transposed at the end.
    positions = np.empty((draws, chains, m))
    lps = np.empty((draws, chains))
    stats = _Stats(chains, draws)
    bar = _progress_bar(chains * (warmup + draws * thin), show, kernel.name)
    try:
        for group, state in zip(groups, states, strict=True):
            width = group.stop - group.start
            every = max(1, _PROGRESS_EVERY // width)
            random = kernel.random(generators[group], state)
            pending = 0
            for _ in range(warmup):
                state, _info = kernel.step(random, state, batched, True)
                pending += 1
                if pending >= every:
                    bar.update(pending * width)
                    pending = 0
            for d in range(draws):
                for _ in range(thin):
                    state, info = kernel.step(random, state, batched, False)
                pending += thin
                if pending >= every:
                    bar.update(pending * width)
                    pending = 0
                positions[d, group] = state.position
                lps[d, group] = state.logdensity
                stats.record(info, group, d)
            bar.update(pending * width)
    finally:
        bar.close()

    return _to_inference_data(
        np.ascontiguousarray(positions.transpose(1, 0, 2)),
        np.ascontiguousarray(lps.T),
        {k: np.ascontiguousarray(v.T) for k, v in stats.arrays.items()},
        names,
        attrs={"kernel": kernel.name, "warmup": warmup, "thin": thin},
    )


#: Names of the output's dimensions, which no variable may take.
_RESERVED = ("chain", "draw")


def _probe(logdensity: Callable[[np.ndarray], Any], starts: np.ndarray, vectorized: bool) -> None:
    """Evaluate ``logdensity`` once at the first start in the form ``vectorized`` says.

    Raises a ``ValueError`` that names the likely mix-up (a per-point density run with
    ``vectorized=True``, or a batched one with ``vectorized=False``) where the call
    fails or returns the wrong shape; other exceptions pass through.
    """
    m = starts.shape[1]
    if vectorized:
        x, want, what = starts[:1], (1,), f"a batch of one point, shape (1, {m})"
        rule = (
            f"with vectorized=True `logdensity` takes a batch (k, {m}) -> (k,); if it "
            f"takes one point ({m},) -> float, pass vectorized=False"
        )
    else:
        x, want, what = starts[0], (), f"one point of shape ({m},)"
        rule = (
            f"with vectorized=False `logdensity` takes one point ({m},) -> float; if it "
            f"takes a batch (k, {m}) -> (k,), pass vectorized=True"
        )
    try:
        value = logdensity(x.copy())
    except (TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"{rule}; on {what} it raised {type(exc).__name__}: {exc}") from exc
    shape = np.shape(value)
    if shape != want:
        raise ValueError(f"{rule}; on {what} it returned shape {shape}, not {want}")


def _var_names(var_names: str | Sequence[str] | None, m: int) -> list[str] | str:
    """Check ``var_names`` against the dimension ``m``."""
    if var_names is None:
        return [f"x{i}" for i in range(m)]
    if isinstance(var_names, str):
        if not var_names:
            raise ValueError("`var_names` must be a non-empty string or m names")
        if var_names in _RESERVED:
            raise ValueError(
                f"`var_names` must not be {var_names!r}: 'chain' and 'draw' name the "
                "output's dimensions"
            )
        return var_names
    try:
        names = list(var_names)
    except TypeError:
        raise TypeError(
            f"`var_names` must be a string or a sequence of strings; got {type(var_names).__name__}"
        ) from None
    if not all(isinstance(n, str) and n for n in names):
        raise TypeError(f"`var_names` must contain non-empty strings; got {names!r}")
    if len(names) != m:
        raise ValueError(f"`var_names` must have m = {m} names; got {len(names)}: {names!r}")
    if len(set(names)) != m:
        raise ValueError(f"`var_names` must be distinct; got {names!r}")
    taken = [n for n in names if n in _RESERVED]
    if taken:
        raise ValueError(
            f"`var_names` must not contain {taken!r}: 'chain' and 'draw' name the output's "
            "dimensions (the draws were lost under them)"
        )
    return names


class _Stats:
    """The per-chain fields of the kernel's ``Info`` at each kept draw, shape (draws, chains)."""

    def __init__(self, chains: int, draws: int):
        self.arrays: dict[str, np.ndarray] = {}
        self._shape = (draws, chains)
        self._fields: list[str] | None = None

    def record(self, info: Any, group: slice, d: int) -> None:
        """Store the fields of ``info`` for the chains ``group`` at draw ``d``."""
        if self._fields is None:
            self._fields = []
            if dataclasses.is_dataclass(info):
                width = group.stop - group.start
                for field in dataclasses.fields(info):
                    value = np.asarray(getattr(info, field.name))
                    if value.shape == (width,):
                        self._fields.append(field.name)
                        self.arrays[field.name] = np.zeros(self._shape, dtype=value.dtype)
        for name in self._fields:
            self.arrays[name][d, group] = getattr(info, name)


def _to_inference_data(
    positions: np.ndarray,
    lps: np.ndarray,
    stats: dict[str, np.ndarray],
    names: list[str] | str,
    *,
    attrs: dict[str, Any],
) -> arviz.InferenceData:
    """Pack the draws into an :class:`arviz.InferenceData`."""
    import arviz as az

    if isinstance(names, str):
        posterior = {names: positions}
        dims = {names: [f"{names}_dim_0"]}
    else:
        posterior = {name: positions[:, :, i] for i, name in enumerate(names)}
        dims = None
    sample_stats = {"lp": lps, **stats}
    with warnings.catch_warnings():
        # ArviZ guesses at a layout mistake when chains > draws; ours is (chain, draw).
        warnings.filterwarnings("ignore", message="More chains", category=UserWarning)
        warnings.filterwarnings("ignore", message="Found chain dimension", category=UserWarning)
        if int(az.__version__.split(".")[0]) >= 1:
            # ArviZ 1.x (Python >= 3.12): from_dict takes {group: {name: array}} and
            # returns an xarray.DataTree; its `attrs` argument is per group.
            out = az.from_dict({"posterior": posterior, "sample_stats": sample_stats}, dims=dims)
            out.attrs.update(attrs)
            return out
        return az.from_dict(posterior=posterior, sample_stats=sample_stats, dims=dims, attrs=attrs)


def _isatty() -> bool:
    """Whether standard error is an interactive terminal."""
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):
        return False


class _NoBar:
    """Stand-in for a disabled progress bar (tqdm is then not imported)."""

    def update(self, n: int) -> None:
        """Do nothing."""

    def close(self) -> None:
        """Do nothing."""


def _progress_bar(total: int, show: bool, name: str) -> Any:
    """Return a tqdm bar over ``total`` steps, or a no-op stand-in if ``show`` is false."""
    if not show:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=f"samplers.run ({name})", unit="step", smoothing=0.1)
