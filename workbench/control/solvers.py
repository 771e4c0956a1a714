"""The direct-solver backends of the MPC QP: a general QP solver called through its own API.

Each is a ``control.qp.QPBackend`` on one ``MPCProblemData`` (the QP of eqs. (5)–(7)), set up on
its first solve and warm-started on later ones, so that it can stand under ``NominalMPC``
(``NominalMPC(data, backend=DirectDAQP(data))``) and be timed against the cvxpy and fast
backends (``workbench bench``). The sparse form keeps the states as variables (OSQP, Clarabel);
the condensed form of ``fastmpc`` eliminates them (DAQP, ProxQP, PIQP). A solve returns the
solver's point when its status says optimal (``MPCResult.status`` 'optimal', the solver's own
word in ``info['solver_status']``) and otherwise that word as the status, never a point.
Bounds are per signal or per stage (N rows: x_1…x_N and u_0…u_{N−1}); no rate rows (use
'fast' or a cvxpy solver). Optional solvers (proxsuite, piqp) raise ImportError at set-up.

``BenchPath`` / ``WorkbenchPath`` / ``DIRECT_PATHS``: the pair (u_0, ok) that the replay of
``workbench.bench.solve`` unpacks, over any backend; they go when bench reads ``MPCResult``.
"""

from __future__ import annotations

import time
import warnings
from contextlib import contextmanager
from dataclasses import replace
from typing import Any, Iterator

import clarabel
import daqp
import numpy as np
import osqp
import scipy.sparse as sp

from .fastmpc import _DAQP_OK, _DAQP_STATUS, condensed_matrices
from .mpc import CvxpyQP, NominalMPC
from .qp import MPCProblemData, MPCResult, QPBackend, failed_result

#: Bounds beyond this magnitude are "no bound" for the solvers below (none takes inf).
_BIG = 1e20


