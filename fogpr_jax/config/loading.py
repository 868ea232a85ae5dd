"""Config files: YAML read from disk, a ``base:`` chain merged under, the embedded default."""

from __future__ import annotations

import copy
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

import yaml

from fogpr_jax.config.errors import ConfigError
from fogpr_jax.config.yaml_loader import load_yaml

__all__ = ["default_config", "load_config"]


def _configs_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "configs"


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
