r"""Figs. 6.6 and 6.7: the fused B-RGTLS surrogate (eq. 6.6) against the ideal surrogate.

Thesis (Sec. 6.3): two EIV problems share :math:`\theta` (eq. 6.13), :math:`\bar\theta =
1.8`, :math:`\bar x \sim \mathcal N(0, 10)` (read as variance 10, as Figs. 6.2 and 6.5),
noise covariances :math:`\Sigma_1 = [[2, .3], [.3, .7]]` and :math:`\Sigma_2 = [[.5,
.002], [.002, .001]]` (eq. 6.12), N = 500 samples each, 1000 repetitions. After the first
k samples of each dataset:

* the surrogate :math:`q(\theta|D) = q(\theta|D_1)\,q(\theta|D_2)\,p(\theta)` of eq. 6.6,
  with :math:`q(\theta|D_j)` the Laplace surrogate carried by B-RGTLS (Algorithm 5,
  :class:`bingham_bayes.recursive.BRGTLS`) on dataset j and the product taken by
  :func:`bingham_bayes.fuse`;
* the ideal surrogate :math:`q(\theta|\mu^*)`: the Laplace approximation of the exact
  joint posterior :math:`p(\theta|D_1, D_2) \propto e^{f_1(\theta) + f_2(\theta)}
  p(\theta)`, :math:`f_j = t^T\Omega_j t / t^T\Sigma_j t`, :math:`t = [\theta; -1]`,
  :math:`\Omega_j(k) = \Phi_p - \tfrac12\sum_{i\le k} d_{i,j} d_{i,j}^T`, at its true
  MAP :math:`\mu^*_k` (the thesis: MATLAB's optimisation toolbox).

Fig. 6.6: :math:`KL(q(\theta|\mu^*) \,\|\, q(\theta|D))` over k. Fig. 6.7: the relative
errors (eq. 6.14, in %) :math:`|\mu_q - \mu^*| / |\mu^*|` and :math:`|\sigma^2_q -
\sigma^{*2}| / \sigma^{*2}` over k.

*Prior.* The thesis: "The prior is uninformative :math:`p(\theta) \propto 1`" for this
experiment (eq. 6.12's :math:`\mu_p = 5` is a start value: "testing different initial
conditions did not cause significant changes"). B-RGTLS needs a proper start, so each
recursion uses its flat-prior regularisation :math:`P_0 = 10^6 I`, i.e. :math:`\Phi_p =
-\tfrac12 10^{-6} I` per dataset, started at :math:`\hat\theta_0 = \mu_p = 5`; the ideal
surrogate and the exact posterior use the same :math:`\Omega_j(k)` (so :math:`\Phi_p`
enters twice, as in the product of the two surrogates; its effect is of relative size
:math:`10^{-7}`), and :math:`p(\theta) \propto 1` contributes nothing to eq. 6.6.

*The true MAP, computed here without the package's GTLS solvers.* Since m = 1,
:math:`F' = f_1' + f_2' = 0` is equivalent to the degree-6 polynomial equation
:math:`n_1 b_2^2 + n_2 b_1^2 = 0` (:math:`b_j = t^T\Sigma_j t`, :math:`n_j = a_j' b_j -
a_j b_j'`, :math:`a_j = t^T\Omega_j t`; the cubic terms of :math:`n_j` cancel). All its
real roots are polished by damped Newton steps on :math:`F` (analytic derivatives of
the ratio, our own) and the best local maximum is :math:`\mu^*_k`; every k of every
repetition is checked for global optimality against :math:`F` on a 4001-point grid of
the angle :math:`\varphi`, :math:`\theta = \tan\varphi` (the whole real line), and the
first repetition against scipy's Brent search. :math:`\sigma^{*2} = -1/F''(\mu^*)`.

*Beyond the thesis* (it had only the two Laplace surrogates):

* "fused exact Laplaces": eq. 6.6 with the exact per-dataset Laplace approximations
  (:func:`bingham_bayes.recursive.trajectory`) instead of the recursive ones; its gap
  to the ideal surrogate is the error of fusing Laplace approximations alone, the rest
  is the lag of the one-step recursion;
* the exactly normalised joint posterior at k = 25, 100, 500 (``K_EXACT``) by 1-D
  quadrature (trapezoid on 40001 points over :math:`\mu^* \pm 50` sd, checked against
  ``scipy.integrate.quad`` in the first repetition): KL in both directions from both
  surrogates, and the relative errors against its mean and variance. Caveat: with
  :math:`p(\theta) \propto 1` the joint posterior is improper:
  :math:`e^{f_j} \to e^{\Omega_{j,11}/\Sigma_{j,11}} > 0` as :math:`|\theta| \to
  \infty`, so its mass and variance diverge with the integration window, however far
  below the peak that level is (``tail_log_level``). "Exact" therefore means
  normalised on the window; every repetition checks that a 4x wider window (4x the
  points) changes none of the reported exact quantities noticeably (``window_x4_dev``).
  Early on that fails: at k = 5 the level reaches about :math:`e^{-2}` in 1000 runs
  (``k5_tail_log_level_max``; the first run's exact variance on a 50 sd and a 1000 sd
  window is in ``cross_checks``), and with K_EXACT starting at k = 10 the 4x window
  changed some run's numbers by several per cent; from k = 25 on (level below
  :math:`e^{-100}`) the truncation is immaterial, hence K_EXACT.

The band in both figures is the 10-90 % range over repetitions (the thesis's
"variance" band does not fit a log axis), the bold line the mean, the thin line the
first repetition, as Figs. 6.3-6.5. k where a B-RGTLS precision is not yet positive
definite (a few runs at k = 2 or 3) are NaN and left out of the means (their fraction is
recorded). Repetitions: 1000 (``REPS``), 10 with ``--quick``.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
from scipy import integrate, optimize

from bingham_bayes import BGTLSPosterior, Normal, fuse, simulate_eiv
from bingham_bayes.recursive import BRGTLS, trajectory

from ._runner import seeds, stem

THETA = 1.8
N = 500
X_VAR = 10.0
SIGMA_1 = np.array([[2.0, 0.3], [0.3, 0.7]])
SIGMA_2 = np.array([[0.5, 0.002], [0.002, 0.001]])
SIGMAS = (SIGMA_1, SIGMA_2)
MU_P = 5.0  # eq. 6.12: start value of both recursions (the prior is flat)
P0 = 1e6  # flat-prior regularisation of B-RGTLS: Phi_p = -0.5 / P0 * I
PHI = -0.5 / P0 * np.eye(2)
K_CHECK = (5, 25, 100, 500)  # where the curves are reported
K_EXACT = (25, 100, 500)  # where the exactly normalised posterior is (see the notes)
GRID_SD, GRID_N = 50.0, 40001  # quadrature window (in sd) and points
ANGLE_N = 4001  # global-optimality grid of the angle phi, theta = tan(phi)
SEED = 60_601
REPS, REPS_QUICK = 1000, 10
NAMES = ("fused B-RGTLS (6.6)", "fused exact Laplaces")


# ------------------------------------------------------------------ data and f_j
def simulate(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Datasets D_1, D_2 of eq. 6.13 (N rows each, rows [x, y])."""
    return tuple(simulate_eiv([THETA], N, Sigma=S, x_cov=[[X_VAR]], rng=rng) for S in SIGMAS)


