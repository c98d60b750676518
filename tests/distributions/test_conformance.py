"""One conformance list that every distribution class runs through.

Two parts.

1. The interface rule (bingham_bayes/distributions/_interface.py): every public member
   of every class is classified below (a new member must be added here), its kind is
   the declared one, a name has one kind on every class, no property runs a solver, a
   quadrature or a random generator (they are patched to raise while every property is
   read), and every method takes its options keyword-only.
2. Behaviour per case: space and measure stated; batched log density equals
   element-wise; invalid points raise; ``log_kernel - logpdf`` is the constant
   ``log_normalizer()`` where ``logpdf`` exists and ``logpdf`` integrates to one
   (scipy quad for m = 1, importance sampling / uniform Monte Carlo within 5 SE
   otherwise); where it does not, the error names ``log_kernel``; exact samplers give
   the right shapes, are reproducible and match the quad CDF at 7 points within 5
   binomial SE (m = 1, 4e4 draws; false-failure rate about 4e-6 per case); missing
   samplers name ``samplers.run``; ``interval`` has the declared default and methods,
   returns ``(m,)`` arrays, and its exact methods hold ``confidence`` of the quad mass
   (m = 1); the Laplace precision equals minus the finite-difference Hessian of the log
   density at its mean.
"""

import inspect
import math
import warnings

import numpy as np
import pytest
import scipy.optimize
from scipy import integrate, stats

import bingham_bayes._linalg as _linalg
import bingham_bayes.distributions._marginals as _marginals
from bingham_bayes import (
    BGTLSPosterior,
    Bingham,
    BTLSPosterior,
    InverseGamma,
    Normal,
    NormalPriorTLSPosterior,
    UnknownScalePosterior,
    kl,
)
from bingham_bayes.approx.ground_truth import GroundTruth, ground_truth
from bingham_bayes.distributions.scatter import ScatterMarginal, ScatterPosterior
from bingham_bayes.simulate import simulate_eiv
from tests._fd import central_step, second_step

P, M, C, S, A, DEP = "property", "method", "classmethod", "staticmethod", "attribute", "deprecated"

COMMON_DIST = {"space": A, "dim": P, "logpdf": M, "pdf": M, "log_kernel": M, "sample": M}
POSTERIOR = {
    **COMMON_DIST,
    "Omega": P,
    "prior": P,
    "n_samples": P,
    "is_proper": P,
    "interval": M,
    "interval_methods": P,
    "log_normalizer": M,
    "map": M,
    "laplace": M,
    "from_data": C,
    "update": M,
    "fit_check": M,
}
MEMBERS = {
    Bingham: {
        **COMMON_DIST,
        "A": P,
        "concentrations": P,
        "axes": P,
        "mode": P,
        "acceptance_rate": P,
        "log_normalizer": M,
        "grad_log_normalizer": M,
        "second_moment": M,
        "entropy": M,
        "kl": M,
        "fit": C,
        "plot_sphere": M,
    },
    Normal: {
        **COMMON_DIST,
        "mean": P,
        "mode": P,
        "cov": P,
        "std": P,
        "precision": P,
        "interval": M,
        "interval_methods": P,
        "log_normalizer": M,
        "laplace": M,
        "grad_logpdf": M,
        "entropy": M,
        "kl": M,
        "marginal": M,
        "from_precision": C,
    },
    BTLSPosterior: {
        **POSTERIOR,
        "noise_var": P,
        "direction": P,
        "concentrations": P,
        "axes": P,
        "conjugate_prior": S,
        "plot_sphere": M,
        "mode": DEP,
    },
    NormalPriorTLSPosterior: {**POSTERIOR, "noise_var": P, "vb": M},
    BGTLSPosterior: {
        **POSTERIOR,
        "Sigma": P,
        "effective_samples": P,
        "forgetting": P,
        "heteroscedastic": P,
        "has_intercept": P,
        "direction": P,
        "grad_log_kernel": M,
        "hess_log_kernel": M,
        "to_direction": M,
        "from_direction": M,
        "angular_logpdf": M,
        "angular_sample": M,
        "precision": DEP,
    },
    GroundTruth: {
        **COMMON_DIST,
        "normalizer_method": P,
        "grid": M,
    },
    ScatterPosterior: {
        **COMMON_DIST,
        "n_samples": P,
        "is_proper": P,
        "interval": M,
        "interval_methods": P,
        "log_normalizer": M,
        "map": M,
        "laplace": M,
        "from_data": C,
        "has_intercept": P,
        "scatter_prior": P,
        "scatter": M,
    },
    ScatterMarginal: {
        **COMMON_DIST,
        "cdf": M,
        "ppf": M,
        "median": P,
        "mean": P,
        "upper_bound": M,
        "lower_bound": M,
        "interval": M,
    },
    InverseGamma: {
        **{k: v for k, v in COMMON_DIST.items() if k != "log_kernel"},
        "shape": P,
        "scale": P,
        "mean": P,
        "mode": P,
        "median": P,
        "var": P,
        "cdf": M,
        "ppf": M,
        "interval": M,
    },
    UnknownScalePosterior: {
        **{k: v for k, v in COMMON_DIST.items() if k not in ("logpdf", "pdf")},
        "base": P,
        "scale_prior": P,
        "prior": P,
        "n_samples": P,
        "is_proper": P,
        "has_intercept": P,
        "interval": M,
        "interval_methods": P,
        "map": M,
        "laplace": M,
        "residual_statistic": M,
        "scale_posterior": M,
        "conditional": M,
    },
}

