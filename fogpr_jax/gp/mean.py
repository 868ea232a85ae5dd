r"""The linear mean m(δx) = W δx, learned online with an optax optimiser (paper §IV-B).

The step is *normalised* (NLMS): the gradient of ½‖δp − W δx‖² is divided by
:math:`ε_W + ‖δx‖²` with :math:`ε_W` = :data:`MEAN_EPS` = 1 (one unit of the model's input):

.. math::  W \leftarrow W + γ\, \frac{(δp - W δx)\, δx^T}{ε_W + ‖δx‖^2}.

With plain SGD (no normalisation) the rule diverges as soon as :math:`γ‖δx‖^2 > 2`, which a
135-D histogram feature reaches on its first steps (W grew to 1e165 in 45 steps); normalised,
the a-posteriori error is :math:`e (1 − γ r)` with :math:`r = ‖δx‖²/(ε_W + ‖δx‖²) \in [0, 1)`,
so W stays bounded for any input scale whenever :math:`0 < γ < 2`. Small inputs
(:math:`‖δx‖ \ll 1`) get the plain LMS step with rate γ, so noise-sized feature changes move W
little.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

__all__ = ["MEAN_EPS", "default_mean_optimizer", "mean_init", "mean_step", "mean_loss", "check_mean_inputs"]

MEAN_EPS = 1.0  # ε_W of the normalised step, in model-input units (dx / dx_scale)


def default_mean_optimizer() -> optax.GradientTransformation:
    """Plain SGD with unit rate; ``GPParams.mean_lr`` scales its updates (so the rate vmaps)."""
    return optax.sgd(1.0)


def mean_loss(W: jax.Array, dx: jax.Array, dp: jax.Array) -> jax.Array:
    """½‖δp − W δx‖² for W (p, d), δx (d,), δp (p,)."""
    e = dp - W @ dx
    return 0.5 * jnp.dot(e, e)


def check_mean_inputs(mean_inputs, dim_x: int):
    """``mean_inputs`` of a model constructor (the leading inputs the mean sees; None: all),
    checked against its ``dim_x``."""
    if mean_inputs is not None and not 0 <= int(mean_inputs) <= dim_x:
        raise ValueError(f"mean_inputs must be in [0, dim_x={dim_x}] (the leading inputs the mean "
                         f"sees), got {mean_inputs}")
    return None if mean_inputs is None else int(mean_inputs)


def mean_init(optimizer: optax.GradientTransformation, dim_x: int, dim_y: int, dtype):
    W = jnp.zeros((dim_y, dim_x), dtype)
    return W, optimizer.init(W)


def mean_step(optimizer, W, opt_state: Any, dx, dp, lr, normalize: bool = True, n_inputs: int | None = None):
    """One optimiser step on ½‖δp − W δx‖²; the update is multiplied by ``lr``.

    Args:
      optimizer: optax rule built with rate 1 (e.g. ``optax.adam(1.0)``); ``lr`` then plays the
        role of the rate, which keeps it a runtime (vmappable) number.
      W, opt_state: current weights (p, d) and optimiser state.
      dx, dp: the pair (d,), (p,).
      lr: rate γ (stable for 0 < γ < 2 with the default SGD and ``normalize``).
      normalize: divide the gradient by ``MEAN_EPS + ‖δx‖²`` (NLMS; see the module docstring).
      n_inputs: the mean sees only the first ``n_inputs`` entries of δx (static; None: all):
        the other columns of W get no gradient and stay as they are (zero from
        :func:`mean_init`).

    Returns:
      (W_new, opt_state_new).
    """
    if n_inputs is not None and n_inputs < dx.shape[-1]:
        dx = jnp.where(jnp.arange(dx.shape[-1]) < n_inputs, dx, 0)
    grad = jax.grad(mean_loss)(W, dx, dp)
    if normalize:
        grad = grad / (MEAN_EPS + jnp.dot(dx, dx)).astype(grad.dtype)
    updates, opt_state = optimizer.update(grad, opt_state, W)
    W_new = W + jnp.asarray(lr, W.dtype) * updates.astype(W.dtype)
    return W_new, opt_state
