"""Speed of PMLSM-RGTLS (thesis Algorithm 6) per measurement sample, on one core.

Target (issue 7): at most 2.5 us per sample (20x faster than real time at T_s = 50 us),
measured on 303,173 samples, the size of the thesis's real experiment (Sec. 7.5).

The record is a simulation of the Tab. 7.2 drive (Tab. 7.1 parameters, tau_s = 32 mm),
inputs of eq. (7.24) held 10 ms, noise 1/10 of eq. (7.25). Measured in one run, pinned
to one core with single-threaded BLAS:

* ``numba`` kernel, ``update_many`` over all samples: the two B-RGTLS steps (information
  step, inverse iteration, Laplace precision) per sample; the fused posterior on demand;
* ``numba`` kernel with the fused posterior (mean and sd, eqs. 4.76-4.77) computed after
  **every** sample (``record_every=1``), i.e. Algorithm 6 lines 1-25 per sample;
* the ``numpy`` reference (two :class:`~bingham_bayes.recursive.BRGTLS` objects; fused
  posterior via :func:`~bingham_bayes.distributions.normal.fuse` when asked) on the first
  ``--numpy-samples`` samples (its per-sample cost does not depend on N), and the ratio;
* the agreement of the two backends on that stretch;
* the kernel plus the block statistics of the streaming joint posterior
  (``joint_block=550``, chunks of 20,000 samples) and one ``joint_posterior`` query;
* the whole :func:`~bingham_bayes.pmlsm.identify.identify` call (covariances, chunked
  kernel, trajectory every 100 samples) for reference.

Timings are wall-clock minima over ``--repeat`` runs (JIT compilation excluded and
reported separately). Usage::

    python benchmarks/bench_pmlsm.py            # -> benchmarks/results/bench_pmlsm.json
    python benchmarks/bench_pmlsm.py --quick    # fewer repeats / numpy samples
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import datetime as _dt  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from bingham_bayes.pmlsm import (  # noqa: E402
    TABLE_7_1_NOISE_COV,
    TABLE_7_1_T_S,
    PMLSMParams,
    prgs,
    simulate,
)
from bingham_bayes.pmlsm.identify import PMLSMRGTLS, identify, table_7_1_prior  # noqa: E402

N = 303_173
SEED = 75_303


def _record(n: int):
    p = PMLSMParams.table_7_1()
    params = PMLSMParams(L_d=p.L_d, L_q=p.L_q, R=p.R, Psi_PM=p.Psi_PM, tau_s=32e-3, M=p.M,
                         B=p.B, F_L=p.F_L, p_p=p.p_p)  # fmt: skip
    rng = np.random.default_rng(SEED)
    u = prgs(n, T_s=TABLE_7_1_T_S, T_u=10e-3, rng=rng)
    return simulate(params, u, T_s=TABLE_7_1_T_S, noise_cov=0.1 * TABLE_7_1_NOISE_COV, rng=rng)


def _timed(fn, repeat: int) -> list[float]:
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeat", type=int, default=None)
    ap.add_argument("--numpy-samples", type=int, default=None)
    ap.add_argument("--cpu", type=int, default=None, help="core to pin to (default: the last)")
    ap.add_argument("--output", default=str(HERE / "results" / "bench_pmlsm.json"))
    args = ap.parse_args(argv)
    repeat = args.repeat or (2 if args.quick else 5)
    n_np = args.numpy_samples or (5_000 if args.quick else 20_000)
    pinned = None
    if hasattr(os, "sched_setaffinity"):
        cpus = sorted(os.sched_getaffinity(0))
        pinned = cpus[-1] if args.cpu is None else args.cpu
        os.sched_setaffinity(0, {pinned})
    load0 = os.getloadavg() if hasattr(os, "getloadavg") else None

    t0 = time.perf_counter()
    rec = _record(N)
    t_sim = time.perf_counter() - t0
    sig = rec.signals()
    prior = table_7_1_prior()

    def fresh(backend: str) -> PMLSMRGTLS:
        return PMLSMRGTLS.from_noise_cov(rec.noise_cov, rec, prior=prior, backend=backend)

    t0 = time.perf_counter()
    fresh("numba").update_many(sig[:100])  # JIT compile or load from cache
    t_jit = time.perf_counter() - t0

    results: dict = {}
    ests = []

    def run_numba():
        e = fresh("numba")
        t = time.perf_counter()
        e.update_many(sig)
        ests.append(e)
        return time.perf_counter() - t

    times = [run_numba() for _ in range(repeat)]
    results["numba_update"] = {
        "samples": N, "seconds_min": min(times), "seconds_median": statistics.median(times),
        "us_per_sample_min": 1e6 * min(times) / N,
        "us_per_sample_median": 1e6 * statistics.median(times) / N,
    }  # fmt: skip

    def run_numba_post():
        e = fresh("numba")
        t = time.perf_counter()
        tr = e.run(sig, record_every=1)
        dt = time.perf_counter() - t
        assert tr.mean.shape == (N, 4) and np.isfinite(tr.mean[-1]).all()
        return dt

    times = [run_numba_post() for _ in range(repeat)]
    results["numba_posterior_every_sample"] = {
        "samples": N, "seconds_min": min(times), "seconds_median": statistics.median(times),
        "us_per_sample_min": 1e6 * min(times) / N,
        "us_per_sample_median": 1e6 * statistics.median(times) / N,
    }  # fmt: skip

    def run_numba_joint():
        e = PMLSMRGTLS.from_noise_cov(rec.noise_cov, rec, prior=prior, backend="numba",
                                      joint_block=550)  # fmt: skip
        t = time.perf_counter()
        for lo in range(0, N, 20_000):  # streaming in chunks, as identify() does
            e.update_many(sig[lo : lo + 20_000])
        dt = time.perf_counter() - t
        t = time.perf_counter()
        e.joint_posterior  # noqa: B018 (the cost of asking once)
        return dt, time.perf_counter() - t

    jt = [run_numba_joint() for _ in range(repeat)]
    times = [x[0] for x in jt]
    results["numba_update_with_joint_blocks"] = {
        "samples": N, "joint_block": 550, "chunk": 20_000, "seconds_min": min(times),
        "us_per_sample_min": 1e6 * min(times) / N,
        "us_per_sample_median": 1e6 * statistics.median(times) / N,
        "joint_posterior_seconds_min": min(x[1] for x in jt),
    }  # fmt: skip

    sub = sig[:n_np]
    np_times = []
    np_post_times = []
    for _ in range(max(1, repeat // 2)):
        e = fresh("numpy")
        t = time.perf_counter()
        e.update_many(sub)
        np_times.append(time.perf_counter() - t)
    n_np_post = min(n_np, 5_000)
    e_np_post = fresh("numpy")
    t = time.perf_counter()
    e_np_post.run(sig[:n_np_post], record_every=1)
    np_post_times.append(time.perf_counter() - t)
    results["numpy_update"] = {
        "samples": n_np, "seconds_min": min(np_times),
        "us_per_sample_min": 1e6 * min(np_times) / n_np,
    }  # fmt: skip
    results["numpy_posterior_every_sample"] = {
        "samples": n_np_post, "seconds": np_post_times[0],
        "us_per_sample": 1e6 * np_post_times[0] / n_np_post,
    }  # fmt: skip
    results["ratio_numpy_over_numba_update"] = (
        results["numpy_update"]["us_per_sample_min"] / results["numba_update"]["us_per_sample_min"]
    )
    results["ratio_numpy_over_numba_posterior_every_sample"] = (
        results["numpy_posterior_every_sample"]["us_per_sample"]
        / results["numba_posterior_every_sample"]["us_per_sample_min"]
    )
    # agreement of the backends on the same stretch
    a, b = fresh("numpy").update_many(sub), fresh("numba").update_many(sub)
    pa, pb = a.posterior, b.posterior
    results["backend_agreement"] = {
        "samples": n_np,
        "max_abs_mean_diff_in_sd": float(np.max(np.abs(pa.mean - pb.mean) / pa.std)),
        "max_rel_sd_diff": float(np.max(np.abs(pa.std / pb.std - 1))),
    }
    t = time.perf_counter()
    res = identify(rec, record_every=100)
    results["identify_call"] = {"samples": N, "seconds": time.perf_counter() - t,
                                "record_every": 100}  # fmt: skip
    post = res.posterior
    theta = rec.params.theta
    results["posterior_after_303173"] = {
        "relative_error": (post.mean / theta - 1).tolist(),
        "relative_sd": (post.std / theta).tolist(),
    }  # fmt: skip
    best = results["numba_update"]["us_per_sample_min"]
    every = results["numba_posterior_every_sample"]["us_per_sample_min"]
    import numba

    out = {
        "benchmark": "bench_pmlsm",
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": "python benchmarks/bench_pmlsm.py" + (" --quick" if args.quick else ""),
        "machine": {"platform": platform.platform(), "python": platform.python_version(),
                    "numpy": np.__version__, "numba": numba.__version__,
                    "cpu_count": os.cpu_count(), "pinned_cpu": pinned,
                    "loadavg_start": load0,
                    "loadavg_end": os.getloadavg() if hasattr(os, "getloadavg") else None},
        "record": {"samples": N, "T_s": TABLE_7_1_T_S, "tau_s_mm": 32.0, "T_u": 10e-3,
                   "noise": "0.1 x eq. 7.25", "simulate_seconds": t_sim},
        "jit_or_cache_load_seconds": t_jit,
        "target_us_per_sample": 2.5,
        "meets_target_update": best <= 2.5,
        "meets_target_posterior_every_sample": every <= 2.5,
        "real_time_factor_update": 1e6 * TABLE_7_1_T_S / best,
        "real_time_factor_posterior_every_sample": 1e6 * TABLE_7_1_T_S / every,
        "results": results,
    }  # fmt: skip
    path = Path(args.output)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps({k: out[k] for k in ("meets_target_update",
                      "meets_target_posterior_every_sample", "real_time_factor_update",
                      "real_time_factor_posterior_every_sample")}, indent=1))  # fmt: skip
    for k, v in results.items():
        print(k, v)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
