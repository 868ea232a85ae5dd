"""FO-GPR speed and drift benchmark: prints tables, saves benchmarks/results/gp.json.

Usage:
  python benchmarks/bench_gp.py            # full run
  python benchmarks/bench_gp.py --quick    # small sizes, few reps (a smoke run, benchmarks/out/)
  options: --mjx-flags (keep XLA's MJX CPU flag), --async-dispatch (keep JAX's asynchronous
  CPU dispatch; off by default, as the README's robot loop), --cpu N (CPU to pin to)

One CPU thread: the process is pinned to one CPU before JAX starts, so XLA's intra-op pool has
a single thread (XLA_FLAGS has no thread-count flag: ``intra_op_parallelism_threads=1`` there
is ignored, and XLA split elementwise loops over the 2 cores), and BLAS gets one thread.
XLA's MJX CPU flag (added by ``fogpr_jax.setup()``) selects older loop emitters that run
FO-GPR's rank-2 pass ~2x slower; no MJX runs here, so it is off unless ``--mjx-flags``.
Timings are medians over interleaved repeats; the numpy/scipy ratio is measured in the same
rounds as FO-GPR, with the floor of a per-call step beside it (calls that only donate A_inv,
read it, and write a rank-2 update of it: what any exact per-call update + predict must pay).
Not a test: timings depend on the machine; the JSON records machine, versions and load.
"""

from __future__ import annotations

import argparse
import os


def _args():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, few reps")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/gp.json; "
                                                "--quick: benchmarks/out/gp_quick.json)")
    ap.add_argument("--mjx-flags", action="store_true", help="keep XLA's MJX CPU flag")
    ap.add_argument("--async-dispatch", action="store_true",
                    help="keep JAX's asynchronous CPU dispatch (default here: off, as the README's robot loop)")
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: the last allowed)")
    return ap.parse_args()


ARGS = _args() if __name__ == "__main__" else argparse.Namespace(quick=True, out=None, mjx_flags=True, cpu=None,
                                                                async_dispatch=True)
if __name__ == "__main__":
    _allowed = sorted(os.sched_getaffinity(0))
    CPU = _allowed[-1] if ARGS.cpu is None else ARGS.cpu
    os.sched_setaffinity(0, {CPU})
else:
    CPU = None
os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false").strip()
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import time

import fogpr_jax

fogpr_jax.setup(x64=True, mjx_cpu_flags=ARGS.mjx_flags)

import jax

if __name__ == "__main__" and not ARGS.async_dispatch:
    jax.config.update("jax_cpu_enable_async_dispatch", False)  # per-call rows: as a robot loop
import jax.numpy as jnp
import numpy as np
import scipy.linalg
from _harness import interleaved, out_path, timeit, write_json

from fogpr_jax import gp
from fogpr_jax.gp.fast import device_params
from fogpr_jax.gp.synthetic import smooth_stream as stream

P = 6


def best_of(f, reps):
    """Median wall time of ``f()`` over ``reps`` runs (f must block; callers warm it up)."""
    return timeit(f, reps=reps, warmup=0).median


def rounds(fs: dict, reps: int, per: dict):
    """Interleaved repeats of ``fs[k]()`` (each does ``per[k]`` steps): {k: [µs per step]}."""
    return {k: [1e6 * t for t in r.wall] for k, r in interleaved(fs, reps, per).items()}


def step_fn(model, fused=False):
    def step(state, params, dx, dp, xq):
        if fused:  # gp.update_predict: the model's fused form where it has one
            return gp.update_predict(model, state, params, dx, dp, xq)
        state = model.update(state, params, dx, dp)
        return state, model.predict(state, params, xq)

    return step


def scan_fn(model, fused=False):
    """jit(scan(update + predict)); params are an argument (as in a rollout), not constants."""
    step = step_fn(model, fused)

    @jax.jit
    def run(state, params, X, Y):
        def body(s, xy):
            s, (m, v) = step(s, params, xy[0], xy[1], xy[0])
            return s, m[0] + v

        return jax.lax.scan(body, state, (X, Y))

    return run


def device(params):
    return device_params(params, jnp.float64)


def warm_state(model, params, X, Y, n_fill):
    run = scan_fn(model)
    s, _ = run(model.init(params), device(params), X[:n_fill], Y[:n_fill])
    return jax.block_until_ready(s)


