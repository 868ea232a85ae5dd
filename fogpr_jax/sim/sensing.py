r"""Tracker-like sensing: per-point noise and dropout that comes in bursts.

A camera tracker loses a point for several frames at a time (occlusion, a fold, motion blur),
not independently each frame. Each feedback point's visibility is a two-state Markov chain
(Gilbert–Elliott): a lost point is found again with probability :math:`1/L` per frame, so a
burst lasts :math:`L` frames on average (geometric), and a seen point is lost with probability

.. math::  q = \frac{p}{L (1 - p)},

which makes :math:`p` the long-run fraction of frames a point is lost. ``L <= 1`` means
independent dropout each frame (a Bernoulli(p) mask, the meaning ``dropout_prob`` always had);
for ``p > 0`` burstiness needs ``L > 1/(1 - p)`` (shorter bursts are anti-correlated and are
clamped to independent).

Units: ``noise_std`` metres per coordinate; ``dropout_prob`` a fraction of frames;
``dropout_burst`` frames (control steps). The chain's state lives with the caller (the rollout's
scan carry), so :func:`dropout_init` / :func:`dropout_step` are pure and vmap over worlds.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["dropout_init", "dropout_step", "loss_rates"]


def loss_rates(p, burst):
    """``(q_lose, q_find)``: per-frame probabilities of losing a seen point / finding a lost one.

    Args:
      p: long-run lost fraction in [0, 1).
      burst: mean burst length L in frames (<= 1: independent frames).
    """
    p = jnp.clip(jnp.asarray(p), 0.0, 1.0 - 1e-9)
    burst = jnp.asarray(burst, p.dtype)
    bursty = burst * (1.0 - p) > 1.0
    L = jnp.where(bursty, burst, 1.0)
    q_find = jnp.where(bursty, 1.0 / L, 1.0 - p)
    q_lose = jnp.where(bursty, p / (L * (1.0 - p)), p)
    return q_lose, q_find


def dropout_init(key, n: int, p, burst) -> jax.Array:
    """(n,) bool lost mask drawn from the chain's stationary law (each point lost w.p. p)."""
    del burst
    return jax.random.uniform(key, (n,)) < jnp.asarray(p)


def dropout_step(lost: jax.Array, key, p, burst) -> jax.Array:
    """Advance the visibility chain one frame: (n,) bool lost mask -> next lost mask.

    With ``burst <= 1`` the result is independent of ``lost`` (Bernoulli(p) per point).
    """
    q_lose, q_find = loss_rates(p, burst)
    u = jax.random.uniform(key, lost.shape)
    return jnp.where(lost, u >= q_find, u < q_lose)
