"""Calibrate the sweep cost model (``fogpr_jax.cost``): compile time and seconds per world-step.

For each task (its ``configs/<task>.yaml``, YuMi in the loop as there), one chunk of B rollouts
of S steps is run twice through ``fogpr_jax.experiment.build_fn``: the first call compiles, the
second is timed alone. compile_s = t_first - t_second; per_world_step_s = t_second / (B * S).
Extra rows: the rolled towel without the robot (the IK's share) and the other model kinds on
the synthetic rope (the controller's share without physics).

    python benchmarks/bench_sweep_cost.py            # B = 16, S = 40
    python benchmarks/bench_sweep_cost.py --quick    # B = 4, S = 10, two tasks

Writes ``benchmarks/results/sweep_cost.json`` (``--quick``: ``benchmarks/out/sweep_cost_quick.json``);
copy the numbers into ``fogpr_jax/cost.py``
(scaled to an idle machine by cores / load average where the machine was shared).
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np
from _harness import ROOT, out_path, write_json

import fogpr_jax
from fogpr_jax import config as C
from fogpr_jax.experiment import build_fn
from fogpr_jax.sweep import item_table, params_batch, seed_keys


def measure(cfg: dict, B: int) -> dict:
    spec = C.resolve(cfg)
    t0 = time.perf_counter()
    task = build_fn(spec.nested(spec.combos()[0]))
    build_s = time.perf_counter() - t0
    items = np.arange(B) % spec.n_numeric
    vals = item_table(spec, items)
    batch = params_batch(spec, task.default_params, vals, B)
    keys = seed_keys(vals["seed"])
    t0 = time.perf_counter()
    jax.block_until_ready(jax.device_get(task.run(batch, keys)))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(jax.device_get(task.run(batch, keys)))
    second = time.perf_counter() - t0
    steps = spec.structural["steps"]
    return {"build_s": build_s, "compile_s": max(first - second, 0.0),
            "per_world_step_s": second / (B * steps), "B": B, "steps": steps}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", action="append", default=[], metavar="NAME",
                    help="run only the rows whose name contains NAME (repeatable)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    fogpr_jax.setup()
    B, S = (4, 10) if args.quick else (16, 40)
    tasks = ["synthetic", "rolled_towel"] if args.quick else list(C.TASKS)
    rows = []

    def run(name, cfg):
        if args.only and not any(o in name for o in args.only):
            return
        cfg = C.apply_overrides(cfg, [f"steps={S}", "seeds=4", "axes={}"])
        r = measure(cfg, B)
        r["name"] = name
        r["load_average"] = os.getloadavg()[0]  # other jobs on the machine slow every number
        rows.append(r)
        print(f"{name:40s} build {r['build_s']:6.1f} s  compile {r['compile_s']:6.1f} s  "
              f"{1e3 * r['per_world_step_s']:8.3f} ms per world-step", flush=True)

    for t in tasks:
        run(t, C.load_config(ROOT / "configs" / f"{t}.yaml"))
        if t != "synthetic":
            run(f"{t} robot=false", C.apply_overrides(
                C.load_config(ROOT / "configs" / f"{t}.yaml"), ["robot=false"]))
    for kind in ("standard_gpr", "linear", "offline_gpr"):
        run(f"synthetic model.kind={kind}",
            C.apply_overrides(C.load_config(ROOT / "configs" / "synthetic.yaml"),
                              [f"model.kind={kind}"]))
    out = {"load_average": os.getloadavg()[0], "B": B, "steps": S, "rows": rows}
    path = write_json(args.out or out_path("sweep_cost", args.quick), out, indent=2)
    print(f"wrote {path} (load average {out['load_average']:.1f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
