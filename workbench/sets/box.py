"""Axis-aligned box {x : lo ≤ x ≤ hi} = c ⊕ diag(r)·B∞, with closed forms throughout.

h(η) = ηᵀc + Σ r_i|η_i|;  γ(x) = max_i |x_i − c_i| / r_i;  log vol = Σ log 2r_i.
"""

from __future__ import annotations

import math

import numpy as np

from .base import ConvexSet, _sampling_args, frozen
from .zonotope import Zonotope


class Box(ConvexSet):
    """{x : lo ≤ x ≤ hi} (keyword-only: ``Box(lo=…, hi=…)`` or ``Box.symmetric(r, center=…)``)."""

    def __init__(self, *, lo: np.ndarray, hi: np.ndarray):
        lo = np.atleast_1d(np.asarray(lo, dtype=float))
        hi = np.atleast_1d(np.asarray(hi, dtype=float))
        if lo.shape != hi.shape or lo.ndim != 1:
            raise ValueError(f"Box: lo and hi must be vectors of one length, got {lo.shape}, {hi.shape}")
        if lo.size == 0:
            raise ValueError("Box: lo and hi are empty; a box needs dimension >= 1")
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ValueError("Box: lo and hi must be finite")
        if np.any(hi < lo):
            i = int(np.argmax(hi < lo))
            raise ValueError(f"Box: empty, lo[{i}] = {lo[i]:g} > hi[{i}] = {hi[i]:g}")
        self.lo, self.hi, self.dim = frozen(lo), frozen(hi), lo.size
        self.center = frozen(0.5 * (lo + hi))
        self.radius = frozen(0.5 * (hi - lo))

    @classmethod
    def symmetric(cls, radius: np.ndarray, center: np.ndarray | None = None) -> "Box":
        """c ± r (r ≥ 0 per coordinate, or a scalar with ``center`` giving the dimension)."""
        if center is None and np.size(radius) == 0:
            raise ValueError("Box.symmetric: radius is empty; a box needs dimension >= 1")
        c = np.zeros(np.size(radius)) if center is None else np.asarray(center, float).reshape(-1)
        r = np.broadcast_to(np.asarray(radius, float), c.shape)
        if np.any(r < 0):
            raise ValueError("Box.symmetric: radius must be >= 0 in every coordinate")
        return cls(lo=c - r, hi=c + r)

    def __repr__(self) -> str:
        return f"Box(dim={self.dim}, radius={np.array2string(self.radius, precision=4)})"

    def _support(self, D):
        return D @ self.center + np.abs(D) @ self.radius

    def _support_point(self, D):
        return self.center + np.sign(D) * self.radius

    def _gauge(self, X):
        d = np.abs(X - self.center)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(self.radius > 0, d / np.where(self.radius > 0, self.radius, 1.0),
                             np.where(d > 0, np.inf, 0.0))
        return ratio.max(axis=1)

    def scaled_constraints(self, x, t):
        return [x - self.center <= t * self.radius, x - self.center >= -t * self.radius]

    def extents(self):
        return self.radius.copy()

    def log_volume(self) -> float:
        return float(np.sum(np.log(2.0 * self.radius))) if np.all(self.radius > 0) else -math.inf

    def contains_set(self, other: ConvexSet, tol: float = 1e-9) -> bool:
        """other ⊆ self ⇔ its interval hull lies in [lo, hi] (exact for any set with a support)."""
        self._check_dim(other)
        lo, hi = other.interval_hull()
        slack = tol * np.maximum(1.0, np.abs(self.hi - self.lo))
        return bool(np.all(lo >= self.lo - slack) and np.all(hi <= self.hi + slack))

    def pontryagin_difference(self, other: ConvexSet) -> "Box":
        """self ⊖ other = {x : x + other ⊆ self} = [lo + h_other(−e_i), hi − h_other(e_i)].

        Exact for any set with a support function; raises ValueError when the result is empty.
        """
        self._check_dim(other)
        I = np.eye(self.dim)
        lo, hi = self.lo + np.asarray(other.support(-I)), self.hi - np.asarray(other.support(I))
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            raise ValueError(f"pontryagin_difference: empty in coordinate {int(bad[0])} (the subtracted "
                             f"set is wider than the box there)")
        return Box(lo=lo, hi=np.maximum(hi, lo))

    def sample(self, n: int, rng=None, mode: str = "uniform") -> np.ndarray:
        """n points c + r·ξ: ξ ~ U[−1, 1]^dim ('uniform': uniform in the box), ξ ∈ {±1}^dim
        ('extreme': a random vertex); ``ConvexSet.sample``'s rule."""
        rng, n = _sampling_args(self, n, rng, mode)
        xi = (rng.choice([-1.0, 1.0], (n, self.dim)) if mode == "extreme"
              else rng.uniform(-1.0, 1.0, (n, self.dim)))
        return self.center + self.radius * xi

    def vertices(self) -> np.ndarray:
        """All 2ⁿ vertices; only for n ≤ 10 (plots and small tests)."""
        if self.dim > 10:
            raise ValueError(f"Box.vertices: refusing to enumerate 2^{self.dim} vertices; use support()")
        signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * self.dim, indexing="ij")).reshape(self.dim, -1).T
        return self.center + signs * self.radius

    def as_zonotope(self) -> Zonotope:
        return Zonotope.from_box(self)

    def linear_map(self, M):
        return Zonotope.from_box(self).linear_map(M)

    def minkowski_sum(self, other):
        self._check_dim(other)
        if isinstance(other, Box):
            return Box(lo=self.lo + other.lo, hi=self.hi + other.hi)
        if isinstance(other, Zonotope):
            return Zonotope.from_box(self).minkowski_sum(other)
        return super().minkowski_sum(other)

    def scaled(self, factor):
        if not factor >= 0:
            raise ValueError(f"scaled: factor must be >= 0, got {factor!r}")
        return Box.symmetric(factor * self.radius, self.center)

    def translate(self, t):
        t = np.asarray(t, float)
        return Box(lo=self.lo + t, hi=self.hi + t)
