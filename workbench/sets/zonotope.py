"""Zonotope Z(c, G) = {c + Gξ : ‖ξ‖∞ ≤ 1}, G ∈ R^{n×m}: linear images and Minkowski sums are exact.

h(η) = ηᵀc + ‖Gᵀη‖₁;  M·Z = Z(Mc, MG);  Z₁ ⊕ Z₂ = Z(c₁ + c₂, [G₁ G₂]);
γ(x) = min{‖ξ‖∞ : Gξ = x − c} (an LP). Nothing here enumerates vertices.
"""

from __future__ import annotations

import math
import os
import sys
import threading
from itertools import combinations
from typing import TYPE_CHECKING

import highspy
import numpy as np
import scipy.linalg
import scipy.optimize

from .base import ConvexSet, PerSet, _rows, _sampling_args, frozen

if TYPE_CHECKING:  # for the annotation only: box.py imports this module
    from .box import Box


class Zonotope(ConvexSet):
    """{c + Gξ : ‖ξ‖∞ ≤ 1} (keyword-only: ``Zonotope(c=…, G=…)``; c defaults to 0)."""

    def __init__(self, *, G: np.ndarray, c: np.ndarray | None = None):
        G = np.asarray(G, dtype=float)
        if G.ndim == 1:
            G = G[:, None]
        if G.ndim != 2:
            raise ValueError(f"Zonotope: G must be an n x m matrix, got shape {G.shape}")
        if not np.all(np.isfinite(G)):
            raise ValueError("Zonotope: G must be finite")
        self.dim = G.shape[0]
        keep = np.any(G != 0.0, axis=0)  # zero generators add nothing
        self.G = frozen(G[:, keep] if not np.all(keep) else G)
        self.center = frozen(np.zeros(self.dim) if c is None else np.asarray(c, float).reshape(self.dim))

    @classmethod
    def from_box(cls, box: Box) -> "Zonotope":
        return cls(c=box.center, G=np.diag(box.radius))

    def as_zonotope(self) -> "Zonotope":
        return self

    def __repr__(self) -> str:
        return f"Zonotope(dim={self.dim}, generators={self.n_generators})"

    @property
    def n_generators(self) -> int:
        return self.G.shape[1]

    def has_interior(self, tol: float = 1e-12) -> bool:
        """rank G = n (otherwise the set is flat: no interior in Rⁿ)."""
        if self.n_generators < self.dim:
            return False
        s = np.linalg.svd(self.G, compute_uv=False)
        return bool(s[-1] > tol * max(s[0], 1e-300)) if s.size else False

    #: Elements of the (directions × generators) product ``_support`` forms at a time: a block
    #: that stays in cache (the whole product for 2000 directions of the certified 4000-generator
    #: tube is 64 MB, and three times slower to form and reduce than in blocks).
    SUPPORT_BLOCK = 1 << 16

    def _support(self, D):
        m = self.G.shape[1]
        rows = max(1, self.SUPPORT_BLOCK // max(m, 1))
        if len(D) <= rows:
            return D @ self.center + np.abs(D @ self.G).sum(axis=1)
        out = np.empty(len(D))
        for i in range(0, len(D), rows):
            P = D[i:i + rows] @ self.G
            out[i:i + rows] = np.abs(P, out=P).sum(axis=1)
        return D @ self.center + out

    def _support_point(self, D):
        return self.center + np.sign(D @ self.G) @ self.G.T

    def sample(self, n: int, rng=None, mode: str = "uniform") -> np.ndarray:
        """n points c + Gξ: ξ ~ U[−1, 1]^g ('uniform'; uniform in volume only when g = dim) or
        ξ ∈ {±1}^g ('extreme': vertex candidates); ``ConvexSet.sample``'s rule."""
        rng, n = _sampling_args(self, n, rng, mode)
        g = self.G.shape[1]
        xi = rng.choice([-1.0, 1.0], (n, g)) if mode == "extreme" else rng.uniform(-1.0, 1.0, (n, g))
        return self.center + _rows(xi, self.G)

    def gauge_bounds(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bounds lo ≤ γ(x) ≤ hi without an LP, for rows of ``points`` (k, n).

        hi = ‖ξ*‖∞ for the least-norm ξ* = Gᵀ(GGᵀ)⁻¹(x − c), a feasible point of the gauge LP;
        lo = max over η ∈ {x − c, (GGᵀ)⁻¹(x − c)} of ηᵀ(x − c)/‖Gᵀη‖₁ (the support inequality).
        For a flat zonotope (GGᵀ singular) hi = inf.
        """
        D = np.atleast_2d(np.asarray(points, float)) - self.center
        lo = np.zeros(len(D))
        h_d = np.abs(D @ self.G).sum(axis=1)
        nz = h_d > 0
        lo[nz] = np.einsum("ij,ij->i", D[nz], D[nz]) / h_d[nz]
        hi = np.full(len(D), np.inf)
        chol = self._gram_cholesky()
        if chol is not None:
            eta = scipy.linalg.cho_solve(chol, D.T).T
            xi = eta @ self.G
            hi = np.abs(xi).max(axis=1)
            l1 = np.abs(xi).sum(axis=1)
            ok = l1 > 0
            lo[ok] = np.maximum(lo[ok], np.einsum("ij,ij->i", eta[ok], D[ok]) / l1[ok])
        hi[~np.any(D != 0, axis=1)] = 0.0
        return lo, hi

    def _gram(self) -> np.ndarray:
        """GGᵀ (n × n), formed once."""
        if not hasattr(self, "_gg"):
            self._gg = self.G @ self.G.T
        return self._gg

    def _gram_cholesky(self):
        if not hasattr(self, "_chol"):
            try:
                interior = self.has_interior(1e-9)
                self._chol = scipy.linalg.cho_factor(self._gram()) if interior else None
            except np.linalg.LinAlgError:
                self._chol = None
        return self._chol

    def contains(self, points: np.ndarray, tol: float = 1e-9):
        """x ∈ Z: decided by ``gauge_bounds`` where they settle it, then by a feasible ξ that a
        few corrections of the least-norm one find (``_inside_by_correction``), by the gauge LP
        otherwise."""
        X = np.asarray(points, float)
        single = X.ndim == 1
        X2 = np.atleast_2d(X)
        if X2.shape[1] != self.dim:
            return super().contains(points, tol)  # the base class raises the clear error
        lo, hi = self.gauge_bounds(X2)
        inside = hi <= 1.0 + tol
        open_ = ~inside & (lo <= 1.0 + tol)
        if np.any(open_):
            idx = np.flatnonzero(open_)
            found = self._inside_by_correction(X2[idx], 1.0 + tol)
            inside[idx[found]] = True
            rest = idx[~found]
            if len(rest):
                inside[rest] = self._gauge(X2[rest]) <= 1.0 + tol
        return bool(inside[0]) if single else inside

    #: Corrections ``_inside_by_correction`` tries before it leaves a point to the LP.
    CORRECTIONS = 4

    def _inside_by_correction(self, X: np.ndarray, cap: float) -> np.ndarray:
        """For each row x: whether a ξ with Gξ = x − c and ‖ξ‖∞ ≤ cap was found (a sufficient
        test; False means undecided, never outside).

        From the least-norm ξ, each correction clips the entries beyond ±cap and puts the
        residual back on the unclipped generators by least norm (their Gram matrix is GGᵀ less
        the clipped columns' outer products, n × n); accepted when no entry exceeds cap and
        ‖Gξ − d‖∞ is round-off. A closed-loop deviation deep inside E but where the least-norm
        ξ overshoots is typically settled in one correction (~0.4 ms a point with 4000
        generators, against ~10 ms for the warm-started LP and 20–35 ms for a cold one).
        """
        chol = self._gram_cholesky()
        found = np.zeros(len(X), bool)
        if chol is None:
            return found
        G, GG = self.G, self._gram()
        for k, x in enumerate(X):
            d = x - self.center
            xi = G.T @ scipy.linalg.cho_solve(chol, d)
            clipped = np.zeros(G.shape[1], bool)
            for _ in range(self.CORRECTIONS):
                over = np.abs(xi) > cap
                if not np.any(over):
                    break
                clipped |= over
                xi[over] = np.sign(xi[over]) * cap
                Gc = G[:, clipped]
                r = d - G @ xi
                try:
                    eta = np.linalg.solve(GG - Gc @ Gc.T, r)
                except np.linalg.LinAlgError:
                    break
                free = ~clipped
                xi[free] += G[:, free].T @ eta
            scale = 1.0 + float(np.abs(d).max())
            found[k] = (not np.any(np.abs(xi) > cap)
                        and float(np.abs(G @ xi - d).max()) <= 1e-12 * scale * max(1, G.shape[1]) ** 0.5)
        return found

    def _gauge(self, X):
        """γ at the rows of X by the gauge LP (``_GaugeLP``: HiGHS, built once per zonotope and
        warm-started from point to point); ``_gauge_linprog`` where it does not end optimal."""
        n, m = self.G.shape
        if m == 0:
            return np.where(np.all(np.isclose(X, self.center, atol=1e-12), axis=1), 0.0, np.inf)
        lp = _GaugeLP.of(self)
        out = np.empty(len(X))
        for k, x in enumerate(X):
            out[k] = lp(x - self.center)
        redo = np.isnan(out)
        if np.any(redo):
            out[redo] = self._gauge_linprog(X[redo])
        return out

    def _gauge_linprog(self, X):
        """The gauge LP by ``scipy.optimize.linprog`` (HiGHS), one cold solve per point (m ≥ 1
        generators: ``_gauge`` settles m = 0 before it gets here)."""
        n, m = self.G.shape
        out = np.empty(len(X))
        # γ = 1/y* with y* = max{y : Gξ = y(x − c), ‖ξ‖∞ ≤ 1}, solved as in ``_GaugeLP`` on rows
        # scaled by S and d̂ = S(x − c)/‖S(x − c)‖∞ (then γ = ‖S(x − c)‖∞/y*): only n equality
        # rows, so the simplex basis stays n×n however many generators there are (the min-t
        # form needs 2m rows)
        cost = np.zeros(m + 1)
        cost[-1] = -1.0
        bounds = np.vstack([np.tile([-1.0, 1.0], (m, 1)), [0.0, np.inf]])
        scale = _row_scale(self.G)
        Gs = scale[:, None] * self.G
        for k, x in enumerate(X):
            d, norm = _unit_direction(scale * (x - self.center))
            if norm == 0.0:
                out[k] = 0.0
                continue
            A_eq = np.hstack([Gs, -d[:, None]])
            res = scipy.optimize.linprog(cost, A_eq=A_eq, b_eq=np.zeros(n), bounds=bounds,
                                         method="highs-ds", options={"presolve": False})
            if res.status not in (0, 3):
                # dual simplex without presolve is fastest but can stall near the boundary of
                # a set with thousands of generators; HiGHS with presolve settles those cases
                res = scipy.optimize.linprog(cost, A_eq=A_eq, b_eq=np.zeros(n), bounds=bounds,
                                             method="highs")
            if res.status == 3:
                out[k] = 0.0
            elif res.status == 0:
                y = float(res.x[-1])
                out[k] = norm / y if y > 0 else math.inf
            else:
                raise RuntimeError(f"Zonotope.gauge: LP ended with status {res.status}: {res.message}")
        return out

    def scaled_constraints(self, x, t):
        if self.n_generators == 0:
            return [x == self.center]
        import cvxpy as cp  # only where a program is built

        xi = cp.Variable(self.n_generators)
        return [x - self.center == self.G @ xi, xi <= t, xi >= -t]

    def extents(self):
        return np.abs(self.G).sum(axis=1)

    def log_volume(self, max_subsets: int = 20000) -> float:
        """log vol = log(2ⁿ Σ_{|S|=n} |det G_S|) (exact); nan when there are too many subsets."""
        n, m = self.G.shape
        if not self.has_interior():
            return -math.inf
        if math.comb(m, n) > max_subsets:
            return math.nan
        total = sum(abs(np.linalg.det(self.G[:, list(S)])) for S in combinations(range(m), n))
        return float(n * math.log(2.0) + math.log(total))

    def linear_map(self, M):
        M = np.atleast_2d(np.asarray(M, float))
        if M.shape[1] != self.dim:
            raise ValueError(f"linear_map: M must have {self.dim} columns, got shape {M.shape}")
        return Zonotope(c=M @ self.center, G=M @ self.G)

    def minkowski_sum(self, other):
        self._check_dim(other)
        z = other.as_zonotope()
        if z is not None:
            return Zonotope(c=self.center + z.center, G=np.hstack([self.G, z.G]))
        return super().minkowski_sum(other)

    def scaled(self, factor):
        if not factor >= 0:
            raise ValueError(f"scaled: factor must be >= 0, got {factor!r}")
        return Zonotope(c=self.center, G=factor * self.G)

    def translate(self, t):
        return Zonotope(c=self.center + np.asarray(t, float), G=self.G)

    def vertices_of_generators(self, max_vertices: int = 4096) -> np.ndarray:
        """c + G σ for every sign vector σ; only for few generators (≤ log₂ max_vertices)."""
        m = self.n_generators
        if 2**m > max_vertices:
            raise ValueError(f"Zonotope: {m} generators give 2^{m} sign vectors; use support()")
        signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * m, indexing="ij")).reshape(m, -1).T if m else np.zeros((1, 0))
        return self.center + signs @ self.G.T


def _highs() -> "highspy.Highs":
    """A silent HiGHS instance. HiGHS prints its banner on the process's first instance, on the
    C-level standard output (where it would corrupt e.g. ``--format json``), so that one is made
    with file descriptor 1 pointed at the null device."""
    global _BANNER_DONE
    h = None
    if not _BANNER_DONE:
        _BANNER_DONE = True
        try:
            sys.stdout.flush()
            saved, null = os.dup(1), os.open(os.devnull, os.O_WRONLY)
        except (OSError, ValueError):  # no usable fd 1 (a closed stdout): nothing to protect
            pass
        else:
            try:
                os.dup2(null, 1)
                h = highspy.Highs()
            finally:
                os.dup2(saved, 1)
                os.close(saved)
                os.close(null)
    if h is None:
        h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    return h


_BANNER_DONE = False


#: HiGHS drops matrix entries below this (its ``small_matrix_value``).
_HIGHS_SMALL = 1e-9


def _row_scale(G: np.ndarray) -> np.ndarray:
    """Row scales for the gauge LP's rows Gξ = y·d: 1 / max_j |G_ij| for a row at least
    ``_HIGHS_SMALL`` of G's largest entry (scaled to unit size), 1 / max|G| otherwise.

    HiGHS drops entries below 1e-9, so a flat zonotope (a row of generators ~1e-8 of the
    others) lost that row and called points of its own segment outside. A row below 1e-9 of
    the largest is round-off-sized against the rest, and amplifying it would amplify the
    round-off of x − c as well: it stays as small as the zero it stands for."""
    A = np.abs(np.asarray(G, float))
    top = A.max(initial=0.0)
    if top == 0.0:
        return np.ones(A.shape[0])
    row = A.max(axis=1, initial=0.0)
    return 1.0 / np.where(row >= _HIGHS_SMALL * top, row, top)


def _unit_direction(d: np.ndarray) -> tuple[np.ndarray, float]:
    """(d / ‖d‖∞, ‖d‖∞): the gauge is homogeneous, γ(d) = ‖d‖∞ · γ(d / ‖d‖∞), so the LP sees
    a direction of unit size (its y column never falls below HiGHS's entry threshold)."""
    norm = float(np.abs(d).max(initial=0.0))
    return (d / norm if norm > 0 else d), norm


class _GaugeLP(PerSet):
    """y* = max{y : SGξ − y d̂ = 0, −1 ≤ ξ ≤ 1, y ≥ 0} for d̂ = S(x − c)/‖S(x − c)‖∞, so that
    γ(x) = ‖S(x − c)‖∞ / y* (S = diag(``_row_scale(G)``): the rows scaled, which leaves the
    feasible ξ unchanged, and the direction of unit size, the gauge being homogeneous).

    Built once per zonotope: a point changes only the n coefficients of y's column, and HiGHS's
    dual simplex restarts from the previous point's optimal basis (it stays dual feasible, the
    cost being unchanged), a few pivots instead of a cold solve: 2.5–3× faster than
    ``linprog`` per point on the 4000-generator tube. Only n equality rows, so the basis stays
    n × n however many generators there are. One HiGHS instance serves one zonotope, so calls
    take turns on a lock (threads sharing a set); a forked process inherits a working copy.
    """

    #: Primal and dual feasibility tolerance (HiGHS's default, which ``linprog`` uses, is 1e-7).
    TOL = 1e-9

    def __init__(self, Z: Zonotope) -> None:
        n, m = Z.G.shape
        self.n, self.m = n, m
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = m + 1, n
        lp.col_cost_ = np.r_[np.zeros(m), -1.0]  # HiGHS minimises: min −y
        lp.col_lower_ = np.r_[-np.ones(m), 0.0]
        lp.col_upper_ = np.r_[np.ones(m), highspy.kHighsInf]
        lp.row_lower_ = lp.row_upper_ = np.zeros(n)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = np.arange(0, n * (m + 1) + 1, n, dtype=np.int32)
        lp.a_matrix_.index_ = np.tile(np.arange(n, dtype=np.int32), m + 1)
        self.scale = _row_scale(Z.G)
        lp.a_matrix_.value_ = np.r_[(self.scale[:, None] * np.asarray(Z.G, float)).T.ravel(), np.zeros(n)]
        self.h = _highs()
        self.h.setOptionValue("presolve", "off")  # a warm start needs the original model
        self.h.setOptionValue("simplex_strategy", 1)  # dual simplex
        for tol in ("primal_feasibility_tolerance", "dual_feasibility_tolerance"):
            self.h.setOptionValue(tol, self.TOL)
        self.h.passModel(lp)
        self.lock = threading.Lock()

    def __call__(self, d: np.ndarray) -> float:
        """γ for one d = x − c; NaN when HiGHS does not end optimal or unbounded (then the
        caller solves that point cold with ``linprog``)."""
        d, norm = _unit_direction(self.scale * d)
        if norm == 0.0:
            return 0.0
        h, m = self.h, self.m
        with self.lock:
            for i in range(self.n):
                h.changeCoeff(i, m, -float(d[i]))
            h.run()
            status = h.getModelStatus()
            if status == highspy.HighsModelStatus.kUnbounded:
                return 0.0
            if status != highspy.HighsModelStatus.kOptimal:
                h.clearSolver()  # the next point starts cold rather than from a failed basis
                return math.nan
            y = float(h.getSolution().col_value[m])
        return norm / y if y > 0 else math.inf
