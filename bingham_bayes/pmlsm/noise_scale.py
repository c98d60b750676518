r"""The noise level estimated from the record: one scale per voltage equation.

When the noise covariance of a record is known only up to a factor (the thesis's
measured-data case), ``identify(..., noise_scale="estimate")`` estimates, per voltage
equation ``j``, the factor :math:`c_j` that the equation's residuals ask of the noise
covariance: :math:`\hat c_j = Q_j / \mathbb E_0 Q_j` with :math:`Q_j` the standardised
residual sum at the equation's MAP and :math:`\mathbb E_0 Q_j` its mean under the given
noise model (:func:`~bingham_bayes.pmlsm.checks.residual_statistics`: lag-aware, the
rows' shared samples and per-row variances included). Its interval is that of the
scaled :math:`\chi^2` with the null's lag-aware moments (:math:`\nu_j = 2
(\mathbb E_0 Q_j)^2 / \mathrm{Var}_0 Q_j` degrees of freedom): :math:`[\hat c_j \nu_j /
\chi^2_{\nu_j, 1-a/2}, \hat c_j \nu_j / \chi^2_{\nu_j, a/2}]`.

The MAPs hardly depend on the scale (the B-GTLS MAP is the generalized eigenvector of
:math:`(R_j, \Sigma_j)`, invariant to a factor on :math:`\Sigma_j`; the moment-matched
:math:`\Sigma_j` is not quite linear in the noise covariance: a factor of 4 moved the
MAPs by 0.003 sd in the tests); the sandwich covariances do. With the noise covariance
times :math:`c`, the plug-in score covariance :math:`M` scales as :math:`c` and its
second-order correction :math:`V` as :math:`c^2` (:mod:`.sandwich`), so the posteriors
are re-formed from the streamed statistics with :math:`M_{ab} \to \sqrt{c_a c_b}\,
M_{ab}` and :math:`V_{ab} \to c_a c_b V_{ab}` (``a``, ``b`` Gram entries of equations
with scales :math:`c_a`, :math:`c_b`): exact for a common factor on the whole noise
covariance, a first-order account of different factors per equation.

Measured (``python benchmarks/bench_pmlsm_checks.py``: 200 Tab. 7.1 records of 20,000
samples, the first 14,000 identify, 1/10 of the eq. 7.25 noise, flat prior): identified
with the noise covariance 1/4 or 4 times the true one, every record is refused by the
residual checks without the option, and with it the 95% intervals cover 0.955, 0.940,
0.945, 0.960 on ``[L_d, L_q, R, Psi_PM]`` (0.953, 0.943, 0.943, 0.963 with the true
noise covariance on 300 such records);
the scale's 95% interval covered the true factor on 0.94 (equation 1) and 0.935
(equation 2) of them.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special  # not scipy.stats, whose import costs the command line 0.3 s

from . import sandwich as sw

__all__ = ["scale_interval", "rescaled_lag_aware"]


def scale_interval(st: dict, confidence: float = 0.95) -> tuple[float, float]:
    """Interval for the noise scale ``c_j`` from :func:`~.checks.residual_statistics`.

    Parameters
    ----------
    st : dict
        With ``scale`` and ``dof``.
    confidence : float, optional
        Level.

    Returns
    -------
    tuple of float
        ``(low, high)``.
    """
    c, nu = st["scale"], st["dof"]
    if not (math.isfinite(c) and nu > 0):
        return float("nan"), float("nan")
    a = 0.5 * (1.0 - confidence)
    return (float(c * nu / special.chdtri(nu, a)), float(c * nu / special.chdtri(nu, 1.0 - a)))


def rescaled_lag_aware(est, scale_1: float, scale_2: float) -> sw.LagAware:
    """Re-form the lag-aware pieces with the noise covariance of equation j times ``scale_j``.

    Parameters
    ----------
    est : PMLSMRGTLS
        After the record.
    scale_1, scale_2 : float
        Positive factors.

    Returns
    -------
    LagAware
        MAPs and Laplace precisions as the estimator's; the score covariance re-formed
        with ``M`` and ``V`` scaled as in the module notes.
    """
    n1 = len(sw.VECH_1)
    s = np.empty(sw.N_GRAM)
    s[:n1], s[n1:] = scale_1, scale_2
    r = np.sqrt(s)
    e1, e2 = est._eq1, est._eq2
    c = est._prior_scale()
    M = est._M * np.outer(r, r)
    pending = est._pending * r[:, None]
    V = est._V * np.outer(s, s)
    return sw.lag_aware(-2.0 * e1.Omega, e1.Sigma, -2.0 * e2.Omega, e2.Sigma, M, pending, V,
                        c * e1._Rp, c * e2._Rp)  # fmt: skip
