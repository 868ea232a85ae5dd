"""Controller latency: one jitted servo step (learn + predict + sample), per Python call and in a scan.

The number a user needs when importing the controller into a robot loop (issue 5 target: ≥ 1 kHz on
one CPU thread at d = 135, i.e. ≤ 1 ms per call; the paper's whole cycle was < 5 ms at 30 FPS).

Usage:
  python benchmarks/bench_controller.py [--quick]
Prints a table and saves benchmarks/results/controller[_quick].json.
"""

from __future__ import annotations

import os

os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                           " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1").strip()

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import fogpr_jax  # noqa: E402

fogpr_jax.setup()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from fogpr_jax import control, gp  # noqa: E402


def _filled(ctrl, params, d, n, seed=0):
    """A controller state whose model holds ``n`` points (a full buffer once n >= M)."""
    r = np.random.default_rng(seed)
    s = ctrl.init(params)
    step = jax.jit(ctrl.step)
    x = np.zeros(d)
    for t in range(n):
        x = x + 0.002 * r.normal(size=d)
        s, _ = step(s, params, x, x + 0.01, jax.random.PRNGKey(t))
    return s


def bench(kind, d, M, reps, fill):
    static = {"fogpr": dict(max_capacity=M), "standard_gpr": dict(max_points=M), "linear": {}}[kind]
    model = gp.make(kind, dim_x=d, dim_y=6, **static)
    ctrl = control.servo(model, 2)
    params = control.ServoParams(gp.GPParams(capacity=M), control.ControlParams())
    s = _filled(ctrl, params, d, fill)
    step = jax.jit(ctrl.step)
    r = np.random.default_rng(1)
    xs = [jnp.asarray(r.normal(size=d) * 0.01) for _ in range(reps)]
    xg = jnp.zeros(d)
    keys = jax.random.split(jax.random.PRNGKey(0), reps)
    jax.block_until_ready(step(s, params, xs[0], xg, keys[0]))
    ts = []
    for i in range(reps):  # what a robot loop does: one call per frame, result to the host
        t0 = time.perf_counter()
        s2, dp = step(s, params, xs[i], xg, keys[i])
        np.asarray(dp)
        ts.append(time.perf_counter() - t0)
        s = s2
    per_call = float(np.median(ts))

    @jax.jit
    def scanned(s, X, K):
        return jax.lax.scan(lambda c, a: step(c, params, a[0], xg, a[1]), s, (X, K))

    X = jnp.stack(xs)
    jax.block_until_ready(scanned(s, X, keys))
    t0 = time.perf_counter()
    jax.block_until_ready(scanned(s, X, keys))
    in_scan = (time.perf_counter() - t0) / reps
    return {"kind": kind, "d": d, "M": M, "per_call_us": per_call * 1e6, "in_scan_us": in_scan * 1e6,
            "rate_hz": 1.0 / per_call}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    reps = 50 if a.quick else 400
    cases = [("fogpr", 135, 300), ("fogpr", 6, 300), ("fogpr", 4, 300), ("linear", 135, 1),
             ("standard_gpr", 135, 300)]
    if a.quick:
        cases = [("fogpr", 135, 60), ("linear", 135, 1)]
    rows = []
    print(f"{'model':>13} {'d':>4} {'M':>4} {'per call µs':>12} {'in scan µs':>11} {'rate Hz':>8}")
    for kind, d, M in cases:
        row = bench(kind, d, M, reps, fill=M + 10 if kind != "linear" else 10)
        rows.append(row)
        print(f"{kind:>13} {d:>4} {M:>4} {row['per_call_us']:>12.1f} {row['in_scan_us']:>11.1f} "
              f"{row['rate_hz']:>8.0f}")
    out = Path(__file__).parent / "results" / ("controller_quick.json" if a.quick else "controller.json")
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({
        "rows": rows, "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(), "jax": jax.__version__, "threads": 1,
        "note": "median per Python call (result fetched to host); scan: mean per step"}, indent=1))
    print("saved", out)


if __name__ == "__main__":
    main()
