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
Inputs are read only from regular files (a FIFO or a device is refused, never opened).
A record whose numbers leave double precision (a unit off by many orders of magnitude)
is refused naming the extreme number. A Ctrl-C (exit status 130, also while the
command starts up) and SIGTERM or SIGHUP (128 + the signal) end the command with one
line, the outputs as they were. Anything else (a bug) shows its traceback.

Modules
-------
This module builds the parser and runs a command (:func:`main`); the subcommands live
in their own modules, which import only downwards: ``_cli_common`` (:class:`CLIError`,
the parser class, option types, output checks, provenance), ``_cli_pmlsm`` (``pmlsm
simulate`` and ``pmlsm identify``: their options, priors, record checks, the
identification, its outputs and table) and ``_cli_demo`` (``demo``, ``bingham-demo``).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys

from . import _cli_common as _common
from . import _cli_demo, _cli_fleet, _cli_pmlsm, _startup
from ._cli_common import CLIError
from ._version import __version__

__all__ = ["main", "build_parser", "CLIError"]

_DESCRIPTION = """\
Bayesian identification of errors-in-variables models.

Bad options and files are refused with exit status 2 before any long work; outputs are
written whole or not at all. Run '%(prog)s COMMAND --help' for the options of a command
('%(prog)s pmlsm identify --help' for identifying a motor from a record).
"""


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
    ('pmlsm', 'identify', ['run.csv'], 'table-7.1', 0.3)
    """
    raw = argparse.RawDescriptionHelpFormatter
    parser = _common.Parser(prog=_common.PROG, description=_DESCRIPTION, formatter_class=raw)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}",
                        help="print the version and exit")  # fmt: skip
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=_common.Parser)  # fmt: skip

    _cli_demo.add_parsers(sub)
    _cli_pmlsm.add_parser(sub)
    _cli_fleet.extend(sub)  # [fleet] pmlsm identify of several records (_cli_fleet.py)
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
        Exit status: 0; 2 for a refused option or file (one line on stderr); 130 after a
        Ctrl-C and 128 + the signal's number after SIGTERM or SIGHUP (one line on
        stderr; outputs left as they were); 141 when the reader of stdout has gone.
        Other exceptions (bugs) propagate with their traceback.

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
    try:
        with _TerminationUnwinds():
            _startup.release()  # from here on a Ctrl-C is a KeyboardInterrupt caught below
            return _run(list(sys.argv[1:] if argv is None else argv))
    except KeyboardInterrupt:
        print(f"{_common.PROG}: interrupted", file=sys.stderr)
        return 130
    except _common.Terminated as exc:
        name = signal.Signals(exc.signum).name
        print(f"{_common.PROG}: stopped by {name}; no output was changed", file=sys.stderr)
        return 128 + exc.signum


def _run(argv: list[str]) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a refused option (2, message printed)
        return exc.code if isinstance(exc.code, int) else 2
    args.argv = argv
    if not getattr(args, "gc_paused_until_kernel", False):
        _startup.resume_gc()  # set-up done; pmlsm identify resumes once its kernel is loaded
    try:
        return args.func(args)
    except (CLIError, ValueError, TypeError) as exc:
        msg = " ".join(str(exc).split())  # one line
        print(f"{_common.PROG}: error: {msg}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. '| head': the reader has gone, so has the output
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):
            pass
        return 141
    finally:
        _startup.resume_gc()


class _TerminationUnwinds:
    """Turn SIGTERM / SIGHUP into :class:`~bingham_bayes._cli_common.Terminated` meanwhile.

    Python's default ends the process on the spot, leaving the temporary files of an
    output half-written; raised as an exception, the writers' clean-up runs (the folder
    stays as it was). The previous handlers come back on exit.
    """

    _SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))

    def __enter__(self):
        self._old = {}
        for sig in self._SIGNALS:
            try:
                self._old[sig] = signal.signal(sig, self._raise)
            except (ValueError, OSError):  # not the main thread: leave the defaults
                pass
        return self

    @staticmethod
    def _raise(signum, frame):
        raise _common.Terminated(signum)

    def __exit__(self, *exc):
        for sig, old in self._old.items():
            try:
                signal.signal(sig, old)
            except (ValueError, OSError):
                pass
        return False
