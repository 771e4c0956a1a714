"""The fast online MPC path against independent solutions of the same QP.

References: a cvxpy + Clarabel build of the QP at tight tolerances (tests/qp_reference.py, independent
of ``workbench.control.fastmpc``), the sparse KKT system of the equality-constrained problem solved by
scipy, closed forms on a scalar system, and the DARE (with P = P_∞ the Riccati gains are
constant and equal to the LQR K).
"""

from __future__ import annotations

import warnings

import cvxpy as cp
import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings, strategies as st

from workbench.control.fastmpc import FastMPC, condensed_matrices, riccati_policy
from workbench.control.qp import MPCProblemData
from workbench.synthesis.lqr import dlqr

from fastmpc_checks import (assert_active_stagewise_state_bound_agrees,
    assert_closed_form_objectives_equal_the_evaluated_cost, assert_direct_solver_path_solves_the_identical_qp,
    assert_loose_bounds_return_to_the_unconstrained_path, assert_lqr_run_agrees,
    assert_tight_input_bound_agrees_and_is_kkt_optimal)
from qp_reference import TIGHT, CvxpyReference
from systems import mpc_data, triple_integrator_axes

#: Three identical double-integrator axes (Ts = 1) steered from AXES_X0 to the origin: |p| ≤ 100,
#: |v| ≤ 10, |u| ≤ 10, Q = I, R = 100 I, the DARE P. From AXES_X0 no bound is active (the plan
#: peaks at |u| ≈ 4, |v| ≈ 7); the axes move in both directions, so tight input bounds bind on
#: both sides.
AXES_X0 = np.array([-50.0, 0.0, 30.0, 0.0, -20.0, 0.0])


def axes_data(N: int = 20) -> MPCProblemData:
    A, B = triple_integrator_axes()
    return mpc_data(A, B, N, np.tile([100.0, 10.0], 3), 10.0, R=100.0 * np.eye(3))


def small_data(N=4, seed=0, nx=3, nu=2, box=np.inf, x_ref=None) -> MPCProblemData:
    """A random small system with PD weights; an arbitrary (not DARE) terminal weight."""
    rng = np.random.default_rng(seed)
    A = np.eye(nx) + 0.3 * rng.standard_normal((nx, nx))
    B = rng.standard_normal((nx, nu))
    Lq, Lr, Lp = (rng.standard_normal((n, n)) for n in (nx, nu, nx))
    return MPCProblemData(A=A, B=B, Q=Lq @ Lq.T + 0.1 * np.eye(nx), R=Lr @ Lr.T + 0.5 * np.eye(nu),
                          P=Lp @ Lp.T + np.eye(nx), N=N, x_min=np.full(nx, -np.inf),
                          x_max=np.full(nx, np.inf), u_min=np.full(nu, -box),
                          u_max=np.full(nu, box),
                          x_ref=np.zeros(nx) if x_ref is None else np.asarray(x_ref, float))


