"""Interchangeable QP solvers for the MPC problem (``QPSolver`` protocol) and their agreement.

Every solver here takes an ``MPCProblemData`` at construction, accepts new bounds with
``set_bounds(x_min=…, x_max=…, u_min=…, u_max=…)`` and returns ``(u_0, ok)`` from
``solve(x_init)``: the first input of the same QP (eqs. (5)–(7)), so they can be compared step by
step and timed against each other (``workbench bench``). The sparse form keeps the states as
variables (OSQP, Clarabel, PIQP); the condensed form eliminates them (DAQP, ProxQP);
``WorkbenchPath`` wraps ``workbench.control.mpc.NominalMPC`` (cvxpy + a named solver, or the fast path).
Optional solvers (proxsuite, piqp) raise ImportError at construction when absent.
"""

from __future__ import annotations

import warnings
from contextlib import contextmanager
from typing import Iterator, Protocol

import clarabel
import daqp
import numpy as np
import osqp
import scipy.sparse as sp

from .fastmpc import condensed_matrices
from .mpc import NominalMPC
from .qp import MPCProblemData


class QPSolver(Protocol):
    """One MPC QP, built once, re-solved from each x_init: ``solve`` returns (u_0, ok)."""

    name: str

    def set_bounds(self, **bounds: np.ndarray) -> None: ...

    def solve(self, x_init: np.ndarray) -> tuple[np.ndarray, bool]: ...


