"""papers/thesis/battery.py (thesis section 7.3) runs end to end with --quick."""

import json

from papers.thesis import battery


def test_quick_run_writes_png_and_json(tmp_path):
    assert battery.main(["--quick", "--output", str(tmp_path)]) == 0
    png = tmp_path / "fig7_6.png"
    assert png.stat().st_size > 10_000
    record = json.loads((tmp_path / "fig7_6.json").read_text())
    assert record["quick"] is True
    assert [r["n_rows"] for r in record["results"]] == list(battery.QUICK["ns"])
    big = record["results"][-1]["methods"]
    k = battery.PROBS.index(0.95)
    reps = battery.QUICK["reps"]
    # N = 1000: least squares is attenuated toward 4 (not 10) and never covers; the exact
    # B-TLS posterior covers in at least 80% of 40 repetitions (P(fewer) < 1e-3 at 0.95)
    assert big["ls"]["bias"][0] < -4.0
    assert big["ls"]["coverage"][k][0] == 0.0
    assert big["exact"]["coverage"][k][0] >= 0.8
    assert abs(big["exact"]["bias"][0]) < 1.0
    assert len(record["comparison"]) == 5
    assert record["setup"]["noise_var"] == 0.5 and reps == 40
