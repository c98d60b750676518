r"""The streaming interface shared by the recursive estimators, and the information recursion.

Every estimator in :mod:`bingham_bayes.recursive` is a :class:`RecursiveEstimator`:

- constructed with keyword-only options (prior, forgetting factor
  :math:`\lambda \in (0, 1]`, damping settings where relevant);
- :meth:`~RecursiveEstimator.update` absorbs one sample :math:`d = [x; y]` (length
  ``m + 1``, output last), :meth:`~RecursiveEstimator.update_many` a block of rows;
- :attr:`~RecursiveEstimator.estimate` is the current :math:`\hat\theta` (shape ``(m,)``)
  and :attr:`~RecursiveEstimator.posterior` a
  :class:`~bingham_bayes.distributions.normal.Normal` where the algorithm gives one;
- :meth:`~RecursiveEstimator.state_dict` returns plain numpy arrays, floats, ints,
  bools and strings (including the algorithm's name and ``m``; ``None`` for an optional
  value not given, such as RLS's ``noise_var``), and
  :meth:`~RecursiveEstimator.from_state_dict` restores it exactly: continuing after a
  restore gives bit-identical results to never stopping.

Bad input never changes the state: a sample of the wrong length or with a non-finite
entry raises ``ValueError`` before anything is touched, and a block is absorbed
atomically (all rows or none).

The information recursion
-------------------------
The P-based algorithms (thesis Algorithms 1, 3, 4, 5, 7) carry the information matrix
:math:`R_k` and its inverse :math:`P_k = R_k^{-1}` (which the thesis calls the
"precision matrix"; it is the inverse of the information, a covariance up to the
noise scale). With forgetting :math:`\lambda` and sample weight :math:`w`:

.. math::

    R_k = \lambda R_{k-1} + w\, d_k d_k^T + (1 - \lambda) R_p \quad
    \text{(prior kept, the default)}, \qquad
    R_k = \lambda R_{k-1} + w\, d_k d_k^T \quad \text{(prior forgotten)},

with :math:`R_0 = R_p` the prior information (:math:`P_0^{-1}`). So
:math:`R_k = c_k R_p + w\sum_{i \le k} \lambda^{k-i} d_i d_i^T` with :math:`c_k = 1`
(kept) or :math:`\lambda^k` (forgotten, as in the thesis).

*Numerical hygiene.* :math:`R` is updated exactly (a sum of positive semi-definite terms
with positive weights is exactly symmetric and stays positive definite); :math:`P` by the
thesis's Sherman-Morrison step :math:`P \leftarrow (P - w P d\, d^T P / (\lambda + w
d^T P d)) / \lambda`, symmetrised after each step. If that step loses positive
definiteness (a non-positive denominator or diagonal entry, or non-finite values),
:math:`P` is recomputed as :math:`R^{-1}` by Cholesky (counted in
``state_dict()["n_resync"]``). Keeping the prior (the default) bounds the information
from below, :math:`R_k \succeq R_p`, so :math:`P_k \preceq R_p^{-1}` stays bounded for
:math:`\lambda < 1` even when the excitation stops; the price is an :math:`O(n^3)`
Cholesky inverse per sample instead of the :math:`O(n^2)` Sherman-Morrison step (which
cannot absorb the full-rank term :math:`(1-\lambda) R_p`). With ``forget_prior=True``
(the thesis's recursion) and no excitation, :math:`P_k` grows like :math:`\lambda^{-k}`
(the classical covariance wind-up); an overflow raises ``FloatingPointError`` and leaves
the state unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar, Self

import numpy as np
from numpy.typing import ArrayLike

from .. import _linalg, _validate
from ..distributions.normal import Normal
from . import _chunks

__all__ = ["RecursiveEstimator", "STATE_FORMAT"]

#: Version of the ``state_dict`` layout.
STATE_FORMAT = 1


class RecursiveEstimator:
    r"""Base class of the streaming estimators (see the module notes).

    Subclasses set :attr:`algorithm`, declare their state in ``_fields`` (name -> kind,
    one of ``"m"``, ``"mm"``, ``"n"``, ``"nn"``, ``"p"``, ``"pp"`` for arrays of shape
    ``(m,)``, ``(m, m)``, ``(m+1,)``, ``(m+1, m+1)`` and ``(p,)``, ``(p, p)`` with
    ``p`` the size of the information matrix, or ``"float"``, ``"float?"`` (a float or
    ``None`` for "not given", NaN internally), ``"int"``, ``"bool"``, ``"str"``) and
    implement ``_step(d)`` (one validated sample), which must compute into locals and
    commit only at its end.

    Examples
    --------
    Every estimator streams rows, reports its estimate and saves and restores its state
    exactly:

    >>> import numpy as np
    >>> from bingham_bayes import simulate_eiv
    >>> from bingham_bayes.recursive import RTLS, RecursiveEstimator
    >>> D = simulate_eiv([1.5], 400, Sigma=0.1, rng=0)
    >>> est = RTLS(1).update_many(D[:300])
    >>> isinstance(est, RecursiveEstimator), est.n_samples
    (True, 300)
    >>> state = est.state_dict()
    >>> state["algorithm"], state["dim"]
    ('RTLS', 1)
    >>> copy = RTLS.from_state_dict(state)
    >>> bool(np.array_equal(est.update_many(D[300:]).estimate, copy.update_many(D[300:]).estimate))
    True
    """

    #: Name of the algorithm, stored in the state dictionary.
    algorithm: ClassVar[str] = ""
    _fields: ClassVar[dict[str, str]] = {}
    #: whether ``noise_var`` may be NaN ("not given") in a restored state
    _noise_var_optional: ClassVar[bool] = False
    _m: int

    # ------------------------------------------------------------------ interface
    @property
    def dim(self) -> int:
        """Number of parameters ``m``."""
        return self._m

    @property
    def n_samples(self) -> int:
        """Number of samples absorbed."""
        return int(self._n)

    @property
    def forgetting(self) -> float:
        r"""Forgetting factor :math:`\lambda \in (0, 1]`."""
        return float(self._forgetting)

    @property
    def estimate(self) -> np.ndarray:
        r"""Current parameter estimate :math:`\hat\theta`, shape ``(m,)`` (a copy)."""
        return self._theta.copy()

    @property
    def posterior(self) -> Normal | None:
        """Normal approximation of the posterior, or ``None`` where the algorithm gives none."""
        return None

    def update(self, d: ArrayLike) -> Self:
        """Absorb one sample.

        Parameters
        ----------
        d : array_like, shape (m + 1,)
            One data row :math:`[x; y]`, output last.

        Returns
        -------
        RecursiveEstimator
            ``self`` (updated in place), for chaining.

        Raises
        ------
        ValueError
            If ``d`` has the wrong length or a non-finite entry; the state is unchanged.
        FloatingPointError
            If the update would produce non-finite state (e.g. covariance wind-up with a
            forgotten prior); the state is unchanged.
        """
        d = _validate.as_finite_array(d, "d")
        if d.shape != (self._m + 1,):
            raise ValueError(f"`d` must have shape ({self._m + 1},); got {d.shape}")
        self._step(d)
        return self

    def update_many(self, D: ArrayLike) -> Self:
        """Absorb a block of samples in order, atomically.

        Parameters
        ----------
        D : array_like of shape (M, m + 1), dask.array.Array, or iterable of blocks
            Data rows, output last; or a Dask array of them (read one row chunk at a
            time), or an iterable of row blocks (a generator, or a list of 2-D arrays),
            see :mod:`bingham_bayes.recursive._chunks`.

        Returns
        -------
        RecursiveEstimator
            ``self``, after ``M`` calls of :meth:`update`'s step (bit-identical to them).

        Raises
        ------
        ValueError
            If ``D`` (or a block of it) has the wrong shape or a non-finite entry;
            nothing is absorbed (a block found bad mid-stream rolls the state back).
        FloatingPointError
            If a step fails numerically; the state is rolled back to before the call.
        """
        # [chunks] an array, a Dask array or a stream of row blocks (_chunks.py)
        blocks = _chunks.row_blocks(D, self._m + 1)
        snapshot = self.state_dict()
        try:
            for block in blocks:
                for row in block:
                    self._step(row)
        except BaseException:
            self._load(snapshot)
            raise
        return self

    def _step(self, d: np.ndarray) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    # ------------------------------------------------------------------ state
    def _p(self) -> int:
        return self._m + 1

    def _shape(self, kind: str, values: Mapping[str, Any] | None = None) -> tuple[int, ...]:
        m, p = self._m, self._p()
        return {
            "m": (m,),
            "mm": (m, m),
            "n": (m + 1,),
            "nn": (m + 1, m + 1),
            "p": (p,),
            "pp": (p, p),
        }[kind]

    def state_dict(self) -> dict[str, Any]:
        """Complete state as plain numpy arrays and Python scalars.

        Returns
        -------
        dict
            ``"algorithm"`` (str), ``"format"`` (int), ``"dim"`` (int ``m``) and one
            entry per state variable (arrays are copies).
        """
        out: dict[str, Any] = {"algorithm": self.algorithm, "format": STATE_FORMAT, "dim": self._m}
        for name, kind in self._fields.items():
            val = getattr(self, "_" + name)
            if kind == "float":
                out[name] = float(val)
            elif kind == "float?":  # optional: None where not given (NaN internally)
                out[name] = None if math.isnan(val) else float(val)
            elif kind == "int":
                out[name] = int(val)
            elif kind == "bool":
                out[name] = bool(val)
            elif kind == "str":
                out[name] = str(val)
            else:
                out[name] = np.array(val, dtype=np.float64, copy=True)
        return out

    @classmethod
    def from_state_dict(cls, state: Mapping[str, Any]) -> Self:
        """Restore an estimator from :meth:`state_dict`.

        Parameters
        ----------
        state : mapping
            A state dictionary of this algorithm.

        Returns
        -------
        RecursiveEstimator
            An estimator whose further updates are bit-identical to the original's.

        Raises
        ------
        ValueError
            If the state belongs to another algorithm, has another format, misses or
            adds entries, has arrays whose shapes do not match its ``dim``, or has values
            the constructor would refuse (``forgetting`` outside (0, 1], non-finite
            arrays, a negative count, an indefinite information matrix, ...; see
            ``_check_state``).
        TypeError
            If a scalar entry has the wrong type (a string for a number, a float count).
        """
        if not isinstance(state, Mapping):
            raise ValueError(f"`state` must be a mapping; got {type(state).__name__}")
        alg = state.get("algorithm")
        alg = None if alg is None else str(np.asarray(alg))  # also a 0-d array from np.load
        if alg != cls.algorithm:
            raise ValueError(
                f"`state` is a state of {alg!r}, not of {cls.algorithm!r}; restore it with "
                "that algorithm's class"
            )
        fmt = state.get("format")
        if fmt is None or np.asarray(fmt).shape != () or int(np.asarray(fmt)) != STATE_FORMAT:
            raise ValueError(f"`state` has format {fmt!r}; expected {STATE_FORMAT}")
        self = cls.__new__(cls)
        self._load(state)
        return self

    def _load(self, state: Mapping[str, Any]) -> None:
        expected = set(self._fields) | {"algorithm", "format", "dim"}
        got = set(state)
        if got != expected:
            missing, extra = sorted(expected - got), sorted(got - expected)
            raise ValueError(f"`state` entries do not match: missing {missing}, unexpected {extra}")
        m = np.asarray(state["dim"])
        if m.shape != () or not np.issubdtype(m.dtype, np.integer) or int(m) < 1:
            raise ValueError(f"`state['dim']` must be a positive int; got {state['dim']!r}")
        m = int(m)
        values = {}
        for name, kind in self._fields.items():
            values[name] = _restore_value(state[name], kind, f"state[{name!r}]")
        # shapes (those of "p" / "pp" entries may depend on restored scalars)
        old_m = getattr(self, "_m", None)
        self._m = m
        try:
            for name, kind in self._fields.items():
                if kind in _ARRAY_KINDS and values[name].shape != self._shape(kind, values):
                    raise ValueError(
                        f"`state[{name!r}]` must have shape {self._shape(kind, values)} for "
                        f"dim {m}; got {values[name].shape}"
                    )
            self._check_state(values)
        except BaseException:
            if old_m is None:
                del self._m
            else:
                self._m = old_m
            raise
        for name, val in values.items():
            setattr(self, "_" + name, val)

    def _check_state(self, values: dict[str, Any]) -> None:
        """Validate restored values as the constructor validates its arguments.

        Entries are checked by name where present: ``forgetting`` in (0, 1]; counters
        non-negative (``n_resync <= n``, ``n_accepted <= n i_max``); ``noise_var``
        positive; ``P``, ``R``, ``Rp``, ``cov``, ``prior_cov``, ``prior_precision``
        symmetric positive definite; ``precision`` symmetric; ``Omega`` symmetric
        negative semi-definite; the damping settings as the constructors require.
        Subclasses add their own checks (and call this one).
        """
        key = "state[{!r}]".format
        if "forgetting" in values:
            _validate.as_forgetting(values["forgetting"], key("forgetting"))
        n = values.get("n", 0)
        if "n_resync" in values and values["n_resync"] > n:
            raise ValueError(
                f"`state['n_resync']` must not exceed `state['n']` ({n}); got {values['n_resync']}"
            )
        if "noise_var" in values and not (
            self._noise_var_optional and math.isnan(values["noise_var"])
        ):
            _validate.as_real_scalar(values["noise_var"], key("noise_var"), positive=True)
        for name in ("P", "R", "Rp", "cov", "prior_cov", "prior_precision"):
            if name in values:
                _check_pd(values[name], key(name))
        for name in ("precision", "Omega"):
            if name in values:
                _validate.as_symmetric_matrix(values[name], key(name))
        if "Omega" in values:
            _validate.as_psd_matrix(
                -values["Omega"], f"-{key('Omega')} (it must be negative semi-definite)"
            )
        if "damping" in values:
            lo, hi = values["damping_min"], values["damping_max"]
            if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 < lo <= hi):
                raise ValueError(
                    f"`state['damping_min']`, `state['damping_max']` must be finite with "
                    f"0 < min <= max; got {lo!r}, {hi!r}"
                )
            if not lo <= values["damping"] <= hi:
                raise ValueError(
                    f"`state['damping']` must lie in [{lo:g}, {hi:g}]; got {values['damping']!r}"
                )
            if not (np.isfinite(values["iota"]) and values["iota"] > 1.0):
                raise ValueError(
                    f"`state['iota']` must be a finite number > 1; got {values['iota']!r}"
                )
            if values["i_max"] < 1:
                raise ValueError(f"`state['i_max']` must be at least 1; got {values['i_max']}")
            if "n_accepted" in values and values["n_accepted"] > n * values["i_max"]:
                raise ValueError(
                    f"`state['n_accepted']` must not exceed n * i_max = {n * values['i_max']}; "
                    f"got {values['n_accepted']}"
                )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(m={self._m}, n_samples={self.n_samples}, "
            f"forgetting={self.forgetting:g}, estimate={np.array2string(self._theta)})"
        )


# ---------------------------------------------------------------------- helpers
_ARRAY_KINDS = ("m", "mm", "n", "nn", "p", "pp")


def _restore_value(val: Any, kind: str, key: str) -> Any:
    """One state entry as the type its kind declares, refusing what would need a cast."""
    if kind == "float":
        return _validate.as_real_scalar(val, key, finite=False)
    if kind == "float?":
        if isinstance(val, np.ndarray) and val.shape == () and val.dtype == object:
            val = val.item()  # a None through np.save / np.load(allow_pickle=True)
        if val is None:
            return math.nan
        return _validate.as_real_scalar(val, key, finite=False)
    if kind == "int":
        if isinstance(val, np.ndarray) and val.shape == () and val.dtype.kind in "iu":
            val = val.item()
        return _validate.as_int(val, key, minimum=0)
    if kind == "bool":
        if isinstance(val, np.ndarray) and val.shape == () and val.dtype.kind == "b":
            val = val.item()
        if not isinstance(val, (bool, np.bool_)):
            raise TypeError(f"`{key}` must be a bool; got {type(val).__name__} {val!r}")
        return bool(val)
    if kind == "str":
        return str(np.asarray(val))
    return np.array(_validate.as_finite_array(val, key), dtype=np.float64, copy=True)


def _check_pd(A: np.ndarray, key: str) -> None:
    """Raise unless ``A`` is symmetric positive definite (Cholesky)."""
    A = _validate.as_symmetric_matrix(A, key)
    try:
        np.linalg.cholesky(A)
    except np.linalg.LinAlgError:
        ev = float(np.linalg.eigvalsh(A)[0])
        raise ValueError(
            f"`{key}` must be symmetric positive definite; smallest eigenvalue is {ev:.3g}"
        ) from None


def as_prior_information(P0: ArrayLike | float, p: int, name: str = "P0") -> np.ndarray:
    """Return the prior information ``P0^-1`` for ``P0 = c I`` (a scalar) or a matrix.

    Parameters
    ----------
    P0 : float or array_like, shape (p, p)
        Initial inverse information ``P_0`` (the thesis's ``c I`` with a large ``c``),
        symmetric positive definite.
    p : int
        Size.
    name : str, optional
        Argument name for messages.

    Returns
    -------
    numpy.ndarray, shape (p, p)
        ``P0^-1``.

    Raises
    ------
    ValueError
        If ``P0`` is not a positive scalar or a symmetric positive-definite ``(p, p)``
        matrix.
    """
    arr = _validate.as_finite_array(P0, name)
    if arr.ndim == 0:
        if not arr > 0:
            raise ValueError(f"`{name}` must be positive; got {float(arr)!r}")
        with np.errstate(over="ignore"):
            Rp = np.eye(p) / float(arr)
    else:
        if arr.shape != (p, p):
            raise ValueError(
                f"`{name}` must be a scalar or have shape ({p}, {p}); got {arr.shape}"
            )
        arr = _validate.as_psd_matrix(arr, name, strict=True)
        Rp = _linalg.cholesky_inverse(arr)
    inverse_or_raise(Rp, name)
    return Rp


def inverse_or_raise(R: np.ndarray, name: str) -> np.ndarray:
    """``R^-1`` (the initial ``P``) of an information matrix built from argument ``name``.

    Raises
    ------
    ValueError
        Naming ``name``, if ``R`` or its inverse is not finite in floating point (e.g.
        ``P0 = 1e308``, whose information ``1e-308`` has the inverse ``inf``): such a
        state could not be updated, saved and restored.
    """
    with np.errstate(all="ignore"):
        ok = bool(np.isfinite(R).all())
        if ok:
            try:
                P = _linalg.cholesky_inverse(R)
            except np.linalg.LinAlgError:
                P = None
            ok = P is not None and bool(np.isfinite(P).all())
    if not ok:
        top = float(np.max(np.abs(R))) if np.isfinite(R).all() else math.inf
        raise ValueError(
            f"`{name}` is beyond what float64 can invert: the prior information it gives "
            f"(largest entry {top!r}) and its inverse must both be finite; keep its scale "
            "well inside 1e-300 to 1e300"
        )
    return P


def as_bool(x: object, name: str) -> bool:
    """Return ``x`` if it is a bool, else raise ``TypeError``."""
    if not isinstance(x, (bool, np.bool_)):
        raise TypeError(f"`{name}` must be a bool; got {type(x).__name__}")
    return bool(x)


def information_step(
    R: np.ndarray,
    P: np.ndarray,
    Rp: np.ndarray,
    d: np.ndarray,
    w: float,
    lam: float,
    forget_prior: bool,
) -> tuple[np.ndarray, np.ndarray, bool]:
    r"""One step of the information recursion (module notes); nothing is modified.

    Parameters
    ----------
    R, P : numpy.ndarray, shape (p, p)
        Information and its inverse.
    Rp : numpy.ndarray, shape (p, p)
        Prior information (kept unless ``forget_prior``).
    d : numpy.ndarray, shape (p,)
        Regressor / data row.
    w : float
        Weight of :math:`d d^T` (1, or :math:`1/(2 s^2)` for B-TLS).
    lam : float
        Forgetting factor.
    forget_prior : bool
        Forget the prior with the data (the thesis's recursion).

    Returns
    -------
    R_new, P_new : numpy.ndarray
        Updated matrices.
    resynced : bool
        Whether ``P_new`` was recomputed from ``R_new`` (loss of definiteness).

    Raises
    ------
    FloatingPointError
        If the new state is not finite or ``R_new`` is not positive definite.
    """
    dd = d[:, None] * d[None, :]  # np.outer without its overhead
    if lam == 1.0 or forget_prior:
        R_new = lam * R + w * dd
        Pd = P @ d
        den = lam + w * float(d @ Pd)
        P_new = (P - (w / den) * (Pd[:, None] * Pd[None, :])) / lam
        P_new = 0.5 * (P_new + P_new.T)
        # a non-finite entry makes the sum non-finite (a finite sum can only overflow, which
        # then merely triggers the exact recomputation below)
        ok = den > 0.0 and float(np.diagonal(P_new).min()) > 0.0 and math.isfinite(P_new.sum())
        resynced = not ok
    else:
        R_new = lam * R + w * dd + (1.0 - lam) * Rp
        resynced = True
    if not math.isfinite(R_new.sum()) and not np.isfinite(R_new).all():
        raise FloatingPointError("the information matrix overflowed; the state is unchanged")
    if resynced:
        try:
            P_new = _linalg.cholesky_inverse(R_new)
        except np.linalg.LinAlgError:
            raise FloatingPointError(
                "the information matrix is not positive definite in floating point (no "
                "excitation with a forgotten prior, or a prior information P0^-1 too small "
                "to register beside the data: a smaller P0); the state is unchanged"
            ) from None
        if not np.isfinite(P_new).all():
            raise FloatingPointError("P = R^-1 overflowed; the state is unchanged")
    return R_new, P_new, resynced and (lam == 1.0 or forget_prior)


def theta_from_direction(z: np.ndarray) -> np.ndarray:
    r"""Return :math:`\theta = -z_{1:m} / z_{m+1}` (thesis Alg. 3-5, line "theta <- -z12/z22").

    Raises
    ------
    FloatingPointError
        If :math:`z_{m+1} = 0` or the result is not finite.
    """
    last = float(z[-1])
    if last == 0.0:
        raise FloatingPointError("the iterate has a zero last entry (no theta); state unchanged")
    th = z[:-1] * (-1.0 / last)
    if not math.isfinite(th.sum()):
        raise FloatingPointError("the new estimate is not finite; the state is unchanged")
    return th


def normal_or_raise(mean: np.ndarray, precision: np.ndarray, what: str) -> Normal:
    """``Normal.from_precision`` with a message saying why a precision is unusable."""
    try:
        return Normal.from_precision(mean, precision)
    except ValueError:
        ev = np.linalg.eigvalsh(0.5 * (precision + precision.T))
        raise ValueError(
            f"the {what} precision at the current estimate is not positive definite "
            f"(smallest eigenvalue {ev[0]:.3g}): the estimate is not yet near a mode"
        ) from None


def ratio_derivatives_1(
    theta: np.ndarray, A: np.ndarray, S: np.ndarray
) -> tuple[float, np.ndarray, np.ndarray]:
    r"""Value, gradient, Hessian of :math:`t^T A t / t^T S t` at one ``theta`` (fast path).

    The same formulas as :func:`bingham_bayes._linalg.ratio_derivatives` (corrected eq.
    4.40c) without the batching machinery, for the per-sample hot loops; the two are
    checked against each other and against torch autograd in ``tests/recursive``.

    Parameters
    ----------
    theta : numpy.ndarray, shape (m,)
        Parameters; :math:`t = [\theta; -1]`.
    A, S : numpy.ndarray, shape (m + 1, m + 1)
        Symmetric numerator and denominator matrices (:math:`t^T S t > 0`).

    Returns
    -------
    tuple
        ``(f, grad, hess)`` with shapes ``()``, ``(m,)``, ``(m, m)`` (Hessian symmetrised).
    """
    t = extend1(theta)
    At = A @ t
    St = S @ t
    a = float(t @ At)
    b = float(t @ St)
    gA, gS = At[:-1], St[:-1]
    f = a / b
    # written with f = a / b and s = gS / b so that no power of b appears: b**3 overflows
    # (a Python OverflowError) for t'St beyond 1e103, e.g. Sigma in units of 1e300
    s = gS / b
    grad = (2.0 / b) * (gA - f * gS)
    cross = gA[:, None] * s[None, :]
    hess = (2.0 / b) * (
        A[:-1, :-1] - 2.0 * (cross + cross.T) + (4.0 * f) * (s[:, None] * s[None, :] * b)
        - f * S[:-1, :-1]
    )
    return f, grad, 0.5 * (hess + hess.T)


def extend1(theta: np.ndarray) -> np.ndarray:
    """Return ``t = [theta; -1]`` for one ``theta`` of shape ``(m,)`` (fast path)."""
    t = np.empty(theta.shape[0] + 1)
    t[:-1] = theta
    t[-1] = -1.0
    return t
