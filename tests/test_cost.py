"""The sweep cost model (fogpr_jax/cost.py): what it counts and when it declines to guess."""

import pytest

from fogpr_jax import config as C
from fogpr_jax import cost

from toy_task import toy_config


def _spec(**over):
    return C.resolve(toy_config(**over))


def test_the_estimate_counts_padded_world_steps_and_one_compile_per_looped_combo():
    spec = _spec()  # 2 combos (model.kind) x 18 rollouts in chunks of 5 (padded to 20), 12 steps
    est = cost.estimate(spec)
    assert est.world_steps == 2 * 20 * 12
    assert est.compile_s == pytest.approx(2 * cost.COMPILE_S["synthetic"])
    ws = cost.PER_WORLD_STEP_S["synthetic"]
    kinds = (cost.MODEL_STEP_S["fogpr"], cost.MODEL_STEP_S["linear"])
    assert est.run_s == pytest.approx(sum(20 * 12 * (ws + k) for k in kinds))
    assert est.seconds == pytest.approx(est.compile_s + est.run_s)


def test_twice_the_seeds_in_full_chunks_is_twice_the_run_time_and_the_same_compile():
    a = cost.estimate(_spec(seeds=5, chunk_size=6))   # 30 rollouts per combo: 5 full chunks
    b = cost.estimate(_spec(seeds=10, chunk_size=6))  # 60: 10 full chunks
    assert b.run_s == pytest.approx(2 * a.run_s) and b.compile_s == a.compile_s


def test_the_robot_and_a_slower_model_cost_more_per_step():
    base = dict(task="rolled_towel", axes={})
    fo = cost.estimate(_spec(**base, robot=False))
    rb = cost.estimate(_spec(**base, robot=True))
    gp = cost.estimate(_spec(**base, robot=False, model={"kind": "standard_gpr",
                                                         "max_capacity": 300, "capacity": 200}))
    assert rb.seconds > fo.seconds and rb.compile_s > fo.compile_s and gp.run_s > fo.run_s


def test_no_estimate_for_what_was_not_measured_and_the_text_says_why():
    est = cost.estimate(_spec(task="rolled_towel", backend="warp"))
    assert est.seconds is None and est.text() == "estimate: none (backend 'warp' is not measured)"
    text = cost.estimate(_spec()).text()
    assert text.startswith("estimate: ~") and "cost model, not a probe" in text
