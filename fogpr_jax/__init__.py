"""fogpr_jax: visual-servo control of deformable objects with Fast Online GP Regression.

Hu, Sun & Pan, "3D Deformable Object Manipulation using Fast Online Gaussian Process
Regression", RA-L 2018. This module only re-exports public names.
"""

from fogpr_jax._runtime import enable_x64, setup

__version__ = "0.1.0"

__all__ = ["enable_x64", "setup", "__version__"]
