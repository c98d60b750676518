"""Argument checks for the public entry points of :mod:`samplers`.

Each check raises a :class:`ValueError` or :class:`TypeError` whose message names the
argument, what was expected and what was received. Kept separate from
``bingham_bayes._validate`` on purpose: :mod:`samplers` must not import ``bingham_bayes``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "as_position",
    "as_positions",
    "as_batch",
    "check_generators",
    "as_covariance",
    "as_mean",
    "as_df",
    "as_int",
    "check_callable",
    "as_generator",
    "RowError",
    "scalar_as_batch",
    "batch_values",
    "initial_logdensities",
    "step_logdensities",
]


def _show(x: Any) -> str:
    """``repr`` for messages, numpy scalars as Python's (``nan``, not ``np.float64(nan)``)."""
    if isinstance(x, np.generic) or (isinstance(x, np.ndarray) and x.ndim == 0):
        return repr(x.item())
    return repr(x)


def as_finite(x: ArrayLike, name: str) -> np.ndarray:
    """Return ``x`` as a finite float64 array.

    Parameters
    ----------
    x : array_like
        Input.
    name : str
        Argument name used in error messages.

    Returns
    -------
    numpy.ndarray
        Float64 copy of ``x``.

    Raises
    ------
    ValueError
        If ``x`` is not numeric or has a non-finite entry.
    """
    if isinstance(x, str | bytes):
        raise ValueError(f"`{name}` must be a real numeric array; got {type(x).__name__}")
    try:
        arr = np.array(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"`{name}` must be a real numeric array; got {type(x).__name__}") from exc
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        raise ValueError(f"`{name}` must be finite; entry {bad} is {float(arr[bad])!r}")
    return arr


def as_position(x: ArrayLike, name: str = "position") -> np.ndarray:
    """Return one point of R^m as a finite float64 array of shape ``(m,)``, ``m >= 1``.

    Parameters
    ----------
    x : array_like, shape (m,)
        The point.
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    numpy.ndarray, shape (m,)
        Float64 copy of ``x``.

    Raises
    ------
    ValueError
        If ``x`` is not a finite vector with at least one entry.
    """
    arr = as_finite(x, name)
    if arr.ndim != 1 or arr.shape[0] < 1:
        raise ValueError(
            f"`{name}` must be a vector of shape (m,) with m >= 1; got shape {arr.shape}"
        )
    return arr


def as_positions(x: ArrayLike, chains: int, name: str = "init") -> np.ndarray:
    """Return starting points for ``chains`` chains as an array of shape ``(chains, m)``.

    Parameters
    ----------
    x : array_like, shape (m,) or (chains, m)
        One point shared by all chains, or one point per chain.
    chains : int
        Number of chains.
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    numpy.ndarray, shape (chains, m)
        Float64 starting points.

    Raises
    ------
    ValueError
        If ``x`` is non-finite or of the wrong shape.
    """
    arr = as_finite(x, name)
    if arr.ndim == 1 and arr.shape[0] >= 1:
        return np.broadcast_to(arr, (chains, arr.shape[0])).copy()
    if arr.ndim == 2 and arr.shape[0] == chains and arr.shape[1] >= 1:
        return arr
    raise ValueError(
        f"`{name}` must have shape (m,) or (chains, m) = ({chains}, m) with m >= 1; "
        f"got shape {arr.shape}"
    )


def as_batch(x: ArrayLike, name: str = "positions") -> np.ndarray:
    """Return points of a batch of chains as a finite float64 array of shape ``(n, m)``.

    Parameters
    ----------
    x : array_like, shape (n, m)
        One point per chain, ``n, m >= 1``.
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    numpy.ndarray, shape (n, m)
        Float64 copy of ``x``.

    Raises
    ------
    ValueError
        If ``x`` is non-finite or not of shape ``(n, m)``.
    """
    arr = as_finite(x, name)
    if arr.ndim != 2 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise ValueError(
            f"`{name}` must have shape (n, m) with n, m >= 1 (one row per chain); "
            f"got shape {arr.shape}"
        )
    return arr


def check_generators(generators: Any, n: int, name: str = "generators") -> None:
    """Raise unless ``generators`` is a sequence of ``n`` generators, one per chain.

    Parameters
    ----------
    generators : sequence of numpy.random.Generator
        Value to check.
    n : int
        Number of chains.
    name : str, optional
        Argument name used in error messages.

    Raises
    ------
    TypeError
        If an entry is not a :class:`numpy.random.Generator`.
    ValueError
        If there are not ``n`` entries.
    """
    try:
        k = len(generators)
    except TypeError:
        raise TypeError(
            f"`{name}` must be a sequence of numpy.random.Generator, one per chain; "
            f"got {type(generators).__name__}"
        ) from None
    if k != n:
        raise ValueError(f"`{name}` must hold one generator per chain ({n}); got {k}")
    for g in generators:
        if not isinstance(g, np.random.Generator):
            raise TypeError(
                f"`{name}` must hold numpy.random.Generator objects; got {type(g).__name__}"
            )


