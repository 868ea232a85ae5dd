"""Which stored point FO-GPR forgets when full (pluggable).

A criterion is a function ``(state, params) -> index`` over the active slots of a
:class:`~fogpr_jax.gp.fogpr.FOGPRState`; pass it (or one of the names below) as
``gp.fogpr(forgetting=...)``.

- ``"max_rowsum"`` (paper, default): i* = argmax_i Σ_j A[i, j] over stored points, the most
  redundant point. The row sums are kept in ``state.rowsum`` and updated in O(M d) per step.
- ``"oldest"``: the point inserted first (sliding window).
- ``"min_contribution"``: KRLS / sparse-online-GP style, the point whose removal changes the
  posterior mean least, i* = argmin_i ‖α_i‖² / (A⁻¹)_ii with α = A⁻¹ (Y − X Wᵀ). Costs one
  extra (M, M)·(M, p) product per full step.
"""

from __future__ import annotations

from typing import Callable

import jax.numpy as jnp

__all__ = ["max_rowsum", "oldest", "min_contribution", "FORGETTING", "get_forgetting"]


def max_rowsum(state, params):
    """argmax_i Σ_j A[i, j] over active slots (ties: lowest index)."""
    return jnp.argmax(jnp.where(state.mask, state.rowsum, -jnp.inf)).astype(jnp.int32)


def oldest(state, params):
    """argmin_i of the insertion step over active slots."""
    big = jnp.iinfo(state.t_in.dtype).max
    return jnp.argmin(jnp.where(state.mask, state.t_in, big)).astype(jnp.int32)


def min_contribution(state, params):
    """argmin_i ‖α_i‖² / (A⁻¹)_ii over active slots, α = A⁻¹ (Y − X Wᵀ)."""
    resid = jnp.where(state.mask[:, None], state.Y - state.X @ state.W.T, 0)
    alpha = state.A_inv @ resid
    diag = jnp.diagonal(state.A_inv)
    safe = jnp.where(state.mask & (diag > 0), diag, 1)
    score = jnp.sum(alpha * alpha, axis=1) / safe
    return jnp.argmin(jnp.where(state.mask, score, jnp.inf)).astype(jnp.int32)


FORGETTING: dict[str, Callable] = {
    "max_rowsum": max_rowsum,
    "oldest": oldest,
    "min_contribution": min_contribution,
}


def get_forgetting(forgetting) -> Callable:
    if callable(forgetting):
        return forgetting
    try:
        return FORGETTING[forgetting]
    except KeyError:
        raise ValueError(
            f"forgetting must be one of {sorted(FORGETTING)} or a callable (state, params) -> "
            f"index, got {forgetting!r}"
        ) from None
