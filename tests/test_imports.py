"""Imports: light (no heavy dependency loaded) and layered (every runtime import points down).

torch, numba, arviz and matplotlib take seconds and hundreds of MB to import; each is
imported inside the functions that use it. Every case runs in a fresh interpreter (the
test process itself has imported them all) and reports the heavy modules it loaded.

A case is ``(kind, target, argv)``: ``"import"`` imports the module ``target``;
``"run"`` runs ``python -m target *argv`` (as ``runpy`` does, ``SystemExit`` included).

The layers (``LAYERS``, README.md's architecture table) are checked on the source: every
import that runs (at module level or inside a function; not under ``if TYPE_CHECKING:``)
points to the same layer or below, and the runtime imports have no cycle.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

HEAVY = ("torch", "numba", "arviz", "matplotlib")

CASES = [
    pytest.param("import", "bingham_bayes", (), id="import bingham_bayes"),
    pytest.param("import", "samplers", (), id="import samplers"),
    pytest.param("import", "bingham_bayes.pmlsm", (), id="import bingham_bayes.pmlsm"),
    pytest.param("run", "bingham_bayes", ("--help",), id="python -m bingham_bayes --help"),
]

# Runs the case, then (at exit, after any SystemExit) prints the heavy modules loaded as
# the last line of stdout.
_DRIVER = textwrap.dedent(
    """
    import atexit, json, runpy, sys

    kind, target, argv, heavy = json.loads(sys.argv[1])

    def report():
        loaded = sorted(m for m in heavy if m in sys.modules)
        sys.stdout.write("\\n" + json.dumps(loaded) + "\\n")
        sys.stdout.flush()

    atexit.register(report)
    if kind == "import":
        __import__(target)
    else:
        sys.argv = [target, *argv]
        runpy.run_module(target, run_name="__main__", alter_sys=True)
    """
)


def heavy_modules_loaded(kind: str, target: str, argv=(), *, cwd=None) -> list[str]:
    """Heavy modules in ``sys.modules`` after running one case in a fresh interpreter."""
    spec = json.dumps([kind, target, list(argv), list(HEAVY)])
    proc = subprocess.run(
        [sys.executable, "-c", _DRIVER, spec],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(("kind", "target", "argv"), CASES)
def test_no_heavy_import(kind, target, argv, tmp_path):
    assert heavy_modules_loaded(kind, target, argv, cwd=tmp_path) == []


def test_driver_sees_a_heavy_import(tmp_path):
    """The check itself: a module that needs torch is reported (no vacuous pass)."""
    assert heavy_modules_loaded("import", "torch", cwd=tmp_path) == ["torch"]


def test_lazy_torch_paths_still_work():
    """The functions that import torch on first use run in a fresh interpreter."""
    code = (
        "import bingham_bayes as bb, sys; "
        "assert 'torch' not in sys.modules; "
        "w = bb.faddeeva.wofz_weideman([1j]); "
        "assert 'torch' in sys.modules; "
        "print(complex(w[0]))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    # w(i) = e erfc(1), independently
    import math

    assert complex(proc.stdout.strip()) == pytest.approx(math.e * math.erfc(1.0), rel=1e-13)


def test_papers_runs_from_any_directory(tmp_path):
    """``papers`` is installed with the package: ``python -m papers.thesis`` runs outside
    the repository root and writes its output relative to the working directory."""
    listed = subprocess.run([sys.executable, "-m", "papers.thesis", "list"], cwd=tmp_path,
                            capture_output=True, text=True, timeout=300)
    assert listed.returncode == 0, listed.stderr
    assert "5.1" in listed.stdout.split()
    run = subprocess.run(
        [sys.executable, "-m", "papers.thesis", "5.1", "--quick", "--jobs", "1",
         "--no-progress", "--output", "out"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300,
    )
    assert run.returncode == 0, run.stderr
    data = json.loads((tmp_path / "out" / "fig5_1.json").read_text())
    assert data["figure"] == "5.1" and data["quick"] is True
    assert (tmp_path / "out" / data["png"]).stat().st_size > 10_000


# ---------------------------------------------------------------------- layers
# The layers of README.md ("Architecture"), bottom to top: a module may import, at run
# time (lazily inside a function too), only modules of its own layer or below, and the
# runtime imports have no cycle. An import under ``if TYPE_CHECKING:`` does not count.
# A pattern matches a module and its submodules; the longest match places a module.
LAYERS = (
    ("helpers", ("bingham_bayes._version", "bingham_bayes._validate", "bingham_bayes._linalg",
                 "bingham_bayes._callable_module", "bingham_bayes._atomic",
                 "bingham_bayes._startup", "bingham_bayes._lazy", "bingham_bayes.plotting",
                 "bingham_bayes._brentq")),
    ("special functions", ("bingham_bayes.special",)),
    ("batch solvers and the simulator", ("bingham_bayes.tls", "bingham_bayes.simulate")),
    ("distributions", ("bingham_bayes.distributions",)),
    ("approximations", ("bingham_bayes.approx",)),
    ("streaming estimators", ("bingham_bayes.recursive",)),
    ("motor", ("bingham_bayes.pmlsm",)),
    ("command line", ("bingham_bayes.cli", "bingham_bayes._cli_*", "bingham_bayes.__main__")),
    ("package", ("bingham_bayes",)),  # the package's __init__: the public names
)  # fmt: skip

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _module_files(package: str) -> dict[str, object]:
    out = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _is_type_checking(test) -> bool:
    import ast

    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def runtime_imports(module: str, path, known) -> list[tuple[str, int]]:
    """``(imported module, line)`` of every import in ``path`` that runs, lazy ones too.

    ``from X import name`` imports ``X.name`` where that is a module, else ``X``; the
    parent packages Python initialises on the way are not counted.
    """
    import ast

    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: list[tuple[str, int]] = []

    def resolve(name: str) -> str:
        while name not in known and "." in name:
            name = name.rpartition(".")[0]
        return name

    def visit(node) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child.test):
                for stmt in child.orelse:
                    visit_stmt(stmt)
                continue
            visit_stmt(child)

    def visit_stmt(child) -> None:
        if isinstance(child, ast.Import):
            found.extend((resolve(a.name), child.lineno) for a in child.names)
        elif isinstance(child, ast.ImportFrom):
            if child.level:
                base = package.split(".")[: len(package.split(".")) - child.level + 1]
                base = ".".join(base + ([child.module] if child.module else []))
            else:
                base = child.module
            for a in child.names:
                sub = f"{base}.{a.name}"
                found.append((sub if sub in known else resolve(base), child.lineno))
        visit(child)

    visit(tree)
    return found


def _layer(module: str) -> int:
    from fnmatch import fnmatchcase

    best = None
    for k, (_, patterns) in enumerate(LAYERS):
        for pat in patterns:
            if fnmatchcase(module, pat) or fnmatchcase(module, pat + ".*"):
                if best is None or len(pat) > best[0]:
                    best = (len(pat), k)
    if best is None or (module != "bingham_bayes" and LAYERS[best[1]][0] == "package"):
        raise AssertionError(f"{module} is in no layer: add it to LAYERS in "
                             "tests/test_imports.py and to README.md's architecture table")
    return best[1]


def import_graph(package: str = "bingham_bayes") -> dict[str, list[tuple[str, int]]]:
    """Runtime imports between the modules of ``package``: module -> [(module, line)]."""
    files = _module_files(package)
    graph = {}
    for module, path in files.items():
        deps = runtime_imports(module, path, files)
        graph[module] = [(d, line) for d, line in deps if d in files and d != module]
    return graph


def find_cycle(graph: dict[str, list[tuple[str, int]]]) -> list[str] | None:
    """One cycle of the graph as ``[a, b, ..., a]``, or ``None``."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def dfs(node: str):
        state[node] = 1
        stack.append(node)
        for dep, _ in graph.get(node, ()):
            if state.get(dep) == 1:
                return stack[stack.index(dep):] + [dep]
            if dep not in state:
                cycle = dfs(dep)
                if cycle:
                    return cycle
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            cycle = dfs(node)
            if cycle:
                return cycle
    return None