def omegas(D: np.ndarray) -> np.ndarray:
    r""":math:`\Omega(k) = \Phi_p - \tfrac12\sum_{i \le k} d_i d_i^T` for k = 1..N, (N, 2, 2)."""
    return PHI - 0.5 * np.cumsum(D[:, :, None] * D[:, None, :], axis=0)


def ratio(theta, Om: np.ndarray, S: np.ndarray):
    r""":math:`f = t^T\Omega t / t^T\Sigma t` and its first two derivatives in :math:`\theta`.

    ``theta`` (...), ``Om`` broadcastable (..., 2, 2); quotient rule on
    :math:`a = \Omega_{11}\theta^2 - 2\Omega_{12}\theta + \Omega_{22}` and the same
    :math:`b` for :math:`\Sigma`.
    """
    th = np.asarray(theta, dtype=float)
    o11, o12, o22 = Om[..., 0, 0], Om[..., 0, 1], Om[..., 1, 1]
    a, a1, a2 = o11 * th**2 - 2 * o12 * th + o22, 2 * o11 * th - 2 * o12, 2 * o11
    b = S[0, 0] * th**2 - 2 * S[0, 1] * th + S[1, 1]
    b1, b2 = 2 * S[0, 0] * th - 2 * S[0, 1], 2 * S[0, 0]
    f = a / b
    g = (a1 * b - a * b1) / b**2
    h = (a2 * b - a * b2) / b**2 - 2 * b1 * (a1 * b - a * b1) / b**3
    return f, g, h


def joint(theta, Om1: np.ndarray, Om2: np.ndarray):
    """Log kernel F = f_1 + f_2 of the flat-prior joint posterior and its derivatives."""
    r1, r2 = ratio(theta, Om1, SIGMA_1), ratio(theta, Om2, SIGMA_2)
    return tuple(u + v for u, v in zip(r1, r2, strict=True))


