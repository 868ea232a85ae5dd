"""The closed loop on the synthetic rope (a smooth nonlinear x = f(p), no physics), many seeds."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import gp, rollout
from fogpr_jax.sim.synthetic import make_synthetic

N_STEPS, TOL, SEEDS = 300, 5e-3, 16


@pytest.fixture(scope="module")
def env():
    return make_synthetic()


@pytest.fixture(scope="module")
def keys():
    return jax.random.split(jax.random.PRNGKey(0), SEEDS)


def _rollout(env, kind, **static):
    model = gp.make(kind, dim_x=6, dim_y=6, **static)
    return rollout.make_rollout(env, model, n_steps=N_STEPS, tol=TOL, stride=10)


@pytest.fixture(scope="module")
def fogpr_results(env, keys):
    ro = _rollout(env, "fogpr", max_capacity=100)
    p = ro.default_params()
    p = p._replace(gp=p.gp._replace(capacity=100))
    return ro, p, rollout.batched(ro, None)(p, keys)


@pytest.mark.slow
def test_the_fogpr_controller_reaches_reachable_goals_on_most_seeds(fogpr_results):
    _, _, (m, trace) = fogpr_results
    assert float(m.success.mean()) >= 0.9
    assert float(jnp.median(m.final_error)) < 0.02 * float(jnp.median(m.initial_error))
    assert not bool(m.sim_failed.any())
    # the command goes to zero at the goal (paper, Fig. on selective forgetting)
    assert float(jnp.median(jnp.linalg.norm(trace.dp[:, -1], axis=-1))) < 1e-4


@pytest.mark.slow
def test_online_fogpr_beats_offline_gpr_near_the_goal(env, keys, fogpr_results):
    _, _, (online, _) = fogpr_results
    ro = _rollout(env, "offline_gpr", max_capacity=100)
    p = ro.default_params()
    p = p._replace(gp=p.gp._replace(capacity=100, learn_until=30))
    offline, _ = rollout.batched(ro, None)(p, keys)
    assert float(jnp.median(offline.final_error)) > 10 * float(jnp.median(online.final_error))


@pytest.mark.slow
def test_the_linear_baseline_is_sensitive_to_its_learning_rate(env, keys, fogpr_results):
    _, _, (fo, _) = fogpr_results
    ro = _rollout(env, "linear")
    p0 = ro.default_params()
    lrs = jnp.array([1e-3, 0.1, 2.0])
    P = jax.vmap(lambda lr: p0._replace(gp=p0.gp._replace(linear_lr=lr),
                                        ctrl=p0.ctrl._replace(warmup_steps=10)))(lrs)
    run = jax.jit(jax.vmap(jax.vmap(ro.run, in_axes=(None, 0)), in_axes=(0, None)))
    m, _ = run(P, keys)
    success = np.asarray(m.success.mean(axis=1))
    assert success[1] > success[0] + 0.2 and success[1] > success[2] + 0.2
    assert success[0] <= 0.1 and success[2] <= 0.1
    assert float(fo.success.mean()) > success.max()


@pytest.mark.slow
def test_a_seed_fully_determines_a_rollout_and_batched_equals_unbatched(fogpr_results, keys):
    ro, p, (m, trace) = fogpr_results
    run = jax.jit(ro.run)
    m3, tr3 = run(p, keys[3])
    m3b, _ = run(p, keys[3])
    for a, b in zip(jax.tree.leaves(m3), jax.tree.leaves(m3b)):
        np.testing.assert_array_equal(a, b)
    # vmap compiles a different (but equivalent) program: round-off differs, and the closed
    # loop carries it for 300 steps (seen: 4e-5 relative on the effort, 6e-8 on errors, 1.5e-6 m
    # on the tracker's RMS error of ~1e-4 m).
    for a, b in zip(jax.tree.leaves((m3, tr3)), jax.tree.leaves((m, trace))):
        np.testing.assert_allclose(a, b[3], rtol=1e-4, atol=1e-5)


@pytest.mark.slow
def test_a_world_that_blows_up_is_reported_failed_and_leaves_the_others_alone(env, keys):
    ro = _rollout(env, "fogpr", max_capacity=30)
    p = ro.default_params()
    p = p._replace(gp=p.gp._replace(capacity=30))
    short = rollout.make_rollout(env, gp.make("fogpr", dim_x=6, dim_y=6, max_capacity=30),
                                 n_steps=40, tol=TOL, stride=10)
    sag = jnp.array([0.8, jnp.inf, 0.8])  # world 1's rope is non-finite from the first step
    P = jax.vmap(lambda s: p._replace(env=p.env._replace(sag_gain=s)))(sag)
    m, _ = jax.jit(jax.vmap(short.run))(P, keys[:3])
    np.testing.assert_array_equal(m.sim_failed, [False, True, False])
    assert not bool(m.success[1])
    alone, _ = jax.jit(jax.vmap(short.run, in_axes=(None, 0)))(p, keys[jnp.array([0, 2])])
    for a, b in zip(jax.tree.leaves(alone), jax.tree.leaves(m)):
        np.testing.assert_allclose(a, np.asarray(b)[[0, 2]], rtol=1e-4, atol=1e-6)


def test_bad_rollout_settings_are_rejected_by_name(env):
    model = gp.make("fogpr", dim_x=6, dim_y=6, max_capacity=10)
    with pytest.raises(ValueError, match="stride"):
        rollout.make_rollout(env, model, n_steps=10, tol=TOL, stride=3)
    with pytest.raises(ValueError, match="dim_x=6"):
        rollout.make_rollout(env, gp.make("fogpr", dim_x=4, dim_y=6, max_capacity=10),
                             n_steps=10, tol=TOL)
    with pytest.raises(ValueError, match=r"feature_weights must hold 6 positive finite numbers"):
        rollout.make_rollout(_Weighted(env, (1.0, 2.0)), model, n_steps=10, tol=TOL)
    with pytest.raises(ValueError, match=r"feature_weights must hold 6 positive finite numbers"):
        rollout.make_rollout(_Weighted(env, (1.0,) * 5 + (0.0,)), model, n_steps=10, tol=TOL)


class _Weighted:
    """The scene with per-feature weights of the controller's normalisation."""

    def __init__(self, env, weights):
        self._env, self.feature_weights = env, tuple(weights)

    def __getattr__(self, name):
        return getattr(self._env, name)


