"""Nominal MPC and Tube-MPC (``control.mpc``) on three identical double-integrator axes: QP size,
LQR equivalence, solver agreement, tube error dynamics, terminal sets, parametric models (the
paper's 12-state QP and controllers: tests/paper/test_paper_mpc.py)."""

from types import SimpleNamespace

import cvxpy as cp
import numpy as np
import pytest

from workbench.control.mpc import (NominalController, NominalMPC, TubeController, ancillary_gain,
                                   lqr_terminal_set)

from mpc_checks import assert_parameter_updates_never_recompile, assert_terminal_set_binds_when_it_must
from systems import lqr_gain, mpc_data, triple_integrator_axes

#: Clarabel at tight tolerances (as ``paper.crosscheck.REFERENCE_OPTIONS``): the reference optimum.
TIGHT = dict(tol_gap_abs=1e-14, tol_gap_rel=1e-14, tol_feas=1e-14, tol_ktratio=1e-12, max_iter=400)
#: From X0 every plan is unconstrained (|u| ≤ 10, |v| ≤ 10 inactive; the positions move both ways).
X0 = np.array([-50.0, 0.0, 30.0, 0.0, -20.0, 0.0])


def _data(N: int = 10, R: float = 100.0):
    A, B = triple_integrator_axes()
    return mpc_data(A, B, N, np.tile([100.0, 10.0], 3), 10.0, R=R * np.eye(3))


def _design(data) -> SimpleNamespace:
    """What ``ancillary_gain`` and the tests read of a design: A, B, Q, R, the LQR K, A − BK."""
    K = lqr_gain(data)
    return SimpleNamespace(A=data.A, B=data.B, Q=data.Q, R=data.R, K=K, A_cl=data.A - data.B @ K)


@pytest.fixture(scope="module")
def axes():
    data = _data()
    return _design(data), data


def _controller(data, design, kind="nominal", *, K=None, variant="rigid", tube_set=None, solver="CLARABEL"):
    """The controllers of ``control.mpc`` around a NominalMPC of ``data`` (fallback clipped to its box)."""
    qp = NominalMPC(data, solver=solver, initial_set=tube_set if variant == "msr" else None)
    args = (qp, design.K if K is None else K, data.u_min, data.u_max, data.x_ref, None, 0)
    return NominalController(*args) if kind == "nominal" else TubeController(*args, variant=variant)


class _Ball:
    """{e : ‖e‖₂ ≤ r}: a minimal set with the sets protocol (constraints, contains)."""

    def __init__(self, r):
        self.r = r

    def constraints(self, z):
        return [cp.norm(z, 2) <= self.r]

    def contains(self, e):
        return np.linalg.norm(e) <= self.r * (1 + 1e-9)


def _affine_model(data, seed: int = 0):
    """A nearby affine model x⁺ = A₁x + B₁u + c₁ (A, B moved by ~1e-2, c₁ ≠ 0)."""
    rng = np.random.default_rng(seed)
    A1 = data.A + 1e-2 * rng.standard_normal(data.A.shape)
    B1 = data.B * (1 + 1e-2 * rng.standard_normal(data.B.shape))
    return A1, B1, 0.05 * rng.standard_normal(data.nx)


def test_qp_size_counts_the_initial_state(axes):
    _, data = axes
    mpc = NominalMPC(data)
    assert mpc.backend.n_variables == mpc.n_variables == data.n_variables == 10 * 3 + 11 * 6


@pytest.mark.parametrize("scale", [1.0, 0.3, -0.7])
def test_unconstrained_first_input_is_the_lqr_law(axes, scale):
    d, data = axes
    x_ref = np.zeros(6)
    x_ref[0] = 10.0  # a position at rest: an equilibrium of A
    mpc = NominalMPC(data)
    mpc.backend.x_ref.value = x_ref  # a Parameter of the cvxpy backend
    x = scale * X0
    res = mpc.solve(x)
    assert res.ok and res.info["max_violation"] < 1e-9
    u_lqr = -d.K @ (x - x_ref)
    assert np.all(u_lqr < data.u_max) and np.all(u_lqr > data.u_min)  # really unconstrained
    np.testing.assert_allclose(res.u, u_lqr, rtol=1e-5, atol=1e-6)
    # the whole plan is the LQR closed loop x_{i+1} = A_cl x_i around x_ref
    np.testing.assert_allclose(res.x_pred[1] - x_ref, d.A_cl @ (x - x_ref), atol=1e-5)


