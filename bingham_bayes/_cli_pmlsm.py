"""The motor identification behind ``bingham-bayes pmlsm identify`` and ``demo``.

Priors (``--prior``), the checks a record must pass before the work, the command line's
one call of :func:`bingham_bayes.pmlsm.identify`, the outputs (written whole or not at
all) and the printed table. Imported only by the commands that identify, so ``--help``
loads none of it; heavy modules are imported inside the functions.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .cli import CLIError

PARAM_NAMES = ("L_d", "L_q", "R", "Psi_PM")
#: Layout of summary.json: 2 adds ``schema_version``, ``checks`` and ``noise_scale`` (the
#: record checked against its noise model); 1 was the unversioned layout before.
SCHEMA_VERSION = 2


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


def _read_prior_file(path: Path):
    where = f"--prior {path}"
    if not path.exists():
        raise CLIError(f"{where}: no such file (--prior takes flat, table-7.1 or a file)")
    if path.is_dir():
        raise CLIError(f"{where}: is a folder, not a prior file")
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
            expected = '{"mean": [4 numbers], "cov": [[4 x 4]] or [4 variances]}'
            raise CLIError(f"{where}: not valid JSON ({exc}); expected {expected}") from None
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
    from .pmlsm.identify import identify

    kw = {"prior": prior.normal, "forgetting": forgetting, "form": form,
          "record_every": record_every, "allow_inconsistent": allow_inconsistent,
          "noise_scale": noise_scale}  # fmt: skip
    n = len(rec)
    cb, close = _progress_bar(n, progress)
    t0 = time.perf_counter()
    try:
        res = identify(rec, joint=joint, progress=cb, **kw)
    except ValueError as exc:
        raise CLIError(f"{source}: {_explain_failure(exc, prior)}") from None
    finally:
        close()
    wall = time.perf_counter() - t0
    return _Identified(res, res.joint, res.joint_error if joint else None, wall)


def _explain_failure(exc: ValueError, prior: _Prior) -> str:
    """Return the package's message with its argument names replaced by the options'."""
    msg = str(exc)
    msg = msg.replace("`noise_cov`", "the noise covariance (--noise-cov or the file's)")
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


def _validate_theta(theta, rec_val, skip: int):
    """Return the validation of ``theta`` on held-out data, or the reason there is none."""
    from .pmlsm.validate import validate

    th = np.asarray(theta, dtype=float)
    if th[0] <= 0 or th[1] <= 0:
        return None, (f"not validated: the estimate has a non-positive inductance "
                      f"(L_d = {th[0]:.4g} H, L_q = {th[1]:.4g} H), so there is no motor "
                      "model to simulate the currents with")  # fmt: skip
    try:
        with np.errstate(all="ignore"):
            vr = validate(th, rec_val, skip=skip)
    except ValueError as exc:
        return None, f"not validated: {exc}"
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
    ident = _identify(rec_id, prior=prior, forgetting=forgetting, form=form,
                      record_every=record_every, joint=joint, progress=progress,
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
        out["validation"] = val
        checks.append(pmchecks.check_validation(
            val["mse_map"], rec.noise_cov, samples=len(rec_val) - skip))  # fmt: skip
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
