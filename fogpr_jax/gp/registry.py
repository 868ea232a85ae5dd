"""Name → model constructor, so configs can say ``model: fogpr``."""

from __future__ import annotations

from fogpr_jax.gp._common import Model
from fogpr_jax.gp.exact import standard_gpr
from fogpr_jax.gp.fogpr import fogpr
from fogpr_jax.gp.linear import linear
from fogpr_jax.gp.offline import offline

__all__ = ["make", "KINDS"]


def _offline_gpr(base: str = "fogpr", **static) -> Model:
    return offline(make(base, **static))


KINDS = {
    "fogpr": fogpr,
    "standard_gpr": standard_gpr,
    "offline_gpr": _offline_gpr,
    "linear": linear,
}


def make(kind: str, **static) -> Model:
    """Build a model by name with its static (shape) settings.

    Args:
      kind: "fogpr", "standard_gpr", "offline_gpr" (``base=`` names the wrapped kind, default
        "fogpr"; stops at ``params.learn_until``) or "linear".
      **static: keyword arguments of that constructor (e.g. ``max_capacity=300, dim_x=6``).
    """
    try:
        ctor = KINDS[kind]
    except KeyError:
        raise ValueError(f"unknown model kind {kind!r}; choose one of {sorted(KINDS)}") from None
    return ctor(**static)
