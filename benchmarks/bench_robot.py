"""Kinematic vs dynamic YuMi: one IK control step vs MJX/MuJoCo-C physics of the robot.

Prints a table and saves benchmarks/results/robot.json (``--quick``: benchmarks/out/robot_quick.json).

Usage:
  python benchmarks/bench_robot.py            # B in {1, 32, 256}, more repeats
  python benchmarks/bench_robot.py --quick    # same B, few repeats and short rollouts

What is timed (all on CPU, per batch of B worlds):
  ik_step      jit(vmap(ik.step)): one control step of the kinematic YuMi (4 DLS iterations).
  mjx_step     jit(vmap(mjx.step)) of the position-controlled robot: one physics step (2 ms).
  mjx_control  the same robot over one control period (dt / timestep = 25 physics steps, in a
               lax.scan), i.e. what a dynamic YuMi costs per control step.
  c_step       MuJoCo C mj_step, one thread, B worlds in a Python loop of rollout (per step).
  c_rollout    mujoco.rollout over B worlds x 25 steps (threads = cores), per control step.
  c_ik         MuJoCo C mj_kinematics + mj_comPos + 2 mj_jacSite (one DLS iteration's kinematics).
Not a test: timings depend on the (shared) machine; the JSON records machine and versions.
"""

from __future__ import annotations

import argparse
import os
import time

import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from _harness import out_path, timeit, write_json
from mujoco import mjx, rollout

from fogpr_jax.sim import ik, yumi


def best_of(f, reps):
    """Minimum wall time (s) of ``f()`` over ``reps`` runs (f must block; no warm-up call)."""
    return timeit(f, reps=reps, warmup=0).min


def timed_compile(fn, *args):
    t = time.perf_counter()
    c = jax.jit(fn).lower(*args).compile()
    return c, time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="few repeats (a smoke run)")
    ap.add_argument("--batches", default="1,32,256")
    args = ap.parse_args()
    reps = 3 if args.quick else 10
    batches = [int(b) for b in args.batches.split(",")]

    m = mujoco.MjModel.from_xml_string(yumi.mjcf())
    mm = mjx.put_model(m)
    robot = ik.make(m)
    params = ik.IKParams()
    n_sub = round(params.dt / m.opt.timestep)
    q0 = yumi.home_qpos()
    rng = np.random.default_rng(0)
    rows = []

    d0 = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d0, m.key("home").id)
    mujoco.mj_forward(m, d0)

    for B in batches:
        Q = jnp.asarray(q0 + rng.uniform(-0.1, 0.1, size=(B, 14)))
        DP = jnp.asarray(rng.uniform(-0.01, 0.01, size=(B, 2, 3)))

        ik_fn = jax.vmap(lambda q, dp: ik.step(robot, mm, q, dp, params))
        ik_c, ik_compile = timed_compile(ik_fn, Q, DP)
        t_ik = best_of(lambda: jax.block_until_ready(ik_c(Q, DP)), reps)

        dx = mjx.put_data(m, d0)
        dxb = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), dx)
        ctrl = jnp.asarray(np.tile(d0.ctrl, (B, 1)) + np.pad(
            rng.uniform(-0.1, 0.1, size=(B, 14)), ((0, 0), (0, 2))))
        dxb = dxb.replace(ctrl=ctrl)
        step_fn = jax.vmap(lambda d: mjx.step(mm, d))
        st_c, st_compile = timed_compile(step_fn, dxb)
        t_st = best_of(lambda: jax.block_until_ready(st_c(dxb).qpos), reps)

        def control(d):
            return jax.lax.scan(lambda d, _: (mjx.step(mm, d), None), d, None, length=n_sub)[0]

        ct_c, ct_compile = timed_compile(jax.vmap(control), dxb)
        t_ct = best_of(lambda: jax.block_until_ready(ct_c(dxb).qpos), max(2, reps // 3))
        # sanity: the dynamic robot stays finite
        assert np.all(np.isfinite(np.asarray(ct_c(dxb).qpos)))

        # MuJoCo C: single-thread mj_step, B worlds
        ds = [mujoco.MjData(m) for _ in range(B)]
        for d in ds:
            mujoco.mj_resetDataKeyframe(m, d, 0)
        def c_steps():
            for d in ds:
                mujoco.mj_step(m, d)
        t_c = best_of(c_steps, reps)

        nthread = os.cpu_count() or 1
        datas = [mujoco.MjData(m) for _ in range(nthread)]
        state0 = np.empty((B, mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
        for b in range(B):
            mujoco.mj_getState(m, ds[b], state0[b], mujoco.mjtState.mjSTATE_FULLPHYSICS)
        ctrl_np = np.repeat(np.asarray(ctrl)[:, None], n_sub, axis=1)
        rollout.rollout(m, datas, state0, ctrl_np)  # warm-up (thread pool)
        t_roll = best_of(lambda: rollout.rollout(m, datas, state0, ctrl_np), reps)

        def c_ik():
            for b in range(B):
                d = ds[b]
                mujoco.mj_kinematics(m, d)
                mujoco.mj_comPos(m, d)
                for s in robot.site_ids:
                    mujoco.mj_jacSite(m, d, jp, jr, s)
        jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        t_cik = best_of(c_ik, reps)

        rows.append({
            "B": B, "ik_step_ms": t_ik * 1e3, "ik_compile_s": ik_compile,
            "mjx_step_ms": t_st * 1e3, "mjx_step_compile_s": st_compile,
            "mjx_control_ms": t_ct * 1e3, "mjx_control_compile_s": ct_compile,
            "c_step_ms": t_c * 1e3, "c_rollout_control_ms": t_roll * 1e3, "c_ik_iter_ms": t_cik * 1e3,
            "ik_world_steps_per_s": B / t_ik, "mjx_control_world_steps_per_s": B / t_ct,
            "c_rollout_control_world_steps_per_s": B / t_roll,
        })

    hdr = ("B", "ik_step", "mjx_step", "mjx_ctrl(25)", "C mj_step", "C rollout(25)", "C kin+jac",
           "IK/s", "MJX dyn ctrl/s", "C dyn ctrl/s")
    print(f"\nYuMi per batch (ms; control period {params.dt}s = {n_sub} physics steps of "
          f"{m.opt.timestep}s), float64, CPU x{os.cpu_count()}")
    print(" | ".join(f"{h:>13}" for h in hdr))
    for r in rows:
        vals = (r["B"], r["ik_step_ms"], r["mjx_step_ms"], r["mjx_control_ms"], r["c_step_ms"],
                r["c_rollout_control_ms"], r["c_ik_iter_ms"], r["ik_world_steps_per_s"],
                r["mjx_control_world_steps_per_s"], r["c_rollout_control_world_steps_per_s"])
        print(" | ".join(f"{v:>13.4g}" for v in vals))
    print("compile (s): " + ", ".join(
        f"B={r['B']}: ik {r['ik_compile_s']:.1f}, step {r['mjx_step_compile_s']:.1f}, "
        f"ctrl {r['mjx_control_compile_s']:.1f}" for r in rows))

    out = {
        "rows": rows, "quick": args.quick, "dtype": "float64", "control_dt": params.dt,
        "physics_timestep": m.opt.timestep, "substeps": n_sub, "ik_iterations": params.iterations,
        "note": "shared machine; rerun on a quiet one",
    }
    path = write_json(out_path("robot", args.quick), out)
    print("saved", path)


if __name__ == "__main__":
    main()
