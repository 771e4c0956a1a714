"""Exact checks of A_cl E ⊕ W ⊆ E: a three-valued verdict (proved, refuted, undecided).

The one-step growth factor of a set E with centre c is

    γ = min{t ≥ 0 : A_cl E ⊕ W ⊆ c + t(E − c)},

and E is RPI iff γ ≤ 1. A check returns ``proved`` only if a sound upper bound on γ is at most
1 − margin, where the margin (default 1e-9) exceeds the stated round-off of the computation;
``refuted`` only with a witness (e ∈ E, w ∈ W and the gauge of A_cl e + w, above 1 + margin);
``undecided`` otherwise, with the reason. Sampling never proves anything here.

Methods (each exact up to floating-point round-off, which is estimated and must be below the
margin):

* Ellipsoid E = {c + Lz : ‖z‖ ≤ 1}, polytopic W (box, zonotope with ≤ ``MAX_SIGN_VECTORS``
  sign vectors, H-polytope with few vertices): the successor gauge is convex in w, so its
  maximum over W is at a vertex w; for each vertex, max_{‖z‖≤1} ‖Mz + b‖² with M = L⁻¹A_cl L,
  b = L⁻¹(A_cl c + w − c) is a trust-region subproblem. Its value is
  min_{λ ≥ λ_max(MᵀM)} λ + ‖b‖² + Σ_i g_i²/(λ − h_i) (h, V eigenpairs of MᵀM, g = VᵀMᵀb),
  attained at the root of the secular equation Σ g_i²/(λ − h_i)² = 1, or at λ_max in the hard
  case (Moré & Sorensen 1983, "Computing a trust region step"; the S-lemma makes the dual
  exact). Every λ > λ_max gives a sound upper bound; the primal point z(λ) gives the witness.
* Ellipsoid E with an ellipsoidal W, or a zonotope W with too many generators (outer-bounded
  by its generators' ellipsoid is NOT used: instead the two-ball S-procedure bound
  max ‖Mz + Nξ + d‖² ≤ τ₁ + τ₂ + dᵀd + dᵀK(D_τ − KᵀK)⁻¹Kᵀd, K = [M N], sound for any τ with
  D_τ ≻ KᵀK): an upper bound only, so the verdict may be ``undecided``.
* Polytope E (box, zonotope in low dimension, H-polytope with vertices): the facet test
  h_{A_cl E}(a) + h_W(a) ≤ h_E(a) over every facet normal a, with closed-form supports
  (exact for a box E; for a zonotope the facet normals are the normals of the hyperplanes
  spanned by n − 1 generators).

Offsets. With E = c_E + E₀ and W = w_c + W₀ (E₀, W₀ about the origin), the successor of
e = c_E + e₀ is c_E + (A_cl e₀ + ω + ρ), ω ∈ W₀, with the translation residual

    ρ = A_cl c_E + w_c − c_E,

so A_cl E ⊕ W ⊆ E iff A_cl E₀ ⊕ W₀ ⊕ {ρ} ⊆ E₀: every check works on the centred sets and ρ. ρ
is computed exactly in rational arithmetic from the stored floats (``translation_residual``;
a box's centre is (lo + hi)/2 exactly), then rounded once (relative error ≤ u, charged to the
round-off). Subtracting large centres in floating point instead loses |c|·u, which is the whole
radius once |c|/radius ≈ 1/u; carried this way the verdict does not depend on the offset. A set
whose centre is not known exactly (an H-polytope) keeps its absolute coordinates and pays
u·|c| in the round-off, so a large offset makes it ``undecided``, never ``proved``.

The minimal-RPI zonotope is proved by its own theorem (``mrpi.mrpi_proof``), not here.

Self-validating ellipsoid proofs (``ball_check_vertices``, ``ball_check_two_multiplier``). The
floating-point pass above is only the first pass: an ellipsoid it calls ``proved`` is proved only
when S-procedure multipliers taken from its solution pass a check in ball arithmetic (python-flint
arb), and the multipliers travel with the proof (``Proof.multipliers``), so anyone can re-check
them. In the centred coordinates x = e − c, E₀ = {x : xᵀPx ≤ 1} with P = Q⁻¹ (Q the stored shape,
times scale²), the successor of x under the vertex ω_i of W₀ is A_cl x + w̃_i with

    w̃_i = ρ + ω_i,   ρ = A_cl c_E + w_c − c_E (exact, above).

A_cl E ⊕ W ⊆ E iff for every vertex i: xᵀPx ≤ 1 ⇒ (A_cl x + w̃_i)ᵀP(A_cl x + w̃_i) ≤ 1 (the
successor gauge is convex in w). One quadratic constraint: by the S-lemma (exact, Slater holds at
x = 0) this holds iff some τ_i ≥ 0 makes 1 − (A_cl x + w̃_i)ᵀP(A_cl x + w̃_i) − τ_i(1 − xᵀPx) ≥ 0
for all x, i.e.

    M_i(τ_i) = [[τ_i P − A_clᵀPA_cl,  −A_clᵀPw̃_i], [−w̃_iᵀPA_cl,  1 − τ_i − w̃_iᵀPw̃_i]] ⪰ 0

(τ_i ≤ 1 follows from the corner entry). The check proves M_i(τ_i) ≻ 0 from an LDLᵀ in ball
arithmetic: its pivots are those of S(τ) = τP − A_clᵀPA_cl and then the Schur complement
s_i = 1 − τ − w̃_iᵀR(τ)w̃_i, R = P + PA_cl S⁻¹A_clᵀP; proved iff every pivot's lower bound is > 0.
τ_i is the secular root λ_i of the vertex's trust-region problem (in z = L⁻¹x coordinates the
same matrix up to the congruence diag(L⁻¹, 1), and s_i = 1 − γ_i² there), moved inside the
interval where the vertex's Schur complement is at least half its float slack, and vertices
share a τ where those intervals overlap (so one factorisation of S serves many vertices). P is
enclosed by an arb inverse of Q; every stored float is an exact dyadic rational; ρ is the exact
rational above. A failed ball check makes the verdict ``undecided``, never ``refuted`` (a
refutation needs the float witness).

An ellipsoidal W = w_c + {ω : ωᵀQ_W⁻¹ω ≤ 1} (or a zonotope W with too many vertices, relaxed to
{Gσ : σᵀσ ≤ m}): with ω = Gν and νᵀΠν ≤ 1 (G = I, Π = Q_W⁻¹; or G, Π = I/m) two multipliers
τ, μ ≥ 0 with

    [[τP − AᵀPA, −AᵀPG, −AᵀPρ], [−GᵀPA, μΠ − GᵀPG, −GᵀPρ], [−ρᵀPA, −ρᵀPG, 1 − τ − μ − ρᵀPρ]] ⪰ 0

suffice (the S-procedure with two constraints is sufficient, not necessary); τ, μ are the τ₁, τ₂
of the two-ball bound above, and the (n + dim ν + 1)-matrix is factorised in ball arithmetic.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field, replace
from fractions import Fraction
from typing import Any, Sequence

import numpy as np
import scipy.linalg
import scipy.optimize
from flint import arb, arb_mat, ctx

from ..jsonio import to_jsonable
from ..sets import Box, ConvexSet, Ellipsoid, HPolytope, Zonotope
from ..sets.trust_region import trust_region_max
from ..ties import argmax_tied, exceeds

#: The three verdicts of every proof in the package (``Proof.verdict``).
VERDICTS = ("proved", "refuted", "undecided")
#: γ must be at most 1 − PROOF_MARGIN for ``proved`` (and above 1 + PROOF_MARGIN for ``refuted``).
PROOF_MARGIN = 1e-9
#: Largest number of sign vectors enumerated for a zonotope or box W (2¹⁶).
MAX_SIGN_VECTORS = 2**16
#: Largest number of (n − 1)-subsets of generators for the zonotope facet test.
MAX_FACET_SUBSETS = 20000
_EPS = np.finfo(float).eps


@dataclass(frozen=True)
class Proof:
    """The verdict of one exact check, with the numbers that support it.

    ``growth`` is the computed γ (for ``proved``: a sound upper bound up to ``roundoff``),
    ``growth_lower`` a value attained by the witness (≤ γ). ``witness`` (refuted only) holds
    ``e`` (a point of E), ``w`` (a point of W) and ``value``, the gauge of A_cl e + w in E.
    ``parts``: for a proof of several inclusions at once (every mode of a switched system, every
    block of a product set; ``conjunction``), the proof of each, in order; empty otherwise.
    """

    verdict: str
    method: str
    growth: float
    growth_lower: float
    margin: float
    roundoff: float
    reason: str = ""
    witness: dict | None = None
    reference: str = ""
    details: dict[str, Any] = field(default_factory=dict)
    #: The S-procedure multipliers a proved ellipsoid rests on and their ball-arithmetic check
    #: (module docstring, Self-validating ellipsoid proofs); None for other methods.
    multipliers: dict | None = None
    parts: tuple["Proof", ...] = ()

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"Proof.verdict must be one of {VERDICTS}, got {self.verdict!r}")

    @property
    def proved(self) -> bool:
        return self.verdict == "proved"

    @property
    def refuted(self) -> bool:
        return self.verdict == "refuted"

    def to_json(self) -> dict:
        """Plain JSON-ready dict (lists for arrays, None for non-finite numbers: ``jsonio``'s rule)."""
        return to_jsonable({"verdict": self.verdict, "method": self.method, "growth": self.growth,
                            "growth_lower": self.growth_lower, "margin": self.margin,
                            "roundoff": self.roundoff, "reason": self.reason, "reference": self.reference,
                            "witness": self.witness, "details": self.details,
                            "multipliers": self.multipliers,
                            "parts": [p.to_json() for p in self.parts]})


def decide(growth_upper: float, growth_lower: float, *, method: str, margin: float, roundoff: float,
           witness: dict | None = None, reference: str = "", details: dict | None = None,
           reason: str = "") -> Proof:
    """The verdict from bounds γ_lower ≤ γ ≤ γ_upper (both up to ``roundoff``)."""
    margin_used = max(margin, 10.0 * roundoff)
    details = dict(details or {})
    if growth_upper <= 1.0 - margin_used:
        return Proof("proved", method, growth_upper, growth_lower, margin_used, roundoff,
                     reason or f"growth {growth_upper:.12g} <= 1 - {margin_used:.1e}",
                     None, reference, details)
    if growth_lower > 1.0 + margin_used and witness is not None:
        return Proof("refuted", method, growth_upper, growth_lower, margin_used, roundoff,
                     reason or f"witness successor has gauge {growth_lower:.12g} > 1 + {margin_used:.1e}",
                     witness, reference, details)
    why = reason or (f"growth in [{growth_lower:.12g}, {growth_upper:.12g}] is not below 1 - {margin_used:.1e}"
                     + ("" if growth_lower <= 1.0 + margin_used else " and no witness was found"))
    return Proof("undecided", method, growth_upper, growth_lower, margin_used, roundoff, why,
                 witness if growth_lower > 1.0 else None, reference, details)


def undecided(method: str, reason: str, margin: float = PROOF_MARGIN) -> Proof:
    return Proof("undecided", method, math.inf, 0.0, margin, math.nan, reason)


def conjunction(parts: Sequence[Proof], method: str, *, necessary: bool, witness: dict | None = None,
                reference: str = "", details: dict | None = None) -> Proof:
    """The proof of "every part holds" from the parts' proofs (kept in ``Proof.parts``).

    ``proved`` iff every part is proved (the parts are sufficient together). ``necessary``: each
    part is also necessary for the whole (E RPI for every mode of a switched system), so a
    refuted part refutes the whole with its own witness, and the parts' lower bounds bound the
    whole's γ from below. Otherwise (a block of a product checked against a bound of its
    coupling) a refuted part refutes nothing: the whole is ``refuted`` only with ``witness``, a
    witness the caller has checked for the whole (its ``value`` the gauge there), else
    ``undecided``. γ is bounded by the largest part's growth.
    """
    parts = tuple(parts)
    if not parts:
        raise ValueError("conjunction: needs at least one part")
    verdicts = [p.verdict for p in parts]
    growth = max(p.growth for p in parts)
    margin = max(p.margin for p in parts)
    roundoff = max((p.roundoff for p in parts if math.isfinite(p.roundoff)), default=math.nan)
    worst = argmax_tied([p.growth for p in parts])
    details = {"parts": len(parts), **(details or {})}
    common = dict(reference=reference, details=details, parts=parts)
    # a part's lower bound bounds the whole's γ only where the part is necessary
    lower = max(q.growth_lower for q in parts) if necessary else 0.0
    if all(v == "proved" for v in verdicts):
        return Proof("proved", method, growth, lower, margin, roundoff,
                     f"all {len(parts)} parts proved; the largest growth {growth:.12g} (part {worst})", **common)
    if necessary and "refuted" in verdicts:
        i = verdicts.index("refuted")
        p = parts[i]
        return Proof("refuted", method, growth, lower, margin, roundoff, f"part {i}: {p.reason}", p.witness,
                     **common)
    if witness is not None:
        return Proof("refuted", method, growth, float(witness["value"]), margin, roundoff,
                     f"part {witness.get('part', '?')}: the witness successor has gauge {witness['value']:.12g} "
                     f"> 1 + {margin:.1e} in the whole set", witness, **common)
    i = next(k for k, v in enumerate(verdicts) if v != "proved")
    return Proof("undecided", method, growth, lower, margin, roundoff,
                 f"part {i} is {verdicts[i]}: {parts[i].reason}"
                 + ("" if necessary or verdicts[i] != "refuted" else
                    " (a part's refutation is not one of the whole)"), **common)


# ----------------------------------------------------------------------------------------- #
# vertices of W
# ----------------------------------------------------------------------------------------- #
def polytope_vertices(W: ConvexSet, max_vertices: int = MAX_SIGN_VECTORS) -> np.ndarray | None:
    """A finite set whose convex hull is W (vertices, possibly with some non-vertex points of W),
    or None when W is not a polytope with at most ``max_vertices`` of them."""
    if isinstance(W, Box):
        keep = np.flatnonzero(W.radius > 0)
        if 2 ** len(keep) > max_vertices:
            return None
        signs = _sign_vectors(len(keep))
        V = np.tile(W.center, (len(signs), 1))
        V[:, keep] += signs * W.radius[keep]
        return V
    if isinstance(W, Zonotope):
        G = W.G[:, np.linalg.norm(W.G, axis=0) > 0]
        if 2 ** G.shape[1] > max_vertices:
            return None
        return W.center + _sign_vectors(G.shape[1]) @ G.T
    if isinstance(W, HPolytope):
        try:
            return W.vertices()
        except ValueError:
            return None
    return None


def _sign_vectors(m: int) -> np.ndarray:
    """All 2^m vectors of ±1, (2^m, m)."""
    if m == 0:
        return np.zeros((1, 0))
    bits = (np.arange(2**m)[:, None] >> np.arange(m)[None, :]) & 1
    return 2.0 * bits - 1.0


# ----------------------------------------------------------------------------------------- #
# offsets: exact centres and the translation residual
# ----------------------------------------------------------------------------------------- #
def exact_center(S: ConvexSet) -> list[Fraction] | None:
    """S's centre as exact rationals (a box: (lo + hi)/2, which ``Box.center`` rounds), or None
    for a set whose centre is not an exact function of its stored floats (an H-polytope)."""
    if isinstance(S, Box):
        return [(Fraction(float(a)) + Fraction(float(b))) / 2 for a, b in zip(S.lo, S.hi)]
    if isinstance(S, (Zonotope, Ellipsoid)):
        return [Fraction(float(x)) for x in S.center]
    return None


def translation_residual(A_cl: np.ndarray, c_E, w_c) -> list[Fraction]:
    """ρ = A_cl c_E + w_c − c_E in exact rational arithmetic (every float is a dyadic rational;
    ``c_E`` and ``w_c`` may be float arrays or lists of Fractions)."""
    A = np.asarray(A_cl, float)
    n = A.shape[0]
    cf = [x if isinstance(x, Fraction) else Fraction(float(x)) for x in c_E]
    wf = [x if isinstance(x, Fraction) else Fraction(float(x)) for x in w_c]
    if not any(cf) and not any(wf):
        return [Fraction(0)] * n
    Af = [[Fraction(float(v)) for v in row] for row in A]
    return [sum((Af[i][j] * cf[j] for j in range(n) if Af[i][j] and cf[j]), Fraction(0)) + wf[i] - cf[i]
            for i in range(n)]


def _offset(E: ConvexSet, A: np.ndarray, W: ConvexSet) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(c_E, w_c, ρ, err): the centres used (floats), ρ = A c_E + w_c − c_E rounded once from its
    exact value, and an absolute bound ``err`` on what the floats leave out (the rounding of ρ,
    and u·|c| for a centre that is not exact, see the module docstring), in ‖·‖₂."""
    cE_exact, w_exact = exact_center(E), exact_center(W)
    n = A.shape[0]
    err = 0.0
    if cE_exact is None:  # an H-polytope E: absolute coordinates, centre 0
        cE_exact = [Fraction(0)] * n
        err += 4.0 * n * _EPS * float(np.abs(E.center).max(initial=0.0)) * (1.0 + float(np.abs(A).sum(axis=1).max()))
    if w_exact is None:
        w_exact = [Fraction(0)] * n
    rho = translation_residual(A, cE_exact, w_exact)
    rho_f = np.array([float(x) for x in rho])
    err += _EPS * float(np.linalg.norm(rho_f))
    return (np.array([float(x) for x in cE_exact]), np.array([float(x) for x in w_exact]), rho_f, err)


def centred_vertices(W: ConvexSet, max_vertices: int = MAX_SIGN_VECTORS) -> tuple[np.ndarray, float] | None:
    """(D, err): W ⊆ w_c + conv(rows of D) ⊕ err·B₂ with w_c = ``exact_center(W)`` (0 for an
    H-polytope), D formed without adding the centre (a box: ±r; a zonotope: the sign
    vectors times G, error ≤ ``err``); None when W has too many vertices."""
    if isinstance(W, Box):
        keep = np.flatnonzero(W.radius > 0)
        if 2 ** len(keep) > max_vertices:
            return None
        D = np.zeros((2 ** len(keep), W.dim))
        D[:, keep] = _sign_vectors(len(keep)) * W.radius[keep]
        # r = fl(0.5(hi − lo)) is within u/2 of the true half-width (exact when lo, hi are close)
        return D, _EPS * float(np.linalg.norm(W.radius))
    if isinstance(W, Zonotope):
        G = W.G[:, np.linalg.norm(W.G, axis=0) > 0]
        if 2 ** G.shape[1] > max_vertices:
            return None
        err = (G.shape[1] + 1) * _EPS * float(np.linalg.norm(np.abs(G).sum(axis=1)))
        return _sign_vectors(G.shape[1]) @ G.T, err
    V = polytope_vertices(W, max_vertices)
    if V is None:
        return None
    return V, 8.0 * W.dim * _EPS * float(np.abs(V).max(initial=0.0)) * math.sqrt(W.dim)


# ----------------------------------------------------------------------------------------- #
# ellipsoid E
# ----------------------------------------------------------------------------------------- #
def _ellipsoid_factor(E: Ellipsoid) -> tuple[np.ndarray, float] | None:
    """(L lower-triangular with Q = LLᵀ, cond(L)), or None when Q is not positive definite."""
    try:
        L = np.linalg.cholesky(E.Q)
    except np.linalg.LinAlgError:
        return None
    d = np.abs(np.diag(L))
    if d.min() <= 0:
        return None
    s = np.linalg.svd(L, compute_uv=False)
    return L, float(s[0] / s[-1])


def ellipsoid_growth(E: Ellipsoid, A_cl: np.ndarray, W: ConvexSet, *, margin: float = PROOF_MARGIN,
                     scale: float = 1.0, ball_check: bool = True) -> Proof:
    """Exact γ for E scaled by ``scale`` about its centre (see the module docstring).

    With Q = LLᵀ (L scaled), M = L⁻¹A_cl L and, per vertex ω of W₀ = W − w_c,
    b_ω = L⁻¹(ρ + ω) (ρ = A_cl c + w_c − c, exact before one rounding):
    γ² = max_ω max_{‖z‖≤1} ‖Mz + b_ω‖². The round-off allowance is the relative estimate
    32·n·u·cond(L)·max(1, γ², ‖M‖²) plus ‖L⁻¹‖₂ times the absolute error of ρ and of the vertices
    (``_offset``, ``centred_vertices``), so a large offset cannot hide in the float subtraction.

    That float pass is the first pass only: with ``ball_check`` (the default) a ``proved`` float
    verdict stands only if the S-procedure multipliers τ_i (``vertex_multipliers``) pass
    ``ball_check_vertices``; they are attached as ``Proof.multipliers``. Without it (the
    bisection of ``smallest_inflation``) the verdict is the float pass's alone.
    """
    A = np.asarray(A_cl, float)
    n = A.shape[0]
    fac = _ellipsoid_factor(E)
    if fac is None:
        return undecided("ellipsoid", "E is degenerate (its shape matrix is not positive definite)", margin)
    L, condL = fac
    L = L * scale
    cv = centred_vertices(W)
    ref = "Moré & Sorensen (1983), trust-region subproblem per vertex of W"
    if cv is None:
        return _ellipsoid_growth_bound(E, L, M_of(L, A), A, W, margin, condL, scale, ball_check)
    D, vert_err = cv
    c, w_c, rho, rho_err = _offset(E, A, W)
    M = M_of(L, A)
    H = M.T @ M
    B = scipy.linalg.solve_triangular(L, (D + rho).T, lower=True)  # (n, k) columns b_ω
    value, lam, Z = trust_region_max(H, M.T @ B, (B**2).sum(axis=0))
    # round-off: eigen-decomposition and triangular solves, amplified by cond(L); plus the
    # absolute errors of ρ and of the vertices, in E's gauge (‖L⁻¹‖₂ = 1/σ_min(L))
    size = float(np.max(value)) if value.size else 0.0
    sigma_min = float(np.linalg.svd(L, compute_uv=False)[-1])
    offset_term = (rho_err + vert_err) / max(sigma_min, 1e-300)
    roundoff = 32.0 * n * _EPS * condL * max(1.0, size, float(np.linalg.norm(M, 2)) ** 2) + offset_term
    j = argmax_tied(value)  # vertices tied by symmetry: the first, so the witness is portable
    # the bound is the largest value itself: the tie rule (1e-9 relative) picks the witness only,
    # and a first-of-tied value can sit below the maximum by as much as the proof's margin
    g_up = math.sqrt(max(float(np.max(value)), 0.0)) if value.size else 0.0
    # the witness's value in the centred coordinates (no cancellation against the centres)
    lows = np.linalg.norm(M @ Z + B, axis=0)
    g_lo = float(lows[j])
    jl = argmax_tied(lows)
    if exceeds(lows[jl], g_lo):  # a witness better only by round-off does not replace the first
        g_lo, j = float(lows[jl]), jl
    # e = c + Lz and w = w_c + ω as floats (rounded where the centres are large)
    e = c + L @ Z[:, j]
    witness = {"e": e, "w": w_c + D[j], "value": g_lo, "z": Z[:, j], "w_offset": D[j]}
    proof = decide(g_up, g_lo, method="ellipsoid: trust-region subproblem per vertex of W (exact)",
                   margin=margin, roundoff=roundoff, witness=witness, reference=ref,
                   details={"vertices": int(len(D)), "contraction_norm": float(np.linalg.norm(M, 2)),
                            "cond_L": condL, "scale": scale,
                            "translation_residual_gauge": float(np.linalg.norm(
                                scipy.linalg.solve_triangular(L, rho, lower=True))),
                            "offset_roundoff": offset_term})
    if not (proof.proved and ball_check):
        return proof
    # the float pass is the first pass: the proof rests on its multipliers, checked in balls
    tau = vertex_multipliers(H, M.T @ B, (B**2).sum(axis=0), lam, 0.5 * (1.0 + g_up * g_up))
    rho_x = _exact_rho(E, A, W)
    struct = _vertex_structure(W)
    if struct is None:
        return _ball_failed(proof, f"W has more than {MAX_BALL_VERTICES} explicit vertices for the ball check")
    G_x, signs, verts, order = struct
    res = ball_check_vertices(E.Q, A, rho_x, G_x, signs, tau, vertices=verts, scale=scale)
    mult = {"form": "s-lemma per vertex", "tau": tau, "scale": float(scale), "vertex_order": order,
            "ball_check": res}
    if not res["proved"]:
        return _ball_failed(replace(proof, multipliers=mult), res["reason"])
    return replace(proof, multipliers=mult, reason=f"{proof.reason}; {res['reason']}")


def _ball_failed(proof: Proof, why: str) -> Proof:
    """The float pass said proved but the ball check did not: undecided (never refuted)."""
    return replace(proof, verdict="undecided", witness=None,
                   reason=f"the float pass gives {proof.reason}, but the ball-arithmetic check of its "
                          f"S-procedure multipliers does not prove it: {why}")


def _exact_rho(E: ConvexSet, A: np.ndarray, W: ConvexSet) -> list[Fraction]:
    """ρ = A c_E + w_c − c_E exactly (w_c = 0 for a W without an exact centre, as ``_offset``)."""
    n = A.shape[0]
    return translation_residual(A, exact_center(E) or [Fraction(0)] * n, exact_center(W) or [Fraction(0)] * n)


def _vertex_structure(W: ConvexSet):
    """(G, signs, vertices, order) for the ball check, in the row order of ``centred_vertices``:
    a box: G = the exact half-widths (hi − lo)/2 on the coordinates with a positive width; a
    zonotope: its non-zero generators; both with the sign vectors of ``_sign_vectors``; another
    polytope: its vertices (absolute, w_c = 0), or None above ``MAX_BALL_VERTICES``."""
    n = W.dim
    if isinstance(W, Box):
        keep = np.flatnonzero(W.radius > 0)
        G = [[Fraction(0)] * len(keep) for _ in range(n)]
        for j, i in enumerate(keep):
            G[i][j] = (Fraction(float(W.hi[i])) - Fraction(float(W.lo[i]))) / 2
        return G, _sign_vectors(len(keep)), None, "box: sign vectors over the coordinates with a positive width"
    if isinstance(W, Zonotope):
        Gf = W.G[:, np.linalg.norm(W.G, axis=0) > 0]
        return Gf, _sign_vectors(Gf.shape[1]), None, "zonotope: sign vectors over the non-zero generators"
    V = polytope_vertices(W)
    if V is None or len(V) > MAX_BALL_VERTICES:
        return None
    return None, np.zeros((len(V), 0)), [[Fraction(float(x)) for x in v] for v in V], "polytope: its vertices"


def M_of(L: np.ndarray, A: np.ndarray) -> np.ndarray:
    """M = L⁻¹ A L."""
    return scipy.linalg.solve_triangular(L, A @ L, lower=True)


def _ellipsoid_growth_bound(E, L, M, A, W, margin, condL, scale=1.0, ball_check=True) -> Proof:
    """Sound upper bound for an ellipsoidal (or many-generator) W: the two-ball S-procedure.

    A ``proved`` float bound is proved only when its multipliers (τ, μ) = (τ₁, τ₂) pass
    ``ball_check_two_multiplier`` (module docstring)."""
    n = A.shape[0]
    c, w_c, rho, rho_err = _offset(E, A, W)
    if isinstance(W, Ellipsoid):
        N = scipy.linalg.solve_triangular(L, W.L, lower=True)
        ball = "l2"
    elif isinstance(W, (Zonotope, Box)):
        G = np.diag(W.radius) if isinstance(W, Box) else W.G
        N = scipy.linalg.solve_triangular(L, G, lower=True)
        # W = {Gσ : ‖σ‖∞ ≤ 1} ⊆ {Gσ : ‖σ‖₂ ≤ √m}: a sound relaxation
        N = N * math.sqrt(G.shape[1])
        ball = "linf relaxed to l2"
    else:
        return undecided("ellipsoid", f"no exact or bounding method for W of type {type(W).__name__}", margin)
    d = scipy.linalg.solve_triangular(L, rho, lower=True)  # ρ exact before one rounding
    K = np.hstack([M, N])
    KtK = K.T @ K
    Ktd = K.T @ d
    nz, m = M.shape[1], N.shape[1]

    def bound(logt: np.ndarray) -> float:
        t1, t2 = np.exp(logt)
        D = np.concatenate([np.full(nz, t1), np.full(m, t2)])
        S = np.diag(D) - KtK
        try:
            C = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            return math.inf
        y = scipy.linalg.solve_triangular(C, Ktd, lower=True)
        return float(t1 + t2 + d @ d + y @ y)

    mn = float(np.linalg.norm(M, 2)) ** 2
    MtM, MtN, NtN = M.T @ M, M.T @ N, N.T @ N

    def tau2_for(t1: float) -> float:
        # the smallest τ₂ with D_τ ⪰ KᵀK for this τ₁ (Schur complement), nudged inside
        S = NtN + MtN.T @ np.linalg.solve(t1 * np.eye(nz) - MtM, MtN)
        lam = float(np.linalg.eigvalsh(0.5 * (S + S.T))[-1])
        return lam * (1 + 1e-10) + 1e-300

    def over_t1(x: float) -> float:
        t1 = mn * (1 + math.exp(x)) + 1e-300
        return bound(np.log([t1, tau2_for(t1)]))

    # one free multiplier: τ₂ follows from τ₁, and a bounded 1-D search settles τ₁
    res = scipy.optimize.minimize_scalar(lambda x: min(over_t1(x), 1e300), bounds=(-30.0, 6.0),
                                         method="bounded", options={"xatol": 1e-10})
    x_best = res.x if over_t1(res.x) <= over_t1(-30.0) else -30.0
    val = over_t1(x_best)
    g_up = math.sqrt(val) if math.isfinite(val) else math.inf
    # a lower bound from the support points in the top singular direction
    u, s, vt = np.linalg.svd(K)
    cand = []
    for sgn in (1.0, -1.0):
        z = sgn * vt[0, :nz]
        xi = sgn * vt[0, nz:]
        z = z / max(np.linalg.norm(z), 1e-300)
        xi = xi / max(np.linalg.norm(xi), 1e-300)
        cand.append((float(np.linalg.norm(M @ z + N @ xi + d)), z, xi))
    g_lo, z, xi = cand[argmax_tied([t[0] for t in cand])]  # ±v tie: the + sign
    e = c + L @ z
    w = w_c + (W.L @ xi if isinstance(W, Ellipsoid) else np.zeros(n))
    witness = {"e": e, "w": w, "value": g_lo} if isinstance(W, Ellipsoid) else None
    sigma_min = float(np.linalg.svd(L, compute_uv=False)[-1])
    roundoff = (32.0 * n * _EPS * condL * max(1.0, val if math.isfinite(val) else 1.0)
                + rho_err / max(sigma_min, 1e-300))
    proof = decide(g_up, g_lo if witness else 0.0, method=f"ellipsoid: two-ball S-procedure bound ({ball}), sound upper bound",
                   margin=margin, roundoff=roundoff, witness=witness,
                   reference="S-procedure (Boyd et al. 1994, LMIs in System and Control Theory, Sec. 2.6.3)",
                   details={"contraction_norm": math.sqrt(mn)})
    if not (proof.proved and ball_check):
        return proof
    t1 = mn * (1 + math.exp(x_best)) + 1e-300
    t2 = tau2_for(t1)
    rho_x = _exact_rho(E, A, W)
    if isinstance(W, Ellipsoid):
        G_x, Pi, form = np.eye(n), None, "two-multiplier S-procedure, ellipsoidal W (nu = w - w_c, Pi = Q_W^-1)"
        Q_W = W.Q
    else:
        if isinstance(W, Box):
            G_x = [[(Fraction(float(W.hi[i])) - Fraction(float(W.lo[i]))) / 2 if i == j else Fraction(0)
                    for j in range(n)] for i in range(n)]
        else:
            G_x = W.G
        m_cols = n if isinstance(W, Box) else W.G.shape[1]
        Pi, Q_W = [[Fraction(1, m_cols) if i == j else Fraction(0) for j in range(m_cols)] for i in range(m_cols)], None
        form = "two-multiplier S-procedure, W in {G sigma : sigma'sigma <= m} (Pi = I/m)"
    resb = ball_check_two_multiplier(E.Q, A, rho_x, G_x, Pi, t1, t2, scale=scale, Q_W=Q_W)
    mult = {"form": form, "tau": float(t1), "mu": float(t2), "scale": float(scale), "ball_check": resb}
    if not resb["proved"]:
        return _ball_failed(replace(proof, multipliers=mult), resb["reason"])
    return replace(proof, multipliers=mult, reason=f"{proof.reason}; {resb['reason']}")


# ----------------------------------------------------------------------------------------- #
# ball arithmetic: the S-procedure multipliers of an ellipsoid proof, checked in arb
# ----------------------------------------------------------------------------------------- #
#: Precisions (bits) the ball check tries in turn (the second only when the first fails).
BALL_PRECISIONS = (128, 256)
#: Largest number of vertices of a general (H-polytope) W checked one by one in arb.
MAX_BALL_VERTICES = 4096


class _precision:
    """Sets python-flint's working precision for a block, restoring it afterwards."""

    def __init__(self, bits: int):
        self.bits = int(bits)

    def __enter__(self):
        self.saved = ctx.prec
        ctx.prec = self.bits

    def __exit__(self, *exc):
        ctx.prec = self.saved


def _arb_exact(x) -> arb:
    """x as a ball: a float or an int exactly; a Fraction (dyadic for every quantity here) as the
    tightest ball at the working precision."""
    if isinstance(x, Fraction):
        return arb(x.numerator) / arb(x.denominator)
    return arb(float(x))


def _arb_matrix(X) -> arb_mat:
    """A float or Fraction matrix as an arb matrix (floats exactly)."""
    return arb_mat([[_arb_exact(v) for v in row] for row in X])


def ldl_pivots(M: arb_mat) -> list[arb]:
    """The pivots d_1, …, d_k of an LDLᵀ factorisation of the symmetric ball matrix M, from its
    lower triangle, stopping after the first pivot not certainly positive: M ≻ 0 for every
    matrix in the balls iff all n pivots are returned and each is > 0 (Sylvester: d_k is the ratio
    of consecutive leading principal minors)."""
    n = M.nrows()
    a = [[M[i, j] for j in range(i + 1)] for i in range(n)]
    piv: list[arb] = []
    for k in range(n):
        d = a[k][k]
        piv.append(d)
        if not d > 0:
            return piv
        for i in range(k + 1, n):
            lik = a[i][k] / d
            row_i = a[i]
            for j in range(k + 1, i + 1):
                row_i[j] = row_i[j] - lik * a[j][k]
    return piv


def _lower(x: arb) -> float:
    """A float not above the ball's lower end (reporting only)."""
    lo = float(x.lower())
    return float(np.nextafter(lo, -np.inf)) if arb(lo) > x.lower() else lo


def _precision_inverse(Q: arb_mat) -> arb_mat | None:
    """P = Q⁻¹ in balls, symmetrised (the exact inverse of a symmetric Q is symmetric), or None."""
    try:
        P = Q.inv()
    except (ZeroDivisionError, ValueError):
        return None
    return (P + P.transpose()) * arb(0.5)


def ball_check_vertices(Q: np.ndarray, A_cl: np.ndarray, rho: list[Fraction], G: list[list[Fraction]] | None,
                        signs: np.ndarray, tau: np.ndarray, *, vertices: list[list[Fraction]] | None = None,
                        scale: float = 1.0, precisions: tuple[int, ...] = BALL_PRECISIONS) -> dict:
    """Proves M_i(τ_i) ≻ 0 for every vertex i in ball arithmetic (module docstring).

    E₀ = {x : xᵀPx ≤ 1}, P = (scale²Q)⁻¹; vertex i of the successor offset is
    w̃_i = ρ + G σ_i (σ_i the i-th row of ``signs``, ±1) or, with ``vertices``, w̃_i = ρ + v_i.
    ``tau`` holds τ_i per vertex. The pivots of M_i(τ) are those of S(τ) = τP − AᵀPA (once per
    distinct τ) and s_i = 1 − τ − w̃_iᵀR w̃_i, R = P + PA S⁻¹AᵀP. For sign vectors s_i is
    enclosed as 1 − τ − q(σ_i) with q(σ) = c₀ + 2gᵀσ + σᵀHσ (H = GᵀRG, g = GᵀRρ, c₀ = ρᵀRρ in
    arb), evaluated at the float midpoints for all σ at once; the distance of the balls to their
    midpoints and the float evaluation's error (N = m² + m + 1 exact terms: ≤ 2N·u·Σ|terms|) are
    added as a ball radius, so the enclosure is rigorous. Returns a dict with ``proved``,
    ``min_pivot_lower`` (the smallest lower bound of any pivot), ``precision``, ``groups`` (the
    distinct τ) and ``reason``.
    """
    tau = np.asarray(tau, float)
    out: dict = {}
    for bits in precisions:
        out = _ball_check_vertices(Q, A_cl, rho, G, signs, tau, vertices, scale, bits)
        if out["proved"]:
            break
    return out


def _ball_check_vertices(Q, A_cl, rho, G, signs, tau, vertices, scale, bits) -> dict:
    A = np.asarray(A_cl, float)
    n = A.shape[0]
    K = len(tau)
    res = {"proved": False, "precision": bits, "min_pivot_lower": -math.inf, "groups": 0, "reason": ""}
    if not np.all(np.isfinite(tau)) or np.any(tau < 0):
        res["reason"] = "a multiplier τ is negative or not finite"
        return res
    with _precision(bits):
        Qa = _arb_matrix(Q) * (arb(float(scale)) * arb(float(scale)))
        P = _precision_inverse(Qa)
        if P is None:
            res["reason"] = "the shape matrix is not invertible in ball arithmetic"
            return res
        Aa = _arb_matrix(A)
        AtP = Aa.transpose() * P
        AtPA = AtP * Aa
        rho_a = arb_mat([[_arb_exact(x)] for x in rho])
        Ga = None if G is None else _arb_matrix(G)
        worst = math.inf
        distinct, index = np.unique(tau, return_inverse=True)
        res["groups"] = int(len(distinct))
        for gi, t in enumerate(distinct):
            members = np.flatnonzero(index == gi)
            ta = arb(float(t))
            S = P * ta - AtPA
            piv = ldl_pivots(S)
            worst = min(worst, min(_lower(d) for d in piv))
            if len(piv) < n or not piv[-1] > 0:
                res.update(min_pivot_lower=worst, reason=f"τ = {t!r}: τP − A_clᵀPA_cl is not certainly "
                                                         f"positive definite (pivot {len(piv)} of {n})")
                return res
            try:
                X = S.solve(AtP)  # S⁻¹AᵀP
            except (ZeroDivisionError, ValueError):
                res.update(min_pivot_lower=worst, reason=f"τ = {t!r}: S(τ) cannot be inverted in balls")
                return res
            R = P + AtP.transpose() * X
            one_minus_t = arb(1) - ta
            if vertices is None:
                s_low = _schur_sign_vectors(R, Ga, rho_a, signs[members], one_minus_t)
            else:
                s_low = _schur_vertices(R, rho_a, [vertices[i] for i in members], one_minus_t)
            worst = min(worst, _lower(s_low))
            if not s_low > 0:
                res.update(min_pivot_lower=worst, reason=f"τ = {t!r}: the Schur complement 1 − τ − w̃ᵀRw̃ "
                                                         f"is not certainly positive for every vertex "
                                                         f"with this τ (lower bound {_lower(s_low):.3e})")
                return res
    res.update(proved=True, min_pivot_lower=worst,
               reason=f"M_i(τ_i) ≻ 0 for all {K} vertices in ball arithmetic ({bits} bits, "
                      f"{res['groups']} distinct τ; smallest pivot ≥ {worst:.3e})")
    return res


def _schur_sign_vectors(R: arb_mat, Ga: arb_mat, rho_a: arb_mat, sig: np.ndarray, one_minus_t: arb) -> arb:
    """A ball below min_σ (1 − τ − q(σ)) over the rows σ of ``sig`` (``ball_check_vertices``)."""
    m = Ga.ncols()
    GtR = Ga.transpose() * R
    H = GtR * Ga
    g = GtR * rho_a
    c0 = (rho_a.transpose() * R * rho_a)[0, 0]
    Hm = np.array([[float(H[i, j].mid()) for j in range(m)] for i in range(m)]).reshape(m, m)
    gm = np.array([float(g[i, 0].mid()) for i in range(m)])
    c0m = float(c0.mid())
    # the balls' distance to the float midpoints, bounded for every σ ∈ {±1}^m at once
    dev = abs(c0 - arb(c0m)) + arb(2) * sum((abs(g[i, 0] - arb(gm[i])) for i in range(m)), arb(0)) \
        + sum((abs(H[i, j] - arb(Hm[i, j])) for i in range(m) for j in range(m)), arb(0))
    terms = arb(abs(c0m)) + arb(2) * sum((arb(abs(x)) for x in gm), arb(0)) \
        + sum((arb(abs(x)) for x in Hm.ravel()), arb(0))
    N = m * m + m + 1
    q = c0m + 2.0 * (sig @ gm) + ((sig @ Hm) * sig).sum(axis=1)  # N exact terms per σ, summed in floats
    qmax = float(np.max(q)) if q.size else 0.0
    err = arb(2 * N) * arb(_EPS) * terms + dev
    return one_minus_t - arb(qmax) - err.upper() if q.size else one_minus_t


def _schur_vertices(R: arb_mat, rho_a: arb_mat, verts: list, one_minus_t: arb) -> arb:
    """min_i (1 − τ − w̃_iᵀRw̃_i) over explicit vertices v_i (w̃_i = ρ + v_i), one by one in arb."""
    low = None
    for v in verts:
        w = rho_a + arb_mat([[_arb_exact(x)] for x in v])
        s = one_minus_t - (w.transpose() * R * w)[0, 0]
        low = s if low is None or s.lower() < low.lower() else low
    return one_minus_t if low is None else low


def ball_check_two_multiplier(Q: np.ndarray, A_cl: np.ndarray, rho: list[Fraction], G, Pi, tau: float,
                              mu: float, *, scale: float = 1.0, Q_W: np.ndarray | None = None,
                              precisions: tuple[int, ...] = BALL_PRECISIONS) -> dict:
    """Proves the two-multiplier S-procedure matrix (module docstring) ≻ 0 in ball arithmetic.

    ``G`` (n×p) and ``Pi`` (p×p, float or Fraction matrices; with ``Q_W`` instead Π = Q_W⁻¹ in
    balls) describe W₀ ⊆ {Gν : νᵀΠν ≤ 1}; sufficient for A_cl E ⊕ W ⊆ E, not necessary.
    Returns the dict of ``ball_check_vertices``.
    """
    res: dict = {}
    for bits in precisions:
        res = {"proved": False, "precision": bits, "min_pivot_lower": -math.inf, "groups": 1, "reason": ""}
        if not (math.isfinite(tau) and math.isfinite(mu) and tau >= 0 and mu >= 0):
            res["reason"] = "a multiplier is negative or not finite"
            return res
        with _precision(bits):
            Qa = _arb_matrix(Q) * (arb(float(scale)) * arb(float(scale)))
            P = _precision_inverse(Qa)
            Ga = _arb_matrix(G)
            Pa = _precision_inverse(_arb_matrix(Q_W)) if Q_W is not None else _arb_matrix(Pi)
            if P is None or Pa is None:
                res["reason"] = "a shape matrix (of E or of W) is not invertible in ball arithmetic"
                return res
            Aa = _arb_matrix(A_cl)
            rho_a = arb_mat([[_arb_exact(x)] for x in rho])
            n, p = Aa.nrows(), Ga.ncols()
            F = [[Aa[i, j] for j in range(n)] + [Ga[i, j] for j in range(p)] + [rho_a[i, 0]] for i in range(n)]
            Fa = arb_mat(F)  # [A G ρ]: the successor offset as a linear map of (x, ν, 1)
            FtPF = Fa.transpose() * P * Fa
            size = n + p + 1
            D = [[arb(0)] * size for _ in range(size)]
            for i in range(n):
                for j in range(n):
                    D[i][j] = arb(float(tau)) * P[i, j]
            for i in range(p):
                for j in range(p):
                    D[n + i][n + j] = arb(float(mu)) * Pa[i, j]
            D[size - 1][size - 1] = arb(1) - arb(float(tau)) - arb(float(mu))
            Mx = arb_mat(D) - FtPF
            piv = ldl_pivots(Mx)
            worst = min(_lower(d) for d in piv)
            res["min_pivot_lower"] = worst
            if len(piv) == size and piv[-1] > 0:
                res.update(proved=True, reason=f"the two-multiplier S-procedure matrix is ≻ 0 in ball "
                                               f"arithmetic ({bits} bits; smallest pivot ≥ {worst:.3e})")
                return res
            res["reason"] = (f"the two-multiplier S-procedure matrix is not certainly positive definite "
                             f"(pivot {len(piv)} of {size}, lower bound {worst:.3e})")
    return res


def vertex_multipliers(H: np.ndarray, Gm: np.ndarray, beta: np.ndarray, lam: np.ndarray,
                       target: float) -> np.ndarray:
    """τ_i per vertex with f_i(τ_i) ≤ ``target`` < 1, shared between vertices where possible.

    f_i(τ) = τ + β_i + g_iᵀ(τI − H)⁻¹g_i (H = MᵀM, g_i = Mᵀb_i, β_i = ‖b_i‖²) is convex on
    (λ_max(H), ∞) with minimum γ_i² at the secular root λ_i; 1 − f_i(τ) is the last pivot of
    M_i(τ) in z-coordinates. Each vertex's interval {f_i ≤ target} is found by bisection either
    side of λ_i (inner ends kept), and a greedy interval stabbing (sorted by right ends) gives
    groups sharing one τ: the median of their λ_i clipped to their common interval (so a single
    vertex, or vertices with one λ, get τ = λ, the optimal multiplier). NaN for a vertex whose interval
    is empty (f_i(λ_i) > target).
    """
    h, V = np.linalg.eigh(0.5 * (H + H.T))
    gt2 = (V.T @ Gm) ** 2
    hmax = float(h[-1])
    floor = hmax + max(abs(hmax), 1e-300) * 1e-12

    def f(t, idx=slice(None)):
        with np.errstate(divide="ignore", invalid="ignore"):
            return t + beta[idx] + (gt2[:, idx] / (t[None, :] - h[:, None])).sum(axis=0)

    K = len(beta)
    mid = np.maximum(np.asarray(lam, float), floor)
    ok = f(mid) <= target
    # left end: f(floor) may already be ≤ target (hard case), else bisect on [floor, λ_i]
    a, b = np.full(K, floor), mid.copy()
    fa = f(a)
    left_ok = fa <= target
    for _ in range(80):
        c = 0.5 * (a + b)
        good = f(c) <= target
        b = np.where(good, c, b)
        a = np.where(good, a, c)
    lo = np.where(left_ok, floor, b)
    a, b = mid.copy(), np.maximum(mid, 1.0 - beta)
    for _ in range(80):
        c = 0.5 * (a + b)
        good = f(c) <= target
        a = np.where(good, c, a)
        b = np.where(good, b, c)
    hi = a
    tau = np.full(K, np.nan)
    order = [i for i in np.argsort(hi, kind="stable") if ok[i]]
    k = 0
    while k < len(order):
        H_end = hi[order[k]]
        L_end = lo[order[k]]
        j = k + 1
        while j < len(order) and lo[order[j]] <= H_end:
            L_end = max(L_end, lo[order[j]])
            j += 1
        members = order[k:j]
        # the members' optimum where it is common (a symmetric W: ±w share λ), else the nearest
        # point of the common interval
        t = float(np.clip(np.median(mid[members]), L_end, H_end))
        if not np.all(f(np.full(len(members), t), members) <= target):
            t = H_end  # an inner end of every member's interval
        tau[members] = t
        k = j
    return tau


# ----------------------------------------------------------------------------------------- #
# polytope E: facet test
# ----------------------------------------------------------------------------------------- #
def facet_normals(E: ConvexSet) -> np.ndarray | None:
    """Outward facet normals of a polytope E (rows, unit length), or None when not available."""
    if isinstance(E, Box):
        n = E.dim
        return np.vstack([np.eye(n), -np.eye(n)])
    if isinstance(E, HPolytope):
        return E.A / np.linalg.norm(E.A, axis=1, keepdims=True)
    if isinstance(E, Zonotope):
        n = E.dim
        G = E.G[:, np.linalg.norm(E.G, axis=0) > 1e-300]
        m = G.shape[1]
        if n == 1:
            return np.array([[1.0], [-1.0]])
        if m < n or math.comb(m, n - 1) > MAX_FACET_SUBSETS:
            return None
        normals = []
        for idx in itertools.combinations(range(m), n - 1):
            S = G[:, idx]
            # the normal of span(S): the null vector of Sᵀ (last right-singular vector)
            _, sv, vt = np.linalg.svd(S.T)
            if sv.size and sv[-1] <= 1e-12 * sv[0]:
                continue  # the subset does not span a hyperplane
            a = vt[-1]
            normals.append(a)
        if not normals:
            return None
        N = np.array(normals)
        return np.vstack([N, -N])
    return None


def _support0(S: ConvexSet, N: np.ndarray) -> np.ndarray | None:
    """h_{S − c_S}(a) for the rows a of N, c_S = ``exact_center(S)``: the support of the set's
    copy about the origin, built from its radius / generators / shape alone (no centre
    subtracted; the same code as S's own support when S is centred); None for a set without an
    exact centre."""
    if exact_center(S) is None:
        return None
    if np.any(S.center):
        if isinstance(S, Box):
            S = Box.symmetric(S.radius)  # 0.5(hi − lo) is exact
        elif isinstance(S, Zonotope):
            S = Zonotope(G=S.G)
        else:
            S = Ellipsoid(Q=S.Q)
    return np.asarray(S.support(N))


def facet_growth(E: ConvexSet, A_cl: np.ndarray, W: ConvexSet, *, margin: float = PROOF_MARGIN) -> Proof:
    """γ = max over facet normals a of (h_{A_cl E ⊕ W}(a) − aᵀc) / (h_E(a) − aᵀc).

    For a box or zonotope E (and a box, zonotope or ellipsoid W) in the centred form
    (h_{A E₀}(a) + h_{W₀}(a) + aᵀρ) / h_{E₀}(a) with ρ exact (module docstring, Offsets);
    an H-polytope E or W keeps absolute coordinates and its centres' u·|c| in the round-off.
    """
    A = np.asarray(A_cl, float)
    N = facet_normals(E)
    if N is None:
        return undecided("facet test", f"no facet representation for E of type {type(E).__name__} "
                                       f"in dimension {E.dim}", margin)
    hE0 = _support0(E, N)
    A_norm = max(1.0, float(np.abs(A).sum(axis=1).max()))
    if hE0 is not None:
        c, w_c, rho, rho_err = _offset(E, A, W)
        hW0 = _support0(W, N)
        if hW0 is None:  # an H-polytope W: absolute support, w_c = 0 in ρ
            hW0 = np.asarray(W.support(N))
            rho_err += 4.0 * _EPS * float(np.abs(hW0).max(initial=0.0))
        num = _support0(E, N @ A) + hW0 + N @ rho
        den = hE = hE0
        absolute = rho_err  # ‖N‖ rows are unit: |aᵀ(ρ − fl ρ)| ≤ ‖ρ − fl ρ‖₂
    else:
        c = E.center
        hE = np.asarray(E.support(N))
        num = np.asarray(E.support(N @ A)) + np.asarray(W.support(N)) - N @ c
        den = hE - N @ c
        # the centre subtracted in floats: u·(|h_E| + |aᵀc|)(1 + ‖A‖) + u·|h_W| lost per facet
        absolute = 8.0 * E.dim * _EPS * (float(np.abs(hE).max()) + float(np.abs(N @ c).max())) * A_norm \
            + 8.0 * _EPS * float(np.abs(np.asarray(W.support(N))).max())
    if np.any(den <= 0):
        flat = den <= 0
        if np.any(num[flat] > 0):
            return Proof("undecided", "facet test", math.inf, 0.0, margin, math.nan,
                         "E is flat in a direction the successors leave")
        den = np.where(flat, 1.0, den)
        num = np.where(flat, 0.0, num)
    ratios = num / den
    j = argmax_tied(ratios)  # opposite facets of a symmetric E tie: the first normal (witness)
    g = float(np.max(ratios))  # the bound: the maximum itself, not the first of the tied values
    dmin = max(float(np.min(den)), 1e-300)
    size = float(np.max(np.abs(hE))) / dmin
    roundoff = 16.0 * E.dim * _EPS * max(1.0, size) * A_norm + absolute / dmin
    a = N[j]
    e = np.asarray(E.support_point((a @ A)[None, :])).reshape(-1)
    w = np.asarray(W.support_point(a[None, :])).reshape(-1)
    witness = {"e": e, "w": w, "value": float(ratios[j]), "facet_normal": a}
    return decide(g, float(ratios[j]), method="polytope E: facet test with closed-form supports (exact)", margin=margin,
                  roundoff=roundoff, witness=witness,
                  reference="support-function characterisation of containment (Kolmanovsky & Gilbert 1998)",
                  details={"facets": int(len(N))})


# ----------------------------------------------------------------------------------------- #
def check_rpi(E: ConvexSet, A_cl: np.ndarray, W: ConvexSet, *, margin: float = PROOF_MARGIN) -> Proof:
    """The exact verdict on A_cl E ⊕ W ⊆ E for the set types above (module docstring).

    A set type defined above this module that carries its own exact check offers it as
    ``E.rpi_proof(A_cl, W, margin=...)`` (a product of ellipsoids, ``codesign.ProductTube``)."""
    A = np.asarray(A_cl, float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] != E.dim or W.dim != E.dim:
        raise ValueError(f"check_rpi: A_cl {A.shape}, E (dim {E.dim}) and W (dim {W.dim}) must agree")
    if not np.all(np.isfinite(A)):
        raise ValueError("check_rpi: A_cl must be finite")
    if isinstance(E, Ellipsoid):
        return ellipsoid_growth(E, A, W, margin=margin)
    if isinstance(E, (Box, HPolytope, Zonotope)):
        return facet_growth(E, A, W, margin=margin)
    own = getattr(E, "rpi_proof", None)
    if callable(own):
        return own(A, W, margin=margin)
    return undecided("none", f"no exact check for E of type {type(E).__name__}", margin)


def smallest_inflation(E: Ellipsoid, A_cl: np.ndarray, W: ConvexSet, *, margin: float = PROOF_MARGIN,
                       t_max: float = 1e3, rel_tol: float = 1e-6) -> tuple[float, Proof] | None:
    """The smallest t ≥ 1 (to ``rel_tol``) with c + t(E − c) proved RPI, and its proof; None if none ≤ t_max.

    γ(t) decreases in t towards ‖L⁻¹A_cl L‖₂ (the disturbance term shrinks as 1/t), so bisection
    on t is exact; no t helps when that contraction norm is ≥ 1 − margin. The bracket doubles
    from [1, 2] (its upper end capped at ``t_max``), then bisection halves it until its width is
    at most ``rel_tol``·t. The bisection runs on the float pass; the t returned is proved with its
    multipliers checked in ball arithmetic (raised by ``rel_tol`` steps, at most four, where the
    ball check needs it). This is the package's one repair of an ellipsoid that falls short.
    """
    p = ellipsoid_growth(E, A_cl, W, margin=margin)
    if p.proved:
        return 1.0, p
    if p.details.get("contraction_norm", 0.0) >= 1.0 - 2 * margin:
        return None
    lo = hi = 1.0
    ph = p
    while not ph.proved:
        if hi >= t_max:
            return None
        lo, hi = hi, min(2.0 * hi, t_max)
        ph = ellipsoid_growth(E, A_cl, W, margin=margin, scale=hi, ball_check=False)
    while hi - lo > rel_tol * hi:
        mid = 0.5 * (lo + hi)
        pm = ellipsoid_growth(E, A_cl, W, margin=margin, scale=mid, ball_check=False)
        if pm.proved:
            hi, ph = mid, pm
        else:
            lo = mid
    for _ in range(5):
        ph = ellipsoid_growth(E, A_cl, W, margin=margin, scale=hi)
        if ph.proved:
            return hi, ph
        hi *= 1.0 + rel_tol
    return None
