"""Physical laws of the nonlinear 6-DOF plant, the order of its integrator, and its right-hand side
(``workbench.spacecraft.dynamics``): bit-identical to the formula before the move, enclosed by its
interval evaluation."""

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.intervals import Interval
from workbench.spacecraft.dynamics import INTERVAL_OPS, applied_torque, gyroscopic_quadratic, rhs
from workbench.spacecraft.plant import Plant, euler_rate_matrix, rotation_matrix

angles = st.tuples(st.floats(-3.1, 3.1), st.floats(-1.4, 1.4), st.floats(-3.1, 3.1))
J_ASYM = np.array([[120.0, 3.0, -2.0], [3.0, 90.0, 1.5], [-2.0, 1.5, 70.0]])


def skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


@given(angles)
def test_rotation_is_orthonormal_with_det_one(theta):
    R = rotation_matrix(np.array(theta))
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


def test_rotation_follows_zyx_convention():
    psi = 0.3
    R = rotation_matrix(np.array([0.0, 0.0, psi]))
    # yaw alone rotates body x towards LVLH +y
    assert np.allclose(R @ [1, 0, 0], [np.cos(psi), np.sin(psi), 0])
    phi, th = 0.2, -0.4
    Rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
    Ry = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
    Rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
    assert np.allclose(rotation_matrix(np.array([phi, th, psi])), Rz @ Ry @ Rx, atol=1e-14)


@settings(max_examples=50)
@given(angles, st.tuples(*[st.floats(-1, 1)] * 3))
def test_euler_rate_map_is_consistent_with_dR_dt(theta, omega):
    """Θ̇ = T(Θ)ω must give Ṙ = R [ω]× (body rates): checked by a central difference of R."""
    theta, omega = np.array(theta), np.array(omega)
    h = 1e-6
    dtheta = euler_rate_matrix(theta) @ omega
    dR = (rotation_matrix(theta + h * dtheta) - rotation_matrix(theta - h * dtheta)) / (2 * h)
    assert np.allclose(dR, rotation_matrix(theta) @ skew(omega), atol=1e-6)


def _torque_free_state(rng):
    x = np.zeros(12)
    x[6:9] = rng.uniform(-0.5, 0.5, 3)
    x[9:12] = rng.uniform(-0.05, 0.05, 3)
    return x


def test_torque_free_motion_conserves_momentum_and_energy():
    plant = Plant(mass=500.0, J=J_ASYM, r_off=np.zeros(3), substeps=40)
    x = _torque_free_state(np.random.default_rng(1))
    H0, T0 = plant.angular_momentum_inertial(x), plant.rotational_energy(x)
    for _ in range(200):  # 400 s, several rotations of the tumbling body's rate vector
        x = plant.step(x, np.zeros(6), 2.0)
    assert np.allclose(plant.angular_momentum_inertial(x), H0, rtol=0, atol=1e-9 * np.linalg.norm(H0) + 1e-12)
    assert plant.rotational_energy(x) == pytest.approx(T0, rel=1e-9)
    # and the gyroscopic term really acted: ω changed direction in the body frame
    assert not np.allclose(x[9:12], _torque_free_state(np.random.default_rng(1))[9:12], atol=1e-4)


def test_gyroscopic_sign():
    """ω̇ = −J⁻¹(ω × Jω): for ω = (1, 1, 0) and J = diag(1, 2, 3), ω × Jω = (0, 0, 1)."""
    plant = Plant(mass=1.0, J=np.diag([1.0, 2.0, 3.0]), r_off=np.zeros(3))
    x = np.zeros(12)
    x[9:12] = [1.0, 1.0, 0.0]
    assert np.allclose(plant.deriv(x, np.zeros(6))[9:12], [0, 0, -1.0 / 3.0])


