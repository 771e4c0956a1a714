"""The protocol every convex set offers, and the implicit sets built from it.

A compact convex set S ⊂ Rⁿ is handled through its support function h_S(η) = max_{x∈S} ηᵀx,
its support point argmax, its gauge γ_S(x) = min{t ≥ 0 : x − c ∈ t(S − c)} (membership is
γ ≤ 1), and cvxpy constraints meaning x ∈ S. Linear images and Minkowski sums stay implicit:
h_{MS}(η) = h_S(Mᵀη) and h_{S⊕T} = h_S + h_T, so no vertex is ever enumerated.
"""

from __future__ import annotations

import math
import weakref
from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # cvxpy is imported where a program is built: set arithmetic does not pay for it
    import cvxpy as cp


def as_directions(directions: np.ndarray, dim: int) -> tuple[np.ndarray, bool]:
    """Directions as a (k, dim) array plus a flag saying whether a single (dim,) vector was given."""
    D = np.asarray(directions, dtype=float)
    single = D.ndim == 1
    D = np.atleast_2d(D)
    if D.ndim != 2 or D.shape[1] != dim:
        raise ValueError(f"directions: expected shape (k, {dim}) or ({dim},), got {np.shape(directions)}")
    return D, single


def _unsqueeze(values: np.ndarray, single: bool):
    """(k,) values, or a float when a single direction / point was given."""
    return float(values[0]) if single else values


#: The modes of ``ConvexSet.sample``: one meaning each, for every set type.
SAMPLE_MODES = ("uniform", "extreme")


def _sampling_args(S: "ConvexSet", n: Any, rng: Any, mode: str) -> tuple[np.random.Generator, int]:
    """(generator, n) for ``sample``, with the mode and n checked (n ≥ 0 points)."""
    if mode not in SAMPLE_MODES:
        raise ValueError(f"{type(S).__name__}.sample: mode {mode!r} is not one of {list(SAMPLE_MODES)}")
    if isinstance(n, bool) or int(n) != n or int(n) < 0:
        raise ValueError(f"{type(S).__name__}.sample: n must be a whole number >= 0, got {n!r}")
    return np.random.default_rng(rng), int(n)


def _rows(P: np.ndarray, M: np.ndarray) -> np.ndarray:
    """M·p for every row p of P; one point as a matrix-vector product (the rounding of M @ p)."""
    if len(P) == 1:
        return (M @ P[0])[None, :]
    return P @ M.T


