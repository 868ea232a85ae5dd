"""Numeric settings shared by every deformation model (one flat, vmappable pytree)."""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["GPParams", "batch_params"]


class GPParams(NamedTuple):
    """Numbers only, so a sweep is ``jax.vmap(f, in_axes=(None, GPParams(0, ...)))``.

    Every model takes the same params; a model ignores the fields it does not use.
    Defaults are the paper's (Hu, Sun & Pan, RA-L 2018, §VI).

    Fields:
      sigma_rbf: RBF length scale σ_RBF in k(a, b) = exp(-‖a-b‖² / (2 σ_RBF²)).
      sigma_n: observation-noise std σ_n; the Gram matrix is A = K + σ_n² I.
      capacity: effective capacity M (runtime, clipped to [1, max_capacity]) of FO-GPR.
      mean_lr: learning rate of the linear mean m(δx) = W δx (scales the optax updates;
        0 freezes W at zero, i.e. a zero-mean GP).
      learn_until: offline GPR (``gp.offline``) stops learning after this many accepted
        updates; -1 = never stops.
      linear_lr: gain γ of the adaptive linear (Jacobian) baseline ``gp.linear``.
      linear_eps: regulariser ε of the normalised linear rule, γ e δxᵀ / (ε + δxᵀδx).
    """

    sigma_rbf: float = 0.6
    sigma_n: float = 1e-3
    capacity: int = 300
    mean_lr: float = 0.1
    learn_until: int = -1
    linear_lr: float = 0.1
    linear_eps: float = 1e-6


def batch_params(params: GPParams) -> GPParams:
    """Broadcast every field to the batch size B of the fields given as (B,) arrays.

    ``batch_params(GPParams(sigma_rbf=jnp.array([0.4, 0.6])))`` gives a GPParams whose fields
    are all (2,), ready for ``jax.vmap(f, in_axes=(..., 0))``.

    Raises:
      ValueError: if the batched fields disagree on B or are not 1-D.
    """
    import jax.numpy as jnp  # local: this module stays importable without touching JAX state

    sizes = {}
    for name, v in zip(GPParams._fields, params):
        shape = jnp.shape(v)
        if len(shape) > 1:
            raise ValueError(f"GPParams.{name} must be a scalar or a (B,) array, got shape {shape}")
        if len(shape) == 1:
            sizes[name] = shape[0]
    if len(set(sizes.values())) > 1:
        raise ValueError(f"GPParams batch sizes disagree: {sizes}; give every batched field length B")
    if not sizes:
        raise ValueError("batch_params needs at least one (B,) field")
    B = next(iter(sizes.values()))
    return GPParams(*(jnp.broadcast_to(jnp.asarray(v), (B,)) for v in params))
