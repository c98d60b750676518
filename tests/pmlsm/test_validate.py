"""Tests of bingham_bayes.pmlsm.validate: ATO speed, current simulation, MSE."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from bingham_bayes import pmlsm
from bingham_bayes.pmlsm import (
    ATO_P,
    PMLSMParams,
    ato_coefficients,
    ato_speed,
    prgs,
    simulate,
    simulate_currents,
    validate,
    validation_mse,
)

T_S = 50e-6


def test_ato_tracks_a_speed_ramp_without_steady_state_error():
    # l = l0 + v0 t + a t^2 / 2 [mm]: v = v0 + a t; G(s) = s + O(s^3) tracks it exactly
    n = 4000
    t = np.arange(n) * T_S
    l0, v0, a = 12.0, 150.0, 4000.0
    v_est = ato_speed(l0 + v0 * t + 0.5 * a * t**2, T_s=T_S)
    settled = t > 40.0 / ATO_P  # start-up error v0 (P t)^2 / 2 exp(-P t): triple pole
    np.testing.assert_allclose(v_est[settled], (v0 + a * t)[settled], rtol=1e-8, atol=1e-8)
    # starts at rest: constant position gives zero speed from the first sample
    # (rounding: the coefficients are ~2/T_s times the input scale)
    np.testing.assert_allclose(ato_speed(np.full(100, 7.0), T_s=T_S), 0.0, atol=1e-8)


def test_ato_discretisation_is_the_bilinear_image_of_eq_7_29():
    b, a = ato_coefficients(T_S)
    w = np.array([1.0, 50.0, 500.0, 3000.0, 20000.0])  # rad/s
    _, h = signal.freqz(b, a, worN=w * T_S)
    # Tustin: H_d(e^{jwT}) = G(j (2/T) tan(wT/2))
    s = 1j * (2.0 / T_S) * np.tan(w * T_S / 2.0)
    P = ATO_P
    g = 3 * P**2 * s * (s + P / 3) / (s + P) ** 3
    np.testing.assert_allclose(h, g, rtol=1e-9)
    # and at low frequency it is a differentiator: G(jw) = jw (1 + 3 w^2/P^2 + ...)
    assert h[0] == pytest.approx(1j * w[0] * (1 + 3 * w[0] ** 2 / P**2), rel=1e-8)


def test_currents_at_constant_speed_reach_the_analytic_steady_state():
    p = PMLSMParams.table_7_1()
    theta = p.theta
    n = 3000
    v = np.full(n, 400.0)  # mm/s
    ud, uq = np.full(n, 1.2), np.full(n, 3.0)
    w = math.pi / 30.0 * 400.0  # electrical rad/s
    # 0 = Lq w iq - R id + ud ; 0 = -Ld w id - Psi w - R iq + uq
    A = np.array([[-p.R, p.L_q * w], [-p.L_d * w, -p.R]])
    i_ss = np.linalg.solve(A, [-1.2, p.Psi_PM * w - 3.0])
    for method in ("zoh", "solve_ivp"):
        m = n if method == "zoh" else 600
        i_d, i_q = simulate_currents(
            theta, ud[:m], uq[:m], v[:m], T_s=T_S, pole_pitch=30.0, method=method
        )
        if method == "zoh":
            assert i_d[-1] == pytest.approx(i_ss[0], rel=1e-9)
            assert i_q[-1] == pytest.approx(i_ss[1], rel=1e-9)
            zoh = (i_d, i_q)
        else:  # constant speed: the matrix exponential is exact
            np.testing.assert_allclose(zoh[0][:m], i_d, rtol=0, atol=1e-10)
            np.testing.assert_allclose(zoh[1][:m], i_q, rtol=0, atol=1e-10)


def test_currents_with_true_speed_reproduce_the_full_simulation():
    p = PMLSMParams.table_7_1()
    u = prgs(4001, T_s=T_S, T_u=10.2e-3, rng=3)
    rec = simulate(p, u, T_s=T_S, noise_cov=None)
    tr = rec.truth
    i_d, i_q = simulate_currents(p.theta, tr.u_d, tr.u_q, tr.v, T_s=T_S, pole_pitch=30.0)
    scale = max(np.max(np.abs(tr.i_d)), np.max(np.abs(tr.i_q)))
    # frozen mean speed per interval: second order in T_s, ~1e-6 of the current scale
    assert np.max(np.abs(i_d - tr.i_d)) < 1e-5 * scale
    assert np.max(np.abs(i_q - tr.i_q)) < 1e-5 * scale
    # the solve_ivp path (linearly interpolated speed) agrees likewise
    j_d, j_q = simulate_currents(
        p.theta, tr.u_d[:300], tr.u_q[:300], tr.v[:300], T_s=T_S, pole_pitch=30.0,
        method="solve_ivp",
    )
    assert np.max(np.abs(j_d - i_d[:300])) < 1e-5 * scale
    assert np.max(np.abs(j_q - i_q[:300])) < 1e-5 * scale


def test_validation_mse_is_the_mean_of_eq_7_30():
    g = np.random.default_rng(0)
    a, b, c, d = g.standard_normal((4, 50))
    expected = sum((a[k] - c[k]) ** 2 + (b[k] - d[k]) ** 2 for k in range(50))
    assert validation_mse(a, b, c, d, reduction="sum") == pytest.approx(expected, rel=1e-13)
    assert validation_mse(a, b, c, d) == pytest.approx(expected / 50, rel=1e-13)


def test_validate_with_true_parameters_scores_the_current_noise():
    p = PMLSMParams.table_7_1()
    cov = np.diag([0.3, 0.2, 0.0, 0.0, 0.0])
    n = 20001
    u = prgs(n, T_s=T_S, T_u=10.2e-3, rng=5)
    rec = simulate(p, u, T_s=T_S, noise_cov=cov, rng=6)
    res = validate(p.theta, rec, speed=rec.truth.v)
    # residual = measurement noise (up to ~1e-5 A simulation error and the initial
    # current error, which decays within a few ms): E = 0.3 + 0.2
    e2 = (rec.i_d - rec.truth.i_d) ** 2 + (rec.i_q - rec.truth.i_q) ** 2
    se = e2.std() / math.sqrt(n)
    assert abs(res.mse - 0.5) < 5 * se + 1e-3
    # wrong parameters score worse; ATO speed from the (noise-free) position works too
    worse = validate(1.5 * p.theta, rec, speed=rec.truth.v)
    assert worse.mse > res.mse + 0.1
    ato = validate(p.theta, rec, skip=400)
    assert ato.mse < worse.mse
    assert ato.speed.shape == (n,)


def test_bad_input():
    z = np.zeros(10)
    with pytest.raises(ValueError, match="`T_s`"):
        ato_speed(z, T_s=0.0)
    with pytest.raises(ValueError, match="`l` must be finite"):
        ato_speed([0.0, np.nan], T_s=T_S)
    with pytest.raises(ValueError, match=r"`theta` must have shape \(4,\)"):
        simulate_currents([1e-3, 1e-3, 1.0], z, z, z, T_s=T_S, pole_pitch=30.0)
    with pytest.raises(ValueError, match="positive inductances"):
        simulate_currents([-1e-3, 1e-3, 1.0, 0.1], z, z, z, T_s=T_S, pole_pitch=30.0)
    with pytest.raises(ValueError, match="`speed` must have length 10"):
        simulate_currents([1e-3, 1e-3, 1.0, 0.1], z, z, z[:5], T_s=T_S, pole_pitch=30.0)
    with pytest.raises(ValueError, match="`pole_pitch`"):
        simulate_currents([1e-3, 1e-3, 1.0, 0.1], z, z, z, T_s=T_S, pole_pitch=-1.0)
    with pytest.raises(ValueError, match="`i_q_hat` must have length 10"):
        validation_mse(z, z, z, z[:3])
    with pytest.raises(ValueError, match="`reduction`"):
        validation_mse(z, z, z, z, reduction="max")


# ---------------------------------------------------------------- validation band
def _held_out(noise: float, seed: int = 8):
    rng = np.random.default_rng(seed)
    p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    u = pmlsm.prgs(9000, T_s=T_s, T_u=17.24e-3, rng=rng)
    rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=noise * pmlsm.TABLE_7_1_NOISE_COV, rng=rng)
    return pmlsm.identify(rec.slice(0, 6000), record_every=0), rec.slice(6000, None)


def test_batch_simulation_is_simulate_currents_per_replicate():
    from bingham_bayes.pmlsm.validate import _simulate_batch

    rng = np.random.default_rng(3)
    p = pmlsm.PMLSMParams.table_7_1()
    n = 400
    ud, uq = rng.normal(0, 3, (3, n)), rng.normal(0, 3, (3, n))
    v = np.cumsum(rng.normal(0, 5, (3, n)), axis=1)
    th = p.theta * rng.uniform(0.5, 1.5, (3, 4))
    i0 = rng.normal(0, 1, (2, 3))
    out = _simulate_batch(th, ud, uq, v, T_s=pmlsm.TABLE_7_1_T_S, pole_pitch=30.0, i0=i0)
    for r in range(3):
        ref = simulate_currents(th[r], ud[r], uq[r], v[r], T_s=pmlsm.TABLE_7_1_T_S,
                                pole_pitch=30.0, initial_current=tuple(i0[:, r]))  # fmt: skip
        np.testing.assert_allclose(out[:, r], np.stack(ref), rtol=1e-12, atol=1e-12)


def test_band_floor_is_the_mse_at_the_truth_on_fresh_records():
    """The band's floor (noise replicates on one record) against the MSE at the true
    parameters on 200 independently simulated held-out records (the motor's ODE, fresh
    inputs and noise). Tolerance 5 combined Monte Carlo SE (false-failure rate ~6e-7)."""
    res, val = _held_out(0.1)
    band = pmlsm.validate.validation_band(res, val, skip=100)
    p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    rng = np.random.default_rng(12)
    mses = []
    for _ in range(200):
        u = pmlsm.prgs(3000, T_s=T_s, T_u=17.24e-3, rng=rng)
        rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=val.noise_cov, rng=rng)
        mses.append(pmlsm.validate(p.theta, rec, skip=100).mse)
    mses = np.array(mses)
    m, s = mses.mean(), mses.std(ddof=1)
    se = np.hypot(s / np.sqrt(mses.size), band.floor_sd / np.sqrt(band.replicates))
    assert abs(band.floor_mean - m) <= 5 * se
    rel = np.sqrt(1 / (2 * (mses.size - 1)) + 1 / (2 * (band.replicates - 1)))
    assert abs(np.log(band.floor_sd / s)) <= 5 * rel
    assert band.floor == pytest.approx(val.noise_cov[0, 0] + val.noise_cov[1, 1])


def test_band_excess_linearisation_matches_the_exact_simulation_at_the_corners():
    """The most the MAP's error adds, linearised, against the exact simulated MSE change
    at the 16 corners of the parameters' intervals (measured 2.6 % apart at 1/10 noise)."""
    from bingham_bayes.pmlsm.profile import profile_intervals

    res, val = _held_out(0.1)
    band = pmlsm.validate.validation_band(res, val, skip=100)
    th = res.posterior.mean
    lo, hi = profile_intervals(res, 1 - 1e-3 / 4)
    v0 = ato_speed(val.l, T_s=val.T_s)

    def sim(t):
        return np.stack(simulate_currents(t, val.u_d, val.u_q, v0, T_s=val.T_s,
                                          pole_pitch=val.pole_pitch,
                                          initial_current=(val.i_d[0], val.i_q[0])))[:, 100:]

    base = sim(th)
    corners = np.stack(np.meshgrid(*[[lo[j], hi[j]] for j in range(4)]), -1).reshape(-1, 4)
    exact = max(np.mean(np.sum((sim(c) - base) ** 2, axis=0)) for c in corners)
    assert band.excess_note == pytest.approx(exact, rel=0.1)
    z = 3.2905267314918945  # Phi^-1(1 - 1e-3 / 2)
    assert band.note[1] == pytest.approx(band.floor_mean + z * band.floor_sd + band.excess_note)
    assert band.note[0] == pytest.approx(band.floor_mean - z * band.floor_sd)


