"""Frequentist coverage of the DEFAULT 95% interval of each posterior, and of its named methods.

``interval(0.95)`` (the default) and ``interval(0.95, method=...)`` of
``BGTLSPosterior``, ``BTLSPosterior`` and ``NormalPriorTLSPosterior`` on the same data
sets, at low and high signal-to-noise. Per posterior, method and coefficient: the
coverage of the true value with its binomial SE, the median reported sd (half-width /
1.96) over the rms error of the interval's centre (1 when the sd is right), and the
median of |centre - truth| / sd (0.674 when calibrated and Gaussian). The default is
named per posterior (``default``); where the default's EIV covariance does not exist it
falls back (``EIVFallbackWarning``) and the fallbacks are counted.

Scenarios (noise: the known measurement noise, given to the posteriors as ``Sigma``):

* ``m1-*``, one slope theta = 1.8 through the origin (``bingham_bayes.approx.sbc.EIVModel``),
  300 data sets: true regressors drawn independently of theta (the thesis's set-ups:
  x ~ N(0, 1), sigma^2 = 0.5, N = 20, reliability 2/3; x ~ N(0, 1), sigma^2 = 1,
  N = 500, reliability 1/2; x ~ N(0, 10), sigma^2 = 0.1, N = 200, reliability 0.99),
  and isotropic true rows (tau^2 / sigma^2 = 1, N = 20; 10, N = 200), for which the
  B-TLS likelihood with the inflated variance ``EIVModel.likelihood_noise_var`` is the
  exact marginal likelihood and the posteriors are given that variance (the B-TLS
  posterior is then the exact Bayesian answer: a check of the exact methods, and a case
  where the EIV term, which takes ``Sigma`` for the measurement noise, is not needed).
  Posteriors: ``BTLSPosterior`` (uniform prior), ``NormalPriorTLSPosterior`` and
  ``BGTLSPosterior`` (Sigma = s^2 I) with the weak prior N(5, 100), and the flat
  ``BGTLSPosterior``.
* ``bgtls-*`` (the acceptance setting): two correlated true regressors (sd 1,
  correlation 0.5), ``y = 1.5 x1 - 0.7 x2 + 0.5``, the same noise sd on x1, x2 and y
  (reliability 1/2: sd 1; 0.9: sd 1/3), an error-free intercept column, N = 500, 400
  data sets; ``BGTLSPosterior`` flat, and with the weak prior N(0, 10^2 I).
* ``btls-*``: the same regressors, ``y = 1.5 x1 - 0.7 x2``, ``Sigma = s^2 I``, N = 500,
  400 data sets; ``BTLSPosterior`` (uniform prior) and ``NormalPriorTLSPosterior``
  (N(0, 10^2 I)).
* ``fallback-*`` (simulation-based form, where the EIV covariance sometimes does not
  exist): reliability 0.3, N = 50, theta drawn for every data set from the proper prior
  N(theta_0, 0.5^2 I) the posteriors are built with (theta_0 the truth above), 400
  data sets; B-GTLS with intercept and normal-prior B-TLS. The coverage there is
  averaged over that (correct) prior.

Costly methods run on the first data sets only (``n`` in the table). The sampling
methods (``sample``, ``mcmc``) estimate the same quantiles as the exact quadrature.

Usage::

    python benchmarks/bench_interval_coverage.py                  # ~6 min on 2 shared cores
    python benchmarks/bench_interval_coverage.py --quick          # smoke test
    python benchmarks/bench_interval_coverage.py --write-readme   # and the README table
    python benchmarks/bench_interval_coverage.py --table FILE     # print the table of a JSON

Writes ``benchmarks/results/bench_interval_coverage.json``.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from bingham_bayes import (  # noqa: E402
    BGTLSPosterior,
    BTLSPosterior,
    EIVFallbackWarning,
    Normal,
    NormalPriorTLSPosterior,
)
from bingham_bayes.approx.sbc import EIVModel  # noqa: E402

OUT = HERE / "results" / "bench_interval_coverage.json"
SEED = 12345
Z95 = 1.959963984540054
CONFIDENCE = 0.95
THETA1 = np.array([1.8])
THETA3 = np.array([1.5, -0.7, 0.5])
THETA2 = np.array([1.5, -0.7])
X_COV = np.array([[1.0, 0.5], [0.5, 1.0]])
PRIOR1 = Normal([5.0], [[100.0]])

M1 = {
    "m1-thesis-low": ("x ~ N(0, 1), sigma2 = 0.5, N = 20 (reliability 2/3)",
                      dict(noise_var=0.5, x_cov=[[1.0]], n_rows=20)),
    "m1-rel0.5": ("x ~ N(0, 1), sigma2 = 1, N = 500 (reliability 1/2)",
                  dict(noise_var=1.0, x_cov=[[1.0]], n_rows=500)),
    "m1-thesis-high": ("x ~ N(0, 10), sigma2 = 0.1, N = 200 (reliability 0.99)",
                       dict(noise_var=0.1, x_cov=[[10.0]], n_rows=200)),
    "m1-isotropic-low": ("isotropic rows, tau2/sigma2 = 1, N = 20 (B-TLS likelihood exact)",
                         dict(noise_var=0.5, signal_var=0.5, n_rows=20)),
    "m1-isotropic-high": ("isotropic rows, tau2/sigma2 = 10, N = 200 (B-TLS likelihood exact)",
                          dict(noise_var=0.1, signal_var=1.0, n_rows=200)),
}  # fmt: skip


# ---------------------------------------------------------------------- data
def _two_regressors(n, sd, reps, rng, theta, intercept):
    """``reps`` data sets, rows ``[x1, x2, (1,) y]``, noise sd on x1, x2, y."""
    L = np.linalg.cholesky(X_COV)
    x = rng.standard_normal((reps, n, 2)) @ L.T
    cols = [x]
    if intercept:
        cols.append(np.ones((reps, n, 1)))
    X = np.concatenate(cols, axis=2)
    y = np.einsum("rnj,rj->rn", X, np.broadcast_to(theta, (reps, theta.size)))
    D = np.concatenate([X, y[..., None]], axis=2)
    E = sd * rng.standard_normal(D.shape)
    if intercept:
        E[..., 2] = 0.0
    return D + E


def _noise_sd(reliability):
    return float(np.sqrt((1.0 - reliability) / reliability))


def scenarios(quick: bool) -> list[dict]:
    """Every scenario: data sets, truths, posterior factories and methods."""
    r1, r3, cheap = (20, 24, 8) if quick else (300, 400, 100)
    out = []
    for key, (label, kw) in M1.items():
        model = EIVModel(**kw)
        s2 = model.likelihood_noise_var
        rng = np.random.default_rng([SEED, len(out)])
        Ds = [model.simulate(THETA1, rng=rng) for _ in range(r1)]
        out.append(dict(
            key=key, label=label, theta=np.broadcast_to(THETA1, (r1, 1)), data=Ds,
            prior="uniform / N(5, 100) / flat", names=["theta"],
            posteriors={
                "BTLSPosterior (uniform prior)": (
                    lambda D, s2=s2: BTLSPosterior.from_data(D, s2),
                    ["quadrature", "laplace"], {}),
                "NormalPriorTLSPosterior N(5, 100)": (
                    lambda D, s2=s2: NormalPriorTLSPosterior.from_data(D, s2, prior=PRIOR1),
                    ["quadrature", "laplace", "vb"], {}),
                "BGTLSPosterior s2 I, N(5, 100)": (
                    lambda D, s2=s2: BGTLSPosterior.from_data(D, s2 * np.eye(2), prior=PRIOR1),
                    ["quadrature", "laplace"], {}),
                "BGTLSPosterior s2 I, flat": (
                    lambda D, s2=s2: BGTLSPosterior.from_data(D, s2 * np.eye(2)),
                    ["laplace"], {}),
            },
        ))  # fmt: skip
    for rel in (0.5, 0.9):
        sd = _noise_sd(rel)
        rng = np.random.default_rng([SEED, 100, int(100 * rel)])
        Ds = _two_regressors(500, sd, r3, rng, THETA3, intercept=True)
        Sigma = np.diag([sd**2, sd**2, 0.0, sd**2])
        weak = Normal(np.zeros(3), 100.0 * np.eye(3))
        out.append(dict(
            key=f"bgtls-rel{rel}", label=f"B-GTLS, intercept, reliability {rel}, N = 500",
            theta=np.broadcast_to(THETA3, (r3, 3)), data=list(Ds), prior="flat / N(0, 10^2 I)",
            names=["x1", "x2", "intercept"],
            posteriors={
                "BGTLSPosterior, flat": (
                    lambda D, S=Sigma: BGTLSPosterior.from_data(D, S), ["laplace"], {}),
                "BGTLSPosterior, N(0, 10^2 I)": (
                    lambda D, S=Sigma, p=weak: BGTLSPosterior.from_data(D, S, prior=p),
                    ["laplace", "mcmc"], {"mcmc": cheap}),
            },
        ))  # fmt: skip
        rng = np.random.default_rng([SEED, 200, int(100 * rel)])
        Ds = _two_regressors(500, sd, r3, rng, THETA2, intercept=False)
        weak2 = Normal(np.zeros(2), 100.0 * np.eye(2))
        out.append(dict(
            key=f"btls-rel{rel}", label=f"B-TLS, Sigma = s^2 I, reliability {rel}, N = 500",
            theta=np.broadcast_to(THETA2, (r3, 2)), data=list(Ds), prior="uniform / N(0, 10^2 I)",
            names=["x1", "x2"],
            posteriors={
                "BTLSPosterior (uniform prior)": (
                    lambda D, s2=sd**2: BTLSPosterior.from_data(D, s2),
                    ["sample", "laplace"], {}),
                "NormalPriorTLSPosterior N(0, 10^2 I)": (
                    lambda D, s2=sd**2, p=weak2: NormalPriorTLSPosterior.from_data(D, s2, prior=p),
                    ["quadrature", "laplace", "vb"], {"quadrature": cheap, "vb": cheap}),
            },
        ))  # fmt: skip
    # simulation-based form at reliability 0.3, N = 50: theta from the (correct) prior
    sd = _noise_sd(0.3)
    for key, theta0, intercept in (
        ("fallback-bgtls", THETA3, True),
        ("fallback-btls", THETA2, False),
    ):
        rng = np.random.default_rng([SEED, 300, int(intercept)])
        m = theta0.size
        prior = Normal(theta0, 0.25 * np.eye(m))
        thetas = prior.sample((r3,), rng=rng)
        Ds = [_two_regressors(50, sd, 1, rng, th, intercept)[0] for th in thetas]
        if intercept:
            Sigma = np.diag([sd**2, sd**2, 0.0, sd**2])
            post = {
                "BGTLSPosterior, N(theta_0, 0.5^2 I)": (
                    lambda D, S=Sigma, p=prior: BGTLSPosterior.from_data(D, S, prior=p),
                    ["laplace"], {}),
            }  # fmt: skip
            names = ["x1", "x2", "intercept"]
        else:
            post = {
                "NormalPriorTLSPosterior N(theta_0, 0.5^2 I)": (
                    lambda D, s2=sd**2, p=prior: NormalPriorTLSPosterior.from_data(D, s2, prior=p),
                    ["laplace"], {}),
            }  # fmt: skip
            names = ["x1", "x2"]
        out.append(dict(
            key=key, label=f"{'B-GTLS' if intercept else 'B-TLS'}, reliability 0.3, N = 50, "
            "theta drawn from the prior (simulation-based form)", theta=thetas, data=Ds,
            prior="N(theta_0, 0.5^2 I), the truth drawn from it", names=names, posteriors=post,
        ))  # fmt: skip
    return out


# ---------------------------------------------------------------------- measurement
def _summary(lo, hi, theta, ms, failures, fallbacks=None, fallback_rows=None):
    ok = np.all(np.isfinite(lo), axis=1)
    lo, hi, th = lo[ok], hi[ok], theta[ok]
    n = int(ok.sum())
    centre, sd = 0.5 * (lo + hi), (hi - lo) / (2 * Z95)
    err = centre - th
    cov = ((lo <= th) & (th <= hi)).mean(axis=0)
    out = {
        "n": n,
        "failures": int(failures),
        "coverage": cov.tolist(),
        "coverage_se_at_nominal": float(np.sqrt(CONFIDENCE * (1 - CONFIDENCE) / max(n, 1))),
        "sd_over_rms_error": (np.median(sd, axis=0) / np.sqrt(np.mean(err**2, axis=0))).tolist(),
        "median_abs_err_over_sd": np.median(np.abs(err) / sd, axis=0).tolist(),
        "ms_per_interval": ms,
    }
    if fallbacks is not None:
        out["fallbacks"] = int(fallbacks)
        if fallback_rows is not None and fallback_rows.any():
            f = fallback_rows[ok]
            out["coverage_on_fallbacks"] = (
                ((lo[f] <= th[f]) & (th[f] <= hi[f])).mean(axis=0).tolist()
            )
    return out


def run_scenario(sc: dict) -> dict:
    reps = len(sc["data"])
    theta = np.asarray(sc["theta"], dtype=float)
    m = theta.shape[1]
    res = {}
    t_scenario = time.perf_counter()
    for label, (make, methods, limits) in sc["posteriors"].items():
        posts = [make(D) for D in sc["data"]]
        default = posts[0]._default_interval_method()
        rows = {}
        # the default, as a user calls it
        lo, hi = np.full((reps, m), np.nan), np.full((reps, m), np.nan)
        fell = np.zeros(reps, dtype=bool)
        fail = 0
        t0 = time.perf_counter()
        for r, post in enumerate(posts):
            with warnings.catch_warnings(record=True) as w:
                warnings.simplefilter("always", EIVFallbackWarning)
                try:
                    lo[r], hi[r] = post.interval(CONFIDENCE, rng=r)
                except ValueError:
                    fail += 1
            fell[r] = any(issubclass(x.category, EIVFallbackWarning) for x in w)
        ms = 1e3 * (time.perf_counter() - t0) / reps
        lo_d, hi_d = lo, hi
        rows[f"default ({default})"] = _summary(lo, hi, theta, ms, fail, fell.sum(), fell)
        for meth in (["eiv"] if default != "eiv" else []) + methods:
            n = min(reps, limits.get(meth, reps))
            lo, hi = np.full((n, m), np.nan), np.full((n, m), np.nan)
            fail = 0
            kw = {"sample": {"size": 20_000, "rng": 0}, "mcmc": {"size": 8000, "rng": 0}}
            t0 = time.perf_counter()
            for r in range(n):
                try:
                    lo[r], hi[r] = posts[r].interval(CONFIDENCE, method=meth, **kw.get(meth, {}))
                except ValueError:
                    fail += 1
            ms = 1e3 * (time.perf_counter() - t0) / max(n, 1)
            rows[meth] = _summary(lo, hi, theta[:n], ms, fail)
        if default == "eiv" and fell.any():
            # the named "eiv" (no fallback) has no interval where the default fell back
            keep = ~fell
            rows["eiv (where it exists)"] = _summary(
                lo_d[keep], hi_d[keep], theta[keep], float("nan"), int(fell.sum())
            )
        res[label] = {"default": default, "methods": rows}
    return {
        "key": sc["key"],
        "label": sc["label"],
        "prior": sc["prior"],
        "names": sc["names"],
        "reps": reps,
        "theta": theta[0].tolist() if sc["key"].split("-")[0] != "fallback" else "from the prior",
        "posteriors": res,
        "seconds": time.perf_counter() - t_scenario,
    }


def acceptance(results: list[dict]) -> dict:
    """The acceptance checks of the B-GTLS default (flat prior, 400 data sets)."""
    by = {r["key"]: r for r in results}
    out = {}
    for key, rule in (("bgtls-rel0.5", "in [0.92, 0.98]"), ("bgtls-rel0.9", "<= 0.98")):
        if key not in by:
            continue
        rows = by[key]["posteriors"]["BGTLSPosterior, flat"]["methods"]
        cov = next(v for k, v in rows.items() if k.startswith("default"))["coverage"]
        ok = all(0.92 <= c <= 0.98 for c in cov) if "in" in rule else all(c <= 0.98 for c in cov)
        out[f"{key} default coverage {rule}"] = bool(ok)
    return out


# ---------------------------------------------------------------------- output
def _f(v, d=3):
    return ", ".join(f"{x:.{d}f}" for x in v)


def _commit() -> str | None:
    from _stamp import commit  # benchmarks/_stamp.py (this folder is on the path when run)

    return commit()


def table(d: dict) -> str:
    """Markdown table of a result JSON."""
    lines = [
        "| scenario | posterior | method | n | coverage (SE at 0.95) | sd / rms error | "
        "median \\|err\\|/sd (0.674) | ms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for sc in d["scenarios"]:
        for post, block in sc["posteriors"].items():
            for meth, r in block["methods"].items():
                extra = ""
                if r.get("fallbacks"):
                    extra = f"; {r['fallbacks']} fallbacks"
                    if "coverage_on_fallbacks" in r:
                        extra += f" (covering {_f(r['coverage_on_fallbacks'], 2)})"
                if r["failures"]:
                    extra += f"; {r['failures']} failed"
                se = r["coverage_se_at_nominal"]
                lines.append(
                    f"| {sc['label']} [{', '.join(sc['names'])}] | {post} | {meth} | "
                    f"{r['n']}{extra} | "
                    f"{_f(r['coverage'])} ({se:.3f}) | {_f(r['sd_over_rms_error'], 2)} | "
                    f"{_f(r['median_abs_err_over_sd'])} | {r['ms_per_interval']:.3g} |"
                )
    m = d["meta"]
    lines.append("")
    lines.append(
        "Coefficients in the order given in brackets; n: data sets (costly methods on the "
        "first ones); ms: per interval (the default's includes the MAP). "
        f"Acceptance: {', '.join(f'{k}: {v}' for k, v in d['acceptance'].items())}. "
        f"{m['date_utc']}, {m['machine']}, load {m['loadavg_start'][0]:.1f}/"
        f"{m['loadavg_end'][0]:.1f}, {m['seconds']:.0f} s; `{m['command']}`."
    )
    return "\n".join(lines) + "\n"


def summary_row(d: dict) -> tuple[str, ...]:
    """Row of the benchmarks summary table (benchmarks/summary.py format)."""
    by = {s["key"]: s for s in d["scenarios"]}
    parts = []
    for key, post in (
        ("bgtls-rel0.5", "BGTLSPosterior, flat"),
        ("bgtls-rel0.9", "BGTLSPosterior, flat"),
        ("btls-rel0.5", "BTLSPosterior (uniform prior)"),
    ):
        if key not in by:
            continue
        rows = by[key]["posteriors"][post]["methods"]
        dflt = next(k for k in rows if k.startswith("default"))
        cov = rows[dflt]["coverage"]
        named = [k for k in rows if not k.startswith("default") and k != "eiv (where it exists)"]
        peer = ", ".join(
            f"{k} {min(rows[k]['coverage']):.3f}-{max(rows[k]['coverage']):.3f}" for k in named
        )
        parts.append(
            f"{by[key]['label'].split(',')[0]} reliability {key.split('rel')[1]}: {dflt} "
            f"{min(cov):.3f}-{max(cov):.3f} ({peer})"
        )
    return (
        "bench_interval_coverage",
        "named methods (same data)",
        "95% coverage, N = 500, " + "; ".join(parts),
        f"{d['meta']['date_utc']}, {d['meta']['machine']}",
        d["meta"]["command"],
    )


def write_readme(d: dict) -> None:
    """Rewrite this benchmark's block of benchmarks/README.md from its JSON."""
    del d  # the registry in scripts/tables.py renders the committed JSON
    from _stamp import write_block  # benchmarks/_stamp.py

    write_block("interval_coverage")


