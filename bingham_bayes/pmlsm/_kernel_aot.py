r"""The PMLSM kernel compiled ahead of time into an extension module (``numba.pycc``).

Loading the just-in-time kernel of :mod:`._kernel` costs every process about a quarter
of a second before the first sample -- importing numba, setting up its target context,
loading the cached machine code -- which is most of what a short record's identification
costs. The same two entry points (``run_block``, ``finish_block``) compiled ahead of time
with ``numba.pycc`` for this machine's CPU are an ordinary extension module: it imports
in about a millisecond, without numba, and computes bit for bit what the jitted kernel
computes (the same source and the same LLVM; ``tests/pmlsm/test_kernel_aot.py``).

:func:`build` makes it once per installation (the command line's and the demo's set-up,
:func:`~bingham_bayes.pmlsm._kernel_cache.prepare`, about 10 s on an idle core of the
benchmark machine); :func:`load` finds it. It needs numba and a C compiler at build time
(numba.pycc links with the platform's compiler) and only numpy afterwards. Where it
cannot be built -- no compiler, a numba without ``pycc``, a platform other than Linux
(the CPU identity that keys the machine code is read from ``/proc/cpuinfo``) -- the
reason is written beside it once (``_pmlsm_kernel_<key>.unavailable``; delete it to try
again, e.g. after installing a compiler), and the jitted kernel is used as before.

The module is keyed by the kernel's source, the interpreter's extension-module tag and
the CPU's model and feature flags: code compiled for one CPU is never loaded on another
(it could use instructions the other lacks), and an edited kernel is rebuilt. Its folder
is numba's: ``NUMBA_CACHE_DIR/bingham_bayes`` when that is set, else the package's
``__pycache__`` when writable, else ``$XDG_CACHE_HOME/bingham-bayes`` (``~/.cache``).
Every file is written under a temporary name and renamed into place.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import os
import shutil
import sys
import tempfile
import warnings
from pathlib import Path

__all__ = ["load", "build", "unavailable", "key", "folders"]

_HERE = Path(__file__).resolve().parent
_SOURCES = ("_kernel.py", "_kernel_record.py", "_kernel_linalg.py")
_A1, _A2 = "float64[::1]", "float64[:, ::1]"
#: ``run_block``'s argument types, in its order (every array C-contiguous float64 unless
#: said): sig, prev, has_prev (bool), T_s, k_e, midpoint, lam, forget_prior, the two
#: equations' theta, Sigma, P, R, Rp, then M, pending, V, prev_xc, factor, counts (int64),
#: prior_prec, prior_eta, has_prior, record_every, out_idx (int64) and eight outputs.
RUN_BLOCK_ARGS = (
    [_A2, _A1, "boolean[::1]", "float64", "float64", "boolean", "float64", "boolean"]
    + [_A1, _A2, _A2, _A2, _A2] * 2
    + [_A2] * 5 + ["int64[::1]", _A2, _A1, "boolean", "int64", "int64[::1]"] + [_A2] * 8
)
FINISH_BLOCK_ARGS = [_A1, _A2, _A2, _A2] * 2 + [_A2, _A2]

_loaded: dict[tuple, object] = {}  # by key and folders searched


def _cpu_identity() -> str | None:
    """Return the CPU's model name and feature flags from ``/proc/cpuinfo`` (None elsewhere)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            text = fh.read(65536)
    except OSError:
        return None
    model = flags = None
    for line in text.splitlines():
        name, _, value = line.partition(":")
        name = name.strip()
        if model is None and name == "model name":
            model = value.strip()
        elif flags is None and name in ("flags", "Features"):
            flags = " ".join(sorted(value.split()))
        if model is not None and flags is not None:
            break
    if flags is None:
        return None
    return f"{model}|{flags}"


def key() -> str | None:
    """Return the module's key: kernel sources, extension tag, CPU (None: no CPU identity)."""
    cpu = _cpu_identity()
    if cpu is None:
        return None
    h = hashlib.sha256()
    for name in _SOURCES:
        h.update((_HERE / name).read_bytes())
    h.update(importlib.machinery.EXTENSION_SUFFIXES[0].encode())
    h.update(cpu.encode())
    return h.hexdigest()[:20]


