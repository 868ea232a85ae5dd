"""The sweep runner (fogpr_jax/sweep.py) on the toy task, whose metrics have a closed form."""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
import yaml

from fogpr_jax import config as C
from fogpr_jax.results import load_manifest, load_results, to_numpy
from fogpr_jax.sweep import SweepError, item_table, params_batch, run_sweep

from toy_task import KIND_OFFSET, ToyBuilder, ToyParams, toy_config, toy_reference, toy_rollout

TESTS = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    """One uninterrupted sweep of the toy config (2 combos x 18 rollouts, chunks of 5)."""
    out = tmp_path_factory.mktemp("full") / "r"
    builder = ToyBuilder()
    res = run_sweep(toy_config(), builder, out, progress=False)
    return out, res, builder, to_numpy(load_results(out))


def test_every_rollout_is_written_once_with_its_axis_values_and_seed(full_run):
    out, res, builder, d = full_run
    assert res.rows_written == 36 and res.chunks_run == 2 * 4 and res.chunks_skipped == 0
    assert len(d["item"]) == 36
    keys = set(zip(d["model.kind"], d["model.sigma_rbf"], d["controller.eta"], d["seed"]))
    grid = {(k, s, e, sd) for k in ("fogpr", "linear") for s in (0.3, 0.6, 0.9)
            for e in (0.25, 0.5) for sd in (0, 1, 2)}
    assert keys == grid
    assert builder.calls == 8 and len(builder.builds) == 2


def test_vmapped_sweep_equals_a_loop_of_single_rollouts_and_the_closed_form(full_run):
    _, _, _, d = full_run
    for i in range(len(d["item"])):
        kind, s, e, seed = d["model.kind"][i], d["model.sigma_rbf"][i], d["controller.eta"][i], d["seed"][i]
        ref = toy_reference(s, e, 200, 0.0, seed, 12, KIND_OFFSET[kind])
        np.testing.assert_allclose(d["final_error"][i], ref["final_error"], rtol=1e-12)
        assert bool(d["success"][i]) == ref["success"]
        assert d["steps_to_converge"][i] == ref["steps_to_converge"]
        np.testing.assert_allclose(d["error_trace"][i], ref["error_trace"], rtol=1e-12)
        p = ToyParams()._replace(gp=ToyParams().gp._replace(sigma_rbf=s, capacity=200),
                                 ctrl=ToyParams().ctrl._replace(eta=e, max_speed=0.02))
        one = toy_rollout(p, jax.random.key(int(seed)), 12, KIND_OFFSET[kind])
        np.testing.assert_allclose(d["final_error"][i], float(one["final_error"]), rtol=1e-12)
    assert 0 < d["success"].mean() < 1  # the toy config straddles the threshold


def test_one_compiled_program_per_structural_combo_including_the_padded_last_chunk(full_run):
    _, res, builder, _ = full_run
    # 18 rollouts per combo in chunks of 5: 3 full chunks and one of 3 (padded to 5)
    assert builder.calls == 8 and builder.traced == 2


def test_params_batch_sets_pinned_values_axis_values_and_keeps_defaults_and_dtypes():
    spec = C.resolve(toy_config())
    items = np.array([0, 4, 17])
    vals = item_table(spec, items)
    # seeds fastest, then controller.eta, then model.sigma_rbf
    np.testing.assert_array_equal(vals["seed"], [0, 1, 2])
    np.testing.assert_array_equal(vals["controller.eta"], [0.25, 0.5, 0.5])
    np.testing.assert_array_equal(vals["model.sigma_rbf"], [0.3, 0.3, 0.9])
    pb = params_batch(spec, ToyParams(), vals, 3)
    np.testing.assert_array_equal(pb.gp.sigma_rbf, [0.3, 0.3, 0.9])
    np.testing.assert_array_equal(pb.gp.capacity, [200, 200, 200])
    assert np.issubdtype(pb.gp.capacity.dtype, np.integer)
    np.testing.assert_array_equal(pb.ctrl.max_speed, [0.02] * 3)
    np.testing.assert_array_equal(pb.gp.sigma_n, [1e-3] * 3)  # the task's default
    assert pb.gp.sigma_n.dtype == np.float64


