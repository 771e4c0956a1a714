"""Nominal MPC and Tube-MPC: QP size, LQR equivalence, solver agreement, tube error dynamics."""

import cvxpy as cp
import numpy as np
import pytest

from workbench.control.mpc import NominalMPC, TubeController, ancillary_gain, lqr_terminal_set
from workbench.paper.controllers import build_controller, problem_data, relinearizer
from workbench.paper.scenario import Scenario
from workbench.paper.design import design


@pytest.fixture(scope="module")
def paper():
    s = Scenario()
    return s, design(s), problem_data(s)


class _Ball:
    """{e : ‖e‖₂ ≤ r}: a minimal set with the sets protocol (constraints, contains)."""

    def __init__(self, r):
        self.r = r

    def constraints(self, z):
        return [cp.norm(z, 2) <= self.r]

    def contains(self, e):
        return np.linalg.norm(e) <= self.r * (1 + 1e-9)


def test_paper_qp_has_822_decision_variables(paper):
    s, _, data = paper
    mpc = NominalMPC(data)
    assert mpc.backend.n_variables == mpc.n_variables == 822 == data.n_variables == 45 * 6 + 46 * 12 == s.decision_variables


@pytest.mark.parametrize("scale", [1.0, 0.3, -0.7])
def test_unconstrained_first_input_is_the_lqr_law(paper, scale):
    s, d, data = paper
    x_ref = np.zeros(12)
    x_ref[:3] = [10.0, 0.0, 0.0]  # the paper's "x at 10 m" reading: an equilibrium of A
    mpc = NominalMPC(data)
    mpc.backend.x_ref.value = x_ref  # a Parameter of the cvxpy backend
    x = scale * np.array(s.x0)
    res = mpc.solve(x)
    assert res.ok and res.info["max_violation"] < 1e-9
    u_lqr = -d.K @ (x - x_ref)
    assert np.all(u_lqr < data.u_max) and np.all(u_lqr > data.u_min)  # really unconstrained
    np.testing.assert_allclose(res.u, u_lqr, rtol=1e-5, atol=1e-6)
    # the whole plan is the LQR closed loop x_{i+1} = A_cl x_i around x_ref
    np.testing.assert_allclose(res.x_pred[1] - x_ref, d.A_cl @ (x - x_ref), atol=1e-5)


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


def test_fast_path_matches_reference(paper):
    pytest.importorskip("workbench.control.fastmpc")
    s, _, data = paper
    x = np.array(s.x0)
    fast, ref = NominalMPC(data, solver="fast").solve(x), NominalMPC(data).solve(x)
    assert fast.ok
    np.testing.assert_allclose(fast.u, ref.u, rtol=1e-5, atol=1e-7)


def test_infeasible_problem_is_reported_not_raised(paper):
    s, _, data = paper
    from dataclasses import replace

    boxed = replace(data, x_min=np.r_[-np.ones(3), data.x_min[3:]], x_max=np.r_[np.ones(3), data.x_max[3:]])
    res = NominalMPC(boxed).solve(np.array(s.x0))  # |p| <= 1 m one step after p = -50 m
    assert not res.ok and "infeasible" in res.status
    assert np.all(np.isnan(res.u))
    with pytest.raises(ValueError, match="u_min\\[0\\]"):
        NominalMPC(data).set_bounds(u_min=np.full(6, 30.0))


def test_terminal_set_is_the_largest_admissible_level_set(paper):
    _, d, data = paper
    Xf = lqr_terminal_set(data, d.K)
    Pinv = np.linalg.inv(data.P)
    b = np.minimum(data.u_max, -data.u_min)
    peaks = []
    for i in range(6):  # maximiser of k_i x on {xᵀPx ≤ γ} is √γ P⁻¹k_i / √(k_iᵀP⁻¹k_i)
        k = d.K[i]
        x_star = np.sqrt(Xf.level) * Pinv @ k / np.sqrt(k @ Pinv @ k)
        assert x_star @ data.P @ x_star == pytest.approx(Xf.level)
        peaks.append(abs(k @ x_star) / b[i])
    assert max(peaks) == pytest.approx(1.0)  # one channel exactly saturates, none exceeds
    # invariance of the level set under A_cl (Lyapunov decrease of the DARE P)
    M = d.A_cl.T @ data.P @ d.A_cl - data.P
    assert np.linalg.eigvalsh(0.5 * (M + M.T)).max() < 0


def test_tube_error_dynamics_are_exactly_A_minus_BK(paper):
    """Closed loop of the rigid tube on the *linear* model: e⁺ = (A − BK) e + w, exactly."""
    s, d, _ = paper
    rng = np.random.default_rng(3)
    K = ancillary_gain(d, q_scale=4.0)  # a gain other than the MPC's own, so nothing cancels
    ctrl = build_controller(s.replace(N=10), kind="tube", K=K)
    A, B = np.array(d.A), np.array(d.B)
    x = np.array(s.x0)
    for _ in range(6):
        out = ctrl.command(x)
        assert out.status == "optimal"
        e = x - out.x_nom
        np.testing.assert_allclose(out.u, out.u_nom - K @ e, atol=1e-12)
        w = rng.uniform(-0.05, 0.05, 12)
        x = A @ x + B @ out.u + w
        e_next = x - ctrl.x_nom
        np.testing.assert_allclose(e_next, (A - B @ K) @ e + w, atol=1e-8)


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


