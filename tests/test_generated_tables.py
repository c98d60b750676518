"""Every generated block of the READMEs is what its committed JSON generates.

``scripts/tables.py`` holds the registry of blocks; this renders each from its JSON
(no benchmark runs) and compares it with the markdown between its markers.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tables():
    spec = importlib.util.spec_from_file_location("_readme_tables", ROOT / "scripts" / "tables.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # (dataclasses look their module up)
    spec.loader.exec_module(mod)
    return mod


TABLES = _tables()


@pytest.mark.parametrize("block", TABLES.BLOCKS, ids=lambda b: f"{b.markdown}:{b.name}")
def test_block_is_what_its_json_generates(block):
    text = (ROOT / block.markdown).read_text()
    a, b = TABLES._span(text, block)
    assert text[a:b] == block.text(), (
        f"{block.markdown}: the {block.name} block differs from what {block.source} "
        "generates; rerun the measurement, then `python scripts/tables.py`"
    )


@pytest.mark.parametrize(
    "block", [b for b in TABLES.BLOCKS if b.stamped], ids=lambda b: f"{b.markdown}:{b.name}"
)
def test_stamped_block_names_the_commit_that_measured_it(block):
    data = json.loads((ROOT / block.source).read_text())
    commit = TABLES._first(data, "commit")
    assert commit, f"{block.source} does not record the commit that measured it"
    assert f"commit `{commit}`" in block.text()


def test_a_hand_edit_is_detected():
    block = next(b for b in TABLES.BLOCKS if b.name == "calibration")
    text = (ROOT / block.markdown).read_text()
    a, b = TABLES._span(text, block)
    edited = text[:a] + text[a:b].replace("0.9", "0.8", 1) + text[b:]
    assert edited != text
    assert not TABLES.is_stale(block, text)
    assert TABLES.is_stale(block, edited)


def test_missing_markers_are_an_error():
    block = TABLES.Block("no_such_block", "benchmarks/README.md", "x.json", str)
    with pytest.raises(LookupError, match="no_such_block:begin"):
        TABLES._span((ROOT / block.markdown).read_text(), block)
