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
