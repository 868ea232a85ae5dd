"""Simulation layer: the paper's five deformable scenes (MuJoCo flex) and a batched env.

Knows nothing of gp/ or features/. Public entry point: :func:`load`. The names load on first
use (as in ``fogpr_jax``): ``fogpr_jax.sim.registry``, the table of scene names and defaults,
imports without MuJoCo or JAX, so the config layer and the CLI's parser can read it before
``MUJOCO_GL`` is set.
"""

import importlib

_SUBMODULES = ("backends", "camera", "env", "ik", "registry", "render", "robot", "scenes",
               "sensing", "synthetic", "yumi")
_NAMES = {
    "Env": "env", "EnvParams": "env", "EnvState": "env", "Obs": "env", "load": "env",
    "make": "env", "sample_params": "env",
    "register": "registry", "registered": "registry",
    "SCENE_NAMES": "scenes", "SceneConfig": "scenes", "default_config": "scenes",
}

__all__ = [
    "Env", "EnvParams", "EnvState", "Obs", "load", "make", "register", "registered", "sample_params",
    "SCENE_NAMES", "SceneConfig", "default_config", "backends", "scenes", "ik", "yumi",
    "synthetic", "sensing", "registry",
]


def __getattr__(name):
    if name in _NAMES:
        return getattr(importlib.import_module(f"fogpr_jax.sim.{_NAMES[name]}"), name)
    if name in _SUBMODULES:
        return importlib.import_module(f"fogpr_jax.sim.{name}")
    raise AttributeError(f"module 'fogpr_jax.sim' has no attribute {name!r}")
