"""Tests for fogpr_jax/sim/robot.py: the kinematic YuMi moving a scene's grippers (vs MuJoCo C FK)."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from fogpr_jax import sim
from fogpr_jax.sim import yumi

pytestmark = pytest.mark.slow  # the robot's IK compiles for minutes


@pytest.fixture(scope="module")
def env(small):
    # 5 mm per 20 ms = 0.25 m/s, the default scenes' TCP speed (the YuMi's joint speeds allow it)
    return sim.load("rolled_towel", backend="c", robot=True, **{**small("rolled_towel"), "substeps": 10})


def _c_tcp_world(env, q):
    """TCP positions from MuJoCo C's kinematics of the YuMi MJCF, mapped into the scene."""
    m = mujoco.MjModel.from_xml_string(yumi.mjcf())
    d = mujoco.MjData(m)
    d.qpos[yumi.arm_qpos_adr(m)] = np.asarray(q)
    mujoco.mj_kinematics(m, d)
    p = np.stack([d.site(s).xpos for s in yumi.TCP_SITES])
    return p @ env.robot.R.T + env.robot.t


def test_robot_is_placed_so_its_tcps_hold_the_grippers_at_the_start(env):
    np.testing.assert_allclose(_c_tcp_world(env, env.robot.q0), env.info.gripper_home, atol=1e-6)
    s = env.initial_state()
    assert s.q.shape == (14,)
    np.testing.assert_allclose(np.asarray(s.grippers), env.info.gripper_home, atol=1e-12)


@pytest.fixture(scope="module")
def pushed(env):
    """200 control steps (1 m) driving both grippers away from the robot at max speed."""
    fwd = env.robot.R @ np.array([1.0, 0.0, 0.0])
    dp = jnp.asarray(np.stack([fwd, fwd]) * env.max_step)
    p = env.default_params()

    @jax.jit
    def run(s):
        return jax.lax.scan(lambda s, _: (env.step(s, p, dp), s.grippers), s, None, length=200)

    s, grips = run(env.initial_state())
    return fwd, s, np.asarray(grips)


def test_grippers_go_where_the_ik_reached_and_follow_reachable_commands(env, pushed):
    fwd, s, grips = pushed
    np.testing.assert_allclose(np.asarray(s.grippers), _c_tcp_world(env, s.q), atol=1e-5)
    # The first 5 steps (2.5 cm) are well inside the workspace: followed to 1 mm.
    moved = (grips[5] - grips[0]) @ fwd
    np.testing.assert_allclose(moved, 5 * env.max_step, atol=1e-3)


def test_the_robot_decides_reachability_and_keeps_joint_limits(env, pushed):
    fwd, s, grips = pushed
    total = (np.asarray(s.grippers) - grips[0]) @ fwd
    # 1 m commanded; the YuMi's arm reach is 0.559 m (ABB data sheet): it must stop short.
    assert np.all(total < 0.6), total
    lo, hi = np.array(env.robot.robot.lower), np.array(env.robot.robot.upper)
    q = np.asarray(s.q)
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
    assert not bool(s.failed) and np.all(np.isfinite(grips))
