"""Calibration map of the B-(G)TLS intervals over reliability and N (not a thesis figure).

Coverage of the nominal 95 % interval and the median of |error| / sd (0.674 when the
sd is right and the error Gaussian) for every method, over reliability
``var(x) / (var(x) + noise var)`` = 0.9, 0.7, 0.5, 0.3 and N = 50, 200, 500, 2000.

Settings (true regressors: two, sd 1, correlation 0.5, mean 0):

* ``bgtls``: ``y = 1.5 x1 - 0.7 x2 + 0.5`` with an error-free intercept column,
  ``Sigma = diag(s^2, s^2, 0, s^2)``; ``BGTLSPosterior``. Methods ``laplace``
  (``laplace()``), ``eiv`` (:func:`bingham_bayes.approx.eiv.eiv_normal`: the default
  ``interval()``, the EIV covariance with its small-sample correction) and the
  reference ``structural`` (:mod:`bingham_bayes.approx.structural`, flat prior on
  theta, default weak hyperprior; posterior mean and the 2.5 / 97.5 % quantiles of its
  draws) on the first ``ref_reps`` data sets of a cell.
* ``btls``: ``y = 1.5 x1 - 0.7 x2``, ``Sigma = s^2 I``; ``NormalPriorTLSPosterior`` with
  a weak prior ``N(0, 10^2 I)`` (VB needs a normal prior). Methods ``laplace``,
  ``eiv``, ``vb`` (``vb()``, on the first ``vb_reps`` data sets), ``structural`` with
  the same weak prior.

Forms: ``fixed`` (the truth above, flat or weak prior: the frequentist coverage of
"GTLS with error bars") and ``sbc`` (the truth drawn from the proper prior
``N(theta_0, 0.5^2 I)`` for every data set and the posteriors built with that prior:
coverage averaged over the prior, which a correct Bayesian posterior has exactly). The
structural reference is run in the fixed form only: in SBC form it would need the
exposure model (x's mean and covariance) drawn from its hyperprior as well.

KL: for every data set with a reference, ``KL(ref || q)`` and ``KL(q || ref)`` between
the Gaussian fit to the reference draws of theta and each Gaussian approximation q.

A method that cannot give an interval on a data set (e.g. a precision that is not
positive definite at N = 50, reliability 0.3) counts as a failure; coverage and the
ratio are over the data sets where it worked, and the failure fraction is reported.

Two figure ids, one JSON each (``python -m papers.thesis calibration`` runs both):
``calibration-map`` (the cells above and the PMLSM rows) and ``calibration-noise`` (the
noise-model rows below).

Unknown-noise-scale rows (``noise_scale="unknown"``, the given noise 4 times the true one)
come from :func:`papers.thesis.calibration_noise_scale.noise_scale_calibration`.

PMLSM rows come from :func:`papers.thesis.calibration_pmlsm.pmlsm_calibration` (online,
joint and Algorithm 6 posteriors of the motor at 1/1000 to 1 of the eq. 7.25 noise, flat
and eq. 7.26 priors, fixed truth and SBC form) and join the table. The rows of the
small-sample default interval and of the intrinsic-scatter fit (a line with intercept)
come from :func:`papers.thesis.calibration_scatter.scatter_rows` (``"scatter"`` in the
JSON, two tables of their own).

Run::

    python -m papers.thesis calibration --output out/thesis [--quick]
"""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from bingham_bayes.approx.eiv import eiv_normal
from bingham_bayes.approx.structural import StructuralEIV, StructuralSamplerWarning
from bingham_bayes.distributions.bgtls import BGTLSPosterior
from bingham_bayes.distributions.btls import NormalPriorTLSPosterior
from bingham_bayes.distributions.normal import Normal

from .calibration_scatter import markdown as scatter_markdown
from .calibration_scatter import scatter_rows

FIG = "calibration-map"
FIG_NOISE = "calibration-noise"
RELIABILITIES = (0.9, 0.7, 0.5, 0.3)
NS = (50, 200, 500, 2000)
FULL = {
    "reliabilities": RELIABILITIES,
    "ns": NS,
    "reps": 400,
    "ref_reps": 100,
    "vb_reps": 100,
    "ref_draws": 500,
}
QUICK = {
    "reliabilities": (0.9, 0.5),
    "ns": (50, 500),
    "reps": 30,
    "ref_reps": 4,
    "vb_reps": 3,
    "ref_draws": 250,
}
SEED = 1_987_411
CONFIDENCE = 0.95
Z = 1.959963984540054
X_COV = np.array([[1.0, 0.5], [0.5, 1.0]])
THETA = {"bgtls": np.array([1.5, -0.7, 0.5]), "btls": np.array([1.5, -0.7])}
NAMES = {"bgtls": ("x1", "x2", "intercept"), "btls": ("x1", "x2")}
SBC_SD = 0.5
WEAK_SD = 10.0


