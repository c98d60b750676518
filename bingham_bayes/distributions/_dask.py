r"""B-(G)TLS posteriors from rows held in a Dask array (private; ``pip install .[dask]``).

With a common noise covariance :math:`\Sigma` the posteriors depend on the rows only
through :math:`\sum_i w_i d_i d_i^T`, the row count and (``BTLSPosterior``,
``NormalPriorTLSPosterior``: the constant-column check) the column ranges. These are
computed in **one pass** over the chunks of the Dask array, which also checks that every
entry is finite; the rows are never gathered in one place. The errors-in-variables (EIV)
term of the default interval at the MAP, :math:`C = n K(\hat\theta, \Sigma)`
(``_eiv.py``), needs nothing of the rows but their count, so with a common
:math:`\Sigma` no second pass is needed: the MAP, the Laplace and the EIV intervals come
from the summary, exactly as on the in-memory path.

Per-row variances (a Dask array ``row_var=`` or ``Sigma`` of shape (N, m + 1)) have no
sufficient statistic: the posterior keeps the lazy arrays (:class:`DaskRows`) and every
evaluation of the log kernel or its derivatives (each damped-Newton step of the MAP, the
curvature and the EIV term of the interval) is one pass over the chunks. The first pass
validates the variances, finds non-finite entries, and sums the Gram matrix and the mean
covariance that give the Newton start, as the numpy path does.

Every number equals the in-memory path's to round-off (the same formulas on sums taken
in another order; tested to 1e-10 relative), so the intervals' measured coverage (quoted
in each ``interval`` docstring) is that of the in-memory intervals. The per-row path has
no progress bar: each pass is one ``dask.compute`` (a ``dask.distributed`` dashboard, or
``dask.diagnostics.ProgressBar`` on a local scheduler, shows it).

The per-chunk statistics are stacked in chunk order and summed here in that order, so a
result does not depend on the scheduler (threads, processes, synchronous or a
``dask.distributed`` cluster: whatever is active when the pass runs).

Nothing here imports Dask at import time: :func:`is_dask_array` only looks at
``sys.modules``.
"""

from __future__ import annotations

import sys

import numpy as np

from .. import _linalg, _validate
from ..tls import as_row_sigmas
from ._bgtls_input import _diag_stack, with_intercept_rows, with_intercept_sigma
from ._rows_kernel import rows_kernel

__all__ = ["DaskRows", "gram_summary", "is_dask_array", "is_dask_rows", "rows_posterior_parts"]

NO_UPDATE = (
    "a posterior from per-row noise in a Dask array is not updated in place: concatenate "
    "the new rows to the Dask arrays (dask.array.concatenate) and call from_data again"
)
FOUND = " (found while passing over the chunks of the Dask array)"


def is_dask_array(x: object) -> bool:
    """Whether ``x`` is a ``dask.array.Array`` (without importing Dask)."""
    da = sys.modules.get("dask.array")
    return da is not None and isinstance(x, da.Array)


def is_dask_rows(rows: object) -> bool:
    """Whether a posterior's ``_rows`` are lazy (a :class:`DaskRows`)."""
    return isinstance(rows, DaskRows)


def _as_lazy(x, name: str, *, ndim: int | None = None):
    """Return a float64 Dask array with checked dtype, rank and known chunk sizes."""
    dtype = x.dtype
    err = _validate._kind_error(x, name, "a real numeric array")
    if err is not None:
        raise err
    if dtype.kind not in "biuf":
        raise ValueError(
            f"`{name}` must be a real numeric array; got a dask Array of dtype {dtype}"
        )
    if ndim is not None and x.ndim != ndim:
        raise ValueError(f"`{name}` must have {ndim} dimension(s); got shape {x.shape}")
    if any(np.isnan(c) for dim in x.chunks for c in dim):
        raise ValueError(
            f"`{name}` has unknown chunk sizes (shape {x.shape}); call "
            f"`{name}.compute_chunk_sizes()` first"
        )
    x = x.astype(np.float64)
    # one chunk across the columns: a block is a set of whole rows
    return x.rechunk({i: -1 for i in range(1, x.ndim)})


