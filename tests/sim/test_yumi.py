"""The YuMi MJCF: published kinematics and limits, home pose, position control, attach (MuJoCo C)."""

import math

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fogpr_jax.sim import yumi

# IRB 14000 published limits (deg), chain order of ABB axes 1, 2, 7, 3, 4, 5, 6.
PUBLISHED_DEG = [(-168.5, 168.5), (-143.5, 43.5), (-168.5, 168.5), (-123.5, 80.0),
                 (-290.0, 290.0), (-88.0, 138.0), (-229.0, 229.0)]
# Published joint placements (xyz, rpy) in the parent frame (yumi_description URDF).
H = math.pi / 2
CHAIN = [((0.03, 0.0, 0.1), (H, 0, 0)), ((-0.03, 0.17283, 0.0), (-H, 0, 0)),
         ((-0.04188, 0.0, 0.07873), (H, -H, 0)), ((0.0405, 0.16461, 0.0), (-H, 0, 0)),
         ((-0.027, 0.0, 0.10039), (H, 0, 0)), ((0.027, 0.029, 0.0), (-H, 0, 0))]
SHOULDER = {"left": ((0.05355, 0.0725, 0.41492), (0.9781, -0.5716, 2.3180)),
            "right": ((0.05355, -0.0725, 0.41492), (-0.9795, -0.5682, -2.3155))}


def _T(xyz, rpy):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()  # scipy 'xyz' = URDF fixed-axis rpy
    T[:3, 3] = xyz
    return T


def _Rz(a):
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", a).as_matrix()
    return T


def urdf_tcp(side, q7):
    """Independent forward kinematics from the published table: TCP pose (4, 4)."""
    T = _T(*SHOULDER[side]) @ _Rz(q7[0])
    for (xyz, rpy), qi in zip(CHAIN, q7[1:]):
        T = T @ _T(xyz, rpy) @ _Rz(qi)
    T = T @ _T((0, 0, 0.007), (0, 0, math.pi))  # flange -> gripper base
    return T @ _T((0, 0, yumi.TCP_OFFSET - 0.007), (0, 0, 0))


@pytest.fixture(scope="module")
def model():
    return mujoco.MjModel.from_xml_string(yumi.mjcf())


def _set_arm(m, d, q):
    d.qpos[yumi.arm_qpos_adr(m)] = q
    mujoco.mj_kinematics(m, d)


def test_mjcf_has_14_arm_joints_with_published_limits(model):
    assert model.nu == 16 and model.nmeshvert == 0
    hinge = [model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    assert tuple(hinge) == yumi.ARM_JOINTS
    for side, names in (("left", yumi.LEFT_ARM_JOINTS), ("right", yumi.RIGHT_ARM_JOINTS)):
        rng = np.rad2deg(np.array([model.joint(n).range for n in names]))
        np.testing.assert_allclose(rng, PUBLISHED_DEG, atol=1e-6)
        assert all(model.jnt_limited[model.joint(n).id] for n in names)
    for n in yumi.LEFT_GRIPPER_JOINTS + yumi.RIGHT_GRIPPER_JOINTS:
        np.testing.assert_allclose(model.joint(n).range, [0.0, 0.025])
    # only primitives
    assert set(int(t) for t in model.geom_type) <= {int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_BOX)}


def test_tcp_matches_forward_kinematics_of_the_published_table(model, rng):
    d = mujoco.MjData(model)
    lo, hi = yumi.JOINT_LOWER, yumi.JOINT_UPPER
    for _ in range(5):
        q = rng.uniform(lo, hi)
        _set_arm(model, d, q)
        for k, side in enumerate(("left", "right")):
            T = urdf_tcp(side, q[7 * k:7 * k + 7])
            site = d.site(f"{side}_tcp")
            np.testing.assert_allclose(site.xpos, T[:3, 3], atol=1e-9)
            np.testing.assert_allclose(site.xmat.reshape(3, 3), T[:3, :3], atol=1e-9)


def test_home_pose_puts_grippers_in_front_pointing_down(model):
    q0 = yumi.home_qpos()
    assert q0.shape == (14,)
    assert np.all(q0 > yumi.JOINT_LOWER + 0.1) and np.all(q0 < yumi.JOINT_UPPER - 0.1)
    d = mujoco.MjData(model)
    _set_arm(model, d, q0)
    tcp = np.stack([d.site(s).xpos for s in yumi.TCP_SITES])
    np.testing.assert_allclose(tcp, yumi.HOME_TCP, atol=1e-3)
    assert tcp[0, 1] > 0.1 and tcp[1, 1] < -0.1 and np.all(tcp[:, 0] > 0.3)
    for s in yumi.TCP_SITES:
        np.testing.assert_allclose(d.site(s).xmat.reshape(3, 3)[:, 2], [0, 0, -1], atol=1e-3)
    # the keyframe holds the same pose
    np.testing.assert_allclose(model.key("home").qpos[yumi.arm_qpos_adr(model)], q0)


def test_position_controlled_joints_track_targets_in_mujoco_c(model, rng):
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
    target = yumi.home_qpos() + rng.uniform(-0.3, 0.3, size=14)
    d.ctrl[:14] = target
    d.ctrl[14:] = [0.02, 0.01]
    for _ in range(int(3.0 / model.opt.timestep)):
        mujoco.mj_step(model, d)
    adr = yumi.arm_qpos_adr(model)
    np.testing.assert_allclose(d.qpos[adr], target, atol=2e-3)
    np.testing.assert_allclose(np.abs(d.qvel), 0.0, atol=1e-3)
    for side, want in (("left", 0.02), ("right", 0.01)):  # both fingers follow one command
        for j in (f"{side}_finger_a", f"{side}_finger_b"):
            assert d.joint(j).qpos[0] == pytest.approx(want, abs=1e-3)


def test_attach_adds_a_prefixed_robot_at_pos_that_matches_the_standalone_one(rng):
    pos = np.array([-0.2, 0.1, 0.75])
    scene = mujoco.MjSpec()  # default compiler: angles in degrees; the robot keeps radians
    scene.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 0.1])
    yumi.attach(scene, prefix="yumi_", pos=pos)
    ms = scene.compile()
    ma = mujoco.MjModel.from_xml_string(yumi.mjcf(pos=pos))
    assert ms.nu == 16 and ms.neq == 2
    np.testing.assert_allclose(ms.joint("yumi_left_joint_2").range, ma.joint("left_joint_2").range)
    q = rng.uniform(yumi.JOINT_LOWER, yumi.JOINT_UPPER)
    ds, da = mujoco.MjData(ms), mujoco.MjData(ma)
    ds.qpos[yumi.arm_qpos_adr(ms, "yumi_")] = q
    da.qpos[yumi.arm_qpos_adr(ma)] = q
    mujoco.mj_kinematics(ms, ds)
    mujoco.mj_kinematics(ma, da)
    for s in yumi.TCP_SITES:
        np.testing.assert_allclose(ds.site("yumi_" + s).xpos, da.site(s).xpos, atol=1e-12)


def test_bad_pos_and_prefix_raise_clear_errors(model):
    with pytest.raises(ValueError, match=r"pos must be \(3,\)"):
        yumi.mjcf(pos=(0.0, 0.0))
    with pytest.raises(ValueError, match="prefix"):
        yumi.arm_qpos_adr(model, "robot_")
