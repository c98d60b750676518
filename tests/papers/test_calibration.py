"""papers/thesis/calibration.py: the quick calibration map through the runner.

Deterministic checks: with a flat prior the EIV and Laplace intervals share the MAP and
the EIV sd is never smaller, so per data set its |err|/sd is never larger and its
interval never misses where Laplace covers; both orderings must hold for the medians and
coverages. Statistical check: EIV coverage at reliability 0.9, N = 500 of at least 24 of
30 data sets (P(fewer) = 5.7e-4 at a true coverage of 0.95).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # papers/ is not part of the installed package
    sys.path.insert(0, str(ROOT))

from papers.thesis import _runner, calibration  # noqa: E402


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("calibration")
    rc = _runner.main(["calibration", "--output", str(d), "--quick", "--jobs", "1",
                       "--no-progress"])  # fmt: skip
    assert rc == 0
    return d


def rows(out: Path) -> list[dict]:
    return record(out)["rows"]


def record(out: Path, fig: str = calibration.FIG) -> dict:
    return json.loads((out / f"{_runner.stem(fig)}.json").read_text())


def test_outputs(out):
    data = record(out)
    assert data["quick"] is True
    for name in data["png"]:
        assert (out / name).stat().st_size > 10_000
    md = (out / "calibration.md").read_text()
    assert "B-GTLS, fixed truth" in md and "KL to the structural reference" in md
    noise = record(out, calibration.FIG_NOISE)
    assert "Unknown noise scale" in (out / "calibration_noise.md").read_text()
    assert noise["noise_scale"] and noise["scatter"]
    block = calibration.readme_block(data, noise)
    assert "B-GTLS, fixed truth" in block and "Unknown noise scale" in block
    assert data["comparison"]
    cells = {(r["setting"], r["form"], r["reliability"], r["n"], r["method"]) for r in data["rows"]}
    q = calibration.QUICK
    expect = len(q["reliabilities"]) * len(q["ns"])
    assert len({c for c in cells if c[:2] == ("bgtls", "fixed") and c[4] == "structural"}) == expect
    assert len({c for c in cells if c[0] == "btls" and c[4] == "vb"}) == 2 * expect
    for r in data["rows"]:
        assert 0.0 <= r["coverage"] <= 1.0 or r["data_sets"] == 0
        assert r["data_sets"] + r["failures"] >= 1


def test_eiv_dominates_laplace_with_a_flat_prior(out):
    by = {(r["form"], r["reliability"], r["n"], r["method"], r["parameter"]): r
          for r in rows(out) if r["setting"] == "bgtls"}  # fmt: skip
    for (form, rel, n, method, par), r in by.items():
        if form != "fixed" or method != "eiv":
            continue
        lap = by[(form, rel, n, "laplace", par)]
        if r["data_sets"] == lap["data_sets"] == calibration.QUICK["reps"]:
            assert r["coverage"] >= lap["coverage"]
            assert r["median_abs_err_over_sd"] <= lap["median_abs_err_over_sd"] + 1e-12


def test_eiv_covers_at_high_reliability_and_is_closer_to_the_reference(out):
    by = {(r["setting"], r["form"], r["reliability"], r["n"], r["method"], r["parameter"]): r
          for r in rows(out)}  # fmt: skip
    for par in ("x1", "x2", "intercept"):
        assert by[("bgtls", "fixed", 0.9, 500, "eiv", par)]["coverage"] >= 24 / 30
    eiv = by[("bgtls", "fixed", 0.5, 500, "eiv", "x1")]["kl_ref_to_q_mean"]
    lap = by[("bgtls", "fixed", 0.5, 500, "laplace", "x1")]["kl_ref_to_q_mean"]
    assert eiv < lap


def test_scatter_and_small_sample_rows(out):
    data = record(out, calibration.FIG_NOISE)
    md = (out / "calibration_noise.md").read_text()
    assert "Small-sample default interval" in md and "Intrinsic scatter" in md
    parts = {(r["part"], r["method"], r["parameter"]) for r in data["scatter"]}
    assert ("small-sample", "default", "slope") in parts
    assert ("small-sample", "first order", "intercept") in parts
    assert ("scatter", "scatter fit", "sigsqr upper bound") in parts
    for r in data["scatter"]:
        assert 0.0 <= r["coverage"] <= 1.0 and r["data_sets"] >= 1
        if r["parameter"] == "sigsqr upper bound" and r["level"] == 0.0:
            assert r["coverage"] == 1.0  # every bound >= 0 covers a zero scatter
