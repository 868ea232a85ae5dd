"""The ``fogpr`` command line (fogpr_jax/cli.py) with the toy task injected as build_fn."""

import os
import shlex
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


@pytest.mark.slow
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


def test_the_default_task_builder_is_the_experiment_layers():
    from fogpr_jax import experiment

    assert cli.default_build_fn() is experiment.build_fn


@pytest.mark.slow
def test_console_entry_point_lists_the_commands():
    p = subprocess.run([sys.executable, "-m", "fogpr_jax.cli", "--help"], capture_output=True,
                       text=True, timeout=120)
    assert p.returncode == 0
    for cmd in ("run", "sweep", "report", "render"):
        assert cmd in p.stdout


# --------------------------------------------------------------------------------------------
# Ctrl-C: the hint is a command that works when pasted; finished chunks are kept.


def _hint(err: str) -> list[str]:
    lines = err.splitlines()
    i = next(i for i, l in enumerate(lines) if l.startswith(("Continue with:", "Every chunk")))
    return shlex.split(lines[i + 1])


def _full_toy(tmp_path, cfg_file, overrides):
    ref = tmp_path / "reference"
    argv = ["sweep", str(cfg_file), "--out", str(ref), "--no-progress"]
    for o in overrides:
        argv += ["--set", o]
    assert cli.main(argv, build_fn=ToyBuilder()) == 0
    return to_numpy(load_results(ref))


def test_the_interrupt_hint_pasted_finishes_the_sweep_with_its_overrides(cfg_file, tmp_path, capsys):
    out = tmp_path / "my results"  # a space: the hint must be quoted
    overrides = ["controller.eta=0.5", "model.sigma_rbf=[0.3, 0.9]", "seeds=[1, 4]"]
    argv = ["sweep", str(cfg_file), "--out", str(out), "--no-progress"]
    for o in overrides:
        argv += ["--set", o]
    assert cli.main(argv, build_fn=ToyBuilder(fail_on_call=2)) == 130
    hint = _hint(capsys.readouterr().err)
    assert hint[:3] == ["fogpr", "sweep", str(cfg_file)] and hint[-1] == "--resume"
    assert hint[hint.index("--out") + 1] == str(out)
    assert [hint[i + 1] for i, a in enumerate(hint) if a == "--set"] == overrides
    b = ToyBuilder()
    assert cli.main(hint[1:] + ["--no-progress"], build_fn=b) == 0
    assert b.calls == 1  # 2 combos x 4 rollouts: one chunk each, the first was done
    got, ref = to_numpy(load_results(out)), _full_toy(tmp_path, cfg_file, overrides)
    for k in ref:
        np.testing.assert_array_equal(got[k], ref[k], err_msg=k)


def test_run_of_the_embedded_default_hints_a_run_command_and_shows_the_config_path(tmp_path, capsys):
    out = tmp_path / "qs"
    assert cli.main(["run", "--out", str(out), "--set", "seeds=2", "--no-progress"],
                    build_fn=ToyBuilder(fail_on_call=1)) == 130
    err = capsys.readouterr().err
    hint = _hint(err)
    assert hint == ["fogpr", "run", "--set", "seeds=2", "--out", str(out)]
    assert f"the embedded default config is {cli.default_config_path()}" in err
    assert cli.default_config_path().is_file()
    assert C.load_config(cli.default_config_path()) == C.default_config()
    assert cli.main(hint[1:] + ["--no-progress"], build_fn=ToyBuilder()) == 0
    assert load_results(out).num_rows == 2 * 2 * 2  # sigma x eta x seeds


def test_a_directory_of_another_config_is_refused_without_advice_to_delete_it(cfg_file, tmp_path,
                                                                             capsys):
    out = tmp_path / "r"
    assert cli.main(["sweep", str(cfg_file), "--out", str(out), "--set", "seeds=1",
                     "--no-progress"], build_fn=ToyBuilder(fail_on_call=2)) == 130
    capsys.readouterr()
    before = sorted(p.name for p in out.rglob("*.parquet"))
    rc = cli.main(["sweep", str(cfg_file), "--out", str(out), "--resume"], build_fn=ToyBuilder())
    err = capsys.readouterr().err
    assert rc == 2 and "different config" in err and "delete" not in err.lower()
    assert sorted(p.name for p in out.rglob("*.parquet")) == before  # nothing touched
    # the two ways out it names both work: the directory's own config, and a new --out
    resume = shlex.split(err.split("resume it with its own saved config: ", 1)[1].strip())
    assert resume == ["fogpr", "sweep", str(out / "config.yaml"), "--out", str(out), "--resume"]
    assert cli.main(resume[1:] + ["--no-progress"], build_fn=ToyBuilder()) == 0
    assert load_results(out).num_rows == 2 * 3 * 2 * 1
    fresh = shlex.split(err.split("e.g. --out ", 1)[1].split(". To finish", 1)[0])[0]
    assert cli.main(["sweep", str(cfg_file), "--out", fresh, "--no-progress"],
                    build_fn=ToyBuilder()) == 0
    assert load_results(fresh).num_rows == 36


