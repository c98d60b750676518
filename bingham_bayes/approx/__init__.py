"""Approximations of posteriors and their checks.

Modules: :mod:`.vb1d` (closed-form Faddeeva ELBO, m = 1), :mod:`.ground_truth` (exact
normalisation, KL both ways), :mod:`.compare` (Laplace / VB / MCMC / exact table and
plots), :mod:`.sbc` (simulation-based calibration, coverage). The functions
``compare`` and ``sbc`` are exported from :mod:`bingham_bayes` (not here, so that
``bingham_bayes.approx.compare`` stays the module).
"""
