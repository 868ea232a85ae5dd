"""The visual-servo controller: on top of any ``fogpr_jax.gp`` model."""

from fogpr_jax.control.loop import (
    CycleParams,
    CycleState,
    LoopState,
    RobotCycle,
    RobotLoop,
    cycle_step,
    loop_step,
    robot_cycle,
    robot_loop,
)
from fogpr_jax.control.servo import ControlParams, Controller, ServoParams, ServoState, servo

__all__ = ["ControlParams", "Controller", "ServoParams", "ServoState", "servo",
           "RobotLoop", "RobotCycle", "robot_loop", "robot_cycle", "loop_step", "cycle_step",
           "LoopState", "CycleState", "CycleParams"]
