"""Certificates for the lifted delay model under every admissible delay sequence, and JSR bounds.

Model (``workbench.delay.lifted``): η⁺ = A_σ η + F Δv, σ ∈ {0, …, d̄}, Δv ∈ V = box(Δv_max),
so the exogenous set is the zonotope W = F·V (m generators, N = n + m d̄ lifted coordinates for
n states and m inputs: the state, then the last d̄ inputs). The channel admits only
σ_k ≤ σ_{k−1} + 1; a common quadratic Lyapunov function (CQLF) certifies **arbitrary** switching
among the modes, a superset of the channel's sequences, so what it proves holds for every delay
sequence d_k ∈ [0, d̄].

**Common-quadratic RPI ellipsoid** E_r = {η : ηᵀPη ≤ r²}:

1. Precondition (no solve when it fails). A CQLF with decay λ gives JSR ≤ √λ, so it needs
   λ > ρ̂², ρ̂ = max(max_σ ρ(A_σ), JSR lower bound under arbitrary switching). If that lower bound
   is ≥ 1 no CQLF exists; if the lower bound under the channel's own (constrained) switching is
   ≥ 1 the lifted system is not stable at all and no certificate of any kind can exist.
2. LMI over all modes (cvxpy, solver CLARABEL, coordinates scaled by the mean-square error size
   under uniform switching): min tr P s.t. λ P − A_σᵀ P A_σ ⪰ 0 for every σ, P ⪰ I; λ is searched
   on a short grid in (ρ̂², 1) and the first feasible (smallest) value is kept. Solved in its
   conic dual (``_cqlf_dual``: P is the equality's multiplier), whose constraint map is sparse.
3. S-procedure for the radius, lossless: for each mode σ and vertex w of W,
   max_{ηᵀPη ≤ r²} ‖A_σ η + w‖_P = r·max_{‖z‖≤1} ‖M_σ z + b/r‖ with M_σ = L⁻¹A_σL, b = L⁻¹w,
   P⁻¹ = LLᵀ: a trust-region subproblem whose dual is the 1-D multiplier search
   min_{μ > λ_max(MᵀM)} μ + ‖b‖² + gᵀ(μI − MᵀM)⁻¹g, g = Mᵀb (Boyd & Vandenberghe, App. B; exact
   because the S-procedure is lossless for one quadratic constraint). Convexity in w puts the
   worst w at a vertex. The smallest r with growth ≤ 1 is found by bisection on these exact values.
4. Proof mode by mode: the growth γ_σ = max_{η∈E, w∈W} gauge_E(A_σ η + w) is bracketed by the dual
   (upper) and a primal point (lower); ``proved`` iff every γ_σ upper bound ≤ 1 − margin, and
   ``workbench.certificates.exact.check_rpi`` per mode must agree. Both are a ``Proof`` whose
   ``parts`` are the modes' proofs (``exact_mode_checks``, ``api_mode_checks``). ``check_rpi``
   proves each mode from S-procedure multipliers, a τ per mode and vertex, checked in ball
   arithmetic (the module docstring of ``exact``); they are exported per mode under
   ``proof.check_rpi``.

**JSR bounds.** Lower: max over products Π of length k ≤ L of ρ(Π)^{1/k} (every product for
arbitrary switching; periodic admissible sequences, wrap-around included, for the channel's
constrained switching). Upper: max_σ ‖A_σ‖_P for the CQLF P found (a norm, hence ≥ JSR).
References: Jungers, *The Joint Spectral Radius*, Springer 2009; Blondel & Nesterov 2005;
Ando & Shih, SIAM J. Matrix Anal. Appl. 19(2), 1998 (CQLF bound).
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Sequence

import cvxpy as cp
import numpy as np

from ..jsonio import to_jsonable
from ..sets import Box, Ellipsoid, Zonotope
from ..sets.trust_region import ball_max_sq_norm, trust_region_max
from ..synthesis.lqr import spectral_radius
from ..ties import argmax_tied
from .exact import Proof, check_rpi, conjunction

SOLVER = "CLARABEL"
#: λ grid for the CQLF, as fractions t of (ρ̂², 1): λ = ρ̂² + t(1 − ρ̂²), smallest first.
LAMBDA_FRACTIONS = (0.08, 0.3, 0.7)
BENCH_TARGET_S = 5.0
MODE_METHOD = "exact trust-region check per mode and vertex of W"
MODE_REFERENCE = "Moré & Sorensen (1983), trust-region subproblem per mode and vertex of W"


# ----------------------------------------------------------------------------- JSR bounds

@dataclass(frozen=True)
class JSRBound:
    value: float
    sequence: tuple[int, ...]
    length: int
    products: int
    switching: str  # 'arbitrary' or 'constrained'


def jsr_lower_bound(modes: Sequence[np.ndarray], max_length: int = 6, *, d_max: int | None = None,
                    max_products: int = 6000) -> JSRBound:
    """max ρ(A_{s_k}⋯A_{s_1})^{1/k} over sequences of length k ≤ ``max_length``.

    ``d_max=None``: every sequence (arbitrary switching). Otherwise only sequences whose periodic
    repetition obeys the channel rule s_{t+1} ≤ s_t + 1 (wrap-around s_1 ≤ s_k + 1 included), so
    the bound is a lower bound of the constrained JSR. Products are built depth first (one matrix
    product per node); the depth stops early once ``max_products`` would be exceeded.
    """
    mats = [np.asarray(M, float) for M in modes]
    p = len(mats)
    best, best_seq, count, reached = -1.0, (), 0, 0
    constrained = d_max is not None
    stack = [((i,), mats[i]) for i in range(p)]
    while stack:
        seq, prod = stack.pop()
        k = len(seq)
        if count >= max_products:
            break
        count += 1
        reached = max(reached, k)
        if not constrained or seq[0] <= seq[-1] + 1:
            r = spectral_radius(prod) ** (1.0 / k)
            if r > best:
                best, best_seq = r, seq
        if k < max_length:
            nxt = range(p) if not constrained else range(min(seq[-1] + 1, p - 1) + 1)
            for i in nxt:
                stack.append((seq + (i,), mats[i] @ prod))
    return JSRBound(float(best), tuple(int(s) for s in best_seq), int(reached), count,
                    "constrained" if constrained else "arbitrary")


# ----------------------------------------------------------------------------- exact check

def _trs_max(M: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each column b of B: (upper, lower) bounds of max_{‖z‖≤1} ‖Mz + b‖² (trust-region
    subproblem, ``workbench.sets.trust_region``: exact dual value and a primal point)."""
    return ball_max_sq_norm(M, B)


