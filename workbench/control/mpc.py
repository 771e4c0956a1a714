"""Nominal MPC (eqs. (5)–(7)) and Tube-MPC (Sec. IV): the QP on one backend, and its controllers.

Nominal QP, in the notation of ``control.qp``:

    min  Σ_{i<N} ‖x_i − x_ref‖²_Q + ‖u_i‖²_R + ‖x_N − x_ref‖²_P
    s.t. x_0 = x_init,  x_{i+1} = A x_i + B u_i + c,
         x_min ≤ x_i ≤ x_max (i = 1…N),  u_min ≤ u_i ≤ u_max,  [x_N ∈ X_f],
         [|u_0 − u_prev| ≤ r,  |u_{i+1} − u_i| ≤ r (i = 0…N−2)]      (``rate_limit`` = r)

``NominalMPC`` holds the QP on one ``control.qp.QPBackend``: ``CvxpyQP`` here (x_init, x_ref,
the bounds and, with ``parametric_model=True``, A, B and the affine term c are
``cp.Parameter``s, so re-solving, tightening and re-linearising never rebuild the problem),
``fastmpc.FastMPC`` (solver='fast'), or a direct solver of ``control.solvers``. The controllers
(``NominalController``, ``TubeController``) are written once above it: the fallbacks, the tube
law, the nominal state carried between steps, and reset.

Tube-MPC, with the sign convention of docs/paper_reading.md, item 7 (the paper prints a plus sign):

    u = u_nom − K (x − x_nom),   so   e⁺ = (A − BK) e + w = A_cl e + w   for e = x − x_nom,

the nominal problem solved on tightened bounds X ⊖ E, U ⊖ KE. Two variants:
'rigid' — x_nom is propagated by the prediction model from the previous solution
(x_nom,k+1 = x_pred[1]); 'msr' — Mayne, Seron & Raković (2005): x_nom,0 is a decision
variable with x − x_nom,0 ∈ E.

Rate limit (optional, ``build_controller(rate_limit=r)``): the rows above bound the increments of
the *nominal* inputs over the horizon and against the nominal input v_{k−1} of the previous step
(the ``u_prev`` Parameter, 0 before the first step, so |v_0| ≤ r as the lifted delay model's
v_{−1} = 0 requires). This enforces the one exogenous assumption of the switched delay
certificate (``workbench.certificates.switched``), |Δv_k| = |v_k − v_{k−1}| ≤ Δv_max, whenever the
QP solves. The applied input u_k = v_k − K(x_k − z_k) changes by Δv_k − K(e_k − e_{k−1}); the
tube's share −KΔe is not limited by these rows but is accounted for by the certificate itself
(the buffered commands c_{k−j} − v_k are the lifted state, bounded by its set E). On a fallback
step (shifted plan or clipped ancillary law) the increment is not enforced; the closed loop
(``workbench.paper.simulate``) monitors it on every step.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from ..sets.base import frozen
from ..synthesis.lqr import dlqr
from ..ties import argmin_tied
from .fastmpc import FastMPC
from .qp import MPCProblemData, MPCResult, QPBackend, failed_result

if TYPE_CHECKING:  # annotations only: importing this module needs no cvxpy
    import cvxpy as cp

#: Default tolerances per solver; OSQP and SCS are first-order, so they are set tight enough
#: for the agreement tests and the post-solve verification below.
#: Clarabel's default gap tolerance (1e-8), relative to an objective of ~1e5 on the paper's
#: manoeuvre, leaves errors of ~1e-5 N·m in the torques of a constrained solve; 1e-10 brings
#: them to ~5e-7 at no measurable extra cost.
SOLVER_DEFAULTS: dict[str, dict[str, Any]] = {
    "CLARABEL": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "OSQP": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iter": 200000, "polishing": True,
             "warm_start": False},
    "SCS": {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 200000, "warm_start": False},
    # FastMPC keywords. The DAQP fallback is set up when a step first needs it (in a closed
    # loop most runs never do: ~25 ms of a 140 ms run saved); ``workbench bench`` times the
    # online solve with {"prepare_fallback": True}, i.e. no set-up inside any timed step.
    "fast": {"prepare_fallback": False},
}
#: Bound / dynamics violation (relative to 1 + |bound|) above which an "optimal" answer is rejected.
VERIFY_TOL: dict[str, float] = {"CLARABEL": 1e-6, "OSQP": 1e-4, "SCS": 1e-4}
#: The solvers ``CvxpyQP`` calls through cvxpy.
CVXPY_SOLVERS = ("CLARABEL", "OSQP", "SCS")
#: The names ``NominalMPC(solver=...)`` takes: a cvxpy solver, or the fast path.
SOLVERS = (*CVXPY_SOLVERS, "fast")


def _sqrt_psd(M: np.ndarray) -> np.ndarray:
    """L with LᵀL = M for symmetric PSD M (eigen-factor; tolerates singular Q)."""
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    return np.diag(np.sqrt(np.clip(w, 0.0, None))) @ V.T


@dataclass(frozen=True)
class EllipsoidalTerminalSet:
    """X_f = {x : (x − x_ref)ᵀ P (x − x_ref) ≤ level}, a level set of the terminal cost."""

    P: np.ndarray
    level: float

    def constraints(self, dz: cp.Expression) -> list[cp.Constraint]:
        """dz ∈ X_f for the deviation dz = x_N − x_ref."""
        import cvxpy as cp  # local: the fast path and the import of this module need no cvxpy

        return [cp.sum_squares(_sqrt_psd(np.asarray(self.P)) @ dz) <= self.level]


def lqr_terminal_set(data: MPCProblemData, K: np.ndarray) -> EllipsoidalTerminalSet:
    """Largest level set of xᵀPx on which u = −K(x − x_ref) respects the input bounds.

    max_{xᵀPx ≤ γ} k_iᵀx = √(γ k_iᵀP⁻¹k_i), so γ = min_i b_i² / (k_iᵀ P⁻¹ k_i), with b_i the
    distance from 0 to the nearer input bound. Invariant under A − BK when P is the DARE
    solution of (A, B, Q, R) and K its gain (the Lyapunov decrease of P). Requires 0 ∈ int U.
    """
    K = np.asarray(K, float)
    b = np.minimum(data.u_max, -data.u_min)
    if np.any(b <= 0):
        raise ValueError("lqr_terminal_set: u = 0 must lie strictly inside [u_min, u_max]")
    Pinv_K = np.linalg.solve(data.P, K.T)
    gains = np.einsum("ij,ji->i", K, Pinv_K)
    return EllipsoidalTerminalSet(P=np.array(data.P), level=float(np.min(b ** 2 / gains)))


def _containment(E: Any, z: cp.Expression) -> list[cp.Constraint]:
    """cvxpy constraints z ∈ E for any set with the ``workbench.sets`` protocol."""
    fn = getattr(E, "constraints", None)
    if not callable(fn):
        raise ValueError(f"{type(E).__name__} offers no cvxpy containment constraints "
                         "(expected a method constraints(expr), as in workbench.sets)")
    out = fn(z)
    return list(out) if isinstance(out, (list, tuple)) else [out]


def _set_violation(S: Any, V: np.ndarray) -> float:
    """Largest violation of S by the columns of V: max(Hv − h) for a set with rows A, b (an
    HPolytope), else the gauge excess max(γ_S(v) − 1)·(1 + ‖c‖) (0 for S None)."""
    if S is None or V.size == 0:
        return 0.0
    A, b = getattr(S, "A", None), getattr(S, "b", None)
    if isinstance(A, np.ndarray) and isinstance(b, np.ndarray) and A.ndim == 2:
        return max(0.0, float(np.max(A @ V - b[:, None])))
    g = np.asarray(S.gauge(V.T), float)
    return max(0.0, float(np.max(g)) - 1.0) * (1.0 + float(np.abs(S.center).max()))


def lqr_level_set(P: np.ndarray, H: np.ndarray, h: np.ndarray, x_ref: np.ndarray,
                  names: tuple[str, ...] | None = None) -> tuple[EllipsoidalTerminalSet, dict]:
    """The largest {z : (z − x_ref)ᵀP(z − x_ref) ≤ γ} inside {z : Hz ≤ h} (rows in z).

    max over the level set of H_i z is H_i x_ref + √(γ H_i P⁻¹ H_iᵀ), so
    γ = min_i (h_i − H_i x_ref)² / (H_i P⁻¹ H_iᵀ); requires H_i x_ref < h_i for every row
    (x_ref strictly inside). Returns the set and {"gamma", "binding" (row index), "binding_name"}.
    """
    P, H, h = np.asarray(P, float), np.atleast_2d(np.asarray(H, float)), np.asarray(h, float)
    names = names or tuple(f"row {i}" for i in range(H.shape[0]))
    slack = h - H @ np.asarray(x_ref, float)
    if np.any(slack <= 0):
        i = int(np.argmax(slack <= 0))
        raise ValueError(f"terminal set: x_ref is not strictly inside the tightened constraint {names[i]} "
                         f"(slack {slack[i]:.4g} <= 0); move x_ref inside or pass terminal=None")
    quad = np.einsum("ij,ji->i", H, np.linalg.solve(P, H.T))
    ratios = np.where(quad > 0, slack ** 2 / np.where(quad > 0, quad, 1.0), np.inf)
    # the level is the true minimum (every row must hold); the tie rule only names the row
    gamma = float(np.min(ratios))
    i = int(argmin_tied(ratios))
    return (EllipsoidalTerminalSet(P=frozen(P), level=gamma),
            {"gamma": gamma, "binding": i, "binding_name": names[i]})


def rate_vector(rate_limit: Any, nu: int) -> np.ndarray:
    """The per-input bound r on |u_{i+1} − u_i| as a vector of ``nu`` finite entries ≥ 0."""
    r = np.asarray(rate_limit, float).reshape(-1)
    if r.shape != (nu,) or not np.all(np.isfinite(r)) or np.any(r < 0):
        raise ValueError(f"rate_limit: expected {nu} finite entries >= 0, got {np.shape(rate_limit)}")
    return r


class CvxpyQP:
    """The QP (5)–(7) as a cvxpy problem compiled once around Parameters (a ``QPBackend``).

    ``solver``: 'CLARABEL' (reference), 'OSQP' or 'SCS', called with ``solver_options`` as they
    are. ``terminal_set``: X_f in deviation coordinates x_N − x_ref (any set with
    ``constraints(expr)``, e.g. ``lqr_terminal_set``). ``parametric_model=True`` makes A, B, c
    Parameters (``set_model``). ``initial_set=E`` frees x_0 with x_init − x_0 ∈ E (the MSR
    tube); x_0 is then also bounded by the state box. ``state_set`` / ``input_set``: sets (e.g.
    a tightened ``HPolytope``) whose own rows (Hx ≤ h) every x_i / u_i must also satisfy,
    beside the boxes (which may then be their interval hulls). An "optimal" answer whose
    dynamics or bounds are violated by more than ``VERIFY_TOL`` is reported as
    'verification_failed'.
    """

    def __init__(self, data: MPCProblemData, solver: str = "CLARABEL",
                 solver_options: dict[str, Any] | None = None, terminal_set: Any = None, *,
                 parametric_model: bool = False, initial_set: Any = None,
                 state_set: Any = None, input_set: Any = None) -> None:
        import cvxpy as cp  # local: the fast path and the import of this module need no cvxpy

        if solver not in CVXPY_SOLVERS:
            raise ValueError(f"CvxpyQP: solver {solver!r} is not one of {list(CVXPY_SOLVERS)}")
        self.data, self.solver, self.name = data, solver, f"cvxpy+{solver}"
        self.solver_options = dict(solver_options or {})
        self.parametric_model = parametric_model
        self.state_set, self.input_set, self.initial_set = state_set, input_set, initial_set
        d = data
        nx, nu, N = d.nx, d.nu, int(d.N)
        self.X = cp.Variable((nx, N + 1), name="x")
        self.U = cp.Variable((nu, N), name="u")
        self.x_init = cp.Parameter(nx, name="x_init")
        self.x_ref = cp.Parameter(nx, name="x_ref", value=np.asarray(d.x_ref, float))
        self.x_lo = cp.Parameter(nx, name="x_min", value=np.asarray(d.x_min, float))
        self.x_hi = cp.Parameter(nx, name="x_max", value=np.asarray(d.x_max, float))
        self.u_lo = cp.Parameter(nu, name="u_min", value=np.asarray(d.u_min, float))
        self.u_hi = cp.Parameter(nu, name="u_max", value=np.asarray(d.u_max, float))
        if parametric_model:
            self.A = cp.Parameter((nx, nx), name="A", value=np.asarray(d.A, float))
            self.B = cp.Parameter((nx, nu), name="B", value=np.asarray(d.B, float))
            self.c = cp.Parameter(nx, name="c", value=np.zeros(nx))
            dyn = self.X[:, 1:] == self.A @ self.X[:, :N] + self.B @ self.U + self.c[:, None]
        else:
            dyn = self.X[:, 1:] == np.asarray(d.A) @ self.X[:, :N] + np.asarray(d.B) @ self.U
        Xd = self.X - self.x_ref[:, None]
        cost = (cp.sum_squares(_sqrt_psd(d.Q) @ Xd[:, :N]) + cp.sum_squares(_sqrt_psd(d.R) @ self.U)
                + cp.sum_squares(_sqrt_psd(d.P) @ Xd[:, N]))
        first = 1 if initial_set is None else 0
        cons = [dyn,
                self.X[:, first:] <= self.x_hi[:, None], self.X[:, first:] >= self.x_lo[:, None],
                self.U <= self.u_hi[:, None], self.U >= self.u_lo[:, None]]
        if initial_set is None:
            cons.append(self.X[:, 0] == self.x_init)
        else:
            cons += _containment(initial_set, self.x_init - self.X[:, 0])
        if terminal_set is not None:  # any set with constraints(expr), in x − x_ref coordinates
            cons += _containment(terminal_set, self.X[:, N] - self.x_ref)
        for S, V, lo in ((self.state_set, self.X, first), (self.input_set, self.U, 0)):
            if S is not None:  # the set's own rows (Hx ≤ h), per stage, beside the hull box
                for i in range(lo, V.shape[1]):
                    cons += _containment(S, V[:, i])
        self.u_prev = None
        if d.rate_limit is not None:
            r = rate_vector(d.rate_limit, nu)
            self.u_prev = cp.Parameter(nu, name="u_prev", value=np.zeros(nu))
            dU0 = self.U[:, 0] - self.u_prev
            cons += [dU0 <= r, dU0 >= -r]
            if N > 1:
                dU = self.U[:, 1:] - self.U[:, :-1]
                cons += [dU <= r[:, None], dU >= -r[:, None]]
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        if not self.problem.is_dcp(dpp=True):  # a rebuild per solve would follow silently
            raise ValueError("CvxpyQP: the problem is not DPP; it would be recompiled every solve")

    @property
    def n_variables(self) -> int:
        """Scalar decision variables of the compiled problem (x_0 … x_N and u_0 … u_{N−1})."""
        return int(sum(v.size for v in self.problem.variables()))

    def set_bounds(self, *, x_min=None, x_max=None, u_min=None, u_max=None) -> None:
        """New Parameter values (no recompilation); each must stay below its upper bound."""
        for lo_p, hi_p, lo, hi, name in ((self.x_lo, self.x_hi, x_min, x_max, "x"),
                                         (self.u_lo, self.u_hi, u_min, u_max, "u")):
            lo = lo_p.value if lo is None else np.asarray(lo, float)
            hi = hi_p.value if hi is None else np.asarray(hi, float)
            if np.any(lo > hi):
                i = int(np.argmax(lo > hi))
                raise ValueError(f"CvxpyQP.set_bounds: {name}_min[{i}] = {lo[i]:g} exceeds "
                                 f"{name}_max[{i}] = {hi[i]:g}; the (tightened) set is empty")
            lo_p.value, hi_p.value = lo, hi

    def set_previous_input(self, u_prev: np.ndarray) -> None:
        """The u_prev Parameter (no recompilation); ignored without a rate limit."""
        if self.u_prev is None:
            return
        u_prev = np.asarray(u_prev, float).reshape(self.data.nu)
        if not np.all(np.isfinite(u_prev)):
            raise ValueError("CvxpyQP.set_previous_input: u_prev must be finite")
        self.u_prev.value = u_prev

    @property
    def previous_input(self) -> np.ndarray | None:
        return None if self.u_prev is None else np.array(self.u_prev.value)

    def set_model(self, A: np.ndarray, B: np.ndarray, c: np.ndarray | None = None) -> None:
        """New values of the A, B, c Parameters (needs ``parametric_model=True``; no recompile)."""
        if not self.parametric_model:
            raise ValueError("CvxpyQP.set_model: build with parametric_model=True to "
                             "re-linearise the prediction model")
        self.A.value, self.B.value = np.asarray(A, float), np.asarray(B, float)
        self.c.value = np.zeros(self.data.nx) if c is None else np.asarray(c, float)

    def restart(self) -> None:
        """Forget the solver state kept between solves, so that the next solve is computed as the
        first one was: cvxpy keeps the Clarabel instance of the first solve and updates its data
        on later ones, which rounds differently (~1e-16), so a reused controller's rerun would
        not repeat its first run bit for bit. (cvxpy has no public call for this.)"""
        getattr(self.problem, "_solver_cache", {}).clear()

    def solve(self, x_init: np.ndarray) -> MPCResult:
        """Solve from x_init; never raises on solver failure (status says what happened)."""
        import cvxpy as cp  # local (cached after __init__): the fast path needs no cvxpy

        x_init = np.asarray(x_init, dtype=float).reshape(self.data.nx)
        self.x_init.value = x_init
        try:
            with warnings.catch_warnings():  # "may be inaccurate" is reported in the status
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=self.solver, **self.solver_options)
            status = str(self.problem.status)
        except cp.error.SolverError as exc:
            status = f"solver_error: {str(exc).splitlines()[0][:120]}"
        stats = self.problem.solver_stats
        solve_time = float(getattr(stats, "solve_time", None) or 0.0) if stats else 0.0
        if status in ("optimal", "optimal_inaccurate") and self.U.value is not None:
            info = self._verify(x_init)
            if info["max_violation"] > VERIFY_TOL.get(self.solver, 1e-4):
                status = "verification_failed"
            return MPCResult(u=np.array(self.U.value[:, 0]), x_pred=np.array(self.X.value.T),
                             u_pred=np.array(self.U.value.T), status=status,
                             objective=float(self.problem.value), solve_time=solve_time,
                             solver=self.solver, info=info)
        return failed_result(int(self.data.N), self.data.nx, self.data.nu, status, self.solver,
                             solve_time)

    def _verify(self, x_init: np.ndarray) -> dict[str, float]:
        """Largest relative violation of the dynamics, the bounds and x_0 = x_init (if fixed)."""
        X, U = self.X.value, self.U.value
        A = self.A.value if self.parametric_model else self.data.A
        B = self.B.value if self.parametric_model else self.data.B
        c = self.c.value if self.parametric_model else 0.0
        first = 1 if self.initial_set is None else 0
        scale = 1.0 + np.abs(X).max()
        dyn = np.abs(X[:, 1:] - (A @ X[:, :-1] + B @ U + np.reshape(c, (-1, 1)))).max() / scale
        xv = max(0.0, float(np.max(X[:, first:] - self.x_hi.value[:, None])),
                 float(np.max(self.x_lo.value[:, None] - X[:, first:])))
        uv = max(0.0, float(np.max(U - self.u_hi.value[:, None])),
                 float(np.max(self.u_lo.value[:, None] - U)))
        x0v = float(np.abs(X[:, 0] - x_init).max()) / scale if self.initial_set is None else 0.0
        xs = 1.0 + float(np.abs(np.concatenate([self.x_lo.value, self.x_hi.value])).max())
        us = 1.0 + float(np.abs(np.concatenate([self.u_lo.value, self.u_hi.value])).max())
        xv = max(xv, _set_violation(self.state_set, X[:, first:]))
        uv = max(uv, _set_violation(self.input_set, U))
        info = {"dynamics_residual": float(dyn), "state_violation": xv / xs,
                "input_violation": uv / us, "initial_residual": x0v}
        if self.u_prev is not None:
            r = rate_vector(self.data.rate_limit, self.data.nu)
            dU = np.diff(np.column_stack([self.u_prev.value, U]), axis=1)
            info["rate_violation"] = float(max(0.0, np.max(np.abs(dU) - r[:, None]))) / us
        info["max_violation"] = max(info.values())
        return info


class NominalMPC:
    """The online QP (5)–(7) on one ``QPBackend``: ``solve(x_init)`` returns ``MPCResult``.

    ``solver`` picks the backend: 'CLARABEL' (reference), 'OSQP' or 'SCS' build a ``CvxpyQP``
    (with ``SOLVER_DEFAULTS`` under ``solver_options``), 'fast' a ``FastMPC`` (pre-factored,
    exact; box bounds only: no terminal, initial, state or input set). ``backend=`` takes one
    already built instead (e.g. a direct solver of ``workbench.control.solvers``).
    ``parametric_model=True`` allows ``set_model`` (re-linearised prediction). The checks every
    backend shares (finite x_init, a model change only when asked for) are made here once.
    """

    def __init__(self, data: MPCProblemData, solver: str = "CLARABEL",
                 solver_options: dict[str, Any] | None = None, terminal_set: Any = None,
                 *, parametric_model: bool = False, initial_set: Any = None,
                 state_set: Any = None, input_set: Any = None,
                 backend: QPBackend | None = None) -> None:
        if int(data.N) < 1:
            raise ValueError(f"NominalMPC: horizon N must be >= 1, got {data.N!r}")
        self.data = data
        self.parametric_model = parametric_model
        if backend is not None:
            if not isinstance(backend, QPBackend):
                raise TypeError(f"NominalMPC: backend {type(backend).__name__} is not a QPBackend")
            self.solver, self.solver_options, self.backend = backend.name, {}, backend
            return
        if solver not in SOLVERS:
            raise ValueError(f"NominalMPC: solver {solver!r} is not one of {list(SOLVERS)}")
        self.solver = solver
        self.solver_options = {**SOLVER_DEFAULTS.get(solver, {}), **(solver_options or {})}
        if solver != "fast":
            self.backend = CvxpyQP(data, solver, self.solver_options, terminal_set,
                                   parametric_model=parametric_model, initial_set=initial_set,
                                   state_set=state_set, input_set=input_set)
            return
        if initial_set is not None or terminal_set is not None:
            raise ValueError("NominalMPC: solver='fast' supports the rigid QP only (no "
                             "MSR initial set or terminal set)")
        if state_set is not None or input_set is not None:
            raise ValueError("NominalMPC: solver='fast' takes box bounds only (no state_set / "
                             "input_set); use a cvxpy solver such as 'CLARABEL' for polytopes")
        self.backend = FastMPC(data, **self.solver_options)

    @property
    def name(self) -> str:
        return self.backend.name

    @property
    def n_variables(self) -> int:
        """Scalar decision variables of the QP (x_0 … x_N and u_0 … u_{N−1})."""
        return self.data.n_variables

    @property
    def has_rate_limit(self) -> bool:
        return self.data.rate_limit is not None

    def set_bounds(self, x_min=None, x_max=None, u_min=None, u_max=None) -> None:
        """Replace (tightened) bounds without rebuilding; each must stay below its upper bound."""
        self.backend.set_bounds(x_min=x_min, x_max=x_max, u_min=u_min, u_max=u_max)

    def set_previous_input(self, u_prev: np.ndarray) -> None:
        """u_prev of the rate row |u_0 − u_prev| ≤ r; ignored without a rate limit."""
        self.backend.set_previous_input(u_prev)

    @property
    def previous_input(self) -> np.ndarray | None:
        return self.backend.previous_input

    def set_model(self, A: np.ndarray, B: np.ndarray, c: np.ndarray | None = None) -> None:
        """New prediction model x⁺ = A x + B u + c (needs ``parametric_model=True``)."""
        if not self.parametric_model:
            raise ValueError("NominalMPC.set_model: build with parametric_model=True to "
                             "re-linearise the prediction model")
        self.backend.set_model(A, B, c)

    def restart(self) -> None:
        """The backend's ``restart``: the next solve as if it were the first."""
        self.backend.restart()

    def solve(self, x_init: np.ndarray) -> MPCResult:
        """Solve from x_init; never raises on solver failure (status says what happened)."""
        x_init = np.asarray(x_init, dtype=float).reshape(self.data.nx)
        if not np.all(np.isfinite(x_init)):
            raise ValueError("NominalMPC.solve: x_init must be finite")
        return self.backend.solve(x_init)


