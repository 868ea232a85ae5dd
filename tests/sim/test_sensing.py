"""Bursty dropout: the visibility chain has the configured lost fraction and burst length."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax.sim import sensing

T, N = 4000, 64


def _chain(p, burst, seed=0):
    k0, k = jax.random.split(jax.random.PRNGKey(seed))
    lost0 = sensing.dropout_init(k0, N, p, burst)

    def f(lost, kt):
        new = sensing.dropout_step(lost, kt, p, burst)
        return new, new

    _, traj = jax.jit(lambda l, ks: jax.lax.scan(f, l, ks))(lost0, jax.random.split(k, T))
    return np.asarray(traj)  # (T, N)


def _bursts(traj):
    lengths = []
    for col in traj.T:
        run = 0
        for v in col:
            if v:
                run += 1
            elif run:
                lengths.append(run)
                run = 0
    return np.array(lengths)


@pytest.mark.parametrize("p,burst", [(0.1, 5.0), (0.3, 8.0)])
@pytest.mark.slow
def test_bursty_dropout_has_the_configured_lost_fraction_and_mean_burst_length(p, burst):
    traj = _chain(p, burst)
    frac = traj.mean()
    # bursts make frames correlated: the effective sample count is ~N*T/burst
    sd = np.sqrt(p * (1 - p) * 2 * burst / (N * T))
    assert abs(frac - p) < 4 * sd
    lengths = _bursts(traj)
    # geometric(1/L): std of the mean = sqrt(L(L-1)/n)
    assert abs(lengths.mean() - burst) < 4 * np.sqrt(burst * (burst - 1) / len(lengths))


def test_burst_length_one_or_less_is_independent_dropout():
    traj = _chain(0.2, 1.0)
    assert abs(traj.mean() - 0.2) < 4 * np.sqrt(0.2 * 0.8 / traj.size)
    # lag-1 autocorrelation of the lost indicator ~ 0 (bursty: ~ 1 - 1/L)
    a = traj[:-1].astype(float) - 0.2
    b = traj[1:].astype(float) - 0.2
    rho = (a * b).mean() / (0.2 * 0.8)
    assert abs(rho) < 4 / np.sqrt(traj.size)
    rho_b = _chain(0.2, 6.0)
    a, b = rho_b[:-1] - rho_b.mean(), rho_b[1:] - rho_b.mean()
    assert (a * b).mean() / rho_b.var() > 0.7  # 1 - 1/6 - p/(L(1-p)) ≈ 0.79


@pytest.mark.slow
def test_the_chain_is_pure_and_vmaps_over_worlds():
    keys = jax.random.split(jax.random.PRNGKey(1), 3)
    lost = jnp.zeros((3, N), bool)
    v = jax.vmap(lambda l, k: sensing.dropout_step(l, k, 0.1, 5.0))(lost, keys)
    for i in range(3):
        np.testing.assert_array_equal(v[i], sensing.dropout_step(lost[i], keys[i], 0.1, 5.0))
    # p = 0 never loses a point
    assert not bool(sensing.dropout_step(jnp.zeros(N, bool), keys[0], 0.0, 5.0).any())
