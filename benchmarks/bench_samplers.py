"""Effective samples per second and per log-density evaluation of samplers, vs emcee.

Targets (2-D, with known moments, used only to check the draws):

- ``normal``: correlated normal, sd 1 and 3, correlation 0.8, mean (1, -2);
- ``banana``: x0 ~ N(0, 1), x1 | x0 ~ N(x0^2 - 1, 1) (mean 0, variances 1 and 3).

Each target is a numpy function of ``(k, 2)`` points (and of one point ``(2,)``).

Ours:

- ``rwm``: :mod:`samplers.rwm`, Haario-adaptive random walk from its default proposal;
- ``independence``: :mod:`samplers.independence`, Student-t with 5 dof whose location
  and scale come from a fit this benchmark computes: the mode by
  ``scipy.optimize.minimize`` (BFGS) and the Hessian there by
  ``scipy.differentiate.hessian``, the scale 1.5 x the inverse negative Hessian (a
  Laplace fit; never the target's true moments, which for the banana it misses);

each with ``vectorized=True`` (256 chains, 500 warm-up + 2000 draws, one log-density
call per step) and, as the baseline of the per-point API, with the scalar density
(4 chains, 1000 warm-up + 5000 draws).

Peer: emcee (the ``bench`` extra), affine-invariant ensemble sampler (stretch move),
with as many walkers as our vectorised chains (256; emcee's ESS/s grows with the walker
count, since each step is then fewer, larger density calls), started from N(0, I),
``vectorize=True`` with the same numpy density (its documented setting for a density
that takes a batch), as many log-density evaluations as our vectorised runs, the first
10 % of the steps discarded; walkers are taken as chains for ArviZ. Its time is that of
``run_mcmc``.

Measured per sampler in each of ``--repeats`` runs (3; the medians and the ranges over
them are reported): minimum over parameters of ArviZ bulk ESS, wall time (for ours, of
``samplers.run``, warm-up and InferenceData included), ESS per second and per
log-density evaluation, and the error of the posterior mean of x1 in units of its MCSE
(a check, not a timing); the ratios to emcee are paired by repeat (ours and emcee's
``r``-th runs, taken a few seconds apart). Single-threaded (``OMP_NUM_THREADS=1`` and
friends, set before numpy is imported unless already set) and pinned to one core
(``os.sched_setaffinity``, ``--core``, default the last); ``os.getloadavg()``, ``uptime``
and the commit are recorded (the machine may be shared; compare ratios within a run).

Usage::

    pip install -e '.[bench]'
    python benchmarks/bench_samplers.py [--repeats 3] [--quick]

Writes ``benchmarks/results/bench_samplers.json``.
"""

from __future__ import annotations

import os
import sys

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime as _dt  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from scipy import differentiate, optimize  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import samplers  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)
    import arviz as az  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "bench_samplers.json"

NORMAL_MEAN = np.array([1.0, -2.0])
NORMAL_COV = np.array([[1.0, 2.4], [2.4, 9.0]])
_P = np.linalg.inv(NORMAL_COV)


def normal(x: np.ndarray) -> np.ndarray:
    d0, d1 = x[..., 0] - NORMAL_MEAN[0], x[..., 1] - NORMAL_MEAN[1]
    return -0.5 * (_P[0, 0] * d0 * d0 + 2.0 * _P[0, 1] * d0 * d1 + _P[1, 1] * d1 * d1)


def banana(x: np.ndarray) -> np.ndarray:
    x0, x1 = x[..., 0], x[..., 1]
    r = x1 - (x0 * x0 - 1.0)
    return -0.5 * x0 * x0 - 0.5 * r * r


TARGETS = {"normal": normal, "banana": banana}
EXACT_MEAN_X1 = {"normal": NORMAL_MEAN[1], "banana": 0.0}  # for the check only
VECTOR = dict(chains=256, warmup=500, draws=2000)
PER_CHAIN = dict(chains=4, warmup=1000, draws=5000)
WALKERS = VECTOR["chains"]  # matched to our vectorised chains
QUICK = dict(
    vector=dict(chains=32, warmup=200, draws=300), per_chain=dict(chains=4, warmup=200, draws=500)
)


def laplace_fit(logp) -> tuple[np.ndarray, np.ndarray]:
    """Mode (BFGS) and inverse negative Hessian (scipy.differentiate) of ``logp``."""
    res = optimize.minimize(lambda x: -float(logp(x)), np.zeros(2), method="BFGS")
    if not res.success:
        raise RuntimeError(f"mode search failed: {res.message}")
    # scipy.differentiate evaluates f at arrays of shape (2, ...): points on axis 0.
    h = differentiate.hessian(lambda x: -logp(np.moveaxis(x, 0, -1)), res.x).ddf
    h = 0.5 * (h + h.T)
    return res.x, np.linalg.inv(h)