# ---------------------------------------------------------------------- controllers
@dataclass(frozen=True)
class ControlStep:
    """What a controller decides at one step (all SI; vectors of the state/input layout)."""

    u: np.ndarray
    """Command issued to the actuator channel (N, N·m)."""
    u_nom: np.ndarray
    """Nominal input (equals ``u`` for nominal MPC)."""
    x_nom: np.ndarray
    """Nominal state the law refers to (the measured/predicted state for nominal MPC)."""
    status: str
    solve_time: float
    objective: float
    fallback: str = "none"
    """'none', 'shifted-plan' (previous plan, shifted) or 'ancillary-clipped' (−K(x − x_ref) clipped)."""
    info: dict = field(default_factory=dict)


def ancillary_gain(design: Any, q_scale: float = 1.0, r_scale: float = 1.0) -> np.ndarray:
    """LQR gain of (A_nom, B_nom, q_scale·Q, r_scale·R); (1, 1) is the design's own K."""

    if not (q_scale > 0 and r_scale > 0):
        raise ValueError("ancillary_gain: q_scale and r_scale must be > 0")
    if q_scale == 1.0 and r_scale == 1.0:
        return np.array(design.K)
    K, _ = dlqr(design.A, design.B, q_scale * np.asarray(design.Q), r_scale * np.asarray(design.R))
    return K


