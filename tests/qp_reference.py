"""References for the MPC QP of ``control.qp`` shared by the fast path's tests (not a test module):
a cvxpy + Clarabel build at tight tolerances (independent of ``workbench.control.fastmpc``), the
error measure the fast path is held to, and the KKT conditions of the input-bounded QP checked by
plain linear algebra on the condensed matrices."""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np
import scipy.linalg

from workbench.control.fastmpc import condensed_matrices
from workbench.control.qp import MPCProblemData

#: Clarabel's default gap tolerance (1e-8) leaves first-input errors up to ~1e-2 relative when
#: bounds are active (the objective is flat to 1e-8 in weakly constrained directions).
TIGHT = dict(tol_gap_abs=1e-14, tol_gap_rel=1e-14, tol_feas=1e-14, tol_ktratio=1e-12, max_iter=400)


def rel_err(u: np.ndarray, u_ref: np.ndarray) -> float:
    """‖u − u_ref‖∞ / ‖u_ref‖∞ (with a floor so that u_ref = 0 is not divided by)."""
    return float(np.abs(u - u_ref).max() / max(np.abs(u_ref).max(), 1e-9))


class CvxpyReference:
    """The QP of ``control.qp`` in cvxpy (stage-wise bounds as Parameters), solved by Clarabel."""

    def __init__(self, d: MPCProblemData) -> None:
        N, nx, nu = d.N, d.nx, d.nu
        self.x = cp.Variable((N + 1, nx))
        self.u = cp.Variable((N, nu))
        self.x0 = cp.Parameter(nx)
        self.xlo, self.xhi = cp.Parameter((N, nx)), cp.Parameter((N, nx))
        self.ulo, self.uhi = cp.Parameter((N, nu)), cp.Parameter((N, nu))
        dx = self.x - np.tile(d.x_ref, (N + 1, 1))
        cost = sum(cp.quad_form(dx[i], d.Q) + cp.quad_form(self.u[i], d.R) for i in range(N))
        cost += cp.quad_form(dx[N], d.P)
        cons = [self.x[0] == self.x0,
                self.x[1:] == self.x[:-1] @ d.A.T + self.u @ d.B.T,
                self.u >= self.ulo, self.u <= self.uhi,
                self.x[1:] >= self.xlo, self.x[1:] <= self.xhi]
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        self.set_bounds(d.x_min, d.x_max, d.u_min, d.u_max)

    def set_bounds(self, x_min, x_max, u_min, u_max) -> None:
        N, nx, nu = self.u.shape[0], self.x.shape[1], self.u.shape[1]
        big = 1e9  # Parameters cannot hold inf; far beyond any state of these tests
        self.xlo.value = np.maximum(np.broadcast_to(x_min, (N, nx)), -big)
        self.xhi.value = np.minimum(np.broadcast_to(x_max, (N, nx)), big)
        self.ulo.value = np.maximum(np.broadcast_to(u_min, (N, nu)), -big)
        self.uhi.value = np.minimum(np.broadcast_to(u_max, (N, nu)), big)

    def solve(self, x_init: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        self.x0.value = np.asarray(x_init, float)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.problem.solve(solver=cp.CLARABEL, **TIGHT)
        assert self.problem.status in ("optimal", "optimal_inaccurate"), self.problem.status
        return self.u.value, self.x.value, float(self.problem.value)


def assert_input_bounded_kkt(d: MPCProblemData, x: np.ndarray, u_pred: np.ndarray,
                             u_lo: np.ndarray, u_hi: np.ndarray) -> None:
    """KKT of min_U J(x, U) s.t. u_lo ≤ u_i ≤ u_hi on the condensed QP (state bounds inactive):
    ∇J = 0 on free inputs, ∇J ≥ 0 at lower and ≤ 0 at upper bounds (relative to max|∇J|), and
    both sides active somewhere."""
    Phi, Gamma, Cv = condensed_matrices(d.A, d.B, d.N, np.zeros(d.nx))
    Qbar = scipy.linalg.block_diag(*([d.Q] * (d.N - 1) + [d.P]))
    U = u_pred.reshape(-1)
    grad = 2 * (Gamma.T @ Qbar @ (Phi @ x + Gamma @ U + Cv) + np.kron(np.eye(d.N), d.R) @ U)
    lo, hi = np.tile(u_lo, d.N), np.tile(u_hi, d.N)
    at_lo, at_hi = np.isclose(U, lo, atol=1e-10), np.isclose(U, hi, atol=1e-10)
    free = ~(at_lo | at_hi)
    assert at_lo.any() and at_hi.any()
    scale = np.abs(grad).max()
    assert np.abs(grad[free]).max() < 1e-9 * scale
    assert np.all(grad[at_lo] >= -1e-9 * scale) and np.all(grad[at_hi] <= 1e-9 * scale)