def time_scan(model, params, X, Y, n_fill, T, reps, fused=False):
    """µs per update+predict inside lax.scan, on a full model (replacement regime)."""
    run = scan_fn(model, fused)
    s = warm_state(model, params, X, Y, n_fill)
    Xs, Ys = jnp.asarray(X[n_fill:n_fill + T]), jnp.asarray(Y[n_fill:n_fill + T])
    p = device(params)
    jax.block_until_ready(run(s, p, Xs, Ys))
    return 1e6 * best_of(lambda: jax.block_until_ready(run(s, p, Xs, Ys)), reps) / T


def call_fns(model, params, X, Y, n_fill, T):
    """Per-step callables (each runs T steps, one Python call per step, the result fetched):
    ``fast`` (gp.fast: params once, packed state donated, model specialised), ``jit``
    (``jax.jit(update_predict, donate_argnums=0)`` on the plain state, params as device
    arrays) and ``two_calls`` (``model.update`` then ``model.predict``, Python-float params)."""
    s = warm_state(model, params, X, Y, n_fill)
    Xs = [jnp.asarray(x) for x in X[n_fill:n_fill + T]]
    Ys = [jnp.asarray(y) for y in Y[n_fill:n_fill + T]]
    fm = gp.fast(model)
    fp = fm.params(params)
    jit_step = jax.jit(step_fn(model, fused=True), donate_argnums=0)
    dp = device(params)
    box = {"fast": fm.pack(s, fp), "jit": jax.tree_util.tree_map(jnp.copy, s),
           "two": jax.tree_util.tree_map(jnp.copy, s)}

    def f_fast():
        st = box["fast"]
        for x, y in zip(Xs, Ys):
            st, (m, _) = fm.update_predict(st, fp, x, y, x)
            np.asarray(m)
        box["fast"] = st

    def f_jit():
        st = box["jit"]
        for x, y in zip(Xs, Ys):
            st, (m, _) = jit_step(st, dp, x, y, x)
            np.asarray(m)
        box["jit"] = st

    def f_two():
        st = box["two"]
        for x, y in zip(Xs, Ys):
            st = model.update(st, params, x, y)
            m, _ = model.predict(st, params, x)
            np.asarray(m)
        box["two"] = st

    for f in (f_fast, f_jit, f_two):
        f()
    return {"fast": f_fast, "jit": f_jit, "two_calls": f_two}


def time_calls(model, params, X, Y, n_fill, T, reps):
    fs = call_fns(model, params, X, Y, n_fill, T)
    res = rounds(fs, reps, {k: T for k in fs})
    return {k: float(np.median(v)) for k, v in res.items()}


def numpy_refit(X, Y, xq, sigma_rbf=0.6, sigma_n=1e-3):
    """numpy/scipy reference step: build A, Cholesky, solve, predict (O(N³))."""
    sq = np.sum(X * X, 1)
    A = np.exp(-(sq[:, None] + sq[None] - 2 * X @ X.T) / (2 * sigma_rbf**2))
    A[np.diag_indices_from(A)] += sigma_n**2
    c = scipy.linalg.cho_factor(A, lower=True, check_finite=False)
    alpha = scipy.linalg.cho_solve(c, Y, check_finite=False)
    k = np.exp(-np.sum((X - xq) ** 2, 1) / (2 * sigma_rbf**2))
    return k @ alpha, 1 - k @ scipy.linalg.cho_solve(c, k, check_finite=False)


def time_numpy(X, Y, N, T, reps):
    def f():
        for t in range(T):
            numpy_refit(X[t:t + N], Y[t:t + N], X[t + N])

    f()
    return 1e6 * best_of(f, reps) / T


