"""The fast online MPC path on the paper's 12-state QP (822 variables, N = 45) against a cvxpy +
Clarabel build of the same QP at tight tolerances (moved from test_fastmpc, whose tests run on
random small systems and on three double-integrator axes)."""

from __future__ import annotations


import numpy as np
import pytest

from workbench.control.fastmpc import FastMPC
from workbench.control.qp import MPCProblemData
from workbench.paper.design import design
from workbench.paper.scenario import Scenario

from qp_reference import CvxpyReference, assert_input_bounded_kkt, rel_err

def paper_data(**overrides) -> MPCProblemData:
    s = Scenario(**overrides)
    d = design(s)
    return MPCProblemData(A=np.array(d.A), B=np.array(d.B), Q=np.array(d.Q), R=np.array(d.R),
                          P=np.array(d.P), N=s.N, x_min=np.array(s.x_min),
                          x_max=np.array(s.x_max), u_min=np.array(s.u_min),
                          u_max=np.array(s.u_max), x_ref=np.array(s.x_ref))


@pytest.fixture(scope="module")
def paper():
    d = paper_data()
    return d, CvxpyReference(d)


@pytest.mark.slow
def test_paper_qp_agrees_with_cvxpy_clarabel_along_the_lqr_run(paper):
    """Paper's scenario (bounds inactive): first input equal to the reference to 1e-5 rel."""
    d, ref = paper
    fast = FastMPC(d)
    x = np.array(Scenario().x0)
    for _ in range(4):
        res = fast.solve(x)
        u_ref, _, obj = ref.solve(x)
        assert res.status == "unconstrained-optimal"
        assert rel_err(res.u, u_ref[0]) < 1e-5
        assert res.objective == pytest.approx(obj, rel=1e-7)
        x = d.A @ x + d.B @ res.u
    assert fast.stats["unconstrained"] == 4 and fast.stats["qp"] == 0


def test_paper_qp_with_tight_input_bound_agrees_and_is_kkt_optimal(paper):
    """Inputs bounded at 2 % of the actuator limits: saturated QP, solved by the fallback."""
    d, ref = paper
    u_lo, u_hi = 0.02 * d.u_min, 0.02 * d.u_max
    fast = FastMPC(d)
    fast.set_bounds(u_min=u_lo, u_max=u_hi)
    ref.set_bounds(d.x_min, d.x_max, u_lo, u_hi)
    try:
        x = np.array(Scenario().x0)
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


def test_active_stagewise_state_bound_agrees_with_reference():
    """A stage-wise (tightened) state bound that binds: v_x capped at half its free peak."""
    d = paper_data(N=12)
    x = np.array(Scenario().x0)
    fast = FastMPC(d)
    vx_peak = fast.solve(x).x_pred[:, 3].max()
    x_hi = np.tile(np.array(d.x_max), (d.N, 1))
    x_hi[1:, 3] = 0.5 * vx_peak  # from stage 2 on
    fast.set_bounds(x_max=x_hi)
    ref = CvxpyReference(d)
    ref.set_bounds(d.x_min, x_hi, d.u_min, d.u_max)
    res = fast.solve(x)
    u_ref, _, obj = ref.solve(x)
    assert res.ok and res.info["path"] == "qp"  # state rows needed
    assert rel_err(res.u, u_ref[0]) < 1e-5
    assert res.objective == pytest.approx(obj, rel=1e-9)
    assert np.max(res.x_pred[2:, 3]) == pytest.approx(0.5 * vx_peak, rel=1e-9)  # active
    assert np.all(res.x_pred[1:, 3] <= x_hi[:, 3] + 1e-9)


def test_set_bounds_back_to_loose_returns_to_unconstrained_path(paper):
    d, _ = paper
    fast = FastMPC(d)
    x = np.array(Scenario().x0)
    u_free = fast.solve(x).u
    fast.set_bounds(u_min=0.02 * d.u_min, u_max=0.02 * d.u_max)
    assert fast.solve(x).info["path"] != "unconstrained"
    fast.set_bounds(u_min=d.u_min, u_max=d.u_max)
    res = fast.solve(x)
    assert res.info["path"] == "unconstrained"
    np.testing.assert_array_equal(res.u, u_free)


@pytest.mark.slow
@pytest.mark.parametrize("cls_name", ["DirectOSQP", "DirectClarabel", "DirectDAQP", "cvxpy+CLARABEL"])
def test_benchmark_direct_solver_paths_solve_the_identical_qp(cls_name):
    """Every ``QPBackend`` the benchmark times encodes the same QP: the same first input as the
    fast path, also through bench's (u_0, ok) view of it."""
    from workbench.control import solvers
    from workbench.control.mpc import NominalMPC

    d = paper_data(N=10)
    bounds = {"x_min": d.x_min, "x_max": d.x_max, "u_min": 0.05 * d.u_min, "u_max": 0.05 * d.u_max}
    fast = FastMPC(MPCProblemData(**{**d.__dict__, **bounds}))
    backend = (NominalMPC(d, "CLARABEL") if cls_name.startswith("cvxpy")
               else getattr(solvers, cls_name)(d))
    backend.set_bounds(**bounds)
    path = solvers.BenchPath(backend)
    for x in (np.array(Scenario().x0), 0.3 * np.array(Scenario().x0)):
        ref = fast.solve(x)
        u, ok = path.solve(x)
        assert ok and ref.ok
        assert rel_err(u, ref.u) < 1e-5
        res = backend.solve(x)  # the whole MPCResult: the same optimum, a consistent plan
        assert res.ok and res.objective == pytest.approx(ref.objective, rel=1e-6)
        np.testing.assert_allclose(res.x_pred[0], x, atol=1e-7 * np.abs(x).max())
        np.testing.assert_allclose(res.x_pred[1:], res.x_pred[:-1] @ d.A.T + res.u_pred @ d.B.T,
                                   atol=1e-6 * np.abs(res.x_pred).max())


def test_closed_form_objectives_equal_the_evaluated_cost(paper):
    """The value-function (unconstrained) and ½μᵀ(H⁻¹)_AA μ (guess) objectives equal the cost
    evaluated on the returned trajectory."""
    d, _ = paper
    fast = FastMPC(d)
    fast.set_bounds(u_min=0.1 * d.u_min, u_max=0.1 * d.u_max)
    x = np.array(Scenario().x0)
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
