"""Experiment 5: a sweep study per task, σ_RBF x η for several M, and the forgetting policies.

    python experiments/exp5_sweeps.py                         # synthetic, rolled towel, peg (CPU size)
    python experiments/exp5_sweeps.py --task rolled_towel     # one task
    python experiments/exp5_sweeps.py --quick                 # synthetic, tiny (seconds)

For each task two sweep configs, ``configs/experiments/exp5_<task>_grid.yaml`` (numeric axes
``model.sigma_rbf`` x ``controller.eta`` x ``model.capacity``: one compiled program, vmapped)
and ``configs/experiments/exp5_<task>_forgetting.yaml`` (structural axis ``model.forgetting``,
plus ``controller.mirror``: looped), each run with ``fogpr_jax.sweep.run_sweep`` and reported with
``fogpr_jax.report.write_report`` (heatmaps of success rate and convergence time, error curves).
They are sized for a shared 2-core CPU (small grids, few seeds, short episodes); the full-size
studies are ``configs/sweeps/<task>_grid.yaml`` and ``<task>_forgetting.yaml``
(``fogpr sweep configs/sweeps/rolled_towel_grid.yaml && fogpr report results/rolled_towel_grid``).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _common  # noqa: E402

NAME = "exp5_sweeps"
TASKS = ("synthetic", "rolled_towel", "peg_in_hole_stretchable")


def best_cell(data, keys):
    """The axis values with the highest success rate (ties: lowest final error)."""
    from fogpr_jax import report

    rows = report.summarize(data, keys, ["success", "final_error"])
    return max(rows, key=lambda r: (r["success"], -r["final_error"]))


def main(argv=None) -> dict:
    ap = _common.parser(__doc__)
    ap.add_argument("--task", action="append", choices=TASKS, help="task (repeatable; default all)")
    args = ap.parse_args(argv)
    import fogpr_jax

    fogpr_jax.setup()
    from fogpr_jax import config, report

    tasks = args.task or (["synthetic"] if args.quick else list(TASKS))
    out, data_dir = _common.out_dirs(NAME, args)
    text, figs, results = [], [], {}
    for task in tasks:
        res = {}
        for study in ("grid", "forgetting"):
            name = f"exp5_{task}_{study}"
            cfg = _common.load_experiment_config(name, args.quick, args.overrides)
            spec = config.resolve(cfg)
            with _common.Timer() as t:
                data = _common.run_sweep_config(cfg, data_dir / name)
            rep = report.write_report(data_dir / name, out / name)
            axes = list(spec.axis_keys)
            rows = report.summarize(data, axes, ["success", "initial_error", "final_error",
                                                 "sim_failed", "gp_guard"])
            # Where nothing succeeds the success/convergence heatmaps are blank: the final
            # error still ranks the cells.
            x, y = axes[0], axes[1] if len(axes) > 1 else None
            facet = axes[2] if len(axes) > 2 else None
            fig = report.heatmap_figure(data, x, y, "final_error", facet=facet)
            err_png = _common.save_figure(fig, out / name / "heatmap_final_error.png")
            rep = rep._replace(figures=tuple(rep.figures) + (err_png,))
            best = best_cell(data, axes)
            res[study] = {"rows": rows, "best": best, "wall_s": t.s, "report": rep.markdown,
                          "figures": list(rep.figures)}
            text += [f"## {task}: {study}",
                     _common.setup_line(spec, args.quick, t.s) +
                     f" Full report: [{name}/report.md]({name}/report.md).",
                     f"Best cell: {', '.join(f'{k} = {best[k]}' for k in axes)}: success "
                     f"{best['success']:.2f}, final error {best['final_error']:.4g}.",
                     _common.markdown_table(rows)]
            for p in rep.figures:
                figs.append((p, f"{task}, {study} study: {p.stem.replace('_', ' ')}."))
            print(f"{name}: {t.s:.0f} s, best {best}", flush=True)
        results[task] = res
    md = _common.write_report(out, "Experiment 5: sweep studies per task", text, figs,
                              {"quick": args.quick,
                               "tasks": {k: {s: {"best": v[s]["best"], "wall_s": v[s]["wall_s"],
                                                 "rows": v[s]["rows"]} for s in v}
                                         for k, v in results.items()}})
    print(f"report: {md}")
    return {"results": results, "report": md, "figures": [p for p, _ in figs]}


if __name__ == "__main__":
    main()
