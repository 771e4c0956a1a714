"""Delay channel: hand-computed sequences, out-of-order arrival, and properties of the rule."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.delay.channel import (ActuatorChannel, MeasurementChannel, applied_indices,
    delay_schedule)


def _run_actuator(delays):
    """Push commands c_k = (k+1)·e_1 and return the first channel of the applied inputs."""
    ch = ActuatorChannel(np.asarray(delays), nu=2)
    out = [ch.push(np.array([k + 1.0, 0.0]))[0][0] for k in range(len(delays))]
    return np.array(out)


def test_constant_delay_hand_sequence():
    # d = 2: nothing arrives at k = 0, 1 (zero input), then c_{k-2} = k - 1
    np.testing.assert_array_equal(_run_actuator([2] * 6), [0, 0, 1, 2, 3, 4])
    np.testing.assert_array_equal(applied_indices([2] * 6), [-1, -1, 0, 1, 2, 3])


def test_random_schedule_with_seed_hand_sequence():
    d = delay_schedule("random", 12, d_max=3, seed=0)
    # realisation of default_rng(0).integers(0, 4, 12), fixed by the seed
    np.testing.assert_array_equal(d, [3, 2, 2, 1, 1, 0, 0, 0, 0, 3, 2, 3])
    # k - d_k = [-3,-1,0,2,3,5,6,7,8,6,8,8]: c_1 and c_4 are overtaken and never applied,
    # c_6 arrives at k = 9 after c_8 and is discarded
    np.testing.assert_array_equal(applied_indices(d), [-1, -1, 0, 2, 3, 5, 6, 7, 8, 8, 8, 8])
    np.testing.assert_array_equal(_run_actuator(d), [0, 0, 1, 3, 4, 6, 7, 8, 9, 9, 9, 9])
    np.testing.assert_array_equal(delay_schedule("random", 12, d_max=3, seed=0), d)
    assert not np.array_equal(delay_schedule("random", 12, d_max=3, seed=1), d)


def test_out_of_order_arrival_holds_the_newest():
    # k - d_k = [0, 1, -1, 3, 2, 3]: at k=2 nothing new (hold c_1); at k=4 the late c_2 is dropped
    np.testing.assert_array_equal(_run_actuator([0, 0, 3, 0, 2, 2]), [1, 2, 2, 4, 4, 4])


def test_schedules():
    np.testing.assert_array_equal(delay_schedule("none", 4), [0, 0, 0, 0])
    np.testing.assert_array_equal(delay_schedule("constant", 3, d_const=2), [2, 2, 2])
    np.testing.assert_array_equal(delay_schedule("alternating", 5, d_max=3), [0, 3, 0, 3, 0])
    with pytest.raises(ValueError, match="schedule"):
        delay_schedule("sometimes", 4)


def test_measurement_channel_hand_sequence():
    ch = MeasurementChannel(np.array([0, 2, 2, 0, 3]))
    idx = [ch.push(np.array([float(k)]))[1] for k in range(5)]
    # m_k = max(m_{k-1}, k - d_k, 0): x_0 is known at the start
    assert idx == [0, 0, 0, 3, 3]


def test_pending_inputs_are_what_the_plant_will_apply():
    d = 2
    ch = ActuatorChannel(np.full(10, d), nu=1)
    applied = []
    predicted = {}
    for k in range(10):
        predicted[k] = ch.pending_inputs(d)[:, 0]
        applied.append(ch.push(np.array([k + 1.0]))[0][0])
    for k in range(8):
        np.testing.assert_array_equal(predicted[k], applied[k:k + d])


def test_push_past_schedule_is_a_clear_error():
    ch = ActuatorChannel(np.zeros(1, int), nu=1)
    ch.push(np.zeros(1))
    with pytest.raises(ValueError, match="past its end"):
        ch.push(np.zeros(1))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 5), min_size=1, max_size=40))
def test_applied_index_properties(delays):
    d = np.array(delays)
    a = applied_indices(d)
    k = np.arange(d.size)
    assert np.all(np.diff(a) >= 0)                      # never goes back to an older command
    assert np.all(a <= k)                               # causal
    assert np.all((a >= k - d.max()) | (a == -1))       # staleness bounded by d̄
    streamed = _run_actuator(d) - 1                     # c_j has first channel j + 1
    np.testing.assert_array_equal(np.where(a < 0, -1, a), streamed)
