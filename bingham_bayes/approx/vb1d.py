"""Closed-form Gaussian variational Bayes for the 1-D normal-prior TLS posterior.

The ``vb()`` method of ``NormalPriorTLSPosterior``; the code lives beside it, in
``bingham_bayes.distributions._vb1d``, and this module is its public name (the full
derivation is this module's documentation).
"""

from __future__ import annotations

from ..distributions import _vb1d
from ..distributions._vb1d import (
    VBConvergenceWarning,
    elbo_1d,
    elbo_1d_grad,
    elbo_1d_torch,
    fit_vb_1d,
    gaussian_rational_expectations,
    log_posterior_1d,
)

__doc__ = _vb1d.__doc__

__all__ = [
    "VBConvergenceWarning",
    "gaussian_rational_expectations",
    "log_posterior_1d",
    "elbo_1d",
    "elbo_1d_grad",
    "elbo_1d_torch",
    "fit_vb_1d",
]
