"""Test-wide setup: float64 and the MJX CPU flag, before JAX starts (an entry point)."""

import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture
def rng():
    """A seeded numpy generator: every test that draws data is reproducible."""
    return np.random.default_rng(0)
