"""``bingham-bayes pmlsm simulate`` and ``pmlsm identify``, and the identification of ``demo``.

The options of the two motor commands (:func:`add_parser`), their runs
(:func:`pmlsm_simulate`, :func:`pmlsm_identify`), priors (``--prior``), the checks a
record must pass before the work, the command line's one call of
:func:`bingham_bayes.pmlsm.identify`, the outputs (written whole or not at all) and the
printed table. Heavy modules are imported inside the functions, so ``--help`` loads
none of them.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _startup
from ._cli_common import (
    CLIError,
    Parser,
    check_input_file,
    check_output_dir,
    check_output_file,
    forgetting_factor,
    int_at_least,
    nonnegative,
    open_fraction,
    path_text,
    positive,
    real,
    run_provenance,
)

PARAM_NAMES = ("L_d", "L_q", "R", "Psi_PM")
T_U_IDENT = 17.24e-3  # hold period of the identification inputs, Tab. 7.1 run [s]
T_U_VALID = 10.2e-3  # hold period of the validation inputs [s]
#: Layout of summary.json: 2 adds ``schema_version``, ``checks`` and ``noise_scale`` (the
#: record checked against its noise model); 1 was the unversioned layout before.
SCHEMA_VERSION = 2

IDENTIFY_DESCRIPTION = """\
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


# ---------------------------------------------------------------------- priors
@dataclass(frozen=True)
class _Prior:
    kind: str  # "flat", "table-7.1", "file", "options"
    normal: object  # Normal or None
    source: str | None
    description: str

    def to_json(self) -> dict:
        n = self.normal
        return {
            "kind": self.kind,
            "source": self.source,
            "description": self.description,
            "mean": None if n is None else n.mean.tolist(),
            "cov": None if n is None else n.cov.tolist(),
        }


def _normal_prior(mean, cov, where: str):
    """Return a 4-D Normal from a mean and a covariance (4 variances or 4 x 4), or raise."""
    from .distributions.normal import Normal

    try:
        m = np.asarray(mean, dtype=float)
        c = np.asarray(cov, dtype=float)
    except (TypeError, ValueError):
        raise CLIError(f"{where}: `mean` and `cov` must be numbers") from None
    if m.shape != (4,):
        raise CLIError(f"{where}: `mean` must hold 4 numbers [L_d, L_q, R, Psi_PM] (SI); "
                       f"got shape {m.shape}")  # fmt: skip
    if c.shape == (4,):
        if np.any(c <= 0):
            raise CLIError(f"{where}: the 4 variances of `cov` must be positive; got {c.tolist()}")
        c = np.diag(c)
    elif c.shape == (16,):
        c = c.reshape(4, 4)
    if c.shape != (4, 4):
        raise CLIError(f"{where}: `cov` must be 4 variances or a 4 x 4 matrix; got shape {c.shape}")
    try:
        return Normal(m, c)
    except ValueError as exc:
        raise CLIError(f"{where}: {exc}") from None


_PRIOR_JSON = '{"mean": [4 numbers], "cov": [[4 x 4]] or [4 variances]}'


def _read_prior_file(path: Path):
    where = f"--prior {path}"
    check_input_file(path, where, "--prior takes flat, table-7.1 or a JSON or NPZ file")
    allowed = {"mean", "cov"}
    if path.suffix.lower() == ".npz":
        from .pmlsm.io import _npz_array, _open_npz

        try:
            with _open_npz(path) as z:
                keys = set(z.files)
                if keys != allowed:
                    raise CLIError(f"{where}: must hold exactly the arrays 'mean' and 'cov'; "
                                   f"got {sorted(keys)}")  # fmt: skip
                mean, cov = (_npz_array(z, k, path) for k in ("mean", "cov"))
        except ValueError as exc:
            raise CLIError(f"--prior {exc}") from None
        if not all(np.issubdtype(a.dtype, np.number) and not np.iscomplexobj(a)
                   for a in (mean, cov)):  # fmt: skip
            raise CLIError(f"{where}: 'mean' and 'cov' must be real numeric arrays")
    else:
        try:
            text = path.read_bytes().decode("utf-8-sig")
            data = json.loads(text)
        except UnicodeDecodeError:
            raise CLIError(f"{where}: not UTF-8 text; a prior file is JSON or NPZ") from None
        except json.JSONDecodeError as exc:
            raise CLIError(f"{where}: not valid JSON ({exc}); expected {_PRIOR_JSON}") from None
        except RecursionError:
            raise CLIError(f"{where}: its JSON is nested too deeply to read; expected "
                           f"{_PRIOR_JSON}") from None  # fmt: skip
        except OSError as exc:
            raise CLIError(f"{where}: cannot read ({exc.strerror or exc})") from None
        if not isinstance(data, dict) or set(data) != allowed:
            got = sorted(data) if isinstance(data, dict) else type(data).__name__
            raise CLIError(f"{where}: must hold a JSON object with exactly the keys 'mean' and "
                           f"'cov'; got {got}")  # fmt: skip
        mean, cov = data["mean"], data["cov"]
        ok = (isinstance(mean, list) and isinstance(cov, list)
              and all(isinstance(v, int | float) and not isinstance(v, bool)
                      for v in np.asarray(cov, dtype=object).ravel().tolist() + mean))  # fmt: skip
        if not ok:
            raise CLIError(f"{where}: 'mean' and 'cov' must be lists of numbers")
    normal = _normal_prior(mean, cov, where)
    return _Prior("file", normal, str(path), f"normal prior from {path}")


