"""Fault and bad-input campaign over the public API; one command, JSON result.

Every case is a small function in the registry below, classified as

* ``ok``: a valid call returned the correct result (checked against an independent
  value: a closed form, an mpmath computation, an equivariance);
* ``clear error``: an invalid call raised ``ValueError`` or ``TypeError`` whose message
  names the argument as the user wrote it (e.g. ```forgetting```, ```state['n']```);
* ``wrong``: anything else -- a bad argument accepted (silent cast, NaN, garbage), a
  valid call refused, a foreign message (numpy's, Python's) or another exception type
  from deep inside, a streaming state changed by a refused update, a hang.

Groups: numerics at the documented range (normaliser, GTLS units / scale / tiny
variances, inverse iteration), refusals of bad arguments (``tls``, ``Bingham``,
``Normal``, the posteriors' ``from_data``, the recursive constructors, ``update`` and
``from_state_dict``), and the library cases of the second hardening round (groups
``hardening: ...``: samplers and MCMC diagnostics, the recursive estimators, Bingham,
``sbc``, ``plot_sphere``, ``kl``, numbers in messages); and its numerics and posteriors
(``hardening numerics``, ``hardening posteriors``, ``hardening from_data``: the
normaliser with one eigenvalue apart at high d, units of error-free columns, near-exact
rows, MAPs at infinity, confidence levels next to 1, the intercept flag, plain words).


Usage::

    python benchmarks/faults_api.py            # -> benchmarks/results/faults_api.json
    python benchmarks/faults_api.py --group numerics --out /tmp/f.json

Adding a case: write a function and decorate it with ``@ok(group)`` (it returns
``(passed, detail)``) or ``@refuse(group, "arg")`` (it makes the bad call; the message
must contain ```arg```). Each case runs with a 120 s alarm.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib
import json
import math
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import mpmath as mp  # noqa: E402

from bingham_bayes import Bingham, Normal  # noqa: E402
from bingham_bayes.distributions.bgtls import BGTLSPosterior  # noqa: E402
from bingham_bayes.distributions.btls import (  # noqa: E402
    BTLSPosterior,
    NormalPriorTLSPosterior,
)
from bingham_bayes.recursive import (  # noqa: E402
    BRGTLS,
    IILRTLS,
    LRTLS,
    RGTLS,
    RLS,
    RTLS,
    VBRTLS,
    inverse_iteration,
)
from bingham_bayes.special import normalizer as nz  # noqa: E402

T = importlib.import_module("bingham_bayes.tls")


# ------------------------------------------------------------------ registry
@dataclass
class Case:
    name: str
    group: str
    expect: str  # "ok" or "refuse"
    arg: str | None
    fn: object
    also: tuple[str, ...] = ()


CASES: list[Case] = []


def ok(group: str):
    """Register a valid call; the function returns ``(passed, detail)``."""

    def deco(fn):
        CASES.append(Case(fn.__name__, group, "ok", None, fn))
        return fn

    return deco


def refuse(group: str, arg: str, *also: str):
    """Register a bad call; its message must name ``arg`` (and contain ``also``)."""

    def deco(fn):
        CASES.append(Case(fn.__name__, group, "refuse", arg, fn, also))
        return fn

    return deco


def add_refusal(group: str, name: str, arg: str, call, *also: str) -> None:
    """Register a bad call given as a lambda (for generated families of cases)."""
    CASES.append(Case(name, group, "refuse", arg, call, also))


def add_ok(group: str, name: str, call) -> None:
    CASES.append(Case(name, group, "ok", None, call))


class _Timeout(Exception):
    pass


def _alarm(signum, frame):  # noqa: ARG001
    raise _Timeout()


def _where(exc: BaseException) -> str:
    tb = traceback.extract_tb(exc.__traceback__)
    return f"{Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else "?"


def run_case(c: Case, timeout: int = 120) -> dict:
    t0 = time.perf_counter()
    signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(timeout)
    caught: list[str] = []
    try:
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            out = c.fn()
        caught = sorted({f"{x.category.__name__}: {str(x.message)[:120]}" for x in w})
        exc = None
    except _Timeout:
        out, exc = None, _Timeout(f"no result within {timeout} s")
    except BaseException as e:  # noqa: BLE001 - classifying is the point
        out, exc = None, e
    finally:
        signal.alarm(0)
    dt = time.perf_counter() - t0
    if c.expect == "ok":
        if exc is not None:
            cls = "wrong"
            detail = f"valid call raised {type(exc).__name__} at {_where(exc)}: {str(exc)[:300]}"
        else:
            passed, detail = out
            cls = "ok" if passed else "wrong"
    else:
        if exc is None:
            cls, detail = "wrong", f"accepted; returned {_short(out)}"
        elif isinstance(exc, (ValueError, TypeError)):
            msg = str(exc)
            named = f"`{c.arg}`" in msg and all(a in msg for a in c.also)
            cls = "clear error" if named else "wrong"
            detail = f"{type(exc).__name__} at {_where(exc)}: {msg[:300]}"
            if not named:
                want = " and ".join([f"`{c.arg}`", *c.also])
                detail = f"message does not name {want}; " + detail
        else:
            cls = "wrong"
            detail = f"{type(exc).__name__} at {_where(exc)}: {str(exc)[:300]}"
    return {
        "name": c.name,
        "group": c.group,
        "expect": c.expect,
        "class": cls,
        "detail": detail,
        "warnings": caught,
        "seconds": round(dt, 4),
    }


def _short(x) -> str:
    s = repr(x)
    return s if len(s) < 160 else s[:157] + "..."


# ------------------------------------------------------------------ fixtures
def _data(N=60, m=2, seed=0, s=0.1):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(N, m))
    theta = np.linspace(1.0, 2.0, m)
    D = np.column_stack([X, X @ theta])
    return D + s * rng.normal(size=D.shape)


def _intercept_data(seed=5, N=300):
    rng = np.random.default_rng(seed)
    u = rng.uniform(-2, 2, N)
    xb = rng.normal(size=(N, 2)) @ np.array([[1.0, 0.4], [0.0, 0.8]])
    theta = np.array([0.7, -1.2, 2.0, 0.5])
    S22 = np.array([[0.09, 0.02, 0.01], [0.02, 0.04, -0.005], [0.01, -0.005, 0.06]])
    eps = rng.multivariate_normal(np.zeros(3), S22, N)
    D = np.c_[np.ones(N), u, xb + eps[:, :2], np.c_[np.ones(N), u, xb] @ theta + eps[:, 2]]
    S = np.zeros((5, 5))
    S[2:, 2:] = S22
    return D, S


def _mp_gtls(D, S, dps=50):
    """50-digit pencil solution (exact elimination of zero-variance columns)."""
    with mp.workdps(dps):
        N, n = D.shape
        Dm = mp.matrix(D.tolist())
        C = mp.matrix(n, n)
        for i in range(n):
            for j in range(i, n):
                C[i, j] = C[j, i] = mp.fsum(Dm[k, i] * Dm[k, j] for k in range(N))
        ex = [j for j in range(n) if S[j, j] == 0]
        ns = [j for j in range(n) if S[j, j] != 0]

        def sub(M, r, c):
            out = mp.matrix(len(r), len(c))
            for a, i in enumerate(r):
                for b, j in enumerate(c):
                    out[a, b] = M[i, j]
            return out

        K = sub(C, ns, ns)
        if ex:
            G = mp.inverse(sub(C, ex, ex)) * sub(C, ex, ns)
            K = K - sub(C, ns, ex) * G
        L = mp.cholesky(mp.matrix([[mp.mpf(float(S[i, j])) for j in ns] for i in ns]))
        Li = mp.inverse(L)
        ev, Q = mp.eigsy(Li * K * Li.T)
        k = min(range(len(ns)), key=lambda i: ev[i])
        a = Li.T * mp.matrix([Q[i, k] for i in range(len(ns))])
        t = [mp.mpf(0)] * n
        for p, j in enumerate(ns):
            t[j] = a[p]
        if ex:
            b = -(G * a)
            for p, j in enumerate(ex):
                t[j] = b[p]
        return np.array([float(-t[j] / t[-1]) for j in range(n - 1)])


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-300)))


def _log_area(d) -> float:
    with mp.workdps(30):
        return float(mp.log(2) + mp.mpf(d) / 2 * mp.log(mp.pi) - mp.loggamma(mp.mpf(d) / 2))


def _two_level(d, k, a) -> float:
    with mp.workdps(30):
        val = mp.hyp1f1(mp.mpf(d - k) / 2, mp.mpf(d) / 2, -mp.mpf(a))
        return _log_area(d) + float(mp.log(val))


NORMALIZER_TOL = lambda ref: 1e-12 + 1e-15 * abs(ref)  # noqa: E731 (documented accuracy)


# ------------------------------------------------------------------ numerics
for _d in (2, 3, 5, 10, 12, 20, 30, 50, 100, 200, 500, 1000):

    def _uniform(d=_d):
        ref = _log_area(d)
        err = abs(nz.log_normalizer_contour(np.zeros(d)) - ref)
        return err < NORMALIZER_TOL(ref), f"|log c(0) - log|S^{d - 1}|| = {err:.2e}"

    add_ok("numerics", f"normalizer_uniform_d{_d}", _uniform)

for _d, _k, _a in [(5, 1, 30.0), (20, 1, 30.0), (50, 2, 150.0), (100, 50, 9.0), (200, 1, 30.0),
                   (500, 250, 1e4), (1000, 1, 1e8), (3, 2, 1e8), (10, 9, 0.7)]:  # fmt: skip

    def _kummer(d=_d, k=_k, a=_a):
        lam = np.r_[np.zeros(k), np.full(d - k, -a)]
        ref = _two_level(d, k, a)
        err = abs(nz.log_normalizer_contour(lam) - ref)
        return err < NORMALIZER_TOL(ref), f"vs 1F1 closed form: {err:.2e}"

    add_ok("numerics", f"normalizer_two_level_d{_d}_k{_k}_a{_a:g}", _kummer)


@ok("numerics")
def bingham_class_normalizer_d40():
    b = Bingham(np.zeros((40, 40)))
    err = abs(b.log_normalizer() - _log_area(40))
    return err < 1e-12, f"Bingham(0).log_normalizer() error {err:.2e}"


@refuse("numerics", "lam")
def normalizer_outside_range():
    return nz.log_normalizer(np.zeros(5000))


@ok("numerics")
def gtls_intercept_vs_mpmath():
    D, S = _intercept_data()
    e = _rel(T.gtls(D, S), _mp_gtls(D, S))
    return e < 1e-12, f"rel. error vs 50-digit pencil {e:.1e}"


for _c, _shift in ((1e6, 0.0), (1.0, 400.0), (1e-6, 0.0)):

    def _units(c=_c, shift=_shift):
        D, S = _intercept_data()
        D2 = D.copy()
        D2[:, 1] = c * D[:, 1] + shift
        e = _rel(T.gtls(D2, S), _mp_gtls(D2, S))
        return e < 1e-12, f"u -> {c:g} u + {shift:g}: rel. error vs 50-digit pencil {e:.1e}"

    add_ok("numerics", f"gtls_error_free_units_c{_c:g}_shift{_shift:g}", _units)


@ok("numerics")
def gtls_ols_x_in_1e6():
    rng = np.random.default_rng(11)
    x = rng.normal(size=100)
    y = 0.3 + 2.0 * x + 0.1 * rng.normal(size=100)
    X = np.c_[np.ones(100), 1e6 * x]
    e = _rel(T.gtls(np.c_[X, y], np.diag([0.0, 0.0, 1.0])), np.linalg.lstsq(X, y, rcond=None)[0])
    return e < 1e-12, f"vs lstsq {e:.1e}"


for _scale in (1e200, 1e-200):
    for _reg in (False, True):

        def _scaled(scale=_scale, reg=_reg):
            D, S = _intercept_data()
            if reg:
                S = np.diag([0.01, 0.01, 0.09, 0.04, 0.06])
            got = T.gtls(D * scale, S)
            e = _rel(got, T.gtls(D, S))
            return bool(np.all(np.isfinite(got))) and e < 1e-12, f"rel. difference {e:.1e}"

        add_ok("numerics", f"gtls_D_times_{_scale:g}_{'regular' if _reg else 'singular'}", _scaled)


for _v in (1e-17, 1e-15, 1e-11, 1e-6):

    def _tiny(v=_v):
        D, S = _intercept_data()
        S1 = S.copy()
        S1[1, 1] = v
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            got = T.gtls(D, S1)
        e = _rel(got, _mp_gtls(D, S1))
        return e < 1e-12, f"Var(u) = {v:g}: rel. error vs 50-digit pencil {e:.1e}"

    add_ok("numerics", f"gtls_tiny_variance_{_v:g}", _tiny)


@ok("numerics")
def inverse_iteration_exactly_singular():
    rng = np.random.default_rng(3)
    x = rng.normal(size=20)
    D = np.column_stack([x, x, rng.normal(size=20)])
    res = inverse_iteration(D.T @ D, np.ones(3))
    null = np.array([1.0, -1.0, 0.0]) / math.sqrt(2)
    e = min(np.linalg.norm(res.vector - null), np.linalg.norm(res.vector + null))
    return res.converged and e < 1e-12, f"distance to the null vector {e:.1e}"


@ok("numerics")
def posteriors_one_row_with_proper_prior():
    # with a proper prior any number of rows is a valid posterior
    D = _data(N=1, m=2)
    NormalPriorTLSPosterior.from_data(D, 0.01, np.zeros(2), np.eye(2))
    return True, "accepted"


@ok("numerics")
def bgtls_one_row_with_proper_prior():
    D = _data(N=1, m=2)
    BGTLSPosterior.from_data(D, 0.01 * np.eye(3), prior=Normal(np.zeros(2), np.eye(2)))
    return True, "accepted"


@ok("numerics")
def posteriors_zero_rows_with_proper_prior():
    NormalPriorTLSPosterior.from_data(np.zeros((0, 3)), 0.01, np.zeros(2), np.eye(2))
    return True, "accepted"


@ok("numerics")
def bgtls_zero_rows_with_proper_prior():
    prior = Normal(np.zeros(2), np.eye(2))
    BGTLSPosterior.from_data(np.zeros((0, 3)), 0.01 * np.eye(3), prior=prior)
    return True, "accepted"


# ------------------------------------------------------------------ tls refusals
_D = _data()
_S = 0.01 * np.eye(3)
for _name, _arg, _call in [
    ("tls_complex", "D", lambda: T.tls(_D + 1j)),
    ("tls_strings", "D", lambda: T.tls(_D.astype(str))),
    ("tls_nan", "D", lambda: T.tls(np.where(np.eye(60, 3) > 0, np.nan, _D))),
    ("tls_1d", "D", lambda: T.tls(_D[:, 0])),
    ("tls_one_column", "D", lambda: T.tls(_D[:, :1])),
    ("tls_rtol_str", "rtol", lambda: T.tls(_D, rtol="1e-10")),
    ("gtls_complex_D", "D", lambda: T.gtls(_D + 1j, _S)),
    ("gtls_complex_Sigma", "Sigma", lambda: T.gtls(_D, _S + 0j)),
    ("gtls_Sigma_shape", "Sigma", lambda: T.gtls(_D, np.eye(2))),
    ("gtls_Sigma_indefinite", "Sigma", lambda: T.gtls(_D, np.diag([1.0, -1.0, 1.0]))),
    ("gtls_Sigma_nonsymmetric", "Sigma", lambda: T.gtls(_D, np.triu(np.ones((3, 3))))),
    ("gtls_Sigma_zero", "Sigma", lambda: T.gtls(_D, np.zeros((3, 3)))),
    ("gtls_Sigma_nan", "Sigma", lambda: T.gtls(_D, np.full((3, 3), np.nan))),
    ("gtls_weights_zero", "weights", lambda: T.gtls(_D, _S, weights=np.zeros(60))),
    ("gtls_weights_negative", "weights", lambda: T.gtls(_D, _S, weights=-np.ones(60))),
    ("gtls_weights_shape", "weights", lambda: T.gtls(_D, _S, weights=np.ones(5))),
    ("gtls_weights_complex", "weights", lambda: T.gtls(_D, _S, weights=np.ones(60) + 0j)),
    ("gtls_weights_one_row", "weights", lambda: T.gtls(_D, _S, weights=np.eye(60)[0])),
    ("gtls_method", "method", lambda: T.gtls(_D, _S, method="svd")),
    ("gtls_rtol_none", "rtol", lambda: T.gtls(_D, _S, rtol=None)),
    ("gtls_rows_Sigma_shape", "Sigma", lambda: T.gtls(_D, np.ones((5, 3, 3)))),
    ("gtls_gleser_singular", "Sigma", lambda: T.gtls(_D, np.diag([0.0, 1, 1]), method="gleser")),
    ("gtls_dependent_error_free", "D",
     lambda: T.gtls(np.c_[_D[:, :1], _D], np.diag([0, 0, 1, 1.0]))),
    ("ls_complex", "X", lambda: T.ls(_D[:, :2] + 0j, _D[:, 2])),
    ("ls_y_shape", "y", lambda: T.ls(_D[:, :2], _D[:3, 2])),
    ("corrected_data_theta_shape", "theta", lambda: T.corrected_data(_D, [1.0])),
    ("nearest_pd_rtol", "rtol", lambda: T.nearest_pd(np.eye(2), rtol=2.0)),
]:  # fmt: skip
    add_refusal("tls", _name, _arg, _call)


# ------------------------------------------------------------------ Bingham
_B = Bingham(np.diag([-5.0, -1.0, 0.0]))
for _name, _arg, _call in [
    ("bingham_complex", "A", lambda: Bingham(np.diag([-5 + 2j, -1, 0]))),
    ("bingham_nonsymmetric", "A", lambda: Bingham(np.triu(np.ones((3, 3))))),
    ("bingham_nan", "A", lambda: Bingham(np.diag([np.nan, 0.0, 0.0]))),
    ("bingham_1x1", "A", lambda: Bingham(np.eye(1))),
    ("bingham_1d", "A", lambda: Bingham(np.ones(3))),
    ("bingham_strings", "A", lambda: Bingham(np.eye(3).astype(str))),
    ("bingham_sample_rng_str", "rng", lambda: _B.sample(5, rng="seed")),
    ("bingham_sample_rng_float", "rng", lambda: _B.sample(5, rng=1.5)),
    ("bingham_sample_rng_negative", "rng", lambda: _B.sample(5, rng=-1)),
    ("bingham_sample_shape_negative", "shape", lambda: _B.sample(-1)),
    ("bingham_sample_shape_str", "shape", lambda: _B.sample("5")),
    ("bingham_sample_method", "method", lambda: _B.sample(5, method="gibbs")),
    ("bingham_logpdf_not_unit", "x", lambda: _B.logpdf([1.0, 1.0, 0.0])),
    ("bingham_logpdf_dim", "x", lambda: _B.logpdf([1.0, 0.0])),
    ("bingham_logpdf_complex", "x", lambda: _B.logpdf(np.array([1, 0, 0j]))),
    ("bingham_log_normalizer_method", "method", lambda: _B.log_normalizer(method="quad")),
    ("bingham_log_normalizer_mc_rng", "rng", lambda: _B.log_normalizer(method="mc", rng="x")),
    ("bingham_fit_not_unit", "X", lambda: Bingham.fit(np.ones((10, 3)))),
    ("bingham_fit_weights_negative", "weights",
     lambda: Bingham.fit(np.eye(3), weights=-np.ones(3))),
    ("bingham_kl_other", "other", lambda: _B.kl(Normal(np.zeros(3), np.eye(3)))),
    ("bingham_spread_beyond_contour", "A", lambda: Bingham(np.diag([-1e200, -1.0, 0.0]))),
    ("normalizer_spread_beyond_contour", "lam",
     lambda: nz.log_normalizer(np.array([-1e200, -1.0, 0.0]))),
]:  # fmt: skip
    add_refusal("Bingham", _name, _arg, _call)


@ok("Bingham")
def bingham_d2_any_spread():
    """d = 2 closed form at spreads where scipy's ive is NaN: finite, mpmath value."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # beyond the verified range 1e10
        got = Bingham(np.diag([-1e12, 0.0])).log_normalizer()
    a = mp.mpf(1e12) / 2
    with mp.workdps(60):
        ref = float(mp.log(2 * mp.pi) + mp.log(mp.besseli(0, a)) - a)
    return abs(got - ref) < 1e-12 * abs(ref) + 1e-12, f"{got!r} vs {ref!r}"


