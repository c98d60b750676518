"""Fig. 6.8: B-RGTLS with and without forgetting on a parameter jump (Sec. 6.4).

theta = [3, 0.5, 8] for 5000 samples, then [-2, 3, 10] for 5000; x ~ N(0, 3 I); noise
covariance eq. 6.15; forgetting 1 and 0.999. Besides the thesis's picture (the estimates
of both runs against the truth) we plot the error norm and record the lag of the one-step
recursion behind the exact MAP of the same forgotten posterior
(``bingham_bayes.recursive.trajectory``), and the error statistics over repetitions.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bingham_bayes.recursive import experiments as ex

from ._runner import seeds, stem

SEED_68 = 60_801
K1 = K2 = 5000


def _errors(seed) -> dict:
    r = ex.forgetting_run(seed, k1=K1, k2=K2)
    err = np.linalg.norm(r["estimate"] - r["truth"][None], axis=-1)
    lag = np.linalg.norm(r["estimate"] - r["exact"], axis=-1)
    windows = {
        "before": slice(K1 - 500, K1),
        "+500": slice(K1 + 400, K1 + 600),
        "+2000": slice(K1 + 1900, K1 + 2100),
        "end": slice(K1 + K2 - 500, K1 + K2),
    }
    return {
        "err": {w: err[:, s].mean(axis=1) for w, s in windows.items()},
        "lag_end": lag[:, -500:].mean(axis=1),
    }


def run_68(output_dir: Path, *, quick: bool, map_fn) -> dict:
    import matplotlib.pyplot as plt

    r = ex.forgetting_run(SEED_68, k1=K1, k2=K2)
    lams = r["forgetting"]
    k = np.arange(1, K1 + K2 + 1)
    fig, axes = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    for j in range(3):
        ax = axes[j]
        ax.plot(k, r["truth"][:, j], "k-", lw=1, label="truth")
        for i, lam in enumerate(lams):
            ax.plot(k, r["estimate"][i, :, j], lw=1, label=f"B-RGTLS, lambda = {lam:g}")
        ax.set_ylabel(f"theta_{j + 1}")
    axes[0].legend(fontsize=8)
    err = np.linalg.norm(r["estimate"] - r["truth"][None], axis=-1)
    for i, lam in enumerate(lams):
        axes[3].semilogy(k, err[i], lw=1, label=f"lambda = {lam:g}")
    axes[3].set_ylabel("|theta_hat - theta|")
    axes[3].set_xlabel("samples k")
    axes[3].legend(fontsize=8)
    fig.suptitle("Fig. 6.8: forgetting (Sec. 6.4, eq. 6.15)")
    png = output_dir / f"{stem('6.8')}.png"
    fig.savefig(png, dpi=110, bbox_inches="tight")
    plt.close(fig)

    reps = 2 if quick else 50
    rows = map_fn(_errors, seeds(SEED_68 + 1, reps), desc="Fig. 6.8")
    mean_err = {w: np.mean([row["err"][w] for row in rows], axis=0) for w in rows[0]["err"]}
    lag = np.mean([row["lag_end"] for row in rows], axis=0)
    faster = float(np.mean([row["err"]["+2000"][1] < 0.5 * row["err"]["+2000"][0]
                            for row in rows]))  # fmt: skip
    return {
        "figure": "6.8",
        "png": png.name,
        "settings": {"theta1": [3.0, 0.5, 8.0], "theta2": [-2.0, 3.0, 10.0], "K1": K1,
                     "K2": K2, "x": "N(0, 3 I)", "Sigma": ex.SIGMA_615,
                     "forgetting": lams, "reps": reps, "seed": SEED_68},
        "mean_error": mean_err,
        "comparison": [
            {
                "quantity": "mean |error| 2000 samples after the jump: lambda = 1 / 0.999",
                "thesis": "with forgetting a rapid decrease, without a slow one (Fig. 6.8)",
                "ours": [float(v) for v in mean_err["+2000"]],
                "note": f"{reps} runs; forgetting error < half in {faster:.0%} of runs",
            },
            {
                "quantity": "mean |error| over the last 500 samples: lambda = 1 / 0.999",
                "thesis": "-",
                "ours": [float(v) for v in mean_err["end"]],
                "note": f"before the jump: {mean_err['before'][0]:.3f} / "
                f"{mean_err['before'][1]:.3f}",
            },
            {
                "quantity": "lag |B-RGTLS - exact MAP| over the last 500 samples: 1 / 0.999",
                "thesis": "not reported",
                "ours": [float(v) for v in lag],
                "note": "exact MAP of the same forgotten posterior (trajectory)",
            },
        ],
    }


FIGURES = {"6.8": run_68}
