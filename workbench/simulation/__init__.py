"""The closed-loop engine: any plant with ``step(x, u, Ts)``, any controller with ``command``."""

from .closed_loop import ClosedLoopRun, Controller, LinearPlant, Plant, closed_loop

__all__ = ["ClosedLoopRun", "Controller", "LinearPlant", "Plant", "closed_loop"]