def as_mean(x: ArrayLike, name: str = "mean") -> np.ndarray:
    """Return a finite mean vector of shape ``(m,)``.

    Parameters
    ----------
    x : array_like, shape (m,)
        The mean.
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    numpy.ndarray, shape (m,)
        Float64 copy of ``x``.
    """
    return as_position(x, name)


def as_covariance(c: ArrayLike, dim: int, name: str = "cov") -> np.ndarray:
    """Return the lower Cholesky factor of a symmetric positive definite ``(dim, dim)`` matrix.

    Parameters
    ----------
    c : array_like, shape (dim, dim)
        Covariance matrix.
    dim : int
        Required size.
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    numpy.ndarray, shape (dim, dim)
        Lower-triangular ``L`` with ``L @ L.T == c``.

    Raises
    ------
    ValueError
        If ``c`` is non-finite, not of shape ``(dim, dim)``, not symmetric, or not
        positive definite (the message gives the smallest eigenvalue).
    """
    arr = as_finite(c, name)
    if arr.shape != (dim, dim):
        raise ValueError(f"`{name}` must have shape ({dim}, {dim}); got shape {arr.shape}")
    scale = max(float(np.max(np.abs(arr))), np.finfo(float).tiny)
    asym = float(np.max(np.abs(arr - arr.T)))
    if asym > 1e-10 * scale:
        raise ValueError(f"`{name}` must be symmetric; largest |c - c.T| entry is {asym:.3g}")
    arr = 0.5 * (arr + arr.T)
    try:
        return np.linalg.cholesky(arr)
    except np.linalg.LinAlgError:
        smallest = float(np.linalg.eigvalsh(arr)[0])
        raise ValueError(
            f"`{name}` must be positive definite; smallest eigenvalue is {smallest:.3g}"
        ) from None


def as_df(df: float | None, name: str = "df") -> float:
    """Return Student-t degrees of freedom, ``inf`` for a normal distribution.

    Parameters
    ----------
    df : float or None
        Degrees of freedom; ``None`` or ``inf`` mean a normal distribution.
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    float
        Positive degrees of freedom, possibly ``inf``.

    Raises
    ------
    TypeError
        If ``df`` is not a real number.
    ValueError
        If ``df`` is not positive or is NaN.
    """
    if df is None:
        return math.inf
    if isinstance(df, bool) or not isinstance(df, numbers.Real):
        raise TypeError(f"`{name}` must be a positive real number or None; got {_show(df)}")
    value = float(df)
    if not value > 0:
        raise ValueError(f"`{name}` must be positive (or None for a normal); got {_show(df)}")
    return value


def as_int(n: Any, name: str, *, minimum: int) -> int:
    """Return ``n`` as a Python int, raising unless it is an integer ``>= minimum``.

    Parameters
    ----------
    n : int
        Value to check.
    name : str
        Argument name used in error messages.
    minimum : int
        Smallest allowed value.

    Returns
    -------
    int
        ``n``.

    Raises
    ------
    TypeError
        If ``n`` is not an integer (booleans are refused).
    ValueError
        If ``n < minimum``.
    """
    if isinstance(n, bool) or not isinstance(n, numbers.Integral):
        raise TypeError(f"`{name}` must be an integer; got {type(n).__name__} {_show(n)}")
    value = int(n)
    if value < minimum:
        raise ValueError(f"`{name}` must be >= {minimum}; got {value}")
    return value


def check_callable(f: Any, name: str) -> None:
    """Raise :class:`TypeError` unless ``f`` is callable.

    Parameters
    ----------
    f : object
        Value to check.
    name : str
        Argument name used in error messages.

    Raises
    ------
    TypeError
        If ``f`` is not callable.
    """
    if not callable(f):
        raise TypeError(f"`{name}` must be callable; got {type(f).__name__}")


class RowError(ValueError):
    """A log density value is not usable (not finite at a start, or not real) at one row.

    Parameters
    ----------
    message : str
        What is wrong.
    row : int
        Row of the batch of points where it is wrong.
    """

    def __init__(self, message: str, row: int):
        super().__init__(message)
        self.row = row


def scalar_as_batch(logdensity: Callable[[np.ndarray], float], name: str = "logdensity"):
    """Wrap a log density of one point, ``(m,) -> float``, as a batched one.

    Parameters
    ----------
    logdensity : callable
        ``(m,) -> float``.
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    callable
        ``(k, m) -> (k,)``, one call of ``logdensity`` per row.

    Raises
    ------
    TypeError
        If ``logdensity`` is not callable.
    """
    check_callable(logdensity, name)

    def batched(x: np.ndarray) -> np.ndarray:
        out = np.empty(x.shape[0])
        for i, row in enumerate(x):
            value = logdensity(row)
            if type(value) is float or type(value) is np.float64:
                out[i] = value
                continue
            arr = np.asarray(value)
            if arr.ndim != 0 or arr.dtype.kind not in "fiu":
                raise RowError(
                    f"`{name}` must return a real scalar; at {row} it returned "
                    f"{type(value).__name__} of shape {arr.shape}",
                    i,
                )
            out[i] = arr
        return out

    return batched


