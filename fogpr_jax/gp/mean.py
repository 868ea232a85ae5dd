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

Fitting δp on δx puts the sensing noise of δx in the regressor, and least squares then shrinks
W by the ratio of signal to signal-plus-noise power (errors in variables): near the goal, where
a step's feature change is the size of the noise, the learned map asks for less than it should.
With ``GPParams.mean_damping`` λ > 0 the models fit the forward map instead, δx ≈ Fᵀ δp
(:func:`forward_step`: the regressor is the command, known exactly, and the noise sits in the
target, where least squares stays unbiased), and use its damped inverse
W = (F Fᵀ + λ I)⁻¹ F (:func:`forward_inverse`) as the mean.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import optax

__all__ = ["MEAN_EPS", "default_mean_optimizer", "mean_init", "mean_step", "mean_loss", "check_mean_inputs",
           "forward_step", "forward_inverse", "mean_update"]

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
    dx = _mask_inputs(dx, n_inputs)
    grad = jax.grad(mean_loss)(W, dx, dp)
    if normalize:
        grad = grad / (MEAN_EPS + jnp.dot(dx, dx)).astype(grad.dtype)
    updates, opt_state = optimizer.update(grad, opt_state, W)
    W_new = W + jnp.asarray(lr, W.dtype) * updates.astype(W.dtype)
    return W_new, opt_state


def _mask_inputs(dx, n_inputs):
    if n_inputs is not None and n_inputs < dx.shape[-1]:
        return jnp.where(jnp.arange(dx.shape[-1]) < n_inputs, dx, 0)
    return dx


def forward_step(F, dx, dp, lr, n_inputs: int | None = None, eps=MEAN_EPS):
    r"""One normalised step of the forward model δx ≈ Fᵀ δp (F (p, d), as W's shape).

    .. math::  F \leftarrow F + γ\, \frac{δp\, (δx - F^T δp)^T}{ε_F + ‖δp‖^2}.

    ``eps`` is ε_F (``GPParams.forward_eps``, default :data:`MEAN_EPS`), in squared units of the
    regressor δp: commands are at most about one unit per gripper, so ε_F = 1 slows the step to
    a fraction ‖δp‖² / (ε_F + ‖δp‖²) of γ. A forward model short of its gain is a bold one (its
    damped inverse asks for more than the object does); a fast one follows each pair's noise.

    The regressor is the command δp, known exactly; the sensing noise of δx is in the target,
    where least squares stays unbiased (fitting δp on a noisy δx attenuates W by the ratio of
    signal to signal-plus-noise power). Bounded for 0 < γ < 2 as :func:`mean_step`.
    """
    dx = _mask_inputs(dx, n_inputs)
    e = dx - F.T @ dp
    step = jnp.outer(dp, e) / (jnp.asarray(eps, dp.dtype) + jnp.dot(dp, dp))
    return F + jnp.asarray(lr, F.dtype) * step.astype(F.dtype)


def forward_inverse(F, damping):
    r"""The damped inverse of the forward model, W = (F Fᵀ + λ I)⁻¹ F (p, d).

    Each singular value s of F maps to s / (s² + λ): at most 1 / (2√λ), so a direction the
    forward model has barely seen gets a bounded gain instead of 1/s.
    """
    p = F.shape[0]
    G = F @ F.T + jnp.asarray(damping, F.dtype) * jnp.eye(p, dtype=F.dtype)
    return jnp.linalg.solve(G, F)


def mean_update(optimizer, W, opt_state, F, dx, dp, lr, damping, n_inputs: int | None = None,
                forward: bool = True, forward_eps=MEAN_EPS):
    """The linear mean's step, inverse or forward by ``damping`` (a runtime number).

    ``damping`` = 0: W by :func:`mean_step` (δp on δx). ``damping`` > 0: the forward model F by
    :func:`forward_step` and W = :func:`forward_inverse` (F, damping). F is learned either way
    (one (p, d) product), so the choice vmaps. The forward fit is always the normalised rule of
    :func:`forward_step`; a custom ``optimizer`` drives the inverse fit only. ``forward=False``
    (static) leaves out the damped inverse, for callers that know ``damping`` is 0: the same
    result, without its (p, p) solve (a LAPACK call on CPU). ``forward_eps``: ε_F of
    :func:`forward_step`.

    Returns:
      (W_new, opt_state_new, F_new).
    """
    W_inv, opt_state = mean_step(optimizer, W, opt_state, dx, dp, lr, n_inputs=n_inputs)
    F_new = forward_step(F, dx, dp, lr, n_inputs, forward_eps)
    if not forward:
        return W_inv, opt_state, F_new
    fwd = jnp.asarray(damping) > 0
    W_fwd = forward_inverse(F_new, jnp.where(fwd, damping, 1))
    return jnp.where(fwd, W_fwd.astype(W.dtype), W_inv), opt_state, F_new
