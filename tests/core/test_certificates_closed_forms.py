"""Certificates on systems with known answers: scalar, diagonal, Raković et al. (2005) eq. (15)."""

import numpy as np
import pytest

from workbench.certificates import (box_iteration, certify, lmi_certificate, mrpi_outer,
                                    rpi_ellipsoid_lmi, truncated_sum, tube_radius, verify_rpi)
from workbench.sets import Box, Ellipsoid, Zonotope

RAKOVIC_A = np.array([[1.0, 1.0], [0.0, 1.0]]) + np.array([[1.0], [1.0]]) @ (-np.array([[1.17, 1.03]]))
RAKOVIC_W = Box.symmetric([1.0, 1.0])


@pytest.mark.parametrize("a,wbar", [(0.5, 1.0), (-0.8, 0.3), (0.95, 0.02)])
def test_scalar_minimal_rpi_is_the_closed_form_interval(a, wbar):
    A, W = np.array([[a]]), Box.symmetric([wbar])
    r = wbar / (1 - abs(a))
    box = box_iteration(A, W)
    assert box.set.extents()[0] == pytest.approx(r, rel=1e-12)
    F, rep = mrpi_outer(A, W, eps=1e-4)
    lo, hi = F.interval_hull()
    assert r - 1e-12 <= hi[0] <= r + 1e-4 and lo[0] == pytest.approx(-hi[0])
    # the heuristic tube radius is exact for a scalar (normal) system
    assert tube_radius(A, W).params["heuristic_radius"] == pytest.approx(r)
    # a 1-D ellipsoid is an interval: the best LMI ellipsoid approaches [-r, r]
    E = rpi_ellipsoid_lmi(A, W, "trace", grid=15, refine=15).shape
    assert np.sqrt(E[0, 0]) == pytest.approx(r, rel=2e-3)


def test_diagonal_system_with_box_disturbance_has_a_box_minimal_rpi():
    a = np.array([0.9, -0.5, 0.2])
    wbar = np.array([0.1, 1.0, 2.0])
    A, W = np.diag(a), Box.symmetric(wbar)
    s = wbar / (1 - np.abs(a))
    box = box_iteration(A, W)
    assert np.allclose(box.set.extents(), s)
    assert box.params["exact_test"] and box.params["paper_sufficient_test"]
    F, rep = mrpi_outer(A, W, eps=1e-5)
    lo, hi = F.interval_hull()
    assert np.all(hi >= s - 1e-12) and np.all(hi <= s + 1e-5)
    # the corners of the box are reached: F's support in (1,1,1) equals the box's, within eps
    d = np.ones(3)
    assert F.support(d) == pytest.approx(s.sum(), abs=3e-5)
    assert verify_rpi(box.set, A, W).passed


def test_box_iteration_reports_non_convergence_instead_of_looping():
    # a scaled 45° rotation is Schur (rho = 0.9) but rho(|A|) = 0.9·√2 > 1
    c = np.cos(np.pi / 4)
    A = 0.9 * np.array([[c, -c], [c, c]])
    assert max(abs(np.linalg.eigvals(A))) < 1
    cert = box_iteration(A, Box.symmetric([1.0, 1.0]))
    assert cert.set is None and "does not converge" in cert.status
    assert cert.params["rho_abs_Acl"] > 1 and not cert.params["exact_test"]


def test_paper_sufficient_test_is_stricter_than_the_exact_one():
    A = np.array([[0.5, 0.45], [0.3, 0.5]])  # row sums 0.95, 0.8: passes both
    B = np.array([[0.9, 0.2], [0.0, 0.9]])   # ||B||_inf = 1.1 but rho(|B|) = 0.9
    assert box_iteration(B, Box.symmetric([1.0, 1.0])).params["paper_sufficient_test"] is False
    cert = box_iteration(B, Box.symmetric([1.0, 1.0]))
    assert cert.set is not None and verify_rpi(cert.set, B, Box.symmetric([1.0, 1.0])).passed
    assert box_iteration(A, Box.symmetric([1.0, 1.0])).params["paper_sufficient_test"]


# s at the published eps from the definitions (exact rationals, tests/core/test_mrpi_precision.py):
# 6, 8, 10; the earlier absolute margin 1e-6 on alpha gave 11 at eps = 5e-5
@pytest.mark.slow
@pytest.mark.parametrize("eps,s_expected", [(1e-2, 6), (1e-3, 8), (5e-5, 10)])
def test_rakovic_2005_example_eq15(eps, s_expected):
    F, rep = mrpi_outer(RAKOVIC_A, RAKOVIC_W, eps=eps)
    s, alpha, M = rep["s"], rep["alpha"], rep["M"]
    assert s == s_expected
    assert alpha <= eps / (eps + M)
    # s is the smallest such s: one term fewer violates the stopping rule
    A_s1 = np.linalg.matrix_power(RAKOVIC_A, s - 1)
    alpha_prev = np.max(RAKOVIC_W.support(np.vstack([A_s1.T, -A_s1.T])) / 1.0)
    Fs_prev = truncated_sum(RAKOVIC_A, RAKOVIC_W, s - 1)
    M_prev = np.max(Fs_prev.support(np.vstack([np.eye(2), -np.eye(2)])))
    assert alpha_prev > eps / (eps + M_prev)
    # F(alpha, s) = Fs/(1 - alpha) contains Fs and lies within Fs ⊕ eps·B∞ (hence F∞ ⊕ eps·B∞)
    Fs = truncated_sum(RAKOVIC_A, RAKOVIC_W, s)
    D = np.random.default_rng(0).standard_normal((500, 2))
    hF, hFs = F.support(D), Fs.support(D)
    assert np.all(hF >= hFs - 1e-12)
    assert np.allclose(hF, hFs / (1 - alpha))
    assert np.all(hF <= hFs + eps * np.abs(D).sum(axis=1) + 1e-12)
    assert np.all(hF <= rep["relative_bound"] * hFs + 1e-12)  # F ⊆ (1 + ε/M)·F_s ⊆ (1 + ε/M)·F∞
    print(f"Rakovic eq. (15): eps = {eps:g}: s = {s}, alpha = {alpha:.4e}, M(s) = {M:.4f}")
    # boundary points of F under every vertex of W stay in F (judged by the zonotope LP gauge)
    P = F.support_point(np.random.default_rng(1).standard_normal((50, 2)))
    succ = (P @ RAKOVIC_A.T)[:, None, :] + RAKOVIC_W.vertices()[None, :, :]
    assert np.all(F.contains(succ.reshape(-1, 2), tol=1e-9))


