"""Figs. 6.3-6.5: convergence of the recursive approximations, KL over the sample count.

Fig. 6.3 (Sec. 6.2, Tab. 6.1): KL from the exact MAP-centred Laplace approximation
q_L(theta | mu*_k) (mu* = TLS of the first k samples) to IIL-RTLS (Algorithm 7), started
at the poor mu_0 = 5. Fig. 6.4: KL from the optimal VB q_VB(theta | z*_k) to L-RTLS
(Alg. 8), VB-RTLS with i_max = 1 and 10 (Alg. 9) and to the exact Laplace. Fig. 6.5
(Sec. 6.3): KL from the exact B-GTLS Laplace (Sigma_1 of eq. 6.12, x ~ N(0, 10)) to
B-RGTLS (Algorithm 5).

Not stated in the thesis, chosen: the noise level of eq. 6.11 (variance 0.25 on both
columns), and Fig. 6.5's conjugate prior (a weak one with its mode at mu_p = 5; see
``bingham_bayes.recursive.experiments.brgtls_kl_run``). The exact references are
independent of the recursions: batch TLS / GTLS of the first k samples (vectorised by
``bingham_bayes.recursive.trajectory``, tested against per-k batch solves) and
``NormalPriorTLSPosterior.vb`` solved to convergence at 40 log-spaced k. The band is the
10-90 % range over repetitions (the thesis's "variance" band does not fit a log axis),
the bold line the mean, the thin line the first repetition; KL values below 1e-16
(round-off) are drawn at 1e-16. Repetitions: 1000 for
Figs. 6.3 and 6.5 (as the thesis), 200 for Fig. 6.4 (each needs 40 VB optimisations).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from bingham_bayes.recursive import experiments as ex

from ._runner import seeds, stem

SEED_63, SEED_64, SEED_65 = 60_301, 60_401, 60_501
NOISE_VAR = 0.25
N = 500


def _band(ax, k, curves, label, color):
    curves = np.maximum(np.asarray(curves, dtype=float), 1e-16)  # KL = 0 to round-off on a log axis
    lo, hi = np.nanquantile(curves, [0.1, 0.9], axis=0)
    ax.fill_between(k, lo, hi, color=color, alpha=0.2)
    ax.plot(k, np.nanmean(curves, axis=0), color=color, lw=2, label=f"{label} (mean)")
    ax.plot(k, curves[0], color=color, lw=0.6, alpha=0.8)


def _at(k, curves, where):
    curves = np.asarray(curves, dtype=float)
    idx = [int(np.flatnonzero(np.asarray(k) == w)[0]) for w in where]
    return {f"k={w}": float(np.nanmean(curves[:, i])) for w, i in zip(where, idx, strict=True)}


def _plot(output_dir, fig_id, k, series, title):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for (label, curves), color in zip(series.items(), ["C0", "C1", "C2", "C3"], strict=False):
        _band(ax, k, curves, label, color)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("samples k")
    ax.set_ylabel("KL divergence")
    ax.set_title(title)
    ax.legend(fontsize=8)
    png = output_dir / f"{stem(fig_id)}.png"
    fig.savefig(png, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return png.name


def run_63(output_dir: Path, *, quick: bool, map_fn) -> dict:
    reps = 20 if quick else 1000
    fn = functools.partial(ex.iilrtls_kl_run, n=N, noise_var=NOISE_VAR)
    curves = np.array(map_fn(fn, seeds(SEED_63, reps), desc="Fig. 6.3"))
    k = np.arange(1, N + 1)
    png = _plot(output_dir, "6.3", k, {"IIL-RTLS": curves},
                "Fig. 6.3: KL(q_L(mu*) || IIL-RTLS), Tab. 6.1, noise 0.25")  # fmt: skip
    at = _at(k, curves, [5, 25, 100, 500])
    undefined = float(np.mean(np.isnan(curves[:, 1:]).any(axis=1)))
    nan_rows = np.isnan(curves).any(axis=0)
    last_undefined = int(np.flatnonzero(nan_rows).max() + 1) if nan_rows.any() else 0
    return {
        "figure": "6.3",
        "png": png,
        "settings": {"N": N, "theta": 1.8, "noise_var": NOISE_VAR, "mu0": 5.0,
                     "Phi_p": "diag(10, 10) (uniform)", "reps": reps, "seed": SEED_63},
        "mean_kl": np.nanmean(curves, axis=0),
        "comparison": [
            {
                "quantity": "mean KL(q_L(mu*) || IIL-RTLS) at k = 5 / 25 / 100 / 500",
                "thesis": "converges despite the poor start (Fig. 6.3)",
                "ours": list(at.values()),
                "note": f"{reps} runs; median at k = 5 / 25: {np.nanmedian(curves[:, 4]):.1e} / "
                f"{np.nanmedian(curves[:, 24]):.1e}; precision not yet PD after sample 1 in "
                f"{np.mean(np.isnan(curves[:, 0])):.0%} of runs, at some later k in "
                f"{undefined:.0%} (estimate still near the poor start; never after k = "
                f"{last_undefined})",
            }
        ],
    }


def run_64(output_dir: Path, *, quick: bool, map_fn) -> dict:
    reps = 3 if quick else 200
    fn = functools.partial(ex.normal_prior_kl_run, n=N, noise_var=NOISE_VAR,
                           checkpoints=15 if quick else 40)  # fmt: skip
    rows = map_fn(fn, seeds(SEED_64, reps), desc="Fig. 6.4")
    k = rows[0]["k"]
    names = ["L-RTLS", "VB-RTLS", "VB-RTLS (i_max=10)", "Laplace at exact MAP"]
    series = {name: np.array([r[name] for r in rows]) for name in names}
    png = _plot(output_dir, "6.4", k, series,
                "Fig. 6.4: KL(q_VB(z*) || q), Tab. 6.1, noise 0.25")  # fmt: skip
    last = {name: float(np.nanmean(c[:, -1])) for name, c in series.items()}
    mid = int(np.argmin(np.abs(k - 25)))
    early = {name: float(np.nanmean(c[:, mid])) for name, c in series.items()}
    return {
        "figure": "6.4",
        "png": png,
        "settings": {"N": N, "theta": 1.8, "noise_var": NOISE_VAR, "prior": [5.0, 100.0],
                     "reps": reps, "seed": SEED_64, "k": k},
        "mean_kl": {name: np.nanmean(c, axis=0) for name, c in series.items()},
        "comparison": [
            {
                "quantity": f"mean KL(q_VB* || q) at k = {int(k[-1])}: L-RTLS / VB-RTLS / "
                "VB-RTLS(10) / exact Laplace",
                "thesis": "L-RTLS -> suboptimal q_L(mu*) != q_VB; VB-RTLS -> q_VB (Fig. 6.4)",
                "ours": [last[n] for n in names],
                "note": f"{reps} runs",
            },
            {
                "quantity": f"mean KL at k = {int(k[mid])}: VB-RTLS / VB-RTLS(10)",
                "thesis": "i_max = 10 converges significantly faster",
                "ours": [early["VB-RTLS"], early["VB-RTLS (i_max=10)"]],
                # the mean rests on a few slow runs (a sample that makes the ELBO's
                # Hessian indefinite stalls VB-RTLS for a sample or two)
                "note": "; ".join(
                    f"{name}: median {np.nanmedian(series[name][:, mid]):.1e}, "
                    f"KL > 1e-6 in {int(np.sum(series[name][:, mid] > 1e-6))} of {reps} runs"
                    for name in ("VB-RTLS", "VB-RTLS (i_max=10)")
                ),
            },
        ],
    }


def run_65(output_dir: Path, *, quick: bool, map_fn) -> dict:
    reps = 20 if quick else 1000
    fn = functools.partial(ex.brgtls_kl_run, n=N)
    curves = np.array(map_fn(fn, seeds(SEED_65, reps), desc="Fig. 6.5"))
    k = np.arange(1, N + 1)
    png = _plot(output_dir, "6.5", k, {"B-RGTLS": curves},
                "Fig. 6.5: KL(q(mu*) || B-RGTLS), Sec. 6.3, Sigma_1")  # fmt: skip
    at = _at(k, curves, [5, 25, 100, 500])
    return {
        "figure": "6.5",
        "png": png,
        "settings": {"N": N, "theta": 1.8, "Sigma": ex.SIGMA_1, "x_var": 10.0,
                     "prior": "weak conjugate, mode 5", "reps": reps, "seed": SEED_65},
        "mean_kl": np.nanmean(curves, axis=0),
        "comparison": [
            {
                "quantity": "mean KL(q(mu*) || B-RGTLS) at k = 5 / 25 / 100 / 500",
                "thesis": "tiny after 25 samples (Fig. 6.5)",
                "ours": list(at.values()),
                "note": f"{reps} runs; median at k = 25: {np.nanmedian(curves[:, 24]):.1e}",
            }
        ],
    }


FIGURES = {"6.3": run_63, "6.4": run_64, "6.5": run_65}
