"""Adaptive linear (Jacobian) baseline against its closed forms and a numpy recurrence."""

import jax
import numpy as np

from fogpr_jax import gp


def test_normalised_rule_with_unit_gain_interpolates_the_last_observation():
    model = gp.linear(dim_x=4, dim_y=3, normalized=True)
    params = gp.GPParams(linear_lr=1.0, linear_eps=0.0)
    r = np.random.default_rng(0)
    s = model.init(params)
    for _ in range(5):
        dx, dp = r.normal(size=4), r.normal(size=3)
        s = model.update(s, params, dx, dp)
        np.testing.assert_allclose(model.predict(s, params, dx)[0], dp, rtol=1e-12, atol=1e-12)


def test_gradient_rule_equals_the_numpy_recurrence_and_converges_to_the_true_map():
    model = gp.linear(dim_x=4, dim_y=3)
    params = gp.GPParams(linear_lr=0.2)
    r = np.random.default_rng(1)
    H_true = r.normal(size=(3, 4))
    DX = r.normal(size=(400, 4)) * 0.5
    DP = DX @ H_true.T
    s = jax.jit(lambda s: jax.lax.scan(lambda s, xy: (model.update(s, params, *xy), None), s, (DX, DP))[0])(
        model.init(params))
    H = np.zeros((3, 4))
    for dx, dp in zip(DX, DP):
        H = H + 0.2 * np.outer(dp - H @ dx, dx)
    np.testing.assert_allclose(np.asarray(s.H), H, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(np.asarray(s.H), np.linalg.lstsq(DX, DP, rcond=None)[0].T, atol=1e-6)
    mean, var = model.predict(s, params, DX[0])
    assert float(var) == 0.0 and int(s.n_updates) == 400 and int(s.count) == 0


def test_linear_skips_non_finite_input_and_guards_divergence():
    model = gp.linear(dim_x=2, dim_y=2)
    s = model.init(gp.GPParams())
    s = model.update(s, gp.GPParams(), np.array([np.inf, 0.0]), np.zeros(2))
    assert int(s.n_skipped) == 1 and np.all(np.asarray(s.H) == 0)
    s = model.update(s, gp.GPParams(linear_lr=1e308), np.array([1e10, 0.0]), np.ones(2))
    assert int(s.n_guard) == 1 and np.all(np.isfinite(np.asarray(s.H)))
