"""Tests of the ``bingham-bayes`` command line (bingham_bayes/cli.py)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import bingham_bayes
from bingham_bayes import _cli_pmlsm
from bingham_bayes.cli import main
from bingham_bayes.pmlsm import (
    TABLE_7_1_NOISE_COV,
    TABLE_7_1_T_S,
    PMLSMParams,
    prgs,
    read_csv,
    simulate,
    write_csv,
    write_npz,
)

KEYS = ("L_d", "L_q", "R", "Psi_PM")
HEAVY = ("torch", "numba", "arviz", "matplotlib")


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    path = d / "motor.csv"
    assert main(["pmlsm", "simulate", "--output", str(path), "--seed", "3", "--samples", "4001",
                 "--noise-scale", "0.01"]) == 0  # fmt: skip
    return path


@pytest.fixture(scope="module")
def short_records(tmp_path_factory):
    """``pmlsm simulate --samples 3000`` with seeds 0 and 1 (eq. 7.25 noise)."""
    d = tmp_path_factory.mktemp("short")
    paths = []
    for seed in (0, 1):
        p = d / f"s{seed}.csv"
        assert main(["pmlsm", "simulate", "--output", str(p), "--samples", "3000",
                     "--seed", str(seed)]) == 0  # fmt: skip
        paths.append(p)
    return paths


def _listing(folder: Path) -> dict:
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None
            for p in sorted(folder.rglob("*"))}  # fmt: skip


def _refused(capsys, *words) -> str:
    """The one-line message of a refusal; no traceback; every word in it."""
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("bingham-bayes"), err
    assert "error:" in lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.fixture
def no_work(monkeypatch):
    """Make any identification or simulation fail loudly: refusals must come first."""
    import bingham_bayes.pmlsm.identify as ident_mod

    def boom(*args, **kwargs):
        raise AssertionError("the work started before the refusal")

    monkeypatch.setattr(ident_mod, "identify", boom)
    monkeypatch.setattr(_cli_pmlsm, "simulate_record", boom)


# ---------------------------------------------------------------------- round trips
def test_simulate_writes_record_with_metadata(simulated):
    meta = json.loads(simulated.with_suffix(".json").read_text())
    assert meta["T_s"] == 50e-6
    assert meta["pole_pitch"] == 30.0
    np.testing.assert_allclose(np.array(meta["noise_cov"])[0, 0], 0.12)
    assert meta["params"]["L_d"] == 405e-6
    prov = meta["provenance"]
    assert prov["seeds"] == {"simulation": 3} and prov["version"] == bingham_bayes.__version__
    assert prov["command_line"][:3] == ["bingham-bayes", "pmlsm", "simulate"]
    rec = read_csv(simulated)
    assert len(rec) == 4001


def test_identify_round_trip(simulated, tmp_path, capsys):
    out = tmp_path / "result"
    argv = ["pmlsm", "identify", str(simulated), "--output", str(out), "--no-progress"]
    assert main(argv) == 0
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
    assert v["mse_map"] > 0 and v["mse_truth"] > 0 and "mse_prior_mean" not in v
    for png in ("trajectory.png", "surrogates.png", "validation.png"):
        assert (out / png).stat().st_size > 10_000
    # what the command assumed: the default prior is flat, and it says so
    assert summary["prior"] == {"kind": "flat", "source": None, "mean": None, "cov": None,
                                "description": "flat (no prior information)"}  # fmt: skip
    run = summary["run"]
    assert run["version"] == bingham_bayes.__version__
    assert run["command_line"] == ["bingham-bayes", *argv]
    assert run["seeds"] == {"record": {"simulation": 3}}
    assert summary["joint"]["formed"] is True
    text = capsys.readouterr().out
    assert "prior: flat" in text
    assert not list(out.glob(".*"))  # no temporaries left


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
    assert summary["prior"]["kind"] == "options"
    assert summary["prior"]["mean"] == [6e-4, 1e-3, 0.57, 0.039]
    assert summary["joint"] is None
    assert not list(out.glob("*.png"))


def test_demo_prints_posterior_vs_truth(tmp_path, capsys):
    rc = main(["demo", "--samples", "4001", "--no-plots", "--no-progress", "--check-records",
               "3", "--output", str(tmp_path)])  # fmt: skip
    assert rc == 0
    text = capsys.readouterr().out
    for name in KEYS:
        assert name in text
    assert "truth" in text and "95% interval" in text and "Validation MSE" in text
    assert "Prior: thesis eq. 7.26" in text and "prior sd / posterior sd" in text
    assert "on 3 fresh records of this motor (seeds 1-3" in text
    assert text.count(" 3/3") + text.count(" 2/3") + text.count(" 1/3") + text.count(" 0/3") == 8
    assert text.count("median |err|/sd") == 2  # online and joint
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["L_d"]["sd"] > 0 and summary["prior"]["kind"] == "table-7.1"
    assert summary["run"]["seeds"] == {"simulation": 0, "check_records": [1, 2, 3]}


def test_bingham_demo_still_runs(capsys):
    assert main(["bingham-demo", "--n", "2000"]) == 0
    assert "log normaliser" in capsys.readouterr().out


# ---------------------------------------------------------------------- bad --output
def test_output_that_is_a_file_is_refused_before_work(simulated, tmp_path, capsys, no_work):
    f = tmp_path / "taken"
    f.write_text("user data")
    for out in (f, f / "sub"):
        rc = main(["pmlsm", "identify", str(simulated), "--output", str(out), "--no-progress"])
        assert rc == 2
        _refused(capsys, "--output", str(out), "is a file, not a folder")
    assert f.read_text() == "user data"
    assert main(["demo", "--output", str(f), "--no-progress"]) == 2
    _refused(capsys, "--output", str(f))


def test_unwritable_output_is_refused_before_work(simulated, tmp_path, capsys, no_work,
                                                  monkeypatch):  # fmt: skip
    from bingham_bayes import _atomic

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(_atomic.tempfile, "mkstemp", denied)
    out = tmp_path / "ro"
    out.mkdir()
    rc = main(["pmlsm", "identify", str(simulated), "--output", str(out), "--no-progress"])
    assert rc == 2
    _refused(capsys, "--output", str(out), "cannot write", "Permission denied")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes anywhere")
def test_read_only_output_for_real(simulated, tmp_path, capsys, no_work):
    out = tmp_path / "ro"
    out.mkdir()
    out.chmod(0o555)
    try:
        rc = main(["pmlsm", "identify", str(simulated), "--output", str(out), "--no-progress"])
    finally:
        out.chmod(0o755)
    assert rc == 2
    _refused(capsys, "--output", str(out), "cannot write")


def test_simulate_output_problems(tmp_path, capsys, no_work):
    f = tmp_path / "file"
    f.write_text("x")
    cases = [
        (tmp_path / "nodir" / "x.csv", "does not exist"),
        (f / "x.csv", "is a file, not a folder"),
        (tmp_path, "must end in .csv"),
        (tmp_path / "x.txt", "must end in .csv"),
    ]
    d = tmp_path / "adir.csv"
    d.mkdir()
    cases.append((d, "is a folder, not a file"))
    side = tmp_path / "y.csv"
    (tmp_path / "y.json").mkdir()  # the sidecar's place is taken by a folder
    cases.append((side, "y.json: is a folder"))
    before = _listing(tmp_path)
    for path, what in cases:
        assert main(["pmlsm", "simulate", "--output", str(path)]) == 2
        _refused(capsys, "--output", str(path), what)
    assert _listing(tmp_path) == before


# ---------------------------------------------------------------------- no partial output
def _seed_output(out: Path) -> dict:
    out.mkdir()
    (out / "trajectory.png").write_bytes(b"the user's old plot")
    (out / "notes.txt").write_text("keep me")
    return _listing(out)


def test_summary_folder_is_refused_before_work(simulated, tmp_path, capsys, no_work):
    out = tmp_path / "out"
    _seed_output(out)
    (out / "summary.json").mkdir()
    before = _listing(out)
    rc = main(["pmlsm", "identify", str(simulated), "--output", str(out), "--no-progress"])
    assert rc == 2
    _refused(capsys, "--output", "summary.json", "is a folder")
    assert _listing(out) == before


def test_failure_while_writing_leaves_the_folder_as_it_was(simulated, tmp_path, capsys,
                                                          monkeypatch):  # fmt: skip
    out = tmp_path / "out"
    before = _seed_output(out)
    real = json.dumps

    def disk_full(obj, *args, **kwargs):
        if isinstance(obj, dict) and "identification" in obj:
            raise OSError(28, "No space left on device")
        return real(obj, *args, **kwargs)

    monkeypatch.setattr(_cli_pmlsm.json, "dumps", disk_full)
    rc = main(["pmlsm", "identify", str(simulated), "--output", str(out), "--no-progress"])
    assert rc == 2
    _refused(capsys, "--output", str(out), "No space left", "as it was")
    assert _listing(out) == before  # plots not overwritten, no temporaries


def test_summary_folder_appearing_during_the_run(simulated, tmp_path, capsys, monkeypatch):
    """A folder where summary.json must go, found only at the rename: nothing changes."""
    out = tmp_path / "out"
    _seed_output(out)
    (out / "summary.json").mkdir()
    before = _listing(out)
    monkeypatch.setattr(_cli_pmlsm, "check_output_dir", lambda *a: None)  # as if created later
    rc = main(["pmlsm", "identify", str(simulated), "--output", str(out), "--no-progress",
               "--no-validate"])  # fmt: skip
    assert rc == 2
    _refused(capsys, "--output", "summary.json")
    assert _listing(out) == before


def test_new_output_folder_is_not_left_behind_on_failure(simulated, tmp_path, capsys,
                                                        monkeypatch):  # fmt: skip
    def fail(*args, **kwargs):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(_cli_pmlsm.json, "dumps", fail)
    out = tmp_path / "new" / "deeper"
    rc = main(["pmlsm", "identify", str(simulated), "--output", str(out), "--no-progress",
               "--no-plots", "--no-validate"])  # fmt: skip
    assert rc == 2
    _refused(capsys, "--output")
    assert not (tmp_path / "new").exists()


# ---------------------------------------------------------------------- bad inputs
def test_bad_input_files_name_path_and_place(simulated, tmp_path, capsys):
    rec = read_csv(simulated)
    good = tmp_path / "good.npz"
    write_npz(rec, good)
    raw = good.read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: len(raw) // 2])
    cols = {c: getattr(rec, c) for c in ("i_d", "i_q", "u_d", "u_q", "l")}
    cols["u_d"] = np.array([1.0, None], dtype=object)
    np.savez(tmp_path / "obj.npz", **cols)
    (tmp_path / "random.npz").write_bytes(np.random.default_rng(0).bytes(5000))
    (tmp_path / "folder.csv").mkdir()
    (tmp_path / "latin1.csv").write_bytes("i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n1,2,3,4,\xb5\n"
                                          .encode("latin-1"))  # fmt: skip
    cases = {
        "cut.npz": ("damaged or truncated", "write the record again"),
        "obj.npz": ("array 'u_d'", "Python objects", "numeric array"),
        "random.npz": ("not an NPZ archive", "numpy.savez"),
        "folder.csv": ("is a folder", "record file"),
        "latin1.csv": ("line 3", "not UTF-8", "save the file as UTF-8"),
        "missing.csv": ("no such file",),
    }
    for name, words in cases.items():
        path = tmp_path / name
        out = tmp_path / f"out_{name}"
        rc = main(["pmlsm", "identify", str(path), "--output", str(out), "--no-progress",
                   "--Ts", "5e-5", "--pole-pitch", "30"])  # fmt: skip
        assert rc == 2, name
        line = _refused(capsys, str(path), *words)
        assert "pickle" not in line and "codec" not in line
        assert not out.exists()


def test_identify_names_line_and_column_of_bad_file(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("i_d,i_q,u_d,u_q,l\n0,0,0,0,0\n0,x,0,0,0\n")
    rc = main(["pmlsm", "identify", str(bad), "--output", str(tmp_path), "--Ts", "5e-5"])
    assert rc == 2
    _refused(capsys, "line 3", "'i_q'")
    missing = tmp_path / "missing.csv"
    missing.write_text("i_d,i_q,u_d,u_q\n0,0,0,0\n")
    assert main(["pmlsm", "identify", str(missing), "--output", str(tmp_path), "--Ts", "5e-5"]) == 2
    _refused(capsys, "missing column 'l'")


def test_identify_without_metadata_names_the_options(simulated, tmp_path, capsys):
    bare = tmp_path / "bare.csv"
    bare.write_text(simulated.read_text())  # no sidecar JSON next to it
    rc = main(["pmlsm", "identify", str(bare), "--output", str(tmp_path), "--no-plots"])
    assert rc == 2
    _refused(capsys, "pole pitch is unknown", "--pole-pitch")
    rc = main(["pmlsm", "identify", str(bare), "--output", str(tmp_path), "--no-plots",
               "--pole-pitch", "30"])  # fmt: skip
    assert rc == 2
    _refused(capsys, "noise covariance is unknown", "--noise-cov")
    no_t = tmp_path / "no_t.csv"
    no_t.write_text("i_d,i_q,u_d,u_q,l\n1,2,3,4,5\n1,2,3,4,5\n")
    rc = main(["pmlsm", "identify", str(no_t), "--output", str(tmp_path)])
    assert rc == 2
    line = _refused(capsys, "sampling period is unknown", "pass --Ts")
    assert "`T_s`" not in line


# ---------------------------------------------------------------------- option names
def test_messages_name_the_option(simulated, tmp_path, capsys):
    eq_727 = [0.3162, 0.37, 0, 0, 0, 0.37, 0.3162, 0, 0, 0, 0, 0, 0.1802, 0, 0,
              0, 0, 0, 0.1802, 0, 0, 0, 0, 0, 8.4853e-6]  # fmt: skip
    rc = main(["pmlsm", "identify", str(simulated), "--output", str(tmp_path), "--no-plots",
               "--noise-cov", *map(str, eq_727)])  # fmt: skip
    assert rc == 2
    line = _refused(capsys, "`--noise-cov` must be positive semi-definite")
    assert "noise_cov`" not in line
    rc = main(["pmlsm", "identify", str(simulated), "--output", str(tmp_path), "--Ts", "0"])
    assert rc == 2
    _refused(capsys, "argument --Ts: must be positive")
    for conc, words in ((["nan", "0"], ("--concentrations", "finite")),
                        (["5"], ("--concentrations", "at least 2"))):  # fmt: skip
        assert main(["bingham-demo", "--n", "10", "--concentrations", *conc]) == 2
        line = _refused(capsys, *words)
        assert "`A`" not in line
    for argv, opt in ((["bingham-demo", "--n", "-5"], "--n"),
                      (["bingham-demo", "--seed", "-1"], "--seed"),
                      (["pmlsm", "simulate", "--output", "x.csv", "--samples", "2"], "--samples"),
                      (["pmlsm", "identify", "d.csv", "--output", "o", "--forgetting", "2"],
                       "--forgetting"),
                      (["pmlsm", "identify", "d.csv", "--output", "o", "--validation-split",
                        "1"], "--validation-split")):  # fmt: skip
        assert main(argv) == 2
        _refused(capsys, f"argument {opt}")


def test_concentration_spread_beyond_the_verified_range(capsys):
    assert main(["bingham-demo", "--n", "10", "--concentrations", "1e300", "0"]) == 2
    _refused(capsys, "--concentrations", "at most 1e10")
    assert main(["bingham-demo", "--n", "10", "--concentrations", "-1e9", "0"]) == 0


def test_closed_pipe_is_not_a_traceback(monkeypatch):
    class Closed:
        def write(self, text):
            raise BrokenPipeError(32, "Broken pipe")

        def flush(self):
            pass

    monkeypatch.setattr(sys, "stdout", Closed())
    assert main(["bingham-demo", "--n", "10"]) == 141


def test_negative_numbers_in_exponent_notation_are_values(simulated, tmp_path):
    cov = np.diag([0.12, 0.12, 5e-4, 5e-4, 1e-6])  # the record's noise (1/100 of eq. 7.25)
    cov[0, 1] = cov[1, 0] = -1e-3  # '-1e-3' must not be taken for an option
    out = tmp_path / "o"
    entries = [repr(x) for x in cov.ravel().tolist()]
    entries[1] = entries[5] = "-1e-3"  # repr would give '-0.001'
    rc = main(["pmlsm", "identify", str(simulated), "--output", str(out), "--no-plots",
               "--no-progress", "--no-validate", "--no-joint",
               "--noise-cov", *entries])  # fmt: skip
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["identification"]["noise_cov"][0][1] == -1e-3


def test_table_keeps_the_whole_label(simulated, tmp_path, capsys):
    rc = main(["pmlsm", "identify", str(simulated), "--output", str(tmp_path / "o"),
               "--no-plots", "--no-progress", "--no-validate", "--no-joint"])  # fmt: skip
    assert rc == 0
    lines = capsys.readouterr().out.splitlines()
    for label in ("L_d uH", "L_q uH", "R mOhm", "Psi_PM mWb"):
        assert any(ln.startswith(label + " ") for ln in lines), label


def _all_help(capsys) -> list[str]:
    texts = []
    for argv in ([], ["demo"], ["bingham-demo"], ["pmlsm"], ["pmlsm", "simulate"],
                 ["pmlsm", "identify"]):  # fmt: skip
        assert main([*argv, "--help"]) == 0
        texts.append(capsys.readouterr().out)
    return texts


def test_help_has_no_rest_markup(capsys):
    texts = _all_help(capsys)
    for text in texts:
        assert text.startswith("usage: bingham-bayes")
        for markup in ("``", ":math:", ":mod:", ":func:", ":class:", ".. ", "`~"):
            assert markup not in text, (markup, text)
    assert "(default) no prior information" in texts[-1]


def _imported(cmd: list[str], *, usage: bool = True) -> set[str]:
    """Top-level modules a command imports (``PYTHONPROFILEIMPORTTIME``), after a clean exit."""
    env = dict(os.environ, PYTHONPROFILEIMPORTTIME="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
    mods = set()
    for line in proc.stderr.splitlines():
        m = re.match(r"import time:\s+\d+ \|\s+\d+ \|\s*(\S+)", line)
        if m:
            mods.add(m.group(1).split(".")[0])
    if usage:
        assert "usage: bingham-bayes" in proc.stdout
    return mods


def _console_script() -> str:
    exe = Path(sys.executable).parent / "bingham-bayes"
    return str(exe) if exe.exists() else (shutil.which("bingham-bayes") or "")


@pytest.fixture(scope="module")
def help_imports():
    """Modules imported by ``import bingham_bayes`` and by the two ``--help`` commands."""
    script = _console_script()
    assert script, "the bingham-bayes console script is not installed"
    base = _imported([sys.executable, "-c", "import bingham_bayes"], usage=False)
    cmds = {"python -m bingham_bayes --help": [sys.executable, "-m", "bingham_bayes", "--help"],
            "bingham-bayes pmlsm identify --help": [script, "pmlsm", "identify", "--help"]}
    return base, {k: _imported(v) for k, v in cmds.items()}


def test_help_and_parsing_import_nothing_heavy_beyond_the_package(help_imports):
    """The command line's own imports add none of torch, numba, arviz, matplotlib."""
    base, by_cmd = help_imports
    for cmd, mods in by_cmd.items():
        assert not (mods - base) & set(HEAVY), (cmd, sorted((mods - base) & set(HEAVY)))


