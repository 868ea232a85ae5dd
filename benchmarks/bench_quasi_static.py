"""What the quasi-static physics settings cost and buy, per scene: env-steps/s and step response.

    python benchmarks/bench_quasi_static.py            # B in {1, 8}
    python benchmarks/bench_quasi_static.py --quick    # B = 1, short scans

Two settings per scene (C backend): ``before`` (drag 0, 2 ms x 20, the scenes' old defaults)
and ``after`` (the scene defaults now: peg-in-hole drag 13/s, 10 ms x 50; rolled towel / plastic
sheet drag 2.5/s, 5 ms x 20). Step response: both grippers
pushed 5 mm along x (peg: y, out of the fabric plane; strap/sheet: z) for 6 control steps, then
held. ``follow`` = feature change in the first step / the change per step in steady motion
(1 = quasi-static); ``residual`` = feature change two steps after the stop / the same (0 =
quasi-static). Hold drift: after the scene's scripted goal motion (``env.goal_actions``, seeds
0-7, the motion that defines the goals), the grippers hold still for 100 control steps;
``hold_drift`` = the largest ``||x(t) - x(0)||`` over the hold (feature units, the success
error's; 0 = the object stays where the grippers left it), max and median over the seeds.
Env-steps/s as ``bench_sim.py`` (``jit(scan(vmap(env.step)))``, best of 2).
Numbers from a shared machine are noisy: rerun on a quiet one.
"""

from __future__ import annotations

import argparse

import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import bench_sim
import jax
import jax.numpy as jnp
import numpy as np
from _harness import out_path, write_json

from fogpr_jax import features, sim

BEFORE = {"drag": 0.0, "timestep": 0.002, "substeps": 20}
SETTINGS = {
    "peg_in_hole_stretchable": (1, BEFORE, {}),
    "peg_in_hole_unstretchable": (1, BEFORE, {}),
    "rolled_towel": (2, BEFORE, {}),
    "plastic_sheet": (2, BEFORE, {}),
}


def true_features(env):
    """``state -> x``: the scene's features of its noise-free feedback points (all of them seen)."""
    spec = features.make_spec(env.feature, **dict(env.feature_kwargs))
    ones = jnp.ones(env.n_feedback, bool)
    return lambda s: features.compute(spec, env.true_feedback(s), ones)[0]


def step_response(env, axis: int) -> dict:
    p = env.default_params()
    s = env.initial_state()
    step = jax.jit(env.step)
    x_of = true_features(env)
    feat = lambda s: np.asarray(x_of(s))  # noqa: E731
    d = np.zeros((env.n_grippers, 3))
    d[:, axis] = 0.005
    xs = [feat(s)]
    for t in range(9):
        s = step(s, p, jnp.asarray(d if t < 6 else 0 * d))
        xs.append(feat(s))
    dx = np.diff(np.stack(xs), axis=0)
    steady = np.linalg.norm(dx[4])
    return {"follow": float(np.linalg.norm(dx[0]) / steady), "residual": float(np.linalg.norm(dx[7]) / steady)}


def hold_drift(env, seeds=range(8), steps: int = 100) -> dict:
    """Max/median over seeds of the largest feature change while the grippers hold after the goal
    motion; worlds whose physics failed are left out and counted in ``hold_failed``."""
    p = env.default_params()
    x_of = true_features(env)
    hold = jnp.zeros((steps, env.n_grippers, 3), env.dtype)

    @jax.jit
    def drift(key):
        def step(s, a):
            s = env.step(s, p, a)
            return s, x_of(s)

        end, _ = jax.lax.scan(step, env.initial_state(), env.goal_actions(key, p))
        x0 = x_of(end)
        final, xs = jax.lax.scan(step, end, hold)
        return jnp.max(jnp.linalg.norm(xs - x0, axis=-1)), final.failed

    d = [drift(jax.random.PRNGKey(k)) for k in seeds]
    v = np.array([float(a) for a, failed in d if not bool(failed)])
    return {"hold_drift_max": float(v.max()) if v.size else None,
            "hold_drift_median": float(np.median(v)) if v.size else None,
            "hold_failed": int(sum(bool(f) for _, f in d))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    batches = [1] if args.quick else [1, 8]
    T = 5 if args.quick else 10
    rows = []
    print(f"{'scene':26s} {'setting':7s} {'dt ms':>6s} {'sub':>4s} {'follow':>7s} {'resid':>6s} "
          f"{'drift e-3':>9s} {'median':>7s} "
          + " ".join(f"{'B=' + str(b) + ' st/s':>11s}" for b in batches))
    for name, (axis, before, after) in SETTINGS.items():
        for label, ov in (("before", before), ("after", after)):
            env = sim.load(name, backend="c", **ov)
            r = dict(scene=name, setting=label, overrides=ov, timestep=env.config.timestep,
                     substeps=env.config.substeps, drag=env.config.drag, **step_response(env, axis),
                     **hold_drift(env, range(2) if args.quick else range(8)))
            for B in batches:
                r[f"steps_per_s_B{B}"] = bench_sim.bench(env, B, T, reps=2)["steps_per_s"]
            rows.append(r)
            dm, dmed = (f"{1e3 * r[k]:{w}.2f}" if r[k] is not None else f"{'-':>{w}s}"
                        for k, w in (("hold_drift_max", 9), ("hold_drift_median", 7)))
            print(f"{name:26s} {label:7s} {1e3 * r['timestep']:6.0f} {r['substeps']:4d} {r['follow']:7.2f} "
                  f"{r['residual']:6.2f} {dm} {dmed} " + " ".join(f"{r[f'steps_per_s_B{b}']:11.1f}" for b in batches), flush=True)
    meta = {"quick": args.quick, "note": "shared 2-core machine; rerun on a quiet one"}
    out = write_json(args.out or out_path("quasi_static", args.quick), {"meta": meta, "rows": rows})
    print(f"saved {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