def _summaries(draws: np.ndarray, target: str) -> dict:
    """Min bulk ESS and the x1-mean error in MCSE units for draws (chain, draw, 2)."""
    ess = [np.asarray(az.ess(draws[:, :, i], method="bulk")).item() for i in range(draws.shape[2])]
    x1 = draws[:, :, 1]
    z = (float(x1.mean()) - EXACT_MEAN_X1[target]) / np.asarray(az.mcse(x1, method="mean")).item()
    return {"ess_bulk_min": min(ess), "x1_mean_error_mcse": z}


def bench_ours(target: str, kernel_name: str, layout: dict, vectorized: bool, repeats: int) -> dict:
    logp = TARGETS[target]
    if kernel_name == "rwm":
        kernel = samplers.rwm.kernel()
        fit = None
    else:
        mode, cov = laplace_fit(logp)
        kernel = samplers.independence.kernel(mode, 1.5 * cov, df=5)
        fit = {"mode": mode.tolist(), "cov": cov.tolist()}
    if vectorized:
        density = logp
    else:

        def density(x):
            return float(logp(x))

    walls, rows = [], []
    for r in range(repeats):
        t0 = time.perf_counter()
        idata = samplers.run(
            density,
            np.zeros(2),
            kernel=kernel,
            chains=layout["chains"],
            draws=layout["draws"],
            warmup=layout["warmup"],
            rng=100 + r,
            progress=False,
            vectorized=vectorized,
        )
        walls.append(time.perf_counter() - t0)
        x = np.stack([idata.posterior["x0"].values, idata.posterior["x1"].values], axis=-1)
        rows.append(
            _summaries(x, target) | {"acceptance": float(idata.sample_stats["accepted"].mean())}
        )
    evals = layout["chains"] * (1 + layout["warmup"] + layout["draws"])
    out = _aggregate(walls, rows, evals) | {"vectorized": vectorized} | layout
    if fit is not None:
        out["proposal_fit"] = fit
    return out


def bench_emcee(target: str, evals: int, repeats: int, walkers: int) -> dict:
    try:
        import emcee
    except ImportError as exc:
        return {"skipped": f"emcee not installed ({exc}); pip install -e '.[bench]'"}
    steps = evals // walkers
    burn = steps // 10
    walls, rows = [], []
    for r in range(repeats):
        rng = np.random.default_rng(100 + r)
        p0 = rng.standard_normal((walkers, 2))
        sampler = emcee.EnsembleSampler(walkers, 2, TARGETS[target], vectorize=True)
        sampler._random = np.random.mtrand.RandomState(100 + r)
        t0 = time.perf_counter()
        sampler.run_mcmc(p0, steps, progress=False)
        walls.append(time.perf_counter() - t0)
        chain = np.swapaxes(sampler.get_chain(discard=burn), 0, 1)  # (walkers, draws, 2)
        rows.append(
            _summaries(chain, target) | {"acceptance": float(np.mean(sampler.acceptance_fraction))}
        )
    agg = _aggregate(walls, rows, walkers * steps)
    return agg | {"version": emcee.__version__, "walkers": walkers, "steps": steps, "burn": burn}


def _aggregate(walls: list[float], rows: list[dict], evals: int) -> dict:
    wall = statistics.median(walls)
    ess = statistics.median(r["ess_bulk_min"] for r in rows)
    return {
        "wall_s_median": wall,
        "wall_s_all": walls,
        "logdensity_evals": evals,
        "ess_bulk_min_median": ess,
        "ess_bulk_min_all": [r["ess_bulk_min"] for r in rows],
        "ess_per_s": ess / wall,
        "ess_per_s_all": [r["ess_bulk_min"] / w for r, w in zip(rows, walls, strict=True)],
        "ess_per_1000_evals": 1000 * ess / evals,
        "acceptance_median": statistics.median(r["acceptance"] for r in rows),
        "x1_mean_error_mcse": [r["x1_mean_error_mcse"] for r in rows],
    }


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _range(vals, fmt="{:.3g}") -> str:
    lo, hi = fmt.format(min(vals)), fmt.format(max(vals))
    return lo if lo == hi else f"{lo}-{hi}"


