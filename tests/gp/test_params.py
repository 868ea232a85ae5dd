"""GPParams checks: concrete values out of range are refused naming the field; traced ones are
clamped and counted."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import gp

D = P = 6


@pytest.mark.parametrize("field, value, match", [
    ("capacity", 0, r"GPParams\.capacity .*\[1, max_capacity=30\].*got 0"),
    ("capacity", -5, r"GPParams\.capacity .*got -5"),
    ("capacity", 1000, r"GPParams\.capacity .*max_capacity=30.*got 1000"),
    ("capacity", 2.5, r"GPParams\.capacity must be an integer"),
    ("sigma_rbf", 0.0, r"GPParams\.sigma_rbf must be a finite length scale > 0.*got 0\.0"),
    ("sigma_rbf", -0.6, r"GPParams\.sigma_rbf .*got -0\.6"),
    ("sigma_rbf", float("nan"), r"GPParams\.sigma_rbf"),
    ("sigma_n", -1e-3, r"GPParams\.sigma_n must be a finite noise std >= 0"),
    ("hyper_every", -1, r"GPParams\.hyper_every must be an integer >= 0"),
])
def test_fogpr_refuses_a_concrete_value_out_of_range_naming_the_field(field, value, match):
    model = gp.fogpr(max_capacity=30, dim_x=D, dim_y=P)
    good = gp.GPParams(capacity=30)
    bad = good._replace(**{field: value})
    s = model.init(good)
    calls = [lambda: model.init(bad), lambda: model.update(s, bad, np.zeros(D), np.zeros(P)),
             lambda: model.predict(s, bad, np.zeros(D)),
             lambda: model.update_predict(s, bad, np.zeros(D), np.zeros(P), np.zeros(D)),
             lambda: bad.check(max_capacity=30)]
    for call in calls:
        with pytest.raises(ValueError, match=match):
            call()


@pytest.mark.parametrize("lo, hi", [("sigma_rbf_min", "sigma_rbf_max"), ("sigma_n_min", "sigma_n_max")])
def test_hyperparameter_bounds_must_be_ordered(lo, hi):
    bad = gp.GPParams(capacity=10, **{lo: 0.5, hi: 0.2})
    with pytest.raises(ValueError, match=rf"GPParams\.{lo} must be <= {hi}, got 0\.5 > 0\.2"):
        bad.check()
    with pytest.raises(ValueError, match=lo):
        gp.fogpr(max_capacity=10).init(bad)
    with pytest.raises(ValueError, match=rf"GPParams\.{lo} must be a finite bound > 0"):
        gp.GPParams(**{lo: 0.0}).check()


def test_a_batch_with_one_bad_member_is_refused_and_the_message_shows_it():
    batch = gp.batch_params(gp.GPParams(capacity=jnp.array([10, 40, 20])))
    with pytest.raises(ValueError, match=r"capacity .*got \[40\]"):
        batch.check(max_capacity=30)
    assert batch._replace(capacity=jnp.array([10, 30, 20])).check(max_capacity=30) is not None


def test_models_check_only_the_fields_they_use():
    p = gp.GPParams(sigma_rbf=0.0, capacity=5000)
    lin = gp.linear(dim_x=2, dim_y=1)  # no kernel, no capacity
    s = lin.update(lin.init(p), p, np.ones(2), np.ones(1))
    assert int(s.n_updates) == 1
    exact = gp.standard_gpr(max_points=8, dim_x=2, dim_y=1)  # N is static: capacity unused
    with pytest.raises(ValueError, match="sigma_rbf"):
        exact.init(p)
    exact.init(p._replace(sigma_rbf=0.6))
    with pytest.raises(ValueError, match="capacity"):
        gp.offline(gp.fogpr(max_capacity=8, dim_x=2, dim_y=1)).update(
            gp.fogpr(max_capacity=8, dim_x=2, dim_y=1).init(gp.GPParams(capacity=8)), p._replace(sigma_rbf=0.6),
            np.ones(2), np.ones(1))


def test_traced_out_of_range_params_are_clamped_and_counted(stream, oracle):
    model = gp.fogpr(max_capacity=12, dim_x=D, dim_y=P)
    X, Y = stream(20, step=0.1)

    @jax.jit
    def run(params):
        s = jax.lax.scan(lambda s, xy: (model.update(s, params, *xy), None), model.init(params), (X, Y))[0]
        return s, model.predict(s, params, X[-1] + 0.01)

    # capacity 1000 > max_capacity behaves as 12, capacity -5 as 1; every update counts
    for cap, kept in ((1000, 12), (-5, 1), (12, 12)):
        s, (m, v) = run(gp.GPParams(capacity=jnp.asarray(cap)))
        assert int(s.count) == kept
        assert int(s.n_clamped) == (0 if cap == 12 else len(X))
        m_ex, _, _ = oracle(s, gp.GPParams(), X[-1] + 0.01)
        np.testing.assert_allclose(m, m_ex, rtol=1e-6)
    # sigma_rbf = 0 would be 0/0 in the kernel: raised to a tiny length scale, predictions finite
    s, (m, v) = run(gp.GPParams(capacity=jnp.asarray(12), sigma_rbf=jnp.asarray(0.0)))
    assert int(s.n_clamped) == len(X)
    assert np.all(np.isfinite(np.asarray(m))) and np.isfinite(float(v))
    assert np.all(np.isfinite(np.asarray(s.A_inv)))
