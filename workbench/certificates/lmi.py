"""RPI ellipsoids from LMIs (S-procedure), minimum trace or minimum volume, posed in cvxpy.

E = {e : eᵀX⁻¹e ≤ 1} = {e : eᵀPe ≤ 1} and W = {Gξ : ‖ξ‖ ≤ 1}. With a contraction multiplier
λ ∈ (ρ(A_cl)², 1), A_cl E ⊕ W ⊆ E holds if, for multipliers μ ≥ 0 on ξ_i² ≤ 1 (‖·‖∞) or one μ
on ‖ξ‖₂² ≤ 1, with Σμ ≤ 1 − λ,

    X-form (min trace):   [[λX, 0, XAᵀ], [0, D_μ, Gᵀ], [AX, G, X]] ⪰ 0
    P-form (min log det): [[λP − AᵀPA, −AᵀPG], [−GᵀPA, D_μ − GᵀPG]] ⪰ 0

or, where W has few vertices, one LMI per vertex w (lossless S-procedure in e):
[[λX, 0, XAᵀ], [0, 1 − λ, wᵀ], [AX, w, X]] ⪰ 0 (resp. its P-form). For λ ≤ ρ² no bounded
ellipsoid exists (λX ⪰ AXAᵀ fails), so that is checked before any solve. λ is a cvxpy
Parameter: the problem is compiled once and re-solved along a line search. Coordinates are
scaled by the covariance-form error size before solving (the min-trace objective is the trace
in those scaled coordinates); the result is mapped back and verified independently.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np

from ..sets import ConvexSet, Ellipsoid, Zonotope
from ..synthesis.lqr import spectral_radius
from .base import Certificate, centred_generators, error_scale, fixed_point_shift

OBJECTIVES = ("trace", "logdet")
SOLVERS = ("CLARABEL", "SCS")
#: SCS at its default tolerances returns "optimal" matrices that are not PSD; these are honest.
SCS_OPTIONS = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200000}
MAX_VERTEX_LMIS = 8
#: Relative accuracy of the multiplier search on the objective (first-order bound, see
#: ``_secant_search``); the former 10-solve grid + golden search landed within ~5e-6.
SEARCH_RTOL = 1e-6


@dataclass(frozen=True)
class LMIResult:
    shape: np.ndarray  # X (E = {eᵀX⁻¹e ≤ 1}) in original coordinates
    lam: float
    objective: float
    status: str
    solves: int
    lmi_min_eigenvalue: float
    formulation: str


class _Program:
    """One cvxpy problem around the Parameter λ for a fixed (A, G, objective, formulation)."""

    def __init__(self, A: np.ndarray, G: np.ndarray, norm: str, objective: str, vertices: np.ndarray | None):
        n, m = A.shape[0], G.shape[1]
        self.lam = cp.Parameter(nonneg=True)
        lam = self.lam
        one_minus = cp.reshape(1 - lam, (1, 1), order="C")
        cons: list = []
        self.blocks: list = []
        #: per block, the constant part of d(block)/dλ besides the λ·V top-left corner (the
        #: −1 of the 1 − λ entry in the vertex form), to get f'(λ) from the duals (``derivative``)
        self.dlam_const: list[np.ndarray] = []
        self.n = n
        if objective == "trace":
            V = self.var = cp.Variable((n, n), symmetric=True)
            if vertices is not None:
                for w in vertices:
                    w = w.reshape(n, 1)
                    M = cp.bmat([[lam * V, np.zeros((n, 1)), V @ A.T],
                                 [np.zeros((1, n)), one_minus, w.T],
                                 [A @ V, w, V]])
                    self.blocks.append(M)
                    self.dlam_const.append(_unit_entry(2 * n + 1, n))
            else:
                mu = cp.Variable(m if norm == "inf" else 1, nonneg=True)
                Dmu = cp.diag(mu) if norm == "inf" else mu[0] * np.eye(m)
                M = cp.bmat([[lam * V, np.zeros((n, m)), V @ A.T],
                             [np.zeros((m, n)), Dmu, G.T],
                             [A @ V, G, V]])
                self.blocks.append(M)
                self.dlam_const.append(np.zeros((2 * n + m, 2 * n + m)))
                cons.append(cp.sum(mu) <= 1 - lam)
            obj = cp.Minimize(cp.trace(V))
        else:
            V = self.var = cp.Variable((n, n), symmetric=True)
            lyap = lam * V - A.T @ V @ A
            if vertices is not None:
                for w in vertices:
                    w = w.reshape(n, 1)
                    M = cp.bmat([[lyap, -A.T @ V @ w],
                                 [-(w.T @ V @ A), one_minus - w.T @ V @ w]])
                    self.blocks.append(M)
                    self.dlam_const.append(_unit_entry(n + 1, n))
            else:
                mu = cp.Variable(m if norm == "inf" else 1, nonneg=True)
                Dmu = cp.diag(mu) if norm == "inf" else mu[0] * np.eye(m)
                M = cp.bmat([[lyap, -A.T @ V @ G], [-(G.T @ V @ A), Dmu - G.T @ V @ G]])
                self.blocks.append(M)
                self.dlam_const.append(np.zeros((n + m, n + m)))
                cons.append(cp.sum(mu) <= 1 - lam)
            obj = cp.Maximize(cp.log_det(V))
        self.budget = cons[0] if cons else None  # Σμ ≤ 1 − λ (multiplier form only)
        self.lmis = [0.5 * (M + M.T) >> 0 for M in self.blocks]
        cons += self.lmis
        # V ≻ 0 is implied (log det, or the LMI's last block), but without it Clarabel fails on
        # the paper's log-det program at most multipliers: kept
        cons.append(V >> 1e-9 * np.eye(n))
        self.objective = objective
        self.problem = cp.Problem(obj, cons)

    def solve(self, lam: float, solver: str) -> tuple[str, float]:
        self.lam.value = lam
        opts = SCS_OPTIONS if solver == "SCS" else {}
        try:
            with warnings.catch_warnings():  # the status is checked below instead
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=solver, **opts)
        except cp.SolverError as exc:
            return f"solver_error: {exc}", math.inf
        st = self.problem.status
        if st not in ("optimal", "optimal_inaccurate"):
            return st, math.inf
        val = float(self.problem.value)
        return st, (val if self.objective == "trace" else -val)

    def derivative(self) -> float:
        """f'(λ) at the current solution, by the envelope theorem: the Lagrangian's λ-derivative
        y − Σ_b ⟨Z_b, ∂F_b/∂λ⟩ (y the dual of Σμ ≤ 1 − λ, Z_b of each LMI block; ∂F_b/∂λ has V in
        its top-left corner, and −1 at the 1 − λ entry of a vertex LMI). NaN without duals."""
        try:
            V = np.asarray(self.var.value, float)
            g = float(self.budget.dual_value) if self.budget is not None else 0.0
            for con, const in zip(self.lmis, self.dlam_const):
                Z = np.asarray(con.dual_value, float)
                g -= float(np.sum(Z[: self.n, : self.n] * V) + np.sum(Z * const))
            return g if math.isfinite(g) else math.nan
        except (TypeError, ValueError):
            return math.nan

    def min_eigenvalue(self) -> float:
        """min λ(LMI)/max|LMI| at the current solution (negative means the LMI is violated)."""
        worst = math.inf
        for M in self.blocks:
            Mv = np.asarray(M.value)
            Mv = 0.5 * (Mv + Mv.T)
            worst = min(worst, float(np.linalg.eigvalsh(Mv).min() / max(np.abs(Mv).max(), 1e-300)))
        return worst


def _unit_entry(size: int, i: int) -> np.ndarray:
    E = np.zeros((size, size))
    E[i, i] = -1.0
    return E


def _secant_search(f, lo: float, hi: float, *, rtol: float = SEARCH_RTOL, max_evals: int = 12) -> None:
    """Minimise a smooth unimodal f on (lo, hi) from values and derivatives (f returns both).

    Starting at the midpoint, steps of a tenth of the interval go downhill until f' changes
    sign; from then on the next point is the secant (regula falsi) root of f' between the
    bracket ends [a, b], f'(a) < 0 < f'(b). Stops when the first-order estimate of what the
    next step could still gain, ½|f'(best)|·|step|, is at most ``rtol``·|f(best)|. f keeps the
    best point itself; an infeasible λ (value +inf) moves the bracket end on its side.
    """
    a, b = lo, hi
    ga = gb = math.nan  # f' at the bracket ends, once they are evaluated points
    best = (math.inf, math.nan, math.nan)  # (f, λ, f')
    last: tuple[float, float] | None = None  # the last finite (λ, f')
    x = lo + 0.5 * (hi - lo)
    for _ in range(max_evals):
        val, g = f(x)
        if not (math.isfinite(val) and math.isfinite(g)):
            # infeasible (or no duals): the end on this side moves here, then halfway back to
            # the last finite point (to the upper end if none yet: infeasibility shows first
            # next to rho^2)
            ref = last[0] if last else b
            if x < ref:
                a, ga = x, math.nan
            else:
                b, gb = x, math.nan
            x = 0.5 * (x + ref)
            continue
        last = (x, g)
        if val < best[0]:
            best = (val, x, g)
        if g < 0:
            a, ga = x, g
        else:
            b, gb = x, g
        if math.isfinite(ga) and math.isfinite(gb):
            nxt = a - ga * (b - a) / (gb - ga)
        else:
            nxt = x - math.copysign(0.1 * (hi - lo), g)
        if 0.5 * abs(best[2]) * abs(nxt - best[1]) <= rtol * max(abs(best[0]), 1.0) or b - a <= 1e-12:
            return
        x = nxt if a < nxt < b else 0.5 * (a + b)


def _golden(f, a: float, b: float, iters: int) -> tuple[float, float]:
    g = (math.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iters):
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = f(d)
    return (c, fc) if fc <= fd else (d, fd)


def rpi_ellipsoid_lmi(A_cl: np.ndarray, W: ConvexSet, objective: str = "logdet", *,
                      lam: float | None = None, solver: str = "CLARABEL", grid: int | None = None,
                      refine: int | None = None, formulation: str = "auto") -> LMIResult:
    """Minimum-trace or minimum-volume RPI ellipsoid for a centred box/zonotope/ellipsoid W.

    ``lam`` fixes the multiplier (must exceed ρ(A_cl)²). Otherwise λ is searched on (ρ², 1),
    the program compiled once (λ a DPP Parameter): by default a safeguarded secant search on
    f'(λ), which every solve gives from its duals (``_Program.derivative``), to the relative
    accuracy SEARCH_RTOL (4–6 solves on the paper's scenario, where the former 10-solve grid
    search agreed to ~5e-6); with ``grid`` and/or ``refine`` the former search, a grid of
    ``grid`` values followed by ``refine`` golden-section steps. ``formulation``: 'vertices',
    'multipliers' or 'auto' (vertices when W has at most 2·MAX_VERTEX_LMIS vertices).
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"lmi objective must be one of {list(OBJECTIVES)}, got {objective!r}")
    if solver not in SOLVERS:
        raise ValueError(f"lmi solver must be one of {list(SOLVERS)}, got {solver!r}")
    if formulation not in ("auto", "vertices", "multipliers"):
        raise ValueError(f"lmi formulation must be 'auto', 'vertices' or 'multipliers', got {formulation!r}")
    A = np.asarray(A_cl, float)
    rho = spectral_radius(A)
    if rho >= 1.0:
        raise ValueError(f"lmi: A_cl is not Schur (rho = {rho:.6f} >= 1); no RPI ellipsoid exists")
    rho2 = rho**2
    if lam is not None and not rho2 < lam < 1.0:
        raise ValueError(f"lmi: the multiplier lam = {lam:g} must lie in (rho(A_cl)^2, 1) = "
                         f"({rho2:.6f}, 1); for lam <= rho^2 no bounded ellipsoid satisfies lam X >= A X A^T")
    c, G, norm = centred_generators(W)
    if G.shape[1] == 0:
        raise ValueError("lmi: the disturbance set is a single point; the RPI set is that point's fixed point")
    sig = error_scale(A, np.abs(G).sum(axis=1) if norm == "inf" else np.linalg.norm(G, axis=1))
    T, Ti = np.diag(1.0 / sig), np.diag(sig)
    As, Gs = T @ A @ Ti, T @ G
    vertices = None
    few = norm == "inf" and 2 ** (G.shape[1] - 1) <= MAX_VERTEX_LMIS
    if formulation == "vertices" or (formulation == "auto" and few):
        if norm != "inf":
            raise ValueError("lmi: the vertex formulation needs a box or zonotope W")
        V = Zonotope(G=Gs).vertices_of_generators(max_vertices=4 * MAX_VERTEX_LMIS)
        vertices = V[: len(V) // 2]  # W symmetric and E centred: w and −w give the same LMI
    prog = _Program(As, Gs, norm, objective, vertices)
    solves = 0
    statuses: dict[float, str] = {}
    best: dict[str, Any] = {"val": math.inf}  # keep the best solution: no re-solve at the end

    def f(l: float) -> float:
        nonlocal solves
        solves += 1
        st, val = prog.solve(l, solver)
        statuses[l] = st
        if val < best["val"]:
            best.update(val=val, lam=l, status=st, var=np.array(prog.var.value),
                        min_eig=prog.min_eigenvalue())
        return val

    lo, hi = rho2 + 1e-6 * (1 - rho2), 1.0 - 1e-6 * (1 - rho2)
    if lam is not None:
        if not math.isfinite(f(lam)):
            raise RuntimeError(f"lmi: infeasible at lam = {lam:g} (status {statuses[lam]})")
    elif grid is not None or refine is not None:  # the former grid + golden-section search
        grid, refine = int(grid or 4), int(refine or 4)
        ts = np.linspace(0.0, 1.0, grid + 2)[1:-1]
        lams = rho2 + (1.0 - rho2) * ts
        vals = [f(l) for l in lams]
        k = int(np.argmin(vals))
        if not math.isfinite(vals[k]):
            raise RuntimeError(f"lmi: infeasible for every multiplier on the grid; statuses {set(statuses.values())}")
        a = lams[k - 1] if k > 0 else lo
        b = lams[k + 1] if k < len(lams) - 1 else hi
        _golden(f, a, b, refine)  # f records the best of every evaluation, grid included
    else:
        def fg(l: float) -> tuple[float, float]:
            val = f(l)
            return val, (prog.derivative() if math.isfinite(val) else math.nan)

        _secant_search(fg, lo, hi)
        if not math.isfinite(best["val"]):
            raise RuntimeError(f"lmi: infeasible at every multiplier tried; statuses {set(statuses.values())}")
    Vs = best["var"]
    Vs = 0.5 * (Vs + Vs.T)
    X = Ti @ Vs @ Ti if objective == "trace" else np.linalg.inv(T @ Vs @ T)
    return LMIResult(shape=0.5 * (X + X.T), lam=float(best["lam"]), objective=float(best["val"]),
                     status=best["status"], solves=solves, lmi_min_eigenvalue=best["min_eig"],
                     formulation="multipliers" if vertices is None else f"vertices ({len(vertices)} LMIs)")


def lmi_certificate(A_cl: np.ndarray, W: ConvexSet, objective: str = "logdet", *,
                    disturbance: str = "", **kw) -> Certificate:
    """Certificate wrapper of ``rpi_ellipsoid_lmi`` (centre shifted to (I − A_cl)⁻¹c)."""
    t0 = time.perf_counter()
    res = rpi_ellipsoid_lmi(A_cl, W, objective, **kw)
    E = Ellipsoid(c=fixed_point_shift(np.asarray(A_cl, float), W.center), Q=res.shape)
    params = {"objective": objective, "lambda": res.lam, "rho2": spectral_radius(np.asarray(A_cl)) ** 2,
              "solver": kw.get("solver", "CLARABEL"), "formulation": res.formulation, "solves": res.solves,
              "objective_value": res.objective, "lmi_min_eigenvalue": res.lmi_min_eigenvalue,
              "scaling": "covariance-form error size"}
    params["solver_options"] = dict(SCS_OPTIONS) if kw.get("solver") == "SCS" else "Clarabel defaults"
    params["line_search"] = "fixed" if kw.get("lam") is not None else (
        f"grid {kw.get('grid') or 4} on (rho^2, 1) + {kw.get('refine') or 4} golden-section steps"
        if kw.get("grid") is not None or kw.get("refine") is not None else
        f"secant on f'(lambda) from the duals, rtol {SEARCH_RTOL:g}")
    return Certificate(f"lmi-{objective}", E, heuristic=False, params=params, status=res.status,
                       compute_time=time.perf_counter() - t0, disturbance=disturbance)
