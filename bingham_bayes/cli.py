"""The ``bingham-bayes`` command line (also ``python -m bingham_bayes``).

Subcommands
-----------
``demo``
    Simulate the thesis's Tab. 7.1 motor (N = 10001, inputs of eq. 7.24, noise of
    eq. 7.25 times ``--noise-scale``), identify it with PMLSM-RGTLS and print the
    posterior (MAP, sd, 95% intervals vs the truth) and where the plots went.
``bingham-demo``
    The Bingham distribution demo (normaliser, exact sampling, fit).
``pmlsm simulate --output FILE``
    Write a simulated Tab. 7.1 record (CSV + sidecar JSON, or NPZ by suffix) with ``T_s``,
    pole pitch, noise covariance and the true parameters in its metadata.
``pmlsm identify DATA --output DIR``
    Identify ``[L_d, L_q, R, Psi_PM]`` from a record (CSV columns ``i_d, i_q, u_d, u_q, l``
    in A, A, V, V, mm -- see :mod:`bingham_bayes.pmlsm.io`); writes ``summary.json``
    (per parameter ``map``, ``sd``, ``interval95`` in SI units: H, H, Ohm, Wb; plus the
    joint/sandwich posterior and the validation MSE of eq. 7.30) and the plots
    ``trajectory.png`` (Fig. 7.9), ``surrogates.png`` (Fig. 7.8) and
    ``validation.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["main", "build_parser"]

_T_U_IDENT = 17.24e-3  # hold period of the identification inputs, Tab. 7.1 run [s]
_T_U_VALID = 10.2e-3  # hold period of the validation inputs [s]


# ---------------------------------------------------------------------- bingham demo
def _bingham_demo(args: argparse.Namespace) -> int:
    from .distributions.bingham import Bingham

    conc = np.array(args.concentrations, dtype=float)
    dist = Bingham(np.diag(conc))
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


# ---------------------------------------------------------------------- helpers
def _simulate_record(*, seed: int, samples: int, noise_scale: float, T_u: float = _T_U_IDENT):
    from . import pmlsm

    if samples < 3:
        raise ValueError(f"`--samples` must be at least 3; got {samples}")
    if not np.isfinite(noise_scale) or noise_scale < 0:
        raise ValueError(f"`--noise-scale` must be a non-negative number; got {noise_scale}")
    rng = np.random.default_rng(seed)
    params = pmlsm.PMLSMParams.table_7_1()
    u = pmlsm.prgs(samples, T_s=pmlsm.TABLE_7_1_T_S, T_u=T_u, rng=rng)
    return pmlsm.simulate(params, u, T_s=pmlsm.TABLE_7_1_T_S,
                          noise_cov=noise_scale * pmlsm.TABLE_7_1_NOISE_COV, rng=rng)  # fmt: skip


def _numbers(values: list[float] | None, n: tuple[int, ...], name: str) -> np.ndarray | None:
    if values is None:
        return None
    arr = np.asarray(values, dtype=float)
    if arr.size not in n:
        raise ValueError(f"`{name}` takes {' or '.join(map(str, n))} numbers; got {arr.size}")
    return arr


def _progress_bar(total: int, enabled: bool):
    if not enabled:
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=total, unit="sample", unit_scale=True, desc="PMLSM-RGTLS", file=sys.stderr)
    state = {"done": 0}

    def cb(done: int) -> None:
        bar.update(done - state["done"])
        state["done"] = done

    return cb, bar.close


def _print_table(summary: dict, truth: np.ndarray | None, file=None) -> None:
    from .pmlsm.synthesis import THETA_NAMES

    file = sys.stdout if file is None else file
    units = {"L_d": ("uH", 1e6), "L_q": ("uH", 1e6), "R": ("mOhm", 1e3), "Psi_PM": ("mWb", 1e3)}
    head = f"{'':7s}{'truth':>9s} {'MAP':>9s} {'sd':>8s} {'95% interval':>21s}"
    head += f"  {'joint MAP':>9s} {'sd':>8s} {'95% interval':>21s}" if "joint_sd" in summary[
        "L_d"] else ""  # fmt: skip
    print(head, file=file)
    for j, name in enumerate(THETA_NAMES):
        u, f = units[name]
        s = summary[name]
        tv = f"{truth[j] * f:9.3f}" if truth is not None else f"{'-':>9s}"
        lo, hi = s["interval95"]
        cov = ""
        if truth is not None:
            cov = " *" if lo <= truth[j] <= hi else "  "
        line = (f"{name + ' ' + u:7s}"[:7] + f"{tv} {s['map'] * f:9.3f} {s['sd'] * f:8.3f} "
                f"[{lo * f:9.3f},{hi * f:9.3f}]{cov}")  # fmt: skip
        if "joint_sd" in s:
            jl, jh = s["joint_interval95"]
            jc = (" *" if jl <= truth[j] <= jh else "  ") if truth is not None else ""
            line += (f" {s['joint_map'] * f:9.3f} {s['joint_sd'] * f:8.3f} "
                     f"[{jl * f:9.3f},{jh * f:9.3f}]{jc}")  # fmt: skip
        print(line, file=file)
    print("units: L in uH, R in mOhm, Psi_PM in mWb (JSON: SI)"
          + ("; * = interval covers the truth" if truth is not None else ""),
          file=file)  # fmt: skip


def _run_identification(rec, *, prior, forgetting, form, output: Path, plots: bool,
                        validate: bool, split: float, progress: bool, record_every: int,
                        joint: bool, source: str) -> dict:  # fmt: skip
    from .pmlsm.identify import identify, plot_surrogates, plot_trajectory, summarize
    from .pmlsm.validate import validate as validate_theta

    n = len(rec)
    if validate:
        if not 0.0 < split < 1.0:
            raise ValueError(f"`--validation-split` must lie in (0, 1); got {split}")
        n_id = int(round(n * (1.0 - split)))
        if n_id < 3 or n - n_id < 3:
            raise ValueError(f"{n} samples are too few to split for validation; pass --no-validate")
        rec_id, rec_val = rec.slice(0, n_id), rec.slice(n_id, None)
    else:
        rec_id, rec_val = rec, None
    cb, close = _progress_bar(len(rec_id), progress)
    t0 = time.perf_counter()
    try:
        res = identify(rec_id, prior=prior, forgetting=forgetting, form=form,
                             record_every=record_every, joint=joint, progress=cb)  # fmt: skip
    finally:
        close()
    wall = time.perf_counter() - t0
    summary: dict = summarize(res.posterior, res.joint)
    truth = None if rec.params is None else rec.params.theta
    out: dict = {**summary}
    out["prior"] = {"mean": prior.mean.tolist(), "cov": prior.cov.tolist()}
    out["identification"] = {
        "source": source, "samples": len(rec_id), "rows": res.estimator.n_rows,
        "skipped": res.n_skipped, "T_s": rec.T_s, "pole_pitch": rec.pole_pitch,
        "position_unit": rec.position_unit, "noise_cov": rec.noise_cov.tolist(),
        "form": form, "forgetting": forgetting, "wall_s": wall,
        "us_per_sample": 1e6 * wall / max(len(rec_id), 1),
        "algorithm": "PMLSM-RGTLS (thesis Alg. 6, corrected)",
        "joint": "sandwich covariance of both equations' scores (batch means, lag-aware)"
        if joint else None,
    }  # fmt: skip
    if truth is not None:
        out["truth"] = dict(zip(("L_d", "L_q", "R", "Psi_PM"), truth.tolist(), strict=True))
    if rec_val is not None:
        skip = min(100, len(rec_val) - 1)
        v_map = validate_theta(res.posterior.mean, rec_val, skip=skip)
        v_prior = validate_theta(prior.mean, rec_val, skip=skip)
        out["validation"] = {"samples": len(rec_val), "skip": skip,
                             "mse_map": v_map.mse, "mse_prior_mean": v_prior.mse}  # fmt: skip
        if truth is not None:
            out["validation"]["mse_truth"] = validate_theta(truth, rec_val, skip=skip).mse
        if joint and res.joint is not None:
            out["validation"]["mse_joint_map"] = validate_theta(res.joint.mean, rec_val,
                                                              skip=skip).mse  # fmt: skip
    else:
        out["validation"] = None
    output.mkdir(parents=True, exist_ok=True)
    files = []
    if plots:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig = plot_trajectory(res, truth=truth)
        fig.savefig(output / "trajectory.png", dpi=110)
        plt.close(fig)
        fig = plot_surrogates(res, truth=truth)
        fig.savefig(output / "surrogates.png", dpi=110)
        plt.close(fig)
        files += ["trajectory.png", "surrogates.png"]
        if rec_val is not None:
            fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
            for ax, name, meas, sim in ((axes[0], "i_d", rec_val.i_d, v_map.i_d_hat),
                                        (axes[1], "i_q", rec_val.i_q, v_map.i_q_hat)):  # fmt: skip
                ax.plot(rec_val.t, meas, color="C0", lw=0.4, label="measured")
                ax.plot(rec_val.t, sim, color="C3", lw=1.0, label="simulated with MAP")
                ax.set_ylabel(f"{name} [A]")
                ax.grid(alpha=0.3)
            axes[0].legend(fontsize=8)
            axes[1].set_xlabel("time [s]")
            fig.suptitle(f"Validation (held-out {len(rec_val)} samples): MSE {v_map.mse:.4g} A^2")
            fig.tight_layout()
            fig.savefig(output / "validation.png", dpi=110)
            plt.close(fig)
            files.append("validation.png")
    out["plots"] = files
    (output / "summary.json").write_text(json.dumps(out, indent=2) + "\n")
    return out


def _prior_from_args(mean, cov):
    from .distributions.normal import Normal
    from .pmlsm.identify import table_7_1_prior

    default = table_7_1_prior()
    m = default.mean if mean is None else mean
    if cov is None:
        c = default.cov
    elif cov.size == 4:
        c = np.diag(cov)
    else:
        c = cov.reshape(4, 4)
    return Normal(m, c)


# ---------------------------------------------------------------------- commands
def _demo(args: argparse.Namespace) -> int:
    rec = _simulate_record(seed=args.seed, samples=args.samples, noise_scale=args.noise_scale)
    print(f"Simulated the Tab. 7.1 PMLSM: N = {len(rec)} samples at T_s = {rec.T_s * 1e6:g} us, "
          f"voltages N(0, 10 I) held {_T_U_IDENT * 1e3:g} ms (eq. 7.24), noise {args.noise_scale:g}"
          " x eq. 7.25 (position in mm), seed {}".format(args.seed))  # fmt: skip
    out = Path(args.output)
    summary = _run_identification(
        rec, prior=_prior_from_args(None, None), forgetting=1.0, form="midpoint", output=out,
        plots=not args.no_plots, validate=True, split=0.5, progress=not args.no_progress,
        record_every=50, joint=True, source="simulation (demo)",
    )  # fmt: skip
    print("Prior: eq. 7.26, N(1.5 theta, diag(1e-8, 1e-8, 1e-2, 1e-4)); first half identifies, "
          "second half validates")  # fmt: skip
    print("Posterior: PMLSM-RGTLS (Alg. 6) | joint: both equations, lag-aware sandwich covariance")
    _print_table(summary, rec.params.theta)
    v = summary["validation"]
    print(f"Validation MSE (eq. 7.30, mean, A^2): MAP {v['mse_map']:.4g}, joint MAP "
          f"{v['mse_joint_map']:.4g}, prior mean {v['mse_prior_mean']:.4g}, truth "
          f"{v['mse_truth']:.4g}")  # fmt: skip
    ident = summary["identification"]
    print(f"Identification: {ident['samples']} samples in {ident['wall_s']:.2f} s "
          f"({ident['us_per_sample']:.2f} us/sample incl. setup)")  # fmt: skip
    print(f"Summary: {out / 'summary.json'}")
    if summary["plots"]:
        print("Plots: " + ", ".join(str(out / p) for p in summary["plots"]))
    return 0


def _pmlsm_simulate(args: argparse.Namespace) -> int:
    from .pmlsm import io

    rec = _simulate_record(seed=args.seed, samples=args.samples, noise_scale=args.noise_scale,
                           T_u=args.T_u)  # fmt: skip
    path = Path(args.output)
    if path.suffix.lower() == ".npz":
        io.write_npz(rec, path)
        print(f"wrote {path} ({len(rec)} samples, metadata inside)")
    else:
        io.write_csv(rec, path)
        print(f"wrote {path} and {io.sidecar_path(path)} ({len(rec)} samples)")
    return 0


def _pmlsm_identify(args: argparse.Namespace) -> int:
    from .pmlsm import io

    path = Path(args.data)
    if not path.exists():
        raise ValueError(f"{path}: no such file")
    noise = _numbers(args.noise_cov, (25,), "--noise-cov")
    kw = {"T_s": args.Ts, "pole_pitch": args.pole_pitch,
          "noise_cov": None if noise is None else noise.reshape(5, 5)}  # fmt: skip
    rec = io.read_npz(path, **kw) if path.suffix.lower() == ".npz" else io.read_csv(path, **kw)
    if rec.pole_pitch is None:
        raise ValueError(f"{path}: the pole pitch is unknown; pass --pole-pitch (mm)")
    if rec.noise_cov is None:
        raise ValueError(f"{path}: the noise covariance is unknown; pass --noise-cov (25 numbers)")
    prior = _prior_from_args(_numbers(args.prior_mean, (4,), "--prior-mean"),
                             _numbers(args.prior_cov, (4, 16), "--prior-cov"))  # fmt: skip
    out = Path(args.output)
    summary = _run_identification(
        rec, prior=prior, forgetting=args.forgetting, form=args.form, output=out,
        plots=not args.no_plots, validate=not args.no_validate, split=args.validation_split,
        progress=not args.no_progress, record_every=args.record_every, joint=not args.no_joint,
        source=str(path),
    )  # fmt: skip
    _print_table(summary, None if rec.params is None else rec.params.theta)
    if summary["validation"] is not None:
        v = summary["validation"]
        print(f"validation MSE (A^2): MAP {v['mse_map']:.4g}, prior mean {v['mse_prior_mean']:.4g}")
    print(f"wrote {out / 'summary.json'}" + "".join(f", {out / p}" for p in summary["plots"]))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``bingham-bayes`` command.

    Returns
    -------
    argparse.ArgumentParser
        The parser.
    """
    parser = argparse.ArgumentParser(prog="bingham-bayes", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)

    demo = sub.add_parser("demo", help="simulate the Tab. 7.1 motor and identify it (PMLSM-RGTLS)")
    demo.add_argument("--seed", type=int, default=0)
    demo.add_argument("--samples", type=int, default=2 * 10001 - 1,
                      help="simulated samples (first half identifies, second half validates)")
    demo.add_argument("--noise-scale", type=float, default=0.1,
                      help="factor on the eq. 7.25 noise covariance (default 0.1)")
    demo.add_argument("--output", default="demo_output", help="directory for summary and plots")
    demo.add_argument("--no-plots", action="store_true")
    demo.add_argument("--no-progress", action="store_true")
    demo.set_defaults(func=_demo)

    bdemo = sub.add_parser("bingham-demo", help="Bingham distribution demo (normaliser, sampling)")
    bdemo.add_argument("--concentrations", type=float, nargs="+", default=[-60.0, -10.0, 0.0])
    bdemo.add_argument("--n", type=int, default=100_000, help="number of samples")
    bdemo.add_argument("--seed", type=int, default=0)
    bdemo.set_defaults(func=_bingham_demo)

    pm = sub.add_parser("pmlsm", help="permanent-magnet linear motor: simulate / identify")
    pms = pm.add_subparsers(dest="pmlsm_command", required=True)
    sim = pms.add_parser("simulate", help="write a simulated Tab. 7.1 record (CSV or NPZ)")
    sim.add_argument("--output", required=True, help="FILE.csv (+ FILE.json) or FILE.npz")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--samples", type=int, default=10001)
    sim.add_argument("--noise-scale", type=float, default=1.0,
                     help="factor on the eq. 7.25 noise covariance")
    sim.add_argument("--T-u", dest="T_u", type=float, default=_T_U_IDENT,
                     help="hold period of the random voltages [s] (eq. 7.24)")
    sim.set_defaults(func=_pmlsm_simulate)

    idf = pms.add_parser("identify", help="identify [L_d, L_q, R, Psi_PM] from a record")
    idf.add_argument("data", help="record: CSV (columns i_d,i_q,u_d,u_q,l [A,A,V,V,mm]) or NPZ")
    idf.add_argument("--output", required=True, help="directory for summary.json and plots")
    idf.add_argument("--Ts", type=float, default=None, help="sampling period [s] (overrides file)")
    idf.add_argument("--pole-pitch", type=float, default=None,
                     help="pole pitch [mm] (unit of the position column)")
    idf.add_argument("--noise-cov", type=float, nargs=25, default=None, metavar="X",
                     help="5 x 5 noise covariance of [i_d,i_q,u_d,u_q,l], row-major "
                     "(A^2, V^2, mm^2)")
    idf.add_argument("--prior-mean", type=float, nargs=4, default=None, metavar="X",
                     help="prior mean [L_d, L_q, R, Psi_PM] in SI (default eq. 7.26)")
    idf.add_argument("--prior-cov", type=float, nargs="+", default=None, metavar="X",
                     help="prior covariance: 4 variances or 16 entries (SI; default eq. 7.26)")
    idf.add_argument("--forgetting", type=float, default=1.0, help="lambda in (0, 1]")
    idf.add_argument("--form", choices=("midpoint", "euler"), default="midpoint")
    idf.add_argument("--record-every", type=int, default=50, help="trajectory period [samples]")
    idf.add_argument("--validation-split", type=float, default=0.3,
                     help="fraction held out at the end for validation (default 0.3)")
    idf.add_argument("--no-plots", action="store_true")
    idf.add_argument("--no-validate", action="store_true",
                     help="use every sample for identification, no validation")
    idf.add_argument("--no-joint", action="store_true", help="skip the joint/sandwich posterior")
    idf.add_argument("--no-progress", action="store_true")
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
        Exit status (2 for bad input, with the message on stderr).
    """
    parser = build_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"bingham-bayes: error: {exc}", file=sys.stderr)
        return 2
