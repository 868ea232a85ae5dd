"""The synthetic rope scene against its closed form."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax.sim.synthetic import SyntheticParams, make_synthetic, rope_points


def _numpy_rope(g, L, s, beta, n):
    c = g[1] - g[0]
    d = np.linalg.norm(c)
    h = s * L / beta * np.log1p(np.exp(beta * (L - d) / L))
    u = np.linspace(0, 1, n)[:, None]
    return g[0] + u * c - 4 * h * u * (1 - u) * np.array([0, 0, 1.0])


def test_rope_points_match_the_closed_form_parabola(rng):
    g = rng.normal(size=(2, 3)) * 0.2
    p = SyntheticParams(rope_length=0.4, sag_gain=0.7, softness=3.0)
    got = np.asarray(rope_points(jnp.asarray(g), p, 11))
    np.testing.assert_allclose(got, _numpy_rope(g, 0.4, 0.7, 3.0, 11), rtol=1e-9, atol=1e-10)


def test_a_taut_rope_is_a_straight_line_between_the_grippers():
    g = jnp.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])  # 4x the rest length
    pts = np.asarray(rope_points(g, SyntheticParams(rope_length=0.5), 9))
    np.testing.assert_allclose(pts[:, 2], 0.0, atol=1e-5)  # softplus slack: ~6e-7 here
    np.testing.assert_allclose(pts[:, 0], np.linspace(0, 2, 9), atol=1e-12)


def test_slack_makes_the_rope_sag_below_its_ends():
    env = make_synthetic()
    p = env.default_params()
    s = env.reset(jax.random.PRNGKey(0), p)
    pts = np.asarray(rope_points(s.grippers, p, env.n_points))
    assert pts[env.n_points // 2, 2] < pts[0, 2] - 0.01


def test_step_moves_the_grippers_and_a_nonfinite_world_is_frozen_and_failed():
    env = make_synthetic()
    p = env.default_params()
    s = env.reset(jax.random.PRNGKey(0), p)
    s1 = env.step(s, p, jnp.full((2, 3), 0.01))
    np.testing.assert_allclose(s1.grippers, s.grippers + 0.01)
    bad = env.step(s1, p, jnp.full((2, 3), jnp.nan))
    assert bool(bad.failed)
    np.testing.assert_array_equal(bad.grippers, s1.grippers)
    after = env.step(bad, p, jnp.full((2, 3), 0.01))  # stays frozen
    assert bool(after.failed)
    np.testing.assert_array_equal(after.grippers, s1.grippers)


@pytest.mark.slow
def test_observation_noise_and_dropout_have_the_configured_statistics():
    env = make_synthetic(n_points=200, n_feedback=8)
    p = env.default_params()._replace(noise_std=0.01, dropout_prob=0.3)
    s = env.reset(jax.random.PRNGKey(0), p)
    keys = jax.random.split(jax.random.PRNGKey(1), 400)
    obs = jax.vmap(lambda k: env.observe(s, p, k))(keys)
    clean = np.asarray(rope_points(s.grippers, p, env.n_points))
    resid = np.asarray(obs.points) - clean
    assert abs(resid.std() - 0.01) < 0.0005
    assert abs((~np.asarray(obs.mask)).mean() - 0.3) < 0.01
    np.testing.assert_array_equal(obs.feedback, obs.points[:, np.asarray(env.feedback_idx)])


def test_bad_feedback_count_is_rejected_with_a_clear_message():
    with pytest.raises(ValueError, match="n_feedback"):
        make_synthetic(n_points=4, n_feedback=9)
    with pytest.raises(ValueError, match="feature"):
        make_synthetic(feature="hue")
