"""Resolution: a config dict checked key by key and frozen into a :class:`SweepSpec`."""

from __future__ import annotations

import copy
import difflib
import json
import math
import numbers
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

from fogpr_jax.config.constraints import CONSTRAINTS
from fogpr_jax.config.errors import ConfigError
from fogpr_jax.config.schema import (
    SECTIONS,
    TOP_LEVEL,
    Field,
    choices_of,
    known_keys,
    params_class_fields,
    structural_field,
    unknown_key,
)
from fogpr_jax.config.spec import SweepSpec

__all__ = ["resolve"]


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
    choices = choices_of(f)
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
        f = structural_field(key)
        if isinstance(v, Mapping) and not (f is not None and f.type is dict):
            if not v:
                continue
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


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
        raise unknown_key(key)
    fields = params_class_fields(SECTIONS[sec])
    if fields is not None and key.split(".")[1] not in fields:
        raise unknown_key(key)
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
        f = structural_field(key)
        if f is not None:
            continue
        fields = _numeric_fields_of(key)
        if fields is None and (isinstance(v, (str, bool)) or not isinstance(v, numbers.Real)):
            # A non-number under an unchecked section: most likely a misspelt structural key.
            near = difflib.get_close_matches(key, known_keys(), n=1, cutoff=0.75)
            if near:
                raise unknown_key(key)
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
        f = structural_field(key)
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
