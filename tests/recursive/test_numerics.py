"""Numerical hygiene of the recursions and the formulas they use.

* ``P`` stays exactly symmetric and equal to ``R^-1``; a kept prior bounds ``P`` when
  the excitation stops with lambda < 1; a forgotten prior winds up, and the overflow is
  rejected with the state unchanged; a corrupted ``P`` is re-synchronised from ``R``;
* the fast single-point ratio derivatives equal ``_linalg.ratio_derivatives`` and torch
  autograd; the B-RGTLS precision equals the autograd Hessian of the log kernel written
  from the raw data;
* the closed-form ELBO derivatives of VB-RTLS equal ``vb1d.elbo_1d`` / ``elbo_1d_grad``
  and torch autograd (double backward through ``elbo_1d_torch``).
"""

import math

import mpmath
import numpy as np
import pytest
import torch
from _recursive_data import SIGMA_615, jump_data, tls_data
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import special

from bingham_bayes import _linalg
from bingham_bayes.approx import vb1d
from bingham_bayes.recursive import BRGTLS, IILRTLS, RGTLS, RLS, RTLS
from bingham_bayes.recursive._base import information_step, ratio_derivatives_1
from bingham_bayes.recursive.btls import _faddeeva_derivatives, elbo_derivatives
from tests._fd import central_step, second_step

P_BASED = {
    "RLS": lambda **kw: RLS(3, **kw),
    "RTLS": lambda **kw: RTLS(3, **kw),
    "RGTLS": lambda **kw: RGTLS(SIGMA_615, **kw),
    "BRGTLS": lambda **kw: BRGTLS(SIGMA_615, **kw),
    # IIL-RTLS's initial information is shift * I (its P0 is 1 / shift)
    "IILRTLS": lambda P0=0.1, **kw: IILRTLS(3, noise_var=1.0, shift=1.0 / P0, **kw),
}


def _same(a, b):
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b or (a != a and b != b)  # NaN (RLS without noise_var) equals NaN


@pytest.mark.parametrize("name", list(P_BASED))
@pytest.mark.parametrize("forget_prior", [False, True])
def test_p_symmetric_and_inverse_of_information(name, forget_prior):
    D = jump_data(3000, 0, seed=11)
    est = P_BASED[name](forgetting=0.995, forget_prior=forget_prior).update_many(D)
    s = est.state_dict()
    assert np.array_equal(s["P"], s["P"].T)
    assert np.array_equal(s["R"], s["R"].T)
    np.testing.assert_allclose(s["P"] @ s["R"], np.eye(len(s["R"])), atol=1e-8)
    assert s["n_resync"] == 0


@pytest.mark.parametrize("name", list(P_BASED))
def test_kept_prior_bounds_p_when_excitation_stops(name):
    D = jump_data(500, 0, seed=12)
    est = P_BASED[name](forgetting=0.9, P0=1e3).update_many(D)
    zeros = np.zeros((3000, 4))
    est.update_many(zeros)  # 0.9^3000 = 1e-137: the data are forgotten, the prior is not
    s = est.state_dict()
    assert np.all(np.isfinite(s["P"])) and np.isfinite(est.estimate).all()
    assert np.linalg.eigvalsh(s["P"])[-1] <= 1e3 * (1 + 1e-9)  # P <= P0 = Rp^-1
    np.testing.assert_allclose(s["R"], s["Rp"], rtol=1e-9, atol=1e-12 * np.abs(s["Rp"]).max())


@pytest.mark.parametrize("name", list(P_BASED))
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_forgotten_prior_winds_up_and_overflow_leaves_state_unchanged(name):
    est = P_BASED[name](forgetting=0.5, forget_prior=True).update_many(jump_data(50, 0, seed=13))
    zero = np.zeros(4)
    for _ in range(5000):
        before = est.state_dict()
        try:
            est.update(zero)
        except FloatingPointError:
            break
    else:
        pytest.fail("no wind-up within 5000 samples at lambda = 0.5")
    assert est.n_samples > 900  # P doubles per step from about 1e6: overflow after ~1000 steps
    after = est.state_dict()
    assert all(_same(v, after[key]) for key, v in before.items())


def test_information_step_resynchronises_a_corrupted_p():
    rng = np.random.default_rng(0)
    R = np.eye(3) * 2.0
    P_bad = -np.eye(3)  # not the inverse, not even positive definite
    d = rng.normal(size=3)
    R_new, P_new, resync = information_step(R, P_bad, R, d, 1.0, 1.0, False)
    assert resync
    np.testing.assert_allclose(P_new, np.linalg.inv(R + np.outer(d, d)), rtol=1e-12)