# ------------------------------------------------------------------ Normal
_N = Normal(np.zeros(2), np.eye(2))
for _name, _arg, _call in [
    ("normal_complex_mean", "mean", lambda: Normal(np.zeros(2) + 1j, np.eye(2))),
    ("normal_cov_indefinite", "cov", lambda: Normal(np.zeros(2), np.diag([1.0, -1.0]))),
    ("normal_cov_shape", "cov", lambda: Normal(np.zeros(2), np.eye(3))),
    ("normal_cov_nan", "cov", lambda: Normal(np.zeros(2), np.full((2, 2), np.nan))),
    ("normal_mean_strings", "mean", lambda: Normal(["0", "0"], np.eye(2))),
    ("normal_sample_rng_str", "rng", lambda: _N.sample(3, rng="seed")),
    ("normal_sample_shape", "shape", lambda: _N.sample(-2)),
    ("normal_logpdf_shape", "x", lambda: _N.logpdf(np.zeros(3))),
    ("normal_interval_confidence", "confidence", lambda: _N.interval(confidence=1.5)),
    ("normal_interval_confidence_str", "confidence", lambda: _N.interval(confidence="0.9")),
]:  # fmt: skip
    add_refusal("Normal", _name, _arg, _call)


# ------------------------------------------------------------------ posteriors' from_data
_D3 = _data(N=40, m=2)
BG, BT, NP = BGTLSPosterior.from_data, BTLSPosterior.from_data, NormalPriorTLSPosterior.from_data
for _name, _arg, _call, *_also in [
    ("bgtls_complex_D", "D", lambda: BG(_D3 + 1j, _S)),
    ("bgtls_Sigma_size_names_D_size", "Sigma", lambda: BG(_D3, np.eye(2)), "(3, 3)"),
    ("bgtls_Sigma_indefinite", "Sigma", lambda: BG(_D3, np.diag([1, -1, 1.0]))),
    ("bgtls_forgetting_str", "forgetting", lambda: BG(_D3, _S, forgetting="0.9x")),
    ("bgtls_forgetting_2", "forgetting", lambda: BG(_D3, _S, forgetting=2.0)),
    ("bgtls_prior_positive", "prior", lambda: BG(_D3, _S, prior=np.eye(3))),
    ("bgtls_too_few_rows_flat", "D", lambda: BG(_D3[:1], _S)),
    ("btls_noise_var_list", "noise_var", lambda: BT(_D3, [0.01, 0.02])),
    ("btls_noise_var_array", "noise_var", lambda: BT(_D3, np.ones(3))),
    ("btls_noise_var_str", "noise_var", lambda: BT(_D3, "0.01")),
    ("btls_noise_var_negative", "noise_var", lambda: BT(_D3, -1.0)),
    ("btls_complex_D", "D", lambda: BT(_D3 + 1j, 0.01)),
    ("btls_prior_shape", "prior", lambda: BT(_D3, 0.01, prior=np.eye(2))),
    ("nptls_noise_var_array", "noise_var", lambda: NP(_D3, np.ones(2), np.zeros(2), np.eye(2))),
    ("nptls_prior_cov_indefinite", "prior_cov", lambda: NP(_D3, 0.01, np.zeros(2), -np.eye(2))),
    ("nptls_prior_mean_shape", "prior_mean", lambda: NP(_D3, 0.01, np.zeros(3), np.eye(2))),
]:  # fmt: skip
    add_refusal("posteriors", _name, _arg, _call, *_also)


