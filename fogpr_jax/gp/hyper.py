r"""Online hyperparameters for FO-GPR: σ_RBF and σ_n learned from the stored points.

Every ``params.hyper_every`` = K accepted updates (K = 0: off, the default) FO-GPR takes
``params.hyper_steps`` optax steps on the negative log marginal likelihood of its stored points,
the exact GP evidence of the residuals R = Y − X Wᵀ under the current mean W (the p outputs are
independent GPs sharing one kernel, as in scikit-learn's multi-output GaussianProcessRegressor):

.. math::  \mathcal{L}(θ) = \tfrac12 \operatorname{tr}(R^T A^{-1} R) + \tfrac p2 \log|A|
           + \tfrac{Mp}{2} \log 2π,\qquad A = K + σ_n^2 I,\quad θ = (\log σ_{RBF}, \log σ_n).

With α = A⁻¹R and B = p A⁻¹ − α αᵀ the gradient needs A⁻¹ only (no solve):

.. math::  \frac{∂\mathcal{L}}{∂θ_j} = \tfrac12 \operatorname{tr}\Big(B \frac{∂A}{∂θ_j}\Big),\quad
           \frac{∂A}{∂\log σ_{RBF}} = K ∘ D / σ_{RBF}^2,\quad
           \frac{∂A}{∂\log σ_n} = 2 σ_n^2 I,

D_ij = ‖x_i − x_j‖², i.e. O(M²) per hyperparameter once α (O(M² p)) and D (O(M² d)) are formed.
Each step clips θ into [log min, log max] of its bounds (every clip is counted in
``state.n_hyper_clamped``) and rebuilds A⁻¹ by Cholesky at the new θ (O(M³)), so the next
gradient and the state after the last step are exact. The first step's gradient uses the stored
A⁻¹: ``hyper_steps`` = S costs S factorisations per adaptation, amortised over K updates. A
step whose gradient or factorisation is not finite is dropped (θ and A⁻¹ kept) and counted in
``n_guard``. The optimiser starts fresh at each adaptation (the evidence has changed since the
last one), so with Adam the first steps move each log σ by about ``hyper_lr``.

The learned values live in the state (``state.sigma_rbf``, ``state.sigma_n``, initialised from
params); while K > 0 FO-GPR's update, predict and :func:`~fogpr_jax.gp.refactor` use them
instead of ``params.sigma_rbf`` / ``params.sigma_n``. The kernel has unit amplitude, so the
prior variance (exploration) stays 1.

On CPU the factorisation is LAPACK's (scipy's OpenBLAS): on a shared or small machine run with
``OPENBLAS_NUM_THREADS=1`` (or ``threadpoolctl``); OpenBLAS's spinning threads made an
adaptation 10–60× slower on 2 loaded cores.

The trigger is :func:`cond_any`: a ``lax.cond`` that stays a branch under ``vmap``. A plain
cond with a batched predicate becomes a select, which would run the O(M³) branch at every step
for every member of a batch (and with K = 0 too, since sweeps batch every params field). With
it a batch runs the adaptation, for all members, on the steps where some member is due; members
in lockstep (one K, every observation accepted) are due together, so the batch pays it once
every K steps.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import optax

__all__ = [
    "default_hyper_optimizer", "sq_dists", "inverse_gram", "nlml", "nlml_grad", "log_bounds",
    "cond_any",
]


def default_hyper_optimizer() -> optax.GradientTransformation:
    """Adam with unit rate on θ = (log σ_RBF, log σ_n); ``params.hyper_lr`` scales its updates.

    Adam because the evidence grows with M·p: its steps are ~``hyper_lr`` in log units (a
    relative change of the σ's) whatever the data size, where SGD's would scale with M·p.
    """
    return optax.adam(1.0)


def sq_dists(X: jax.Array) -> jax.Array:
    """D_ij = ‖x_i − x_j‖² for X (M, d) -> (M, M), by differences (exact zeros on the diagonal)."""
    d = X[:, None, :] - X[None, :, :]
    return jnp.sum(d * d, axis=-1)


def inverse_gram(D, mask, sigma_rbf, sigma_n):
    """A⁻¹ and row sums of A = K + σ_n² I on the active slots, from squared distances D (M, M).

    Empty slots get zero rows and columns. Returns ``(A_inv, rowsum, logdet, ok)``; ``ok`` is
    False when the Cholesky factor is not finite (A not positive definite in this precision).
    """
    dt = D.dtype
    both = mask[:, None] & mask[None, :]
    A = jnp.where(both, jnp.exp(-D / (2.0 * sigma_rbf**2)), 0)
    A = A + jnp.diag(jnp.where(mask, sigma_n**2, 0).astype(dt))
    L = jnp.linalg.cholesky(A + jnp.diag(jnp.where(mask, 0, 1).astype(dt)))
    A_inv = jax.scipy.linalg.cho_solve((L, True), jnp.eye(D.shape[0], dtype=dt))
    A_inv = jnp.where(both, A_inv, 0)
    logdet = 2 * jnp.sum(jnp.log(jnp.diagonal(L)))  # padded slots add log 1 = 0
    ok = jnp.all(jnp.isfinite(L))
    return A_inv, jnp.sum(A, axis=1), logdet, ok


def _residuals(X, Y, W, mask):
    return jnp.where(mask[:, None], Y - X @ W.T, 0)


def nlml(X, Y, W, mask, sigma_rbf, sigma_n):
    """Negative log marginal likelihood 𝓛 of the stored points (dense, by Cholesky).

    Args:
      X (M, d), Y (M, p): stored inputs and raw targets; W (p, d): the mean, R = Y − X Wᵀ.
      mask (M,): active slots.  sigma_rbf, sigma_n: the hyperparameters.

    Returns:
      scalar 𝓛 (the log marginal likelihood is −𝓛; summed over the p outputs).
    """
    R = _residuals(X, Y, W, mask)
    A_inv, _, logdet, _ = inverse_gram(sq_dists(X), mask, sigma_rbf, sigma_n)
    n = jnp.sum(mask).astype(X.dtype)
    p = Y.shape[1]
    return 0.5 * jnp.sum(R * (A_inv @ R)) + 0.5 * p * logdet + 0.5 * n * p * jnp.log(2 * jnp.pi)


def nlml_grad(D, R, A_inv, sigma_rbf, sigma_n):
    """∂𝓛/∂(log σ_RBF, log σ_n) -> (2,), from the inverse A⁻¹ at (σ_RBF, σ_n).

    Args:
      D: (M, M) squared distances of the stored inputs (:func:`sq_dists`).
      R: (M, p) residuals Y − X Wᵀ, zero on empty slots.
      A_inv: (M, M) inverse of A on the active slots, zero elsewhere (FO-GPR's ``state.A_inv``).
      sigma_rbf, sigma_n: the values A_inv was built with.
    """
    p = R.shape[1]
    alpha = A_inv @ R
    B = p * A_inv - alpha @ alpha.T  # zero on empty slots, so no mask is needed below
    K = jnp.exp(-D / (2.0 * sigma_rbf**2))
    g_rbf = 0.5 * jnp.sum(B * K * D) / sigma_rbf**2
    g_n = sigma_n**2 * (p * jnp.trace(A_inv) - jnp.sum(alpha * alpha))
    return jnp.stack([g_rbf, g_n])


def log_bounds(params, dtype):
    """(lo, hi) of θ = (log σ_RBF, log σ_n), each (2,), from the params' bounds."""
    lo = jnp.log(jnp.stack([jnp.asarray(params.sigma_rbf_min, dtype),
                            jnp.asarray(params.sigma_n_min, dtype)]))
    hi = jnp.log(jnp.stack([jnp.asarray(params.sigma_rbf_max, dtype),
                            jnp.asarray(params.sigma_n_max, dtype)]))
    return lo, hi


def cond_any(pred, true_fun: Callable, false_fun: Callable, operand):
    """``lax.cond(pred, true_fun, false_fun, operand)`` that stays a branch under ``vmap``.

    Under ``vmap`` with a batched ``pred`` both functions run batched only on calls where some
    member's ``pred`` holds (then each member takes its own branch's result); otherwise only
    ``false_fun`` runs. Nested ``vmap`` applies the same rule at each level. The functions must
    not close over traced values: pass them in ``operand``.
    """

    @jax.custom_batching.custom_vmap
    def run(pred, operand):
        return jax.lax.cond(pred, true_fun, false_fun, operand)

    @run.def_vmap
    def rule(axis_size, in_batched, pred, operand):
        pred_b, op_b = in_batched
        operand = jax.tree_util.tree_map(
            lambda a, b: a if b else jnp.broadcast_to(a, (axis_size,) + jnp.shape(a)), operand, op_b)
        t_b, f_b = jax.vmap(true_fun), jax.vmap(false_fun)
        if not pred_b:
            out = cond_any(pred, t_b, f_b, operand)
        else:
            def mixed(po):
                p, op = po
                return _select(p, t_b(op), f_b(op))

            out = cond_any(jnp.any(pred), mixed, lambda po: f_b(po[1]), (pred, operand))
        return out, jax.tree_util.tree_map(lambda _: True, out)

    return run(pred, operand)


def _select(p, a, b):
    """Per-member ``p ? a : b`` over two batched pytrees (p: (B,))."""
    return jax.tree_util.tree_map(
        lambda u, v: jnp.where(jnp.reshape(p, p.shape + (1,) * (jnp.ndim(u) - 1)), u, v), a, b)
