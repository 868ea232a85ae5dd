"""Closed-loop success on the four physics scenes with the task configs' settings; table + JSON.

    python benchmarks/bench_physics_success.py            # 16 seeds x 150 steps (minutes)
    python benchmarks/bench_physics_success.py --quick    # 4 seeds x 60 steps

FO-GPR and the linear baseline, both with the mirrored pairs (``controller.mirror``), C backend,
scene defaults (quasi-static physics, ``fogpr_jax.sim.scenes``), controller/model numbers as in
configs/<task>.yaml (eta 0.2, explore_scale 5e-4, warmup 10, sigma_n 0.1, capacity 200; the
linear baseline: eta 0.3). Success: true feature error < 5 mm over the last 10 steps.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from fogpr_jax import experiment  # noqa: E402

TASKS = ("peg_in_hole_stretchable", "peg_in_hole_unstretchable", "rolled_towel", "plastic_sheet")
CTRL = dict(eta=0.2, explore_scale=5e-4, warmup_steps=10)
VARIANTS = {"fogpr": ("fogpr", {}, dict(sigma_n=0.1, capacity=200)), "linear": ("linear", dict(eta=0.3), {})}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--tasks", nargs="*", default=list(TASKS))
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    B, steps = (4, 60) if args.quick else (16, 150)
    out = args.out or f"benchmarks/results/physics_success{'_quick' if args.quick else ''}.json"
    rows = []
    print(f"{'task':26s} {'model':7s} {'success':>8s} {'init med':>9s} {'final med':>10s} {'env-steps/s':>12s}")
    for task in args.tasks:
        for name, (kind, ctrl, gpp) in VARIANTS.items():
            s = {"task": task, "backend": "c", "steps": steps, "model": {"kind": kind, "max_capacity": 300},
                 "controller": {"sample": True, "mirror": True}, "metrics": {"tol": None, "success_window": 10},
                 "output": {"traces": False}, "env": {"overrides": {}}}
            T = experiment.build_fn(s)
            p = T.default_params
            p = p._replace(ctrl=p.ctrl._replace(**{**CTRL, **ctrl}), gp=p.gp._replace(**gpp))
            batch = jax.tree.map(lambda a: jnp.stack([jnp.asarray(a)] * B), p)
            keys = jax.random.split(jax.random.PRNGKey(0), B)
            t = time.perf_counter()
            m = jax.block_until_ready(T.run(batch, keys))
            wall = time.perf_counter() - t  # includes the compile
            r = dict(task=task, model=name, seeds=B, steps=steps, success=float(np.mean(m["success"])),
                     initial_error_median=float(np.median(m["initial_error"])),
                     final_error_median=float(np.median(m["final_error"])),
                     final_error=np.asarray(m["final_error"]).tolist(), sim_failed=int(np.sum(m["sim_failed"])),
                     wall_s=wall, env_steps_per_s_incl_compile=B * steps / wall)
            rows.append(r)
            print(f"{task:26s} {name:7s} {r['success']:8.3f} {r['initial_error_median']:9.4f} "
                  f"{r['final_error_median']:10.5f} {r['env_steps_per_s_incl_compile']:12.1f}", flush=True)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w") as f:
        json.dump(dict(meta=dict(jax=jax.__version__, cpus=os.cpu_count(), quick=args.quick,
                                 note="shared 2-core machine; rerun on a quiet one"), rows=rows), f, indent=1)
    print(f"saved {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
