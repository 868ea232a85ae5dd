"""fogpr_jax: visual-servo control of deformable objects with Fast Online GP Regression.

Hu, Sun & Pan, "3D Deformable Object Manipulation using Fast Online Gaussian Process
Regression", RA-L 2018. This module only re-exports public names; the layers load on first use
(``fogpr_jax.gp``, ``fogpr_jax.sim``, ...), so ``import fogpr_jax`` stays cheap and never
touches JAX's global settings (entry points call :func:`setup`).
"""

import importlib

from fogpr_jax._runtime import enable_x64, setup

__version__ = "0.1.0"

_SUBMODULES = ("gp", "features", "sim", "control", "rollout", "experiment", "config", "task",
               "sweep", "results", "report", "cost", "cli")

__all__ = ["enable_x64", "setup", "__version__", *_SUBMODULES]


def __getattr__(name):
    if name in _SUBMODULES:
        return importlib.import_module(f"fogpr_jax.{name}")
    raise AttributeError(f"module 'fogpr_jax' has no attribute {name!r}")