def zonotope_vertices(W: Zonotope) -> np.ndarray:
    """Every vertex candidate c + G s, s ∈ {±1}^m (m ≤ 16), one per row."""
    m = W.G.shape[1]
    if m > 16:
        raise ValueError(f"exact check: {m} generators; at most 16 are enumerated")
    if m == 0:
        return W.center.reshape(1, -1)
    S = np.array(np.meshgrid(*([[-1.0, 1.0]] * m), indexing="ij")).reshape(m, -1).T
    return W.center + S @ W.G.T


def exact_mode_checks(E: Ellipsoid, modes: Sequence[np.ndarray], W: Zonotope, *,
                      margin: float = 1e-9) -> Proof:
    """γ_σ = max_{η∈E, w∈W} gauge_E(A_σ η + w) per mode, bracketed exactly (trust-region dual and
    primal point per vertex of W): one ``Proof`` per mode in ``parts`` (``details``: ``mode``,
    ``worst_vertex``, the row of ``zonotope_vertices`` with the largest upper bound), and their
    conjunction (E must be RPI for every mode, so a refuted mode refutes the certificate).

    Per mode: ``proved`` iff every upper bound is ≤ 1 − margin; ``refuted`` iff a primal point
    exceeds 1 + margin (its e ∈ E and vertex w are the witness); ``undecided`` otherwise.
    """
    c, L = np.asarray(E.center, float), np.asarray(E.L, float)
    Vw = zonotope_vertices(W)
    parts = []
    for i, A in enumerate(modes):
        A = np.asarray(A, float)
        M = np.linalg.solve(L, A @ L)
        Bv = np.linalg.solve(L, (A @ c)[:, None] + Vw.T - c[:, None])
        up, _, Z = trust_region_max(M.T @ M, M.T @ Bv, (Bv * Bv).sum(axis=0))
        lo = ((M @ Z + Bv) ** 2).sum(axis=0)
        gu, gl = np.sqrt(np.maximum(up, 0)), np.sqrt(np.maximum(lo, 0))
        j = argmax_tied(gu)  # w and −w of a symmetric W tie: the first vertex, not round-off's
        jl = argmax_tied(gl)
        g_up, g_lo = float(gu.max()), float(gl.max())
        witness = None
        if g_up <= 1 - margin:
            verdict, why = "proved", f"mode {i}: growth {g_up:.12g} <= 1 - {margin:.1e}"
        elif g_lo > 1 + margin:
            verdict, why = "refuted", f"mode {i}: the witness successor has gauge {g_lo:.12g} > 1 + {margin:.1e}"
            witness = {"e": c + L @ Z[:, jl], "w": Vw[jl], "value": g_lo, "z": Z[:, jl]}
        else:
            verdict, why = "undecided", f"mode {i}: growth in [{g_lo:.12g}, {g_up:.12g}] is not below 1 - {margin:.1e}"
        parts.append(Proof(verdict, MODE_METHOD, g_up, g_lo, margin, math.nan, why, witness, MODE_REFERENCE,
                           {"mode": i, "worst_vertex": int(j), "vertices": int(len(Vw))}))
    return conjunction(parts, f"{MODE_METHOD}, every mode", necessary=True, reference=MODE_REFERENCE)