@contextmanager
def _quiet() -> Iterator[None]:
    """Solver and cvxpy warnings off (statuses are checked instead)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


class _SparseQP:
    """The QP in its sparse form z = [x_0 … x_N, u_0 … u_{N−1}] (½zᵀPz + qᵀz, l ≤ Az ≤ u).

    Rows: x_0 = x_init, x_{i+1} − A x_i − B u_i = 0, then the bounds on x_1…x_N and u.
    """

    def __init__(self, d: MPCProblemData) -> None:
        N, nx, nu = d.N, d.nx, d.nu
        self.N, self.nx, self.nu = N, nx, nu
        self.nX = (N + 1) * nx
        self.P = sp.block_diag([sp.kron(sp.eye(N), 2 * d.Q), 2 * d.P, sp.kron(sp.eye(N), 2 * d.R)],
                               format="csc")
        self.q = np.concatenate([np.tile(-2 * d.Q @ d.x_ref, N), -2 * d.P @ d.x_ref, np.zeros(N * nu)])
        Ax = sp.kron(sp.eye(N + 1), -sp.eye(nx)) + sp.kron(sp.eye(N + 1, k=-1), d.A)
        Bu = sp.kron(sp.vstack([sp.csc_matrix((1, N)), sp.eye(N)]), d.B)
        self.Aeq = sp.hstack([Ax, Bu]).tocsc()  # rows: −x_0 = −x_init, A x_i + B u_i − x_{i+1} = 0
        self.Aineq = sp.hstack([sp.csc_matrix((N * nx + N * nu, nx)),
                                sp.eye(N * nx + N * nu)]).tocsc()
        self.set_bounds(d.x_min, d.x_max, d.u_min, d.u_max)

    def set_bounds(self, x_min, x_max, u_min, u_max) -> None:
        big = 1e20
        self.lo = np.clip(np.concatenate([np.tile(x_min, self.N), np.tile(u_min, self.N)]), -big, big)
        self.hi = np.clip(np.concatenate([np.tile(x_max, self.N), np.tile(u_max, self.N)]), -big, big)

    def beq(self, x_init: np.ndarray) -> np.ndarray:
        b = np.zeros(self.nX)
        b[: self.nx] = -x_init
        return b

    def first_input(self, z: np.ndarray) -> np.ndarray:
        return np.asarray(z[self.nX: self.nX + self.nu])


class DirectOSQP:
    """OSQP on the sparse QP, set up once; each solve updates l, u and warm-starts."""

    name = "osqp-direct"

    def __init__(self, d: MPCProblemData) -> None:
        self.qp = _SparseQP(d)
        self.A = sp.vstack([self.qp.Aeq, self.qp.Aineq]).tocsc()
        self.m = osqp.OSQP()
        self.m.setup(self.qp.P, self.qp.q, self.A, *self._lu(np.zeros(d.nx)), verbose=False,
                     eps_abs=1e-9, eps_rel=1e-9, polishing=True, warm_starting=True, max_iter=200000)

    def _lu(self, x_init):
        b = self.qp.beq(x_init)
        return np.concatenate([b, self.qp.lo]), np.concatenate([b, self.qp.hi])

    def set_bounds(self, **b) -> None:
        self.qp.set_bounds(b["x_min"], b["x_max"], b["u_min"], b["u_max"])

    def solve(self, x_init):
        lo, hi = self._lu(x_init)
        self.m.update(l=lo, u=hi)
        r = self.m.solve(raise_error=False)
        status = str(getattr(r.info, "status", "")).lower()
        return self.qp.first_input(r.x), ("solved" in status and "inaccurate" not in status)


class DirectClarabel:
    """Clarabel on the sparse QP (zero cone + two nonnegative cones); each solve updates b."""

    name = "clarabel-direct"

    def __init__(self, d: MPCProblemData) -> None:
        self.clarabel = clarabel
        self.qp = _SparseQP(d)
        I = self.qp.Aineq
        self.A = sp.vstack([self.qp.Aeq, I, -I]).tocsc()
        self.cones = [clarabel.ZeroConeT(self.qp.nX), clarabel.NonnegativeConeT(2 * I.shape[0])]
        self.settings = clarabel.DefaultSettings()
        self.settings.verbose = False
        self.solver = clarabel.DefaultSolver(sp.triu(self.qp.P).tocsc(), self.qp.q, self.A,
                                             self._b(np.zeros(d.nx)), self.cones, self.settings)

    def _b(self, x_init):
        return np.concatenate([self.qp.beq(x_init), self.qp.hi, -self.qp.lo])

    def set_bounds(self, **b) -> None:
        self.qp.set_bounds(b["x_min"], b["x_max"], b["u_min"], b["u_max"])

    def solve(self, x_init):
        self.solver.update(b=self._b(x_init))
        sol = self.solver.solve()
        return self.qp.first_input(np.asarray(sol.x)), str(sol.status) == "Solved"


class _Condensed:
    """The condensed QP of ``fastmpc`` (H, f(x), Γ, bounds) shared by the dense solvers."""

    def __init__(self, d: MPCProblemData) -> None:
        self.d = d
        c = d.A @ d.x_ref - d.x_ref
        self.Phi, self.G, self.C = condensed_matrices(d.A, d.B, d.N, c)
        W = [d.Q] * (d.N - 1) + [d.P]
        QG = np.vstack([W[i] @ self.G[i * d.nx:(i + 1) * d.nx] for i in range(d.N)])
        self.H = 2 * (self.G.T @ QG + np.kron(np.eye(d.N), d.R))
        self.H = 0.5 * (self.H + self.H.T)
        self.F = 2 * QG.T
        self.set_bounds(d.x_min, d.x_max, d.u_min, d.u_max)

    def set_bounds(self, x_min, x_max, u_min, u_max) -> None:
        d = self.d
        self.ulo, self.uhi = np.tile(u_min, d.N), np.tile(u_max, d.N)
        self.xlo = np.tile(np.asarray(x_min) - d.x_ref, d.N)
        self.xhi = np.tile(np.asarray(x_max) - d.x_ref, d.N)

    def at(self, x_init):
        free = self.Phi @ (np.asarray(x_init) - self.d.x_ref) + self.C
        return self.F @ free, self.xlo - free, self.xhi - free


class DirectDAQP:
    """DAQP on the condensed QP, set up once, warm-started; no unconstrained short cut."""

    name = "daqp-direct"

    def __init__(self, d: MPCProblemData) -> None:
        self.c = _Condensed(d)
        self.m = daqp.Model()
        f, lo, hi = self.c.at(np.zeros(d.nx))
        self.m.setup(self.c.H, f, self.c.G, *self._b(lo, hi), np.zeros(d.N * (d.nu + d.nx), np.int32))

    def _b(self, lo, hi):
        return (np.minimum(np.concatenate([self.c.uhi, hi]), 1e30),
                np.maximum(np.concatenate([self.c.ulo, lo]), -1e30))

    def set_bounds(self, **b) -> None:
        self.c.set_bounds(b["x_min"], b["x_max"], b["u_min"], b["u_max"])

    def solve(self, x_init):
        f, lo, hi = self.c.at(x_init)
        bu, bl = self._b(lo, hi)
        self.m.update(f=f, bupper=bu, blower=bl)
        U, _, flag, _ = self.m.solve()
        return np.asarray(U[: self.c.d.nu]), flag in (1, 2)


class DirectProxQP:
    """proxsuite's dense ProxQP on the condensed QP (box inputs), warm-started."""

    name = "proxsuite-direct"

    def __init__(self, d: MPCProblemData) -> None:
        import proxsuite  # optional dependency (extra 'bench')

        self.px = proxsuite
        self.c = _Condensed(d)
        n, m = d.N * d.nu, d.N * d.nx
        self.qp = proxsuite.proxqp.dense.QP(n, 0, m, True)
        self.qp.settings.eps_abs = 1e-9
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.verbose = False
        f, lo, hi = self.c.at(np.zeros(d.nx))
        self.qp.init(H=self.c.H, g=f, C=self.c.G, l=lo, u=hi, l_box=self.c.ulo, u_box=self.c.uhi)
        self.qp.solve()  # warm starting before a first result crashes proxsuite 0.8
        self.qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT

    def set_bounds(self, **b) -> None:
        self.c.set_bounds(b["x_min"], b["x_max"], b["u_min"], b["u_max"])

    def solve(self, x_init):
        f, lo, hi = self.c.at(x_init)
        self.qp.update(g=f, l=lo, u=hi, l_box=self.c.ulo, u_box=self.c.uhi)
        self.qp.solve()
        ok = self.qp.results.info.status == self.px.proxqp.PROXQP_SOLVED
        return np.array(self.qp.results.x[: self.c.d.nu]), ok


