"""Benchmark of the fixed-form Gaussian VB of the normal-prior TLS posterior.

For m = 1 (thesis Fig. 6.1 setting: N = 50, noise variance 0.5, prior N(5, 100)) and
m = 4 (N = 200, noise variance 0.2, prior N(0, 10 I)), times ``vb(method=...)`` for the
closed form (Faddeeva ELBO, m = 1 only), Gauss-Hermite cubature with torch autograd and
reparameterised Monte Carlo (4096 fixed draws), median of ``--repeats`` runs, and the
Laplace fit as the cheap peer; reports each method's KL(q || p) to the exactly
normalised posterior (quadrature for m = 1, importance sampling for m = 4) and the
ratio of each time to the closed form (m = 1) or to the cubature (m = 4).

Usage::

    PYTHONPATH=. .venv/bin/python benchmarks/bench_vb.py [--repeats 5]

Writes ``benchmarks/results/bench_vb.json`` and prints a markdown table.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from bingham_bayes.approx.ground_truth import ground_truth, kl
from bingham_bayes.distributions.btls import NormalPriorTLSPosterior

OUT = Path(__file__).resolve().parent / "results" / "bench_vb.json"


def problem(m: int) -> NormalPriorTLSPosterior:
    rng = np.random.default_rng(m)
    if m == 1:
        N, s2, theta, mu_p, cov_p = 50, 0.5, np.array([1.8]), [5.0], [[100.0]]
    else:
        N, s2, theta = 200, 0.2, np.array([1.0, -0.5, 2.0, 0.3])
        mu_p, cov_p = np.zeros(m), 10 * np.eye(m)
    X = rng.standard_normal((N, m))
    D = np.column_stack([X, X @ theta]) + np.sqrt(s2) * rng.standard_normal((N, m + 1))
    return NormalPriorTLSPosterior.from_data(D, s2, mu_p, cov_p)


def timed(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main() -> None:
    from _stamp import commit  # benchmarks/_stamp.py (this folder is on the path when run)

    commit()  # the commit that runs, read before any work (cached)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rows = []
    for m, methods in ((1, ("closed-form", "cubature", "mc")), (4, ("cubature", "mc"))):
        post = problem(m)
        truth = ground_truth(post, rng=0, size=400_000)
        t_lap, lap = timed(post.laplace, args.repeats)
        kl_lap = kl(lap, truth, rng=1)
        rows.append(dict(m=m, method="laplace", seconds=t_lap, kl=kl_lap.value, kl_se=kl_lap.se))
        for meth in methods:
            t, q = timed(lambda meth=meth, post=post: post.vb(method=meth, rng=0), args.repeats)
            res = kl(q, truth, rng=1)
            rows.append(dict(m=m, method=meth, seconds=t, kl=res.value, kl_se=res.se))
        base = next(r for r in rows if r["m"] == m and r["method"] == methods[0])["seconds"]
        for r in rows:
            if r["m"] == m:
                r["time_ratio_to_" + methods[0]] = r["seconds"] / base
    meta = dict(
        commit=commit(),
        date=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        machine=platform.processor() or platform.machine(),
        python=platform.python_version(),
        command="PYTHONPATH=. .venv/bin/python benchmarks/bench_vb.py",
    )
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(dict(meta=meta, rows=rows), indent=2))
    print("| m | method | time (s) | ratio | KL(q\\|\\|p) | KL SE |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        ratio = next(v for k, v in r.items() if k.startswith("time_ratio"))
        print(
            f"| {r['m']} | {r['method']} | {r['seconds']:.4f} | {ratio:.2f} | "
            f"{r['kl']:.3e} | {r['kl_se']:.1e} |"
        )


if __name__ == "__main__":
    main()
