"""The ``bingham-bayes`` command line (also ``python -m bingham_bayes``).

Subcommands
-----------
``demo``
    Simulate the thesis's Tab. 7.1 motor (N = 10001, inputs of eq. 7.24, noise of
    eq. 7.25 times ``--noise-scale``), identify it with PMLSM-RGTLS under the thesis's
    eq. 7.26 prior and print the posterior (MAP, sd, 95% intervals vs the truth) and
    where the plots went.
``bingham-demo``
    The Bingham distribution demo (normaliser, exact sampling, fit).
``pmlsm simulate --output FILE``
    Write a simulated Tab. 7.1 record (CSV + sidecar JSON, or NPZ by suffix) with ``T_s``,
    pole pitch, noise covariance, the true parameters and the seed in its metadata.
``pmlsm identify DATA --output DIR [--prior flat|table-7.1|FILE]``
    Identify ``[L_d, L_q, R, Psi_PM]`` from a record (CSV columns ``i_d, i_q, u_d, u_q, l``
    in A, A, V, V, mm -- see :mod:`bingham_bayes.pmlsm.io`); writes ``summary.json``
    (per parameter ``map``, ``sd``, ``interval95`` in SI units: H, H, Ohm, Wb; the
    joint/sandwich posterior or why it could not be formed; the validation MSE of
    eq. 7.30; the prior, the package version, the command line and the seeds) and the
    plots ``trajectory.png`` (Fig. 7.9), ``surrogates.png`` (Fig. 7.8) and
    ``validation.png``. The default prior is flat.

Errors
------
Bad options and bad files are refused before any long work with exit status 2 and one
line on stderr naming the option or the file (and the line or array). Output files are
written under temporary names and renamed into place only when all of them are
complete (:mod:`bingham_bayes._atomic`): a failure leaves the output folder as it was.
Anything else (a bug) shows its traceback. The identification behind ``demo`` and
``pmlsm identify`` (priors, checks, outputs) is in :mod:`bingham_bayes._cli_pmlsm`.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shlex
import sys
from pathlib import Path

import numpy as np

__all__ = ["main", "build_parser", "CLIError"]

_T_U_IDENT = 17.24e-3  # hold period of the identification inputs, Tab. 7.1 run [s]
_T_U_VALID = 10.2e-3  # hold period of the validation inputs [s]
# the demo record: 1/100 of the eq. 7.25 noise and 3 s of motor time, so that the data
# dominate the eq. 7.26 prior (at 1/10 of the noise and 0.5 s the prior pulls L_q by 10%)
_DEMO_SAMPLES = 60001
_DEMO_NOISE = 0.01
_PROG = "bingham-bayes"

_DESCRIPTION = """\
Bayesian identification of errors-in-variables models.

Bad options and files are refused with exit status 2 before any long work; outputs are
written whole or not at all. Run '%(prog)s COMMAND --help' for the options of a command
('%(prog)s pmlsm identify --help' for identifying a motor from a record).
"""

_IDENTIFY_DESCRIPTION = """\
Identify [L_d, L_q, R, Psi_PM] (SI: H, H, Ohm, Wb) of a permanent-magnet linear motor
from a record with PMLSM-RGTLS (thesis Algorithm 6, corrected).

DATA is a CSV file (header line with the columns i_d, i_q, u_d, u_q, l in A, A, V, V, mm,
and optionally t in s; metadata from DATA.json beside it) or an NPZ file written by
'bingham-bayes pmlsm simulate' / bingham_bayes.pmlsm.write_npz. Options override the
file's metadata.

The folder --output receives summary.json (posterior per parameter, the joint posterior
or why it could not be formed, validation on the held-out end of the record, the prior
used, the package version, the command line and the seeds) and the plots
trajectory.png, surrogates.png and validation.png. Nothing in the folder changes unless
every file is complete.

prior (--prior):
  flat       (default) no prior information: the result is the likelihood's. A record
             that does not determine every parameter is refused with the reason.
  table-7.1  the thesis's eq. 7.26 prior N(1.5 theta_7.1, diag(1e-8, 1e-8, 1e-2, 1e-4))
             centred at 1.5 times the thesis's Tab. 7.1 motor: only for that motor (or
             to reproduce the thesis).
  FILE       a normal prior from a JSON file {"mean": [4 numbers], "cov": [[4 x 4]] or
             [4 variances]} or an NPZ file with the arrays mean and cov (SI units).
  --prior-mean and --prior-cov together give a normal prior on the command line.

