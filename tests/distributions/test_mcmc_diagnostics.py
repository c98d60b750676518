"""Convergence diagnostics of the package's MCMC (``interval(method="mcmc")``, ``compare``).

Every MCMC output carries ArviZ's R-hat and bulk / tail ESS in its attributes and warns
with ``MCMCConvergenceWarning`` when they fail (R-hat > 1.01 or ESS < 100 per chain).
"""

import warnings

import arviz as az
import numpy as np
import pytest

from bingham_bayes import MCMCConvergenceWarning, Normal, NormalPriorTLSPosterior, simulate_eiv
from bingham_bayes.distributions import _interface


def _post(N, seed=0):
    D = simulate_eiv([1.5], N, Sigma=0.25 * np.eye(2), rng=seed)
    return NormalPriorTLSPosterior.from_data(D, 0.25, prior=Normal([0.0], [[100.0]]))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_unconverged_mcmc_interval_warns_naming_the_parameter(seed):
    # N = 3: the interval depended on the seed ([-13.8, 25.0], [-13.7, 9.7], [-15.9, 12.9]
    # against the quadrature's [-16.9, 18.1]) with no diagnostic; R-hat is 1.2 - 1.7
    post = _post(3)
    with pytest.warns(MCMCConvergenceWarning) as rec:
        post.interval(0.95, method="mcmc", rng=seed)
    msg = str(rec[0].message)
    assert "`theta0`: R-hat" in msg and "R-hat <= 1.01" in msg and "400 over 4 chains" in msg
    assert "method='quadrature'" in msg and "prior" in msg
    assert rec[0].filename == __file__  # points at the caller of interval()


def test_converged_mcmc_carries_its_diagnostics_and_is_silent():
    post = _post(200)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MCMCConvergenceWarning)
        idata = _interface.run_mcmc(
            post.log_kernel, post.laplace(), draws=8000, rng=0, var_names=["theta0"]
        )
    # the attributes are ArviZ's own values
    assert idata.attrs["rhat_max"] == float(az.rhat(idata)["theta0"])
    assert idata.attrs["ess_bulk_min"] == float(az.ess(idata, method="bulk")["theta0"])
    assert idata.attrs["ess_tail_min"] == float(az.ess(idata, method="tail")["theta0"])
    assert idata.attrs["rhat_max"] <= _interface.RHAT_MAX


def test_diagnostics_flag_chains_that_disagree_and_constant_chains():
    rng = np.random.default_rng(0)
    draws = rng.normal(size=(4, 500))
    good = rng.normal(size=(4, 500))
    draws[0] += 3.0  # one chain elsewhere
    idata = az.from_dict(posterior={"a": draws, "b": good})
    with pytest.warns(MCMCConvergenceWarning, match=r"`a`: R-hat") as rec:
        out = _interface.mcmc_diagnostics(idata)
    assert "`b`" not in str(rec[0].message)
    assert out["rhat"]["a"] > 1.01 and out["rhat"]["b"] < 1.01
    constant = az.from_dict(posterior={"c": np.ones((4, 500))})
    with pytest.warns(MCMCConvergenceWarning, match=r"`c`: R-hat nan"):
        _interface.mcmc_diagnostics(constant)


def test_compare_warns_at_its_caller():
    from bingham_bayes import compare

    with pytest.warns(MCMCConvergenceWarning) as rec:
        compare(_post(3), methods=("mcmc",), rng=0, progress=False)
    assert rec[0].filename == __file__
