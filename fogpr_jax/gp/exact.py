r"""Standard GPR baseline: keep up to N points, refactorise A by Cholesky every step, O(N³).

Points fill slots 0..N-1; once full the oldest point is dropped (sliding window). The mean is
the same online linear mean as FO-GPR (``params.mean_lr = 0`` gives a zero-mean GP):

.. math::  A = K + σ_n^2 I = L L^T,\quad \mu = W δx_* + k_*^T A^{-1}(Y - X W^T),\quad
           v = 1 - k_*^T A^{-1} k_* .

``params.capacity`` is ignored (N is static). A failed factorisation (non-finite L) skips the
point and counts ``n_guard``. Called from Python, the functions refuse σ_RBF ≤ 0 and σ_n < 0
(:meth:`GPParams.check`); inside ``jit`` σ_RBF ≤ 0 is raised to a tiny positive number and
counted in ``n_clamped``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from fogpr_jax.gp import _common
from fogpr_jax.gp._common import Model
from fogpr_jax.gp.kernels import rbf_vector
from fogpr_jax.gp.mean import check_mean_inputs, default_mean_optimizer, mean_init, mean_update
from fogpr_jax.gp.params import GPParams

__all__ = ["ExactGPState", "standard_gpr", "gram"]


class ExactGPState(NamedTuple):
    """X (N, d), Y (N, p), mask (N,), L (N, N) Cholesky factor of A on active slots (identity on
    empty ones), W (p, d), opt_state, count, n_updates, n_skipped, n_guard, n_clamped (updates
    with a traced σ_RBF ≤ 0, raised to a tiny positive number), F (p, d) the forward model
    (``GPParams.mean_damping``)."""

    X: jax.Array
    Y: jax.Array
    mask: jax.Array
    L: jax.Array
    W: jax.Array
    opt_state: Any
    count: jax.Array
    n_updates: jax.Array
    n_skipped: jax.Array
    n_guard: jax.Array
    n_clamped: jax.Array
    F: jax.Array


def _sigma_rbf(params, dtype):
    """(σ_RBF raised to a tiny positive number, whether it had to be)."""
    sig = jnp.asarray(params.sigma_rbf, dtype)
    tiny = 1e3 * jnp.finfo(dtype).tiny ** 0.5
    return jnp.where(sig < tiny, tiny, sig), sig < tiny


def gram(X, mask, sigma_rbf, sigma_n):
    """A = K + σ_n² I on active slots, identity on empty ones (so it stays factorisable)."""
    # ‖a‖² + ‖b‖² − 2 aᵀb: a matrix product instead of an (N, N, d) difference tensor.
    sq = jnp.sum(X * X, axis=1)
    d2 = jnp.maximum(sq[:, None] + sq[None, :] - 2 * X @ X.T, 0)
    K = jnp.exp(-d2 / (2 * sigma_rbf**2))
    K = K.at[jnp.diag_indices(X.shape[0])].set(1)
    both = mask[:, None] & mask[None, :]
    return jnp.where(both, K, 0) + jnp.diag(jnp.where(mask, sigma_n**2, 1).astype(X.dtype))


def standard_gpr(
    max_points: int = 300,
    dim_x: int = 6,
    dim_y: int = 6,
    optimizer: optax.GradientTransformation | None = None,
    dtype=jnp.float64,
    mean_inputs: int | None = None,
) -> Model:
    """Build the O(N³) standard-GPR baseline.

    Args:
      max_points: static N, the most points kept (oldest dropped after that).
      dim_x, dim_y: sizes of δx and δp.
      optimizer: optax transformation for W (rate 1, scaled by ``params.mean_lr``).
      dtype: float64 (default) or float32.
      mean_inputs: the mean sees the first ``mean_inputs`` inputs only (None: all; as
        :func:`fogpr_jax.gp.fogpr`).

    Returns:
      ``Model(init, update, predict, dim_x, dim_y, "standard_gpr", dtype, check=...)``.
    """
    N = _common.check_int("max_points", max_points)
    dim_x = _common.check_int("dim_x", dim_x)
    mean_inputs = check_mean_inputs(mean_inputs, dim_x)
    dim_y = _common.check_int("dim_y", dim_y)
    dt = _common.resolve_dtype(dtype)
    opt = default_mean_optimizer() if optimizer is None else optimizer

    def check(params):
        return _common.check_params(params)

    def init(params: GPParams) -> ExactGPState:
        check(params)
        W, opt_state = mean_init(opt, dim_x, dim_y, dt)
        z = jnp.zeros((), jnp.int32)
        return ExactGPState(
            jnp.zeros((N, dim_x), dt), jnp.zeros((N, dim_y), dt), jnp.zeros((N,), bool),
            jnp.eye(N, dtype=dt), W, opt_state, z, z, z, z, z, jnp.zeros_like(W),
        )

    def update(state: ExactGPState, params: GPParams, dx, dp) -> ExactGPState:
        check(params)
        dx = _common.check_vector("dx", dx, dim_x, dt, "dim_x, the feature velocity")
        dp = _common.check_vector("dp", dp, dim_y, dt, "dim_y, the gripper velocity")
        ok_in, dx, dp = _common.finite_pair(dx, dp)
        W, opt_state, F = mean_update(opt, state.W, state.opt_state, state.F, dx, dp, params.mean_lr,
                                      params.mean_damping, n_inputs=mean_inputs,
                                      forward_eps=params.forward_eps)
        i = jnp.mod(state.n_updates, N)  # slots fill in order, then the oldest is replaced
        at_i = jnp.arange(N) == i
        X = jnp.where(at_i[:, None], dx[None, :], state.X)
        Y = jnp.where(at_i[:, None], dp[None, :], state.Y)
        mask = state.mask | at_i
        sig_rbf, clamped = _sigma_rbf(params, dt)
        A = gram(X, mask, sig_rbf, jnp.asarray(params.sigma_n, dt))
        L = jnp.linalg.cholesky(A)
        ok_l = jnp.all(jnp.isfinite(L))
        ok = ok_in & ok_l
        new = (X, Y, mask, L, jnp.minimum(state.count + 1, N).astype(jnp.int32))
        old = (state.X, state.Y, state.mask, state.L, state.count)
        X, Y, mask, L, count = _common.select_tree(ok, new, old)
        W, opt_state, F = _common.select_tree(ok_in, (W, opt_state, F), (state.W, state.opt_state, state.F))
        return ExactGPState(X, Y, mask, L, W, opt_state, count,
                            **_common.count_outcome(state, ok_in, ~ok_l),
                            n_clamped=state.n_clamped + clamped.astype(jnp.int32), F=F)

    def predict(state: ExactGPState, params: GPParams, dx_q):
        """Posterior mean (p,) and latent variance () at δx_q (d,)."""
        check(params)
        dx_q = _common.check_vector("dx_q", dx_q, dim_x, dt, "dim_x, the query feature velocity")
        sig, _ = _sigma_rbf(params, dt)
        k_star = jnp.where(state.mask, rbf_vector(state.X, dx_q, sig), 0)
        resid = jnp.where(state.mask[:, None], state.Y - state.X @ state.W.T, 0)
        v = jax.scipy.linalg.cho_solve((state.L, True), k_star)
        mean = state.W @ dx_q + v @ resid
        var = jnp.maximum(1 - jnp.dot(k_star, v), 0)
        return mean, var

    return Model(_common.checked(init, check, argnum=0), _common.checked(update, check),
                 _common.checked(predict, check), dim_x, dim_y, "standard_gpr", dt, check=check)