def api_mode_checks(E: Ellipsoid, modes: Sequence[np.ndarray], W: Zonotope) -> Proof:
    """``workbench.certificates.exact.check_rpi(E, A_σ, W)`` per mode (the shared exact check, with
    its multipliers checked in ball arithmetic), in ``parts``, and their conjunction."""
    return conjunction([check_rpi(E, np.asarray(A, float), W) for A in modes], "check_rpi per mode",
                       necessary=True)


# ----------------------------------------------------------------------------- the certificate

def _scaling(modes: Sequence[np.ndarray], G: np.ndarray, iters: int = 3000) -> np.ndarray:
    """√diag Σ, Σ = (1/p) Σ_σ A_σ Σ A_σᵀ + GGᵀ (mean-square size under uniform switching)."""
    S = G @ G.T if G.size else np.eye(modes[0].shape[0])
    Q = S.copy()
    for _ in range(iters):
        S_new = sum(M @ S @ M.T for M in modes) / len(modes) + Q
        if not np.all(np.isfinite(S_new)) or np.abs(S_new).max() > 1e12:
            break
        S = S_new
    sig = np.sqrt(np.clip(np.diag(S), 0, None))
    pos = sig[sig > 0]
    return np.where(sig > 0, sig, pos.min() if pos.size else 1.0)


def solve_clarabel(prob) -> None:
    """Solve with Clarabel's supernodal LDL (faer, one thread) where the build has it, else with
    its default: the KKT systems of the CQLF LMI have dense N(N + 1)/2-square cone blocks (465
    for N = 30), on which the default scalar QDLDL is about 2× slower (measured,
    ``bench_switched_lmi``)."""

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        try:
            prob.solve(solver=SOLVER, direct_solve_method="faer", max_threads=1)
        except (cp.SolverError, ValueError, TypeError, AttributeError):
            prob.solve(solver=SOLVER)


def _cqlf_dual(modes_s: Sequence[np.ndarray], lam: float) -> tuple[str, np.ndarray | None]:
    """P of the CQLF LMI from its conic dual (same optimum, a smaller KKT system).

    Primal: min tr P s.t. P − I ⪰ 0 (multiplier Z_0), λP − A_σᵀPA_σ ⪰ 0 (multipliers Z_σ).
    Dual:   max tr Z_0 s.t. Z_0 + Σ_σ (λ Z_σ − A_σ Z_σ A_σᵀ) = I, Z_0, Z_σ ⪰ 0,
    and P is the multiplier of the (symmetric) equality, read off its upper triangle: cvxpy's
    dual of the strict upper triangle is 2P_ij (each off-diagonal entry appears twice in ⟨P, ·⟩).
    Here the constraint matrix is sparse (A_σ Z A_σᵀ touches few entries per row), unlike the
    primal's A_σᵀPA_σ, whose every entry depends on all of P. Nothing rests on the solver's
    accuracy: P is symmetrised, and ``switched_rpi_ellipsoid`` checks it exactly.
    """

    N = modes_s[0].shape[0]
    Z0 = cp.Variable((N, N), PSD=True)
    Zs = [cp.Variable((N, N), PSD=True) for _ in modes_s]
    expr = Z0 + sum(lam * Z - M @ Z @ M.T for Z, M in zip(Zs, modes_s))
    off, diag = cp.upper_tri(expr) == 0, cp.diag(expr) == 1
    prob = cp.Problem(cp.Maximize(cp.trace(Z0)), [off, diag])
    try:
        solve_clarabel(prob)
    except cp.SolverError as exc:
        return f"solver_error: {exc}", None
    if prob.status not in ("optimal", "optimal_inaccurate") or diag.dual_value is None:
        return str(prob.status), None
    iu = np.triu_indices(N, 1)
    P = np.diag(np.asarray(diag.dual_value, float).ravel())
    P[iu] = 0.5 * np.asarray(off.dual_value, float).ravel()
    P = np.triu(P) + np.triu(P, 1).T
    if np.trace(P) < 0:  # the sign convention of equality multipliers
        P = -P
    return str(prob.status), P


