r"""The rollout engine: one ``lax.scan`` joining scene, features and controller.

Each control step::

    lost = sensing.dropout_step(lost, ...)    # which points the sensor loses (bursts)
    obs  = env.observe(state, lost=lost)      # feedback points (noise, dropout)
    trk, est, fresh = tracker_step(trk, obs)  # Kalman filter per point: hold/predict lost ones
    x    = C(est, fresh)                      # features (float64 from here on); valid=False if
                                              # a point is stale or too few are fresh
    ctrl, dp = controller.step(ctrl, x, x_goal, dp_demo)   # learn from the last move, then act
    state = env.step(state, dp)               # grippers move (through the robot's IK), physics

During the first ``ctrl.demo_steps`` steps the command is a scripted demonstration (the scene's
scripted goal motion with an independent key, scaled by ``ctrl.demo_scale``: a move toward a fold
of the same kind as the goal's, not toward the goal itself; with ``ctrl.demo_goal`` = 1 the goal's
own motion instead, as a person guiding the arms toward the fold they want), as the paper moved
the robot by hand at the start; the controller learns from those moves. Scenes without a
scripted motion (the synthetic rope) ignore it.

The whole episode is one jitted function of ``(params, key)``; ``jax.vmap`` over both runs many
worlds, seeds and parameter settings in one compiled program (see :func:`batched`). A seed fully
determines a rollout.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fogpr_jax import features as features_lib
from fogpr_jax.control.servo import COUNTERS, ControlParams, ServoParams, servo
from fogpr_jax.features.tracker import TrackerParams, tracker_init, tracker_step
from fogpr_jax.sim import sensing
from fogpr_jax.sim.contract import Scene

__all__ = ["RolloutParams", "Metrics", "Trace", "Rollout", "make_rollout", "batched",
           "demonstration_move"]


class RolloutParams(NamedTuple):
    """All numeric settings of a rollout (vmappable): model, controller, scene and tracker."""

    gp: Any
    ctrl: ControlParams
    env: Any
    tracker: TrackerParams = TrackerParams()


class Metrics(NamedTuple):
    """Per-rollout results (scalars; leading batch axes under vmap).

    Attributes:
      success: the true feature error stayed below ``tol`` for the last ``success_window`` steps.
      final_error: true feature error ``||x - x_goal||`` after the last step.
      initial_error: the error before the first step.
      steps_to_converge: steps until the error entered ``tol`` for good (``n_steps`` if never).
      effort: sum over steps of the commanded gripper displacement norm (metres).
      sim_failed: the scene became non-finite and was frozen.
      n_floored: steps on which a command was stopped at the scene's floor (a gripper would
        have gone into the table; 0 for scenes without one).
      n_gapped: steps on which a command was cut at the scene's ``gripper_min_gap`` (the
        grippers would have come closer; 0 for scenes without one).
      gp_guard: numerical recoveries in the model (pivot/Schur guards).
      gp_skipped: observations the model skipped (non-finite input).
      lost_frac: mean fraction of feedback points the sensor lost over the episode.
      stale_frac: mean fraction of feedback points the tracker could not vouch for (never seen
        or lost for more than ``tracker.max_age`` frames).
      track_rmse: RMS error of the tracked feedback points against the true ones [m].
      n_invalid, n_nonfinite, n_query_clipped, n_gated, n_saturated, n_unmeasured,
      n_stall_explore, n_local: the
        controller's rescue counters (``fogpr_jax.control.ServoState``): steps with invalid
        features (zero command), non-finite commands zeroed, queries shrunk by the trust region,
        spans dropped unlearned (``max_learn_span`` steps without ``min_learn_step`` of motion),
        commands cut to ``max_speed``, spans dropped because an end frame had fewer than
        ``controller.min_seen`` of its feedback points measured, steps with a stall's extra
        exploration (``controller.stall_explore``), steps whose command moved toward the local
        map's (``controller.local_rate``).
      gp_sigma_rbf, gp_sigma_n: the model's σ_RBF and σ_n at the end (learned online when
        ``model.hyper_every > 0``; NaN for models without them); gp_hyper_clamped: times an
        adapted value was clipped to its bounds.
      gain_boost: mean over the control steps of the adaptive gain's multiplier
        (``controller.gain_adapt``; 1 when off).
    """

    success: jax.Array
    final_error: jax.Array
    initial_error: jax.Array
    steps_to_converge: jax.Array
    effort: jax.Array
    sim_failed: jax.Array
    n_floored: jax.Array
    n_gapped: jax.Array
    gp_guard: jax.Array
    gp_skipped: jax.Array
    lost_frac: jax.Array
    stale_frac: jax.Array
    track_rmse: jax.Array
    n_invalid: jax.Array
    n_nonfinite: jax.Array
    n_query_clipped: jax.Array
    n_gated: jax.Array
    n_saturated: jax.Array
    n_unmeasured: jax.Array
    n_stall_explore: jax.Array
    n_local: jax.Array
    gp_sigma_rbf: jax.Array
    gp_sigma_n: jax.Array
    gp_hyper_clamped: jax.Array
    gain_boost: jax.Array


class Trace(NamedTuple):
    """Per-step records, every ``stride`` steps: (T // stride, ...)."""

    error: jax.Array     # true feature error
    dp: jax.Array        # (dim_y,) command
    var: jax.Array       # predictive variance at the query
    boost: jax.Array     # the adaptive gain's multiplier (1 when off)
    lost: jax.Array      # (n_feedback,) bool: feedback points lost in that observation
    x_error: jax.Array   # (dim_x,) true features minus the goal's (which feature is off)
    grippers: jax.Array  # (dim_y,) where the grippers are after the step (what the robot reached)


class _Carry(NamedTuple):
    env: Any
    ctrl: Any
    tracker: Any
    sensor_lost: jax.Array  # (n_points,) bool: the sensor's dropout chain
    last_dp: jax.Array      # the last two commands (for the tracker's command-aware model):
                            # (2 * dim_y,) newest first; the physics' lag spreads a command
                            # over this frame and the next
    key: jax.Array
    effort: jax.Array
    lost: jax.Array
    stale: jax.Array
    track_se: jax.Array
    boost: jax.Array
    last_bad: jax.Array  # last step index at which the error was >= tol (-1: none yet)


class Rollout(NamedTuple):
    """``run(params, key) -> (Metrics, Trace)`` for one world; ``default_params()``."""

    run: Callable[[RolloutParams, jax.Array], tuple[Metrics, Trace]]
    default_params: Callable[[], RolloutParams]
    n_steps: int
    stride: int


def demonstration_move(env, key, goal_key, env_params, ctrl_params, dtype=None) -> jax.Array:
    """The per-step move (n_grippers, 3) of the rollout's scripted demonstration.

    ``demo_scale`` of a fold's total motion over ``demo_steps`` steps: the scene's scripted goal
    motion (``env.goal_actions``) of ``key`` mixed with that of ``goal_key`` (the goal's, the key
    ``env.reset`` used) by ``demo_goal`` (0: the own key's, 1: the goal's). Zero for a scene
    without a scripted motion. ``fogpr_jax.control.oracle`` users pass it as ``demo_move``.
    ``dtype``: of the move (default: JAX's default float).
    """
    dtype = dtype or jnp.result_type(float)
    if not hasattr(env, "goal_actions"):
        return jnp.zeros((env.n_grippers, 3), dtype)
    own = jnp.sum(env.goal_actions(key, env_params), axis=0).astype(dtype)
    toward = jnp.sum(env.goal_actions(goal_key, env_params), axis=0).astype(dtype)
    w = jnp.asarray(ctrl_params.demo_goal, dtype)
    n = jnp.maximum(jnp.asarray(ctrl_params.demo_steps, dtype), 1.0)
    return ctrl_params.demo_scale * ((1 - w) * own + w * toward) / n


def make_rollout(
    env: Scene,
    model,
    *,
    n_steps: int,
    tol: float,
    stride: int = 1,
    success_window: int = 10,
    sample: bool = True,
    mirror: bool = False,
    state_input: bool = False,
    gp_params=None,
) -> Rollout:
    """Build the rollout of ``model``'s controller on ``env``.

    Args:
      env: a scene (``fogpr_jax.sim.load(...)``; the contract is
        :class:`fogpr_jax.sim.contract.Scene`, plus ``feature_unit`` and ``goal_actions`` where
        the scene has them).
      model: a ``fogpr_jax.gp.Model`` with ``dim_x`` = the scene's feature size and
        ``dim_y = 3 * env.n_grippers``.
      n_steps: control steps per episode (static).
      tol: success tolerance on the feature error (feature units).
      stride: keep every ``stride``-th step in the trace; must divide ``n_steps``.
      success_window: steps at the end the error must stay below ``tol``.
      sample: sample the command (exploration) or use the predictive mean.
      mirror: also learn each move's mirror (see ``fogpr_jax.control.servo``).
      state_input: the model sees the state beside the feature change (``model.dim_x`` is
        then twice the feature size; see ``fogpr_jax.control.servo``).
      gp_params: default model params (``fogpr_jax.gp.GPParams()`` if None).

    Returns:
      A :class:`Rollout`.
    """
    if n_steps < 1 or stride < 1 or n_steps % stride:
        raise ValueError(f"stride ({stride}) must be >= 1 and divide n_steps ({n_steps})")
    if not 1 <= success_window <= n_steps:
        raise ValueError(f"success_window must be in [1, n_steps={n_steps}], got {success_window}")
    spec = features_lib.make_spec(env.feature, **dict(env.feature_kwargs))
    want = 2 * spec.dim if state_input else spec.dim
    if want != model.dim_x:
        raise ValueError(
            f"the scene's feature '{env.feature}' is {spec.dim}-D but the model has dim_x="
            f"{model.dim_x}; build the model with dim_x={want}"
            + (" (the feature change beside the state: state_input=True)" if state_input else "")
        )
    ctrl = servo(model, env.n_grippers, sample=sample, mirror=mirror, state_input=state_input)
    dtype = getattr(model, "dtype", None) or jnp.float64
    # Feature units: the scene's feature changes feature_unit times as much per metre of gripper
    # motion as a metric feature (1 for centroids, positions, distances); dx_scale is given in
    # metric units and scaled here, so one parameter set serves every task.
    feature_unit = float(getattr(env, "feature_unit", 1.0))
    weights = tuple(getattr(env, "feature_weights", ()) or ())
    if weights:
        w = np.asarray(weights, float)
        if w.shape != (spec.dim,) or not np.all(np.isfinite(w) & (w > 0)):
            raise ValueError(f"feature_weights must hold {spec.dim} positive finite numbers (one per "
                             f"dimension of the feature '{env.feature}'), got {weights}")
        # per-feature unit of the controller's inputs: dx_scale * feature_unit / weight
        feature_unit = feature_unit / w

    def feats(points, mask):
        x, valid = features_lib.compute(spec, points, mask)
        return x.astype(dtype), valid

    def default_params() -> RolloutParams:
        from fogpr_jax import gp as gp_lib

        return RolloutParams(
            gp=gp_params if gp_params is not None else gp_lib.GPParams(),
            ctrl=ControlParams(max_speed=env.max_step),
            env=env.default_params(),
            tracker=TrackerParams(),
        )

    def x_error_of(env_state, p_env, x_goal):
        # True features minus the goal's, from the noise-free feedback points (every scene
        # provides true_feedback); metrics and traces report its norm.
        pts = env.true_feedback(env_state, p_env)
        x_true, _ = feats(pts, jnp.ones(pts.shape[:1], bool))
        return x_true - x_goal

    def run(params: RolloutParams, key) -> tuple[Metrics, Trace]:
        k_reset, k_loop, k_sense, k_demo = jax.random.split(key, 4)
        env_state = env.reset(k_reset, params.env)
        gp_mask = jnp.ones(env_state.goal_points.shape[:1], bool)
        x_goal, _ = feats(env_state.goal_points, gp_mask)
        sp = ServoParams(gp=params.gp, ctrl=params.ctrl._replace(
            dx_scale=params.ctrl.dx_scale * jnp.asarray(feature_unit, dtype)))
        e0 = jnp.linalg.norm(x_error_of(env_state, params.env, x_goal))
        p_drop, burst = params.env.dropout_prob, params.env.dropout_burst
        dp_demo = demonstration_move(env, k_demo, k_reset, params.env, params.ctrl,
                                     dtype).reshape(-1)

        def one_step(carry: _Carry, t):
            key, k_obs, k_ctrl, k_lost = jax.random.split(carry.key, 4)
            lost_pts = sensing.dropout_step(carry.sensor_lost, k_lost, p_drop, burst)
            obs = env.observe(carry.env, params.env, k_obs, lost=lost_pts)
            trk, est, fresh = tracker_step(carry.tracker, params.tracker, obs.feedback, obs.feedback_mask,
                                           carry.last_dp)
            x, valid = feats(est, fresh)
            ctrl_state, dp = ctrl.step(carry.ctrl, sp, x, x_goal, k_ctrl, valid, dp_demo=dp_demo,
                                        seen=jnp.mean(obs.feedback_mask.astype(dtype)))
            true_fb = env.true_feedback(carry.env, params.env)
            se = jnp.mean(jnp.where(fresh[:, None], (est - true_fb) ** 2, 0.0))
            env_state = env.step(carry.env, params.env, dp.reshape(env.n_grippers, 3))
            x_err = x_error_of(env_state, params.env, x_goal)
            err = jnp.linalg.norm(x_err)
            lost = ~obs.feedback_mask
            new = _Carry(
                env=env_state,
                ctrl=ctrl_state,
                tracker=trk,
                sensor_lost=lost_pts,
                last_dp=jnp.concatenate([dp, carry.last_dp[: dp.shape[0]]]),
                key=key,
                effort=carry.effort + jnp.linalg.norm(dp),
                lost=carry.lost + jnp.mean(lost),
                stale=carry.stale + jnp.mean(~fresh),
                track_se=carry.track_se + se,
                boost=carry.boost + ctrl_state.boost,
                last_bad=jnp.where(err >= tol, t.astype(jnp.int32), carry.last_bad),
            )
            return new, Trace(err, dp, ctrl_state.var, ctrl_state.boost, lost, x_err,
                              env_state.grippers.reshape(-1).astype(dtype))

        def strided(carry, t0):
            carry, tr = jax.lax.scan(one_step, carry, t0 + jnp.arange(stride))
            return carry, jax.tree.map(lambda a: a[-1], tr)

        n_pts = env.n_points
        carry = _Carry(
            env=env_state,
            ctrl=ctrl.init(sp),
            tracker=tracker_init(len(env.feedback_idx), dtype, n_command=6 * env.n_grippers),
            sensor_lost=sensing.dropout_init(k_sense, n_pts, p_drop, burst),
            last_dp=jnp.zeros((6 * env.n_grippers,), dtype),
            key=k_loop,
            effort=jnp.zeros((), dtype),
            lost=jnp.zeros((), dtype),
            stale=jnp.zeros((), dtype),
            track_se=jnp.zeros((), dtype),
            boost=jnp.zeros((), dtype),
            last_bad=jnp.asarray(-1, jnp.int32),
        )
        carry, trace = jax.lax.scan(strided, carry, jnp.arange(0, n_steps, stride))
        final_err = jnp.linalg.norm(x_error_of(carry.env, params.env, x_goal))
        ms = carry.ctrl.model
        metrics = Metrics(
            success=(carry.last_bad < n_steps - success_window) & ~carry.env.failed,
            final_error=final_err,
            initial_error=e0,
            steps_to_converge=(carry.last_bad + 1).astype(jnp.int32),
            effort=carry.effort,
            sim_failed=carry.env.failed,
            n_floored=jnp.asarray(getattr(carry.env, "n_floored", 0), jnp.int32),
            n_gapped=jnp.asarray(getattr(carry.env, "n_gapped", 0), jnp.int32),
            gp_guard=jnp.asarray(ms.n_guard, jnp.int32),
            gp_skipped=jnp.asarray(ms.n_skipped, jnp.int32),
            lost_frac=carry.lost / n_steps,
            stale_frac=carry.stale / n_steps,
            track_rmse=jnp.sqrt(carry.track_se / n_steps),
            **{k: getattr(carry.ctrl, k) for k in COUNTERS},
            gp_sigma_rbf=jnp.asarray(getattr(ms, "sigma_rbf", jnp.nan), dtype),
            gp_sigma_n=jnp.asarray(getattr(ms, "sigma_n", jnp.nan), dtype),
            gp_hyper_clamped=jnp.asarray(getattr(ms, "n_hyper_clamped", 0), jnp.int32),
            gain_boost=carry.boost / n_steps,
        )
        return metrics, trace

    return Rollout(run=run, default_params=default_params, n_steps=n_steps, stride=stride)


def batched(rollout: Rollout, params_axes=0) -> Callable:
    """``jit(vmap(run))`` over (params, keys): ``params_axes`` is a pytree prefix of in_axes
    (0 for batched leaves, None for shared ones)."""
    return jax.jit(jax.vmap(rollout.run, in_axes=(params_axes, 0)))
