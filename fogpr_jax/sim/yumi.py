"""A simulated ABB YuMi (IRB 14000): two 7-DoF arms on a torso, parallel grippers, primitives only.

The kinematics are the IRB 14000's published joint placements and limits (as given by the public
``yumi_description`` URDF, OrebroUniversity/yumi); the geometry is written here from scratch with
capsules and boxes (no meshes), so MJX compiles it quickly and collision stays cheap.

Joint names follow ABB's axis numbers. Along each arm's chain the axes come in the order
1, 2, 7, 3, 4, 5, 6 (axis 7, the "elbow roll", sits third in the chain; ABB numbers it last because
it was added to the six-axis layout). ``LEFT_ARM_JOINTS``/``RIGHT_ARM_JOINTS`` list them in chain
order, which is also the order of the 7 entries of each arm in a ``(14,)`` arm configuration ``q``
(left arm first, then right arm).

Masses are plausible guesses (the URDF's 2 kg/0.1 kg·m² per link are placeholders); every
arm body has ``gravcomp="1"`` (the real controller compensates gravity), the joints have rotor
armature and damping, and each arm joint has a position actuator (``kp``, ``kv``).

Robot geoms do not collide by default (``collisions=False``): in the kinematic-YuMi plan the robot
only sets where the grippers are, and physics simulates the object.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "LEFT_ARM_JOINTS",
    "RIGHT_ARM_JOINTS",
    "ARM_JOINTS",
    "LEFT_GRIPPER_JOINTS",
    "RIGHT_GRIPPER_JOINTS",
    "LEFT_TCP",
    "RIGHT_TCP",
    "TCP_SITES",
    "ARM_ACTUATORS",
    "GRIPPER_ACTUATORS",
    "TORSO_BODY",
    "JOINT_LOWER",
    "JOINT_UPPER",
    "JOINT_VEL_MAX",
    "GRIPPER_OPEN",
    "TCP_OFFSET",
    "HOME_TCP",
    "mjcf",
    "attach",
    "home_qpos",
    "arm_qpos_adr",
]

_ABB_AXES = ("1", "2", "7", "3", "4", "5", "6")  # chain order

LEFT_ARM_JOINTS = tuple(f"left_joint_{a}" for a in _ABB_AXES)
RIGHT_ARM_JOINTS = tuple(f"right_joint_{a}" for a in _ABB_AXES)
ARM_JOINTS = LEFT_ARM_JOINTS + RIGHT_ARM_JOINTS
LEFT_GRIPPER_JOINTS = ("left_finger_a", "left_finger_b")
RIGHT_GRIPPER_JOINTS = ("right_finger_a", "right_finger_b")
LEFT_TCP = "left_tcp"
RIGHT_TCP = "right_tcp"
TCP_SITES = (LEFT_TCP, RIGHT_TCP)
ARM_ACTUATORS = tuple(f"{j}_pos" for j in ARM_JOINTS)
GRIPPER_ACTUATORS = ("left_gripper", "right_gripper")
TORSO_BODY = "torso"

# Published limits (degrees; chain order 1, 2, 7, 3, 4, 5, 6) and max joint speeds (deg/s).
_LOWER_DEG = (-168.5, -143.5, -168.5, -123.5, -290.0, -88.0, -229.0)
_UPPER_DEG = (168.5, 43.5, 168.5, 80.0, 290.0, 138.0, 229.0)
_VMAX_DEG = (180.0, 180.0, 180.0, 180.0, 400.0, 400.0, 400.0)
JOINT_LOWER = np.deg2rad(np.array(_LOWER_DEG * 2))  # (14,) rad
JOINT_UPPER = np.deg2rad(np.array(_UPPER_DEG * 2))  # (14,) rad
JOINT_VEL_MAX = np.deg2rad(np.array(_VMAX_DEG * 2))  # (14,) rad/s
GRIPPER_OPEN = 0.025  # m, travel of each finger (published 0..25 mm)
# TCP between the fingertips, from the link-7 flange: 7 mm flange + 83.7 mm to the finger
# roots + 23 mm into the fingers (ABB's smart-gripper tool frame is ~114 mm out).
TCP_OFFSET = 0.007 + 0.0837 + 0.023

_HALF_PI = math.pi / 2
# Per link in chain order: joint origin in the parent frame, URDF rpy, capsule radius, mass (kg),
# kp (N m/rad), armature (kg m^2). The first entry's placement is per arm (shoulders below).
_LINKS = (
    (None, None, 0.045, 1.6, 400.0, 0.10),
    ((0.03, 0.0, 0.1), (_HALF_PI, 0.0, 0.0), 0.042, 1.4, 400.0, 0.10),
    ((-0.03, 0.17283, 0.0), (-_HALF_PI, 0.0, 0.0), 0.040, 1.1, 300.0, 0.08),
    ((-0.04188, 0.0, 0.07873), (_HALF_PI, -_HALF_PI, 0.0), 0.038, 0.9, 300.0, 0.08),
    ((0.0405, 0.16461, 0.0), (-_HALF_PI, 0.0, 0.0), 0.034, 0.6, 150.0, 0.04),
    ((-0.027, 0.0, 0.10039), (_HALF_PI, 0.0, 0.0), 0.030, 0.4, 150.0, 0.04),
    ((0.027, 0.029, 0.0), (-_HALF_PI, 0.0, 0.0), 0.026, 0.2, 100.0, 0.03),
)
_SHOULDERS = {
    "left": ((0.05355, 0.0725, 0.41492), (0.9781, -0.5716, 2.3180)),
    "right": ((0.05355, -0.0725, 0.41492), (-0.9795, -0.5682, -2.3155)),
}
_KV_RATIO = 0.1  # kv = 0.1 kp: critically damped-ish with the armature above




def _fmt(v) -> str:
    return " ".join(f"{float(x):.10g}" for x in v)


def _rpy_quat(rpy) -> np.ndarray:
    """URDF fixed-axis roll-pitch-yaw -> MuJoCo quaternion (w, x, y, z): R = Rz(y) Ry(p) Rx(r)."""
    r, p, y = rpy
    cr, sr = math.cos(r / 2), math.sin(r / 2)
    cp, sp = math.cos(p / 2), math.sin(p / 2)
    cy, sy = math.cos(y / 2), math.sin(y / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def _arm_xml(side: str, contype: int) -> str:
    col = f'contype="{contype}" conaffinity="{contype}"'
    lines = []
    depth = 0
    lower = np.deg2rad(_LOWER_DEG)
    upper = np.deg2rad(_UPPER_DEG)
    for i, (pos, rpy, radius, mass, _kp, armature) in enumerate(_LINKS):
        if i == 0:
            pos, rpy = _SHOULDERS[side]
        # The capsule runs from this joint to the next one (link 7: a short flange).
        nxt = _LINKS[i + 1][0] if i + 1 < len(_LINKS) else (0.0, 0.0, 0.007)
        ind = "  " * (depth + 3)
        lines.append(
            f'{ind}<body name="{side}_link_{i + 1}" pos="{_fmt(pos)}" quat="{_fmt(_rpy_quat(rpy))}"'
            ' gravcomp="1">'
        )
        lines.append(
            f'{ind}  <joint name="{side}_joint_{_ABB_AXES[i]}" axis="0 0 1"'
            f' range="{lower[i]:.10g} {upper[i]:.10g}" armature="{armature}" damping="0.5"/>'
        )
        lines.append(
            f'{ind}  <geom type="capsule" fromto="0 0 0 {_fmt(nxt)}" size="{radius}"'
            f' mass="{mass}" {col} material="{"link" if i % 2 else "joint"}"/>'
        )
        depth += 1
    ind = "  " * (depth + 3)
    # Gripper: base box on the flange, two fingers on slide joints that open along base x.
    lines += [
        f'{ind}<body name="{side}_gripper" pos="0 0 0.007" quat="0 0 0 1" gravcomp="1">',
        f'{ind}  <geom type="box" size="0.032 0.022 0.040" pos="0 0 0.042" mass="0.23" {col}'
        ' material="gripper"/>',
        f'{ind}  <site name="{side}_tcp" pos="0 0 {TCP_OFFSET - 0.007:.6g}" size="0.006"'
        ' rgba="1 0.3 0.1 1"/>',
        f'{ind}  <body name="{side}_finger_a_body" pos="0 -0.0065 0.0837" gravcomp="1">',
        f'{ind}    <joint name="{side}_finger_a" type="slide" axis="-1 0 0"'
        f' range="0 {GRIPPER_OPEN}" damping="1" armature="0.01"/>',
        f'{ind}    <geom type="box" size="0.006 0.004 0.024" pos="-0.006 0 0.024" mass="0.01"'
        f' {col} material="finger"/>',
        f"{ind}  </body>",
        f'{ind}  <body name="{side}_finger_b_body" pos="0 0.0065 0.0837" quat="0 0 0 1"'
        ' gravcomp="1">',
        f'{ind}    <joint name="{side}_finger_b" type="slide" axis="-1 0 0"'
        f' range="0 {GRIPPER_OPEN}" damping="1" armature="0.01"/>',
        f'{ind}    <geom type="box" size="0.006 0.004 0.024" pos="-0.006 0 0.024" mass="0.01"'
        f' {col} material="finger"/>',
        f"{ind}  </body>",
        f"{ind}</body>",
    ]
    for i in reversed(range(len(_LINKS))):
        lines.append("  " * (i + 3) + "</body>")
    return "\n".join(lines)


def mjcf(pos=(0.0, 0.0, 0.0), collisions: bool = False, timestep: float = 0.002) -> str:
    """The standalone robot as an MJCF string: torso fixed at ``pos`` (world frame), 2 arms.

    Args:
      pos: (3,) position of the torso base in the world (m).
      collisions: whether robot geoms collide (contype/conaffinity 1); off by default.
      timestep: simulation step (s).

    Returns:
      MJCF XML string. qpos = left arm (7, chain order), left fingers (2), right arm (7), right
      fingers (2); use :func:`arm_qpos_adr` rather than slicing.
      ctrl = 14 arm joint targets (rad) + 2 finger openings (m, 0..``GRIPPER_OPEN``).
    """
    pos = np.asarray(pos, dtype=float)
    if pos.shape != (3,):
        raise ValueError(f"pos must be (3,) metres, got shape {pos.shape}")
    c = 1 if collisions else 0
    q0 = home_qpos()
    acts = []
    for side in ("left", "right"):
        for i, a in enumerate(_ABB_AXES):
            kp = _LINKS[i][4]
            acts.append(
                f'    <position name="{side}_joint_{a}_pos" joint="{side}_joint_{a}" kp="{kp}"'
                f' kv="{_KV_RATIO * kp:g}" ctrlrange="{np.deg2rad(_LOWER_DEG[i]):.10g}'
                f' {np.deg2rad(_UPPER_DEG[i]):.10g}"/>'
            )
    for side in ("left", "right"):
        acts.append(
            f'    <position name="{side}_gripper" joint="{side}_finger_a" kp="200" kv="5"'
            f' ctrlrange="0 {GRIPPER_OPEN}"/>'
        )
    eqs = [
        f'    <joint name="{s}_finger_mimic" joint1="{s}_finger_b" joint2="{s}_finger_a"'
        ' polycoef="0 1 0 0 0"/>'
        for s in ("left", "right")
    ]
    return f"""<mujoco model="abb_yumi_irb14000">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{timestep}" integrator="implicitfast"/>
  <asset>
    <material name="torso" rgba="0.85 0.85 0.85 1"/>
    <material name="link" rgba="0.75 0.75 0.78 1"/>
    <material name="joint" rgba="0.55 0.55 0.6 1"/>
    <material name="gripper" rgba="0.35 0.35 0.38 1"/>
    <material name="finger" rgba="0.15 0.3 0.8 1"/>
  </asset>
  <worldbody>
    <body name="{TORSO_BODY}" pos="{_fmt(pos)}">
      <geom type="box" size="0.18 0.23 0.05" pos="-0.06 0 0.05" mass="12" contype="{c}"
        conaffinity="{c}" material="torso"/>
      <geom type="box" size="0.09 0.14 0.17" pos="-0.06 0 0.27" mass="8" contype="{c}"
        conaffinity="{c}" material="torso"/>
      <geom type="capsule" fromto="0.03 -0.07 0.40 0.03 0.07 0.40" size="0.06" mass="2"
        contype="{c}" conaffinity="{c}" material="torso"/>
{_arm_xml("left", c)}
{_arm_xml("right", c)}
    </body>
  </worldbody>
  <equality>
{chr(10).join(eqs)}
  </equality>
  <actuator>
{chr(10).join(acts)}
  </actuator>
  <keyframe>
    <key name="home" qpos="{_fmt(np.concatenate([q0[:7], [0, 0], q0[7:], [0, 0]]))}"
      ctrl="{_fmt(np.concatenate([home_qpos(), np.zeros(2)]))}"/>
  </keyframe>
