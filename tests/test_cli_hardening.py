"""The command line under hostile input: refusals in plain words, no traceback, no hang.

Names the file system refuses, empty names, deeply nested JSON, FIFOs and devices as
inputs, numbers that leave double precision, a zero noise covariance, SIGTERM while the
outputs are written, a Ctrl-C while the command starts up; ``--version``; every option's
help states its default.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

import bingham_bayes
from bingham_bayes import _atomic, _startup, cli
from bingham_bayes.cli import main

LONG = "a" * 300  # longer than any file system's name limit (255 bytes)
FAST = ["--no-progress", "--no-plots", "--no-joint", "--no-validate"]


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    """``pmlsm simulate --samples 3000 --seed 1 --noise-scale 0.01`` (CSV + sidecar)."""
    path = tmp_path_factory.mktemp("hardening") / "r.csv"
    assert main(["pmlsm", "simulate", "--output", str(path), "--samples", "3000", "--seed",
                 "1", "--noise-scale", "0.01"]) == 0  # fmt: skip
    return path


def _refused(capsys, *words) -> str:
    """The one-line message of a refusal; no traceback; every word in it."""
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("bingham-bayes") and "error:" in lines[0], err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def _run_quietly(argv) -> tuple[int, list[str]]:
    """``main(argv)`` and the RuntimeWarnings it let out (numpy's floating-point ones)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rc = main(argv)
    return rc, [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]


def _listing(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None
            for p in sorted(folder.rglob("*"))}  # fmt: skip


# ---------------------------------------------------------------------- version, help
def test_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"bingham-bayes {bingham_bayes.__version__}"


def _subparsers(parser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield name, sub
                yield from ((f"{name} {n}", s) for n, s in _subparsers(sub))


def test_every_option_help_states_its_default():
    missing = []
    for name, sub in _subparsers(cli.build_parser()):
        for action in sub._actions:
            if (not action.option_strings or action.required or action.default is None
                    or isinstance(action, argparse._StoreTrueAction | argparse._HelpAction)):
                continue  # fmt: skip
            if "default" not in (action.help or ""):
                missing.append(f"{name} {action.option_strings[0]}")
    assert missing == []


def test_simulate_help_lists_every_default(capsys):
    assert main(["pmlsm", "simulate", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    for words in ("(default 0)", "(default 10001", "(default 1)", "default 0.01724"):
        assert words in text, words


# ---------------------------------------------------------------------- names
@pytest.mark.parametrize("argv", [
    ["pmlsm", "identify", "{rec}", "--output", ""],
    ["pmlsm", "identify", "", "--output", "{tmp}/o"],
    ["pmlsm", "identify", "{rec}", "--output", "{tmp}/o", "--prior", ""],
    ["pmlsm", "simulate", "--output", ""],
    ["demo", "--output", ""],
], ids=["identify --output", "DATA", "--prior", "simulate --output", "demo --output"])
def test_empty_names_are_refused(argv, record, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # an empty name would have meant this folder
    argv = [a.format(rec=record, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    _refused(capsys, "must not be empty")
    assert _listing(tmp_path) == {}


@pytest.mark.parametrize("argv, words", [
    (["pmlsm", "identify", "{rec}", "--output", "{tmp}/" + LONG], ["--output", "too long"]),
    (["pmlsm", "identify", "{tmp}/" + LONG + ".csv", "--output", "{tmp}/o"], ["too long"]),
    (["pmlsm", "identify", "{rec}", "--output", "{tmp}/o", "--prior", "{tmp}/" + LONG],
     ["--prior", "too long"]),
    (["pmlsm", "simulate", "--output", "{tmp}/" + LONG + ".csv"], ["--output", "too long"]),
    (["pmlsm", "simulate", "--output", "{tmp}/" + "b" * 240 + ".npz"],
     ["--output", "too long"]),  # fits, but its temporary name would not
    (["demo", "--output", "{tmp}/" + LONG], ["--output", "too long"]),
], ids=["identify --output", "DATA", "--prior", "simulate --output",
        "simulate --output (temporary name)", "demo --output"])  # fmt: skip
def test_names_too_long_are_refused_before_work(argv, words, record, tmp_path, capsys,
                                                monkeypatch):  # fmt: skip
    from bingham_bayes import _cli_pmlsm

    def boom(*a, **k):
        raise AssertionError("the work started before the refusal")

    monkeypatch.setattr(_cli_pmlsm, "simulate_record", boom)
    argv = [a.format(rec=record, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    _refused(capsys, *words)
    assert _listing(tmp_path) == {}


# ---------------------------------------------------------------------- JSON
def test_deeply_nested_prior_json_is_refused(record, tmp_path, capsys):
    deep = tmp_path / "deep.json"
    deep.write_text('{"mean": ' + "[" * 100_000 + "]" * 100_000 + ', "cov": [1, 1, 1, 1]}')
    assert main(["pmlsm", "identify", str(record), "--output", str(tmp_path / "o"),
                 "--prior", str(deep), *FAST]) == 2  # fmt: skip
    _refused(capsys, "--prior", "nested too deeply")
    assert not (tmp_path / "o").exists()


def test_deeply_nested_sidecar_is_refused(record, tmp_path, capsys):
    data = tmp_path / "d.csv"
    data.write_bytes(record.read_bytes())
    (tmp_path / "d.json").write_text("[" * 100_000 + "]" * 100_000)
    assert main(["pmlsm", "identify", str(data), "--output", str(tmp_path / "o"), *FAST]) == 2
    _refused(capsys, str(tmp_path / "d.json"), "nested too deeply")


# ---------------------------------------------------------------------- FIFOs, devices
def _identify_subprocess(argv, cwd) -> subprocess.CompletedProcess:
    """The command in a fresh interpreter: a read that blocks fails the test, not hangs it."""
    return subprocess.run([sys.executable, "-m", "bingham_bayes", "pmlsm", "identify", *argv],
                          cwd=cwd, capture_output=True, text=True, timeout=120)  # fmt: skip


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
@pytest.mark.parametrize("which", ["DATA", "sidecar", "--prior"])
def test_fifo_inputs_are_refused_not_read(which, record, tmp_path):
    data = tmp_path / "d.csv"
    data.write_bytes(record.read_bytes())
    (tmp_path / "d.json").write_bytes(record.with_suffix(".json").read_bytes())
    argv = ["d.csv", "--output", "o", *FAST]
    fifo = {"DATA": "d.csv", "sidecar": "d.json", "--prior": "p.json"}[which]
    (tmp_path / fifo).unlink(missing_ok=True)
    os.mkfifo(tmp_path / fifo)
    if which == "--prior":
        argv += ["--prior", "p.json"]
    try:
        proc = _identify_subprocess(argv, tmp_path)
    except subprocess.TimeoutExpired:
        pytest.fail(f"a FIFO as {which} blocked the command")
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"{fifo}: is a named pipe (FIFO), not a regular file" in proc.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero here")
def test_device_as_data_is_refused(tmp_path):
    try:
        proc = _identify_subprocess(["/dev/zero", "--output", "o", *FAST], tmp_path)
    except subprocess.TimeoutExpired:
        pytest.fail("/dev/zero as DATA kept the command reading")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
    assert "/dev/zero: is a character device, not a regular file" in proc.stderr


def test_folder_as_data_says_so(tmp_path, capsys):
    (tmp_path / "records").mkdir()
    assert main(["pmlsm", "identify", str(tmp_path / "records"), "--output",
                 str(tmp_path / "o")]) == 2  # fmt: skip
    _refused(capsys, "is a folder", "DATA is a CSV or NPZ record file")


# ---------------------------------------------------------------------- numbers
NOISE = [0.12, 0.05, 0, 0, 0, 0.05, 0.12, 0, 0, 0, 0, 0, 5e-4, 3e-4, 0, 0, 0, 3e-4, 5e-4, 0,
         0, 0, 0, 0, 1e-6]  # fmt: skip


@pytest.mark.parametrize("extra, words", [
    (["--Ts", "1e-300"], ["T_s = 1e-300 s (--Ts", "check the unit"]),
    (["--pole-pitch", "1e-300"], ["pole pitch 1e-300 mm (--pole-pitch", "check the unit"]),
    (["--noise-cov", *[str(1e-300 * v) for v in np.eye(5).ravel()]],
     ["noise variance of i_d 1e-300, i_q 1e-300", "(--noise-cov", "check the unit"]),
    (["--noise-cov", *["0"] * 25], ["--noise-cov: the noise covariance is zero"]),
], ids=["--Ts 1e-300", "--pole-pitch 1e-300", "--noise-cov 1e-300 I", "--noise-cov zero"])
def test_extreme_numbers_are_refused_in_plain_words(extra, words, record, tmp_path, capsys):
    rc, leaked = _run_quietly(["pmlsm", "identify", str(record), "--output",
                               str(tmp_path / "o"), *FAST, *extra])  # fmt: skip
    assert rc == 2
    msg = _refused(capsys, *words)
    assert leaked == []
    for internal in ("Sigma_", "np.float64", "`"):
        assert internal not in msg, msg
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("column", ["i_d", "i_q", "u_d", "u_q", "l"])
def test_a_1e300_cell_is_refused_in_plain_words(column, record, tmp_path, capsys):
    lines = record.read_text().splitlines()
    header = lines[0].split(",")
    cells = lines[4].split(",")
    cells[header.index(column)] = "1e300"
    lines[4] = ",".join(cells)
    data = tmp_path / "big.csv"
    data.write_text("\n".join(lines) + "\n")
    (tmp_path / "big.json").write_bytes(record.with_suffix(".json").read_bytes())
    rc, leaked = _run_quietly(["pmlsm", "identify", str(data), "--output", str(tmp_path / "o"),
                               *FAST])  # fmt: skip
    assert rc == 2
    msg = _refused(capsys, str(data), f"{column} of magnitude 1e+300 at sample 3",
                   "check the unit")
    assert leaked == []
    assert "Sigma_" not in msg and "np.float64" not in msg


# ---------------------------------------------------------------------- signals
_SIGTERM_DRIVER = textwrap.dedent(
    """
    import os, signal, sys
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure
    from bingham_bayes.cli import main

    real = Figure.savefig
    calls = []

    def savefig(self, *args, **kwargs):  # SIGTERM while the second plot is written
        calls.append(1)
        real(self, *args, **kwargs)
        if len(calls) == 2:
            os.kill(os.getpid(), signal.SIGTERM)

    Figure.savefig = savefig
    sys.exit(main(sys.argv[1:]))
    """
)


def test_sigterm_while_writing_leaves_the_folder_as_it_was(record, tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / "summary.json").write_text("old")
    before = _listing(out)
    proc = subprocess.run([sys.executable, "-c", _SIGTERM_DRIVER, "pmlsm", "identify",
                           str(record), "--output", str(out), "--no-progress", "--no-joint"],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 128 + signal.SIGTERM, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == (
        "bingham-bayes: stopped by SIGTERM; no output was changed")
    assert _listing(out) == before  # no .trajectory.png.*.tmp left behind


def _dead_pid() -> int:
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)  # fmt: skip
    return int(proc.stdout)


def test_a_later_run_removes_the_leftovers_of_a_killed_one(record, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    host = _atomic._owner_tag().split("-")[0]
    dead = out / f".summary.json.{host}-{_dead_pid()}-abcdefgh.tmp"
    live = out / f".summary.json.{host}-{os.getpid()}-ijklmnop.tmp"  # a writer still at it
    other = out / f".summary.json.{'0' * 8 if host != '0' * 8 else '1' * 8}-1-qrstuvwx.tmp"
    for p in (dead, live, other):
        p.write_text("half-written")
    assert main(["pmlsm", "identify", str(record), "--output", str(out), *FAST]) == 0
    names = {p.name for p in out.iterdir()}
    assert dead.name not in names
    assert {live.name, other.name, "summary.json"} <= names  # another's files are kept


def test_started_as_command_recognises_the_two_entry_points(monkeypatch):
    cases = {
        ("/usr/bin/bingham-bayes",): (["/usr/bin/bingham-bayes", "demo"], True),
        ("-m",): (["python", "-m", "bingham_bayes", "--help"], True),
        ("-m", "opts"): (["python", "-X", "importtime", "-m", "bingham_bayes"], True),
        ("-m", "joined"): (["python", "-mbingham_bayes"], True),
        ("pytest",): (["python", "-m", "pytest", "tests"], False),
        ("-c",): (["python", "-c", "import bingham_bayes"], False),
        ("script",): (["python", "run.py"], False),
    }
    for key, (orig, expected) in cases.items():
        monkeypatch.setattr(sys, "orig_argv", orig)
        monkeypatch.setattr(sys, "argv", [orig[0] if key == ("/usr/bin/bingham-bayes",)
                                          else "-m"])  # fmt: skip
        assert _startup.started_as_command() is expected, key


def test_ctrl_c_while_the_command_starts_up_is_one_line():
    # as the console script: argv[0] is bingham-bayes when the package is imported; the
    # interrupt arrives before main() runs
    code = ("import os, signal, sys, time; sys.argv[0] = '/bin/bingham-bayes'; "
            "import bingham_bayes.cli; os.kill(os.getpid(), signal.SIGINT); time.sleep(60)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr == "bingham-bayes: interrupted during start-up\n"


def test_ctrl_c_after_start_up_is_main_s_one_line(capsys, monkeypatch):
    def interrupted(argv):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_run", interrupted)
    assert main(["pmlsm", "simulate", "--output", "x.csv"]) == 130
    assert capsys.readouterr().err == "bingham-bayes: interrupted\n"


def test_importing_the_package_leaves_sigint_alone():
    code = ("import signal, bingham_bayes; "
            "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)  # fmt: skip
    assert proc.stdout.strip() == "True"
