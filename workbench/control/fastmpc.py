"""Fast online solve of the MPC QP: a pre-computed exact solution when no bound is active,
a verified active-set guess or a warm-started dual active-set QP (DAQP) when one is.

The QP is the one of ``control.qp`` (eqs. (5)–(7)). In deviation coordinates dx = x − x_ref the
dynamics are affine, dx⁺ = A dx + B u + c with c = (A − I) x_ref, and the equality-constrained
problem (bounds dropped) is solved by the finite-horizon Riccati recursion from P_N = P:

    K_i = (R + BᵀP_{i+1}B)⁻¹ BᵀP_{i+1}A,   k_i = (R + BᵀP_{i+1}B)⁻¹ Bᵀ(P_{i+1}c + s_{i+1}),
    P_i = Q + AᵀP_{i+1}(A − BK_i),          s_i = (A − BK_i)ᵀ(P_{i+1}c + s_{i+1}),   s_N = 0,

with u_i = −K_i dx_i − k_i. Rolling it forward once from the unit columns gives one affine map
[dx_0; 1] ↦ (u_0…u_{N−1}, x_0…x_N), so an online solve is two matrix–vector products. The
QP is strictly convex (R ≻ 0), so when that trajectory satisfies every bound it *is* the
constrained optimum (the bounds are then inactive and all multipliers zero). Otherwise the
condensed QP

    min ½ UᵀHU + fᵀU,  H = 2(ΓᵀQ̄Γ + R̄),  f = 2ΓᵀQ̄(Φ dx_0 + C),  u_min ≤ U ≤ u_max,
    x_min − x_ref − Φ dx_0 − C ≤ ΓU ≤ x_max − x_ref − Φ dx_0 − C,

with X = Φ dx_0 + ΓU + C the stacked predictions x_1…x_N and Q̄ = blkdiag(Q, …, Q, P), goes to
the cheapest exact method that succeeds:

0. an active-set guess for the input-box QP (the previous step's active set shifted by one
   stage, as the horizon recedes; then unshifted; then the violated bounds, refined by a few
   primal-dual active-set steps), solved in closed form with the pre-computed H⁻¹ and accepted
   only if its KKT conditions hold (every input within bounds, multipliers of the right sign);
1. DAQP on the input-box QP (set up and factorised once, warm-started from its last active set);
2. DAQP on the full QP with the state rows (which cost O(N²) per solve and are rarely active).

Stages 0 and 1 drop the state bounds; their optimum is accepted only when it satisfies them,
since the optimum of a relaxation that is feasible for the full problem is its optimum.

Bounds may be one vector per signal or one row per stage (Tube-MPC tightens stage-wise);
``set_bounds`` changes them without rebuilding anything. ``FastMPC`` is a ``control.qp.QPBackend``.

Rate limit (``MPCProblemData.rate_limit`` = r): the rows u_prev − r ≤ u_0 ≤ u_prev + r and
−r ≤ u_{i+1} − u_i ≤ r are general linear inequalities D U ∈ [lo, hi], which the active-set
guesses of stage 0 do not handle. With a rate limit a solve takes its own route
(``_solve_rate``): the unconstrained optimum if it satisfies every bound and rate row (exact, as
above), else DAQP on the QP with the rows [D; Γ] (Γ only with state bounds), warm-started from
its last active set. ``set_previous_input`` moves u_prev.
"""

from __future__ import annotations

import copy
import hashlib
import time
from collections import OrderedDict
from dataclasses import dataclass, replace
from functools import cached_property

import daqp
import numpy as np
from scipy.linalg.lapack import dposv

from .qp import OK_STATUSES, MPCProblemData, MPCResult, failed_result

#: DAQP treats magnitudes at or above this as infinite.
_DAQP_INF = 1e30
#: DAQP exit flags that mean an optimal point (1: optimal, 2: optimal with soft constraints).
_DAQP_OK = (1, 2)
#: Rows per block of ``solve_many``'s feasibility test.
_ROWS = 256
#: Primal-dual active-set refinements tried before handing the QP to DAQP.
_PDAS_ITERS = 4
_DAQP_STATUS = {-1: "infeasible", -2: "cycling", -3: "unbounded", -4: "iteration_limit",
                -5: "nonconvex", -6: "initial_active_set_overdetermined", -7: "setup_failed"}


@dataclass(frozen=True)
class AffinePolicy:
    """The unconstrained optimum as an affine map of [dx_0; 1] (dx_0 = x_init − x_ref).

    ``U @ z`` is the stacked inputs u_0…u_{N−1} (N·n_u,), ``X @ z`` the stacked predicted
    states x_0…x_N in deviation coordinates ((N+1)·n_x,), ``K`` the time-varying gains K_i.
    """

    U: np.ndarray
    X: np.ndarray
    K: np.ndarray
    k: np.ndarray


def riccati_policy(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, P: np.ndarray,
                   N: int, c: np.ndarray | None = None) -> AffinePolicy:
    """Finite-horizon affine Riccati recursion (module docstring) and its forward roll-out."""
    nx, nu = B.shape
    c = np.zeros(nx) if c is None else np.asarray(c, float)
    K = np.empty((N, nu, nx))
    k = np.empty((N, nu))
    Pn, s = np.asarray(P, float), np.zeros(nx)
    for i in range(N - 1, -1, -1):
        BtP = B.T @ Pn
        G = R + BtP @ B
        rhs = np.column_stack([BtP @ A, BtP @ c + B.T @ s])
        sol = np.linalg.solve(G, rhs)
        K[i], k[i] = sol[:, :nx], sol[:, nx]
        Acl = A - B @ K[i]
        s = Acl.T @ (Pn @ c + s)
        Pn = Q + A.T @ Pn @ Acl
        Pn = 0.5 * (Pn + Pn.T)  # keep it symmetric against round-off over long horizons
    T = np.hstack([np.eye(nx), np.zeros((nx, 1))])  # dx_i = T_i [dx_0; 1]
    Us, Xs = [], [T]
    for i in range(N):
        Ui = -K[i] @ T
        Ui[:, nx] -= k[i]
        T = A @ T + B @ Ui
        T[:, nx] += c
        Us.append(Ui)
        Xs.append(T)
    return AffinePolicy(U=np.vstack(Us), X=np.vstack(Xs), K=K, k=k)