def test_killed_sweep_resumes_without_losing_or_recomputing_chunks(tmp_path, full_run):
    out = tmp_path / "r"
    killed = ToyBuilder(fail_on_call=6)  # dies in chunk 6 of 8 (second combo)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(toy_config(), killed, out, progress=False)
    on_disk = sorted(p.relative_to(out).as_posix() for p in out.rglob("chunk-*.parquet"))
    assert on_disk == [f"combo-000/chunk-0000{k}.parquet" for k in range(4)] + [
        "combo-001/chunk-00000.parquet"]
    # a kill during a write leaves a stray temporary file: resume removes it, loading ignores it
    stray = out / "combo-001" / ".chunk-00001.parquet.x1y2.tmp"
    stray.write_bytes(b"PAR1 half a file")
    with pytest.raises(SweepError, match="--resume"):
        run_sweep(toy_config(), ToyBuilder(), out, progress=False)
    again = ToyBuilder()
    res = run_sweep(toy_config(), again, out, resume=True, progress=False)
    assert again.calls == 3 and res.chunks_run == 3 and res.chunks_skipped == 5
    assert not stray.exists()
    d = to_numpy(load_results(out))
    ref = full_run[3]
    assert set(d) == set(ref)
    for k in ref:
        np.testing.assert_array_equal(d[k], ref[k], err_msg=k)
    nothing = ToyBuilder()
    assert run_sweep(toy_config(), nothing, out, resume=True, progress=False).chunks_run == 0
    assert nothing.calls == 0


def test_resume_refuses_a_directory_of_a_different_config(tmp_path):
    out = tmp_path / "r"
    run_sweep(toy_config(seeds=1), ToyBuilder(), out, progress=False)
    with pytest.raises(SweepError, match="different config"):
        run_sweep(toy_config(seeds=2), ToyBuilder(), out, resume=True, progress=False)
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(SweepError, match="not a results directory"):
        run_sweep(toy_config(), ToyBuilder(), tmp_path / "other", progress=False)


def test_bad_config_or_failed_build_leaves_nothing_behind(tmp_path):
    out = tmp_path / "r"
    with pytest.raises(C.ConfigError) as e:
        run_sweep(toy_config(env={"noise_sd": 0.1}), ToyBuilder(), out, progress=False)
    assert e.value.key == "env.noise_sd"
    assert not out.exists()

    def bad_build(structural):
        if structural["model"]["kind"] == "linear":
            raise ValueError("env.overrides.scene: unknown scene 'moon'")
        return ToyBuilder()(structural)

    with pytest.raises(ValueError, match="unknown scene"):
        run_sweep(toy_config(), bad_build, out, progress=False)
    assert not out.exists()


def test_task_returning_wrong_shapes_gets_a_clear_error(tmp_path):
    from fogpr_jax.sweep import Task

    def build(structural):
        return Task(ToyParams(), lambda p, k: {"final_error": np.zeros(3)})

    with pytest.raises(SweepError, match="final_error"):
        run_sweep(toy_config(), build, tmp_path / "r", progress=False)

    def build3d(structural):
        return Task(ToyParams(), lambda p, k: {"dp": np.zeros((len(k), 4, 2))})

    with pytest.raises(SweepError, match=r"only \(B,\) or \(B, T\)"):
        run_sweep(toy_config(), build3d, tmp_path / "r3", progress=False)


def test_task_may_return_a_namedtuple_of_metrics(tmp_path):
    from typing import NamedTuple

    from fogpr_jax.sweep import Task

    class M(NamedTuple):
        final_error: np.ndarray

    def build(structural):
        return Task(ToyParams(), lambda p, k: M(np.asarray(p.gp.sigma_rbf) * 2))

    run_sweep(toy_config(), build, tmp_path / "r", progress=False)
    d = to_numpy(load_results(tmp_path / "r"))
    np.testing.assert_array_equal(d["final_error"], 2 * d["model.sigma_rbf"])


