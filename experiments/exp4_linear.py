"""Experiment 4: FO-GPR vs the adaptive linear model, and the linear model's learning rate (§VI-C).

    python experiments/exp4_linear.py            # rolled towel + stretchable peg-in-hole (~5 min)
    python experiments/exp4_linear.py --quick    # synthetic rope, tiny (seconds)

Two sweep configs, run with ``fogpr_jax.sweep.run_sweep``:

- ``configs/experiments/exp4_linear.yaml``: ``task`` x ``model.kind`` in {fogpr, linear}
  (the linear model starts from a zero Jacobian, so every controller gets
  ``controller.warmup_steps`` random moves first);
- ``configs/experiments/exp4_linear_lr.yaml``: the linear model alone over ``model.linear_lr``
  (a numeric axis: one compiled program per task).

Report: success rate, final error and convergence time per (task, model), and final error /
success vs ``linear_lr`` per task.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # noqa: E402

NAME = "exp4_linear"


def main(argv=None) -> dict:
    args = _common.parser(__doc__).parse_args(argv)
    import fogpr_jax

    fogpr_jax.setup()
    import numpy as np

    from fogpr_jax import config

    cfg = _common.load_experiment_config(NAME, args.quick, args.overrides)
    cfg_lr = _common.load_experiment_config(NAME + "_lr", args.quick, args.overrides)
    spec, spec_lr = config.resolve(cfg), config.resolve(cfg_lr)
    out, data_dir = _common.out_dirs(NAME, args)
    with _common.Timer() as wall:
        data = _common.run_sweep_config(cfg, data_dir / "compare")
        data_lr = _common.run_sweep_config(cfg_lr, data_dir / "linear_lr")

    tasks = sorted(set(data["task"].tolist())) if "task" in data else [spec.structural["task"]]
    task_col = data["task"] if "task" in data else np.full(len(data["item"]), tasks[0])
    rows = []
    for task in tasks:
        for kind in ("fogpr", "linear"):
            sel = (task_col == task) & (data["model.kind"] == kind)
            rows.append(_common.outcome_row({"task": task, "model": kind}, data, sel))
    lr_task = data_lr["task"] if "task" in data_lr else np.full(len(data_lr["item"]), spec_lr.structural["task"])
    lrs = sorted(set(data_lr["model.linear_lr"].tolist()))
    lr_rows = []
    for task in sorted(set(lr_task.tolist())):
        for lr in lrs:
            sel = (lr_task == task) & (data_lr["model.linear_lr"] == lr)
            lr_rows.append(_common.outcome_row({"task": task, "linear_lr": lr}, data_lr, sel))

    figs = []
    # error over time per task and model
    stride = int(spec.structural["output.trace_stride"])
    fig, axes = _common.new_figure(len(tasks))
    for ax, task in zip(axes, tasks):
        for kind, label in (("fogpr", "FO-GPR"), ("linear", "linear (adaptive Jacobian)")):
            sel = (task_col == task) & (data["model.kind"] == kind)
            tr = np.asarray(data["error_trace"][sel], float)
            t = stride * np.arange(1, tr.shape[1] + 1)
            mu, sd = tr.mean(0), tr.std(0)
            ax.plot(t, mu, label=label)
            ax.fill_between(t, np.maximum(mu - sd, 0), mu + sd, alpha=0.2)
        ax.set(xlabel="control step", ylabel="feature error", title=task)
        ax.legend(fontsize=7)
    p = _common.save_figure(fig, out / "fogpr_vs_linear.png")
    figs.append((p, "Feature error over time, FO-GPR vs the adaptive linear model (mean ± std "
                    f"over {len(spec.seeds)} seeds), per task."))
    fig, axes = _common.new_figure(2)
    for task in sorted(set(lr_task.tolist())):
        rr = [r for r in lr_rows if r["task"] == task]
        axes[0].plot(lrs, [r["final_error"] for r in rr], "o-", label=task)
        axes[1].plot(lrs, [r["success"] for r in rr], "o-", label=task)
    axes[0].set(xscale="log", yscale="log", xlabel="linear_lr γ", ylabel="final feature error",
                title="linear model: final error")
    axes[1].set(xscale="log", xlabel="linear_lr γ", ylabel="success rate", ylim=(-0.05, 1.05),
                title="linear model: success")
    for ax in axes:
        ax.legend(fontsize=7)
    p = _common.save_figure(fig, out / "linear_lr.png")
    figs.append((p, "Sensitivity of the linear model to its learning rate γ (linear_lr): final "
                    f"error and success rate over {len(spec_lr.seeds)} seeds."))

    table = _common.markdown_table(rows)
    lr_table = _common.markdown_table(lr_rows)
    text = ["## FO-GPR vs linear", _common.setup_line(spec, args.quick, wall.s), table,
            "## Linear model vs its learning rate", _common.setup_line(spec_lr, args.quick, wall.s),
            lr_table]
    md = _common.write_report(out, "Experiment 4: FO-GPR vs the linear model", text, figs,
                              {"rows": rows, "lr_rows": lr_rows, "quick": args.quick,
                               "wall_s": wall.s})
    print(table)
    print(lr_table)
    print(f"report: {md}  ({wall.s:.0f} s)")
    return {"rows": rows, "lr_rows": lr_rows, "figures": [p for p, _ in figs], "report": md}


if __name__ == "__main__":
    main()
