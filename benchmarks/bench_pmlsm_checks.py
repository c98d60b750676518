"""False-note rates of the record checks on clean records, and the estimated noise scale.

Tab. 7.1 motor, the thesis's input (voltages N(0, 10 I) held 17.24 ms), 20,000-sample
records identified as ``bingham-bayes pmlsm identify`` does (the first 70% identify with
a flat prior, the last 30% validate), at 1/10 and 1 of the eq. 7.25 noise:

- per check, the fraction of clean records on which it fails (a false note; the
  ``large_sample`` note is reported too, but it is no consistency test: it says the
  intervals are in the regime where they are too narrow);
- the residual checks' p-values (uniform under a calibrated null: the fraction below
  0.05 / 0.01 with its binomial standard error under that null, and a
  Kolmogorov-Smirnov p-value);
- ``prior_distance`` with a prior drawn around the truth, N(theta + e, diag((0.2
  theta)^2)), e from the same normal (compatible by construction);
- the noise scale: on the first ``--scale-records`` records at 1/10 noise, identified
  with the noise covariance times 1/4 and 4: whether the checks flag it without
  ``noise_scale="estimate"`` and the 95% coverage with it.

Each noise level draws its own records (record ``k`` of the ``i``-th level has seed
``10_000 + 1_000_000 i + k``): the levels are independent measurements, not the same
noise draws at another scale.

Usage::

    python benchmarks/bench_pmlsm_checks.py [--records 300] [--scale-records 200]
    # -> benchmarks/results/bench_pmlsm_checks.json (--output for another path)
    python benchmarks/bench_pmlsm_checks.py --table   # its markdown tables
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import time
from pathlib import Path

import numpy as np
from scipy import stats

from bingham_bayes import pmlsm
from bingham_bayes.distributions.normal import Normal
from bingham_bayes.pmlsm import checks as ck

OUT = Path(__file__).resolve().parent / "results" / "bench_pmlsm_checks.json"
Z95 = 1.959963984540054


def record(seed: int, samples: int, noise: float):
    rng = np.random.default_rng(seed)
    u = pmlsm.prgs(samples, T_s=pmlsm.TABLE_7_1_T_S, T_u=17.24e-3, rng=rng)
    return pmlsm.simulate(pmlsm.PMLSMParams.table_7_1(), u, T_s=pmlsm.TABLE_7_1_T_S,
                          noise_cov=noise * pmlsm.TABLE_7_1_NOISE_COV, rng=rng)  # fmt: skip


def _wilson(k: int, n: int) -> list[float]:
    """95% Wilson interval of a proportion k / n."""
    if n == 0:
        return [float("nan"), float("nan")]
    p, z = k / n, Z95
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return [float(c - h), float(c + h)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", type=int, default=300)
    ap.add_argument("--scale-records", type=int, default=200)
    ap.add_argument("--samples", type=int, default=20_000)
    ap.add_argument("--noise", type=float, nargs="+", default=[0.1, 1.0])
    ap.add_argument("--output", type=Path, default=OUT, help=f"JSON path (default {OUT})")
    ap.add_argument("--table", action="store_true", help="print the tables of the last run")
    args = ap.parse_args()
    if args.table:
        print(table(json.loads(args.output.read_text())))
        return
    theta = pmlsm.PMLSMParams.table_7_1().theta
    load0 = os.getloadavg()
    from _stamp import commit as _commit  # benchmarks/_stamp.py (on the path when run)

    commit = _commit()  # the commit that runs (before the work)
    t_start = time.perf_counter()
    n_id = int(round(args.samples * 0.7))
    cells = []
    scale_rows = {0.25: [], 4.0: []}
    for level, noise in enumerate(args.noise):
        fails: dict[str, int] = {}
        ran: dict[str, int] = {}
        pvals = {"residual_eq1": [], "residual_eq2": [], "equations_agree": [],
                 "prior_distance": []}  # fmt: skip
        cover = []
        bands = []  # validation: [MSE, band low, band high] / floor
        t_checks = []
        rng = np.random.default_rng(12345)
        for k in range(args.records):
            rec = record(10_000 + 1_000_000 * level + k, args.samples, noise)
            rid, rval = rec.slice(0, n_id), rec.slice(n_id, None)
            res = pmlsm.identify(rid, record_every=0, allow_inconsistent=True)
            found = list(res.checks)
            val = band = None
            if np.all(res.posterior.mean[:2] > 0):
                val = pmlsm.validate(res.posterior.mean, rval, skip=100)
                band = pmlsm.validate.validation_band(res, rval, skip=100)
                bands.append([val.mse / band.floor, band.note[0] / band.floor,
                              band.note[1] / band.floor])  # fmt: skip
            found.append(ck.check_validation(None if val is None else val.mse, rec.noise_cov,
                                             samples=len(rval) - 100, band=band))  # fmt: skip
            sd_p = 0.2 * theta
            mu_p = theta + sd_p * rng.standard_normal(4)
            prior = Normal(mu_p, np.diag(sd_p**2))
            found.append(ck._prior_distance(prior, res.posterior))
            for c in found:
                if c.severity == "skipped":
                    continue
                ran[c.name] = ran.get(c.name, 0) + 1
                fails[c.name] = fails.get(c.name, 0) + int(c.failed)
                if c.name in pvals and c.p_value is not None:
                    pvals[c.name].append(c.p_value)
            post = res.posterior
            cover.append(np.abs(post.mean - theta) <= Z95 * post.std)
            if k < 5:
                t0 = time.perf_counter()
                pmlsm.identify(rid, record_every=0, allow_inconsistent=True)
                t1 = time.perf_counter()
                pmlsm.identify(rid, record_every=0, checks=False)
                t_checks.append([t1 - t0, time.perf_counter() - t1])
            if noise == 0.1 and k < args.scale_records:
                for f in scale_rows:
                    r2 = pmlsm.identify(rid, noise_cov=f * rec.noise_cov, record_every=0,
                                        allow_inconsistent=True)  # fmt: skip
                    flagged = [c.name for c in r2.checks if c.severity == "error"]
                    r3 = pmlsm.identify(rid, noise_cov=f * rec.noise_cov, record_every=0,
                                        allow_inconsistent=True, noise_scale="estimate")
                    p3 = r3.posterior
                    scale_rows[f].append({
                        "flagged_without": flagged,
                        "covered_with": (np.abs(p3.mean - theta) <= Z95 * p3.std).tolist(),
                        "scale": [r3.noise_scale["eq1"]["scale"],
                                  r3.noise_scale["eq2"]["scale"]],
                        "scale_covered": [lo <= 1 / f <= hi for lo, hi in
                                          (r3.noise_scale["eq1"]["interval"],
                                           r3.noise_scale["eq2"]["interval"])],
                    })  # fmt: skip
        per = {}
        for name in ran:
            per[name] = {"records": ran[name], "failed": fails[name],
                         "rate": fails[name] / ran[name],
                         "rate_ci95": _wilson(fails[name], ran[name])}  # fmt: skip
        pv = {}
        for name, ps in pvals.items():
            ps = np.array(ps)
            if ps.size:
                pv[name] = {"n": int(ps.size), "below_0.05": float(np.mean(ps < 0.05)),
                            "below_0.01": float(np.mean(ps < 0.01)),
                            "below_0.001": float(np.mean(ps < 0.001)),
                            # binomial SE of the fractions if the null is calibrated
                            "se_0.05": float(np.sqrt(0.05 * 0.95 / ps.size)),
                            "se_0.01": float(np.sqrt(0.01 * 0.99 / ps.size)),
                            "ks_uniform_p": float(stats.kstest(ps, "uniform").pvalue)}
        cv = np.array(cover)
        bd = np.array(bands).reshape(-1, 3)
        up = np.isfinite(bd[:, 2])
        vband = {"records": int(bd.shape[0]), "upper_end_finite": int(up.sum()),
                 "mse_over_floor_min_max": [float(bd[:, 0].min()), float(bd[:, 0].max())],
                 "low_median": float(np.median(bd[:, 1])),
                 "high_median_where_finite": float(np.median(bd[up, 2])) if up.any() else None,
                 "high_range_where_finite": ([float(bd[up, 2].min()), float(bd[up, 2].max())]
                                             if up.any() else None)}  # fmt: skip
        cell = {"noise_scale": noise, "records": args.records, "samples": args.samples,
                "identification_samples": n_id, "checks": per, "p_values": pv,
                "coverage95": cv.mean(axis=0).tolist(), "validation_band": vband,
                "wall_s_identify_with_without_checks": np.mean(t_checks, axis=0).tolist()}
        cells.append(cell)
        print(f"noise {noise:g}: " + ", ".join(
            f"{n} {v['failed']}/{v['records']}" for n, v in per.items()))
        print("   p-values: " + ", ".join(
            f"{n} <0.05 {v['below_0.05']:.3f} (SE {v['se_0.05']:.3f}) <0.01 "
            f"{v['below_0.01']:.3f} (SE {v['se_0.01']:.3f}) "
            f"KS {v['ks_uniform_p']:.2g}" for n, v in pv.items()))  # fmt: skip
        print(f"   validation band: {vband}")
        print(f"   coverage {np.round(cv.mean(axis=0), 3).tolist()}, identify with / without "
              f"checks {np.round(np.mean(t_checks, axis=0), 3).tolist()} s")
    scale_out = {}
    for f, rows in scale_rows.items():
        if not rows:
            continue
        cov = np.array([r["covered_with"] for r in rows]).mean(axis=0)
        flagged = sum(bool(r["flagged_without"]) for r in rows)
        scale_out[str(f)] = {"records": len(rows), "flagged_without": flagged,
                             "coverage95_with": cov.tolist(),
                             "scale_interval_coverage": np.mean(
                                 [r["scale_covered"] for r in rows], axis=0).tolist(),
                             "median_scale": np.median([r["scale"] for r in rows],
                                                       axis=0).tolist()}  # fmt: skip
        print(f"noise cov x {f:g}: flagged without the option {flagged}/{len(rows)}, coverage "
              f"with it {np.round(cov, 3).tolist()}")
    meta = {"date_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "machine": platform.processor() or platform.machine(), "commit": commit,
            "loadavg": [load0, os.getloadavg()], "prior": "flat",
            "wall_s": time.perf_counter() - t_start,
            "command": "python benchmarks/bench_pmlsm_checks.py " + " ".join(
                f"--{k.replace('_', '-')} {v if not isinstance(v, list) else ' '.join(map(str, v))}"
                for k, v in vars(args).items() if k not in ("table", "output"))
            + ("" if args.output == OUT else f" --output {args.output}")}  # fmt: skip
    args.output.parent.mkdir(exist_ok=True)
    args.output.write_text(json.dumps({"meta": meta, "cells": cells, "noise_scale": scale_out},
                                      indent=2) + "\n")  # fmt: skip
    print(f"wrote {args.output}")


def table(res: dict) -> str:
    """Markdown tables of a run: false-note rates per check; the noise-scale option."""
    m = res["meta"]
    cells = res["cells"]
    names = list(cells[0]["checks"])
    head = "| check | " + " | ".join(
        f"noise {c['noise_scale']:g}: failed / records (95% CI)" for c in cells) + " |"
    lines = [f"Clean records ({m['command']}; {m['date_utc']}, commit {m.get('commit')}, "
             f"{m['machine']}, load {m['loadavg'][0][0]:.1f}; {cells[0]['samples']} samples, "
             f"first {cells[0]['identification_samples']} identify, flat prior):", "", head,
             "|---|" + "---|" * len(cells)]  # fmt: skip
    for n in names:
        row = f"| {n} |"
        for c in cells:
            v = c["checks"].get(n)
            row += (" - |" if v is None else f" {v['failed']}/{v['records']} "
                    f"({v['rate_ci95'][0]:.3f}-{v['rate_ci95'][1]:.3f}) |")
        lines.append(row)
    lines += ["", "| p-values under the null | " + " | ".join(
        f"noise {c['noise_scale']:g}: < 0.05, < 0.01, KS p" for c in cells) + " |",
        "|---|" + "---|" * len(cells)]  # fmt: skip
    for n in cells[0]["p_values"]:
        row = f"| {n} |"
        for c in cells:
            v = c["p_values"].get(n)
            row += (" - |" if v is None else f" {v['below_0.05']:.3f}, {v['below_0.01']:.3f}, "
                    f"{v['ks_uniform_p']:.2g} |")
        lines.append(row)
    v0 = next(iter(cells[0]["p_values"].values()), {})
    if "se_0.05" in v0:
        lines += ["", f"Binomial SE of the fractions under a calibrated null ({v0['n']} "
                  f"records): {v0['se_0.05']:.3f} (< 0.05), {v0['se_0.01']:.3f} (< 0.01)."]
    if all("validation_band" in c for c in cells):
        lines += ["", "| validation band (MSE / floor) | " + " | ".join(
            f"noise {c['noise_scale']:g}" for c in cells) + " |", "|---|" + "---|" * len(cells)]
        rows = {"records with a finite upper end": lambda b: (
                    f"{b['upper_end_finite']}/{b['records']}"),
                "MSE / floor, min-max": lambda b: "{:.3f}-{:.3f}".format(
                    *b["mse_over_floor_min_max"]),
                "lower end, median": lambda b: f"{b['low_median']:.3f}",
                "upper end where finite, median (range)": lambda b: (
                    "-" if b["high_median_where_finite"] is None else
                    f"{b['high_median_where_finite']:.3f} ({b['high_range_where_finite'][0]:.2f}"
                    f"-{b['high_range_where_finite'][1]:.3g})")}  # fmt: skip
        for label, fmt in rows.items():
            lines.append(f"| {label} | " + " | ".join(fmt(c["validation_band"]) for c in cells)
                         + " |")
    ns = res.get("noise_scale", {})
    if ns:
        lines += ["", "| noise covariance given | records | flagged without the option | "
                  "95% coverage with `noise_scale='estimate'` [L_d, L_q, R, Psi_PM] | scale "
                  "interval covers |", "|---|---|---|---|---|"]  # fmt: skip
        for f, v in ns.items():
            lines.append(f"| {float(f):g} x true | {v['records']} | {v['flagged_without']} | "
                         + ", ".join(f"{c:.3f}" for c in v["coverage95_with"]) + " | "
                         + ", ".join(f"{c:.3f}" for c in v["scale_interval_coverage"]) + " |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
