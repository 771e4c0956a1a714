"""Ellipsoid E(c, Q) = {x : (x − c)ᵀ Q⁻¹ (x − c) ≤ 1} = {c + L u : ‖u‖₂ ≤ 1}, Q = L Lᵀ ⪰ 0.

h(η) = ηᵀc + √(ηᵀQη);  γ(x) = ‖L⁻¹(x − c)‖₂;  semi-axes √λ_i(Q);
log vol = log vol(B₂ⁿ) + ½ log det Q. Degenerate Q (rank < n) is allowed: the set is flat.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import scipy.special

from .base import ConvexSet, _sampling_args, frozen
from .box import Box
from .trust_region import trust_region_max
from .zonotope import Zonotope


def _factor(Q: np.ndarray) -> np.ndarray:
    """A square root L with Q = L Lᵀ (eigen-based, works for semidefinite Q)."""
    lam, V = np.linalg.eigh(Q)
    return V * np.sqrt(np.clip(lam, 0.0, None))


class Ellipsoid(ConvexSet):
    """{x : (x − c)ᵀ Q⁻¹ (x − c) ≤ 1} (keyword-only: ``Ellipsoid(c=…, Q=…)``; c defaults to 0)."""

    def __init__(self, *, Q: np.ndarray, c: np.ndarray | None = None, rtol: float = 1e-12):
        Q = np.atleast_2d(np.asarray(Q, dtype=float))
        if Q.ndim != 2 or Q.shape[0] != Q.shape[1]:
            raise ValueError(f"Ellipsoid: Q must be a square matrix, got shape {Q.shape}")
        if not np.all(np.isfinite(Q)):
            raise ValueError("Ellipsoid: Q must be finite")
        scale = max(1.0, float(np.abs(Q).max()))
        if not np.allclose(Q, Q.T, rtol=1e-9, atol=1e-12 * scale):
            raise ValueError("Ellipsoid: Q must be symmetric")
        Q = 0.5 * (Q + Q.T)
        lam = np.linalg.eigvalsh(Q)
        if lam.min() < -1e-9 * max(lam.max(), 1e-300):
            raise ValueError(f"Ellipsoid: Q must be positive semidefinite, min eigenvalue {lam.min():.3e}")
        n = Q.shape[0]
        self.Q, self.dim = frozen(Q), n
        self.center = frozen(np.zeros(n) if c is None else np.asarray(c, float).reshape(n))
        self.rank = int(np.sum(lam > rtol * max(lam.max(), 1e-300)))

    @functools.cached_property
    def L(self) -> np.ndarray:
        """A square root of Q (Q = L Lᵀ, eigen-based), formed on first use: an mRPI set of an
        ellipsoidal W is a sum of hundreds of ellipsoids whose factors are rarely needed."""
        return frozen(_factor(self.Q))

    def __repr__(self) -> str:
        return f"Ellipsoid(dim={self.dim}, semi_axes={np.array2string(self.semi_axes(), precision=4)})"

    def semi_axes(self) -> np.ndarray:
        """√λ_i(Q), ascending."""
        return np.sqrt(np.clip(np.linalg.eigvalsh(self.Q), 0.0, None))

    def _support(self, D):
        return D @ self.center + np.sqrt(np.maximum(np.einsum("ki,ij,kj->k", D, self.Q, D), 0.0))

    def _support_point(self, D):
        QD = D @ self.Q
        nrm = np.sqrt(np.maximum(np.einsum("ki,ki->k", QD, D), 0.0))
        return self.center + QD / np.where(nrm > 0, nrm, 1.0)[:, None]

    def _gauge(self, X):
        d = X - self.center
        if self.rank == self.dim:
            Lc = np.linalg.cholesky(self.Q)
            u = np.linalg.solve(Lc, d.T)
            return np.sqrt(np.einsum("ik,ik->k", u, u))
        # flat ellipsoid: least-squares coordinates, infinite off its affine hull
        u, *_ = np.linalg.lstsq(self.L, d.T, rcond=None)
        off = np.linalg.norm(self.L @ u - d.T, axis=0)
        g = np.linalg.norm(u, axis=0)
        return np.where(off <= 1e-9 * (1.0 + np.linalg.norm(d, axis=1)), g, np.inf)

    def scaled_constraints(self, x, t):
        import cvxpy as cp  # only where a program is built

        u = cp.Variable(self.dim)
        return [x - self.center == self.L @ u, cp.norm(u, 2) <= t]

    def extents(self):
        return np.sqrt(np.clip(np.diag(self.Q), 0.0, None))

    def log_volume(self) -> float:
        if self.rank < self.dim:
            return -math.inf
        n = self.dim
        log_ball = 0.5 * n * math.log(math.pi) - scipy.special.gammaln(0.5 * n + 1.0)
        return float(log_ball + 0.5 * np.linalg.slogdet(self.Q)[1])

    def linear_map(self, M):
        M = np.atleast_2d(np.asarray(M, float))
        if M.shape[1] != self.dim:
            raise ValueError(f"linear_map: M must have {self.dim} columns, got shape {M.shape}")
        return Ellipsoid(c=M @ self.center, Q=M @ self.Q @ M.T)

    def scaled(self, factor):
        if not factor >= 0:
            raise ValueError(f"scaled: factor must be >= 0, got {factor!r}")
        return Ellipsoid(c=self.center, Q=factor**2 * self.Q)

    def translate(self, t):
        return Ellipsoid(c=self.center + np.asarray(t, float), Q=self.Q)

    def contains_set(self, other: ConvexSet, tol: float = 1e-9) -> bool:
        """other ⊆ E: ellipsoids exactly (``contains_ellipsoid``); boxes and zonotopes with at most
        2¹⁶ sign vectors by the gauge of their vertices (convex, so the maximum is at a vertex)."""
        self._check_dim(other)
        if isinstance(other, Ellipsoid):
            return self.contains_ellipsoid(other, tol)
        if isinstance(other, (Box, Zonotope)):
            G = np.diag(other.radius) if isinstance(other, Box) else other.G
            G = G[:, np.linalg.norm(G, axis=0) > 0]
            if 2 ** G.shape[1] > 2**16:
                raise NotImplementedError(f"contains_set: {G.shape[1]} generators are too many to enumerate")
            Z = Zonotope(G=G, c=other.center)
            return bool(np.all(self.gauge(Z.vertices_of_generators(max_vertices=2**16)) <= 1.0 + tol))
        return super().contains_set(other, tol)

    def sample(self, n: int, rng=None, mode: str = "uniform") -> np.ndarray:
        """n points c + L z: z uniform in the unit ball ('uniform': uniform in the ellipsoid) or
        on the unit sphere ('extreme'); per point a normal draw, then (uniform) its radius."""
        rng, n = _sampling_args(self, n, rng, mode)
        out = np.empty((n, self.dim))
        for i in range(n):  # the draws of each point in turn: a seed gives the same i-th point for any n
            z = rng.standard_normal(self.dim)
            z /= max(np.linalg.norm(z), 1e-300)
            if mode != "extreme":
                z *= rng.uniform() ** (1.0 / self.dim)
            out[i] = self.center + self.L @ z
        return out

    def contains_ellipsoid(self, other: "Ellipsoid", tol: float = 1e-9) -> bool:
        """E(c₂, Q₂) ⊆ E(c₁, Q₁), exactly: max_{‖u‖≤1} ‖L₁⁻¹(c₂ − c₁) + L₁⁻¹L₂u‖₂ ≤ 1.

        The maximisation is a trust-region subproblem solved in closed form up to a scalar
        secular equation (``_max_norm_affine_ball``); Q₁ must be full rank.
        """
        self._check_dim(other)
        if self.rank < self.dim:
            raise ValueError("contains_ellipsoid: the outer ellipsoid must be full-dimensional")
        Lc = np.linalg.cholesky(self.Q)
        M = np.linalg.solve(Lc, other.L)
        d = np.linalg.solve(Lc, other.center - self.center)
        return _max_norm_affine_ball(M, d) <= 1.0 + tol


def _max_norm_affine_ball(M: np.ndarray, d: np.ndarray) -> float:
    """max_{‖u‖₂≤1} ‖d + M u‖₂ (a trust-region subproblem; ``trust_region.trust_region_max``)."""
    if M.size == 0:
        return float(np.linalg.norm(d))
    val, _, _ = trust_region_max(M.T @ M, (M.T @ d)[:, None], np.array([d @ d]))
    return float(math.sqrt(max(float(val[0]), 0.0)))
