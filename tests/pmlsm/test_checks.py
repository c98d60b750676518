"""The record checks of :mod:`bingham_bayes.pmlsm.checks`: each fails on a record made to
fail it and passes on a clean one; the residual null is tested against Monte Carlo.

Clean records are fixed-seed Tab. 7.1 simulations; a clean check fails with probability
below 1e-3 (the note level) per check, so each pass assertion has a false-failure rate
below 1e-3 (measured false-note rates: benchmarks/bench_pmlsm_checks.py).
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from bingham_bayes import pmlsm
from bingham_bayes.cli import main
from bingham_bayes.distributions.normal import Normal
from bingham_bayes.pmlsm import checks as ck

P = pmlsm.PMLSMParams.table_7_1()
THETA = P.theta
T_S = pmlsm.TABLE_7_1_T_S


def _record(n: int, noise: float, seed: int):
    rng = np.random.default_rng(seed)
    u = pmlsm.prgs(n, T_s=T_S, T_u=17.24e-3, rng=rng)
    return pmlsm.simulate(P, u, T_s=T_S, noise_cov=noise * pmlsm.TABLE_7_1_NOISE_COV, rng=rng)


@pytest.fixture(scope="module")
def clean():
    return _record(6000, 0.1, 7)


@pytest.fixture(scope="module")
def clean_result(clean):
    return pmlsm.identify(clean, record_every=0)


def _by_name(res) -> dict:
    return {c.name: c for c in res.checks}


def _failed(rec, **kw) -> dict:
    res = pmlsm.identify(rec, record_every=0, allow_inconsistent=True, **kw)
    return {c.name: c for c in res.checks if c.failed}


def test_clean_record_passes_every_check(clean_result):
    found = _by_name(clean_result)
    assert set(found) >= {"excitation", "channel_noise", "position_range", "t_column",
                          "sidecar", "residual_eq1", "residual_eq2", "equations_agree",
                          "physical_range", "large_sample", "time_scale",
                          "prior_distance"}  # fmt: skip
    assert [c.name for c in clean_result.checks if c.failed] == []
    assert clean_result.notes == []
    for c in clean_result.checks:
        json.dumps(c.to_json())


def test_residual_null_moments_match_monte_carlo():
    """Q at the true theta over noise draws: mean and the lag-aware variance of the null."""
    base = _record(600, 0.1, 3)
    clean_sig = base.truth.signals()
    S = base.noise_cov
    sc = pmlsm.synthesized_covariance(S, base)  # exact (true-signal) row covariances
    rng = np.random.default_rng(11)
    K = 400
    for eq, th, Sig in ((1, THETA[:3], sc.Sigma_1), (2, THETA, sc.Sigma_2)):
        qs, means, varis = [], [], []
        for _ in range(K):
            sig = clean_sig + rng.multivariate_normal(np.zeros(5), S, size=clean_sig.shape[0])
            st = ck.residual_statistics(sig, th, eq, Sigma=Sig, noise_cov=S, T_s=T_S,
                                        pole_pitch=P.pole_pitch)  # fmt: skip
            qs.append(st["Q"])
            means.append(st["mean"])
            varis.append(st["var"])
        qs = np.array(qs)
        m, v = np.mean(means), np.mean(varis)
        # mean within 5 SE; sample variance within 5 SE (relative SE sqrt(2 / (K - 1)))
        assert abs(qs.mean() - m) < 5 * np.sqrt(v / K)
        assert abs(qs.var(ddof=1) / v - 1) < 5 * np.sqrt(2 / (K - 1))
        # the rows' lag correlation matters: the independent-rows variance is too small
        assert v > 1.2 * 2 * m


def test_residual_check_statistic_carries_the_verified_null_to_the_map(clean, clean_result):
    """The check's statistic (at the MAP, the plug-in Sigma_j, the null's moments on every
    s-th row) against the one at the truth over every row, whose null is verified above.

    The MAP lowers Q by the quadratic form s' H^-1 s of the score: mean tr(H^-1 J), the
    fit correction, and sd at most sqrt(2) times it (all weight on one chi^2_1), so the
    drop lies within 5 of those sd of it. The null variance at the MAP is the one at the
    truth to 1e-3 (measured relative spread 1e-4 on 5,000-sample records at 1/10 noise).
    """
    res, sig = clean_result, clean.signals()
    est, la = res.estimator, res.lag_aware
    for eq, th, S, H, J, th0 in ((1, la.theta_1, res.Sigma_1, la.H_1, la.J[:3, :3], THETA[:3]),
                                 (2, la.theta_2, res.Sigma_2, la.H_2, la.J[3:, 3:], THETA)):
        at_map = ck.equation_statistics(est, eq, th, S, sig, H, J)
        at_truth = ck.residual_statistics(sig, th0, eq, Sigma=S, noise_cov=clean.noise_cov,
                                          T_s=T_S, pole_pitch=P.pole_pitch)  # fmt: skip
        fc = at_truth["mean"] - at_map["mean"]
        assert fc == pytest.approx(ck._fit_correction(H, J, th, S))
        drop = at_truth["Q"] - at_map["Q"]
        assert drop >= 0.0  # the MAP minimises Q (flat prior)
        assert abs(drop - fc) <= 5 * np.sqrt(2) * fc
        assert at_map["var"] / at_truth["var"] == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("factor", [0.25, 4.0])
def test_residual_checks_flag_a_wrong_noise_level(clean, factor):
    with pytest.raises(ck.InconsistentRecordError, match="residual_eq1") as exc:
        pmlsm.identify(clean, noise_cov=factor * clean.noise_cov, record_every=0)
    assert {c.name for c in exc.value.checks} >= {"residual_eq1", "residual_eq2"}
    bad = _failed(clean, noise_cov=factor * clean.noise_cov)
    assert bad["residual_eq1"].measured == pytest.approx(1 / factor, rel=0.1)
    assert "noise covariance" in bad["residual_eq1"].message


def test_estimated_noise_scale_restores_the_intervals(clean, clean_result):
    res = pmlsm.identify(clean, noise_cov=4.0 * clean.noise_cov, record_every=0,
                         noise_scale="estimate")  # fmt: skip
    for eq in ("eq1", "eq2"):
        lo, hi = res.noise_scale[eq]["interval"]
        assert lo < 0.25 < hi and hi - lo < 0.05
    # the MAPs move only through the moment matching of Sigma_j (not linear in the noise
    # covariance; measured: 0.003 sd); the sd come back to the right noise's
    ref = clean_result.posterior
    assert np.all(np.abs(res.posterior.mean - ref.mean) < 0.05 * ref.std)
    np.testing.assert_allclose(res.posterior.std, clean_result.posterior.std, rtol=0.03)
    assert not any(c.failed for c in res.checks if c.name.startswith("residual"))
    with pytest.raises(ValueError, match="noise_scale"):
        pmlsm.identify(clean, noise_scale="guess")


def test_channel_noise_and_position_range_flag_a_position_in_metres(clean):
    rec = dataclasses.replace(clean, l=clean.l / 1000.0, truth=None)
    with pytest.raises(ck.InconsistentRecordError, match="channel_noise"):
        pmlsm.identify(rec, record_every=0)
    bad = _failed(rec)
    assert "l in m instead of mm" in bad["channel_noise"].message
    assert bad["position_range"].severity == "note" and bad["position_range"].measured < 100


def test_channel_noise_flags_currents_in_milliamps(clean):
    rec = dataclasses.replace(clean, i_d=1e3 * clean.i_d, i_q=1e3 * clean.i_q, truth=None)
    bad = _failed(rec)
    assert "mA instead of A" in bad["channel_noise"].message
    assert bad["residual_eq1"].severity == "error"


def test_excitation_refuses_a_pure_noise_record(clean):
    rng = np.random.default_rng(5)
    e = rng.multivariate_normal(np.zeros(5), clean.noise_cov, size=len(clean))
    rec = pmlsm.MeasurementRecord(T_s=T_S, i_d=e[:, 0], i_q=e[:, 1], u_d=e[:, 2],
                                  u_q=e[:, 3], l=e[:, 4], pole_pitch=30.0,
                                  noise_cov=clean.noise_cov)  # fmt: skip
    with pytest.raises(ck.InconsistentRecordError, match="pure noise") as exc:
        pmlsm.identify(rec, record_every=0)
    assert [c.name for c in exc.value.checks] == ["excitation"]


def test_sign_convention_flags_agreement_and_physical_range(clean):
    rec = dataclasses.replace(clean, l=-clean.l, truth=None)
    bad = _failed(rec)
    assert "Psi_PM" in bad["physical_range"].message
    assert bad["equations_agree"].p_value < ck.P_NOTE


def test_time_scale_flags_T_s_in_ms(clean):
    bad = _failed(dataclasses.replace(clean, T_s=1e3 * T_S, truth=None))
    assert "in ms" in bad["time_scale"].message


def test_large_sample_flags_a_record_of_one_voltage_step():
    bad = _failed(_record(300, 1.0, 2))
    assert "normal (sandwich) intervals are too narrow" in bad["large_sample"].message
    assert "unbounded" in bad["large_sample"].message


def test_prior_distance_names_a_prior_in_micro_units(clean, clean_result):
    uh = Normal(np.array([607.0, 997.0, 570.0, 38.9]), np.diag([1e4, 1e4, 1e4, 1e2]))
    bad = _failed(clean, prior=uh)
    assert "uH, mOhm, mWb" in bad["prior_distance"].message
    sd = 0.2 * THETA
    near = Normal(THETA + 0.5 * sd, np.diag(sd**2))
    res = pmlsm.identify(clean, prior=near, record_every=0)
    assert _by_name(res)["prior_distance"].severity == "ok"


@pytest.fixture(scope="module")
def held_out():
    """A 9,000-sample record: the first 6,000 identify, the last 3,000 validate."""
    rec = _record(9000, 0.1, 8)
    res = pmlsm.identify(rec.slice(0, 6000), record_every=0)
    return res, rec.slice(6000, None)


def _validation(res, val):
    band = pmlsm.validate.validation_band(res, val, skip=100)
    mse = pmlsm.validate(res.posterior.mean, val, skip=100).mse
    return ck.check_validation(mse, val.noise_cov, samples=len(val) - 100, band=band), band


def test_validation_check_passes_a_clean_record(held_out):
    c, band = _validation(*held_out)
    assert c.severity == "ok", c.message
    floor = band.floor
    assert band.note[0] < floor < band.note[1] < band.error[1]
    assert band.error[0] < band.note[0]
    assert ck.check_validation(None, held_out[1].noise_cov, samples=0).severity == "skipped"


def test_validation_check_flags_a_motor_that_changed(held_out):
    """Held-out data of a motor whose resistance rose by 30 %: the MAP misses them."""
    res, val = held_out
    rng = np.random.default_rng(81)
    u = pmlsm.prgs(3000, T_s=T_S, T_u=17.24e-3, rng=rng)
    hot = dataclasses.replace(P, R=1.3 * P.R)
    changed = pmlsm.simulate(hot, u, T_s=T_S, noise_cov=val.noise_cov, rng=rng)
    c, band = _validation(res, changed)
    assert c.failed and c.measured > band.note[1] / band.floor
    assert "changed" in c.message


def test_validation_check_flags_a_current_noise_given_too_large(held_out):
    """The current noise covariance stated 4 times too large: fitted better than allowed."""
    res, val = held_out
    S = val.noise_cov.copy()
    S[:2, :2] *= 4.0
    c, _ = _validation(res, dataclasses.replace(val, noise_cov=S))
    assert c.severity == "error" and "too large" in c.message


def _csv(rec, path, edit=None, meta_edit=None):
    pmlsm.write_csv(rec, path)
    if edit is not None:
        lines = path.read_text().splitlines()
        path.write_text("\n".join(edit(lines)) + "\n")
    if meta_edit is not None:
        side = pmlsm.sidecar_path(path)
        meta = json.loads(side.read_text())
        meta_edit(meta)
        side.write_text(json.dumps(meta))
    return path


def _t_swap(lines):
    """Swap the t cells of data lines 10 and 11 (non-monotonic)."""
    a, b = lines[10].split(","), lines[11].split(",")
    a[0], b[0] = b[0], a[0]
    lines[10], lines[11] = ",".join(a), ",".join(b)
    return lines


def _t_reverse(lines):
    ts = [ln.split(",", 1) for ln in lines[1:]]
    t = [x[0] for x in ts][::-1]
    return [lines[0]] + [f"{tt},{x[1]}" for tt, x in zip(t, ts, strict=True)]


def test_t_column_and_sidecar(clean, tmp_path):
    rec = clean.slice(0, 3000)
    ok = pmlsm.read_csv(_csv(rec, tmp_path / "ok.csv"))
    res = pmlsm.identify(ok, record_every=0)
    assert _by_name(res)["t_column"].severity == "ok"
    assert _by_name(res)["sidecar"].severity == "ok"
    # T_s given in s where the file says 5e-5 s: a factor of 1e6
    wrong = pmlsm.read_csv(tmp_path / "ok.csv", T_s=50.0)
    with pytest.raises(ck.InconsistentRecordError, match="t_column"):
        pmlsm.identify(wrong, record_every=0)
    rev = pmlsm.read_csv(_csv(rec, tmp_path / "rev.csv", edit=_t_reverse))
    assert "reversed" in _failed(rev)["t_column"].message
    swap = pmlsm.read_csv(_csv(rec, tmp_path / "swap.csv", edit=_t_swap))
    c = _failed(swap)["t_column"]
    assert c.severity == "note" and "not increasing" in c.message

    def fmt(meta):
        meta["format"], meta["version"] = "someone else's log", 7

    def slow(meta):
        meta["T_s"] = 2 * T_S  # the sidecar contradicts the t column by a factor of 2

    c = _failed(pmlsm.read_csv(_csv(rec, tmp_path / "slow.csv", meta_edit=slow)))["t_column"]
    assert c.severity == "note" and "0.5 times T_s" in c.message
    other = pmlsm.read_csv(_csv(rec, tmp_path / "fmt.csv", meta_edit=fmt))
    msg = _failed(other)["sidecar"].message
    assert "someone else's log" in msg and "version 7" in msg
    assert other.slice(0, 10).origin.t.shape == (10,)


def test_t_column_in_ms_without_T_s_is_flagged_by_the_time_scale(clean, tmp_path):
    rec = clean.slice(0, 3000)

    def ms(lines):
        out = [lines[0]]
        for ln in lines[1:]:
            t, rest = ln.split(",", 1)
            out.append(f"{float(t) * 1e3!r},{rest}")
        return out

    def no_T_s(meta):
        del meta["T_s"]

    r = pmlsm.read_csv(_csv(rec, tmp_path / "ms.csv", edit=ms, meta_edit=no_T_s))
    assert r.T_s == pytest.approx(1e3 * T_S) and r.origin.T_s_from == "t column"
    assert "time_scale" in _failed(r)


# ---------------------------------------------------------------------- command line
@pytest.fixture(scope="module")
def record_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("chk") / "r.csv"
    assert main(["pmlsm", "simulate", "--output", str(path), "--samples", "6001",
                 "--noise-scale", "0.1", "--seed", "4"]) == 0  # fmt: skip
    return path


def test_cli_summary_has_schema_and_checks(record_file, tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["pmlsm", "identify", str(record_file), "--output", str(out), "--no-plots",
                 "--no-progress"]) == 0  # fmt: skip
    s = json.loads((out / "summary.json").read_text())
    assert s["schema_version"] == 2 and s["noise_scale"] is None
    names = [c["check"] for c in s["checks"]]
    assert "residual_eq1" in names and "validation" in names and "t_column" in names
    assert s["notes"] == [] and all(c["severity"] in ("ok", "skipped") for c in s["checks"])


def test_cli_refuses_a_gross_inconsistency_unless_allowed(record_file, tmp_path, capsys):
    out = tmp_path / "o"
    argv = ["pmlsm", "identify", str(record_file), "--output", str(out), "--no-plots",
            "--no-progress", "--Ts", "50"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "t_column" in err and "--allow-inconsistent" in err and "Traceback" not in err
    assert not out.exists()
    assert main(argv + ["--allow-inconsistent"]) == 0
    text = capsys.readouterr().out
    assert "check t_column (error)" in text and "check time_scale (note)" in text
    s = json.loads((out / "summary.json").read_text())
    assert any(n.startswith("check t_column") for n in s["notes"])


def test_cli_estimates_the_noise_scale(record_file, tmp_path, capsys):
    cov = (0.4 * pmlsm.TABLE_7_1_NOISE_COV).ravel()  # 4 x the record's noise
    out = tmp_path / "o"
    argv = ["pmlsm", "identify", str(record_file), "--output", str(out), "--no-plots",
            "--no-progress", "--noise-cov", *map(repr, cov.tolist())]  # fmt: skip
    assert main(argv) == 2
    assert "residual_eq1" in capsys.readouterr().err
    assert main(argv + ["--estimate-noise-scale"]) == 0
    s = json.loads((out / "summary.json").read_text())
    for eq in ("eq1", "eq2"):
        lo, hi = s["noise_scale"][eq]["interval"]
        assert lo < 0.25 < hi


def test_cli_simulate_defaults_seed_5_is_flagged_as_weakly_informed(tmp_path, capsys):
    """Full eq. 7.25 noise, 7,000 identification samples: L_d 5 sd off -> large_sample."""
    path = tmp_path / "r.csv"
    assert main(["pmlsm", "simulate", "--output", str(path), "--seed", "5"]) == 0
    out = tmp_path / "o"
    assert main(["pmlsm", "identify", str(path), "--output", str(out), "--no-joint",
                 "--no-plots", "--no-progress"]) == 0  # fmt: skip
    assert "check large_sample (note)" in capsys.readouterr().out


def test_prior_distance_on_a_weak_record_is_a_note_not_a_refusal(tmp_path, capsys):
    # 1,000 samples at the full eq. 7.25 noise: the data's normal approximation is too
    # narrow, so the distance to the thesis's prior is large (p = 1.6e-8): a note about the
    # prior, never a refusal of this clean record
    from bingham_bayes.cli import main

    rec = tmp_path / "r.csv"
    assert main(["pmlsm", "simulate", "--output", str(rec), "--samples", "1000",
                 "--seed", "1"]) == 0  # fmt: skip
    out = tmp_path / "o"
    assert main(["pmlsm", "identify", str(rec), "--output", str(out), "--prior", "table-7.1",
                 "--no-plots", "--no-progress"]) == 0  # fmt: skip
    s = json.loads((out / "summary.json").read_text())
    checks = {c["check"]: c for c in s["checks"]}
    assert checks["prior_distance"]["severity"] == "note"


@pytest.mark.parametrize(("ratio", "severity"), [(1.0, "error"), (1.05, "note"), (1.2, "ok")])
def test_excitation_pure_noise_weak_and_excited(ratio, severity):
    # sum i^2 / sigma^2 = N ratio exactly against chi^2_N (N = 3000): p about 0.49, 0.028,
    # 1e-26: pure noise is refused, weak excitation a note, a clear one passes
    from bingham_bayes.pmlsm import _signal_checks

    n = 3000
    S = np.diag([2.0, 3.0, 1.0, 1.0, 1.0])
    x = np.tile(np.sqrt(ratio * np.diag(S)), (n, 1))
    c = _signal_checks._excitation(x, S)
    assert c.name == "excitation" and c.severity == severity
