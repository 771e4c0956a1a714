"""A Tube-MPC a user can configure and trust: the terminal set (γ in closed form, invariant),
checked arguments, the infeasible first step named, names and Ts, save/load with a re-proof."""

import json
import warnings

import numpy as np
import pytest
import scipy.linalg

from workbench.certificates import certify
from workbench.certificates.export import export_certificate, load_certificate
from workbench.control import TubeDesign, design_tube, tube_mpc
from workbench.control.tube import InfeasibleStartError, InfeasibleStartWarning
from workbench.sets import Box, HPolytope
from workbench.simulation import LinearPlant, closed_loop
from workbench.synthesis.lqr import dlqr

from systems import A, B, U, W, X  # tests/systems.py: the README's double integrator


@pytest.fixture(scope="module")
def tube():
    return design_tube(A, B, W, X, U, certificate="mrpi-eps", state_names=("pos", "vel"),
                       input_names=("acc",), Ts=1.0)


def _rows(t, K):
    """Tightened rows in z: ±e_i ≤ (x_max, −x_min) and ∓K z ≤ (u_max, −u_min)."""
    H = np.vstack([np.eye(2), -np.eye(2), -K, K])
    h = np.r_[t.x_max, -np.asarray(t.x_min), t.u_max, -np.asarray(t.u_min)]
    return H, h


def test_terminal_set_is_on_by_default_with_the_closed_form_gamma(tube):
    ctrl = tube_mpc(tube, N=15)
    Xf = ctrl.terminal_set
    assert Xf is not None
    _, P = dlqr(A, B, np.eye(2), np.eye(1))
    np.testing.assert_allclose(ctrl.P, P, rtol=1e-12)  # K is LQR(Q, R): the DARE P
    H, h = _rows(tube.tightened, np.asarray(tube.K))
    gamma = min(h[i] ** 2 / (H[i] @ np.linalg.solve(P, H[i])) for i in range(len(h)))
    assert Xf.level == pytest.approx(gamma, rel=1e-12)


def test_terminal_set_is_invariant_inside_the_tightened_constraints(tube):
    """Independent check: boundary samples of X_f map into X_f under A − BK, and the
    per-row maximum over X_f (x_ref + √γ P⁻¹Hᵢ/√(HᵢP⁻¹Hᵢ)) meets every tightened row."""
    ctrl = tube_mpc(tube, N=15)
    P, gamma, K = ctrl.P, ctrl.terminal_set.level, np.asarray(tube.K)
    L = np.linalg.cholesky(P)  # P = L Lᵀ; z = √γ L⁻ᵀ v on the unit circle is on the boundary
    ang = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    Z = np.sqrt(gamma) * scipy.linalg.solve_triangular(L.T, np.c_[np.cos(ang), np.sin(ang)].T).T
    assert np.allclose(np.einsum("ki,ij,kj->k", Z, P, Z), gamma)
    Zn = Z @ tube.A_cl.T
    assert np.all(np.einsum("ki,ij,kj->k", Zn, P, Zn) <= gamma * (1 + 1e-12))
    H, h = _rows(tube.tightened, K)
    top = []
    for Hi, hi in zip(H, h):
        zstar = np.sqrt(gamma) * np.linalg.solve(P, Hi) / np.sqrt(Hi @ np.linalg.solve(P, Hi))
        top.append(Hi @ zstar - hi)  # the row's maximum over X_f minus its bound
        assert np.max(Z @ Hi) <= hi * (1 + 1e-9)
    assert max(top) <= 1e-9 and np.isclose(max(top), 0.0, atol=1e-9)  # γ is the largest: one row binds


def test_non_lqr_gain_uses_the_lyapunov_terminal_weight():
    K = np.array([[0.4, 1.0]])
    t = design_tube(A, B, W, X, U, K=K, certificate="mrpi-eps")
    ctrl = tube_mpc(t, N=15)
    A_cl = A - B @ K
    P = ctrl.P
    np.testing.assert_allclose(A_cl.T @ P @ A_cl - P + np.eye(2) + K.T @ K, 0, atol=1e-9)


def test_the_readme_loop_is_certified_with_the_terminal_set(tube):
    run = closed_loop(LinearPlant(A, B, W, seed=1), tube_mpc(tube, N=15), x0=[-8.0, 0.0], steps=40,
                      design=tube)
    assert run.certified_fraction == 1.0 and run.contained_fraction == 1.0


@pytest.mark.parametrize("kw, exc, match", [
    ({"N": 2.5}, TypeError, "N must be a positive integer"),
    ({"N": 0}, ValueError, "N must be a positive integer"),
    ({"N": True}, TypeError, "N must be a positive integer"),
    ({"N": 5, "Q": np.eye(3)}, ValueError, r"Q must be 2x2"),
    ({"N": 5, "Q": [[1.0, 0.5], [0.0, 1.0]]}, ValueError, "Q must be symmetric"),
    ({"N": 5, "Q": -np.eye(2)}, ValueError, "Q must be positive semidefinite"),
    ({"N": 5, "R": [[0.0]]}, ValueError, "R must be positive definite"),
    ({"N": 5, "P": np.eye(2)}, ValueError, r"P does not satisfy"),
    ({"N": 5, "terminal": "maximal"}, ValueError, "terminal must be 'lqr' or None"),
    ({"N": 5, "x_ref": [1.0, 1.0]}, ValueError, "x_ref to be an equilibrium"),
])
def test_bad_mpc_arguments_are_refused_with_a_message(tube, kw, exc, match):
    with pytest.raises(exc, match=match):
        tube_mpc(tube, **kw)


