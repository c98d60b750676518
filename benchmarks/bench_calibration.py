"""Calibration of the B-GTLS intervals: Laplace vs EIV-corrected vs odrpack, same data.

Set-up (the default-interval acceptance test): two correlated true regressors (sd 1,
correlation 0.5), ``y = 1.5 x1 - 0.7 x2 + 0.5``, the same noise sd on x1, x2 and y, an
error-free intercept column, flat prior, 95 % intervals. Cells: reliability
``1 / (1 + noise var)`` of 1/2 (noise sd 1) and 0.9 (noise sd 1/3) at N = 500, and 1/2 at
N = 2000; 400 data sets per cell (binomial SE of a coverage of 0.95: 0.011).

Methods, all on the same data sets:

* ``laplace``: ``BGTLSPosterior.laplace()`` (the curvature of the profile kernel);
* ``eiv``: :func:`bingham_bayes.approx.eiv.eiv_normal` (Fuller's sandwich);
* ``odr``: the peer, ``odrpack.odr_fit`` (weighted ODR, explicit model, analytic
  Jacobians, known weights ``1/sigma^2`` on x1, x2 and y, the intercept a parameter),
  started at the GTLS estimate (never at the truth); interval from its unscaled
  ``sqrt(diag(cov_beta))`` (the right one with known weights) and, as ``odr_scaled``,
  from ``sd_beta`` (scaled by the residual variance; odrpack's default report).

Per method and coefficient: coverage of the true value (with binomial SE), sd / rms
error (median reported sd over the root-mean-square error of the estimate; 1 when the
sd is right), median |error| / sd (0.674 when calibrated). Acceptance: EIV coverage in
[0.92, 0.98] for every coefficient at reliability 1/2, N = 500, and <= 0.98 at 0.9.

Usage::

    python benchmarks/bench_calibration.py            # -> benchmarks/results/bench_calibration.json
    python benchmarks/bench_calibration.py --quick    # 60 data sets per cell (smoke test)
    python benchmarks/bench_calibration.py --table FILE   # print the markdown table of a JSON
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from bingham_bayes import tls as _tls  # noqa: E402
from bingham_bayes.approx.eiv import eiv_normal  # noqa: E402
from bingham_bayes.distributions.bgtls import BGTLSPosterior  # noqa: E402

THETA = np.array([1.5, -0.7, 0.5])
NAMES = ("x1", "x2", "intercept")
X_COV = np.array([[1.0, 0.5], [0.5, 1.0]])
CELLS = ((0.5, 500), (0.9, 500), (0.5, 2000))
REPS, REPS_QUICK = 400, 60
SEED = 20_261_101
Z95 = 1.959963984540054
OUT = HERE / "results" / "bench_calibration.json"


def noise_sd(reliability: float) -> float:
    """Noise sd giving ``reliability = var(x) / (var(x) + noise var)`` with var(x) = 1."""
    return float(np.sqrt((1.0 - reliability) / reliability))


def simulate(n: int, sd: float, reps: int, rng: np.random.Generator) -> np.ndarray:
    """``reps`` data sets ``[x1, x2, 1, y]``, shape (reps, n, 4), noise on x1, x2, y."""
    L = np.linalg.cholesky(X_COV)
    x = rng.standard_normal((reps, n, 2)) @ L.T
    y = x @ THETA[:2] + THETA[2]
    D = np.concatenate([x, np.ones((reps, n, 1)), y[..., None]], axis=2)
    E = sd * rng.standard_normal((reps, n, 4))
    E[..., 2] = 0.0
    return D + E


def _odr(D: np.ndarray, sd: float, beta0: np.ndarray):
    import odrpack

    X = D[:, :2].T
    y = D[:, 3]

    def f(x, b):
        return b[0] * x[0] + b[1] * x[1] + b[2]

    def jac_beta(x, b):
        return np.vstack([x[0], x[1], np.ones_like(x[0])])

    def jac_x(x, b):
        return np.vstack([np.full_like(x[0], b[0]), np.full_like(x[0], b[1])])

    w = 1.0 / sd**2
    res = odrpack.odr_fit(
        f, X, y, beta0, weight_x=np.array([w, w]), weight_y=w, jac_beta=jac_beta, jac_x=jac_x
    )
    return res.beta, np.sqrt(np.diag(res.cov_beta)), np.asarray(res.sd_beta)


def run_cell(reliability: float, n: int, reps: int, seed: int, *, peer: bool = True) -> dict:
    """Estimates and sds of every method over ``reps`` data sets of one cell."""
    sd = noise_sd(reliability)
    Sigma = np.diag([sd**2, sd**2, 0.0, sd**2])
    rng = np.random.default_rng([seed, int(round(100 * reliability)), n])
    Ds = simulate(n, sd, reps, rng)
    methods = ["laplace", "eiv"] + (["odr", "odr_scaled"] if peer else [])
    est = {k: np.full((reps, 3), np.nan) for k in methods}
    sds = {k: np.full((reps, 3), np.nan) for k in methods}
    seconds = dict.fromkeys(methods, 0.0)
    for r, D in enumerate(Ds):
        t0 = time.perf_counter()
        post = BGTLSPosterior.from_data(D, Sigma)
        lap = post.laplace()
        t1 = time.perf_counter()
        eiv = eiv_normal(post)
        t2 = time.perf_counter()
        seconds["laplace"] += t1 - t0
        seconds["eiv"] += t2 - t1 + (t1 - t0)  # the EIV interval needs the posterior too
        est["laplace"][r], sds["laplace"][r] = lap.mean, lap.std
        est["eiv"][r], sds["eiv"][r] = eiv.mean, eiv.std
        if peer:
            t0 = time.perf_counter()
            beta0 = _tls.gtls(D, Sigma)  # a data-based start, as a user would take
            b, s_unscaled, s_scaled = _odr(D, sd, beta0)
            seconds["odr"] += time.perf_counter() - t0
            est["odr"][r], sds["odr"][r] = b, s_unscaled
            est["odr_scaled"][r], sds["odr_scaled"][r] = b, s_scaled
    out = {"reliability": reliability, "n": n, "noise_sd": sd, "reps": reps, "methods": {}}
    for k in methods:
        err = est[k] - THETA
        z = np.abs(err) / sds[k]
        cov = (z <= Z95).mean(axis=0)
        out["methods"][k] = {
            "coverage": cov.tolist(),
            "coverage_se": np.sqrt(cov * (1 - cov) / reps).tolist(),
            "sd_over_rms_error": (
                np.median(sds[k], axis=0) / np.sqrt((err**2).mean(axis=0))
            ).tolist(),
            "median_abs_err_over_sd": np.median(z, axis=0).tolist(),
            "bias": err.mean(axis=0).tolist(),
            "ms_per_fit": 1e3 * seconds.get(k, seconds.get("odr", 0.0)) / reps,
        }
    return out


def acceptance(cells: list[dict]) -> dict:
    """The two acceptance checks of the default (EIV) interval."""
    by = {(c["reliability"], c["n"]): c for c in cells}
    low = by[(0.5, 500)]["methods"]["eiv"]["coverage"]
    high = by[(0.9, 500)]["methods"]["eiv"]["coverage"]
    return {
        "reliability_0.5_N500_eiv_coverage_in_[0.92,0.98]": bool(
            all(0.92 <= c <= 0.98 for c in low)
        ),
        "reliability_0.9_N500_eiv_coverage_<=0.98": bool(all(c <= 0.98 for c in high)),
    }


def _commit() -> str | None:
    from _stamp import commit  # benchmarks/_stamp.py (this folder is on the path when run)

    return commit()


def table(d: dict) -> str:
    """Markdown table of a result JSON."""
    lines = [
        "| reliability | N | method | coverage [x1, x2, intercept] | sd / rms error | "
        "median \\|err\\|/sd (0.674) |",
        "|---|---|---|---|---|---|",
    ]
    for c in d["cells"]:
        for k, r in c["methods"].items():
            cov = ", ".join(f"{v:.3f}" for v in r["coverage"])
            rat = ", ".join(f"{v:.2f}" for v in r["sd_over_rms_error"])
            med = ", ".join(f"{v:.3f}" for v in r["median_abs_err_over_sd"])
            lines.append(f"| {c['reliability']} | {c['n']} | {k} | {cov} | {rat} | {med} |")
    m = d["meta"]
    reps = d["cells"][0]["reps"]
    lines.append("")
    lines.append(
        f"{reps} data sets per cell (binomial SE {np.sqrt(0.95 * 0.05 / reps):.3f} at 0.95); "
        f"acceptance: {', '.join(f'{k}: {v}' for k, v in d['acceptance'].items())}. "
        f"{m['date_utc']}, {m['machine']}, load {m['loadavg_start'][0]:.1f}/"
        f"{m['loadavg_end'][0]:.1f}; `{m['command']}`."
    )
    return "\n".join(lines) + "\n"


def summary_row(d: dict) -> tuple[str, ...]:
    """Row of the benchmarks summary table (benchmarks/summary.py format)."""
    by = {(c["reliability"], c["n"]): c for c in d["cells"]}
    c = by[(0.5, 500)]["methods"]

    def rng(v):
        return f"{min(v):.3f}-{max(v):.3f}"

    return (
        "bench_calibration",
        "odrpack ODR (same data)",
        f"reliability 1/2, N = 500, 95% coverage: EIV {rng(c['eiv']['coverage'])}, "
        f"Laplace {rng(c['laplace']['coverage'])}, ODR {rng(c['odr']['coverage'])}"
        if "odr" in c
        else f"EIV {rng(c['eiv']['coverage'])}, Laplace {rng(c['laplace']['coverage'])}",
        f"{d['meta']['date_utc']}, {d['meta']['machine']}",
        d["meta"]["command"],
    )


def write_readme(d: dict) -> None:
    """Rewrite this benchmark's block of benchmarks/README.md from its JSON."""
    del d  # the registry in scripts/tables.py renders the committed JSON
    from _stamp import write_block  # benchmarks/_stamp.py

    write_block("calibration")


