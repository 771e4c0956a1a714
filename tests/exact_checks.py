"""Independent checks shared by the tests (not a test module), written without
``workbench.certificates.exact``'s algorithms: the facet test of a 2-D zonotope in rational
arithmetic; one-step ellipsoid growth bounded by the Lagrangian dual of the trust-region problem
(np.linalg and scipy's scalar minimiser, no eigen-decomposition or secular equation); α°(s) of a box
by its vertices; and the check every proved certificate of a family must pass."""

from __future__ import annotations

from fractions import Fraction as Fr

import numpy as np
import scipy.optimize

from workbench.certificates.exact import polytope_vertices
from workbench.sets import Box, Ellipsoid, Zonotope


def exact_facet_excess_2d(Z: Zonotope, A: np.ndarray, W: Box) -> Fr:
    """max over the facet normals a of a 2-D zonotope Z (a ⊥ a generator, exact rationals) of
    h_{AZ ⊕ W}(a) − h_Z(a), in fractions.Fraction: ≤ 0 iff A Z ⊕ W ⊆ Z (facet test, exact)."""
    c = [Fr(x) for x in Z.center]
    G = [(Fr(g[0]), Fr(g[1])) for g in Z.G.T if np.any(g)]
    Af = [[Fr(x) for x in row] for row in np.asarray(A, float)]
    wc, wr = [Fr(x) for x in W.center], [Fr(x) for x in W.radius]

    def h(a):
        return a[0] * c[0] + a[1] * c[1] + sum(abs(a[0] * g[0] + a[1] * g[1]) for g in G)

    worst = None
    for g in G:
        for sg in (1, -1):
            a = (-sg * g[1], sg * g[0])
            Ata = (Af[0][0] * a[0] + Af[1][0] * a[1], Af[0][1] * a[0] + Af[1][1] * a[1])
            ex = h(Ata) + a[0] * wc[0] + a[1] * wc[1] + abs(a[0]) * wr[0] + abs(a[1]) * wr[1] - h(a)
            worst = ex if worst is None else max(worst, ex)
    return worst


# --------------------------------------------------------------------------- ellipsoid growth
def dual_gauge2(M: np.ndarray, b: np.ndarray) -> float:
    """max_{‖z‖≤1} ‖Mz + b‖² by the Lagrangian dual, minimised numerically (an upper bound)."""
    H, g = M.T @ M, M.T @ b
    hmax = float(np.linalg.norm(H, 2))
    n = len(b)

    def phi(t):
        lam = hmax * (1 + np.exp(t)) + 1e-300
        try:  # λI − H must be positive definite for the dual bound to hold
            C = np.linalg.cholesky(lam * np.eye(n) - H)
        except np.linalg.LinAlgError:
            return np.inf
        y = np.linalg.solve(C, g)
        return lam + b @ b + y @ y

    res = scipy.optimize.minimize_scalar(phi, bounds=(-25.0, 5.0), method="bounded",
                                         options={"xatol": 1e-12})
    return float(min(res.fun, phi(-25.0)))


def dual_gauge2_grid(M: np.ndarray, B: np.ndarray, points: int = 80) -> np.ndarray:
    """The same dual bound for every column b of B at once, minimised over a grid of λ only
    (each value is an upper bound on its own, the grid minimum too): one Cholesky factor of
    λI − H per grid point serves every column."""
    H = M.T @ M
    hmax = float(np.linalg.norm(H, 2))
    n = H.shape[0]
    G = M.T @ B
    best = np.full(B.shape[1], np.inf)
    for t in np.linspace(-25.0, 5.0, points):
        lam = hmax * (1 + np.exp(t)) + 1e-300
        try:
            C = np.linalg.cholesky(lam * np.eye(n) - H)
        except np.linalg.LinAlgError:
            continue
        Y = np.linalg.solve(C, G)
        best = np.minimum(best, lam + np.einsum("ij,ij->j", B, B) + np.einsum("ij,ij->j", Y, Y))
    return best


