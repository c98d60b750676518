"""The record checks on the raw samples, before the identification (:func:`check_signals`).

``excitation``, ``channel_noise``, ``position_range``, ``t_column`` and ``sidecar``; what
each tests, and its measured false-note rate, is in :mod:`.checks`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import special  # not scipy.stats, whose import costs the command line 0.3 s

from ._check_core import _CHI2_1_MEDIAN, _UNIT, FACTOR_ERROR, P_NOTE, Check, _ok
from .model import CHANNELS

__all__ = ["check_signals"]

def check_signals(sig: np.ndarray, noise_cov: np.ndarray, *, T_s: float,
                  pole_pitch: float, origin: Any = None) -> list[Check]:  # fmt: skip
    """Check the raw samples against the noise model (cheap; before the identification).

    Parameters
    ----------
    sig : numpy.ndarray, shape (N, 5)
        Measured ``[i_d, i_q, u_d, u_q, l]`` (non-finite rows are left out).
    noise_cov : numpy.ndarray, shape (5, 5)
        Noise covariance of one sample.
    T_s, pole_pitch : float
        Sampling period [s] and pole pitch (unit of ``l``).
    origin : FileOrigin, optional
        What the file said (:class:`~bingham_bayes.pmlsm.io.FileOrigin`); the ``t``
        column and sidecar checks are skipped without it.

    Returns
    -------
    list of Check
        ``excitation``, ``channel_noise``, ``position_range``, ``t_column``, ``sidecar``.
    """
    S = np.asarray(noise_cov, dtype=float)
    ok = np.isfinite(sig).all(axis=1)
    x = sig[ok]
    out = [_excitation(x, S), _channel_noise(sig, S), _position_range(x, S)]
    out += [_t_column(origin, T_s), _sidecar(origin)]
    return out


#: Above this p-value for both currents the record is taken for pure noise (refused).
P_PURE_NOISE = 0.05


def _excitation(x: np.ndarray, S: np.ndarray) -> Check:
    n = x.shape[0]
    exp = "at least one current with power beyond its noise (p < 1e-3 against pure noise)"
    ps, ratios = [], []
    for j in (0, 1):
        if S[j, j] <= 0:
            return _ok("excitation", None, exp, None, "current noise variance is zero")
        q = float(np.sum(x[:, j] ** 2) / S[j, j])
        ps.append(float(special.chdtrc(n, q)))
        ratios.append(q / n)
    p = min(ps)
    if p < P_NOTE:
        return _ok("excitation", max(ratios), exp, p)
    msg = (f"the record looks like pure noise: the mean squares of i_d and i_q are "
           f"{ratios[0]:.3g} and {ratios[1]:.3g} times their noise variances (p = {p:.3g} "
           "against noise alone), so the motor was not excited and the record says nothing "
           "about its parameters; likely cause: no input voltage was applied, the wrong "
           "columns were recorded, or the noise covariance is far too large")  # fmt: skip
    if p < P_PURE_NOISE:  # some power beyond the noise, not much: weak, not absent
        msg = (f"the excitation is weak: the mean squares of i_d and i_q are "
               f"{ratios[0]:.3g} and {ratios[1]:.3g} times their noise variances (p = {p:.3g} "
               "against noise alone), so the record tells little about the parameters; a "
               "longer or more strongly excited record helps")  # fmt: skip
        return Check("excitation", "note", max(ratios), exp, p, msg)
    return Check("excitation", "error", max(ratios), exp, p, msg)


def _channel_noise(sig: np.ndarray, S: np.ndarray) -> Check:
    exp = f"high-frequency variance / modelled noise variance in [1/{FACTOR_ERROR:g}, " \
          f"{FACTOR_ERROR:g}] (above 1: signal adds to it)"  # fmt: skip
    d2 = sig[2:] - 2.0 * sig[1:-1] + sig[:-2]
    bad = []
    worst_r = 1.0
    for j, ch in enumerate(CHANNELS):
        col = d2[:, j]
        col = col[np.isfinite(col)]
        if col.size < 10 or S[j, j] <= 0:
            continue
        r = float(np.median(col * col) / (6.0 * _CHI2_1_MEDIAN) / S[j, j])
        if abs(math.log(max(r, 1e-300))) > abs(math.log(worst_r)):
            worst_r = max(r, 1e-300)
        if r < 1.0 / FACTOR_ERROR or r > FACTOR_ERROR:
            bad.append((ch, r))
    if not bad:
        return _ok("channel_noise", worst_r, exp)
    parts = []
    low = False
    for ch, r in bad:
        if r < 1.0 / FACTOR_ERROR:
            low = True
            unit = _UNIT[ch]
            guess = {"mm": "m instead of mm", "A": "kA or the noise covariance in mA^2",
                     "V": "kV or the noise covariance in mV^2"}[unit]  # fmt: skip
            size = (f"{r:.3g} times the modelled variance (sd {math.sqrt(1.0 / r):.3g} times "
                    "smaller)" if r > 0 else "zero (the channel has no noise)")  # fmt: skip
            parts.append(f"{ch}: its sample-to-sample noise is {size}; likely cause: {ch} in "
                         f"{guess}, or a noise covariance too large for {ch}")  # fmt: skip
        else:
            unit = _UNIT[ch]
            guess = {"mm": "um instead of mm", "A": "mA instead of A",
                     "V": "mV instead of V"}[unit]  # fmt: skip
            parts.append(f"{ch}: its sample-to-sample variation is {r:.3g} times the modelled "
                         f"noise variance; likely cause: {ch} in {guess}, a noise covariance "
                         f"too small for {ch}, or fast dynamics in {ch}")  # fmt: skip
    sev = "error" if low else "note"
    ch0, r0 = bad[0]
    msg = ("the record's noise does not match the noise covariance channel by channel "
           "(second differences against 6 sigma^2): " + "; ".join(parts))
    return Check("channel_noise", sev, r0, exp, None, msg)


def _position_range(x: np.ndarray, S: np.ndarray) -> Check:
    exp = "position range at least 100 position-noise sd"
    sd = math.sqrt(max(S[4, 4], 0.0))
    span = float(np.ptp(x[:, 4])) if x.shape[0] else 0.0
    if sd == 0.0:
        return _ok("position_range", None, exp, None, "position noise variance is zero")
    r = span / sd
    if r >= 100.0:
        return _ok("position_range", r, exp)
    msg = (f"the position spans only {r:.3g} noise sd ({span:.3g} against a noise sd of "
           f"{sd:.3g}), so the speed terms and Psi_PM are barely informed; likely cause: "
           "the motor hardly moved, or the position is in m while the noise covariance and "
           "the pole pitch are in mm")  # fmt: skip
    return Check("position_range", "note", r, exp, None, msg)


def _t_column(origin: Any, T_s: float) -> Check:
    exp = f"t increasing by T_s = {T_s:.6g} s (0.1% on average, 1% per step)"
    t = None if origin is None else origin.t
    if t is None or t.size < 2:
        return Check("t_column", "skipped", None, exp, None, "no t column")
    dt = np.diff(t)
    mean_dt = float(np.mean(dt))
    src = {"argument": "given as an option/argument", "metadata": "from the metadata",
           "t column": "from the t column"}.get(origin.T_s_from, "")  # fmt: skip
    if np.all(dt > 0) and abs(mean_dt / T_s - 1.0) <= 1e-3 \
            and np.max(np.abs(dt - T_s)) <= 1e-2 * T_s:  # fmt: skip
        return _ok("t_column", mean_dt, exp)
    if np.all(dt < 0):
        what, sev = f"decreases (the file is reversed: mean step {mean_dt:.3g} s)", "error"
    elif np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        what = (f"is not increasing (sample {k + 1} is at {t[k + 1]:.6g} s after "
                f"{t[k]:.6g} s): samples are out of order or repeated")  # fmt: skip
        sev = "note"
    elif abs(mean_dt / T_s - 1.0) > 1e-3:
        f = mean_dt / T_s
        ms = " (a t column in ms, or T_s in ms?)" if 300 < f < 3000 or 3e-4 < f < 3e-3 else ""
        what = f"steps by {mean_dt:.6g} s on average, {f:.4g} times T_s{ms}"
        sev = "error" if (f > FACTOR_ERROR or f < 1 / FACTOR_ERROR) else "note"
    else:
        j = int(np.argmax(np.abs(dt - T_s)))
        what = f"is not uniformly sampled (step {j + 1} is {dt[j]:.6g} s)"
        sev = "note"
    msg = (f"the t column of {origin.source} {what}, but T_s = {T_s:.6g} s ({src}); likely "
           "cause: T_s or the t column in the wrong unit, a reversed or edited file, or "
           "lost samples")  # fmt: skip
    return Check("t_column", sev, mean_dt, exp, None, msg)


def _sidecar(origin: Any) -> Check:
    from .io import _FORMAT, _VERSION

    exp = f"format {_FORMAT!r}, version <= {_VERSION} (or absent)"
    if origin is None:
        return Check("sidecar", "skipped", None, exp, None, "not read from a file")
    meta = origin.metadata
    probs = []
    fmt = meta.get("format")
    if fmt is not None and fmt != _FORMAT:
        probs.append(f"format {fmt!r} is not {_FORMAT!r} (metadata of another program?)")
    ver = meta.get("version")
    if ver is not None:
        if isinstance(ver, bool) or not isinstance(ver, int):
            probs.append(f"version {ver!r} is not an integer")
        elif ver > _VERSION:
            probs.append(f"version {ver} is newer than this package reads ({_VERSION}); its "
                         "fields may mean something else")  # fmt: skip
        elif ver < 1:
            probs.append(f"version {ver} is not a version of the format")
    if not probs:
        return _ok("sidecar", None if not isinstance(ver, int) else float(ver), exp)
    msg = (f"the metadata of {origin.source}: " + "; ".join(probs) + "; the metadata "
           "(T_s, pole pitch, noise covariance) may not be what this package assumes")
    return Check("sidecar", "note", None, exp, None, msg)
