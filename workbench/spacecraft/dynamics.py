"""The rigid-body right-hand side of eqs. (1)–(4), written once for every number type.

    ṗ = v,   v̇ = R(Θ) F / m,   Θ̇ = T(Θ) ω,   ω̇ = J⁻¹(τ + r_off × F − ω × Jω)

with R(Θ) = Rz(ψ) Ry(θ) Rx(φ) (ZYX, body → LVLH) and T(Θ) the Euler-rate map. ``rhs`` evaluates
it component by component on any type with +, −, ×, ÷: Python floats (one state, no NumPy call
overhead), NumPy arrays (a batch, each component an array), ``Interval`` and ``IntervalDual``
(the proved residual bound). ``NumberOps`` supplies what is not arithmetic: sin, cos and, for
intervals, the evaluation of ω × Jω. ``Plant.step`` and ``rk4_enclosure`` both run ``rk4`` on it,
so the simulated map and the map the residual proof encloses are one formula.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from operator import methodcaller
from typing import Any, Callable

import numpy as np

from ..intervals import Interval

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class RigidBody:
    """Mass m (kg), inertia J and J⁻¹ (kg·m², rows as float tuples), thruster offset r_off (m)."""

    mass: float
    J: tuple[Vec3, Vec3, Vec3]
    J_inv: tuple[Vec3, Vec3, Vec3]
    r_off: Vec3

    @classmethod
    def from_arrays(cls, mass: float, J, r_off) -> "RigidBody":
        J = np.array(J, dtype=float)
        return cls(mass=float(mass), J=_rows(J), J_inv=_rows(np.linalg.inv(J)),
                   r_off=tuple(map(float, np.asarray(r_off, dtype=float))))


def _rows(M) -> tuple:
    return tuple(tuple(map(float, r)) for r in M)


@dataclass(frozen=True)
class NumberOps:
    """The non-arithmetic parts of f for one number type.

    ``gyroscopic(ω, body)``: the three components of ω × Jω, each possibly None for one that is
    identically zero; None here means the cross product ω × (Jω) as written.
    """

    sin: Callable[[Any], Any]
    cos: Callable[[Any], Any]
    gyroscopic: Callable[[tuple, RigidBody], tuple] | None = None


def _gyro_parts(body: RigidBody) -> list[dict[tuple[int, int], list[tuple[float, float]]]]:
    """(ω × Jω)_i = Σ_{a≤b} C^i_ab ω_a ω_b: for each i, the signed J entries summing to C^i_ab.

    (ω × Jω)_x = ω_y (Jω)_z − ω_z (Jω)_y and cyclically.
    """
    J = body.J
    out = []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        terms: dict[tuple[int, int], list[tuple[float, float]]] = {}
        for b in range(3):  # ω_j · J[k][b] ω_b − ω_k · J[j][b] ω_b
            terms.setdefault(tuple(sorted((j, b))), []).append((+1.0, J[k][b]))
            terms.setdefault(tuple(sorted((k, b))), []).append((-1.0, J[j][b]))
        out.append(terms)
    return out


def _exact_zero(parts) -> bool:
    """True when the signed float terms cancel exactly in real arithmetic (pairs v − v)."""
    pos = sorted(v for s, v in parts if s > 0)
    neg = sorted(v for s, v in parts if s < 0)
    return pos == neg


@lru_cache(maxsize=64)
def interval_gyro_coefficients(body: RigidBody) -> tuple[tuple[tuple[tuple[int, int], Interval], ...], ...]:
    """C^i_ab as outward-rounded interval sums of their J entries; exactly-zero ones dropped."""
    out = []
    for terms in _gyro_parts(body):
        coeffs = []
        for key, parts in terms.items():
            acc = Interval(0.0)
            for sign, v in parts:
                acc = acc + Interval(sign * v)
            exact = sum(sg * v for sg, v in parts)
            if all(v == 0.0 for _, v in parts) or (exact == 0.0 and _exact_zero(parts)):
                continue
            coeffs.append((key, acc))
        out.append(tuple(coeffs))
    return tuple(out)


def gyroscopic_quadratic(w: tuple, body: RigidBody) -> tuple:
    """ω × Jω as the quadratic form Σ C^i_ab ω_a ω_b with interval coefficients.

    The same real function as the cross product, expanded so that J's entries cancel before the
    interval evaluation (the cross product's ω_y (Jω)_z − ω_z (Jω)_y would not cancel its terms in
    interval arithmetic): for an isotropic J every coefficient is 0 and the rate dynamics are
    exactly linear. Squares use ``square`` (tighter than ω_a·ω_a).
    """
    gyro = []
    for coeffs in interval_gyro_coefficients(body):
        acc = None
        for (a, b), c in coeffs:
            term = (w[a] * w[b] if a != b else w[a].square()) * c
            acc = term if acc is None else acc + term
        gyro.append(acc)
    return tuple(gyro)


#: One state as Python floats.
FLOAT_OPS = NumberOps(sin=math.sin, cos=math.cos)
#: A batch, each component a NumPy array.
ARRAY_OPS = NumberOps(sin=np.sin, cos=np.cos)
#: ``Interval`` or ``IntervalDual`` components.
INTERVAL_OPS = NumberOps(sin=methodcaller("sin"), cos=methodcaller("cos"), gyroscopic=gyroscopic_quadratic)


def applied_torque(F: tuple, tau: tuple, body: RigidBody) -> tuple:
    """τ + r_off × F by component (constant over a sample under a held input)."""
    rx, ry, rz = body.r_off
    return (tau[0] + (ry * F[2] - rz * F[1]), tau[1] + (rz * F[0] - rx * F[2]),
            tau[2] + (rx * F[1] - ry * F[0]))


def rhs(s, F: tuple, T_in: tuple, body: RigidBody, ops: NumberOps = FLOAT_OPS) -> list:
    """f(x, u) on the 12 state components ``s``; ``F`` the body force, ``T_in`` = τ + r_off × F."""
    _, _, _, vx, vy, vz, ph, th, ps, wx, wy, wz = s
    sin, cos = ops.sin, ops.cos
    cf, sf, ct, st, cp, sp = cos(ph), sin(ph), cos(th), sin(th), cos(ps), sin(ps)
    Fx, Fy, Fz = F
    m = body.mass
    (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = body.J_inv
    tt = st / ct
    if ops.gyroscopic is None:
        (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = body.J
        hx = j00 * wx + j01 * wy + j02 * wz
        hy = j10 * wx + j11 * wy + j12 * wz
        hz = j20 * wx + j21 * wy + j22 * wz
        mx = T_in[0] - (wy * hz - wz * hy)  # − ω × Jω
        my = T_in[1] - (wz * hx - wx * hz)
        mz = T_in[2] - (wx * hy - wy * hx)
    else:
        gx, gy, gz = ops.gyroscopic((wx, wy, wz), body)
        mx = T_in[0] if gx is None else T_in[0] - gx
        my = T_in[1] if gy is None else T_in[1] - gy
        mz = T_in[2] if gz is None else T_in[2] - gz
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


def rk4(s: list, F: tuple, T_in: tuple, body: RigidBody, ops: NumberOps, h: float, n: int) -> list:
    """``n`` classical RK4 steps of size h on the component list ``s``, the input held."""
    half, sixth = 0.5 * h, h / 6.0
    for _ in range(n):
        k1 = rhs(s, F, T_in, body, ops)
        k2 = rhs([a + half * b for a, b in zip(s, k1)], F, T_in, body, ops)
        k3 = rhs([a + half * b for a, b in zip(s, k2)], F, T_in, body, ops)
        k4 = rhs([a + h * b for a, b in zip(s, k3)], F, T_in, body, ops)
        s = [a + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
    return s


__all__ = ["ARRAY_OPS", "FLOAT_OPS", "INTERVAL_OPS", "NumberOps", "RigidBody", "applied_torque",
           "gyroscopic_quadratic", "interval_gyro_coefficients", "rhs", "rk4"]
