"""papers/thesis/fig7_12_7_14.py (Sec. 7.5, synthetic stand-in) runs with quick=True.

The robust claims: identified parameters validate better than the datasheet prior; the
ATO speed is far smoother than the Euler difference; and the independent cross-checks
recorded in the result (noise levels, ATO discretisation, MSE by an independent
integrator and its theoretical floor) agree.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # papers/ is not part of the installed package
    sys.path.insert(0, str(ROOT))

from papers.thesis import _runner, fig7_12_7_14  # noqa: E402


def _serial(fn, items, desc=None):
    return [fn(x) for x in items]


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig7_12")
    res = fig7_12_7_14.run(out, quick=True, map_fn=_serial)
    _runner.write_json(out / "fig7_12-7_14.json", res)  # must be JSON-serialisable
    return out, json.loads((out / "fig7_12-7_14.json").read_text())


def test_pngs_and_synthetic_labels(result):
    out, r = result
    assert fig7_12_7_14.FIGURES == {"7.12-7.14": fig7_12_7_14.run}
    assert len(r["png"]) == 4
    for name in r["png"]:
        assert (out / name).stat().st_size > 10_000
    assert r["settings"]["synthetic_stand_in"] is True
    assert "not available" in r["note"]
    assert r["comparison"]
    for row in r["comparison"]:
        assert "SYNTHETIC" in row["quantity"]
        assert set(row) == {"quantity", "thesis", "ours", "note"}
    first = r["comparison"][0]
    assert first["thesis"] == pytest.approx([391.42, 425.04, 361.44, 30.43])


def test_identified_parameters_validate_better_than_datasheet(result):
    _, r = result
    m = r["example_run"]["validation_mse"]
    assert m["MAP"] < m["datasheet"]
    assert m["joint"] < m["datasheet"]
    assert m["MAP"] < 1.2 * m["truth"]
    assert r["repetitions"]["frac_map_better_than_datasheet"] == 1.0
    # the well-excited parameters are recovered (Psi_PM is weakly informed here and
    # stays near the prior: not asserted)
    assert np.all(np.abs(r["example_run"]["map_rel_err"][:3]) < 0.1)


def test_ato_speed_is_smoother_than_euler(result):
    _, r = result
    sp = r["example_run"]["speed"]
    assert sp["hf_ratio"] < 1e-2
    assert r["repetitions"]["hf_ratio_max"] < 1e-2
    assert sp["rms_err_ato"] < 0.2 * sp["rms_err_euler"]
    # independent checks of the noise and of the discretisation of (7.29)
    assert sp["euler_noise_var"] == pytest.approx(sp["euler_noise_var_theory"], rel=0.05)
    assert sp["ato_noise_var"] == pytest.approx(sp["ato_noise_var_theory"], rel=0.1)
    assert sp["ato_vs_lsim_rel"] < 1e-3
    assert sp["coef_max_abs_diff"] < 1e-8


def test_independent_validation_and_noise_checks(result):
    _, r = result
    e = r["example_run"]
    for k, v in e["validation_mse_independent_rk4"].items():
        assert v == pytest.approx(e["validation_mse"][k], rel=1e-3)
        assert e["validation_mse_recomputed"][k] == pytest.approx(e["validation_mse"][k])
    assert e["validation_mse"]["truth"] == pytest.approx(e["mse_floor_theory"], rel=0.05)
    for frac in e["frac_inside_sigma"].values():
        assert abs(frac - 0.6827) < 0.02
    assert e["noise_cov_max_rel_err_diag"] < 0.05


def test_posterior_follows_less_uncertain_surrogate(result):
    _, r = result
    assert r["repetitions"]["frac_sd1_lt_sd2_Ld"] == 1.0
    assert r["repetitions"]["frac_sd2_lt_sd1_Lq"] == 1.0