</mujoco>
"""


def attach(spec, prefix: str = "yumi_", pos=(0.0, 0.0, 0.0), collisions: bool = False):
    """Add the robot (bodies, actuators, finger couplings) to a scene ``mujoco.MjSpec``.

    Every name gets ``prefix`` (``"yumi_left_tcp"``...). The robot's keyframe is not copied
    (a scene's keyframes must cover its own qpos).

    Args:
      spec: the scene's ``mujoco.MjSpec``; modified in place.
      prefix: name prefix for everything the robot adds.
      pos: (3,) torso position in the scene's world frame (m).
      collisions: whether robot geoms collide.

    Returns:
      None.
    """
    import mujoco

    child = mujoco.MjSpec.from_string(mjcf(pos=(0.0, 0.0, 0.0), collisions=collisions))
    for key in list(child.keys):
        child.delete(key)
    # The scene's physics options win; copy them so attaching raises no conflict warning.
    child.option.timestep = spec.option.timestep
    child.option.integrator = spec.option.integrator
    frame = spec.worldbody.add_frame(pos=np.asarray(pos, dtype=float))
    spec.attach(child, prefix=prefix, frame=frame)


def home_qpos() -> np.ndarray:
    """(14,) arm configuration (rad): grippers 0.4 m in front of the torso, pointing down."""
    return np.array(_HOME_Q_VALUES, dtype=float)


def arm_qpos_adr(model, prefix: str = "") -> np.ndarray:
    """(14,) qpos addresses of the arm joints (left then right, chain order) in ``model``."""
    import mujoco

    adr = []
    for name in ARM_JOINTS:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, prefix + name)
        if jid < 0:
            raise ValueError(
                f"joint {prefix + name!r} not in the model; pass the prefix used in yumi.attach"
            )
        adr.append(model.jnt_qposadr[jid])
    return np.array(adr, dtype=np.int64)


# A home pose: both TCPs 0.40 m in front of the torso, 0.20 m to each side, 0.20 m above the base,
# gripper z axis pointing straight down, fingers opening along world y. Chosen among ik.solve
# solutions from 512 random seeds (>= 0.25 rad inside every limit) for the largest smallest
# singular value of the 6 x 7 task Jacobian [J_p; 0.3 J_r] (0.14, vs 0.02 for the first
# solution found: far from wrist singularities). tests/sim/test_yumi.py checks its properties.
_HOME_Q_VALUES = (
    -1.1124, -1.5476, 0.8442, 0.8713, -4.2400, 1.6808, 0.8185,  # left: axes 1, 2, 7, 3, 4, 5, 6
    1.1076, -1.5463, -0.8448, 0.8710, 4.2406, 1.6795, 2.3237,  # right
)
HOME_TCP = ((0.40, 0.20, 0.20), (0.40, -0.20, 0.20))  # (2, 3) m, what _HOME_Q_VALUES reaches
