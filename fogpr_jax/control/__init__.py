"""The visual-servo controller: on top of any ``fogpr_jax.gp`` model."""

from fogpr_jax.control.servo import ControlParams, Controller, ServoParams, ServoState, servo

__all__ = ["ControlParams", "Controller", "ServoParams", "ServoState", "servo"]
