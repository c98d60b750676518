"""Effective samples per second of the samplers kernels, against emcee as a peer.

Targets (both 2-D, with known answers):

- ``normal``: correlated normal, sd 1 and 3, correlation 0.8;
- ``banana``: x0 ~ N(0, 1), x1 | x0 ~ N(x0^2 - 1, 1).

Samplers, each given the same budget of log-density evaluations per repeat
(``chains * (warmup + draws)``):

- ``rwm``: :mod:`samplers.rwm`, Haario-adaptive during warm-up;
- ``independence``: :mod:`samplers.independence`, Student-t (df = 5) proposal with the
  target's exact mean and 1.5x its covariance (what a Laplace fit gives on the normal;
  on the banana, the banana's exact mean and covariance);
- ``emcee``: emcee's affine-invariant ensemble sampler (stretch move), ``2 * chains``
  walkers, the same log density as a Python callable, the first ``warmup / 2`` steps
  discarded. Run in a separate interpreter (its own venv) so the project's environment
  is not touched; its time is measured inside that interpreter around ``run_mcmc``.

Measured per sampler: minimum over parameters of ArviZ bulk ESS (walkers taken as
chains for emcee), wall time (median of ``--repeats``), ESS per second, and the error
of the posterior mean of x1 in units of its MCSE (a sanity check, not a timing).

Usage::

    python -m venv /tmp/peer && /tmp/peer/bin/pip install emcee numpy
    SAMPLERS_PEER_PYTHON=/tmp/peer/bin/python \\
        .venv/bin/python benchmarks/bench_samplers.py [--repeats 3] [--quick]

Without a peer interpreter (``SAMPLERS_PEER_PYTHON`` unset, or one without emcee) the
emcee rows are left out and the JSON says why. Writes
``benchmarks/results/bench_samplers.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import samplers  # noqa: E402

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)
    import arviz as az  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results" / "bench_samplers.json"

# --- targets: the same source is executed here and in the peer interpreter ----------
TARGETS_SRC = """
import numpy as np
NORMAL_MEAN = np.array([1.0, -2.0])
NORMAL_COV = np.array([[1.0, 2.4], [2.4, 9.0]])
_P = np.linalg.inv(NORMAL_COV)

def normal(x):
    d = x - NORMAL_MEAN
    return -0.5 * float(d @ _P @ d)

def banana(x):
    x0, x1 = x[0], x[1]
    return -0.5 * x0 * x0 - 0.5 * (x1 - (x0 * x0 - 1.0)) ** 2

TARGETS = {"normal": normal, "banana": banana}
"""
_ns: dict = {}
exec(TARGETS_SRC, _ns)  # noqa: S102 - our own constant source
TARGETS = _ns["TARGETS"]
EXACT = {  # exact mean and covariance
    "normal": (_ns["NORMAL_MEAN"], _ns["NORMAL_COV"]),
    "banana": (np.zeros(2), np.diag([1.0, 3.0])),
}

PEER_SRC = (
    TARGETS_SRC
    + """
import json, sys, time
import emcee
name, walkers, steps, burn, seed, out = sys.argv[1:7]
walkers, steps, burn, seed = int(walkers), int(steps), int(burn), int(seed)
rng = np.random.default_rng(seed)
p0 = rng.standard_normal((walkers, 2))
sampler = emcee.EnsembleSampler(walkers, 2, TARGETS[name])
sampler._random = np.random.mtrand.RandomState(seed)
t0 = time.perf_counter()
sampler.run_mcmc(p0, steps, progress=False)
wall = time.perf_counter() - t0
chain = sampler.get_chain(discard=burn)  # (steps - burn, walkers, 2)
np.save(out, np.swapaxes(chain, 0, 1))
print(json.dumps({"wall_s": wall, "emcee": emcee.__version__,
                  "acceptance": float(np.mean(sampler.acceptance_fraction))}))