def resolve_prior(args: argparse.Namespace) -> _Prior:
    inline = (args.prior_mean is not None, args.prior_cov is not None)
    if any(inline):
        if not all(inline):
            given, other = ("--prior-mean", "--prior-cov")[:: 1 if inline[0] else -1]
            raise CLIError(f"{given} needs {other} too (together they give a normal prior)")
        if args.prior is not None:
            raise CLIError("give either --prior or --prior-mean with --prior-cov, not both")
        if len(args.prior_cov) not in (4, 16):
            raise CLIError(f"--prior-cov takes 4 variances or 16 entries (4 x 4, row-major); "
                           f"got {len(args.prior_cov)} numbers")  # fmt: skip
        normal = _normal_prior(args.prior_mean, args.prior_cov, "--prior-mean/--prior-cov")
        return _Prior("options", normal, None, "normal prior from --prior-mean / --prior-cov")
    choice = "flat" if args.prior is None else args.prior
    if choice == "flat":
        return _Prior("flat", None, None, "flat (no prior information)")
    if choice in ("table-7.1", "table_7_1"):
        return table_7_1()
    return _read_prior_file(Path(choice))


def table_7_1() -> _Prior:
    from .pmlsm.identify import table_7_1_prior

    return _Prior("table-7.1", table_7_1_prior(), None,
                  "thesis eq. 7.26: N(1.5 theta of the Tab. 7.1 motor, "
                  "diag(1e-8, 1e-8, 1e-2, 1e-4)) -- centred at 1.5 x the thesis motor")  # fmt: skip


# ---------------------------------------------------------------------- identification
@dataclass(frozen=True)
class _Identified:
    result: object  # pmlsm.IdentificationResult
    joint: object  # Normal or None
    joint_reason: str | None
    wall_s: float
    kernel: object  # pmlsm._kernel_cache.KernelSetup


def _surrogate_reason(res, n: int) -> str | None:
    q1, q2 = res.surrogates
    missing = [f"equation {k} ({'[L_d, L_q, R]' if k == 1 else '[L_d, L_q, R, Psi_PM]'})"
               for k, q in ((1, q1), (2, q2)) if q is None]  # fmt: skip
    if not missing:
        return None
    return (f"the surrogate likelihood of voltage {' and '.join(missing)} has no "
            f"positive-definite precision after {n} samples (too little information in "
            "the record for it); a longer or more strongly excited record helps")  # fmt: skip


def _identify(rec, *, prior: _Prior, forgetting: float, form: str, record_every: int,
              joint: bool, progress: bool, source: str, allow_inconsistent: bool = False,
              noise_scale: str = "given") -> _Identified:  # fmt: skip
    """Run :func:`bingham_bayes.pmlsm.identify` (the command line's only call of it).

    The online posterior is the result; the joint posterior of both equations comes with
    it, or the reason it could not be formed (``joint_error``). A refusal of the record
    (too little excitation for the noise, a flat prior the record cannot make proper) is
    raised before or after the work with a message in the command line's terms.
    """
    from .pmlsm._kernel_cache import is_cached, prepare
    from .pmlsm.identify import identify
    from .pmlsm.synthesis import record_covariances

    if not is_cached():  # the record's refusals come before a compilation of tens of s
        _startup.resume_gc()  # compiling makes much cyclic garbage: the collector back first
        try:
            record_covariances(rec.noise_cov, rec, form=form)
        except ValueError as exc:
            raise CLIError(f"{source}: {_explain_failure(exc, prior)}") from None
    # compile (first run of an installation, announced on stderr) or load the compiled
    # kernel before the clock starts: us_per_sample is the identification's alone
    kernel = prepare(announce=sys.stderr)
    _startup.resume_gc()  # the start-up's imports are done (bingham_bayes._startup)
    kw = {"prior": prior.normal, "forgetting": forgetting, "form": form,
          "record_every": record_every, "allow_inconsistent": allow_inconsistent,
          "noise_scale": noise_scale}  # fmt: skip
    n = len(rec)
    cb, close = _progress_bar(n, progress)
    # without a bar the record goes to the kernel in one call (the same numbers as in
    # chunks: the streaming state carries over exactly), with one in chunks between updates
    chunk = _PROGRESS_CHUNK if cb is not None else max(n, 1)
    t0 = time.perf_counter()
    try:
        with _no_overflow(rec, source):
            res = identify(rec, joint=joint, progress=cb, chunk=chunk, **kw)
    except ValueError as exc:
        raise CLIError(f"{source}: {_explain_failure(exc, prior)}") from None
    finally:
        close()
    wall = time.perf_counter() - t0
    return _Identified(res, res.joint, res.joint_error if joint else None, wall, kernel)


