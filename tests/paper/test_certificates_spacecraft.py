"""On the paper's 12-state scenario: which of the paper's sets are RPI, and which are not.

Findings stated as tests (paper box W, upper ends of the printed ranges, angles read in deg):
* box fixed-point iteration: does not converge, ρ(|A_cl|) > 1 although ρ(A_cl) < 1;
* the paper's Lyapunov ellipsoid P = A_clᵀPA_cl + W: NOT RPI (an explicit successor leaves it);
* the covariance form P = A_cl P A_clᵀ + W: NOT RPI either;
* the paper's tube radius ‖w‖∞/(1 − ρ) ≈ 1.45 here (3.07 printed): its ∞-ball is NOT RPI, and the
  true sup ‖e‖∞ (minimal RPI set) is about 64;
* the LMI minimum-trace and minimum-volume ellipsoids and the mRPI ε-approximation: RPI, verified.
"""

import numpy as np
import pytest

from workbench.certificates import CERTIFICATE_NAMES
from workbench.paper.certificates import compute_certificate
from workbench.paper.disturbances import disturbance_set


@pytest.fixture(scope="module")
def W(scenario, paper_design):
    return disturbance_set("paper-box", scenario, paper_design).set


@pytest.fixture(scope="module")
def certs(scenario, paper_design, W, once):
    return once("spacecraft_certs", lambda: {
        n: compute_certificate(n, scenario, W, paper_design) for n in CERTIFICATE_NAMES})


def _successor_outside(E, A, W):
    """A witness e ∈ E, w ∈ W with A e + w ∉ E, found in the direction of worst support excess."""
    rng = np.random.default_rng(0)
    D = rng.standard_normal((4000, A.shape[0]))
    excess = E.support(D @ A) + W.support(D) - E.support(D)
    eta = D[np.argmax(excess)]
    e, w = E.support_point(eta @ A), W.support_point(eta)
    return e, w, A @ e + w


@pytest.mark.slow
def test_box_iteration_does_not_converge_and_reports_both_tests(certs, paper_design):
    c = certs["box-iteration"]
    assert c.set is None and "does not converge" in c.status
    assert paper_design.rho < 1 < c.params["rho_abs_Acl"] < c.params["inf_norm_abs_Acl"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["lyapunov-paper", "lyapunov-covariance"])
def test_lyapunov_ellipsoids_are_not_rpi(certs, paper_design, W, name):
    c = certs[name]
    assert c.heuristic and not c.verified
    e, w, nxt = _successor_outside(c.set, paper_design.A_cl, W)
    assert c.set.contains(e, tol=1e-9) and W.contains(w, tol=1e-9)
    assert not c.set.contains(nxt)  # an explicit counterexample to A_cl E ⊕ W ⊆ E
    assert c.verification.worst_excursion > 2.0


@pytest.mark.slow
def test_paper_tube_radius_is_not_a_bound(certs):
    c = certs["tube-radius"]
    p = c.params
    assert not c.verified
    assert p["heuristic_radius"] == pytest.approx(0.052 / (1 - p["rho"]))
    # rigorous bracket of sup ‖e‖∞ from e0 = 0 (F_s ⊆ F∞ ⊆ F(α, s)) lies far above the heuristic
    assert p["mrpi_lower"] <= p["mrpi_upper"] <= p["sum_norm_bound"] * (1 + 1e-9)
    assert p["mrpi_lower"] > 10 * p["heuristic_radius"]
    assert p["transient_factor"] > 1.0


@pytest.mark.slow
@pytest.mark.parametrize("name", ["lmi-trace", "lmi-logdet", "mrpi-eps"])
def test_rigorous_sets_are_rpi_and_pass_an_independent_sampling_check(certs, paper_design, W, name):
    c = certs[name]
    assert c.verified and not c.heuristic
    A = paper_design.A_cl
    rng = np.random.default_rng(11)
    # independent of the verifier's sampling: interior and boundary points, random W vertices
    P = c.set.support_point(rng.standard_normal((40, 12)))
    X = np.vstack([P[:20], 0.5 * (P[:20] + P[20:])])
    Wv = W.center + rng.choice([-1.0, 1.0], (len(X), 12)) * W.radius
    assert np.all(c.set.contains(X @ A.T + Wv, tol=1e-5))


@pytest.mark.slow
def test_lmi_logdet_is_fast_and_scaled(certs):
    c = certs["lmi-logdet"]
    assert c.params["lambda"] > c.params["rho2"]
    assert c.params["lmi_min_eigenvalue"] > -1e-6
    assert c.status == "optimal"


@pytest.mark.slow
def test_mrpi_is_the_least_conservative_rigorous_set(certs):
    """F(α, s) ⊆ any RPI set up to ε in every direction; in particular inside the LMI ellipsoid."""
    F, E = certs["mrpi-eps"].set, certs["lmi-logdet"].set
    D = np.random.default_rng(4).standard_normal((500, 12))
    eps = certs["mrpi-eps"].params["eps"]
    assert np.all(F.support(D) <= E.support(D) + eps * np.abs(D).sum(axis=1) + 1e-9)


@pytest.mark.slow
def test_exactly_the_rigorous_sets_are_verified(certs):
    verified = {n for n, c in certs.items() if c.verified}
    assert verified == {"lmi-trace", "lmi-logdet", "mrpi-eps"}


def test_certificate_names_are_complete():
    assert set(CERTIFICATE_NAMES) == {"box-iteration", "lyapunov-paper", "lyapunov-covariance",
                                      "lmi-trace", "lmi-logdet", "mrpi-eps", "tube-radius"}


@pytest.mark.slow
def test_delay_induced_mrpi_is_verified(scenario, paper_design):
    c = compute_certificate("mrpi-eps", scenario, "delay-induced", paper_design)
    assert c.params["lift"] is not None  # B·box has no interior in R¹²: the lift is stated
    assert c.verified
