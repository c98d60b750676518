r"""Motor model: PMLSM / PMSM state equations, simulator, identification inputs.

Units
-----
Everything is SI **except the position in measurement records**:

- currents in A, voltages in V, inductances in H, resistance in Ohm, flux in Wb;
- linear motor (:class:`PMLSMParams`): the parameter ``tau_s`` (pole pitch) is in
  **metres** and the internal state uses m and m/s, but a :class:`MeasurementRecord`
  stores the position ``l`` in **millimetres**, its speed ``v`` in **mm/s** and its
  ``pole_pitch`` in **millimetres** (so the thesis's eq. (7.25) position variance
  ``1e-4`` is a 10 um encoder noise);
- rotary motor (:class:`PMSMParams`): the record's position is the mechanical angle
  ``theta_m`` in **rad**, its speed ``omega_m`` in rad/s and its ``pole_pitch`` is
  ``pi / p_p`` rad, so that ``pi / pole_pitch * l`` is the electrical angle in both cases
  and the synthesized measurements (:mod:`.synthesis`) serve both drives unchanged.

State equations
---------------
Linear motor, eq. (1.8) (with ``tau`` of (1.8c) read as ``tau_s``), state
``x = [i_d, i_q, v, l]``:

.. math::

    \dot i_d &= (L_q \tfrac{\pi}{\tau_s} i_q v - R i_d + u_d) / L_d, \\
    \dot i_q &= (-L_d \tfrac{\pi}{\tau_s} i_d v - \Psi_{PM} \tfrac{\pi}{\tau_s} v
                 - R i_q + u_q) / L_q, \\
    \dot v &= \big(\tfrac{3 \pi p_p}{2 \tau_s}(\Psi_{PM} i_q + (L_d - L_q) i_q i_d)
              - F_L - B v\big) / M, \qquad \dot l = v.

Rotary motor, eq. (1.4) with (1.5) ``omega_e = p_p omega_m``, state
``x = [i_d, i_q, omega_m, theta_m]``: the same with ``pi / tau_s -> p_p``,
``3 pi p_p / (2 tau_s) -> 3 p_p / 2``, ``M -> J``, ``F_L -> T_L``.

Sampling
--------
Samples are taken at ``t_k = k T_s``, ``k = 0..N-1``. The voltage ``u(k)`` is held
(zero-order hold) over ``[t_k, t_{k+1})``; the last input row is recorded but drives no
interval. :func:`simulate` integrates interval by interval with classical RK4 substeps
(default, fast), or with :func:`scipy.integrate.solve_ivp` (DOP853, tight tolerances) over
each stretch of constant voltage (the reference the tests compare against).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike

from .. import _validate

__all__ = [
    "CHANNELS",
    "PMLSMParams",
    "PMSMParams",
    "Truth",
    "MeasurementRecord",
    "as_noise_cov",
    "params_from_dict",
    "state_derivative",
    "simulate",
    "prgs",
    "prbs",
    "TABLE_7_1_NOISE_COV",
    "TABLE_7_1_T_S",
]

#: Measured channels, in the order used by every ``(N, 5)`` array and 5 x 5 covariance.
CHANNELS: tuple[str, ...] = ("i_d", "i_q", "u_d", "u_q", "l")

#: Sampling period of the thesis's simulation, Tab. 7.1 [s].
TABLE_7_1_T_S = 50e-6

#: Measurement noise covariance of eq. (7.25), channel order :data:`CHANNELS`
#: (A^2, V^2, mm^2 for the position).
TABLE_7_1_NOISE_COV = np.array(
    [
        [12.0, 5.0, 0.0, 0.0, 0.0],
        [5.0, 12.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.05, 0.03, 0.0],
        [0.0, 0.0, 0.03, 0.05, 0.0],
        [0.0, 0.0, 0.0, 0.0, 1e-4],
    ]
)
TABLE_7_1_NOISE_COV.setflags(write=False)

_MM_PER_M = 1000.0
#: Default PRBS level [V]: variance 10 V^2 like eq. (7.24).
_PRBS_AMPLITUDE = math.sqrt(10.0)


def _positive(value: float, name: str) -> float:
    x = _validate.as_real_scalar(value, name)
    if not math.isfinite(x) or x <= 0.0:
        raise ValueError(f"`{name}` must be a finite positive number; got {value!r}")
    return x


def _nonnegative(value: float, name: str) -> float:
    x = _validate.as_real_scalar(value, name)
    if not math.isfinite(x) or x < 0.0:
        raise ValueError(f"`{name}` must be a finite non-negative number; got {value!r}")
    return x


def _finite(value: float, name: str) -> float:
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"`{name}` must be finite; got {value!r}")
    return x


def _pole_pairs(value: int, name: str = "p_p") -> int:
    if isinstance(value, bool) or int(value) != value or int(value) < 1:
        raise ValueError(f"`{name}` must be a positive integer; got {value!r}")
    return int(value)


@dataclass(frozen=True)
class PMLSMParams:
    """Parameters of a permanent-magnet linear synchronous motor, eq. (1.8), SI units.

    Parameters
    ----------
    L_d, L_q : float
        Direct and quadrature inductances [H].
    R : float
        Stator (primary) resistance [Ohm].
    Psi_PM : float
        Permanent-magnet flux [Wb].
    tau_s : float
        Pole pitch [m] (records store it in mm).
    M : float
        Mass of the moving part [kg].
    B : float, optional
        Viscous damping [N s / m] (Tab. 7.1 gives ``B = 1`` without a unit).
    F_L : float, optional
        Load force [N].
    p_p : int, optional
        Pole pairs of the primary; it only scales the force (1.7). Tab. 7.1 does not give
        it; the default is 1.

    Raises
    ------
    ValueError
        If an inductance, ``R``, ``tau_s`` or ``M`` is not finite and positive, ``B`` is
        negative or ``p_p`` is not a positive integer.

    Examples
    --------
    The simulated motor of the thesis's Tab. 7.1: ``theta`` is what an identification
    estimates; the record's position unit is mm, so the pole pitch is 30 (mm):

    >>> from bingham_bayes import pmlsm
    >>> p = pmlsm.PMLSMParams.table_7_1()
    >>> p.theta  # [L_d, L_q, R, Psi_PM] in H, H, Ohm, Wb
    array([0.000405, 0.000665, 0.38    , 0.02594 ])
    >>> p.pole_pitch, p.position_unit
    (30.0, 'mm')
    >>> pmlsm.params_from_dict(p.to_dict()) == p  # the JSON form of a record's metadata
    True
    """

    L_d: float
    L_q: float
    R: float
    Psi_PM: float
    tau_s: float
    M: float
    B: float = 1.0
    F_L: float = 0.0
    p_p: int = 1

    def __post_init__(self) -> None:
        for name in ("L_d", "L_q", "R", "tau_s", "M"):
            object.__setattr__(self, name, _positive(getattr(self, name), name))
        object.__setattr__(self, "Psi_PM", _finite(self.Psi_PM, "Psi_PM"))
        object.__setattr__(self, "B", _nonnegative(self.B, "B"))
        object.__setattr__(self, "F_L", _finite(self.F_L, "F_L"))
        object.__setattr__(self, "p_p", _pole_pairs(self.p_p))

    @classmethod
    def table_7_1(cls, *, p_p: int = 1) -> PMLSMParams:
        """Return the simulated motor of Tab. 7.1 (``p_p`` is not given there).

        Parameters
        ----------
        p_p : int, optional
            Pole pairs (default 1). It scales the force, hence the speeds the random
            voltages produce, hence how well ``Psi_PM`` and the speed-product terms are
            identified.

        Returns
        -------
        PMLSMParams
            ``L_d = 405 uH``, ``L_q = 665 uH``, ``R = 380 mOhm``, ``Psi_PM = 25.94 mWb``,
            ``tau_s = 30 mm``, ``M = 1.98 kg``, ``B = 1``, ``F_L = 0``.
        """
        return cls(
            L_d=405e-6, L_q=665e-6, R=0.380, Psi_PM=25.94e-3, tau_s=30e-3, M=1.98, B=1.0,
            F_L=0.0, p_p=p_p,
        )

    @property
    def theta(self) -> np.ndarray:
        """Electrical parameters ``[L_d, L_q, R, Psi_PM]`` (shape ``(4,)``, SI)."""
        return np.array([self.L_d, self.L_q, self.R, self.Psi_PM])

    @property
    def pole_pitch(self) -> float:
        """Pole pitch in the record's position unit (mm)."""
        return self.tau_s * _MM_PER_M

    @property
    def position_unit(self) -> str:
        """Unit of the record's position: ``"mm"``."""
        return "mm"

    def to_dict(self) -> dict:
        """Return the parameters as a JSON-ready dict with a ``"kind"`` key.

        Returns
        -------
        dict
            ``{"kind": "PMLSM", "L_d": ..., ...}``.
        """
        return {"kind": "PMLSM", **{f.name: getattr(self, f.name) for f in fields(self)}}


