r"""A reference for what any Jacobian-based servo can reach: the scene's true local Jacobian.

FO-GPR, the linear model and offline GPR all learn an inverse of the map from gripper motion to
feature motion and step along it. Whether a task's feature can be servoed that way at all is a
question about the scene and the feature, not the learner: :func:`oracle_rollout` answers it
by measuring the Jacobian each step by finite differences in the simulator (one physics step
per gripper coordinate from the same state, noise-free points) and commanding the damped
least-squares step

.. math::

    J_{:,k} = \frac{x(s, \varepsilon e_k) - x(s, 0)}{\varepsilon}, \qquad
    \delta p = \eta\,(J^T J + \lambda\,\sigma_{max}^2 I)^{-1} J^T (x_d - x(s, 0)),

clipped per gripper to ``max_speed`` (counted in ``n_saturated``; a non-finite step is zeroed,
counted in ``n_nonfinite``), where :math:`x(s, u)` is the feature after one control step from
state :math:`s` with command :math:`u`, :math:`\sigma_{max}^2` the largest eigenvalue of
:math:`J^T J` and :math:`\lambda` = ``damping`` (0: the plain least-squares step). It costs
``dim_y + 2`` physics steps per control step, so it is a diagnostic (``benchmarks/oracle_servo.py``), not a controller: a task
the oracle does not solve has local minima of the feature error in gripper space (or a goal
reached only along the scripted path), and no learned model of the same map will do better.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from fogpr_jax.control.servo import _clip_per_gripper

__all__ = ["fd_jacobian", "oracle_command", "OracleTrace", "oracle_rollout"]


def fd_jacobian(step: Callable, feat: Callable, state, eps: float, dim_y: int):
    """Forward-difference Jacobian of one control step's features w.r.t. the command.

    Args:
      step: ``step(state, dp) -> state`` with ``dp`` of shape (dim_y,).
      feat: ``feat(state) -> (dim_x,)`` features.
      state: the state to differentiate at (not advanced).
      eps: command step per coordinate (metres).
      dim_y: command size.

    Returns:
      ``(J (dim_x, dim_y), x0)`` with ``x0 = feat(step(state, 0))``.
    """
    if not eps > 0:
        raise ValueError(f"eps must be > 0 (metres of command per coordinate), got {eps}")
    s0 = step(state, jnp.zeros((dim_y,)))
    x0 = feat(s0)
    E = jnp.eye(dim_y, dtype=x0.dtype) * eps
    X = jax.vmap(lambda d: feat(step(state, d)))(E)  # (dim_y, dim_x)
    return (X - x0).T / eps, x0


def oracle_command(J, r, eta, damping: float):
    """Damped least-squares step ``eta (JᵀJ + damping·σ²max·I)⁻¹ Jᵀ r`` (damping 0: lstsq).

    ``damping`` is a Python number (it picks the solver when tracing).
    """
    J, r = jnp.asarray(J), jnp.asarray(r)
    if damping > 0:
        JtJ = J.T @ J
        lam = damping * jnp.linalg.eigvalsh(JtJ)[-1]
        dp = jnp.linalg.solve(JtJ + lam * jnp.eye(JtJ.shape[0], dtype=J.dtype), J.T @ r)
    else:
        dp = jnp.linalg.lstsq(J, r)[0]
    return jnp.asarray(eta, J.dtype) * dp


class OracleTrace(NamedTuple):
    """Per-step record of :func:`oracle_rollout` (leading axis: steps).

    Attributes:
      e0: feature error at the start.  error: (T,) feature error after each step.
      dp_norm: (T,) norm of the command.  grippers: (T, n_grippers, 3) gripper positions.
      goal_grippers: (n_grippers, 3) where the scripted goal motion took the grippers.
      n_saturated: commands cut to ``max_speed``.  n_nonfinite: non-finite commands, zeroed.
      failed: the scene flagged instability.
    """

    e0: jax.Array
    error: jax.Array
    dp_norm: jax.Array
    grippers: jax.Array
    goal_grippers: jax.Array
    n_saturated: jax.Array
    n_nonfinite: jax.Array
    failed: jax.Array


def oracle_rollout(env, feat_points: Callable, params, key, n_steps: int, *, eta: float = 0.1,
                   eps: float = 5e-3, damping: float = 1e-2, max_speed: float = 0.01,
                   demo_steps: int = 0, demo_move=None) -> OracleTrace:
    """Servo ``env`` to the goal of ``reset(key)`` with the finite-difference Jacobian.

    Args:
      env: a scene (``reset``, ``step``, ``true_feedback``, ``n_grippers``; ``goal_actions``
        where it has one, for ``goal_grippers``).
      feat_points: ``(n_feedback, 3) points -> (dim_x,)`` features (noise-free).
      params: the scene's ``EnvParams``.
      key: the goal's key (the same key gives the same goal as ``env.reset``).
      n_steps: control steps (static).
      eta: gain on the feature error; eps: finite-difference step (metres); damping: λ;
      max_speed: per-gripper cap of a command (metres per step).
      demo_steps, demo_move: a demonstration first, as the rollouts': ``demo_steps`` (static)
        steps of the (n_grippers, 3) move ``demo_move`` before the ``n_steps`` servo steps
        (the error, the trace and ``e0`` are of the servo steps and the start).

    Returns:
      :class:`OracleTrace`.
    """
    G = int(env.n_grippers)
    dim_y = 3 * G
    start = env.reset(key, params)
    x_goal = feat_points(start.goal_points)

    def step(s, dp):
        return env.step(s, params, dp.reshape(G, 3))

    def feat(s):
        return feat_points(env.true_feedback(s, params))

    def body(carry, _):
        s, n_sat, n_bad = carry
        J, x0 = fd_jacobian(step, feat, s, eps, dim_y)
        dp = oracle_command(J, x_goal - x0, eta, damping)
        finite = jnp.all(jnp.isfinite(dp))
        dp, cut = _clip_per_gripper(jnp.where(finite, dp, 0.0), G, max_speed)
        s = step(s, dp)
        e = jnp.linalg.norm(feat(s) - x_goal)
        return (s, n_sat + cut, n_bad + ~finite), (e, jnp.linalg.norm(dp), s.grippers)

    e0 = jnp.linalg.norm(feat(start) - x_goal)
    s = start
    if demo_steps:
        move = jnp.asarray(demo_move, start.grippers.dtype).reshape(G, 3)
        s, _ = jax.lax.scan(lambda s, _: (env.step(s, params, move), None), s, None,
                            length=int(demo_steps))
    if hasattr(env, "goal_actions"):
        goal_grippers = start.grippers + jnp.sum(env.goal_actions(key, params), axis=0)
    else:
        goal_grippers = jnp.full_like(start.grippers, jnp.nan)
    zero = jnp.zeros((), jnp.int32)
    (end, n_sat, n_bad), (err, dpn, grip) = jax.lax.scan(body, (s, zero, zero), None, length=n_steps)
    return OracleTrace(e0, err, dpn, grip, goal_grippers, n_sat, n_bad, jnp.asarray(end.failed))
