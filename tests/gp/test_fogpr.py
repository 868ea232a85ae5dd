"""FO-GPR against exact GP algebra, transforms, capacity masking, guards and bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import gp

D = P = 6


def scan_runner(model):
    """jit(scan(update)) over a chunk of observations; one compile per chunk length."""

    @jax.jit
    def run(state, params, X, Y):
        def body(s, xy):
            return model.update(s, params, xy[0], xy[1]), None

        return jax.lax.scan(body, state, (X, Y))[0]

    return run


@pytest.fixture(scope="module")
def m300():
    out = {}
    for rep in ("stable", "rank2"):
        model = gp.fogpr(max_capacity=300, dim_x=D, dim_y=P, replacement=rep)
        out[rep] = (model, scan_runner(model))
    return out


def rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - b) / np.linalg.norm(b))


def drift_run(model, run, params, X, Y, checkpoints, oracle, chunk=100):
    """Errors of predict vs the exact GP on the stored points at each checkpoint (in steps)."""
    state = model.init(params)
    errs = {}
    for c in range(len(X) // chunk):
        state = run(state, params, X[c * chunk:(c + 1) * chunk], Y[c * chunk:(c + 1) * chunk])
        n = (c + 1) * chunk
        if n in checkpoints:
            xq = X[n - 1] + 0.02
            mean, var = model.predict(state, params, xq)
            m_ex, r_ex, v_ex = oracle(state, params, xq)
            errs[n] = dict(mean=rel(mean, m_ex), resid=rel(mean - m_ex + r_ex, r_ex),
                           var=abs(float(var) - max(v_ex, 0.0)))
    return state, errs


def test_stable_fogpr_equals_exact_gp_in_growth_and_after_5000_replacements(m300, stream, oracle):
    model, run = m300["stable"]
    params = gp.GPParams()  # paper defaults: sigma_rbf 0.6, sigma_n 1e-3, M = 300
    X, Y = stream(5400)
    checks = {100, 200, 300, 400, 1300, 2300, 5300, 5400}
    state, errs = drift_run(model, run, params, X, Y, checks, oracle)
    assert int(state.count) == 300 and int(state.n_updates) == 5400
    assert int(state.n_guard) == 0 and int(state.n_skipped) == 0
    assert not np.allclose(np.asarray(state.W), 0)  # the linear mean was learned
    for n, e in errs.items():
        assert e["mean"] <= 1e-4, (n, e)
        assert e["resid"] <= 1e-4, (n, e)  # the GP part alone, not hidden behind W δx
        assert e["var"] <= 1e-6, (n, e)


def test_rank2_fogpr_is_exact_when_well_conditioned_and_its_drift_is_reported(
    m300, stream, oracle, record_property
):
    model, run = m300["rank2"]
    X, Y = stream(1300)
    p_wide = gp.GPParams(sigma_n=0.1)
    _, errs_ok = drift_run(model, run, p_wide, X, Y, {1300}, oracle)
    assert errs_ok[1300]["mean"] <= 1e-8  # the rank-2 algebra itself is right
    p_paper = gp.GPParams()
    _, errs = drift_run(model, run, p_paper, X, Y, {400, 1300}, oracle)
    _, errs_stable = drift_run(*m300["stable"], p_paper, X, Y, {400, 1300}, oracle)
    for n in (400, 1300):
        record_property(f"rank2_rel_err_after_{n - 300}_replacements", errs[n]["mean"])
        print(f"rank-2 drift after {n - 300} replacements: {errs[n]['mean']:.2e} relative "
              f"(stable: {errs_stable[n]['mean']:.2e})")
        assert np.isfinite(errs[n]["mean"])
        assert errs_stable[n]["mean"] < errs[n]["mean"]


@pytest.mark.parametrize("sigma_n, bound", [(0.1, 1e-8), (0.03, 1e-5), (0.01, 3e-3)])
@pytest.mark.slow
def test_rank2_drift_vs_exact_algebra_stays_bounded_over_20000_replacements(stream, oracle, sigma_n, bound):
    # The rank-2 form loses digits in the 2x2 capacitance at every replacement (worse as sigma_n
    # shrinks), but the error must not accumulate along the stream: it stays below a bound set
    # by sigma_n (about 10x the measured level) and at most 10x its level after 1000 steps.
    M = 60
    model = gp.fogpr(max_capacity=M, dim_x=D, dim_y=P, replacement="rank2")
    run = scan_runner(model)
    params = gp.GPParams(capacity=M, sigma_n=sigma_n)
    X, Y = stream(M + 20000, step=0.03)
    state, done, errs = model.init(params), 0, {}
    for n in (1000, 5000, 20000):
        state = run(state, params, X[done:M + n], Y[done:M + n])
        done = M + n
        xq = X[done - 1] + 0.02
        mean, _ = model.predict(state, params, xq)
        m_ex, _, _ = oracle(state, params, xq)
        m = np.asarray(state.mask)
        Xs = np.asarray(state.X)[m]
        A = np.exp(-((Xs[:, None] - Xs[None]) ** 2).sum(-1) / (2 * 0.6**2)) + sigma_n**2 * np.eye(M)
        inv_err = np.abs(np.asarray(state.A_inv)[np.ix_(m, m)] @ A - np.eye(M)).max()
        errs[n] = (rel(mean, m_ex), inv_err)
    assert int(state.n_guard) == 0 and int(state.count) == M
    for n, (e_mean, e_inv) in errs.items():
        assert e_mean <= bound, (n, errs)
        assert e_inv <= 100 * bound, (n, errs)
    assert errs[20000][0] <= 10 * errs[1000][0] + 1e-14, errs


def test_A_inv_is_the_inverse_of_the_stored_gram_and_empty_slots_are_zero(stream):
    model = gp.fogpr(max_capacity=40, dim_x=D, dim_y=P)
    params = gp.GPParams(sigma_n=0.05, capacity=30)
    X, Y = stream(100, step=0.2)
    state = scan_runner(model)(model.init(params), params, X, Y)
    m = np.asarray(state.mask)
    assert m.sum() == 30 and int(state.count) == 30
    Xs = np.asarray(state.X)[m]
    A = np.exp(-((Xs[:, None] - Xs[None]) ** 2).sum(-1) / (2 * 0.6**2)) + 0.05**2 * np.eye(30)
    A_inv = np.asarray(state.A_inv)
    np.testing.assert_allclose(A_inv[np.ix_(m, m)], np.linalg.inv(A), rtol=1e-8, atol=1e-8)
    assert np.all(A_inv[~m] == 0) and np.all(A_inv[:, ~m] == 0)
    ref = gp.refactor(state, params)
    np.testing.assert_allclose(np.asarray(ref.A_inv), A_inv, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(np.asarray(ref.rowsum), np.asarray(state.rowsum), rtol=1e-10)


@pytest.mark.slow
def test_runtime_capacity_equals_a_model_built_with_that_static_capacity(stream):
    X, Y = stream(200, step=0.1)
    big, small = gp.fogpr(max_capacity=60, dim_x=D, dim_y=P), gp.fogpr(max_capacity=25, dim_x=D, dim_y=P)
    s_big = scan_runner(big)(big.init(gp.GPParams(capacity=25)), gp.GPParams(capacity=25), X, Y)
    s_small = scan_runner(small)(small.init(gp.GPParams(capacity=25)), gp.GPParams(capacity=25), X, Y)
    assert int(s_big.count) == int(s_small.count) == 25
    assert not np.asarray(s_big.mask)[25:].any()
    np.testing.assert_allclose(np.asarray(s_big.X)[:25], np.asarray(s_small.X), rtol=0, atol=0)
    for xq in X[-5:] + 0.03:
        mb, vb = big.predict(s_big, gp.GPParams(capacity=25), xq)
        ms, vs = small.predict(s_small, gp.GPParams(capacity=25), xq)
        np.testing.assert_allclose(mb, ms, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(vb, vs, rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_vmap_over_params_equals_separate_runs_without_recompiling(stream, count_compiles):
    model = gp.fogpr(max_capacity=40, dim_x=D, dim_y=P)
    run = scan_runner(model)
    X, Y = stream(120, step=0.1)
    rows = [gp.GPParams(sigma_rbf=0.4, sigma_n=1e-3, capacity=40),
            gp.GPParams(sigma_rbf=0.6, sigma_n=1e-2, capacity=20),
            gp.GPParams(sigma_rbf=1.0, sigma_n=1e-3, capacity=33)]
    batch = jax.tree_util.tree_map(lambda *a: jnp.asarray(a), *rows)
    assert jax.tree_util.tree_all(jax.tree_util.tree_map(
        lambda a, b: bool(jnp.all(a == b)), gp.batch_params(batch), batch))
    states = jax.vmap(model.init)(batch)
    states = jax.vmap(run, in_axes=(0, 0, None, None))(states, batch, X, Y)
    xq = X[-1] + 0.05
    means, vars_ = jax.vmap(model.predict, in_axes=(0, 0, None))(states, batch, xq)
    for b, prm in enumerate(rows):
        s = run(model.init(prm), prm, X, Y)
        m, v = model.predict(s, prm, xq)
        np.testing.assert_allclose(means[b], m, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(vars_[b], v, rtol=1e-9, atol=1e-12)
        assert int(states.count[b]) == prm.capacity
    # a second call with new numbers (same shapes) reuses the compiled scan
    with count_compiles() as n:
        run(model.init(rows[1]), rows[1], X, Y)
    assert n[0] == 0


def test_update_does_not_recompile_on_the_second_call(stream, count_compiles):
    model = gp.fogpr(max_capacity=30, dim_x=D, dim_y=P)
    params = gp.GPParams(capacity=jnp.asarray(30), sigma_rbf=jnp.asarray(0.6))
    X, Y = stream(4)
    with count_compiles() as first:
        s = model.update(model.init(params), params, X[0], Y[0])
    assert first[0] >= 1  # the counter sees compilations
    with count_compiles() as n:
        s = model.update(s, params, X[1], Y[1])
        s = model.update(s, params._replace(sigma_rbf=jnp.asarray(0.7)), X[2], Y[2])
    assert n[0] == 0
    assert int(s.count) == 3
    with count_compiles() as strong:  # jnp.asarray(0.6) is weakly typed, np.float64 is not
        model.update(s, params._replace(sigma_rbf=np.float64(0.7)), X[3], Y[3])
    assert strong[0] >= 1  # a new signature compiles, and the counter sees it


def test_plain_jit_vmap_of_one_and_grad_of_predict_agree_and_are_finite(stream):
    model = gp.fogpr(max_capacity=30, dim_x=D, dim_y=P)
    params = gp.GPParams(sigma_n=1e-3, capacity=30)
    X, Y = stream(60, step=0.1)
    state = scan_runner(model)(model.init(params), params, X, Y)
    xq = jnp.asarray(X[-1] + 0.03)
    m_jit, v_jit = model.predict(state, params, xq)
    with jax.disable_jit():
        m_plain, v_plain = model.predict(state, params, xq)
    m_vm, v_vm = jax.vmap(model.predict, in_axes=(None, None, 0))(state, params, xq[None])
    np.testing.assert_allclose(m_plain, m_jit, rtol=1e-10)
    np.testing.assert_allclose(m_vm[0], m_jit, rtol=1e-10)
    np.testing.assert_allclose(v_vm[0], v_jit, rtol=1e-8, atol=1e-14)
    np.testing.assert_allclose(v_plain, v_jit, rtol=1e-8, atol=1e-14)

    def f(q):
        m, v = model.predict(state, params, q)
        return jnp.sum(m * jnp.arange(1, P + 1)) + v

    g = jax.grad(f)(xq)
    g_jit = jax.jit(jax.grad(f))(xq)
    h = 1e-6
    fd = np.array([(f(xq.at[j].add(h)) - f(xq.at[j].add(-h))) / (2 * h) for j in range(D)])
    assert np.all(np.isfinite(g))
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(g_jit, g, rtol=1e-10)


def test_non_finite_observations_are_skipped_and_counted(stream):
    model = gp.fogpr(max_capacity=10, dim_x=D, dim_y=P)
    params = gp.GPParams(capacity=10)
    X, Y = stream(30, step=0.2)
    for n_before in (5, 25):  # growing and full
        s = scan_runner(model)(model.init(params), params, X[:n_before], Y[:n_before])
        bad = [(X[0].copy(), Y[0].copy()) for _ in range(3)]
        bad[0][0][2] = np.nan
        bad[1][1][4] = np.inf
        bad[2][0][0] = -np.inf
        t = s
        for dx, dp in bad:
            t = model.update(t, params, dx, dp)
        assert int(t.n_skipped) == 3 and int(t.n_guard) == 0
        for name in ("X", "Y", "mask", "A_inv", "W", "rowsum", "t_in", "count", "n_updates"):
            np.testing.assert_array_equal(np.asarray(getattr(t, name)), np.asarray(getattr(s, name)), name)
        assert all(np.all(np.isfinite(np.asarray(a))) for a in jax.tree_util.tree_leaves(t))


def test_duplicate_inputs_keep_the_inverse_exact(oracle):
    model = gp.fogpr(max_capacity=20, dim_x=D, dim_y=P)
    params = gp.GPParams(capacity=20)
    r = np.random.default_rng(1)
    x = r.normal(size=D) * 0.1
    X = np.repeat(x[None], 50, axis=0)
    Y = r.normal(size=(50, P)) * 0.01 + 1.0
    X[::7] += 0.3  # a few distinct points among the duplicates
    s = scan_runner(model)(model.init(params), params, X, Y)
    m, v = model.predict(s, params, x)
    m_ex, _, v_ex = oracle(s, params, x)
    assert int(s.count) == 20 and int(s.n_guard) == 0
    np.testing.assert_allclose(m, m_ex, rtol=1e-4)  # the bound for the stable form
    assert np.isfinite(v) and abs(float(v) - v_ex) < 1e-6


def test_a_lost_pivot_is_detected_and_the_point_skipped():
    # sigma_n = 0 and an exact duplicate: the Schur complement is 0, A would be singular.
    model = gp.fogpr(max_capacity=5, dim_x=D, dim_y=P)
    params = gp.GPParams(sigma_n=0.0, capacity=5)
    x = np.full(D, 0.1)
    s1 = model.update(model.init(params), params, x, np.ones(P))
    s2 = model.update(s1, params, x, 2 * np.ones(P))
    assert int(s2.n_guard) == 1 and int(s2.count) == 1
    np.testing.assert_array_equal(np.asarray(s2.A_inv), np.asarray(s1.A_inv))
    assert np.all(np.isfinite(np.asarray(s2.A_inv)))


def test_float32_stays_bounded_at_sigma_n_0p1(stream, oracle):
    model = gp.fogpr(max_capacity=100, dim_x=D, dim_y=P, dtype=jnp.float32)
    params = gp.GPParams(sigma_n=0.1, capacity=100)
    X, Y = stream(1100)
    s = scan_runner(model)(model.init(params), params, X.astype(np.float32), Y.astype(np.float32))
    assert s.A_inv.dtype == jnp.float32 and int(s.n_guard) == 0
    for xq in X[-3:] + 0.02:
        m, v = model.predict(s, params, xq)
        m_ex, r_ex, _ = oracle(s, params, xq)
        assert rel(m, m_ex) < 1e-3


def test_wrong_shapes_and_types_raise_errors_naming_the_argument():
    model = gp.fogpr(max_capacity=5, dim_x=D, dim_y=P)
    params = gp.GPParams(capacity=5)
    s = model.init(params)
    with pytest.raises(ValueError, match=r"dx must have shape \(6,\)"):
        model.update(s, params, np.zeros(5), np.zeros(P))
    with pytest.raises(ValueError, match=r"dp must have shape \(6,\)"):
        model.update(s, params, np.zeros(D), np.zeros((1, P)))
    with pytest.raises(ValueError, match=r"dx_q must have shape \(6,\)"):
        model.predict(s, params, np.zeros((2, D)))
    with pytest.raises(TypeError, match="params must be a fogpr_jax.gp.GPParams"):
        model.predict(s, {"sigma_rbf": 0.6}, np.zeros(D))
    with pytest.raises(ValueError, match="max_capacity"):
        gp.fogpr(max_capacity=0)
    with pytest.raises(ValueError, match="replacement"):
        gp.fogpr(replacement="cholesky")
    # integer inputs are cast to the model dtype
    s = model.update(s, params, np.arange(D), np.arange(P))
    assert s.X.dtype == jnp.float64 and int(s.count) == 1


def test_float64_without_x64_raises_a_clear_error():
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(RuntimeError, match=r"fogpr_jax.setup\(\)"):
            gp.fogpr(max_capacity=5)
        assert gp.fogpr(max_capacity=5, dtype=jnp.float32).dtype == np.float32
    finally:
        jax.config.update("jax_enable_x64", True)


def test_a_diverging_mean_rate_is_dropped_and_counted():
    model = gp.fogpr(max_capacity=5, dim_x=2, dim_y=1)
    # The normalised step is e δxᵀ / (1 + ‖δx‖²) · mean_lr: 5e9 · 1e300 overflows.
    params = gp.GPParams(mean_lr=1e300, capacity=5)
    s = model.update(model.init(params), params, np.array([1.0, 0.0]), np.array([1e10]))
    assert int(s.n_guard) == 1 and np.all(np.isfinite(np.asarray(s.W)))
    assert int(s.count) == 1  # the GP part still took the point
