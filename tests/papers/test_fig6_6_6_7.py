"""papers/thesis/fig6_6_6_7.py (Figs. 6.6, 6.7) runs with quick=True and a serial map.

Checks the thesis's robust qualitative claim (the fused surrogate of eq. 6.6 converges
to the ideal surrogate q(theta | mu*): the KL and the relative errors of mean and
variance fall over k) and the independent cross-checks recorded in the output.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # papers/ is not part of the installed package
    sys.path.insert(0, str(ROOT))

from papers.thesis import _runner, fig6_6_6_7  # noqa: E402
from tests._fd import second_step  # noqa: E402


def serial_map(fn, items, desc=None):
    return [fn(x) for x in items]


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig66")
    data = fig6_6_6_7.run(out, quick=True, map_fn=serial_map)
    _runner.write_json(out / "fig6_6-6_7.json", data)  # the runner's JSON step
    return out, json.loads((out / "fig6_6-6_7.json").read_text())


def test_pngs_json_and_rows(result):
    out, d = result
    assert fig6_6_6_7.FIGURES == {"6.6-6.7": fig6_6_6_7.run}
    assert d["settings"]["reps"] == fig6_6_6_7.REPS_QUICK
    assert d["png"] == ["fig6_6.png", "fig6_7.png"]
    for name in d["png"]:
        assert (out / name).stat().st_size > 10_000
    assert len(d["comparison"]) == 7
    for row in d["comparison"]:
        assert set(row) == {"quantity", "thesis", "ours", "note"}


def test_fused_surrogate_converges(result):
    _, d = result
    fused = fig6_6_6_7.NAMES[0]
    kl = d["stats"]["kl"][fused]["mean"]  # k = 5, 25, 100, 500
    assert kl[-1] < 0.2 * kl[0]
    trend = d["trend_k5_10_vs_k450_500"]  # means over k = 5..10 and 450..500
    for key in ("kl", "rel_mean", "rel_var"):
        first, last = trend[key][fused]
        assert last < 0.2 * first, key
    for key in ("rel_mean", "rel_var"):  # the errors of Fig. 6.7 decrease along K_CHECK
        m = d["stats"][key][fused]["mean"]
        assert m[-1] < m[1] < m[0], key
    # exact posterior by quadrature: both surrogates get closer to it
    quad = d["quadrature"]["kl_q_p"]
    for name in (fused, "ideal"):
        assert quad[name][-1] < 0.2 * quad[name][0]
        assert all(0 < v < 1 for v in quad[name])


def test_independent_checks(result):
    _, d = result
    c = d["cross_checks"]
    assert c["mu_star_vs_brent_in_sd"] < 1e-4  # Brent's tolerance is ~sqrt(eps)
    assert c["f_vs_log_kernel"] < 1e-10
    assert c["log_z_grid_vs_quad"] < 1e-8
    assert d["window_x4_dev_max"] < 1e-8  # truncating the improper posterior is harmless
    lo, hi = c["k5_exact_var_window_50_vs_1000_sd"]  # ... but not at k = 5 (this run)
    assert hi > 1.5 * lo
    checks = d["comparison"][-1]["ours"]
    assert checks[3] < 1e-10 and checks[4] < 1e-8  # fuse vs closed form, f'' vs trajectory
    assert checks[5] < 1e-10  # no angle-grid point beats mu*: it is the global maximum
    assert d["exact_mode_grid_vs_mu_star_in_sd"] < 1e-2
    assert max(d["tail_log_level_max"]) < -10  # the improper tail is far below the peak


def test_joint_map_against_brute_force():
    rng = np.random.default_rng(3)
    D1, D2 = fig6_6_6_7.simulate(rng)
    Om1, Om2 = fig6_6_6_7.omegas(D1[:30]), fig6_6_6_7.omegas(D2[:30])
    mu, var, gap = fig6_6_6_7.joint_map(Om1, Om2)
    assert gap <= 1e-12
    x = np.linspace(1.0, 2.6, 200001)
    for k in (4, 29):
        F = fig6_6_6_7.joint(x, Om1[k], Om2[k])[0]
        assert mu[k] == pytest.approx(x[np.argmax(F)], abs=2e-5)
        # Laplace variance = -1 / F'' by central differences of F
        # step from the error model (tests/_fd.py): scale = the Laplace sd
        ratio = abs(float(fig6_6_6_7.joint(mu[k], Om1[k], Om2[k])[0]))
        h = float(second_step(np.sqrt(var[k]), ratio))
        f = [float(fig6_6_6_7.joint(mu[k] + s * h, Om1[k], Om2[k])[0]) for s in (-1, 0, 1)]
        assert -1.0 / ((f[0] - 2 * f[1] + f[2]) / h**2) == pytest.approx(var[k], rel=1e-5)
