"""Experiment 2: selective forgetting, the controller output of FO-GPR vs standard GPR (paper §VI-A).

    python experiments/exp2_forgetting.py            # 700 steps, first 450 random (~2 min)
    python experiments/exp2_forgetting.py --quick    # 260 steps, first 40 random, M = 30 (~20 s)

One episode of ``steps`` control steps per seed: the first ``random_steps`` commands come from a
random controller (``controller.warmup_steps``: Gaussian moves of ``warmup_scale`` metres per
coordinate), then the learned model drives. Both models learn from every step: standard GPR
keeps all ``steps`` points (its buffer is the whole episode), FO-GPR keeps at most M and forgets
the most redundant points (max row sum of A). The command is the predictive mean
(``controller.sample: false``), so its norm ‖δp‖ is the model's output, not exploration noise.
The paper's claim: at the goal FO-GPR's output goes to zero, standard GPR's does not (the
random moves it still holds bias the prediction at δx ≈ 0).

Scene: the physics-free synthetic rope (``fogpr_jax.sim.synthetic``, 6-D features from 6-D
grippers); config ``configs/experiments/plain/exp2_forgetting.yaml``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # noqa: E402

NAME = "exp2_forgetting"


def run_model(cfg: dict, kind: str):
    """(Metrics, Trace) as numpy, batched over seeds 0..seeds-1."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from fogpr_jax import experiment

    steps = int(cfg["steps"])
    cap = int(cfg["capacity"]) if kind == "fogpr" else steps
    structural = {
        "task": cfg["task"], "backend": "c", "steps": steps,
        "model": {"kind": kind, "max_capacity": cap, "forgetting": cfg["forgetting"]},
        "controller": {"sample": bool(cfg["sample"]), "mirror": bool(cfg["mirror"])},
        "output": {"traces": True, "trace_stride": 1},
        "env": {"overrides": dict(cfg.get("env_overrides") or {})},
    }
    _, _, ro = experiment.build_rollout(structural)
    p = ro.default_params()
    p = p._replace(
        gp=p.gp._replace(capacity=cap, sigma_rbf=float(cfg["sigma_rbf"])),
        ctrl=p.ctrl._replace(eta=float(cfg["eta"]), warmup_steps=int(cfg["random_steps"]),
                             warmup_scale=float(cfg["random_scale"])),
        # The paper's idealised setting: exact points straight to the features (no filter).
        tracker=p.tracker._replace(enabled=float(cfg.get("tracker", 0.0))),
    )
    seeds = int(cfg["seeds"])
    pb = jax.tree.map(lambda a: jnp.broadcast_to(jnp.asarray(a), (seeds,)), p)
    keys = jax.vmap(jax.random.key)(jnp.arange(seeds))
    m, tr = jax.jit(jax.vmap(ro.run))(pb, keys)
    return jax.tree.map(np.asarray, m), jax.tree.map(np.asarray, tr)


def main(argv=None) -> dict:
    args = _common.parser(__doc__).parse_args(argv)
    import fogpr_jax

    fogpr_jax.setup()
    import numpy as np

    cfg = _common.load_plain_config(NAME, args.quick, args.overrides)
    out, _ = _common.out_dirs(NAME, args)
    steps, r = int(cfg["steps"]), int(cfg["random_steps"])
    if not 0 < r < steps:
        raise ValueError(f"random_steps must be in (0, steps={steps}), got {r}")
    res, times = {}, {}
    for kind in ("fogpr", "standard_gpr"):
        with _common.Timer() as t:
            res[kind] = run_model(cfg, kind)
        times[kind] = t.s
        print(f"  {kind}: {t.s:.0f} s", flush=True)

    tail = max(1, int(cfg["tail"]))
    rows, summary = [], {}
    for kind, (m, tr) in res.items():
        dpn = np.linalg.norm(tr.dp, axis=-1)          # (seeds, steps)
        after = dpn[:, r:]
        row = {
            "model": kind,
            "stored": int(cfg["capacity"]) if kind == "fogpr" else steps,
            "cmd_norm_final_mm": 1e3 * float(np.mean(after[:, -tail:])),
            "cmd_norm_max_after_mm": 1e3 * float(np.mean(np.max(after, axis=1))),
            "error_at_switch": float(np.mean(tr.error[:, r - 1])),
            "final_error": float(np.mean(m.final_error)),
            "success": float(np.mean(m.success)),
            "gp_guard": int(np.sum(m.gp_guard)),
            "wall_s": times[kind],
        }
        rows.append(row)
        summary[kind] = {"cmd_norm_mean": dpn.mean(0), "error_mean": tr.error.mean(0)}

    fig, (a, b) = _common.new_figure(2)
    t = np.arange(1, steps + 1)
    for kind, label in (("fogpr", f"FO-GPR (M = {cfg['capacity']})"),
                        ("standard_gpr", f"standard GPR (all {steps} points)")):
        a.plot(t, 1e3 * summary[kind]["cmd_norm_mean"], label=label, lw=1)
        b.plot(t, summary[kind]["error_mean"], label=label, lw=1)
    for ax in (a, b):
        ax.axvline(r, color="grey", ls=":", lw=0.8)
        ax.legend(fontsize=7)
    a.set(xlabel="control step", ylabel="‖δp‖ (mm / step)", yscale="log",
          title="controller output (mean over seeds)")
    b.set(xlabel="control step", ylabel="feature error ‖x − x_goal‖", yscale="log",
          title="feature error")
    fig_path = _common.save_figure(fig, out / "controller_output.png")
    figs = [(fig_path, f"Controller output ‖δp‖ and feature error over time on the {cfg['task']} "
                       f"scene: random moves until step {r} (dotted), then the model; mean over "
                       f"{cfg['seeds']} seeds.")]
    cols = ["model", "stored", "cmd_norm_final_mm", "cmd_norm_max_after_mm", "error_at_switch",
            "final_error", "success", "gp_guard", "wall_s"]
    table = _common.markdown_table(rows, cols)
    text = [
        f"Scene `{cfg['task']}`, {steps} steps, the first {r} from a random controller "
        f"(std {cfg['random_scale']} m per coordinate), then the model's mean command; "
        f"η = {cfg['eta']}, σ_RBF = {cfg['sigma_rbf']}, {cfg['seeds']} seeds. "
        f"`cmd_norm_final_mm`: mean ‖δp‖ over the last {tail} steps. Mode: "
        f"{'quick' if args.quick else 'default'}.",
        table,
    ]
    md = _common.write_report(out, "Experiment 2: selective forgetting", text, figs,
                              {"rows": rows, "quick": args.quick,
                               "cmd_norm_mean": {k: v["cmd_norm_mean"][::max(1, steps // 100)]
                                                 for k, v in summary.items()}})
    print(table)
    print(f"report: {md}")
    return {"rows": {r_["model"]: r_ for r_ in rows}, "figures": [fig_path], "report": md}


if __name__ == "__main__":
    main()
