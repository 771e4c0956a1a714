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

import math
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
        if self.J.shape != (3, 3) or self.r_off.shape != (3,):
            raise ValueError("Plant: J must be 3x3 and r_off a 3-vector")
        object.__setattr__(self, "_J_inv", np.linalg.inv(self.J))
        # plain floats for the per-component right-hand side
        object.__setattr__(self, "_J_rows", tuple(tuple(map(float, r)) for r in self.J))
        object.__setattr__(self, "_J_inv_rows", tuple(tuple(map(float, r)) for r in self._J_inv))
        object.__setattr__(self, "_r_off", tuple(map(float, self.r_off)))

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> "Plant":
        return cls(mass=scenario.mass, J=np.array(scenario.inertia), r_off=np.array(scenario.r_off),
                   substeps=scenario.substeps)

    def _rhs(self, s: list, F: tuple, T_in: tuple) -> list:
        """f(x, u) on the 12 state components (floats, or arrays for a batch).

        Written out by component so that one formula serves a single state (plain floats,
        no per-call NumPy overhead) and a batch (each component an array) alike.
        ``T_in`` is τ + r_off × F, constant over a sample.
        """
        _, _, _, vx, vy, vz, ph, th, ps, wx, wy, wz = s
        if isinstance(ph, float):
            cf, sf, ct, st, cp, sp = (math.cos(ph), math.sin(ph), math.cos(th), math.sin(th),
                                      math.cos(ps), math.sin(ps))
        else:
            cf, sf, ct, st, cp, sp = np.cos(ph), np.sin(ph), np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
        Fx, Fy, Fz = F
        m = self.mass
        (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = self._J_rows
        (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = self._J_inv_rows
        tt = st / ct
        hx = j00 * wx + j01 * wy + j02 * wz
        hy = j10 * wx + j11 * wy + j12 * wz
        hz = j20 * wx + j21 * wy + j22 * wz
        mx = T_in[0] - (wy * hz - wz * hy)  # − ω × Jω
        my = T_in[1] - (wz * hx - wx * hz)
        mz = T_in[2] - (wx * hy - wy * hx)
        return [
            vx, vy, vz,
            ((cp * ct) * Fx + (cp * st * sf - sp * cf) * Fy + (cp * st * cf + sp * sf) * Fz) / m,
            ((sp * ct) * Fx + (sp * st * sf + cp * cf) * Fy + (sp * st * cf - cp * sf) * Fz) / m,
            (-st * Fx + (ct * sf) * Fy + (ct * cf) * Fz) / m,
            wx + sf * tt * wy + cf * tt * wz,
            cf * wy - sf * wz,
            (sf * wy + cf * wz) / ct,
            i00 * mx + i01 * my + i02 * mz,
            i10 * mx + i11 * my + i12 * mz,
            i20 * mx + i21 * my + i22 * mz,
        ]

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
        rx, ry, rz = self._r_off
        T_in = (uu[3] + (ry * F[2] - rz * F[1]), uu[4] + (rz * F[0] - rx * F[2]),
                uu[5] + (rx * F[1] - ry * F[0]))
        return s, F, T_in, shape

    def deriv(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ẋ = f(x, u) for states of shape (..., 12) and inputs broadcastable to (..., 6)."""
        s, F, T_in, shape = self._components(x, u)
        return np.stack(np.broadcast_arrays(*self._rhs(s, F, T_in)), axis=-1) if shape \
            else np.array(self._rhs(s, F, T_in))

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
        f = self._rhs
        if not shape:
            for _ in range(n):
                k1 = f(s, F, T_in)
                k2 = f([a + 0.5 * h * b for a, b in zip(s, k1)], F, T_in)
                k3 = f([a + 0.5 * h * b for a, b in zip(s, k2)], F, T_in)
                k4 = f([a + h * b for a, b in zip(s, k3)], F, T_in)
                s = [a + (h / 6.0) * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
                     for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
            return np.array(s)
        # A batch: the 12 components are the rows of one array, so that each RK4 combination is
        # one NumPy operation instead of twelve. Element by element it is the arithmetic of the
        # loop above (0.5 * h * b is (0.5 * h) * b there too), so the result is the same bits.
        S = np.stack(np.broadcast_arrays(*s))
        half, sixth = 0.5 * h, h / 6.0

        def g(rows):  # every component has the batch's shape here
            return np.array(f(rows, F, T_in))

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
