"""The closed-loop engine (one time loop, ``engine.run_lockstep``): any plant with ``step(x, u, Ts)``,
any controller with ``command``;
each step's certificate premises monitored (``PREMISES``), certified only when all held."""

from .closed_loop import (PREMISES, W_TOL, ClosedLoopError, ClosedLoopRun, Controller, FunctionPlant,
                          LinearPlant, Plant, RunMetrics, closed_loop)

__all__ = ["ClosedLoopError", "ClosedLoopRun", "Controller", "FunctionPlant", "LinearPlant", "Plant",
           "PREMISES", "RunMetrics", "W_TOL", "closed_loop"]
