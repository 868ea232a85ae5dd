"""Closed-loop success on the paper's five physics tasks, with the one shared parameter set.

    python benchmarks/bench_physics_success.py                    # report: seeds 1000-1031 x 300 steps
    python benchmarks/bench_physics_success.py --seeds 0-15 --set controller.eta=0.3   # tuning (0-99 only)
    python benchmarks/bench_physics_success.py --quick            # 4 seeds x 60 steps, 2 tasks

For each task (configs/<task>.yaml, which inherit configs/base.yaml) and each method (FO-GPR; the
adaptive linear model of Navarro-Alarcon et al. with the base config's shared rate; offline GPR,
frozen after ``--offline-updates`` accepted updates), two sensing conditions run side by side in
one vmapped call: ``clean`` (exact points) and ``noisy`` (1 mm Gaussian noise per coordinate and
10 % dropout in bursts of 5 frames on average). Success: true feature error below the task's
tolerance for the last 10 steps. Rows: success k/n, median final/initial error, median steps to
converge (successes), and every rescue counter summed over the seeds (invalid-feature steps,
non-finite commands, trust-region clips, gated pairs, speed cuts, GP guards and skips, failed
worlds).

Seeds: tuning used seeds 0-99 only; the default report seeds 1000-1031 were never used for
tuning. Rows are appended to the JSON as they finish (an interrupted run keeps them).
"""

from __future__ import annotations

import argparse
import time

import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import jax
import jax.numpy as jnp
import numpy as np
from _harness import ROOT, write_json

from fogpr_jax import config as config_lib
from fogpr_jax import experiment

TASKS = ("rolled_towel", "plastic_sheet", "peg_in_hole_unstretchable", "peg_in_hole_stretchable", "towel_folding")
CONDITIONS = {"clean": {"noise_std": 0.0, "dropout_prob": 0.0}, "noisy": {"noise_std": 1e-3, "dropout_prob": 0.1}}
METHODS = {"fogpr": [], "linear": ["model.kind=linear"], "offline": ["model.kind=offline_gpr"]}
COUNTERS = ("n_invalid", "n_nonfinite", "n_query_clipped", "n_gated", "n_saturated", "n_unmeasured", "n_stall_explore", "n_local", "gp_guard",
            "gp_skipped", "sim_failed", "n_floored", "n_gapped")


