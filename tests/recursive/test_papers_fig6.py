"""Quick runs of the section 6 reproductions (papers/thesis/fig6_3_6_5.py, fig6_8.py).

Runs Figs. 6.3, 6.4, 6.5 and 6.8 through the shared runner with ``--quick --jobs 1``
and checks the thesis's qualitative claims in the JSON outputs.
"""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # papers/ is not part of the installed package
    sys.path.insert(0, str(ROOT))

from papers.thesis import _runner  # noqa: E402

FIGS = ["6.3", "6.4", "6.5", "6.8"]


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = tmp_path_factory.mktemp("fig6")
    rc = _runner.main([",".join(FIGS), "--output", str(d), "--quick", "--jobs", "1",
                       "--no-progress"])  # fmt: skip
    assert rc == 0
    return d


def _load(out, fig):
    return json.loads((out / f"{_runner.stem(fig)}.json").read_text())


def test_pngs_and_comparison_rows(out):
    for fig in FIGS:
        data = _load(out, fig)
        assert data["quick"] is True and data["comparison"]
        assert (out / data["png"]).stat().st_size > 10_000


def test_claims(out):
    kl63 = _load(out, "6.3")["comparison"][0]["ours"]  # k = 5, 25, 100, 500
    assert kl63[-1] < 1e-4 and kl63[-1] < kl63[0]
    last64 = _load(out, "6.4")["comparison"][0]["ours"]  # L-RTLS, VB, VB(10), Laplace
    assert last64[2] < 1e-8 < last64[0] and last64[1] < last64[0]
    kl65 = _load(out, "6.5")["comparison"][0]["ours"]
    assert kl65[1] < 1e-3 and kl65[-1] < 1e-5
    err = _load(out, "6.8")["comparison"][0]["ours"]  # lambda = 1, 0.999
    assert err[1] < 0.5 * err[0]
