r"""Adaptive linear deformation model (Navarro-Alarcon et al., T-RO 2016), the linear baseline.

An online estimate H (p, d) of the deformation Jacobian mapping δx → δp, updated by a gradient
rule on ½‖δp − H δx‖² with gain γ = ``params.linear_lr``:

.. math::  H \leftarrow H + γ\, e\, δx^T,\qquad e = δp - H δx
           \quad(\text{normalised: } H \leftarrow H + γ\, e\, δx^T / (ε + δx^T δx)).

Navarro-Alarcon et al. estimate the forward Jacobian δx = J δp; the FO-GPR paper's
comparison needs the same direction as H, so the rule is applied to δp = H δx.
``predict`` returns (H δx_q, 0): the model carries no uncertainty.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from fogpr_jax.gp import _common
from fogpr_jax.gp._common import Model
from fogpr_jax.gp.params import GPParams

__all__ = ["LinearState", "linear"]


class LinearState(NamedTuple):
    """H (p, d); count (always 0: no points are stored), n_updates, n_skipped, n_guard."""

    H: jax.Array
    count: jax.Array
    n_updates: jax.Array
    n_skipped: jax.Array
    n_guard: jax.Array


def linear(dim_x: int = 6, dim_y: int = 6, normalized: bool = False, dtype=jnp.float64) -> Model:
    """Build the adaptive-Jacobian baseline.

    Args:
      dim_x, dim_y: sizes of δx and δp.
      normalized: divide the step by ε + δxᵀδx (NLMS; stable for 0 < γ < 2 at any input scale).
      dtype: float64 (default) or float32 (this model is well conditioned in float32).

    Returns:
      ``Model(init, update, predict, dim_x, dim_y, "linear", dtype, check=...)``.
    """
    dim_x = _common.check_int("dim_x", dim_x)
    dim_y = _common.check_int("dim_y", dim_y)
    dt = _common.resolve_dtype(dtype)

    def check(params):
        return _common.check_params(params, kernel=False)

    def init(params: GPParams) -> LinearState:
        check(params)
        z = jnp.zeros((), jnp.int32)
        return LinearState(jnp.zeros((dim_y, dim_x), dt), z, z, z, z)

    def update(state: LinearState, params: GPParams, dx, dp) -> LinearState:
        check(params)
        dx = _common.check_vector("dx", dx, dim_x, dt, "dim_x, the feature velocity")
        dp = _common.check_vector("dp", dp, dim_y, dt, "dim_y, the gripper velocity")
        ok_in, dx, dp = _common.finite_pair(dx, dp)
        e = dp - state.H @ dx
        gain = jnp.asarray(params.linear_lr, dt)
        if normalized:
            gain = gain / (jnp.asarray(params.linear_eps, dt) + jnp.dot(dx, dx))
        H = state.H + gain * jnp.outer(e, dx)
        ok_h = jnp.all(jnp.isfinite(H))
        ok = ok_in & ok_h
        return LinearState(jnp.where(ok, H, state.H), state.count,
                           **_common.count_outcome(state, ok_in, ~ok_h))

    def predict(state: LinearState, params: GPParams, dx_q):
        """(H δx_q (p,), 0.0)."""
        check(params)
        dx_q = _common.check_vector("dx_q", dx_q, dim_x, dt, "dim_x, the query feature velocity")
        return state.H @ dx_q, jnp.zeros((), dt)

    return Model(_common.checked(init, check, argnum=0), _common.checked(update, check),
                 _common.checked(predict, check), dim_x, dim_y, "linear", dt, check=check)