def test_msr_tube_keeps_initial_error_in_E_and_is_lqr_when_unconstrained(paper):
    s, d, _ = paper
    E = _Ball(0.5)
    ctrl = build_controller(s, kind="tube", variant="msr", tube_set=E)
    x = np.array(s.x0)
    out = ctrl.command(x)
    assert out.status == "optimal"
    assert E.contains(x - out.x_nom) and np.linalg.norm(x - out.x_nom) > 0.1  # x_nom,0 moved
    np.testing.assert_allclose(out.u, -d.K @ x, rtol=1e-4, atol=1e-5)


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


def test_fast_path_on_a_relinearised_model_is_the_cvxpy_optimum(paper):
    """``set_model`` on the fast path (``FastMPC.with_model``, affine term c included) gives the
    optimum of the same parametric QP under cvxpy + Clarabel, with and without active bounds,
    and keeps the tightened bounds it had before the model changed."""
    from workbench.paper.crosscheck import REFERENCE_OPTIONS

    s, _, data = paper
    x = np.array(s.x0)
    A1, B1, c1 = relinearizer(s)(x, np.zeros(6))
    assert np.abs(c1).max() > 1e-6  # a genuinely affine model
    for scale in (1.0, 0.02):  # 0.02: the input bounds are active on the first stages
        bounds = dict(u_min=scale * data.u_min, u_max=scale * data.u_max)
        ref = NominalMPC(data, solver="CLARABEL", solver_options=REFERENCE_OPTIONS,
                         parametric_model=True)
        fast = NominalMPC(data, solver="fast", parametric_model=True)
        for m in (ref, fast):
            m.set_bounds(**bounds)
            m.set_model(A1, B1, c1)
        r, f = ref.solve(x), fast.solve(x)
        assert r.ok and f.ok, (r.status, f.status)
        assert (f.status == "unconstrained-optimal") == (scale == 1.0)
        np.testing.assert_allclose(f.u_pred, r.u_pred, atol=1e-6 * max(1.0, np.abs(r.u_pred).max()))
        np.testing.assert_allclose(f.x_pred[1], A1 @ x + B1 @ f.u + c1, atol=1e-9)
        assert np.all(f.u_pred <= bounds["u_max"] + 1e-12) and np.all(f.u_pred >= bounds["u_min"] - 1e-12)
    with pytest.raises(ValueError, match="parametric_model"):
        NominalMPC(data, solver="fast").set_model(A1, B1, c1)


def test_bad_input_is_a_clear_error(paper):
    _, _, data = paper
    with pytest.raises(ValueError, match="solver"):
        NominalMPC(data, solver="GUROBI")
    with pytest.raises(ValueError, match="msr"):
        build_controller(Scenario(), kind="tube", variant="msr")
    with pytest.raises(ValueError, match="does not stabilise"):
        build_controller(Scenario(), kind="tube", K=np.zeros((6, 12)))  # rho(A) = 1
    with pytest.raises(ValueError, match="variant"):
        TubeController(None, np.zeros((6, 12)), np.zeros(6), np.zeros(6), np.zeros(12), None, 0,
                       variant="loose")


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
    mpc = NominalMPC(data, parametric_model=True)
    x = np.array(s.x0)
    mpc.solve(x)
    program = getattr(getattr(mpc.backend.problem, "_cache", None), "param_prog", None)
    if program is None:
        pytest.skip("this cvxpy version does not expose its compiled-program cache")
    mpc.set_model(*relinearizer(s)(x, np.zeros(6)))
    mpc.set_bounds(u_min=0.5 * data.u_min, u_max=0.5 * data.u_max)
    assert mpc.solve(0.5 * x).ok
    assert mpc.backend.problem._cache.param_prog is program


@pytest.mark.slow
def test_terminal_set_constraint_binds_when_it_must(paper):
    s, d, data = paper
    from workbench.sets import Box

    Xf = lqr_terminal_set(data, d.K)
    near = 0.1 * np.array(s.x0)  # the free plan from here ends inside X_f: X_f changes nothing
    free = NominalMPC(data).solve(near)
    assert free.x_pred[-1] @ data.P @ free.x_pred[-1] <= Xf.level
    np.testing.assert_allclose(NominalMPC(data, terminal_set=Xf).solve(near).u, free.u,
                               rtol=1e-5, atol=1e-6)
    far = np.array(s.x0)  # from x0 the free plan ends ~20 m out, far outside X_f: it binds
    free, bound = NominalMPC(data).solve(far), NominalMPC(data, terminal_set=Xf).solve(far)
    assert free.x_pred[-1] @ data.P @ free.x_pred[-1] > Xf.level
    assert bound.ok and bound.x_pred[-1] @ data.P @ bound.x_pred[-1] <= Xf.level * (1 + 1e-6)
    assert bound.objective > free.objective
    tiny = Box.symmetric(np.full(12, 1e-3))  # any sets-protocol X_f works too
    forced = NominalMPC(data, terminal_set=tiny).solve(near)
    assert forced.ok and np.abs(forced.x_pred[-1]).max() <= 1e-3 * (1 + 1e-6)
