"""Finite-difference linearisation against closed forms, and its step-size insensitivity."""

import numpy as np
import pytest

from workbench.synthesis import linearize as core_linearize
from workbench.synthesis.model import controllability_rank
from workbench.spacecraft.linearize import linearize
from workbench.paper.nominal import nominal_model
from workbench.spacecraft.plant import Plant


def skew(w):
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def exact_target_model(m, J, r, Ts):
    """At the target at rest the sampled map is exactly the discrete double integrator pair."""
    I, Z = np.eye(3), np.zeros((3, 3))
    A = np.block([[I, Ts * I, Z, Z], [Z, I, Z, Z], [Z, Z, I, Ts * I], [Z, Z, Z, I]])
    Ji = np.linalg.inv(J)
    Bw = Ts * np.hstack([Ji @ skew(r), Ji])
    B = np.vstack([np.hstack([Ts**2 / (2 * m) * I, Z]), np.hstack([Ts / m * I, Z]),
                   Ts / 2 * Bw, Bw])
    return A, B


def test_jacobian_at_target_equals_exact_discrete_double_integrator():
    J = np.array([[120.0, 3.0, -2.0], [3.0, 90.0, 1.5], [-2.0, 1.5, 70.0]])
    r = np.array([0.01, -0.02, 0.015])
    plant = Plant(mass=450.0, J=J, r_off=r)
    lin = linearize(plant, np.zeros(12), np.zeros(6), 2.0)
    A, B = exact_target_model(450.0, J, r, 2.0)
    assert np.allclose(lin.A, A, rtol=0, atol=1e-9)
    assert np.allclose(lin.B, B, rtol=0, atol=1e-10)
    assert np.allclose(lin.drift, 0.0)


def test_spacecraft_linearisation_is_the_core_one_and_within_its_error_estimate():
    J = np.array([[120.0, 3.0, -2.0], [3.0, 90.0, 1.5], [-2.0, 1.5, 70.0]])
    r = np.array([0.01, -0.02, 0.015])
    plant = Plant(mass=450.0, J=J, r_off=r)
    lin = linearize(plant, np.zeros(12), np.zeros(6), 2.0, rel_step=1e-5)
    core = core_linearize(lambda X, U: plant.step(X, U, 2.0), np.zeros(12), np.zeros(6),
                          rel_step=1e-5, batched=True)
    assert np.array_equal(lin.A, core.A) and np.array_equal(lin.B, core.B)  # no private copy
    assert np.array_equal(lin.x_next_op, core.f0)
    A, B = exact_target_model(450.0, J, r, 2.0)
    assert np.all(np.abs(core.A - A) <= core.error_A) and np.all(np.abs(core.B - B) <= core.error_B)


def test_jacobian_is_insensitive_to_the_difference_step(scenario):
    plant = Plant.from_scenario(scenario)
    x0 = np.array(scenario.x0)
    u0 = np.array([3.0, -2.0, 1.0, 0.2, 0.1, -0.1])  # non-zero force exposes the R(Θ)F coupling
    a = linearize(plant, x0, u0, 2.0, rel_step=1e-4)
    b = linearize(plant, x0, u0, 2.0, rel_step=1e-5)  # the scenario default
    c = linearize(plant, x0, u0, 2.0, rel_step=1e-6)
    # truncation (1e-4) and round-off (1e-6) both leave the default within ~1e-8
    for other in (a, c):
        assert np.allclose(other.A, b.A, rtol=0, atol=5e-8)
        assert np.allclose(other.B, b.B, rtol=0, atol=2e-8)
    # ... and the coupling it measures is real: ∂v⁺/∂Θ ≠ 0 when a force acts
    assert np.abs(b.A[3:6, 6:9]).max() > 1e-4


def test_jacobian_predicts_small_perturbations_to_second_order(scenario):
    plant = Plant.from_scenario(scenario)
    lin = linearize(plant, np.array(scenario.x0), np.zeros(6), 2.0)
    rng = np.random.default_rng(3)
    dx, du = rng.normal(size=12) * 1e-3, rng.normal(size=6) * 1e-1
    errs = []
    for s in (1.0, 0.5):
        true = plant.step(lin.x_op + s * dx, s * du, 2.0)
        errs.append(np.linalg.norm(true - (lin.x_next_op + lin.A @ (s * dx) + lin.B @ (s * du))))
    assert errs[1] < errs[0] / 3.0  # O(s²) remainder


def test_nominal_model_selects_the_linearisation_point(scenario):
    at_target = nominal_model(scenario)
    at_x0 = nominal_model(scenario.replace(linearization="x0"))
    assert np.allclose(at_target.x_op, 0.0)
    assert np.allclose(at_x0.x_op, scenario.x0)
    assert not np.allclose(at_target.A, at_x0.A)
    with pytest.raises(ValueError):
        at_target.A[0, 0] = 2.0  # cached arrays are read-only


def test_controllability_rank(paper_design):
    assert controllability_rank(paper_design.A, paper_design.B) == 12
    B = np.array(paper_design.B)
    B[:, 3:] = 0.0
    B[6:, :3] = 0.0  # no torques and no offset coupling: attitude is uncontrollable
    assert controllability_rank(paper_design.A, B) == 6
