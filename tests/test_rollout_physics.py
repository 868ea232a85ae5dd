"""The closed loop on the MuJoCo flex scenes (C backend): short rollouts on coarse grids.

Each scene runs FO-GPR for a few seeds towards an easy goal (a small random part of the scripted
goal motion) with its task config's controller settings (configs/<task>.yaml), on a coarser
grid of the same size (``env.overrides``) so the test stays cheap. The reference is the
scene's own start: the true feature error must shrink by a stated factor, the physics must
stay finite and no world may fail. The factors are below what the full-size sweeps reach (see
configs/*.yaml), above what an open loop (zero command) gives: it keeps the initial error.
Measured with the shared parameter set (4 seeds, 60 steps; final/initial error median, successes
within 5 mm): peg unstretchable 0.56, 1/4; rolled towel 0.15, 2/4 (the spanning pairs learn
fewer, longer pairs, so 60 steps are short; with the per-task settings before: 0.14 and 0.05).
The full-size benchmark (300 steps, benchmarks/bench_physics_success.py) converges on more seeds.
"""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import config, experiment, features, gp, rollout, sim

pytestmark = pytest.mark.slow  # physics rollouts of every scene

SEEDS = 4

# scene -> (coarse-grid overrides, mirror, steps, required median shrink final/initial,
#           required successes out of SEEDS)
SCENES = {
    "peg_in_hole_unstretchable": (dict(count=(5, 5), spacing=0.06), True, 60, 0.75, 1),
    "peg_in_hole_stretchable": (dict(count=(5, 5), spacing=0.06), True, 60, 0.2, 2),
    "rolled_towel": (dict(count=(7, 3), spacing=0.08), True, 60, 0.3, 1),
    "plastic_sheet": (dict(count=(5, 4), spacing=0.08), True, 60, 0.3, 1),
    # Three flap points after the task's demonstration (80 % along the goal's motion): this
    # grid's easy goals start 5-11 mm off and end 0.3-1.3 mm off, 4/4 (with the paper's 135-D
    # histogram on the earlier scene the error plateaued: median shrink 0.54, no success).
    "towel_folding": (dict(count=(6, 6), spacing=0.064), True, 60, 0.3, 3),
}


def _ctrl(p, env, name):
    # The one shared parameter set (configs/base.yaml, through the task's config), at capacity 100.
    cfg = config.load_config(Path(__file__).resolve().parents[1] / "configs" / f"{name}.yaml")
    p = experiment.apply_numeric(cfg, p)
    return p._replace(
        ctrl=p.ctrl._replace(max_speed=jnp.asarray(env.max_step, p.ctrl.max_speed.dtype)),
        gp=p.gp._replace(capacity=jnp.asarray(100)),
        env=p.env._replace(goal_magnitude=jnp.asarray(0.02, p.env.goal_magnitude.dtype),
                           goal_scale=jnp.asarray(0.5, p.env.goal_scale.dtype)),
    )


@pytest.fixture(scope="module", params=list(SCENES))
def result(request):
    name = request.param
    overrides, mirror, steps, shrink, n_ok = SCENES[name]
    env = sim.load(name, backend="c", **overrides)
    dim_x = features.make_spec(env.feature, **dict(env.feature_kwargs)).dim
    model = gp.make("fogpr", dim_x=dim_x, dim_y=3 * env.n_grippers, max_capacity=100)
    ro = rollout.make_rollout(env, model, n_steps=steps, tol=5e-3, stride=steps // 6, mirror=mirror)
    p = _ctrl(ro.default_params(), env, name)
    keys = jax.random.split(jax.random.PRNGKey(0), SEEDS)
    m, trace = rollout.batched(ro, None)(p, keys)
    return name, env, p, keys, m, trace, shrink, n_ok


def test_a_physics_rollout_stays_finite_and_no_world_fails(result):
    _, _, _, _, m, trace, _, _ = result
    assert not bool(m.sim_failed.any())
    for leaf in jax.tree.leaves((m, trace)):
        if jnp.issubdtype(jnp.asarray(leaf).dtype, jnp.floating):
            assert bool(jnp.all(jnp.isfinite(leaf)))
    assert int(m.gp_skipped.sum()) == 0


def test_the_controller_shrinks_the_error_towards_an_easy_goal(result):
    name, _, _, _, m, _, shrink, n_ok = result
    e0, e1 = np.asarray(m.initial_error), np.asarray(m.final_error)
    assert np.all(e0 > 5e-3), f"{name}: the easy goals must start outside the tolerance, got {e0}"
    ratio = np.median(e1 / e0)
    assert ratio < shrink, f"{name}: final/initial error median {ratio:.3f} >= {shrink} ({e1} vs {e0})"
    assert int(m.success.sum()) >= n_ok, f"{name}: {int(m.success.sum())}/{SEEDS} successes, final {e1}"


def test_an_open_loop_keeps_the_initial_error(result):
    # The reference for the shrink factor: with a zero command the start never moves to the goal.
    name, env, p, keys, _, _, _, _ = result
    s = jax.jit(env.reset)(keys[0], p.env)
    s1 = jax.jit(env.step)(s, p.env, jnp.zeros((env.n_grippers, 3), s.physics.dtype))
    spec = features.make_spec(env.feature, **dict(env.feature_kwargs))
    ones = jnp.ones(s.goal_points.shape[:1], bool)
    xg, _ = features.compute(spec, s.goal_points, ones)
    x0, _ = features.compute(spec, env.true_feedback(s), ones)
    x1, _ = features.compute(spec, env.true_feedback(s1), ones)
    e0, e1 = float(jnp.linalg.norm(x0 - xg)), float(jnp.linalg.norm(x1 - xg))
    np.testing.assert_allclose(e1, e0, rtol=0.02, err_msg=f"{name}: the start state is not at rest")