# ------------------------------------------------------------------ recursive estimators
def _spd(n, seed=3):
    A = np.random.default_rng(seed).normal(size=(n, n))
    return A @ A.T / n + 0.3 * np.eye(n)


FACTORIES = {
    "RLS": lambda **kw: RLS(2, noise_var=0.5, **kw),
    "RTLS": lambda **kw: RTLS(2, **kw),
    "RGTLS": lambda **kw: RGTLS(_spd(3), **kw),
    "BRGTLS": lambda **kw: BRGTLS(_spd(3), prior=-0.5 * np.eye(3), **kw),
    "IILRTLS": lambda **kw: IILRTLS(2, noise_var=0.5, **kw),
    "LRTLS": lambda **kw: LRTLS(np.ones(2), 10.0 * np.eye(2), noise_var=0.5, **kw),
    "VBRTLS": lambda **kw: VBRTLS(np.ones(1), 10.0 * np.eye(1), noise_var=0.5, **kw),
}
_M = {"VBRTLS": 1}

for _alg, _make in FACTORIES.items():
    for _bad in ("0.9x", None, "0.9", True, 2.0, 0.0, float("nan"), 0.9 + 0j, [0.9]):
        add_refusal(
            "recursive constructors",
            f"{_alg}_forgetting_{_bad!r}",
            "forgetting",
            lambda make=_make, bad=_bad: make(forgetting=bad),
        )

