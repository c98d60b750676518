"""Package namespaces whose names are imported on first use (PEP 562).

A package's ``__init__`` lists where each public name lives; ``import package`` then
loads none of its modules, and ``package.Name`` imports the defining module the first
time it is looked up. Keeps the command line's start-up to the modules it runs.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable, Iterable

__all__ = ["attach"]


def attach(package: str, homes: dict[str, Iterable[str]], public: Iterable[str]
           ) -> tuple[Callable[[str], object], Callable[[], list[str]]]:  # fmt: skip
    """Return the ``__getattr__`` and ``__dir__`` of a package with lazy names.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    homes : dict
        Module path relative to the package (e.g. ``"distributions.normal"``) -> the
        public names it defines.
    public : iterable of str
        The package's ``__all__``.

    Returns
    -------
    (callable, callable)
        ``__getattr__(name)``, which also imports the package's submodules by name
        (``package.module`` without an explicit import), and ``__dir__()``.
    """
    where = {name: module for module, names in homes.items() for name in names}
    public = tuple(public)

    def __getattr__(name: str):
        home = where.get(name)
        if home is not None:
            value = getattr(importlib.import_module(f"{package}.{home}"), name)
        elif not name.startswith("__") and importlib.util.find_spec(f"{package}.{name}"):
            value = importlib.import_module(f"{package}.{name}")
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(public))

    return __getattr__, __dir__
