"""The rate limit in the paper's controllers and loop (``build_controller(rate_limit=…)``,
``paper.simulate``): every nominal increment within du_max on the 12-state tube loop, cvxpy and
the fast path agreeing, and the loop's monitors of the switched certificate's premises (moved
from test_rate_limit, whose tests run on three double-integrator axes)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.control.fastmpc import FastMPC
from workbench.paper.controllers import build_controller, problem_data
from workbench.paper.simulate import simulate
from workbench.paper.design import design


def _linear_tube_loop(scenario, solver: str, steps: int = 30):
    d = design(scenario)
    du = np.asarray(scenario.du_max)
    ctrl = build_controller(scenario, kind="tube", solver=solver, rate_limit=du)
    A, B = np.asarray(d.A), np.asarray(d.B)
    x = np.array(scenario.x0)
    out = []
    for _ in range(steps):
        x_nom = ctrl.x_nom.copy() if ctrl.x_nom is not None else x.copy()
        u_prev = ctrl.qp.previous_input  # the backend's u_prev, whichever it is
        st = ctrl.command(x)
        out.append((x_nom, u_prev, st))
        x = A @ x + B @ st.u
    return out, du


@pytest.mark.slow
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


def test_bad_rate_limit_is_a_clear_error(scenario):
    with pytest.raises(ValueError, match="rate_limit"):
        build_controller(scenario, kind="tube", rate_limit=[1.0, 2.0])
    with pytest.raises(ValueError, match="rate_limit"):
        build_controller(scenario, kind="tube", rate_limit=-np.ones(6))


@pytest.mark.slow
def test_closed_loop_monitors_every_premise_of_the_switched_certificate(scenario):
    """Without the rate limit |Δv| ≤ du_max breaks and is counted; with it (cvxpy path) it holds
    on every step. The nonlinear plant's model residual breaks the linear certificate's premise
    on every step, so no step is delay-certified (the honest answer for this loop)."""
    off = simulate(scenario, controller="tube", steps=12)
    on = simulate(scenario, controller="tube", steps=12, rate_limit=True)
    for r in (off, on):
        f = r.frame.iloc[:-1]
        v = f[[c for c in f.columns if c.startswith("vnom_")]].to_numpy()
        dv = np.abs(np.diff(np.vstack([np.zeros(6), v]), axis=0))  # v_{-1} = 0
        ok = np.all(dv <= np.asarray(scenario.du_max) * (1 + 1e-9), axis=1)
        np.testing.assert_array_equal(f["dv_ok"].to_numpy() == 1.0, ok)
        assert {"dv_ok", "delay_ok", "law_ok", "residual_ok", "assumption_ok",
                "delay_certified", "model_residual"} <= set(f.columns)
        assert r.metrics["assumption_violations"] == int((f["assumption_ok"] != 1).sum())
        assert r.metrics["delay_certified_steps"] + r.metrics["delay_uncertified_steps"] == len(f)
        # delay_certified is the running AND of assumption_ok
        np.testing.assert_array_equal(f["delay_certified"].to_numpy(),
                                      np.cumprod(f["assumption_ok"].to_numpy()))
    assert off.metrics["dv_violations"] > 0
    assert on.metrics["dv_violations"] == 0
    assert on.metrics["residual_violations"] == len(on.frame) - 1
    assert on.metrics["delay_certified_steps"] == 0
    # a nominal-MPC loop is not modelled by the switched certificate: no delay-certified column
    nom = simulate(scenario, steps=3)
    assert nom.frame["delay_certified"].isna().all() and nom.metrics["delay_uncertified_steps"] == 0
