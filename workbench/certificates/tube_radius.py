"""The paper's tube radius ‖w‖∞/(1 − ρ(A_cl)) (Sec. VII) beside rigorous bounds on the same quantity.

The quantity is r* = sup_k ‖e_k‖∞ over e₀ = 0 and all w_i ∈ W, i.e. max_j h_{F∞}(±e_j) for the
minimal RPI set F∞. Rigorous: F_s ⊆ F∞ ⊆ F(α, s) bracket r* (``mrpi``), and
r* ≤ Σ_k ‖A_clᵏ‖∞ ‖w‖∞. The heuristic omits the transient factor sup_k ‖A_clᵏ‖∞ of a non-normal
A_cl and is not a bound; its set (the ∞-ball of that radius) is checked like any other claim.
"""

from __future__ import annotations

import time

import numpy as np

from ..sets import Box, ConvexSet
from ..synthesis.lqr import spectral_radius
from .base import Certificate
from .mrpi import mrpi_outer, truncated_sum


def power_norm_sums(A_cl: np.ndarray, tol: float = 1e-12, k_max: int = 100000) -> tuple[float, float]:
    """(Σ_k ‖Aᵏ‖∞, sup_k ‖Aᵏ‖∞), summed until the terms fall below tol·sum."""
    A = np.asarray(A_cl, float)
    M, total, peak = np.eye(A.shape[0]), 0.0, 0.0
    for _ in range(k_max):
        nrm = float(np.abs(M).sum(axis=1).max())
        total, peak = total + nrm, max(peak, nrm)
        if nrm < tol * total:
            return total, peak
        M = A @ M
    raise ValueError(f"power_norm_sums: no convergence in {k_max} terms (rho = {spectral_radius(A):.6f})")


def tube_radius(A_cl: np.ndarray, W: ConvexSet, *, eps: float = 1e-3, disturbance: str = "") -> Certificate:
    """Heuristic radius with its ∞-ball as the claimed set, and the rigorous bounds in params."""
    t0 = time.perf_counter()
    A = np.asarray(A_cl, float)
    rho = spectral_radius(A)
    if rho >= 1.0:
        raise ValueError(f"tube_radius: A_cl is not Schur (rho = {rho:.6f} >= 1); no finite tube exists")
    w_inf = float(np.max(np.abs(np.vstack(W.interval_hull()))))
    heuristic = w_inf / (1.0 - rho)
    total, peak = power_norm_sums(A)
    F, rep = mrpi_outer(A, W, eps)
    Fs = truncated_sum(A, W, rep["s"])
    I = np.eye(A.shape[0])
    upper = float(np.max(F.support(np.vstack([I, -I]))))
    lower = float(np.max(Fs.support(np.vstack([I, -I]))))
    params = {"rho": rho, "w_inf": w_inf, "heuristic_radius": heuristic,
              "transient_factor": peak, "sum_norm_bound": total * w_inf,
              "mrpi_lower": lower, "mrpi_upper": upper, "mrpi_eps": eps, "mrpi_s": rep["s"]}
    E = Box.symmetric(np.full(A.shape[0], heuristic))
    return Certificate("tube-radius", E, heuristic=True, params=params,
                       status=f"heuristic {heuristic:.4g} vs rigorous [{lower:.4g}, {upper:.4g}]",
                       compute_time=time.perf_counter() - t0, disturbance=disturbance)