def main(argv: list[str] | None = None) -> int:
    _commit()  # the commit that runs, read before any work (cached)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="a few data sets (smoke test)")
    ap.add_argument("--output", type=Path, default=OUT)
    ap.add_argument("--table", type=Path, default=None, help="print the table of a JSON")
    ap.add_argument("--write-readme", action="store_true", help="update benchmarks/README.md")
    args = ap.parse_args(argv)
    if args.table is not None:
        sys.stdout.write(table(json.loads(args.table.read_text())))
        return 0
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    results = []
    for sc in scenarios(args.quick):
        results.append(run_scenario(sc))
        print(f"{sc['key']}: {results[-1]['seconds']:.1f} s", file=sys.stderr, flush=True)
    d = {
        "benchmark": "bench_interval_coverage",
        "meta": {
            "commit": _commit(),
            "date_utc": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": f"{platform.machine()}, {os.cpu_count()} cores",
            "python": platform.python_version(),
            "numpy": np.__version__,
            "loadavg_start": list(load0),
            "loadavg_end": list(os.getloadavg()),
            "seconds": time.perf_counter() - t0,
            "command": "python benchmarks/bench_interval_coverage.py"
            + (" --quick" if args.quick else ""),
            "seed": SEED,
            "confidence": CONFIDENCE,
        },
        "scenarios": results,
        "acceptance": acceptance(results),
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.output.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(d, indent=1) + "\n")
    tmp.replace(args.output)  # whole or not at all
    sys.stdout.write(table(d))
    if args.write_readme:
        write_readme(d)
    return 0


if __name__ == "__main__":
    sys.exit(main())
