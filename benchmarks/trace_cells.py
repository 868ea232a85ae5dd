"""Per-seed traces of one task and sensing condition, for FO-GPR and the linear baseline side by
side: why a method misses where the other succeeds.

    python benchmarks/trace_cells.py --task towel_folding --condition clean --seeds 1004,1008 --steps 450

Each seed runs ``--steps`` steps (configs/<task>.yaml as shipped, the bench's sensing conditions).
Per seed and method the table gives: success at the report's horizon (``--horizon``, 300; the
error below the task's tolerance over the ``success_window`` steps before it), the error there,
the step from which the error stays below the tolerance up to ``--steps`` (``-``: never), the
least error, the median command norm over the 50 steps before the horizon (errors and commands
printed x 1000: mm for the metric features), and the feature component furthest from its goal
there. The JSON, rewritten as each method finishes (default
``benchmarks/out/trace_<task>_<condition>.json``), keeps the error trace every ``--stride`` steps.

The rollout's first ``--horizon`` steps are those of a ``--horizon``-step run (the episode length
enters no step), so the success column reproduces bench_physics_success.py's rows for the same
seeds, up to round-off: a batch of another size or another CPU rounds differently, and a loop
that ends near the tolerance (FO-GPR on towel folding) can end on the other side of it.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import jax
import jax.numpy as jnp
import numpy as np
from _harness import ROOT, write_json
from bench_physics_success import CONDITIONS, METHODS, case_config, parse_seeds, with_condition

from fogpr_jax import experiment


def trace_method(task: str, method: str, condition: str, seeds: list[int], steps: int, overrides: list[str]):
    cfg = case_config(task, method, overrides, steps)
    env, _, ro = experiment.build_rollout({**cfg, "output": {"traces": True, "trace_stride": 1}})
    p = with_condition(experiment.apply_numeric(cfg, ro.default_params()), condition)
    P = jax.tree.map(lambda a: jnp.stack([jnp.asarray(a)] * len(seeds)), p)
    keys = jax.vmap(jax.random.key)(np.asarray(seeds))
    _, tr = jax.block_until_ready(jax.jit(jax.vmap(ro.run))(P, keys))
    tol = cfg.get("metrics", {}).get("tol")
    tol = float(env.success_tol if tol is None else tol)
    window = int(cfg.get("metrics", {}).get("success_window", 10))
    return np.asarray(tr.error), np.asarray(tr.x_error), np.asarray(tr.dp), tol, window


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", required=True)
    ap.add_argument("--condition", choices=list(CONDITIONS), default="clean")
    ap.add_argument("--seeds", required=True, help="e.g. 1004,1008 or 1000-1031")
    ap.add_argument("--methods", nargs="*", default=["fogpr", "linear"], choices=list(METHODS))
    ap.add_argument("--steps", type=int, default=450)
    ap.add_argument("--horizon", type=int, default=300)
    ap.add_argument("--stride", type=int, default=5)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    if not 10 <= args.horizon <= args.steps:
        ap.error(f"--horizon ({args.horizon}) must lie in [10, --steps={args.steps}]")
    seeds = parse_seeds(args.seeds)
    out = Path(args.out) if args.out else ROOT / "benchmarks" / "out" / f"trace_{args.task}_{args.condition}.json"
    meta = {"what": "per-seed traces of FO-GPR and the linear baseline (benchmarks/trace_cells.py)",
            "task": args.task, "condition": args.condition, "seeds": args.seeds, "steps": args.steps,
            "horizon": args.horizon, "stride": args.stride, "overrides": args.overrides,
            "units": "errors in the task's feature unit (m for the metric features); commands in m"}
    H = args.horizon
    rows = []
    for method in args.methods:  # the JSON is rewritten as each method finishes
        t0 = time.perf_counter()
        err, xerr, dp, tol, window = trace_method(args.task, method, args.condition, seeds, args.steps, args.overrides)
        wall = time.perf_counter() - t0
        w = min(window, H)
        for i, seed in enumerate(seeds):
            e = err[i]
            bad = np.nonzero(e >= tol)[0]
            good_from = int(bad[-1] + 1) if bad.size else 0
            rows.append({
                "seed": seed, "method": method, "condition": args.condition, "tol": tol,
                "success_at_horizon": bool(np.all(e[H - w:H] < tol)), "error_at_horizon": float(e[H - 1]),
                "below_tol_for_good_from": None if good_from >= len(e) else good_from,
                "min_error": float(e.min()), "min_error_step": int(e.argmin()),
                "worst_feature_at_horizon": int(np.argmax(np.abs(xerr[i, H - 1]))),
                "x_error_at_horizon": xerr[i, H - 1].tolist(),
                "cmd_norm_median_before_horizon": float(np.median(np.linalg.norm(dp[i, max(H - 50, 0):H], axis=-1))),
                "error_trace": e[::args.stride].tolist(), "wall_s_method": wall})
        write_json(out, {"meta": meta, "rows": rows})
        print(f"{method}: {len(seeds)} seeds x {args.steps} steps in {wall:.0f} s", flush=True)
    print(f"{'seed':>5s} {'method':7s} {'ok@H':>4s} {'err@H':>8s} {'in_for_good':>11s} {'min_err':>8s} "
          f"{'cmd50':>7s} {'worst feature':>13s}   (errors and commands x 1000: mm)")
    for r in sorted(rows, key=lambda r: r["seed"]):
        gf = r["below_tol_for_good_from"]
        print(f"{r['seed']:5d} {r['method']:7s} {'yes' if r['success_at_horizon'] else 'no':>4s} "
              f"{r['error_at_horizon'] * 1e3:8.2f} {('-' if gf is None else str(gf)):>11s} {r['min_error'] * 1e3:8.2f} "
              f"{r['cmd_norm_median_before_horizon'] * 1e3:7.2f} {r['worst_feature_at_horizon']:>13d}")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
