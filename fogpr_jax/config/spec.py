"""The frozen, resolved config: :class:`SweepSpec` (derived values, never the user's dict)."""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

__all__ = ["DistributedSpec", "SweepSpec"]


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
