"""Approximations of posteriors: Laplace, variational Bayes, ground truth."""