def kkt_solution(d: MPCProblemData, x_init: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Equality-constrained QP (bounds dropped) by its sparse KKT system, z = [x_0…x_N, u_0…]."""
    N, nx, nu = d.N, d.nx, d.nu
    nX, nU = (N + 1) * nx, N * nu
    Hx = scipy.linalg.block_diag(*([d.Q] * N + [d.P]))
    H = 2 * scipy.linalg.block_diag(Hx, *([d.R] * N))
    g = np.concatenate([-2 * Hx @ np.tile(d.x_ref, N + 1), np.zeros(nU)])
    E = np.zeros((nX, nX + nU))
    e = np.zeros(nX)
    E[:nx, :nx] = np.eye(nx)
    e[:nx] = x_init
    for i in range(N):
        r = slice((i + 1) * nx, (i + 2) * nx)
        E[r, (i + 1) * nx:(i + 2) * nx] = np.eye(nx)
        E[r, i * nx:(i + 1) * nx] = -d.A
        E[r, nX + i * nu:nX + (i + 1) * nu] = -d.B
    K = np.block([[H, E.T], [E, np.zeros((nX, nX))]])
    sol = np.linalg.solve(K, np.concatenate([-g, e]))
    z = sol[:nX + nU]
    return z[nX:].reshape(N, nu), z[:nX].reshape(N + 1, nx)


# ------------------------------------------------------------------ closed forms and exactness
def test_scalar_one_step_closed_form():
    """N = 1: u* = −(b p a)/(r + b² p) x for x⁺ = a x + b u, cost q x² + r u² + p x₁²."""
    a, b, q, r, p = 1.3, 0.7, 2.0, 0.5, 3.0
    d = MPCProblemData(A=np.array([[a]]), B=np.array([[b]]), Q=np.array([[q]]),
                       R=np.array([[r]]), P=np.array([[p]]), N=1, x_min=np.array([-np.inf]),
                       x_max=np.array([np.inf]), u_min=np.array([-10.0]), u_max=np.array([10.0]),
                       x_ref=np.zeros(1))
    x = 2.0
    res = FastMPC(d).solve(np.array([x]))
    u_star = -(b * p * a) / (r + b * b * p) * x
    assert res.status == "unconstrained-optimal"
    assert res.u[0] == pytest.approx(u_star, rel=1e-13)
    x1 = a * x + b * u_star
    assert res.objective == pytest.approx(q * x * x + r * u_star ** 2 + p * x1 ** 2, rel=1e-13)


def test_scalar_saturated_input_is_the_clipped_optimum():
    """N = 1 scalar: the bounded optimum is the unconstrained one clipped to the box."""
    d = MPCProblemData(A=np.array([[1.0]]), B=np.array([[1.0]]), Q=np.array([[1.0]]),
                       R=np.array([[0.1]]), P=np.array([[5.0]]), N=1, x_min=np.array([-np.inf]),
                       x_max=np.array([np.inf]), u_min=np.array([-0.5]), u_max=np.array([0.5]),
                       x_ref=np.zeros(1))
    res = FastMPC(d).solve(np.array([3.0]))
    assert res.status == "optimal" and res.info["path"] != "unconstrained"
    assert res.u[0] == pytest.approx(-0.5, abs=1e-12)


def test_dare_terminal_weight_gives_constant_lqr_gains():
    """With P = P_∞ (the DARE), every K_i of the finite-horizon recursion equals the LQR K."""
    d = small_data(N=6, seed=3)
    K, P = dlqr(d.A, d.B, d.Q, d.R)
    pol = riccati_policy(d.A, d.B, d.Q, d.R, P, d.N)
    np.testing.assert_allclose(pol.K, np.broadcast_to(K, pol.K.shape), rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize("x_ref", [None, [0.4, -1.0, 2.0]])
def test_unconstrained_solution_solves_the_kkt_system(x_ref):
    """No bound active: the fast path's trajectory is the KKT solution (affine term c included)."""
    d = small_data(N=5, seed=1, x_ref=x_ref)
    x_init = np.array([1.0, -2.0, 0.5])
    res = FastMPC(d).solve(x_init)
    U, X = kkt_solution(d, x_init)
    assert res.status == "unconstrained-optimal"
    np.testing.assert_allclose(res.u_pred, U, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(res.x_pred, X, rtol=1e-9, atol=1e-11)


@pytest.mark.slow
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), N=st.integers(1, 8), nx=st.integers(1, 4),
       nu=st.integers(1, 3))
def test_riccati_map_equals_condensed_normal_equations(seed, N, nx, nu):
    """Riccati roll-out U(dx_0) = −H⁻¹f(dx_0) of the condensed QP, for random systems."""
    d = small_data(N=N, seed=seed, nx=nx, nu=nu, x_ref=np.linspace(-1, 1, nx))
    c = d.A @ d.x_ref - d.x_ref
    pol = riccati_policy(d.A, d.B, d.Q, d.R, d.P, N, c)
    Phi, Gamma, Cv = condensed_matrices(d.A, d.B, N, c)
    Qbar = scipy.linalg.block_diag(*([d.Q] * (N - 1) + [d.P]))
    H = Gamma.T @ Qbar @ Gamma + np.kron(np.eye(N), d.R)
    dx0 = np.random.default_rng(seed).standard_normal(nx)
    U = np.linalg.solve(H, -Gamma.T @ Qbar @ (Phi @ dx0 + Cv))
    z = np.append(dx0, 1.0)
    np.testing.assert_allclose(pol.U @ z, U, rtol=1e-7, atol=1e-9 * (1 + np.abs(U).max()))
    np.testing.assert_allclose(pol.X[nx:] @ z, Phi @ dx0 + Gamma @ U + Cv, rtol=1e-7,
                               atol=1e-9 * (1 + np.abs(U).max()))


def test_condensed_predictions_match_simulation():
    """Φ dx_0 + Γ U + C equals the recursion dx⁺ = A dx + B u + c."""
    d = small_data(N=7, seed=5)
    c = np.array([0.1, -0.2, 0.3])
    Phi, Gamma, Cv = condensed_matrices(d.A, d.B, d.N, c)
    rng = np.random.default_rng(0)
    dx, U = rng.standard_normal(3), rng.standard_normal((d.N, 2))
    traj, x = [], dx
    for u in U:
        x = d.A @ x + d.B @ u + c
        traj.append(x)
    np.testing.assert_allclose(Phi @ dx + Gamma @ U.reshape(-1) + Cv, np.concatenate(traj),
                               rtol=1e-12, atol=1e-12)


