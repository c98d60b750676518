"""Fleet identification: a LocalCluster gives the sequential table bit for bit.

Three short simulated Tab. 7.1 records and one corrupt file; the identification is
deterministic, so the tables (and every summary.json) must be equal exactly.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("dask")

from bingham_bayes import pmlsm  # noqa: E402
from bingham_bayes.pmlsm import fleet  # noqa: E402

OPTIONS = {"backend": "numpy", "record_every": 0}


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    folder = tmp_path_factory.mktemp("records")
    p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    for k in range(3):
        u = pmlsm.prgs(1200, T_s=T_s, T_u=17.24e-3, rng=k)
        rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=1e-3 * pmlsm.TABLE_7_1_NOISE_COV, rng=10 + k)
        if k == 1:
            pmlsm.write_npz(rec, folder / f"motor{k}.npz")
        else:
            pmlsm.write_csv(rec, folder / f"motor{k}.csv")
    (folder / "broken.csv").write_text("i_d,i_q\n1,2,3\nnot a number\n")
    return folder


def _tables(out):
    return (out / "fleet.csv").read_text(), json.loads((out / "fleet.json").read_text())


def test_local_cluster_equals_sequential_and_resumes(records, tmp_path):
    distributed = pytest.importorskip("distributed")
    seq = fleet.identify_many(records, output=tmp_path / "seq", progress=False, **OPTIONS)
    assert [r["status"] for r in seq] == ["error", "identified", "identified", "identified"]
    assert seq[0]["record"].endswith("broken.csv") and seq[0]["error"]
    assert all(r["error"] == "" for r in seq[1:])
    for r in seq[1:]:
        assert r["R_lo95"] < r["R_map"] < r["R_hi95"]
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        par = fleet.identify_many(
            records, output=tmp_path / "par", scheduler=client, progress=False, **OPTIONS
        )
    assert par == seq
    assert _tables(tmp_path / "par") == _tables(tmp_path / "seq")
    for name in ("motor0", "motor1", "motor2"):
        a = (tmp_path / "seq" / name / "summary.json").read_text()
        b = (tmp_path / "par" / name / "summary.json").read_text()
        assert json.loads(a)["parameters"] == json.loads(b)["parameters"]
    # a re-run skips the complete records; the broken one is tried again
    again = fleet.identify_many(records, output=tmp_path / "seq", progress=False, **OPTIONS)
    assert [r["status"] for r in again] == ["error", "complete", "complete", "complete"]
    strip = [{k: v for k, v in r.items() if k != "status"} for r in again]
    assert strip == [{k: v for k, v in r.items() if k != "status"} for r in seq]


def test_partial_summary_is_redone(records, tmp_path):
    out = tmp_path / "o"
    fleet.identify_many([records / "motor0.csv"], output=out, progress=False, **OPTIONS)
    s = json.loads((out / "motor0" / "summary.json").read_text())
    s["schema_version"] = 0
    (out / "motor0" / "summary.json").write_text(json.dumps(s))
    rows = fleet.identify_many([records / "motor0.csv"], output=out, progress=False, **OPTIONS)
    assert rows[0]["status"] == "identified"
    assert np.isfinite(rows[0]["L_d_map"])


def test_unreachable_scheduler_is_an_error_before_any_work(records, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(fleet, "CONNECT_TIMEOUT", "1s")
    with pytest.raises(ValueError, match="cannot reach a Dask scheduler"):
        fleet.identify_many(
            records, output=tmp_path / "x", scheduler="tcp://127.0.0.1:9", progress=False
        )
    assert not (tmp_path / "x").exists()
    with pytest.raises(ValueError, match="`jobs`"):
        fleet.identify_many(records, output=tmp_path / "x", jobs=0)
    with pytest.raises(ValueError, match="no record"):
        fleet.identify_many([], output=tmp_path / "x")


def test_local_process_pool(records, tmp_path):
    seq = fleet.identify_many(records, output=tmp_path / "a", progress=False, **OPTIONS)
    pool = fleet.identify_many(records, output=tmp_path / "b", jobs=2, progress=False, **OPTIONS)
    assert pool == seq


def _cli(argv):
    from bingham_bayes.cli import main

    return main(argv)


def test_cli_fleet_exit_codes_and_resume(records, tmp_path, capsys):
    out = tmp_path / "cli"
    opts = ["--no-plots", "--no-progress", "--record-every", "0"]
    good = [str(records / "motor0.csv"), str(records / "motor1.npz")]
    assert _cli(["pmlsm", "identify", *good, "--output", str(out), *opts]) == 0
    rows = json.loads((out / "fleet.json").read_text())
    assert [r["status"] for r in rows] == ["identified", "identified"]
    summary = json.loads((out / "motor0" / "summary.json").read_text())
    assert summary["L_d"]["map"] == rows[0]["L_d_map"] and "identification" in summary
    # the folder, with the corrupt file: exit code 2, the good ones resumed
    assert _cli(["pmlsm", "identify", str(records), "--output", str(out), *opts]) == 2
    rows = json.loads((out / "fleet.json").read_text())
    assert [r["status"] for r in rows] == ["error", "complete", "complete", "identified"]
    assert "broken.csv" in capsys.readouterr().out


def test_cli_unreachable_scheduler(records, tmp_path, capsys, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(fleet, "CONNECT_TIMEOUT", "1s")
    argv = ["pmlsm", "identify", str(records), "--output", str(tmp_path / "z"),
            "--scheduler", "tcp://127.0.0.1:9", "--no-plots"]  # fmt: skip
    code = _cli(argv)
    err = capsys.readouterr().err
    assert code != 0 and "--scheduler" in err and "cannot reach" in err
    assert "Traceback" not in err
    assert not (tmp_path / "z").exists()


def test_record_checks_reach_the_summary_and_the_table(records, tmp_path):
    # each record's summary.json carries every record check (schema 2, as the command
    # line's); the table names the failed ones
    rows = fleet.identify_many(records, output=tmp_path / "out", progress=False, **OPTIONS)
    s = json.loads((tmp_path / "out" / "motor1" / "summary.json").read_text())
    assert s["schema_version"] == fleet.SUMMARY_SCHEMA == 2
    names = {c["check"] for c in s["checks"]}
    assert {"residual_eq1", "residual_eq2", "channel_noise"} <= names
    failed = [c["check"] for c in s["checks"] if c["severity"] in ("note", "error")]
    row = next(r for r in rows if r["record"].endswith("motor1.npz"))
    assert row["checks"] == " ".join(failed)
    assert "checks" in _tables(tmp_path / "out")[0].splitlines()[0].split(",")
