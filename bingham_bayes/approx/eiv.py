"""Errors-in-variables (EIV) corrected covariance of the B-(G)TLS MAP.

The default interval of the B-(G)TLS posteriors; the code lives beside them, in
``bingham_bayes.distributions._eiv``, and this module is its public name (the full
derivation and the measured coverage are this module's documentation).
"""

from __future__ import annotations

from ..distributions import _eiv
from ..distributions._eiv import (
    EIVFallbackWarning,
    EIVUnavailableError,
    eiv_covariance,
    eiv_normal,
    eiv_terms,
)

__doc__ = _eiv.__doc__

__all__ = [
    "EIVFallbackWarning",
    "EIVUnavailableError",
    "eiv_covariance",
    "eiv_normal",
    "eiv_terms",
]
