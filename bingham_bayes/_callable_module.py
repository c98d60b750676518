"""Modules that can be called as their main function.

``bingham_bayes.tls``, ``bingham_bayes.pmlsm.identify`` and
``bingham_bayes.pmlsm.validate`` are modules whose names are also their main function's.
Re-exporting the function would shadow the module (``import bingham_bayes.tls as T``
would give the function); instead the module object itself becomes callable.
"""

from __future__ import annotations

import sys
import types
from collections.abc import Callable

__all__ = ["make_callable"]


def make_callable(module_name: str, func: Callable) -> None:
    """Make the module ``module_name`` callable as ``func`` (its attributes unchanged).

    Parameters
    ----------
    module_name : str
        ``__name__`` of the module (already in ``sys.modules``).
    func : callable
        What calling the module does.
    """

    class _CallableModule(types.ModuleType):
        __doc__ = sys.modules[module_name].__doc__

        def __call__(self, *args, **kwargs):
            return func(*args, **kwargs)

    sys.modules[module_name].__class__ = _CallableModule