def noise_sd(reliability: float) -> float:
    """Noise sd with ``var(x) / (var(x) + sd^2) = reliability``, var(x) = 1."""
    return math.sqrt((1.0 - reliability) / reliability)


def simulate(setting: str, theta: np.ndarray, n: int, sd: float, rng) -> np.ndarray:
    """One data set of ``setting`` at ``theta`` with noise sd ``sd`` on the noisy columns."""
    x = rng.standard_normal((n, 2)) @ np.linalg.cholesky(X_COV).T
    if setting == "bgtls":
        D = np.column_stack([x, np.ones(n), x @ theta[:2] + theta[2]])
        E = sd * rng.standard_normal((n, 4))
        E[:, 2] = 0.0
    else:
        D = np.column_stack([x, x @ theta])
        E = sd * rng.standard_normal((n, 3))
    return D + E


def sigma(setting: str, sd: float) -> np.ndarray:
    """Noise covariance of a row."""
    if setting == "bgtls":
        return np.diag([sd**2, sd**2, 0.0, sd**2])
    return sd**2 * np.eye(3)


def _prior(setting: str, form: str) -> Normal | None:
    th = THETA[setting]
    if form == "sbc":
        return Normal(th, SBC_SD**2 * np.eye(th.size))
    if setting == "btls":
        return Normal(np.zeros(th.size), WEAK_SD**2 * np.eye(th.size))
    return None


def _posterior(setting: str, D: np.ndarray, sd: float, prior: Normal | None):
    if setting == "bgtls":
        return BGTLSPosterior.from_data(D, sigma(setting, sd), prior=prior)
    return NormalPriorTLSPosterior.from_data(D, sd**2, prior.mean, prior.cov)


def _reference(setting, D, sd, prior, draws, rng):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", StructuralSamplerWarning)
        model = StructuralEIV(D, sigma(setting, sd), prior=prior)
        idata = model.sample(draws=draws, chains=4, warmup=100, rng=rng)
    x = idata.posterior["theta"].values.reshape(-1, D.shape[1] - 1)
    lo, hi = np.quantile(x, [0.5 * (1 - CONFIDENCE), 0.5 * (1 + CONFIDENCE)], axis=0)
    return {
        "mean": x.mean(axis=0),
        "cov": np.cov(x, rowvar=False),
        "lo": lo,
        "hi": hi,
        "acceptance": float(idata.attrs["acceptance_rate"]),
        "warned": any(issubclass(w.category, StructuralSamplerWarning) for w in caught),
    }


