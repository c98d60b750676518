r"""Synthesized measurements ``d_1``, ``d_2`` and their moment-matched covariances.

The voltage equations (3.12)-(3.13) are linear in ``theta = [L_d, L_q, R, Psi_PM]``
(eq. (3.16) with its typos fixed: the third parameter is ``R``, not ``R i_d``):

.. math::

    u_d &= L_d \dot i_d - L_q \tfrac{\pi}{\tau_s} i_q v + R i_d, \\
    u_q &= L_d \tfrac{\pi}{\tau_s} i_d v + L_q \dot i_q + R i_q
           + \Psi_{PM} \tfrac{\pi}{\tau_s} v.

One row per sampling interval ``[k-1, k]``, ``k = 1..N-1``, output last:

- ``D1`` rows ``[x_1; y_1] = [Di_d/T_s, -(pi/tau_s) i_q Dl/T_s, i_d, u_d]`` for the
  sub-vector ``theta[EQ1_PARAMS] = [L_d, L_q, R]`` (eq. (4.45) without its zero entry),
- ``D2`` rows ``[x_2; y_2] = [(pi/tau_s) i_d Dl/T_s, Di_q/T_s, i_q, (pi/tau_s) Dl/T_s,
  u_q]`` for ``theta[EQ2_PARAMS] = theta`` (eq. (4.55) with ``(i_q(k) - i_q(k-1))/T_s``
  read as one fraction: five entries),

with ``Dx = x(k) - x(k-1)``. Two forms:

- ``"euler"`` (the thesis, eqs. (3.17)-(3.20)): currents and voltages at sample ``k``;
- ``"midpoint"``: currents ``(i(k) + i(k-1))/2`` and the voltage ``u(k-1)`` that was held
  over the interval (zero-order hold). The differences are then central differences at
  the interval's midpoint and the noise-free equation error is second order in ``T_s``.

``pole_pitch`` must be in the unit of the position ``l`` (mm for linear records, rad with
``pi / p_p`` for rotary ones): only ``pi / tau_s * Dl``, the electrical angle step,
enters.

Moments (derivation)
--------------------
Let ``s(k) = [i_d, i_q, u_d, u_q, l](k) = sbar(k) + e(k)`` with ``e(k) ~ N(0, S)``
independent between samples (eq. (4.41) with its full 5 x 5 covariance ``S``: the
correlations between currents, voltages and position that the thesis drops in (4.44) are
kept). A row depends on ``rho = [s(k-1); s(k)] = rhobar + eps``,
``eps ~ N(0, Sigma_rho = blockdiag(S, S))``. Every entry of a row is a product

.. math:: d_j = c_j (\alpha_j + a_j^T \varepsilon)(\beta_j + b_j^T \varepsilon)

of two affine forms (a linear entry has ``b_j = 0``, ``beta_j = 1``), where ``alpha_j``,
``beta_j`` are the forms at ``rhobar``. Gaussian odd moments vanish and Isserlis'
theorem gives the fourth moments, so the first two moments are exact:

.. math::

    \mathbb{E} d_j &= c_j (\alpha_j \beta_j + a_j^T \Sigma_\rho b_j), \\
    \operatorname{Cov}(d_j, d_l) &= c_j c_l \big[ g_j^T \Sigma_\rho g_l
        + (a_j^T \Sigma_\rho a_l)(b_j^T \Sigma_\rho b_l)
        + (a_j^T \Sigma_\rho b_l)(b_j^T \Sigma_\rho a_l) \big],
    \quad g_j = \alpha_j b_j + \beta_j a_j .

With the thesis's block structure (only ``sigma_idiq`` and ``sigma_uduq`` off the
diagonal) and the Euler form these reduce to eqs. (4.54) / (7.16) and (4.63) / (7.17)
with ``Dl_0`` the mean of ``l(k) - l(k-1)``; the thesis's (7.18) defines it with the
opposite sign, which (4.63) matches and (4.54) does not. The term
``c_j a_j^T Sigma_rho b_j`` is a bias of the mean: non-zero in the Euler form when the
current and position noises correlate, zero in the midpoint form. Consecutive rows share
one sample, so they are correlated; :func:`row_moments` also returns that lag-1
covariance (the EIV model of the thesis treats rows as independent).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from .. import _validate
from .model import CHANNELS, MeasurementRecord, as_noise_cov

__all__ = [
    "FORMS",
    "THETA_NAMES",
    "EQ1_PARAMS",
    "EQ2_PARAMS",
    "synthesize",
    "record_covariances",
    "EQ1_COLUMNS",
    "EQ2_COLUMNS",
    "row_moments",
    "RowMoments",
    "synthesized_covariance",
    "SynthesizedCovariance",
    "operating_point",
]

Form = Literal["euler", "midpoint"]
#: The synthesized-measurement forms.
FORMS: tuple[str, ...] = ("euler", "midpoint")
#: Names of the entries of ``theta``.
THETA_NAMES: tuple[str, ...] = ("L_d", "L_q", "R", "Psi_PM")
#: Indices into ``theta`` of the regressors of ``D1`` (``Psi_PM`` does not enter).
EQ1_PARAMS: tuple[int, ...] = (0, 1, 2)
#: Indices into ``theta`` of the regressors of ``D2``.
EQ2_PARAMS: tuple[int, ...] = (0, 1, 2, 3)
_N1, _N2 = len(EQ1_PARAMS) + 1, len(EQ2_PARAMS) + 1
_CH = {c: j for j, c in enumerate(CHANNELS)}


@dataclass(frozen=True)
class _Entries:
    """Entries ``d_j = c_j (p_j' r)(q_j' r)`` with ``r = [s(k-1); s(k); 1]`` (11,)."""

    c: np.ndarray  # (9,)
    P: np.ndarray  # (9, 11)
    Q: np.ndarray  # (9, 11)


def _entries(form: str, T_s: float, pole_pitch: float) -> _Entries:
    if form not in FORMS:
        raise ValueError(f"`form` must be one of {FORMS}; got {form!r}")
    eye = np.eye(11)

    def prev(ch: str) -> np.ndarray:
        return eye[_CH[ch]]

    def curr(ch: str) -> np.ndarray:
        return eye[5 + _CH[ch]]

    one = eye[10]
    if form == "euler":
        i_d, i_q, u_d, u_q = curr("i_d"), curr("i_q"), curr("u_d"), curr("u_q")
    else:
        i_d = 0.5 * (prev("i_d") + curr("i_d"))
        i_q = 0.5 * (prev("i_q") + curr("i_q"))
        u_d, u_q = prev("u_d"), prev("u_q")
    d_id = curr("i_d") - prev("i_d")
    d_iq = curr("i_q") - prev("i_q")
    d_l = curr("l") - prev("l")
    k = math.pi / pole_pitch
    rows = [
        # equation 1: u_d = L_d di_d/dt - L_q (pi/tau) i_q v + R i_d
        (1.0 / T_s, d_id, one),
        (-k / T_s, i_q, d_l),
        (1.0, i_d, one),
        (1.0, u_d, one),
        # equation 2: u_q = L_d (pi/tau) i_d v + L_q di_q/dt + R i_q + Psi (pi/tau) v
        (k / T_s, i_d, d_l),
        (1.0 / T_s, d_iq, one),
        (1.0, i_q, one),
        (k / T_s, d_l, one),
        (1.0, u_q, one),
    ]
    return _Entries(
        c=np.array([r[0] for r in rows]),
        P=np.stack([r[1] for r in rows]),
        Q=np.stack([r[2] for r in rows]),
    )


def _as_signals(
    data: MeasurementRecord | ArrayLike,
    T_s: float | None,
    pole_pitch: float | None,
    name: str = "data",
) -> tuple[np.ndarray, float, float]:
    """Signals ``(N, 5)``, ``T_s`` and pole pitch from a record or an array."""
    if isinstance(data, MeasurementRecord):
        sig = data.signals()
        T_s = data.T_s if T_s is None else T_s
        pole_pitch = data.pole_pitch if pole_pitch is None else pole_pitch
    else:
        sig = _validate.as_finite_array(data, name, ndim=2)
        if sig.shape[1] != 5:
            raise ValueError(
                f"`{name}` must have shape (N, 5) (columns {', '.join(CHANNELS)}); "
                f"got shape {sig.shape}"
            )
    if sig.shape[0] < 2:
        raise ValueError(f"`{name}` must hold at least 2 samples; got {sig.shape[0]}")
    if T_s is None:
        raise ValueError("`T_s` is required when `data` is not a MeasurementRecord")
    if pole_pitch is None:
        raise ValueError("`pole_pitch` is required (the record does not give it)")
    T_s, pole_pitch = float(T_s), float(pole_pitch)
    if not math.isfinite(T_s) or T_s <= 0.0:
        raise ValueError(f"`T_s` must be a finite positive number; got {T_s!r}")
    if not math.isfinite(pole_pitch) or pole_pitch <= 0.0:
        raise ValueError(f"`pole_pitch` must be a finite positive number; got {pole_pitch!r}")
    return sig, T_s, pole_pitch


def _pairs(sig: np.ndarray) -> np.ndarray:
    """``r = [s(k-1); s(k); 1]`` for ``k = 1..N-1``, shape ``(N-1, 11)``."""
    return np.concatenate([sig[:-1], sig[1:], np.ones((sig.shape[0] - 1, 1))], axis=1)


def synthesize(
    data: MeasurementRecord | ArrayLike,
    *,
    T_s: float | None = None,
    pole_pitch: float | None = None,
    form: Form = "midpoint",
) -> tuple[np.ndarray, np.ndarray]:
    """Synthesized measurements ``D1``, ``D2`` (eqs. (3.20), (4.45), (4.55), corrected).

    Parameters
    ----------
    data : MeasurementRecord or array_like, shape (N, 5)
        Signals ``[i_d, i_q, u_d, u_q, l]`` per sample (A, V, position unit).
    T_s : float, optional
        Sampling period [s]; default the record's.
    pole_pitch : float, optional
        Pole pitch in the unit of ``l``; default the record's.
    form : {"midpoint", "euler"}, optional
        ``"euler"``: the thesis (currents and voltage at ``k``); ``"midpoint"``
        (default): currents averaged over ``k-1, k`` and the held voltage ``u(k-1)``.

    Returns
    -------
    D1 : numpy.ndarray, shape (N-1, 4)
        Rows ``[Di_d/T_s, -(pi/tau_s) i_q Dl/T_s, i_d, u_d]`` for ``[L_d, L_q, R]``.
    D2 : numpy.ndarray, shape (N-1, 5)
        Rows ``[(pi/tau_s) i_d Dl/T_s, Di_q/T_s, i_q, (pi/tau_s) Dl/T_s, u_q]`` for
        ``[L_d, L_q, R, Psi_PM]``.

    Raises
    ------
    ValueError
        If the signals are non-finite, not ``(N, 5)`` with ``N >= 2``, ``T_s`` or
        ``pole_pitch`` is missing or not positive, or ``form`` is unknown.

    Notes
    -----
    On noise-free data ``D1[:, :3] @ theta[:3] = D1[:, 3]`` and
    ``D2[:, :4] @ theta = D2[:, 4]`` hold up to the discretisation error of the form.
    Position units cancel in ``pi / pole_pitch * Dl`` only when they agree.

    Examples
    --------
    On the noise-free signals of a Tab. 7.1 simulation the rows satisfy the voltage
    equations with the true ``theta``: to about a millivolt in the midpoint form, to
    volts in the thesis's Euler form (voltages of +-4 V):

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(2000, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> clean = pmlsm.simulate(p, u, T_s=T_s, noise_cov=None).signals()
    >>> D1, D2 = pmlsm.synthesize(clean, T_s=T_s, pole_pitch=p.pole_pitch)
    >>> D1.shape, D2.shape  # one row per sampling interval
    ((1999, 4), (1999, 5))
    >>> def worst(D1, D2):  # largest equation error of the two equations [V]
    ...     e1 = D1[:, :3] @ p.theta[list(pmlsm.EQ1_PARAMS)] - D1[:, 3]
    ...     e2 = D2[:, :4] @ p.theta[list(pmlsm.EQ2_PARAMS)] - D2[:, 4]
    ...     return [f"{np.abs(e).max():.2g}" for e in (e1, e2)]
    >>> worst(D1, D2)
    ['0.0011', '0.00053']
    >>> worst(*pmlsm.synthesize(clean, T_s=T_s, pole_pitch=p.pole_pitch, form="euler"))
    ['6.3', '7']
    """
    sig, T_s, pole_pitch = _as_signals(data, T_s, pole_pitch)
    ent = _entries(form, T_s, pole_pitch)
    alpha, beta = _forms(sig, ent)
    d = ent.c * alpha * beta
    return d[:, :_N1], d[:, _N1:]


def _sparse_dot(cols: list[np.ndarray], row: np.ndarray, out: np.ndarray) -> np.ndarray:
    """``out = sum_k row[k] cols[k]`` over the non-zeros of ``row`` (contiguous columns).

    Term by term in the order of ``row``: the same floats whatever ``out`` is.
    """
    nz = np.flatnonzero(row)
    if nz.size == 1 and nz[0] == 10:
        return np.multiply(row[10], cols[10], out=out)  # the constant of a linear entry
    np.multiply(row[nz[0]], cols[nz[0]], out=out)
    for k in nz[1:]:
        out += row[k] * cols[k]
    return out


@dataclass(frozen=True)
class RowMoments:
    """Exact mean and covariance of the synthesized rows, per row.

    Attributes
    ----------
    mean : numpy.ndarray, shape (N-1, 9)
        ``E [d_1; d_2]`` of each row (``d_1`` first 4 entries, ``d_2`` last 5).
    cov : numpy.ndarray, shape (N-1, 9, 9)
        ``Cov([d_1; d_2])`` of each row (joint: the two equations share noise).
    lag_cov : numpy.ndarray, shape (N-2, 9, 9)
        ``Cov([d_1; d_2](k), [d_1; d_2](k+1))`` of consecutive rows (they share one
        sample).
    bias : numpy.ndarray, shape (9,)
        ``mean - d(rhobar)``: the part of the mean due to noise (zero in the midpoint
        form; in the Euler form it is non-zero when current and position noise
        correlate).

    Examples
    --------
    Under the noise of eq. (7.25), the first entry of ``d_1``, ``Di_d / T_s``, has the
    variance ``2 sigma_id^2 / T_s^2`` (24 A^2 / T_s^2), and consecutive rows share a
    sample, so their correlation is -1/2 -- what the lag-aware posteriors account for:

    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(200, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> m = pmlsm.row_moments(rec.noise_cov, rec)  # on the record's noise-free truth
    >>> m.mean.shape, m.cov.shape, m.lag_cov.shape
    ((199, 9), (199, 9, 9), (198, 9, 9))
    >>> m.Sigma_1.shape, m.Sigma_2.shape, m.cross.shape
    ((199, 4, 4), (199, 5, 5), (199, 4, 5))
    >>> var, lag = m.cov[0, 0, 0], m.lag_cov[0, 0, 0]
    >>> f"{var * T_s**2:.6g} A^2, lag-1 correlation {lag / var:.6g}"
    '24 A^2, lag-1 correlation -0.5'
    """

    mean: np.ndarray
    cov: np.ndarray
    lag_cov: np.ndarray
    bias: np.ndarray

    @property
    def Sigma_1(self) -> np.ndarray:
        """Per-row covariance of ``d_1``, shape ``(N-1, 4, 4)``."""
        return self.cov[:, :_N1, :_N1]

    @property
    def Sigma_2(self) -> np.ndarray:
        """Per-row covariance of ``d_2``, shape ``(N-1, 5, 5)``."""
        return self.cov[:, _N1:, _N1:]

    @property
    def cross(self) -> np.ndarray:
        """Per-row ``Cov(d_1, d_2)``, shape ``(N-1, 4, 5)``."""
        return self.cov[:, :_N1, _N1:]


def _isserlis(ent: _Entries, C: np.ndarray) -> np.ndarray:
    """``(a_j'C a_l)(b_j'C b_l) + (a_j'C b_l)(b_j'C a_l)`` for noise cross-cov ``C``."""
    A, B = ent.P[:, :10], ent.Q[:, :10]
    return (A @ C @ A.T) * (B @ C @ B.T) + (A @ C @ B.T) * (B @ C @ A.T)


def _gradients(ent: _Entries, r: np.ndarray) -> np.ndarray:
    """``g_j = alpha_j b_j + beta_j a_j`` per row, shape ``(K, 9, 10)``."""
    alpha, beta = r @ ent.P.T, r @ ent.Q.T
    return alpha[..., None] * ent.Q[:, :10] + beta[..., None] * ent.P[:, :10]


def _rho_cov(S: np.ndarray) -> np.ndarray:
    out = np.zeros((10, 10))
    out[:5, :5] = S
    out[5:, 5:] = S
    return out


def row_moments(
    noise_cov: ArrayLike,
    signals: MeasurementRecord | ArrayLike,
    *,
    T_s: float | None = None,
    pole_pitch: float | None = None,
    form: Form = "midpoint",
) -> RowMoments:
    r"""Exact first two moments of the synthesized rows given the noise-free signals.

    Parameters
    ----------
    noise_cov : array_like, shape (5, 5)
        Measurement noise covariance ``S`` of one sample (channel order
        ``i_d, i_q, u_d, u_q, l``), positive semi-definite, full (all correlations
        allowed); samples independent.
    signals : MeasurementRecord or array_like, shape (N, 5)
        Noise-free signals ``sbar`` (a record's ``truth`` is used when present). Passing
        measured signals gives the plug-in moments used by Algorithm 6.
    T_s, pole_pitch : float, optional
        As in :func:`synthesize`.
    form : {"midpoint", "euler"}, optional
        Synthesized-measurement form.

    Returns
    -------
    RowMoments
        ``mean`` (N-1, 9), ``cov`` (N-1, 9, 9), ``lag_cov`` (N-2, 9, 9), ``bias`` (9,).

    Raises
    ------
    ValueError
        If ``noise_cov`` is not a 5 x 5 positive semi-definite matrix, or as
        :func:`synthesize`.

    Notes
    -----
    See the module docstring for the derivation (products of affine Gaussian forms,
    Isserlis' theorem). The lag-1 covariance uses the cross-covariance
    ``Cov(eps_k, eps_{k+1})``, which has ``S`` in the block (sample ``k`` of row ``k``,
    sample ``k`` of row ``k+1``).
    """
    S = as_noise_cov(noise_cov)
    if isinstance(signals, MeasurementRecord) and signals.truth is not None:
        rec = signals
        signals = rec.truth.signals()
        T_s = rec.T_s if T_s is None else T_s
        pole_pitch = rec.pole_pitch if pole_pitch is None else pole_pitch
    sig, T_s, pole_pitch = _as_signals(signals, T_s, pole_pitch, "signals")
    ent = _entries(form, T_s, pole_pitch)
    r = _pairs(sig)
    Srho = _rho_cov(S)
    cc = np.outer(ent.c, ent.c)
    G = _gradients(ent, r)
    cov = cc * (G @ Srho @ np.swapaxes(G, -1, -2) + _isserlis(ent, Srho))
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    A, B = ent.P[:, :10], ent.Q[:, :10]
    bias = ent.c * np.einsum("ji,ik,jk->j", A, Srho, B)
    mean = ent.c * (r @ ent.P.T) * (r @ ent.Q.T) + bias
    C = np.zeros((10, 10))
    C[5:, :5] = S  # Cov(eps_k, eps_{k+1}): s(k) is "current" in row k, "previous" in k+1
    lag = cc * (G[:-1] @ C @ np.swapaxes(G[1:], -1, -2) + _isserlis(ent, C))
    return RowMoments(mean=mean, cov=cov, lag_cov=lag, bias=bias)


@dataclass(frozen=True)
class SynthesizedCovariance:
    """Time-invariant noise covariances of the synthesized measurements.

    Attributes
    ----------
    Sigma_1 : numpy.ndarray, shape (4, 4)
        Covariance of a ``D1`` row (entries for ``L_d, L_q, R`` and ``u_d``).
    Sigma_2 : numpy.ndarray, shape (5, 5)
        Covariance of a ``D2`` row.
    cross : numpy.ndarray, shape (4, 5)
        ``Cov(d_1, d_2)`` of the same row (the equations share noise).
    lag : numpy.ndarray, shape (9, 9), or None
        ``Cov(d(k), d(k+1))`` of consecutive joint rows (``None`` when not computed).
    bias : numpy.ndarray, shape (9,)
        Noise-induced mean of ``[d_1; d_2]`` (zero in the midpoint form).

    Examples
    --------
    The covariances PMLSM-RGTLS uses for a Tab. 7.1 record. In the midpoint form the
    ``i_d`` entry of a ``d_1`` row is the mean of two samples (variance 12 / 2 A^2) and
    the ``u_d`` entry one sample (0.05 V^2):

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(2000, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> sc = pmlsm.synthesized_covariance(rec.noise_cov, rec)
    >>> sc.Sigma_1.shape, sc.Sigma_2.shape, sc.cross.shape, sc.joint.shape, sc.lag.shape
    ((4, 4), (5, 5), (4, 5), (9, 9), (9, 9))
    >>> np.round(sc.Sigma_1[2:, 2:], 3)  # [i_d, u_d] block
    array([[6.  , 0.  ],
           [0.  , 0.05]])
    >>> sc.Sigma_1_padded.shape  # with the zero row and column of Psi_PM, eq. (7.16)
    (5, 5)
    """

    Sigma_1: np.ndarray
    Sigma_2: np.ndarray
    cross: np.ndarray
    lag: np.ndarray | None
    bias: np.ndarray

    @property
    def joint(self) -> np.ndarray:
        """Covariance of ``[d_1; d_2]``, shape ``(9, 9)``."""
        return np.block([[self.Sigma_1, self.cross], [self.cross.T, self.Sigma_2]])

    @property
    def Sigma_1_padded(self) -> np.ndarray:
        """``Sigma_1`` with the zero row / column of ``Psi_PM`` re-inserted (eq. (7.16))."""
        out = np.zeros((5, 5))
        idx = [0, 1, 2, 4]
        out[np.ix_(idx, idx)] = self.Sigma_1
        return out


def operating_point(
    data: MeasurementRecord | ArrayLike,
) -> dict[str, float]:
    """Constants of eqs. (7.18)-(7.20): ``dl_0``, ``i_d0``, ``i_q0`` (and voltages).

    Parameters
    ----------
    data : MeasurementRecord or array_like, shape (N, 5)
        Signals (measured or noise-free; the means are unbiased either way).

    Returns
    -------
    dict
        ``{"dl_0": mean(l(k) - l(k-1)), "i_d0": mean i_d, "i_q0": mean i_q,
        "u_d0": mean u_d, "u_q0": mean u_q}``. The sign of ``dl_0`` is that of
        ``l(k) - l(k-1)`` (eq. (7.18) prints the opposite).
    """
    sig = data.signals() if isinstance(data, MeasurementRecord) else _validate.as_finite_array(
        data, "data", ndim=2
    )
    if sig.ndim != 2 or sig.shape[1] != 5 or sig.shape[0] < 2:
        raise ValueError(f"`data` must have shape (N, 5) with N >= 2; got shape {sig.shape}")
    return {
        "dl_0": float((sig[-1, 4] - sig[0, 4]) / (sig.shape[0] - 1)),
        "i_d0": float(np.mean(sig[:, 0])),
        "i_q0": float(np.mean(sig[:, 1])),
        "u_d0": float(np.mean(sig[:, 2])),
        "u_q0": float(np.mean(sig[:, 3])),
    }


def synthesized_covariance(
    noise_cov: ArrayLike,
    data: MeasurementRecord | ArrayLike,
    *,
    T_s: float | None = None,
    pole_pitch: float | None = None,
    form: Form = "midpoint",
    how: Literal["average", "thesis"] = "average",
    signals: Literal["true", "measured"] = "true",
    lag: bool = True,
) -> SynthesizedCovariance:
    r"""Time-invariant ``Sigma_1``, ``Sigma_2`` (eqs. (4.54), (4.63), (7.16), (7.17)).

    Parameters
    ----------
    noise_cov : array_like, shape (5, 5)
        Measurement noise covariance of one sample (eq. (4.41) / (7.25)), positive
        semi-definite; all correlations allowed.
    data : MeasurementRecord or array_like, shape (N, 5)
        Signals the covariance is evaluated on (see ``signals``). A record with a
        ``truth`` uses the truth when ``signals="true"``.
    T_s, pole_pitch : float, optional
        As in :func:`synthesize`.
    form : {"midpoint", "euler"}, optional
        Synthesized-measurement form.
    how : {"average", "thesis"}, optional
        ``"average"`` (default): the mean over rows of the exact per-row covariance,
        i.e. the covariance of the noise of a row drawn at random -- it keeps the mean
        squares ``E i_q^2``, ``E Dl^2`` that the per-row covariance depends on.
        ``"thesis"``: the per-row covariance at the constant operating point of
        :func:`operating_point` (currents ``i_d0``, ``i_q0``, step ``dl_0``), as in
        eqs. (7.18)-(7.20) (sign of ``dl_0`` corrected).
    signals : {"true", "measured"}, optional
        Whether ``data`` holds noise-free or measured signals. With ``"measured"`` and
        ``how="average"`` the noise's contribution to the plug-in mean squares is
        removed, so the result is unbiased for the ``"true"`` one.
    lag : bool, optional
        Also compute the lag-1 covariance ``lag`` (default); ``False`` leaves it
        ``None`` and halves the cost.

    Returns
    -------
    SynthesizedCovariance
        ``Sigma_1`` (4, 4), ``Sigma_2`` (5, 5), ``cross`` (4, 5), ``lag`` (9, 9),
        ``bias`` (9,). Zero-variance columns give singular matrices (e.g. noise-free
        voltages).

    Raises
    ------
    ValueError
        As :func:`row_moments`, for an unknown ``how`` / ``signals``, or for a record
        without truth and ``signals="true"``.

    Notes
    -----
    With plug-in (measured) ``rho``, ``E[g~ g~'] = g g' + 2 Q`` where ``Q`` is the
    Isserlis term of the module docstring, so the debiased average is
    ``mean(c c' g~' Sigma_rho g~) - c c' Q``.
    """
    if how not in ("average", "thesis"):
        raise ValueError(f"`how` must be 'average' or 'thesis'; got {how!r}")
    if signals not in ("true", "measured"):
        raise ValueError(f"`signals` must be 'true' or 'measured'; got {signals!r}")
    S = as_noise_cov(noise_cov)
    if isinstance(data, MeasurementRecord):
        T_s = data.T_s if T_s is None else T_s
        pole_pitch = data.pole_pitch if pole_pitch is None else pole_pitch
        if signals == "true" and data.truth is None:
            raise ValueError(
                "`data` is a record without noise-free truth; pass signals='measured' to "
                "evaluate the covariance on its measured signals"
            )
        data = data.truth.signals() if signals == "true" else data.signals()
    sig, T_s, pole_pitch = _as_signals(data, T_s, pole_pitch)
    if how == "thesis":
        op = operating_point(sig)
        s0 = np.array([op["i_d0"], op["i_q0"], op["u_d0"], op["u_q0"], 0.0])
        s1 = s0.copy()
        s1[4] = op["dl_0"]
        sig = np.stack([s0, s1])
    ent = _entries(form, T_s, pole_pitch)
    cc = np.outer(ent.c, ent.c)
    Srho = _rho_cov(S)
    C = np.zeros((10, 10))
    C[5:, :5] = S  # Cov(eps_k, eps_{k+1})
    alpha, beta = _forms(sig, ent)
    # mean over rows of c c' (g' Sigma g + Q): only the row means of alpha alpha',
    # alpha beta', ... enter (g_j = alpha_j b_j + beta_j a_j); no per-row tensors
    cov = cc * (_mean_gCg(ent, alpha, beta, alpha, beta, Srho) + _isserlis(ent, Srho))
    if not lag:
        lag_cov = None
    elif alpha.shape[0] >= 2:
        lag_cov = cc * (
            _mean_gCg(ent, alpha[:-1], beta[:-1], alpha[1:], beta[1:], C) + _isserlis(ent, C)
        )
    else:
        lag_cov = _lag_at(S, sig, T_s, pole_pitch, form)
    if how == "average" and signals == "measured":
        cov = cov - 2.0 * cc * _isserlis(ent, Srho)
        if lag_cov is not None:  # the same plug-in bias of the lag term, with C
            lag_cov = lag_cov - 2.0 * cc * _isserlis(ent, C)
    cov = 0.5 * (cov + cov.T)
    return SynthesizedCovariance(
        Sigma_1=cov[:_N1, :_N1],
        Sigma_2=cov[_N1:, _N1:],
        cross=cov[:_N1, _N1:],
        lag=lag_cov,
        bias=_bias(ent, Srho),
    )


_GRAM_CHUNK = 4096


def _forms(sig: np.ndarray, ent: _Entries) -> tuple[np.ndarray, np.ndarray]:
    """``alpha = r P'`` and ``beta = r Q'`` per row, each ``(N-1, 9)``.

    The channels are transposed once into contiguous rows (``s(k-1)`` and ``s(k)`` are
    views of them) and each entry is summed in one contiguous buffer before it is
    written into its column: a third of the memory traffic of stacking the entries.
    """
    n = sig.shape[0] - 1
    rows = np.ascontiguousarray(sig.T)
    # r = [s(k-1); s(k); 1]
    cols = [rows[c, :-1] for c in range(5)] + [rows[c, 1:] for c in range(5)] + [np.ones(n)]
    buf = np.empty(n)
    out = []
    for M in (ent.P, ent.Q):
        x = np.empty((n, M.shape[0]))
        for j, row in enumerate(M):
            x[:, j] = _sparse_dot(cols, row, buf)
        out.append(x)
    return out[0], out[1]


def _gram(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``mean_k x_k y_k'`` as a sum of small matrix products over fixed chunks of rows.

    The chunks keep every product below the size at which BLAS would split it over
    threads, so the result does not depend on the thread count.
    """
    n = x.shape[0]
    out = np.zeros((x.shape[1], y.shape[1]))
    for lo in range(0, n, _GRAM_CHUNK):
        out += x[lo : lo + _GRAM_CHUNK].T @ y[lo : lo + _GRAM_CHUNK]
    return out / n


def _mean_gCg(
    ent: _Entries,
    alpha0: np.ndarray,
    beta0: np.ndarray,
    alpha1: np.ndarray,
    beta1: np.ndarray,
    C: np.ndarray,
) -> np.ndarray:
    """``mean_k g(k) C g(k')'`` with ``g_j = alpha_j b_j + beta_j a_j``."""
    A, B = ent.P[:, :10], ent.Q[:, :10]
    return (
        _gram(alpha0, alpha1) * (B @ C @ B.T)
        + _gram(alpha0, beta1) * (B @ C @ A.T)
        + _gram(beta0, alpha1) * (A @ C @ B.T)
        + _gram(beta0, beta1) * (A @ C @ A.T)
    )


def _bias(ent: _Entries, Srho: np.ndarray) -> np.ndarray:
    """Noise-induced mean ``c_j a_j' Sigma_rho b_j``."""
    return ent.c * np.einsum("ji,ik,jk->j", ent.P[:, :10], Srho, ent.Q[:, :10])


def _lag_at(S: np.ndarray, sig: np.ndarray, T_s: float, pole_pitch: float, form: str) -> np.ndarray:
    """Lag-1 covariance at a constant operating point (two-sample ``sig``)."""
    s0, s1 = sig
    s2 = s1 + (s1 - s0) * np.array([0, 0, 0, 0, 1.0])  # constant speed, constant currents
    m = row_moments(S, np.stack([s0, s1, s2]), T_s=T_s, pole_pitch=pole_pitch, form=form)
    return m.lag_cov[0]


#: Column names of the synthesized rows ``d_1`` and ``d_2`` (for messages).
EQ1_COLUMNS = ("Di_d/T_s", "-(pi/tau_s) i_q Dl/T_s", "i_d", "u_d")
EQ2_COLUMNS = ("(pi/tau_s) i_d Dl/T_s", "Di_q/T_s", "i_q", "(pi/tau_s) Dl/T_s", "u_q")


def positive_number(value, name: str) -> float:
    """Return ``value`` as a finite positive float, or raise a ValueError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"`{name}` must be a finite positive number; got {value!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"`{name}` must be a finite positive number; got {value!r}")
    return v


def record_covariances(noise_cov, data, *, T_s=None, pole_pitch=None, form="midpoint", sig=None):
    """Moment-matched ``Sigma_1``, ``Sigma_2`` of a measured record, checked for excitation.

    :func:`synthesized_covariance` with ``signals="measured"`` on the finite samples,
    refused with a clear reason when the result is not a covariance (the signals carry
    about as much power as the noise: the message names the column and what to change).
    Used by :class:`~bingham_bayes.pmlsm.estimator.PMLSMRGTLS` and
    :func:`~bingham_bayes.pmlsm.identify.identify`.

    Parameters
    ----------
    noise_cov : array_like, shape (5, 5)
        Noise covariance of one sample.
    data : MeasurementRecord or array_like, shape (N, 5)
        Measured signals.
    T_s, pole_pitch : float, optional
        Default the record's.
    form : {"midpoint", "euler"}, optional
        Synthesized-measurement form.
    sig : numpy.ndarray, shape (N, 5), optional
        ``data``'s signals when the caller has them already (not copied again).

    Returns
    -------
    tuple
        ``(SynthesizedCovariance, T_s, pole_pitch, noise_cov)`` (validated).

    Raises
    ------
    ValueError
        For a bad ``noise_cov``, shape, ``T_s`` or ``pole_pitch``, fewer than 2 finite
        samples, or too little excitation for the noise.
    """
    S = as_noise_cov(noise_cov)
    if isinstance(data, MeasurementRecord):
        sig = data.signals() if sig is None else sig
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
    T_s, pole_pitch = positive_number(T_s, "T_s"), positive_number(pole_pitch, "pole_pitch")
    ok = np.isfinite(sig).all(axis=1)
    fin = sig if ok.all() else sig[ok]
    if fin.shape[0] < 2:
        raise ValueError(f"`data` must hold at least 2 finite samples; got {fin.shape[0]}")
    sc = synthesized_covariance(S, fin, T_s=T_s, pole_pitch=pole_pitch, form=form,
                                signals="measured", lag=False)  # fmt: skip
    _check_excitation(sc, S, fin)
    return sc, T_s, pole_pitch, S


def _check_excitation(sc, S: np.ndarray, sig: np.ndarray) -> None:
    """Refuse moment-matched covariances that are not covariances, saying why and what to do."""
    for eq, Sig, cols in ((1, sc.Sigma_1, EQ1_COLUMNS), (2, sc.Sigma_2, EQ2_COLUMNS)):
        d = np.diag(Sig)
        bad = None
        if np.any(d < 0):
            j = int(np.argmin(d))
            bad = f"the noise variance of column {cols[j]!r} of voltage equation {eq} comes " \
                  f"out negative ({d[j]:.3g})"  # fmt: skip
        else:
            pos = d > 0
            s = 1.0 / np.sqrt(d[pos])
            w = np.linalg.eigvalsh(Sig[np.ix_(pos, pos)] * np.outer(s, s))
            if w.size and w[0] < -1e-10:
                bad = f"the noise covariance of voltage equation {eq} comes out indefinite " \
                      f"(smallest eigenvalue {w[0]:.3g} of its correlation matrix)"  # fmt: skip
        if bad is None:
            continue
        weak = []
        for j, name in ((0, "i_d"), (1, "i_q")):
            ms = float(np.mean(sig[:, j] ** 2))
            if ms < 2.0 * S[j, j]:
                weak.append(f"mean square of {name} {ms:.3g} A^2 against its noise variance "
                            f"{S[j, j]:.3g}")  # fmt: skip
        ms = float(np.mean(np.diff(sig[:, 4]) ** 2))
        if ms < 4.0 * S[4, 4]:
            weak.append(f"mean square of the position step {ms:.3g} against twice the position "
                        f"noise variance {2 * S[4, 4]:.3g}")  # fmt: skip
        detail = f" ({'; '.join(weak)})" if weak else ""
        raise ValueError(
            f"the excitation is too low for the noise: over the {sig.shape[0]} samples the "
            f"signals carry about as much power as `noise_cov` gives their noise{detail}, "
            f"so {bad} when the noise's share is removed from the measured mean squares. "
            "Record with larger input voltages (the motor must move and the currents must "
            "exceed their noise) or a longer record, or check that `noise_cov` is not too "
            "large"
        )
