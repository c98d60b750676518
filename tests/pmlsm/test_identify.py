"""Tests of bingham_bayes.pmlsm.identify: the whole-record runner, its result and the plots."""

from __future__ import annotations

import numpy as np
import pytest

from bingham_bayes.distributions.bgtls import BGTLSPosterior
from bingham_bayes.distributions.normal import Normal
from bingham_bayes.pmlsm import (
    TABLE_7_1_NOISE_COV,
    TABLE_7_1_T_S,
    PMLSMParams,
    PMSMParams,
    prgs,
    simulate,
    synthesize,
    synthesized_covariance,
)
from bingham_bayes.pmlsm import sandwich as sw
from bingham_bayes.pmlsm.identify import (
    IdentificationResult,
    identify,
    summarize,
    table_7_1_prior,
)

PARAMS = PMLSMParams.table_7_1()
THETA = PARAMS.theta
EQ_727 = np.diag([0.3162, 0.3162, 0.1802, 0.1802, 8.4853e-6])
EQ_727[0, 1] = EQ_727[1, 0] = 0.37


def _record(n: int, scale: float, seed: int, *, amplitude: float = 1.0):
    rng = np.random.default_rng(seed)
    u = amplitude * prgs(n, T_s=TABLE_7_1_T_S, T_u=17.24e-3, rng=rng)
    return simulate(PARAMS, u, T_s=TABLE_7_1_T_S, noise_cov=scale * TABLE_7_1_NOISE_COV, rng=rng)


@pytest.fixture(scope="module")
def rec():
    return _record(3001, 0.1, 11)


def test_result_holds_online_joint_and_laplace(rec):
    res = identify(rec, record_every=500)
    assert isinstance(res, IdentificationResult)
    est = res.estimator
    np.testing.assert_array_equal(res.posterior.mean, est.posterior.mean)
    np.testing.assert_array_equal(res.joint.mean, est.joint_posterior.mean)
    assert res.joint_error is None
    np.testing.assert_array_equal(res.laplace.mean, est.laplace_posterior.mean)
    assert res.trajectory.index[-1] == len(rec)
    np.testing.assert_allclose(res.trajectory.mean[-1], res.posterior.mean, rtol=1e-12)
    s = res.summary()
    assert set(s) == {"L_d", "L_q", "R", "Psi_PM"}
    assert {"map", "sd", "interval95", "joint_map", "joint_sd", "joint_interval95"} <= set(s["R"])
    assert summarize(res.posterior) == {k: {a: v[a] for a in ("map", "sd", "interval95")}
                                        for k, v in s.items()}  # fmt: skip
    no_joint = identify(rec, record_every=0, joint=False)
    assert no_joint.joint is None and no_joint.joint_error is None
    np.testing.assert_array_equal(no_joint.posterior.mean, res.posterior.mean)


@pytest.mark.parametrize("seed", [0, 1])
def test_short_records_give_both_posteriors(seed):
    """3,000-sample records (the first 70% identify): formerly refused, now both formed."""
    r = _record(3000, 1.0, seed).slice(0, 2100)
    res = identify(r, record_every=50)
    assert res.joint is not None and res.joint_error is None
    for post in (res.posterior, res.joint):
        assert np.all(np.isfinite(post.mean)) and np.all(post.std > 0)


def test_joint_failure_is_reported_not_raised(rec, monkeypatch):
    def fail(la, prior):
        raise ValueError("the fused precision is not positive definite yet")

    monkeypatch.setattr(sw, "joint_posterior", fail)
    res = identify(rec, record_every=0)
    assert res.joint is None
    assert res.joint_error.startswith("the joint posterior could not be formed after 3000 rows")
    assert "not positive definite" in res.joint_error
    assert np.all(np.isfinite(res.posterior.mean))


def test_too_little_excitation_is_explained():
    """Tiny voltages: the debiased covariances are not covariances; say why and what to do."""
    p = PARAMS
    u = 0.01 * prgs(5, T_s=TABLE_7_1_T_S, T_u=17.24e-3, rng=0)
    r = simulate(p, u, T_s=TABLE_7_1_T_S, noise_cov=TABLE_7_1_NOISE_COV, rng=10)
    with pytest.raises(ValueError) as info:
        identify(r)
    msg = str(info.value)
    assert msg.startswith("the excitation is too low for the noise")
    for part in ("comes out negative", "larger input voltages", "longer record", "`noise_cov`"):
        assert part in msg
    assert "`Sigma`" not in msg


