"""The kinematic YuMi that moves a scene's grippers (the paper's quasi-static assumption).

Each control step the controller's δp goes through the YuMi's differential IK
(:func:`fogpr_jax.sim.ik.step`, damped least squares with joint-limit and speed clamps) and
the TCP positions *reached* become the grippers' mocap targets, so the robot decides
reachability and joint limits while physics simulates only the object (MJX's JAX backend
cannot hold the flex objects, and the arms' dynamics are not what the paper studies).

Placement: the robot model stays in its own frame; a fixed rigid transform (yaw about z +
translation) maps it into the scene so that its left→right TCP direction lines up with the
scene's gripper 0 → gripper 1 and the home TCP midpoint sits on the grippers' midpoint.
``q0`` is then solved (host-side, once) so the TCPs reach the scene's gripper start positions
with the home orientation (pointing down).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["KinematicRobot", "make_robot"]


@dataclasses.dataclass(frozen=True, eq=False)
class KinematicRobot:
    """Static kinematic YuMi placed in a scene (hash by identity: a jit constant).

    Attributes:
      robot: ``ik.Robot``; mjx_model: MJX (JAX backend) model of the robot alone.
      R, t: robot→world rotation (3, 3) and translation (3,): p_world = R p_robot + t.
      R_hold: (2, 3, 3) TCP orientations held (robot frame).
      q0: (14,) start joints reaching the scene's gripper start positions.
      ik_params: ``ik.IKParams``.
      reach_error: max |TCP(q0) − gripper start| after the solve [m].
    """

    robot: Any
    mjx_model: Any
    R: np.ndarray
    t: np.ndarray
    R_hold: np.ndarray
    q0: np.ndarray
    ik_params: Any
    reach_error: float

    def tcp_world(self, q: jax.Array) -> jax.Array:
        """(2, 3) TCP positions in the scene frame at joints q (14,)."""
        from fogpr_jax.sim import ik

        p = ik.tcp_positions(self.robot, self.mjx_model, q)
        return p @ jnp.asarray(self.R.T, p.dtype) + jnp.asarray(self.t, p.dtype)

    def step(self, q: jax.Array, grippers: jax.Array, dp: jax.Array):
        """IK step for scene-frame displacements dp (2, 3); returns (q_new (14,), tcp (2, 3) world)."""
        from fogpr_jax.sim import ik

        del grippers  # the TCPs are where the grippers are
        R = jnp.asarray(self.R, dp.dtype)
        q_new, tcp = ik.step(self.robot, self.mjx_model, q.astype(dp.dtype), dp @ R,
                             self.ik_params, R_hold=jnp.asarray(self.R_hold, dp.dtype))
        return q_new, tcp @ R.T + jnp.asarray(self.t, dp.dtype)


def _yaw(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_robot(gripper_home: np.ndarray, control_dt: float, tol: float = 1e-3) -> KinematicRobot:
    """Place the YuMi so its TCPs hold the scene's grippers at the start.

    Args:
      gripper_home: (2, 3) scene gripper start positions [m] (gripper 0 → left arm).
      control_dt: control period [s] (the IK's joint-speed clamp uses it).
      tol: required start reach accuracy [m].
    Returns:
      :class:`KinematicRobot`.
    Raises:
      ValueError: if the robot cannot reach the start positions within ``tol``.
    """
    import mujoco
    from mujoco import mjx

    from fogpr_jax.sim import ik, yumi

    m = mujoco.MjModel.from_xml_string(yumi.mjcf())
    robot = ik.make(m)
    mx = mjx.put_model(m)
    q_home = jnp.asarray(yumi.home_qpos())
    p_home, R_home = ik.fk(robot, mx, q_home)
    p_home = np.asarray(p_home, float)
    g = np.asarray(gripper_home, float)
    # Robot left→right is its −y axis; align it with gripper 0 → gripper 1 (horizontal part).
    d = g[1] - g[0]
    theta = np.arctan2(d[1], d[0]) - np.arctan2(-1.0, 0.0)
    R = _yaw(theta)
    t = g.mean(0) - R @ p_home.mean(0)
    goal_r = (g - t) @ R  # R^T (g - t), row-wise
    params = ik.IKParams(dt=float(control_dt), iterations=50, speed_scale=1e3, damping=1e-3)
    solve = jax.jit(lambda q: ik.solve(robot, mx, q, jnp.asarray(goal_r, q.dtype), R_home.astype(q.dtype), params))
    q = q_home
    for _ in range(4):
        q, tcp = solve(q)
    err = float(np.max(np.linalg.norm(np.asarray(tcp) - goal_r, axis=-1)))
    if not err < tol:
        raise ValueError(
            f"the YuMi cannot reach this scene's gripper start positions (error {err:.4f} m > "
            f"{tol} m); move the object (pos=...) or use robot=False"
        )
    return KinematicRobot(robot=robot, mjx_model=mx, R=R, t=t, R_hold=np.asarray(R_home),
                          q0=np.asarray(q), ik_params=ik.IKParams(dt=float(control_dt)),
                          reach_error=err)
