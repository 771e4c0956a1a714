"""Exact RPI verdicts, checked by methods written independently of ``workbench.certificates.exact``
(here and in tests/exact_checks.py).

Independent checks used below:
* ellipsoid E with polytopic W: for each vertex w the successor gauge² max_{‖z‖≤1} ‖Mz + b‖² is
  bounded above by the dual φ(λ) = λ + ‖b‖² + gᵀ(λI − MᵀM)⁻¹g for λ > λ_max, minimised on a grid
  of λ for every vertex at once (one Cholesky factor per λ), then by scipy's bounded scalar
  minimiser where the grid leaves it above 1 (np.linalg; no eigen-decomposition, no secular
  equation);
* 2-D zonotopes: vertices by sorting the generators by angle, facets from consecutive
  vertices, supports as maxima over vertices;
* α°(s) = min{α : AˢW ⊆ αW} for a box W as the largest W-gauge of Aˢv over the vertices v of W.
"""

import numpy as np
import pytest

from workbench.certificates import (CERTIFICATE_NAMES, certify, check_rpi, mrpi_outer, mrpi_proof,
    smallest_inflation)
from workbench.certificates.exact import polytope_vertices, trust_region_max
from workbench.certificates.export import export_certificate, load_certificate
from workbench.sets import Box, Ellipsoid, Zonotope

from workbench.control.tube import design_tube, tube_mpc
from workbench.simulation.closed_loop import LinearPlant, closed_loop

from exact_checks import (brute_alpha, check_proved_certificate, dual_gauge2,  # tests/exact_checks.py
    exact_facet_excess_2d)
from solve_faults import fail_every_seventh_solve
from systems import A as DI_A, B as DI_B, U as DI_U, W as DI_W, X as DI_X  # the README's double integrator
from systems import RAKOVIC_A, RAKOVIC_W, cartpole, lqr_gain, mpc_data, random_stable



# --------------------------------------------------------------------------- independent checks
def zonotope_vertices_2d(Z: Zonotope) -> np.ndarray:
    G = Z.G[:, np.linalg.norm(Z.G, axis=0) > 0].copy()
    G[:, G[1] < 0] *= -1  # all generators in the upper half-plane
    G[:, (G[1] == 0) & (G[0] < 0)] *= -1
    G = G[:, np.argsort(np.arctan2(G[1], G[0]))]
    start = Z.center - G.sum(axis=1)
    path = [start]
    for g in np.hstack([2 * G, -2 * G]).T:
        path.append(path[-1] + g)
    return np.array(path[:-1])


def facet_test_2d(Z: Zonotope, A: np.ndarray, W_vertices: np.ndarray) -> float:
    """max over facets of (h_{AZ ⊕ W}(a) − aᵀc)/(h_Z(a) − aᵀc), supports from vertices."""
    P = zonotope_vertices_2d(Z)
    edges = np.roll(P, -1, axis=0) - P
    normals = np.c_[edges[:, 1], -edges[:, 0]]
    normals = normals[np.linalg.norm(normals, axis=1) > 1e-14]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    c = Z.center
    h = lambda pts: (normals @ pts.T).max(axis=1)  # noqa: E731
    succ = (P @ A.T)[:, None, :] + W_vertices[None, :, :]
    return float(np.max((h(succ.reshape(-1, 2)) - normals @ c) / (h(P) - normals @ c)))


def brute_M(A: np.ndarray, s: int, r: np.ndarray) -> float:
    V = polytope_vertices(Box.symmetric(r))
    n = A.shape[0]
    tot = np.zeros(2 * n)
    D = np.vstack([np.eye(n), -np.eye(n)])
    for i in range(s):
        tot += (D @ np.linalg.matrix_power(A, i) @ V.T).max(axis=1)
    return float(tot.max())


