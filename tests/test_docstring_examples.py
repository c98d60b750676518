"""Every public class of ``bingham_bayes`` and ``samplers`` shows an example.

The examples themselves run as doctests (``--doctest-modules`` in ``pyproject.toml``);
this test checks that they exist.
"""

import importlib
import inspect
import pkgutil

import pytest

import bingham_bayes
import samplers


def _public_classes():
    seen = {}
    for pkg in (bingham_bayes, samplers):
        names = [pkg.__name__] + [
            info.name for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".")
        ]
        for name in names:
            if any(part.startswith("_") for part in name.split(".")):
                continue
            module = importlib.import_module(name)
            for attr in getattr(module, "__all__", ()):
                obj = getattr(module, attr, None)
                if inspect.isclass(obj):
                    seen.setdefault(f"{obj.__module__}.{obj.__qualname__}", obj)
    return sorted(seen.items())


CLASSES = _public_classes()


def test_the_classes_are_found():
    names = [name for name, _ in CLASSES]
    assert "bingham_bayes.distributions.bgtls.BGTLSPosterior" in names
    assert "samplers.base.Kernel" in names
    assert "bingham_bayes.pmlsm.estimator.PMLSMRGTLS" in names
    assert "bingham_bayes.pmlsm.io.MissingMetadataError" in names
    assert "bingham_bayes._cli_common.CLIError" in names
    assert len(names) > 40


@pytest.mark.parametrize(("name", "cls"), CLASSES, ids=[name for name, _ in CLASSES])
def test_class_docstring_has_an_example(name, cls):
    doc = inspect.getdoc(cls) or ""
    assert "Examples\n--------" in doc and ">>> " in doc.split("Examples\n--------")[1], (
        f"{name} has no Examples section with a doctest"
    )