def _cell(args: tuple) -> dict:
    """All data sets of one (setting, form, reliability, N) cell; picklable for map_fn."""
    setting, form, rel, n, cfg, seed = args
    rng = np.random.default_rng(
        [seed, ("bgtls", "btls").index(setting), ("fixed", "sbc").index(form), int(rel * 100), n]
    )
    sd = noise_sd(rel)
    prior = _prior(setting, form)
    methods = ["laplace", "eiv"]
    if setting == "btls":
        methods.append("vb")
    if form == "fixed":
        methods.append("structural")
    m = THETA[setting].size
    reps = cfg["reps"]
    est = {k: np.full((reps, m), np.nan) for k in methods}
    sds = {k: np.full((reps, m), np.nan) for k in methods}
    cov = {k: np.full((reps, m), np.nan) for k in methods}
    kl = {k: [] for k in methods if k != "structural"}
    secs = dict.fromkeys(methods, 0.0)
    ref_info = {"acceptance": [], "warned": 0}
    truths = np.empty((reps, m))
    for r in range(reps):
        theta = prior.sample(rng=rng) if form == "sbc" else THETA[setting]
        truths[r] = theta
        D = simulate(setting, theta, n, sd, rng)
        post = _posterior(setting, D, sd, prior)
        fits: dict[str, Any] = {}
        for k in methods:
            if k == "vb" and r >= cfg["vb_reps"]:
                continue
            if k == "structural" and r >= cfg["ref_reps"]:
                continue
            t0 = time.perf_counter()
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    if k == "laplace":
                        fits[k] = post.laplace()
                    elif k == "eiv":
                        fits[k] = eiv_normal(post)
                    elif k == "vb":
                        fits[k] = post.vb()
                if k == "structural":
                    fits[k] = _reference(
                        setting, D, sd, prior if setting == "btls" else None, cfg["ref_draws"], rng
                    )
            except (ValueError, ArithmeticError, np.linalg.LinAlgError):
                fits[k] = None
            secs[k] += time.perf_counter() - t0
            f = fits[k]
            if f is None:
                continue
            if k == "structural":
                est[k][r], sds[k][r] = f["mean"], np.sqrt(np.diag(f["cov"]))
                cov[k][r] = (f["lo"] <= theta) & (theta <= f["hi"])
                ref_info["acceptance"].append(f["acceptance"])
                ref_info["warned"] += int(f["warned"])
            else:
                est[k][r], sds[k][r] = f.mean, f.std
                cov[k][r] = np.abs(f.mean - theta) <= Z * f.std
        ref = fits.get("structural")
        if ref is not None:
            try:
                gref = Normal(ref["mean"], ref["cov"])
            except ValueError:
                gref = None
            for k in kl:
                if gref is not None and fits.get(k) is not None:
                    kl[k].append((gref.kl(fits[k]), fits[k].kl(gref)))
    out = []
    names = NAMES[setting]
    for k in methods:
        tried = cfg["vb_reps"] if k == "vb" else cfg["ref_reps"] if k == "structural" else reps
        tried = min(tried, reps)
        ok = ~np.isnan(est[k][:tried, 0])
        e = est[k][:tried][ok] - truths[:tried][ok]
        s = sds[k][:tried][ok]
        c = cov[k][:tried][ok]
        nok = int(ok.sum())
        kls = np.array(kl.get(k, [])).reshape(-1, 2)
        for j, name in enumerate(names):
            cj = float(c[:, j].mean()) if nok else float("nan")
            row = {
                "setting": setting,
                "form": form,
                "reliability": rel,
                "n": n,
                "method": k,
                "parameter": name,
                "coverage": cj,
                "coverage_se": math.sqrt(max(cj * (1 - cj), 0.05 * 0.95) / max(nok, 1)),
                "median_abs_err_over_sd": float(np.median(np.abs(e[:, j]) / s[:, j]))
                if nok
                else float("nan"),
                "sd_over_rms_error": float(np.median(s[:, j]) / np.sqrt(np.mean(e[:, j] ** 2)))
                if nok
                else float("nan"),
                "data_sets": nok,
                "failures": tried - nok,
                "ms_per_fit": 1e3 * secs[k] / max(tried, 1),
            }
            if kls.size:
                row["kl_ref_to_q_mean"] = float(kls[:, 0].mean())
                row["kl_ref_to_q_median"] = float(np.median(kls[:, 0]))
                row["kl_q_to_ref_mean"] = float(kls[:, 1].mean())
            if k == "structural" and ref_info["acceptance"]:
                row["acceptance_median"] = float(np.median(ref_info["acceptance"]))
                row["sampler_warnings"] = ref_info["warned"]
            out.append(row)
    return {"rows": out}


# ------------------------------------------------------------------ PMLSM part
def pmlsm_rows(*, quick: bool) -> list[dict]:
    """Rows of the PMLSM calibration: 4 seeds in quick mode, 40 otherwise."""
    from .calibration_pmlsm import pmlsm_calibration

    return list(pmlsm_calibration(quick=quick, seeds=4 if quick else 40,
                                  rng=np.random.default_rng(SEED + 1)))  # fmt: skip


# ------------------------------------------------------------------ outputs
def _fmt(x: Any, digits: int = 3) -> str:
    if isinstance(x, float):
        return "-" if math.isnan(x) else f"{x:.{digits}f}"
    return str(x)


def _grouped(rows: list[dict]):
    groups: dict[tuple, dict[str, list[dict]]] = {}
    for r in rows:
        key = (r["setting"], r["form"], r["reliability"], r["n"])
        groups.setdefault(key, {}).setdefault(r["method"], []).append(r)
    return groups