@dataclass(frozen=True)
class PMSMParams:
    """Parameters of a rotary permanent-magnet synchronous motor, eq. (1.4), SI units.

    Parameters
    ----------
    L_d, L_q : float
        Direct and quadrature inductances [H].
    R : float
        Stator resistance [Ohm].
    Psi_PM : float
        Permanent-magnet flux [Wb].
    J : float
        Moment of inertia [kg m^2].
    p_p : int
        Pole pairs, ``omega_e = p_p omega_m`` (1.5).
    B : float, optional
        Viscous damping [N m s / rad].
    T_L : float, optional
        Load torque [N m].

    Raises
    ------
    ValueError
        If an inductance, ``R`` or ``J`` is not finite and positive, ``B`` is negative or
        ``p_p`` is not a positive integer.

    Examples
    --------
    A four-pole-pair rotary motor: its records hold the mechanical angle in rad, with the
    pole pitch ``pi / p_p``. A constant ``u_q`` of 5 V spins it up from rest:

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> q = pmlsm.PMSMParams(L_d=2e-3, L_q=3e-3, R=0.5, Psi_PM=0.1, J=1e-3, p_p=4)
    >>> round(q.pole_pitch, 4), q.position_unit
    (0.7854, 'rad')
    >>> rec = pmlsm.simulate(q, np.tile([0.0, 5.0], (401, 1)), T_s=1e-4, noise_cov=None)
    >>> f"{rec.truth.v[-1]:.3g} rad/s after {rec.t[-1] * 1e3:.0f} ms"
    '12.7 rad/s after 40 ms'
    """

    L_d: float
    L_q: float
    R: float
    Psi_PM: float
    J: float
    p_p: int
    B: float = 0.0
    T_L: float = 0.0

    def __post_init__(self) -> None:
        for name in ("L_d", "L_q", "R", "J"):
            object.__setattr__(self, name, _positive(getattr(self, name), name))
        object.__setattr__(self, "Psi_PM", _finite(self.Psi_PM, "Psi_PM"))
        object.__setattr__(self, "B", _nonnegative(self.B, "B"))
        object.__setattr__(self, "T_L", _finite(self.T_L, "T_L"))
        object.__setattr__(self, "p_p", _pole_pairs(self.p_p))

    @property
    def theta(self) -> np.ndarray:
        """Electrical parameters ``[L_d, L_q, R, Psi_PM]`` (shape ``(4,)``, SI)."""
        return np.array([self.L_d, self.L_q, self.R, self.Psi_PM])

    @property
    def pole_pitch(self) -> float:
        """Angular pole pitch ``pi / p_p`` [rad], the record's ``pole_pitch``."""
        return math.pi / self.p_p

    @property
    def position_unit(self) -> str:
        """Unit of the record's position: ``"rad"``."""
        return "rad"

    def to_dict(self) -> dict:
        """Return the parameters as a JSON-ready dict with a ``"kind"`` key.

        Returns
        -------
        dict
            ``{"kind": "PMSM", "L_d": ..., ...}``.
        """
        return {"kind": "PMSM", **{f.name: getattr(self, f.name) for f in fields(self)}}


