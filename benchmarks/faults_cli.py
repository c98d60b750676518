"""Fault campaign of the ``bingham-bayes`` command line.

Every case runs the command through ``bingham_bayes.cli.main(argv)`` in this process
(stdout and stderr captured; an exception escaping ``main`` is a traceback) in a fresh
folder, and is classified:

* ``ok`` -- exit status 0 where success is right, every output complete (``summary.json``
  parses, no temporary files left);
* ``clear error`` -- exit status 2, exactly one line on stderr starting with
  ``bingham-bayes`` and holding ``error:``, naming the option or the path the case is
  about (and the line / array where the case says so), no traceback, and the case's
  folder byte-for-byte as before (inputs and outputs untouched, no temporaries);
* ``wrong`` -- anything else (a traceback, a success where a refusal is right or the
  reverse, a message that names neither option nor path, a changed folder).

* ``stopped`` -- for a SIGTERM sent while the outputs are written: exit status 143, one
  line on stderr naming the signal, the folder byte-for-byte as before (no temporaries).

A case that runs longer than ``CASE_LIMIT_S`` is stopped (SIGALRM) and counted ``wrong``
(a hang).

Classes: bad options, bad / malformed / truncated / binary / directory inputs, unwritable
and file-as-folder outputs, write failures injected half-way (a folder where a file must
go found only at the rename, a full disk while writing, a failing plot, a failing
rename), short or weakly excited records (where a result or a clear refusal are both
right), and ``hostile`` inputs (empty names and names too long for the file system,
JSON nested 100,000 deep, FIFOs and devices as inputs, numbers that leave double
precision, a zero noise covariance, SIGTERM while writing, the leftovers of a killed
run; ``--version`` and ``--help``). Usage::

    python benchmarks/faults_cli.py            # -> benchmarks/results/faults_cli.json
    python benchmarks/faults_cli.py --only short --verbose
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import io
import json
import os
import platform
import shlex
import signal
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from unittest import mock

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import bingham_bayes  # noqa: E402
from bingham_bayes import _atomic, _cli_pmlsm, cli  # noqa: E402
from bingham_bayes.pmlsm import (  # noqa: E402
    CHANNELS,
    TABLE_7_1_NOISE_COV,
    TABLE_7_1_T_S,
    PMLSMParams,
    prgs,
    simulate,
    write_csv,
    write_npz,
)

CLASSES = ("options", "inputs", "outputs", "partial", "short", "good", "hostile")
VERDICTS = ("ok", "clear error", "stopped", "wrong")
CASE_LIMIT_S = 120  # longer is a hang


@dataclass
class Case:
    """One command-line run and what is right for it."""

    name: str
    klass: str
    argv: list[str]  # "{w}" stands for the case's folder
    expect: str  # "ok", "error" or "any" (a result or a clear refusal)
    must: list[str] = field(default_factory=list)  # words the message must hold
    setup: Callable[[Path], None] | None = None
    inject: Callable[[Path], contextlib.AbstractContextManager] | None = None
    chdir: bool = False  # run in the case's folder (where an empty name would write)


# ---------------------------------------------------------------------- fixtures
_CACHE: dict[str, object] = {}


def _record(n: int = 2001, seed: int = 3, scale: float = 0.01, amp: float = 1.0):
    key = f"{n}-{seed}-{scale}-{amp}"
    if key not in _CACHE:
        rng = np.random.default_rng(seed)
        u = amp * prgs(n, T_s=TABLE_7_1_T_S, T_u=17.24e-3, rng=rng)
        _CACHE[key] = simulate(PMLSMParams.table_7_1(), u, T_s=TABLE_7_1_T_S,
                               noise_cov=scale * TABLE_7_1_NOISE_COV, rng=rng)  # fmt: skip
    return _CACHE[key]


def good_csv(w: Path, name: str = "rec.csv", **kw) -> Path:
    p = w / name
    write_csv(_record(**kw), p)
    return p


def good_npz(w: Path, name: str = "rec.npz", **kw) -> Path:
    p = w / name
    write_npz(_record(**kw), p)
    return p


def text_file(name: str, text: str | bytes, *, sidecar: dict | None = None):
    def setup(w: Path) -> None:
        p = w / name
        p.write_bytes(text.encode() if isinstance(text, str) else text)
        if sidecar is not None:
            p.with_suffix(".json").write_text(json.dumps(sidecar))

    return setup


def csv_with_sidecar(mutate: Callable[[dict], object] | None = None, raw: bytes | None = None):
    """A good CSV whose sidecar is ``raw``, or its metadata changed in place by ``mutate``."""

    def setup(w: Path) -> None:
        p = good_csv(w)
        side = p.with_suffix(".json")
        if raw is not None:
            side.write_bytes(raw)
        elif mutate is not None:
            meta = json.loads(side.read_text())
            mutate(meta)
            side.write_text(json.dumps(meta))

    return setup


def npz_arrays(**override):
    def setup(w: Path) -> None:
        rec = _record()
        cols = {c: getattr(rec, c) for c in CHANNELS}
        meta = {"T_s": rec.T_s, "pole_pitch": rec.pole_pitch,
                "noise_cov": rec.noise_cov.tolist()}  # fmt: skip
        arrays = {**cols, "metadata": np.array(json.dumps(meta))}
        for k, v in override.items():
            if v is None:
                arrays.pop(k)
            else:
                arrays[k] = v
        with open(w / "bad.npz", "wb") as fh:
            np.savez(fh, **arrays)

    return setup


def truncated_npz(frac: float):
    def setup(w: Path) -> None:
        p = good_npz(w, "full.npz")
        raw = p.read_bytes()
        (w / "bad.npz").write_bytes(raw[: int(len(raw) * frac)])
        p.unlink()

    return setup


def both(*setups):
    def setup(w: Path) -> None:
        for s in setups:
            s(w)

    return setup


def mkdir(*names: str):
    def setup(w: Path) -> None:
        for n in names:
            (w / n).mkdir(parents=True)

    return setup


def old_output(*dirs: str):
    """An output folder holding a user's earlier results (which must survive a failure)."""

    def setup(w: Path) -> None:
        out = w / "out"
        out.mkdir()
        for name in ("trajectory.png", "surrogates.png", "validation.png", "summary.json"):
            (out / name).write_bytes(f"the user's old {name}".encode())
        (out / "notes.txt").write_text("keep me")
        for d in dirs:
            (out / d).unlink()
            (out / d).mkdir()

    return setup


