"""Sweep-runner overhead: rollouts/s of the toy task (near-zero compute) vs chunk size.

What it measures is the engine's own cost per chunk (batch assembly, device_put, Parquet write,
progress) -- the floor under any real task. Prints a table and saves JSON to
benchmarks/results/sweep_overhead.json (``--quick``: benchmarks/out/sweep_overhead_quick.json).

    python benchmarks/sweep_overhead.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import fogpr_jax

fogpr_jax.setup()

import jax
from _harness import ROOT, out_path, write_json

from fogpr_jax.sweep import run_sweep

sys.path.insert(0, str(ROOT / "tests"))
from toy_task import ToyBuilder, toy_config


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="small sizes (seconds)")
    args = ap.parse_args()
    n_seeds = 20 if args.quick else 200
    chunks = (16, 64, 256) if args.quick else (16, 64, 256, 1024, 4096)
    rows = []
    for chunk in chunks:
        cfg = toy_config(seeds=n_seeds, chunk_size=chunk, steps=50)
        cfg["axes"] = {"model.sigma_rbf": [0.3, 0.6, 0.9], "controller.eta": [0.25, 0.5]}
        n = 6 * n_seeds
        b, cache = ToyBuilder(), {}

        def build(structural):  # cache tasks so the timed run reuses the compiled program
            key = json.dumps(structural, sort_keys=True)
            if key not in cache:
                cache[key] = b(structural)
            return cache[key]

        with tempfile.TemporaryDirectory() as d:
            run_sweep(cfg, build, Path(d) / "warmup", progress=False)  # compiles
            t0 = time.perf_counter()
            res = run_sweep(cfg, build, Path(d) / "r", progress=False)
            dt = time.perf_counter() - t0
        rows.append({"chunk_size": chunk, "rollouts": n, "chunks": res.chunks_run,
                     "seconds": dt, "rollouts_per_s": n / dt, "ms_per_chunk": 1e3 * dt / res.chunks_run})
    print(f"{'chunk':>6} {'rollouts':>8} {'chunks':>6} {'s':>7} {'rollouts/s':>11} {'ms/chunk':>9}")
    for r in rows:
        print(f"{r['chunk_size']:>6} {r['rollouts']:>8} {r['chunks']:>6} {r['seconds']:>7.2f} "
              f"{r['rollouts_per_s']:>11.0f} {r['ms_per_chunk']:>9.1f}")
    out = write_json(out_path("sweep_overhead", args.quick),
                     {"quick": args.quick, "devices": [str(d) for d in jax.devices()],
                      "note": "warm: compiled program reused; engine overhead + toy compute", "rows": rows},
                     indent=2)
    print(f"saved {out}")


if __name__ == "__main__":
    main()
