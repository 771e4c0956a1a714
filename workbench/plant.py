"""Nonlinear rigid-body 6-DOF chaser, eqs. (1)–(4) of the paper.

    ṗ = v,   v̇ = R(Θ) F / m,   Θ̇ = T(Θ) ω,   ω̇ = J⁻¹(τ + r_off × F − ω × Jω)

with R(Θ) = Rz(ψ) Ry(θ) Rx(φ) (ZYX, body to LVLH) and T(Θ) the matching Euler-rate map.
The LVLH frame is treated as inertial (no Clohessy–Wiltshire terms), as in the paper.

Integration: fixed-step RK4 with ``substeps`` steps per sample and the input held (ZOH).
A fixed step makes the sampled map a smooth, deterministic function of (x, u), which the
finite-difference Jacobians need (an adaptive solver's step selection makes them noisy),
and it vectorises over any number of initial states for Monte Carlo runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scenario import Scenario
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

    def __post_init__(self) -> None:
        object.__setattr__(self, "J", np.array(self.J, dtype=float))
        object.__setattr__(self, "r_off", np.array(self.r_off, dtype=float))
        object.__setattr__(self, "_J_inv", np.linalg.inv(self.J))

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> "Plant":
        return cls(mass=scenario.mass, J=np.array(scenario.inertia), r_off=np.array(scenario.r_off),
                   substeps=scenario.substeps)

    def deriv(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ẋ = f(x, u) for states of shape (..., 12) and inputs broadcastable to (..., 6)."""
        x = np.asarray(x, dtype=float)
        u = np.broadcast_to(np.asarray(u, dtype=float), x.shape[:-1] + (NU,))
        theta, omega = x[..., 6:9], x[..., 9:12]
        F, tau = u[..., 0:3], u[..., 3:6]
        dx = np.empty(np.broadcast_shapes(x.shape, u.shape[:-1] + (NX,)))
        dx[..., 0:3] = x[..., 3:6]
        dx[..., 3:6] = np.einsum("...ij,...j->...i", rotation_matrix(theta), F) / self.mass
        dx[..., 6:9] = np.einsum("...ij,...j->...i", euler_rate_matrix(theta), omega)
        Jw = omega @ self.J.T
        torque = tau + np.cross(self.r_off, F) - np.cross(omega, Jw)
        dx[..., 9:12] = torque @ self._J_inv.T
        return dx

    def step(self, x: np.ndarray, u: np.ndarray, Ts: float, substeps: int | None = None) -> np.ndarray:
        """x(t + Ts) under ZOH input u, by ``substeps`` RK4 steps (4th-order global error)."""
        n = self.substeps if substeps is None else int(substeps)
        h = Ts / n
        x = np.array(x, dtype=float)
        for _ in range(n):
            k1 = self.deriv(x, u)
            k2 = self.deriv(x + 0.5 * h * k1, u)
            k3 = self.deriv(x + 0.5 * h * k2, u)
            k4 = self.deriv(x + h * k3, u)
            x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        return x

    def angular_momentum_inertial(self, x: np.ndarray) -> np.ndarray:
        """H = R(Θ) J ω (kg·m²/s), conserved when no torque acts."""
        x = np.asarray(x, dtype=float)
        return np.einsum("...ij,...j->...i", rotation_matrix(x[..., 6:9]), x[..., 9:12] @ self.J.T)

    def rotational_energy(self, x: np.ndarray) -> np.ndarray:
        """T = ½ ωᵀ J ω (J), conserved when no torque acts."""
        w = np.asarray(x, dtype=float)[..., 9:12]
        return 0.5 * np.einsum("...i,ij,...j->...", w, self.J, w)
