"""papers/thesis/calibration_noise_scale.py: the unknown-scale rows of the calibration map.

Deterministic checks: the option is scale-invariant, so the rows computed with the given
noise 1 or 4 times the true one (same seed, hence the same data sets) are identical;
statistical check: the c interval covers in at least 24 of 30 data sets per cell
(P(fewer) = 5.7e-4 at a true coverage of 0.95; 16 cells: about 1 % for any).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # papers/ is not part of the installed package
    sys.path.insert(0, str(ROOT))

from papers.thesis import calibration, calibration_noise_scale  # noqa: E402


def test_rows_markdown_and_scale_invariance(monkeypatch):
    cfg = {**calibration.QUICK, "reliabilities": (0.9, 0.5), "ns": (50, 500)}
    rows = calibration_noise_scale.noise_scale_calibration(cfg, calibration.SEED)
    assert len(rows) == 4 * (4 + 3)  # 4 cells x (3 + c) bgtls, 4 cells x (2 + c) btls
    for r in rows:
        assert r["data_sets"] + r["failures"] == cfg["reps"]
        assert 0.0 <= r["coverage"] <= 1.0
    for r in (r for r in rows if r["parameter"] == "c"):
        assert r["coverage"] * r["data_sets"] >= 24
    md = calibration_noise_scale.markdown(rows)
    assert "Unknown noise scale" in md and md.count("\n| bgtls |") == 4
    monkeypatch.setattr(calibration_noise_scale, "GIVEN_FACTOR", 1.0)
    same = calibration_noise_scale.noise_scale_calibration(cfg, calibration.SEED)
    key = ("setting", "reliability", "n", "parameter", "coverage")
    assert [tuple(r[k] for k in key) for r in same] == [tuple(r[k] for k in key) for r in rows]
    for a, b in zip(same, rows, strict=True):
        if b["median_abs_err_over_sd"] is not None:  # equal up to round-off
            assert abs(a["median_abs_err_over_sd"] - b["median_abs_err_over_sd"]) < 1e-9
