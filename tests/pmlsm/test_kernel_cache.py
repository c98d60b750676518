"""The first run of an installation compiles the kernel once, says so, and keeps the
compile time out of the identification's ``us_per_sample``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _env(cache: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(ROOT)
    env["NUMBA_CACHE_DIR"] = str(cache)  # numba looks here first: a fresh installation
    return env


def _identify(record: Path, out: Path, env: dict) -> tuple[subprocess.CompletedProcess, dict]:
    proc = subprocess.run(
        [sys.executable, "-m", "bingham_bayes", "pmlsm", "identify", str(record), "--output",
         str(out), "--no-plots", "--no-validate", "--no-progress"],
        capture_output=True, text=True, env=env, timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return proc, json.loads((out / "summary.json").read_text())["identification"]


@pytest.mark.slow
def test_first_run_announces_the_compilation_and_times_it_apart(tmp_path):
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    env = _env(cache)
    record = tmp_path / "rec.npz"
    sim = subprocess.run([sys.executable, "-m", "bingham_bayes", "pmlsm", "simulate",
                          "--samples", "400", "--output", str(record)],
                         capture_output=True, text=True, env=env, timeout=300)  # fmt: skip
    assert sim.returncode == 0, sim.stderr

    first, s1 = _identify(record, tmp_path / "out1", env)
    assert "compiling the motor identification kernel" in first.stderr
    assert "once per installation" in first.stderr
    assert "kernel compiled in" in first.stderr
    assert s1["compile_s"] > 0 and s1["kernel_load_s"] == 0
    # the identification's own clock does not hold the compilation
    assert s1["wall_s"] < s1["compile_s"]
    assert s1["us_per_sample"] == pytest.approx(1e6 * s1["wall_s"] / s1["samples"])

    second, s2 = _identify(record, tmp_path / "out2", env)
    assert "compiling" not in second.stderr
    assert s2["compile_s"] == 0 and s2["kernel_load_s"] > 0
    # where a C compiler is found the kernel is built ahead of time, else jitted; the
    # second run loads what the first made
    assert s1["kernel_form"] in ("ahead-of-time", "just-in-time")
    assert s2["kernel_form"] == s1["kernel_form"]


def test_prepare_reports_a_cache_load_without_a_message():
    """In this process the kernel is (or becomes) compiled: a second set-up is a load."""
    import io

    from bingham_bayes.pmlsm import _kernel_cache

    _kernel_cache.prepare()
    assert _kernel_cache.is_cached()
    stream = io.StringIO()
    setup = _kernel_cache.prepare(announce=stream)
    assert not setup.compiled and setup.compile_s == 0.0 and setup.load_s == setup.seconds
    assert stream.getvalue() == ""


def test_a_refused_record_is_refused_before_the_compilation(tmp_path):
    """Bad input is refused before long work: no compilation for a record too weakly
    excited for the stated noise (zero voltages, ten times the noise it was made with)."""
    import numpy as np

    from bingham_bayes import pmlsm

    rec = pmlsm.simulate(pmlsm.PMLSMParams.table_7_1(), np.zeros((300, 2)),
                         T_s=pmlsm.TABLE_7_1_T_S, noise_cov=pmlsm.TABLE_7_1_NOISE_COV,
                         rng=0)  # fmt: skip
    path = pmlsm.write_npz(rec, tmp_path / "flat.npz")
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    proc = subprocess.run(
        [sys.executable, "-m", "bingham_bayes", "pmlsm", "identify", str(path), "--output",
         str(tmp_path / "out"), "--no-plots", "--no-validate", "--no-progress",
         "--noise-cov", *(repr(float(x)) for x in (10 * pmlsm.TABLE_7_1_NOISE_COV).ravel())],
        capture_output=True, text=True, env=_env(cache), timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "compiling" not in proc.stderr
    assert "flat.npz" in proc.stderr and "excitation is too low" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not any(cache.rglob("*.nbi"))  # nothing was compiled
