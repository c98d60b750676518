r"""
Out of core: a line fit on more rows than memory holds, with Dask
=================================================================

With a noise covariance :math:`\Sigma` common to every row, the B-GTLS posterior depends
on the data only through :math:`\sum_i d_i d_i^T` and the row count. Pass a
``dask.array`` of rows to ``from_data`` and these sums are computed in one pass over its
chunks: the rows are never gathered in one place, so the data may live on disk (a Zarr
store, ``.npy`` memory maps) or on a cluster. The result is that of the in-memory fit.
``pip install bingham-bayes[dask]`` installs Dask.

This page uses Dask's ``"synchronous"`` scheduler (one thread, no pool) so that it
builds anywhere; with a ``dask.distributed.Client`` open the same calls run on the
cluster.
"""

# %%
# Rows in chunks on disk
# ----------------------
# Two million rows of a line with noise on x and y, written chunk by chunk into a
# Zarr store (a real data set would already be there); 16 chunks of 125,000 rows.
import tempfile
from pathlib import Path

import dask
import dask.array as da
import numpy as np
import zarr

from bingham_bayes import BGTLSPosterior

Sigma = np.array([[0.2, 0.05], [0.05, 0.1]])  # noise of [x, y], common to every row
rows, chunk = 2_000_000, 125_000
store = Path(tempfile.mkdtemp()) / "rows.zarr"
z = zarr.create_array(str(store), shape=(rows, 2), chunks=(chunk, 2), dtype="f8")
L = np.linalg.cholesky(Sigma)
for k, a in enumerate(range(0, rows, chunk)):
    rng = np.random.default_rng([7, k])
    x = 2.0 * rng.standard_normal(chunk)
    z[a : a + chunk] = np.column_stack([x, 1.5 * x + 0.5]) + rng.standard_normal((chunk, 2)) @ L.T

# %%
# The fit
# -------
# ``from_data`` sees a Dask array and sums the chunks; ``intercept=True`` inserts the
# exact column of ones chunk by chunk too. The MAP, the default (errors-in-variables)
# interval and the Laplace approximation then come from the summary.
D = da.from_zarr(str(store))
with dask.config.set(scheduler="synchronous"):
    post = BGTLSPosterior.from_data(D, Sigma, intercept=True)
print(post)
print("MAP [slope, intercept]:", np.round(post.map(), 5))
lo, hi = post.interval(0.95)
print("95% interval, slope:", np.round([lo[0], hi[0]], 5))

# %%
# The same rows in memory give the same posterior (to round-off: the chunks are summed
# in another order).
ref = BGTLSPosterior.from_data(np.asarray(z[:]), Sigma, intercept=True)
print("largest relative difference of the MAP:", np.max(np.abs(post.map() / ref.map() - 1)))

# %%
# A NaN in a chunk is found during the pass, with the message of the in-memory path:
bad = da.concatenate([D[:1000], da.from_array(np.array([[np.nan, 1.0]])), D[1000:2000]])
try:
    with dask.config.set(scheduler="synchronous"):
        BGTLSPosterior.from_data(bad, Sigma)
except ValueError as exc:
    print(exc)

# %%
# Per-row variances
# -----------------
# With a variance per row and column (``row_var``, a Dask array too) there is no
# sufficient statistic: the posterior keeps the lazy arrays and every evaluation of the
# kernel, each Newton step of the MAP among them, is one pass over the chunks. The
# default interval is the errors-in-variables one, as in memory.
# Here the rows are made lazily by Dask itself: a noise sd on x and y that grows along
# the record, and the variances of every row in ``row_var``.
n_het = 200_000
gen = da.random.default_rng(3)
x_true = 2.0 * gen.standard_normal(n_het, chunks=chunk)
var = da.stack([0.05 + 0.3 * da.linspace(0, 1, n_het, chunks=chunk),
                0.02 + 0.2 * da.linspace(0, 1, n_het, chunks=chunk)], axis=1)
noise = da.sqrt(var) * gen.standard_normal((n_het, 2), chunks=(chunk, 2))
D_het = da.stack([x_true, 1.5 * x_true + 0.5], axis=1) + noise
with dask.config.set(scheduler="synchronous"):
    het = BGTLSPosterior.from_data(D_het, row_var=var, intercept=True)
    lo, hi = het.interval(0.95)
print(het)
print("MAP:", np.round(het.map(), 5), "95% interval, slope:", np.round([lo[0], hi[0]], 5))

# %%
# Streaming estimators read chunks too
# ------------------------------------
# The recursive estimators' ``update_many`` takes the Dask array (one chunk in memory at
# a time) or any iterable of row blocks, with the state of row-by-row updates.
from bingham_bayes.recursive import RLS  # noqa: E402

with dask.config.set(scheduler="synchronous"):
    rls = RLS(1, noise_var=0.1).update_many(D[:50_000, :] - np.array([0.0, 0.5]))
print("RLS slope after 50,000 rows (noisy x: attenuated):", np.round(rls.estimate, 4))
