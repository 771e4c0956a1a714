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

Closed form of the multiplier programs (``method='lyapunov'``). By the Schur complement the
X-form LMI with a fixed (λ, μ), μ > 0, reads X ⪰ λ⁻¹AXAᵀ + Q_μ with Q_μ = G D_μ⁻¹ Gᵀ (resp.
Q_μ = GGᵀ/μ for the 2-norm). The map L(X) = λ⁻¹AXAᵀ is positive with spectral radius ρ²/λ < 1,
so X − X* ⪰ L(X − X*) ⪰ … ⪰ Lᵏ(X − X*) → 0 for X* = Σₖ Lᵏ(Q_μ), the solution of the Stein
equation X* − λ⁻¹AX*Aᵀ = Q_μ: every feasible X satisfies X ⪰ X*, and X* is feasible. X* is the
Loewner-least feasible shape, hence the exact minimiser of both trace X and log det X (and the
P-form's max log det P is attained at P = X*⁻¹). With Σμ = 1 − λ binding (a larger μ only
shrinks Q_μ) and μ = (1 − λ)s, s in the unit simplex, X* = (1 − λ)⁻¹ Σᵢ Xᵢ/sᵢ with Xᵢ the
Stein solutions for the single generators gᵢgᵢᵀ:

* min trace: tr X* = (1 − λ)⁻¹ Σᵢ cᵢ/sᵢ, cᵢ = tr Xᵢ, minimised by sᵢ ∝ √cᵢ, value
  (Σᵢ √cᵢ)²/(1 − λ);
* min log det: φ(s) = log det Σᵢ Xᵢ/sᵢ is convex in s (it is the partial minimum over P of the
  jointly convex −log det P on the LMI's set), smooth, and is minimised by an equality-
  constrained Newton method with backtracking (gradient −aᵢ/sᵢ², aᵢ = tr(S⁻¹Xᵢ); Hessian
  2δᵢⱼaᵢ/sᵢ³ − tr(S⁻¹XᵢS⁻¹Xⱼ)/(sᵢ²sⱼ²)).

The multiplier λ is searched in one dimension on (ρ², 1) with the derivative from the envelope
theorem, f'(λ) = ∂/∂λ of the objective at the optimal s (S' − λ⁻¹AS'Aᵀ = −λ⁻²ASAᵀ). It is the
same program as the SDP (no relaxation, no change of objective), solved to round-off instead of
an interior-point tolerance. The exact optimum lies on the LMI's boundary, where the
S-procedure bound on the one-step growth γ is 1; the returned shape is X*·(1 + δ) with the
smallest δ for which that bound, γ² ≤ λ + (1 − λ)/(1 + δ), is at most (1 − INFLATION_MARGIN)²
(see ``_inflation``), so the exact check can prove it with its positive margin. The vertex
formulation has no Loewner-least solution (an intersection of LMIs): it stays an SDP.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.linalg
import scipy.optimize

from ..sets import ConvexSet, Ellipsoid, Zonotope
from ..synthesis.lqr import spectral_radius
from ..ties import argmin_tied
from .base import Certificate, centred_generators, error_scale, fixed_point_shift
from .exact import PROOF_MARGIN

if TYPE_CHECKING:  # cvxpy is imported where an SDP is built (the closed forms and proofs need none)
    import cvxpy as cp

OBJECTIVES = ("trace", "logdet")
SOLVERS = ("CLARABEL", "SCS")
#: SCS at its default tolerances returns "optimal" matrices that are not PSD; these are honest.
SCS_OPTIONS = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 200000}
MAX_VERTEX_LMIS = 8
#: Relative accuracy of the multiplier search on the objective (first-order bound, see
#: ``_secant_search``); the former 10-solve grid + golden search landed within ~5e-6.
SEARCH_RTOL = 1e-6
#: ``method``: 'lyapunov' (closed form, multiplier formulation only), 'sdp' (cvxpy), or 'auto'.
METHODS = ("auto", "lyapunov", "sdp")
#: Target bound on the one-step growth of the closed-form shape, γ ≤ 1 − INFLATION_MARGIN (from
#: the S-procedure): ten times the exact check's margin, which its round-off allowance (10 × its
#: estimate) reaches on the 12-state models at 1.0–6.2e-9 (measured). Where it would not suffice
#: (a worse-conditioned E), ``certificates.prove`` repairs by the smallest proved inflation. Each
#: 1e-8 costs n·2e-8/(1 − λ) ≈ 6e-6 in log det X on the paper's scenario.
INFLATION_MARGIN = 10 * PROOF_MARGIN
#: Relative tolerance on λ of the closed form's 1-D search (evaluations cost ~1 ms, not a solve).
LYAPUNOV_XTOL = 1e-10


