"""Rate limit on the nominal inputs (the switched delay certificate's one exogenous assumption):
enforced by the cvxpy QP and by the fast path, first increment against v_prev included, on three
identical double-integrator axes (the paper's controllers and loop:
tests/paper/test_paper_rate_limit.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from workbench.control.fastmpc import FastMPC
from workbench.control.mpc import NominalMPC, TubeController, rate_vector

from rate_limit_checks import assert_rate_limit_holds_and_fast_agrees, record_tube_loop
from systems import lqr_gain, mpc_data, triple_integrator_axes

#: From X0 the unconstrained plan's first input is ≈ 4 per axis: a rate limit of 0.5 binds.
X0 = np.array([-50.0, 0.0, 30.0, 0.0, -20.0, 0.0])
DU = np.full(3, 0.5)


def _data(rate_limit=None):
    A, B = triple_integrator_axes()
    d = mpc_data(A, B, 10, np.tile([100.0, 10.0], 3), 10.0, R=100.0 * np.eye(3))
    return d if rate_limit is None else replace(d, rate_limit=rate_vector(rate_limit, d.nu))


def _tube(data, solver="CLARABEL") -> TubeController:
    return TubeController(NominalMPC(data, solver=solver), lqr_gain(data), data.u_min, data.u_max,
                          data.x_ref, None, 0)


def _linear_tube_loop(solver: str, steps: int = 30):
    data = _data(DU)
    return record_tube_loop(_tube(data, solver), data.A, data.B, X0, steps), data


def test_rate_limit_holds_on_every_nominal_increment_cvxpy_and_fast_agrees_on_three_axes():
    loop, data = _linear_tube_loop("CLARABEL")
    assert_rate_limit_holds_and_fast_agrees(loop, FastMPC(data), data.rate_limit)


def test_fast_path_closed_loop_respects_the_rate_limit():
    loop, data = _linear_tube_loop("fast")
    prev = np.zeros(3)
    for k, (_, u_prev, st) in enumerate(loop):
        assert st.fallback == "none", (k, st.status)
        np.testing.assert_allclose(u_prev, prev, atol=0)
        assert np.all(np.abs(st.u_nom - prev) <= data.rate_limit * (1 + 1e-9) + 1e-12), k
        prev = st.u_nom


def test_without_rate_limit_the_increment_is_not_bounded_and_the_qp_is_unchanged():
    ctrl = _tube(_data())
    assert ctrl.qp.previous_input is None and not ctrl.qp.has_rate_limit
    st = ctrl.command(X0)
    assert np.any(np.abs(st.u_nom) > DU)  # |v_0| exceeds the rate limit here


def test_bad_rate_limit_is_a_clear_error():
    with pytest.raises(ValueError, match="rate_limit"):
        rate_vector([1.0, 2.0], 3)
    with pytest.raises(ValueError, match="rate_limit"):
        rate_vector(-np.ones(3), 3)
    with pytest.raises(ValueError, match="rate_limit"):
        rate_vector([1.0, np.inf, 1.0], 3)
