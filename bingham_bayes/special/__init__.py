"""Special functions: the Bingham normaliser (and, later, the Faddeeva function)."""
