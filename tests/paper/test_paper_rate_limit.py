"""The rate limit in the paper's controllers and loop (``build_controller(rate_limit=…)``,
``paper.simulate``): every nominal increment within du_max on the 12-state tube loop, cvxpy and
the fast path agreeing, and the loop's monitors of the switched certificate's premises (moved
from test_rate_limit, whose tests run on three double-integrator axes)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from workbench.control.fastmpc import FastMPC
from workbench.paper.controllers import build_controller, problem_data
from workbench.paper.simulate import simulate
from workbench.paper.design import design

from rate_limit_checks import assert_rate_limit_holds_and_fast_agrees, record_tube_loop


def _linear_tube_loop(scenario, solver: str, steps: int = 30):
    d = design(scenario)
    du = np.asarray(scenario.du_max)
    ctrl = build_controller(scenario, kind="tube", solver=solver, rate_limit=du)
    return record_tube_loop(ctrl, np.asarray(d.A), np.asarray(d.B), scenario.x0, steps), du


@pytest.mark.slow
def test_rate_limit_holds_on_every_nominal_increment_cvxpy_and_fast_agrees(scenario):
    loop, du = _linear_tube_loop(scenario, "CLARABEL")
    fast = FastMPC(replace(problem_data(scenario), rate_limit=du))
    assert_rate_limit_holds_and_fast_agrees(loop, fast, du)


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
