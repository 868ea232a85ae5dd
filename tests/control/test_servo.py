"""The servo step against the model's own algebra, called by hand (an independent wiring check)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import gp
from fogpr_jax.control import ControlParams, ServoParams, servo

DX, DY = 4, 6


@pytest.fixture(scope="module")
def model():
    return gp.fogpr(max_capacity=20, dim_x=DX, dim_y=DY)


def _params(**ctrl):
    return ServoParams(gp.GPParams(capacity=20), ControlParams(**ctrl))


@pytest.mark.slow
def test_a_step_learns_the_last_move_then_commands_the_mean_at_the_scaled_query(model, rng):
    ctrl = servo(model, 2, sample=False)
    p = _params(eta=0.3, dx_scale=0.01, dp_scale=0.02, max_speed=10.0)
    x0, x1, xg = (rng.normal(size=DX) * 0.01 for _ in range(3))
    s = ctrl.init(p)
    s, dp0 = ctrl.step(s, p, x0, xg, jax.random.PRNGKey(0))
    s, dp1 = ctrl.step(s, p, x1, xg, jax.random.PRNGKey(1))

    # By hand: the empty model predicts at the first query; the second step first learns
    # (x1 - x0, dp0) in model units, then predicts at eta (xg - x1) / dx_scale.
    m = model.init(p.gp)
    mean0, _ = model.predict(m, p.gp, 0.3 * (xg - x0) / 0.01)
    np.testing.assert_allclose(dp0, 0.02 * mean0, rtol=1e-12, atol=1e-15)
    m = model.update(m, p.gp, (x1 - x0) / 0.01, dp0 / 0.02)
    mean1, var1 = model.predict(m, p.gp, 0.3 * (xg - x1) / 0.01)
    np.testing.assert_allclose(dp1, 0.02 * mean1, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(s.var, var1, rtol=1e-10)
    assert int(s.model.count) == 1


@pytest.mark.slow
def test_commands_are_saturated_per_gripper(model):
    ctrl = servo(model, 2, sample=False)
    p = _params(max_speed=0.01, warmup_steps=1, warmup_scale=1.0)  # warm-up: huge random moves
    _, dp = ctrl.step(ctrl.init(p), p, jnp.zeros(DX), jnp.ones(DX), jax.random.PRNGKey(0))
    norms = np.linalg.norm(np.asarray(dp).reshape(2, 3), axis=1)
    np.testing.assert_allclose(norms, 0.01, rtol=1e-12)


@pytest.mark.slow
def test_lost_features_neither_teach_the_model_nor_move_the_grippers(model, rng):
    ctrl = servo(model, 2, sample=False)
    p = _params(warmup_steps=5, warmup_scale=0.001)
    s = ctrl.init(p)
    s, _ = ctrl.step(s, p, rng.normal(size=DX), jnp.zeros(DX), jax.random.PRNGKey(0))
    s2, dp = ctrl.step(s, p, rng.normal(size=DX), jnp.zeros(DX), jax.random.PRNGKey(1), False)
    np.testing.assert_array_equal(dp, 0.0)
    assert int(s2.model.count) == 0
    np.testing.assert_array_equal(s2.x_prev, s.x_prev)  # the anchor stays at the last valid step
    # NaN features count as lost, too
    s3, dp = ctrl.step(s, p, jnp.full(DX, jnp.nan), jnp.zeros(DX), jax.random.PRNGKey(2))
    np.testing.assert_array_equal(dp, 0.0)
    assert np.all(np.isfinite(s3.x_prev))


@pytest.mark.slow
def test_warmup_moves_have_the_configured_scale_and_then_stop(model):
    ctrl = servo(model, 2, sample=False)
    p = _params(warmup_steps=1, warmup_scale=0.002, max_speed=1.0)
    s0 = ctrl.init(p)
    keys = jax.random.split(jax.random.PRNGKey(0), 2000)
    _, dps = jax.vmap(lambda k: ctrl.step(s0, p, jnp.zeros(DX), jnp.ones(DX), k))(keys)
    assert abs(float(jnp.std(dps)) - 0.002) < 1e-4
    s1 = s0._replace(t=jnp.asarray(1, jnp.int32))  # past the warm-up: the (zero) model mean
    _, dp = ctrl.step(s1, p, jnp.zeros(DX), jnp.ones(DX), jax.random.PRNGKey(0))
    np.testing.assert_allclose(dp, 0.0, atol=1e-15)


@pytest.mark.slow
def test_exploration_noise_is_explore_scale_times_the_predictive_std(model):
    ctrl = servo(model, 2, sample=True)
    p = _params(explore_scale=0.003, max_speed=1.0)
    s0 = ctrl.init(p)  # empty model: mean 0, prior variance 1
    keys = jax.random.split(jax.random.PRNGKey(0), 2000)
    _, dps = jax.vmap(lambda k: ctrl.step(s0, p, jnp.zeros(DX), jnp.ones(DX), k))(keys)
    _, var = model.predict(model.init(p.gp), p.gp, jnp.ones(DX))
    assert abs(float(jnp.std(dps)) - 0.003 * float(jnp.sqrt(var))) < 1.5e-4


@pytest.mark.slow
def test_jit_and_plain_steps_agree(model, rng):
    ctrl = servo(model, 2)
    p = _params()
    x, xg = rng.normal(size=DX), rng.normal(size=DX)
    s = ctrl.init(p)
    a = ctrl.step(s, p, x, xg, jax.random.PRNGKey(3))
    b = jax.jit(ctrl.step)(s, p, x, xg, jax.random.PRNGKey(3))
    for u, v in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(u, v, rtol=1e-12, atol=1e-15)


def test_mismatched_sizes_are_rejected_with_the_expected_shape(model):
    with pytest.raises(ValueError, match="n_grippers"):
        servo(model, 3)
    ctrl = servo(model, 2)
    p = _params()
    with pytest.raises(ValueError, match=r"x must have shape \(4,\)"):
        ctrl.step(ctrl.init(p), p, jnp.zeros(5), jnp.zeros(4), jax.random.PRNGKey(0))
