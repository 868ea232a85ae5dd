"""The RBF (squared-exponential) kernel with unit amplitude, as in the paper (eq. 4)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["rbf", "rbf_vector", "rbf_gram"]


def rbf(a: jax.Array, b: jax.Array, sigma_rbf) -> jax.Array:
    """k(a, b) = exp(-‖a - b‖² / (2 σ_RBF²)) for two (d,) vectors -> scalar."""
    d = a - b
    return jnp.exp(-jnp.dot(d, d) / (2.0 * sigma_rbf**2))


def rbf_vector(X: jax.Array, x: jax.Array, sigma_rbf) -> jax.Array:
    """k_* = [k(X_i, x)]_i for X (M, d) and x (d,) -> (M,).

    Differences (not the ‖a‖²+‖b‖²-2ab expansion) keep duplicates at exactly k = 1. The row
    sums go through a product with ones: XLA's CPU row reduction was 5x slower at d = 135.
    """
    d = X - x[None, :]
    sq = (d * d) @ jnp.ones((X.shape[-1],), X.dtype)
    return jnp.exp(-sq / (2.0 * sigma_rbf**2))


def rbf_gram(X1: jax.Array, X2: jax.Array, sigma_rbf) -> jax.Array:
    """K[i, j] = k(X1_i, X2_j) for X1 (M, d), X2 (N, d) -> (M, N)."""
    d = X1[:, None, :] - X2[None, :, :]
    return jnp.exp(-jnp.sum(d * d, axis=-1) / (2.0 * sigma_rbf**2))
