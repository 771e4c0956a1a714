"""Gain co-design: the ancillary K and an RPI ellipsoid jointly, under an input-tightening bound.

Error dynamics e⁺ = (A − BK) e + w, w ∈ W = c + {Gξ : ‖ξ‖∞ ≤ 1} (box or zonotope), and
E = {e : eᵀX⁻¹e ≤ 1}. With the change of variables Y = K X (Kothare, Balakrishnan & Morari,
Automatica 32(10), 1996; Boyd et al., *LMIs in System and Control Theory*, SIAM 1994, §7.2) the
S-procedure RPI condition of ``lmi.py`` (contraction λ, multipliers μ ≥ 0, Σμ ≤ 1 − λ) becomes
linear in (X, Y, μ) for fixed λ:

    [[λX, 0, (AX − BY)ᵀ], [0, D_μ, Gᵀ], [AX − BY, G, X]] ⪰ 0,     Σ μ ≤ 1 − λ,

and the input tightening |K_j e| ≤ f·u_max,j for all e ∈ E (so U ⊖ KE keeps a (1 − f) share
of every channel) is, by a Schur complement of Y_j X⁻¹ Y_jᵀ ≤ (f u_max,j)²,

    [[f² u_max,j², Y_j], [Y_jᵀ, X]] ⪰ 0,   j = 1 … m (the inputs).

Objective: min trace(diag(1/s²) X) = Σ_i (extent_i / s_i)² with s the state-bound half-widths
(the tube measured as a fraction of the state box). λ is line-searched (grid + golden section,
as in ``lmi.py``); coordinates are scaled (states by the covariance-form error size of the LQR
loop, inputs by u_max) before the solve; the solver is CLARABEL and its status is checked.
Every result is proved by ``certificates.exact.check_rpi`` (trust-region subproblem per vertex
of W; a ``Proof``) and, when the check fails by a small amount, repaired by the smallest
inflation of E that passes (``exact.smallest_inflation``, the one repair); otherwise it is
rejected. A fixed K (the LQR marker on the Pareto curve) gives the same program with Y = K X.

Product tubes (``ProductTube``): E = E_1 × … × E_p over a partition of the states and inputs
into blocks, passed as an argument (``joint_blocks(n, m)`` is the single block, the ordinary
ellipsoidal tube); each block is co-designed by its own program and proved per block
(``check_product``).

Precondition: (A, B) stabilisable (checked). With K free there is no ρ² lower limit on λ;
with K fixed, λ must exceed ρ(A − BK)².
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass
from typing import Any

import cvxpy as cp
import numpy as np

from ..sets import Box, ConvexSet, Ellipsoid, Zonotope
from ..synthesis.lqr import is_stabilizable, spectral_radius
from ..ties import argmin_tied, order_tied
from .base import centred_generators, error_scale
from .exact import PROOF_MARGIN, Proof, check_rpi, conjunction, smallest_inflation
from .lmi import _golden

#: Largest number of generators for which the exact check enumerates the 2^m vertices of W.
MAX_EXACT_GENERATORS = 16
LAMBDA_GRID = (0.3, 0.55, 0.75, 0.9, 0.97)


# ------------------------------------------------------------------------------ repair

#: The repair of a co-designed ellipsoid inflates it by at most this factor (a larger shortfall
#: is a failed design, not round-off).
REPAIR_MAX_SCALE = 1.2
#: Relative resolution of the repair's inflation: on the bracket [1, 1.2] the bisection of
#: ``exact.smallest_inflation`` halves 12 times (width 0.2·2⁻¹² ≈ 4.9e-5 ≤ 2⁻¹⁴·t).
REPAIR_REL_TOL = 2.0 ** -14


# ------------------------------------------------------------------------------ the LMI

@dataclass(frozen=True)
class CodesignResult:
    X: np.ndarray
    K: np.ndarray
    lam: float
    objective: float
    status: str
    solves: int
    seconds: float
    f: float
    fixed_gain: bool


class _CodesignProgram:
    """The co-design SDP in scaled coordinates around the Parameter λ (compiled once)."""

    def __init__(self, As, Bs, Gs, f, weights, K_fixed=None):
        n, nu, m = As.shape[0], Bs.shape[1], Gs.shape[1]
        self.lam = cp.Parameter(nonneg=True)
        X = self.X = cp.Variable((n, n), symmetric=True)
        if K_fixed is None:
            Y = self.Y = cp.Variable((nu, n))
        else:
            Y = self.Y = K_fixed @ X
        mu = cp.Variable(m, nonneg=True)
        AXBY = As @ X - Bs @ Y
        M = cp.bmat([[self.lam * X, np.zeros((n, m)), AXBY.T],
                     [np.zeros((m, n)), cp.diag(mu), Gs.T],
                     [AXBY, Gs, X]])
        cons = [0.5 * (M + M.T) >> 0, cp.sum(mu) <= 1 - self.lam, X >> 1e-9 * np.eye(n)]
        if f is not None:
            fv = np.broadcast_to(np.asarray(f, float), (nu,))
            for j in range(nu):
                yj = cp.reshape(Y[j, :], (1, n), order="C")
                Mj = cp.bmat([[np.array([[fv[j] ** 2]]), yj], [yj.T, X]])
                cons.append(0.5 * (Mj + Mj.T) >> 0)
        self.problem = cp.Problem(cp.Minimize(cp.trace(np.diag(weights) @ X)), cons)

    def solve(self, lam: float) -> tuple[str, float]:
        self.lam.value = lam
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver="CLARABEL")
        except cp.SolverError as exc:
            return f"solver_error: {exc}", math.inf
        st = self.problem.status
        if st not in ("optimal", "optimal_inaccurate"):
            return st, math.inf
        return st, float(self.problem.value)


def codesign(A: np.ndarray, B: np.ndarray, W: ConvexSet, f: float | None, u_max: np.ndarray,
             x_scale: np.ndarray, *, K_fixed: np.ndarray | None = None, K_ref: np.ndarray | None = None,
             lam_grid: tuple[float, ...] = LAMBDA_GRID, refine: int = 2) -> CodesignResult:
    """Min Σ(extent_i/x_scale_i)² ellipsoid and gain with |K_j e| ≤ f·u_max,j on E (f None: no bound).

    ``K_fixed``: keep K (Y = K X; the LQR marker), then λ ∈ (ρ(A − BK)², 1). ``K_ref`` (default
    ``K_fixed``, else LQR-free scaling by the open-loop size) sets the coordinate scaling only.
    """

    t0 = time.perf_counter()
    A, B = np.asarray(A, float), np.asarray(B, float)
    if not is_stabilizable(A, B):
        raise ValueError("codesign: (A, B) is not stabilisable; no ancillary gain exists")
    if f is not None and not np.all(np.asarray(f, float) > 0):
        raise ValueError(f"codesign: the input fraction f must be > 0, got {f!r}")
    c, G, norm = centred_generators(W)
    if norm != "inf":
        raise ValueError("codesign: W must be a box or zonotope")
    u_max = np.asarray(u_max, float)
    Kr = K_fixed if K_fixed is not None else K_ref
    sig = error_scale(A - B @ Kr, np.abs(G).sum(axis=1)) if Kr is not None else np.asarray(x_scale, float)
    T, Ti = np.diag(1.0 / sig), np.diag(sig)
    Du, Dui = np.diag(u_max), np.diag(1.0 / u_max)
    As, Bs, Gs = T @ A @ Ti, T @ B @ Du, T @ G
    Ks = None if K_fixed is None else Dui @ K_fixed @ Ti
    weights = (sig / np.asarray(x_scale, float)) ** 2
    prog = _CodesignProgram(As, Bs, Gs, f, weights, Ks)
    lams = list(lam_grid)
    if K_fixed is not None:
        r2 = spectral_radius(A - B @ K_fixed) ** 2
        lams = list(r2 + (1 - r2) * np.array([0.1, 0.3, 0.5, 0.7, 0.9]))
    best = {"val": math.inf}
    solves = 0

    def fval(l):
        nonlocal solves
        solves += 1
        st, v = prog.solve(l)
        if v < best["val"]:
            Xv = np.array(prog.X.value)
            Yv = np.array(prog.Y.value)
            best.update(val=v, lam=l, status=st, X=Xv, Y=Yv)
        return v

    vals = [fval(l) for l in lams]
    k = argmin_tied(vals)
    if not math.isfinite(vals[k]):
        raise RuntimeError("codesign: infeasible on every multiplier of the grid "
                           f"(f = {f}, lambda grid {np.round(lams, 4).tolist()})")
    a = lams[k - 1] if k > 0 else 0.5 * lams[0]
    b = lams[k + 1] if k < len(lams) - 1 else 0.5 * (1 + lams[-1])

    _golden(fval, a, b, refine)
    Xs = 0.5 * (best["X"] + best["X"].T)
    X = Ti @ Xs @ Ti
    K = Du @ (best["Y"] @ np.linalg.inv(Xs)) @ T if K_fixed is None else np.asarray(K_fixed, float)
    return CodesignResult(X=0.5 * (X + X.T), K=K, lam=float(best["lam"]), objective=float(best["val"]),
                          status=str(best["status"]), solves=solves, seconds=time.perf_counter() - t0,
                          f=float(np.max(f)) if f is not None else math.nan, fixed_gain=K_fixed is not None)


# ------------------------------------------------------------------------------ W handling

def reduce_generators(W: ConvexSet, max_generators: int = MAX_EXACT_GENERATORS,
                      scale: np.ndarray | None = None) -> Zonotope | Box:
    """A zonotope ⊇ W with ≤ ``max_generators`` generators (Girard, HSCC 2005): the non-axis
    generators with the smallest ‖g‖₁ − ‖g‖∞ (in ``scale``d coordinates) are replaced by the box
    Σ|g|, merged with the axis-aligned ones. A box is returned unchanged."""
    if isinstance(W, Box):
        return W
    c, G, _ = centred_generators(W)
    n = G.shape[0]
    s = np.ones(n) if scale is None else np.asarray(scale, float)
    Gs = G / s[:, None]
    axis = np.sum(np.abs(Gs) > 1e-14 * np.abs(Gs).max(axis=0, keepdims=True), axis=0) <= 1
    box = np.abs(G[:, axis]).sum(axis=1)
    rest = G[:, ~axis]
    budget = max_generators - n
    if rest.shape[1] > budget:
        crit = np.abs(rest / s[:, None]).sum(axis=0) - np.abs(rest / s[:, None]).max(axis=0)
        order = order_tied(crit)  # equal generators (x, y, z alike) fold in index order, on any machine
        fold = order[: rest.shape[1] - budget]
        box = box + np.abs(rest[:, fold]).sum(axis=1)
        rest = rest[:, np.sort(order[rest.shape[1] - budget:])]
    return Zonotope(c=c, G=np.hstack([np.diag(box)[:, box > 0], rest]))


def add_box(W: ConvexSet, r: np.ndarray) -> ConvexSet:
    """W ⊕ Box(−r, r) as a box (W a box) or a zonotope."""
    r = np.asarray(r, float)
    if isinstance(W, Box):
        return Box.symmetric(W.radius + r, W.center)
    c, G, _ = centred_generators(W)
    keep = r > 0
    return Zonotope(c=c, G=np.hstack([G, np.diag(r)[:, keep]]))


__all__ = ["CodesignResult", "MAX_EXACT_GENERATORS", "REPAIR_MAX_SCALE", "REPAIR_REL_TOL", "add_box",
           "codesign", "reduce_generators"]


# ------------------------------------------------------------------------------ product tubes

#: A partition of the states and inputs into blocks: ((states of block 1, inputs of block 1), …).
Blocks = tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]


def joint_blocks(n: int, m: int) -> Blocks:
    """The single block of all n states and m inputs: the product tube is one ellipsoid."""
    return ((tuple(range(int(n))), tuple(range(int(m)))),)


def _blocks(blocks) -> Blocks:
    return tuple((tuple(int(i) for i in sx), tuple(int(j) for j in su)) for sx, su in blocks)


def _consumption(blocks: Blocks, Qs, K: np.ndarray) -> np.ndarray:
    """max_{e∈E} |K_j e| = Σ_b √(K_jb Q_b K_jbᵀ) over the given blocks (exact for a product)."""
    out = np.zeros(K.shape[0])
    for (sx, _), Q in zip(blocks, Qs):
        Kb = K[:, list(sx)]
        out += np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", Kb, Q, Kb), 0.0))
    return out


@dataclass(frozen=True, eq=False)
class ProductTube(ConvexSet):
    """E = E_1 × … × E_p, E_b = {e_b : e_bᵀ Q_b⁻¹ e_b ≤ 1} on the state blocks, K block-diagonal.

    ``blocks`` partitions the n = K.shape[1] states (and some of the inputs) into blocks; one
    block (``joint_blocks``) is the ordinary ellipsoidal tube. A convex set centred at 0: the
    support is h(η) = Σ_b √(η_bᵀQ_bη_b), the gauge max_b √(e_bᵀQ_b⁻¹e_b) (e ∈ E ⇔ gauge ≤ 1), the
    interval hull is exact per block, and the input consumed, max_{e∈E} |K_j e| =
    Σ_b √(K_jb Q_b K_jbᵀ), is exact for a product. ``exact.check_rpi`` proves it through
    ``rpi_proof`` (``exact_check_product``).
    """

    blocks: Blocks
    Qs: tuple[np.ndarray, ...]
    K: np.ndarray

    def __post_init__(self) -> None:
        blocks = _blocks(self.blocks)
        K = np.atleast_2d(np.asarray(self.K, float))
        n = K.shape[1]
        states = sorted(i for sx, _ in blocks for i in sx)
        if states != list(range(n)):
            raise ValueError(f"ProductTube: the blocks' states must partition range({n}), got {blocks}")
        inputs = [j for _, su in blocks for j in su]
        if len(set(inputs)) != len(inputs) or not all(0 <= j < K.shape[0] for j in inputs):
            raise ValueError(f"ProductTube: the blocks' inputs must be distinct inputs of K, got {blocks}")
        Qs = tuple(np.asarray(Q, float) for Q in self.Qs)
        if len(Qs) != len(blocks) or any(Q.shape != (len(sx), len(sx)) for (sx, _), Q in zip(blocks, Qs)):
            raise ValueError("ProductTube: one shape matrix per block, of the block's size")
        object.__setattr__(self, "blocks", blocks)
        object.__setattr__(self, "Qs", Qs)
        object.__setattr__(self, "K", K)

    @property
    def dim(self) -> int:  # type: ignore[override]
        return int(self.K.shape[1])

    @property
    def center(self) -> np.ndarray:  # type: ignore[override]
        return np.zeros(self.dim)

    def _support(self, D: np.ndarray) -> np.ndarray:
        out = np.zeros(len(D))
        for (sx, _), Q in zip(self.blocks, self.Qs):
            Db = D[:, list(sx)]
            out += np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", Db, Q, Db), 0.0))
        return out

    def _support_point(self, D: np.ndarray) -> np.ndarray:
        P = np.zeros_like(D, dtype=float)
        for (sx, _), Q in zip(self.blocks, self.Qs):
            QD = D[:, list(sx)] @ Q
            h = np.sqrt(np.maximum(np.einsum("ij,ij->i", QD, D[:, list(sx)]), 0.0))
            P[:, list(sx)] = QD / np.where(h > 0, h, 1.0)[:, None]  # η_b = 0: any point, the centre
        return P

    def _gauge(self, X: np.ndarray) -> np.ndarray:
        g = np.zeros(len(X))
        for (sx, _), Q in zip(self.blocks, self.Qs):
            eb = X[:, list(sx)]
            g = np.maximum(g, np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", eb, np.linalg.inv(Q), eb), 0.0)))
        return g

    def scaled_constraints(self, x, t) -> list:
        """‖L_b⁻¹ x_b‖₂ ≤ t per block (Q_b = L_bL_bᵀ): x ∈ tE, jointly convex in (x, t)."""
        cons = []
        for (sx, _), Q in zip(self.blocks, self.Qs):
            Li = np.linalg.inv(np.linalg.cholesky(Q))
            cons.append(cp.norm(Li @ x[list(sx)], 2) <= t)
        return cons

    def extents(self) -> np.ndarray:
        out = np.zeros(self.dim)
        for (sx, _), Q in zip(self.blocks, self.Qs):
            out[list(sx)] = np.sqrt(np.diag(Q))
        return out

    def log_volume(self) -> float:
        """Σ_b log vol(E_b) = Σ_b (½ log det Q_b + log vol of the unit n_b-ball)."""
        total = 0.0
        for (sx, _), Q in zip(self.blocks, self.Qs):
            k = len(sx)
            sign, logdet = np.linalg.slogdet(Q)
            if sign <= 0:
                return -math.inf
            total += 0.5 * logdet + 0.5 * k * math.log(math.pi) - math.lgamma(0.5 * k + 1.0)
        return total

    def consumption(self) -> np.ndarray:
        """max_{e∈E} |K_j e| = Σ_b √(K_jb Q_b K_jbᵀ) per input channel (absolute units; exact for
        a product, the support of K_j over each factor adds)."""
        return _consumption(self.blocks, self.Qs, self.K)

    def scaled(self, s) -> "ProductTube":
        """E_b scaled by s_b about 0 (a number: every block, i.e. the set scaled by s)."""
        s = np.broadcast_to(np.asarray(s, float), (len(self.blocks),))
        if not np.all(s >= 0):
            raise ValueError(f"scaled: factors must be >= 0, got {s!r}")
        return ProductTube(self.blocks, [Q * float(sb) ** 2 for Q, sb in zip(self.Qs, s)], self.K)

    def rpi_proof(self, A_cl: np.ndarray, W: ConvexSet, *, margin: float = PROOF_MARGIN) -> Proof:
        """The exact check of A_cl E ⊕ W ⊆ E (``exact_check_product``), for ``exact.check_rpi``."""
        return exact_check_product(self, A_cl, W, margin=margin)

    def to_json(self) -> dict[str, Any]:
        return {"type": "product of ellipsoids", "center": [0.0] * self.dim,
                "blocks": [{"states": list(sx), "inputs": list(su), "shape": np.asarray(Q).tolist()}
                           for (sx, su), Q in zip(self.blocks, self.Qs)]}


def _merge_parallel(G: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Columns of G with parallel columns summed (same zonotope), zero columns dropped."""
    cols: list[np.ndarray] = []
    for g in G.T:
        if np.max(np.abs(g)) <= tol * max(1e-300, np.max(np.abs(G))):
            continue
        for k, h in enumerate(cols):
            u, v = g / np.linalg.norm(g), h / np.linalg.norm(h)
            if abs(abs(u @ v) - 1.0) < 1e-12:
                cols[k] = h + np.sign(u @ v) * g
                break
        else:
            cols.append(g.copy())
    return np.array(cols).T if cols else np.zeros((G.shape[0], 0))


