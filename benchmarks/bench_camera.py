"""The depth-camera sensor (fogpr_jax.sim.camera): cost per world-step against the physics step,
pictures of what it sees, and closed-loop success through it.

    python benchmarks/bench_camera.py                  # B in {1, 64, 256}, five tasks, robot off/on
    python benchmarks/bench_camera.py --quick          # B in {1, 64}, two tasks -> benchmarks/out/
    python benchmarks/bench_camera.py --images         # docs/images/camera_<task>.png
    python benchmarks/bench_camera.py --success --quick   # closed loop, camera vs noisy, 2 tasks

Cost: one world-step of the sensor is ``env.observe(..., sensor="camera")`` (rasterise the cloth,
grippers and, robot on, the YuMi's arms into the 160 x 120 z-buffer; visibility, noise,
quantisation) and of the physics ``env.step`` (MuJoCo C through ``mujoco.rollout``, the scene's
substeps; robot on: plus the YuMi's IK), both ``jax.jit(jax.vmap(...))`` over B worlds, on one
CPU thread (XLA and MuJoCo). Numbers are per world: wall time of one batched call / B (median
of the repetitions). The ``noisy`` sensor's cost is the baseline of today's sensing.

Images: per task, the buffer at the start and at the end of the scene's scripted goal motion
(the motion that defines the goal, with the YuMi in the loop as the configs run), feedback points
seen (circles) and lost (crosses).

Success: ``bench_physics_success.run_case`` (unchanged) with ``--set env.sensor=camera``: its two
conditions become the camera alone (``clean``) and the camera plus 10 % bursty dropout and the
noise setting it ignores (``noisy``); the default rows are the same call without the override.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                           " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1").strip()
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import bench_physics_success as bps
import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
from _harness import ROOT, out_path, timeit, write_json

from fogpr_jax import sim
from fogpr_jax.sim import camera

matplotlib.use("Agg")
import matplotlib.pyplot as plt

TASKS = ("rolled_towel", "plastic_sheet", "peg_in_hole_unstretchable", "peg_in_hole_stretchable", "towel_folding")


def _time(f, *args, reps: int) -> float:
    return timeit(f, *args, reps=reps).median  # after one call that compiles and warms up


def bench_task(name: str, robot: bool, batches, reps: int) -> list[dict]:
    env = sim.load(name, robot=robot, nthread=1, sensor="camera")
    p = env.default_params()
    # A state inside the scripted goal motion: the object deformed, the grippers moved.
    acts = env.goal_actions(jax.random.key(0), p)
    s = env.initial_state()
    step1 = jax.jit(env.step)
    for a in acts[: len(acts) // 2]:
        s = step1(s, p, a)
    rows = []
    for B in batches:
        S = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), s)
        P = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,)), p)
        keys = jax.random.split(jax.random.key(1), B)
        dp = jax.random.uniform(jax.random.key(2), (B, env.n_grippers, 3), minval=-1, maxval=1) * 0.3 * env.max_step
        cam_f = jax.jit(jax.vmap(lambda s, p, k: env.observe(s, p, k, sensor="camera")))
        noisy_f = jax.jit(jax.vmap(lambda s, p, k: env.observe(s, p, k, sensor="noisy")))
        phys_f = jax.jit(jax.vmap(env.step))
        view = jax.jit(jax.vmap(lambda s, k: camera.sense_env(env, s, k)))(S, keys)
        r = reps if B < 256 else max(2, reps // 2)
        t_cam = _time(cam_f, S, P, keys, reps=r)
        t_noisy = _time(noisy_f, S, P, keys, reps=r)
        t_phys = _time(phys_f, S, P, dp, reps=max(2, r // 2))
        row = {"task": name, "robot": robot, "B": B, "camera_ms_per_world": 1e3 * t_cam / B,
               "noisy_ms_per_world": 1e3 * t_noisy / B, "physics_ms_per_world": 1e3 * t_phys / B,
               "camera_over_physics": t_cam / t_phys, "substeps": env.config.substeps,
               "n_points": env.n_points, "n_triangles": len(env.camera.triangles),
               "window": list(env.camera.window),
               "rigid_classes": [[len(T), list(w), k] for T, w, k in env.camera.rigid_classes],
               "candidates": int(len(env.camera.triangles) * np.prod(env.camera.window)
                                  + sum(k * np.prod(w) for _, w, k in env.camera.rigid_classes)),
               "n_clipped": int(np.sum(view.n_clipped)), "n_culled": int(np.sum(view.n_culled)),
               "visible_frac": float(np.mean(np.asarray(view.visible)[:, np.asarray(env.feedback_idx)]))}
        print(f"{name:26s} {'on' if robot else 'off':5s} {B:5d} {row['camera_ms_per_world']:9.3f} "
              f"{row['noisy_ms_per_world']:9.4f} {row['physics_ms_per_world']:9.3f} "
              f"{row['camera_over_physics']:7.3f} {row['n_clipped']:5d}", flush=True)
        rows.append(row)
    return rows


def images(tasks, robot: bool, out_dir: Path) -> list[dict]:
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = []
    for name in tasks:
        env = sim.load(name, robot=robot, sensor="camera")
        p = env.default_params()
        acts = env.goal_actions(jax.random.key(0), p)
        step = jax.jit(env.step)
        sense = jax.jit(lambda s, k: camera.sense_env(env, s, k))
        s0 = env.initial_state()
        s = s0
        clipped = culled = 0
        for a in acts:
            s = step(s, p, a)
            v = sense(s, jax.random.key(0))
            clipped, culled = clipped + int(v.n_clipped), culled + int(v.n_culled)
        cfg = env.camera.config
        H, W = env.camera.buffer_shape
        fig, axes = plt.subplots(1, 2, figsize=(10, 4.1))
        fb = np.asarray(env.feedback_idx)
        for ax, st, title in ((axes[0], s0, "start"), (axes[1], s, "end of the scripted goal motion")):
            v = sense(st, jax.random.key(0))
            depth = np.asarray(v.depth, float)
            im = ax.imshow(np.where(np.isfinite(depth), depth, np.nan), cmap="viridis",
                           extent=(0, cfg.width, cfg.height, 0))
            uv = np.asarray(v.uv)[fb]
            seen = np.asarray(v.visible)[fb]
            ax.scatter(uv[seen, 0], uv[seen, 1], s=14, facecolors="none", edgecolors="w", linewidths=1.0,
                       label="seen")
            ax.scatter(uv[~seen, 0], uv[~seen, 1], s=18, c="r", marker="x", linewidths=1.2, label="lost")
            ax.set_title(f"{title}: {int(seen.sum())}/{len(fb)} seen", fontsize=9)
            ax.set_xlim(0, cfg.width)
            ax.set_ylim(cfg.height, 0)
            ax.set_xticks([])
            ax.set_yticks([])
        fig.colorbar(im, ax=axes, shrink=0.8, label="depth [m]")
        axes[0].legend(loc="lower left", fontsize=7, framealpha=0.6)
        fig.suptitle(f"{name}: depth buffer {W} x {H} (image {cfg.width} x {cfg.height}), "
                     f"robot {'on' if robot else 'off'}, azimuth {cfg.azimuth:g}°, elevation "
                     f"{cfg.elevation:g}°, {cfg.distance:g} m", fontsize=9)
        path = out_dir / f"camera_{name}.png"
        fig.savefig(path, dpi=80, bbox_inches="tight")
        plt.close(fig)
        print(f"wrote {path} (clipped {clipped}, culled {culled} triangles over the motion)")
        summary.append({"task": name, "robot": robot, "image": str(path.relative_to(ROOT)), "clipped": clipped,
                        "culled": culled})
    return summary


def success(tasks, seeds, steps: int) -> list[dict]:
    rows = []
    for task in tasks:
        for sensor_set in ([], ["env.sensor=camera"]):
            for r in bps.run_case(task, "fogpr", sensor_set, seeds, steps, None, 60):
                r["sensor"] = "camera" if sensor_set else "noisy"
                rows.append(r)
                print(f"{task:26s} {r['sensor']:7s} {r['condition']:6s} {r['successes']:>3d}/{r['n']:<2d} "
                      f"lost {r['lost_frac']:.3f} stale {r['stale_frac']:.3f} track {1e3 * r['track_rmse']:.2f} mm "
                      f"final/init {r['ratio_median']:.3f} inval {r['rescues']['n_invalid']}", flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="B in {1, 64}, two tasks; JSON to benchmarks/out/")
    ap.add_argument("--tasks", nargs="*", default=None)
    ap.add_argument("--batches", nargs="*", type=int, default=None)
    ap.add_argument("--robot", choices=("off", "on", "both"), default="both")
    ap.add_argument("--reps", type=int, default=6)
    ap.add_argument("--images", action="store_true", help="write docs/images/camera_<task>.png and stop")
    ap.add_argument("--success", action="store_true", help="closed-loop success, camera vs noisy")
    ap.add_argument("--seeds", default=None, help="success seeds, e.g. 1000-1003")
    ap.add_argument("--steps", type=int, default=None, help="success: control steps")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    tasks = args.tasks or (["rolled_towel", "towel_folding"] if args.quick else list(TASKS))
    meta = {"threads": 1, "buffer": "160 x 120", "image": "640 x 480",
            "note": "per world: one batched call / B, median of repetitions"}
    if args.images:
        robot = args.robot != "off"
        summary = images(tasks, robot, ROOT / "docs" / "images")
        write_json(args.out or ROOT / "benchmarks" / "out" / "camera_images.json", {"meta": meta, "images": summary})
        return 0
    if args.success:
        seeds = bps.parse_seeds(args.seeds or "1000-1003")
        steps = args.steps or (60 if args.quick else 300)
        rows = success(tasks, seeds, steps)
        out = write_json(args.out or out_path("camera_success", args.quick),
                         {"meta": dict(meta, seeds=f"{seeds[0]}-{seeds[-1]}", steps=steps), "rows": rows})
        print(f"saved {out}")
        return 0
    batches = args.batches or ([1, 64] if args.quick else [1, 64, 256])
    robots = {"off": [False], "on": [True], "both": [False, True]}[args.robot]
    print(f"{'task':26s} {'robot':5s} {'B':>5s} {'camera ms':>9s} {'noisy ms':>9s} {'phys ms':>9s} "
          f"{'cam/phys':>7s} {'clip':>5s}   (per world-step, one thread)")
    rows = []
    for name in tasks:
        for robot in robots:
            rows += bench_task(name, robot, batches, args.reps)
    out = write_json(args.out or out_path("camera", args.quick), {"meta": meta, "rows": rows})
    print(f"saved {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
