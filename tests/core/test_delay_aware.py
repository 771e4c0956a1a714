"""The co-designed delay-aware law c = v − K_η η on a scalar unstable plant: it certifies delay bounds
the rigid tube law cannot (exact verdicts), its modes decrease its Lyapunov function and keep its
RPI ellipsoid at every vertex of W (recomputed independently), and bad inputs are refused."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.certificates.delay_aware import certify_delay_aware, codesign_delay_aware, delay_aware_modes
from workbench.certificates.switched import switched_rpi_ellipsoid, zonotope_vertices
from workbench.delay.lifted import lifted_error_modes
from workbench.sets import Zonotope

from exact_checks import ellipsoid_growth_bounds  # tests/exact_checks.py

A = np.array([[1.1]])
B = np.array([[1.0]])
K_RIGID = np.array([[0.5]])
DV = np.array([0.1])


def test_rigid_gain_recovered_by_the_lifted_law_with_zero_buffer_gains():
    for d in (1, 3):
        K_eta = np.hstack([K_RIGID, np.zeros((1, d))])
        modes, F = delay_aware_modes(A, B, K_eta, d)
        ref, F_ref = lifted_error_modes(A, B, K_RIGID, d)
        assert np.array_equal(F, F_ref)
        for M, R in zip(modes, ref):
            assert np.array_equal(M, R)


def test_rigid_law_fails_at_3_where_the_co_designed_law_is_proved():
    rigid = {}
    for d in (1, 2, 3):
        modes, F = lifted_error_modes(A, B, K_RIGID, d)
        rigid[d] = switched_rpi_ellipsoid(modes, Zonotope(G=F @ np.diag(DV)), d_max=d)
    assert rigid[1].proved and rigid[2].proved
    # a mode product with spectral radius >= 1: no common quadratic function for the rigid law at d̄ = 3
    assert rigid[3].status == "no-certificate-exists" and rigid[3].jsr_lower.value >= 1
    for d in (3, 4):
        law, cert = certify_delay_aware(A, B, d, DV, K_ref=K_RIGID)
        assert law.designed and cert is not None and cert.proved, (law.reason, cert and cert.reason)
        assert cert.proof.proved and all(p.proved for p in cert.proof.parts)
        assert cert.api_proof.proved and len(cert.proof.parts) == d + 1
        _independent_checks(law, cert, d)


def _independent_checks(law, cert, d):
    # the closed-loop modes rebuilt by hand: e⁺ = a e + b u' (σ = 0) or a e + b_σ; b_1⁺ = u'; shift
    a, k = A[0, 0], law.K_eta[0]
    N = 1 + d
    for s, M in enumerate(law.modes):
        ref = np.zeros((N, N))
        ref[0, 0] = a
        if s == 0:
            ref[0] -= k
        else:
            ref[0, s] += 1.0
        ref[1] = -k
        for j in range(2, N):
            ref[j, j - 1] = 1.0
        assert np.allclose(M, ref, atol=1e-14)
    # the LMI's P decreases along every mode, strictly (P − A_σᵀPA_σ ≻ 0), at the rate λ up to the
    # interior-point solver's tolerance (λP − A_σᵀPA_σ ⪰ −1e-6‖P‖), eigenvalues recomputed
    P = law.P
    assert np.linalg.eigvalsh(P).min() > 0
    for M in law.modes:
        S, S1 = law.lam * P - M.T @ P @ M, P - M.T @ P @ M
        assert np.linalg.eigvalsh(0.5 * (S + S.T)).min() >= -1e-6 * np.abs(P).max()
        assert np.linalg.eigvalsh(0.5 * (S1 + S1.T)).min() > 1e-3 * np.abs(P).max()
    assert law.norm_P_max < 1
    # the proved ellipsoid is RPI at every vertex of W in every mode (independent exact growth)
    V = zonotope_vertices(cert.W)
    for M in cert.modes:
        up, lo = ellipsoid_growth_bounds(cert.set.Q, M, V)
        assert lo <= up * (1 + 1e-12) and up <= 1 + 1e-7
    # and arbitrary switching with vertex increments, simulated, stays inside
    rng = np.random.default_rng(d)
    Pinv = np.linalg.inv(cert.set.Q)
    eta = np.zeros((300, N))
    modes = np.array(cert.modes)
    for _ in range(150):
        eta = np.einsum("rij,rj->ri", modes[rng.integers(0, d + 1, 300)], eta) + V[rng.integers(0, len(V), 300)]
        assert np.einsum("ri,ij,rj->r", eta, Pinv, eta).max() <= 1 + 1e-9


@pytest.mark.parametrize("args,match", [
    ((np.ones((2, 3)), B, 1, DV), "square"),
    ((A, np.ones((2, 1)), 1, DV), "n x m"),
    ((A, B, 0, DV), "d_max"),
    ((A, B, 1.5, DV), "d_max"),
    ((A, B, 1, [0.0]), "dv_max"),
    ((A, B, 1, [0.1, 0.1]), "dv_max"),
    ((np.array([[np.nan]]), B, 1, DV), "finite"),
])
def test_bad_inputs_are_refused(args, match):
    with pytest.raises(ValueError, match=match):
        codesign_delay_aware(*args)


def test_bad_gain_shapes_and_decay_rates_are_refused():
    with pytest.raises(ValueError, match="K_eta"):
        delay_aware_modes(A, B, np.zeros((1, 1)), 2)
    with pytest.raises(ValueError, match="K_ref"):
        codesign_delay_aware(A, B, 1, DV, K_ref=np.zeros((1, 2)))
    with pytest.raises(ValueError, match="decay"):
        codesign_delay_aware(A, B, 1, DV, lambdas=(1.0,))
