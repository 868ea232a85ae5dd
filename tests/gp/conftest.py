"""Shared data streams and the exact-GP oracle (numpy float64) for the GP tests."""

import numpy as np
import pytest

from fogpr_jax.gp.synthetic import smooth_stream


def exact_gp(X, Y, W, sigma_rbf, sigma_n, xq):
    """Exact GP algebra by a float64 solve: (mean, residual part, latent var) at xq."""
    X = np.asarray(X, np.float64)
    Y = np.asarray(Y, np.float64)
    W = np.asarray(W, np.float64)
    xq = np.asarray(xq, np.float64)
    sq = ((X[:, None, :] - X[None, :, :]) ** 2).sum(-1)
    A = np.exp(-sq / (2 * sigma_rbf**2)) + sigma_n**2 * np.eye(len(X))
    k = np.exp(-((X - xq) ** 2).sum(-1) / (2 * sigma_rbf**2))
    alpha = np.linalg.solve(A, Y - X @ W.T)
    resid = k @ alpha
    var = 1.0 - k @ np.linalg.solve(A, k)
    return W @ xq + resid, resid, var


def exact_from_state(state, params, xq):
    m = np.asarray(state.mask)
    return exact_gp(np.asarray(state.X)[m], np.asarray(state.Y)[m], state.W,
                    float(params.sigma_rbf), float(params.sigma_n), xq)


@pytest.fixture(scope="session")
def stream():
    """``stream(n, step=..., seed=...) -> (X, Y)``: the AR(1) walk of fogpr_jax.gp.synthetic."""
    return smooth_stream


@pytest.fixture(scope="session")
def oracle():
    return exact_from_state


