"""Delay on arrays: the actuator/measurement channel and its lifted switched-linear model."""

from .channel import ActuatorChannel, MeasurementChannel, delay_schedule
from .lifted import lifted_error_modes

__all__ = ["ActuatorChannel", "MeasurementChannel", "delay_schedule", "lifted_error_modes"]
