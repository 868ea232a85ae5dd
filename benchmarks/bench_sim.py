"""Env-steps/s of the five scenes per backend and batch size; prints a table, saves JSON.

    python benchmarks/bench_sim.py            # B in {1, 32, 256}, C and MJX-Warp (CPU)
    python benchmarks/bench_sim.py --quick    # B in {1, 32}, two scenes, short scans
    python benchmarks/bench_sim.py --backends c --batches 1 32 256 1024

One env-step = one control step (``substeps`` physics steps) of one world, through
``jax.jit(lax.scan(vmap(env.step)))`` — the rollout engine's path, so the C numbers include the
``pure_callback`` round trip and the Warp numbers the MJX-Warp FFI. Compile = first call minus
one steady-state call. There is no MJX-JAX variant: MJX's JAX backend refuses flex objects.
Default scene configs (control_dt = 40 ms = 20 x 2 ms physics steps). On a shared machine the
numbers are noisy: rerun on a quiet one.
"""

from __future__ import annotations

import argparse
import time

import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import jax
import jax.numpy as jnp
from _harness import out_path, timeit, write_json

from fogpr_jax import sim


def bench(env, B: int, T: int, reps: int) -> dict:
    params = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,)), env.default_params())
    s0 = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), env.initial_state())
    acts = jax.random.uniform(jax.random.key(0), (T, B, env.n_grippers, 3), minval=-1, maxval=1) * env.max_step

    @jax.jit
    def run(s, a):
        return jax.lax.scan(lambda s, x: (jax.vmap(env.step)(s, params, x), None), s, a)[0]

    t = time.perf_counter()
    out = jax.block_until_ready(run(s0, acts))
    first = time.perf_counter() - t
    times = timeit(run, s0, acts, reps=reps, warmup=0)
    return {"B": B, "T": T, "steps_per_s": B * T / times.min, "median_steps_per_s": B * T / times.median,
            "compile_s": max(first - times.min, 0.0), "failed": int(jnp.sum(out.failed))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--scenes", nargs="*", default=None)
    ap.add_argument("--backends", nargs="*", default=["c", "warp"])
    ap.add_argument("--batches", nargs="*", type=int, default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    scenes = args.scenes or (["rolled_towel", "towel_folding"] if args.quick else list(sim.SCENE_NAMES))
    batches = args.batches or ([1, 32] if args.quick else [1, 32, 256])
    rows = []
    print(f"{'scene':28s} {'backend':7s} {'B':>5s} {'env-steps/s':>12s} {'compile s':>10s}")
    for name in scenes:
        for backend in args.backends:
            env = sim.load(name, backend=backend)
            for B in batches:
                # Warp on CPU is ~10-100x slower than C: shorter scans keep the run affordable.
                T = (3 if backend == "warp" else 5) if args.quick else (3 if backend == "warp" else 10)
                if backend == "warp" and B >= 256:
                    T = 2
                r = bench(env, B, T, reps=1 if backend == "warp" else 2)
                r.update(scene=name, backend=backend, n_points=env.n_points, nv=env.model.nv,
                         substeps=env.config.substeps)
                rows.append(r)
                print(f"{name:28s} {backend:7s} {B:5d} {r['steps_per_s']:12.1f} {r['compile_s']:10.1f}", flush=True)
    meta = {"quick": args.quick, "note": "shared 2-core machine; rerun on a quiet one"}
    out = write_json(args.out or out_path("sim_cpu", args.quick), {"meta": meta, "rows": rows})
    print(f"saved {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