def params_from_dict(d: dict) -> PMLSMParams | PMSMParams:
    """Rebuild motor parameters written by ``to_dict``.

    Parameters
    ----------
    d : dict
        A dict with ``"kind"`` ``"PMLSM"`` or ``"PMSM"`` and the dataclass fields.

    Returns
    -------
    PMLSMParams or PMSMParams
        The parameters.

    Raises
    ------
    ValueError
        If the kind is unknown or a field is missing or unexpected.
    """
    d = dict(d)
    kind = d.pop("kind", None)
    cls = {"PMLSM": PMLSMParams, "PMSM": PMSMParams}.get(kind)
    if cls is None:
        raise ValueError(f"`params` must have kind 'PMLSM' or 'PMSM'; got {kind!r}")
    names = {f.name for f in fields(cls)}
    extra = sorted(set(d) - names)
    if extra:
        raise ValueError(f"`params` has unexpected fields {extra} for kind {kind!r}")
    try:
        return cls(**d)
    except TypeError as exc:
        raise ValueError(f"`params` of kind {kind!r} is incomplete: {exc}") from exc


Params = PMLSMParams | PMSMParams


def _coefficients(params: Params) -> tuple[float, ...]:
    """``(L_d, L_q, R, Psi, k_e, k_f, inertia, damping, load)`` of the common form."""
    if isinstance(params, PMLSMParams):
        k_e = math.pi / params.tau_s
        k_f = 3.0 * math.pi * params.p_p / (2.0 * params.tau_s)
        inertia, load = params.M, params.F_L
    elif isinstance(params, PMSMParams):
        k_e = float(params.p_p)
        k_f = 1.5 * params.p_p
        inertia, load = params.J, params.T_L
    else:
        raise TypeError(
            f"`params` must be PMLSMParams or PMSMParams; got {type(params).__name__}"
        )
    return (
        params.L_d, params.L_q, params.R, params.Psi_PM, k_e, k_f, inertia, params.B, load,
    )


def state_derivative(params: Params, state: ArrayLike, u: ArrayLike) -> np.ndarray:
    """Right-hand side of the state equations (1.8) (linear) or (1.4) (rotary).

    Parameters
    ----------
    params : PMLSMParams or PMSMParams
        Motor.
    state : array_like, shape (..., 4)
        ``[i_d, i_q, v, l]`` in A, A, m/s, m (linear) or ``[i_d, i_q, omega_m, theta_m]``
        in A, A, rad/s, rad (rotary).
    u : array_like, shape (..., 2)
        Voltages ``[u_d, u_q]`` [V].

    Returns
    -------
    numpy.ndarray, shape (..., 4)
        Time derivative of the state.
    """
    L_d, L_q, R, psi, k_e, k_f, inertia, damping, load = _coefficients(params)
    x = np.asarray(state, dtype=float)
    u = np.asarray(u, dtype=float)
    i_d, i_q, v = x[..., 0], x[..., 1], x[..., 2]
    w = k_e * v
    return np.stack(
        [
            (L_q * w * i_q - R * i_d + u[..., 0]) / L_d,
            (-L_d * w * i_d - psi * w - R * i_q + u[..., 1]) / L_q,
            (k_f * (psi * i_q + (L_d - L_q) * i_q * i_d) - load - damping * v) / inertia,
            v,
        ],
        axis=-1,
    )


