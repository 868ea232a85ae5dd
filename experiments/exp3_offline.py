"""Experiment 3: online vs offline GPR on the rolled towel, feature error over time (paper §VI-B).

    python experiments/exp3_offline.py            # rolled towel, 150 steps, 6 seeds (~3 min)
    python experiments/exp3_offline.py --quick    # synthetic rope, 40 steps, 2 seeds (seconds)

Both controllers are FO-GPR; the offline one (``gp.offline``) stops learning after
``model.learn_until`` accepted updates (its model is then frozen, as a model trained offline on
the first moves), the online one keeps learning. Same seeds, so both start from the same state
and goal. A sweep config (``configs/experiments/exp3_offline.yaml``, axis ``model.kind``): run
through ``fogpr_jax.sweep.run_sweep``, raw results in ``results/experiments/exp3_offline/``.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # noqa: E402

NAME = "exp3_offline"
LABELS = {"fogpr": "online (FO-GPR)", "offline_gpr": "offline (learning stops)"}


def main(argv=None) -> dict:
    args = _common.parser(__doc__).parse_args(argv)
    import fogpr_jax

    fogpr_jax.setup()
    import numpy as np

    from fogpr_jax import config

    cfg = _common.load_experiment_config(NAME, args.quick, args.overrides)
    spec = config.resolve(cfg)
    out, data_dir = _common.out_dirs(NAME, args)
    with _common.Timer() as wall:
        data = _common.run_sweep_config(cfg, data_dir)
    stride = int(spec.structural["output.trace_stride"])
    tol = _common.task_tol(spec)
    rows, curves = [], {}
    for kind in ("fogpr", "offline_gpr"):
        sel = data["model.kind"] == kind
        tr = np.asarray(data["error_trace"][sel], float)
        curves[kind] = tr
        rows.append(_common.outcome_row({"model": kind}, data, sel))
    fig, (ax,) = _common.new_figure(1, (6.0, 3.6))
    t = stride * np.arange(1, curves["fogpr"].shape[1] + 1)
    for kind, tr in curves.items():
        mu, sd = tr.mean(0), tr.std(0)
        ax.plot(t, mu, label=LABELS[kind])
        ax.fill_between(t, np.maximum(mu - sd, 0), mu + sd, alpha=0.2)
    lu = spec.numeric.get("model.learn_until")
    if lu is not None:
        # mirror learning counts two updates per step
        per_step = 2 if spec.structural["controller.mirror"] else 1
        ax.axvline(int(lu) // per_step, color="grey", ls=":", lw=0.8)
    ax.axhline(tol, color="k", ls="--", lw=0.6)
    ax.set(xlabel="control step", ylabel="feature error ‖x − x_goal‖",
           title=f"{spec.structural['task']}: online vs offline GPR")
    ax.legend(fontsize=8)
    fig_path = _common.save_figure(fig, out / "error_over_time.png")
    n_seeds = len(spec.seeds)
    figs = [(fig_path, f"Feature error over time on the {spec.structural['task']} scene, online "
                       f"FO-GPR vs offline GPR (frozen after {lu} updates, dotted): mean ± std "
                       f"over {n_seeds} seeds; dashed: success tolerance.")]
    cols = list(rows[0])
    table = _common.markdown_table(rows, cols)
    text = [_common.setup_line(spec, args.quick, wall.s), table]
    md = _common.write_report(out, "Experiment 3: online vs offline GPR", text, figs,
                              {"rows": rows, "quick": args.quick, "wall_s": wall.s,
                               "error_mean": {k: v.mean(0) for k, v in curves.items()}})
    print(table)
    print(f"report: {md}  ({wall.s:.0f} s)")
    return {"rows": {r["model"]: r for r in rows}, "curves": curves, "figures": [fig_path],
            "report": md}


if __name__ == "__main__":
    main()
