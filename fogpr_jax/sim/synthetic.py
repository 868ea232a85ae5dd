r"""A physics-free deformable object: a kinematic rope hung between two grippers.

For controller tests and quick sweeps that need a smooth, nonlinear, *known* deformation
:math:`x = f(p)` and no MuJoCo. ``n_points`` points lie on a parabola between the grippers
:math:`g_0, g_1`; the rope sags by a smooth function of the slack:

.. math::

    c = g_1 - g_0,\quad d = \|c\|,\quad
    h = \tfrac{s L}{\beta} \log\!\big(1 + e^{\beta (L - d)/L}\big),\quad
    q(u) = g_0 + u\,c - 4 h\,u(1 - u)\,\hat z,\quad u \in [0, 1]

with rest length :math:`L` (``rope_length``), sag gain :math:`s` (``sag_gain``) and softness
:math:`\beta` (``softness``). The centroid depends nonlinearly on the grippers through ``h``,
so the rolled-towel features (centroid, end-to-end distance) are a smooth nonlinear map of the
6-D gripper position. The default feature is the positions of two interior points (the
``two_points`` spec of the peg-in-hole scenes, 6-D): a square, locally invertible map. The
rolled towel's feature (``centroid_pair_distance``, 4-D from 6-D)
is redundant: gripper motions that rotate the chord about its midpoint leave it unchanged, and an
interpolating GP learns those null-space motions as a non-zero command at the goal (a drift that
the linear baseline, a least-squares fit, averages away). It follows the same contract as the
MuJoCo scenes (:class:`fogpr_jax.sim.contract.Scene`), so the rollout engine treats it as any
other scene, with the same sensors (``sensor="exact" | "noisy" | "camera"``,
:data:`fogpr_jax.sim.contract.SENSORS`). The rope is a
curve without a surface, so through the camera it hides no point of its own: points are lost
behind the grippers' boxes or out of view, and get the camera's depth noise and pixel
quantisation.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fogpr_jax.sim import camera as camera_lib
from fogpr_jax.sim import registry
from fogpr_jax.sim.contract import SENSORS, Obs

__all__ = ["FEATURES", "SyntheticParams", "SyntheticState", "Obs", "SyntheticEnv", "make_synthetic", "rope_points"]


class SyntheticParams(NamedTuple):
    """Numeric scene settings (vmappable).

    Attributes:
      noise_std: std of Gaussian noise on observed points (metres, per coordinate).
      dropout_prob: long-run fraction of frames a point is lost.
      dropout_burst: mean length of a loss burst (frames; <= 1: independent frames, see
        :mod:`fogpr_jax.sim.sensing`).
      goal_scale: std of the random gripper displacement that defines a reachable goal (metres).
      rope_length: rest length L of the rope (metres).
      sag_gain: s, how much the rope sags per unit of slack.
      softness: beta, smoothness of the slack -> sag map.
    """

    noise_std: float = 0.0
    dropout_prob: float = 0.0
    dropout_burst: float = 1.0
    goal_scale: float = 0.05
    rope_length: float = 0.5
    sag_gain: float = 0.8
    softness: float = 4.0


class SyntheticState(NamedTuple):
    grippers: jax.Array      # (2, 3)
    goal_points: jax.Array   # (n_feedback, 3)
    t: jax.Array             # int32
    failed: jax.Array        # bool


def rope_points(grippers: jax.Array, params: SyntheticParams, n_points: int) -> jax.Array:
    """Points of the rope hung between ``grippers`` (2, 3) -> (n_points, 3)."""
    g0, g1 = grippers[0], grippers[1]
    c = g1 - g0
    d = jnp.sqrt(jnp.sum(c * c) + 1e-12)
    L, beta = params.rope_length, params.softness
    h = params.sag_gain * L / beta * jax.nn.softplus(beta * (L - d) / L)
    u = jnp.linspace(0.0, 1.0, n_points, dtype=grippers.dtype)[:, None]
    z = jnp.array([0.0, 0.0, 1.0], grippers.dtype)
    return g0 + u * c - 4.0 * h * u * (1.0 - u) * z


class SyntheticEnv(NamedTuple):
    """The rope scene: static info plus pure functions (a :class:`fogpr_jax.sim.contract.Scene`)."""

    name: str
    n_grippers: int
    n_points: int
    feedback_idx: tuple
    feature: str
    feature_kwargs: dict
    control_dt: float
    max_step: float
    start_grippers: tuple
    success_tol: float = registry.METRIC_TOL
    sensor: str = "noisy"
    camera: Any = None

    def default_params(self) -> SyntheticParams:
        return SyntheticParams()

    def _start(self, dtype):
        return jnp.asarray(self.start_grippers, dtype)

    def reset(self, key, params: SyntheticParams) -> SyntheticState:
        """Start pose plus a reachable goal: the points after a random gripper displacement."""
        dtype = jnp.result_type(float)
        g = self._start(dtype)
        goal_g = g + params.goal_scale * jax.random.normal(key, g.shape, dtype)
        goal = rope_points(goal_g, params, self.n_points)[jnp.asarray(self.feedback_idx)]
        return SyntheticState(g, goal, jnp.asarray(0, jnp.int32), jnp.asarray(False))

    def step(self, state: SyntheticState, params: SyntheticParams, dp) -> SyntheticState:
        """Move the grippers by ``dp`` (n_grippers, 3); a non-finite world is frozen and failed."""
        dp = jnp.asarray(dp, state.grippers.dtype).reshape(self.n_grippers, 3)
        g = state.grippers + dp
        pts = rope_points(g, params, self.n_points)
        bad = ~(jnp.all(jnp.isfinite(g)) & jnp.all(jnp.isfinite(pts))) | state.failed
        g = jnp.where(bad, state.grippers, g)
        return state._replace(grippers=g, t=state.t + 1, failed=bad)

    def observe(self, state: SyntheticState, params: SyntheticParams, key, lost=None,
                sensor: str | None = None, camera=None) -> Obs:
        """Points through a sensor (lost points are masked, not NaN).

        ``"noisy"`` (default): Gaussian noise and random dropout; ``lost`` (n_points,) replaces
        the independent dropout draw (bursty dropout). ``"exact"``: the true points, none lost.
        ``"camera"``: :func:`fogpr_jax.sim.camera.sense` (``camera``: its ``CameraParams``, None:
        the scene's), and the dropout on top.
        """
        sensor = self.sensor if sensor is None else sensor
        if sensor not in SENSORS:
            raise ValueError(f"sensor must be one of {SENSORS}, got {sensor!r}")
        k_noise, k_drop = jax.random.split(key)
        pts = rope_points(state.grippers, params, self.n_points)
        if sensor == "exact":
            mask = jnp.ones((self.n_points,), bool)
        else:
            if sensor == "noisy":
                pts = pts + params.noise_std * jax.random.normal(k_noise, pts.shape, pts.dtype)
            if lost is None:
                mask = jax.random.uniform(k_drop, (self.n_points,)) >= params.dropout_prob
            else:
                mask = ~jnp.asarray(lost, bool).reshape(self.n_points)
            if sensor == "camera":
                cam = self.camera
                view = camera_lib.sense(cam, cam.params if camera is None else camera, k_noise, pts,
                                        state.grippers)
                pts, mask = view.points, mask & view.visible
        mask = mask & jnp.all(jnp.isfinite(pts), axis=-1)
        idx = jnp.asarray(self.feedback_idx)
        return Obs(pts, mask, pts[idx], mask[idx])

    def true_feedback(self, state: SyntheticState, params: SyntheticParams) -> jax.Array:
        """Noise-free feedback points (for metrics)."""
        return rope_points(state.grippers, params, self.n_points)[jnp.asarray(self.feedback_idx)]


# The ``feature`` options of make_synthetic -> the feature spec each one names.
FEATURES = {"two_points": "two_points", "rolled_towel": "centroid_pair_distance"}


def make_synthetic(
    n_points: int = 16, n_feedback: int = 8, max_step: float = 0.01, feature: str = "two_points",
    sensor: str = "noisy", camera=None,
) -> SyntheticEnv:
    """The synthetic rope scene.

    Args:
      n_points: points on the rope (the object's cloud).
      n_feedback: evenly spaced feedback points among them (the first and last are the ends).
      max_step: largest gripper displacement per control step (metres).
      feature: "two_points" (positions of two interior feedback points, 6-D, the default) or
        "rolled_towel" (the rolled towel's centroid and end-to-end distance, 4-D, redundant).
      sensor: what ``observe`` reports by default (:data:`fogpr_jax.sim.contract.SENSORS`).
      camera: :class:`fogpr_jax.sim.camera.CameraConfig` or a mapping of its fields (None: the
        default ``camera.DEFAULT_CAMERAS["synthetic"]``).
    """
    if n_feedback < 4 or n_feedback > n_points:
        raise ValueError(f"n_feedback must be in [4, n_points={n_points}], got {n_feedback}")
    if feature not in FEATURES:
        raise ValueError(f"feature must be one of {list(FEATURES)}, got {feature!r}")
    if sensor not in SENSORS:
        raise ValueError(f"sensor must be one of {SENSORS}, got {sensor!r}")
    idx = tuple(int(round(i * (n_points - 1) / (n_feedback - 1))) for i in range(n_feedback))
    start = ((-0.15, 0.0, 0.3), (0.15, 0.0, 0.3))
    rest = np.asarray(rope_points(jnp.asarray(start), SyntheticParams(), n_points))
    verts, tris = camera_lib.box_mesh((0.012, 0.012, 0.012))  # the MuJoCo scenes' gripper box
    grip = camera_lib.Mesh(np.concatenate([verts, verts]), np.concatenate([tris, tris + len(verts)]),
                           np.repeat(np.arange(2, dtype=np.int32), len(verts)))
    cam = camera_lib.make(camera_lib.resolve_config("synthetic", camera), n_points=n_points,
                          triangles=np.zeros((0, 3), np.int32), gripper_mesh=grip,
                          lookat=rest[list(idx)].mean(0), rest_points=rest, rest_grippers=np.asarray(start),
                          dtype=rest.dtype)
    return SyntheticEnv(
        name="synthetic",
        n_grippers=2,
        n_points=n_points,
        feedback_idx=idx,
        feature=FEATURES[feature],
        feature_kwargs=(
            {"points": (n_feedback // 4, n_feedback - 1 - n_feedback // 4)}
            if feature == "two_points"
            else {"pair": (0, n_feedback - 1)}
        ),
        control_dt=1.0 / 30.0,
        max_step=max_step,
        start_grippers=start,
        success_tol=registry.SCENES["synthetic"].tol,
        sensor=sensor,
        camera=cam,
    )
