"""Wall time to 10,000 effective samples on the normal-prior TLS posterior: ours vs NUTS.

Target: ``bingham_bayes.NormalPriorTLSPosterior`` from N = 500 rows, m = 1 (theta = 1.8,
noise variance 0.5, prior N(5, 100)) and m = 4 (theta = [1, -0.5, 2, 0.3], noise variance
0.2, prior N(0, 10 I)); unnormalised log density ``post.log_kernel`` on R^m.

The figure: seconds to 10,000 bulk ESS (ArviZ, the minimum over the parameters), the
wall time of a run sized to reach it (draws from a pilot run's ESS per draw), scaled by
10,000 / ESS. Each sampler runs at several chain counts; the best one is the headline,
and every sampler also has a row at 4 chains. The whole process is pinned to one core
(``os.sched_setaffinity`` before PyTensor, numba or JAX start their threads: nutpie's
chain threads and XLA's pool share that core) and BLAS is single-threaded.

* ours, ``samplers.independence.sample``: Student-t (8 dof) proposal on the Laplace fit
  with 1.2 x its covariance (``PROPOSAL``); every proposal's log density in one batched
  call, then the accept / reject scan. Inside our clock:
  ``NormalPriorTLSPosterior.from_data`` on the raw data, ``laplace()``, the proposal and
  the sampler (nothing is cached before).
* nutpie (``nutpie.compile_pymc_model`` of the PyMC model, numba backend;
  ``nutpie.sample(cores=1)``, 500 tuning steps), compile time in its own column.
* numpyro NUTS (float64, ``chain_method="vectorized"``, 500 warm-up steps) on the same
  log density in ``jax.numpy``; its compile time is the first run minus an identical
  second run (the second is the one timed).
* PyMC NUTS (``pm.sample``, ``cores=1``, 1000 tuning steps); its compile column is the
  wall time of a first 10 + 10-draw call (compile included; ``pm.sample`` rebuilds part
  of its functions on every call, which stays inside its clock).

numpyro's second run is hardly faster than its first in this set-up (so its compile
column, first minus second, is small, and part of its compile may recur on each run);
it is far from the best peer either way.

The PyMC model: a ``pm.Flat`` parameter started at the Laplace mode (a start at 0 can
leave a chain in the posterior's negligible second mode) and a ``pm.Potential``; the
peers' starts are the Laplace mode, which they get for free (outside their clocks).
Exact samplers are reported apart: ``NormalPriorTLSPosterior.sample`` (m = 1, inverse
CDF on its exact quadrature; i.i.d., ESS = draws), timed from ``from_data`` on.

Each of ``--runs`` repetitions records the load average (``os.getloadavg``) at its start
and end. Writes ``benchmarks/results/bench_mcmc.json``; prints the table.

Usage::

    pip install -e '.[bench]'
    python benchmarks/bench_mcmc.py [--runs 1] [--quick] [--core N]
"""

from __future__ import annotations

import os
import sys

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault(
    "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
)

import argparse  # noqa: E402
import datetime as _dt  # noqa: E402
import json  # noqa: E402
import logging  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bingham_bayes import NormalPriorTLSPosterior  # noqa: E402
from samplers import independence  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)
    import arviz as az  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "bench_mcmc.json"
CORE: int | None = None
TARGET_ESS = 10_000
#: ours: Student-t on the Laplace fit; 1.5 x and 4 dof give ESS / draw 0.77 (m = 1),
#: 0.49 (m = 4), 1.2 x and 8 dof 0.86, 0.67 (64 chains x 400 draws, one seed)
PROPOSAL = dict(scale=1.2, df=8.0)
CHAINS = {"ours": (1, 4, 64), "nutpie": (1, 4), "numpyro": (4, 64), "pymc": (4,)}
TUNE = {"nutpie": 500, "numpyro": 500, "pymc": 1000}
QUICK = dict(target_ess=1000, chains={"ours": (4,), "nutpie": (4,), "numpyro": (4,), "pymc": (4,)})


