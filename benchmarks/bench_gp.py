"""FO-GPR speed and drift benchmark: prints tables, saves benchmarks/results/gp[_quick].json.

Usage:
  python benchmarks/bench_gp.py            # full run (issue 2's sizes)
  python benchmarks/bench_gp.py --quick    # small sizes, few reps (a smoke run)

Single-threaded XLA (the issue's setting): the flags are set here, before JAX starts.
Not a test: timings depend on the machine; the JSON records machine and versions.
"""

from __future__ import annotations

import os

os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                           " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1").strip()
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import time  # noqa: E402

import fogpr_jax  # noqa: E402

fogpr_jax.setup(x64=True, mjx_cpu_flags=True)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.linalg  # noqa: E402

from fogpr_jax import gp  # noqa: E402

P = 6


def stream(n, d, p=P, step=0.03, seed=0):
    """Random-walk δx and a smooth δp: the walk of tests/gp/conftest.py, with the target's
    weights scaled by 1/sqrt(d/6) so that d = 135 stays as smooth as d = 6."""
    r = np.random.default_rng(seed)
    # A slow AR(1) walk (ρ = 0.995, stationary std ≈ 10·step): dense, redundant inputs like the
    # paper's feature velocities, and bounded, so a long stream stays in a fixed region.
    xi = step * r.normal(size=(n, d))
    X = np.empty((n, d))
    x = np.zeros(d)
    for t in range(n):
        x = 0.995 * x + xi[t]
        X[t] = x
    B = r.normal(size=(p, d)) / np.sqrt(d / 6)
    Y = np.sin(X @ B.T)
    q = min(p, d)
    Y[:, :q] += 0.5 * X[:, :q]
    return X, Y


def best_of(f, reps):
    """Minimum wall time of ``f()`` over ``reps`` runs (f must block)."""
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def step_fn(model, params, fused=False):
    def step(state, dx, dp, xq):
        if fused:  # gp.update_predict: the model's fused form where it has one
            return gp.update_predict(model, state, params, dx, dp, xq)
        state = model.update(state, params, dx, dp)
        return state, model.predict(state, params, xq)

    return step


def scan_fn(model, params, fused=False):
    step = step_fn(model, params, fused)

    @jax.jit
    def run(state, X, Y):
        def body(s, xy):
            s, (m, v) = step(s, xy[0], xy[1], xy[0])
            return s, m[0] + v

        return jax.lax.scan(body, state, (X, Y))

    return run


def warm_state(model, params, X, Y, n_fill):
    run = scan_fn(model, params)
    s, _ = run(model.init(params), X[:n_fill], Y[:n_fill])
    return jax.block_until_ready(s)


def time_scan(model, params, X, Y, n_fill, T, reps, fused=False):
    """µs per update+predict inside lax.scan, on a full model (replacement regime)."""
    run = scan_fn(model, params, fused)
    s = warm_state(model, params, X, Y, n_fill)
    Xs, Ys = jnp.asarray(X[n_fill:n_fill + T]), jnp.asarray(Y[n_fill:n_fill + T])
    jax.block_until_ready(run(s, Xs, Ys))
    return 1e6 * best_of(lambda: jax.block_until_ready(run(s, Xs, Ys)), reps) / T