def test_help_imports_no_heavy_module_at_all(help_imports):
    """``--help`` loads none of them at all (once the package import is light too)."""
    base, by_cmd = help_imports
    if base & set(HEAVY):
        pytest.skip(f"`import bingham_bayes` itself loads {sorted(base & set(HEAVY))} "
                    "(the package's imports, not the command line's)")  # fmt: skip
    for cmd, mods in by_cmd.items():
        assert not mods & set(HEAVY), (cmd, sorted(mods & set(HEAVY)))


# ---------------------------------------------------------------------- boundary
def test_package_errors_are_one_line_and_bugs_keep_their_traceback(simulated, tmp_path, capsys,
                                                                    monkeypatch):  # fmt: skip
    import bingham_bayes.pmlsm.identify as ident_mod

    def type_error(*args, **kwargs):
        raise TypeError("`prior` must be a Normal; got str")

    monkeypatch.setattr(ident_mod, "identify", type_error)
    argv = ["pmlsm", "identify", str(simulated), "--output", str(tmp_path / "o"),
            "--no-progress", "--no-plots"]  # fmt: skip
    assert main(argv) == 2
    _refused(capsys, "`prior` must be a Normal")

    def bug(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(ident_mod, "identify", bug)
    with pytest.raises(ZeroDivisionError, match="a bug"):
        main(argv)
    assert not (tmp_path / "o").exists()


# ---------------------------------------------------------------------- short records
def test_short_records_write_both_posteriors_and_say_they_are_short(short_records, tmp_path,
                                                                    capsys):  # fmt: skip
    """3,000-sample records (70% identify) were refused; both posteriors are formed now."""
    for prior in ("table-7.1", "flat"):
        for path in short_records:
            out = tmp_path / f"{path.stem}-{prior}"
            rc = main(["pmlsm", "identify", str(path), "--output", str(out), "--no-progress",
                       "--no-plots", "--prior", prior])  # fmt: skip
            assert rc == 0, capsys.readouterr().err
            text = capsys.readouterr().out
            if prior == "flat":  # the data's intervals are in the weak regime: said so
                assert "check large_sample" in text and "safe on short records" in text
            summary = json.loads((out / "summary.json").read_text())
            assert summary["joint"]["formed"] is True and summary["joint"]["reason"] is None
            for name in KEYS:
                assert summary[name]["sd"] > 0 and summary[name]["joint_sd"] > 0
            assert summary["prior"]["kind"] == prior


def test_joint_failure_writes_the_online_result_with_the_reason(simulated, tmp_path, capsys,
                                                                monkeypatch):  # fmt: skip
    import bingham_bayes.pmlsm.sandwich as sw

    def fail(*args, **kwargs):
        raise ValueError("the fused precision is not positive definite yet")

    monkeypatch.setattr(sw, "joint_posterior", fail)
    out = tmp_path / "o"
    rc = main(["pmlsm", "identify", str(simulated), "--output", str(out), "--no-progress",
               "--no-plots", "--no-validate"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    assert "joint posterior: not formed" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["joint"]["formed"] is False
    assert "not positive definite" in summary["joint"]["reason"]
    assert "joint_sd" not in summary["L_d"] and summary["L_d"]["sd"] > 0


def test_too_little_excitation_says_what_to_change(tmp_path, capsys):
    p = PMLSMParams.table_7_1()
    u = 0.01 * prgs(5, T_s=TABLE_7_1_T_S, T_u=17.24e-3, rng=0)  # tiny voltages, 5 samples
    rec = simulate(p, u, T_s=TABLE_7_1_T_S, noise_cov=TABLE_7_1_NOISE_COV, rng=10)
    path = tmp_path / "weak.csv"
    write_csv(rec, path)
    rc = main(["pmlsm", "identify", str(path), "--output", str(tmp_path / "o"),
               "--no-progress", "--no-validate", "--prior", "table-7.1"])  # fmt: skip
    assert rc == 2
    line = _refused(capsys, "excitation is too low for the noise", "larger input voltages",
                    "longer record", "--noise-cov", "comes out negative")  # fmt: skip
    assert "`Sigma`" not in line
    assert not (tmp_path / "o").exists()


def test_short_record_too_short_to_split(tmp_path, capsys):
    path = tmp_path / "r.csv"
    assert main(["pmlsm", "simulate", "--output", str(path), "--samples", "6"]) == 0
    rc = main(["pmlsm", "identify", str(path), "--output", str(tmp_path / "o")])
    assert rc == 2
    _refused(capsys, "too few", "--no-validate")


# ---------------------------------------------------------------------- --prior
def test_prior_file_json_and_npz(simulated, tmp_path):
    mean = [6e-4, 1e-3, 0.57, 0.039]
    (tmp_path / "p.json").write_text(json.dumps({"mean": mean, "cov": [1e-8, 1e-8, 1e-2, 1e-4]}))
    np.savez(tmp_path / "p.npz", mean=np.array(mean), cov=np.diag([1e-8, 1e-8, 1e-2, 1e-4]))
    for name in ("p.json", "p.npz"):
        out = tmp_path / f"o_{name}"
        rc = main(["pmlsm", "identify", str(simulated), "--output", str(out), "--no-progress",
                   "--no-plots", "--no-joint", "--prior", str(tmp_path / name)])  # fmt: skip
        assert rc == 0
        prior = json.loads((out / "summary.json").read_text())["prior"]
        assert prior["kind"] == "file" and prior["source"] == str(tmp_path / name)
        assert prior["mean"] == mean
        np.testing.assert_array_equal(np.diag(prior["cov"]), [1e-8, 1e-8, 1e-2, 1e-4])


def test_bad_prior_files_are_refused_before_work(simulated, tmp_path, capsys, no_work):
    files = {
        "notjson.json": ("{mean", "not valid JSON"),
        "keys.json": (json.dumps({"mean": [1, 2, 3, 4], "sd": [1, 1, 1, 1]}), "exactly the keys"),
        "short.json": (json.dumps({"mean": [1, 2, 3], "cov": [1, 1, 1]}), "4 numbers"),
        "indef.json": (json.dumps({"mean": [1, 2, 3, 4], "cov": [[1, 2, 0, 0], [2, 1, 0, 0],
                                                               [0, 0, 1, 0], [0, 0, 0, 1]]}),
                       "positive definite"),
        "negvar.json": (json.dumps({"mean": [1, 2, 3, 4], "cov": [1, -1, 1, 1]}), "positive"),
        "strings.json": (json.dumps({"mean": ["a", 2, 3, 4], "cov": [1, 1, 1, 1]}),
                         "lists of numbers"),
    }  # fmt: skip
    for name, (text, _) in files.items():
        (tmp_path / name).write_text(text)
    files["nofile.json"] = (None, "no such file")
    np.savez(tmp_path / "bad.npz", mean=np.zeros(4))
    files["bad.npz"] = (None, "exactly the arrays")
    for name, (_, what) in files.items():
        rc = main(["pmlsm", "identify", str(simulated), "--output", str(tmp_path / "o"),
                   "--prior", str(tmp_path / name)])  # fmt: skip
        assert rc == 2, name
        _refused(capsys, "--prior", str(tmp_path / name), what)
    for argv, what in ((["--prior-mean", "1", "2", "3", "4"], "needs --prior-cov"),
                       (["--prior-cov", "1", "1", "1", "1"], "needs --prior-mean"),
                       (["--prior", "flat", "--prior-mean", "1", "2", "3", "4", "--prior-cov",
                         "1", "1", "1", "1"], "not both"),
                       (["--prior-mean", "1", "2", "3", "4", "--prior-cov", "1", "1"],
                        "4 variances or 16")):  # fmt: skip
        rc = main(["pmlsm", "identify", str(simulated), "--output", str(tmp_path / "o"), *argv])
        assert rc == 2
        _refused(capsys, what)
    assert not (tmp_path / "o").exists()


def test_progress_bar_only_for_runs_expected_to_last_over_a_second(monkeypatch, capsys):
    """The bar appears after the first chunk if the run's projected time exceeds 1 s."""
    from bingham_bayes import _cli_pmlsm as m

    chunk = m._PROGRESS_CHUNK
    assert m._progress_bar(100 * chunk, False)[0] is None  # --no-progress
    assert m._progress_bar(chunk, True)[0] is None  # one chunk: nothing to show
    total = 100 * chunk
    for elapsed, shown in ((0.5 * m._PROGRESS_AFTER_S / 100, False),
                           (2.0 * m._PROGRESS_AFTER_S / 100, True)):  # fmt: skip
        now = [0.0]
        monkeypatch.setattr(m.time, "perf_counter", lambda now=now: now[0])
        cb, close = m._progress_bar(total, True)
        now[0] = elapsed
        cb(chunk)  # projected: elapsed * 100
        now[0] = 50 * elapsed
        cb(total)
        close()
        err = capsys.readouterr().err
        assert ("PMLSM-RGTLS" in err) is shown, err
        if shown:
            assert "100%" in err
