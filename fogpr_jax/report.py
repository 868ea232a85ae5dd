"""Tables and figures from a results directory: summaries, heatmaps over two axes, error curves.

All functions take ``data``, a dict of numpy columns (``results.to_numpy(results.load_results(d))``)
so they work the same in the CLI, notebooks and tests. Figures are ``matplotlib.figure.Figure``
objects made without pyplot (no global state, no display needed).

Convergence time (``conv_steps``) is the mean of ``steps_to_converge`` over the *successful*
rollouts of a cell (NaN where none succeeded); success rate is the mean of ``success``.
:data:`METRICS` says what each metric means and its unit; :func:`metric_legend` writes that
for the metrics of a table (the unit of the feature error depends on the task's feature: each
scene's ``error_unit`` in :data:`fogpr_jax.sim.registry.SCENES`).
"""

from __future__ import annotations

import io
import itertools
import math
import re
from pathlib import Path
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np

from fogpr_jax import results as _results
from fogpr_jax.sim import registry as _scenes

__all__ = [
    "ReportError",
    "METRICS",
    "error_unit",
    "metric_legend",
    "tasks_of",
    "ReportFiles",
    "load",
    "metric_names",
    "summarize",
    "markdown_table",
    "grid",
    "heatmap_figure",
    "curves_figure",
    "write_report",
    "plot_axes",
    "combinations",
    "CONV",
]

CONV = "conv_steps"  # derived metric: mean steps_to_converge over successful rollouts
_ID_COLUMNS = ("combo", "item", "seed")
_LABELS = {"model.sigma_rbf": "σ_RBF", "controller.eta": "η", "model.capacity": "M",
           "success": "success rate", CONV: "convergence time (steps)",
           "final_error": "final feature error"}


# metric -> (unit, meaning). "feature" is the task's feature unit (error_unit); table cells are
# means over the rollouts of a row, so a 0/1 or count metric reads as a rate or a mean count.
METRICS: dict[str, tuple[str, str]] = {
    "success": ("fraction of rollouts", "the feature error stayed below the tolerance "
                "(metrics.tol) for the last metrics.success_window steps"),
    CONV: ("control steps", "mean steps_to_converge over the successful rollouts (nan: none)"),
    "final_error": ("feature", "||x - x_goal|| after the last step, on the true (noise-free) "
                    "points"),
    "initial_error": ("feature", "||x - x_goal|| before the first step"),
    "error_trace": ("feature", "||x - x_goal|| per step (traces)"),
    "steps_to_converge": ("control steps", "steps until the error entered the tolerance for "
                          "good (the rollout's length if never)"),
    "effort": ("m", "sum over steps of the commanded gripper displacement norm"),
    "sim_failed": ("fraction of rollouts", "the physics became non-finite and was frozen"),
    "n_floored": ("steps per rollout", "commands stopped at the scene's floor (a gripper would "
                  "have gone into the table)"),
    "n_gapped": ("steps per rollout", "commands cut at the scene's gripper_min_gap (the grippers "
                 "would have come closer)"),
    "gp_guard": ("count per rollout", "numerical recoveries in the model (pivot/Schur guards)"),
    "gp_skipped": ("count per rollout", "observations the model skipped (non-finite input)"),
    "lost_frac": ("fraction of points", "feedback points the sensor lost, mean over steps"),
    "stale_frac": ("fraction of points", "feedback points the tracker could not vouch for, "
                   "mean over steps"),
    "track_rmse": ("m", "RMS error of the tracked feedback points against the true ones"),
    "n_invalid": ("steps per rollout", "steps with invalid features (zero command)"),
    "n_nonfinite": ("steps per rollout", "non-finite commands zeroed"),
    "n_query_clipped": ("steps per rollout", "queries shrunk by the trust region"),
    "n_gated": ("steps per rollout", "spans dropped unlearned (too little motion)"),
    "n_saturated": ("steps per rollout", "commands cut to controller.max_speed"),
    "n_unmeasured": ("pairs per rollout", "spans dropped unlearned: an end frame had fewer than "
                     "controller.min_seen of its feedback points measured"),
    "n_stall_explore": ("steps per rollout", "steps with a stall's extra exploration "
                        "(controller.stall_explore)"),
    "n_local": ("steps per rollout", "steps whose command moved toward the local map's "
                "(controller.local_rate)"),
    "gp_sigma_rbf": ("unitless", "the model's σ_RBF at the end (inputs in units of "
                     "controller.dx_scale; nan for models without it)"),
    "gp_sigma_n": ("unitless", "the model's σ_n at the end (outputs in units of "
                   "controller.dp_scale; nan for models without it)"),
    "gp_hyper_clamped": ("count per rollout", "times an adapted σ_RBF/σ_n was clipped to its "
                         "bounds"),
    "gain_boost": ("unitless", "mean multiplier of the gain eta over the episode (adaptive gain, "
                   "controller.gain_adapt; 1 when off)"),
}

