"""The core of the record checks: :class:`Check`, the levels, and the refusal.

Shared by :mod:`.checks` (the checks after the identification, and the public names) and
:mod:`._signal_checks` (those on the raw samples, before it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from scipy import special  # not scipy.stats, whose import costs the command line 0.3 s

__all__ = [
    "Check",
    "InconsistentRecordError",
    "P_NOTE",
    "P_ERROR",
    "FACTOR_ERROR",
    "LARGE_SAMPLE_WIDTH",
    "raise_if_gross",
]

#: p-value below which a check fails with a note.
P_NOTE = 1e-3
#: p-value below which a check is a gross inconsistency (an error).
P_ERROR = 1e-6
#: Factor between measured and modelled noise variance beyond which it is an error.
FACTOR_ERROR = 10.0
#: Largest width of the profile interval over the normal one at which the normal
#: (large-sample) intervals are trusted.
LARGE_SAMPLE_WIDTH = 1.5
_CHI2_1_MEDIAN = 0.45493642311957283
_UNIT = {"i_d": "A", "i_q": "A", "u_d": "V", "u_q": "V", "l": "mm"}


@dataclass(frozen=True)
class Check:
    """Outcome of one check.

    Attributes
    ----------
    name : str
        The check (see the module docstring).
    severity : {"ok", "note", "error", "skipped"}
        ``"ok"``: passed; ``"note"``: failed; ``"error"``: a gross inconsistency;
        ``"skipped"``: not applicable (the reason in ``message``).
    measured : float or None
        The measured value (its meaning in ``message``).
    expected : str
        The expected range, in words.
    p_value : float or None
        The p-value where the check is a test.
    message : str
        Plain words: what was measured, against what, and the likely cause.

    Examples
    --------
    The checks of a clean 75 ms record (1/10 of the eq. 7.25 noise) pass; the residuals
    of each voltage equation match the noise covariance (the noise scale ``measured``
    is close to 1):

    >>> import numpy as np
    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(1500, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=0.1 * pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> res = pmlsm.identify(rec, record_every=0)
    >>> c = {c.name: c for c in res.checks}["residual_eq1"]
    >>> c.severity, round(c.measured, 1), c.failed
    ('ok', 1.0, False)
    >>> sorted(c.to_json())
    ['check', 'expected', 'measured', 'message', 'p_value', 'severity']
    """

    name: str
    severity: str
    measured: float | None
    expected: str
    p_value: float | None
    message: str

    @property
    def failed(self) -> bool:
        """``True`` for a note or an error."""
        return self.severity in ("note", "error")

    def to_json(self) -> dict[str, Any]:
        """Return the check as a JSON-ready dict."""
        f = (lambda x: None if x is None or not math.isfinite(x) else float(x))  # noqa: E731
        return {"check": self.name, "severity": self.severity, "measured": f(self.measured),
                "expected": self.expected, "p_value": f(self.p_value),
                "message": self.message}  # fmt: skip


class InconsistentRecordError(ValueError):
    """A record grossly inconsistent with its noise model or units (the checks say which).

    Attributes
    ----------
    checks : tuple of Check
        The failed checks of severity ``"error"``.

    Examples
    --------
    A record identified with 4 times its noise covariance is refused, naming the checks:

    >>> from bingham_bayes import pmlsm
    >>> p, T_s = pmlsm.PMLSMParams.table_7_1(), pmlsm.TABLE_7_1_T_S
    >>> u = pmlsm.prgs(1500, T_s=T_s, T_u=17.24e-3, rng=0)
    >>> rec = pmlsm.simulate(p, u, T_s=T_s, noise_cov=0.1 * pmlsm.TABLE_7_1_NOISE_COV, rng=1)
    >>> try:
    ...     pmlsm.identify(rec, noise_cov=4 * rec.noise_cov, record_every=0)
    ... except pmlsm.InconsistentRecordError as exc:
    ...     print([c.name for c in exc.checks], isinstance(exc, ValueError))
    ['residual_eq1', 'residual_eq2'] True
    """

    def __init__(self, message: str, checks: tuple[Check, ...]):
        super().__init__(message)
        self.checks = checks


def _ok(name: str, measured, expected: str, p=None, message: str = "") -> Check:
    return Check(name, "ok", measured, expected, p, message)


def _severity(p: float | None, factor: float | None = None) -> str:
    gross = (p is not None and p < P_ERROR) or (
        factor is not None and (factor > FACTOR_ERROR or factor < 1.0 / FACTOR_ERROR))
    if gross:
        return "error"
    if p is not None and p < P_NOTE:
        return "note"
    return "ok"


def _two_sided_scaled_chi2(x: float, mean: float, var: float) -> float:
    """Two-sided p-value of ``x`` under the scaled chi-square with this mean and variance."""
    if not (mean > 0 and var > 0):
        return float("nan")
    g = var / (2.0 * mean)
    nu = 2.0 * mean * mean / var
    lo, hi = special.chdtr(nu, x / g), special.chdtrc(nu, x / g)
    return float(min(1.0, 2.0 * min(lo, hi)))


def raise_if_gross(checks, *, allow: bool, option: str = "allow_inconsistent=True") -> None:
    """Raise :class:`InconsistentRecordError` for the checks of severity ``"error"``.

    Parameters
    ----------
    checks : iterable of Check
        Checks to look at.
    allow : bool
        Do not raise (the errors stay in the checks, as notes for the user).
    option : str, optional
        How the caller names the override (for the message).
    """
    gross = tuple(c for c in checks if c.severity == "error")
    if allow or not gross:
        return
    names = ", ".join(c.name for c in gross)
    raise InconsistentRecordError(
        f"the record is grossly inconsistent with its noise model or units (check "
        f"{names}): " + " | ".join(f"[{c.name}] {c.message}" for c in gross)
        + f". Fix the cause, or pass {option} to identify it anyway", gross)
