"""Reports (fogpr_jax/report.py) on a small toy sweep, checked against the toy's closed form."""

import matplotlib.image as mpimg
import numpy as np
import pytest

from fogpr_jax import report as RP
from fogpr_jax.sweep import run_sweep

from toy_task import KIND_OFFSET, ToyBuilder, toy_config, toy_reference

SIGMAS, ETAS, CAPS, SEEDS, STEPS = (0.3, 0.6, 0.9), (0.25, 0.5), (100, 200), (0, 1, 2), 12


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    cfg = toy_config()
    cfg["axes"]["model.capacity"] = list(CAPS)
    out = tmp_path_factory.mktemp("rep") / "r"
    run_sweep(cfg, ToyBuilder(), out, progress=False)
    return out


def _ref(kind, s, e, m):
    return [toy_reference(s, e, m, 0.0, sd, STEPS, KIND_OFFSET[kind]) for sd in SEEDS]


def test_grid_holds_success_rate_and_convergence_time_per_cell(sweep_dir):
    data, _ = RP.load(sweep_dir)
    where = {"model.kind": "fogpr", "model.capacity": 200}
    xs, ys, Z = RP.grid(data, "model.sigma_rbf", "controller.eta", "success", where)
    _, _, T = RP.grid(data, "model.sigma_rbf", "controller.eta", RP.CONV, where)
    assert xs == list(SIGMAS) and ys == list(ETAS)
    for j, e in enumerate(ETAS):
        for i, s in enumerate(SIGMAS):
            refs = _ref("fogpr", s, e, 200)
            assert Z[j, i] == pytest.approx(np.mean([r["success"] for r in refs]))
            ok = [r["steps_to_converge"] for r in refs if r["success"]]
            if ok:
                assert T[j, i] == pytest.approx(np.mean(ok))
            else:
                assert np.isnan(T[j, i])
    assert 0 < np.nanmean(Z) < 1


def test_summarize_groups_and_averages_like_numpy(sweep_dir):
    data, _ = RP.load(sweep_dir)
    rows = RP.summarize(data, ["model.kind", "model.capacity"], ["final_error", "success"])
    assert [(r["model.kind"], r["model.capacity"]) for r in rows] == [
        ("fogpr", 100), ("fogpr", 200), ("linear", 100), ("linear", 200)]
    for r in rows:
        refs = [x for s in SIGMAS for e in ETAS
                for x in _ref(r["model.kind"], s, e, r["model.capacity"])]
        assert r["n"] == len(refs) == 18
        assert r["final_error"] == pytest.approx(np.mean([x["final_error"] for x in refs]), rel=1e-12)
        assert r["success"] == pytest.approx(np.mean([x["success"] for x in refs]))


def test_markdown_table_lists_every_row_and_formats_numbers():
    md = RP.markdown_table([{"a": 1, "b": 0.123456}, {"a": 2, "b": float("nan")}])
    lines = md.strip().splitlines()
    assert lines[0] == "| a | b |" and lines[1] == "|---|---|"
    assert lines[2] == "| 1 | 0.1235 |" and lines[3] == "| 2 | nan |"


def test_heatmap_figure_draws_the_grid_of_each_facet(sweep_dir):
    data, _ = RP.load(sweep_dir)
    fig = RP.heatmap_figure(data, "model.sigma_rbf", "controller.eta", "success",
                            facet="model.capacity", where={"model.kind": "linear"})
    panels = [ax for ax in fig.axes if ax.images]
    assert len(panels) == 2
    for ax, m in zip(panels, CAPS):
        _, _, Z = RP.grid(data, "model.sigma_rbf", "controller.eta", "success",
                          {"model.kind": "linear", "model.capacity": m})
        np.testing.assert_array_equal(np.asarray(ax.images[0].get_array()), Z)
        assert ax.get_title() == f"M = {m}"


def test_curves_figure_plots_the_mean_trace_per_group(sweep_dir):
    data, _ = RP.load(sweep_dir)
    fig = RP.curves_figure(data, "error_trace", by="model.kind")
    lines = fig.axes[0].get_lines()
    for line, kind in zip(lines, ("fogpr", "linear")):
        ref = np.mean([x["error_trace"] for s in SIGMAS for e in ETAS for m in CAPS
                       for x in _ref(kind, s, e, m)], axis=0)
        np.testing.assert_allclose(line.get_ydata(), ref, rtol=1e-12)


