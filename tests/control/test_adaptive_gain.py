"""The adaptive gain: an attenuated inverse model is compensated, a good one is left alone."""

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax.control import ControlParams, ServoParams, servo

DX = 6  # features: the two grippers' positions, so the plant's Jacobian is J = jac * I
DXS, DPS = 0.005, 0.01


def _scaled_inverse(g: float, jac: float = 2.0):
    """A frozen model of the plant x += jac * dp that predicts g times the exact inverse."""
    c = g * DXS / (DPS * jac)  # model units: dp/dp_scale = c * dx/dx_scale
    return SimpleNamespace(
        dim_x=DX, dim_y=DX, dtype=jnp.float64,
        init=lambda p: jnp.zeros(()),
        update=lambda s, p, dx, dp: s,
        predict=lambda s, p, q: (c * q, jnp.zeros((), q.dtype)),
    )


def _run(g, steps, noise=0.0, jac=2.0, **ctrl):
    model = _scaled_inverse(g, jac)
    c = servo(model, 2, sample=False)
    p = ServoParams(gp=None, ctrl=ControlParams(eta=0.3, dx_scale=DXS, dp_scale=DPS, max_speed=1.0, **ctrl))
    goal = jnp.asarray([0.05, 0.0, -0.02, 0.01, 0.03, 0.0])

    def body(carry, key):
        s, x = carry
        k_obs, k_step = jax.random.split(key)
        obs = x + noise * jax.random.normal(k_obs, x.shape)
        s, dp = c.step(s, p, obs, goal, k_step)
        x = x + jac * dp
        return (s, x), (jnp.linalg.norm(x - goal), s.boost)

    (s, x), (err, boost) = jax.lax.scan(body, (c.init(p), jnp.zeros(DX)), jax.random.split(jax.random.key(0), steps))
    return np.asarray(err), np.asarray(boost), s


@pytest.mark.parametrize("g", [0.5, 0.4])
def test_an_attenuated_model_is_compensated_to_the_exact_gain(g):
    err_fixed, boost_fixed, _ = _run(g, 40)
    err, boost, _ = _run(g, 40, gain_adapt=0.2)
    assert np.all(boost_fixed == 1.0)
    # the progress ratio of every plain step is g exactly, so the boost settles at 1/g
    np.testing.assert_allclose(boost[-1], 1.0 / g, rtol=1e-9)
    # error per step: (1 - eta*g) fixed, (1 - eta) once compensated
    assert err[-1] < 1e-3 * err_fixed[-1]


def test_the_boost_is_capped_and_stays_one_for_an_exact_model():
    _, boost_exact, _ = _run(1.0, 30, gain_adapt=0.2)
    np.testing.assert_allclose(boost_exact, 1.0, atol=1e-9)
    # below 1/max_boost the progress says the model is wrong, not short: the boost tapers
    for g, expect in ((0.3, 9 * 0.3), (0.2, 9 * 0.2), (0.1, 1.0), (-0.5, 1.0)):
        _, boost, _ = _run(g, 30, gain_adapt=0.2, max_boost=3.0)
        assert boost.max() <= 3.0
        np.testing.assert_allclose(boost[-1], expect, rtol=1e-9)


def test_sensing_noise_at_the_goal_does_not_raise_the_gain():
    # an exact model held at the goal under 1 mm of noise: the progress ratio is biased up
    # (the noise of x_t appears in both what was asked and what happened), so boost stays 1
    err, boost, _ = _run(1.0, 200, noise=1e-3, gain_adapt=0.2)
    assert np.mean(boost[50:]) < 1.05
    assert np.median(err[50:]) < 3e-3


def test_warmup_and_cut_commands_do_not_feed_the_estimate():
    # warm-up moves are random, not what the model asked: prog_den stays 0 until control starts
    _, boost, s = _run(0.5, 5, gain_adapt=0.2, warmup_steps=5)
    assert float(s.prog_den) == 0.0 and np.all(boost == 1.0)


