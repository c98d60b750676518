r"""PMLSM-RGTLS (thesis Algorithm 6, corrected): online identification of a PM(L)SM.

Two B-RGTLS (:class:`~bingham_bayes.recursive.BRGTLS`, Algorithm 5) run side by side on
the synthesized measurements of the two voltage equations (:mod:`.synthesis`):

- ``d_1 = [Di_d/T_s, -(pi/tau_s) i_q Dl/T_s, i_d, u_d]`` for ``[L_d, L_q, R]``,
- ``d_2 = [(pi/tau_s) i_d Dl/T_s, Di_q/T_s, i_q, (pi/tau_s) Dl/T_s, u_q]`` for all of
  ``theta = [L_d, L_q, R, Psi_PM]``,

each giving a Laplace surrogate likelihood :math:`q_j = \mathcal N(\hat\theta_j,
\hat\Sigma_j)` with the precision of Lemma 4 (eq. 4.40c, corrected); the posterior is
the product :math:`q_1 q_2 p(\theta)` with the normal prior (eqs. 4.74-4.77), where
:math:`q_1` says nothing about :math:`\Psi_{PM}` (zero *precision* padding, not the zero
covariance of eq. 4.73; :func:`~bingham_bayes.distributions.normal.fuse`).

Corrections to Algorithm 6 as printed (READING-NOTES.md): line 1 initialises
:math:`\hat\theta_{12}` with the prior mean without its last entry; lines 8/16 evaluate
the synthesized rows from the *measured* signals; lines 14/22 are the Laplace precision
of Lemma 4 (not eqs. 4.53/4.63, which are noise covariances); the recursions of the two
B-RGTLS are those of :class:`~bingham_bayes.recursive.BRGTLS` (its notes list the typos
of Algorithm 5 fixed there). A surrogate whose precision is not (yet) positive definite
-- possible in the first samples -- is left out of the product until it is.

Streaming and batch
-------------------
:class:`PMLSMRGTLS` takes one measurement sample ``[i_d, i_q, u_d, u_q, l]`` at a time
(it keeps the previous one to form a row), or blocks; :func:`identify` runs it over a
whole record and returns the posterior and its trajectory every ``record_every``
samples. Two interchangeable backends: ``"numpy"`` (the reference: two
:class:`~bingham_bayes.recursive.BRGTLS` objects and :func:`fuse`) and ``"numba"``
(:mod:`._kernel`, the same arithmetic compiled; the tests check they agree to
round-off).

Honesty of the intervals
------------------------
Algorithm 6 treats the rows as independent and the two equations as independent. Both
are false: consecutive rows share a sample, and ``d_1``, ``d_2`` share the current and
position noise. The dominant residual noise is the differenced current noise
``L Di/T_s``, so the per-row scores have a lag-1 correlation near -1/2: their sum
partly telescopes and the Laplace precision *understates* the information (the
surrogates' intervals are several times too wide at low noise), which in turn lets the
prior of eq. (7.26), centred at 1.5 theta, pull the posterior mean by several percent.
:func:`sandwich_posterior` (``identify(..., joint=True)``) replaces the product of the
two Laplace likelihoods by one normal likelihood with the robust covariance
:math:`H^{-1} J H^{-1}`: :math:`H` the summed Laplace precision and :math:`J` the
variance of the summed per-row scores of *both* equations by batch means (rows are
1-dependent). It needs all rows, so it is a batch (end-of-record) correction; the
streaming posterior is Algorithm 6's. Numbers: ``papers/thesis/fig7_7_7_9.py``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from .. import _callable_module, _validate
from ..distributions.normal import Normal, fuse
from ..recursive import BRGTLS
from .model import CHANNELS, MeasurementRecord, PMLSMParams, as_noise_cov
from .synthesis import EQ1_PARAMS, FORMS, THETA_NAMES, synthesize, synthesized_covariance

__all__ = [
    "PMLSMRGTLS",
    "identify",
    "IdentificationResult",
    "Trajectory",
    "sandwich_posterior",
    "table_7_1_prior",
    "BACKENDS",
    "summarize",
    "plot_trajectory",
    "plot_surrogates",
]

#: Backends of the per-sample loop.
BACKENDS: tuple[str, ...] = ("numba", "numpy")
STATE_FORMAT = 1
_PD_PIVOT_TOL = 1e-12  # same as _kernel.PD_PIVOT_TOL


def table_7_1_prior(params: PMLSMParams | None = None) -> Normal:
    r"""Prior of eq. (7.26): ``N(1.5 theta, diag(1e-8, 1e-8, 1e-2, 1e-4))`` (SI units).

    Parameters
    ----------
    params : PMLSMParams, optional
        Motor whose :math:`\bar\theta` centres the prior; default Tab. 7.1.

    Returns
    -------
    Normal
        Over ``[L_d, L_q, R, Psi_PM]`` (H, H, Ohm, Wb).
    """
    p = PMLSMParams.table_7_1() if params is None else params
    return Normal(1.5 * p.theta, np.diag([1e-8, 1e-8, 1e-2, 1e-4]))


def _is_pd(A: np.ndarray) -> bool:
    """Cholesky of the correlation matrix with pivots above the tolerance (as the kernel)."""
    d = np.diag(A)
    if not np.all(d > 0.0):
        return False
    C = A / np.sqrt(np.outer(d, d))
    n = C.shape[0]
    L = np.zeros_like(C)
    for j in range(n):
        s = C[j, j] - float(L[j, :j] @ L[j, :j])
        if not s > _PD_PIVOT_TOL:
            return False
        L[j, j] = math.sqrt(s)
        L[j + 1 :, j] = (C[j + 1 :, j] - L[j + 1 :, :j] @ L[j, :j]) / L[j, j]
    return True


def _surrogate(theta: np.ndarray, precision: np.ndarray) -> Normal | None:
    if not _is_pd(precision):
        return None
    try:
        return Normal.from_precision(theta, precision)
    except ValueError:
        return None


def _rows(prev: np.ndarray, curr: np.ndarray, T_s: float, k_e: float, midpoint: bool):
    """``d_1`` (4,), ``d_2`` (5,) of one interval (the kernel's arithmetic, in numpy)."""
    if midpoint:
        i_d, i_q = 0.5 * (prev[0] + curr[0]), 0.5 * (prev[1] + curr[1])
        u_d, u_q = prev[2], prev[3]
    else:
        i_d, i_q, u_d, u_q = curr[0], curr[1], curr[2], curr[3]
    inv_T = 1.0 / T_s
    dl = curr[4] - prev[4]
    d1 = np.array([inv_T * (curr[0] - prev[0]), (-k_e * inv_T) * i_q * dl, i_d, u_d])
    d2 = np.array(
        [(k_e * inv_T) * i_d * dl, inv_T * (curr[1] - prev[1]), i_q, (k_e * inv_T) * dl, u_q]
    )
    return d1, d2


@dataclass(frozen=True)
class Trajectory:
    """Posterior and surrogates recorded every ``record_every`` samples.

    Attributes
    ----------
    index : numpy.ndarray, shape (K,)
        Number of samples absorbed (finite or skipped) at each record.
    mean, sd : numpy.ndarray, shape (K, 4)
        Fused posterior mean (= MAP) and standard deviation of
        ``[L_d, L_q, R, Psi_PM]``; NaN where nothing informs the posterior yet.
    theta_1, sd_1 : numpy.ndarray, shape (K, 3)
        Surrogate of equation 1 (``[L_d, L_q, R]``): B-RGTLS estimate and Laplace sd
        (sd NaN while its precision is not positive definite).
    theta_2, sd_2 : numpy.ndarray, shape (K, 4)
        Surrogate of equation 2.
    """

    index: np.ndarray
    mean: np.ndarray
    sd: np.ndarray
    theta_1: np.ndarray
    sd_1: np.ndarray
    theta_2: np.ndarray
    sd_2: np.ndarray

    @staticmethod
    def _concat(parts: list[Trajectory]) -> Trajectory:
        names = ("index", "mean", "sd", "theta_1", "sd_1", "theta_2", "sd_2")
        if not parts:
            shapes = {"index": (0,), "theta_1": (0, 3), "sd_1": (0, 3)}
            out = {n: np.zeros(shapes.get(n, (0, 4))) for n in names}
            out["index"] = out["index"].astype(np.int64)
            return Trajectory(**out)
        return Trajectory(**{n: np.concatenate([getattr(p, n) for p in parts]) for n in names})


class PMLSMRGTLS:
    r"""Streaming PMLSM-RGTLS (Algorithm 6, corrected; see the module notes).

    Follows the protocol of :class:`~bingham_bayes.recursive.RecursiveEstimator`
    (``update``, ``update_many``, ``estimate``, ``posterior``, ``state_dict``,
    ``from_state_dict``) with one *measurement sample* per update instead of a data row.

    Parameters
    ----------
    Sigma_1 : array_like, shape (4, 4)
        Noise covariance of a ``d_1`` row (e.g.
        :func:`~bingham_bayes.pmlsm.synthesis.synthesized_covariance`; see
        :meth:`from_noise_cov`).
    Sigma_2 : array_like, shape (5, 5)
        Noise covariance of a ``d_2`` row.
    T_s : float
        Sampling period [s], positive.
    pole_pitch : float
        Pole pitch in the unit of the position samples (mm, or ``pi / p_p`` rad).
    prior : Normal, optional
        Normal prior over ``[L_d, L_q, R, Psi_PM]`` (eq. 7.26: :func:`table_7_1_prior`);
        fused at every sample, never forgotten. ``None``: the surrogates alone.
    theta0 : array_like, shape (4,), optional
        Starting point of both B-RGTLS (Alg. 6 lines 1-2); default the prior mean
        (required without a prior).
    form : {"midpoint", "euler"}, optional
        Synthesized-measurement form (:func:`~bingham_bayes.pmlsm.synthesis.synthesize`).
    forgetting : float, optional
        :math:`\lambda \in (0, 1]` of both B-RGTLS.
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
    joint_block : int, optional
        Also keep, per block of this many rows, the Gram matrices and boundary rows
        that :attr:`joint_posterior` needs (the streaming form of
        :func:`sandwich_posterior`; memory grows like ``n_rows / joint_block``). Only
        with ``forgetting=1``. ``None`` (default): off.

    Raises
    ------
    ValueError
        For covariances of the wrong shape, indefinite or with :math:`t^T\Sigma t = 0`,
        ``T_s`` or ``pole_pitch`` not positive, an unknown ``form`` / ``nonfinite`` /
        ``backend``, no prior and no ``theta0``, or ``forgetting`` outside (0, 1].
    TypeError
        If ``prior`` is not a 4-dimensional :class:`Normal`.
    """

    algorithm = "PMLSM-RGTLS"

    def __init__(
        self,
        Sigma_1: ArrayLike,
        Sigma_2: ArrayLike,
        *,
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
        joint_block: int | None = None,
    ):
        S1 = _validate.as_finite_array(Sigma_1, "Sigma_1", ndim=2)
        S2 = _validate.as_finite_array(Sigma_2, "Sigma_2", ndim=2)
        if S1.shape != (4, 4):
            raise ValueError(f"`Sigma_1` must have shape (4, 4); got {S1.shape}")
        if S2.shape != (5, 5):
            raise ValueError(f"`Sigma_2` must have shape (5, 5); got {S2.shape}")
        if prior is not None:
            if not isinstance(prior, Normal):
                raise TypeError(f"`prior` must be a Normal; got {type(prior).__name__}")
            if prior.dim != 4:
                raise ValueError(
                    f"`prior` must have dim 4 ([L_d, L_q, R, Psi_PM]); got {prior.dim}"
                )
        if theta0 is None:
            if prior is None:
                raise ValueError("`theta0` is required when there is no `prior`")
            th0 = prior.mean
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
        self._eq1 = BRGTLS(S1, theta0=th0[list(EQ1_PARAMS)], P0=P0, forgetting=forgetting,
                           forget_prior=forget_prior)  # fmt: skip
        self._eq2 = BRGTLS(S2, theta0=th0, P0=P0, forgetting=forgetting, forget_prior=forget_prior)
        self._prior = prior
        self._prev = np.zeros(5)
        self._has_prev = False
        self._n = 0
        self._n_rows = 0
        self._n_skipped = 0
        if joint_block is None:
            self._jb = 0
        else:
            if isinstance(joint_block, bool) or int(joint_block) != joint_block or joint_block < 1:
                raise ValueError(f"`joint_block` must be a positive int; got {joint_block!r}")
            if self._eq1.forgetting != 1.0:
                raise ValueError("`joint_block` (the streaming joint posterior) needs forgetting=1")
            self._jb = int(joint_block)
        self._last_row_end = -1
        self._blocks = _empty_blocks()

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
            If ``noise_cov`` is not positive semi-definite, or as the constructor.
        """
        sc, T_s, pole_pitch = _covariances(noise_cov, data, T_s, pole_pitch, form)
        return cls(sc.Sigma_1, sc.Sigma_2, T_s=T_s, pole_pitch=pole_pitch, form=form, **kwargs)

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
    def equations(self) -> tuple[BRGTLS, BRGTLS]:
        """The two B-RGTLS (copies, restored from their states)."""
        return (BRGTLS.from_state_dict(self._eq1.state_dict()),
                BRGTLS.from_state_dict(self._eq2.state_dict()))  # fmt: skip

    @property
    def surrogates(self) -> tuple[Normal | None, Normal | None]:
        r"""Laplace surrogate likelihoods :math:`q_1` (over ``[L_d, L_q, R]``) and :math:`q_2`.

        ``None`` for one whose precision is not yet positive definite.
        """
        return (
            _surrogate(self._eq1.estimate, self._eq1.precision),
            _surrogate(self._eq2.estimate, self._eq2.precision),
        )

    @property
    def posterior(self) -> Normal:
        """Fused posterior :math:`q_1 q_2 p` over ``[L_d, L_q, R, Psi_PM]`` (eqs. 4.76-4.77).

        Raises
        ------
        ValueError
            If nothing informs every parameter yet (no prior and no positive-definite
            surrogate of equation 2).
        """
        q1, q2 = self.surrogates
        terms: list = []
        if self._prior is not None:
            terms.append(self._prior)
        if q1 is not None:
            terms.append((q1, list(EQ1_PARAMS)))
        if q2 is not None:
            terms.append(q2)
        if not terms:
            raise ValueError("no information yet: no prior and no usable surrogate likelihood")
        return fuse(*terms, dim=4)

    @property
    def estimate(self) -> np.ndarray:
        """Posterior mean (= MAP of the normal surrogate posterior), shape ``(4,)``."""
        return self.posterior.mean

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
        samples : array_like, shape (M, 5)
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
        self.run(samples, record_every=0)
        return self

    def run(self, samples: ArrayLike, *, record_every: int = 1) -> Trajectory:
        """Absorb a block like :meth:`update_many` and return the posterior trajectory.

        Parameters
        ----------
        samples : array_like, shape (M, 5)
            Consecutive samples ``[i_d, i_q, u_d, u_q, l]``.
        record_every : int, optional
            Record the fused posterior (mean, sd) and the surrogates whenever the total
            sample count is a multiple of this (1: after every sample, Algorithm 6's
            output; 0: never).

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
        if isinstance(record_every, bool) or int(record_every) != record_every or record_every < 0:
            raise ValueError(f"`record_every` must be a non-negative int; got {record_every!r}")
        return self._run(samples, int(record_every))

    def _run(self, samples: ArrayLike, record_every: int) -> Trajectory:
        try:
            sig = np.ascontiguousarray(np.asarray(samples, dtype=np.float64))
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"`samples` must be a real (M, 5) array; got {type(samples).__name__}"
            ) from exc
        if sig.ndim != 2 or sig.shape[1] != 5:
            raise ValueError(
                f"`samples` must have shape (M, 5) ({', '.join(CHANNELS)}); got {sig.shape}"
            )
        bad = ~np.isfinite(sig)
        if self._nonfinite == "raise" and bad.any():
            k, c = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"`samples` must be finite; sample {k} (overall {self._n + k}), channel "
                f"{CHANNELS[c]!r} is {sig[k, c]!r} (pass nonfinite='skip' to skip such samples)"
            )
        n0, rows0, prev0, has0 = self._n, self._n_rows, self._prev.copy(), self._has_prev
        if self._backend == "numba":
            traj = self._run_numba(sig, record_every)
        else:
            traj = self._run_numpy(sig, record_every)
        if self._jb:
            self._accumulate(sig, n0, rows0, prev0, has0)
        return traj

    def _accumulate(self, sig, n0, rows0, prev0, has0) -> None:
        """Add the rows formed from ``sig`` to the joint blocks (see :func:`_batch_means`)."""
        fin = np.all(np.isfinite(sig), axis=1)
        ext = np.vstack([prev0[None, :], sig])
        pfin = np.concatenate([[has0], fin[:-1]])
        has_row = fin & pfin
        k = np.flatnonzero(has_row)
        if k.size == 0:
            return
        D1, D2 = _rows_many(ext[k], ext[k + 1], self._T_s, math.pi / self._pole_pitch,
                            self._form == "midpoint")  # fmt: skip
        end = n0 + k  # 0-based sample index of each row's second sample
        prev_end = np.concatenate([[self._last_row_end], end[:-1]])
        adjacent = prev_end == end - 1
        j = rows0 + np.arange(k.size)
        start = (j % self._jb == 0) | ~adjacent
        b = self._blocks
        cont = not start[0] and b["C1"].shape[0] > 0
        starts = np.flatnonzero(start)
        if cont or starts.size == 0 or starts[0] != 0:
            seg = np.concatenate([[0], starts])
        else:
            seg = starts
        G1 = np.add.reduceat(np.einsum("ri,rj->rij", D1, D1), seg, axis=0)
        G2 = np.add.reduceat(np.einsum("ri,rj->rij", D2, D2), seg, axis=0)
        last = np.concatenate([seg[1:], [k.size]]) - 1
        new = dict(b)
        if cont:
            new["C1"] = b["C1"].copy()
            new["C2"] = b["C2"].copy()
            new["last1"], new["last2"] = b["last1"].copy(), b["last2"].copy()
            new["C1"][-1] += G1[0]
            new["C2"][-1] += G2[0]
            new["last1"][-1], new["last2"][-1] = D1[last[0]], D2[last[0]]
            G1, G2, seg, last = G1[1:], G2[1:], seg[1:], last[1:]
        new["C1"] = np.concatenate([new["C1"], G1])
        new["C2"] = np.concatenate([new["C2"], G2])
        new["first1"] = np.concatenate([b["first1"], D1[seg]])
        new["first2"] = np.concatenate([b["first2"], D2[seg]])
        new["last1"] = np.concatenate([new["last1"], D1[last]])
        new["last2"] = np.concatenate([new["last2"], D2[last]])
        new["adj"] = np.concatenate([b["adj"], adjacent[seg]])
        self._blocks = new
        self._last_row_end = int(end[-1])

    @property
    def joint_posterior(self) -> Normal:
        r"""Joint, lag-aware posterior of the rows so far (streaming :func:`sandwich_posterior`).

        Equal (to round-off) to ``sandwich_posterior(D1, D2, self, block=joint_block)`` on
        all rows absorbed, from the stored block Gram matrices and boundary rows: the
        score sum of a block is a function of its Gram matrix,
        :math:`\sum_i g_i = -C_{[:m,:]} t / b + (t^T C t / b^2) (\Sigma t)_{[:m]}`.

        Raises
        ------
        ValueError
            If the estimator was built without ``joint_block``, no row was absorbed, a
            surrogate is not positive definite, or :math:`J` is not positive definite.
        """
        if not self._jb:
            raise ValueError("build the estimator with `joint_block` to get the joint posterior")
        b = self._blocks
        if b["C1"].shape[0] == 0:
            raise ValueError("no rows yet")
        idx = list(EQ1_PARAMS)
        G = _block_scores(b["C2"], self._eq2.estimate, self._eq2.Sigma)
        G[:, idx] += _block_scores(b["C1"], self._eq1.estimate, self._eq1.Sigma)
        J = G.T @ G
        a = np.flatnonzero(b["adj"][1:]) + 1  # block a starts adjacent to block a - 1
        if a.size:
            gl = _scores(b["last2"][a - 1], self._eq2.estimate, self._eq2.Sigma)
            gl[:, idx] += _scores(b["last1"][a - 1], self._eq1.estimate, self._eq1.Sigma)
            gf = _scores(b["first2"][a], self._eq2.estimate, self._eq2.Sigma)
            gf[:, idx] += _scores(b["first1"][a], self._eq1.estimate, self._eq1.Sigma)
            C = gl.T @ gf
            Jc = J + C + C.T
            if _is_pd(Jc):
                J = Jc
        return _sandwich_from_J(self, J)

    def _run_numpy(self, sig: np.ndarray, record_every: int) -> Trajectory:
        snapshot = self.state_dict()
        k_e = math.pi / self._pole_pitch
        mid = self._form == "midpoint"
        rec: list[list[np.ndarray]] = []
        try:
            for s in sig:
                self._n += 1
                if not np.all(np.isfinite(s)):
                    self._n_skipped += 1
                    self._has_prev = False
                else:
                    if self._has_prev:
                        d1, d2 = _rows(self._prev, s, self._T_s, k_e, mid)
                        self._eq1.update(d1)
                        self._eq2.update(d2)
                        self._n_rows += 1
                    self._prev = s.copy()
                    self._has_prev = True
                if record_every > 0 and self._n % record_every == 0:
                    rec.append(self._record())
        except BaseException:
            self._load(snapshot)
            raise
        if not rec:
            return Trajectory._concat([])
        cols = [np.array(c) for c in zip(*rec, strict=True)]
        return Trajectory(*cols)

    def _record(self) -> list[np.ndarray]:
        q1, q2 = self.surrogates
        nan3, nan4 = np.full(3, np.nan), np.full(4, np.nan)
        try:
            post = self.posterior
            mean, sd = post.mean, post.std
        except ValueError:
            mean, sd = nan4, nan4
        return [
            np.int64(self._n), mean, sd,
            self._eq1.estimate, nan3 if q1 is None else q1.std,
            self._eq2.estimate, nan4 if q2 is None else q2.std,
        ]  # fmt: skip

    def _run_numba(self, sig: np.ndarray, record_every: int) -> Trajectory:
        try:
            from . import _kernel
        except ImportError as exc:  # numba missing
            raise ImportError(
                f"backend='numba' needs numba ({exc}); install it or pass backend='numpy'"
            ) from exc

        s1, s2 = self._eq1.state_dict(), self._eq2.state_dict()
        a1 = {k: np.array(s1[k]) for k in ("theta", "Sigma", "P", "R", "Rp", "precision")}
        a2 = {k: np.array(s2[k]) for k in ("theta", "Sigma", "P", "R", "Rp", "precision")}
        counts = np.array([self._n, self._n_rows, self._n_skipped, s1["n_resync"],
                           s2["n_resync"]], dtype=np.int64)  # fmt: skip
        prev = self._prev.copy()
        has_prev = np.array([self._has_prev])
        if self._prior is not None:
            pp, pe, hp = self._prior.precision, self._prior.precision @ self._prior.mean, True
        else:
            pp, pe, hp = np.zeros((4, 4)), np.zeros(4), False
        M = sig.shape[0]
        K = 0 if record_every <= 0 else (self._n + M) // record_every - self._n // record_every
        out = [np.empty(K, dtype=np.int64), *(np.empty((K, w)) for w in (4, 4, 3, 3, 4, 4))]
        status, idx, n_rec = _kernel.run_block(
            sig, prev, has_prev, self._T_s, math.pi / self._pole_pitch, self._form == "midpoint",
            s1["forgetting"], s1["forget_prior"],
            a1["theta"], a1["Sigma"], a1["P"], a1["R"], a1["Rp"], a1["precision"],
            a2["theta"], a2["Sigma"], a2["P"], a2["R"], a2["Rp"], a2["precision"],
            counts, pp, pe, hp, int(record_every), *out,
        )  # fmt: skip
        if status != 0:
            raise FloatingPointError(
                f"sample {self._n + int(idx)}: {_kernel.STATUS_MESSAGES[int(status)]}; "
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
            "joint_block": self._jb, "last_row_end": self._last_row_end,
        }  # fmt: skip
        for k, v in self._blocks.items():
            out[f"blocks.{k}"] = v.copy()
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
            If the state belongs to another algorithm or format or misses entries.
        """
        if not isinstance(state, Mapping):
            raise ValueError(f"`state` must be a mapping; got {type(state).__name__}")
        alg = state.get("algorithm")
        alg = None if alg is None else str(np.asarray(alg))
        if alg != cls.algorithm:
            raise ValueError(f"`state` is a state of {alg!r}, not of {cls.algorithm!r}")
        if int(np.asarray(state.get("format", -1))) != STATE_FORMAT:
            raise ValueError(f"`state` has format {state.get('format')!r}; expected {STATE_FORMAT}")
        self = cls.__new__(cls)
        self._load(state)
        return self

    def _load(self, state: Mapping[str, Any]) -> None:
        own = ("T_s", "pole_pitch", "form", "nonfinite", "backend", "prev", "has_prev", "n",
               "n_rows", "n_skipped", "has_prior", "prior_mean", "prior_cov", "joint_block",
               "last_row_end", *(f"blocks.{k}" for k in _empty_blocks()))  # fmt: skip
        missing = [k for k in own if k not in state]
        if missing:
            raise ValueError(f"`state` misses entries {missing}")
        eqs = {}
        for name in ("eq1", "eq2"):
            sub = {k[len(name) + 1 :]: v for k, v in state.items() if k.startswith(name + ".")}
            eqs[name] = BRGTLS.from_state_dict(sub)
        self._T_s = float(state["T_s"])
        self._pole_pitch = float(state["pole_pitch"])
        self._form = _choice(str(np.asarray(state["form"])), FORMS, "state['form']")
        self._nonfinite = _choice(str(np.asarray(state["nonfinite"])), ("skip", "raise"),
                                  "state['nonfinite']")  # fmt: skip
        self._backend = _choice(str(np.asarray(state["backend"])), BACKENDS, "state['backend']")
        prev = np.array(state["prev"], dtype=np.float64)
        if prev.shape != (5,):
            raise ValueError(f"`state['prev']` must have shape (5,); got {prev.shape}")
        self._prev = prev
        self._has_prev = bool(state["has_prev"])
        self._n, self._n_rows = int(state["n"]), int(state["n_rows"])
        self._n_skipped = int(state["n_skipped"])
        self._prior = (
            Normal(np.array(state["prior_mean"]), np.array(state["prior_cov"]))
            if bool(state["has_prior"])
            else None
        )
        self._eq1, self._eq2 = eqs["eq1"], eqs["eq2"]
        self._jb = int(state["joint_block"])
        self._last_row_end = int(state["last_row_end"])
        blocks = {}
        for k, v in _empty_blocks().items():
            arr = np.array(state[f"blocks.{k}"], dtype=v.dtype)
            if arr.shape[1:] != v.shape[1:]:
                raise ValueError(f"`state['blocks.{k}']` must have shape (K, *{v.shape[1:]})")
            blocks[k] = arr
        self._blocks = blocks

    def __repr__(self) -> str:
        return (
            f"PMLSMRGTLS(n_samples={self._n}, n_rows={self._n_rows}, "
            f"n_skipped={self._n_skipped}, backend={self._backend!r}, form={self._form!r})"
        )


# ---------------------------------------------------------------------- helpers
def _positive(value: float, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"`{name}` must be a finite positive number; got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"`{name}` must be a finite positive number; got {value!r}")
    return v


def _choice(value: str, options: tuple[str, ...], name: str) -> str:
    if value not in options:
        raise ValueError(f"`{name}` must be one of {options}; got {value!r}")
    return value


def _covariances(noise_cov, data, T_s, pole_pitch, form):
    S = as_noise_cov(noise_cov)
    if isinstance(data, MeasurementRecord):
        sig = data.signals()
        T_s = data.T_s if T_s is None else T_s
        pole_pitch = data.pole_pitch if pole_pitch is None else pole_pitch
    else:
        sig = np.asarray(data, dtype=np.float64)
        if sig.ndim != 2 or sig.shape[1] != 5:
            raise ValueError(f"`data` must have shape (N, 5); got {sig.shape}")
    if T_s is None:
        raise ValueError("`T_s` is required (the data do not give it)")
    if pole_pitch is None:
        raise ValueError("`pole_pitch` is required (the data do not give it)")
    T_s, pole_pitch = _positive(T_s, "T_s"), _positive(pole_pitch, "pole_pitch")
    fin = sig[np.all(np.isfinite(sig), axis=1)]
    sc = synthesized_covariance(S, fin, T_s=T_s, pole_pitch=pole_pitch, form=form,
                                signals="measured")  # fmt: skip
    return sc, T_s, pole_pitch


def _empty_blocks() -> dict[str, np.ndarray]:
    return {
        "C1": np.zeros((0, 4, 4)), "C2": np.zeros((0, 5, 5)), "first1": np.zeros((0, 4)),
        "first2": np.zeros((0, 5)), "last1": np.zeros((0, 4)), "last2": np.zeros((0, 5)),
        "adj": np.zeros(0, dtype=bool),
    }  # fmt: skip


def _rows_many(prev: np.ndarray, curr: np.ndarray, T_s: float, k_e: float, midpoint: bool):
    """:func:`_rows` for many intervals, ``(K, 5)`` each -> ``(K, 4)``, ``(K, 5)``."""
    if midpoint:
        i_d, i_q = 0.5 * (prev[:, 0] + curr[:, 0]), 0.5 * (prev[:, 1] + curr[:, 1])
        u_d, u_q = prev[:, 2], prev[:, 3]
    else:
        i_d, i_q, u_d, u_q = curr[:, 0], curr[:, 1], curr[:, 2], curr[:, 3]
    inv_T = 1.0 / T_s
    dl = curr[:, 4] - prev[:, 4]
    D1 = np.stack([inv_T * (curr[:, 0] - prev[:, 0]), (-k_e * inv_T) * i_q * dl, i_d, u_d], 1)
    D2 = np.stack([(k_e * inv_T) * i_d * dl, inv_T * (curr[:, 1] - prev[:, 1]), i_q,
                   (k_e * inv_T) * dl, u_q], 1)  # fmt: skip
    return D1, D2


def _block_scores(C: np.ndarray, theta: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Score sums of blocks with Gram matrices ``C`` (K, n, n), shape ``(K, m)``."""
    t = np.append(theta, -1.0)
    St = S @ t
    b = float(t @ St)
    Ct = C @ t
    q = Ct @ t
    return -Ct[:, :-1] / b + (q / (b * b))[:, None] * St[None, :-1]


