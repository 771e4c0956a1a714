"""Box fixed-point iteration (Sec. VI-A): s ← |A_cl| s + w̄.

For a box E = {|e| ≤ s} and a box W = {|w| ≤ w̄}, A_cl E ⊕ W ⊆ E ⇔ |A_cl| s + w̄ ≤ s. The
iteration from s = 0 converges iff ρ(|A_cl|) < 1 (Perron–Frobenius), to s* = (I − |A_cl|)⁻¹ w̄;
the paper's ‖|A_cl|‖_∞ < 1 is only sufficient. Both numbers are reported; when ρ(|A_cl|) ≥ 1
the result says "does not converge" instead of iterating. A non-box W is replaced by its
interval hull (stated in params).
"""

from __future__ import annotations

import time

import numpy as np

from ..sets import Box, ConvexSet
from ..synthesis.lqr import spectral_radius
from .base import Certificate, fixed_point_shift


def box_iteration(A_cl: np.ndarray, W: ConvexSet, *, tol: float = 1e-10, max_iter: int = 100000,
                  disturbance: str = "") -> Certificate:
    """The smallest box fixed point of s = |A_cl| s + w̄ (about (I − A_cl)⁻¹c), or "does not converge"."""
    t0 = time.perf_counter()
    A = np.asarray(A_cl, float)
    absA = np.abs(A)
    rho_abs = spectral_radius(absA)
    inf_norm = float(absA.sum(axis=1).max())
    lo, hi = W.interval_hull()
    wbar, c = 0.5 * (hi - lo), 0.5 * (hi + lo)
    params = {"rho_abs_Acl": rho_abs, "inf_norm_abs_Acl": inf_norm,
              "paper_sufficient_test": bool(inf_norm < 1.0), "exact_test": bool(rho_abs < 1.0),
              "W_used": "W itself" if isinstance(W, Box) else "interval hull of W", "tol": tol}
    if rho_abs >= 1.0:
        return Certificate("box-iteration", None, heuristic=False, params=params,
                           status=f"does not converge: rho(|A_cl|) = {rho_abs:.6f} >= 1",
                           compute_time=time.perf_counter() - t0, disturbance=disturbance)
    s = np.zeros_like(wbar)
    for it in range(1, max_iter + 1):
        s_new = absA @ s + wbar
        if np.max(np.abs(s_new - s)) <= tol * max(1.0, np.max(np.abs(s_new))):
            s = s_new
            break
        s = s_new
    else:
        raise RuntimeError(f"box_iteration: no convergence in {max_iter} iterations although "
                           f"rho(|A_cl|) = {rho_abs:.6f} < 1; raise max_iter")
    s_exact = np.linalg.solve(np.eye(len(wbar)) - absA, wbar)
    # the iterate approaches s* from below; use the exact fixed point, which is invariant
    params.update(iterations=it, closed_form_gap=float(np.max(np.abs(s - s_exact))))
    E = Box.symmetric(s_exact, fixed_point_shift(A, c))
    return Certificate("box-iteration", E, heuristic=False, params=params, status="converged",
                       compute_time=time.perf_counter() - t0, disturbance=disturbance)