def _cqlf(modes_s: Sequence[np.ndarray], lam: float) -> tuple[str, np.ndarray | None]:
    """min tr P s.t. λP − A_σᵀPA_σ ⪰ 0 ∀σ, P ⪰ I: the dual form first, the primal if it fails."""
    st, P = _cqlf_dual(modes_s, lam)
    if P is not None and np.all(np.isfinite(P)):
        return st, P

    N = modes_s[0].shape[0]
    P = cp.Variable((N, N), symmetric=True)
    cons = [P >> np.eye(N)]
    for M in modes_s:
        Lm = lam * P - M.T @ P @ M
        cons.append(0.5 * (Lm + Lm.T) >> 0)
    prob = cp.Problem(cp.Minimize(cp.trace(P)), cons)
    try:
        solve_clarabel(prob)
    except cp.SolverError as exc:
        return f"dual: {st}; primal: solver_error: {exc}", None
    if prob.status not in ("optimal", "optimal_inaccurate") or P.value is None:
        return f"dual: {st}; primal: {prob.status}", None
    return str(prob.status), np.array(P.value)


def _growth(Lc: np.ndarray, modes: Sequence[np.ndarray], V: np.ndarray, r: float) -> float:
    """max_σ,w upper bound of gauge of A_σ η + w over η ∈ E_r (E_r = {Lc z r : ‖z‖ ≤ 1}), exact TRS."""
    g = 0.0
    for A in modes:
        M = np.linalg.solve(Lc, A @ Lc)
        up, _ = _trs_max(M, np.linalg.solve(Lc, V.T) / r)
        g = max(g, float(np.sqrt(up.max())))
    return g


@dataclass(frozen=True)
class SwitchedCertificate:
    """Common-quadratic RPI ellipsoid of η⁺ = A_σ η + w, w ∈ W, for arbitrary switching of the modes."""

    name: str
    d_max: int
    modes: tuple[np.ndarray, ...]
    W: Zonotope
    set: Ellipsoid | None
    status: str
    """'proved', 'refuted', 'undecided', 'no-certificate-exists' or 'solver-failed'."""
    reason: str
    jsr_lower: JSRBound
    jsr_lower_constrained: JSRBound
    jsr_upper: float
    #: ``exact_mode_checks``: the trust-region check per mode (``proof.parts``, one per mode).
    proof: Proof | None = None
    #: ``api_mode_checks``: ``check_rpi`` per mode, with the multipliers of each mode's proof.
    api_proof: Proof | None = None
    params: dict[str, Any] = field(default_factory=dict)
    compute_time: float = 0.0
    disturbance: str = "nominal-increment"
    switching: str = "arbitrary (covers the channel's constrained switching)"

    @property
    def proved(self) -> bool:
        return self.status == "proved"

    @property
    def lifted_dimension(self) -> int:
        return int(self.modes[0].shape[0])

    def to_json(self) -> dict[str, Any]:
        """The export record: certificate, disturbance, status, A_cl_modes, W, set, proof."""
        E = self.set
        st = {"proved": "proved", "refuted": "refuted", "undecided": "undecided"}.get(self.status, "none")
        from .export import FORMAT_VERSION  # the export module reads these records too
        return {
            "format_version": FORMAT_VERSION,
            "certificate": self.name, "disturbance": self.disturbance, "status": st,
            "A_cl_modes": [np.asarray(M).tolist() for M in self.modes],
            "W": {"type": "zonotope", "center": self.W.center.tolist(), "generators": self.W.G.tolist()},
            "set": None if E is None else {"type": "ellipsoid", "center": E.center.tolist(),
                                           "shape": np.asarray(E.Q).tolist()},
            "proof": {"verdict": st, "status_detail": self.status, "reason": self.reason,
                      "method": MODE_METHOD,
                      "modes": [] if self.proof is None else [p.to_json() for p in self.proof.parts],
                      "growth": None if self.proof is None else self.proof.growth,
                      "check_rpi": None if self.api_proof is None else [p.to_json() for p in self.api_proof.parts]},
            "d_max": self.d_max, "lifted_dimension": self.lifted_dimension,
            "switching": self.switching,
            "jsr": {"lower_arbitrary": self.jsr_lower.value, "lower_arbitrary_sequence": list(self.jsr_lower.sequence),
                    "lower_arbitrary_max_length": self.jsr_lower.length,
                    "lower_constrained": self.jsr_lower_constrained.value,
                    "lower_constrained_sequence": list(self.jsr_lower_constrained.sequence),
                    "upper": self.jsr_upper if math.isfinite(self.jsr_upper) else None},
            "params": to_jsonable(self.params, default=float),
            "compute_time": self.compute_time,
        }