@dataclass(frozen=True, eq=False)
class Truth:
    """Noise-free signals of a simulation, in the record's units.

    Parameters
    ----------
    i_d, i_q : numpy.ndarray, shape (N,)
        Currents [A].
    u_d, u_q : numpy.ndarray, shape (N,)
        Applied voltages [V]; ``u(k)`` is held over ``[t_k, t_{k+1})``.
    l : numpy.ndarray, shape (N,)
        Position [mm] (linear) or mechanical angle [rad] (rotary).
    v : numpy.ndarray, shape (N,)
        Speed [mm/s] (linear) or mechanical angular speed [rad/s] (rotary).

    Examples
    --------
    A simulation keeps its noise-free signals, so the measurement noise it added can be
    looked at (here its sample variances against the diagonal of eq. (7.25)):

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> T_s, S = pmlsm.TABLE_7_1_T_S, pmlsm.TABLE_7_1_NOISE_COV
    >>> u = pmlsm.prgs(2000, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(pmlsm.PMLSMParams.table_7_1(), u, T_s=T_s, noise_cov=S, rng=1)
    >>> truth = rec.truth
    >>> truth.signals().shape  # i_d, i_q, u_d, u_q, l; the speed v is extra
    (2000, 5)
    >>> noise = rec.signals() - truth.signals()
    >>> np.round(noise.var(axis=0) / np.diag(S), 2)  # sample / eq. (7.25) variances
    array([1.02, 0.99, 1.01, 0.97, 0.96])
    >>> f"speed {truth.v.min():.0f} to {truth.v.max():.0f} mm/s"
    'speed -113 to 284 mm/s'
    """

    i_d: np.ndarray
    i_q: np.ndarray
    u_d: np.ndarray
    u_q: np.ndarray
    l: np.ndarray  # noqa: E741 (the thesis's symbol for the position)
    v: np.ndarray

    def __post_init__(self) -> None:
        n = None
        for f in fields(self):
            arr = _validate.as_finite_array(getattr(self, f.name), f"truth.{f.name}", ndim=1)
            if n is None:
                n = arr.shape[0]
            elif arr.shape[0] != n:
                raise ValueError(
                    f"`truth.{f.name}` must have length {n} like `truth.i_d`; "
                    f"got {arr.shape[0]}"
                )
            arr = arr.copy()
            arr.setflags(write=False)
            object.__setattr__(self, f.name, arr)

    def signals(self) -> np.ndarray:
        """Return the channels :data:`CHANNELS` stacked as columns, shape ``(N, 5)``.

        Returns
        -------
        numpy.ndarray
            ``[i_d, i_q, u_d, u_q, l]`` per row.
        """
        return np.stack([getattr(self, c) for c in CHANNELS], axis=1)


