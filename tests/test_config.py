"""Config loading, overrides and validation (fogpr_jax/config/)."""

import copy
from pathlib import Path

import pytest

from fogpr_jax import config as C
from fogpr_jax.config import ConfigError

from toy_task import ToyParams, toy_config

REPO = Path(__file__).resolve().parents[1]


def _err(cfg) -> ConfigError:
    with pytest.raises(ConfigError) as e:
        C.resolve(cfg)
    return e.value


def test_yaml_scalars_parse_like_yaml_1_2():
    assert C.parse_scalar("1e-3") == 1e-3 and isinstance(C.parse_scalar("1e-3"), float)
    assert C.parse_scalar("0.5") == 0.5
    assert C.parse_scalar("200") == 200 and isinstance(C.parse_scalar("200"), int)
    assert C.parse_scalar("true") is True
    assert C.parse_scalar("fogpr") == "fogpr"
    assert C.parse_scalar("[0.3, 0.6]") == [0.3, 0.6]
    assert C.parse_scalar("-2.5E+2") == -250.0


def test_resolve_splits_structural_and_numeric_and_counts_rollouts():
    spec = C.resolve(toy_config())
    assert spec.structural["model.kind"] == "fogpr"
    assert spec.structural["model.max_capacity"] == 300
    assert spec.structural["steps"] == 12
    assert spec.structural["backend"] == "c"  # a default
    assert dict(spec.numeric) == {"model.capacity": 200, "controller.max_speed": 0.02}
    assert [k for k, _ in spec.structural_axes] == ["model.kind"]
    assert [k for k, _ in spec.numeric_axes] == ["model.sigma_rbf", "controller.eta"]
    assert spec.seeds == (0, 1, 2)
    assert spec.n_numeric == 3 * 2 * 3
    combos = spec.combos()
    assert [c["model.kind"] for c in combos] == ["fogpr", "linear"]
    nested = spec.nested(combos[1])
    assert nested["model"]["kind"] == "linear" and nested["model"]["max_capacity"] == 300
    assert nested["env"]["overrides"] == {}
    # static rollout settings the task builder needs, with their defaults
    assert nested["controller"] == {"sample": True, "mirror": False, "state_input": False}
    assert nested["metrics"] == {"tol": None, "success_window": 10}
    assert nested["output"]["trace_stride"] == 1


def test_user_config_is_never_mutated_and_spec_is_frozen():
    cfg = toy_config(env={"overrides": {"grid": 9}})
    before = copy.deepcopy(cfg)
    spec = C.resolve(cfg)
    out = C.apply_overrides(cfg, ["controller.eta=0.7", "model.sigma_rbf=0.4"])
    assert cfg == before
    assert out["controller"]["eta"] == 0.7 and "model.sigma_rbf" not in out["axes"]
    with pytest.raises(Exception):
        spec.seeds = (1,)
    with pytest.raises(TypeError):
        spec.structural["steps"] = 3
    with pytest.raises(TypeError):
        spec.source["steps"] = 3
    cfg["env"]["overrides"]["grid"] = 5  # the spec holds its own copy
    assert spec.structural["env.overrides"] == {"grid": 9}


def test_overrides_pin_values_make_axes_and_set_nested_keys():
    cfg = toy_config()
    out = C.apply_overrides(cfg, ["controller.eta=0.5", "model.capacity=[100,200]",
                                  "axes.env.noise_std=[0.0, 1e-3]", "env.overrides.grid=7",
                                  "seeds=[3, 5]", "model.kind=linear"])
    spec = C.resolve(out)
    assert "controller.eta" not in dict(spec.numeric_axes)
    assert spec.numeric["controller.eta"] == 0.5
    assert dict(spec.numeric_axes)["model.capacity"] == (100, 200)
    assert dict(spec.numeric_axes)["env.noise_std"] == (0.0, 1e-3)
    assert spec.structural["env.overrides"] == {"grid": 7}
    assert spec.structural["model.kind"] == "linear" and not spec.structural_axes
    assert spec.seeds == (3, 5)


def test_unknown_key_error_names_the_key_and_suggests_the_closest():
    e = _err({"task": "synthetic", "modle": {"kind": "fogpr"}})
    assert e.key == "modle.kind"
    e = _err({"task": "synthetic", "model": {"knid": "fogpr"}})
    assert e.key == "model.knid" and "model.kind" in str(e)
    e = _err({"task": "synthetic", "chunksize": 3})
    assert e.key == "chunksize" and "chunk_size" in str(e)
    e = _err({"task": "synthetic", "axes": {"model.forgeting": ["oldest"]}})
    assert e.key == "model.forgeting" and "model.forgetting" in str(e)