def block_disturbance(tube: ProductTube, A_cl: np.ndarray, W: ConvexSet, b: int) -> Zonotope:
    """proj_b W ⊕ Box(hull of Σ_{c≠b} A_cl[b, c] E_c): what block b's error sees, exactly bounded.

    The support of A_bc E_c along the unit vector e_i is √(a_iᵀ Q_c a_i) (a_i row i of A_bc), so
    the box is the exact interval hull of the cross-coupling term (sound over-approximation)."""
    c, G, norm = centred_generators(W)
    if norm != "inf":
        raise ValueError("block_disturbance: W must be a box or zonotope")
    sx = list(tube.blocks[b][0])
    hull = np.zeros(len(sx))
    for k, ((sy, _), Q) in enumerate(zip(tube.blocks, tube.Qs)):
        if k == b:
            continue
        Abc = np.asarray(A_cl)[np.ix_(sx, list(sy))]
        if np.any(Abc):
            hull += np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", Abc, Q, Abc), 0.0))
    Gb = G[sx]
    if np.any(hull > 0):
        Gb = np.hstack([Gb, np.diag(hull * (1 + 1e-12))])
    return Zonotope(c=c[sx], G=_merge_parallel(Gb))


def product_witness(tube: ProductTube, A_cl: np.ndarray, W: ConvexSet, b: int, block_witness: dict) -> dict:
    """A candidate witness for the product from block b's: (e ∈ E, w ∈ W, the gauge of A_cl e + w).

    With y₀ = A_bb e_b + w_b the block's witness successor (w_b a point of its disturbance, hull
    included) and a = Q_b⁻¹y₀ the normal of E_b's level set there, e keeps e_b and takes on each
    other block c the point of E_c maximising aᵀA_bc e_c, and w is the point of W maximising
    a·w_b; the gauge is convex, so without coupling (one block) the successor's gauge is at least
    the block witness's. It is a refutation only if its ``value`` exceeds 1 + margin, which the
    caller checks (evaluated here at the point, not bounded).
    """
    A = np.asarray(A_cl, float)
    n = tube.dim
    sb = list(tube.blocks[b][0])
    eb = np.asarray(block_witness["e"], float)
    y0 = A[np.ix_(sb, sb)] @ eb + np.asarray(block_witness["w"], float)
    a = np.linalg.solve(tube.Qs[b], y0)
    e = np.zeros(n)
    e[sb] = eb
    for c, ((sc, _), Q) in enumerate(zip(tube.blocks, tube.Qs)):
        if c == b:
            continue
        d = A[np.ix_(sb, list(sc))].T @ a
        h = math.sqrt(max(float(d @ Q @ d), 0.0))
        if h > 0:
            e[list(sc)] = Q @ d / h
    ge = float(tube.gauge(e))
    if ge > 1.0:  # e_b from the block's float witness may sit outside E_b by round-off
        e = e / ge
    eta = np.zeros(n)
    eta[sb] = a
    w = np.asarray(W.support_point(eta), float).reshape(n)
    return {"e": e, "w": w, "value": float(tube.gauge(A @ e + w)), "part": int(b)}


