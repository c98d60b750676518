"""The ``bingham-bayes`` command's start-up: a quiet Ctrl-C, no garbage collection.

Importing the package (numpy, scipy and the package's own modules) takes a moment; a
KeyboardInterrupt raised then would print a traceback before :func:`bingham_bayes.cli.main`
could catch it. When the package is imported *as the command* (the ``bingham-bayes``
console script or ``python -m bingham_bayes``), :func:`guard` is installed at the top of
the package's ``__init__`` and turns SIGINT into one line on stderr and exit status 130;
:func:`release` (called by ``main`` once it can handle the interrupt itself) restores
Python's handler.

The start-up imports (numpy, scipy, numba and its compiled kernel) leave about 170,000
objects tracked by Python's cyclic collector, nearly all of them alive to the end; the
collector scans them anyway, two full passes and about 250 young ones, 0.08-0.13 s of
CPU per run (13-16 % of a short record's whole run), collecting a few dozen objects.
As the command, the collector is paused at the package's import (:func:`pause_gc`)
until the command's set-up is done; :func:`resume_gc` then moves every object made so
far into the permanent generation (:func:`gc.freeze`: never scanned again) and
re-enables it.
Imported as a library, nothing changes. Standard library only.
"""

from __future__ import annotations

import gc
import os
import signal
import sys

__all__ = ["guard", "pause_gc", "release", "resume_gc", "started_as_command"]

_PROG = "bingham-bayes"
_state = {"installed": False, "gc_paused": False}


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


def pause_gc() -> None:
    """Pause the cyclic garbage collector for the start-up (if it is enabled)."""
    if not _state["gc_paused"] and gc.isenabled():
        gc.disable()
        _state["gc_paused"] = True


def resume_gc() -> None:
    """End :func:`pause_gc`: freeze the objects made so far, re-enable the collector."""
    if _state["gc_paused"]:
        gc.freeze()
        gc.enable()
        _state["gc_paused"] = False


guard()  # at import: the package's __init__ imports this module before anything heavy
if started_as_command():
    pause_gc()  # until the command's set-up is done (cli._run, the kernel loaded)
