r"""Validation on held-out data (section 7.5): ATO speed, current simulation, MSE.

- :func:`ato_speed` -- the angle-tracking observer of eq. (7.29),
  :math:`G(s) = 3P^2 s (s + P/3) / (s + P)^3` (``P = 1700``), from position to speed,
  discretised with the bilinear (Tustin) transform and applied with
  :func:`scipy.signal.lfilter`. ``G(s) = s + O(s^3)``, so it tracks a constant
  acceleration without steady-state error; so does its Tustin image (the trapezoidal
  differentiator is exact on quadratics).
- :func:`simulate_currents` -- the current equations (1.8a-b) driven by the measured
  voltages (held) and a given speed (e.g. the ATO estimate), for given
  ``theta = [L_d, L_q, R, Psi_PM]``; the mechanics are not needed.
- :func:`validation_mse` -- eq. (7.30). The thesis writes a sum over the ``N_v``
  validation samples, but its values (1.2245, 0.7481 for current noise variances of
  about 0.32 A^2 each) are only possible for the mean; the default here is the mean,
  ``reduction="sum"`` gives the printed formula.
- :func:`validate` -- all three on a record.
- :func:`validation_band` -- the range the noise model allows the validation MSE of an
  identified model: the noise floor with its sampling spread, plus the most the MAP's
  error can add while each parameter stays within its short-record-safe interval (see
  there; the ``validation`` check of :mod:`.checks`).

Speed and position share the record's unit (mm and mm/s, or rad and rad/s); ``pole_pitch``
is in the unit of the position.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy import signal, special
from scipy.integrate import solve_ivp

from .. import _callable_module, _validate
from .model import MeasurementRecord

__all__ = [
    "ATO_P",
    "ato_coefficients",
    "ato_speed",
    "simulate_currents",
    "validation_mse",
    "validate",
    "ValidationResult",
    "validation_band",
    "ValidationBand",
]

#: Tuning parameter of the angle-tracking observer in section 7.5 [1/s].
ATO_P = 1700.0


def _positive(value: float, name: str) -> float:
    x = float(value)
    if not math.isfinite(x) or x <= 0.0:
        raise ValueError(f"`{name}` must be a finite positive number; got {value!r}")
    return x


def ato_coefficients(T_s: float, *, P: float = ATO_P) -> tuple[np.ndarray, np.ndarray]:
    """Discrete ATO filter ``(b, a)``: eq. (7.29) under the bilinear transform.

    Parameters
    ----------
    T_s : float
        Sampling period [s].
    P : float, optional
        Observer parameter [1/s] (1700 in the thesis).

    Returns
    -------
    b, a : numpy.ndarray, shape (4,)
        Numerator and denominator in ``z^-1`` for :func:`scipy.signal.lfilter`.

    Raises
    ------
    ValueError
        If ``T_s`` or ``P`` is not positive.
    """
    T_s, P = _positive(T_s, "T_s"), _positive(P, "P")
    num = [3.0 * P**2, P**3, 0.0]  # 3 P^2 s (s + P/3)
    den = [1.0, 3.0 * P, 3.0 * P**2, P**3]  # (s + P)^3
    b, a = signal.bilinear(num, den, fs=1.0 / T_s)
    return np.asarray(b, dtype=float), np.asarray(a, dtype=float)


def ato_speed(l: ArrayLike, *, T_s: float, P: float = ATO_P) -> np.ndarray:  # noqa: E741
    """Speed from position by the angle-tracking observer, eq. (7.29).

    Parameters
    ----------
    l : array_like, shape (N,)
        Position samples (mm or rad).
    T_s : float
        Sampling period [s].
    P : float, optional
        Observer parameter [1/s].

    Returns
    -------
    numpy.ndarray, shape (N,)
        Speed estimate in position unit per second. The filter starts at rest at
        ``l[0]`` (speed 0), so the first few ``1/P`` seconds are a transient.

    Raises
    ------
    ValueError
        If ``l`` is not a finite 1-D array or ``T_s`` / ``P`` are not positive.

    Examples
    --------
    The observer tracks a constant acceleration (here 2 m/s^2, position in mm) without
    steady-state error once its start-up transient has passed:

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> t = np.arange(400) * 50e-6
    >>> v = pmlsm.ato_speed(0.5 * 2000.0 * t**2, T_s=50e-6)
    >>> f"{v[-1]:.6g} mm/s, true {2000.0 * t[-1]:.6g} mm/s"
    '39.9 mm/s, true 39.9 mm/s'
    """
    x = _validate.as_finite_array(l, "l", ndim=1)
    b, a = ato_coefficients(T_s, P=P)
    if x.size == 0:
        return x.copy()
    return _ato_filter(x, b, a)


def _ato_filter(x: np.ndarray, b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Filter ``(b, a)`` along the last axis of ``x``, each row at rest at its first sample.

    :func:`ato_speed` for one row; the validation band's noise replicates for many.
    """
    zi = signal.lfilter_zi(b, a) * x[..., :1]
    return signal.lfilter(b, a, x, axis=-1, zi=zi)[0]


