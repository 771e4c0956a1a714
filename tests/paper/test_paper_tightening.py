"""The paper's tightening of the spacecraft's boxes (``paper.design.tighten``): the same as the
core's array tightening, the forces' names in its errors, the paper's certificates against the
actuators, and its tie rule under 1e-12 perturbations of the 12-state design (moved from
test_tightening, test_tube_core and test_ties; the core's versions run on generic systems)."""

from types import SimpleNamespace

import numpy as np
import pytest

from workbench.control.tightening import TighteningError, tighten_boxes
from workbench.paper.certificates import compute_certificate
from workbench.paper.design import tighten
from workbench.sets import Box, Ellipsoid, Zonotope
from workbench.ties import TIE_RTOL

from perturbations import PERTURBATION, SEEDS, perturbed, perturbed_bounds


def test_scenario_tightening_is_the_array_tightening(scenario, paper_design):
    E = Box.symmetric(np.full(12, 0.01))
    a = tighten(scenario, paper_design, E)
    b = tighten_boxes(scenario.x_min, scenario.x_max, scenario.u_min, scenario.u_max, paper_design.K, E)
    assert np.array_equal(a.x_max, b.x_max) and np.array_equal(a.u_min, b.u_min)


def test_too_big_a_tube_raises_naming_the_constraint(scenario, paper_design):
    """A ±200 m position tube fits the ±200 m position box exactly (width 0 is one point, not
    empty) but needs ~40.9 N of each ±20 N force: Fx, Fy and Fz empty with equal remaining
    widths (equal to ~1e-13, i.e. tied within TIE_RTOL), so all three are named, in index order."""
    with pytest.raises(TighteningError, match=r"input constraints Fx, Fy, Fz are empty") as info:
        tighten(scenario, paper_design, Box.symmetric(np.r_[np.full(3, 200.0), np.zeros(9)]))
    assert "also empty" not in str(info.value)  # the torques are untouched by a position-only tube
    with pytest.raises(ValueError, match="no set"):
        tighten(scenario, paper_design, None)


@pytest.mark.slow
def test_paper_box_lmi_tube_does_not_fit_the_actuators(scenario, paper_design):
    """The verified RPI ellipsoid for the paper box needs more than ±20 N: tightening is empty."""
    c = compute_certificate("lmi-logdet", scenario, "paper-box", paper_design, verify=False)
    with pytest.raises(TighteningError, match="empty"):
        tighten(scenario, paper_design, c.set)


def test_delay_induced_mrpi_tube_fits(scenario, paper_design):
    c = compute_certificate("mrpi-eps", scenario, "delay-induced", paper_design, verify=False)
    wide = scenario.replace(x_min=(-200.0,) * 3 + (-2.0,) * 3 + (-3.0,) * 6,
                            x_max=(200.0,) * 3 + (2.0,) * 3 + (3.0,) * 6)
    t = tighten(wide, paper_design, c.set)
    assert np.all(t.u_margin > 0.5)
    rows = t.as_rows()
    assert len(rows) == 18 and {r["kind"] for r in rows} == {"state", "input"}


def _message(scenario, K, E) -> str:
    with pytest.raises(TighteningError) as info:
        tighten(scenario, SimpleNamespace(K=K), E)
    return str(info.value)


def test_the_tightening_error_is_the_same_under_perturbed_gain_set_and_bounds(scenario, paper_design):
    """Fx, Fy, Fz tie (to ~1e-13); a position box of radius 200 also fits exactly. Perturbing K,
    the box's radius and every bound by 1e-12 relative changes neither the names nor the text."""
    K = np.asarray(paper_design.K, float)
    r = np.r_[np.full(3, 200.0), np.zeros(9)]
    base = _message(scenario, K, Box.symmetric(r))
    assert "input constraints Fx, Fy, Fz are empty" in base
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        assert _message(perturbed_bounds(scenario, rng), perturbed(K, rng), Box.symmetric(perturbed(r, rng))) == base


def test_a_zonotope_tube_names_the_tied_worst_then_the_others_under_perturbation(scenario, paper_design):
    """Generators (shape) and centre perturbed: px, py, pz (300 of ±200, tied) first, then vx (a
    different margin) as 'also empty', on every perturbation."""
    G = np.diag(np.r_[np.full(3, 300.0), 2.5, 0.1, 0.1, np.zeros(6)])
    G = np.hstack([G, 0.01 * np.ones((12, 1))])  # a coupling generator, the same for px, py, pz
    K = np.zeros((6, 12))
    base = _message(scenario, K, Zonotope(G=G, c=np.zeros(12)))
    assert base.startswith("tightening: state constraints px, py, pz are empty")
    assert "(also empty: vx)" in base
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        E = Zonotope(G=perturbed(G, rng), c=1e-12 * rng.standard_normal(12))
        assert _message(perturbed_bounds(scenario, rng), perturbed(K, rng), E) == base


def test_an_exact_fit_fits_on_every_perturbation(scenario):
    """A tube exactly as wide as the position box leaves one point (width 0 up to round-off, here
    ≤ 1e-12 · 400 m), not an empty set, whichever way the perturbation crosses the bounds."""
    K = np.zeros((6, 12))
    r = np.r_[np.full(3, 200.0), np.zeros(9)]
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        t = tighten(perturbed_bounds(scenario, rng), SimpleNamespace(K=K), Box.symmetric(perturbed(r, rng)))
        assert np.all(t.x_min[:3] <= t.x_max[:3])
        assert np.allclose(t.x_max[:3], 0.0, atol=4 * PERTURBATION * 200.0)
        assert np.allclose(t.x_margin[:3], 0.0, atol=TIE_RTOL)


def test_ellipsoid_tightening_margins_move_by_round_off_only(scenario, paper_design):
    """E = {e : eᵀQ⁻¹e ≤ 1} with a perturbed (symmetric) shape: it fits on every perturbation and
    the margins move by ≤ 1e-10 (absolute, as fractions of each range)."""
    K = np.asarray(paper_design.K, float)
    Q = np.diag(np.linspace(1e-4, 1e-3, 12))
    base = tighten(scenario, paper_design, Ellipsoid(Q=Q))
    for seed in SEEDS:
        rng = np.random.default_rng(seed)
        Qp = perturbed(Q, rng)
        t = tighten(perturbed_bounds(scenario, rng), SimpleNamespace(K=perturbed(K, rng)),
                    Ellipsoid(Q=0.5 * (Qp + Qp.T)))
        assert np.allclose(t.u_margin, base.u_margin, rtol=0, atol=1e-10)
        assert np.allclose(t.x_margin, base.x_margin, rtol=0, atol=1e-10)