def condensed_matrices(A: np.ndarray, B: np.ndarray, N: int,
                       c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Φ, Γ, C) with stacked dx_1…dx_N = Φ dx_0 + Γ U + C for dx⁺ = A dx + B u + c."""
    nx, nu = B.shape
    powers = [np.eye(nx)]
    for _ in range(N):
        powers.append(A @ powers[-1])
    Phi = np.vstack(powers[1:])
    AkB = np.stack([powers[j] @ B for j in range(N)])  # A^j B, j = 0…N−1
    lag = np.arange(N)[:, None] - np.arange(N)[None, :]  # block (i, j) of Γ is A^{i−j} B
    blocks = np.where((lag >= 0)[:, :, None, None], AkB[np.clip(lag, 0, None)], 0.0)
    Gamma = blocks.transpose(0, 2, 1, 3).reshape(N * nx, N * nu)
    Cv = np.cumsum(np.stack([powers[j] @ c for j in range(N)]), axis=0).reshape(-1)
    return Phi, Gamma, Cv


def _check_matrix(name: str, M: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    M = np.asarray(M, dtype=float)
    if M.shape != shape:
        raise ValueError(f"FastMPC: {name} must have shape {shape}, got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"FastMPC: {name} has NaN or inf entries")
    return M


def _check_psd(name: str, M: np.ndarray, *, strict: bool) -> None:
    if not np.allclose(M, M.T, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(M).max())):
        raise ValueError(f"FastMPC: {name} must be symmetric")
    lam = np.linalg.eigvalsh(0.5 * (M + M.T))
    floor = 1e-12 * max(1.0, np.abs(lam).max())
    if strict and lam.min() <= floor:
        raise ValueError(f"FastMPC: {name} must be positive definite (λ_min = {lam.min():.3g}); "
                         "the input weight R needs R ≻ 0 for a unique optimum")
    if not strict and lam.min() < -floor:
        raise ValueError(f"FastMPC: {name} must be positive semidefinite (λ_min = {lam.min():.3g})")


def _stage_bounds(name: str, value: np.ndarray, rows: int, n: int) -> np.ndarray:
    """A bound given per signal (n,) or per stage (rows, n), returned as (rows, n)."""
    v = np.asarray(value, dtype=float)
    if v.shape == (n,):
        v = np.broadcast_to(v, (rows, n))
    elif v.shape != (rows, n):
        raise ValueError(f"FastMPC: {name} must have shape ({n},) or ({rows}, {n}), got {v.shape}")
    if np.any(np.isnan(v)):
        raise ValueError(f"FastMPC: {name} has NaN entries (use ±inf for 'no bound')")
    return np.array(v)


#: Condensed QPs kept per process, keyed by a digest of (A, B, Q, R, P, N, c): Monte Carlo
#: runs and repeated closed loops rebuild the same controller, and the condensing products
#: are the expensive part of its set-up (read-only arrays, so sharing is safe).
_CONDENSED_CACHE: "OrderedDict[bytes, dict]" = OrderedDict()
_CONDENSED_CACHE_SIZE = 4


def _qp_key(*arrays: np.ndarray) -> bytes:
    h = hashlib.sha1()
    for a in arrays:
        a = np.ascontiguousarray(a, dtype=float)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.digest()


def _condensed_qp(key: bytes, A, B, Q, R, P, N: int, c) -> dict:
    """The condensed QP data of the module docstring, from the per-process cache if present."""
    if key in _CONDENSED_CACHE:
        _CONDENSED_CACHE.move_to_end(key)
        return _CONDENSED_CACHE[key]
    nx = A.shape[0]
    Phi, Gamma, Cv = condensed_matrices(A, B, N, c)
    Qbar_G = np.empty_like(Gamma)
    for i in range(N):  # Q̄Γ block row by block row (Q̄ is block diagonal)
        Qbar_G[i * nx:(i + 1) * nx] = (P if i == N - 1 else Q) @ Gamma[i * nx:(i + 1) * nx]
    H = 2.0 * (Gamma.T @ Qbar_G + np.kron(np.eye(N), R))
    H = 0.5 * (H + H.T)
    GtQ = 2.0 * Qbar_G.T
    Hinv = np.linalg.inv(H)
    cond = {"Phi": Phi, "Gamma": Gamma, "C": Cv, "H": H, "F": GtQ @ Phi, "f0": GtQ @ Cv,
            "none": np.zeros((0, Gamma.shape[1])), "Hinv": Hinv,
            # rows of (ΓH⁻¹)ᵀ = H⁻¹Γᵀ: a guessed active set moves the predictions by −μ·rows_A
            "HinvGt": Hinv @ Gamma.T}
    for v in cond.values():
        v.flags.writeable = False
    _CONDENSED_CACHE[key] = cond
    while len(_CONDENSED_CACHE) > _CONDENSED_CACHE_SIZE:
        _CONDENSED_CACHE.popitem(last=False)
    return cond


def _shift_stage(idx: np.ndarray, nu: int, nU: int) -> np.ndarray:
    """An active set of the stacked inputs moved one stage earlier, as the horizon recedes:
    stage i+1 -> i, and the new last stage repeats the old last stage."""
    # idx is sorted (flatnonzero, union1d, setdiff1d and this shift keep it so), so
    # "idx >= nu" and "idx >= nU - nu" are suffixes: two binary searches, no masks
    return np.concatenate((idx[idx.searchsorted(nu):] - nu, idx[idx.searchsorted(nU - nu):]))


@dataclass(frozen=True)
class BatchSolve:
    """R solves of one QP (``FastMPC.solve_many``): row r is what ``solve`` returns from X0[r]
    after the same earlier solves of run r (warm start ``active``).

    Paths (``path``): 'unconstrained' (one matrix product for all rows), 'active-set-<guess>'
    (the verified guesses of stage 0, rows with the same guessed set solved together), 'qp-inputs'
    / 'qp' (DAQP, row by row), or the failure's status.
    """

    u: np.ndarray
    """First inputs (R, n_u); NaN on a failed row."""
    u_pred: np.ndarray
    """Predicted inputs (R, N, n_u)."""
    dx_pred: np.ndarray
    """Predicted states in deviation from the reference, x_pred − x_ref (R, N+1, n_x)."""
    x_ref: np.ndarray
    status: np.ndarray
    """``MPCResult.status`` per row (object array of str)."""
    ok: np.ndarray
    """Rows with a usable optimum (status in ``OK_STATUSES``)."""
    objective: np.ndarray
    path: np.ndarray
    active_upper: np.ndarray
    """(R, N·n_u) masks of the inputs at their upper bound that the next solve of each run
    guesses first (``solve``'s last active set, all False for none): pass this result back as
    ``solve_many(..., warm=...)``."""
    active_lower: np.ndarray
    """The same for the lower bounds."""
    solve_time: float
    """Wall-clock seconds of the whole batch."""

    @cached_property
    def x_pred(self) -> np.ndarray:
        """Predicted states (R, N+1, n_x); row 0 is x_init up to round-off."""
        return self.dx_pred + self.x_ref

    def state(self, i: int) -> np.ndarray:
        """The predicted states x_i of every row (R, n_x), without forming all of ``x_pred``."""
        return self.dx_pred[:, i] + self.x_ref

    def __len__(self) -> int:
        return len(self.status)

    def row(self, r: int) -> MPCResult:
        """Row r as the ``MPCResult`` of one solve (solve_time: the batch's share)."""
        solver = ("fast-unconstrained" if self.path[r] == "unconstrained"
                  else "fast-qp" if self.ok[r] else "fast")
        return MPCResult(u=self.u[r].copy(), x_pred=self.dx_pred[r] + self.x_ref,
                         u_pred=self.u_pred[r].copy(), status=str(self.status[r]),
                         objective=float(self.objective[r]), solve_time=self.solve_time / len(self),
                         solver=solver, info={"path": str(self.path[r])})


class FastMPC:
    """Online solver of one ``MPCProblemData`` QP: ``FastMPC(data).solve(x_init) -> MPCResult``
    (the exact backend of ``control.qp.QPBackend``).

    Options (keyword-only):
      ``bound_initial_state`` — also require x_min ≤ x_0 ≤ x_max (x_0 = x_init is fixed, so a
        violation means the QP is infeasible); default False: bounds apply to x_1…x_N.
      ``feas_tol`` — slack allowed when accepting the unconstrained solution (default 0: the
        accepted solution is exactly feasible, hence exactly optimal).
      ``fallback`` — 'daqp' (default) or 'none': without a QP solver, a bounded step that the
        verified active-set guess does not solve reports ``status='bound_active'``.
      ``daqp_settings`` — dict passed to DAQP (e.g. ``{'primal_tol': 1e-8}``).
      ``prepare_fallback`` — condense and factorise the QP for DAQP at construction (default
        True), so that the first step with an active bound pays no set-up; False defers it.
      ``offset`` — the affine term c_m of a prediction model x⁺ = A x + B u + c_m (a model
        linearised away from an equilibrium); default 0.

    ``set_model(A, B, c)`` moves this QP to another prediction model (re-linearisation);
    ``with_model(A, B, offset)`` is a copy on it, this one unchanged.
    """

    name = "fast"

    def __init__(self, data: MPCProblemData, *, bound_initial_state: bool = False,
                 feas_tol: float = 0.0, fallback: str = "daqp",
                 daqp_settings: dict | None = None, prepare_fallback: bool = True,
                 offset: np.ndarray | None = None) -> None:
        N = int(data.N)
        if N < 1 or N != data.N:
            raise ValueError(f"FastMPC: the horizon N must be an integer >= 1, got {data.N!r}")
        A = np.asarray(data.A, dtype=float)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"FastMPC: A must be square, got shape {A.shape}")
        nx = A.shape[0]
        B = np.asarray(data.B, dtype=float)
        if B.ndim != 2 or B.shape[0] != nx:
            raise ValueError(f"FastMPC: B must have {nx} rows (n_x), got shape {B.shape}")
        nu = B.shape[1]
        A, B = _check_matrix("A", A, (nx, nx)), _check_matrix("B", B, (nx, nu))
        Q, R, P = (_check_matrix(n, getattr(data, n), s)
                   for n, s in (("Q", (nx, nx)), ("R", (nu, nu)), ("P", (nx, nx))))
        _check_psd("Q", Q, strict=False)
        _check_psd("P", P, strict=False)
        _check_psd("R", R, strict=True)
        x_ref = np.asarray(data.x_ref, dtype=float).reshape(-1)
        if x_ref.shape != (nx,) or not np.all(np.isfinite(x_ref)):
            raise ValueError(f"FastMPC: x_ref must be a finite vector of length {nx}")
        if fallback not in ("daqp", "none"):
            raise ValueError(f"FastMPC: fallback must be 'daqp' or 'none', got {fallback!r}")
        if not (np.isfinite(feas_tol) and feas_tol >= 0):
            raise ValueError(f"FastMPC: feas_tol must be finite and >= 0, got {feas_tol!r}")

        self.data = data
        self.N, self.nx, self.nu = N, nx, nu
        self._Q, self._R, self._P = Q, R, P
        self._x_ref = x_ref
        self._bound_x0 = bool(bound_initial_state)
        self._feas_tol = float(feas_tol)
        self._fallback = fallback
        self._daqp_settings = dict(daqp_settings or {})
        self._nU = N * nu
        self._load_model(A, B, offset)
        self.stats = {"solves": 0, "unconstrained": 0, "guess": 0, "qp": 0, "qp_iterations": 0}
        self._active: tuple[np.ndarray, np.ndarray] | None = None  # last active input bounds
        self._rate = None if data.rate_limit is None else np.asarray(data.rate_limit, float).reshape(-1)
        if self._rate is not None and (self._rate.shape != (nu,) or not np.all(self._rate >= 0)):
            raise ValueError(f"FastMPC: rate_limit must have {nu} entries >= 0")
        self._u_prev = np.zeros(nu)
        self.set_bounds(x_min=data.x_min, x_max=data.x_max, u_min=data.u_min, u_max=data.u_max)
        if prepare_fallback and fallback == "daqp":
            self._prepare_fallback()

    def _load_model(self, A: np.ndarray, B: np.ndarray, offset: np.ndarray | None) -> None:
        """Everything that depends on the prediction model: the Riccati map, its objective, and
        (emptied, built on first use) the condensed QP and the DAQP workspaces."""
        nx, N, R, Q, P = self.nx, self.N, self._R, self._Q, self._P
        if offset is None:
            offset = np.zeros(nx)
        offset = np.asarray(offset, dtype=float).reshape(-1)
        if offset.shape != (nx,) or not np.all(np.isfinite(offset)):
            raise ValueError(f"FastMPC: offset must be a finite vector of length {nx}")
        self._A, self._B = A, B
        # dx⁺ = A dx + B u + c in deviation coordinates: c = (A − I) x_ref + c_m
        self._c = A @ self._x_ref - self._x_ref + offset
        self._key = _qp_key(A, B, Q, R, P, np.array([N]), self._c)
        policy = riccati_policy(A, B, Q, R, P, N, self._c)
        self.policy = policy
        # one stacked map for inputs and states: a single matvec per solve
        self._M = np.vstack([policy.U, policy.X])
        self._Mx = np.ascontiguousarray(self._M[:, :nx])  # contiguous: the matvec of every solve
        self._m0 = np.ascontiguousarray(self._M[:, nx])
        # the objective of the roll-out as a quadratic form in [dx_0; 1] (13 × 13 here)
        MU = policy.U.reshape(N, self.nu, nx + 1)
        MX = policy.X.reshape(N + 1, nx, nx + 1)
        self._Jz = (np.einsum("iaj,ab,ibk->jk", MU, R, MU)
                    + np.einsum("iaj,ab,ibk->jk", MX[:N], Q, MX[:N]) + MX[N].T @ P @ MX[N])
        # its blocks, split once: J = dx_0ᵀ J_xx dx_0 + dx_0ᵀ (2 j_x) + j_0
        self._Jxx = np.ascontiguousarray(self._Jz[:nx, :nx])
        self._jx2 = 2.0 * self._Jz[:nx, nx]
        self._j0 = float(self._Jz[nx, nx])
        self._daqp: dict = {}
        self._daqp_buffers: dict = {}
        self._cond = None

    def set_model(self, A: np.ndarray, B: np.ndarray, c: np.ndarray | None = None) -> None:
        """Predict with x⁺ = A x + B u + c from now on; weights, horizon, bounds, options and
        u_prev stay. The Riccati map is rebuilt (cheap); the DAQP set-up waits for the first
        step that needs it. The last active input set stays the first guess: a guess is
        accepted only if its KKT conditions hold for the new model."""
        A = _check_matrix("A", A, (self.nx, self.nx))
        B = _check_matrix("B", B, (self.nx, self.nu))
        self._load_model(A, B, c)
        self.data = replace(self.data, A=A, B=B)

    def with_model(self, A: np.ndarray, B: np.ndarray, offset: np.ndarray | None = None) -> "FastMPC":
        """A copy of this QP on the model x⁺ = A x + B u + offset (``set_model``), this one
        unchanged; the statistics stay one count across the copies."""
        new = copy.copy(self)  # weights, bounds, options, u_prev, last active set, stats
        new.set_model(A, B, offset)
        return new

    def restart(self) -> None:
        """Nothing to forget: every accepted point is the exact optimum, and the warm start
        (the last active set, DAQP's working set) only chooses which exact method runs first.
        Kept as it is, so a controller's reset does not change its solves (``QPBackend``)."""

    # ------------------------------------------------------------------ bounds
    def set_bounds(self, *, x_min=None, x_max=None, u_min=None, u_max=None) -> None:
        """Replace any of the bounds (per signal or per stage; x bounds may have N or N+1 rows).

        Cheap: only the bound arrays change; the factorisations are kept. Rows of a stage-wise
        state bound are x_1…x_N (N rows) or x_0…x_N (N+1 rows).
        """
        N, nx, nu = self.N, self.nx, self.nu

        def xb(name, v, old):
            if v is None:
                return old
            v = np.asarray(v, dtype=float)
            if v.ndim == 2 and v.shape[0] == N:  # x_1…x_N given: x_0 inherits row 0
                v = np.vstack([v[:1], v])
            return _stage_bounds(name, v, N + 1, nx)

        new = {
            "x_min": xb("x_min", x_min, getattr(self, "_x_lo", None)),
            "x_max": xb("x_max", x_max, getattr(self, "_x_hi", None)),
            "u_min": self._u_lo if u_min is None else _stage_bounds("u_min", u_min, N, nu),
            "u_max": self._u_hi if u_max is None else _stage_bounds("u_max", u_max, N, nu),
        }
        for lo, hi in (("x_min", "x_max"), ("u_min", "u_max")):
            bad = np.argwhere(new[lo] > new[hi])
            if bad.size:
                i, j = bad[0]
                raise ValueError(f"FastMPC: {lo}[stage {i}, entry {j}] = {new[lo][i, j]:g} exceeds "
                                 f"{hi} = {new[hi][i, j]:g}: the bound set is empty")
        self._x_lo, self._x_hi = new["x_min"], new["x_max"]
        self._u_lo, self._u_hi = new["u_min"], new["u_max"]
        # bounds on the deviations dx_1…dx_N and on U, flattened once for the online check
        self._dx_lo = (self._x_lo[1:] - self._x_ref).reshape(-1)
        self._dx_hi = (self._x_hi[1:] - self._x_ref).reshape(-1)
        self._U_lo, self._U_hi = self._u_lo.reshape(-1), self._u_hi.reshape(-1)
        # aligned with z = [U; dx_0; dx_1…dx_N] (dx_0 is free here: ±inf), tolerance included
        free0 = np.full(self.nx, np.inf)
        tol = self._feas_tol
        self._z_lo = np.concatenate([self._U_lo, -free0, self._dx_lo]) - tol
        self._z_hi = np.concatenate([self._U_hi, free0, self._dx_hi]) + tol
        self._has_state_bounds = bool(np.isfinite(self._dx_lo).any() or np.isfinite(self._dx_hi).any())

    # ------------------------------------------------------------------ solve
    def solve(self, x_init: np.ndarray) -> MPCResult:
        """First input and predictions of the MPC QP from ``x_init`` (exact when accepted)."""
        t0 = time.perf_counter()
        x_init = np.asarray(x_init, dtype=float).reshape(-1)
        if x_init.shape != (self.nx,):
            raise ValueError(f"FastMPC.solve: x_init must have length {self.nx}, got {x_init.size}")
        if not np.isfinite(x_init).all():
            raise ValueError("FastMPC.solve: x_init has NaN or inf entries")
        self.stats["solves"] += 1
        if self._bound_x0 and (np.any(x_init < self._x_lo[0]) or np.any(x_init > self._x_hi[0])):
            return self._failed("infeasible", t0, "x_init violates the bound on x_0")
        dx0 = x_init - self._x_ref
        z = self._Mx @ dx0 + self._m0
        if self._rate is not None:
            return self._solve_rate(dx0, t0, z)
        # z = [U; dx_0; dx_1…dx_N]: U and dx_1…dx_N against their bounds in one comparison
        if (z >= self._z_lo).all() and (z <= self._z_hi).all():
            self.stats["unconstrained"] += 1
            self._active = None
            U = z[: self._nU].reshape(self.N, self.nu)
            DX = z[self._nU:].reshape(self.N + 1, self.nx)
            return self._result(U, DX, "unconstrained-optimal", "fast-unconstrained", t0,
                                {"path": "unconstrained", "active_bounds": 0},
                                objective=self._unconstrained_objective(dx0))
        return self._solve_qp(dx0, t0, z)

    def solve_many(self, X0: np.ndarray, warm: "BatchSolve | None" = None) -> BatchSolve:
        """``solve`` for every row of X0 (R, n_x): R runs of this one QP, each with its own warm
        start, the active sets of ``warm`` (the same runs' previous ``BatchSolve``; None: fresh
        runs, as a newly built QP).

        Row r equals ``solve(X0[r])`` on a copy of this QP whose last active set is warm's row r,
        to round-off (matrix products over rows instead of one vector), except on rows that go to
        DAQP: they share one workspace, whose warm start changes DAQP's iterates, so they agree to
        DAQP's accuracy (~1e-11 relative). Rows whose unconstrained
        optimum z = M [dx_0; 1] meets every bound are done by one product Z = DX_0 Mᵀ for all.
        The others go through the guesses of stage 0 in ``solve``'s order (shifted, previous,
        violated, then up to ``_PDAS_ITERS`` primal-dual steps), one stage at a time over all of
        them, the active sets held as boolean masks; rows that guess the same set A share one
        Cholesky factor of (H⁻¹)_AA (a multi-right-hand-side solve) and the KKT test is row-wise.
        Only rows no guess settles go on alone to DAQP (its workspace is shared by the rows:
        its warm start picks the order of exact steps, not the optimum). ``solve``'s own warm
        start is left as it was. QPs with rate rows are solved run by run (``solve``).
        """
        t0 = time.perf_counter()
        X0 = np.asarray(X0, dtype=float)
        if X0.ndim != 2 or X0.shape[1] != self.nx:
            raise ValueError(f"FastMPC.solve_many: X0 must have shape (R, {self.nx}), got {X0.shape}")
        if not np.isfinite(X0).all():
            raise ValueError("FastMPC.solve_many: X0 has NaN or inf entries")
        if self._rate is not None:
            raise ValueError("FastMPC.solve_many: a QP with rate rows is solved run by run (solve)")
        R, N, nx, nu, nU = X0.shape[0], self.N, self.nx, self.nu, self._nU
        if warm is not None and len(warm) != R:
            raise ValueError(f"FastMPC.solve_many: warm has {len(warm)} rows for {R}")
        warm_up = np.zeros((R, nU), bool) if warm is None else warm.active_upper
        warm_lo = np.zeros((R, nU), bool) if warm is None else warm.active_lower
        self.stats["solves"] += R
        DX0 = X0 - self._x_ref
        Z = DX0 @ self._Mx.T  # every row's unconstrained optimum [U; dx_0; dx_1…dx_N]
        Z += self._m0
        obj = np.einsum("ij,ij->i", DX0, DX0 @ self._Jxx.T + self._jx2) + self._j0
        status = np.full(R, "unconstrained-optimal", dtype=object)
        path = np.full(R, "unconstrained", dtype=object)
        up, lo = np.zeros((R, nU), bool), np.zeros((R, nU), bool)
        todo = np.ones(R, bool)
        if self._bound_x0:
            bad = np.any((X0 < self._x_lo[0]) | (X0 > self._x_hi[0]), axis=1)
            status[bad], path[bad] = "infeasible", "infeasible"
            Z[bad], obj[bad] = np.nan, np.nan
            up[bad], lo[bad] = warm_up[bad], warm_lo[bad]  # solve keeps its warm start there
            todo &= ~bad
        free = np.empty(R, bool)
        for i in range(0, R, _ROWS):  # row blocks: the comparisons' temporaries stay in cache
            Zi = Z[i:i + _ROWS]
            free[i:i + _ROWS] = ((Zi >= self._z_lo) & (Zi <= self._z_hi)).all(axis=1)
        free &= todo
        self.stats["unconstrained"] += int(free.sum())
        rest = np.flatnonzero(todo & ~free)
        if rest.size:
            self._solve_bounded_rows(rest, Z, DX0, obj, status, path, up, lo, warm_up, warm_lo)
        U = Z[:, :nU].reshape(R, N, nu)
        ok = free.copy()
        if rest.size:
            ok[rest] = np.isin(status[rest], list(OK_STATUSES))
        return BatchSolve(u=U[:, 0].copy(), u_pred=U, dx_pred=Z[:, nU:].reshape(R, N + 1, nx),
                          x_ref=self._x_ref, status=status, ok=ok, objective=obj, path=path,
                          active_upper=up, active_lower=lo, solve_time=time.perf_counter() - t0)

    def _try_guess_rows(self, Z: np.ndarray, idx: np.ndarray, GU: np.ndarray,
                        GL: np.ndarray) -> tuple[np.ndarray, ...]:
        """``_try_active_set`` for rows ``idx`` of Z with guessed masks GU, GL (upper, lower),
        rows with equal masks together. Returns per row: accepted (KKT holds), states within
        their bounds, the point U (clipped to b on A), its Γ-moved predictions DXs, J − J_unc,
        and for the primal-dual step the unclipped point and μ scattered onto the inputs."""
        cd = self._cond
        nU, nx = self._nU, self.nx
        n = idx.size
        ok, states = np.zeros(n, bool), np.zeros(n, bool)
        U_new = Z[idx, :nU].copy()
        raw = U_new.copy()
        mu_full = np.zeros((n, nU))
        dJ = np.zeros(n)
        DXs = np.empty((n, Z.shape[1] - nU - nx))  # filled on the accepted rows only
        if n == 0:
            return ok, states, U_new, DXs, dJ, raw, mu_full
        groups: dict[bytes, list[int]] = {}
        for j, key in enumerate(np.packbits(np.hstack([GU, GL]), axis=1)):
            groups.setdefault(key.tobytes(), []).append(j)
        for members in groups.values():
            mem = np.array(members)
            up, lo = np.flatnonzero(GU[members[0]]), np.flatnonzero(GL[members[0]])
            A = np.concatenate((up, lo))
            if A.size == 0:
                continue  # an empty guess is no guess (``_try_active_set``)
            rows_A = cd["Hinv"].take(A, axis=0)
            b = np.concatenate((self._U_hi.take(up), self._U_lo.take(lo)))
            S = rows_A.take(A, axis=1)
            Uu = U_new[mem]
            _, mu, info = dposv(S, np.asfortranarray((Uu.take(A, axis=1) - b).T))
            if info != 0:
                continue
            mu = mu.T  # (rows, |A|)
            Ug = Uu - mu @ rows_A
            raw[mem] = Ug
            Ug[:, A] = b
            nup = up.size
            good = ((mu[:, :nup].min(axis=1, initial=0.0) >= 0.0)
                    & (mu[:, nup:].max(axis=1, initial=0.0) <= 0.0)
                    & (Ug >= self._U_lo).all(axis=1) & (Ug <= self._U_hi).all(axis=1))
            mu_full[np.ix_(mem, A)] = mu
            if not good.any():
                continue
            acc = mem[good]
            ok[acc] = True
            U_new[acc] = Ug[good]
            DXs[acc] = Z[idx[acc], nU + nx:] - mu[good] @ cd["HinvGt"].take(A, axis=0)
            dJ[acc] = 0.5 * np.einsum("ij,ij->i", mu[good] @ S, mu[good])
        if self._has_state_bounds:
            states[ok] = ((DXs[ok] >= self._dx_lo).all(axis=1) & (DXs[ok] <= self._dx_hi).all(axis=1))
        else:
            states[ok] = True
        return ok, states, U_new, DXs, dJ, raw, mu_full

    def _solve_bounded_rows(self, rows: np.ndarray, Z: np.ndarray, DX0: np.ndarray,
                            obj: np.ndarray, status: np.ndarray, path: np.ndarray,
                            up: np.ndarray, lo: np.ndarray, warm_up: np.ndarray,
                            warm_lo: np.ndarray) -> None:
        """The rows of ``solve_many`` whose unconstrained optimum breaks a bound, in place."""
        self._condense()
        nU, nx, nu = self._nU, self.nx, self.nu
        to_daqp: list[np.ndarray] = []

        def settle(idx, GU, GL, how):
            """Try the guesses; take the accepted rows; return (rows left, their try)."""
            res = self._try_guess_rows(Z, idx, GU, GL)
            ok, states, U_new, DXs, dJ = res[:5]
            take = ok & states
            r = idx[take]
            Z[r, :nU], Z[r, nU + nx:] = U_new[take], DXs[take]
            obj[r] += dJ[take]
            status[r] = "optimal"
            path[r] = f"active-set-{how}"
            up[r], lo[r] = GU[take], GL[take]
            self.stats["guess"] += int(take.sum())
            to_daqp.append(idx[ok & ~states])  # as solve: a KKT point breaking a state bound
            return ~ok, res

        def shift(M):  # ``_shift_stage`` on masks: stage i+1 -> i, the last stage kept
            S = np.empty_like(M)
            S[:, :nU - nu], S[:, nU - nu:] = M[:, nu:], M[:, nU - nu:]
            return S

        has = warm_up[rows].any(axis=1) | warm_lo[rows].any(axis=1)
        idx = rows[has]
        left, _ = settle(idx, shift(warm_up[idx]), shift(warm_lo[idx]), "shifted")
        idx = idx[left]
        left, _ = settle(idx, warm_up[idx], warm_lo[idx], "previous")
        idx = np.union1d(rows[~has], idx[left])
        U_unc = Z[idx, :nU]
        GU, GL = U_unc > self._U_hi, U_unc < self._U_lo
        left, res = settle(idx, GU, GL, "violated")
        for it in range(_PDAS_ITERS):  # primal-dual active-set steps from the last guess
            raw, mu = res[5][left], res[6][left]
            idx, GU, GL = idx[left], GU[left], GL[left]
            NU = (GU & (mu > 0.0)) | (raw > self._U_hi)
            NL = ((GL & (mu < 0.0)) | (raw < self._U_lo)) & ~NU
            moved = (NU != GU).any(axis=1) | (NL != GL).any(axis=1)
            to_daqp.append(idx[~moved])
            idx, GU, GL = idx[moved], NU[moved], NL[moved]
            if not idx.size:
                break
            left, res = settle(idx, GU, GL, f"pdas-{it + 1}")
        else:
            to_daqp.append(idx[left])
        keep = self._active
        for r in np.sort(np.concatenate(to_daqp)):
            self._active = (np.flatnonzero(warm_up[r]), np.flatnonzero(warm_lo[r]))
            res1 = self._solve_daqp(DX0[r], time.perf_counter())
            a = self._active
            up[r], lo[r] = False, False
            if a is not None:
                up[r, a[0]], lo[r, a[1]] = True, True
            Z[r, :nU] = res1.u_pred.reshape(-1)
            Z[r, nU:] = (res1.x_pred - self._x_ref).reshape(-1)
            obj[r], status[r] = res1.objective, res1.status
            path[r] = res1.info.get("path", res1.status)
        self._active = keep

    def _condense(self) -> dict:
        """Condensed H, H⁻¹, Γ, Φ, C and the linear-term maps (computed once per QP data)."""
        if self._cond is None:
            self._cond = _condensed_qp(self._key, self._A, self._B, self._Q, self._R, self._P,
                                       self.N, self._c)
        return self._cond

    def _daqp_solve(self, key: str, f: np.ndarray, A: np.ndarray, hi: np.ndarray,
                    lo: np.ndarray) -> tuple[np.ndarray | None, int, dict]:
        """Set up (first use) or update the DAQP workspace ``key`` and solve; (U, flag, info).

        Each workspace keeps its active set between calls: the warm start.
        """

        hi, lo = np.minimum(hi, _DAQP_INF), np.maximum(lo, -_DAQP_INF)
        f = np.array(f)  # writable: the cached linear terms are read-only
        model = self._daqp.get(key)
        if model is None:
            model = daqp.Model()
            # DAQP wants writable buffers it may keep: private copies, owned by this instance
            H, A = np.array(self._cond["H"]), np.array(A)
            self._daqp_buffers[key] = (H, A)
            flag, _ = model.setup(H, f, A, hi, lo, np.zeros(hi.size, dtype=np.int32))
            if flag >= 0 and self._daqp_settings:
                model.settings = self._daqp_settings
        else:
            flag = model.update(f=f, bupper=hi, blower=lo)
        if flag < 0:
            self._daqp.pop(key, None)
            return None, -7, {}
        self._daqp[key] = model
        U, _, exitflag, info = model.solve()
        self.stats["qp"] += 1
        self.stats["qp_iterations"] += int(info.get("iterations", 0))
        if exitflag not in _DAQP_OK:
            self._daqp.pop(key, None)  # a failed workspace is not a warm start worth keeping
            return None, int(exitflag), info
        return np.asarray(U, dtype=float), int(exitflag), info

    def _try_active_set(self, U_unc: np.ndarray, up: np.ndarray,
                        lo: np.ndarray) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, float,
                                                 np.ndarray]:
        """The input-box QP's KKT point for a guessed active set, or None if it is not one.

        With U_i = u_max,i on ``up`` and u_min,i on ``lo`` (A = up ∪ lo, b the bounds there),
        HU + f + E_Aᵀμ = 0 gives μ = (H⁻¹)_AA⁻¹ (U_unc,A − b) and U = U_unc − (H⁻¹)_{:,A} μ,
        U_unc = −H⁻¹f. Accepted only if every input is within its bounds and μ ≥ 0 on ``up``,
        μ ≤ 0 on ``lo``: the KKT conditions, so the point is then the exact optimum.
        Returns (U or None, U before clipping, μ, J(U) − J(U_unc), A = up ∪ lo in that order).

        This runs on every bounded step of a closed loop, where its cost is the count of numpy
        calls on small arrays rather than arithmetic: hence ``take`` (no fancy-index parsing),
        ndarray methods instead of the ``np.all`` wrappers, and μ's sign test before the bounds.
        """
        nup = up.size
        if nup + lo.size == 0:
            return None, U_unc, np.zeros(0), 0.0, up
        A = np.concatenate((up, lo))
        rows = self._cond["Hinv"].take(A, axis=0)  # H⁻¹ symmetric: rows A are (H⁻¹)_{:,A}ᵀ
        b = np.concatenate((self._U_hi.take(up), self._U_lo.take(lo)))
        S = rows.take(A, axis=1)  # (H⁻¹)_AA, positive definite: one LAPACK Cholesky solve
        _, mu, info = dposv(S, U_unc.take(A) - b)
        if info != 0:
            return None, U_unc, np.zeros(A.size), 0.0, A
        U = U_unc - mu @ rows
        raw = U.copy()
        U[A] = b
        # μ ≥ 0 on the upper bounds, ≤ 0 on the lower ones (a NaN fails both comparisons)
        ok = bool(mu[:nup].min(initial=0.0) >= 0.0 and mu[nup:].max(initial=0.0) <= 0.0
                  and (U >= self._U_lo).all() and (U <= self._U_hi).all())
        # J(U) − J(U_unc) = ½ΔUᵀHΔU = ½ μᵀ(H⁻¹)_AA μ: the objective without re-evaluating it
        return (U if ok else None), raw, mu, 0.5 * float(mu @ S @ mu), A

    def _guess_active_set(self, U_unc: np.ndarray) -> tuple[np.ndarray | None, str, tuple | None,
                                                            np.ndarray, float, np.ndarray]:
        """Exact solution of the input-box QP from guessed active sets, without a QP solver.

        Guesses, in order: the previous step's active set shifted by one stage (the receding
        horizon), the same set unshifted, then the bounds the unconstrained optimum violates,
        refined by up to ``_PDAS_ITERS`` primal-dual active-set updates. Each guess is accepted
        only through the KKT check of ``_try_active_set``. Returns (U or None, which guess,
        the active (upper, lower) indices, μ, J(U) − J(U_unc), their concatenation A).
        """
        nu, nU = self.nu, self._nU

        def shift(idx):
            return _shift_stage(idx, nu, nU)

        def guesses():  # lazily: the first one usually holds
            if self._active is not None:
                up, lo = self._active
                yield ("shifted", shift(up), shift(lo))
                yield ("previous", up, lo)
            yield ("violated", np.flatnonzero(U_unc > self._U_hi), np.flatnonzero(U_unc < self._U_lo))

        for name, up, lo in guesses():
            U, raw, mu, dJ, A = self._try_active_set(U_unc, up, lo)
            if U is not None:
                return U, name, (up, lo), mu, dJ, A
        return self._pdas(U_unc, up, lo, mu, raw)

    def _pdas(self, U_unc: np.ndarray, up: np.ndarray, lo: np.ndarray, mu: np.ndarray,
              raw: np.ndarray) -> tuple[np.ndarray | None, str, tuple | None, np.ndarray, float,
                                        np.ndarray]:
        """Up to ``_PDAS_ITERS`` primal-dual active-set steps from a rejected guess (up, lo) with
        multipliers μ and unclipped point ``raw``; returns as ``_guess_active_set``."""
        for it in range(_PDAS_ITERS):  # primal-dual active-set steps from the last guess
            keep_up = up[mu[: up.size] > 0.0]
            keep_lo = lo[mu[up.size:] < 0.0]
            new_up = np.union1d(keep_up, np.flatnonzero(raw > self._U_hi))
            new_lo = np.union1d(keep_lo, np.flatnonzero(raw < self._U_lo))
            new_lo = np.setdiff1d(new_lo, new_up)
            if np.array_equal(new_up, up) and np.array_equal(new_lo, lo):
                break
            up, lo = new_up.astype(int), new_lo.astype(int)
            U, raw, mu, dJ, A = self._try_active_set(U_unc, up, lo)
            if U is not None:
                return U, f"pdas-{it + 1}", (up, lo), mu, dJ, A
        return None, "", None, np.zeros(0), 0.0, np.zeros(0, dtype=int)

    def _prepare_fallback(self) -> None:
        """Condense and set up both DAQP workspaces at dx_0 = 0 (no online set-up later)."""
        cd = self._condense()
        f = cd["f0"]
        self._daqp_solve("inputs", f, cd["none"], self._U_hi, self._U_lo)
        if self._has_state_bounds:
            free = cd["C"]
            self._daqp_solve("full", f, cd["Gamma"], np.concatenate([self._U_hi, self._dx_hi - free]),
                             np.concatenate([self._U_lo, self._dx_lo - free]))
        self.stats.update(qp=0, qp_iterations=0)  # set-up solves are not online solves

    def _solve_qp(self, dx0: np.ndarray, t0: float, z: np.ndarray) -> MPCResult:
        """The bounded QP, cheapest exact method first (module docstring).

        Stage 0 guesses the active set of the input-box QP and checks its KKT conditions
        (``_guess_active_set``); stage 1 is DAQP on the input-box QP; stage 2 DAQP on the full
        QP with the state rows. Stages 0 and 1 drop the state bounds (rarely active): their
        optimum, when it satisfies them, is the optimum of the full QP (a relaxation's optimum
        that is feasible is optimal). Each DAQP workspace is warm-started from its last active set.
        """
        cd = self._condense()

        def states_ok(DXs):
            return not self._has_state_bounds or bool((DXs >= self._dx_lo).all()
                                                      and (DXs <= self._dx_hi).all())

        U, how, active, mu, dJ, A = self._guess_active_set(z[: self._nU])
        if U is not None:
            # Γ(U − U_unc) = −ΓH⁻¹_{:,A}μ
            DXs = z[self._nU + self.nx:] - mu @ cd["HinvGt"].take(A, axis=0)
            if states_ok(DXs):
                self.stats["guess"] += 1
                self._active = active
                DX = np.concatenate((dx0, DXs)).reshape(self.N + 1, self.nx)
                return self._result(U.reshape(self.N, self.nu), DX, "optimal", "fast-qp", t0,
                                    {"path": f"active-set-{how}", "active_bounds": int(A.size)},
                                    objective=self._unconstrained_objective(dx0) + dJ)
        return self._solve_daqp(dx0, t0)

    def _solve_daqp(self, dx0: np.ndarray, t0: float) -> MPCResult:
        """Stages 1 and 2 of ``_solve_qp`` (DAQP on the input-box QP, then on the full QP), for
        a step that the active-set guesses of stage 0 did not settle."""
        cd = self._condense()

        def states_ok(DXs):
            return not self._has_state_bounds or bool((DXs >= self._dx_lo).all()
                                                      and (DXs <= self._dx_hi).all())

        if self._fallback == "none":
            return self._failed("bound_active", t0, "no verified active-set guess and "
                                                    "fallback='none'")
        free = cd["Phi"] @ dx0 + cd["C"]  # predictions with U = 0
        f = cd["F"] @ dx0 + cd["f0"]
        U, flag, info = self._daqp_solve("inputs", f, cd["none"], self._U_hi, self._U_lo)
        stage = "qp-inputs"
        if U is not None:
            DXs = free + cd["Gamma"] @ U
            if not states_ok(DXs):
                U = None
        if U is None and self._has_state_bounds:
            stage = "qp"
            U, flag, info = self._daqp_solve("full", f, cd["Gamma"],
                                             np.concatenate([self._U_hi, self._dx_hi - free]),
                                             np.concatenate([self._U_lo, self._dx_lo - free]))
            if U is not None:
                DXs = free + cd["Gamma"] @ U
        if U is None:
            self._active = None
            return self._failed(_DAQP_STATUS.get(flag, f"daqp_exit_{flag}"), t0,
                                f"DAQP exit flag {flag}")
        viol = max(float(np.max(self._U_lo - U, initial=0.0)),
                   float(np.max(U - self._U_hi, initial=0.0)),
                   float(np.max(self._dx_lo - DXs, initial=0.0)),
                   float(np.max(DXs - self._dx_hi, initial=0.0)))
        scale = 1.0 + max(np.abs(U).max(initial=0.0), np.abs(DXs).max(initial=0.0))
        if viol > 1e-6 * scale:
            self._active = None
            return self._failed("inaccurate", t0, f"DAQP point violates a bound by {viol:.3g}")
        return self._accept(U, DXs, dx0, t0, {"path": stage,
                                              "iterations": int(info.get("iterations", 0)),
                                              "max_violation": viol})

    # ------------------------------------------------------------------ rate limit
    def set_previous_input(self, u_prev: np.ndarray) -> None:
        """u_prev of the rate row |u_0 − u_prev| ≤ r (module docstring); unused without one."""
        u_prev = np.asarray(u_prev, dtype=float).reshape(self.nu)
        if not np.all(np.isfinite(u_prev)):
            raise ValueError("FastMPC.set_previous_input: u_prev must be finite")
        self._u_prev = u_prev.copy()

    @property
    def previous_input(self) -> np.ndarray | None:
        """The u_prev of the next solve (None without a rate limit)."""
        return None if self._rate is None else self._u_prev.copy()

    def _rate_rows(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(D, lo, hi) with D U = [u_0; u_1 − u_0; …; u_{N−1} − u_{N−2}] ∈ [lo, hi]."""
        nU, nu = self._nU, self.nu
        D = np.eye(nU) - np.eye(nU, k=-nu)
        r = np.tile(self._rate, self.N)
        lo, hi = -r.copy(), r.copy()
        lo[:nu] += self._u_prev
        hi[:nu] += self._u_prev
        return D, lo, hi

    def _solve_rate(self, dx0: np.ndarray, t0: float, z: np.ndarray) -> MPCResult:
        """The QP with rate rows: the unconstrained optimum if feasible, else DAQP on [D; Γ]."""
        D, rlo, rhi = self._rate_rows()
        U = z[: self._nU]
        DXs = z[self._nU + self.nx:]
        tol = self._feas_tol
        dU = D @ U
        if (np.all(U >= self._U_lo - tol) and np.all(U <= self._U_hi + tol)
                and np.all(DXs >= self._dx_lo - tol) and np.all(DXs <= self._dx_hi + tol)
                and np.all(dU >= rlo - tol) and np.all(dU <= rhi + tol)):
            self.stats["unconstrained"] += 1
            return self._result(U.reshape(self.N, self.nu), np.vstack([dx0, DXs.reshape(self.N, self.nx)]),
                                "unconstrained-optimal", "fast-unconstrained", t0,
                                {"path": "unconstrained", "active_bounds": 0},
                                objective=self._unconstrained_objective(dx0))
        if self._fallback == "none":
            return self._failed("bound_active", t0, "rate or bound active and fallback='none'")
        cd = self._condense()
        free = cd["Phi"] @ dx0 + cd["C"]
        f = cd["F"] @ dx0 + cd["f0"]
        rows, hi, lo = [D], [self._U_hi, rhi], [self._U_lo, rlo]
        if self._has_state_bounds:
            rows.append(cd["Gamma"])
            hi.append(self._dx_hi - free)
            lo.append(self._dx_lo - free)
        U, flag, info = self._daqp_solve("rate", f, np.vstack(rows), np.concatenate(hi),
                                         np.concatenate(lo))
        if U is None:
            return self._failed(_DAQP_STATUS.get(flag, f"daqp_exit_{flag}"), t0,
                                f"DAQP exit flag {flag}")
        DXs = free + cd["Gamma"] @ U
        dU = D @ U
        viol = max(float(np.max(self._U_lo - U, initial=0.0)), float(np.max(U - self._U_hi, initial=0.0)),
                   float(np.max(self._dx_lo - DXs, initial=0.0)), float(np.max(DXs - self._dx_hi, initial=0.0)),
                   float(np.max(rlo - dU, initial=0.0)), float(np.max(dU - rhi, initial=0.0)))
        scale = 1.0 + max(np.abs(U).max(initial=0.0), np.abs(DXs).max(initial=0.0))
        if viol > 1e-6 * scale:
            return self._failed("inaccurate", t0, f"DAQP point violates a bound by {viol:.3g}")
        return self._accept(U, DXs, dx0, t0, {"path": "qp-rate", "max_violation": viol,
                                              "iterations": int(info.get("iterations", 0))})

    def _accept(self, U: np.ndarray, DXs: np.ndarray, dx0: np.ndarray, t0: float,
                info: dict) -> MPCResult:
        """Record the input bounds U sits on (the next step's guess) and build the result."""
        tol = 1e-10 * (1.0 + np.abs(U))
        at_hi = np.abs(U - self._U_hi) <= tol
        up = np.flatnonzero(at_hi)
        lo = np.flatnonzero(~at_hi & (np.abs(U - self._U_lo) <= tol))
        self._active = (up, lo)
        info["active_bounds"] = int(up.size + lo.size)
        DX = np.vstack([dx0, DXs.reshape(self.N, self.nx)])
        return self._result(U.reshape(self.N, self.nu), DX, "optimal", "fast-qp", t0, info)

    # ------------------------------------------------------------------ results
    def _objective(self, U: np.ndarray, DX: np.ndarray) -> float:
        """Σ_{i<N} dx_iᵀQdx_i + u_iᵀRu_i + dx_NᵀPdx_N (the reference's scaling, no ½)."""
        stage = np.sum((DX[:-1] @ self._Q) * DX[:-1])
        inputs = np.sum((U @ self._R) * U)
        return float(stage + inputs + DX[-1] @ self._P @ DX[-1])

    def _unconstrained_objective(self, dx0: np.ndarray) -> float:
        """J(U_unc) as the quadratic form [dx_0; 1]ᵀ J_z [dx_0; 1] of the Riccati roll-out."""
        return float(dx0 @ (self._Jxx @ dx0 + self._jx2) + self._j0)

    def _result(self, U, DX, status, solver, t0, info, objective: float | None = None) -> MPCResult:
        X = DX + self._x_ref
        obj = self._objective(U, DX) if objective is None else objective
        return MPCResult(u=U[0].copy(), x_pred=X, u_pred=U, status=status, objective=obj,
                         solve_time=time.perf_counter() - t0, solver=solver, info=info)

    def _failed(self, status: str, t0: float, reason: str) -> MPCResult:
        return failed_result(self.N, self.nx, self.nu, status, "fast", time.perf_counter() - t0,
                             {"reason": reason})


__all__ = ["AffinePolicy", "BatchSolve", "FastMPC", "condensed_matrices", "riccati_policy"]