@dataclass(frozen=True)
class LMIResult:
    shape: np.ndarray  # X (E = {eᵀX⁻¹e ≤ 1}) in original coordinates
    lam: float
    objective: float
    status: str
    solves: int
    lmi_min_eigenvalue: float
    formulation: str
    method: str = "sdp"  # 'sdp' (cvxpy) or 'lyapunov' (closed form)
    inflation: float = 1.0  # the closed form's 1 + δ (``_inflation``); 1 for the SDP
    evaluations: int = 0  # closed form: multipliers λ evaluated (each one LU, no solve)
    search: str = ""  # how λ was chosen
    solver_time: float = 0.0  # SDP: the solver's own time (s), summed over solves
    solver_iterations: int = 0  # SDP: interior-point iterations, summed over solves


class _Program:
    """One cvxpy problem around the Parameter λ for a fixed (A, G, objective, formulation)."""

    def __init__(self, A: np.ndarray, G: np.ndarray, norm: str, objective: str, vertices: np.ndarray | None):
        import cvxpy as cp  # only the SDP needs it: importing the certificates does not load it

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
        #: the SDP solver's own time (s) and iterations, summed over solves (cvxpy's compile and
        #: unpacking are the rest of the wall-clock time)
        self.solver_time, self.iterations = 0.0, 0

    def solve(self, lam: float, solver: str) -> tuple[str, float]:
        import cvxpy as cp  # loaded already by __init__; for its SolverError

        self.lam.value = lam
        opts = SCS_OPTIONS if solver == "SCS" else {}
        try:
            with warnings.catch_warnings():  # the status is checked below instead
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=solver, **opts)
        except cp.SolverError as exc:
            return f"solver_error: {exc}", math.inf
        stats = self.problem.solver_stats
        if stats is not None:
            self.solver_time += float(stats.solve_time or 0.0)
            self.iterations += int(stats.num_iters or 0)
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


@dataclass(frozen=True)
class _StationaryPoint:
    """The closed form at one multiplier λ (scaled coordinates): the optimal shares s (μ = (1 − λ)s),
    X* = (1 − λ)⁻¹ Σᵢ Xᵢ/sᵢ, the objective f(λ) (tr X* or log det X*) and f'(λ) (envelope theorem)."""

    lam: float
    value: float
    slope: float
    shares: np.ndarray
    X: np.ndarray
    converged: bool


