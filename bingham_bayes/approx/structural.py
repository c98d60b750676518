"""The structural errors-in-variables model: a full Bayesian reference for B-(G)TLS.

The ``"structural"`` interval method of ``BGTLSPosterior``; the code lives beside it,
in ``bingham_bayes.distributions._structural``, and this module is its public name (the
model, its priors and its sampler are this module's documentation).
"""

from __future__ import annotations

from ..distributions import _structural
from ..distributions._structural import (
    StructuralEIV,
    StructuralHyperprior,
    StructuralSamplerWarning,
    structural_posterior,
)

__doc__ = _structural.__doc__

__all__ = [
    "StructuralHyperprior",
    "StructuralEIV",
    "StructuralSamplerWarning",
    "structural_posterior",
]
