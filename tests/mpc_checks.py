"""Checks of the cvxpy nominal MPC shared by the generic and the paper's MPC tests (not a test
module): Parameter updates keep one compiled program; the terminal constraint x_N ∈ X_f binds
exactly when the free plan ends outside X_f."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.control.mpc import NominalMPC
from workbench.control.qp import MPCProblemData
from workbench.sets import Box


def assert_parameter_updates_never_recompile(data: MPCProblemData, x: np.ndarray, model) -> None:
    """After a first solve from x, ``set_model(*model)``, halved input bounds and a solve from x/2
    leave cvxpy's compiled program the same object (skipped where cvxpy does not expose it)."""
    mpc = NominalMPC(data, parametric_model=True)
    mpc.solve(x)
    program = getattr(getattr(mpc.backend.problem, "_cache", None), "param_prog", None)
    if program is None:
        pytest.skip("this cvxpy version does not expose its compiled-program cache")
    mpc.set_model(*model)
    mpc.set_bounds(u_min=0.5 * data.u_min, u_max=0.5 * data.u_max)
    assert mpc.solve(0.5 * x).ok
    assert mpc.backend.problem._cache.param_prog is program


def assert_terminal_set_binds_when_it_must(data: MPCProblemData, Xf, near: np.ndarray,
                                           far: np.ndarray) -> None:
    """Xf an LQR level set {xᵀPx ≤ level}: from ``near`` the free plan ends inside it and X_f
    changes nothing; from ``far`` it ends outside, the bound plan ends on X_f at a higher cost;
    a tiny box X_f (any sets-protocol set) is met too."""
    free = NominalMPC(data).solve(near)
    assert free.x_pred[-1] @ data.P @ free.x_pred[-1] <= Xf.level
    np.testing.assert_allclose(NominalMPC(data, terminal_set=Xf).solve(near).u, free.u,
                               rtol=1e-5, atol=1e-6)
    free, bound = NominalMPC(data).solve(far), NominalMPC(data, terminal_set=Xf).solve(far)
    assert free.x_pred[-1] @ data.P @ free.x_pred[-1] > Xf.level
    assert bound.ok and bound.x_pred[-1] @ data.P @ bound.x_pred[-1] <= Xf.level * (1 + 1e-6)
    assert bound.objective > free.objective
    tiny = Box.symmetric(np.full(data.nx, 1e-3))  # any sets-protocol X_f works too
    forced = NominalMPC(data, terminal_set=tiny).solve(near)
    assert forced.ok and np.abs(forced.x_pred[-1]).max() <= 1e-3 * (1 + 1e-6)