def test_fast_ratio_derivatives_match_batched_and_autograd():
    rng = np.random.default_rng(1)
    for m in (1, 3, 6):
        A = rng.normal(size=(m + 1, m + 1))
        A = -(A @ A.T)
        B = rng.normal(size=(m + 1, m + 1))
        S = B @ B.T + 0.1 * np.eye(m + 1)
        th = rng.normal(size=m)
        f, g, h = ratio_derivatives_1(th, A, S)
        f2, g2, h2 = _linalg.ratio_derivatives(th, A, S)
        np.testing.assert_allclose([f, *g, *h.ravel()], [f2, *g2, *h2.ravel()], rtol=1e-12)

        def fun(x, A=A, S=S):
            t = torch.cat([x, -torch.ones(1, dtype=torch.float64)])
            At, St = torch.as_tensor(A), torch.as_tensor(S)
            return (t @ At @ t) / (t @ St @ t)

        x = torch.tensor(th, dtype=torch.float64)
        np.testing.assert_allclose(g, torch.func.grad(fun)(x).numpy(), rtol=1e-10)
        np.testing.assert_allclose(h, torch.func.hessian(fun)(x).numpy(), rtol=1e-9, atol=1e-12)


def test_brgtls_precision_is_the_autograd_hessian_of_the_raw_data_kernel():
    D = jump_data(300, 0, seed=14)
    lam = 0.99
    Phi = -0.5 * np.eye(4)
    est = BRGTLS(SIGMA_615, prior=Phi, forgetting=lam, forget_prior=True).update_many(D)
    w = torch.as_tensor(lam ** np.arange(len(D) - 1, -1, -1, dtype=float))
    Dt, St = torch.as_tensor(D), torch.as_tensor(SIGMA_615)
    c = lam ** len(D)

    def log_kernel(theta):
        t = torch.cat([theta, -torch.ones(1, dtype=torch.float64)])
        r = Dt @ t
        prior = c * (t @ torch.as_tensor(Phi) @ t)
        return (-0.5 * torch.sum(w * r * r) + prior) / (t @ St @ t)

    x = torch.tensor(est.estimate, dtype=torch.float64)
    H = torch.func.hessian(log_kernel)(x).numpy()
    np.testing.assert_allclose(est.precision, -H, rtol=1e-9)


def _elbo_case(n, seed, s2=0.5):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=n)
    d = np.column_stack([x, 1.8 * x]) + math.sqrt(s2) * rng.normal(size=(n, 2))
    S = d.T @ d
    return S, {"S": S, "noise_var": s2, "prior_mean": 5.0, "prior_var": 100.0}


# (mu, var, N): moderate |z|, wide q, and concentrated q (|z| ~ 50-200, the asymptotic
# branch) near and far from the posterior mode
CASES = [(1.8, 0.01, 50), (-0.3, 0.5, 10), (1.83, 2e-4, 500), (4.0, 2e-4, 500), (1.8, 1e-6, 5000)]


@pytest.mark.parametrize(("mu", "var", "n"), CASES)
def test_elbo_value_and_gradient_match_vb1d(mu, var, n):
    S, kw = _elbo_case(n, seed=n)
    val, g, _ = elbo_derivatives(mu, var, -S / (2 * kw["noise_var"]), 5.0, 100.0)
    sd = math.sqrt(var)
    np.testing.assert_allclose(val, vb1d.elbo_1d(mu, sd, **kw), rtol=1e-12)
    g_mu, g_sd = vb1d.elbo_1d_grad(mu, sd, **kw)
    # vb1d's gradient carries an absolute round-off ~ 1e-16 |Omega| |z| / sigma^2
    z = abs((1j - mu) / (sd * math.sqrt(2)))
    atol = 1e-14 * np.abs(S).max() * z / var
    np.testing.assert_allclose(g, [g_mu, g_sd / (2 * sd)], rtol=1e-8, atol=atol)


@pytest.mark.parametrize(("mu", "var", "n"), CASES)
def test_elbo_hessian_matches_mpmath(mu, var, n):
    S, kw = _elbo_case(n, seed=n)
    Om = -S / (2 * kw["noise_var"])
    _, g, H = elbo_derivatives(mu, var, Om, 5.0, 100.0)
    mpmath.mp.dps = 40
    a, b, c = (mpmath.mpf(float(v)) for v in (Om[0, 0], Om[0, 1], Om[1, 1]))

    def elbo(m_, v_):  # the ELBO written with mpmath's w(z) = exp(-z^2) erfc(-iz)
        k = 1 / mpmath.sqrt(2 * v_)
        z = (1j - m_) * k
        G = 1j * mpmath.sqrt(mpmath.pi) * k * mpmath.exp(-(z**2)) * mpmath.erfc(-1j * z)
        return (c - a) * mpmath.im(G) - 2 * b * mpmath.re(G) - (v_ + (m_ - 5) ** 2) / 200 + (
            mpmath.log(v_) / 2
        )

    x = (mpmath.mpf(mu), mpmath.mpf(var))
    ref_g = [float(mpmath.diff(elbo, x, o)) for o in [(1, 0), (0, 1)]]
    ref = [float(mpmath.diff(elbo, x, o)) for o in [(2, 0), (1, 1), (0, 2)]]
    np.testing.assert_allclose(g, ref_g, rtol=1e-9, atol=1e-12 * np.abs(ref_g).max())
    np.testing.assert_allclose(
        [H[0, 0], H[0, 1], H[1, 1]], ref, rtol=1e-8, atol=1e-12 * np.abs(ref).max()
    )
    assert H[0, 1] == H[1, 0]


