"""The streaming interface shared by every estimator in ``bingham_bayes.recursive``.

One registry of ``(name, factory, data)`` cases runs every algorithm through the same
checks: block == loop (bit-identical), exact save/restore, bad samples rejected with the
state bit-identical, bad forgetting factors, restores into the wrong class or dimension.
"""

import numpy as np
import pytest
from _recursive_data import SIGMA_615, jump_data, tls_data

from bingham_bayes.recursive import (
    BRGTLS,
    IILRTLS,
    LRTLS,
    RGTLS,
    RLS,
    RTLS,
    VBRTLS,
    RecursiveEstimator,
)


def _spd(m, seed=3):
    A = np.random.default_rng(seed).normal(size=(m + 1, m + 1))
    return A @ A.T / (m + 1) + 0.3 * np.eye(m + 1)


# name -> (factory(m, **options), dimensions to test)
CASES = {
    "RLS": (lambda m, **kw: RLS(m, noise_var=0.5, **kw), (1, 3)),
    "RTLS": (lambda m, **kw: RTLS(m, **kw), (1, 3)),
    "RGTLS": (lambda m, **kw: RGTLS(_spd(m), **kw), (1, 3)),
    "BRGTLS": (lambda m, **kw: BRGTLS(_spd(m), prior=-0.5 * np.eye(m + 1), **kw), (1, 3)),
    "IILRTLS": (lambda m, **kw: IILRTLS(m, noise_var=0.5, **kw), (1, 3)),
    "LRTLS": (lambda m, **kw: LRTLS(np.ones(m), 10.0 * np.eye(m), noise_var=0.5, **kw), (1, 3)),
    "VBRTLS": (
        lambda m, **kw: VBRTLS(np.ones(m), 10.0 * np.eye(m), noise_var=0.5, **kw),
        (1, 2),
    ),
}
PARAMS = [(name, m) for name, (_, dims) in CASES.items() for m in dims]


def _make(name, m, **kw):
    return CASES[name][0](m, **kw)


def _data(m, n=300, seed=0, name=None):
    if name == "VBRTLS" and m > 1:
        n = min(n, 12)  # cubature + autograd: ~10 ms per trial
    if m == 3:
        return jump_data(n // 2, n - n // 2, seed=seed)
    return tls_data(n, theta=np.linspace(1.0, 2.0, m), noise_var=0.3, seed=seed)


def _assert_same_state(a, b):
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], np.ndarray):
            assert np.array_equal(a[k], b[k]), k
        else:
            assert type(a[k]) is type(b[k]) and a[k] == b[k] or (a[k] != a[k] and b[k] != b[k]), k


@pytest.mark.parametrize(("name", "m"), PARAMS)
@pytest.mark.parametrize("forgetting", [1.0, 0.98])
def test_block_equals_loop_bit_identical(name, m, forgetting):
    D = _data(m, name=name)
    a = _make(name, m, forgetting=forgetting).update_many(D)
    b = _make(name, m, forgetting=forgetting)
    for d in D:
        b.update(d)
    _assert_same_state(a.state_dict(), b.state_dict())
    assert a.n_samples == len(D)
    assert a.estimate.shape == (m,)


