"""Benchmark of the Faddeeva function: Weideman (torch) vs scipy.special.wofz.

Measures, in one run on the same points,

* throughput (points per second, best of ``--repeats`` interleaved rounds) of
  ``wofz_weideman`` (torch, complex128, one batched call on ``--points`` points,
  default 1e6) and of ``scipy.special.wofz`` on the same points, and their ratio;
* the same for a forward + backward pass of ``wofz_weideman`` (autograd);
* ELBO evaluations per second, batched over ``(mu, sigma)`` pairs: ``elbo_1d`` (scipy)
  vs ``elbo_1d_torch`` (Weideman), and forward + backward of the latter;
* each timing with torch on 1 thread (comparable with the single-threaded scipy ufunc)
  and on torch's default thread count;
* the maximum relative error ``|w_n - w| / |w|`` of ``wofz_weideman`` vs scipy over the
  benchmark points (upper half plane, log-uniform ``|Re z|`` in [1e-8, 1e3] with random
  sign, log-uniform ``Im z`` in [1e-8, 1e3]) and over the test grid of
  ``tests/special/test_faddeeva.py``.

Writes ``benchmarks/results/bench_faddeeva.json``; ``--table FILE`` prints the markdown
table of a JSON written earlier.

Usage::

    PYTHONPATH=. .venv/bin/python benchmarks/bench_faddeeva.py            # full run
    PYTHONPATH=. .venv/bin/python benchmarks/bench_faddeeva.py --quick    # smoke test
    PYTHONPATH=. .venv/bin/python benchmarks/bench_faddeeva.py --table FILE.json  # print
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import scipy
import torch
from scipy import special

from bingham_bayes.approx.vb1d import elbo_1d, elbo_1d_torch
from bingham_bayes.special.faddeeva import DEFAULT_N, wofz_weideman

HERE = Path(__file__).resolve().parent
DEFAULT_OUT = HERE / "results" / "bench_faddeeva.json"


def best_times(fns: list[Callable[[], object]], repeats: int) -> list[float]:
    """Best wall time of each function over ``repeats`` rounds (after one warm-up round).

    The functions are timed in turn within each round, so that on a shared machine the
    load the competitors see is as similar as possible.
    """
    for fn in fns:
        fn()
    best = [float("inf")] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - t0)
    return best


def bench_points(n_points: int, rng: np.random.Generator) -> np.ndarray:
    x = np.exp(rng.uniform(np.log(1e-8), np.log(1e3), n_points))
    x *= rng.choice([-1.0, 1.0], n_points)
    y = np.exp(rng.uniform(np.log(1e-8), np.log(1e3), n_points))
    return x + 1j * y


def grid_points() -> np.ndarray:
    pos = np.logspace(-8, 3, 301)
    x = np.concatenate([-pos[::-1], [0.0], pos])
    y = np.concatenate([[0.0], np.logspace(-8, 3, 301)])
    xx, yy = np.meshgrid(x, y)
    return (xx + 1j * yy).ravel()


def max_rel_err(z: np.ndarray, n: int) -> float:
    ref = special.wofz(z)
    return float(np.max(np.abs(wofz_weideman(z, n=n).numpy() - ref) / np.abs(ref)))


def time_all(z, zt, mus, sigmas, kw, repeats: int) -> dict:
    """Throughputs of scipy and Weideman (w and ELBO) with the current torch threads."""
    n_points, n_elbo = z.size, mus.size
    mus_t, sigmas_t = torch.from_numpy(mus), torch.from_numpy(sigmas)

    def fwd_bwd() -> None:
        x = zt.real.clone().requires_grad_(True)
        y = zt.imag.clone().requires_grad_(True)
        wofz_weideman(torch.complex(x, y)).real.sum().backward()

    def elbo_grad() -> None:
        m = mus_t.clone().requires_grad_(True)
        s = sigmas_t.clone().requires_grad_(True)
        elbo_1d_torch(m, s, **kw).sum().backward()

    t_scipy, t_torch, t_torch_grad = best_times(
        [lambda: special.wofz(z), lambda: wofz_weideman(zt), fwd_bwd], repeats
    )
    t_elbo_scipy, t_elbo_torch, t_elbo_torch_grad = best_times(
        [
            lambda: elbo_1d(mus, sigmas, **kw),
            lambda: elbo_1d_torch(mus_t, sigmas_t, **kw),
            elbo_grad,
        ],
        repeats,
    )
    return {
        "wofz": {
            "scipy_points_per_s": n_points / t_scipy,
            "weideman_points_per_s": n_points / t_torch,
            "weideman_fwd_bwd_points_per_s": n_points / t_torch_grad,
            "throughput_ratio_weideman_over_scipy": t_scipy / t_torch,
        },
        "elbo": {
            "scipy_evals_per_s": n_elbo / t_elbo_scipy,
            "torch_evals_per_s": n_elbo / t_elbo_torch,
            "torch_fwd_bwd_evals_per_s": n_elbo / t_elbo_torch_grad,
            "ratio_torch_over_scipy": t_elbo_scipy / t_elbo_torch,
        },
    }


def run(n_points: int, repeats: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    z = bench_points(n_points, rng)
    zt = torch.from_numpy(z)

    drng = np.random.default_rng(seed + 1)
    xb = drng.normal(size=50)
    d = np.column_stack([xb, 1.8 * xb]) + drng.normal(scale=np.sqrt(0.5), size=(50, 2))
    kw = {"S": d.T @ d, "noise_var": 0.5, "prior_mean": 0.0, "prior_var": 4.0}
    n_elbo = max(n_points // 10, 1000)
    mus = rng.uniform(0.0, 4.0, n_elbo)
    sigmas = np.exp(rng.uniform(np.log(1e-2), np.log(2.0), n_elbo))
    mus_t, sigmas_t = torch.from_numpy(mus), torch.from_numpy(sigmas)
    elbo_err = float(
        np.max(np.abs(elbo_1d_torch(mus_t, sigmas_t, **kw).numpy() - elbo_1d(mus, sigmas, **kw)))
    )
    default_threads = torch.get_num_threads()
    timings = {}
    for threads in sorted({1, default_threads}):
        torch.set_num_threads(threads)
        timings[str(threads)] = time_all(z, zt, mus, sigmas, kw, repeats)
    torch.set_num_threads(default_threads)
    wofz_times = {k: v["wofz"] for k, v in timings.items()}
    elbo_times = {k: v["elbo"] for k, v in timings.items()}
    for v in elbo_times.values():
        v["pairs"] = n_elbo

    return {
        "benchmark": "bench_faddeeva",
        "commit": _commit(),
        "date_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "torch": torch.__version__,
        },
        "config": {"points": n_points, "repeats": repeats, "seed": seed, "n_terms": DEFAULT_N},
        "timings_by_torch_threads": {"wofz": wofz_times, "elbo": elbo_times},
        "accuracy": {
            "max_rel_err_bench_points": max_rel_err(z, DEFAULT_N),
            "max_rel_err_test_grid": max_rel_err(grid_points(), DEFAULT_N),
            "max_rel_err_test_grid_by_n": {
                str(n): max_rel_err(grid_points(), n) for n in (16, 24, 32, 36, 40)
            },
            "max_abs_diff_elbo_torch_vs_scipy": elbo_err,
        },
    }


def table(res: dict) -> str:
    acc, m, cfg = res["accuracy"], res["machine"], res["config"]
    tim = res["timings_by_torch_threads"]
    lines = [
        f"Faddeeva benchmark ({cfg['points']:.0e} points, ELBO on "
        f"{next(iter(tim['elbo'].values()))['pairs']:.0e} "
        f"(mu, sigma) pairs, best of {cfg['repeats']}, {m['cpu_count']} CPUs, "
        f"{res['date_utc']}); scipy is single-threaded.",
        "",
        "| torch threads | quantity | scipy | Weideman (torch) | ratio torch/scipy |",
        "|---|---|---|---|---|",
    ]
    for k in tim["wofz"]:
        w, e = tim["wofz"][k], tim["elbo"][k]
        lines += [
            f"| {k} | w(z), points/s | {w['scipy_points_per_s']:.3g} "
            f"| {w['weideman_points_per_s']:.3g} "
            f"| {w['throughput_ratio_weideman_over_scipy']:.2f} |",
            f"| {k} | w(z) fwd+bwd, points/s | - | {w['weideman_fwd_bwd_points_per_s']:.3g} | - |",
            f"| {k} | ELBO, evals/s | {e['scipy_evals_per_s']:.3g} "
            f"| {e['torch_evals_per_s']:.3g} | {e['ratio_torch_over_scipy']:.2f} |",
            f"| {k} | ELBO fwd+bwd, evals/s | - | {e['torch_fwd_bwd_evals_per_s']:.3g} | - |",
        ]
    lines += [
        "",
        f"Max relative error of Weideman (n = {cfg['n_terms']}) vs scipy: "
        f"{acc['max_rel_err_bench_points']:.2g} (benchmark points), "
        f"{acc['max_rel_err_test_grid']:.2g} (test grid); by n: "
        + ", ".join(f"n={k}: {v:.2g}" for k, v in acc["max_rel_err_test_grid_by_n"].items())
        + f". Max |ELBO torch - ELBO scipy|: {acc['max_abs_diff_elbo_torch_vs_scipy']:.2g}.",
    ]
    return "\n".join(lines)


def main() -> None:
    _commit()  # the commit that runs, read before any work (cached)
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="1e4 points, 2 repeats")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--table", type=Path, help="print the table of an existing JSON")
    args = parser.parse_args()
    if args.table is not None:
        print(table(json.loads(args.table.read_text())))
        return
    n_points, repeats = (10_000, 2) if args.quick else (args.points, args.repeats)
    res = run(n_points, repeats, args.seed)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(res, indent=2) + "\n")
    tmp.replace(args.out)
    print(table(res))


def _commit() -> str | None:
    from _stamp import commit  # benchmarks/_stamp.py (this folder is on the path when run)

    return commit()


if __name__ == "__main__":
    main()
