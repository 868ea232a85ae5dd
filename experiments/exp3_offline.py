"""Experiment 3: online vs offline GPR on the rolled towel, feature error over time (paper §VI-B).

    python experiments/exp3_offline.py            # rolled towel, 150 steps, 6 seeds (~3 min)
    python experiments/exp3_offline.py --quick    # synthetic rope, 40 steps, 2 seeds (seconds)

Both controllers are FO-GPR; the offline one (``gp.offline``) stops learning after
``model.learn_until`` accepted updates (its model is then frozen, as a model trained offline on
the first moves), the online one keeps learning. Same seeds, so both start from the same state
and goal. Each pair runs with the shared controller's local map at stalls (``local_rate`` 0.1,
the shipped set: an online NLMS map that keeps adapting whatever the model does) and without it
(``local_rate`` 0: the learned model alone, the paper's comparison). A sweep config
(``configs/experiments/exp3_offline.yaml``, axes ``model.kind`` × ``controller.local_rate``): run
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
    local_rate = np.asarray(data["controller.local_rate"], float)  # an axis of the config
    rows, curves = [], {}
    for rate in sorted(set(local_rate.tolist()), reverse=True):
        for kind in ("fogpr", "offline_gpr"):
            sel = np.asarray(data["model.kind"] == kind) & (local_rate == rate)
            # "fogpr" / "offline_gpr": the model alone (no local map); "<kind>+map": with it
            key = kind if rate == 0 else f"{kind}+map"
            curves[key] = np.asarray(data["error_trace"][sel], float)
            rows.append(_common.outcome_row({"model": kind, "local_rate": rate}, data, sel))
            rows[-1]["key"] = key
    fig, (ax,) = _common.new_figure(1, (6.0, 3.6))
    t = stride * np.arange(1, next(iter(curves.values())).shape[1] + 1)
    for key, tr in curves.items():
        kind, _, mapped = key.partition("+")
        mu, sd = tr.mean(0), tr.std(0)
        color = "C0" if kind == "fogpr" else "C1"
        ax.plot(t, mu, ls="-" if mapped else "--", color=color,
                label=LABELS[kind] + (", local map" if mapped else ", model alone"))
        ax.fill_between(t, np.maximum(mu - sd, 0), mu + sd, alpha=0.12, color=color)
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
                       f"FO-GPR vs offline GPR (frozen after {lu} updates, dotted), with the "
                       f"controller's local map at stalls (solid) and the model alone (dashed): "
                       f"mean ± std over {n_seeds} seeds; thin dashed: success tolerance.")]
    cols = [c for c in rows[0] if c != "key"]
    table = _common.markdown_table(rows, cols)
    text = [_common.setup_line(spec, args.quick, wall.s), table]
    md = _common.write_report(out, "Experiment 3: online vs offline GPR", text, figs,
                              {"rows": rows, "quick": args.quick, "wall_s": wall.s,
                               "error_mean": {k: v.mean(0) for k, v in curves.items()}})
    print(table)
    print(f"report: {md}  ({wall.s:.0f} s)")
    return {"rows": {r["key"]: r for r in rows}, "curves": curves, "figures": [fig_path],
            "report": md}


if __name__ == "__main__":
    main()
