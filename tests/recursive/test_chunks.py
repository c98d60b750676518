"""``update_many`` from row blocks: a list, a generator, a Dask array.

The state after a stream of blocks is compared with row-by-row ``update`` calls **bit
for bit** (``np.array_equal`` on every entry of ``state_dict``): the same step runs on
the same float64 rows, whatever the block boundaries.
"""

from __future__ import annotations

import numpy as np
import pytest

from bingham_bayes.recursive import BRGTLS, IILRTLS, LRTLS, RGTLS, RLS, RTLS, VBRTLS

MAKERS = {
    "RLS": lambda: RLS(2, noise_var=0.5),
    "RTLS": lambda: RTLS(2),
    "RGTLS": lambda: RGTLS(np.diag([0.3, 0.2, 0.5])),
    "BRGTLS": lambda: BRGTLS(np.diag([0.3, 0.2, 0.5]), prior=-0.5 * np.eye(3)),
    "IILRTLS": lambda: IILRTLS(2, noise_var=0.5),
    "LRTLS": lambda: LRTLS(np.ones(2), 10.0 * np.eye(2), noise_var=0.5),
    "VBRTLS": lambda: VBRTLS(np.ones(2), 10.0 * np.eye(2), noise_var=0.5),
}


def _data(n=157, seed=7):
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((n, 2))
    y = X @ [1.5, -0.7] + 0.3 * rng.standard_normal(n)
    return np.column_stack([X + 0.3 * rng.standard_normal((n, 2)), y])


def _row_by_row(make, D):
    est = make()
    for d in D:
        est.update(d)
    return est.state_dict()


def _equal(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert np.array_equal(np.asarray(a[k]), np.asarray(b[k])), k


def _splits(D, sizes):
    edges = np.cumsum([0, *sizes])
    return [D[a:b] for a, b in zip(edges[:-1], edges[1:], strict=True)]


@pytest.mark.parametrize("name", sorted(MAKERS))
def test_blocks_equal_row_by_row_bit_for_bit(name):
    make, D = MAKERS[name], _data()
    want = _row_by_row(make, D)
    blocks = _splits(D, [1, 50, 0, 63, 43])
    _equal(want, make().update_many(blocks).state_dict())
    _equal(want, make().update_many(b for b in blocks).state_dict())
    _equal(want, make().update_many(D).state_dict())


@pytest.mark.parametrize("name", ["RLS", "BRGTLS", "LRTLS"])
def test_dask_array_equals_row_by_row(name):
    da = pytest.importorskip("dask.array")
    dask = pytest.importorskip("dask")
    make, D = MAKERS[name], _data()
    want = _row_by_row(make, D)
    with dask.config.set(scheduler="synchronous"):
        lazy = da.from_array(D, chunks=((40, 40, 77), (2, 1)))
        _equal(want, make().update_many(lazy).state_dict())
        _equal(want, make().update_many(iter([lazy[:40], D[40:]])).state_dict())


def test_bad_block_mid_stream_rolls_back():
    D = _data()
    est = RLS(2, noise_var=0.5).update_many(D[:10])
    before = est.state_dict()
    bad = D[20:30].copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"`D \(block 1\)` must be finite; entry \(3, 1\)"):
        est.update_many(b for b in [D[10:20], bad])
    _equal(before, est.state_dict())
    with pytest.raises(ValueError, match=r"`D \(block 0\)` must have shape \(M, 3\)"):
        est.update_many(iter([D[:, :2]]))
    with pytest.raises(TypeError, match="complex"):
        est.update_many([D[:3] * 1j])
    _equal(before, est.state_dict())


def test_dask_bad_input():
    da = pytest.importorskip("dask.array")
    dask = pytest.importorskip("dask")
    D = _data()
    est = RLS(2, noise_var=0.5)
    before = est.state_dict()
    with pytest.raises(ValueError, match=r"`D` must have shape \(M, 3\)"):
        est.update_many(da.from_array(D[:, :2]))
    with pytest.raises(TypeError, match="complex"):
        est.update_many(da.from_array(D * 1j))
    Dd = da.from_array(D, chunks=50)
    with pytest.raises(ValueError, match="unknown chunk sizes"):
        est.update_many(Dd[Dd[:, 0] > -1e9])
    bad = D.copy()
    bad[120, 0] = np.inf
    with (
        dask.config.set(scheduler="synchronous"),
        pytest.raises(ValueError, match=r"`D \(row chunk 2\)` must be finite; entry \(20, 0\)"),
    ):
        est.update_many(da.from_array(bad, chunks=50))
    _equal(before, est.state_dict())
