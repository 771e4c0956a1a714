"""Outer ε-approximation of the minimal RPI set (Raković, Kerrigan, Kouramas, Mayne 2005).

F_s = ⊕_{i<s} A^i W. If A^s W ⊆ αW with α ∈ [0, 1), then F(α, s) = (1 − α)⁻¹ F_s is RPI and
F_s ⊆ F_∞ ⊆ F(α, s). Algorithm 1: the smallest s with α°(s) + ``ALPHA_MARGIN`` ≤ ε / (ε + M(s)), where
α°(s) = min{α : A^s W ⊆ αW} and M(s) = max_j max(Σ_{i<s} h_W(A^{iᵀ}e_j), Σ_{i<s} h_W(−A^{iᵀ}e_j));
then F(α, s) ⊆ F_∞ ⊕ εB∞ (and F(α,s) ⊆ F_s ⊕ εB∞). The result stays implicit: a zonotope
with s·m generators for a box/zonotope W, a Minkowski sum of s ellipsoids for an ellipsoidal W.

α°(s) in closed form: box W = {|w| ≤ r}: max_i h_W(A^{sᵀ}e_i)/r_i; ellipsoid W = E(0, LLᵀ):
‖L⁻¹A^sL‖₂. W without interior (a zonotope B·box, rank 6 in R¹², or a box with a zero width) has
no α < 1 for any s; it is lifted to W ⊕ δB (δ_i = ``lift`` × the covariance-form error size), an
RPI set for the lifted W being RPI for W; for zonotopes the inner box δB is the absorbing set,
α = max_i h_{W⊕δB}((A^s)ᵀe_i)/δ_i (sufficient, since δB ⊆ W ⊕ δB). The lift is reported.
"""

from __future__ import annotations

import math
import time

import mpmath
import numpy as np

from ..sets import Box, ConvexSet, Ellipsoid, MinkowskiSum, Zonotope
from ..synthesis.lqr import spectral_radius
from .base import Certificate, centred_generators, error_scale, fixed_point_shift
from .exact import Proof

S_CAP = 20000
#: α used to build F(α, s) exceeds the computed α°(s) by this, so that A^sW ⊆ αW holds with
#: room for the round-off of α°(s) and of the stored generators, and the one-step growth of F
#: stays measurably below 1 (about 1 − ALPHA_MARGIN) for an independent exact check.
ALPHA_MARGIN = 1e-6