@pytest.mark.parametrize("cfg, key, words", [
    ({"steps": "ten"}, "steps", "must be int"),
    ({"steps": 0}, "steps", ">= 1"),
    ({"seeds": [1, 1]}, "seeds", "duplicate"),
    ({"seeds": 1.5}, "seeds", "count"),
    ({"model": {"kind": "gpr"}}, "model.kind", "one of"),
    ({"model": {"sigma_rbf": "wide"}}, "model.sigma_rbf", "must be a number"),
    ({"model": {"sigma_rbf": -0.3}}, "model.sigma_rbf", "> 0"),
    ({"model": {"sigma_rbf": True}}, "model.sigma_rbf", "must be a number"),
    ({"model": {"max_capacity": 100, "capacity": 200}}, "model.capacity", "max_capacity"),
    ({"model": {"max_capacity": 100}, "axes": {"model.capacity": [50, 150]}},
     "axes.model.capacity", "max_capacity"),
    ({"env": {"dropout_prob": 1.5}}, "env.dropout_prob", "[0, 1]"),
    ({"controller": {"gain_adapt": 2.0}}, "controller.gain_adapt", "[0, 1]"),
    ({"controller": {"max_boost": 0.5}}, "controller.max_boost", ">= 1"),
    ({"controller": {"stall_explore": -1e-3}}, "controller.stall_explore", ">= 0"),
    ({"controller": {"stall_fade": -1.0}}, "controller.stall_fade", ">= 0"),
    ({"controller": {"local_rate": -0.1}}, "controller.local_rate", ">= 0"),
    ({"controller": {"local_damping": 0.0}}, "controller.local_damping", "> 0"),
    ({"tracker": {"lost_command": -1.0}}, "tracker.lost_command", "[0, 1]"),
    ({"axes": {"controller.eta": []}}, "axes.controller.eta", "non-empty"),
    ({"axes": {"controller.eta": 0.5}}, "axes.controller.eta", "non-empty list"),
    ({"axes": {"seeds": [1, 2]}}, "axes.seeds", "cannot be swept"),
    ({"backend": "cuda"}, "backend", "one of"),
    ({"model": {"forgetting": "random"}}, "model.forgetting", "max_rowsum"),
    ({"model": {"replacement": "swap"}}, "model.replacement", "one of"),
    ({"model": {"sigma_rbff": 0.3}}, "model.sigma_rbff", "did you mean 'model.sigma_rbf'"),
    ({"env": {"overrides": 3}}, "env.overrides", "must be dict"),
])
def test_bad_values_get_an_error_naming_the_key(cfg, key, words):
    e = _err({"task": "synthetic", **cfg})
    assert e.key == key, str(e)
    assert words in str(e) and str(e).startswith(key)


def test_capacity_is_checked_against_max_capacity_of_every_structural_combo():
    cfg = {"task": "synthetic", "model": {"capacity": 150},
           "axes": {"model.max_capacity": [200, 100]}}
    e = _err(cfg)
    assert e.key == "model.capacity" and "= 100" in str(e)


def test_unknown_task_is_rejected_with_the_list_of_tasks():
    e = _err({"task": "rolled_towl"})
    assert e.key == "task" and "rolled_towel" in str(e) and "did you mean" in str(e)
    e = _err({"task": "synthetic", "axes": {"task": ["synthetic", "moon"]}})
    assert e.key == "task" and "'moon'" in str(e)


def test_numeric_keys_are_checked_against_the_task_params_fields():
    spec = C.resolve(toy_config())
    C.validate_params(spec, ToyParams())  # all keys exist: no error
    # env has no fixed params class (it depends on the scene): checked against the task's params
    bad = C.resolve(toy_config(env={"noise_sd": 0.3}))
    with pytest.raises(ConfigError) as e:
        C.validate_params(bad, ToyParams())
    assert e.value.key == "env.noise_sd" and "env.noise_std" in str(e.value)
    bad = C.resolve(toy_config(axes={"env.noise": [0.1]}))
    with pytest.raises(ConfigError) as e:
        C.validate_params(bad, ToyParams())
    assert e.value.key == "axes.env.noise"
    ints = C.resolve(toy_config(model={"capacity": 150.5, "max_capacity": 300}))
    with pytest.raises(ConfigError) as e:
        C.validate_params(ints, ToyParams())
    assert e.value.key == "model.capacity" and "integer" in str(e.value)


