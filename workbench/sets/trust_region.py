"""max_{‖z‖≤1} zᵀHz + 2gᵀz + β for H ⪰ 0 (many g at once): the trust-region subproblem, exactly.

The value is min_{λ ≥ λ_max(H)} λ + β + Σ_i g̃_i²/(λ − h_i) (h, V eigenpairs of H, g̃ = Vᵀg),
attained at the root of the secular equation Σ g̃_i²/(λ − h_i)² = 1 or at λ_max in the hard case
(Moré & Sorensen 1983, "Computing a trust region step"; the S-lemma makes the dual exact).
Used by the exact RPI checks and by ellipsoid-in-ellipsoid containment.
"""

from __future__ import annotations

import numpy as np

_EPS = np.finfo(float).eps


def trust_region_max(H: np.ndarray, G: np.ndarray, beta: np.ndarray, *, iters: int = 60
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each column g of G (and β): max_{‖z‖≤1} zᵀHz + 2gᵀz + β, H symmetric PSD.

    Returns (value, lam, Z): the dual value φ(λ) = λ + β + gᵀ(λI − H)⁻¹g at the secular root
    λ ≥ λ_max(H) (an upper bound for any λ > λ_max), the λ used, and primal points Z (one per
    column, ‖z‖ ≤ 1) whose objective is a lower bound.
    """
    h, V = np.linalg.eigh(0.5 * (H + H.T))
    hmax = float(h[-1])
    gt = V.T @ G  # (n, k) coordinates in the eigenbasis
    gt2 = gt**2
    k = G.shape[1]
    scale = max(1.0, hmax)
    gnorm = np.sqrt(gt2.sum(axis=0))
    # ψ(λ) = Σ g_i²/(λ − h_i)² is decreasing on (h_max, ∞); ψ(h_max + ‖g‖) ≤ 1.
    lo = np.full(k, hmax)
    hi = hmax + np.maximum(gnorm, 1e-300)
    top = np.isclose(h, hmax, rtol=0, atol=64 * _EPS * scale)
    # hard case: the components along the top eigenspace vanish and ψ(h_max⁺) ≤ 1
    gap = np.where(top, np.inf, hmax - h)[:, None]
    psi_at_top = np.where(top[:, None], 0.0, gt2 / np.where(np.isinf(gap), 1.0, gap) ** 2).sum(axis=0)
    top_mass = gt2[top].sum(axis=0)
    hard = (top_mass <= (64 * _EPS * scale) ** 2 * np.maximum(1.0, gnorm**2)) & (psi_at_top <= 1.0)
    # Newton on f(λ) = ψ(λ)^(-1/2) − 1, concave and increasing on (h_max, ∞) (Moré & Sorensen
    # 1983, Sec. 4), started left of the root: the tangent lies above f, so every iterate stays
    # in (h_max, λ*] and increases monotonically, quadratically at the end. Start: ψ > 1 below
    # h_i + |g̃_i| for every i; where that is h_max itself (g̃ ⊥ top eigenvector up to round-off,
    # the near-hard case), step down geometrically from the right end until ψ > 1. Any λ > h_max
    # is a valid dual bound and φ is flat at λ*, so the value is exact to O((λ − λ*)²).
    def psi_of(lam):
        return (gt2 / (lam[None, :] - h[:, None]) ** 2).sum(axis=0)

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        lam_n = np.maximum(lo, (h[:, None] + np.abs(gt)).max(axis=0))
        t = hi - hmax
        low = ~(lam_n > hmax) & ~hard
        for _ in range(200):
            if not low.any():
                break
            t = np.where(low, t / 8.0, t)
            cand = hmax + t
            low = low & ~(psi_of(cand) > 1.0) & (cand > hmax)
            lam_n = np.where(~(lam_n > hmax) & ~low, cand, lam_n)
        lam_n = np.where(lam_n > hmax, lam_n, np.nextafter(hmax, np.inf))
        for _it in range(iters):
            r = lam_n[None, :] - h[:, None]
            psi = (gt2 / r**2).sum(axis=0)
            dpsi = -2.0 * (gt2 / r**3).sum(axis=0)
            step = (psi**-0.5 - 1.0) / (0.5 * psi**-1.5 * dpsi)  # −f/f′ (f′ = −½ψ^(−3/2)ψ′)
            step = np.where(np.isfinite(step) & ~hard, step, 0.0)
            lam_n = lam_n + step
            if np.all(np.abs(step) <= 1e-13 * np.maximum(1.0, np.abs(lam_n))):
                break
        trust_region_max.last_iterations = _it + 1
    lam = np.where(hard, hmax, lam_n)
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = lam[None, :] - h[:, None]
        ratio = np.where(top[:, None] & hard[None, :], 0.0, gt / denom)
        value = lam + beta + np.where(top[:, None] & hard[None, :], 0.0, gt2 / denom).sum(axis=0)
    # primal point: z = (λI − H)⁻¹ g, completed to the sphere along the top eigenvector (hard case)
    zt = ratio
    zn2 = (zt**2).sum(axis=0)
    fill = np.sqrt(np.clip(1.0 - zn2, 0.0, None))
    zt = zt.copy()
    zt[-1] += np.where(hard, fill, 0.0)  # eigh sorts ascending: the last axis is the top one
    Z = V @ zt
    nz = np.linalg.norm(Z, axis=0)
    Z = Z / np.maximum(nz, 1.0)
    return value, lam, Z


def ball_max_sq_norm(M: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(upper, lower) of max_{‖z‖≤1} ‖Mz + b‖² for every column b of B.

    Upper: the dual value of ``trust_region_max`` (H = MᵀM, g = Mᵀb, β = ‖b‖²); lower: the
    objective at its primal point, evaluated from scratch.
    """
    M, B = np.asarray(M, float), np.asarray(B, float)
    value, _, Z = trust_region_max(M.T @ M, M.T @ B, (B * B).sum(axis=0))
    return value, ((M @ Z + B) ** 2).sum(axis=0)