def as_dask_data(D, *, min_rows: int | None = None, name: str = "D"):
    """Lazy counterpart of ``tls._as_data``: the same checks and messages, no pass."""
    D = _as_lazy(D, name, ndim=2)
    if D.shape[1] < 2:
        raise ValueError(
            f"`{name}` must have at least 2 columns (m >= 1 regressors and the output "
            f"last); got shape {D.shape}"
        )
    m = D.shape[1] - 1
    need = m if min_rows is None else min_rows
    if D.shape[0] < need:
        raise ValueError(
            f"`{name}` has {D.shape[0]} row(s), fewer than the {need} needed for "
            f"{m} parameter(s); got shape {D.shape}"
        )
    return D


def _weights(lam: float, N: int, start: int, stop: int) -> np.ndarray | None:
    """Rows ``start:stop`` of the numpy path's ``lam ** arange(N - 1, -1, -1)``."""
    if lam == 1.0:
        return None
    return lam ** (N - 1 - np.arange(start, stop, dtype=np.float64))


def _first_bad(blk: np.ndarray, start: int) -> np.ndarray:
    """``[row, col..., value]`` of the first non-finite entry, or ``[-1, ...]``."""
    fin = np.isfinite(blk)
    out = np.full(blk.ndim + 1, -1.0)
    if not fin.all():
        bad = np.argwhere(~fin)[0]
        out[: blk.ndim] = bad
        out[0] += start
        out[-1] = blk[tuple(bad)]
    return out


def _raise_bad(stats: np.ndarray, name: str, ndim: int) -> None:
    """Raise the numpy path's non-finite message for the first bad block, if any."""
    rows = np.flatnonzero(stats[:, 0] >= 0)
    if rows.size:
        b = stats[rows[0], : ndim + 1]
        idx = tuple(int(i) for i in b[:ndim])
        raise ValueError(f"`{name}` must be finite; entry {idx} is {float(b[-1])!r}{FOUND}")


def _stack_blocks(fn, arrays, width: int) -> np.ndarray:
    """Run ``fn(start, *blocks) -> (width,)`` on each row block; stack in chunk order."""
    import dask
    import dask.array as da

    D = arrays[0]
    nb = len(D.chunks[0])
    starts = np.concatenate([[0], np.cumsum(D.chunks[0])[:-1]]).astype(int)

    # the first row of each block, as a (nb,) array of one-element blocks
    offsets = da.from_array(starts, chunks=1)

    def block(start, *blocks):
        return np.asarray(fn(int(start[0]), *blocks), dtype=np.float64)[None, :]

    args = [offsets, "i"]
    for a in arrays:
        args += [a, "ijk" if a.ndim == 3 else "ij"]
    out = da.blockwise(
        block,
        "ij",
        *args,
        adjust_chunks={"i": 1, "j": width},
        dtype=np.float64,
        concatenate=True,
        align_arrays=False,
        meta=np.empty((0, 0)),
    )
    (res,) = dask.compute(out)
    assert res.shape == (nb, width) and starts.size == nb
    return res