def time_vmap(model, params, X, Y, B, reps):
    """µs per vmapped update+predict step of B independent full models (one jitted call).

    The model is specialised to the params (no adaptation branch): with the branch compiled
    in, its scratch memory (~7 MB per model at M = 300) is allocated for all B models.
    """
    model = model.specialize(params)
    step = jax.vmap(step_fn(model), in_axes=(0, None, 0, 0, 0))
    step = jax.jit(step, donate_argnums=0)
    M = model_capacity(model, params)
    s = warm_state(model, params, X, Y, M)
    states = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (B,) + a.shape).copy(), s)
    r = np.random.default_rng(1)
    dxs = jnp.asarray(X[M] + 0.01 * r.normal(size=(B, X.shape[1])))
    dps = jnp.asarray(np.broadcast_to(Y[M], (B, Y.shape[1])).copy())
    p = device(params)
    states, out = step(states, p, dxs, dps, dxs)
    jax.block_until_ready(out)
    box = [states]

    def f():
        box[0], out = step(box[0], p, dxs, dps, dxs)
        jax.block_until_ready(out)

    t = best_of(f, reps)
    box.clear()  # the B states: free them before the next B
    return 1e6 * t


def model_capacity(model, params):
    return int(params.capacity) if model.name == "fogpr" else 10**9


def drift(replacement, checkpoints, M=300, d=6):
    """Relative error of the predicted mean vs a float64 solve on the stored points."""
    model = gp.fogpr(max_capacity=M, dim_x=d, dim_y=P, replacement=replacement)
    params = gp.GPParams(capacity=M)
    n_total = M + max(checkpoints)
    X, Y = stream(n_total + 1, d)

    @jax.jit
    def run(s, X, Y):
        return jax.lax.scan(lambda s, xy: (model.update(s, p, *xy), None), s, (X, Y))[0]

    p = device(params)

    s = run(model.init(params), jnp.asarray(X[:M]), jnp.asarray(Y[:M]))
    done, out = 0, {}
    for c in sorted(checkpoints):
        s = run(s, jnp.asarray(X[M + done:M + c]), jnp.asarray(Y[M + done:M + c]))
        done = c
        xq = X[M + c - 1] + 0.02
        mean, _ = model.predict(s, params, xq)
        m = np.asarray(s.mask)
        Xs, Ys, W = np.asarray(s.X)[m], np.asarray(s.Y)[m], np.asarray(s.W)
        A = np.exp(-((Xs[:, None] - Xs[None]) ** 2).sum(-1) / (2 * 0.6**2)) + 1e-6 * np.eye(len(Xs))
        k = np.exp(-((Xs - xq) ** 2).sum(-1) / (2 * 0.6**2))
        exact = W @ xq + k @ np.linalg.solve(A, Ys - Xs @ W.T)
        out[c] = {"rel_err": float(np.linalg.norm(np.asarray(mean) - exact) / np.linalg.norm(exact)),
                  "n_guard": int(s.n_guard)}
    return out


def ratio_vs_numpy(reps, T=100, N=300, d=6):
    """FO-GPR update + predict per call (gp.fast) and in a scan vs a numpy/scipy refit +
    predict at N = M = 300, interleaved in the same rounds: {name: µs}, per-round ratios."""
    X, Y = stream(N + T + 10, d)
    params = gp.GPParams(capacity=N)
    model = gp.fogpr(max_capacity=N, dim_x=d, dim_y=P)
    fast_fn = call_fns(model, params, X, Y, N, T)["fast"]
    run = scan_fn(model, fused=True)
    s = warm_state(model, params, X, Y, N)
    Xs, Ys, p = jnp.asarray(X[N:N + T]), jnp.asarray(Y[N:N + T]), device(params)
    jax.block_until_ready(run(s, p, Xs, Ys))
    Tn = 10

    def numpy_fn():
        for t in range(Tn):
            numpy_refit(X[t:t + N], Y[t:t + N], X[t + N])

    numpy_fn()
    fs = {"fogpr_fast_call": fast_fn, "fogpr_fused_scan": lambda: jax.block_until_ready(run(s, p, Xs, Ys)),
          "numpy_refit": numpy_fn, **floor_fns(s.A_inv, Xs, T)}
    res = rounds(fs, reps, {"numpy_refit": Tn, **{k: T for k in fs if k != "numpy_refit"}})
    out = {k: float(np.median(v)) for k, v in res.items()}
    n = np.asarray(res["numpy_refit"])
    out["ratio_per_call"] = float(np.median(n / np.asarray(res["fogpr_fast_call"])))
    out["ratio_scan"] = float(np.median(n / np.asarray(res["fogpr_fused_scan"])))
    # The most any per-call update + predict of this form could reach: the refit over the
    # floor call's time (dispatch + one read + one read-write pass of A_inv, nothing else).
    out["ratio_bound_per_call"] = float(np.median(n / np.asarray(res["floor_read_write_call"])))
    return out


