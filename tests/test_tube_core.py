"""The scenario-free Tube-MPC core on a double integrator: design, tightening, closed loop."""

import numpy as np
import pytest

from workbench.sets import Box
from workbench.paper.design import tighten
from workbench.control.tightening import tighten_boxes
from workbench.simulation.closed_loop import LinearPlant, closed_loop
from workbench.control.tube import design_tube, tube_mpc

from systems import A, B, U, W, X  # tests/systems.py: the README's double integrator


@pytest.fixture(scope="module")
def tube():
    return design_tube(A, B, W, X, U, certificate="mrpi-eps")


def test_design_tightens_by_the_support_of_E(tube):
    E, K = tube.E, tube.K
    assert tube.verdict == "proved"
    assert np.allclose(tube.tightened.x_max, X.hi - E.support(np.eye(2)))
    assert np.allclose(tube.tightened.u_max, U.hi - E.support(-K))
    assert np.max(np.abs(np.linalg.eigvals(tube.A_cl))) < 1
    with pytest.raises(ValueError):
        tube.K[0, 0] = 1.0  # shared designs are read-only


def test_extreme_disturbances_never_leave_the_proved_tube(tube):
    """Vertices of W every step (the worst case for a polytopic tube): 100 % contained."""
    run = closed_loop(LinearPlant(A, B, W, seed=3, mode="extreme"), tube_mpc(tube, N=10),
                      x0=[-8.0, 0.0], steps=30, design=tube)
    assert run.certified_fraction == 1.0 and run.contained_fraction == 1.0
    f = run.frame.iloc[:-1]
    u = f["u0"].to_numpy()
    assert np.all(np.abs(u) <= U.hi[0] + 1e-9)  # the tube law respects the true input bound
    assert np.all(np.abs(f["x1"]) <= X.hi[1] + 1e-9)


def test_an_unproved_certificate_is_refused_unless_asked(tube):
    with pytest.raises(ValueError, match="not proved"):
        design_tube(A, B, W, X, U, certificate="lyapunov-covariance")
    t = design_tube(A, B, W, X, U, certificate="lyapunov-covariance", require_proved=False)
    assert t.verdict == "refuted"
    run = closed_loop(LinearPlant(A, B, W, seed=0), tube_mpc(t, N=10), x0=[-5.0, 0.0], steps=5, design=t)
    assert run.certified_fraction == 0.0


def test_bad_shapes_name_the_argument():
    with pytest.raises(ValueError, match="W has dimension"):
        design_tube(A, B, Box.symmetric([1.0]), X, U)
    with pytest.raises(ValueError, match="K must be"):
        design_tube(A, B, W, X, U, K=np.ones((2, 2)))


def test_scenario_tightening_is_the_array_tightening(scenario, paper_design):
    E = Box.symmetric(np.full(12, 0.01))
    a = tighten(scenario, paper_design, E)
    b = tighten_boxes(scenario.x_min, scenario.x_max, scenario.u_min, scenario.u_max, paper_design.K, E)
    assert np.array_equal(a.x_max, b.x_max) and np.array_equal(a.u_min, b.u_min)


@pytest.mark.slow
def test_reproduce_studies_and_bench_share_one_tube_design(scenario):
    """The main job, the studies and the benchmark obtain the same TubeDesign for the same policy."""
    from workbench.paper.reproduce import select_tube_certificate
    from workbench.studies.certs import tube_tightening
    from workbench.paper.tube_policy import TUBE_POLICY, choose_tube

    choice = choose_tube(scenario, TUBE_POLICY)
    assert choice.design is not None and choice.design.verdict == "proved"
    assert choose_tube(scenario.replace(seed=7), TUBE_POLICY) is choice  # the seed is not part of it
    chosen, E, table = select_tube_certificate(scenario)
    assert chosen["tube"] is choice.design and E is choice.design.E
    assert choice.sim_options() == {"tube": choice.design}  # the design itself, never its name
    assert (chosen["certificate"], chosen["certificate_disturbance"]) == (choice.certificate, choice.disturbance)
    name, t = tube_tightening(scenario)
    assert name == choice.certificate
    assert np.allclose(t.x_margin, np.maximum(choice.design.tightened.x_consumed_lo,
                                              choice.design.tightened.x_consumed_hi))
    import workbench.bench as bench

    if hasattr(bench, "tube_choice"):
        assert bench.tube_choice(scenario) is choice
