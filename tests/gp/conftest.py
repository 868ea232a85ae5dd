"""Shared data streams and the exact-GP oracle (numpy float64) for the GP tests."""

import numpy as np
import pytest


def make_stream(n, d=6, p=6, step=0.03, seed=0):
    """Random-walk δx (the paper's setting: slowly moving features) and a smooth target δp."""
    r = np.random.default_rng(seed)
    # A slow AR(1) walk (ρ = 0.995, stationary std ≈ 10·step): dense, redundant inputs like the
    # paper's feature velocities, and bounded, so a long stream stays in a fixed region.
    xi = step * r.normal(size=(n, d))
    X = np.empty((n, d))
    x = np.zeros(d)
    for t in range(n):
        x = 0.995 * x + xi[t]
        X[t] = x
    B = r.normal(size=(p, d))
    Y = np.sin(X @ B.T) + 0.5 * X[:, :p] if p <= d else np.sin(X @ B.T)
    return X, Y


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
    return make_stream


@pytest.fixture(scope="session")
def oracle():
    return exact_from_state


