"""The batched actuator channel is R scalar channels in lockstep, bit for bit."""

import numpy as np
import pytest

from workbench.delay.channel import ActuatorChannel, BatchedActuatorChannel, applied_indices


def test_batched_channel_equals_one_channel_per_run():
    rng = np.random.default_rng(0)
    R, T, m, d_max = 7, 30, 3, 3
    D = rng.integers(0, d_max + 1, (T, R))
    C = rng.standard_normal((T, R, m))
    batch = BatchedActuatorChannel(R, m, T, history=d_max)
    singles = [ActuatorChannel(D[:, r], nu=m) for r in range(R)]
    for k in range(T):
        U, A = batch.push(C[k], D[k])
        for r, ch in enumerate(singles):
            u, a = ch.push(C[k, r])
            assert a == A[r] and u.tobytes() == U[r].tobytes()
    for r in range(R):  # the closed form a_k = max_{j ≤ k}(j − d_j), clipped at −1
        np.testing.assert_array_equal(
            [max(-1, max(j - D[j, r] for j in range(k + 1))) for k in range(T)], applied_indices(D[:, r]))
    # out-of-order arrivals: a push whose own command is older than the one in force
    late = sum(int(np.sum(k - D[k] < np.array([applied_indices(D[:, r])[k - 1] if k else -1
                                                 for r in range(R)]))) for k in range(T))
    assert batch.out_of_order == late


def test_issued_reads_zeros_before_the_first_command_and_refuses_the_future():
    ch = BatchedActuatorChannel(2, 1, 3, history=2)
    ch.push(np.ones((2, 1)), np.array([0, 2]))
    np.testing.assert_array_equal(ch.issued(-2), 0.0)
    np.testing.assert_array_equal(ch.issued(0), 1.0)
    with pytest.raises(ValueError, match="outside"):
        ch.issued(1)
    with pytest.raises(ValueError, match="outside"):
        ch.issued(-3)


def test_nothing_arrived_applies_zero():
    ch = BatchedActuatorChannel(2, 2, 2)
    U, A = ch.push(np.full((2, 2), 5.0), np.array([1, 0]))
    np.testing.assert_array_equal(A, [-1, 0])
    np.testing.assert_array_equal(U, [[0.0, 0.0], [5.0, 5.0]])
    ch.push(np.full((2, 2), 6.0), np.array([1, 1]))
    with pytest.raises(ValueError, match="past the end"):
        ch.push(np.zeros((2, 2)), np.array([0, 0]))