class _PlanFollower:
    """Shared receding-horizon bookkeeping: relinearisation, fallback on solver failure."""

    def __init__(self, qp: NominalMPC, K: np.ndarray, u_min: np.ndarray, u_max: np.ndarray,
                 x_ref: np.ndarray, relinearize: Callable[[np.ndarray, np.ndarray], tuple] | None,
                 relinearize_every: int, relinearize_input: str = "zero") -> None:
        self.qp, self.K = qp, np.asarray(K, float)
        self.u_min, self.u_max, self.x_ref = np.asarray(u_min), np.asarray(u_max), np.asarray(x_ref)
        self.relinearize, self.every = relinearize, int(relinearize_every)
        if relinearize_input not in ("zero", "last"):
            raise ValueError(f"relinearize_input: {relinearize_input!r} is not 'zero' or 'last'")
        self.relinearize_input = relinearize_input
        if self.every < 0:
            raise ValueError("relinearize_every must be >= 0 (0: fixed prediction model)")
        if self.every and relinearize is None:
            raise ValueError("relinearize_every > 0 needs a relinearisation function")
        self.reset()

    def reset(self) -> None:
        """Back to the state before the first step: no plan, v_{−1} = 0, the solver restarted."""
        self.k = 0
        self.qp.restart()
        self.plan: MPCResult | None = None
        self.plan_age = 0
        self.u_last = np.zeros(self.K.shape[0])
        self.qp.set_previous_input(np.zeros(self.K.shape[0]))  # v_{−1} = 0

    def _rate_step(self, u_nom: np.ndarray) -> None:
        """With a rate limit: the next QP's u_prev is this step's nominal input v_k, projected
        onto the QP's input box (after a fallback v_k may lie outside it, and an input box that
        excludes [u_prev − r, u_prev + r] entirely would make every later QP infeasible; the
        increment against the true v_k is then not enforced, and the closed loop counts it)."""
        if self.qp.has_rate_limit:
            d = self.qp.data
            self.qp.set_previous_input(np.clip(u_nom, np.min(np.atleast_2d(d.u_min), axis=0),
                                               np.max(np.atleast_2d(d.u_max), axis=0)))

    def _maybe_relinearize(self, x: np.ndarray) -> None:
        # About (x, 0) by default: with ū = u_last ≠ 0 the model gains the bilinear term
        # ∂(R(Θ)F̄)/∂Θ, and the QP then tilts the craft to "buy" thrust far outside the
        # model's validity (attitude swings of ~1 rad on the paper's manoeuvre; see cases).
        if self.every and self.k % self.every == 0:
            u_bar = self.u_last if self.relinearize_input == "last" else np.zeros_like(self.u_last)
            A, B, c = self.relinearize(x, u_bar)
            self.qp.set_model(A, B, c)

    def _solve(self, x_from: np.ndarray) -> tuple[MPCResult, str]:
        res = self.qp.solve(x_from)
        if res.ok:
            self.plan, self.plan_age = res, 0
            return res, "none"
        self.plan_age += 1
        if self.plan is not None and self.plan_age < self.plan.u_pred.shape[0]:
            return res, "shifted-plan"
        return res, "ancillary-clipped"

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return np.clip(u, self.u_min, self.u_max)


