"""Argument checks shared by the public entry points.

Every check raises at the public boundary with a message naming the argument, what was
expected and what was received (the style of scipy's ``vonmises_fisher``). Nothing is
cast silently: complex input is refused (never cut to its real part), strings are
never parsed as numbers, and bools are not taken for numbers where a number is meant.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from . import _linalg

__all__ = [
    "as_real_array",
    "as_finite_array",
    "as_real_scalar",
    "as_int",
    "as_rng",
    "as_square_matrix",
    "as_symmetric_matrix",
    "as_psd_matrix",
    "as_unit_vectors",
    "as_shape",
    "as_forgetting",
    "show",
    "check_t_sigma",
    "SYMMETRY_RTOL",
    "UNIT_NORM_TOL",
]

#: Relative tolerance (w.r.t. the largest absolute entry) for a matrix to count as symmetric.
SYMMETRY_RTOL = 1e-10
#: Absolute tolerance on ``| |x| - 1 |`` for a point to count as on the unit sphere.
UNIT_NORM_TOL = 1e-6


def show(x: object) -> str:
    """``repr`` for messages, numpy scalars as Python's: ``nan``, not ``np.float64(nan)``.

    A numpy scalar or 0-d array shows as the ``repr`` of its Python value; a tuple or
    list shows its items so; anything else is its plain ``repr``.
    """
    if isinstance(x, np.generic) or (isinstance(x, np.ndarray) and x.ndim == 0):
        return repr(x.item())
    if isinstance(x, (tuple, list)):
        inner = ", ".join(show(v) for v in x)
        if isinstance(x, list):
            return f"[{inner}]"
        return f"({inner},)" if len(x) == 1 else f"({inner})"
    return repr(x)


def _kind_error(x: object, name: str, what: str) -> Exception | None:
    """Return a TypeError for complex input, a ValueError for strings, or None."""
    if isinstance(x, (str, bytes)):
        return ValueError(f"`{name}` must be {what}; got {type(x).__name__} {show(x)}")
    dtype = getattr(x, "dtype", None)
    if dtype is None:
        try:
            dtype = np.asarray(x).dtype
        except Exception:  # noqa: BLE001 - ragged or exotic input: let the cast decide
            return None
    if np.issubdtype(dtype, np.complexfloating):
        return TypeError(
            f"`{name}` must be real; got complex values (dtype {dtype}); pass the real "
            "part explicitly (x.real) if the imaginary part is meant to be dropped"
        )
    if dtype.kind in "USV":
        return ValueError(f"`{name}` must be {what}; got strings or bytes (dtype {dtype})")
    return None


def as_real_array(x: ArrayLike, name: str) -> np.ndarray:
    """Return ``x`` as a float64 array without any silent cast, or raise.

    Parameters
    ----------
    x : array_like
        Input; real numbers (ints, floats, bools).
    name : str
        Argument name used in error messages.

    Returns
    -------
    numpy.ndarray
        Float64 array (non-finite entries allowed).

    Raises
    ------
    TypeError
        If ``x`` is complex.
    ValueError
        If ``x`` holds strings (never parsed, even ``"1.5"``) or is not numeric (e.g.
        ``None``, ragged nested lists).
    """
    err = _kind_error(x, name, "a real numeric array")
    if err is not None:
        raise err
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"`{name}` must be a real numeric array; got {type(x).__name__}") from exc
    return arr


def as_finite_array(x: ArrayLike, name: str, *, ndim: int | None = None) -> np.ndarray:
    """Return ``x`` as a float64 array, raising if it is non-finite or of the wrong rank.

    Parameters
    ----------
    x : array_like
        Input.
    name : str
        Argument name used in error messages.
    ndim : int, optional
        Required number of dimensions.

    Returns
    -------
    numpy.ndarray
        Float64 array.

    Raises
    ------
    TypeError
        If ``x`` is complex (see :func:`as_real_array`).
    ValueError
        If ``x`` is not numeric (strings included), has non-finite entries or the wrong
        number of dimensions.
    """
    arr = as_real_array(x, name)
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"`{name}` must have {ndim} dimension(s); got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(
            f"`{name}` must be finite; entry {tuple(int(i) for i in bad)} is "
            f"{show(arr[tuple(bad)])}"
        )
    return arr


def as_real_scalar(
    x: object, name: str, *, positive: bool = False, finite: bool = True
) -> float:
    """Return a real number (Python or numpy scalar, or 0-d array) as a float, or raise.

    Parameters
    ----------
    x : object
        Input.
    name : str
        Argument name used in error messages.
    positive : bool, optional
        Require ``x > 0``.
    finite : bool, optional
        Require a finite value.

    Returns
    -------
    float
        The value.

    Raises
    ------
    TypeError
        If ``x`` is not a real number: a string, ``None``, a bool, a complex number or an
        array with more than one element.
    ValueError
        If it is not finite (with ``finite``) or not positive (with ``positive``).
    """
    what = "a real number"
    if isinstance(x, (bool, np.bool_)) or x is None:
        raise TypeError(f"`{name}` must be {what}; got {type(x).__name__} {show(x)}")
    err = _kind_error(x, name, what)
    if err is not None:
        raise TypeError(str(err).replace("must be real;", f"must be {what};")) from None
    if isinstance(x, np.ndarray):
        if x.shape != ():
            raise TypeError(f"`{name}` must be {what}; got an array of shape {x.shape}")
        if x.dtype.kind == "b":
            raise TypeError(f"`{name}` must be {what}; got a bool array")
    elif not isinstance(x, (int, float, np.integer, np.floating)):
        raise TypeError(f"`{name}` must be {what}; got {type(x).__name__} {show(x)}")
    val = float(x)
    if finite and not np.isfinite(val):
        raise ValueError(f"`{name}` must be finite; got {show(x)}")
    if positive and not val > 0:
        raise ValueError(f"`{name}` must be positive; got {show(x)}")
    return val


def as_int(x: object, name: str, *, minimum: int | None = None) -> int:
    """Return an integer (Python or numpy int, not a bool) as an int, or raise.

    Parameters
    ----------
    x : object
        Input.
    name : str
        Argument name used in error messages.
    minimum : int, optional
        Smallest allowed value.

    Returns
    -------
    int
        The value.

    Raises
    ------
    TypeError
        If ``x`` is not an integer (a bool, a float such as ``2.0``, a string, ...).
    ValueError
        If it is below ``minimum``.
    """
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer)):
        raise TypeError(f"`{name}` must be an int; got {type(x).__name__} {show(x)}")
    val = int(x)
    if minimum is not None and val < minimum:
        raise ValueError(f"`{name}` must be at least {minimum}; got {val}")
    return val


def as_bool(x: object, name: str) -> bool:
    """Return a bool (Python or numpy), or raise: no truthiness of strings, lists, ints.

    Parameters
    ----------
    x : object
        Input.
    name : str
        Argument name used in error messages.

    Returns
    -------
    bool
        The value.

    Raises
    ------
    TypeError
        If ``x`` is not ``True`` / ``False`` (``'no'``, ``[0]``, ``1`` and ``None`` are
        refused: their truth value is not what was meant).
    """
    if not isinstance(x, (bool, np.bool_)):
        raise TypeError(f"`{name}` must be True or False; got {type(x).__name__} {x!r}")
    return bool(x)


def as_rng(rng: object, name: str = "rng") -> np.random.Generator:
    """Return ``numpy.random.default_rng(rng)``, refusing what cannot seed it by name.

    Parameters
    ----------
    rng : None, int, sequence of int, SeedSequence, BitGenerator or Generator
        Seed or generator (a Generator is returned as is).
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    numpy.random.Generator
        The generator.

    Raises
    ------
    TypeError
        For anything else (a string, a float, a bool, a legacy ``RandomState``, ...).
    ValueError
        For a negative seed.
    """
    if isinstance(rng, np.random.Generator):
        return rng
    if rng is None or isinstance(rng, (np.random.SeedSequence, np.random.BitGenerator)):
        return np.random.default_rng(rng)
    msg = (
        f"`{name}` must be None, a non-negative int seed (or a sequence of them), a "
        f"SeedSequence, a BitGenerator or a numpy.random.Generator; got "
        f"{type(rng).__name__} {rng!r}"
    )
    if isinstance(rng, (bool, np.bool_, str, bytes)):
        raise TypeError(msg)
    seed = np.asarray(rng) if isinstance(rng, (list, tuple, np.ndarray)) else rng
    if isinstance(seed, np.ndarray):
        if seed.dtype.kind not in "iu" or seed.size == 0:
            raise TypeError(msg)
        if np.any(seed < 0):
            raise ValueError(f"`{name}` seeds must be non-negative; got {show(rng)}")
    elif isinstance(seed, (int, np.integer)):
        if seed < 0:
            raise ValueError(f"`{name}` must be a non-negative int seed; got {show(rng)}")
    else:
        raise TypeError(msg)
    return np.random.default_rng(seed)


def as_square_matrix(a: ArrayLike, name: str, *, min_dim: int = 1) -> np.ndarray:
    """Return ``a`` as a finite square float64 matrix of size at least ``min_dim``.

    Parameters
    ----------
    a : array_like
        Input matrix.
    name : str
        Argument name used in error messages.
    min_dim : int, optional
        Smallest allowed size.

    Returns
    -------
    numpy.ndarray
        Array of shape ``(d, d)``.

    Raises
    ------
    ValueError
        If ``a`` is not a finite square matrix of size at least ``min_dim``.
    """
    arr = as_finite_array(a, name, ndim=2)
    if arr.shape[0] != arr.shape[1]:
        raise ValueError(f"`{name}` must be a square matrix; got shape {arr.shape}")
    if arr.shape[0] < min_dim:
        raise ValueError(f"`{name}` must be at least {min_dim} x {min_dim}; got shape {arr.shape}")
    return arr


def as_symmetric_matrix(a: ArrayLike, name: str, *, min_dim: int = 1) -> np.ndarray:
    """Return ``a`` symmetrised, after checking that it is symmetric within tolerance.

    The tolerance is ``SYMMETRY_RTOL`` times the largest absolute entry.

    Parameters
    ----------
    a : array_like
        Input matrix.
    name : str
        Argument name used in error messages.
    min_dim : int, optional
        Smallest allowed size.

    Returns
    -------
    numpy.ndarray
        ``(a + a.T) / 2``.

    Raises
    ------
    ValueError
        If ``a`` is not square, finite and symmetric.
    """
    arr = as_square_matrix(a, name, min_dim=min_dim)
    scale = float(np.max(np.abs(arr))) if arr.size else 0.0
    asym = float(np.max(np.abs(arr - arr.T))) if arr.size else 0.0
    if asym > SYMMETRY_RTOL * max(scale, np.finfo(float).tiny):
        raise ValueError(
            f"`{name}` must be symmetric; largest |a_ij - a_ji| is {asym:.3g} "
            f"(largest entry {scale:.3g})"
        )
    return 0.5 * arr + 0.5 * arr.T  # not 0.5 * (arr + arr.T): that overflows near 1e308


def as_psd_matrix(
    a: ArrayLike, name: str, *, strict: bool = False, rtol: float = 1e-10
) -> np.ndarray:
    r"""Return a symmetric positive (semi-)definite matrix, or raise.

    The test is invariant to the units of the coordinates: it is applied to the
    diagonally scaled matrix :math:`C = D^{-1/2} A D^{-1/2}`, :math:`D = \mathrm{diag}(A)`
    (a correlation matrix when ``A`` is a covariance), so ``diag(1e-14, 1e2)`` is positive
    definite and ``diag(-1e-12, 1)`` is not semi-definite.

    Parameters
    ----------
    a : array_like
        Input matrix.
    name : str
        Argument name used in error messages.
    strict : bool, optional
        Require positive definiteness instead of semi-definiteness.
    rtol : float, optional
        Eigenvalues of ``C`` down to ``-rtol`` count as zero (``> rtol`` is required
        with ``strict``). Negative diagonal entries are never accepted.

    Returns
    -------
    numpy.ndarray
        The symmetrised matrix.

    Raises
    ------
    ValueError
        If ``a`` is not symmetric or not positive (semi-)definite.
    """
    arr = as_symmetric_matrix(a, name)
    what = "positive definite" if strict else "positive semi-definite"
    diag = np.diag(arr).copy()
    dscale = float(np.max(np.abs(diag))) if diag.size else 0.0

    def fail(detail: str):
        eig = np.linalg.eigvalsh(arr)
        raise ValueError(f"`{name}` must be {what}; smallest eigenvalue is {eig[0]:.3g}{detail}")

    if diag.size and (np.min(diag) < 0 or (strict and np.min(diag) <= 0)):
        fail(f" (diagonal entry {np.min(diag):.3g})")
    pos = diag > 0
    if not np.all(pos):
        # a zero variance forces its row and column to vanish
        off = np.abs(arr[~pos][:, pos]) if np.any(pos) else np.zeros(0)
        tol = rtol * np.sqrt(dscale) * np.sqrt(diag[pos])[None, :] if np.any(pos) else 0.0
        if off.size and np.any(off > tol):
            fail(" (a zero diagonal entry with a non-zero off-diagonal one)")
    if np.any(pos):
        sc = 1.0 / np.sqrt(diag[pos])
        C = arr[np.ix_(pos, pos)] * sc[:, None] * sc[None, :]
        emin = float(np.linalg.eigvalsh(0.5 * (C + C.T))[0])
        if emin < -rtol or (strict and emin <= rtol):
            fail(f" (smallest eigenvalue of the diagonally scaled matrix {emin:.3g})")
    return arr


def as_unit_vectors(x: ArrayLike, name: str, dim: int, *, tol: float = UNIT_NORM_TOL) -> np.ndarray:
    """Return points of the unit sphere in R^dim with shape ``(..., dim)``, or raise.

    Parameters
    ----------
    x : array_like
        Points, last axis of length ``dim``.
    name : str
        Argument name used in error messages.
    dim : int
        Ambient dimension.
    tol : float, optional
        Allowed deviation of the Euclidean norm from 1.

    Returns
    -------
    numpy.ndarray
        Float64 array of shape ``(..., dim)``.

    Raises
    ------
    ValueError
        If the last axis is not of length ``dim``, an entry is non-finite, or a norm
        differs from 1 by more than ``tol``.
    """
    arr = as_finite_array(x, name)
    if arr.ndim == 0 or arr.shape[-1] != dim:
        raise ValueError(f"`{name}` must have shape (..., {dim}); got shape {arr.shape}")
    norms = np.linalg.norm(arr, axis=-1)
    dev = np.abs(norms - 1.0)
    if dev.size and float(np.max(dev)) > tol:
        idx = np.unravel_index(int(np.argmax(dev)), dev.shape)
        raise ValueError(
            f"`{name}` must hold unit vectors (|x| = 1 within {tol:g}); the vector at index "
            f"{tuple(int(i) for i in idx)} has norm {norms[idx]:.12g}"
        )
    return arr


def as_shape(shape: int | tuple[int, ...], name: str = "shape") -> tuple[int, ...]:
    """Return a sample shape as a tuple of non-negative ints, or raise.

    Parameters
    ----------
    shape : int or tuple of int
        Requested sample shape.
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    tuple of int
        The shape.

    Raises
    ------
    ValueError
        If an entry is negative or not an integer.
    """
    bad = ValueError(f"`{name}` must be an int or a tuple of ints; got {show(shape)}")
    if isinstance(shape, (str, bytes, bool, np.bool_)):
        raise bad
    if isinstance(shape, (int, np.integer)):
        shape = (int(shape),)
    try:
        items = tuple(shape)
    except TypeError:
        raise bad from None
    if any(isinstance(s, (str, bytes, bool, np.bool_)) for s in items):
        raise bad
    try:
        out = tuple(int(s) for s in items)
    except (TypeError, ValueError):
        raise bad from None
    if any(int(s) != s for s in items):
        raise ValueError(f"`{name}` must contain integers; got {show(shape)}")
    if any(s < 0 for s in out):
        raise ValueError(f"`{name}` must contain non-negative sizes; got {out}")
    return out


def as_forgetting(forgetting: float, name: str = "forgetting") -> float:
    """Return a forgetting factor in (0, 1], or raise.

    Parameters
    ----------
    forgetting : float
        Forgetting factor lambda.
    name : str, optional
        Argument name used in error messages.

    Returns
    -------
    float
        The forgetting factor.

    Raises
    ------
    TypeError
        If it is not a real number (a string such as ``'0.9x'``, ``None``, a bool).
    ValueError
        If it is not a finite number in (0, 1].
    """
    lam = as_real_scalar(forgetting, name, finite=False)
    if not np.isfinite(lam) or not (0.0 < lam <= 1.0):
        raise ValueError(f"`{name}` must lie in (0, 1]; got {show(forgetting)}")
    return lam


def check_t_sigma(S: np.ndarray, name: str = "Sigma") -> None:
    """Raise if ``t' S t = 0`` for some ``t = [theta; -1]`` (tested in unit-free scaling)."""
    sc = _linalg.equilibrate(S)
    w, U = np.linalg.eigh(S * sc[:, None] * sc[None, :])
    null = w <= _linalg.NULL_RTOL * max(float(np.max(np.abs(w))), np.finfo(float).tiny)
    if float(np.sum(U[-1, null] ** 2)) > 1e-12:
        raise ValueError(
            f"`{name}` vanishes on some t = [theta; -1] (t' Sigma t = 0): its null space "
            "must lie in the regressor coordinates (an exact output makes the kernel singular)"
        )