# ---------------------------------------------------------------------- sandwich
def _scores(D: np.ndarray, theta: np.ndarray, S: np.ndarray) -> np.ndarray:
    r"""Per-row gradients of :math:`-\tfrac12 (d_i^T t)^2 / t^T\Sigma t`, shape ``(N, m)``."""
    t = np.append(theta, -1.0)
    r = D @ t
    St = S @ t
    b = float(t @ St)
    return -(r / b)[:, None] * D[:, :-1] + (r * r / (b * b))[:, None] * St[None, :-1]


def _batch_means(g: np.ndarray, consecutive: np.ndarray | None, block: int | None) -> np.ndarray:
    """``Var(sum_i g_i)`` of 1-dependent scores by batch means with boundary terms.

    Blocks of ``block`` consecutive rows (also split where rows are not consecutive):
    ``J = sum_b G_b G_b' + sum_(b, b+1 adjacent) (g_l g_f' + g_f g_l')`` with ``G_b`` the
    block sums and ``g_l``, ``g_f`` the last row of a block and the first of the next
    (the only correlated pair across a boundary), which is unbiased for 1-dependent rows.
    If that is not positive definite the boundary terms are dropped (conservative).
    """
    N = g.shape[0]
    c = np.ones(max(N - 1, 0), dtype=bool) if consecutive is None else np.asarray(consecutive, bool)
    if c.shape != (max(N - 1, 0),):
        raise ValueError(f"`consecutive` must have shape ({N - 1},); got {c.shape}")
    B = max(2, round(math.sqrt(N))) if block is None else int(block)
    if B < 1:
        raise ValueError(f"`block` must be a positive int; got {block!r}")
    # block id: a new block every B rows and after every gap
    starts = np.zeros(N, dtype=bool)
    starts[0] = True
    starts[np.arange(B, N, B)] = True
    starts[1:] |= ~c
    bid = np.cumsum(starts) - 1
    G = np.zeros((int(bid[-1]) + 1, g.shape[1]))
    np.add.at(G, bid, g)
    J = G.T @ G
    inner = np.flatnonzero(starts[1:] & c)  # boundaries between adjacent rows i, i + 1
    if inner.size:
        C = g[inner].T @ g[inner + 1]
        Jc = J + C + C.T
        if _is_pd(Jc):
            return Jc
    return J