def test_feature_weights_divide_the_controllers_feature_unit(env, keys):
    # Equal weights of 2 are the scalar dx_scale halved: the same rollout to the last bit.
    model = gp.make("fogpr", dim_x=6, dim_y=6, max_capacity=30)
    ro = rollout.make_rollout(env, model, n_steps=40, tol=TOL, stride=40)
    ro_w = rollout.make_rollout(_Weighted(env, (2.0,) * 6), model, n_steps=40, tol=TOL, stride=40)
    p = ro.default_params()
    p = p._replace(gp=p.gp._replace(capacity=30))
    half = p._replace(ctrl=p.ctrl._replace(dx_scale=p.ctrl.dx_scale / 2))
    m_w, _ = jax.jit(ro_w.run)(p, keys[0])
    m_h, _ = jax.jit(ro.run)(half, keys[0])
    m_1, _ = jax.jit(ro.run)(p, keys[0])
    np.testing.assert_allclose(m_w.final_error, m_h.final_error, rtol=1e-9)
    assert abs(float(m_w.final_error) - float(m_1.final_error)) > 1e-9  # the weights did act


@pytest.mark.slow
def test_mirror_learning_removes_the_null_space_drift_on_a_redundant_task(keys):
    """Rolled-towel features (4-D) of 6-D grippers: the interpolating GP learns null-space
    motions as a command at dx = 0 that feeds itself; learning (-dx, -dp) too makes it vanish."""
    env = make_synthetic(feature="rolled_towel")
    model = gp.make("fogpr", dim_x=4, dim_y=6, max_capacity=200)
    runs = {}
    for mirror in (False, True):
        ro = rollout.make_rollout(env, model, n_steps=N_STEPS, tol=TOL, stride=N_STEPS,
                                  mirror=mirror)
        p = ro.default_params()
        p = p._replace(gp=p.gp._replace(capacity=200))
        runs[mirror], _ = rollout.batched(ro, None)(p, keys)
    # seen: 10/16 with the mirror, 0/16 without (the redundant task stays harder)
    assert float(runs[True].success.mean()) >= 0.5
    assert float(runs[False].success.mean()) <= 0.2
    assert float(jnp.median(runs[True].final_error)) < 0.1 * float(jnp.median(runs[False].final_error))


def test_the_trace_says_which_feature_is_off_and_where_the_grippers_went(env, keys):
    model = gp.make("fogpr", dim_x=6, dim_y=6, max_capacity=30)
    ro = rollout.make_rollout(env, model, n_steps=20, tol=TOL, stride=1)
    p = ro.default_params()
    m, tr = jax.jit(ro.run)(p._replace(gp=p.gp._replace(capacity=30)), keys[0])
    x_err, g, dp = np.asarray(tr.x_error), np.asarray(tr.grippers), np.asarray(tr.dp)
    assert x_err.shape == (20, 6) and g.shape == (20, 6)
    # the per-feature error is the vector whose norm the error trace and the metrics report
    np.testing.assert_allclose(np.linalg.norm(x_err, axis=-1), np.asarray(tr.error), rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(x_err[-1]), float(m.final_error), rtol=1e-12)
    # the synthetic rope's grippers move by exactly the command: the trace is where they went
    np.testing.assert_allclose(np.diff(g, axis=0), dp[1:], atol=1e-12)
    assert np.abs(dp).max() > 1e-4  # the loop moved