def test_a_per_feature_dx_scale_is_the_scalar_one_on_weighted_features():
    # Weights w on the controller's normalisation (dx_scale / w per feature) must act exactly as
    # the scalar dx_scale on the features times w: same pairs, queries, adaptive gain, commands.
    from fogpr_jax import gp

    rng = np.random.default_rng(3)
    jac = jnp.asarray(np.eye(DX) * 2.0 + 0.3 * rng.normal(size=(DX, DX)))
    w = jnp.asarray([1.0, 1.0, 1.0, 10.0, 2.0, 0.5])
    goal = jnp.asarray([0.05, 0.0, -0.02, 0.01, 0.03, 0.0])
    model = gp.fogpr(max_capacity=40, dim_x=DX, dim_y=DX)
    c = servo(model, 2, mirror=True)

    def run(dx_scale, weigh):
        p = ServoParams(gp.GPParams(capacity=40, sigma_n=0.1),
                        ControlParams(eta=0.3, dx_scale=dx_scale, dp_scale=DPS, gain_adapt=0.2, warmup_steps=3,
                                      explore_scale=1e-3, min_learn_step=2e-3))

        def body(carry, key):
            s, x = carry
            s, dp = c.step(s, p, x * weigh, goal * weigh, key)
            return (s, x + jac @ dp), (dp, s.boost)

        _, out = jax.lax.scan(body, (c.init(p), jnp.zeros(DX)), jax.random.split(jax.random.key(1), 40))
        return out

    dp_w, boost_w = run(DXS / w, jnp.ones(DX))
    dp_s, boost_s = run(DXS, w)
    assert float(jnp.max(jnp.abs(dp_w))) > 1e-3 and float(jnp.max(boost_w)) > 1.0  # it moved and boosted
    np.testing.assert_allclose(dp_w, dp_s, atol=1e-10)
    np.testing.assert_allclose(boost_w, boost_s, rtol=1e-9)


def _stalled(stall_explore, g=0.0, steps=60, goal_scale=1.0, stall_fade=1.0, plant=2.0):
    """A frozen model predicting g times the exact inverse of x += 2 dp (the plant: x +=
    plant dp), with exploration."""
    model = _scaled_inverse(g)
    model.predict = lambda s, p, q, c=g * DXS / (DPS * 2.0): (c * q, jnp.full((), 0.01, q.dtype))
    c = servo(model, 2, sample=True)
    p = ServoParams(gp=None, ctrl=ControlParams(eta=0.3, dx_scale=DXS, dp_scale=DPS, max_speed=1.0,
                                                gain_adapt=0.2, explore_scale=5e-4,
                                                stall_explore=stall_explore, stall_fade=stall_fade))
    goal = goal_scale * jnp.asarray([0.05, 0.0, -0.02, 0.01, 0.03, 0.0])

    def body(carry, key):
        s, x = carry
        s, dp = c.step(s, p, x, goal, key)
        return (s, x + plant * dp), dp

    (s, _), dp = jax.lax.scan(body, (c.init(p), jnp.zeros(DX)), jax.random.split(jax.random.key(2), steps))
    return np.asarray(dp), s


def test_a_stall_is_explored_and_counted():
    # A model that is confident (variance 0.01) and commands nothing: its own exploration is
    # 5e-4 * 0.1 = 50 µm per coordinate, far from the goal (|query| > 1), so the stall's extra
    # exploration (std stall_explore) takes over once the progress estimate has seen the stall.
    dp0, s0 = _stalled(0.0)
    dp, s = _stalled(2e-3)
    assert int(s0.n_stall_explore) == 0
    np.testing.assert_allclose(np.std(dp0[5:]), 5e-5, rtol=0.3)
    # progress exactly 0 from the first step: full weight while the query stays longer than 1
    # (the exploration moves x, so the progress estimate is noisy: std within 30 %)
    assert int(s.n_stall_explore) >= 55
    np.testing.assert_allclose(np.std(dp[5:]), 2e-3 + 5e-5, rtol=0.3)


def test_the_stall_exploration_fades_with_the_query_as_its_power():
    # A stall near the goal: nothing moves (plant 0), so the progress ratio is exactly 0 and the
    # query stays at |q| = 0.3 |goal| / dx_scale < 1: the command's std is the model's own
    # 5e-4 * sqrt(0.01) plus stall_explore * |q|^stall_fade.
    goal = 0.05 * jnp.asarray([0.05, 0.0, -0.02, 0.01, 0.03, 0.0])
    q = 0.3 * float(jnp.linalg.norm(goal)) / DXS
    assert 0.1 < q < 0.5
    for fade in (1.0, 2.0):
        dp, s = _stalled(2e-3, goal_scale=0.05, stall_fade=fade, plant=0.0)
        assert int(s.n_stall_explore) >= 55
        np.testing.assert_allclose(np.std(dp[5:]), 5e-5 + 2e-3 * q**fade, rtol=0.12)


def test_no_stall_exploration_where_the_commands_do_what_they_ask():
    # An exact model: the progress ratio is 1 (>= 1/max_boost), so the extra exploration is off
    # and the commands are those of stall_explore = 0 exactly.
    dp0, s0 = _stalled(0.0, g=1.0, steps=30)
    dp, s = _stalled(2e-3, g=1.0, steps=30)
    assert int(s.n_stall_explore) == 0
    np.testing.assert_array_equal(dp, dp0)