# numpy's floating-point warnings: a number left double precision (inf or nan follows)
_FP_WARNINGS = r"(overflow|underflow|invalid value|divide by zero) encountered"


# magnitudes beyond which a record's numbers are taken to be in a wrong unit: their
# squares and products of a few still fit in double precision (about 1e-308 to 1e308)
_TINY, _HUGE = 1e-100, 1e100


@contextlib.contextmanager
def _no_overflow(rec, source: str):
    """Refuse, in plain words, a record whose numbers leave double precision.

    A unit off by many orders of magnitude (``--Ts 1e-300``, a cell of 1e300) makes the
    synthesized measurements overflow: numpy's floating-point warnings become the error,
    raised at the first such operation. A division by zero (or an overflow) in Python's
    own arithmetic is the record's fault only when one of its numbers is that extreme;
    otherwise it is a bug and keeps its traceback.
    """
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("error", message=_FP_WARNINGS, category=RuntimeWarning)
            yield
    except (RuntimeWarning, ArithmeticError) as exc:
        extreme = _extreme_numbers(rec)
        if isinstance(exc, ArithmeticError) and not extreme:
            raise
        what = "a division by zero" if isinstance(exc, ZeroDivisionError) else str(exc)
        msg = f"{source}: the numbers leave double precision during the identification ({what})"
        if extreme:
            msg += (f": {'; '.join(extreme)} -- many orders of magnitude away from a motor's; "
                    "check the unit (--Ts in s, --pole-pitch in mm, --noise-cov in A^2, V^2, "
                    "mm^2; the columns in A, V, mm)")  # fmt: skip
        raise CLIError(msg) from None


def _extreme_numbers(rec) -> list[str]:
    """Describe the numbers of the record of magnitude outside [1e-100, 1e100] (not zeros)."""
    def extreme(v) -> bool:
        return v != 0 and not _TINY <= abs(v) <= _HUGE

    out = []
    if extreme(rec.T_s):
        out.append(f"T_s = {rec.T_s:.3g} s (--Ts or the file's)")
    if rec.pole_pitch is not None and extreme(rec.pole_pitch):
        out.append(f"pole pitch {rec.pole_pitch:.3g} mm (--pole-pitch or the file's)")
    names = ("i_d", "i_q", "u_d", "u_q", "l")
    var = np.diag(rec.noise_cov)
    bad = [f"{c} {v:.3g}" for c, v in zip(names, var, strict=True) if extreme(v)]
    if bad:
        out.append(f"noise variance of {', '.join(bad)} (--noise-cov or the file's)")
    for c in names:
        x = np.abs(np.asarray(getattr(rec, c), dtype=float))
        k = int(np.argmax(x))
        if x[k] > _HUGE:
            out.append(f"{c} of magnitude {x[k]:.3g} at sample {k} (counting from 0)")
    return out


def _explain_failure(exc: ValueError, prior: _Prior) -> str:
    """Return the package's message with its argument names replaced by the options'."""
    msg = str(exc)
    msg = msg.replace("`noise_cov`", "the noise covariance (--noise-cov or the file's)")
    for k, axis in (("1", "d-axis voltage equation (u_d)"), ("2", "q-axis voltage equation (u_q)")):
        msg = msg.replace(f"`Sigma_{k}`", f"the noise covariance of the {axis}, synthesized "
                          "from the noise covariance (--noise-cov or the file's),")  # fmt: skip
    msg = msg.replace("allow_inconsistent=True", "--allow-inconsistent")
    msg = msg.replace("(noise_scale='estimate', --estimate-noise-scale)",
                      "(--estimate-noise-scale)")
    if prior.normal is None:
        msg = msg.replace(
            "pass a proper `prior`",
            "pass a proper prior (--prior FILE, or --prior table-7.1 for the thesis motor)",
        )
    else:
        msg = msg.replace("pass a proper `prior` or use", "use")
    return msg


#: samples per kernel call while a progress bar may be shown (about 20 ms each)
_PROGRESS_CHUNK = 20_000
#: a progress bar appears once the identification is expected to take longer than this
_PROGRESS_AFTER_S = 1.0


