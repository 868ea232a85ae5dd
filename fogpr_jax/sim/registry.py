"""The scenes by name: each one's feature spec, success tolerance and error unit (one table).

This module imports nothing but the standard library, so the config layer reads the task names
from it (``task:`` choices, ``fogpr render --scene``) without importing MuJoCo or JAX, and
every other layer reads a scene's defaults from the same table, :data:`SCENES`.

The feature spec is a name of :func:`fogpr_jax.features.make_spec` (this layer knows only the
name). The tolerance is the default success threshold on ``||x - x_goal||`` (the config's
``metrics.tol`` overrides it); built scenes carry both as ``env.feature`` and
``env.success_tol``.

New scenes: ``register("my_scene", factory, feature="two_points")``; ``factory(**overrides)``
returns a scene (what ``fogpr_jax.rollout.make_rollout`` uses: ``reset``, ``step``,
``observe``, ...).
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Callable
from typing import Any, NamedTuple

__all__ = ["FLAP_TOL", "HISTOGRAM_TOL", "METRIC_TOL", "SCENES", "SceneEntry", "entry", "factory",
           "mujoco_scenes", "register", "registered"]

# Success tolerances: the feature error of ~5 mm of gripper error on every scene
# (benchmarks/calibrate_tolerance.py: each gripper stopping 5 mm short of the scripted goal
# motion, median over seeds 0-15). Metric features (centroids, distances, point positions):
# 5 mm (that offset gives 4-7 mm of them); the towel's three flap points: 9 mm (that offset
# gives 9.2 mm, p25-p75 8.2-11.3, of a start-to-goal distance of ~140 mm: the points move with
# the held edge, the middle one also sags with the grippers' distance); the paper's 135-bin
# histogram, which the towel can use instead (``feature="extended_fpfh"``): 0.065 (p25-p75
# 0.053-0.097, of ~1.5).
METRIC_TOL = 5e-3
FLAP_TOL = 9e-3
HISTOGRAM_TOL = 6.5e-2


class SceneEntry(NamedTuple):
    """What the table knows of one scene.

    Attributes:
      feature: the name of its feature spec (``fogpr_jax.features.make_spec``).
      tol: default success tolerance on the feature error (feature units).
      error_unit: what the feature error measures, for reports.
      factory: ``None`` for a MuJoCo flex scene (``fogpr_jax.sim.scenes.default_config(name)``,
        built by ``fogpr_jax.sim.make``), else ``factory(**overrides)`` or its
        ``"module:function"`` (imported on first use).
    """

    feature: str
    tol: float = METRIC_TOL
    error_unit: str = "the scene's feature units"
    factory: Callable[..., Any] | str | None = None


SCENES: dict[str, SceneEntry] = {
    "synthetic": SceneEntry("two_points", METRIC_TOL, "m (positions of two rope points)",
                            "fogpr_jax.sim.synthetic:make_synthetic"),
    "rolled_towel": SceneEntry("centroid_pair_distance", METRIC_TOL,
                               "m (centroid and end-to-end distance)"),
    "plastic_sheet": SceneEntry("centroid_surface_variation", METRIC_TOL,
                                "mixed: m (centroid) and unitless (surface variation, 0..1/3)"),
    "peg_in_hole_stretchable": SceneEntry("two_points", METRIC_TOL, "m (positions of two points)"),
    "peg_in_hole_unstretchable": SceneEntry("two_points", METRIC_TOL,
                                            "m (positions of two points)"),
    "towel_folding": SceneEntry("point_positions", FLAP_TOL,
                                "m (positions of three points of the fold's flap)"),
}


def register(name: str, factory: Callable[..., Any] | str, *, feature: str = "",
             tol: float = METRIC_TOL, error_unit: str = "the scene's feature units") -> None:
    """Add (or replace) a scene: ``fogpr_jax.sim.load(name)`` and ``task: name`` accept it.

    Args:
      name: the scene's name (the config's ``task``).
      factory: ``factory(**overrides)`` returning a scene, or its ``"module:function"``.
      feature: its feature spec name (informational: the built scene reports ``env.feature``).
      tol: its default success tolerance (feature units).
      error_unit: what its feature error measures, for reports.
    """
    if not callable(factory) and not (isinstance(factory, str) and ":" in factory):
        raise TypeError(f"factory must be a callable or 'module:function', got {factory!r}")
    SCENES[name] = SceneEntry(feature, float(tol), error_unit, factory)


def registered() -> tuple[str, ...]:
    """Names accepted by ``fogpr_jax.sim.load`` (and by the config's ``task``)."""
    return tuple(SCENES)


def mujoco_scenes() -> tuple[str, ...]:
    """The registered MuJoCo flex scenes (the ones ``fogpr render`` can draw)."""
    return tuple(n for n, e in SCENES.items() if e.factory is None)


def entry(name: str) -> SceneEntry:
    """The table's entry of scene ``name``.

    Raises:
      KeyError naming the registered scenes (and the closest one).
    """
    if name not in SCENES:
        close = difflib.get_close_matches(str(name), list(SCENES), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise KeyError(f"unknown scene {name!r}; registered: {list(SCENES)}{hint}")
    return SCENES[name]


def factory(name: str) -> Callable[..., Any] | None:
    """The scene's factory, imported if given as ``"module:function"`` (None: a MuJoCo scene)."""
    f = entry(name).factory
    if isinstance(f, str):
        mod, _, attr = f.partition(":")
        f = getattr(importlib.import_module(mod), attr)
    return f