def main(argv: list[str] | None = None) -> int:
    _commit()  # the commit that runs, read before any work (cached)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=f"{REPS_QUICK} data sets per cell")
    ap.add_argument("--no-peer", action="store_true", help="skip odrpack")
    ap.add_argument("--output", type=Path, default=OUT)
    ap.add_argument("--table", type=Path, default=None, help="print the table of a JSON")
    ap.add_argument("--write-readme", action="store_true", help="update benchmarks/README.md")
    args = ap.parse_args(argv)
    if args.table is not None:
        sys.stdout.write(table(json.loads(args.table.read_text())))
        return 0
    reps = REPS_QUICK if args.quick else REPS
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    cells = [run_cell(r, n, reps, SEED, peer=not args.no_peer) for r, n in CELLS]
    d = {
        "meta": {
            "commit": _commit(),
            "date_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores",
            "python": platform.python_version(),
            "numpy": np.__version__,
            "loadavg_start": list(load0),
            "loadavg_end": list(os.getloadavg()),
            "seconds": time.perf_counter() - t0,
            "command": "python benchmarks/bench_calibration.py"
            + (" --quick" if args.quick else ""),
            "seed": SEED,
        },
        "setup": {
            "theta": THETA.tolist(),
            "names": list(NAMES),
            "x_cov": X_COV.tolist(),
            "confidence": 0.95,
            "prior": "flat",
        },
        "cells": cells,
        "acceptance": acceptance(cells),
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.output.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(d, indent=2) + "\n")
    tmp.replace(args.output)  # whole or not at all
    sys.stdout.write(table(d))
    if args.write_readme:
        write_readme(d)
    return 0


if __name__ == "__main__":
    sys.exit(main())