def sandwich_posterior(
    D1: ArrayLike,
    D2: ArrayLike,
    estimator: PMLSMRGTLS,
    *,
    weights: ArrayLike | None = None,
    consecutive: ArrayLike | None = None,
    block: int | None = None,
) -> Normal:
    r"""Posterior with the joint, lag-aware (sandwich) likelihood covariance.

    Parameters
    ----------
    D1 : array_like, shape (N, 4)
        The ``d_1`` rows the estimator absorbed, in order.
    D2 : array_like, shape (N, 5)
        The ``d_2`` rows.
    estimator : PMLSMRGTLS
        After absorbing them (its surrogates must be positive definite).
    weights : array_like, shape (N,), optional
        Forgetting weights of the rows (default 1; :math:`\lambda^{N-1-i}` with
        forgetting).
    consecutive : array_like of bool, shape (N - 1,), optional
        Whether rows ``i`` and ``i + 1`` share a sample (default all; ``False`` across a
        skipped sample).
    block : int, optional
        Rows per batch, default ``round(sqrt(N))``.

    Returns
    -------
    Normal
        :math:`\mathcal N(\mu, \Lambda^{-1})`, :math:`\Lambda = H J^{-1} H + \Sigma_p^{-1}`,
        :math:`\mu = \Lambda^{-1}(H J^{-1} H \hat\theta_L + \Sigma_p^{-1}\mu_p)` with
        :math:`H = P^T H_1 P + H_2` the summed Laplace precisions,
        :math:`\hat\theta_L = H^{-1}(P^T H_1 \hat\theta_1 + H_2 \hat\theta_2)` the fused
        likelihood mode and

        .. math::

            J = \sum_b G_b G_b^T + \sum_{b} (g_{l(b)} g_{f(b+1)}^T + g_{f(b+1)} g_{l(b)}^T),
            \qquad g_i = w_i (P^T s_{1,i} + s_{2,i}),

        the batch-means estimate of :math:`\operatorname{Var}\sum_i g_i` (blocks
        :math:`b` of ``block`` consecutive rows with sums :math:`G_b`; the boundary terms
        pair the last row of a block with the first of the next, the only correlated
        pair across a boundary), where :math:`s_{j,i}` is the score of row i of equation
        j at :math:`\hat\theta_j`.

    Raises
    ------
    ValueError
        If the shapes do not match, a surrogate is not positive definite, or :math:`J`
        is not positive definite.

    Notes
    -----
    :math:`H^{-1} J H^{-1}` is the sampling covariance of :math:`\hat\theta_L` when the
    rows are 1-dependent (consecutive rows share one sample) and the two equations'
    noises correlate; with independent rows and equations and the right noise model
    :math:`J \approx H` and the ordinary product of Algorithm 6 is recovered. A plain
    lag-1 (Newey-West) estimate is not used: the scores' lag-1 correlation is close to
    -1/2 (the dominant residual noise is a differenced current noise), so
    :math:`\Gamma_0 + 2\Gamma_1` is a small difference of large terms and its estimate
    is often indefinite; batch means are positive semi-definite by construction.
    """
    D1 = _validate.as_finite_array(D1, "D1", ndim=2)
    D2 = _validate.as_finite_array(D2, "D2", ndim=2)
    if D1.shape[1] != 4 or D2.shape != (D1.shape[0], 5):
        raise ValueError(f"`D1`, `D2` must have shapes (N, 4), (N, 5); got {D1.shape}, {D2.shape}")
    N = D1.shape[0]
    q1, q2 = estimator.surrogates
    if q1 is None or q2 is None:
        raise ValueError("both surrogate precisions must be positive definite")
    e1, e2 = estimator._eq1, estimator._eq2
    idx = list(EQ1_PARAMS)
    g = _scores(D2, e2.estimate, e2.Sigma)
    g[:, idx] += _scores(D1, e1.estimate, e1.Sigma)
    if weights is not None:
        w = _validate.as_finite_array(weights, "weights", ndim=1)
        if w.shape != (N,):
            raise ValueError(f"`weights` must have shape ({N},); got {w.shape}")
        g = g * w[:, None]
    J = _batch_means(g, consecutive, block)
    return _sandwich_from_J(estimator, J)