"""
)


def _summaries(draws: np.ndarray, target: str) -> dict:
    """Min bulk ESS and the x1-mean error in MCSE units for draws (chain, draw, 2)."""
    ess = [np.asarray(az.ess(draws[:, :, i], method="bulk")).item() for i in range(draws.shape[2])]
    mean = EXACT[target][0]
    x1 = draws[:, :, 1]
    z = (float(x1.mean()) - mean[1]) / np.asarray(az.mcse(x1, method="mean")).item()
    return {"ess_bulk_min": min(ess), "x1_mean_error_mcse": z}


def bench_ours(
    target: str, kernel_name: str, chains: int, draws: int, warmup: int, repeats: int
) -> dict:
    logp = TARGETS[target]
    mean, cov = EXACT[target]
    if kernel_name == "rwm":
        kernel = samplers.rwm.kernel()
    else:
        kernel = samplers.independence.kernel(mean, 1.5 * cov, df=5)
    walls, rows = [], []
    for r in range(repeats):
        t0 = time.perf_counter()
        idata = samplers.run(
            logp,
            np.zeros(2),
            kernel=kernel,
            chains=chains,
            draws=draws,
            warmup=warmup,
            rng=100 + r,
            progress=False,
        )
        walls.append(time.perf_counter() - t0)
        x = np.stack([idata.posterior["x0"].values, idata.posterior["x1"].values], axis=-1)
        rows.append(
            _summaries(x, target) | {"acceptance": float(idata.sample_stats["accepted"].mean())}
        )
    return _aggregate(walls, rows, chains * (warmup + draws))


def bench_emcee(target: str, peer: str, chains: int, draws: int, warmup: int, repeats: int) -> dict:
    walkers = 2 * chains
    budget = chains * (warmup + draws)
    steps = budget // walkers
    burn = warmup // 2
    walls, rows, version = [], [], None
    with tempfile.TemporaryDirectory() as tmp:
        script = Path(tmp) / "peer.py"
        script.write_text(PEER_SRC)
        for r in range(repeats):
            out = Path(tmp) / f"chain{r}.npy"
            res = subprocess.run(
                [
                    peer,
                    str(script),
                    target,
                    str(walkers),
                    str(steps),
                    str(burn),
                    str(100 + r),
                    str(out),
                ],
                capture_output=True,
                text=True,
                check=True,
            )
            info = json.loads(res.stdout.strip().splitlines()[-1])
            version = info["emcee"]
            walls.append(info["wall_s"])
            rows.append(_summaries(np.load(out), target) | {"acceptance": info["acceptance"]})
    agg = _aggregate(walls, rows, walkers * steps)
    agg["version"] = version
    agg["walkers"] = walkers
    return agg


def _aggregate(walls: list[float], rows: list[dict], evals: int) -> dict:
    wall = statistics.median(walls)
    ess = statistics.median(r["ess_bulk_min"] for r in rows)
    return {
        "wall_s_median": wall,
        "wall_s_all": walls,
        "logdensity_evals": evals,
        "ess_bulk_min_median": ess,
        "ess_per_s": ess / wall,
        "ess_per_1000_evals": 1000 * ess / evals,
        "acceptance_median": statistics.median(r["acceptance"] for r in rows),
        "x1_mean_error_mcse": [r["x1_mean_error_mcse"] for r in rows],
    }


def _peer_python() -> tuple[str | None, str]:
    peer = os.environ.get("SAMPLERS_PEER_PYTHON")
    if not peer:
        return None, "SAMPLERS_PEER_PYTHON not set"
    check = subprocess.run([peer, "-c", "import emcee"], capture_output=True, text=True)
    if check.returncode != 0:
        return None, f"{peer} cannot import emcee"
    return peer, "ok"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="small run, for a smoke test")
    args = parser.parse_args()
    chains, draws, warmup = (4, 500, 200) if args.quick else (4, 5000, 1000)
    peer, peer_status = _peer_python()

    results = []
    for target in TARGETS:
        for name in ("rwm", "independence"):
            row = bench_ours(target, name, chains, draws, warmup, args.repeats)
            results.append({"target": target, "sampler": name} | row)
        if peer is not None:
            row = bench_emcee(target, peer, chains, draws, warmup, args.repeats)
            results.append({"target": target, "sampler": "emcee"} | row)

    out = {
        "benchmark": "bench_samplers",
        "settings": {"chains": chains, "draws": draws, "warmup": warmup, "repeats": args.repeats},
        "peer": {"name": "emcee", "status": peer_status},
        "machine": {
            "python": platform.python_version(),
            "processor": platform.machine(),
            "cpus": os.cpu_count(),
            "numpy": np.__version__,
        },
        "results": results,
    }
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=2) + "\n")
    print(
        f"{'target':8} {'sampler':13} {'min ESS':>8} {'wall s':>7} {'ESS/s':>8} "
        f"{'ESS/1k evals':>12} {'accept':>6}"
    )
    for r in results:
        print(
            f"{r['target']:8} {r['sampler']:13} {r['ess_bulk_min_median']:8.0f} "
            f"{r['wall_s_median']:7.3f} {r['ess_per_s']:8.0f} "
            f"{r['ess_per_1000_evals']:12.1f} {r['acceptance_median']:6.2f}"
        )
    print(f"peer: {peer_status}; wrote {RESULTS.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