def markdown(rows: list[dict], pmlsm: list[dict] | None) -> str:
    """Markdown tables (one per setting and form) and the PMLSM rows."""
    out = []
    groups = _grouped(rows)
    for setting, form, title in (
        ("bgtls", "fixed", "B-GTLS, fixed truth, flat prior"),
        ("bgtls", "sbc", "B-GTLS, truth drawn from the prior N(theta_0, 0.5^2 I)"),
        ("btls", "fixed", "B-TLS (Sigma = s^2 I), fixed truth, weak prior N(0, 10^2 I)"),
        ("btls", "sbc", "B-TLS, truth drawn from the prior N(theta_0, 0.5^2 I)"),
    ):
        keys = [k for k in groups if k[0] == setting and k[1] == form]
        if not keys:
            continue
        names = NAMES[setting]
        out.append(f"**{title}** (parameters [{', '.join(names)}]; coverage of the 95 % "
                   "interval / median |err|/sd; failures in brackets)")  # fmt: skip
        out.append("")
        methods = list(groups[keys[0]])
        out.append("| reliability | N | " + " | ".join(methods) + " |")
        out.append("|---|---|" + "---|" * len(methods))
        for key in sorted(keys, key=lambda k: (-k[2], k[3])):
            cells = []
            for meth in methods:
                rs = groups[key].get(meth, [])
                if not rs:
                    cells.append("-")
                    continue
                cov = "/".join(_fmt(r["coverage"], 2) for r in rs)
                med = "/".join(_fmt(r["median_abs_err_over_sd"], 2) for r in rs)
                fail = rs[0]["failures"]
                extra = f" [{fail} of {fail + rs[0]['data_sets']}]" if fail else ""
                cells.append(f"{cov}; {med} (n={rs[0]['data_sets']}){extra}")
            out.append(f"| {key[2]} | {key[3]} | " + " | ".join(cells) + " |")
        out.append("")
    kl_rows = [
        r for r in rows if "kl_ref_to_q_mean" in r and r["parameter"] == NAMES[r["setting"]][0]
    ]
    if kl_rows:
        out.append("**KL to the structural reference** (Gaussian fit to its draws; mean over "
                   "data sets of KL(ref || q), then KL(q || ref))")  # fmt: skip
        out.append("")
        out.append("| setting | reliability | N | method | KL(ref \\|\\| q) | KL(q \\|\\| ref) |")
        out.append("|---|---|---|---|---|---|")
        for r in sorted(
            kl_rows, key=lambda r: (r["setting"], -r["reliability"], r["n"], r["method"])
        ):
            out.append(
                f"| {r['setting']} | {r['reliability']} | {r['n']} | {r['method']} | "
                f"{r['kl_ref_to_q_mean']:.3g} | {r['kl_q_to_ref_mean']:.3g} |"
            )
        out.append("")
    if pmlsm:
        out.append("**PMLSM** (`calibration_pmlsm.py`): 95% coverage and, in brackets, the "
                   "median |error| / sd per parameter [L_d, L_q, R, Psi_PM]; `online` = the "
                   "reported online posterior, `joint` = both equations, `alg6_laplace` = "
                   "Algorithm 6's Laplace surrogates as printed; the eq. 7.26 prior is "
                   "centred at 1.5 theta (deliberately wrong at the fixed truth, right in "
                   "SBC form, where the truth is drawn from it)")  # fmt: skip
        out.append("")
        out.append("| setting | prior | noise / eq. 7.25 | samples | method | records | "
                   "coverage (median \\|err\\|/sd) |")  # fmt: skip
        out.append("|---|---|---|---|---|---|---|")
        groups: dict = {}
        for r in pmlsm:
            key = (r["setting"], r["prior"], r["noise_scale"], r["samples"], r["method"])
            groups.setdefault(key, []).append(r)
        for (setting, prior, noise, samples, method), rs in groups.items():
            cells = ", ".join(f"{r['coverage95']:.2f} ({r['median_abs_err_over_sd']:.2f})"
                              for r in rs)  # fmt: skip
            formed = min(r["n_formed"] for r in rs)
            out.append(f"| {setting} | {prior} | {noise:g} | {samples} | {method} | "
                       f"{formed}/{rs[0]['n_reps']} | {cells} |")  # fmt: skip
        out.append("")
    return "\n".join(out)


