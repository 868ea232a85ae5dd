"""One-GPU benchmarks: FO-GPR step vs the copy floor, env-steps/s, closed loop, sweep.

Usage (the device call runs it; here on CPU it runs too, with ``--quick``):
  python benchmarks/bench_gpu.py --parts gp,env --out DIR          # (a) and (b), C backend
  python benchmarks/bench_gpu.py --parts rollout,sweep --out DIR   # (c) and (d)
  python benchmarks/bench_gpu.py --parts warp --out DIR            # (b) on the Warp backend
  python benchmarks/bench_gpu.py --quick                           # tiny sizes (a smoke run)

Each part writes ``gpu_<part>[_quick].json`` under ``--out`` (default benchmarks/results;
``--quick``: benchmarks/out) with
the device, versions and every number, and prints a table. Timings: wall clock around blocking
calls, median of repeats, after a warm-up call (compile time reported separately).

(a) floor: the step reads each A⁻¹ (M, M) at least twice (A b before the rank update, the rank
update itself) and writes it once: floor = 3·B·M²·itemsize / copy_rate, with copy_rate measured
in the same run as (bytes read + bytes written) / time of a jitted ``x * 1.5`` of the same bytes.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import sys
import time
import traceback
from importlib import metadata
from pathlib import Path

import fogpr_jax

# The MJX CPU flag where this jaxlib knows it (newer XLA releases abort on it): setup decides.
fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import jax
import jax.numpy as jnp
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from _harness import timeit, write_json

from fogpr_jax import cli, experiment, gp, rollout, sim
from fogpr_jax.gp.synthetic import ar1_walk

ROOT = Path(__file__).resolve().parent  # benchmarks/
SCENES = ("rolled_towel", "plastic_sheet", "peg_in_hole_unstretchable", "peg_in_hole_stretchable",
          "towel_folding", "synthetic")


def device_info() -> dict:
    d = jax.devices()[0]
    info = {"platform": d.platform, "device": getattr(d, "device_kind", str(d)), "n_devices": jax.device_count(),
            "jax": jax.__version__, "python": platform.python_version(), "host_cores": os.cpu_count()}
    try:
        info["mujoco"] = metadata.version("mujoco")
    except metadata.PackageNotFoundError:
        pass
    return info


def median_time(f, reps: int) -> tuple[float, list[float]]:
    """(median, all) wall seconds of ``f()`` (which blocks), no warm-up call."""
    t = timeit(f, reps=reps, warmup=0)
    return t.median, list(t.times)


def save(out: Path, name: str, quick: bool, payload: dict) -> Path:
    path = write_json(out / f"gpu_{name}{'_quick' if quick else ''}.json",
                      dict(info=device_info(), quick=quick, argv=sys.argv, **payload))
    print(f"wrote {path}", flush=True)
    return path


# ----------------------------------------------------------------------------- (a) GP step


def copy_rate(nbytes: int, dtype, reps: int) -> float:
    """Device copy bandwidth, (read + write) bytes / s, of a jitted elementwise op on ``nbytes``."""
    n = max(nbytes // np.dtype(dtype).itemsize, 1)
    x = jax.random.normal(jax.random.PRNGKey(0), (n,), dtype)
    t = timeit(jax.jit(lambda a: a * 1.5), x, reps=reps).median  # after one warm-up call
    del x
    return 2 * n * np.dtype(dtype).itemsize / t


def gp_streams(T: int, B: int, d: int, seed: int, dtype):
    """Bounded AR(1) δx walks per world (like benchmarks/bench_gp.py), smooth δp, nearby queries."""
    r = np.random.default_rng(seed)
    X = ar1_walk(r, T, (B, d))
    Bm = r.normal(size=(d, d))
    Y = np.sin(X @ Bm.T) + 0.5 * X
    Q = X + 0.01 * r.normal(size=X.shape)
    return tuple(jnp.asarray(a, dtype) for a in (X, Y, Q))


MATVECS = {  # the fused step's read of A (fogpr._matvec2): a batched dot, or a reduction
    "fused": None,
    "fused_rowsum": lambda A, R: jnp.sum(A[..., :, :, None] * R[..., None, :, :], axis=-2),
    "fused_colsum": lambda A, R: jnp.sum(A[..., :, :, None] * R[..., :, None, :], axis=-3),  # A = Aᵀ
}


def gp_step_fns(model, params, fused: bool):
    """(fill, run): ``run(states, X, Y, Q)`` scans T batched steps, the states donated."""

    def one(s, x, y, q):
        if fused:
            return model.update_predict(s, params, x, y, q)
        s = model.update(s, params, x, y)
        return s, model.predict(s, params, q)

    vstep = jax.vmap(one)

    def body(s, xyq):
        s, (m, v) = vstep(s, *xyq)
        return s, m[:, 0] + v  # (B,) per step: keeps the prediction live

    def run(states, X, Y, Q):
        return jax.lax.scan(body, states, (X, Y, Q))

    return jax.jit(run, donate_argnums=0)


def bench_gp(args) -> dict:
    M, d = args.M, 6
    rows = []
    for dtype_name in args.gp_dtypes:
        dtype = jnp.float64 if dtype_name == "float64" else jnp.float32
        # float32 is safe for sigma_n >= 0.05 only (fogpr.py, tests/gp bound it).
        sigma_n = 1e-3 if dtype_name == "float64" else 0.1
        params = gp.GPParams(capacity=M, sigma_rbf=0.6, sigma_n=sigma_n)
        model = gp.fogpr(max_capacity=M, dim_x=d, dim_y=d, dtype=dtype)
        item = np.dtype(dtype).itemsize
        for B in args.gp_B:
            if time.perf_counter() > args.deadline:
                print(f"gp {dtype_name} B={B}: skipped (--budget-s reached)", flush=True)
                rows.append({"dtype": dtype_name, "B": B, "M": M, "skipped": "budget"})
                continue
            nbytes = B * M * M * item
            rate = copy_rate(nbytes, dtype, args.reps)
            floor = 3 * nbytes / rate
            Xf, Yf, Qf = gp_streams(args.fill + args.T, B, d, seed=B, dtype=dtype)
            outs = {}
            fogpr_mod = sys.modules["fogpr_jax.gp.fogpr"]  # the module (gp.fogpr is the builder)

            for variant in ("two_calls",) + tuple(MATVECS):
                saved = fogpr_mod._matvec2
                if MATVECS.get(variant) is not None:
                    fogpr_mod._matvec2 = MATVECS[variant]
                model = gp.fogpr(max_capacity=M, dim_x=d, dim_y=d, dtype=dtype)  # fresh trace
                run = gp_step_fns(model, params, fused=variant != "two_calls")
                states = jax.vmap(lambda _: model.init(params))(jnp.arange(B))
                Xs, Ys, Qs = Xf[args.fill:], Yf[args.fill:], Qf[args.fill:]
                c0 = time.perf_counter()
                compiled = run.lower(states, Xs, Ys, Qs).compile()
                compile_s = time.perf_counter() - c0
                # Fill to capacity with the same T-step program (one compile per variant and B).
                t0 = time.perf_counter()
                for i in range(0, args.fill, args.T):
                    states, _ = compiled(states, Xf[i:i + args.T], Yf[i:i + args.T], Qf[i:i + args.T])
                jax.block_until_ready(states)
                fill_s = time.perf_counter() - t0
                try:
                    ca = compiled.cost_analysis()
                    ca = ca[0] if isinstance(ca, (list, tuple)) else ca
                    hlo_bytes = float(ca.get("bytes accessed", float("nan")))
                except Exception:  # noqa: BLE001  (cost analysis is best effort)
                    hlo_bytes = float("nan")
                box = [states]
                last = {}

                def go():
                    box[0], ys = compiled(box[0], Xs, Ys, Qs)
                    last["ys"] = ys
                    jax.block_until_ready(box[0])

                go()  # warm
                t, ts = median_time(go, args.reps)
                fogpr_mod._matvec2 = saved
                per_step = t / args.T
                outs[variant] = np.asarray(last["ys"])
                row = {"dtype": dtype_name, "B": B, "M": M, "variant": variant, "step_s": per_step,
                       "steps_ts": [x / args.T for x in ts], "floor_s": floor, "ratio": per_step / floor,
                       "achieved_GBps": 3 * nbytes / per_step / 1e9, "copy_GBps": rate / 1e9,
                       "A_bytes": nbytes, "hlo_bytes_per_step": hlo_bytes / args.T,
                       "fill_s": fill_s, "compile_s": compile_s,
                       "guards": int(np.asarray(box[0].n_guard).sum()),
                       "count_min": int(np.asarray(box[0].count).min())}
                rows.append(row)
                print(f"gp {dtype_name} B={B:5d} {variant:9s} {1e3 * per_step:8.3f} ms/step  floor "
                      f"{1e3 * floor:7.3f} ms  x{row['ratio']:.3f}  copy {rate / 1e9:6.0f} GB/s  "
                      f"guards {row['guards']}", flush=True)
                box.clear()  # free the B states before the next variant
                del states
            # Same inputs, same start: the two variants agree up to rounding.
            a = outs["two_calls"]
            for k_, r_ in zip(MATVECS, rows[-len(MATVECS):]):
                rel = float(np.max(np.abs(a - outs[k_])) / max(np.max(np.abs(a)), 1e-300))
                r_["vs_two_calls_max_rel"] = rel
                print(f"gp {dtype_name} B={B:5d} {k_} vs two calls: max rel diff {rel:.2e}", flush=True)
    comps = gp_components(args)
    return {"gp": rows, "components": comps, "M": M, "d": d, "T": args.T, "fill": args.fill, "reps": args.reps}


def gp_components(args) -> list:
    """The step's two passes over A⁻¹ alone, at the largest B (float64): where the time goes.

    read: A @ [b, k] (B, M, 2) as a batched dot, as a row reduction and as a column reduction
    (A is symmetric, so either reduction is the same product); rank2: A + l1 r1ᵀ + l2 r2ᵀ in
    place (donated). GB/s count the bytes of A once per read and twice for the rank update.
    """
    B, M = max(args.gp_B), args.M
    k = jax.random.split(jax.random.PRNGKey(5), 4)
    A = jax.random.normal(k[0], (B, M, M), jnp.float64)
    R = jax.random.normal(k[1], (B, M, 2), jnp.float64)
    L = jax.random.normal(k[2], (B, 2, M), jnp.float64)
    Rr = jax.random.normal(k[3], (B, 2, M), jnp.float64)
    nbytes = B * M * M * 8
    fns = {
        "read_dot": (jax.jit(lambda A, R: jnp.einsum("bij,bjk->bik", A, R)), 1),
        "read_rowsum": (jax.jit(lambda A, R: jnp.sum(A[..., None] * R[:, None, :, :], axis=2)), 1),
        "read_colsum": (jax.jit(lambda A, R: jnp.sum(A[..., None] * R[:, :, None, :], axis=1)), 1),
    }
    rows = []
    for name, (f, passes) in fns.items():
        jax.block_until_ready(f(A, R))
        t, _ = median_time(lambda: jax.block_until_ready(f(A, R)), args.reps)
        rows.append({"op": name, "B": B, "M": M, "s": t, "GBps": passes * nbytes / t / 1e9})
    rank = jax.jit(lambda A, L, Rr: A + L[:, 0, :, None] * Rr[:, 0, None, :] + L[:, 1, :, None] * Rr[:, 1, None, :],
                   donate_argnums=0)
    box = [rank(A, L, Rr)]

    def go():
        box[0] = rank(box[0], L, Rr)
        jax.block_until_ready(box[0])

    go()
    t, _ = median_time(go, args.reps)
    rows.append({"op": "rank2_update_inplace", "B": B, "M": M, "s": t, "GBps": 2 * nbytes / t / 1e9})
    for r in rows:
        print(f"gp component {r['op']:22s} B={B} {1e3 * r['s']:8.3f} ms  {r['GBps']:7.0f} GB/s", flush=True)
    return rows


# ----------------------------------------------------------------------------- (b) env steps


def bench_env(args, backend: str) -> dict:
    rows = []
    for name in args.scenes:
        if backend == "warp" and name == "synthetic":
            continue
        t0 = time.perf_counter()
        try:
            # Warp preallocates contact memory for the largest batch (sim.load's max_worlds).
            env = sim.load(name) if name == "synthetic" else sim.load(
                name, backend=backend, max_worlds=max(args.env_B))
        except Exception as e:  # noqa: BLE001  (report and go on: one scene must not stop the table)
            print(f"env {name} {backend}: load failed: {type(e).__name__}: {e}", flush=True)
            rows.append({"scene": name, "backend": backend, "error": f"{type(e).__name__}: {e}"})
            continue
        load_s = time.perf_counter() - t0
        p = env.default_params()
        for B in args.env_B:
            if time.perf_counter() > args.deadline:
                print(f"env {backend} {name} B={B}: skipped (--budget-s reached)", flush=True)
                rows.append({"scene": name, "backend": backend, "B": B, "skipped": "budget"})
                continue
            keys = jax.random.split(jax.random.PRNGKey(1), B)
            states = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(keys, p)
            dp = 2e-3 * jax.random.normal(jax.random.PRNGKey(2), (B, env.n_grippers, 3))
            step = jax.jit(jax.vmap(lambda s, a: env.step(s, p, a)))
            t0 = time.perf_counter()
            s = jax.block_until_ready(step(states, dp))
            first_s = time.perf_counter() - t0
            n = max(1, int(args.env_world_steps // B))
            box = [s]

            def go():
                for _ in range(n):
                    box[0] = step(box[0], dp)
                jax.block_until_ready(box[0])

            t, _ = median_time(go, 1 if B * n >= 4096 else 2)
            sps = B * n / t
            failed = int(np.asarray(box[0].failed).sum()) if hasattr(box[0], "failed") else -1
            row = {"scene": name, "backend": backend, "B": B, "steps": n, "env_steps_per_s": sps,
                   "step_s": t / n, "first_call_s": first_s, "compile_s": max(first_s - t / n, 0.0),
                   "load_s": load_s, "failed": failed}
            rows.append(row)
            print(f"env {backend} {name:26s} B={B:5d} {sps:10.0f} env-steps/s  step {1e3 * t / n:9.2f} ms  "
                  f"compile~{row['compile_s']:6.1f} s  failed {failed}", flush=True)
    return {"env": rows}


# ----------------------------------------------------------------------------- (c) closed loop


def bench_rollout(args) -> dict:
    rows = []
    for task, Bs, steps in (("synthetic", args.ro_B_synth, args.ro_steps_synth),
                            ("rolled_towel", args.ro_B_phys, args.ro_steps_phys)):
        cfg = {"task": task, "backend": "c", "steps": steps,
               "model": {"kind": "fogpr", "max_capacity": 300, "dtype": "float64"}}
        _, _, ro = experiment.build_rollout(cfg)
        run = rollout.batched(ro, params_axes=None)
        params = ro.default_params()
        params = params._replace(gp=params.gp._replace(capacity=200))
        for B in Bs:
            keys = jax.random.split(jax.random.PRNGKey(3), B)
            t0 = time.perf_counter()
            m, _ = jax.block_until_ready(run(params, keys))
            first_s = time.perf_counter() - t0
            t, _ = median_time(lambda: jax.block_until_ready(run(params, keys)), 1)
            m, _ = run(params, keys)
            row = {"task": task, "backend": "c" if task != "synthetic" else "jax", "B": B, "steps": steps,
                   "closed_loop_steps_per_s": B * steps / t, "wall_s": t, "first_call_s": first_s,
                   "compile_s": max(first_s - t, 0.0),
                   "success_rate": float(np.mean(np.asarray(m.success))),
                   "median_final_error": float(np.median(np.asarray(m.final_error))),
                   "gp_guard": int(np.asarray(m.gp_guard).sum()), "sim_failed": int(np.asarray(m.sim_failed).sum())}
            rows.append(row)
            print(f"rollout {task:13s} B={B:5d} T={steps}: {row['closed_loop_steps_per_s']:10.0f} steps/s  "
                  f"wall {t:7.2f} s  compile~{row['compile_s']:5.1f} s  success {row['success_rate']:.2f}",
                  flush=True)
    return {"rollout": rows}


# ----------------------------------------------------------------------------- (d) sweep


def bench_sweep(args) -> dict:
    rows = []
    for cfg_path in args.sweep_configs:
        out_dir = Path(args.sweep_dir) / Path(cfg_path).stem
        shutil.rmtree(out_dir, ignore_errors=True)
        argv = ["sweep", cfg_path, "--out", str(out_dir), "--no-progress"] + \
            [x for kv in args.sweep_set for x in ("--set", kv)]
        t0 = time.perf_counter()
        rc = cli.main(argv)
        wall = time.perf_counter() - t0
        row = {"config": cfg_path, "argv": argv, "rc": rc, "wall_s": wall}
        try:
            tab = pq.read_table(out_dir / "chunks") if (out_dir / "chunks").exists() else None
            if tab is None:
                files = sorted(out_dir.rglob("*.parquet"))
                tab = pq.read_table(files[0]) if len(files) == 1 else None
                if len(files) > 1:
                    tab = pa.concat_tables([pq.read_table(f) for f in files])
            if tab is not None:
                row["rows"] = tab.num_rows
                if "success" in tab.column_names:
                    row["success_rate"] = float(np.mean(tab.column("success").to_numpy()))
        except Exception as e:  # noqa: BLE001  (the wall time is the number; the table summary is extra)
            row["read_error"] = f"{type(e).__name__}: {e}"
        rows.append(row)
        print(f"sweep {cfg_path}: rc {rc}, {wall:.1f} s end to end, rows {row.get('rows')}, "
              f"success {row.get('success_rate')}", flush=True)
    return {"sweep": rows}


# ----------------------------------------------------------------------------- main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", default="gp,env,rollout,sweep", help="comma list: gp,env,warp,rollout,sweep")
    ap.add_argument("--quick", action="store_true", help="tiny sizes (runs on CPU in seconds)")
    ap.add_argument("--out", default=None, help="folder (default benchmarks/results; --quick: benchmarks/out)")
    ap.add_argument("--scenes", default=",".join(SCENES))
    ap.add_argument("--sweep-configs", default=str(ROOT / "device" / "sweep_synthetic.yaml"))
    ap.add_argument("--sweep-dir", default="/tmp/fogpr_gpu_sweeps")
    ap.add_argument("--sweep-set", action="append", default=[], help="extra --set for the sweep")
    ap.add_argument("--env-B", default="256,1024,4096")
    ap.add_argument("--env-world-steps", type=int, default=4096, help="world-steps timed per (scene, B)")
    ap.add_argument("--budget-s", type=float, default=1e9,
                    help="wall budget: gp and env cases starting after it are skipped (a device call's limit)")
    ap.add_argument("--ro-steps-phys", dest="ro_steps_phys_cli", type=int, default=None,
                    help="closed-loop steps of the physics task (default 50)")
    a = ap.parse_args(argv)
    a.scenes = [s for s in a.scenes.split(",") if s]
    a.sweep_configs = [s for s in a.sweep_configs.split(",") if s]
    a.env_B = [int(x) for x in a.env_B.split(",")]
    a.gp_dtypes = ["float64", "float32"]
    if a.quick:
        a.M, a.gp_B, a.T, a.fill, a.reps = 40, [8, 32], 5, 40, 3
        a.env_B, a.env_world_steps = [2, 4], 8
        a.ro_B_synth, a.ro_steps_synth, a.ro_B_phys, a.ro_steps_phys = [4], 20, [2], 4
        if not any("steps" in s for s in a.sweep_set):
            a.sweep_set += ["steps=10", "seeds=2", "chunk_size=64"]
    else:
        a.M, a.gp_B, a.T, a.fill, a.reps = 300, [256, 1024, 4096], 20, 300, 5
        a.ro_B_synth, a.ro_steps_synth, a.ro_B_phys, a.ro_steps_phys = [256, 1024, 4096], 200, [256, 1024], 50
    assert a.fill % a.T == 0, "the fill runs the T-step program fill / T times"
    if a.ro_steps_phys_cli:
        a.ro_steps_phys = a.ro_steps_phys_cli
    a.deadline = time.perf_counter() + a.budget_s
    out = Path(a.out or ROOT / ("out" if a.quick else "results"))
    print("device:", device_info(), flush=True)
    for part in a.parts.split(","):
        t0 = time.perf_counter()
        try:
            if part == "gp":
                res = bench_gp(a)
            elif part == "env":
                res = bench_env(a, "c")
            elif part == "warp":
                res = bench_env(a, "warp")
            elif part == "rollout":
                res = bench_rollout(a)
            elif part == "sweep":
                res = bench_sweep(a)
            else:
                raise SystemExit(f"--parts: unknown part {part!r}; choose from gp,env,warp,rollout,sweep")
        except SystemExit:
            raise
        except Exception as e:  # noqa: BLE001  (keep going: the device call is precious)
            traceback.print_exc()
            res = {"error": f"{type(e).__name__}: {e}"}
        res["part_wall_s"] = time.perf_counter() - t0
        save(out, part if part != "env" else "env_c", a.quick, res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