class NominalController(_PlanFollower):
    """Nominal MPC: u_k = first input of the QP solved from the (measured/predicted) state."""

    def command(self, x: np.ndarray) -> ControlStep:
        x = np.asarray(x, float)
        self._maybe_relinearize(x)
        res, fb = self._solve(x)
        if fb == "none":
            u = res.u
        elif fb == "shifted-plan":
            u = self._clip(self.plan.u_pred[self.plan_age])
        else:
            u = self._clip(-self.K @ (x - self.x_ref))
        self.k += 1
        self.u_last = u
        self._rate_step(u)
        return ControlStep(u=u, u_nom=u, x_nom=x, status=res.status, solve_time=res.solve_time,
                           objective=res.objective, fallback=fb, info=res.info)


class TubeController(_PlanFollower):
    """Tube-MPC: u = u_nom − K(x − x_nom) on a QP with tightened bounds (rigid or MSR)."""

    def __init__(self, *args: Any, variant: str = "rigid", **kw: Any) -> None:
        if variant not in ("rigid", "msr"):
            raise ValueError(f"TubeController: variant {variant!r} is not 'rigid' or 'msr'")
        self.variant = variant
        super().__init__(*args, **kw)

    def reset(self, x0: np.ndarray | None = None) -> None:
        super().reset()
        self.x_nom = None if x0 is None else np.asarray(x0, float)

    def command(self, x: np.ndarray) -> ControlStep:
        x = np.asarray(x, float)
        if self.x_nom is None:  # rigid tube starts on the measured state (e_0 = 0)
            self.x_nom = x.copy()
        self._maybe_relinearize(x)
        res, fb = self._solve(x if self.variant == "msr" else self.x_nom)
        if fb == "none":
            u_nom, x_nom, x_next = res.u, res.x_pred[0], res.x_pred[1]
        elif fb == "shifted-plan":
            j = self.plan_age
            u_nom, x_nom, x_next = self.plan.u_pred[j], self.plan.x_pred[j], self.plan.x_pred[j + 1]
        else:
            u_nom, x_nom = -self.K @ (x - self.x_ref), x
            x_next = None
        u = u_nom - self.K @ (x - x_nom)
        if fb != "none":
            u = self._clip(u)
        self.x_nom = x_next  # None after the last resort: the tube restarts on the next state
        self.k += 1
        self.u_last = u
        self._rate_step(np.asarray(u_nom))
        return ControlStep(u=u, u_nom=np.asarray(u_nom), x_nom=np.asarray(x_nom),
                           status=res.status, solve_time=res.solve_time, objective=res.objective,
                           fallback=fb, info=res.info)


__all__ = ["ancillary_gain", "ControlStep", "CvxpyQP", "CVXPY_SOLVERS", "EllipsoidalTerminalSet",
           "lqr_level_set", "lqr_terminal_set", "NominalController", "NominalMPC", "rate_vector",
           "SOLVERS", "TubeController"]
