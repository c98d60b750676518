"""Calibration of the residual checks' null (``residual_eq1``, ``residual_eq2``), piece by piece.

Clean Tab. 7.1 records as in ``bench_pmlsm_checks.py`` (the thesis's input, the first 70%
identify, flat prior), record ``k`` of the ``i``-th noise level with seed
``60_000 + 10_000 i + k`` (independent of that benchmark's). Per equation, on each record:

- the check's statistic as ``identify`` forms it (at the MAP, ``Sigma_j`` from the
  measured signals, the null's moments on every s-th row) and its p-value;
- the same statistic at the true parameters with the true-signal ``Sigma_j`` over every
  row (the null the Monte Carlo test verifies), and with the measured ``Sigma_j``;
- the MAP's drop of ``Q`` against the fit correction ``tr(H^-1 J)`` the null subtracts.

Reported: the fraction of p-values below 0.05 / 0.01 with its binomial SE under a
calibrated null, a KS p-value, the mean and variance of the standardised statistic, the
mean drop against the mean fit correction, and the relative change of ``t' Sigma_j t``
from the measured signals.

Usage::

    python benchmarks/bench_pmlsm_residual_null.py [--records 600] [--samples 20000]
    # -> benchmarks/results/bench_pmlsm_residual_null.json (--output for another path)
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
from bingham_bayes.pmlsm import checks as ck

OUT = Path(__file__).resolve().parent / "results" / "bench_pmlsm_residual_null.json"


def record(seed: int, samples: int, noise: float):
    rng = np.random.default_rng(seed)
    u = pmlsm.prgs(samples, T_s=pmlsm.TABLE_7_1_T_S, T_u=17.24e-3, rng=rng)
    return pmlsm.simulate(pmlsm.PMLSMParams.table_7_1(), u, T_s=pmlsm.TABLE_7_1_T_S,
                          noise_cov=noise * pmlsm.TABLE_7_1_NOISE_COV, rng=rng)  # fmt: skip


def one(rec, n_id: int, theta: np.ndarray) -> list[dict]:
    """Per equation: the check's statistic and the one at the truth (exact and plug-in)."""
    rid = rec.slice(0, n_id)
    res = pmlsm.identify(rid, record_every=0, allow_inconsistent=True)
    est, la, sig = res.estimator, res.lag_aware, rid.signals()
    exact = pmlsm.synthesized_covariance(rec.noise_cov, rid)  # on the noise-free signals
    out = []
    for eq, th, S, Se, H, J, th0 in (
            (1, la.theta_1, res.Sigma_1, exact.Sigma_1, la.H_1, la.J[:3, :3], theta[:3]),
            (2, la.theta_2, res.Sigma_2, exact.Sigma_2, la.H_2, la.J[3:, 3:], theta)):
        a = ck.equation_statistics(est, eq, th, S, sig, H, J)
        kw = {"noise_cov": rec.noise_cov, "T_s": rec.T_s, "pole_pitch": rec.pole_pitch}
        b = ck.residual_statistics(sig, th0, eq, Sigma=Se, **kw)
        c = ck.residual_statistics(sig, th0, eq, Sigma=S, **kw)
        out.append({"z": (a["Q"] - a["mean"]) / np.sqrt(a["var"]), "p": a["p_value"],
                    "z_truth": (b["Q"] - b["mean"]) / np.sqrt(b["var"]),
                    "drop": c["Q"] - a["Q"], "fit_correction": c["mean"] - a["mean"],
                    "b_rel_change": b["Q"] / c["Q"] - 1.0})  # fmt: skip
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", type=int, default=600)
    ap.add_argument("--samples", type=int, default=20_000)
    ap.add_argument("--noise", type=float, nargs="+", default=[0.1, 1.0])
    ap.add_argument("--output", type=Path, default=OUT, help=f"JSON path (default {OUT})")
    args = ap.parse_args()
    theta = pmlsm.PMLSMParams.table_7_1().theta
    load0 = os.getloadavg()
    from _stamp import commit as _commit  # benchmarks/_stamp.py (on the path when run)

    commit = _commit()  # the commit that runs (before the work)
    t0 = time.perf_counter()
    n_id = int(round(args.samples * 0.7))
    cells = []
    for level, noise in enumerate(args.noise):
        per = [[], []]
        for k in range(args.records):
            for eq, r in enumerate(one(record(60_000 + 10_000 * level + k, args.samples, noise),
                                       n_id, theta)):  # fmt: skip
                per[eq].append(r)
        cell = {"noise_scale": noise, "records": args.records, "samples": args.samples,
                "identification_samples": n_id, "equations": {}}  # fmt: skip
        for eq, rows in enumerate(per, start=1):
            v = {key: np.array([r[key] for r in rows]) for key in rows[0]}
            n = v["p"].size
            s = {"below_0.05": float(np.mean(v["p"] < 0.05)),
                 "below_0.01": float(np.mean(v["p"] < 0.01)),
                 "below_0.001": float(np.mean(v["p"] < 0.001)),
                 "se_0.05": float(np.sqrt(0.05 * 0.95 / n)),
                 "se_0.01": float(np.sqrt(0.01 * 0.99 / n)),
                 "ks_uniform_p": float(stats.kstest(v["p"], "uniform").pvalue),
                 "z_mean": float(v["z"].mean()), "z_var": float(v["z"].var(ddof=1)),
                 "z_var_se": float(np.sqrt(2.0 / (n - 1))),
                 "z_truth_var": float(v["z_truth"].var(ddof=1)),
                 "max_abs_z_minus_z_truth": float(np.max(np.abs(v["z"] - v["z_truth"]))),
                 "drop_mean": float(v["drop"].mean()),
                 "drop_mean_se": float(v["drop"].std(ddof=1) / np.sqrt(n)),
                 "fit_correction_mean": float(v["fit_correction"].mean()),
                 "b_rel_change_rms": float(np.sqrt(np.mean(v["b_rel_change"] ** 2)))}
            cell["equations"][f"eq{eq}"] = s
            print(f"noise {noise:g}, eq{eq}: <0.05 {s['below_0.05']:.3f} (SE {s['se_0.05']:.3f})"
                  f", <0.01 {s['below_0.01']:.3f} (SE {s['se_0.01']:.3f}), KS "
                  f"{s['ks_uniform_p']:.2g}; z var {s['z_var']:.3f} (SE {s['z_var_se']:.3f}); "
                  f"drop {s['drop_mean']:.3f} (SE {s['drop_mean_se']:.3f}) vs fit correction "
                  f"{s['fit_correction_mean']:.3f}; plug-in b {s['b_rel_change_rms']:.1e}",
                  flush=True)  # fmt: skip
        cells.append(cell)
    meta = {"date_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "machine": platform.processor() or platform.machine(), "commit": commit,
            "loadavg": [load0, os.getloadavg()], "prior": "flat",
            "wall_s": time.perf_counter() - t0,
            "command": f"python benchmarks/bench_pmlsm_residual_null.py --records "
                       f"{args.records} --samples {args.samples} --noise "
                       + " ".join(map(str, args.noise))
                       + ("" if args.output == OUT else f" --output {args.output}")}  # fmt: skip
    args.output.parent.mkdir(exist_ok=True)
    args.output.write_text(json.dumps({"meta": meta, "cells": cells}, indent=2) + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
