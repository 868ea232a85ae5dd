"""The schema registry: top-level keys, one :class:`Section` per layer, their structural fields.

Extending it is one line per section: ``register_section(Section("model", "gp", {...}))``.
Choices given as ``"module:NAME"`` are read from the layer's own registry (the keys of a dict)
when a config is resolved; the task names are the scenes of :mod:`fogpr_jax.sim.registry`
(``fogpr_jax.sim.register`` adds one), read without importing MuJoCo.
"""

from __future__ import annotations

import difflib
import importlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from fogpr_jax.config.errors import ConfigError
from fogpr_jax.sim import registry as _scenes

__all__ = [
    "SECTIONS",
    "TASKS",
    "TOP_LEVEL",
    "Field",
    "Section",
    "choices_of",
    "known_keys",
    "params_class_fields",
    "register_section",
    "structural_field",
    "unknown_key",
]


@dataclass(frozen=True)
class Field:
    """A structural key: its type, default and allowed values.

    Args:
      type: ``int``, ``float``, ``str``, ``bool`` or ``dict`` (a free mapping passed as is).
      default: value when the config omits the key (``None``: optional).
      choices: allowed values, or ``"module:NAME"`` of a registry (dict keys / tuple) read
        lazily from the layer that defines them; ``None`` allows any.
      lo, hi: inclusive bounds for ``int``/``float`` fields.
      doc: one line shown in errors.
      axis: whether the key may be a sweep axis (looped).
    """

    type: type
    default: Any = None
    choices: tuple | str | None = None
    lo: float | None = None
    hi: float | None = None
    doc: str = ""
    axis: bool = True


@dataclass(frozen=True)
class Section:
    """A config section: its structural keys and where its numeric keys live in the params.

    Args:
      name: the section's config name (``"model"``).
      params_field: dotted path of the section's sub-pytree in ``Task.default_params``
        (``"gp"``: ``model.sigma_rbf -> params.gp.sigma_rbf``).
      structural: ``{key: Field}``; every other key of the section is numeric.
      params_class: optional ``"module:Class"`` of the NamedTuple holding the numeric fields;
        when importable, numeric keys are checked before any task is built.
    """

    name: str
    params_field: str
    structural: Mapping[str, Field] = field(default_factory=dict)
    params_class: str | None = None


# The task names: a live view of the scene table (fogpr_jax.sim.registry.SCENES).
TASKS = _scenes.SCENES.keys()

TOP_LEVEL: dict[str, Field] = {
    "name": Field(str, None, doc="a label for the results", axis=False),
    "task": Field(str, "synthetic", choices="fogpr_jax.sim.registry:SCENES",
                  doc="the scene/task to run (fogpr_jax.sim.registry.SCENES)"),
    "backend": Field(str, "c", choices="fogpr_jax.sim.env:BACKENDS",
                     doc="simulation backend (fogpr_jax.sim.load: MuJoCo C threads or Warp)"),
    "robot": Field(bool, False, doc="drive the grippers through the YuMi's IK (MuJoCo scenes)"),
    "steps": Field(int, 200, lo=1, doc="control steps per rollout"),
    "seeds": Field(list, 4, doc="number of seeds n (seeds 0..n-1) or a list of ints", axis=False),
    "chunk_size": Field(int, 256, lo=1, doc="rollouts per compiled call (fits memory)", axis=False),
    "output.dir": Field(str, "results", doc="results directory", axis=False),
    "output.traces": Field(bool, False, doc="save per-step traces (error-vs-time curves)"),
    "output.trace_stride": Field(int, 1, lo=1, doc="keep every k-th step in traces"),
    "metrics.tol": Field(float, None, lo=0.0, doc="success tolerance on the feature error "
                                                  "(None: the task's default)"),
    "metrics.success_window": Field(int, 10, lo=1, doc="final steps the error must stay < tol"),
    "distributed.enabled": Field(bool, False, doc="call jax.distributed.initialize", axis=False),
    "distributed.coordinator_address": Field(str, None, doc="host:port of process 0", axis=False),
    "distributed.num_processes": Field(int, None, lo=1, axis=False),
    "distributed.process_id": Field(int, None, lo=0, axis=False),
}

SECTIONS: dict[str, Section] = {}


