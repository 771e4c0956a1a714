"""The rate-limited tube loop and its checks, shared by the generic and the paper's rate-limit
tests (not a test module): |v_k − v_{k−1}| ≤ du (v_{−1} = 0) on every nominal input, and the fast
path's QP from the same (x_nom, v_prev) at the same optimum."""

from __future__ import annotations

import numpy as np
import pytest


def record_tube_loop(ctrl, A: np.ndarray, B: np.ndarray, x0: np.ndarray, steps: int) -> list:
    """Run x⁺ = Ax + Bu under ``ctrl`` from x0: per step (x_nom, the backend's v_prev, the step)."""
    x = np.array(x0, float)
    out = []
    for _ in range(steps):
        x_nom = ctrl.x_nom.copy() if ctrl.x_nom is not None else x.copy()
        u_prev = ctrl.qp.previous_input  # the backend's u_prev, whichever it is
        st = ctrl.command(x)
        out.append((x_nom, u_prev, st))
        x = A @ x + B @ st.u
    return out


def assert_rate_limit_holds_and_fast_agrees(loop: list, fast, du: np.ndarray) -> None:
    """Every nominal increment of a cvxpy loop within du (binding at least once); the fast path
    (DAQP with the rate rows) from the same x_nom and v_prev at the same objective (to 1e-7, never
    worse), the same first input (to Clarabel's accuracy) and a rate-feasible plan."""
    prev = np.zeros(len(du))  # v_{-1} = 0: the first increment is v_0 itself
    active = 0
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
        # objectives to 1e-7 (as the fast path's other tests); inputs to Clarabel's accuracy on
        # these constrained solves (~3e-7 relative seen on the paper's); DAQP's exact active-set
        # point is never worse than the interior-point one
        assert r.objective == pytest.approx(st.objective, rel=1e-7)
        assert r.objective <= st.objective * (1 + 1e-9)
        np.testing.assert_allclose(r.u, st.u_nom, rtol=1e-5, atol=1e-7)
        dU = np.abs(np.diff(np.vstack([u_prev, r.u_pred]), axis=0))
        assert np.all(dU <= du * (1 + 1e-9) + 1e-12)
        prev = st.u_nom
    assert active > 0, "the rate limit never binds: the test does not test it"