checks: the record is checked against its noise model and units once, after the
identification (residuals of each voltage equation against the noise covariance, the
noise of each channel, the position range, the t column against T_s, the metadata's
format and version, the two equations' agreement, positive MAPs, the time scale, the
prior against the data, the validation MSE against the noise floor). A failed check is
a note in the output and in summary.json ("checks", "notes"); a gross inconsistency
(p < 1e-6, a factor over 10 between measured and modelled noise, a pure-noise record)
is refused with exit status 2 naming the check, unless --allow-inconsistent is given.
"""


class CLIError(Exception):
    """A refusal of the command line: printed as one line, exit status 2.

    Examples
    --------
    :func:`main` reports a refusal as one line on stderr and returns 2, before any work
    (here: an output name that is neither ``.csv`` nor ``.npz``):

    >>> import contextlib
    >>> import io
    >>> from bingham_bayes.cli import main
    >>> err = io.StringIO()
    >>> with contextlib.redirect_stderr(err):
    ...     status = main(["pmlsm", "simulate", "--output", "record.txt"])
    >>> status
    2
    >>> print(err.getvalue().strip())
    bingham-bayes: error: --output record.txt: must end in .csv (with a .json sidecar) or .npz
    """


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and negative numbers in exponent notation."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # '-1e-3' is a number, not an option (argparse before 3.13 knows only '-1', '-.5')
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message: str):  # noqa: D102 (argparse API)
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


# ---------------------------------------------------------------------- option types
def _int_at_least(low: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer; got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}; got {v}")
        return v

    return parse


def _float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number; got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number; got {text!r}")
    return v


def _positive(text: str) -> float:
    v = _float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be positive; got {text}")
    return v


def _nonnegative(text: str) -> float:
    v = _float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be non-negative; got {text}")
    return v


def _open_fraction(text: str) -> float:
    v = _float(text)
    if not 0.0 < v < 1.0:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1); got {text}")
    return v


def _forgetting(text: str) -> float:
    v = _float(text)
    if not 0.0 < v <= 1.0:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1]; got {text}")
    return v


# ---------------------------------------------------------------------- outputs
def _check_output_dir(out: Path, names: list[str]) -> None:
    """Refuse an output folder that cannot take ``names`` -- before any work."""
    from ._atomic import dir_problem

    problem = dir_problem(out)
    if problem is not None:
        raise CLIError(f"--output {out}: {problem}; choose another folder")
    for name in names:
        target = out / name
        if target.is_dir():
            raise CLIError(
                f"--output {out}: {target} is a folder where the file {name} must go; "
                "rename it or choose another folder"
            )


def _check_output_file(path: Path, extra: list[Path]) -> None:
    from ._atomic import file_problem

    for p in [path, *extra]:
        problem = file_problem(p)
        if problem is not None:
            where = f"--output {path}" if p == path else f"--output {path}: {p}"
            raise CLIError(f"{where}: {problem}")


def _provenance(argv: list[str], seeds: dict) -> dict:
    from ._version import __version__

    return {
        "package": "bingham-bayes",
        "version": __version__,
        "command_line": [_PROG, *argv],
        "command": shlex.join([_PROG, *argv]),
        "seeds": seeds,
    }


# ---------------------------------------------------------------------- bingham demo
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


# ---------------------------------------------------------------------- simulation
def _simulate_record(*, seed: int, samples: int, noise_scale: float, T_u: float = _T_U_IDENT):
    from . import pmlsm

    rng = np.random.default_rng(seed)
    params = pmlsm.PMLSMParams.table_7_1()
    u = pmlsm.prgs(samples, T_s=pmlsm.TABLE_7_1_T_S, T_u=T_u, rng=rng)
    return pmlsm.simulate(params, u, T_s=pmlsm.TABLE_7_1_T_S,
                          noise_cov=noise_scale * pmlsm.TABLE_7_1_NOISE_COV, rng=rng)  # fmt: skip


# ---------------------------------------------------------------------- commands
def _demo(args: argparse.Namespace) -> int:
    from . import _cli_pmlsm as pmcli

    out = Path(args.output)
    _check_output_dir(out, pmcli.output_names(not args.no_plots, True))
    rec = _simulate_record(seed=args.seed, samples=args.samples, noise_scale=args.noise_scale)
    print(f"Simulated the Tab. 7.1 PMLSM: N = {len(rec)} samples at T_s = {rec.T_s * 1e6:g} us, "
          f"voltages N(0, 10 I) held {_T_U_IDENT * 1e3:g} ms (eq. 7.24), noise {args.noise_scale:g}"
          f" x eq. 7.25 (position in mm), seed {args.seed}")  # fmt: skip
    prior = pmcli.table_7_1()
    summary = pmcli.run_identification(
        rec, prior=prior, forgetting=1.0, form="midpoint", output=out,
        plots=not args.no_plots, validate=True, split=0.5, progress=not args.no_progress,
        record_every=50, joint=True, source="simulation (demo)",
        provenance=_provenance(args.argv, {"simulation": args.seed,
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
    from . import _cli_pmlsm as pmcli
    from .pmlsm.identify import identify

    seeds = _check_seeds(args)
    z = {"online": [], "joint": []}
    for s in seeds:
        r = _simulate_record(seed=s, samples=args.samples, noise_scale=args.noise_scale)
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


def _pmlsm_simulate(args: argparse.Namespace) -> int:
    from .pmlsm import io

    path = Path(args.output)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".npz"):
        raise CLIError(f"--output {path}: must end in .csv (with a .json sidecar) or .npz")
    _check_output_file(path, [] if suffix == ".npz" else [io.sidecar_path(path)])
    rec = _simulate_record(seed=args.seed, samples=args.samples, noise_scale=args.noise_scale,
                           T_u=args.T_u)  # fmt: skip
    prov = _provenance(args.argv, {"simulation": args.seed})
    prov.update(samples=args.samples, noise_scale=args.noise_scale, T_u=args.T_u)
    try:
        if suffix == ".npz":
            io.write_npz(rec, path, provenance=prov)
            print(f"wrote {path} ({len(rec)} samples, metadata inside)")
        else:
            io.write_csv(rec, path, provenance=prov)
            print(f"wrote {path} and {io.sidecar_path(path)} ({len(rec)} samples)")
    except OSError as exc:
        raise CLIError(f"--output {path}: cannot write {exc.filename or path} "
                       f"({exc.strerror or exc}); nothing was written") from None  # fmt: skip
    return 0


def _read_record(path: Path, args: argparse.Namespace):
    from .pmlsm import io
    from .pmlsm.model import as_noise_cov

    if not path.exists():
        raise CLIError(f"{path}: no such file (DATA is a CSV or NPZ record)")
    if path.is_dir():
        raise CLIError(f"{path}: is a folder; DATA is a CSV or NPZ record file")
    noise = None
    if args.noise_cov is not None:
        try:
            noise = as_noise_cov(np.reshape(args.noise_cov, (5, 5)), "--noise-cov")
        except ValueError as exc:
            raise CLIError(f"{exc} (25 numbers, row-major 5 x 5 over i_d, i_q, u_d, u_q, l)"
                           ) from None  # fmt: skip
    kw = {"T_s": args.Ts, "pole_pitch": args.pole_pitch, "noise_cov": noise}
    try:
        if path.suffix.lower() == ".npz":
            rec = io.read_npz(path, **kw)
        else:
            rec = io.read_csv(path, **kw)
    except io.MissingMetadataError as exc:
        raise CLIError(str(exc).replace("pass `T_s`", "pass --Ts SECONDS")) from None
    except OSError as exc:
        raise CLIError(f"{exc.filename or path}: cannot read ({exc.strerror or exc})") from None
    if rec.pole_pitch is None:
        raise CLIError(f"{path}: the pole pitch is unknown; pass --pole-pitch (mm)")
    if rec.noise_cov is None:
        raise CLIError(f"{path}: the noise covariance is unknown; pass --noise-cov (25 numbers)")
    return rec


def _pmlsm_identify(args: argparse.Namespace) -> int:
    from . import _cli_pmlsm as pmcli
    from .pmlsm import io

    out = Path(args.output)
    validate = not args.no_validate
    _check_output_dir(out, pmcli.output_names(not args.no_plots, validate))
    prior = pmcli.resolve_prior(args)
    path = Path(args.data)
    rec = _read_record(path, args)
    try:
        rec_prov = io.read_provenance(path)
    except ValueError:
        rec_prov = None
    # the identification itself draws no random numbers: only the record's seeds
    seeds = {"record": None if rec_prov is None else rec_prov.get("seeds")}
    summary = pmcli.run_identification(
        rec, prior=prior, forgetting=args.forgetting, form=args.form, output=out,
        plots=not args.no_plots, validate=validate, split=args.validation_split,
        progress=not args.no_progress, record_every=args.record_every, joint=not args.no_joint,
        source=str(path), provenance=_provenance(args.argv, seeds),
        allow_inconsistent=args.allow_inconsistent,
        noise_scale="estimate" if args.estimate_noise_scale else "given",
    )  # fmt: skip
    print(f"prior: {prior.description}")
    pmcli.print_table(summary, None if rec.params is None else rec.params.theta)
    pmcli.print_profile_intervals(summary)
    pmcli.print_notes(summary)
    v = summary["validation"]
    if v is not None and v["mse_map"] is not None:
        line = f"validation MSE (A^2): MAP {v['mse_map']:.4g}"
        if v.get("mse_prior_mean") is not None:
            line += f", prior mean {v['mse_prior_mean']:.4g}"
        print(line)
    print(f"wrote {out / 'summary.json'}" + "".join(f", {out / p}" for p in summary["plots"]))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``bingham-bayes`` command.

    Returns
    -------
    argparse.ArgumentParser
        The parser (building it imports nothing heavy).

    Examples
    --------
    >>> from bingham_bayes.cli import build_parser
    >>> args = build_parser().parse_args(
    ...     ["pmlsm", "identify", "run.csv", "--output", "out", "--prior", "table-7.1"])
    >>> args.command, args.pmlsm_command, args.data, args.prior, args.validation_split
    ('pmlsm', 'identify', 'run.csv', 'table-7.1', 0.3)
    """
    raw = argparse.RawDescriptionHelpFormatter
    parser = _Parser(prog=_PROG, description=_DESCRIPTION, formatter_class=raw)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_Parser)  # fmt: skip

    demo = sub.add_parser("demo", help="simulate the Tab. 7.1 motor and identify it (PMLSM-RGTLS)",
                          description="Simulate the thesis's Tab. 7.1 motor and identify it "
                          "with PMLSM-RGTLS under the thesis's eq. 7.26 prior, then check the "
                          "intervals' coverage on fresh records of the same motor.")  # fmt: skip
    demo.add_argument("--seed", type=_int_at_least(0), default=0, help="simulation seed")
    demo.add_argument("--samples", type=_int_at_least(7), default=_DEMO_SAMPLES,
                      help="simulated samples (first half identifies, second half validates; "
                      f"default {_DEMO_SAMPLES}, 3 s of motor time)")
    demo.add_argument("--noise-scale", type=_nonnegative, default=_DEMO_NOISE,
                      help=f"factor on the eq. 7.25 noise covariance (default {_DEMO_NOISE:g}: "
                      "the data then dominate the prior)")
    demo.add_argument("--check-records", type=_int_at_least(0), default=20, metavar="K",
                      help="fresh records on which the intervals' coverage is checked "
                      "(default 20; 0 skips the check)")
    demo.add_argument("--output", default="demo_output", metavar="DIR",
                      help="folder for summary.json and the plots (default demo_output)")
    demo.add_argument("--no-plots", action="store_true")
    demo.add_argument("--no-progress", action="store_true")
    demo.set_defaults(func=_demo)

    bdemo = sub.add_parser("bingham-demo", help="Bingham distribution demo (normaliser, sampling)",
                           description="Bingham distribution demo: normaliser, exact "
                           "sampling, maximum-likelihood fit.")  # fmt: skip
    bdemo.add_argument("--concentrations", type=_float, nargs="+", default=[-60.0, -10.0, 0.0],
                       metavar="X", help="diagonal of the concentration matrix (d >= 2 numbers)")
    bdemo.add_argument("--n", type=_int_at_least(1), default=100_000, help="number of samples")
    bdemo.add_argument("--seed", type=_int_at_least(0), default=0)
    bdemo.set_defaults(func=_bingham_demo)

    pm = sub.add_parser("pmlsm", help="permanent-magnet linear motor: pmlsm simulate | identify",
                        description="Permanent-magnet linear motor records: simulate and "
                        "identify.")  # fmt: skip
    pms = pm.add_subparsers(dest="pmlsm_command", required=True, metavar="COMMAND",
                            parser_class=_Parser)  # fmt: skip
    sim = pms.add_parser("simulate", help="write a simulated Tab. 7.1 record (CSV or NPZ)",
                         description="Write a simulated record of the thesis's Tab. 7.1 "
                         "motor: FILE.csv with FILE.json beside it, or FILE.npz.")  # fmt: skip
    sim.add_argument("--output", required=True, metavar="FILE",
                     help="FILE.csv (+ FILE.json) or FILE.npz; its folder must exist")
    sim.add_argument("--seed", type=_int_at_least(0), default=0)
    sim.add_argument("--samples", type=_int_at_least(3), default=10001)
    sim.add_argument("--noise-scale", type=_nonnegative, default=1.0,
                     help="factor on the eq. 7.25 noise covariance")
    sim.add_argument("--T-u", dest="T_u", type=_positive, default=_T_U_IDENT, metavar="SECONDS",
                     help="hold period of the random voltages [s] (eq. 7.24)")
    sim.set_defaults(func=_pmlsm_simulate)

    idf = pms.add_parser("identify", help="identify [L_d, L_q, R, Psi_PM] from a record",
                         description=_IDENTIFY_DESCRIPTION, formatter_class=raw)  # fmt: skip
    idf.add_argument("data", metavar="DATA",
                     help="record: CSV (columns i_d,i_q,u_d,u_q,l [A,A,V,V,mm]) or NPZ")
    idf.add_argument("--output", required=True, metavar="DIR",
                     help="folder for summary.json and the plots (created if missing)")
    idf.add_argument("--prior", default=None, metavar="flat|table-7.1|FILE",
                     help="prior over [L_d, L_q, R, Psi_PM] (default flat; see above)")
    idf.add_argument("--Ts", type=_positive, default=None, metavar="SECONDS",
                     help="sampling period [s] (overrides the file)")
    idf.add_argument("--pole-pitch", type=_positive, default=None, metavar="MM",
                     help="pole pitch [mm] (unit of the position column)")
    idf.add_argument("--noise-cov", type=_float, nargs=25, default=None, metavar="X",
                     help="5 x 5 noise covariance of [i_d,i_q,u_d,u_q,l], row-major "
                     "(A^2, V^2, mm^2)")
    idf.add_argument("--prior-mean", type=_float, nargs=4, default=None, metavar="X",
                     help="normal prior mean [L_d, L_q, R, Psi_PM] in SI (with --prior-cov)")
    idf.add_argument("--prior-cov", type=_float, nargs="+", default=None, metavar="X",
                     help="normal prior covariance: 4 variances or 16 entries (SI; with "
                     "--prior-mean)")
    idf.add_argument("--forgetting", type=_forgetting, default=1.0, metavar="LAMBDA",
                     help="forgetting factor in (0, 1] (default 1: none)")
    idf.add_argument("--form", choices=("midpoint", "euler"), default="midpoint",
                     help="synthesized-measurement form (default midpoint)")
    idf.add_argument("--record-every", type=_int_at_least(0), default=50, metavar="N",
                     help="trajectory period [samples] (0: only the end)")
    idf.add_argument("--validation-split", type=_open_fraction, default=0.3, metavar="F",
                     help="fraction held out at the end for validation (default 0.3)")
    idf.add_argument("--no-plots", action="store_true")
    idf.add_argument("--no-validate", action="store_true",
                     help="use every sample for identification, no validation")
    idf.add_argument("--no-joint", action="store_true", help="skip the joint/sandwich posterior")
    idf.add_argument("--no-progress", action="store_true")
    # record checks and the noise scale (bingham_bayes.pmlsm.checks / .noise_scale)
    idf.add_argument("--allow-inconsistent", action="store_true",
                     help="identify a record that grossly contradicts its noise model or "
                     "units anyway (the failed checks stay in the output as notes)")
    idf.add_argument("--estimate-noise-scale", action="store_true",
                     help="estimate the scale of each voltage equation's noise covariance "
                     "from the record (the noise covariance is then known only up to a "
                     "factor) and widen or narrow the intervals accordingly")
    idf.set_defaults(func=_pmlsm_identify)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments; default ``sys.argv[1:]``.

    Returns
    -------
    int
        Exit status: 0, or 2 for a refused option or file (one line on stderr). Other
        exceptions propagate with their traceback.

    Examples
    --------
    ``bingham-bayes pmlsm simulate`` from Python: a short Tab. 7.1 record with its seed
    in the metadata:

    >>> import tempfile
    >>> from pathlib import Path
    >>> from bingham_bayes import pmlsm
    >>> from bingham_bayes.cli import main
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = Path(tmp) / "run.csv"
    ...     status = main(["pmlsm", "simulate", "--output", str(out), "--samples", "201",
    ...                    "--seed", "3"])
    ...     rec = pmlsm.read_csv(out)
    ...     seeds = pmlsm.io.read_provenance(out)["seeds"]
    wrote ...run.csv and ...run.json (201 samples)
    >>> status, len(rec), rec.params == pmlsm.PMLSMParams.table_7_1(), seeds
    (0, 201, True, {'simulation': 3})
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a refused option (2, message printed)
        return exc.code if isinstance(exc.code, int) else 2
    args.argv = argv
    try:
        return args.func(args)
    except (CLIError, ValueError, TypeError) as exc:
        msg = " ".join(str(exc).split())  # one line
        print(f"{_PROG}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{_PROG}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. '| head': the reader has gone, so has the output
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
        return 141