def _progress_bar(total: int, enabled: bool):
    """Return the progress callback and its closer; ``(None, no-op)`` when disabled.

    The bar (tqdm, on stderr) appears only when the run is expected to last longer than
    :data:`_PROGRESS_AFTER_S`, judged after the first chunk: a record done in a fraction
    of a second shows none (and tqdm is not imported for it).
    """
    if not enabled or total <= _PROGRESS_CHUNK:
        return None, lambda: None
    state: dict = {"done": 0, "bar": None, "t0": time.perf_counter()}

    def cb(done: int) -> None:
        bar = state["bar"]
        if bar is None:
            elapsed = time.perf_counter() - state["t0"]
            if done >= total or elapsed * total / max(done, 1) <= _PROGRESS_AFTER_S:
                return
            from tqdm import tqdm

            bar = state["bar"] = tqdm(total=total, unit="sample", unit_scale=True,
                                      desc="PMLSM-RGTLS", file=sys.stderr)  # fmt: skip
        bar.update(done - state["done"])
        state["done"] = done

    def close() -> None:
        if state["bar"] is not None:
            state["bar"].close()

    return cb, close


def _validate_theta(theta, rec_val, skip: int):
    """Return the validation of ``theta`` on held-out data, or the reason there is none."""
    from .pmlsm.validate import validate

    th = np.asarray(theta, dtype=float)
    if th[0] <= 0 or th[1] <= 0:
        return None, (f"not validated: the estimate has a non-positive inductance "
                      f"(L_d = {th[0]:.4g} H, L_q = {th[1]:.4g} H), so there is no motor "
                      "model to simulate the currents with")  # fmt: skip
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("error", message=_FP_WARNINGS, category=RuntimeWarning)
            vr = validate(th, rec_val, skip=skip)
    except ValueError as exc:
        return None, f"not validated: {exc}"
    except (RuntimeWarning, ArithmeticError) as exc:
        return None, (f"not validated: simulating the currents with this estimate leaves "
                      f"double precision ({exc or 'a division by zero'})")  # fmt: skip
    if not np.isfinite(vr.mse):
        return None, ("not validated: the simulated currents overflow (electrical time "
                      f"constants L/R of {th[0] / th[2]:.3g} s and {th[1] / th[2]:.3g} s "
                      f"against T_s = {rec_val.T_s:.3g} s)")  # fmt: skip
    return vr, None