def test_force_without_offset_causes_no_rotation_and_offset_torque_is_r_cross_F():
    F = np.array([3.0, -2.0, 5.0, 0, 0, 0])
    plant = Plant(mass=500.0, J=J_ASYM, r_off=np.zeros(3))
    x = plant.step(np.zeros(12), F, 2.0)
    assert np.all(x[6:12] == 0.0)
    r = np.array([0.01, -0.02, 0.005])
    plant = Plant(mass=500.0, J=J_ASYM, r_off=r)
    assert np.allclose(plant.deriv(np.zeros(12), F)[9:12], np.linalg.solve(J_ASYM, np.cross(r, F[:3])))


def test_constant_force_at_zero_attitude_is_exact_uniform_acceleration():
    plant = Plant(mass=500.0, J=np.eye(3) * 100, r_off=np.zeros(3))
    u = np.array([10.0, 0, -4.0, 0, 0, 0])
    x = plant.step(np.zeros(12), u, 2.0)
    a = u[:3] / 500.0
    assert np.allclose(x[0:3], 0.5 * a * 4.0, atol=1e-15)
    assert np.allclose(x[3:6], a * 2.0, atol=1e-15)


def test_body_force_is_rotated_into_lvlh():
    plant = Plant(mass=2.0, J=np.eye(3), r_off=np.zeros(3))
    x = np.zeros(12)
    x[8] = np.pi / 2  # yaw 90°: body x points along LVLH +y
    assert np.allclose(plant.deriv(x, [4.0, 0, 0, 0, 0, 0])[3:6], [0, 2.0, 0], atol=1e-14)


def test_rk4_converges_at_fourth_order():
    plant = Plant(mass=500.0, J=J_ASYM, r_off=np.array([0.01, 0.02, -0.01]))
    x0 = np.array([1, 2, 3, 0.1, 0, -0.1, 0.3, -0.2, 0.5, 0.3, -0.2, 0.25])
    u = np.array([5.0, -3.0, 2.0, 0.5, -0.2, 0.1])
    ref = plant.step(x0, u, 2.0, substeps=2048)
    errs = [np.linalg.norm(plant.step(x0, u, 2.0, substeps=n) - ref) for n in (4, 8, 16)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.7) and np.all(orders < 4.3)


@pytest.mark.parametrize("k", [7, Plant.PER_STATE_BELOW + 5])  # stepped as floats / as one array
def test_batched_step_equals_per_state_step(k):
    plant = Plant(mass=500.0, J=J_ASYM, r_off=np.array([0.01, 0.0, 0.02]))
    rng = np.random.default_rng(0)
    X = rng.normal(size=(k, 12)) * 0.1
    U = rng.normal(size=(k, 6))
    batched = plant.step(X, U, 2.0)
    single = np.stack([plant.step(X[i], U[i], 2.0) for i in range(k)])
    assert np.array_equal(batched, single)  # one formula, two paths: bit-identical
    # one input broadcast over the states
    shared = np.stack([plant.step(X[i], U[0], 2.0) for i in range(3)])
    assert np.array_equal(plant.step(X[:3], U[0], 2.0), shared)


def test_componentwise_rhs_equals_the_matrix_form_of_eqs_1_to_4():
    """ẋ written out by component must equal R(Θ)F/m, T(Θ)ω, J⁻¹(τ + r×F − ω×Jω)."""
    r = np.array([0.01, 0.02, -0.03])
    plant = Plant(mass=430.0, J=J_ASYM, r_off=r)
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = rng.normal(size=12) * 0.4
        u = rng.normal(size=6) * 3.0
        th, w, F, tau = x[6:9], x[9:12], u[:3], u[3:]
        expected = np.concatenate([
            x[3:6], rotation_matrix(th) @ F / 430.0, euler_rate_matrix(th) @ w,
            np.linalg.solve(J_ASYM, tau + np.cross(r, F) - np.cross(w, J_ASYM @ w))])
        assert np.allclose(plant.deriv(x, u), expected, rtol=1e-13, atol=1e-15)
        assert np.allclose(plant.deriv(x[None, :], u)[0], expected, rtol=1e-13, atol=1e-15)


