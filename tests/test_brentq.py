"""bingham_bayes._brentq: the same evaluation points and root as scipy.optimize.brentq.

The port replaces scipy's compiled Brent method on the command line's path (a start-up
cost); it is only correct if it is the same arithmetic. Every case records the points
at which each implementation evaluates the function and asserts that the sequences and
the returned root are identical floats (no tolerance), over smooth, flat, steep,
discontinuous and piecewise functions, brackets in either order and several tolerances,
and the profile function of the short-record intervals on a real record.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize

from bingham_bayes._brentq import brentq


def _both(f, a, b, **kw):
    """Run both implementations; return (points_scipy, root_scipy, points_ours, root_ours)."""
    seen_s, seen_o = [], []

    def fs(x):
        seen_s.append(x)
        return f(x)

    def fo(x):
        seen_o.append(x)
        return f(x)

    def run(solver, g):
        try:
            return solver(g, a, b, **kw)
        except RuntimeError as exc:  # not converged within maxiter: both must say so
            return type(exc)

    rs = run(optimize.brentq, fs)
    ro = run(brentq, fo)
    return seen_s, rs, seen_o, ro


FUNCS = [
    ("quadratic", lambda x: x * x - 2.0, 0.0, 2.0),
    ("cubic", lambda x: x**3 - 2 * x - 5, 2.0, 3.0),
    ("cos", lambda x: math.cos(x) - x, 0.0, 1.0),
    ("exp", lambda x: math.exp(x) - 1e3, 0.0, 10.0),
    ("steep", lambda x: math.tanh(50 * (x - 0.3)), -1.0, 1.0),
    ("flat", lambda x: (x - 0.7) ** 9, 0.0, 1.0),
    ("step", lambda x: -1.0 if x < 0.123456 else 1.0, -1.0, 1.0),
    ("kink", lambda x: abs(x - 0.2) - 0.1, 0.15, 1.0),
    ("log", lambda x: math.log(x) + 3.0, 1e-6, 1.0),
    ("tiny", lambda x: 1e-300 * (x - 1e-3), -1.0, 1.0),
    ("root_at_end", lambda x: x - 1.0, 0.0, 1.0),
    ("root_at_start", lambda x: x, 0.0, 1.0),
]


@pytest.mark.parametrize(("name", "f", "a", "b"), FUNCS, ids=[c[0] for c in FUNCS])
@pytest.mark.parametrize("xtol", [2e-12, 1e-6, 1e-3, 5e-324])
@pytest.mark.parametrize("flip", [False, True])
def test_same_points_and_root_as_scipy(name, f, a, b, xtol, flip):
    if flip:
        a, b = b, a
    ps, rs, po, ro = _both(f, a, b, xtol=xtol)
    assert po == ps
    assert ro == rs
    if isinstance(rs, float):
        assert math.copysign(1.0, ro) == math.copysign(1.0, rs)


def test_random_polynomials_bit_identical():
    rng = np.random.default_rng(7)
    n_cases = 0
    for _ in range(300):
        coef = rng.standard_normal(rng.integers(2, 7)).tolist()

        def f(x, c=coef):
            return float(np.polyval(c, x))

        a, b = sorted(rng.uniform(-3, 3, 2).tolist())
        if f(a) * f(b) >= 0:
            continue
        n_cases += 1
        xtol = float(10.0 ** rng.uniform(-14, -2))
        ps, rs, po, ro = _both(f, a, b, xtol=xtol, rtol=float(rng.choice([8.9e-16, 1e-9])))
        assert po == ps and ro == rs
    assert n_cases > 100  # the loop tested something


def test_profile_function_on_a_record_bit_identical():
    """The function the short-record intervals solve (a generalized eigenvalue), real data."""
    from bingham_bayes import pmlsm
    from bingham_bayes.pmlsm import profile

    p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    u = pmlsm.prgs(600, T_s=T_s, T_u=17.24e-3, rng=0)
    rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    res = pmlsm.identify(rec, backend="numpy", record_every=0, checks=False)
    est, la = res.estimator, res.lag_aware
    R, S, th = -2.0 * est._eq2.Omega, res.Sigma_2, la.theta_2
    q0 = profile._lam_min(R, S)
    for a in range(4):
        sd = abs(th[a]) * 0.05 + 1e-12
        bound = 6.6 * sd * sd

        def f(x, a=a, bound=bound):
            return profile._profile(R, S, a, x) - q0 - bound

        lo, hi = th[a], th[a] + sd
        while f(hi) <= 0 and hi - th[a] < 1e3 * (abs(th[a]) + sd):
            lo, hi = hi, th[a] + 2 * (hi - th[a])
        if f(hi) <= 0:
            continue
        ps, rs, po, ro = _both(f, lo, hi, xtol=1e-6 * sd)
        assert po == ps and ro == rs


def test_errors_as_scipy():
    with pytest.raises(ValueError, match="different signs"):
        brentq(lambda x: x * x + 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="NaN"):
        brentq(lambda x: math.nan, -1.0, 1.0)
    with pytest.raises(ValueError, match="xtol"):
        brentq(lambda x: x, -1.0, 1.0, xtol=0.0)
    with pytest.raises(ValueError, match="rtol"):
        brentq(lambda x: x, -1.0, 1.0, rtol=1e-17)
    with pytest.raises(RuntimeError, match="converge"):
        brentq(lambda x: (x - 0.3) ** 9, 0.0, 1.0, maxiter=2)
    with pytest.raises(RuntimeError, match="converge"):
        optimize.brentq(lambda x: (x - 0.3) ** 9, 0.0, 1.0, maxiter=2)
