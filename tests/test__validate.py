"""Argument checks shared by the public boundaries (``bingham_bayes._validate``).

Each bad value must raise a ValueError or TypeError whose message names the argument,
before any cast: complex input is never cut to its real part, strings are never parsed.
"""

import numpy as np
import pytest

from bingham_bayes import _validate as V


@pytest.mark.parametrize(
    "x",
    [
        np.array([1.0 + 2.0j, 3.0]),
        [1.0, 2.0 + 0.0j],  # even a zero imaginary part: the dtype is complex
        np.complex64(1.0),
        1j,
    ],
)
def test_complex_input_is_refused(x):
    with pytest.raises(TypeError, match=r"`data` must be real.*complex"):
        V.as_finite_array(x, "data")


@pytest.mark.parametrize("x", ["1.5", ["1", "2"], np.array(["3.0"]), b"1"])
def test_strings_are_not_parsed(x):
    with pytest.raises(ValueError, match=r"`data` must be a real numeric array"):
        V.as_finite_array(x, "data")


def test_non_numeric_is_refused_by_name():
    for x in (None, object(), {"a": 1}):
        with pytest.raises((TypeError, ValueError), match="`data`"):
            V.as_finite_array(x, "data")


def test_complex_refused_through_every_matrix_helper():
    A = np.diag([-5 + 2j, -1, 0])
    for fn in (V.as_square_matrix, V.as_symmetric_matrix, V.as_psd_matrix):
        with pytest.raises(TypeError, match="`A` must be real"):
            fn(A, "A")
    with pytest.raises(TypeError, match="`x` must be real"):
        V.as_unit_vectors(np.array([1.0 + 0j, 0.0]), "x", 2)


def test_real_input_unchanged():
    out = V.as_finite_array([1, 2, 3], "x")
    assert out.dtype == np.float64
    np.testing.assert_array_equal(out, [1.0, 2.0, 3.0])
    assert V.as_finite_array(np.float32(2.5), "x") == 2.5


@pytest.mark.parametrize("bad", ["0.9x", None, "0.9", True, 1 + 0j, [0.9], np.array([0.9])])
def test_forgetting_type_errors_name_the_argument(bad):
    with pytest.raises(TypeError, match="`forgetting` must be a real number"):
        V.as_forgetting(bad)


@pytest.mark.parametrize("bad", [2.0, 0.0, -0.5, np.nan, np.inf])
def test_forgetting_value_errors_name_the_argument(bad):
    with pytest.raises(ValueError, match=r"`forgetting` must lie in \(0, 1\]"):
        V.as_forgetting(bad)


def test_forgetting_accepts_numbers():
    for ok in (1, 0.5, np.float64(0.9), np.array(0.25), np.float32(0.5), np.int64(1)):
        assert V.as_forgetting(ok) == float(ok)


def test_real_scalar():
    assert V.as_real_scalar(3, "s") == 3.0
    with pytest.raises(TypeError, match="`s` must be a real number; got str"):
        V.as_real_scalar("3", "s")
    with pytest.raises(TypeError, match="`s` must be a real number; got an array of shape"):
        V.as_real_scalar(np.ones(2), "s")
    with pytest.raises(ValueError, match="`s` must be finite"):
        V.as_real_scalar(np.nan, "s")
    with pytest.raises(ValueError, match="`s` must be positive"):
        V.as_real_scalar(0.0, "s", positive=True)


def test_int():
    assert V.as_int(3, "m", minimum=1) == 3
    assert V.as_int(np.int64(2), "m", minimum=1) == 2
    for bad in (True, 2.0, "2", None, np.array([2])):
        with pytest.raises(TypeError, match="`m` must be an int"):
            V.as_int(bad, "m", minimum=1)
    with pytest.raises(ValueError, match="`m` must be at least 1; got -7"):
        V.as_int(-7, "m", minimum=1)


def test_rng():
    g = np.random.default_rng(0)
    assert V.as_rng(g) is g
    assert isinstance(V.as_rng(None), np.random.Generator)
    a = V.as_rng(5).random()
    assert a == np.random.default_rng(5).random()
    assert isinstance(V.as_rng(np.random.SeedSequence(1)), np.random.Generator)
    assert isinstance(V.as_rng(np.random.PCG64(1)), np.random.Generator)
    for bad in ("seed", 1.5, True, np.random.RandomState(0), [1.5]):
        with pytest.raises(TypeError, match="`rng` must be None, a non-negative int seed"):
            V.as_rng(bad)
    with pytest.raises(ValueError, match="`rng` .*non-negative"):
        V.as_rng(-1)


