"""Coverage of the PMLSM intervals on short records (where large-sample theory ends).

Tab. 7.1 motor, the thesis's input (voltages N(0, 10 I) held 17.24 ms, i.e. one step
every 345 samples), flat prior, ``--records`` records per length and noise level. Per
parameter ``[L_d, L_q, R, Psi_PM]``:

- ``coverage95_sandwich``: the online posterior's normal 95% interval;
- ``coverage95_profile``: ``IdentificationResult.intervals()``, the sandwich interval
  widened by the profile of the objective and kept positive (:mod:`bingham_bayes.pmlsm.profile`),
  with the fraction of unbounded intervals and the median width over the normal one;
- the ``large_sample`` check (the record-length rule): how often it fires, and the
  sandwich coverage on the records where it does not.

Records too weakly excited for their noise are refused by ``identify`` and not counted
(``formed`` says how many were).

Usage::

    python benchmarks/bench_pmlsm_short.py [--records 200]
    # -> benchmarks/results/bench_pmlsm_short.json
    python benchmarks/bench_pmlsm_short.py --table   # its markdown table
    # the command line's defaults (pmlsm simulate --seed 0..199, identify the first 70%):
    python benchmarks/bench_pmlsm_short.py --records 200 --lengths 10001 --noise 1 \
        --identify-fraction 0.7 --output benchmarks/results/bench_pmlsm_short_cli.json

With ``--identify-fraction F`` each record of ``n`` samples is simulated whole and its
first ``round(F n)`` samples identify, as ``bingham-bayes pmlsm identify`` does with its
default validation split: record ``seed`` is then the one ``bingham-bayes pmlsm simulate
--seed SEED --samples n`` writes.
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

from bingham_bayes import pmlsm

OUT = Path(__file__).resolve().parent / "results" / "bench_pmlsm_short.json"
Z95 = 1.959963984540054


def record(seed: int, samples: int, noise: float):
    rng = np.random.default_rng(seed)
    u = pmlsm.prgs(samples, T_s=pmlsm.TABLE_7_1_T_S, T_u=17.24e-3, rng=rng)
    return pmlsm.simulate(pmlsm.PMLSMParams.table_7_1(), u, T_s=pmlsm.TABLE_7_1_T_S,
                          noise_cov=noise * pmlsm.TABLE_7_1_NOISE_COV, rng=rng)  # fmt: skip


def _mean(x) -> list | None:
    x = np.asarray(x, dtype=float)
    return x.mean(axis=0).tolist() if x.size else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--records", type=int, default=200)
    ap.add_argument("--lengths", type=int, nargs="+", default=[300, 1000, 3000])
    ap.add_argument("--noise", type=float, nargs="+", default=[0.1, 1.0])
    ap.add_argument("--identify-fraction", type=float, default=1.0,
                    help="identify the first round(F n) samples of each record (default 1)")
    ap.add_argument("--output", type=Path, default=OUT, help=f"JSON path (default {OUT})")
    ap.add_argument("--table", action="store_true", help="print the table of the last run")
    args = ap.parse_args()
    if not 0.0 < args.identify_fraction <= 1.0:
        ap.error(f"--identify-fraction must be in (0, 1]; got {args.identify_fraction!r}")
    if args.table:
        print(table(json.loads(args.output.read_text())))
        return
    theta = pmlsm.PMLSMParams.table_7_1().theta
    rows = []
    load0 = os.getloadavg()
    from _stamp import commit as _commit  # benchmarks/_stamp.py (on the path when run)

    commit = _commit()  # the commit that runs (before the work)
    t0 = time.perf_counter()
    for noise in args.noise:
        for n in args.lengths:
            cs, cp, unb, wr, fired, cs_ok, lows = [], [], [], [], [], [], []
            seeds, sds, errs = [], [], []
            n_id = int(round(args.identify_fraction * n))
            for seed in range(args.records):
                rec = record(seed, n, noise)
                if n_id < n:
                    rec = rec.slice(0, n_id)
                try:
                    res = pmlsm.identify(rec, record_every=0, allow_inconsistent=True)
                except ValueError:
                    continue
                post = res.posterior
                slo, shi = post.interval(0.95)
                plo, phi = res.intervals(0.95)
                cs.append((slo <= theta) & (theta <= shi))
                cp.append((plo <= theta) & (theta <= phi))
                seeds.append(seed)
                sds.append(post.std)
                errs.append(post.mean - theta)
                unb.append(~np.isfinite(phi))
                wr.append((phi - plo) / (shi - np.maximum(slo, 0.0)))
                lows.append(plo)
                note = any(c.name == "large_sample" and c.failed for c in res.checks)
                fired.append(note)
                if not note:
                    cs_ok.append(cs[-1])
            row = {"noise_scale": noise, "samples": n, "records": args.records,
                   **({} if n_id == n else {"identification_samples": n_id}),
                   "formed": len(cs), "coverage95_sandwich": _mean(cs),
                   "coverage95_profile": _mean(cp), "profile_unbounded": _mean(unb),
                   "profile_width_over_sandwich_median":
                       np.median(np.array(wr), axis=0).tolist() if wr else None,
                   "profile_low_min": np.min(np.array(lows), axis=0).tolist() if lows else None,
                   "large_sample_note_rate": float(np.mean(fired)) if fired else None,
                   "coverage95_sandwich_where_no_note": _mean(cs_ok),
                   "records_without_note": len(cs_ok),
                   "sd_over_rms_error": (np.sqrt(np.mean(np.square(sds), axis=0)) / np.sqrt(
                       np.mean(np.square(errs), axis=0))).tolist() if sds else None,
                   "profile_missed_seeds": {
                       name: [s for s, c in zip(seeds, cov, strict=True) if not c]
                       for name, cov in zip(pmlsm.THETA_NAMES, np.array(cp).T, strict=True)}
                       if cp else None}  # fmt: skip
            rows.append(row)

            def fmt(v):
                return "-" if v is None else ", ".join(f"{c:.3f}" for c in v)

            print(f"noise {noise:g} x eq. 7.25, {n:5d} samples ({len(cs)}/{args.records} "
                  f"formed): sandwich {fmt(row['coverage95_sandwich'])} | profile "
                  f"{fmt(row['coverage95_profile'])} (unbounded {fmt(row['profile_unbounded'])})"
                  f" | large_sample note {row['large_sample_note_rate']:.2f}, sandwich where "
                  f"none {fmt(row['coverage95_sandwich_where_no_note'])} "
                  f"({len(cs_ok)})", flush=True)  # fmt: skip
    meta = {"date_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "machine": platform.processor() or platform.machine(), "commit": commit,
            "loadavg": [load0, os.getloadavg()], "prior": "flat",
            "wall_s": time.perf_counter() - t0,
            "command": f"python benchmarks/bench_pmlsm_short.py --records {args.records} "
                       f"--lengths {' '.join(map(str, args.lengths))} "
                       f"--noise {' '.join(map(str, args.noise))}"
                       + ("" if args.identify_fraction == 1.0 else
                          f" --identify-fraction {args.identify_fraction:g}")
                       + ("" if args.output == OUT else f" --output {args.output}")}  # fmt: skip
    args.output.parent.mkdir(exist_ok=True)
    args.output.write_text(json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    print(f"wrote {args.output}")


def table(res: dict) -> str:
    """Markdown table of a run (coverage per parameter [L_d, L_q, R, Psi_PM])."""
    m = res["meta"]

    def f(v):
        return "-" if v is None else ", ".join(f"{c:.2f}" for c in v)

    lines = [f"Short records ({m['command']}; {m['date_utc']}, commit {m.get('commit')}, "
             f"{m['machine']}, load {m['loadavg'][0][0]:.1f}; flat prior; 95% coverage "
             "per parameter [L_d, L_q, R, Psi_PM]):", "",
             "| noise / eq. 7.25 | samples | records | normal (sandwich) | short-record safe "
             "(`intervals()`) | of which unbounded | large_sample note | normal where no "
             "note (records) |", "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in res["rows"]:
        note = r["large_sample_note_rate"]
        lines.append(f"| {r['noise_scale']:g} | {r['samples']} | {r['formed']}/{r['records']} "
                     f"| {f(r['coverage95_sandwich'])} | {f(r['coverage95_profile'])} | "
                     f"{f(r['profile_unbounded'])} | {'-' if note is None else f'{note:.2f}'} "
                     f"| {f(r['coverage95_sandwich_where_no_note'])} "
                     f"({r['records_without_note']}) |")  # fmt: skip
    return "\n".join(lines)


if __name__ == "__main__":
    main()