def mrpi_outer(A_cl: np.ndarray, W: ConvexSet, eps: float = 1e-3, *, s_max: int = S_CAP,
               lift: float = 1e-3) -> tuple[ConvexSet, dict]:
    """(F(α, s) about the origin for W − c, report) — raises ValueError when s_max is hit."""
    A = np.asarray(A_cl, float)
    n = A.shape[0]
    if not eps > 0:
        raise ValueError(f"mrpi: eps must be > 0, got {eps!r}")
    rho = spectral_radius(A)
    if rho >= 1.0:
        raise ValueError(f"mrpi: A_cl is not Schur (rho = {rho:.6f} >= 1); the minimal RPI set is unbounded")
    c, G, norm = centred_generators(W)
    wbar = np.abs(G).sum(axis=1) if norm == "inf" else np.linalg.norm(G, axis=1)
    sig = error_scale(A, wbar)
    report: dict = {"eps": eps, "lift": None, "absorbing_set": None}
    if norm == "l2":
        Q = G @ G.T
        if np.linalg.matrix_rank(Q) < n:
            Q = Q + np.diag((lift * sig) ** 2)
            report["lift"] = (lift * sig).tolist()
        L = np.linalg.cholesky(Q)
        Linv = np.linalg.inv(L)
        report["absorbing_set"] = "W (ellipsoid, exact alpha)"
        h_axes = lambda Mt: np.sqrt(np.einsum("ki,ij,kj->k", Mt, Q, Mt))  # noqa: E731
        alpha_of = lambda As: float(np.linalg.norm(Linv @ As @ L, 2))  # noqa: E731
        Gs = None
    else:
        is_box = isinstance(W, Box) and np.all(W.radius >= lift * sig)
        if is_box:
            Gs = np.diag(W.radius)
            absorb = W.radius
            report["absorbing_set"] = "W (box, exact alpha)"
        else:
            delta = lift * sig
            Gs = np.hstack([G, np.diag(delta)])
            absorb = delta
            report["lift"] = delta.tolist()
            report["absorbing_set"] = "delta-box inside W + delta-box (sufficient alpha)"
        h_axes = lambda Mt: np.abs(Mt @ Gs).sum(axis=1)  # noqa: E731
        alpha_of = lambda As: float(np.max(h_axes(As) / absorb))  # noqa: E731  rows of A^s
    Ai = np.eye(n)  # A^i
    powers = []
    sums = np.zeros(n)  # Σ_{i<s} h_W((A^i)ᵀ e_j), rows of A^i (W symmetric: the same for −e_j)
    for s in range(1, s_max + 1):
        powers.append(Ai)
        sums += h_axes(Ai)
        Ai = A @ Ai
        alpha = alpha_of(Ai)
        M = float(sums.max())
        if alpha + ALPHA_MARGIN <= eps / (eps + M):  # the α actually used meets the ε-rule
            break
    else:
        raise ValueError(f"mrpi: the cap s_max = {s_max} was reached before alpha <= eps/(eps + M(s)) "
                         f"(alpha = {alpha:.3e}, rho(A_cl) = {rho:.5f}); raise s_max or eps")
    alpha_computed = alpha
    alpha = alpha_computed + ALPHA_MARGIN
    scale = 1.0 / (1.0 - alpha)
    stack = np.stack(powers)  # (s, n, n)
    if Gs is not None:
        gens = np.einsum("sij,jm->ism", stack, Gs).reshape(n, -1) * scale
        F = Zonotope(G=gens)
    else:
        F = MinkowskiSum([Ellipsoid(Q=scale**2 * P @ Q @ P.T) for P in stack])
    # F ⊆ F_s ⊕ εB∞ and F = F_s/(1 − α) ⊆ (1 + ε/M)·F_s ⊆ (1 + ε/M)·F∞ (α ≤ ε/(ε + M))
    report.update(s=s, alpha=alpha, alpha_computed=alpha_computed, M=M, scale=scale, relative_bound=scale, generators=(F.n_generators if isinstance(F, Zonotope) else None),
                  terms=s, rho=rho)
    return F, report


#: Digits of the extended-precision recomputation of A^s in ``mrpi_proof``.
PROOF_DIGITS = 30


def _absorbing(W: ConvexSet, report: dict) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """(Gs, absorb, Q): the generators of the (lifted) W and the absorbing box, or Q for an ellipsoid."""
    c, G, norm = centred_generators(W)
    lift = None if report.get("lift") is None else np.asarray(report["lift"], float)
    if norm == "l2":
        Q = G @ G.T + (np.diag(lift**2) if lift is not None else 0.0)
        return None, None, Q
    if lift is None:
        return np.diag(W.radius), W.radius, None
    return np.hstack([G, np.diag(lift)]), lift, None


