"""The ``fogpr`` command line: run, sweep, report, render.

    fogpr run [CONFIG] [--set key=value ...] [--out DIR]     small run, prints a results table
    fogpr sweep CONFIG [--set ...] [--out DIR] [--resume]    a full sweep into a results dir
    fogpr report RESULTS_DIR [--out DIR]                     report.md + PNG figures
    fogpr render ARGS...                                     pictures/videos (experiments/render.py)

``fogpr run`` with no CONFIG runs the embedded default (a small synthetic sweep). Every command
calls :func:`fogpr_jax.setup` (float64, MJX CPU flag) before JAX starts.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import runpy
import sys
from pathlib import Path
from typing import Callable, Sequence

__all__ = ["main", "build_parser", "default_build_fn", "RENDER_SCRIPT"]

RENDER_SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "render.py"
_SUMMARY_METRICS = ("success", "conv_steps", "final_error", "steps_to_converge", "sim_failed",
                    "effort", "gp_guard")


class _CLIError(Exception):
    pass


def default_build_fn() -> Callable:
    """The real task builder, ``fogpr_jax.experiment.build_fn`` (imported lazily)."""
    try:
        from fogpr_jax.experiment import build_fn
    except ImportError as e:
        if e.name in ("fogpr_jax.experiment", None) or "fogpr_jax.experiment" in str(e):
            raise _CLIError("the task builder fogpr_jax.experiment.build_fn is not available in "
                            "this install (the experiments layer is not written yet); pass a "
                            "build_fn to fogpr_jax.cli.main or fogpr_jax.sweep.run_sweep") from None
        raise
    return build_fn


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fogpr", description="FO-GPR visual-servo experiments.")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    def common(sp, config_required: bool):
        if config_required:
            sp.add_argument("config", metavar="CONFIG", help="YAML config or sweep file")
        else:
            sp.add_argument("config", metavar="CONFIG", nargs="?",
                            help="YAML config (default: the embedded quick-start config)")
        sp.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key, e.g. --set controller.eta=0.5 (repeatable; "
                             "a list value makes it a sweep axis)")
        sp.add_argument("--out", metavar="DIR", help="results directory")
        sp.add_argument("--no-progress", action="store_true", help="no progress bar")

    r = sub.add_parser("run", help="run one (small) config and print a results table")
    common(r, config_required=False)
    s = sub.add_parser("sweep", help="run a sweep config into a results directory")
    common(s, config_required=True)
    s.add_argument("--resume", action="store_true",
                   help="finish an interrupted sweep in --out (finished chunks are kept)")
    s.add_argument("--dry-run", action="store_true",
                   help="validate the config and print the plan; build and write nothing")
    rep = sub.add_parser("report", help="markdown table and PNG figures of a results directory")
    rep.add_argument("results", metavar="RESULTS_DIR")
    rep.add_argument("--out", metavar="DIR", help="where to write (default RESULTS_DIR/report)")
    rep.add_argument("--x", default="model.sigma_rbf", help="heatmap x axis key")
    rep.add_argument("--y", default="controller.eta", help="heatmap y axis key")
    rep.add_argument("--facet", default="model.capacity", help="one heatmap panel per value")
    ren = sub.add_parser("render", help="pictures and videos of rollouts (experiments/render.py)")
    ren.add_argument("args", nargs=argparse.REMAINDER, help="arguments for the render script")
    return p


def _load(args):
    from fogpr_jax import config as C

    cfg = C.load_config(args.config) if args.config else C.default_config()
    return C.apply_overrides(cfg, args.overrides)


def _summary_table(out_dir: Path) -> str:
    from fogpr_jax import report as RP

    data, man = RP.load(out_dir)
    metrics = [m for m in RP.metric_names(data, man) if m in _SUMMARY_METRICS] or \
        RP.metric_names(data, man)
    rows = RP.summarize(data, list(man["axis_keys"]), metrics)
    order = list(man["axis_keys"]) + ["n"] + [m for m in _SUMMARY_METRICS if m in rows[0]] + \
        [m for m in rows[0] if m not in _SUMMARY_METRICS and m not in man["axis_keys"] and m != "n"]
    return RP.markdown_table(rows, order)


def _plan_text(spec) -> str:
    combos = spec.combos()
    n_chunks = -(-spec.n_numeric // spec.chunk_size)
    lines = [f"task {spec.structural['task']!r}, {spec.structural['steps']} steps, "
             f"seeds {list(spec.seeds)}"]
    lines += [f"looped   {k}: {list(v)}" for k, v in spec.structural_axes]
    lines += [f"vmapped  {k}: {list(v)}" for k, v in spec.numeric_axes]
    lines.append(f"{len(combos)} structural combo(s) x {spec.n_numeric} rollouts = "
                 f"{len(combos) * spec.n_numeric} rollouts in {len(combos) * n_chunks} chunks "
                 f"of <= {spec.chunk_size}")
    return "\n".join(lines)


def _cmd_run(args, build_fn, sweep: bool) -> int:
    from fogpr_jax import config as C
    from fogpr_jax.sweep import run_sweep

    spec = C.resolve(_load(args))
    if getattr(args, "dry_run", False):
        print(_plan_text(spec))
        return 0
    if args.out:
        out = Path(args.out)
    elif sweep:
        out = Path(spec.output_dir)
    else:
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        out = Path(spec.output_dir) / f"run-{stamp}"
    build = build_fn or default_build_fn()
    try:
        res = run_sweep(spec, build, out, resume=getattr(args, "resume", False),
                        progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"\nfogpr: interrupted; finished chunks are kept in {out}. Continue with:\n"
              f"  fogpr sweep {args.config or 'CONFIG'} --out {out} --resume", file=sys.stderr)
        return 130
    print(f"results: {res.out_dir} ({res.rows_written} rollouts computed, "
          f"{res.chunks_skipped} chunks already done, {res.n_devices} device(s))")
    if not sweep:
        print(_summary_table(res.out_dir))
    return 0


def _cmd_report(args) -> int:
    from fogpr_jax.report import write_report

    files = write_report(args.results, args.out, x=args.x, y=args.y, facet=args.facet)
    print(f"report: {files.markdown}")
    for f in files.figures:
        print(f"figure: {f}")
    return 0


def _cmd_render(args) -> int:
    script = RENDER_SCRIPT
    if not script.is_file():
        raise _CLIError(f"rendering is done by {script}, which is not in this checkout; "
                        "render from a source checkout of fogpr_jax")
    argv = sys.argv
    sys.argv = [str(script), *args.args]
    try:
        runpy.run_path(str(script), run_name="__main__")
    except SystemExit as e:
        return int(e.code or 0) if not isinstance(e.code, str) else 1
    finally:
        sys.argv = argv
    return 0


def main(argv: Sequence[str] | None = None, *, build_fn: Callable | None = None) -> int:
    """Entry point of ``fogpr``; returns the exit status.

    Args:
      argv: arguments (default ``sys.argv[1:]``).
      build_fn: task builder (default ``fogpr_jax.experiment.build_fn``, imported lazily).
    """
    import fogpr_jax

    fogpr_jax.setup()
    args = build_parser().parse_args(argv)
    from fogpr_jax.config import ConfigError
    from fogpr_jax.sweep import SweepError

    try:
        if args.cmd in ("run", "sweep"):
            return _cmd_run(args, build_fn, sweep=args.cmd == "sweep")
        if args.cmd == "report":
            return _cmd_report(args)
        return _cmd_render(args)
    except ConfigError as e:
        print(f"fogpr: config error: {e}", file=sys.stderr)
        return 2
    except (SweepError, _CLIError, FileNotFoundError) as e:
        print(f"fogpr: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
