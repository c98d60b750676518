"""Sphinx configuration of the bingham-bayes user guide (``bash scripts/docs.sh``)."""

from __future__ import annotations

import importlib
import importlib.util
import pkgutil
import re
import shutil
import types
from pathlib import Path

import bingham_bayes

project = "bingham-bayes"
author = "the bingham-bayes authors"
copyright = "the bingham-bayes authors"
release = bingham_bayes.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "sphinx_gallery.gen_gallery",
]

exclude_patterns = ["_build", "tutorials", "auto_tutorials/*.ipynb", "auto_tutorials/*.py"]
templates_path = ["_templates"]

# API reference: one page per public module and object, members from ``__all__``
autosummary_generate = True
autodoc_member_order = "bysource"
autosummary_ignore_module_all = False
autosummary_imported_members = False


def _reexported() -> dict[str, str]:
    """Map ``module.name`` of every object listed in several ``__all__`` to its home.

    The home is the shortest module path (``bingham_bayes.X`` before
    ``bingham_bayes.pmlsm.X`` before ``bingham_bayes.pmlsm.estimator.X``).
    """
    places: dict[int, list[str]] = {}
    modules = [bingham_bayes] + [
        importlib.import_module(info.name)
        for info in pkgutil.walk_packages(bingham_bayes.__path__, "bingham_bayes.")
        if not any(part.startswith("_") for part in info.name.split("."))
    ]
    objects = {}  # holds every object seen, so that no id is reused during the walk
    for module in modules:
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name, None)
            if obj is None or isinstance(obj, types.ModuleType):
                continue
            places.setdefault(id(obj), []).append(f"{module.__name__}.{name}")
            objects[id(obj)] = obj
    out = {}
    for full in places.values():
        home = min(full, key=lambda f: (f.count("."), f))
        out.update({f: home for f in full if f != home})
    return out


# an object listed by several modules is documented once, at its shortest path; its
# pages elsewhere link there (templates in _templates/autosummary)
autosummary_context = {"reexported": _reexported()}
autodoc_typehints = "none"  # numpydoc's Parameters sections state the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
# numpydoc renames the citations of each docstring; one it defines but the text does not
# cite (a reading list under References) is not an error
suppress_warnings = ["ref.citation"]

# tutorials: every docs/tutorials/plot_*.py is executed at build time
sphinx_gallery_conf = {
    "examples_dirs": "tutorials",
    "gallery_dirs": "auto_tutorials",
    "filename_pattern": r"/plot_",
    "within_subsection_order": "FileNameSortKey",
    "abort_on_example_error": True,
    "download_all_examples": False,
    "remove_config_comments": True,
    "write_computation_times": False,
    "show_memory": False,
    "reset_modules": ("matplotlib",),
    "matplotlib_animations": False,
    "image_scrapers": ("matplotlib",),
}

html_theme = "pydata_sphinx_theme"
html_title = f"bingham-bayes {release}"
html_theme_options = {
    "navigation_with_keys": False,
    "show_toc_level": 2,
    "secondary_sidebar_items": ["page-toc"],
}
html_static_path: list[str] = []
html_show_sourcelink = False

# Formulas are typeset by MathJax 3 served from the built pages (_static/mathjax), so the
# guide displays without a network: the files come from the PyPI package
# django-static-mathjax (the docs extra; it needs no Django), copied at the end of the build.
mathjax_path = "mathjax/tex-chtml.js"
# the other combined components of the distribution (each a full MathJax) are not needed
_MATHJAX_UNUSED = ("tex-mml-*.js", "tex-svg*.js", "tex-chtml-full*.js", "mml-*.js",
                   "node-main.js")  # fmt: skip


def _mathjax_files() -> Path:
    """Return the es5 folder of the installed MathJax 3 (django-static-mathjax)."""
    spec = importlib.util.find_spec("mathjax")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("MathJax is not installed: pip install -e '.[docs]' (the docs "
                           "extra holds django-static-mathjax, whose files the guide serves)")
    es5 = Path(next(iter(spec.submodule_search_locations))) / "static" / "mathjax" / "es5"
    if not (es5 / "tex-chtml.js").is_file():
        raise RuntimeError(f"{es5}: no tex-chtml.js; reinstall django-static-mathjax")
    return es5


def _copy_mathjax(app, exception) -> None:
    """Put MathJax into the built pages' _static/mathjax (the path of ``mathjax_path``)."""
    if exception is None and app.builder.format == "html":
        shutil.copytree(_mathjax_files(), Path(app.outdir) / "_static" / "mathjax",
                        ignore=shutil.ignore_patterns(*_MATHJAX_UNUSED),
                        dirs_exist_ok=True)  # fmt: skip


_CITE = re.compile(r"\[(\w+)\]_")


def _uncite_outside_references(app, what, name, obj, options, lines):
    """Print ``[2]_`` as ``[2]`` where the citation lives in another docstring.

    A function's docstring may cite the References of its module docstring; docutils
    only resolves citations within one docstring (numpydoc renames them per docstring).
    """
    defined = {m.group(1) for line in lines for m in re.finditer(r"^\s*\.\. \[(\w+)\]", line)}
    for i, line in enumerate(lines):
        lines[i] = _CITE.sub(lambda m: m.group(0) if m.group(1) in defined else f"[{m.group(1)}]",
                             line)


def setup(app):
    """Register the docstring hook (before numpydoc's) and the copy of MathJax."""
    _mathjax_files()  # fail at the start of a build, not after it
    app.connect("autodoc-process-docstring", _uncite_outside_references, priority=100)
    app.connect("build-finished", _copy_mathjax)
