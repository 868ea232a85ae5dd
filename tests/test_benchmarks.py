"""The benchmark harness (benchmarks/_harness.py) and the tables printed from the committed results."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def harness():
    sys.path.insert(0, str(BENCH))
    try:
        import _harness

        yield _harness
    finally:
        sys.path.remove(str(BENCH))


def test_timeit_times_each_repeat_after_the_warmup(harness):
    calls = []
    t = harness.timeit(lambda x: calls.append(x), 1, reps=3, warmup=2)
    assert len(calls) == 5 and len(t.times) == 3
    assert t.min <= t.median and all(s >= 0 for s in t.times)


def test_interleaved_rounds_give_seconds_per_call(harness):
    order = []
    res = harness.interleaved({"a": lambda: order.append("a"), "b": lambda: order.append("b")}, 2,
                              calls={"a": 10, "b": 1})
    assert order == ["a", "b", "a", "b"]
    assert len(res["a"].wall) == 2 and len(res["b"].cpu) == 2


def test_write_json_adds_provenance_and_leaves_no_temporary_file(harness, tmp_path):
    path = harness.write_json(tmp_path / "sub" / "x.json", {"rows": [1, 2]})
    doc = json.loads(path.read_text())
    assert doc["rows"] == [1, 2]
    prov = doc["provenance"]
    assert {"date", "git_commit", "versions", "cpu_count", "device", "wall_s"} <= set(prov)
    assert prov["versions"]["jax"] and prov["device"]["platform"]
    assert [p.name for p in path.parent.iterdir()] == ["x.json"]


def test_quick_runs_write_to_out_and_full_runs_to_results(harness):
    assert harness.out_path("gp", quick=True) == BENCH / "out" / "gp_quick.json"
    assert harness.out_path("gp", quick=False) == BENCH / "results" / "gp.json"


def test_summarize_prints_every_table_from_the_committed_results():
    out = subprocess.run([sys.executable, str(BENCH / "summarize.py")], capture_output=True, text=True,
                         check=True).stdout
    for title in ("Closed-loop success", "Finite-difference Jacobian oracle", "FO-GPR update + predict", "Features",
                  "Controller step", "Scenes"):
        assert title in out


@pytest.mark.slow
def test_trace_cells_reproduces_the_bench_rows_at_its_horizon(tmp_path):
    # A longer traced run agrees with the bench's shorter run at the bench's horizon: the episode
    # length enters no step, so the traces explain the report's rows seed by seed.
    run = lambda *a: subprocess.run([sys.executable, *map(str, a)], capture_output=True, text=True, check=True)  # noqa: E731
    run(BENCH / "bench_physics_success.py", "--tasks", "synthetic", "--methods", "fogpr", "linear", "--seeds", "3-5",
        "--steps", 25, "--out", tmp_path / "bench.json")
    condition = "noisy"  # the sensing noise's keys must line up too
    run(BENCH / "trace_cells.py", "--task", "synthetic", "--condition", condition, "--seeds", "3-5", "--steps", 40,
        "--horizon", 25, "--stride", 5, "--out", tmp_path / "trace.json")
    bench = {r["method"]: r for r in json.loads((tmp_path / "bench.json").read_text())["rows"] if r["condition"] == condition}
    rows = json.loads((tmp_path / "trace.json").read_text())["rows"]
    for method in ("fogpr", "linear"):
        mine = [r for r in rows if r["method"] == method]
        assert [r["seed"] for r in mine] == [3, 4, 5]
        assert [r["error_at_horizon"] for r in mine] == pytest.approx(bench[method]["final_error"], rel=1e-9)
        assert sum(r["success_at_horizon"] for r in mine) == bench[method]["successes"]
        assert all(len(r["error_trace"]) == 40 // 5 for r in mine)
