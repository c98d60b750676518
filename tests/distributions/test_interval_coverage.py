"""Frequentist coverage of the 95% intervals where the posterior is calibrated.

Data from the isotropic errors-in-variables model of ``approx.sbc.EIVModel`` at high
signal-to-noise (tau^2 / sigma^2 = 10, N = 200), for which the B-TLS likelihood is exact
and the posterior concentrates. 18,000 data sets per check: the binomial standard error
of a 0.95 coverage is 0.0016, so a window of 5 SE (false-failure rate 6e-7 per check) is
+-0.0081 and a systematic miscalibration of one point (0.94 or 0.96) fails it with
probability 0.88. The data sets are simulated in one vectorised call; each check costs
the 18,000 posteriors (B-TLS 0.3 ms each, B-GTLS 0.8 ms, normal prior 5 ms here).

* The exact posterior quantiles (``method="quadrature"``, B-TLS) cover at the nominal
  rate: window centred on 0.95 (measured 0.9501; the normal-prior posterior's, 0.9486,
  is left out of the suite: 18,000 quadratures cost two minutes).
* The default interval (``"eiv"``, the errors-in-variables sandwich with its
  small-sample correction) is conservative here: it adds the uncertainty of the hidden
  true regressors, which this model's inflated noise variance already carries, and
  without a Normal prior its Student-t tails widen it a little more (about 165 degrees
  of freedom here). Measured on seeds independent of the test's (1001-1005, 90,000 data
  sets, SE 0.0006): B-TLS and flat B-GTLS 0.9644 (the same intervals, to 1e-14: B-GTLS
  with ``Sigma = s^2 I`` is B-TLS); normal prior N(5, 100) 0.9612 (18,000 data sets,
  before the small-sample correction, which a Normal prior does not get). The test
  states these levels (``CONSERVATIVE``) and centres its windows on them, so that a
  change of the default by a point either way is seen (and the docstrings quoting it
  are updated with it). The settings where the intervals are not calibrated are
  measured by ``benchmarks/bench_interval_coverage.py`` and quoted in the docstrings.
"""

import numpy as np
import pytest

from bingham_bayes import BGTLSPosterior, BTLSPosterior, Normal, NormalPriorTLSPosterior
from bingham_bayes.approx.sbc import EIVModel

THETA = 1.8
REPS = 18_000
NOISE_VAR, SIGNAL_VAR, N_ROWS = 0.1, 1.0, 200
#: the default (``"eiv"``) interval's measured coverage in this setting (module docstring)
CONSERVATIVE = {"btls": 0.964, "normal-prior": 0.961, "bgtls-flat": 0.964}

MAKERS = {
    "btls": lambda D, s2: BTLSPosterior.from_data(D, s2),
    "normal-prior": lambda D, s2: NormalPriorTLSPosterior.from_data(
        D, s2, prior=Normal([5.0], [[100.0]])
    ),
    "bgtls-flat": lambda D, s2: BGTLSPosterior.from_data(D, s2 * np.eye(2)),
}


def _datasets(reps, seed):
    """``reps`` data sets of ``EIVModel(noise_var, signal_var, n_rows)`` at ``THETA``.

    Vectorised: the model's rows are N(0, (sigma^2 + tau^2) I - tau^2 v v'), v = t / |t|,
    t = [theta; -1] (``approx.sbc``'s module docstring; checked against
    ``EIVModel.simulate`` below).
    """
    t = np.array([THETA, -1.0])
    v = t / np.linalg.norm(t)
    cov = (NOISE_VAR + SIGNAL_VAR) * np.eye(2) - SIGNAL_VAR * np.outer(v, v)
    z = np.random.default_rng(seed).standard_normal((reps, N_ROWS, 2))
    return z @ np.linalg.cholesky(cov).T


def _coverage(make, seed, method=None):
    model = EIVModel(noise_var=NOISE_VAR, signal_var=SIGNAL_VAR, n_rows=N_ROWS)
    s2 = model.likelihood_noise_var
    hits = 0
    for D in _datasets(REPS, seed):
        lo, hi = make(D, s2).interval(0.95, method=method)
        hits += bool(lo[0] <= THETA <= hi[0])
    return hits / REPS


def test_vectorised_data_follow_the_model():
    """The vectorised simulation has the rows' distribution of ``EIVModel.simulate``."""
    model = EIVModel(noise_var=NOISE_VAR, signal_var=SIGNAL_VAR, n_rows=N_ROWS)
    rng = np.random.default_rng(3)
    ref = np.concatenate([model.simulate([THETA], rng=rng)[:N_ROWS] for _ in range(50)])
    ours = _datasets(50, 4).reshape(-1, 2)
    # second moments of the rows (10,000 rows each): within 5 SE of each other
    for a, b in ((0, 0), (0, 1), (1, 1)):
        pa, pb = ref[:, a] * ref[:, b], ours[:, a] * ours[:, b]
        se = np.sqrt(pa.var() / pa.size + pb.var() / pb.size)
        assert abs(pa.mean() - pb.mean()) < 5 * se, (a, b)
    assert abs(ours.mean(0)).max() < 5 * ours.std(0).max() / np.sqrt(ours.shape[0])


def _window(centre):
    return 5 * np.sqrt(centre * (1 - centre) / REPS)


@pytest.mark.slow
def test_exact_interval_covers_at_nominal_rate():
    c = _coverage(MAKERS["btls"], seed=77, method="quadrature")
    assert abs(c - 0.95) < _window(0.95), f"exact B-TLS interval covers {c:.4f}, not 0.95"


@pytest.mark.slow
@pytest.mark.parametrize("name", list(MAKERS))
def test_default_interval_is_conservative_by_the_stated_amount(name):
    c = _coverage(MAKERS[name], seed=78)
    level = CONSERVATIVE[name]
    assert abs(c - level) < _window(level), (
        f"{name}: default interval covers {c:.4f}; the module docstring states "
        f"{level} (conservative by {level - 0.95:.3f})"
    )
