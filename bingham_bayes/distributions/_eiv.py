r"""Errors-in-variables (EIV) corrected covariance of the B-(G)TLS MAP.

The B-GTLS kernel :math:`\exp(t^T\Omega t / t^T\Sigma t)` (thesis Corollary 1) is a
*profile* likelihood: the true regressors have been replaced by their conditional
expectation (Lemma 1) and maximised out. Its curvature, the Laplace precision, ignores
the uncertainty of those regressors, so the Laplace interval is too narrow whenever the
regressors are noisy, by a factor that does not shrink with N. This module gives the
sandwich (estimating-equation) covariance of the same MAP, which is Fuller's asymptotic
covariance of the GTLS estimator generalised to error-free columns, per-row noise,
forgetting weights and a normal prior.

Derivation
----------
Write :math:`t = [\theta; -1]`, row :math:`d_i = [x_i; y_i] = \bar d_i + e_i`,
:math:`e_i \sim \mathcal N(0, \Sigma_i)`, :math:`\bar d_i^T t = 0`, residual
:math:`r_i = d_i^T t = e_i^T t`, :math:`s_i = t^T\Sigma_i t`,
:math:`g_i = (\Sigma_i t)_{1:m} = \operatorname{Cov}(u_i, r_i)` (:math:`u_i` the noise of
:math:`x_i`) and :math:`\Sigma_{i,uu}` the regressor block of :math:`\Sigma_i`. The log
kernel is :math:`\ell(\theta) = -\tfrac12\sum_i w_i r_i^2 / s_i`; its score per row is

.. math::

    \psi_i = \frac{r_i}{s_i}\Big(x_i - g_i \frac{r_i}{s_i}\Big)
           = \frac{r_i}{s_i}\big(\bar x_i + \tilde u_i\big),
    \qquad \tilde u_i = u_i - g_i r_i / s_i ,

with :math:`\tilde u_i` the part of the regressor noise independent of :math:`r_i`
(jointly Gaussian, uncorrelated). At the true :math:`\theta` therefore
:math:`E\psi_i = 0`, and

.. math::

    \operatorname{Var}\psi_i = \frac{\bar x_i\bar x_i^T}{s_i} + K_i, \qquad
    K_i = \frac{1}{s_i}\Big(\Sigma_{i,uu} - \frac{g_i g_i^T}{s_i}\Big) \succeq 0, \qquad
    E[-\nabla\psi_i] = \frac{\bar x_i \bar x_i^T}{s_i}

(the expected negative Hessian of row i; the other terms of the Hessian cancel in
expectation). The curvature :math:`H = -\nabla^2\ell(\hat\theta)` (the Laplace
precision of the likelihood part) estimates :math:`\sum_i w_i \bar x_i\bar x_i^T/s_i`,
so the score variance is :math:`B = H + C` with :math:`C = \sum_i w_i K_i`, and the
sandwich covariance of the flat-prior MAP is

.. math::

    V = H^{-1} B H^{-1} = H^{-1} + H^{-1} C H^{-1}.

The first term is the Laplace covariance; the second is the errors-in-variables term
the profile misses. :math:`K_i` depends on :math:`\hat\theta` and :math:`\Sigma_i` only,
not on the data.

Correspondence with Fuller (1987), Thm 2.3.2 and Sec. 4.1
---------------------------------------------------------
Homoscedastic, unit weights: Fuller's :math:`v = e - u\beta = -r`, so
:math:`\sigma_{vv} = s`, :math:`\Sigma_{uv} = -g`. At the flat-prior MAP the Laplace
precision is :math:`H = 2(\hat f\Sigma_{11} - \Omega_{11})/\hat s = n\hat M_{xx}/\hat s`
with :math:`\hat M_{xx} = m_{XX} - \hat\lambda\Sigma_{uu}` (Fuller's estimate of the
true-regressor moment matrix, :math:`\hat\lambda` the smallest root) and
:math:`C = n(\Sigma_{uu} - gg^T/s)/s`, so

.. math::

    V = n^{-1}\hat M_{xx}^{-1}\big[\sigma_{vv}\hat M_{xx}
        + (\Sigma_{uu}\sigma_{vv} - \Sigma_{uv}\Sigma_{vu})\big]\hat M_{xx}^{-1},

Fuller's formula term by term (tested in ``tests/approx/test_eiv.py``).

Generalisations
---------------
* **Error-free columns** (singular :math:`\Sigma`, e.g. an intercept column of ones):
  nothing is inverted but :math:`H` and :math:`B`; the zero rows and columns of
  :math:`\Sigma_{uu}` give zero rows and columns of :math:`K`, and the intercept's
  variance comes out of the coupling in :math:`H^{-1} C H^{-1}`. No special case.
* **Per-row** :math:`\Sigma_i` (heteroscedastic ``BGTLSPosterior``): :math:`H` is the
  Hessian of the per-row kernel and :math:`C = \sum_i w_i K_i` (a sandwich).
* **B-TLS**, :math:`\Sigma = s^2 I`: :math:`K = (I + \theta\theta^T)^{-1}/(1 +
  \theta^T\theta)`, independent of :math:`s^2`; :math:`H` from the B-TLS kernel
  :math:`t^T\Omega t / t^T t` (``Omega`` already holds :math:`1/s^2`).
* **Normal prior** :math:`\mathcal N(\mu_p, P_p^{-1})`: the likelihood is replaced by
  its curvature-adjusted quadratic (precision :math:`P_a = H B^{-1} H = V^{-1}`,
  adjusted score :math:`H B^{-1}\nabla\ell`, the Godambe scaling) and fused with the
  prior, precisions adding: :math:`Q = H B^{-1} H + P_p`. At the MAP,
  :math:`\nabla\ell = P_p(\hat\theta - \mu_p)`, and one Newton step of the fused
  quadratic gives the mean
  :math:`\hat\theta + Q^{-1}(H B^{-1} - I)P_p(\hat\theta - \mu_p)`; covariance
  :math:`Q^{-1}`. A flat prior gives back :math:`(\hat\theta, V)`; a prior that
  dominates gives the prior.
* **Forgetting** (row weights :math:`w_i < 1`): each row is counted with its weight in
  :math:`C`, as in :math:`H`, i.e. the interval of ``effective_samples`` unweighted rows
  (the reading the Laplace precision makes too). For a parameter that does not drift,
  the frequentist variance of the exponentially weighted estimator would use
  :math:`\sum w_i^2` instead (about half as large for :math:`\lambda \to 1`); with
  forgetting the parameter is assumed to drift, and neither number is calibrated.
  ``BTLSPosterior`` and ``NormalPriorTLSPosterior`` keep no forgetting weights (their
  ``n_samples`` counts rows): after updates with forgetting < 1 their EIV term counts
  every row with weight 1 and is too large.
* **A conjugate prior** :math:`\Phi_p` inside :math:`\Omega = \lambda^N\Phi_p -
  \tfrac12\sum w_i d_i d_i^T` cannot be told apart from data: its curvature enters
  :math:`H`, while :math:`C` counts the ``effective_samples`` data rows only (the
  prior's pseudo-rows are taken as noise-free information). For a conjugate prior worth
  few rows against N this is the flat-prior answer; to state a prior on theta with its
  own uncertainty, pass a ``Normal`` prior instead. ``BTLSPosterior``'s Bingham prior
  matrix is treated the same way.

Where the intervals can be trusted (measured)
---------------------------------------------
``eiv_normal(post).interval(confidence)`` is the default ``interval`` of the three
posteriors (``method="eiv"``; ``"exact"`` for a ``BGTLSPosterior`` with noise-free
regressors, where the EIV term vanishes); where the sandwich does not exist the default
warns with :class:`EIVFallbackWarning` and returns the exact quantiles of the posterior,
and a named ``method="eiv"`` raises :class:`EIVUnavailableError` (a ``ValueError``). The
coverage of the defaults, with the named methods on the same data, is measured by
``python benchmarks/bench_interval_coverage.py`` and quoted in each ``interval``
docstring.

Two correlated regressors (sd 1, correlation 0.5), ``y = 1.5 x1 - 0.7 x2 + 0.5``, the
same noise sd on x1, x2, y, intercept error-free, flat prior; 95 % intervals, 400 data
sets per cell (binomial SE 0.011); ratio = median ``|error|`` / sd (0.674 when calibrated),
sd / rms error (1 when right). Coefficient order ``[x1, x2, intercept]``
(``python benchmarks/bench_calibration.py``):

=========== ==== ======== ===================== ================== =====================
reliability N    interval coverage              sd / rms error     median ``|err|`` / sd
=========== ==== ======== ===================== ================== =====================
0.5         500  Laplace  0.902, 0.820, 0.958   0.82, 0.67, 1.00   0.771, 0.989, 0.700
0.5         500  EIV      0.963, 0.940, 0.958   0.98, 0.93, 1.00   0.644, 0.724, 0.698
0.5         2000 Laplace  0.877, 0.823, 0.945   0.79, 0.68, 0.98   0.803, 1.011, 0.706
0.5         2000 EIV      0.940, 0.948, 0.945   0.95, 0.95, 0.98   0.666, 0.722, 0.705
0.9         500  Laplace  0.953, 0.943, 0.955   0.99, 0.98, 1.04   0.612, 0.654, 0.627
0.9         500  EIV      0.963, 0.950, 0.955   1.01, 1.03, 1.04   0.598, 0.622, 0.627
=========== ==== ======== ===================== ================== =====================

The whole grid, reliability 0.9 / 0.7 / 0.5 / 0.3 by N = 50 / 200 / 500 / 2000, with the
structural reference (:mod:`.structural`) and VB, is in ``papers/thesis/README.md``
(``python -m papers.thesis calibration --output DIR``). In short:

* ``BGTLSPosterior``, flat or weak prior, fixed truth: the **EIV** interval covers
  0.925-0.975 (slopes) and 0.94-0.99 (intercept) in every cell, down to reliability
  0.3 at N = 50; its median ``|err|`` / sd is 0.57-0.76 for N >= 200 and 0.51-0.73 at
  N = 50, where the GTLS error is heavy-tailed (the interval covers, its sd exceeds the
  typical error). Its Gaussian is within KL 0.006-0.09 of a Gaussian fitted to the
  structural reference for N >= 200 at reliability >= 0.5 (0.013 at reliability 0.3,
  N = 2000). The **Laplace** interval is calibrated at reliability 0.9 (0.92-0.95) and
  for error-free regressors (intercept: 0.94-0.99 everywhere); for the noisy slopes it
  covers 0.88-0.94 at reliability 0.7, 0.83-0.93 at 0.5 and 0.75-0.89 at 0.3, and its
  KL to the reference does not fall with N (0.05-0.66 at N = 2000, reliability
  0.7-0.3).
* ``BGTLSPosterior`` with a Normal prior, truth drawn from it (simulation-based form):
  EIV 0.89-0.975, Laplace 0.70-0.97. The EIV interval does not exist where the
  likelihood's curvature at the MAP is not positive definite (a ``ValueError``): 25 of
  400 data sets at reliability 0.3, N = 50, at most 3 of 400 elsewhere.
* ``BTLSPosterior`` / ``NormalPriorTLSPosterior`` (:math:`\Sigma = s^2 I`, weak prior
  N(0, 10^2 I)): EIV 0.91-0.98, Laplace 0.73-0.97, VB (``vb()``, 100 data sets per
  cell) 0.65-0.97. VB is the closest to the reference at reliability 0.9 and N <= 200
  (KL 0.007-0.014) but as narrow as Laplace when the reliability is low. The size of
  the correction relative to the Laplace covariance falls with :math:`|\theta|`: for
  the thesis's battery example (theta = 10) it is 1.5 % of the variance and both
  intervals cover.

References
----------
W. A. Fuller (1987), *Measurement Error Models*, Wiley: Thm 2.3.2, Sec. 4.1.
V. P. Godambe (1960), "An optimum property of regular maximum likelihood estimation",
Ann. Math. Statist. 31, 1208-1211.
R. E. Chandler, S. Bate (2007), "Inference for clustered data using the independence
loglikelihood", Biometrika 94(1), 167-183 (curvature adjustment of a working
likelihood).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .. import _linalg, _validate
from . import _dask, _small_sample  # (the small-sample correction of eiv_normal)
from ._interface import EIVFallbackWarning, EIVUnavailableError
from .normal import Normal

__all__ = [
    "EIVFallbackWarning",
    "EIVUnavailableError",
    "eiv_covariance",
    "eiv_normal",
    "eiv_terms",
]

# The posteriors import this module (their interval tables name ``interval_eiv``), so it
# cannot import them: each posterior class says which noise model its EIV term has in
# ``_EIV_NOISE``, "sigma" (a general or per-row ``Sigma``: BGTLSPosterior) or "isotropic"
# (``Sigma = s^2 I``, ``Omega`` already holding ``1/s^2``: BTLSPosterior,
# NormalPriorTLSPosterior).
_NOISE_MODELS = ("sigma", "isotropic")


def _noise_model(posterior) -> str:
    noise = getattr(type(posterior), "_EIV_NOISE", None)
    if noise not in _NOISE_MODELS:
        raise TypeError(
            "`posterior` must be a BGTLSPosterior, BTLSPosterior or NormalPriorTLSPosterior; "
            f"got {type(posterior).__name__}"
        )
    return noise


def _n_rows(posterior) -> float:
    """Effective number of data rows summarised by the posterior."""
    if _noise_model(posterior) == "sigma":
        return float(posterior.effective_samples)
    n = getattr(posterior, "n_samples", None)
    if n is None:  # NormalPriorTLSPosterior keeps the count without a public name
        n = posterior._n
    return float(n)


def _as_theta(theta: ArrayLike, m: int) -> np.ndarray:
    th = _validate.as_finite_array(theta, "theta")
    if th.ndim == 0 and m == 1:
        th = th.reshape(1)
    if th.shape != (m,):
        raise ValueError(f"`theta` must have shape ({m},); got {th.shape}")
    return th


def _k_matrix(t: np.ndarray, S: np.ndarray) -> np.ndarray:
    r""":math:`K = (\Sigma_{uu} - g g^T/s)/s` of one covariance ``S`` (n, n) at ``t``."""
    St = S @ t
    s = float(t @ St)
    g = St[:-1]
    return (S[:-1, :-1] - np.outer(g / s, g)) / s  # g / s first: no underflow at tiny S


def eiv_terms(posterior, theta: ArrayLike | None = None) -> dict:
    r"""Curvature, EIV term and prior of a B-(G)TLS posterior at ``theta``.

    Parameters
    ----------
    posterior : BGTLSPosterior, BTLSPosterior or NormalPriorTLSPosterior
        The posterior.
    theta : array_like, shape (m,), optional
        Where to evaluate; default ``posterior.map()``.

    Returns
    -------
    dict
        ``theta`` (m,); ``H`` (m, m), the negative Hessian of the log likelihood
        (kernel without a Normal prior, but with a conjugate / Bingham prior matrix
        inside ``Omega``); ``C`` (m, m), :math:`\sum_i w_i K_i` (module docstring);
        ``prior``, the Normal prior or ``None``; ``n_rows``, the weighted row count.

    Raises
    ------
    TypeError
        If ``posterior`` is not one of the three B-(G)TLS posteriors.
    ValueError
        For a ``theta`` of the wrong shape or non-finite.
    """
    noise = _noise_model(posterior)
    h_inv = None
    m = posterior.dim
    th = posterior.map() if theta is None else _as_theta(theta, m)
    t = _linalg.extend(th)
    prior = getattr(posterior, "prior", None)
    n = _n_rows(posterior)
    if noise == "sigma":
        if _dask.is_dask_rows(posterior._rows):  # [dask] one pass each (_dask.py)
            H = -posterior._rows.kernel(th, 2)[2]
            C = posterior._rows.eiv_c(t)
        elif posterior.heteroscedastic:
            D, S, w = posterior._rows
            H = -_linalg.rows_ratio_derivatives(th, D, S, w)[2]
            St = np.einsum("nij,j->ni", S, t)
            s = St @ t
            g = St[:, :-1]
            C = np.einsum("n,nij->ij", w / s, S[:, :-1, :-1]) - (g * (w / s**2)[:, None]).T @ g
        else:
            H = -_linalg.ratio_derivatives(th, posterior.Omega, posterior.Sigma, order=2)[2]
            C = n * _k_matrix(t, posterior.Sigma)
            # H^-1 from the data's triangular factor (units-free; see _curvature_inverse)
            h_inv = posterior._curvature_inverse(th)
    else:
        H = -_linalg.ratio_derivatives(th, posterior.Omega, np.eye(m + 1), order=2)[2]
        r = 1.0 + float(th @ th)
        C = n * (np.eye(m) - np.outer(th, th) / r) / r
    return {
        "theta": th,
        "H": 0.5 * (H + H.T),
        "C": 0.5 * (C + C.T),
        "prior": prior,
        "n_rows": n,
        "_H_inv": h_inv,
    }


def _check_pd(H: np.ndarray, what: str, theta: np.ndarray, h_inv=None) -> None:
    # unit-free: H equilibrated to a unit diagonal (or its factored form's middle matrix)
    ev = _linalg.relative_min_eig(H) if h_inv is None else h_inv[1]
    if not ev > 1e-12:
        raise EIVUnavailableError(
            f"the {what} at theta = {np.array2string(theta, precision=4)} is not positive "
            f"definite (smallest eigenvalue {ev:.3g} of H scaled to a unit diagonal): the "
            "likelihood does not determine "
            "theta in some direction there, so no EIV (sandwich) covariance exists"
        )


def _fused(terms: dict) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of the EIV-corrected normal (module docstring)."""
    th, H, C, prior = terms["theta"], terms["H"], terms["C"], terms["prior"]
    B = H + C
    if prior is None:
        h_inv = terms.get("_H_inv")
        _check_pd(H, "likelihood curvature H (Laplace precision)", th, h_inv)
        Hi = _linalg.cholesky_inverse(H) if h_inv is None else h_inv[0]
        with np.errstate(over="ignore", invalid="ignore"):
            V = Hi + Hi @ C @ Hi
        if not np.all(np.isfinite(V)):
            raise EIVUnavailableError(
                f"the EIV covariance at theta = {np.array2string(th, precision=4)} "
                f"overflows double precision (curvature variances up to "
                f"{float(np.max(np.diag(Hi))):.3g}): the noise variance swamps the data, "
                "which then do not locate theta at all"
            )
        return th, 0.5 * (V + V.T)
    _check_pd(H, "likelihood curvature H (Laplace precision without the prior)", th)
    P, mu = prior.precision, prior.mean
    BiH = np.linalg.solve(B, H)
    Pa = H @ BiH
    Q = 0.5 * (Pa + Pa.T) + P
    g = P @ (th - mu)  # gradient of the log likelihood at the MAP
    step = np.linalg.solve(Q, BiH.T @ g - g)
    cov = _linalg.cholesky_inverse(0.5 * (Q + Q.T))
    return th + step, 0.5 * (cov + cov.T)


