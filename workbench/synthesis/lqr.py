"""Weights and LQR synthesis (Sec. V and VII).

Gramian-normalised state weight   Q = α_Q · Q_bias SᵀS Q_bias,   S = diag(1/√(diag W_c + ε)),
with W_c the controllability Gramian over a finite horizon (the infinite-horizon Lyapunov
form W_c = A W_c Aᵀ + BBᵀ has no solution here: every eigenvalue of A is 1, docs/paper_reading.md, item 2).
Input weight R = α_R diag(r). LQR from the DARE P = AᵀPA − AᵀPB(BᵀPB + R)⁻¹BᵀPA + Q:
K = (BᵀPB + R)⁻¹BᵀPA, law u = −Kx, closed loop A_cl = A − BK.

``calibrate_q_bias`` is the named calibration step: it fits the four group weights of Q_bias
so that the LQR poles match the paper's two clusters (Sec. VII). It is selected by
``Scenario.q_bias_mode = 'calibrate-poles'`` and its result is reported, never hidden.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize


def spectral_radius(A: np.ndarray) -> float:
    """ρ(A) = max |λ_i(A)| (the modulus, never the real part)."""
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def is_schur(A: np.ndarray, margin: float = 0.0) -> bool:
    """True when every eigenvalue has modulus < 1 − margin."""
    return spectral_radius(A) < 1.0 - margin


def controllability_gramian(A: np.ndarray, B: np.ndarray, horizon: int | None = None) -> np.ndarray:
    """W = Σ_{k<horizon} A^k B Bᵀ (A^k)ᵀ; ``horizon=None`` asks for the infinite sum.

    The infinite-horizon Gramian solves W = A W Aᵀ + BBᵀ and exists only for Schur A; for any
    other A this raises instead of returning the meaningless output of a Lyapunov solver.
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    if horizon is None:
        rho = spectral_radius(A)
        if rho >= 1.0:
            raise ValueError(
                f"controllability_gramian: the infinite-horizon Gramian needs a Schur-stable A, "
                f"but rho(A) = {rho:.6f} >= 1; pass a finite horizon (e.g. the MPC horizon N)"
            )
        return scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)
    if int(horizon) < 1:
        raise ValueError(f"controllability_gramian: horizon must be >= 1, got {horizon!r}")
    W = np.zeros((A.shape[0], A.shape[0]))
    M = B.copy()
    for _ in range(int(horizon)):
        W += M @ M.T
        M = A @ M
    return W


def gramian_scaling(W: np.ndarray, eps: float) -> np.ndarray:
    """S = diag(1/√(diag W + ε))."""
    return np.diag(1.0 / np.sqrt(np.diag(W) + eps))


def state_weight(S: np.ndarray, q_bias: np.ndarray, alpha_Q: float) -> np.ndarray:
    """Q = α_Q · Q_bias SᵀS Q_bias with Q_bias = diag(q_bias) (length 12, or 4 groups of 3)."""
    qb = np.asarray(q_bias, dtype=float)
    if qb.size == 4:
        qb = np.repeat(qb, 3)
    Qb = np.diag(qb)
    return alpha_Q * Qb @ S.T @ S @ Qb


