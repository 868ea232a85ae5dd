"""Forgetting criteria pick the brute-force choice and the replaced slot is that one."""

import jax
import numpy as np
import pytest

from fogpr_jax import gp

D = P = 6
M = 25


def brute_rowsum(state, params):
    m = np.asarray(state.mask)
    X = np.asarray(state.X)
    K = np.exp(-((X[:, None] - X[None]) ** 2).sum(-1) / (2 * params.sigma_rbf**2))
    A = np.where(m[:, None] & m[None], K, 0) + np.diag(np.where(m, params.sigma_n**2, 0))
    return A.sum(1), A


def brute_contribution(state, params):
    m = np.asarray(state.mask)
    _, A = brute_rowsum(state, params)
    A_inv = np.linalg.inv(A[np.ix_(m, m)])
    X, Y, W = (np.asarray(a) for a in (state.X, state.Y, state.W))
    alpha = A_inv @ (Y[m] - X[m] @ W.T)
    score = (alpha**2).sum(1) / np.diag(A_inv)
    return np.flatnonzero(m)[np.argmin(score)]


@pytest.mark.parametrize("kind", ["max_rowsum", "oldest", "min_contribution"])
@pytest.mark.slow
def test_each_full_step_replaces_the_brute_force_choice(kind, stream, oracle):
    exact_from_state = oracle
    model = gp.fogpr(max_capacity=M, dim_x=D, dim_y=P, forgetting=kind)
    params = gp.GPParams(sigma_n=1e-2, capacity=M)
    X, Y = stream(M + 40, step=0.2, seed=3)
    s = jax.jit(lambda s, X, Y: jax.lax.scan(
        lambda s, xy: (model.update(s, params, *xy), None), s, (X, Y))[0])(model.init(params), X[:M], Y[:M])
    for t in range(M, M + 40):
        rowsum, _ = brute_rowsum(s, params)
        if kind == "max_rowsum":
            np.testing.assert_allclose(np.asarray(s.rowsum), rowsum, rtol=1e-10)
            expect = int(np.argmax(np.where(np.asarray(s.mask), rowsum, -np.inf)))
        elif kind == "oldest":
            expect = t % M  # a sliding window replaces slots round-robin
        else:
            expect = int(brute_contribution(s, params))
        assert int(gp.FORGETTING[kind](s, params)) == expect
        s_next = model.update(s, params, X[t], Y[t])
        changed = np.flatnonzero(np.any(np.asarray(s_next.X) != np.asarray(s.X), axis=1))
        assert changed.tolist() == [expect]
        s = s_next
    # whatever was forgotten, the prediction is still the exact GP on the points kept
    xq = X[-1] + 0.05
    mean, _ = model.predict(s, params, xq)
    np.testing.assert_allclose(mean, exact_from_state(s, params, xq)[0], rtol=1e-8)
    if kind == "oldest":  # the stored set is the last M inputs
        got = np.asarray(s.X)[np.argsort(np.asarray(s.t_in))]
        np.testing.assert_array_equal(got, X[-M:])


@pytest.mark.slow
def test_a_custom_criterion_callable_is_used():
    model = gp.fogpr(max_capacity=4, dim_x=2, dim_y=1, forgetting=lambda s, p: np.int32(2))
    params = gp.GPParams(capacity=4, sigma_n=0.1)
    s = model.init(params)
    for t in range(6):
        s = model.update(s, params, np.array([t, 0.0]), np.array([t * 1.0]))
    np.testing.assert_array_equal(np.asarray(s.X)[:, 0], [0, 1, 5, 3])


def test_an_unknown_criterion_name_is_rejected():
    with pytest.raises(ValueError, match="forgetting must be one of"):
        gp.fogpr(max_capacity=4, forgetting="lru")
