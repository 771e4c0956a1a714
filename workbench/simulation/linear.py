"""The linear plant x⁺ = Ax + Bu on a stack of runs, and the tube-law run of it through the actuator
channel in lifted error coordinates; both step through the one time loop (``engine.run_lockstep``).

``BatchedLinearPlant`` is what the engine steps: one call on R stacked states,
X⁺ = X Aᵀ + U Bᵀ, or x⁺ = A x + B u on one state. An additive disturbance is the run's own
(added in ``advance``), so the plant holds no random stream.

``tube_run_through_channel`` lives here, not beside the lifted model in ``workbench.delay.lifted``,
because it is a time loop: ``delay`` sits below ``simulation`` in the pipeline
(``tests/tools/test_architecture.py``) and may not import the engine.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar, Mapping

import numpy as np

from ..delay.channel import ActuatorChannel
from ..delay.lifted import error_state
from .engine import run_lockstep


@dataclass(frozen=True, eq=False)
class BatchedLinearPlant:
    """x⁺ = A x + B u for one state (n,), X⁺ = X Aᵀ + U Bᵀ for a stack (R, n); Ts is not used.

    The two forms are today's expressions of the loops that use this plant, kept so their floats
    stay bit for bit: a stack of R ≥ 2 rows is one matrix product (BLAS gemm), which rounds
    differently from R products A x (gemv) in the last bits; a stack of one row is routed by
    numpy's matmul to the same gemv as A @ x, so it equals the per-state step exactly
    (``tests/tools/test_lifted_engine.py`` checks both facts).
    """

    A: np.ndarray
    B: np.ndarray
    batched: ClassVar[bool] = True
    n: int = field(init=False)
    m: int = field(init=False)

    def __post_init__(self) -> None:
        # np.asarray, no copy: the arrays keep the layout the caller's products used
        A, B = np.asarray(self.A, float), np.asarray(self.B, float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"BatchedLinearPlant: A must be square (n, n), got shape {A.shape}")
        if B.ndim != 2 or B.shape[0] != A.shape[0]:
            raise ValueError(f"BatchedLinearPlant: B must be (n, m) with n = {A.shape[0]}, got shape {B.shape}")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "n", A.shape[0])
        object.__setattr__(self, "m", B.shape[1])

    def step(self, x: np.ndarray, u: np.ndarray, Ts: float = 1.0) -> np.ndarray:
        """A x + B u for x (n,), u (m,); X Aᵀ + U Bᵀ for X (R, n), U (R, m)."""
        x, u = np.asarray(x, float), np.asarray(u, float)
        if x.ndim == 1:
            return self.A @ x + self.B @ u
        return x @ self.A.T + u @ self.B.T


@dataclass(frozen=True)
class LiftedTubeRun:
    """A tube-law run on the linear plant through the real channel, in lifted error coordinates."""

    x: np.ndarray        # (T+1, n) plant states
    z: np.ndarray        # (T+1, n) nominal states
    eta: np.ndarray      # (T+1, N) lifted error states η_k (the channel's buffer, measured)
    sigma: np.ndarray    # (T,) applied ages σ_k from the channel
    applied: np.ndarray  # (T, m) inputs the plant received


class _TubeLawRun:
    """One run of ``tube_run_through_channel`` as an ``engine.Run`` (x of shape (n,))."""

    done = False

    def __init__(self, plant: BatchedLinearPlant, K: np.ndarray, v: np.ndarray, channel: ActuatorChannel,
                 d_max: int, x0: np.ndarray, w: np.ndarray | None) -> None:
        self.plant, self.K, self.v, self.channel, self.d_max, self.w = plant, K, v, channel, int(d_max), w
        self.steps = len(v)
        self.x, self.z = x0, x0.copy()
        self.X, self.Z = [self.x.copy()], [self.z.copy()]
        self.H: list[np.ndarray] = []
        self.S: list[int] = []
        self.U: list[np.ndarray] = []

    def eta(self, k: int, v_k: np.ndarray) -> np.ndarray:
        """η_k from the channel's buffer: only c_{k−d̄} … c_{k−1} are read."""
        buffer: Mapping[int, np.ndarray] = {j: self.channel.issued(j) for j in range(max(k - self.d_max, 0), k)}
        return error_state(self.x - self.z, buffer, k, v_k, self.d_max)

    def command(self, k: int) -> np.ndarray:
        """c_k = v_k − K(x_k − z_k) into the channel; the plant gets the newest arrived command."""
        self.H.append(self.eta(k, self.v[k]))
        u, a = self.channel.push(self.v[k] - self.K @ (self.x - self.z))
        self.S.append(k - a)
        self.U.append(u)
        return u

    def advance(self, k: int, x_next: np.ndarray) -> None:
        """x_{k+1} = A x_k + B u_k + w_k, z_{k+1} = A z_k + B v_k."""
        self.x = x_next + (0.0 if self.w is None else self.w[k])
        self.z = self.plant.step(self.z, self.v[k])
        self.X.append(self.x.copy())
        self.Z.append(self.z.copy())


def tube_run_through_channel(A, B, K, v: np.ndarray, delays: np.ndarray, d_max: int,
                             x0=None, w: np.ndarray | None = None) -> LiftedTubeRun:
    """Linear plant x⁺ = Ax + Bu + w under c_k = v_k − K(x_k − z_k), z⁺ = Az + Bv, through
    ``delay.ActuatorChannel``; η_k read off the channel's own buffer (``delay.lifted.error_state``).

    The lifted model of the same run is η_{k+1} = A_{σ_k} η_k + F Δv_{k+1}
    (``workbench.delay.lifted.lifted_error_modes``), exact for w = 0.
    """
    plant = BatchedLinearPlant(A, B)
    K = np.asarray(K, float)
    v = np.asarray(v, float)
    T = len(v)
    channel = ActuatorChannel(np.asarray(delays, int)[:T], nu=plant.m)
    x0 = np.zeros(plant.n) if x0 is None else np.asarray(x0, float).copy()
    run = _TubeLawRun(plant, K, v, channel, d_max, x0, w)
    run_lockstep(plant, [run], 1.0)
    # η_T needs v_T; with v_T := v_{T−1} (Δv_T = 0) it is the successor of η_{T−1}
    run.H.append(run.eta(T, v[-1]))
    return LiftedTubeRun(np.array(run.X), np.array(run.Z), np.array(run.H), np.array(run.S), np.array(run.U))


__all__ = ["BatchedLinearPlant", "LiftedTubeRun", "tube_run_through_channel"]
