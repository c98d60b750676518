"""The compiled kernel's entry points as the estimator calls them, and their status codes.

:func:`functions` returns the ahead-of-time entry points (:mod:`._kernel_aot`) when they
are built for this machine, else numba's jitted ones (:mod:`._kernel`, importing numba).
Both compute the same numbers bit for bit; :mod:`._kernel_cache` builds or loads them
before the timed work.
"""

from __future__ import annotations

__all__ = ["functions", "STATUS_MESSAGES"]

#: Status codes of the kernel's ``run_block`` (0 = success).
STATUS_MESSAGES = {
    1: "the information matrix overflowed",
    2: "the information matrix lost positive definiteness (no excitation with a forgotten "
    "prior?)",
    3: "P = R^-1 overflowed",
    4: "the iterate has a zero last entry (no theta)",
    5: "the new estimate is not finite",
    6: "the Laplace precision is not finite",
}


def functions():
    """``(run_block, finish_block)``: ahead of time when built, else jitted (imports numba)."""
    from . import _kernel_aot

    mod = _kernel_aot.load()
    if mod is None:
        from . import _kernel as mod
    return mod.run_block, mod.finish_block