def exact_check_product(tube: ProductTube, A_cl: np.ndarray, W: ConvexSet, *,
                        margin: float = PROOF_MARGIN) -> Proof:
    """E = ΠE_b is RPI for e⁺ = A_cl e + w iff every block's successor stays in E_b; block b's
    successor is A_bb e_b + Σ_c A_bc e_c + w_b ∈ A_bb E_b ⊕ hull(Σ A_bc E_c) ⊕ proj_b W, and
    ``exact.check_rpi`` of that (sufficient) inclusion is run per block (``Proof.parts``).

    ``proved`` iff every block is proved. A refuted block refutes the product only through a
    witness of the product (``product_witness``: a point e ∈ E and w ∈ W whose successor leaves E
    by more than the margin); otherwise the verdict is ``undecided``. ``growth`` is the largest
    block growth.
    """
    A = np.asarray(A_cl, float)
    parts = []
    for b, ((sx, _), Q) in enumerate(zip(tube.blocks, tube.Qs)):
        Wb = block_disturbance(tube, A, W, b)
        parts.append(check_rpi(Ellipsoid(Q=Q), A[np.ix_(list(sx), list(sx))], Wb, margin=margin))
    witness = None
    margin_used = max(p.margin for p in parts)  # the conjunction's margin
    for b, p in enumerate(parts):
        if p.refuted and p.witness is not None:
            cand = product_witness(tube, A, W, b, p.witness)
            if cand["value"] > 1.0 + margin_used:
                witness = cand
                break
    return conjunction(parts, "product of ellipsoids: per-block exact check A_bb E_b ⊕ "
                              "hull(Σ_c≠b A_bc E_c) ⊕ proj_b W ⊆ E_b", necessary=False, witness=witness,
                       reference="per-block trust-region check (certificates.exact.check_rpi)",
                       details={"blocks": [list(sx) for sx, _ in tube.blocks]})


