"""Render the headline table of every benchmark from its JSON into benchmarks/README.md.

Each row: the benchmark, its peer, the headline ratio(s) (ours vs peer in the same run),
when and where it ran, and the command. Numbers come only from
``benchmarks/results/*.json``; a missing file is listed as "not run".

Usage::

    python benchmarks/summary.py            # rewrite every generated block (scripts/tables.py)
    python benchmarks/summary.py --print    # print this table only
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
START, END = "<!-- summary:start -->", "<!-- summary:end -->"


def _load(name):
    p = RESULTS / f"{name}.json"
    return json.loads(p.read_text()) if p.exists() else None


def _rng(vals, fmt="{:.3g}"):
    vals = [v for v in vals if v is not None]
    if not vals:
        return "-"
    lo, hi = min(vals), max(vals)
    return fmt.format(lo) if lo == hi else f"{fmt.format(lo)}-{fmt.format(hi)}"


def row_bingham(d):
    h = d["summary"]["headline"]
    ratio = _rng(h["normalizer_time_ratio_where_peer_works"])
    samp = _rng(h["sampling_throughput_ratio_rejection_over_peer"])
    return (
        "bench_bingham",
        f"pyrecest {d['meta'].get('pyrecest', '')}",
        f"log c time ours/peer {ratio} where the peer works; peer fails in "
        f"{len(h['peer_failures'])} of 12 cases; exact distinct samples/s ours/peer {samp}",
        f"{d['meta']['date_utc']}, {d['meta']['cpu_model']}, {d['meta']['nproc']} cores",
        d["meta"].get("command", "bash benchmarks/run.sh"),
    )


def row_faddeeva(d):
    t = d["timings_by_torch_threads"]
    return (
        "bench_faddeeva",
        "scipy.special.wofz",
        "points/s Weideman(torch, 1 thread)/scipy "
        f"{t['wofz']['1']['throughput_ratio_weideman_over_scipy']:.2f}; "
        f"max rel. error {d['accuracy']['max_rel_err_test_grid']:.1e}",
        f"{d['date_utc']}, {d['machine'].get('processor') or 'x86_64'}",
        "PYTHONPATH=. .venv/bin/python benchmarks/bench_faddeeva.py",
    )


def row_vb(d):
    rows = d["rows"]
    cf = {r["method"]: r for r in rows if r["m"] == 1}
    m4 = {r["method"]: r for r in rows if r["m"] == 4}
    return (
        "bench_vb",
        "Laplace (same run)",
        f"m=1 closed-form VB {cf['closed-form']['seconds'] * 1e3:.1f} ms, cubature/closed "
        f"{cf['cubature']['seconds'] / cf['closed-form']['seconds']:.1f}x; KL(q||p) VB "
        f"{cf['closed-form']['kl']:.3g} vs Laplace {cf['laplace']['kl']:.3g}; m=4 KL VB "
        f"{m4['cubature']['kl']:.3g} vs Laplace {m4['laplace']['kl']:.3g}",
        f"{d['meta']['date']}, {d['meta']['machine']}",
        d["meta"]["command"],
    )


def _ratios(vals):
    """Range of ratios: whole numbers from 100 on, 3 significant digits below."""

    def fmt(v):
        return f"{v:.0f}" if v >= 100 else f"{v:.3g}"

    lo, hi = fmt(min(vals)), fmt(max(vals))
    return lo if lo == hi else f"{lo}-{hi}"


def row_mcmc(d):
    if "problems" not in d["runs"][0]:
        raise KeyError("bench_mcmc.json predates the time-to-ESS format; rerun bench_mcmc")
    tgt = d["settings"]["target_ess"]
    parts = []
    for m in (1, 4):
        sm = d["summary"].get(f"m{m}", {})
        if not sm.get("runs"):
            parts.append(f"m={m}: no peer ran")
            continue
        r0 = sm["runs"][0]
        parts.append(
            f"m={m}: time to {tgt} bulk ESS, set-up included, ours ({r0['best']['ours']['chains']} "
            f"chains) vs the best peer ({r0['best_peer']}) {_ratios(sm['ratio_best'])}x faster; "
            f"at 4 chains vs {r0['best_peer_at_4']} {_ratios(sm['ratio_at_4'])}x"
        )
    loads = _rng([run["loadavg_start"][0] for run in d["runs"]], "{:.1f}")
    v = d["meta"]["versions"]
    return (
        "bench_mcmc",
        f"nutpie {v.get('nutpie')}, numpyro {v.get('numpyro')}, PyMC {v.get('pymc')} NUTS",
        f"{len(d['runs'])} run(s): " + "; ".join(parts),
        f"{d['meta']['date']}, {d['meta']['machine']}, load {loads}",
        d["meta"]["command"],
    )


def row_samplers(d):
    res = d["results"]
    parts = []
    for tgt in sorted({r["target"] for r in res}):
        by = {r["sampler"]: r for r in res if r["target"] == tgt}
        if "ess_per_s" in by.get("emcee", {}):
            rw, ind = by["rwm"], by["independence"]

            def ratios(r):
                return _rng(r.get("ratio_ess_per_s_to_emcee_all", [r["ratio_ess_per_s_to_emcee"]]))

            parts.append(
                f"{tgt}: ESS/s RWM/emcee {ratios(rw)}, independence/emcee {ratios(ind)}"
                f"; ESS per evaluation {rw['ratio_ess_per_eval_to_emcee']:.3g}, "
                f"{ind['ratio_ess_per_eval_to_emcee']:.3g}"
            )
    m = d["machine"]
    walkers = d["settings"].get("walkers")
    return (
        "bench_samplers",
        f"emcee {d['peer'].get('version') or ''} ({walkers} walkers, "
        f"{d['peer'].get('status', '')})",
        f"{d['settings'].get('repeats', 1)} runs: " + ("; ".join(parts) or "-"),
        f"{d['date']}, {m.get('cpu')}, {m.get('cpus')} cores, load {m['loadavg_start'][0]:.1f}",
        d["command"],
    )


def row_bgtls(d):
    s = d["slopes"]
    h = d.get("hetero", {}).get("rows", [])
    ratio = _rng([r["ours_s"] / r["odrpack_s"] for r in h], "{:.2f}")
    agree = _rng([r["beta_rel_diff"] for r in h], "{:.0e}")
    return (
        "bench_bgtls",
        "odrpack (heteroscedastic)",
        f"time ~ N^{s['gtls_batch_m2']:.2f} (batch), N^{s['stream_m2']:.2f} (stream); "
        f"per-row Sigma time ours/odrpack {ratio}, estimates agree to {agree}",
        f"{d['meta']['date']}, {d['meta']['machine']}",
        "OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_bgtls.py",
    )


def row_compare(d):
    parts = [
        f"{r['posterior']} m={r['m']}: {r['kernel']} {r['ess_per_s']:.0f} ESS/s" for r in d["mcmc"]
    ]
    parts += [
        f"structural reference m={r['m']}: {r['reference_s_median']:.2g} s, KL(ref||q) "
        f"Laplace {r['kl_ref_laplace_median']:.2g}, EIV {r['kl_ref_eiv_median']:.2g}"
        for r in d.get("structural", [])
    ]
    when = d.get("date", "")
    load = d.get("loadavg")
    return (
        "bench_compare",
        "kernels against each other",
        "; ".join(parts),
        ", ".join(
            x
            for x in (when, d["machine"].get("processor") or "x86_64",
                      f"load {load[0]:.1f}" if load else "")
            if x
        ),  # fmt: skip
        d.get("command", ".venv/bin/python benchmarks/bench_compare.py"),
    )


def row_recursive(d):
    tr = d["trajectory"]
    ratio = _rng([t["ratio_trajectory_vs_brgtls_loop"] for t in tr], "{:.1f}")
    upd = {}
    for u in d["updates"]:
        upd.setdefault(u["algorithm"], []).append(u["us_per_sample_update"])
    per = ", ".join(f"{k} {_rng(v, '{:.0f}')}" for k, v in upd.items())
    return (
        "bench_recursive",
        "per-sample loop (same run)",
        f"trajectory/B-RGTLS-loop throughput {ratio}; us per update: {per}",
        f"{d['date']}, {d.get('processor') or d['machine']}",
        d["command"],
    )


def row_pmlsm(d):
    r = d["results"]
    cli = r["cli_end_to_end"]
    w = r.get("whole_run")
    if w is None:  # a JSON of before the whole-run measurement: the slope only
        head = (f"`pmlsm identify` slope {cli['us_per_sample_median']:.2f} us/sample (303173 vs "
                f"3000 samples, fixed {cli['fixed_seconds_median']:.1f} s)")
    else:
        first = w.get("first_run_fresh_install")
        head = (f"`pmlsm identify` whole run {w['npz_long']['us_per_sample_whole_median']:.2f} "
                f"us/sample on 303173 samples (target {w['target_long_us_per_sample']}), "
                f"{w['npz_short']['wall_s_median']:.2f} s on 3000 (target "
                f"{w['target_short_s']}); slope {cli['us_per_sample_median']:.2f}"
                + ("" if first is None else f"; first run +{first['compile_s']:.0f} s compile"))
    return (
        "bench_pmlsm",
        "numpy reference (same run)",
        f"{head}; kernel {r['numba_update']['us_per_sample_min']:.2f}, "
        f"posterior every sample {r['numba_posterior_every_sample']['us_per_sample_min']:.2f}; "
        f"numpy/compiled {r['ratio_numpy_over_numba_update']:.0f}x",
        f"{d['date']}, pinned core {d['machine'].get('pinned_cpu', '')}, load "
        f"{d['machine']['loadavg_start'][0]:.1f}",
        d["command"],
    )


def _row_beside(name):
    """The row defined next to the benchmark ``name`` that writes the JSON."""

    def row(d):
        import importlib.util

        spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod.summary_row(d)

    return row


row_calibration = _row_beside("bench_calibration")
row_interval_coverage = _row_beside("bench_interval_coverage")


ROWS = [
    ("bench_bingham", row_bingham),
    ("bench_faddeeva", row_faddeeva),
    ("bench_vb", row_vb),
    ("bench_mcmc", row_mcmc),
    ("bench_samplers", row_samplers),
    ("bench_bgtls", row_bgtls),
    ("bench_compare", row_compare),
    ("bench_recursive", row_recursive),
    ("bench_pmlsm", row_pmlsm),
    ("bench_calibration", row_calibration),
    ("bench_interval_coverage", row_interval_coverage),
]


def _commit(d) -> str:
    """The commit that measured a JSON, where it says so."""
    meta = d.get("meta") if isinstance(d.get("meta"), dict) else {}
    return d.get("commit") or meta.get("commit") or "not recorded"


def render() -> str:
    out = [
        "| benchmark | peer | headline (ours vs peer, same run) | when / machine | commit | "
        "command |",
        "|---|---|---|---|---|---|",
    ]
    for name, fn in ROWS:
        d = _load(name)
        if d is None:
            out.append(f"| {name} | - | not run | - | - | - |")
            continue
        try:
            cells = fn(d)
        except (KeyError, TypeError, ZeroDivisionError, IndexError) as exc:
            cells = (name, "-", f"JSON not understood ({exc!r})", "-", "-")
        cells = (*cells[:4], _commit(d), *cells[4:])
        out.append("| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--print", action="store_true")
    args = ap.parse_args()
    table = render()
    if args.print:
        print(table)
        return
    # every generated block of the READMEs, this one included (scripts/tables.py)
    import importlib.util
    import sys

    path = HERE.parent / "scripts" / "tables.py"
    spec = importlib.util.spec_from_file_location("_readme_tables", path)
    tables = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = tables  # (dataclasses look their module up)
    spec.loader.exec_module(tables)
    for name in tables.write():
        print(f"rewrote {name}")
    print(table)


if __name__ == "__main__":
    main()
