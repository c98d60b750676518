"""Coverage of ``BGTLSPosterior.interval(method="structural")`` on a line fit.

The data sets of ``bench_small_sample.py`` (its simulator, and its seeds for the cells it
also has, so that the default interval's coverage here is its table's): line
``y = 1.5 x + 0.5`` with an error-free intercept, true ``x ~ N(1, 1)``, noise sd on x and
y set by the reliability ``var(x) / (var(x) + sd_x^2)``; ``common``: the same sd on every
row (``Sigma``), ``rows``: per-point sd (``row_var``), x and y sds each the cell's sd
times independent uniform(0.5, 1.5) factors; flat prior. For every data set, paired on
the same data: the structural interval (4,000 draws, ``rng`` from the data set's index)
and the default interval (``post.interval(0.95)``). Per coefficient [slope, intercept]:
coverage of the 95 % interval (binomial SE 0.007 at 1000 data sets, 0.011 at 400) and
median sd / rms error, sd = half-width / 1.96 and error = interval midpoint - truth
(1 when the width is right).

Usage::

    python benchmarks/bench_structural_interval.py [--quick]   # -> results/bench_structural_interval.json
    python scripts/tables.py                                    # its table into benchmarks/README.md
"""  # noqa: E501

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

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_small_sample import THETA, simulate  # noqa: E402 (the same data sets)

from bingham_bayes import BGTLSPosterior  # noqa: E402

OUT = HERE / "results" / "bench_structural_interval.json"
Z = 1.959963984540054
BASE_SEED = 20_261_224  # bench_small_sample's: its cell k has seed BASE_SEED + k
CELLS = [  # (reliability, N, noise, data sets, seed)
    (0.3, 50, "common", 1000, BASE_SEED + 0),
    (0.3, 50, "rows", 1000, BASE_SEED + 1),
    (0.9, 50, "common", 400, BASE_SEED + 3),
    (0.9, 50, "rows", 400, BASE_SEED + 100),
]


def cell(rel: float, n: int, noise: str, reps: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    out = {k: {"hit": [], "sd": [], "err": []} for k in ("structural", "default")}
    failed = {"structural": 0, "default": 0}
    sampler_warnings = 0
    t0 = time.perf_counter()
    for i in range(reps):
        D, V = simulate(rng, n, rel, noise)
        if noise == "rows":
            post = BGTLSPosterior.from_data(D, row_var=V, intercept=True)
        else:
            post = BGTLSPosterior.from_data(D, np.diag(V[0]), intercept=True)
        for name in out:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                try:
                    if name == "structural":
                        lo, hi = post.interval(0.95, method="structural", rng=seed * 10_000 + i)
                    else:
                        lo, hi = post.interval(0.95)
                except ValueError:
                    failed[name] += 1
                    continue
            if name == "structural":
                sampler_warnings += any(
                    type(w.message).__name__ == "StructuralSamplerWarning" for w in caught
                )
            out[name]["hit"].append((lo <= THETA) & (THETA <= hi))
            out[name]["sd"].append((hi - lo) / (2 * Z))
            out[name]["err"].append(0.5 * (lo + hi) - THETA)
    row = {"reliability": rel, "n": n, "noise": noise, "datasets": reps, "seed": seed,
           "seconds": time.perf_counter() - t0,
           "structural_sampler_warnings": int(sampler_warnings)}  # fmt: skip
    for name, r in out.items():
        hit, sd, err = (np.asarray(r[k], dtype=float) for k in ("hit", "sd", "err"))
        row[name] = {
            "failed": failed[name],
            "coverage": hit.mean(axis=0).tolist(),
            "sd_over_rms_error": (np.median(sd, axis=0)
                                  / np.sqrt(np.mean(err**2, axis=0))).tolist(),  # fmt: skip
            "binomial_se": float(np.sqrt(0.95 * 0.05 / max(1, len(hit)))),
        }
    return row


def table(d: dict) -> str:
    """Markdown table of the JSON (scripts/tables.py stamps it)."""
    lines = ["Coverage of the 95 % interval [slope, intercept] and median sd / rms error "
             "(1 when the width is right), paired on the same data sets.", "",
             "| reliability | N | noise | data sets | structural: coverage | sd / rms error "
             "| default: coverage | sd / rms error | structural sampler warnings |",
             "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in d["rows"]:
        s, f = r["structural"], r["default"]
        fail = "".join(f" ({x['failed']} failed)" for x in (s,) if x["failed"])
        lines.append(
            f"| {r['reliability']} | {r['n']} | {r['noise']} | {r['datasets']}{fail} | "
            f"{s['coverage'][0]:.3f}, {s['coverage'][1]:.3f} | "
            f"{s['sd_over_rms_error'][0]:.2f}, {s['sd_over_rms_error'][1]:.2f} | "
            f"{f['coverage'][0]:.3f}, {f['coverage'][1]:.3f} | "
            f"{f['sd_over_rms_error'][0]:.2f}, {f['sd_over_rms_error'][1]:.2f} | "
            f"{r['structural_sampler_warnings']} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="100 data sets per cell")
    args = ap.parse_args()
    from _stamp import commit as _commit  # benchmarks/_stamp.py (on the path when run)

    commit = _commit()  # the commit that runs (before the work)
    uptime = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    load0, t0 = os.getloadavg(), time.perf_counter()
    rows = []
    for rel, n, noise, reps, seed in CELLS:
        r = cell(rel, n, noise, 100 if args.quick else reps, seed)
        rows.append(r)
        print(f"reliability {rel}, N = {n}, {noise}: structural "
              f"{np.round(r['structural']['coverage'], 3)}, default "
              f"{np.round(r['default']['coverage'], 3)} ({r['seconds']:.0f} s)",
              flush=True)  # fmt: skip
    data = {"commit": commit,
            "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "machine_name": f"{platform.processor() or platform.machine()}, "
                            f"{os.cpu_count()} CPUs",
            "uptime": f"load average {load0[0]:.1f} at the start ({uptime})",
            "loadavg_start": list(load0), "loadavg_end": list(os.getloadavg()),
            "seconds": time.perf_counter() - t0,
            "command": "python benchmarks/bench_structural_interval.py"
                       + (" --quick" if args.quick else ""),
            "coefficients": ["slope", "intercept"], "confidence": 0.95,
            "rows": rows}  # fmt: skip
    tmp = OUT.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(OUT)  # written whole or not at all
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