def problem(m: int) -> dict:
    """The raw data and prior of the target (the posterior is built inside our clock)."""
    rng = np.random.default_rng(100 + m)
    N = 500
    if m == 1:
        s2, theta, mu_p, cov_p = 0.5, np.array([1.8]), np.array([5.0]), np.array([[100.0]])
    else:
        s2, theta = 0.2, np.array([1.0, -0.5, 2.0, 0.3])
        mu_p, cov_p = np.zeros(m), 10 * np.eye(m)
    X = rng.standard_normal((N, m))
    D = np.column_stack([X, X @ theta]) + np.sqrt(s2) * rng.standard_normal((N, m + 1))
    return dict(D=D, s2=s2, mu_p=mu_p, cov_p=cov_p, m=m)


def posterior(p: dict) -> NormalPriorTLSPosterior:
    return NormalPriorTLSPosterior.from_data(p["D"], p["s2"], p["mu_p"], p["cov_p"])


def _summaries(x: np.ndarray) -> dict:
    """Min bulk ESS over the parameters, posterior means and their MCSE; x (chain, draw, m)."""
    ess = [np.asarray(az.ess(x[:, :, i], method="bulk")).item() for i in range(x.shape[2])]
    mcse = [np.asarray(az.mcse(x[:, :, i], method="mean")).item() for i in range(x.shape[2])]
    return {"ess": min(ess), "mean": x.mean(axis=(0, 1)).tolist(), "mcse": mcse}


