"""Controller latency per camera frame: the servo step and the whole cycle, per call and in a scan.

What a robot loop pays per frame, on one CPU thread (the process is pinned to one CPU before
JAX starts, so XLA's thread pool has one thread; OpenBLAS gets one thread too):

- controller step (learn + predict + sample) for FO-GPR (M = 300), standard GPR (N = 300) and
  the linear model at d = 4, 6, 135 (d = 6 also with the replacement forms):
    ``readme``: ``jax.jit(ctrl.step)`` with params as Python floats and ``jax.random.split`` in
      Python (the usage the README showed before the fast path),
    ``fast``: ``control.robot_loop(ctrl).step`` (params converted once, state packed and
      donated, key in the state, model specialised),
    ``scan``: ``ctrl.step`` inside ``jax.lax.scan``, params passed as arguments (as a rollout),
    ``one_kernel``: ``control.robot_loop(ctrl).step`` in a second process started with XLA's
      small-loop threshold raised (``fogpr_jax.setup(one_kernel_loops=True)``), so that the
      step compiles into one kernel; the threshold applies to the whole process (it changes
      how the scan compiles: ~1.5x slower there), hence the worker process, pinned to the same
      CPU and run in the same rounds (``--no-one-kernel``: without it).
- whole cycle (observed points -> tracker -> features -> controller -> command) per task at the
  scene's number of feedback points and at N = 1000: ``control.robot_cycle(...).step`` with and
  without the tracker (float32 and float64 sensing), the same pieces as three separate jitted
  calls, and the cycle inside a scan; for a spec with neighbourhoods (the towel's FPFH) also the
  float32 cycle with the dense neighbour search (``Neighbourhood(search="dense")``, the search
  before the sorted one), in the same rounds.

Every variant runs interleaved in rounds (each round: ``T`` calls of each); a variant's number
is the median over rounds of its mean wall time per call, with the result fetched to the host
(``np.asarray(dp)``) after every call as a robot would. CPU time (process) is recorded too: on
a shared machine it excludes the time other processes held the core. Ratios are per round, then
the median.

XLA's MJX CPU flag (``--xla_cpu_use_fusion_emitters=false``, added by ``fogpr_jax.setup()``)
selects older loop emitters that run FO-GPR's rank-2 pass ~2x slower; a robot loop has no MJX
in it, so it is off here unless ``--mjx-flags``. JAX's asynchronous CPU dispatch is off unless
``--async-dispatch`` (the README's robot-loop section sets both the same way).

Usage:
  python benchmarks/bench_controller.py [--quick] [--mjx-flags] [--async-dispatch] [--cpu N]
                                        [--only controller,cycle] [--tasks towel_folding,...]
Prints tables; saves benchmarks/results/controller.json (``--quick``: benchmarks/out/).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import resource
import subprocess
import sys
import time

import fogpr_jax  # cheap: JAX loads later, after the CPU pin and the flags below


def _args():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small sizes, few rounds (smoke run)")
    ap.add_argument("--mjx-flags", action="store_true", help="keep XLA's MJX CPU flag (older emitters)")
    ap.add_argument("--async-dispatch", action="store_true",
                    help="keep JAX's asynchronous CPU dispatch (default here: off, as the README's robot loop)")
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: the last allowed)")
    ap.add_argument("--rounds", type=int, default=None)
    ap.add_argument("--only", default="", help="comma list: controller, cycle (default both)")
    ap.add_argument("--tasks", default="", help="comma list of cycle tasks (default all four)")
    ap.add_argument("--out", default=None, help="JSON path")
    ap.add_argument("--no-one-kernel", action="store_true", help="skip the one-kernel worker process")
    ap.add_argument("--one-kernel-worker", nargs=5, default=None, help=argparse.SUPPRESS,
                    metavar=("KIND", "D", "M", "T", "REPLACEMENT"))
    return ap.parse_args()


ARGS = _args() if __name__ == "__main__" else None


def _pin(cpu):
    """Pin the process to one CPU before JAX starts: XLA's intra-op pool then has one thread
    (XLA_FLAGS has no thread-count flag; the pool follows the affinity)."""
    allowed = sorted(os.sched_getaffinity(0))
    cpu = allowed[-1] if cpu is None else cpu
    os.sched_setaffinity(0, {cpu})
    return cpu


if ARGS is not None:
    CPU = _pin(ARGS.cpu)
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()
    for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_v, "1")
    fogpr_jax.setup(x64=True, mjx_cpu_flags=ARGS.mjx_flags, one_kernel_loops=ARGS.one_kernel_worker is not None)

import jax

if ARGS is not None and not ARGS.async_dispatch:
    # A robot loop fetches each command at once: run each call on the calling thread. (Async
    # dispatch hands it to a worker thread: on one pinned CPU that is ~40 µs of switching.)
    jax.config.update("jax_cpu_enable_async_dispatch", False)
import jax.numpy as jnp
import numpy as np
from _harness import interleaved, out_path, write_json

from fogpr_jax import control, features, gp
from fogpr_jax.sim import scenes

P = 6  # two grippers


def _timed_rounds(variants: dict, rounds: int):
    """{name: (wall_us, cpu_us) per call per round} for callables ``f() -> n_calls``, interleaved,
    after one warm-up call of each."""
    calls = {k: f() for k, f in variants.items()}
    res = interleaved(variants, rounds, calls)
    return {k: ([1e6 * t for t in r.wall], [1e6 * t for t in r.cpu]) for k, r in res.items()}


def _summary(res: dict, ref: str) -> dict:
    rows = {}
    for k, (wall, cpu) in res.items():
        rows[k] = {"wall_us": float(np.median(wall)), "cpu_us": float(np.median(cpu)),
                   "wall_min_us": float(np.min(wall))}
        if ref in res and k != ref:
            rows[k]["ratio_to_" + ref] = float(np.median(np.asarray(wall) / np.asarray(res[ref][0])))
            rows[k]["cpu_ratio_to_" + ref] = float(np.median(np.asarray(cpu) / np.asarray(res[ref][1])))
    return rows


def _features_walk(T, d, seed):
    """A slow random walk of features (the controller's x), step ~2 mm / unit."""
    r = np.random.default_rng(seed)
    return np.cumsum(0.002 * r.normal(size=(T, d)), axis=0)


# --------------------------------------------------------------------------------------------
# Controller step


def _model(kind, d, M, replacement="stable"):
    if kind == "fogpr":
        return gp.fogpr(max_capacity=M, dim_x=d, dim_y=P, replacement=replacement)
    if kind == "standard_gpr":
        return gp.standard_gpr(max_points=M, dim_x=d, dim_y=P)
    return gp.linear(dim_x=d, dim_y=P, normalized=True)


def _switches() -> int:
    """Context switches of this process so far (voluntary + involuntary)."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_nvcsw + ru.ru_nivcsw


def _counted(f, T, counts):
    """``f`` that also appends its context switches per call to ``counts``."""
    def g():
        c0 = _switches()
        n = f()
        counts.append((_switches() - c0) / T)
        return n
    return g


def _step_case(kind, d, M, T, replacement):
    """The controller, params, a model holding M points and the feature stream of a row."""
    model = _model(kind, d, M, replacement)
    ctrl = control.servo(model, 2)
    params = control.ServoParams(gp.GPParams(capacity=max(M, 1)), control.ControlParams())
    xs = _features_walk(M + 10 + T, d, seed=d)
    xg = jnp.asarray(xs[-1] + 0.01)
    keys = jax.random.split(jax.random.PRNGKey(0), M + 10 + T)
    p_arr = jax.tree_util.tree_map(jnp.asarray, params)

    @jax.jit
    def scan(s, p, X, K):
        return jax.lax.scan(lambda c, a: ctrl.step(c, p, a[0], xg, a[1]), s, (X, K))

    # a model holding M points (a full buffer: replacement regime)
    s_full, _ = scan(ctrl.init(params), p_arr, jnp.asarray(xs[:M + 10]), keys[:M + 10])
    X = jnp.asarray(xs[M + 10:])
    X_np = [np.asarray(x) for x in xs[M + 10:]]
    K = keys[M + 10:]
    jax.block_until_ready(scan(s_full, p_arr, X, K))
    return ctrl, params, p_arr, scan, s_full, X, X_np, K, xg


def _per_call(ctrl, params, s_full, X_np, xg, T):
    """``T`` calls of ``control.robot_loop(ctrl).step``, the command fetched after each."""
    loop = control.robot_loop(ctrl)
    lp = loop.params(params)
    box = [loop.pack(control.LoopState(s_full, jax.random.PRNGKey(1)), lp)]

    def fast():
        s = box[0]
        for i in range(T):
            s, dp = loop.step(s, lp, X_np[i], xg)
            np.asarray(dp)
        box[0] = s
        return T

    return fast, loop


def _one_kernel_worker(kind, d, M, T, replacement):
    """Serve ``run`` lines on stdin: ``T`` calls of the one-kernel step, then one reply line
    ``wall_us cpu_us switches`` per call (this process has the raised small-loop threshold)."""
    ctrl, params, _, _, s_full, _, X_np, _, xg = _step_case(kind, d, M, T, replacement)
    fast, loop = _per_call(ctrl, params, s_full, X_np, xg, T)
    assert loop._c.one_kernel
    fast()
    print("ready", flush=True)
    for line in sys.stdin:
        if line.strip() != "run":
            break
        c0, t0, p0 = _switches(), time.perf_counter(), time.process_time()
        fast()
        t1, p1 = time.perf_counter(), time.process_time()
        print(f"{1e6 * (t1 - t0) / T} {1e6 * (p1 - p0) / T} {(_switches() - c0) / T}", flush=True)


class _Worker:
    """The one-kernel variant of a row, served by a second process on the same CPU."""

    def __init__(self, kind, d, M, T, replacement):
        cmd = [sys.executable, os.path.abspath(__file__), "--cpu", str(CPU), "--one-kernel-worker",
               kind, str(d), str(M), str(T), replacement]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        if self.proc.stdout.readline().strip() != "ready":
            raise RuntimeError("the one-kernel worker did not start: " + " ".join(cmd))
        self.T, self.wall, self.cpu, self.switches = T, [], [], []

    def __call__(self):
        self.proc.stdin.write("run\n")
        self.proc.stdin.flush()
        wall, cpu, sw = map(float, self.proc.stdout.readline().split())
        self.wall.append(wall), self.cpu.append(cpu), self.switches.append(sw)
        return self.T

    def close(self):
        self.proc.stdin.write("quit\n")
        self.proc.stdin.close()
        self.proc.wait(timeout=60)


def bench_step(kind, d, M, T, rounds, replacement="stable", one_kernel=True):
    ctrl, params, p_arr, scan, s_full, X, X_np, K, xg = _step_case(kind, d, M, T, replacement)
    readme_step = jax.jit(ctrl.step)
    fast, _ = _per_call(ctrl, params, s_full, X_np, xg, T)
    box = {"readme": (s_full, jax.random.PRNGKey(1))}

    def readme():
        s, key = box["readme"]
        for i in range(T):
            key, k = jax.random.split(key)
            s, dp = readme_step(s, params, X_np[i], xg, k)
            np.asarray(dp)
        box["readme"] = (s, key)
        return T

    def in_scan():
        jax.block_until_ready(scan(s_full, p_arr, X, K))
        return T

    counts = {"readme": [], "fast": [], "scan": []}
    variants = {"readme": _counted(readme, T, counts["readme"]), "fast": _counted(fast, T, counts["fast"]),
                "scan": _counted(in_scan, T, counts["scan"])}
    worker = _Worker(kind, d, M, T, replacement) if one_kernel else None
    if worker is not None:
        variants["one_kernel"] = worker
    try:
        rounds_res = _timed_rounds(variants, rounds)
    finally:
        if worker is not None:
            worker.close()
    for k in counts:  # the warm-up call of _timed_rounds is not a round
        counts[k] = counts[k][1:]
    if worker is not None:  # the worker's own clock (the parent's adds the pipe)
        rounds_res["one_kernel"] = (worker.wall[1:], worker.cpu[1:])
        counts["one_kernel"] = worker.switches[1:]
    res = _summary(rounds_res, "scan")
    for k, c in counts.items():
        res[k]["switches_per_call"] = float(np.median(c))
    return {"kind": kind, "replacement": replacement if kind == "fogpr" else None, "d": d, "M": M,
            "per_call_us": res["fast"]["wall_us"], "in_scan_us": res["scan"]["wall_us"],
            "one_kernel_us": res["one_kernel"]["wall_us"] if worker is not None else None,
            "rate_hz": 1e6 / res["fast"]["wall_us"], "variants": res}


# --------------------------------------------------------------------------------------------
# Whole cycle


def _spec(task, n):
    if task == "rolled_towel":
        return features.make_spec("rolled_towel", pair=(0, n - 1))
    if task == "plastic_sheet":
        return features.make_spec("plastic_sheet", point=n // 2)
    if task == "peg_in_hole":
        return features.make_spec("peg_in_hole", points=(0, n - 1))
    return features.make_spec("towel_folding")


def _scene_points(task):
    """Feedback points of the task's scene (sim/scenes.py): n_feedback; towel folding's row is the
    paper's 135-D histogram (``_spec``) of every vertex of its towel (the scene's own feature is
    three flap points)."""
    name = "peg_in_hole_stretchable" if task == "peg_in_hole" else task
    cfg = scenes.default_config(name)
    if task == "towel_folding":
        return int(np.prod(cfg.count))
    return int(cfg.n_feedback or np.prod(cfg.count))


def _cloud_stream(n, T, seed):
    """(T, n, 3) float64 points of a sheet bending slowly (a few mm per frame), 1 mm noise."""
    r = np.random.default_rng(seed)
    side = int(np.ceil(np.sqrt(n)))
    u, v = np.meshgrid(np.linspace(-0.25, 0.25, side), np.linspace(-0.2, 0.2, side))
    u, v = u.ravel()[:n], v.ravel()[:n]
    out = np.empty((T, n, 3))
    for t in range(T):
        a = 0.2 * np.sin(0.02 * t)
        out[t] = np.stack([u, v, a * u * u + 0.05 * a * v], axis=1) + 1e-3 * r.normal(size=(n, 3))
    return out


def _dense_search(spec):
    """``spec`` with every neighbourhood searched densely, or None if it has none."""
    terms = tuple(dataclasses.replace(t, neighbourhood=dataclasses.replace(t.neighbourhood, search="dense"))
                  if hasattr(t, "neighbourhood") and t.neighbourhood.kind != "knn" else t for t in spec.terms)
    return None if terms == spec.terms else dataclasses.replace(spec, terms=terms)


def bench_cycle(task, n, T, rounds, M=300):
    spec = _spec(task, n)
    dense = _dense_search(spec)
    model = gp.fogpr(max_capacity=M, dim_x=spec.dim, dim_y=P)
    ctrl = control.servo(model, 2)
    params = control.ServoParams(gp.GPParams(capacity=M), control.ControlParams())
    tp = features.TrackerParams()
    n_fill = M + 10
    pts = _cloud_stream(n, n_fill + T, seed=n)
    seen = np.ones((n_fill + T, n), bool)
    pts_dev, seen_dev = jnp.asarray(pts), jnp.asarray(seen)
    x_goal = jnp.asarray(features.compute(spec, jnp.asarray(pts[-1] + 0.01), jnp.ones(n, bool))[0])
    variants, extra = {}, {}
    cases = [(d, t, spec, "") for d in (("f32", jnp.float32), ("f64", jnp.float64)) for t in (True, False)]
    if dense is not None and n >= 256:  # below 256 points the default search is the dense one
        cases.append((("f32", jnp.float32), True, dense, "_dense_search"))
    for (dtype_name, dtype), use_tracker, spec_v, suffix in cases:
        name = f"cycle_{dtype_name}" + ("" if use_tracker else "_no_tracker") + suffix
        cyc = control.robot_cycle(ctrl, spec_v, n, tracker=use_tracker, dtype=dtype)
        cp = cyc.params(params, tp)
        # fill the model in a scan of the same cycle (cycle_step), then time per call
        state0 = control.CycleState(ctrl.init(params), features.tracker_init(n, dtype), jax.random.PRNGKey(0))
        c_params = cp.unpack()

        @jax.jit
        def scan(s, p, P_, S_, use_tracker=use_tracker, spec_v=spec_v):
            return jax.lax.scan(lambda c, a: control.cycle_step(ctrl, spec_v, c, p, a[0], a[1], x_goal,
                                                               use_tracker), s, (P_, S_))

        P_fill = pts_dev[:n_fill].astype(dtype)
        s_full, _ = scan(state0, c_params, P_fill, seen_dev[:n_fill])
        P_run, S_run = pts_dev[n_fill:].astype(dtype), seen_dev[n_fill:]
        jax.block_until_ready(scan(s_full, c_params, P_run, S_run))
        frames = [np.asarray(p, dtype) for p in pts[n_fill:]]
        masks = [np.asarray(m) for m in seen[n_fill:]]
        box = [cyc.pack(s_full, cp)]

        def per_call(cyc=cyc, cp=cp, box=box, frames=frames, masks=masks):
            s = box[0]
            for i in range(T):
                s, dp = cyc.step(s, cp, frames[i], masks[i], x_goal)
                np.asarray(dp)
            box[0] = s
            return T

        def in_scan(scan=scan, s_full=s_full, c_params=c_params, P_run=P_run, S_run=S_run):
            jax.block_until_ready(scan(s_full, c_params, P_run, S_run))
            return T

        variants[name] = per_call
        if suffix:  # the dense search: per call only
            continue
        variants[name + "_scan"] = in_scan
        if dtype_name == "f32" and use_tracker:
            extra["pieces"] = _pieces(ctrl, spec, n, params, tp, s_full, frames, masks, x_goal, T)
    variants.update(extra)
    res = _summary(_timed_rounds(variants, rounds), "cycle_f32_scan")
    return {"task": task, "n_points": n, "dim_x": spec.dim, "M": M, "variants": res}


def _pieces(ctrl, spec, n, params, tp, s_full, frames, masks, x_goal, T):
    """The README's separate calls: jit(tracker_step), jit(features.compute), jit(ctrl.step)."""
    track = jax.jit(features.tracker_step)
    feat = jax.jit(features.compute, static_argnums=0)
    step = jax.jit(ctrl.step)
    box = [(s_full.servo, s_full.tracker, jax.random.PRNGKey(3))]

    def run():
        s, trk, key = box[0]
        for i in range(T):
            trk, est, fresh = track(trk, tp, frames[i], masks[i])
            x, valid = feat(spec, est, fresh)
            key, k = jax.random.split(key)
            s, dp = step(s, params, x, x_goal, k, valid)
            np.asarray(dp)
        box[0] = (s, trk, key)
        return T

    return run


