"""Shared small scenes for the sim tests (session-scoped: each is compiled once)."""

import pytest

from fogpr_jax import sim

# Coarse grids and short control steps keep CI cheap; materials stay the scene defaults.
SMALL = {
    "rolled_towel": dict(count=(7, 3)),
    "plastic_sheet": dict(count=(5, 4)),
    "peg_in_hole_unstretchable": dict(count=(5, 5)),
    "peg_in_hole_stretchable": dict(count=(5, 5)),
    "towel_folding": dict(count=(5, 5)),
}
FAST = dict(substeps=5, goal_steps=3, goal_settle=1, settle_time=0.2, max_step=0.005)


def small_overrides(name: str) -> dict:
    return {**SMALL[name], **FAST}


@pytest.fixture(scope="session")
def small_c_envs():
    """name -> small C-backend Env for every registered physical scene."""
    return {n: sim.load(n, backend="c", **small_overrides(n)) for n in sim.SCENE_NAMES}


@pytest.fixture(scope="session")
def small():
    """Function name -> the small-scene overrides used throughout the sim tests."""
    return small_overrides
