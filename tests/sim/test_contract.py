"""The scene contract (fogpr_jax/sim/contract.py): both kinds of scene satisfy it (no physics)."""

import dataclasses
import inspect

import jax
import pytest

from fogpr_jax import sim
from fogpr_jax.sim import contract, env, synthetic
from fogpr_jax.sim.contract import Scene, SceneState

_METHODS = ("default_params", "reset", "step", "observe", "true_feedback")


def _members(proto) -> set[str]:
    names = set(proto.__annotations__)
    return names | {n for n in vars(proto) if not n.startswith("_") and callable(getattr(proto, n))}


def _instance_attributes(cls) -> set[str]:
    """What an instance of ``cls`` has: class attributes, dataclass or NamedTuple fields."""
    names = {n for n in dir(cls) if not n.startswith("__")}
    if dataclasses.is_dataclass(cls):
        names |= {f.name for f in dataclasses.fields(cls)}
    return names | set(getattr(cls, "_fields", ()))


def test_the_protocol_lists_what_the_rollout_uses():
    assert set(_METHODS) <= _members(Scene)
    assert {"feature", "feature_kwargs", "success_tol", "n_grippers", "n_points", "feedback_idx",
            "max_step"} <= _members(Scene)


@pytest.mark.parametrize("cls, state", [(env.Env, env.EnvState),
                                        (synthetic.SyntheticEnv, synthetic.SyntheticState)])
def test_both_scene_classes_have_every_member_of_the_contract(cls, state):
    assert _members(Scene) <= _instance_attributes(cls), _members(Scene) - _instance_attributes(cls)
    assert _members(SceneState) <= set(state._fields)


@pytest.mark.parametrize("cls", [env.Env, synthetic.SyntheticEnv])
def test_the_scene_methods_accept_the_contracts_calls(cls):
    for name in _METHODS:
        theirs = inspect.signature(getattr(cls, name))
        ours = inspect.signature(getattr(Scene, name))
        args = [p.name for p in ours.parameters.values() if p.default is inspect.Parameter.empty]
        kwargs = {p.name: p.default for p in ours.parameters.values()
                  if p.default is not inspect.Parameter.empty}
        theirs.bind(*args, **kwargs)  # raises TypeError if the scene cannot take the call


def test_a_synthetic_scene_and_its_state_are_instances_of_the_contract():
    rope = synthetic.make_synthetic()
    assert isinstance(rope, Scene) and isinstance(rope, sim.Scene)
    state = rope.reset(jax.random.key(0), rope.default_params())
    assert isinstance(state, SceneState)
    obs = rope.observe(state, rope.default_params(), jax.random.key(1))
    assert type(obs) is contract.Obs and type(obs) is env.Obs and type(obs) is synthetic.Obs


def test_one_obs_type_and_one_sensor_list():
    assert env.Obs is synthetic.Obs is sim.Obs is contract.Obs
    assert env.SENSORS is synthetic.SENSORS is contract.SENSORS


@pytest.mark.slow
def test_a_mujoco_scene_is_an_instance_of_the_contract(small_c_envs):
    for name, e in small_c_envs.items():
        assert isinstance(e, Scene), name
        assert isinstance(e.initial_state(), SceneState), name
