"""YAML as the configs read it: scalars as YAML 1.2 reads them (PyYAML's 1.1 resolver reads
``1e-3`` as a string)."""

from __future__ import annotations

import re
from typing import Any

import yaml

from fogpr_jax.config.errors import ConfigError

__all__ = ["load_yaml", "parse_scalar"]


class _Loader(yaml.SafeLoader):
    pass


_FLOAT_RE = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""",
    re.VERBOSE,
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
