"""The paper's experiments (experiments/expN_*.py) in their --quick size: files and claims.

Each script runs once per module (fixtures) into a temporary folder; the tests check the files
it writes and properties of its numbers that the paper claims where they are robust at this
size. No timing assertions (speed is machine-dependent): exp1 is checked on what each model
stores, not on its milliseconds.
"""

from __future__ import annotations

import importlib
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # each experiment script runs once

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def _run(name: str, tmp_path_factory, *extra):
    if str(EXPERIMENTS) not in sys.path:
        sys.path.insert(0, str(EXPERIMENTS))
    mod = importlib.import_module(name)
    base = tmp_path_factory.mktemp(name)
    res = mod.main(["--quick", "--out", str(base / "report"), "--data", str(base / "data"), *extra])
    return res, base / "report"


def _check_files(res, out: Path):
    md = out / "report.md"
    assert md.is_file() and res["report"] == md
    text = md.read_text()
    assert "|---|" in text, "the report has no markdown table"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["quick"] is True
    assert res["figures"], "no figures written"
    for p in res["figures"]:
        p = Path(p)
        assert p.is_file() and p.stat().st_size > 1000 and p.read_bytes()[:4] == b"\x89PNG"
        assert p.relative_to(out).as_posix() in text, f"{p.name} is not linked from report.md"


@pytest.fixture(scope="module")
def exp1(tmp_path_factory):
    return _run("exp1_timing", tmp_path_factory)


@pytest.fixture(scope="module")
def exp2(tmp_path_factory):
    return _run("exp2_forgetting", tmp_path_factory)


@pytest.fixture(scope="module")
def exp3(tmp_path_factory):
    return _run("exp3_offline", tmp_path_factory)


@pytest.fixture(scope="module")
def exp4(tmp_path_factory):
    return _run("exp4_linear", tmp_path_factory)


@pytest.fixture(scope="module")
def exp5(tmp_path_factory):
    return _run("exp5_sweeps", tmp_path_factory)


def test_exp1_writes_its_report_and_figure(exp1):
    _check_files(*exp1)


def test_exp1_fogpr_stores_at_most_M_while_standard_gpr_keeps_every_point(exp1):
    res, _ = exp1
    M = res["M"]
    assert any(r["N"] > M for r in res["rows"]), "the quick sizes must exceed M"
    for r in res["rows"]:
        assert r["fogpr_stored"] == min(r["N"], M)
        assert r["standard_stored"] == r["N"]
        assert r["fogpr_guard"] == 0 and r["standard_guard"] == 0
        for k in ("fogpr_step_ms", "standard_step_ms", "fogpr_cycle_ms", "standard_cycle_ms"):
            assert math.isfinite(r[k]) and r[k] > 0
    counts = np.asarray(res["fogpr_counts"])
    assert np.all(np.diff(counts) >= 0) and counts.max() == M
    assert counts[M - 1] == M  # fills one point per observation, then stays at M


def test_exp1_standard_gpr_shortcut_equals_its_real_updates():
    import jax

    from fogpr_jax import gp

    if str(EXPERIMENTS) not in sys.path:
        sys.path.insert(0, str(EXPERIMENTS))
    exp1 = importlib.import_module("exp1_timing")
    n = 12
    X, Y = exp1.stream(n, 4, 6, seed=3)
    model = gp.make("standard_gpr", max_points=n, dim_x=4, dim_y=6)
    params = gp.GPParams()
    s, counts = model.init(params), []
    for t in range(n):
        s = model.update(s, params, X[t], Y[t])
        counts.append(int(s.count))
    assert counts == list(range(1, n + 1))  # standard GPR keeps every point
    short = exp1.standard_state(model, params, X, Y)
    for name in ("X", "Y", "mask", "count", "n_updates"):
        np.testing.assert_array_equal(np.asarray(getattr(short, name)), np.asarray(getattr(s, name)))
    for name in ("L", "W"):
        np.testing.assert_allclose(np.asarray(getattr(short, name)), np.asarray(getattr(s, name)),
                                   rtol=1e-10, atol=1e-12)
    q = jax.numpy.asarray(X[5] * 0.5)
    np.testing.assert_allclose(np.asarray(model.predict(short, params, q)[0]),
                               np.asarray(model.predict(s, params, q)[0]), rtol=1e-9, atol=1e-12)


