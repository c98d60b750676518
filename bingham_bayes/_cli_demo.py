"""``bingham-bayes demo`` and ``bingham-bayes bingham-demo``: the two demonstrations.

``demo`` simulates the thesis's Tab. 7.1 motor, identifies it with the motor commands'
identification (:mod:`bingham_bayes._cli_pmlsm`) and checks the intervals' coverage on
fresh records; ``bingham-demo`` shows the Bingham distribution's normaliser, exact
sampling and fit.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from . import _cli_pmlsm as pmcli
from ._cli_common import (
    CLIError,
    check_output_dir,
    int_at_least,
    nonnegative,
    path_text,
    real,
    run_provenance,
)

# the demo record: 1/100 of the eq. 7.25 noise and 3 s of motor time, so that the data
# dominate the eq. 7.26 prior (at 1/10 of the noise and 0.5 s the prior pulls L_q by 10%)
_DEMO_SAMPLES = 60001
_DEMO_NOISE = 0.01


def add_parsers(sub) -> None:
    """Add the ``demo`` and ``bingham-demo`` subcommands to the subparsers ``sub``."""
    demo = sub.add_parser("demo", help="simulate the Tab. 7.1 motor and identify it (PMLSM-RGTLS)",
                          description="Simulate the thesis's Tab. 7.1 motor and identify it "
                          "with PMLSM-RGTLS under the thesis's eq. 7.26 prior, then check the "
                          "intervals' coverage on fresh records of the same motor.")  # fmt: skip
    demo.add_argument("--seed", type=int_at_least(0), default=0,
                      help="simulation seed (default 0)")
    demo.add_argument("--samples", type=int_at_least(7), default=_DEMO_SAMPLES,
                      help="simulated samples (first half identifies, second half validates; "
                      f"default {_DEMO_SAMPLES}, 3 s of motor time)")
    demo.add_argument("--noise-scale", type=nonnegative, default=_DEMO_NOISE,
                      help=f"factor on the eq. 7.25 noise covariance (default {_DEMO_NOISE:g}: "
                      "the data then dominate the prior)")
    demo.add_argument("--check-records", type=int_at_least(0), default=20, metavar="K",
                      help="fresh records on which the intervals' coverage is checked "
                      "(default 20; 0 skips the check)")
    demo.add_argument("--output", default="demo_output", metavar="DIR", type=path_text,
                      help="folder for summary.json and the plots (default demo_output)")
    demo.add_argument("--no-plots", action="store_true")
    demo.add_argument("--no-progress", action="store_true")
    demo.set_defaults(func=_demo)

    bdemo = sub.add_parser("bingham-demo", help="Bingham distribution demo (normaliser, sampling)",
                           description="Bingham distribution demo: normaliser, exact "
                           "sampling, maximum-likelihood fit.")  # fmt: skip
    bdemo.add_argument("--concentrations", type=real, nargs="+", default=[-60.0, -10.0, 0.0],
                       metavar="X", help="diagonal of the concentration matrix (d >= 2 numbers; "
                       "default -60 -10 0)")
    bdemo.add_argument("--n", type=int_at_least(1), default=100_000,
                       help="number of samples (default 100000)")
    bdemo.add_argument("--seed", type=int_at_least(0), default=0, help="seed (default 0)")
    bdemo.set_defaults(func=_bingham_demo)



def _bingham_demo(args: argparse.Namespace) -> int:
    conc = np.array(args.concentrations, dtype=float)
    args.concentrations_text = [f"{c:g}" for c in args.concentrations]
    spread = float(np.ptp(conc)) if conc.size else 0.0
    if spread > 1e10:
        raise CLIError(f"--concentrations: the spread max - min must be at most 1e10 (the "
                       f"range where the normaliser is verified); got {spread:.3g}")  # fmt: skip
    if conc.size < 2:
        raise CLIError(f"--concentrations takes at least 2 numbers (d >= 2); got {conc.size}")
    from .distributions.bingham import Bingham

    try:
        dist = Bingham(np.diag(conc))
    except ValueError as exc:
        msg = str(exc).replace("`A`", "diag(--concentrations)")
        raise CLIError(f"--concentrations {' '.join(args.concentrations_text)}: {msg}") from None
    print(f"Bingham distribution on S^{dist.dim - 1}: concentrations {dist.concentrations}")
    print(f"  log normaliser (exact, contour/Bessel): {dist.log_normalizer():.15f}")
    for order in (1, 2, 3):
        approx = dist.log_normalizer(method=f"saddlepoint{order}")
        err = approx - dist.log_normalizer()
        print(f"  saddle-point order {order}: {approx:.15f}  (error {err:+.2e})")
    x = dist.sample((args.n,), rng=args.seed)
    print(f"  {args.n} exact samples, acceptance rate {dist.acceptance_rate:.3f}")
    print("  E[x x'] exact diagonal :", np.round(np.diag(dist.second_moment()), 6))
    print("  E[x x'] sample diagonal:", np.round(np.mean(x * x, axis=0), 6))
    fit = Bingham.fit(x)
    print("  maximum-likelihood fit of the samples:", np.round(fit.concentrations, 3))
    print(f"  entropy {dist.entropy():.6f}, KL(fit || true) {fit.kl(dist):.2e}")
    return 0


def _demo(args: argparse.Namespace) -> int:
    out = Path(args.output)
    check_output_dir(out, pmcli.output_names(not args.no_plots, True))
    rec = pmcli.simulate_record(seed=args.seed, samples=args.samples, noise_scale=args.noise_scale)
    print(f"Simulated the Tab. 7.1 PMLSM: N = {len(rec)} samples at T_s = {rec.T_s * 1e6:g} us, "
          f"voltages N(0, 10 I) held {pmcli.T_U_IDENT * 1e3:g} ms (eq. 7.24), noise "
          f"{args.noise_scale:g} x eq. 7.25 (position in mm), seed {args.seed}")  # fmt: skip
    prior = pmcli.table_7_1()
    summary = pmcli.run_identification(
        rec, prior=prior, forgetting=1.0, form="midpoint", output=out,
        plots=not args.no_plots, validate=True, split=0.5, progress=not args.no_progress,
        record_every=50, joint=True, source="simulation (demo)",
        provenance=run_provenance(args.argv, {"simulation": args.seed,
                                           "check_records": _check_seeds(args)}),
    )  # fmt: skip
    print(f"Prior: {prior.description}; first half identifies, second half validates")
    print("Posterior: PMLSM-RGTLS (Alg. 6, corrected): exact B-GTLS MAP per equation, "
          "lag-aware sandwich covariance | joint: both equations with their cross-covariance")
    pmcli.print_table(summary, rec.params.theta)
    sd = np.array([summary[k]["sd"] for k in pmcli.PARAM_NAMES])
    ratio = np.sqrt(np.diag(prior.normal.cov)) / sd
    print("Data vs prior: prior sd / posterior sd = "
          + ", ".join(f"{k} {r:.3g}" for k, r in zip(pmcli.PARAM_NAMES, ratio, strict=True))
          + (" (the data dominate the prior)" if ratio.min() > 3 else
             " (the prior still matters: a longer or less noisy record lets the data speak)"))
    pmcli.print_notes(summary)
    v = summary["validation"]

    def fmt(x):
        return "-" if x is None else f"{x:.4g}"

    print(f"Validation MSE (eq. 7.30, mean, A^2): MAP {fmt(v['mse_map'])}, joint MAP "
          f"{fmt(v.get('mse_joint_map'))}, prior mean {fmt(v['mse_prior_mean'])}, truth "
          f"{fmt(v['mse_truth'])}")  # fmt: skip
    ident = summary["identification"]
    print(f"Identification: {ident['samples']} samples in {ident['wall_s']:.2f} s "
          f"({ident['us_per_sample']:.2f} us/sample incl. setup)")  # fmt: skip
    if args.check_records:
        _demo_check(args, prior, rec.params.theta, n_id=summary["identification"]["samples"])
    print(f"Summary: {out / 'summary.json'}")
    if summary["plots"]:
        print("Plots: " + ", ".join(str(out / p) for p in summary["plots"]))
    return 0


def _check_seeds(args: argparse.Namespace) -> list[int]:
    return [args.seed + 1 + k for k in range(args.check_records)]


def _demo_check(args: argparse.Namespace, prior, theta: np.ndarray, *, n_id: int) -> None:
    """Why to believe the intervals: their coverage over fresh records of the same motor."""
    from .pmlsm.identify import identify

    seeds = _check_seeds(args)
    z = {"online": [], "joint": []}
    for s in seeds:
        r = pmcli.simulate_record(seed=s, samples=args.samples, noise_scale=args.noise_scale)
        res = identify(r.slice(0, n_id), prior=prior.normal, record_every=0, joint=True)
        for name, post in (("online", res.posterior), ("joint", res.joint)):
            if post is not None:
                z[name].append((post.mean - theta) / post.std)
    print(f"Why to believe the intervals: the same identification on {len(seeds)} fresh "
          f"records of this motor (seeds {seeds[0]}-{seeds[-1]}, same length and noise):")
    print(f"  {'':17s}" + "".join(f"{k:>15s}" for k in pmcli.PARAM_NAMES))
    for name, zs in z.items():
        if not zs:
            print(f"  {name}: not formed on any record")
            continue
        a = np.abs(np.array(zs))
        cover = np.sum(a <= 1.959963984540054, axis=0)
        print(f"  {name + ' 95% covered':17s}" + "".join(f"{f'{c}/{len(zs)}':>15s}"
                                                         for c in cover))
        print(f"  {'  median |err|/sd':17s}" + "".join(f"{v:>15.2f}"
                                                     for v in np.median(a, axis=0)))
    print("  (calibrated: 95% of the records covered, median |error|/sd 0.674; the full map "
          "over noise levels and priors: python -m papers.thesis calibration)")
