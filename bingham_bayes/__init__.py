"""bingham-bayes: Bayesian identification of errors-in-variables models.

Public objects are re-exported here; see the README for the architecture and
:mod:`bingham_bayes.distributions` for the interface every distribution shares.
"""

import sys as _sys

# first: a Ctrl-C while the command starts up gives one line, not a traceback (_startup)
from . import _startup, tls  # noqa: F401
from ._version import __version__
from .approx.compare import Comparison, MethodResult, compare
from .approx.eiv import (
    EIVFallbackWarning,
    EIVUnavailableError,
    eiv_covariance,
    eiv_normal,
    eiv_terms,
)
from .approx.ground_truth import GroundTruth, KLResult, ground_truth, kl
from .approx.sbc import Approximation, EIVModel, coverage, sbc
from .approx.structural import (
    StructuralEIV,
    StructuralHyperprior,
    StructuralSamplerWarning,
    structural_posterior,
)
from .approx.vb1d import VBConvergenceWarning
from .distributions._fit_check import FitCheck, NoiseModelWarning
from .distributions._interface import MCMCConvergenceWarning
from .distributions.bgtls import BGTLSPosterior, conjugate_prior
from .distributions.bingham import Bingham, BinghamFitWarning
from .distributions.btls import BTLSPosterior
from .distributions.inverse_gamma import InverseGamma
from .distributions.noise_scale import UnknownScalePosterior
from .distributions.normal import Normal, fuse
from .distributions.normal_prior_tls import NormalPriorTLSPosterior
from .simulate import simulate_eiv
from .special import faddeeva

# ``bingham_bayes.tls`` is the module, callable as the TLS solver (see tls.py)
from .tls import (
    NegligibleVarianceWarning,
    NonUniqueSolutionWarning,
    NoSolutionError,
    corrected_data,
    gtls,
    ls,
    nearest_pd,
)

# ``bingham_bayes.faddeeva`` is the public name of ``bingham_bayes.special.faddeeva``.
_sys.modules[__name__ + ".faddeeva"] = faddeeva

__all__ = [
    "__version__",
    "Bingham",
    "BinghamFitWarning",
    "Normal",
    "fuse",
    "BGTLSPosterior",
    "conjugate_prior",
    "simulate_eiv",
    "BTLSPosterior",
    "NormalPriorTLSPosterior",
    "FitCheck",
    "NoiseModelWarning",
    "InverseGamma",
    "UnknownScalePosterior",
    "VBConvergenceWarning",
    "GroundTruth",
    "KLResult",
    "ground_truth",
    "kl",
    "compare",
    "Comparison",
    "MethodResult",
    "sbc",
    "coverage",
    "EIVModel",
    "Approximation",
    "eiv_covariance",
    "eiv_normal",
    "eiv_terms",
    "EIVUnavailableError",
    "EIVFallbackWarning",
    "StructuralEIV",
    "StructuralHyperprior",
    "StructuralSamplerWarning",
    "MCMCConvergenceWarning",
    "structural_posterior",
    "faddeeva",
    "tls",
    "ls",
    "gtls",
    "corrected_data",
    "nearest_pd",
    "NoSolutionError",
    "NonUniqueSolutionWarning",
    "NegligibleVarianceWarning",
]
