"""Tests for fogpr_jax/sim/env.py: the batched env contract, against MuJoCo's C engine."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from fogpr_jax import sim
from fogpr_jax.sim import backends, registry

B = 2


def _batch(x, n=B):
    return jax.tree.map(lambda a: jnp.broadcast_to(a, (n,) + jnp.shape(a)), x)


@pytest.fixture(scope="module")
def rollouts(small_c_envs):
    """Each scene: jit(scan(vmap(step))) of 200 random actions from vmapped resets."""
    out = {}
    for name, env in small_c_envs.items():
        params = _batch(env.default_params())

        @jax.jit
        def run(keys, acts, env=env, params=params):
            s0 = jax.vmap(env.reset)(keys, params)

            def body(s, a):
                s = jax.vmap(env.step)(s, params, a)
                obs = jax.vmap(env.observe)(s, params, keys)
                return s, obs.points

            return s0, *jax.lax.scan(body, s0, acts)

        keys = jax.random.split(jax.random.key(0), B)
        acts = jax.random.uniform(jax.random.key(1), (200, B, env.n_grippers, 3), minval=-1, maxval=1)
        out[name] = (env, *run(keys, acts * env.max_step))
    return out


@pytest.mark.parametrize("name", sim.SCENE_NAMES)
@pytest.mark.slow
def test_every_scene_resets_and_steps_200_random_actions_without_nan(rollouts, name):
    env, s0, s, pts = rollouts[name]
    assert pts.shape == (200, B, env.n_points, 3)
    assert s.physics.shape == (B, env.layout.size) and s.grippers.shape == (B, env.n_grippers, 3)
    assert s0.goal_points.shape == (B, env.n_feedback, 3)
    assert bool(jnp.all(jnp.isfinite(pts))) and not bool(jnp.any(s.failed))
    assert s.t.tolist() == [200] * B
    # The object moved (the grippers carried it) and stayed near the workspace.
    assert float(jnp.max(jnp.abs(pts[-1] - pts[0]))) > 1e-3
    assert float(jnp.max(jnp.abs(pts))) < 2.0
    assert env.feature == registry.SCENES[name].feature
    assert env.success_tol == registry.SCENES[name].tol
    assert all(0 <= i < env.n_points for i in env.feedback_idx)
    for k, v in env.feature_kwargs.items():
        if k != "neighbourhood":  # the rest are indices into the feedback points
            assert all(0 <= i < env.n_feedback for i in np.atleast_1d(v))


def _reference_c_steps(env, physics, grippers, dps, params):
    """Plain ``mujoco.mj_step`` loop with the env's semantics: interpolated mocap per substep,
    cold solver start per control step, material scales written into a model copy."""
    m = backends.CRollout(env.model, env.config.substeps, 1).models_for(
        np.array([[params.young_scale, params.bend_scale, params.damping_scale, params.mass_scale]], float))[0]
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, np.asarray(physics, float), backends.STATE_SPEC)
    g = np.asarray(grippers, float).copy()
    n = env.config.substeps
    for dp in dps:
        dp = np.asarray(dp, float)
        norm = np.linalg.norm(dp, axis=-1, keepdims=True)
        dp = dp * np.minimum(1.0, env.max_step / np.maximum(norm, 1e-12))
        d.qacc_warmstart[:] = 0.0
        for k in range(1, n + 1):
            d.mocap_pos[env.info.gripper_mocap] = g + k / n * dp
            mujoco.mj_step(m, d)
        g = g + dp
    out = np.empty(env.layout.size)
    mujoco.mj_getState(m, d, out, backends.STATE_SPEC)
    return out


@pytest.mark.parametrize("young_scale", [1.0, 2.5])
def test_c_backend_step_matches_plain_mj_step_loop(small_c_envs, young_scale):
    env = small_c_envs["peg_in_hole_stretchable"]
    params = env.default_params()._replace(young_scale=jnp.asarray(young_scale))
    s = env.initial_state()
    dps = np.random.default_rng(0).uniform(-1, 1, (6, 2, 3)) * env.max_step * 1.5
    step = jax.jit(env.step)
    for dp in dps:
        s = step(s, params, jnp.asarray(dp))
    ref = _reference_c_steps(env, env.physics0, env.info.gripper_home, dps, params)
    np.testing.assert_allclose(np.asarray(s.physics), ref, atol=1e-9, rtol=0)


@pytest.mark.parametrize(
    "field, scale_idx", [("young", 0), ("damping", 2), ("mass", 3)], ids=["young", "damping", "mass"]
)
def test_material_scale_equals_mujocos_compile_of_the_scaled_material(small_c_envs, field, scale_idx):
    """A per-world scale k written into the C model equals compiling the scene with k·value."""
    env = small_c_envs["plastic_sheet"]
    k = 2.5
    ref, _, _ = sim.scenes.build(env.config.replace(**{field: k * getattr(env.config, field)}))
    mat = np.ones((1, 4))
    mat[0, scale_idx] = k
    scaled = backends.CRollout(env.model, env.config.substeps, 1).models_for(mat)[0]
    checked = 0
    for name in dir(ref):
        a = getattr(ref, name)
        if name.startswith("_") or not isinstance(a, np.ndarray) or a.dtype.kind != "f":
            continue
        np.testing.assert_allclose(getattr(scaled, name), a, rtol=1e-9, atol=1e-12, err_msg=name)
        checked += 1
    assert checked > 50
    # the env's own model is untouched
    base, _, _ = sim.scenes.build(env.config)
    np.testing.assert_array_equal(env.model.flex_stiffness, base.flex_stiffness)
    np.testing.assert_array_equal(env.model.body_mass, base.body_mass)


def test_bend_scale_scales_only_the_bending_stiffness(small_c_envs):
    env = small_c_envs["plastic_sheet"]
    scaled = backends.CRollout(env.model, env.config.substeps, 1).models_for(np.array([[1.0, 4.0, 1.0, 1.0]]))[0]
    np.testing.assert_allclose(scaled.flex_bending, 4 * env.model.flex_bending, rtol=1e-12)
    np.testing.assert_array_equal(scaled.flex_stiffness, env.model.flex_stiffness)


@pytest.mark.slow
def test_vmapped_batch_equals_each_world_alone(small_c_envs):
    env = small_c_envs["rolled_towel"]
    p = env.default_params()
    pb = jax.tree.map(lambda x: jnp.stack([x, x]), p)._replace(young_scale=jnp.array([1.0, 3.0]))
    keys = jax.random.split(jax.random.key(3), 2)
    sb = jax.jit(jax.vmap(env.reset))(keys, pb)
    dp = jnp.array([[0.004, 0.0, 0.002], [-0.004, 0.001, 0.0]])
    sb = jax.jit(jax.vmap(env.step, in_axes=(0, 0, None)))(sb, pb, dp)
    for i in range(2):
        pi = jax.tree.map(lambda x: x[i], pb)
        si = env.step(env.reset(keys[i], pi), pi, dp)
        np.testing.assert_allclose(np.asarray(sb.physics[i]), np.asarray(si.physics), atol=1e-8, rtol=0)
        np.testing.assert_allclose(np.asarray(sb.goal_points[i]), np.asarray(si.goal_points), atol=1e-8, rtol=0)
    assert float(jnp.max(jnp.abs(sb.goal_points[0] - sb.goal_points[1]))) > 1e-4


def test_grasped_points_follow_the_grippers(small_c_envs):
    env = small_c_envs["towel_folding"]
    params = env.default_params()
    s = env.initial_state()
    step = jax.jit(env.step)
    dp = jnp.array([[0.0035, 0.0, 0.0035], [0.0035, 0.0, 0.0035]])  # under max_step
    for _ in range(15):  # 5 cm up and 5 cm over
        s = step(s, params, dp)
    for _ in range(5):
        s = step(s, params, jnp.zeros((2, 3)))
    pts = np.asarray(env.points(s))
    home = env.info.gripper_home
    np.testing.assert_allclose(np.asarray(s.grippers), home + 15 * np.asarray(dp), atol=1e-12)
    for g, idx in enumerate(env.info.grasp_idx):
        rest = np.asarray(env.points(env.initial_state()))[list(idx)] - home[g]
        err = np.linalg.norm(pts[list(idx)] - (np.asarray(s.grippers[g]) + rest), axis=-1)
        assert err.max() < 5e-3, err


def _max_strain(env, s0, s):
    e = env.info.edges
    p0, p = np.asarray(env.points(s0)), np.asarray(env.points(s))
    L0 = np.linalg.norm(p0[e[:, 0]] - p0[e[:, 1]], axis=1)
    L = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
    return float(np.max(L / L0 - 1))


@pytest.fixture(scope="module")
def rest_strain():
    """Edge strain of the hanging fabrics at rest, relative to the unstrained flat mesh."""
    out = {}
    for name in ("peg_in_hole_unstretchable", "peg_in_hole_stretchable"):
        env = sim.load(name, backend="c", count=(7, 7), settle_time=1.5)
        m = env.model
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        e = env.info.edges
        p0 = d.flexvert_xpos
        L0 = np.linalg.norm(p0[e[:, 0]] - p0[e[:, 1]], axis=1)
        p = np.asarray(env.points(env.initial_state()))
        L = np.linalg.norm(p[e[:, 0]] - p[e[:, 1]], axis=1)
        out[name] = float(np.max(L / L0 - 1))
    return out


def test_unstretchable_fabric_does_not_stretch_under_its_weight(rest_strain):
    assert rest_strain["peg_in_hole_unstretchable"] < 0.015


def test_stretchable_fabric_stretches_under_its_weight(rest_strain):
    assert rest_strain["peg_in_hole_stretchable"] > 0.08
    assert rest_strain["peg_in_hole_stretchable"] > 8 * rest_strain["peg_in_hole_unstretchable"]


@pytest.mark.parametrize("name", ["rolled_towel", "plastic_sheet"])
def test_towel_and_sheet_bend_without_stretching_when_ends_are_pushed_together(small_c_envs, name):
    env = small_c_envs[name]
    params = env.default_params()
    s0 = env.initial_state()
    span = float(np.ptp(env.info.gripper_home[:, 0]))
    n = int(np.ceil(0.3 * span / 2 / 0.004))
    dp = jnp.array([[0.3 * span / 2 / n, 0, 0], [-0.3 * span / 2 / n, 0, 0]])
    step = jax.jit(env.step)
    s = s0
    for _ in range(n):
        s = step(s, params, dp)
    for _ in range(20):
        s = step(s, params, jnp.zeros((2, 3)))
    p = np.asarray(env.points(s))
    # The ends came 30% closer: the object must leave the straight line (bend) ...
    assert np.ptp(p[:, 2]) - np.ptp(np.asarray(env.points(s0))[:, 2]) > 0.03
    # ... and must not stretch.
    assert _max_strain(env, s0, s) < 0.02


@pytest.mark.slow
def test_noise_and_dropout_have_the_configured_statistics(small_c_envs):
    env = small_c_envs["towel_folding"]
    params = env.default_params()._replace(noise_std=jnp.asarray(0.01), dropout_prob=jnp.asarray(0.3))
    s = env.initial_state()
    keys = jax.random.split(jax.random.key(7), 400)
    obs = jax.jit(jax.vmap(env.observe, in_axes=(None, None, 0)))(s, params, keys)
    err = np.asarray(obs.points - env.points(s)[None])
    n = err.size
    assert abs(err.mean()) < 4 * 0.01 / np.sqrt(n)
    assert abs(err.std() / 0.01 - 1) < 4 / np.sqrt(2 * n)
    frac = 1 - float(np.mean(np.asarray(obs.mask)))
    assert abs(frac - 0.3) < 4 * np.sqrt(0.3 * 0.7 / obs.mask.size)
    np.testing.assert_array_equal(obs.feedback_mask, obs.mask[:, np.asarray(env.feedback_idx)])
    np.testing.assert_array_equal(obs.feedback, obs.points[:, np.asarray(env.feedback_idx)])
    clean = env.observe(s, env.default_params()._replace(noise_std=jnp.asarray(0.0), dropout_prob=jnp.asarray(0.0)), keys[0])
    assert bool(jnp.all(clean.mask))
    np.testing.assert_allclose(clean.points, env.points(s), atol=0)


def test_observed_points_are_mujocos_flex_vertex_positions(small_c_envs):
    env = small_c_envs["plastic_sheet"]
    m = env.model
    d = mujoco.MjData(m)
    mujoco.mj_setState(m, d, np.asarray(env.physics0), backends.STATE_SPEC)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(np.asarray(env.points(env.initial_state())), d.flexvert_xpos, atol=1e-12)


def test_a_non_finite_world_is_flagged_and_frozen_while_others_run_on(small_c_envs):
    env = small_c_envs["plastic_sheet"]
    p = _batch(env.default_params())
    s = _batch(env.initial_state())
    bad = s.physics.at[1, env.layout.qvel + 3].set(jnp.nan)
    s = s._replace(physics=bad)
    dp = jnp.array([[0.003, 0.0, 0.0], [-0.003, 0.0, 0.0]])
    step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, None)))
    s1 = step(s, p, dp)
    s2 = step(s1, p, dp)
    assert s2.failed.tolist() == [False, True]
    np.testing.assert_array_equal(np.asarray(s2.physics[1]), np.asarray(bad[1]))  # frozen
    np.testing.assert_array_equal(np.asarray(s2.grippers[1]), np.asarray(s.grippers[1]))
    alone = env.step(env.step(env.initial_state(), env.default_params(), dp), env.default_params(), dp)
    np.testing.assert_allclose(np.asarray(s2.physics[0]), np.asarray(alone.physics), atol=1e-12)


@pytest.mark.slow
def test_goals_are_random_by_seed_and_reached_by_the_scripted_motion(small_c_envs):
    env = small_c_envs["rolled_towel"]
    p = env.default_params()
    g1 = env.reset(jax.random.key(1), p).goal_points
    g2 = env.reset(jax.random.key(2), p).goal_points
    assert float(jnp.max(jnp.abs(g1 - g2))) > 1e-3
    np.testing.assert_allclose(env.reset(jax.random.key(1), p).goal_points, g1, atol=0)
    # Without motion the goal is the start: the goal is a state the env actually visits.
    still = env.reset(jax.random.key(1), p._replace(goal_magnitude=jnp.asarray(0.0), goal_scale=jnp.asarray(0.0)))
    start_fb = env.points(env.initial_state())[jnp.asarray(env.feedback_idx)]
    np.testing.assert_allclose(still.goal_points, start_fb, atol=2e-3)
    assert float(jnp.max(jnp.linalg.norm(g1 - start_fb, axis=-1))) > 0.01


def test_bad_action_shape_raises_a_clear_error(small_c_envs):
    env = small_c_envs["rolled_towel"]
    with pytest.raises(ValueError, match=r"dp must be \(n_grippers, 3\)"):
        env.step(env.initial_state(), env.default_params(), jnp.zeros((3,)))


def test_unknown_scene_and_override_raise_clear_errors():
    with pytest.raises(KeyError, match="registered"):
        sim.load("no_such_scene")
    with pytest.raises(TypeError, match="valid keys"):
        sim.load("rolled_towel", nonsense=1)
    with pytest.raises(ValueError, match="backend"):
        sim.load("rolled_towel", backend="gpu")


@pytest.mark.slow
def test_feature_kwargs_build_the_features_layers_specs(rollouts):
    """Cross-layer check (tests only; sim never imports features): the env's feature name and
    kwargs make a valid spec whose features of the observed feedback points are finite."""
    from fogpr_jax import features

    for name, (env, s0, s, pts) in rollouts.items():
        spec = features.make_spec(env.feature, **env.feature_kwargs)
        obs = env.observe(jax.tree.map(lambda x: x[0], s), env.default_params(), jax.random.key(0))
        x, valid = features.compute(spec, obs.feedback, obs.feedback_mask)
        assert bool(valid), name
        assert x.ndim == 1 and x.size > 0 and bool(jnp.all(jnp.isfinite(x))), name


def test_sample_params_draws_the_named_fields_in_range_and_copies_the_rest(small_c_envs):
    env = small_c_envs["plastic_sheet"]
    base = env.default_params()
    pb = sim.sample_params(base, jax.random.key(0), 500, young_scale=(0.5, 2.0), noise_std=(0.0, 0.01))
    y = np.asarray(pb.young_scale)
    assert y.shape == (500,) and y.min() >= 0.5 and y.max() <= 2.0
    assert abs(y.mean() - 1.25) < 4 * 1.5 / np.sqrt(12 * 500)
    np.testing.assert_array_equal(np.asarray(pb.mass_scale), np.full(500, float(base.mass_scale)))
    with pytest.raises(TypeError, match="unknown EnvParams"):
        sim.sample_params(base, jax.random.key(0), 2, stiffness=(1, 2))


def test_true_feedback_is_the_noise_free_observation(small_c_envs):
    env = small_c_envs["peg_in_hole_unstretchable"]
    s = env.initial_state()
    p = env.default_params()._replace(noise_std=jnp.asarray(0.0), dropout_prob=jnp.asarray(0.0))
    np.testing.assert_array_equal(env.true_feedback(s, p), env.observe(s, p, jax.random.key(0)).feedback)
    noisy = env.observe(s, p._replace(noise_std=jnp.asarray(0.01)), jax.random.key(0)).feedback
    assert float(jnp.max(jnp.abs(noisy - env.true_feedback(s)))) > 1e-3


def test_the_table_stops_a_gripper_at_the_floor_and_the_steps_are_counted(small_c_envs, small):
    env = small_c_envs["towel_folding"]  # the towel lies on the table, grippers at its height
    floor = env.config.gripper_floor
    s = env.initial_state()
    assert floor is not None and bool(jnp.all(s.grippers[:, 2] > floor))
    step = jax.jit(lambda s, a: env.step(s, env.default_params(), a))
    down = jnp.asarray([[0.003, 0.0, -0.004], [0.0, 0.0, 0.001]])
    z0, x0 = s.grippers[:, 2], s.grippers[0, 0]
    n_cut = 0
    for _ in range(4):
        n_cut += int(bool(s.grippers[0, 2] - 0.004 < floor))
        s = step(s, down)
    np.testing.assert_allclose(s.grippers[0, 2], floor, atol=1e-12)  # held at the floor
    np.testing.assert_allclose(s.grippers[0, 0], x0 + 4 * 0.003, atol=1e-12)  # the rest of the move stands
    np.testing.assert_allclose(s.grippers[1, 2], z0[1] + 4 * 0.001, atol=1e-12)  # the other is free
    assert int(s.n_floored) == n_cut >= 3
    free = sim.load("towel_folding", backend="c", gripper_floor=None, **small("towel_folding"))
    s = free.initial_state()
    for _ in range(4):
        s = free.step(s, free.default_params(), down)
    assert float(s.grippers[0, 2]) < floor and int(s.n_floored) == 0


def test_gap_bound_cuts_only_the_approach_past_it():
    # Random pairs of moves against the rule's own algebra: no gripper moves farther than it
    # was told, the part of each move off the line between them stands, a cut pair closes to
    # the bound along that line, an uncut pair is left bit for bit.
    from fogpr_jax.sim.env import _keep_gap

    rng = np.random.default_rng(0)
    min_gap, n_cut = 0.15, 0
    for _ in range(200):
        g = rng.normal(size=(2, 3)) * 0.1
        dist = np.linalg.norm(g[1] - g[0])
        dp = rng.normal(size=(2, 3)) * 0.03
        new, cut = _keep_gap(jnp.asarray(g), jnp.asarray(dp), min_gap)
        new, cut = np.asarray(new), bool(cut)
        u = (g[1] - g[0]) / dist
        assert np.all(np.linalg.norm(new, axis=1) <= np.linalg.norm(dp, axis=1) + 1e-15)
        off = lambda v: v - np.outer(v @ u, u)  # noqa: E731
        np.testing.assert_allclose(off(new), off(dp), atol=1e-15)
        closing = lambda v: v[0] @ u - v[1] @ u  # noqa: E731
        if cut:
            n_cut += 1
            np.testing.assert_allclose(closing(new), max(dist - min_gap, 0.0), atol=1e-14)
        else:
            np.testing.assert_array_equal(new, dp)
            assert closing(dp) <= max(dist - min_gap, 0.0) + 1e-15
    assert 20 < n_cut < 180


def test_the_grippers_stop_at_the_gap_bound_and_the_steps_are_counted(small):
    kw = small("plastic_sheet")
    free = sim.load("plastic_sheet", backend="c", **kw)
    s = free.initial_state()
    gap0 = float(jnp.linalg.norm(s.grippers[1] - s.grippers[0]))
    bound = gap0 - 0.012
    env = sim.load("plastic_sheet", backend="c", gripper_min_gap=bound, **kw)
    u = (s.grippers[1] - s.grippers[0]) / gap0
    toward = jnp.stack([u * 0.004, -u * 0.004 + jnp.asarray([0.0, 0.0, 0.002])])
    sb, sf = env.initial_state(), s
    for _ in range(4):
        sb = env.step(sb, env.default_params(), toward)
        sf = free.step(sf, free.default_params(), toward)
    gap_b = float(jnp.linalg.norm(sb.grippers[1] - sb.grippers[0]))
    gap_f = float(jnp.linalg.norm(sf.grippers[1] - sf.grippers[0]))
    assert gap_f < gap0 - 0.03 and int(sf.n_gapped) == 0  # 8 mm per step closer without it
    assert bound - 1e-4 <= gap_b <= bound + 1e-3  # at the bound (the lift adds ~1e-4)
    assert int(sb.n_gapped) == 3  # steps 2-4 were cut, the first fitted
    # The lift stands, up to the cut's share of it once the line between the grippers tilts.
    np.testing.assert_allclose(sb.grippers[1, 2] - s.grippers[1, 2], 4 * 0.002, atol=5e-4)


def test_the_plastic_sheet_held_still_comes_to_rest():
    # The full-size sheet bent 10 cm and then held still must settle: at 5 ms physics steps it
    # kept swinging by itself (centroid x std 0.13 mm over 10 s, not decaying; in closed loop
    # up to 2 mm with the grippers still), a self-sustained oscillation of the integrator, not
    # of the sheet. The scene's 2.5 ms x 40 (the same 0.1 s control step) settles it.
    env = sim.load("plastic_sheet", backend="c")
    step = jax.jit(lambda s, a: env.step(s, env.default_params(), a))
    s = env.initial_state()
    bend = jnp.asarray([[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0]]) / 20
    cen = []
    for t in range(150):
        s = step(s, bend if t < 20 else jnp.zeros((2, 3)))
        cen.append(np.asarray(env.true_feedback(s)).mean(0))
    cen = np.asarray(cen)
    assert not bool(s.failed)
    assert float(np.std(cen[100:, 0])) < 2e-5  # m
    assert float(np.max(np.abs(np.diff(cen[100:], axis=0)))) < 2e-5


def _towel_hold_drift(**overrides):
    """Largest point drift [m] over the last 50 of 70 held steps after a goal fold (seed 0)."""
    env = sim.load("towel_folding", backend="c", **overrides)
    p = env.default_params()

    @jax.jit
    def run():
        def st(s, a):
            s = env.step(s, p, a)
            return s, env.true_feedback(s, p)

        end, _ = jax.lax.scan(st, env.initial_state(), env.goal_actions(jax.random.key(0), p))
        fin, xs = jax.lax.scan(st, end, jnp.zeros((70, env.n_grippers, 3)))
        return jnp.max(jnp.linalg.norm(xs[-1] - xs[20], axis=-1)), fin.failed

    drift, failed = run()
    assert not bool(failed)
    return float(drift)


def test_the_folded_towel_held_still_stays_where_it_was_left():
    # With MuJoCo's default (pyramidal) friction cone the soft contacts let the towel lying on
    # the table creep away under the flap's push, steadily (~0.07 mm per step, for as long as
    # the grippers hold): a goal recorded after the fold was a snapshot of a moving towel. The
    # scene's elliptic cone with impratio 100 makes the table's static friction nearly rigid.
    shipped = _towel_hold_drift()
    creeping = _towel_hold_drift(cone="pyramidal", impratio=1.0)
    assert shipped < 1e-3, shipped
    assert creeping > 2e-3, creeping


def test_the_friction_cone_option_is_checked_and_absent_at_mujocos_defaults():
    from fogpr_jax.sim import scenes

    assert "cone=" not in scenes._base_xml(scenes.default_config("rolled_towel"))
    assert 'cone="elliptic"' in scenes._base_xml(scenes.default_config("towel_folding"))
    with pytest.raises(ValueError, match="cone must be"):
        scenes._base_xml(scenes.default_config("rolled_towel", cone="round"))
    with pytest.raises(ValueError, match="impratio must be"):
        scenes._base_xml(scenes.default_config("rolled_towel", impratio=0.5))


@pytest.mark.parametrize("w", [0.0, 0.5, 1.0])
def test_the_demonstration_follows_the_goals_motion_by_demo_goal(small, w):
    # demo_goal mixes the demonstration's total motion: 0 its own key's scripted motion (not
    # toward the goal), 1 the goal's own motion (reset's key), in between the blend.
    from fogpr_jax import gp, rollout

    env = sim.load("towel_folding", backend="c", feature="point_positions", **small("towel_folding"))
    model = gp.make("linear", dim_x=9, dim_y=6)
    ro = rollout.make_rollout(env, model, n_steps=4, tol=5e-3, success_window=1)
    p = ro.default_params()
    p = p._replace(ctrl=p.ctrl._replace(demo_steps=3, demo_scale=0.05, demo_goal=w))
    key = jax.random.key(3)
    _, tr = jax.jit(ro.run)(p, key)
    k_reset, _, _, k_demo = jax.random.split(key, 4)
    total = lambda k: np.asarray(jnp.sum(env.goal_actions(k, p.env), axis=0))  # noqa: E731
    want = 0.05 * ((1 - w) * total(k_demo) + w * total(k_reset)) / 3
    assert np.abs(want).max() < env.max_step  # no speed cut in the way
    for t in range(3):
        np.testing.assert_allclose(np.asarray(tr.dp)[t], want.reshape(-1), rtol=1e-12, atol=1e-15)