@dataclass(frozen=True, eq=False)
class MeasurementRecord:
    """Sampled (noisy) motor signals with their metadata.

    Parameters
    ----------
    T_s : float
        Sampling period [s]; sample ``k`` is at ``t = k T_s``.
    i_d, i_q : array_like, shape (N,)
        Measured currents [A].
    u_d, u_q : array_like, shape (N,)
        Measured voltages [V] (``u(k)`` held over ``[t_k, t_{k+1})``).
    l : array_like, shape (N,)
        Measured position [mm] (linear) or mechanical angle [rad] (rotary).
    pole_pitch : float or None, optional
        Pole pitch in the unit of ``l`` (mm, or ``pi / p_p`` rad); ``None`` if unknown.
    position_unit : {"mm", "rad"}, optional
        Unit of ``l``.
    noise_cov : array_like, shape (5, 5), optional
        Covariance of the measurement noise of one sample, channel order
        :data:`CHANNELS` (positive semi-definite); ``None`` if unknown.
    params : PMLSMParams or PMSMParams, optional
        True motor parameters of a simulation.
    truth : Truth, optional
        Noise-free signals of a simulation.
    origin : object, optional
        What the file a record was read from said beyond the signals (its ``t`` column,
        the metadata's ``format`` / ``version`` / ``T_s``): a
        :class:`~bingham_bayes.pmlsm.io.FileOrigin`, set by the readers of
        :mod:`~bingham_bayes.pmlsm.io` and used by the record checks of
        :mod:`~bingham_bayes.pmlsm.checks`; ``None`` otherwise. Not compared.

    Raises
    ------
    ValueError
        If ``T_s <= 0``, a signal is non-finite or not one-dimensional, the lengths
        differ, ``pole_pitch <= 0`` or ``noise_cov`` is not a 5 x 5 positive
        semi-definite matrix.

    Examples
    --------
    A record from measured signals (position in mm) and its metadata; what the
    identification needs beyond the signals is ``T_s``, the pole pitch and the noise
    covariance:

    >>> from bingham_bayes import pmlsm
    >>> rec = pmlsm.MeasurementRecord(
    ...     T_s=50e-6, i_d=[0.0, 0.5, 0.9, 1.2], i_q=[0.0, 1.0, 1.8, 2.4],
    ...     u_d=[2.0, 2.0, 2.0, 2.0], u_q=[3.0, 3.0, 3.0, 3.0], l=[0.0, 0.0, 0.01, 0.03],
    ...     pole_pitch=30.0, noise_cov=pmlsm.TABLE_7_1_NOISE_COV)
    >>> rec
    MeasurementRecord(4 samples, T_s=5e-05 s, pole_pitch=30 (mm), noise_cov=given, params=unknown)
    >>> len(rec), rec.signals().shape, rec.t * 1e6  # sample times in us
    (4, (4, 5), array([  0.,  50., 100., 150.]))
    >>> rec.slice(1, 3).i_q  # e.g. identification and validation parts
    array([1. , 1.8])
    """

    T_s: float
    i_d: np.ndarray
    i_q: np.ndarray
    u_d: np.ndarray
    u_q: np.ndarray
    l: np.ndarray  # noqa: E741 (the thesis's symbol for the position)
    pole_pitch: float | None = None
    position_unit: Literal["mm", "rad"] = "mm"
    noise_cov: np.ndarray | None = None
    params: Params | None = None
    truth: Truth | None = field(default=None, repr=False)
    origin: Any = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_s", _positive(self.T_s, "T_s"))
        n = None
        for name in CHANNELS:
            arr = _validate.as_finite_array(getattr(self, name), name, ndim=1).copy()
            if n is None:
                n = arr.shape[0]
            elif arr.shape[0] != n:
                raise ValueError(f"`{name}` must have length {n} like `i_d`; got {arr.shape[0]}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.pole_pitch is not None:
            object.__setattr__(self, "pole_pitch", _positive(self.pole_pitch, "pole_pitch"))
        if self.position_unit not in ("mm", "rad"):
            raise ValueError(f"`position_unit` must be 'mm' or 'rad'; got {self.position_unit!r}")
        if self.noise_cov is not None:
            object.__setattr__(self, "noise_cov", as_noise_cov(self.noise_cov))
        if self.params is not None and not isinstance(self.params, PMLSMParams | PMSMParams):
            raise ValueError(
                f"`params` must be PMLSMParams or PMSMParams; got {type(self.params).__name__}"
            )
        if self.truth is not None:
            if not isinstance(self.truth, Truth):
                raise ValueError(f"`truth` must be a Truth; got {type(self.truth).__name__}")
            if self.truth.i_d.shape[0] != n:
                raise ValueError(
                    f"`truth` must have length {n} like `i_d`; got {self.truth.i_d.shape[0]}"
                )

    def __len__(self) -> int:
        return int(self.i_d.shape[0])

    def __repr__(self) -> str:
        pitch = "unknown" if self.pole_pitch is None else f"{self.pole_pitch:g}"
        return (f"MeasurementRecord({len(self)} samples, T_s={self.T_s:g} s, "
                f"pole_pitch={pitch} ({self.position_unit}), noise_cov="
                f"{'given' if self.noise_cov is not None else 'unknown'}, params="
                f"{'given' if self.params is not None else 'unknown'})")  # fmt: skip

    @property
    def t(self) -> np.ndarray:
        """Sample times ``k T_s`` [s], shape ``(N,)``."""
        return np.arange(len(self)) * self.T_s

    def signals(self) -> np.ndarray:
        """Return the measured channels :data:`CHANNELS` as columns, shape ``(N, 5)``.

        Returns
        -------
        numpy.ndarray
            ``[i_d, i_q, u_d, u_q, l]`` per row.
        """
        return np.stack([getattr(self, c) for c in CHANNELS], axis=1)

    def slice(self, start: int | None = None, stop: int | None = None) -> MeasurementRecord:
        """Return the samples ``start:stop`` (e.g. identification / validation parts).

        Parameters
        ----------
        start, stop : int, optional
            Python slice bounds on the sample index.

        Returns
        -------
        MeasurementRecord
            Same metadata, signals (and truth) restricted to the slice.
        """
        s = slice(start, stop)
        truth = None
        if self.truth is not None:
            truth = Truth(**{f.name: getattr(self.truth, f.name)[s] for f in fields(Truth)})
        return MeasurementRecord(
            T_s=self.T_s,
            **{c: getattr(self, c)[s] for c in CHANNELS},
            pole_pitch=self.pole_pitch,
            position_unit=self.position_unit,
            noise_cov=self.noise_cov,
            params=self.params,
            truth=truth,
            origin=None if self.origin is None else self.origin.slice(s),
        )


def as_noise_cov(noise_cov: ArrayLike, name: str = "noise_cov") -> np.ndarray:
    """Return a 5 x 5 positive semi-definite measurement covariance, or raise.

    Parameters
    ----------
    noise_cov : array_like, shape (5, 5)
        Covariance of ``[i_d, i_q, u_d, u_q, l]`` noise of one sample.
    name : str, optional
        Argument name for messages.

    Returns
    -------
    numpy.ndarray
        Read-only symmetrised copy.

    Raises
    ------
    ValueError
        If it is not finite, not 5 x 5, not symmetric or indefinite (e.g. the thesis's
        eq. (7.27) current block ``[[0.3162, 0.37], [0.37, 0.3162]]``).
    """
    arr = _validate.as_finite_array(noise_cov, name, ndim=2)
    if arr.shape != (5, 5):
        raise ValueError(
            f"`{name}` must have shape (5, 5) (channels {', '.join(CHANNELS)}); "
            f"got shape {arr.shape}"
        )
    arr = _validate.as_psd_matrix(arr, name).copy()
    arr.setflags(write=False)
    return arr


# --------------------------------------------------------------------------- simulator
def _rk4_run(
    coef: tuple[float, ...], x0: np.ndarray, u: np.ndarray, T_s: float, substeps: int
) -> np.ndarray:
    """Classical RK4 with ``substeps`` steps per hold interval, plain-float arithmetic."""
    L_d, L_q, R, psi, k_e, k_f, inertia, damping, load = coef
    n = u.shape[0]
    out = np.empty((n, 4))
    out[0] = x0
    a, b, c, d = (float(z) for z in x0)
    h = T_s / substeps
    h2, h6 = h / 2.0, h / 6.0
    iLd, iLq, iM = 1.0 / L_d, 1.0 / L_q, 1.0 / inertia
    dLdq = L_d - L_q
    ud_all = u[:, 0].tolist()
    uq_all = u[:, 1].tolist()

    def f(i_d: float, i_q: float, v: float, ud: float, uq: float) -> tuple[float, ...]:
        w = k_e * v
        return (
            (L_q * w * i_q - R * i_d + ud) * iLd,
            (-L_d * w * i_d - psi * w - R * i_q + uq) * iLq,
            (k_f * i_q * (psi + dLdq * i_d) - load - damping * v) * iM,
        )

    for k in range(n - 1):
        ud, uq = ud_all[k], uq_all[k]
        for _ in range(substeps):
            k1 = f(a, b, c, ud, uq)
            k2 = f(a + h2 * k1[0], b + h2 * k1[1], c + h2 * k1[2], ud, uq)
            k3 = f(a + h2 * k2[0], b + h2 * k2[1], c + h2 * k2[2], ud, uq)
            k4 = f(a + h * k3[0], b + h * k3[1], c + h * k3[2], ud, uq)
            d += h6 * (c + 2.0 * (c + h2 * k1[2]) + 2.0 * (c + h2 * k2[2]) + c + h * k3[2])
            a += h6 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            b += h6 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
            c += h6 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
        out[k + 1] = (a, b, c, d)
    return out


def _solve_ivp_run(
    params: Params, x0: np.ndarray, u: np.ndarray, T_s: float, rtol: float, atol: float
) -> np.ndarray:
    """solve_ivp (DOP853) over each stretch of constant voltage, sampled at ``k T_s``."""
    from scipy.integrate import solve_ivp  # on first use: keeps the package import light

    n = u.shape[0]
    out = np.empty((n, 4))
    out[0] = x0
    if n == 1:
        return out
    # stretch boundaries: indices k where u(k) differs from u(k-1) (k in 1..n-2)
    change = np.flatnonzero(np.any(u[1 : n - 1] != u[: n - 2], axis=1)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [n - 1]])
    x = np.asarray(x0, dtype=float)
    for k0, k1 in zip(starts.tolist(), ends.tolist(), strict=True):
        uk = u[k0].copy()

        def rhs(_t: float, y: np.ndarray, uk: np.ndarray = uk) -> np.ndarray:
            return state_derivative(params, y, uk)

        t_eval = np.arange(k0 + 1, k1 + 1) * T_s
        sol = solve_ivp(
            rhs, (k0 * T_s, k1 * T_s), x, method="DOP853", t_eval=t_eval, rtol=rtol, atol=atol
        )
        if not sol.success:  # pragma: no cover - DOP853 on a smooth ODE
            raise RuntimeError(f"solve_ivp failed on [{k0}, {k1}]: {sol.message}")
        out[k0 + 1 : k1 + 1] = sol.y.T
        x = sol.y[:, -1]
    return out