def _lr(**kw):
    return LRTLS([0.0], [[1.0]], noise_var=1.0, **kw)


def _inf_row(m):
    return np.full((1, m + 1), np.inf)


for _name, _arg, _call in [
    ("RLS_m_bool", "m", lambda: RLS(True)),
    ("RLS_m_float", "m", lambda: RLS(2.0)),
    ("RLS_m_negative", "m", lambda: RLS(-7)),
    ("RTLS_m_bool", "m", lambda: RTLS(True)),
    ("IILRTLS_m_bool", "m", lambda: IILRTLS(True, noise_var=1.0)),
    ("RLS_noise_var_array", "noise_var", lambda: RLS(2, noise_var=np.ones(2))),
    ("RLS_noise_var_str", "noise_var", lambda: RLS(2, noise_var="0.1")),
    ("IILRTLS_noise_var_array", "noise_var", lambda: IILRTLS(2, noise_var=np.ones(3))),
    ("LRTLS_noise_var_complex", "noise_var", lambda: LRTLS([0.0], [[1.0]], noise_var=1 + 1j)),
    ("RLS_theta0_complex", "theta0", lambda: RLS(2, theta0=[1 + 1j, 0.0])),
    ("RLS_P0_negative", "P0", lambda: RLS(2, P0=-1.0)),
    ("RGTLS_Sigma_complex", "Sigma", lambda: RGTLS(np.eye(3) + 0j)),
    ("RGTLS_Sigma_exact_output", "Sigma", lambda: RGTLS(np.diag([1.0, 0.0]))),
    ("BRGTLS_prior_positive", "prior", lambda: BRGTLS(np.eye(3), prior=np.eye(3))),
    ("RTLS_forget_prior_int", "forget_prior", lambda: RTLS(2, forget_prior=1)),
    ("LRTLS_iota_str", "iota", lambda: _lr(iota="2")),
    ("LRTLS_i_max_bool", "i_max", lambda: _lr(i_max=True)),
    ("LRTLS_damping_bounds_scalar", "damping_bounds", lambda: _lr(damping_bounds=1.0)),
    ("LRTLS_prior_cov_indefinite", "prior_cov", lambda: LRTLS([0.0], [[-1.0]], noise_var=1.0)),
    ("LRTLS_prior_mean_complex", "prior_mean", lambda: LRTLS([1j], [[1.0]], noise_var=1.0)),
    ("VBRTLS_m5", "prior_mean", lambda: VBRTLS(np.zeros(5), np.eye(5), noise_var=1.0)),
]:  # fmt: skip
    add_refusal("recursive constructors", _name, _arg, _call)