#: Parameters that may be positional (the data a method acts on); all else keyword-only.
POSITIONAL = {
    "x", "theta", "w", "shape", "confidence", "other", "index", "D", "D_new", "D_prior",
    "noise_var", "Sigma", "prior_mean", "prior_cov", "X", "mean", "precision", "ax", "n", "q",
}  # fmt: skip


def _kind(cls, name):
    raw = inspect.getattr_static(cls, name)
    if isinstance(raw, property | __import__("functools").cached_property):
        return P
    if isinstance(raw, classmethod):
        return C
    if isinstance(raw, staticmethod):
        return S
    if inspect.isfunction(raw):
        return M
    return A


@pytest.mark.parametrize("cls", list(MEMBERS), ids=lambda c: c.__name__)
def test_every_public_member_is_classified_with_its_kind(cls):
    table = MEMBERS[cls]
    public = {n for n in dir(cls) if not n.startswith("_")}
    assert public == set(table), f"unclassified: {public - set(table)}; gone: {set(table) - public}"
    for name, kind in table.items():
        got = _kind(cls, name)
        assert got == (M if kind == DEP else kind), (name, got, kind)


def test_one_name_one_kind_across_classes():
    kinds = {}
    for table in MEMBERS.values():
        for name, kind in table.items():
            if kind != DEP:
                kinds.setdefault(name, set()).add(kind)
    mixed = {n: k for n, k in kinds.items() if len(k) > 1}
    assert not mixed


@pytest.mark.parametrize("cls", list(MEMBERS), ids=lambda c: c.__name__)
def test_options_are_keyword_only(cls):
    for name, kind in MEMBERS[cls].items():
        if kind not in (M, C, S, DEP):
            continue
        sig = inspect.signature(getattr(cls, name))
        for p in list(sig.parameters.values()):
            if p.name in ("self", "cls") or p.kind in (p.VAR_KEYWORD, p.KEYWORD_ONLY):
                continue
            assert p.name in POSITIONAL, f"{cls.__name__}.{name}: option `{p.name}` is positional"


# ---------------------------------------------------------------------- cases
def _data(m, N=40, seed=0, s2=0.3):
    return simulate_eiv(np.linspace(0.5, 1.5, m), N, Sigma=s2, rng=seed)


def _sigma(m):
    S = 0.3 * np.eye(m + 1)
    S[0, -1] = S[-1, 0] = 0.05
    return S


