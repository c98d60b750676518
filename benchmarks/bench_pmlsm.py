"""Speed of PMLSM-RGTLS (thesis Algorithm 6) per measurement sample, on one core.

Target: at most 2.5 us per sample (20x faster than real time at T_s = 50 us) for the
identification path end to end, measured on 303,173 samples, the size of the thesis's
real experiment (Sec. 7.5).

Measured in one run, pinned to one core with single-threaded BLAS:

* ``whole_run``: ``bingham-bayes pmlsm identify REC --no-plots --no-validate
  --no-progress`` as a user times it -- the subprocess wall clock of the installed command
  (interpreter start-up, imports, reading, kernel load, the identification with the online
  and joint lag-aware posteriors, summary.json) and its CPU time -- on records written by
  ``bingham-bayes pmlsm simulate`` (Tab. 7.1 motor, eq. 7.25 noise) of 303,173 and 3,000
  samples, ``--runs`` warm runs of each, interleaved; the long record also as CSV (what
  reading CSV costs); and one first run of a fresh installation (an empty numba cache
  folder: the kernel compiles, announced on stderr, its ``compile_s`` reported apart).
  The package's bytecode is cached between the runs (``PYTHONPYCACHEPREFIX`` in the
  temporary folder), as an installation has its ``.pyc`` files, also where the
  environment sets ``PYTHONDONTWRITEBYTECODE``.
  Targets: the long record at most 2.5 us per sample whole, the short one at most 0.6 s;
* ``cli_end_to_end``: the slope between the two record lengths (the difference of the
  warm wall times over the difference of the sample counts; the intercept is the fixed
  cost -- interpreter, imports, compiled-code cache);
* the same path in-process: ``io.read_npz`` and ``identify()`` separately (their
  per-sample costs by the same difference);
* ``numba_update``: the kernel's ``update_many`` over all samples (the two B-RGTLS steps
  and the delta-method accumulator of the score covariance, no posterior);
* ``numba_records_every_50``: the same with the online and joint posteriors recorded
  every 50 samples (the command line's default);
* ``numba_posterior_every_sample``: recorded after every sample (Algorithm 6's output);
* the ``numpy`` reference on the first ``--numpy-samples`` samples (the peer: the same
  arithmetic with numpy calls, its per-sample cost does not depend on N) and the ratio,
  and the agreement of the two backends on that stretch.

Kernel timings are wall-clock minima over ``--repeat`` runs (JIT compilation or cache
load excluded and reported separately). The machine is shared: the JSON records
``os.getloadavg()`` and ``uptime`` before and after, and the commit measured; the
README block (between the ``bench_pmlsm`` markers) is generated from the JSON. Usage::

    python benchmarks/bench_pmlsm.py            # -> benchmarks/results/bench_pmlsm.json
    python benchmarks/bench_pmlsm.py --quick    # fewer repeats / runs / numpy samples
    python benchmarks/bench_pmlsm.py --table benchmarks/results/bench_pmlsm.json
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import datetime as _dt  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

from bingham_bayes.pmlsm import io  # noqa: E402
from bingham_bayes.pmlsm.identify import PMLSMRGTLS, identify, table_7_1_prior  # noqa: E402

N_LONG, N_SHORT = 303_173, 3_000
TARGET = 2.5  # us per sample, the whole run of the long record
TARGET_SHORT_S = 0.6  # s, the whole run of the short record


#: Where the command's subprocesses cache the package's bytecode (set in :func:`main`): an
#: installation has its ``.pyc`` files, so the warm runs do not compile the package's
#: source each time even where the environment sets PYTHONDONTWRITEBYTECODE.
_PYCACHE: dict[str, str] = {}


def _cli_run(*args: str, cpu: int | None, env_extra: dict | None = None) -> dict:
    """Run the command line as a user does; wall clock and CPU time of the whole process."""
    exe = Path(sys.executable).with_name("bingham-bayes")
    cmd = [str(exe), *args] if exe.exists() else [sys.executable, "-m", "bingham_bayes", *args]
    if cpu is not None and hasattr(os, "sched_setaffinity"):
        pre = lambda: os.sched_setaffinity(0, {cpu})  # noqa: E731
    else:
        pre = None
    env = {**os.environ, "PYTHONPATH": str(ROOT), **_PYCACHE, **(env_extra or {})}
    if _PYCACHE:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    proc = subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          env=env, preexec_fn=pre, text=True)  # fmt: skip
    wall = time.perf_counter() - t
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu_s, "stderr": proc.stderr}


def _cli(*args: str, cpu: int | None) -> float:
    return _cli_run(*args, cpu=cpu)["wall_s"]


def _stats(runs: list[dict], n: int | None = None) -> dict:
    walls, cpus = [r["wall_s"] for r in runs], [r["cpu_s"] for r in runs]
    out = {"runs": len(runs), "wall_s": walls, "cpu_s": cpus,
           "wall_s_median": statistics.median(walls), "wall_s_min": min(walls),
           "wall_s_max": max(walls), "cpu_s_median": statistics.median(cpus)}  # fmt: skip
    if n is not None:
        out["samples"] = n
        out["us_per_sample_whole_median"] = 1e6 * out["wall_s_median"] / n
        out["us_per_sample_whole_min"] = 1e6 * out["wall_s_min"] / n
        out["us_per_sample_whole_cpu_median"] = 1e6 * out["cpu_s_median"] / n
    return out


def _per_sample(long_s: float, short_s: float) -> float:
    return 1e6 * (long_s - short_s) / (N_LONG - N_SHORT)


def _kernel_stats(times: list[float], n: int) -> dict:
    return {"samples": n, "seconds_min": min(times), "seconds_median": statistics.median(times),
            "us_per_sample_min": 1e6 * min(times) / n,
            "us_per_sample_median": 1e6 * statistics.median(times) / n}  # fmt: skip


def _uptime() -> str | None:
    try:
        return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    except OSError:
        return None


def _commit() -> str | None:
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                             capture_output=True, text=True).stdout.strip()  # fmt: skip
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=ROOT, capture_output=True, text=True).stdout.strip()
    except OSError:
        return None
    return (rev + ("+uncommitted" if dirty else "")) or None


BEGIN, END = "<!-- bench_pmlsm:begin -->", "<!-- bench_pmlsm:end -->"


def table(d: dict) -> str:
    """The README block of one bench_pmlsm JSON (markdown)."""
    w, r, m = d["results"]["whole_run"], d["results"], d["machine"]

    def rng(st, key="wall_s", scale=1.0, fmt="{:.2f}"):
        v = [x * scale for x in st[key]]
        return f"{fmt.format(statistics.median(v))} ({fmt.format(min(v))}-{fmt.format(max(v))})"

    lo, ls = w["npz_long"], w["npz_short"]
    load = (f"1-min load {m['loadavg_start'][0]:.1f} at the start, {m['loadavg_end'][0]:.1f} "
            "at the end") if m.get("loadavg_start") else "load not recorded"  # fmt: skip
    lines = [
        BEGIN,
        "<!-- generated by benchmarks/bench_pmlsm.py from results/bench_pmlsm.json; "
        "do not edit by hand -->",
        f"Commit {d.get('commit', '?')}, {d['date']}; {m['processor'] or m['platform']}, "
        f"{m['cpu_count']} cores, pinned to core {m['pinned_cpu']}; Python {m['python']}, "
        f"numpy {m['numpy']}, numba {m['numba']}; {load} (a shared machine: medians, "
        "ranges in parentheses). Command: `" + d["command"] + "`.",
        "",
        "`" + w["command"] + "`, timed as a user times it (" + w["timed_as"] + "):",
        "",
        "| record | runs | whole run, wall [s] | CPU [s] | us/sample, whole run | target |",
        "|---|---|---|---|---|---|",
        f"| NPZ, {ls['samples']} samples | {ls['runs']} | {rng(ls)} | {rng(ls, 'cpu_s')} | "
        f"{ls['us_per_sample_whole_median']:.0f} | {w['target_short_s']} s: "
        f"{'met' if w['meets_target_short'] else 'not met'} |",
        f"| NPZ, {lo['samples']} samples | {lo['runs']} | {rng(lo)} | {rng(lo, 'cpu_s')} | "
        f"{rng(lo, scale=1e6 / lo['samples'])} | {w['target_long_us_per_sample']} us/sample: "
        f"{'met' if w['meets_target_long'] else 'not met'} |",
    ]
    if w.get("csv_long"):
        c = w["csv_long"]
        lines.append(f"| CSV, {c['samples']} samples | {c['runs']} | {rng(c)} | "
                     f"{rng(c, 'cpu_s')} | {rng(c, scale=1e6 / c['samples'])} | - |")
    f = w.get("first_run_fresh_install")
    if f:
        form = f" ({f['kernel_form']})" if f.get("kernel_form") else ""
        lines.append(f"| NPZ, {f['samples']} samples, first run (empty kernel cache) | 1 | "
                     f"{f['wall_s']:.1f} | {f['cpu_s']:.1f} | compile{form} {f['compile_s']:.1f}"
                     f" s apart; {f['us_per_sample']:.1f} us/sample without it | - |")
    cli = r["cli_end_to_end"]
    lines += [
        "",
        f"Slope between the two NPZ records: {cli['us_per_sample_median']:.2f} us/sample "
        f"(fixed cost {cli['fixed_seconds_median']:.2f} s: interpreter, imports, kernel cache "
        f"load {lo['kernel_load_s_median']:.2f} s). Inside the process: read_npz "
        f"{r['in_process']['read_npz_us_per_sample']:.2f} us/sample, identify() "
        f"{r['in_process']['identify_us_per_sample']:.2f}; kernel alone "
        f"{r['numba_update']['us_per_sample_min']:.2f} (update), "
        f"{r['numba_records_every_50']['us_per_sample_min']:.2f} (posteriors every 50 "
        f"samples), {r['numba_posterior_every_sample']['us_per_sample_min']:.2f} (every "
        f"sample); numpy reference {r['numpy_update']['us_per_sample_min']:.0f} "
        f"({r['ratio_numpy_over_numba_update']:.0f}x the kernel).",
    ]
    if r.get("kernel_form"):
        jit = r.get("numba_update_jit")
        lines[-1] += (f" Kernel form of the warm runs: {', '.join(lo.get('kernel_forms', []))}"
                      + (f"; the jitted form's update {jit['us_per_sample_min']:.2f} us/sample "
                         "in the same run" if jit else "") + ".")
    if f:
        lines += ["", "First-run message on stderr: " + " / ".join(f"`{x}`" for x in f["stderr"])]
    lines.append(END)
    return "\n".join(lines)


def write_readme(d: dict, readme: Path) -> None:
    """Replace (or append) the bench_pmlsm block of ``readme``."""
    text = readme.read_text()
    block = table(d)
    if BEGIN in text and END in text:
        head, rest = text.split(BEGIN, 1)
        text = head + block + rest.split(END, 1)[1]
    else:
        text = (text.rstrip("\n") + "\n\n## bench_pmlsm: the motor command line, whole run\n\n"
                "Whole runs of `bingham-bayes pmlsm identify` (first run with an empty kernel "
                "cache, then warm), the slope between two record lengths, and the compiled "
                "kernel against its numpy reference.\n\n" + block + "\n")
    readme.write_text(text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--repeat", type=int, default=None)
    ap.add_argument("--runs", type=int, default=None,
                    help="warm whole runs of each record (default 5, --quick 2)")
    ap.add_argument("--csv-runs", type=int, default=None, help="CSV runs (default 2, quick 1)")
    ap.add_argument("--no-first-run", action="store_true",
                    help="skip the first run with an empty kernel cache (a compilation)")
    ap.add_argument("--table", type=Path, default=None,
                    help="print the README table of an existing JSON and exit")
    ap.add_argument("--numpy-samples", type=int, default=None)
    ap.add_argument("--cpu", type=int, default=None, help="core to pin to (default: the last)")
    ap.add_argument("--output", default=str(HERE / "results" / "bench_pmlsm.json"))
    ap.add_argument("--readme", default=str(HERE / "README.md"),
                    help="README whose bench_pmlsm block is rewritten ('' to skip)")
    args = ap.parse_args(argv)
    if args.table is not None:
        print(table(json.loads(args.table.read_text())))
        return 0
    repeat = args.repeat or (2 if args.quick else 5)
    runs = args.runs or (2 if args.quick else 5)
    pairs = runs
    csv_reps = args.csv_runs if args.csv_runs is not None else (1 if args.quick else 2)
    n_np = args.numpy_samples or (3_000 if args.quick else 20_000)
    pinned = None
    if hasattr(os, "sched_setaffinity"):
        cpus = sorted(os.sched_getaffinity(0))
        pinned = cpus[-1] if args.cpu is None else args.cpu
        os.sched_setaffinity(0, {pinned})
    load0 = os.getloadavg() if hasattr(os, "getloadavg") else None
    up0 = _uptime()
    results: dict = {}

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _PYCACHE["PYTHONPYCACHEPREFIX"] = str(tmp / "pycache")
        paths = {n: tmp / f"rec{n}.npz" for n in (N_LONG, N_SHORT)}
        csv_long = tmp / f"rec{N_LONG}.csv"
        t0 = time.perf_counter()
        for n, p in paths.items():
            _cli("pmlsm", "simulate", "--samples", str(n), "--output", str(p), cpu=pinned)
        _cli("pmlsm", "simulate", "--samples", str(N_LONG), "--output", str(csv_long), cpu=pinned)
        t_sim = time.perf_counter() - t0
        ident = ("--no-plots", "--no-validate", "--no-progress")
        out = tmp / "out"

        # first run of a fresh installation: an empty numba cache folder (numba looks in
        # NUMBA_CACHE_DIR before the package's __pycache__)
        first = None
        if not args.no_first_run:
            fresh = tmp / "fresh-numba-cache"
            fresh.mkdir()
            first = _cli_run("pmlsm", "identify", str(paths[N_SHORT]), "--output", str(out),
                             *ident, cpu=pinned, env_extra={"NUMBA_CACHE_DIR": str(fresh)})
            summary = json.loads((out / "summary.json").read_text())["identification"]
            first.update(samples=N_SHORT, compile_s=summary.get("compile_s"),
                         us_per_sample=summary.get("us_per_sample"),
                         kernel_form=summary.get("kernel_form"))  # fmt: skip
        _cli_run("pmlsm", "identify", str(paths[N_SHORT]), "--output", str(out), *ident,
                 cpu=pinned)  # the package's own cache is warm  # fmt: skip
        warm = {N_SHORT: [], N_LONG: []}
        for _ in range(runs):  # interleaved, so that a change of load hits both alike
            for n in (N_LONG, N_SHORT):
                r = _cli_run("pmlsm", "identify", str(paths[n]), "--output", str(out), *ident,
                             cpu=pinned)  # fmt: skip
                s = json.loads((out / "summary.json").read_text())["identification"]
                r.update(us_per_sample=s.get("us_per_sample"), compile_s=s.get("compile_s"),
                         kernel_load_s=s.get("kernel_load_s"),
                         kernel_form=s.get("kernel_form"))  # fmt: skip
                warm[n].append(r)
        csv_runs = []
        for _ in range(csv_reps):
            csv_runs.append(_cli_run("pmlsm", "identify", str(csv_long), "--output", str(out),
                                     *ident, cpu=pinned))  # fmt: skip
        long_, short = _stats(warm[N_LONG], N_LONG), _stats(warm[N_SHORT], N_SHORT)
        for key, rs in (("npz_long", warm[N_LONG]), ("npz_short", warm[N_SHORT])):
            st = long_ if key == "npz_long" else short
            st["kernel_load_s_median"] = statistics.median(r["kernel_load_s"] for r in rs)
            st["kernel_forms"] = sorted({str(r["kernel_form"]) for r in rs})
            st["in_process_us_per_sample_median"] = statistics.median(r["us_per_sample"]
                                                                      for r in rs)
        for r in warm[N_LONG] + warm[N_SHORT]:
            r.pop("stderr")
        per = [_per_sample(a["wall_s"], b["wall_s"])
               for a, b in zip(warm[N_LONG], warm[N_SHORT], strict=True)]  # fmt: skip
        fixed = [b["wall_s"] - 1e-6 * p * N_SHORT for b, p in zip(warm[N_SHORT], per, strict=True)]
        csv_st = _stats([{k: v for k, v in r.items() if k != "stderr"} for r in csv_runs],
                        N_LONG) if csv_runs else None  # fmt: skip
        results["whole_run"] = {
            "command": "bingham-bayes pmlsm identify REC --output DIR " + " ".join(ident),
            "timed_as": "subprocess wall clock of the installed command (interpreter start-up, "
                        "imports, reading, kernel load, identification, joint posterior, "
                        "summary.json); CPU time = user + sys of the process; the package's "
                        "bytecode cached between runs as in an installation "
                        "(PYTHONPYCACHEPREFIX in the temporary folder)",
            "npz_long": long_, "npz_short": short, "csv_long": csv_st,
            "csv_minus_npz_long_s": (None if csv_st is None
                                     else csv_st["wall_s_median"] - long_["wall_s_median"]),
            "first_run_fresh_install": None if first is None else {
                "samples": N_SHORT, "wall_s": first["wall_s"], "cpu_s": first["cpu_s"],
                "compile_s": first["compile_s"], "us_per_sample": first["us_per_sample"],
                "kernel_form": first["kernel_form"],
                "stderr": first["stderr"].strip().splitlines()},
            "target_long_us_per_sample": TARGET, "target_short_s": TARGET_SHORT_S,
            "meets_target_long": long_["us_per_sample_whole_median"] <= TARGET,
            "meets_target_short": short["wall_s_median"] <= TARGET_SHORT_S,
        }  # fmt: skip
        results["cli_end_to_end"] = {
            "command": "bingham-bayes pmlsm identify REC.npz --output DIR " + " ".join(ident),
            "records": f"bingham-bayes pmlsm simulate --samples {{{N_LONG},{N_SHORT}}} "
                       "(eq. 7.25 noise, Tab. 7.1, seed 0)",
            "pairs_seconds": [(a["wall_s"], b["wall_s"])
                              for a, b in zip(warm[N_LONG], warm[N_SHORT], strict=True)],
            "us_per_sample_each": per,
            "us_per_sample_median": statistics.median(per),
            "fixed_seconds_median": statistics.median(fixed),
            "meets_target": statistics.median(per) <= TARGET,
            "note": "the slope between the two record lengths; the whole-run figures are "
                    "in whole_run",
        }  # fmt: skip

        # the same path in-process (read + identify, as the command line calls them)
        rec_long, rec_short = io.read_npz(paths[N_LONG]), io.read_npz(paths[N_SHORT])
        identify(rec_short, record_every=50)  # compiled code loaded
        ip = []
        for _ in range(pairs):
            row = []
            for p in (paths[N_LONG], paths[N_SHORT]):
                t = time.perf_counter()
                rec = io.read_npz(p)
                t1 = time.perf_counter()
                identify(rec, record_every=50, joint=True)
                row.append((t1 - t, time.perf_counter() - t1))
            ip.append(row)
        results["in_process"] = {
            "read_npz_us_per_sample": statistics.median(
                [_per_sample(r[0][0], r[1][0]) for r in ip]),
            "identify_us_per_sample": statistics.median(
                [_per_sample(r[0][1], r[1][1]) for r in ip]),
            "identify_options": "record_every=50, joint=True (the command line's)",
        }  # fmt: skip

    sig = rec_long.signals()
    prior = table_7_1_prior()

    def fresh(backend: str) -> PMLSMRGTLS:
        return PMLSMRGTLS.from_noise_cov(rec_long.noise_cov, rec_long, prior=prior,
                                         backend=backend)  # fmt: skip

    t0 = time.perf_counter()
    fresh("numba").run(sig[:100], record_every=1)  # JIT compile or load from cache
    t_jit = time.perf_counter() - t0

    def timed(record_every: int) -> float:
        e = fresh("numba")
        t = time.perf_counter()
        for lo in range(0, N_LONG, 20_000):  # chunks, as identify() streams
            e.run(sig[lo : lo + 20_000], record_every=record_every)
        return time.perf_counter() - t

    for name, every in (("numba_update", 0), ("numba_records_every_50", 50),
                        ("numba_posterior_every_sample", 1)):  # fmt: skip
        results[name] = _kernel_stats([timed(every) for _ in range(repeat)], N_LONG)
    from bingham_bayes.pmlsm import _kernel, _kernel_aot, _kernel_api

    aot = _kernel_aot.load()
    results["kernel_form"] = "ahead-of-time" if aot is not None else "just-in-time"
    if aot is not None:  # the same update with numba's jitted kernel, for comparison
        real = _kernel_api.functions
        _kernel_api.functions = lambda: (_kernel.run_block, _kernel.finish_block)
        try:
            fresh("numba").run(sig[:100], record_every=0)  # its cache load
            results["numba_update_jit"] = _kernel_stats([timed(0) for _ in range(repeat)],
                                                        N_LONG)  # fmt: skip
        finally:
            _kernel_api.functions = real

    sub = sig[:n_np]
    np_times = []
    for _ in range(max(1, repeat // 2)):
        e = fresh("numpy")
        t = time.perf_counter()
        e.update_many(sub)
        np_times.append(time.perf_counter() - t)
    results["numpy_update"] = {"samples": n_np, "seconds_min": min(np_times),
                               "us_per_sample_min": 1e6 * min(np_times) / n_np}  # fmt: skip
    results["ratio_numpy_over_numba_update"] = (
        results["numpy_update"]["us_per_sample_min"] / results["numba_update"]["us_per_sample_min"]
    )
    a, b = fresh("numpy").update_many(sub), fresh("numba").update_many(sub)
    dev = {}
    for name in ("posterior", "joint_posterior"):
        pa, pb = getattr(a, name), getattr(b, name)
        dev[name] = {"max_abs_mean_diff_in_sd": float(np.max(np.abs(pa.mean - pb.mean) / pa.std)),
                     "max_rel_sd_diff": float(np.max(np.abs(pa.std / pb.std - 1)))}  # fmt: skip
    results["backend_agreement"] = {"samples": n_np, **dev}
    res = identify(rec_long, record_every=0)
    theta = rec_long.params.theta
    results["posterior_after_303173"] = {
        name: {"relative_error": (post.mean / theta - 1).tolist(),
               "relative_sd": (post.std / theta).tolist()}
        for name, post in (("online", res.posterior), ("joint", res.joint))
    }  # fmt: skip

    import numba

    whole = results["whole_run"]
    cli = whole["npz_long"]["us_per_sample_whole_median"]
    slope = results["cli_end_to_end"]["us_per_sample_median"]
    upd = results["numba_update"]["us_per_sample_min"]
    out = {
        "benchmark": "bench_pmlsm",
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": "python benchmarks/bench_pmlsm.py" + (" --quick" if args.quick else ""),
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "python": platform.python_version(), "numpy": np.__version__,
                    "numba": numba.__version__, "cpu_count": os.cpu_count(),
                    "pinned_cpu": pinned, "loadavg_start": load0,
                    "loadavg_end": os.getloadavg() if hasattr(os, "getloadavg") else None,
                    "uptime_start": up0, "uptime_end": _uptime()},
        "commit": _commit(),
        "records": {"simulate_seconds": t_sim, "noise": "eq. 7.25 (the simulate default)"},
        "jit_or_cache_load_seconds": t_jit,
        "target_us_per_sample": TARGET,
        "meets_target_cli_end_to_end": cli <= TARGET,
        "meets_target_short_record": whole["meets_target_short"],
        "meets_target_slope": slope <= TARGET,
        "meets_target_update": upd <= TARGET,
        "real_time_factor_cli_end_to_end": 1e6 * 50e-6 / cli,
        "real_time_factor_update": 1e6 * 50e-6 / upd,
        "results": results,
    }  # fmt: skip
    path = Path(args.output)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    if args.readme:
        write_readme(out, Path(args.readme))
        print(f"updated the bench_pmlsm block of {args.readme}")
    print(json.dumps({k: out[k] for k in ("meets_target_cli_end_to_end", "meets_target_update",
                      "real_time_factor_cli_end_to_end", "real_time_factor_update")},
                     indent=1))  # fmt: skip
    for k, v in results.items():
        print(k, v)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