# ---------------------------------------------------------------------- injections
def denied(folder_name: str):
    """``folder_name`` cannot be written (real permissions, or mkstemp refused as root)."""

    @contextlib.contextmanager
    def ctx(w: Path):
        target = (w / folder_name).resolve()
        if os.geteuid() != 0:
            target.chmod(0o555)
            try:
                yield
            finally:
                target.chmod(0o755)
            return
        real = _atomic.tempfile.mkstemp

        def mkstemp(*args, dir=None, **kwargs):  # noqa: A002
            if dir is not None and Path(dir).resolve() == target:
                raise PermissionError(13, "Permission denied", str(dir))
            return real(*args, dir=dir, **kwargs)

        with mock.patch.object(_atomic.tempfile, "mkstemp", mkstemp):
            yield

    return ctx


def folder_appears_at_rename(name: str):
    """``name`` is a folder at the rename although the early check passed."""

    @contextlib.contextmanager
    def ctx(w: Path):
        with mock.patch.object(_cli_pmlsm, "check_output_dir", lambda *a: None):
            yield

    return ctx


def disk_full_on_summary(w: Path):
    real = json.dumps

    def dumps(obj, *args, **kwargs):
        if isinstance(obj, dict) and "identification" in obj:
            raise OSError(28, "No space left on device")
        return real(obj, *args, **kwargs)

    return mock.patch.object(_cli_pmlsm.json, "dumps", dumps)