def _bgtls_normal(m):
    return BGTLSPosterior.from_data(_data(m), _sigma(m), prior=Normal(np.zeros(m), 10 * np.eye(m)))


def _bgtls_hetero_m1():
    rng = np.random.default_rng(7)
    D = _data(1, N=30, seed=7)
    var = np.column_stack([0.1 + rng.uniform(0, 0.4, 30), 0.2 + rng.uniform(0, 0.3, 30)])
    return BGTLSPosterior.from_data(D, row_var=var, prior=Normal([0.0], [[25.0]]))


def _bgtls_ls():
    S = np.diag([0.0, 0.0, 0.3])  # noise-free regressors: least squares, Gaussian kernel
    return BGTLSPosterior.from_data(_data(2), S)


def _bgtls_line():
    rng = np.random.default_rng(8)
    x = np.linspace(0, 5, 25)
    D = np.column_stack([x + 0.2 * rng.standard_normal(25), 1.0 + 0.7 * x])
    D[:, 1] += 0.3 * rng.standard_normal(25)
    var = np.column_stack([np.full(25, 0.04), np.full(25, 0.09)])
    prior = Normal([0, 0], 100 * np.eye(2))
    return BGTLSPosterior.from_data(D, row_var=var, intercept=True, prior=prior)


def _np(m):
    prior = Normal(np.zeros(m), 10 * np.eye(m))
    return NormalPriorTLSPosterior.from_data(_data(m), 0.3, prior=prior)


# name: factory, logpdf ("ok" or the error), sample ("exact" or the error), default
# interval method and the available ones (None: no interval), has laplace, direction
# ("bingham", an error, or None for no such member)
CASES = {
    "bingham": (lambda: Bingham(np.diag([-5.0, -1.0, 0.0])), "ok", "exact", None, False, None),
    "normal": (
        lambda: Normal([1.0, -1.0], [[2.0, 0.3], [0.3, 0.5]]),
        "ok", "exact", ("exact", ("exact",)), True, None,
    ),
    "normal-1d": (lambda: Normal([0.5], [[0.2]]), "ok", "exact", ("exact", ("exact",)), True, None),
    "btls-m1": (
        lambda: BTLSPosterior.from_data(_data(1), 0.3),
        "ok", "exact", ("eiv", ("eiv", "quadrature", "sample", "laplace")), True, "bingham",
    ),
    "btls-m2": (
        lambda: BTLSPosterior.from_data(_data(2), 0.3),
        "ok", "exact", ("eiv", ("eiv", "sample", "laplace")), True, "bingham",
    ),
    "normal-prior-m1": (
        lambda: _np(1),
        "ok", "exact", ("eiv", ("eiv", "quadrature", "sample", "mcmc", "laplace", "vb")), True,
        None,
    ),
    "normal-prior-m2": (
        lambda: _np(2),
        "ok", NotImplementedError, ("eiv", ("eiv", "quadrature", "mcmc", "laplace", "vb")), True,
        None,
    ),
    "normal-prior-m3": (
        lambda: _np(3),
        NotImplementedError, NotImplementedError, ("eiv", ("eiv", "mcmc", "laplace", "vb")), True,
        None,
    ),
    "bgtls-flat": (
        lambda: BGTLSPosterior.from_data(_data(2), _sigma(2)),
        ValueError, ValueError, ("eiv", ("eiv", "laplace")), True, "bingham",
    ),
    "bgtls-normal-m2": (
        lambda: _bgtls_normal(2),
        "ok", NotImplementedError, ("eiv", ("eiv", "quadrature", "mcmc", "laplace")), True,
        ValueError,
    ),
    "bgtls-normal-m3": (
        lambda: _bgtls_normal(3),
        NotImplementedError, NotImplementedError, ("eiv", ("eiv", "mcmc", "laplace")), True,
        ValueError,
    ),
    "bgtls-hetero-m1": (
        _bgtls_hetero_m1,
        "ok", "exact",
        ("eiv", ("eiv", "quadrature", "sample", "mcmc", "laplace", "structural")), True,
        ValueError,
    ),
    "bgtls-ls": (
        _bgtls_ls,
        "ok", "exact", ("exact", ("eiv", "exact", "quadrature", "sample", "mcmc", "laplace")),
        True,
        ValueError,
    ),
    "bgtls-line": (
        _bgtls_line,
        "ok", NotImplementedError,
        ("eiv", ("eiv", "quadrature", "mcmc", "laplace", "structural")), True,
        ValueError,
    ),
    "ground-truth": (lambda: ground_truth(_np(1)), "ok", "exact", None, False, None),
}
IDS = list(CASES)