def test_solvers_agree_on_a_constrained_instance_of_three_axes(axes):
    """OSQP and SCS against Clarabel with an active input bound (the 12-state QP's:
    tests/paper/test_paper_mpc.py)."""
    from dataclasses import replace

    _, data = axes
    tight = replace(data, u_min=np.full(3, -0.5), u_max=np.full(3, 0.5))
    ref = NominalMPC(tight).solve(X0)
    assert ref.ok and np.isclose(np.abs(ref.u).max(), 0.5, atol=1e-6)  # a bound is active
    for solver in ("OSQP", "SCS"):
        other = NominalMPC(tight, solver=solver).solve(X0)
        assert other.ok, other.status
        np.testing.assert_allclose(other.u, ref.u, atol=1e-3 * np.abs(ref.u).max())
        assert abs(other.objective - ref.objective) <= 1e-4 * abs(ref.objective)


def test_fast_path_matches_reference(axes):
    _, data = axes
    fast, ref = NominalMPC(data, solver="fast").solve(X0), NominalMPC(data).solve(X0)
    assert fast.ok
    np.testing.assert_allclose(fast.u, ref.u, rtol=1e-5, atol=1e-6)


def test_infeasible_problem_is_reported_not_raised(axes):
    from dataclasses import replace

    _, data = axes
    pos = np.tile([1.0, 10.0], 3)
    res = NominalMPC(replace(data, x_min=-pos, x_max=pos)).solve(X0)  # |p| <= 1 one step after p = -50
    assert not res.ok and "infeasible" in res.status
    assert np.all(np.isnan(res.u))
    with pytest.raises(ValueError, match="u_min\\[0\\]"):
        NominalMPC(data).set_bounds(u_min=np.full(3, 30.0))


def test_terminal_set_is_the_largest_admissible_level_set(axes):
    d, data = axes
    Xf = lqr_terminal_set(data, d.K)
    Pinv = np.linalg.inv(data.P)
    b = np.minimum(data.u_max, -data.u_min)
    peaks = []
    for i in range(3):  # maximiser of k_i x on {xᵀPx ≤ γ} is √γ P⁻¹k_i / √(k_iᵀP⁻¹k_i)
        k = d.K[i]
        x_star = np.sqrt(Xf.level) * Pinv @ k / np.sqrt(k @ Pinv @ k)
        assert x_star @ data.P @ x_star == pytest.approx(Xf.level)
        peaks.append(abs(k @ x_star) / b[i])
    assert max(peaks) == pytest.approx(1.0)  # one channel exactly saturates, none exceeds
    # invariance of the level set under A_cl (Lyapunov decrease of the DARE P)
    M = d.A_cl.T @ data.P @ d.A_cl - data.P
    assert np.linalg.eigvalsh(0.5 * (M + M.T)).max() < 0


def test_tube_error_dynamics_are_exactly_A_minus_BK(axes):
    """Closed loop of the rigid tube on the linear model: e⁺ = (A − BK) e + w, exactly."""
    d, data = axes
    rng = np.random.default_rng(3)
    K = ancillary_gain(d, q_scale=4.0)  # a gain other than the MPC's own, so nothing cancels
    ctrl = _controller(data, d, "tube", K=K)
    A, B = data.A, data.B
    x = X0.copy()
    for _ in range(6):
        out = ctrl.command(x)
        assert out.status == "optimal"
        e = x - out.x_nom
        np.testing.assert_allclose(out.u, out.u_nom - K @ e, atol=1e-12)
        w = rng.uniform(-0.05, 0.05, 6)
        x = A @ x + B @ out.u + w
        e_next = x - ctrl.x_nom
        np.testing.assert_allclose(e_next, (A - B @ K) @ e + w, atol=1e-8)


