"""Compile or load the compiled PMLSM-RGTLS kernel before the timed work starts.

The kernel (:mod:`._kernel`, numba) comes in two forms that compute the same numbers bit
for bit:

- **ahead of time** (:mod:`._kernel_aot`): an extension module compiled once per
  installation for this machine's CPU with ``numba.pycc``. A process loads it in about a
  millisecond, without importing numba. Used whenever it is built (Linux with a C
  compiler);
- **just in time**: numba compiles the kernel on its first use and caches the machine
  code on disk (next to the package, or in numba's user cache folder for a read-only
  installation); later processes import numba and load it, about a quarter of a second.
  Used where the ahead-of-time module cannot be built.

The first compilation takes seconds to tens of seconds (about 10 s ahead of time and 25 s
just in time on an idle core of the benchmark machine, several times that when it is
shared; ``python benchmarks/bench_pmlsm.py`` reports it), which a user would otherwise
see as a progress bar stuck at 0 %.

:func:`prepare` tells the cases apart before any work, says so on a stream when it is
going to compile, builds the ahead-of-time module (or, where it cannot be built, runs the
jitted kernel once on a few synthetic samples so that its compilation or cache load
happens there), timed, and not inside an identification's clock. ``python -m
bingham_bayes.pmlsm._kernel_cache`` does it from a shell (the demo script's set-up).
The estimator calls :func:`._kernel_api.functions`: the ahead-of-time entry points when
they are built, else the jitted ones.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import TextIO

__all__ = ["KernelSetup", "is_cached", "prepare"]

#: What the first compilation costs, as the message states it (measured range).
COMPILE_ESTIMATE = "about 10-60 s"


@dataclass(frozen=True)
class KernelSetup:
    """How the kernel was made ready.

    Attributes
    ----------
    compiled : bool
        True if it was compiled in this process (no usable disk cache), False if its
        machine code was loaded from the cache.
    seconds : float
        Wall time of the set-up: compiling or loading the kernel (with numba's import
        for the just-in-time form).
    form : {"ahead-of-time", "just-in-time"}
        Which form the estimator uses.
    """

    compiled: bool
    seconds: float
    form: str = "just-in-time"

    @property
    def compile_s(self) -> float:
        """Seconds spent compiling (0.0 when the cache was loaded)."""
        return self.seconds if self.compiled else 0.0

    @property
    def load_s(self) -> float:
        """Seconds spent importing numba and loading the cache (0.0 when compiled)."""
        return 0.0 if self.compiled else self.seconds


def _has_cache(dispatcher) -> bool:
    """Return whether the disk cache holds code of ``dispatcher`` for this CPU and source."""
    try:
        # numba's cache index: {(signature, codegen magic tuple, code hashes): file};
        # empty when the source changed since it was written (numba compares its stamp)
        index = dispatcher._cache._cache_file._load_index()
        magic = dispatcher.targetctx.codegen().magic_tuple()
    except Exception:  # noqa: BLE001 (numba internals moved: say it may compile)
        return False
    return any(isinstance(key, tuple) and len(key) >= 2 and key[1] == magic for key in index)


def _jit_cached() -> bool:
    """Return True if both jitted entry points load from numba's disk cache."""
    from . import _kernel

    return all(_has_cache(f) for f in (_kernel.run_block, _kernel.finish_block))


def is_cached() -> bool:
    """Return True if the kernel is ready without a compilation.

    Returns
    -------
    bool
        True when the ahead-of-time module is built for this machine, or when it cannot
        be built here and the jitted kernel is in numba's disk cache. False when the next
        :func:`prepare` compiles (a fresh installation, another CPU, a changed kernel
        source, or numba's cache layout not recognised).
    """
    from . import _kernel_aot

    if _kernel_aot.load() is not None:
        return True
    return _kernel_aot.unavailable() is not None and _jit_cached()


def _run_once() -> None:
    """Run the numba backend on a few synthetic samples (the argument types of real use)."""
    import numpy as np

    from .estimator import PMLSMRGTLS
    from .model import TABLE_7_1_NOISE_COV, TABLE_7_1_T_S

    rng = np.random.default_rng(0)
    sig = np.cumsum(rng.standard_normal((64, 5)), axis=0)
    # a tiny record: its moment-matched covariances need not be well excited, so the
    # time-invariant Sigma_1, Sigma_2 are set directly (the kernel sees the same types)
    est = PMLSMRGTLS(np.eye(4), np.eye(5), noise_cov=TABLE_7_1_NOISE_COV, T_s=TABLE_7_1_T_S,
                     pole_pitch=30.0, backend="numba")  # fmt: skip
    est.run(sig, record_every=8)


def prepare(*, announce: TextIO | None = None, prog: str = "bingham-bayes") -> KernelSetup:
    """Compile or load the kernel now, timed; say so on ``announce`` if it compiles.

    Parameters
    ----------
    announce : file-like, optional
        Where to say that the kernel is being compiled (once per installation) and how
        long that took; nothing is written when it loads from the cache. Default: silent.
    prog : str, optional
        Prefix of the messages.

    Returns
    -------
    KernelSetup
        Whether it compiled and how long the set-up took.
    """
    from . import _kernel_aot

    t0 = time.perf_counter()
    if _kernel_aot.load() is not None:
        return KernelSetup(compiled=False, seconds=time.perf_counter() - t0,
                           form="ahead-of-time")  # fmt: skip
    aot_possible = _kernel_aot.unavailable() is None
    cached = not aot_possible and _jit_cached()
    if not cached and announce is not None:
        print(f"{prog}: compiling the motor identification kernel (once per installation, "
              f"{COMPILE_ESTIMATE}; later runs load it from the cache) ...",
              file=announce, flush=True)  # fmt: skip
    form = "just-in-time"
    if aot_possible and _kernel_aot.build() is not None:
        form = "ahead-of-time"
    else:
        _run_once()
    seconds = time.perf_counter() - t0
    if not cached and announce is not None:
        print(f"{prog}: kernel compiled in {seconds:.0f} s", file=announce, flush=True)
    return KernelSetup(compiled=not cached, seconds=seconds, form=form)


if __name__ == "__main__":
    setup = prepare(announce=sys.stdout)
    if not setup.compiled:
        print(f"the motor identification kernel is compiled ({setup.form}; loaded from "
              f"the cache in {setup.seconds:.2f} s)")  # fmt: skip
