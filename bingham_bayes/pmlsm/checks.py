r"""Is the record what it was said to be? Checks of a record against its noise model.

:func:`~bingham_bayes.pmlsm.identify.identify` runs these once per record (the
streaming kernel is untouched): :func:`check_signals` on the raw samples before the work
and :func:`check_identification` on the result. ``bingham-bayes pmlsm identify`` adds
:func:`check_validation` on the held-out samples. Each returns :class:`Check` objects;
a failed check carries a plain-words message (what was measured, the expected range,
the likely cause: the units of which channel, ``T_s``, the pole pitch).

Severity: ``"note"`` for a failed check; ``"error"`` for a gross inconsistency -- a
p-value below :data:`P_ERROR` (1e-6), or a factor over :data:`FACTOR_ERROR` (10)
between the measured and the modelled noise *variance* -- or a record that carries no
information (pure noise), or a ``t`` column that contradicts ``T_s`` by a factor over
10. :func:`raise_if_gross` turns errors into :class:`InconsistentRecordError` unless
the caller allows them. Notes fire at p below :data:`P_NOTE` (1e-3).

The checks
----------
``excitation``
    The currents carry power beyond their noise: :math:`\sum_k i_k^2 / \sigma_i^2`
    against :math:`\chi^2_N` (pure noise: independent zero-mean samples). A record in
    which neither current shows any (p above ``P_PURE_NOISE`` = 0.05 for both) is
    taken for pure noise: an error; between 1e-3 and 0.05 the excitation is weak: a note
    (a clean 3,000-sample record at the eq. 7.25 noise has p about 0.003).
``channel_noise``
    Per channel, the high-frequency level of the record against its modelled noise:
    second differences :math:`\Delta^2 x_k = x_{k+1} - 2x_k + x_{k-1}` have the noise
    variance :math:`6\sigma^2`; the robust estimate :math:`\hat\sigma^2 =
    \mathrm{median}(\Delta^2 x)^2 / (6 \cdot 0.4549)` (median of :math:`\chi^2_1`) is
    insensitive to the voltage steps. The signal adds to it, so a ratio above 1 may be
    signal; a ratio far below 1 says the channel is in a smaller unit than the noise
    model (position in m instead of mm).
``position_range``
    The position spans at least 100 noise sd (a motor at standstill, or a position
    in m with a noise model in mm, does not).
``t_column``
    A file's ``t`` column increases by ``T_s`` (within 0.1% on average, 1% per step).
``sidecar``
    The metadata's ``format`` and ``version`` are this package's.
``residual_eq1``, ``residual_eq2``
    At each equation's MAP :math:`\theta_j^*`, the standardised residual sum
    :math:`Q_j = t^T C_j t / t^T \Sigma_j t` (:math:`t = [\theta_j^*; -1]`, :math:`C_j`
    the Gram matrix of the rows) against its null: the rows' residuals
    :math:`r_k = d_k^T t` have per-row variances :math:`v_k` and lag-1 covariances
    :math:`c_k` (consecutive rows share a sample; computed from the noise model by the
    first-order noise loadings of each row, normalised to :math:`t^T\Sigma_j t`), so
    :math:`\mathbb E Q = \sum_k v_k / b - \mathrm{tr}(H_j^{-1} J_{jj})` (the MAP's
    fit, from the sandwich pieces) and :math:`\mathrm{Var}\, Q = (2\sum v_k^2 + 4 \sum
    c_k^2) / b^2`; the p-value (two-sided) is that of the scaled :math:`\chi^2` with
    these moments (verified against Monte Carlo in the tests). :math:`\hat c_j = Q_j /
    \mathbb E Q` estimates the factor on the noise covariance that fits the data.
    ``identify`` takes :math:`t^T C_j t` from the estimator's Gram matrix and the
    moments from at most :data:`NULL_ROWS` rows (every s-th row of a longer record).
    The null is calibrated on clean records (measured, ``python
    benchmarks/bench_pmlsm_residual_null.py``; no correction is needed): each of its
    pieces carries over from the truth to the MAP -- the MAP lowers :math:`Q` by
    :math:`\mathrm{tr}(H_j^{-1}J_{jj})` on average (measured drop against it, equations
    1 and 2: 0.19 vs 0.18 and 0.35 vs 0.33 over 600 records of 20,000 samples at 1/10
    of the eq. 7.25 noise, 1.35 vs 1.36 and 2.84 vs 2.99 at the full noise, SE 0.08 and
    0.13); :math:`\Sigma_j` from the measured signals changes :math:`t^T\Sigma_j t` by a
    relative 1e-7 (the residual's noise is that of the current differences, which does
    not depend on the signals); the products of two noises in the speed columns are
    below 2e-3 of the residual sd at the full noise (from the noise model), so the
    residuals are Gaussian and the moments exact up to the plug-in loadings. Over
    those 600 records and 600 more at the full noise (seeds independent of the
    benchmark's) 5.5% and 4.8% (equations 1, 2; binomial SE 0.9%) of the p-values fell
    below 0.05 at either noise level, 0.3-2.0% below 0.01 (SE 0.4%), KS p 0.44-0.98.
``equations_agree``
    The two equations' estimates of ``[L_d, L_q, R]`` agree within their joint
    sandwich covariance (:math:`\chi^2_3`). A position or pole pitch in the wrong unit
    scales the speed terms, so equation 1 reads ``L_q`` and equation 2 ``L_d`` off by
    the unit's factor.
``physical_range``
    The MAPs of ``L_d``, ``L_q``, ``R``, ``Psi_PM`` are positive, or below 0 by less
    than their noise allows (3.09 sd, p = 1e-3): the data do not say a parameter is
    negative (a sign convention). A non-positive MAP within its noise is a weak record,
    which ``large_sample`` reports.
``large_sample``
    The normal (sandwich) intervals are large-sample intervals; they are trusted where
    the short-record safe interval of each parameter (the sandwich widened by the
    profile of the objective, :mod:`.profile`) is at most :data:`LARGE_SAMPLE_WIDTH`
    (1.5) times as wide. Beyond that the objective is far from quadratic and the
    normal intervals are too narrow (they covered 0.2-0.7 on the inductances of records
    of a few voltage steps): the note names the safe intervals. This is the record-length
    rule, stated on the record's information rather than its length. Not a consistency
    test: it fires on clean records that are too short or too noisy, which is what it is
    for.
``time_scale``
    The electrical time constants :math:`L/R` lie in [1 us, 0.5 s] and ``T_s`` in
    [10 ns, 10 ms]: a range of real drives, not a statistical test (``T_s`` in ms or
    a ``t`` column in ms leave every other check unchanged, because time scales out of
    the voltage equations).
``prior_distance``
    A proper prior and the data's answer (the flat-prior online posterior) are
    compatible: :math:`(\mu_p - \hat\theta)^T (\Sigma_p + \Sigma_{data})^{-1} (\mu_p -
    \hat\theta)` against :math:`\chi^2_4`; a prior mean 1e6 / 1e3 times the data's on
    the inductances / ``R`` and ``Psi_PM`` is named as a prior in uH, mOhm, mWb. Always a
    note, never a refusal: the prior is the user's choice, and the distance rests on the
    data's normal approximation, too narrow on weak records.
``validation``
    The validation MSE (eq. 7.30) against the range the noise model allows it
    (:func:`~bingham_bayes.pmlsm.validate.validation_band`): the floor, the MSE at the
    true parameters (:math:`\sigma_{i_d}^2 + \sigma_{i_q}^2` and the voltage and position
    noise carried through the simulation), within its sampling spread at the note's
    level, plus the most the MAP's error adds while every parameter stays within its
    short-record-safe interval; an error at :data:`P_ERROR`. Where the record does not
    bound every parameter at that level (long records at the full noise often do not)
    only the lower end is a test.

Measured false-note rates (``python benchmarks/bench_pmlsm_checks.py --records 300
--scale-records 200``: 300 clean Tab. 7.1 records of 20,000 samples per noise level, each
level its own draws, the first 14,000 identify, flat prior): at 1/10 and 1 of the eq.
7.25 noise every consistency check failed on at most 2 of 300 (0.7%; at 1/10
``residual_eq2`` 2; at the full noise ``equations_agree`` 1, ``prior_distance`` 1 with a
prior drawn around the truth; ``validation`` 0 of 300 and 0 of 298; the others 0). The
residual p-values are uniform (KS p 0.051-0.85; below 0.05: 7.0%, 7.0% at 1/10, 4.7%,
5.0% at the full noise, binomial SE 1.3%, so within 1.6 SE; see above for 600 more
records per level); ``equations_agree`` is not uniform at the full noise (KS p 5e-4) and
reached the note level once. ``large_sample`` fired on 0 of 300 at 1/10 and on 297 of
300 at the full noise, where the normal intervals covered L_q and Psi_PM 0.88 and 0.87.
The ``validation`` band's upper end was finite on 300 of 300 records at 1/10 (median
1.25 times the floor, range 1.09-4.8) and on 102 of 298 at the full noise, where the
parameters' short-record intervals are often unbounded at its level: there the held-out
MSE of a clean record reached 40 times the floor, which no fixed band could tell from a
defect. ``channel_noise``, ``position_range``, ``time_scale``, ``excitation`` never
fired. A noise covariance 1/4 or 4 times the true one was refused on 200 of 200 records.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special  # not scipy.stats, whose import costs the command line 0.3 s

from ._check_core import (
    FACTOR_ERROR,
    LARGE_SAMPLE_WIDTH,
    P_ERROR,
    P_NOTE,
    Check,
    InconsistentRecordError,
    _ok,
    _severity,
    _two_sided_scaled_chi2,
    raise_if_gross,
)
from ._signal_checks import check_signals
from .synthesis import THETA_NAMES, _entries

__all__ = [
    "Check",
    "InconsistentRecordError",
    "P_NOTE",
    "P_ERROR",
    "FACTOR_ERROR",
    "LARGE_SAMPLE_WIDTH",
    "check_signals",
    "check_identification",
    "check_validation",
    "residual_statistics",
    "raise_if_gross",
]

# ---------------------------------------------------------------------- after the work
def residual_statistics(sig: np.ndarray, theta: np.ndarray, eq: int, *, Sigma: np.ndarray,
                        noise_cov: np.ndarray, T_s: float, pole_pitch: float,
                        form: str = "midpoint", forgetting: float = 1.0,
                        fit_correction: float = 0.0, Q: float | None = None,
                        max_rows: int | None = None) -> dict[str, float]:  # fmt: skip
    r"""Return the standardised residual sum of one equation and its lag-aware null moments.

    Parameters
    ----------
    sig : numpy.ndarray, shape (N, 5)
        Measured signals (rows touching a non-finite sample are left out).
    theta : numpy.ndarray, shape (3,) or (4,)
        The equation's parameters (its MAP).
    eq : {1, 2}
        The voltage equation.
    Sigma : numpy.ndarray
        Its row noise covariance (``Sigma_1`` or ``Sigma_2``).
    noise_cov : numpy.ndarray, shape (5, 5)
        Noise covariance of one sample.
    T_s, pole_pitch : float
        As in :func:`~bingham_bayes.pmlsm.synthesis.synthesize`.
    form : {"midpoint", "euler"}, optional
        Synthesized-measurement form.
    forgetting : float, optional
        Row weights :math:`\lambda^{K-1-k}`.
    fit_correction : float, optional
        :math:`\mathrm{tr}(H^{-1}J)`, the expected drop of ``Q`` at the MAP.
    Q : float, optional
        :math:`t^T C t` when the caller has the Gram matrix (the estimator's); default
        summed over the rows here.
    max_rows : int, optional
        Estimate the null's moments on every ``s``-th row, ``s = ceil(K / max_rows)``
        (they vary slowly along a record); default all rows.

    Returns
    -------
    dict
        ``Q``, ``mean`` and ``var`` (its null moments), ``scale`` (``Q / mean``),
        ``dof`` (Satterthwaite) and ``p_value`` (two-sided), ``rows``.
    """
    S = np.asarray(noise_cov, dtype=float)
    ent = _entries(form, T_s, pole_pitch)
    sl = slice(0, 4) if eq == 1 else slice(4, 9)
    Pm, Qm = ent.P[sl], ent.Q[sl]
    t = np.append(np.asarray(theta, dtype=float), -1.0)
    b = float(t @ Sigma @ t)
    coef = ent.c[sl] * t  # residual r = sum_j coef_j alpha_j beta_j
    fin = np.isfinite(sig).all(axis=1)
    valid = fin[:-1] & fin[1:]  # rows whose two samples are finite
    K = int(np.count_nonzero(valid))
    n_rows = sig.shape[0] - 1
    if K == 0:
        nan = float("nan")
        return {"Q": nan, "mean": nan, "var": nan, "scale": nan, "dof": nan, "p_value": nan,
                "rows": 0}  # fmt: skip
    weights = valid.astype(float)
    if forgetting != 1.0:  # row k is weighted lambda^(rows after it)
        after = K - np.cumsum(valid)
        weights *= forgetting ** after.astype(float)
    x = np.where(np.isfinite(sig), sig, 0.0)

    def forms(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rr = np.concatenate([x[k], x[k + 1], np.ones((k.size, 1))], axis=1)  # [s(k); s(k+1); 1]
        return rr @ Pm.T, rr @ Qm.T

    def loadings(k: np.ndarray) -> np.ndarray:
        # first-order noise loadings of r on [s(k); s(k+1)]: sum_j coef_j (alpha_j b_j + beta_j a_j)
        al, be = forms(k)
        return (al * coef) @ Qm[:, :10] + (be * coef) @ Pm[:, :10]

    chunk = 50_000
    if Q is None:
        Q = 0.0
        for lo in range(0, n_rows, chunk):
            k = np.arange(lo, min(lo + chunk, n_rows))
            al, be = forms(k)
            r = (al * be) @ coef
            Q += float(np.sum(weights[k] * r * r))
    stride = 1 if max_rows is None else max(1, -(-n_rows // int(max_rows)))
    sel = np.arange(0, n_rows, stride)
    sv = sv2 = sc2 = ws = 0.0
    for lo in range(0, sel.size, chunk):
        k = sel[lo : lo + chunk]
        G = loadings(k)
        w = weights[k]
        ws += float(np.sum(w))
        v = np.sum((G[:, :5] @ S) * G[:, :5], axis=1) + np.sum((G[:, 5:] @ S) * G[:, 5:], axis=1)
        sv += float(np.sum(w * v))
        sv2 += float(np.sum(w * w * v * v))
        k1 = k[k + 1 < n_rows]
        if k1.size:  # the pair (k, k+1) shares sample k+1
            G1 = loadings(k1 + 1)
            c = np.sum((G[: k1.size, 5:] @ S) * G1[:, :5], axis=1)
            sc2 += float(np.sum(c * c * weights[k1] * weights[k1 + 1]))
    # the plug-in loadings carry the noise's own share: scale them to the exact mean b per
    # row; the sums over every stride-th row stand for the sums over all rows
    kk = ws * b / sv if sv > 0 else 1.0
    total = float(np.sum(weights))
    mean = total - fit_correction
    var = (2.0 * sv2 + 4.0 * sc2) * kk * kk / (b * b) * (total / ws if ws > 0 else 1.0)
    Qs = Q / b
    nu = 2.0 * mean * mean / var if var > 0 else float("nan")
    return {"Q": Qs, "mean": mean, "var": var, "scale": Qs / mean if mean > 0 else float("nan"),
            "dof": nu, "p_value": _two_sided_scaled_chi2(Qs, mean, var), "rows": int(K)}


#: Rows on which identify() evaluates the residual null's moments (every s-th row beyond).
NULL_ROWS = 8192


def equation_statistics(est, eq: int, theta: np.ndarray, Sigma: np.ndarray, sig: np.ndarray,
                        H: np.ndarray, J: np.ndarray) -> dict[str, float]:  # fmt: skip
    """:func:`residual_statistics` of an estimator's equation, ``Q`` from its Gram matrix."""
    e = est._eq1 if eq == 1 else est._eq2
    t = np.append(np.asarray(theta, dtype=float), -1.0)
    C = -2.0 * e.Omega - est._prior_scale() * e._Rp  # the rows' (weighted) Gram matrix
    return residual_statistics(sig, theta, eq, Sigma=Sigma, noise_cov=est.noise_cov,
                               T_s=est.T_s, pole_pitch=est.pole_pitch, form=est.form,
                               forgetting=est.forgetting,
                               fit_correction=_fit_correction(H, J, theta, Sigma),
                               Q=float(t @ C @ t), max_rows=NULL_ROWS)  # fmt: skip


def _residual_check(eq: int, st: dict, scale_given: bool) -> Check:
    name = f"residual_eq{eq}"
    lo, hi = _scale_interval(st, 0.999)
    exp = (f"noise scale 1 (99.9% range [{lo:.3g}, {hi:.3g}] for {st['rows']} rows, "
           "lag-aware)")  # fmt: skip
    c, p = st["scale"], st["p_value"]
    if not math.isfinite(c):
        return Check(name, "skipped", None, exp, None, "too few rows")
    if scale_given:  # the scale was estimated: report it, the test is void
        return _ok(name, c, exp, p, f"noise scale estimated from the record: {c:.3g}")
    sev = _severity(p, c)
    if sev == "ok":
        return _ok(name, c, exp, p)
    what = "larger" if c > 1 else "smaller"
    chans = ("i_d, i_q (their differences over T_s), u_d and the position"
             if eq == 1 else "i_q, i_d, u_q and the position")  # fmt: skip
    msg = (f"voltage equation {eq}: the residuals at its MAP are {c:.3g} times the variance "
           f"the noise covariance predicts (p = {p:.2g}, lag-aware null; expected {lo:.3g}-"
           f"{hi:.3g}): the noise is {what} than modelled. Likely cause: the noise "
           f"covariance of {chans} is off by this factor or given in the wrong units "
           f"(A vs mA, mm vs m), a channel is in another unit than the noise model, or T_s "
           "is wrong; pass the right noise covariance, or let the scale be estimated "
           "(noise_scale='estimate', --estimate-noise-scale)")  # fmt: skip
    return Check(name, sev, c, exp, p, msg)


def _scale_interval(st: dict, level: float) -> tuple[float, float]:
    """Central interval of ``Q / E Q`` under the null (scaled chi-square)."""
    nu = st["dof"]
    if not (nu > 0):
        return float("nan"), float("nan")
    a = 0.5 * (1.0 - level)
    return float(special.chdtri(nu, 1.0 - a) / nu), float(special.chdtri(nu, a) / nu)


def _equations_agree(la) -> Check:
    exp = "the two equations' [L_d, L_q, R] agree (chi^2_3, p >= 1e-3)"
    Hb = np.zeros((7, 7))
    Hb[:3, :3], Hb[3:, 3:] = la.H_1, la.H_2
    try:
        Hi = np.linalg.inv(Hb)
    except np.linalg.LinAlgError:
        return Check("equations_agree", "skipped", None, exp, None, "singular precision")
    W = Hi @ (la.J + la.J_floor) @ Hi.T
    D = np.zeros((3, 7))
    D[:, :3] = np.eye(3)
    D[:, 3:6] = -np.eye(3)
    delta = la.theta_1 - la.theta_2[:3]
    C = D @ W @ D.T
    C = 0.5 * (C + C.T)
    try:
        stat = float(delta @ np.linalg.solve(C, delta))
    except np.linalg.LinAlgError:
        return Check("equations_agree", "skipped", None, exp, None, "singular covariance")
    if not math.isfinite(stat) or stat < 0:
        return Check("equations_agree", "skipped", None, exp, None, "covariance not definite")
    p = float(special.chdtrc(3, stat))
    sev = _severity(p)
    if sev == "ok":
        return _ok("equations_agree", stat, exp, p)
    ratio = la.theta_1 / la.theta_2[:3]
    parts = [f"{n} {a:.4g} vs {b:.4g} (ratio {r:.3g})" for n, a, b, r in
             zip(THETA_NAMES[:3], la.theta_1, la.theta_2[:3], ratio, strict=True)]  # fmt: skip
    big = [n for n, r in zip(("L_q", "L_d"), (ratio[1], 1 / ratio[0]), strict=True)
           if abs(math.log(abs(r))) > math.log(10) if r != 0]  # fmt: skip
    cause = ("the speed terms are scaled by the position's unit: the position and the pole "
             "pitch are in different units (e.g. position in m, pole pitch in mm), or the "
             "pole pitch is wrong" if big else
             "the model does not fit (a wrong pole pitch or T_s, a channel in the wrong "
             "unit, or a record too short or noisy for the large-sample intervals)")  # fmt: skip
    msg = (f"the two voltage equations disagree on [L_d, L_q, R] (chi^2_3 = {stat:.4g}, "
           f"p = {p:.2g}): " + ", ".join(parts) + f"; likely cause: {cause}")
    return Check("equations_agree", sev, stat, exp, p, msg)


def _physical_range(post) -> Check:
    exp = "L_d, L_q, R, Psi_PM > 0 (no parameter below 0 by more than 3.09 sd: p >= 1e-3)"
    mean, sd = post.mean, post.std
    z = mean / sd
    worst = float(np.min(z))
    p = float(special.ndtr(-worst)) if worst < 0 else 1.0  # one-sided: data say negative
    neg = [f"{n} = {v:.4g} ({-zz:.3g} sd below 0)" for n, v, zz in
           zip(THETA_NAMES, mean, z, strict=True) if not v > 0]  # fmt: skip
    if worst >= special.ndtri(P_NOTE):
        msg = "" if not neg else (f"the MAP has {', '.join(neg)}, within its noise of the "
                                  "physical range (see large_sample)")  # fmt: skip
        return _ok("physical_range", worst, exp, p, msg)
    msg = (f"the MAP has {', '.join(neg)}, outside the physical range (all four are positive "
           "in a motor) by more than its noise allows; likely cause: a sign convention (a "
           "current, voltage or the position with the opposite sign, e.g. the position "
           "counted against the direction of the d-q frame), or a channel in the wrong "
           "unit")  # fmt: skip
    return Check("physical_range", "note", worst, exp, p, msg)


def _large_sample(result, rows: int) -> Check:
    lim = LARGE_SAMPLE_WIDTH
    exp = (f"profile 95% interval at most {lim:g} x as wide as the normal (sandwich) one "
           "for every parameter")  # fmt: skip
    post = result.posterior
    slo, shi = post.interval(0.95)
    slo = np.maximum(slo, 0.0)
    try:
        plo, phi = result.intervals(0.95)
    except (ValueError, np.linalg.LinAlgError):
        return Check("large_sample", "skipped", None, exp, None, "no profile interval")
    ratio = (phi - plo) / np.maximum(shi - slo, np.finfo(float).tiny)
    worst = float(np.max(ratio))
    if worst <= lim:
        return _ok("large_sample", worst, exp)
    bad = []
    for n, r, lo, hi in zip(THETA_NAMES, ratio, plo, phi, strict=True):
        if r > lim:
            bad.append(f"{n} [{lo:.3g}, {'unbounded' if not math.isfinite(hi) else f'{hi:.3g}'}]"
                       + ("" if not math.isfinite(r) else f", {r:.3g} x the normal width"))
    msg = (f"the record informs the parameters weakly ({rows} rows): the objective is far from "
           "quadratic, so the normal (sandwich) intervals are too narrow here (on records of a "
           "few voltage steps they covered 0.2-0.7 on the inductances); the intervals safe on "
           "short records are " + "; ".join(bad) + " (interval95_profile, "
           "IdentificationResult.intervals()); a longer, less noisy or more strongly "
           "excited record narrows them")  # fmt: skip
    return Check("large_sample", "note", worst, exp, None, msg)


def _time_scale(mean: np.ndarray, T_s: float) -> Check:
    exp = "L/R in [1 us, 0.5 s] and T_s in [10 ns, 10 ms] (real drives)"
    L_d, L_q, R = mean[0], mean[1], mean[2]
    probs = []
    if not 1e-8 <= T_s <= 1e-2:
        probs.append(f"T_s = {T_s:.3g} s")
    if L_d > 0 and L_q > 0 and R > 0:
        for n, tau in (("L_d/R", L_d / R), ("L_q/R", L_q / R)):
            if not 1e-6 <= tau <= 0.5:
                probs.append(f"{n} = {tau:.3g} s")
        measured = max(L_d / R, L_q / R)
    else:
        measured = None
    if not probs:
        return _ok("time_scale", measured, exp)
    msg = (f"the time scale is not that of a motor drive ({', '.join(probs)}); time scales "
           "out of the voltage equations, so the fit looks good while the inductances are "
           "off by the factor of T_s; likely cause: T_s (or the t column it came from) in ms "
           "or us instead of s")  # fmt: skip
    return Check("time_scale", "note", measured, exp, None, msg)


def _prior_distance(prior, data_post) -> Check:
    exp = "prior and data compatible (chi^2_4, p >= 1e-3)"
    if prior is None:
        return Check("prior_distance", "skipped", None, exp, None, "flat prior")
    if data_post is None:
        return Check("prior_distance", "skipped", None, exp, None,
                     "the data alone do not give a posterior to compare with")  # fmt: skip
    d = prior.mean - data_post.mean
    C = prior.cov + data_post.cov
    try:
        stat = float(d @ np.linalg.solve(C, d))
    except np.linalg.LinAlgError:
        return Check("prior_distance", "skipped", None, exp, None, "singular covariance")
    p = float(special.chdtrc(4, stat))
    ratio = prior.mean / np.where(data_post.mean != 0, data_post.mean, np.nan)
    units = (np.all(np.abs(np.log10(np.abs(ratio[:2]))) - 6 < 0.5)
             and np.all(np.abs(np.log10(np.abs(ratio[2:])) - 3) < 0.5))  # fmt: skip
    vague = np.all(np.sqrt(np.diag(prior.cov)) > 10 * np.abs(data_post.mean))
    if p >= P_NOTE and not (units and vague):
        return _ok("prior_distance", stat, exp, p)
    parts = [f"{n} {a:.4g} vs {b:.4g}" for n, a, b in
             zip(THETA_NAMES, prior.mean, data_post.mean, strict=True)]  # fmt: skip
    if units:
        cause = ("the prior's mean is about 1e6 (inductances) and 1e3 (R, Psi_PM) times the "
                 "data's answer: the prior is in uH, mOhm, mWb instead of SI (H, Ohm, Wb), "
                 "and its variances too, which makes it so vague it has no effect")
    else:
        cause = ("the prior is centred elsewhere than the data say (another motor, a wrong "
                 "unit of one parameter), or too narrow")
    msg = (f"the prior and the data's answer are far apart (chi^2_4 = {stat:.4g}, p = "
           f"{p:.2g}; prior mean vs data MAP: " + ", ".join(parts) + f"); likely cause: {cause}")
    # a note, never a refusal: the prior is the user's choice, not the record's, and the
    # distance rests on the data's normal approximation, too narrow on weak records (a
    # clean 1,000-sample record at the eq. 7.25 noise gave p = 1.6e-8 with Tab. 7.1's prior)
    return Check("prior_distance", "note", stat, exp, p, msg)


def check_identification(result, sig: np.ndarray, *, prior=None, scale_estimated: bool = False,
                         lag_aware=None) -> list[Check]:  # fmt: skip
    """Check an identification against its noise model (once, after the record).

    Parameters
    ----------
    result : IdentificationResult
        From :func:`~bingham_bayes.pmlsm.identify.identify`.
    sig : numpy.ndarray, shape (N, 5)
        The identified samples.
    prior : Normal, optional
        The prior used (for ``prior_distance``).
    scale_estimated : bool, optional
        Whether the noise scale was estimated from the record (the residual checks then
        report the scale and do not fail).
    lag_aware : LagAware, optional
        The sandwich pieces behind ``result`` (default the estimator's).

    Returns
    -------
    list of Check
        ``residual_eq1``, ``residual_eq2``, ``equations_agree``, ``physical_range``,
        ``large_sample``, ``time_scale``, ``prior_distance``.
    """
    est = result.estimator
    la = est.lag_aware if lag_aware is None else lag_aware
    out = []
    for eq, th, S, H, Jj in ((1, la.theta_1, result.Sigma_1, la.H_1, la.J[:3, :3]),
                             (2, la.theta_2, result.Sigma_2, la.H_2, la.J[3:, 3:])):  # fmt: skip
        st = equation_statistics(est, eq, th, S, sig, H, Jj)
        out.append(_residual_check(eq, st, scale_estimated))
    out.append(_equations_agree(la))
    out.append(_physical_range(result.posterior))
    out.append(_large_sample(result, est.n_rows))
    out.append(_time_scale(result.posterior.mean, est.T_s))
    data_post = None
    if prior is not None:
        from .sandwich import online_posterior

        try:
            data_post = online_posterior(la, None)
        except ValueError:
            data_post = None
    out.append(_prior_distance(prior, data_post))
    return out


def _fit_correction(H: np.ndarray, J: np.ndarray, theta: np.ndarray, Sigma: np.ndarray) -> float:
    """``tr(H^-1 J)`` in units of ``Q`` (both are of ``f = -Q/2``): the MAP's expected drop."""
    try:
        return float(np.trace(np.linalg.solve(H, J)))
    except np.linalg.LinAlgError:
        return 0.0


def check_validation(mse: float, noise_cov: np.ndarray, *, samples: int, band=None) -> Check:
    r"""Check the validation MSE (eq. 7.30) against the range the noise model allows.

    Parameters
    ----------
    mse : float or None
        Validation MSE of the MAP [A^2] (``None``: not validated, the check is skipped).
    noise_cov : numpy.ndarray, shape (5, 5)
        Noise covariance of one sample.
    samples : int
        Validation samples scored.
    band : ValidationBand
        The range (:func:`~bingham_bayes.pmlsm.validate.validation_band`: the noise
        floor's spread plus the most the MAP's error can add); ``None`` skips the check.

    Returns
    -------
    Check
        ``validation``: a note outside the band's ``note`` range, an error outside its
        ``error`` range; ``measured`` is the MSE over the floor
        :math:`\sigma_{i_d}^2 + \sigma_{i_q}^2` (of the band's noise covariance: times
        the estimated noise scale where it was estimated).
    """
    S = np.asarray(noise_cov, dtype=float)
    floor = float(S[0, 0] + S[1, 1]) if band is None else band.floor
    if mse is None or not math.isfinite(mse) or floor <= 0 or band is None:
        exp = f"MSE near the current noise floor {floor:.4g} A^2"
        why = "not validated" if band is not None or mse is None else "no validation band"
        return Check("validation", "skipped", None, exp, None, why)
    lo, hi = (x / floor for x in band.note)
    top = "no upper end (the record does not bound every parameter)" if not math.isfinite(
        hi) else f"{hi:.3g}"  # fmt: skip
    exp = (f"MSE in [{lo:.3g}, {top}] x the current noise floor {floor:.4g} A^2 (its "
           f"spread, and the most the MAP's error adds within its short-record-safe "
           f"intervals; level {P_NOTE:g})")  # fmt: skip
    r = mse / floor
    if band.note[0] <= mse <= band.note[1]:
        return _ok("validation", r, exp)
    if mse > band.note[1]:
        what = (f"the currents simulated with the MAP miss the held-out currents by {r:.3g} "
                f"times the current noise ({mse:.4g} A^2 on {samples} samples), more than "
                f"the noise and the MAP's error allow ({hi:.3g} times)")  # fmt: skip
        cause = ("the model does not fit the held-out data: wrong parameters (T_s, pole "
                 "pitch or a channel in the wrong unit), a current noise covariance too small, "
                 "or a motor that changed between the two parts of the record")
    else:
        what = (f"the held-out currents are fitted {1 / r:.3g} times better than the current "
                f"noise allows ({mse:.4g} A^2 against a floor of {band.floor_mean:.4g} +- "
                f"{band.floor_sd:.2g})")  # fmt: skip
        cause = "the current noise covariance is too large (or the currents in a smaller unit)"
    msg = f"validation: {what}; likely cause: {cause}"
    sev = "note" if band.error[0] <= mse <= band.error[1] else "error"
    return Check("validation", sev, r, exp, None, msg)


# the public names are this module's (documentation, reprs, doctests)
for _obj in (Check, InconsistentRecordError, raise_if_gross, check_signals):
    _obj.__module__ = __name__
del _obj
