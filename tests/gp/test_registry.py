"""Every registered model honours the shared contract: counters, scan, vmap over states/params."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import gp

STATIC = {
    "fogpr": dict(max_capacity=8, dim_x=3, dim_y=2),
    "standard_gpr": dict(max_points=8, dim_x=3, dim_y=2),
    "offline_gpr": dict(max_capacity=8, dim_x=3, dim_y=2),
    "linear": dict(dim_x=3, dim_y=2),
}


@pytest.mark.parametrize("kind", sorted(gp.KINDS))
@pytest.mark.slow
def test_model_kind_runs_in_scan_under_vmap_with_integer_counters(kind):
    model = gp.make(kind, **STATIC[kind])
    assert (model.dim_x, model.dim_y) == (3, 2) and kind.split("_")[0] in model.name
    r = np.random.default_rng(0)
    X, Y = r.normal(size=(12, 3)) * 0.5, r.normal(size=(12, 2))
    X[4, 1] = np.nan
    batch = gp.batch_params(gp.GPParams(sigma_rbf=jnp.array([0.5, 1.0]), capacity=jnp.array([8, 5]),
                                        learn_until=jnp.array([-1, 6])))

    def run(params):
        s = model.init(params)
        s = jax.lax.scan(lambda s, xy: (model.update(s, params, *xy), None), s, (X, Y))[0]
        return s, model.predict(s, params, X[0])

    states, (mean, var) = jax.jit(jax.vmap(run))(batch)
    for name in ("count", "n_skipped", "n_guard"):
        assert jnp.issubdtype(getattr(states, name).dtype, jnp.integer)
    # the NaN row is at step 4 < learn_until = 6, so every model skips it exactly once
    np.testing.assert_array_equal(np.asarray(states.n_skipped), [1, 1])
    assert mean.shape == (2, 2) and var.shape == (2,)
    assert np.all(np.isfinite(np.asarray(mean))) and np.all(np.asarray(var) >= 0)
    for b in range(2):  # vmapped run equals a separate run
        prm = jax.tree_util.tree_map(lambda a: a[b], batch)
        _, (m1, v1) = run(prm)
        np.testing.assert_allclose(mean[b], m1, rtol=1e-9, atol=1e-12)
    # vmap over states with shared params (in_axes=(0, None, 0))
    p0 = gp.GPParams(capacity=8)
    s0 = jax.vmap(lambda _: model.init(p0))(jnp.arange(3))
    s1 = jax.vmap(model.update, in_axes=(0, None, 0, 0))(s0, p0, X[:3], Y[:3])
    m, _ = jax.vmap(model.predict, in_axes=(0, None, None))(s1, p0, X[0])
    assert m.shape == (3, 2)


def test_unknown_kind_names_the_choices():
    with pytest.raises(ValueError, match="choose one of"):
        gp.make("sparse_gp")
