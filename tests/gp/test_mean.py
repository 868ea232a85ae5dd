"""The online linear mean: SGD equals the numpy recurrence; mean_lr scales any optax rule."""

import jax
import numpy as np
import optax

from fogpr_jax import gp
from fogpr_jax.gp.mean import mean_init, mean_step


def test_default_sgd_mean_equals_the_numpy_gradient_recurrence(stream):
    model = gp.fogpr(max_capacity=10, dim_x=6, dim_y=6)
    params = gp.GPParams(mean_lr=0.3, capacity=10)
    X, Y = stream(40, step=0.2)
    s = jax.jit(lambda s: jax.lax.scan(lambda s, xy: (model.update(s, params, *xy), None), s, (X, Y))[0])(
        model.init(params))
    W = np.zeros((6, 6))
    for dx, dp in zip(X, Y):
        W = W + 0.3 * np.outer(dp - W @ dx, dx)  # −lr ∇_W ½‖δp − W δx‖²
    np.testing.assert_allclose(np.asarray(s.W), W, rtol=1e-11, atol=1e-13)


def test_mean_lr_scales_a_custom_optax_rule_built_with_rate_one(rng):
    W0, st = mean_init(optax.adam(1.0), 3, 2, np.float64)
    ref_opt = optax.adam(0.05)
    W_ref, st_ref = W0, ref_opt.init(W0)
    W, s = W0, st
    for _ in range(5):
        dx, dp = rng.normal(size=3), rng.normal(size=2)
        W, s = mean_step(optax.adam(1.0), W, s, dx, dp, 0.05)
        g = -np.outer(dp - np.asarray(W_ref) @ dx, dx)
        upd, st_ref = ref_opt.update(g, st_ref, W_ref)
        W_ref = optax.apply_updates(W_ref, upd)
    np.testing.assert_allclose(np.asarray(W), np.asarray(W_ref), rtol=1e-12)