def _as_theta(theta: ArrayLike) -> np.ndarray:
    th = _validate.as_finite_array(theta, "theta", ndim=1)
    if th.shape != (4,):
        raise ValueError(f"`theta` must have shape (4,) ([L_d, L_q, R, Psi_PM]); got {th.shape}")
    if th[0] <= 0 or th[1] <= 0:
        raise ValueError(f"`theta` must have positive inductances; got L_d={th[0]}, L_q={th[1]}")
    return th


def _zoh_steps(
    L_d: float,
    L_q: float,
    R: float,
    psi: float,
    w: np.ndarray,
    ud: np.ndarray,
    uq: np.ndarray,
    T_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    r"""Exact one-interval maps ``i -> Phi i + Gamma`` at frozen electrical speeds ``w``.

    ``di/dt = A i + b`` with ``A = [[-R/L_d, L_q w/L_d], [-L_d w/L_q, -R/L_q]]``,
    ``b = [u_d/L_d, (u_q - Psi w)/L_q]``. Writing ``A = s I + N`` (``s = tr A / 2``,
    ``N^2 = delta I``, ``delta = -det N``): ``e^{AT} = e^{sT}(cosh(qT) I +
    sinh(qT)/q N)`` with ``q = sqrt(delta)`` (complex when ``delta < 0``), and
    ``Gamma = A^{-1}(e^{AT} - I) b`` (``det A = R^2/(L_d L_q) + w^2 > 0``). The
    parameters broadcast against ``w``, ``ud``, ``uq`` (a leading axis of replicates).
    """
    a00, a11 = -R / L_d, -R / L_q
    a01, a10 = L_q * w / L_d, -L_d * w / L_q
    s = 0.5 * (a00 + a11)
    h = 0.5 * (a00 - a11)
    q = np.sqrt(h * h + a01 * a10 + 0j)
    qT = q * T_s
    small = np.abs(qT) < 1e-6
    safe = np.where(small, 1.0, q)
    ch = np.cosh(qT).real
    sh = np.where(small, T_s * (1.0 + qT * qT / 6.0), np.sinh(qT) / safe).real
    es = np.exp(s * T_s)
    shape = np.broadcast_shapes(np.shape(w), np.shape(ud), np.shape(L_d))
    phi = np.empty(shape + (2, 2))
    phi[..., 0, 0] = es * (ch + sh * h)
    phi[..., 1, 1] = es * (ch - sh * h)
    phi[..., 0, 1] = es * sh * a01
    phi[..., 1, 0] = es * sh * a10
    b0, b1 = ud / L_d, (uq - psi * w) / L_q
    det = a00 * a11 - a01 * a10
    m00, m01 = phi[..., 0, 0] - 1.0, phi[..., 0, 1]
    m10, m11 = phi[..., 1, 0], phi[..., 1, 1] - 1.0
    y0, y1 = m00 * b0 + m01 * b1, m10 * b0 + m11 * b1  # (e^{AT} - I) b
    gam = np.stack([(a11 * y0 - a01 * y1) / det, (-a10 * y0 + a00 * y1) / det], axis=-1)
    return phi, gam


def simulate_currents(
    theta: ArrayLike,
    u_d: ArrayLike,
    u_q: ArrayLike,
    speed: ArrayLike,
    *,
    T_s: float,
    pole_pitch: float,
    initial_current: tuple[float, float] = (0.0, 0.0),
    method: Literal["zoh", "solve_ivp"] = "zoh",
) -> tuple[np.ndarray, np.ndarray]:
    r"""Currents of eqs. (1.8a-b) for given parameters, voltages and speed.

    Parameters
    ----------
    theta : array_like, shape (4,)
        ``[L_d, L_q, R, Psi_PM]`` (H, H, Ohm, Wb).
    u_d, u_q : array_like, shape (N,)
        Voltages [V]; ``u(k)`` is held over ``[t_k, t_{k+1})``.
    speed : array_like, shape (N,)
        Speed samples in position unit per second (mm/s or rad/s), linearly
        interpolated between samples.
    T_s : float
        Sampling period [s].
    pole_pitch : float
        Pole pitch in the position unit (mm, or ``pi / p_p`` rad).
    initial_current : tuple of float, optional
        ``(i_d, i_q)`` at ``t = 0`` [A] (e.g. the first measured currents).
    method : {"zoh", "solve_ivp"}, optional
        ``"zoh"`` (default): on each interval the electrical speed is frozen at the mean
        of its end values and the then linear equations are solved exactly by a matrix
        exponential (exact for piecewise-constant speed, second order otherwise).
        ``"solve_ivp"``: :func:`scipy.integrate.solve_ivp` (DOP853, ``rtol = 1e-11``)
        interval by interval with the interpolated speed -- the reference (slow).

    Returns
    -------
    i_d, i_q : numpy.ndarray, shape (N,)
        Simulated currents at the sample times [A].

    Raises
    ------
    ValueError
        If the arrays are non-finite or of different lengths, ``theta`` is not
        ``(4,)`` with positive inductances, ``T_s`` / ``pole_pitch`` not positive, or
        ``method`` unknown.
    """
    L_d, L_q, R, psi = _as_theta(theta)
    T_s, pole_pitch = _positive(T_s, "T_s"), _positive(pole_pitch, "pole_pitch")
    ud = _validate.as_finite_array(u_d, "u_d", ndim=1)
    uq = _validate.as_finite_array(u_q, "u_q", ndim=1)
    v = _validate.as_finite_array(speed, "speed", ndim=1)
    n = ud.shape[0]
    for name, arr in (("u_q", uq), ("speed", v)):
        if arr.shape[0] != n:
            raise ValueError(f"`{name}` must have length {n} like `u_d`; got {arr.shape[0]}")
    i0 = _validate.as_finite_array(initial_current, "initial_current", ndim=1)
    if i0.shape != (2,):
        raise ValueError(f"`initial_current` must have 2 entries; got shape {i0.shape}")
    k_e = math.pi / pole_pitch
    out = np.empty((n, 2))
    if n == 0:
        return out[:, 0], out[:, 1]
    out[0] = i0
    if method == "zoh":
        phi, gam = _zoh_steps(L_d, L_q, R, psi, k_e * 0.5 * (v[:-1] + v[1:]), ud[:-1], uq[:-1], T_s)
        a, b = float(i0[0]), float(i0[1])
        p00, p01, p10, p11 = (phi[:, j, m].tolist() for j in (0, 1) for m in (0, 1))
        g0, g1 = gam[:, 0].tolist(), gam[:, 1].tolist()
        for k in range(n - 1):
            a, b = p00[k] * a + p01[k] * b + g0[k], p10[k] * a + p11[k] * b + g1[k]
            out[k + 1, 0] = a
            out[k + 1, 1] = b
    elif method == "solve_ivp":
        x = i0.copy()
        for k in range(n - 1):
            t0 = k * T_s

            def rhs(t: float, y: np.ndarray, k: int = k, t0: float = t0) -> np.ndarray:
                wk = k_e * (v[k] + (v[k + 1] - v[k]) * (t - t0) / T_s)
                return np.array(
                    [
                        (L_q * wk * y[1] - R * y[0] + ud[k]) / L_d,
                        (-L_d * wk * y[0] - psi * wk - R * y[1] + uq[k]) / L_q,
                    ]
                )

            sol = solve_ivp(rhs, (t0, t0 + T_s), x, method="DOP853", rtol=1e-11, atol=1e-13)
            x = sol.y[:, -1]
            out[k + 1] = x
    else:
        raise ValueError(f"`method` must be 'zoh' or 'solve_ivp'; got {method!r}")
    return out[:, 0], out[:, 1]


def _simulate_batch(theta: np.ndarray, ud: np.ndarray, uq: np.ndarray, v: np.ndarray, *,
                    T_s: float, pole_pitch: float, i0: np.ndarray) -> np.ndarray:
    """:func:`simulate_currents` (``"zoh"``) for ``R`` replicates at once: (2, R, N).

    ``theta`` (R, 4) or (4,); ``ud``, ``uq``, ``v`` (R, N); ``i0`` (2, R). The loop runs
    over the samples with the replicates as vectors (the same arithmetic per replicate).
    """
    R, n = ud.shape
    th = np.broadcast_to(np.asarray(theta, dtype=float), (R, 4))
    L_d, L_q, Rs, psi = (th[:, j : j + 1] for j in range(4))
    k_e = math.pi / pole_pitch
    phi, gam = _zoh_steps(L_d, L_q, Rs, psi, k_e * 0.5 * (v[:, :-1] + v[:, 1:]), ud[:, :-1],
                          uq[:, :-1], T_s)  # fmt: skip
    p00, p01 = np.ascontiguousarray(phi[..., 0, 0].T), np.ascontiguousarray(phi[..., 0, 1].T)
    p10, p11 = np.ascontiguousarray(phi[..., 1, 0].T), np.ascontiguousarray(phi[..., 1, 1].T)
    g0, g1 = np.ascontiguousarray(gam[..., 0].T), np.ascontiguousarray(gam[..., 1].T)
    out = np.empty((2, n, R))
    a, b = np.array(i0[0], dtype=float), np.array(i0[1], dtype=float)
    out[0, 0], out[1, 0] = a, b
    for k in range(n - 1):
        a, b = p00[k] * a + p01[k] * b + g0[k], p10[k] * a + p11[k] * b + g1[k]
        out[0, k + 1] = a
        out[1, k + 1] = b
    return out.transpose(0, 2, 1)


def validation_mse(
    i_d: ArrayLike,
    i_q: ArrayLike,
    i_d_hat: ArrayLike,
    i_q_hat: ArrayLike,
    *,
    reduction: Literal["mean", "sum"] = "mean",
) -> float:
    r"""Return the current error of eq. (7.30), ``mean_k (i_d - i_d_hat)^2 + (i_q - i_q_hat)^2``.

    Parameters
    ----------
    i_d, i_q : array_like, shape (N,)
        Measured currents [A].
    i_d_hat, i_q_hat : array_like, shape (N,)
        Simulated currents [A].
    reduction : {"mean", "sum"}, optional
        ``"mean"`` (default; what the thesis's numbers are) or ``"sum"`` (the formula
        as printed).

    Returns
    -------
    float
        The error [A^2].

    Raises
    ------
    ValueError
        If the arrays are non-finite, empty or of different lengths, or ``reduction`` is
        unknown.
    """
    arrs = [
        _validate.as_finite_array(x, name, ndim=1)
        for x, name in ((i_d, "i_d"), (i_q, "i_q"), (i_d_hat, "i_d_hat"), (i_q_hat, "i_q_hat"))
    ]
    n = arrs[0].shape[0]
    for name, arr in zip(("i_q", "i_d_hat", "i_q_hat"), arrs[1:], strict=True):
        if arr.shape[0] != n:
            raise ValueError(f"`{name}` must have length {n} like `i_d`; got {arr.shape[0]}")
    if n == 0:
        raise ValueError("`i_d` must not be empty")
    sq = (arrs[0] - arrs[2]) ** 2 + (arrs[1] - arrs[3]) ** 2
    if reduction == "mean":
        return float(np.mean(sq))
    if reduction == "sum":
        return float(np.sum(sq))
    raise ValueError(f"`reduction` must be 'mean' or 'sum'; got {reduction!r}")


@dataclass(frozen=True)
class ValidationResult:
    """Outcome of :func:`validate`.

    Attributes
    ----------
    mse : float
        Eq. (7.30) (mean) [A^2].
    i_d_hat, i_q_hat : numpy.ndarray, shape (N,)
        Simulated currents [A].
    speed : numpy.ndarray, shape (N,)
        The speed used (ATO estimate unless given) [position unit / s].

    Examples
    --------
    With the true parameters the simulated currents differ from the measured ones by the
    current noise alone, so the MSE is close to ``sigma_id^2 + sigma_iq^2`` (here 1/100
    of eq. (7.25): 0.24 A^2):

    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> S = 0.01 * pmlsm.TABLE_7_1_NOISE_COV
    >>> u = pmlsm.prgs(2000, T_s=T_s, T_u=10.2e-3, rng=2)
    >>> val = pmlsm.simulate(p, u, T_s=T_s, noise_cov=S, rng=3)
    >>> res = pmlsm.validate(p.theta, val, skip=100)  # skip the ATO's start-up
    >>> res.i_d_hat.shape, res.i_q_hat.shape, res.speed.shape
    ((2000,), (2000,), (2000,))
    >>> f"MSE {res.mse:.3g} A^2 for a noise floor of {S[0, 0] + S[1, 1]:.3g} A^2"
    'MSE 0.24 A^2 for a noise floor of 0.24 A^2'
    """

    mse: float
    i_d_hat: np.ndarray
    i_q_hat: np.ndarray
    speed: np.ndarray


def validate(
    theta: ArrayLike,
    record: MeasurementRecord,
    *,
    P: float = ATO_P,
    speed: ArrayLike | None = None,
    pole_pitch: float | None = None,
    skip: int = 0,
    initial_current: tuple[float, float] | None = None,
    method: Literal["zoh", "solve_ivp"] = "zoh",
) -> ValidationResult:
    """Simulate the currents of held-out data with ``theta`` and score them (section 7.5).

    Parameters
    ----------
    theta : array_like, shape (4,)
        ``[L_d, L_q, R, Psi_PM]`` to validate (e.g. prior mean or MAP).
    record : MeasurementRecord
        Held-out measurements (voltages, position and currents are used).
    P : float, optional
        ATO parameter of eq. (7.29).
    speed : array_like, shape (N,), optional
        Speed to use instead of the ATO estimate (e.g. the simulation's truth).
    pole_pitch : float, optional
        Overrides the record's pole pitch (position unit).
    skip : int, optional
        Leading samples excluded from the MSE (ATO start-up transient).
    initial_current : tuple of float, optional
        ``(i_d, i_q)`` at the first sample [A]; default the measured first currents
        (their noise decays with the electrical time constants).
    method : {"zoh", "solve_ivp"}, optional
        As in :func:`simulate_currents`.

    Returns
    -------
    ValidationResult
        MSE, simulated currents and the speed used.

    Raises
    ------
    ValueError
        If the record has no pole pitch and none is given, ``skip`` is out of range, or
        as :func:`simulate_currents`.

    Examples
    --------
    Held-out data tell the true parameters from the eq. (7.26) prior mean, 1.5 times
    them (a validation record of the thesis's kind: voltages held 10.2 ms):

    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(2000, T_s=T_s, T_u=10.2e-3, rng=2)
    >>> val = pmlsm.simulate(p, u, T_s=T_s, noise_cov=0.01 * pmlsm.TABLE_7_1_NOISE_COV, rng=3)
    >>> for name, theta in (("truth", p.theta), ("prior mean", 1.5 * p.theta)):
    ...     print(f"{name}: MSE {pmlsm.validate(theta, val, skip=100).mse:.3g} A^2")
    truth: MSE 0.24 A^2
    prior mean: MSE 10.7 A^2
    """
    if not isinstance(record, MeasurementRecord):
        raise ValueError(f"`record` must be a MeasurementRecord; got {type(record).__name__}")
    pitch = record.pole_pitch if pole_pitch is None else pole_pitch
    if pitch is None:
        raise ValueError("`pole_pitch` is required (the record does not give it)")
    n = len(record)
    if isinstance(skip, bool) or int(skip) != skip or not 0 <= int(skip) < n:
        raise ValueError(f"`skip` must be an integer in [0, {n}); got {skip!r}")
    v = ato_speed(record.l, T_s=record.T_s, P=P) if speed is None else speed
    i_d_hat, i_q_hat = simulate_currents(
        theta, record.u_d, record.u_q, v, T_s=record.T_s, pole_pitch=pitch,
        initial_current=(
            (record.i_d[0], record.i_q[0]) if initial_current is None else initial_current
        ),
        method=method,
    )
    s = slice(int(skip), None)
    mse = validation_mse(record.i_d[s], record.i_q[s], i_d_hat[s], i_q_hat[s])
    return ValidationResult(mse=mse, i_d_hat=i_d_hat, i_q_hat=i_q_hat, speed=np.asarray(v))


@dataclass(frozen=True)
class ValidationBand:
    r"""Where the validation MSE of an identified model may fall if the noise model is right.

    All values in A^2 (the unit of the MSE).

    Attributes
    ----------
    floor : float
        :math:`\sigma_{i_d}^2 + \sigma_{i_q}^2` of the noise covariance.
    floor_mean, floor_sd : float
        Mean and standard deviation of the MSE at the true parameters (the current noise
        and the voltage and position noise carried through the simulation), by Monte
        Carlo.
    excess_note, excess_error : float
        The most the MAP's error can add (``inf`` where the record does not bound every
        parameter at that level).
    note, error : tuple of float
        ``(low, high)`` outside which the check fails with a note (``alpha`` = 1e-3) or
        an error (1e-6).
    replicates : int
        Monte Carlo replicates of the floor.
    noise_scale : float
        Factor on the record's noise covariance (1, or the pooled estimate of the two
        equations' scales when ``result`` estimated them).

    Examples
    --------
    The band of a held-out part at 1/10 of the eq. 7.25 noise, in units of the floor
    (its lower end from the floor's spread, its upper end also from the MAP's error):

    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(9000, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=0.1 * pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> res = pmlsm.identify(rec.slice(0, 6000), record_every=0)
    >>> band = pmlsm.validate.validation_band(res, rec.slice(6000, None), skip=100)
    >>> lo, hi = (x / band.floor for x in band.note)
    >>> bool(0.9 < lo < 1.0 < hi), band.replicates
    (True, 128)
    """

    floor: float
    floor_mean: float
    floor_sd: float
    excess_note: float
    excess_error: float
    note: tuple[float, float]
    error: tuple[float, float]
    replicates: int
    noise_scale: float = 1.0


def validation_band(result, record: MeasurementRecord, *, skip: int = 0,
                    replicates: int = 128, window: int = 4096, P: float = ATO_P, rng=0,
                    alpha: tuple[float, float] = (1e-3, 1e-6)) -> ValidationBand:  # fmt: skip
    r"""Return the range the noise model allows the validation MSE of ``result``'s MAP.

    The held-out currents are missed by the simulation at the MAP :math:`\hat\theta` for
    two reasons: the noise, and the MAP's error :math:`\delta = \hat\theta - \theta`.
    Linearised in :math:`\delta`, the MSE is the floor (the MSE at the true parameters)
    plus :math:`\delta^T A \delta`, :math:`A = G^T G / n` with :math:`G` the derivative
    of the simulated currents with respect to :math:`\theta` (central differences).

    - The floor's distribution is simulated: ``replicates`` noise draws of the noise
      covariance on the held-out voltages, position and the currents simulated at
      :math:`\hat\theta` (the ATO speed of the noisy position as in :func:`validate`),
      each scored as :func:`validate` scores; its mean :math:`\mu` and sd :math:`s`
      (a mean of about :math:`10^4` squares: normal to well beyond the levels used).
    - The MAP's error: with probability at least :math:`1 - \alpha` every parameter
      lies in its short-record-safe interval at level :math:`1 - \alpha/4`
      (:func:`~bingham_bayes.pmlsm.profile.profile_intervals`, Bonferroni over the
      four), and then :math:`\delta^T A \delta` is at most its largest value at the
      box's 16 corners (a convex quadratic's maximum over a box).

    So the MSE lies in :math:`[\mu - z s,\ \mu + z s + \max_\text{box}
    \delta^T A \delta]`, :math:`z = \Phi^{-1}(1 - \alpha/2)`, with probability at least
    about :math:`1 - 2\alpha` (the cross term of noise and error, and the excess's own
    lower bound 0, are neglected: both are far inside the band's margins). The upper end
    is infinite where a parameter's interval is unbounded (a record too short or noisy to
    bound it at that level): then only the lower end is a test.

    Where ``result`` estimated the noise scale (``noise_scale="estimate"``: the noise
    covariance known up to a factor), the record's noise covariance is taken times the
    two equations' scales pooled by their degrees of freedom, :math:`\hat c = \sum_j
    \nu_j \hat c_j / \sum_j \nu_j`, and the floor's sd includes that estimate's,
    :math:`\hat c \sqrt{2 / \sum_j \nu_j}` relative.

    Parameters
    ----------
    result : IdentificationResult
        The identification (its online MAP and intervals).
    record : MeasurementRecord
        Held-out measurements (with the noise covariance).
    skip : int, optional
        Leading samples excluded, as in :func:`validate`.
    replicates : int, optional
        Monte Carlo replicates of the floor (128: its sd to about 6 %).
    window : int, optional
        Samples each replicate scores (after ``skip``; default 4096, a bounded cost on
        long records): the floor's mean is the window's, its sd the window's times
        :math:`\sqrt{W / n}` for the :math:`n` samples scored (the error is stationary
        and correlated over a few electrical time constants, far shorter than the
        window).
    P : float, optional
        ATO parameter.
    rng : int or numpy.random.Generator, optional
        Seed of the floor's replicates (fixed by default: the band is reproducible).
    alpha : tuple of float, optional
        Levels of the note and of the error.

    Returns
    -------
    ValidationBand

    Examples
    --------
    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(4000, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=0.1 * pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> res = pmlsm.identify(rec.slice(0, 2800), record_every=0)
    >>> val = rec.slice(2800, None)
    >>> band = pmlsm.validate.validation_band(res, val, skip=100)
    >>> mse = pmlsm.validate(res.posterior.mean, val, skip=100).mse
    >>> bool(band.note[0] <= mse <= band.note[1])
    True
    """
    from .profile import profile_intervals

    if not isinstance(record, MeasurementRecord):
        raise ValueError(f"`record` must be a MeasurementRecord; got {type(record).__name__}")
    if record.pole_pitch is None:
        raise ValueError("`record` needs a pole pitch")
    n = len(record)
    if n < 2:
        raise ValueError(f"`record` must have at least 2 samples; got {n}")
    if isinstance(skip, bool) or int(skip) != skip or not 0 <= int(skip) < n:
        raise ValueError(f"`skip` must be an integer in [0, {n}); got {skip!r}")
    if isinstance(replicates, bool) or int(replicates) != replicates or replicates < 8:
        raise ValueError(f"`replicates` must be an integer of at least 8; got {replicates!r}")
    if isinstance(window, bool) or int(window) != window or window < 1:
        raise ValueError(f"`window` must be a positive integer; got {window!r}")
    gen = _validate.as_rng(rng)
    th = _as_theta(result.posterior.mean)
    T, pitch = record.T_s, record.pole_pitch
    S = np.asarray(record.noise_cov, dtype=float)
    scale, scale_rel_sd = 1.0, 0.0
    ns = getattr(result, "noise_scale", None)
    if ns:
        nus = np.array([float(ns[k]["dof"]) for k in ("eq1", "eq2")])
        cs = np.array([float(ns[k]["scale"]) for k in ("eq1", "eq2")])
        scale, scale_rel_sd = float(nus @ cs / nus.sum()), math.sqrt(2.0 / nus.sum())
        S = scale * S
    floor = float(S[0, 0] + S[1, 1])
    s = slice(int(skip), None)
    v0 = ato_speed(record.l, T_s=T, P=P)
    i0 = (float(record.i_d[0]), float(record.i_q[0]))

    def sim(theta):
        return np.stack(simulate_currents(theta, record.u_d, record.u_q, v0, T_s=T,
                                          pole_pitch=pitch, initial_current=i0))  # fmt: skip

    base = sim(th)
    # the floor: noise on every channel of the held-out record, the model at the MAP
    R = int(replicates)
    # the replicates score the first `window` samples after `skip`; the MSE of the whole
    # part is a mean over n_s samples of a stationary error, so its sd is the window's
    # times sqrt(window / n_s) (the error's correlation, a few electrical time constants,
    # is far shorter than the window)
    n_s = n - int(skip)
    W = min(n_s, int(window))
    nw = int(skip) + W
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    e = gen.standard_normal((R, nw, 5)) @ (V * np.sqrt(np.clip(w, 0.0, None))).T
    i_meas = base[:, None, :nw] + np.moveaxis(e[:, :, :2], 2, 0)
    ud, uq = record.u_d[None, :nw] + e[:, :, 2], record.u_q[None, :nw] + e[:, :, 3]
    v = _ato_filter(record.l[None, :nw] + e[:, :, 4], *ato_coefficients(T, P=P))  # speeds
    hat = _simulate_batch(th, ud, uq, v, T_s=T, pole_pitch=pitch, i0=i_meas[:, :, 0])
    fl = np.mean(np.sum((i_meas[:, :, s] - hat[:, :, s]) ** 2, axis=0), axis=1)
    mu, sd = float(np.mean(fl)), float(np.std(fl, ddof=1)) * math.sqrt(W / n_s)
    sd = math.hypot(sd, mu * scale_rel_sd)  # an estimated scale's own uncertainty
    # the MAP's error: the derivative of the simulated currents, central differences
    # (step 1e-4 of each parameter: the truncation error is O(1e-8) relative, far below
    # what the band needs)
    G = np.empty((2 * n_s, 4))
    for j in range(4):
        h = 1e-4 * abs(th[j]) if th[j] != 0 else 1e-8
        up, dn = th.copy(), th.copy()
        up[j] += h
        dn[j] -= h
        if dn[j] <= 0 and j < 2:  # keep the inductances positive: a forward difference
            dn[j] = th[j]
            G[:, j] = (sim(up)[:, s] - base[:, s]).ravel() / h
        else:
            G[:, j] = (sim(up)[:, s] - sim(dn)[:, s]).ravel() / (2 * h)
    A = G.T @ G / n_s
    excess, bands = [], []
    for al in alpha:
        lo, hi = profile_intervals(result, 1.0 - al / 4.0)
        if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)):
            corners = np.stack(np.meshgrid(*[[lo[j] - th[j], hi[j] - th[j]] for j in range(4)]),
                               axis=-1).reshape(-1, 4)  # fmt: skip
            ex = float(np.max(np.einsum("ci,ij,cj->c", corners, A, corners)))
        else:
            ex = math.inf
        z = -float(special.ndtri(al / 2.0))
        excess.append(ex)
        bands.append((mu - z * sd, mu + z * sd + ex))
    return ValidationBand(floor=floor, floor_mean=mu, floor_sd=sd, excess_note=excess[0],
                          excess_error=excess[1], note=bands[0], error=bands[1],
                          replicates=R, noise_scale=scale)  # fmt: skip


# ``bingham_bayes.pmlsm.validate(...)`` calls :func:`validate` and stays this module.
_callable_module.make_callable(__name__, validate)