def repair_product(tube: ProductTube, A_cl: np.ndarray, W: ConvexSet, *, max_scale: float = REPAIR_MAX_SCALE,
                   rounds: int = 3) -> tuple[ProductTube | None, Proof, np.ndarray]:
    """Per-block smallest inflation t_b ≤ ``max_scale`` (``exact.smallest_inflation``) against the
    block's disturbance, repeated because inflating E_c enlarges the coupling seen by the others;
    (None, proof, scales) if it fails."""
    s = np.ones(len(tube.blocks))
    cur = tube
    A = np.asarray(A_cl, float)
    for _ in range(rounds):
        chk = exact_check_product(cur, A, W)
        if chk.proved:
            return cur, chk, s
        for b, ((sx, _), Q) in enumerate(zip(cur.blocks, cur.Qs)):
            if chk.parts[b].proved:
                continue
            fixed = smallest_inflation(Ellipsoid(Q=Q), A[np.ix_(list(sx), list(sx))],
                                       block_disturbance(cur, A, W, b), t_max=max_scale, rel_tol=REPAIR_REL_TOL)
            if fixed is None:
                return None, chk, s
            s[b] *= fixed[0] * (1 + 1e-6)
        cur = tube.scaled(s)
    chk = exact_check_product(cur, A, W)
    return (cur if chk.proved else None), chk, s


