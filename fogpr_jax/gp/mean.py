"""The linear mean m(δx) = W δx, learned online with an optax optimiser (paper §IV-B)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

__all__ = ["default_mean_optimizer", "mean_init", "mean_step", "mean_loss"]


def default_mean_optimizer() -> optax.GradientTransformation:
    """Plain SGD with unit rate; ``GPParams.mean_lr`` scales its updates (so the rate vmaps)."""
    return optax.sgd(1.0)


def mean_loss(W: jax.Array, dx: jax.Array, dp: jax.Array) -> jax.Array:
    """½‖δp − W δx‖² for W (p, d), δx (d,), δp (p,)."""
    e = dp - W @ dx
    return 0.5 * jnp.dot(e, e)


def mean_init(optimizer: optax.GradientTransformation, dim_x: int, dim_y: int, dtype):
    W = jnp.zeros((dim_y, dim_x), dtype)
    return W, optimizer.init(W)


def mean_step(optimizer, W, opt_state: Any, dx, dp, lr):
    """One optimiser step on ½‖δp − W δx‖²; the update is multiplied by ``lr``.

    Build custom optimisers with learning rate 1 (e.g. ``optax.adam(1.0)``); ``lr`` then plays
    the role of the rate, which keeps it a runtime (vmappable) number.
    Returns (W_new, opt_state_new).
    """
    grad = jax.grad(mean_loss)(W, dx, dp)
    updates, opt_state = optimizer.update(grad, opt_state, W)
    W_new = W + jnp.asarray(lr, W.dtype) * updates.astype(W.dtype)
    return W_new, opt_state