def _pmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Batched polynomial product (coefficients highest first, shapes (K, i), (K, j))."""
    lead = np.broadcast_shapes(p.shape[:-1], q.shape[:-1])
    out = np.zeros(lead + (p.shape[-1] + q.shape[-1] - 1,))
    for i in range(p.shape[-1]):
        for j in range(q.shape[-1]):
            out[..., i + j] += p[..., i] * q[..., j]
    return out


def stationary_polynomial(Om1: np.ndarray, Om2: np.ndarray) -> np.ndarray:
    r"""Coefficients (K, 7) of :math:`n_1 b_2^2 + n_2 b_1^2`, whose real roots hold F' = 0.

    With :math:`a = A	heta^2 + B	heta + C` and :math:`b = P	heta^2 + Q	heta + R`,
    :math:`n = a'b - ab' = (AQ - BP)	heta^2 + 2(AR - CP)	heta + (BR - CQ)`.
    """
    parts = []
    for Om, S in ((Om1, SIGMA_1), (Om2, SIGMA_2)):
        A, B, C = Om[:, 0, 0], -2 * Om[:, 0, 1], Om[:, 1, 1]
        P, Q, R = S[0, 0], -2 * S[0, 1], S[1, 1]
        n = np.stack([A * Q - B * P, 2 * (A * R - C * P), B * R - C * Q], axis=-1)
        parts.append((n, np.array([[P, Q, R]])))
    (n1, b1), (n2, b2) = parts
    return _pmul(n1, _pmul(b2, b2)) + _pmul(n2, _pmul(b1, b1))


def _newton(theta: np.ndarray, Om1: np.ndarray, Om2: np.ndarray, iters: int = 30) -> np.ndarray:
    """Damped Newton ascent on F, vectorised (gradient step where F is not concave)."""
    th = np.array(theta, dtype=float)
    o1, o2 = Om1[:, None], Om2[:, None]  # (K, 1, 2, 2) against candidates (K, c)
    for _ in range(iters):
        F, g, h = joint(th, o1, o2)
        step = np.where(h < 0, -g / np.where(h < 0, h, -1.0), g / np.maximum(np.abs(h), 1.0))
        tol = 1e-13 * np.maximum(1.0, np.abs(F))  # round-off of F
        t = np.ones_like(th)
        for _ in range(60):  # halve until F does not decrease
            new = th + t * step
            worse = joint(new, o1, o2)[0] < F - tol
            if not worse.any():
                break
            t = np.where(worse, 0.5 * t, t)
        th = np.where(joint(new, o1, o2)[0] >= F - tol, new, th)
        if np.all(np.abs(t * step) <= 1e-15 * np.maximum(1.0, np.abs(th))):
            break
    return th


def joint_map(Om1: np.ndarray, Om2: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Exact MAP and Laplace variance of e^{f_1 + f_2} for every k; global-optimality gap.

    Returns ``mu`` (N,), ``var`` (N,) (NaN where -F'' <= 0) and the largest
    ``(max(F on the angle grid) - F(mu)) / max(1, |F(mu)|)`` over k (<= 0 up to
    round-off: mu is the global maximum).
    """
    c = stationary_polynomial(Om1, Om2)
    K = c.shape[0]
    lead = c[:, 0]
    if np.any(np.abs(lead) <= 1e-300):
        raise FloatingPointError("degenerate stationarity polynomial")
    comp = np.zeros((K, 6, 6))
    comp[:, 0, :] = -c[:, 1:] / lead[:, None]
    comp[:, 1:, :-1] = np.eye(5)
    r = np.linalg.eigvals(comp)  # roots, (K, 6)
    real = np.abs(r.imag) <= 1e-6 * (1 + np.abs(r))
    cand = np.where(real, r.real, np.nan)
    none = ~real.any(axis=1)
    cand[none] = r.real[none]  # (never seen) fall back on the real parts
    # NaN candidates are parked at the best real one before polishing
    first = np.nanmax(np.where(np.isnan(cand), -np.inf, cand), axis=1)
    cand = np.where(np.isnan(cand), first[:, None], cand)
    pol = _newton(cand, Om1, Om2)
    vals = joint(pol, Om1[:, None], Om2[:, None])[0]
    mu = pol[np.arange(K), np.argmax(vals, axis=1)]
    F, _, h = joint(mu, Om1, Om2)
    var = np.where(h < 0, -1.0 / np.where(h < 0, h, -1.0), np.nan)
    phi = np.linspace(-np.pi / 2, np.pi / 2, ANGLE_N + 2)[1:-1]
    Fg = joint(np.tan(phi)[None, :], Om1[:, None], Om2[:, None])[0]
    gap = float(np.max((Fg.max(axis=1) - F) / np.maximum(1.0, np.abs(F))))
    return mu, var, gap


