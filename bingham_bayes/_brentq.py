"""Brent's bracketing root finder with the arithmetic of :func:`scipy.optimize.brentq`.

The short-record intervals (:mod:`bingham_bayes.pmlsm.profile`) find a few scalar roots
per record; importing :mod:`scipy.optimize` for them would cost the command line about
0.1 s of its start-up (the package loads its linear-programming, global-optimisation and
sparse solvers too). :func:`brentq` is Brent's method (Brent 1973, Ch. 4) in the
formulation scipy compiles -- inverse quadratic extrapolation while it makes progress,
secant steps after the bracket flips, bisection otherwise -- with the same operations in
the same order, so it evaluates the function at the same points and returns the same
float (checked bit for bit against scipy in ``tests/test_brentq.py``). Standard library
only.

The order of operations follows scipy's C implementation (``scipy/optimize/Zeros/
brentq.c``; SciPy is distributed under the BSD 3-Clause license, Copyright (c) 2001-2002
Enthought, Inc. and 2003 onwards SciPy Developers), itself a form of Brent's ``zeroin``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

__all__ = ["brentq"]

#: scipy's defaults: absolute and relative tolerance (4 machine epsilons), iterations
XTOL, RTOL, MAXITER = 2e-12, 4 * 2.220446049250313e-16, 100


def _div(num: float, den: float) -> float:
    """``num / den`` with IEEE semantics (inf or nan for a zero ``den``, no exception)."""
    if den != 0.0:
        return num / den
    if num == 0.0 or math.isnan(num):
        return math.nan
    return math.inf if (num < 0) == (math.copysign(1.0, den) < 0) else -math.inf


def brentq(f: Callable[[float], float], a: float, b: float, *, xtol: float = XTOL,
           rtol: float = RTOL, maxiter: int = MAXITER) -> float:  # fmt: skip
    """Return a root of ``f`` in the bracket ``[a, b]`` (``f(a)``, ``f(b)`` of opposite sign).

    Parameters
    ----------
    f : callable
        Scalar function of one float, returning a real number.
    a, b : float
        Ends of the bracket (either order).
    xtol, rtol : float, optional
        The root is returned once the bracket is narrower than ``xtol + rtol * |x|``
        (scipy's defaults; ``rtol`` at least 4 machine epsilons).
    maxiter : int, optional
        Iterations before giving up.

    Returns
    -------
    float
        The root, the same float :func:`scipy.optimize.brentq` returns for the same
        arguments.

    Raises
    ------
    ValueError
        If ``f(a)`` and ``f(b)`` have the same sign, ``f`` returns NaN, or a tolerance
        is out of range (as scipy).
    RuntimeError
        If it has not converged after ``maxiter`` iterations (as scipy's ``disp=True``).

    Examples
    --------
    >>> from bingham_bayes._brentq import brentq
    >>> brentq(lambda x: x * x - 2.0, 0.0, 2.0)
    1.4142135623731364
    """
    if not xtol > 0:
        raise ValueError(f"xtol too small ({xtol:g} <= 0)")
    if not rtol >= RTOL:
        raise ValueError(f"rtol too small ({rtol:g} < {RTOL:g})")

    def value(x: float) -> float:
        fx = float(f(x))
        if math.isnan(fx):
            raise ValueError(f"The function value at x={x} is NaN; solver cannot continue.")
        return fx

    x_pre, x_cur = float(a), float(b)
    f_pre, f_cur = value(x_pre), value(x_cur)
    if f_pre * f_cur > 0:
        raise ValueError("f(a) and f(b) must have different signs")
    if f_pre == 0:
        return x_pre
    if f_cur == 0:
        return x_cur
    x_blk = f_blk = s_pre = s_cur = 0.0
    for _ in range(int(maxiter)):
        if f_pre != 0 and f_cur != 0 and (f_pre < 0) != (f_cur < 0):
            # the root lies between x_pre and x_cur: x_pre becomes the far end
            x_blk, f_blk = x_pre, f_pre
            s_pre = s_cur = x_cur - x_pre
        if abs(f_blk) < abs(f_cur):  # keep the smaller |f| at x_cur
            x_pre, x_cur, x_blk = x_cur, x_blk, x_cur
            f_pre, f_cur, f_blk = f_cur, f_blk, f_cur
        delta = (xtol + rtol * abs(x_cur)) / 2
        s_bis = (x_blk - x_cur) / 2
        if f_cur == 0 or abs(s_bis) < delta:
            return x_cur
        bisect = True
        if abs(s_pre) > delta and abs(f_cur) < abs(f_pre):
            if x_pre == x_blk:  # secant (linear interpolation)
                s_try = _div(-f_cur * (x_cur - x_pre), f_cur - f_pre)
            else:  # inverse quadratic extrapolation
                d_pre = _div(f_pre - f_cur, x_pre - x_cur)
                d_blk = _div(f_blk - f_cur, x_blk - x_cur)
                s_try = _div(-f_cur * (f_blk * d_blk - f_pre * d_pre),
                             d_blk * d_pre * (f_blk - f_pre))  # fmt: skip
            limit = abs(s_pre)
            other = 3 * abs(s_bis) - delta
            if other < limit:
                limit = other
            if 2 * abs(s_try) < limit:  # a good short step
                s_pre, s_cur = s_cur, s_try
                bisect = False
        if bisect:
            s_pre = s_cur = s_bis
        x_pre, f_pre = x_cur, f_cur
        if abs(s_cur) > delta:
            x_cur += s_cur
        else:
            x_cur += delta if s_bis > 0 else -delta
        f_cur = value(x_cur)
    raise RuntimeError(f"Failed to converge after {int(maxiter)} iterations.")
