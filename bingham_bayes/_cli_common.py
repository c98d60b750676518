"""What the ``bingham-bayes`` subcommands share: the refusal, the parser, option types.

:class:`CLIError` (a refusal: one line on stderr, exit status 2), the argparse parser
with one-line errors, the option types that name what they expect, the checks of output
files and folders made before any work, and the provenance every output records.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shlex
import stat
from pathlib import Path

__all__ = ["CLIError"]

PROG = "bingham-bayes"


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


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors and negative numbers in exponent notation."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # '-1e-3' is a number, not an option (argparse before 3.13 knows only '-1', '-.5')
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def error(self, message: str):  # noqa: D102 (argparse API)
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


# ---------------------------------------------------------------------- option types
def int_at_least(low: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer; got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}; got {v}")
        return v

    return parse


def real(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number; got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be a finite number; got {text!r}")
    return v


def positive(text: str) -> float:
    v = real(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be positive; got {text}")
    return v


def nonnegative(text: str) -> float:
    v = real(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be non-negative; got {text}")
    return v


def open_fraction(text: str) -> float:
    v = real(text)
    if not 0.0 < v < 1.0:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1); got {text}")
    return v


def forgetting_factor(text: str) -> float:
    v = real(text)
    if not 0.0 < v <= 1.0:
        raise argparse.ArgumentTypeError(f"must lie in (0, 1]; got {text}")
    return v


def path_text(text: str) -> str:
    """Return a file or folder name as given; refuse the empty one (the current folder)."""
    if text == "":
        raise argparse.ArgumentTypeError("must not be empty (give a name; '.' is the current "
                                         "folder)")  # fmt: skip
    if "\0" in text:
        raise argparse.ArgumentTypeError("must not contain a NUL character")
    return text


class Terminated(BaseException):
    """The process received SIGTERM or SIGHUP: unwind (temporary files are removed)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


# ---------------------------------------------------------------------- inputs
_NOT_REGULAR = (
    (stat.S_ISFIFO, "a named pipe (FIFO)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def os_reason(exc: OSError, path: str | os.PathLike) -> str:
    """Plain words for an ``OSError`` about ``path`` (a name too long says how long)."""
    import errno

    if exc.errno == errno.ENAMETOOLONG:
        longest = max((len(os.fsencode(part)) for part in Path(path).parts), default=0)
        try:
            limit = os.pathconf(".", "PC_NAME_MAX")
        except (OSError, ValueError, AttributeError):
            limit = 255
        if longest > limit:
            return (f"a name in this path is too long for the file system ({longest} bytes; "
                    f"at most {limit})")  # fmt: skip
        return f"the path is too long for the file system ({len(os.fsencode(path))} bytes)"
    return exc.strerror or str(exc)


def check_input_file(path: Path, where: str, expected: str) -> None:
    """Refuse an input that is missing, a folder, or not a regular file -- before reading.

    A named pipe, a device or a socket would block or never end when read whole, so only
    regular files (or links to them) are read. ``where`` starts the message (the option
    or the path as the user wrote it); ``expected`` says what the input should be.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise CLIError(f"{where}: no such file ({expected})") from None
    except OSError as exc:
        raise CLIError(f"{where}: cannot read ({os_reason(exc, path)})") from None
    if stat.S_ISDIR(st.st_mode):
        raise CLIError(f"{where}: is a folder; {expected}")
    for test, what in _NOT_REGULAR:
        if test(st.st_mode):
            raise CLIError(f"{where}: is {what}, not a regular file; {expected}")


# ---------------------------------------------------------------------- outputs
def check_output_dir(out: Path, names: list[str]) -> None:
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


def check_output_file(path: Path, extra: list[Path]) -> None:
    from ._atomic import file_problem

    for p in [path, *extra]:
        problem = file_problem(p)
        if problem is not None:
            where = f"--output {path}" if p == path else f"--output {path}: {p}"
            raise CLIError(f"{where}: {problem}")


def run_provenance(argv: list[str], seeds: dict) -> dict:
    from ._version import __version__

    return {
        "package": "bingham-bayes",
        "version": __version__,
        "command_line": [PROG, *argv],
        "command": shlex.join([PROG, *argv]),
        "seeds": seeds,
    }