# ------------------------------------------------------------------ surrogates
def brgtls_stack(D: np.ndarray, S: np.ndarray) -> list[Normal | None]:
    """B-RGTLS (flat prior, P0 = 1e6 I, start mu_p) surrogate after every sample."""
    est = BRGTLS(S, theta0=[MU_P], P0=P0)
    out: list[Normal | None] = []
    for d in D:
        est.update(d)
        try:
            out.append(est.posterior)
        except ValueError:  # precision not yet positive definite
            out.append(None)
    return out


def kl_1d(m0, v0, m1, v1) -> np.ndarray:
    """KL(N(m0, v0) || N(m1, v1)), element-wise."""
    m0, v0, m1, v1 = (np.asarray(x, dtype=float) for x in (m0, v0, m1, v1))
    return 0.5 * (v0 / v1 + (m1 - m0) ** 2 / v1 - 1.0 + np.log(v1 / v0))


def _fuse_closed(m1, v1, m2, v2):
    prec = 1.0 / v1 + 1.0 / v2
    return (m1 / v1 + m2 / v2) / prec, 1.0 / prec


def _rel(x, ref) -> np.ndarray:
    return 100.0 * np.abs((x - ref) / ref)  # eq. 6.14, in %


def _quadrature(k: int, Om1, Om2, mu, var, surrogates: dict, *, width: float = GRID_SD,
                n: int = GRID_N) -> dict:
    """Exactly normalised (on the window mu* +- width sd) joint posterior at k vs q's."""
    i = k - 1
    sds = [np.sqrt(var[i])] + [np.sqrt(v) for _, v in surrogates.values() if np.isfinite(v)]
    x = np.linspace(mu[i] - width * max(sds), mu[i] + width * max(sds), n)
    L = joint(x, Om1[i], Om2[i])[0]
    F_star = float(joint(mu[i], Om1[i], Om2[i])[0])
    w = np.exp(L - F_star)
    z = float(np.trapezoid(w, x))
    p = w / z
    logp = L - F_star - np.log(z)
    mean = float(np.trapezoid(x * p, x))
    pvar = float(np.trapezoid((x - mean) ** 2 * p, x))
    out = {
        "k": k,
        "log_z": F_star + float(np.log(z)),
        "exact_mean": mean,
        "exact_var": pvar,
        "exact_mode_grid": float(x[np.argmax(L)]),
        "mu_star": float(mu[i]),
        "var_star": float(var[i]),
        "edge_log_level": float(max(L[0], L[-1]) - F_star),
        "tail_log_level": _tail_log_level(i, Om1, Om2, mu),
    }
    for name, (m, v) in {"ideal": (mu[i], var[i]), **surrogates}.items():
        if not (np.isfinite(m) and np.isfinite(v)):
            out[name] = None
            continue
        logq = -0.5 * (np.log(2 * np.pi * v) + (x - m) ** 2 / v)
        q = np.exp(logq)
        out[name] = {
            "mean": float(m), "var": float(v),
            "kl_q_p": float(np.trapezoid(q * (logq - logp), x)),
            "kl_p_q": float(np.trapezoid(p * (logp - logq), x)),
            "rel_err_mean_vs_exact": float(_rel(m, mean)),
            "rel_err_var_vs_exact": float(_rel(v, pvar)),
        }  # fmt: skip
    return out


