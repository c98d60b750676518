"""The kernel compiled ahead of time computes what the jitted kernel computes, bit for bit;
it is keyed by source and CPU, and where it cannot be built the jitted kernel is used."""

from __future__ import annotations

import io
import sys

import numpy as np
import pytest

from bingham_bayes import pmlsm
from bingham_bayes.pmlsm import _kernel, _kernel_aot, _kernel_api, _kernel_cache
from bingham_bayes.pmlsm.estimator import PMLSMRGTLS


@pytest.fixture(scope="module")
def aot_module(tmp_path_factory):
    """A fresh build in a folder of its own (as on a fresh installation)."""
    folder = tmp_path_factory.mktemp("aot-cache")
    mp = pytest.MonkeyPatch()
    mp.setenv("NUMBA_CACHE_DIR", str(folder))
    try:
        if (why := _kernel_aot.unavailable()) is not None:
            pytest.skip(f"the ahead-of-time kernel cannot be built here: {why}")
        mod = _kernel_aot.build()
        if mod is None:
            pytest.skip(f"the ahead-of-time kernel cannot be built here: "
                        f"{_kernel_aot.unavailable()}")  # fmt: skip
        assert str(folder) in mod.__file__
        assert _kernel_aot.load() is mod
        yield mod
    finally:
        mp.undo()


def _record(n: int, seed: int, noise: float = 0.1):
    rng = np.random.default_rng(seed)
    u = pmlsm.prgs(n, T_s=pmlsm.TABLE_7_1_T_S, T_u=5e-3, rng=rng)
    return pmlsm.simulate(pmlsm.PMLSMParams.table_7_1(), u, T_s=pmlsm.TABLE_7_1_T_S,
                          noise_cov=noise * pmlsm.TABLE_7_1_NOISE_COV, rng=rng)  # fmt: skip


def _run(functions, monkeypatch, rec, sig, **kw):
    monkeypatch.setattr(_kernel_api, "functions", lambda: functions)
    est = PMLSMRGTLS.from_noise_cov(rec.noise_cov, rec, nonfinite="skip", **kw)
    parts = [est.run(sig[lo : lo + 700], record_every=50) for lo in range(0, len(sig), 700)]
    return est.state_dict(), parts


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], dict):
            _assert_same(a[k], b[k])
        else:
            x, y = np.asarray(a[k]), np.asarray(b[k])
            assert x.shape == y.shape and x.dtype == y.dtype, k
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), k


@pytest.mark.parametrize("case", ["flat", "prior, forgetting, non-finite samples"])
def test_bit_for_bit_the_jitted_kernel(aot_module, monkeypatch, case):
    rec = _record(3000, 4)
    sig = np.array(rec.signals())
    kw = {}
    if case != "flat":
        sig[[10, 11, 1500], [0, 3, 4]] = np.nan
        kw = {"prior": pmlsm.table_7_1_prior(), "forgetting": 0.999}
    jit = _run((_kernel.run_block, _kernel.finish_block), monkeypatch, rec, sig, **kw)
    aot = _run((aot_module.run_block, aot_module.finish_block), monkeypatch, rec, sig, **kw)
    _assert_same(jit[0], aot[0])
    for p, q in zip(jit[1], aot[1], strict=True):
        for f in ("index", "mean", "sd", "theta_1", "sd_1", "theta_2", "sd_2", "joint_mean",
                  "joint_sd"):
            assert np.array_equal(getattr(p, f), getattr(q, f), equal_nan=True), f


def test_the_estimator_uses_it_when_built(aot_module):
    assert _kernel_api.functions() == (aot_module.run_block, aot_module.finish_block)
    assert _kernel_cache.is_cached()
    stream = io.StringIO()
    setup = _kernel_cache.prepare(announce=stream)
    assert setup.form == "ahead-of-time" and not setup.compiled and stream.getvalue() == ""


def test_the_key_follows_the_cpu_and_the_source(monkeypatch):
    monkeypatch.setattr(_kernel_aot, "_cpu_identity", lambda: "cpu A|avx2 fma")
    a = _kernel_aot.key()
    monkeypatch.setattr(_kernel_aot, "_cpu_identity", lambda: "cpu A|avx2 avx512f fma")
    b = _kernel_aot.key()
    assert a != b and len(a) == len(b) == 20
    real = _kernel_aot._SOURCES
    monkeypatch.setattr(_kernel_aot, "_SOURCES", real[:2])
    assert _kernel_aot.key() != b
    monkeypatch.setattr(_kernel_aot, "_cpu_identity", lambda: None)
    assert _kernel_aot.key() is None and _kernel_aot.load() is None
    assert "CPU identity" in _kernel_aot.unavailable()


def test_a_failed_build_is_recorded_and_the_jitted_kernel_used(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setitem(sys.modules, "numba.pycc", None)  # as with a numba without pycc
    assert _kernel_aot.unavailable() is None
    assert _kernel_aot.build() is None
    why = _kernel_aot.unavailable()
    assert why is not None and "numba.pycc" in why
    assert list(tmp_path.rglob("*.unavailable")) and not list(tmp_path.rglob("*.so"))
    assert not [p for p in tmp_path.rglob(".aot-*")]  # the build folder is removed
    assert _kernel_api.functions() == (_kernel.run_block, _kernel.finish_block)
    setup = _kernel_cache.prepare()
    assert setup.form == "just-in-time"


def test_a_damaged_module_file_is_not_loaded(tmp_path, monkeypatch):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    k = _kernel_aot.key()
    if k is None:
        pytest.skip("no CPU identity here")
    import importlib.machinery

    folder = tmp_path / "bingham_bayes"
    folder.mkdir()
    (folder / (f"_pmlsm_kernel_{k}" + importlib.machinery.EXTENSION_SUFFIXES[0])).write_bytes(
        b"\x7fELF truncated")
    assert _kernel_aot.load() is None
