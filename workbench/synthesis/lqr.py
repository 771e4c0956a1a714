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


def _pow2(x: np.ndarray) -> np.ndarray:
    """x rounded to the nearest power of two (a scaling by it is exact in floating point)."""
    return np.exp2(np.round(np.log2(x)))


#: A problem whose balancing factors all lie within 2^±BALANCE_SPREAD (about 1e±3) is solved
#: as given, bit for bit the unscaled DARE (a well-scaled 12-state model: factors 2^-8 … 1); beyond,
#: in balanced coordinates. The balanced solve moves such a model's K and P by ~4e-14 only,
#: but the re-linearised closed loop (a new K every step) amplifies that to the 4th digit of
#: its committed table, so well-scaled problems keep the unscaled path.
BALANCE_SPREAD = 10


def balancing(A: np.ndarray, B: np.ndarray, R: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal scalings (t, s), powers of two, for the coordinates x = diag(t) x̃, u = diag(s) ũ.

    s = diag(R)^(-1/2) (with ``R``; else 1 / the column norms of B), and t_i the square root of
    the i-th diagonal entry of the n-step reachability Gramian of (A, B diag(s)). Both follow a
    change of units: for the pair (D⁻¹AD, D⁻¹BE) and weight ERE the factors are D⁻¹t and E⁻¹s
    (up to the rounding to powers of two), so the balanced problem does not depend on the units
    it was posed in. A coordinate the inputs never reach (a zero Gramian entry) keeps the
    geometric mean of the others.
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    n = A.shape[0]
    if R is not None:
        s = 1.0 / np.sqrt(np.diag(np.asarray(R, float)))
    else:
        norms = np.linalg.norm(B, axis=0)
        s = np.where(norms > 0, 1.0 / np.where(norms > 0, norms, 1.0), 1.0)
    s = _pow2(s)
    with np.errstate(over="ignore", invalid="ignore"):
        M, w = B * s, np.zeros(n)
        for _ in range(n):
            w += np.sum(M * M, axis=1)
            M = A @ M
    ok = np.isfinite(w) & (w > 0)
    if not ok.any():
        return np.ones(n), s
    t = np.sqrt(np.where(ok, w, 1.0))
    t[~ok] = np.exp(np.mean(np.log(t[ok])))
    return _pow2(t), s


def _balanced_pair(A: np.ndarray, B: np.ndarray, t: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(T⁻¹AT, T⁻¹BS) for T = diag(t), S = diag(s) (``balancing``)."""
    return A * (t[None, :] / t[:, None]), B * s[None, :] / t[:, None]


def _pbh_stabilizable(A: np.ndarray, B: np.ndarray, tol: float) -> bool:
    """PBH on a balanced pair, relative tolerance: rank [A − λI, B] = n for every |λ| ≥ 1.

    The columns of B are scaled to the norm of A first (the rank does not change), so that the
    test compares like with like.
    """
    n = A.shape[0]
    norms = np.linalg.norm(B, axis=0)
    B = B[:, norms > 0]
    if B.shape[1]:
        B = B * (max(np.linalg.norm(A, 2), np.finfo(float).tiny) / norms[norms > 0])
    for lam in np.linalg.eigvals(A):
        if abs(lam) >= 1.0 - 1e-12:
            M = np.hstack([A - lam * np.eye(n), B])
            s = np.linalg.svd(M, compute_uv=False)
            if s[0] == 0 or s[-1] <= tol * s[0]:
                return False
    return True


def is_stabilizable(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> bool:
    """PBH test: rank [A − λI, B] = n for every eigenvalue |λ| ≥ 1.

    Scale-invariant: the test runs on the balanced pair (``balancing``) with a tolerance
    relative to the largest singular value, so a change of units (x → D x, u → E u) does not
    change the verdict.
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    return _pbh_stabilizable(*_balanced_pair(A, B, *balancing(A, B)), tol)


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, P): DARE solution P and gain K = (BᵀPB + R)⁻¹BᵀPA for the law u = −Kx.

    Preconditions are checked first (R ≻ 0, Q ⪰ 0, (A, B) stabilisable by the scale-invariant
    PBH test); the result is verified (DARE residual relative to P and Q, ρ(A − BK) < 1).

    Units: the problem is balanced (``balancing``: x = T x̃, u = S ũ with T, S diagonal powers of
    two) and, unless every factor lies within 2^±BALANCE_SPREAD (then it is solved as given),
    the DARE is solved for (T⁻¹AT, T⁻¹BS, TQT, SRS) and transformed back, K = S K̃ T⁻¹,
    P = T⁻¹ P̃ T⁻¹ (exact, the factors being powers of two). A change of units by 1e±4 then
    gives the same K, transformed (to ~1e-12 on well-conditioned problems; before, the PBH
    test's absolute tolerance refused about half of such rescaled problems as unstabilisable).
    """
    A, B, Q, R = (np.asarray(M, float) for M in (A, B, Q, R))
    if np.linalg.eigvalsh(0.5 * (R + R.T)).min() <= 0:
        raise ValueError("dlqr: R must be symmetric positive definite")
    if np.linalg.eigvalsh(0.5 * (Q + Q.T)).min() < -1e-12 * max(1.0, np.abs(Q).max()):
        raise ValueError("dlqr: Q must be symmetric positive semidefinite")
    t, s = balancing(A, B, R)
    As, Bs = _balanced_pair(A, B, t, s)
    if not _pbh_stabilizable(As, Bs, 1e-9):
        raise ValueError("dlqr: (A, B) is not stabilisable; no stabilising LQR gain exists")
    scaled = bool(np.max(np.abs(np.log2(np.concatenate([t, s])))) > BALANCE_SPREAD)
    if scaled:
        Qs, Rs = Q * np.outer(t, t), R * np.outer(s, s)
    else:  # well scaled: the unscaled DARE, bit for bit (BALANCE_SPREAD)
        As, Bs, Qs, Rs = A, B, Q, R
    P = scipy.linalg.solve_discrete_are(As, Bs, Qs, Rs)
    P = 0.5 * (P + P.T)
    K = np.linalg.solve(Bs.T @ P @ Bs + Rs, Bs.T @ P @ As)
    residual = As.T @ P @ As - As.T @ P @ Bs @ K + Qs - P
    scale = max(np.abs(P).max(), np.abs(Qs).max()) if scaled else max(1.0, np.abs(P).max())
    if np.abs(residual).max() > 1e-6 * scale:
        raise RuntimeError(f"dlqr: DARE residual {np.abs(residual).max():.3e} too large")
    if not is_schur(As - Bs @ K):
        raise RuntimeError("dlqr: the DARE gain does not stabilise A (rho(A - BK) >= 1)")
    if not scaled:
        return K, P
    return K * (s[:, None] / t[None, :]), P / np.outer(t, t)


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


__all__ = ["balancing", "calibrate_q_bias", "Calibration", "controllability_gramian", "dlqr", "gramian_scaling",
           "is_schur", "is_stabilizable", "spectral_radius", "state_weight"]