# --------------------------------------------------------------------------- trust region
def test_trust_region_value_matches_brute_force_on_the_circle_hard_case_included():
    rng = np.random.default_rng(1)
    th = np.linspace(0, 2 * np.pi, 100001)
    Z = np.c_[np.cos(th), np.sin(th)]
    cases = [(rng.standard_normal((2, 2)), rng.standard_normal(2)) for _ in range(30)]
    cases += [(np.diag([1.0, 0.5]), np.array([0.0, 0.1])),  # hard case: g ⊥ top eigenvector
              (np.diag([1.0, 0.5]), np.array([0.0, 0.0])), (np.eye(2), np.array([0.3, 0.0]))]
    for M, b in cases:
        val, lam, Zs = trust_region_max(M.T @ M, (M.T @ b)[:, None], np.array([b @ b]))
        brute = np.max(np.sum((Z @ M.T + b) ** 2, axis=1))
        assert brute - 1e-9 <= val[0] <= brute * (1 + 1e-7) + 1e-9
        assert np.linalg.norm(Zs[:, 0]) <= 1 + 1e-12
        assert np.sum((M @ Zs[:, 0] + b) ** 2) == pytest.approx(brute, rel=1e-6, abs=1e-9)


def test_trust_region_agrees_with_the_independent_dual_in_12_dimensions():
    rng = np.random.default_rng(2)
    for _ in range(5):
        M = rng.standard_normal((12, 12)) / 4
        B = rng.standard_normal((12, 6))
        val, _, _ = trust_region_max(M.T @ M, M.T @ B, (B**2).sum(axis=0))
        ref = [dual_gauge2(M, B[:, j]) for j in range(6)]
        assert np.allclose(val, ref, rtol=1e-8)


# --------------------------------------------------------------------------- verdicts, closed forms
def test_scalar_interval_verdicts_at_the_closed_form_radius():
    """e⁺ = a e + w, |w| ≤ 1: [−r, r] is RPI iff |a| r + 1 ≤ r; growth (|a| r + 1)/r."""
    A, W = np.array([[0.5]]), Box.symmetric([1.0])
    for r, verdict in ((2.5, "proved"), (2.0 + 1e-12, "undecided"), (1.5, "refuted")):
        for E in (Ellipsoid(Q=[[r * r]]), Box.symmetric([r])):
            p = check_rpi(E, A, W)
            assert p.verdict == verdict, (type(E).__name__, r, p)
            assert p.growth == pytest.approx((0.5 * r + 1) / r, rel=1e-9)
            if verdict == "refuted":
                e, w = p.witness["e"], p.witness["w"]
                assert E.contains(e[None, :], tol=1e-12)[0] and abs(w[0]) <= 1 + 1e-12
                assert abs(0.5 * e[0] + w[0]) > r  # the witness really leaves E


def test_refuted_witness_is_a_real_counterexample():
    """The cart-pole's LQR loop, zonotope W: the paper's Lyapunov heuristic is refuted, and its witness
    (e ∈ E, w ∈ W) really leaves E with the reported one-step growth (spacecraft:
    tests/paper/test_paper_certificates.py)."""
    A_cl, W = GENERIC_CASES["cartpole-zonotope"]
    cert = certify("lyapunov-paper", A_cl, W, verify=False)
    assert cert.verdict == "refuted"
    e, w = cert.proof.witness["e"], cert.proof.witness["w"]
    E = cert.set
    assert E.gauge(e[None, :])[0] <= 1 + 1e-9 and W.contains(w[None, :], tol=1e-9)[0]
    assert E.gauge((A_cl @ e + w)[None, :])[0] == pytest.approx(cert.growth, rel=1e-6) and cert.growth > 1


# --------------------------------------------------------------------------- generic systems, every certificate
def _cartpole_loop() -> np.ndarray:
    A, B = cartpole()
    return A - B @ lqr_gain(mpc_data(A, B, 10, [2.0, 3.0, 0.5, 3.0], 10.0))


def _generic_cases() -> dict:
    A_cp, (A_rs, _) = _cartpole_loop(), random_stable(4, 2, seed=0, rho=0.9)
    rng = np.random.default_rng(1)
    # (a 4-D box W on the cart-pole is left out: its 16-vertex LMIs take a second on their own)
    return {"cartpole-zonotope": (A_cp, Zonotope(G=0.05 * rng.standard_normal((4, 2)))),
            "stable-box": (A_rs, Box.symmetric([0.1, 0.2, 0.1, 0.05])),
            "rakovic": (RAKOVIC_A, RAKOVIC_W)}