class DirectPIQP:
    """PIQP's dense solver on the condensed QP (box inputs)."""

    name = "piqp-direct"

    def __init__(self, d: MPCProblemData) -> None:
        import piqp  # optional dependency (extra 'bench')

        self.piqp = piqp
        self.c = _Condensed(d)
        f, lo, hi = self.c.at(np.zeros(d.nx))
        self.s = piqp.DenseSolver()
        self.s.settings.verbose = False
        self.s.settings.eps_abs = 1e-9
        self.s.settings.eps_rel = 1e-10
        self.s.setup(P=np.asfortranarray(self.c.H), c=f, G=np.asfortranarray(self.c.G), h_l=lo, h_u=hi,
                     x_l=self.c.ulo, x_u=self.c.uhi)

    def set_bounds(self, **b) -> None:
        self.c.set_bounds(b["x_min"], b["x_max"], b["u_min"], b["u_max"])

    def solve(self, x_init):
        f, lo, hi = self.c.at(x_init)
        self.s.update(c=f, h_l=lo, h_u=hi, x_l=self.c.ulo, x_u=self.c.uhi)
        status = self.s.solve()
        return np.array(self.s.result.x[: self.c.d.nu]), status == self.piqp.PIQP_SOLVED


class WorkbenchPath:
    """A solver path of ``workbench.control.mpc.NominalMPC`` ('CLARABEL', 'OSQP', 'SCS', 'fast')."""

    def __init__(self, d: MPCProblemData, solver: str, options: dict | None = None,
                 name: str | None = None) -> None:

        self.name = name or ("fast" if solver == "fast" else f"cvxpy+{solver}")
        self.qp = NominalMPC(d, solver=solver, solver_options=options)

    def set_bounds(self, **b) -> None:
        self.qp.set_bounds(**b)

    def solve(self, x_init):
        if self.qp._fast is not None:  # the fast path never warns: called as a caller calls it
            r = self.qp.solve(x_init)
        else:  # cvxpy's "solution may be inaccurate" warnings off (13 us per call; status checked)
            with _quiet():
                r = self.qp.solve(x_init)
        return np.asarray(r.u), r.ok


DIRECT_PATHS: tuple[type, ...] = (DirectOSQP, DirectClarabel, DirectDAQP, DirectProxQP, DirectPIQP)

__all__ = ["DIRECT_PATHS", "DirectClarabel", "DirectDAQP", "DirectOSQP", "DirectPIQP", "DirectProxQP",
           "QPSolver", "WorkbenchPath"]
