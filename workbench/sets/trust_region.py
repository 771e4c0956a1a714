"""max_{‖z‖≤1} zᵀHz + 2gᵀz + β for H ⪰ 0 (many g at once): the trust-region subproblem, exactly.

The value is min_{λ ≥ λ_max(H)} λ + β + Σ_i g̃_i²/(λ − h_i) (h, V eigenpairs of H, g̃ = Vᵀg),
attained at the root of the secular equation Σ g̃_i²/(λ − h_i)² = 1 or at λ_max in the hard case
(Moré & Sorensen 1983, "Computing a trust region step"; the S-lemma makes the dual exact).
Used by the exact RPI checks and by ellipsoid-in-ellipsoid containment.
"""

from __future__ import annotations

import numpy as np

_EPS = np.finfo(float).eps


def trust_region_max(H: np.ndarray, G: np.ndarray, beta: np.ndarray, *, iters: int = 200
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
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            psi = (gt2 / (mid[None, :] - h[:, None]) ** 2).sum(axis=0)
        big = psi > 1.0
        lo = np.where(big, mid, lo)
        hi = np.where(big, hi, mid)
        if np.all(hi - lo <= 4 * _EPS * np.maximum(1.0, np.abs(hi))):
            break
    lam = hi  # ψ(hi) ≤ 1: on the side where λ > λ_max surely holds
    lam = np.where(hard, hmax, lam)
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
