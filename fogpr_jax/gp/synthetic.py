"""Synthetic (δx, δp) streams for the GP tests, benchmarks and experiment 1 (numpy, float64).

The inputs are a bounded AR(1) walk, like the paper's feature velocities: dense, redundant and
slowly moving, and bounded, so a long stream stays in a fixed region,

.. math::

    x_0 = 0, \\quad x_t = \\rho\\, x_{t-1} + s\\, \\xi_t, \\quad \\xi_t \\sim \\mathcal{N}(0, I),
    \\qquad \\mathrm{std}(x) \\to s / \\sqrt{1 - \\rho^2}

(ρ = 0.995 gives ≈ 10 s). The targets are a smooth map of the inputs. One module so that the
tests and the benchmark numbers are made from the very same data.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ar1_walk", "smooth_stream"]


def ar1_walk(rng: np.random.Generator, n: int, shape: int | tuple[int, ...], rho: float = 0.995,
             step: float = 0.03) -> np.ndarray:
    """``n`` steps of the AR(1) walk above, each of ``shape`` (a dimension, or (B, d) walks).

    Args:
      rng: the generator; the walk draws ``n * prod(shape)`` normals from it, in time order.
      n: number of steps.
      shape: shape of one step.
      rho: the AR(1) coefficient ρ.
      step: the noise scale s.

    Returns:
      ``(n, *shape)`` float64 array.
    """
    xi = step * rng.normal(size=(n, *np.atleast_1d(shape)))
    X = np.empty_like(xi)
    x = np.zeros(xi.shape[1:])
    for t in range(n):
        x = rho * x + xi[t]
        X[t] = x
    return X


def smooth_stream(n: int, dim_x: int = 6, dim_y: int = 6, step: float = 0.03, seed: int = 0,
                  rho: float = 0.995) -> tuple[np.ndarray, np.ndarray]:
    """``n`` pairs (δx, δp): the AR(1) walk and a smooth target of it.

    .. math::

        \\delta p = \\sin(B\\, \\delta x / \\sqrt{d/6}) + \\tfrac12\\, \\delta x_{1..q},
        \\quad B_{ij} \\sim \\mathcal{N}(0, 1), \\ q = \\min(d, p)

    (the linear part on the first q outputs only); the 1/sqrt(d/6) keeps a 135-D stream as
    smooth as a 6-D one.

    Args:
      n: number of pairs.
      dim_x: input dimension d.
      dim_y: output dimension p.
      step: the walk's noise scale.
      seed: seed of ``np.random.default_rng``.
      rho: the walk's AR(1) coefficient.

    Returns:
      ``X (n, dim_x)``, ``Y (n, dim_y)``, float64.
    """
    r = np.random.default_rng(seed)
    X = ar1_walk(r, n, dim_x, rho, step)
    B = r.normal(size=(dim_y, dim_x)) / np.sqrt(dim_x / 6)
    Y = np.sin(X @ B.T)
    q = min(dim_x, dim_y)
    Y[:, :q] += 0.5 * X[:, :q]
    return X, Y