def _fed(alg):
    m = _M.get(alg, 2)
    est = FACTORIES[alg](forgetting=0.99)
    est.update_many(_data(N=20, m=m, seed=6))
    return est, m


def _state_unchanged_refusal(alg, bad_call, arg):
    """A refused update must leave the state bit-identical (else: wrong)."""

    def call():
        est, m = _fed(alg)
        before = est.state_dict()
        try:
            bad_call(est, m)
        finally:
            after = est.state_dict()
            same = all(
                np.array_equal(before[k], after[k], equal_nan=True)
                if isinstance(before[k], np.ndarray)
                else before[k] == after[k] or (before[k] != before[k] and after[k] != after[k])
                for k in before
            )
            if not same:
                raise AssertionError(f"the refused update changed the state of {alg}")

    return call


for _alg in FACTORIES:
    for _name, _arg, _bad in [
        ("nan", "d", lambda est, m: est.update(np.r_[np.full(m, 1.0), np.nan])),
        ("short", "d", lambda est, m: est.update(np.ones(m))),
        ("complex", "d", lambda est, m: est.update(np.ones(m + 1) + 1j)),
        ("text", "d", lambda est, m: est.update(["a"] * (m + 1))),
        ("block_nan", "D", lambda est, m: est.update_many(np.r_[np.ones((3, m + 1)), _inf_row(m)])),
        ("block_shape", "D", lambda est, m: est.update_many(np.ones((3, m + 2)))),
    ]:  # fmt: skip
        add_refusal(
            "recursive update",
            f"{_alg}_update_{_name}",
            _arg,
            _state_unchanged_refusal(_alg, _bad, _arg),
        )


def _restore(alg, key, value):
    def call():
        est, _ = _fed(alg)
        state = est.state_dict()
        state[key] = value(state[key]) if callable(value) else value
        return type(est).from_state_dict(state)

    return call


def _neg_pd(a):
    a = a.copy()
    a[0, 0] = -1.0
    return a


for _alg in FACTORIES:
    _keys = set(_fed(_alg)[0].state_dict())
    for _key, _value, _label in [
        ("forgetting", 2.0, "2"),
        ("forgetting", "0.9", "str"),
        ("forgetting", float("nan"), "nan"),
        ("theta", lambda t: np.full_like(t, np.nan), "nan"),
        ("n", -7, "negative"),
        ("n", 2.5, "float"),
        ("forget_prior", "no", "str"),
        ("noise_var", -1.0, "negative"),
        ("P", _neg_pd, "indefinite"),
        ("R", _neg_pd, "indefinite"),
        ("cov", _neg_pd, "indefinite"),
        ("Sigma", _neg_pd, "indefinite"),
        ("damping", 0.0, "outside_bounds"),
        ("i_max", 0, "zero"),
    ]:
        if _key in _keys:
            add_refusal(
                "state restores",
                f"{_alg}_restore_{_key}_{_label}",
                f"state[{_key!r}]",
                _restore(_alg, _key, _value),
            )
    add_refusal(
        "state restores", f"{_alg}_restore_not_a_mapping", "state",
        lambda make=FACTORIES[_alg]: type(make()).from_state_dict([1, 2]),
    )  # fmt: skip
    add_refusal(
        "state restores", f"{_alg}_restore_wrong_algorithm", "state",
        lambda alg=_alg: type(_fed(alg)[0]).from_state_dict(
            _fed("RLS" if alg != "RLS" else "RTLS")[0].state_dict()
        ),
    )  # fmt: skip

    def _roundtrip(alg=_alg):
        est, m = _fed(alg)
        with tempfile.TemporaryDirectory() as tmp:
            np.savez(Path(tmp) / "s.npz", **est.state_dict())
            with np.load(Path(tmp) / "s.npz") as f:
                back = type(est).from_state_dict(dict(f))
        D = _data(N=10, m=m, seed=9)
        a, b = est.update_many(D).estimate, back.update_many(D).estimate
        return bool(np.array_equal(a, b)), "continued bit-identically after an NPZ round trip"

    add_ok("state restores", f"{_alg}_restore_npz_roundtrip", _roundtrip)


