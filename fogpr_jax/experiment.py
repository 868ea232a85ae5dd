"""From a resolved config to a sweep :class:`~fogpr_jax.task.Task`: the scene, the model, the
rollout, the metrics.

``fogpr_jax.sweep`` is generic (it knows nothing of GPs or MuJoCo); this module is the one place
where config names meet the layers: ``task``/``backend``/``env.overrides`` pick the scene
(``fogpr_jax.sim.load``), ``model.*`` the model (``fogpr_jax.gp.make``), ``controller.sample``
and ``metrics.*`` the rollout (``fogpr_jax.rollout.make_rollout``).
"""

from __future__ import annotations

from typing import Any, Mapping

import jax
import jax.numpy as jnp

from fogpr_jax import config as config_lib
from fogpr_jax import gp, rollout, sim
from fogpr_jax.task import Task

__all__ = ["build_env", "build_model", "build_rollout", "build_fn", "apply_numeric"]


def build_env(structural: Mapping[str, Any]):
    """The scene named by ``task`` on ``backend`` with ``env.overrides`` and ``env.sensor``
    (``backend`` and ``robot`` apply to the MuJoCo scenes; ``sim.load`` leaves them out of the
    others)."""
    overrides = dict(structural.get("env", {}).get("overrides", {}) or {})
    sensor = structural.get("env", {}).get("sensor") or "noisy"
    return sim.load(structural["task"], backend=structural.get("backend", "c"),
                    robot=bool(structural.get("robot", False)), sensor=sensor, **overrides)


def build_model(structural: Mapping[str, Any], dim_x: int, dim_y: int):
    """The model named by ``model.kind`` with its static settings."""
    m = dict(structural.get("model", {}))
    kind = m.get("kind", "fogpr")
    dtype = jnp.float64 if m.get("dtype", "float64") == "float64" else jnp.float32
    cap = int(m.get("max_capacity", 300))
    # With the state input (controller.state_input, dim_x = 2 x the features) the GP's linear
    # mean stays W dx, on the feature change; the kernel sees the state too.
    means = {"mean_inputs": dim_x // 2} if structural.get("controller", {}).get("state_input", False) else {}
    fo = dict(max_capacity=cap, forgetting=m.get("forgetting", "max_rowsum"),
              replacement=m.get("replacement", "stable"), **means)
    static = {
        "fogpr": fo,
        "offline_gpr": fo,
        "standard_gpr": {"max_points": cap, **means},
        "linear": {"normalized": bool(m.get("normalized", False))},
    }.get(kind)
    if static is None:
        raise ValueError(f"model.kind: unknown model {kind!r}; choose one of {sorted(gp.KINDS)}")
    return gp.make(kind, dim_x=dim_x, dim_y=dim_y, dtype=dtype, **static)


def build_rollout(structural: Mapping[str, Any]):
    """``(env, model, Rollout)`` for one structural combo (``robot: true``: the YuMi in the loop)."""
    from fogpr_jax import features

    env = build_env(structural)
    dim_x = features.make_spec(env.feature, **dict(env.feature_kwargs)).dim
    state_input = bool(structural.get("controller", {}).get("state_input", False))
    model = build_model(structural, 2 * dim_x if state_input else dim_x, 3 * env.n_grippers)
    metrics = structural.get("metrics", {})
    out = structural.get("output", {})
    tol = metrics.get("tol")
    tol = env.success_tol if tol is None else float(tol)  # the scene's own default
    steps = int(structural.get("steps", 200))
    stride = int(out.get("trace_stride", 1)) if out.get("traces", False) else steps
    if steps % stride:
        raise ValueError(f"output.trace_stride ({stride}) must divide steps ({steps})")
    ro = rollout.make_rollout(
        env, model, n_steps=steps, tol=tol, stride=stride,
        success_window=min(int(metrics.get("success_window", 10)), steps),
        sample=bool(structural.get("controller", {}).get("sample", True)),
        mirror=bool(structural.get("controller", {}).get("mirror", False)),
        state_input=state_input,
    )
    return env, model, ro


def build_fn(structural: Mapping[str, Any]) -> Task:
    """The sweep runner's task builder (``fogpr_jax.sweep.run_sweep(cfg, build_fn)``).

    Returns:
      ``Task(default_params, run)``: ``run(params_batch, keys)`` returns the per-rollout
      :class:`fogpr_jax.rollout.Metrics` as a dict of (B,) arrays, plus ``error_trace``
      (B, T) when ``output.traces`` is on.
    """
    _, _, ro = build_rollout(structural)
    traces = bool(structural.get("output", {}).get("traces", False))

    @jax.jit
    def run(params_batch, keys):
        m, tr = jax.vmap(ro.run)(params_batch, keys)
        out = {k: v for k, v in m._asdict().items()}
        if traces:
            out["error_trace"] = tr.error
        return out

    return Task(default_params=ro.default_params(), run=run)


def apply_numeric(cfg: Mapping[str, Any], params):
    """Write a (non-sweep) config's numeric section keys into a task's ``RolloutParams``.

    ``cfg`` is a nested config (``config.load_config``); keys that are not fields of the
    section's params (structural keys such as ``model.kind``) are left out. Returns new params.
    """
    for sec, section in config_lib.SECTIONS.items():
        field = section.params_field
        sub = getattr(params, field, None)
        if sub is None:
            continue
        vals = {k: v for k, v in (cfg.get(sec) or {}).items() if k in sub._fields}
        cast = {k: jnp.asarray(v, jnp.asarray(getattr(sub, k)).dtype) for k, v in vals.items()}
        params = params._replace(**{field: sub._replace(**cast)})
    return params