@pytest.mark.slow
@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), N=st.integers(1, 6), box=st.floats(0.05, 2.0),
       xcap=st.floats(0.5, 5.0))
def test_random_bounded_qps_agree_with_cvxpy_clarabel(seed, N, box, xcap):
    """Random small systems with input and state boxes (often active): same optimum as cvxpy."""
    d = small_data(N=N, seed=seed, box=box)
    d = MPCProblemData(**{**d.__dict__, "x_min": np.full(3, -xcap), "x_max": np.full(3, xcap)})
    x = np.random.default_rng(seed + 1).uniform(-0.9 * xcap, 0.9 * xcap, 3)
    ref = CvxpyReference(d)
    ref.x0.value = x
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref.problem.solve(solver=cp.CLARABEL, **TIGHT)
    res = FastMPC(d).solve(x)
    if ref.problem.status == "infeasible":
        assert res.status == "infeasible" and not res.ok
        return
    assert ref.problem.status == "optimal" and res.ok
    assert res.objective == pytest.approx(ref.problem.value, rel=1e-7, abs=1e-9)
    assert np.abs(res.u - ref.u.value[0]).max() <= 1e-5 * max(1.0, np.abs(ref.u.value[0]).max())


# ------------------------------------------------------------------ a constrained multi-axis QP
@pytest.fixture(scope="module")
def axes():
    d = axes_data()
    return d, CvxpyReference(d)


def test_lqr_run_agrees_with_cvxpy_clarabel(axes):
    """Bounds inactive along the run: first input equal to the reference to 1e-5 rel, objective to
    1e-7, every solve on the unconstrained path (the paper's QP: tests/paper/test_paper_fastmpc.py)."""
    d, ref = axes
    assert_lqr_run_agrees(d, ref, AXES_X0)


def test_tight_input_bound_agrees_and_is_kkt_optimal(axes):
    """Inputs bounded at 10 % of their limits: saturated QP on both sides, solved by the fallback."""
    d, ref = axes
    assert_tight_input_bound_agrees_and_is_kkt_optimal(d, ref, AXES_X0, 0.1)


def test_active_stagewise_state_bound_agrees_with_reference():
    """A stage-wise (tightened) state bound that binds: v_1 capped at half its free peak."""
    assert_active_stagewise_state_bound_agrees(axes_data(N=12), AXES_X0, 1)


def test_wrong_active_set_guess_is_rejected_by_the_kkt_check():
    """A guessed active set whose multipliers have the wrong sign is never accepted."""
    d = small_data(N=3, seed=4, box=0.2)
    fast = FastMPC(d)
    x = np.array([1.0, -1.0, 0.5])
    U_unc = fast.policy.U @ np.append(x, 1.0)
    res = fast.solve(x)
    assert res.ok
    U_opt = res.u_pred.reshape(-1)
    free = np.flatnonzero((U_opt > d.u_min[0] + 1e-9) & (U_opt < d.u_max[0] - 1e-9))
    if free.size:  # pinning a free input to its upper bound is not optimal
        U, *_ = fast._try_active_set(U_unc, free[:1], np.zeros(0, int))
        assert U is None
    everything = np.arange(U_opt.size)
    U, *_ = fast._try_active_set(U_unc, everything, np.zeros(0, int))
    if U is not None:  # only if all inputs at u_max really is the optimum
        np.testing.assert_allclose(U, U_opt, atol=1e-9)


def test_the_kept_active_set_stays_sorted_so_the_shifted_guess_is_the_stage_shift():
    """The shifted guess finds "index >= n_u" by binary search, which is the stage shift
    (i -> i - n_u, the last stage kept) only on sorted indices: the active sets kept between
    steps (from a guess, the refinement or DAQP) must be sorted."""
    d = small_data(N=6, seed=2, box=0.15)
    fast = FastMPC(d)
    nU = d.N * d.nu
    rng = np.random.default_rng(3)
    seen = 0
    for _ in range(40):
        fast.solve(rng.normal(size=d.nx) * 2.0)
        if fast._active is None:
            continue
        for idx in fast._active:
            assert np.all(np.diff(idx) > 0), idx
            assert np.all((idx >= 0) & (idx < nU)), idx
        seen += 1
    assert seen > 5  # the box is tight enough that most steps end on a bound


def test_set_bounds_back_to_loose_returns_to_unconstrained_path(axes):
    d, _ = axes
    assert_loose_bounds_return_to_the_unconstrained_path(d, AXES_X0)