def run_identification(rec, *, prior: _Prior, forgetting: float, form: str, output: Path,
                        plots: bool, validate: bool, split: float, progress: bool,
                        record_every: int, joint: bool, source: str,
                        provenance: dict, allow_inconsistent: bool = False,
                        noise_scale: str = "given") -> dict:  # fmt: skip
    from .pmlsm import checks as pmchecks
    from .pmlsm.identify import summarize

    n = len(rec)
    if validate:
        n_id = int(round(n * (1.0 - split)))
        if n_id < 3 or n - n_id < 3:
            raise CLIError(f"{source}: {n} samples are too few to hold out "
                           f"--validation-split {split:g} for validation; pass --no-validate "
                           "or a longer record")  # fmt: skip
        rec_id, rec_val = rec.slice(0, n_id), rec.slice(n_id, None)
    else:
        if n < 3:
            raise CLIError(f"{source}: {n} samples are too few; a record needs at least 3")
        rec_id, rec_val = rec, None
    # the trajectory is only drawn (trajectory.png): without plots none is recorded (the
    # posteriors after the record are the same either way)
    ident = _identify(rec_id, prior=prior, forgetting=forgetting, form=form,
                      record_every=record_every if plots else 0, joint=joint,
                      progress=progress,
                      source=source, allow_inconsistent=allow_inconsistent,
                      noise_scale=noise_scale)  # fmt: skip
    res = ident.result
    summary: dict = summarize(res.posterior, ident.joint)
    plo, phi = res.intervals(0.95)  # short-record safe (sandwich union profile, positive)
    for j, name in enumerate(PARAM_NAMES):
        summary[name]["interval95_profile"] = [float(v) if np.isfinite(v) else None
                                               for v in (plo[j], phi[j])]  # fmt: skip
    truth = None if rec.params is None else rec.params.theta
    out: dict = {"schema_version": SCHEMA_VERSION, **summary}
    q1, q2 = res.surrogates
    out["prior"] = prior.to_json()
    out["joint"] = {
        "formed": ident.joint is not None,
        "reason": ident.joint_reason,
        "method": "sandwich H^-1 J H^-1 of both equations' summed scores, J from the noise "
                  "model sample by sample (lag-aware, streaming)",
    } if joint else None  # fmt: skip
    out["identification"] = {
        "source": source, "samples": len(rec_id), "rows": res.estimator.n_rows,
        "skipped": res.n_skipped, "T_s": rec.T_s, "pole_pitch": rec.pole_pitch,
        "position_unit": rec.position_unit, "noise_cov": rec.noise_cov.tolist(),
        "form": form, "forgetting": forgetting, "wall_s": ident.wall_s,
        "us_per_sample": 1e6 * ident.wall_s / max(len(rec_id), 1),
        # apart from wall_s: compiling the kernel (first run of an installation) or
        # loading the compiled kernel (ahead of time; just in time: numba and its cache)
        "compile_s": ident.kernel.compile_s, "kernel_load_s": ident.kernel.load_s,
        "kernel_form": ident.kernel.form,
        "algorithm": "PMLSM-RGTLS (thesis Alg. 6, corrected): exact B-GTLS MAP of each "
                     "equation's accumulated statistics, lag-aware sandwich covariance",
        "surrogates_used": {"equation_1": q1 is not None, "equation_2": q2 is not None},
        "surrogates_note": _surrogate_reason(res, len(rec_id)),
    }  # fmt: skip
    out["run"] = provenance
    checks = list(res.checks)
    out["noise_scale"] = res.noise_scale
    if truth is not None:
        out["truth"] = dict(zip(PARAM_NAMES, truth.tolist(), strict=True))
    v_map = None
    if rec_val is not None:
        skip = min(100, len(rec_val) - 1)
        val: dict = {"samples": len(rec_val), "skip": skip, "notes": {}}
        candidates = [("mse_map", res.posterior.mean)]
        if prior.normal is not None:
            candidates.append(("mse_prior_mean", prior.normal.mean))
        if truth is not None:
            candidates.append(("mse_truth", truth))
        if ident.joint is not None:
            candidates.append(("mse_joint_map", ident.joint.mean))
        for key, theta in candidates:
            vr, why = _validate_theta(theta, rec_val, skip)
            val[key] = None if vr is None else vr.mse
            if why is not None:
                val["notes"][key] = why
            if key == "mse_map":
                v_map = vr
        band = None
        if v_map is not None:
            from .pmlsm.validate import validation_band

            try:
                with warnings.catch_warnings():
                    warnings.filterwarnings("error", message=_FP_WARNINGS,
                                            category=RuntimeWarning)  # fmt: skip
                    band = validation_band(res, rec_val, skip=skip)
            except (ValueError, RuntimeWarning, ArithmeticError) as exc:
                val["notes"]["band"] = f"no validation band: {exc}"

        if band is not None:

            def fin(xs):  # JSON has no infinity: an unbounded end is null
                return [x if np.isfinite(x) else None for x in xs]

            val["band"] = {"note": fin(band.note), "error": fin(band.error),
                           "floor_mean": band.floor_mean, "floor_sd": band.floor_sd,
                           "replicates": band.replicates}  # fmt: skip
        out["validation"] = val
        checks.append(pmchecks.check_validation(
            val["mse_map"], rec.noise_cov, samples=len(rec_val) - skip, band=band))  # fmt: skip
    else:
        out["validation"] = None
    out["checks"] = [c.to_json() for c in checks]
    out["notes"] = [_note(c) for c in checks if c.failed]
    try:
        pmchecks.raise_if_gross(checks[-1:], allow=allow_inconsistent,
                                option="--allow-inconsistent")  # fmt: skip
    except ValueError as exc:
        raise CLIError(f"{source}: {exc}") from None
    try:
        out["plots"] = _write_outputs(out, res, truth, rec_val, v_map, output, plots)
    except OSError as exc:
        what = exc.filename or output
        raise CLIError(f"--output {output}: cannot write {what} ({exc.strerror or exc}); "
                       "the folder is as it was") from None  # fmt: skip
    return out


def _note(check) -> str:
    """Return a failed check as one plain-words line: name, message, measured, expected."""
    m = "" if check.measured is None else f"; measured {check.measured:.4g}"
    return (f"check {check.name} ({check.severity}): {check.message} (expected: "
            f"{check.expected}{m})")


def _write_outputs(out: dict, res, truth, rec_val, v_map, output: Path, plots: bool) -> list:
    """Write the plots and summary.json into ``output``: all of them or none."""
    from ._atomic import AtomicFiles
    from .pmlsm.identify import plot_surrogates, plot_trajectory

    files: list[str] = []
    with AtomicFiles(make_dirs=True) as group:
        if plots:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            figs = [("trajectory.png", plot_trajectory(res, truth=truth)),
                    ("surrogates.png", plot_surrogates(res, truth=truth))]  # fmt: skip
            if v_map is not None:
                fig, axes = plt.subplots(2, 1, figsize=(10, 5.5), sharex=True)
                panels = ((axes[0], "i_d", rec_val.i_d, v_map.i_d_hat),
                          (axes[1], "i_q", rec_val.i_q, v_map.i_q_hat))  # fmt: skip
                for ax, name, meas, sim in panels:
                    ax.plot(rec_val.t, meas, color="C0", lw=0.4, label="measured")
                    ax.plot(rec_val.t, sim, color="C3", lw=1.0, label="simulated with MAP")
                    ax.set_ylabel(f"{name} [A]")
                    ax.grid(alpha=0.3)
                axes[0].legend(fontsize=8)
                axes[1].set_xlabel("time [s]")
                fig.suptitle(f"Validation (held-out {len(rec_val)} samples): MSE "
                             f"{v_map.mse:.4g} A^2")  # fmt: skip
                fig.tight_layout()
                figs.append(("validation.png", fig))
            try:
                for name, fig in figs:
                    fig.savefig(group.temp(output / name), format="png", dpi=110)
                    files.append(name)
            finally:
                for _, fig in figs:
                    plt.close(fig)
        text = json.dumps({**out, "plots": files}, indent=2) + "\n"
        group.temp(output / "summary.json").write_text(text, encoding="utf-8")
    return files


