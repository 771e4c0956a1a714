"""The three backends of the online QP (``control.qp.QPBackend``) on one small system.

The double integrator p⁺ = p + Ts v + Ts²/2 u, v⁺ = v + Ts u with box X and U and N = 10,
solved by the cvxpy backend (Clarabel at tight tolerances), the fast exact path (Riccati map,
active-set guesses, DAQP) and direct solvers (DAQP on the condensed QP, OSQP on the sparse
one): three independent formulations of the same strictly convex QP, so one optimum. Each
must agree with the others on steps with and without an active bound, report a failure in
its status, and follow the same bound, model and u_prev changes.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.linalg

from workbench.control.fastmpc import FastMPC
from workbench.control.mpc import CvxpyQP, NominalController, NominalMPC, TubeController
from workbench.control.qp import OK_STATUSES, MPCProblemData, QPBackend
from workbench.control.solvers import DirectDAQP, DirectOSQP

TS = 0.1
#: Clarabel at its tightest: the reference's own error then sits far below the 1e-6 compared.
TIGHT = dict(tol_gap_abs=1e-14, tol_gap_rel=1e-14, tol_feas=1e-14, tol_ktratio=1e-12, max_iter=400)
BACKENDS = {
    "cvxpy": lambda d: CvxpyQP(d, "CLARABEL", TIGHT, parametric_model=True),
    "fast": lambda d: FastMPC(d),
    "daqp-direct": DirectDAQP,
    "osqp-direct": DirectOSQP,
}


def double_integrator(N: int = 10, rate_limit=None) -> MPCProblemData:
    A = np.array([[1.0, TS], [0.0, 1.0]])
    B = np.array([[0.5 * TS ** 2], [TS]])
    Q, R = np.diag([1.0, 0.1]), np.array([[1.0]])
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    return MPCProblemData(A=A, B=B, Q=Q, R=R, P=P, N=N, x_min=np.array([-5.0, -2.0]),
                          x_max=np.array([5.0, 2.0]), u_min=np.array([-1.0]), u_max=np.array([1.0]),
                          x_ref=np.zeros(2), rate_limit=rate_limit)


def solve_all(backends: dict, x: np.ndarray) -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # cvxpy's "may be inaccurate"; statuses are asserted
        return {k: b.solve(x) for k, b in backends.items()}


def assert_agree(results: dict, d: MPCProblemData) -> None:
    """One optimum: the same plan (to 1e-6 of the bounds) and objective, each feasible."""
    ref = results["fast"]
    for name, r in results.items():
        assert r.ok, (name, r.status)
        assert r.u_pred.shape == (d.N, d.nu) and r.x_pred.shape == (d.N + 1, d.nx)
        np.testing.assert_allclose(r.u_pred, ref.u_pred, atol=1e-6, err_msg=name)
        np.testing.assert_allclose(r.x_pred, ref.x_pred, atol=1e-6, err_msg=name)
        np.testing.assert_array_equal(r.u, r.u_pred[0])
        assert r.objective == pytest.approx(ref.objective, rel=1e-7, abs=1e-9), name
        assert np.all(r.u_pred <= d.u_max + 1e-7) and np.all(r.u_pred >= d.u_min - 1e-7), name
        assert np.all(r.x_pred[1:] <= d.x_max + 1e-7) and np.all(r.x_pred[1:] >= d.x_min - 1e-7), name


@pytest.fixture()
def data():
    return double_integrator()


@pytest.mark.parametrize("name", [*BACKENDS, "NominalMPC"])
def test_each_backend_satisfies_the_protocol(name, data):
    b = NominalMPC(data, "fast") if name == "NominalMPC" else BACKENDS[name](data)
    assert isinstance(b, QPBackend)
    assert isinstance(b.name, str) and b.name
    assert b.previous_input is None  # no rate limit in this QP
    b.set_previous_input(np.ones(1))  # ignored without one
    assert b.previous_input is None
    b.restart()

    class NoModel:  # solve and bounds, but no set_model: not a backend
        name = "half"

        def set_bounds(self, **_): ...

        def solve(self, x): ...

    assert not isinstance(NoModel(), QPBackend)
    with pytest.raises(TypeError, match="QPBackend"):
        NominalMPC(data, backend=NoModel())


@pytest.mark.parametrize("x0, active", [
    (np.array([0.3, -0.2]), False),  # the free Riccati plan stays inside every bound
    (np.array([0.05, 0.01]), False),
    (np.array([4.0, 0.0]), True),    # |u| = 1 over the first stages
    (np.array([-4.5, 1.8]), True),   # the speed bound v ≤ 2 as well
])
def test_the_backends_agree_with_and_without_active_bounds(data, x0, active):
    backends = {k: make(data) for k, make in BACKENDS.items()}
    res = solve_all(backends, x0)
    assert_agree(res, data)
    fast = res["fast"]
    assert (fast.status == "unconstrained-optimal") == (not active)
    on_bound = (np.abs(np.abs(fast.u_pred) - 1.0) < 1e-9).any() or (np.abs(np.abs(fast.x_pred[1:, 1]) - 2.0) < 1e-9).any()
    assert on_bound == active  # really active (or really not)


def test_a_receding_horizon_run_agrees_step_by_step(data):
    """Warm starts (the fast path's shifted active set, DAQP's working set, OSQP's iterate) never
    change the optimum: the backends agree on every step of a run that enters and leaves the bounds."""
    backends = {k: make(data) for k, make in BACKENDS.items()}
    x, paths = np.array([4.5, -1.0]), set()
    for _ in range(30):
        res = solve_all(backends, x)
        assert_agree(res, data)
        paths.add(res["fast"].status)
        x = data.A @ x + data.B @ res["fast"].u
    assert paths == {"optimal", "unconstrained-optimal"}


def test_bounds_and_model_changes_reach_every_backend(data):
    backends = {k: make(data) for k, make in BACKENDS.items()}
    x = np.array([4.0, 0.5])
    for b in backends.values():  # a tightened input box
        b.set_bounds(u_min=np.array([-0.4]), u_max=np.array([0.3]))
    res = solve_all(backends, x)
    assert_agree(res, data)
    assert res["fast"].u == pytest.approx(-0.4)  # the tightened bound binds
    # stage-wise bounds (fast and direct backends; the cvxpy Parameters are per signal)
    staged = {k: b for k, b in backends.items() if k != "cvxpy"}
    for b in staged.values():
        b.set_bounds(u_min=np.linspace(-0.2, -1.0, data.N)[:, None])
    res = solve_all(staged, x)
    assert_agree(res, data)
    assert res["fast"].u == pytest.approx(-0.2) and res["fast"].u_pred.min() < -0.4
    for b in staged.values():
        b.set_bounds(u_min=np.array([-0.4]))
    A1 = np.array([[1.0, 1.1 * TS], [0.0, 0.98]])
    B1, c1 = 1.2 * data.B, np.array([0.01, -0.02])
    for b in backends.values():
        b.set_model(A1, B1, c1)
    res = solve_all(backends, x)
    assert_agree(res, data)
    for r in res.values():  # the affine model is the one predicted with
        np.testing.assert_allclose(r.x_pred[1:], r.x_pred[:-1] @ A1.T + r.u_pred @ B1.T + c1, atol=1e-6)


def test_a_failed_solve_is_reported_in_the_status(data):
    """|p| ≤ 0.1 one step after p = 4 cannot hold (|u| ≤ 1): every backend says so, with no point."""
    backends = {k: make(data) for k, make in BACKENDS.items()}
    for b in backends.values():
        b.set_bounds(x_min=np.array([-0.1, -2.0]), x_max=np.array([0.1, 2.0]))
    for name, r in solve_all(backends, np.array([4.0, 0.0])).items():
        assert not r.ok and r.status not in OK_STATUSES, name
        assert "infeasible" in r.status.lower(), (name, r.status)
        assert np.isnan(r.u).all() and np.isnan(r.x_pred).all() and np.isnan(r.objective), name


def test_the_rate_row_is_the_same_on_the_cvxpy_and_fast_backends():
    """|u_0 − u_prev| ≤ r and |u_{i+1} − u_i| ≤ r; the direct backends refuse a rate limit."""
    d = double_integrator(rate_limit=np.array([0.2]))
    backends = {"cvxpy": BACKENDS["cvxpy"](d), "fast": FastMPC(d)}
    for b in backends.values():
        b.set_previous_input(np.array([0.5]))
        np.testing.assert_array_equal(b.previous_input, [0.5])
    res = solve_all(backends, np.array([3.0, 0.0]))
    assert_agree(res, d)
    dU = np.diff(np.r_[0.5, res["fast"].u_pred[:, 0]])
    assert np.abs(dU).max() == pytest.approx(0.2)  # the rate row binds
    with pytest.raises(ValueError, match="rate"):
        DirectDAQP(d)


@pytest.mark.parametrize("kind", ["nominal", "tube"])
def test_the_controllers_run_unchanged_on_any_backend(data, kind):
    """The fallback, the tube law and the nominal state live above the backend: the same
    commands (to solver tolerance) whichever backend NominalMPC holds."""
    K = np.array([[3.0, 2.5]])
    runs = {}
    for name, make in BACKENDS.items():
        qp = NominalMPC(data, backend=make(data))
        args = (qp, K, data.u_min, data.u_max, data.x_ref, None, 0)
        ctrl = NominalController(*args) if kind == "nominal" else TubeController(*args)
        x, steps = np.array([4.0, -0.5]), []
        rng = np.random.default_rng(0)
        for _ in range(15):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                st = ctrl.command(x)
            steps.append(st)
            x = data.A @ x + data.B @ st.u + 0.01 * rng.uniform(-1, 1, 2)
        runs[name] = steps
    ref = runs["fast"]
    assert any(s.status == "optimal" for s in ref) and all(s.fallback == "none" for s in ref)
    for name, steps in runs.items():
        for s, r in zip(steps, ref):
            assert s.fallback == "none" and s.status in OK_STATUSES, (name, s.status)
            np.testing.assert_allclose(s.u, r.u, atol=2e-6, err_msg=name)
            np.testing.assert_allclose(s.x_nom, r.x_nom, atol=2e-6, err_msg=name)
