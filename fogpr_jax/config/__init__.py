"""Experiment configs: YAML files, dotted overrides, validation and the frozen resolved spec.

A config is a nested mapping (YAML) with top-level structural keys (``task``, ``backend``,
``steps``, ``seeds``, ``chunk_size``, ``output.*``, ``distributed.*``), one section per layer
(``model``, ``controller``, ``env``) and an optional ``axes`` mapping ``dotted.key -> [values]``::

    task: synthetic
    seeds: 4
    model: {kind: fogpr, max_capacity: 300, sigma_rbf: 0.6, capacity: 200}
    controller: {eta: 0.1}
    axes: {model.sigma_rbf: [0.3, 0.6, 0.9], model.kind: [fogpr, linear]}

Each section has a few declared *structural* keys (they fix shapes or code paths: looped by the
sweep, passed to ``build_fn``); every other key of a section is *numeric* and names a field of
the task's params pytree (``model.sigma_rbf -> params.gp.sigma_rbf``), found by introspecting
the params NamedTuples (``_fields``), never copied here. Numeric axes are vmapped.

One module per step of the way from a file to a spec:

- :mod:`~fogpr_jax.config.yaml_loader`: YAML with YAML 1.2 scalars (``1e-3`` is a float);
- :mod:`~fogpr_jax.config.loading`: files, the ``base:`` chain, the embedded default;
- :mod:`~fogpr_jax.config.overrides`: ``key=value`` overrides on a copy;
- :mod:`~fogpr_jax.config.schema`: the keys (:class:`Field`, :class:`Section`, the task names);
- :mod:`~fogpr_jax.config.constraints`: value checks on numeric keys;
- :mod:`~fogpr_jax.config.resolution`: :func:`resolve`, every check, into a frozen
  :class:`~fogpr_jax.config.spec.SweepSpec`;
- :mod:`~fogpr_jax.config.params`: numeric keys against the task's params pytree.

Extending the schema is one line per section: ``register_section(Section("model", "gp", {...}))``;
value checks: ``register_constraint("model.lr", positive)``. The task names are the scenes of
:mod:`fogpr_jax.sim.registry` (``fogpr_jax.sim.register`` adds one), read without importing
MuJoCo.

The user's dict is never mutated: :func:`apply_overrides` returns a copy and :func:`resolve`
returns a frozen :class:`SweepSpec` holding derived values.
"""

from fogpr_jax.config.constraints import (
    CONSTRAINTS,
    Constraint,
    at_most_key,
    nonnegative,
    positive,
    probability,
    register_constraint,
)
from fogpr_jax.config.errors import ConfigError
from fogpr_jax.config.loading import default_config, load_config
from fogpr_jax.config.overrides import apply_overrides
from fogpr_jax.config.params import (
    dotted_path,
    flatten_params,
    param_path,
    validate_params,
)
from fogpr_jax.config.resolution import resolve
from fogpr_jax.config.schema import (
    SECTIONS,
    TASKS,
    TOP_LEVEL,
    Field,
    Section,
    known_keys,
    register_section,
)
from fogpr_jax.config.spec import DistributedSpec, SweepSpec
from fogpr_jax.config.yaml_loader import load_yaml, parse_scalar

__all__ = [
    "CONSTRAINTS",
    "SECTIONS",
    "TASKS",
    "TOP_LEVEL",
    "ConfigError",
    "Constraint",
    "DistributedSpec",
    "Field",
    "Section",
    "SweepSpec",
    "apply_overrides",
    "at_most_key",
    "default_config",
    "dotted_path",
    "flatten_params",
    "known_keys",
    "load_config",
    "load_yaml",
    "nonnegative",
    "param_path",
    "parse_scalar",
    "positive",
    "probability",
    "register_constraint",
    "register_section",
    "resolve",
    "validate_params",
]
