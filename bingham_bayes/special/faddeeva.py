r"""The Faddeeva function :math:`w(z) = e^{-z^2}\operatorname{erfc}(-iz)`.

Two implementations:

:func:`wofz`
    numpy, through ``scipy.special.wofz`` (S. G. Johnson's Faddeeva package): accurate
    to a few ulps in the whole complex plane; not differentiable by autograd. Use it
    for reference values and wherever numpy is enough.
:func:`wofz_weideman`
    torch (complex128), Weideman's (1994) rational approximation with ``n`` terms:
    batched, differentiable by torch autograd, and accurate to about ``2e-14``
    (relative) in the closed upper half plane for the default ``n = 36``. Use it inside
    torch computations that need gradients (the variational ELBO of
    :mod:`bingham_bayes.approx.vb1d`).

Properties used here and in the tests:

.. math::

    w(-z) = 2 e^{-z^2} - w(z), \qquad w(-\bar z) = \overline{w(z)}, \qquad
    w'(z) = \frac{2i}{\sqrt\pi} - 2 z\, w(z).

For :math:`\operatorname{Im} z > 0`,
:math:`w(z) = \frac{i}{\pi}\int_{-\infty}^{\infty} \frac{e^{-t^2}}{z - t}\,dt`, which
makes :math:`w` the characteristic tool for Gaussian expectations of rational functions
(the Voigt profile is :math:`\operatorname{Re} w`).

References
----------
.. [1] J. A. C. Weideman, "Computation of the complex error function", SIAM J. Numer.
   Anal. 31(5), 1497-1518, 1994.
.. [2] S. G. Johnson, "Faddeeva Package", http://ab-initio.mit.edu/Faddeeva (the
   algorithm behind ``scipy.special.wofz``).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch
from numpy.typing import ArrayLike
from scipy import special

__all__ = ["wofz", "wofz_weideman", "weideman_coefficients", "DEFAULT_N", "WEIDEMAN_RTOL"]

#: Default number of terms of Weideman's approximation. Measured maximum relative error
#: vs ``scipy.special.wofz`` over the upper half plane: 4.3e-7 (n = 16), 4.2e-10 (24),
#: 3.1e-13 (32), 1.9e-14 (36); more terms do not improve on round-off (1.8e-14 at 40-64).
DEFAULT_N = 36

#: Documented bound on the maximum relative error ``|w_n(z) - w(z)| / |w(z)|`` of
#: :func:`wofz_weideman` with ``n = DEFAULT_N`` in the closed upper half plane, asserted
#: in ``tests/special/test_faddeeva.py`` (measured: 1.9e-14).
WEIDEMAN_RTOL = 1e-13


def wofz(z: ArrayLike) -> np.ndarray:
    r"""Faddeeva function :math:`w(z) = e^{-z^2}\operatorname{erfc}(-iz)` (scipy).

    Parameters
    ----------
    z : array_like
        Complex (or real) arguments, any shape.

    Returns
    -------
    numpy.ndarray
        Complex128 array of the shape of ``z`` (0-d for a scalar). Non-finite entries
        propagate as in ``scipy.special.wofz``; the value overflows to ``inf`` deep in
        the lower half plane where :math:`|e^{-z^2}|` exceeds the float range.

    Raises
    ------
    ValueError
        If ``z`` is not numeric.

    Notes
    -----
    A thin wrapper of ``scipy.special.wofz``, accurate to a few ulps (relative) in the
    whole complex plane (Johnson's Faddeeva package, [2]_ in the module docstring).

    Examples
    --------
    >>> from bingham_bayes.special.faddeeva import wofz
    >>> complex(wofz(0.0))
    (1+0j)
    """
    try:
        arr = np.asarray(z, dtype=np.complex128)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"`z` must be a numeric (complex) array; got {type(z).__name__}") from exc
    return np.asarray(special.wofz(arr))


@functools.lru_cache(maxsize=32)
def weideman_coefficients(n: int) -> tuple[float, tuple[float, ...]]:
    r"""Return the scale ``L`` and the polynomial coefficients of Weideman's approximation.

    Cached per ``n``; the coefficients are returned as an immutable tuple.

    Parameters
    ----------
    n : int
        Number of terms (degree ``n - 1`` polynomial), at least 1.

    Returns
    -------
    L : float
        The scale :math:`L = 2^{-1/4} \sqrt{n}` (Weideman's choice).
    coefficients : tuple of float
        :math:`a_n, a_{n-1}, \dots, a_1`, highest degree first (Horner order).

    Raises
    ------
    ValueError
        If ``n`` is not a positive integer.

    Notes
    -----
    With the Moebius map :math:`t = L \tan(\theta/2)`, the function
    :math:`f(t) = e^{-t^2}(L^2 + t^2)` is a smooth :math:`2\pi`-periodic function of
    :math:`\theta` and its Fourier coefficients :math:`a_k` (computed here by an FFT on
    :math:`4n` equispaced points in :math:`\theta`) give

    .. math::

        w(z) \approx \frac{2}{(L - iz)^2} \sum_{k=0}^{n-1} a_{k+1} Z^k
        + \frac{1}{\sqrt\pi (L - iz)}, \qquad Z = \frac{L + iz}{L - iz},

    for :math:`\operatorname{Im} z \ge 0`, where :math:`|Z| \le 1`.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"`n` must be a positive integer; got {n!r}")
    n = int(n)
    m = 2 * n
    k = np.arange(-m + 1, m)
    scale = math.sqrt(n / math.sqrt(2.0))
    t = scale * np.tan(0.5 * k * np.pi / m)
    f = np.concatenate([[0.0], np.exp(-(t**2)) * (scale**2 + t**2)])
    a = np.real(np.fft.fft(np.fft.fftshift(f))) / (2 * m)
    return scale, tuple(float(c) for c in a[1 : n + 1][::-1])


def _weideman_upper(z: torch.Tensor, n: int) -> torch.Tensor:
    """Weideman's rational approximation, valid for ``Im z >= 0``."""
    scale, coeffs = weideman_coefficients(n)
    den = scale - 1j * z
    big_z = (scale + 1j * z) / den
    p = torch.full_like(z, coeffs[0])
    for c in coeffs[1:]:
        p = p * big_z + c
    return 2.0 * p / den**2 + (1.0 / math.sqrt(math.pi)) / den


def wofz_weideman(z: ArrayLike | torch.Tensor, *, n: int = DEFAULT_N) -> torch.Tensor:
    r"""Faddeeva function by Weideman's (1994) rational approximation, in torch.

    Batched and differentiable by torch autograd (holomorphic in ``z``: for
    ``z = x + iy`` with real leaves ``x``, ``y``, autograd gives
    :math:`\partial w/\partial x = w'(z)` and :math:`\partial w/\partial y = i w'(z)`).

    Parameters
    ----------
    z : array_like or torch.Tensor
        Arguments, any shape. Converted to ``torch.complex128`` (a real tensor is
        promoted; gradients flow through the conversion).
    n : int, optional
        Number of terms; coefficients are computed once per ``n`` and cached
        (:func:`weideman_coefficients`).

    Returns
    -------
    torch.Tensor
        Complex128 tensor of the shape of ``z``.

    Raises
    ------
    ValueError
        If ``z`` is not numeric or ``n`` is not a positive integer.

    Notes
    -----
    Domain and accuracy (relative error :math:`|w_n - w| / |w|` vs ``scipy.special.wofz``,
    measured in ``tests/special/test_faddeeva.py`` on a grid with
    :math:`|\operatorname{Re} z| \in \{0\} \cup [10^{-8}, 10^3]` log-spaced and
    :math:`\operatorname{Im} z \in \{0\} \cup [10^{-8}, 10^3]`):

    * Closed upper half plane :math:`\operatorname{Im} z \ge 0`: the approximation
      itself. Bound ``WEIDEMAN_RTOL = 1e-13`` for ``n = 36`` (measured 1.9e-14); for
      other ``n`` see ``DEFAULT_N``. The bound is on the complex value: where
      :math:`|\operatorname{Re} w| \ll |\operatorname{Im} w|` (near the real axis at
      large :math:`|\operatorname{Re} z|`) the real part alone is only accurate to
      about ``1e-14 |w|`` absolutely.
    * Lower half plane :math:`\operatorname{Im} z < 0`: through the reflection
      :math:`w(z) = 2 e^{-z^2} - w(-z)` with :math:`-z` in the upper half plane. The
      absolute error is that of :math:`w(-z)`, so the relative error stays near
      round-off except close to the zeros of :math:`w` (all in the lower half plane,
      e.g. near :math:`\pm 1.99 - 1.35i`), where it is unbounded; the value overflows
      to ``inf`` where :math:`\operatorname{Im}(z)^2 - \operatorname{Re}(z)^2 \gtrsim
      709`, as ``scipy.special.wofz`` does.

    Non-finite input propagates as NaN / inf without an error.

    Examples
    --------
    >>> import torch
    >>> from bingham_bayes.special.faddeeva import wofz_weideman
    >>> w = wofz_weideman(torch.tensor([1j, 2.0 + 0.5j]))
    >>> w.dtype
    torch.complex128
    """
    if isinstance(z, torch.Tensor):
        zt = z.to(torch.complex128)
    else:
        try:
            zt = torch.as_tensor(np.asarray(z, dtype=np.complex128))
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"`z` must be a numeric (complex) array or tensor; got {type(z).__name__}"
            ) from exc
    weideman_coefficients(n)  # validates n
    lower = zt.imag < 0
    w_up = _weideman_upper(torch.where(lower, -zt, zt), n)
    if not bool(lower.any()):
        return w_up
    # Reflection on the lower half plane only; upper-half entries see exp(0) so that no
    # inf / NaN enters the unselected branch (which would poison the gradients).
    z_low = torch.where(lower, zt, torch.zeros_like(zt))
    return torch.where(lower, 2.0 * torch.exp(-(z_low**2)) - w_up, w_up)
