"""Finite-difference steps and tolerances from the error model (the derivative tests).

Let ``s`` be the scale on which ``f`` changes (a posterior standard deviation, the size of
a coordinate) and ``noise`` the relative error of ``f`` in units of its change over one
``s``: ``noise = eps |f(x)| / |f(x + s) - f(x)|`` for a function computed to round-off
(``ratio = |f(x)| / |f(x + s) - f(x)|``, about ``|log density|`` for a log density with ``s``
its standard deviation). A central difference then has error, relative to the derivative,

* first derivative:  ``(h/s)**2 / 6 + noise s / h``, smallest at ``h = noise**(1/3) s``,
  where it is about ``noise**(2/3)``;
* second derivative: ``(h/s)**2 / 12 + 4 noise (s/h)**2``, smallest at
  ``h = noise**(1/4) s``, where it is about ``noise**(1/2)``.

The tolerances below are 10 times these errors: whatever the BLAS summation order of the
machine, round-off cannot decide a test, and a wrong derivative (an error of order one)
still fails it. A fixed tiny step (``1e-6 |x|`` with ``|x| = 1e-4``) lets round-off decide.
"""

from __future__ import annotations

import numpy as np

EPS = float(np.finfo(float).eps)


def _noise(ratio: float) -> float:
    return EPS * max(1.0, float(ratio))


def central_step(scale, ratio: float = 1.0):
    """Step of a central first difference, ``noise**(1/3) * scale`` (array-wise)."""
    return _noise(ratio) ** (1.0 / 3.0) * np.asarray(scale, dtype=float)


def second_step(scale, ratio: float = 1.0):
    """Step of a central second difference, ``noise**(1/4) * scale`` (array-wise)."""
    return _noise(ratio) ** 0.25 * np.asarray(scale, dtype=float)


def central_rtol(ratio: float = 1.0) -> float:
    """Tolerance of a first difference taken with :func:`central_step`: 10 noise^(2/3)."""
    return 10.0 * _noise(ratio) ** (2.0 / 3.0)


def second_rtol(ratio: float = 1.0) -> float:
    """Tolerance of a second difference taken with :func:`second_step`: 10 noise^(1/2)."""
    return 10.0 * _noise(ratio) ** 0.5