def _sandwich_from_J(estimator: PMLSMRGTLS, J: np.ndarray) -> Normal:  # noqa: N802
    """Fuse the sandwich likelihood ``N(theta_L, H^-1 J H^-1)`` with the prior."""
    q1, q2 = estimator.surrogates
    if q1 is None or q2 is None:
        raise ValueError("both surrogate precisions must be positive definite")
    idx = list(EQ1_PARAMS)
    H1, H2 = q1.precision, q2.precision
    H = H2.copy()
    H[np.ix_(idx, idx)] += H1
    eta = H2 @ q2.mean
    eta[idx] += H1 @ q1.mean
    theta_L = np.linalg.solve(H, eta)
    try:
        Jinv = np.linalg.inv(np.linalg.cholesky(J))
    except np.linalg.LinAlgError:
        raise ValueError("the score covariance J is not positive definite") from None
    B = Jinv @ H
    info = B.T @ B  # H J^-1 H
    lik = Normal.from_precision(theta_L, 0.5 * (info + info.T))
    prior = estimator.prior
    return lik if prior is None else fuse(lik, prior)


# ---------------------------------------------------------------------- batch entry
@dataclass(frozen=True)
class IdentificationResult:
    """Outcome of :func:`identify`.

    Attributes
    ----------
    posterior : Normal
        Fused posterior (Algorithm 6) after the last sample.
    surrogates : tuple
        ``(q_1, q_2)`` Laplace surrogate likelihoods (``q_1`` over ``[L_d, L_q, R]``;
        ``None`` where not positive definite).
    trajectory : Trajectory
        Records every ``record_every`` samples (and after the last).
    estimator : PMLSMRGTLS
        The estimator after the record (can continue streaming).
    Sigma_1, Sigma_2 : numpy.ndarray
        The synthesized-measurement covariances used.
    joint : Normal or None
        :func:`sandwich_posterior` when ``joint=True``.
    n_skipped : int
        Non-finite samples skipped.
    """

    posterior: Normal
    surrogates: tuple[Normal | None, Normal | None]
    trajectory: Trajectory
    estimator: PMLSMRGTLS
    Sigma_1: np.ndarray
    Sigma_2: np.ndarray
    joint: Normal | None
    n_skipped: int

    def summary(self) -> dict[str, dict[str, Any]]:
        """Per-parameter ``map``, ``sd``, ``interval95`` (SI units) of :attr:`posterior`.

        Returns
        -------
        dict
            ``{name: {"map": float, "sd": float, "interval95": [low, high]}}`` for
            ``L_d, L_q, R, Psi_PM``; with ``joint``, also ``"joint_sd"`` and
            ``"joint_interval95"``.
        """
        return summarize(self.posterior, self.joint)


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
    prior: Normal | None | Literal["table_7_1"] = "table_7_1",
    theta0: ArrayLike | None = None,
    form: Literal["midpoint", "euler"] = "midpoint",
    forgetting: float = 1.0,
    record_every: int = 100,
    backend: Literal["numba", "numpy"] = "numba",
    nonfinite: Literal["skip", "raise"] = "skip",
    joint: bool = False,
    chunk: int = 20_000,
    progress: Callable[[int], None] | None = None,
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
        ``signals="measured"``).
    prior : Normal, None or "table_7_1", optional
        Normal prior over ``[L_d, L_q, R, Psi_PM]``; default eq. (7.26) for the Tab. 7.1
        motor (:func:`table_7_1_prior`).
    theta0 : array_like, shape (4,), optional
        Starting point of both B-RGTLS; default the prior mean (required without one).
    form : {"midpoint", "euler"}, optional
        Synthesized-measurement form.
    forgetting : float, optional
        :math:`\lambda \in (0, 1]`.
    record_every : int, optional
        Trajectory record period in samples (0: only the end).
    backend : {"numba", "numpy"}, optional
        Compiled kernel or numpy reference.
    nonfinite : {"skip", "raise"}, optional
        Handling of non-finite samples (counted in ``n_skipped``).
    joint : bool, optional
        Also compute :func:`sandwich_posterior` (joint, lag-aware covariance).
    chunk : int, optional
        Samples per kernel call (between ``progress`` callbacks).
    progress : callable, optional
        Called with the number of samples done after every chunk.

    Returns
    -------
    IdentificationResult
        Posterior, surrogates, trajectory, estimator, covariances.

    Raises
    ------
    ValueError
        For missing ``T_s`` / ``pole_pitch`` / ``noise_cov``, ``T_s <= 0``, an indefinite
        ``noise_cov`` (e.g. eq. 7.27), bad shapes, or as :class:`PMLSMRGTLS`.
    """
    if isinstance(data, MeasurementRecord):
        sig = data.signals()
        noise_cov = data.noise_cov if noise_cov is None else noise_cov
    else:
        sig = np.asarray(data, dtype=np.float64)
    if noise_cov is None:
        raise ValueError("`noise_cov` is required (the data do not give it)")
    if isinstance(prior, str):
        if prior != "table_7_1":
            raise ValueError(f"`prior` must be a Normal, None or 'table_7_1'; got {prior!r}")
        prior = table_7_1_prior()
    if isinstance(record_every, bool) or int(record_every) != record_every or record_every < 0:
        raise ValueError(f"`record_every` must be a non-negative int; got {record_every!r}")
    sc, T_s, pole_pitch = _covariances(noise_cov, data if isinstance(data, MeasurementRecord)
                                       else sig, T_s, pole_pitch, form)  # fmt: skip
    est = PMLSMRGTLS(sc.Sigma_1, sc.Sigma_2, T_s=T_s, pole_pitch=pole_pitch, prior=prior,
                     theta0=theta0, form=form, forgetting=forgetting, nonfinite=nonfinite,
                     backend=backend)  # fmt: skip
    if nonfinite == "raise":  # fail before any work
        bad = ~np.isfinite(sig)
        if bad.any():
            k, c = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"`data` must be finite; sample {k}, channel {CHANNELS[c]!r} is "
                f"{sig[k, c]!r} (pass nonfinite='skip' to skip such samples)"
            )
    parts = []
    chunk = max(1, int(chunk))
    for start in range(0, sig.shape[0], chunk):
        parts.append(est._run(sig[start : start + chunk], int(record_every)))
        if progress is not None:
            progress(min(start + chunk, sig.shape[0]))
    traj = Trajectory._concat(parts)
    if traj.index.size == 0 or traj.index[-1] != est.n_samples:
        last = Trajectory(*(np.asarray(v)[None] for v in est._record()))
        traj = Trajectory._concat([traj, last])
    post = est.posterior
    joint_post = None
    if joint:
        joint_post = _joint(sig, est, forgetting)
    return IdentificationResult(
        posterior=post, surrogates=est.surrogates, trajectory=traj, estimator=est,
        Sigma_1=sc.Sigma_1, Sigma_2=sc.Sigma_2, joint=joint_post, n_skipped=est.n_skipped,
    )  # fmt: skip


def _joint(sig: np.ndarray, est: PMLSMRGTLS, forgetting: float) -> Normal:
    """Rows of consecutive finite samples, their adjacency, weights -> sandwich posterior."""
    fin = np.all(np.isfinite(sig), axis=1)
    pair = fin[:-1] & fin[1:]
    safe = np.where(fin[:, None], sig, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        D1, D2 = synthesize(safe, T_s=est.T_s, pole_pitch=est.pole_pitch, form=est.form)
    D1, D2 = D1[pair], D2[pair]
    pos = np.flatnonzero(pair)
    consecutive = np.diff(pos) == 1
    n = D1.shape[0]
    w = None if forgetting == 1.0 else forgetting ** np.arange(n - 1, -1, -1, dtype=np.float64)
    return sandwich_posterior(D1, D2, est, weights=w, consecutive=consecutive)


# ---------------------------------------------------------------------- plots
_UNITS = {"L_d": ("uH", 1e6), "L_q": ("uH", 1e6), "R": ("mOhm", 1e3), "Psi_PM": ("mWb", 1e3)}


def plot_trajectory(result: IdentificationResult, *, truth: ArrayLike | None = None, T_s=None):
    """Evolution of the MAP with 95% bands and the two surrogates (thesis Fig. 7.9).

    Parameters
    ----------
    result : IdentificationResult
        From :func:`identify`.
    truth : array_like, shape (4,), optional
        True parameters (drawn as a dashed line).
    T_s : float, optional
        Sampling period for a time axis in seconds (default: the estimator's).

    Returns
    -------
    matplotlib.figure.Figure
        Four panels, one per parameter, in display units (uH, mOhm, mWb).
    """
    import matplotlib.pyplot as plt

    tr = result.trajectory
    T = result.estimator.T_s if T_s is None else T_s
    t = tr.index * T
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    th = None if truth is None else np.asarray(truth, dtype=float)
    for j, (ax, name) in enumerate(zip(axes.ravel(), THETA_NAMES, strict=True)):
        unit, f = _UNITS[name]
        m, s = tr.mean[:, j] * f, tr.sd[:, j] * f
        ax.fill_between(t, m - 1.96 * s, m + 1.96 * s, color="C3", alpha=0.2, lw=0,
                        label="posterior 95%")  # fmt: skip
        ax.plot(t, m, color="C3", lw=1.4, label="posterior MAP")
        if j < 3:
            ax.plot(t, tr.theta_1[:, j] * f, color="C2", lw=0.8, label="eq. 1 surrogate")
        ax.plot(t, tr.theta_2[:, j] * f, color="C0", lw=0.8, label="eq. 2 surrogate")
        if th is not None:
            ax.axhline(th[j] * f, color="k", ls="--", lw=1, label="true")
        fin = np.isfinite(m)
        if fin.any():
            lo = np.nanmin(m[fin] - 4 * s[fin])
            hi = np.nanmax(m[fin] + 4 * s[fin])
            ref = [v for v in (lo, hi) if np.isfinite(v)]
            if ref and th is not None:
                ref += [th[j] * f * 0.5, th[j] * f * 1.6]
            if ref:
                ax.set_ylim(min(ref), max(ref))
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle("PMLSM-RGTLS: MAP evolution with 95% bands (cf. thesis Fig. 7.9)")
    fig.tight_layout()
    return fig


def plot_surrogates(result: IdentificationResult, *, truth: ArrayLike | None = None):
    """Marginal surrogate likelihoods, prior and posterior per parameter (thesis Fig. 7.8).

    Parameters
    ----------
    result : IdentificationResult
        From :func:`identify`.
    truth : array_like, shape (4,), optional
        True parameters.

    Returns
    -------
    matplotlib.figure.Figure
        Four panels; every density scaled to a peak of 1 as in the thesis.
    """
    import matplotlib.pyplot as plt

    q1, q2 = result.surrogates
    prior = result.estimator.prior
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5))
    th = None if truth is None else np.asarray(truth, dtype=float)
    curves = [("eq. 1 surrogate", q1, "C2", list(EQ1_PARAMS)), ("eq. 2 surrogate", q2, "C0", None),
              ("prior", prior, "0.5", None), ("posterior (Alg. 6)", result.posterior, "C3", None),
              ("posterior (joint)", result.joint, "C1", None)]  # fmt: skip
    for j, (ax, name) in enumerate(zip(axes.ravel(), THETA_NAMES, strict=True)):
        unit, f = _UNITS[name]
        post = result.posterior
        c, s = post.mean[j], post.std[j]
        x = np.linspace(c - 8 * s, c + 8 * s, 600)
        if th is not None:
            x = np.linspace(min(x[0], th[j] - 2 * s), max(x[-1], th[j] + 2 * s), 600)
        for label, q, color, idx in curves:
            if q is None or (idx is not None and j not in idx):
                continue
            k = j if idx is None else idx.index(j)
            mu, sd = q.mean[k], q.std[k]
            ax.plot(x * f, np.exp(-0.5 * ((x - mu) / sd) ** 2), color=color, label=label)
        if th is not None:
            ax.axvline(th[j] * f, color="k", ls="--", lw=1, label="true")
        ax.set_xlabel(f"{name} [{unit}]")
        ax.set_ylabel("scaled density")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Surrogate likelihoods, prior and posterior (cf. thesis Fig. 7.8)")
    fig.tight_layout()
    return fig


# ``bingham_bayes.pmlsm.identify(...)`` calls :func:`identify` and stays this module.
_callable_module.make_callable(__name__, identify)
