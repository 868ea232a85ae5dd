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

Extending the schema is one line per section: ``register_section(Section("model", "gp", {...}))``;
value checks: ``register_constraint("model.lr", positive)``. The task names are the scenes of
:mod:`fogpr_jax.sim.registry` (``fogpr_jax.sim.register`` adds one), read without importing
MuJoCo.

The user's dict is never mutated: :func:`apply_overrides` returns a copy and :func:`resolve`
returns a frozen :class:`SweepSpec` holding derived values.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import importlib
import itertools
import json
import math
import numbers
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any, Callable, Mapping, NamedTuple, Sequence

import yaml

from fogpr_jax.sim import registry as _scenes

__all__ = [
    "ConfigError",
    "Field",
    "Section",
    "SweepSpec",
    "DistributedSpec",
    "TASKS",
    "SECTIONS",
    "TOP_LEVEL",
    "register_section",
    "register_constraint",
    "positive",
    "nonnegative",
    "probability",
    "at_most_key",
    "load_yaml",
    "parse_scalar",
    "load_config",
    "default_config",
    "apply_overrides",
    "resolve",
    "validate_params",
    "param_path",
    "known_keys",
    "flatten_params",
]


class ConfigError(ValueError):
    """A bad config value; ``key`` is the dotted key at fault (``None`` for the whole file)."""

    def __init__(self, key: str | None, message: str):
        self.key = key
        super().__init__(f"{key}: {message}" if key else message)


# --------------------------------------------------------------------------------------------
# YAML: scalars as YAML 1.2 reads them (PyYAML's 1.1 resolver reads "1e-3" as a string).


class _Loader(yaml.SafeLoader):
    pass


_FLOAT_RE = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.X,
)
_Loader.yaml_implicit_resolvers = {
    k: [(tag, rx) for tag, rx in v if tag != "tag:yaml.org,2002:float"]
    for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_RE, list("-+0123456789."))


def load_yaml(text: str) -> Any:
    """Parse YAML text (``1e-3`` is a float, as in YAML 1.2)."""
    return yaml.load(text, Loader=_Loader)


def parse_scalar(text: str) -> Any:
    """Parse one ``--set`` value as YAML: ``0.5`` -> float, ``[1, 2]`` -> list, ``fogpr`` -> str."""
    try:
        return load_yaml(text) if text.strip() else None
    except yaml.YAMLError as e:
        raise ConfigError(None, f"cannot parse value {text!r} as YAML: {e}") from None


# --------------------------------------------------------------------------------------------
# Schema registry.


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


# Choices given as "module:NAME" are read from the layer's own registry (the keys of a dict).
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


# Numeric value checks: f(value, structural_values) -> error text or None.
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


for _k in ("model.sigma_rbf", "model.sigma_n", "controller.eta",
           "controller.max_speed"):
    register_constraint(_k, positive)
for _k in ("controller.explore_scale", "controller.warmup_steps", "controller.warmup_scale",
           "controller.max_query", "controller.min_learn_step", "controller.demo_steps",
           "controller.demo_scale", "env.noise_std", "env.dropout_burst", "model.mean_lr",
           "model.linear_lr", "model.linear_eps", "tracker.max_age"):
    register_constraint(_k, nonnegative)
register_constraint("env.dropout_prob", probability)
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


# --------------------------------------------------------------------------------------------
# Loading and overrides.


def _configs_dir() -> Path:
    return Path(__file__).resolve().parents[1] / "configs"


