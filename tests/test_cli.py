"""Tests of the ``bingham-bayes`` command line (bingham_bayes/cli.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bingham_bayes.cli import main
from bingham_bayes.pmlsm import read_csv

KEYS = ("L_d", "L_q", "R", "Psi_PM")


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    path = d / "motor.csv"
    assert main(["pmlsm", "simulate", "--output", str(path), "--seed", "3", "--samples", "4001",
                 "--noise-scale", "0.01"]) == 0  # fmt: skip
    return path


def test_simulate_writes_record_with_metadata(simulated):
    meta = json.loads(simulated.with_suffix(".json").read_text())
    assert meta["T_s"] == 50e-6
    assert meta["pole_pitch"] == 30.0
    np.testing.assert_allclose(np.array(meta["noise_cov"])[0, 0], 0.12)
    assert meta["params"]["L_d"] == 405e-6
    rec = read_csv(simulated)
    assert len(rec) == 4001


def test_identify_round_trip(simulated, tmp_path):
    out = tmp_path / "result"
    assert main(["pmlsm", "identify", str(simulated), "--output", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    rec = read_csv(simulated)
    for j, name in enumerate(KEYS):
        s = summary[name]
        assert set(s) >= {"map", "sd", "interval95"}
        lo, hi = s["interval95"]
        assert lo < s["map"] < hi and s["sd"] > 0
        # SI units: within a factor 2 of the truth (H, H, Ohm, Wb), R within 2%
        assert 0.5 < s["map"] / rec.params.theta[j] < 2.0
    assert abs(summary["R"]["map"] / rec.params.theta[2] - 1) < 0.02
    v = summary["validation"]
    assert v["mse_map"] > 0 and v["mse_prior_mean"] > v["mse_map"]
    for png in ("trajectory.png", "surrogates.png", "validation.png"):
        assert (out / png).stat().st_size > 10_000


def test_identify_flags_override_and_npz(tmp_path):
    path = tmp_path / "m.npz"
    assert main(["pmlsm", "simulate", "--output", str(path), "--samples", "2001"]) == 0
    out = tmp_path / "o"
    cov = np.array([0.0] * 25)
    cov[[0, 6, 12, 18, 24]] = [12.0, 12.0, 0.05, 0.05, 1e-4]
    args = ["pmlsm", "identify", str(path), "--output", str(out), "--no-plots", "--no-validate",
            "--no-progress", "--no-joint", "--Ts", "5e-5", "--pole-pitch", "30",
            "--noise-cov", *map(str, cov), "--prior-mean", "6e-4", "1e-3", "0.57", "0.039",
            "--prior-cov", "1e-8", "1e-8", "1e-2", "1e-4", "--forgetting", "0.9999"]  # fmt: skip
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["validation"] is None and summary["plots"] == []
    assert summary["identification"]["forgetting"] == 0.9999
    assert summary["identification"]["noise_cov"][0][1] == 0.0  # the flag, not the file's 5.0
    assert summary["prior"]["mean"] == [6e-4, 1e-3, 0.57, 0.039]
    assert not list(out.glob("*.png"))


def test_identify_refuses_indefinite_noise_cov(simulated, tmp_path, capsys):
    eq_727 = [0.3162, 0.37, 0, 0, 0, 0.37, 0.3162, 0, 0, 0, 0, 0, 0.1802, 0, 0,
              0, 0, 0, 0.1802, 0, 0, 0, 0, 0, 8.4853e-6]  # fmt: skip
    rc = main(["pmlsm", "identify", str(simulated), "--output", str(tmp_path), "--no-plots",
               "--noise-cov", *map(str, eq_727)])  # fmt: skip
    assert rc == 2
    assert "`noise_cov` must be positive semi-definite" in capsys.readouterr().err


def test_identify_refuses_nonpositive_Ts(simulated, tmp_path, capsys):
    rc = main(["pmlsm", "identify", str(simulated), "--output", str(tmp_path), "--Ts", "0"])
    assert rc == 2
    assert "`T_s` must be a finite positive number" in capsys.readouterr().err


def test_identify_names_line_and_column_of_bad_file(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("i_d,i_q,u_d,u_q,l\n0,0,0,0,0\n0,x,0,0,0\n")
    rc = main(["pmlsm", "identify", str(bad), "--output", str(tmp_path), "--Ts", "5e-5"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "line 3" in err and "'i_q'" in err
    missing = tmp_path / "missing.csv"
    missing.write_text("i_d,i_q,u_d,u_q\n0,0,0,0\n")
    assert main(["pmlsm", "identify", str(missing), "--output", str(tmp_path), "--Ts", "5e-5"]) == 2
    assert "l" in capsys.readouterr().err


def test_demo_prints_posterior_vs_truth(tmp_path, capsys):
    rc = main(["demo", "--samples", "4001", "--no-plots", "--no-progress", "--output",
               str(tmp_path)])  # fmt: skip
    assert rc == 0
    text = capsys.readouterr().out
    for name in KEYS:
        assert name in text
    assert "truth" in text and "95% interval" in text and "Validation MSE" in text
    assert json.loads((tmp_path / "summary.json").read_text())["L_d"]["sd"] > 0


def test_bingham_demo_still_runs(capsys):
    assert main(["bingham-demo", "--n", "2000"]) == 0
    assert "log normaliser" in capsys.readouterr().out


def test_identify_without_metadata_needs_pole_pitch(simulated, tmp_path, capsys):
    bare = tmp_path / "bare.csv"
    bare.write_text(simulated.read_text())  # no sidecar JSON next to it
    rc = main(["pmlsm", "identify", str(bare), "--output", str(tmp_path), "--no-plots"])
    assert rc == 2
    assert "pole pitch is unknown" in capsys.readouterr().err
    rc = main(["pmlsm", "identify", str(bare), "--output", str(tmp_path), "--no-plots",
               "--pole-pitch", "30"])  # fmt: skip
    assert rc == 2
    assert "noise covariance is unknown" in capsys.readouterr().err
