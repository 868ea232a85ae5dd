"""The fused FO-GPR ``update_predict`` (one pass over A⁻¹) against the exact GP and the two calls."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import gp

D = P = 6


@pytest.fixture(scope="module", params=["stable", "rank2"])
def fused_stream(request, stream):
    """(model, params, per-step fused outputs, per-step two-call outputs, final states) on a stream
    that grows past capacity (replacement regime), with a query off the stream at each step."""
    model = gp.fogpr(max_capacity=24, dim_x=D, dim_y=P, replacement=request.param)
    params = gp.GPParams(capacity=20, sigma_rbf=0.6, sigma_n=1e-2)
    X, Y = stream(60, step=0.05, seed=3)
    Q = X + 0.03 * np.random.default_rng(4).normal(size=X.shape)

    def fused(s, xyq):
        s, (m, v) = model.update_predict(s, params, *xyq)
        return s, (m, v)

    def two(s, xyq):
        s = model.update(s, params, xyq[0], xyq[1])
        return s, model.predict(s, params, xyq[2])

    run = jax.jit(lambda f, s, xs: jax.lax.scan(f, s, xs), static_argnums=0)
    sf, (mf, vf) = run(fused, model.init(params), (X, Y, Q))
    s2, (m2, v2) = run(two, model.init(params), (X, Y, Q))
    return request.param, model, params, (X, Y, Q), (sf, mf, vf), (s2, m2, v2)


@pytest.mark.slow
def test_fused_prediction_equals_the_exact_gp_on_the_kept_points(fused_stream, oracle):
    rep, model, params, (X, Y, Q), (sf, mf, vf), _ = fused_stream
    # Replay the first t steps and compare step t's fused output with the exact posterior.
    for t in (5, 19, 20, 41, 59):  # growing, filling, first replacement, replacing
        s = model.init(params)
        for j in range(t):
            s = model.update(s, params, X[j], Y[j])
        s_t, (m, v) = model.update_predict(s, params, X[t], Y[t], Q[t])
        m_ex, _, v_ex = oracle(s_t, params, Q[t])
        rtol = 1e-6 if rep == "stable" else 1e-3  # rank2 loses digits (see fogpr.py)
        np.testing.assert_allclose(m, m_ex, rtol=rtol, atol=1e-9)
        assert abs(float(v) - v_ex) < (1e-8 if rep == "stable" else 1e-4)
        # Scan vs eager replay: same algebra, different rounding (rank2 amplifies it).
        np.testing.assert_allclose(np.asarray(mf[t]), np.asarray(m), rtol=rtol * 1e-3, atol=1e-12)


def test_fused_step_matches_update_then_predict(fused_stream):
    rep, _, _, _, (sf, mf, vf), (s2, m2, v2) = fused_stream
    tol = 1e-8 if rep == "stable" else 1e-4
    np.testing.assert_allclose(np.asarray(mf), np.asarray(m2), rtol=tol, atol=tol)
    np.testing.assert_allclose(np.asarray(vf), np.asarray(v2), rtol=tol, atol=tol)
    np.testing.assert_array_equal(np.asarray(sf.mask), np.asarray(s2.mask))
    np.testing.assert_array_equal(np.asarray(sf.X), np.asarray(s2.X))
    assert int(sf.count) == int(s2.count) == 20 and int(sf.n_guard) == int(s2.n_guard)


def test_fused_step_skips_a_non_finite_observation_and_still_predicts(stream, oracle):
    model = gp.fogpr(max_capacity=10, dim_x=D, dim_y=P)
    params = gp.GPParams(capacity=10, sigma_n=1e-2)
    X, Y = stream(12, step=0.1, seed=5)
    s = model.init(params)
    for j in range(12):
        s = model.update(s, params, X[j], Y[j])
    bad = X[0].copy()
    bad[1] = np.nan
    t, (m, v) = model.update_predict(s, params, bad, Y[0], X[3])
    assert int(t.n_skipped) == int(s.n_skipped) + 1
    np.testing.assert_array_equal(np.asarray(t.A_inv), np.asarray(s.A_inv))
    m_ex, _, v_ex = oracle(s, params, X[3])
    np.testing.assert_allclose(m, m_ex, rtol=1e-6, atol=1e-9)
    assert np.isfinite(v) and abs(float(v) - v_ex) < 1e-8


def test_update_predict_falls_back_to_two_calls_for_models_without_fusion(stream):
    model = gp.standard_gpr(max_points=16, dim_x=D, dim_y=P)
    assert model.update_predict is None
    params = gp.GPParams()
    X, Y = stream(5, seed=6)
    s = model.init(params)
    s, (m, v) = gp.update_predict(model, s, params, X[0], Y[0], X[1])
    ref = model.update(model.init(params), params, X[0], Y[0])
    m_ref, v_ref = model.predict(ref, params, X[1])
    np.testing.assert_array_equal(np.asarray(m), np.asarray(m_ref))
    np.testing.assert_array_equal(np.asarray(v), np.asarray(v_ref))


def test_fused_step_rejects_a_wrong_query_shape():
    model = gp.fogpr(max_capacity=4, dim_x=D, dim_y=P)
    params = gp.GPParams(capacity=4)
    with pytest.raises(ValueError, match="dx_q"):
        model.update_predict(model.init(params), params, jnp.zeros(D), jnp.zeros(P), jnp.zeros(D + 1))
