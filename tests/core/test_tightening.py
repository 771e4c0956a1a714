"""Constraint tightening by support functions (``control.tightening``), on generic systems: the
cart-pole, three identical double-integrator axes, and vertex enumeration in 2-D."""

import numpy as np
import pytest

from workbench.sets import Box, Ellipsoid, Zonotope
from workbench.control.tightening import TighteningError, tighten_boxes

from systems import cartpole, lqr_gain, mpc_data, triple_integrator_axes

#: The cart-pole's boxes: |p| ≤ 2 m, |ṗ| ≤ 3 m/s, |θ| ≤ 0.5 rad, |θ̇| ≤ 3 rad/s, |F| ≤ 10 N.
CP_X, CP_U = np.array([2.0, 3.0, 0.5, 3.0]), np.array([10.0])


@pytest.fixture(scope="module")
def cart():
    A, B = cartpole()
    return lqr_gain(mpc_data(A, B, 10, CP_X, CP_U))


def test_box_error_set_tightens_by_its_radius_and_by_abs_K(cart):
    K = cart
    r = np.array([1e-2, 2e-2, 5e-3, 1e-2])
    t = tighten_boxes(-CP_X, CP_X, -CP_U, CP_U, K, Box.symmetric(r))
    assert np.allclose(t.x_max, CP_X - r)
    assert np.allclose(t.x_min, -CP_X + r)
    Kr = np.abs(K) @ r
    assert np.allclose(t.u_max, CP_U - Kr)
    assert np.allclose(t.u_consumed_hi, Kr)
    assert np.all((t.u_margin > 0) & (t.u_margin < 1))


def test_support_tightening_matches_vertex_enumeration_in_two_dimensions():
    """U ⊖ (−K)E for a zonotope E: the support value equals the max over E's vertices."""
    K = np.array([[0.7, -0.2]])
    E = Zonotope(G=[[1.0, 0.5, 0.0], [0.0, 0.5, 0.3]], c=[0.1, -0.1])
    t = tighten_boxes((-5.0, -5.0), (5.0, 5.0), (-3.0,), (2.0,), K, E)
    V = E.vertices_of_generators()
    du = -(V @ K.T)[:, 0]
    assert t.u_max[0] == pytest.approx(2.0 - du.max())
    assert t.u_min[0] == pytest.approx(-3.0 - du.min())
    assert t.x_max == pytest.approx(5.0 - V.max(axis=0))


def test_too_big_a_tube_raises_naming_the_constraint():
    """Three identical axes, |p| ≤ 200, |u| ≤ 20: a ±200 position tube fits the position box
    exactly (width 0 is one point, not empty) but needs |K_p|·200 > 40 of each input's width;
    u0, u1, u2 are empty with equal remaining widths (tied), so all three are named, in order."""
    A, B = triple_integrator_axes()
    xb, ub = np.tile([200.0, 2.0], 3), np.full(3, 20.0)
    K = lqr_gain(mpc_data(A, B, 10, xb, ub))
    E = Box.symmetric(np.tile([200.0, 0.0], 3))
    assert np.all(np.abs(K[:, ::2]).sum(axis=1) * 200.0 > 40.0)  # really too big for each input
    with pytest.raises(TighteningError, match=r"input constraints u0, u1, u2 are empty") as info:
        tighten_boxes(-xb, xb, -ub, ub, K, E)
    assert "also empty" not in str(info.value)
    with pytest.raises(ValueError, match="no set"):
        tighten_boxes(-xb, xb, -ub, ub, K, None)


def test_ellipsoid_tightening_closed_form(cart):
    """h_E(±k_j) = √(k_j Q k_jᵀ) for E = {eᵀQ⁻¹e ≤ 1}; h_E(±e_i) = √Q_ii."""
    K = cart
    Q = np.diag(np.linspace(1e-4, 1e-3, 4))
    t = tighten_boxes(-CP_X, CP_X, -CP_U, CP_U, K, Ellipsoid(Q=Q))
    assert np.allclose(t.u_consumed_hi, np.sqrt(np.einsum("ji,ik,jk->j", K, Q, K)))
    assert np.allclose(t.x_max, CP_X - np.sqrt(np.diag(Q)))