class _SteinProgram:
    """The multiplier program for a fixed (A, {Rᵢ}, objective), solved in closed form per λ.

    Rᵢ are the disturbance blocks: gᵢgᵢᵀ per generator for ‖ξ‖∞ ≤ 1, the single GGᵀ for ‖ξ‖₂ ≤ 1.
    The Stein equations X − λ⁻¹AXAᵀ = R share the matrix I − λ⁻¹A⊗A of vec X: one LU per λ
    (n² = 144 unknowns for the 12-state model) serves every block and the derivative.
    """

    def __init__(self, A: np.ndarray, blocks: np.ndarray, objective: str):
        self.A, self.objective = A, objective
        self.n = A.shape[0]
        self.blocks = blocks  # (k, n, n)
        self.kron = np.kron(A, A)  # row-major vec: vec(AXAᵀ) = (A ⊗ A) vec X
        self.evaluations = 0

    @classmethod
    def of(cls, A: np.ndarray, G: np.ndarray, norm: str, objective: str) -> _SteinProgram:
        """The blocks gᵢgᵢᵀ (‖ξ‖∞; a zero generator takes no multiplier) or GGᵀ (‖ξ‖₂)."""
        G = G[:, np.linalg.norm(G, axis=0) > 0]
        blocks = np.einsum("ai,bi->iab", G, G) if norm == "inf" else (G @ G.T)[None]
        return cls(A, blocks, objective)

    def _stein(self, lu, R: np.ndarray) -> np.ndarray:
        """Solutions of X − λ⁻¹AXAᵀ = Rⱼ for a stack R (k, n, n), symmetrised."""
        n = self.n
        X = scipy.linalg.lu_solve(lu, R.reshape(len(R), n * n).T).T.reshape(len(R), n, n)
        return 0.5 * (X + X.transpose(0, 2, 1))

    def at(self, lam: float, shares: np.ndarray | None = None) -> _StationaryPoint:
        """The optimum over the multipliers at this λ (``shares`` warm-starts the log-det Newton)."""
        self.evaluations += 1
        n = self.n
        lu = scipy.linalg.lu_factor(np.eye(n * n) - self.kron / lam)
        Xi = self._stein(lu, self.blocks)
        converged = True
        if len(Xi) == 1:
            s = np.ones(1)
        elif self.objective == "trace":
            r = np.sqrt(np.maximum(np.einsum("iaa->i", Xi), 0.0))
            s = r / r.sum()
        else:
            try:
                s, converged = _logdet_shares(Xi, shares)
            except np.linalg.LinAlgError:  # Σ Xᵢ singular: (A, G) not controllable
                s, converged = np.full(len(Xi), 1.0 / len(Xi)), False
        S = np.einsum("i,iab->ab", 1.0 / s, Xi)
        X = S / (1.0 - lam)
        # S' − λ⁻¹AS'Aᵀ = −λ⁻²ASAᵀ (differentiating the Stein equation of S at fixed s)
        dS = self._stein(lu, (-(self.A @ S @ self.A.T) / lam**2)[None])[0]
        if self.objective == "trace":
            value = float(np.trace(X))
            slope = float(np.trace(S) / (1.0 - lam) ** 2 + np.trace(dS) / (1.0 - lam))
        else:
            try:
                C = np.linalg.cholesky(S)
            except np.linalg.LinAlgError:  # X* singular: no bounded-volume optimum here
                return _StationaryPoint(lam, math.inf, math.nan, s, 0.5 * (X + X.T), False)
            value = float(2.0 * np.log(np.diag(C)).sum() - n * math.log(1.0 - lam))
            slope = float(n / (1.0 - lam) + np.trace(scipy.linalg.cho_solve((C, True), dS)))
        return _StationaryPoint(lam, value, slope, s, 0.5 * (X + X.T), converged)


def _logdet_shares(Xi: np.ndarray, s0: np.ndarray | None, *, tol: float = 1e-14,
                   max_steps: int = 60) -> tuple[np.ndarray, bool]:
    """argmin of φ(s) = log det Σᵢ Xᵢ/sᵢ over the unit simplex (convex, see the module docstring).

    Newton's method with the equality constraint Σ dᵢ = 0, in relative steps uᵢ = dᵢ/sᵢ (the
    Hessian scaled by diag(s) on both sides, which keeps small shares well conditioned), and
    Armijo backtracking inside s > 0. Stops when half the squared Newton decrement, the
    predicted decrease of φ, is below ``tol``. Starts from sᵢ ∝ √(tr Xᵢ) unless given ``s0``.
    """
    m, n = Xi.shape[0], Xi.shape[1]
    if s0 is None:
        r = np.sqrt(np.maximum(np.einsum("iaa->i", Xi), 1e-300))
        s = r / r.sum()
    else:
        s = np.asarray(s0, float) / np.sum(s0)
    flat = Xi.transpose(1, 0, 2).reshape(n, m * n)  # [X₁ … X_m] side by side

    def phi(s: np.ndarray) -> float:
        sign, val = np.linalg.slogdet(np.einsum("i,iab->ab", 1.0 / s, Xi))
        return val if sign > 0 else math.inf

    val = phi(s)
    for _ in range(max_steps):
        S = np.einsum("i,iab->ab", 1.0 / s, Xi)
        B = np.linalg.solve(S, flat).reshape(n, m, n).transpose(1, 0, 2)  # S⁻¹Xᵢ
        a = np.einsum("iaa->i", B)
        Tm = np.einsum("iab,jba->ij", B, B)
        g = -a / s  # gradient in the relative step u (= s ∘ ∂φ/∂s)
        H = 2.0 * np.diag(a / s) - Tm / np.outer(s, s)
        K = np.zeros((m + 1, m + 1))
        K[:m, :m], K[:m, m], K[m, :m] = H, s, s
        try:
            u = np.linalg.solve(K, np.concatenate([-g, [0.0]]))[:m]
        except np.linalg.LinAlgError:
            return s, False
        dec = float(-g @ u)  # squared Newton decrement
        if not dec > 2.0 * tol:
            return s, bool(dec <= 2.0 * tol)
        t = 1.0 if u.min() > -0.99 else 0.99 / -u.min()  # s ∘ (1 + t u) > 0
        while True:
            sn = s * (1.0 + t * u)
            vn = phi(sn)
            if vn <= val - 0.25 * t * dec or t < 1e-12:
                break
            t *= 0.5
        if not vn < val:
            return s, bool(dec <= 1e-10)  # no decrease left: at the round-off floor of φ
        s, val = sn / sn.sum(), vn
    return s, False


