"""Experiment 1: time per iteration of FO-GPR vs standard GPR as the data grows (paper §VI-A).

    python experiments/exp1_timing.py            # N up to 1000 points, M = 300 (~1-2 min)
    python experiments/exp1_timing.py --quick    # N up to 50, M = 30 (seconds)

Both models see the same stream of N observations (δx, δp) (a bounded AR(1) walk in the
model's scaled units, like feature velocities). Standard GPR keeps all N points and refactorises
A = K + σ_n² I by Cholesky each step (O(N³)); FO-GPR keeps at most M points and updates A⁻¹ in
O(M²). Measured, jitted and warm, the fastest of ``reps`` calls:

- ``step``: one model update with a new observation followed by one prediction;
- ``cycle``: one whole control cycle, features x = C(p^f) of the scene's observed feedback
  points plus the controller step (learn, predict, sample, clip) of ``fogpr_jax.control.servo``.

Each N needs its own standard-GPR program (its buffer size is static); FO-GPR's program is the
same for every N. FO-GPR is filled by its N real updates; standard GPR's filled state is built
directly (:func:`standard_state`, equal to N real updates, which would cost O(N⁴)).
Also recorded: the number of points each model stores after the stream.
Config: ``configs/experiments/plain/exp1_timing.yaml``. Timings depend on the machine (noisy when
shared); rerun on a quiet one.
"""

from __future__ import annotations

import platform
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import fogpr_jax
from fogpr_jax import control, experiment, features, gp
from fogpr_jax.gp import exact, mean
from fogpr_jax.gp.synthetic import ar1_walk

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common

NAME = "exp1_timing"


def stream(n: int, dim_x: int, dim_y: int, seed: int = 0, rho: float = 0.99, step: float = 0.15):
    """(X (n, dim_x), Y (n, dim_y)): the AR(1) walk of ``fogpr_jax.gp.synthetic`` (stationary
    std ≈ step / sqrt(1-ρ²)) and a bounded smooth map of it, tanh(B x / sqrt(dim_x))."""
    r = np.random.default_rng(seed)
    X = ar1_walk(r, n, dim_x, rho=rho, step=step)
    B = r.normal(size=(dim_y, dim_x))
    return X, np.tanh(X @ B.T / np.sqrt(dim_x))


def standard_state(model, params, X, Y):
    """The standard-GPR state after the N updates ``(X[t], Y[t])`` with ``max_points = N``,
    built directly: all N points stored, L = chol(K + σ_n² I), W from the same optax steps.

    Filling by N real updates costs O(N⁴) (a Cholesky per update): minutes at N = 1000 on this
    CPU. tests/test_experiments.py checks this shortcut against the real updates.
    """
    X, Y = jnp.asarray(X), jnp.asarray(Y)
    n = X.shape[0]
    s0 = model.init(params)
    opt = mean.default_mean_optimizer()

    def body(c, xy):
        return mean.mean_step(opt, c[0], c[1], xy[0], xy[1], params.mean_lr), None

    (W, opt_state), _ = jax.lax.scan(body, (s0.W, s0.opt_state), (X, Y))
    mask = jnp.ones((n,), bool)
    L = jnp.linalg.cholesky(exact.gram(X, mask, params.sigma_rbf, params.sigma_n))
    k = jnp.asarray(n, jnp.int32)
    return s0._replace(X=X, Y=Y, mask=mask, L=L, W=W, opt_state=opt_state, count=k, n_updates=k)


def best_time(f, args, reps: int) -> float:
    jax.block_until_ready(f(*args))  # compile + warm
    ts = []
    for _ in range(reps):
        with _common.Timer() as t:
            jax.block_until_ready(f(*args))
        ts.append(t.s)
    return min(ts)  # the least-disturbed call: the machine is shared