def output_names(plots: bool, validate: bool) -> list[str]:
    names = ["summary.json"]
    if plots:
        names += ["trajectory.png", "surrogates.png"] + (["validation.png"] if validate else [])
    return names


def print_table(summary: dict, truth: np.ndarray | None, file=None) -> None:
    file = sys.stdout if file is None else file
    units = {"L_d": ("uH", 1e6), "L_q": ("uH", 1e6), "R": ("mOhm", 1e3), "Psi_PM": ("mWb", 1e3)}
    labels = {name: f"{name} {units[name][0]}" for name in PARAM_NAMES}
    w = max(len(s) for s in labels.values()) + 1
    has_joint = "joint_sd" in summary["L_d"]
    head = f"{'':{w}s}{'truth':>9s} {'MAP':>9s} {'sd':>8s} {'95% interval':>21s}"
    if has_joint:
        head += f"    {'joint MAP':>9s} {'sd':>8s} {'95% interval':>21s}"
    print(head, file=file)
    for j, name in enumerate(PARAM_NAMES):
        f = units[name][1]
        s = summary[name]
        tv = f"{truth[j] * f:9.3f}" if truth is not None else f"{'-':>9s}"
        lo, hi = s["interval95"]
        cov = ""
        if truth is not None:
            cov = " *" if lo <= truth[j] <= hi else "  "
        line = (f"{labels[name]:{w}s}{tv} {s['map'] * f:9.3f} {s['sd'] * f:8.3f} "
                f"[{lo * f:9.3f},{hi * f:9.3f}]{cov}")  # fmt: skip
        if has_joint:
            jl, jh = s["joint_interval95"]
            jc = (" *" if jl <= truth[j] <= jh else "  ") if truth is not None else ""
            line += (f"  {s['joint_map'] * f:9.3f} {s['joint_sd'] * f:8.3f} "
                     f"[{jl * f:9.3f},{jh * f:9.3f}]{jc}")  # fmt: skip
        print(line, file=file)
    print("units: L in uH, R in mOhm, Psi_PM in mWb (JSON: SI)"
          + ("; * = interval covers the truth" if truth is not None else ""),
          file=file)  # fmt: skip


def print_profile_intervals(summary: dict, file=None) -> None:
    """Print the short-record safe 95% intervals (``interval95_profile``) in display units."""
    file = sys.stdout if file is None else file
    units = {"L_d": ("uH", 1e6), "L_q": ("uH", 1e6), "R": ("mOhm", 1e3), "Psi_PM": ("mWb", 1e3)}
    parts = []
    for name in PARAM_NAMES:
        lo, hi = summary[name]["interval95_profile"]
        u, f = units[name]
        parts.append(f"{name} [{lo * f:.4g}, {'inf' if hi is None else f'{hi * f:.4g}'}] {u}")
    print("95% intervals safe on short records (sandwich widened by the profile, kept "
          "positive): " + ", ".join(parts), file=file)  # fmt: skip


def print_notes(summary: dict, file=None) -> None:
    file = sys.stdout if file is None else file
    ident = summary["identification"]
    if ident["surrogates_note"]:
        only_prior = not ident["surrogates_used"]["equation_2"]
        extra = "; Psi_PM is known from the prior alone" if only_prior else ""
        print("note: " + ident["surrogates_note"] + extra, file=file)
    j = summary.get("joint")
    if j is not None and not j["formed"]:
        why = j["reason"]
        if why == ident["surrogates_note"]:
            why = "it needs both surrogate likelihoods (see the note above)"
        print(f"joint posterior: not formed: {why}", file=file)
    for note in summary.get("notes", []):
        print(f"note: {note}", file=file)
    v = summary["validation"]
    if v is not None:
        for why in v["notes"].values():
            print(f"validation: {why}", file=file)