def _sized(run, chains: int, target: int) -> dict:
    """Pilot run, then a run sized to reach ``target`` ESS; the second is reported."""
    pilot = run(chains, max(200, target // (2 * chains)))
    per_draw = pilot["ess"] / (pilot["chains"] * pilot["draws"])
    draws = math.ceil(1.15 * target / max(per_draw, 1e-3) / chains)
    out = run(chains, draws)
    out["seconds_to_target"] = out["seconds"] * target / out["ess"]
    out["reached_target"] = out["ess"] >= target
    return out


# ---------------------------------------------------------------------------- ours
def ours(p: dict, chains: int, draws: int, seed: int = 0) -> dict:
    t0 = time.perf_counter()
    post = posterior(p)
    lap = post.laplace()
    q = independence.proposal(lap.mean, PROPOSAL["scale"] * lap.cov, df=PROPOSAL["df"])
    res = independence.sample(post.log_kernel, q, chains=chains, draws=draws, warmup=20, rng=seed)
    wall = time.perf_counter() - t0
    s = _summaries(res.draws)
    return s | dict(sampler="ours: independence.sample", chains=chains, draws=draws,
                    seconds=wall, compile_s=0.0, acceptance=res.acceptance_rate)  # fmt: skip


def _ours_runner(p: dict, start: np.ndarray):
    del start  # ours start at draws of the proposal

    def run(chains: int, draws: int) -> dict:
        return ours(p, chains, draws)

    return run


# --------------------------------------------------------------------------- peers
def _pymc_model(p: dict, start: np.ndarray):
    import pymc as pm
    import pytensor.tensor as pt

    post = posterior(p)
    Om, mu_p, P = post.Omega, post.prior.mean, post.prior.precision
    with pm.Model() as model:
        th = pm.Flat("theta", shape=p["m"], initval=start)
        t = pt.concatenate([th, -pt.ones(1)])
        r = th - mu_p
        pm.Potential("lp", pt.dot(t, pt.dot(Om, t)) / pt.dot(t, t) - 0.5 * pt.dot(r, pt.dot(P, r)))
    return model


def nutpie_runner(p: dict, start: np.ndarray):
    import nutpie

    t0 = time.perf_counter()
    compiled = nutpie.compile_pymc_model(_pymc_model(p, start))
    compile_s = time.perf_counter() - t0
    seed = iter(range(1000, 2000))

    def run(chains: int, draws: int) -> dict:
        t0 = time.perf_counter()
        idata = nutpie.sample(compiled, draws=draws, tune=TUNE["nutpie"], chains=chains,
                              cores=1, seed=next(seed), progress_bar=False)  # fmt: skip
        wall = time.perf_counter() - t0
        s = _summaries(np.asarray(idata.posterior["theta"].values))
        return s | dict(sampler=f"nutpie {nutpie.__version__}", chains=chains, draws=draws,
                        tune=TUNE["nutpie"], seconds=wall, compile_s=compile_s)  # fmt: skip

    return run


def numpyro_runner(p: dict, start: np.ndarray):
    import jax

    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_platforms", "cpu")
    import jax.numpy as jnp
    import numpyro
    from numpyro.infer import MCMC, NUTS

    post = posterior(p)
    Om, mu_p, P = (jnp.asarray(a) for a in (post.Omega, post.prior.mean, post.prior.precision))

    def potential(th):
        t = jnp.concatenate([th, -jnp.ones(1)])
        r = th - mu_p
        return -(t @ Om @ t / (t @ t) - 0.5 * r @ P @ r)

    seed = iter(range(2000, 3000))

    def run(chains: int, draws: int) -> dict:
        mcmc = MCMC(NUTS(potential_fn=potential), num_warmup=TUNE["numpyro"],
                    num_samples=draws, num_chains=chains, chain_method="vectorized",
                    progress_bar=False)  # fmt: skip
        init = jnp.tile(jnp.asarray(start), (chains, 1))
        times = []
        for _ in range(2):  # the first compiles; the second, identical, is timed
            t0 = time.perf_counter()
            mcmc.run(jax.random.PRNGKey(next(seed)), init_params=init)
            x = np.asarray(mcmc.get_samples(group_by_chain=True))
            times.append(time.perf_counter() - t0)
        s = _summaries(x)
        return s | dict(sampler=f"numpyro {numpyro.__version__} NUTS (vectorized)",
                        chains=chains, draws=draws, tune=TUNE["numpyro"], seconds=times[1],
                        compile_s=times[0] - times[1])  # fmt: skip

    return run


def pymc_runner(p: dict, start: np.ndarray):
    import pymc as pm

    logging.getLogger("pymc").setLevel(logging.ERROR)
    model = _pymc_model(p, start)
    seed = iter(range(3000, 4000))

    def sample(chains, tune, draws):
        return pm.sample(draws=draws, tune=tune, chains=chains, cores=1,
                         random_seed=next(seed), progressbar=False,
                         compute_convergence_checks=False, model=model)  # fmt: skip

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        sample(1, 10, 10)  # compiles the model's functions (an upper bound: 20 draws too)
        compile_s = time.perf_counter() - t0

    def run(chains: int, draws: int) -> dict:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            idata = sample(chains, TUNE["pymc"], draws)
            wall = time.perf_counter() - t0
        s = _summaries(np.asarray(idata.posterior["theta"].values))
        return s | dict(sampler=f"PyMC {pm.__version__} NUTS", chains=chains, draws=draws,
                        tune=TUNE["pymc"], seconds=wall, compile_s=compile_s)  # fmt: skip

    return run


def exact_m1(p: dict, n: int) -> dict:
    """The exact inverse-CDF sampler of the m = 1 posterior, from ``from_data`` on."""
    t0 = time.perf_counter()
    x = posterior(p).sample((n,), rng=1)
    wall = time.perf_counter() - t0
    per = n // 4
    s = _summaries(np.asarray(x)[: 4 * per].reshape(4, per, 1))
    return dict(sampler="exact: NormalPriorTLSPosterior.sample (inverse CDF on the quadrature)",
                exact=True, m=1, draws=n, seconds=wall, ess=float(n),
                seconds_to_target=wall * TARGET_ESS / n, arviz_ess_check=s["ess"],
                mean=s["mean"], mcse=s["mcse"])  # fmt: skip


def _max_z(a: dict, b: dict) -> float:
    """Largest |mean difference| over the parameters in units of the combined MCSE."""
    pairs = zip(a["mean"], b["mean"], a["mcse"], b["mcse"], strict=True)
    return max(abs(x - y) / math.hypot(sa, sb) for x, y, sa, sb in pairs)


def one_run(quick: bool) -> dict:
    target = QUICK["target_ess"] if quick else TARGET_ESS
    chains = QUICK["chains"] if quick else CHAINS
    load_start = os.getloadavg()
    problems = []
    for m in (1, 4):
        p = problem(m)
        start = posterior(p).laplace().mean  # the peers' start, outside their clocks
        rows = []
        makers = {"ours": _ours_runner, "nutpie": nutpie_runner,
                  "numpyro": numpyro_runner, "pymc": pymc_runner}  # fmt: skip
        for name, make in makers.items():
            try:
                run = make(p, start)
            except ImportError as exc:
                rows.append(dict(sampler=name, skipped=f"not installed ({exc})"))
                continue
            for c in chains[name]:
                r = _sized(run, c, target) | {"family": name}
                rows.append(r)
                print(f"  m={m} {r['sampler']:40s} chains={c:3d} ESS {r['ess']:8.0f} "
                      f"{r['seconds']:7.3f} s -> {r['seconds_to_target']:7.3f} s to {target} "
                      f"(compile {r['compile_s']:.1f} s)", flush=True)  # fmt: skip
        ref = next((r for r in rows if r.get("family") == "nutpie" and r["chains"] == 4), None)
        for r in rows:
            if ref is not None and "mean" in r and r is not ref:
                r["mean_vs_nutpie_max_z"] = _max_z(r, ref)
        entry = dict(m=m, rows=rows)
        if m == 1:
            entry["exact"] = exact_m1(p, 20 * target)
        problems.append(entry)
    return dict(loadavg_start=load_start, loadavg_end=os.getloadavg(), problems=problems)


def summarise(runs: list[dict]) -> dict:
    """Per m and run: best configuration of each family; our ratios to the best peer."""
    out = {}
    for i, m in enumerate((1, 4)):
        per_run = []
        for run in runs:
            rows = [r for r in run["problems"][i]["rows"] if "seconds_to_target" in r]
            best = {}
            for r in rows:
                f = r["family"]
                if f not in best or r["seconds_to_target"] < best[f]["seconds_to_target"]:
                    best[f] = r
            at4 = {r["family"]: r for r in rows if r["chains"] == 4}
            peers = [f for f in best if f != "ours"]
            if "ours" not in best or not peers:
                continue
            bp = min(peers, key=lambda f: best[f]["seconds_to_target"])
            bp4 = min(peers, key=lambda f: at4[f]["seconds_to_target"])
            per_run.append(dict(
                best={f: dict(chains=r["chains"], seconds_to_target=r["seconds_to_target"])
                      for f, r in best.items()},
                best_peer=f"{bp} ({best[bp]['chains']} chains)",
                ratio_best=best[bp]["seconds_to_target"] / best["ours"]["seconds_to_target"],
                best_peer_at_4=bp4,
                ratio_at_4=at4[bp4]["seconds_to_target"] / at4["ours"]["seconds_to_target"],
            ))  # fmt: skip
        out[f"m{m}"] = dict(
            runs=per_run,
            ratio_best=[r["ratio_best"] for r in per_run],
            ratio_at_4=[r["ratio_at_4"] for r in per_run],
            goal_10x_best_met=bool(per_run) and all(r["ratio_best"] >= 10 for r in per_run),
            goal_at_4_met=bool(per_run) and all(r["ratio_at_4"] >= 1 for r in per_run),
        )
    return out


def table(data: dict) -> str:
    """The markdown table of a results JSON (also used by the README generator)."""
    tgt = data["settings"]["target_ess"]
    lines = [
        f"| run | load | m | sampler | chains | draws/chain | min bulk ESS | wall s | "
        f"s to {tgt} ESS | compile s (apart) | mean vs nutpie (max z) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for k, run in enumerate(data["runs"], 1):
        load = f"{run['loadavg_start'][0]:.1f}-{run['loadavg_end'][0]:.1f}"
        for prob in run["problems"]:
            for r in prob["rows"]:
                if "skipped" in r:
                    lines.append(f"| {k} | {load} | {prob['m']} | {r['sampler']} | - | - | - | - "
                                 f"| {r['skipped']} | - | - |")  # fmt: skip
                    continue
                z = r.get("mean_vs_nutpie_max_z")
                lines.append(
                    f"| {k} | {load} | {prob['m']} | {r['sampler']} | {r['chains']} | "
                    f"{r['draws']} | {r['ess']:.0f} | {r['seconds']:.3f} | "
                    f"{r['seconds_to_target']:.3f} | {r['compile_s']:.1f} | "
                    f"{'-' if z is None else f'{z:.1f}'} |"
                )
            e = prob.get("exact")
            if e:
                lines.append(
                    f"| {k} | {load} | {prob['m']} | {e['sampler']} (exact, i.i.d.: ESS = "
                    f"draws; ArviZ {e['arviz_ess_check']:.0f}) | - | {e['draws']} | "
                    f"{e['ess']:.0f} | {e['seconds']:.3f} | {e['seconds_to_target']:.3f} | 0 | - |"
                )
    s = data["summary"]
    lines.append("")
    for m in (1, 4):
        sm = s.get(f"m{m}", {})
        for k, r in enumerate(sm.get("runs", []), 1):
            best = ", ".join(f"{f} {b['chains']} chains {b['seconds_to_target']:.3f} s"
                             for f, b in r["best"].items())  # fmt: skip
            lines.append(
                f"- run {k}, m = {m}: best configurations: {best}. Ours vs the best peer, "
                f"{r['best_peer']}: {r['ratio_best']:.1f}x faster to {tgt} ESS; at 4 chains "
                f"vs {r['best_peer_at_4']}: {r['ratio_at_4']:.1f}x."
            )
    return "\n".join(lines)


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _versions() -> dict:
    out = {}
    for mod in ("pymc", "nutpie", "numpyro", "jax", "arviz", "numpy"):
        try:
            out[mod] = __import__(mod).__version__
        except ImportError:
            out[mod] = None
    return out


def _commit() -> str:
    try:
        sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, check=True).stdout.strip()  # fmt: skip
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--",
                                "bingham_bayes", "samplers", "benchmarks/bench_mcmc.py"],
                               capture_output=True, text=True).stdout.strip()  # fmt: skip
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main() -> None:
    global CORE
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1, help="repetitions of the whole benchmark")
    ap.add_argument("--quick", action="store_true", help="small run, for a smoke test")
    ap.add_argument("--core", type=int, default=None, help="the core to pin to (default: last)")
    args = ap.parse_args()
    # one core for this process and every thread it starts from here on (nutpie's chain
    # threads, XLA's and numba's pools); BLAS was made single-threaded above
    CORE = max(os.sched_getaffinity(0)) if args.core is None else args.core
    os.sched_setaffinity(0, {CORE})
    commit = _commit()  # of the code about to run
    runs = []
    for k in range(args.runs):
        print(f"run {k + 1} of {args.runs} (pinned to core {CORE})", flush=True)
        runs.append(one_run(args.quick))
    meta = dict(
        date=_dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        commit=commit,
        machine=f"{_cpu_model()}, {os.cpu_count()} cores (shared), pinned to core {CORE}",
        python=sys.version.split()[0],
        versions=_versions(),
        threads={v: os.environ.get(v) for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
        uptime=subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip(),
        command="python benchmarks/bench_mcmc.py" + (" --quick" if args.quick else "")
        + ("" if args.runs == 1 else f" --runs {args.runs}"),
        quick=args.quick,
    )
    settings = dict(target_ess=QUICK["target_ess"] if args.quick else TARGET_ESS,
                    chains=QUICK["chains"] if args.quick else CHAINS, tune=TUNE,
                    proposal=PROPOSAL)  # fmt: skip
    data = dict(meta=meta, settings=settings, runs=runs)
    data["summary"] = summarise(runs)
    out = OUT.with_name("bench_mcmc.quick.json") if args.quick else OUT  # a smoke test
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    tmp.replace(out)
    print(table(data))


if __name__ == "__main__":
    main()
