"""Thesis section 7.3 (Fig. 7.6): battery-cell total capacity, coverage at scale.

Model (eq. 7.9): ``q = dz * theta``, true capacity ``theta = 10`` Ah, independent
Gaussian noise of variance ``sigma_q = sigma_z = 0.5`` on both measured quantities (the
thesis calls them "noise variances"). Every data set gets the thesis's initialisation,
one virtual correct measurement ``dz = 1, q = theta``, as an extra row; the normal prior
of the normal-prior posteriors is Tab. 6.1's ``N(5, 100)``; the exact B-TLS posterior
has the uniform Bingham prior.

Not stated in the thesis (its source, ref. [154], is not available here), so chosen
and stated: the true SOC differences ``dz`` are uniform on [-1, 1] (the whole range of
``(z(t2) - z(t1)) / 100``), and the numbers of rows ``N`` run over 10 ... 3000 (Fig. 7.6
plots the recursive estimates against the sample count). The noise on ``dz`` is then
large against its spread (variance 0.5 vs 1/3), the regime where least squares is
attenuated toward zero (plim ``theta * (1/3) / (1/3 + 1/2) = 4``).

What is measured: over independent repetitions at the fixed true ``theta``, the
frequentist coverage of central 50 / 90 / 95 % intervals of least squares, TLS with the
profile-likelihood curvature (the thesis's "TLS with Fisher information"), the Laplace
and VB fits of the normal-prior posterior and the exact B-TLS posterior (exact i.i.d.
draws), with binomial standard errors. Run::

    python -m papers.thesis.battery --output out/ [--quick] [--jobs 2]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from bingham_bayes.approx.sbc import (
    Approximation,
    CoverageResult,
    EIVModel,
    coverage,
    plot_coverage,
)
from bingham_bayes.distributions.normal import Normal

FIG = "7.6"
STEM = "fig7_6"
THETA = 10.0
NOISE_VAR = 0.5
DZ_RANGE = (-1.0, 1.0)
PRIOR_MEAN, PRIOR_VAR = 5.0, 100.0  # Tab. 6.1
PROBS = (0.5, 0.9, 0.95)
DRAWS = 1999  # (1 -+ p)(L + 1) / 2 integer for every p in PROBS: exact nominal coverage
FULL = {"ns": (10, 30, 100, 300, 1000, 3000), "reps": 1000}
QUICK = {"ns": (10, 100, 1000), "reps": 40}
SEED = 70_306


def approximations() -> dict[str, Approximation]:
    """The compared methods, each ``D -> approximate posterior``."""
    prior = Normal([PRIOR_MEAN], [[PRIOR_VAR]])
    return {
        "ls": Approximation("ls", NOISE_VAR),
        "tls": Approximation("tls", NOISE_VAR),
        "laplace": Approximation("laplace", NOISE_VAR, prior),
        "vb": Approximation("vb", NOISE_VAR, prior),
        "exact": Approximation("exact", NOISE_VAR),
    }


def model(n_rows: int) -> EIVModel:
    """Data model: ``N`` noisy rows ``[dz, q]`` plus the virtual row ``[1, theta]``."""
    return EIVModel(
        n_rows=n_rows, noise_var=NOISE_VAR, x_range=DZ_RANGE, virtual_rows=[[1.0, THETA]]
    )


def coverage_at(n_rows: int, *, reps: int, seed: int, n_jobs: int = 1) -> CoverageResult:
    """Coverage of every method at ``N = n_rows`` over ``reps`` repetitions."""
    return coverage(
        approximations(),
        model(n_rows),
        theta=[THETA],
        reps=reps,
        probs=PROBS,
        draws=DRAWS,
        rng=np.random.SeedSequence([seed, n_rows]),
        n_jobs=n_jobs,
        names=["theta"],
    )


def _one(args: tuple[int, int, int]) -> CoverageResult:
    n_rows, reps, seed = args
    return coverage_at(n_rows, reps=reps, seed=seed)


def figure(results: list[CoverageResult], path: Path) -> None:
    """Coverage of 95% intervals vs N; mean estimates +- the median 95% half-width."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    plot_coverage(results, prob=0.95, ax=a1)
    a1.set_title("battery capacity: coverage at theta = 10")
    ns = np.array([r.n_rows for r in results])
    k = PROBS.index(0.95)
    for i, name in enumerate(results[0].methods):
        est = np.array([r.estimates[name][:, 0].mean() for r in results])
        half = np.array([0.5 * np.median(r.widths[name][k, :, 0]) for r in results])
        x = ns * (1.0 + 0.04 * (i - 2))  # small offsets to separate the bars
        a2.errorbar(x, est, yerr=half, marker="o", capsize=3, label=name)
    a2.axhline(THETA, color="k", ls="--", lw=1, label="true capacity")
    a2.set_xscale("log")
    a2.set_xlabel("N (rows per data set)")
    a2.set_ylabel("mean estimate +- median 95% half-width [Ah]")
    a2.set_ylim(0.0, 2.5 * THETA)
    a2.legend(frameon=False, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def summary(results: list[CoverageResult], *, seconds: float, quick: bool) -> dict[str, Any]:
    """JSON record: the set-up, per-N results, and the thesis comparison rows."""
    big = results[-1]
    k = PROBS.index(0.95)
    rows = []
    for name, thesis in (
        ("ls", "biased, poor interval (Fig. 7.6)"),
        ("tls", "interval underestimated (TLS of ref. [154], Fisher information)"),
        ("laplace", "very similar to the optimal interval"),
        ("vb", "optimal interval, slightly biased MAP"),
        ("exact", "(not in the thesis)"),
    ):
        c = float(big.coverage(name)[k, 0])
        se = float(big.coverage_se(name)[k, 0])
        rows.append(
            {
                "quantity": f"{name}: coverage of 95% intervals at N = {big.n_rows}",
                "thesis": thesis,
                "ours": f"{c:.3f} +- {se:.3f}",
                "note": f"{big.reps} repetitions, binomial SE",
            }
        )
    return {
        "figure": FIG,
        "quick": quick,
        "setup": {
            "theta": THETA,
            "noise_var": NOISE_VAR,
            "dz_range": list(DZ_RANGE),
            "virtual_row": [1.0, THETA],
            "normal_prior": [PRIOR_MEAN, PRIOR_VAR],
            "probs": list(PROBS),
            "draws": DRAWS,
        },
        "results": [r.to_dict() for r in results],
        "comparison": rows,
        "seconds": seconds,
    }


def run(output_dir: Path, *, quick: bool, map_fn=None, n_jobs: int = 1, seed: int = SEED):
    """Compute, plot and return the record (the signature of ``papers.thesis`` figures).

    ``map_fn(fn, items)`` (the runner's parallel map) spreads the values of N; without
    it the repetitions of each N run on ``n_jobs`` processes.
    """
    cfg = QUICK if quick else FULL
    t0 = time.perf_counter()
    if map_fn is not None:
        results = map_fn(_one, [(n, cfg["reps"], seed) for n in cfg["ns"]])
    else:
        results = [coverage_at(n, reps=cfg["reps"], seed=seed, n_jobs=n_jobs) for n in cfg["ns"]]
    output_dir = Path(output_dir)
    output_dir.mkdir(parents=True, exist_ok=True)
    figure(results, output_dir / f"{STEM}.png")
    return summary(results, seconds=time.perf_counter() - t0, quick=quick)


FIGURES = {FIG: run}


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    return x


def main(argv: list[str] | None = None) -> int:
    """Command line: ``--output DIR [--quick] [--jobs N] [--seed S]``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output", required=True, type=Path, help="directory for PNG and JSON")
    ap.add_argument("--quick", action="store_true", help="few repetitions (a smoke run)")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--seed", type=int, default=SEED)
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error(f"--jobs must be >= 1; got {args.jobs}")
    record = run(args.output, quick=args.quick, n_jobs=args.jobs, seed=args.seed)
    (args.output / f"{STEM}.json").write_text(json.dumps(_jsonable(record), indent=2) + "\n")
    for r in record["comparison"]:
        print(f"{r['quantity']}: {r['ours']}  (thesis: {r['thesis']})")
    print(f"wrote {args.output / (STEM + '.png')} and {STEM}.json in {record['seconds']:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