def independent_ellipsoid_growth(E: Ellipsoid, A: np.ndarray, V: np.ndarray) -> float:
    """An upper bound of max_{w ∈ V} max_{η∈E} gauge_E(Aη + w): the grid bound for every
    vertex, refined by the scalar minimiser (``dual_gauge2``) where the grid leaves it above 1,
    largest first, until one stays above 1 (every value is an upper bound, so the maximum is
    one too: ≤ 1 proves invariance, and > 1 follows whenever the set is not invariant)."""
    L = np.linalg.cholesky(E.Q)
    M = np.linalg.solve(L, A @ L)
    B = np.linalg.solve(L, (V + A @ E.center - E.center).T)
    bound = dual_gauge2_grid(M, B)
    for j in np.argsort(-bound):
        if bound[j] <= 1.0:
            break
        bound[j] = min(bound[j], dual_gauge2(M, B[:, j]))
        if bound[j] > 1.0:
            break
    return float(np.sqrt(bound.max()))


def ellipsoid_growth_bounds(Q: np.ndarray, A: np.ndarray, vertices: np.ndarray) -> tuple[float, float]:
    """(upper, lower) of max_{e∈E, w} ‖L⁻¹(Ae + w)‖, E = {eᵀQ⁻¹e ≤ 1} = {Lz : ‖z‖ ≤ 1}, Q = LLᵀ.

    Per vertex: the dual min_{λ > λ_max(MᵀM)} λ + ‖b‖² + gᵀ(λI − MᵀM)⁻¹g (scipy bounded scalar
    minimisation, np.linalg.solve), M = L⁻¹AL, b = L⁻¹w, g = Mᵀb; primal lower bound by the
    stationary point pushed to the sphere and random unit points.
    """
    L = np.linalg.cholesky(Q)
    M = np.linalg.solve(L, A @ L)
    H = M.T @ M
    lmax = np.linalg.eigvalsh(H).max()
    rng = np.random.default_rng(0)
    up, lo = 0.0, 0.0
    for w in vertices:
        b = np.linalg.solve(L, w)
        g = M.T @ b

        def dual(t):
            lam = lmax + np.exp(t)
            return lam + b @ b + g @ np.linalg.solve(lam * np.eye(len(g)) - H, g)

        r = scipy.optimize.minimize_scalar(dual, bounds=(-30, np.log(np.linalg.norm(g) + 1.0) + 1), method="bounded",
                                           options={"xatol": 1e-12})
        up = max(up, float(r.fun))
        lam = lmax + np.exp(r.x)
        z = np.linalg.solve(lam * np.eye(len(g)) - H, g)
        z /= max(np.linalg.norm(z), 1e-300)
        Z = np.vstack([z, rng.standard_normal((20, len(g)))])
        Z /= np.linalg.norm(Z, axis=1, keepdims=True)
        lo = max(lo, float(np.max(np.sum((Z @ M.T + b) ** 2, axis=1))))
    return float(np.sqrt(up)), float(np.sqrt(lo))


# --------------------------------------------------------------------------- mRPI α and proved sets
def brute_alpha(A: np.ndarray, s: int, r: np.ndarray, absorb: np.ndarray | None = None) -> float:
    """max over the vertices v of the box W = {|w| ≤ r} of ‖Aˢv ./ absorb‖∞ (absorb = r: α°(s))."""
    V = polytope_vertices(Box.symmetric(r))
    return float(np.max(np.abs(V @ np.linalg.matrix_power(A, s).T) / (r if absorb is None else absorb)))

def check_proved_certificate(cert, name: str, A: np.ndarray, W, tag) -> bool:
    """Assert a proved certificate independently: an ellipsoid has growth ≤ 1 (and > 1 when 2 %
    smaller, so the bound can fail); an mRPI has α°(s) < α < 1. True if one of them applied."""
    V = polytope_vertices(W)
    if isinstance(cert.set, Ellipsoid) and V is not None:
        assert independent_ellipsoid_growth(cert.set, A, V) <= 1.0, tag
        # the bound can fail: 2 % smaller, the set is no longer invariant, and it says so
        small = Ellipsoid(Q=0.98 ** 2 * cert.set.Q, c=cert.set.center)
        assert independent_ellipsoid_growth(small, A, V) > 1.0, tag
        return True
    if name == "mrpi-eps" and isinstance(W, Box):
        s, alpha, lift = cert.params["s"], cert.params["alpha"], cert.params["lift"]
        if lift is None:
            assert brute_alpha(A, s, W.radius) < alpha < 1, tag
        else:  # W ⊕ δB with the absorbing box δB inside it
            lift = np.asarray(lift)
            assert brute_alpha(A, s, W.radius + lift, lift) < alpha < 1, tag
        return True
    return False