def analyse(D1: np.ndarray, D2: np.ndarray) -> dict:
    """One repetition: curves over k = 1..N and the quadrature checks at K_EXACT."""
    Om1, Om2 = omegas(D1), omegas(D2)
    mu, var, gap = joint_map(Om1, Om2)
    # eq. 6.6 with the recursive surrogates, fused by the package
    q1, q2 = brgtls_stack(D1, SIGMA_1), brgtls_stack(D2, SIGMA_2)
    fm, fv = np.full(N, np.nan), np.full(N, np.nan)
    fuse_err = 0.0
    for k, (a, b) in enumerate(zip(q1, q2, strict=True)):
        if a is None or b is None:
            continue
        q = fuse(a, b)  # p(theta) = 1 adds nothing
        fm[k], fv[k] = float(q.mean[0]), float(q.cov[0, 0])
        cm, cv = _fuse_closed(a.mean[0], a.cov[0, 0], b.mean[0], b.cov[0, 0])
        fuse_err = max(fuse_err, abs(cm - fm[k]) / np.sqrt(cv), abs(cv - fv[k]) / cv)
    # eq. 6.6 with the exact per-dataset Laplace approximations (no recursion lag)
    trs = [trajectory(D, S, prior=PHI) for D, S in ((D1, SIGMA_1), (D2, SIGMA_2))]
    em, ev = _fuse_closed(trs[0].theta[:, 0], trs[0].cov[:, 0, 0],
                          trs[1].theta[:, 0], trs[1].cov[:, 0, 0])  # fmt: skip
    # independent check of our f_j derivatives: the package's per-dataset MAP is a
    # stationary point of f_j and its Laplace variance is -1/f_j''
    tr_err = 0.0
    for tr, Om, S in zip(trs, (Om1, Om2), SIGMAS, strict=True):
        ok = np.isfinite(tr.cov[:, 0, 0])
        _, g, h = ratio(tr.theta[ok, 0], Om[ok], S)
        tr_err = max(tr_err, float(np.max(np.abs(g) * np.sqrt(tr.cov[ok, 0, 0]))),
                     float(np.max(np.abs(-1.0 / h - tr.cov[ok, 0, 0]) / tr.cov[ok, 0, 0])))
    with np.errstate(invalid="ignore"):
        out = {
            "kl": {NAMES[0]: kl_1d(mu, var, fm, fv), NAMES[1]: kl_1d(mu, var, em, ev)},
            "rel_mean": {NAMES[0]: _rel(fm, mu), NAMES[1]: _rel(em, mu)},
            "rel_var": {NAMES[0]: _rel(fv, var), NAMES[1]: _rel(ev, var)},
        }
    out["undefined"] = ~np.isfinite(fv)
    out["global_gap"] = gap
    out["fuse_vs_closed_form"] = fuse_err
    out["f_vs_trajectory"] = tr_err
    out["quadrature"], dev = [], 0.0
    for k in K_EXACT:
        sur = {NAMES[0]: (fm[k - 1], fv[k - 1]), NAMES[1]: (em[k - 1], ev[k - 1])}
        q = _quadrature(k, Om1, Om2, mu, var, sur)
        wide = _quadrature(k, Om1, Om2, mu, var, sur, width=4 * GRID_SD, n=4 * GRID_N)
        dev = max(dev, _window_dev(q, wide))
        out["quadrature"].append(q)
    out["window_x4_dev"] = dev  # truncation check of the improper flat-prior posterior
    out["k5_tail_log_level"] = _tail_log_level(4, Om1, Om2, mu)
    return out


def _tail_log_level(i: int, Om1, Om2, mu) -> float:
    """log of the kernel's level at |theta| -> inf relative to its peak, after row i."""
    F_star = float(joint(mu[i], Om1[i], Om2[i])[0])
    return float(Om1[i, 0, 0] / SIGMA_1[0, 0] + Om2[i, 0, 0] / SIGMA_2[0, 0] - F_star)


def _window_dev(q: dict, wide: dict) -> float:
    """Largest relative change of the exact moments and KLs under a 4x wider window."""
    dev = [abs(wide[f] / q[f] - 1) for f in ("exact_mean", "exact_var")]
    for name in ("ideal", *NAMES):
        if q[name] is not None:
            dev += [abs(wide[name][f] / q[name][f] - 1) for f in ("kl_q_p", "kl_p_q")]
    return float(max(dev))


def _rep(seed) -> dict:
    return analyse(*simulate(np.random.default_rng(seed)))


