"""Cost of online hyperparameters (gp.hyper) per FO-GPR control step: prints a table, saves
benchmarks/results/hyper[_quick].json.

Usage:
  python benchmarks/bench_hyper.py            # M = 300, d = 6
  python benchmarks/bench_hyper.py --quick    # fewer steps and reps (a smoke run)

One CPU thread (XLA and OpenBLAS: bench_gp sets the flags before JAX starts). A control step is
update + predict inside ``lax.scan`` on a full model (replacement regime); with K > 0 the
adaptation cost is amortised over the K steps between adaptations (T is a multiple of K).
Rows: "fixed" is the graph with the adaptation branch compiled out (the step before online
hyperparameters existed), K = 0 the same model with adaptation off at runtime. The vmap table
also times a plain ``lax.cond`` trigger, which vmap turns into a select.
Not a test: timings depend on the machine; the JSON records machine, versions and load.
"""

from __future__ import annotations

import argparse
import contextlib
import os

import bench_gp  # noqa: F401  (sets the one-thread flags and fogpr_jax.setup before JAX starts)
import jax
import jax.numpy as jnp
import numpy as np
from _harness import out_path, write_json
from bench_gp import best_of, time_scan

from fogpr_jax import gp
from fogpr_jax.gp import hyper
from fogpr_jax.gp.synthetic import smooth_stream as stream

P = 6


@contextlib.contextmanager
def trigger(kind):
    """Trace models with another adaptation trigger: "branch" (the library's), "off" (compiled
    out) or "cond" (plain lax.cond)."""
    orig = hyper.cond_any
    if kind == "off":
        hyper.cond_any = lambda pred, t, f, op: f(op)
    elif kind == "cond":
        hyper.cond_any = jax.lax.cond
    try:
        yield
    finally:
        hyper.cond_any = orig


def time_vmap_scan(model, params, X, Y, B, T, reps):
    """µs per batch step: jit(vmap(scan of T update+predict steps)) over B models, all params
    batched (as a sweep does), each model fed its own jittered stream."""
    M = int(params.capacity)
    batch = gp.batch_params(params._replace(sigma_rbf=jnp.full((B,), params.sigma_rbf)))
    r = np.random.default_rng(1)
    Xb = jnp.asarray(X[None, :M + T] + 1e-3 * r.normal(size=(B, M + T, X.shape[1])))
    Yb = jnp.asarray(np.broadcast_to(Y[None, :M + T], (B, M + T, Y.shape[1])).copy())

    def run(p, s, X, Y):
        def body(s, xy):
            s = model.update(s, p, xy[0], xy[1])
            m, v = model.predict(s, p, xy[0])
            return s, m[0] + v

        return jax.lax.scan(body, s, (X, Y))

    fill = jax.jit(jax.vmap(lambda p, X, Y: run(p, model.init(p), X, Y)[0]))
    states = jax.block_until_ready(fill(batch, Xb[:, :M], Yb[:, :M]))
    f = jax.jit(jax.vmap(run))
    jax.block_until_ready(f(batch, states, Xb[:, M:], Yb[:, M:]))
    return 1e6 * best_of(lambda: jax.block_until_ready(f(batch, states, Xb[:, M:], Yb[:, M:])), reps) / T


def time_adapt(model, params, X, Y, reps):
    """ms of one ``gp.adapt_hyper`` on a full model."""
    M = int(params.capacity)
    s = model.init(params)
    s = jax.jit(lambda s: jax.lax.scan(lambda s, xy: (model.update(s, params, *xy), None), s,
                                       (X[:M], Y[:M]))[0])(s)
    jax.block_until_ready(gp.adapt_hyper(s, params))
    return 1e3 * best_of(lambda: jax.block_until_ready(gp.adapt_hyper(s, params)), reps)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and reps")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/hyper.json; "
                                                "--quick: benchmarks/out/hyper_quick.json)")
    args = ap.parse_args()
    q = args.quick
    reps = 3 if q else 7
    M, d = 300, 6
    T = 100 if q else 500  # a multiple of every K below
    Ks = (1, 10, 50)
    B, Tb = (4, 50) if q else (16, 100)
    X, Y = stream(M + T + 10, d)
    Y = Y + 0.02 * np.random.default_rng(2).normal(size=Y.shape)  # something to learn
    base = gp.GPParams(capacity=M)
    res = {"step": {}, "adapt_ms": {}, "vmap": {}}

    print(f"FO-GPR per control step with online hyperparameters, M={M}, d={d}, p={P}, float64, "
          f"1 thread, hyper_steps={base.hyper_steps}")
    print(f"{'setting':>22} {'scan µs':>10} {'fused µs':>10} {'vs fixed':>9} {'adaptations':>12}")
    rows = [("fixed", "off", 0)] + [("K=0", "branch", 0)] + [(f"K={k}", "branch", k) for k in Ks]
    for name, trig, K in rows:
        params = base._replace(hyper_every=K)
        Tk = min(T, 50) if K == 1 else T  # K = 1 costs ~hyper_steps factorisations per step
        with trigger(trig):
            model = gp.fogpr(max_capacity=M, dim_x=d, dim_y=P)
            ts = time_scan(model, params, X, Y, M, Tk, reps)
            tf = time_scan(model, params, X, Y, M, Tk, reps, fused=True)
        res["step"][name] = {"scan_us": ts, "fused_scan_us": tf, "K": K, "T": Tk,
                             "adaptations_per_step": (1 / K if K else 0)}
        rel = ts / res["step"]["fixed"]["scan_us"]
        print(f"{name:>22} {ts:10.1f} {tf:10.1f} {rel:8.2f}x {Tk // K if K else 0:>12}")

    print("\nOne adaptation (gp.adapt_hyper) on a full model")
    print(f"{'hyper_steps':>12} {'ms':>8}")
    model = gp.fogpr(max_capacity=M, dim_x=d, dim_y=P)
    for S in (1, 3, 10):
        t = time_adapt(model, base._replace(hyper_steps=S), X, Y, reps)
        res["adapt_ms"][S] = t
        print(f"{S:>12} {t:8.2f}")

    print(f"\nvmapped: B={B} models, every params field batched (a sweep), {Tb} steps per call")
    print(f"{'setting':>22} {'µs / batch step':>16} {'µs / model step':>16}")
    for name, trig, K, Tv in (("fixed", "off", 0, Tb), ("K=0", "branch", 0, Tb),
                              ("K=10", "branch", 10, Tb), ("K=0, plain lax.cond", "cond", 0, 10)):
        with trigger(trig):
            model = gp.fogpr(max_capacity=M, dim_x=d, dim_y=P)
            t = time_vmap_scan(model, base._replace(hyper_every=K), X, Y, B, Tv, max(2, reps // 2))
        res["vmap"][name] = {"batch_step_us": t, "per_model_us": t / B, "B": B, "K": K, "T": Tv}
        print(f"{name:>22} {t:16.1f} {t / B:16.1f}")

    res["meta"] = {"quick": q, "M": M, "d": d, "p": P, "hyper_steps": base.hyper_steps,
                   "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS")}
    out = write_json(args.out or out_path("hyper", q), res)
    print(f"saved {out}")


if __name__ == "__main__":
    main()
