"""The online linear mean: normalised SGD equals the numpy recurrence and cannot diverge;
mean_lr scales any optax rule."""

import jax
import numpy as np
import optax
import pytest

from fogpr_jax import gp
from fogpr_jax.gp.mean import forward_inverse, mean_init, mean_step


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


def test_the_forward_mean_equals_the_numpy_recurrence_and_its_damped_inverse(stream, oracle):
    """mean_damping λ > 0: F by the normalised forward recurrence on (δp → δx), W its damped
    inverse (F Fᵀ + λ I)⁻¹ F, and the prediction the GP's with that W, in both GP models."""
    X, Y = stream(30, step=0.2)
    X = X[:, :4]  # d = 4 features, p = 6 gripper coordinates (fewer features than commands)
    lam, params = 0.05, gp.GPParams(mean_lr=0.3, capacity=40, mean_damping=0.05)
    F = np.zeros((6, 4))
    for dx, dp in zip(X, Y):
        F = F + 0.3 * np.outer(dp, dx - F.T @ dp) / (1.0 + dp @ dp)
    W = np.linalg.solve(F @ F.T + lam * np.eye(6), F)
    q = X[3] * 0.7
    for model in (gp.fogpr(max_capacity=40, dim_x=4, dim_y=6), gp.standard_gpr(max_points=40, dim_x=4, dim_y=6)):
        s = jax.jit(lambda s: jax.lax.scan(lambda s, xy: (model.update(s, params, *xy), None), s, (X, Y))[0])(
            model.init(params))
        np.testing.assert_allclose(np.asarray(s.F), F, rtol=1e-11, atol=1e-13)
        np.testing.assert_allclose(np.asarray(s.W), W, rtol=1e-9, atol=1e-12)
        ref, _, _ = oracle(s, params, q)  # exact GP algebra with the state's X, Y and W
        mean, _ = model.predict(s, params, q)
        np.testing.assert_allclose(np.asarray(mean), ref, rtol=1e-6, atol=1e-8)
    # λ = 0 keeps the inverse mean (δp on δx)
    m, inverse = gp.fogpr(max_capacity=40, dim_x=4, dim_y=6), params._replace(mean_damping=0.0)
    s = m.init(inverse)
    for dx, dp in zip(X[:5], Y[:5]):
        s = m.update(s, inverse, dx, dp)
    Wi = np.zeros((6, 4))
    for dx, dp in zip(X[:5], Y[:5]):
        Wi = Wi + 0.3 * np.outer(dp - Wi @ dx, dx) / (1.0 + dx @ dx)
    np.testing.assert_allclose(np.asarray(s.W), Wi, rtol=1e-11, atol=1e-13)


def test_the_forward_mean_is_unbiased_under_feature_noise_where_the_inverse_attenuates():
    """δx = J δp + noise of the signal's size: the inverse fit of δp on δx shrinks towards
    Jᵀ(J Jᵀ + σ² I)⁻¹ (gains cut by about half here); the forward fit's inverse recovers J⁻¹."""
    rng = np.random.default_rng(3)
    J = np.array([[1.0, 0.3, 0.0], [0.0, 1.2, -0.2], [0.1, 0.0, 0.8]])
    dp = rng.normal(size=(3000, 3))
    dx = dp @ J.T + 1.0 * rng.normal(size=(3000, 3))
    model = gp.fogpr(max_capacity=5, dim_x=3, dim_y=3)

    def final_W(damping):
        params = gp.GPParams(mean_lr=0.005, capacity=5, sigma_n=0.5, mean_damping=damping)
        step = jax.jit(lambda s, xy: (model.update(s, params, *xy), None))
        return np.asarray(jax.lax.scan(step, model.init(params), (dx, dp))[0].W)

    J_inv = np.linalg.inv(J)
    err_fwd = np.linalg.norm(final_W(1e-4) - J_inv) / np.linalg.norm(J_inv)
    err_inv = np.linalg.norm(final_W(0.0) - J_inv) / np.linalg.norm(J_inv)
    shrunk = J.T @ np.linalg.inv(J @ J.T + np.eye(3))  # what least squares of δp on δx converges to
    assert err_fwd < 0.15
    assert err_inv > 0.45
    np.testing.assert_allclose(final_W(0.0), shrunk, atol=0.08)


