"""Cost of :func:`bingham_bayes.approx.compare.compare`, per method, and ESS/s of its MCMC.

Posteriors (thesis Fig. 6.1 set-up: x ~ N(0, I), noise variance 0.5 on every column,
theta = 1.8 or [1.8, -0.7], N = 500):

- ``btls``: :class:`BTLSPosterior` (uniform Bingham prior; exact sampler);
- ``normal``: :class:`NormalPriorTLSPosterior` with prior N(5, 100 I) (Tab. 6.1).

Measured for m = 1 and m = 2, each the median over ``--repeats`` runs (one warm-up run
first so imports and caches are not counted):

- the ``wall_time`` compare reports for each method (fit, sampling or quadrature; the KL
  computation is not included) and the total wall time of the call;
- for the ``mcmc`` method on the normal-prior posterior, with the independence kernel
  (Student-t df = 4 on the Laplace fit, as compare uses) and the adaptive random walk,
  all chains vectorised (``samplers.run(..., vectorized=True)``): smallest bulk ESS
  over the parameters, ESS per second of MCMC wall time;
- ``reference="structural"``: the flat (improper) B-GTLS posterior of a fit with an
  error-free intercept (m = 1 + intercept and m = 2 + intercept, reliability 1/2): wall
  time of the structural EIV reference (MCMC, ``draws`` draws) and of the whole call,
  its acceptance rate and smallest bulk ESS, and the KL (reference || q) of the
  ``laplace`` and ``eiv`` rows.

Usage::

    .venv/bin/python benchmarks/bench_compare.py [--repeats 3] [--quick]

Writes ``benchmarks/results/bench_compare.json``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import os  # noqa: E402

from bingham_bayes.approx.compare import compare  # noqa: E402
from bingham_bayes.distributions.bgtls import BGTLSPosterior  # noqa: E402
from bingham_bayes.distributions.btls import BTLSPosterior, NormalPriorTLSPosterior  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "bench_compare.json"
THETA = {1: [1.8], 2: [1.8, -0.7]}


def posterior(kind: str, m: int, N: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    theta = np.array(THETA[m])
    X = rng.standard_normal((N, m))
    D = np.column_stack([X, X @ theta]) + np.sqrt(0.5) * rng.standard_normal((N, m + 1))
    if kind == "btls":
        return BTLSPosterior.from_data(D, 0.5)
    return NormalPriorTLSPosterior.from_data(D, 0.5, np.full(m, 5.0), 100.0 * np.eye(m))


def bench_methods(kind, m, N, *, draws, repeats):
    post = posterior(kind, m, N)
    compare(post, rng=0, draws=draws, progress=False)  # warm-up
    per_method: dict[str, list[float]] = {}
    totals = []
    avail = {}
    for r in range(repeats):
        t0 = time.perf_counter()
        table = compare(post, rng=r + 1, draws=draws, progress=False)
        totals.append(time.perf_counter() - t0)
        for res in table:
            avail[res.method] = res.available or res.reason
            if res.available:
                per_method.setdefault(res.method, []).append(res.wall_time)
    return {
        "posterior": kind,
        "m": m,
        "N": N,
        "draws": draws,
        "total_s_median": statistics.median(totals),
        "method_s_median": {k: statistics.median(v) for k, v in per_method.items()},
        "unavailable": {k: v for k, v in avail.items() if v is not True},
    }


def bench_mcmc(m, N, *, kernel, draws, repeats):
    post = posterior("normal", m, N)
    compare(post, methods=("mcmc",), rng=0, draws=draws, kernel=kernel, progress=False)
    rows = []
    for r in range(repeats):
        res = compare(
            post, methods=("mcmc",), rng=r + 1, draws=draws, kernel=kernel, progress=False
        )["mcmc"]
        rows.append(
            (
                res.wall_time,
                res.diagnostics["ess_bulk"],
                res.diagnostics["rhat"],
                res.diagnostics["acceptance"],
            )
        )
    wall = statistics.median(r[0] for r in rows)
    ess = statistics.median(r[1] for r in rows)
    return {
        "posterior": "normal",
        "m": m,
        "N": N,
        "kernel": kernel,
        "draws": draws,
        "chains": 4,
        "warmup": 500,
        "wall_s_median": wall,
        "ess_bulk_min_median": ess,
        "ess_per_s": ess / wall,
        "rhat_max": max(r[2] for r in rows),
        "acceptance_median": statistics.median(r[3] for r in rows),
    }


def bench_structural(m, N, *, draws, repeats):
    rng = np.random.default_rng(10 + m)
    theta = np.array([1.5, -0.7][:m])
    X = rng.standard_normal((N, m))
    D = np.column_stack([X, X @ theta + 0.5]) + rng.standard_normal((N, m + 1))  # reliability 1/2
    post = BGTLSPosterior.from_data(D, np.eye(m + 1), intercept=True)
    kw = dict(methods=("laplace", "eiv"), reference="structural", data=D, draws=draws)
    compare(post, rng=0, **kw)  # warm-up
    rows = []
    for r in range(repeats):
        t0 = time.perf_counter()
        table = compare(post, rng=r + 1, **kw)
        total = time.perf_counter() - t0
        ref = table["structural"]
        rows.append((total, ref.wall_time, ref.diagnostics["acceptance"],
                     ref.diagnostics["ess_bulk"], table["laplace"].kl_truth_q.value,
                     table["eiv"].kl_truth_q.value))  # fmt: skip
    med = [statistics.median(v) for v in zip(*rows, strict=True)]
    return {
        "posterior": "bgtls flat, intercept",
        "m": m + 1,
        "N": N,
        "draws": draws,
        "total_s_median": med[0],
        "reference_s_median": med[1],
        "acceptance_median": med[2],
        "ess_bulk_min_median": med[3],
        "kl_ref_laplace_median": med[4],
        "kl_ref_eiv_median": med[5],
    }


def main(argv=None) -> int:
    _commit()  # the commit that runs, read before any work (cached)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="fewer draws, one repeat")
    args = ap.parse_args(argv)
    repeats = 1 if args.quick else args.repeats
    draws = 1000 if args.quick else 4000
    N = 500
    warnings.simplefilter("ignore", FutureWarning)
    methods = [
        bench_methods(kind, m, N, draws=draws, repeats=repeats)
        for m in (1, 2)
        for kind in ("btls", "normal")
    ]
    mcmc = [
        bench_mcmc(m, N, kernel=k, draws=draws, repeats=repeats)
        for m in (1, 2)
        for k in ("independence", "rwm")
    ]
    structural = [bench_structural(m, N, draws=draws, repeats=repeats) for m in (1, 2)]
    out = {
        "benchmark": "bench_compare",
        "commit": _commit(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "loadavg": os.getloadavg(),
        "command": ".venv/bin/python benchmarks/bench_compare.py"
        + (" --quick" if args.quick else ""),
        "settings": {"N": N, "draws": draws, "repeats": repeats, "quick": args.quick},
        "machine": {
            "python": platform.python_version(),
            "processor": platform.machine(),
            "numpy": np.__version__,
        },
        "methods": methods,
        "mcmc": mcmc,
        "structural": structural,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")
    for r in methods:
        cells = ", ".join(f"{k} {v:.3g}s" for k, v in r["method_s_median"].items())
        print(f"{r['posterior']:7s} m={r['m']}: total {r['total_s_median']:.3g}s; {cells}")
    for r in mcmc:
        print(
            f"mcmc {r['kernel']:12s} m={r['m']}: ESS {r['ess_bulk_min_median']:.0f} in "
            f"{r['wall_s_median']:.3g}s = {r['ess_per_s']:.0f}/s, acc {r['acceptance_median']:.2f}"
        )
    for r in structural:
        print(
            f"structural reference m={r['m']}: {r['reference_s_median']:.3g}s of "
            f"{r['total_s_median']:.3g}s, acc {r['acceptance_median']:.2f}, ESS "
            f"{r['ess_bulk_min_median']:.0f}; KL(ref||laplace) {r['kl_ref_laplace_median']:.3g}, "
            f"KL(ref||eiv) {r['kl_ref_eiv_median']:.3g}"
        )
    print(f"wrote {RESULTS}")
    return 0


def _commit() -> str | None:
    from _stamp import commit  # benchmarks/_stamp.py (this folder is on the path when run)

    return commit()


if __name__ == "__main__":
    sys.exit(main())