# ------------------------------------------------------------------ hardening: library
def _register_hardening_library() -> None:
    """Cases of the second hardening round in the library (not the posteriors' numerics
    and not the command line): samplers and MCMC diagnostics, the recursive estimators'
    damping, iteration bound and states, Bingham, ``sbc``, ``plot_sphere``, ``kl`` and the
    way messages show numbers. Groups ``hardening: ...``."""
    import bingham_bayes
    import samplers
    from bingham_bayes import kl, simulate_eiv
    from bingham_bayes.approx.sbc import EIVModel, sbc
    from bingham_bayes.distributions import _interface

    # () where the warning does not exist (a campaign of an earlier commit): no match
    MCMCConvergenceWarning = getattr(bingham_bayes, "MCMCConvergenceWarning", ())  # noqa: N806
    g_s, g_r, g_o = "hardening: samplers+MCMC", "hardening: recursive", "hardening: other"
    per_point = lambda x: -0.5 * x @ x  # noqa: E731
    batched = lambda x: -0.5 * np.sum(x * x, axis=1)  # noqa: E731
    rows_01 = lambda x: -0.5 * (x[0] ** 2 + x[1] ** 2)  # noqa: E731 (per point; reads rows)

    def run(logp, m=2, **kw):
        opts = dict(kernel=samplers.rwm.kernel(), chains=4, draws=20, warmup=20, progress=False)
        return samplers.run(logp, np.zeros(m), **{**opts, **kw})

    for name, arg, call, also in [
        ("run_var_names_chain_draw", "var_names",
         lambda: run(per_point, var_names=["chain", "draw"]), ()),
        ("run_var_names_str_draw", "var_names", lambda: run(per_point, m=1, var_names="draw"), ()),
        ("run_rng_random_state", "rng", lambda: run(per_point, rng=np.random.RandomState(0)), ()),
        ("run_vectorized_per_point", "logdensity", lambda: run(per_point, vectorized=True),
         ("vectorized=False",)),
        ("run_vectorized_per_point_rows", "logdensity", lambda: run(rows_01, m=4, vectorized=True),
         ("vectorized=False",)),
        ("run_batched_not_vectorized", "logdensity", lambda: run(batched, vectorized=False),
         ("vectorized=True",)),
    ]:  # fmt: skip
        add_refusal(g_s, name, arg, call, *also)

    def _npt(N, seed=0):
        D = simulate_eiv([1.5], N, Sigma=0.25 * np.eye(2), rng=seed)
        return NormalPriorTLSPosterior.from_data(D, 0.25, prior=Normal([0.0], [[100.0]]))

    def mcmc_n3_warns():
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            _npt(3).interval(0.95, method="mcmc", rng=0)
        hit = [x for x in w if issubclass(x.category, MCMCConvergenceWarning)]
        ok_ = bool(hit) and "`theta0`: R-hat" in str(hit[0].message)
        return ok_, "N = 3: MCMCConvergenceWarning naming theta0" if ok_ else "no diagnostic"

    def mcmc_carries_diagnostics():
        post = _npt(200)
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            idata = _interface.run_mcmc(post.log_kernel, post.laplace(), draws=8000, rng=0,
                                        var_names=["theta0"])  # fmt: skip
        a = getattr(idata, "attrs", {})
        ok_ = "rhat_max" in a and a["rhat_max"] <= 1.01 and not any(
            issubclass(x.category, MCMCConvergenceWarning) for x in w
        )
        got = f"rhat_max {a.get('rhat_max')}, ess_bulk_min {a.get('ess_bulk_min')}"
        return ok_, "N = 200: attrs " + got

    add_ok(g_s, "mcmc_interval_n3_warns", mcmc_n3_warns)
    add_ok(g_s, "mcmc_output_carries_rhat_ess", mcmc_carries_diagnostics)

    # recursive: LM from a far prior mean, the iteration bound, states
    D40 = simulate_eiv([1.0, 2.0], 40, Sigma=0.01, rng=0)
    post40 = NormalPriorTLSPosterior.from_data(D40, 0.01, prior=Normal(np.zeros(2), np.eye(2)))

    def lrtls_far_prior():
        est = LRTLS(np.zeros(2), np.eye(2), noise_var=0.01).update_many(D40)
        lap = post40.laplace()
        z = np.abs(est.estimate - lap.mean) / lap.std
        return bool(np.all(z < 0.01)), f"estimate {est.estimate}, batch mode {lap.mean}, |d|/sd {z}"

    def vbrtls_far_prior():
        # VBRTLS makes no step where its negative ELBO is not convex at the mean; the
        # stall at a far prior mean is named (VBConvergenceWarning), never silent
        from bingham_bayes import VBConvergenceWarning

        D = simulate_eiv([2.0], 40, Sigma=0.01, rng=0)
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            est = VBRTLS([0.0], [[1.0]], noise_var=0.01).update_many(D)
        said = any(issubclass(x.category, VBConvergenceWarning) for x in w)
        return said, f"estimate {est.estimate}; stall named: {said}"

    def lrtls_i_max_huge():
        est = LRTLS(np.zeros(2), np.eye(2), noise_var=0.01, i_max=10**9).update_many(D40)
        z = np.abs(est.estimate - post40.map()) / post40.laplace().std
        return bool(np.all(z < 1e-6)), f"returned; |estimate - MAP| / sd = {z}"

    def rls_states_compare_equal():
        a, b = RLS(2).state_dict(), RLS(2).state_dict()
        same = all(np.array_equal(a[k], b[k]) for k in a)
        back = RLS.from_state_dict(a).state_dict()
        same = same and all(np.array_equal(a[k], back[k]) for k in a)
        return same, f"noise_var {a['noise_var']!r}"

    def rtls_made_states_restore():
        est = RTLS(2, P0=1e300)
        try:
            with np.errstate(all="ignore"):
                est.update_many(np.ones((2, 3)))
        except FloatingPointError:
            pass
        state = est.state_dict()
        back = RTLS.from_state_dict(state).state_dict()
        return all(np.array_equal(state[k], back[k]) for k in state), "P0 = 1e300 state restores"

    def rgtls_sigma_units():
        S = _spd(3)
        ref = RGTLS(S).update_many(_data(N=100, m=2, seed=4)).estimate
        out = {c: RGTLS(c * S).update_many(_data(N=100, m=2, seed=4)).estimate
               for c in (1e-300, 1e300, 4e307)}  # fmt: skip
        err = max(_rel(v, ref) for v in out.values())
        return err < 1e-12, f"largest relative change {err:.2g} over Sigma x 1e-300 .. 4e307"

    def brgtls_sigma_1e300():
        S = _spd(3)
        D = _data(N=100, m=2, seed=4)
        ref = BRGTLS(S).update_many(D)
        est = BRGTLS(1e300 * S).update_many(D)
        err = max(_rel(est.estimate, ref.estimate), _rel(est.precision * 1e300, ref.precision))
        return err < 1e-10, f"relative change {err:.2g} (estimate, precision x 1e300)"

    def _rtls_state(scale):
        state = RTLS(2).update_many(_data(N=10, m=2, seed=1)).state_dict()
        return RTLS.from_state_dict({**state, "Sigma": scale * state["Sigma"]})

    for name, fn in [
        ("LRTLS_far_prior_mean_default_settings", lrtls_far_prior),
        ("VBRTLS_far_prior_mean_default_settings", vbrtls_far_prior),
        ("LRTLS_i_max_1e9_returns_the_mode", lrtls_i_max_huge),
        ("RLS_states_without_noise_var_compare_equal", rls_states_compare_equal),
        ("RTLS_P0_1e300_state_restores", rtls_made_states_restore),
        ("RGTLS_any_units_of_Sigma", rgtls_sigma_units),
        ("BRGTLS_Sigma_1e300", brgtls_sigma_1e300),
    ]:
        add_ok(g_r, name, fn)
    for name, arg, call in [
        ("RTLS_P0_1e308", "P0", lambda: RTLS(2, P0=1e308)),
        ("RLS_P0_1e-320", "P0", lambda: RLS(2, P0=1e-320)),
        ("IILRTLS_shift_1e-320", "shift", lambda: IILRTLS(2, noise_var=1.0, shift=1e-320)),
        ("RTLS_restore_Sigma_1e308", "state['Sigma']", lambda: _rtls_state(1e308)),
        ("RTLS_restore_Sigma_2", "state['Sigma']", lambda: _rtls_state(2.0)),
    ]:
        add_refusal(g_r, name, arg, call)

    # Bingham, sbc, plots, kl, numbers in messages
    b3 = Bingham(np.diag([-60.0, -10.0, 0.0]))

    def plot_transposed():
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        try:
            return b3.plot_sphere(samples=b3.sample((50,), rng=0).T)
        finally:
            plt.close("all")

    model = EIVModel(np.diag([-2.0, 0.0]), n_rows=20, noise_var=0.5, signal_var=4.0)

    def nan_draws(D):
        x = np.random.default_rng(0).normal(size=(199, 1))
        x[3, 0] = np.nan
        return x

    for name, arg, call, also in [
        ("Bingham_spread_overflows", "A", lambda: Bingham(np.diag([1.7e308, -1.7e308])), ()),
        ("Bingham_mh_burn_2.5", "burn", lambda: _B.sample(3, method="mh", burn=2.5), ()),
        ("plot_sphere_transposed_samples", "samples", plot_transposed, ("transposed",)),
        ("kl_bingham_dims", "p", lambda: kl(Bingham(np.diag([-1.0, 0.0])), _B), ("`q`",)),
        ("kl_normal_dims", "p", lambda: kl(_N, Normal([0.0], [[1.0]])), ("`q`",)),
        ("sbc_nan_draws", "approximation",
         lambda: sbc(nan_draws, model, n_sims=100, bins=10, rng=0), ()),
        ("message_nan_entry_plain", "theta0", lambda: RLS(2, theta0=[np.nan, 0.0]), ("is nan",)),
        ("message_nan_scalar_plain", "forgetting", lambda: RLS(2, forgetting=np.float64("nan")),
         ("got nan",)),
        ("message_float64_count_plain", "draws",
         lambda: run(per_point, draws=np.float64(2.5)), ("got float64 2.5",)),
    ]:  # fmt: skip
        add_refusal(g_o, name, arg, call, *also)