def parse_seeds(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def _finite_median(a, sel):
    """Median of a[sel], or None when absent or not finite (models without the field)."""
    if a is None:
        return None
    v = float(np.median(a[sel]))
    return v if np.isfinite(v) else None


def case_config(task: str, method: str, overrides: list[str], steps: int, offline_updates: int = 60) -> dict:
    """configs/<task>.yaml with the method's keys, the episode length and ``overrides``; offline GPR
    frozen after ``offline_updates`` accepted updates."""
    cfg = config_lib.load_config(ROOT / "configs" / f"{task}.yaml")
    cfg = config_lib.apply_overrides(cfg, METHODS[method] + [f"steps={steps}"] + list(overrides))
    if method == "offline":
        cfg["model"]["learn_until"] = offline_updates
    return cfg


def with_condition(p, condition: str):
    """Rollout params ``p`` with the sensing of ``condition`` (a key of CONDITIONS)."""
    vals = CONDITIONS[condition]
    return p._replace(env=p.env._replace(**{k: jnp.asarray(v, p.env.noise_std.dtype) for k, v in vals.items()}))


def run_case(task: str, method: str, overrides: list[str], seeds: list[int], steps: int, robot: bool | None,
             offline_updates: int):
    cfg = case_config(task, method, overrides, steps, offline_updates)
    if robot is not None:
        cfg["robot"] = robot
    cfg.setdefault("output", {})["traces"] = False
    T = experiment.build_fn(cfg)
    p = experiment.apply_numeric(cfg, T.default_params)
    batch, names = [], []
    for cond in CONDITIONS:
        batch += [with_condition(p, cond)] * len(seeds)
        names += [cond] * len(seeds)
    P = jax.tree.map(lambda *a: jnp.stack([jnp.asarray(x) for x in a]), *batch)
    keys = jax.vmap(jax.random.key)(np.asarray(seeds * len(CONDITIONS)))
    t0 = time.perf_counter()
    m = jax.block_until_ready(T.run(P, keys))
    wall = time.perf_counter() - t0
    m = {k: np.asarray(v) for k, v in m.items()}
    rows = []
    for cond in CONDITIONS:
        sel = np.array([n == cond for n in names])
        ok = m["success"][sel]
        conv = m["steps_to_converge"][sel][ok]
        rows.append({
            "task": task, "method": method, "condition": cond, "seeds": f"{seeds[0]}-{seeds[-1]}",
            "n": int(sel.sum()), "steps": steps, "robot": bool(cfg.get("robot", False)), "successes": int(ok.sum()),
            "final_error_median": float(np.median(m["final_error"][sel])),
            "initial_error_median": float(np.median(m["initial_error"][sel])),
            "ratio_median": float(np.median(m["final_error"][sel] / np.maximum(m["initial_error"][sel], 1e-12))),
            "steps_to_converge_median": float(np.median(conv)) if conv.size else None,
            "lost_frac": float(np.mean(m["lost_frac"][sel])), "stale_frac": float(np.mean(m["stale_frac"][sel])),
            "track_rmse": float(np.mean(m["track_rmse"][sel])),
            "sigma_rbf_median": _finite_median(m.get("gp_sigma_rbf"), sel),
            "sigma_n_median": _finite_median(m.get("gp_sigma_n"), sel),
            "gain_boost_median": _finite_median(m.get("gain_boost"), sel),
            "rescues": {k: int(np.sum(m[k][sel])) for k in COUNTERS},
            "final_error": m["final_error"][sel].tolist(), "wall_s_both_conditions": wall,
            "overrides": list(overrides)})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="4 seeds x 60 steps on two tasks (a smoke run)")
    ap.add_argument("--tasks", nargs="*", default=None)
    ap.add_argument("--methods", nargs="*", default=list(METHODS), choices=list(METHODS))
    ap.add_argument("--seeds", default=None, help="e.g. 1000-1031 (report, default) or 0-15 (tuning)")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--no-robot", dest="robot", action="store_const", const=False, default=None,
                    help="free-floating grippers instead of the YuMi (comparison row)")
    ap.add_argument("--offline-updates", type=int, default=60, help="offline GPR learns this many pairs")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    seeds = parse_seeds(args.seeds or ("1000-1003" if args.quick else "1000-1031"))
    steps = args.steps or (60 if args.quick else 300)
    tasks = args.tasks or (["rolled_towel", "peg_in_hole_stretchable"] if args.quick else list(TASKS))
    tag = "_quick" if args.quick else ""
    # Full runs too: benchmarks/results/physics_success.json merges several runs (see its meta).
    out = args.out or ROOT / "benchmarks" / "out" / f"physics_success{tag}.json"
    meta = {"seeds": f"{seeds[0]}-{seeds[-1]}", "steps": steps, "overrides": args.overrides,
            "conditions": CONDITIONS, "dropout_burst": "from the config (base: 5 frames)",
            "tuning_seeds": "0-99", "note": "success = error < tol over the last 10 steps"}
    doc = {"meta": meta, "rows": []}
    hdr = (f"{'task':26s} {'method':8s} {'cond':6s} {'succ':>6s} {'final/init':>10s} {'conv':>5s} "
           f"{'inval':>6s} {'nonfin':>6s} {'clipq':>6s} {'gated':>6s} {'sat':>6s} {'guard':>5s} {'s/case':>7s}")
    print(hdr, flush=True)
    for task in tasks:
        for method in args.methods:
            rows = run_case(task, method, args.overrides, seeds, steps, args.robot, args.offline_updates)
            for r in rows:
                rc = r["rescues"]
                conv = "-" if r["steps_to_converge_median"] is None else f"{r['steps_to_converge_median']:.0f}"
                print(f"{task:26s} {method:8s} {r['condition']:6s} {r['successes']:>3d}/{r['n']:<2d} "
                      f"{r['ratio_median']:10.3f} {conv:>5s} {rc['n_invalid']:6d} {rc['n_nonfinite']:6d} "
                      f"{rc['n_query_clipped']:6d} {rc['n_gated']:6d} {rc['n_saturated']:6d} "
                      f"{rc['gp_guard']:5d} {r['wall_s_both_conditions']:7.1f}", flush=True)
            doc["rows"] += rows
            out = write_json(out, doc)
    print(f"saved {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