def table(d: dict) -> str:
    """Markdown table of a results JSON (medians, and ranges over the repeats)."""
    lines = [
        "| target | sampler | chains / walkers | min bulk ESS (median) | wall s (range) | "
        "ESS/s (range) | ESS per 1000 evals | acceptance | ESS/s ratio to emcee (range) | "
        "x1 mean error / MCSE |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in d["results"]:
        if "skipped" in r:
            lines.append(f"| {r['target']} | {r['sampler']} | - | - | - | - | - | - | - | "
                         f"{r['skipped']} |")  # fmt: skip
            continue
        ratio = r.get("ratio_ess_per_s_to_emcee_all")
        errs = ", ".join(f"{z:+.1f}" for z in r["x1_mean_error_mcse"])
        lines.append(
            f"| {r['target']} | {r['sampler']} | {r.get('chains') or r.get('walkers')} | "
            f"{r['ess_bulk_min_median']:.0f} | {_range(r['wall_s_all'])} | "
            f"{_range(r['ess_per_s_all'], '{:.0f}')} | {r['ess_per_1000_evals']:.1f} | "
            f"{r['acceptance_median']:.2f} | {'-' if not ratio else _range(ratio)} | {errs} |"
        )
    return "\n".join(lines) + "\n"


def _commit() -> str:
    """HEAD, with ``+dirty`` when the measured code differs from it."""
    try:
        git = ["git", "-C", str(ROOT)]
        sha = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True,
                             text=True, check=True).stdout.strip()  # fmt: skip
        dirty = subprocess.run([*git, "status", "--porcelain", "--", "samplers",
                                "benchmarks/bench_samplers.py"],
                               capture_output=True, text=True).stdout.strip()  # fmt: skip
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="small run, for a smoke test")
    parser.add_argument("--core", type=int, default=None, help="the core to pin to")
    args = parser.parse_args()
    core = max(os.sched_getaffinity(0)) if args.core is None else args.core
    os.sched_setaffinity(0, {core})  # this process and the threads it starts from here on
    vector = QUICK["vector"] if args.quick else VECTOR
    per_chain = QUICK["per_chain"] if args.quick else PER_CHAIN
    commit = _commit()  # of the code about to run
    load_start = os.getloadavg()

    results = []
    for target in TARGETS:
        rows = []
        for name in ("rwm", "independence"):
            for vectorized, layout in ((True, vector), (False, per_chain)):
                row = bench_ours(target, name, layout, vectorized, args.repeats)
                label = name if vectorized else f"{name} (per chain)"
                rows.append({"target": target, "sampler": label} | row)
        evals = vector["chains"] * (1 + vector["warmup"] + vector["draws"])
        em = bench_emcee(target, evals, args.repeats, vector["chains"])
        rows.append({"target": target, "sampler": "emcee"} | em)
        peer = rows[-1].get("ess_per_s")
        for r in rows[:-1]:
            if peer:
                r["ratio_ess_per_s_to_emcee"] = r["ess_per_s"] / peer
                r["ratio_ess_per_s_to_emcee_all"] = [
                    a / b for a, b in zip(r["ess_per_s_all"], em["ess_per_s_all"], strict=True)
                ]
                r["ratio_ess_per_eval_to_emcee"] = (
                    r["ess_per_1000_evals"] / rows[-1]["ess_per_1000_evals"]
                )
        results.extend(rows)

    emcee_rows = [r for r in results if r["sampler"] == "emcee"]
    out = {
        "benchmark": "bench_samplers",
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "command": "python benchmarks/bench_samplers.py"
        + (" --quick" if args.quick else "")
        + ("" if args.repeats == 3 else f" --repeats {args.repeats}"),
        "settings": {
            "vector": vector,
            "per_chain": per_chain,
            "walkers": vector["chains"],
            "repeats": args.repeats,
        },
        "peer": {
            "name": "emcee",
            "status": emcee_rows[0].get("skipped", "ok"),
            "version": emcee_rows[0].get("version"),
        },
        "machine": {
            "cpu": _cpu_model(),
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "threads": {v: os.environ.get(v) for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
            "loadavg_start": load_start,
            "loadavg_end": os.getloadavg(),
            "pinned_cpu": core,
            "uptime": subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip(),
        },
        "commit": commit,
        "results": results,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    tmp = RESULTS.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(out, indent=2) + "\n")
    tmp.replace(RESULTS)
    print(
        f"{'target':8} {'sampler':26} {'min ESS':>8} {'wall s':>7} {'ESS/s':>9} "
        f"{'ESS/1k evals':>12} {'accept':>6} {'x1 err/MCSE':>12}"
    )
    for r in results:
        if "skipped" in r:
            print(f"{r['target']:8} {r['sampler']:26} {r['skipped']}")
            continue
        errs = ",".join(f"{z:+.1f}" for z in r["x1_mean_error_mcse"])
        print(
            f"{r['target']:8} {r['sampler']:26} {r['ess_bulk_min_median']:8.0f} "
            f"{r['wall_s_median']:7.3f} {r['ess_per_s']:9.0f} "
            f"{r['ess_per_1000_evals']:12.1f} {r['acceptance_median']:6.2f} {errs:>12}"
        )
    print(f"load average {load_start} -> {os.getloadavg()}; wrote {RESULTS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
