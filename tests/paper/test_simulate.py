"""Closed loop on the nonlinear plant: determinism, bounds, predictor, surviving infeasibility."""

import numpy as np
import pandas as pd
import pytest

from workbench.paper.scenario import Scenario
from workbench.sets import Box, Ellipsoid, Zonotope
from workbench.paper.simulate import SimOptions, simulate
from workbench.spacecraft.state import INPUT_NAMES, STATE_NAMES

SHORT = 25  # steps: enough for the transient, keeps each run well under a second


@pytest.mark.slow
def test_frame_layout():
    r = simulate(Scenario(), steps=3)
    f = r.frame
    assert len(f) == 4 and list(f["time"]) == [0.0, 2.0, 4.0, 6.0]
    for name in STATE_NAMES:
        assert name in f and "nom_" + name in f
    for name in INPUT_NAMES:
        assert "cmd_" + name in f and "u_" + name in f
    for col in ("delay", "status", "solve_time", "fallback", "contained"):
        assert col in f
    np.testing.assert_array_equal(r.states()[0], Scenario().x0)


@pytest.mark.slow
def test_bit_for_bit_deterministic_for_scenario_and_seed():
    s = Scenario(seed=7)
    opts = SimOptions(controller="tube", delay_schedule="random", disturbance_box=(0.01,) * 12,
                      steps=SHORT)
    a, b = simulate(s, opts), simulate(s, opts)
    cols = [c for c in a.frame.columns if c != "solve_time"]  # wall clock is the one exception
    pd.testing.assert_frame_equal(a.frame[cols], b.frame[cols], check_exact=True)
    c = simulate(s.replace(seed=8), opts)
    assert not np.array_equal(a.frame["delay"], c.frame["delay"])


@pytest.mark.slow
def test_tight_input_bound_is_never_exceeded_in_closed_loop():
    u_max = np.array([1.0, 1.0, 1.0, 0.02, 0.02, 0.02])
    s = Scenario(u_min=tuple(-u_max), u_max=tuple(u_max))
    r = simulate(s, delay_schedule="constant", steps=SHORT)
    U = r.frame[["u_" + n for n in INPUT_NAMES]].to_numpy()[:-1]
    assert np.all(np.abs(U) <= u_max * (1 + 1e-7))
    assert np.isclose(np.abs(U[:, 0]).max(), 1.0, atol=1e-6)  # the bound is really active
    assert r.metrics["input_violations"] == 0 and r.metrics["failed_solves"] == 0


def test_actuator_delay_applies_the_command_issued_d_steps_earlier():
    r = simulate(Scenario(), delay_schedule="constant", steps=10)
    f = r.frame.iloc[:-1]
    cmd = f[["cmd_" + n for n in INPUT_NAMES]].to_numpy()
    app = f[["u_" + n for n in INPUT_NAMES]].to_numpy()
    np.testing.assert_array_equal(app[:2], 0.0)
    np.testing.assert_array_equal(app[2:], cmd[:-2])


@pytest.mark.slow
def test_measurement_delay_with_exact_predictor_recovers_the_delay_free_loop():
    """Timestamped measurements + the plant as predictor reconstruct x_k exactly."""
    s = Scenario(delay_channel="measurement")
    free = simulate(s, delay_schedule="none", steps=SHORT)
    late = simulate(s, delay_schedule="random", predictor="nonlinear", steps=SHORT)
    blind = simulate(s, delay_schedule="random", steps=SHORT)
    assert late.frame["measured_index"].lt(late.frame["step"]).iloc[:-1].any()
    np.testing.assert_allclose(late.states(), free.states(), rtol=0, atol=1e-9)
    assert np.abs(blind.states() - free.states()).max() > 1e-3


@pytest.mark.slow
def test_actuator_predictor_is_exact_for_a_matching_constant_delay():
    """With d̂ = d and the plant as model, the command is computed for the state it meets."""
    s = Scenario()
    r = simulate(s, delay_schedule="constant", predictor="nonlinear", steps=SHORT)
    f = r.frame
    # nominal MPC records x_nom = x̂_k, the predicted state at k + d
    x_hat = f[["nom_" + n for n in STATE_NAMES]].to_numpy()[:SHORT - 2]
    x_true = r.states()[2:SHORT]
    np.testing.assert_allclose(x_hat, x_true, atol=1e-9)


@pytest.mark.slow
def test_forced_infeasibility_is_survived_recorded_and_reported():
    margins = (199.0,) * 3 + (0.0,) * 9  # tightened |p| <= 1 m: infeasible from p0 = -50 m
    r = simulate(Scenario(), controller="tube", x_tighten=margins, steps=SHORT)
    f = r.frame.iloc[:-1]
    assert f["status"].str.contains("infeasible").all()
    assert (f["fallback"] == "ancillary-clipped").all()
    assert r.metrics["failed_solves"] == SHORT and r.metrics["fallback_steps"] == SHORT
    assert np.all(np.isfinite(r.states()))
    assert np.linalg.norm(r.states()[-1, :3]) < np.linalg.norm(r.states()[0, :3])  # still converging