def is_stabilizable(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> bool:
    """PBH test: rank [A − λI, B] = n for every eigenvalue |λ| ≥ 1."""
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= 1.0 - 1e-12:
            M = np.hstack([A - lam * np.eye(n), B])
            s = np.linalg.svd(M, compute_uv=False)
            if s[-1] <= tol * max(1.0, s[0]):
                return False
    return True


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, P): DARE solution P and gain K = (BᵀPB + R)⁻¹BᵀPA for the law u = −Kx.

    Preconditions are checked first (R ≻ 0, Q ⪰ 0, (A, B) stabilisable); the result is
    verified (DARE residual, ρ(A − BK) < 1).
    """
    A, B, Q, R = (np.asarray(M, float) for M in (A, B, Q, R))
    if np.linalg.eigvalsh(0.5 * (R + R.T)).min() <= 0:
        raise ValueError("dlqr: R must be symmetric positive definite")
    if np.linalg.eigvalsh(0.5 * (Q + Q.T)).min() < -1e-12 * max(1.0, np.abs(Q).max()):
        raise ValueError("dlqr: Q must be symmetric positive semidefinite")
    if not is_stabilizable(A, B):
        raise ValueError("dlqr: (A, B) is not stabilisable; no stabilising LQR gain exists")
    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    P = 0.5 * (P + P.T)
    K = np.linalg.solve(B.T @ P @ B + R, B.T @ P @ A)
    residual = A.T @ P @ A - A.T @ P @ B @ K + Q - P
    if np.abs(residual).max() > 1e-6 * max(1.0, np.abs(P).max()):
        raise RuntimeError(f"dlqr: DARE residual {np.abs(residual).max():.3e} too large")
    if not is_schur(A - B @ K):
        raise RuntimeError("dlqr: the DARE gain does not stabilise A (rho(A - BK) >= 1)")
    return K, P


def _split_clusters(A_cl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-loop poles split into translational and rotational modes by eigenvector participation.

    A mode is translational when most of its (unit) eigenvector lies in (p, v); the coupling
    through r_off is weak, so the split is clear. Falls back to modulus order if it is not 6/6.
    """
    lam, V = np.linalg.eig(A_cl)
    trans = np.sum(np.abs(V[:6]) ** 2, axis=0) > np.sum(np.abs(V[6:]) ** 2, axis=0)
    if trans.sum() != 6:
        lam = lam[np.argsort(-np.abs(lam), kind="stable")]
        return lam[:6], lam[6:]
    return lam[trans], lam[~trans]


def _cluster_features(clusters: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Smooth symmetric features per cluster: mean λ and (Π|λ|)^(1/3).

    For three identical pairs a ± bi these are a and a² + b² (the pair's characteristic
    polynomial). Symmetric functions stay smooth when a pair turns from real to complex,
    where sorted real and imaginary parts would not.
    """
    feats = []
    for c in clusters:
        feats += [float(np.mean(c.real)), float(np.exp(np.sum(np.log(np.abs(c))) / 3.0))]
    return np.array(feats)


def _pole_errors(poles: np.ndarray, target: np.ndarray) -> np.ndarray:
    """|λ_i − t_π(i)| under the optimal one-to-one matching π of poles to targets."""
    cost = np.abs(poles[:, None] - target[None, :])
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    return cost[rows, cols]


@dataclass(frozen=True)
class Calibration:
    """Result of the named Q_bias calibration step."""

    q_bias: tuple[float, float, float, float]
    target_poles: tuple[complex, ...]
    achieved_poles: tuple[complex, ...]
    max_pole_error: float
    success: bool
    evaluations: int
    message: str


def calibrate_q_bias(A: np.ndarray, B: np.ndarray, S: np.ndarray, R: np.ndarray, alpha_Q: float,
                     target: np.ndarray, q0: np.ndarray) -> Calibration:
    """Fit Q_bias (one weight per state group) so that λ(A − BK) matches ``target``.

    Least squares over log q (weights stay positive) on two smooth features per cluster (the
    mean pole and the pair modulus², see ``_cluster_features``): four equations, four weights.
    Reports the achieved poles; ``success`` means every pole is within 1e-3 of its target.
    """
    def clusters_for(logq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        K, _ = dlqr(A, B, state_weight(S, np.exp(logq), alpha_Q), R)
        return _split_clusters(A - B @ K)

    goal = _cluster_features((target[:6], target[6:]))
    sol = scipy.optimize.least_squares(lambda z: _cluster_features(clusters_for(z)) - goal,
                                       np.log(np.asarray(q0, float)), xtol=1e-14, ftol=1e-14,
                                       gtol=1e-14, max_nfev=400)
    poles = np.concatenate(clusters_for(sol.x))
    err = float(_pole_errors(poles, target).max())
    order = np.lexsort((poles.imag, -np.abs(poles)))
    return Calibration(
        q_bias=tuple(float(q) for q in np.exp(sol.x)),
        target_poles=tuple(complex(t) for t in target),
        achieved_poles=tuple(complex(p) for p in poles[order]),
        max_pole_error=err, success=bool(err < 1e-3), evaluations=int(sol.nfev),
        message=str(sol.message),
    )


__all__ = ["calibrate_q_bias", "Calibration", "controllability_gramian", "dlqr", "gramian_scaling",
           "is_schur", "is_stabilizable", "spectral_radius", "state_weight"]
