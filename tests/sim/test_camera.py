"""Tests for fogpr_jax/sim/camera.py: the depth camera against MuJoCo's own renderer."""

import inspect
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from fogpr_jax import config as config_lib
from fogpr_jax import experiment, sim
from fogpr_jax.features import TrackerParams, tracker_init, tracker_step
from fogpr_jax.sim import backends, camera, scenes, yumi


def _headless_gl() -> None:
    """MuJoCo's renderer on EGL when no display is set: mujoco was imported (by the package)
    before MUJOCO_GL could be set here, and its default (GLFW) needs X11. OSMesa is not
    installed on the CI machine; EGL works headless."""
    from mujoco.rendering.classic import gl_context

    if getattr(gl_context, "_MUJOCO_GL", "") in ("egl", "osmesa") or os.environ.get("DISPLAY"):
        return
    from mujoco.egl import GLContext

    gl_context.GLContext = GLContext


_headless_gl()

# Small scenes: a coarse towel that the scripted goal motion folds over itself (every vertex a
# feedback point, as with the towel's histogram feature), a flat sheet.
TOWEL = dict(count=(5, 5), spacing=0.06, substeps=20, goal_steps=8, goal_settle=2, max_step=0.03,
             settle_time=0.2, feature="extended_fpfh")
SHEET = dict(count=(5, 5), substeps=5, goal_steps=2, goal_settle=1, settle_time=0.1)


@pytest.fixture(scope="module")
def towel():
    return sim.load("towel_folding", sensor="camera", **TOWEL)


@pytest.fixture(scope="module")
def sheet():
    return sim.load("plastic_sheet", sensor="camera", **SHEET)


@pytest.fixture(scope="module")
def observe(sheet):
    """``observe(state, key, camera_params) -> Obs`` through the sheet's camera (one compile)."""
    p = sheet.default_params()
    return jax.jit(lambda s, k, cp: sheet.observe(s, p, k, camera=cp))


@pytest.fixture(scope="module")
def view(sheet):
    """``view(state, key, camera_params) -> CameraObs`` of the sheet (one compile for all)."""
    return jax.jit(lambda s, k, cp: camera.sense_env(sheet, s, k, cp))


class _MjDepth:
    """MuJoCo's renderer at the camera's pose, intrinsics and buffer size (depth along the axis)."""

    def __init__(self, model, cam: camera.Camera):
        c = cam.config
        self.model = model
        model.vis.global_.fovy = c.fovy
        # MuJoCo draws a 2-D flex flex_radius in front of and behind its mid-surface (a collision
        # margin, not the cloth's thickness); the camera draws the mid-surface: compare surfaces.
        model.flex_radius[:] = 1e-6
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        R, t = np.asarray(cam.params.R), np.asarray(cam.params.t)
        self.cam.lookat[:] = t + c.distance * R[:, 2]
        self.cam.distance, self.cam.azimuth, self.cam.elevation = c.distance, c.azimuth, c.elevation
        H, W = cam.buffer_shape
        self.r = mujoco.Renderer(model, H, W)
        self.r.enable_depth_rendering()
        self.data = mujoco.MjData(model)

    def depth(self, d=None):
        self.r.update_scene(self.data if d is None else d, self.cam)
        return self.r.render().copy()

    def close(self):
        self.r.close()


def _scene_data(env, state, data):
    m = env.model
    mujoco.mj_setState(m, data, np.asarray(state.physics, np.float64), backends.STATE_SPEC)
    data.mocap_pos[env.info.gripper_mocap] = np.asarray(state.grippers)
    for n in scenes.PEG_NAMES:  # goal markers, not drawn by the camera
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) >= 0:
            data.mocap_pos[m.body_mocapid[m.body(n).id]] = (0.0, 0.0, -5.0)
    mujoco.mj_forward(m, data)


def _visible_in(depth_img, view, cam):
    """The camera's visibility rule applied to another depth image (same pixels)."""
    c = cam.config
    H, W = depth_img.shape
    uv, z = np.asarray(view.uv), np.asarray(view.z)
    j = np.clip(np.floor(uv[:, 0] * W / c.width).astype(int), 0, W - 1)
    i = np.clip(np.floor(uv[:, 1] * H / c.height).astype(int), 0, H - 1)
    inside = (z > c.near) & (uv[:, 0] >= 0) & (uv[:, 0] < c.width) & (uv[:, 1] >= 0) & (uv[:, 1] < c.height)
    return inside & (z <= depth_img[i, j] + c.depth_tol)