def _lyapunov_search(prog: _SteinProgram, lo: float, hi: float, lam: float | None, *,
                     grid: int = 8, xtol: float = LYAPUNOV_XTOL) -> _StationaryPoint:
    """The best λ of the closed form: a ``grid`` of points on (lo, hi), then the root of f' next
    to the best one (Brent, on the exact derivative) to ``xtol``·(hi − lo); the best point seen."""
    if lam is not None:
        return prog.at(lam)
    pts: list[_StationaryPoint] = []
    shares = None
    for t in np.linspace(0.0, 1.0, grid + 2)[1:-1]:
        p = prog.at(lo + (hi - lo) * t, shares)
        shares = p.shares
        pts.append(p)
    k = argmin_tied([p.value for p in pts])  # the bracket next to the first of tied grid points
    best = pts[k]
    ends = [pts[k - 1] if k > 0 else None, best, pts[k + 1] if k < grid - 1 else None]
    a = ends[0] if best.slope > 0 else best
    b = best if best.slope > 0 else ends[2]
    cache: dict[float, _StationaryPoint] = {}

    def point(x: float) -> _StationaryPoint:
        if x not in cache:
            cache[x] = prog.at(x, best.shares)
        return cache[x]

    def slope(x: float) -> float:
        return point(x).slope

    a_x = a.lam if a is not None else lo
    b_x = b.lam if b is not None else hi
    sa = a.slope if a is not None else slope(a_x)
    sb = b.slope if b is not None else slope(b_x)
    if sa < 0 < sb:
        scipy.optimize.brentq(slope, a_x, b_x, xtol=xtol * (hi - lo), rtol=4 * np.finfo(float).eps,
                              full_output=True, disp=False)
    else:  # no sign change next to the best grid point: a bounded search on the values
        scipy.optimize.minimize_scalar(lambda x: min(point(x).value, 1e300), bounds=(a_x, b_x),
                                       method="bounded", options={"xatol": xtol * (hi - lo)})
    return min([best, *cache.values()], key=lambda p: p.value)


def _inflation(lam: float, margin: float | None = None) -> float:
    """1 + δ with γ² ≤ λ + (1 − λ)/(1 + δ) = (1 − κ)², κ = min(margin, (1 − λ)/4).

    For X = (1 + δ)X* and e ∈ E, ξ in the unit ball, the S-procedure certificate of X* gives
    ‖Ae + Gξ‖²_{X⁻¹} = ‖Ae′ + Gξ/√(1 + δ)‖²_{X*⁻¹} ≤ λ‖e′‖² + (1 − λ)/(1 + δ) with e′ = e/√(1 + δ)
    in E* (the disturbance enters with its square): γ ≤ 1 − κ.
    """
    kappa = min(INFLATION_MARGIN if margin is None else margin, 0.25 * (1.0 - lam))
    return (1.0 - lam) / ((1.0 - kappa) ** 2 - lam)


def _block_min_eig(A: np.ndarray, G: np.ndarray, norm: str, objective: str, lam: float,
                   mu: np.ndarray, X: np.ndarray) -> float:
    """min λ(LMI)/max|LMI| of the SDP's block (X-form for trace, P-form for log det) at (λ, μ, X)."""
    n, m = G.shape
    D = np.diag(mu) if norm == "inf" else mu[0] * np.eye(m)
    if objective == "trace":
        M = np.block([[lam * X, np.zeros((n, m)), X @ A.T], [np.zeros((m, n)), D, G.T], [A @ X, G, X]])
    else:
        P = np.linalg.inv(X)
        P = 0.5 * (P + P.T)
        M = np.block([[lam * P - A.T @ P @ A, -A.T @ P @ G], [-(G.T @ P @ A), D - G.T @ P @ G]])
    M = 0.5 * (M + M.T)
    return float(np.linalg.eigvalsh(M).min() / max(np.abs(M).max(), 1e-300))


