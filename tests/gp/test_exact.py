"""Standard GPR against scikit-learn's GaussianProcessRegressor and the numpy oracle."""

import jax
import numpy as np
import pytest
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF

from fogpr_jax import gp

D = P = 6


def run(model, params, X, Y):
    s = model.init(params)
    f = jax.jit(lambda s, X, Y: jax.lax.scan(lambda s, xy: (model.update(s, params, *xy), None), s, (X, Y))[0])
    return f(s, X, Y)


@pytest.mark.parametrize("n", [30, 80])  # growing, and past N = 50 (sliding window)
def test_standard_gpr_equals_sklearn_on_the_same_points(n, stream):
    model = gp.standard_gpr(max_points=50, dim_x=D, dim_y=P)
    params = gp.GPParams(sigma_rbf=0.6, sigma_n=1e-2, mean_lr=0.0)  # zero mean, as sklearn
    X, Y = stream(n, step=0.15, seed=5)
    s = run(model, params, X, Y)
    ref = GaussianProcessRegressor(RBF(0.6, length_scale_bounds="fixed"), alpha=1e-4,
                                   optimizer=None, normalize_y=False).fit(X[-50:], Y[-50:])
    Q = X[-4:] + np.random.default_rng(0).normal(scale=0.05, size=(4, D))
    m_ref, sd_ref = ref.predict(Q, return_std=True)
    m, v = jax.vmap(model.predict, in_axes=(None, None, 0))(s, params, Q)
    assert int(s.count) == min(n, 50) and int(s.n_guard) == 0
    np.testing.assert_allclose(m, m_ref, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(np.sqrt(v), sd_ref[:, 0] if sd_ref.ndim == 2 else sd_ref, rtol=1e-6, atol=1e-8)


def test_standard_gpr_with_learned_mean_equals_the_oracle_and_fogpr_while_growing(stream, oracle):
    params = gp.GPParams(sigma_n=1e-3, capacity=100)
    X, Y = stream(60, step=0.05)
    exact = gp.standard_gpr(max_points=100, dim_x=D, dim_y=P)
    online = gp.fogpr(max_capacity=100, dim_x=D, dim_y=P)
    se, so = run(exact, params, X, Y), run(online, params, X, Y)
    xq = X[-1] + 0.02
    m_ex, _, v_ex = oracle(se, params, xq)
    me, ve = exact.predict(se, params, xq)
    mo, vo = online.predict(so, params, xq)
    np.testing.assert_allclose(me, m_ex, rtol=1e-8)
    np.testing.assert_allclose(mo, me, rtol=1e-7)
    np.testing.assert_allclose(ve, max(v_ex, 0), atol=1e-9)
    np.testing.assert_array_equal(np.asarray(se.W), np.asarray(so.W))  # same mean learning


def test_standard_gpr_skips_non_finite_input_and_a_failed_factorisation():
    model = gp.standard_gpr(max_points=5, dim_x=2, dim_y=1)
    params = gp.GPParams(sigma_n=0.0)
    s1 = model.update(model.init(params), params, np.array([0.1, 0.2]), np.array([1.0]))
    s2 = model.update(s1, params, np.array([np.nan, 0.2]), np.array([1.0]))
    assert int(s2.n_skipped) == 1 and int(s2.count) == 1
    s3 = model.update(s2, params, np.array([0.1, 0.2]), np.array([2.0]))  # duplicate, σ_n = 0
    assert int(s3.n_guard) == 1 and int(s3.count) == 1
    np.testing.assert_array_equal(np.asarray(s3.L), np.asarray(s1.L))
    with pytest.raises(ValueError, match="dx must have shape"):
        model.update(s1, params, np.zeros(3), np.zeros(1))
