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

The correlated form (``proved_residual_bound_correlated``) proves the same bound over the set a
tube loop occupies instead of a box: x = z + e, u = v − K e + δ with z, v, δ in boxes and e in a
product of ellipsoids E. It is the mean-value form in p = (z, e, v, δ), the AD seeded with
M = ∂(x, u)/∂p (the e direction carries ∂Φ/∂x − ∂Φ/∂u·K as one tangent), and the e-term the
support of E at the interval slope (``mean_value_bound_correlated``, which takes any map's
enclosure; the tests check it on a scalar map in closed form).

The sampled estimate (``sampled_residual``; ``sampled_residual_correlated`` over the occupied set,
with a local optimiser) is kept as the check that no sample exceeds the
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
    #: 'box' — x and u independent over X × U (``proved_residual_bound``); 'correlated' — over the
    #: set the loop occupies, x = z + e, u = v − K e + δ (``proved_residual_bound_correlated``;
    #: x_lo … u_hi are then that set's interval hull, and ``occupied`` holds its parameter boxes).
    form: str = "box"
    occupied: dict[str, Any] = field(default_factory=dict)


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


# ------------------------------------------------------------------------------ correlated form

#: Split groups of the correlated form: the nominal state z, the nominal input v and the delay's
#: input deviation δ (groups as in ``DEFAULT_SPLITS``, prefixed z_, v_, d_). The tube error e is
#: not cut: it ranges over the ellipsoids themselves (see ``mean_value_bound_correlated``).
_Q_SPLIT_IDX = {**{f"z_{g}": r for g, r in _SPLIT_IDX.items() if r.start < NX},
                **{f"v_{g}": range(r.start, r.stop) for g, r in _SPLIT_IDX.items() if r.start >= NX},
                **{f"d_{g}": range(r.start + NU, r.stop + NU) for g, r in _SPLIT_IDX.items() if r.start >= NX}}
#: Default subdivision of the correlated form: the nominal attitude and force, whose product is
#: the velocity residual (one cut each: 64 sub-boxes, as the box form's default).
CORRELATED_SPLITS = {"z_attitude": 2, "v_force": 2}

Ellipsoids = tuple[tuple[tuple[int, ...], np.ndarray], ...]