def register_section(section: Section) -> None:
    """Add or replace a config section (one line per layer)."""
    SECTIONS[section.name] = section


# The layers' sections ("module:NAME" choices: the keys of that layer's registry).
register_section(Section("model", "gp", {
    "kind": Field(str, "fogpr", choices="fogpr_jax.gp:KINDS", doc="model (fogpr_jax.gp.KINDS)"),
    "max_capacity": Field(int, 300, lo=1, doc="static buffer size M_max (shapes)"),
    "forgetting": Field(str, "max_rowsum", choices="fogpr_jax.gp:FORGETTING",
                        doc="FO-GPR forgetting policy (fogpr_jax.gp.FORGETTING)"),
    "replacement": Field(str, "stable", choices="fogpr_jax.gp:REPLACEMENTS",
                         doc="how FO-GPR replaces a forgotten entry in A_inv"),
    "dtype": Field(str, "float64", choices=("float64", "float32")),
    "normalized": Field(bool, False, doc="linear baseline: normalised (NLMS) gain "
                                         "linear_lr/(linear_eps + |dx|^2)"),
}, params_class="fogpr_jax.gp:GPParams"))
register_section(Section("controller", "ctrl", {
    "sample": Field(bool, True, doc="sample the command (exploration) or use the predictive mean"),
    "mirror": Field(bool, False, doc="also learn each move's mirror (-dx, -dp): removes the "
                                     "null-space drift where features < gripper coordinates"),
    "state_input": Field(bool, False, doc="the model sees the state (x - x0, x0 the first valid "
                                          "features; unit state_scale * dx_scale) beside the "
                                          "feature change: a local map"),
}, params_class="fogpr_jax.control:ControlParams"))
register_section(Section("tracker", "tracker", {}, params_class="fogpr_jax.features:TrackerParams"))
register_section(Section("env", "env", {
    "overrides": Field(dict, {}, doc="scene overrides (grid size, ...) passed to the scene builder",
                       axis=False),
    "sensor": Field(str, "noisy", choices="fogpr_jax.sim.contract:SENSORS",
                    doc="what the controller's tracker observes (fogpr_jax.sim.contract.SENSORS): exact "
                        "points; noisy (env.noise_std [m], env.dropout_prob, env.dropout_burst "
                        "[frames]); camera (fogpr_jax.sim.camera: occlusion, depth noise "
                        "sigma_z [m] ~ z^2, pixel quantisation; dropout on top)"),
}))


# Lookups.


def structural_field(key: str) -> Field | None:
    """The :class:`Field` of a structural dotted key (None: not a structural key)."""
    if key in TOP_LEVEL:
        return TOP_LEVEL[key]
    sec, _, rest = key.partition(".")
    if sec in SECTIONS and rest in SECTIONS[sec].structural:
        return SECTIONS[sec].structural[rest]
    return None


def params_class_fields(section: Section) -> tuple[str, ...] | None:
    """The numeric keys of a section: its params class's fields (None: no class, the keys are
    checked against the task's params once it is built)."""
    if not section.params_class:
        return None
    return tuple(getattr(_import(section.params_class), "_fields", ()))


def known_keys(params_fields: Mapping[str, Sequence[str]] | None = None) -> list[str]:
    """All dotted keys the schema knows (structural, plus numeric from the params classes)."""
    keys = list(TOP_LEVEL)
    for s in SECTIONS.values():
        keys += [f"{s.name}.{k}" for k in s.structural]
        fields = (params_fields or {}).get(s.name) or params_class_fields(s) or ()
        keys += [f"{s.name}.{k}" for k in fields]
    return keys


def unknown_key(key: str, extra: Sequence[str] = ()) -> ConfigError:
    """The error for an unknown key, with the closest known key."""
    cands = known_keys() + list(extra)
    close = difflib.get_close_matches(key, cands, n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return ConfigError(key, f"unknown config key{hint}")


def _import(ref: str):
    mod, _, name = ref.partition(":")
    return getattr(importlib.import_module(mod), name)


def choices_of(f: Field) -> tuple | None:
    """A field's allowed values (a ``"module:NAME"`` registry is imported here)."""
    if f.choices is None or not isinstance(f.choices, str):
        return f.choices
    return tuple(_import(f.choices))
