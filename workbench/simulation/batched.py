"""R rigid-tube MPC runs of one design as one batched ``engine.Run``: x_k of shape (R, n).

The runs share the tube (``TubeDesign``: A, B, K, W, E and its verdict) and the nominal QP (a
backend with ``solve_many``, e.g. ``FastMPC`` on X ⊖ E, U ⊖ (−K)E); each run has its own initial
state x_0, delay schedule d_k and additive disturbance stream. Per step k, for all runs at once:

    z_k            the nominal state: x_0 at k = 0, else the QP's own successor x_nom,1 of k − 1
    v_k, x_nom,k   the nominal QP solved from z_k (``solve_many``, each run warm-started from
                   its own previous solve); on a failed solve the controller's fallback, as
                   ``control.mpc.TubeController``: the last plan shifted, else −K(x_k − x_ref)
    c_k            = v_k − K(x_k − x_nom,k), clipped to U on a fallback step
    u_k            = c_{a_k}, a_k = max(a_{k−1}, k − d_k) (actuator channel, ``BatchedActuatorChannel``;
                   the zero input while a_k < 0)
    x_{k+1}        = Φ(x_k, u_k) + w_k       (Φ: the engine's one batched plant call)

The premises of the tube's certificate are evaluated afterwards on the recorded (R, T) arrays, one
vectorised test each (``TubeBatchResult``): the QP solved; E proved; the tube law
‖c_k − (v_k − K(x_k − x_nom,k))‖_∞ ≤ law_tol·(1 + ‖c_k‖_∞); the realised w_k = x_{k+1} − A x_k −
B c_k in W (W's own ``contains``, W inflated by 1 + w_tol, one call on all R·T points); and the
conclusion e_k = x_k − x_nom,k ∈ E on solved steps, certified = all five. Membership of E is
``E.contains`` on all points (for a zonotope: ``gauge_bounds`` first, an LP only for the
undecided) unless the caller passes an exact faster test ``membership``; ``contain`` (a mask
of runs) restricts it to a subsample, the other runs' ``contained`` and ``certified`` are NaN.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..delay.channel import BatchedActuatorChannel
from .engine import run_lockstep
from .monitors import W_TOL, hull_ratio

#: Relative tolerance of the tube-law check (the per-run loop's ``LAW_TOL``).
LAW_TOL = 1e-9
#: Fallback codes of ``TubeBatchResult.fallback`` (``ControlStep.fallback``).
FALLBACKS = ("none", "shifted-plan", "ancillary-clipped")


@dataclass(frozen=True)
class TubeBatchResult:
    """R runs of T steps (module docstring): trajectories (R, T+1, n) / (R, T, ·) and the
    premises of the tube's certificate per run and step (float 1/0, NaN where not evaluated)."""

    x: np.ndarray
    """States x_0 … x_T, (R, T+1, n)."""
    x_nom: np.ndarray
    """Nominal states the law refers to, x_nom,k (R, T, n)."""
    v: np.ndarray
    """Nominal inputs v_k (R, T, m)."""
    c: np.ndarray
    """Commands c_k issued to the channel (R, T, m)."""
    u: np.ndarray
    """Inputs applied u_k = c_{a_k} (R, T, m)."""
    applied_index: np.ndarray
    delays: np.ndarray
    w: np.ndarray | None
    """Additive disturbances w_k (R, T, n), or None."""
    status: np.ndarray
    """QP status per run and step (R, T), object array of str."""
    fallback: np.ndarray
    """Index into ``FALLBACKS`` per run and step (R, T)."""
    qp_solved: np.ndarray
    E_proved: np.ndarray
    tube_law_gap: np.ndarray
    tube_law_ok: np.ndarray
    w_real: np.ndarray
    """The realised disturbance of the error model, x_{k+1} − A x_k − B c_k (R, T, n)."""
    w_in_W: np.ndarray
    w_hull_ratio: np.ndarray
    contained: np.ndarray
    certified: np.ndarray
    finite: np.ndarray
    """Runs whose state stayed finite (a run that left them is NaN from there on)."""
    paths: dict
    """How many solves took each ``BatchSolve.path`` (unconstrained, active-set-…, qp…)."""

    @property
    def runs(self) -> int:
        return int(self.x.shape[0])

    @property
    def steps(self) -> int:
        return int(self.x.shape[1] - 1)