class ConvexSet(ABC):
    """A compact convex set in Rⁿ with a centre ``center`` (a point of the set, its symmetry centre
    when it has one)."""

    dim: int
    center: np.ndarray

    # --- to implement -------------------------------------------------------------------------
    @abstractmethod
    def _support(self, D: np.ndarray) -> np.ndarray:
        """h_S(η) for each row η of D (k, n) -> (k,)."""

    @abstractmethod
    def _support_point(self, D: np.ndarray) -> np.ndarray:
        """A maximiser of ηᵀx over S for each row of D (k, n) -> (k, n)."""

    @abstractmethod
    def scaled_constraints(self, x: cp.Expression, t) -> list[cp.Constraint]:
        """cvxpy constraints meaning x ∈ c + t(S − c), jointly convex in (x, t ≥ 0) (the perspective).

        ``t`` is a number or a cvxpy scalar variable; ``constraints`` is the case t = 1 and the
        generic gauge minimises t.
        """

    def _gauge(self, X: np.ndarray) -> np.ndarray:
        """Gauge about the centre, γ(x) = min{t ≥ 0: x − c ∈ t(S − c)}, rows of X (k, n) -> (k,).

        Generic version: one conic program in (x, t), compiled once around a Parameter for x.
        Subclasses with a closed form override it.
        """
        return _ProgramGauge.of(self)(X)

    def constraints(self, x: cp.Expression) -> list[cp.Constraint]:
        """cvxpy constraints meaning x ∈ S (auxiliary variables are created as needed)."""
        return self.scaled_constraints(x, 1.0)

    # --- the public protocol ------------------------------------------------------------------
    def support(self, directions: np.ndarray) -> float | np.ndarray:
        """h_S(η) = max_{x∈S} ηᵀx; (k, n) -> (k,), (n,) -> float."""
        D, single = as_directions(directions, self.dim)
        return _unsqueeze(self._support(D), single)

    def support_point(self, directions: np.ndarray) -> np.ndarray:
        """argmax_{x∈S} ηᵀx; (k, n) -> (k, n), (n,) -> (n,)."""
        D, single = as_directions(directions, self.dim)
        P = self._support_point(D)
        return P[0] if single else P

    def gauge(self, points: np.ndarray) -> float | np.ndarray:
        """Minkowski functional about the centre: x ∈ S ⇔ γ(x) ≤ 1 (inf outside the affine hull)."""
        X, single = as_directions(points, self.dim)
        return _unsqueeze(self._gauge(X), single)

    def contains(self, points: np.ndarray, tol: float = 1e-9) -> bool | np.ndarray:
        """x ∈ S up to a relative tolerance (γ(x) ≤ 1 + tol); (k, n) -> bool (k,), (n,) -> bool."""
        X, single = as_directions(points, self.dim)
        inside = self._gauge(X) <= 1.0 + tol
        return bool(inside[0]) if single else inside

    def extents(self) -> np.ndarray:
        """Half-widths of the interval hull per coordinate: (h(e_i) + h(−e_i)) / 2."""
        I = np.eye(self.dim)
        return 0.5 * (self._support(I) + self._support(-I))

    def interval_hull(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) with lo_i = −h(−e_i), hi_i = h(e_i): the smallest box containing S."""
        I = np.eye(self.dim)
        return -self._support(-I), self._support(I)

    def log_volume(self) -> float:
        """log of the n-dimensional volume; −inf for a set without interior, nan if not available."""
        return math.nan

    def as_zonotope(self) -> "ConvexSet | None":
        """The same set as a ``Zonotope`` where that form is exact (boxes, zonotopes), else None."""
        return None

    def linear_map(self, M: np.ndarray) -> "ConvexSet":
        """{M x : x ∈ S}, kept implicit unless a subclass has a closed form."""
        return LinearImage(self, M)

    def minkowski_sum(self, other: "ConvexSet") -> "ConvexSet":
        """S ⊕ T = {x + y}, kept implicit (support functions add)."""
        return MinkowskiSum([self, other])

    def scaled(self, factor: float) -> "ConvexSet":
        """c + factor·(S − c) for factor ≥ 0."""
        if not factor >= 0:
            raise ValueError(f"scaled: factor must be >= 0, got {factor!r}")
        c = self.center
        return self.translate(-c).linear_map(factor * np.eye(self.dim)).translate(c)

    def translate(self, t: np.ndarray) -> "ConvexSet":
        """S + t."""
        return MinkowskiSum([self], offset=t)

    def project(self, coords: Sequence[int]) -> "ConvexSet":
        """The projection onto the given coordinates (a linear image by a selector matrix)."""
        idx = list(coords)
        if not idx or min(idx) < 0 or max(idx) >= self.dim:
            raise ValueError(f"project: coordinates must lie in [0, {self.dim}), got {idx}")
        return self.linear_map(np.eye(self.dim)[idx])

    def outline(self, k: int = 256) -> np.ndarray:
        """Boundary points of a 2-D set in k evenly spaced directions, in angular order (for plots).

        Their convex hull is an inner approximation; ``HPolytope.outer_from_support`` with the
        same directions is the matching outer one.
        """
        if self.dim != 2:
            raise ValueError(f"outline: needs a 2-D set (use project((i, j)) first), got dimension {self.dim}")
        ang = np.linspace(0.0, 2.0 * np.pi, k, endpoint=False)
        return self.support_point(np.c_[np.cos(ang), np.sin(ang)])

    def contains_set(self, other: "ConvexSet", tol: float = 1e-9) -> bool:
        """other ⊆ self, decided exactly (up to ``tol``, relative) where a closed form exists.

        Box and H-polytope outer sets: the support test h_other(a_i) ≤ b_i over the facets (exact
        for any inner set); ellipsoid outer sets: ellipsoids (trust-region subproblem) and
        polytopes with enumerable vertices (the gauge is convex, so the vertices decide).
        Other pairs raise NotImplementedError naming them rather than guess.
        """
        raise NotImplementedError(f"contains_set: no exact test for {type(other).__name__} inside "
                                  f"{type(self).__name__}")

    def sample(self, n: int, rng: np.random.Generator | int | None = None,
               mode: str = "uniform") -> np.ndarray:
        """n points of S, (n, dim), by the one sampling rule of ``SAMPLE_MODES``:

        * 'uniform': the set's parameter drawn uniformly — a box's or zonotope's ξ ~ U[−1, 1]^g
          in x = c + Gξ, an ellipsoid's z uniform in the unit ball in x = c + Lz; images and sums
          sample their parts. Uniform over the volume for boxes, ellipsoids and zonotopes with
          g = dim independent generators, not for other zonotopes (a sum of uniforms peaks in
          the middle). A set without such a parameter (an H-polytope) gives random convex
          combinations of support points: inside S, not uniform.
        * 'extreme': the parameter on its extreme points — ξ ∈ {±1}^g (vertices of a box, vertex
          candidates of a zonotope), z on the unit sphere; other sets: the support point of a
          random direction.

        Every draw lies in S. Per point, the draws are taken in one fixed order from ``rng``, so a
        seed fixes the sample.
        """
        rng, n = _sampling_args(self, n, rng, mode)
        if mode == "extreme":
            return self._support_point(rng.standard_normal((n, self.dim)))
        k = 2 * self.dim + 2
        P = self._support_point(rng.standard_normal((n * k, self.dim))).reshape(n, k, self.dim)
        lam = rng.dirichlet(np.ones(k), size=n)
        return np.einsum("nk,nkd->nd", lam, P)

    def plot(self, ax: Any = None, coords: Sequence[int] = (0, 1), k: int = 256, **kw: Any) -> Any:
        """Fill the projection onto ``coords`` (outline from k support points); returns the axes."""
        import matplotlib.pyplot as plt  # local: only plotting pays matplotlib's import time

        ax = ax or plt.subplots()[1]
        S = self if (self.dim == 2 and tuple(coords) == (0, 1)) else self.project(coords)
        P = S.outline(k)
        kw.setdefault("alpha", 0.3)
        ax.fill(P[:, 0], P[:, 1], **kw)
        return ax

    def _check_dim(self, other: "ConvexSet") -> None:
        if other.dim != self.dim:
            raise ValueError(f"dimension mismatch: {self.dim} vs {other.dim}")


class LinearImage(ConvexSet):
    """M·S for an m×n matrix M: h(η) = h_S(Mᵀη); gauge by the generic conic program."""

    def __init__(self, base: ConvexSet, M: np.ndarray):
        M = np.atleast_2d(np.asarray(M, dtype=float))
        if M.shape[1] != base.dim:
            raise ValueError(f"linear_map: M must have {base.dim} columns, got shape {M.shape}")
        self.base, self.M, self.dim = base, M, M.shape[0]
        self.center = M @ base.center

    def _support(self, D):
        return self.base._support(D @ self.M)

    def _support_point(self, D):
        return self.base._support_point(D @ self.M) @ self.M.T

    def scaled_constraints(self, x, t):
        import cvxpy as cp  # only where a program is built: set arithmetic does not load it

        z = cp.Variable(self.base.dim)
        return [x == self.M @ z] + self.base.scaled_constraints(z, t)

    def linear_map(self, M):
        return LinearImage(self.base, np.asarray(M, float) @ self.M)

    def sample(self, n, rng=None, mode="uniform"):
        """M·(points of the base set), by the base set's rule (``ConvexSet.sample``)."""
        rng, n = _sampling_args(self, n, rng, mode)
        return _rows(self.base.sample(n, rng, mode), self.M)


