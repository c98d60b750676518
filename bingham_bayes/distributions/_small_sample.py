r"""Small-sample correction of the EIV (sandwich) interval (private).

Why
---
The EIV covariance :math:`V = H^{-1} + H^{-1}CH^{-1}` (``approx.eiv``) is first-order:
it treats the estimated true-regressor moment matrix
:math:`\hat M_{xx} = m_{xx} - \bar\Sigma_{uu}` as known. The GTLS slope is a ratio
with :math:`\hat M_{xx}` in the denominator, and at small N and low reliability that
denominator is itself uncertain: for one Gaussian regressor its relative variance is
about :math:`2/(N\kappa^2)`, :math:`\kappa = M_{xx}/m_{xx}` the reliability, so the
standardised error is closer to a Student-t than to a normal (heavy tails, as measured:
at reliability 0.3, N = 50 the sandwich interval covers 0.92-0.935).

Rule (Satterthwaite, then Welch-Satterthwaite)
----------------------------------------------
Treat the denominator as a scaled chi-square with matching relative variance:
the standardised error of the coefficient of noisy regressor column j is Student-t with

.. math:: \nu_j = \max\big(1, (N_{\rm eff} - m)\,\hat\kappa_{j+}^2\big),
          \qquad \hat\kappa_j = 1 - \bar\Sigma_{jj} / \tilde m_{jj},

:math:`\tilde m_{xx}` the second moments of the noisy regressor columns partialled on
the error-free ones (centred, for an intercept), :math:`\bar\Sigma_{uu}` their mean
noise covariance (per-row noise: both weighted by the fit's weights :math:`1/s_i`),
:math:`\hat\kappa_{j+} = \max(\hat\kappa_j, 0)` the estimated reliability of column j.
With one noisy regressor this is the exact Satterthwaite match. With several, each
column's own reliability is used: the smallest reliability over all directions of the
block (:math:`1 - \lambda_{\max}(\tilde m_{xx}^{-1}\bar\Sigma_{uu})`, an earlier rule)
made two correlated regressors at reliability 0.3, N = 50 about 6 times the
first-order width (coverage 0.99-1.00); the per-column rule is still conservative
there (measured below). An
error-free coefficient j (the intercept) is its part given the noisy ones, normal with
the first-order variance :math:`a_j = V_{jj} - b_j`, plus the propagated part
:math:`b_j = V_{jJ}V_{JJ}^{-1}V_{Jj}`, which carries the denominator uncertainty of the
noisy block at :math:`\nu_0 = \min_j \nu_j`. Welch-Satterthwaite's rule for a sum of a
known and an estimated variance component gives its Student-t dof

.. math:: \nu_j = \nu_0\,(a_j + b_j)^2 / b_j^2 .

The corrected covariance is :math:`GVG`, :math:`G = \operatorname{diag}(g_j)`,
:math:`g_j = t_{\nu_j,0.975}/z_{0.975}`: its 95 % normal interval is exactly the
Student-t interval of every coefficient (at other levels it is the variance-scaled
approximation; correlations are kept). An earlier rule took the intercept's exact
97.5 % quantile of :math:`\sqrt{a_j}Z + \sqrt{b_j}T_{\nu_0}` instead. It over-covered
(intercept 0.971 with per-point variances at reliability 0.3, N = 50, in the table's
benchmark at commit 242828e): the GTLS slope's standardised error is more peaked than
:math:`t_{\nu_0}` with the same 95 % quantile, so its convolution with the normal part
overstated the intercept's quantile. The correction is of order
1/(N kappa^2): it vanishes as N grows, for noise-free regressors, and is not applied
with a Normal prior (a proper prior bounds the tails, and is fused with the
first-order term unchanged). Deterministic; costs a few microseconds.

Measured
--------
Line ``y = 1.5 x + 0.5``, ``x ~ N(1, 1)``, error-free intercept, flat prior, 95 %
intervals; ``common``: the same noise on every row, ``rows``: per-point sds (factors
uniform in 0.5-1.5); coverage [slope, intercept], corrected default vs first order
(``python benchmarks/bench_small_sample.py``, 1000 data sets at reliability 0.3,
N = 50 (SE 0.007), 400 elsewhere (SE 0.011)):

=========== ==== ====== ============== ==============
reliability N    noise  default        first order
=========== ==== ====== ============== ==============
0.3         50   common 0.943, 0.931   0.922, 0.924
0.3         50   rows   0.963, 0.962   0.940, 0.954
0.5         50   common 0.963, 0.955   0.945, 0.950
0.9         50   common 0.945, 0.940   0.930, 0.938
0.3         500  common 0.945, 0.945   0.940, 0.938
0.5         200  rows   0.943, 0.935   0.935, 0.935
0.9         500  rows   0.945, 0.932   0.945, 0.932
=========== ==== ====== ============== ==============

A larger, independent run of the two reliability-0.3, N = 50 cells (4000 data sets
each, SE 0.0034; ``python benchmarks/bench_small_sample.py --reps 4000 --seed 1
--output benchmarks/results/bench_small_sample_4000.json``): 0.951, 0.945 (common;
first order 0.929, 0.938) and 0.951, 0.947 (rows; first order 0.930, 0.942).

Two correlated regressors (the calibration map, ``python -m papers.thesis calibration``:
``y = 1.5 x1 - 0.7 x2 + 0.5``, correlation 0.5, error-free intercept, 400 data sets per
cell, coverage [x1, x2, intercept] with median |err| / sd, 0.674 when calibrated): at
reliability 0.3, N = 50 0.97 / 0.97 / 0.99 (0.19 / 0.20 / 0.45; first order 0.93 /
0.93 / 0.98 with 0.53), conservative: the per-column reliability is itself noisy at
N = 50 and the dof falls to its floor in many data sets; at reliability 0.5, N = 50
0.96 / 0.96 / 0.98 (0.48 / 0.48 / 0.60); 0.94-0.98 in every other cell of reliability
0.3-0.9 by N = 50-2000. There the structural reference
(``interval(method="structural")``) covers 0.97 / 0.92 / 0.99 with 0.61-0.64.

With per-point variances at reliability 0.3, N = 50 a few data sets (3 of 1000) have no
EIV interval at all (the flat-prior GTLS estimate runs off to infinity:
``EIVUnavailableError``); the coverage is over the others (0.960, 0.959 counting them as
misses).

With an unknown noise scale (``noise_scale``) the same correction, at the noise
:math:`\hat c\Sigma`, is expressed per coefficient as a Student-t dof
(:func:`equivalent_dofs`) and composed with the scale's dof there.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special, stats

__all__ = ["SMALL_SAMPLE_LEVEL", "corrected_covariance", "dof", "dofs", "equivalent_dofs"]

#: The two-sided level at which the variance inflation matches the Student-t quantile.
SMALL_SAMPLE_LEVEL = 0.95
_Z = float(special.ndtri(0.5 + 0.5 * SMALL_SAMPLE_LEVEL))
#: Degrees of freedom above which no correction is applied (the factor is < 1e-9 off 1).
_NU_MAX = 1e9


def _moments(posterior, scale: float = 1.0):
    r"""Regressor second moments (m, m), mean noise covariance (m, m) and the row count.

    ``scale`` multiplies the noise covariance (the unknown-scale posterior's estimate
    :math:`\hat c`; the fit's weights are normalised, so only the noise block changes).
    """
    M, Suu, n = _moments_unit(posterior)
    return M, scale * Suu, n


def _moments_unit(posterior):
    if posterior._EIV_NOISE == "sigma":  # BGTLSPosterior (dispatch as in _eiv.eiv_terms)
        if posterior.heteroscedastic and not isinstance(posterior._rows, tuple):
            # per-row noise in a Dask array: the same sums, one pass over the chunks
            t = np.append(posterior.map(), -1.0)
            M, Suu, sv, sw = posterior._rows.weighted_moments(t)
            return M / sv, Suu / sv, sw
        if posterior.heteroscedastic:
            D, S, w = posterior._rows
            t = np.append(posterior.map(), -1.0)
            v = w / np.einsum("i,nij,j->n", t, S, t)  # the fit's weights w_i / s_i
            sv = float(v.sum())
            X = D[:, :-1]
            M = (X * v[:, None]).T @ X / sv
            Suu = np.einsum("n,nij->ij", v, S[:, :-1, :-1]) / sv
            return M, Suu, float(w.sum())
        n = float(posterior.effective_samples)
        Om = posterior.Omega
        return -2.0 * Om[:-1, :-1] / n, posterior.Sigma[:-1, :-1], n
    # BTLSPosterior: Omega holds 1/s^2 and the noise is the identity in those units
    n = float(getattr(posterior, "n_samples", 0) or posterior._n)
    m = posterior.dim
    return -2.0 * posterior.Omega[:-1, :-1] / n, np.eye(m), n


def dofs(posterior, *, scale: float = 1.0) -> np.ndarray:
    r"""Degrees of freedom :math:`\nu_j` of each noisy-regressor coefficient (module docstring).

    Parameters
    ----------
    posterior : BGTLSPosterior or BTLSPosterior
        Without a Normal prior.
    scale : float, optional
        Factor on the posterior's noise covariance (default 1).

    Returns
    -------
    numpy.ndarray
        :math:`\max(1, (N_{\rm eff} - m)\hat\kappa_{j+}^2)` for the noisy columns in
        order (empty where there is none; ``inf`` where no correction applies),
        :math:`\hat\kappa_j = 1 - \bar\Sigma_{jj} / \tilde m_{jj}` the estimated
        reliability of column j (its second moment partialled on the error-free columns).
    """
    return _dofs(posterior, *_moments(posterior, scale))


def _dofs(posterior, M: np.ndarray, Suu: np.ndarray, n: float) -> np.ndarray:
    """:func:`dofs` from the moments ``_moments`` returns."""
    m = M.shape[0]
    noisy = np.flatnonzero(np.diag(Suu) > 0)
    exact = np.flatnonzero(np.diag(Suu) <= 0)
    if noisy.size == 0:
        return np.empty(0)
    if not np.isfinite(n) or n <= m:
        return np.full(noisy.size, math.inf)
    Mj = M[np.ix_(noisy, noisy)]
    R = getattr(posterior, "_R", None)  # R'R = -2 Omega (BGTLSPosterior, common Sigma)
    if exact.size and R is not None and posterior._EIV_NOISE == "sigma" and not (
        posterior.heteroscedastic
    ):
        # the Schur complement from a QR of the data's factor, exact columns first: the
        # Gram matrix of offset or badly scaled error-free columns loses their digits
        R2 = np.linalg.qr(R[:, np.concatenate([exact, noisy])], mode="r")
        R22 = R2[exact.size :, exact.size :]
        Mj = R22.T @ R22 / n
    elif exact.size:
        Me = M[np.ix_(exact, exact)]
        Mje = M[np.ix_(noisy, exact)]
        try:
            Mj = Mj - Mje @ np.linalg.solve(Me, Mje.T)
        except np.linalg.LinAlgError:
            return np.full(noisy.size, math.inf)
    mjj = np.diag(Mj)
    sjj = np.diag(Suu)[noisy]
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = np.where(mjj > 0, 1.0 - sjj / mjj, 0.0)
    kappa = np.clip(np.nan_to_num(kappa, nan=0.0), 0.0, 1.0)
    nu = np.maximum(1.0, (n - m) * kappa**2)
    return np.where(nu > _NU_MAX, math.inf, nu)


def dof(posterior, *, scale: float = 1.0) -> float:
    r"""Return the smallest :math:`\nu_j` of :func:`dofs` (``inf``: no noisy regressor).

    Parameters
    ----------
    posterior : BGTLSPosterior or BTLSPosterior
        Without a Normal prior.
    scale : float, optional
        Factor on the posterior's noise covariance (default 1).

    Returns
    -------
    float
    """
    nu = dofs(posterior, scale=scale)
    return float(nu.min()) if nu.size else math.inf


def _factors(posterior, cov: np.ndarray, scale: float):
    r"""Return (nu, g): every coefficient's Student-t dof and sd factor (module docstring).

    ``nu[j]`` is :math:`\nu_j` on a noisy column and the Welch-Satterthwaite dof
    :math:`\nu_0 (V_{jj}/b_j)^2` on an error-free one (``inf``: nothing corrected);
    ``g[j] = t_{\nu_j, 0.975} / z_{0.975}``. An error-free coefficient's propagated part
    carries the heaviest tail of the noisy block, :math:`\nu_0 = \min_j \nu_j`.
    """
    d = np.diag(cov)
    nu_all = np.full(d.size, math.inf)
    M, Suu, n = _moments(posterior, scale)  # once: a pass over the rows for per-row noise
    nu = _dofs(posterior, M, Suu, n)
    if not np.isfinite(nu).any():
        return nu_all, np.ones(d.size)
    J = np.flatnonzero(np.diag(Suu) > 0)
    nu_all[J] = nu
    VJ = cov[:, J]
    b = np.einsum("jk,kj->j", VJ, np.linalg.solve(cov[np.ix_(J, J)], VJ.T))
    nu0 = float(nu.min())
    for j in np.setdiff1d(np.arange(d.size), J):
        bj = float(np.clip(b[j], 0.0, d[j]))
        if bj > 0:
            # the normal part a_j has no denominator uncertainty: (a + b)^2 / (b^2 / nu0)
            nu_all[j] = nu0 * (d[j] / bj) ** 2
    nu_all = np.where(nu_all > _NU_MAX, math.inf, nu_all)
    p = 0.5 + 0.5 * SMALL_SAMPLE_LEVEL
    g = np.where(np.isfinite(nu_all), stats.t.ppf(p, np.minimum(nu_all, _NU_MAX)) / _Z, 1.0)
    return nu_all, g


def corrected_covariance(posterior, cov: np.ndarray) -> np.ndarray:
    r"""Return the small-sample corrected EIV covariance :math:`G V G` (module docstring).

    Parameters
    ----------
    posterior : BGTLSPosterior or BTLSPosterior
        Without a Normal prior (the caller applies it there only).
    cov : numpy.ndarray, shape (m, m)
        The first-order EIV covariance :math:`V`.

    Returns
    -------
    numpy.ndarray, shape (m, m)
        ``cov`` itself where :math:`\nu_0` is infinite.
    """
    nu, g = _factors(posterior, cov, 1.0)
    if not np.isfinite(nu).any():
        return cov
    out = cov * g[:, None] * g[None, :]
    return 0.5 * (out + out.T)


def equivalent_dofs(posterior, cov: np.ndarray, *, scale: float = 1.0) -> np.ndarray:
    r"""Per-coefficient Student-t dof :math:`\nu_j` of the known-scale correction.

    Each noisy column's own :math:`\nu_j` (:func:`dofs`); on an error-free one the
    Welch-Satterthwaite dof :math:`\nu_0 (V_{jj}/b_j)^2` (module docstring); ``inf``
    where nothing is corrected.

    Parameters
    ----------
    posterior : BGTLSPosterior or BTLSPosterior
        Without a Normal prior.
    cov : numpy.ndarray, shape (m, m)
        The first-order EIV covariance at noise ``scale`` times the posterior's.
    scale : float, optional
        Factor on the posterior's noise covariance (default 1).

    Returns
    -------
    numpy.ndarray, shape (m,)
    """
    return _factors(posterior, cov, scale)[0]
