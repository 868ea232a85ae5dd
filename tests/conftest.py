"""Test-wide setup: float64 and the MJX CPU flag, before JAX starts (an entry point); shared fixtures."""

import contextlib

import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"


@contextlib.contextmanager
def _compiles():
    """Count XLA compilations inside the block, from jax.monitoring's public compile event.

    Yields a one-element list whose entry is the number of backend compilations so far.
    """
    n = [0]

    def listener(event, duration, **kwargs):
        if event == _COMPILE_EVENT:
            n[0] += 1

    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        yield n
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


@pytest.fixture
def count_compiles():
    """A compile counter: ``with count_compiles() as n: ...``, then ``n[0]`` compilations."""
    return _compiles


@pytest.fixture
def rng():
    """A seeded numpy generator: every test that draws data is reproducible."""
    return np.random.default_rng(0)
