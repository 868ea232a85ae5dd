"""The local map: a fast forward fit of the last steps' responses, acted on where the learned
model's commands stall."""

from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax.control import ControlParams, ServoParams, servo
from fogpr_jax.control.servo import _spd_solve

DX = 6
DXS, DPS = 0.005, 0.01
GOAL = jnp.asarray([0.05, 0.0, -0.02, 0.01, 0.03, 0.0])


@pytest.mark.parametrize("n", [1, 2, 6, 9])
def test_the_unrolled_cholesky_solve_matches_lapack(n):
    rng = np.random.default_rng(n)
    f = rng.normal(size=(n, n + 3))
    a = f @ f.T + 0.1 * np.eye(n)
    b = rng.normal(size=n)
    np.testing.assert_allclose(np.asarray(_spd_solve(jnp.asarray(a), jnp.asarray(b))),
                               np.linalg.solve(a, b), rtol=1e-10, atol=1e-12)


def _frozen(g: float, jac):
    """A confident frozen model predicting g times the exact inverse of the plant x += jac dp."""
    inv = g * np.linalg.inv(np.asarray(jac)) * DXS / DPS  # model units
    return SimpleNamespace(
        dim_x=DX, dim_y=DX, dtype=jnp.float64,
        init=lambda p: jnp.zeros(()),
        update=lambda s, p, dx, dp: s,
        predict=lambda s, p, q: (jnp.asarray(inv) @ q, jnp.full((), 0.01, q.dtype)),
    )


def _run(g, steps=200, jac=None, noise=0.0, **ctrl):
    jac = np.diag([2.0, 1.5, 1.0, 2.5, 0.8, 1.2]) if jac is None else jac
    c = servo(_frozen(g, jac), 2, sample=True)
    p = ServoParams(gp=None, ctrl=ControlParams(eta=0.3, dx_scale=DXS, dp_scale=DPS, max_speed=0.01,
                                                gain_adapt=0.1, explore_scale=5e-4,
                                                stall_explore=3e-3, **ctrl))
    J = jnp.asarray(jac)

    def body(carry, key):
        s, x = carry
        k_obs, k_step = jax.random.split(key)
        obs = x + noise * jax.random.normal(k_obs, x.shape)
        s2, dp = c.step(s, p, obs, GOAL, k_step)
        return (s2, x + J @ dp), (jnp.linalg.norm(x + J @ dp - GOAL), dp, obs, s.F_loc, s.dp_loc)

    (s, x), out = jax.lax.scan(body, (c.init(p), jnp.zeros(DX)), jax.random.split(jax.random.key(5), steps))
    return s, [np.asarray(o) for o in out]


@pytest.mark.parametrize("g", [0.02, -0.1])
def test_a_stall_of_a_wrong_model_is_broken_by_the_local_map(g):
    # A confident model that asks for next to nothing (g = 0.02) or the opposite (g = -0.1):
    # the stall exploration alone random-walks without closing the 6 cm error (it ends 8-10 cm
    # away, or diverges); with the local map its responses are acted on and the loop converges.
    s0, (err0, *_) = _run(g)
    s1, (err1, *_) = _run(g, local_rate=0.1)
    assert int(s0.n_local) == 0 and int(s0.n_stall_explore) > 100
    assert np.min(err0[-20:]) > 0.02
    assert np.max(err1[-20:]) < 2e-3
    assert int(s1.n_local) > 0


def test_an_exact_model_is_left_alone():
    # progress ratio 1: no stall, the blend's weight is 0 and the commands are those without it
    s0, (_, dp0, *_) = _run(1.0, steps=60)
    s1, (_, dp1, *_) = _run(1.0, steps=60, local_rate=0.1)
    assert int(s1.n_local) == 0
    np.testing.assert_array_equal(dp1, dp0)


def test_the_local_map_is_the_nlms_recurrence_of_the_steps_responses():
    # F <- F + rate u e^T / (0.01 + u^T u), u = the commands since the last valid frame
    # (/dp_scale), e = the features' change since that frame (/dx_scale) - F^T u; recomputed in
    # numpy from the run's own observations and commands.
    rng = np.random.default_rng(0)
    jac = np.diag([2.0, 1.5, 1.0, 2.5, 0.8, 1.2]) + 0.2 * rng.normal(size=(DX, DX))
    s, (_, dp, obs, F_seen, u_seen) = _run(0.02, steps=80, jac=jac, noise=1e-4, local_rate=0.3)
    F = np.zeros((DX, DX))
    for t in range(1, 80):
        np.testing.assert_allclose(F_seen[t], F, rtol=1e-9, atol=1e-12)
        u = dp[t - 1] / DPS
        np.testing.assert_allclose(u_seen[t], u * DPS, rtol=1e-12, atol=1e-15)
        e = (obs[t] - obs[t - 1]) / DXS - F.T @ u
        F = F + 0.3 * np.outer(u, e) / (1e-2 + u @ u)
    # and on this noisy plant it has found the direction of the object's response (each
    # feature moves with its own gripper coordinate; the fit is attenuated along the directions
    # the loop's commands seldom excite, so only the signs are claimed)
    assert np.all(np.diag(F) > 0.1 * DPS / DXS)
