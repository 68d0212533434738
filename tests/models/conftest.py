"""Fixtures for the models tests (helpers in model_helpers.py)."""

from __future__ import annotations

import jax
import pytest
from model_helpers import TINY_NET, FakeSource


@pytest.fixture
def fake_source() -> FakeSource:
    return FakeSource()


@pytest.fixture(scope="session")
def tiny_params():
    """Parameters of TINY_NET (seed 0), initialised once per session."""
    return TINY_NET.init(jax.random.PRNGKey(0))
