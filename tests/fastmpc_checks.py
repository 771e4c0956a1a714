"""The fast path's checks against the reference QP, shared by the generic (three double-integrator
axes) and the paper's (12-state) tests of ``workbench.control.fastmpc`` (not a test module): each
takes the problem data and the initial state and asserts what the same-named tests state."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.control.fastmpc import FastMPC
from workbench.control.qp import MPCProblemData

from qp_reference import CvxpyReference, assert_input_bounded_kkt, rel_err


def assert_lqr_run_agrees(d: MPCProblemData, ref: CvxpyReference, x0: np.ndarray) -> None:
    """Four steps with the bounds inactive: first input equal to the reference to 1e-5 rel,
    objective to 1e-7, every solve on the unconstrained path."""
    fast = FastMPC(d)
    x = np.array(x0, float)
    for _ in range(4):
        res = fast.solve(x)
        u_ref, _, obj = ref.solve(x)
        assert res.status == "unconstrained-optimal"
        assert rel_err(res.u, u_ref[0]) < 1e-5
        assert res.objective == pytest.approx(obj, rel=1e-7)
        x = d.A @ x + d.B @ res.u
    assert fast.stats["unconstrained"] == 4 and fast.stats["qp"] == 0


def assert_tight_input_bound_agrees_and_is_kkt_optimal(d: MPCProblemData, ref: CvxpyReference,
                                                       x0: np.ndarray, fraction: float) -> None:
    """Inputs bounded at ``fraction`` of their limits (saturated on both sides): three warm-started
    solves equal to the reference (input 1e-5 rel, objective 1e-9) within the bounds, some by the
    verified active-set guess, the last KKT-optimal. ``ref``'s bounds are restored."""
    u_lo, u_hi = fraction * d.u_min, fraction * d.u_max
    fast = FastMPC(d)
    fast.set_bounds(u_min=u_lo, u_max=u_hi)
    ref.set_bounds(d.x_min, d.x_max, u_lo, u_hi)
    try:
        x = np.array(x0, float)
        for _ in range(3):  # warm-started re-solves along a trajectory
            x_solved = x
            res = fast.solve(x)
            u_ref, _, obj = ref.solve(x)
            assert res.ok and res.info["path"] != "unconstrained"
            assert rel_err(res.u, u_ref[0]) < 1e-5
            assert res.objective == pytest.approx(obj, rel=1e-9)
            assert np.all(res.u_pred >= u_lo - 1e-9) and np.all(res.u_pred <= u_hi + 1e-9)
            x = d.A @ x + d.B @ res.u
        assert fast.stats["guess"] >= 1  # the verified active-set guess did some of the work
        # KKT by independent linear algebra on the condensed QP (state bounds are far away here)
        assert_input_bounded_kkt(d, x_solved, res.u_pred, u_lo, u_hi)
    finally:
        ref.set_bounds(d.x_min, d.x_max, d.u_min, d.u_max)


def assert_active_stagewise_state_bound_agrees(d: MPCProblemData, x0: np.ndarray, i: int) -> None:
    """State i capped from stage 2 on at half its free peak: solved on the QP path, equal to the
    reference, the cap active and met."""
    x = np.array(x0, float)
    fast = FastMPC(d)
    peak = fast.solve(x).x_pred[:, i].max()
    x_hi = np.tile(np.array(d.x_max), (d.N, 1))
    x_hi[1:, i] = 0.5 * peak  # from stage 2 on
    fast.set_bounds(x_max=x_hi)
    ref = CvxpyReference(d)
    ref.set_bounds(d.x_min, x_hi, d.u_min, d.u_max)
    res = fast.solve(x)
    u_ref, _, obj = ref.solve(x)
    assert res.ok and res.info["path"] == "qp"  # state rows needed
    assert rel_err(res.u, u_ref[0]) < 1e-5
    assert res.objective == pytest.approx(obj, rel=1e-9)
    assert np.max(res.x_pred[2:, i]) == pytest.approx(0.5 * peak, rel=1e-9)  # active
    assert np.all(res.x_pred[1:, i] <= x_hi[:, i] + 1e-9)


def assert_loose_bounds_return_to_the_unconstrained_path(d: MPCProblemData, x0: np.ndarray) -> None:
    """Bounds tightened to 2 % then set back: the unconstrained path again, the same input."""
    fast = FastMPC(d)
    x = np.array(x0, float)
    u_free = fast.solve(x).u
    fast.set_bounds(u_min=0.02 * d.u_min, u_max=0.02 * d.u_max)
    assert fast.solve(x).info["path"] != "unconstrained"
    fast.set_bounds(u_min=d.u_min, u_max=d.u_max)
    res = fast.solve(x)
    assert res.info["path"] == "unconstrained"
    np.testing.assert_array_equal(res.u, u_free)


def assert_direct_solver_path_solves_the_identical_qp(d: MPCProblemData, cls_name: str,
                                                      fraction: float, xs) -> None:
    """The ``QPBackend`` ``cls_name`` (or cvxpy+CLARABEL) with inputs bounded at ``fraction``: from
    each x in xs the fast path's first input (1e-5 rel, also through ``BenchPath``), its objective
    (1e-6) and a plan consistent with x and the model."""
    from workbench.control import solvers
    from workbench.control.mpc import NominalMPC

    bounds = {"x_min": d.x_min, "x_max": d.x_max, "u_min": fraction * d.u_min, "u_max": fraction * d.u_max}
    fast = FastMPC(MPCProblemData(**{**d.__dict__, **bounds}))
    backend = (NominalMPC(d, "CLARABEL") if cls_name.startswith("cvxpy")
               else getattr(solvers, cls_name)(d))
    backend.set_bounds(**bounds)
    path = solvers.BenchPath(backend)
    for x in xs:
        ref = fast.solve(x)
        u, ok = path.solve(x)
        assert ok and ref.ok
        assert rel_err(u, ref.u) < 1e-5
        res = backend.solve(x)  # the whole MPCResult: the same optimum, a consistent plan
        assert res.ok and res.objective == pytest.approx(ref.objective, rel=1e-6)
        np.testing.assert_allclose(res.x_pred[0], x, atol=1e-7 * np.abs(x).max())
        np.testing.assert_allclose(res.x_pred[1:], res.x_pred[:-1] @ d.A.T + res.u_pred @ d.B.T,
                                   atol=1e-6 * np.abs(res.x_pred).max())


def assert_closed_form_objectives_equal_the_evaluated_cost(d: MPCProblemData, x0: np.ndarray,
                                                           fraction: float) -> None:
    """40 steps with inputs bounded at ``fraction``: every objective (value function or
    ½μᵀ(H⁻¹)_AA μ) equals the cost evaluated on the returned plan, both paths taken."""
    fast = FastMPC(d)
    fast.set_bounds(u_min=fraction * d.u_min, u_max=fraction * d.u_max)
    x = np.array(x0, float)
    paths = set()
    for _ in range(40):
        res = fast.solve(x)
        dx = res.x_pred - d.x_ref
        cost = (np.einsum("ij,jk,ik->", dx[:-1], d.Q, dx[:-1])
                + np.einsum("ij,jk,ik->", res.u_pred, d.R, res.u_pred) + dx[-1] @ d.P @ dx[-1])
        assert res.objective == pytest.approx(cost, rel=1e-10)
        paths.add(res.info["path"].split("-")[0])
        x = d.A @ x + d.B @ res.u
    assert {"unconstrained", "active"} <= paths
