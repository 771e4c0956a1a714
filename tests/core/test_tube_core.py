"""The scenario-free Tube-MPC core on a double integrator: design, tightening, closed loop."""

import numpy as np
import pytest

from workbench.sets import Box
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
