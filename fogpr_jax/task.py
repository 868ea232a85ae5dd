"""The task contract between a task builder and the sweep runner: :class:`Task`.

``build_fn(structural) -> Task`` (``fogpr_jax.experiment.build_fn`` builds the real one) is all
the sweep runner (:mod:`fogpr_jax.sweep`) knows of a task, so the builder imports this small
module rather than the runner.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, NamedTuple

__all__ = ["Task"]


class Task(NamedTuple):
    """What ``build_fn`` returns for one structural combo.

    Attributes:
      default_params: a pytree of scalars (nested NamedTuples) -- the numeric defaults.
      run: ``run(params_batch, keys) -> {metric: (B,) or (B, T) array}``, vmapped inside;
        ``params_batch`` has the structure of ``default_params`` with (B,) leaves, ``keys`` is a
        (B,) array of typed PRNG keys.
    """

    default_params: Any
    run: Callable[[Any, Any], Mapping[str, Any]]
