"""Functional, batched deformable-object environment (the MuJoCo scenes of the scene contract,
:class:`fogpr_jax.sim.contract.Scene`).

.. code-block:: python

    from fogpr_jax import sim
    env = sim.load("rolled_towel", backend="c", **overrides)   # or backend="warp"
    params = env.default_params()                # EnvParams pytree of numbers (vmappable)
    state = env.reset(key, params)               # EnvState
    state = env.step(state, params, dp)          # dp (n_grippers, 3) [m] per control step
    obs = env.observe(state, params, key)        # Obs (sensor: "noisy" unless loaded otherwise)

``reset``, ``step`` and ``observe`` are pure, traceable JAX functions: they run inside
``jax.jit(jax.lax.scan(...))`` and under ``jax.vmap`` over worlds (state, key, params batched).
The C backend steps through one ``jax.pure_callback(..., vmap_method="broadcast_all")`` per
control step, whose host side calls ``mujoco.rollout`` once for the whole batch with
``nstep = substeps``, so a rollout is one ``lax.scan`` whatever the backend.

Static fields (fix shapes, closed over): ``n_grippers``, ``n_points``, ``feedback_idx``,
``feature`` (a feature spec name, :data:`fogpr_jax.sim.registry.SCENES`), ``feature_kwargs``
(indices into the *feedback* set, e.g. ``{"pair": (0, 4)}``), ``success_tol`` (the default
success tolerance on the feature error), ``control_dt``, ``max_step``. Numbers are in
:class:`EnvParams`.

Gripper model: with ``robot=False`` the grippers are free mocap bodies and ``dp`` is clipped to
``max_step`` per gripper and stopped at ``gripper_floor`` (the table). With ``robot=True`` ``dp``
goes through the YuMi's differential IK (``ik.step``) and the *reached* TCP positions become the
grippers' mocap targets, so the robot decides reachability and joint limits; ``state.q`` holds
the 14 joint angles (length 0 without the robot).

Precision: the physics vector has JAX's default float dtype at ``load`` time (float64 with
``jax_enable_x64``, else float32); MJX-Warp computes in float32 and is cast at its boundary.
Observations have the same dtype as the state; the caller casts for the GP.

Materials / domain randomisation: ``EnvParams`` carries the material scales (Young's modulus,
bending, damping, mass). The C backend cannot vmap an ``MjModel``: its host side keeps one
model copy per world, writes the scaled fields into it and re-derives the model constants
(``mj_setConst``) before the ``rollout`` call whenever they changed; the result equals
MuJoCo's own compile of the scaled material (tested). MJX-Warp keeps flex stiffness as static,
unbatchable arrays, so there is no ``(model_batch, in_axes)`` for materials: Warp needs the
scales at 1 (checked in ``reset``) and takes the material from the scene config — a
structural axis, one env per material (:meth:`Env.model_batch` explains this in its error).

Sensors: ``observe`` reports the feedback points through one of :data:`SENSORS`, chosen at
``load(..., sensor=...)`` (config key ``env.sensor``) or per call: ``"exact"`` (true vertex
positions, nothing lost), ``"noisy"`` (the default: Gaussian noise ``noise_std`` [m] per
coordinate and dropout ``dropout_prob``/``dropout_burst``), ``"camera"`` (the scene's depth
camera, :mod:`fogpr_jax.sim.camera`: points hidden by a fold, a gripper or the robot are lost,
depth noise grows with z², pixel coordinates are quantised; the dropout chain still applies on
top for tracking failures the geometry does not explain; ``noise_std`` is not used). All three
give the same :class:`~fogpr_jax.sim.contract.Obs`, which the tracker consumes alike.

Failure: a world whose physics becomes non-finite (or whose speed exceeds ``max_speed``) is
flagged ``failed`` and frozen at its last good state; other worlds are unaffected.

Goals: ``reset`` drives the grippers from the start along a straight scripted motion
(``goal_bias`` plus a random direction of length U(0.5, 1)·``goal_magnitude`` per gripper, over
``goal_steps`` control steps, then ``goal_settle`` still steps) and records the feedback points:
``goal_points`` are reachable by construction. For the peg-in-hole scenes the pegs are placed
at those goal points (non-colliding markers, as the pegs only define the goal).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from fogpr_jax.sim import backends, registry, scenes
from fogpr_jax.sim import camera as camera_lib
from fogpr_jax.sim.contract import SENSORS, Obs

__all__ = ["BACKENDS", "SENSORS", "EnvParams", "EnvState", "Obs", "Env", "make", "load", "register", "registered",
           "sample_params"]

# Physics backends of the flex scenes (MJX's JAX backend has no flex: MuJoCo C or MJX-Warp).
BACKENDS = ("c", "warp")


class EnvParams(NamedTuple):
    """Numeric environment settings (a pytree of scalars; vmap over it for sweeps).

    Attributes:
      noise_std: std of Gaussian noise added to observed points [m, per coordinate].
      dropout_prob: long-run fraction of frames a point is not observed (mask False).
      dropout_burst: mean length of a loss burst [frames]; <= 1: independent frames
        (:mod:`fogpr_jax.sim.sensing`; the rollout carries the bursts' state).
      young_scale, bend_scale, damping_scale, mass_scale: material scales (1 = scene default).
      goal_magnitude: random part of the scripted goal motion per gripper [m].
      goal_scale: multiplies the scene's mean goal motion ``goal_bias``.
    """

    noise_std: jax.Array
    dropout_prob: jax.Array
    dropout_burst: jax.Array
    young_scale: jax.Array
    bend_scale: jax.Array
    damping_scale: jax.Array
    mass_scale: jax.Array
    goal_magnitude: jax.Array
    goal_scale: jax.Array


class EnvState(NamedTuple):
    """Environment state (one world; batch by vmap).

    Attributes:
      physics: (nstate,) MuJoCo full-physics state vector (time, qpos, qvel, mocap, ...).
      grippers: (n_grippers, 3) gripper (mocap) positions.
      q: (14,) robot joint angles, or (0,) without the robot.
      goal_points: (n_feedback, 3) reachable goal positions of the feedback points.
      t: () int32 control-step counter.
      failed: () bool, the world went non-finite / unstable and is frozen.
      n_floored: () int32, steps on which a command was cut at the scene's ``gripper_floor``
        (a gripper would have gone into the table).
      n_gapped: () int32, steps on which a command was cut at the scene's ``gripper_min_gap``
        (the grippers would have come closer than it).
    """

    physics: jax.Array
    grippers: jax.Array
    q: jax.Array
    goal_points: jax.Array
    t: jax.Array
    failed: jax.Array
    n_floored: jax.Array
    n_gapped: jax.Array


def _keep_gap(grippers: jax.Array, dp: jax.Array, min_gap: float) -> tuple[jax.Array, jax.Array]:
    """Cut two grippers' moves so that they come no closer than ``min_gap`` [m].

    Along the line between them (u, from gripper 0 to gripper 1) each gripper's approach is
    a_0 = max(dp_0·u, 0) and a_1 = max(−dp_1·u, 0); the pair may close by the room left,
    max(‖g_1 − g_0‖ − min_gap, 0), plus what either moves away. Where the approach exceeds
    that, both approaches shrink by the same factor; every other part of the moves stands, so
    no gripper moves farther than it was told. Returns the moves and whether they were cut.
    """
    rel = grippers[1] - grippers[0]
    dist = jnp.linalg.norm(rel)
    u = rel / jnp.maximum(dist, 1e-12)
    along = dp @ u
    # each gripper's move toward the other, signed along u (gripper 1 approaches along -u)
    a = jnp.stack([jnp.maximum(along[0], 0.0), jnp.minimum(along[1], 0.0)])
    approach = a[0] - a[1]
    room = jnp.maximum(dist - min_gap, 0.0) + (a[0] - along[0]) + (along[1] - a[1])
    cut = approach > room
    keep = jnp.where(cut, room / jnp.maximum(approach, 1e-30), 1.0)
    return dp - ((1.0 - keep) * a)[:, None] * u, cut


@dataclasses.dataclass(frozen=True, eq=False)
class Env:
    """A scene + backend (a :class:`fogpr_jax.sim.contract.Scene`). Hash/eq by identity, so it
    can be closed over or passed as static."""

    name: str
    backend: str
    config: scenes.SceneConfig
    info: scenes.SceneInfo
    model: mujoco.MjModel
    layout: backends.StateLayout
    physics0: np.ndarray
    mocap0: np.ndarray
    max_speed: float
    robot: Any = None
    _c: Any = None
    _warp: Any = None
    sensor: str = "noisy"
    camera: Any = None

    # ---- static facts
    @property
    def n_grippers(self) -> int:
        return len(self.info.grasp_idx)

    @property
    def n_points(self) -> int:
        return self.info.n_points

    @property
    def feedback_idx(self) -> tuple:
        return self.info.feedback_idx

    @property
    def n_feedback(self) -> int:
        return len(self.info.feedback_idx)

    @property
    def feature(self) -> str:
        return self.config.feature

    @property
    def feature_kwargs(self) -> dict:
        return dict(self.info.feature_kwargs)

    @property
    def success_tol(self) -> float:
        return self.config.success_tol

    @property
    def feature_unit(self) -> float:
        return self.config.feature_unit

    @property
    def feature_weights(self) -> tuple:
        return self.config.feature_weights

    @property
    def control_dt(self) -> float:
        return self.config.control_dt

    @property
    def max_step(self) -> float:
        return self.config.max_step

    @property
    def dtype(self):
        return self.physics0.dtype

    @property
    def mjx_model(self):
        """The MJX-Warp model (``backend='warp'`` only)."""
        if self._warp is None:
            raise AttributeError("mjx_model exists only for backend='warp'")
        return self._warp[0]

    # ---- params
    def default_params(self) -> EnvParams:
        """The scene's default :class:`EnvParams` (scalars of the state dtype)."""
        c = self.config
        f = lambda x: jnp.asarray(x, self.dtype)  # noqa: E731
        return EnvParams(
            noise_std=f(c.noise_std), dropout_prob=f(c.dropout_prob),
            dropout_burst=f(c.dropout_burst), young_scale=f(1.0),
            bend_scale=f(1.0), damping_scale=f(1.0), mass_scale=f(1.0),
            goal_magnitude=f(c.goal_magnitude), goal_scale=f(1.0),
        )

    def model_batch(self, params: EnvParams):
        """``(model_batch, in_axes)`` for per-world materials: not available, see below.

        MuJoCo Warp keeps flex stiffness, bending and damping as static arrays, and a batched
        ``body_mass`` without its derived constants gives wrong physics, so MJX-Warp cannot
        randomise these materials per world. The C backend randomises them through
        ``EnvParams`` (per-world model copies on the host). For Warp, loop over configs.
        """
        raise NotImplementedError(
            "per-world material randomisation is not supported by MJX-Warp (flex stiffness is "
            "static there); use backend='c' with EnvParams.young_scale/..., or build one Warp env "
            "per material with sim.load(name, backend='warp', young=..., mass=...)"
        )

    # ---- dynamics
    def _physics_step(self, physics, grip_old, grip_new, params, model=None):
        L = self.layout
        mocap = jnp.asarray(self.mocap0, physics.dtype)  # pegs etc. stay put
        alpha = (jnp.arange(1, self.config.substeps + 1, dtype=physics.dtype) / self.config.substeps)
        gi = jnp.asarray(self.info.gripper_mocap)
        path = grip_old[None] + alpha[:, None, None] * (grip_new - grip_old)[None]
        ctrl = jnp.broadcast_to(mocap, (self.config.substeps,) + mocap.shape).at[:, gi].set(path)
        mat = _material(params)
        if self.backend == "c":
            return backends.c_physics_step(self._c, physics, ctrl, jnp.stack(mat))
        mx, d0 = self._warp
        return backends.warp_physics_step(mx if model is None else model, d0, L, physics, ctrl)

    def _check(self, physics):
        L = self.layout
        qvel = physics[L.qvel : L.qvel + L.nv]
        return jnp.all(jnp.isfinite(physics)) & (jnp.max(jnp.abs(qvel)) < self.max_speed)

    def step(self, state: EnvState, params: EnvParams, dp: jax.Array, model=None) -> EnvState:
        """Advance one control step.

        Args:
          state: current :class:`EnvState`.
          params: :class:`EnvParams`.
          dp: (n_grippers, 3) desired gripper displacement [m]; each row is clipped to
            ``max_step``, its height kept above the scene's ``gripper_floor`` (counted in
            ``n_floored``) and, with the robot, cut to what the IK reaches.
          model: optional MJX-Warp model to step instead of ``env.mjx_model``; C ignores it.
        Returns:
          the next state; a failed world stays frozen.
        """
        dp = jnp.asarray(dp)
        if dp.shape != (self.n_grippers, 3):
            raise ValueError(f"dp must be (n_grippers, 3) = ({self.n_grippers}, 3), got {dp.shape}")
        dp = dp.astype(self.dtype)
        n = jnp.linalg.norm(dp, axis=-1, keepdims=True)
        dp = dp * jnp.minimum(1.0, self.max_step / jnp.maximum(n, 1e-12))
        gapped = jnp.zeros((), bool)
        if self.config.gripper_min_gap is not None and self.n_grippers == 2:
            dp, gapped = _keep_gap(state.grippers, dp, self.config.gripper_min_gap)
        floored = jnp.zeros((), bool)
        if self.config.gripper_floor is not None:
            # The table stops a gripper: no lower than the floor (the rest of the move stands).
            lowest = jnp.asarray(self.config.gripper_floor, self.dtype) - state.grippers[:, 2]
            floored = jnp.any(dp[:, 2] < lowest)
            dp = dp.at[:, 2].set(jnp.maximum(dp[:, 2], lowest))
        q = state.q
        if self.robot is not None:
            q, target = self.robot.step(q, state.grippers, dp)
        else:
            target = state.grippers + dp
        physics = self._physics_step(state.physics, state.grippers, target, params, model)
        ok = self._check(physics) & ~state.failed
        keep = lambda new, old: jnp.where(ok, new, old)  # noqa: E731
        return EnvState(
            physics=keep(physics, state.physics),
            grippers=keep(target, state.grippers),
            q=keep(q, state.q),
            goal_points=state.goal_points,
            t=state.t + 1,
            failed=~ok,
            n_floored=state.n_floored + floored.astype(jnp.int32),
            n_gapped=state.n_gapped + gapped.astype(jnp.int32),
        )

    def points(self, state: EnvState) -> jax.Array:
        """(n_points, 3) true vertex positions (no noise): offset + qpos of each vertex's slides."""
        L = self.layout
        qpos = state.physics[L.qpos : L.qpos + L.nq]
        idx = jnp.asarray(self.info.vert_qposadr)[:, None] + jnp.arange(3)
        return jnp.asarray(self.info.vert_offset, self.dtype) + qpos[idx]

    def true_feedback(self, state: EnvState, params: EnvParams | None = None) -> jax.Array:
        """(n_feedback, 3) noise-free feedback points (for success metrics; ``params`` unused)."""
        del params
        return self.points(state)[jnp.asarray(self.feedback_idx)]

    def reset(self, key: jax.Array, params: EnvParams) -> EnvState:
        """Start state (the settled scene) with a random reachable goal.

        Args:
          key: PRNG key (goal direction and length).
          params: :class:`EnvParams` (goal_magnitude, goal_scale, materials).
        Returns:
          :class:`EnvState` at the start, with ``goal_points`` (n_feedback, 3); flagged
          ``failed`` (and so frozen) if the scripted goal motion went unstable.
        """
        if self.backend == "warp":
            jax.debug.callback(_check_warp_material, jnp.stack(_material(params)))
        actions = self.goal_actions(key, params)
        start = self.initial_state()
        end, _ = jax.lax.scan(lambda s, a: (self.step(s, params, a), None), start, actions)
        goal = self.points(end)[jnp.asarray(self.feedback_idx)]
        return start._replace(goal_points=goal, failed=end.failed)

    def goal_actions(self, key: jax.Array, params: EnvParams) -> jax.Array:
        """The scripted goal motion of :meth:`reset`: (goal_steps + goal_settle, n_grippers, 3).

        Per gripper: total = goal_scale·goal_bias + u·goal_magnitude·U(0.5, 1), u a random unit
        vector; spread evenly over ``goal_steps`` steps, then ``goal_settle`` zero steps.
        """
        c = self.config
        k_dir, k_len = jax.random.split(key)
        d = jax.random.normal(k_dir, (self.n_grippers, 3), self.dtype)
        d = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
        length = params.goal_magnitude * jax.random.uniform(k_len, (self.n_grippers, 1), self.dtype, 0.5, 1.0)
        total = params.goal_scale * jnp.asarray(c.goal_bias, self.dtype) + d * length
        per = total / c.goal_steps
        return jnp.concatenate(
            [jnp.broadcast_to(per, (c.goal_steps,) + per.shape),
             jnp.zeros((c.goal_settle,) + per.shape, self.dtype)]
        )

    def initial_state(self) -> EnvState:
        """The settled start state (goal_points = the start feedback points)."""
        phys = jnp.asarray(self.physics0)
        q = jnp.zeros((0,), self.dtype) if self.robot is None else jnp.asarray(self.robot.q0, self.dtype)
        s = EnvState(
            physics=phys,
            grippers=jnp.asarray(self.info.gripper_home, self.dtype),
            q=q,
            goal_points=jnp.zeros((self.n_feedback, 3), self.dtype),
            t=jnp.zeros((), jnp.int32),
            failed=jnp.zeros((), bool),
            n_floored=jnp.zeros((), jnp.int32),
            n_gapped=jnp.zeros((), jnp.int32),
        )
        return s._replace(goal_points=self.points(s)[jnp.asarray(self.feedback_idx)])

    def observe(self, state: EnvState, params: EnvParams, key: jax.Array, lost=None,
                sensor: str | None = None, camera=None) -> Obs:
        """Observed point cloud through a sensor (the paper's tracking failures).

        ``"noisy"``: points = x + noise_std·ε, ε ~ N(0, I); mask_i ~ Bernoulli(1 − dropout_prob),
        or ``~lost`` when a (n_points,) ``lost`` mask is given (bursty dropout:
        :func:`fogpr_jax.sim.sensing.dropout_step` advances it; the rollout does).
        ``"exact"``: points = x, mask all True. ``"camera"``: :func:`fogpr_jax.sim.camera.sense`
        (occlusion, depth noise, pixel quantisation), mask = visible and the dropout mask above.
        Masked-out points keep their (noisy) values: consumers must use the mask.

        Args:
          sensor: one of :data:`SENSORS`; None: the env's (``load(..., sensor=...)``).
          camera: :class:`fogpr_jax.sim.camera.CameraParams` for ``"camera"`` (vmappable, e.g.
            per-world poses); None: the scene's default camera.
        """
        sensor = self.sensor if sensor is None else sensor
        _check_sensor(sensor)
        k_n, k_d = jax.random.split(key)
        x = self.points(state)
        if sensor == "exact":
            mask = jnp.ones((self.n_points,), bool)
            fb = jnp.asarray(self.feedback_idx)
            return Obs(points=x, mask=mask, feedback=x[fb], feedback_mask=mask[fb])
        if sensor == "noisy":
            x = x + params.noise_std * jax.random.normal(k_n, x.shape, x.dtype)
        if lost is None:
            mask = jax.random.uniform(k_d, (self.n_points,), x.dtype) >= params.dropout_prob
        else:
            mask = ~jnp.asarray(lost, bool).reshape(self.n_points)
        if sensor == "camera":
            view = camera_lib.sense_env(self, state, k_n, camera)
            x, mask = view.points, mask & view.visible
        fb = jnp.asarray(self.feedback_idx)
        return Obs(points=x, mask=mask, feedback=x[fb], feedback_mask=mask[fb])


def sample_params(params: EnvParams, key: jax.Array, n: int, **ranges: tuple) -> EnvParams:
    """A batch of ``n`` params: each named field ~ U(lo, hi), the others copied from ``params``.

    Example: ``sample_params(env.default_params(), key, 256, young_scale=(0.5, 2.0))`` gives
    per-world materials for ``jax.vmap(env.step)`` (C backend; Warp needs the scales at 1).

    Args:
      params: base :class:`EnvParams` (scalars).
      key: PRNG key.
      n: batch size.
      **ranges: field name -> (lo, hi).
    Returns:
      :class:`EnvParams` whose leaves have shape (n,).
    """
    unknown = set(ranges) - set(EnvParams._fields)
    if unknown:
        raise TypeError(f"unknown EnvParams field(s) {sorted(unknown)}; fields: {EnvParams._fields}")
    keys = dict(zip(EnvParams._fields, jax.random.split(key, len(EnvParams._fields))))
    out = {}
    for f in EnvParams._fields:
        base = jnp.asarray(getattr(params, f))
        if f in ranges:
            lo, hi = ranges[f]
            out[f] = jax.random.uniform(keys[f], (n,), base.dtype, lo, hi)
        else:
            out[f] = jnp.broadcast_to(base, (n,))
    return EnvParams(**out)


def _check_sensor(sensor) -> None:
    if sensor not in SENSORS:
        raise ValueError(f"sensor must be one of {SENSORS}, got {sensor!r}")


def _check_warp_material(mat) -> None:
    if not np.allclose(np.asarray(mat), 1.0):
        raise ValueError(
            "backend='warp' cannot vary young/bend/damping/mass scales per world (MuJoCo Warp keeps "
            "flex stiffness static); set them to 1 and pass the material to sim.load(..., young=...), "
            "or use backend='c'"
        )


def _material(params: EnvParams) -> backends.Material:
    return backends.Material(params.young_scale, params.bend_scale, params.damping_scale, params.mass_scale)


def _mocap0(m: mujoco.MjModel) -> np.ndarray:
    d = mujoco.MjData(m)
    return d.mocap_pos.copy()


def _settle(m: mujoco.MjModel, seconds: float) -> np.ndarray:
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for _ in range(int(round(seconds / m.opt.timestep))):
        mujoco.mj_step(m, d)
    d.qvel[:] = 0.0  # start at rest
    d.time = 0.0
    state = np.empty(mujoco.mj_stateSize(m, backends.STATE_SPEC))
    mujoco.mj_getState(m, d, state, backends.STATE_SPEC)
    if not np.all(np.isfinite(state)):
        raise RuntimeError("scene went non-finite while settling; lower young/raise damping")
    return state


def make(config: scenes.SceneConfig, backend: str = "c", robot: bool = False,
         nthread: int | None = None, max_speed: float = 50.0, max_worlds: int = 256,
         sensor: str = "noisy", camera=None) -> Env:
    """Build an :class:`Env` from a :class:`~fogpr_jax.sim.scenes.SceneConfig`.

    Args:
      config: the scene config.
      backend: ``"c"`` (MuJoCo C through ``mujoco.rollout``) or ``"warp"`` (MJX ``impl='warp'``).
      robot: drive the grippers through the YuMi's IK (:mod:`fogpr_jax.sim.ik`).
      nthread: C rollout threads (default all cores).
      max_speed: |qvel| above which a world counts as failed [m/s].
      max_worlds: Warp only: the largest vmapped batch (contacts are preallocated for it).
      sensor: what :meth:`Env.observe` reports by default, one of :data:`SENSORS`.
      camera: the depth camera: a :class:`fogpr_jax.sim.camera.CameraConfig`, a mapping of its
        fields overriding the scene's default, or None (the default, ``camera.DEFAULT_CAMERAS``).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    _check_sensor(sensor)
    model, info, _ = scenes.build(config)
    dtype = jax.dtypes.canonicalize_dtype(jnp.float64)
    physics0 = _settle(model, config.settle_time).astype(dtype)
    layout = backends.state_layout(model)
    c = w = rb = None
    if backend == "c":
        c = backends.CRollout(model, config.substeps, nthread)
    else:
        w = backends.warp_model(model, max_worlds)
    if robot:
        from fogpr_jax.sim import robot as _robot

        rb = _robot.make_robot(info.gripper_home, config.control_dt)
    env = Env(name=config.name, backend=backend, config=config, info=info, model=model,
              layout=layout, physics0=physics0, mocap0=_mocap0(model), max_speed=max_speed, robot=rb, _c=c,
              _warp=w, sensor=sensor)
    cam = camera_lib.for_scene(model, info, np.asarray(env.points(env.initial_state())), config.name,
                               camera, robot=rb, dtype=dtype)
    return dataclasses.replace(env, camera=cam)


# The scene names live in one light table (no MuJoCo import): fogpr_jax.sim.registry.
register = registry.register
registered = registry.registered


def load(name: str, backend: str = "c", robot: bool = False, nthread: int | None = None,
         max_worlds: int = 256, sensor: str = "noisy", camera=None, **overrides: Any) -> Env:
    """Load a registered scene by name with config overrides.

    Args:
      name: one of :func:`registered` (rolled_towel, plastic_sheet, peg_in_hole_unstretchable,
        peg_in_hole_stretchable, towel_folding, synthetic, and any scene added by
        :func:`register`); ``backend``, ``robot``, ``nthread`` and ``max_worlds`` apply to the
        MuJoCo scenes only.
      backend: ``"c"`` or ``"warp"``.
      robot: drive grippers through the YuMi IK.
      nthread: C backend rollout threads (default all cores).
      max_worlds: Warp backend: largest vmapped batch (contact memory is preallocated).
      sensor: what ``observe`` reports by default: ``"exact"``, ``"noisy"`` or ``"camera"``.
      camera: the depth camera's settings (:class:`fogpr_jax.sim.camera.CameraConfig` or a
        mapping of its fields; None: the scene's default).
      **overrides: :class:`~fogpr_jax.sim.scenes.SceneConfig` fields (e.g. ``count=(5, 5)``).
    """
    factory = registry.factory(name)
    if factory is not None:
        if sensor != "noisy" or camera is not None:
            overrides = dict(overrides, sensor=sensor, camera=camera)
        return factory(**overrides)
    return make(scenes.default_config(name, **overrides), backend=backend, robot=robot,
                nthread=nthread, max_worlds=max_worlds, sensor=sensor, camera=camera)
