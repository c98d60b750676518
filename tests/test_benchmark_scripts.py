"""Every benchmark script starts: ``python benchmarks/NAME.py --help`` exits 0.

The benchmarks are scripts, not a package, and their full runs are too long for the
suite; this catches a script that fails before its first measurement (an import, a name
used before it is defined, an argument parser that does not build).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(p.name for p in (ROOT / "benchmarks").glob("*.py") if not p.name.startswith("_"))


@pytest.mark.parametrize("name", SCRIPTS)
def test_script_starts(name):
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / name), "--help"],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)  # fmt: skip
    assert out.returncode == 0, f"{name} --help failed:\n{out.stderr[-2000:]}"
    assert "usage" in out.stdout.lower()
