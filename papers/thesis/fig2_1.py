"""Fig. 2.1: Bingham densities on S^2 with Lambda = diag(-60, -60, 0), diag(-60, -10, 0),
diag(-60, -1, 0), orthographic contour plots with samples.

The thesis gives only the concentrations; the figure is qualitative. What we add:
the exact normaliser against an independent one-dimensional quadrature, the sample
second moments against the exact ones (from the gradient of log c) within their Monte
Carlo error, and the maximum-likelihood concentrations refitted from the samples.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import integrate, special

from bingham_bayes import Bingham

from ._runner import seeds, stem

FIG = "2.1"
CONCENTRATIONS = ([-60.0, -60.0, 0.0], [-60.0, -10.0, 0.0], [-60.0, -1.0, 0.0])
SEED = 20_101


def log_c_quadrature(lam: list[float]) -> float:
    """log c(diag(l1, l2, 0)) on S^2 by quadrature, independent of the package.

    With ``z = u`` and ``(x, y) = r (cos phi, sin phi)``, ``r^2 = 1 - u^2``, the surface
    element is ``du dphi`` and the phi-integral is ``2 pi exp(r^2 s) I0(r^2 d)``,
    ``s = (l1 + l2)/2``, ``d = (l1 - l2)/2``.
    """
    l1, l2, _ = lam  # the last concentration is 0
    s, d = 0.5 * (l1 + l2), 0.5 * abs(l1 - l2)

    def f(u):
        r2 = 1.0 - u * u
        return 2.0 * np.pi * np.exp(r2 * (s + d)) * special.ive(0, r2 * d)

    # the mass sits near u = +-1 (width ~ 1/|l|): split there
    pts = [1.0 - 10.0 / max(1.0, abs(min(l1, l2))), 1.0]
    val = 2.0 * integrate.quad(f, 0.0, pts[0], epsabs=0, epsrel=1e-13, limit=200)[0]
    val += 2.0 * integrate.quad(f, pts[0], 1.0, epsabs=0, epsrel=1e-13, limit=200)[0]
    return float(np.log(val))


def _panel(args) -> dict:
    lam, seed, n_check, n_plot = args
    b = Bingham(np.diag(lam))
    rng = np.random.default_rng(seed)
    x = b.sample((n_check,), rng=rng)
    # second moments E[x_i^2] with their Monte Carlo standard errors
    sq = x**2
    m2_sample = sq.mean(axis=0)
    m2_se = sq.std(axis=0, ddof=1) / np.sqrt(n_check)
    m2_exact = np.diag(b.second_moment())
    z = (m2_sample - m2_exact) / m2_se
    fit = Bingham.fit(x)
    log_c = b.log_normalizer()
    log_c_ref = log_c_quadrature(lam)
    return {
        "Lambda": lam,
        "log_c": log_c,
        "log_c_quadrature": log_c_ref,
        "log_c_abs_diff": abs(log_c - log_c_ref),
        "acceptance_rate": b.acceptance_rate,
        "n_samples": n_check,
        "second_moment_exact": m2_exact,
        "second_moment_sample": m2_sample,
        "second_moment_z": z,
        "max_abs_z": float(np.max(np.abs(z))),
        "ml_concentrations": np.sort(fit.concentrations),
        "plot_samples": x[:n_plot],
    }


def run(output_dir: Path, *, quick: bool, map_fn) -> dict:
    import matplotlib.pyplot as plt

    n_check = 20_000 if quick else 400_000
    n_plot = 200
    ss = seeds(SEED, len(CONCENTRATIONS))
    panels = map_fn(
        _panel, [(lam, s, n_check, n_plot) for lam, s in zip(CONCENTRATIONS, ss, strict=True)],
        desc="Fig. 2.1",
    )
    fig, axes = plt.subplots(1, 3, figsize=(15, 5))
    for ax, p in zip(axes, panels, strict=True):
        b = Bingham(np.diag(p["Lambda"]))
        b.plot_sphere(ax=ax, samples=p.pop("plot_samples"))
        ax.set_title(r"$\Lambda$ = diag(" + ", ".join(f"{v:g}" for v in p["Lambda"]) + ")")
    fig.suptitle("Fig. 2.1: Bingham densities on S^2 (red: mode, purple: axes, gold: samples)")
    png = output_dir / f"{stem(FIG)}.png"
    fig.savefig(png, dpi=110, bbox_inches="tight")
    plt.close(fig)
    comparison = []
    for p in panels:
        name = "diag(" + ", ".join(f"{v:g}" for v in p["Lambda"]) + ")"
        comparison.append({
            "quantity": f"{name}: ML concentrations refitted from {p['n_samples']} exact samples",
            "thesis": p["Lambda"],
            "ours": p["ml_concentrations"],
            "note": f"log c exact vs quadrature |diff| = {p['log_c_abs_diff']:.1e}; "
            f"max |z| of E[x_i^2] = {p['max_abs_z']:.2f}",
        })
    return {"png": png.name, "panels": panels, "comparison": comparison}


FIGURES = {FIG: run}