def _noise_factor(cov: np.ndarray) -> np.ndarray:
    """``F`` with ``F F' = cov`` for a PSD (possibly singular) ``cov``."""
    w, V = np.linalg.eigh(cov)
    return V * np.sqrt(np.clip(w, 0.0, None))


def simulate(
    params: Params,
    inputs: ArrayLike,
    *,
    T_s: float,
    noise_cov: ArrayLike | None,
    rng: int | np.random.Generator | None = None,
    initial_state: ArrayLike | None = None,
    method: Literal["rk4", "solve_ivp"] = "rk4",
    substeps: int | None = None,
    rtol: float = 1e-11,
    atol: float = 1e-13,
) -> MeasurementRecord:
    r"""Simulate the motor under zero-order-hold voltages and add measurement noise.

    Parameters
    ----------
    params : PMLSMParams or PMSMParams
        Linear motor, eq. (1.8), or rotary motor, eq. (1.4).
    inputs : array_like, shape (N, 2)
        Voltages ``[u_d, u_q]`` [V]; row ``k`` is held over ``[k T_s, (k+1) T_s)``.
    T_s : float
        Sampling period [s], positive.
    noise_cov : array_like, shape (5, 5), or None
        Covariance of the additive Gaussian noise of one sample of
        ``[i_d, i_q, u_d, u_q, l]`` (A^2, V^2, mm^2 or rad^2), independent between
        samples; positive semi-definite (singular allowed). ``None`` means no noise.
    rng : int or numpy.random.Generator, optional
        Seed or generator for the noise.
    initial_state : array_like, shape (4,), optional
        ``[i_d, i_q, v, l]`` at ``t = 0`` in **SI** (A, A, m/s, m) for a linear motor,
        ``[i_d, i_q, omega_m, theta_m]`` for a rotary one; default zeros.
    method : {"rk4", "solve_ivp"}, optional
        ``"rk4"``: classical RK4 with ``substeps`` steps per sampling interval (fast);
        ``"solve_ivp"``: :func:`scipy.integrate.solve_ivp` (DOP853, ``rtol``, ``atol``)
        over each stretch of constant voltage -- the reference.
    substeps : int, optional
        RK4 steps per interval; default the smallest count with step at most 1/100 of the
        shortest electrical time constant ``min(L_d, L_q) / R`` and of ``T_s``.
    rtol, atol : float, optional
        Tolerances of ``solve_ivp``.

    Returns
    -------
    MeasurementRecord
        Noisy signals (position in mm or rad), the noise-free :class:`Truth`, ``T_s``,
        pole pitch (mm or rad), noise covariance and ``params``.

    Raises
    ------
    ValueError
        If ``T_s <= 0``, ``inputs`` is not a finite ``(N, 2)`` array with ``N >= 1``,
        ``noise_cov`` is not a 5 x 5 positive semi-definite matrix (the thesis's
        eq. (7.27) is indefinite and refused), ``initial_state`` is not a finite
        ``(4,)`` array, or ``method`` / ``substeps`` are invalid.

    Notes
    -----
    Within a hold interval the right-hand side is smooth, so both methods converge to
    the exact ZOH solution; the tests bound their difference.

    Examples
    --------
    50 ms of the Tab. 7.1 motor under the random voltages of eq. (7.24) with the noise of
    eq. (7.25):

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(1000, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> rec
    MeasurementRecord(1000 samples, T_s=5e-05 s, pole_pitch=30 (mm), noise_cov=given, params=given)
    >>> f"top speed {np.abs(rec.truth.v).max():.3g} mm/s"
    'top speed 81.7 mm/s'

    The default RK4 agrees with the adaptive reference to far below the noise:

    >>> ref = pmlsm.simulate(p, u, T_s=T_s, noise_cov=None, method="solve_ivp")
    >>> bool(np.allclose(ref.signals(), rec.truth.signals(), rtol=0, atol=1e-8))
    True
    """
    T_s = _positive(T_s, "T_s")
    coef = _coefficients(params)
    u = _validate.as_finite_array(inputs, "inputs", ndim=2)
    if u.shape[1] != 2 or u.shape[0] < 1:
        raise ValueError(f"`inputs` must have shape (N, 2) with N >= 1; got shape {u.shape}")
    cov = None if noise_cov is None else as_noise_cov(noise_cov)
    if initial_state is None:
        x0 = np.zeros(4)
    else:
        x0 = _validate.as_finite_array(initial_state, "initial_state", ndim=1)
        if x0.shape != (4,):
            raise ValueError(f"`initial_state` must have shape (4,); got shape {x0.shape}")
    if method == "rk4":
        if substeps is None:
            tau_e = min(params.L_d, params.L_q) / params.R
            substeps = max(1, math.ceil(100.0 * T_s / tau_e))
        elif isinstance(substeps, bool) or int(substeps) != substeps or int(substeps) < 1:
            raise ValueError(f"`substeps` must be a positive integer; got {substeps!r}")
        x = _rk4_run(coef, x0, u, T_s, int(substeps))
    elif method == "solve_ivp":
        x = _solve_ivp_run(params, x0, u, T_s, _positive(rtol, "rtol"), _positive(atol, "atol"))
    else:
        raise ValueError(f"`method` must be 'rk4' or 'solve_ivp'; got {method!r}")

    scale = _MM_PER_M if isinstance(params, PMLSMParams) else 1.0
    truth = Truth(
        i_d=x[:, 0], i_q=x[:, 1], u_d=u[:, 0], u_q=u[:, 1], l=x[:, 3] * scale, v=x[:, 2] * scale
    )
    clean = truth.signals()
    if cov is None:
        noisy = clean
    else:
        gen = _validate.as_rng(rng)
        noisy = clean + gen.standard_normal(clean.shape) @ _noise_factor(cov).T
    return MeasurementRecord(
        T_s=T_s,
        **{c: noisy[:, j] for j, c in enumerate(CHANNELS)},
        pole_pitch=params.pole_pitch,
        position_unit=params.position_unit,
        noise_cov=np.zeros((5, 5)) if cov is None else cov,
        params=params,
        truth=truth,
    )