def test_the_damped_inverse_bounds_every_gain_and_negative_damping_is_refused(rng):
    F = rng.normal(size=(6, 135)) * np.logspace(-3, 1, 6)[:, None]  # singular values 1e-3 .. 10
    for lam in (1e-3, 0.1, 1.0):
        W = np.asarray(forward_inverse(F, lam))
        s = np.linalg.svd(W, compute_uv=False)
        assert s.max() <= 1 / (2 * np.sqrt(lam)) * (1 + 1e-9)
        sF = np.linalg.svd(F, compute_uv=False)
        np.testing.assert_allclose(np.sort(s), np.sort(sF / (sF**2 + lam)), rtol=1e-8)
    with pytest.raises(ValueError, match="GPParams.mean_damping must be a finite damping >= 0"):
        gp.fogpr(max_capacity=4, dim_x=2, dim_y=2).init(gp.GPParams(capacity=4, mean_damping=-0.1))


def test_forward_eps_sets_the_forward_steps_regulariser_in_both_gp_models(stream):
    """``GPParams.forward_eps`` ε_F is the regulariser of the forward recurrence
    F ← F + γ δp (δx − Fᵀδp)ᵀ / (ε_F + ‖δp‖²) (numpy reference), and 0 is refused."""
    X, Y = stream(20, step=0.2)
    params = gp.GPParams(mean_lr=0.3, capacity=30, mean_damping=0.05, forward_eps=0.1)
    F = np.zeros((6, 6))
    for dx, dp in zip(X, Y):
        F = F + 0.3 * np.outer(dp, dx - F.T @ dp) / (0.1 + dp @ dp)
    for model in (gp.fogpr(max_capacity=30, dim_x=6, dim_y=6), gp.standard_gpr(max_points=30, dim_x=6, dim_y=6)):
        s = jax.jit(lambda s: jax.lax.scan(lambda s, xy: (model.update(s, params, *xy), None), s, (X, Y))[0])(
            model.init(params))
        np.testing.assert_allclose(np.asarray(s.F), F, rtol=1e-11, atol=1e-13)
    with pytest.raises(ValueError, match="GPParams.forward_eps must be a finite regulariser > 0"):
        gp.fogpr(max_capacity=4, dim_x=2, dim_y=2).init(gp.GPParams(capacity=4, forward_eps=0.0))


def test_a_forward_model_short_of_its_data_overshoots_unless_forward_eps_fits_the_command_scale():
    """Commands of 0.4 units per gripper (4 mm at dp_scale 1 cm), one object direction: after
    8 pairs the forward step at ε_F = 1 has learned less than half of the gain, and its damped
    inverse asks for more than twice the move the query needs (the towel's overshoot after
    its demonstration). At ε_F = 0.1 the same 8 pairs leave it within 25 %."""
    p, d, lam = 6, 9, 0.1
    u = np.zeros(p)
    u[[0, 3]] = 1 / np.sqrt(2)                       # both grippers along x
    v = np.linspace(1.0, 2.0, d)
    v /= np.linalg.norm(v)
    s_true = 5.0                                     # |δx| per unit |δp| (model units)
    J = s_true * np.outer(v, u)                      # δx = J δp
    dp = 0.4 * np.sqrt(2) * u                        # 0.4 per gripper

    def first_command(eps):
        params = gp.GPParams(mean_lr=0.3, capacity=20, mean_damping=lam, forward_eps=eps, sigma_n=0.1)
        model = gp.fogpr(max_capacity=20, dim_x=d, dim_y=p)
        pairs = (np.tile(J @ dp, (8, 1)), np.tile(dp, (8, 1)))
        q = 4.0 * v                                  # asks the features for |δx| = 4
        run = jax.jit(lambda s: model.predict(jax.lax.scan(
            lambda s, xy: (model.update(s, params, *xy), None), s, pairs)[0], params, q)[0])
        return np.asarray(run(model.init(params)))

    need = 4.0 / s_true                              # the move that does it: 0.8 along u
    over, fitted = first_command(1.0), first_command(0.1)
    assert np.dot(over, u) > 2.0 * need
    assert abs(np.dot(fitted, u) - need) < 0.25 * need
