"""Co-design points pass an exact RPI check implemented here, independently of the library.

For E = {c + Lz : ‖z‖ ≤ 1} and a vertex w of W, the successor gauge² is max_{‖z‖≤1} ‖Mz + b‖²
with M = L⁻¹A L, b = L⁻¹(A c + w − c); its Lagrange dual (exact by the S-lemma) is the 1-D
minimisation over λ > λ_max(MᵀM) of λ + ‖b‖² + gᵀ(λI − MᵀM)⁻¹g, g = Mᵀb (np.linalg.solve,
scipy.optimize.minimize_scalar); a feasible z gives the primal lower bound.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from workbench.certificates.codesign import add_box, codesign, reduce_generators
from workbench.certificates.exact import check_rpi
from workbench.sets import Box, Ellipsoid, Zonotope


def _dual(M, b):
    H = M.T @ M
    g = M.T @ b
    top = np.linalg.eigvalsh(H)[-1]
    n = len(b)

    def f(t):  # λ = top + e^t
        lam = top + np.exp(t)
        return lam + b @ b + g @ np.linalg.solve(lam * np.eye(n) - H, g)

    res = scipy.optimize.minimize_scalar(f, bounds=(-30.0, np.log(1.0 + 2 * np.linalg.norm(g) + top)),
                                         method="bounded", options={"xatol": 1e-12})
    lam = top + np.exp(res.x)
    z = np.linalg.solve(lam * np.eye(n) - H, g)
    z = z / max(1.0, np.linalg.norm(z))
    return float(res.fun), float(np.sum((M @ z + b) ** 2))


def independent_growth(E: Ellipsoid, A: np.ndarray, W) -> tuple[float, float]:
    """(upper, lower) on γ = max gauge_E(A e + w) over e ∈ E, w ∈ vertices(W)."""
    L = np.linalg.cholesky(E.Q)
    M = np.linalg.solve(L, A @ L)
    if isinstance(W, Box):
        c, G = W.center, np.diag(W.radius)
    else:
        c, G = W.center, W.G
    m = G.shape[1]
    up = low = 0.0
    for k in range(2 ** m):
        xi = np.array([1.0 if (k >> i) & 1 else -1.0 for i in range(m)])
        b = np.linalg.solve(L, A @ E.center + c + G @ xi - E.center)
        u, l = _dual(M, b)
        up, low = max(up, u), max(low, l)
    return float(np.sqrt(up)), float(np.sqrt(low))


def _system():
    # a small double-integrator pair (position, velocity) × 2 axes, Ts = 1
    A1 = np.array([[1.0, 1.0], [0.0, 1.0]])
    A = np.kron(np.eye(2), A1)
    B = np.kron(np.eye(2), np.array([[0.5], [1.0]]))
    return A, B


@pytest.mark.parametrize("f", [0.3, 0.6, 1.0])
def test_every_codesign_point_marked_proved_passes_the_independent_exact_check(f):
    A, B = _system()
    W = Zonotope(G=np.array([[0.01, 0.0, 0.02], [0.02, 0.0, 0.01], [0.0, 0.01, 0.0], [0.0, 0.02, 0.01]]))
    res = codesign(A, B, W, f, np.array([1.0, 1.0]), np.array([5.0, 1.0, 5.0, 1.0]),
                   K_ref=np.array([[0.4, 1.0, 0, 0], [0, 0, 0.4, 1.0]]))
    E = Ellipsoid(Q=res.X)
    A_cl = A - B @ res.K
    mine = check_rpi(E, A_cl, W)
    up, low = independent_growth(E, A_cl, W)
    assert low <= up + 1e-9
    if mine.proved:
        assert up <= 1.0 + 1e-7
    # the two checks agree on the growth
    assert mine.growth == pytest.approx(up, rel=1e-5, abs=1e-7)
    # the input bound holds on E: max_e |K_j e| = √(K_j X K_jᵀ) ≤ f u_max
    assert np.all(np.sqrt(np.einsum("ij,jk,ik->i", res.K, res.X, res.K)) <= f * (1 + 1e-6))


def test_a_shrunk_ellipsoid_is_refuted_by_both_checks():
    A, B = _system()
    W = Box.symmetric(np.array([0.01, 0.02, 0.01, 0.02]))
    res = codesign(A, B, W, 0.5, np.array([1.0, 1.0]), np.array([5.0, 1.0, 5.0, 1.0]),
                   K_ref=np.array([[0.4, 1.0, 0, 0], [0, 0, 0.4, 1.0]]))
    E = Ellipsoid(Q=0.8 ** 2 * res.X)
    A_cl = A - B @ res.K
    up, low = independent_growth(E, A_cl, W)
    assert low > 1.0
    assert check_rpi(E, A_cl, W).refuted


def test_generator_reduction_contains_the_original_and_add_box():
    rng = np.random.default_rng(1)
    Z = Zonotope(G=rng.standard_normal((4, 20)))
    R = reduce_generators(Z, max_generators=8)
    assert R.G.shape[1] <= 8
    D = rng.standard_normal((200, 4))
    assert np.all(Z.support(D) <= R.support(D) + 1e-9)
    Wb = add_box(Box.symmetric(np.ones(3)), np.array([0.5, 0.0, 1.0]))
    assert isinstance(Wb, Box) and np.allclose(Wb.radius, [1.5, 1.0, 2.0])
