"""Nonlinear rigid-body 6-DOF chaser, eqs. (1)–(4) of the paper.

    ṗ = v,   v̇ = R(Θ) F / m,   Θ̇ = T(Θ) ω,   ω̇ = J⁻¹(τ + r_off × F − ω × Jω)

with R(Θ) = Rz(ψ) Ry(θ) Rx(φ) (ZYX, body to LVLH) and T(Θ) the matching Euler-rate map.
The LVLH frame is treated as inertial (no Clohessy–Wiltshire terms), as in the paper.
f is ``workbench.spacecraft.dynamics.rhs``, the one formula that ``workbench.spacecraft.residual`` also
evaluates in interval arithmetic for the proved residual bound.

Integration: fixed-step RK4 with ``substeps`` steps per sample and the input held (ZOH).
A fixed step makes the sampled map a smooth, deterministic function of (x, u), which the
finite-difference Jacobians need (an adaptive solver's step selection makes them noisy),
and it vectorises over any number of initial states for Monte Carlo runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from .dynamics import ARRAY_OPS, FLOAT_OPS, RigidBody, applied_torque, rhs, rk4
from .state import NU, NX


def rotation_matrix(theta: np.ndarray) -> np.ndarray:
    """R(Θ) = Rz(ψ) Ry(θ) Rx(φ) for Θ = (φ, θ, ψ) (rad); shape (..., 3, 3), body → LVLH."""
    theta = np.asarray(theta, dtype=float)
    cf, ct, cp = np.cos(theta[..., 0]), np.cos(theta[..., 1]), np.cos(theta[..., 2])
    sf, st, sp = np.sin(theta[..., 0]), np.sin(theta[..., 1]), np.sin(theta[..., 2])
    R = np.empty(theta.shape[:-1] + (3, 3))
    R[..., 0, 0] = cp * ct
    R[..., 0, 1] = cp * st * sf - sp * cf
    R[..., 0, 2] = cp * st * cf + sp * sf
    R[..., 1, 0] = sp * ct
    R[..., 1, 1] = sp * st * sf + cp * cf
    R[..., 1, 2] = sp * st * cf - cp * sf
    R[..., 2, 0] = -st
    R[..., 2, 1] = ct * sf
    R[..., 2, 2] = ct * cf
    return R


def euler_rate_matrix(theta: np.ndarray) -> np.ndarray:
    """T(Θ) with Θ̇ = T(Θ) ω for ZYX angles and body rates ω; singular at θ = ±π/2."""
    theta = np.asarray(theta, dtype=float)
    cf, sf = np.cos(theta[..., 0]), np.sin(theta[..., 0])
    ct, tt = np.cos(theta[..., 1]), np.tan(theta[..., 1])
    T = np.zeros(theta.shape[:-1] + (3, 3))
    T[..., 0, 0] = 1.0
    T[..., 0, 1] = sf * tt
    T[..., 0, 2] = cf * tt
    T[..., 1, 1] = cf
    T[..., 1, 2] = -sf
    T[..., 2, 1] = sf / ct
    T[..., 2, 2] = cf / ct
    return T


@dataclass(frozen=True)
class Plant:
    """Rigid-body chaser with mass ``mass`` (kg), inertia ``J`` (kg·m²), thruster offset ``r_off`` (m)."""

    mass: float
    J: np.ndarray
    r_off: np.ndarray
    substeps: int = 20
    #: m, J, J⁻¹ and r_off as floats, the parameters of ``dynamics.rhs`` (derived, not an argument)
    body: RigidBody = field(init=False, repr=False, compare=False)
    #: ``step`` takes a stack of states (R, 12): the engine (``workbench.simulation.engine``) steps
    #: every live run in one call
    batched: ClassVar[bool] = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "J", np.array(self.J, dtype=float))
        object.__setattr__(self, "r_off", np.array(self.r_off, dtype=float))
        if self.J.shape != (3, 3) or self.r_off.shape != (3,):
            raise ValueError("Plant: J must be 3x3 and r_off a 3-vector")
        # plain floats for the per-component right-hand side (workbench.spacecraft.dynamics)
        object.__setattr__(self, "body", RigidBody.from_arrays(self.mass, self.J, self.r_off))

    @classmethod
    def from_scenario(cls, scenario: Any) -> "Plant":
        """The plant of anything with ``mass``, ``inertia``, ``r_off`` and ``substeps`` (the paper's
        ``Scenario``: this layer does not import it)."""
        return cls(mass=scenario.mass, J=np.array(scenario.inertia), r_off=np.array(scenario.r_off),
                   substeps=scenario.substeps)

    def _components(self, x: np.ndarray, u: np.ndarray) -> tuple[list, tuple, tuple, tuple]:
        """Split (x, u) into component lists; floats for one state, arrays for a batch."""
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        if x.shape[-1] != NX or u.shape[-1] != NU:
            raise ValueError(f"Plant: x must end in {NX} and u in {NU} entries, "
                             f"got shapes {x.shape} and {u.shape}")
        shape = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
        if shape == ():
            s, uu = x.tolist(), u.tolist()
        else:
            xb, ub = np.broadcast_to(x, shape + (NX,)), np.broadcast_to(u, shape + (NU,))
            s, uu = [xb[..., i] for i in range(NX)], [ub[..., i] for i in range(NU)]
        F = (uu[0], uu[1], uu[2])
        return s, F, applied_torque(F, (uu[3], uu[4], uu[5]), self.body), shape

    def deriv(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ẋ = f(x, u) for states of shape (..., 12) and inputs broadcastable to (..., 6)."""
        s, F, T_in, shape = self._components(x, u)
        if not shape:
            return np.array(rhs(s, F, T_in, self.body, FLOAT_OPS))
        return np.stack(np.broadcast_arrays(*rhs(s, F, T_in, self.body, ARRAY_OPS)), axis=-1)

    #: Batches of fewer states are stepped one state at a time on plain floats (the same bits,
    #: ``test_batched_step_equals_per_state_step``): one array operation costs ~1 µs whatever
    #: its size, so a handful of closed loops stepped in lockstep is ~5x faster as floats, and
    #: a finite-difference linearisation (37 states) faster as one array.
    PER_STATE_BELOW = 16

    def step(self, x: np.ndarray, u: np.ndarray, Ts: float, substeps: int | None = None) -> np.ndarray:
        """x(t + Ts) under ZOH input u, by ``substeps`` RK4 steps (4th-order global error)."""
        n = self.substeps if substeps is None else int(substeps)
        h = Ts / n
        s, F, T_in, shape = self._components(x, u)
        if shape and math.prod(shape) < self.PER_STATE_BELOW:
            xb = np.broadcast_to(np.asarray(x, float), shape + (NX,)).reshape(-1, NX)
            ub = np.broadcast_to(np.asarray(u, float), shape + (NU,)).reshape(-1, NU)
            return np.stack([self.step(xi, ui, Ts, n) for xi, ui in zip(xb, ub)]).reshape(shape + (NX,))
        if not shape:
            return np.array(rk4(s, F, T_in, self.body, FLOAT_OPS, h, n))
        # A batch: the 12 components are the rows of one array, so that each RK4 combination is
        # one NumPy operation instead of twelve. Element by element it is the arithmetic of
        # ``dynamics.rk4`` (the same constants 0.5·h, h, h/6), so the result is the same bits.
        S = np.stack(np.broadcast_arrays(*s))
        half, sixth = 0.5 * h, h / 6.0
        body = self.body

        def g(rows):  # every component has the batch's shape here
            return np.array(rhs(rows, F, T_in, body, ARRAY_OPS))

        for _ in range(n):
            k1 = g(S)
            k2 = g(S + half * k1)
            k3 = g(S + half * k2)
            k4 = g(S + h * k3)
            S = S + sixth * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return np.ascontiguousarray(np.moveaxis(S, 0, -1))

    def angular_momentum_inertial(self, x: np.ndarray) -> np.ndarray:
        """H = R(Θ) J ω (kg·m²/s), conserved when no torque acts."""
        x = np.asarray(x, dtype=float)
        return np.einsum("...ij,...j->...i", rotation_matrix(x[..., 6:9]), x[..., 9:12] @ self.J.T)

    def rotational_energy(self, x: np.ndarray) -> np.ndarray:
        """T = ½ ωᵀ J ω (J), conserved when no torque acts."""
        w = np.asarray(x, dtype=float)[..., 9:12]
        return 0.5 * np.einsum("...i,ij,...j->...", w, self.J, w)