#: (A_cl, W) of generic closed loops: the cart-pole under LQR, a random stable 4-state A, Raković's.
GENERIC_CASES = _generic_cases()


@pytest.fixture(scope="module")
def generic_certs():
    return {(case, name): (A, W, certify(name, A, W, disturbance=case, verify=False))
            for case, (A, W) in GENERIC_CASES.items() for name in CERTIFICATE_NAMES}


def test_every_proved_certificate_passes_an_independent_exact_check_on_generic_systems(generic_certs):
    """As the spacecraft's (tests/paper/test_paper_certificates.py): each proved ellipsoid has
    independent growth ≤ 1 and > 1 when 2 % smaller; each proved mRPI has α°(s) < α < 1."""
    checked = 0
    for (case, name), (A, W, cert) in generic_certs.items():
        if cert.verdict != "proved":
            continue
        checked += check_proved_certificate(cert, name, A, W, (case, name))
    assert checked >= 7


def test_each_lmi_certificate_is_proved_with_margin_or_not_verified_on_generic_systems(generic_certs):
    for (case, name), (A, W, cert) in generic_certs.items():
        if name.startswith("lmi-"):
            assert cert.verdict in ("proved", "undecided"), (case, name)
            if cert.verified:
                assert cert.proof.growth <= 1 - 1e-9


def test_the_paper_heuristics_are_refuted_on_generic_systems(generic_certs):
    """The Lyapunov and tube-radius heuristics are not RPI here either: refuted, growth > 1, with
    a witness that really leaves the set."""
    for case in GENERIC_CASES:
        for name in ("lyapunov-paper", "lyapunov-covariance", "tube-radius"):
            A, W, cert = generic_certs[case, name]
            assert cert.verdict == "refuted" and cert.growth > 1, (case, name)
            e, w = cert.proof.witness["e"], cert.proof.witness["w"]
            assert cert.set.gauge((A @ e + w)[None, :])[0] > 1, (case, name)


def test_unproved_sets_are_never_verified_on_generic_systems(generic_certs):
    for (case, name), (A, W, cert) in generic_certs.items():
        assert cert.verified == (cert.verdict == "proved")
        if cert.heuristic:
            assert not cert.verified




# --------------------------------------------------------------------------- mRPI orientation
@pytest.mark.parametrize("A", [RAKOVIC_A, RAKOVIC_A.T], ids=["eq15", "eq15-transposed"])
@pytest.mark.parametrize("eps", [1e-2, 1e-3, 5e-5])
def test_mrpi_s_and_alpha_follow_the_definitions(A, eps):
    """Algorithm 1 with α = α°(s) + m(s), m(s) relative and round-off-sized: s is the smallest s
    meeting the rule."""
    from workbench.certificates.mrpi import ALPHA_REL_MARGIN

    r = RAKOVIC_W.radius
    F, rep = mrpi_outer(A, RAKOVIC_W, eps=eps)
    s = rep["s"]
    ALPHA_MARGIN = rep["alpha"] - rep["alpha_computed"]
    assert ALPHA_MARGIN == pytest.approx(rep["alpha_margin"], rel=1e-6)
    assert ALPHA_REL_MARGIN * rep["alpha_computed"] <= rep["alpha_margin"] * (1 + 1e-12) < 1e-9
    assert rep["alpha_computed"] == pytest.approx(brute_alpha(A, s, r), rel=1e-12, abs=1e-15)
    assert rep["M"] == pytest.approx(brute_M(A, s, r), rel=1e-12)
    assert brute_alpha(A, s, r) + ALPHA_MARGIN <= eps / (eps + brute_M(A, s, r))
    assert brute_alpha(A, s - 1, r) + ALPHA_MARGIN > eps / (eps + brute_M(A, s - 1, r))
    assert mrpi_proof(A, RAKOVIC_W, rep).proved
    # 2-D facet test, independent of the library: the relative margin leaves the growth below 1
    # by 1e-14 to 1e-12 here, at the float test's own round-off, so the float test can only say
    # "no violation beyond round-off"; the exact rational facet test proves every inequality
    assert facet_test_2d(F, A, polytope_vertices(RAKOVIC_W)) <= 1 + 1e-12
    assert exact_facet_excess_2d(F, A, RAKOVIC_W) < 0