def test_tube_equals_nominal_without_active_constraints_and_lqr_gain_on_three_axes(axes):
    """u_nom − K e = −K x_nom − K e = −K x: the tube is the nominal MPC when nothing binds."""
    d, data = axes
    nom, tube = _controller(data, d, "nominal"), _controller(data, d, "tube")
    x = X0.copy()
    tube.command(x)
    x2 = x + 0.3 * np.random.default_rng(0).standard_normal(6)
    u_t, u_n = tube.command(x2).u, nom.command(x2).u
    np.testing.assert_allclose(u_t, u_n, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(u_n, -d.K @ x2, rtol=1e-5, atol=1e-6)
    other = _controller(data, d, "tube", K=ancillary_gain(d, r_scale=0.1))
    other.command(x)
    assert np.abs(other.command(x2).u - u_n).max() > 1e-3  # another gain does differ


def test_msr_tube_keeps_initial_error_in_E_and_is_lqr_when_unconstrained(axes):
    d, data = axes
    E = _Ball(0.5)
    ctrl = _controller(data, d, "tube", variant="msr", tube_set=E)
    out = ctrl.command(X0)
    assert out.status == "optimal"
    assert E.contains(X0 - out.x_nom) and np.linalg.norm(X0 - out.x_nom) > 0.1  # x_nom,0 moved
    np.testing.assert_allclose(out.u, -d.K @ X0, rtol=1e-4, atol=1e-5)


def test_an_affine_model_is_a_parameter_update(axes):
    """``set_model`` with c ≠ 0 moves the plan, and the plan follows the affine model exactly."""
    _, data = axes
    mpc = NominalMPC(data, parametric_model=True)
    base = mpc.solve(X0)
    A1, B1, c1 = _affine_model(data)
    mpc.set_model(A1, B1, c1)
    moved = mpc.solve(X0)
    assert moved.ok and np.abs(moved.u - base.u).max() > 1e-3
    np.testing.assert_allclose(moved.x_pred[1], A1 @ X0 + B1 @ moved.u + c1, atol=1e-6)
    with pytest.raises(ValueError, match="parametric_model"):
        NominalMPC(data).set_model(A1, B1, c1)


def test_fast_path_on_a_relinearised_model_is_the_cvxpy_optimum(axes):
    """``set_model`` on the fast path (``FastMPC.with_model``, affine term c included) gives the
    optimum of the same parametric QP under cvxpy + Clarabel, with and without active bounds,
    and keeps the tightened bounds it had before the model changed."""
    _, data = axes
    A1, B1, c1 = _affine_model(data)
    for scale in (1.0, 0.02):  # 0.02: the input bounds are active on the first stages
        bounds = dict(u_min=scale * data.u_min, u_max=scale * data.u_max)
        ref = NominalMPC(data, solver="CLARABEL", solver_options=TIGHT, parametric_model=True)
        fast = NominalMPC(data, solver="fast", parametric_model=True)
        for m in (ref, fast):
            m.set_bounds(**bounds)
            m.set_model(A1, B1, c1)
        r, f = ref.solve(X0), fast.solve(X0)
        assert r.ok and f.ok, (r.status, f.status)
        assert (f.status == "unconstrained-optimal") == (scale == 1.0)
        np.testing.assert_allclose(f.u_pred, r.u_pred, atol=1e-6 * max(1.0, np.abs(r.u_pred).max()))
        np.testing.assert_allclose(f.x_pred[1], A1 @ X0 + B1 @ f.u + c1, atol=1e-9)
        assert np.all(f.u_pred <= bounds["u_max"] + 1e-12) and np.all(f.u_pred >= bounds["u_min"] - 1e-12)
    with pytest.raises(ValueError, match="parametric_model"):
        NominalMPC(data, solver="fast").set_model(A1, B1, c1)


def test_bad_input_is_a_clear_error(axes):
    _, data = axes
    with pytest.raises(ValueError, match="solver"):
        NominalMPC(data, solver="GUROBI")
    with pytest.raises(ValueError, match="variant"):
        TubeController(None, np.zeros((3, 6)), np.zeros(3), np.zeros(3), np.zeros(6), None, 0,
                       variant="loose")


def test_msr_tube_with_a_sets_ellipsoid_in_closed_loop_on_three_axes(axes):
    """The sets package's Ellipsoid plugs into the MSR QP; unconstrained it is still u = −Kx."""
    from workbench.sets import Ellipsoid

    d, data = axes
    E = Ellipsoid(Q=np.diag(np.tile([0.5, 1e-3], 3)))
    ctrl = _controller(data, d, "tube", variant="msr", tube_set=E)
    x = X0.copy()
    for _ in range(3):
        out = ctrl.command(x)
        assert out.status == "optimal" and E.contains(x - out.x_nom, tol=1e-7)
        np.testing.assert_allclose(out.u, -d.K @ x, rtol=1e-4, atol=1e-5)
        x = data.A @ x + data.B @ out.u


def test_parameter_updates_never_recompile_on_three_axes(axes):
    """Model, bounds and x_init are Parameters: cvxpy keeps its one compiled program."""
    _, data = axes
    assert_parameter_updates_never_recompile(data, X0, _affine_model(data))


def test_terminal_set_constraint_binds_when_it_must_on_three_axes(axes):
    """X_f: the LQR level set admissible for 5 % of the input box (so that from X0 the free plan
    ends outside it); from near the origin the free plan ends inside and X_f changes nothing."""
    from dataclasses import replace

    d, data = axes
    Xf = lqr_terminal_set(replace(data, u_min=0.05 * data.u_min, u_max=0.05 * data.u_max), d.K)
    assert_terminal_set_binds_when_it_must(data, Xf, near=0.01 * X0, far=X0)
