"""Solver-agnostic description of the MPC quadratic program and the result every solver path returns.

The QP (eqs. (5)–(7) of the paper) in deviation from the reference x_ref:

    min  Σ_{i<N} ‖x_i − x_ref‖²_Q + ‖u_i‖²_R + ‖x_N − x_ref‖²_P
    s.t. x_0 = x_init,  x_{i+1} = A x_i + B u_i,  x_min ≤ x_i ≤ x_max,  u_min ≤ u_i ≤ u_max,
         [ |u_0 − u_prev| ≤ r,  |u_{i+1} − u_i| ≤ r ]   (optional rate rows, ``rate_limit`` = r).

Every backend of the online QP (``QPBackend``: the cvxpy reference ``mpc.CvxpyQP``, the
pre-factored exact ``fastmpc.FastMPC``, the direct solver APIs of ``solvers``) takes an
``MPCProblemData``, keeps the QP set up between solves and returns an ``MPCResult`` of the
same shape; ``mpc.NominalMPC`` holds one of them under the controllers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

#: cvxpy-style statuses that count as a usable solution.
OK_STATUSES = frozenset({"optimal", "optimal_inaccurate", "solved", "unconstrained-optimal"})


@dataclass(frozen=True)
class MPCProblemData:
    """Matrices and bounds of one MPC QP (bounds may already be tightened)."""

    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    P: np.ndarray
    N: int
    x_min: np.ndarray
    x_max: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    x_ref: np.ndarray
    rate_limit: np.ndarray | None = None
    """Optional per-channel bound r (n_u,) on the input increments: |u_{i+1} − u_i| ≤ r for
    i = 0…N−2 and |u_0 − u_prev| ≤ r against the previous (nominal) input u_prev, which the
    solver holds as a parameter (``set_previous_input``; 0 until set). None: no rate rows."""

    @property
    def nx(self) -> int:
        return int(self.A.shape[0])

    @property
    def nu(self) -> int:
        return int(self.B.shape[1])

    @property
    def n_variables(self) -> int:
        """Decision variables counting the initial state: N·n_u + (N+1)·n_x (822 in the paper)."""
        return self.N * self.nu + (self.N + 1) * self.nx


@dataclass(frozen=True)
class MPCResult:
    """One solve: the first input, the predicted trajectories, and how the solve went."""

    u: np.ndarray
    """First input to apply (n_u,); the nominal input for Tube-MPC."""
    x_pred: np.ndarray
    """Predicted (nominal) states, shape (N+1, n_x); row 0 is the initial (nominal) state."""
    u_pred: np.ndarray
    """Predicted inputs, shape (N, n_u)."""
    status: str
    objective: float
    solve_time: float
    """Wall-clock seconds spent in the solver call (s)."""
    solver: str
    info: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status in OK_STATUSES


@runtime_checkable
class QPBackend(Protocol):
    """One MPC QP (``MPCProblemData``), set up once and re-solved from each x_init.

    Between solves only data moves: the (tightened) bounds, the prediction model
    x⁺ = A x + B u + c, and u_prev of the rate row |u_0 − u_prev| ≤ r. ``solve`` never raises
    on a solver failure: the ``MPCResult`` status says what the solver reported (``ok`` only
    for an optimum), with NaN inputs and predictions.
    """

    name: str

    def set_bounds(self, *, x_min: np.ndarray | None = None, x_max: np.ndarray | None = None,
                   u_min: np.ndarray | None = None, u_max: np.ndarray | None = None) -> None:
        """Replace any of the bounds (None keeps one), each one vector per signal (``FastMPC``
        and the direct backends also take one row per stage); lo > hi raises ValueError."""
        ...

    def set_model(self, A: np.ndarray, B: np.ndarray, c: np.ndarray | None = None) -> None:
        """Predict with x⁺ = A x + B u + c (c = 0 when None) from the next solve on."""
        ...

    def set_previous_input(self, u_prev: np.ndarray) -> None:
        """u_prev of the rate row |u_0 − u_prev| ≤ r; ignored without ``rate_limit``."""
        ...

    @property
    def previous_input(self) -> np.ndarray | None:
        """The u_prev the next solve uses (None without ``rate_limit``)."""
        ...

    def restart(self) -> None:
        """Forget what the solver kept from earlier solves that would change the next one."""
        ...

    def solve(self, x_init: np.ndarray) -> MPCResult:
        """The QP from x_0 = x_init."""
        ...


def failed_result(N: int, nx: int, nu: int, status: str, solver: str, solve_time: float,
                  info: dict | None = None) -> MPCResult:
    """The ``MPCResult`` of a solve without a usable point: NaN inputs and predictions."""
    nan_u = np.full((N, nu), np.nan)
    return MPCResult(u=nan_u[0], x_pred=np.full((N + 1, nx), np.nan), u_pred=nan_u,
                     status=status, objective=float("nan"), solve_time=solve_time,
                     solver=solver, info={} if info is None else info)