def pmlsm_figure(rows: list[dict], path: Path, *, setting: str) -> None:
    """PMLSM: coverage and median |err|/sd against the noise scale, one column per parameter."""
    import matplotlib.pyplot as plt

    sel = [r for r in rows if r["setting"] == setting]
    params = list(dict.fromkeys(r["parameter"] for r in sel))
    lines = list(dict.fromkeys((r["method"], r["prior"]) for r in sel))
    fig, axes = plt.subplots(2, len(params), figsize=(3.2 * len(params), 5.5), sharex=True,
                             squeeze=False)  # fmt: skip
    for c, par in enumerate(params):
        for i, (meth, prior) in enumerate(lines):
            pts = sorted((r["noise_scale"], r["coverage95"], r["coverage_se"],
                          r["median_abs_err_over_sd"]) for r in sel
                         if r["parameter"] == par and r["method"] == meth
                         and r["prior"] == prior)  # fmt: skip
            if not pts:
                continue
            x, cov, se, med = (np.array(t, dtype=float) for t in zip(*pts, strict=True))
            style = {"color": f"C{i}", "marker": "o", "ms": 3,
                     "ls": "-" if prior == "flat" else "--", "label": f"{meth}, {prior}"}
            axes[0, c].errorbar(x * (1 + 0.05 * (i - len(lines) / 2)), cov, yerr=2 * se,
                                capsize=2, **style)  # fmt: skip
            axes[1, c].plot(x, med, **style)
        axes[0, c].axhline(CONFIDENCE, color="k", lw=0.8, ls=":")
        axes[1, c].axhline(0.674, color="k", lw=0.8, ls=":")
        axes[0, c].set_title(par)
        axes[1, c].set_xscale("log")
        axes[1, c].set_yscale("log")
        axes[1, c].set_xlabel("noise / eq. 7.25")
    axes[0, 0].set_ylabel("95% coverage (+-2 SE)")
    axes[1, 0].set_ylabel("median |err| / sd (0.674 calibrated)")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="lower center", ncol=len(lines))
    fig.suptitle(f"PMLSM-RGTLS, {setting}: the eq. 7.26 prior (dashed) is centred at 1.5 theta")
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=100)
    plt.close(fig)