def time_calls(model, params, X, Y, n_fill, T, reps, fused=False):
    """µs per step with one jitted Python call per step (update+predict), and with two calls."""
    step = jax.jit(step_fn(model, params, fused), donate_argnums=0)
    s = warm_state(model, params, X, Y, n_fill)
    Xs, Ys = [jnp.asarray(x) for x in X[n_fill:n_fill + T]], [jnp.asarray(y) for y in Y[n_fill:n_fill + T]]
    s = jax.tree_util.tree_map(jnp.copy, s)
    s, _ = step(s, Xs[0], Ys[0], Xs[0])
    jax.block_until_ready(s)
    box = [s]

    def one():
        s = box[0]
        for x, y in zip(Xs, Ys):
            s, out = step(s, x, y, x)
        jax.block_until_ready(out)
        box[0] = s

    fused = 1e6 * best_of(one, reps) / T

    def two():
        s = box[0]
        for x, y in zip(Xs, Ys):
            s = model.update(s, params, x, y)
            out = model.predict(s, params, x)
        jax.block_until_ready(out)
        box[0] = s

    two()
    separate = 1e6 * best_of(two, reps) / T
    return fused, separate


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
    """µs per vmapped update+predict step of B independent full models (one jitted call)."""
    step = jax.vmap(step_fn(model, params), in_axes=(0, 0, 0, 0))
    step = jax.jit(step, donate_argnums=0)
    M = model_capacity(model, params)
    s = warm_state(model, params, X, Y, M)
    states = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (B,) + a.shape).copy(), s)
    r = np.random.default_rng(1)
    dxs = jnp.asarray(X[M] + 0.01 * r.normal(size=(B, X.shape[1])))
    dps = jnp.asarray(np.broadcast_to(Y[M], (B, Y.shape[1])).copy())
    states, out = step(states, dxs, dps, dxs)
    jax.block_until_ready(out)
    box = [states]

    def f():
        box[0], out = step(box[0], dxs, dps, dxs)
        jax.block_until_ready(out)

    t = best_of(f, reps)
    del box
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
        return jax.lax.scan(lambda s, xy: (model.update(s, params, *xy), None), s, (X, Y))[0]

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
        out[c] = dict(rel_err=float(np.linalg.norm(np.asarray(mean) - exact) / np.linalg.norm(exact)),
                      n_guard=int(s.n_guard))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes, few reps")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/gp[_quick].json)")
    args = ap.parse_args()
    q = args.quick
    reps = 2 if q else 5
    T = 200 if q else 2000
    M = 300
    dims = (6,) if q else (4, 6, 135)
    Ns = (50, 300) if q else (50, 100, 300, 700, 1500)
    Bs = (8, 64) if q else (64, 512, 4096)
    drift_at = (100, 1000) if q else (100, 1000, 10_000, 100_000)
    params = gp.GPParams(capacity=M)
    res = dict(fogpr={}, standard_gpr={}, numpy_refit={}, vmap={}, drift={})

    print(f"FO-GPR per step (update+predict), M={M}, p={P}, float64, 1 thread")
    print("(scan/call: update then predict; fused: gp.update_predict, one read of A_inv fewer)")
    print(f"{'model':>14} {'d':>4} {'scan µs':>9} {'fused scan':>10} {'call µs':>9} "
          f"{'fused call':>10} {'2 calls µs':>10}")
    for d in dims:
        X, Y = stream(M + T + 10, d)
        for rep in ("stable", "rank2"):
            model = gp.fogpr(max_capacity=M, dim_x=d, dim_y=P, replacement=rep)
            ts = time_scan(model, params, X, Y, M, T, reps)
            tf = time_scan(model, params, X, Y, M, T, reps, fused=True)
            tc, t2 = time_calls(model, params, X, Y, M, min(T, 500), reps)
            tcf, _ = time_calls(model, params, X, Y, M, min(T, 500), reps, fused=True)
            res["fogpr"][f"{rep}_d{d}"] = dict(scan_us=ts, fused_scan_us=tf, call_us=tc,
                                                fused_call_us=tcf, two_calls_us=t2, d=d, M=M)
            print(f"{'fogpr-' + rep:>14} {d:>4} {ts:9.1f} {tf:10.1f} {tc:9.1f} {tcf:10.1f} {t2:10.1f}")

    print(f"\nStandard GPR (Cholesky refit every step) vs numpy/scipy, d=6")
    print(f"{'N':>6} {'jax scan µs':>12} {'numpy µs':>10}")
    for N in Ns:
        Tn = max(3, min(T, int(3e8 / N**3)))
        X, Y = stream(N + Tn + 10, 6)
        model = gp.standard_gpr(max_points=N, dim_x=6, dim_y=P)
        ts = time_scan(model, params, X, Y, N, Tn, reps)
        tn = time_numpy(X, Y, N, Tn, reps)
        res["standard_gpr"][N] = dict(scan_us=ts, steps=Tn)
        res["numpy_refit"][N] = dict(us=tn, steps=Tn)
        print(f"{N:>6} {ts:12.1f} {tn:10.1f}")

    print(f"\nvmapped FO-GPR (stable), M={M}, d=6: one jitted call per batch step")
    print(f"{'B':>6} {'µs / batch step':>16} {'µs / model step':>16}")
    X, Y = stream(M + 10, 6)
    model = gp.fogpr(max_capacity=M, dim_x=6, dim_y=P)
    for B in Bs:
        tb = time_vmap(model, params, X, Y, B, reps)
        res["vmap"][B] = dict(batch_us=tb, per_model_us=tb / B)
        print(f"{B:>6} {tb:16.1f} {tb / B:16.2f}")

    print("\nDrift: relative error of the mean vs exact GP after n replacements (M=300, d=6, σ_n=1e-3)")
    print(f"{'variant':>8} " + " ".join(f"{n:>10}" for n in drift_at))
    for rep in ("stable", "rank2"):
        res["drift"][rep] = drift(rep, drift_at)
        print(f"{rep:>8} " + " ".join(f"{res['drift'][rep][n]['rel_err']:10.1e}" for n in drift_at))

    s6 = res["fogpr"].get("stable_d6")
    if s6 and 300 in res["numpy_refit"]:
        res["speedup_vs_numpy_N300"] = res["numpy_refit"][300]["us"] / s6["scan_us"]
        print(f"\nFO-GPR (stable, scan) vs numpy refit at N=300: {res['speedup_vs_numpy_N300']:.0f}x")

    res["meta"] = dict(
        quick=q, machine=platform.machine(), processor=platform.processor(), cpu_count=os.cpu_count(),
        python=platform.python_version(), jax=jax.__version__, numpy=np.__version__,
        scipy=scipy.__version__, xla_flags=os.environ.get("XLA_FLAGS"),
        loadavg=os.getloadavg(), time=time.strftime("%Y-%m-%d %H:%M:%S"),
    )
    out = args.out or os.path.join(os.path.dirname(__file__), "results", "gp_quick.json" if q else "gp.json")
    with open(out, "w") as f:
        json.dump(res, f, indent=1)
    print(f"saved {out}")


if __name__ == "__main__":
    main()