def error_unit(task: str) -> str:
    """The unit of ``||x - x_goal||`` on ``task``: the norm of its feature vector."""
    e = _scenes.SCENES.get(task)
    return e.error_unit if e is not None else "the task's feature unit"


class ReportError(ValueError):
    """A report request that does not fit the results (e.g. a plot key that is not an axis)."""


def tasks_of(data: Mapping[str, np.ndarray], manifest: Mapping) -> list[str]:
    """The tasks of a results directory (several when ``task`` is a sweep axis)."""
    if "task" in data:
        return [str(t) for t in _uniques(data["task"])]
    return [str(manifest["spec"]["structural"].get("task"))]


def metric_legend(metrics: Sequence[str], tasks: Sequence[str] = ()) -> str:
    """A markdown list of what each of ``metrics`` means and its unit (unknown names skipped).

    Args:
      metrics: column names (axis and id columns are skipped).
      tasks: the tasks of the results, for the unit of the feature error.
    """
    lines = []
    for m in metrics:
        if m not in METRICS and m != "n":
            continue
        if m == "n":
            lines.append("- `n`: rollouts in the row (seeds × anything not in the row's key)")
            continue
        unit, doc = METRICS[m]
        if unit == "feature":
            units = sorted({error_unit(t) for t in tasks}) or ["the task's feature unit"]
            unit = "; ".join(units) if len(tasks) <= 1 else "; ".join(
                f"{t}: {error_unit(t)}" for t in tasks)
        lines.append(f"- `{m}` [{unit}]: {doc}")
    if not lines:
        return ""
    return "Metrics (means over the rollouts of a row):\n" + "\n".join(lines) + "\n"


class ReportFiles(NamedTuple):
    markdown: Path
    figures: tuple[Path, ...]