def test_noise_free_recovery_within_discretisation_error():
    r = _record(10001, 0.0, 5)
    model_noise = 1e-6 * TABLE_7_1_NOISE_COV  # a non-singular Sigma for the B-GTLS model
    for form, lo in (("midpoint", None), ("euler", 0.005)):
        # a noise-free record contradicts any noise model: the checks say so, allowed here
        res = identify(r, noise_cov=model_noise, form=form, record_every=0, prior=None,
                       theta0=1.5 * THETA, allow_inconsistent=True)  # fmt: skip
        assert "channel_noise" in [c.name for c in res.checks if c.severity == "error"]
        # the discretisation error of the form: batch GTLS on the noise-free rows
        D1, D2 = synthesize(r, form=form)
        sc = synthesized_covariance(model_noise, r, form=form)
        g2 = BGTLSPosterior.from_data(D2, sc.Sigma_2).map()
        g1 = BGTLSPosterior.from_data(D1, sc.Sigma_1).map()
        disc = np.abs(np.r_[g1, g2] / np.r_[THETA[:3], THETA] - 1).max()
        rel = np.abs(res.posterior.mean / THETA - 1)
        assert np.all(rel < 2 * disc + 1e-5)
        if lo is None:
            assert disc < 1e-3  # measured: about 2e-4
        else:
            assert disc > lo  # the thesis's form: about 2% on the inductances


def test_identify_array_with_nonfinite_skips(rec):
    arr = rec.signals().copy()
    arr[10, 3] = np.nan
    res = identify(arr, T_s=rec.T_s, pole_pitch=rec.pole_pitch, noise_cov=rec.noise_cov,
                   record_every=500)  # fmt: skip
    assert res.n_skipped == 1
    assert res.trajectory.index[-1] == len(rec)
    assert np.all(np.isfinite(res.posterior.mean))
    arr[5, 0] = np.nan
    with pytest.raises(ValueError, match="sample 5, channel 'i_d'"):
        identify(arr, T_s=rec.T_s, pole_pitch=rec.pole_pitch, noise_cov=rec.noise_cov,
                 nonfinite="raise")  # fmt: skip


def test_bad_input_refused_before_work(rec):
    with pytest.raises(ValueError, match="`noise_cov` must be positive semi-definite"):
        identify(rec, noise_cov=EQ_727)
    with pytest.raises(ValueError, match="`noise_cov` is required"):
        identify(rec.signals(), T_s=rec.T_s, pole_pitch=30.0)
    with pytest.raises(ValueError, match="`T_s` must be a finite positive number"):
        identify(rec.signals(), T_s=-1.0, pole_pitch=30.0, noise_cov=rec.noise_cov)
    with pytest.raises(ValueError, match="`record_every`"):
        identify(rec, record_every=2.5)
    with pytest.raises(ValueError, match="`chunk`"):
        identify(rec, chunk=0)
    with pytest.raises(ValueError, match="`prior` must be a Normal"):
        identify(rec, prior="flat")


def test_rotary_pmsm_noise_free_recovery():
    """The same estimator serves a rotary PMSM (position in rad, pole pitch pi / p_p)."""
    p = PMSMParams(L_d=2e-3, L_q=3e-3, R=0.5, Psi_PM=0.05, J=2e-5, p_p=4, B=1e-3)
    rng = np.random.default_rng(8)
    u = prgs(6001, T_s=1e-4, T_u=20e-3, rng=rng)
    r = simulate(p, u, T_s=1e-4, noise_cov=None)
    model = np.diag([1e-6, 1e-6, 1e-8, 1e-8, 1e-10])
    prior = Normal(1.3 * p.theta, np.diag((0.3 * p.theta) ** 2))
    res = identify(r, noise_cov=model, prior=prior, record_every=0,
                   allow_inconsistent=True)  # noise-free: the checks say so
    assert r.position_unit == "rad" and r.pole_pitch == pytest.approx(np.pi / 4)
    np.testing.assert_allclose(res.posterior.mean, p.theta, rtol=1e-3)  # measured: 5e-5


def test_table_7_1_prior():
    p = table_7_1_prior()
    np.testing.assert_allclose(p.mean, 1.5 * THETA)
    np.testing.assert_allclose(p.cov, np.diag([1e-8, 1e-8, 1e-2, 1e-4]))


def test_plots_draw_every_panel(rec):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bingham_bayes.pmlsm import plot_surrogates, plot_trajectory

    res = identify(rec, record_every=100)
    for fig in (plot_trajectory(res, truth=THETA), plot_surrogates(res, truth=THETA)):
        axes = fig.get_axes()
        assert len(axes) == 4
        assert all(len(ax.get_lines()) >= 3 for ax in axes)
        plt.close(fig)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_results_do_not_depend_on_recording_or_chunks(rec, backend):
    """The command line records no trajectory without plots and streams in one call
    without a progress bar: the posteriors, checks and intervals must be the same floats."""
    ref = identify(rec, record_every=50, chunk=700, backend=backend)
    for kw in ({"record_every": 0, "chunk": len(rec)}, {"record_every": 0, "chunk": 997}):
        res = identify(rec, backend=backend, **kw)
        for name in ("posterior", "joint", "laplace"):
            a, b = getattr(ref, name), getattr(res, name)
            assert np.array_equal(a.mean, b.mean) and np.array_equal(a.cov, b.cov), name
        assert [c.to_json() for c in res.checks] == [c.to_json() for c in ref.checks]
        for x, y in zip(res.intervals(0.95), ref.intervals(0.95), strict=True):
            assert np.array_equal(x, y)
        assert res.trajectory.index.tolist() == [len(rec)]
