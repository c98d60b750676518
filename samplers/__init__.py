"""General MCMC and rejection samplers over log densities on R^m, with ArviZ output.

Independent of :mod:`bingham_bayes`.
"""