def load(results_dir: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """``(data, manifest)`` of a results directory."""
    return _results.to_numpy(_results.load_results(results_dir)), _results.load_manifest(results_dir)


def metric_names(data: Mapping[str, np.ndarray], manifest: Mapping | None = None,
                 traces: bool = False) -> list[str]:
    """Metric columns: scalar ones (default) or (N, T) trace ones (``traces=True``)."""
    axes = set(manifest["axis_keys"]) if manifest else {k for k in data if "." in k}
    out = []
    for k, v in data.items():
        if k in axes or k in _ID_COLUMNS or "." in k:
            continue
        if (v.ndim == 2) == traces and (v.dtype.kind in "biuf"):
            out.append(k)
    return out


def _mask(data: Mapping[str, np.ndarray], where: Mapping[str, Any] | None) -> np.ndarray:
    n = len(next(iter(data.values())))
    m = np.ones(n, bool)
    for k, v in (where or {}).items():
        if k not in data:
            raise KeyError(f"where: no column {k!r}; columns are {sorted(data)}")
        m &= data[k] == v
    return m


def _cell_value(data, idx: np.ndarray, metric: str) -> float:
    if idx.size == 0:
        return math.nan
    if metric == CONV:
        ok = idx[np.asarray(data["success"])[idx].astype(bool)]
        return float(np.mean(data["steps_to_converge"][ok])) if ok.size else math.nan
    return float(np.mean(np.asarray(data[metric])[idx].astype(float)))


def _uniques(col: np.ndarray) -> list:
    return sorted(set(col.tolist()), key=lambda v: (str(type(v)), v))


def summarize(data: Mapping[str, np.ndarray], by: Sequence[str],
              metrics: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """One row per combination of the ``by`` columns: n, the mean of each metric, ``conv_steps``.

    Booleans average to rates. Rows are sorted by the ``by`` values.
    """
    metrics = list(metrics) if metrics is not None else metric_names(data)
    if "success" in data and "steps_to_converge" in data and CONV not in metrics:
        metrics.append(CONV)
    keys = [tuple(r) for r in zip(*(data[b].tolist() for b in by))] if by else [()] * len(data["item"])
    groups: dict[tuple, list[int]] = {}
    for i, k in enumerate(keys):
        groups.setdefault(k, []).append(i)
    rows = []
    for k in sorted(groups, key=lambda t: tuple((str(type(v)), v) for v in t)):
        idx = np.asarray(groups[k])
        row = dict(zip(by, k))
        row["n"] = len(idx)
        for m in metrics:
            row[m] = _cell_value(data, idx, m)
        rows.append(row)
    return rows


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None,
                   floatfmt: str = ".4g") -> str:
    """A GitHub markdown table of ``rows`` (floats formatted with ``floatfmt``)."""
    if not rows:
        return "(no rows)\n"
    columns = list(columns or rows[0].keys())

    def fmt(v):
        if isinstance(v, float):
            return "nan" if math.isnan(v) else format(v, floatfmt)
        return str(v)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(fmt(r.get(c, "")) for c in columns) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def grid(data: Mapping[str, np.ndarray], x: str, y: str | None, metric: str,
         where: Mapping[str, Any] | None = None) -> tuple[list, list, np.ndarray]:
    """Mean of ``metric`` per (y, x) cell over the rows matching ``where``.

    Returns:
      ``(xs, ys, Z)`` with ``Z[j, i]`` the cell (x = xs[i], y = ys[j]); ``ys == [None]`` and Z of
      shape (1, len(xs)) when ``y`` is None; NaN for empty cells.
    """
    m = _mask(data, where)
    xs = _uniques(data[x][m])
    ys = _uniques(data[y][m]) if y else [None]
    Z = np.full((len(ys), len(xs)), np.nan)
    xcol = data[x]
    ycol = data[y] if y else None
    for j, yv in enumerate(ys):
        for i, xv in enumerate(xs):
            sel = m & (xcol == xv)
            if y:
                sel &= ycol == yv
            Z[j, i] = _cell_value(data, np.flatnonzero(sel), metric)
    return xs, ys, Z


def _label(k: str | None) -> str:
    return _LABELS.get(k, k or "")


def _fmt_where(where: Mapping[str, Any]) -> str:
    return ", ".join(f"{_label(k)}={v}" for k, v in where.items())


def heatmap_figure(data: Mapping[str, np.ndarray], x: str, y: str | None, metric: str,
                   facet: str | None = None, where: Mapping[str, Any] | None = None,
                   title: str | None = None):
    """Heatmaps of ``metric`` over x × y, one panel per value of ``facet`` (e.g. M).

    Returns:
      a ``matplotlib.figure.Figure``; panel k's image holds ``grid(...)[2]`` for facet value k.
    """
    from matplotlib.figure import Figure

    m = _mask(data, where)
    facets = _uniques(data[facet][m]) if facet else [None]
    fig = Figure(figsize=(3.6 * len(facets) + 0.8, 3.4), layout="constrained")
    axs = fig.subplots(1, len(facets), squeeze=False)[0]
    is_rate = metric == "success" or np.asarray(data.get(metric, np.zeros(1))).dtype == bool
    cells = []
    for fv in facets:
        w = dict(where or {})
        if facet:
            w[facet] = fv
        cells.append(grid(data, x, y, metric, w))
    finite = np.concatenate([z[np.isfinite(z)] for _, _, z in cells])
    vmin, vmax = (0.0, 1.0) if is_rate else ((finite.min(), finite.max()) if finite.size else (0, 1))
    import matplotlib

    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="0.85")  # grey: no successful rollout
    for ax, fv, (xs, ys, Z) in zip(axs, facets, cells):
        im = ax.imshow(Z, origin="lower", aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax)
        ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, float) else str(v) for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, float) else str(v) for v in ys]
                      if y else [""])
        ax.set_xlabel(_label(x))
        if y:
            ax.set_ylabel(_label(y))
        for (j, i), v in np.ndenumerate(Z):
            ax.text(i, j, "–" if np.isnan(v) else f"{v:.2g}", ha="center", va="center",
                    color="k" if (np.isnan(v) or v >= (vmin + vmax) / 2) else "w", fontsize=8)
        if facet:
            ax.set_title(f"{_label(facet)} = {fv}")
    fig.colorbar(im, ax=list(axs), label=_label(metric))
    head = title or _label(metric)
    if where:
        head += f" ({_fmt_where(where)})"
    fig.suptitle(head)
    return fig