# --------------------------------------------------------------------------------------------


def _print_steps(rows):
    print("\nController step, µs per call (median wall; CPU time in brackets), one CPU thread")
    print(f"{'model':>13} {'d':>4} {'M':>4} {'readme':>14} {'fast':>14} {'one_kernel':>14} {'in a scan':>14} "
          f"{'fast/scan':>10} {'1k/scan':>8} {'switches fast, 1k':>18}")
    for r in rows:
        v = r["variants"]
        name = r["kind"] + ("" if r["kind"] != "fogpr" or r["replacement"] == "stable" else "-" + r["replacement"])
        cell = lambda k: f"{v[k]['wall_us']:7.0f} ({v[k]['cpu_us']:4.0f})" if k in v else "—"
        ok = v.get("one_kernel")
        print(f"{name:>13} {r['d']:>4} {r['M']:>4} {cell('readme'):>14} {cell('fast'):>14} {cell('one_kernel'):>14} "
              f"{cell('scan'):>14} {v['fast']['ratio_to_scan']:>10.2f} "
              f"{ok['ratio_to_scan'] if ok else float('nan'):>8.2f} "
              f"{v['fast']['switches_per_call']:>9.2f}, {ok['switches_per_call'] if ok else float('nan'):.2f}")


def _print_cycles(rows):
    print("\nWhole cycle (points -> tracker -> features -> controller), µs per frame (median wall)")
    keys = ["cycle_f32", "cycle_f32_no_tracker", "cycle_f64", "cycle_f64_no_tracker", "pieces",
            "cycle_f32_scan", "cycle_f32_dense_search"]
    print(f"{'task':>14} {'N':>5} {'d':>4} " + " ".join(f"{k:>22}" for k in keys))
    for r in rows:
        v = r["variants"]
        print(f"{r['task']:>14} {r['n_points']:>5} {r['dim_x']:>4} "
              + " ".join(f"{v[k]['wall_us']:22.0f}" if k in v else f"{'—':>22}" for k in keys))


