"""The lifted switched model of the actuator channel against the channel simulation itself."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.delay.channel import ActuatorChannel, applied_indices, delay_schedule
from workbench.delay.lifted import (admissible, admissible_successors, applied_ages, error_state,
    lifted_error_modes, lifted_open_loop, simulate_lifted)
from workbench.simulation.linear import tube_run_through_channel


def _system(rng, n=4, m=2):
    A = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    K = 0.2 * rng.standard_normal((m, n))
    return A, B, K


def _channel_states(A, B, x0, commands, delays):
    ch = ActuatorChannel(delays, nu=B.shape[1])
    x, out, idx = np.array(x0, float), [np.array(x0, float)], []
    for c in commands:
        u, a = ch.push(c)
        idx.append(a)
        x = A @ x + B @ u
        out.append(x.copy())
    return np.array(out), np.array(idx)


@pytest.mark.parametrize("d_max", [0, 1, 2, 3, 5])
def test_open_loop_lift_equals_the_channel_on_random_delays(d_max):
    rng = np.random.default_rng(d_max)
    A, B, _ = _system(rng)
    T = 60
    for trial in range(20):
        delays = rng.integers(0, d_max + 1, T)
        commands = rng.standard_normal((T, B.shape[1]))
        x0 = rng.standard_normal(A.shape[0])
        X_ch, a = _channel_states(A, B, x0, commands, delays)
        sigma = applied_ages(delays)
        assert np.array_equal(np.arange(T) - a, sigma)
        assert admissible(sigma, d_max)
        X_lift = simulate_lifted(A, B, x0, commands, sigma, d_max)
        scale = max(1.0, np.abs(X_ch).max())
        assert np.abs(X_lift - X_ch).max() <= 1e-12 * scale


def test_out_of_order_arrivals_are_covered():
    # d = 3 then 0 twice: c_2 overtakes c_0 and c_1, which are never applied; then hold
    delays = np.array([0, 0, 0, 3, 0, 3, 3, 3, 0, 2, 1, 0])
    a = applied_indices(delays)
    assert list(a) == [0, 1, 2, 2, 4, 4, 4, 4, 8, 8, 9, 11]
    sigma = applied_ages(delays)
    assert list(sigma) == [0, 0, 0, 1, 0, 1, 2, 3, 0, 1, 1, 0]
    rng = np.random.default_rng(7)
    A, B, _ = _system(rng)
    c = rng.standard_normal((len(delays), B.shape[1]))
    X_ch, _ = _channel_states(A, B, np.zeros(A.shape[0]), c, delays)
    assert np.allclose(simulate_lifted(A, B, np.zeros(A.shape[0]), c, sigma, 3), X_ch, rtol=0, atol=1e-12)
    # random schedules drop commands: some issue indices are skipped
    d = delay_schedule("random", 200, d_max=3, seed=1)
    assert len(set(range(200)) - set(applied_indices(d))) > 0


def test_the_switching_rule_is_exactly_the_channels():
    for seed in range(50):
        d = np.random.default_rng(seed).integers(0, 4, 40)
        s = applied_ages(d)
        assert admissible(s, 3)
        assert all(s[k] in admissible_successors(s[k - 1] if k else 0, 3) for k in range(len(s)))
    # every admissible sequence is realised with d_k = σ_k
    rng = np.random.default_rng(3)
    s, seq = 0, []
    for _ in range(100):
        s = int(rng.choice(list(admissible_successors(s, 3))))
        seq.append(s)
    assert np.array_equal(applied_ages(np.array(seq)), seq)
    assert not admissible(np.array([0, 2]), 3) and not admissible(np.array([4]), 3)


@pytest.mark.parametrize("d_max", [1, 3])
def test_error_lift_under_the_tube_law_equals_the_channel(d_max):
    rng = np.random.default_rng(10 + d_max)
    A, B, K = _system(rng)
    modes, F = lifted_error_modes(A, B, K, d_max)
    T = 50
    for trial in range(10):
        delays = rng.integers(0, d_max + 1, T)
        v = np.cumsum(rng.uniform(-1, 1, (T, B.shape[1])), axis=0)
        run = tube_run_through_channel(A, B, K, v, delays, d_max, x0=rng.standard_normal(A.shape[0]))
        assert np.array_equal(run.sigma, applied_ages(delays))
        dv = np.vstack([np.diff(v, axis=0), np.zeros((1, B.shape[1]))])  # Δv_{k+1}; Δv_T := 0
        eta = run.eta[0].copy()
        for k in range(T):
            eta = modes[run.sigma[k]] @ eta + F @ dv[k]
            ref = run.eta[k + 1]
            assert np.abs(eta - ref).max() <= 1e-12 * max(1.0, np.abs(ref).max())
        # e_k is the plant-minus-nominal state
        assert np.allclose(run.eta[:, :A.shape[0]], run.x - run.z, rtol=0, atol=1e-12)


def test_the_error_lift_starts_at_zero_with_v_minus_one_zero():
    # η_{−1} = 0 and Δv_0 = v_0: η_0 = F v_0 (buffer of zero commands minus v_0)
    rng = np.random.default_rng(4)
    A, B, K = _system(rng)
    modes, F = lifted_error_modes(A, B, K, 2)
    v0 = rng.standard_normal(B.shape[1])
    assert np.allclose(error_state(np.zeros(A.shape[0]), [], 0, v0, 2), F @ v0)
    As, Bs = lifted_open_loop(A, B, 2)
    assert len(As) == 3 and As[0].shape == (A.shape[0] + 2 * B.shape[1],) * 2
