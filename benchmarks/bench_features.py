"""Benchmark feature extraction x = C(p^f) on one CPU thread; prints a table, saves JSON.

    python benchmarks/bench_features.py            # saves benchmarks/results/features.json
    python benchmarks/bench_features.py --quick    # few reps, benchmarks/out/features_quick.json

Grid: every registered spec (plus towel_folding variants: knn k=10, hard bins) × N ∈ {100, 1000,
5000} × batch B ∈ {1, 64} (vmapped point sets). Times are per call of a jitted, block_until_ready'd
function (median and min of reps) and per point set; on a shared machine trust the min.
Target: towel_folding (135-D) at N = 1000 ≤ 2 ms.
Also reports smoothness of soft vs hard bins on a slowly deforming cloud: the per-step feature
change ‖δx‖ (mean, max) and its ratio to the step size.
"""

import os

os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
).strip()

import argparse

import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import jax
import jax.numpy as jnp
import numpy as np
from _harness import out_path, timeit, write_json

from fogpr_jax import features


def towel_cloud(n, t=0.0, rng=None, dtype=np.float32):
    """A 0.5 m towel-like sheet, bent by a fold whose curvature grows with t."""
    rng = rng or np.random.default_rng(0)
    uv = rng.uniform(-0.25, 0.25, size=(n, 2))
    z = 0.1 * np.sin(np.pi * uv[:, 0] / 0.5 * (1.0 + t)) + 0.02 * uv[:, 1]
    return np.concatenate([uv, z[:, None]], 1).astype(dtype)


def specs():
    return {
        "rolled_towel": features.make_spec("rolled_towel", pair=(0, -1)),
        "plastic_sheet": features.make_spec("plastic_sheet"),
        "peg_in_hole": features.make_spec("peg_in_hole"),
        "towel_folding": features.make_spec("towel_folding"),
        "towel_folding[knn10]": features.make_spec("towel_folding", neighbourhood={"kind": "knn", "k": 10}),
        "towel_folding[hard]": features.make_spec("towel_folding", soft=False),
    }


def time_call(fn, args, reps):
    t = timeit(fn, *args, reps=reps)  # after one call that compiles
    return t.median, t.min


def smoothness(spec, n=1000, steps=40, dt=2e-3):
    f = jax.jit(features.compute, static_argnums=0)
    rng = np.random.default_rng(1)
    base = towel_cloud(n, 0.0, rng)
    xs = []
    for s in range(steps):
        t = s * dt
        p = base.copy()
        p[:, 2] = 0.1 * np.sin(np.pi * p[:, 0] / 0.5 * (1.0 + t)) + 0.02 * p[:, 1]
        xs.append(np.asarray(f(spec, p.astype(np.float64), np.ones(n, bool))[0]))
    d = np.linalg.norm(np.diff(np.stack(xs), axis=0), axis=1)
    return {"mean_dx": float(d.mean()), "max_dx": float(d.max()), "max_over_mean": float(d.max() / d.mean())}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="few reps (a smoke run)")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/features.json; "
                                                "--quick: benchmarks/out/features_quick.json)")
    args = ap.parse_args()
    reps = 5 if args.quick else 30
    rows = []
    hdr = f"{'spec':22s} {'N':>5s} {'B':>3s} {'ms/call':>10s} {'ms/set':>9s} {'min ms/set':>10s}"
    print(hdr)
    print("-" * len(hdr))
    for name, spec in specs().items():
        f = jax.jit(features.compute, static_argnums=0)
        for n in (100, 1000, 5000):
            for b in (1, 64):
                pts = np.stack([towel_cloud(n, 0.01 * i, np.random.default_rng(i)) for i in range(b)])
                mask = np.ones((b, n), bool)
                mask[:, ::17] = False  # some lost points
                r = reps if not (b == 64 and n == 5000) else max(1, reps // 5)
                t, tmin = time_call(f, (spec, jnp.asarray(pts), jnp.asarray(mask)), r)
                row = {"spec": name, "dim": spec.dim, "N": n, "B": b, "ms_per_call": 1e3 * t, "ms_per_set": 1e3 * t / b,
                       "min_ms_per_set": 1e3 * tmin / b, "reps": r}
                rows.append(row)
                print(f"{name:22s} {n:5d} {b:3d} {row['ms_per_call']:10.3f} {row['ms_per_set']:9.3f}"
                      f" {row['min_ms_per_set']:10.3f}", flush=True)
    smooth = {
        "soft": smoothness(features.make_spec("towel_folding", soft=True)),
        "hard": smoothness(features.make_spec("towel_folding", soft=False)),
    }
    print("\nsmoothness on a slowly bending towel (N=1000, 39 steps): ‖δx‖ per step")
    for k, v in smooth.items():
        print(f"  {k:4s}  mean {v['mean_dx']:.4f}  max {v['max_dx']:.4f}  max/mean {v['max_over_mean']:.2f}")
    target = next(r for r in rows if r["spec"] == "towel_folding" and r["N"] == 1000 and r["B"] == 1)
    print(f"\ntarget towel_folding N=1000 B=1: median {target['ms_per_set']:.3f} ms, "
          f"min {target['min_ms_per_set']:.3f} ms (goal ≤ 2 ms)")
    out = {
        "rows": rows,
        "smoothness": smooth,
        "target_ms": target["ms_per_set"],
        "target_min_ms": target["min_ms_per_set"],
        "quick": args.quick,
        "dtype": "float32 points",
        "threads": 1,
        "note": "shared machine, noisy" if args.quick else "",
    }
    path = write_json(args.out or out_path("features", args.quick), out)
    print(f"saved {path}")


if __name__ == "__main__":
    main()