def test_manifest_saves_config_versions_git_commit_and_seeds(full_run):
    out, _, _, _ = full_run
    m = load_manifest(out)
    assert m["config"] == toy_config()
    assert yaml.safe_load((out / "config.yaml").read_text()) == toy_config()
    assert m["seeds"] == [0, 1, 2]
    assert m["versions"]["jax"] == jax.__version__
    assert m["versions"]["numpy"] == np.__version__
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=TESTS, capture_output=True, text=True)
    if head.returncode == 0:
        assert m["git"]["commit"] == head.stdout.strip()
    assert m["fingerprint"] == C.resolve(toy_config()).fingerprint()
    assert [c["axis_values"] for c in m["combos"]] == [{"model.kind": "fogpr"},
                                                        {"model.kind": "linear"}]
    assert m["numeric_axes"] == ["model.sigma_rbf", "controller.eta"]


def test_processes_split_the_chunks_and_together_equal_one_process(tmp_path, full_run):
    out = tmp_path / "r"
    b0, b1 = ToyBuilder(), ToyBuilder()
    r0 = run_sweep(toy_config(), b0, out, progress=False, process_index=0, process_count=2)
    r1 = run_sweep(toy_config(), b1, out, progress=False, process_index=1, process_count=2)
    assert (b0.calls, b1.calls) == (4, 4) and r0.rows_written + r1.rows_written == 36
    d, ref = to_numpy(load_results(out)), full_run[3]
    for k in ref:
        np.testing.assert_array_equal(d[k], ref[k], err_msg=k)


_SHARDED = r"""
import json, sys
import fogpr_jax; fogpr_jax.setup()
import jax, numpy as np
sys.path.insert(0, sys.argv[2])
from toy_task import ToyBuilder, toy_config
from fogpr_jax.sweep import run_sweep, batch_sharding
from fogpr_jax.results import load_results, to_numpy
assert len(jax.devices()) == 4, jax.devices()
x = jax.device_put(np.zeros(8), batch_sharding(jax.devices()))
res = run_sweep(toy_config(), ToyBuilder(), sys.argv[1], progress=False)
d = to_numpy(load_results(sys.argv[1]))
print(json.dumps({"n_devices": res.n_devices, "shards": len(x.sharding.device_set),
                  "shard_shape": list(x.addressable_shards[0].data.shape)}))
"""


@pytest.mark.slow
def test_sharding_over_4_fake_cpu_devices_gives_the_same_results_as_one(tmp_path, full_run):
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    env["JAX_PLATFORMS"] = "cpu"
    out = tmp_path / "r4"
    p = subprocess.run([sys.executable, "-c", _SHARDED, str(out), str(TESTS)], env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    info = json.loads(p.stdout.strip().splitlines()[-1])
    assert info == {"n_devices": 4, "shards": 4, "shard_shape": [2]}
    d, ref = to_numpy(load_results(out)), full_run[3]
    assert set(d) == set(ref)
    for k in ref:
        np.testing.assert_array_equal(d[k], ref[k], err_msg=k)


_DIST = r"""
import json, sys
import fogpr_jax; fogpr_jax.setup()
sys.path.insert(0, sys.argv[3])
from toy_task import ToyBuilder, toy_config
from fogpr_jax.sweep import run_sweep
import jax
pid, out, port = int(sys.argv[1]), sys.argv[2], sys.argv[4]
cfg = toy_config(distributed={"enabled": True, "coordinator_address": f"localhost:{port}",
                              "num_processes": 2, "process_id": pid})
b = ToyBuilder()
res = run_sweep(cfg, b, out, progress=False)
print(json.dumps({"pid": jax.process_index(), "count": jax.process_count(), "calls": b.calls}))
"""


@pytest.mark.slow
def test_two_jax_distributed_processes_split_the_sweep_and_match_one_process(tmp_path, full_run):
    import socket

    with socket.socket() as s:
        s.bind(("localhost", 0))
        port = s.getsockname()[1]
    out = tmp_path / "dist"
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    procs = [subprocess.Popen([sys.executable, "-c", _DIST, str(i), str(out), str(TESTS), str(port)],
                              env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (o, e) in zip(procs, outs):
        assert p.returncode == 0, e[-3000:]
    infos = sorted((json.loads(o.strip().splitlines()[-1]) for o, _ in outs), key=lambda d: d["pid"])
    assert infos == [{"pid": 0, "count": 2, "calls": 4}, {"pid": 1, "count": 2, "calls": 4}]
    d, ref = to_numpy(load_results(out)), full_run[3]
    for k in ref:
        np.testing.assert_array_equal(d[k], ref[k], err_msg=k)
