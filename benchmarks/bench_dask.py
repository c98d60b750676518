"""Out-of-core B-GTLS fit from a chunked Zarr store on disk, against the in-memory path.

One command measures, each case in a fresh interpreter (so that its peak resident
memory, ``ru_maxrss``, is its own):

* ``numpy``: the in-memory path a user would pick for data that fit, the rows read
  from the store into one numpy array (not timed), then
  ``BGTLSPosterior.from_data(D, Sigma)``, ``map()`` and the default ``interval(0.95)``
  (timed);
* ``dask-zarr-fits``: the same rows as a ``dask.array.from_zarr`` array, read from disk
  chunk by chunk during the fit (reading included in the time);
* ``dask-zarr-all``: every row of the store, out of core.

The store holds ``--rows`` rows of a straight line with noise on x and y (Sigma
common), in chunks of ``--chunk`` rows, float64, uncompressed; it is written once, chunk
by chunk, by this script (``--dir``, reused when present with the same shape). The
default threaded Dask scheduler is used (the local cores). Per row: wall time / rows.
The per-chunk cost of the out-of-core pass (wall time / chunks) feeds the scaling model
of ``benchmarks/README.md``.

Usage::

    python benchmarks/bench_dask.py --rows 20000000 --fits-rows 5000000
    python benchmarks/bench_dask.py --table benchmarks/results/bench_dask.json [--readme]

The timings are on the machine that runs it; a store just written is likely read back
from the operating system's page cache, not the disk itself (the JSON says so).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SIGMA = np.array([[0.2, 0.05], [0.05, 0.1]])
THETA = 1.5


def _write_store(path: Path, rows: int, chunk: int) -> float:
    import zarr

    if path.exists():
        z = zarr.open_array(str(path), mode="r")
        if z.shape == (rows, 2) and z.chunks == (chunk, 2):
            return 0.0
    t0 = time.perf_counter()
    z = zarr.create_array(
        str(path),
        shape=(rows, 2),
        chunks=(chunk, 2),
        dtype="f8",
        compressors=None,
        overwrite=True,
    )
    L = np.linalg.cholesky(SIGMA)
    for k, a in enumerate(range(0, rows, chunk)):
        b = min(rows, a + chunk)
        rng = np.random.default_rng([2026, k])
        x = 2.0 * rng.standard_normal(b - a)
        z[a:b] = np.column_stack([x, THETA * x]) + rng.standard_normal((b - a, 2)) @ L.T
    return time.perf_counter() - t0


def _case(name: str, path: str, rows: int, chunk: int) -> dict:
    """Run one case in this interpreter; return its timings and peak memory."""
    sys.path.insert(0, str(ROOT))
    import dask.array as da
    import zarr

    from bingham_bayes import BGTLSPosterior

    if name == "numpy":
        D = np.asarray(zarr.open_array(path, mode="r")[:rows])
        t0 = time.perf_counter()
        post = BGTLSPosterior.from_data(D, SIGMA)
    else:
        D = da.from_zarr(path)[:rows]
        t0 = time.perf_counter()
        post = BGTLSPosterior.from_data(D, SIGMA)
    t_fit = time.perf_counter() - t0
    lo, hi = post.interval(0.95)
    t_all = time.perf_counter() - t0
    return {
        "case": name,
        "rows": rows,
        "chunk": chunk,
        "chunks": -(-rows // chunk),
        "wall_s": t_all,
        "fit_s": t_fit,
        "per_row_ns": 1e9 * t_all / rows,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "map": post.map().tolist(),
        "interval": [lo.tolist(), hi.tolist()],
    }


def _run_case(name, path, rows, chunk) -> dict:
    cmd = [
        sys.executable,
        __file__,
        "--case",
        name,
        "--dir",
        str(path),
        "--rows",
        str(rows),
        "--chunk",
        str(chunk),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _fleet(records: int, samples: int) -> dict:
    """Fleet throughput: ``pmlsm.identify_many`` in this process, on 1 and 2 workers."""
    import tempfile

    import distributed

    sys.path.insert(0, str(ROOT))
    from bingham_bayes import pmlsm

    p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    out: dict = {"records": records, "samples": samples, "runs": []}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "records"
        folder.mkdir()
        for k in range(records):
            u = pmlsm.prgs(samples, T_s=T_s, T_u=17.24e-3, rng=k)
            rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=pmlsm.TABLE_7_1_NOISE_COV, rng=100 + k)
            pmlsm.write_npz(rec, folder / f"motor{k:03d}.npz")
        kw = {"record_every": 0, "progress": False}
        t0 = time.perf_counter()
        pmlsm.identify_many(folder, output=Path(tmp) / "seq", **kw)
        out["runs"].append({"how": "in process (sequential)", "wall_s": time.perf_counter() - t0})
        for workers in (1, 2):
            with (
                distributed.LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address=None,
                ) as cluster,
                distributed.Client(cluster) as client,
            ):
                t0 = time.perf_counter()
                pmlsm.identify_many(folder, output=Path(tmp) / f"w{workers}", scheduler=client,
                                    **kw)  # fmt: skip
                out["runs"].append({"how": f"LocalCluster, {workers} worker process(es)",
                                    "wall_s": time.perf_counter() - t0})  # fmt: skip
                t0 = time.perf_counter()  # again on the same workers: compiled, imported
                pmlsm.identify_many(folder, output=Path(tmp) / f"w{workers}b",
                                    scheduler=client, **kw)  # fmt: skip
                out["runs"].append({"how": f"LocalCluster, {workers} worker process(es), "
                                    "second run (warm workers)",
                                    "wall_s": time.perf_counter() - t0})  # fmt: skip
    for r in out["runs"]:
        r["records_per_s"] = records / r["wall_s"]
    return out


def _fleet_entry(args) -> dict:
    load = os.getloadavg()
    f = _fleet(args.fleet_records, args.fleet_samples)
    f.update(load=load, date=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
             command="python " + " ".join(sys.argv))  # fmt: skip
    return f


def table(d: dict) -> str:
    lines = [
        f"Machine {d['machine']}, {d['cpus']} cores shared, load {d['load_start'][0]:.1f} "
        f"(start) / {d['load_end'][0]:.1f} (end), {d['date']}, commit {d['commit']}; "
        f"store {d['rows']:,} rows x 2, chunks of {d['chunk']:,} rows, uncompressed Zarr.",
        "",
        "| case | rows | wall (s) | per row (ns) | peak RSS (MB) | MAP |",
        "|---|---|---|---|---|---|",
    ]
    for c in d["cases"]:
        lines.append(
            f"| {c['case']} | {c['rows']:,} | {c['wall_s']:.2f} | {c['per_row_ns']:.1f} | "
            f"{c['peak_rss_mb']:.0f} | {c['map'][0]:.6f} |"
        )
    r = d["ratio_per_row_oocore_vs_numpy"]
    lines += [
        "",
        f"Out of core (from disk) per row / in-memory numpy per row, same rows: {r:.2f}. "
        f"Per-chunk cost of the out-of-core pass: {d['per_chunk_s'] * 1e3:.1f} ms "
        f"({d['chunk']:,} rows).",
    ]
    f = d.get("fleet")
    if f:
        lines += [
            "",
            f"Fleet: `pmlsm.identify_many` of {f['records']} simulated Tab. 7.1 records of "
            f"{f['samples']:,} samples (full eq. 7.25 noise, numba kernel, compiled once per "
            f"worker process inside the first run's timing; cluster start-up not timed); load "
            f"{f['load'][0]:.1f}, {f['date']}.",
            "",
            "| how | wall (s) | records / s |",
            "|---|---|---|",
        ]
        lines += [f"| {r['how']} | {r['wall_s']:.2f} | {r['records_per_s']:.2f} |"
                  for r in f["runs"]]  # fmt: skip
    tc = d["per_chunk_s"]
    lines += [
        "",
        "Scaling model (on paper, from the measured per-chunk cost t_c, not measured on a "
        "cluster): a pass over C chunks on N machines of k cores takes about "
        "T(N) = t_c C / (N k_eff) + C t_s + t_0, with k_eff the cores a pass keeps busy "
        "(here 2 shared, so t_c already holds the local parallelism), t_s the scheduler's "
        "cost per task (dask.distributed: of the order of 1 ms, serial on the scheduler) "
        "and t_0 the start-up (about 0.4 s here, the first compute). Only C small vectors "
        "(k^2 + 3k + 4 floats each) travel back. "
        f"For 1e10 rows in chunks of {d['chunk']:,}: C = {1e10 / d['chunk']:,.0f}, "
        f"t_c C = {tc * 1e10 / d['chunk']:,.0f} s on this machine; on N = 10 / 100 "
        "machines of the same speed about "
        f"{tc * 1e10 / d['chunk'] / 10 + 1e10 / d['chunk'] * 1e-3:,.0f} s / "
        f"{tc * 1e10 / d['chunk'] / 100 + 1e10 / d['chunk'] * 1e-3:,.0f} s, the "
        "scheduler term C t_s (10 s) bounding it from below: larger chunks "
        "(1e7 rows, 160 MB) cut C and that floor tenfold. A per-row-noise fit costs one "
        "such pass per Newton step (each step's result is m + m^2 + 1 floats per chunk).",
    ]
    return "\n".join(lines)


def write_readme(d: dict) -> None:
    """Replace the generated section of benchmarks/README.md (between its markers)."""
    readme = HERE / "README.md"
    text = readme.read_text()
    begin, end = "<!-- bench_dask:begin -->", "<!-- bench_dask:end -->"
    body = (
        f"{begin}\n<!-- generated by benchmarks/bench_dask.py from results/bench_dask.json; "
        f"do not edit by hand -->\n{table(d)}\n\nCommand: `{d['command']}`\n{end}"
    )
    if begin in text:
        text = text[: text.index(begin)] + body + text[text.index(end) + len(end) :]
    else:
        text = (
            text.rstrip("\n")
            + "\n\n## bench_dask: out-of-core B-GTLS fit from a chunked Zarr store\n\n"
            + body
            + "\n"
        )
    readme.write_text(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=100_000_000)
    ap.add_argument("--fits-rows", type=int, default=10_000_000)
    ap.add_argument("--chunk", type=int, default=1_000_000)
    ap.add_argument("--dir", type=Path, default=Path("/tmp/bench_dask_store.zarr"))
    ap.add_argument("--case", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--table", type=Path, default=None)
    ap.add_argument("--readme", action="store_true", help="with --table: update README.md")
    ap.add_argument("--fleet-records", type=int, default=8)
    ap.add_argument("--fleet-samples", type=int, default=20000)
    ap.add_argument("--fleet-only", action="store_true",
                    help="measure the fleet only, into the existing --output JSON")
    ap.add_argument("--output", type=Path, default=HERE / "results" / "bench_dask.json")
    args = ap.parse_args()
    if args.table is not None:
        d = json.loads(args.table.read_text())
        if args.readme:
            write_readme(d)
        print(table(d))
        return
    if args.case is not None:
        print(json.dumps(_case(args.case, str(args.dir), args.rows, args.chunk)))
        return
    if args.fleet_only:
        d = json.loads(args.output.read_text())
        d["fleet"] = _fleet_entry(args)
        args.output.write_text(json.dumps(d, indent=1) + "\n")
        write_readme(d)
        print(table(d))
        return
    load0 = os.getloadavg()
    t_write = _write_store(args.dir, args.rows, args.chunk)
    fits = min(args.fits_rows, args.rows)
    cases = [
        _run_case("numpy", args.dir, fits, args.chunk),
        _run_case("dask-zarr-fits", args.dir, fits, args.chunk),
        _run_case("dask-zarr-all", args.dir, args.rows, args.chunk),
    ]
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
    ).stdout.strip()
    big = cases[2]
    out = {
        "benchmark": "bench_dask",
        "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "commit": commit,
        "load_start": load0,
        "load_end": os.getloadavg(),
        "rows": args.rows,
        "chunk": args.chunk,
        "store_write_s": t_write,
        "cases": cases,
        "ratio_per_row_oocore_vs_numpy": cases[1]["per_row_ns"] / cases[0]["per_row_ns"],
        "per_chunk_s": big["wall_s"] / big["chunks"],
        "command": "python " + " ".join(sys.argv),
    }
    if args.fleet_records > 0:
        out["fleet"] = _fleet_entry(args)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(out, indent=1) + "\n")
    write_readme(out)
    print(table(out))


if __name__ == "__main__":
    main()
