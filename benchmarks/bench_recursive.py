"""Benchmark of the recursive estimators and the exact trajectory.

Measures, in one run and on one core (thread pools limited to 1 and the process pinned
to one CPU where the OS allows):

* per-sample ``update`` cost of every estimator in ``bingham_bayes.recursive`` for
  m = 2, 4, 10 (VB-RTLS: m = 1, closed-form ELBO, and m = 2, cubature with autograd, on
  200 samples), with and without forgetting;
  minimum over ``repeat`` passes of ``n`` samples (each pass a fresh estimator; the
  minimum is the pass least disturbed by other processes, the median and the CPU time are
  recorded too), both via ``update_many`` (validation once per block) and via ``update``
  per row;
* throughput of the vectorised ``trajectory`` (exact MAP + Laplace covariance after every
  sample) against the per-sample loops in the same run: the B-RGTLS loop (one-step
  approximation of the same quantities) and a loop of exact batch solves
  (``BGTLSPosterior(Omega_k, Sigma).map()`` / ``.laplace()`` per k).

Timings are wall-clock minima; on a shared machine they are still noisy, so the JSON
records the load average at start and end and the process CPU time.

Usage::

    python benchmarks/bench_recursive.py          # -> benchmarks/results/bench_recursive.json
    python benchmarks/bench_recursive.py --quick  # smaller grid
    python benchmarks/bench_recursive.py --table FILE  # print the markdown table of a JSON
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import datetime as _dt  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from bingham_bayes.distributions.bgtls import BGTLSPosterior, simulate_eiv  # noqa: E402
from bingham_bayes.recursive import (  # noqa: E402
    BRGTLS,
    IILRTLS,
    LRTLS,
    RGTLS,
    RLS,
    RTLS,
    VBRTLS,
    trajectory,
)


def _sigma(m: int) -> np.ndarray:
    rng = np.random.default_rng(1000 + m)
    A = rng.normal(size=(m + 1, m + 1))
    return 0.1 * (A @ A.T / (m + 1) + 0.2 * np.eye(m + 1))


def _data(m: int, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    S = _sigma(m)
    theta = rng.normal(size=m)
    return simulate_eiv(theta, n, Sigma=S, x_cov=3.0 * np.eye(m), rng=rng), S


FACTORIES = {
    "RLS": lambda m, S, lam: RLS(m, forgetting=lam),
    "RTLS": lambda m, S, lam: RTLS(m, forgetting=lam),
    "RGTLS": lambda m, S, lam: RGTLS(S, forgetting=lam),
    "BRGTLS": lambda m, S, lam: BRGTLS(S, forgetting=lam),
    "IILRTLS": lambda m, S, lam: IILRTLS(m, noise_var=0.1, forgetting=lam),
    "LRTLS": lambda m, S, lam: LRTLS(np.zeros(m), 10.0 * np.eye(m), noise_var=0.1, forgetting=lam),
    "VBRTLS": lambda m, S, lam: VBRTLS(
        np.zeros(m), 10.0 * np.eye(m), noise_var=0.1, forgetting=lam
    ),
}


def bench_updates(dims, n, repeat, lams):
    rows = []
    for name, make in FACTORIES.items():
        for m in (1, 2) if name == "VBRTLS" else dims:
            # VB-RTLS for m > 1 integrates by cubature with autograd (~10 ms per trial)
            slow = name == "VBRTLS" and m > 1
            n_m, rep_m = (min(n, 200), min(repeat, 2)) if slow else (n, repeat)
            D, S = _data(m, n_m, seed=m)
            if name == "VBRTLS":
                x = np.random.default_rng(1).normal(size=(n_m, m))
                D = np.column_stack([x, x @ np.linspace(1.8, 1.0, m)])
                D = D + 0.3 * np.random.default_rng(2).normal(size=D.shape)
            for lam in lams:
                t_block, t_row, c_block = [], [], []
                for _ in range(rep_m):
                    est = make(m, S, lam)
                    t0, c0 = time.perf_counter(), time.process_time()
                    est.update_many(D)
                    t_block.append(time.perf_counter() - t0)
                    c_block.append(time.process_time() - c0)
                    est = make(m, S, lam)
                    t0 = time.perf_counter()
                    for d in D:
                        est.update(d)
                    t_row.append(time.perf_counter() - t0)
                rows.append(
                    {
                        "algorithm": name,
                        "m": m,
                        "forgetting": lam,
                        "n": n_m,
                        # minimum over passes: the least disturbed by other processes
                        "us_per_sample_update_many": 1e6 * min(t_block) / n_m,
                        "us_per_sample_update": 1e6 * min(t_row) / n_m,
                        "cpu_us_per_sample_update_many": 1e6 * min(c_block) / n_m,
                        "median_us_per_sample_update_many": 1e6 * float(np.median(t_block)) / n_m,
                        "samples_per_s": n_m / min(t_block),
                    }
                )
                print(
                    f"{name:8s} m={m:2d} lam={lam:<6g} "
                    f"{rows[-1]['us_per_sample_update_many']:7.1f} us/sample "
                    f"({rows[-1]['us_per_sample_update']:7.1f} via update)",
                    flush=True,
                )
    return rows


def bench_trajectory(dims, n, n_batch, repeat, lam):
    rows = []
    for m in dims:
        D, S = _data(m, n, seed=10 + m)
        t_traj = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            tr = trajectory(D, S, forgetting=lam)
            t_traj.append(time.perf_counter() - t0)
        t_loop = []
        for _ in range(repeat):
            est = BRGTLS(S, forgetting=lam)
            t0 = time.perf_counter()
            for d in D:
                est.update(d)
                est.precision  # noqa: B018 (what a user reads each step)
            t_loop.append(time.perf_counter() - t0)
        # loop of exact batch solves on the first n_batch samples
        Db = D[:n_batch]
        t0 = time.perf_counter()
        Omega = np.zeros((m + 1, m + 1))
        exact = np.full((n_batch, m), np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for k, d in enumerate(Db):
                Omega = lam * Omega - 0.5 * np.outer(d, d)
                if k + 1 >= m:
                    post = BGTLSPosterior(Omega, S)
                    exact[k] = post.map()
                    post.laplace()
        t_batch = (time.perf_counter() - t0) / n_batch
        ok = np.isfinite(exact).all(axis=1)
        agree = float(np.max(np.abs(exact[ok] - tr.theta[:n_batch][ok])))
        tps = n / min(t_traj)
        rows.append(
            {
                "m": m,
                "n": n,
                "forgetting": lam,
                "trajectory_samples_per_s": tps,
                "brgtls_loop_samples_per_s": n / min(t_loop),
                "exact_batch_loop_samples_per_s": 1.0 / t_batch,
                "ratio_trajectory_vs_brgtls_loop": tps / (n / min(t_loop)),
                "ratio_trajectory_vs_exact_loop": tps * t_batch,
                "max_abs_diff_trajectory_vs_exact_loop": agree,
            }
        )
        r = rows[-1]
        print(
            f"trajectory m={m:2d}: {r['trajectory_samples_per_s']:.3g}/s, B-RGTLS loop "
            f"{r['brgtls_loop_samples_per_s']:.3g}/s "
            f"(x{r['ratio_trajectory_vs_brgtls_loop']:.1f}), "
            f"exact loop {r['exact_batch_loop_samples_per_s']:.3g}/s "
            f"(x{r['ratio_trajectory_vs_exact_loop']:.0f}), max diff {agree:.2g}",
            flush=True,
        )
    return rows


def table(res) -> str:
    lines = [
        "| algorithm | m | CPU us/sample, lambda = 1 | lambda = 0.999 "
        "| wall us/sample (min), lambda = 1 | lambda = 0.999 |",
        "|---|---|---|---|---|---|",
    ]
    by = {}
    for r in res["updates"]:
        by.setdefault((r["algorithm"], r["m"]), {})[r["forgetting"]] = r
    for (alg, m), d in by.items():
        cells = [
            f"{d[lam][key]:.1f}" if lam in d else "-"
            for key in ("cpu_us_per_sample_update_many", "us_per_sample_update_many")
            for lam in (1.0, 0.999)
        ]
        lines.append(f"| {alg} | {m} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "| m | trajectory samples/s | B-RGTLS loop samples/s | exact batch loop samples/s "
        "| trajectory / B-RGTLS loop | trajectory / exact loop |",
        "|---|---|---|---|---|---|",
    ]
    for r in res["trajectory"]:
        lines.append(
            f"| {r['m']} | {r['trajectory_samples_per_s']:.3g} | "
            f"{r['brgtls_loop_samples_per_s']:.3g} | {r['exact_batch_loop_samples_per_s']:.3g} | "
            f"{r['ratio_trajectory_vs_brgtls_loop']:.1f} | "
            f"{r['ratio_trajectory_vs_exact_loop']:.0f} |"
        )
    return "\n".join(lines)


def main(argv=None):
    _commit()  # the commit that runs, read before any work (cached)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=str(HERE / "results" / "bench_recursive.json"))
    ap.add_argument("--table", metavar="FILE", help="print the markdown table of a JSON")
    args = ap.parse_args(argv)
    if args.table:
        print(table(json.loads(Path(args.table).read_text())))
        return
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
        pinned = True
    except (AttributeError, OSError):
        pinned = False
    dims = (2, 4, 10)
    n, repeat = (500, 2) if args.quick else (5000, 5)
    n_traj, n_batch = (5000, 300) if args.quick else (50_000, 2000)
    load0 = os.getloadavg()
    res = {
        "benchmark": "bench_recursive",
        "commit": _commit(),
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": "python benchmarks/bench_recursive.py" + (" --quick" if args.quick else ""),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "processor": platform.processor(),
        "pinned_to_one_cpu": pinned,
        "threads": {v: os.environ.get(v) for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
        "loadavg_start": load0,
        "updates": bench_updates(dims, n, repeat, (1.0, 0.999)),
        "trajectory": bench_trajectory(dims, n_traj, n_batch, 3 if not args.quick else 1, 0.999),
        "loadavg_end": os.getloadavg(),
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=2))
    print(table(res))
    print(f"wrote {out}")


def _commit() -> str | None:
    from _stamp import commit  # benchmarks/_stamp.py (this folder is on the path when run)

    return commit()


if __name__ == "__main__":
    main()