def test_mrpi_rows_not_columns_on_random_nonsymmetric_schur_matrices():
    rng = np.random.default_rng(7)
    done = 0
    while done < 6:
        A = rng.standard_normal((3, 3))
        A *= rng.uniform(0.5, 0.9) / max(abs(np.linalg.eigvals(A)))
        r = rng.uniform(0.2, 2.0, 3)
        W = Box.symmetric(r)
        try:
            F, rep = mrpi_outer(A, W, eps=1e-3)
        except ValueError:
            continue
        s = rep["s"]
        assert rep["alpha_computed"] == pytest.approx(brute_alpha(A, s, r), rel=1e-10, abs=1e-14)
        assert mrpi_proof(A, W, rep).proved
        # every successor of every generator vertex direction stays inside: support inequality
        D = rng.standard_normal((2000, 3))
        assert np.all(F.support(D @ A) + W.support(D) <= F.support(D) + 1e-12)
        done += 1


# --------------------------------------------------------------------------- repair, export
def test_smallest_inflation_is_the_threshold():
    A, W = np.array([[0.5]]), Box.symmetric([1.0])
    t, proof = smallest_inflation(Ellipsoid(Q=[[1.0]]), A, W)
    assert proof.proved and t == pytest.approx(2.0, rel=1e-5) and t >= 2.0 * (1 + 1e-9)


def test_export_and_reload_round_trip(tmp_path):
    for name in ("lmi-logdet", "mrpi-eps", "lyapunov-paper", "box-iteration"):
        cert = certify(name, RAKOVIC_A, RAKOVIC_W, disturbance="unit-box", verify=False)
        path = export_certificate(cert, tmp_path)
        back = load_certificate(path)
        assert back.status == cert.verdict and back.certificate == name
        assert np.array_equal(back.A_cl, RAKOVIC_A)
        D = np.random.default_rng(0).standard_normal((50, 2))
        assert np.allclose(back.set.support(D), cert.set.support(D), rtol=1e-15)
        assert np.allclose(back.W.support(D), RAKOVIC_W.support(D))
        if name == "mrpi-eps":
            assert back.proof["s"] == cert.params["s"] and back.proof["alpha"] == cert.params["alpha"]
        # the reloaded set gets the same verdict from a fresh exact check (box-iteration: box E)
        if name != "mrpi-eps":
            assert check_rpi(back.set, back.A_cl, back.W).verdict == cert.verdict
    with pytest.raises(ValueError, match="no key|cannot read"):
        (tmp_path / "bad.json").write_text("{}")
        load_certificate(tmp_path / "bad.json")


# --------------------------------------------------------------------------- closed loop
def test_failed_solves_are_uncertified_never_contained(monkeypatch):
    """The core loop (``simulation.closed_loop``) on the README's double integrator, extreme W:
    a failed QP step is never certified and its containment is not claimed (NaN); a solved step
    is certified iff every premise held (the paper's loop: tests/paper/test_paper_certificates.py)."""
    fail_every_seventh_solve(monkeypatch)
    tube = design_tube(DI_A, DI_B, DI_W, DI_X, DI_U, certificate="lmi-logdet")
    run = closed_loop(LinearPlant(DI_A, DI_B, DI_W, seed=3, mode="extreme"), tube_mpc(tube, N=10),
                      x0=[-8.0, 0.0], steps=40, design=tube)
    f = run.frame.iloc[:-1]
    failed = f["fallback"] != "none"
    assert failed.sum() == len(range(3, len(f), 7))
    assert (f.loc[failed, "certified"] == 0).all() and f.loc[failed, "contained"].isna().all()
    assert (f.loc[failed, "qp_solved"] == 0).all() and (f.loc[~failed, "qp_solved"] == 1).all()
    rest = f.loc[~failed, ["E_proved", "w_in_W", "contained"]]
    assert (f.loc[~failed, "certified"] == (rest == 1).all(axis=1).astype(float)).all()
    m = run.metrics
    assert m.certified_steps == (f["certified"] == 1).sum() and m.premise_failures["qp_solved"] == failed.sum()
    assert run.contained_fraction == pytest.approx(f.loc[~failed, "contained"].mean())
