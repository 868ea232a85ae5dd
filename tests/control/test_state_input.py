"""The controller's state input: the model learns (feature change, state) -> command."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import gp, rollout
from fogpr_jax.control import ControlParams, ServoParams, servo
from fogpr_jax.sim.synthetic import make_synthetic

DX, DY = 4, 6


def test_pairs_and_queries_carry_the_midpoint_state_from_the_first_frame(rng):
    """Two steps against the model's own algebra, with the mirror: the learned inputs are
    (dx, (x_mid - x0)/(dx_scale c)) and (-dx, same state), x0 the first valid features; the
    query's state is the middle of the move it asks for."""
    model = gp.fogpr(max_capacity=20, dim_x=2 * DX, dim_y=DY)
    ctrl = servo(model, 2, sample=False, mirror=True, state_input=True)
    assert ctrl.dim_x == DX
    s_x, s_p, c, eta = 0.01, 0.02, 7.0, 0.3
    p = ServoParams(gp.GPParams(capacity=20),
                    ControlParams(eta=eta, dx_scale=s_x, dp_scale=s_p, max_speed=10.0, state_scale=c))
    x0, x1, xg = (rng.normal(size=DX) * 0.01 for _ in range(3))
    s = ctrl.init(p)
    s, dp0 = ctrl.step(s, p, x0, xg, jax.random.PRNGKey(0))
    s, dp1 = ctrl.step(s, p, x1, xg, jax.random.PRNGKey(1))

    def z(dz, x_mid):
        return np.concatenate([dz, (x_mid - x0) / (s_x * c)])

    m = model.init(p.gp)
    q0 = eta * (xg - x0) / s_x
    mean0, _ = model.predict(m, p.gp, z(q0, x0 + 0.5 * s_x * q0))
    np.testing.assert_allclose(dp0, s_p * mean0, rtol=1e-12, atol=1e-15)
    mid = 0.5 * (x0 + x1)
    m = model.update(m, p.gp, z((x1 - x0) / s_x, mid), dp0 / s_p)
    m = model.update(m, p.gp, z(-(x1 - x0) / s_x, mid), -dp0 / s_p)
    q1 = eta * (xg - x1) / s_x
    mean1, var1 = model.predict(m, p.gp, z(q1, x1 + 0.5 * s_x * q1))
    np.testing.assert_allclose(dp1, s_p * mean1, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(s.var, var1, rtol=1e-10)
    assert int(s.model.count) == 2


def test_the_state_decides_which_of_two_learned_maps_commands(rng):
    """Same feature change, opposite responses at two states 20 units apart: with the state
    input each state gets its own map back (a plain H(dx) would average the two to ~0)."""
    model = gp.fogpr(max_capacity=40, dim_x=2 * DX, dim_y=DY)
    s_x, s_p, c = 0.01, 0.01, 1.0
    cp = ControlParams(eta=1.0, dx_scale=s_x, dp_scale=s_p, max_speed=10.0, state_scale=c)
    p = ServoParams(gp.GPParams(capacity=40, sigma_n=1e-2, sigma_rbf=3.0), cp)
    J = rng.normal(size=(DY, DX))
    x0 = np.zeros(DX)  # the origin of the states (the first valid frame's features)
    ctrl = servo(model, 2, sample=False, state_input=True)
    m = model.init(p.gp)
    for sign, centre in ((1.0, -0.1), (-1.0, 0.1)):  # states 20 dx_scale units either side
        for _ in range(16):
            dx = rng.normal(size=DX)
            x_mid = centre + 0.002 * rng.normal(size=DX)
            m = model.update(m, p.gp, np.concatenate([dx, (x_mid - x0) / (s_x * c)]), sign * J @ dx)
    state = ctrl.init(p)._replace(model=m, x_ref=jnp.asarray(x0), has_prev=jnp.asarray(True))
    for sign, centre in ((1.0, -0.1), (-1.0, 0.1)):
        x = np.full(DX, centre)
        goal = x + 0.5 * s_x * rng.normal(size=DX)   # a small move asked for at this state
        q = (goal - x) / s_x
        _, dp = ctrl.step(state, p, x, goal, jax.random.PRNGKey(0))
        np.testing.assert_allclose(dp / s_p, sign * J @ q, atol=0.2 * np.linalg.norm(J @ q))


def test_the_rollout_doubles_the_models_input_and_names_the_size(rng):
    env = make_synthetic()
    model = gp.make("fogpr", dim_x=12, dim_y=6, max_capacity=30)
    ro = rollout.make_rollout(env, model, n_steps=20, tol=5e-3, stride=20, mirror=True, state_input=True)
    p = ro.default_params()
    p = p._replace(gp=p.gp._replace(capacity=30))
    m, _ = jax.jit(ro.run)(p, jax.random.PRNGKey(0))
    assert np.isfinite(float(m.final_error)) and float(m.final_error) < float(m.initial_error)
    with pytest.raises(ValueError, match=r"dim_x=12 \(the feature change beside the state"):
        rollout.make_rollout(env, gp.make("fogpr", dim_x=6, dim_y=6, max_capacity=30), n_steps=20,
                             tol=5e-3, state_input=True)
    with pytest.raises(ValueError, match="odd dim_x=7"):
        servo(gp.make("fogpr", dim_x=7, dim_y=6, max_capacity=30), 2, state_input=True)


def test_configs_with_the_state_input_keep_the_mean_on_the_feature_change(rng):
    from fogpr_jax import experiment

    for kind in ("fogpr", "offline_gpr", "standard_gpr"):
        model = experiment.build_model({"model": {"kind": kind, "max_capacity": 10},
                                        "controller": {"state_input": True}}, 12, 6)
        p = gp.GPParams(capacity=10, mean_lr=0.5)
        s = model.init(p)
        for _ in range(3):
            s = model.update(s, p, rng.normal(size=12), rng.normal(size=6))
        W = np.asarray(s.W)
        assert np.all(W[:, 6:] == 0) and np.any(W[:, :6] != 0), kind