@pytest.mark.parametrize(("name", "m"), PARAMS)
@pytest.mark.parametrize("forgetting", [1.0, 0.97])
def test_save_restore_continues_bit_identically(name, m, forgetting):
    D = _data(m, n=160, seed=1, name=name)
    ref = _make(name, m, forgetting=forgetting).update_many(D)
    a = _make(name, m, forgetting=forgetting).update_many(D[: len(D) // 2])
    state = a.state_dict()
    for k, v in state.items():  # plain types only
        assert isinstance(v, (np.ndarray, float, int, bool, str)), (k, type(v))
    b = type(a).from_state_dict(state)
    a.update_many(D[len(D) // 2 :])
    b.update_many(D[len(D) // 2 :])
    _assert_same_state(ref.state_dict(), a.state_dict())
    _assert_same_state(ref.state_dict(), b.state_dict())
    assert np.array_equal(ref.estimate, b.estimate)
    if ref.posterior is not None:
        assert np.array_equal(ref.posterior.cov, b.posterior.cov)
    # the state dict owns its arrays: mutating it does not touch the estimator
    for v in state.values():
        if isinstance(v, np.ndarray):
            v[...] = np.nan
    assert np.isfinite(b.estimate).all()


@pytest.mark.parametrize(("name", "m"), PARAMS)
def test_restore_through_npz(name, m, tmp_path):
    D = _data(m, n=200, seed=2, name=name)
    a = _make(name, m, forgetting=0.99).update_many(D[: len(D) // 2])
    np.savez(tmp_path / "s.npz", **a.state_dict())
    with np.load(tmp_path / "s.npz") as f:
        b = type(a).from_state_dict(dict(f))
    a.update_many(D[len(D) // 2 :])
    b.update_many(D[len(D) // 2 :])
    _assert_same_state(a.state_dict(), b.state_dict())


@pytest.mark.parametrize(("name", "m"), PARAMS)
def test_bad_sample_rejected_state_bit_identical(name, m):
    D = _data(m, n=50, seed=4, name=name)
    est = _make(name, m, forgetting=0.99).update_many(D)
    before = est.state_dict()
    d = D[0].copy()
    bad = {
        "short": d[:-1],
        "long": np.append(d, 1.0),
        "nan": np.where(np.arange(m + 1) == m, np.nan, d),
        "inf": np.where(np.arange(m + 1) == 0, -np.inf, d),
        "matrix": D[:2],
        "text": ["a"] * (m + 1),
    }
    for sample in bad.values():
        with pytest.raises(ValueError, match="`d`"):
            est.update(sample)
        _assert_same_state(before, est.state_dict())


@pytest.mark.parametrize(("name", "m"), PARAMS)
def test_bad_block_absorbs_nothing(name, m):
    D = _data(m, n=60, seed=5, name=name)
    est = _make(name, m).update_many(D[: len(D) // 2])
    before = est.state_dict()
    block = D[len(D) // 2 :].copy()
    block[-1, 0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        est.update_many(block)
    _assert_same_state(before, est.state_dict())
    with pytest.raises(ValueError, match="shape"):
        est.update_many(D[30:, :-1])
    _assert_same_state(before, est.state_dict())


@pytest.mark.parametrize(("name", "m"), PARAMS)
def test_forgetting_outside_unit_interval_raises(name, m):
    for lam in [0.0, -0.5, 1.0 + 1e-12, 2.0, np.nan, np.inf]:
        with pytest.raises(ValueError, match="forgetting"):
            _make(name, m, forgetting=lam)
    assert _make(name, m, forgetting=1e-3).forgetting == 1e-3


@pytest.mark.parametrize(("name", "m"), PARAMS)
def test_restore_into_other_algorithm_raises(name, m):
    state = _make(name, m).state_dict()
    for other in CASES:
        cls = type(_make(other, 1))
        if other == name:
            continue
        with pytest.raises(ValueError, match="state of"):
            cls.from_state_dict(state)


@pytest.mark.parametrize(("name", "m"), PARAMS)
def test_restore_with_wrong_dimension_or_entries_raises(name, m):
    est = _make(name, m)
    cls = type(est)
    state = est.state_dict()
    wrong = dict(state, dim=m + 1)
    with pytest.raises(ValueError, match="shape"):
        cls.from_state_dict(wrong)
    missing = {k: v for k, v in state.items() if k != "forgetting"}
    with pytest.raises(ValueError, match="missing"):
        cls.from_state_dict(missing)
    with pytest.raises(ValueError, match="unexpected"):
        cls.from_state_dict(dict(state, extra=1.0))
    with pytest.raises(ValueError, match="format"):
        cls.from_state_dict(dict(state, format=99))
    with pytest.raises(ValueError, match="mapping"):
        cls.from_state_dict([1, 2])


def test_restore_from_other_dimension_state_raises():
    # an m = 3 RTLS state relabelled as m = 1: the arrays do not fit
    s3 = RTLS(3).update_many(jump_data(20, 0)).state_dict()
    with pytest.raises(ValueError, match="shape"):
        RTLS.from_state_dict(dict(s3, dim=1))
    s_bad = dict(RGTLS(SIGMA_615).state_dict(), Sigma=np.eye(3))
    with pytest.raises(ValueError, match="shape"):
        RGTLS.from_state_dict(s_bad)


def test_every_public_estimator_is_registered():
    import bingham_bayes.recursive as rec

    classes = {
        getattr(rec, n).algorithm
        for n in rec.__all__
        if isinstance(getattr(rec, n), type)
        and issubclass(getattr(rec, n), RecursiveEstimator)
        and getattr(rec, n) is not RecursiveEstimator
    }
    assert classes == set(CASES)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: RLS(0), "`m`"),
        (lambda: RLS(2, theta0=[1.0]), "theta0"),
        (lambda: RLS(2, P0=-1.0), "P0"),
        (lambda: RLS(2, P0=np.diag([1.0, -1.0])), "P0"),
        (lambda: RLS(2, noise_var=0.0), "noise_var"),
        (lambda: RTLS(2, forget_prior=1), "forget_prior"),
        (lambda: RGTLS(np.diag([1.0, -1.0])), "Sigma"),
        (lambda: RGTLS(np.diag([1.0, 0.0])), "Sigma"),  # exact output: t'St = 0 for theta = 0
        (lambda: BRGTLS(np.eye(3), prior=np.eye(3)), "prior"),
        (lambda: BRGTLS(np.eye(3), prior=-np.eye(2)), "prior"),
        (lambda: BRGTLS(np.eye(3), prior=-np.diag([1.0, 1.0, 0.0])), "prior"),
        (lambda: IILRTLS(2, noise_var=-1.0), "noise_var"),
        (lambda: IILRTLS(2, noise_var=1.0, shift=0.0), "shift"),
        (lambda: IILRTLS(2, noise_var=1.0, prior=np.eye(2)), "prior"),
        (lambda: LRTLS([0.0], [[-1.0]], noise_var=1.0), "cov"),
        (lambda: LRTLS([0.0], [[1.0]], noise_var=1.0, iota=1.0), "iota"),
        (lambda: LRTLS([0.0], [[1.0]], noise_var=1.0, i_max=0), "i_max"),
        (lambda: LRTLS([0.0], [[1.0]], noise_var=1.0, damping0=1e-12), "damping0"),
        (lambda: LRTLS([0.0], [[1.0]], noise_var=1.0, damping_bounds=(1.0, 0.1)), "damping"),
        (lambda: VBRTLS([0.0, 1.0], [1.0, 1.0], noise_var=1.0), "cov"),
        (lambda: VBRTLS(0.0, 0.0, noise_var=1.0), "cov"),
        (lambda: VBRTLS(np.zeros(5), np.eye(5), noise_var=1.0), "m <= 4"),
    ],
)
def test_bad_options_raise(make, match):
    with pytest.raises((ValueError, TypeError), match=match):
        make()


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("bad", ["0.9x", None, "0.9", True, 0.9 + 0j, [0.9]])
def test_forgetting_of_the_wrong_type_is_named(name, bad):
    with pytest.raises(TypeError, match="`forgetting` must be a real number"):
        _make(name, 1, forgetting=bad)


@pytest.mark.parametrize(
    ("make", "exc", "match"),
    [
        (lambda: RLS(True), TypeError, "`m` must be an int; got bool"),
        (lambda: RLS(2.0), TypeError, "`m` must be an int"),
        (lambda: RLS("2"), TypeError, "`m` must be an int"),
        (lambda: RTLS(True), TypeError, "`m` must be an int"),
        (lambda: IILRTLS(True, noise_var=1.0), TypeError, "`m` must be an int"),
        (lambda: RLS(-7), ValueError, "`m` must be at least 1; got -7"),
        (lambda: RLS(2, noise_var=np.ones(2)), TypeError, "`noise_var` must be a real number"),
        (lambda: RLS(2, noise_var="0.1"), TypeError, "`noise_var` must be a real number"),
        (lambda: IILRTLS(2, noise_var=[1.0]), TypeError, "`noise_var`"),
        (lambda: LRTLS([0.0], [[1.0]], noise_var=1 + 1j), TypeError, "`noise_var`"),
        (lambda: IILRTLS(2, noise_var=1.0, shift="10"), TypeError, "`shift`"),
        (lambda: LRTLS([0.0], [[1.0]], noise_var=1.0, iota="2"), TypeError, "`iota`"),
        (lambda: LRTLS([0.0], [[1.0]], noise_var=1.0, i_max=True), TypeError, "`i_max`"),
        (lambda: LRTLS([0.0], [[1.0]], noise_var=1.0, damping0=None), TypeError, "`damping0`"),
        (
            lambda: LRTLS([0.0], [[1.0]], noise_var=1.0, damping_bounds=1.0),
            TypeError,
            "`damping_bounds`",
        ),
        (lambda: RLS(2, theta0=[1.0 + 1j, 0.0]), TypeError, "`theta0` must be real"),
        (lambda: RGTLS(np.eye(3) + 0j), TypeError, "`Sigma` must be real"),
        (lambda: RLS(2, P0=1e6 + 0j), TypeError, "`P0` must be real"),
        # the argument as the user wrote it, not an internal name
        (lambda: BRGTLS(np.eye(3), prior=np.eye(3)), ValueError, r"`prior` \(Phi_p\) must be"),
        (lambda: LRTLS([0.0], [[-1.0]], noise_var=1.0), ValueError, "`prior_cov` must be"),
        (lambda: LRTLS([0.0, 0.0], np.eye(3), noise_var=1.0), ValueError, "`prior_cov` must have"),
        (lambda: LRTLS([0.0 + 1j], [[1.0]], noise_var=1.0), TypeError, "`prior_mean` must be real"),
        (lambda: VBRTLS(0.0, -1.0, noise_var=1.0), ValueError, "`prior_cov` must be"),
        (lambda: VBRTLS(np.zeros(5), np.eye(5), noise_var=1.0), ValueError, "`prior_mean` has m"),
    ],
)
def test_bad_option_types_are_named(make, exc, match):
    with pytest.raises(exc, match=match):
        make()


def _corruptions(state):
    """(key, bad value, expected message) for the entries this state has."""
    out = [
        ("forgetting", 2.0, r"`state\['forgetting'\]` must lie in \(0, 1\]"),
        ("forgetting", 0.0, r"`state\['forgetting'\]` must lie in \(0, 1\]"),
        ("forgetting", "0.9", r"`state\['forgetting'\]` must be a real number"),
        ("forgetting", np.nan, r"`state\['forgetting'\]`"),
        ("n", -7, r"`state\['n'\]` must be at least 0; got -7"),
        ("n", 2.5, r"`state\['n'\]` must be an int"),
        ("theta", np.full_like(state["theta"], np.nan), r"`state\['theta'\]` must be finite"),
    ]
    for key in ("P", "R", "Rp", "cov", "prior_cov", "prior_precision"):
        if key in state:
            bad = state[key].copy()
            bad[0, 0] = -1.0
            out.append((key, bad, rf"`state\['{key}'\]` must be .*positive definite"))
            inf = state[key].copy()
            inf[-1, -1] = np.inf
            out.append((key, inf, rf"`state\['{key}'\]` must be finite"))
    for key in ("precision", "Omega"):
        if key in state and state[key].shape[0] > 1:
            bad = state[key].copy()
            bad[0, -1] += 1.0  # not symmetric
            out.append((key, bad, rf"`state\['{key}'\]` must be symmetric"))
    if "noise_var" in state and np.isfinite(state["noise_var"]):
        out.append(("noise_var", -1.0, r"`state\['noise_var'\]` must be positive"))
    if "forget_prior" in state:
        out.append(("forget_prior", "no", r"`state\['forget_prior'\]` must be a bool"))
    if "n_resync" in state:
        out.append(("n_resync", -1, r"`state\['n_resync'\]` must be at least 0"))
    if "Sigma" in state:
        bad = state["Sigma"].copy()
        bad[0, 0] = -1.0
        out.append(("Sigma", bad, r"`state\['Sigma'\]` must be positive semi-definite"))
    if "damping" in state:
        out.append(("damping", 0.0, r"`state\['damping'\]` must lie in"))
        out.append(("iota", 1.0, r"`state\['iota'\]` must be"))
        out.append(("i_max", 0, r"`state\['i_max'\]` must be at least 1"))
    if "n_accepted" in state:
        out.append(("n_accepted", -3, r"`state\['n_accepted'\]` must be at least 0"))
    return out


@pytest.mark.parametrize(("name", "m"), PARAMS)
def test_restore_validates_values_as_the_constructor(name, m):
    D = _data(m, n=20, seed=6, name=name)
    est = _make(name, m, forgetting=0.99).update_many(D)
    state = est.state_dict()
    for key, value, match in _corruptions(state):
        bad = dict(state)
        bad[key] = value
        with pytest.raises((ValueError, TypeError), match=match):
            type(est).from_state_dict(bad)
    # the valid state still restores, and a failed restore left nothing behind
    assert np.array_equal(type(est).from_state_dict(state).estimate, est.estimate)


def test_vbrtls_nan_estimate_is_refused_on_restore():
    est = VBRTLS([1.0], [[10.0]], noise_var=0.5).update_many(_data(1, n=30))
    state = est.state_dict()
    state["theta"] = np.array([np.nan])
    with pytest.raises(ValueError, match=r"`state\['theta'\]` must be finite"):
        VBRTLS.from_state_dict(state)


# ---------------------------------------------------------------------- float range
@pytest.mark.parametrize(
    ("make", "arg"),
    [
        (lambda: RTLS(2, P0=1e308), "P0"),  # information 1e-308: its inverse is inf
        (lambda: RLS(2, P0=1e308), "P0"),
        (lambda: RLS(2, P0=1e-320), "P0"),  # information inf
        (lambda: RGTLS(np.eye(3), P0=1e308 * np.eye(3)), "P0"),
        (lambda: IILRTLS(2, noise_var=1.0, shift=1e-320), "shift"),
    ],
)
def test_a_prior_beyond_float_range_is_refused_naming_it(make, arg):
    # it made a state with P = inf, which its own from_state_dict then refused
    with pytest.raises(ValueError, match=f"`{arg}` is beyond what float64 can invert"):
        make()


@pytest.mark.parametrize("P0", [1e300, 1e-300])
@pytest.mark.parametrize("cls", [RLS, RTLS])
def test_every_state_an_estimator_makes_restores(cls, P0):
    est = cls(2, P0=P0)
    for D in (np.ones((2, 3)), np.random.default_rng(0).normal(size=(5, 3))):
        try:
            with np.errstate(all="ignore"):
                est.update_many(D)
        except FloatingPointError:
            pass  # refused (the state is unchanged), then restored below
        state = est.state_dict()
        back = cls.from_state_dict(state)
        for key, value in state.items():
            assert np.array_equal(back.state_dict()[key], value), key


def test_rtls_state_with_another_noise_covariance_is_refused():
    state = RTLS(2).update_many(tls_data(10, theta=[1.0, 2.0], seed=1)).state_dict()
    for S in (state["Sigma"] * 1e308, 2.0 * state["Sigma"]):
        # 1e308 gave numpy's LinAlgError from the symmetrisation overflowing
        with pytest.raises(ValueError, match=r"`state\['Sigma'\]` must be the identity"):
            RTLS.from_state_dict({**state, "Sigma": S})


@pytest.mark.parametrize("scale", [2.0**-1000, 1e-300, 1e300, 4e307])
def test_rgtls_does_not_depend_on_the_units_of_sigma(scale):
    D = tls_data(200, theta=[1.0, 2.0], seed=2)
    S = _spd(2)
    ref = RGTLS(S).update_many(D)
    est = RGTLS(scale * S).update_many(D)  # 4e307: FloatingPointError (Sigma t = inf)
    np.testing.assert_allclose(est.estimate, ref.estimate, rtol=1e-12)
    back = RGTLS.from_state_dict(est.state_dict())
    assert np.array_equal(back.update_many(D).estimate, est.update_many(D).estimate)
    if scale <= 1e300:  # B-RGTLS: its precision scales as 1 / scale
        ref = BRGTLS(S).update_many(D)
        est = BRGTLS(scale * S).update_many(D)  # 1e300: Python OverflowError (b**3)
        np.testing.assert_allclose(est.estimate, ref.estimate, rtol=1e-12)
        np.testing.assert_allclose(est.precision * scale, ref.precision, rtol=1e-10)


def test_rls_state_without_noise_variance_compares_equal_and_restores():
    a, b = RLS(2).state_dict(), RLS(2).state_dict()
    assert a["noise_var"] is None  # it was NaN, so that two equal states compared unequal
    assert all(np.array_equal(a[k], b[k]) for k in a)
    back = RLS.from_state_dict(a)
    assert back.posterior is None and back.state_dict()["noise_var"] is None
    # a state saved as NaN by an earlier version still restores
    assert RLS.from_state_dict({**a, "noise_var": float("nan")}).state_dict()["noise_var"] is None
    assert RLS(2, noise_var=0.5).state_dict()["noise_var"] == 0.5
    with pytest.raises(ValueError, match=r"`state\['noise_var'\]` must be positive"):
        RLS.from_state_dict({**a, "noise_var": 0.0})