def test_deprecated_terminal_set_keyword_still_works(tube):
    with pytest.warns(DeprecationWarning, match="terminal_set"):
        ctrl = tube_mpc(tube, N=5, terminal_set=False)
    assert ctrl.terminal_set is None


def test_infeasible_first_step_warns_once_naming_the_binding_constraint(tube):
    ctrl = tube_mpc(tube, N=3)  # X_f is out of reach from x0 in 3 steps
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        closed_loop(LinearPlant(A, B, W, seed=1), ctrl, x0=[-8.0, 0.0], steps=4, design=tube)
    msgs = [str(w.message) for w in rec if issubclass(w.category, InfeasibleStartWarning)]
    assert len(msgs) == 1 and "terminal set" in msgs[0] and "[-8.  0.]" in msgs[0]
    ctrl = tube_mpc(tube, N=3, terminal=None, on_infeasible="raise")
    with pytest.raises(InfeasibleStartError, match="binding constraint is acc max"):
        ctrl.reset()
        ctrl.command(np.array([-9.5, -1.7]))


def test_names_and_Ts_are_carried(tube):
    assert tube.state_names == ("pos", "vel") and tube.input_names == ("acc",) and tube.Ts == 1.0
    plain = design_tube(A, B, W, X, U, certificate="mrpi-eps")
    assert plain.state_names == ("x0", "x1") and plain.input_names == ("u0",) and plain.Ts is None
    with pytest.raises(ValueError, match="state_names: expected 2 names"):
        design_tube(A, B, W, X, U, state_names=("a",))


def test_a_statespace_is_taken_with_its_sample_time():
    class SS:  # python-control's duck type (A, B, dt)
        def __init__(self):
            self.A, self.B, self.dt = A, B, 0.5

    t = design_tube(SS(), W, X, U, certificate="mrpi-eps")
    assert t.Ts == 0.5 and np.array_equal(t.A, A) and t.verdict == "proved"


def test_save_load_round_trip_is_the_same_design(tube, tmp_path):
    path = tube.save(tmp_path / "tube.json")
    back = TubeDesign.load(path)
    assert back.verdict == "proved" and back.certificate.params["stored_status"] == "proved"
    for name in ("A", "B", "K", "Q", "R", "P"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tube, name))
    np.testing.assert_array_equal(back.E.G, tube.E.G)
    np.testing.assert_array_equal(back.tightened.x_max, tube.tightened.x_max)
    np.testing.assert_array_equal(back.tightened.u_min, tube.tightened.u_min)
    assert (back.state_names, back.input_names, back.Ts) == (tube.state_names, tube.input_names, tube.Ts)
    assert back.policy["certificate"] == "mrpi-eps"
    assert load_certificate(path).certificate == "mrpi-eps"  # the certificate format itself


def test_polytopic_constraints_round_trip(tmp_path):
    Xp = HPolytope(A=[[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1]], b=[10, 10, 2, 2, 8])
    t = design_tube(A, B, W, Xp, U, certificate="mrpi-eps")
    back = TubeDesign.load(t.save(tmp_path / "p.json"))
    np.testing.assert_array_equal(back.tightened.h_x, t.tightened.h_x)


def test_a_tampered_file_is_refused_or_loads_as_not_proved(tube, tmp_path):
    path = tube.save(tmp_path / "tube.json")
    doc = json.loads(path.read_text())
    doc["set"]["generators"] = (0.5 * np.asarray(doc["set"]["generators"])).tolist()  # E shrunk ×0.5
    assert doc["status"] == "proved"  # the stored verdict still says proved: it is not used
    bad = tmp_path / "tampered.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="refuted, not proved"):
        TubeDesign.load(bad)
    assert TubeDesign.load(bad, require_proved=False).verdict == "refuted"


def test_a_loaded_certificate_goes_back_into_design_tube(tmp_path):
    K, _ = dlqr(A, B, np.eye(2), np.eye(1))
    cert = certify("lmi-logdet", A - B @ K, W, disturbance="mine", verify=False)
    loaded = load_certificate(export_certificate(cert, tmp_path))
    t = design_tube(A, B, None, X, U, certificate=loaded)
    assert t.verdict == "proved" and t.certificate.name == "lmi-logdet"
    t2 = TubeDesign.from_certificate(loaded, A, B, X, U)
    np.testing.assert_array_equal(t2.tightened.x_max, t.tightened.x_max)
    with pytest.raises(ValueError, match="not built for this A - BK"):
        design_tube(A, B, None, X, U, K=np.array([[0.4, 1.0]]), certificate=loaded)
    with pytest.raises(ValueError, match="not contained in the loaded certificate's own W"):
        design_tube(A, B, Box.symmetric([0.5, 0.5]), X, U, certificate=loaded)


@pytest.mark.parametrize("args, exc, match", [
    ((A, B, np.array([0.05, 0.1]), X, U), TypeError, r"W is a ndarray, not a set; wrap it .*Box\.symmetric"),
    ((A, B, W, [10.0, 2.0], U), TypeError, r"X is a list, not a set"),
    ((A, B, Box.symmetric([1.0]), X, U), ValueError, r"W has dimension 1, expected 2"),
    ((A, B, W, X, Box.symmetric([1.0, 1.0])), ValueError, r"U has dimension 2, expected 1 \(the input dimension m"),
    ((A, np.ones((3, 1)), W, X, U), ValueError, r"B must have shape \(2, m\)"),
])
def test_design_mistakes_name_the_argument(args, exc, match):
    with pytest.raises(exc, match=match):
        design_tube(*args)


def test_a_destabilising_gain_names_rho():
    with pytest.raises(ValueError, match=r"rho\(A - BK\) = .* >= 1"):
        design_tube(A, B, W, X, U, K=np.array([[-1.0, 0.0]]))
