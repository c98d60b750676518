"""Benchmark of the GTLS solver and the B-GTLS posterior.

Measures, in one run,

* ``gtls`` (batch, data in memory) wall time vs N for m = 2 and m = 5;
* ``BGTLSPosterior.update`` streaming cost vs N (chunks of ``--chunk`` rows generated on
  the fly): total update time, time per row, and the peak traced memory of the loop
  (``tracemalloc``), which should not grow with N;
* cost vs m at fixed N (``gtls``, streaming update, ``map``, ``laplace``);
* the heteroscedastic fit (per-row ``Sigma_i``, York-type regression with an intercept)
  vs ``odrpack`` (weighted ODR, analytic Jacobians): time, agreement of the estimates,
  and our Laplace standard errors vs odrpack's unscaled ``sqrt(diag(cov_beta))`` and
  residual-variance-scaled ``sd_beta``.

A log-log slope of time vs N close to 1 means linear cost.

Timings are wall-clock minima over ``repeat`` runs (streaming: one pass); on a shared
machine they are noisy, so the JSON records the load average at start and end.

Usage::

    python benchmarks/bench_bgtls.py              # full run -> benchmarks/results/bench_bgtls.json
    python benchmarks/bench_bgtls.py --quick      # smaller grid
    python benchmarks/bench_bgtls.py --table FILE # print the markdown table of a JSON
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib
import json
import os
import platform
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from bingham_bayes.distributions.bgtls import BGTLSPosterior  # noqa: E402

T = importlib.import_module("bingham_bayes.tls")  # the module, not the re-exported function


def _sigma(m: int) -> np.ndarray:
    rng = np.random.default_rng(1000 + m)
    A = rng.normal(size=(m + 1, m + 1))
    return 0.1 * (A @ A.T / (m + 1) + 0.2 * np.eye(m + 1))


def _chunk(rng, n, theta, L):
    X = rng.standard_normal((n, theta.size)) * 2.0
    D = np.empty((n, theta.size + 1))
    D[:, :-1] = X
    D[:, -1] = X @ theta
    D += rng.standard_normal(D.shape) @ L.T
    return D


def _best(fn, repeat, *, cpu=False):
    clock = time.process_time if cpu else time.perf_counter
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = clock()
        out = fn()
        best = min(best, clock() - t0)
    return best, out


def bench_gtls_batch(Ns, m, repeat):
    rng = np.random.default_rng(m)
    theta = rng.normal(size=m)
    S = _sigma(m)
    L = np.linalg.cholesky(S)
    rows = []
    for N in Ns:
        D = _chunk(rng, N, theta, L)
        t, est = _best(lambda D=D: T.gtls(D, S), repeat)
        tc, _ = _best(lambda D=D: T.gtls(D, S), repeat, cpu=True)
        rows.append(
            {
                "N": N,
                "m": m,
                "gtls_s": t,
                "gtls_cpu_s": tc,
                "err_inf": float(np.abs(est - theta).max()),
            }
        )
        del D
    return rows


def bench_stream(Ns, m, chunk, repeat=3):
    rng = np.random.default_rng(10 + m)
    theta = rng.normal(size=m)
    S = _sigma(m)
    L = np.linalg.cholesky(S)
    rows = []
    for N in Ns:
        tracemalloc.start()
        post = BGTLSPosterior(np.zeros((m + 1, m + 1)), S)
        t_upd = 0.0
        c_upd = 0.0
        left = N
        while left > 0:
            n = min(chunk, left)
            D = _chunk(rng, n, theta, L)
            t0, c0 = time.perf_counter(), time.process_time()
            post = post.update(D)
            t_upd += time.perf_counter() - t0
            c_upd += time.process_time() - c0
            left -= n
            del D
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        # map / laplace on fresh copies of the state (both are cached on an object)
        t_map, est = _best(lambda post=post: BGTLSPosterior(post.Omega, S).map(), repeat)
        t_lap, _ = _best(lambda post=post: BGTLSPosterior(post.Omega, S).laplace(), repeat)
        rows.append(
            {
                "N": N,
                "m": m,
                "chunk": chunk,
                "update_total_s": t_upd,
                "update_cpu_s": c_upd,
                "update_ns_per_row": 1e9 * t_upd / N,
                "update_cpu_ns_per_row": 1e9 * c_upd / N,
                "map_s": t_map,
                "laplace_s": t_lap,
                "peak_traced_MiB": peak / 2**20,
                "err_inf": float(np.abs(est - theta).max()),
            }
        )
    return rows


def _slope(rows, key, min_n):
    pts = [(np.log(r["N"]), np.log(r[key])) for r in rows if r["N"] >= min_n and r[key] > 0]
    if len(pts) < 2:
        return None
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def bench_hetero(Ns, repeat):
    try:
        import odrpack
    except ImportError:  # the comparison is optional
        return {"skipped": "odrpack not installed"}
    rows = []
    for N in Ns:
        rng = np.random.default_rng(N)
        x = rng.uniform(0, 10, N)
        sx = rng.uniform(0.1, 0.5, N)
        sy = rng.uniform(0.2, 1.0, N)
        xo = x + sx * rng.normal(size=N)
        yo = -2.0 + 0.8 * x + sy * rng.normal(size=N)
        D = np.column_stack([np.ones(N), xo, yo])
        S = np.zeros((N, 3, 3))
        S[:, 1, 1], S[:, 2, 2] = sx**2, sy**2

        def ours(D=D, S=S):
            post = BGTLSPosterior.from_data(D, S)
            return post.map(), post.laplace().std

        def peer(xo=xo, yo=yo, sx=sx, sy=sy):
            return odrpack.odr_fit(
                lambda xx, b: b[0] + b[1] * xx,
                xo,
                yo,
                np.array([0.0, 1.0]),
                weight_x=1 / sx**2,
                weight_y=1 / sy**2,
                jac_beta=lambda xx, b: np.vstack([np.ones_like(xx), xx]),
                jac_x=lambda xx, b: b[1] * np.ones_like(xx),
                sstol=1e-15,
                partol=1e-15,
                maxit=500,
            )

        t_ours, (est, sd) = _best(ours, repeat)
        t_peer, res = _best(peer, repeat)
        sd_unscaled = np.sqrt(np.diag(res.cov_beta))
        rows.append(
            {
                "N": N,
                "ours_s": t_ours,
                "odrpack_s": t_peer,
                "beta_rel_diff": float(np.max(np.abs(est - res.beta) / np.abs(res.beta))),
                "sd_ours": sd.tolist(),
                "sd_odrpack_unscaled": sd_unscaled.tolist(),
                "sd_odrpack_scaled": np.asarray(res.sd_beta).tolist(),
                "res_var": float(res.res_var),
                "sd_rel_diff_unscaled": float(np.max(np.abs(sd - sd_unscaled) / sd_unscaled)),
            }
        )
    return {"odrpack_version": odrpack.__version__, "rows": rows}


def table(res) -> str:
    out = []
    out.append(
        "| N | m | gtls batch [s] (CPU) | stream update [s] (CPU) | CPU ns/row | peak MiB "
        "| map [ms] |"
    )
    out.append("|---|---|---|---|---|---|---|")
    batch = {(r["N"], r["m"]): r for r in res["gtls_batch"]}
    for r in res["stream"]:
        b = batch.get((r["N"], r["m"]))
        bt = f"{b['gtls_s']:.4f} ({b['gtls_cpu_s']:.4f})" if b else "-"
        out.append(
            f"| {r['N']:.0e} | {r['m']} | {bt} | {r['update_total_s']:.4f} "
            f"({r['update_cpu_s']:.4f}) | {r['update_cpu_ns_per_row']:.1f} | "
            f"{r['peak_traced_MiB']:.1f} | {1e3 * r['map_s']:.2f} |"
        )
    out.append("")
    slopes = {k: (None if v is None else round(v, 3)) for k, v in res["slopes"].items()}
    out.append(f"log-log slopes of CPU time vs N (N >= 1e5): {json.dumps(slopes)}")
    out.append("")
    out.append(
        f"| m (N = {res['m_scan_N']}) | gtls [s] | stream update [s] | map [ms] | laplace [ms] |"
    )
    out.append("|---|---|---|---|---|")
    for b, s in zip(res["m_scan_batch"], res["m_scan_stream"], strict=True):
        out.append(
            f"| {b['m']} | {b['gtls_s']:.4f} | {s['update_total_s']:.4f} | "
            f"{1e3 * s['map_s']:.2f} | {1e3 * s['laplace_s']:.2f} |"
        )
    h = res["hetero"]
    if "rows" in h:
        out.append("")
        out.append(f"heteroscedastic vs odrpack {h['odrpack_version']}:")
        out.append("")
        out.append(
            "| N | ours [s] | odrpack [s] | max rel diff beta | max rel diff sd (unscaled) "
            "| res_var |"
        )
        out.append("|---|---|---|---|---|---|")
        for r in h["rows"]:
            out.append(
                f"| {r['N']} | {r['ours_s']:.4f} | {r['odrpack_s']:.4f} | "
                f"{r['beta_rel_diff']:.1e} | {r['sd_rel_diff_unscaled']:.1e} | {r['res_var']:.3f} |"
            )
    return "\n".join(out)


def main(argv=None):
    _commit()  # the commit that runs, read before any work (cached)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--chunk", type=int, default=100_000)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "bench_bgtls.json")
    ap.add_argument("--table", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.table is not None:
        print(table(json.loads(args.table.read_text())))
        return
    if args.quick:
        Ns_stream = [10**3, 10**4, 10**5, 10**6]
        Ns_batch2, Ns_batch5 = Ns_stream, Ns_stream[:3]
        ms, mN, hN, repeat = [2, 5, 10], 10**4, [100, 1000], 1
    else:
        Ns_stream = [10**3, 10**4, 10**5, 10**6, 10**7]
        Ns_batch2 = Ns_stream
        Ns_batch5 = Ns_stream[:4]
        ms, mN, hN, repeat = [2, 5, 10, 20, 50], 10**5, [100, 1000, 10000], 3
    res = {
        "meta": {
            "commit": _commit(),
            "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "machine": platform.machine(),
            "cpus": os.cpu_count(),
            "chunk": args.chunk,
            "quick": args.quick,
            "loadavg_1min_at_start": os.getloadavg()[0],
            "blas_threads_env": {
                k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")
            },
        }
    }
    res["gtls_batch"] = bench_gtls_batch(Ns_batch2, 2, repeat) + bench_gtls_batch(
        Ns_batch5, 5, repeat
    )
    res["stream"] = bench_stream(Ns_stream, 2, args.chunk, repeat) + bench_stream(
        Ns_stream, 5, args.chunk, repeat
    )
    res["slopes"] = {
        "gtls_batch_m2": _slope([r for r in res["gtls_batch"] if r["m"] == 2], "gtls_cpu_s", 10**5),
        "stream_m2": _slope([r for r in res["stream"] if r["m"] == 2], "update_cpu_s", 10**5),
        "stream_m5": _slope([r for r in res["stream"] if r["m"] == 5], "update_cpu_s", 10**5),
    }
    res["m_scan_N"] = mN
    res["m_scan_batch"] = [bench_gtls_batch([mN], m, repeat)[0] for m in ms]
    res["m_scan_stream"] = [bench_stream([mN], m, args.chunk, repeat)[0] for m in ms]
    res["hetero"] = bench_hetero(hN, repeat)
    res["meta"]["loadavg_1min_at_end"] = os.getloadavg()[0]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2))
    print(table(res))
    print(f"\nwrote {args.out}")


def _commit() -> str | None:
    from _stamp import commit  # benchmarks/_stamp.py (this folder is on the path when run)

    return commit()


if __name__ == "__main__":
    main()
