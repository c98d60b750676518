"""Distribution families, one per module (each states its space and measure)."""

from .bgtls import BGTLSPosterior
from .bingham import Bingham, BinghamFitWarning
from .btls import BTLSPosterior, NormalPriorTLSPosterior
from .normal import Normal, fuse

__all__ = [
    "Bingham",
    "BinghamFitWarning",
    "Normal",
    "fuse",
    "BGTLSPosterior",
    "BTLSPosterior",
    "NormalPriorTLSPosterior",
]
