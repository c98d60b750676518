r"""Recursive (streaming) estimators with forgetting, and exact trajectories.

One class per thesis algorithm, all sharing the interface of
:class:`~bingham_bayes.recursive._base.RecursiveEstimator` (``update``,
``update_many``, ``estimate``, ``posterior``, ``state_dict``, ``from_state_dict``):

======================  ================================================  ==========
class                   what                                              thesis
======================  ================================================  ==========
:class:`RLS`            recursive least squares                           Alg. 1
:class:`RTLS`           recursive TLS (inverse iteration)                 Alg. 3
:class:`RGTLS`          recursive GTLS (generalized inverse iteration)    Alg. 4
:class:`BRGTLS`         B-RGTLS: RGTLS + Laplace precision per step       Alg. 5
:class:`IILRTLS`        B-TLS, Bingham prior: RTLS + Laplace              Alg. 7
:class:`LRTLS`          B-TLS, normal prior: LM mode + Laplace            Alg. 8
:class:`VBRTLS`         B-TLS, normal prior, m <= 4: LM on the ELBO       Alg. 9
======================  ================================================  ==========

plus :func:`inverse_iteration` / :func:`rayleigh_quotient_iteration` (Alg. 2, eqs.
2.30-2.31), :func:`trajectory`, the exact MAP and Laplace covariance after every
sample, vectorised, and :mod:`bingham_bayes.recursive.experiments`, the repetitions of
the thesis's section 6 experiments (Figs. 6.3-6.5, 6.8; scripts in ``papers/thesis/``).
"""

from .._lazy import attach as _attach

# module -> the public names it defines (imported on first use)
_HOMES = {
    "_base": ("RecursiveEstimator",),
    "btls": ("IILRTLS", "LRTLS", "VBRTLS"),
    "exact": ("Trajectory", "trajectory"),
    "iteration": ("IterationResult", "inverse_iteration", "rayleigh_quotient_iteration"),
    "rls": ("RLS",),
    "rtls": ("BRGTLS", "RGTLS", "RTLS"),
}

__all__ = [
    "RecursiveEstimator",
    "RLS",
    "RTLS",
    "RGTLS",
    "BRGTLS",
    "IILRTLS",
    "LRTLS",
    "VBRTLS",
    "IterationResult",
    "inverse_iteration",
    "rayleigh_quotient_iteration",
    "Trajectory",
    "trajectory",
]

__getattr__, __dir__ = _attach(__name__, _HOMES, __all__)