def switched_rpi_ellipsoid(modes: Sequence[np.ndarray], W: Zonotope, *, d_max: int | None = None,
                           name: str = "switched-cqlf", disturbance: str = "nominal-increment",
                           jsr_length: int = 6, margin: float = 1e-9) -> SwitchedCertificate:
    """The common-quadratic RPI ellipsoid of the module docstring (steps 1–4), never unverified."""
    t0 = time.perf_counter()
    modes = tuple(np.asarray(M, float) for M in modes)
    dm = len(modes) - 1 if d_max is None else int(d_max)
    lb = jsr_lower_bound(modes, jsr_length)
    lbc = jsr_lower_bound(modes, jsr_length, d_max=len(modes) - 1)
    rho_modes = max(spectral_radius(M) for M in modes)
    base = dict(d_max=dm, modes=modes, W=W, jsr_lower=lb, jsr_lower_constrained=lbc,
                name=name, disturbance=disturbance)
    params: dict[str, Any] = {"solver": SOLVER, "rho_modes": rho_modes, "jsr_length": jsr_length,
                              "scaling": "mean-square size under uniform switching"}
    if lb.value >= 1.0:
        why = (f"JSR lower bound {lb.value:.5f} >= 1 under arbitrary switching (sequence {lb.sequence}): "
               "no common quadratic Lyapunov function exists")
        if lbc.value >= 1.0:
            why += (f"; under the channel's own switching the bound is {lbc.value:.5f} >= 1 "
                    f"(sequence {lbc.sequence}): the lifted loop is not stable, no certificate of any kind can exist")
        return SwitchedCertificate(set=None, status="no-certificate-exists", reason=why, jsr_upper=math.inf,
                                   params=params, compute_time=time.perf_counter() - t0, **base)
    G = W.G
    sig = _scaling(modes, G)
    T, Ti = np.diag(1.0 / sig), np.diag(sig)
    modes_s = [T @ M @ Ti for M in modes]
    rho2 = max(rho_modes, lb.value) ** 2
    P, lam, statuses = None, None, {}
    for t in LAMBDA_FRACTIONS:
        lam_t = rho2 + t * (1.0 - rho2)
        st, Ps = _cqlf(modes_s, lam_t)
        statuses[round(lam_t, 8)] = st
        if Ps is not None:
            P, lam = T @ (0.5 * (Ps + Ps.T)) @ T, lam_t
            break
    params.update(lmi_statuses=statuses, lam=lam, lambda_grid=list(LAMBDA_FRACTIONS))
    if P is None:
        return SwitchedCertificate(set=None, status="solver-failed",
                                   reason=f"CQLF LMI infeasible or failed at every λ on the grid: {statuses}",
                                   jsr_upper=math.inf, params=params,
                                   compute_time=time.perf_counter() - t0, **base)
    # exact JSR upper bound from P: max_σ ‖A_σ‖_P
    w_, U_ = np.linalg.eigh(P)
    if w_.min() <= 0:
        return SwitchedCertificate(set=None, status="solver-failed", reason="the LMI returned P not ⪰ 0",
                                   jsr_upper=math.inf, params=params,
                                   compute_time=time.perf_counter() - t0, **base)
    Lc = U_ @ np.diag(1.0 / np.sqrt(w_))        # Lc Lcᵀ = P⁻¹
    normP = max(float(np.linalg.norm(np.linalg.solve(Lc, M @ Lc), 2)) for M in modes)
    params["norm_P_max"] = normP
    if normP >= 1.0:
        return SwitchedCertificate(set=None, status="undecided",
                                   reason=f"the LMI's P is not a contraction for every mode (max ‖A_σ‖_P = {normP:.6f})",
                                   jsr_upper=normP, params=params,
                                   compute_time=time.perf_counter() - t0, **base)
    V = zonotope_vertices(W) - W.center  # W is centred here (the lifted W is)
    if G.shape[1] == 0 or np.abs(V).max() == 0:
        r = 0.0
        E = None
    else:
        # smallest r with growth(r) ≤ 1 − margin: triangle bound for the bracket, then bisection
        hw = max(float(np.linalg.norm(np.linalg.solve(Lc, v))) for v in V)
        r_hi = hw / (1 - normP) * (1 + 1e-9)
        while _growth(Lc, modes, V, r_hi) > 1 - 10 * margin:
            r_hi *= 1.01
        r_lo = 0.0
        for _ in range(40):
            mid = 0.5 * (r_lo + r_hi)
            if _growth(Lc, modes, V, mid) <= 1 - 10 * margin:
                r_hi = mid
            else:
                r_lo = mid
        r = r_hi
        Q = (r ** 2) * (Lc @ Lc.T)
        E = Ellipsoid(Q=0.5 * (Q + Q.T))
    params["radius"] = r
    if E is None:
        return SwitchedCertificate(set=None, status="proved", reason="W = {0}: the origin is invariant",
                                   jsr_upper=normP, params=params,
                                   compute_time=time.perf_counter() - t0, **base)
    proof = exact_mode_checks(E, modes, W, margin=margin)
    api = api_mode_checks(E, modes, W)
    status = proof.verdict
    reason = f"exact check per mode: worst growth {proof.growth:.9f}"
    api_v = [p.verdict for p in api.parts]
    reason += f"; check_rpi per mode: {api_v}"
    if status == "proved" and not api.proved:
        status = "undecided"
        reason += " (check_rpi does not confirm every mode)"
    return SwitchedCertificate(set=E, status=status, reason=reason, jsr_upper=normP, proof=proof,
                               api_proof=api, params=params, compute_time=time.perf_counter() - t0, **base)


