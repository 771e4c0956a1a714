"""Disturbance models: values as printed, delay-induced zonotope, sampled residual, ellipsoids."""

import numpy as np
import pytest

from workbench.paper.disturbances import DISTURBANCE_MODELS, disturbance_set, paper_wbar
from workbench.spacecraft.plant import Plant
from workbench.sets import Box, Ellipsoid, Zonotope


def test_paper_box_values_and_unit_readings():
    up, lo = paper_wbar("upper", "deg"), paper_wbar("lower", "rad")
    assert np.allclose(up[:6], 0.052) and np.allclose(up[6:], np.deg2rad(0.083))
    assert np.allclose(lo[:6], 0.051) and np.allclose(lo[6:], 0.060)
    with pytest.raises(ValueError, match="angle_unit"):
        paper_wbar("upper", "grad")


def test_every_model_is_selectable_and_in_state_coordinates(scenario, paper_design):
    for name in DISTURBANCE_MODELS:
        m = disturbance_set(name, scenario, paper_design)
        assert m.name == name and m.set.dim == 12 and m.description
    assert disturbance_set(None, scenario).name == scenario.disturbance_model
    with pytest.raises(ValueError, match="not one of"):
        disturbance_set("gaussian", scenario)


def test_delay_induced_set_is_the_image_of_the_input_increment_box(scenario, paper_design):
    m = disturbance_set("delay-induced", scenario, paper_design)
    W = m.set
    assert isinstance(W, Zonotope) and not W.has_interior()
    B = np.asarray(paper_design.B)
    du = scenario.delay_max * np.asarray(scenario.du_max)
    # every realisable w = B(u_{k−d} − u_k) for input sequences with |Δu| ≤ du_max lies in W
    rng = np.random.default_rng(0)
    steps = rng.uniform(-1, 1, (500, scenario.delay_max, 6)) * np.asarray(scenario.du_max)
    w = (-steps.sum(axis=1)) @ B.T  # u_{k−d} − u_k = −Σ increments
    assert np.all(W.contains(w[:60], tol=1e-7))
    # and the support equals the closed form ‖(B diag(du))ᵀη‖₁
    D = rng.standard_normal((20, 12))
    assert np.allclose(W.support(D), np.abs(D @ B @ np.diag(du)).sum(axis=1))


def test_delay_zero_gives_no_disturbance(scenario, paper_design):
    W = disturbance_set("delay-induced", scenario.replace(delay_max=0, delay_constant=0), paper_design).set
    assert np.allclose(W.extents(), 0.0)


def test_linearization_residual_is_sampled_and_grows_with_the_region(scenario, paper_design):
    small = disturbance_set("linearization-residual", scenario, paper_design, samples=512,
                            region={"attitude": 0.01, "rate": 0.001, "input_fraction": 0.1})
    large = disturbance_set("linearization-residual", scenario, paper_design, samples=512)
    assert small.params["samples"] == 512 and isinstance(small.set, Box)
    assert np.all(small.set.extents() <= large.set.extents() + 1e-15)
    assert large.set.extents()[:9].max() > 10 * small.set.extents()[:9].max()
    # the residual vanishes at the linearisation point (the model is exact there)
    plant = Plant.from_scenario(scenario)
    model = paper_design.model
    x = np.zeros((5, 12))
    u = np.zeros((5, 6))
    r = plant.step(x, u, scenario.Ts) - (x @ model.A.T + u @ model.B.T + model.x_next_op)
    assert np.all(np.abs(r) <= 1e-9)


def test_ellipsoidal_models_bracket_the_paper_box(scenario):
    box = disturbance_set("paper-box", scenario).set
    inner = disturbance_set("ellipsoidal", scenario).set
    outer = disturbance_set("ellipsoidal", scenario, fit="outer").set
    assert isinstance(inner, Ellipsoid)
    D = np.random.default_rng(1).standard_normal((300, 12))
    assert np.all(inner.support(D) <= box.support(D) + 1e-12)
    assert np.all(box.support(D) <= outer.support(D) + 1e-12)
    assert np.all(outer.contains(box.center + np.sign(D) * box.radius, tol=1e-9))
