"""The MuJoCo C step honours a cancel request (fogpr_jax._runtime): how Ctrl-C ends a chunk."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import _runtime


def test_a_requested_cancel_ends_a_jitted_c_step_and_clearing_it_lets_it_run(small_c_envs):
    env = small_c_envs["rolled_towel"]
    p = env.default_params()
    s = env.reset(jax.random.key(0), p)
    step = jax.jit(env.step)
    dp = jnp.zeros((env.n_grippers, 3))
    ok = np.asarray(step(s, p, dp).physics)
    _runtime.request_cancel()
    try:
        with pytest.raises(Exception, match=_runtime.CANCEL_MARK):
            jax.block_until_ready(step(s, p, dp))
    finally:
        _runtime.clear_cancel()
    np.testing.assert_array_equal(np.asarray(step(s, p, dp).physics), ok)
