"""Shared helpers: the Model tuple, dtype policy and trace-time input checks."""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fogpr_jax.gp.params import GPParams

__all__ = ["Model", "update_predict"]


class Model(NamedTuple):
    """A deformation model δx → δp, optax style: three pure functions plus static info.

    ``init(params) -> state``; ``update(state, params, dx, dp) -> state``;
    ``predict(state, params, dx_q) -> (mean (dim_y,), var ())``. All are jitted, pure, and
    work inside ``lax.scan`` and under ``vmap`` over states and/or params.
    """

    init: Callable[[GPParams], Any]
    update: Callable[[Any, GPParams, jax.Array, jax.Array], Any]
    predict: Callable[[Any, GPParams, jax.Array], tuple[jax.Array, jax.Array]]
    dim_x: int = 0
    dim_y: int = 0
    name: str = ""
    dtype: Any = None
    # Optional fused ``update_predict(state, params, dx, dp, dx_q) -> (state, (mean, var))``:
    # ``update`` then ``predict`` at dx_q with fewer passes over the state (FO-GPR). None: use
    # the two calls (``fogpr_jax.gp.update_predict`` does either).
    update_predict: Callable | None = None


def update_predict(model: Model, state, params: GPParams, dx, dp, dx_q):
    """``model.update`` then ``model.predict`` at ``dx_q``; fused when the model offers it.

    Returns:
      ``(new_state, (mean (dim_y,), var ()))``.
    """
    if model.update_predict is not None:
        return model.update_predict(state, params, dx, dp, dx_q)
    state = model.update(state, params, dx, dp)
    return state, model.predict(state, params, dx_q)


def resolve_dtype(dtype) -> np.dtype:
    """Check the requested float dtype against the process's x64 switch."""
    dt = np.dtype(dtype)
    if dt not in (np.dtype(np.float64), np.dtype(np.float32)):
        raise ValueError(f"dtype must be float64 or float32, got {dt}")
    if dt == np.float64 and not jax.config.read("jax_enable_x64"):
        raise RuntimeError(
            "fogpr_jax.gp: dtype=float64 was requested but JAX float64 is off. Call "
            "fogpr_jax.setup() (or fogpr_jax.enable_x64()) once at your entry point, before "
            "any JAX computation. float32 cannot hold the FO-GPR inverse at sigma_n=1e-3; pass "
            "dtype=jnp.float32 only with sigma_n >= 0.05 (tested bound, see docs/notation.md)."
        )
    return dt


def check_int(name: str, value, minimum: int = 1) -> int:
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < minimum:
        raise ValueError(f"{name} must be a Python int >= {minimum}, got {value!r}")
    return int(value)


def check_vector(name: str, x, n: int, dtype, what: str) -> jax.Array:
    """Cast ``x`` to ``dtype`` and check it is a single (n,) vector, at trace time."""
    x = jnp.asarray(x)
    if x.shape != (n,):
        raise ValueError(
            f"{name} must have shape ({n},) ({what}), got {tuple(x.shape)}; pass one vector "
            f"per call and use jax.vmap for batches"
        )
    if not (jnp.issubdtype(x.dtype, jnp.floating) or jnp.issubdtype(x.dtype, jnp.integer)):
        raise TypeError(f"{name} must be a real array, got dtype {x.dtype}")
    return x.astype(dtype)


def check_params(params) -> GPParams:
    if not isinstance(params, GPParams):
        raise TypeError(
            f"params must be a fogpr_jax.gp.GPParams, got {type(params).__name__}; build it with "
            f"gp.GPParams(sigma_rbf=..., sigma_n=...)"
        )
    return params


def finite_pair(dx: jax.Array, dp: jax.Array):
    """(ok, dx0, dp0): ok is False if any entry is NaN/Inf; dx0, dp0 are zeroed then."""
    ok = jnp.all(jnp.isfinite(dx)) & jnp.all(jnp.isfinite(dp))
    return ok, jnp.where(ok, dx, 0), jnp.where(ok, dp, 0)


def select_tree(pred, on_true, on_false):
    """Elementwise ``pred ? on_true : on_false`` over two pytrees of the same structure."""
    return jax.tree_util.tree_map(lambda a, b: jnp.where(pred, a, b), on_true, on_false)
