"""Value checks on numeric keys: ``register_constraint("model.sigma_rbf", positive)``.

A check is ``f(value, structural_values) -> error text or None``; :func:`fogpr_jax.config.resolve`
runs every check on every value (pinned or on an axis) of every structural combo.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

__all__ = [
    "CONSTRAINTS",
    "Constraint",
    "at_most_key",
    "nonnegative",
    "positive",
    "probability",
    "register_constraint",
]


Constraint = Callable[[float, Mapping[str, Any]], "str | None"]
CONSTRAINTS: dict[str, list[Constraint]] = {}


def register_constraint(key: str, check: Constraint) -> None:
    """Add a check on a numeric key (``register_constraint("model.sigma_rbf", positive)``)."""
    CONSTRAINTS.setdefault(key, []).append(check)


def positive(v, _s=None):
    return None if v > 0 else f"must be > 0, got {v}"


def nonnegative(v, _s=None):
    return None if v >= 0 else f"must be >= 0, got {v}"


def probability(v, _s=None):
    return None if 0 <= v <= 1 else f"must be in [0, 1], got {v}"


def at_most_key(other: str) -> Constraint:
    """``value <= structural[other]`` (e.g. capacity M <= max_capacity M_max)."""

    def check(v, s):
        lim = s.get(other)
        if lim is not None and v > lim:
            return f"must be <= {other} = {lim}, got {v}; raise {other} or lower this value"
        return None

    return check


for _k in ("model.sigma_rbf", "model.sigma_n", "model.forward_eps", "controller.eta",
           "controller.max_speed", "controller.state_scale", "controller.local_damping"):
    register_constraint(_k, positive)
for _k in ("controller.explore_scale", "controller.warmup_steps", "controller.warmup_scale",
           "controller.max_query", "controller.min_learn_step", "controller.demo_steps",
           "controller.demo_scale", "controller.stall_explore", "controller.stall_fade",
           "controller.local_rate",
           "env.noise_std", "env.dropout_burst", "model.mean_lr", "model.mean_damping",
           "model.linear_lr", "model.linear_eps", "tracker.max_age"):
    register_constraint(_k, nonnegative)
register_constraint("env.dropout_prob", probability)
for _k in ("controller.gain_adapt", "controller.min_seen", "controller.demo_goal",
           "tracker.lost_command"):
    register_constraint(_k, probability)
register_constraint("controller.max_boost", lambda v, _s: None if v >= 1 else
                    f"must be >= 1 (the adaptive gain only raises eta), got {v}")
for _k in ("model.hyper_every", "model.hyper_steps", "model.hyper_lr"):
    register_constraint(_k, nonnegative)
for _k in ("model.sigma_rbf_min", "model.sigma_rbf_max", "model.sigma_n_min", "model.sigma_n_max"):
    register_constraint(_k, positive)
for _k in ("tracker.meas_std", "tracker.accel_std", "tracker.init_vel_std"):
    register_constraint(_k, positive)
register_constraint("model.learn_until", lambda v, _s: None if v >= -1 else
                    f"must be >= -1 (-1: never stop learning), got {v}")
register_constraint("model.capacity", positive)
register_constraint("model.capacity", at_most_key("model.max_capacity"))