def figure(rows: list[dict], path: Path, *, setting: str, form: str) -> None:
    """Coverage (x1, x2) and median |err|/sd (x2) against N, one column per reliability."""
    import matplotlib.pyplot as plt

    sel = [r for r in rows if r["setting"] == setting and r["form"] == form]
    rels = sorted({r["reliability"] for r in sel}, reverse=True)
    methods = list(dict.fromkeys(r["method"] for r in sel))
    fig, axes = plt.subplots(3, len(rels), figsize=(3.2 * len(rels), 8), sharex=True,
                             squeeze=False)  # fmt: skip
    for c, rel in enumerate(rels):
        for i, meth in enumerate(methods):
            for row_i, (par, key) in enumerate(
                (("x1", "coverage"), ("x2", "coverage"), ("x2", "median_abs_err_over_sd"))
            ):
                pts = sorted(
                    (r["n"], r[key], r.get("coverage_se", 0.0))
                    for r in sel
                    if r["reliability"] == rel and r["method"] == meth and r["parameter"] == par
                )
                if not pts:
                    continue
                n_, v, se = (np.array(t) for t in zip(*pts, strict=True))
                ax = axes[row_i, c]
                if key == "coverage":
                    ax.errorbar(n_ * (1 + 0.04 * (i - 1.5)), v, yerr=2 * se, marker="o", ms=3,
                                capsize=2, color=f"C{i}", label=meth)  # fmt: skip
                else:
                    ax.plot(n_, v, marker="o", ms=3, color=f"C{i}", label=meth)
        for row_i, (ref, lab) in enumerate(
            (
                (CONFIDENCE, "coverage x1"),
                (CONFIDENCE, "coverage x2"),
                (0.674, "median |err|/sd x2"),
            )
        ):
            ax = axes[row_i, c]
            ax.axhline(ref, color="k", lw=0.8, ls="--")
            ax.set_xscale("log")
            if c == 0:
                ax.set_ylabel(lab)
        axes[0, c].set_title(f"reliability {rel}")
        axes[2, c].set_xlabel("N")
    axes[0, 0].legend(fontsize=7, frameon=False)
    fig.suptitle(f"{setting}, {form}: 95% intervals (+-2 binomial SE)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _comparison(rows: list[dict]) -> list[dict]:
    """Headline rows for the reproduced-vs-published table."""
    out = []
    by = {(r["setting"], r["form"], r["reliability"], r["n"], r["method"], r["parameter"]): r
          for r in rows}  # fmt: skip
    for rel, n in ((0.5, 500), (0.9, 500), (0.5, 2000), (0.3, 500)):
        vals, note = [], []
        for meth in ("laplace", "eiv", "structural"):
            rs = [by.get(("bgtls", "fixed", rel, n, meth, p)) for p in NAMES["bgtls"]]
            if all(r is not None for r in rs):
                vals += [r["coverage"] for r in rs]
                note.append(f"{meth} n={rs[0]['data_sets']}")
        if vals:
            out.append({
                "quantity": f"B-GTLS 95% coverage [x1, x2, intercept] laplace / eiv / "
                f"structural, reliability {rel}, N = {n}, fixed truth",
                "thesis": "not reported",
                "ours": vals,
                "note": "; ".join(note),
            })  # fmt: skip
    return out


def run(output_dir: Path, *, quick: bool, map_fn=None) -> dict:
    """Compute the B-(G)TLS cells and the PMLSM rows, write the PNGs; return the record."""
    cfg = QUICK if quick else FULL
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    items = [
        (setting, form, rel, n, cfg, SEED)
        for setting in ("bgtls", "btls")
        for form in ("fixed", "sbc")
        for rel in cfg["reliabilities"]
        for n in cfg["ns"]
    ]
    # the slow cells (structural reference, VB) first, so that a pool stays busy
    items.sort(key=lambda a: (a[1] != "fixed", a[0] != "btls", -a[3]))
    if map_fn is None:
        results = [_cell(a) for a in items]
    else:
        results = map_fn(_cell, items, desc="calibration cells")
    rows = [r for res in results for r in res["rows"]]
    pmlsm = pmlsm_rows(quick=quick)
    pngs = []
    for setting, form in (("bgtls", "fixed"), ("bgtls", "sbc"), ("btls", "fixed"), ("btls", "sbc")):
        name = f"calibration_{setting}_{form}.png"
        figure(rows, output_dir / name, setting=setting, form=form)
        pngs.append(name)
    for setting in sorted({r["setting"] for r in pmlsm}):
        name = f"calibration_pmlsm_{setting.replace(' ', '_')}.png"
        pmlsm_figure(pmlsm, output_dir / name, setting=setting)
        pngs.append(name)
    (output_dir / "calibration.md").write_text(markdown(rows, pmlsm) + "\n")
    return {
        "figure": FIG,
        "png": pngs,
        "settings": _settings(cfg),
        "rows": rows,
        "pmlsm": pmlsm,
        "comparison": _comparison(rows),
        "seconds": time.perf_counter() - t0,
    }


def _settings(cfg: dict) -> dict:
    return {
        "theta": {k: v.tolist() for k, v in THETA.items()},
        "x_cov": X_COV.tolist(),
        "confidence": CONFIDENCE,
        "sbc_prior_sd": SBC_SD,
        "weak_prior_sd": WEAK_SD,
        "seed": SEED,
        **{k: v for k, v in cfg.items()},
    }


def run_noise(output_dir: Path, *, quick: bool, map_fn=None) -> dict:
    """The noise-model rows: unknown noise scale, small-sample default, intrinsic scatter."""
    del map_fn  # each part is a serial loop of cheap deterministic fits
    from . import calibration_noise_scale as _ns

    cfg = QUICK if quick else FULL
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    scale_rows = _ns.noise_scale_calibration(cfg, SEED)
    scatter = scatter_rows(quick=quick)
    md = noise_markdown({"noise_scale": scale_rows, "scatter": scatter})
    (output_dir / "calibration_noise.md").write_text(md + "\n")
    return {
        "figure": FIG_NOISE,
        "settings": _settings(cfg),
        "noise_scale": scale_rows,
        "scatter": scatter,
        "seconds": time.perf_counter() - t0,
    }


def noise_markdown(data: dict) -> str:
    """Markdown of the noise-model rows of :func:`run_noise`'s record."""
    from .calibration_noise_scale import markdown as _ns_markdown

    md = _ns_markdown(data.get("noise_scale", []))
    if data.get("scatter"):
        md += "\n\n" + scatter_markdown(data["scatter"])
    return md


def readme_block(cells: dict, noise: dict) -> str:
    """The calibration block of ``papers/thesis/README.md`` from the two records."""
    return markdown(cells["rows"], cells.get("pmlsm")) + noise_markdown(noise)


FIGURES = {FIG: run, FIG_NOISE: run_noise}

if __name__ == "__main__":  # python -m papers.thesis.calibration DIR: publish the map
    import sys

    from ._runner import publish

    for name in publish(Path(sys.argv[1] if len(sys.argv) > 1 else "out/thesis")):
        print(f"rewrote {name}")