def main():
    a = ARGS
    if a.one_kernel_worker is not None:
        kind, d, M, T, rep = a.one_kernel_worker
        return _one_kernel_worker(kind, int(d), int(M), int(T), rep)
    q = a.quick
    rounds = a.rounds or (3 if q else 15)
    only = set(filter(None, a.only.split(","))) or {"controller", "cycle"}
    res = {"rows": [], "cycles": []}
    if "controller" in only:
        if q:
            cases = [("fogpr", 6, 60, "stable"), ("linear", 6, 1, "stable"), ("standard_gpr", 6, 30, "stable")]
        else:
            cases = [("fogpr", d, 300, "stable") for d in (4, 6, 135)] + [("fogpr", 6, 300, "rank2")]
            cases += [("standard_gpr", d, 300, "stable") for d in (4, 6, 135)]
            cases += [("linear", d, 1, "stable") for d in (4, 6, 135)]
        for kind, d, M, rep in cases:
            T = 20 if kind == "standard_gpr" else 100
            row = bench_step(kind, d, M, 10 if q else T, rounds, rep, one_kernel=not a.no_one_kernel)
            res["rows"].append(row)
            _print_steps([row])
    if "cycle" in only:
        tasks = ["rolled_towel", "plastic_sheet", "peg_in_hole", "towel_folding"]
        ns = {t: [_scene_points(t)] + ([] if q else [1000]) for t in tasks}
        if q:
            tasks = ["peg_in_hole", "towel_folding"]
        if a.tasks:
            unknown = set(a.tasks.split(",")) - set(ns)
            if unknown:
                raise SystemExit(f"--tasks: unknown {sorted(unknown)}; choose from {sorted(ns)}")
            tasks = a.tasks.split(",")
        for t in tasks:
            for n in ns[t]:
                row = bench_cycle(t, n, 5 if q else 40, rounds, M=60 if q else 300)
                res["cycles"].append(row)
                _print_cycles([row])
    if res["rows"]:
        _print_steps(res["rows"])
    if res["cycles"]:
        _print_cycles(res["cycles"])
    res["meta"] = {
        "quick": q, "cpu_pinned": CPU, "xla_flags": os.environ.get("XLA_FLAGS"), "mjx_flags": a.mjx_flags,
        "async_dispatch": bool(jax.config.read("jax_cpu_enable_async_dispatch")),
        "loadavg": os.getloadavg(), "time": time.strftime("%Y-%m-%d %H:%M:%S"), "rounds": rounds,
        "note": "rows[].per_call_us: the fast path (control.robot_loop); variants: readme "
                "(jax.jit(ctrl.step), Python-float params), fast, scan (params as arguments), "
                "one_kernel (control.robot_loop in a worker process on the same CPU with "
                "setup(one_kernel_loops=True), its own clock, same rounds; rows[].one_kernel_us); "
                "switches_per_call: context switches (getrusage, voluntary + involuntary); "
                "wall_us = median over interleaved rounds of the mean wall time per call, result "
                "fetched to the host after each call; cpu_us: process CPU time; ratios per round."}
    out = write_json(a.out or out_path("controller", q), res)
    print("saved", out)


if __name__ == "__main__":
    sys.exit(main())
