r"""Normalising constant of the Bingham distribution and its derivatives.

All functions take the eigenvalues ``lam`` (shape ``(..., d)``, any order) of the
parameter matrix ``A`` of the density ``exp(x' A x)`` on the unit sphere ``S^(d-1)`` with
respect to the surface measure, so that

.. math:: c(\lambda) = \int_{S^{d-1}} \exp\Big(\sum_i \lambda_i x_i^2\Big)\, dS(x),
          \qquad c(0) = |S^{d-1}| = 2\pi^{d/2} / \Gamma(d/2).

Methods and accuracy (absolute error of :math:`\log c`, measured against mpmath in
``tests/special/test_normalizer.py``):

``bessel`` (d = 2 only)
    Closed form :math:`c = 2\pi e^{(\lambda_1+\lambda_2)/2} I_0(|\lambda_1-\lambda_2|/2)`,
    evaluated with the exponentially scaled Bessel function ``scipy.special.ive``.
    Near machine precision for any finite eigenvalues.
``contour`` (exact)
    Numerical inversion of the Laplace transform of a weighted sum of chi-squares
    (Kume & Wood 2005 representation) on a Talbot contour (Weideman's shape) whose
    scale and node count are chosen for each eigenvalue vector. Error at most
    ``1e-12 + 1e-15 |log c|`` (the second term is the round-off of adding up a large
    ``log c``), verified for every d <= 1000 and eigenvalue spreads from 0 to 1e8:
    the uniform distribution for each d = 2..1000, two- and three-level spectra
    against Kummer-function closed forms, random spectra against a 90-digit inversion,
    and one eigenvalue apart from d - 1 equal ones (``1F1(1/2; d/2; kappa)``) for
    d = 60, 67, ..., 200 and 200 kappa in (0, 2d] each: largest error 0.41 of the bound,
    gradient 1.7e-13. Largest errors measured: 2e-13 for d <= 50, 4.3e-13 for
    d <= 100; beyond, the round-off term dominates (1.8e-12 at d = 1000, where
    ``|log c|`` ~ 1e4). Spectra outside the range (nearly uniform beyond d = 1570)
    raise ``ValueError``; concentrated spectra of any d stay in range. Repeated
    eigenvalues need no special treatment.
``saddlepoint1``, ``saddlepoint2``, ``saddlepoint3``
    Kume & Wood's (2005) first, second and third order saddle-point approximations.
    Fast, approximate; bounds of their error are documented in
    :func:`log_normalizer_saddlepoint`.
``mc``
    Monte Carlo over uniform points of the sphere, with its standard error
    (:func:`log_normalizer_mc`); only useful as a check at low concentration.

Notes
-----
Why the contour method. Shifting the eigenvalues, :math:`\lambda'_i = \sigma - \lambda_i
> 0`, gives :math:`c(\lambda) = e^{\sigma} c(-\lambda')` and, with independent
:math:`Z_i \sim N(0, 1/(2\lambda'_i))` and :math:`R = |Z|^2`,

.. math:: c(-\lambda') = 2\pi^{d/2} \prod_i \lambda_i'^{-1/2} f_R(1),
          \qquad f_R(1) = \frac{1}{2\pi i}\int_{\mathcal C} e^{z}
          \prod_i (1 + z/\lambda'_i)^{-1/2}\, dz.

The shift is chosen so that :math:`E[R] = \sum_i 1/(2\lambda'_i) = 1`, i.e. the
saddle point of the inversion integral sits at :math:`z = 0`. Then every singularity
(branch point :math:`-\lambda'_i`) lies in :math:`(-\infty, -1/2]` and the spread of
:math:`R` is bounded (:math:`\operatorname{Var} R \le 2`) whatever the
concentrations: very large concentrations only move branch points far to the left.

The contour is :math:`z(\theta) = \rho\,(A\theta\cot B\theta + C + iD\theta)`,
:math:`\theta \in (-\pi, \pi)` (Weideman's A, B, C, D), with the midpoint rule on
``N`` nodes (``N/2`` evaluations by conjugate symmetry). Its error has three parts,
two of which are known in closed form before any node is evaluated:

- truncation: the integrand :math:`e^z F(z)` at the open ends
  :math:`z = \rho\tau(\pi)` of the contour. With weights :math:`p_i = 1/(2\lambda'_i)`
  (summing to 1), :math:`\log|e^z F(z)| = \rho \sum_i p_i\,\varphi(\lambda'_i/\rho)`
  is a :math:`p`-average of one function :math:`\varphi`; for a fixed ``d`` the worst
  spectra are therefore two-level ones (the extreme points of that linear program), and
  when :math:`\lambda'` is large and heavily weighted (a nearly uniform, high-dimensional
  distribution, where :math:`R` is concentrated and :math:`F(z) \approx e^{-z}`) the
  scale must grow about like ``d``. A fixed ``N = rho = 28`` (the classical rule) fails
  there: its error grows from 1e-15 at d = 5 to 8e-13 at d = 10, 3.5e-10 at d = 20 and
  2.9e-8 at d = 30 for the uniform distribution.
- cancellation: the integrand where the contour crosses the real axis,
  :math:`x = \rho\tau(0) = 0.171\rho`, is :math:`e^{K(x)}` times the result,
  :math:`K(x) = x - \tfrac12\sum_i \log(1 + x/\lambda'_i)`; round-off grows with it, so
  the scale must stay small when one direction dominates (:math:`K(x) \approx x`).
- discretisation: decays geometrically in ``N`` at a rate that falls as ``rho`` grows.

- the phase rule: the node rule below assumes an integrand that turns slowly between
  nodes. When many eigenvalues are equal and their branch point lies near the ends of
  the contour (one eigenvalue apart from d - 1 equal ones, kappa about 0.6-0.9 d, for
  d >= 60), :math:`\log(e^z F(z))` turns by more than 7 radians between neighbouring
  nodes where the integrand still matters (above the truncation target), and the
  discretisation error reached 2e-10 at d = 200. The change between nodes,
  :math:`|\rho\tau'(\theta) K'(z)|\,2\pi/N`, :math:`K'(z) = 1 - \sum_i 1/(2(\lambda'_i
  + z))`, comes with the sums at no extra pass; where it exceeds 7 the row is summed
  again with proportionally more nodes (up to 600).
- round-off: each term carries an absolute phase error of about
  :math:`\epsilon(2|\mathrm{Im}\,z| + 1)`; where the sum of :math:`|g_k|` times that,
  relative to the result, exceeds 2e-13 (large ``d`` with the scale raised by the
  truncation target: 1.7e-12 at d = 200, kappa = 189), the row is summed again in
  ``numpy.longdouble`` (64-bit mantissa on x86-64; elsewhere no gain).

So for each eigenvalue vector ``rho`` is the largest scale with :math:`K(x) \le 2.5` or,
if the ends then exceed :math:`e^{-36}`, the smallest scale that meets that truncation
target (cancellation then up to :math:`e^4`, else the vector is refused), rounded up to
the grid :math:`1.01^k`; ``N = 4 ceil((28 + 0.3 rho) / 4)``: 36 to 44 nodes for
d <= 10 (36 when a few directions dominate), 48 for the uniform distribution at
d = 30, 80 at d = 300, 120 at d = 1000 (``rho`` from 24 to 400, the largest scale
verified; the uniform distribution needs more beyond d = 1570). Both rules were
calibrated on the uniform (chi-square) and two-level families and checked on the
three-level and random spectra of ``tests/special/test_normalizer.py``. Derivatives with
respect to the eigenvalues are obtained by differentiating the integrand on the same
nodes, so the gradient (the second moments) and Hessian come at almost no extra cost.
Alternatives considered: the holonomic gradient method needs an ODE integration whose
stiffness grows with the concentration; 1-D integral representations exist only for
d <= 4 (they are used as independent references in the tests).

References
----------
.. [1] A. Kume and A. T. A. Wood, "Saddlepoint approximations for the Bingham and
   Fisher-Bingham normalising constants", Biometrika 92(2), 465-476, 2005.
.. [2] J. A. C. Weideman, "Optimizing Talbot's contours for the inversion of the
   Laplace transform", SIAM J. Numer. Anal. 44(6), 2342-2362, 2006.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike
from scipy import special

from .. import _validate

__all__ = [
    "log_sphere_area",
    "log_normalizer",
    "log_normalizer_bessel",
    "log_normalizer_contour",
    "log_normalizer_saddlepoint",
    "log_normalizer_mc",
    "grad_log_normalizer",
    "hess_log_normalizer",
    "saddle_shift",
    "METHODS",
]

METHODS = ("auto", "bessel", "contour", "saddlepoint1", "saddlepoint2", "saddlepoint3", "mc")

# Weideman (2006) optimised Talbot contour shape z(th) = rho (A th cot(B th) + C + i D th).
_TALBOT_A, _TALBOT_B, _TALBOT_C, _TALBOT_D = 0.5017, 0.6407, -0.6122, 0.2645

#: Truncation target: the integrand at the ends of the contour is below e^-36 (~2e-16).
_TRUNCATION_LOG = -36.0
#: Cancellation budget: the integrand where the contour crosses the real axis is at
#: most e^2.5 times the result; it is exceeded only when truncation needs a larger
#: scale (then at most e^4, else the row is refused).
_CANCEL_LOG, _CANCEL_LOG_MAX = 2.5, 4.0
#: Range of the contour scale; the node rule below is verified up to ``_RHO_MAX``.
_RHO_MIN, _RHO_MAX = 20.0, 400.0
#: Ends and real-axis crossing of the unit contour: tau(pi) and tau(0) = A/B + C.
_TAU_END = complex(
    _TALBOT_A * math.pi / math.tan(_TALBOT_B * math.pi) + _TALBOT_C, _TALBOT_D * math.pi
)
_TAU_CROSS = _TALBOT_A / _TALBOT_B + _TALBOT_C
#: Phase rule: ``log(e^z F(z))`` may change by at most this much between neighbouring nodes
#: where the integrand is above the truncation target, else the node count grows in
#: proportion (multiples of ``_PHASE_ROUND``, at most ``_PHASE_PASSES`` re-evaluations and
#: ``_NODES_MAX`` nodes, else the row is refused).
_PHASE_MAX, _PHASE_ROUND, _PHASE_PASSES, _NODES_MAX = 7.0, 4, 8, 600
#: Round-off budget: rows whose bound of the relative round-off of the sum exceeds it are
#: summed again in extended precision (``numpy.longdouble``).
_ROUNDOFF_MAX = 2e-13


def _node_count(rho: np.ndarray) -> np.ndarray:
    """Return the node count (a multiple of 4) for contour scale ``rho`` (module notes)."""
    return (4 * np.ceil((28.0 + 0.3 * rho) / 4.0)).astype(int)


@functools.lru_cache(maxsize=64)
def _talbot_shape(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit-scale nodes ``tau_k`` and weights ``(2/n) tau'(th_k)`` of the n-point rule.

    With the scale ``rho``, ``z_k = rho tau_k`` and ``f(1) ~ sum Im(rho w_k e^z_k F(z_k))``
    (only the upper half of the contour: conjugate symmetry).
    """
    th = (2 * np.arange(n // 2) + 1) * np.pi / n  # midpoints on (0, pi)
    bt = _TALBOT_B * th
    cot = np.cos(bt) / np.sin(bt)
    tau = _TALBOT_A * th * cot + _TALBOT_C + 1j * _TALBOT_D * th
    dtau = (2.0 / n) * (_TALBOT_A * (cot - bt / np.sin(bt) ** 2) + 1j * _TALBOT_D)
    tau.setflags(write=False)
    dtau.setflags(write=False)
    return tau, dtau


def _log_end(rho: np.ndarray, lp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Re log(e^z F(z))`` at the ends ``z = rho tau(pi)`` of the contour, and d/drho."""
    z = rho[..., None] * _TAU_END
    val = rho * _TAU_END.real - 0.5 * np.log(np.abs(1.0 + z / lp)).sum(axis=-1)
    der = _TAU_END.real - 0.5 * np.real(_TAU_END / (lp + z)).sum(axis=-1)
    return val, der


def _log_cross(rho: np.ndarray, lp: np.ndarray) -> np.ndarray:
    """``log(e^x F(x))`` where the contour crosses the real axis, ``x = rho tau(0)``."""
    x = rho * _TAU_CROSS
    return x - 0.5 * np.log1p(x[..., None] / lp).sum(axis=-1)


def _contour_scale(lp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Scale ``rho`` of the contour and node count for each row (shapes ``(...)``).

    The largest scale within the cancellation budget or, if its ends miss the
    truncation target, the smallest larger scale that meets it (module notes). The
    first is the root of the convex increasing ``log(e^x F(x)) = _CANCEL_LOG`` by
    Newton from a quadratic lower bound (monotone convergence after the first step),
    the second by Newton steps on the end value from there, then 2.5% increments until
    the target holds. The third output says whether the row is in range (target met
    within ``_RHO_MAX`` and the cancellation limit).
    """
    if lp.ndim == 1:  # one vector: plain floats are several times faster than numpy
        return _contour_scale_1(lp.tolist())
    inv = 1.0 / lp
    x = np.sqrt(2.0 * _CANCEL_LOG / (0.5 * np.sum(inv * inv, axis=-1)))
    for _ in range(8):
        val = x - 0.5 * np.log1p(x[..., None] * inv).sum(axis=-1) - _CANCEL_LOG
        step = val / (1.0 - 0.5 * np.sum(1.0 / (lp + x[..., None]), axis=-1))
        x = x - step
        if np.all(np.abs(step) <= 1e-3 * x):
            break
    rho = np.clip(x / _TAU_CROSS, _RHO_MIN, _RHO_MAX)
    val, der = _log_end(rho, lp)
    short = val > _TRUNCATION_LOG
    if np.any(short):
        sub, r = lp[short], rho[short]
        v, g = val[short], der[short]
        for _ in range(40):
            # Newton towards the target while the end value decreases, else +2.5%
            newton = np.where(g < 0, r + (_TRUNCATION_LOG - v) / np.where(g < 0, g, -1.0), r)
            r_new = np.where(v > _TRUNCATION_LOG, np.clip(newton, 1.025 * r, 2.0 * r), r)
            r = np.minimum(r_new, _RHO_MAX)
            v, g = _log_end(r, sub)
            if np.all((v <= _TRUNCATION_LOG) | (r >= _RHO_MAX)):
                break
        rho[short] = r
    rho = _quantize(rho)
    ok = (_log_end(rho, lp)[0] <= _TRUNCATION_LOG) & (_log_cross(rho, lp) <= _CANCEL_LOG_MAX)
    return rho, _node_count(rho), ok


def _contour_scale_1(lp: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_contour_scale` for one row, in plain floats (the same iterations)."""
    er, ei = _TAU_END.real, _TAU_END.imag

    def log_end(r: float) -> tuple[float, float]:
        v, g = r * er, er
        for q in lp:  # Re log(1 + r tau/q) and its derivative Re(tau / (q + r tau))
            a, b = q + r * er, r * ei
            v -= 0.25 * math.log((a * a + b * b) / (q * q))
            g -= 0.5 * (er * a + ei * b) / (a * a + b * b)
        return v, g

    x = math.sqrt(2.0 * _CANCEL_LOG / (0.5 * sum(1.0 / (q * q) for q in lp)))
    for _ in range(8):
        val, der = x - _CANCEL_LOG, 1.0
        for q in lp:
            val -= 0.5 * math.log1p(x / q)
            der -= 0.5 / (q + x)
        step = val / der
        x -= step
        if abs(step) <= 1e-3 * x:
            break
    rho = min(max(x / _TAU_CROSS, _RHO_MIN), _RHO_MAX)
    v, g = log_end(rho)
    for _ in range(40):
        if v <= _TRUNCATION_LOG or rho >= _RHO_MAX:
            break
        newton = rho + (_TRUNCATION_LOG - v) / g if g < 0 else rho
        rho = min(min(max(newton, 1.025 * rho), 2.0 * rho), _RHO_MAX)
        v, g = log_end(rho)
    rho = min(float(_RHO_GRID[math.ceil(math.log(rho) / _RHO_STEP - 1e-9)]), _RHO_MAX)
    xc = rho * _TAU_CROSS
    ok = (
        log_end(rho)[0] <= _TRUNCATION_LOG
        and xc - 0.5 * sum(math.log1p(xc / q) for q in lp) <= _CANCEL_LOG_MAX
    )
    nodes = 4 * math.ceil((28.0 + 0.3 * rho) / 4.0)  # _node_count in plain floats
    return np.array(rho), np.array(nodes), np.array(ok)


_RHO_STEP = math.log(1.01)
_RHO_GRID = np.exp(np.arange(int(math.log(_RHO_MAX) / _RHO_STEP) + 2) * _RHO_STEP)


def _quantize(rho: np.ndarray) -> np.ndarray:
    """Round ``rho`` up to the grid ``1.01^k``: a row gets the same contour alone or batched."""
    k = np.ceil(np.log(rho) / _RHO_STEP - 1e-9).astype(int)
    return np.minimum(_RHO_GRID[k], _RHO_MAX)


def _check_scale(ok: np.ndarray, lp: np.ndarray) -> None:
    """Raise unless every row is in the range of the contour method."""
    if not np.all(ok):
        bad = ~ok
        i = np.unravel_index(int(np.argmax(bad)), bad.shape) if bad.ndim else ()
        where = f" (row {tuple(int(k) for k in i)})" if bad.ndim else ""
        raise ValueError(
            f"`lam`{where} is outside the range of the exact contour method (d = "
            f"{lp.shape[-1]}, {np.count_nonzero(bad)} row(s)): it cannot reach its 1e-12 "
            "accuracy there; use method='saddlepoint3' (an approximation)"
        )


def log_sphere_area(d: int) -> float:
    """Return ``log |S^(d-1)|``, the log surface area of the unit sphere in R^d.

    Parameters
    ----------
    d : int
        Ambient dimension.

    Returns
    -------
    float
        ``log(2 pi^(d/2) / Gamma(d/2))``.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes.special.normalizer import log_sphere_area
    >>> bool(np.isclose(log_sphere_area(3), np.log(4 * np.pi), rtol=1e-15))
    True
    """
    return math.log(2.0) + 0.5 * d * math.log(math.pi) - math.lgamma(0.5 * d)


#: Largest eigenvalue spread the contour method (d >= 3) accepts: its squared scales
#: overflow near 1.3e154; up to here log c agrees with the large-concentration
#: asymptotics to 3e-14 (tests/special/test_normalizer.py).
MAX_SPREAD = 1e150


def _prepare(lam: ArrayLike) -> np.ndarray:
    arr = _validate.as_real_array(lam, "lam")
    if arr.ndim == 0 or arr.shape[-1] < 2:
        raise ValueError(f"`lam` must have shape (..., d) with d >= 2; got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("`lam` must be finite")
    return arr


def _shifted(lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``sigma`` (shape ``(...)``) and ``lp = sigma - lam > 0`` with sum 1/(2 lp) = 1."""
    top = lam.max(axis=-1)
    kappa = top[..., None] - lam  # >= 0, min 0
    # g(s) = sum 1/(2(kappa+s)) - 1 is convex decreasing with g(1/2) >= 0: Newton from
    # s = 1/2 increases monotonically to the root, which lies in [1/2, d/2].
    if lam.ndim == 1:  # one vector: plain floats are several times faster than numpy
        ks = kappa.tolist()
        s1 = 0.5
        for _ in range(60):
            g = dg = 0.0
            for k in ks:
                inv = 1.0 / (k + s1)
                g += inv
                dg += inv * inv
            step = (0.5 * g - 1.0) / (-0.5 * dg)
            s1 -= step
            if abs(step) <= 1e-15 * s1:
                break
        return top + s1, kappa + s1
    s = np.full(top.shape, 0.5)
    for _ in range(60):
        inv = 1.0 / (kappa + s[..., None])
        g = 0.5 * inv.sum(axis=-1) - 1.0
        dg = -0.5 * (inv * inv).sum(axis=-1)
        step = g / dg
        s = s - step
        if np.all(np.abs(step) <= 1e-15 * s):
            break
    return top + s, kappa + s[..., None]


def saddle_shift(lam: ArrayLike) -> np.ndarray | float:
    r"""Return the shift :math:`s` with :math:`\sum_i 1/(2(\kappa_i + s)) = 1`.

    Here :math:`\kappa = \max\lambda - \lambda`.

    It puts the saddle point of the inversion integral at 0; it lies in
    ``[1/2, d/2]``. (Twice it is the bound ``b`` of Kent, Ganeiber & Mardia's angular
    central Gaussian envelope, which solves :math:`\sum_i 1/(b + 2\kappa_i) = 1`.)

    Parameters
    ----------
    lam : array_like, shape (..., d)
        Eigenvalues of ``A``.

    Returns
    -------
    float or numpy.ndarray, shape (...)
        The shift.
    """
    lam = _prepare(lam)
    _, lp = _shifted(lam)
    out = lp.min(axis=-1)  # kappa_min = 0, so min(kappa + s) = s without cancellation
    return out[()] if np.ndim(out) == 0 else out


def _contour_terms(lp: np.ndarray, order: int):
    """Integrals of e^z F(z) times 1, h_i, and h_i h_j + delta_ij h'_i on the contour.

    Returns ``f`` (shape ``(...)``), ``fi`` (``(..., d)``) and ``fij`` (``(..., d, d)``,
    only for ``order >= 2``), where ``F(z) = prod (1 + z/lp_i)^(-1/2)`` and
    ``h_i = dlog F / dlp_i = z / (2 lp_i (lp_i + z))``. The contour's scale and node
    count are chosen per row (module notes).

    Raises
    ------
    ValueError
        If a row is outside the range where the method reaches its documented accuracy.
    """
    spread = float(np.max(lp.max(axis=-1) - lp.min(axis=-1)))
    if spread > MAX_SPREAD:
        raise ValueError(
            f"`lam`: the eigenvalue spread {spread:.3g} exceeds {MAX_SPREAD:g}, beyond which "
            "the contour method's arithmetic overflows (d = 2 has a closed form at any spread)"
        )
    rho, nodes, ok = _contour_scale(lp)
    _check_scale(ok, lp)
    if nodes.ndim == 0 or np.all(nodes == nodes.flat[0]):
        out = _contour_sums(lp, rho, int(nodes.flat[0]), order)
        if not np.any(out[3] > _PHASE_MAX) and not np.any(out[4] > _ROUNDOFF_MAX):
            return out[:3]  # the usual case: one contour for every row
    d = lp.shape[-1]
    shape = lp.shape[:-1]
    flat_lp, flat_rho, flat_n = lp.reshape(-1, d), rho.ravel(), nodes.ravel().copy()
    f = np.empty(flat_rho.shape)
    fi = np.empty(flat_lp.shape) if order >= 1 else None
    fij = np.empty(flat_lp.shape + (d,)) if order >= 2 else None
    todo = np.ones(flat_rho.shape, dtype=bool)
    precise = np.zeros(flat_rho.shape, dtype=bool)
    for _ in range(_PHASE_PASSES):
        # rows with different node counts: evaluate each group
        for n in np.unique(flat_n[todo]):
            rows = todo & (flat_n == n)
            out = _contour_sums(flat_lp[rows], flat_rho[rows], int(n), order)
            f[rows] = out[0]
            if order >= 1:
                fi[rows] = out[1]
            if order >= 2:
                fij[rows] = out[2]
            # the phase rule (module notes): more nodes where the integrand turns fast
            grow = out[3] > _PHASE_MAX
            need = np.maximum(
                n + _PHASE_ROUND, _PHASE_ROUND * np.ceil(n * out[3] / (_PHASE_MAX * _PHASE_ROUND))
            )
            idx = np.flatnonzero(rows)
            flat_n[idx[grow]] = need[grow].astype(int)
            todo[idx[~grow]] = False
            precise[idx] = out[4] > _ROUNDOFF_MAX
        if not np.any(todo):
            break
        if np.any(flat_n[todo] > _NODES_MAX):
            break
    if np.any(todo):
        _check_scale(~todo.reshape(shape), lp)
    # rows whose round-off bound exceeds the budget: again in extended precision
    for n in np.unique(flat_n[precise]):
        rows = precise & (flat_n == n)
        out = _contour_sums(flat_lp[rows], flat_rho[rows], int(n), order, precise=True)
        f[rows] = out[0]
        if order >= 1:
            fi[rows] = out[1]
        if order >= 2:
            fij[rows] = out[2]
    return (
        f.reshape(shape),
        None if fi is None else fi.reshape(lp.shape),
        None if fij is None else fij.reshape(lp.shape + (d,)),
    )


def _contour_sums(lp: np.ndarray, rho: np.ndarray, n: int, order: int, precise: bool = False):
    """Compute the sums of :func:`_contour_terms` on the ``n``-node contour of scale ``rho``.

    The fourth output is the phase step of each row: the largest change of
    ``log(e^z F(z))`` between neighbouring nodes, over the nodes where the integrand
    exceeds the truncation target; the fifth a bound of the round-off of ``f`` relative to
    ``f`` (module notes). ``precise=True`` evaluates the integrand in extended precision
    (``numpy.longdouble``, 64-bit mantissa on x86; the same as double elsewhere).
    """
    tau, dtau = _talbot_shape(n)
    rho = rho[..., None]  # (..., 1)
    if precise:
        tau, dtau = tau.astype(np.clongdouble), dtau.astype(np.clongdouble)
        rho, lp = rho.astype(np.longdouble), lp.astype(np.longdouble)
    z = rho * tau  # (..., K)
    lpk = lp[..., None, :]  # (..., 1, d)
    zk = z[..., :, None]  # (..., K, 1)
    zl = zk / lpk  # (..., K, d)
    inv = 1.0 / (lpk + zk)  # (..., K, d)
    # e^z and F(z) in one exponential: neither factor can overflow alone
    logg = z - 0.5 * np.log1p(zl).sum(axis=-1)  # (..., K)
    g = (rho * dtau) * np.exp(logg)  # (..., K)
    # d log(e^z F(z)) / d theta = rho tau'(theta) K'(z), K'(z) = 1 - sum 1/(2 (lp + z))
    slope = np.abs((rho * dtau) * (1.0 - 0.5 * inv.sum(axis=-1))) * np.pi
    phase = np.max(np.where(logg.real > _TRUNCATION_LOG, slope, 0.0), axis=-1)
    f = np.imag(g.sum(axis=-1))
    # each term carries an absolute phase error of about eps (2 |Im z| + 1): the sum of
    # |g| times that, relative to f, bounds the round-off of f
    eps = np.finfo(np.float64).eps
    spread = np.abs(g) * (2.0 * np.abs(z.imag) + 1.0)
    roundoff = eps * spread.sum(axis=-1) / np.abs(f)
    if precise:
        g, zl, inv, lpk, zk = (np.asarray(a) for a in (g, zl, inv, lpk, zk))
        f = f.astype(np.float64)
        phase, roundoff = phase.astype(np.float64), roundoff.astype(np.float64) * 0.0
    if order == 0:
        return f, None, None, phase, roundoff
    h = 0.5 * zl * inv  # (..., K, d)
    fi = np.imag(np.einsum("...k,...ki->...i", g, h)).astype(np.float64)
    if order == 1:
        return f, fi, None, phase, roundoff
    dh = -zl * (2.0 * lpk + zk) / (2.0 * lpk * (lpk + zk) ** 2)
    fij = np.einsum("...k,...ki,...kj->...ij", g, h, h)
    diag = np.einsum("...k,...ki->...i", g, dh)
    fij = np.imag(fij).astype(np.float64)
    idx = np.arange(lp.shape[-1])
    fij[..., idx, idx] += np.imag(diag).astype(np.float64)
    return f, fi, fij, phase, roundoff


def log_normalizer_contour(lam: ArrayLike) -> np.ndarray | float:
    r"""Exact ``log c`` by Laplace inversion on a Talbot contour (any d).

    Parameters
    ----------
    lam : array_like, shape (..., d)
        Eigenvalues of ``A``; batched over leading axes.

    Returns
    -------
    float or numpy.ndarray, shape (...)
        :math:`\log c(\lambda)`.

    Raises
    ------
    ValueError
        If ``lam`` is outside the range of the method (module notes).

    Notes
    -----
    See the module docstring for the derivation, the contour rule and the verified
    accuracy (``1e-12 + 1e-15 |log c|``).
    """
    lam = _prepare(lam)
    d = lam.shape[-1]
    sigma, lp = _shifted(lam)
    f, _, _ = _contour_terms(lp, 0)
    out = (
        sigma
        + math.log(2.0)
        + 0.5 * d * math.log(math.pi)
        - 0.5 * np.log(lp).sum(axis=-1)
        + np.log(f)
    )
    return out[()] if out.ndim == 0 else out


# scipy.special.ive returns NaN beyond about a = 1.07e9; above _IVE_ASYMPTOTIC the
# three-term Hankel expansion is exact to round-off (relative error < 1e-16, checked
# against mpmath in tests/special/test_normalizer.py)
_IVE_ASYMPTOTIC = 1e8


def _ive(order: int, a: np.ndarray) -> np.ndarray:
    """Return ``exp(-a) I_order(a)`` for ``order`` 0 or 1 and ``a >= 0``, any size."""
    a = np.asarray(a, dtype=np.float64)
    big = a > _IVE_ASYMPTOTIC
    out = special.ive(order, np.where(big, 1.0, a))
    if np.any(big):
        b = a[big]
        mu = 4.0 * order * order
        series = 1.0 - (mu - 1.0) / (8.0 * b) + (mu - 1.0) * (mu - 9.0) / (128.0 * b) / b
        out = np.where(big, 0.0, out)
        out[big] = series / np.sqrt(2.0 * np.pi * b)
    return out


def log_normalizer_bessel(lam: ArrayLike) -> np.ndarray | float:
    r"""Closed-form ``log c`` for d = 2 through the scaled modified Bessel function.

    Parameters
    ----------
    lam : array_like, shape (..., 2)
        Eigenvalues of ``A``.

    Returns
    -------
    float or numpy.ndarray
        :math:`\log 2\pi + (\lambda_1+\lambda_2)/2 + \log I_0(a)`, :math:`a =
        |\lambda_1-\lambda_2|/2`, computed as ``log(ive(0, a)) + a`` (no overflow).

    Raises
    ------
    ValueError
        If the last axis is not of length 2.
    """
    lam = _prepare(lam)
    if lam.shape[-1] != 2:
        raise ValueError(f"the Bessel closed form needs d = 2; got d = {lam.shape[-1]}")
    a = 0.5 * np.abs(lam[..., 0] - lam[..., 1])
    # (l1 + l2)/2 + a = max(l1, l2): adding it last avoids cancelling a against -a.
    out = math.log(2 * math.pi) + np.log(_ive(0, a)) + np.maximum(lam[..., 0], lam[..., 1])
    return out[()] if np.ndim(out) == 0 else out


def _grad_bessel(lam: np.ndarray) -> np.ndarray:
    diff = lam[..., 0] - lam[..., 1]
    a = 0.5 * np.abs(diff)
    # the smaller moment (1 - I1/I0) / 2: from the ratio it cancels (relative error about
    # 2 a eps), so for a >= 1e3 it is the expansion 1/(2a) + 1/(8a^2) + 1/(8a^3) +
    # 25/(128 a^4) + 13/(32 a^5), whose truncation error is below 3e-15 relative there
    # (mpmath check in tests/special/test_normalizer.py)
    big = a >= 1e3
    b = np.where(big, a, 1.0)
    series = (0.5 + (0.125 + (0.125 + (25.0 / 128.0 + 13.0 / 32.0 / b) / b) / b) / b) / b
    small = 0.5 * np.where(big, series, 1.0 - _ive(1, a) / _ive(0, np.where(big, 1.0, a)))
    first_small = diff < 0  # lam_1 < lam_2: x_1 is the concentrated-away coordinate
    m1 = np.where(first_small, small, 1.0 - small)
    return np.stack([m1, 1.0 - m1], axis=-1)


def _saddle_cumulants(lp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    inv = 1.0 / lp
    k2 = 0.5 * (inv**2).sum(axis=-1)
    k3 = (inv**3).sum(axis=-1)
    k4 = 3.0 * (inv**4).sum(axis=-1)
    return k2, k3, k4


def log_normalizer_saddlepoint(lam: ArrayLike, order: int = 3) -> np.ndarray | float:
    r"""Kume-Wood saddle-point approximation of ``log c`` (first, second or third order).

    Parameters
    ----------
    lam : array_like, shape (..., d)
        Eigenvalues of ``A``.
    order : {1, 2, 3}, optional
        ``1``: :math:`\hat c_1`; ``2``: :math:`\hat c_1 (1 + T)`; ``3``:
        :math:`\hat c_1 e^{T}`, with :math:`T = \hat\rho_4/8 - 5\hat\rho_3^2/24`.

    Returns
    -------
    float or numpy.ndarray
        Approximate :math:`\log c`.

    Raises
    ------
    ValueError
        If ``order`` is not 1, 2 or 3.

    Notes
    -----
    With the shift used by :func:`log_normalizer_contour` the saddle point is
    :math:`\hat t = 0`, and with :math:`K^{(j)} = \tfrac{(j-1)!}{2}\sum\lambda_i'^{-j}`,
    :math:`\hat c_1 = e^{\sigma}\, 2^{1/2}\pi^{(d-1)/2} K''^{-1/2} \prod\lambda_i'^{-1/2}`.
    Absolute error of :math:`\log c`. Order 1: at most
    :math:`(1 - \log 2)/2 = 0.1534` for every d, the limit where one direction dominates
    (``R`` then approaches a scaled chi-square with one degree of freedom, whose
    saddle-point density is off by the Stirling factor of :math:`\Gamma(1/2)`). Orders 2
    and 3: their worst case found (random and structured search with Nelder-Mead
    refinement over concentrations 1e-3..1e8) is one zero eigenvalue with the other
    d - 1 equal, at concentration about 5-10; the largest errors, by d, are

    ====  =====  =====  =====  =====  =====  =====  =====  =====  =====
    d     2      3      4      5      6      7      8      9      10
    ====  =====  =====  =====  =====  =====  =====  =====  =====  =====
    2nd   0.053  0.063  0.069  0.074  0.077  0.079  0.081  0.083  0.085
    3rd   0.045  0.058  0.066  0.071  0.074  0.078  0.080  0.082  0.083
    ====  =====  =====  =====  =====  =====  =====  =====  =====  =====

    (asserted with a margin of 0.002 in tests/special/test_normalizer.py). At a given
    point the higher orders are not always better than order 1. All three cost about
    as much as the exact contour method, which should be preferred.

    References
    ----------
    .. [1] A. Kume and A. T. A. Wood, Biometrika 92(2), 465-476, 2005.

    Examples
    --------
    >>> from bingham_bayes.special.normalizer import log_normalizer, log_normalizer_saddlepoint
    >>> lam = [-60.0, -10.0, 0.0]
    >>> round(float(log_normalizer_saddlepoint(lam, order=3) - log_normalizer(lam)), 4)
    -0.0146
    """
    if order not in (1, 2, 3):
        raise ValueError(f"`order` must be 1, 2 or 3; got {order!r}")
    lam = _prepare(lam)
    d = lam.shape[-1]
    sigma, lp = _shifted(lam)
    k2, k3, k4 = _saddle_cumulants(lp)
    out = (
        sigma
        + 0.5 * math.log(2.0)
        + 0.5 * (d - 1) * math.log(math.pi)
        - 0.5 * np.log(k2)
        - 0.5 * np.log(lp).sum(axis=-1)
    )
    if order > 1:
        t = k4 / (8.0 * k2**2) - 5.0 * k3**2 / (24.0 * k2**3)
        out = out + (np.log1p(t) if order == 2 else t)
    return out[()] if out.ndim == 0 else out


def log_normalizer_mc(
    lam: ArrayLike, n: int = 100_000, *, rng: np.random.Generator | int | None = None
) -> tuple[float, float]:
    """Monte Carlo estimate of ``log c`` from uniform points of the sphere.

    Parameters
    ----------
    lam : array_like, shape (d,)
        Eigenvalues of ``A``.
    n : int, optional
        Number of uniform points.
    rng : numpy.random.Generator or int, optional
        Random generator or seed.

    Returns
    -------
    estimate : float
        ``log |S| + log mean exp(x' diag(lam) x)``.
    se : float
        Delta-method standard error of the estimate.

    Raises
    ------
    ValueError
        If ``n < 2``.

    Examples
    --------
    >>> from bingham_bayes.special.normalizer import log_normalizer, log_normalizer_mc
    >>> lam = [-1.0, -0.5, 0.0]
    >>> value, se = log_normalizer_mc(lam, 100_000, rng=0)
    >>> bool(abs(value - log_normalizer(lam)) < 5 * se)
    True
    """
    lam = _prepare(lam)
    if lam.ndim != 1:
        raise ValueError(f"`lam` must be 1-D for Monte Carlo; got shape {lam.shape}")
    n = _validate.as_int(n, "n", minimum=2)
    rng = _validate.as_rng(rng)
    d = lam.shape[0]
    x = rng.standard_normal((int(n), d))
    q = (x * x) @ lam / np.einsum("ij,ij->i", x, x)
    qmax = q.max()
    w = np.exp(q - qmax)
    mean = w.mean()
    est = log_sphere_area(d) + qmax + math.log(mean)
    se = float(w.std(ddof=1) / (math.sqrt(n) * mean))
    return float(est), se


def log_normalizer(lam: ArrayLike, *, method: str = "auto") -> np.ndarray | float:
    r"""Return ``log c(lam)`` by the chosen method.

    Parameters
    ----------
    lam : array_like, shape (..., d)
        Eigenvalues of ``A``.
    method : str, optional
        ``"auto"`` (``"bessel"`` for d = 2, else ``"contour"``), ``"bessel"``,
        ``"contour"``, ``"saddlepoint1"``, ``"saddlepoint2"``, ``"saddlepoint3"``.
        Monte Carlo has its own function, :func:`log_normalizer_mc`.

    Returns
    -------
    float or numpy.ndarray
        :math:`\log c`.

    Raises
    ------
    ValueError
        For an unknown method.

    Examples
    --------
    The uniform distribution (zero eigenvalues) and the closed form for d = 2:

    >>> import numpy as np
    >>> from scipy import special
    >>> from bingham_bayes.special.normalizer import log_normalizer
    >>> bool(abs(log_normalizer([0.0, 0.0, 0.0]) - np.log(4 * np.pi)) < 1e-12)
    True
    >>> closed = np.log(2 * np.pi * np.exp(-1.5) * special.iv(0, 1.5))  # lam = (-3, 0)
    >>> bool(abs(log_normalizer([-3.0, 0.0], method="contour") - closed) < 1e-12)
    True
    >>> round(float(log_normalizer([-60.0, -10.0, 0.0])), 10)  # thesis Fig. 2.1
    -1.3277227501
    """
    lam = _prepare(lam)
    if method == "auto":
        method = "bessel" if lam.shape[-1] == 2 else "contour"
    if method == "bessel":
        return log_normalizer_bessel(lam)
    if method == "contour":
        return log_normalizer_contour(lam)
    if method.startswith("saddlepoint") and method[-1:] in "123" and len(method) == 12:
        return log_normalizer_saddlepoint(lam, order=int(method[-1]))
    raise ValueError(f"`method` must be one of {[m for m in METHODS if m != 'mc']}; got {method!r}")


def grad_log_normalizer(lam: ArrayLike) -> np.ndarray:
    r"""Gradient of ``log c`` with respect to each eigenvalue: :math:`E[x_i^2]`.

    Parameters
    ----------
    lam : array_like, shape (..., d)
        Eigenvalues of ``A``.

    Returns
    -------
    numpy.ndarray, shape (..., d)
        :math:`\partial \log c / \partial\lambda_i = E[x_i^2]` in the eigenbasis; the
        entries sum to one. Bessel closed form for d = 2, contour method otherwise
        (same accuracy as the log normaliser).

    Examples
    --------
    The derivatives are the second moments :math:`E[x_i^2]`: they sum to one, and are
    ``1/d`` each for the uniform distribution.

    >>> import numpy as np
    >>> from bingham_bayes.special.normalizer import grad_log_normalizer
    >>> np.round(grad_log_normalizer([0.0, 0.0, 0.0]), 12)
    array([0.33333333, 0.33333333, 0.33333333])
    >>> g = grad_log_normalizer([-60.0, -10.0, 0.0])
    >>> np.round(g, 4), bool(abs(g.sum() - 1.0) < 1e-12)
    (array([0.0084, 0.0533, 0.9382]), True)
    """
    lam = _prepare(lam)
    if lam.shape[-1] == 2:
        return _grad_bessel(lam)
    _, lp = _shifted(lam)
    f, fi, _ = _contour_terms(lp, 1)
    return 0.5 / lp - fi / f[..., None]


def hess_log_normalizer(lam: ArrayLike) -> np.ndarray:
    r"""Hessian of ``log c`` with respect to the eigenvalues: :math:`\mathrm{Cov}(x_i^2, x_j^2)`.

    Parameters
    ----------
    lam : array_like, shape (..., d)
        Eigenvalues of ``A``.

    Returns
    -------
    numpy.ndarray, shape (..., d, d)
        Symmetric positive semi-definite matrix; rows sum to zero (up to round-off).
    """
    lam = _prepare(lam)
    _, lp = _shifted(lam)
    f, fi, fij = _contour_terms(lp, 2)
    h = fij / f[..., None, None] - fi[..., :, None] * fi[..., None, :] / (f**2)[..., None, None]
    idx = np.arange(lp.shape[-1])
    h[..., idx, idx] += 0.5 / lp**2
    return 0.5 * (h + np.swapaxes(h, -1, -2))
