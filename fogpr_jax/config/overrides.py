"""Dotted ``key=value`` overrides (``--set controller.eta=0.5``), applied to a copy."""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence

from fogpr_jax.config.errors import ConfigError
from fogpr_jax.config.schema import structural_field
from fogpr_jax.config.yaml_loader import parse_scalar

__all__ = ["apply_overrides"]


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
    f = structural_field(key)
    if f is not None and f.type in (dict, list):
        return True
    # inside a free mapping (env.overrides.grid=[...])
    parts = key.split(".")
    for i in range(1, len(parts)):
        f = structural_field(".".join(parts[:i]))
        if f is not None and f.type is dict:
            return True
    return False
