"""Simulation layer: the paper's five deformable scenes (MuJoCo flex) and a batched env.

Knows nothing of gp/ or features/. Public entry point: :func:`load`.
"""

from fogpr_jax.sim import backends, scenes
from fogpr_jax.sim.env import (
    Env, EnvParams, EnvState, Obs, load, make, register, registered, sample_params,
)
from fogpr_jax.sim.scenes import SCENE_NAMES, SceneConfig, default_config

__all__ = [
    "Env", "EnvParams", "EnvState", "Obs", "load", "make", "register", "registered", "sample_params",
    "SCENE_NAMES", "SceneConfig", "default_config", "backends", "scenes",
]

# The YuMi model and its IK are written by the robot engineer; re-export them once present.
try:  # pragma: no cover - depends on the other module's progress
    from fogpr_jax.sim import ik, yumi  # noqa: F401

    __all__ += ["ik", "yumi"]
except ImportError:
    pass
