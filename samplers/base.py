"""The kernel interface shared by every sampler (in the style of blackjax's ``base.py``).

A sampling algorithm is a pair of pure functions with its settings bound:

``init(position, logdensity) -> State``
    ``position`` is a point of R^m of shape ``(m,)``; ``logdensity`` maps such a point
    to a float (an unnormalised log density with respect to Lebesgue measure on R^m).
``step(rng, state, logdensity, adapt) -> (State, Info)``
    One transition. ``adapt`` is true during warm-up; a kernel that adapts (the
    Haario random walk) changes its proposal only then, so the chain after warm-up is
    a time-homogeneous Markov chain.

``State`` must have the attributes ``position`` (shape ``(m,)``) and ``logdensity``
(float); ``Info`` is a frozen dataclass of scalar fields, which :func:`samplers.run`
stores in ``sample_stats``. Both are small frozen dataclasses: a step never mutates its
input state.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

__all__ = ["Kernel", "LogDensity", "State"]

#: A log density over R^m: ``(m,) -> float``.
LogDensity = Callable[[np.ndarray], float]


class State(Protocol):
    """What :func:`samplers.run` needs of a kernel state."""

    @property
    def position(self) -> np.ndarray:
        """Current point, shape ``(m,)``."""
        ...

    @property
    def logdensity(self) -> float:
        """Log density at :attr:`position`."""
        ...


@dataclass(frozen=True)
class Kernel:
    """A sampling algorithm: ``init`` and ``step`` with their settings bound.

    Build one with ``samplers.rwm.kernel``, ``samplers.independence.kernel`` or
    ``samplers.rejection.kernel``, or directly from two functions for a custom kernel.

    Parameters
    ----------
    name : str
        Short name, stored in the ``InferenceData`` attributes.
    init : callable
        ``init(position, logdensity) -> State``.
    step : callable
        ``step(rng, state, logdensity, adapt) -> (State, Info)``.
    """

    name: str
    init: Callable[[np.ndarray, LogDensity], Any]
    step: Callable[[np.random.Generator, Any, LogDensity, bool], tuple[Any, Any]]