def upward_imports(graph) -> list[str]:
    """Every import of a module from a higher layer, as 'a (layer) -> b (layer), line'."""
    out = []
    for module, deps in sorted(graph.items()):
        here = _layer(module)
        for dep, line in deps:
            there = _layer(dep)
            if there > here:
                out.append(f"{module} ({LAYERS[here][0]}) imports {dep} ({LAYERS[there][0]}) "
                           f"at line {line}")
    return out


def test_every_module_has_a_layer():
    for module in import_graph():
        _layer(module)


def test_runtime_imports_have_no_cycle():
    cycle = find_cycle(import_graph())
    assert cycle is None, " -> ".join(cycle)


def test_runtime_imports_point_down():
    assert upward_imports(import_graph()) == []


def test_samplers_know_nothing_of_bingham_bayes():
    files = _module_files("samplers")
    known = {**files, **_module_files("bingham_bayes")}
    bad = [f"{m} imports {d} at line {line}" for m, path in files.items()
           for d, line in runtime_imports(m, path, known) if d.split(".")[0] == "bingham_bayes"]
    assert bad == []


def test_the_layer_check_sees_cycles_and_upward_imports(tmp_path):
    """The checks themselves: a lazy upward import and a cycle are found, a
    TYPE_CHECKING import is not (no vacuous pass)."""
    pkg = tmp_path / "bingham_bayes"
    (pkg / "distributions").mkdir(parents=True)
    (pkg / "approx").mkdir()
    for init in (pkg, pkg / "distributions", pkg / "approx"):
        (init / "__init__.py").write_text("")
    (pkg / "distributions" / "a.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from ..approx import c\n"
        "def f():\n    from ..approx.b import g\n    return g\n"
    )
    (pkg / "approx" / "b.py").write_text("from ..distributions import a\ng = 1\n")
    (pkg / "approx" / "c.py").write_text("x = 1\n")
    files = {}
    for path in sorted(pkg.rglob("*.py")):
        parts = list(path.relative_to(tmp_path).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        files[".".join(parts)] = path
    graph = {m: [(d, n) for d, n in runtime_imports(m, p, files) if d in files and d != m]
             for m, p in files.items()}  # fmt: skip
    assert graph["bingham_bayes.distributions.a"] == [("bingham_bayes.approx.b", 5)]
    assert find_cycle(graph) in (
        ["bingham_bayes.approx.b", "bingham_bayes.distributions.a", "bingham_bayes.approx.b"],
        ["bingham_bayes.distributions.a", "bingham_bayes.approx.b",
         "bingham_bayes.distributions.a"],
    )  # fmt: skip
    assert upward_imports(graph) == [
        "bingham_bayes.distributions.a (distributions) imports bingham_bayes.approx.b "
        "(approximations) at line 5"
    ]


@pytest.mark.parametrize("target", ["bingham_bayes", "bingham_bayes.pmlsm", "bingham_bayes.cli"])
def test_package_namespace_is_lazy(target, tmp_path):
    """``import bingham_bayes`` (and the command line's module) loads no scipy: the public
    names resolve on first use (PEP 562), so the command line starts quickly."""
    assert heavy_modules_loaded("import", target, cwd=tmp_path) == []
    spec = json.dumps(["import", target, [], ["scipy"]])
    proc = subprocess.run([sys.executable, "-c", _DRIVER, spec], capture_output=True,
                          text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == []


def test_lazy_names_resolve_to_their_homes():
    """Every public name of the lazy namespaces is the object of its defining module."""
    code = textwrap.dedent(
        """
        import importlib
        import bingham_bayes as bb
        for pkg in ("bingham_bayes", "bingham_bayes.pmlsm", "bingham_bayes.distributions",
                    "bingham_bayes.recursive"):
            mod = importlib.import_module(pkg)
            for name in mod.__all__:
                assert getattr(mod, name) is not None, (pkg, name)
                assert name in dir(mod), (pkg, name)
        import bingham_bayes.faddeeva as f
        assert f is bb.faddeeva and f is importlib.import_module("bingham_bayes.special.faddeeva")
        assert bb.Bingham is importlib.import_module("bingham_bayes.distributions.bingham").Bingham
        try:
            bb.no_such_name
        except AttributeError:
            print("ok")
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"