def _log_density(dist):
    return dist.log_kernel


def _points(dist, n, rng):
    dim = dist.dim
    if isinstance(dist, Bingham):
        x = rng.standard_normal((n, dim))
        return x / np.linalg.norm(x, axis=1, keepdims=True)
    c = dist.mean if isinstance(dist, Normal) else dist.map() if hasattr(dist, "map") else None
    if c is None:
        c = dist.posterior.map()
    return c + 0.3 * rng.standard_normal((n, dim))


@pytest.mark.parametrize("name", IDS)
def test_properties_do_not_solve_integrate_or_sample(name, monkeypatch):
    dist = CASES[name][0]()  # built before patching: construction may solve

    class Forbidden(Exception):
        pass

    def forbid(*a, **k):
        raise Forbidden

    monkeypatch.setattr(_linalg, "damped_newton", forbid)
    # every quadrature of the distributions (Quadrature1D, marginal_log_density,
    # integrate) takes its nodes from _panel_rule
    monkeypatch.setattr(_marginals, "_panel_rule", forbid)
    monkeypatch.setattr(_marginals.Quadrature1D, "__init__", forbid)
    monkeypatch.setattr(scipy.optimize, "minimize", forbid)
    monkeypatch.setattr(np.random, "default_rng", forbid)
    for member, kind in MEMBERS[type(dist)].items():
        if kind != P:
            continue
        try:
            getattr(dist, member)
        except Forbidden:
            pytest.fail(f"{type(dist).__name__}.{member} solves, integrates or samples")
        except ValueError:
            pass  # e.g. `Omega` of a per-row posterior, `direction` with a Normal prior