def codesign_product(A: np.ndarray, B: np.ndarray, W: ConvexSet, f, u_max: np.ndarray, x_scale: np.ndarray, *,
                     blocks: Blocks, K_fixed: np.ndarray | None = None, K_ref: np.ndarray | None = None,
                     **kw) -> tuple[ProductTube, list[CodesignResult]]:
    """``codesign`` per block (A_bb, B_b, proj_b W ⊕ hull of the coupling at the bound f), K block-diagonal.

    ``blocks``: the partition of the states and inputs (``joint_blocks(n, m)``: one block). The
    coupling A_bc − B_b K_c (c ≠ b; through B alone when A is block-diagonal in the partition)
    is bounded in the design by |K_c e_c| ≤ f u_max (the input bound), i.e. the box
    Σ_c |B_b,c| f u_max,c added to block b's W — or, for inputs of blocks designed earlier in
    ``blocks``, the exact Σ_c |B_b,c| max_E|K_c e|; the proof (``exact_check_product``) uses the
    exact hull of the closed-loop coupling. Identical blocks (same A_bb, B_b, W_b, f) are solved once.
    """
    A, B = np.asarray(A, float), np.asarray(B, float)
    blocks = _blocks(blocks)
    nu = B.shape[1]
    fv = None if f is None else np.broadcast_to(np.asarray(f, float), (nu,))
    c, G, norm = centred_generators(W)
    Kfull = np.zeros((nu, A.shape[0]))
    Qs, results, cache = [], [], {}
    for sx, su in blocks:
        sx, su = list(sx), list(su)
        other = [j for j in range(nu) if j not in su]
        Gb = G[sx]
        if fv is not None and other:
            # coupling through inputs of blocks designed before: exact hull of B_b,j K_j E (known);
            # of blocks not yet designed: the bound |K_j e| <= f_j u_max,j
            done = [j for j in other if np.any(Kfull[j])]
            todo = [j for j in other if j not in done]
            cpl = np.abs(B[np.ix_(sx, todo)]) @ (fv[todo] * np.asarray(u_max, float)[todo]) if todo else 0.0
            if done:
                cons = _consumption(blocks[:len(Qs)], Qs, Kfull)
                cpl = cpl + np.abs(B[np.ix_(sx, done)]) @ cons[done]
            if np.any(np.asarray(cpl) > 0):
                Gb = np.hstack([Gb, np.diag(np.broadcast_to(cpl, (len(sx),)))])
        Gb = _merge_parallel(Gb)
        Wb = Zonotope(c=np.zeros(len(sx)), G=Gb)
        Ab, Bb = A[np.ix_(sx, sx)], B[np.ix_(sx, su)]
        Kf = None if K_fixed is None else np.asarray(K_fixed, float)[np.ix_(su, sx)]
        Kr = None if K_ref is None else np.asarray(K_ref, float)[np.ix_(su, sx)]
        key = (Ab.tobytes(), Bb.tobytes(), np.round(Gb, 15).tobytes(), None if fv is None else fv[su].tobytes(),
               None if Kf is None else Kf.tobytes())
        if key not in cache:
            cache[key] = codesign(Ab, Bb, Wb, None if fv is None else fv[su], np.asarray(u_max, float)[su],
                                  np.asarray(x_scale, float)[sx], K_fixed=Kf, K_ref=Kr if Kf is None else Kf, **kw)
        res = cache[key]
        results.append(res)
        Qs.append(res.X)
        Kfull[np.ix_(su, sx)] = res.K
    return ProductTube(blocks, Qs, Kfull), results


__all__ += ["Blocks", "ProductTube", "block_disturbance", "codesign_product", "exact_check_product",
            "joint_blocks", "product_witness", "repair_product"]
