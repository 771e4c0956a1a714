"""Gramian, DARE/LQR and the pole calibration against closed forms."""

import numpy as np
import pytest
import scipy.linalg

from workbench.synthesis.lqr import (controllability_gramian, dlqr, gramian_scaling, is_schur,
    is_stabilizable, spectral_radius, state_weight)


def test_finite_gramian_closed_form_scalar():
    a, b, N = 0.5, 2.0, 7
    W = controllability_gramian(np.array([[a]]), np.array([[b]]), N)
    assert W[0, 0] == pytest.approx(b**2 * (1 - a ** (2 * N)) / (1 - a**2))


def test_infinite_gramian_solves_lyapunov_for_schur_A_and_refuses_otherwise():
    A = np.array([[0.9, 0.2], [0.0, 0.5]])
    B = np.array([[0.0], [1.0]])
    W = controllability_gramian(A, B)
    assert np.allclose(W, A @ W @ A.T + B @ B.T)
    assert np.allclose(W, controllability_gramian(A, B, 2000))
    double_integrator = np.array([[1.0, 2.0], [0.0, 1.0]])
    with pytest.raises(ValueError, match="Schur"):
        controllability_gramian(double_integrator, B)


def test_stability_uses_the_modulus_not_the_real_part():
    assert not is_schur(np.diag([-1.5, 0.2]))
    assert not is_schur(np.array([[0.0, -1.2], [1.2, 0.0]]))  # eigenvalues ±1.2j
    assert is_schur(np.diag([-0.9, 0.9]))
    assert spectral_radius(np.array([[0.0, -1.2], [1.2, 0.0]])) == pytest.approx(1.2)


def test_scalar_dare_closed_form():
    a, b, q, r = 1.2, 0.5, 2.0, 3.0
    # p = a²p − a²b²p²/(b²p + r) + q  ⇔  b²p² + (r − a²r − q b²)p − q r = 0
    c1 = r - a**2 * r - q * b**2
    p = (-c1 + np.sqrt(c1**2 + 4 * b**2 * q * r)) / (2 * b**2)
    K, P = dlqr(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    assert P[0, 0] == pytest.approx(p)
    assert K[0, 0] == pytest.approx(a * b * p / (b**2 * p + r))


def test_lqr_sign_convention_on_double_integrator():
    """K = (BᵀPB+R)⁻¹BᵀPA stabilises with u = −Kx; the paper's printed +K would not."""
    A = np.array([[1.0, 2.0], [0.0, 1.0]])
    B = np.array([[2.0], [2.0]])
    K, P = dlqr(A, B, np.eye(2), np.eye(1))
    assert is_schur(A - B @ K)
    assert not is_schur(A + B @ K)
    assert np.allclose(P, scipy.linalg.solve_discrete_are(A, B, np.eye(2), np.eye(1)))


def test_dlqr_refuses_unstabilisable_pairs_and_bad_weights():
    A = np.diag([1.1, 0.5])
    B = np.array([[0.0], [1.0]])
    with pytest.raises(ValueError, match="stabilisable"):
        dlqr(A, B, np.eye(2), np.eye(1))
    assert not is_stabilizable(A, B)
    with pytest.raises(ValueError, match="R must"):
        dlqr(np.eye(2), np.eye(2), np.eye(2), -np.eye(2))


def test_state_weight_formula():
    W = np.diag([4.0, 1.0, 0.25, 9.0] * 3)
    S = gramian_scaling(W, 0.0)
    Q = state_weight(S, [1.0, 2.0, 3.0, 4.0], 20.0)
    expected = 20.0 * np.repeat([1.0, 4.0, 9.0, 16.0], 3) / np.diag(W)
    assert np.allclose(Q, np.diag(expected))
