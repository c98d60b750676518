"""Distribution families, one per module (each states its space and measure)."""

from .bingham import Bingham, BinghamFitWarning

__all__ = ["Bingham", "BinghamFitWarning"]
