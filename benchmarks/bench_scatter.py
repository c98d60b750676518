"""Intrinsic scatter: coverage of the scatter fit, and agreement with a NUTS latent-variable model.

Line ``y = 1.5 x + 0.5 + eps``, ``eps ~ N(0, tau^2)`` (the intrinsic scatter), true
``x ~ N(1, 1)``, per-point error bars ``sx, sy ~ uniform(0.3, 0.7)`` (rms about 0.52, so
the reliability of x is about 0.79); ``BGTLSPosterior.from_data(D, row_var=...,
intercept=True, scatter=True)``, default flat prior on ``sigsqr = tau^2``. Cells: true
``tau`` = 0, 0.5 and 1 times the rms measurement sd of the residual ``y - 1.5 x``
(``sqrt(1.5^2 + 1)`` times that of y, about 0.93), N = 50 and 500, 400 data sets
(binomial SE 0.011). Per cell: coverage of the default 95 % interval of slope and
intercept, of the one-sided 95 % upper bound of ``sigsqr`` (``scatter().upper_bound``) and
of its equal-tailed interval, the median ``|err|`` / sd of the slope, and (true scatter 0)
how often the posterior mode of ``sigsqr`` is 0. At true scatter 0 every bound >= 0
covers by construction, so that cell's bound coverage is 1 whatever the method.

Agreement: on a few data sets, the same data are fitted by a latent-variable model in
PyMC (NUTS): true x latent with ``x_i ~ N(mu, s^2)`` (weak priors), flat ``sigsqr`` on
[0, inf), Normal(0, 10^2) slope and intercept; mean, sd, and for ``sigsqr`` the median
and 95 % upper bound are compared in units of the NUTS posterior sd.

Usage::

    python benchmarks/bench_scatter.py [--quick] [--no-nuts] [--readme]
    # -> benchmarks/results/bench_scatter.json (--readme: its table in benchmarks/README.md)
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import time
import warnings
from pathlib import Path

import numpy as np

from bingham_bayes import BGTLSPosterior

HERE = Path(__file__).resolve().parent
OUT = HERE / "results" / "bench_scatter.json"
README = HERE / "README.md"
THETA = np.array([1.5, 0.5])
SD_RANGE = (0.3, 0.7)
SY_RMS = float(np.sqrt((SD_RANGE[0] ** 2 + SD_RANGE[0] * SD_RANGE[1] + SD_RANGE[1] ** 2) / 3))
#: rms measurement sd of the residual y - x' theta (sx and sy have the same law)
S_MEAS = float(np.sqrt(THETA[0] ** 2 + 1.0) * SY_RMS)
TAU_FACTORS = (0.0, 0.5, 1.0)
NS = (50, 500)
Z = 1.959963984540054


def simulate(rng, n: int, tau: float):
    x = 1.0 + rng.standard_normal(n)
    sx, sy = rng.uniform(*SD_RANGE, n), rng.uniform(*SD_RANGE, n)
    y = THETA[0] * x + THETA[1] + tau * rng.standard_normal(n)
    D = np.column_stack([x + sx * rng.standard_normal(n), y + sy * rng.standard_normal(n)])
    return D, np.column_stack([sx, sy]) ** 2


def fit(D, V):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return BGTLSPosterior.from_data(D, row_var=V, intercept=True, scatter=True)


def cell(n: int, factor: float, reps: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    tau2 = (factor * S_MEAS) ** 2
    cov, ub, et, zed, mode0, failed = [], [], [], [], [], 0
    t0 = time.perf_counter()
    for _ in range(reps):
        D, V = simulate(rng, n, factor * S_MEAS)
        try:
            post = fit(D, V)
            lo, hi = post.interval(0.95)
            sc = post.scatter()
            u = sc.upper_bound(0.95)
            elo, ehi = sc.interval(0.95)
            mid = 0.5 * (lo + hi)
            sd = (hi - lo) / (2 * Z)
            m0 = post.map()[-1] == 0.0
        except ValueError:
            failed += 1
            continue
        cov.append((lo <= THETA) & (THETA <= hi))
        ub.append(tau2 <= u)
        et.append(elo <= tau2 <= ehi)
        zed.append(abs(mid[0] - THETA[0]) / sd[0])
        mode0.append(m0)
    k = max(1, reps - failed)
    return {"n": n, "tau_over_meas_sd": factor, "sigsqr_true": tau2, "datasets": reps,
            "failed": failed, "coverage_theta": np.mean(cov, axis=0).tolist(),
            "coverage_upper_bound": float(np.mean(ub)),
            "coverage_equal_tailed": float(np.mean(et)),
            "median_abs_err_over_sd_slope": float(np.median(zed)),
            "mode_zero_fraction": float(np.mean(mode0)),
            "binomial_se": float(np.sqrt(0.95 * 0.05 / k)),
            "seconds_per_fit": (time.perf_counter() - t0) / reps}  # fmt: skip


def nuts(D, V, seed: int, draws: int = 1000) -> np.ndarray:
    import pymc as pm

    x, y = D[:, 0], D[:, 1]
    sx, sy = np.sqrt(V[:, 0]), np.sqrt(V[:, 1])
    with pm.Model():
        slope = pm.Normal("slope", 0.0, 10.0)
        icpt = pm.Normal("intercept", 0.0, 10.0)
        mu = pm.Normal("mu_x", 0.0, 10.0)
        s = pm.HalfNormal("sd_x", 10.0)
        sigsqr = pm.HalfFlat("sigsqr")
        xt = pm.Normal("x_true", mu, s, shape=len(x))
        pm.Normal("x_obs", xt, sx, observed=x)
        pm.Normal("y_obs", slope * xt + icpt, pm.math.sqrt(sy**2 + sigsqr), observed=y)
        idata = pm.sample(draws, tune=1000, chains=2, cores=1, random_seed=seed,
                          progressbar=False, compute_convergence_checks=False)  # fmt: skip
    p = idata.posterior
    return np.column_stack([np.asarray(p[v]).reshape(-1) for v in ("slope", "intercept",
                                                                       "sigsqr")])  # fmt: skip


def agreement(n: int, factor: float, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    D, V = simulate(rng, n, factor * S_MEAS)
    post = fit(D, V)
    ours = post.sample((40_000,), rng=seed)
    t0 = time.perf_counter()
    ref = nuts(D, V, seed)
    sec = time.perf_counter() - t0
    sd_ref = ref.std(axis=0)
    out = {"n": n, "tau_over_meas_sd": factor, "nuts_seconds": sec, "nuts_draws": len(ref)}
    for j, name in enumerate(("slope", "intercept", "sigsqr")):
        d = {"mean_diff_over_sd": float((ours[:, j].mean() - ref[:, j].mean()) / sd_ref[j]),
             "sd_ratio": float(ours[:, j].std() / sd_ref[j])}  # fmt: skip
        if name == "sigsqr":
            d["median_diff_over_sd"] = float(
                (post.scatter().median - np.median(ref[:, j])) / sd_ref[j])
            d["upper95_diff_over_sd"] = float(
                (post.scatter().upper_bound(0.95) - np.quantile(ref[:, j], 0.95)) / sd_ref[j])
        out[name] = d
    return out


def markdown(data: dict) -> str:
    m = data["meta"]
    lines = ["<!-- generated by benchmarks/bench_scatter.py --readme from "
             "results/bench_scatter.json; do not edit by hand -->",
             f"Intrinsic scatter (`{m['command']}`; {m['date_utc']}, "
             f"{m['machine']}, commit {m['commit']}, load {m['loadavg'][0][0]:.1f}). "
             "Per-point error bars, line with intercept, 95 % intervals; "
             f"binomial SE {data['rows'][0]['binomial_se']:.3f}.", "",
             "| N | tau / meas. sd | slope | intercept | sigsqr upper bound | sigsqr "
             "equal-tailed | median abs err / sd (slope) | mode 0 |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in data["rows"]:
        c = r["coverage_theta"]
        lines.append(f"| {r['n']} | {r['tau_over_meas_sd']} | {c[0]:.3f} | {c[1]:.3f} | "
                     f"{r['coverage_upper_bound']:.3f} | {r['coverage_equal_tailed']:.3f} | "
                     f"{r['median_abs_err_over_sd_slope']:.3f} | "
                     f"{r['mode_zero_fraction']:.2f} |")  # fmt: skip
    if data.get("agreement"):
        lines += ["", "Agreement with the NUTS latent-variable model (differences in NUTS "
                  "posterior sd):", "",
                  "| N | tau / meas. sd | slope mean | slope sd ratio | intercept mean | "
                  "intercept sd ratio | sigsqr median | sigsqr upper 95 % |",
                  "|---|---|---|---|---|---|---|---|"]  # fmt: skip
        for a in data["agreement"]:
            s, i, v = a["slope"], a["intercept"], a["sigsqr"]
            lines.append(f"| {a['n']} | {a['tau_over_meas_sd']} | {s['mean_diff_over_sd']:+.3f}"
                         f" | {s['sd_ratio']:.3f} | {i['mean_diff_over_sd']:+.3f} | "
                         f"{i['sd_ratio']:.3f} | {v['median_diff_over_sd']:+.3f} | "
                         f"{v['upper95_diff_over_sd']:+.3f} |")  # fmt: skip
    return "\n".join(lines)


def write_readme() -> None:
    """Rewrite this benchmark's block of benchmarks/README.md from its JSON.

    The block is registered in ``scripts/tables.py``, which renders it with
    :func:`markdown` (and ``tests/test_generated_tables.py`` checks it).
    """
    from _stamp import write_block  # benchmarks/_stamp.py (this folder is on the path when run)

    write_block("bench_scatter")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="50 data sets per cell")
    ap.add_argument("--no-nuts", action="store_true", help="skip the PyMC comparison")
    ap.add_argument("--readme", action="store_true", help="only rewrite the README table")
    args = ap.parse_args()
    if args.readme:
        write_readme()
        print(f"updated {README}")
        return
    from _stamp import commit as _commit  # benchmarks/_stamp.py (on the path when run)

    commit = _commit()  # the commit that runs (before the work)
    load0, t0 = os.getloadavg(), time.perf_counter()
    rows = []
    for k, (n, f) in enumerate((n, f) for n in NS for f in TAU_FACTORS):
        r = cell(n, f, 50 if args.quick else 400, seed=7_000 + k)
        rows.append(r)
        print(f"N = {n}, tau/meas. sd = {f}: theta {np.round(r['coverage_theta'], 3)}, upper bound "
              f"{r['coverage_upper_bound']:.3f}, equal-tailed {r['coverage_equal_tailed']:.3f}"
              f", mode 0 {r['mode_zero_fraction']:.2f}", flush=True)  # fmt: skip
    agree = []
    if not args.no_nuts:
        for k, (n, f) in enumerate(((50, 1.0), (500, 1.0), (500, 0.0))):
            a = agreement(n, f, seed=11 + k)
            agree.append(a)
            print(f"NUTS N = {n}, tau/meas. sd = {f}: {json.dumps(a)}", flush=True)
    meta = {"date_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "machine": platform.processor() or platform.machine(), "commit": commit,
            "loadavg": [load0, os.getloadavg()], "seconds": time.perf_counter() - t0,
            "coefficients": ["slope", "intercept"], "sd_range": SD_RANGE,
            "command": "python benchmarks/bench_scatter.py" + (" --quick" if args.quick else "")
            + (" --no-nuts" if args.no_nuts else "")}  # fmt: skip
    data = {"meta": meta, "rows": rows, "agreement": agree}
    OUT.write_text(json.dumps(data, indent=2) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
