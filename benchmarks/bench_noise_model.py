"""The noise model: fit-check p-values, its warning, and the unknown-scale option.

Set-up: a line with an intercept, ``y = 1.0 x + 0.5``, true regressors N(0, 1), noise
variance ``(1 - rel) / rel`` on x (reliability ``rel``) and the same on y; the
B-TLS posteriors (scalar noise, no intercept) fit ``y = 1.0 x``. Variants of
``BGTLSPosterior``: a common ``Sigma`` ("common"), per-point variances (each row's
variances times a factor uniform in 0.5-1.5; "rows"), and two regressors of which the
second is error-free ("exact column"; ``y = 1.0 x1 - 0.5 x2 + 0.5``).

Parts (each its own JSON block):

* ``pvalues``: ``fit_check()`` (default ``null="auto"``) on data that follow the model;
  Kolmogorov-Smirnov test of uniformity of the lower-tail p-value over ``REPS_P`` data
  sets per cell (N = 500 at reliability 0.5 and 0.9, N = 10 at 0.9), the fraction of
  two-sided p-values below 0.05 and below 1e-3, and the rate of the
  ``NoiseModelWarning`` of the first ``map()`` (its false-alarm rate).
* ``nulls``: where the chi-square law is not right (small N, low reliability: common
  ``Sigma`` at N = 10 and reliability 0.5, common ``Sigma`` and per-point variances at
  N = 20 and 50 and reliability 0.3): KS uniformity of the lower-tail p-value with
  ``null="chi2"`` and with ``null="bootstrap"`` on the same data sets (a data set whose
  flat-prior posterior has no finite mode has no fit check and is counted apart).
* ``mistake``: standard deviations given as variances (sx, sy uniform in 0.2-0.3 per
  point, N = 50, line with intercept, ``row_var=[sx, sy]`` instead of
  ``[sx**2, sy**2]``), 200 data sets: the fraction of first ``map()`` calls that warn,
  and the same with the right variances.
* ``scale``: ``noise_scale="unknown"`` (Jeffreys prior), given ``Sigma`` 1/4, 1 and 4
  times the true one, reliability 0.5 and 0.9, N = 50 and 500, ``REPS_S`` data sets per
  cell: coverage of the default 95 % interval of slope and intercept and of the 95 %
  interval of ``c`` (true value: 1 / factor).

Usage::

    python benchmarks/bench_noise_model.py                 # -> results/bench_noise_model.json
    python benchmarks/bench_noise_model.py --quick         # small counts (smoke test)
    python benchmarks/bench_noise_model.py --table FILE    # print the tables of a JSON
    python benchmarks/bench_noise_model.py --write-readme  # also update benchmarks/README.md
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from scipy import stats

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from bingham_bayes import (  # noqa: E402
    BGTLSPosterior,
    BTLSPosterior,
    NoiseModelWarning,
    Normal,
    NormalPriorTLSPosterior,
    simulate_eiv,
)

SEED = 20_261_224
REPS_P, REPS_M, REPS_S = 1000, 200, 400
QUICK = (60, 40, 40)
P_CELLS = ((500, 0.5), (500, 0.9), (10, 0.9))
S_CELLS = tuple((f, r, n) for f in (0.25, 1.0, 4.0) for r in (0.5, 0.9) for n in (50, 500))
VARIANTS = ("BGTLS common", "BGTLS rows", "BGTLS exact column", "BTLS", "NormalPriorTLS")
OUT = HERE / "results" / "bench_noise_model.json"
README = HERE / "README.md"
BEGIN, END = "<!-- noise-model:start -->", "<!-- noise-model:end -->"


def _data(variant: str, n: int, rel: float, rng: np.random.Generator):
    """Data and the posterior-builder of one variant (noise right)."""
    s2 = (1.0 - rel) / rel
    if variant == "BGTLS common":
        S = np.diag([s2, s2])
        D = simulate_eiv([1.0, 0.5], n, Sigma=S, intercept=True, rng=rng)
        return lambda: BGTLSPosterior.from_data(D, S, intercept=True)
    if variant == "BGTLS rows":
        rv = s2 * rng.uniform(0.5, 1.5, (n, 2))
        D = simulate_eiv([1.0, 0.5], n, row_var=rv, intercept=True, rng=rng)
        return lambda: BGTLSPosterior.from_data(D, row_var=rv, intercept=True)
    if variant == "BGTLS exact column":
        S = np.diag([s2, 0.0, s2])
        D = simulate_eiv([1.0, -0.5, 0.5], n, Sigma=S, intercept=True, rng=rng)
        return lambda: BGTLSPosterior.from_data(D, S, intercept=True)
    D = simulate_eiv([1.0], n, Sigma=s2 * np.eye(2), rng=rng)
    if variant == "BTLS":
        return lambda: BTLSPosterior.from_data(D, s2)
    return lambda: NormalPriorTLSPosterior.from_data(D, s2, prior=Normal([0.0], [[100.0]]))


def _warns(build) -> bool:
    post = build()
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        post.map()
    return any(issubclass(x.category, NoiseModelWarning) for x in w)


def part_pvalues(reps: int, rng: np.random.Generator) -> list[dict]:
    out = []
    for variant in VARIANTS:
        for n, rel in P_CELLS:
            t0 = time.perf_counter()
            lo, two, warned, nulls = [], [], 0, set()
            for _ in range(reps):
                build = _data(variant, n, rel, rng)
                fc = build().fit_check()
                lo.append(fc.pvalue_lower)
                two.append(fc.pvalue)
                nulls.add(fc.null)
                warned += _warns(build)
            lo, two = np.array(lo), np.array(two)
            ks = stats.kstest(lo, "uniform")
            out.append(
                {
                    "variant": variant,
                    "N": n,
                    "reliability": rel,
                    "reps": reps,
                    "null": sorted(nulls),
                    "ks_statistic": float(ks.statistic),
                    "ks_pvalue": float(ks.pvalue),
                    "frac_p_below_0.05": float(np.mean(two < 0.05)),
                    "frac_p_below_1e-3": float(np.mean(two < 1e-3)),
                    "warning_rate": warned / reps,
                    "seconds": time.perf_counter() - t0,
                }
            )
            print(out[-1], flush=True)
    return out


NULL_CELLS = (
    ("BGTLS common", 10, 0.5),
    ("BGTLS common", 20, 0.3),
    ("BGTLS common", 50, 0.3),
    ("BGTLS rows", 20, 0.3),
    ("BGTLS rows", 50, 0.3),
)


def part_nulls(reps: int, rng: np.random.Generator) -> list[dict]:
    out = []
    for variant, n, rel in NULL_CELLS:
        t0 = time.perf_counter()
        p = {"chi2": [], "bootstrap": []}
        no_mode = 0
        for _ in range(reps):
            post = _data(variant, n, rel, rng)()
            try:
                fcs = {null: post.fit_check(null=null) for null in p}
            except ValueError:  # no finite mode: the check raises (no statistic)
                no_mode += 1
                continue
            for null, fc in fcs.items():
                p[null].append(fc.pvalue_lower)
        row = {"variant": variant, "N": n, "reliability": rel, "reps": reps,
               "no_finite_mode": no_mode, "seconds": time.perf_counter() - t0}  # fmt: skip
        for null, v in p.items():
            row[f"ks_pvalue_{null}"] = float(stats.kstest(v, "uniform").pvalue)
            row[f"frac_lower_below_0.025_{null}"] = float(np.mean(np.array(v) < 0.025))
            row[f"frac_upper_below_0.025_{null}"] = float(np.mean(np.array(v) > 0.975))
        out.append(row)
        print(row, flush=True)
    return out


def part_mistake(reps: int, rng: np.random.Generator) -> dict:
    n = 50
    flagged = {"sd given as variance": 0, "right variances": 0}
    t0 = time.perf_counter()
    for _ in range(reps):
        sd = rng.uniform(0.2, 0.3, (n, 2))
        D = simulate_eiv(
            [1.0, 0.5], n, row_var=sd**2, intercept=True, x_cov=[[1.0]], rng=rng
        )
        flagged["sd given as variance"] += _warns(
            lambda D=D, sd=sd: BGTLSPosterior.from_data(D, row_var=sd, intercept=True)
        )
        flagged["right variances"] += _warns(
            lambda D=D, sd=sd: BGTLSPosterior.from_data(D, row_var=sd**2, intercept=True)
        )
    res = {k: v / reps for k, v in flagged.items()}
    res.update({"reps": reps, "N": n, "seconds": time.perf_counter() - t0})
    print(res, flush=True)
    return res


def part_scale(reps: int, rng: np.random.Generator) -> list[dict]:
    out = []
    theta = np.array([1.0, 0.5])
    for factor, rel, n in S_CELLS:
        t0 = time.perf_counter()
        s2 = (1.0 - rel) / rel
        S = np.diag([s2, s2])
        hit = np.zeros(3)
        width_c = []
        for _ in range(reps):
            D = simulate_eiv(theta, n, Sigma=S, intercept=True, rng=rng)
            post = BGTLSPosterior.from_data(D, factor * S, intercept=True, noise_scale="unknown")
            lo, hi = post.interval(0.95)
            hit[:2] += (lo <= theta) & (theta <= hi)
            clo, chi = post.scale_posterior().interval(0.95)
            hit[2] += clo <= 1.0 / factor <= chi
            width_c.append(factor * (chi - clo))
        cov = hit / reps
        out.append(
            {
                "factor": factor,
                "reliability": rel,
                "N": n,
                "reps": reps,
                "coverage_slope": float(cov[0]),
                "coverage_intercept": float(cov[1]),
                "coverage_c": float(cov[2]),
                "median_relative_width_c": float(np.median(width_c)),
                "seconds": time.perf_counter() - t0,
            }
        )
        print(out[-1], flush=True)
    return out


def acceptance(d: dict) -> dict:
    acc = {}
    if "pvalues" in d:
        acc["pvalues_uniform_ks_p_min"] = min(c["ks_pvalue"] for c in d["pvalues"])
        acc["false_alarm_rate_max"] = max(c["warning_rate"] for c in d["pvalues"])
    if "nulls" in d:
        for variant in sorted({c["variant"] for c in d["nulls"]}):
            acc[f"bootstrap_ks_p_min_where_chi2_is_not, {variant}"] = min(
                c["ks_pvalue_bootstrap"] for c in d["nulls"] if c["variant"] == variant
            )
    if "mistake" in d:
        m = d["mistake"]
        acc["mistake_flagged_ge_0.99"] = m["sd given as variance"] >= 0.99
        acc["right_flagged_le_0.02"] = m["right variances"] <= 0.02
    if "scale" in d:
        vals = [c[k] for c in d["scale"] for k in ("coverage_slope", "coverage_intercept",
                                                     "coverage_c")]
        acc["scale_coverage_range"] = [min(vals), max(vals)]
        acc["scale_coverage_in_0.917_0.983"] = bool(0.917 <= min(vals) and max(vals) <= 0.983)
    return acc


def table(d: dict) -> str:
    m = d["meta"]
    lines = [f"Machine {m['machine']}; per part (date, commit, 1-min load at start, seconds):"]
    for part, pm in d.get("meta_parts", {}).items():
        lines.append(
            f"`{part}` {pm['date_utc']}, {pm['commit']}, load {pm['loadavg_start'][0]:.1f}, "
            f"{pm['seconds']:.0f} s" + (" (quick)" if pm.get("quick") else "") + ";"
        )
    lines += [f"last command `{m['command']}`.", ""]
    if "pvalues" in d:
        lines += [
            "Fit-check p-values on data that follow the model (uniform if right):",
            "",
            "| posterior | N | reliability | null | KS p | p < 0.05 | p < 1e-3 | warned |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for c in d["pvalues"]:
            lines.append(
                f"| {c['variant']} | {c['N']} | {c['reliability']} | {'/'.join(c['null'])} "
                f"| {c['ks_pvalue']:.3f} | {c['frac_p_below_0.05']:.3f} | "
                f"{c['frac_p_below_1e-3']:.3f} | {c['warning_rate']:.3f} |"
            )
        lines.append(f"\n({d['pvalues'][0]['reps']} data sets per cell.)\n")
    if "nulls" in d:
        lines += [
            "Where the chi-square law is not right (small N, low reliability): "
            "KS p-value of uniformity, and the fractions of lower / upper one-sided p-values "
            "below 0.025 (0.025 each when right):",
            "",
            "| posterior | N | reliability | KS p, chi2 | KS p, bootstrap | tails, chi2 "
            "| tails, bootstrap |",
            "|---|---|---|---|---|---|---|",
        ]
        for c in d["nulls"]:
            lines.append(
                f"| {c['variant']} | {c['N']} | {c['reliability']} | "
                f"{c['ks_pvalue_chi2']:.2g} | "
                f"{c['ks_pvalue_bootstrap']:.3f} | {c['frac_lower_below_0.025_chi2']:.3f} / "
                f"{c['frac_upper_below_0.025_chi2']:.3f} | "
                f"{c['frac_lower_below_0.025_bootstrap']:.3f} / "
                f"{c['frac_upper_below_0.025_bootstrap']:.3f} |"
            )
        lines.append(f"\n({d['nulls'][0]['reps']} data sets per cell.)\n")
    if "mistake" in d:
        mm = d["mistake"]
        lines += [
            f"Standard deviations given as variances (sx, sy uniform in 0.2-0.3, N = "
            f"{mm['N']}, {mm['reps']} data sets): warned in "
            f"{mm['sd given as variance']:.3f}; with the right variances in "
            f"{mm['right variances']:.3f}.",
            "",
        ]
    if "scale" in d:
        lines += [
            "`noise_scale=\"unknown\"`: coverage of the 95 % intervals (true c = 1 / factor):",
            "",
            "| given / true Sigma | reliability | N | slope | intercept | c |",
            "|---|---|---|---|---|---|",
        ]
        for c in d["scale"]:
            lines.append(
                f"| {c['factor']} | {c['reliability']} | {c['N']} | "
                f"{c['coverage_slope']:.3f} | {c['coverage_intercept']:.3f} | "
                f"{c['coverage_c']:.3f} |"
            )
        lines.append(f"\n({d['scale'][0]['reps']} data sets per cell, binomial SE 0.011 at 400.)")
    return "\n".join(lines) + "\n"


def write_readme(d: dict) -> None:
    text = README.read_text()
    block = f"{BEGIN}\n{table(d)}{END}"
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        _, tail = rest.split(END, 1)
        text = head + block + tail
    else:
        text = text.rstrip("\n") + (
            "\n\n## bench_noise_model: the fit check, its warning and the unknown noise scale\n\n"
            "`python benchmarks/bench_noise_model.py --write-readme` (set-up in its "
            f"docstring).\n\n{block}\n"
        )
    README.write_text(text)


def _commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=HERE, capture_output=True, text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small counts (smoke test)")
    ap.add_argument("--parts", default="pvalues,nulls,mistake,scale")
    ap.add_argument("--output", type=Path, default=OUT)
    ap.add_argument("--table", type=Path, default=None)
    ap.add_argument("--write-readme", action="store_true")
    args = ap.parse_args(argv)
    if args.table is not None:
        sys.stdout.write(table(json.loads(args.table.read_text())))
        return 0
    rp, rm, rs = QUICK if args.quick else (REPS_P, REPS_M, REPS_S)
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    bad = set(parts) - {"pvalues", "nulls", "mistake", "scale"}
    if bad:
        ap.error(f"--parts: unknown part(s) {sorted(bad)}")
    load0 = os.getloadavg()
    commit = _commit()  # of the code that runs (taken before the long work)
    t0 = time.perf_counter()
    d: dict = {}
    if args.output.exists():  # parts run separately are merged into one JSON
        d = json.loads(args.output.read_text())
    gen = np.random.default_rng(SEED)
    seeds = dict(zip(("pvalues", "mistake", "scale", "nulls"), gen.spawn(4), strict=True))
    runners = {
        "pvalues": lambda: part_pvalues(rp, seeds["pvalues"]),
        "nulls": lambda: part_nulls(rp, seeds["nulls"]),
        "mistake": lambda: part_mistake(rm, seeds["mistake"]),
        "scale": lambda: part_scale(rs, seeds["scale"]),
    }
    d.setdefault("meta_parts", {})
    for part in ("pvalues", "nulls", "mistake", "scale"):
        if part in parts:
            tp, lp = time.perf_counter(), os.getloadavg()
            d[part] = runners[part]()
            d["meta_parts"][part] = {
                "date_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
                "commit": commit,
                "loadavg_start": list(lp),
                "seconds": time.perf_counter() - tp,
                "quick": bool(args.quick),
            }
    d["meta"] = {
        "date_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores",
        "commit": commit,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "loadavg_start": list(load0),
        "loadavg_end": list(os.getloadavg()),
        "seconds": time.perf_counter() - t0,
        "command": "python benchmarks/bench_noise_model.py"
        + (" --quick" if args.quick else "")
        + ("" if args.parts == "pvalues,nulls,mistake,scale" else f" --parts {args.parts}"),
        "seed": SEED,
    }
    d["acceptance"] = acceptance(d)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.output.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(d, indent=2) + "\n")
    tmp.replace(args.output)  # whole or not at all
    sys.stdout.write(table(d))
    if args.write_readme:
        write_readme(d)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
