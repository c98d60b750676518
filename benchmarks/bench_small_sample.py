"""Coverage of the default (small-sample corrected EIV) interval of a line fit.

Line ``y = 1.5 x + 0.5`` with an error-free intercept, true ``x ~ N(1, 1)``, noise sd on x
and y set by the reliability ``var(x) / (var(x) + sd_x^2)``; ``common``: the same sd on
every row (``Sigma``), ``rows``: per-point sd (``row_var``), x and y sds each the cell's
sd times independent uniform(0.5, 1.5) factors (x's rescaled to mean square 1); flat
prior. For every data set: the default 95 % interval (``post.interval(0.95)``, the
corrected EIV interval of ``bingham_bayes.distributions._small_sample``) and the
first-order sandwich (``eiv_covariance``) on the same data. Coverage per coefficient
[slope, intercept]; binomial SE 0.007 at 1000 data sets, 0.011 at 400.

Usage::

    python benchmarks/bench_small_sample.py [--quick]   # -> results/bench_small_sample.json
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import subprocess
import time
import warnings
from pathlib import Path

import numpy as np

from bingham_bayes import BGTLSPosterior
from bingham_bayes.approx.eiv import eiv_covariance

OUT = Path(__file__).resolve().parent / "results" / "bench_small_sample.json"
THETA = np.array([1.5, 0.5])
Z = 1.959963984540054
CELLS = [  # (reliability, N, noise, data sets)
    (0.3, 50, "common", 1000),
    (0.3, 50, "rows", 1000),
    (0.5, 50, "common", 400),
    (0.9, 50, "common", 400),
    (0.3, 500, "common", 400),
    (0.5, 200, "rows", 400),
    (0.9, 500, "rows", 400),
]


def simulate(rng, n: int, rel: float, noise: str):
    x = 1.0 + rng.standard_normal(n)
    sd = np.sqrt((1.0 - rel) / rel)
    if noise == "rows":
        f = rng.uniform(0.5, 1.5, n)
        sx = sd * f / np.sqrt(np.mean(f**2))
        sy = sd * rng.uniform(0.5, 1.5, n)
    else:
        sx = sy = np.full(n, sd)
    D = np.column_stack([x + sx * rng.standard_normal(n),
                         THETA[0] * x + THETA[1] + sy * rng.standard_normal(n)])  # fmt: skip
    return D, np.column_stack([sx**2, sy**2])


def cell(rel: float, n: int, noise: str, reps: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    hit_d, hit_f, failed = [], [], 0
    for _ in range(reps):
        D, V = simulate(rng, n, rel, noise)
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
            failed += 1
            continue
        hit_d.append((lo <= THETA) & (THETA <= hi))
        hit_f.append(np.abs(post.map() - THETA) <= Z * sd1)
    return {"reliability": rel, "n": n, "noise": noise, "datasets": reps, "failed": failed,
            "coverage_default": np.mean(hit_d, axis=0).tolist(),
            "coverage_first_order": np.mean(hit_f, axis=0).tolist(),
            "binomial_se": float(np.sqrt(0.95 * 0.05 / max(1, reps - failed)))}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="100 data sets per cell")
    args = ap.parse_args()
    load0, t0 = os.getloadavg(), time.perf_counter()
    rows = []
    for k, (rel, n, noise, reps) in enumerate(CELLS):
        r = cell(rel, n, noise, 100 if args.quick else reps, seed=20_261_224 + k)
        rows.append(r)
        print(f"reliability {rel}, N = {n}, {noise}: default "
              f"{np.round(r['coverage_default'], 3)}, first order "
              f"{np.round(r['coverage_first_order'], 3)}", flush=True)  # fmt: skip
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError):
        commit = None
    meta = {"date_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "machine": platform.processor() or platform.machine(), "commit": commit,
            "loadavg": [load0, os.getloadavg()], "seconds": time.perf_counter() - t0,
            "coefficients": ["slope", "intercept"], "confidence": 0.95,
            "command": "python benchmarks/bench_small_sample.py" + (" --quick" if args.quick
                                                                   else "")}  # fmt: skip
    OUT.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
