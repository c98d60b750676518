"""Stamp and README block of a benchmark: the commit it measured, the registered writer."""

from __future__ import annotations

import functools
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Paths whose edits do not make the measured code ``-dirty`` (results and their tables).
_NOT_CODE = (":!benchmarks/results", ":!papers/thesis/results", ":!*.md")


@functools.cache
def commit() -> str | None:
    """Return the short commit of the checkout, with ``-dirty`` when tracked code differs.

    Results (``benchmarks/results``, ``papers/thesis/results``) and markdown do not count.

    Read once per process: a benchmark calls it before any work, so that the stamp names
    the code that ran even when the checkout moves on while it runs.
    """

    def git(*args: str) -> str | None:
        try:
            out = subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True,
                                 text=True, timeout=10)  # fmt: skip
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    sha = git("rev-parse", "--short", "HEAD")
    if sha and git("status", "--porcelain", "--untracked-files=no", "--", ".", *_NOT_CODE):
        sha += "-dirty"
    return sha


@functools.cache
def tables():
    """Return ``scripts/tables.py`` (the registry of generated README blocks), loaded once."""
    import importlib.util
    import sys

    spec = importlib.util.spec_from_file_location("_readme_tables", ROOT / "scripts" / "tables.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # (its dataclasses look their module up)
    spec.loader.exec_module(mod)
    return mod


def write_block(*names: str) -> list[str]:
    """Rewrite the README blocks ``names`` from their JSON through ``scripts/tables.py``.

    The registry there renders every generated block (with the stamp of the commit that
    measured it) and ``tests/test_generated_tables.py`` checks them; a benchmark's
    ``--write-readme`` only calls it. Returns the blocks that changed.
    """
    return tables().write(only=names)