def batch_values(logdensity: Callable[[np.ndarray], Any], x: np.ndarray, name: str) -> np.ndarray:
    """Evaluate a batched log density at ``x`` of shape ``(k, m)``; check shape and type.

    Parameters
    ----------
    logdensity : callable
        ``(k, m) -> (k,)``.
    x : numpy.ndarray, shape (k, m)
        Points.
    name : str
        Argument name used in error messages.

    Returns
    -------
    numpy.ndarray, shape (k,)
        Float64 values.

    Raises
    ------
    ValueError
        If the values are not real or not of shape ``(k,)``.
    """
    value = logdensity(x)
    arr = np.asarray(value)
    k = x.shape[0]
    if arr.shape != (k,) or arr.dtype.kind not in "fiu":
        raise ValueError(
            f"`{name}` must map points of shape (k, m) = {x.shape} to real values of shape "
            f"({k},); got {type(value).__name__} of dtype {arr.dtype} and shape {arr.shape}"
        )
    return arr.astype(np.float64, copy=False)


def initial_logdensities(
    logdensity: Callable[[np.ndarray], Any], positions: np.ndarray, name: str = "logdensity"
) -> np.ndarray:
    """Evaluate a batched log density at starting points and check that it is finite.

    Parameters
    ----------
    logdensity : callable
        Batched log density, ``(k, m) -> (k,)``.
    positions : numpy.ndarray, shape (k, m)
        Starting points.
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    numpy.ndarray, shape (k,)
        ``logdensity(positions)``.

    Raises
    ------
    TypeError
        If ``logdensity`` is not callable.
    RowError
        A :class:`ValueError` naming the first row where the value is not finite (NaN,
        ``+inf`` or ``-inf``: a chain cannot start outside the support) or not a real
        scalar.
    ValueError
        If the values do not have shape ``(k,)``.
    """
    check_callable(logdensity, name)
    values = batch_values(logdensity, positions, name)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        i = int(bad[0])
        raise RowError(
            f"`{name}` must be finite at the starting point; got {float(values[i])!r} at "
            f"{positions[i]}",
            i,
        )
    return values


def step_logdensities(logdensity: Callable[[np.ndarray], Any], x: np.ndarray) -> np.ndarray:
    """Evaluate a batched log density at proposals inside a kernel step.

    NaN counts as ``-inf`` (the proposal is rejected); ``+inf`` raises, because a chain
    that accepts it can never leave.

    Parameters
    ----------
    logdensity : callable
        Batched log density, ``(k, m) -> (k,)``.
    x : numpy.ndarray, shape (k, m)
        Proposals.

    Returns
    -------
    numpy.ndarray, shape (k,)
        ``logdensity(x)``, NaN replaced by ``-inf``.

    Raises
    ------
    ValueError
        If a value is ``+inf``, or the values do not have shape ``(k,)``.
    """
    values = batch_values(logdensity, x, "logdensity")
    if not np.add.reduce(values) < np.inf:  # a NaN or +inf (or an overflowing sum)
        odd = ~(values < np.inf)
        if np.any(values == np.inf):
            i = int(np.flatnonzero(values == np.inf)[0])
            raise ValueError(
                f"`logdensity` returned +inf at {x[i]}; a log density must be bounded above"
            )
        values = np.where(odd, -np.inf, values)
    return values


def as_generator(rng: Any, name: str = "rng") -> np.random.Generator:
    """Return :func:`numpy.random.default_rng` of ``rng``, naming the argument on failure.

    Parameters
    ----------
    rng : None, int, array_like of int, numpy.random.SeedSequence, BitGenerator or Generator
        Seed or generator.
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    numpy.random.Generator
        The generator (``rng`` itself if it is one).

    Raises
    ------
    TypeError
        If ``rng`` cannot seed a generator.
    """
    if isinstance(rng, np.random.RandomState):
        raise TypeError(
            f"`{name}` must be None, a non-negative int seed, a SeedSequence or a "
            "numpy.random.Generator; got a legacy numpy.random.RandomState, which cannot "
            "spawn independent streams: use numpy.random.default_rng(seed)"
        )
    try:
        return np.random.default_rng(rng)
    except (TypeError, ValueError) as exc:
        raise TypeError(
            f"`{name}` must be None, a non-negative int seed, a SeedSequence or a "
            f"numpy.random.Generator; got {type(rng).__name__} {rng!r}"
        ) from exc
