"""Studies: exit-rate statistics against closed forms, and the mathematics the study tables show."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from workbench.sets import Box, Ellipsoid, Zonotope
from workbench.studies import get_study, run_study
from workbench.studies.containment import MODES, exit_statistics


# ----------------------------------------------------------------- containment: closed forms

@pytest.mark.parametrize("mode", MODES)
def test_minimal_rpi_box_of_a_diagonal_system_is_never_left(mode):
    # e⁺ = diag(a) e + w, |w_i| ≤ w̄_i: the minimal RPI set is the box w̄_i/(1 − |a_i|)
    a, wbar = np.array([0.5, -0.8, 0.9]), np.array([1.0, 0.2, 0.05])
    A, W = np.diag(a), Box.symmetric(wbar)
    mrpi = Box.symmetric(wbar / (1 - np.abs(a)))
    s = exit_statistics(A, W, mrpi, runs=40, steps=120, seed=1, mode=mode)
    assert s.exit_steps == 0 and s.runs_with_exit == 0 and s.worst_gauge <= 1 + 1e-9


@pytest.mark.parametrize("mode", ["radial", "normal"])
def test_a_shrunk_box_is_left_and_the_worst_gauge_is_the_shrink_factor(mode):
    # radial pushes give w_k = w̄·sign(e_k): e_k → w̄/(1 − a) monotonically, so the gauge of the
    # box shrunk by 3/4 tends to 4/3 exactly and the first exit happens at a computable step
    a, wbar = 0.5, 1.0
    A, W = a * np.eye(2), Box.symmetric(np.full(2, wbar))
    E = Box.symmetric(np.full(2, 0.75 * wbar / (1 - a)))
    s = exit_statistics(A, W, E, runs=10, steps=60, seed=0, mode=mode)
    assert s.runs_with_exit == 10
    assert s.worst_gauge == pytest.approx(4 / 3, rel=1e-9)
    # e_k = 2(1 − 0.5^k) > 1.5  ⇔  k ≥ 3: steps 3…60 are outside in every run
    assert s.exit_steps == 10 * (60 - 2)


def test_a_verified_lyapunov_level_set_is_never_left_while_the_papers_form_is():
    # non-normal A_cl: the ellipsoid E_r = {eᵀPe ≤ r²}, P from Aᵀ P A − P = −I, is RPI when
    # ‖A‖_P r + max_{w∈W} ‖w‖_P ≤ r (triangle inequality in the P-norm): an independent certificate
    A = np.array([[0.9, 0.5], [0.0, 0.8]])
    W = Box.symmetric(np.array([0.1, 0.1]))
    P = scipy.linalg.solve_discrete_lyapunov(A.T, np.eye(2))
    Lp = np.linalg.cholesky(P)
    normA = np.linalg.norm(Lp.T @ A @ np.linalg.inv(Lp.T), 2)
    assert normA < 1
    w_max = max(np.sqrt(v @ P @ v) for v in W.vertices())
    r = w_max / (1 - normA)
    E = Ellipsoid(Q=np.linalg.inv(P) * r ** 2)
    for mode in MODES:
        assert exit_statistics(A, W, E, runs=30, steps=150, seed=2, mode=mode).exit_steps == 0
    # the paper's form P = A_clᵀ P A_cl + diag(w̄²) read as an ellipsoid (semi-axes √λ(P)) is
    # not RPI here: extreme disturbances leave it
    Pp = scipy.linalg.solve_discrete_lyapunov(A.T, np.diag(W.extents() ** 2))
    s = exit_statistics(A, W, Ellipsoid(Q=Pp), runs=30, steps=150, seed=2, mode="normal")
    assert s.exit_steps > 0 and s.worst_gauge > 1


def test_zonotope_disturbances_are_its_extreme_points():
    # W = G·[−1, 1]² in R³ (flat): with A = 0 every e_k is a support point of W, so E = W is
    # never left and the gauge is exactly 1 at every step (vertices lie on the boundary)
    G = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    W = Zonotope(G=G)
    s = exit_statistics(np.zeros((3, 3)), W, W, runs=5, steps=4, seed=0, mode="random")
    assert s.exit_steps == 0 and s.worst_gauge == pytest.approx(1.0, abs=1e-7)


def test_exit_statistics_rejects_bad_arguments():
    W = Box.symmetric(np.ones(2))
    with pytest.raises(ValueError, match="mode"):
        exit_statistics(np.eye(2) * 0.5, W, W, runs=1, steps=1, seed=0, mode="worst")
    with pytest.raises(ValueError, match="runs and steps"):
        exit_statistics(np.eye(2) * 0.5, W, W, runs=0, steps=1, seed=0)


# ----------------------------------------------------------------- study registry

def test_unknown_study_names_the_choices():
    with pytest.raises(ValueError, match="delay-bound"):
        get_study("delay")
    with pytest.raises(ValueError, match="does not exist"):
        run_study("missing.toml")