def second_plot_fails(w: Path):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    real = Figure.savefig
    calls = {"n": 0}

    def savefig(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError(5, "Input/output error")
        return real(self, *args, **kwargs)

    return mock.patch.object(Figure, "savefig", savefig)


def second_rename_fails(w: Path):
    real = os.replace
    calls = {"n": 0}

    def replace(src, dst):
        if str(src).endswith(".tmp"):
            calls["n"] += 1
            if calls["n"] == 2:
                raise OSError(5, "Input/output error", str(dst))
        return real(src, dst)

    return mock.patch.object(_atomic.os, "replace", replace)


def sidecar_write_fails(w: Path):
    from bingham_bayes.pmlsm import io as pio

    real = pio.json.dumps

    def dumps(obj, *args, **kwargs):
        if isinstance(obj, dict) and "channels" in obj and kwargs.get("indent"):
            raise OSError(28, "No space left on device")
        return real(obj, *args, **kwargs)

    return mock.patch.object(pio.json, "dumps", dumps)


# ---------------------------------------------------------------------- the cases
ID = ["pmlsm", "identify"]
FAST = ["--no-progress", "--no-plots"]
EQ_727 = [0.3162, 0.37, 0, 0, 0, 0.37, 0.3162, 0, 0, 0, 0, 0, 0.1802, 0, 0,
          0, 0, 0, 0.1802, 0, 0, 0, 0, 0, 8.4853e-6]  # fmt: skip
GOOD_COV = [str(x) for x in np.diag([12.0, 12.0, 0.05, 0.05, 1e-4]).ravel()]
HEADER = "i_d,i_q,u_d,u_q,l\n"


def _options() -> list[Case]:
    rec = both(lambda w: good_csv(w))
    idf = [*ID, "{w}/rec.csv", "--output", "{w}/out", *FAST]
    cases = []
    for opt, vals in {"--Ts": ["0", "-1", "nan", "abc", "inf"],
                      "--pole-pitch": ["0", "-3", "x"],
                      "--forgetting": ["0", "1.5", "nan"],
                      "--validation-split": ["0", "1", "-0.2"],
                      "--record-every": ["-1", "1.5"],
                      "--form": ["foo"]}.items():  # fmt: skip
        for v in vals:
            cases.append(Case(f"identify {opt} {v}", "options", [*idf, opt, v], "error",
                              [opt], rec))  # fmt: skip
    cov_nan = list(GOOD_COV)
    cov_nan[3] = "nan"
    cov_asym = list(GOOD_COV)
    cov_asym[1] = "1.0"
    cases += [
        Case("identify --noise-cov 24 numbers", "options",
             [*idf, "--noise-cov", *GOOD_COV[:24]], "error", ["--noise-cov"], rec),
        Case("identify --noise-cov eq. 7.27 (indefinite)", "options",
             [*idf, "--noise-cov", *map(str, EQ_727)], "error", ["--noise-cov"], rec),
        Case("identify --noise-cov with nan", "options", [*idf, "--noise-cov", *cov_nan],
             "error", ["--noise-cov"], rec),
        Case("identify --noise-cov asymmetric", "options", [*idf, "--noise-cov", *cov_asym],
             "error", ["--noise-cov"], rec),
        Case("identify --prior-mean 3 numbers", "options",
             [*idf, "--prior-mean", "1", "2", "3"], "error", ["--prior-mean"], rec),
        Case("identify --prior-mean alone", "options",
             [*idf, "--prior-mean", "1", "2", "3", "4"], "error", ["--prior-mean"], rec),
        Case("identify --prior-cov alone", "options",
             [*idf, "--prior-cov", "1", "1", "1", "1"], "error", ["--prior-cov"], rec),
        Case("identify --prior-cov 2 numbers", "options",
             [*idf, "--prior-mean", "1", "2", "3", "4", "--prior-cov", "1", "2"], "error",
             ["--prior-cov"], rec),
        Case("identify --prior-cov indefinite", "options",
             [*idf, "--prior-mean", "1", "2", "3", "4", "--prior-cov",
              *"1 2 0 0 2 1 0 0 0 0 1 0 0 0 0 1".split()], "error", ["--prior"], rec),
        Case("identify --prior and --prior-mean", "options",
             [*idf, "--prior", "flat", "--prior-mean", "1", "2", "3", "4", "--prior-cov",
              "1", "1", "1", "1"], "error", ["--prior"], rec),
        Case("identify unknown option", "options", [*idf, "--foo"], "error", ["--foo"], rec),
        Case("identify without --output", "options", [*ID, "{w}/rec.csv"], "error",
             ["--output"], rec),
        Case("identify without DATA", "options", [*ID, "--output", "{w}/out"], "error",
             ["DATA"], rec),
        Case("simulate --samples 2", "options",
             ["pmlsm", "simulate", "--output", "{w}/x.csv", "--samples", "2"], "error",
             ["--samples"]),
        Case("simulate --samples x", "options",
             ["pmlsm", "simulate", "--output", "{w}/x.csv", "--samples", "x"], "error",
             ["--samples"]),
        Case("simulate --seed -1", "options",
             ["pmlsm", "simulate", "--output", "{w}/x.csv", "--seed", "-1"], "error",
             ["--seed"]),
        Case("simulate --noise-scale -1", "options",
             ["pmlsm", "simulate", "--output", "{w}/x.csv", "--noise-scale", "-1"], "error",
             ["--noise-scale"]),
        Case("simulate --noise-scale nan", "options",
             ["pmlsm", "simulate", "--output", "{w}/x.csv", "--noise-scale", "nan"], "error",
             ["--noise-scale"]),
        Case("simulate --T-u 0", "options",
             ["pmlsm", "simulate", "--output", "{w}/x.csv", "--T-u", "0"], "error", ["--T-u"]),
        Case("demo --samples 3", "options", ["demo", "--samples", "3", "--output", "{w}/o"],
             "error", ["--samples"]),
        Case("demo --noise-scale -1", "options",
             ["demo", "--noise-scale", "-1", "--output", "{w}/o"], "error", ["--noise-scale"]),
        Case("demo --seed x", "options", ["demo", "--seed", "x", "--output", "{w}/o"], "error",
             ["--seed"]),
        Case("bingham-demo --concentrations nan 0", "options",
             ["bingham-demo", "--concentrations", "nan", "0"], "error", ["--concentrations"]),
        Case("bingham-demo --concentrations 5", "options",
             ["bingham-demo", "--concentrations", "5"], "error", ["--concentrations"]),
        Case("bingham-demo --concentrations 1e300 0", "options",
             ["bingham-demo", "--concentrations", "1e300", "0"], "error", ["--concentrations"]),
        Case("bingham-demo --n 0", "options", ["bingham-demo", "--n", "0"], "error", ["--n"]),
        Case("bingham-demo --seed -1", "options", ["bingham-demo", "--seed", "-1"], "error",
             ["--seed"]),
        Case("unknown command", "options", ["frobnicate"], "error", ["frobnicate"]),
    ]  # fmt: skip
    prior_files = {
        "notjson.json": "{mean",
        "keys.json": json.dumps({"mean": [1, 2, 3, 4], "sd": [1, 1, 1, 1]}),
        "short.json": json.dumps({"mean": [1, 2, 3], "cov": [1, 1, 1]}),
        "indef.json": json.dumps({"mean": [1, 2, 3, 4],
                                  "cov": [[1, 2, 0, 0], [2, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}),
        "negvar.json": json.dumps({"mean": [1, 2, 3, 4], "cov": [1, -1, 1, 1]}),
        "strings.json": json.dumps({"mean": ["a", 2, 3, 4], "cov": [1, 1, 1, 1]}),
        "list.json": "[1, 2]",
        "latin1.json": b'{"mean": [1, 2, 3, 4], "cov": [1, 1, 1, 1], "n": "\xb5"}',
    }  # fmt: skip
    for name, text in prior_files.items():
        where = f"{{w}}/{name}"
        cases.append(Case(f"identify --prior {name}", "options", [*idf, "--prior", where],
                          "error", ["--prior", where], both(rec, text_file(name, text))))
    cases += [
        Case("identify --prior missing file", "options", [*idf, "--prior", "{w}/nope.json"],
             "error", ["--prior", "{w}/nope.json"], rec),
        Case("identify --prior folder", "options", [*idf, "--prior", "{w}/pd"], "error",
             ["--prior", "{w}/pd"], both(rec, mkdir("pd"))),
        Case("identify --prior npz without cov", "options", [*idf, "--prior", "{w}/p.npz"],
             "error", ["--prior", "{w}/p.npz"],
             both(rec, lambda w: np.savez(w / "p.npz", mean=np.zeros(4)))),
        Case("identify --prior npz object arrays", "options", [*idf, "--prior", "{w}/p.npz"],
             "error", ["--prior", "{w}/p.npz", "'mean'"],
             both(rec, lambda w: np.savez(w / "p.npz", mean=np.array([1, None, 3, 4]),
                                          cov=np.eye(4)))),
        Case("identify --prior random bytes .npz", "options", [*idf, "--prior", "{w}/p.npz"],
             "error", ["--prior", "{w}/p.npz"],
             both(rec, text_file("p.npz", np.random.default_rng(5).bytes(999)))),
    ]  # fmt: skip
    return cases


def _inputs() -> list[Case]:
    idf = [*ID, "{w}/bad.csv", "--output", "{w}/out", *FAST, "--Ts", "5e-5", "--pole-pitch",
           "30", "--noise-cov", *GOOD_COV]  # fmt: skip
    idn = [*ID, "{w}/bad.npz", "--output", "{w}/out", *FAST]
    row = "1,2,3,4,5\n"
    csvs = {
        "empty file": ("", ["line 1"]),
        "header only": (HEADER, ["no data lines"]),
        "missing column": ("i_d,i_q,u_d,u_q\n1,2,3,4\n", ["line 1", "'l'"]),
        "unknown column": ("i_d,i_q,u_d,u_q,l,speed\n1,2,3,4,5,6\n", ["line 1", "'speed'"]),
        "repeated column": ("i_d,i_q,u_d,u_q,l,i_d\n1,2,3,4,5,6\n", ["line 1", "'i_d'"]),
        "text cell": (HEADER + row + "1,2,x,4,5\n", ["line 3", "'u_d'"]),
        "empty cell": (HEADER + row + "1,2,,4,5\n", ["line 3", "'u_d'"]),
        "nan cell": (HEADER + row + "1,nan,3,4,5\n", ["line 3", "'i_q'"]),
        "inf cell": (HEADER + row + "1,2,3,inf,5\n", ["line 3", "'u_q'"]),
        "short row": (HEADER + row + "1,2,3\n", ["line 3"]),
        "long row": (HEADER + row + "1,2,3,4,5,6\n", ["line 3"]),
        "partial truth": ("i_d,i_q,u_d,u_q,l,i_d_true\n1,2,3,4,5,6\n", ["line 1", "truth"]),
        "semicolons": ("i_d;i_q;u_d;u_q;l\n1;2;3;4;5\n", ["line 1"]),
        "decimal commas": (HEADER + '"1,5",2,3,4,5\n', ["line 2"]),
        "non-UTF-8": ((HEADER + row + "1,2,3,4,5 \xb5m\n").encode("latin-1"), ["line 3"]),
        "UTF-16": ((HEADER + row).encode("utf-16"), ["line 1"]),
        "random bytes": (np.random.default_rng(1).bytes(4000), ["line"]),
        "NUL byte": ((HEADER + row + "1,2\x00,3,4,5\n").encode(), ["line 3"]),
        "huge field": (HEADER + row + '1,"' + "9" * 200_000 + '",3,4,5\n', ["line 3"]),
        "npz bytes named .csv": (None, ["line"]),
    }  # fmt: skip
    cases = []
    def npz_as_csv(w):
        good_npz(w, "x.npz").rename(w / "bad.csv")

    for name, (text, words) in csvs.items():
        setup = text_file("bad.csv", text) if text is not None else npz_as_csv
        cases.append(Case(f"CSV: {name}", "inputs", idf, "error", ["{w}/bad.csv", *words],
                          setup))  # fmt: skip
    ok_csvs = {
        "BOM": b"\xef\xbb\xbf" + (HEADER + row * 400).encode(),
        "CRLF": (HEADER + row * 400).replace("\n", "\r\n").encode(),
    }
    for name, raw in ok_csvs.items():
        # a constant record: readable, then refused or identified, never a traceback
        cases.append(Case(f"CSV: {name} (readable)", "inputs", [*idf, "--no-validate"], "any",
                          ["{w}/bad.csv"], text_file("bad.csv", raw)))  # fmt: skip
    side = [*ID, "{w}/rec.csv", "--output", "{w}/out", *FAST]
    sidecars = {
        "bad JSON": (None, b"{not json", ["rec.json", "JSON"]),
        "JSON list": (None, b"[1, 2]", ["rec.json", "object"]),
        "non-UTF-8": (None, b'{"T_s": 5e-05, "x": "\xb5"}', ["rec.json", "UTF-8"]),
        "T_s string": (lambda m: m.update(T_s="fast"), None, ["rec.json", "`T_s`"]),
        "T_s negative": (lambda m: m.update(T_s=-1.0), None, ["rec.json", "T_s"]),
        "noise_cov indefinite": (lambda m: m.update(noise_cov=(np.diag(EQ_727[::6]) + np.diag(
            [0.37, 0, 0, 0], 1) + np.diag([0.37, 0, 0, 0], -1)).tolist()), None,
            ["rec.json", "noise_cov"]),
        "noise_cov 4x4": (lambda m: m.update(noise_cov=np.eye(4).tolist()), None,
                          ["rec.json", "noise_cov"]),
        "noise_cov number": (lambda m: m.update(noise_cov=3.0), None, ["rec.json", "noise_cov"]),
        "params bad kind": (lambda m: m["params"].update(kind="robot"), None,
                            ["rec.json", "params"]),
        "params missing field": (lambda m: m["params"].pop("L_d") and None, None,
                                 ["rec.json", "params"]),
        "pole_pitch zero": (lambda m: m.update(pole_pitch=0), None, ["rec.json", "pole_pitch"]),
        "position_unit inch": (lambda m: m.update(position_unit="inch"), None,
                               ["rec.json", "position_unit"]),
        "empty (T_s from column t)": (None, b"{}", ["rec.csv", "--pole-pitch"]),
        "no pole pitch": (lambda m: m.pop("pole_pitch"), None, ["rec.csv", "--pole-pitch"]),
        "no noise cov": (lambda m: m.pop("noise_cov"), None, ["rec.csv", "--noise-cov"]),
        "no T_s, no column t": (None, None, ["bad.csv", "--Ts"]),
    }  # fmt: skip
    for name, (mut, raw, words) in sidecars.items():
        words = [w.replace("rec.", "{w}/rec.").replace("bad.", "{w}/bad.") for w in words]
        if mut is None and raw is None:  # a bare CSV without t and without sidecar
            argv = [*ID, "{w}/bad.csv", "--output", "{w}/out", *FAST]
            setup = text_file("bad.csv", HEADER + row * 50)
        else:
            argv, setup = side, csv_with_sidecar(mut, raw)
        cases.append(Case(f"sidecar: {name}", "inputs", argv, "error", words, setup))
    def sidecar_folder(w):
        good_csv(w)
        (w / "rec.json").unlink()
        (w / "rec.json").mkdir()

    cases.append(Case("sidecar: a folder", "inputs", side, "error", ["{w}/rec.json"],
                      sidecar_folder))
    cases.append(Case("CSV: t not uniform, no sidecar", "inputs",
                      [*ID, "{w}/bad.csv", "--output", "{w}/out", *FAST],
                      "error", ["{w}/bad.csv", "--Ts"],
                      text_file("bad.csv", "t,i_d,i_q,u_d,u_q,l\n0,1,2,3,4,5\n1,1,2,3,4,5\n"
                                           "3,1,2,3,4,5\n")))  # fmt: skip
    npzs = {
        "truncated 50%": (truncated_npz(0.5), ["damaged or truncated"]),
        "truncated 90%": (truncated_npz(0.9), []),
        "truncated to 30 bytes": (truncated_npz(0.0005), []),
        "zero bytes": (text_file("bad.npz", b""), []),
        "random bytes": (text_file("bad.npz", np.random.default_rng(2).bytes(3000)),
                         ["not an NPZ"]),
        "a CSV named .npz": (text_file("bad.npz", HEADER + row), ["not an NPZ"]),
        "single .npy": (lambda w: np.save(open(w / "bad.npz", "wb"), np.zeros(3)),
                        ["single array"]),
        "object array": (npz_arrays(u_d=np.array([1.0, None], dtype=object)), ["'u_d'"]),
        "complex array": (npz_arrays(i_q=np.ones(2001) + 1j), ["'i_q'"]),
        "2-D array": (npz_arrays(l=np.ones((2001, 2))), ["'l'"]),
        "string array": (npz_arrays(i_d=np.array(["a"] * 2001)), ["'i_d'"]),
        "bool array": (npz_arrays(i_d=np.ones(2001, bool)), ["'i_d'"]),
        "missing array": (npz_arrays(l=None), ["'l'"]),
        "extra array": (npz_arrays(speed=np.ones(3)), ["'speed'"]),
        "lengths differ": (npz_arrays(l=np.ones(2000)), ["`l`"]),
        "non-finite": (npz_arrays(u_q=np.r_[np.ones(5), np.inf, np.ones(1995)]),
                       ["'u_q'", "index 5"]),
        "metadata numbers": (npz_arrays(metadata=np.ones(3)), ["'metadata'"]),
        "metadata bad JSON": (npz_arrays(metadata=np.array("{x")), ["'metadata'"]),
        "metadata list": (npz_arrays(metadata=np.array("[1]")), ["'metadata'"]),
        "metadata object": (npz_arrays(metadata=np.array({"a": 1}, dtype=object)),
                            ["'metadata'"]),
    }  # fmt: skip
    for name, (setup, words) in npzs.items():
        cases.append(Case(f"NPZ: {name}", "inputs", idn, "error", ["{w}/bad.npz", *words],
                          setup))  # fmt: skip
    cases += [
        Case("DATA is a folder", "inputs", [*ID, "{w}/d.csv", "--output", "{w}/out", *FAST],
             "error", ["{w}/d.csv", "folder"], mkdir("d.csv")),
        Case("DATA is missing", "inputs", [*ID, "{w}/no.csv", "--output", "{w}/out", *FAST],
             "error", ["{w}/no.csv"]),
        Case("DATA folder named .npz", "inputs",
             [*ID, "{w}/d.npz", "--output", "{w}/out", *FAST], "error", ["{w}/d.npz"],
             mkdir("d.npz")),
    ]  # fmt: skip
    return cases


def _outputs() -> list[Case]:
    rec = lambda w: good_csv(w)  # noqa: E731
    idf = [*ID, "{w}/rec.csv", "--no-progress"]

    def taken(name="taken"):
        return lambda w: (w / name).write_text("user data")

    return [
        Case("identify --output a file", "outputs", [*idf, "--output", "{w}/taken"], "error",
             ["--output", "{w}/taken"], both(rec, taken())),
        Case("identify --output FILE/sub", "outputs", [*idf, "--output", "{w}/taken/sub"],
             "error", ["--output", "{w}/taken/sub"], both(rec, taken())),
        Case("identify --output unwritable", "outputs", [*idf, "--output", "{w}/ro"], "error",
             ["--output", "{w}/ro"], both(rec, mkdir("ro")), denied("ro")),
        Case("identify --output new under unwritable", "outputs",
             [*idf, "--output", "{w}/ro/new"], "error", ["--output", "{w}/ro/new"],
             both(rec, mkdir("ro")), denied("ro")),
        Case("identify summary.json is a folder", "outputs", [*idf, "--output", "{w}/out"],
             "error", ["--output", "summary.json"], both(rec, old_output("summary.json"))),
        Case("identify trajectory.png is a folder", "outputs", [*idf, "--output", "{w}/out"],
             "error", ["--output", "trajectory.png"], both(rec, old_output("trajectory.png"))),
        Case("identify validation.png is a folder", "outputs", [*idf, "--output", "{w}/out"],
             "error", ["--output", "validation.png"], both(rec, old_output("validation.png"))),
        Case("demo --output a file", "outputs", ["demo", "--output", "{w}/taken"], "error",
             ["--output", "{w}/taken"], taken()),
        Case("simulate --output nodir/x.csv", "outputs",
             ["pmlsm", "simulate", "--output", "{w}/nodir/x.csv"], "error",
             ["--output", "{w}/nodir/x.csv"]),
        Case("simulate --output FILE/x.csv", "outputs",
             ["pmlsm", "simulate", "--output", "{w}/taken/x.csv"], "error",
             ["--output", "{w}/taken/x.csv"], taken()),
        Case("simulate --output a folder", "outputs",
             ["pmlsm", "simulate", "--output", "{w}/d.csv"], "error", ["--output", "{w}/d.csv"],
             mkdir("d.csv")),
        Case("simulate --output x.txt", "outputs", ["pmlsm", "simulate", "--output", "{w}/x.txt"],
             "error", ["--output", "{w}/x.txt"]),
        Case("simulate sidecar is a folder", "outputs",
             ["pmlsm", "simulate", "--output", "{w}/x.csv"], "error", ["--output", "{w}/x.json"],
             mkdir("x.json")),
        Case("simulate --output unwritable", "outputs",
             ["pmlsm", "simulate", "--output", "{w}/ro/x.npz"], "error",
             ["--output", "{w}/ro/x.npz"], mkdir("ro"), denied("ro")),
    ]  # fmt: skip


def _partial() -> list[Case]:
    rec = lambda w: good_csv(w)  # noqa: E731
    idf = [*ID, "{w}/rec.csv", "--no-progress", "--output", "{w}/out"]
    return [
        Case("summary.json folder found only at the rename", "partial", idf, "error",
             ["--output", "summary.json"], both(rec, old_output("summary.json")),
             folder_appears_at_rename("summary.json")),
        Case("disk full while writing summary.json", "partial", idf, "error",
             ["--output", "{w}/out", "No space left"], both(rec, old_output()),
             disk_full_on_summary),
        Case("second plot fails", "partial", idf, "error", ["--output", "{w}/out"],
             both(rec, old_output()), second_plot_fails),
        Case("second rename fails", "partial", idf, "error", ["--output", "{w}/out"],
             both(rec, old_output()), second_rename_fails),
        Case("failure in a new nested output folder", "partial",
             [*ID, "{w}/rec.csv", "--no-progress", "--no-plots", "--output", "{w}/a/b/c"],
             "error", ["--output", "{w}/a/b/c"], rec, disk_full_on_summary),
        Case("simulate: sidecar write fails", "partial",
             ["pmlsm", "simulate", "--output", "{w}/x.csv", "--samples", "50"], "error",
             ["--output", "{w}/x.csv"],
             lambda w: ((w / "x.csv").write_text("old"), (w / "x.json").write_text("{}")),
             sidecar_write_fails),
        Case("simulate: rename of the sidecar fails", "partial",
             ["pmlsm", "simulate", "--output", "{w}/x.csv", "--samples", "50"], "error",
             ["--output", "{w}/x.csv"],
             lambda w: ((w / "x.csv").write_text("old"), (w / "x.json").write_text("{}")),
             second_rename_fails),
    ]  # fmt: skip


def _short() -> list[Case]:
    cases = []
    for n in (3, 4, 5, 8, 10, 20, 50, 100, 300, 1000, 3000):
        for seed in (0, 1):
            for prior in ("flat", "table-7.1"):
                def setup(w, n=n, seed=seed):
                    write_csv(_record(n=n, seed=seed, scale=1.0), w / "rec.csv")

                cases.append(Case(f"N={n} seed={seed} --prior {prior}", "short",
                                  [*ID, "{w}/rec.csv", "--output", "{w}/out", *FAST,
                                   "--prior", prior], "any", ["{w}/rec.csv"], setup))  # fmt: skip
    for amp in (0.01, 0.001):
        for n in (5, 50, 500):
            def setup(w, n=n, amp=amp):
                write_csv(_record(n=n, seed=0, scale=1.0, amp=amp), w / "rec.csv")

            cases.append(Case(f"weak inputs x{amp} N={n}", "short",
                              [*ID, "{w}/rec.csv", "--output", "{w}/out", *FAST, "--no-validate",
                               "--prior", "table-7.1"], "any", ["{w}/rec.csv"], setup))  # fmt: skip

    def zeros(w):
        (w / "rec.csv").write_text(HEADER + "0,0,0,0,0\n" * 500)

    cases.append(Case("all-zero record", "short",
                      [*ID, "{w}/rec.csv", "--output", "{w}/out", *FAST, "--Ts", "5e-5",
                       "--pole-pitch", "30", "--noise-cov", *GOOD_COV], "any", ["{w}/rec.csv"],
                      zeros))  # fmt: skip
    def tiny(w):  # the record of tests/test_cli.py::test_too_little_excitation_says_...
        u = 0.01 * prgs(5, T_s=TABLE_7_1_T_S, T_u=17.24e-3, rng=0)
        rec = simulate(PMLSMParams.table_7_1(), u, T_s=TABLE_7_1_T_S,
                       noise_cov=TABLE_7_1_NOISE_COV, rng=10)  # fmt: skip
        write_csv(rec, w / "rec.csv")

    cases.append(Case("tiny excitation N=5", "short",
                      [*ID, "{w}/rec.csv", "--output", "{w}/out", *FAST, "--no-validate",
                       "--prior", "table-7.1"], "error", ["{w}/rec.csv", "excitation"],
                      tiny))  # fmt: skip
    return cases


def _good() -> list[Case]:
    return [
        Case("identify a good CSV", "good",
             [*ID, "{w}/rec.csv", "--output", "{w}/out", "--no-progress"], "ok", [],
             lambda w: good_csv(w)),
        Case("identify a good NPZ, table-7.1", "good",
             [*ID, "{w}/rec.npz", "--output", "{w}/out", *FAST, "--prior", "table-7.1"], "ok",
             [], lambda w: good_npz(w)),
        Case("identify into an old output folder", "good",
             [*ID, "{w}/rec.csv", "--output", "{w}/out", "--no-progress"], "ok", [],
             both(lambda w: good_csv(w), old_output())),
        Case("simulate CSV", "good", ["pmlsm", "simulate", "--output", "{w}/x.csv",
                                      "--samples", "100"], "ok", []),
        Case("simulate NPZ", "good", ["pmlsm", "simulate", "--output", "{w}/x.npz",
                                      "--samples", "100"], "ok", []),
        Case("demo", "good", ["demo", "--samples", "2001", "--no-plots", "--no-progress",
                              "--output", "{w}/o"], "ok", []),
        Case("bingham-demo", "good", ["bingham-demo", "--n", "500"], "ok", []),
    ]  # fmt: skip


# ---------------------------------------------------------------------- hostile
class Unprotected(Exception):
    """SIGTERM would have ended the process on the spot, leaving its temporary files."""


def sigterm_on_second_plot(w: Path):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    real = Figure.savefig
    calls = {"n": 0}

    def savefig(self, *args, **kwargs):
        calls["n"] += 1
        out = real(self, *args, **kwargs)
        if calls["n"] == 2:
            if signal.getsignal(signal.SIGTERM) in (signal.SIG_DFL, None):
                raise Unprotected(f"temporaries then left: {_temporaries(w)}")
            signal.raise_signal(signal.SIGTERM)
        return out

    return mock.patch.object(Figure, "savefig", savefig)


def fifo(name: str):
    return lambda w: os.mkfifo(w / name)


def dead_process_leftover(w: Path) -> None:
    """A temporary file of a process that died (SIGKILL) in the output folder."""
    import subprocess

    pid = int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                             capture_output=True, text=True, check=True).stdout)  # fmt: skip
    tag = getattr(_atomic, "_owner_tag", lambda: "00000000-0")().split("-")[0]
    (w / "out").mkdir()
    (w / "out" / f".summary.json.{tag}-{pid}-abcdefgh.tmp").write_text("half")


def _hostile() -> list[Case]:
    rec = lambda w: good_csv(w)  # noqa: E731
    idf = [*ID, "{w}/rec.csv", "--output", "{w}/out", *FAST]
    long = "a" * 300
    deep = "[" * 100_000 + "]" * 100_000
    zero = ["0"] * 25
    tiny = [str(1e-300 * x) for x in np.eye(5).ravel()]
    demo = ["demo", "--samples", "2001", "--check-records", "0", "--no-plots", "--no-progress"]

    def deep_sidecar(w):
        good_csv(w)
        (w / "rec.json").write_text(deep)

    def big_cell(column):
        def setup(w):
            p = good_csv(w)
            lines = p.read_text().splitlines()
            k = lines[0].split(",").index(column)
            cells = lines[4].split(",")
            cells[k] = "1e300"
            lines[4] = ",".join(cells)
            p.write_text("\n".join(lines) + "\n")

        return setup

    def zero_sidecar_cov(meta):
        meta["noise_cov"] = [[0.0] * 5 for _ in range(5)]

    cases = [
        Case("--version", "hostile", ["--version"], "ok", []),
        Case("simulate --help", "hostile", ["pmlsm", "simulate", "--help"], "ok", []),
        Case("identify --output ''", "hostile", [*ID, "{w}/rec.csv", "--output", "", *FAST],
             "error", ["--output", "empty"], rec, chdir=True),
        Case("simulate --output ''", "hostile", ["pmlsm", "simulate", "--output", ""], "error",
             ["--output"], chdir=True),
        Case("demo --output ''", "hostile", [*demo, "--output", ""], "error",
             ["--output", "empty"], chdir=True),
        Case("identify DATA ''", "hostile", [*ID, "", "--output", "{w}/out", *FAST], "error",
             ["DATA"], chdir=True),
        Case("identify --prior ''", "hostile", [*idf, "--prior", ""], "error", ["--prior"], rec,
             chdir=True),
        Case("identify --output 300-byte name", "hostile",
             [*ID, "{w}/rec.csv", "--output", "{w}/" + long, *FAST], "error",
             ["--output", "too long"], rec),
        Case("identify DATA 300-byte name", "hostile",
             [*ID, "{w}/" + long + ".csv", "--output", "{w}/out", *FAST], "error", ["too long"]),
        Case("identify --prior 300-byte name", "hostile", [*idf, "--prior", "{w}/" + long],
             "error", ["--prior", "too long"], rec),
        Case("simulate --output 300-byte name", "hostile",
             ["pmlsm", "simulate", "--output", "{w}/" + long + ".csv"], "error",
             ["--output", "too long"]),
        Case("simulate --output 244-byte name (its temporary name is longer)", "hostile",
             ["pmlsm", "simulate", "--output", "{w}/" + "b" * 240 + ".npz"], "error",
             ["--output", "too long"]),
        Case("demo --output 300-byte name", "hostile", [*demo, "--output", "{w}/" + long],
             "error", ["--output", "too long"]),
        Case("--prior JSON nested 100000 deep", "hostile", [*idf, "--prior", "{w}/p.json"],
             "error", ["--prior", "nested"], both(rec, text_file("p.json", deep))),
        Case("sidecar JSON nested 100000 deep", "hostile", idf, "error",
             ["{w}/rec.json", "nested"], deep_sidecar),
        Case("NPZ metadata nested 100000 deep", "hostile",
             [*ID, "{w}/bad.npz", "--output", "{w}/out", *FAST], "error", ["{w}/bad.npz"],
             npz_arrays(metadata=np.array(deep))),
        Case("--Ts 1e-300", "hostile", [*idf, "--Ts", "1e-300"], "error", ["--Ts", "1e-300"],
             rec),
        Case("--pole-pitch 1e-300", "hostile", [*idf, "--pole-pitch", "1e-300"], "error",
             ["--pole-pitch", "1e-300"], rec),
        Case("--noise-cov 1e-300 I", "hostile", [*idf, "--noise-cov", *tiny], "error",
             ["--noise-cov", "1e-300"], rec),
        Case("--noise-cov all zeros", "hostile", [*idf, "--noise-cov", *zero], "error",
             ["--noise-cov", "zero"], rec),
        Case("sidecar noise_cov all zeros", "hostile", idf, "error", ["noise_cov", "is zero"],
             csv_with_sidecar(zero_sidecar_cov)),
        *[Case(f"a 1e300 cell in {c}", "hostile", idf, "error", [c, "1e+300"], big_cell(c))
          for c in ("i_d", "i_q", "u_d", "u_q", "l")],
        Case("DATA is a FIFO", "hostile", [*ID, "{w}/f.csv", "--output", "{w}/out", *FAST],
             "error", ["{w}/f.csv", "FIFO"], fifo("f.csv")),
        Case("sidecar is a FIFO", "hostile", idf, "error", ["{w}/rec.json", "FIFO"],
             both(rec, lambda w: (w / "rec.json").unlink(), fifo("rec.json"))),
        Case("--prior is a FIFO", "hostile", [*idf, "--prior", "{w}/p.json"], "error",
             ["--prior", "FIFO"], both(rec, fifo("p.json"))),
        Case("DATA is /dev/null", "hostile", [*ID, "/dev/null", "--output", "{w}/out", *FAST],
             "error", ["/dev/null"]),
        Case("SIGTERM while the second plot is written", "hostile",
             [*ID, "{w}/rec.csv", "--no-progress", "--output", "{w}/out"], "stopped", [],
             both(rec, old_output()), sigterm_on_second_plot),
        Case("a later run, beside a killed run's temporary file", "hostile", idf, "ok", [],
             both(rec, dead_process_leftover)),
    ]  # fmt: skip
    return cases


# ---------------------------------------------------------------------- running
def _snapshot(folder: Path) -> dict[str, bytes | None]:
    out = {}
    for p in sorted(folder.rglob("*")):
        out[str(p.relative_to(folder))] = p.read_bytes() if p.is_file() else None
    return out


def _temporaries(folder: Path) -> list[str]:
    return [str(p.relative_to(folder)) for p in folder.rglob(".*")
            if p.name.endswith((".tmp", ".bak"))]  # fmt: skip


def run_case(case: Case, work: Path) -> dict:
    work.mkdir(parents=True)
    if case.setup is not None:
        case.setup(work)
    argv = [a.replace("{w}", str(work)) for a in case.argv]
    must = [m.replace("{w}", str(work)) for m in case.must]
    before = _snapshot(work)
    out, err = io.StringIO(), io.StringIO()
    escaped = None
    t0 = time.perf_counter()
    inject = case.inject(work) if case.inject is not None else contextlib.nullcontext()
    cwd = contextlib.chdir(work) if case.chdir else contextlib.nullcontext()
    with cwd, _time_limit(), inject, contextlib.redirect_stdout(out), \
            contextlib.redirect_stderr(err):
        try:
            rc = cli.main(argv)
        except SystemExit as exc:  # not expected: main returns its status
            rc = exc.code
        except BaseException as exc:  # noqa: BLE001 (a traceback is what we look for)
            rc, escaped = None, f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    after = _snapshot(work)
    temps = _temporaries(work)
    lines = [ln for ln in err.getvalue().splitlines() if ln.strip()]
    problems = []
    if escaped is not None:
        problems.append(f"traceback: {escaped}")
    elif case.expect == "stopped":
        if rc != 128 + signal.SIGTERM:
            problems.append(f"exit status {rc!r} after SIGTERM")
        if len(lines) != 1 or "SIGTERM" not in lines[-1] or "Traceback" in err.getvalue():
            problems.append("not one line naming SIGTERM on stderr")
        if after != before or temps:
            problems.append(f"folder changed: {sorted(set(after) ^ set(before))[:6]}")
        verdict = "stopped"
    elif rc == 0:
        if case.expect == "error":
            problems.append("succeeded where a refusal is right")
        for s in work.rglob("summary.json"):
            if s.is_file():
                try:
                    json.loads(s.read_text())
                except ValueError:
                    problems.append(f"{s} is not whole JSON")
        if temps:
            problems.append(f"temporaries left: {temps}")
        verdict = "ok"
    elif rc == 2:
        if case.expect == "ok":
            problems.append("refused where success is right")
        if len(lines) != 1:
            problems.append(f"{len(lines)} lines on stderr")
        msg = lines[-1] if lines else ""
        if not msg.startswith("bingham-bayes") or "error:" not in msg:
            problems.append("not a 'bingham-bayes ...: error:' line")
        if "Traceback" in err.getvalue():
            problems.append("traceback text on stderr")
        missing = [m for m in must if m not in msg]
        if missing:
            problems.append(f"message lacks {missing}")
        if after != before:
            changed = set(after) ^ set(before)
            changed |= {k for k in after if k in before and after[k] != before[k]}
            changed = sorted(changed)
            problems.append(f"folder changed: {changed[:6]}")
        verdict = "clear error"
    else:
        problems.append(f"exit status {rc!r}")
    if problems:
        verdict = "wrong"
    return {"name": case.name, "class": case.klass, "argv": shlex.join(argv), "expect": case.expect,
            "exit": rc, "verdict": verdict, "problems": problems,
            "message": lines[-1] if lines else None, "wall_s": round(wall, 3)}  # fmt: skip


class Hang(BaseException):
    """The case ran past ``CASE_LIMIT_S``."""


@contextlib.contextmanager
def _time_limit():
    """Stop a case that hangs (a read that never returns) with SIGALRM."""
    if not hasattr(signal, "SIGALRM"):
        yield
        return

    def alarm(signum, frame):
        raise Hang(f"still running after {CASE_LIMIT_S} s (a hang)")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(CASE_LIMIT_S)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def all_cases() -> list[Case]:
    return _options() + _inputs() + _outputs() + _partial() + _short() + _good() + _hostile()


def main(argv: list[str] | None = None) -> int:
    _commit()  # the commit that runs, read before any work (cached)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--output", default=str(HERE / "results" / "faults_cli.json"))
    ap.add_argument("--only", choices=CLASSES, help="run one class of cases")
    ap.add_argument("--verbose", action="store_true", help="print every case")
    args = ap.parse_args(argv)
    cases = [c for c in all_cases() if args.only is None or c.klass == args.only]
    results = []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="faults_cli_") as root:
        for i, case in enumerate(cases):
            r = run_case(case, Path(root) / f"{i:03d}")
            results.append(r)
            if args.verbose or r["verdict"] == "wrong":
                print(f"[{r['verdict']:>11s}] {r['class']:8s} {r['name']}: "
                      f"{'; '.join(r['problems']) or r['message'] or 'exit 0'}")  # fmt: skip
    counts = {"tried": len(results)}
    for v in VERDICTS:
        counts[v] = sum(r["verdict"] == v for r in results)
    by_class = {}
    for k in CLASSES:
        rs = [r for r in results if r["class"] == k]
        if rs:
            by_class[k] = {"tried": len(rs)}
            for v in VERDICTS:
                by_class[k][v] = sum(r["verdict"] == v for r in rs)
    report = {
        "benchmark": "faults_cli",
        "command": shlex.join(["python", "benchmarks/faults_cli.py", *sys.argv[1:]]),
        "commit": _commit(),
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpus": os.cpu_count(), "loadavg": os.getloadavg()},
        "versions": {"bingham_bayes": bingham_bayes.__version__, "python": sys.version.split()[0],
                     "numpy": np.__version__},
        "root": os.geteuid() == 0,
        "counts": counts,
        "by_class": by_class,
        "wall_s": round(time.perf_counter() - t0, 1),
        "cases": results,
    }  # fmt: skip
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(report, indent=1) + "\n")
    print(f"tried {counts['tried']}: ok {counts['ok']}, clear error {counts['clear error']}, "
          f"stopped {counts['stopped']}, wrong {counts['wrong']} ({report['wall_s']} s) -> "
          f"{args.output}")  # fmt: skip
    for k, c in by_class.items():
        print(f"  {k:8s} tried {c['tried']:3d}  ok {c['ok']:3d}  clear error "
              f"{c['clear error']:3d}  stopped {c['stopped']:3d}  "
              f"wrong {c['wrong']:3d}")  # fmt: skip
    return 0


def _commit() -> str | None:
    from _stamp import commit  # benchmarks/_stamp.py (this folder is on the path when run)

    return commit()


if __name__ == "__main__":
    raise SystemExit(main())