_register_hardening_library()


# ------------------------------------------------------------------ hardening: numerics
# and posteriors (second round): the normaliser with one eigenvalue apart at high d, units
# and offsets of error-free columns and the scale of the variances in BGTLSPosterior,
# silent wrong answers of the posteriors, plain words for natural mistakes in from_data.
def _register_hardening_numerics_posteriors() -> None:
    from bingham_bayes import gtls
    from bingham_bayes.approx.eiv import eiv_covariance

    def one_apart(d, kappa):
        with mp.workdps(40):
            k = mp.mpf(kappa)
            f = mp.hyp1f1(mp.mpf(1) / 2, mp.mpf(d) / 2, k)
            ref = _log_area(d) + float(mp.log(f))
            gref = float(mp.hyp1f1(mp.mpf(3) / 2, mp.mpf(d) / 2 + 1, k) / (d * f))
        lam = np.r_[kappa, np.zeros(d - 1)]
        err = abs(nz.log_normalizer_contour(lam) - ref)
        gerr = abs(nz.grad_log_normalizer(lam)[0] - gref)
        tol = NORMALIZER_TOL(ref)
        return err < tol and gerr < tol, f"vs 1F1(1/2; d/2; kappa): {err:.2e}, grad {gerr:.2e}"

    pts = [(200, 128.49372384937237), (100, 77.82)] + [
        (d, round(f * d, 2)) for d in (60, 80, 130, 160, 200) for f in (0.6, 0.7, 0.8, 0.9, 1.0)
    ]
    for d, kappa in pts:
        add_ok("hardening numerics", f"normalizer_one_apart_d{d}_k{kappa:g}",
               lambda d=d, kappa=kappa: one_apart(d, kappa))  # fmt: skip

    def units_data():
        rng = np.random.default_rng(0)
        N = 200
        xt, z = rng.uniform(0, 10, N), rng.uniform(-1, 1, N)
        y = 1.5 * xt + 0.7 * z + 2.0 + rng.normal(0, 0.3**0.5, N)
        return xt + rng.normal(0, 0.4**0.5, N), z, y, N

    S4 = np.diag([0.4, 0.0, 0.0, 0.3])

    def units(a, c):
        x, z, y, N = units_data()
        base = BGTLSPosterior.from_data(np.c_[x, z, np.ones(N), y], S4)
        D = np.c_[x, a * z + c, np.ones(N), y]
        post = BGTLSPosterior.from_data(D, S4)
        T = np.array([[1.0, 0.0, 0.0], [0.0, 1.0 / a, 0.0], [0.0, -c / a, 1.0]])
        # the first-order EIV covariance transforms with T (the default interval's
        # small-sample correction is per coordinate: tests/distributions/test_bgtls_units.py)
        mu, cov = T @ base.map(), T @ eiv_covariance(base) @ T.T
        sd = np.sqrt(np.diag(cov))

        e_map = float(np.max(np.abs(post.map() - mu) / sd))
        e_gtls = float(np.max(np.abs(post.map() - gtls(D, S4)) / sd))
        e_cov = float(np.max(np.abs(eiv_covariance(post) - cov) / np.outer(sd, sd)))
        kappa = float(np.max(np.abs(D[:, 1])) / np.std(D[:, 1]))
        tol = 2e-13 + 30 * np.finfo(float).eps * kappa
        lo, hi = post.interval()
        fine = max(e_map, e_gtls, e_cov) < tol and np.all(np.isfinite(lo) & np.isfinite(hi))
        return bool(fine), f"MAP {e_map:.1e}, vs gtls {e_gtls:.1e}, cov {e_cov:.1e} (tol {tol:.1e})"

    for a, c in [(1e6, 0.0), (1.0, 1e4), (1.0, 1e5)]:
        add_ok("hardening numerics", f"bgtls_error_free_column_a{a:g}_c{c:g}",
               lambda a=a, c=c: units(a, c))  # fmt: skip

    def variance_scale(scale):
        x, _, y, N = units_data()
        D = np.c_[x, y]
        base = BGTLSPosterior.from_data(D, np.diag([0.4, 0.3]), intercept=True).map()
        post = BGTLSPosterior.from_data(D, np.diag([0.4, 0.3]) * scale, intercept=True)
        ref = gtls(np.c_[x, np.ones(N), y], np.diag([0.4, 0.0, 0.3]) * scale)
        lo, hi = post.interval()
        e = float(np.max(np.abs(post.map() - base) / np.abs(base)))
        fine = e < 1e-13 and np.allclose(post.map(), ref, rtol=1e-13) and np.all(lo <= hi)
        return bool(fine), f"MAP vs unscaled {e:.1e}; interval {_short((lo, hi))}"

    for scale in (1e-25, 1e-100, 1e-200):
        add_ok("hardening numerics", f"bgtls_intercept_variances_x{scale:g}",
               lambda scale=scale: variance_scale(scale))  # fmt: skip

    # ---- posteriors: silent wrong answers
    def line(seed, N=40):
        rng = np.random.default_rng(seed)
        xt = np.linspace(0.0, 10.0, N)
        return np.c_[xt + 0.2 * rng.standard_normal(N),
                     1.5 + 0.8 * xt + 0.3 * rng.standard_normal(N)]  # fmt: skip

    def near_exact(seed):
        from scipy import optimize

        D = line(seed)
        v = np.tile([0.04, 0.09], (40, 1))
        v[0] = 1e-30
        post = BGTLSPosterior.from_data(D, row_var=v, intercept=True)
        th = post.map()
        x0, y0 = D[0]

        def rest(b):
            r = D[1:, 1] - b * D[1:, 0] - (y0 - b * x0)
            return 0.5 * np.sum(r**2 / (0.09 + b * b * 0.04))

        b = optimize.minimize_scalar(rest, bracket=(0.0, 2.0), tol=1e-12).x
        obj = -float(post.log_kernel(th))
        return abs(obj - rest(b)) < 1e-9 * rest(b), f"objective {obj:.6g} vs direct {rest(b):.6g}"

    for seed in (3, 4, 5):
        add_ok("hardening posteriors", f"bgtls_near_exact_row_seed{seed}",
               lambda seed=seed: near_exact(seed))  # fmt: skip

    def vertical(intercept):
        rng = np.random.default_rng(1)
        sx = rng.uniform(0.5, 1.5, 50)
        D = np.c_[sx * rng.standard_normal(50), 10 * rng.standard_normal(50)]
        return BGTLSPosterior.from_data(D, row_var=np.c_[sx**2, np.full(50, 0.01)],
                                        intercept=intercept)  # fmt: skip

    for icpt in (False, True):
        add_refusal("hardening posteriors", f"bgtls_no_finite_mode_map_intercept{icpt}",
                    "prior", lambda i=icpt: vertical(i).map(), "no finite mode")  # fmt: skip
        add_refusal("hardening posteriors", f"bgtls_no_finite_mode_interval_intercept{icpt}",
                    "prior", lambda i=icpt: vertical(i).interval(), "no finite mode")  # fmt: skip

    def three():
        from bingham_bayes.distributions.bgtls import simulate_eiv

        D = simulate_eiv([1.5], 200, Sigma=0.1 * np.eye(2), rng=0)
        return {
            "BGTLSPosterior": lambda **k: BGTLSPosterior.from_data(D, 0.1 * np.eye(2), **k),
            "BTLSPosterior": lambda **k: BTLSPosterior.from_data(D, 0.1, **k),
            "NormalPriorTLSPosterior": lambda **k: NormalPriorTLSPosterior.from_data(
                D, 0.1, prior=Normal([1.0], [[1.0]]), **k
            ),
        }

    for name in ("BGTLSPosterior", "BTLSPosterior", "NormalPriorTLSPosterior"):
        add_refusal("hardening posteriors", f"{name}_interval_1_minus_2_53", "confidence",
                    lambda n=name: three()[n]().interval(1 - 2**-53))  # fmt: skip
        for bad in ("no", [0]):
            add_refusal("hardening posteriors", f"{name}_intercept_{bad!r}", "intercept",
                        lambda n=name, b=bad: three()[n](intercept=b))  # fmt: skip

    def btls_far_out():
        post = three()["BTLSPosterior"]()
        val = float(post.logpdf([1e155]))
        ref = post.Omega[0, 0] - 2 * math.log(1e155) - post.log_normalizer()
        return abs(val - ref) < 1e-12 * abs(ref), f"logpdf(1e155) = {val!r}, limit {ref:.12g}"

    add_ok("hardening posteriors", "btls_logpdf_1e155", btls_far_out)

    def btls_swamped():
        x = np.linspace(0.0, 1.0, 50)
        lo, hi = BTLSPosterior.from_data(np.c_[x, x], 1e200).interval()
        # nothing learnt: the posterior is the Jacobian's, a standard Cauchy
        fine = np.allclose([lo[0], hi[0]], [-12.706204736, 12.706204736], rtol=1e-6)
        return bool(fine), f"interval {_short((lo, hi))} (Cauchy: +-12.7062)"

    add_ok("hardening posteriors", "btls_noise_1e200_interval", btls_swamped)

    # ---- from_data: plain words for natural mistakes
    v40 = np.tile([0.04, 0.09], (40, 1))
    add_refusal("hardening from_data", "bgtls_transposed_D_row_var", "D",
                lambda: BGTLSPosterior.from_data(line(3).T, row_var=v40), "transposed")  # fmt: skip
    add_refusal("hardening from_data", "bgtls_transposed_D_scalar", "D",
                lambda: BGTLSPosterior.from_data(line(3).T, 0.1), "transposed")  # fmt: skip
    const_x = np.c_[np.full(40, 3.0), line(3)[:, 1]]
    add_refusal("hardening from_data", "bgtls_constant_x_zero_sy", "row_var",
                lambda: BGTLSPosterior.from_data(
                    const_x, row_var=np.c_[np.full(40, 0.04), np.zeros(40)]),
                "zero variance")  # fmt: skip
    add_refusal("hardening from_data", "bgtls_constant_x_with_intercept", "D",
                lambda: BGTLSPosterior.from_data(const_x, [0.04, 0.09], intercept=True),
                "constant", "intercept")  # fmt: skip
    ones = np.c_[line(3)[:, 0], np.ones(40), line(3)[:, 1]]
    add_refusal("hardening from_data", "bgtls_ones_column_with_intercept", "D",
                lambda: BGTLSPosterior.from_data(ones, [0.04, 0.0, 0.09], intercept=True),
                "column of ones", "intercept")  # fmt: skip


