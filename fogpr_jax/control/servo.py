r"""The FO-GPR visual-servo controller (Hu, Sun & Pan 2018, §IV-C), as one jitted pure step.

Each control step, with the current features :math:`x`, the goal :math:`x_d` and the model
:math:`H: \delta x \mapsto \delta p` learned online:

.. math::

    \mu, \sigma^2 = H(\eta\,(x_d - x) / s_x), \qquad
    \delta p \sim \mathcal{N}(\mu,\; (s\,\sigma)^2 I), \qquad
    \delta p \leftarrow \mathrm{clip}_{\|\cdot\| \le v_{max}}(\delta p) \text{ per gripper}

where :math:`s` is ``explore_scale`` (metres per step at the prior's unit variance; 0 gives the
mean) and :math:`s_x` is ``dx_scale``: the model sees feature velocities in units of ``dx_scale``
(training pairs and queries alike). Feature velocities per control step are millimetres while
σ_RBF = 0.6 and the mean's learning rate are O(1) numbers; without this scale the RBF kernel is
flat over all data (the GP then predicts the mean of past commands everywhere, a positive
feedback that drifts) and the linear mean barely learns. Learning uses the pair observed after the move, :math:`(\delta x_t = x_t - x_{t-1},
\delta p_{t-1})`, applied at the start of the next step (the same update, one call).

Robustness (every rescue is counted in the state, see :class:`ServoState`):

- *trust region*: the query :math:`q = \eta (x_d - x)/s_x` is shrunk to norm
  ``max_query`` × ρ when it is longer, where ρ is the RMS norm of the stored inputs for models
  that store points (FO-GPR, standard and offline GPR: fields ``X`` and ``mask``) and 1 (model
  input units) for the linear baseline. Far from the
  goal a long query lies outside the stored data, where the GP's variance is ~1 and its mean
  falls back to the poorly learned linear part; the shrunk query asks for a step of the size the
  model has seen, in the same direction, so the loop approaches the goal at the speed of its
  data (``n_query_clipped``). 0 disables it.
- *excitation gate*: a pair is learned once the commands since the last learned pair add up
  to ``min_learn_step`` (metres, per gripper): near the goal the commands shrink to the size of
  the sensing noise, and one-step pairs would teach the model noise (1 mm of point noise is a
  ~0.6 mm change of a 5-point centroid per step); spanning several small steps keeps the
  signal above it. A span reaching ``max_learn_span`` steps without enough motion is dropped
  (``n_gated``).
- *stall exploration*: the predictive variance says where the model has no data, not where
  its data are wrong; a confident model whose commands do nothing (ĝ of the adaptive gain below
  ``1 / max_boost``: a stall far from the goal) would explore nothing and learn nothing. There
  the command gets extra noise of std ``stall_explore`` × clip(1 − max_boost ĝ, 0, 1) ×
  min(1, ‖q‖), so that new pairs show the model the object's response
  (``n_stall_explore``). 0 disables it.
- *local map* (``local_rate``, not in the paper): the same stall also moves the command's mean,
  with the same weight, toward the damped inverse of a fast forward map fitted to the last
  few steps' commands and responses (normalised LMS), so that the object's response to the
  stall's exploration is acted on at once rather than only after the GP has learned it; near
  the goal the learned model's pairs are sparse and noisy where this map is fresh
  (``n_local``). 0 disables it.
- invalid features (lost points, NaN) command zero and learn nothing (``n_invalid``); a
  non-finite command is zeroed (``n_nonfinite``); the speed cap counts ``n_saturated``.
- *state input* (``servo(..., state_input=True)``, not in the paper): the model's input is
  :math:`z = (\delta x / s_x,\ (\bar x - x_0) / (s_x\,c))`, the feature change beside the
  state it happened at (:math:`\bar x`: the pair's midpoint; the query's state is the midpoint of
  the move it asks for; :math:`x_0`: the first valid features, a fixed origin that keeps the
  inputs O(1); :math:`c` = ``state_scale``), so the RBF kernel weighs pairs learned at similar
  shapes of the object and the learned map is the local one. Without it :math:`H(\delta x)` is
  one map for every shape, and pairs from other bends give confident wrong commands. The state
  is the object's, not the goal's: a new goal keeps what was learned. Build the model with
  ``mean_inputs`` = the feature size (configs do) so that its linear mean stays
  :math:`W\,\delta x` and only the kernel sees the state.
- *demonstration*: while ``t < demo_steps`` the step commands the caller's ``dp_demo``
  (a scripted or hand-guided move, as the paper moved the robot by hand at the start) and learns
  from it like any other move.

The controller takes any model of the ``fogpr_jax.gp.Model`` shape (FO-GPR, standard GPR, offline
GPR, the linear baseline). It is what users import into their own robot loops::

    ctrl = control.servo(model, n_grippers=2)
    state = ctrl.init(params)
    state, dp = ctrl.step(state, params, x, x_goal, key)   # jit-compiled, pure
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

__all__ = ["ControlParams", "ServoParams", "ServoState", "Controller", "servo", "COUNTERS"]

# The rescue counters of ServoState (reported per rollout in fogpr_jax.rollout.Metrics).
COUNTERS = ("n_invalid", "n_nonfinite", "n_query_clipped", "n_gated", "n_saturated", "n_unmeasured",
            "n_stall_explore", "n_local")


class ControlParams(NamedTuple):
    """Numeric controller settings (a vmappable pytree; sweeps vmap over these).

    Attributes:
      eta: gain on the feature error, the GP is queried at ``eta * (x_goal - x)``.
      max_speed: saturation of each gripper's displacement per control step (metres).
      explore_scale: std of the exploration noise per unit of predictive std (metres);
        0 commands the predictive mean.
      warmup_steps: number of initial random moves (the paper moved the robot by hand at first).
      warmup_scale: std of each coordinate of a warm-up move (metres).
      dx_scale: feature-velocity unit of the model's inputs (features per step); a scalar, or
        one per feature (``(dim_x,)``, a per-feature weighting of the inputs and queries).
      dp_scale: gripper-velocity unit of the model's outputs (metres per step).
      max_query: trust region: largest norm of the query eta*(x_goal - x)/dx_scale, in units of
        the RMS norm of the model's stored inputs (models without stored points: model-input
        units); 0 = no limit.
      min_learn_step: smallest gripper displacement (metres, largest over grippers, summed
        over the steps since the last learned pair) that is learned as a pair; smaller moves
        accumulate into a longer pair; 0 = learn every step's pair.
      max_learn_span: most steps one pair may span; a span that reaches it without enough
        motion is dropped (counted in ``n_gated``).
      demo_steps: number of initial steps that command the caller's ``dp_demo`` instead.
      demo_scale: size of the rollout's scripted demonstration, as a fraction of the scene's
        scripted goal motion (``fogpr_jax.rollout``; the controller itself only uses
        ``demo_steps``).
      demo_goal: how much of the rollout's demonstration follows the goal's own scripted motion
        (0: a motion of the same kind with an independent key, not toward the goal; 1: along
        the goal's motion, as a person guiding the arms toward the fold they want would; in
        between, a mix of the two). The rollout's option, as ``demo_scale``.
      gain_adapt: rate β of the progress estimate behind the adaptive gain (0 = off, the
        paper's fixed gain): the controller compares what each step's command did to the
        features with what it asked for, ĝ = EMA(Δx·r)/EMA(r·r) over the steps whose command
        was neither cut nor a warm-up/demonstration move, and queries the model at
        ``eta * boost``, boost = clip(1/ĝ, 1, max_boost) for ĝ ≥ 1/max_boost, tapering to 1 as
        clip(max_boost² ĝ, 1, max_boost) below. A model that asks too little of the object (an
        inverse model fitted to noisy feature changes is attenuated) is compensated; one whose
        commands do little or the wrong thing (ĝ near or below 0) is not pushed harder; near
        the goal, sensing noise biases ĝ up and the boost back to 1.
      max_boost: largest gain multiplier of the adaptive gain.
      stall_explore: std (metres per coordinate) of the extra exploration of a stall, where the
        commands achieve less than ``1 / max_boost`` of what they ask (ĝ of the adaptive gain,
        which must be on): a confident model (small predictive variance, hence little
        exploration) whose commands do nothing gets no new data and stays stuck. Scaled by
        clip(1 - max_boost ĝ, 0, 1) and by min(1, ‖query‖)^stall_fade (near the goal the query
        is short and the extra exploration with it); each step it is on counts in
        ``n_stall_explore``. 0 = off. Needs ``sample=True``.
      stall_fade: exponent of the stall exploration's fade with the query's length (1: in
        proportion to it; 2: as its square, so that it dies out faster near the goal).
      local_rate: rate of the local forward map (0 = off; needs ``gain_adapt``): a per-step
        normalised least-mean-squares fit F of the features' change on the commands since the
        last valid frame, both in model units (F ← F + rate·u eᵀ/(0.01 + uᵀu), u = Δp/dp_scale,
        e = Δx/dx_scale − Fᵀu). Where the commands stall (ĝ below ``1 / max_boost``) the
        command's mean moves toward the damped inverse of F, (F Fᵀ + λ I)⁻¹ F q, with weight
        clip(1 − max_boost ĝ, 0, 1), the stall exploration's: the last few steps' response of
        the object, where the learned model's commands do nothing (each such step counts in
        ``n_local``). The stall exploration's steps are what it learns from.
      local_damping: λ of the local map's damped inverse (model units; > 0).
      state_scale: unit of the state part of the model's input (``state_input``), as a multiple
        of ``dx_scale``: states this far apart (in feature units, ``state_scale * dx_scale``)
        are one RBF input unit apart, like two feature changes one ``dx_scale`` apart.
      min_seen: smallest fraction of the feedback points measured in a frame (not held or
        predicted by the tracker) for that frame to end or anchor a learned pair (the caller
        passes the fraction as ``seen``); 0 = learn from estimates too. A lost point's
        estimate is good enough to act on but its error (millimetres after a few frames, and
        a jump when the point is found again) would be learned as the object's response.
    """

    eta: float = 0.1
    max_speed: float = 0.01
    explore_scale: float = 0.002
    warmup_steps: int = 0
    warmup_scale: float = 0.005
    dx_scale: float = 0.005
    dp_scale: float = 0.01
    max_query: float = 0.0
    min_learn_step: float = 0.0
    max_learn_span: int = 10
    demo_steps: int = 0
    demo_scale: float = 0.5
    demo_goal: float = 0.0
    gain_adapt: float = 0.0
    max_boost: float = 3.0
    stall_explore: float = 0.0
    stall_fade: float = 1.0
    min_seen: float = 0.0
    state_scale: float = 10.0
    local_rate: float = 0.0
    local_damping: float = 0.1


class ServoParams(NamedTuple):
    """Everything numeric the controller step needs: the model's params and the controller's."""

    gp: Any
    ctrl: ControlParams = ControlParams()


class ServoState(NamedTuple):
    """Controller state: the model's state plus the last observation and command.

    Attributes:
      model: the model's state pytree.
      x_prev: (dim_x,) features at the anchor: the last step a pair was learned from (the
        previous step when every pair is learned, ``min_learn_step = 0``).
      dp_prev: (dim_y,) commands summed since the anchor (the last command when
        ``min_learn_step = 0``).
      has_prev: whether ``x_prev``/``dp_prev`` hold an anchor (False before the first valid step).
      span: steps since the anchor.
      t: number of steps taken.
      var: predictive variance at the last query (for traces).
      n_invalid: steps with invalid features (zero command, nothing learned).
      n_nonfinite: commands that came out non-finite and were zeroed.
      n_query_clipped: queries shrunk to ``max_query`` (trust region).
      n_gated: spans dropped unlearned: ``max_learn_span`` steps without ``min_learn_step`` of
        motion.
      n_saturated: commands cut to ``max_speed``.
      n_unmeasured: spans dropped unlearned because an end frame had fewer than ``min_seen``
        of its points measured.
      n_stall_explore: steps with a stall's extra exploration (``stall_explore``).
      n_local: steps whose command mean was moved toward the local map's (``local_rate``).
      anchor_seen: whether the anchor frame had ``min_seen`` of its points measured.
      x_last: (dim_x,) features at the last step; req_last: (dim_x,) the feature change the
        last command asked for, in the model's input units (``dx_scale``; zero when it was not
        a plain control step: invalid, cut, warm-up or demonstration); prog_num, prog_den:
        EMAs of Δx·r and r·r in those units (adaptive gain);
        boost: the gain multiplier used at the last step (1 with ``gain_adapt = 0``).
      x_ref: (dim_x,) the first valid features: the origin of the state input
        (``state_input``; zeros before the first valid step).
      F_loc: (dim_y, dim_x) the local forward map (``local_rate``; zeros while off).
      dp_loc: (dim_y,) the commands since the last valid frame (the local map's input).
    """

    model: Any
    x_prev: jax.Array
    dp_prev: jax.Array
    has_prev: jax.Array
    span: jax.Array
    t: jax.Array
    var: jax.Array
    n_invalid: jax.Array
    n_nonfinite: jax.Array
    n_query_clipped: jax.Array
    n_gated: jax.Array
    n_saturated: jax.Array
    n_unmeasured: jax.Array
    n_stall_explore: jax.Array
    n_local: jax.Array
    anchor_seen: jax.Array
    x_last: jax.Array
    req_last: jax.Array
    prog_num: jax.Array
    prog_den: jax.Array
    boost: jax.Array
    x_ref: jax.Array
    F_loc: jax.Array
    dp_loc: jax.Array


class Controller(NamedTuple):
    """``init(params) -> ServoState`` and ``step(state, params, x, x_goal, key, valid=True)``.

    ``model`` is the model it was built around; ``with_model(other)`` builds the same
    controller (same options) around another model of the same shapes, e.g. a specialised
    variant for a compiled robot loop (``fogpr_jax.control.loop``).
    """

    init: Callable[..., ServoState]
    step: Callable[..., tuple[ServoState, jax.Array]]
    dim_x: int
    n_grippers: int
    model: Any = None
    with_model: Callable[[Any], Controller] | None = None


def _spd_solve(a: jax.Array, b: jax.Array) -> jax.Array:
    """``a⁻¹ b`` for a small symmetric positive-definite ``a``, by a Cholesky factorisation
    unrolled over its (static) size: elementwise operations and dots only, no LAPACK call, so
    a compiled robot loop's step stays one kernel (``fogpr_jax.control.loop``)."""
    n = a.shape[0]
    L = jnp.zeros_like(a)
    for j in range(n):
        d = jnp.sqrt(a[j, j] - jnp.dot(L[j, :j], L[j, :j]))
        L = L.at[j, j].set(d).at[j + 1:, j].set((a[j + 1:, j] - L[j + 1:, :j] @ L[j, :j]) / d)
    y = jnp.zeros_like(b)
    for i in range(n):
        y = y.at[i].set((b[i] - jnp.dot(L[i, :i], y[:i])) / L[i, i])
    x = jnp.zeros_like(b)
    for i in reversed(range(n)):
        x = x.at[i].set((y[i] - jnp.dot(L[i + 1:, i], x[i + 1:])) / L[i, i])
    return x


def _clip_per_gripper(dp: jax.Array, n_grippers: int, max_speed):
    """(clipped dp, whether any gripper was cut)."""
    d = dp.reshape(n_grippers, -1)
    norm = jnp.linalg.norm(d, axis=-1, keepdims=True)
    scale = jnp.minimum(1.0, max_speed / jnp.maximum(norm, jnp.finfo(d.dtype).tiny))
    return (d * scale).reshape(dp.shape), jnp.any(scale < 1.0)


def _radius_inputs(model_state):
    """What :func:`_data_radius` reads: the stored inputs and their mask (or nothing)."""
    X, mask = getattr(model_state, "X", None), getattr(model_state, "mask", None)
    return (X, mask) if X is not None and mask is not None else ()


def _data_radius(model_state, dtype):
    """RMS norm of the stored inputs (1 for models that store none, or before any point).

    ``model_state`` is a model state or ``(X, mask)``.
    """
    if isinstance(model_state, tuple) and not hasattr(model_state, "_fields"):
        X, mask = model_state if model_state else (None, None)
    else:
        X, mask = getattr(model_state, "X", None), getattr(model_state, "mask", None)
    if X is None or mask is None:
        return jnp.asarray(1.0, dtype)
    n = jnp.sum(mask)
    ms = jnp.sum(jnp.where(mask, jnp.sum(X * X, axis=-1), 0)) / jnp.maximum(n, 1)
    return jnp.where(n > 0, jnp.sqrt(ms), 1.0).astype(dtype)


def servo(model, n_grippers: int, *, sample: bool = True, mirror: bool = False, state_input: bool = False,
          dtype=None) -> Controller:
    """Build the visual-servo controller around a model ``H: dx -> dp``.

    Args:
      model: a ``fogpr_jax.gp.Model`` (``init``, ``update``, ``predict``; ``dim_x``, ``dim_y``).
      n_grippers: grippers sharing the output; ``model.dim_y`` must be ``3 * n_grippers``.
      sample: sample ``dp`` from the predictive distribution (exploration) when True; else
        the mean is used regardless of ``explore_scale``.
      mirror: also learn the mirrored pair ``(-dx, -dp)`` from each move (quasi-static
        deformation is locally reversible). Not in the paper; it makes the learned map (nearly)
        odd, so the command vanishes at the goal. Needed where features are fewer than gripper
        coordinates (rolled towel: 4 from 6): there the gripper motions that leave the features
        unchanged are learned as a non-zero command at ``dx = 0``, which then feeds itself (a
        random walk along the null space; seen on the synthetic rope). Costs a second update.
      state_input: the model sees the state beside the feature change (module docstring):
        ``model.dim_x`` must then be twice the feature size, which is the controller's
        ``dim_x``.
      dtype: float dtype of the controller's arrays (default: the model's, else float64).

    Returns:
      A :class:`Controller`; its ``step`` is pure and jittable.
    """
    dim_x, dim_y = int(model.dim_x), int(model.dim_y)
    if state_input:
        if dim_x % 2:
            raise ValueError(f"state_input=True needs model.dim_x = 2 * the feature size (the feature "
                             f"change beside the state), got the odd dim_x={dim_x}")
        dim_x //= 2
    if dim_y != 3 * n_grippers:
        raise ValueError(
            f"model.dim_y must be 3 * n_grippers = {3 * n_grippers} (a 3-D velocity per gripper), "
            f"got {dim_y}; build the model with dim_y={3 * n_grippers}"
        )
    dtype = dtype or getattr(model, "dtype", None) or jnp.float64

    def radius_inputs(model_state):
        # the trust region measures the feature-change part of the stored inputs only
        ins = _radius_inputs(model_state)
        return (ins[0][..., :dim_x], ins[1]) if ins and state_input else ins

    def init(params: ServoParams) -> ServoState:
        return ServoState(
            model=model.init(params.gp),
            x_prev=jnp.zeros((dim_x,), dtype),
            dp_prev=jnp.zeros((dim_y,), dtype),
            has_prev=jnp.asarray(False),
            span=jnp.asarray(0, jnp.int32),
            t=jnp.asarray(0, jnp.int32),
            var=jnp.asarray(1.0, dtype),
            **{k: jnp.asarray(0, jnp.int32) for k in COUNTERS},
            anchor_seen=jnp.asarray(False),
            x_last=jnp.zeros((dim_x,), dtype),
            req_last=jnp.zeros((dim_x,), dtype),
            prog_num=jnp.zeros((), dtype),
            prog_den=jnp.zeros((), dtype),
            boost=jnp.ones((), dtype),
            x_ref=jnp.zeros((dim_x,), dtype),
            F_loc=jnp.zeros((dim_y, dim_x), dtype),
            dp_loc=jnp.zeros((dim_y,), dtype),
        )

    def _check(name, a, n):
        if a.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},) (the model's dim_x), got {a.shape}")

    def step(state: ServoState, params: ServoParams, x, x_goal, key, valid=True, dp_demo=None, seen=1.0):
        """One control step.

        Args:
          state: the controller state.
          params: :class:`ServoParams`.
          x: (dim_x,) current features.
          x_goal: (dim_x,) goal features.
          key: PRNG key for exploration/warm-up noise.
          valid: False when the features could not be computed this step (lost points): the
            model does not learn from this step and the command is zero (``n_invalid``).
            Non-finite features count as invalid.
          dp_demo: optional (3 * n_grippers,) demonstration move, commanded while
            ``t < params.ctrl.demo_steps`` (learned from like any other move).
          seen: fraction of the feedback points measured this frame (1: all; the rest are
            the tracker's estimates); a pair is learned only between frames with at least
            ``params.ctrl.min_seen`` of them (``n_unmeasured``).

        Returns:
          ``(state, dp)`` with ``dp`` of shape (3 * n_grippers,).
        """
        x = jnp.asarray(x, dtype)
        x_goal = jnp.asarray(x_goal, dtype)
        _check("x", x, dim_x)
        _check("x_goal", x_goal, dim_x)
        cp = params.ctrl
        valid = jnp.asarray(valid) & jnp.all(jnp.isfinite(x))

        # Learn from the moves since the anchor: (x_t - x_anchor) was caused by the commands
        # summed since then, once they add up to min_learn_step (a pair of small noisy moves
        # teaches noise: the span grows until the signal does, up to max_learn_span steps).
        big = jnp.max(jnp.linalg.norm(state.dp_prev.reshape(n_grippers, 3), axis=-1)) >= cp.min_learn_step
        too_long = state.span >= cp.max_learn_span
        measured = jnp.asarray(seen, dtype) >= cp.min_seen
        learn = state.has_prev & valid & big & measured & state.anchor_seen
        gated = state.has_prev & valid & ~big & too_long  # span exhausted: dropped, not learned
        # An estimated end frame: the span goes on to the next measured frame (a held anchor
        # is dropped at the first measured one; a span that runs out is dropped too).
        unmeasured = state.has_prev & valid & big & ~learn & ((measured & ~state.anchor_seen) | too_long)
        re_anchor = valid & (learn | gated | unmeasured | ~state.has_prev)
        # cond, not where: a single robot loop then skips the O(M^2) update (vmap turns it into
        # a select, which is what a batch needs anyway).
        dx_obs = (x - state.x_prev) / cp.dx_scale
        dp_obs = state.dp_prev / cp.dp_scale
        x_ref = jnp.where(state.has_prev, state.x_ref, x)  # the first valid frame's features

        def with_state(dz, x_mid):
            """The model's input: ``dz`` beside the state ``x_mid`` (``state_input``), else ``dz``."""
            if not state_input:
                return dz
            return jnp.concatenate([dz, (x_mid - x_ref) / (cp.dx_scale * jnp.asarray(cp.state_scale, dtype))])

        def learn_fn(s):
            x_mid = 0.5 * (x + state.x_prev)
            s = model.update(s, params.gp, with_state(dx_obs, x_mid), dp_obs)
            if mirror:
                s = model.update(s, params.gp, with_state(-dx_obs, x_mid), -dp_obs)
            return s

        model_state = jax.lax.cond(learn, learn_fn, lambda s: s, state.model)

        # Adaptive gain: how much of what the last command asked for did the features do? (In
        # the model's input units, so that a per-feature dx_scale weights it as it weights the
        # queries; with a scalar dx_scale the ratio is the same in feature units.)
        beta = jnp.asarray(cp.gain_adapt, dtype)
        r = state.req_last
        rr = jnp.dot(r, r)
        upd_prog = (beta > 0) & valid & (rr > 0)
        prog_num = jnp.where(upd_prog, (1 - beta) * state.prog_num
                             + beta * jnp.dot((x - state.x_last) / cp.dx_scale, r), state.prog_num)
        prog_den = jnp.where(upd_prog, (1 - beta) * state.prog_den + beta * rr, state.prog_den)
        # The local forward map (ControlParams.local_rate): a fast NLMS fit of each valid
        # frame's feature change on the commands since the last valid frame.
        lrate = jnp.asarray(cp.local_rate, dtype)
        u = state.dp_loc / cp.dp_scale
        e_loc = (x - state.x_last) / cp.dx_scale - state.F_loc.T @ u
        upd_loc = (lrate > 0) & valid & state.has_prev & (jnp.dot(u, u) > 0)
        F_loc = jnp.where(upd_loc, state.F_loc + lrate * jnp.outer(u, e_loc) / (1e-2 + jnp.dot(u, u)),
                          state.F_loc)
        max_boost = jnp.maximum(jnp.asarray(cp.max_boost, dtype), 1.0)
        g_hat = prog_num / jnp.maximum(prog_den, jnp.finfo(dtype).tiny)
        # 1/ĝ up to max_boost at ĝ = 1/max_boost; below that the model's direction is in doubt
        # (little or negative progress: a wrong model, not a short one) and the boost tapers
        # back to 1 (max_boost² ĝ), so a wrong model is never pushed harder.
        inv = jnp.where(g_hat >= 1.0 / max_boost, 1.0 / jnp.maximum(g_hat, 1.0 / max_boost), max_boost**2 * g_hat)
        boost = jnp.where((beta > 0) & (prog_den > 0), jnp.clip(inv, 1.0, max_boost), 1.0)

        q = cp.eta * boost * (x_goal - x) / cp.dx_scale
        q_norm = jnp.linalg.norm(q)
        # The data radius is an O(M d) pass over the stored inputs that only the trust region
        # uses: skipped while it is off (max_query = 0; the radius is then 0 either way).
        radius = jax.lax.cond(jnp.asarray(cp.max_query) > 0,
                              lambda ms: cp.max_query * _data_radius(ms, dtype),
                              lambda ms: jnp.zeros((), dtype), radius_inputs(model_state))
        clip_q = (cp.max_query > 0) & (q_norm > radius)
        q = jnp.where(clip_q, q * (radius / jnp.maximum(q_norm, jnp.finfo(dtype).tiny)), q)
        mean, var = model.predict(model_state, params.gp, with_state(q, x + 0.5 * cp.dx_scale * q))
        mean = mean.astype(dtype) * cp.dp_scale
        var = jnp.maximum(jnp.asarray(var, dtype), 0.0)
        G_loc = F_loc @ F_loc.T + jnp.asarray(cp.local_damping, dtype) * jnp.eye(dim_y, dtype=dtype)
        mean_loc = _spd_solve(G_loc, F_loc @ q) * cp.dp_scale
        # How far short of 1/max_boost the progress falls: the weight of a stall, shared by the
        # local map and the stall exploration.
        shortfall = jnp.where((beta > 0) & (prog_den > 0), jnp.clip(1.0 - max_boost * g_hat, 0.0, 1.0), 0.0)
        w_loc = jnp.where(lrate > 0, shortfall, 0.0)
        mean = (1.0 - w_loc) * mean + w_loc * mean_loc
        k_explore, k_warm = jax.random.split(key)
        # A stall: the commands achieve less than 1/max_boost of what they ask (ĝ below the
        # boost's taper), however confident the model is; exploration then scales with the
        # shortfall and the query's length (ControlParams.stall_explore).
        stall_w = shortfall
        fade = jnp.minimum(1.0, q_norm)
        fade = jnp.where(jnp.asarray(cp.stall_fade) == 1, fade, fade ** jnp.asarray(cp.stall_fade, dtype))
        stall_w = stall_w * fade * (jnp.asarray(cp.stall_explore, dtype) > 0)
        if sample:
            noise = jax.random.normal(k_explore, (dim_y,), dtype)
            std = cp.explore_scale * jnp.sqrt(var) + cp.stall_explore * stall_w
            dp = mean + std * noise
        else:
            dp = mean
            stall_w = jnp.zeros_like(stall_w)
        warm = jax.random.normal(k_warm, (dim_y,), dtype) * cp.warmup_scale
        dp = jnp.where(state.t < cp.warmup_steps, warm, dp)
        if dp_demo is not None:
            dp_demo = jnp.asarray(dp_demo, dtype).reshape(dim_y)
            dp = jnp.where(state.t < cp.demo_steps, dp_demo, dp)
        scripted = (state.t < cp.warmup_steps) | (state.t < cp.demo_steps)
        finite = jnp.all(jnp.isfinite(dp))
        dp = jnp.where(valid & finite, dp, jnp.zeros_like(dp))
        dp, saturated = _clip_per_gripper(dp, n_grippers, jnp.asarray(cp.max_speed, dtype))
        one = lambda c: jnp.asarray(c, jnp.int32)  # noqa: E731

        new = ServoState(
            model=model_state,
            x_prev=jnp.where(re_anchor, x, state.x_prev),
            dp_prev=jnp.where(re_anchor, 0.0, state.dp_prev) + dp,
            has_prev=state.has_prev | valid,
            span=jnp.where(re_anchor, 1, state.span + 1).astype(jnp.int32),
            t=state.t + 1,
            var=var,
            n_invalid=state.n_invalid + one(~valid),
            n_nonfinite=state.n_nonfinite + one(valid & ~finite),
            n_query_clipped=state.n_query_clipped + one(valid & clip_q),
            n_gated=state.n_gated + one(gated),
            n_saturated=state.n_saturated + one(valid & saturated),
            n_unmeasured=state.n_unmeasured + one(unmeasured),
            n_stall_explore=state.n_stall_explore + one(valid & ~scripted & (stall_w > 0)),
            n_local=state.n_local + one(valid & ~scripted & (w_loc > 0)),
            anchor_seen=jnp.where(re_anchor, measured, state.anchor_seen),
            x_last=jnp.where(valid, x, state.x_last),
            req_last=jnp.where(valid & finite & ~saturated & ~scripted, q, 0.0),
            prog_num=prog_num,
            prog_den=prog_den,
            boost=boost,
            x_ref=jnp.where(valid, x_ref, state.x_ref) if state_input else state.x_ref,
            F_loc=F_loc,
            dp_loc=jnp.where(valid, 0.0, state.dp_loc) + dp,
        )
        return new, dp

    def with_model(other) -> Controller:
        return servo(other, n_grippers, sample=sample, mirror=mirror, state_input=state_input, dtype=dtype)

    return Controller(init=init, step=step, dim_x=dim_x, n_grippers=n_grippers, model=model,
                      with_model=with_model)
