"""Tests of bingham_bayes.special.faddeeva: scipy wrapper, Weideman's approximation."""

from __future__ import annotations

import math

import mpmath
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import special

from bingham_bayes.special import faddeeva
from bingham_bayes.special.faddeeva import (
    DEFAULT_N,
    WEIDEMAN_RTOL,
    weideman_coefficients,
    wofz,
    wofz_weideman,
)


def _upper_grid() -> np.ndarray:
    """Re z in {0} U +-[1e-8, 1e3] log-spaced, Im z in {0} U [1e-8, 1e3] log-spaced."""
    pos = np.logspace(-8, 3, 301)
    x = np.concatenate([-pos[::-1], [0.0], pos])
    y = np.concatenate([[0.0], np.logspace(-8, 3, 301)])
    xx, yy = np.meshgrid(x, y)
    return xx + 1j * yy


def _max_rel_err(z: np.ndarray, n: int) -> float:
    ref = special.wofz(z)
    approx = wofz_weideman(z, n=n).numpy()
    return float(np.max(np.abs(approx - ref) / np.abs(ref)))


def _mp_wofz(z: complex) -> complex:
    # Independent definition: w(z) = exp(-z^2) erfc(-iz), 40 significant digits.
    with mpmath.workdps(40):
        zz = mpmath.mpc(z)
        return complex(mpmath.exp(-(zz**2)) * mpmath.erfc(-1j * zz))


# ---------------------------------------------------------------- scipy wrapper


@pytest.mark.parametrize(
    "z",
    [
        0.0,
        1j,
        0.5 + 0.5j,
        -3.0 + 1e-8j,
        7.5 + 0.01j,
        50.0 + 2.0j,
        1e3 + 1e-3j,
        1e-6j,
        1e3j,
        2.0 - 1.0j,
        -1.99 - 1.35j,  # near a zero of w
        -4.0 - 4.5j,
    ],
)
def test_wofz_matches_mpmath(z: complex) -> None:
    ref = _mp_wofz(z)
    got = complex(wofz(z))
    assert abs(got - ref) <= 1e-13 * abs(ref)


def test_wofz_shape_and_dtype() -> None:
    z = np.arange(12.0).reshape(3, 4) * (1 + 1j)
    out = wofz(z)
    assert out.shape == (3, 4)
    assert out.dtype == np.complex128
    assert wofz(0.0).shape == ()


def test_wofz_rejects_non_numeric() -> None:
    with pytest.raises(ValueError, match="`z`"):
        wofz("abc")


# ------------------------------------------------------- Weideman: accuracy


def test_weideman_max_relative_error_upper_half_plane() -> None:
    z = _upper_grid()  # 603 x 302 points
    err = _max_rel_err(z, DEFAULT_N)
    assert err < WEIDEMAN_RTOL, f"max relative error {err:.3g} >= {WEIDEMAN_RTOL:g}"


@pytest.mark.parametrize(("n", "bound"), [(16, 1e-6), (24, 1e-9), (32, 1e-12)])
def test_weideman_error_bounds_documented_for_smaller_n(n: int, bound: float) -> None:
    # DEFAULT_N's comment documents 4.3e-7, 4.2e-10 and 3.1e-13 on the same grid.
    err = _max_rel_err(_upper_grid(), n)
    assert err < bound


def test_weideman_lower_half_plane_by_reflection() -> None:
    pos = np.logspace(-8, np.log10(30.0), 120)
    x = np.concatenate([-pos[::-1], [0.0], pos])
    y = -np.logspace(-8, np.log10(25.0), 120)
    xx, yy = np.meshgrid(x, y)
    z = (xx + 1j * yy)[yy**2 - xx**2 < 700.0]  # beyond, |w| overflows
    ref = special.wofz(z)
    approx = wofz_weideman(z).numpy()
    # The reflection's error is that of w(-z): relative to max(|w(z)|, |w(-z)|).
    scale = np.maximum(np.abs(ref), np.abs(special.wofz(-z)))
    assert np.max(np.abs(approx - ref) / scale) < 1e-12


