"""The paper's controllers (``paper.controllers``: ``build_controller``, ``problem_data``,
``relinearizer``) on the 12-state spacecraft: the 822-variable QP, solver agreement, the tube
against the nominal MPC, the re-linearised model, the terminal set (moved from test_mpc, whose
tests run on three double-integrator axes)."""

import numpy as np
import pytest

from workbench.control.mpc import NominalMPC, ancillary_gain, lqr_terminal_set
from workbench.paper.controllers import build_controller, problem_data, relinearizer
from workbench.paper.scenario import Scenario
from workbench.paper.design import design

from mpc_checks import assert_parameter_updates_never_recompile, assert_terminal_set_binds_when_it_must


@pytest.fixture(scope="module")
def paper():
    s = Scenario()
    return s, design(s), problem_data(s)


def test_paper_qp_has_822_decision_variables(paper):
    s, _, data = paper
    mpc = NominalMPC(data)
    assert mpc.backend.n_variables == mpc.n_variables == 822 == data.n_variables == 45 * 6 + 46 * 12 == s.decision_variables


@pytest.mark.slow
def test_solvers_agree_on_a_constrained_instance(paper):
    s, _, data = paper
    from dataclasses import replace

    tight = replace(data, u_min=-np.array([2.0] * 3 + [0.05] * 3), u_max=np.array([2.0] * 3 + [0.05] * 3))
    x = np.array(s.x0)
    ref = NominalMPC(tight).solve(x)
    assert ref.ok and np.isclose(np.abs(ref.u[:3]).max(), 2.0, atol=1e-6)  # a bound is active
    for solver in ("OSQP", "SCS"):
        other = NominalMPC(tight, solver=solver).solve(x)
        assert other.ok, other.status
        np.testing.assert_allclose(other.u, ref.u, atol=1e-3 * np.abs(ref.u).max())
        assert abs(other.objective - ref.objective) <= 1e-4 * abs(ref.objective)


@pytest.mark.slow
def test_tube_equals_nominal_without_active_constraints_and_lqr_gain(paper):
    s, d, _ = paper
    nom, tube = build_controller(s, kind="nominal"), build_controller(s, kind="tube")
    x = np.array(s.x0)
    tube.command(x)
    x2 = x + 0.3 * np.random.default_rng(0).standard_normal(12) * np.r_[np.ones(6), 0.01 * np.ones(6)]
    # e = x − x_nom ≠ 0, but u_nom − K e = −K x_nom − K e = −K x = nominal MPC
    u_t, u_n = tube.command(x2).u, nom.command(x2).u
    np.testing.assert_allclose(u_t, u_n, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(u_n, -d.K @ x2, rtol=1e-5, atol=1e-6)
    other = build_controller(s, kind="tube", K=ancillary_gain(d, r_scale=0.1))
    other.command(x)
    assert np.abs(other.command(x2).u - u_n).max() > 1e-3  # another gain does differ


@pytest.mark.slow
def test_relinearised_model_is_a_parameter_update(paper):
    s, d, data = paper
    mpc = NominalMPC(data, parametric_model=True)
    x = np.array(s.x0)
    base = mpc.solve(x)
    A, B, c = relinearizer(s)(np.zeros(12), np.zeros(6))  # at the target: the nominal model
    np.testing.assert_allclose(A, d.A, atol=1e-9)
    np.testing.assert_allclose(c, 0.0, atol=1e-12)
    A1, B1, c1 = relinearizer(s)(x, np.zeros(6))  # at x0 the attitude tilts the thrust axes
    assert np.abs(B1 - d.B).max() > 1e-5
    mpc.set_model(A1, B1, c1)
    moved = mpc.solve(x)
    assert moved.ok and np.abs(moved.u - base.u).max() > 1e-3
    # the affine model is exact at its linearisation point
    np.testing.assert_allclose(moved.x_pred[1], A1 @ x + B1 @ moved.u + c1, atol=1e-6)
    with pytest.raises(ValueError, match="parametric_model"):
        NominalMPC(data).set_model(A1, B1, c1)


@pytest.mark.slow
def test_msr_tube_with_a_sets_ellipsoid_in_closed_loop():
    """The sets package's Ellipsoid plugs into the MSR QP; unconstrained it is still u = −Kx."""
    from workbench.sets import Ellipsoid

    s = Scenario(N=15)
    d = design(s)
    E = Ellipsoid(Q=np.diag([0.5] * 6 + [1e-3] * 6))
    ctrl = build_controller(s, kind="tube", variant="msr", tube_set=E)
    x = np.array(s.x0)
    for _ in range(3):
        out = ctrl.command(x)
        assert out.status == "optimal" and E.contains(x - out.x_nom, tol=1e-7)
        np.testing.assert_allclose(out.u, -d.K @ x, rtol=1e-4, atol=1e-5)
        x = d.A @ x + d.B @ out.u


@pytest.mark.slow
def test_parameter_updates_never_recompile(paper):
    """Model, bounds and x_init are Parameters: cvxpy keeps its one compiled program."""
    s, _, data = paper
    x = np.array(s.x0)
    assert_parameter_updates_never_recompile(data, x, relinearizer(s)(x, np.zeros(6)))


@pytest.mark.slow
def test_terminal_set_constraint_binds_when_it_must(paper):
    s, d, data = paper
    # near: the free plan from 0.1 x0 ends inside X_f; far: from x0 it ends ~20 m out, outside X_f
    assert_terminal_set_binds_when_it_must(data, lqr_terminal_set(data, d.K), near=0.1 * np.array(s.x0),
                                           far=np.array(s.x0))


def test_build_controller_rejects_bad_options():
    """(Moved from test_mpc.py::test_bad_input_is_a_clear_error: its build_controller half.)"""
    with pytest.raises(ValueError, match="msr"):
        build_controller(Scenario(), kind="tube", variant="msr")
    with pytest.raises(ValueError, match="does not stabilise"):
        build_controller(Scenario(), kind="tube", K=np.zeros((6, 12)))  # rho(A) = 1
