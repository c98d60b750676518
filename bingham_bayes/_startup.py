"""A Ctrl-C while the ``bingham-bayes`` command starts up ends it quietly.

Importing the package (numpy, scipy and the package's own modules) takes a moment; a
KeyboardInterrupt raised then would print a traceback before :func:`bingham_bayes.cli.main`
could catch it. When the package is imported *as the command* (the ``bingham-bayes``
console script or ``python -m bingham_bayes``), :func:`guard` is installed at the top of
the package's ``__init__`` and turns SIGINT into one line on stderr and exit status 130;
:func:`release` (called by ``main`` once it can handle the interrupt itself) restores
Python's handler. Imported as a library, nothing changes. Standard library only.
"""

from __future__ import annotations

import os
import signal
import sys

__all__ = ["guard", "release", "started_as_command"]

_PROG = "bingham-bayes"
_state = {"installed": False}


def started_as_command() -> bool:
    """Whether this interpreter was started as the ``bingham-bayes`` command."""
    if os.path.basename(sys.argv[0] if sys.argv else "") in (_PROG, f"{_PROG}.exe"):
        return True
    argv = list(getattr(sys, "orig_argv", ()))
    k = 1
    while k < len(argv):  # the interpreter's options, up to -m MODULE, -c or a script
        arg = argv[k]
        if arg == "-m":
            return k + 1 < len(argv) and argv[k + 1] == "bingham_bayes"
        if arg.startswith("-m"):
            return arg[2:] == "bingham_bayes"
        if arg.startswith("-c") or not arg.startswith("-") or arg == "-":
            return False
        k += 2 if arg in ("-X", "-W") else 1  # options that take a separate argument
    return False


def _interrupted(signum, frame) -> None:  # noqa: ARG001 (signal handler signature)
    try:
        os.write(2, f"{_PROG}: interrupted during start-up\n".encode())
    finally:
        os._exit(128 + signal.SIGINT)


def guard() -> None:
    """Install the start-up SIGINT handler if the package is starting as the command."""
    if _state["installed"] or not started_as_command():
        return
    try:
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            signal.signal(signal.SIGINT, _interrupted)
            _state["installed"] = True
    except (ValueError, OSError):  # not the main thread, or no signals here
        pass


def release() -> None:
    """Give SIGINT back to Python (a KeyboardInterrupt from now on)."""
    if _state["installed"]:
        try:
            if signal.getsignal(signal.SIGINT) is _interrupted:
                signal.signal(signal.SIGINT, signal.default_int_handler)
        except (ValueError, OSError):
            pass
        _state["installed"] = False


guard()  # at import: the package's __init__ imports this module before anything heavy
