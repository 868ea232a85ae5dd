"""Differential IK on MJX: Jacobians vs MuJoCo C, reaching, clamps, jit/vmap/scan, x64 boundary."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from fogpr_jax.sim import ik, yumi

N_STEPS = 60
B = 4  # one batch size for every servo run: one compile per dtype
ATOL64 = 1e-9


@pytest.fixture(scope="module")
def setup():
    m = mujoco.MjModel.from_xml_string(yumi.mjcf())
    return m, mjx.put_model(m), ik.make(m)


@pytest.fixture(scope="module")
def kin_batch(setup):
    _, mm, robot = setup
    return jax.jit(jax.vmap(lambda q: ik._kin(robot, mm, q)))


@pytest.fixture(scope="module")
def step_batch(setup):
    _, mm, robot = setup
    return jax.jit(jax.vmap(lambda q, dp, p: ik.step(robot, mm, q, dp, p), in_axes=(0, 0, None)))


@pytest.fixture(scope="module")
def servo(setup):
    """A jitted scan of IK steps towards fixed goals (proportional δp, capped at 2 cm/step),
    holding the orientations R_goal."""
    _, mm, robot = setup

    def run(q0, goal, R_goal, params):
        def body(q, _):
            tcp = ik.tcp_positions(robot, mm, q)
            dp = goal - tcp
            n = jnp.linalg.norm(dp, axis=-1, keepdims=True)
            dp = dp * jnp.minimum(1.0, 0.02 / jnp.maximum(n, 1e-12))
            q_new, tcp_new = ik.step(robot, mm, q, dp, params, R_hold=R_goal)
            return q_new, (q_new, tcp_new)

        return jax.lax.scan(body, q0, None, length=N_STEPS)

    return jax.jit(jax.vmap(run, in_axes=(0, 0, 0, None)))


def _home_R(m, dtype=np.float64):
    return np.tile(_c_kin(m, yumi.home_qpos())[1], (B, 1, 1, 1)).astype(dtype)


def _c_kin(m, q):
    d = mujoco.MjData(m)
    d.qpos[yumi.arm_qpos_adr(m)] = q
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    dof = np.array([m.jnt_dofadr[m.joint(n).id] for n in yumi.ARM_JOINTS]).reshape(2, 7)
    p, R, Jp, Jr = [], [], [], []
    for k, s in enumerate(yumi.TCP_SITES):
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        mujoco.mj_jacSite(m, d, jp, jr, m.site(s).id)
        p.append(d.site(s).xpos.copy())
        R.append(d.site(s).xmat.reshape(3, 3).copy())
        Jp.append(jp[:, dof[k]])
        Jr.append(jr[:, dof[k]])
        # the other arm's joints do not move this TCP
        assert np.all(jp[:, dof[1 - k]] == 0)
    return [np.array(x) for x in (p, R, Jp, Jr)]


@pytest.mark.slow
def test_mjx_kinematics_and_jacobians_match_mujoco_c(setup, kin_batch, rng):
    m, _, _ = setup
    Q = rng.uniform(yumi.JOINT_LOWER, yumi.JOINT_UPPER, size=(6, 14))
    out = [np.asarray(x) for x in kin_batch(jnp.asarray(Q))]
    assert out[0].dtype == np.float64
    for i, q in enumerate(Q):
        for got, want in zip(out, _c_kin(m, q)):
            np.testing.assert_allclose(got[i], want, atol=ATOL64)


@pytest.mark.slow
def test_ik_reaches_reachable_targets_holding_orientation(setup, servo, rng):
    m, mm, robot = setup
    # reachable by construction: TCP poses of configurations near home, inside the limits
    lo, hi = np.array(robot.lower), np.array(robot.upper)
    q_goal = np.clip(yumi.home_qpos() + rng.uniform(-0.3, 0.3, size=(B, 14)), lo + 0.05, hi - 0.05)
    poses = [_c_kin(m, q) for q in q_goal]
    goal = np.stack([p[0] for p in poses])
    R_goal = np.stack([p[1] for p in poses])
    q0 = np.tile(yumi.home_qpos(), (B, 1))
    qs, (qtraj, tcptraj) = servo(jnp.asarray(q0), jnp.asarray(goal), jnp.asarray(R_goal),
                                 ik.IKParams())
    qs = np.asarray(qs)
    assert np.linalg.norm(goal - np.asarray(yumi.HOME_TCP), axis=-1).max() > 0.05  # real motion
    for b in range(B):
        p, R, _, _ = _c_kin(m, qs[b])  # checked in MuJoCo C, not with the IK's own FK
        np.testing.assert_allclose(p, goal[b], atol=2e-3)
        np.testing.assert_allclose(np.asarray(tcptraj)[b, -1], p, atol=ATOL64)
        for k in range(2):  # orientation reached: angle between goal and final frames < 0.5 deg
            ang = np.arccos(np.clip((np.trace(R_goal[b, k].T @ R[k]) - 1) / 2, -1, 1))
            assert np.rad2deg(ang) < 0.5


@pytest.mark.slow
def test_one_step_moves_by_dp_and_keeps_the_current_orientation(setup, step_batch, rng):
    m, _, _ = setup
    Q = yumi.home_qpos() + rng.uniform(-0.3, 0.3, size=(B, 14))
    DP = rng.uniform(-0.01, 0.01, size=(B, 2, 3))
    qn, tcp = step_batch(jnp.asarray(Q), jnp.asarray(DP), ik.IKParams())
    for b in range(B):
        p0, R0, _, _ = _c_kin(m, Q[b])
        p1, R1, _, _ = _c_kin(m, np.asarray(qn[b]))
        # 4 damped iterations: sub-mm where the wrist is near-singular, ~1e-15 elsewhere
        np.testing.assert_allclose(p1, p0 + DP[b], atol=5e-4)
        np.testing.assert_allclose(np.asarray(tcp[b]), p1, atol=ATOL64)
        np.testing.assert_allclose(R1, R0, atol=1e-3)


@pytest.mark.slow
def test_unreachable_targets_keep_joints_inside_limits_and_speed(setup, servo):
    robot = setup[2]
    params = ik.IKParams(speed_scale=0.5)
    q0 = np.tile(yumi.home_qpos(), (B, 1))
    goal = np.array([[[1.5, 1.0, 1.2], [1.5, -1.0, 1.2]], [[-1.0, 0.8, -0.5], [0.3, 0.0, 2.0]],
                     [[0.4, 2.0, 0.2], [0.4, -2.0, 0.2]], [[0.4, -1.0, -1.0], [0.0, 0.5, -1.5]]])
    m, _, _ = setup
    _, (qtraj, tcp) = servo(jnp.asarray(q0), jnp.asarray(goal), jnp.asarray(_home_R(m)), params)
    qtraj = np.concatenate([q0[:, None], np.asarray(qtraj)], axis=1)  # (B, T+1, 14)
    assert np.all(np.isfinite(qtraj))
    lo, hi = np.array(robot.lower), np.array(robot.upper)
    assert np.all(qtraj >= lo - 1e-12) and np.all(qtraj <= hi + 1e-12)
    dq_max = np.array(robot.vel_max) * params.speed_scale * params.dt
    assert np.all(np.abs(np.diff(qtraj, axis=1)) <= dq_max + 1e-12)
    # the goals are beyond the 0.56 m reach: the TCPs stop short of them
    assert np.all(np.linalg.norm(np.asarray(tcp)[:, -1] - goal, axis=-1) > 0.3)
    # and some joint ran into a limit (the clamp was exercised)
    assert np.any(np.isclose(qtraj, lo) | np.isclose(qtraj, hi))


@pytest.mark.slow
def test_jit_of_one_and_vmap_of_many_agree(setup, step_batch, rng):
    _, mm, robot = setup
    Q = yumi.home_qpos() + rng.uniform(-0.2, 0.2, size=(B, 14))
    DP = rng.uniform(-0.01, 0.01, size=(B, 2, 3))
    params = ik.IKParams()
    qb, tb = step_batch(jnp.asarray(Q), jnp.asarray(DP), params)
    one = jax.jit(lambda q, dp: ik.step(robot, mm, q, dp, params))
    for b in range(B):
        q1, t1 = one(Q[b], DP[b])
        np.testing.assert_allclose(qb[b], q1, atol=ATOL64)
        np.testing.assert_allclose(tb[b], t1, atol=ATOL64)


@pytest.mark.slow
def test_params_vmap_sweeps_without_recompiling(setup, rng):
    _, mm, robot = setup
    q = jnp.asarray(yumi.home_qpos())
    dp = jnp.asarray(rng.uniform(-0.03, 0.03, size=(2, 3)))
    sweep = jax.jit(jax.vmap(lambda p: ik.step(robot, mm, q, dp, p)))
    ps = ik.IKParams(damping=jnp.array([0.01, 0.1]), rot_weight=jnp.array([0.3, 0.3]),
                     speed_scale=jnp.array([1.0, 0.05]), dt=jnp.array([0.05, 0.05]),
                     iterations=jnp.array([4, 4]), limit_margin=jnp.array([0.0, 0.0]),
                     posture_gain=jnp.array([0.2, 0.2]))
    qs, _ = sweep(ps)
    # the 0.05 speed scale bound holds in the second member only
    dq = np.abs(np.asarray(qs) - np.asarray(q))
    assert np.all(dq[1] <= np.array(robot.vel_max) * 0.05 * 0.05 + 1e-12)
    assert np.any(dq[0] > np.array(robot.vel_max) * 0.05 * 0.05)


@pytest.mark.parametrize("dtype", [jnp.float64, jnp.float32])
@pytest.mark.slow
def test_scan_carry_keeps_the_dtype_of_q_under_x64(setup, servo, dtype):
    assert jax.config.read("jax_enable_x64")
    q0 = jnp.tile(jnp.asarray(yumi.home_qpos(), dtype), (B, 1))
    goal = jnp.tile(jnp.asarray(yumi.HOME_TCP, dtype) + 0.05, (B, 1, 1))
    R = jnp.asarray(_home_R(setup[0], dtype))
    q, (qt, tcp) = servo(q0, goal, R, ik.IKParams())
    assert q.dtype == dtype and qt.dtype == dtype and tcp.dtype == dtype
    np.testing.assert_allclose(np.asarray(tcp)[:, -1], np.asarray(goal), atol=3e-3)


def test_bad_inputs_raise_clear_errors(setup):
    m, mm, robot = setup
    with pytest.raises(ValueError, match=r"q must be \(14,\)"):
        ik.step(robot, mm, jnp.zeros(7), jnp.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"dp must be \(2, 3\)"):
        ik.step(robot, mm, jnp.zeros(14), jnp.zeros(3))
    other = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><joint/><geom size='.1'/>"
                                           "</body></worldbody></mujoco>")
    with pytest.raises(ValueError, match="nq"):
        ik.tcp_positions(robot, mjx.put_model(other), jnp.zeros(14))
    with pytest.raises(ValueError, match="prefix"):
        ik.make(other)


def test_make_finds_the_prefix_of_an_attached_robot(setup):
    m, _, robot = setup
    scene = mujoco.MjSpec()
    scene.worldbody.add_body(name="box").add_geom(size=[0.1, 0.1, 0.1])
    yumi.attach(scene, prefix="bot_", pos=(0.0, 0.0, 0.0))
    ms = scene.compile()
    rs = ik.make(ms)
    assert rs.prefix == "bot_"
    assert ms.joint("bot_left_joint_1").qposadr[0] == rs.qpos_adr[0]
    assert rs.site_ids == tuple(ms.site("bot_" + s).id for s in yumi.TCP_SITES)
    assert rs.lower == robot.lower and rs.upper == robot.upper


def test_home_pose_is_far_from_singular(setup):
    m, _, _ = setup
    _, _, Jp, Jr = _c_kin(m, yumi.home_qpos())
    for k in range(2):
        J = np.concatenate([Jp[k], ik.IKParams().rot_weight * Jr[k]])  # (6, 7) task Jacobian
        assert np.linalg.svd(J, compute_uv=False).min() > 0.1  # >> damping 0.02
