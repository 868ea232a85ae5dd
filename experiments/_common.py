"""Shared plumbing of the paper's experiments (``experiments/expN_*.py``).

Each experiment script: ``main(argv) -> dict`` (its table rows and figure paths, for the tests),
``--quick`` (seconds, CI) or the default size (minutes on a 2-core CPU), ``--out DIR`` for the
report (default ``experiments/results/<name>/``). Raw sweep data goes to ``--data DIR``
(default ``results/experiments/<name>/``, git-ignored); only ``report.md``, the PNGs and a small
``summary.json`` are meant to be committed.
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["ROOT", "CONFIGS", "parser", "out_dirs", "load_experiment_config", "load_plain_config", "run_sweep_config",
           "task_tol", "outcome_row", "setup_line", "markdown_table", "write_report", "new_figure", "save_figure", "Timer"]

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs" / "experiments"


def parser(doc: str) -> argparse.ArgumentParser:
    """The common command line: ``--quick``, ``--out``, ``--data``, ``--set key=value``."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny sizes (seconds; used by the tests)")
    ap.add_argument("--out", default=None, help="report folder (default experiments/results/NAME)")
    ap.add_argument("--data", default=None, help="raw data folder (default results/experiments/NAME)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="dotted config override applied after the mode's (repeatable)")
    return ap


def out_dirs(name: str, args) -> tuple[Path, Path]:
    """``(report_dir, data_dir)``, created; a previous data dir of this name is replaced."""
    out = Path(args.out) if args.out else ROOT / "experiments" / "results" / name
    data = Path(args.data) if args.data else ROOT / "results" / "experiments" / name
    out.mkdir(parents=True, exist_ok=True)
    if data.exists():
        shutil.rmtree(data)
    data.mkdir(parents=True)
    return out, data


def load_experiment_config(name: str, quick: bool, overrides: Sequence[str] = ()) -> dict:
    """``configs/experiments/<name>.yaml`` (``<name>_quick.yaml`` with ``quick``) plus overrides.

    Both files are plain sweep configs (``fogpr sweep FILE`` runs them); the quick one has the
    full-size file as its ``base:``.
    """
    from fogpr_jax import config

    cfg = config.load_config(CONFIGS / f"{name}{'_quick' if quick else ''}.yaml")
    return config.apply_overrides(cfg, list(overrides))


def load_plain_config(name: str, quick: bool, overrides: Sequence[str] = ()) -> dict:
    """A non-sweep experiment file: top-level settings, ``modes.quick``/``modes.default`` dicts
    merged over them, then ``key=value`` overrides (top-level keys, values parsed as YAML).
    These live in ``configs/experiments/plain/``: they are not sweep configs."""
    import yaml

    cfg = yaml.safe_load((CONFIGS / "plain" / f"{name}.yaml").read_text()) or {}
    modes = cfg.pop("modes", {}) or {}
    cfg.update(modes.get("quick" if quick else "default", {}) or {})
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"--set expects key=value, got {item!r}")
        k, v = item.split("=", 1)
        if k not in cfg:
            raise ValueError(f"--set {k}: unknown key; known: {', '.join(sorted(cfg))}")
        cfg[k] = yaml.safe_load(v)
    return cfg


def run_sweep_config(cfg: Mapping, data_dir: Path) -> dict[str, np.ndarray]:
    """Run ``cfg`` with the sweep runner into ``data_dir``; return its columns as numpy."""
    from fogpr_jax import experiment, report, sweep

    sweep.run_sweep(cfg, experiment.build_fn, data_dir, progress=False)
    data, _ = report.load(data_dir)
    return data


def task_tol(spec) -> float:
    """The success tolerance the rollout uses (``metrics.tol`` or the scene's default)."""
    from fogpr_jax.sim import registry

    tol = spec.structural.get("metrics.tol")
    return registry.entry(spec.structural["task"]).tol if tol is None else float(tol)


def outcome_row(head: Mapping[str, Any], data: Mapping[str, np.ndarray], sel: np.ndarray) -> dict:
    """Success rate, final/initial error (mean and std), convergence steps of the rows ``sel``."""
    ok = np.asarray(data["success"][sel], bool)
    fe = np.asarray(data["final_error"][sel], float)
    conv = np.asarray(data["steps_to_converge"][sel], float)
    row = dict(head)
    row.update({
        "n": int(sel.sum()),
        "success": float(ok.mean()),
        "initial_error": float(np.mean(data["initial_error"][sel])),
        "final_error": float(fe.mean()),
        "final_error_std": float(fe.std()),
        "conv_steps": float(conv[ok].mean()) if ok.any() else float("nan"),
        "sim_failed": int(np.sum(data["sim_failed"][sel])),
        "gp_guard": int(np.sum(data["gp_guard"][sel])),
    })
    return row


def setup_line(spec, quick: bool, wall_s: float) -> str:
    """One line: task, steps, seeds, mode and wall time of a sweep-config experiment."""
    s = spec.structural
    return (f"Task `{s['task']}`, {s['steps']} steps, seeds {list(spec.seeds)}, mirror "
            f"{s['controller.mirror']}, pinned {dict(spec.numeric)}; mode "
            f"{'quick' if quick else 'default'}; wall time {wall_s:.0f} s (shared 2-core CPU).")


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None) -> str:
    from fogpr_jax import report

    return report.markdown_table(rows, columns)


def write_report(out: Path, title: str, blocks: Sequence[str], figures: Sequence[tuple[Path, str]],
                 summary: Mapping[str, Any]) -> Path:
    """``report.md`` (title, text blocks, figures with captions) and ``summary.json``."""
    lines = [f"# {title}", ""]
    for b in blocks:
        lines += [b, ""]
    if figures:
        lines += ["## Figures", ""]
        for p, caption in figures:
            lines += [f"![{Path(p).stem}]({Path(p).relative_to(out).as_posix()})", "", f"*{caption}*", ""]
    md = out / "report.md"
    md.write_text("\n".join(lines))
    (out / "summary.json").write_text(json.dumps(_plain(summary), indent=1, sort_keys=True) + "\n")
    return md


def _plain(x):
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return _plain(x.tolist())
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def new_figure(ncols: int = 1, size=(5.0, 3.4)):
    """A pyplot-free figure with ``ncols`` axes (no global state, no display)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size[0] * ncols, size[1]), layout="constrained")
    axes = fig.subplots(1, ncols, squeeze=False)[0]
    return fig, list(axes)


def save_figure(fig, path: Path) -> Path:
    fig.savefig(path, dpi=90)
    return path


class Timer:
    """``with Timer() as t: ...``; ``t.s`` is the wall time in seconds."""

    def __enter__(self):
        self.t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.s = time.perf_counter() - self.t0
        return False