def _reference_rhs(plant, s, F, T_in):
    """``Plant._rhs`` as it was before the right-hand side moved to ``workbench.spacecraft.dynamics``
    (commit 658235b), verbatim: the committed outputs of ``reproduce`` were computed with it."""
    _, _, _, vx, vy, vz, ph, th, ps, wx, wy, wz = s
    if isinstance(ph, float):
        cf, sf, ct, st, cp, sp = (math.cos(ph), math.sin(ph), math.cos(th), math.sin(th),
                                  math.cos(ps), math.sin(ps))
    else:
        cf, sf, ct, st, cp, sp = np.cos(ph), np.sin(ph), np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    Fx, Fy, Fz = F
    m = plant.mass
    (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = tuple(tuple(map(float, r)) for r in plant.J)
    (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = tuple(
        tuple(map(float, r)) for r in np.linalg.inv(plant.J))
    tt = st / ct
    hx = j00 * wx + j01 * wy + j02 * wz
    hy = j10 * wx + j11 * wy + j12 * wz
    hz = j20 * wx + j21 * wy + j22 * wz
    mx = T_in[0] - (wy * hz - wz * hy)
    my = T_in[1] - (wz * hx - wx * hz)
    mz = T_in[2] - (wx * hy - wy * hx)
    return [
        vx, vy, vz,
        ((cp * ct) * Fx + (cp * st * sf - sp * cf) * Fy + (cp * st * cf + sp * sf) * Fz) / m,
        ((sp * ct) * Fx + (sp * st * sf + cp * cf) * Fy + (sp * st * cf - cp * sf) * Fz) / m,
        (-st * Fx + (ct * sf) * Fy + (ct * cf) * Fz) / m,
        wx + sf * tt * wy + cf * tt * wz,
        cf * wy - sf * wz,
        (sf * wy + cf * wz) / ct,
        i00 * mx + i01 * my + i02 * mz,
        i10 * mx + i11 * my + i12 * mz,
        i20 * mx + i21 * my + i22 * mz,
    ]


def _reference_step(plant, x, u, Ts, n):
    """The old ``Plant.step`` on one state (float loop) or a batch of rows (array loop)."""
    x, u = np.asarray(x, float), np.asarray(u, float)
    one = x.ndim == 1
    xs = x.tolist() if one else [x[:, i] for i in range(12)]
    uu = u.tolist() if one else [np.broadcast_to(u, (len(x), 6))[:, i] for i in range(6)]
    F = (uu[0], uu[1], uu[2])
    rx, ry, rz = map(float, plant.r_off)
    T_in = (uu[3] + (ry * F[2] - rz * F[1]), uu[4] + (rz * F[0] - rx * F[2]),
            uu[5] + (rx * F[1] - ry * F[0]))
    f, h = (lambda s: _reference_rhs(plant, s, F, T_in)), Ts / n
    if one:
        for _ in range(n):
            k1 = f(xs)
            k2 = f([a + 0.5 * h * b for a, b in zip(xs, k1)])
            k3 = f([a + 0.5 * h * b for a, b in zip(xs, k2)])
            k4 = f([a + h * b for a, b in zip(xs, k3)])
            xs = [a + (h / 6.0) * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(xs, k1, k2, k3, k4)]
        return np.array(xs)
    S, half, sixth = np.stack(xs), 0.5 * h, h / 6.0
    for _ in range(n):
        k1 = np.array(f(S))
        k2 = np.array(f(S + half * k1))
        k3 = np.array(f(S + half * k2))
        k4 = np.array(f(S + h * k3))
        S = S + sixth * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return np.ascontiguousarray(S.T)


@pytest.mark.parametrize("J,r_off,substeps", [
    (J_ASYM, np.array([0.01, -0.02, 0.03]), 7),
    (np.diag([80.0, 80.0, 80.0]), np.zeros(3), 20),     # isotropic, as the paper's spacecraft
    (np.array([[90.0, 1.0, 0.5], [1.0, 110.0, -2.0], [0.5, -2.0, 130.0]]), np.array([0.0, 0.1, 0.0]), 3),
])
def test_step_and_deriv_are_bit_identical_to_the_formula_before_the_move(J, r_off, substeps):
    """The generic right-hand side (``dynamics.rhs``) gives the old ``Plant._rhs``'s bits on the
    float path (one state, batches below PER_STATE_BELOW) and on the array path."""
    plant = Plant(mass=437.0, J=J, r_off=r_off, substeps=substeps)
    rng = np.random.default_rng(11)
    for k in (1, 5, Plant.PER_STATE_BELOW, 100):
        X, U = rng.normal(size=(k, 12)) * 0.4, rng.normal(size=(k, 6)) * 3.0
        ref = np.stack([_reference_step(plant, X[i], U[i], 2.0, substeps) for i in range(k)])
        assert np.array_equal(plant.step(X, U, 2.0), ref)
        assert np.array_equal(plant.step(X[0], U[0], 2.0), ref[0])
        if k >= Plant.PER_STATE_BELOW:  # the array loop gives the float loop's bits, both old and new
            assert np.array_equal(_reference_step(plant, X, U, 2.0, substeps), ref)
        F, tau = U[0, :3].tolist(), U[0, 3:].tolist()
        rx, ry, rz = map(float, r_off)
        T_in = (tau[0] + (ry * F[2] - rz * F[1]), tau[1] + (rz * F[0] - rx * F[2]), tau[2] + (rx * F[1] - ry * F[0]))
        assert np.array_equal(plant.deriv(X[0], U[0]), np.array(_reference_rhs(plant, X[0].tolist(), F, T_in)))
    # one input broadcast over a batch on the array path
    X, u = rng.normal(size=(40, 12)) * 0.4, rng.normal(size=6)
    assert np.array_equal(plant.step(X, u, 1.5), _reference_step(plant, X, u, 1.5, substeps))


def test_interval_rhs_encloses_the_float_rhs_and_its_gyroscopic_form_is_the_cross_product():
    """``dynamics.rhs`` on point intervals (INTERVAL_OPS, ω × Jω as the cancelled quadratic form)
    contains the float rhs; the quadratic form contains the exact ω × Jω (rational arithmetic)."""
    plant = Plant(mass=430.0, J=J_ASYM, r_off=np.array([0.01, 0.02, -0.03]))
    rng = np.random.default_rng(2)
    for _ in range(20):
        x, u = rng.normal(size=12) * 0.4, rng.normal(size=6) * 3.0
        z = [Interval(v) for v in np.r_[x, u]]
        F = tuple(z[12:15])
        enc = rhs(z[:12], F, applied_torque(F, tuple(z[15:]), plant.body), plant.body, INTERVAL_OPS)
        lo, hi = np.array([float(e.lo) for e in enc]), np.array([float(e.hi) for e in enc])
        f = plant.deriv(x, u)
        slack = 1e-14 * (1 + np.abs(f))  # the float rhs itself is rounded
        assert np.all(lo <= f + slack) and np.all(f - slack <= hi) and np.all(hi - lo < 1e-12)
        w = [Fraction(v) for v in x[9:12]]
        Jf = [[Fraction(v) for v in row] for row in J_ASYM]
        h = [sum(Jf[i][j] * w[j] for j in range(3)) for i in range(3)]
        exact = [w[1] * h[2] - w[2] * h[1], w[2] * h[0] - w[0] * h[2], w[0] * h[1] - w[1] * h[0]]
        g = gyroscopic_quadratic(tuple(Interval(v) for v in x[9:12]), plant.body)
        for gi, ei in zip(g, exact):
            assert Fraction(float(gi.lo)) <= ei <= Fraction(float(gi.hi))
    # isotropic J: every coefficient cancels exactly, so the rate dynamics are linear
    iso = Plant(mass=1.0, J=100.0 * np.eye(3), r_off=np.zeros(3))
    assert gyroscopic_quadratic(tuple(Interval(v) for v in (0.1, 0.2, 0.3)), iso.body) == (None, None, None)