_SLOW_WAITS = 40  # waits of 0.05 s per chunk of the slow toy: a chunk takes 2 s

_SIGINT_SCRIPT = r"""
import sys
import fogpr_jax
sys.path.insert(0, sys.argv[1])
from toy_task import SlowToyBuilder
from fogpr_jax import cli
cancellable, started, n_waits = sys.argv[2] == "1", sys.argv[3], int(sys.argv[4])
sys.argv = ["fogpr", *sys.argv[5:]]  # as the `fogpr` command: main() reads sys.argv
sys.exit(cli.main(build_fn=SlowToyBuilder(n_waits=n_waits, wait_s=0.05, cancellable=cancellable,
                                          started=started)))
"""


def _chunks(out: Path) -> list[str]:
    return sorted(p.relative_to(out).as_posix() for p in out.glob("combo-*/chunk-*.parquet"))


def _sigint_after(cfg_file, out: Path, n_chunks: int, cancellable: bool, twice: bool = False):
    """Start a sweep of 2 s chunks in a subprocess, SIGINT it once chunk ``n_chunks`` runs.

    Returns:
      (exit status, seconds from SIGINT to the printed resume hint, chunks on disk at SIGINT,
      stderr).
    """
    import signal
    import threading
    import time

    started = out.parent / "chunk-started"
    proc = subprocess.Popen([sys.executable, "-c", _SIGINT_SCRIPT, str(Path(__file__).parent),
                             "1" if cancellable else "0", str(started), str(_SLOW_WAITS),
                             "sweep", str(cfg_file), "--out", str(out),
                             "--set", "controller.eta=0.5"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: list[tuple[float, str]] = []
    reader = threading.Thread(target=lambda: lines.extend((time.monotonic(), l)
                                                          for l in proc.stderr), daemon=True)
    reader.start()
    deadline = time.monotonic() + 240

    def wait_for(ready, what):
        while not ready():
            assert proc.poll() is None, f"the sweep exited before {what}: " + "".join(
                l for _, l in lines)[-3000:]
            assert time.monotonic() < deadline, f"no {what} in 240 s: " + "".join(
                l for _, l in lines)[-3000:]
            time.sleep(0.02)

    # Chunk n_chunks is running once one of its waits has begun (a SIGINT between two chunks
    # would stop the sweep before the next one, with no chunk in flight to test).
    waits = lambda: started.stat().st_size if started.is_file() else 0  # noqa: E731
    wait_for(lambda: waits() > n_chunks * _SLOW_WAITS, f"chunk {n_chunks} running")
    if n_chunks == 0:
        time.sleep(0.2)  # inside the first chunk, past its compile
    on_disk = _chunks(out)
    assert len(on_disk) == n_chunks, on_disk
    t0 = time.monotonic()
    proc.send_signal(signal.SIGINT)
    if twice:
        wait_for(lambda: any(l.startswith("fogpr: Ctrl-C") for _, l in lines),
                 "'fogpr: Ctrl-C' line after the first SIGINT")
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=120)
        return proc.returncode, time.monotonic() - t0, on_disk, "".join(l for _, l in lines)
    proc.wait(timeout=120)
    reader.join(timeout=10)
    err = "".join(l for _, l in lines)
    t_hint = next((t - t0 for t, l in lines if l.startswith("Continue with:")), float("inf"))
    return proc.returncode, t_hint, on_disk, err


@pytest.mark.parametrize("n_chunks", [0, 2])
@pytest.mark.slow
def test_sigint_stops_within_a_step_keeps_finished_chunks_and_exits_130(cfg_file, tmp_path,
                                                                        n_chunks):
    out = tmp_path / "r"
    rc, waited, before, err = _sigint_after(cfg_file, out, n_chunks, cancellable=True)
    assert rc == 130, err[-3000:]
    assert waited < 1.0, f"the hint came {waited:.2f} s after SIGINT (a chunk takes 2 s)"
    after = _chunks(out)
    assert after[:len(before)] == before and len(after) - len(before) <= 1
    assert "Continue with:" in err and "pure_callback failed" not in err
    b = ToyBuilder()  # same metrics as the slow toy
    assert cli.main(_hint(err)[1:] + ["--no-progress"], build_fn=b) == 0
    assert b.calls == 4 - len(after)  # 2 combos x 9 rollouts in chunks of 5
    got = to_numpy(load_results(out))
    ref = _full_toy(tmp_path, cfg_file, ["controller.eta=0.5"])
    for k in ref:
        np.testing.assert_array_equal(got[k], ref[k], err_msg=k)


@pytest.mark.slow
def test_sigint_during_a_chunk_that_cannot_be_cancelled_keeps_that_chunk(cfg_file, tmp_path):
    out = tmp_path / "r"
    rc, waited, before, err = _sigint_after(cfg_file, out, 1, cancellable=False)
    assert rc == 130, err[-3000:]
    assert _chunks(out) == sorted(before + ["combo-000/chunk-00001.parquet"])
    assert waited < 10.0  # the rest of that chunk (2 s of waits), not the whole sweep
    assert load_results(out).num_rows == 5 + 4  # 3 sigma x 3 seeds in chunks of 5


@pytest.mark.slow
def test_a_second_sigint_quits_at_once_without_writing_the_chunk_in_flight(cfg_file, tmp_path):
    out = tmp_path / "r"
    rc, waited, before, err = _sigint_after(cfg_file, out, 1, cancellable=False, twice=True)
    assert rc == 130 and "Continue with:" in err, err[-3000:]
    assert waited < 1.0, f"exited {waited:.2f} s after the second SIGINT (a chunk takes 2 s)"
    assert _chunks(out) == before == ["combo-000/chunk-00000.parquet"]


# --------------------------------------------------------------------------------------------
# One results layout for run and sweep.


def test_run_and_sweep_write_into_the_configs_output_dir_and_run_reuses_it(tmp_path, monkeypatch,
                                                                           capsys):
    monkeypatch.chdir(tmp_path)
    cfg = toy_config(output={"dir": "results/toy"})
    (tmp_path / "toy.yaml").write_text(yaml.safe_dump(cfg))
    assert cli.main(["run", "toy.yaml", "--no-progress"], build_fn=ToyBuilder()) == 0
    first = capsys.readouterr().out
    assert (tmp_path / "results" / "toy" / "manifest.json").is_file()
    assert sorted(p.name for p in (tmp_path / "results" / "toy").iterdir()) == [
        "combo-000", "combo-001", "config.yaml", "manifest.json"]
    b = ToyBuilder()
    assert cli.main(["run", "toy.yaml", "--no-progress"], build_fn=b) == 0
    again = capsys.readouterr().out
    assert b.calls == 0 and "0 rollouts computed, 8 chunks already done" in again
    assert _table_rows(again) == _table_rows(first)
    # sweep: the same directory, continued only when asked
    assert cli.main(["sweep", "toy.yaml"], build_fn=ToyBuilder()) == 2
    assert "--resume" in capsys.readouterr().err
    assert cli.main(["sweep", "toy.yaml", "--resume", "--no-progress"], build_fn=ToyBuilder()) == 0
    assert "report: fogpr report results/toy" in capsys.readouterr().out


def test_run_prints_what_each_metric_means_and_its_unit(cfg_file, tmp_path, capsys):
    assert cli.main(["run", str(cfg_file), "--out", str(tmp_path / "r"), "--no-progress"],
                    build_fn=ToyBuilder()) == 0
    text = capsys.readouterr().out
    assert "- `final_error` [m (positions of two rope points)]:" in text
    assert "- `success` [fraction of rollouts]:" in text
    assert "- `conv_steps` [control steps]:" in text


# --------------------------------------------------------------------------------------------
# report --x/--y/--facet, dry-run estimate.


@pytest.mark.parametrize("flag, key", [
    ("--x", "model.sigma_n"),
    pytest.param("--y", "eta", marks=pytest.mark.slow),
    pytest.param("--facet", "model.capacity", marks=pytest.mark.slow),
])
def test_report_with_a_key_that_is_not_an_axis_names_the_valid_axes(cfg_file, tmp_path, capsys,
                                                                    flag, key):
    out = tmp_path / "r"
    assert cli.main(["sweep", str(cfg_file), "--out", str(out), "--no-progress"],
                    build_fn=ToyBuilder()) == 0
    capsys.readouterr()
    assert cli.main(["report", str(out), flag, key]) == 2
    err = capsys.readouterr().err
    assert f"{flag} {key!r} is not an axis of this sweep" in err
    assert str(load_manifest(out)["axis_keys"]) in err
    assert not (out / "report").exists()
    assert cli.main(["report", str(out), "--x", "controller.eta", "--y", "model.sigma_rbf"]) == 0


def test_dry_run_estimates_the_time_and_says_it_is_a_cost_model(cfg_file, tmp_path, capsys):
    from fogpr_jax import cost

    b = ToyBuilder()
    assert cli.main(["sweep", str(cfg_file), "--dry-run", "--out", str(tmp_path / "r")],
                    build_fn=b) == 0
    text = capsys.readouterr().out
    est = cost.estimate(C.resolve(toy_config()))
    assert est.seconds and f"estimate: ~{cost._fmt(est.seconds)}" in text and "cost model" in text
    assert not b.builds and not (tmp_path / "r").exists()
    assert cli.main(["run", "--dry-run", "--set", "backend=warp"]) == 0
    assert "estimate: none (backend 'warp' is not measured)" in capsys.readouterr().out


# --------------------------------------------------------------------------------------------
# render: options, formats, a default output outside the repository's tracked files.


def test_render_options_are_validated_before_anything_is_simulated(tmp_path, capsys):
    assert cli.main(["render", "--out", str(tmp_path / "x.jpg")]) == 2
    assert "use one of .png, .gif, .mp4" in capsys.readouterr().err
    assert cli.main(["render", "--size", "big"]) == 2
    assert "--size must be WIDTHxHEIGHT" in capsys.readouterr().err
    assert cli.main(["render", "--steps", "-1"]) == 2
    with pytest.raises(SystemExit):
        cli.main(["render", "--scene", "moon"])
    assert "invalid choice: 'moon'" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_render_parser_has_real_options():
    args = cli.build_parser().parse_args(["render", "--scene", "towel_folding", "--robot",
                                          "--steps", "3", "--backend", "warp", "--out", "a.mp4"])
    assert (args.scene, args.robot, args.steps, args.backend, args.out) == (
        "towel_folding", True, 3, "warp", "a.mp4")
    assert cli.build_parser().parse_args(["render", "--task", "plastic_sheet"]).scene == \
        "plastic_sheet"
    from fogpr_jax import sim

    scenes = cli.build_parser()._subparsers._group_actions[0].choices["render"]
    choices = next(a.choices for a in scenes._actions if a.dest == "scene")
    assert sorted(choices) == sorted(sim.SCENE_NAMES)


REPO = Path(__file__).resolve().parents[1]


def _render(tmp_path, *args):
    env = dict(os.environ, MUJOCO_GL="egl")
    return subprocess.run([sys.executable, "-m", "fogpr_jax.cli", "render", *args], cwd=tmp_path,
                          env=env, capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_render_with_no_output_writes_under_results_renders_not_docs_images(tmp_path):
    import hashlib

    tracked = subprocess.run(["git", "ls-files", "docs/images"], cwd=REPO, capture_output=True,
                             text=True).stdout.split()
    assert tracked  # the README's pictures

    def hashes():
        return {f: hashlib.sha256((REPO / f).read_bytes()).hexdigest() for f in tracked}

    before = hashes()
    p = _render(tmp_path, "--steps", "0", "--size", "64x48")
    assert p.returncode == 0, p.stderr[-3000:]
    import imageio.v2 as imageio

    png = tmp_path / "results" / "renders" / "rolled_towel.png"
    assert imageio.imread(png).shape == (48, 64, 3)
    assert sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file()) \
        == ["results/renders/rolled_towel.png"]
    assert hashes() == before
    ignored = subprocess.run(["git", "check-ignore", "-q", "results/renders/x.png"], cwd=REPO)
    assert ignored.returncode == 0


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_render_writes_an_animation_with_one_frame_per_step(tmp_path, suffix):
    pytest.importorskip("imageio_ffmpeg") if suffix == ".mp4" else None
    import imageio.v3 as iio

    out = tmp_path / f"towel{suffix}"
    p = _render(tmp_path, "--scene", "peg_in_hole_stretchable", "--steps", "3", "--size",
                "64x48", "--out", str(out))
    assert p.returncode == 0, p.stderr[-3000:]
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 4 and frames.shape[1:3] == (48, 64)
    assert np.abs(frames[-1].astype(float) - frames[0].astype(float)).mean() > 0  # it moved
