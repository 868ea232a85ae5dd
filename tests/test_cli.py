"""The ``fogpr`` command line (fogpr_jax/cli.py) with the toy task injected as build_fn."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from fogpr_jax import cli
from fogpr_jax import config as C
from fogpr_jax.results import load_manifest, load_results, to_numpy

from toy_task import KIND_OFFSET, ToyBuilder, toy_config, toy_reference


@pytest.fixture
def cfg_file(tmp_path):
    p = tmp_path / "toy.yaml"
    p.write_text(yaml.safe_dump(toy_config()))
    return p


def _table_rows(text: str) -> list[dict]:
    lines = [l for l in text.splitlines() if l.startswith("|")]
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    return [dict(zip(head, (c.strip() for c in l.strip("|").split("|")))) for l in lines[2:]]


def test_run_with_no_config_runs_the_embedded_default_and_prints_its_table(tmp_path, capsys):
    b = ToyBuilder()
    rc = cli.main(["run", "--out", str(tmp_path / "r"), "--no-progress"], build_fn=b)
    assert rc == 0
    rows = _table_rows(capsys.readouterr().out)
    d = C.default_config()
    spec = C.resolve(d)
    sig, eta = d["axes"]["model.sigma_rbf"], d["axes"]["controller.eta"]
    assert [(float(r["model.sigma_rbf"]), float(r["controller.eta"])) for r in rows] == [
        (s, e) for s in sig for e in eta]
    for r in rows:
        refs = [toy_reference(float(r["model.sigma_rbf"]), float(r["controller.eta"]), 100,
                              0.0, sd, spec.structural["steps"], KIND_OFFSET["fogpr"])
                for sd in spec.seeds]
        assert int(r["n"]) == len(spec.seeds)
        assert float(r["final_error"]) == pytest.approx(np.mean([x["final_error"] for x in refs]),
                                                        rel=1e-3)
        assert float(r["success"]) == pytest.approx(np.mean([x["success"] for x in refs]), abs=1e-3)


def test_run_overrides_reach_the_task_and_the_saved_config(cfg_file, tmp_path, capsys):
    out = tmp_path / "r"
    b = ToyBuilder()
    rc = cli.main(["run", str(cfg_file), "--set", "controller.eta=0.5", "--set", "seeds=[7]",
                   "--set", "model.kind=linear", "--out", str(out), "--no-progress"], build_fn=b)
    assert rc == 0
    d = to_numpy(load_results(out))
    assert "controller.eta" not in d  # pinned: no longer an axis column
    assert set(d["seed"].tolist()) == {7}
    assert [s["model"]["kind"] for s in b.builds] == ["linear"]
    m = load_manifest(out)
    assert m["config"]["controller"]["eta"] == 0.5 and "controller.eta" not in m["config"]["axes"]
    ref = toy_reference(0.3, 0.5, 200, 0.0, 7, 12, KIND_OFFSET["linear"])
    i = int(np.flatnonzero(d["model.sigma_rbf"] == 0.3)[0])
    assert d["final_error"][i] == pytest.approx(ref["final_error"], rel=1e-12)


@pytest.mark.parametrize("override, key", [
    ("controller.eta=-1", "controller.eta"),
    ("model.knd=fogpr", "model.knd"),
    ("task=moon", "task"),
    ("model.capacity=400", "model.capacity"),
    ("env.noise_sd=0.1", "env.noise_sd"),  # only the task's params know env fields
    ("steps=many", "steps"),
])
def test_bad_overrides_fail_naming_the_key_and_write_nothing(cfg_file, tmp_path, capsys, override, key):
    out = tmp_path / "r"
    rc = cli.main(["sweep", str(cfg_file), "--set", override, "--out", str(out)],
                  build_fn=ToyBuilder())
    err = capsys.readouterr().err
    assert rc == 2 and f"config error: {key}" in err
    assert not out.exists()


def test_sweep_refuses_to_overwrite_and_resume_finishes_an_interrupted_sweep(cfg_file, tmp_path, capsys):
    out = tmp_path / "r"
    rc = cli.main(["sweep", str(cfg_file), "--out", str(out), "--no-progress"],
                  build_fn=ToyBuilder(fail_on_call=3))
    assert rc == 130 and "--resume" in capsys.readouterr().err
    rc = cli.main(["sweep", str(cfg_file), "--out", str(out)], build_fn=ToyBuilder())
    assert rc == 2 and "--resume" in capsys.readouterr().err
    b = ToyBuilder()
    rc = cli.main(["sweep", str(cfg_file), "--out", str(out), "--resume", "--no-progress"],
                  build_fn=b)
    assert rc == 0 and b.calls == 8 - 2
    assert load_results(out).num_rows == 36


def test_dry_run_prints_the_plan_and_builds_and_writes_nothing(cfg_file, tmp_path, capsys):
    b = ToyBuilder()
    rc = cli.main(["sweep", str(cfg_file), "--dry-run", "--set", "model.capacity=[100,200]",
                   "--out", str(tmp_path / "r")], build_fn=b)
    text = capsys.readouterr().out
    assert rc == 0 and not b.builds and not (tmp_path / "r").exists()
    assert "looped   model.kind: ['fogpr', 'linear']" in text
    assert "vmapped  model.capacity: [100, 200]" in text
    # 2 combos x (3 sigma x 2 eta x 2 M x 3 seeds = 36) = 72 rollouts, ceil(36/5) = 8 chunks each
    assert "2 structural combo(s) x 36 rollouts = 72 rollouts in 16 chunks of <= 5" in text


def test_report_writes_markdown_and_figures(cfg_file, tmp_path, capsys):
    out = tmp_path / "r"
    assert cli.main(["sweep", str(cfg_file), "--out", str(out), "--no-progress"],
                    build_fn=ToyBuilder()) == 0
    capsys.readouterr()
    assert cli.main(["report", str(out)]) == 0
    printed = capsys.readouterr().out
    md = out / "report" / "report.md"
    assert f"report: {md}" in printed and md.is_file()
    figs = [l.split(": ", 1)[1] for l in printed.splitlines() if l.startswith("figure: ")]
    assert len(figs) == 5 and all(Path(f).is_file() for f in figs)
    assert cli.main(["report", str(tmp_path / "empty")]) == 2
    assert "run a sweep" in capsys.readouterr().err


def test_render_delegates_to_the_render_script(tmp_path, monkeypatch):
    script = tmp_path / "render.py"
    script.write_text("import sys, pathlib\n"
                      "pathlib.Path(sys.argv[1]).write_text(' '.join(sys.argv[2:]))\n")
    monkeypatch.setattr(cli, "RENDER_SCRIPT", script)
    rc = cli.main(["render", str(tmp_path / "got.txt"), "--scene", "rolled_towel", "--video"])
    assert rc == 0 and (tmp_path / "got.txt").read_text() == "--scene rolled_towel --video"
    monkeypatch.setattr(cli, "RENDER_SCRIPT", tmp_path / "missing.py")
    assert cli.main(["render"]) == 2


def test_missing_task_builder_gets_a_clear_error(cfg_file, tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "fogpr_jax.experiment", None)  # import fails
    rc = cli.main(["run", str(cfg_file), "--out", str(tmp_path / "r")])
    assert rc == 2 and "fogpr_jax.experiment" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_console_entry_point_lists_the_commands():
    p = subprocess.run([sys.executable, "-m", "fogpr_jax.cli", "--help"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0
    for cmd in ("run", "sweep", "report", "render"):
        assert cmd in p.stdout