# ---------------------------------------------------------------------- commands
def add_parser(sub) -> None:
    """Add ``pmlsm simulate`` and ``pmlsm identify`` to the subparsers ``sub``."""
    raw = argparse.RawDescriptionHelpFormatter
    pm = sub.add_parser("pmlsm", help="permanent-magnet linear motor: pmlsm simulate | identify",
                        description="Permanent-magnet linear motor records: simulate and "
                        "identify.")  # fmt: skip
    pms = pm.add_subparsers(dest="pmlsm_command", required=True, metavar="COMMAND",
                            parser_class=Parser)  # fmt: skip
    sim = pms.add_parser("simulate", help="write a simulated Tab. 7.1 record (CSV or NPZ)",
                         description="Write a simulated record of the thesis's Tab. 7.1 "
                         "motor: FILE.csv with FILE.json beside it, or FILE.npz.")  # fmt: skip
    sim.add_argument("--output", required=True, metavar="FILE", type=path_text,
                     help="FILE.csv (+ FILE.json) or FILE.npz; its folder must exist")
    sim.add_argument("--seed", type=int_at_least(0), default=0,
                     help="seed of the inputs and the noise (default 0)")
    sim.add_argument("--samples", type=int_at_least(3), default=10001,
                     help="number of samples (default 10001: 0.5 s at T_s = 50 us)")
    sim.add_argument("--noise-scale", type=nonnegative, default=1.0,
                     help="factor on the eq. 7.25 noise covariance (default 1)")
    sim.add_argument("--T-u", dest="T_u", type=positive, default=T_U_IDENT, metavar="SECONDS",
                     help=f"hold period of the random voltages [s] (eq. 7.24; default "
                     f"{T_U_IDENT:g})")
    sim.set_defaults(func=pmlsm_simulate)

    idf = pms.add_parser("identify", help="identify [L_d, L_q, R, Psi_PM] from a record",
                         description=IDENTIFY_DESCRIPTION, formatter_class=raw)  # fmt: skip
    idf.add_argument("data", metavar="DATA", type=path_text, nargs="+",  # [fleet] nargs
                     help="record: CSV (columns i_d,i_q,u_d,u_q,l [A,A,V,V,mm]) or NPZ; "
                     "several, or a folder of them: a fleet run (see --scheduler)")
    idf.add_argument("--output", required=True, metavar="DIR", type=path_text,
                     help="folder for summary.json and the plots (created if missing)")
    idf.add_argument("--prior", default=None, metavar="flat|table-7.1|FILE", type=path_text,
                     help="prior over [L_d, L_q, R, Psi_PM] (default flat; see above)")
    idf.add_argument("--Ts", type=positive, default=None, metavar="SECONDS",
                     help="sampling period [s] (overrides the file)")
    idf.add_argument("--pole-pitch", type=positive, default=None, metavar="MM",
                     help="pole pitch [mm] (unit of the position column)")
    idf.add_argument("--noise-cov", type=real, nargs=25, default=None, metavar="X",
                     help="5 x 5 noise covariance of [i_d,i_q,u_d,u_q,l], row-major "
                     "(A^2, V^2, mm^2)")
    idf.add_argument("--prior-mean", type=real, nargs=4, default=None, metavar="X",
                     help="normal prior mean [L_d, L_q, R, Psi_PM] in SI (with --prior-cov)")
    idf.add_argument("--prior-cov", type=real, nargs="+", default=None, metavar="X",
                     help="normal prior covariance: 4 variances or 16 entries (SI; with "
                     "--prior-mean)")
    idf.add_argument("--forgetting", type=forgetting_factor, default=1.0, metavar="LAMBDA",
                     help="forgetting factor in (0, 1] (default 1: none)")
    idf.add_argument("--form", choices=("midpoint", "euler"), default="midpoint",
                     help="synthesized-measurement form (default midpoint)")
    idf.add_argument("--record-every", type=int_at_least(0), default=50, metavar="N",
                     help="trajectory period [samples] of trajectory.png (0: only the "
                     "end; default 50; none is recorded with --no-plots)")
    idf.add_argument("--validation-split", type=open_fraction, default=0.3, metavar="F",
                     help="fraction held out at the end for validation (default 0.3)")
    idf.add_argument("--no-plots", action="store_true")
    idf.add_argument("--no-validate", action="store_true",
                     help="use every sample for identification, no validation")
    idf.add_argument("--no-joint", action="store_true", help="skip the joint/sandwich posterior")
    idf.add_argument("--no-progress", action="store_true",
                     help="no progress bar (one is shown on stderr when the identification "
                     "is expected to take over a second)")
    # record checks and the noise scale (bingham_bayes.pmlsm.checks / .noise_scale)
    idf.add_argument("--allow-inconsistent", action="store_true",
                     help="identify a record that grossly contradicts its noise model or "
                     "units anyway (the failed checks stay in the output as notes)")
    idf.add_argument("--estimate-noise-scale", action="store_true",
                     help="estimate the scale of each voltage equation's noise covariance "
                     "from the record (the noise covariance is then known only up to a "
                     "factor) and widen or narrow the intervals accordingly")
    # the garbage collector stays paused until the kernel is loaded (_identify)
    idf.set_defaults(func=pmlsm_identify, gc_paused_until_kernel=True)


