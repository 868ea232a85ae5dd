"""The scene contract: what the rollout engine asks of a scene, and the observation it returns.

Both kinds of scene satisfy :class:`Scene`: the MuJoCo flex scenes (:class:`fogpr_jax.sim.env.Env`)
and the kinematic rope (:class:`fogpr_jax.sim.synthetic.SyntheticEnv`), so
:func:`fogpr_jax.rollout.make_rollout` treats them alike. The static facts fix shapes (closed
over, never traced); the functions are pure and traceable, and take the numbers as a params
pytree (``default_params()``) so a sweep vmaps over it.

Optional members the rollout uses where present: ``feature_unit`` (how much the feature moves
per metre of gripper motion relative to a metric feature; 1 if absent), ``feature_weights`` (one
weight per feature dimension of the controller's normalisation; all 1 if absent or empty) and
``goal_actions(key, params)`` (the scripted goal motion, the start-of-episode demonstration;
none if absent).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, NamedTuple, Protocol, runtime_checkable

if TYPE_CHECKING:
    from collections.abc import Mapping

    import jax

__all__ = ["SENSORS", "Obs", "Scene", "SceneState"]

# What Scene.observe reports: the true points, Gaussian noise and dropout, or a depth camera
# (fogpr_jax.sim.camera); "noisy" is the default of every scene.
SENSORS = ("exact", "noisy", "camera")


class Obs(NamedTuple):
    """An observation of the object's points through a sensor (lost points are masked, not NaN).

    Attributes:
      points: (n_points, 3) observed positions [m].
      mask: (n_points,) bool, False where the sensor lost the point.
      feedback: (n_feedback, 3) the feedback points, ``points[feedback_idx]``.
      feedback_mask: (n_feedback,) ``mask[feedback_idx]``.
    """

    points: jax.Array
    mask: jax.Array
    feedback: jax.Array
    feedback_mask: jax.Array


@runtime_checkable
class SceneState(Protocol):
    """What the rollout reads of a scene's state (each scene adds its own fields)."""

    goal_points: jax.Array  # (n_feedback, 3) the reachable goal of the feedback points
    t: jax.Array            # () int32 control steps taken
    failed: jax.Array       # () bool: the world went non-finite and is frozen


@runtime_checkable
class Scene(Protocol):
    """A scene, as :func:`fogpr_jax.rollout.make_rollout` uses it.

    Attributes:
      name: its name in :data:`fogpr_jax.sim.registry.SCENES`.
      n_grippers, n_points: grippers (each moves by a (3,) ``dp`` per step); object points.
      feedback_idx: indices of the feedback points among the object's points.
      feature, feature_kwargs: the feature spec name and its ``make_spec`` keyword arguments
        (indices into the feedback set).
      success_tol: the default success tolerance on the feature error (feature units).
      max_step: largest gripper displacement per control step [m].
      control_dt: the control period [s].
      sensor: what :meth:`observe` reports by default, one of :data:`SENSORS`.
    """

    name: str
    n_grippers: int
    n_points: int
    feedback_idx: tuple
    feature: str
    feature_kwargs: Mapping[str, Any]
    success_tol: float
    max_step: float
    control_dt: float
    sensor: str

    def default_params(self) -> Any:
        """The scene's numbers (a pytree of scalars)."""

    def reset(self, key: jax.Array, params: Any) -> SceneState:
        """The start state, with a random reachable goal (``state.goal_points``)."""

    def step(self, state: SceneState, params: Any, dp: jax.Array) -> SceneState:
        """Move the grippers by ``dp`` (n_grippers, 3) [m], at most ``max_step`` each."""

    def observe(self, state: SceneState, params: Any, key: jax.Array, lost: jax.Array | None = None,
                sensor: str | None = None, camera: Any = None) -> Obs:
        """The points through a sensor; ``lost`` (n_points,) replaces the dropout draw."""

    def true_feedback(self, state: SceneState, params: Any) -> jax.Array:
        """(n_feedback, 3) noise-free feedback points (for the success metrics)."""
