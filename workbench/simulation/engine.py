"""The workbench's one time loop: every closed loop, Monte Carlo and lifted run steps through it.

A *run* drives one plant state x_k (shape (n,)) or a batch of R of them (shape (R, n)). Per step
k = 0, 1, …, for every run that is still live (k < ``run.steps`` and not ``run.done``):

    U_r  = run.command(k)                 the inputs applied at step k, (m,) or (R, m)
    X⁺   = plant.step(X, U, Ts)           one call on every live run's rows stacked
    run.advance(k, X⁺_r)                  the run takes its successors: adds its additive
                                          disturbance, records the step, checks its premises

So the runs of one plant share one batched plant call per sample, and each run keeps its own
controller, delay channel, random streams and monitors. A plant that declares ``batched = True``
gets the whole stack in one call; any other plant is stepped row by row (``step_rows``), so a
user's plant with ``step(x, u, Ts)`` on one state is enough.

Everything a time loop needs besides the plant lives in the run: the delay channel
(``workbench.delay.channel``), disturbances (``ConvexSet.sample``), and the per-step premise
monitors (``workbench.simulation.monitors``). ``tests/tools/test_architecture.py`` allows a loop over
the time index that steps a plant or a controller in this module only.
"""

from __future__ import annotations

from typing import Any, Protocol, Sequence

import numpy as np


class Run(Protocol):
    """One run, or a batch of runs with a common horizon, between two plant steps."""

    steps: int
    """Horizon T: the run takes steps k = 0 … T−1 (fewer if it sets ``done``)."""
    done: bool
    """Set by the run to stop early (e.g. a non-finite state)."""

    @property
    def x(self) -> np.ndarray:
        """The current plant state(s): (n,) for one run, (R, n) for a batch."""

    def command(self, k: int) -> np.ndarray:
        """The input(s) applied to the plant at step k: (m,) or (R, m), as ``x``."""

    def advance(self, k: int, x_next: np.ndarray) -> None:
        """Take Φ(x_k, u_k) from the plant (shape of ``x``): the run's x becomes x_{k+1}."""


def step_rows(plant: Any, X: np.ndarray, U: np.ndarray, Ts: float) -> np.ndarray:
    """x⁺ = plant.step(x, u, Ts) for every row of X (R, n) and U (R, m): one call on the stack
    when the plant declares ``batched = True``, one call per row otherwise."""
    if getattr(plant, "batched", False):
        return np.asarray(plant.step(X, U, Ts), float).reshape(X.shape[0], -1)
    return np.array([np.asarray(plant.step(x, u, Ts), float) for x, u in zip(X, U)])


def run_lockstep(plant: Any, runs: Sequence[Run], Ts: float) -> int:
    """Step every run to its horizon in lockstep on one plant; returns the number of steps taken.

    Runs may mix single states and batches; their rows are stacked for one plant call per step.
    """
    runs = list(runs)
    horizon = max((int(r.steps) for r in runs), default=0)
    for k in range(horizon):
        live = [r for r in runs if k < r.steps and not r.done]
        if not live:
            return k
        states = [np.asarray(r.x, float) for r in live]
        inputs = [np.asarray(r.command(k), float) for r in live]
        X = np.vstack([np.atleast_2d(x) for x in states])
        U = np.vstack([np.atleast_2d(u) for u in inputs])
        X_next = step_rows(plant, X, U, Ts)
        row = 0
        for r, x in zip(live, states):
            rows = 1 if x.ndim == 1 else x.shape[0]
            nxt = X_next[row:row + rows]
            r.advance(k, nxt[0] if x.ndim == 1 else nxt)
            row += rows
    return horizon


__all__ = ["Run", "run_lockstep", "step_rows"]