def test_shape():
    assert V.as_shape(3) == (3,)
    assert V.as_shape((2, np.int64(4))) == (2, 4)
    assert V.as_shape(()) == ()
    for bad in ("5", "ab", True, (2, "3"), 2.5, None, (1.5,)):
        with pytest.raises(ValueError, match="`shape`"):
            V.as_shape(bad)
    with pytest.raises(ValueError, match="non-negative"):
        V.as_shape((-1,))


# --------------------------------------------------- through the public boundaries


def test_complex_refused_at_the_public_boundaries():
    import importlib

    from bingham_bayes import Bingham, Normal
    from bingham_bayes.special import normalizer as nz

    T = importlib.import_module("bingham_bayes.tls")
    rng = np.random.default_rng(0)
    D = rng.normal(size=(20, 3))
    cases = [
        (lambda: Bingham(np.diag([-5 + 2j, -1, 0])), "`A` must be real"),
        (lambda: Bingham(np.diag([-5.0, -1, 0])).logpdf(np.array([1, 0, 0j])), "`x` must be real"),
        (lambda: T.tls(D + 1j), "`D` must be real"),
        (lambda: T.gtls(D + 1j, np.eye(3)), "`D` must be real"),
        (lambda: T.gtls(D, np.eye(3) + 0j), "`Sigma` must be real"),
        (lambda: T.gtls(D, np.eye(3), weights=np.ones(20) + 0j), "`weights` must be real"),
        (lambda: T.ls(D[:, :2] + 0j, D[:, 2]), "`X` must be real"),
        (lambda: T.corrected_data(D, [1.0 + 1j, 0.0]), "`theta` must be real"),
        (lambda: Normal(np.zeros(2) + 1j, np.eye(2)), "`mean` must be real"),
        (lambda: nz.log_normalizer([0.0, -1.0 + 1j, -2.0]), "`lam` must be real"),
    ]
    for make, match in cases:
        with pytest.raises(TypeError, match=match):
            make()


def test_bad_rng_named_at_the_public_boundaries():
    from bingham_bayes import Bingham
    from bingham_bayes.special import normalizer as nz

    b = Bingham(np.diag([-5.0, -1.0, 0.0]))
    with pytest.raises(TypeError, match="`rng` must be None, a non-negative int seed"):
        b.sample(5, rng="seed")
    with pytest.raises(TypeError, match="`rng`"):
        nz.log_normalizer_mc([0.0, -1.0], 100, rng="seed")
    with pytest.raises(TypeError, match="`n` must be an int"):
        nz.log_normalizer_mc([0.0, -1.0], "100")
    assert b.sample(5, rng=1).shape == (5, 3)


def test_non_finite_entry_is_shown_as_a_plain_number():
    for bad, shown in ((np.nan, "is nan"), (np.inf, "is inf"), (-np.inf, "is -inf")):
        with pytest.raises(ValueError) as info:
            V.as_finite_array(np.array([[1.0, bad]]), "Sigma")
        assert str(info.value) == f"`Sigma` must be finite; entry (0, 1) {shown}"


@pytest.mark.parametrize(
    ("call", "shown"),
    [
        (lambda: V.as_finite_array([1.0, np.nan], "x"), "entry (1,) is nan"),
        (lambda: V.as_real_scalar(np.float64("nan"), "a"), "got nan"),
        (lambda: V.as_real_scalar(np.float32(-1.5), "a", positive=True), "got -1.5"),
        (lambda: V.as_int(np.float64(2.5), "n"), "got float64 2.5"),
        (lambda: V.as_shape((np.float64(2.5),)), "got (2.5,)"),
        (lambda: V.as_forgetting(np.float64("inf")), "got inf"),
    ],
)
def test_messages_show_numbers_as_python_does(call, shown):
    # numpy >= 2 reprs its scalars as np.float64(nan); messages show nan
    with pytest.raises((TypeError, ValueError)) as info:
        call()
    assert shown in str(info.value) and "np." not in str(info.value)


def test_samplers_messages_show_numbers_as_python_does():
    import samplers

    kernel = samplers.rwm.kernel()
    with pytest.raises(TypeError, match=r"`draws` must be an integer; got float64 2\.5$"):
        samplers.run(lambda x: 0.0, np.zeros(1), kernel=kernel, draws=np.float64(2.5))
    with pytest.raises(ValueError, match=r"got nan$"):
        samplers.independence.kernel(np.zeros(1), np.eye(1), df=np.float64("nan"))
