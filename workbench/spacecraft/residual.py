"""A proved bound on the one-step linearisation residual of the sampled (RK4) plant map.

With Φ(x, u) the map the simulation applies over one sample (``Plant.step``: ``substeps`` fixed
RK4 steps of eqs. (1)–(4), input held) and the nominal model of ``workbench.paper.nominal``,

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
    map the simulation uses (the same code: ``dynamics.rk4`` on ``dynamics.rhs``, here with
    ``INTERVAL_OPS``; only ω × Jω is evaluated as an expanded quadratic form, the same real
    function with J's entries cancelled before the interval evaluation) — **not the ODE flow** (no RK4 truncation bound is added). The
    simulation evaluates that map in double precision; its rounding error (a few hundred
    operations of relative error 2⁻⁵³ on quantities of at most |z|∞) is covered by the allowance
    ``FLOAT_ALLOWANCE``·(1 + max|z|), added to every component.
  * Interval arithmetic (``workbench.intervals``) is outward-rounded: every +, −, ×, ÷ result
    is widened by one ulp on each side (IEEE-754 round-to-nearest has error ≤ ½ ulp); sin and cos from NumPy/libm are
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

from ..intervals import TRIG_ULPS, Interval, IntervalDual, round_up
from .dynamics import INTERVAL_OPS, applied_torque, rk4
from .plant import Plant
from .state import NU, NX

#: relative allowance for the double-precision evaluation of the map, times (1 + max|z|).
FLOAT_ALLOWANCE = 1e-12


def rk4_enclosure(plant: Plant, z: list, Ts: float, substeps: int | None = None) -> list:
    """Φ over ``substeps`` RK4 steps on 18 Interval/IntervalDual inputs (x, u): ``Plant.step``'s
    map (``dynamics.rk4`` on ``dynamics.rhs``) evaluated in interval arithmetic."""
    n = plant.substeps if substeps is None else int(substeps)
    s, uu = list(z[:NX]), list(z[NX:])
    F = (uu[0], uu[1], uu[2])
    T_in = applied_torque(F, (uu[3], uu[4], uu[5]), plant.body)
    return rk4(s, F, T_in, plant.body, INTERVAL_OPS, Ts / n, n)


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
    rho = round_up(np.maximum(H - C, C - L))  # Z_k − ẑ_k ⊆ [−ρ, ρ]
    Ts = float(model.Ts)
    # 1) interval value of Φ at the centres (point intervals, rounding enclosed)
    phi_c = rk4_enclosure(plant, [Interval(C[:, i]) for i in range(nz)], Ts, substeps)
    # 2) interval Jacobian over each sub-box
    eye = np.eye(nz)
    zd = [IntervalDual(Interval(L[:, i], H[:, i]), Interval(np.tile(eye[i], (nb, 1)))) for i in range(nz)]
    phi_box = rk4_enclosure(plant, zd, Ts, substeps)
    AB = np.hstack([np.asarray(model.A, float), np.asarray(model.B, float)])
    z_op = np.r_[np.asarray(model.x_op, float), np.asarray(model.u_op, float)]
    dz = Interval(C) - z_op  # (nb, nz) intervals of ẑ − z_op
    bound = np.zeros(NX)
    for i in range(NX):
        # linear model at the centre, in interval arithmetic
        lin = Interval(np.full(nb, float(model.x_next_op[i])))
        for j in range(nz):
            if AB[i, j] != 0.0:
                lin = lin + Interval(dz.lo[:, j], dz.hi[:, j]) * AB[i, j]
        r_c = phi_c[i] - lin if isinstance(phi_c[i], Interval) else Interval(np.full(nb, phi_c[i])) - lin
        g = phi_box[i].g
        if g is None:
            Jm = np.abs(AB[i])[None, :] * np.ones((nb, 1))
        else:
            Jm = (g - AB[i][None, :]).mag()
        slope = round_up(round_up(Jm * rho).sum(axis=1) * (1.0 + 1e-13))  # rounding of the sum
        bound[i] = float(np.max(round_up(r_c.mag() + slope)))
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


__all__ = ["DEFAULT_SPLITS", "FLOAT_ALLOWANCE", "ResidualBound", "proved_residual_bound",
           "residual", "rk4_enclosure", "sampled_residual"]
