"""H-polytope {x : A x ≤ b} for small systems and plots (support and vertices by LP / qhull).

h(η) = max{ηᵀx : Ax ≤ b} (an LP); γ(x) = max_i A_i(x − c)/(b_i − A_i c) about an interior
point c (the Chebyshev centre). Vertex enumeration is refused above six dimensions.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.optimize
import scipy.spatial

from .base import ConvexSet, frozen

MAX_VERTEX_DIM = 6


class HPolytope(ConvexSet):
    """{x : A x ≤ b}, bounded with non-empty interior (keyword-only: ``HPolytope(A=…, b=…)``)."""

    def __init__(self, *, A: np.ndarray, b: np.ndarray):
        A = np.atleast_2d(np.asarray(A, dtype=float))
        b = np.asarray(b, dtype=float).reshape(-1)
        if A.shape[0] != b.size:
            raise ValueError(f"HPolytope: A has {A.shape[0]} rows but b has {b.size} entries")
        self.A, self.b, self.dim = frozen(A), frozen(b), A.shape[1]
        center, radius = self._chebyshev()
        self.center = frozen(center)
        if not radius > 0:
            raise ValueError("HPolytope: the set is empty or has no interior (Chebyshev radius <= 0)")
        # boundedness: every coordinate direction must have a finite support
        I = np.eye(self.dim)
        self._support(np.vstack([I, -I]))

    @classmethod
    def from_box(cls, lo: np.ndarray, hi: np.ndarray) -> "HPolytope":
        lo, hi = np.asarray(lo, float), np.asarray(hi, float)
        I = np.eye(lo.size)
        return cls(A=np.vstack([I, -I]), b=np.concatenate([hi, -lo]))

    @classmethod
    def outer_from_support(cls, S: ConvexSet, directions: np.ndarray) -> "HPolytope":
        """{x : ηᵀx ≤ h_S(η) for η in directions} ⊇ S (an outer approximation for plots)."""
        D = np.atleast_2d(np.asarray(directions, float))
        return cls(A=D, b=S.support(D))

    def __repr__(self) -> str:
        return f"HPolytope(dim={self.dim}, facets={self.A.shape[0]})"

    def _chebyshev(self) -> tuple[np.ndarray, float]:
        norms = np.linalg.norm(self.A, axis=1)
        res = scipy.optimize.linprog(np.r_[np.zeros(self.dim), -1.0], A_ub=np.c_[self.A, norms],
                                     b_ub=self.b, bounds=[(None, None)] * self.dim + [(0, None)],
                                     method="highs")
        if res.status == 3:
            return np.zeros(self.dim), math.inf  # unbounded radius: caught by the boundedness check
        if res.status != 0:
            return np.zeros(self.dim), -1.0
        return res.x[:-1], float(res.x[-1])

    def _lp(self, eta: np.ndarray):
        res = scipy.optimize.linprog(-eta, A_ub=self.A, b_ub=self.b, bounds=[(None, None)] * self.dim,
                                     method="highs")
        if res.status == 3:
            raise ValueError("HPolytope: unbounded in some direction (add constraints)")
        if res.status != 0:
            raise RuntimeError(f"HPolytope: support LP ended with status {res.status}: {res.message}")
        return res

    def _support(self, D):
        return np.array([-self._lp(eta).fun for eta in D])

    def _support_point(self, D):
        return np.array([self._lp(eta).x for eta in D])

    def _gauge(self, X):
        slack = self.b - self.A @ self.center
        return np.maximum((X - self.center) @ self.A.T / slack, 0.0).max(axis=1)

    def scaled_constraints(self, x, t):
        return [self.A @ (x - self.center) <= t * (self.b - self.A @ self.center)]

    def contains_set(self, other: ConvexSet, tol: float = 1e-9) -> bool:
        """other ⊆ {x : Ax ≤ b} ⇔ h_other(a_i) ≤ b_i for every row (exact for any inner set)."""
        self._check_dim(other)
        h = np.asarray(other.support(self.A), float)
        return bool(np.all(h <= self.b + tol * np.maximum(1.0, np.abs(self.b))))

    def vertices(self) -> np.ndarray:
        """Vertices by half-space intersection (qhull); only up to six dimensions."""
        if self.dim > MAX_VERTEX_DIM:
            raise ValueError(f"HPolytope.vertices: refusing vertex enumeration in {self.dim} dimensions")
        if self.dim == 1:
            I = np.array([[1.0], [-1.0]])
            return np.array([[self.support(I[0])], [-self.support(I[1])]])
        hs = scipy.spatial.HalfspaceIntersection(np.c_[self.A, -self.b], self.center)
        return hs.intersections

    def log_volume(self) -> float:
        if self.dim > MAX_VERTEX_DIM:
            return math.nan
        V = self.vertices()
        if self.dim == 1:
            return float(math.log(V.max() - V.min()))
        return float(math.log(scipy.spatial.ConvexHull(V).volume))

    def linear_map(self, M):
        M = np.atleast_2d(np.asarray(M, float))
        if M.shape == (self.dim, self.dim) and abs(np.linalg.det(M)) > 1e-12:
            return HPolytope(A=self.A @ np.linalg.inv(M), b=self.b)
        return super().linear_map(M)

    def translate(self, t):
        t = np.asarray(t, float)
        return HPolytope(A=self.A, b=self.b + self.A @ t)
