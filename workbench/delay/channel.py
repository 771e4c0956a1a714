"""Delay channel between controller and plant (Sec. II, VIII; docs/paper_reading.md, item 15).

Semantics, one index per sample k:

* **Actuator delay.** The controller issues command c_k at step k. At step k the channel
  delivers the command issued at step k − d_k. The plant applies the *newest* command that
  has arrived so far, i.e. the one with issue index

      a_k = max(a_{k−1}, k − d_k),      a_{−1} = −∞,

  so an older command that arrives after a newer one is discarded (out-of-order arrival),
  a command that is overtaken is never applied, and while nothing has arrived (a_k < 0) the
  plant applies the zero input (the held "last applied" value at start).
* **Measurement delay.** The same rule on the sensor side: the controller at step k sees the
  newest state sample that has arrived, x_{m_k} with m_k = max(m_{k−1}, k − d_k). The initial
  state x_0 is known at k = 0 (it is the manoeuvre's starting point), so m_k ≥ 0 always.

Schedules d_k: 'none' (0), 'constant' (d), 'random' (i.i.d. uniform integers in [0, d̄] from a
seeded ``numpy.random.default_rng``), 'alternating' (the adversarial extremes 0, d̄, 0, d̄, …).
The delay acts only in the simulation of the plant; the prediction model is never edited.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SCHEDULES = ("none", "constant", "random", "alternating")
CHANNELS = ("actuator", "measurement")


def delay_schedule(kind: str, steps: int, *, d_max: int = 3, d_const: int = 2,
                   seed: int = 0) -> np.ndarray:
    """Integer delays d_0 … d_{steps−1} (samples) of the named schedule.

    'random' draws d_k ~ U{0, …, d̄} i.i.d. from ``default_rng(seed)``, so a seed fixes the
    realisation bit for bit; 'alternating' is 0, d̄, 0, d̄, … (the largest possible jumps).
    """
    if kind not in SCHEDULES:
        raise ValueError(f"delay schedule {kind!r} is not one of {list(SCHEDULES)}")
    if int(steps) < 0:
        raise ValueError(f"delay_schedule: steps must be >= 0, got {steps!r}")
    if int(d_max) < 0 or int(d_const) < 0:
        raise ValueError("delay_schedule: d_max and d_const must be >= 0 (delays in samples)")
    n = int(steps)
    if kind == "none":
        return np.zeros(n, dtype=int)
    if kind == "constant":
        return np.full(n, int(d_const), dtype=int)
    if kind == "random":
        return np.random.default_rng(int(seed)).integers(0, int(d_max) + 1, size=n)
    return np.where(np.arange(n) % 2 == 1, int(d_max), 0).astype(int)


def newest_arrived(previous, k, delay):
    """a_k = max(a_{k−1}, k − d_k): the issue index of the newest sample that has arrived by step
    k, given the previous one (the module docstring's rule; −1 or less: nothing yet).

    Works elementwise on arrays (a batch of runs, each with its own d_k): the one statement of
    the rule that every channel, Monte Carlo and lifted run uses.
    """
    if isinstance(previous, (int, np.integer)) and isinstance(delay, (int, np.integer)):
        return max(int(previous), int(k) - int(delay))
    return np.maximum(previous, np.asarray(k) - np.asarray(delay))


def applied_indices(delays: np.ndarray) -> np.ndarray:
    """a_k = max(a_{k−1}, k − d_k): issue index of the command in force at step k (−1: none yet).

    Closed form of the recursion: a_k = max_{j ≤ k} (j − d_j), clipped below at −1.
    """
    d = np.asarray(delays, dtype=int)
    if d.size and d.min() < 0:
        raise ValueError("applied_indices: delays must be >= 0")
    return np.maximum(np.maximum.accumulate(np.arange(d.size) - d), -1)


@dataclass
class ActuatorChannel:
    """Mutable per-run actuator channel: push the command of step k, get the input applied at k.

    ``delays[k]`` is d_k of the module docstring. The channel keeps the issued commands so a
    predictor can read the pending ones (issued but not yet in force).
    """

    delays: np.ndarray
    nu: int = 6

    def __post_init__(self) -> None:
        self.delays = np.asarray(self.delays, dtype=int)
        if self.delays.size and self.delays.min() < 0:
            raise ValueError("ActuatorChannel: delays must be >= 0 (samples)")
        self._issued: list[np.ndarray] = []
        self._applied_index = -1

    @property
    def applied_index(self) -> int:
        """Issue index of the command currently in force (−1 before the first arrival)."""
        return self._applied_index

    def push(self, command: np.ndarray) -> tuple[np.ndarray, int]:
        """Issue c_k (k = number of earlier pushes); returns (applied input u_k, index a_k)."""
        k = len(self._issued)
        if k >= self.delays.size:
            raise ValueError(f"ActuatorChannel: the schedule has {self.delays.size} steps; "
                             f"step {k} is past its end")
        self._issued.append(np.array(command, dtype=float).reshape(self.nu))
        self._applied_index = newest_arrived(self._applied_index, k, int(self.delays[k]))
        if self._applied_index < 0:
            return np.zeros(self.nu), -1
        return self._issued[self._applied_index].copy(), self._applied_index

    def issued(self, j: int) -> np.ndarray:
        """Command issued at step j (zero for j < 0, the input in force before any arrival)."""
        return self._issued[j].copy() if j >= 0 else np.zeros(self.nu)

    def pending_inputs(self, assumed_delay: int) -> np.ndarray:
        """Inputs in force at steps k, …, k+d̂−1 (k = next step) if every future delay is d̂.

        With a_{k+i} = max(a_{k−1}, k+i−d̂) and i < d̂ every index is below k, so these are
        commands already issued: exactly what a predictor can know before it issues c_k, which
        takes effect at k+d̂. Shape (d̂, n_u).
        """
        d_hat = int(assumed_delay)
        if d_hat < 0:
            raise ValueError(f"pending_inputs: assumed_delay must be >= 0, got {assumed_delay!r}")
        k = len(self._issued)
        a, out = self._applied_index, np.zeros((d_hat, self.nu))
        for i in range(d_hat):
            a = newest_arrived(a, k + i, d_hat)
            out[i] = self.issued(a)
        return out


class BatchedActuatorChannel:
    """R actuator channels in lockstep, each with its own delays (the rule of the module
    docstring, ``newest_arrived``, elementwise): push the commands c_k of all runs, get the inputs
    the plants apply and the issue indices a_k. Equals R ``ActuatorChannel``s bit for bit.

    ``steps`` bounds the pushes; ``history`` (≥ 0) is how far back ``issued(j)`` reads zeros
    for j < 0 (a lifted error state needs c_{k−1} … c_{k−d̄}: history = d̄).
    """

    def __init__(self, runs: int, nu: int, steps: int, history: int = 0) -> None:
        if int(runs) < 1 or int(nu) < 1 or int(steps) < 0 or int(history) < 0:
            raise ValueError("BatchedActuatorChannel: runs and nu must be >= 1, steps and history >= 0")
        self.runs, self.nu, self.steps, self.history = int(runs), int(nu), int(steps), int(history)
        # row j + history holds c_j; rows below history are the zero input in force before any arrival
        self._issued = np.zeros((self.steps + self.history + 1, self.runs, self.nu))
        self.applied_index = np.full(self.runs, -1)
        self.out_of_order = 0
        """Pushes whose own command arrived after a newer one (k − d_k < a_{k−1}), summed over runs."""
        self._k = 0
        self._rows = np.arange(self.runs)

    @property
    def k(self) -> int:
        """The step of the next push."""
        return self._k

    def issued(self, j: int) -> np.ndarray:
        """c_j of every run, (R, nu); zero for −history ≤ j < 0."""
        if not -self.history <= j < self._k:
            raise ValueError(f"BatchedActuatorChannel.issued: step {j} is outside "
                             f"[-{self.history}, {self._k - 1}]")
        return self._issued[j + self.history]

    def push(self, commands: np.ndarray, delays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Issue c_k (R, nu) with delays d_k (R,); returns (u_k (R, nu), a_k (R,)): the newest
        arrived command of each run, zero while nothing has arrived (a_k < 0)."""
        k = self._k
        if k >= self.steps:
            raise ValueError(f"BatchedActuatorChannel: {self.steps} steps; step {k} is past the end")
        self._issued[k + self.history] = commands
        self.out_of_order += int(np.sum(k - delays < self.applied_index))
        a = newest_arrived(self.applied_index, k, delays)
        self.applied_index = a
        self._k = k + 1
        applied = self._issued[a + self.history, self._rows]
        return np.where((a >= 0)[:, None], applied, 0.0), a


@dataclass
class MeasurementChannel:
    """Sensor-side delay: feed x_k, get the newest arrived sample x_{m_k} and its index m_k."""

    delays: np.ndarray

    def __post_init__(self) -> None:
        self.delays = np.asarray(self.delays, dtype=int)
        if self.delays.size and self.delays.min() < 0:
            raise ValueError("MeasurementChannel: delays must be >= 0 (samples)")
        self._samples: list[np.ndarray] = []
        self._index = 0

    def push(self, x: np.ndarray) -> tuple[np.ndarray, int]:
        """Record x_k and return (x_{m_k}, m_k) with m_k = max(m_{k−1}, k − d_k, 0)."""
        k = len(self._samples)
        if k >= self.delays.size:
            raise ValueError(f"MeasurementChannel: the schedule has {self.delays.size} steps; "
                             f"step {k} is past its end")
        self._samples.append(np.array(x, dtype=float))
        self._index = max(newest_arrived(self._index, k, int(self.delays[k])), 0)
        return self._samples[self._index].copy(), self._index


__all__ = [
    "ActuatorChannel", "BatchedActuatorChannel", "CHANNELS", "MeasurementChannel", "SCHEDULES", "applied_indices",
    "delay_schedule", "newest_arrived",
]
