"""Metrics against closed forms on hand-made runs."""

import numpy as np
import pandas as pd
import pytest

from workbench.paper.metrics import compute_metrics, entry_time, improvement
from workbench.paper.scenario import Scenario
from workbench.spacecraft.state import INPUT_NAMES, STATE_NAMES


def _frame(X, U, contained=None, status="optimal"):
    T = len(U)
    cols = {"step": np.arange(T + 1), "time": 2.0 * np.arange(T + 1)}
    cols.update({n: X[:, i] for i, n in enumerate(STATE_NAMES)})
    Uf = np.vstack([U, np.full((1, 6), np.nan)])
    cols.update({"u_" + n: Uf[:, i] for i, n in enumerate(INPUT_NAMES)})
    cols["status"] = [status] * T + ["end"]
    cols["fallback"] = ["none"] * T + [""]
    cols["solve_time"] = np.r_[np.full(T, 0.01), np.nan]
    cols["contained"] = np.r_[contained if contained is not None else np.full(T, np.nan), np.nan]
    return pd.DataFrame(cols)


def test_attitude_and_effort_closed_forms():
    T = 4
    X = np.zeros((T + 1, 12))
    X[:, 6] = [0.1, -0.1, 0.1, -0.1, 0.1]   # roll: |0.1| always → RMS = max = 0.1
    X[:, 7] = [0.0, 0.0, 0.0, 0.0, 0.5]     # pitch: one spike → RMS = 0.5/√5
    U = np.zeros((T, 6))
    U[:, 0] = [3.0, 0.0, 0.0, 0.0]
    U[:, 4] = [4.0, 0.0, 0.0, 0.0]          # ‖u_0‖ = 5
    U[:, 1] = [0.0, -7.0, 0.0, 0.0]
    m = compute_metrics(_frame(X, U), Scenario())
    assert m["rms_roll"] == pytest.approx(0.1) and m["max_roll"] == pytest.approx(0.1)
    assert m["rms_pitch"] == pytest.approx(0.5 / np.sqrt(5)) and m["max_pitch"] == 0.5
    assert m["rms_yaw"] == 0.0
    assert m["rms_effort"] == pytest.approx(np.sqrt((25 + 49) / 4))
    assert m["peak_effort"] == pytest.approx(7.0)
    assert m["peak_force"] == 7.0 and m["peak_torque"] == 4.0
    assert m["input_violations"] == 0 and m["failed_solves"] == 0
    assert np.isnan(m["contained_fraction"])


def test_entry_time_enters_and_stays():
    t = np.arange(6) * 2.0
    assert entry_time(t, np.array([9, 2, 9, 2, 2, 2.0]), 3.0) == 6.0   # leaves again at t = 4
    assert entry_time(t, np.array([1, 1, 1, 1, 1, 1.0]), 3.0) == 0.0
    assert np.isnan(entry_time(t, np.array([1, 1, 1, 1, 1, 9.0]), 3.0))


def test_violations_containment_and_steady_state():
    T = 20
    X = np.zeros((T + 1, 12))
    X[:, 0] = np.linspace(10.0, 0.3, T + 1)
    X[3, 3] = 2.5                           # v_x above its 2 m/s bound once, by 0.5
    U = np.zeros((T, 6))
    U[5, 5] = -6.0                          # torque below −5 N·m once, by 1
    m = compute_metrics(_frame(X, U, contained=np.r_[np.ones(15), np.zeros(5)], status="optimal"),
                        Scenario())
    assert m["state_violations"] == 1 and m["max_state_violation"] == pytest.approx(0.5)
    assert m["input_violations"] == 1 and m["max_input_violation"] == pytest.approx(1.0)
    assert m["contained_fraction"] == pytest.approx(0.75)
    # tail = ⌈20/10⌉ = 2 samples: max ‖p‖ over the last two
    assert m["ss_pos_error"] == pytest.approx(X[-2, 0])


def test_improvement_formula():
    assert improvement(0.0306, 0.0234) == pytest.approx(23.53, abs=0.01)
    assert improvement(2.0, 2.0) == 0.0
    assert np.isnan(improvement(0.0, 1.0))
