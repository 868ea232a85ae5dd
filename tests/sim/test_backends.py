"""Tests for fogpr_jax/sim/backends.py: MJX-Warp against MuJoCo C on the same scene (marked warp)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import sim
from fogpr_jax.sim import backends

pytest.importorskip("warp")
pytestmark = [pytest.mark.warp, pytest.mark.slow]  # MJX-Warp compiles on the CPU

# float32 MJX-Warp vs float64 C, 10-12 control steps (50-60 physics steps): measured 3e-8 m for
# the hanging fabric and 1.2e-8 m for the towel dragged over the table (flex-plane contacts);
# 1e-5 m leaves room for other CPUs and solver iteration counts.
TOL = 1e-5
NAME = "peg_in_hole_stretchable"


@pytest.fixture(scope="module")
def warp_envs(small):
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = sim.load(name, backend="warp", max_worlds=4, **small(name))
        return cache[name]

    return get


@pytest.fixture(scope="module")
def pair(small_c_envs, warp_envs):
    return warp_envs(NAME), small_c_envs[NAME]


def test_state_layout_matches_mujocos_state_vector(small_c_envs):
    env = small_c_envs[NAME]
    L = backends.state_layout(env.model)
    assert (L.time, L.qpos, L.qvel) == (0, 1, 1 + env.model.nq)
    assert L.size == 1 + env.model.nq + env.model.nv + env.model.na


@pytest.mark.parametrize("name", [NAME, "towel_folding"], ids=["hanging_fabric", "towel_on_table"])
def test_warp_and_c_backends_agree_on_the_same_scene_and_actions(small_c_envs, warp_envs, name):
    ew, ec = warp_envs(name), small_c_envs[name]
    if name == "towel_folding":  # lift and drag the near edge: contacts with the table change
        dps = jnp.tile(jnp.array([[0.0035, 0.0, 0.0035]]), (12, 2, 1))
    else:
        dps = jnp.asarray(np.random.default_rng(0).uniform(-1, 1, (10, 2, 3)) * ew.max_step)

    def run(env):
        p = env.default_params()
        f = jax.jit(lambda s, a: jax.lax.scan(lambda s, x: (env.step(s, p, x), env.points(s)), s, a))
        return f(env.initial_state(), dps)

    (sw, pw), (sc, pc) = run(ew), run(ec)
    assert not bool(sw.failed) and not bool(sc.failed)
    moved = float(jnp.max(jnp.abs(pc[-1] - pc[0])))
    assert moved > 5e-3  # the comparison is not trivially between two resting cloths
    np.testing.assert_allclose(np.asarray(ew.points(sw)), np.asarray(ec.points(sc)), atol=TOL, rtol=0)


def test_warp_vmapped_reset_gives_the_c_goals(pair):
    ew, ec = pair
    keys = jax.random.split(jax.random.key(0), 2)
    pb = jax.tree.map(lambda x: jnp.stack([x, x]), ew.default_params())
    gw = jax.jit(jax.vmap(ew.reset))(keys, pb).goal_points
    gc = jax.jit(jax.vmap(ec.reset))(keys, pb).goal_points
    assert float(jnp.max(jnp.abs(gw[0] - gw[1]))) > 1e-4  # seeds differ (short test motion)
    np.testing.assert_allclose(np.asarray(gw), np.asarray(gc), atol=TOL, rtol=0)


def test_warp_refuses_per_world_material_scales(pair):
    ew, _ = pair
    p = ew.default_params()._replace(young_scale=jnp.asarray(2.0))
    with pytest.raises(Exception, match="cannot vary"):
        jax.block_until_ready(jax.jit(ew.reset)(jax.random.key(0), p))
    with pytest.raises(NotImplementedError, match="backend='c'"):
        ew.model_batch(p)
