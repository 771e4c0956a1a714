"""Constraint tightening by support functions, checked against vertex enumeration in 2-D."""

from types import SimpleNamespace

import numpy as np
import pytest

from workbench.paper.certificates import compute_certificate
from workbench.sets import Box, Ellipsoid, Zonotope
from workbench.control.tightening import TighteningError
from workbench.paper.design import tighten


def test_box_error_set_tightens_by_its_radius_and_by_abs_K(scenario, paper_design):
    r = np.full(12, 1e-3)
    t = tighten(scenario, paper_design, Box.symmetric(r))
    assert np.allclose(t.x_max, np.asarray(scenario.x_max) - r)
    assert np.allclose(t.x_min, np.asarray(scenario.x_min) + r)
    Kr = np.abs(np.asarray(paper_design.K)) @ r
    assert np.allclose(t.u_max, np.asarray(scenario.u_max) - Kr)
    assert np.allclose(t.u_consumed_hi, Kr)
    assert np.all((t.u_margin > 0) & (t.u_margin < 1))


def test_support_tightening_matches_vertex_enumeration_in_two_dimensions():
    """U ⊖ (−K)E for a zonotope E: the support value equals the max over E's vertices."""
    K = np.array([[0.7, -0.2]])
    E = Zonotope(G=[[1.0, 0.5, 0.0], [0.0, 0.5, 0.3]], c=[0.1, -0.1])
    sc = SimpleNamespace(x_min=(-5.0, -5.0), x_max=(5.0, 5.0), u_min=(-3.0,), u_max=(2.0,))
    t = tighten(sc, SimpleNamespace(K=K), E)
    V = E.vertices_of_generators()
    du = -(V @ K.T)[:, 0]
    assert t.u_max[0] == pytest.approx(2.0 - du.max())
    assert t.u_min[0] == pytest.approx(-3.0 - du.min())
    assert t.x_max == pytest.approx(5.0 - V.max(axis=0))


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


def test_ellipsoid_tightening_closed_form(scenario, paper_design):
    Q = np.diag(np.linspace(1e-4, 1e-3, 12))
    t = tighten(scenario, paper_design, Ellipsoid(Q=Q))
    K = np.asarray(paper_design.K)
    assert np.allclose(t.u_consumed_hi, np.sqrt(np.einsum("ji,ik,jk->j", K, Q, K)))