def curves_figure(data: Mapping[str, np.ndarray], trace: str, by: str | None = None,
                  where: Mapping[str, Any] | None = None, title: str | None = None):
    """Mean ``trace`` over time per value of ``by``, with the 25–75 % band.

    Returns:
      a ``Figure`` whose k-th line holds the mean trace of group k (sorted ``by`` values).
    """
    from matplotlib.figure import Figure

    m = _mask(data, where)
    tr = np.asarray(data[trace], float)
    groups = _uniques(data[by][m]) if by else [None]
    fig = Figure(figsize=(5.5, 3.6), layout="constrained")
    ax = fig.subplots()
    t = np.arange(tr.shape[1])
    for g in groups:
        sel = m & (data[by] == g) if by else m
        rows = tr[sel]
        ax.plot(t, rows.mean(0), label=f"{_label(by)} = {g}" if by else "mean")
        lo, hi = np.percentile(rows, [25, 75], axis=0)
        ax.fill_between(t, lo, hi, alpha=0.2)
    ax.set_xlabel("control step")
    ax.set_ylabel(_label(trace))
    ax.legend(fontsize=8)
    head = title or f"{_label(trace)} over time"
    if where:
        head += f" ({_fmt_where(where)})"
    ax.set_title(head, fontsize=10)
    return fig


def _slug(where: Mapping[str, Any]) -> str:
    s = "_".join(f"{k.split('.')[-1]}-{v}" for k, v in where.items())
    return re.sub(r"[^A-Za-z0-9_.-]+", "", s)