def gram_summary(
    D, *, lam: float = 1.0, intercept: bool = False, ranges: bool = False, name: str = "D"
) -> dict:
    """One pass: weighted Gram matrix, row count, column ranges, finiteness.

    Returns ``{"gram", "N", "neff", "colmin", "colmax", "first_row"}`` for the rows
    (with the column of ones inserted when ``intercept``; the column ranges only with
    ``ranges``, else +-inf). Raises the numpy path's
    ``must be finite`` message (with where it was found) for a non-finite entry.
    """
    N, n = D.shape
    k = n + 1 if intercept else n
    width = 3 + k * k + 3 * k + 1

    def fn(start, blk):
        bad = _first_bad(blk, start)
        if bad[0] >= 0:
            return np.concatenate([bad, np.zeros(width - 3)])
        if intercept:
            blk = with_intercept_rows(blk)
        w = _weights(lam, N, start, start + blk.shape[0])
        G = _linalg.weighted_gram(blk, w) if blk.shape[0] else np.zeros((k, k))
        if blk.shape[0] and ranges:  # per column: a strided min(axis=0) is 20x slower
            lo = np.array([blk[:, j].min() for j in range(k)])
            hi = np.array([blk[:, j].max() for j in range(k)])
            first = blk[0]
        else:
            lo, hi, first = np.full(k, np.inf), np.full(k, -np.inf), np.zeros(k)
        wsum = float(blk.shape[0]) if w is None else float(w.sum())
        return np.concatenate([bad, G.ravel(), lo, hi, first, [wsum]])

    stats = _stack_blocks(fn, [D], width)
    _raise_bad(stats, name, 2)
    G = np.sum(stats[:, 3 : 3 + k * k], axis=0).reshape(k, k)
    rest = stats[:, 3 + k * k :]
    neff = float(N) if lam == 1.0 else float(np.sum(rest[:, 3 * k]))
    return {
        "gram": 0.5 * (G + G.T),
        "N": int(N),
        "neff": neff,
        "colmin": rest[:, :k].min(axis=0),
        "colmax": rest[:, k : 2 * k].max(axis=0),
        "first_row": rest[0, 2 * k :] if N else np.zeros(k),
    }


def check_no_constant_column(summary: dict, cls_name: str) -> None:
    """``_btls_common.check_no_constant_column`` from the column ranges of the pass."""
    if summary["N"] < 2:
        return
    lo, hi = summary["colmin"][:-1], summary["colmax"][:-1]
    top = np.maximum(np.abs(lo), np.abs(hi))
    const = ((hi - lo) <= 1e-12 * top) & (top > 0)
    if np.any(const):
        j = int(np.flatnonzero(const)[0])
        raise ValueError(
            f"column {j} of `D` is constant ({summary['first_row'][j]:.6g} in every row): "
            f"{cls_name} would treat it as a noisy measurement (variance s^2) and bias the "
            "fit. For an intercept drop the column and use "
            "BGTLSPosterior.from_data(D_without_it, Sigma, intercept=True), which models "
            "it as exact"
        )


def data_matrix(D, s2: float, cls_name: str, *, min_rows: int | None = None):
    """``_btls_common.data_matrix`` of a Dask array: ``(-D'D / (2 s^2), N)``, one pass."""
    D = as_dask_data(D, min_rows=min_rows)
    summary = gram_summary(D, ranges=True)
    check_no_constant_column(summary, cls_name)
    return -summary["gram"] / (2.0 * s2), summary["N"]


# ---------------------------------------------------------------------- per-row noise
class _Layout:
    """How a block of rows and noise becomes the numpy path's ``(D, S, w)`` (picklable)."""

    def __init__(self, lam: float, N: int, intercept: bool, name: str):
        self.lam, self.N, self.intercept, self.name = lam, N, intercept, name

    def block(self, start, Db, Vb, *, check: bool):
        if check:
            S = _diag_stack(Vb) if Vb.ndim == 2 else Vb
            S = as_row_sigmas(S, Db.shape[0], Db.shape[1], name=self.name)
        else:
            S = _diag_stack(Vb) if Vb.ndim == 2 else 0.5 * (Vb + np.swapaxes(Vb, 1, 2))
        if self.intercept:
            Db = with_intercept_rows(Db)
            S = with_intercept_sigma(S)
        w = _weights(self.lam, self.N, start, start + Db.shape[0])
        return Db, S, (np.ones(Db.shape[0]) if w is None else w)