def simulate_record(*, seed: int, samples: int, noise_scale: float, T_u: float = T_U_IDENT):
    from . import pmlsm

    rng = np.random.default_rng(seed)
    params = pmlsm.PMLSMParams.table_7_1()
    u = pmlsm.prgs(samples, T_s=pmlsm.TABLE_7_1_T_S, T_u=T_u, rng=rng)
    return pmlsm.simulate(params, u, T_s=pmlsm.TABLE_7_1_T_S,
                          noise_cov=noise_scale * pmlsm.TABLE_7_1_NOISE_COV, rng=rng)  # fmt: skip


def pmlsm_simulate(args: argparse.Namespace) -> int:
    from .pmlsm import io

    path = Path(args.output)
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".npz"):
        raise CLIError(f"--output {path}: must end in .csv (with a .json sidecar) or .npz")
    check_output_file(path, [] if suffix == ".npz" else [io.sidecar_path(path)])
    rec = simulate_record(seed=args.seed, samples=args.samples, noise_scale=args.noise_scale,
                           T_u=args.T_u)  # fmt: skip
    prov = run_provenance(args.argv, {"simulation": args.seed})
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

    check_input_file(path, str(path), "DATA is a CSV or NPZ record file")
    csv = path.suffix.lower() != ".npz"
    if csv and os.path.lexists(io.sidecar_path(path)) and io.sidecar_path(path) != path:
        side = io.sidecar_path(path)
        check_input_file(side, str(side), f"the metadata of {path.name} is read from a JSON "
                         "file of this name (rename it, or pass the metadata as options)")
    noise = None
    if args.noise_cov is not None:
        try:
            noise = as_noise_cov(np.reshape(args.noise_cov, (5, 5)), "--noise-cov")
        except ValueError as exc:
            raise CLIError(f"{exc} (25 numbers, row-major 5 x 5 over i_d, i_q, u_d, u_q, l)"
                           ) from None  # fmt: skip
    kw = {"T_s": args.Ts, "pole_pitch": args.pole_pitch, "noise_cov": noise}
    try:
        rec = io.read_csv(path, **kw) if csv else io.read_npz(path, **kw)
    except io.MissingMetadataError as exc:
        raise CLIError(str(exc).replace("pass `T_s`", "pass --Ts SECONDS")) from None
    except RecursionError:
        meta = io.sidecar_path(path) if csv else f"{path}: array 'metadata'"
        raise CLIError(f"{meta}: the metadata JSON is nested too deeply to read") from None
    except OSError as exc:
        raise CLIError(f"{exc.filename or path}: cannot read ({exc.strerror or exc})") from None
    if rec.pole_pitch is None:
        raise CLIError(f"{path}: the pole pitch is unknown; pass --pole-pitch (mm)")
    if rec.noise_cov is None:
        raise CLIError(f"{path}: the noise covariance is unknown; pass --noise-cov (25 numbers)")
    if not np.any(rec.noise_cov):
        where = ("--noise-cov: the noise covariance" if noise is not None
                 else f"{path}: the noise covariance of its metadata (noise_cov)")
        raise CLIError(f"{where} is zero; the identification weighs the equations by the "
                       "measurement noise, so give the variances of the noisy channels "
                       "(A^2, V^2, mm^2)")  # fmt: skip
    return rec


def pmlsm_identify(args: argparse.Namespace) -> int:
    from .pmlsm import io

    out = Path(args.output)
    validate = not args.no_validate
    check_output_dir(out, output_names(not args.no_plots, validate))
    prior = resolve_prior(args)
    path = Path(args.data)
    rec = _read_record(path, args)
    try:
        rec_prov = io.read_provenance(path)
    except ValueError:
        rec_prov = None
    # the identification itself draws no random numbers: only the record's seeds
    seeds = {"record": None if rec_prov is None else rec_prov.get("seeds")}
    summary = run_identification(
        rec, prior=prior, forgetting=args.forgetting, form=args.form, output=out,
        plots=not args.no_plots, validate=validate, split=args.validation_split,
        progress=not args.no_progress, record_every=args.record_every, joint=not args.no_joint,
        source=str(path), provenance=run_provenance(args.argv, seeds),
        allow_inconsistent=args.allow_inconsistent,
        noise_scale="estimate" if args.estimate_noise_scale else "given",
    )  # fmt: skip
    print(f"prior: {prior.description}")
    print_table(summary, None if rec.params is None else rec.params.theta)
    print_profile_intervals(summary)
    print_notes(summary)
    v = summary["validation"]
    if v is not None and v["mse_map"] is not None:
        line = f"validation MSE (A^2): MAP {v['mse_map']:.4g}"
        if v.get("mse_prior_mean") is not None:
            line += f", prior mean {v['mse_prior_mean']:.4g}"
        print(line)
    print(f"wrote {out / 'summary.json'}" + "".join(f", {out / p}" for p in summary["plots"]))
    return 0