def test_exp2_writes_its_report_and_figure(exp2):
    _check_files(*exp2)


def test_exp2_fogpr_final_command_is_smaller_than_standard_gpr(exp2):
    rows = exp2[0]["rows"]
    fo, sg = rows["fogpr"], rows["standard_gpr"]
    assert fo["stored"] < sg["stored"]
    assert fo["error_at_switch"] == pytest.approx(sg["error_at_switch"], rel=1e-9), \
        "the random phase must be the same for both models (same seeds)"
    assert fo["success"] == 1.0 and sg["success"] == 1.0  # both reach the goal...
    # ...but standard GPR's output stalls there (the random moves it keeps bias the prediction
    # at dx ~ 0) while FO-GPR's keeps decaying: ~10x apart at this size with the normalised mean
    # (~300x with the plain-SGD mean, whose larger W carried more of the bias), asserted 5x.
    assert fo["cmd_norm_final_mm"] < 0.2 * sg["cmd_norm_final_mm"]


def test_exp3_writes_its_report_and_figure(exp3):
    _check_files(*exp3)


def test_exp3_online_gpr_ends_closer_to_the_goal_than_offline_gpr(exp3):
    res, _ = exp3
    # the models alone ("fogpr", "offline_gpr": local map off) and in the shared controller (+map)
    assert set(res["rows"]) == {"fogpr", "offline_gpr", "fogpr+map", "offline_gpr+map"}
    assert {r["local_rate"] for r in res["rows"].values()} == {0.0, 0.1}
    on, off = res["rows"]["fogpr"], res["rows"]["offline_gpr"]
    for r in res["rows"].values():
        assert r["initial_error"] == pytest.approx(on["initial_error"], rel=1e-12)
    assert on["final_error"] < on["initial_error"]
    assert on["final_error"] < off["final_error"]
    # the curves are the per-seed traces of every row, same shape
    assert len({c.shape for c in res["curves"].values()}) == 1


def test_exp4_writes_its_report_and_figures(exp4):
    _check_files(*exp4)


def test_exp4_linear_model_is_sensitive_to_its_learning_rate(exp4):
    res, _ = exp4
    for task in {r["task"] for r in res["lr_rows"]}:
        rows = sorted((r for r in res["lr_rows"] if r["task"] == task), key=lambda r: r["linear_lr"])
        err = [r["final_error"] for r in rows]
        best = int(np.argmin(err))
        assert 0 < best < len(err) - 1, f"{task}: best linear_lr at the edge of the grid: {err}"
        assert min(err[0], err[-1]) > 1.5 * err[best]
    kinds = {(r["task"], r["model"]) for r in res["rows"]}
    assert {m for _, m in kinds} == {"fogpr", "linear"}


def test_exp5_writes_a_report_per_study(exp5):
    res, out = exp5
    _check_files(res, out)
    for task, studies in res["results"].items():
        for study in ("grid", "forgetting"):
            rep = Path(studies[study]["report"])
            assert rep.is_file() and rep.parent == out / f"exp5_{task}_{study}"
            names = {Path(p).name for p in studies[study]["figures"]}
            assert any(n.startswith("heatmap_success") for n in names)


def test_exp5_grid_covers_every_cell_and_its_params_reach_the_rollouts(exp5):
    res, _ = exp5
    for task, studies in res["results"].items():
        rows = studies["grid"]["rows"]
        cells = {(r["model.sigma_rbf"], r["controller.eta"], r["model.capacity"]) for r in rows}
        sizes = [len({c[i] for c in cells}) for i in range(3)]
        assert len(cells) == len(rows) == np.prod(sizes) and min(sizes) >= 2
        errs = np.array([r["final_error"] for r in rows])
        assert np.all(np.isfinite(errs)) and np.ptp(errs) > 0, "every cell gave the same result"
        for r in rows:
            assert 0.0 <= r["success"] <= 1.0
        pol = {r["model.forgetting"] for r in studies["forgetting"]["rows"]}
        assert pol == {"max_rowsum", "oldest", "min_contribution"}
        f_errs = np.array([r["final_error"] for r in studies["forgetting"]["rows"]])
        assert np.ptp(f_errs) > 0, "the forgetting policy made no difference at M < steps"
