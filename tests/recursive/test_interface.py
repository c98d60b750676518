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