# ------------------------------------------------------------------ edge cases and errors
def test_infeasible_qp_is_reported_not_returned_as_a_number():
    """|u| ≤ 0.01 cannot stop x⁺ = x + u from x = 5 within x ≤ 1: status infeasible, NaN input."""
    d = MPCProblemData(A=np.eye(1), B=np.eye(1), Q=np.eye(1), R=np.eye(1), P=np.eye(1), N=3,
                       x_min=np.array([-1.0]), x_max=np.array([1.0]), u_min=np.array([-0.01]),
                       u_max=np.array([0.01]), x_ref=np.zeros(1))
    res = FastMPC(d).solve(np.array([5.0]))
    assert not res.ok and res.status == "infeasible"
    assert np.isnan(res.u).all()


def test_bound_on_initial_state_option():
    d = small_data(N=3, seed=2)
    d = MPCProblemData(**{**d.__dict__, "x_min": np.full(3, -1.0), "x_max": np.full(3, 1.0)})
    res = FastMPC(d, bound_initial_state=True).solve(np.array([2.0, 0.0, 0.0]))
    assert res.status == "infeasible" and "x_0" in res.info["reason"]


def test_fallback_none_reports_active_bound():
    """An active state bound needs the QP solver: with fallback='none' the status says so."""
    d = MPCProblemData(A=np.eye(1), B=np.eye(1), Q=np.eye(1), R=np.array([[0.01]]), P=np.eye(1),
                       N=3, x_min=np.array([-5.0]), x_max=np.array([1.5]),
                       u_min=np.array([-10.0]), u_max=np.array([10.0]), x_ref=np.array([2.0]))
    res = FastMPC(d, fallback="none").solve(np.array([1.4]))
    assert res.status == "bound_active" and not res.ok
    solved = FastMPC(d).solve(np.array([1.4]))
    assert solved.ok and solved.info["path"] == "qp" and solved.x_pred[1:, 0].max() <= 1.5 + 1e-9


@pytest.mark.parametrize("field, value, match", [
    ("N", 0, "horizon N"),
    ("B", np.ones((2, 2)), "B must have 3 rows"),
    ("R", np.zeros((2, 2)), "R must be positive definite"),
    ("Q", -np.eye(3), "Q must be positive semidefinite"),
    ("A", np.full((3, 3), np.nan), "A has NaN"),
    ("u_min", np.array([1.0, 1.0]), "exceeds u_max"),
    ("x_max", np.ones(4), "x_max must have shape"),
    ("x_ref", np.ones(2), "x_ref must be"),
])
def test_bad_problem_data_raises_value_error(field, value, match):
    d = small_data(box=0.5)
    bad = MPCProblemData(**{**d.__dict__, field: value})
    with pytest.raises(ValueError, match=match):
        FastMPC(bad)


def test_bad_solve_input_and_options_raise_value_error():
    d = small_data()
    with pytest.raises(ValueError, match="x_init must have length 3"):
        FastMPC(d).solve(np.zeros(4))
    with pytest.raises(ValueError, match="NaN or inf"):
        FastMPC(d).solve(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="fallback"):
        FastMPC(d, fallback="osqp")
    with pytest.raises(ValueError, match="u_min must have shape"):
        FastMPC(d).set_bounds(u_min=np.zeros((2, 2)))


# ------------------------------------------------------------------ the benchmark's direct paths
@pytest.mark.parametrize("cls_name", ["DirectOSQP", "DirectClarabel", "DirectDAQP", "cvxpy+CLARABEL"])
def test_direct_solver_paths_solve_the_identical_qp(cls_name):
    """Every ``QPBackend`` encodes the same QP: the same first input as the fast path, also
    through the benchmark's (u_0, ok) view of it (the paper's QP: tests/paper/test_paper_fastmpc.py)."""
    assert_direct_solver_path_solves_the_identical_qp(axes_data(N=10), cls_name, 0.1, (AXES_X0, 0.3 * AXES_X0))


def test_condensed_qp_is_shared_between_identical_controllers_only():
    """Rebuilt controllers reuse the cached condensed QP; different data never does."""
    d = small_data(N=4, seed=7, box=0.3)
    a, b = FastMPC(d), FastMPC(MPCProblemData(**d.__dict__))
    assert a._condense() is b._condense()
    c = FastMPC(MPCProblemData(**{**d.__dict__, "P": 2.0 * d.P}))
    assert c._condense() is not a._condense()
    x = np.array([1.0, 0.5, -0.5])
    assert not np.allclose(a.solve(x).u, c.solve(x).u)
    np.testing.assert_array_equal(a.solve(x).u, b.solve(x).u)


def test_closed_form_objectives_equal_the_evaluated_cost(axes):
    """The value-function (unconstrained) and ½μᵀ(H⁻¹)_AA μ (guess) objectives equal the cost
    evaluated on the returned trajectory."""
    d, _ = axes
    assert_closed_form_objectives_equal_the_evaluated_cost(d, AXES_X0, 0.2)