_register_hardening_numerics_posteriors()


# ------------------------------------------------------------------ main
def _git_commit() -> str | None:
    try:
        return subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=HERE.parent, capture_output=True, text=True,
            check=True,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        return None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=HERE / "results" / "faults_api.json")
    ap.add_argument("--group", action="append", help="run only these groups (repeatable)")
    args = ap.parse_args(argv)
    cases = [c for c in CASES if not args.group or c.group in args.group]
    load0 = os.getloadavg()
    t0 = time.time()
    results = []
    for c in cases:
        r = run_case(c)
        results.append(r)
        if r["class"] == "wrong":
            print(f"WRONG  {r['group']:24s} {r['name']}: {r['detail'][:160]}", flush=True)
    counts = {k: sum(r["class"] == k for r in results) for k in ("ok", "clear error", "wrong")}
    groups = {}
    for r in results:
        g = groups.setdefault(r["group"], {"tried": 0, "ok": 0, "clear error": 0, "wrong": 0})
        g["tried"] += 1
        g[r["class"]] += 1
    out = {
        "benchmark": "faults_api",
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "numpy": np.__version__, "cpus": os.cpu_count()},  # fmt: skip
        "commit": _git_commit(),
        "loadavg_start": load0,
        "loadavg_end": os.getloadavg(),
        "seconds": round(time.time() - t0, 1),
        "tried": len(results),
        "counts": counts,
        "by_group": groups,
        "wrong": [
            f"{r['group']}: {r['name']}: {r['detail']}" for r in results if r["class"] == "wrong"
        ],
        "cases": results,
    }  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=args.out.parent, prefix=".faults_api.", suffix=".json")
    with os.fdopen(fd, "w") as f:
        json.dump(out, f, indent=1)
    os.chmod(tmp, 0o644)
    os.replace(tmp, args.out)  # whole or not at all
    print(f"tried {len(results)}: ok {counts['ok']}, clear error {counts['clear error']}, "
          f"wrong {counts['wrong']}  -> {args.out}")  # fmt: skip
    for g, v in groups.items():
        print(f"  {g:24s} tried {v['tried']:3d}  ok {v['ok']:3d}  clear error "
              f"{v['clear error']:3d}  wrong {v['wrong']:3d}")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
