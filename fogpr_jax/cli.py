"""The ``fogpr`` command line: run, sweep, report, render.

    fogpr run [CONFIG] [--set key=value ...] [--out DIR]     a small sweep, prints a results table
    fogpr sweep CONFIG [--set ...] [--out DIR] [--resume]    a full sweep into a results dir
    fogpr run|sweep ... --dry-run                            the plan and a time estimate only
    fogpr report RESULTS_DIR [--out DIR] [--x KEY ...]       report.md + PNG figures
    fogpr render [--scene NAME] [--robot] [--steps N] [--out FILE.png|.gif|.mp4]

``fogpr run`` with no CONFIG runs the embedded default (``fogpr_jax/default_config.yaml``: a
small FO-GPR sweep on the peg-in-hole task with stretchable fabric). Both ``run`` and ``sweep``
write into one results directory, ``--out`` or else the config's ``output.dir`` (the
quick-start's is ``results/quickstart``); ``run`` goes on with a directory that holds the same
config (nothing finished is computed again), ``sweep`` does with ``--resume``. Ctrl-C stops
promptly, keeps every finished chunk, prints the command that continues the run, and exits 130.
Every command calls :func:`fogpr_jax.setup` (float64, MJX CPU flag) before JAX starts.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from importlib import resources
from pathlib import Path
from typing import Callable, Sequence

__all__ = ["main", "build_parser", "default_build_fn", "default_config_path", "resume_command"]

_SUMMARY_METRICS = ("success", "conv_steps", "final_error", "steps_to_converge", "sim_failed",
                    "effort", "gp_guard")


class _CLIError(Exception):
    pass


def default_build_fn() -> Callable:
    """The real task builder, ``fogpr_jax.experiment.build_fn`` (imported on first use: it loads
    JAX and every layer)."""
    from fogpr_jax.experiment import build_fn

    return build_fn


def default_config_path() -> Path:
    """Where the embedded default config (``fogpr run`` with no CONFIG) is installed."""
    return Path(str(resources.files("fogpr_jax").joinpath("default_config.yaml")))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fogpr", description="FO-GPR visual-servo experiments.")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    def common(sp, config_required: bool):
        if config_required:
            sp.add_argument("config", metavar="CONFIG", help="YAML config or sweep file")
        else:
            sp.add_argument("config", metavar="CONFIG", nargs="?",
                            help=f"YAML config (default: the embedded quick-start config, "
                                 f"{default_config_path()})")
        sp.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                        help="override a config key, e.g. --set controller.eta=0.5 (repeatable; "
                             "a list value makes it a sweep axis)")
        sp.add_argument("--out", metavar="DIR",
                        help="results directory (default: the config's output.dir)")
        sp.add_argument("--no-progress", action="store_true", help="no progress bar")
        sp.add_argument("--dry-run", action="store_true",
                        help="validate the config, print the plan and an estimate of the run "
                             "time (cost model, no probe); build and write nothing")

    r = sub.add_parser("run", help="run one (small) config and print a results table",
                       description="Run a config and print its results table. A results "
                                   "directory that holds the same config is continued.")
    common(r, config_required=False)
    s = sub.add_parser("sweep", help="run a sweep config into a results directory")
    common(s, config_required=True)
    s.add_argument("--resume", action="store_true",
                   help="finish an interrupted sweep in --out (finished chunks are kept)")
    rep = sub.add_parser("report", help="markdown table and PNG figures of a results directory")
    rep.add_argument("results", metavar="RESULTS_DIR")
    rep.add_argument("--out", metavar="DIR", help="where to write (default RESULTS_DIR/report)")
    rep.add_argument("--x", default=None, metavar="KEY",
                     help="heatmap x axis (an axis of the sweep; default model.sigma_rbf if it "
                          "is one, else the first numeric axis)")
    rep.add_argument("--y", default=None, metavar="KEY",
                     help="heatmap y axis (default controller.eta if it is an axis)")
    rep.add_argument("--facet", default=None, metavar="KEY",
                     help="one heatmap panel per value of this axis (default model.capacity "
                          "if it is an axis)")
    _render_args(sub.add_parser(
        "render", help="pictures and videos of a scene's goal motion (PNG/GIF/MP4)",
        description="Render a MuJoCo scene's scripted goal motion offscreen (MUJOCO_GL=egl "
                    "unless set). The output's suffix picks the format: .png the last frame, "
                    ".gif or .mp4 every frame."))
    return p


def _render_args(ren) -> None:
    # The scene table imports no MuJoCo (MUJOCO_GL is set first, in _cmd_render).
    from fogpr_jax.sim import registry

    scenes = list(registry.mujoco_scenes())
    ren.add_argument("--scene", "--task", dest="scene", default="rolled_towel", choices=scenes,
                     metavar="NAME", help=f"MuJoCo scene: {', '.join(scenes)} (default "
                                          "rolled_towel)")
    ren.add_argument("--backend", default="c", choices=("c", "warp"),
                     help="physics backend (default c: MuJoCo C)")
    ren.add_argument("--robot", action=argparse.BooleanOptionalAction, default=False,
                     help="draw the YuMi and move the grippers through its IK (default off)")
    ren.add_argument("--steps", type=int, default=None, metavar="N",
                     help="control steps of the goal motion to play (default: all of it; 0: the "
                          "start state; past its end the object settles)")
    ren.add_argument("--seed", type=int, default=0)
    ren.add_argument("--size", default="640x480", metavar="WxH", help="pixels (default 640x480)")
    ren.add_argument("--fps", type=float, default=None,
                     help="video frame rate (default: real time, 1 / control period)")
    ren.add_argument("--out", metavar="FILE",
                     help="output file: .png, .gif or .mp4 (default results/renders/SCENE.png, "
                          "git-ignored)")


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
    legend = RP.metric_legend([c for c in order if c in rows[0]], RP.tasks_of(data, man))
    return RP.markdown_table(rows, order) + "\n" + legend


def _plan_text(spec) -> str:
    from fogpr_jax import cost

    combos = spec.combos()
    n_chunks = -(-spec.n_numeric // spec.chunk_size)
    lines = [f"task {spec.structural['task']!r}, {spec.structural['steps']} steps, "
             f"seeds {list(spec.seeds)}"]
    lines += [f"looped   {k}: {list(v)}" for k, v in spec.structural_axes]
    lines += [f"vmapped  {k}: {list(v)}" for k, v in spec.numeric_axes]
    lines.append(f"{len(combos)} structural combo(s) x {spec.n_numeric} rollouts = "
                 f"{len(combos) * spec.n_numeric} rollouts in {len(combos) * n_chunks} chunks "
                 f"of <= {spec.chunk_size}")
    lines.append(cost.estimate(spec).text())
    return "\n".join(lines)


def resume_command(cmd: str, config: str | None, overrides: Sequence[str], out: str | Path) -> str:
    """The shell command (quoted) that continues ``fogpr run``/``fogpr sweep`` into ``out``."""
    argv = ["fogpr", cmd] + ([config] if config else [])
    for o in overrides:
        argv += ["--set", o]
    argv += ["--out", str(out)]
    if cmd == "sweep":
        argv.append("--resume")
    return shlex.join(argv)


def _interrupt_text(args, out: Path, exc) -> str:
    cmd = resume_command(args.cmd, args.config, args.overrides, out)
    res = getattr(exc, "result", None)
    left = getattr(exc, "chunks_left", None)
    if res is not None and left is not None:
        done = res.chunks_run + res.chunks_skipped
        state = f"{done} of {done + left} chunks are done"
    else:
        state = "finished chunks are kept"
    if left == 0:  # the interrupt came during the last chunk, which was written
        cmd = cmd if args.cmd == "run" else shlex.join(["fogpr", "report", str(out)])
    lines = [f"\nfogpr: interrupted; {state} in {out}.",
             "Every chunk is done; see the results with:" if left == 0 else "Continue with:",
             f"  {cmd}"]
    if args.cmd == "run" and not args.config:
        lines.append(f"(the embedded default config is {default_config_path()})")
    return "\n".join(lines)


def _cmd_run(args, build_fn, sweep: bool) -> int:
    from fogpr_jax import config as C
    from fogpr_jax.sweep import run_sweep

    spec = C.resolve(_load(args))
    if args.dry_run:
        print(_plan_text(spec))
        return 0
    out = Path(args.out) if args.out else Path(spec.output_dir)
    build = build_fn or default_build_fn()
    try:
        # `run` goes on with a directory of the same config; `sweep` asks for --resume.
        res = run_sweep(spec, build, out, resume=args.resume if sweep else True,
                        progress=not args.no_progress)
    except KeyboardInterrupt as e:
        print(_interrupt_text(args, out, e), file=sys.stderr)
        if getattr(e, "abandoned", False):
            _ABANDONED[0] = True
        return 130
    print(f"results: {res.out_dir} ({res.rows_written} rollouts computed, "
          f"{res.chunks_skipped} chunks already done, {res.n_devices} device(s))")
    if not sweep:
        print(_summary_table(res.out_dir))
    else:
        print(f"report: fogpr report {shlex.quote(str(res.out_dir))}")
    return 0


def _cmd_report(args) -> int:
    from fogpr_jax.report import write_report

    files = write_report(args.results, args.out, x=args.x, y=args.y, facet=args.facet)
    print(f"report: {files.markdown}")
    for f in files.figures:
        print(f"figure: {f}")
    return 0


def _cmd_render(args) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")  # before mujoco is first imported
    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise _CLIError(f"--size must be WIDTHxHEIGHT in pixels, e.g. 640x480; got {args.size!r}")
    if args.steps is not None and args.steps < 0:
        raise _CLIError(f"--steps must be >= 0, got {args.steps}")
    from fogpr_jax.sim import render

    try:
        r = render.render(args.scene, args.out, backend=args.backend, robot=args.robot,
                          steps=args.steps, seed=args.seed, width=w, height=h, fps=args.fps)
    except (ValueError, RuntimeError) as e:
        raise _CLIError(str(e)) from None
    print(f"{args.scene}: {r.path} ({r.frames} frame(s); the object moved up to {r.moved:.3f} m)")
    return 0


_ABANDONED = [False]  # a second Ctrl-C left a chunk computing in a daemon thread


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
    from fogpr_jax.report import ReportError
    from fogpr_jax.sweep import SweepError

    _ABANDONED[0] = False
    try:
        if args.cmd in ("run", "sweep"):
            rc = _cmd_run(args, build_fn, sweep=args.cmd == "sweep")
        elif args.cmd == "report":
            rc = _cmd_report(args)
        else:
            rc = _cmd_render(args)
    except ConfigError as e:
        print(f"fogpr: config error: {e}", file=sys.stderr)
        return 2
    except (SweepError, ReportError, _CLIError, FileNotFoundError) as e:
        print(f"fogpr: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # outside a sweep (render, report, loading): nothing half-written
        print("\nfogpr: interrupted", file=sys.stderr)
        return 130
    if _ABANDONED[0] and argv is None:
        # The `fogpr` command after a second Ctrl-C: end now. Waiting for the abandoned chunk
        # is what the user refused, and a normal exit would wait for it (or abort in XLA).
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(rc)
    return rc


if __name__ == "__main__":
    sys.exit(main())
