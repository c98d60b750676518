"""The command's start-up pauses the cyclic garbage collector; it is back once set up.

Each case runs in a fresh interpreter started as the console script (``argv[0]`` is
``bingham-bayes`` when the package is imported, as ``bingham_bayes._startup`` checks)
and reports whether the collector is enabled at the points that matter: after the
package's import, during the command (from inside ``identify``) and after ``main``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

_DRIVER = textwrap.dedent(
    """
    import gc, json, sys
    as_command = sys.argv[1] == "command"
    argv = json.loads(sys.argv[2])
    if as_command:
        sys.argv[0] = "/usr/bin/bingham-bayes"
    import bingham_bayes
    from bingham_bayes import cli
    from bingham_bayes.pmlsm import identify as idm
    seen = {"at_import": gc.isenabled()}
    inner = idm.identify

    def spy(*a, **k):  # the identification itself: after the kernel is loaded
        seen["during_identify"] = gc.isenabled()
        return inner(*a, **k)

    idm.identify = spy
    if len(sys.argv) > 3:  # as on a fresh installation: the kernel is to be compiled
        from bingham_bayes.pmlsm import _kernel_cache as kc
        real_prepare = kc.prepare
        kc.is_cached = lambda: False

        def prepare(**kw):
            seen["during_compilation"] = gc.isenabled()
            return real_prepare(**kw)

        kc.prepare = prepare
    rc = cli.main(argv)
    seen.update(rc=rc, after_main=gc.isenabled(), frozen=gc.get_freeze_count() > 0)
    sys.stdout.write("\\n" + json.dumps(seen) + "\\n")
    """
)


def _run(kind: str, argv: list[str], cwd, *extra: str) -> dict:
    proc = subprocess.run([sys.executable, "-c", _DRIVER, kind, json.dumps(argv), *extra],
                          cwd=cwd, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    from bingham_bayes.cli import main

    path = tmp_path_factory.mktemp("gc") / "rec.npz"
    assert main(["pmlsm", "simulate", "--output", str(path), "--samples", "2000"]) == 0
    return path


def test_paused_at_import_back_before_the_identification(record, tmp_path):
    argv = ["pmlsm", "identify", str(record), "--output", str(tmp_path / "out"),
            "--no-plots", "--no-validate", "--no-progress"]  # fmt: skip
    seen = _run("command", argv, tmp_path)
    assert seen == {"at_import": False, "during_identify": True, "rc": 0,
                    "after_main": True, "frozen": True}  # fmt: skip


def test_back_after_a_refused_record(tmp_path):
    argv = ["pmlsm", "identify", str(tmp_path / "missing.npz"), "--output", str(tmp_path)]
    seen = _run("command", argv, tmp_path)
    assert seen["rc"] == 2 and seen["at_import"] is False and seen["after_main"] is True


def test_other_commands_resume_after_parsing(tmp_path):
    argv = ["pmlsm", "simulate", "--output", str(tmp_path / "r.npz"), "--samples", "50"]
    seen = _run("command", argv, tmp_path)
    assert seen["rc"] == 0 and seen["after_main"] is True and seen["frozen"] is True


def test_library_import_leaves_the_collector_alone(record, tmp_path):
    argv = ["pmlsm", "identify", str(record), "--output", str(tmp_path / "out"),
            "--no-plots", "--no-validate", "--no-progress"]  # fmt: skip
    seen = _run("library", argv, tmp_path)
    assert seen == {"at_import": True, "during_identify": True, "rc": 0,
                    "after_main": True, "frozen": False}  # fmt: skip


def test_back_before_a_compilation(record, tmp_path):
    """Compiling the kernel (first run of an installation) makes much cyclic garbage."""
    argv = ["pmlsm", "identify", str(record), "--output", str(tmp_path / "out"),
            "--no-plots", "--no-validate", "--no-progress"]  # fmt: skip
    seen = _run("command", argv, tmp_path, "uncached")
    assert seen["at_import"] is False and seen["during_compilation"] is True
    assert seen["rc"] == 0 and seen["after_main"] is True
