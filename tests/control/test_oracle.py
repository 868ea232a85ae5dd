"""The finite-difference Jacobian oracle against exact linear algebra on a linear toy scene."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax.control import oracle

G, NF = 2, 3  # grippers, feedback points (9 features from 6 command coordinates)


class _State(NamedTuple):
    grippers: jax.Array
    goal_points: jax.Array
    failed: jax.Array


class _LinearScene:
    """Feedback points = A · gripper positions (flattened): a Jacobian known exactly."""

    n_grippers = G

    def __init__(self, A, goal_move):
        self.A, self.goal_move = jnp.asarray(A), jnp.asarray(goal_move)

    def _points(self, grippers):
        return (self.A @ grippers.reshape(-1)).reshape(NF, 3)

    def reset(self, key, params):
        del key, params
        g0 = jnp.zeros((G, 3))
        return _State(g0, self._points(g0 + self.goal_move), jnp.asarray(False))

    def step(self, s, params, dp):
        return s._replace(grippers=s.grippers + dp)

    def true_feedback(self, s, params=None):
        return self._points(s.grippers)

    def goal_actions(self, key, params):
        return self.goal_move[None]


@pytest.fixture
def scene(rng):
    return _LinearScene(rng.normal(size=(3 * NF, 3 * G)), rng.normal(size=(G, 3)) * 0.01)


def test_fd_jacobian_of_a_linear_scene_is_its_matrix(scene):
    s = scene.reset(None, None)
    J, x0 = oracle.fd_jacobian(lambda s, dp: scene.step(s, None, dp.reshape(G, 3)),
                                  lambda s: scene.true_feedback(s).reshape(-1), s, 1e-3, 3 * G)
    np.testing.assert_allclose(J, scene.A, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(x0, np.zeros(3 * NF), atol=0)


def test_oracle_command_is_damped_least_squares(rng):
    J, r = rng.normal(size=(9, 6)), rng.normal(size=9)
    smax = np.linalg.eigvalsh(J.T @ J)[-1]
    want = 0.3 * np.linalg.solve(J.T @ J + 0.05 * smax * np.eye(6), J.T @ r)
    np.testing.assert_allclose(oracle.oracle_command(J, r, 0.3, 0.05), want, rtol=1e-10)
    np.testing.assert_allclose(oracle.oracle_command(J, r, 0.3, 0.0),
                               0.3 * np.linalg.lstsq(J, r, rcond=None)[0], rtol=1e-10)


def test_oracle_rollout_contracts_the_error_by_one_minus_eta_per_step(scene):
    # Damping 0, a goal within reach of an uncut step: x - x_goal shrinks by (1 - eta) exactly.
    tr = jax.jit(lambda k: oracle.oracle_rollout(
        scene, lambda p: p.reshape(-1), None, k, 12, eta=0.25, eps=1e-3, damping=0.0,
        max_speed=1.0))(jax.random.PRNGKey(0))
    want = float(tr.e0) * 0.75 ** np.arange(1, 13)
    np.testing.assert_allclose(tr.error, want, rtol=1e-6)
    assert int(tr.n_saturated) == 0
    np.testing.assert_allclose(tr.goal_grippers, scene.goal_move)
    np.testing.assert_allclose(tr.grippers[-1], scene.goal_move * (1 - 0.75 ** 12), rtol=1e-6, atol=1e-12)


def test_the_oracle_servos_from_where_the_demonstration_left_the_grippers(scene):
    # Half the goal's move demonstrated in 4 steps: the servo then contracts the rest by 1 - eta.
    tr = jax.jit(lambda k: oracle.oracle_rollout(
        scene, lambda p: p.reshape(-1), None, k, 6, eta=0.25, eps=1e-3, damping=0.0,
        max_speed=1.0, demo_steps=4, demo_move=scene.goal_move / 8))(jax.random.PRNGKey(0))
    want = 0.5 * float(tr.e0) * 0.75 ** np.arange(1, 7)
    np.testing.assert_allclose(tr.error, want, rtol=1e-6)
    np.testing.assert_allclose(tr.grippers[-1], scene.goal_move * (1 - 0.5 * 0.75 ** 6), rtol=1e-6, atol=1e-12)


def test_oracle_rollout_counts_the_speed_cap(scene):
    tr = oracle.oracle_rollout(scene, lambda p: p.reshape(-1), None, jax.random.PRNGKey(0), 5,
                               eta=1.0, eps=1e-3, damping=0.0, max_speed=1e-4)
    assert int(tr.n_saturated) == 5
    assert np.all(np.asarray(tr.dp_norm) <= np.sqrt(G) * 1e-4 * (1 + 1e-12))


def test_fd_jacobian_refuses_a_non_positive_step(scene):
    with pytest.raises(ValueError, match="eps must be > 0"):
        oracle.fd_jacobian(lambda s, dp: s, lambda s: jnp.zeros(3), scene.reset(None, None), 0.0, 6)