class TubeBatch:
    """The ``engine.Run`` of R rigid-tube runs (module docstring); ``result()`` once stepped.

    ``tube``: a ``TubeDesign`` (A, B, K, U, W, E, verdict); ``qp``: the nominal QP on the tube's
    tightened bounds with ``solve_many``, ``N`` and ``data.x_ref`` (a ``FastMPC``); x0 (R, n),
    delays (R, T) in samples, w (R, T, n) or None; ``membership``: an exact test of rows in E.
    """

    def __init__(self, tube: Any, qp: Any, x0: np.ndarray, delays: np.ndarray,
                 w: np.ndarray | None = None, *, law_tol: float = LAW_TOL, w_tol: float = W_TOL,
                 membership: Callable[[np.ndarray], np.ndarray] | None = None,
                 contain: np.ndarray | None = None) -> None:
        x0 = np.array(x0, dtype=float)
        delays = np.asarray(delays, dtype=int)
        if x0.ndim != 2 or delays.ndim != 2 or delays.shape[0] != x0.shape[0]:
            raise ValueError(f"TubeBatch: x0 (R, n) and delays (R, T) expected, got {x0.shape} "
                             f"and {delays.shape}")
        if delays.size and delays.min() < 0:
            raise ValueError("TubeBatch: delays must be >= 0 (samples)")
        R, n = x0.shape
        T = delays.shape[1]
        if w is not None:
            w = np.asarray(w, dtype=float)
            if w.shape != (R, T, n):
                raise ValueError(f"TubeBatch: w must have shape {(R, T, n)}, got {w.shape}")
        self.tube, self.qp, self.w, self.delays = tube, qp, w, delays
        self.law_tol, self.w_tol, self.membership = float(law_tol), float(w_tol), membership
        self.contain = np.ones(R, bool) if contain is None else np.asarray(contain, bool).reshape(R)
        self.K = np.asarray(tube.K, float)
        m = self.K.shape[0]
        self.u_lo, self.u_hi = (np.asarray(b, float) for b in tube.U.interval_hull())
        self.x_ref = np.asarray(qp.data.x_ref, float)
        self.N = int(qp.N)
        self.steps, self.done = T, False
        self._x = x0
        self.rows = np.arange(R)
        self.z = x0.copy()  # the rigid tube starts on the measured state (e_0 = 0)
        self.z_known = np.ones(R, bool)
        self.warm = None
        self.plan_U: np.ndarray | None = None
        self.plan_X: np.ndarray | None = None
        self.has_plan = np.zeros(R, bool)
        self.plan_age = np.zeros(R, int)
        self.channel = BatchedActuatorChannel(R, m, T)
        self.X = np.full((R, T + 1, n), np.nan)
        self.X[:, 0] = x0
        self.XN, self.V, self.C, self.U = (np.full((R, T, d), np.nan) for d in (n, m, m, m))
        self.A_idx = np.full((R, T), -1)
        self.status = np.full((R, T), "", dtype=object)
        self.fb = np.zeros((R, T), np.int8)
        self.solved = np.zeros((R, T), bool)
        self.finite = np.ones(R, bool)
        self.paths: Counter = Counter()

    @property
    def x(self) -> np.ndarray:
        return self._x

    def command(self, k: int) -> np.ndarray:
        """Solve every run's nominal QP, apply the tube law, pass the actuator channel."""
        x = self._x
        Z = np.where(self.z_known[:, None], self.z, x)
        sol = self.qp.solve_many(Z, self.warm)
        self.warm = sol
        self.paths.update(sol.path.tolist())
        ok = sol.ok
        self.plan_age = np.where(ok, 0, self.plan_age + 1)
        if ok.all() or self.plan_U is None:  # the last good plan of every run: no copy
            self.plan_U, self.plan_X = sol.u_pred, sol.dx_pred
        else:  # the failed rows keep their last good plan
            old_U, old_X = self.plan_U, self.plan_X
            self.plan_U, self.plan_X = sol.u_pred.copy(), sol.dx_pred.copy()
            self.plan_U[~ok], self.plan_X[~ok] = old_U[~ok], old_X[~ok]
        self.has_plan |= ok
        v, x_nom, z_next = sol.u, sol.state(0), sol.state(1)
        if not ok.all():
            v = v.copy()
            shifted = ~ok & self.has_plan & (self.plan_age < self.N)
            r, j = np.flatnonzero(shifted), self.plan_age[shifted]
            v[r] = self.plan_U[r, j]
            x_nom[r] = self.plan_X[r, j] + self.x_ref
            z_next[r] = self.plan_X[r, j + 1] + self.x_ref
            anc = ~ok & ~shifted
            v[anc] = -(x[anc] - self.x_ref) @ self.K.T
            x_nom[anc] = x[anc]
            self.fb[shifted, k], self.fb[anc, k] = 1, 2
        c = v - (x - x_nom) @ self.K.T
        if not ok.all():
            c[~ok] = np.clip(c[~ok], self.u_lo, self.u_hi)
        self.z, self.z_known = z_next, ok | (self.fb[:, k] == 1)
        self.XN[:, k], self.V[:, k], self.C[:, k] = x_nom, v, c
        self.status[:, k] = sol.status
        self.solved[:, k] = ok
        u, self.A_idx[:, k] = self.channel.push(c, self.delays[:, k])
        self.U[:, k] = u
        return u

    def advance(self, k: int, x_next: np.ndarray) -> None:
        """x_{k+1} = Φ(x_k, u_k) + w_k."""
        x = x_next if self.w is None else x_next + self.w[:, k]
        self.finite &= np.isfinite(x).all(axis=1)
        self._x = x
        self.X[:, k + 1] = x

    def result(self) -> TubeBatchResult:
        """The recorded runs and the premises of the tube's certificate on every step."""
        tube, T = self.tube, self.steps
        X, XN, V, C = self.X, self.XN, self.V, self.C
        solved = self.solved & (self.fb == 0)  # status in OK_STATUSES and no fallback
        qp_solved = solved.astype(float)
        gap = np.abs(C - (V - (X[:, :T] - XN) @ self.K.T)).max(axis=2)
        law_ok = (gap <= self.law_tol * (1.0 + np.abs(C).max(axis=2))).astype(float)
        E_proved = np.full(solved.shape, float(tube.verdict == "proved"))
        A, B = np.asarray(tube.A, float), np.asarray(tube.B, float)
        w_real = X[:, 1:] - X[:, :T] @ A.T - C @ B.T
        n = X.shape[2]
        flat = w_real.reshape(-1, n)
        good = np.isfinite(flat).all(axis=1)
        in_W = np.full(len(flat), np.nan)
        if good.any():
            in_W[good] = np.asarray(tube.W.contains(flat[good], tol=self.w_tol), float)
        in_W = in_W.reshape(solved.shape)
        ratio = hull_ratio(tube.W, w_real)
        contained = np.full(solved.shape, np.nan)
        where = solved & self.contain[:, None]
        pts = (X[:, :T] - XN)[where]
        if len(pts):
            test = self.membership or (lambda P: np.asarray(tube.E.contains(P), bool))
            inside = np.zeros(len(pts), bool)
            fin = np.isfinite(pts).all(axis=1)
            inside[fin] = test(pts[fin])
            contained[where] = inside.astype(float)
        prem = np.stack([qp_solved, E_proved, law_ok, in_W, contained])
        certified = np.all(prem == 1.0, axis=0).astype(float)
        certified[~self.contain] = np.nan  # a premise not evaluated: neither certified nor not
        return TubeBatchResult(x=X, x_nom=XN, v=V, c=C, u=self.U, applied_index=self.A_idx,
                               delays=self.delays, w=self.w, status=self.status, fallback=self.fb,
                               qp_solved=qp_solved, E_proved=E_proved, tube_law_gap=gap,
                               tube_law_ok=law_ok, w_real=w_real, w_in_W=in_W, w_hull_ratio=ratio,
                               contained=contained, certified=certified, finite=self.finite.copy(),
                               paths=dict(self.paths))


def run_tube_batch(plant: Any, tube: Any, qp: Any, x0: np.ndarray, delays: np.ndarray,
                   w: np.ndarray | None = None, *, Ts: float, **options: Any) -> TubeBatchResult:
    """R rigid-tube runs on ``plant`` through the engine (``TubeBatch``; ``options``: law_tol,
    w_tol, membership, contain)."""
    run = TubeBatch(tube, qp, x0, delays, w, **options)
    run_lockstep(plant, [run], Ts)
    return run.result()


__all__ = ["FALLBACKS", "LAW_TOL", "TubeBatch", "TubeBatchResult", "hull_ratio", "run_tube_batch"]
