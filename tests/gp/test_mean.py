"""The online linear mean: normalised SGD equals the numpy recurrence and cannot diverge;
mean_lr scales any optax rule."""

import jax
import numpy as np
import optax
import pytest

from fogpr_jax import gp
from fogpr_jax.gp.mean import mean_init, mean_step


def test_default_mean_equals_the_numpy_normalised_gradient_recurrence(stream):
    model = gp.fogpr(max_capacity=10, dim_x=6, dim_y=6)
    params = gp.GPParams(mean_lr=0.3, capacity=10)
    X, Y = stream(40, step=0.2)
    s = jax.jit(lambda s: jax.lax.scan(lambda s, xy: (model.update(s, params, *xy), None), s, (X, Y))[0])(
        model.init(params))
    W = np.zeros((6, 6))
    for dx, dp in zip(X, Y):
        W = W + 0.3 * np.outer(dp - W @ dx, dx) / (1.0 + dx @ dx)  # NLMS, ε_W = 1
    np.testing.assert_allclose(np.asarray(s.W), W, rtol=1e-11, atol=1e-13)


def test_mean_lr_scales_a_custom_optax_rule_built_with_rate_one(rng):
    W0, st = mean_init(optax.adam(1.0), 3, 2, np.float64)
    ref_opt = optax.adam(0.05)
    W_ref, st_ref = W0, ref_opt.init(W0)
    W, s = W0, st
    for _ in range(5):
        dx, dp = rng.normal(size=3), rng.normal(size=2)
        W, s = mean_step(optax.adam(1.0), W, s, dx, dp, 0.05, normalize=False)
        g = -np.outer(dp - np.asarray(W_ref) @ dx, dx)
        upd, st_ref = ref_opt.update(g, st_ref, W_ref)
        W_ref = optax.apply_updates(W_ref, upd)
    np.testing.assert_allclose(np.asarray(W), np.asarray(W_ref), rtol=1e-12)


def _run_mean(normalize, X, Y, lr):
    W, s = mean_init(optax.sgd(1.0), X.shape[1], Y.shape[1], np.float64)
    norms = []
    for dx, dp in zip(X, Y):
        W, s = mean_step(optax.sgd(1.0), W, s, dx, dp, lr, normalize=normalize)
        norms.append(float(np.max(np.abs(np.asarray(W)))))
    return np.array(norms)


def test_the_plain_sgd_mean_diverges_at_d135_and_the_normalised_one_stays_bounded(rng):
    # Towel-folding sized inputs: 135-D feature velocities of norm ~10 in model units (the
    # histogram moves ~0.05 per step against dx_scale 0.005), targets of norm ~1.
    X = rng.normal(size=(45, 135)) * 10 / np.sqrt(135)
    H = rng.normal(size=(6, 135)) * 0.1
    Y = X @ H.T + 0.05 * rng.normal(size=(45, 6))
    plain = _run_mean(False, X, Y, 0.1)
    nlms = _run_mean(True, X, Y, 0.1)
    assert not np.isfinite(plain[-1]) or plain[-1] > 1e3 * plain[0]  # the exponential blow-up
    # bounded: W never exceeds what fits the data (|H| entries ~0.1-0.4)
    assert np.all(np.isfinite(nlms)) and nlms.max() < 1.0
    # and it learns: the a-posteriori error shrinks along the data
    W, s = mean_init(optax.sgd(1.0), 135, 6, np.float64)
    e0 = np.linalg.norm(Y - X @ np.asarray(W).T)
    for _ in range(20):
        for dx, dp in zip(X, Y):
            W, s = mean_step(optax.sgd(1.0), W, s, dx, dp, 0.5)
    assert np.linalg.norm(Y - X @ np.asarray(W).T) < 0.3 * e0


def test_a_mean_on_the_leading_inputs_ignores_the_rest_in_fogpr_and_standard_gpr(stream):
    """mean_inputs=k: the NLMS recurrence on the first k inputs only; W's other columns stay 0,
    and the prediction is the GP's with that mean (the kernel still sees every input)."""
    X, Y = stream(30, step=0.2)
    k, params = 4, gp.GPParams(mean_lr=0.3, capacity=40)
    W = np.zeros((6, 6))
    for dx, dp in zip(X, Y):
        W = W + 0.3 * np.outer(dp - W[:, :k] @ dx[:k], np.r_[dx[:k], np.zeros(6 - k)]) / (1.0 + dx[:k] @ dx[:k])
    assert np.all(W[:, k:] == 0)
    q = X[3] * 0.7
    for model in (gp.fogpr(max_capacity=40, dim_x=6, dim_y=6, mean_inputs=k),
                  gp.standard_gpr(max_points=40, dim_x=6, dim_y=6, mean_inputs=k)):
        s = model.init(params)
        for dx, dp in zip(X, Y):
            s = model.update(s, params, dx, dp)
        np.testing.assert_allclose(np.asarray(s.W), W, rtol=1e-11, atol=1e-13)
        # the GP with that mean, by hand
        d2 = ((X[:, None, :] - X[None, :, :]) ** 2).sum(-1)
        K = np.exp(-d2 / (2 * params.sigma_rbf**2)) + params.sigma_n**2 * np.eye(len(X))
        kq = np.exp(-((X - q) ** 2).sum(-1) / (2 * params.sigma_rbf**2))
        ref = W @ q + kq @ np.linalg.solve(K, Y - X @ W.T)
        mean, _ = model.predict(s, params, q)
        np.testing.assert_allclose(np.asarray(mean), ref, rtol=1e-6, atol=1e-8)
    with pytest.raises(ValueError, match=r"mean_inputs must be in \[0, dim_x=6\]"):
        gp.fogpr(max_capacity=4, dim_x=6, dim_y=6, mean_inputs=7)