@dataclass(frozen=True)
class SwitchedBox:
    """A box RPI set under arbitrary switching, or why the box iteration cannot give one."""

    set: Any
    rho_abs: float
    proved: bool
    reason: str


def switched_box_bound(modes: Sequence[np.ndarray], W) -> SwitchedBox:
    """Polytopic outer bound under arbitrary switching: the box iteration s ← M s + w̄.

    With M = max_σ |A_σ| (entrywise) and w̄ the half-widths of W's interval hull (W centred at
    0), a box {|η| ≤ s} with M s + w̄ ≤ s is RPI for every mode (|A_σ| s ≤ M s), and the smallest
    one is s* = (I − M)⁻¹ w̄, which exists iff ρ(M) < 1 (Perron–Frobenius). ρ(M) ≥ max_σ ρ(|A_σ|),
    so it fails whenever a single mode's box iteration does. Each mode is then proved with the
    exact facet test (``exact.check_rpi``).
    """

    M = np.max(np.stack([np.abs(np.asarray(A, float)) for A in modes]), axis=0)
    rho = spectral_radius(M)
    if not rho < 1.0:
        return SwitchedBox(None, rho, False, f"rho(max_sigma |A_sigma|) = {rho:.5f} >= 1: the box "
                                             "iteration under switching does not converge")
    lo, hi = W.interval_hull()
    s_star = np.linalg.solve(np.eye(M.shape[0]) - M, 0.5 * (hi - lo))
    E = Box.symmetric(s_star)
    proofs = [check_rpi(E, np.asarray(A, float), W) for A in modes]
    ok = all(p.proved for p in proofs)
    return SwitchedBox(E, rho, ok, "proved for every mode (facet test)" if ok else
                       "; ".join(p.reason for p in proofs if not p.proved))


__all__ = ["api_mode_checks", "solve_clarabel", "exact_mode_checks", "jsr_lower_bound", "JSRBound", "MODE_METHOD",
           "switched_rpi_ellipsoid", "SwitchedCertificate", "zonotope_vertices"]
