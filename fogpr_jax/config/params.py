"""Numeric config keys <-> the task's params pytree (``model.sigma_rbf -> params.gp.sigma_rbf``)."""

from __future__ import annotations

import difflib
import numbers
from collections.abc import Mapping
from typing import Any

from fogpr_jax.config.errors import ConfigError
from fogpr_jax.config.schema import SECTIONS, known_keys, unknown_key
from fogpr_jax.config.spec import SweepSpec

__all__ = ["dotted_path", "flatten_params", "param_path", "validate_params"]


def param_path(key: str) -> str:
    """Config key -> dotted path in the params pytree (``model.sigma_rbf -> gp.sigma_rbf``)."""
    sec, _, rest = key.partition(".")
    if sec not in SECTIONS:
        raise unknown_key(key)
    pf = SECTIONS[sec].params_field
    return f"{pf}.{rest}" if pf else rest


def flatten_params(params: Any) -> dict[str, Any]:
    """``{dotted path: leaf}`` of a params pytree (NamedTuples / dicts / dataclasses)."""
    import jax

    out = {}
    for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
        out[dotted_path(path)] = leaf
    return out


def dotted_path(path) -> str:
    """A ``jax.tree_util`` key path as a dotted string (``gp.sigma_rbf``)."""
    return ".".join(_key_name(p) for p in path)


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
