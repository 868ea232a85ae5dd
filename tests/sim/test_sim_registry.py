"""The scene table (fogpr_jax/sim/registry.py): one source of the names, feature specs and
tolerances that the config, the experiments and the reports read."""

import subprocess
import sys

import numpy as np
import pytest

from fogpr_jax import config as C
from fogpr_jax import sim
from fogpr_jax.sim import registry, synthetic


def test_the_config_tasks_are_the_registered_scenes():
    assert list(C.TASKS) == list(registry.registered()) == list(sim.registered())
    assert set(registry.mujoco_scenes()) == set(sim.SCENE_NAMES)
    assert set(registry.registered()) - set(registry.mujoco_scenes()) == {"synthetic"}


def test_the_mujoco_scene_configs_take_feature_and_tolerance_from_the_table():
    for name in sim.SCENE_NAMES:
        cfg = sim.default_config(name)
        assert (cfg.feature, cfg.success_tol) == (registry.SCENES[name].feature,
                                                  registry.SCENES[name].tol), name
    assert registry.SCENES["towel_folding"].tol == registry.FLAP_TOL == 9e-3
    assert registry.SCENES["peg_in_hole_stretchable"].feature == "two_points"


def test_the_synthetic_scene_carries_its_table_entry():
    env = synthetic.make_synthetic()
    assert (env.feature, env.success_tol) == (registry.SCENES["synthetic"].feature,
                                              registry.SCENES["synthetic"].tol)
    assert synthetic.make_synthetic(feature="rolled_towel").feature == "centroid_pair_distance"
    assert registry.factory("synthetic") is synthetic.make_synthetic
    assert registry.factory("rolled_towel") is None  # a MuJoCo scene: sim.make builds it


def test_a_registered_scene_is_a_valid_task_and_loads(monkeypatch):
    monkeypatch.setitem(registry.SCENES, "rope_b", registry.SCENES["synthetic"])  # undone after
    sim.register("rope_b", lambda **kw: synthetic.make_synthetic(**kw), feature="two_points",
                 tol=0.01, error_unit="m")
    assert C.resolve({"task": "rope_b"}).structural["task"] == "rope_b"
    assert sim.load("rope_b", n_points=8).n_points == 8
    assert registry.entry("rope_b").tol == 0.01
    with pytest.raises(TypeError, match="callable or 'module:function'"):
        sim.register("rope_c", "not a factory")


def test_an_unknown_scene_names_the_registered_ones():
    with pytest.raises(KeyError, match="registered:.*did you mean 'rolled_towel'"):
        registry.entry("rolled_towl")
    with pytest.raises(C.ConfigError, match="did you mean 'rolled_towel'"):
        C.resolve({"task": "rolled_towl"})


@pytest.mark.slow
def test_the_table_and_the_config_import_without_mujoco_or_jax():
    code = ("import sys; import fogpr_jax.config, fogpr_jax.sim.registry, fogpr_jax.cli as c; "
            "c.build_parser(); "
            "print(sorted(m for m in ('mujoco', 'jax') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_plastic_sheet_takes_its_other_features_at_the_same_points():
    a = sim.scenes.build(sim.default_config("plastic_sheet"))[1]
    b = sim.scenes.build(sim.default_config("plastic_sheet", feature="centroid_root_surface_variation"))[1]
    assert b.feedback_idx == a.feedback_idx and dict(b.feature_kwargs) == dict(a.feature_kwargs)
    c = sim.scenes.build(sim.default_config("plastic_sheet", feature="centroid_surface_variation_offset"))[1]
    assert c.feedback_idx == a.feedback_idx
    assert {k: v for k, v in c.feature_kwargs.items() if k != "groups"} == dict(a.feature_kwargs)
    # the offset's groups: the feedback columns next to each gripper (all their points)
    ga, gb = c.feature_kwargs["groups"]
    x = c.vert_offset[list(c.feedback_idx), 0]
    assert len(ga) == len(gb) == 5 and np.all(x[list(ga)] == x.min()) and np.all(x[list(gb)] == x.max())
    assert np.sum(x == x.min()) == len(ga) and np.sum(x == x.max()) == len(gb)
    # feedback_margin: the feedback columns move in from the held edges, the same count
    d = sim.scenes.build(sim.default_config("plastic_sheet", feedback_margin=2))[1]
    held = {float(v) for g in d.grasp_idx for v in d.vert_offset[list(g), 0]}
    xd = d.vert_offset[list(d.feedback_idx), 0]
    assert len(d.feedback_idx) == len(a.feedback_idx) and d.feature_kwargs == a.feature_kwargs
    spacing = 0.04
    assert min(abs(x - h) for x in xd for h in held) == pytest.approx(2 * spacing)
    xa = a.vert_offset[list(a.feedback_idx), 0]
    assert min(abs(x - h) for x in xa for h in held) == pytest.approx(spacing)
    with pytest.raises(ValueError, match="feedback_margin must be in"):
        sim.scenes.build(sim.default_config("plastic_sheet", feedback_margin=4))
    with pytest.raises(ValueError, match="unknown feature 'centroid_sv'"):
        sim.scenes.build(sim.default_config("plastic_sheet", feature="centroid_sv"))
