"""Synthetic BA problems shared by the solver tests (same sizes, so jit compiles once)."""

import pytest
from ba_problems import SIZE

from gr_jax.ba.synthetic import make_synthetic


@pytest.fixture(scope="session")
def noiseless():
    return make_synthetic(**SIZE, noise_px=0.0, seed=1)


@pytest.fixture(scope="session")
def noisy():
    return make_synthetic(**SIZE, noise_px=1.0, seed=2)
