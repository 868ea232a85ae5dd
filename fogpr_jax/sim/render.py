"""Offscreen pictures and videos of env states with MuJoCo's renderer (host-side, numpy out).

Needs an OpenGL platform: ``MUJOCO_GL=egl`` (works headless) or ``osmesa``, set before mujoco is
first imported (:func:`render` sets ``egl`` if nothing is set yet). Grippers are drawn at
``state.grippers``; in the peg-in-hole scenes the pegs are drawn at the goal hole positions; with
the robot (``sim.load(..., robot=True)``) the YuMi is drawn at ``state.q``.

    from fogpr_jax.sim import render
    render.render("towel_folding", "results/renders/towel.gif", steps=40)   # PNG/GIF/MP4 by suffix

What is shown is the scene's scripted goal motion (``env.goal_actions``: the motion that makes
the goal shape in ``env.reset``), then, past its end, the object settling with the grippers still.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple, Sequence

import numpy as np

__all__ = ["Renderer", "RenderResult", "default_camera", "FORMATS", "DEFAULT_DIR",
           "default_output", "goal_motion_frames", "write_frames", "render"]

FORMATS = (".png", ".gif", ".mp4")
# Under results/ (git-ignored): a render never overwrites the README's pictures in docs/images.
DEFAULT_DIR = Path("results") / "renders"


def _mujoco():
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    return mujoco


def default_camera(env, distance: float | None = None):
    """A free camera looking at the object's start centre from the front-left, above (with the
    robot: from the side facing the robot, 30° off its axis, so the torso hides nothing)."""
    mujoco = _mujoco()
    cam = mujoco.MjvCamera()
    centre = np.asarray(env.points(env.initial_state()), np.float64).mean(0)
    cam.lookat[:] = centre
    rb = getattr(env, "robot", None)
    cam.azimuth, cam.elevation, cam.distance = 135.0, -30.0, distance or 0.9
    if rb is not None:
        v = np.asarray(rb.t, np.float64)[:2] - centre[:2]  # object -> robot torso
        cam.azimuth = float(np.degrees(np.arctan2(v[1], v[0]))) + 30.0
        cam.elevation, cam.distance = -25.0, distance or 1.5
    return cam


def _yaw_quat(R: np.ndarray) -> np.ndarray:
    mujoco = _mujoco()
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(R, np.float64).reshape(9))
    return q


class Renderer:
    """Render :class:`~fogpr_jax.sim.env.EnvState` s of one env (unbatched states).

    Args:
      env: a MuJoCo scene env (``sim.load(name)``; the synthetic rope has no MuJoCo model).
      width, height: picture size in pixels.
      camera: a ``mujoco.MjvCamera`` (default :func:`default_camera`).
    """

    def __init__(self, env, width: int = 640, height: int = 480, camera=None):
        mujoco = _mujoco()
        from fogpr_jax.sim import scenes

        if getattr(env, "model", None) is None:
            raise ValueError(f"scene {getattr(env, 'name', env)!r} has no MuJoCo model to draw; "
                             f"render one of the MuJoCo scenes {list(scenes.SCENE_NAMES)}")
        self.env = env
        self.data = mujoco.MjData(env.model)
        try:
            self.renderer = mujoco.Renderer(env.model, height, width)
        except Exception as e:  # mujoco.FatalError: no OpenGL context
            raise RuntimeError(
                f"MuJoCo could not open an OpenGL context ({e}); set MUJOCO_GL=egl (headless) or "
                f"osmesa before mujoco is first imported (now MUJOCO_GL="
                f"{os.environ.get('MUJOCO_GL')!r}), e.g. MUJOCO_GL=egl fogpr render ...") from e
        self.camera = camera or default_camera(env)
        m = env.model
        self._pegs = [m.body_mocapid[m.body(n).id] for n in scenes.PEG_NAMES
                      if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) >= 0]
        self._robot = None
        rb = getattr(env, "robot", None)
        if rb is not None:  # the kinematic YuMi: its own model, placed by (R, t), drawn alongside
            from fogpr_jax.sim import yumi

            rm = mujoco.MjModel.from_xml_string(yumi.mjcf())
            torso = rm.body(yumi.TORSO_BODY).id
            rm.body_pos[torso] = np.asarray(rb.t, np.float64)
            rm.body_quat[torso] = _yaw_quat(rb.R)
            self._robot = (rm, mujoco.MjData(rm), np.asarray(rb.robot.qpos_adr),
                           mujoco.MjvOption(), mujoco.MjvPerturb())

    def frame(self, state) -> np.ndarray:
        """(height, width, 3) uint8 picture of ``state``."""
        mujoco = _mujoco()
        from fogpr_jax.sim import backends

        m, d = self.env.model, self.data
        mujoco.mj_setState(m, d, np.asarray(state.physics, np.float64), backends.STATE_SPEC)
        d.mocap_pos[self.env.info.gripper_mocap] = np.asarray(state.grippers)
        for k, pid in enumerate(self._pegs):
            d.mocap_pos[pid] = np.asarray(state.goal_points[k])
        mujoco.mj_forward(m, d)
        self.renderer.update_scene(d, self.camera)
        if self._robot is not None:
            rm, rd, adr, opt, pert = self._robot
            rd.qpos[adr] = np.asarray(state.q, np.float64)
            mujoco.mj_kinematics(rm, rd)
            mujoco.mjv_addGeoms(rm, rd, opt, pert, mujoco.mjtCatBit.mjCAT_ALL,
                                self.renderer.scene)
        return self.renderer.render().copy()

    def close(self) -> None:
        self.renderer.close()


def goal_motion_frames(env, params, key, steps: int | None = None, width: int = 640,
                       height: int = 480) -> list[np.ndarray]:
    """Frames of the start state and of each of ``steps`` control steps of the goal motion.

    Args:
      env, params: a MuJoCo scene env and its ``EnvParams``.
      key: PRNG key of ``env.reset`` and the motion.
      steps: control steps to play (default: the whole scripted motion); steps past its end
        hold the grippers still (the object settles).
    Returns:
      ``steps + 1`` frames, (height, width, 3) uint8.
    """
    return _play(env, params, key, steps, width, height)[0]


def _play(env, params, key, steps, width, height):
    import jax
    import jax.numpy as jnp

    actions = np.asarray(env.goal_actions(key, params))
    n = len(actions) if steps is None else int(steps)
    if n < 0:
        raise ValueError(f"steps must be >= 0, got {n}")
    if n > len(actions):
        actions = np.concatenate([actions, np.zeros((n - len(actions),) + actions.shape[1:],
                                                    actions.dtype)])
    state = env.reset(key, params)
    step = jax.jit(env.step)
    ren = Renderer(env, width, height)
    start = state
    try:
        frames = [ren.frame(state)]
        for a in actions[:n]:
            state = step(state, params, jnp.asarray(a))
            frames.append(ren.frame(state))
    finally:
        ren.close()
    return frames, start, state


def write_frames(path: str | Path, frames: Sequence[np.ndarray], fps: float) -> Path:
    """Write frames by the suffix of ``path``: ``.png`` the last frame, ``.gif``/``.mp4`` all.

    Raises:
      ValueError for another suffix; RuntimeError for ``.mp4`` without ``imageio-ffmpeg``.
    """
    import imageio.v2 as imageio

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"output {str(path)!r}: the suffix picks the format; use one of "
                         f"{', '.join(FORMATS)}")
    if not frames:
        raise ValueError("no frames to write")
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".png":
        imageio.imwrite(path, frames[-1])
    elif suffix == ".gif":
        imageio.mimsave(path, list(frames), duration=1000.0 / fps, loop=0)
    else:
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise RuntimeError("writing .mp4 needs imageio-ffmpeg: pip install "
                               "'fogpr_jax[render]' (or write a .gif)") from None
        imageio.mimsave(path, list(frames), fps=fps, macro_block_size=1)
    return path


class RenderResult(NamedTuple):
    path: Path
    frames: int
    moved: float  # largest displacement of an object point from the start [m]


def default_output(scene: str, suffix: str = ".png") -> Path:
    """``results/renders/<scene><suffix>`` (relative to the working directory)."""
    return DEFAULT_DIR / f"{scene}{suffix}"


def render(scene: str, out: str | Path | None = None, *, backend: str = "c", robot: bool = False,
           steps: int | None = None, seed: int = 0, width: int = 640, height: int = 480,
           fps: float | None = None) -> RenderResult:
    """Render a scene's goal motion to ``out`` (PNG: the last frame; GIF/MP4: every frame).

    Args:
      scene: a MuJoCo scene (``sim.SCENE_NAMES``).
      out: output file; its suffix picks the format (default :func:`default_output`).
      backend: physics backend (``sim.env.BACKENDS``); robot: draw and drive the YuMi.
      steps: control steps to play (default: the scripted motion; 0: the start state).
      seed: PRNG seed of the reset and motion.
      width, height: pixels. fps: video frame rate (default: real time, 1 / control_dt).
    Returns:
      :class:`RenderResult`.
    """
    _mujoco()  # MUJOCO_GL before the first import of mujoco
    import jax

    from fogpr_jax import sim

    if scene not in sim.SCENE_NAMES:
        raise ValueError(f"unknown scene {scene!r}; choose one of {list(sim.SCENE_NAMES)}")
    out = Path(out) if out is not None else default_output(scene)
    if out.suffix.lower() not in FORMATS:  # before the slow part
        raise ValueError(f"output {str(out)!r}: the suffix picks the format; use one of "
                         f"{', '.join(FORMATS)}")
    if width < 16 or height < 16:
        raise ValueError(f"picture size must be at least 16x16 pixels, got {width}x{height}")
    env = sim.load(scene, backend=backend, robot=robot)
    params = env.default_params()
    frames, start, end = _play(env, params, jax.random.key(seed), steps, width, height)
    path = write_frames(out, frames, fps or 1.0 / env.control_dt)
    moved = float(np.max(np.linalg.norm(np.asarray(env.points(end) - env.points(start)), axis=-1)))
    return RenderResult(path, len(frames), moved)