@contextmanager
def _quiet() -> Iterator[None]:
    """Solver and cvxpy warnings off (statuses are checked instead)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _stages(name: str, v: np.ndarray, N: int, n: int) -> np.ndarray:
    """A bound per signal (n,) or per stage (N, n), as (N, n)."""
    v = np.asarray(v, float)
    if v.shape == (n,):
        return np.broadcast_to(v, (N, n))
    if v.shape != (N, n):
        raise ValueError(f"direct QP backend: {name} must have shape ({n},) or ({N}, {n}), got {v.shape}")
    return v


class _DirectQP:
    """What every direct backend shares: bounds, model, the lazy set-up, the result.

    A subclass builds its formulation in ``_formulate`` (from ``data`` and the model offset c),
    its solver in ``_setup`` and returns (inputs U (N, n_u), states X (N+1, n_x), ok, the
    solver's status, iterations or None) from ``_solve``, X None for a condensed form.
    """

    name = "direct"

    def __init__(self, data: MPCProblemData) -> None:
        if data.rate_limit is not None:
            raise ValueError(f"{self.name}: the direct backends have no rate rows; use solver='fast' "
                             "or a cvxpy solver for a rate limit")
        self.data, self.N, self.nx, self.nu = data, int(data.N), data.nx, data.nu
        self._c = np.zeros(self.nx)
        self._b = {k: _stages(k, getattr(data, k), self.N, self.nx if k[0] == "x" else self.nu)
                   for k in ("x_min", "x_max", "u_min", "u_max")}
        self._solver: Any = None
        self._formulate()

    # ---------------------------------------------------------------- the QPBackend calls
    def set_bounds(self, *, x_min=None, x_max=None, u_min=None, u_max=None) -> None:
        """Replace any of the bounds; they reach the solver on the next solve (no new set-up)."""
        new = dict(self._b)
        for k, v in (("x_min", x_min), ("x_max", x_max), ("u_min", u_min), ("u_max", u_max)):
            if v is not None:
                new[k] = _stages(k, v, self.N, self.nx if k[0] == "x" else self.nu)
        for lo, hi in (("x_min", "x_max"), ("u_min", "u_max")):
            bad = np.argwhere(new[lo] > new[hi])
            if bad.size:
                i, j = bad[0]
                raise ValueError(f"{self.name}: {lo}[stage {i}, entry {j}] exceeds {hi}: the "
                                 "bound set is empty")
        self._b = new
        self._bounds_changed()

    def set_model(self, A: np.ndarray, B: np.ndarray, c: np.ndarray | None = None) -> None:
        """Predict with x⁺ = A x + B u + c: the formulation is rebuilt, the solver set up again."""
        A, B = np.asarray(A, float), np.asarray(B, float)
        if A.shape != (self.nx, self.nx) or B.shape != (self.nx, self.nu):
            raise ValueError(f"{self.name}.set_model: A, B must have shapes {(self.nx, self.nx)}, "
                             f"{(self.nx, self.nu)}; got {A.shape}, {B.shape}")
        c = np.zeros(self.nx) if c is None else np.asarray(c, float).reshape(self.nx)
        self.data, self._c, self._solver = replace(self.data, A=A, B=B), c, None
        self._formulate()

    def set_previous_input(self, u_prev: np.ndarray) -> None:
        """No rate rows here (refused at construction): nothing to set."""

    @property
    def previous_input(self) -> None:
        return None

    def restart(self) -> None:
        """Forget the warm start: the next solve sets the solver up again."""
        self._solver = None

    def solve(self, x_init: np.ndarray) -> MPCResult:
        t0 = time.perf_counter()
        x_init = np.asarray(x_init, float).reshape(self.nx)
        if self._solver is None:
            self._solver = self._setup(x_init)
        U, X, ok, raw, iters = self._solve(x_init)
        info: dict[str, Any] = {"solver_status": raw}
        if iters is not None:
            info["iterations"] = int(iters)
        if not ok:
            return failed_result(self.N, self.nx, self.nu, f"{self.name}: {raw}", self.name,
                                 time.perf_counter() - t0, info)
        U = np.asarray(U, float).reshape(self.N, self.nu)
        if X is None:  # condensed: x_1…x_N = x_ref + Φ dx_0 + Γ U + C
            dx0 = x_init - self.data.x_ref
            X = np.vstack([x_init, (self._free(dx0) + self._G @ U.reshape(-1)).reshape(self.N, self.nx)
                           + self.data.x_ref])
        X = np.asarray(X, float).reshape(self.N + 1, self.nx)
        dX = X - self.data.x_ref
        d = self.data
        obj = float(np.sum((dX[:-1] @ d.Q) * dX[:-1]) + np.sum((U @ d.R) * U) + dX[-1] @ d.P @ dX[-1])
        return MPCResult(u=U[0].copy(), x_pred=X, u_pred=U, status="optimal", objective=obj,
                         solve_time=time.perf_counter() - t0, solver=self.name, info=info)

    # ---------------------------------------------------------------- subclass hooks
    def _formulate(self) -> None:
        raise NotImplementedError

    def _bounds_changed(self) -> None:
        """Bound vectors in the solver's layout (each solve passes them on)."""
        raise NotImplementedError

    def _setup(self, x_init: np.ndarray) -> Any:
        raise NotImplementedError

    def _solve(self, x_init: np.ndarray) -> tuple[Any, Any, bool, str, int | None]:
        raise NotImplementedError


class _Sparse(_DirectQP):
    """The QP in its sparse form z = [x_0 … x_N, u_0 … u_{N−1}] (½zᵀPz + qᵀz, l ≤ Az ≤ u).

    Rows: −x_0 = −x_init, A x_i + B u_i − x_{i+1} = −c, then the bounds on x_1…x_N and u.
    """

    def _formulate(self) -> None:
        d, N, nx, nu = self.data, self.N, self.nx, self.nu
        self.nX = (N + 1) * nx
        self.P = sp.block_diag([sp.kron(sp.eye(N), 2 * d.Q), 2 * d.P, sp.kron(sp.eye(N), 2 * d.R)],
                               format="csc")
        self.q = np.concatenate([np.tile(-2 * d.Q @ d.x_ref, N), -2 * d.P @ d.x_ref, np.zeros(N * nu)])
        Ax = sp.kron(sp.eye(N + 1), -sp.eye(nx)) + sp.kron(sp.eye(N + 1, k=-1), d.A)
        Bu = sp.kron(sp.vstack([sp.csc_matrix((1, N)), sp.eye(N)]), d.B)
        self.Aeq = sp.hstack([Ax, Bu]).tocsc()
        self.Aineq = sp.hstack([sp.csc_matrix((N * nx + N * nu, nx)),
                                sp.eye(N * nx + N * nu)]).tocsc()
        self._bounds_changed()

    def _bounds_changed(self) -> None:
        b = self._b
        self.lo = np.clip(np.concatenate([b["x_min"].reshape(-1), b["u_min"].reshape(-1)]), -_BIG, _BIG)
        self.hi = np.clip(np.concatenate([b["x_max"].reshape(-1), b["u_max"].reshape(-1)]), -_BIG, _BIG)

    def _beq(self, x_init: np.ndarray) -> np.ndarray:
        return np.concatenate([-x_init, np.tile(-self._c, self.N)])

    def _split(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z = np.asarray(z, float)
        return z[self.nX:], z[: self.nX]


class DirectOSQP(_Sparse):
    """OSQP on the sparse QP, set up once; each solve updates l, u and warm-starts."""

    name = "osqp-direct"

    def _lu(self, x_init):
        b = self._beq(x_init)
        return np.concatenate([b, self.lo]), np.concatenate([b, self.hi])

    def _setup(self, x_init):
        m = osqp.OSQP()
        m.setup(self.P, self.q, sp.vstack([self.Aeq, self.Aineq]).tocsc(), *self._lu(x_init),
                verbose=False, eps_abs=1e-9, eps_rel=1e-9, polishing=True, warm_starting=True,
                max_iter=200000)
        return m

    def _solve(self, x_init):
        lo, hi = self._lu(x_init)
        self._solver.update(l=lo, u=hi)
        r = self._solver.solve(raise_error=False)
        raw = str(getattr(r.info, "status", ""))
        ok = "solved" in raw.lower() and "inaccurate" not in raw.lower()
        U, X = self._split(r.x) if ok else (None, None)
        return U, X, ok, raw, getattr(r.info, "iter", None)


class DirectClarabel(_Sparse):
    """Clarabel on the sparse QP (zero cone + two nonnegative cones); each solve updates b."""

    name = "clarabel-direct"

    def _b_vec(self, x_init):
        return np.concatenate([self._beq(x_init), self.hi, -self.lo])

    def _setup(self, x_init):
        I = self.Aineq
        A = sp.vstack([self.Aeq, I, -I]).tocsc()
        cones = [clarabel.ZeroConeT(self.nX), clarabel.NonnegativeConeT(2 * I.shape[0])]
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        return clarabel.DefaultSolver(sp.triu(self.P).tocsc(), self.q, A, self._b_vec(x_init),
                                      cones, settings)

    def _solve(self, x_init):
        self._solver.update(b=self._b_vec(x_init))
        sol = self._solver.solve()
        raw = str(sol.status)
        ok = raw == "Solved"
        U, X = self._split(sol.x) if ok else (None, None)
        return U, X, ok, raw, getattr(sol, "iterations", None)


class _Condensed(_DirectQP):
    """The condensed QP of ``fastmpc``: min ½UᵀHU + f(x)ᵀU over the inputs, the state rows ΓU."""

    def _formulate(self) -> None:
        d = self.data
        c = d.A @ d.x_ref - d.x_ref + self._c
        self._Phi, self._G, self._C = condensed_matrices(d.A, d.B, d.N, c)
        W = [d.Q] * (d.N - 1) + [d.P]
        QG = np.vstack([W[i] @ self._G[i * d.nx:(i + 1) * d.nx] for i in range(d.N)])
        H = 2 * (self._G.T @ QG + np.kron(np.eye(d.N), d.R))
        self.H = 0.5 * (H + H.T)
        self.F = 2 * QG.T
        self._bounds_changed()

    def _bounds_changed(self) -> None:
        b, x_ref = self._b, self.data.x_ref
        self.ulo, self.uhi = b["u_min"].reshape(-1), b["u_max"].reshape(-1)
        self.xlo, self.xhi = (b["x_min"] - x_ref).reshape(-1), (b["x_max"] - x_ref).reshape(-1)

    def _free(self, dx0: np.ndarray) -> np.ndarray:
        """Predicted deviations dx_1…dx_N with U = 0."""
        return self._Phi @ dx0 + self._C

    def at(self, x_init):
        """(f, lower, upper) of the state rows ΓU at x_init."""
        free = self._free(np.asarray(x_init) - self.data.x_ref)
        return self.F @ free, self.xlo - free, self.xhi - free


class DirectDAQP(_Condensed):
    """DAQP on the condensed QP, set up once, warm-started; no unconstrained short cut."""

    name = "daqp-direct"

    def _bu_bl(self, lo, hi):
        return (np.minimum(np.concatenate([self.uhi, hi]), 1e30),
                np.maximum(np.concatenate([self.ulo, lo]), -1e30))

    def _setup(self, x_init):
        m = daqp.Model()
        f, lo, hi = self.at(x_init)
        # H and Γ are this backend's own arrays, alive as long as the workspace that keeps them
        flag, _ = m.setup(self.H, f, self._G, *self._bu_bl(lo, hi),
                          np.zeros(self.N * (self.nu + self.nx), np.int32))
        if flag < 0:
            raise RuntimeError(f"daqp-direct: DAQP set-up failed (flag {flag})")
        return m

    def _solve(self, x_init):
        f, lo, hi = self.at(x_init)
        bu, bl = self._bu_bl(lo, hi)
        self._solver.update(f=f, bupper=bu, blower=bl)
        U, _, flag, info = self._solver.solve()
        ok = flag in _DAQP_OK
        raw = "optimal" if ok else _DAQP_STATUS.get(flag, f"exit flag {flag}")
        return (U if ok else None), None, ok, raw, info.get("iterations")


class DirectProxQP(_Condensed):
    """proxsuite's dense ProxQP on the condensed QP (box inputs), warm-started."""

    name = "proxsuite-direct"

    def _setup(self, x_init):
        import proxsuite  # optional dependency (extra 'bench')

        self.px = proxsuite
        n, m = self.N * self.nu, self.N * self.nx
        qp = proxsuite.proxqp.dense.QP(n, 0, m, True)
        qp.settings.eps_abs = 1e-9
        qp.settings.eps_rel = 0.0
        qp.settings.verbose = False
        f, lo, hi = self.at(x_init)
        qp.init(H=self.H, g=f, C=self._G, l=lo, u=hi, l_box=self.ulo, u_box=self.uhi)
        qp.solve()  # warm starting before a first result crashes proxsuite 0.8
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        return qp

    def _solve(self, x_init):
        f, lo, hi = self.at(x_init)
        qp = self._solver
        qp.update(g=f, l=lo, u=hi, l_box=self.ulo, u_box=self.uhi)
        qp.solve()
        status = qp.results.info.status
        ok = status == self.px.proxqp.PROXQP_SOLVED
        return (np.array(qp.results.x) if ok else None), None, ok, str(status), qp.results.info.iter


class DirectPIQP(_Condensed):
    """PIQP's dense solver on the condensed QP (box inputs)."""

    name = "piqp-direct"

    def _setup(self, x_init):
        import piqp  # optional dependency (extra 'bench')

        self.piqp = piqp
        f, lo, hi = self.at(x_init)
        s = piqp.DenseSolver()
        s.settings.verbose = False
        s.settings.eps_abs = 1e-9
        s.settings.eps_rel = 1e-10
        s.setup(P=np.asfortranarray(self.H), c=f, G=np.asfortranarray(self._G), h_l=lo, h_u=hi,
                x_l=self.ulo, x_u=self.uhi)
        return s

    def _solve(self, x_init):
        f, lo, hi = self.at(x_init)
        s = self._solver
        s.update(c=f, h_l=lo, h_u=hi, x_l=self.ulo, x_u=self.uhi)
        status = s.solve()
        ok = status == self.piqp.PIQP_SOLVED
        return (np.array(s.result.x) if ok else None), None, ok, str(status), s.result.info.iter


#: The direct backends, in the order ``workbench bench`` lists them.
DIRECT_BACKENDS: tuple[type, ...] = (DirectOSQP, DirectClarabel, DirectDAQP, DirectProxQP, DirectPIQP)


# -------------------------------------------------------------------- workbench bench's view
class BenchPath:
    """A ``QPBackend`` seen as ``workbench.bench.solve`` replays it: ``solve`` → (u_0, ok).

    cvxpy's warnings ("solution may be inaccurate") are silenced around its solves (the status
    is checked); the other backends are called as a caller calls them (no filter to pay for).
    """

    def __init__(self, backend: QPBackend, name: str | None = None) -> None:
        self.backend, self.name = backend, name or backend.name
        inner = backend.backend if isinstance(backend, NominalMPC) else backend
        self._quiet = isinstance(inner, CvxpyQP)

    def set_bounds(self, **b: np.ndarray) -> None:
        self.backend.set_bounds(**b)

    def solve(self, x_init: np.ndarray) -> tuple[np.ndarray, bool]:
        if self._quiet:
            with _quiet():
                r = self.backend.solve(x_init)
        else:
            r = self.backend.solve(x_init)
        return np.asarray(r.u), r.ok


class WorkbenchPath(BenchPath):
    """``BenchPath`` over ``NominalMPC(d, solver, options)`` ('CLARABEL', 'OSQP', 'SCS', 'fast')."""

    def __init__(self, d: MPCProblemData, solver: str, options: dict | None = None,
                 name: str | None = None) -> None:
        super().__init__(NominalMPC(d, solver=solver, solver_options=options),
                         name or ("fast" if solver == "fast" else f"cvxpy+{solver}"))


def _bench_path(backend: type) -> type:
    """A ``BenchPath`` class built from the data, as bench's factories are called."""
    return type(f"{backend.__name__}Path", (BenchPath,), {
        "name": backend.name, "__doc__": f"``BenchPath`` over ``{backend.__name__}``.",
        "__init__": lambda self, d: BenchPath.__init__(self, backend(d))})


#: ``workbench.bench.solve``'s factories of the direct backends (class attribute ``name``).
DIRECT_PATHS: tuple[type, ...] = tuple(_bench_path(b) for b in DIRECT_BACKENDS)

__all__ = ["BenchPath", "DIRECT_BACKENDS", "DIRECT_PATHS", "DirectClarabel", "DirectDAQP",
           "DirectOSQP", "DirectPIQP", "DirectProxQP", "WorkbenchPath"]