def test_shifted_plan_fallback_after_a_later_failure():
    # a position box that the plan leaves only later: first solves succeed, then tighten to fail
    from workbench.paper.controllers import build_controller

    s = Scenario()
    ctrl = build_controller(s, kind="nominal")
    x = np.array(s.x0)
    first = ctrl.command(x)
    ctrl.qp.set_bounds(x_min=np.r_[-np.ones(3), s.x_min[3:]], x_max=np.r_[np.ones(3), s.x_max[3:]])
    second = ctrl.command(x)
    assert first.fallback == "none" and second.fallback == "shifted-plan"
    np.testing.assert_allclose(second.u, ctrl.plan.u_pred[1])


@pytest.mark.parametrize("W", [Box.symmetric(np.array([1.0, 2.0])),
                               Zonotope(G=np.array([[1.0, 0.5], [0.0, 1.0]])),
                               Ellipsoid(Q=np.diag([4.0, 1.0]))])
def test_disturbance_samples_lie_in_the_set(W):
    rng = np.random.default_rng(0)
    for mode in ("uniform", "extreme"):
        pts = W.sample(200, rng, mode)
        assert np.all(W.contains(pts, tol=1e-9))
    if not isinstance(W, Zonotope):  # a zonotope's ±1 generator corners can be interior points
        boundary = W.sample(50, rng, "extreme")
        np.testing.assert_allclose(W.gauge(boundary), 1.0, atol=1e-9)


def test_bad_options_are_clear_errors():
    with pytest.raises(ValueError, match="controller"):
        SimOptions(controller="robust")
    with pytest.raises(ValueError, match="x_tighten"):
        SimOptions(x_tighten=(1.0, 2.0))
    with pytest.raises(ValueError, match="no field"):
        simulate(Scenario(), controler="tube", steps=2)
    with pytest.raises(ValueError, match="exceeds"):
        simulate(Scenario(), controller="tube", u_tighten=(25.0,) * 6, steps=2)


@pytest.mark.slow
def test_lockstep_runs_equal_single_runs():
    """simulate_many batches only the plant step; every run equals its own simulate()."""
    from workbench.paper.simulate import simulate_many

    s = Scenario()
    opts = [SimOptions(delay_schedule="random", steps=12),
            SimOptions(controller="tube", ancillary_q_scale=5.0, delay_schedule="alternating",
                       steps=12),
            SimOptions(delay_schedule="constant", disturbance_box=(0.01,) * 12, steps=8)]
    for many, o in zip(simulate_many(s, opts), opts):
        single = simulate(s, o)
        assert len(many.frame) == len(single.frame)
        np.testing.assert_allclose(many.states(), single.states(), rtol=0, atol=1e-12)


def _tightened(s, E, K) -> dict:
    """X ⊖ E, U ⊖ (−K)E of the scenario's boxes: what a tube run's QP bounds are."""
    from workbench.control.tightening import tighten_boxes

    t = tighten_boxes(s.x_min, s.x_max, s.u_min, s.u_max, K, E)
    return {k: np.array(getattr(t, k)) for k in ("x_min", "x_max", "u_min", "u_max")}


def test_tightened_bounds_closed_form_for_a_box():
    s = Scenario()
    r = np.linspace(0.01, 0.12, 12)
    K = np.random.default_rng(1).standard_normal((6, 12))
    b = _tightened(s, Box.symmetric(r), K)
    np.testing.assert_allclose(b["x_max"], np.array(s.x_max) - r)
    np.testing.assert_allclose(b["x_min"], np.array(s.x_min) + r)
    # h_E(K^T e_j) for a box of radius r is Σ_i |K_ji| r_i
    np.testing.assert_allclose(b["u_max"], np.array(s.u_max) - np.abs(K) @ r)
    np.testing.assert_allclose(b["u_min"], np.array(s.u_min) + np.abs(K) @ r)
    with pytest.raises(ValueError, match="empty after tightening"):
        _tightened(s, Box.symmetric(np.full(12, 100.0)), K)


@pytest.mark.slow
def test_certificate_tube_records_containment():
    from workbench.paper.tube_policy import tube_for

    tube = tube_for(Scenario(), "lyapunov-covariance", "delay-induced", require_proved=False)
    r = simulate(Scenario(), controller="tube", tube=tube, delay_schedule="random", steps=10)
    c = r.frame["contained"].to_numpy()[:-1]
    assert np.all(np.isin(c, [0.0, 1.0])) and r.metrics["contained_fraction"] == c.mean()
    assert "lyapunov-covariance" in r.notes[0] and "delay-induced" in r.notes[0]
    with pytest.raises(ValueError, match="certificate"):
        tube_for(Scenario(), "hope")
    with pytest.raises(TypeError, match="SimOptions.tube must be a workbench.control.TubeDesign"):
        SimOptions(controller="tube", tube="mrpi-eps")  # a name is not a tube