# ------------------------------------------------------------------------------ inputs
def _hold_levels(n: int, T_s: float, T_u: float) -> np.ndarray:
    """Index of the hold period of each sample: ``floor(k T_s / T_u)``."""
    # a small relative guard keeps exact multiples (k T_s == j T_u) in period j
    return np.floor(np.arange(n) * T_s / T_u * (1.0 + 1e-12)).astype(np.int64)


def _check_n(n: int) -> int:
    if isinstance(n, bool) or int(n) != n or int(n) < 1:
        raise ValueError(f"`n` must be a positive integer; got {n!r}")
    return int(n)


def prgs(
    n: int,
    *,
    T_s: float,
    T_u: float,
    cov: ArrayLike | None = None,
    rng: int | np.random.Generator | None = None,
) -> np.ndarray:
    """Piecewise-constant Gaussian voltages, eq. (7.24) (the PRGS of section 7.1).

    Sample ``k`` takes the level ``floor(k T_s / T_u)``; the levels are i.i.d.
    ``N(0, cov)``.

    Parameters
    ----------
    n : int
        Number of samples.
    T_s : float
        Sampling period [s].
    T_u : float
        Hold period [s] (Tab. 7.1 run: 17.24 ms; validation: 10.2 ms).
    cov : array_like, shape (c, c), optional
        Covariance of a level; default ``10 I_2`` [V^2] as in eq. (7.24).
    rng : int or numpy.random.Generator, optional
        Seed or generator.

    Returns
    -------
    numpy.ndarray, shape (n, c)
        Inputs for :func:`simulate` (``c = 2``: ``[u_d, u_q]``).

    Raises
    ------
    ValueError
        If ``n`` is not a positive integer, ``T_s`` or ``T_u`` is not positive or ``cov``
        is not positive semi-definite.

    Examples
    --------
    Each level is held for ``T_u / T_s`` samples (here 3):

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> np.round(pmlsm.prgs(8, T_s=1e-3, T_u=3e-3, rng=0), 2)
    array([[ 0.4 , -0.42],
           [ 0.4 , -0.42],
           [ 0.4 , -0.42],
           [ 2.03,  0.33],
           [ 2.03,  0.33],
           [ 2.03,  0.33],
           [-1.69,  1.14],
           [-1.69,  1.14]])
    """
    n = _check_n(n)
    T_s, T_u = _positive(T_s, "T_s"), _positive(T_u, "T_u")
    cov = 10.0 * np.eye(2) if cov is None else _validate.as_psd_matrix(cov, "cov")
    level = _hold_levels(n, T_s, T_u)
    gen = _validate.as_rng(rng)
    values = gen.standard_normal((int(level[-1]) + 1, cov.shape[0])) @ _noise_factor(cov).T
    return values[level]


