"""What a Jacobian-based servo can reach on each task: the true local Jacobian as the model.

    python benchmarks/oracle_servo.py                               # five tasks, seeds 1000-1007, 150 steps
    python benchmarks/oracle_servo.py --tasks towel_folding --seeds 0-3 --eta 0.3 --damping 0
    python benchmarks/oracle_servo.py --quick                       # 2 seeds x 10 steps, rolled towel

Every learned controller here (FO-GPR, the linear model, offline GPR) steps along a learned
inverse of the map gripper motion -> feature motion. ``fogpr_jax.control.oracle`` replaces the
learned model by the simulator's own finite-difference Jacobian (one physics step per gripper
coordinate from the same state, noise-free points) and commands the damped least-squares step,
capped at the base config's max_speed. A task the oracle does not solve is not a learning
problem: its feature error has local minima in gripper space (or its goal is reached only along
the scripted path), and no model of the same map does better. The goals are the rollouts' (same
seed, same key split), the scene, the YuMi, the tolerance and the demonstration are the task
config's (towel folding: the demonstration's moves first, then the servo's steps).

Rows: success k/n (error below the tolerance for the last 10 steps), median final/initial
error, median final error, the median distance of the grippers from where the scripted goal
motion took them (mm), commands cut by the speed cap, non-finite commands zeroed; rows are appended to the JSON as each
task finishes.
"""

from __future__ import annotations

import argparse
import time

import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _harness import ROOT, out_path, write_json  # noqa: E402
from bench_physics_success import TASKS, parse_seeds  # noqa: E402

from fogpr_jax import config as config_lib  # noqa: E402
from fogpr_jax import experiment  # noqa: E402
from fogpr_jax import features as features_lib  # noqa: E402
from fogpr_jax import rollout  # noqa: E402
from fogpr_jax.control import oracle  # noqa: E402

WINDOW = 10  # success window (steps), as the rollouts'


def run_task(task: str, seeds, steps: int, eta: float, eps: float, damping: float, robot):
    cfg = config_lib.load_config(ROOT / "configs" / f"{task}.yaml")
    if robot is not None:
        cfg["robot"] = robot
    env, _, ro = experiment.build_rollout(cfg)
    p = experiment.apply_numeric(cfg, ro.default_params())
    spec = features_lib.make_spec(env.feature, **dict(env.feature_kwargs))
    n_fb = len(env.feedback_idx)
    max_speed = float(p.ctrl.max_speed)

    def feat(points):
        return features_lib.compute(spec, points, jnp.ones((n_fb,), bool))[0]

    # The task's demonstration first, the move the rollouts command (fogpr_jax.rollout).
    n_demo = int(p.ctrl.demo_steps)
    w, scale = float(p.ctrl.demo_goal), float(p.ctrl.demo_scale)

    def one(seed_key):
        k_reset, _, _, k_demo = jax.random.split(seed_key, 4)  # the rollout's keys
        move = rollout.demonstration_move(env, k_demo, k_reset, p.env, p.ctrl) if n_demo else None
        return oracle.oracle_rollout(env, feat, p.env, k_reset, steps, eta=eta, eps=eps,
                                     damping=damping, max_speed=max_speed, demo_steps=n_demo,
                                     demo_move=move)

    keys = jax.vmap(jax.random.key)(np.asarray(seeds))
    t0 = time.perf_counter()
    tr = jax.block_until_ready(jax.jit(jax.vmap(one))(keys))
    wall = time.perf_counter() - t0
    err, e0 = np.asarray(tr.error), np.asarray(tr.e0)
    tol = float(env.success_tol)
    ok = np.all(err[:, -WINDOW:] < tol, axis=1) & ~np.asarray(tr.failed)
    gd = np.linalg.norm(np.asarray(tr.grippers)[:, -1] - np.asarray(tr.goal_grippers), axis=-1)
    return {
        "task": task, "seeds": f"{seeds[0]}-{seeds[-1]}", "n": len(seeds), "steps": steps,
        "robot": bool(cfg.get("robot", False)), "tol": tol, "eta": eta, "eps": eps, "damping": damping,
        "demo_steps": n_demo, "demo_scale": scale, "demo_goal": w, "feature": env.feature,
        "max_speed": max_speed, "successes": int(ok.sum()),
        "ratio_median": float(np.median(err[:, -1] / np.maximum(e0, 1e-12))),
        "final_error_median": float(np.median(err[:, -1])),
        "best_error_median": float(np.median(err.min(axis=1))),
        "gripper_to_goal_mm_median": float(np.median(gd) * 1e3),
        "n_saturated": int(np.sum(tr.n_saturated)), "n_nonfinite": int(np.sum(tr.n_nonfinite)),
        "sim_failed": int(np.sum(tr.failed)),
        "final_error": err[:, -1].tolist(), "initial_error": e0.tolist(), "wall_s": wall,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="2 seeds x 10 steps on the rolled towel (a smoke run)")
    ap.add_argument("--tasks", nargs="*", default=None)
    ap.add_argument("--seeds", default=None, help="default 1000-1007 (report seeds)")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--eta", type=float, default=0.1)
    ap.add_argument("--eps", type=float, default=5e-3, help="finite-difference step (m)")
    ap.add_argument("--damping", type=float, default=1e-2, help="lambda of the damped least squares")
    ap.add_argument("--no-robot", dest="robot", action="store_const", const=False, default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    for name in ("eta", "eps"):
        if not getattr(args, name) > 0:
            raise SystemExit(f"--{name} must be > 0, got {getattr(args, name)}")
    if args.damping < 0:
        raise SystemExit(f"--damping must be >= 0, got {args.damping}")
    tasks = args.tasks or (["rolled_towel"] if args.quick else list(TASKS))
    unknown = sorted(set(tasks) - set(TASKS))
    if unknown:
        raise SystemExit(f"unknown tasks {unknown}; choose from {list(TASKS)}")
    seeds = parse_seeds(args.seeds or ("1000-1001" if args.quick else "1000-1007"))
    steps = args.steps or (10 if args.quick else 150)
    if steps < WINDOW:
        raise SystemExit(f"--steps must be >= {WINDOW} (the success window)")
    out = args.out or out_path("oracle_servo", args.quick)
    doc = {"meta": {"seeds": f"{seeds[0]}-{seeds[-1]}", "steps": steps, "eta": args.eta, "eps": args.eps,
                    "damping": args.damping,
                    "note": "finite-difference Jacobian of the simulator, damped least squares, noise-free "
                            "points; success = error < tol over the last 10 steps"}, "rows": []}
    print(f"{'task':26s} {'succ':>6s} {'final/init':>10s} {'final':>8s} {'best':>8s} {'tol':>7s} "
          f"{'grip mm':>8s} {'sat':>5s} {'nonfin':>6s} {'s':>6s}", flush=True)
    for task in tasks:
        print(f"  {task}: {len(seeds)} seeds x {steps} steps ...", flush=True)
        r = run_task(task, seeds, steps, args.eta, args.eps, args.damping, args.robot)
        print(f"{task:26s} {r['successes']:>3d}/{r['n']:<2d} {r['ratio_median']:10.3f} "
              f"{r['final_error_median']:8.4f} {r['best_error_median']:8.4f} {r['tol']:7.3f} "
              f"{r['gripper_to_goal_mm_median']:8.1f} {r['n_saturated']:5d} {r['n_nonfinite']:6d} {r['wall_s']:6.0f}", flush=True)
        doc["rows"].append(r)
        out = write_json(out, doc)
    print(f"saved {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
