"""A delay-aware ancillary law on the lifted delay state, co-designed with a common Lyapunov function.

Lifted error state (``workbench.delay.lifted``): η_k = [e_k; b_{k,1}; …; b_{k,d̄}], e = x − z,
b_{k,j} = c_{k−j} − v_k, with z⁺ = Az + Bv. The rigid tube law issues c_k = v_k − K e_k; here the
controller also feeds back the commands it issued itself (it knows them), so

    c_k = v_k − K_η η_k,        K_η ∈ R^{m × N},  N = n + m d̄.

With u'_k = c_k − v_k = −K_η η_k the lifted error obeys η⁺ = Â_σ η + B̂_σ u' + F Δv, where
(Â_σ, B̂_σ) are the open-loop lift's modes (``lifted_open_loop``: e⁺ = Ae + B u' for σ = 0,
e⁺ = Ae + B b_σ for σ ≥ 1; b_1⁺ = u' − Δv, b_j⁺ = b_{j−1} − Δv) and F = [0; −I; …; −I]. So

    η⁺ = A_σ η + F Δv,     A_σ = Â_σ − B̂_σ K_η,   σ ∈ {0, …, d̄}.

K_η = [K, 0, …, 0] gives back ``lifted_error_modes(A, B, K, d̄)`` exactly.

**Co-design (decay LMI, then the exact RPI proof).** A common P ≻ 0 with A_σᵀ P A_σ ⪯ λP for
every σ is, with Q = P⁻¹ and Y = K_η Q (Schur complement, congruence by diag(Q, Q)),

    [[λQ, (Â_σ Q − B̂_σ Y)ᵀ], [Â_σ Q − B̂_σ Y, Q]] ⪰ 0   for every σ,

an LMI in (Q, Y) for fixed λ < 1 (Boyd, El Ghaoui, Feron & Balakrishnan, *LMIs in System and
Control Theory*, SIAM 1994, §7.2; Daafouz, Riedinger & Iung, IEEE TAC 47(11), 2002, for the
switched case). It is homogeneous, so Q ⪰ I normalises it, and min tr Q picks one solution. It
is solved in scaled coordinates (states by the mean-square size of the rigid law's lifted loop
under uniform switching, inputs by Δv_max) with cvxpy + CLARABEL; λ is tried on a short grid,
smallest first, and the first feasible value is kept. The Δv disturbance is not in this LMI (the
RPI version needs one LMI per mode and vertex of W, 2^{m−1}(d̄ + 1) blocks of size 2N + 1):
the closed-loop modes are then handed to ``switched_rpi_ellipsoid``, the very certificate the
rigid law uses (its own CQLF, the smallest radius, and the exact per-mode checks
``exact_mode_checks`` and ``check_rpi`` with ball-arithmetic multipliers). "Proved" is that
exact verdict, never the LMI's status. A common quadratic function certifies arbitrary switching,
a superset of the channel's admissible ages, so the proof covers every delay sequence d_k ≤ d̄.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Sequence

import cvxpy as cp
import numpy as np

from ..delay.lifted import lifted_error_modes, lifted_open_loop
from ..sets import Zonotope
from ..synthesis.lqr import dlqr
from .switched import SOLVER, SwitchedCertificate, _scaling, solve_clarabel, switched_rpi_ellipsoid

#: Decay rates λ tried for the co-design LMI, smallest (fastest decay) first.
LAMBDA_GRID = (0.95, 0.99, 0.999)


@dataclass(frozen=True)
class DelayAwareLaw:
    """K_η of c = v − K_η η and its closed-loop lifted modes (module docstring)."""

    d_max: int
    K_eta: np.ndarray | None
    modes: tuple[np.ndarray, ...]
    F: np.ndarray
    #: 'designed' (the LMI returned a gain) or 'infeasible' / 'solver-failed'.
    status: str
    reason: str
    #: λ of the first feasible LMI, and P = Q⁻¹ of that LMI (original coordinates).
    lam: float | None = None
    P: np.ndarray | None = None
    #: max_σ ‖A_σ‖_P recomputed from the returned (P, K_η): < 1 iff P is a common decay function.
    norm_P_max: float = float("inf")
    params: dict[str, Any] = field(default_factory=dict)
    #: CPU seconds (process time) of the co-design.
    cpu_time: float = 0.0

    @property
    def designed(self) -> bool:
        return self.status == "designed"


def _check_system(A, B, d_max) -> tuple[np.ndarray, np.ndarray, int]:
    A, B = np.asarray(A, float), np.asarray(B, float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ValueError(f"delay-aware law: A must be a non-empty square matrix, got shape {A.shape}")
    if B.ndim != 2 or B.shape[0] != A.shape[0] or B.shape[1] == 0:
        raise ValueError(f"delay-aware law: B must be n x m with n = {A.shape[0]} and m >= 1, got shape {B.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
        raise ValueError("delay-aware law: A and B must be finite")
    if isinstance(d_max, bool) or int(d_max) != d_max or int(d_max) < 1:
        raise ValueError(f"delay-aware law: d_max must be an integer >= 1 (the lifted state needs a buffer), got {d_max!r}")
    return A, B, int(d_max)


def delay_aware_modes(A: np.ndarray, B: np.ndarray, K_eta: np.ndarray, d_max: int) -> tuple[list[np.ndarray], np.ndarray]:
    """(A_σ = Â_σ − B̂_σ K_η for σ = 0…d̄, F) of η⁺ = A_σ η + F Δv under c = v − K_η η."""
    A, B, d = _check_system(A, B, d_max)
    n, m = B.shape
    K_eta = np.asarray(K_eta, float)
    if K_eta.shape != (m, n + m * d):
        raise ValueError(f"delay_aware_modes: K_eta must be {m} x {n + m * d} (m x (n + m d̄)), got {K_eta.shape}")
    As, Bs = lifted_open_loop(A, B, d)
    F = lifted_error_modes(A, B, np.zeros((m, n)), d)[1]
    return [Ah - Bh @ K_eta for Ah, Bh in zip(As, Bs)], F


def codesign_delay_aware(A: np.ndarray, B: np.ndarray, d_max: int, dv_max: Sequence[float] | np.ndarray, *,
                         K_ref: np.ndarray | None = None, lambdas: Sequence[float] = LAMBDA_GRID) -> DelayAwareLaw:
    """K_η and a common P with A_σᵀPA_σ ⪯ λP ∀σ, by the LMI of the module docstring.

    ``dv_max`` (the bound on |Δv| per input) scales the inputs; ``K_ref`` (default: the LQR gain
    for Q = I, R = I) only scales the states, by the mean-square size of the rigid law's lifted
    loop under uniform switching driven by F·Δv_max. The returned P is checked: ``norm_P_max``.
    """
    A, B, d = _check_system(A, B, d_max)
    n, m = B.shape
    dv = np.asarray(dv_max, float).ravel()
    if dv.shape != (m,) or not np.all(np.isfinite(dv)) or np.any(dv <= 0):
        raise ValueError(f"codesign_delay_aware: dv_max must be {m} finite positive numbers, got {dv_max!r}")
    lams = [float(x) for x in lambdas]
    if not lams or any(not 0 < x < 1 for x in lams):
        raise ValueError(f"codesign_delay_aware: every decay rate must lie in (0, 1), got {lambdas!r}")
    t0 = time.process_time()
    if K_ref is None:
        K_ref = dlqr(A, B, np.eye(n), np.eye(m))[0]
    K_ref = np.asarray(K_ref, float)
    if K_ref.shape != (m, n):
        raise ValueError(f"codesign_delay_aware: K_ref must be {m} x {n}, got {K_ref.shape}")
    rigid, F = lifted_error_modes(A, B, K_ref, d)
    sig = _scaling(rigid, F @ np.diag(dv), iters=300)
    T, Ti, Su = np.diag(1.0 / sig), np.diag(sig), np.diag(dv)
    As, Bs = lifted_open_loop(A, B, d)
    As_s, Bs_s = [T @ M @ Ti for M in As], [T @ Bh @ Su for Bh in Bs]
    N = n + m * d
    params: dict[str, Any] = {"solver": SOLVER, "lambda_grid": lams, "scaling": "rigid lifted loop, mean-square",
                              "lifted_dimension": N, "lmi_statuses": {}}
    for lam in sorted(lams):
        Q, Y = cp.Variable((N, N), symmetric=True), cp.Variable((m, N))
        cons = [Q >> np.eye(N)]
        for Am, Bm in zip(As_s, Bs_s):
            M = Am @ Q - Bm @ Y
            cons.append(cp.bmat([[lam * Q, M.T], [M, Q]]) >> 0)
        prob = cp.Problem(cp.Minimize(cp.trace(Q)), cons)
        try:
            solve_clarabel(prob)
            status = str(prob.status)
        except cp.SolverError as exc:
            status = f"solver_error: {exc}"
        params["lmi_statuses"][lam] = status
        if status not in ("optimal", "optimal_inaccurate") or Q.value is None or Y.value is None:
            continue
        Qs = 0.5 * (Q.value + Q.value.T)
        K_eta = Su @ np.linalg.solve(Qs.T, Y.value.T).T @ T      # K_s = Y Q⁻¹ in scaled units, back to η, c
        Ps = np.linalg.inv(Qs)
        P = T @ (0.5 * (Ps + Ps.T)) @ T
        modes, F = delay_aware_modes(A, B, K_eta, d)
        w, U = np.linalg.eigh(P)
        if w.min() <= 0:
            params["lmi_statuses"][lam] = status + " (P not positive definite)"
            continue
        Lc = U @ np.diag(1.0 / np.sqrt(w))                        # Lc Lcᵀ = P⁻¹
        normP = max(float(np.linalg.norm(np.linalg.solve(Lc, M @ Lc), 2)) for M in modes)
        return DelayAwareLaw(d, K_eta, tuple(modes), F, "designed",
                             f"LMI {status} at λ = {lam}; max_σ ‖A_σ‖_P = {normP:.6f}", lam, P, normP, params,
                             time.process_time() - t0)
    failed = all(s.startswith("solver_error") for s in params["lmi_statuses"].values())
    return DelayAwareLaw(d, None, (), F, "solver-failed" if failed else "infeasible",
                         f"co-design LMI gave no gain at any λ: {params['lmi_statuses']}", params=params,
                         cpu_time=time.process_time() - t0)


def certify_delay_aware(A: np.ndarray, B: np.ndarray, d_max: int, dv_max: Sequence[float] | np.ndarray, *,
                        K_ref: np.ndarray | None = None,
                        lambdas: Sequence[float] = LAMBDA_GRID) -> tuple[DelayAwareLaw, SwitchedCertificate | None]:
    """The co-designed law and its RPI certificate for W = F·box(Δv_max), proved by the exact checks
    of ``switched_rpi_ellipsoid`` (None when the co-design gave no gain)."""
    law = codesign_delay_aware(A, B, d_max, dv_max, K_ref=K_ref, lambdas=lambdas)
    if not law.designed:
        return law, None
    W = Zonotope(G=law.F @ np.diag(np.asarray(dv_max, float).ravel()))
    cert = switched_rpi_ellipsoid(law.modes, W, d_max=law.d_max, name=f"delay-aware-cqlf-d{law.d_max}")
    return law, cert


__all__ = ["certify_delay_aware", "codesign_delay_aware", "delay_aware_modes", "DelayAwareLaw", "LAMBDA_GRID"]