def test_write_report_writes_markdown_and_pngs_of_the_sweep(sweep_dir, tmp_path):
    files = RP.write_report(sweep_dir, tmp_path / "rep")
    names = sorted(p.name for p in files.figures)
    assert names == sorted(["heatmap_success_kind-fogpr.png", "heatmap_conv_steps_kind-fogpr.png",
                            "heatmap_success_kind-linear.png", "heatmap_conv_steps_kind-linear.png",
                            "curves_error_trace.png"])
    for p in files.figures:
        img = mpimg.imread(p)
        assert img.ndim == 3 and img.shape[0] > 100 and img.std() > 0.01  # a drawn picture
        assert f"]({p.name})" in files.markdown.read_text()
    md = files.markdown.read_text()
    rows = [l for l in md.splitlines() if l.startswith("| fogpr") or l.startswith("| linear")]
    assert len(rows) == 2 * len(SIGMAS) * len(ETAS) * len(CAPS)
    # the row for (fogpr, 0.6, 0.5, 100): success rate from the closed form
    row = next(l for l in rows if l.startswith("| fogpr | 0.6 | 0.5 | 100 |"))
    cols = [c.strip() for c in md.splitlines()[[i for i, l in enumerate(md.splitlines())
                                                 if l.startswith("| model.kind")][0]].split("|")]
    vals = [c.strip() for c in row.split("|")]
    ref = np.mean([x["success"] for x in _ref("fogpr", 0.6, 0.5, 100)])
    assert float(vals[cols.index("success")]) == pytest.approx(ref, abs=1e-3)


def test_a_sweep_over_one_axis_gets_one_row_heatmaps_and_no_axes_gets_curves(tmp_path):
    one = tmp_path / "one"
    run_sweep(toy_config(axes={"controller.eta": [0.25, 0.5]}), ToyBuilder(), one, progress=False)
    files = RP.write_report(one)
    assert sorted(p.name for p in files.figures) == ["curves_error_trace.png",
                                                     "heatmap_conv_steps.png", "heatmap_success.png"]
    data, _ = RP.load(one)
    xs, ys, Z = RP.grid(data, "controller.eta", None, "success")
    ref = [np.mean([toy_reference(0.6, e, 200, 0.0, sd, STEPS, 0.0)["success"] for sd in SEEDS])
           for e in (0.25, 0.5)]
    assert xs == [0.25, 0.5] and ys == [None] and Z.shape == (1, 2)
    np.testing.assert_allclose(Z[0], ref)
    none = tmp_path / "none"
    run_sweep(toy_config(axes={}), ToyBuilder(), none, progress=False)
    files = RP.write_report(none)
    assert [p.name for p in files.figures] == ["curves_error_trace.png"]
    assert "| 3 |" in files.markdown.read_text()  # one summary row of n = 3 seeds


def test_plot_keys_that_are_not_axes_fail_naming_the_axes_and_defaults_fall_back(sweep_dir):
    _, man = RP.load(sweep_dir)
    axes = man["axis_keys"]
    with pytest.raises(RP.ReportError, match=r"--x 'model\.sigma_n' is not an axis") as e:
        RP.plot_axes(man, x="model.sigma_n")
    assert str(axes) in str(e.value)
    with pytest.raises(RP.ReportError, match="must be different axes"):
        RP.plot_axes(man, x="controller.eta", y="controller.eta")
    with pytest.raises(RP.ReportError, match="--facet"):
        RP.write_report(sweep_dir, sweep_dir / "nope", facet="seed")
    assert not (sweep_dir / "nope").exists()
    assert RP.plot_axes(man) == ("model.sigma_rbf", "controller.eta", "model.capacity",
                                 ["model.kind"])
    assert RP.plot_axes(man, x="controller.eta", facet="model.kind") == (
        "controller.eta", "model.sigma_rbf", "model.kind", ["model.capacity"])


def test_every_rollout_metric_has_a_meaning_and_a_unit_and_every_task_an_error_unit():
    from fogpr_jax import config as C
    from fogpr_jax.rollout import Metrics

    assert set(Metrics._fields) - set(RP.METRICS) == set()
    fallback = RP.error_unit("not a task")
    assert all(RP.error_unit(t) != fallback for t in C.TASKS)
    assert RP.error_unit("towel_folding").startswith("m (positions of three points")
    assert RP.error_unit("rolled_towel").startswith("m ")


def test_the_report_explains_its_columns_with_units(sweep_dir, tmp_path):
    md = RP.write_report(sweep_dir, tmp_path / "rep").markdown.read_text()
    legend = md.split("Metrics (means over the rollouts of a row):", 1)[1].split("## Figures")[0]
    assert "- `final_error` [m (positions of two rope points)]:" in legend
    assert "- `conv_steps` [control steps]:" in legend
    assert "- `success` [fraction of rollouts]:" in legend
    # a task axis: one unit per task
    text = RP.metric_legend(["final_error"], ["rolled_towel", "towel_folding"])
    assert "rolled_towel: m (centroid" in text and "towel_folding: m (positions of three" in text
