"""A proved bound on the one-step linearisation residual of the sampled (RK4) plant map.

With Φ(x, u) the map the simulation applies over one sample (``Plant.step``: ``substeps`` fixed
RK4 steps of eqs. (1)–(4), input held) and the nominal model of ``workbench.paper.linearize``,

    r(x, u) = Φ(x, u) − [A (x − x̄) + B (u − ū) + Φ(x̄, ū)]        (state units: m, m/s, rad, rad/s)

this module proves r(z) ∈ [−r̄, r̄] for every z = (x, u) in a stated box Z = X × U (the region).

Method: interval arithmetic with the mean-value form (Moore, Kearfott & Cloud, *Introduction to
Interval Analysis*, SIAM 2009, §6.1; Neumaier, *Interval Methods for Systems of Equations*, 1990,
§2.3). Z is cut into sub-boxes Z_k with centres ẑ_k. For each component i, the mean-value theorem
on the segment [ẑ_k, z] ⊂ Z_k gives r_i(z) = r_i(ẑ_k) + (∇Φ_i(ξ) − [A B]_i)(z − ẑ_k), hence

    r(Z_k) ⊆ r([ẑ_k]) + (J(Z_k) − [A B]) · [−ρ_k, ρ_k],     ρ_k = half-widths of Z_k,

with J(Z_k) an interval enclosure of the exact Jacobian of the RK4 map over Z_k, computed by
forward-mode automatic differentiation in interval arithmetic through every RK4 stage and
substep (value and 18 tangents per quantity), and r([ẑ_k]) the interval evaluation of the map at
the centre minus the linear model. The linear part is subtracted analytically (through J − A),
not from interval values, so the cancellation Φ(Z) − A Z does not blow up ("wrapping").
r̄ = max over sub-boxes of the magnitude of the enclosure, plus a floating-point allowance.

Assumptions, stated so they can be checked:
  * What is bounded is the RK4 map with the plant's own floating-point constants (h/6, h/2, 1/m
    applied as a division by m, J⁻¹, r_off) evaluated in exact real arithmetic, i.e. the sampled
    map the simulation uses — **not the ODE flow** (no RK4 truncation bound is added). The
    simulation evaluates that map in double precision; its rounding error (a few hundred
    operations of relative error 2⁻⁵³ on quantities of at most |z|∞) is covered by the allowance
    ``FLOAT_ALLOWANCE``·(1 + max|z|), added to every component.
  * Interval arithmetic is outward-rounded: every +, −, ×, ÷ result is widened by one ulp on
    each side (IEEE-754 round-to-nearest has error ≤ ½ ulp); sin and cos from NumPy/libm are
    widened by ``TRIG_ULPS`` ulps (glibc's documented error for sin/cos is ≤ 1 ulp) and clipped
    to [−1, 1]; their extrema inside an interval are detected with a conservative margin.
  * A, B, x̄, ū, Φ(x̄, ū) are the nominal model's float values; the residual is defined with
    them exactly as written above (the finite-difference error of A is part of r, and bounded).
  * The pitch interval must stay inside (−π/2, π/2) (T(Θ) is singular at ±π/2); otherwise the
    bound is refused (``ValueError``).

The sampled estimate (``sampled_residual``) is kept as the check that no sample exceeds the
proved bound and as the measure of how loose the proof is (proved / sampled per component).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from itertools import product
from typing import Any

import numpy as np

from .plant import Plant
from .state import NU, NX

#: ulps of widening on every sin/cos value (libm error ≤ 1 ulp; 4 is a safety factor).
TRIG_ULPS = 4
#: relative allowance for the double-precision evaluation of the map, times (1 + max|z|).
FLOAT_ALLOWANCE = 1e-12
_INF = np.inf


def _down(x):
    return np.nextafter(x, -_INF)


def _up(x):
    return np.nextafter(x, _INF)


class I:
    """An array of intervals [lo, hi] with outward rounding (elementwise, NumPy broadcasting)."""

    __slots__ = ("lo", "hi")
    __array_priority__ = 1000

    def __init__(self, lo, hi=None):
        self.lo = np.asarray(lo, float)
        self.hi = self.lo if hi is None else np.asarray(hi, float)

    # arithmetic --------------------------------------------------------------------------
    def __add__(self, o):
        if isinstance(o, I):
            return I(_down(self.lo + o.lo), _up(self.hi + o.hi))
        return I(_down(self.lo + o), _up(self.hi + o))

    __radd__ = __add__

    def __neg__(self):
        return I(-self.hi, -self.lo)

    def __sub__(self, o):
        if isinstance(o, I):
            return I(_down(self.lo - o.hi), _up(self.hi - o.lo))
        return I(_down(self.lo - o), _up(self.hi - o))

    def __rsub__(self, o):
        return (-self) + o

    def __mul__(self, o):
        if isinstance(o, I):
            a, b, c, d = self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi
            lo = np.minimum(np.minimum(a, b), np.minimum(c, d))
            hi = np.maximum(np.maximum(a, b), np.maximum(c, d))
            return I(_down(lo), _up(hi))
        o = np.asarray(o, float)
        a, b = self.lo * o, self.hi * o
        return I(_down(np.minimum(a, b)), _up(np.maximum(a, b)))

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, I):
            return self * o.recip()
        o = float(o)
        if o == 0:
            raise ZeroDivisionError("interval division by zero")
        a, b = self.lo / o, self.hi / o
        return I(_down(np.minimum(a, b)), _up(np.maximum(a, b)))

    def sq(self):
        a, b = self.lo * self.lo, self.hi * self.hi
        lo = np.where((self.lo <= 0) & (self.hi >= 0), 0.0, _down(np.minimum(a, b)))
        return I(lo, _up(np.maximum(a, b)))

    def recip(self):
        if np.any((self.lo <= 0) & (self.hi >= 0)):
            raise ValueError("interval reciprocal: the interval contains 0")
        return I(_down(1.0 / self.hi), _up(1.0 / self.lo))

    def mag(self):
        return np.maximum(np.abs(self.lo), np.abs(self.hi))

    # elementary functions ----------------------------------------------------------------
    def _trig(self, f, peak: float):
        """f = sin or cos on intervals; ``peak`` is where f = +1 (π/2 for sin, 0 for cos)."""
        lo, hi = self.lo, self.hi
        flo, fhi = f(lo), f(hi)
        vlo, vhi = np.minimum(flo, fhi), np.maximum(flo, fhi)
        for _ in range(TRIG_ULPS):
            vlo, vhi = _down(vlo), _up(vhi)
        two_pi = 2.0 * math.pi
        eps = 1e-9  # conservative margin: an extremum within eps of the interval counts
        # +1 at peak + 2kπ, −1 at peak + π + 2kπ: is some k inside [lo − eps, hi + eps]?
        has_max = np.floor((hi + eps - peak) / two_pi) >= np.ceil((lo - eps - peak) / two_pi)
        has_min = np.floor((hi + eps - peak - math.pi) / two_pi) >= np.ceil((lo - eps - peak - math.pi) / two_pi)
        wide = (hi - lo) >= two_pi
        vhi = np.where(has_max | wide, 1.0, np.minimum(vhi, 1.0))
        vlo = np.where(has_min | wide, -1.0, np.maximum(vlo, -1.0))
        return I(vlo, vhi)

    def sin(self):
        return self._trig(np.sin, 0.5 * math.pi)

    def cos(self):
        return self._trig(np.cos, 0.0)


class D:
    """Interval value with an interval gradient: forward-mode AD in interval arithmetic.

    ``v``: I of shape (n,), ``g``: I of shape (n, nd) (∂/∂z over the nd inputs), or None for a
    constant. Products use d(ab) = a·db + b·da with the interval values, so the gradient is an
    enclosure of the exact Jacobian over the value box.
    """

    __slots__ = ("v", "g")

    def __init__(self, v: I, g: I | None):
        self.v, self.g = v, g

    @staticmethod
    def _gadd(a, b):
        if a is None:
            return b
        if b is None:
            return a
        return a + b

    def __add__(self, o):
        if isinstance(o, D):
            return D(self.v + o.v, self._gadd(self.g, o.g))
        return D(self.v + o, self.g)

    __radd__ = __add__

    def __neg__(self):
        return D(-self.v, None if self.g is None else -self.g)

    def __sub__(self, o):
        if isinstance(o, D):
            return D(self.v - o.v, self._gadd(self.g, None if o.g is None else -o.g))
        return D(self.v - o, self.g)

    def __rsub__(self, o):
        return (-self) + o

    @staticmethod
    def _col(v: I) -> I:
        return I(v.lo[..., None], v.hi[..., None])

    def __mul__(self, o):
        if isinstance(o, D):
            ga = None if self.g is None else self.g * self._col(o.v)
            gb = None if o.g is None else o.g * self._col(self.v)
            return D(self.v * o.v, self._gadd(ga, gb))
        if isinstance(o, I):
            return D(self.v * o, None if self.g is None else self.g * self._col(o))
        return D(self.v * o, None if self.g is None else self.g * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, D):
            return self * o.recip()
        return D(self.v / o, None if self.g is None else self.g / o)

    def sq(self):
        return D(self.v.sq(), None if self.g is None else self.g * self._col(self.v * 2.0))

    def recip(self):
        r = self.v.recip()
        if self.g is None:
            return D(r, None)
        return D(r, -(self.g * self._col(r * r)))

    def sin(self):
        return D(self.v.sin(), None if self.g is None else self.g * self._col(self.v.cos()))

    def cos(self):
        return D(self.v.cos(), None if self.g is None else -(self.g * self._col(self.v.sin())))


def _gyro_coefficients(plant: Plant) -> list[dict[tuple[int, int], I]]:
    """(ω × Jω)_i = Σ_{a≤b} C^i_ab ω_a ω_b, C as outward-rounded interval constants (zeros dropped).

    (ω × Jω)_x = ω_y (Jω)_z − ω_z (Jω)_y and cyclically; C^i_ab collects J entries with signs.
    """
    J = plant._J_rows
    out = []
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        terms: dict[tuple[int, int], list[tuple[float, float]]] = {}
        for b in range(3):  # ω_j · J[k][b] ω_b − ω_k · J[j][b] ω_b
            terms.setdefault(tuple(sorted((j, b))), []).append((+1.0, J[k][b]))
            terms.setdefault(tuple(sorted((k, b))), []).append((-1.0, J[j][b]))
        coeffs = {}
        for key, parts in terms.items():
            acc = I(0.0)
            for sign, v in parts:
                acc = acc + I(sign * v)
            exact = sum(sg * v for sg, v in parts)
            if all(v == 0.0 for _, v in parts) or (exact == 0.0 and _exact_zero(parts)):
                continue
            coeffs[key] = acc
        out.append(coeffs)
    return out


def _exact_zero(parts) -> bool:
    """True when the signed float terms cancel exactly in real arithmetic (pairs v − v)."""
    pos = sorted(v for s, v in parts if s > 0)
    neg = sorted(v for s, v in parts if s < 0)
    return pos == neg


def _rhs(plant: Plant, s: list, F: tuple, T_in: tuple) -> list:
    """``Plant._rhs`` term by term, on I or D objects (the same formula, same constants)."""
    _, _, _, vx, vy, vz, ph, th, ps, wx, wy, wz = s
    cf, sf, ct, st, cp, sp = ph.cos(), ph.sin(), th.cos(), th.sin(), ps.cos(), ps.sin()
    Fx, Fy, Fz = F
    m = plant.mass
    (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = plant._J_rows
    (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = plant._J_inv_rows
    ict = ct.recip()
    tt = st * ict
    # ω × Jω as a quadratic form in ω with interval coefficients (the same real function as the
    # plant's wy·hz − wz·hy, …, expanded so that the terms cancel before the interval evaluation:
    # for an isotropic J every coefficient is 0 and the rate dynamics are exactly linear)
    w = (wx, wy, wz)
    gyro = []
    for coeffs in _gyro_coefficients(plant):
        acc = None
        for (a, b), c in coeffs.items():
            term = (w[a] * w[b] if a != b else w[a].sq()) * c
            acc = term if acc is None else acc + term
        gyro.append(acc)
    mx = T_in[0] - gyro[0] if gyro[0] is not None else T_in[0]
    my = T_in[1] - gyro[1] if gyro[1] is not None else T_in[1]
    mz = T_in[2] - gyro[2] if gyro[2] is not None else T_in[2]
    return [
        vx, vy, vz,
        ((cp * ct) * Fx + (cp * st * sf - sp * cf) * Fy + (cp * st * cf + sp * sf) * Fz) / m,
        ((sp * ct) * Fx + (sp * st * sf + cp * cf) * Fy + (sp * st * cf - cp * sf) * Fz) / m,
        (-(st * Fx) + (ct * sf) * Fy + (ct * cf) * Fz) / m,
        wx + sf * tt * wy + cf * tt * wz,
        cf * wy - sf * wz,
        (sf * wy + cf * wz) * ict,
        i00 * mx + i01 * my + i02 * mz,
        i10 * mx + i11 * my + i12 * mz,
        i20 * mx + i21 * my + i22 * mz,
    ]


def rk4_enclosure(plant: Plant, z: list, Ts: float, substeps: int | None = None) -> list:
    """Φ over ``substeps`` RK4 steps (``Plant.step``'s arithmetic) on 18 I/D inputs (x, u)."""
    n = plant.substeps if substeps is None else int(substeps)
    h = Ts / n
    s, uu = list(z[:NX]), list(z[NX:])
    F = (uu[0], uu[1], uu[2])
    rx, ry, rz = plant._r_off
    T_in = (uu[3] + (ry * F[2] - rz * F[1]), uu[4] + (rz * F[0] - rx * F[2]),
            uu[5] + (rx * F[1] - ry * F[0]))
    half, sixth = 0.5 * h, h / 6.0
    for _ in range(n):
        k1 = _rhs(plant, s, F, T_in)
        k2 = _rhs(plant, [a + half * b for a, b in zip(s, k1)], F, T_in)
        k3 = _rhs(plant, [a + half * b for a, b in zip(s, k2)], F, T_in)
        k4 = _rhs(plant, [a + h * b for a, b in zip(s, k3)], F, T_in)
        s = [a + sixth * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
    return s


@dataclass(frozen=True)
class ResidualBound:
    """r̄ (12,) with |r_i(x, u)| ≤ r̄_i for all (x, u) in the region (state units)."""

    bound: np.ndarray
    x_lo: np.ndarray
    x_hi: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    boxes: int
    splits: dict[str, int]
    seconds: float
    method: str = ("mean-value form r(Z_k) ⊆ r([ẑ_k]) + (J(Z_k) − [A B])[−ρ_k, ρ_k], interval "
                   "forward-mode AD through the RK4 map, outward rounding; bounds the RK4 map, "
                   "not the ODE flow")
    params: dict[str, Any] = field(default_factory=dict)


#: Default subdivision: the variables the residual is nonlinear in (Θ, ω, F, τ); p and v enter
#: Φ affinely, so cutting them cannot tighten the bound.
DEFAULT_SPLITS = {"attitude": 2, "rate": 1, "force": 2, "torque": 1}
_SPLIT_IDX = {"position": range(0, 3), "velocity": range(3, 6), "attitude": range(6, 9),
              "rate": range(9, 12), "force": range(12, 15), "torque": range(15, 18)}


def _sub_boxes(lo: np.ndarray, hi: np.ndarray, splits: dict[str, int]) -> tuple[np.ndarray, np.ndarray]:
    cuts = np.ones(NX + NU, int)
    for group, k in splits.items():
        for i in _SPLIT_IDX[group]:
            if hi[i] > lo[i]:
                cuts[i] = max(1, int(k))
    axes = []
    for i in range(NX + NU):
        edges = np.linspace(lo[i], hi[i], cuts[i] + 1)
        edges[0], edges[-1] = lo[i], hi[i]
        axes.append([(edges[j], edges[j + 1]) for j in range(cuts[i])])
    combos = list(product(*axes))
    L = np.array([[c[i][0] for i in range(NX + NU)] for c in combos])
    H = np.array([[c[i][1] for i in range(NX + NU)] for c in combos])
    return L, H


def proved_residual_bound(plant: Plant, model, x_lo, x_hi, u_lo, u_hi, *,
                          splits: dict[str, int] | None = None, substeps: int | None = None) -> ResidualBound:
    """r̄ with |r_i| ≤ r̄_i over the box X × U (absolute bounds, state/input units); see module doc.

    ``model``: a ``LinearModel`` (A, B, x_op, u_op, x_next_op, Ts). ``splits``: cuts per group
    ('position', 'velocity', 'attitude', 'rate', 'force', 'torque'), default ``DEFAULT_SPLITS``.
    """
    t0 = time.perf_counter()
    x_lo, x_hi = np.asarray(x_lo, float).reshape(NX), np.asarray(x_hi, float).reshape(NX)
    u_lo, u_hi = np.asarray(u_lo, float).reshape(NU), np.asarray(u_hi, float).reshape(NU)
    lo, hi = np.r_[x_lo, u_lo], np.r_[x_hi, u_hi]
    if np.any(hi < lo):
        raise ValueError("proved_residual_bound: every lower bound must be <= its upper bound")
    if max(abs(x_lo[7]), abs(x_hi[7])) >= 0.5 * math.pi - 1e-3:
        raise ValueError("proved_residual_bound: the pitch interval must stay inside (-pi/2, pi/2)")
    sp = dict(DEFAULT_SPLITS if splits is None else splits)
    L, H = _sub_boxes(lo, hi, sp)
    nb, nz = L.shape
    C = 0.5 * (L + H)
    rho = _up(np.maximum(H - C, C - L))  # Z_k − ẑ_k ⊆ [−ρ, ρ]
    Ts = float(model.Ts)
    # 1) interval value of Φ at the centres (point intervals, rounding enclosed)
    phi_c = rk4_enclosure(plant, [I(C[:, i]) for i in range(nz)], Ts, substeps)
    # 2) interval Jacobian over each sub-box
    eye = np.eye(nz)
    zd = [D(I(L[:, i], H[:, i]), I(np.tile(eye[i], (nb, 1)))) for i in range(nz)]
    phi_box = rk4_enclosure(plant, zd, Ts, substeps)
    AB = np.hstack([np.asarray(model.A, float), np.asarray(model.B, float)])
    z_op = np.r_[np.asarray(model.x_op, float), np.asarray(model.u_op, float)]
    dz = I(C) - z_op  # (nb, nz) intervals of ẑ − z_op
    bound = np.zeros(NX)
    for i in range(NX):
        # linear model at the centre, in interval arithmetic
        lin = I(np.full(nb, float(model.x_next_op[i])))
        for j in range(nz):
            if AB[i, j] != 0.0:
                lin = lin + I(dz.lo[:, j], dz.hi[:, j]) * AB[i, j]
        r_c = phi_c[i] - lin if isinstance(phi_c[i], I) else I(np.full(nb, phi_c[i])) - lin
        g = phi_box[i].g
        if g is None:
            Jm = np.abs(AB[i])[None, :] * np.ones((nb, 1))
        else:
            Jm = (g - AB[i][None, :]).mag()
        slope = _up(_up(Jm * rho).sum(axis=1) * (1.0 + 1e-13))  # rounding of the sum
        bound[i] = float(np.max(_up(r_c.mag() + slope)))
    zmax = float(np.max(np.abs(np.r_[lo, hi])))
    bound = bound + FLOAT_ALLOWANCE * (1.0 + zmax)
    return ResidualBound(bound=bound, x_lo=x_lo, x_hi=x_hi, u_lo=u_lo, u_hi=u_hi, boxes=nb,
                         splits=sp, seconds=time.perf_counter() - t0,
                         params={"substeps": int(plant.substeps if substeps is None else substeps),
                                 "Ts": Ts, "float_allowance": FLOAT_ALLOWANCE * (1.0 + zmax),
                                 "trig_ulps": TRIG_ULPS})


def residual(plant: Plant, model, x: np.ndarray, u: np.ndarray) -> np.ndarray:
    """r(x, u) = Φ(x, u) − [A(x − x̄) + B(u − ū) + Φ(x̄, ū)] for rows of x (…, 12), u (…, 6)."""
    nxt = plant.step(x, u, model.Ts)
    lin = (np.asarray(x) - model.x_op) @ np.asarray(model.A).T + \
        (np.asarray(u) - model.u_op) @ np.asarray(model.B).T + model.x_next_op
    return nxt - lin


def sampled_residual(plant: Plant, model, x_lo, x_hi, u_lo, u_hi, *, samples: int = 4096,
                     seed: int = 0, corners: int = 4096) -> np.ndarray:
    """max |r_i| over ``samples`` uniform points and ``corners`` random vertices of X × U (a lower
    bound on the true sup, the check of the proved bound)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.r_[np.asarray(x_lo, float), np.asarray(u_lo, float)], np.r_[np.asarray(x_hi, float), np.asarray(u_hi, float)]
    Z = lo + rng.uniform(0.0, 1.0, (samples, lo.size)) * (hi - lo)
    V = np.where(rng.integers(0, 2, (corners, lo.size)).astype(bool), hi, lo)
    Z = np.vstack([Z, V])
    return np.abs(residual(plant, model, Z[:, :NX], Z[:, NX:])).max(axis=0)


__all__ = ["D", "DEFAULT_SPLITS", "FLOAT_ALLOWANCE", "I", "ResidualBound", "proved_residual_bound",
           "residual", "rk4_enclosure", "sampled_residual"]