def test_param_path_maps_sections_onto_the_params_pytree():
    assert C.param_path("model.sigma_rbf") == "gp.sigma_rbf"
    assert C.param_path("controller.eta") == "ctrl.eta"
    assert C.param_path("env.noise_std") == "env.noise_std"
    flat = C.flatten_params(ToyParams())
    assert flat["gp.sigma_rbf"] == 0.6 and flat["ctrl.eta"] == 0.5 and flat["gp.capacity"] == 100


def test_numeric_keys_are_checked_against_importable_params_classes_before_any_build():
    # controller has a params class (fogpr_jax.control.ControlParams): a typo fails in resolve
    e = _err({"task": "synthetic", "controller": {"etta": 0.3}})
    assert e.key == "controller.etta" and "controller.eta" in str(e)


def test_registry_extends_with_one_line_per_section():
    C.register_section(C.Section("robot", "robot", {"arm": C.Field(str, "yumi",
                                                                   choices=("yumi", "ur5"))}))
    try:
        spec = C.resolve({"task": "synthetic", "robot": {"arm": "ur5", "gain": 2.0}})
        assert spec.structural["robot.arm"] == "ur5" and spec.numeric["robot.gain"] == 2.0
        assert C.param_path("robot.gain") == "robot.gain"
        assert _err({"task": "synthetic", "robot": {"arm": "kuka"}}).key == "robot.arm"
    finally:
        del C.SECTIONS["robot"]


def test_fingerprint_changes_with_results_relevant_values_only():
    a = C.resolve(toy_config())
    b = C.resolve(toy_config(output={"dir": "elsewhere"}))
    c = C.resolve(toy_config(seeds=4))
    d = C.resolve(toy_config(chunk_size=6))
    assert a.fingerprint() == b.fingerprint()
    assert len({a.fingerprint(), c.fingerprint(), d.fingerprint()}) == 3


def test_sweep_files_merge_over_their_base(tmp_path):
    (tmp_path / "base.yaml").write_text("task: synthetic\nsteps: 50\nmodel: {kind: fogpr, "
                                        "sigma_n: 1e-3}\naxes: {controller.eta: [0.1]}\n")
    (tmp_path / "sweep.yaml").write_text("base: base.yaml\nmodel: {sigma_rbf: 0.5}\n"
                                         "axes: {model.capacity: [10, 20]}\n")
    cfg = C.load_config(tmp_path / "sweep.yaml")
    assert cfg["model"] == {"kind": "fogpr", "sigma_n": 1e-3, "sigma_rbf": 0.5}
    assert cfg["axes"] == {"model.capacity": [10, 20]}  # axes replace, not merge
    assert cfg["steps"] == 50 and "base" not in cfg
    (tmp_path / "loop.yaml").write_text("base: loop.yaml\n")
    with pytest.raises(ConfigError, match="circular"):
        C.load_config(tmp_path / "loop.yaml")
    with pytest.raises(ConfigError, match="not found"):
        C.load_config(tmp_path / "missing.yaml")


@pytest.mark.parametrize("path", sorted(str(p.relative_to(REPO))
                                        for p in (REPO / "configs").rglob("*.yaml")
                                        if "plain" not in p.parts))  # non-sweep script settings
def test_every_shipped_config_resolves(path):
    spec = C.resolve(C.load_config(REPO / path))
    assert spec.structural["task"] in C.TASKS
    assert spec.n_numeric >= 1 and len(spec.combos()) >= 1


def test_embedded_default_config_resolves_to_a_small_sweep():
    spec = C.resolve(C.default_config())
    assert spec.structural["task"] in C.TASKS
    assert 1 < spec.n_numeric * len(spec.combos()) <= 64


def test_the_package_re_exports_every_modules_public_names():
    import importlib
    import pkgutil

    for m in pkgutil.iter_modules(C.__path__):
        mod = importlib.import_module(f"fogpr_jax.config.{m.name}")
        assert mod.__all__, m.name
        for name in set(mod.__all__) & set(C.__all__):
            assert getattr(C, name) is getattr(mod, name), (m.name, name)
    assert all(hasattr(C, n) for n in C.__all__)


@pytest.mark.slow
def test_the_experiment_layer_imports_the_task_contract_not_the_sweep_runner():
    import subprocess
    import sys

    code = ("import sys, fogpr_jax.experiment as e, fogpr_jax.task as t; "
            "assert e.Task is t.Task; print('fogpr_jax.sweep' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    from fogpr_jax import sweep, task

    assert sweep.Task is task.Task  # the old name still works
