"""Polytopes where users have them: a non-box X = {Hx ≤ h} and an HPolytope W each give a
proved tube and a certified closed loop; the tightened rows are the support-function closed form."""

import numpy as np
import pytest

from workbench.certificates import check_rpi
from workbench.control import design_tube, tube_mpc
from workbench.control.tightening import TightenedSets, TighteningError, tighten_sets
from workbench.sets import Box, HPolytope
from workbench.simulation import LinearPlant, closed_loop

A = np.array([[1.0, 1.0], [0.0, 1.0]])
B = np.array([[0.5], [1.0]])
W = Box.symmetric([0.05, 0.1])
U = Box.symmetric([1.0])
#: the README's state box [-10, 10] x [-2, 2] with its corner x1 + x2 <= 8 cut off
H_CUT = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [1.0, 1.0]])
X_CUT = HPolytope(A=H_CUT, b=np.array([10.0, 10.0, 2.0, 2.0, 8.0]))
#: a disturbance box [-0.05, 0.05] x [-0.1, 0.1] with the corner w1 + w2 <= 0.1 cut off
W_CUT = HPolytope(A=H_CUT, b=np.array([0.05, 0.05, 0.1, 0.1, 0.1]))


@pytest.fixture(scope="module")
def cut_x_tube():
    return design_tube(A, B, W, X_CUT, U, certificate="mrpi-eps")


def test_polytopic_x_tightens_row_by_row_by_the_support_of_E(cut_x_tube):
    t = cut_x_tube.tightened
    assert cut_x_tube.verdict == "proved" and isinstance(t, TightenedSets)
    E, K = cut_x_tube.E, cut_x_tube.K
    np.testing.assert_allclose(t.h_x, X_CUT.b - E.support(H_CUT), rtol=0, atol=1e-12)
    G = np.array([[1.0], [-1.0]])
    np.testing.assert_allclose(t.h_u, [1.0, 1.0] - E.support(-G @ K), rtol=0, atol=1e-12)
    # the cut row is tightened by more than the x1 row (h_E in (1, 1) exceeds h_E in e1)
    assert X_CUT.b[4] - t.h_x[4] > X_CUT.b[0] - t.h_x[0]
    # the tightened set is the Pontryagin difference: E shifted to any of its vertices stays in X
    V = t.X.vertices()
    for v in V:
        assert X_CUT.contains_set(E.translate(v), tol=1e-9)


def test_polytopic_x_closed_loop_is_certified_every_step(cut_x_tube):
    ctrl = tube_mpc(cut_x_tube, N=15)
    assert ctrl.solver == "CLARABEL"  # non-box sets: the cvxpy path
    run = closed_loop(LinearPlant(A, B, W, seed=1, mode="extreme"), ctrl, x0=[-8.0, 0.0], steps=30,
                      design=cut_x_tube)
    assert run.certified_fraction == 1.0 and run.contained_fraction == 1.0
    f = run.frame.iloc[:-1]
    x = f[["x0", "x1"]].to_numpy()
    assert np.all(x @ H_CUT.T <= X_CUT.b + 1e-9)  # the true state meets every row of X


def test_fast_solver_request_takes_the_cvxpy_path_for_polytopes(cut_x_tube):
    assert tube_mpc(cut_x_tube, N=5, solver="fast", terminal=None).solver == "CLARABEL"


@pytest.mark.parametrize("certificate", ["mrpi-eps", "lmi-logdet"])
def test_polytopic_w_gives_a_proved_tube_and_a_certified_loop(certificate):
    """The constructions need generators, so E is built on W's interval hull; mrpi-eps is proved
    for that hull (⊇ W) by its theorem, the LMI ellipsoid for W itself by W's vertices."""
    tube = design_tube(A, B, W_CUT, Box.symmetric([10.0, 2.0]), U, certificate=certificate)
    assert tube.verdict == "proved" and tube.W is W_CUT
    assert "interval hull" in tube.certificate.params["built_on"]
    assert tube.certificate.W.contains_set(W_CUT)
    if certificate == "lmi-logdet":  # proved against the polytope itself, by its vertices
        assert tube.certificate.W is W_CUT
        assert check_rpi(tube.E, tube.A_cl, W_CUT).proved
    run = closed_loop(LinearPlant(A, B, W_CUT, seed=2, mode="extreme"), tube_mpc(tube, N=15),
                      x0=[-8.0, 0.0], steps=30, design=tube)
    assert run.certified_fraction == 1.0 and run.contained_fraction == 1.0


def test_boxes_still_take_the_box_path():
    tube = design_tube(A, B, W, Box.symmetric([10.0, 2.0]), U, certificate="mrpi-eps")
    assert tube.boxes and tube.tightened.X.dim == 2
    assert tube_mpc(tube, N=5, solver="fast", terminal=None).solver == "fast"


def test_an_emptied_row_is_named():
    K = np.array([[0.5, 1.0]])
    with pytest.raises(TighteningError, match=r"input constraints u0 max, u0 min are empty"):
        tighten_sets(X_CUT, U, 10 * K, Box.symmetric([0.3, 0.2]))
    thin = HPolytope(A=H_CUT, b=np.array([10.0, 10.0, 2.0, 2.0, -11.8]))  # a corner of width 0.2
    with pytest.raises(TighteningError, match=r"state constraint X row 4 is empty"):
        tighten_sets(thin, U, K, Box.symmetric([0.3, 0.2]))
    with pytest.raises(TighteningError, match="tightened state set is empty"):
        tighten_sets(X_CUT, U, K, Box.symmetric([0.3, 2.2]))  # no single row, but x2's pair


def test_non_polyhedral_constraint_sets_are_refused_with_the_fix():
    from workbench.sets import Ellipsoid

    with pytest.raises(TypeError, match="X must be a Box or an HPolytope"):
        design_tube(A, B, W, Ellipsoid(Q=np.eye(2)), U)
