"""Calibration rows of the small-sample default interval and of the intrinsic-scatter fit.

Part of the calibration map (``python -m papers.thesis calibration``), a row set of its
own beside the B-(G)TLS and PMLSM rows. Line ``y = 1.5 x + 0.5`` with an error-free
intercept, true ``x ~ N(1, 1)``, flat prior, nominal 95 %:

* ``small-sample``: the default interval of ``BGTLSPosterior`` (the EIV interval with the
  small-sample correction of ``bingham_bayes.distributions._small_sample``) next to the
  first-order sandwich (``eiv_covariance``) on the same data, at reliability 0.3, 0.5 and
  0.9 and N = 50 and 200, with a common noise covariance (``common``) and per-point sds
  (``rows``: the cell's sd times uniform(0.5, 1.5) factors);
* ``scatter``: ``BGTLSPosterior.from_data(..., scatter=True)`` with per-point error bars
  ``sx, sy ~ uniform(0.3, 0.7)`` and an intrinsic scatter of sd 0, 0.5 and 1 times the
  rms measurement sd of the residual, N = 50 and 500: coverage of slope and intercept
  and of the one-sided 95 % upper bound of ``sigsqr`` (which covers by construction at
  true scatter 0).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from bingham_bayes import BGTLSPosterior
from bingham_bayes.approx.eiv import eiv_covariance

__all__ = ["markdown", "scatter_rows"]

THETA = np.array([1.5, 0.5])
Z = 1.959963984540054
SD_RANGE = (0.3, 0.7)
S_MEAS = math.sqrt((THETA[0] ** 2 + 1.0) * (0.09 + 0.21 + 0.49) / 3.0)


def _row(part, setting, level, n, method, name, hits, extra=None):
    k = len(hits)
    c = float(np.mean(hits)) if k else float("nan")
    row = {"part": part, "setting": setting, "level": level, "n": n, "method": method,
           "parameter": name, "coverage": c,
           "coverage_se": math.sqrt(max(c * (1 - c), 0.05 * 0.95) / max(k, 1)),
           "data_sets": k}  # fmt: skip
    row.update(extra or {})
    return row


def _small_sample(rel, n, noise, reps, rng):
    hd, hf = [], []
    for _ in range(reps):
        x = 1.0 + rng.standard_normal(n)
        sd = math.sqrt((1.0 - rel) / rel)
        fx = rng.uniform(0.5, 1.5, n) if noise == "rows" else np.ones(n)
        fy = rng.uniform(0.5, 1.5, n) if noise == "rows" else np.ones(n)
        sx, sy = sd * fx / math.sqrt(float(np.mean(fx**2))), sd * fy
        D = np.column_stack([x + sx * rng.standard_normal(n),
                             THETA[0] * x + THETA[1] + sy * rng.standard_normal(n)])  # fmt: skip
        V = np.column_stack([sx, sy]) ** 2
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if noise == "rows":
                    post = BGTLSPosterior.from_data(D, row_var=V, intercept=True)
                else:
                    post = BGTLSPosterior.from_data(D, np.diag(V[0]), intercept=True)
                lo, hi = post.interval(0.95)
                sd1 = np.sqrt(np.diag(eiv_covariance(post)))
        except ValueError:
            continue
        hd.append((lo <= THETA) & (THETA <= hi))
        hf.append(np.abs(post.map() - THETA) <= Z * sd1)
    out = []
    for method, h in (("default", hd), ("first order", hf)):
        h = np.array(h).reshape(-1, 2)
        for j, name in enumerate(("slope", "intercept")):
            out.append(_row("small-sample", noise, rel, n, method, name, h[:, j]))
    return out


def _scatter(factor, n, reps, rng):
    tau = factor * S_MEAS
    ht, hu = [], []
    for _ in range(reps):
        x = 1.0 + rng.standard_normal(n)
        sx, sy = rng.uniform(*SD_RANGE, n), rng.uniform(*SD_RANGE, n)
        y = THETA[0] * x + THETA[1] + tau * rng.standard_normal(n)
        D = np.column_stack([x + sx * rng.standard_normal(n), y + sy * rng.standard_normal(n)])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                post = BGTLSPosterior.from_data(D, row_var=np.column_stack([sx, sy]) ** 2,
                                                intercept=True, scatter=True)  # fmt: skip
                lo, hi = post.interval(0.95)
                ub = post.scatter().upper_bound(0.95)
        except ValueError:
            continue
        ht.append((lo <= THETA) & (THETA <= hi))
        hu.append(tau**2 <= ub)
    ht = np.array(ht).reshape(-1, 2)
    out = [_row("scatter", "per-point", factor, n, "scatter fit", name, ht[:, j])
           for j, name in enumerate(("slope", "intercept"))]  # fmt: skip
    out.append(_row("scatter", "per-point", factor, n, "scatter fit", "sigsqr upper bound", hu))
    return out


def scatter_rows(*, quick: bool, seed: int = 2_026_1224) -> list[dict]:
    """All rows; quick: 8 data sets per cell on a reduced grid; else 400 on the full one."""
    reps = 8 if quick else 400
    rels, ns = ((0.3, 0.9), (50,)) if quick else ((0.3, 0.5, 0.9), (50, 200))
    factors, ns_sc = ((0.0, 1.0), (50,)) if quick else ((0.0, 0.5, 1.0), (50, 500))
    rng = np.random.default_rng(seed)
    rows: list[dict] = []
    for rel in rels:
        for n in ns:
            for noise in ("common", "rows"):
                rows += _small_sample(rel, n, noise, reps, rng)
    for factor in factors:
        for n in ns_sc:
            rows += _scatter(factor, n, reps, rng)
    return rows


def markdown(rows: list[dict]) -> str:
    """Two tables: the small-sample default, and the scatter fit."""
    out = ["#### Small-sample default interval (line with intercept, flat prior)", "",
           "| noise | reliability | N | default slope | default intercept | first-order slope "
           "| first-order intercept | data sets |",
           "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    ss = [r for r in rows if r["part"] == "small-sample"]
    keys = sorted({(r["setting"], r["level"], r["n"]) for r in ss})
    for key in keys:
        c = {(r["method"], r["parameter"]): r for r in ss
             if (r["setting"], r["level"], r["n"]) == key}  # fmt: skip
        vals = [c[(m, p)]["coverage"] for m in ("default", "first order")
                for p in ("slope", "intercept")]  # fmt: skip
        out.append(f"| {key[0]} | {key[1]} | {key[2]} | " + " | ".join(f"{v:.3f}" for v in vals)
                   + f" | {c[('default', 'slope')]['data_sets']} |")  # fmt: skip
    out += ["", "#### Intrinsic scatter (per-point error bars, `scatter=True`)", "",
            "| scatter sd / measurement sd | N | slope | intercept | sigsqr upper bound "
            "| data sets |", "|---|---|---|---|---|---|"]  # fmt: skip
    sc = [r for r in rows if r["part"] == "scatter"]
    for key in sorted({(r["level"], r["n"]) for r in sc}):
        c = {r["parameter"]: r for r in sc if (r["level"], r["n"]) == key}
        out.append(f"| {key[0]} | {key[1]} | {c['slope']['coverage']:.3f} | "
                   f"{c['intercept']['coverage']:.3f} | "
                   f"{c['sigsqr upper bound']['coverage']:.3f} | {c['slope']['data_sets']} |")
    return "\n".join(out)
