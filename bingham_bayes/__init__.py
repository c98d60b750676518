"""bingham-bayes: Bayesian identification of errors-in-variables models.

Public objects are re-exported here; see the README for the architecture and
:mod:`bingham_bayes.distributions` for the interface every distribution shares.

The names are resolved on first use (PEP 562): ``import bingham_bayes`` loads no
submodule, so that the command line starts quickly; ``bingham_bayes.Bingham`` imports
:mod:`bingham_bayes.distributions.bingham` when it is first looked up.
"""

import importlib.util as _importlib_util
import sys as _sys

# first: a Ctrl-C while the command starts up gives one line, not a traceback (_startup)
from . import _startup  # noqa: F401
from ._lazy import attach as _attach
from ._version import __version__

# module -> the public names it defines
_HOMES = {
    "approx.compare": ("Comparison", "MethodResult", "compare"),
    "approx.eiv": ("EIVFallbackWarning", "EIVUnavailableError", "eiv_covariance", "eiv_normal",
                   "eiv_terms"),
    "approx.ground_truth": ("GroundTruth", "KLResult", "ground_truth", "kl"),
    "approx.sbc": ("Approximation", "EIVModel", "coverage", "sbc"),
    "approx.structural": ("StructuralEIV", "StructuralHyperprior", "StructuralSamplerWarning",
                          "structural_posterior"),
    "approx.vb1d": ("VBConvergenceWarning",),
    "distributions._fit_check": ("FitCheck", "NoiseModelWarning"),
    "distributions._interface": ("MCMCConvergenceWarning",),
    "distributions.bgtls": ("BGTLSPosterior", "conjugate_prior"),
    "distributions.bingham": ("Bingham", "BinghamFitWarning"),
    "distributions.btls": ("BTLSPosterior",),
    "distributions.inverse_gamma": ("InverseGamma",),
    "distributions.noise_scale": ("UnknownScalePosterior",),
    "distributions.normal": ("Normal", "fuse"),
    "distributions.normal_prior_tls": ("NormalPriorTLSPosterior",),
    "simulate": ("simulate_eiv",),
    # ``bingham_bayes.tls`` is the module, callable as the TLS solver (see tls.py)
    "tls": ("NegligibleVarianceWarning", "NonUniqueSolutionWarning", "NoSolutionError",
            "corrected_data", "gtls", "ls", "nearest_pd"),
}  # fmt: skip


def _lazy_module(name: str):
    """Register the module ``name`` in ``sys.modules``; it runs on first attribute use."""
    spec = _importlib_util.find_spec(name)
    loader = _importlib_util.LazyLoader(spec.loader)
    spec.loader = loader
    module = _importlib_util.module_from_spec(spec)
    _sys.modules[name] = module
    loader.exec_module(module)
    parent, _, child = name.rpartition(".")
    setattr(_sys.modules[parent], child, module)
    return module


# ``bingham_bayes.faddeeva`` is the public name of ``bingham_bayes.special.faddeeva``
# (importable under both names; scipy.special is loaded when it is first used).
faddeeva = _sys.modules.get("bingham_bayes.special.faddeeva") or _lazy_module(
    "bingham_bayes.special.faddeeva"
)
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

__getattr__, __dir__ = _attach(__name__, _HOMES, __all__)