def _save(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    _results.atomic_write_bytes(path, buf.getvalue())
    return path


_PREFERRED = ("model.sigma_rbf", "controller.eta", "model.capacity")


def plot_axes(manifest: Mapping, x: str | None = None, y: str | None = None,
              facet: str | None = None) -> tuple[str | None, str | None, str | None, list[str]]:
    """``(x, y, facet, rest)`` for a sweep's heatmaps; ``rest`` are the other axes (one figure
    per combination of their values).

    A key given must be an axis of the sweep; one left ``None`` is σ_RBF / η / M where that is
    an axis, else the sweep's first numeric axes (no facet).

    Raises:
      ReportError naming the valid axes, for a key that is not one or a key given twice.
    """
    axes = list(manifest["axis_keys"])
    num = list(manifest["numeric_axes"])
    given = {"x": x, "y": y, "facet": facet}
    for flag, key in given.items():
        if key is not None and key not in axes:
            raise ReportError(f"--{flag} {key!r} is not an axis of this sweep; its axes are "
                              f"{axes or '(none: a single setting)'}")
    picked = [k for k in given.values() if k is not None]
    if len(set(picked)) != len(picked):
        raise ReportError(f"--x, --y and --facet must be different axes, got x={x!r}, y={y!r}, "
                          f"facet={facet!r}")
    first = lambda *taken: next((k for k in num + axes if k not in taken), None)  # noqa: E731
    px, py, pf = _PREFERRED
    if x is None:
        x = px if px in axes and px not in (y, facet) else first(y, facet)
    if y is None:
        y = py if py in axes and py not in (x, facet) else first(x, facet)
    if facet is None and pf in axes and pf not in (x, y):
        facet = pf
    return x, y, facet, [k for k in axes if k not in (x, y, facet)]


def combinations(data: Mapping[str, np.ndarray], keys: Sequence[str]) -> list[dict[str, Any]]:
    """Every combination of the values of ``keys`` present in ``data`` (``[{}]`` for no keys)."""
    return [dict(zip(keys, vals)) for vals in itertools.product(*(_uniques(data[k]) for k in keys))]


def write_report(results_dir: str | Path, out_dir: str | Path | None = None,
                 x: str | None = None, y: str | None = None,
                 facet: str | None = None) -> ReportFiles:
    """Write ``report.md`` (summary table, metric legend with units) and PNG figures.

    Heatmaps of success rate and convergence time over ``x`` × ``y`` with one panel per ``facet``
    value, one figure per combination of the remaining axes; error-vs-time curves for each trace
    metric. Keys left ``None`` are chosen by :func:`plot_axes`.

    Returns:
      :class:`ReportFiles` (markdown path, figure paths). Default ``out_dir``: RESULTS/report.
    Raises:
      ReportError for a key that is not an axis of the sweep (before anything is written).
    """
    results_dir = Path(results_dir)
    out = Path(out_dir) if out_dir is not None else results_dir / "report"
    data, man = load(results_dir)
    axes = list(man["axis_keys"])
    x, y, facet, rest = plot_axes(man, x, y, facet)
    scalars = metric_names(data, man)
    traces = metric_names(data, man, traces=True)
    figures: list[Path] = []
    heat_metrics = [m for m in ("success", CONV) if m == "success" and "success" in data
                    or m == CONV and {"success", "steps_to_converge"} <= set(data)]
    if not heat_metrics and scalars:
        heat_metrics = [scalars[0]]
    combos = combinations(data, rest)
    if x is not None:
        for w in combos:
            for metric in heat_metrics:
                fig = heatmap_figure(data, x, y, metric, facet=facet, where=w)
                name = f"heatmap_{metric}" + (f"_{_slug(w)}" if w else "") + ".png"
                figures.append(_save(fig, out / name))
    for tr in traces:
        by = next((k for k in rest + [facet, y, x] if k), None)
        fig = curves_figure(data, tr, by=by)
        figures.append(_save(fig, out / f"curves_{tr}.png"))

    summary = summarize(data, axes, scalars)
    cfg = man.get("config", {})
    lines = [f"# Sweep report: {cfg.get('name') or results_dir.name}", "",
             f"- task: `{man['spec']['structural'].get('task')}`, "
             f"{sum(c['n_items'] for c in man['combos'])} rollouts, seeds {man['seeds']}",
             f"- axes: {', '.join(f'`{a}`' for a in axes) or '(none)'}",
             f"- fingerprint `{man['fingerprint']}`, git `{(man.get('git') or {}).get('commit')}`"
             f", jax {man['versions'].get('jax')}",
             "", "## Summary (mean over seeds; `conv_steps` over successful rollouts)", "",
             markdown_table(summary),
             metric_legend([c for c in (summary[0] if summary else {}) if c not in axes],
                           tasks_of(data, man)),
             "## Figures", ""]
    lines += [f"![{p.stem}]({p.relative_to(out).as_posix()})" for p in figures]
    md = out / "report.md"
    _results.atomic_write_bytes(md, ("\n".join(lines) + "\n").encode())
    return ReportFiles(md, tuple(figures))
