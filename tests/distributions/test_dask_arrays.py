"""Posteriors from Dask arrays: the in-memory path, chunk by chunk, without the rows.

Every result is compared with ``from_data`` on the same rows as a numpy array (an
independent computation: one matrix product over all rows, against sums of per-chunk
products), to 1e-10 relative, on the synchronous scheduler and on a real
``dask.distributed.LocalCluster``.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

da = pytest.importorskip("dask.array")
dask = pytest.importorskip("dask")

from bingham_bayes import BGTLSPosterior, BTLSPosterior, simulate_eiv  # noqa: E402
from bingham_bayes.distributions.normal import Normal  # noqa: E402
from bingham_bayes.distributions.normal_prior_tls import NormalPriorTLSPosterior  # noqa: E402

RTOL = 1e-10
SIGMA = np.array([[0.2, 0.05], [0.05, 0.1]])
N = 3000


@pytest.fixture(scope="module")
def rows():
    rng = np.random.default_rng(20261224)
    D = simulate_eiv([1.5], N, Sigma=SIGMA, rng=rng)
    rv = np.array([0.2, 0.1]) * (1.0 + rng.random((N, 2)))
    D_h = np.column_stack([D[:, 0], D[:, 1] + np.sqrt(rv[:, 1]) * rng.standard_normal(N)])
    return D, rv, D_h


@pytest.fixture(params=["synchronous", "local-cluster"])
def scheduler(request):
    if request.param == "synchronous":
        with dask.config.set(scheduler="synchronous"):
            yield request.param
        return
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster),
    ):
        yield request.param


def _no_materialise(monkeypatch):
    """Turning the Dask array into one numpy array (np.asarray) is an error."""

    def refuse(self, *a, **k):
        raise AssertionError("the Dask array was materialised")

    monkeypatch.setattr(da.Array, "__array__", refuse)


def _close(a, b):
    a, b = np.asarray(a), np.asarray(b)
    scale = max(np.max(np.abs(a)), np.finfo(float).tiny)
    np.testing.assert_allclose(b, a, rtol=0, atol=RTOL * scale)


def _same(a, b, confidence=0.95):
    _close(a.map(), b.map())
    for x, y in zip(a.interval(confidence), b.interval(confidence), strict=True):
        _close(x, y)
    _close(a.laplace().cov, b.laplace().cov)
    assert a.n_samples == b.n_samples


CASES = [
    pytest.param({}, id="flat"),
    pytest.param({"intercept": True}, id="intercept"),
    pytest.param({"forgetting": 0.999}, id="forgetting"),
    pytest.param({"prior": Normal([1.0], [[4.0]])}, id="normal-prior"),
    pytest.param({"prior": -0.5 * np.diag([3.0, 1.0])}, id="conjugate-prior"),
]


@pytest.mark.parametrize("kw", CASES)
def test_bgtls_common_sigma(rows, scheduler, kw, monkeypatch):
    D = rows[0]
    ref = BGTLSPosterior.from_data(D, SIGMA, **kw)
    _no_materialise(monkeypatch)
    lazy = BGTLSPosterior.from_data(da.from_array(D, chunks=(701, 1)), SIGMA, **kw)
    _same(ref, lazy)
    _close(ref.Omega, lazy.Omega)
    assert lazy.effective_samples == pytest.approx(ref.effective_samples, rel=RTOL)


def test_btls_and_normal_prior_tls(rows, scheduler, monkeypatch):
    D = rows[0]
    refs = [
        BTLSPosterior.from_data(D, 0.15),
        NormalPriorTLSPosterior.from_data(D, 0.15, prior=Normal([1.0], [[4.0]])),
    ]
    _no_materialise(monkeypatch)
    Dd = da.from_array(D, chunks=997)
    lazies = [
        BTLSPosterior.from_data(Dd, 0.15),
        NormalPriorTLSPosterior.from_data(Dd, 0.15, prior=Normal([1.0], [[4.0]])),
    ]
    for ref, lazy in zip(refs, lazies, strict=True):
        _same(ref, lazy)
        _close(ref.Omega, lazy.Omega)


@pytest.mark.parametrize("kw", [{"intercept": True}, {"prior": Normal([1.0], [[4.0]])}])
def test_bgtls_per_row_variances(rows, scheduler, kw, monkeypatch):
    _, rv, D = rows
    ref = BGTLSPosterior.from_data(D, row_var=rv, **kw)
    _no_materialise(monkeypatch)
    lazy = BGTLSPosterior.from_data(
        da.from_array(D, chunks=800), row_var=da.from_array(rv, chunks=1100), **kw
    )
    # the structural interval needs the rows in memory: refused for Dask per-row noise
    in_memory_only = ("structural",)
    assert lazy.heteroscedastic and lazy.interval_methods == tuple(
        n for n in ref.interval_methods if n not in in_memory_only
    )
    _same(ref, lazy)
    theta = ref.map() + 0.01
    for a, b in zip(
        [ref.log_kernel(theta), ref.grad_log_kernel(theta), ref.hess_log_kernel(theta)],
        [lazy.log_kernel(theta), lazy.grad_log_kernel(theta), lazy.hess_log_kernel(theta)],
        strict=True,
    ):
        _close(a, b)
    assert lazy.is_proper == ref.is_proper


def test_per_row_sigma_and_default_interval(rows):
    _, rv, D = rows
    ref = BGTLSPosterior.from_data(D, rv)  # (N, n) Sigma: per-row variances
    with dask.config.set(scheduler="synchronous"):
        lazy = BGTLSPosterior.from_data(da.from_array(D, chunks=500), da.from_array(rv, chunks=500))
        for x, y in zip(ref.interval(0.9), lazy.interval(0.9), strict=True):
            _close(x, y)
        np.testing.assert_array_equal(lazy.Sigma[:5].compute(), ref.Sigma[:5])
        with pytest.raises(TypeError, match="concatenate"):
            lazy.update(D[:2], Sigma_new=np.diag(rv[0]))


def test_integers_cast_as_numpy(rows):
    Di = np.round(rows[0] * 10).astype(np.int64)
    with dask.config.set(scheduler="synchronous"):
        lazy = BGTLSPosterior.from_data(da.from_array(Di, chunks=1000), SIGMA)
    _close(BGTLSPosterior.from_data(Di, SIGMA).map(), lazy.map())


def _message(fn, *args, **kw):
    with pytest.raises((TypeError, ValueError)) as exc:
        fn(*args, **kw)
    return exc.type, str(exc.value)


@pytest.mark.parametrize(
    "bad",
    [
        pytest.param(np.ones((50, 1)), id="one-column"),
        pytest.param(np.ones(50), id="1-d"),
        pytest.param(np.ones((50, 2)) * (1 + 1j), id="complex"),
    ],
)
def test_bad_input_same_message(bad):
    want = _message(BGTLSPosterior.from_data, bad, SIGMA)
    got = _message(BGTLSPosterior.from_data, da.from_array(bad, chunks=7), SIGMA)
    assert got == want


def test_wrong_columns_for_sigma_same_message(rows):
    D3 = np.column_stack([rows[0], rows[0][:, 0]])
    want = _message(BGTLSPosterior.from_data, D3, SIGMA)
    got = _message(BGTLSPosterior.from_data, da.from_array(D3, chunks=100), SIGMA)
    assert got == want


def test_nan_in_a_chunk_found_during_the_pass(rows):
    D = rows[0].copy()
    D[2345, 1] = np.nan
    D[2400, 0] = np.inf
    _, want = _message(BGTLSPosterior.from_data, D, SIGMA)
    with dask.config.set(scheduler="synchronous"):
        for cls, args in [(BGTLSPosterior, (SIGMA,)), (BTLSPosterior, (0.15,))]:
            typ, got = _message(cls.from_data, da.from_array(D, chunks=300), *args)
            assert typ is ValueError and got.startswith(want) and "found while passing" in got
        rv = rows[1].copy()
        rv[17, 0] = np.nan
        _, want_rv = _message(BGTLSPosterior.from_data, rows[2], row_var=rv)
        _, got = _message(
            BGTLSPosterior.from_data, da.from_array(rows[2], chunks=10), row_var=da.from_array(rv)
        )
        assert got.startswith(want_rv)
        rv[17, 0] = -1.0
        _, got = _message(
            BGTLSPosterior.from_data, da.from_array(rows[2], chunks=10), row_var=da.from_array(rv)
        )
        assert "`row_var` must hold non-negative variances; entry (17, 0)" in got


def test_object_dtype_and_unknown_chunks(rows):
    obj = da.from_array(rows[0].astype(object), chunks=100)
    typ, msg = _message(BGTLSPosterior.from_data, obj, SIGMA)
    assert typ is ValueError and "`D` must be a real numeric array" in msg
    Dd = da.from_array(rows[0], chunks=100)
    unknown = Dd[Dd[:, 0] > -1e9]
    typ, msg = _message(BTLSPosterior.from_data, unknown, 0.15)
    assert typ is ValueError and "unknown chunk sizes" in msg and "compute_chunk_sizes" in msg


def test_constant_column_refused_as_numpy(rows):
    Dc = np.column_stack([np.full(N, 2.0), rows[0][:, 1]])
    want = _message(BTLSPosterior.from_data, Dc, 0.15)
    with dask.config.set(scheduler="synchronous"):
        got = _message(BTLSPosterior.from_data, da.from_array(Dc, chunks=333), 0.15)
    assert got == want


def test_import_does_not_import_dask():
    code = "import sys, bingham_bayes; print('dask' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_per_row_covariances_with_forgetting(rows):
    _, rv, D = rows
    S = np.zeros((N, 2, 2))
    S[:, 0, 0], S[:, 1, 1] = rv[:, 0], rv[:, 1]
    S[:, 0, 1] = S[:, 1, 0] = 0.3 * np.sqrt(rv[:, 0] * rv[:, 1])
    ref = BGTLSPosterior.from_data(D, S, forgetting=0.9995)
    with dask.config.set(scheduler="synchronous"):
        lazy = BGTLSPosterior.from_data(
            da.from_array(D, chunks=700), da.from_array(S, chunks=(900, 2, 2)), forgetting=0.9995
        )
        _same(ref, lazy)
    assert lazy.effective_samples == pytest.approx(ref.effective_samples, rel=RTOL)


@pytest.mark.slow
def test_local_cluster_of_processes(rows):
    """Tasks are pickled to worker processes: they carry a layout, never the arrays."""
    distributed = pytest.importorskip("distributed")
    _, rv, D = rows
    refs = [BGTLSPosterior.from_data(D, SIGMA), BGTLSPosterior.from_data(D, row_var=rv)]
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster),
    ):
        Dd = da.from_array(D, chunks=1000)
        lazies = [
            BGTLSPosterior.from_data(Dd, SIGMA),
            BGTLSPosterior.from_data(Dd, row_var=da.from_array(rv, chunks=1000)),
        ]
        for ref, lazy in zip(refs, lazies, strict=True):
            _same(ref, lazy)


def test_fit_check_of_per_row_dask_noise_equals_numpy(rows, scheduler, monkeypatch):
    # the chi-square fit check over the chunks: the numpy path's statistic and p-value
    _, rv, D = rows
    ref = BGTLSPosterior.from_data(D, row_var=rv, intercept=True).fit_check(null="chi2")
    _no_materialise(monkeypatch)
    lazy = BGTLSPosterior.from_data(
        da.from_array(D, chunks=800), row_var=da.from_array(rv, chunks=1100), intercept=True
    )
    got = lazy.fit_check(null="chi2")
    _close(ref.statistic, got.statistic)
    _close(ref.pvalue, got.pvalue)
    assert got.dof == ref.dof and got.null == "chi2"
    with pytest.raises(ValueError, match="bootstrap null needs the rows in memory"):
        lazy.fit_check(null="bootstrap")
