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

__all__ = ["ControlParams", "ServoParams", "ServoState", "Controller", "servo"]


class ControlParams(NamedTuple):
    """Numeric controller settings (a vmappable pytree; sweeps vmap over these).

    Attributes:
      eta: gain on the feature error, the GP is queried at ``eta * (x_goal - x)``.
      max_speed: saturation of each gripper's displacement per control step (metres).
      explore_scale: std of the exploration noise per unit of predictive std (metres);
        0 commands the predictive mean.
      warmup_steps: number of initial random moves (the paper moved the robot by hand at first).
      warmup_scale: std of each coordinate of a warm-up move (metres).
      dx_scale: feature-velocity unit of the model's inputs (features per step).
      dp_scale: gripper-velocity unit of the model's outputs (metres per step).
    """

    eta: float = 0.1
    max_speed: float = 0.01
    explore_scale: float = 0.002
    warmup_steps: int = 0
    warmup_scale: float = 0.005
    dx_scale: float = 0.005
    dp_scale: float = 0.01


class ServoParams(NamedTuple):
    """Everything numeric the controller step needs: the model's params and the controller's."""

    gp: Any
    ctrl: ControlParams = ControlParams()


class ServoState(NamedTuple):
    """Controller state: the model's state plus the last observation and command.

    Attributes:
      model: the model's state pytree.
      x_prev: (dim_x,) features at the previous step.
      dp_prev: (dim_y,) command issued at the previous step.
      has_prev: whether ``x_prev``/``dp_prev`` hold a real step (False before the first).
      t: number of steps taken.
      var: predictive variance at the last query (for traces).
    """

    model: Any
    x_prev: jax.Array
    dp_prev: jax.Array
    has_prev: jax.Array
    t: jax.Array
    var: jax.Array


class Controller(NamedTuple):
    """``init(params) -> ServoState`` and ``step(state, params, x, x_goal, key, valid=True)``."""

    init: Callable[..., ServoState]
    step: Callable[..., tuple[ServoState, jax.Array]]
    dim_x: int
    n_grippers: int


def _clip_per_gripper(dp: jax.Array, n_grippers: int, max_speed) -> jax.Array:
    d = dp.reshape(n_grippers, -1)
    norm = jnp.linalg.norm(d, axis=-1, keepdims=True)
    scale = jnp.minimum(1.0, max_speed / jnp.maximum(norm, jnp.finfo(d.dtype).tiny))
    return (d * scale).reshape(dp.shape)


def servo(model, n_grippers: int, *, sample: bool = True, mirror: bool = False, dtype=None) -> Controller:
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
      dtype: float dtype of the controller's arrays (default: the model's, else float64).

    Returns:
      A :class:`Controller`; its ``step`` is pure and jittable.
    """
    dim_x, dim_y = int(model.dim_x), int(model.dim_y)
    if dim_y != 3 * n_grippers:
        raise ValueError(
            f"model.dim_y must be 3 * n_grippers = {3 * n_grippers} (a 3-D velocity per gripper), "
            f"got {dim_y}; build the model with dim_y={3 * n_grippers}"
        )
    dtype = dtype or getattr(model, "dtype", None) or jnp.float64

    def init(params: ServoParams) -> ServoState:
        return ServoState(
            model=model.init(params.gp),
            x_prev=jnp.zeros((dim_x,), dtype),
            dp_prev=jnp.zeros((dim_y,), dtype),
            has_prev=jnp.asarray(False),
            t=jnp.asarray(0, jnp.int32),
            var=jnp.asarray(1.0, dtype),
        )

    def _check(name, a, n):
        if a.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},) (the model's dim_x), got {a.shape}")

    def step(state: ServoState, params: ServoParams, x, x_goal, key, valid=True):
        """One control step.

        Args:
          state: the controller state.
          params: :class:`ServoParams`.
          x: (dim_x,) current features.
          x_goal: (dim_x,) goal features.
          key: PRNG key for exploration/warm-up noise.
          valid: False when the features could not be computed this step (lost points): the
            model does not learn from this step and the command is zero.

        Returns:
          ``(state, dp)`` with ``dp`` of shape (3 * n_grippers,).
        """
        x = jnp.asarray(x, dtype)
        x_goal = jnp.asarray(x_goal, dtype)
        _check("x", x, dim_x)
        _check("x_goal", x_goal, dim_x)
        cp = params.ctrl
        valid = jnp.asarray(valid) & jnp.all(jnp.isfinite(x))

        # Learn from the move just made: (x_t - x_{t-1}) was caused by dp_{t-1}.
        learn = state.has_prev & valid
        # cond, not where: a single robot loop then skips the O(M^2) update (vmap turns it into
        # a select, which is what a batch needs anyway).
        dx_obs = (x - state.x_prev) / cp.dx_scale
        dp_obs = state.dp_prev / cp.dp_scale

        def learn_fn(s):
            s = model.update(s, params.gp, dx_obs, dp_obs)
            if mirror:
                s = model.update(s, params.gp, -dx_obs, -dp_obs)
            return s

        model_state = jax.lax.cond(learn, learn_fn, lambda s: s, state.model)

        mean, var = model.predict(model_state, params.gp, cp.eta * (x_goal - x) / cp.dx_scale)
        mean = mean.astype(dtype) * cp.dp_scale
        var = jnp.maximum(jnp.asarray(var, dtype), 0.0)
        k_explore, k_warm = jax.random.split(key)
        if sample:
            noise = jax.random.normal(k_explore, (dim_y,), dtype)
            dp = mean + cp.explore_scale * jnp.sqrt(var) * noise
        else:
            dp = mean
        warm = jax.random.normal(k_warm, (dim_y,), dtype) * cp.warmup_scale
        dp = jnp.where(state.t < cp.warmup_steps, warm, dp)
        dp = jnp.where(valid & jnp.all(jnp.isfinite(dp)), dp, jnp.zeros_like(dp))
        dp = _clip_per_gripper(dp, n_grippers, jnp.asarray(cp.max_speed, dtype))

        new = ServoState(
            model=model_state,
            x_prev=jnp.where(valid, x, state.x_prev),
            dp_prev=dp,
            has_prev=valid,
            t=state.t + 1,
            var=var,
        )
        return new, dp

    return Controller(init=init, step=step, dim_x=dim_x, n_grippers=n_grippers)
