"""Config names meet the layers: build_fn builds what the config says."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import experiment, gp


def _structural(**kw):
    s = {"task": "synthetic", "backend": "c", "steps": 20,
         "model": {"kind": "fogpr", "max_capacity": 16, "forgetting": "oldest"},
         "controller": {"sample": True}, "metrics": {"tol": 1e-3, "success_window": 5},
         "output": {"traces": True, "trace_stride": 5}, "env": {"overrides": {}}}
    s.update(kw)
    return s


@pytest.mark.slow
def test_build_fn_runs_the_rollout_the_config_names():
    s = _structural()
    task = experiment.build_fn(s)
    _, model, ro = experiment.build_rollout(s)
    assert model.name == "fogpr" and model.dim_x == 6 and model.dim_y == 6
    p = task.default_params._replace(gp=task.default_params.gp._replace(capacity=16))
    batch = jax.tree.map(lambda a: jnp.stack([jnp.asarray(a)] * 2), p)
    keys = jax.random.split(jax.random.PRNGKey(1), 2)
    out = task.run(batch, keys)
    assert out["error_trace"].shape == (2, 4)
    m, tr = jax.jit(ro.run)(p, keys[1])
    np.testing.assert_allclose(out["final_error"][1], m.final_error, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(out["error_trace"][1], tr.error, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("kind,name", [("standard_gpr", "standard_gpr"), ("linear", "linear"),
                                       ("offline_gpr", "offline_fogpr")])
def test_every_model_kind_builds_with_the_scene_sizes(kind, name):
    model = experiment.build_model({"model": {"kind": kind, "max_capacity": 8}}, 6, 6)
    assert model.name == name and model.dim_x == 6


def test_unknown_model_kind_is_named_in_the_error():
    with pytest.raises(ValueError, match="model.kind"):
        experiment.build_model({"model": {"kind": "svm"}}, 6, 6)


def test_a_trace_stride_that_does_not_divide_steps_is_rejected():
    with pytest.raises(ValueError, match="trace_stride"):
        experiment.build_rollout(_structural(output={"traces": True, "trace_stride": 3}))