class DaskRows:
    """Lazy per-row data of a heteroscedastic ``BGTLSPosterior``: rows, noise, weights.

    ``V`` holds per-row variances (N, n) or covariances (N, n, n) of the user's columns;
    the column of ones of an intercept fit and the forgetting weights are made per chunk.
    Every method but the constructor's summary is one pass over the chunks.
    """

    def __init__(self, D, V, *, lam: float, intercept: bool, name: str):
        self.D, self.V, self.lam, self.intercept, self.name = D, V, lam, intercept, name
        self.N = int(D.shape[0])
        self.n = int(D.shape[1]) + (1 if intercept else 0)
        self.m = self.n - 1
        # what a task needs (picklable, small): never the Dask arrays themselves
        self._lay = _Layout(lam, self.N, intercept, name)

    def summary(self) -> dict:
        """First pass: checks, Gram matrix, mean covariance, whether Sigma_11 vanishes."""
        n, N, lay = self.n, self.N, self._lay
        nd = self.V.ndim
        width = 3 + (nd + 1) + 2 * n * n + 2

        def fn(start, Db, Vb):
            badD = _first_bad(Db, start)
            badV = _first_bad(Vb, start)
            if badD[0] >= 0 or badV[0] >= 0:
                out = np.zeros(width)
                out[:3] = badD
                out[3 : 3 + nd + 1] = badV
                return out
            if Vb.ndim == 2 and np.any(Vb < 0):
                bad = tuple(int(i) for i in np.argwhere(Vb < 0)[0])
                raise ValueError(
                    f"`{lay.name}` must hold non-negative variances; entry "
                    f"{(bad[0] + start, bad[1])} is {Vb[bad]:.3g}{FOUND}"
                )
            try:
                Db, S, w = lay.block(start, Db, Vb, check=True)
            except ValueError as exc:  # name the global row
                raise ValueError(_shift_row(str(exc), lay.name, start) + FOUND) from None
            G = _linalg.weighted_gram(Db, w)
            Sw = np.einsum("n,nij->ij", w, S)
            noisy = float(np.any(S[:, :-1, :-1]))
            parts = [badD, np.full(nd + 1, -1.0), G.ravel(), Sw.ravel(), [noisy, w.sum()]]
            return np.concatenate(parts)

        stats = _stack_blocks(fn, [self.D, self.V], width)
        _raise_bad(stats[:, :3], "D", 2)
        _raise_bad(stats[:, 3 : 3 + nd + 1], self.name, nd)
        o = 3 + nd + 1
        G = np.sum(stats[:, o : o + n * n], axis=0).reshape(n, n)
        Sw = np.sum(stats[:, o + n * n : o + 2 * n * n], axis=0).reshape(n, n)
        self.gram = 0.5 * (G + G.T)
        self.S_sum = Sw
        self.noisy = bool(np.any(stats[:, o + 2 * n * n]))
        self.S_sum_w = float(np.sum(stats[:, o + 2 * n * n + 1]))
        self.neff = float(N) if self.lam == 1.0 else self.S_sum_w
        return {"gram": self.gram, "S_sum": Sw, "noisy": self.noisy}

    def newton_start(self, has_prior: bool):
        """Return the numpy path's GTLS start of the MAP search, from the first pass's sums."""
        import warnings

        from ..tls import NonUniqueSolutionWarning, _gtls_eig

        if not (self.N >= self.m and self.neff > 0):
            return None
        wsum = float(self.S_sum_w)
        with warnings.catch_warnings():
            if has_prior:
                warnings.simplefilter("ignore", NonUniqueSolutionWarning)
            try:
                return _gtls_eig(self.gram, self.S_sum / wsum, rtol=1e-10)
            except ValueError:
                if not has_prior:
                    raise
        return None

    def is_proper(self) -> bool:
        """``BGTLSPosterior.is_proper`` without a prior: noise-free regressors, X'WX > 0."""
        if self.noisy:
            return False
        return bool(np.linalg.eigvalsh(self.gram[:-1, :-1])[0] > 0)

    def sigma(self):
        """Return the per-row covariances as a lazy Dask array (N, n, n)."""
        intercept = self.intercept

        def blk(Vb):
            S = _diag_stack(Vb) if Vb.ndim == 2 else 0.5 * (Vb + np.swapaxes(Vb, 1, 2))
            return with_intercept_sigma(S) if intercept else S

        n = self.n
        if self.V.ndim == 2:
            return self.V.map_blocks(blk, new_axis=2, chunks=(self.V.chunks[0], (n,), (n,)))
        return self.V.map_blocks(blk, chunks=(self.V.chunks[0], (n,), (n,)))

    def kernel(self, theta: np.ndarray, order: int):
        """``rows_kernel`` summed over the chunks (one pass); theta of shape (..., m)."""
        m, lay = self.m, self._lay
        lead = theta.shape[:-1]
        flat = theta.reshape(-1, m)
        P = flat.shape[0]
        sizes = [P, P * m, P * m * m][: order + 1]
        width = int(sum(sizes))

        def fn(start, Db, Vb):
            Db, S, w = lay.block(start, Db, Vb, check=False)
            parts = rows_kernel(flat, Db, S, w, order)
            return np.concatenate([np.ravel(p) for p in parts])

        tot = np.sum(_stack_blocks(fn, [self.D, self.V], width), axis=0)
        out, o = [], 0
        for k, size in enumerate(sizes):
            out.append(tot[o : o + size].reshape(lead + (m,) * k))
            o += size
        if order >= 2:
            h = out[2]
            out[2] = 0.5 * (h + np.swapaxes(h, -1, -2))
        return tuple(out)

    def eiv_c(self, t: np.ndarray) -> np.ndarray:
        """``C = sum_i w_i K_i`` at ``t`` (``_eiv.eiv_terms``' per-row branch), one pass."""
        m, lay = self.m, self._lay

        def fn(start, Db, Vb):
            _, S, w = lay.block(start, Db, Vb, check=False)
            St = np.einsum("nij,j->ni", S, t)
            s = St @ t
            g = St[:, :-1]
            C = np.einsum("n,nij->ij", w / s, S[:, :-1, :-1]) - (g * (w / s**2)[:, None]).T @ g
            return C.ravel()

        return np.sum(_stack_blocks(fn, [self.D, self.V], m * m), axis=0).reshape(m, m)


    def weighted_moments(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        """One pass: ``X' diag(v) X``, ``sum v_i S_i[:-1, :-1]``, ``sum v``, ``sum w``.

        ``v_i = w_i / (t' S_i t)``: the fit's weights at ``t``, as the small-sample
        correction of the default interval reads them (``_small_sample._moments``).
        """
        m, lay = self.m, self._lay

        def fn(start, Db, Vb):
            Db, S, w = lay.block(start, Db, Vb, check=False)
            v = w / np.einsum("i,nij,j->n", t, S, t)
            X = Db[:, :-1]
            M = (X * v[:, None]).T @ X
            Suu = np.einsum("n,nij->ij", v, S[:, :-1, :-1])
            return np.concatenate([M.ravel(), Suu.ravel(), [v.sum(), w.sum()]])

        tot = np.sum(_stack_blocks(fn, [self.D, self.V], 2 * m * m + 2), axis=0)
        M = tot[: m * m].reshape(m, m)
        Suu = tot[m * m : 2 * m * m].reshape(m, m)
        return M, Suu, float(tot[-2]), float(tot[-1])


def _shift_row(msg: str, name: str, start: int) -> str:
    """``as_row_sigmas`` names ``name[i]`` of the block; name the row of the whole array."""
    import re

    return re.sub(
        rf"`{re.escape(name)}\[(\d+)\]`",
        lambda mt: f"`{name}[{int(mt.group(1)) + start}]`",
        msg,
    )


def rows_posterior_parts(D, Sigma, row_var, *, lam: float, intercept: bool) -> DaskRows | None:
    """Return the lazy per-row data for ``BGTLSPosterior.from_data``, or None for a common Sigma.

    ``D`` is already checked (:func:`as_dask_data`). Per-row variances are a Dask (or
    numpy) array of shape (N, n) in ``row_var`` or ``Sigma`` (N != n), or covariances
    (N, n, n) in ``Sigma``; anything else is a common Sigma (returns None).
    """
    N, n = D.shape
    if row_var is not None:
        V, name = row_var, "row_var"
        if tuple(np.shape(V)) != (N, n):
            raise ValueError(
                f"`row_var` must have shape ({N}, {n}), one variance per entry of `D` "
                f"(shape {(N, n)}); got {tuple(np.shape(V))}"
            )
    elif Sigma is not None and (
        (np.ndim(Sigma) == 2 and tuple(np.shape(Sigma)) == (N, n) and N != n) or np.ndim(Sigma) == 3
    ):
        V, name = Sigma, "Sigma"
        if np.ndim(V) == 3 and tuple(np.shape(V)) != (N, n, n):
            raise ValueError(
                f"`Sigma` must have shape ({N}, {n}, {n}) to match `D`; got {np.shape(V)}"
            )
    else:
        return None
    import dask.array as da

    if not is_dask_array(V):
        V = da.from_array(_validate.as_real_array(V, name), chunks=(D.chunks[0],) + V.shape[1:])
    V = _as_lazy(V, name)
    V = V.rechunk((D.chunks[0],) + tuple((s,) for s in V.shape[1:]))
    rows = DaskRows(D, V, lam=lam, intercept=intercept, name=name)
    rows.summary()
    return rows


def bgtls_from_data(cls, D, Sigma, *, row_var, prior, forgetting, intercept, check_t_sigma):
    """``BGTLSPosterior.from_data`` for a Dask array ``D`` (same checks and messages).

    Common Sigma: one pass for the Gram matrix; per-row noise: a :class:`DaskRows`.
    ``check_t_sigma`` is ``bgtls._check_t_sigma`` (passed in: no import cycle).
    """
    from . import _bgtls_input
    from .normal import Normal

    D = as_dask_data(D, min_rows=0)
    N, n = D.shape
    lam = _validate.as_forgetting(forgetting)
    if is_dask_array(Sigma) and (Sigma.ndim < 2 or Sigma.shape == (n, n)):
        Sigma = Sigma.compute()  # a common Sigma is small
    rows = rows_posterior_parts(D, Sigma, row_var, lam=lam, intercept=intercept)
    if rows is None:
        kind, S = _bgtls_input.parse_noise(Sigma, row_var, N, n)
        check_t_sigma(S, "Sigma")
        if intercept:
            S = _bgtls_input.with_intercept_sigma(S)
    k = n + 1 if intercept else n
    m = k - 1
    if prior is None and N < m:
        what = f"{m} parameter(s)" + (" (the intercept included)" if intercept else "")
        raise ValueError(f"`D` has {N} row(s), fewer than the {what}; pass a prior or more data")
    normal = prior if isinstance(prior, Normal) else None
    Phi = np.zeros((k, k))
    if normal is None and prior is not None:
        if rows is not None:
            raise ValueError(
                "a conjugate `prior` (Phi_p) needs a common Sigma; with per-row noise "
                "pass a Normal prior or prepend the prior samples as rows"
            )
        Phi = _validate.as_finite_array(prior, "prior")
        if Phi.shape != (k, k):
            layout = " in the layout [x, 1, y]" if intercept else ""
            raise ValueError(
                f"`prior` (Phi_p) must have shape ({k}, {k}) to match `D`{layout}; got {Phi.shape}"
            )
        try:
            Phi = -_validate.as_psd_matrix(-Phi, "prior")
        except ValueError:
            top = float(np.linalg.eigvalsh(0.5 * (Phi + Phi.T))[-1])
            raise ValueError(
                "`prior` (Phi_p) must be symmetric negative semi-definite; "
                + (f"its largest eigenvalue is {top:.3g}" if top > 0 else "it is not symmetric")
            ) from None
    if rows is not None:
        out = cls._from_rows(
            np.empty((0, k)),
            np.empty((0, k, k)),
            np.empty(0),
            prior=normal,
            n=N,
            neff=rows.neff,
            forgetting=lam,
        )
        out._rows = rows
    else:
        summary = gram_summary(D, lam=lam, intercept=intercept)
        Omega = lam**N * Phi - 0.5 * summary["gram"]
        out = cls(
            Omega, S, prior=normal, n_samples=N, effective_samples=summary["neff"], forgetting=lam
        )
    out._intercept = bool(intercept)
    return out