def floor_fns(A_inv, Xs, T):
    """Per-step callables for the floor of a per-call FO-GPR step (M = A_inv's size), each
    donating A_inv and a small buffer and fetching a small result per call, as ``gp.fast``:

    - ``floor_empty_call``: nothing computed (the dispatch of a donated call);
    - ``floor_read_call``: one (2, M)·(M, M) read of A_inv (``fogpr._matvec2``, the fused
      step's A_inv b and A_inv k_*);
    - ``floor_read_write_call``: that read, then the rank-2 update pass over A_inv
      (``fogpr._rank_update``): what the fused update + predict cannot do without;
    - ``passes_in_scan``: the same two passes in a ``lax.scan`` (what of the fused scan step
      is A_inv work).
    """
    from fogpr_jax.gp.fogpr import _matvec2, _rank_update

    M = A_inv.shape[0]
    reps = -(-M // Xs[0].shape[0])
    vec = lambda x: jnp.tile(x, reps)[:M]  # noqa: E731  (an (M,) vector from the input)

    def passes(A, x, write):
        V = jnp.stack([vec(x), vec(x[::-1])])
        AV = _matvec2(A, V.T).T
        if write:
            A = _rank_update(A, AV[0, 0] == AV[0, 0], (1e-9 * AV[0], V[0]), (1e-9 * AV[1], V[1]))
        return A, jnp.sum(AV * AV)  # every entry of the read is used (none sliced away)

    def call(write):
        def fn(A, b, x):
            A_new, used = passes(A, x, write)
            return A_new, b + used
        return fn

    calls = {"floor_empty_call": lambda A, b, x: (A, b + x[0]),
             "floor_read_call": call(False), "floor_read_write_call": call(True)}
    box = {k: [jnp.copy(A_inv), jnp.zeros(8, A_inv.dtype)] for k in calls}
    fs = {}
    for k, fn in calls.items():
        f = jax.jit(fn, donate_argnums=(0, 1))

        def run_calls(k=k, f=f):
            A, b = box[k]
            for x in Xs[:T]:
                A, b = f(A, b, x)
                np.asarray(b)
            box[k] = [A, b]

        run_calls()
        fs[k] = run_calls

    @jax.jit
    def scan_passes(A, X):
        return jax.lax.scan(lambda A, x: passes(A, x, True), A, X)

    Xarr = jnp.stack(Xs[:T])
    jax.block_until_ready(scan_passes(A_inv, Xarr))
    fs["passes_in_scan"] = lambda: jax.block_until_ready(scan_passes(A_inv, Xarr))
    return fs


def main():
    args = ARGS
    q = args.quick
    reps = 3 if q else 9
    T = 200 if q else 2000
    M = 300
    dims = (6,) if q else (4, 6, 135)
    Ns = (50, 300) if q else (50, 100, 300, 700, 1500)
    Bs = (8, 64) if q else (64, 512, 4096)
    drift_at = (100, 1000) if q else (100, 1000, 10_000, 100_000)
    params = gp.GPParams(capacity=M)
    res = {"fogpr": {}, "standard_gpr": {}, "numpy_refit": {}, "vmap": {}, "drift": {}}

    print(f"FO-GPR per step (update+predict), M={M}, p={P}, float64, 1 thread, µs (medians)")
    print("scan: update then predict; fused: gp.update_predict (one read of A_inv fewer);")
    print("fast call: gp.fast (params once, packed state donated); jit call: jax.jit with the state")
    print("donated, params as arrays; 2 calls: model.update then model.predict, Python floats")
    print(f"{'model':>14} {'d':>4} {'scan':>7} {'fused scan':>10} {'fast call':>9} {'jit call':>9} "
          f"{'2 calls':>8}")
    for d in dims:
        X, Y = stream(M + T + 10, d)
        for rep in ("stable", "rank2"):
            model = gp.fogpr(max_capacity=M, dim_x=d, dim_y=P, replacement=rep)
            ts = time_scan(model, params, X, Y, M, T, reps)
            tf = time_scan(model, params, X, Y, M, T, reps, fused=True)
            tc = time_calls(model, params, X, Y, M, min(T, 300), reps)
            res["fogpr"][f"{rep}_d{d}"] = {"scan_us": ts, "fused_scan_us": tf, "call_us": tc["fast"],
                                           "jit_call_us": tc["jit"], "two_calls_us": tc["two_calls"],
                                           "d": d, "M": M}
            print(f"{'fogpr-' + rep:>14} {d:>4} {ts:7.1f} {tf:10.1f} {tc['fast']:9.1f} {tc['jit']:9.1f} "
                  f"{tc['two_calls']:8.1f}")

    print("\nFO-GPR (stable, d=6, M=300) vs a numpy/scipy refit + predict at N=300, same rounds")
    r = ratio_vs_numpy(reps, T=50 if q else 100)
    res["vs_numpy_N300"] = r
    res["speedup_vs_numpy_N300"] = r["ratio_scan"]
    res["speedup_vs_numpy_N300_per_call"] = r["ratio_per_call"]
    print(f"numpy {r['numpy_refit']:.0f} µs; FO-GPR per call {r['fogpr_fast_call']:.1f} µs "
          f"({r['ratio_per_call']:.1f}x), in a scan {r['fogpr_fused_scan']:.1f} µs ({r['ratio_scan']:.1f}x)")
    print(f"floor of a per-call step (donated A_inv, a result fetched), µs: empty "
          f"{r['floor_empty_call']:.1f}, one read of A_inv {r['floor_read_call']:.1f}, "
          f"read + rank-2 write {r['floor_read_write_call']:.1f} "
          f"(numpy over it: {r['ratio_bound_per_call']:.1f}x); "
          f"the two passes in a scan {r['passes_in_scan']:.1f}")

    print("\nStandard GPR (Cholesky refit every step) vs numpy/scipy, d=6")
    print(f"{'N':>6} {'jax scan µs':>12} {'numpy µs':>10}")
    for N in Ns:
        Tn = max(3, min(T, int(3e8 / N**3)))
        X, Y = stream(N + Tn + 10, 6)
        model = gp.standard_gpr(max_points=N, dim_x=6, dim_y=P)
        ts = time_scan(model, params, X, Y, N, Tn, reps)
        tn = time_numpy(X, Y, N, Tn, reps)
        res["standard_gpr"][N] = {"scan_us": ts, "steps": Tn}
        res["numpy_refit"][N] = {"us": tn, "steps": Tn}
        print(f"{N:>6} {ts:12.1f} {tn:10.1f}")

    print(f"\nvmapped FO-GPR (stable), M={M}, d=6: one jitted call per batch step")
    print(f"{'B':>6} {'µs / batch step':>16} {'µs / model step':>16}")
    X, Y = stream(M + 10, 6)
    model = gp.fogpr(max_capacity=M, dim_x=6, dim_y=P)
    for B in Bs:
        tb = time_vmap(model, params, X, Y, B, reps)
        res["vmap"][B] = {"batch_us": tb, "per_model_us": tb / B}
        print(f"{B:>6} {tb:16.1f} {tb / B:16.2f}")

    print("\nDrift: relative error of the mean vs exact GP after n replacements (M=300, d=6, σ_n=1e-3)")
    print(f"{'variant':>8} " + " ".join(f"{n:>10}" for n in drift_at))
    for rep in ("stable", "rank2"):
        res["drift"][rep] = drift(rep, drift_at)
        print(f"{rep:>8} " + " ".join(f"{res['drift'][rep][n]['rel_err']:10.1e}" for n in drift_at))

    res["meta"] = {
        "quick": q, "cpu_pinned": CPU, "xla_flags": os.environ.get("XLA_FLAGS"), "mjx_flags": args.mjx_flags,
        "async_dispatch": bool(jax.config.read("jax_cpu_enable_async_dispatch")),
        "loadavg": os.getloadavg(), "time": time.strftime("%Y-%m-%d %H:%M:%S"), "reps": reps,
        "note": "medians over interleaved repeats; params are scan arguments (not constants); "
                "fogpr[].call_us is the fast per-call path (gp.fast); speedup_vs_numpy_N300 is the "
                "fused scan, _per_call the fast call, both in the same rounds as numpy",
    }
    out = write_json(args.out or out_path("gp", q), res)
    print(f"saved {out}")


if __name__ == "__main__":
    main()
