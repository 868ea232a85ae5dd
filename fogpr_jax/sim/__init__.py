"""Simulation layer: the paper's five deformable scenes (MuJoCo flex) and a batched env.

Every scene satisfies one contract, :class:`Scene` (``fogpr_jax.sim.contract``), and is listed
by name in one table, ``fogpr_jax.sim.registry``.

Knows nothing of gp/ or features/. Public entry point: :func:`load`. The names load on first
use (as in ``fogpr_jax``): ``fogpr_jax.sim.registry``, the table of scene names and defaults,
imports without MuJoCo or JAX, so the config layer and the CLI's parser can read it before
``MUJOCO_GL`` is set.
"""

import importlib

_SUBMODULES = ("backends", "camera", "contract", "env", "ik", "registry", "render", "robot",
               "scenes", "sensing", "synthetic", "yumi")
_NAMES = {
    "Obs": "contract", "Scene": "contract", "SceneState": "contract", "SENSORS": "contract",
    "Env": "env", "EnvParams": "env", "EnvState": "env", "load": "env", "make": "env",
    "sample_params": "env",
    "register": "registry", "registered": "registry",
    "SCENE_NAMES": "scenes", "SceneConfig": "scenes", "default_config": "scenes",
}

__all__ = [
    "Obs", "Scene", "SceneState", "SENSORS",
    "Env", "EnvParams", "EnvState", "load", "make", "register", "registered", "sample_params",
    "SCENE_NAMES", "SceneConfig", "default_config", "backends", "scenes", "ik", "yumi",
    "synthetic", "sensing", "registry", "contract",
]


def __getattr__(name):
    if name in _NAMES:
        return getattr(importlib.import_module(f"fogpr_jax.sim.{_NAMES[name]}"), name)
    if name in _SUBMODULES:
        return importlib.import_module(f"fogpr_jax.sim.{name}")
    raise AttributeError(f"module 'fogpr_jax.sim' has no attribute {name!r}")