def measure(cfg: dict) -> dict:
    env = experiment.build_env({"task": cfg["scene"], "backend": "c"})
    spec = features.make_spec(env.feature, **dict(env.feature_kwargs))
    dim_x, n_grip = spec.dim, env.n_grippers
    dim_y = 3 * n_grip
    key = jax.random.key(0)
    p_env = env.default_params()
    state = env.reset(key, p_env)
    obs = env.observe(state, p_env, key)
    points = jnp.asarray(obs.feedback, jnp.float64)
    mask = jnp.asarray(obs.feedback_mask)
    x_goal, _ = features.compute(spec, jnp.asarray(state.goal_points, jnp.float64),
                                 jnp.ones(state.goal_points.shape[:1], bool))

    M = int(cfg["capacity"])
    sizes = [int(n) for n in cfg["sizes"]]
    reps = int(cfg["reps"])
    params = gp.GPParams(sigma_rbf=float(cfg["sigma_rbf"]), capacity=M)
    X, Y = stream(max(sizes) + 1, dim_x, dim_y)

    def filler(model):
        @jax.jit
        def fill(X, Y):
            def body(s, xy):
                s = model.update(s, params, xy[0], xy[1])
                return s, s.count
            return jax.lax.scan(body, model.init(params), (X, Y))
        return fill

    def timings(model, s):
        step = jax.jit(lambda s, dx, dp, q: model.predict(model.update(s, params, dx, dp), params, q))
        t_step = best_time(step, (s, X[-1], Y[-1], X[0]), reps)
        ctrl = control.servo(model, n_grip, sample=True)
        sp = control.ServoParams(gp=params, ctrl=control.ControlParams(max_speed=env.max_step))

        @jax.jit
        def cycle(cs, points, mask, k):
            x, valid = features.compute(spec, points, mask)
            return ctrl.step(cs, sp, x, x_goal, k, valid)

        x0, _ = features.compute(spec, points, mask)
        cs = ctrl.init(sp)._replace(model=s, x_prev=x0 - 1e-3, dp_prev=jnp.full((dim_y,), 1e-3),
                                    has_prev=jnp.asarray(True))
        t_cycle = best_time(cycle, (cs, points, mask, key), reps)
        return t_step, t_cycle

    fo = gp.make("fogpr", max_capacity=M, dim_x=dim_x, dim_y=dim_y)
    fill_fo = filler(fo)
    rows = []
    fo_counts = None
    for n in sizes:
        s_fo, counts = fill_fo(jnp.asarray(X[:n]), jnp.asarray(Y[:n]))
        if n == max(sizes):
            fo_counts = np.asarray(counts)
        fo_step, fo_cycle = timings(fo, s_fo)
        sg = gp.make("standard_gpr", max_points=n, dim_x=dim_x, dim_y=dim_y)
        s_sg = standard_state(sg, params, X[:n], Y[:n])
        sg_step, sg_cycle = timings(sg, s_sg)
        rows.append({
            "N": n,
            "fogpr_stored": int(s_fo.count), "fogpr_step_ms": 1e3 * fo_step,
            "fogpr_cycle_ms": 1e3 * fo_cycle,
            "standard_stored": int(s_sg.count), "standard_step_ms": 1e3 * sg_step,
            "standard_cycle_ms": 1e3 * sg_cycle,
            "fogpr_guard": int(s_fo.n_guard), "standard_guard": int(s_sg.n_guard),
        })
        print(f"  N={n}: FO-GPR {1e3 * fo_step:.3f} ms, standard {1e3 * sg_step:.3f} ms", flush=True)
    return {"rows": rows, "fogpr_counts": fo_counts, "M": M, "scene": cfg["scene"],
            "dim_x": dim_x, "dim_y": dim_y}


def figure(res: dict, out: Path) -> list[tuple[Path, str]]:
    rows = res["rows"]
    n = np.array([r["N"] for r in rows])
    fig, (a, b) = _common.new_figure(2)
    for key, label, style in (("fogpr_step_ms", "FO-GPR update+predict", "o-"),
                              ("standard_step_ms", "standard GPR update+predict", "s-"),
                              ("fogpr_cycle_ms", "FO-GPR control cycle", "o--"),
                              ("standard_cycle_ms", "standard GPR control cycle", "s--")):
        a.plot(n, [r[key] for r in rows], style, label=label)
    a.axvline(res["M"], color="grey", lw=0.8, ls=":")
    a.set(xlabel="data points N", ylabel="time per iteration (ms)", yscale="log",
          title=f"time per iteration (M = {res['M']})")
    a.legend(fontsize=7)
    counts = res["fogpr_counts"]
    t = np.arange(1, len(counts) + 1)
    b.plot(t, t, label="standard GPR (keeps all)")
    b.plot(t, counts, label=f"FO-GPR (M = {res['M']})")
    b.set(xlabel="observations", ylabel="points stored", title="stored points")
    b.legend(fontsize=7)
    p = _common.save_figure(fig, out / "time_per_iteration.png")
    return [(p, (f"Time per iteration vs data size N (jitted, best of reps; {res['scene']} features, "
                 f"{res['dim_x']}-D input, {res['dim_y']}-D output): standard GPR grows with N, "
                 f"FO-GPR stays flat once it holds M = {res['M']} points (right: points stored)."))]


def main(argv=None) -> dict:
    args = _common.parser(__doc__).parse_args(argv)
    fogpr_jax.setup()
    cfg = _common.load_plain_config(NAME, args.quick, args.overrides)
    out, _ = _common.out_dirs(NAME, args)
    with _common.Timer() as wall:
        res = measure(cfg)
    figs = figure(res, out)
    cols = ["N", "fogpr_stored", "fogpr_step_ms", "fogpr_cycle_ms", "standard_stored",
            "standard_step_ms", "standard_cycle_ms"]
    table = _common.markdown_table(res["rows"], cols)
    last = res["rows"][-1]
    text = [
        (f"FO-GPR (M = {res['M']}) vs standard GPR (keeps all N) on one stream; features of the "
         f"`{res['scene']}` scene. Mode: {'quick' if args.quick else 'default'}; "
         f"{platform.processor() or platform.machine()}, {jax.device_count()} {jax.default_backend()} "
         f"device(s), jax {jax.__version__}; wall time {wall.s:.0f} s. Timings: fastest of "
         f"{cfg['reps']} warm calls (the machine was shared: noisy)."),
        table,
        (f"At N = {last['N']}: standard GPR {last['standard_step_ms']:.2f} ms per update+predict, "
         f"FO-GPR {last['fogpr_step_ms']:.2f} ms "
         f"({last['standard_step_ms'] / last['fogpr_step_ms']:.1f}x)."),
    ]
    md = _common.write_report(out, "Experiment 1: time per iteration", text, figs,
                              {"rows": res["rows"], "M": res["M"], "wall_s": wall.s,
                               "quick": args.quick})
    print(table)
    print(f"report: {md}  ({wall.s:.0f} s)")
    return {"rows": res["rows"], "M": res["M"], "fogpr_counts": res["fogpr_counts"],
            "figures": [p for p, _ in figs], "report": md}


if __name__ == "__main__":
    main()
