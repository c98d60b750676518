"""Figs. 6.1 and 6.2: Laplace and variational surrogates against the exact posterior.

Fig. 6.1 (Sec. 6.1): the 1-D B-TLS posterior with a normal prior (eq. 6.1), N = 50,
noise covariance 0.5 I; exact density vs Laplace vs VB, all scaled to maximum one. The
thesis does not state theta, the prior or the regressor distribution for this figure;
we take Tab. 6.1's (theta = 1.8, prior N(5, 100), x_bar ~ N(0, 1)).

Fig. 6.2 (Sec. 6.1, eqs. 6.7-6.10): two EIV problems sharing theta = 1.5, noise
covariances Sigma_1 = [[2, .3], [.3, .7]] and Sigma_2 = [[.5, .002], [.002, .001]],
N = 50, x_bar ~ N(0, 10); exact posteriors p(theta|D_1), p(theta|D_2), p(theta|D_1, D_2)
against the Laplace surrogates, the joint one being the product of the two surrogate
likelihoods and the prior (eq. 6.6). The thesis writes p_N (normal prior) without giving
it; we use the same N(5, 100).

Independent checks: exact densities are normalised on our own grid (trapezoid, checked
against the package's quadrature normaliser), and the VB optimum is recomputed by
minimising KL(q || p) with Gauss-Hermite quadrature and Nelder-Mead. Repetitions add
KLs in both directions, the skew claim and interval coverage of the true theta.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import optimize, special

from bingham_bayes import BGTLSPosterior, Normal, NormalPriorTLSPosterior, fuse, ground_truth, kl

from ._runner import seeds, stem

PROB = 0.95
# ---- Fig. 6.1 settings
THETA_61 = 1.8
N_61 = 50
NOISE_61 = 0.5
PRIOR_MEAN, PRIOR_VAR = 5.0, 100.0
SEED_61 = 60_101
# ---- Fig. 6.2 settings
THETA_62 = 1.5
N_62 = 50
X_VAR_62 = 10.0
SIGMA_1 = np.array([[2.0, 0.3], [0.3, 0.7]])
SIGMA_2 = np.array([[0.5, 0.002], [0.002, 0.001]])
SEED_62 = 60_201


# ------------------------------------------------------------------ shared helpers
def _grid(center: float, sd: float, width: float = 60.0, n: int = 60001) -> np.ndarray:
    return np.linspace(center - width * sd, center + width * sd, n)


def _normalise(x: np.ndarray, logp: np.ndarray) -> tuple[np.ndarray, float]:
    """Density on the grid and log of the trapezoid integral of ``exp(logp)``."""
    top = float(np.max(logp))
    w = np.exp(logp - top)
    z = float(np.trapezoid(w, x))
    return w / z, top + float(np.log(z))


def _moments(x: np.ndarray, p: np.ndarray) -> dict:
    mean = float(np.trapezoid(x * p, x))
    var = float(np.trapezoid((x - mean) ** 2 * p, x))
    skew = float(np.trapezoid((x - mean) ** 3 * p, x)) / var**1.5
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(x))])
    lo, hi = np.interp([0.5 * (1 - PROB), 0.5 * (1 + PROB)], cdf, x)
    return {"mean": mean, "var": var, "skewness": skew, "mode": float(x[np.argmax(p)]),
            "interval": [float(lo), float(hi)]}


def _kl_grid(x: np.ndarray, logp: np.ndarray, logq: np.ndarray) -> float:
    """KL(p || q) on the grid for normalised log densities."""
    p = np.exp(logp)
    return float(np.trapezoid(np.where(p > 0, p * (logp - logq), 0.0), x))


def _covers(q: Normal, theta: float) -> bool:
    lo, hi = q.interval(PROB)
    return bool(lo[0] <= theta <= hi[0])


# ------------------------------------------------------------------ Fig. 6.1
def simulate_61(rng: np.random.Generator) -> np.ndarray:
    x_bar = rng.standard_normal(N_61)
    D = np.c_[x_bar, THETA_61 * x_bar]
    return D + np.sqrt(NOISE_61) * rng.standard_normal(D.shape)


def posterior_61(D: np.ndarray) -> NormalPriorTLSPosterior:
    return NormalPriorTLSPosterior.from_data(D, NOISE_61, [PRIOR_MEAN], [[PRIOR_VAR]])


def vb_independent(post: NormalPriorTLSPosterior, start: Normal) -> tuple[float, float]:
    """argmin KL(N(mu, s^2) || p) by 120-node Gauss-Hermite and Nelder-Mead."""
    u, w = special.roots_hermitenorm(120)
    w = w / w.sum()

    def neg_elbo(z):
        mu, log_s = z
        s = np.exp(log_s)
        return -(float(w @ post.log_kernel(mu + s * u)) + log_s)

    z0 = [float(start.mean[0]), 0.5 * float(np.log(start.cov[0, 0]))]
    res = optimize.minimize(neg_elbo, z0, method="Nelder-Mead",
                            options={"xatol": 1e-10, "fatol": 1e-13, "maxiter": 4000})
    return float(res.x[0]), float(np.exp(res.x[1]))


def analyse_61(D: np.ndarray) -> dict:
    post = posterior_61(D)
    lap = post.laplace()
    vb = post.vb()
    # dense around the Laplace fit, and beyond it out to 40 prior sd: the likelihood
    # factor is bounded, so the tails are the prior's (up to 1e-7 of the mass lies
    # beyond 60 Laplace sd)
    x = _grid(float(lap.mean[0]), float(lap.std[0]))
    wide = _grid(PRIOR_MEAN, np.sqrt(PRIOR_VAR), width=40.0, n=400001)
    x = np.concatenate([wide[wide < x[0]], x, wide[wide > x[-1]]])
    p, log_z = _normalise(x, post.log_kernel(x))
    logp = np.log(np.maximum(p, 1e-300))
    exact = _moments(x, p)
    gt = ground_truth(post)
    out = {
        "exact": exact,
        "log_z_grid": log_z,
        "log_z_package": float(gt.log_z),
        "laplace": {"mean": float(lap.mean[0]), "sd": float(lap.std[0])},
        "vb": {"mean": float(vb.mean[0]), "sd": float(vb.std[0])},
        "kl": {},
        "covers": {
            "exact": bool(exact["interval"][0] <= THETA_61 <= exact["interval"][1]),
            "laplace": _covers(lap, THETA_61),
            "vb": _covers(vb, THETA_61),
        },
        "exact_misses": {"truth_below": bool(THETA_61 < exact["interval"][0]),
                         "truth_above": bool(THETA_61 > exact["interval"][1])},
    }
    for name, q in (("laplace", lap), ("vb", vb)):
        out["kl"][name] = {
            "q_p": float(kl(q, gt).value),  # KL(q || exact), package quadrature
            "p_q": float(kl(gt, q).value),  # KL(exact || q)
            "q_p_grid": _kl_grid(x, q.logpdf(x[:, None]), logp),
            "p_q_grid": _kl_grid(x, logp, q.logpdf(x[:, None])),
        }
    # the claim: VB moves from the mode toward the skew (the exact mean's side)
    out["vb_toward_skew"] = bool(
        np.sign(out["vb"]["mean"] - out["laplace"]["mean"])
        == np.sign(exact["mean"] - out["laplace"]["mean"])
    )
    return out


def _rep_61(seed) -> dict:
    return analyse_61(simulate_61(np.random.default_rng(seed)))


def run_61(output_dir: Path, *, quick: bool, map_fn) -> dict:
    import matplotlib.pyplot as plt

    D = simulate_61(np.random.default_rng(SEED_61))
    post = posterior_61(D)
    main = analyse_61(D)
    mu_ind, sd_ind = vb_independent(post, post.vb())
    main["vb_independent"] = {"mean": mu_ind, "sd": sd_ind}

    reps = 30 if quick else 1000
    rows = map_fn(_rep_61, seeds(SEED_61 + 1, reps), desc="Fig. 6.1")
    summary = _summarise_61(rows)

    lap, vb = post.laplace(), post.vb()
    x = _grid(float(lap.mean[0]), float(lap.std[0]), width=6.0, n=1201)
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for y, label, style in (
        (post.log_kernel(x), r"posterior $p_N(\theta|D)$", "k-"),
        (lap.logpdf(x[:, None]), r"Laplace $q_L$", "b--"),
        (vb.logpdf(x[:, None]), r"VB $q_{VB}$", "r-."),
    ):
        ax.plot(x, np.exp(y - np.max(y)), style, label=label)
    ax.axvline(THETA_61, color="0.5", lw=0.8, label=r"true $\theta$")
    ax.set_xlabel(r"$\theta$")
    ax.set_ylabel("density / max")
    ax.legend()
    ax.set_title(f"Fig. 6.1: N = {N_61}, noise 0.5 I, prior N({PRIOR_MEAN:g}, {PRIOR_VAR:g})")
    png = output_dir / f"{stem('6.1')}.png"
    fig.savefig(png, dpi=110, bbox_inches="tight")
    plt.close(fig)

    comparison = [
        {
            "quantity": "VB mean shifted from the mode toward the skew (this dataset; "
            f"fraction of {reps} datasets)",
            "thesis": "yes (Fig. 6.1)",
            "ours": [main["vb_toward_skew"], summary["frac_vb_toward_skew"]],
            "note": f"mode {main['laplace']['mean']:.4f}, VB mean {main['vb']['mean']:.4f}, "
            f"exact mean {main['exact']['mean']:.4f}, skewness {main['exact']['skewness']:.2f}",
        },
        {
            "quantity": "KL(q || exact): Laplace / VB (mean over datasets)",
            "thesis": "not reported",
            "ours": [summary["kl_q_p_laplace"], summary["kl_q_p_vb"]],
            "note": f"VB smaller in {summary['frac_vb_smaller_kl_q_p']:.0%} of datasets",
        },
        {
            "quantity": "KL(exact || q): Laplace / VB (mean over datasets)",
            "thesis": "not reported",
            "ours": [summary["kl_p_q_laplace"], summary["kl_p_q_vb"]],
            "note": "",
        },
        {
            "quantity": f"{PROB:.0%} coverage of theta = {THETA_61}: exact / Laplace / VB",
            "thesis": "not reported",
            "ours": [summary["coverage"]["exact"], summary["coverage"]["laplace"],
                     summary["coverage"]["vb"]],
            "note": f"{reps} datasets, SE {summary['coverage_se']:.3f}; exact misses with the "
            f"truth below / above the interval: {summary['exact_miss_rate']['truth_below']:.3f}"
            f" / {summary['exact_miss_rate']['truth_above']:.3f} (nominal {(1 - PROB) / 2:.3f}); "
            f"skewness: posterior {summary['mean_posterior_skewness']:.2f} (mean), sampling "
            f"distribution of the mode {summary['sampling_skewness_of_mode']:.2f}",
        },
        {
            "quantity": "VB optimum vs independent Gauss-Hermite/Nelder-Mead (|d mean|, |d sd|)",
            "thesis": "-",
            "ours": [abs(main["vb"]["mean"] - mu_ind), abs(main["vb"]["sd"] - sd_ind)],
            "note": f"log Z grid - package = {main['log_z_grid'] - main['log_z_package']:.1e}; "
            f"max |KL package - grid| {summary['max_abs_kl_package_minus_grid']:.1e}",
        },
    ]
    return {
        "figure": "6.1",
        "png": png.name,
        "settings": {"theta": THETA_61, "N": N_61, "noise_var": NOISE_61,
                     "prior": [PRIOR_MEAN, PRIOR_VAR], "x_bar": "N(0, 1)", "seed": SEED_61},
        "dataset": main,
        "repetitions": summary,
        "comparison": comparison,
    }


def _summarise_61(rows: list[dict]) -> dict:
    n = len(rows)
    cov = {k: float(np.mean([r["covers"][k] for r in rows])) for k in ("exact", "laplace", "vb")}
    mean = {
        f"kl_{d}_{k}": float(np.mean([r["kl"][k][d] for r in rows]))
        for d in ("q_p", "p_q") for k in ("laplace", "vb")
    }
    return {
        "reps": n,
        "frac_vb_toward_skew": float(np.mean([r["vb_toward_skew"] for r in rows])),
        "frac_vb_smaller_kl_q_p": float(np.mean(
            [r["kl"]["vb"]["q_p"] <= r["kl"]["laplace"]["q_p"] for r in rows])),
        **mean,
        "max_abs_kl_package_minus_grid": float(np.max([
            abs(r["kl"][k][d] - r["kl"][k][d + "_grid"])
            for r in rows for k in ("laplace", "vb") for d in ("q_p", "p_q")])),
        "max_abs_log_z_grid_minus_package": float(
            np.max([abs(r["log_z_grid"] - r["log_z_package"]) for r in rows])),
        "coverage": cov,
        "coverage_se": float(np.sqrt(PROB * (1 - PROB) / n)),
        "exact_miss_rate": {side: float(np.mean([r["exact_misses"][side] for r in rows]))
                            for side in ("truth_below", "truth_above")},
        # skewness of the posterior (mean over datasets) and the sampling skewness of
        # the posterior mode over datasets (both recorded; see README on coverage)
        "mean_posterior_skewness": float(np.mean([r["exact"]["skewness"] for r in rows])),
        "sampling_skewness_of_mode": float(_skew([r["laplace"]["mean"] for r in rows])),
    }


def _skew(x) -> float:
    x = np.asarray(x, dtype=float)
    d = x - x.mean()
    return float(np.mean(d**3) / np.mean(d**2) ** 1.5)


# ------------------------------------------------------------------ Fig. 6.2
def simulate_62(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    out = []
    for S in (SIGMA_1, SIGMA_2):
        x_bar = np.sqrt(X_VAR_62) * rng.standard_normal(N_62)
        D_bar = np.c_[x_bar, THETA_62 * x_bar]
        out.append(D_bar + rng.multivariate_normal(np.zeros(2), S, N_62))
    return out[0], out[1]


def analyse_62(D1: np.ndarray, D2: np.ndarray) -> dict:
    prior = Normal([PRIOR_MEAN], [[PRIOR_VAR]])
    lik = [BGTLSPosterior.from_data(D, S) for D, S in ((D1, SIGMA_1), (D2, SIGMA_2))]
    q_lik = [b.laplace() for b in lik]  # surrogate likelihoods (Phi_p = 0), eq. 6.5
    q = {"1": fuse(q_lik[0], prior), "2": fuse(q_lik[1], prior),
         "12": fuse(q_lik[0], q_lik[1], prior)}  # eq. 6.6
    center = float(q["12"].mean[0])
    sd = max(float(q["1"].std[0]), float(q["2"].std[0]))
    x = _grid(center, sd)
    logk = {
        "1": lik[0].log_kernel(x[:, None]) + prior.logpdf(x[:, None]),
        "2": lik[1].log_kernel(x[:, None]) + prior.logpdf(x[:, None]),
    }
    logk["12"] = lik[0].log_kernel(x[:, None]) + lik[1].log_kernel(x[:, None]) \
        + prior.logpdf(x[:, None])
    out = {}
    for key in ("1", "2", "12"):
        p, _ = _normalise(x, logk[key])
        mom = _moments(x, p)
        qq = q[key]
        logp = np.log(np.maximum(p, 1e-300))
        logq = qq.logpdf(x[:, None])
        out[key] = {
            "exact": mom,
            "laplace": {"mean": float(qq.mean[0]), "var": float(qq.cov[0, 0])},
            "rel_err_mode": abs(float(qq.mean[0]) - mom["mode"]) / np.sqrt(mom["var"]),
            "rel_err_var": abs(float(qq.cov[0, 0]) - mom["var"]) / mom["var"],
            "kl_q_p": _kl_grid(x, logq, logp),
            "kl_p_q": _kl_grid(x, logp, logq),
            "covers": {"exact": bool(mom["interval"][0] <= THETA_62 <= mom["interval"][1]),
                       "laplace": _covers(qq, THETA_62)},
        }
    return out


def _rep_62(seed) -> dict:
    return analyse_62(*simulate_62(np.random.default_rng(seed)))


def run_62(output_dir: Path, *, quick: bool, map_fn) -> dict:
    import matplotlib.pyplot as plt

    D1, D2 = simulate_62(np.random.default_rng(SEED_62))
    main = analyse_62(D1, D2)
    reps = 30 if quick else 1000
    rows = map_fn(_rep_62, seeds(SEED_62 + 1, reps), desc="Fig. 6.2")
    summary = {"reps": reps}
    for key in ("1", "2", "12"):
        summary[key] = {
            "median_rel_err_mode": float(np.median([r[key]["rel_err_mode"] for r in rows])),
            "median_rel_err_var": float(np.median([r[key]["rel_err_var"] for r in rows])),
            "mean_kl_q_p": float(np.mean([r[key]["kl_q_p"] for r in rows])),
            "mean_kl_p_q": float(np.mean([r[key]["kl_p_q"] for r in rows])),
            "coverage_exact": float(np.mean([r[key]["covers"]["exact"] for r in rows])),
            "coverage_laplace": float(np.mean([r[key]["covers"]["laplace"] for r in rows])),
        }

    prior = Normal([PRIOR_MEAN], [[PRIOR_VAR]])
    lik = [BGTLSPosterior.from_data(D, S) for D, S in ((D1, SIGMA_1), (D2, SIGMA_2))]
    q_lik = [b.laplace() for b in lik]
    qs = {"1": fuse(q_lik[0], prior), "2": fuse(q_lik[1], prior),
          "12": fuse(q_lik[0], q_lik[1], prior)}
    lo = min(qs[k].mean[0] - 5 * qs[k].std[0] for k in qs)
    hi = max(qs[k].mean[0] + 5 * qs[k].std[0] for k in qs)
    x = np.linspace(lo, hi, 2001)
    pri = prior.logpdf(x[:, None])
    logk = {"1": lik[0].log_kernel(x[:, None]) + pri, "2": lik[1].log_kernel(x[:, None]) + pri}
    logk["12"] = logk["1"] + lik[1].log_kernel(x[:, None])
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    colors = {"1": "tab:green", "2": "tab:blue", "12": "k"}
    names = {"1": r"\theta|D_1", "2": r"\theta|D_2", "12": r"\theta|D_1,D_2"}
    for key in ("1", "2", "12"):
        y = logk[key]
        ax.plot(x, np.exp(y - y.max()), color=colors[key], label=f"$p({names[key]})$")
        yq = qs[key].logpdf(x[:, None])
        ax.plot(x, np.exp(yq - yq.max()), "--", color=colors[key], label=f"$q({names[key]})$")
    ax.axvline(THETA_62, color="0.5", lw=0.8)
    ax.set_xlabel(r"$\theta$")
    ax.set_ylabel("density / max")
    ax.legend(fontsize="small")
    ax.set_title("Fig. 6.2: exact posteriors (solid) and Laplace surrogates (dashed), N = 50")
    png = output_dir / f"{stem('6.2')}.png"
    fig.savefig(png, dpi=110, bbox_inches="tight")
    plt.close(fig)

    s12 = summary["12"]
    comparison = [
        {
            "quantity": "q(theta|D1,D2) = q1 q2 p (6.6) recovers the mode: |err| / exact sd "
            "(this dataset; median over datasets)",
            "thesis": "recovers modus and variance",
            "ours": [main["12"]["rel_err_mode"], s12["median_rel_err_mode"]],
            "note": f"{reps} datasets",
        },
        {
            "quantity": "... and the variance: relative error (this dataset; median)",
            "thesis": "recovers modus and variance",
            "ours": [main["12"]["rel_err_var"], s12["median_rel_err_var"]],
            "note": "",
        },
        {
            "quantity": "KL(q || exact) for D1 / D2 / D1,D2 (mean over datasets)",
            "thesis": "not reported",
            "ours": [summary[k]["mean_kl_q_p"] for k in ("1", "2", "12")],
            "note": "KL(exact || q): " + ", ".join(
                f"{summary[k]['mean_kl_p_q']:.2g}" for k in ("1", "2", "12")),
        },
        {
            "quantity": f"{PROB:.0%} coverage of theta = {THETA_62} for D1,D2: exact / fused "
            "Laplace",
            "thesis": "not reported",
            "ours": [s12["coverage_exact"], s12["coverage_laplace"]],
            "note": f"SE {np.sqrt(PROB * (1 - PROB) / reps):.3f}",
        },
    ]
    return {
        "figure": "6.2",
        "png": png.name,
        "settings": {"theta": THETA_62, "N": N_62, "x_bar_var": X_VAR_62,
                     "Sigma_1": SIGMA_1, "Sigma_2": SIGMA_2,
                     "prior": [PRIOR_MEAN, PRIOR_VAR], "seed": SEED_62},
        "dataset": main,
        "repetitions": summary,
        "comparison": comparison,
    }


FIGURES = {"6.1": run_61, "6.2": run_62}
