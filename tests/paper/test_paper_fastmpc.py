"""The fast online MPC path on the paper's 12-state QP (822 variables, N = 45) against a cvxpy +
Clarabel build of the same QP at tight tolerances (moved from test_fastmpc, whose tests run on
random small systems and on three double-integrator axes)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.control.qp import MPCProblemData
from workbench.paper.design import design
from workbench.paper.scenario import Scenario

from fastmpc_checks import (assert_active_stagewise_state_bound_agrees,
    assert_closed_form_objectives_equal_the_evaluated_cost, assert_direct_solver_path_solves_the_identical_qp,
    assert_loose_bounds_return_to_the_unconstrained_path, assert_lqr_run_agrees,
    assert_tight_input_bound_agrees_and_is_kkt_optimal)
from qp_reference import CvxpyReference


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
    assert_lqr_run_agrees(d, ref, np.array(Scenario().x0))


def test_paper_qp_with_tight_input_bound_agrees_and_is_kkt_optimal(paper):
    """Inputs bounded at 2 % of the actuator limits: saturated QP, solved by the fallback."""
    d, ref = paper
    assert_tight_input_bound_agrees_and_is_kkt_optimal(d, ref, np.array(Scenario().x0), 0.02)


def test_active_stagewise_state_bound_agrees_with_reference():
    """A stage-wise (tightened) state bound that binds: v_x capped at half its free peak."""
    assert_active_stagewise_state_bound_agrees(paper_data(N=12), np.array(Scenario().x0), 3)


def test_set_bounds_back_to_loose_returns_to_unconstrained_path(paper):
    d, _ = paper
    assert_loose_bounds_return_to_the_unconstrained_path(d, np.array(Scenario().x0))


@pytest.mark.slow
@pytest.mark.parametrize("cls_name", ["DirectOSQP", "DirectClarabel", "DirectDAQP", "cvxpy+CLARABEL"])
def test_benchmark_direct_solver_paths_solve_the_identical_qp(cls_name):
    """Every ``QPBackend`` the benchmark times encodes the same QP: the same first input as the
    fast path, also through bench's (u_0, ok) view of it."""
    x0 = np.array(Scenario().x0)
    assert_direct_solver_path_solves_the_identical_qp(paper_data(N=10), cls_name, 0.05, (x0, 0.3 * x0))


def test_closed_form_objectives_equal_the_evaluated_cost(paper):
    """The value-function (unconstrained) and ½μᵀ(H⁻¹)_AA μ (guess) objectives equal the cost
    evaluated on the returned trajectory."""
    d, _ = paper
    assert_closed_form_objectives_equal_the_evaluated_cost(d, np.array(Scenario().x0), 0.1)
