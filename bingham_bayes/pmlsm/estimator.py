r"""PMLSM-RGTLS (thesis Algorithm 6, corrected): the streaming estimator of a PM(L)SM.

Two B-RGTLS (:class:`~bingham_bayes.recursive.BRGTLS`, Algorithm 5) run side by side on
the synthesized measurements of the two voltage equations (:mod:`.synthesis`):

- ``d_1 = [Di_d/T_s, -(pi/tau_s) i_q Dl/T_s, i_d, u_d]`` for ``[L_d, L_q, R]``,
- ``d_2 = [(pi/tau_s) i_d Dl/T_s, Di_q/T_s, i_q, (pi/tau_s) Dl/T_s, u_q]`` for all of
  ``theta = [L_d, L_q, R, Psi_PM]``,

each giving a surrogate likelihood of its parameters; the posterior is the product of
the two surrogates and the normal prior (eqs. 4.74-4.77), where :math:`q_1` says
nothing about :math:`\Psi_{PM}` (zero *precision* padding, not the zero covariance of
eq. 4.73).

Corrections to Algorithm 6 as printed (the thesis has typos there): line 1 initialises
:math:`\hat\theta_{12}` with the prior mean without its last entry; lines 8/16 evaluate
the synthesized rows from the *measured* signals; lines 14/22 are the Laplace precision
of Lemma 4 (not eqs. 4.53/4.63, which are noise covariances); the recursions of the two
B-RGTLS are those of :class:`~bingham_bayes.recursive.BRGTLS` (its notes list the typos
of Algorithm 5 fixed there).

What is reported
----------------
Algorithm 6 takes the Laplace precision of each equation as the surrogate's precision,
as if the rows were independent. They are not (consecutive rows share a sample, the
residual noise is a differenced current noise), and its intervals are 2-6 times too
wide on the inductances and 20-30 times on ``R``. Its estimate is also the one-step
inverse-iteration iterate, which depends on the path: chaotic in the first samples, it
keeps a memory of them, so that a relative change of 1e-13 of the record (a CSV round
trip) moved it by up to 2% (10,001 samples at the eq. 7.25 noise) and 7% (20,000).
This estimator therefore reports, at every sample and after any block:

- :attr:`PMLSMRGTLS.posterior` (**online**): the product of the two *lag-aware*
  surrogates -- centred at the exact B-GTLS MAP of each equation given the accumulated
  information (a function of sums over the data, hence continuous in it), with the
  sampling (sandwich) covariance :math:`H_j^{-1} J_{jj} H_j^{-1}` -- and the prior;
- :attr:`PMLSMRGTLS.joint_posterior` (**joint**): the same two estimates combined with
  their full covariance, including the cross-covariance of the equations;
- :attr:`PMLSMRGTLS.laplace_posterior`: Algorithm 6 as printed (for reference only).

The score covariance :math:`J` is streamed exactly in :math:`O(1)` memory by the delta
method (:mod:`.sandwich`, with the measured calibration: sd / rms error 0.93-1.2 at
1/1000 to 1 of the eq. 7.25 noise). The state adds two 25 x 25 matrices; the compiled
kernel absorbs a sample in about 0.7 us with these statistics and forms the two
posteriors in about 8 us, i.e. 0.9 us per sample when they are recorded every 50
samples; a whole ``bingham-bayes pmlsm identify --no-plots --no-validate`` run of the
thesis's 303,173 samples takes 0.53 s (1.75 us per sample, start-up included), of 3,000
samples 0.21 s (``benchmarks/bench_pmlsm.py``, one shared core, the kernel compiled
ahead of time).

Forgetting
----------
With :math:`\lambda < 1` every row's weight decays by :math:`\lambda` per row, in the
Gram matrices and in the score covariance alike (:math:`M \leftarrow \lambda^2 M + F N
F^T`); the intervals are then the sampling sd of the exponentially weighted estimate at
a constant truth. Measured (flat prior, 20,000-sample Tab. 7.1 records at 1/10 of eq.
7.25's noise, the posterior after the last sample, 40 seeds; sd / rms error and 95%
coverage for ``[L_d, L_q, R, Psi_PM]``, online posterior; the joint agrees to 0.05):

=================  ==========================  ==========================
:math:`\lambda`    sd / rms error              coverage
=================  ==========================  ==========================
1                  0.83, 1.08, 1.07, 1.19      0.90, 1.00, 0.95, 0.95
0.9999             0.79, 1.11, 1.11, 1.07      0.90, 0.95, 0.98, 0.95
0.999              0.83, 0.59, 1.07, 1.22      0.90, 0.88, 0.98, 0.95
=================  ==========================  ==========================

(:math:`\lambda = 0.999` keeps an effective window of 1,000 rows: rms errors 11%, 28%,
0.4%, 14%, where the Gaussian approximation starts to fail on ``L_q``.) After a change
of the parameters the estimate lags (a bias the interval does not contain) until the old
rows have decayed.

Streaming and batch
-------------------
:class:`PMLSMRGTLS` takes one measurement sample ``[i_d, i_q, u_d, u_q, l]`` at a time
(it keeps the previous one to form a row), or blocks;
:func:`~bingham_bayes.pmlsm.identify.identify` runs it over a whole record. Two
interchangeable backends: ``"numpy"`` (the reference: two
:class:`~bingham_bayes.recursive.BRGTLS` objects and :mod:`.sandwich`) and ``"numba"``
(:mod:`._kernel`, the same arithmetic compiled and imported on first use -- ahead of time
into an extension module where it can be built, :mod:`._kernel_aot`, else by numba's
jit; the tests check the numpy and compiled backends agree to round-off, and the two
compiled forms bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from .. import _validate
from ..distributions.normal import Normal, fuse
from ..recursive import BRGTLS
from . import sandwich as sw
from ._state import check_eq_state, state_array, state_bool, state_count
from .model import CHANNELS, MeasurementRecord, as_noise_cov
from .synthesis import EQ1_PARAMS, FORMS, record_covariances
from .synthesis import positive_number as _positive

__all__ = ["PMLSMRGTLS", "Trajectory", "BACKENDS", "STATE_FORMAT"]

#: Backends of the per-sample loop.
BACKENDS: tuple[str, ...] = ("numba", "numpy")
#: Version of :meth:`PMLSMRGTLS.state_dict` (2: delta-method accumulators).
STATE_FORMAT = 2
_PD_PIVOT_TOL = 1e-12  # Algorithm 6's Laplace surrogates (laplace_posterior only)
_TRAJ_FIELDS = ("index", "mean", "sd", "theta_1", "sd_1", "theta_2", "sd_2", "joint_mean",
                "joint_sd")  # fmt: skip
_TRAJ_WIDTH = {"index": None, "theta_1": 3, "sd_1": 3}


@dataclass(frozen=True)
class Trajectory:
    """Online and joint posteriors and the surrogates, recorded every ``record_every`` samples.

    Attributes
    ----------
    index : numpy.ndarray, shape (K,)
        Number of samples absorbed (finite or skipped) at each record.
    mean, sd : numpy.ndarray, shape (K, 4)
        Online posterior (:attr:`PMLSMRGTLS.posterior`) mean (= MAP) and standard
        deviation of ``[L_d, L_q, R, Psi_PM]``; NaN where nothing informs it yet.
    theta_1, sd_1 : numpy.ndarray, shape (K, 3)
        Lag-aware surrogate of equation 1 (``[L_d, L_q, R]``): exact B-GTLS MAP and
        sandwich sd (NaN while undefined).
    theta_2, sd_2 : numpy.ndarray, shape (K, 4)
        Lag-aware surrogate of equation 2.
    joint_mean, joint_sd : numpy.ndarray, shape (K, 4)
        Joint posterior (:attr:`PMLSMRGTLS.joint_posterior`); NaN while undefined.

    Examples
    --------
    The online posterior every 500 samples of a 75 ms Tab. 7.1 record (1/1000 of the
    eq. (7.25) noise), relative to the truth. The MAP settles as the voltage steps add
    information; on the first step alone the sd is no measure of the error (``L_q`` at
    0.056 of its value with an sd of 0.057): on records this short the intervals are
    too narrow (see :func:`~bingham_bayes.pmlsm.identify.identify`):

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(1500, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=1e-3 * pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> est = pmlsm.PMLSMRGTLS.from_noise_cov(rec.noise_cov, rec, theta0=np.zeros(4),
    ...                                       backend="numpy")
    >>> tr = est.run(rec.signals(), record_every=500)
    >>> tr.index, tr.mean.shape, tr.theta_1.shape
    (array([ 500, 1000, 1500]), (3, 4), (3, 3))
    >>> np.round(tr.mean / p.theta, 3)  # L_d, L_q, R, Psi_PM
    array([[0.198, 0.056, 1.077, 0.057],
           [0.962, 0.948, 1.001, 1.009],
           [0.999, 1.008, 1.   , 0.993]])
    >>> np.round(tr.sd / p.theta, 3)
    array([[0.028, 0.057, 0.009, 0.865],
           [0.019, 0.081, 0.001, 0.066],
           [0.008, 0.01 , 0.001, 0.013]])
    """

    index: np.ndarray
    mean: np.ndarray
    sd: np.ndarray
    theta_1: np.ndarray
    sd_1: np.ndarray
    theta_2: np.ndarray
    sd_2: np.ndarray
    joint_mean: np.ndarray
    joint_sd: np.ndarray

    @staticmethod
    def _concat(parts: list[Trajectory]) -> Trajectory:
        if not parts:
            out = {n: np.zeros((0, _TRAJ_WIDTH.get(n, 4))) for n in _TRAJ_FIELDS if n != "index"}
            return Trajectory(index=np.zeros(0, dtype=np.int64), **out)
        return Trajectory(**{n: np.concatenate([getattr(p, n) for p in parts])
                             for n in _TRAJ_FIELDS})  # fmt: skip


class PMLSMRGTLS:
    r"""Streaming PMLSM-RGTLS (Algorithm 6, corrected, with lag-aware posteriors).

    Follows the protocol of :class:`~bingham_bayes.recursive.RecursiveEstimator`
    (``update``, ``update_many``, ``estimate``, ``posterior``, ``state_dict``,
    ``from_state_dict``) with one *measurement sample* per update instead of a data row.
    See the module notes for what :attr:`posterior` and :attr:`joint_posterior` are and
    how far their intervals can be trusted.

    Parameters
    ----------
    Sigma_1 : array_like, shape (4, 4)
        Noise covariance of a ``d_1`` row (e.g.
        :func:`~bingham_bayes.pmlsm.synthesis.synthesized_covariance`; see
        :meth:`from_noise_cov`).
    Sigma_2 : array_like, shape (5, 5)
        Noise covariance of a ``d_2`` row.
    noise_cov : array_like, shape (5, 5)
        Noise covariance of one measurement sample ``[i_d, i_q, u_d, u_q, l]`` (eq.
        7.25), positive semi-definite: the sampling variance of the estimates is
        computed from it.
    T_s : float
        Sampling period [s], positive.
    pole_pitch : float
        Pole pitch in the unit of the position samples (mm, or ``pi / p_p`` rad).
    prior : Normal, optional
        Normal prior over ``[L_d, L_q, R, Psi_PM]`` (eq. 7.26:
        :func:`~bingham_bayes.pmlsm.identify.table_7_1_prior`); fused at every sample,
        never forgotten. ``None``: the surrogates alone (a flat prior).
    theta0 : array_like, shape (4,), optional
        Starting point of both B-RGTLS recursions (Alg. 6 lines 1-2); default the prior
        mean, or zeros without a prior. The reported online and joint posteriors do not
        depend on it (the ``laplace_posterior`` of Algorithm 6 as printed does).
    form : {"midpoint", "euler"}, optional
        Synthesized-measurement form (:func:`~bingham_bayes.pmlsm.synthesis.synthesize`).
    forgetting : float, optional
        :math:`\lambda \in (0, 1]` of both B-RGTLS and of the score covariance.
    forget_prior : bool, optional
        Forget the B-RGTLS initial information ``P0^-1`` with the data (the thesis) --
        see :class:`~bingham_bayes.recursive.BRGTLS`. The normal ``prior`` is never
        forgotten.
    P0 : float, optional
        The thesis's ``c`` (``P_1 = P_2 = c I``), default ``1e6``.
    nonfinite : {"skip", "raise"}, optional
        A sample with a non-finite entry is skipped and counted (``"skip"``, default;
        the row it would form and the next one are dropped) or raises ``ValueError``
        before anything is absorbed (``"raise"``). Never absorbed.
    backend : {"numba", "numpy"}, optional
        The compiled kernel (default) or the numpy reference.

    Raises
    ------
    ValueError
        For covariances of the wrong shape, indefinite or with :math:`t^T\Sigma t = 0`,
        ``T_s`` or ``pole_pitch`` not positive, an unknown ``form`` / ``nonfinite`` /
        ``backend``, no prior and no ``theta0``, or ``forgetting`` outside (0, 1].
    TypeError
        If ``prior`` is not a 4-dimensional :class:`Normal`.

    Examples
    --------
    Stream a 75 ms Tab. 7.1 record (1/1000 of the eq. (7.25) noise) in two blocks, with
    a flat prior; the saved state resumes bit for bit:

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(1500, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=1e-3 * pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> sig = rec.signals()
    >>> est = pmlsm.PMLSMRGTLS.from_noise_cov(rec.noise_cov, rec, theta0=np.zeros(4),
    ...                                       backend="numpy")
    >>> est.update_many(sig[:1000])
    PMLSMRGTLS(n_samples=1000, n_rows=999, n_skipped=0, backend='numpy', form='midpoint')
    >>> saved = est.state_dict()  # plain arrays and scalars, e.g. for numpy.savez
    >>> est.update_many(sig[1000:]).n_samples
    1500
    >>> resumed = pmlsm.PMLSMRGTLS.from_state_dict(saved).update_many(sig[1000:])
    >>> bool(np.array_equal(resumed.estimate, est.estimate))
    True
    >>> post = est.posterior  # over [L_d, L_q, R, Psi_PM], SI units
    >>> np.round(post.mean / p.theta, 3), np.round(post.std / p.theta, 3)
    (array([0.999, 1.008, 1.   , 0.993]), array([0.008, 0.01 , 0.001, 0.013]))
    """

    algorithm = "PMLSM-RGTLS"

    def __init__(
        self,
        Sigma_1: ArrayLike,
        Sigma_2: ArrayLike,
        *,
        noise_cov: ArrayLike,
        T_s: float,
        pole_pitch: float,
        prior: Normal | None = None,
        theta0: ArrayLike | None = None,
        form: Literal["midpoint", "euler"] = "midpoint",
        forgetting: float = 1.0,
        forget_prior: bool = False,
        P0: float = 1e6,
        nonfinite: Literal["skip", "raise"] = "skip",
        backend: Literal["numba", "numpy"] = "numba",
    ):
        S1 = _validate.as_finite_array(Sigma_1, "Sigma_1", ndim=2)
        S2 = _validate.as_finite_array(Sigma_2, "Sigma_2", ndim=2)
        if S1.shape != (4, 4):
            raise ValueError(f"`Sigma_1` must have shape (4, 4); got {S1.shape}")
        if S2.shape != (5, 5):
            raise ValueError(f"`Sigma_2` must have shape (5, 5); got {S2.shape}")
        noise = as_noise_cov(noise_cov)
        _check_prior(prior)
        if theta0 is None:
            th0 = np.zeros(4) if prior is None else prior.mean
        else:
            th0 = _validate.as_finite_array(theta0, "theta0", ndim=1)
            if th0.shape != (4,):
                raise ValueError(f"`theta0` must have shape (4,); got {th0.shape}")
        self._T_s = _positive(T_s, "T_s")
        self._pole_pitch = _positive(pole_pitch, "pole_pitch")
        self._form = _choice(form, FORMS, "form")
        self._nonfinite = _choice(nonfinite, ("skip", "raise"), "nonfinite")
        self._backend = _choice(backend, BACKENDS, "backend")
        # Alg. 6 lines 1-6: theta_12 <- mu_p without its last entry, theta_2 <- mu_p, P = cI
        self._eq1 = _named_sigma("Sigma_1", lambda: BRGTLS(
            S1, theta0=th0[list(EQ1_PARAMS)], P0=P0, forgetting=forgetting,
            forget_prior=forget_prior))  # fmt: skip
        self._eq2 = _named_sigma("Sigma_2", lambda: BRGTLS(
            S2, theta0=th0, P0=P0, forgetting=forgetting, forget_prior=forget_prior))  # fmt: skip
        self._prior = prior
        self._noise_cov = np.array(noise)
        self._factor = sw.noise_factor(self._noise_cov)
        self._M = np.zeros((sw.N_GRAM, sw.N_GRAM))
        self._pending = np.zeros((sw.N_GRAM, 5))
        self._V = np.zeros((sw.N_GRAM, sw.N_GRAM))
        self._prev_xc = np.zeros((9, 5))
        self._prev = np.zeros(5)
        self._has_prev = False
        self._n = 0
        self._n_rows = 0
        self._n_skipped = 0

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_noise_cov(
        cls,
        noise_cov: ArrayLike,
        data: MeasurementRecord | ArrayLike,
        *,
        T_s: float | None = None,
        pole_pitch: float | None = None,
        form: Literal["midpoint", "euler"] = "midpoint",
        **kwargs: Any,
    ) -> PMLSMRGTLS:
        """Build with ``Sigma_1``, ``Sigma_2`` moment-matched on (a stretch of) measured data.

        Parameters
        ----------
        noise_cov : array_like, shape (5, 5)
            Measurement noise covariance of one sample (eq. 7.25), positive
            semi-definite (the thesis's eq. 7.27 is indefinite and refused).
        data : MeasurementRecord or array_like, shape (N, 5)
            Measured signals the time-invariant covariances are averaged over
            (:func:`~bingham_bayes.pmlsm.synthesis.synthesized_covariance` with
            ``signals="measured"``); non-finite samples are left out.
        T_s, pole_pitch : float, optional
            Default the record's.
        form : {"midpoint", "euler"}, optional
            Synthesized-measurement form.
        **kwargs
            Further keyword options of :class:`PMLSMRGTLS`.

        Returns
        -------
        PMLSMRGTLS
            A fresh estimator.

        Raises
        ------
        ValueError
            If ``noise_cov`` is not positive semi-definite, if the data are too weakly
            excited for that noise (the moment-matched covariances are then not
            covariances; the message says which column and what to change), or as the
            constructor.
        """
        sc, T_s, pole_pitch, noise = record_covariances(noise_cov, data, T_s=T_s,
                                                       pole_pitch=pole_pitch, form=form)
        return cls(sc.Sigma_1, sc.Sigma_2, noise_cov=noise, T_s=T_s, pole_pitch=pole_pitch,
                   form=form, **kwargs)  # fmt: skip

    # ------------------------------------------------------------------ properties
    @property
    def dim(self) -> int:
        """Number of parameters (4)."""
        return 4

    @property
    def n_samples(self) -> int:
        """Number of samples seen (absorbed or skipped)."""
        return self._n

    @property
    def n_rows(self) -> int:
        """Number of synthesized rows absorbed by each B-RGTLS."""
        return self._n_rows

    @property
    def n_skipped(self) -> int:
        """Number of non-finite samples skipped."""
        return self._n_skipped

    @property
    def forgetting(self) -> float:
        r"""Forgetting factor :math:`\lambda`."""
        return self._eq1.forgetting

    @property
    def backend(self) -> str:
        """``"numba"`` or ``"numpy"``."""
        return self._backend

    @property
    def T_s(self) -> float:  # noqa: N802
        """Sampling period [s]."""
        return self._T_s

    @property
    def pole_pitch(self) -> float:
        """Pole pitch (unit of the position)."""
        return self._pole_pitch

    @property
    def form(self) -> str:
        """Synthesized-measurement form."""
        return self._form

    @property
    def prior(self) -> Normal | None:
        """The normal prior (or ``None``)."""
        return self._prior

    @property
    def noise_cov(self) -> np.ndarray:
        """Noise covariance of one measurement sample (a copy)."""
        return self._noise_cov.copy()

    @property
    def equations(self) -> tuple[BRGTLS, BRGTLS]:
        """The two B-RGTLS recursions of Algorithm 5 (copies, restored from their states)."""
        return (BRGTLS.from_state_dict(self._eq1.state_dict()),
                BRGTLS.from_state_dict(self._eq2.state_dict()))  # fmt: skip

    @property
    def lag_aware(self) -> sw.LagAware:
        """Exact MAPs, Laplace precisions and score covariance of both equations (:mod:`.sandwich`).

        Raises
        ------
        ValueError
            Before the first row.
        """
        if self._n_rows == 0:
            raise ValueError("no rows yet: the estimator has absorbed fewer than two samples")
        e1, e2 = self._eq1, self._eq2
        c = self._prior_scale()
        return sw.lag_aware(-2.0 * e1.Omega, e1.Sigma, -2.0 * e2.Omega, e2.Sigma, self._M,
                            self._pending, self._V, c * e1._Rp, c * e2._Rp)  # fmt: skip

    def _prior_scale(self) -> float:
        """Factor of the B-RGTLS initial information still in ``R`` (``lambda^n`` if forgotten)."""
        return self.forgetting**self._n_rows if self._eq1._forget_prior else 1.0

    @property
    def surrogates(self) -> tuple[Normal | None, Normal | None]:
        r"""Lag-aware surrogate likelihoods :math:`q_1^*` (``[L_d, L_q, R]``) and :math:`q_2^*`.

        :math:`\mathcal N(\theta_j^*, H_j^{-1} J_{jj} H_j^{-1})`; ``None`` before the
        first row or while singular.
        """
        if self._n_rows == 0:
            return None, None
        la = self.lag_aware
        return la.surrogate(1), la.surrogate(2)

    @property
    def posterior(self) -> Normal:
        r"""Online posterior: the lag-aware surrogates fused with the prior (see the module notes).

        Raises
        ------
        ValueError
            If nothing informs every parameter yet (no prior and too few rows).
        """
        if self._n_rows == 0:
            if self._prior is None:
                raise ValueError("no information yet: no prior and no rows")
            return self._prior
        return sw.online_posterior(self.lag_aware, self._prior)

    @property
    def joint_posterior(self) -> Normal:
        r"""Joint posterior: both equations' estimates with their cross-covariance, and the prior.

        Raises
        ------
        ValueError
            If there are no rows yet, or the score covariance of the two equations is not
            positive definite (too few rows), or as :attr:`posterior`.
        """
        return sw.joint_posterior(self.lag_aware, self._prior)

    @property
    def estimate(self) -> np.ndarray:
        """Online posterior mean (= its MAP), shape ``(4,)``."""
        return self.posterior.mean

    @property
    def laplace_surrogates(self) -> tuple[Normal | None, Normal | None]:
        r"""Algorithm 6's surrogates :math:`\mathcal N(\hat\theta_j, H_j^{-1})` at the iterates.

        ``None`` while a Laplace precision is not positive definite. For reference only:
        the intervals are several times too wide and the iterate depends on the path.
        """
        return (_laplace_surrogate(self._eq1.estimate, self._eq1.precision),
                _laplace_surrogate(self._eq2.estimate, self._eq2.precision))  # fmt: skip

    @property
    def laplace_posterior(self) -> Normal | None:
        """Algorithm 6 as printed: :attr:`laplace_surrogates` fused with the prior (or ``None``)."""
        q1, q2 = self.laplace_surrogates
        terms: list = [] if self._prior is None else [self._prior]
        if q1 is not None:
            terms.append((q1, list(EQ1_PARAMS)))
        if q2 is not None:
            terms.append(q2)
        try:
            return fuse(*terms, dim=4) if terms else None
        except ValueError:
            return None

    # ------------------------------------------------------------------ updates
    def update(self, sample: ArrayLike) -> PMLSMRGTLS:
        """Absorb one measurement sample.

        Parameters
        ----------
        sample : array_like, shape (5,)
            ``[i_d, i_q, u_d, u_q, l]`` (A, A, V, V, position unit).

        Returns
        -------
        PMLSMRGTLS
            ``self``.

        Raises
        ------
        ValueError
            For a wrong shape, or a non-finite entry with ``nonfinite="raise"``; the state
            is unchanged.
        FloatingPointError
            If a B-RGTLS step fails numerically; the state is unchanged.
        """
        s = np.asarray(sample, dtype=np.float64)
        if s.shape != (5,):
            raise ValueError(
                f"`sample` must have shape (5,) ({', '.join(CHANNELS)}); got {s.shape}"
            )
        self.update_many(s[None, :])
        return self

    def update_many(self, samples: ArrayLike) -> PMLSMRGTLS:
        """Absorb a block of samples in order, atomically (all or nothing).

        Parameters
        ----------
        samples : array_like, shape (K, 5)
            Consecutive samples ``[i_d, i_q, u_d, u_q, l]``.

        Returns
        -------
        PMLSMRGTLS
            ``self``.

        Raises
        ------
        ValueError
            For a wrong shape, or a non-finite entry with ``nonfinite="raise"``.
        FloatingPointError
            If a step fails numerically; nothing is absorbed.
        """
        self._run(samples, 0)
        return self

    def run(self, samples: ArrayLike, *, record_every: int = 1) -> Trajectory:
        """Absorb a block like :meth:`update_many` and return the posterior trajectory.

        Parameters
        ----------
        samples : array_like, shape (K, 5)
            Consecutive samples ``[i_d, i_q, u_d, u_q, l]``.
        record_every : int, optional
            Record the online and joint posteriors (mean, sd) and the surrogates whenever
            the total sample count is a multiple of this (1: after every sample,
            Algorithm 6's output; 0: never).

        Returns
        -------
        Trajectory
            The records made during this call.

        Raises
        ------
        ValueError
            As :meth:`update_many`, or for a negative ``record_every``.
        FloatingPointError
            As :meth:`update_many`.
        """
        return self._run(samples, _record_every(record_every))

    def _run(self, samples: ArrayLike, record_every: int) -> Trajectory:
        try:
            sig = np.ascontiguousarray(np.asarray(samples, dtype=np.float64))
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"`samples` must be a real (K, 5) array; got {type(samples).__name__}"
            ) from exc
        if sig.ndim != 2 or sig.shape[1] != 5:
            raise ValueError(
                f"`samples` must have shape (K, 5) ({', '.join(CHANNELS)}); got {sig.shape}"
            )
        if self._nonfinite == "raise":
            bad = ~np.isfinite(sig)
            if bad.any():
                k, c = (int(i) for i in np.argwhere(bad)[0])
                raise ValueError(
                    f"`samples` must be finite; sample {k} (overall {self._n + k}), channel "
                    f"{CHANNELS[c]!r} is {sig[k, c]!r} (pass nonfinite='skip' to skip such "
                    "samples)"
                )
        if self._backend == "numba":
            return self._run_numba(sig, record_every)
        return self._run_numpy(sig, record_every)

    # ------------------------------------------------------------------ numpy reference
    def _run_numpy(self, sig: np.ndarray, record_every: int) -> Trajectory:
        snapshot = self.state_dict()
        k_e = math.pi / self._pole_pitch
        mid = self._form == "midpoint"
        lam = self.forgetting
        rec: list[list[np.ndarray]] = []
        try:
            for s in sig:
                self._n += 1
                if not np.all(np.isfinite(s)):
                    self._n_skipped += 1
                    if self._has_prev:  # the pending sample has no further row
                        self._M = sw._complete(self._M, self._pending)
                        self._pending = np.zeros_like(self._pending)
                        self._prev_xc = np.zeros_like(self._prev_xc)
                    self._has_prev = False
                else:
                    if self._has_prev:
                        d, Jp, Jc = sw.row_jacobians(self._prev, s, self._T_s, k_e, mid)
                        self._eq1.update(d[:4])
                        self._eq2.update(d[4:])
                        Pp, Pc = sw.gram_jacobians(d, Jp, Jc)
                        self._M, self._pending = sw.accumulate(self._M, self._pending, Pp, Pc,
                                                               self._factor, lam)  # fmt: skip
                        stride = sw.SECOND_ORDER_STRIDE
                        w2 = float(stride) if self._n_rows % stride == 0 else 0.0
                        self._V, self._prev_xc = sw.accumulate_second_order(
                            self._V, self._prev_xc, Jp, Jc, self._factor, lam, w2)
                        self._n_rows += 1
                    self._prev = s.copy()
                    self._has_prev = True
                if record_every > 0 and self._n % record_every == 0:
                    rec.append(self._record())
        except BaseException:
            self._load(snapshot)
            raise
        self._M = 0.5 * (self._M + self._M.T)
        self._V = 0.5 * (self._V + self._V.T)
        if not rec:
            return Trajectory._concat([])
        return Trajectory(*(np.array(c) for c in zip(*rec, strict=True)))

    def _record(self) -> list:
        nan3, nan4 = np.full(3, np.nan), np.full(4, np.nan)
        out = [np.int64(self._n), nan4, nan4, nan3, nan3, nan4, nan4, nan4, nan4]
        if self._n_rows == 0:
            if self._prior is not None:
                out[1], out[2] = self._prior.mean, self._prior.std
            return out
        try:
            la = self.lag_aware
        except ValueError:
            if self._prior is not None:
                out[1], out[2] = self._prior.mean, self._prior.std
            return out
        for j, k in ((1, 3), (2, 5)):
            q = la.surrogate(j)
            if q is not None:
                out[k], out[k + 1] = q.mean, q.std
        for k, fn in ((1, sw.online_posterior), (7, sw.joint_posterior)):
            try:
                p = fn(la, self._prior)
                out[k], out[k + 1] = p.mean, p.std
            except ValueError:
                pass
        return out

    # ------------------------------------------------------------------ compiled
    def _run_numba(self, sig: np.ndarray, record_every: int) -> Trajectory:
        from ._kernel_api import STATUS_MESSAGES, functions

        try:  # ahead of time when built (no numba import), else numba's jit
            run_block, finish_block = functions()
        except ImportError as exc:  # numba missing
            raise ImportError(
                f"backend='numba' needs numba ({exc}); install it or pass backend='numpy'"
            ) from exc

        s1, s2 = self._eq1.state_dict(), self._eq2.state_dict()
        keys = ("theta", "Sigma", "P", "R", "Rp", "precision")
        a1 = {k: np.array(s1[k], dtype=np.float64, order="C") for k in keys}
        a2 = {k: np.array(s2[k], dtype=np.float64, order="C") for k in keys}
        counts = np.array([self._n, self._n_rows, self._n_skipped, s1["n_resync"],
                           s2["n_resync"]], dtype=np.int64)  # fmt: skip
        prev = self._prev.copy()
        has_prev = np.array([self._has_prev])
        M, pending = self._M.copy(), self._pending.copy()
        V, prev_xc = self._V.copy(), self._prev_xc.copy()
        if self._prior is not None:
            pp, pe, hp = self._prior.precision, self._prior.precision @ self._prior.mean, True
        else:
            pp, pe, hp = np.zeros((4, 4)), np.zeros(4), False
        K = sig.shape[0]
        R = 0 if record_every <= 0 else (self._n + K) // record_every - self._n // record_every
        out = [np.empty(R, dtype=np.int64), *(np.empty((R, w)) for w in (4, 4, 3, 3, 4, 4, 4, 4))]
        # the ahead-of-time entry points take C-contiguous float64 arrays as they are (they
        # do not check the layout): every array here is C-contiguous (``sig`` by ``_run``)
        factor = np.array(self._factor, dtype=np.float64, order="C")
        pp, pe = np.array(pp, dtype=np.float64, order="C"), np.array(pe, dtype=np.float64)
        status, idx, n_rec = run_block(
            sig, prev, has_prev, float(self._T_s), math.pi / self._pole_pitch,
            self._form == "midpoint", float(s1["forgetting"]), bool(s1["forget_prior"]),
            a1["theta"], a1["Sigma"], a1["P"], a1["R"], a1["Rp"],
            a2["theta"], a2["Sigma"], a2["P"], a2["R"], a2["Rp"],
            M, pending, V, prev_xc, factor, counts, pp, pe, hp, int(record_every), *out,
        )  # fmt: skip
        if status == 0:
            status = finish_block(a1["theta"], a1["Sigma"], a1["R"], a1["precision"],
                                  a2["theta"], a2["Sigma"], a2["R"], a2["precision"],
                                  M, V)  # fmt: skip
            idx = K - 1
        if status != 0:
            raise FloatingPointError(
                f"sample {self._n + int(idx)}: {STATUS_MESSAGES[int(status)]}; "
                "the state is unchanged"
            )
        rows = int(counts[1]) - self._n_rows
        for s, a, r in ((s1, a1, counts[3]), (s2, a2, counts[4])):
            s.update(a)
            s["n"] = int(s["n"]) + rows
            s["n_resync"] = int(r)
        self._eq1, self._eq2 = BRGTLS.from_state_dict(s1), BRGTLS.from_state_dict(s2)
        self._n, self._n_rows, self._n_skipped = int(counts[0]), int(counts[1]), int(counts[2])
        self._prev, self._has_prev = prev, bool(has_prev[0])
        self._M, self._pending = M, pending
        self._V, self._prev_xc = V, prev_xc
        return Trajectory(*(o[:n_rec] for o in out))

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Complete state as plain numpy arrays and Python scalars.

        Returns
        -------
        dict
            Flat: own entries plus ``"eq1.<name>"`` / ``"eq2.<name>"`` for the two
            B-RGTLS states (loadable from an ``.npz``).
        """
        out: dict[str, Any] = {
            "algorithm": self.algorithm, "format": STATE_FORMAT, "T_s": self._T_s,
            "pole_pitch": self._pole_pitch, "form": self._form, "nonfinite": self._nonfinite,
            "backend": self._backend, "prev": self._prev.copy(), "has_prev": self._has_prev,
            "n": self._n, "n_rows": self._n_rows, "n_skipped": self._n_skipped,
            "has_prior": self._prior is not None,
            "prior_mean": np.zeros(4) if self._prior is None else self._prior.mean,
            "prior_cov": np.eye(4) if self._prior is None else self._prior.cov,
            "noise_cov": self._noise_cov.copy(), "M": self._M.copy(),
            "pending": self._pending.copy(), "V": self._V.copy(), "prev_xc": self._prev_xc.copy(),
        }  # fmt: skip
        for name, eq in (("eq1", self._eq1), ("eq2", self._eq2)):
            for k, v in eq.state_dict().items():
                out[f"{name}.{k}"] = v
        return out

    @classmethod
    def from_state_dict(cls, state: Mapping[str, Any]) -> PMLSMRGTLS:
        """Restore from :meth:`state_dict` (continuing is bit-identical to never stopping).

        Parameters
        ----------
        state : mapping
            A state of this algorithm.

        Returns
        -------
        PMLSMRGTLS
            The restored estimator.

        Raises
        ------
        ValueError
            If the state belongs to another algorithm or format, misses entries, or holds
            values no estimator can reach (a forgetting factor outside (0, 1], non-finite
            estimates or matrices, negative or inconsistent counts, an indefinite
            information matrix or covariance); the message names the entry.
        """
        if not isinstance(state, Mapping):
            raise ValueError(f"`state` must be a mapping; got {type(state).__name__}")
        alg = state.get("algorithm")
        alg = None if alg is None else str(np.asarray(alg))
        if alg != cls.algorithm:
            raise ValueError(f"`state` is a state of {alg!r}, not of {cls.algorithm!r}")
        fmt = state.get("format", -1)
        if np.asarray(fmt).shape != () or int(np.asarray(fmt)) != STATE_FORMAT:
            raise ValueError(f"`state` has format {fmt!r}; expected {STATE_FORMAT}")
        self = cls.__new__(cls)
        self._load(state)
        return self

    def _load(self, state: Mapping[str, Any]) -> None:
        own = ("T_s", "pole_pitch", "form", "nonfinite", "backend", "prev", "has_prev", "n",
               "n_rows", "n_skipped", "has_prior", "prior_mean", "prior_cov", "noise_cov", "M",
               "pending", "V", "prev_xc")  # fmt: skip
        missing = [k for k in own if k not in state]
        if missing:
            raise ValueError(f"`state` misses entries {missing}")
        eqs = {}
        for name in ("eq1", "eq2"):
            sub = {k[len(name) + 1 :]: v for k, v in state.items() if k.startswith(name + ".")}
            try:
                eqs[name] = BRGTLS.from_state_dict(sub)
            except ValueError as exc:  # name the entry as it is in this state
                raise ValueError(str(exc).replace("state['", f"state['{name}.")) from None
            check_eq_state(eqs[name], name)
        T_s = _positive(state["T_s"], "state['T_s']")
        pole_pitch = _positive(state["pole_pitch"], "state['pole_pitch']")
        form = _choice(str(np.asarray(state["form"])), FORMS, "state['form']")
        nonfinite = _choice(str(np.asarray(state["nonfinite"])), ("skip", "raise"),
                            "state['nonfinite']")  # fmt: skip
        backend = _choice(str(np.asarray(state["backend"])), BACKENDS, "state['backend']")
        prev = state_array(state, "prev", (5,))
        has_prev = state_bool(state, "has_prev")
        n, n_rows, n_skipped = (state_count(state, k) for k in ("n", "n_rows", "n_skipped"))
        if n_rows + n_skipped > n:
            raise ValueError(
                f"`state` counts are inconsistent: n_rows {n_rows} + n_skipped {n_skipped} "
                f"exceed n {n}"
            )
        for name, eq in eqs.items():
            if eq.n_samples != n_rows:
                raise ValueError(
                    f"`state['{name}.n']` is {eq.n_samples} but `state['n_rows']` is {n_rows}"
                )
        if eqs["eq1"].forgetting != eqs["eq2"].forgetting:
            raise ValueError("`state` has different forgetting factors for the two equations")
        prior = None
        if state_bool(state, "has_prior"):
            mean = state_array(state, "prior_mean", (4,))
            cov = state_array(state, "prior_cov", (4, 4))
            try:
                prior = Normal(mean, cov)
            except ValueError as exc:
                raise ValueError(f"`state['prior_cov']` is not a covariance: {exc}") from None
        noise = as_noise_cov(state_array(state, "noise_cov", (5, 5)), "state['noise_cov']")
        M = state_array(state, "M", (sw.N_GRAM, sw.N_GRAM))
        if np.any(np.diag(M) < 0) or not np.allclose(M, M.T, rtol=1e-12, atol=0):
            raise ValueError("`state['M']` must be symmetric with a non-negative diagonal")
        pending = state_array(state, "pending", (sw.N_GRAM, 5))
        V = state_array(state, "V", (sw.N_GRAM, sw.N_GRAM))
        if np.any(np.diag(V) < 0) or not np.allclose(V, V.T, rtol=1e-12, atol=0):
            raise ValueError("`state['V']` must be symmetric with a non-negative diagonal")
        prev_xc = state_array(state, "prev_xc", (9, 5))
        self._T_s, self._pole_pitch, self._form = T_s, pole_pitch, form
        self._nonfinite, self._backend = nonfinite, backend
        self._prev, self._has_prev = prev, has_prev
        self._n, self._n_rows, self._n_skipped = n, n_rows, n_skipped
        self._prior = prior
        self._eq1, self._eq2 = eqs["eq1"], eqs["eq2"]
        self._noise_cov = np.array(noise)
        self._factor = sw.noise_factor(self._noise_cov)
        self._M, self._pending = M, pending
        self._V, self._prev_xc = V, prev_xc

    def __repr__(self) -> str:
        return (
            f"PMLSMRGTLS(n_samples={self._n}, n_rows={self._n_rows}, "
            f"n_skipped={self._n_skipped}, backend={self._backend!r}, form={self._form!r})"
        )


# ---------------------------------------------------------------------- helpers
def _choice(value: str, options: tuple[str, ...], name: str) -> str:
    if value not in options:
        raise ValueError(f"`{name}` must be one of {options}; got {value!r}")
    return value


def _record_every(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"`record_every` must be a non-negative int; got {value!r}")
    return int(value)


def _check_prior(prior: Any) -> None:
    if prior is None:
        return
    if not isinstance(prior, Normal):
        raise TypeError(f"`prior` must be a Normal; got {type(prior).__name__}")
    if prior.dim != 4:
        raise ValueError(f"`prior` must have dim 4 ([L_d, L_q, R, Psi_PM]); got {prior.dim}")


def _named_sigma(name: str, build):
    """Run ``build`` and rename the B-RGTLS ``Sigma`` in its messages to ``name``."""
    try:
        return build()
    except ValueError as exc:
        msg = str(exc)
        if msg.startswith("`Sigma`"):
            raise ValueError(f"`{name}`" + msg[len("`Sigma`") :]) from None
        raise


def _laplace_surrogate(theta: np.ndarray, precision: np.ndarray) -> Normal | None:
    """Algorithm 6's surrogate, or ``None`` unless its precision is positive definite."""
    d = np.diag(precision)
    if not np.all(d > 0.0):
        return None
    C = precision / np.sqrt(np.outer(d, d))
    if np.linalg.eigvalsh(C)[0] <= _PD_PIVOT_TOL:
        return None
    try:
        return Normal.from_precision(theta, precision)
    except ValueError:
        return None
