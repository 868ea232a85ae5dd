"""How long a sweep will take: a cost model per world-step, not a probe (``fogpr sweep --dry-run``).

.. math::

    t \\approx \\sum_{\\text{combos}} \\Big( t_\\text{compile}(\\text{task}) +
        n_\\text{chunks}\\,B_\\text{chunk}\\,T\\;c(\\text{task}, \\text{robot}, \\text{model})\\Big)

with ``B_chunk`` the chunk size (the last chunk is padded to it, so it costs a full one), ``T``
the control steps and ``c`` the seconds per world-step (one control step of one rollout:
physics, features, tracker, controller). The constants were measured by
``benchmarks/bench_sweep_cost.py`` on a shared 2-core x86_64 CPU and scaled to an idle one (see
below): expect the estimate to be off by up to 2× either way, more on another machine or under
load. The MJX-Warp backend is not measured.
A probe (compiling and timing one chunk) would be more faithful but costs the compile time,
which is most of a small sweep.
"""

from __future__ import annotations

import math
from typing import NamedTuple

__all__ = ["Estimate", "estimate", "PER_WORLD_STEP_S", "COMPILE_S", "ROBOT_BUILD_S",
           "ROBOT_STEP_S", "MODEL_STEP_S"]

# Measured by benchmarks/bench_sweep_cost.py (chunks of 16 rollouts, 40 steps, configs/<task>.yaml:
# M = 300, σ adapted every 10 steps) on the shared 2-core machine at load average 7-10, then
# scaled by 2 / load to an idle 2-core CPU (a process got about that share of it). Checked on the
# quick start: measured 64 s at load 4 (~30-40 s idle); this model says ~45 s.
# Seconds per world-step without the robot (the synthetic rope has none; its number is from
# configs/sweeps/synthetic_noise.yaml end to end, 146 s at load 8, in chunks of 256 as its configs
# use: a batch of 256 FO-GPR states (M = 300) no longer fits the cache, 16 would cost a fifth):
PER_WORLD_STEP_S = {
    "synthetic": 0.5e-3,
    "rolled_towel": 13e-3,
    "plastic_sheet": 14e-3,
    "peg_in_hole_stretchable": 24e-3,
    "peg_in_hole_unstretchable": 24e-3,
    "towel_folding": 14e-3,
}
# Compiling one structural combo's rollout program (without the robot), seconds.
COMPILE_S = {
    "synthetic": 10.0,
    "rolled_towel": 14.0,
    "plastic_sheet": 12.0,
    "peg_in_hole_stretchable": 11.0,
    "peg_in_hole_unstretchable": 12.0,
    "towel_folding": 30.0,
}
# robot: true adds, per combo, placing the YuMi and compiling its IK into the rollout, and per
# world-step the IK (measured on the rolled towel: 23 s + 48 s, 4.5 ms).
ROBOT_BUILD_S = 23.0 + 48.0
ROBOT_STEP_S = 4.5e-3
# Extra seconds per world-step of a model kind over FO-GPR (on the synthetic rope, M = 300, d = 6).
MODEL_STEP_S = {"fogpr": 0.0, "offline_gpr": 0.0, "linear": 0.0, "standard_gpr": 0.6e-3}


class Estimate(NamedTuple):
    """A sweep's estimated run time.

    Attributes:
      seconds: total (None where a combo's task or backend is not in the model).
      compile_s, run_s: its two parts.
      world_steps: rollouts x steps computed (padding included).
      missing: why there is no estimate (empty when there is one).
    """

    seconds: float | None
    compile_s: float
    run_s: float
    world_steps: int
    missing: str = ""

    def text(self) -> str:
        if self.seconds is None:
            return f"estimate: none ({self.missing})"
        return (f"estimate: ~{_fmt(self.seconds)} on an idle 2-core CPU (cost model, not a "
                f"probe: ~{_fmt(self.compile_s)} compiling + {self.world_steps} world-steps "
                f"~{_fmt(self.run_s)}; constants from benchmarks/bench_sweep_cost.py; within "
                "about 2x, slower on a loaded machine)")


def _fmt(s: float) -> str:
    if s < 90:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


def estimate(spec) -> Estimate:
    """The cost model's run time of a resolved config (:class:`fogpr_jax.config.SweepSpec`)."""
    n = spec.n_numeric
    per_combo_steps = math.ceil(n / spec.chunk_size) * spec.chunk_size
    compile_s = run_s = 0.0
    world_steps = 0
    missing = []
    for combo in spec.combos():
        task, steps = combo["task"], int(combo["steps"])
        world_steps += per_combo_steps * steps
        if combo.get("backend", "c") != "c" and task != "synthetic":
            missing.append(f"backend {combo['backend']!r} is not measured")
            continue
        if task not in PER_WORLD_STEP_S:
            missing.append(f"task {task!r} is not in the cost model")
            continue
        robot = bool(combo.get("robot")) and task != "synthetic"
        ws = PER_WORLD_STEP_S[task] + (ROBOT_STEP_S if robot else 0.0)
        ws += MODEL_STEP_S.get(combo.get("model.kind", "fogpr"), 0.0)
        compile_s += COMPILE_S[task] + (ROBOT_BUILD_S if robot else 0.0)
        run_s += per_combo_steps * steps * max(ws, 1e-5)
    if missing:
        return Estimate(None, compile_s, run_s, world_steps, "; ".join(sorted(set(missing))))
    return Estimate(compile_s + run_s, compile_s, run_s, world_steps)