def mrpi_proof(A_cl: np.ndarray, W: ConvexSet, report: dict) -> Proof:
    """Proof that F(α, s) of ``mrpi_outer`` is RPI: α°(s) recomputed independently and ≤ α.

    A^s is recomputed in ``PROOF_DIGITS``-digit arithmetic by repeated squaring (mpmath), its
    error bounded by ⌈log₂ s⌉·2n·10^(−digits)·|A|^s entrywise (the standard bound for matrix
    products); α°(s) = max_i h_{W̃}((A^s)ᵀe_i)/r_i (box / lifted zonotope, rows of A^s) or
    ‖L⁻¹A^sL‖₂ (ellipsoid). Proved iff α°(s) + its error bound + the stored generators'
    round-off ≤ α < 1 (Raković et al. 2005, Theorem 1). The theorem gives γ ≤ 1, not γ itself:
    ``growth`` is NaN and ``details`` carry s, α and the recomputed α°(s).
    """
    A = np.asarray(A_cl, float)
    n = A.shape[0]
    s, alpha = int(report["s"]), float(report["alpha"])
    ref = "Raković, Kerrigan, Kouramas & Mayne (2005), Theorem 1 and Algorithm 1"
    with mpmath.workdps(PROOF_DIGITS):
        P = mpmath.matrix(A.tolist()) ** s
        As = np.array(P.tolist(), dtype=float)
    absA_s = np.linalg.matrix_power(np.abs(A), s)
    err_As = math.ceil(math.log2(max(s, 2))) * 2 * n * 10.0 ** (-PROOF_DIGITS) * absA_s + np.abs(As) * np.finfo(float).eps
    Gs, absorb, Q = _absorbing(W, report)
    if Q is not None:
        L = np.linalg.cholesky(Q)
        Linv = np.linalg.inv(L)
        a0 = float(np.linalg.norm(Linv @ As @ L, 2))
        a_err = float(np.linalg.norm(np.abs(Linv) @ err_As @ np.abs(L), 2)) + 8 * n * np.finfo(float).eps * a0 \
            * float(np.linalg.cond(L))
        gen_err = 4 * n * np.finfo(float).eps * (s + 1) * float(np.linalg.cond(L))
    else:
        per_row = np.abs(As @ Gs).sum(axis=1) / absorb
        a0 = float(per_row.max())
        a_err = float(((err_As @ np.abs(Gs)).sum(axis=1) / absorb).max()) + 4 * n * np.finfo(float).eps * a0
        # round-off of the stored generators fl(A^i G̃), relative to the absorbing box
        norms = [1.0]
        Ai = np.eye(n)
        for _ in range(min(s, 5000)):
            Ai = A @ Ai
            norms.append(float(np.abs(Ai).sum(axis=1).max()))
        gen_err = 4 * n * np.finfo(float).eps * sum(norms) * float((np.abs(Gs).sum(axis=1) / absorb).max())
    upper = a0 + a_err
    slack = (alpha - upper) / (1.0 - alpha)  # the successor's room, as a multiple of the absorbing set
    details = {"s": s, "alpha": alpha, "alpha0_recomputed": a0, "alpha0_error_bound": a_err,
               "generator_roundoff": gen_err, "slack": slack, "digits": PROOF_DIGITS,
               "absorbing_set": report.get("absorbing_set")}
    if not alpha < 1.0:
        return Proof("undecided", "mrpi theorem", math.inf, 0.0, 0.0, a_err, f"alpha = {alpha} is not < 1",
                     None, ref, details)
    if upper <= alpha and slack > gen_err:
        return Proof("proved", "mrpi: A^s W ⊆ αW recomputed in extended precision (Theorem 1)", math.nan,
                     math.nan, alpha - upper, a_err,
                     f"alpha0(s) <= {upper:.6e} <= alpha = {alpha:.6e}; slack {slack:.2e} > generator round-off {gen_err:.2e}",
                     None, ref, details)
    return Proof("undecided", "mrpi theorem", math.nan, math.nan, 0.0, a_err,
                 f"alpha0(s) + error = {upper:.6e} vs alpha = {alpha:.6e} (slack {slack:.2e}, round-off {gen_err:.2e})",
                 None, ref, details)


def truncated_sum(A_cl: np.ndarray, W: ConvexSet, s: int) -> ConvexSet:
    """F_s = ⊕_{i<s} A^i (W − c) (inner approximation of the minimal RPI set of W − c)."""
    A = np.asarray(A_cl, float)
    c, G, norm = centred_generators(W)
    powers = [np.linalg.matrix_power(A, i) for i in range(s)]
    if norm == "inf":
        return Zonotope(G=np.hstack([P @ G for P in powers]))
    return MinkowskiSum([Ellipsoid(Q=P @ G @ G.T @ P.T) for P in powers])


def mrpi_certificate(A_cl: np.ndarray, W: ConvexSet, eps: float = 1e-3, *, disturbance: str = "",
                     **kw) -> Certificate:
    """Certificate wrapper of ``mrpi_outer`` (centre shifted to (I − A_cl)⁻¹c)."""
    t0 = time.perf_counter()
    F, report = mrpi_outer(A_cl, W, eps, **kw)
    c = W.center
    if np.any(c):
        F = F.translate(fixed_point_shift(np.asarray(A_cl, float), c))
    return Certificate("mrpi-eps", F, heuristic=False, params=report,
                       status=f"s = {report['s']}, alpha = {report['alpha']:.3e}",
                       compute_time=time.perf_counter() - t0, disturbance=disturbance)
