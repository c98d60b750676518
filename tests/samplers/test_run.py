"""Tests of samplers/run.py: chains, warm-up, thinning, progress, InferenceData layout."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sampler_targets import (
    NORMAL_COV,
    NORMAL_MEAN,
    assert_mc_close,
    banana_rows,
    normal_logdensity,
    normal_rows,
    skewed_rows,
)
from scipy import stats

import samplers
from samplers import independence, rejection, rwm

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)
    import arviz as az


def _std_normal(x):
    return -0.5 * float(x @ x)


def _groups(idata) -> set[str]:
    groups = idata.groups
    if callable(groups):  # InferenceData.groups()
        return set(groups())
    return {g.strip("/") for g in groups if g != "/"}  # DataTree.groups: paths


def _run(**kw):
    args = dict(kernel=rwm.kernel(), chains=2, draws=50, warmup=20, rng=0, progress=False)
    return samplers.run(_std_normal, np.zeros(2), **(args | kw))


def test_inference_data_layout():
    idata = samplers.run(
        normal_logdensity,
        np.zeros(2),
        kernel=rwm.kernel(),
        chains=3,
        draws=120,
        warmup=30,
        thin=2,
        rng=1,
        progress=False,
        var_names=["slope", "offset"],
    )
    if int(az.__version__.split(".")[0]) < 1:  # 1.x returns an xarray.DataTree
        assert isinstance(idata, az.InferenceData)
    assert _groups(idata) == {"posterior", "sample_stats"}
    assert list(idata.posterior.data_vars) == ["slope", "offset"]
    assert idata.posterior["slope"].dims == ("chain", "draw")
    assert idata.posterior["slope"].shape == (3, 120)
    ss = idata.sample_stats
    assert set(ss.data_vars) == {"lp", "accepted", "acceptance_rate"}
    assert ss["accepted"].dtype == bool and ss["accepted"].shape == (3, 120)
    assert ss["acceptance_rate"].dtype == np.float64
    assert 0.0 <= float(ss["acceptance_rate"].min()) <= float(ss["acceptance_rate"].max()) <= 1
    # lp is the log density at each stored draw.
    x = np.stack([idata.posterior["slope"].values, idata.posterior["offset"].values], axis=-1)
    lp = np.apply_along_axis(normal_logdensity, -1, x)
    np.testing.assert_allclose(ss["lp"].values, lp, rtol=1e-12)
    assert idata.attrs["kernel"] == "rwm"
    assert idata.attrs["warmup"] == 30 and idata.attrs["thin"] == 2
    # ArviZ diagnostics work on it directly.
    summary = az.summary(idata)
    assert list(summary.index) == ["slope", "offset"]


def test_vector_variable_name():
    idata = _run(var_names="theta")
    assert idata.posterior["theta"].shape == (2, 50, 2)
    assert idata.posterior["theta"].dims == ("chain", "draw", "theta_dim_0")


def test_default_names():
    assert list(_run().posterior.data_vars) == ["x0", "x1"]


@settings(max_examples=15, deadline=None)
@given(
    chains=st.integers(1, 3),
    draws=st.integers(1, 20),
    warmup=st.integers(0, 10),
    thin=st.integers(1, 3),
    m=st.integers(1, 3),
)
def test_shapes(chains, draws, warmup, thin, m):
    idata = samplers.run(
        _std_normal,
        np.zeros(m),
        kernel=rwm.kernel(),
        chains=chains,
        draws=draws,
        warmup=warmup,
        thin=thin,
        rng=0,
        progress=False,
        var_names="x",
    )
    assert idata.posterior["x"].shape == (chains, draws, m)
    assert idata.sample_stats["lp"].shape == (chains, draws)


def test_reproducible_and_seed_sensitive():
    a, b, c = _run(rng=7), _run(rng=7), _run(rng=8)
    np.testing.assert_array_equal(a.posterior["x0"].values, b.posterior["x0"].values)
    assert not np.array_equal(a.posterior["x0"].values, c.posterior["x0"].values)
    g = np.random.default_rng(7)
    d = _run(rng=g)
    np.testing.assert_array_equal(a.posterior["x0"].values, d.posterior["x0"].values)


def test_chains_are_different_from_one_start():
    x = _run(chains=3).posterior["x0"].values
    assert not np.array_equal(x[0], x[1]) and not np.array_equal(x[1], x[2])


def test_thinning_keeps_every_thin_th_step():
    # Same seed: the thinned run consumes randomness exactly as the unthinned one.
    full = _run(draws=90, thin=1)
    thinned = _run(draws=30, thin=3)
    np.testing.assert_array_equal(
        thinned.posterior["x1"].values, full.posterior["x1"].values[:, 2::3]
    )
    np.testing.assert_array_equal(
        thinned.sample_stats["accepted"].values, full.sample_stats["accepted"].values[:, 2::3]
    )


def test_warmup_is_discarded_and_per_chain_init():
    # With warmup = 0, the first draw is one step from the chain's start.
    starts = np.array([[100.0, 0.0], [-100.0, 0.0]])
    idata = samplers.run(
        _std_normal,
        starts,
        kernel=rwm.kernel(cov=1e-6 * np.eye(2)),
        chains=2,
        draws=3,
        warmup=0,
        rng=0,
        progress=False,
    )
    first = idata.posterior["x0"].values[:, 0]
    np.testing.assert_allclose(first, [100.0, -100.0], atol=0.01)


def test_rhat_and_ess_from_arviz():
    # Four well-mixed chains on a 2-D normal: R-hat below the 1.01 threshold of
    # Vehtari et al. (2021); bulk ESS a sizeable fraction of the 8000 draws.
    k = independence.kernel(NORMAL_MEAN, 1.5 * NORMAL_COV, df=6)
    idata = samplers.run(
        normal_logdensity, np.zeros(2), kernel=k, draws=2000, warmup=100, rng=3, progress=False
    )
    rhat = az.rhat(idata)
    ess = az.ess(idata, method="bulk")
    for name in ("x0", "x1"):
        assert float(rhat[name]) < 1.01
        assert float(ess[name]) > 2000


def test_rhat_flags_chains_stuck_apart():
    # A bimodal target with modes at +-8 and a tiny frozen proposal: chains started in
    # different modes never cross, and R-hat must say so.
    def bimodal(x):
        return float(np.logaddexp(-0.5 * (x[0] - 8) ** 2, -0.5 * (x[0] + 8) ** 2))

    idata = samplers.run(
        bimodal,
        np.array([[8.0], [-8.0], [8.0], [-8.0]]),
        kernel=rwm.kernel(cov=np.eye(1)),
        draws=500,
        warmup=0,
        rng=4,
        progress=False,
    )
    assert float(az.rhat(idata)["x0"]) > 1.5


def test_progress_bar_switches(capsys):
    _run(progress=False)
    assert capsys.readouterr().err == ""
    _run(progress=None)  # stderr is captured, hence not a terminal: no bar
    assert capsys.readouterr().err == ""
    _run(progress=True)
    err = capsys.readouterr().err
    assert "samplers.run (rwm)" in err and "140/140" in err


@pytest.mark.parametrize(
    ("kwargs", "exc", "match"),
    [
        ({"chains": 0}, ValueError, "`chains` must be >= 1; got 0"),
        ({"chains": 2.0}, TypeError, "`chains` must be an integer"),
        ({"draws": 0}, ValueError, "`draws` must be >= 1; got 0"),
        ({"draws": -5}, ValueError, "`draws` must be >= 1; got -5"),
        ({"warmup": -1}, ValueError, "`warmup` must be >= 0; got -1"),
        ({"thin": 0}, ValueError, "`thin` must be >= 1; got 0"),
        ({"thin": True}, TypeError, "`thin` must be an integer"),
        ({"kernel": rwm}, TypeError, "`kernel` must be a samplers.base.Kernel"),
        ({"var_names": ["a"]}, ValueError, "`var_names` must have m = 2 names; got 1"),
        ({"var_names": ["a", "a"]}, ValueError, "`var_names` must be distinct"),
        ({"var_names": ["a", 1]}, TypeError, "`var_names` must contain non-empty strings"),
        ({"var_names": 3}, TypeError, "`var_names` must be a string or a sequence"),
        ({"progress": "yes"}, TypeError, "`progress` must be a bool or None"),
        ({"rng": "seed"}, TypeError, "`rng` must be None, a non-negative int seed"),
        ({"rng": -1}, TypeError, "`rng` must be None, a non-negative int seed"),
    ],
)
def test_bad_options(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        _run(**kwargs)


@pytest.mark.parametrize(
    ("init", "match"),
    [
        (np.array([0.0, np.nan]), r"`init` must be finite; entry \(1,\) is nan"),
        (np.array([np.inf, 0.0]), r"`init` must be finite; entry \(0,\) is inf"),
        (np.zeros((3, 2)), r"`init` must have shape \(m,\) or \(chains, m\) = \(2, m\)"),
        (np.float64(0.0), r"`init` must have shape \(m,\) or \(chains, m\)"),
        (np.zeros(0), r"`init` must have shape \(m,\) or \(chains, m\)"),
        ("ab", "`init` must be a real numeric array"),
    ],
)
def test_bad_init(init, match):
    with pytest.raises(ValueError, match=match):
        samplers.run(_std_normal, init, kernel=rwm.kernel(), chains=2, progress=False)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_logdensity_not_finite_at_init(bad):
    def logp(x):
        return bad if x[0] > 0 else 0.0

    with pytest.raises(ValueError, match=r"chain 1: cannot start .*`logdensity` must be finite"):
        samplers.run(logp, np.array([[-1.0], [1.0]]), kernel=rwm.kernel(), chains=2, progress=False)


def test_logdensity_not_callable():
    with pytest.raises(TypeError, match="`logdensity` must be callable; got ndarray"):
        samplers.run(np.zeros(2), np.zeros(2), kernel=rwm.kernel(), progress=False)


def test_public_names():
    import inspect

    import samplers.run  # noqa: F401  (the submodule must not shadow the function)

    assert set(samplers.__all__) >= {"run", "rwm", "independence", "rejection"}
    assert inspect.isfunction(samplers.run)
    for module in (samplers.rwm, samplers.independence, samplers.rejection):
        assert callable(module.init) and callable(module.step) and callable(module.kernel)


def test_does_not_import_bingham_bayes():
    import subprocess
    import sys

    code = "import sys, samplers; samplers.run; print('bingham_bayes' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


# --- vectorised chains ---------------------------------------------------------------


def _halfnormal_rows(x):
    return np.where(x[..., 0] > 0, -0.5 * x[..., 0] * x[..., 0], -np.inf)


def _rejection_kernel():
    return rejection.kernel(
        proposal_sample=lambda g, n: g.standard_normal((n, 1)),
        proposal_logpdf=lambda x: -0.5 * x[:, 0] * x[:, 0],
        log_bound=0.0,
    )


# (kernel, target, starts): every kernel, the random walk adapting through several
# refreshes during warm-up; targets written so that a point's value is bitwise the same
# alone or in a batch (sampler_targets.py).
BITWISE_CASES = {
    "rwm": (lambda: rwm.kernel(adapt_start=20, adapt_every=7), normal_rows, 2),
    "rwm-cov": (lambda: rwm.kernel(cov=np.diag([0.5, 2.0]), adapt_start=30), banana_rows, 2),
    "independence-normal": (
        lambda: independence.kernel(NORMAL_MEAN, 1.5 * NORMAL_COV),
        normal_rows,
        2,
    ),
    "independence-t": (lambda: independence.kernel([0.5], [[1.0]], df=3), skewed_rows, 1),
    "rejection": (_rejection_kernel, _halfnormal_rows, 1),
}


@pytest.mark.parametrize("case", list(BITWISE_CASES))
@pytest.mark.parametrize("chains", [1, 3, 40])
def test_vectorized_and_per_chain_runs_are_bitwise_identical(case, chains):
    # 40 chains: blocks large enough to be transformed per step, not whole (base.py).
    make, target, m = BITWISE_CASES[case]
    starts = 0.5 + 0.25 * (np.arange(chains * m) % 7).reshape(chains, m)
    kw = dict(chains=chains, draws=150, warmup=300, thin=2, rng=42, progress=False)
    per_chain = samplers.run(target, starts, kernel=make(), **kw)
    together = samplers.run(target, starts, kernel=make(), vectorized=True, **kw)
    for group in ("posterior", "sample_stats"):
        a, b = getattr(per_chain, group), getattr(together, group)
        assert list(a.data_vars) == list(b.data_vars)
        for name in a.data_vars:
            assert a[name].dtype == b[name].dtype
            np.testing.assert_array_equal(a[name].values, b[name].values, strict=True)
    # The chains moved, and differ from one another.
    x = per_chain.posterior["x0"].values
    assert np.unique(x).size > 50 * chains
    if chains > 1:
        assert not np.array_equal(x[0], x[1])


def test_a_chain_does_not_depend_on_the_chains_beside_it():
    kw = dict(draws=100, warmup=200, rng=7, progress=False, vectorized=True)
    small = samplers.run(normal_rows, np.zeros(2), kernel=rwm.kernel(), chains=2, **kw)
    large = samplers.run(normal_rows, np.zeros(2), kernel=rwm.kernel(), chains=9, **kw)
    np.testing.assert_array_equal(small.posterior["x1"].values, large.posterior["x1"].values[:2])


def test_vectorized_calls_the_log_density_once_per_step():
    shapes = []

    def logp(x):
        shapes.append(x.shape)
        return normal_rows(x)

    samplers.run(
        logp,
        np.zeros(2),
        kernel=rwm.kernel(),
        chains=37,
        draws=20,
        warmup=10,
        thin=3,
        rng=0,
        progress=False,
        vectorized=True,
    )
    # one call on a batch of one point checks the form first
    assert shapes == [(1, 2)] + [(37, 2)] * (1 + 10 + 20 * 3)


def test_hundreds_of_vectorized_chains_sample_the_target():
    # 400 adaptive random-walk chains: moments of the correlated normal within 5 MCSE.
    idata = samplers.run(
        normal_rows,
        NORMAL_MEAN + np.random.default_rng(1).standard_normal((400, 2)) * [1.0, 3.0],
        kernel=rwm.kernel(),
        chains=400,
        draws=300,
        warmup=700,
        rng=2,
        progress=False,
        vectorized=True,
    )
    x0, x1 = idata.posterior["x0"].values, idata.posterior["x1"].values
    d0, d1 = x0 - NORMAL_MEAN[0], x1 - NORMAL_MEAN[1]
    assert_mc_close(x0, NORMAL_MEAN[0])
    assert_mc_close(x1, NORMAL_MEAN[1])
    assert_mc_close(d0 * d0, NORMAL_COV[0, 0])
    assert_mc_close(d1 * d1, NORMAL_COV[1, 1])
    assert_mc_close(d0 * d1, NORMAL_COV[0, 1])


def test_hundreds_of_vectorized_rejection_chains_are_exact():
    # 300 chains x 50 exact half-normal draws: a KS test at ALPHA, and the number of
    # proposals per draw geometric with p = 1/2 (mean 2 within 5 SE).
    idata = samplers.run(
        _halfnormal_rows,
        np.ones(1),
        kernel=_rejection_kernel(),
        chains=300,
        draws=50,
        warmup=0,
        rng=3,
        progress=False,
        vectorized=True,
    )
    x = idata.posterior["x0"].values.ravel()
    assert stats.kstest(x, stats.halfnorm.cdf).pvalue > 1e-3
    n = idata.sample_stats["n_proposals"].values.ravel()
    assert abs(n.mean() - 2.0) <= 5 * math.sqrt(2.0 / n.size)


def test_vectorized_bad_log_density():
    with pytest.raises(ValueError, match=r"returned shape \(\), not \(1,\)"):
        samplers.run(
            lambda x: -0.5 * float(np.sum(x * x)),  # a scalar: not vectorised
            np.zeros(2),
            kernel=rwm.kernel(),
            progress=False,
            vectorized=True,
        )

    def logp(x):
        return np.where(x[:, 0] < 2.5, 0.0, np.nan)

    starts = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [4.0, 0.0]])
    with pytest.raises(ValueError, match=r"chain 2: cannot start at `init` = \[3. 0.\]: .*got nan"):
        samplers.run(logp, starts, kernel=rwm.kernel(), progress=False, vectorized=True)
    with pytest.raises(TypeError, match="`vectorized` must be a bool; got str"):
        samplers.run(normal_rows, np.zeros(2), kernel=rwm.kernel(), vectorized="yes")


def test_vectorized_progress_bar(capsys):
    samplers.run(
        normal_rows,
        np.zeros(2),
        kernel=rwm.kernel(),
        chains=300,
        draws=30,
        warmup=10,
        rng=0,
        progress=True,
        vectorized=True,
    )
    err = capsys.readouterr().err
    assert "samplers.run (rwm)" in err and "12000/12000" in err


def test_import_loads_no_heavy_modules():
    import subprocess
    import sys

    code = (
        "import sys, samplers; samplers.run; samplers.rwm.kernel(); "
        "print(sorted(m for m in ('arviz', 'torch', 'matplotlib', 'tqdm', 'scipy') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# ---------------------------------------------------------------------- mix-ups named
def _per_point(x):
    return -0.5 * x @ x


def _batched(x):
    return -0.5 * np.sum(x * x, axis=1)


def _first_two_squared(x):  # per point; on a (4, 4) batch it reads rows 0 and 1
    return -0.5 * (x[0] ** 2 + x[1] ** 2)


@pytest.mark.parametrize(
    ("logp", "m", "vectorized", "hint"),
    [
        (_per_point, 2, True, "pass vectorized=False"),  # was numpy's matmul message
        (_first_two_squared, 4, True, "pass vectorized=False"),  # was accepted: wrong draws
        (_batched, 2, False, "pass vectorized=True"),  # was numpy's AxisError
    ],
)
def test_a_per_point_or_batched_mix_up_is_named(logp, m, vectorized, hint):
    with pytest.raises(ValueError, match=f"with vectorized={vectorized} .*{hint}"):
        samplers.run(
            logp, np.zeros(m), kernel=rwm.kernel(), chains=4, draws=5, warmup=5,
            progress=False, vectorized=vectorized,
        )  # fmt: skip


@pytest.mark.parametrize("names", [["chain", "draw"], ["a", "draw"], "chain"])
def test_reserved_var_names_are_refused(names):
    m = 1 if isinstance(names, str) else len(names)
    with pytest.raises(ValueError, match="`var_names` must not"):  # the draws were lost
        samplers.run(
            _per_point, np.zeros(m), kernel=rwm.kernel(), draws=5, warmup=5,
            progress=False, var_names=names,
        )  # fmt: skip


def test_a_legacy_random_state_is_refused_by_name():
    legacy = np.random.RandomState(0)
    for rng in (legacy, np.random.Generator(legacy._bit_generator)):
        with pytest.raises(TypeError, match="`rng`"):  # was numpy's "does not implement spawning"
            samplers.run(
                _per_point, np.zeros(1), kernel=rwm.kernel(), draws=5, warmup=5,
                progress=False, rng=rng,
            )  # fmt: skip