class MinkowskiSum(ConvexSet):
    """offset + S_1 ⊕ … ⊕ S_m, implicit: h(η) = ηᵀoffset + Σ h_{S_i}(η)."""

    def __init__(self, sets: Sequence[ConvexSet], offset: np.ndarray | None = None):
        if not sets:
            raise ValueError("MinkowskiSum: needs at least one set")
        self.dim = sets[0].dim
        for s in sets:
            sets[0]._check_dim(s)
        self.sets = tuple(sets)
        self.offset = np.zeros(self.dim) if offset is None else np.asarray(offset, float).reshape(self.dim)
        self.center = self.offset + sum(s.center for s in self.sets)

    #: From this many ellipsoids on, ``_support`` evaluates them as one stacked product.
    STACK_ELLIPSOIDS = 8

    def _ellipsoid_stack(self) -> np.ndarray | None:
        """The summands' shape matrices (s, n, n) when every summand is an ellipsoid, else None."""
        if not hasattr(self, "_stack"):
            ell = all(type(s).__name__ == "Ellipsoid" for s in self.sets)
            self._stack = np.stack([np.asarray(s.Q) for s in self.sets]) if ell else None
        return self._stack

    def _support(self, D):
        Q = self._ellipsoid_stack() if len(self.sets) >= self.STACK_ELLIPSOIDS else None
        if Q is None:
            return D @ self.offset + sum(s._support(D) for s in self.sets)
        # Σ_i (ηᵀc_i + √(ηᵀQ_iη)) in one (s, k, n) product instead of s calls (an mRPI set of
        # an ellipsoidal W has hundreds of summands); the same sum, in another rounding order
        quad = np.einsum("skj,kj->sk", np.matmul(D[None], Q), D)
        centres = D @ sum(s.center for s in self.sets)
        return D @ self.offset + centres + np.sqrt(np.maximum(quad, 0.0)).sum(axis=0)

    def _support_point(self, D):
        return self.offset + sum(s._support_point(D) for s in self.sets)

    def sample(self, n, rng=None, mode="uniform"):
        """offset + a point of each summand, each by its own rule (``ConvexSet.sample``); for
        n = 1 the summands are drawn in order, as n single draws would be."""
        rng, n = _sampling_args(self, n, rng, mode)
        if n == 1:
            return (self.offset + sum(S.sample(1, rng, mode)[0] for S in self.sets))[None, :]
        return self.offset + sum(S.sample(n, rng, mode) for S in self.sets)

    def scaled_constraints(self, x, t):
        import cvxpy as cp  # only where a program is built: set arithmetic does not load it

        parts = [cp.Variable(self.dim) for _ in self.sets]
        cons = [x - self.center == sum(z - s.center for s, z in zip(self.sets, parts))]
        for s, z in zip(self.sets, parts):
            cons += s.scaled_constraints(z, t)
        return cons

    def _gauge(self, X):
        """γ by the dual of the membership program where every summand is an ellipsoid
        (``_ellipsoid_sum_gauge``), by the generic conic program otherwise and at the points
        where the dual's bounds do not close."""
        Q = self._ellipsoid_stack() if len(X) else None
        if Q is not None:
            D = np.asarray(X, float) - self.center
            # in blocks of rows: the Newton iteration holds (rows, summands, n) arrays
            rows = max(1, SUM_GAUGE_BLOCK // (len(self.sets) * self.dim))
            parts = [_ellipsoid_sum_gauge(Q, D[i:i + rows]) for i in range(0, len(D), rows)]
            g, ok = np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
            if not np.all(ok):
                g[~ok] = super()._gauge(X[~ok])
            return g
        return super()._gauge(X)

    def minkowski_sum(self, other):
        self._check_dim(other)
        return MinkowskiSum([*self.sets, other], self.offset)

    def translate(self, t):
        return MinkowskiSum(self.sets, self.offset + np.asarray(t, float))

    def linear_map(self, M):
        M = np.asarray(M, float)
        return MinkowskiSum([s.linear_map(M) for s in self.sets], M @ self.offset)


#: ``_ellipsoid_sum_gauge`` accepts a point when its upper and lower bounds agree to this (relative).
SUM_GAUGE_GAP = 1e-10
#: Elements (rows × summands × n) of the arrays one ``_ellipsoid_sum_gauge`` call holds.
SUM_GAUGE_BLOCK = 1 << 20


def _ellipsoid_sum_gauge(Q: np.ndarray, D: np.ndarray, iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """γ(d) for F = E(0, Q_1) ⊕ … ⊕ E(0, Q_s) (Q_i ⪰ 0) at the rows d of D, and a mask of
    the rows where the value is settled to ``SUM_GAUGE_GAP`` (relative).

    Duality: h_F(η) = Σ_i √(ηᵀQ_iη), and γ(d) = max_η ηᵀd / h_F(η) = 1 / min{h_F(η) : ηᵀd = 1},
    an (n − 1)-dimensional smooth convex minimisation, solved by damped Newton steps on the
    hyperplane for all rows at once. Every η gives the lower bound lo = ηᵀd / h_F(η) (weak
    duality: ηᵀx ≤ t·h_F(η) on tF). The support point p = ∇h_F(η) lies on ∂F (γ(p) = 1), so
    for any a ≥ 0, d = a·p + r gives the upper bound γ(d) ≤ a + γ_F(r) (a = dᵀp/pᵀp, the least
    residual), and γ_F(r) ≤ 1 / Σ_i 1/γ_{E_i}(r) (r = Σ_i θ_i r with θ_i ∝ 1/γ_{E_i}(r), each
    θ_i r ∈ t·E_i). The value returned is lo where hi − lo ≤ ``SUM_GAUGE_GAP``·hi; the rows
    where the bounds do not close are left to the caller (the conic program). O(s n²) per row
    and iteration for s summands, against one conic program with s second-order cones per row.
    """
    k, n = D.shape
    out = np.zeros(k)
    ok = np.ones(k, bool)
    nrm2 = np.einsum("ki,ki->k", D, D)
    live = np.flatnonzero(nrm2 > 0)
    if not len(live):
        return out, ok
    lam, V = np.linalg.eigh(Q)  # per summand, for γ_{E_i}(r)² = Σ_j (v_jᵀr)²/λ_j
    inv_lam = np.where(lam > 0, 1.0 / np.where(lam > 0, lam, 1.0), np.inf)
    Dl = D[live]
    eta = Dl / nrm2[live][:, None]  # on the hyperplane ηᵀd = 1
    # orthonormal bases of d⊥: the last n − 1 columns of a full QR of d
    N = np.stack([np.linalg.qr(d[:, None], mode="complete")[0][:, 1:] for d in Dl])
    Nt = N.transpose(0, 2, 1)

    def parts(E):
        QE = np.tensordot(E, Q, axes=([1], [2]))  # (k, s, n): Q_i η
        q = np.sqrt(np.maximum(np.einsum("ksi,ki->ks", QE, E), 1e-300))
        return QE, q

    QE, q = parts(eta)
    h = q.sum(axis=1)
    for _ in range(iterations):
        grad = np.einsum("ksi,ks->ki", QE, 1.0 / q)
        H = np.tensordot(1.0 / q, Q, axes=([1], [0])) - (QE * (q**-3)[..., None]).transpose(0, 2, 1) @ QE
        gz = (Nt @ grad[..., None])[..., 0]
        Hz = Nt @ H @ N
        try:
            step = -np.linalg.solve(Hz, gz[..., None])[..., 0]
        except np.linalg.LinAlgError:
            break
        dec = -np.einsum("ki,ki->k", gz, step)  # Newton decrement², ≥ 0 for a convex h
        move = (N @ step[..., None])[..., 0]
        t = np.ones(len(Dl))
        for _ in range(40):  # backtracking (Armijo) row by row
            trial = eta + t[:, None] * move
            QT, qt = parts(trial)
            ht = qt.sum(axis=1)
            better = ht <= h - 0.25 * t * dec
            if np.all(better | (t < 1e-12)):
                break
            t = np.where(better, t, 0.5 * t)
        take = ht < h
        # near the optimum h falls by (gradient)², below its round-off: there the full Newton
        # step is taken where it shrinks the gradient on the hyperplane instead
        stuck = ~take & (ht <= h * (1.0 + 1e-14))
        if np.any(stuck):
            full = eta + move
            QF, qf = parts(full)
            gf = (Nt @ np.einsum("ksi,ks->ki", QF, 1.0 / qf)[..., None])[..., 0]
            shrinks = stuck & (np.einsum("ki,ki->k", gf, gf) < np.einsum("ki,ki->k", gz, gz))
            trial[shrinks], QT[shrinks], qt[shrinks] = full[shrinks], QF[shrinks], qf[shrinks]
            ht[shrinks] = qf[shrinks].sum(axis=1)
            take |= shrinks
        if not np.any(take):
            break
        eta[take], QE[take], q[take], h[take] = trial[take], QT[take], qt[take], ht[take]
    lo = 1.0 / h
    p = np.einsum("ksi,ks->ki", QE, 1.0 / q)  # ∇h_F(η): the support point of F in direction η
    a = np.maximum(np.einsum("ki,ki->k", Dl, p) / np.einsum("ki,ki->k", p, p), 0.0)
    r = Dl - p * a[:, None]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        # 0·inf where r has no component on a null axis; r = 0 gives γ_{E_i}(r) = 0, hence 0
        g2 = np.nan_to_num(np.einsum("sij,ki->ksj", V, r) ** 2 * inv_lam[None], nan=0.0).sum(axis=2)
        hi = a + 1.0 / np.sum(1.0 / np.sqrt(g2), axis=1)
    out[live] = lo
    ok[live] = hi - lo <= SUM_GAUGE_GAP * hi
    return out, ok


def frozen(a: Any) -> np.ndarray:
    """A read-only float copy: sets are shared through certificates and caches, so their arrays
    must not change under another caller."""
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


class PerSet:
    """A program built once per set and re-solved: ``Sub.of(S)`` is the one instance of a
    subclass for the live set S (held weakly: it goes with the set, never confused with
    another). A subclass builds itself from S in ``__init__(S)``."""

    _cache: "weakref.WeakKeyDictionary[ConvexSet, PerSet]"

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        cls._cache = weakref.WeakKeyDictionary()  # one per subclass

    @classmethod
    def of(cls, S: ConvexSet):
        program = cls._cache.get(S)
        if program is None:
            program = cls._cache[S] = cls(S)
        return program


class _ProgramGauge(PerSet):
    """min t s.t. x ∈ c + t(S − c), built once per set around a Parameter x and re-solved."""

    def __init__(self, S: ConvexSet):
        import cvxpy as cp  # only where a program is built: set arithmetic does not load it

        self.solver = cp.CLARABEL
        self.x = cp.Parameter(S.dim)
        self.t = cp.Variable(nonneg=True)
        self.problem = cp.Problem(cp.Minimize(self.t), S.scaled_constraints(self.x, self.t))

    def __call__(self, X: np.ndarray) -> np.ndarray:
        out = np.empty(len(X))
        for k, x in enumerate(X):
            self.x.value = x
            self.problem.solve(solver=self.solver)
            if self.problem.status in ("infeasible", "infeasible_inaccurate"):
                out[k] = math.inf
            elif self.problem.status in ("optimal", "optimal_inaccurate"):
                out[k] = float(self.t.value)
            else:
                raise RuntimeError(f"gauge: the membership program ended {self.problem.status!r}")
        return out
