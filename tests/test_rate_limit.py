"""Rate limit on the nominal inputs (the switched delay certificate's one exogenous assumption):
enforced by the cvxpy QP and by the fast path, first increment against v_prev included."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.fastmpc import FastMPC
from workbench.mpc import build_controller, problem_data
from workbench.simulate import simulate
from workbench.synthesis import design


def _linear_tube_loop(scenario, solver: str, steps: int = 30):
    d = design(scenario)
    du = np.asarray(scenario.du_max)
    ctrl = build_controller(scenario, kind="tube", solver=solver, rate_limit=du)
    A, B = np.asarray(d.A), np.asarray(d.B)
    x = np.array(scenario.x0)
    out = []
    for _ in range(steps):
        x_nom = ctrl.x_nom.copy() if ctrl.x_nom is not None else x.copy()
        u_prev = np.array(ctrl.qp.u_prev.value) if solver != "fast" else np.array(ctrl.qp._fast._u_prev)
        st = ctrl.command(x)
        out.append((x_nom, u_prev, st))
        x = A @ x + B @ st.u
    return out, du


def test_rate_limit_holds_on_every_nominal_increment_cvxpy_and_fast_agrees(scenario):
    loop, du = _linear_tube_loop(scenario, "CLARABEL")
    prev = np.zeros(6)  # v_{-1} = 0: the first increment is v_0 itself
    active = 0
    data = problem_data(scenario)
    from dataclasses import replace

    fast = FastMPC(replace(data, rate_limit=du))
    for k, (x_nom, u_prev, st) in enumerate(loop):
        assert st.status in ("optimal", "optimal_inaccurate") and st.fallback == "none", (k, st.status)
        np.testing.assert_allclose(u_prev, prev, atol=0)       # the QP's v_prev is the last v
        inc = np.abs(st.u_nom - prev)
        assert np.all(inc <= du * (1 + 1e-7) + 1e-9), (k, inc / du)
        active += int(np.any(inc >= du * (1 - 1e-6)))
        # the same QP on the fast path (DAQP with the rate rows), from the same x_nom and v_prev
        fast.set_previous_input(u_prev)
        r = fast.solve(x_nom)
        assert r.ok, r.status
        # objectives to 1e-7 (as the fast path's other tests); inputs to Clarabel's accuracy
        # on these constrained solves (~3e-7 relative seen); DAQP's exact active-set point is
        # never worse than the interior-point one
        assert r.objective == pytest.approx(st.objective, rel=1e-7)
        assert r.objective <= st.objective * (1 + 1e-9)
        np.testing.assert_allclose(r.u, st.u_nom, rtol=1e-5, atol=1e-7)
        dU = np.abs(np.diff(np.vstack([u_prev, r.u_pred]), axis=0))
        assert np.all(dU <= du * (1 + 1e-9) + 1e-12)
        prev = st.u_nom
    assert active > 0, "the rate limit never binds: the test does not test it"


def test_fast_path_closed_loop_respects_the_rate_limit(scenario):
    loop, du = _linear_tube_loop(scenario, "fast")
    prev = np.zeros(6)
    for k, (_, u_prev, st) in enumerate(loop):
        assert st.fallback == "none", (k, st.status)
        np.testing.assert_allclose(u_prev, prev, atol=0)
        assert np.all(np.abs(st.u_nom - prev) <= du * (1 + 1e-9) + 1e-12), k
        prev = st.u_nom


def test_without_rate_limit_the_increment_is_not_bounded_and_the_qp_is_unchanged(scenario):
    ctrl = build_controller(scenario, kind="tube")
    assert ctrl.qp.u_prev is None and not ctrl.qp.has_rate_limit
    st = ctrl.command(np.array(scenario.x0))
    assert np.any(np.abs(st.u_nom) > np.asarray(scenario.du_max))  # |v_0| exceeds du_max here


def test_bad_rate_limit_is_a_clear_error(scenario):
    with pytest.raises(ValueError, match="rate_limit"):
        build_controller(scenario, kind="tube", rate_limit=[1.0, 2.0])
    with pytest.raises(ValueError, match="rate_limit"):
        build_controller(scenario, kind="tube", rate_limit=-np.ones(6))
