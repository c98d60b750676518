"""bingham-bayes: Bayesian identification of errors-in-variables models.

Public objects are re-exported here; see the README for the architecture.
"""

import sys as _sys

from . import tls
from ._version import __version__
from .approx.ground_truth import GroundTruth, KLResult, ground_truth, kl
from .approx.vb1d import VBConvergenceWarning
from .distributions.bgtls import BGTLSPosterior, conjugate_prior
from .distributions.bingham import Bingham, BinghamFitWarning
from .distributions.btls import BTLSPosterior, NormalPriorTLSPosterior
from .distributions.normal import Normal, fuse
from .special import faddeeva
from .tls import NonUniqueSolutionWarning, NoSolutionError, gtls, ls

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
    "BTLSPosterior",
    "NormalPriorTLSPosterior",
    "VBConvergenceWarning",
    "GroundTruth",
    "KLResult",
    "ground_truth",
    "kl",
    "faddeeva",
    "tls",
    "ls",
    "gtls",
    "NoSolutionError",
    "NonUniqueSolutionWarning",
]