@pytest.mark.parametrize("name", IDS)
def test_space_and_batched_log_density(name):
    dist = CASES[name][0]()
    assert "measure" in dist.space
    assert isinstance(dist.dim, int)
    rng = np.random.default_rng(1)
    x = _points(dist, 6, rng)
    for f in (dist.log_kernel,) + ((dist.logpdf,) if CASES[name][1] == "ok" else ()):
        batched = f(x)
        assert np.shape(batched) == (6,)
        np.testing.assert_allclose(batched, [f(xi) for xi in x], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(f(x.reshape(2, 3, -1)), batched.reshape(2, 3), rtol=1e-12)
        if dist.dim == 1:  # (n,) is n points of a one-dimensional density
            np.testing.assert_allclose(f(x[:, 0]), batched, rtol=1e-12)
        with pytest.raises(ValueError):
            f(np.full((2, dist.dim), np.nan))


def _normalisation_check(dist, rng):
    """Independent check that exp(logpdf) integrates to one."""
    if isinstance(dist, Bingham):  # uniform Monte Carlo on the sphere
        x = rng.standard_normal((400_000, dist.dim))
        x /= np.linalg.norm(x, axis=1, keepdims=True)
        v = np.exp(dist.logpdf(x)) * 4 * math.pi
        assert abs(v.mean() - 1) < 5 * v.std() / math.sqrt(v.size)
        return
    lap = dist.laplace() if hasattr(dist, "laplace") else dist.posterior.laplace()
    if dist.dim == 1:
        c, s = float(lap.mean[0]), float(lap.std[0])
        val = sum(
            integrate.quad(lambda t: float(np.exp(dist.logpdf(np.array([t])))), a, b, limit=500)[0]
            for a, b in ((-np.inf, c - 5 * s), (c - 5 * s, c + 5 * s), (c + 5 * s, np.inf))
        )
        assert val == pytest.approx(1.0, abs=1e-8)
        return
    # importance sampling from a Student-t (3 dof) on the Laplace fit
    t = stats.multivariate_t(lap.mean, 2.0 * lap.cov, df=3)
    x = t.rvs(400_000, random_state=rng)
    w = np.exp(dist.logpdf(x) - t.logpdf(x))
    assert abs(w.mean() - 1) < 5 * w.std() / math.sqrt(w.size)


@pytest.mark.parametrize("name", IDS)
def test_logpdf_normalised_or_clear_error(name):
    dist, want = CASES[name][0](), CASES[name][1]
    x = _points(dist, 5, np.random.default_rng(2))
    if want != "ok":
        with pytest.raises(want, match="log_kernel|improper"):
            dist.logpdf(x)
        return
    lz = dist.log_normalizer() if hasattr(dist, "log_normalizer") else dist.log_z
    np.testing.assert_allclose(dist.log_kernel(x) - dist.logpdf(x), lz, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(dist.pdf(x), np.exp(dist.logpdf(x)), rtol=1e-12)
    _normalisation_check(dist, np.random.default_rng(3))


def _quad_cdf(dist):
    lap = dist.laplace() if hasattr(dist, "laplace") else dist.posterior.laplace()
    c = float(lap.mean[0])

    def pdf(t):
        return float(np.exp(dist.logpdf(np.array([t]))))

    below = integrate.quad(pdf, -np.inf, c, limit=500)[0]

    def cdf(v):
        """scipy quad from the centre, one piece between consecutive sorted points."""
        v = np.atleast_1d(np.asarray(v, dtype=float))
        order = np.argsort(v)
        vs = v[order]
        k = int(np.searchsorted(vs, c))
        out = np.empty(vs.size)
        acc, prev = below, c
        for i in range(k, vs.size):
            acc += integrate.quad(pdf, prev, vs[i], limit=200)[0]
            out[i], prev = acc, vs[i]
        acc, prev = below, c
        for i in range(k - 1, -1, -1):
            acc -= integrate.quad(pdf, vs[i], prev, limit=200)[0]
            out[i], prev = acc, vs[i]
        res = np.empty(v.size)
        res[order] = out
        return res

    return cdf


@pytest.mark.parametrize("name", IDS)
def test_sample_exact_or_names_samplers_run(name):
    dist, want = CASES[name][0](), CASES[name][2]
    if want != "exact":
        with pytest.raises(want, match="samplers.run|improper"):
            dist.sample(3, rng=0)
        return
    s = dist.sample((4, 5), rng=2)
    assert s.shape == (4, 5, dist.dim)
    np.testing.assert_array_equal(s, dist.sample((4, 5), rng=2))
    assert dist.sample(rng=3).shape == (dist.dim,)
    if dist.dim == 1:
        # empirical CDF of 40,000 draws vs scipy quad at 7 points, 5 binomial SE each
        n = 40_000
        x = dist.sample((n,), rng=np.random.default_rng(4))[:, 0]
        lap = dist.laplace() if hasattr(dist, "laplace") else dist.posterior.laplace()
        u = np.array([-2.5, -1.5, -0.5, 0.0, 0.5, 1.5, 2.5])
        pts = float(lap.mean[0]) + float(lap.std[0]) * u
        F = _quad_cdf(dist)(pts)
        emp = (x[:, None] <= pts).mean(axis=0)
        assert np.all(np.abs(emp - F) < 5 * np.sqrt(F * (1 - F) / n))


@pytest.mark.parametrize("name", IDS)
def test_interval_table_default_and_shapes(name):
    dist, spec = CASES[name][0](), CASES[name][3]
    if spec is None:
        assert not hasattr(dist, "interval")
        return
    default, available = spec
    assert dist._default_interval_method() == default
    assert dist.interval_methods == available
    m = dist.dim
    for method in available:
        kw = {"rng": 0, "size": 1000} if method in ("sample", "mcmc", "structural") else {}
        lo, hi = dist.interval(0.9, method=method, **kw)
        assert lo.shape == hi.shape == (m,) and np.all(lo < hi), method
    exact = "quadrature" if "quadrature" in available else "exact" if default == "exact" else None
    if m == 1 and exact:
        lo, hi = dist.interval(0.9, method=exact)
        cdf = _quad_cdf(dist)
        np.testing.assert_allclose(cdf([lo[0], hi[0]]), [0.05, 0.95], atol=1e-7)
    for method in set(type(dist)._INTERVALS) - set(available):
        with pytest.raises(ValueError, match="does not apply"):
            dist.interval(0.9, method=method)
    with pytest.raises(ValueError, match="method"):
        dist.interval(0.9, method="magic")
    with pytest.raises(ValueError, match="confidence"):
        dist.interval(1.5)
    with pytest.warns(DeprecationWarning, match="confidence"):
        old = dist.interval(prob=0.8, method="laplace" if "laplace" in available else None)
    new = dist.interval(0.8, method="laplace" if "laplace" in available else None)
    np.testing.assert_array_equal(old, new)


@pytest.mark.parametrize("name", IDS)
def test_laplace_precision_is_minus_the_hessian(name):
    dist = CASES[name][0]()
    if not CASES[name][4]:
        assert not hasattr(dist, "laplace")
        return
    logdens = dist.log_kernel
    q = dist.laplace()
    dim = dist.dim
    mu = q.mean
    # steps from the error model (tests/_fd.py): scale = the Laplace sd of each coordinate
    ratio = abs(float(logdens(mu)))
    sd = np.sqrt(np.diag(q.cov))
    h1, h2 = central_step(sd, ratio), second_step(sd, ratio)
    fd = np.zeros((dim, dim))
    grad = np.zeros(dim)
    for i in range(dim):
        ei = np.eye(dim)[i] * h1[i]
        grad[i] = (logdens(mu + ei) - logdens(mu - ei)) / (2 * h1[i])
        ei = np.eye(dim)[i] * h2[i]
        for j in range(dim):
            ej = np.eye(dim)[j] * h2[j]
            fd[i, j] = (
                logdens(mu + ei + ej)
                - logdens(mu + ei - ej)
                - logdens(mu - ei + ej)
                + logdens(mu - ei - ej)
            ) / (4 * h2[i] * h2[j])
    scale = max(1.0, float(np.max(np.abs(fd))))
    assert np.max(np.abs(grad)) < 1e-5 * scale
    np.testing.assert_allclose(q.precision, -fd, rtol=1e-4, atol=1e-6 * scale)


@pytest.mark.parametrize("name", IDS)
def test_direction_property(name):
    dist, want = CASES[name][0](), CASES[name][5]
    if want is None:
        assert not hasattr(type(dist), "direction")
        return
    assert _kind(type(dist), "direction") == P
    if want == "bingham":
        b = dist.direction
        assert isinstance(b, Bingham) and b.dim == dist.dim + 1
        assert dist.direction is b  # cached
    else:
        with pytest.raises(want):
            _ = dist.direction


def test_deprecated_members_warn_and_agree():
    btls = CASES["btls-m2"][0]()
    with pytest.warns(DeprecationWarning, match=r"map\(jacobian=True\)"):
        np.testing.assert_array_equal(btls.mode(), btls.map(jacobian=True))
    flat = CASES["bgtls-flat"][0]()
    with pytest.warns(DeprecationWarning, match="property"):
        assert flat.direction() is flat.direction
    with pytest.warns(DeprecationWarning, match="hess_log_kernel"):
        np.testing.assert_array_equal(flat.precision(), -flat.hess_log_kernel(flat.map()))


def test_kl_of_a_distribution_with_itself_is_zero():
    for name in ("bingham", "normal"):
        d = CASES[name][0]()
        r = kl(d, d)
        assert r.method == "analytic" and abs(r.value) < 1e-12
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        kl(CASES["normal-1d"][0](), CASES["normal-prior-m1"][0]())
