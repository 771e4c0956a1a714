"""The paper's "Lyapunov ellipsoid" (Sec. VI-B) and its covariance form — heuristics.

paper form:      P = A_clᵀ P A_cl + W,  W = diag(w̄²),  E = {e : eᵀP⁻¹e ≤ 1}, semi-axes √λ_i(P);
covariance form: P = A_cl P A_clᵀ + W (the steady-state covariance of i.i.d. noise of covariance W).
Neither equation is an RPI condition for bounded disturbances; both are labelled heuristic and
only independent verification can say otherwise.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.linalg

from ..sets import ConvexSet, Ellipsoid
from ..synthesis.lqr import spectral_radius
from .base import Certificate, fixed_point_shift

FORMS = ("paper", "covariance")


def lyapunov_matrix(A_cl: np.ndarray, wbar: np.ndarray, form: str) -> np.ndarray:
    """P solving the paper's (transposed) or the covariance Lyapunov equation with W = diag(w̄²)."""
    if form not in FORMS:
        raise ValueError(f"lyapunov form must be one of {list(FORMS)}, got {form!r}")
    A = np.asarray(A_cl, float)
    rho = spectral_radius(A)
    if rho >= 1.0:
        raise ValueError(f"lyapunov: A_cl must be Schur (rho = {rho:.6f} >= 1); no solution exists")
    W = np.diag(np.asarray(wbar, float) ** 2)
    P = scipy.linalg.solve_discrete_lyapunov(A.T if form == "paper" else A, W)
    P = 0.5 * (P + P.T)
    residual = (A.T @ P @ A if form == "paper" else A @ P @ A.T) + W - P
    if np.abs(residual).max() > 1e-8 * max(1.0, np.abs(P).max()):
        raise RuntimeError(f"lyapunov: residual {np.abs(residual).max():.3e} too large")
    return P


def lyapunov_ellipsoid(A_cl: np.ndarray, W: ConvexSet, form: str = "paper", *,
                       disturbance: str = "") -> Certificate:
    """E = {e : eᵀP⁻¹e ≤ 1} from the chosen Lyapunov equation, w̄ = half-widths of W's interval hull."""
    t0 = time.perf_counter()
    lo, hi = W.interval_hull()
    wbar, c = 0.5 * (hi - lo), 0.5 * (hi + lo)
    P = lyapunov_matrix(A_cl, wbar, form)
    E = Ellipsoid(c=fixed_point_shift(np.asarray(A_cl, float), c), Q=P)
    params = {"form": form, "equation": "P = A_cl^T P A_cl + W" if form == "paper" else "P = A_cl P A_cl^T + W",
              "W": "diag(wbar^2), wbar = interval-hull half-widths of the disturbance set",
              "semi_axes_sorted": np.sqrt(np.clip(np.linalg.eigvalsh(P), 0, None)).tolist()}
    return Certificate(f"lyapunov-{form}", E, heuristic=True, params=params, status="solved",
                       compute_time=time.perf_counter() - t0, disturbance=disturbance)