def rpi_ellipsoid_lmi(A_cl: np.ndarray, W: ConvexSet, objective: str = "logdet", *,
                      lam: float | None = None, solver: str | None = None, grid: int | None = None,
                      refine: int | None = None, formulation: str = "auto", method: str = "auto") -> LMIResult:
    """Minimum-trace or minimum-volume RPI ellipsoid for a centred box/zonotope/ellipsoid W.

    ``method``: 'sdp' poses the program in cvxpy with ``solver`` (default CLARABEL), compiled
    once (λ a DPP Parameter); 'lyapunov' solves the multiplier formulation in closed form
    (module docstring: the Stein solution is the Loewner-least feasible shape; a 1-D search on λ
    with the exact f'(λ); no SDP); 'auto' (the default) takes 'lyapunov' for the multiplier
    formulation unless ``solver``, ``grid`` or ``refine`` asks for the SDP, and 'sdp' otherwise.

    ``lam`` fixes the multiplier (must exceed ρ(A_cl)²). Otherwise λ is searched on (ρ², 1).
    SDP, multiplier formulation: the closed form's optimal λ* (the same program's exact
    optimal multiplier), then one SDP solve there; should that solve fail, the search below.
    SDP, vertex formulation (or no λ* solve): a safeguarded secant search on f'(λ), which every
    solve gives from its duals (``_Program.derivative``), to the relative accuracy SEARCH_RTOL
    (3–6 solves). With ``grid`` and/or ``refine``: the former search, a grid of ``grid``
    values followed by ``refine`` golden-section steps. ``formulation``: 'vertices',
    'multipliers' or 'auto' (vertices when W has at most 2·MAX_VERTEX_LMIS vertices).
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"lmi objective must be one of {list(OBJECTIVES)}, got {objective!r}")
    if method not in METHODS:
        raise ValueError(f"lmi method must be one of {list(METHODS)}, got {method!r}")
    if solver is not None and solver not in SOLVERS:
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
    if method == "auto":
        sdp_asked = solver is not None or grid is not None or refine is not None
        method = "sdp" if vertices is not None or sdp_asked else "lyapunov"
    lo, hi = rho2 + 1e-6 * (1 - rho2), 1.0 - 1e-6 * (1 - rho2)
    if method == "lyapunov":
        if vertices is not None:
            raise ValueError("lmi: the closed form ('lyapunov') needs the multiplier formulation")
        if grid is not None or refine is not None or solver is not None:
            raise ValueError("lmi: grid, refine and solver belong to the SDP search (method='sdp')")
        return _closed_form(_SteinProgram.of(As, Gs, norm, objective), As, Gs, Ti, norm, objective, lam, lo, hi)
    solver = solver or "CLARABEL"
    prog = _Program(As, Gs, norm, objective, vertices)
    solves = 0
    search = "fixed" if lam is not None else (
        f"grid {grid or 4} on (rho^2, 1) + {refine or 4} golden-section steps"
        if grid is not None or refine is not None else "")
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

    if lam is not None:
        if not math.isfinite(f(lam)):
            raise RuntimeError(f"lmi: infeasible at lam = {lam:g} (status {statuses[lam]})")
    elif grid is not None or refine is not None:  # the former grid + golden-section search
        grid, refine = int(grid or 4), int(refine or 4)
        ts = np.linspace(0.0, 1.0, grid + 2)[1:-1]
        lams = rho2 + (1.0 - rho2) * ts
        vals = [f(l) for l in lams]
        k = argmin_tied(vals)
        if not math.isfinite(vals[k]):
            raise RuntimeError(f"lmi: infeasible for every multiplier on the grid; statuses {set(statuses.values())}")
        a = lams[k - 1] if k > 0 else lo
        b = lams[k + 1] if k < len(lams) - 1 else hi
        _golden(f, a, b, refine)  # f records the best of every evaluation, grid included
    else:
        search = f"secant on f'(lambda) from the duals, rtol {SEARCH_RTOL:g}"
        if vertices is None:  # λ* of the closed form is this program's optimal multiplier
            star = _lyapunov_search(_SteinProgram.of(As, Gs, norm, objective), lo, hi, None)
            if math.isfinite(star.value) and math.isfinite(f(star.lam)):
                search = f"closed-form optimal lambda (Stein equation, xtol {LYAPUNOV_XTOL:g}), one SDP solve"

        def fg(l: float) -> tuple[float, float]:
            val = f(l)
            return val, (prog.derivative() if math.isfinite(val) else math.nan)

        if not math.isfinite(best["val"]):
            _secant_search(fg, lo, hi)
        if not math.isfinite(best["val"]):
            raise RuntimeError(f"lmi: infeasible at every multiplier tried; statuses {set(statuses.values())}")
    Vs = best["var"]
    Vs = 0.5 * (Vs + Vs.T)
    X = Ti @ Vs @ Ti if objective == "trace" else np.linalg.inv(T @ Vs @ T)
    return LMIResult(shape=0.5 * (X + X.T), lam=float(best["lam"]), objective=float(best["val"]),
                     status=best["status"], solves=solves, lmi_min_eigenvalue=best["min_eig"],
                     formulation="multipliers" if vertices is None else f"vertices ({len(vertices)} LMIs)",
                     search=search, solver_time=prog.solver_time, solver_iterations=prog.iterations)


def _closed_form(prog: _SteinProgram, As: np.ndarray, Gs: np.ndarray, Ti: np.ndarray, norm: str,
                 objective: str, lam: float | None, lo: float, hi: float) -> LMIResult:
    """``rpi_ellipsoid_lmi`` by the closed form, in the scaled coordinates (As, Gs), mapped back by Ti."""
    p = _lyapunov_search(prog, lo, hi, lam)
    if not (math.isfinite(p.value) and np.all(np.isfinite(p.X))):
        raise RuntimeError(f"lmi: the closed form has no finite optimum (at lam = {p.lam:g}: value {p.value}); "
                           "the least RPI shape is singular when (A_cl, W) is not controllable")
    grow = _inflation(p.lam)
    mu = (1.0 - p.lam) * p.shares
    if norm == "inf" and len(mu) < Gs.shape[1]:  # the zero generators' multipliers are 0
        full = np.zeros(Gs.shape[1])
        full[np.linalg.norm(Gs, axis=0) > 0] = mu
        mu = full
    Xs = grow * p.X
    X = Ti @ Xs @ Ti
    objective_value = p.value * grow if objective == "trace" else p.value + As.shape[0] * math.log(grow)
    return LMIResult(shape=0.5 * (X + X.T), lam=float(p.lam), objective=float(objective_value),
                     status="optimal" if p.converged else "optimal_inaccurate", solves=0,
                     lmi_min_eigenvalue=_block_min_eig(As, Gs, norm, objective, p.lam, mu, Xs),
                     formulation="multipliers", method="lyapunov", inflation=float(grow),
                     evaluations=prog.evaluations,
                     search="fixed" if lam is not None else
                     f"grid of 8 on (rho^2, 1), then Brent on the exact f'(lambda), xtol {LYAPUNOV_XTOL:g}")


def lmi_certificate(A_cl: np.ndarray, W: ConvexSet, objective: str = "logdet", *,
                    disturbance: str = "", **kw) -> Certificate:
    """Certificate wrapper of ``rpi_ellipsoid_lmi`` (centre shifted to (I − A_cl)⁻¹c)."""
    t0 = time.perf_counter()
    res = rpi_ellipsoid_lmi(A_cl, W, objective, **kw)
    E = Ellipsoid(c=fixed_point_shift(np.asarray(A_cl, float), W.center), Q=res.shape)
    closed = res.method == "lyapunov"
    params = {"objective": objective, "lambda": res.lam, "rho2": spectral_radius(np.asarray(A_cl)) ** 2,
              "method": res.method,
              "solver": "closed form (Stein equation)" if closed else kw.get("solver") or "CLARABEL",
              "formulation": res.formulation, "solves": res.solves,
              "objective_value": res.objective, "lmi_min_eigenvalue": res.lmi_min_eigenvalue,
              "scaling": "covariance-form error size"}
    params["line_search"] = res.search
    if closed:
        params["solver_options"] = "none (no SDP)"
        params["lambda_evaluations"] = res.evaluations
        params["inflation"] = res.inflation
    else:
        params["solver_options"] = dict(SCS_OPTIONS) if kw.get("solver") == "SCS" else "Clarabel defaults"
        params["sdp_solver_s"] = res.solver_time
        params["sdp_iterations"] = res.solver_iterations
    return Certificate(f"lmi-{objective}", E, heuristic=False, params=params, status=res.status,
                       compute_time=time.perf_counter() - t0, disturbance=disturbance)