def test_weideman_overflow_in_lower_half_plane_like_scipy() -> None:
    z = np.array([0.1 - 30.0j])
    assert np.isinf(special.wofz(z)).all()
    assert not np.isfinite(wofz_weideman(z).numpy()).all()


@settings(max_examples=200, deadline=None)
@given(
    st.floats(min_value=-1e4, max_value=1e4, allow_nan=False),
    st.floats(min_value=0.0, max_value=1e4, allow_nan=False),
)
def test_weideman_random_upper_half_plane(x: float, y: float) -> None:
    z = complex(x, y)
    ref = complex(special.wofz(z))
    got = complex(wofz_weideman(z))
    assert abs(got - ref) <= WEIDEMAN_RTOL * abs(ref)


@settings(max_examples=100, deadline=None)
@given(
    st.floats(min_value=-50, max_value=50, allow_nan=False),
    st.floats(min_value=-50, max_value=50, allow_nan=False),
)
def test_weideman_conjugate_symmetry(x: float, y: float) -> None:
    # w(-conj z) = conj w(z): exact for the approximation (real coefficients).
    z = complex(x, y)
    if y * y - x * x > 700:
        return
    a = complex(wofz_weideman(z))
    b = complex(wofz_weideman(-z.conjugate()))
    assert abs(b - a.conjugate()) <= 1e-15 * abs(a)


# --------------------------------------------------- Weideman: derivative


def test_weideman_autograd_matches_derivative_identity() -> None:
    rng = np.random.default_rng(12)
    zs = np.concatenate(
        [
            rng.uniform(-8, 8, 60) + 1j * rng.uniform(0, 8, 60),  # upper half plane
            rng.uniform(-5, 5, 30) - 1j * rng.uniform(0, 4, 30),  # lower: reflection
            np.array([0.0, 1j, 3.0, -2.0 + 1e-9j, 1e-9j]),
        ]
    )
    x = torch.tensor(zs.real, dtype=torch.float64, requires_grad=True)
    y = torch.tensor(zs.imag, dtype=torch.float64, requires_grad=True)
    w = wofz_weideman(torch.complex(x, y))
    (dre_dx, dre_dy) = torch.autograd.grad(w.real.sum(), (x, y), retain_graph=True)
    (dim_dx,) = torch.autograd.grad(w.imag.sum(), (x,))
    # Independent: the identity w'(z) = 2i/sqrt(pi) - 2 z w(z) with scipy's w.
    wp = 2j / math.sqrt(math.pi) - 2.0 * zs * special.wofz(zs)
    # Round-off scale of the identity's terms, which cancel for large |z|.
    scale = 2.0 / math.sqrt(math.pi) + 2.0 * np.abs(zs * special.wofz(zs)) + np.abs(wp)
    # Holomorphy: dw/dx = w', dw/dy = i w'  =>  dRe/dy = -Im w'.
    np.testing.assert_allclose(dre_dx.numpy(), wp.real, rtol=0, atol=1e-12 * scale.max())
    np.testing.assert_allclose(dim_dx.numpy(), wp.imag, rtol=0, atol=1e-12 * scale.max())
    np.testing.assert_allclose(dre_dy.numpy(), -wp.imag, rtol=0, atol=1e-12 * scale.max())
    assert np.max(np.abs(dre_dx.numpy() - wp.real) / scale) < 1e-12