def eiv_covariance(posterior, theta: ArrayLike | None = None) -> np.ndarray:
    r"""EIV-corrected (sandwich) covariance of the B-(G)TLS MAP.

    Parameters
    ----------
    posterior : BGTLSPosterior, BTLSPosterior or NormalPriorTLSPosterior
        Flat, conjugate or Normal prior; homoscedastic or (``BGTLSPosterior``) per-row
        noise.
    theta : array_like, shape (m,), optional
        Where to evaluate the curvature and the EIV term; default the MAP.

    Returns
    -------
    numpy.ndarray, shape (m, m)
        Without a Normal prior :math:`H^{-1} + H^{-1} C H^{-1}` (Fuller's covariance,
        module docstring); with one, :math:`(H B^{-1} H + P_p)^{-1}`,
        :math:`B = H + C`.

    Raises
    ------
    TypeError
        For another kind of posterior.
    EIVUnavailableError
        If the likelihood curvature ``H`` is not positive definite (no sandwich exists;
        a ``ValueError``).
    ValueError
        If ``theta`` is malformed.

    Examples
    --------
    >>> import numpy as np
    >>> from bingham_bayes.distributions.bgtls import BGTLSPosterior, simulate_eiv
    >>> from bingham_bayes.approx.eiv import eiv_covariance
    >>> D = simulate_eiv([1.5], 500, Sigma=np.eye(2), x_cov=[[1.0]], rng=0)
    >>> post = BGTLSPosterior.from_data(D, np.eye(2))
    >>> bool(np.all(np.diag(eiv_covariance(post)) > np.diag(post.laplace().cov)))
    True
    """
    return _fused(eiv_terms(posterior, theta))[1]