def test_elbo_hessian_matches_torch_autograd():
    mu, var = 1.8, 0.01
    S, kw = _elbo_case(50, seed=50)
    _, _, H = elbo_derivatives(mu, var, -S / (2 * kw["noise_var"]), 5.0, 100.0)

    def elbo(z):
        return vb1d.elbo_1d_torch(z[0], torch.sqrt(z[1]), **kw)

    z = torch.tensor([mu, var], dtype=torch.float64)
    H_t = torch.autograd.functional.hessian(elbo, z).numpy()
    np.testing.assert_allclose(H, H_t, rtol=1e-6, atol=1e-9 * np.abs(H).max())


@pytest.mark.parametrize("z", [8.0 + 0.5j, -3.0 + 7.9j, 0.3 + 30j, -150.0 + 40j, 1e4 + 1e3j])
def test_faddeeva_asymptotic_branch_matches_scipy_and_the_recursion(z):
    wk = _faddeeva_derivatives(complex(z))
    np.testing.assert_allclose(wk[0], special.wofz(z), rtol=1e-13)
    mpmath.mp.dps = 50

    def w(x):
        return mpmath.exp(-(x**2)) * mpmath.erfc(-1j * x)

    for k in range(1, 5):
        ref = complex(mpmath.diff(w, mpmath.mpc(z), k))
        np.testing.assert_allclose(wk[k], ref, rtol=1e-12)


def test_cubature_elbo_derivatives_match_an_independent_numpy_rule_and_differences():
    from bingham_bayes.recursive.btls import elbo_derivatives_cubature

    D = tls_data(40, theta=[1.8, -0.7], noise_var=0.5, seed=6)
    Om = -D.T @ D / (2 * 0.5)
    mu, cov = np.array([1.5, -0.5]), np.array([[0.05, 0.01], [0.01, 0.03]])
    mp, Pp = np.array([0.0, 1.0]), np.linalg.inv(np.array([[4.0, 1.0], [1.0, 2.0]]))
    val, g, H = elbo_derivatives_cubature(mu, cov, Om, mp, Pp)

    def elbo_np(z):  # the same objective, written with scipy's Gauss-Hermite nodes
        x, w = special.roots_hermitenorm(24)
        w = w / w.sum()
        S = np.array([[z[2], z[3]], [z[3], z[4]]])
        L = np.linalg.cholesky(S)
        u = np.stack(np.meshgrid(x, x, indexing="ij"), -1).reshape(-1, 2)
        ww = np.outer(w, w).ravel()
        t = np.column_stack([z[:2] + u @ L.T, -np.ones(len(u))])
        f = np.einsum("ni,ij,nj->n", t, Om, t) / np.einsum("ni,ni->n", t, t)
        r = z[:2] - mp
        return ww @ f - 0.5 * (np.sum(Pp * S) + r @ Pp @ r) + np.log(np.diag(L)).sum()

    z = np.array([mu[0], mu[1], cov[0, 0], cov[1, 0], cov[1, 1]])
    assert val == pytest.approx(elbo_np(z), rel=1e-12)
    # steps from the error model (tests/_fd.py) on the scales of (mu, cov) entries
    scale, ratio = np.array([1.0, 1.0, 0.05, 0.01, 0.03]), abs(elbo_np(z))
    h = central_step(scale, ratio)
    E = np.diag(h)
    g_fd = np.array(
        [(elbo_np(z + e) - elbo_np(z - e)) / (2 * hi) for e, hi in zip(E, h, strict=True)]
    )
    np.testing.assert_allclose(g, g_fd, rtol=1e-6, atol=1e-6 * np.abs(g).max())
    h = second_step(scale, ratio)
    E = np.diag(h)
    H_fd = np.array(
        [
            [
                (elbo_np(z + a + b) - elbo_np(z + a - b) - elbo_np(z - a + b) + elbo_np(z - a - b))
                / (4 * ha * hb)
                for b, hb in zip(E, h, strict=True)
            ]
            for a, ha in zip(E, h, strict=True)
        ]
    )
    np.testing.assert_allclose(H, H_fd, rtol=1e-4, atol=1e-4 * np.abs(H).max())


@settings(max_examples=15, deadline=None)
@given(
    c=st.floats(min_value=1e-3, max_value=1e3),
    lam=st.sampled_from([1.0, 0.97]),
    forget_prior=st.booleans(),
)
def test_brgtls_is_invariant_to_the_units_of_the_data(c, lam, forget_prior):
    # rows c d with noise c^2 Sigma and prior information R_p / c^2: the same posterior
    D = jump_data(60, 0, seed=15)
    kw = {"forgetting": lam, "forget_prior": forget_prior}
    a = BRGTLS(SIGMA_615, P0=1e3, **kw).update_many(D)
    b = BRGTLS(c * c * SIGMA_615, P0=1e3 / (c * c), **kw).update_many(c * D)
    np.testing.assert_allclose(b.estimate, a.estimate, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(b.precision, a.precision, rtol=1e-7, atol=1e-10)
