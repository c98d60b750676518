r"""Identify a PM(L)SM from a whole record: :func:`identify` and its result.

``bingham_bayes.pmlsm.identify`` is this module and, called, the function
:func:`identify`. It runs the streaming :class:`~bingham_bayes.pmlsm.estimator.PMLSMRGTLS`
(thesis Algorithm 6, corrected, with lag-aware posteriors) over the record in chunks and
returns

- ``posterior``: the **online** result, the posterior the estimator reports after the
  last sample (the product of the two equations' lag-aware surrogates and the prior;
  :mod:`~bingham_bayes.pmlsm.sandwich`);
- ``joint``: the **joint** posterior (both equations with their cross-covariance), or
  ``None`` with the reason in ``joint_error`` when it cannot be formed;
- ``laplace``: Algorithm 6 as printed, for reference (its intervals are several times
  too wide);
- the trajectory of the online and joint posteriors every ``record_every`` samples.

The intervals' calibration (coverage, sd / actual error at 1/1000 to 1 of the thesis's
noise) is tabulated in :mod:`~bingham_bayes.pmlsm.sandwich`. The streaming estimator,
the posteriors and the plots live in :mod:`.estimator`, :mod:`.sandwich` and
:mod:`.plots`; their public names are re-exported here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from .. import _callable_module
from ..distributions.normal import Normal
from . import checks as ck
from . import noise_scale as ns
from . import sandwich
from .estimator import BACKENDS, PMLSMRGTLS, Trajectory, _record_every
from .model import CHANNELS, MeasurementRecord, PMLSMParams
from .plots import plot_surrogates, plot_trajectory
from .synthesis import THETA_NAMES, record_covariances

__all__ = [
    "identify",
    "IdentificationResult",
    "summarize",
    "table_7_1_prior",
    "PMLSMRGTLS",
    "Trajectory",
    "BACKENDS",
    "plot_trajectory",
    "plot_surrogates",
]


def table_7_1_prior(params: PMLSMParams | None = None) -> Normal:
    r"""Prior of eq. (7.26): ``N(1.5 theta, diag(1e-8, 1e-8, 1e-2, 1e-4))`` (SI units).

    Parameters
    ----------
    params : PMLSMParams, optional
        Motor whose :math:`\bar\theta` centres the prior; default Tab. 7.1.

    Returns
    -------
    Normal
        Over ``[L_d, L_q, R, Psi_PM]`` (H, H, Ohm, Wb), Lebesgue measure on R^4. The
        thesis centres it at 1.5 times the truth on purpose: a misplaced prior.

    Examples
    --------
    >>> from bingham_bayes import pmlsm
    >>> prior = pmlsm.table_7_1_prior()
    >>> prior.mean / pmlsm.PMLSMParams.table_7_1().theta
    array([1.5, 1.5, 1.5, 1.5])
    >>> prior.std  # H, H, Ohm, Wb
    array([0.0001, 0.0001, 0.1   , 0.01  ])
    """
    p = PMLSMParams.table_7_1() if params is None else params
    return Normal(1.5 * p.theta, np.diag([1e-8, 1e-8, 1e-2, 1e-4]))


@dataclass(frozen=True)
class IdentificationResult:
    """Outcome of :func:`identify`.

    Attributes
    ----------
    posterior : Normal
        Online posterior after the last sample (:attr:`PMLSMRGTLS.posterior`), over
        ``[L_d, L_q, R, Psi_PM]`` in SI units, Lebesgue measure on R^4.
    joint : Normal or None
        Joint posterior (:attr:`PMLSMRGTLS.joint_posterior`); ``None`` if not asked for
        or if it could not be formed.
    joint_error : str or None
        Why the joint posterior could not be formed (``None`` if it was, or was not
        asked for).
    laplace : Normal or None
        Algorithm 6 as printed (:attr:`PMLSMRGTLS.laplace_posterior`), for reference.
    surrogates : tuple
        ``(q_1, q_2)`` lag-aware surrogate likelihoods (``q_1`` over ``[L_d, L_q, R]``;
        ``None`` where undefined).
    trajectory : Trajectory
        Records every ``record_every`` samples (and after the last).
    estimator : PMLSMRGTLS
        The estimator after the record (can continue streaming).
    Sigma_1, Sigma_2 : numpy.ndarray
        The synthesized-measurement covariances used.
    n_skipped : int
        Non-finite samples skipped.
    checks : tuple of Check
        The record checked against its noise model and units
        (:mod:`~bingham_bayes.pmlsm.checks`); empty with ``checks=False``.
    noise_scale : dict or None
        With ``noise_scale="estimate"``: per equation (``"eq1"``, ``"eq2"``) the
        estimated factor on the noise covariance (``scale``), its 95% ``interval`` and
        degrees of freedom ``dof``; ``None`` otherwise.
    lag_aware : LagAware or None
        The sandwich pieces behind ``posterior`` (rescaled with an estimated noise
        scale); used by :meth:`intervals`.

    Examples
    --------
    Identify a 75 ms Tab. 7.1 record (1/1000 of the eq. (7.25) noise, flat prior) and
    read the result; Algorithm 6 as printed (``laplace``) reports intervals several
    times too wide:

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(1500, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=1e-3 * pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> res = pmlsm.identify(rec, backend="numpy", record_every=0)
    >>> np.round(res.posterior.mean / p.theta, 3)  # online MAP / truth
    array([0.999, 1.008, 1.   , 0.993])
    >>> res.joint_error is None, np.round(res.joint.mean / p.theta, 3)
    (True, array([0.998, 1.008, 1.   , 0.993]))
    >>> np.round(res.laplace.std / res.posterior.std, 1)
    array([ 4.8,  7.7, 24.4, 14. ])
    >>> R = res.summary()["R"]  # SI units: Ohm
    >>> lo, hi = R["interval95"]
    >>> f"R = {R['map'] * 1e3:.2f} mOhm, 95% interval [{lo * 1e3:.2f}, {hi * 1e3:.2f}]"
    'R = 379.91 mOhm, 95% interval [379.51, 380.31]'
    >>> res.Sigma_1.shape, res.Sigma_2.shape, res.n_skipped, res.estimator.n_samples
    ((4, 4), (5, 5), 0, 1500)
    """

    posterior: Normal
    joint: Normal | None
    joint_error: str | None
    laplace: Normal | None
    surrogates: tuple[Normal | None, Normal | None]
    trajectory: Trajectory
    estimator: PMLSMRGTLS
    Sigma_1: np.ndarray
    Sigma_2: np.ndarray
    n_skipped: int
    checks: tuple = ()
    noise_scale: dict | None = None
    lag_aware: Any = None
    # profile intervals already found, by (confidence, samples streamed): the record's
    # checks and the command line ask for the same ones (shared by dataclasses.replace)
    _profile_memo: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)

    def intervals(self, confidence: float = 0.95, *,
                  method: Literal["profile", "sandwich"] = "profile"):  # fmt: skip
        """Per-parameter intervals: short-record safe (``"profile"``) or normal.

        Parameters
        ----------
        confidence : float, optional
            Level in (0, 1).
        method : {"profile", "sandwich"}, optional
            ``"profile"`` (default): the sandwich interval widened by the profile of
            each parameter's best equation and kept positive
            (:func:`~bingham_bayes.pmlsm.profile.profile_intervals`; the upper bound is
            ``inf`` where the record does not bound the parameter); ``"sandwich"``: the
            online posterior's normal interval.

        Returns
        -------
        low, high : numpy.ndarray, shape (4,)
        """
        if method == "sandwich":
            return self.posterior.interval(confidence)
        if method != "profile":
            raise ValueError(f"`method` must be 'profile' or 'sandwich'; got {method!r}")
        from .profile import profile_intervals

        try:
            key = (float(confidence), self.estimator.n_samples)
        except (TypeError, ValueError):  # not a number: profile_intervals says so
            return profile_intervals(self, confidence, lag_aware=self.lag_aware)
        if key not in self._profile_memo:
            self._profile_memo[key] = profile_intervals(self, confidence,
                                                        lag_aware=self.lag_aware)  # fmt: skip
        lo, hi = self._profile_memo[key]
        return lo.copy(), hi.copy()

    @property
    def notes(self) -> list[str]:
        """Plain-words messages of the failed checks (notes and allowed errors)."""
        return [c.message for c in self.checks if c.failed]

    def summary(self) -> dict[str, dict[str, Any]]:
        """Per-parameter ``map``, ``sd``, ``interval95`` (SI) of the online and joint posteriors.

        Returns
        -------
        dict
            ``{name: {"map": float, "sd": float, "interval95": [low, high]}}`` for
            ``L_d, L_q, R, Psi_PM``; with a joint posterior also ``"joint_map"``,
            ``"joint_sd"`` and ``"joint_interval95"``; and ``"interval95_profile"``
            (:meth:`intervals`; ``None`` for an unbounded end).
        """
        out = summarize(self.posterior, self.joint)
        lo, hi = self.intervals(0.95)
        for j, name in enumerate(THETA_NAMES):
            out[name]["interval95_profile"] = [
                float(v) if math.isfinite(v) else None for v in (lo[j], hi[j])]
        return out


def summarize(post: Normal, joint: Normal | None = None) -> dict[str, dict[str, Any]]:
    """Per-parameter ``map``, ``sd``, ``interval95`` of a posterior (and a joint one).

    Parameters
    ----------
    post : Normal
        Posterior over ``[L_d, L_q, R, Psi_PM]``.
    joint : Normal, optional
        A second posterior reported as ``joint_map``, ``joint_sd``, ``joint_interval95``.

    Returns
    -------
    dict
        ``{name: {"map", "sd", "interval95", ...}}`` in SI units.
    """
    lo, hi = post.interval(0.95)
    out = {}
    for j, name in enumerate(THETA_NAMES):
        out[name] = {"map": float(post.mean[j]), "sd": float(post.std[j]),
                     "interval95": [float(lo[j]), float(hi[j])]}  # fmt: skip
    if joint is not None:
        jlo, jhi = joint.interval(0.95)
        for j, name in enumerate(THETA_NAMES):
            out[name].update(joint_map=float(joint.mean[j]), joint_sd=float(joint.std[j]),
                             joint_interval95=[float(jlo[j]), float(jhi[j])])  # fmt: skip
    return out


def identify(
    data: MeasurementRecord | ArrayLike,
    *,
    T_s: float | None = None,
    pole_pitch: float | None = None,
    noise_cov: ArrayLike | None = None,
    prior: Normal | None | Literal["table_7_1"] = None,
    theta0: ArrayLike | None = None,
    form: Literal["midpoint", "euler"] = "midpoint",
    forgetting: float = 1.0,
    record_every: int = 100,
    backend: Literal["numba", "numpy"] = "numba",
    nonfinite: Literal["skip", "raise"] = "skip",
    joint: bool = True,
    chunk: int = 20_000,
    progress: Callable[[int], None] | None = None,
    checks: bool = True,
    allow_inconsistent: bool = False,
    noise_scale: Literal["given", "estimate"] = "given",
) -> IdentificationResult:
    r"""Run PMLSM-RGTLS over a whole record (streaming internally).

    Parameters
    ----------
    data : MeasurementRecord or array_like, shape (N, 5)
        Measured ``[i_d, i_q, u_d, u_q, l]``; an array may hold non-finite samples
        (see ``nonfinite``).
    T_s, pole_pitch : float, optional
        Default the record's (required for an array).
    noise_cov : array_like, shape (5, 5), optional
        Measurement noise covariance of a sample (default the record's); ``Sigma_1``,
        ``Sigma_2`` are moment-matched on the measured signals
        (:func:`~bingham_bayes.pmlsm.synthesis.synthesized_covariance`,
        ``signals="measured"``) and the sampling variance of the estimates is computed
        from it.
    prior : Normal, None or "table_7_1", optional
        Normal prior over ``[L_d, L_q, R, Psi_PM]``; default ``None``, a flat prior (the
        data alone: the setting in which the intervals are calibrated, see
        :mod:`.estimator`). ``"table_7_1"``: the thesis's eq. (7.26) for its Tab. 7.1
        motor (:func:`table_7_1_prior`), centred at 1.5 times that motor's parameters.
    theta0 : array_like, shape (4,), optional
        Starting point of both B-RGTLS recursions; default the prior mean, or zeros with
        a flat prior. The reported online and joint posteriors do not depend on it (the
        ``laplace`` reference, Algorithm 6 as printed, does).
    form : {"midpoint", "euler"}, optional
        Synthesized-measurement form.
    forgetting : float, optional
        :math:`\lambda \in (0, 1]` (see :mod:`.estimator` for what the intervals mean
        then).
    record_every : int, optional
        Trajectory record period in samples (0: only the end).
    backend : {"numba", "numpy"}, optional
        Compiled kernel or numpy reference.
    nonfinite : {"skip", "raise"}, optional
        Handling of non-finite samples (counted in ``n_skipped``).
    joint : bool, optional
        Also report the joint posterior (default; it costs nothing extra). If it
        cannot be formed the result says why in ``joint_error`` instead of raising.
    chunk : int, optional
        Samples per kernel call (between ``progress`` callbacks).
    progress : callable, optional
        Called with the number of samples done after every chunk.
    checks : bool, optional
        Check the record against its noise model and units (default): the raw samples
        before the work, the result after it, once per record
        (:mod:`~bingham_bayes.pmlsm.checks`); failed checks are in ``result.checks``
        and ``result.notes``.
    allow_inconsistent : bool, optional
        Return a result even when a check finds a gross inconsistency (p below 1e-6,
        a factor over 10 between measured and modelled noise, a pure-noise record);
        default ``False``: raise :class:`~bingham_bayes.pmlsm.checks.InconsistentRecordError`.
    noise_scale : {"given", "estimate"}, optional
        ``"given"`` (default): the noise covariance is taken as it is. ``"estimate"``:
        its scale is estimated per voltage equation from the residuals
        (:mod:`~bingham_bayes.pmlsm.noise_scale`) and the posteriors are re-formed with
        it (the MAPs barely change, the intervals widen or narrow); the estimate and its
        interval are in ``result.noise_scale``.

    Returns
    -------
    IdentificationResult
        Online and joint posteriors, surrogates, trajectory, estimator, covariances.

    Notes
    -----
    The intervals are large-sample (sandwich) intervals. On simulated Tab. 7.1 records
    (flat prior, 20,000 samples, 40 seeds) the online 95% intervals cover 0.93-0.97 with
    sd / rms error 0.94-1.16 at 1/1000 to 1/10 of the eq. (7.25) noise (0.75-0.93 at the
    full noise, where the errors are no longer Gaussian); see
    ``python -m papers.thesis calibration``. On short records they are too narrow (a few
    voltage steps of the thesis's input: they covered 0.2-0.7 on L_d and L_q at 300-1,000
    samples); :meth:`IdentificationResult.intervals` widens them by the profile of the
    objective and keeps them positive, and the ``large_sample`` check says when the
    normal ones are not to be used (``python benchmarks/bench_pmlsm_short.py``).

    The record is checked against its noise model and units once, after the record
    (:mod:`~bingham_bayes.pmlsm.checks`; the streaming kernel is untouched): the failed
    checks are in ``result.checks`` / ``result.notes``, a gross inconsistency raises
    :class:`~bingham_bayes.pmlsm.checks.InconsistentRecordError` (a ``ValueError``)
    unless ``allow_inconsistent=True``.

    Raises
    ------
    ValueError
        Before any work: for missing ``T_s`` / ``pole_pitch`` / ``noise_cov``,
        ``T_s <= 0``, an indefinite ``noise_cov`` (e.g. eq. 7.27), bad shapes or
        options, a non-finite sample with ``nonfinite="raise"``, a record too weakly
        excited for its noise (the message says which column and what to change), or
        grossly inconsistent with its noise model (:class:`InconsistentRecordError`,
        e.g. pure noise). After the record: if the online posterior cannot be formed (a
        flat prior and too few rows to inform every parameter), or for a gross
        inconsistency found then (unless ``allow_inconsistent=True``).

    Examples
    --------
    From a plain ``(N, 5)`` array of a Tab. 7.1 run (75 ms, 1/1000 of the eq. (7.25)
    noise) with one lost current sample, which is skipped:

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> S = 1e-3 * pmlsm.TABLE_7_1_NOISE_COV
    >>> u = pmlsm.prgs(1500, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> data = pmlsm.simulate(p, u, T_s=T_s, noise_cov=S, rng=1).signals()
    >>> data[700, 1] = np.nan
    >>> res = pmlsm.identify(data, T_s=T_s, pole_pitch=30.0, noise_cov=S, backend="numpy",
    ...                      record_every=0)
    >>> res.n_skipped
    1
    >>> post = res.posterior
    >>> np.round(post.mean / p.theta, 3), np.round(post.std / p.theta, 3)
    (array([1.004, 1.004, 1.   , 0.99 ]), array([0.009, 0.01 , 0.001, 0.013]))
    >>> lo, hi = post.interval(0.95)
    >>> bool(np.all((lo < p.theta) & (p.theta < hi)))
    True
    """
    if isinstance(data, MeasurementRecord):
        sig = data.signals()
        noise_cov = data.noise_cov if noise_cov is None else noise_cov
    else:
        try:
            sig = np.asarray(data, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"`data` must be a MeasurementRecord or a real (N, 5) array; got "
                f"{type(data).__name__}"
            ) from exc
    if noise_cov is None:
        raise ValueError("`noise_cov` is required (the data do not give it)")
    if noise_scale not in ("given", "estimate"):
        raise ValueError(f"`noise_scale` must be 'given' or 'estimate'; got {noise_scale!r}")
    if isinstance(prior, str):
        if prior != "table_7_1":
            raise ValueError(f"`prior` must be a Normal, None or 'table_7_1'; got {prior!r}")
        prior = table_7_1_prior()
    record_every = _record_every(record_every)
    if isinstance(chunk, bool) or not isinstance(chunk, (int, np.integer)) or chunk < 1:
        raise ValueError(f"`chunk` must be a positive int; got {chunk!r}")
    if nonfinite == "raise":  # fail before any work
        bad = ~np.isfinite(sig)
        if bad.any():
            k, c = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"`data` must be finite; sample {k}, channel {CHANNELS[c]!r} is "
                f"{sig[k, c]!r} (pass nonfinite='skip' to skip such samples)"
            )
    sc, T_s, pole_pitch, noise = record_covariances(
        noise_cov, data if isinstance(data, MeasurementRecord) else sig, T_s=T_s,
        pole_pitch=pole_pitch, form=form, sig=sig)
    found: list = []
    if checks:
        found = ck.check_signals(sig, noise, T_s=T_s, pole_pitch=pole_pitch,
                                 origin=getattr(data, "origin", None))  # fmt: skip
        ck.raise_if_gross(found, allow=allow_inconsistent)
    est = PMLSMRGTLS(sc.Sigma_1, sc.Sigma_2, noise_cov=noise, T_s=T_s, pole_pitch=pole_pitch,
                     prior=prior, theta0=theta0, form=form, forgetting=forgetting,
                     nonfinite=nonfinite, backend=backend)  # fmt: skip
    parts = []
    chunk = int(chunk)
    for start in range(0, sig.shape[0], chunk):
        parts.append(est._run(sig[start : start + chunk], record_every))
        if progress is not None:
            progress(min(start + chunk, sig.shape[0]))
    traj = Trajectory._concat(parts)
    if traj.index.size == 0 or traj.index[-1] != est.n_samples:
        last = Trajectory(*(np.asarray(v)[None] for v in est._record()))
        traj = Trajectory._concat([traj, last])
    try:
        post = est.posterior
    except ValueError as exc:
        raise ValueError(
            f"the online posterior cannot be formed after {est.n_rows} rows ({exc}): with a "
            "flat prior the record must inform every parameter; pass a proper `prior` or use "
            "a longer, more strongly excited record"
        ) from None
    la = est.lag_aware
    scales = None
    if noise_scale == "estimate":
        scales = {}
        for eq, th, S, H, Jj in ((1, la.theta_1, sc.Sigma_1, la.H_1, la.J[:3, :3]),
                                 (2, la.theta_2, sc.Sigma_2, la.H_2, la.J[3:, 3:])):  # fmt: skip
            st = ck.equation_statistics(est, eq, th, S, sig, H, Jj)
            c = st["scale"]
            if not (math.isfinite(c) and c > 0):
                raise ValueError(f"the noise scale of voltage equation {eq} cannot be "
                                 f"estimated from {st['rows']} rows")  # fmt: skip
            scales[f"eq{eq}"] = {"scale": c, "interval": list(ns.scale_interval(st)),
                                 "dof": st["dof"]}  # fmt: skip
        la = ns.rescaled_lag_aware(est, scales["eq1"]["scale"], scales["eq2"]["scale"])
        try:
            post = sandwich.online_posterior(la, prior)
        except ValueError as exc:
            raise ValueError(f"the online posterior cannot be formed with the estimated "
                             f"noise scale ({exc})") from None  # fmt: skip
    joint_post, joint_error = None, None
    if joint:
        try:
            joint_post = sandwich.joint_posterior(la, prior)
        except ValueError as exc:
            joint_error = f"the joint posterior could not be formed after {est.n_rows} rows: {exc}"
    surrogates = est.surrogates if scales is None else (la.surrogate(1), la.surrogate(2))
    result = IdentificationResult(
        posterior=post, joint=joint_post, joint_error=joint_error,
        laplace=est.laplace_posterior, surrogates=surrogates, trajectory=traj,
        estimator=est, Sigma_1=sc.Sigma_1, Sigma_2=sc.Sigma_2, n_skipped=est.n_skipped,
        noise_scale=scales, lag_aware=la,
    )  # fmt: skip
    if checks:
        found += ck.check_identification(result, sig, prior=prior, lag_aware=la,
                                         scale_estimated=scales is not None)  # fmt: skip
        result = dataclasses.replace(result, checks=tuple(found))
        ck.raise_if_gross(found, allow=allow_inconsistent)
    return result


# ``bingham_bayes.pmlsm.identify(...)`` calls :func:`identify` and stays this module.
_callable_module.make_callable(__name__, identify)