def _grid(lo: np.ndarray, hi: np.ndarray, cuts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The sub-boxes of [lo, hi] with ``cuts[i]`` equal cuts along coordinate i (rows L, H)."""
    axes = []
    for i in range(lo.size):
        k = int(cuts[i]) if hi[i] > lo[i] else 1
        edges = np.linspace(lo[i], hi[i], k + 1)
        edges[0], edges[-1] = lo[i], hi[i]
        axes.append([(edges[j], edges[j + 1]) for j in range(k)])
    combos = list(product(*axes))
    return (np.array([[c[i][0] for i in range(lo.size)] for c in combos]),
            np.array([[c[i][1] for i in range(lo.size)] for c in combos]))


def _sqrt_up(x) -> np.ndarray:
    """An upper bound of √x for x ≥ 0 (IEEE sqrt is correctly rounded: one ulp up encloses it)."""
    return round_up(np.sqrt(np.maximum(np.asarray(x, float), 0.0)))


def _quad_upper(c: list, Q: np.ndarray) -> np.ndarray:
    """An upper bound of max over c ∈ [c] of c Q cᵀ (c a list of Interval columns, Q symmetric)."""
    acc = None
    n = len(c)
    for i in range(n):
        for j in range(i, n):
            if i == j:
                term = c[i].square() * float(Q[i, i])
            elif Q[i, j] != 0.0:
                term = (c[i] * c[j]) * (2.0 * float(Q[i, j]))  # 2Q_ij: exact in binary
            else:
                continue
            acc = term if acc is None else acc + term
    return np.zeros(np.shape(c[0].lo)) if acc is None else acc.hi


def _ellipsoid_blocks(ellipsoids, nx: int) -> Ellipsoids:
    out, seen = [], []
    for idx, Q in ellipsoids:
        idx = tuple(int(i) for i in idx)
        Q = np.asarray(Q, float).reshape(len(idx), len(idx))
        if not np.all(np.isfinite(Q)) or np.any(np.diag(Q) < 0):
            raise ValueError("mean_value_bound_correlated: every Q_b must be finite with a nonnegative diagonal")
        out.append((idx, Q))
        seen.extend(idx)
    if sorted(seen) != list(range(nx)):
        raise ValueError(f"mean_value_bound_correlated: the ellipsoids' indices must partition range({nx})")
    return tuple(out)


def mean_value_bound_correlated(enclosure, A, B, x_op, u_op, f_op, K, z_lo, z_hi, ellipsoids, v_lo, v_hi,
                                d_lo, d_hi, cuts, u_clip: tuple | None = None) -> tuple[np.ndarray, tuple, int]:
    """max over sub-boxes of the correlated mean-value enclosure of |r|, r(x, u) = Φ(x, u) −
    [A(x − x_op) + B(u − u_op) + f_op], over x = z + e, u = v − K e + δ with e ∈ E = Π_b E_b,
    E_b = {e_b : e_bᵀ Q_b⁻¹ e_b ≤ 1}, and (z, v, δ) in a box cut ``cuts`` times per coordinate.

    ``enclosure(list of nx + nu Interval/IntervalDual) -> list of nx`` encloses Φ. Per sub-box
    P_k with centre p̂_k = (ẑ, 0, v̂, δ̂) (e = 0 lies in E, so the segment [p̂_k, p] stays in the
    convex P_k × E), m(p) = (z + e, v − K e + δ), M = ∂m/∂p:

        r(m(p)) ∈ r(m(p̂_k)) + c_z·(z − ẑ) + c_u·(v − v̂ + δ − δ̂) + c_e·e,
        c = ∇Φ(ξ) M − [A B] M,  with  |c_e·e| ≤ Σ_b max_{c∈[c]} √(c_b Q_b c_bᵀ)  (support of E_b),

    ∇Φ M enclosed by interval forward-mode AD seeded with M over m(P_k × E), whose interval
    hull is exact per coordinate (|e_i| ≤ √Q_ii, |K_j e| ≤ Σ_b √(K_jb Q_b K_jbᵀ)); [A B] M =
    [A, B, A − BK] in outward-rounded interval arithmetic. The e-tangent ∂Φ/∂x − ∂Φ/∂u K is
    propagated as one direction, so the part of K e that the dynamics undo cancels in it.
    ``u_clip`` (lo, hi): the bound is claimed only where also u ∈ [lo, hi] (a premise the loop
    monitors, e.g. u_applied ∈ (σ + f)·U); ∇Φ is then enclosed over u's hull intersected with
    [lo, hi] ∪ {û_k}, which contains the segment [m(p̂_k), m(p)] for every such p (both ends lie
    in that convex box). Returns (bound without float allowance, (x_lo, x_hi, u_lo, u_hi) hull of
    the occupied set, number of sub-boxes).
    """
    A, B, K = (np.asarray(M, float) for M in (A, B, K))
    nx, nu = B.shape
    ell = _ellipsoid_blocks(ellipsoids, nx)
    # exact-per-coordinate hulls of E and of K E (upper bounds, outward-rounded)
    he = np.zeros(nx)
    hk = np.zeros(nu)
    for idx, Q in ell:
        he[list(idx)] = _sqrt_up(np.diag(Q))
        for j in range(nu):
            kj = K[j, list(idx)]
            if np.any(kj != 0.0):
                hk[j] = round_up(hk[j] + _sqrt_up(_quad_upper([Interval(np.array([v])) for v in kj], Q))[0])
    lo = np.r_[np.asarray(z_lo, float), np.asarray(v_lo, float), np.asarray(d_lo, float)]
    hi = np.r_[np.asarray(z_hi, float), np.asarray(v_hi, float), np.asarray(d_hi, float)]
    L, H = _grid(lo, hi, np.asarray(cuts))
    nb = L.shape[0]
    C = 0.5 * (L + H)
    rho = round_up(np.maximum(H - C, C - L))  # P_k − p̂_k ⊆ [−ρ, ρ]
    zs, vs, ds = slice(0, nx), slice(nx, nx + nu), slice(nx + nu, nx + 2 * nu)

    def image(Lp, Hp, centre=None):
        xs = [Interval(Lp[:, i], Hp[:, i]) + Interval(-he[i], he[i]) for i in range(nx)]
        us = [Interval(Lp[:, nx + j], Hp[:, nx + j]) + Interval(Lp[:, nx + nu + j], Hp[:, nx + nu + j])
              + Interval(-hk[j], hk[j]) for j in range(nu)]
        if u_clip is not None:
            cl, ch = (np.asarray(a, float).reshape(nu) for a in u_clip)
            for j in range(nu):
                lo_j, hi_j = cl[j], ch[j]
                if centre is not None:  # keep û_k: the segment starts there
                    lo_j, hi_j = np.minimum(lo_j, centre[j].lo), np.maximum(hi_j, centre[j].hi)
                us[j] = Interval(np.maximum(us[j].lo, lo_j), np.minimum(us[j].hi, hi_j))
        return xs, us

    # 1) interval value of Φ at the centres' images (e = 0: x̂ = ẑ, û = v̂ + δ̂)
    xc = [Interval(C[:, i]) for i in range(nx)]
    uc = [Interval(C[:, nx + j]) + Interval(C[:, nx + nu + j]) for j in range(nu)]
    phi_c = enclosure(xc + uc)
    whole_x, whole_u = image(lo[None, :], hi[None, :])
    if any(np.any(w.lo > w.hi) for w in whole_u):
        raise ValueError("mean_value_bound_correlated: u_clip does not meet the occupied inputs")
    hull = tuple(np.array([float(getattr(w, a)[0]) for w in ws]) for ws, a in
                 ((whole_x, "lo"), (whole_x, "hi"), (whole_u, "lo"), (whole_u, "hi")))
    # 2) ∇Φ M over m(P_k × E): tangents (x-directions nx, u-directions nu, e-directions nx)
    xb, ub = image(L, H, uc)
    nd = nx + nu + nx
    duals = []
    for i in range(nx):
        g = np.zeros((nb, nd))
        g[:, i] = 1.0
        g[:, nx + nu + i] = 1.0
        duals.append(IntervalDual(xb[i], Interval(g)))
    for j in range(nu):
        g = np.zeros((nb, nd))
        g[:, nx + j] = 1.0
        g[:, nx + nu:] = -K[j][None, :]
        duals.append(IntervalDual(ub[j], Interval(g)))
    phi_box = enclosure(duals)
    AmBK = Interval(A)
    for j in range(nu):
        if np.any(B[:, j] != 0.0) and np.any(K[j] != 0.0):
            AmBK = AmBK - Interval(B[:, j][:, None] * np.ones((1, nx))) * K[j][None, :]
    LM_lo, LM_hi = np.hstack([A, B, AmBK.lo]), np.hstack([A, B, AmBK.hi])
    rho_t = np.hstack([rho[:, zs], round_up(rho[:, vs] + rho[:, ds])])  # the box tangents' half-widths
    x_op, u_op, f_op = (np.asarray(a, float) for a in (x_op, u_op, f_op))
    dz = [xc[j] - x_op[j] for j in range(nx)] + [uc[j] - u_op[j] for j in range(nu)]
    AB = np.hstack([A, B])
    bound = np.zeros(nx)
    for i in range(nx):
        lin = Interval(np.full(nb, float(f_op[i])))
        for j in range(nx + nu):
            if AB[i, j] != 0.0:
                lin = lin + dz[j] * AB[i, j]
        r_c = phi_c[i] - lin if isinstance(phi_c[i], Interval) else Interval(np.full(nb, phi_c[i])) - lin
        g = phi_box[i].g if isinstance(phi_box[i], IntervalDual) else None
        LM = Interval(np.tile(LM_lo[i], (nb, 1)), np.tile(LM_hi[i], (nb, 1)))
        c = -LM if g is None else g - LM
        cm = c.mag()
        slope = round_up(round_up(cm[:, :nx + nu] * rho_t).sum(axis=1) * (1.0 + 1e-13))
        for idx, Q in ell:  # Σ_b support of E_b at the interval c_b
            cb = [Interval(c.lo[:, nx + nu + t], c.hi[:, nx + nu + t]) for t in idx]
            slope = round_up(slope + _sqrt_up(_quad_upper(cb, Q)))
        bound[i] = float(np.max(round_up(r_c.mag() + slope)))
    return bound, hull, nb


def proved_residual_bound_correlated(plant: Plant, model, K, z_lo, z_hi, ellipsoids, v_lo, v_hi,
                                     d_lo=None, d_hi=None, *, box_inputs=(), u_clip: tuple | None = None,
                                     splits: dict[str, int] | None = None,
                                     substeps: int | None = None) -> ResidualBound:
    """r̄ with |r_i(z + e, v − K e + δ)| ≤ r̄_i for every z ∈ [z_lo, z_hi], e ∈ E, v ∈ [v_lo, v_hi],
    δ ∈ [d_lo, d_hi] (default δ = 0): the residual over the set the tube loop occupies.

    E = Π_b {e_b : e_bᵀ Q_b⁻¹ e_b ≤ 1}, ``ellipsoids`` the pairs (state indices of block b, Q_b)
    partitioning the 12 states (a ``ProductTube``'s ``zip(blocks' states, Qs)``); K (6, 12) the
    tube gain. The mean-value form of ``mean_value_bound_correlated`` on the RK4 map of
    ``rk4_enclosure``, with the box form's assumptions and float allowance (``FLOAT_ALLOWANCE``·
    (1 + max|·|) over the hull of the occupied set); the finite-difference error of the model's
    A, B is part of r (r is defined with the float A, B) and so bounded. ``splits``: cuts per group
    of z, v, δ ('z_attitude', 'v_force', 'd_torque', …), default ``CORRELATED_SPLITS``.
    ``box_inputs``: input channels taken as a box, u_j = v_j ∈ [v_lo_j, v_hi_j] (their K row and δ
    unused) — for a channel where x and u_j are not coupled through the dynamics the correlation
    buys nothing and the box (σ + f)·u_max is narrower than σ + f + δ̄. ``u_clip``: the premise
    u ∈ [lo, hi] (see ``mean_value_bound_correlated``). x_lo … u_hi of the result: the interval hull
    of the occupied set (its parameters are ``occupied``).
    """
    t0 = time.perf_counter()
    K = np.asarray(K, float).reshape(NU, NX)
    z_lo, z_hi = np.asarray(z_lo, float).reshape(NX), np.asarray(z_hi, float).reshape(NX)
    v_lo, v_hi = np.asarray(v_lo, float).reshape(NU), np.asarray(v_hi, float).reshape(NU)
    d_lo = np.zeros(NU) if d_lo is None else np.asarray(d_lo, float).reshape(NU)
    d_hi = np.zeros(NU) if d_hi is None else np.asarray(d_hi, float).reshape(NU)
    box_inputs = tuple(sorted({int(j) for j in box_inputs}))
    if box_inputs:
        K, d_lo, d_hi = K.copy(), d_lo.copy(), d_hi.copy()
        K[list(box_inputs)] = 0.0
        d_lo[list(box_inputs)] = d_hi[list(box_inputs)] = 0.0
    lo, hi = np.r_[z_lo, v_lo, d_lo], np.r_[z_hi, v_hi, d_hi]
    if np.any(hi < lo) or not np.all(np.isfinite(np.r_[lo, hi])) or not np.all(np.isfinite(K)):
        raise ValueError("proved_residual_bound_correlated: every bound and K must be finite, lower <= upper")
    ell = _ellipsoid_blocks(ellipsoids, NX)
    he7 = max(float(np.sqrt(Q[list(idx).index(7), list(idx).index(7)])) for idx, Q in ell if 7 in idx)
    if max(abs(z_lo[7]), abs(z_hi[7])) + he7 >= 0.5 * math.pi - 1e-3:
        raise ValueError("proved_residual_bound_correlated: the pitch interval must stay inside (-pi/2, pi/2)")
    sp = dict(CORRELATED_SPLITS if splits is None else splits)
    cuts = np.ones(NX + 2 * NU, int)
    for group, k in sp.items():
        if group not in _Q_SPLIT_IDX:
            raise ValueError(f"proved_residual_bound_correlated: unknown split group {group!r} "
                             f"(one of {sorted(_Q_SPLIT_IDX)})")
        cuts[list(_Q_SPLIT_IDX[group])] = max(1, int(k))
    Ts = float(model.Ts)
    bound, hull, nb = mean_value_bound_correlated(
        lambda z: rk4_enclosure(plant, z, Ts, substeps), model.A, model.B, model.x_op, model.u_op,
        model.x_next_op, K, z_lo, z_hi, ell, v_lo, v_hi, d_lo, d_hi, cuts, u_clip)
    zmax = float(np.max(np.abs(np.r_[hull])))
    bound = bound + FLOAT_ALLOWANCE * (1.0 + zmax)
    occupied = {"z_lo": z_lo, "z_hi": z_hi, "ellipsoids": ell, "K": K, "v_lo": v_lo, "v_hi": v_hi,
                "d_lo": d_lo, "d_hi": d_hi, "box_inputs": box_inputs,
                "u_clip": None if u_clip is None else tuple(np.asarray(a, float) for a in u_clip)}
    return ResidualBound(bound=bound, x_lo=hull[0], x_hi=hull[1], u_lo=hull[2], u_hi=hull[3], boxes=nb,
                         splits=sp, seconds=time.perf_counter() - t0,
                         method=("correlated mean-value form in p = (z, e, v, δ), x = z + e, u = v − K e + δ, "
                                 "e ∈ E (support of each ellipsoid at the interval slope), interval "
                                 "forward-mode AD seeded with ∂(x, u)/∂p through the RK4 map, outward "
                                 "rounding; bounds the RK4 map, not the ODE flow"),
                         params={"substeps": int(plant.substeps if substeps is None else substeps),
                                 "Ts": Ts, "float_allowance": FLOAT_ALLOWANCE * (1.0 + zmax),
                                 "trig_ulps": TRIG_ULPS},
                         form="correlated", occupied=occupied)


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



def _ball_points(rng: np.random.Generator, n: int, dim: int, boundary: float) -> np.ndarray:
    """n points of the unit ball in R^dim: a share ``boundary`` on the sphere, the rest uniform."""
    y = rng.standard_normal((n, dim))
    y /= np.maximum(np.linalg.norm(y, axis=1, keepdims=True), 1e-300)
    r = np.where(rng.uniform(size=(n, 1)) < boundary, 1.0, rng.uniform(size=(n, 1)) ** (1.0 / dim))
    return y * r


def sampled_residual_correlated(plant: Plant, model, K, z_lo, z_hi, ellipsoids, v_lo, v_hi,
                                d_lo=None, d_hi=None, *, box_inputs=(), u_clip: tuple | None = None,
                                samples: int = 4096, seed: int = 0, optimise: int = 2,
                                maxiter: int = 60) -> np.ndarray:
    """max |r_i(z + e, v − K e + δ)| found over the occupied set (a lower bound on the true sup).

    e ∈ E = Π_b {e_b : e_bᵀ Q_b⁻¹ e_b ≤ 1}, ``ellipsoids`` a sequence of (state indices, Q_b);
    z, v, δ in their boxes. ``samples`` points (half with z, v, δ at vertices and e on ∂E, where
    products of extremes live), then, per component, a local maximisation (L-BFGS-B, central-
    difference gradients in one batched plant call) from the ``optimise`` best samples, in the
    coordinates (z, y, v, δ) with e_b = L_b y_b / max(1, ‖y_b‖), L_b L_bᵀ = Q_b, y_b ∈ [−1, 1]^n_b.
    ``box_inputs`` and ``u_clip`` as in ``proved_residual_bound_correlated``: points with u outside
    u_clip are not part of the set (they count as 0).
    """
    from scipy.optimize import minimize  # only the sampled check needs scipy: keep it off the import path

    rng = np.random.default_rng(seed)
    K = np.asarray(K, float).reshape(NU, NX)
    z_lo, z_hi = np.asarray(z_lo, float), np.asarray(z_hi, float)
    v_lo, v_hi = np.asarray(v_lo, float), np.asarray(v_hi, float)
    d_lo = np.zeros(NU) if d_lo is None else np.asarray(d_lo, float)
    d_hi = np.zeros(NU) if d_hi is None else np.asarray(d_hi, float)
    if box_inputs:
        K, d_lo, d_hi = K.copy(), d_lo.copy(), d_hi.copy()
        K[list(box_inputs)] = 0.0
        d_lo[list(box_inputs)] = d_hi[list(box_inputs)] = 0.0
    clip = None if u_clip is None else tuple(np.asarray(a, float) for a in u_clip)

    def absres(x: np.ndarray, u: np.ndarray) -> np.ndarray:
        R = np.abs(residual(plant, model, x, u))
        if clip is not None:
            R[np.any((u < clip[0]) | (u > clip[1]), axis=1)] = 0.0
        return R

    blocks = [(list(idx), np.linalg.cholesky(np.asarray(Q, float)))
              for idx, Q in ellipsoids]
    npar = 2 * NX + 2 * NU  # (z, y, v, δ)
    lo, hi = np.r_[z_lo, -np.ones(NX), v_lo, d_lo], np.r_[z_hi, np.ones(NX), v_hi, d_hi]

    def to_xu(Pm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z, y, v, d = Pm[:, :NX], Pm[:, NX:2 * NX], Pm[:, 2 * NX:2 * NX + NU], Pm[:, 2 * NX + NU:]
        e = np.zeros_like(y)
        for idx, Lb in blocks:
            yb = y[:, idx]
            yb = yb / np.maximum(1.0, np.linalg.norm(yb, axis=1, keepdims=True))
            e[:, idx] = yb @ Lb.T
        return z + e, v - e @ K.T + d

    n_half = samples // 2
    P = lo + rng.uniform(size=(samples, npar)) * (hi - lo)
    vert = rng.integers(0, 2, (n_half, npar)).astype(bool)
    P[:n_half] = np.where(vert, hi, lo)
    for idx, _ in blocks:
        cols = [NX + i for i in idx]
        P[:, cols] = _ball_points(rng, samples, len(idx), 0.0)
        P[:n_half, cols] = _ball_points(rng, n_half, len(idx), 1.0)
    R = absres(*to_xu(P))
    best = R.max(axis=0)
    if optimise <= 0:
        return best
    scale = np.maximum(hi - lo, 1e-12)
    fixed = hi <= lo

    def obj(q: np.ndarray, i: int) -> tuple[float, np.ndarray]:
        # q: the parameters over their box, scaled to [0, 1]; one batched call: q and ± steps
        h = 1e-6
        base = lo + q * scale
        Q = np.repeat(base[None, :], 2 * npar + 1, axis=0)
        Q[1:npar + 1] += np.diag(h * scale)
        Q[npar + 1:] -= np.diag(h * scale)
        r = absres(*to_xu(np.clip(Q, lo, hi)))[:, i]
        g = -(r[1:npar + 1] - r[npar + 1:]) / (2 * h)
        g[fixed] = 0.0
        return -float(r[0]), g

    for i in range(NX):
        for s in np.argsort(-R[:, i])[:optimise]:
            q0 = (P[s] - lo) / scale
            res = minimize(obj, q0, args=(i,), jac=True, method="L-BFGS-B", bounds=[(0.0, 1.0)] * npar,
                           options={"maxiter": maxiter})
            x, u = to_xu((lo + np.clip(res.x, 0, 1) * scale)[None, :])
            best[i] = max(best[i], float(absres(x, u)[0, i]))
    return best


__all__ = ["CORRELATED_SPLITS", "DEFAULT_SPLITS", "FLOAT_ALLOWANCE", "ResidualBound", "mean_value_bound_correlated",
           "proved_residual_bound", "proved_residual_bound_correlated", "residual", "rk4_enclosure", "sampled_residual",
           "sampled_residual_correlated"]