def eiv_normal(posterior) -> Normal:
    r"""Return the normal approximation with the EIV-corrected covariance.

    Parameters
    ----------
    posterior : BGTLSPosterior, BTLSPosterior or NormalPriorTLSPosterior
        The posterior.

    Returns
    -------
    Normal
        On :math:`\mathbb R^m` (Lebesgue). Flat, conjugate or Bingham prior: mean the
        MAP (``posterior.map()``: the GTLS / TLS estimate), covariance
        :func:`eiv_covariance`. Normal prior: the curvature-adjusted likelihood fused
        with the prior (module docstring); its mean is one Newton step from the MAP.
        ``eiv_normal(post).interval(0.95)`` is the EIV interval.

    Raises
    ------
    TypeError
        For another kind of posterior.
    EIVUnavailableError
        If no sandwich exists (see :func:`eiv_covariance`; a ``ValueError``).

    Examples
    --------
    With a noisy regressor the EIV-corrected sd exceeds the Laplace (curvature) one:

    >>> import numpy as np
    >>> from bingham_bayes import BGTLSPosterior, simulate_eiv
    >>> from bingham_bayes.approx.eiv import eiv_normal
    >>> D = simulate_eiv([1.5], 500, Sigma=np.eye(2), x_cov=[[1.0]], rng=0)
    >>> post = BGTLSPosterior.from_data(D, np.eye(2))
    >>> np.round(eiv_normal(post).std, 4), np.round(post.laplace().std, 4)
    (array([0.0962]), array([0.0837]))
    """
    terms = eiv_terms(posterior)
    mean, cov = _fused(terms)
    # --- small-sample correction (bingham_bayes.distributions._small_sample) ---
    if terms["prior"] is None:
        cov = _small_sample.corrected_covariance(posterior, cov)
    # --- end small-sample correction ---
    return Normal(mean, cov)


def interval_eiv(obj, confidence: float, *, kind: str, size, rng):
    """Interval table entry ``"eiv"``: normal quantiles of the EIV-corrected normal.

    ``kind`` makes no difference (a normal's HDI is its central interval); ``size`` and
    ``rng`` are unused. Raises :class:`EIVUnavailableError` where no sandwich exists.
    """
    return eiv_normal(obj).interval(confidence)