@pytest.mark.slow
def test_visibility_agrees_with_mujoco_renderer_over_a_scripted_folding_motion(towel):
    env = towel
    p = env.default_params()
    acts = env.goal_actions(jax.random.key(3), p)
    step = jax.jit(env.step)
    sense = jax.jit(lambda s, k: camera.sense_env(env, s, k))
    ref = _MjDepth(env.model, env.camera)
    s = env.initial_state()
    agree, n, lost, depth_err, clipped = 0, 0, 0, [], 0
    try:
        for t in range(len(acts) + 1):
            view = sense(s, jax.random.key(t))
            _scene_data(env, s, ref.data)
            dm = ref.depth()
            ours = np.asarray(view.visible)
            agree += int(np.sum(ours == _visible_in(dm, view, env.camera)))
            n += ours.size
            lost += int(np.sum(~ours))
            mine = np.asarray(view.depth)
            both = np.isfinite(mine) & (dm < 10.0)
            depth_err.append(np.abs(mine - dm)[both])
            clipped += int(view.n_clipped)
            if t < len(acts):
                s = step(s, p, acts[t])
    finally:
        ref.close()
    assert agree / n >= 0.95, f"visibility agrees on {agree}/{n}"
    # Not a trivial agreement: the fold and the grippers hide a share of the points.
    assert 0.05 * n < lost < 0.7 * n, f"{lost}/{n} lost"
    assert float(np.median(np.concatenate(depth_err))) < 1e-3
    assert clipped == 0


@pytest.mark.slow
def test_yumi_links_and_grippers_hide_the_cloth_as_in_mujocos_render(sheet):
    """The robot drawn at its home pose in the sheet scene against MuJoCo's render of the same
    scene with the YuMi attached at the same placement (torso included there)."""
    from mujoco import mjx

    from fogpr_jax.sim import ik
    from fogpr_jax.sim.robot import KinematicRobot, _yaw

    env = sheet
    rm = mujoco.MjModel.from_xml_string(yumi.mjcf())
    # The YuMi placed as make_robot does (yaw aligning its arms with the grippers), at home.
    R = _yaw(np.pi / 2)
    p_home = np.asarray(yumi.HOME_TCP)
    t = env.info.gripper_home.mean(0) - R @ p_home.mean(0)
    rb = KinematicRobot(robot=ik.make(rm), mjx_model=mjx.put_model(rm), R=R, t=t, R_hold=np.eye(3)[None].repeat(2, 0),
                        q0=yumi.home_qpos(), ik_params=ik.IKParams(), reach_error=0.0)
    state = env.initial_state()
    # From overhead, as the grippers hold the edges from above.
    cam = camera.for_scene(env.model, env.info, np.asarray(env.points(state)), env.name,
                           {"elevation": -88.0, "distance": 0.6}, robot=rb)
    view = jax.jit(lambda s, q, k: camera.sense(cam, cam.params, k, env.points(s), s.grippers, q))(
        state, jnp.asarray(yumi.home_qpos()), jax.random.key(0))

    _, _, spec = scenes.build(env.config)
    child = mujoco.MjSpec.from_string(yumi.mjcf())
    for k in list(child.keys):
        child.delete(k)
    child.option.timestep, child.option.integrator = spec.option.timestep, spec.option.integrator
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R.ravel())
    spec.attach(child, prefix="yumi_", frame=spec.worldbody.add_frame(pos=t, quat=quat))
    m = spec.compile()
    d = mujoco.MjData(m)
    d.qpos[: env.model.nq] = np.asarray(state.physics)[env.layout.qpos : env.layout.qpos + env.model.nq]
    d.qpos[yumi.arm_qpos_adr(m, "yumi_")] = yumi.home_qpos()
    d.mocap_pos[env.info.gripper_mocap] = np.asarray(state.grippers)
    mujoco.mj_forward(m, d)
    ref = _MjDepth(m, cam)
    try:
        dm = ref.depth(d)
    finally:
        ref.close()
    ours = np.asarray(view.visible)
    theirs = _visible_in(dm, view, cam)
    assert np.mean(ours == theirs) >= 0.95
    assert 0 < np.sum(~theirs) < ours.size  # the YuMi's grippers hide the held edges
    # Where the arms are drawn (in front of the cloth and the table), the depths agree up to the
    # capsules' octagon (7.6 % of a 3-4.5 cm radius) and the half-resolution silhouettes.
    mine = np.asarray(view.depth)
    arm = np.isfinite(mine) & (mine < np.min(np.asarray(view.z)) - 0.02)
    assert arm.sum() > 100
    err = np.abs(mine - dm)[arm]
    assert np.median(err) < 3e-3 and np.mean(err < 0.01) > 0.9


