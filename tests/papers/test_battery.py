"""papers/thesis/battery.py (thesis section 7.3): the quick run and Plett's AWTLS."""

import json

import numpy as np
import pytest
from scipy import optimize

from bingham_bayes.distributions.btls import BTLSPosterior
from papers.thesis import battery
from papers.thesis.battery import AWTLS
from tests._fd import second_step


def test_quick_run_writes_png_and_json(tmp_path):
    assert battery.main(["--quick", "--output", str(tmp_path)]) == 0
    png = tmp_path / "fig7_6.png"
    assert png.stat().st_size > 10_000
    record = json.loads((tmp_path / "fig7_6.json").read_text())
    assert record["quick"] is True
    assert [r["n_rows"] for r in record["results"]] == list(battery.QUICK["ns"])
    big = record["results"][-1]["methods"]
    k = battery.PROBS.index(0.95)
    reps = battery.QUICK["reps"]
    # N = 1000: least squares is attenuated toward 4 (not 10) and never covers; the exact
    # B-TLS posterior covers in at least 80% of 40 repetitions (P(fewer) < 1e-3 at 0.95)
    assert big["ls"]["bias"][0] < -4.0
    assert big["ls"]["coverage"][k][0] == 0.0
    assert big["exact"]["coverage"][k][0] >= 0.8
    assert abs(big["exact"]["bias"][0]) < 1.0
    # equal noise variances: AWTLS is TLS with the profile curvature, on every data set
    for res in record["results"]:
        m = res["methods"]
        assert m["awtls"]["coverage"] == m["profile"]["coverage"]
        np.testing.assert_allclose(m["awtls"]["mean_width"], m["profile"]["mean_width"], rtol=1e-8)
    names = [r["quantity"].split(" ")[0] for r in record["comparison"]]
    assert names == ["ls", "awtls", "profile", "eiv", "laplace", "vb", "exact", "awtls:", "exact:"]
    assert record["setup"]["noise_var"] == 0.5 and reps == 40


def _data(rng, n=200):
    return battery.model(n).simulate([battery.THETA], rng)


def test_awtls_with_equal_variances_is_tls_with_the_profile_curvature():
    D = _data(np.random.default_rng(0))
    q, v = AWTLS().update(D[:, 0], D[:, 1], 0.5, 0.5).estimate()
    post = BTLSPosterior.from_data(D, 0.5)
    assert q == pytest.approx(post.map()[0], rel=1e-10)
    assert v == pytest.approx(post.laplace(jacobian=False).cov[0, 0], rel=1e-10)
    # recursive, one row at a time: the same sums, the same estimate
    a = AWTLS()
    for x, y in D:
        a.update(x, y, 0.5, 0.5)
    assert a.estimate() == pytest.approx((q, v), rel=1e-12)


def test_awtls_with_proportional_variances_is_weighted_tls():
    """sigma_y,i = sigma_x,i / K on every row: the AWTLS cost is the WTLS cost exactly;
    the variance is 2 / J''(Q) with J'' by finite differences of the WTLS cost."""
    rng = np.random.default_rng(1)
    D = _data(rng)
    vx = rng.uniform(0.1, 1.0, len(D))
    vy = 4.0 * vx  # K = sqrt(vx / vy) = 0.5
    q, v = AWTLS(k=0.5).update(D[:, 0], D[:, 1], vx, vy).estimate()

    def wtls(Q):
        return np.sum((D[:, 1] - Q * D[:, 0]) ** 2 / (vy + Q**2 * vx))

    ref = optimize.minimize_scalar(wtls, bracket=(5.0, 15.0), tol=1e-12).x
    h = float(second_step(ref))  # step from the error model (tests/_fd.py)
    hess = (wtls(ref + h) - 2 * wtls(ref) + wtls(ref - h)) / h**2
    assert q == pytest.approx(ref, rel=1e-8)
    assert v == pytest.approx(2.0 / hess, rel=1e-5)
    # a cost with a finite-difference second derivative: the Hessian formula
    a = AWTLS(k=0.5).update(D[:, 0], D[:, 1], vx, vy)
    r = 0.5 * q
    hr = float(second_step(r))
    jpp = (a.cost(r + hr) - 2 * a.cost(r) + a.cost(r - hr)) / hr**2
    assert 2.0 / (0.25 * jpp) == pytest.approx(v, rel=1e-5)


def test_awtls_forgetting_and_errors():
    D = _data(np.random.default_rng(2), n=50)
    a = AWTLS(forgetting=0.9).update(D[:, 0], D[:, 1], 0.5, 0.5)
    b = AWTLS(forgetting=0.9)
    for x, y in D:
        b.update(x, y, 0.5, 0.5)
    np.testing.assert_allclose(a.c, b.c, rtol=1e-12)
    with pytest.raises(ValueError, match="forgetting"):
        AWTLS(forgetting=0.0)
    with pytest.raises(ValueError, match="k"):
        AWTLS(k=-1.0)
    with pytest.raises(ValueError, match="var_x"):
        AWTLS().update([1.0], [1.0], 0.0, 1.0)
    with pytest.raises(ValueError, match="no rows"):
        AWTLS().estimate()