def _deep_merge(base: Mapping, over: Mapping) -> dict:
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping) and k != "axes":
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def load_config(path: str | Path) -> dict:
    """Read a YAML config; ``base: other.yaml`` (relative, or a name in ``configs/``) is merged under.

    Returns:
      a fresh nested dict (the sweep file's keys win; ``axes`` replace, not merge).
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(None, f"config file {str(path)!r} not found")
    return _load(path, seen=())


def _load(path: Path, seen: tuple) -> dict:
    if path.resolve() in seen:
        raise ConfigError("base", f"circular 'base:' chain through {path}")
    try:
        cfg = load_yaml(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise ConfigError(None, f"{path}: invalid YAML: {e}") from None
    if not isinstance(cfg, dict):
        raise ConfigError(None, f"{path}: a config must be a mapping, got {type(cfg).__name__}")
    base = cfg.pop("base", None)
    if base is None:
        return cfg
    cand = [path.parent / base, _configs_dir() / base, _configs_dir() / f"{base}.yaml"]
    for c in cand:
        if c.is_file():
            return _deep_merge(_load(c, seen + (path.resolve(),)), cfg)
    raise ConfigError("base", f"{base!r} (from {path}) not found; looked in "
                              f"{', '.join(str(c) for c in cand)}")


def default_config() -> dict:
    """The embedded default config (``fogpr run`` with no CONFIG, ``fogpr_jax/default_config.yaml``):
    a small FO-GPR sweep (σ_RBF × η, 4 seeds, 100 steps) on the peg-in-hole task with stretchable
    fabric, into ``results/quickstart``."""
    text = resources.files("fogpr_jax").joinpath("default_config.yaml").read_text()
    return load_yaml(text)


def apply_overrides(cfg: Mapping, overrides: Sequence[str]) -> dict:
    """Apply ``key=value`` overrides to a copy of ``cfg`` (values parsed as YAML scalars).

    ``model.eta=0.5`` pins the value (dropping an axis on that key); a list value
    (``model.sigma_rbf=[0.3,0.6]``) makes the key an axis; ``axes.KEY=[...]`` sets an axis.

    Returns:
      a new dict; ``cfg`` is not modified.
    """
    out = copy.deepcopy(dict(cfg))
    for item in overrides:
        if "=" not in item:
            raise ConfigError(item, "an override must be key=value, e.g. controller.eta=0.5")
        key, text = item.split("=", 1)
        key = key.strip()
        value = parse_scalar(text)
        if not key:
            raise ConfigError(item, "empty key in override")
        axes = out.get("axes") or {}
        if key.startswith("axes."):
            axes = dict(axes)
            axes[key[5:]] = value
            out["axes"] = axes
            continue
        if isinstance(value, list) and not _is_free_mapping_or_list(key):
            axes = dict(axes)
            axes[key] = value
            out["axes"] = axes
            continue
        if key in axes:
            axes = dict(axes)
            del axes[key]
            out["axes"] = axes
        node = out
        parts = key.split(".")
        for i, p in enumerate(parts[:-1]):
            nxt = node.get(p)
            if nxt is None:
                nxt = node[p] = {}
            elif not isinstance(nxt, dict):
                raise ConfigError(".".join(parts[: i + 1]),
                                  f"is a {type(nxt).__name__}, cannot set {key} inside it")
            node = nxt
        node[parts[-1]] = value
    return out


def _is_free_mapping_or_list(key: str) -> bool:
    if key == "seeds":
        return True
    f = _structural_field(key)
    if f is not None and f.type in (dict, list):
        return True
    # inside a free mapping (env.overrides.grid=[...])
    parts = key.split(".")
    for i in range(1, len(parts)):
        f = _structural_field(".".join(parts[:i]))
        if f is not None and f.type is dict:
            return True
    return False


# --------------------------------------------------------------------------------------------
# Resolution.


def _structural_field(key: str) -> Field | None:
    if key in TOP_LEVEL:
        return TOP_LEVEL[key]
    sec, _, rest = key.partition(".")
    if sec in SECTIONS and rest in SECTIONS[sec].structural:
        return SECTIONS[sec].structural[rest]
    return None


def _params_class_fields(section: Section) -> tuple[str, ...] | None:
    if not section.params_class:
        return None
    return tuple(getattr(_import(section.params_class), "_fields", ()))


def known_keys(params_fields: Mapping[str, Sequence[str]] | None = None) -> list[str]:
    """All dotted keys the schema knows (structural, plus numeric from importable params classes)."""
    keys = list(TOP_LEVEL)
    for s in SECTIONS.values():
        keys += [f"{s.name}.{k}" for k in s.structural]
        fields = (params_fields or {}).get(s.name) or _params_class_fields(s) or ()
        keys += [f"{s.name}.{k}" for k in fields]
    return keys


def _unknown(key: str, extra: Sequence[str] = ()) -> ConfigError:
    cands = known_keys() + list(extra)
    close = difflib.get_close_matches(key, cands, n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return ConfigError(key, f"unknown config key{hint}")


def _import(ref: str):
    mod, _, name = ref.partition(":")
    return getattr(importlib.import_module(mod), name)


def _choices(f: Field) -> tuple | None:
    if f.choices is None or not isinstance(f.choices, str):
        return f.choices
    return tuple(_import(f.choices))


def _check_structural(key: str, f: Field, v: Any) -> Any:
    if v is None:
        return None
    t = f.type
    if t is list and key == "seeds":
        if isinstance(v, bool) or not (isinstance(v, int) or
                                       (isinstance(v, list) and v and
                                        all(isinstance(s, int) and not isinstance(s, bool)
                                            for s in v))):
            raise ConfigError(key, f"must be a count (int) or a non-empty list of ints, got {v!r}")
        if isinstance(v, int):
            if v < 1:
                raise ConfigError(key, f"must be >= 1, got {v}")
            return tuple(range(v))
        if len(set(v)) != len(v):
            raise ConfigError(key, f"has duplicate seeds: {v}")
        if any(s < 0 for s in v):
            raise ConfigError(key, f"seeds must be >= 0, got {v}")
        return tuple(v)
    ok = {
        int: isinstance(v, int) and not isinstance(v, bool),
        float: isinstance(v, numbers.Real) and not isinstance(v, bool),
        str: isinstance(v, str),
        bool: isinstance(v, bool),
        dict: isinstance(v, dict),
    }[t]
    if not ok:
        raise ConfigError(key, f"must be {t.__name__}, got {type(v).__name__} {v!r}"
                          + (f" ({f.doc})" if f.doc else ""))
    choices = _choices(f)
    if choices is not None and v not in choices:
        close = difflib.get_close_matches(str(v), [str(c) for c in choices], n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(key, f"must be one of {list(choices)}, got {v!r}{hint}")
    if f.lo is not None and v < f.lo:
        raise ConfigError(key, f"must be >= {f.lo}, got {v}")
    if f.hi is not None and v > f.hi:
        raise ConfigError(key, f"must be <= {f.hi}, got {v}")
    return copy.deepcopy(v) if t is dict else v


def _check_numeric_type(key: str, v: Any) -> None:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise ConfigError(key, f"must be a number, got {type(v).__name__} {v!r}")
    if isinstance(v, float) and not math.isfinite(v):
        raise ConfigError(key, f"must be finite, got {v}")


def _flatten(cfg: Mapping, prefix: str = "") -> dict[str, Any]:
    """Flatten nested sections to dotted keys, stopping at structural dict fields."""
    out = {}
    for k, v in cfg.items():
        if not isinstance(k, str):
            raise ConfigError(prefix + str(k), "config keys must be strings")
        key = prefix + k
        f = _structural_field(key)
        if isinstance(v, Mapping) and not (f is not None and f.type is dict):
            if not v:
                continue
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


class DistributedSpec(NamedTuple):
    """Arguments for ``jax.distributed.initialize`` (``None``: auto-detect, e.g. SLURM)."""

    coordinator_address: str | None
    num_processes: int | None
    process_id: int | None


@dataclass(frozen=True)
class SweepSpec:
    """The resolved, validated config (frozen; the user's dict is kept as a read-only copy).

    Attributes:
      source: the config as given (deep copy, read-only view).
      structural: flat ``{dotted key: value}`` of every structural key (defaults filled in).
      numeric: flat ``{dotted key: value}`` of numeric keys pinned by the config (not axes).
      structural_axes / numeric_axes: ``((key, (values...)), ...)`` in config order.
      seeds: the seeds; each rollout's key is ``jax.random.key(seed)``.
    """

    source: Mapping[str, Any]
    structural: Mapping[str, Any]
    numeric: Mapping[str, float]
    structural_axes: tuple[tuple[str, tuple], ...]
    numeric_axes: tuple[tuple[str, tuple], ...]
    seeds: tuple[int, ...]

    @property
    def chunk_size(self) -> int:
        return self.structural["chunk_size"]

    @property
    def output_dir(self) -> str:
        return self.structural["output.dir"]

    @property
    def distributed(self) -> DistributedSpec | None:
        s = self.structural
        if not s["distributed.enabled"]:
            return None
        return DistributedSpec(s["distributed.coordinator_address"],
                               s["distributed.num_processes"], s["distributed.process_id"])

    @property
    def axis_keys(self) -> tuple[str, ...]:
        return tuple(k for k, _ in self.structural_axes) + tuple(k for k, _ in self.numeric_axes)

    @property
    def n_numeric(self) -> int:
        """Rollouts per structural combo: prod(len(numeric axis)) * len(seeds)."""
        return math.prod(len(v) for _, v in self.numeric_axes) * len(self.seeds)

    def combos(self) -> list[dict[str, Any]]:
        """Flat structural values of each looped combo (axes override the base values)."""
        keys = [k for k, _ in self.structural_axes]
        out = []
        for vals in itertools.product(*(v for _, v in self.structural_axes)):
            s = dict(self.structural)
            s.update(zip(keys, vals))
            out.append(s)
        return out

    def nested(self, flat: Mapping[str, Any]) -> dict[str, Any]:
        """``{"model.kind": "fogpr"}`` -> ``{"model": {"kind": "fogpr"}}`` (what build_fn gets)."""
        out: dict[str, Any] = {}
        for k, v in flat.items():
            node = out
            *head, last = k.split(".")
            for p in head:
                node = node.setdefault(p, {})
            node[last] = copy.deepcopy(v)
        return out

    def to_json(self) -> dict:
        """A JSON-able description (saved beside results)."""
        return {
            "structural": dict(self.structural),
            "numeric": dict(self.numeric),
            "structural_axes": [[k, list(v)] for k, v in self.structural_axes],
            "numeric_axes": [[k, list(v)] for k, v in self.numeric_axes],
            "seeds": list(self.seeds),
        }

    def fingerprint(self) -> str:
        """Hash of what determines the results and the chunk layout (not the output dir)."""
        d = self.to_json()
        d["structural"] = {k: v for k, v in d["structural"].items()
                           if not k.startswith(("output.dir", "distributed.", "name"))}
        blob = json.dumps(d, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def _freeze(x):
    if isinstance(x, Mapping):
        return MappingProxyType({k: _freeze(v) for k, v in x.items()})
    if isinstance(x, list):
        return tuple(_freeze(v) for v in x)
    return x


def _numeric_fields_of(key: str):
    """Check that ``key`` names a numeric field of a section; return that section's field names
    (None where the section's params class is only known once the task is built)."""
    sec = key.partition(".")[0]
    if sec not in SECTIONS or "." not in key:
        raise _unknown(key)
    fields = _params_class_fields(SECTIONS[sec])
    if fields is not None and key.split(".")[1] not in fields:
        raise _unknown(key)
    return fields


def resolve(cfg: Mapping) -> SweepSpec:
    """Validate a config dict and return the frozen :class:`SweepSpec`.

    Checks: unknown keys (with the closest known key), types, ranges, choices, the task name,
    axes (non-empty lists of valid values), capacity <= max_capacity over every combination.
    Numeric keys are checked against importable params classes here and against the task's
    params in :func:`validate_params`.

    Raises:
      ConfigError naming the key.
    """
    if not isinstance(cfg, Mapping):
        raise ConfigError(None, f"a config must be a mapping, got {type(cfg).__name__}")
    source = copy.deepcopy(dict(cfg))
    raw_axes = source.get("axes") or {}
    if not isinstance(raw_axes, Mapping):
        raise ConfigError("axes", "must be a mapping {dotted.key: [values, ...]}")
    body = {k: v for k, v in source.items() if k != "axes"}
    if "base" in body:
        raise ConfigError("base", "'base:' is resolved by load_config(path); "
                                  "load the file with fogpr_jax.config.load_config")
    flat = _flatten(body)

    structural: dict[str, Any] = {}
    numeric: dict[str, float] = {}
    for key, v in flat.items():
        f = _structural_field(key)
        if f is not None:
            continue
        fields = _numeric_fields_of(key)
        if fields is None and (isinstance(v, (str, bool)) or not isinstance(v, numbers.Real)):
            # A non-number under an unchecked section: most likely a misspelt structural key.
            near = difflib.get_close_matches(key, known_keys(), n=1, cutoff=0.75)
            if near:
                raise _unknown(key)
        _check_numeric_type(key, v)
        numeric[key] = v
    all_fields = dict(TOP_LEVEL)
    for s in SECTIONS.values():
        all_fields.update({f"{s.name}.{k}": f for k, f in s.structural.items()})
    for key, f in all_fields.items():
        structural[key] = _check_structural(key, f, flat.get(key, copy.deepcopy(f.default)))
    seeds = structural.pop("seeds")

    s_axes, n_axes = [], []
    for key, vals in raw_axes.items():
        akey = f"axes.{key}"
        if not isinstance(vals, list) or not vals:
            raise ConfigError(akey, f"an axis must be a non-empty list of values, got {vals!r}")
        if len({json.dumps(v, sort_keys=True, default=str) for v in vals}) != len(vals):
            raise ConfigError(akey, f"has duplicate values: {vals}")
        f = _structural_field(key)
        if f is not None:
            if not f.axis:
                raise ConfigError(akey, f"{key} cannot be swept (it is not an axis key)")
            s_axes.append((key, tuple(_check_structural(key, f, v) for v in vals)))
            continue
        _numeric_fields_of(key)
        for v in vals:
            _check_numeric_type(key, v)
        numeric.pop(key, None)  # the axis wins over a pinned value
        n_axes.append((key, tuple(vals)))

    spec = SweepSpec(
        source=_freeze(source),
        structural=MappingProxyType(structural),
        numeric=MappingProxyType(numeric),
        structural_axes=tuple(s_axes),
        numeric_axes=tuple(n_axes),
        seeds=seeds,
    )
    _check_constraints(spec)
    return spec


def _check_constraints(spec: SweepSpec) -> None:
    n_axes = dict(spec.numeric_axes)
    for combo in spec.combos():
        for key, checks in CONSTRAINTS.items():
            if key in n_axes:
                vals, where = n_axes[key], f"axes.{key}"
            elif key in spec.numeric:
                vals, where = (spec.numeric[key],), key
            else:
                continue
            for v in vals:
                for check in checks:
                    msg = check(v, combo)
                    if msg:
                        raise ConfigError(where, msg)


# --------------------------------------------------------------------------------------------
# Numeric keys <-> params pytree.


def param_path(key: str) -> str:
    """Config key -> dotted path in the params pytree (``model.sigma_rbf -> gp.sigma_rbf``)."""
    sec, _, rest = key.partition(".")
    if sec not in SECTIONS:
        raise _unknown(key)
    pf = SECTIONS[sec].params_field
    return f"{pf}.{rest}" if pf else rest


def flatten_params(params: Any) -> dict[str, Any]:
    """``{dotted path: leaf}`` of a params pytree (NamedTuples / dicts / dataclasses)."""
    import jax

    out = {}
    for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
        out[".".join(_key_name(p) for p in path)] = leaf
    return out


def _key_name(p) -> str:
    for attr in ("name", "key", "idx"):
        if hasattr(p, attr):
            return str(getattr(p, attr))
    return str(p)


def validate_params(spec: SweepSpec, default_params: Any, structural: Mapping | None = None) -> None:
    """Check every numeric key of ``spec`` names a scalar leaf of ``default_params`` of the right kind.

    Integer leaves (e.g. ``capacity``) accept only integers.

    Raises:
      ConfigError naming the key, with the closest field of the task's params.
    """
    import numpy as np

    leaves = flatten_params(default_params)
    inverse = {}
    for s in SECTIONS.values():
        pre = s.params_field + "." if s.params_field else ""
        for path in leaves:
            if path.startswith(pre):
                inverse[path] = f"{s.name}.{path[len(pre):]}"
    keys = [(k, (v,), k) for k, v in spec.numeric.items()]
    keys += [(k, vals, f"axes.{k}") for k, vals in spec.numeric_axes]
    for key, vals, where in keys:
        path = param_path(key)
        if path not in leaves:
            cands = list(inverse.values()) + known_keys()
            close = difflib.get_close_matches(key, cands, n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            task = (structural or spec.structural).get("task")
            raise ConfigError(where, f"unknown config key: the {task!r} task's params have no "
                                     f"field {path!r}{hint}")
        leaf = np.asarray(leaves[path])
        if leaf.ndim != 0:
            raise ConfigError(where, f"params field {path!r} has shape {leaf.shape}; only scalar "
                                     "fields can be set from a config")
        if np.issubdtype(leaf.dtype, np.integer) or leaf.dtype == bool:
            for v in vals:
                if not (isinstance(v, numbers.Integral) and not isinstance(v, bool)):
                    raise ConfigError(where, f"must be an integer (params field {path!r} is "
                                             f"{leaf.dtype}), got {v!r}")
