"""Simulation layer: the paper's five deformable scenes (MuJoCo flex) and a batched env.

Knows nothing of gp/ or features/. Public entry point: :func:`load`.
"""

from fogpr_jax.sim import backends, ik, scenes, sensing, synthetic, yumi
from fogpr_jax.sim.env import (
    Env, EnvParams, EnvState, Obs, load, make, register, registered, sample_params,
)
from fogpr_jax.sim.scenes import SCENE_NAMES, SceneConfig, default_config

__all__ = [
    "Env", "EnvParams", "EnvState", "Obs", "load", "make", "register", "registered", "sample_params",
    "SCENE_NAMES", "SceneConfig", "default_config", "backends", "scenes", "ik", "yumi",
    "synthetic", "sensing",
]