#: Feedback taps (exponents of a primitive polynomial, Fibonacci LFSR) per register
#: length; the maximal period 2^r - 1 of each is checked in tests/pmlsm/test_model.py.
_LFSR_TAPS: dict[int, tuple[int, ...]] = {
    2: (2, 1), 3: (3, 2), 4: (4, 3), 5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4),
    9: (9, 5), 10: (10, 7), 11: (11, 9), 12: (12, 6, 4, 1), 13: (13, 4, 3, 1),
    14: (14, 5, 3, 1), 15: (15, 14), 16: (16, 15, 13, 4),
}


def _lfsr_bits(order: int, length: int, state: int) -> np.ndarray:
    """``length`` output bits of the Fibonacci LFSR of ``order`` from a non-zero state."""
    taps = _LFSR_TAPS[order]
    mask = (1 << order) - 1
    out = np.empty(length, dtype=np.int8)
    s = state
    for j in range(length):
        out[j] = s & 1
        fb = 0
        for t in taps:
            fb ^= (s >> (order - t)) & 1
        s = ((s >> 1) | (fb << (order - 1))) & mask
    return out


def prbs(
    n: int,
    *,
    T_s: float,
    T_u: float,
    amplitude: ArrayLike = _PRBS_AMPLITUDE,
    channels: int = 2,
    order: int | None = None,
    rng: int | np.random.Generator | None = None,
) -> np.ndarray:
    """Pseudo-random binary sequence inputs (section 7.1), levels ``+-amplitude``.

    A maximal-length Fibonacci LFSR of ``order`` bits is clocked once per hold period
    ``T_u``; each channel starts from its own random non-zero register state.

    Parameters
    ----------
    n : int
        Number of samples.
    T_s : float
        Sampling period [s].
    T_u : float
        Clock (hold) period [s].
    amplitude : float or array_like, shape (channels,), optional
        Level magnitude per channel [V]; the default ``sqrt(10)`` gives the variance
        10 V^2 of eq. (7.24).
    channels : int, optional
        Number of columns (2: ``[u_d, u_q]``).
    order : int, optional
        Register length in 2..16 (period ``2^order - 1`` clocks); default the smallest
        one whose period covers all clocks (16 if none does: the sequence repeats).
    rng : int or numpy.random.Generator, optional
        Seed or generator for the initial register states.

    Returns
    -------
    numpy.ndarray, shape (n, channels)
        Inputs for :func:`simulate`.

    Raises
    ------
    ValueError
        If ``n`` or ``channels`` is not a positive integer, ``T_s`` / ``T_u`` not
        positive, ``order`` outside 2..16 or ``amplitude`` of the wrong shape.

    Examples
    --------
    Levels ``+-sqrt(10)`` V, clocked every 2 samples; over a full period of the register
    the variance is that of eq. (7.24), 10 V^2:

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> np.round(pmlsm.prbs(6, T_s=1e-3, T_u=2e-3, rng=0), 3)
    array([[ 3.162, -3.162],
           [ 3.162, -3.162],
           [ 3.162,  3.162],
           [ 3.162,  3.162],
           [-3.162,  3.162],
           [-3.162,  3.162]])
    >>> u = pmlsm.prbs(1023, T_s=1e-3, T_u=1e-3, order=10, rng=0)
    >>> np.round(u.var(axis=0), 2)
    array([10., 10.])
    """
    n = _check_n(n)
    channels = _check_n(channels)
    T_s, T_u = _positive(T_s, "T_s"), _positive(T_u, "T_u")
    amp = _validate.as_finite_array(amplitude, "amplitude")
    amp = np.broadcast_to(amp, (channels,)) if amp.ndim == 0 else amp
    if amp.shape != (channels,):
        raise ValueError(f"`amplitude` must be a scalar or shape ({channels},); got {amp.shape}")
    level = _hold_levels(n, T_s, T_u)
    n_clocks = int(level[-1]) + 1
    if order is None:
        order = next((r for r in sorted(_LFSR_TAPS) if 2**r - 1 >= n_clocks), 16)
    elif order not in _LFSR_TAPS:
        raise ValueError(f"`order` must be an integer in 2..16; got {order!r}")
    gen = _validate.as_rng(rng)
    out = np.empty((n_clocks, channels))
    for c in range(channels):
        state = int(gen.integers(1, 2**order))
        out[:, c] = 2.0 * _lfsr_bits(order, n_clocks, state) - 1.0
    return (out * amp)[level]