def _camera_ray_point(cam, p, frac):
    t = np.asarray(cam.params.t)
    return t + frac * (np.asarray(p) - t)


def test_a_point_behind_a_gripper_is_lost_and_seen_again_when_it_moves_away(sheet, view):
    env = sheet
    s = env.initial_state()
    k = env.feedback_idx[len(env.feedback_idx) // 2]
    target = np.asarray(env.points(s))[k]
    cp = env.camera.params
    assert bool(view(s, jax.random.key(0), cp).visible[k])
    blocked = s._replace(grippers=s.grippers.at[0].set(_camera_ray_point(env.camera, target, 0.7)))
    v = view(blocked, jax.random.key(0), cp)
    assert not bool(v.visible[k])
    assert int(jnp.sum(~v.visible)) < env.n_points // 2  # a 2.4 cm box hides a few points, not all
    # Through the depth: the buffer at that point's pixel is the box's front, ~30 % nearer.
    z = float(v.z[k])
    i, j = (int(np.floor(float(v.uv[k, 1]) / 4)), int(np.floor(float(v.uv[k, 0]) / 4)))
    assert 0.6 * z < float(v.depth[i, j]) < 0.72 * z


def test_a_flat_unoccluded_sheet_loses_none_and_is_measured_to_half_a_pixel(sheet, view):
    env = sheet
    s = env.initial_state()
    s = s._replace(grippers=jnp.full_like(s.grippers, 5.0))  # grippers out of view
    quiet = env.camera.params._replace(sigma0=np.float64(0.0), sigma2=np.float64(0.0))
    v = view(s, jax.random.key(0), quiet)
    assert bool(jnp.all(v.visible)) and int(v.n_clipped) == 0
    true = np.asarray(env.points(s))
    R, t = np.asarray(quiet.R), np.asarray(quiet.t)
    Xt, Xo = (true - t) @ R, (np.asarray(v.points) - t) @ R
    np.testing.assert_allclose(Xo[:, 2], Xt[:, 2], atol=1e-12)  # no noise: the true depth
    half_px = 0.5 * Xt[:, 2] / float(quiet.fx)
    assert np.all(np.abs(Xo[:, :2] - Xt[:, :2]) <= half_px[:, None] + 1e-12)
    assert np.max(np.abs(Xo[:, :2] - Xt[:, :2])) > 0.3 * half_px.min()  # it is quantised


def test_depth_noise_std_follows_the_kinect_model_within_4_sigma(sheet, view):
    """Nguyen, Izadi & Lovell 2012: sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 [m], at two distances."""
    env = sheet
    s = env.initial_state()._replace(grippers=jnp.full((2, 3), 5.0))
    c = env.camera.config
    centre = tuple(np.asarray(env.camera.params.t) + c.distance * np.asarray(env.camera.params.R)[:, 2])
    for dist in (0.7, 1.6):
        cp = camera.params_from_config(c.replace(distance=dist, lookat=centre, lookat_offset=(0.0, 0.0, 0.0)))
        vs = [view(s, k, cp) for k in jax.random.split(jax.random.key(7), 300)]
        R, t = np.asarray(cp.R), np.asarray(cp.t)
        z_obs = np.stack([((np.asarray(v.points) - t) @ R)[:, 2] for v in vs])  # (keys, N)
        z = np.asarray(vs[0].z)
        assert np.all(np.asarray(vs[0].visible))
        sigma = 0.0012 + 0.0019 * (z - 0.4) ** 2
        r = ((z_obs - z) / sigma).ravel()
        n = r.size
        assert n >= 6000
        assert abs(r.mean()) < 4 / np.sqrt(n)
        assert abs(r.std() - 1.0) < 4 / np.sqrt(2 * n)


@pytest.mark.slow
def test_jit_and_vmap_agree_with_the_unbatched_call_over_worlds_and_camera_poses(sheet, observe):
    env = sheet
    p = env.default_params()
    s0 = env.initial_state()
    # Three worlds: grippers at home, and raised over the sheet (hiding part of it).
    shifts = jnp.asarray([[0.0, 0.0, 0.0], [0.05, 0.02, 0.03], [-0.03, 0.0, 0.06]])
    states = [s0._replace(grippers=s0.grippers + d) for d in shifts]
    c = env.camera.config
    centre = tuple(np.asarray(env.camera.params.t) + c.distance * np.asarray(env.camera.params.R)[:, 2])
    poses = [camera.params_from_config(c.replace(azimuth=a, lookat=centre, lookat_offset=(0.0, 0.0, 0.0)))
             for a in (-90.0, -60.0, -120.0)]
    keys = jax.random.split(jax.random.key(4), 3)
    # (Op by op, the first call compiles every primitive: ~20 s on a busy 2-core machine; the
    # plain call is checked on the rope, whose camera draws two boxes.)
    single = [observe(s, k, cp) for s, k, cp in zip(states, keys, poses)]
    S = jax.tree.map(lambda *a: jnp.stack(a), *states)
    CP = jax.tree.map(lambda *a: jnp.stack([jnp.asarray(x) for x in a]), *poses)
    batch = jax.jit(jax.vmap(lambda s, k, cp: env.observe(s, p, k, camera=cp)))(S, keys, CP)
    for b, o in enumerate(single):
        np.testing.assert_allclose(np.asarray(batch.points[b]), np.asarray(o.points), atol=1e-12)
        np.testing.assert_array_equal(np.asarray(batch.mask[b]), np.asarray(o.mask))
    assert not all(bool(jnp.all(o.mask)) for o in single)  # the raised grippers hide something
    assert len({np.asarray(o.mask).tobytes() for o in single}) > 1


def test_the_three_sensors_give_the_same_observation_to_the_tracker(sheet, observe):
    env = sheet
    p = env.default_params()._replace(noise_std=jnp.asarray(1e-3), dropout_prob=jnp.asarray(0.0))
    s = env.initial_state()
    key = jax.random.key(5)
    # "noisy" (the default of sim.load) is today's formula, key for key.
    k_n, _ = jax.random.split(key)
    x = env.points(s)
    noisy = env.observe(s, p, key, sensor="noisy")
    np.testing.assert_array_equal(np.asarray(noisy.points), np.asarray(x + 1e-3 * jax.random.normal(k_n, x.shape, x.dtype)))
    assert inspect.signature(sim.load).parameters["sensor"].default == "noisy"
    exact = env.observe(s, p, key, sensor="exact")
    np.testing.assert_array_equal(np.asarray(exact.points), np.asarray(x))
    assert bool(jnp.all(exact.mask))
    cam = observe(s, key, env.camera.params)  # the fixture env's own sensor: "camera"
    err = np.linalg.norm(np.asarray(cam.feedback - env.true_feedback(s)), axis=-1)
    assert np.all(err < 8e-3) and np.any(err > 0)
    for obs in (exact, noisy, cam):
        trk = tracker_init(env.n_feedback)
        trk, est, fresh = tracker_step(trk, TrackerParams(), obs.feedback, obs.feedback_mask)
        assert est.shape == (env.n_feedback, 3) and fresh.dtype == bool
        assert bool(jnp.all(jnp.isfinite(est)))


def test_the_rope_through_the_camera_hides_its_ends_in_the_grippers_plain_as_jitted():
    env = sim.load("synthetic", sensor="camera")
    p = env.default_params()
    s = env.reset(jax.random.key(0), p)
    o = jax.jit(env.observe)(s, p, jax.random.key(1))
    assert not bool(o.mask[0]) and not bool(o.mask[-1])  # the ends sit inside the grippers' boxes
    assert bool(jnp.all(o.mask[1:-1]))
    plain = env.observe(s, p, jax.random.key(1))  # op by op
    np.testing.assert_allclose(np.asarray(plain.points), np.asarray(o.points), atol=1e-12)
    np.testing.assert_array_equal(np.asarray(plain.mask), np.asarray(o.mask))
    assert env.observe(s, p, jax.random.key(1), sensor="exact").mask.all()


def test_unknown_sensors_and_bad_shapes_are_refused_with_what_to_do(sheet):
    env = sheet
    s, p = env.initial_state(), env.default_params()
    with pytest.raises(ValueError, match="sensor must be one of"):
        env.observe(s, p, jax.random.key(0), sensor="lidar")
    with pytest.raises(ValueError, match="sensor must be one of"):
        sim.load("synthetic", sensor="kinect")
    with pytest.raises(ValueError, match=r"points must be \(n_points, 3\)"):
        camera.sense(env.camera, env.camera.params, jax.random.key(0), jnp.zeros((3, 3)), s.grippers)
    with pytest.raises(TypeError, match="unknown camera setting"):
        camera.default_config("plastic_sheet", fov=60)
    with pytest.raises(ValueError, match="buffer"):
        camera.params_from_config(camera.CameraConfig(buffer_width=800, lookat=(0, 0, 0)))
    cfg = {"task": "synthetic", "env": {"sensor": "kinect"}}
    with pytest.raises(config_lib.ConfigError, match="env.sensor"):
        config_lib.resolve(cfg)
    spec = config_lib.resolve({"task": "synthetic", "env": {"sensor": "camera"}})
    assert experiment.build_env(spec.nested(spec.structural)).sensor == "camera"
