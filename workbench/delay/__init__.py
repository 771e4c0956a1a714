"""Delay on arrays: the actuator/measurement channel and its lifted switched-linear model.

The names are imported on first use (PEP 562 ``__getattr__``), so importing the package
costs only the submodules of the names used; ``from workbench.delay import X`` works as
before and ``__all__`` lists every name (documentation tools, ``import *``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import exports

#: Public name -> the submodule that defines it.
_WHERE = {
    "ActuatorChannel": "channel", "MeasurementChannel": "channel", "delay_schedule": "channel",
    "lifted_error_modes": "lifted",
}

__all__ = ["ActuatorChannel", "delay_schedule", "lifted_error_modes",
           "MeasurementChannel"]

if TYPE_CHECKING:  # static analysers see each name where it is defined
    from .channel import ActuatorChannel, MeasurementChannel, delay_schedule
    from .lifted import lifted_error_modes

__getattr__, __dir__ = exports(__name__, _WHERE)
