"""Fixtures for the sampler tests."""

import numpy as np
import pytest


@pytest.fixture
def rng() -> np.random.Generator:
    """A fixed-seed generator (the seed was not searched)."""
    return np.random.default_rng(20261214)
