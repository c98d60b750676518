"""Row blocks for ``RecursiveEstimator.update_many``: an array, a Dask array or a stream.

``update_many`` takes

* an array_like of shape (M, m + 1) (validated whole before any row is absorbed);
* a ``dask.array.Array`` of shape (M, m + 1), read one row chunk at a time (one chunk
  in memory; each chunk is computed on whatever Dask scheduler is active);
* an iterable of row blocks (each an array_like of shape (M_k, m + 1)): a generator or
  iterator, or a list / tuple whose first item is a 2-D array, read block by block.

Blocks after the first are validated as they arrive (the numpy checks and messages,
naming ``D`` and the block); ``update_many`` rolls the state back to before the call on
any error, so a stream, too, is absorbed all or nothing. Each row goes through the same
step as :meth:`~bingham_bayes.recursive._base.RecursiveEstimator.update`: the state is
bit-identical to row-by-row updates, whatever the block boundaries.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Iterator

import numpy as np

from .. import _validate

__all__ = ["row_blocks"]


def _check(block, n: int, name: str) -> np.ndarray:
    B = _validate.as_finite_array(block, name)
    if B.ndim != 2 or B.shape[1] != n:
        raise ValueError(f"`{name}` must have shape (M, {n}); got {B.shape}")
    return B


def _is_stream(D) -> bool:
    if isinstance(D, np.ndarray) or not isinstance(D, Iterable):
        return False
    if isinstance(D, (list, tuple)):
        return len(D) > 0 and np.ndim(D[0]) == 2
    return isinstance(D, Iterator) or not hasattr(D, "__len__")


def _dask_blocks(D, n: int) -> Iterator[np.ndarray]:
    for k in range(D.numblocks[0]):
        yield _check(D.blocks[k].compute(), n, f"D (row chunk {k})")


def _stream(D, n: int) -> Iterator[np.ndarray]:
    for k, block in enumerate(D):
        if _is_dask(block):
            yield from _dask_blocks(_as_lazy_rows(block, n, f"D (block {k})"), n)
        else:
            yield _check(block, n, f"D (block {k})")


def _is_dask(x) -> bool:
    da = sys.modules.get("dask.array")
    return da is not None and isinstance(x, da.Array)


def _as_lazy_rows(D, n: int, name: str):
    err = _validate._kind_error(D, name, "a real numeric array")
    if err is not None:
        raise err
    if D.dtype.kind not in "biuf":
        raise ValueError(
            f"`{name}` must be a real numeric array; got a dask Array of dtype {D.dtype}"
        )
    if D.ndim != 2 or D.shape[1] != n:
        raise ValueError(f"`{name}` must have shape (M, {n}); got {D.shape}")
    if any(np.isnan(c) for c in D.chunks[0]):
        raise ValueError(
            f"`{name}` has unknown chunk sizes (shape {D.shape}); call "
            "`compute_chunk_sizes()` first"
        )
    return D.astype(np.float64).rechunk({1: -1})


def row_blocks(D, n: int) -> Iterable[np.ndarray]:
    """Return validated float64 row blocks of ``D`` (see the module docstring), lazily."""
    if _is_dask(D):
        return _dask_blocks(_as_lazy_rows(D, n, "D"), n)
    if _is_stream(D):
        return _stream(D, n)
    return [_check(D, n, "D")]
