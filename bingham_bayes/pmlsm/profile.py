r"""Intervals that stay honest on short records: the sandwich widened by the profile.

The online intervals of :func:`~bingham_bayes.pmlsm.identify.identify` are normal
(sandwich) intervals: the quadratic approximation of each equation's B-GTLS objective
:math:`Q_j(\theta) = t^T C_j t / t^T\Sigma_j t` at its MAP, with the lag-aware sampling
variance. On records of a few voltage steps the objective is far from quadratic -- flat
in the direction the record hardly informs -- and those intervals covered 0.2-0.7 on the
inductances (``benchmarks/bench_pmlsm_short.py``).

:func:`profile_intervals` measures, per parameter :math:`a`, how far the objective of
the equation that informs it best (the smaller sandwich sd; ``Psi_PM`` only enters
equation 2) departs from its quadratic approximation, and widens the online interval by
that factor. The equation's profile set at the 99% level,

.. math::

    \{\theta_a:\ \min_{\theta_{-a}} Q_j(\theta) - Q_j(\theta_j^*) \le
      \chi^2_{1,0.99}\, \sigma_{j,a}^2 / [H_j^{-1}]_{aa}\},

with :math:`\sigma_{j,a}^2 = [H_j^{-1} J_{jj} H_j^{-1}]_{aa}` the equation's sandwich
variance and :math:`[H_j^{-1}]_{aa}` the one its curvature implies, is exactly
:math:`\theta_{j,a}^* \pm 2.576\,\sigma_{j,a}` where the objective is quadratic; its two
half-widths over :math:`2.576\,\sigma_{j,a}` are the factors :math:`r_-, r_+ \ge 1` (set
to 1 where smaller). The interval is :math:`[\mu_a - r_- z \sigma_a, \mu_a + r_+ z
\sigma_a]` with the online posterior's mean and sd, intersected with :math:`(0,
\infty)`; where the objective levels off below the bound the factor is infinite (the
record does not bound the parameter). On long records :math:`r_\pm \to 1` and the
interval is the online one (the width ratio was 1.00-1.07 at 20,000 samples and 1/10
of the eq. 7.25 noise); the shape is taken from the 99% set, further out than the 95%
bound, because the departure from the quadratic grows with the distance. All four
parameters are positive by definition, so the truncation at 0 loses no coverage. The
profile minimum is the smallest generalized eigenvalue of :math:`(B^T R_j B, B^T
\Sigma_j B)`, :math:`B` a basis of :math:`\{t: t_a = -\theta_a t_{m+1}\}`.

Measured (flat prior, Tab. 7.1 motor, the thesis's input, 200 records per cell; ``python
benchmarks/bench_pmlsm_short.py``), 95% coverage of ``[L_d, L_q, R, Psi_PM]``:

=====  =======  ==========================  ==========================  ===============
noise  samples  normal (sandwich)           this interval               unbounded above
=====  =======  ==========================  ==========================  ===============
1/10   300      0.66, 0.38, 0.91, 0.97      0.94, 0.98, 0.96, 0.99      0.83-0.94
1/10   1,000    0.91, 0.84, 0.92, 0.93      1.00, 0.97, 0.96, 0.96      0.18-0.65
1/10   3,000    0.95, 0.91, 0.96, 0.96      0.97, 0.96, 0.97, 0.97      0.00-0.13
1      300      0.34, 0.22, 0.89, 0.94      0.94, 0.98, 0.96, 0.99      0.91-0.98
1      1,000    0.58, 0.46, 0.94, 0.94      0.94, 0.94, 0.97, 0.98      0.68-0.89
1      3,000    0.82, 0.69, 0.93, 0.85      0.99, 0.95, 0.95, 0.92      0.34-0.86
=====  =======  ==========================  ==========================  ===============

At the command line's defaults (``bingham-bayes pmlsm simulate --seed SEED``, 10,001
samples at the full eq. 7.25 noise; ``identify`` on the first 7,001; seeds 0-199; ``python
benchmarks/bench_pmlsm_short.py --records 200 --lengths 10001 --noise 1
--identify-fraction 0.7 --output ...``) this interval covered ``[L_d, L_q, R, Psi_PM]``
0.99, 0.98, 0.94, 0.915 (binomial SE 0.015), the normal one 0.90, 0.80, 0.935, 0.895.
``L_d`` there rests on an almost pure-noise column (measured on the same records): the
true ``Di_d/T_s`` summed in square over the record is 0.9-6.8 (median 2.6) times that
column's noise variance of *one* row, so the equation-1 MAP of ``L_d`` is far from
normal (median 386 uH against the true 405, 57% of the seeds below it). The interval's
two misses of ``L_d`` are seeds 5 (below) and 116 (above). Seed 5 (interval 102-372 uH,
online MAP 173 uH) is chance, not a defect: its record carries less of that signal than
92% of the seeds (1.4 noise variances) and its equation-1 sandwich sd of ``L_d`` is at
the 2nd percentile (45 uH, median 99 uH), so the normal interval is 6.3 sd off; in the
profile's own measure (equation 1, the units of the bound above) the truth sits at
:math:`\chi^2_1 = 5.02` (p = 0.025; inside the 99% set the interval is shaped from),
the largest of the 200 seeds -- the maximum of 200 calibrated :math:`\chi^2_1` exceeds
it with probability 0.99. That statistic exceeded 3.84 on 3.0% of the seeds: the profile
is, if anything, conservative there. ``Psi_PM`` covers below 0.95 (17 misses; heavy
tails: its sd over the rms error is 8.4); ``large_sample`` fires on every such record.

Where it can be trusted: there, with a flat prior; the price is width -- on records of
a few voltage steps most upper ends are unbounded, because the record does not bound the
parameter. ``Psi_PM`` (from equation 2 alone, where it is correlated with the weakly
informed ``L_d``) is widened also where the fused interval would do (2.5 times on the
4,000-sample record of the motor tutorial). The ``large_sample`` check
(:mod:`.checks`) fires where this interval is more than 1.5 times as wide as the normal
one: that is the record-length rule. With a proper prior the posterior's own interval is
returned (the profile is the data's alone).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla
from scipy import special  # not scipy.stats, whose import costs the command line 0.3 s

from .._brentq import brentq  # scipy's arithmetic without importing scipy.optimize (0.1 s)

__all__ = ["profile_intervals"]


def _lam_min(R: np.ndarray, S: np.ndarray) -> float:
    return float(sla.eigh(R, S, eigvals_only=True, subset_by_index=[0, 0])[0])


def _profile(R: np.ndarray, S: np.ndarray, a: int, value: float) -> float:
    """``min Q`` over the other parameters with parameter ``a`` fixed at ``value``."""
    n = R.shape[0]
    B = np.zeros((n, n - 1))
    k = 0
    for i in range(n - 1):
        if i != a:
            B[i, k] = 1.0
            k += 1
    B[a, k], B[n - 1, k] = value, -1.0
    return _lam_min(B.T @ R @ B, B.T @ S @ B)


def _one(R, S, theta, a, sd, hinv, crit) -> tuple[float, float]:
    q0 = _lam_min(R, S)
    bound = crit * sd * sd / hinv

    def f(x: float) -> float:
        return _profile(R, S, a, x) - q0 - bound

    out = []
    for sgn in (-1.0, 1.0):
        step, prev, hit = sd, theta[a], None
        for _ in range(60):
            x = theta[a] + sgn * step
            try:
                val = f(x)
            except (np.linalg.LinAlgError, ValueError):
                break
            if val > 0:
                hit = x
                break
            prev = x
            step *= 2.0
            if step > 1e4 * (abs(theta[a]) + sd):
                break
        if hit is None:
            out.append(sgn * math.inf)
        else:
            out.append(float(brentq(f, prev, hit, xtol=1e-6 * sd)))
    return out[0], out[1]


def profile_intervals(result, confidence: float = 0.95, *, lag_aware=None):
    """Per-parameter intervals safe on short records (sandwich widened by the profile, positive).

    Parameters
    ----------
    result : IdentificationResult
        From :func:`~bingham_bayes.pmlsm.identify.identify`.
    confidence : float, optional
        Level in (0, 1).
    lag_aware : LagAware, optional
        The sandwich pieces behind ``result`` (default the estimator's; with an
        estimated noise scale, the rescaled ones).

    Returns
    -------
    low, high : numpy.ndarray, shape (4,)
        Bounds over ``[L_d, L_q, R, Psi_PM]`` (SI); ``low >= 0``, ``high`` may be
        ``inf`` where the record does not bound the parameter.

    Raises
    ------
    ValueError
        If ``confidence`` is not in (0, 1).
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"`confidence` must be in (0, 1); got {confidence!r}")
    post = result.posterior
    z = special.ndtri(0.5 + 0.5 * confidence)
    lo = np.maximum(post.mean - z * post.std, 0.0)
    hi = np.maximum(post.mean + z * post.std, 0.0)
    est = result.estimator
    if est.prior is not None:
        return lo, hi
    la = est.lag_aware if lag_aware is None else lag_aware
    eqs = []
    for R, S, th, H, J in (
            (-2.0 * est._eq1.Omega, result.Sigma_1, la.theta_1, la.H_1,
             (la.J + la.J_floor)[:3, :3]),
            (-2.0 * est._eq2.Omega, result.Sigma_2, la.theta_2, la.H_2,
             (la.J + la.J_floor)[3:, 3:])):  # fmt: skip
        try:
            Hi = np.linalg.inv(H)
        except np.linalg.LinAlgError:
            eqs.append(None)
            continue
        C = Hi @ J @ Hi.T
        eqs.append((R, S, th, Hi, C))
    zs = float(special.ndtri(0.995))
    crit = zs * zs
    z = float(special.ndtri(0.5 + 0.5 * confidence))
    for a in range(4):
        cands = []
        for j, e in enumerate(eqs):
            if e is None or (j == 0 and a == 3):
                continue
            R, S, th, Hi, C = e
            if C[a, a] > 0 and Hi[a, a] > 0:
                cands.append((math.sqrt(C[a, a]), R, S, th, Hi[a, a]))
        if not cands:
            continue
        sd, R, S, th, h = min(cands, key=lambda c: c[0])
        try:
            plo, phi = _one(R, S, th, a, sd, h, crit)
        except (np.linalg.LinAlgError, ValueError):
            continue
        r_lo = max((th[a] - plo) / (zs * sd), 1.0)
        r_hi = max((phi - th[a]) / (zs * sd), 1.0)
        lo[a] = max(post.mean[a] - r_lo * z * post.std[a], 0.0)
        hi[a] = max(post.mean[a] + r_hi * z * post.std[a], 0.0)
    return lo, hi
