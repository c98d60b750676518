"""The compiled kernel: imported lazily, and its disk cache works from a read-only install."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

import bingham_bayes

PKG = Path(bingham_bayes.__file__).resolve().parent

_PROBE = r"""
import json, sys
sys.path.insert(0, sys.argv[1])
import bingham_bayes.pmlsm as pm
loaded = {m: m in sys.modules for m in ("numba", "matplotlib", "arviz", "torch")}
rng = __import__("numpy").random.default_rng(0)
u = pm.prgs(400, T_s=pm.TABLE_7_1_T_S, T_u=5e-3, rng=rng)
rec = pm.simulate(pm.PMLSMParams.table_7_1(), u, T_s=pm.TABLE_7_1_T_S,
                  noise_cov=0.1 * pm.TABLE_7_1_NOISE_COV, rng=rng)
res = pm.identify(rec, record_every=50)
from bingham_bayes.pmlsm import _kernel
hits = sum(sum(f.stats.cache_hits.values()) for f in (_kernel.run_block, _kernel.finish_block))
misses = sum(sum(f.stats.cache_misses.values()) for f in (_kernel.run_block, _kernel.finish_block))
print(json.dumps({"loaded_at_import": loaded, "numba_after": "numba" in sys.modules,
                  "kernel_file": _kernel.__file__, "hits": hits, "misses": misses,
                  "map": res.posterior.mean.tolist()}))
"""


def _run(args, env, user=None):
    cmd = [sys.executable, "-c", _PROBE, *args]
    if user is not None:
        cmd = ["setpriv", f"--reuid={user}", f"--regid={user}", "--clear-groups", *cmd]
    # cwd "/": the unprivileged user may not be able to enter the checkout
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, cwd="/")
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1]), out.stderr


def _unreachable(user: int, paths: list[Path], env: dict) -> str | None:
    """Why ``user`` cannot run this interpreter on ``paths`` (None when it can).

    A checkout or virtual environment inside a folder other users cannot enter (a private
    temporary folder, root's home) is out of the unprivileged user's reach: the test
    cannot run there, which says nothing about the kernel cache.
    """
    # the folders first (the virtual environment's among them: an interpreter that cannot
    # read its pyvenv.cfg starts as the base Python, without the environment's packages)
    probe = "import os, sys; [os.listdir(p) for p in sys.argv[1:]]; import numpy, scipy, numba"
    cmd = ["setpriv", f"--reuid={user}", f"--regid={user}", "--clear-groups",
           sys.executable, "-c", probe, sys.prefix, *map(str, paths)]  # fmt: skip
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120, cwd="/")
    if out.returncode == 0:
        return None
    if "Permission denied" in out.stderr or "PermissionError" in out.stderr:
        return out.stderr.strip().splitlines()[-1]
    raise AssertionError(out.stderr)


def _env(home: Path) -> dict:
    env = {k: v for k, v in os.environ.items()
           if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "PYTHONPATH")}  # fmt: skip
    env["HOME"] = str(home)
    return env


def test_import_loads_no_heavy_module():
    here = tempfile.mkdtemp()
    try:
        info, _ = _run([str(PKG.parent)], _env(Path(here)))
    finally:
        shutil.rmtree(here, ignore_errors=True)
    loaded = info["loaded_at_import"]
    assert not any(loaded.values()), loaded
    assert info["numba_after"]  # the kernel imports it when first used


@pytest.mark.slow
def test_kernel_cache_works_from_a_read_only_install():
    """Copy the package into a read-only folder, run twice: compiled once, then loaded.

    numba cannot write next to the sources and falls back to its user cache folder
    (``~/.cache/numba`` here, with ``NUMBA_CACHE_DIR`` unset); the second process must
    load the kernel from there. Run as an unprivileged user when the tests run as root
    (root can write to read-only folders).
    """
    user = None
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("running as root without setpriv: cannot make a folder read-only")
        user = 65534  # nobody
    base = Path(tempfile.mkdtemp())
    try:
        base.chmod(0o755)
        site = base / "site"
        shutil.copytree(PKG, site / "bingham_bayes",
                        ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))  # fmt: skip
        home = base / "home"
        home.mkdir()
        if user is not None:
            os.chown(home, user, user)
        for p in [site, *site.rglob("*")]:
            p.chmod(0o555 if p.is_dir() else 0o444)
        env = _env(home)
        if user is not None and (why := _unreachable(user, [site, home], env)):
            pytest.skip(f"user {user} (nobody) cannot reach the interpreter, its packages "
                        f"or the temporary folder {base}: {why}")  # fmt: skip
        first, err1 = _run([str(site)], env, user)
        second, err2 = _run([str(site)], env, user)
        assert first["kernel_file"].startswith(str(site))
        assert first["misses"] >= 1
        assert second["hits"] >= 1 and second["misses"] == 0, second
        assert first["map"] == second["map"]
        assert "NumbaWarning" not in err1 + err2
        cached = list((home / ".cache" / "numba").rglob("*.nbi"))
        assert cached, "nothing in the user cache folder"
        assert not list(site.rglob("*.nbi")) and not list(site.rglob("*.nbc"))
    finally:
        for p in base.rglob("*"):
            try:
                p.chmod(0o755)
            except OSError:
                pass
        shutil.rmtree(base, ignore_errors=True)