def folders() -> list[Path]:
    """Folders searched for the module, in order (the first writable one builds it)."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return [Path(env) / "bingham_bayes"]
    user = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return [_HERE / "__pycache__", Path(user) / "bingham-bayes"]


def _name(k: str) -> str:
    return f"_pmlsm_kernel_{k}"


def load():
    """Return the ahead-of-time kernel module, or None if it is not built for this machine."""
    k = key()
    if k is None:
        return None
    where = folders()
    if (k, *where) in _loaded:
        return _loaded[(k, *where)]
    name = _name(k)
    file = name + importlib.machinery.EXTENSION_SUFFIXES[0]
    for folder in where:
        path = folder / file
        if not path.is_file():
            continue
        try:
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            spec.loader.exec_module(module)
        except (ImportError, OSError):  # truncated or foreign file: try the next folder
            continue
        if hasattr(module, "run_block") and hasattr(module, "finish_block"):
            _loaded[(k, *where)] = module
            return module
    return None


def _can_write(folder: Path) -> bool:
    """Whether ``folder`` is, or can be created as, a folder this process writes into."""
    p = folder
    while not p.exists():
        if p.parent == p:
            return False
        p = p.parent
    return p.is_dir() and os.access(p, os.W_OK | os.X_OK)


def unavailable() -> str | None:
    """Why the module cannot be built here (None: it can, or it is built).

    A failed :func:`build` records its reason beside the module's name, so that later
    processes do not try again.
    """
    k = key()
    if k is None:
        return "no CPU identity (/proc/cpuinfo) to key machine code compiled for this CPU"
    for folder in folders():
        why = folder / (_name(k) + ".unavailable")
        if why.is_file():
            try:
                return why.read_text(encoding="utf-8").strip() or "unknown"
            except OSError:
                return "unknown"
    if not any(_can_write(f) for f in folders()):
        return "no writable cache folder: " + ", ".join(str(f) for f in folders())
    return None


def _writable(folder: Path) -> bool:
    if not _can_write(folder):
        return False
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return False
    return os.access(folder, os.W_OK | os.X_OK)


def build():
    """Compile the kernel ahead of time into the first writable folder; return it or None.

    None when it cannot be built here; the reason is then kept beside it (see
    :func:`unavailable`) so that later processes do not try again.
    """
    k = key()
    if k is None:
        return None
    folder = next((f for f in folders() if _writable(f)), None)
    if folder is None:
        return None
    name = _name(k)
    file = name + importlib.machinery.EXTENSION_SUFFIXES[0]
    tmp = Path(tempfile.mkdtemp(prefix=".aot-", dir=folder))
    try:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # numba.pycc's pending deprecation
                from numba.pycc import CC

                from . import _kernel

                cc = CC(name)
                cc.output_dir = str(tmp)
                cc.target_cpu = "host"
                cc.verbose = False
                cc.export("run_block", f"UniTuple(int64, 3)({', '.join(RUN_BLOCK_ARGS)})")(
                    _kernel.run_block.py_func)
                cc.export("finish_block", f"int64({', '.join(FINISH_BLOCK_ARGS)})")(
                    _kernel.finish_block.py_func)
                cc.compile()
            built = tmp / file
            if not built.is_file():
                raise OSError(f"numba.pycc wrote no {file}")
        except Exception as exc:  # noqa: BLE001 (no compiler, no pycc, ...: the jit kernel)
            why = folder / (name + ".unavailable")
            try:
                why.write_text(f"{type(exc).__name__}: {exc}\n", encoding="utf-8")
            except OSError:
                pass
            return None
        os.replace(built, folder / file)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return load()


if __name__ == "__main__":  # pragma: no cover - manual use
    mod = load() or build()
    print(mod.__file__ if mod is not None else f"not built: {unavailable()}", file=sys.stdout)