def cross_checks(D1: np.ndarray, D2: np.ndarray) -> dict:
    """Expensive independent checks, first repetition only.

    * mu*: scipy's Brent search bracketed by the angle grid (not by mu*), all k;
    * f_j against ``BGTLSPosterior.log_kernel`` of the first k rows at K_EXACT;
    * the trapezoid normaliser against ``scipy.integrate.quad`` at K_EXACT.
    """
    Om1, Om2 = omegas(D1), omegas(D2)
    mu, var, _ = joint_map(Om1, Om2)
    phi = np.linspace(-np.pi / 2, np.pi / 2, ANGLE_N + 2)[1:-1]
    th = np.tan(phi)
    brent = np.empty(N)
    for k in range(N):
        def neg(t, k=k):
            return -float(joint(t, Om1[k], Om2[k])[0])

        j = int(np.argmax(joint(th, Om1[k], Om2[k])[0]))
        res = optimize.minimize_scalar(neg, bracket=(th[j - 1], th[j], th[j + 1]),
                                       method="brent", tol=1e-14)  # fmt: skip
        brent[k] = res.x
    d_mu = float(np.max(np.abs(brent - mu) / np.sqrt(var)))
    d_kernel, d_logz = 0.0, 0.0
    for k in K_EXACT:
        i = k - 1
        sd = np.sqrt(var[i])
        x = np.linspace(mu[i] - 10 * sd, mu[i] + 10 * sd, 201)
        pk = [BGTLSPosterior.from_data(D[:k], S, prior=PHI).log_kernel(x[:, None])
              for D, S in ((D1, SIGMA_1), (D2, SIGMA_2))]  # fmt: skip
        ours = [ratio(x, Om[i], S)[0] for Om, S in ((Om1, SIGMA_1), (Om2, SIGMA_2))]
        d_kernel = max(d_kernel, *(float(np.max(np.abs(a - b) / np.maximum(1, np.abs(b))))
                                   for a, b in zip(ours, pk, strict=True)))  # fmt: skip
        F_star = float(joint(mu[i], Om1[i], Om2[i])[0])
        lo, hi = mu[i] - GRID_SD * sd, mu[i] + GRID_SD * sd
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", integrate.IntegrationWarning)
            z, _ = integrate.quad(lambda t, i=i, F0=F_star: np.exp(joint(t, Om1[i], Om2[i])[0]
                                                                   - F0),
                                  lo, hi, points=[mu[i]], limit=500, epsabs=0, epsrel=1e-12)
        q = _quadrature(k, Om1, Om2, mu, var, {})
        d_logz = max(d_logz, abs(F_star + np.log(z) - q["log_z"]))
    # why K_EXACT starts at k = 10: at k = 5 the improper tail can make the truncated
    # posterior's variance depend on the window (illustration on this dataset)
    at5 = [_quadrature(5, Om1, Om2, mu, var, {}, width=w, n=int(800 * w) + 1)
           for w in (GRID_SD, 20 * GRID_SD)]  # fmt: skip
    return {"mu_star_vs_brent_in_sd": d_mu, "f_vs_log_kernel": d_kernel,
            "log_z_grid_vs_quad": d_logz,
            "k5_exact_var_window_50_vs_1000_sd": [at5[0]["exact_var"], at5[1]["exact_var"]],
            "k5_tail_log_level": at5[0]["tail_log_level"]}  # fmt: skip


# ------------------------------------------------------------------ figure
def _band(ax, k, curves, label, color):
    curves = np.maximum(np.asarray(curves, dtype=float), 1e-16)  # zero on a log axis
    lo, hi = np.nanquantile(curves, [0.1, 0.9], axis=0)
    ax.fill_between(k, lo, hi, color=color, alpha=0.2)
    ax.plot(k, np.nanmean(curves, axis=0), color=color, lw=2, label=f"{label} (mean)")
    ax.plot(k, curves[0], color=color, lw=0.6, alpha=0.8)


def _series(ax, k, curves: dict) -> None:
    """B-RGTLS fused: band, mean, first run; exact Laplaces fused: mean only (dashed)."""
    _band(ax, k, curves[NAMES[0]], NAMES[0], "C0")
    mean = np.nanmean(np.maximum(curves[NAMES[1]], 1e-16), axis=0)
    ax.plot(k, mean, "--", color="C1", lw=1.2, label=f"{NAMES[1]} (mean)")


def _stats(curves: np.ndarray, ks=K_CHECK) -> dict:
    idx = [k - 1 for k in ks]
    return {"mean": [float(np.nanmean(curves[:, i])) for i in idx],
            "median": [float(np.nanmedian(curves[:, i])) for i in idx],
            "q10": [float(np.nanquantile(curves[:, i], 0.1)) for i in idx],
            "q90": [float(np.nanquantile(curves[:, i], 0.9)) for i in idx]}  # fmt: skip


def _window_mean(curves: np.ndarray, lo: int, hi: int) -> float:
    """Mean over repetitions and over k = lo..hi."""
    return float(np.nanmean(curves[:, lo - 1 : hi]))


