r"""``interval(method="structural")`` of the B-GTLS posterior: the structural model's quantiles.

The interval is the equal-tailed (or highest-density) marginal interval of the
:math:`\theta` draws of the structural errors-in-variables posterior
(:class:`~bingham_bayes.distributions._structural.StructuralEIV`: the true regressors
latent with a Gaussian exposure model and integrated out), built from the posterior's
own rows, noise (common or per row, error-free columns and the intercept's column of
ones as the posterior stores them) and prior (flat or its ``Normal``). Unlike the
thesis's kernel, which replaces the hidden regressors by their conditional expectation,
it carries their uncertainty, so it is a credible interval with frequentist coverage at
low reliability: line with an intercept, reliability 0.3, N = 50, flat prior, 1000 data
sets, coverage [slope, intercept] 0.954, 0.950 with a common ``Sigma`` and 0.953, 0.961
with per-point variances (``benchmarks/bench_structural_interval.py``; the
``BGTLSPosterior.interval`` docstring has the other cells).

What it needs from the posterior, and so where it applies: noisy regressors (else the
model is ordinary regression and ``"exact"`` is the exact interval); unit row weights
(no forgetting) and no conjugate prior matrix :math:`\Phi_p` (neither has a structural
counterpart); and the data's cross-products with a constant. A per-row posterior keeps
its rows. A common-noise posterior keeps only :math:`\Omega = -\tfrac12 D^T D` and a
square-root factor :math:`R` (:math:`R^T R = D^T D`; from :math:`\Omega` where it has
none), which hold the column sums only when an intercept's column of ones is among the
columns (``from_data(..., intercept=True)``); the structural
likelihood depends on the data only through these cross-products (the module notes of
:mod:`~bingham_bayes.distributions._structural`), so :math:`N` pseudo-rows
:math:`Q R` with :math:`Q^T Q = I` and the ones column mapped back onto the ones
(a Householder reflection) give it exactly. Dask-backed posteriors with per-row noise
never gather their rows and are not supported (with common noise they hold
:math:`\Omega` like any other).
"""

from __future__ import annotations

import warnings

import numpy as np

from .. import _validate
from . import _dask, _interface

__all__ = ["reason", "interval", "structural_data"]

#: Default number of draws (over 4 chains) of ``interval(method="structural")``.
DEFAULT_DRAWS = 4000
#: Chains, warm-up steps per chain and pilot importance sample of the sampler.
CHAINS, WARMUP, PILOT = 4, 200, 4000


def reason(post) -> str:
    """Why ``method="structural"`` does not apply to ``post`` ("" where it does)."""
    if _dask.is_dask_rows(post._rows):
        return (
            "a Dask-backed posterior with per-row noise never gathers its rows, which the "
            "structural model needs"
        )
    if post._gaussian:
        return (
            "no regressor is noisy: the structural model is ordinary regression there "
            "(use 'exact')"
        )
    if post._rows is None:
        if post._neff != float(post._n):
            return "the rows carry forgetting weights, which the structural model does not have"
        if getattr(post, "_phi", None) is not None:
            return (
                "a conjugate prior matrix (Phi_p) has no structural counterpart; use a Normal "
                "prior, or prepend the prior samples as rows"
            )
        if not post._intercept:
            return (
                "a common-Sigma posterior keeps D'D but not the column sums that the "
                "structural exposure model's mean needs; build it with "
                "from_data(..., intercept=True) (or with per-row noise)"
            )
        return ""
    w = post._rows[2]
    if np.any(w != 1.0):
        return "the rows carry forgetting weights, which the structural model does not have"
    return ""


def structural_data(post) -> tuple[np.ndarray, np.ndarray]:
    """Rows ``D`` and noise ``Sigma`` of the structural model of ``post`` (see the notes).

    Per-row noise that is the same in every row is returned as one common matrix (the
    same model, at :math:`O(k^3)` instead of :math:`O(N k^3)` per evaluation).
    """
    if post._rows is not None:
        D, S, _ = post._rows
        if np.all(S == S[0]):
            return D, S[0]
        return D, S
    if post._R is not None:
        R = np.asarray(post._R, dtype=float)
    else:  # built from Omega alone (a Dask array's one pass): a square root of D'D
        w, U = np.linalg.eigh(-(post._Omega + post._Omega.T))
        R = np.sqrt(np.maximum(w, 0.0))[:, None] * U.T
    n = R.shape[1]
    N = int(post._n)
    if N < n:
        raise ValueError(
            f"the posterior has {N} rows; the structural model needs more than {n} here"
        )
    j = n - 2  # the intercept's column of ones, inserted before the output
    X = np.vstack([R, np.zeros((N - R.shape[0], n))])
    a = X[:, j] / np.linalg.norm(X[:, j])
    b = np.full(N, 1.0 / np.sqrt(N))
    u = a - b
    nu = np.linalg.norm(u)
    if nu > 1e-12:
        u /= nu
        X = X - 2.0 * np.outer(u, u @ X)  # reflection a -> b: Q = I - 2 u u', orthogonal
    X[:, j] = 1.0  # equal to round-off; exactly constant for the model's test
    return X, post._Sigma


def interval(post, confidence, *, kind, size, rng):
    """Return the quantiles of ``size`` structural draws of ``theta`` (``_INTERVALS``)."""
    from . import _structural

    rng = _validate.as_rng(rng)
    D, Sigma = structural_data(post)
    model = _structural.StructuralEIV(D, Sigma, prior=post._prior)
    draws = DEFAULT_DRAWS if size is None else size
    per_chain = -(-draws // CHAINS)
    xs, _, _, rate, _ = model._chains(per_chain, CHAINS, WARMUP, PILOT, rng)
    if rate < 0.1:
        warnings.warn(
            f"structural interval: independence sampler acceptance rate {rate:.3f} < 0.1 "
            "(the posterior is far from the Student-t proposal); the interval is not to be "
            "trusted: use StructuralEIV(...).sample() and check arviz.ess",
            _structural.StructuralSamplerWarning,
            stacklevel=4,
        )
    m = model.n_theta
    return _interface.sample_interval(xs[..., :m].reshape(-1, m), confidence, kind)