def test_mrpi_raises_when_the_cap_on_s_is_hit():
    A = np.array([[0.99]])
    with pytest.raises(ValueError, match="s_max"):
        mrpi_outer(A, Box.symmetric([1.0]), eps=1e-6, s_max=50)


@pytest.mark.slow
def test_mrpi_lifts_a_flat_disturbance_and_says_so():
    A = 0.8 * np.array([[np.cos(0.5), -np.sin(0.5)], [np.sin(0.5), np.cos(0.5)]])
    W = Zonotope(G=[[0.0], [1.0]])  # a segment: no interior in R²
    F, rep = mrpi_outer(A, W, eps=1e-3)
    assert rep["lift"] is not None and "delta-box" in rep["absorbing_set"]
    assert verify_rpi(F, A, W).passed


def test_lmi_vertex_and_multiplier_forms_and_both_solvers_agree():
    A, W = RAKOVIC_A, RAKOVIC_W
    v = rpi_ellipsoid_lmi(A, W, "logdet", formulation="vertices")
    m = rpi_ellipsoid_lmi(A, W, "logdet", formulation="multipliers")
    scs = rpi_ellipsoid_lmi(A, W, "logdet", formulation="vertices", solver="SCS")
    vol = lambda X: 0.5 * np.linalg.slogdet(X)[1]  # noqa: E731
    # vertices are lossless in e; multipliers on the box are conservative: never smaller
    assert vol(m.shape) >= vol(v.shape) - 1e-6
    assert vol(scs.shape) == pytest.approx(vol(v.shape), abs=1e-3)
    for res in (v, m):
        assert verify_rpi(Ellipsoid(Q=res.shape), A, W).passed


def test_lmi_checks_the_multiplier_precondition():
    rho2 = max(abs(np.linalg.eigvals(RAKOVIC_A))) ** 2
    with pytest.raises(ValueError, match="rho"):
        rpi_ellipsoid_lmi(RAKOVIC_A, RAKOVIC_W, "trace", lam=0.9 * rho2)
    with pytest.raises(ValueError, match="Schur"):
        rpi_ellipsoid_lmi(np.array([[1.2]]), Box.symmetric([1.0]), "trace")


def test_lmi_ellipsoid_contains_the_minimal_rpi_set():
    cert = lmi_certificate(RAKOVIC_A, RAKOVIC_W, "trace")
    Fs = truncated_sum(RAKOVIC_A, RAKOVIC_W, 12)
    # every RPI set contains F∞ ⊇ Fs: compare support functions in many directions
    D = np.random.default_rng(2).standard_normal((400, 2))
    assert np.all(cert.set.support(D) >= Fs.support(D) - 1e-6)


@pytest.mark.slow
def test_every_verified_certificate_passes_an_independent_interior_sampling_check():
    rng = np.random.default_rng(5)
    for name in ("box-iteration", "lmi-trace", "lmi-logdet", "mrpi-eps", "lyapunov-paper",
                 "lyapunov-covariance", "tube-radius"):
        cert = certify(name, RAKOVIC_A, RAKOVIC_W)
        if not cert.verified:
            continue
        # interior points (convex combinations of boundary points) under random vertex disturbances
        P = cert.set.support_point(rng.standard_normal((600, 2)))
        X = 0.5 * (P[:300] + P[300:]) * rng.uniform(0.5, 1.0, (300, 1))
        X = np.vstack([X, P[:100]])
        Wv = RAKOVIC_W.vertices()[rng.integers(0, 4, len(X))]
        assert np.all(cert.set.contains(X @ RAKOVIC_A.T + Wv, tol=1e-6)), name


def test_bad_inputs_raise_clear_value_errors():
    with pytest.raises(ValueError, match="dimension"):
        certify("mrpi-eps", RAKOVIC_A, Box.symmetric([1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="not one of"):
        certify("polytope-magic", RAKOVIC_A, RAKOVIC_W)
    with pytest.raises(ValueError, match="Schur"):
        tube_radius(np.array([[1.5]]), Box.symmetric([1.0]))
    with pytest.raises(ValueError, match="eps"):
        mrpi_outer(RAKOVIC_A, RAKOVIC_W, eps=0.0)
    unstable = box_iteration(np.array([[1.5]]), Box.symmetric([1.0]))
    assert unstable.set is None and "does not converge" in unstable.status
