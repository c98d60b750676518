"""Light imports: the package and its command line load none of the heavy dependencies.

torch, numba, arviz and matplotlib take seconds and hundreds of MB to import; each is
imported inside the functions that use it. Every case runs in a fresh interpreter (the
test process itself has imported them all) and reports the heavy modules it loaded.

A case is ``(kind, target, argv)``: ``"import"`` imports the module ``target``;
``"run"`` runs ``python -m target *argv`` (as ``runpy`` does, ``SystemExit`` included).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

HEAVY = ("torch", "numba", "arviz", "matplotlib")

CASES = [
    pytest.param("import", "bingham_bayes", (), id="import bingham_bayes"),
    pytest.param("import", "samplers", (), id="import samplers"),
    pytest.param("import", "bingham_bayes.pmlsm", (), id="import bingham_bayes.pmlsm"),
    pytest.param("run", "bingham_bayes", ("--help",), id="python -m bingham_bayes --help"),
]

# Runs the case, then (at exit, after any SystemExit) prints the heavy modules loaded as
# the last line of stdout.
_DRIVER = textwrap.dedent(
    """
    import atexit, json, runpy, sys

    kind, target, argv, heavy = json.loads(sys.argv[1])

    def report():
        loaded = sorted(m for m in heavy if m in sys.modules)
        sys.stdout.write("\\n" + json.dumps(loaded) + "\\n")
        sys.stdout.flush()

    atexit.register(report)
    if kind == "import":
        __import__(target)
    else:
        sys.argv = [target, *argv]
        runpy.run_module(target, run_name="__main__", alter_sys=True)
    """
)


def heavy_modules_loaded(kind: str, target: str, argv=(), *, cwd=None) -> list[str]:
    """Heavy modules in ``sys.modules`` after running one case in a fresh interpreter."""
    spec = json.dumps([kind, target, list(argv), list(HEAVY)])
    proc = subprocess.run(
        [sys.executable, "-c", _DRIVER, spec],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(("kind", "target", "argv"), CASES)
def test_no_heavy_import(kind, target, argv, tmp_path):
    assert heavy_modules_loaded(kind, target, argv, cwd=tmp_path) == []


def test_driver_sees_a_heavy_import(tmp_path):
    """The check itself: a module that needs torch is reported (no vacuous pass)."""
    assert heavy_modules_loaded("import", "torch", cwd=tmp_path) == ["torch"]


def test_lazy_torch_paths_still_work():
    """The functions that import torch on first use run in a fresh interpreter."""
    code = (
        "import bingham_bayes as bb, sys; "
        "assert 'torch' not in sys.modules; "
        "w = bb.faddeeva.wofz_weideman([1j]); "
        "assert 'torch' in sys.modules; "
        "print(complex(w[0]))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    # w(i) = e erfc(1), independently
    import math

    assert complex(proc.stdout.strip()) == pytest.approx(math.e * math.erfc(1.0), rel=1e-13)


def test_papers_runs_from_any_directory(tmp_path):
    """``papers`` is installed with the package: ``python -m papers.thesis`` runs outside
    the repository root and writes its output relative to the working directory."""
    listed = subprocess.run([sys.executable, "-m", "papers.thesis", "list"], cwd=tmp_path,
                            capture_output=True, text=True, timeout=300)
    assert listed.returncode == 0, listed.stderr
    assert "5.1" in listed.stdout.split()
    run = subprocess.run(
        [sys.executable, "-m", "papers.thesis", "5.1", "--quick", "--jobs", "1",
         "--no-progress", "--output", "out"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )
    assert run.returncode == 0, run.stderr
    data = json.loads((tmp_path / "out" / "fig5_1.json").read_text())
    assert data["figure"] == "5.1" and data["quick"] is True
    assert (tmp_path / "out" / data["png"]).stat().st_size > 10_000


@pytest.mark.parametrize("target", ["bingham_bayes", "bingham_bayes.pmlsm", "bingham_bayes.cli"])
def test_package_namespace_is_lazy(target, tmp_path):
    """``import bingham_bayes`` (and the command line's module) loads no scipy: the public
    names resolve on first use (PEP 562), so the command line starts quickly."""
    assert heavy_modules_loaded("import", target, cwd=tmp_path) == []
    spec = json.dumps(["import", target, [], ["scipy"]])
    proc = subprocess.run([sys.executable, "-c", _DRIVER, spec], capture_output=True,
                          text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == []


def test_lazy_names_resolve_to_their_homes():
    """Every public name of the lazy namespaces is the object of its defining module."""
    code = textwrap.dedent(
        """
        import importlib
        import bingham_bayes as bb
        for pkg in ("bingham_bayes", "bingham_bayes.pmlsm", "bingham_bayes.distributions",
                    "bingham_bayes.recursive"):
            mod = importlib.import_module(pkg)
            for name in mod.__all__:
                assert getattr(mod, name) is not None, (pkg, name)
                assert name in dir(mod), (pkg, name)
        import bingham_bayes.faddeeva as f
        assert f is bb.faddeeva and f is importlib.import_module("bingham_bayes.special.faddeeva")
        assert bb.Bingham is importlib.import_module("bingham_bayes.distributions.bingham").Bingham
        try:
            bb.no_such_name
        except AttributeError:
            print("ok")
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"