def test_band_bad_input():
    res, val = _held_out(0.1)
    short = pmlsm.validate.validation_band(res, val.slice(0, 30), skip=29)  # one sample scored
    assert np.isfinite(short.floor_mean) and short.note[0] < short.floor_mean
    with pytest.raises(ValueError, match="`skip`"):
        pmlsm.validate.validation_band(res, val, skip=len(val))
    with pytest.raises(ValueError, match="`replicates`"):
        pmlsm.validate.validation_band(res, val, replicates=2)
    with pytest.raises(ValueError, match="`window`"):
        pmlsm.validate.validation_band(res, val, window=0)
    with pytest.raises(ValueError, match="`record`"):
        pmlsm.validate.validation_band(res, val.signals())
    with pytest.raises(ValueError, match="at least 2 samples"):
        pmlsm.validate.validation_band(res, val.slice(0, 1))


def test_band_floor_on_a_window_is_the_floor_on_the_whole_part():
    """A 12,000-sample held-out part: the floor from 2,000-sample windows (sd scaled by
    sqrt(window / n)) against the replicates scoring every sample. 5 combined Monte
    Carlo SE (independent replicate seeds)."""
    rng = np.random.default_rng(21)
    p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    u = pmlsm.prgs(18000, T_s=T_s, T_u=17.24e-3, rng=rng)
    rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=0.1 * pmlsm.TABLE_7_1_NOISE_COV, rng=rng)
    res = pmlsm.identify(rec.slice(0, 6000), record_every=0)
    val = rec.slice(6000, None)
    full = pmlsm.validate.validation_band(res, val, skip=100, window=len(val), rng=1)
    win = pmlsm.validate.validation_band(res, val, skip=100, window=2000, rng=2)
    n, R = len(val) - 100, full.replicates
    se = np.hypot(full.floor_sd, win.floor_sd * np.sqrt(n / 2000)) / np.sqrt(R)
    assert abs(full.floor_mean - win.floor_mean) <= 5 * se
    assert abs(np.log(win.floor_sd / full.floor_sd)) <= 5 * np.sqrt(2 / (2 * (R - 1)))
    assert win.excess_note == full.excess_note
