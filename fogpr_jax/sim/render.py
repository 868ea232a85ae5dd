"""Offscreen pictures of env states with MuJoCo's renderer (host-side, numpy in and out).

Needs an OpenGL platform: set ``MUJOCO_GL=egl`` (works headless here) or ``osmesa`` before
importing mujoco. Grippers are drawn at ``state.grippers``; in the peg-in-hole scenes the pegs
are drawn at the goal hole positions.
"""

from __future__ import annotations

import mujoco
import numpy as np

from fogpr_jax.sim import backends, scenes

__all__ = ["Renderer", "default_camera"]


def default_camera(env) -> mujoco.MjvCamera:
    """A free camera looking at the object's start centre from the front-left, above."""
    cam = mujoco.MjvCamera()
    cam.lookat[:] = np.asarray(env.points(env.initial_state())).mean(0)
    cam.distance = 0.9
    cam.azimuth = 135.0
    cam.elevation = -30.0
    return cam


class Renderer:
    """Render :class:`~fogpr_jax.sim.env.EnvState` s of one env (unbatched states)."""

    def __init__(self, env, width: int = 640, height: int = 480, camera: mujoco.MjvCamera | None = None):
        self.env = env
        self.data = mujoco.MjData(env.model)
        self.renderer = mujoco.Renderer(env.model, height, width)
        self.camera = camera or default_camera(env)
        m = env.model
        self._pegs = [m.body_mocapid[m.body(n).id] for n in scenes.PEG_NAMES
                      if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) >= 0]

    def frame(self, state) -> np.ndarray:
        """(height, width, 3) uint8 picture of ``state``."""
        m, d = self.env.model, self.data
        mujoco.mj_setState(m, d, np.asarray(state.physics, np.float64), backends.STATE_SPEC)
        d.mocap_pos[self.env.info.gripper_mocap] = np.asarray(state.grippers)
        for k, pid in enumerate(self._pegs):
            d.mocap_pos[pid] = np.asarray(state.goal_points[k])
        mujoco.mj_forward(m, d)
        self.renderer.update_scene(d, self.camera)
        return self.renderer.render().copy()

    def close(self) -> None:
        self.renderer.close()
