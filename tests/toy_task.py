"""A toy task for the experiment-engine tests: metrics are a known function of params and seed.

Used by tests/test_sweep.py, test_results.py, test_report.py, test_cli.py, test_notebooks.py
(and a subprocess with 4 fake CPU devices). Not a test module itself.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fogpr_jax.task import Task


class ToyGP(NamedTuple):
    sigma_rbf: float = 0.6
    sigma_n: float = 1e-3
    capacity: int = 100


class ToyCtrl(NamedTuple):
    eta: float = 0.5
    max_speed: float = 0.01
    explore_scale: float = 0.002  # fields the embedded default pins (ignored by the toy)
    warmup_steps: int = 0


class ToyEnv(NamedTuple):
    noise_std: float = 0.0


class ToyParams(NamedTuple):
    gp: ToyGP = ToyGP()
    ctrl: ToyCtrl = ToyCtrl()
    env: ToyEnv = ToyEnv()


KIND_OFFSET = {"fogpr": 0.0, "standard_gpr": 0.05, "offline_gpr": 0.08, "linear": 0.1}
THRESH = 0.2


def toy_rollout(params: ToyParams, key, steps: int, offset: float):
    """One rollout: final_error = (σ-0.6)² + (η-0.5)² + 1e-4 M + noise + 0.1 u + offset."""
    u = jax.random.uniform(key, dtype=jnp.float64 if jax.config.read("jax_enable_x64") else None)
    err = ((params.gp.sigma_rbf - 0.6) ** 2 + (params.ctrl.eta - 0.5) ** 2
           + 1e-4 * params.gp.capacity + params.env.noise_std + 0.1 * u + offset)
    success = err < THRESH
    steps_to_converge = jnp.where(success, jnp.ceil(steps * err / THRESH), steps).astype(jnp.int32)
    t = jnp.arange(steps)
    trace = err + jnp.exp(-t / 5.0) * (1.0 + u)
    return {"success": success, "final_error": err, "steps_to_converge": steps_to_converge,
            "sim_failed": jnp.zeros((), bool), "error_trace": trace}


def toy_reference(sigma_rbf, eta, capacity, noise_std, seed, steps, offset):
    """numpy closed form of ``toy_rollout`` (u drawn from the same key, one at a time)."""
    u = float(jax.random.uniform(jax.random.key(int(seed)), dtype=jnp.float64))
    err = (sigma_rbf - 0.6) ** 2 + (eta - 0.5) ** 2 + 1e-4 * capacity + noise_std + 0.1 * u + offset
    success = err < THRESH
    stc = int(np.ceil(steps * err / THRESH)) if success else steps
    trace = err + np.exp(-np.arange(steps) / 5.0) * (1.0 + u)
    return {"success": success, "final_error": err, "steps_to_converge": stc, "error_trace": trace}


class ToyBuilder:
    """``build_fn`` for the toy task; counts builds and ``run`` calls, can fail on call N."""

    def __init__(self, fail_on_call: int | None = None, traces: bool = True):
        self.builds = []
        self.calls = 0
        self.traced = 0  # how many times a run program was traced (= compiled)
        self.fail_on_call = fail_on_call
        self.traces = traces

    def __call__(self, structural: dict) -> Task:
        self.builds.append(structural)
        steps = int(structural["steps"])
        offset = KIND_OFFSET[structural["model"]["kind"]]
        traces = self.traces

        @jax.jit
        def run_batch(params, keys):
            self.traced += 1  # runs at trace time only
            out = jax.vmap(lambda p, k: toy_rollout(p, k, steps, offset))(params, keys)
            if not traces:
                out.pop("error_trace")
            return out

        def run(params, keys):
            self.calls += 1
            if self.fail_on_call is not None and self.calls == self.fail_on_call:
                raise KeyboardInterrupt("simulated kill")
            return run_batch(params, keys)

        return Task(ToyParams(), run)


def toy_config(**over) -> dict:
    cfg = {
        "task": "synthetic",
        "steps": 12,
        "seeds": 3,
        "chunk_size": 5,
        "model": {"kind": "fogpr", "max_capacity": 300, "capacity": 200},
        "controller": {"max_speed": 0.02},
        "axes": {"model.sigma_rbf": [0.3, 0.6, 0.9], "controller.eta": [0.25, 0.5],
                 "model.kind": ["fogpr", "linear"]},
    }
    cfg.update(over)
    return cfg


class SlowToyBuilder(ToyBuilder):
    """The toy task whose every chunk spends ``n_waits * wait_s`` seconds inside XLA, in host
    callbacks (a stand-in for the MuJoCo C physics step). With ``cancellable`` the callback calls
    ``fogpr_jax._runtime.check_cancel`` as the C backend does, so Ctrl-C ends a chunk at the next
    wait; without it the chunk always runs to its end. Metrics equal :class:`ToyBuilder`'s."""

    def __init__(self, n_waits: int = 20, wait_s: float = 0.05, cancellable: bool = True,
                 started: str | None = None):
        super().__init__()
        self.n_waits, self.wait_s, self.cancellable = n_waits, wait_s, cancellable
        # A file each wait appends one byte to: its size tells how many waits have begun, so a
        # test knows which chunk is running (not compiling, not between chunks).
        self.started = started

    def __call__(self, structural: dict) -> Task:
        import time

        from fogpr_jax import _runtime

        inner = super().__call__(structural)
        wait_s, cancellable = self.wait_s, self.cancellable

        started = self.started

        def host(x):
            if started:
                with open(started, "a") as f:
                    f.write("x")
            if cancellable:
                _runtime.check_cancel()
            time.sleep(wait_s)
            return np.asarray(x)

        @jax.jit
        def waits(keys):
            def body(c, _):
                return jax.pure_callback(host, jax.ShapeDtypeStruct(c.shape, c.dtype), c), None
            return jax.lax.scan(body, jnp.zeros(()), None, length=self.n_waits)[0]

        def run(params, keys):
            zero = waits(keys)
            out = inner.run(params, keys)
            out["final_error"] = out["final_error"] + zero  # the waits are part of the result
            return out

        return Task(inner.default_params, run)
