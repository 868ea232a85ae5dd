"""The controller's rescues: trust region, excitation gate, demonstration; each one counted."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import gp
from fogpr_jax.control import ControlParams, ServoParams, servo

DX, DY = 4, 6


@pytest.fixture(scope="module")
def model():
    return gp.fogpr(max_capacity=50, dim_x=DX, dim_y=DY)


def _params(**ctrl):
    return ServoParams(gp.GPParams(capacity=50, sigma_n=0.1), ControlParams(**ctrl))


def _trained(model, rng, n=30):
    """A state holding n unit-sized pairs of a linear map dp = J dx (|dx| <= ~1 in model units)."""
    J = rng.normal(size=(DY, DX))
    s = model.init(_params().gp)
    for _ in range(n):
        dx = rng.normal(size=DX) * 0.4
        s = model.update(s, _params().gp, dx, J @ dx)
    return s, J


@pytest.mark.slow
def test_the_trust_region_keeps_a_far_query_where_the_model_has_data(model, rng):
    ms, J = _trained(model, rng)
    far = 8.0 * np.ones(DX) / 2.0  # |q| = 8 model units: far outside the stored |dx| <~ 1
    _, var_far = model.predict(ms, _params().gp, far)
    X, mask = np.asarray(ms.X), np.asarray(ms.mask)
    rho = np.sqrt(np.mean(np.sum(X[mask] ** 2, axis=1)))  # RMS norm of the stored inputs
    q_in = far * 1.5 * rho / np.linalg.norm(far)
    mean_in, var_in = model.predict(ms, _params().gp, q_in)
    assert float(var_far) > 0.99 and float(var_in) < float(var_far) - 0.2

    ctrl = servo(model, 2, sample=False)
    x = jnp.zeros(DX)
    goal = far * 0.005 / 0.2  # eta * (goal - x) / dx_scale = far
    for max_query, expect_clip in ((1.5, True), (0.0, False)):
        p = _params(eta=0.2, dx_scale=0.005, dp_scale=0.01, max_speed=10.0, max_query=max_query)
        s = ctrl.init(p)._replace(model=ms)
        s, dp = ctrl.step(s, p, x, goal, jax.random.PRNGKey(0))
        assert int(s.n_query_clipped) == int(expect_clip)
        if expect_clip:
            # the command is the model's prediction at the shrunk query: same direction, in data
            np.testing.assert_allclose(dp, 0.01 * np.asarray(mean_in), rtol=1e-10)
            np.testing.assert_allclose(s.var, var_in, rtol=1e-10)
        else:
            np.testing.assert_allclose(s.var, var_far, rtol=1e-10)


def _plant_run(ctrl, p, steps):
    """A fake linear plant x = first DX coordinates of the summed commands; returns the state."""
    s, pos = ctrl.init(p), np.zeros(DY)
    for t in range(steps):
        s, dp = ctrl.step(s, p, jnp.asarray(pos[:DX]), jnp.zeros(DX), jax.random.PRNGKey(t))
        pos = pos + np.asarray(dp)
    return s


@pytest.mark.slow
def test_small_moves_accumulate_into_pairs_of_at_least_min_learn_step(model):
    ctrl = servo(model, 2, sample=False)
    # warm-up moves of ~0.5 mm per gripper: one-step pairs would be below the 1 mm gate
    p = _params(min_learn_step=1e-3, warmup_steps=12, warmup_scale=3e-4, max_speed=10.0, dp_scale=0.01)
    s = _plant_run(ctrl, p, 12)
    n = int(s.model.count)
    assert 1 <= n < 11 and int(s.n_gated) == 0
    Y = np.asarray(s.model.Y)[np.asarray(s.model.mask)] * 0.01  # back to metres
    assert np.all(np.linalg.norm(Y.reshape(n, 2, 3), axis=-1).max(axis=1) >= 1e-3)
    # the pair's input is the feature change over the whole span: here exactly its first DX coords
    np.testing.assert_allclose(np.asarray(s.model.X)[np.asarray(s.model.mask)] * 0.005, Y[:, :DX], atol=1e-14)
    # without the gate every step is a pair
    p0 = p._replace(ctrl=p.ctrl._replace(min_learn_step=0.0))
    assert int(_plant_run(ctrl, p0, 12).model.count) == 11
    # a span that runs out without enough motion is dropped and counted
    p1 = p._replace(ctrl=p.ctrl._replace(max_learn_span=1, warmup_scale=1e-5))
    s1 = _plant_run(ctrl, p1, 6)
    assert int(s1.model.count) == 0 and int(s1.n_gated) == 5


def test_invalid_features_and_speed_cuts_are_counted(model, rng):
    ctrl = servo(model, 2, sample=False)
    p = _params(warmup_steps=3, warmup_scale=1.0, max_speed=0.01)
    s = ctrl.init(p)
    s, _ = ctrl.step(s, p, jnp.zeros(DX), jnp.zeros(DX), jax.random.PRNGKey(0))          # saturated
    s, dp = ctrl.step(s, p, jnp.full(DX, jnp.nan), jnp.zeros(DX), jax.random.PRNGKey(1))  # NaN: invalid
    s, _ = ctrl.step(s, p, jnp.zeros(DX), jnp.zeros(DX), jax.random.PRNGKey(2), False)   # invalid
    np.testing.assert_array_equal(dp, 0.0)
    assert (int(s.n_invalid), int(s.n_saturated), int(s.n_nonfinite)) == (2, 1, 0)


def test_a_non_finite_command_is_zeroed_and_counted():
    # A model whose prediction is non-finite (e.g. a user's model gone wrong).
    lin = gp.linear(dim_x=DX, dim_y=DY)
    bad = lin._replace(predict=lambda s, p, q: (jnp.full(DY, jnp.inf), jnp.zeros(())))
    ctrl = servo(bad, 2, sample=False)
    p = _params()
    s, dp = ctrl.step(ctrl.init(p), p, jnp.zeros(DX), jnp.ones(DX), jax.random.PRNGKey(0))
    np.testing.assert_array_equal(dp, 0.0)
    assert int(s.n_nonfinite) == 1 and int(s.n_invalid) == 0


def test_demonstration_moves_are_commanded_first_and_learned_from(model):
    ctrl = servo(model, 2, sample=True)
    p = _params(demo_steps=2, explore_scale=0.5, max_speed=10.0)
    demo = jnp.arange(DY, dtype=jnp.float64) * 1e-3
    s = ctrl.init(p)
    step = jax.jit(ctrl.step)
    outs = []
    for t in range(3):
        s, dp = step(s, p, jnp.full(DX, 0.001 * t), jnp.ones(DX), jax.random.PRNGKey(t), True, demo)
        outs.append(np.asarray(dp))
    np.testing.assert_array_equal(outs[0], demo)
    np.testing.assert_array_equal(outs[1], demo)
    assert not np.allclose(outs[2], demo)  # control (with exploration) took over
    assert int(s.model.count) == 2  # both demonstration moves were learned


def _seen_run(ctrl, p, seen_seq):
    """The fake plant of _plant_run with warm-up moves and a measured fraction per frame."""
    s, pos = ctrl.init(p), np.zeros(DY)
    for t, seen in enumerate(seen_seq):
        s, dp = ctrl.step(s, p, jnp.asarray(pos[:DX]), jnp.zeros(DX), jax.random.PRNGKey(t), True, None, seen)
        pos = pos + np.asarray(dp)
    return s


def test_pairs_are_learned_only_between_measured_frames(model):
    ctrl = servo(model, 2, sample=False)
    # warm-up moves of ~5 mm: every one-step pair passes the 1 mm gate
    p = _params(min_learn_step=1e-3, warmup_steps=8, warmup_scale=5e-3, max_speed=10.0, min_seen=0.9)
    all_seen = _seen_run(ctrl, p, [1.0] * 8)
    assert int(all_seen.model.count) == 7 and int(all_seen.n_unmeasured) == 0
    # frame 3 estimated: the pair 2->3 waits and becomes 2->4 (one pair fewer, nothing dropped)
    s = _seen_run(ctrl, p, [1.0, 1.0, 1.0, 0.5, 1.0, 1.0, 1.0, 1.0])
    assert int(s.model.count) == 6 and int(s.n_unmeasured) == 0
    X = np.asarray(s.model.X)[np.asarray(s.model.mask)] * 0.005
    Y = np.asarray(s.model.Y)[np.asarray(s.model.mask)] * 0.01
    np.testing.assert_allclose(X, Y[:, :DX], atol=1e-14)  # each pair: the change over its whole span
    # an estimated anchor (frame 0) is dropped at the first measured frame and counted
    s0 = _seen_run(ctrl, p, [0.5, 1.0, 1.0])
    assert int(s0.model.count) == 1 and int(s0.n_unmeasured) == 1
    # min_seen = 0 learns from estimates as before
    p0 = p._replace(ctrl=p.ctrl._replace(min_seen=0.0))
    assert int(_seen_run(ctrl, p0, [0.5, 1.0, 0.5, 1.0]).model.count) == 3