def test_weideman_second_derivative_by_double_backward() -> None:
    # w'' = -2 w - 2 z w' (differentiate the identity), with scipy's w.
    zs = np.array([0.4 + 0.3j, -1.5 + 2.0j, 3.0 + 0.01j, 0.7 - 0.6j, -2.2 - 0.3j])
    x = torch.tensor(zs.real, dtype=torch.float64, requires_grad=True)
    y = torch.tensor(zs.imag, dtype=torch.float64)
    w = wofz_weideman(torch.complex(x, y))
    (d1,) = torch.autograd.grad(w.real.sum(), (x,), create_graph=True)
    (d2,) = torch.autograd.grad(d1.sum(), (x,))
    wv = special.wofz(zs)
    wp = 2j / math.sqrt(math.pi) - 2.0 * zs * wv
    wpp = -2.0 * wv - 2.0 * zs * wp
    np.testing.assert_allclose(d2.numpy(), wpp.real, rtol=1e-11, atol=1e-13)


def test_fast_kernel_equals_differentiable_kernel() -> None:
    # The in-place chunked kernel (no graph) and the out-of-place one (used when a graph
    # is built, e.g. double backward) compute the same w and w', across chunk borders.
    z = torch.tensor(_upper_grid().ravel()[::2], dtype=torch.complex128)
    z = torch.cat([z, -z])  # both half planes
    with torch.no_grad():
        w_fast, dw_fast = faddeeva._values(z, DEFAULT_N, derivative=True)
    with torch.enable_grad():
        w_plain, dw_plain = faddeeva._values(z, DEFAULT_N, derivative=True)
    ok = torch.isfinite(w_plain)
    assert z.numel() > 2 * faddeeva._CHUNK
    np.testing.assert_allclose(w_fast[ok].numpy(), w_plain[ok].numpy(), rtol=1e-13)
    np.testing.assert_allclose(dw_fast[ok].numpy(), dw_plain[ok].numpy(), rtol=1e-12, atol=1e-300)
    assert torch.equal(torch.isfinite(w_fast), ok)


def test_weideman_gradients_finite_where_unselected_branch_overflows() -> None:
    # exp(-z^2) of the reflection overflows at 0.1 + 30i if it were evaluated there.
    x = torch.tensor([0.1, 1.0], dtype=torch.float64, requires_grad=True)
    y = torch.tensor([30.0, -0.5], dtype=torch.float64, requires_grad=True)
    w = wofz_weideman(torch.complex(x, y))
    w.real.sum().backward()
    assert torch.isfinite(x.grad).all()
    assert torch.isfinite(y.grad).all()


def test_weideman_gradcheck() -> None:
    z = torch.tensor([0.3 + 0.7j, -2.0 + 0.1j, 1.5 - 0.5j], dtype=torch.complex128)
    z.requires_grad_(True)
    assert torch.autograd.gradcheck(lambda t: wofz_weideman(t), (z,))


# ------------------------------------------------- Weideman: API, caching


def test_weideman_shapes_and_input_types() -> None:
    z = np.linspace(-3, 3, 24).reshape(2, 3, 4) + 0.5j
    out = wofz_weideman(z)
    assert out.shape == (2, 3, 4)
    assert out.dtype == torch.complex128
    real_tensor = torch.linspace(-2.0, 2.0, 5, dtype=torch.float64)
    np.testing.assert_allclose(
        wofz_weideman(real_tensor).numpy(), special.wofz(real_tensor.numpy()), rtol=1e-13
    )
    np.testing.assert_allclose(
        wofz_weideman(z).numpy().ravel(),
        [complex(wofz_weideman(complex(v))) for v in z.ravel()],
        rtol=1e-15,
    )


def test_weideman_coefficients_cached_and_validated() -> None:
    assert weideman_coefficients(36) is weideman_coefficients(36)
    scale, coeffs = weideman_coefficients(16)
    assert scale == pytest.approx(math.sqrt(16 / math.sqrt(2)))
    assert len(coeffs) == 16
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="`n`"):
            wofz_weideman(1j, n=bad)


def test_weideman_rejects_non_numeric() -> None:
    with pytest.raises(ValueError, match="`z`"):
        wofz_weideman(["a", "b"])
