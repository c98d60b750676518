"""bingham-bayes: Bayesian identification of errors-in-variables models.

Public objects are re-exported here; see the README for the architecture.
"""

from ._version import __version__
from .distributions.bingham import Bingham, BinghamFitWarning

__all__ = ["__version__", "Bingham", "BinghamFitWarning"]
