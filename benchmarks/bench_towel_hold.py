"""Does the folded towel stay where the grippers left it? Hold drift per friction and step setting.

    python benchmarks/bench_towel_hold.py            # six settings, seeds 0-5, 100 held steps
    python benchmarks/bench_towel_hold.py --quick    # two settings, seed 0, 30 held steps

The towel-folding scene (C backend, free grippers) plays its scripted goal motion (the motion
``env.reset`` uses to make a goal, ``env.goal_actions``), then holds the grippers still. A goal
is only a goal if the towel then stays put. Per setting, over the seeds: the largest drift of
any vertex from where the goal motion left it (``drift``: max over the hold, mm), the motion
of any vertex over the last 10 held steps (``late``, mm: still creeping?), and how far the
towel's centroid moved over the hold (``centroid``, mm). Medians and maxima over the seeds.

Settings: MuJoCo's friction cone and impratio (``SceneConfig.cone``, ``impratio``) and the
physics step and drag (the scene before: pyramidal, 1, 2 ms x 20, no drag; as it ships:
elliptic, 100, 5 ms x 20, drag 2.5/s).
"""

from __future__ import annotations

import argparse
import time

import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _harness import out_path, write_json  # noqa: E402

from fogpr_jax import sim  # noqa: E402

BEFORE_STEP = {"timestep": 0.002, "substeps": 20, "drag": 0.0}
SHIPPED_STEP = {"timestep": 0.005, "substeps": 20, "drag": 2.5}
SETTINGS = {
    "before (pyramidal, 2 ms, no drag)": {"cone": "pyramidal", "impratio": 1.0, **BEFORE_STEP},
    "elliptic 10, 2 ms": {"cone": "elliptic", "impratio": 10.0, **BEFORE_STEP},
    "elliptic 100, 2 ms": {"cone": "elliptic", "impratio": 100.0, **BEFORE_STEP},
    "pyramidal, 5 ms, drag 2.5": {"cone": "pyramidal", "impratio": 1.0, **SHIPPED_STEP},
    "elliptic 30, 5 ms, drag 2.5": {"cone": "elliptic", "impratio": 30.0, **SHIPPED_STEP},
    "shipped (elliptic 100, 5 ms, drag 2.5)": {"cone": "elliptic", "impratio": 100.0, **SHIPPED_STEP},
}
QUICK = ("before (pyramidal, 2 ms, no drag)", "shipped (elliptic 100, 5 ms, drag 2.5)")


def hold(overrides: dict, seeds, steps: int) -> dict:
    env = sim.load("towel_folding", backend="c", **overrides)
    p = env.default_params()

    @jax.jit
    def one(key):
        def st(s, a):
            s = env.step(s, p, a)
            return s, env.points(s)

        end, _ = jax.lax.scan(st, env.initial_state(), env.goal_actions(key, p))
        x0 = env.points(end)
        fin, xs = jax.lax.scan(st, end, jnp.zeros((steps, env.n_grippers, 3), env.dtype))
        d = jnp.linalg.norm(xs - x0, axis=-1)
        late = jnp.max(jnp.linalg.norm(xs[-1] - xs[-11], axis=-1))
        cen = jnp.linalg.norm(xs[-1].mean(0) - x0.mean(0))
        return jnp.max(d), late, cen, fin.failed

    out = [one(jax.random.key(int(k))) for k in seeds]
    ok = [o for o in out if not bool(o[3])]
    col = lambda i: np.array([float(o[i]) for o in ok]) * 1e3  # noqa: E731 (mm)
    drift, late, cen = col(0), col(1), col(2)
    return {"drift_mm_median": float(np.median(drift)), "drift_mm_max": float(drift.max()),
            "late_mm_median": float(np.median(late)), "late_mm_max": float(late.max()),
            "centroid_mm_median": float(np.median(cen)), "failed": len(out) - len(ok)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="two settings, seed 0, 30 held steps")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    seeds = [0] if args.quick else list(range(6))
    steps = 30 if args.quick else 100
    names = QUICK if args.quick else tuple(SETTINGS)
    out = args.out or out_path("towel_hold", args.quick)
    doc = {"meta": {"seeds": f"{seeds[0]}-{seeds[-1]}", "held_steps": steps,
                    "note": "towel folding, free grippers, C backend: the goal motion, then the grippers "
                            "still; drift = largest vertex displacement over the hold, late = over the last "
                            "10 held steps, centroid = the towel's centroid over the hold (mm)"},
           "rows": []}
    print(f"{'setting':40s} {'drift med':>9s} {'max':>7s} {'late med':>9s} {'max':>7s} {'centroid':>9s} {'s':>5s}",
          flush=True)
    for name in names:
        t0 = time.perf_counter()
        r = {"setting": name, "overrides": SETTINGS[name], **hold(SETTINGS[name], seeds, steps)}
        r["wall_s"] = time.perf_counter() - t0
        doc["rows"].append(r)
        write_json(out, doc)
        print(f"{name:40s} {r['drift_mm_median']:9.2f} {r['drift_mm_max']:7.2f} {r['late_mm_median']:9.3f} "
              f"{r['late_mm_max']:7.3f} {r['centroid_mm_median']:9.2f} {r['wall_s']:5.0f}", flush=True)
    print(f"saved {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