def _plots(output_dir: Path, k, series: dict, quad: dict) -> list[str]:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    _series(ax, k, series["kl"])
    ks = np.array(K_EXACT)
    ax.plot(ks, quad["kl_q_p"][NAMES[0]], "kx", ms=7,
            label="KL(fused B-RGTLS || exact joint), quadrature (mean)")
    ax.plot(ks, quad["kl_q_p"]["ideal"], "+", color="0.4", ms=8,
            label="KL(q(mu*) || exact joint), quadrature (mean)")  # fmt: skip
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("samples k (of each dataset)")
    ax.set_ylabel("KL divergence")
    ax.set_title("Fig. 6.6: KL(q(mu*) || q(theta|D1) q(theta|D2) p), Sec. 6.3, flat prior")
    ax.legend(fontsize=7)
    png6 = output_dir / f"{stem('6.6')}.png"
    fig.savefig(png6, dpi=110, bbox_inches="tight")
    plt.close(fig)

    fig, axes = plt.subplots(2, 1, figsize=(7, 6.5), sharex=True)
    for ax, key, what in zip(axes, ("rel_mean", "rel_var"), ("mean (MAP)", "variance"),
                             strict=True):  # fmt: skip
        _series(ax, k, series[key])
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylabel(f"rel. error of the {what} [%]")
        ax.legend(fontsize=7)
    axes[1].set_xlabel("samples k (of each dataset)")
    axes[0].set_title("Fig. 6.7: relative error (6.14) vs mu* and the ideal variance")
    png7 = output_dir / f"{stem('6.7')}.png"
    fig.savefig(png7, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return [png6.name, png7.name]


def run(output_dir: Path, *, quick: bool, map_fn, reps: int | None = None) -> dict:
    """Figs. 6.6-6.7; ``reps`` overrides the number of repetitions (1000, quick 10)."""
    reps = reps if reps is not None else (REPS_QUICK if quick else REPS)
    ss = seeds(SEED, reps)
    rows = map_fn(_rep, ss, desc="Figs. 6.6-6.7")
    checks = cross_checks(*simulate(np.random.default_rng(ss[0])))
    k = np.arange(1, N + 1)
    series = {key: {name: np.array([r[key][name] for r in rows]) for name in NAMES}
              for key in ("kl", "rel_mean", "rel_var")}  # fmt: skip
    undefined = np.array([r["undefined"] for r in rows])

    quad: dict = {}
    for fld in ("kl_q_p", "kl_p_q", "rel_err_mean_vs_exact", "rel_err_var_vs_exact"):
        quad[fld] = {
            name: [float(np.nanmean([np.nan if r["quadrature"][j][name] is None
                                     else r["quadrature"][j][name][fld] for r in rows]))
                   for j in range(len(K_EXACT))]
            for name in ("ideal", *NAMES)
        }  # fmt: skip
    tail = [float(np.max([r["quadrature"][j]["tail_log_level"] for r in rows]))
            for j in range(len(K_EXACT))]  # fmt: skip
    edge = float(np.max([q["edge_log_level"] for r in rows for q in r["quadrature"]]))
    mode_grid = float(np.max([abs(q["exact_mode_grid"] - q["mu_star"]) / np.sqrt(q["var_star"])
                              for r in rows for q in r["quadrature"]]))  # fmt: skip
    pngs = _plots(output_dir, k, series, quad)

    stats = {key: {name: _stats(c) for name, c in d.items()} for key, d in series.items()}
    trend = {key: {name: [_window_mean(c, 5, 10), _window_mean(c, 450, 500)]
                   for name, c in d.items()} for key, d in series.items()}  # fmt: skip
    fused, exl = NAMES
    kl_f, kl_e = stats["kl"][fused], stats["kl"][exl]
    ks = " / ".join(str(x) for x in K_CHECK)
    kx = " / ".join(str(x) for x in K_EXACT)
    window_dev = float(max(r["window_x4_dev"] for r in rows))
    k5_var = checks["k5_exact_var_window_50_vs_1000_sd"]
    k5_tail = float(max(r["k5_tail_log_level"] for r in rows))
    n_undef = float(np.mean(undefined[:, 4:].any(axis=1)))
    first_undef = [int(x) for x in np.flatnonzero(undefined.any(axis=0))[:5] + 1] or "none"
    comparison = [
        {
            "quantity": f"mean KL(q(mu*) || q1 q2 p (6.6), B-RGTLS) at k = {ks}",
            "thesis": "the surrogates converge on average after a few samples (Fig. 6.6)",
            "ours": kl_f["mean"],
            "note": f"{reps} runs; median {', '.join(f'{v:.2g}' for v in kl_f['median'])}; "
            f"undefined (a B-RGTLS precision not PD) only at k = {first_undef}, at k >= 5 in "
            f"{n_undef:.0%} of runs",
        },
        {
            "quantity": f"mean KL(q(mu*) || q1 q2 p), exact per-dataset Laplaces, k = {ks}",
            "thesis": "not reported",
            "ours": kl_e["mean"],
            "note": "the error of fusing Laplace approximations alone; the rest of the row "
            "above is the lag of the one-step B-RGTLS recursion",
        },
        {
            "quantity": f"mean relative error (6.14) of the mean vs mu*, % at k = {ks}",
            "thesis": "reduces on average (Fig. 6.7, top)",
            "ours": stats["rel_mean"][fused]["mean"],
            "note": "mean over k = 5..10 / 450..500: "
            + " / ".join(f"{v:.3g}" for v in trend["rel_mean"][fused])
            + "; exact Laplaces fused: "
            + ", ".join(f"{v:.2g}" for v in stats["rel_mean"][exl]["mean"]),
        },
        {
            "quantity": f"mean relative error (6.14) of the variance vs the ideal, % at k = {ks}",
            "thesis": "reduces on average (Fig. 6.7, bottom)",
            "ours": stats["rel_var"][fused]["mean"],
            "note": "mean over k = 5..10 / 450..500: "
            + " / ".join(f"{v:.3g}" for v in trend["rel_var"][fused])
            + "; exact Laplaces fused: "
            + ", ".join(f"{v:.2g}" for v in stats["rel_var"][exl]["mean"]),
        },
        {
            "quantity": f"mean KL(q || exact joint posterior, quadrature) at k = {kx}: "
            "fused B-RGTLS, then ideal q(mu*)",
            "thesis": "not reported",
            "ours": quad["kl_q_p"][fused] + quad["kl_q_p"]["ideal"],
            "note": "KL(exact || q): "
            + ", ".join(f"{v:.2g}" for v in quad["kl_p_q"][fused] + quad["kl_p_q"]["ideal"])
            + f"; the flat-prior posterior is improper, normalised on mu* +- {GRID_SD:g} sd: "
            f"tail level <= e^{max(tail):.0f} of the peak at k >= {K_EXACT[0]}, a 4x wider "
            f"window changes any of these numbers by <= {window_dev:.1g} (relative, every "
            f"run); not at k = 5: tail up to e^{k5_tail:.0f} there, first run's variance "
            f"{k5_var[0]:.3g} on +- {GRID_SD:g} sd, {k5_var[1]:.3g} on +- {20 * GRID_SD:g} sd",
        },
        {
            "quantity": f"mean relative error vs the exact posterior mean, then variance, % at "
            f"k = {kx}: fused B-RGTLS",
            "thesis": "not reported",
            "ours": quad["rel_err_mean_vs_exact"][fused] + quad["rel_err_var_vs_exact"][fused],
            "note": "ideal q(mu*): "
            + ", ".join(f"{v:.2g}" for v in quad["rel_err_mean_vs_exact"]["ideal"]
                        + quad["rel_err_var_vs_exact"]["ideal"]),
        },
        {
            "quantity": "checks: mu* vs scipy Brent (in sd), f_j vs BGTLSPosterior.log_kernel, "
            "log Z trapezoid vs quad, fuse vs closed form, f_j'' vs trajectory, global gap",
            "thesis": "-",
            "ours": [checks["mu_star_vs_brent_in_sd"], checks["f_vs_log_kernel"],
                     checks["log_z_grid_vs_quad"],
                     float(max(r["fuse_vs_closed_form"] for r in rows)),
                     float(max(r["f_vs_trajectory"] for r in rows)),
                     float(max(r["global_gap"] for r in rows))],
            "note": "first repetition for the first three, all repetitions for the rest; "
            "global gap = max over k of (max of F on the angle grid - F(mu*)) / max(1, |F|)",
        },
    ]  # fmt: skip
    return {
        "figure": "6.6-6.7",
        "png": pngs,
        "settings": {"N": N, "theta": THETA, "x_var": X_VAR, "Sigma_1": SIGMA_1,
                     "Sigma_2": SIGMA_2, "prior": "flat p(theta) = 1 (Sec. 6.3)",
                     "brgtls": {"P0": P0, "theta0": MU_P}, "reps": reps, "seed": SEED,
                     "k_check": list(K_CHECK), "k_exact": list(K_EXACT),
                     "grid": [GRID_SD, GRID_N],
                     "band": "10-90 % over repetitions"},
        "stats": stats,
        "trend_k5_10_vs_k450_500": trend,
        "mean_curves": {key: {name: np.nanmean(c, axis=0) for name, c in d.items()}
                        for key, d in series.items()},
        "quadrature": quad,
        "tail_log_level_max": tail,
        "window_x4_dev_max": window_dev,
        "k5_tail_log_level_max": k5_tail,
        "edge_log_level_max": edge,
        "exact_mode_grid_vs_mu_star_in_sd": mode_grid,
        "cross_checks": checks,
        "comparison": comparison,
    }  # fmt: skip


FIGURES = {"6.6-6.7": run}
