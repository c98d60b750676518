r"""Distribution families, one per module (each states its space and measure).

Modules: :mod:`.bingham` (``Bingham``, the sphere with surface measure),
:mod:`.normal` (``Normal`` and ``fuse``), :mod:`.bgtls` (``BGTLSPosterior``, any noise
covariance, line and hyperplane fits), :mod:`.btls` (``BTLSPosterior``, Bingham prior)
and :mod:`.normal_prior_tls` (``NormalPriorTLSPosterior``).

One interface
-------------
**Properties and methods.** A *property* is a fact of the object that needs no
argument: a parameter or flag fixed when the object is built (``dim``, ``mean``,
``Omega``, ``prior``, ``n_samples``, ``is_proper``), or a value derived from them in
closed form -- linear algebra, or a special function evaluated to round-off -- and
cached (``mode`` of a ``Normal`` or ``Bingham``, ``concentrations``, ``direction``,
``interval_methods``). Everything else is a *method*, with its options keyword-only:
whatever takes an argument or an option, solves (an iterative search from a starting
point: ``map()``, ``laplace()``), integrates numerically (``log_normalizer()`` of a
posterior, ``interval()``) or draws random numbers (``sample()``). A name has one kind
on every class: a name that is a method anywhere is a method everywhere
(``log_normalizer()``, ``entropy()``, ``kl()``), even where it is cheap. The conformance
test (``tests/distributions/test_conformance.py``) checks the rule on every class.

**Members.** Every distribution has ``space``, ``dim``, ``log_kernel(x)`` (unnormalised)
and, where the normaliser is known (exactly or by quadrature), ``logpdf(x)`` and
``pdf(x)`` (a clear error otherwise, naming ``log_kernel``); ``sample(shape, *, rng)``
where an exact sampler exists (an error naming ``samplers.run`` otherwise). The
posteriors add ``from_data``, ``update``, ``map()``, ``laplace()`` (a ``Normal``),
``log_normalizer()``, ``interval(confidence=0.95, *, method=None, kind=..., size=...,
rng=...)`` with ``interval_methods``, and ``Omega``, ``prior``, ``n_samples``,
``is_proper``; the B-(G)TLS posteriors have the ``direction`` property (a ``Bingham``).
Points have shape ``(..., dim)`` (for ``dim == 1`` also ``(n,)``).

**Intervals.** ``interval`` dispatches ``method`` through one table per class
(``_INTERVALS``: name -> function); the default is the method whose frequentist coverage
was measured to be nominal, named in each docstring with the measurements. For the
three B-(G)TLS posteriors it is ``"eiv"`` (the errors-in-variables-corrected normal of
:mod:`bingham_bayes.approx.eiv`; ``"exact"`` for a ``BGTLSPosterior`` with noise-free
regressors): their exact credible intervals (``"quadrature"``, ``"sample"``,
``"mcmc"``) and ``"laplace"`` stay as named methods, and are too narrow where the
regressors are noisy. Where the EIV covariance does not exist the default warns
(``EIVFallbackWarning``) and returns the exact quantiles, or, without a Normal prior,
raises ``EIVUnavailableError`` (``_interface`` module notes).

**Is the noise model right?** The three B-(G)TLS posteriors have ``fit_check()`` (a
:class:`FitCheck`: the standardised residual statistic, its degrees of freedom,
``res_var`` and a calibrated p-value; :mod:`._fit_check`), and their first ``map()`` or
``interval()`` warns with :class:`NoiseModelWarning` when it fails. Noise known only up to
a factor: ``from_data(..., noise_scale="unknown")`` (:mod:`.noise_scale`, :mod:`.inverse_gamma`).
"""

from .._lazy import attach as _attach

# module -> the public names it defines (imported on first use)
_HOMES = {
    "bgtls": ("BGTLSPosterior",),
    "bingham": ("Bingham", "BinghamFitWarning"),
    "btls": ("BTLSPosterior",),
    "_fit_check": ("FitCheck", "NoiseModelWarning"),
    "inverse_gamma": ("InverseGamma",),
    "noise_scale": ("UnknownScalePosterior",),
    "normal": ("Normal", "fuse"),
    "normal_prior_tls": ("NormalPriorTLSPosterior",),
}

__all__ = [
    "Bingham",
    "BinghamFitWarning",
    "Normal",
    "fuse",
    "BGTLSPosterior",
    "BTLSPosterior",
    "NormalPriorTLSPosterior",
    "FitCheck",
    "NoiseModelWarning",
    "InverseGamma",
    "UnknownScalePosterior",
]

__getattr__, __dir__ = _attach(__name__, _HOMES, __all__)
