"""The mRPI theorem's proof at any precision and any offset (issues 24 item 5, 25 items 1 and 17).

* Raković et al. (2005), eq. (15) system: s at the published ε equals the smallest s of the
  definitions α°(s) ≤ ε/(ε + M(s)), computed here in exact rationals, independent of the library.
* A textbook cart-pole (ρ(|A_cl|) > 1, so A^s in fixed 30 digits was `undecided`) is `proved`.
* W's centre large against its radius (1 to 1e15): every `proved` set passes an exact rational
  facet test of A_cl F ⊕ W ⊆ F; the others are `undecided` with the reason.
"""

from __future__ import annotations

from fractions import Fraction as Fr

import numpy as np
import pytest
import scipy.linalg

from workbench.certificates import certify, mrpi_outer, mrpi_proof
from workbench.certificates.mrpi import ALPHA_REL_MARGIN
from workbench.sets import Box, Zonotope
from workbench.synthesis.lqr import spectral_radius

from exact_checks import exact_facet_excess_2d  # tests/exact_checks.py

RAKOVIC_A = np.array([[1.0, 1.0], [0.0, 1.0]]) + np.array([[1.0], [1.0]]) @ (-np.array([[1.17, 1.03]]))
RAKOVIC_W = Box.symmetric([1.0, 1.0])
#: Raković, Kerrigan, Kouramas & Mayne (2005), IEEE TAC 50(3), the eq. (15) example: s per ε.
PUBLISHED_S = {1e-2: 6, 1e-3: 8, 5e-5: 10}


def _mul(X, Y):
    n = len(X)
    return [[sum(X[i][k] * Y[k][j] for k in range(n)) for j in range(len(Y[0]))] for i in range(n)]


def definitional_s(A: np.ndarray, r: np.ndarray, eps: float, s_max: int = 60) -> tuple[int, Fr, Fr]:
    """The smallest s with α°(s) ≤ ε/(ε + M(s)) for the box W = {|w| ≤ r}, in exact rationals:
    α°(s) = max_i Σ_j |A^s_ij| r_j / r_i, M(s) = max_i Σ_{k<s} Σ_j |A^k_ij| r_j (W symmetric)."""
    n = A.shape[0]
    Af = [[Fr(x) for x in row] for row in A]
    rf = [Fr(x) for x in r]
    P = [[Fr(int(i == j)) for j in range(n)] for i in range(n)]
    sums = [Fr(0)] * n
    e = Fr(eps)
    for s in range(1, s_max + 1):
        sums = [sums[i] + sum(abs(P[i][j]) * rf[j] for j in range(n)) for i in range(n)]
        P = _mul(Af, P)
        a0 = max(sum(abs(P[i][j]) * rf[j] for j in range(n)) / rf[i] for i in range(n))
        M = max(sums)
        if a0 <= e / (e + M):
            return s, a0, M
    raise AssertionError("no s")


@pytest.mark.parametrize("eps", sorted(PUBLISHED_S))
def test_rakovic_example_gives_the_published_s_from_the_definitions(eps):
    s_def, a0, M = definitional_s(RAKOVIC_A, RAKOVIC_W.radius, eps)
    assert s_def == PUBLISHED_S[eps]
    F, rep = mrpi_outer(RAKOVIC_A, RAKOVIC_W, eps=eps)
    assert rep["s"] == s_def
    assert rep["alpha_computed"] == pytest.approx(float(a0), rel=1e-12)
    assert rep["M"] == pytest.approx(float(M), rel=1e-12)
    # the margin is relative and round-off-sized, and α still meets the ε-rule
    margin = rep["alpha"] - rep["alpha_computed"]
    assert ALPHA_REL_MARGIN * float(a0) * (1 - 1e-6) <= margin < 1e-9
    assert rep["alpha"] <= eps / (eps + rep["M"])
    proof = mrpi_proof(RAKOVIC_A, RAKOVIC_W, rep)
    assert proof.proved, proof.reason
    assert proof.details["bits"] >= 128 and proof.details["room"] > 0


def cart_pole(Ts: float = 0.05):
    """Textbook cart-pole (M = 1, m = 0.1, l = 0.5, g = 9.81) by ZOH at Ts, LQR with Q = I, R = 1."""
    M, m, l, g = 1.0, 0.1, 0.5, 9.81
    Ac = np.array([[0, 1, 0, 0], [0, 0, -m * g / M, 0], [0, 0, 0, 1], [0, 0, (M + m) * g / (M * l), 0]])
    Bc = np.array([[0.0], [1 / M], [0.0], [-1 / (M * l)]])
    E = scipy.linalg.expm(np.block([[Ac, Bc], [np.zeros((1, 5))]]) * Ts)
    A, B = E[:4, :4], E[:4, 4:]
    P = scipy.linalg.solve_discrete_are(A, B, np.eye(4), np.eye(1))
    K = np.linalg.solve(np.eye(1) + B.T @ P @ B, B.T @ P @ A)
    return A - B @ K


@pytest.mark.parametrize("radius", [[1e-3] * 4, [1e-3, 1e-2, 1e-3, 1e-2]])
def test_cart_pole_is_proved_at_adaptive_precision(radius):
    A = cart_pole()
    assert spectral_radius(np.abs(A)) > 1.2  # |A|^s grows: a fixed precision would run out
    W = Box.symmetric(radius)
    cert = certify("mrpi-eps", A, W, verify=False)
    assert cert.verdict == "proved", cert.proof.reason
    d = cert.proof.details
    s = cert.params["s"]
    assert s > 100
    # the digits scale with s·log10 ρ(|A|): more than the 30 that were fixed
    assert d["digits"] >= s * np.log10(spectral_radius(np.abs(A))) > 10
    assert d["digits"] > 30


# --------------------------------------------------------------------------- offsets
A_OFF = np.array([[0.6, 0.3], [-0.2, 0.5]])


def test_offset_sweep_never_proves_a_set_the_exact_test_refutes():
    r = np.array([0.01, 0.02])
    verdicts = {}
    for k in range(16):
        for base in (1.0, 3.0):
            t = base * 10.0**k
            W = Box.symmetric(r, t * r * np.array([1.0, -0.7]))
            cert = certify("mrpi-eps", A_OFF, W, verify=False)
            excess = exact_facet_excess_2d(cert.set, A_OFF, W)
            verdicts[t] = cert.verdict
            if cert.verdict == "proved":
                assert excess <= 0, f"centre/radius {t:g}: proved but the exact facet test fails by {float(excess):.3e}"
            else:
                assert cert.verdict == "undecided"
                assert "translation" in cert.proof.reason and "centre W at the origin" in cert.proof.reason
    # the translation is carried, not ignored: far offsets are proved by raising alpha within the ε-rule
    assert all(verdicts[t] == "proved" for t in verdicts if t <= 1e13)
    assert any(v == "undecided" for v in verdicts.values())  # ... and the float centre runs out at 1e14–1e15


def test_a_centre_that_is_not_the_fixed_point_is_not_proved():
    W = Box.symmetric([0.01, 0.02], [5.0, -3.0])
    cert = certify("mrpi-eps", A_OFF, W, verify=False)
    assert cert.verdict == "proved"
    shifted = cert.set.translate(np.array([1e-9, 0.0]))  # a centre off the fixed point by 1e-9
    p = mrpi_proof(A_OFF, W, cert.params, F=shifted)
    assert p.verdict == "undecided" and "translation" in p.reason
    assert exact_facet_excess_2d(shifted, A_OFF, W) > 0  # and rightly so


def test_a_tampered_generator_is_not_proved():
    cert = certify("mrpi-eps", RAKOVIC_A, RAKOVIC_W, verify=False)
    G = cert.set.G.copy()
    G[:, 0] *= 0.999
    p = mrpi_proof(RAKOVIC_A, RAKOVIC_W, cert.params, F=Zonotope(G=G))
    assert p.verdict == "undecided" and "round-off" in p.reason
    short = Zonotope(G=cert.set.G[:, :-2])
    assert "not F(alpha, s)" in mrpi_proof(RAKOVIC_A, RAKOVIC_W, cert.params, F=short).reason


def test_undecided_messages_name_what_would_settle_it():
    F, rep = mrpi_outer(RAKOVIC_A, RAKOVIC_W, eps=1e-3)
    rep_bad = {**rep, "alpha": rep["alpha_computed"] * (1 - 1e-6)}  # α below α°(s)
    p = mrpi_proof(RAKOVIC_A, RAKOVIC_W, rep_bad)
    assert p.verdict == "undecided"
    assert "A^s W ⊆ alpha W fails by" in p.reason and "a smaller eps or a larger s_max" in p.reason
    assert "require_proved" not in p.reason
    p = mrpi_proof(RAKOVIC_A, RAKOVIC_W, {**rep, "alpha": 1.0})
    assert "alpha < 1" in p.reason and "eps" in p.reason


def test_a_huge_w_against_an_absolute_eps_stops_early_with_the_reason():
    A = np.array([[0.9, 0.1], [0.0, 0.8]])
    W = Box.symmetric([1e20, 1e20])  # eps/(eps + M) ~ 1e-24: below the round-off floor of alpha
    with pytest.raises(ValueError, match="relative to W") as exc:
        mrpi_outer(A, W, eps=1e-3)
    assert "s_max" not in str(exc.value)
    # a relative eps works at that scale
    F, rep = mrpi_outer(A, W, eps=1e17)
    assert rep["s"] < 200


def test_one_stored_set_is_proved_once_and_a_changed_bit_is_proved_again(monkeypatch):
    """The ball-arithmetic check runs once per set (its arguments equal bit for bit), so a cache
    hit and design_tube re-deriving the same verdict do not repeat it; one generator changed in
    its last bit is checked afresh, and a shrunk set is not proved."""
    import functools

    from workbench.certificates import mrpi

    calls = []
    inner = mrpi._zonotope_check

    @functools.wraps(inner)
    def counting(*args):
        calls.append(1)
        return inner(*args)

    monkeypatch.setattr(mrpi, "_zonotope_check", counting)
    monkeypatch.setattr(mrpi, "_CHECKED", type(mrpi._CHECKED)())
    F, rep = mrpi_outer(RAKOVIC_A, RAKOVIC_W, eps=1e-3)
    first = mrpi_proof(RAKOVIC_A, RAKOVIC_W, rep, F=F)
    n_first = len(calls)
    assert first.proved and n_first >= 1
    again = mrpi_proof(RAKOVIC_A, RAKOVIC_W, rep, F=Zonotope(G=F.G.copy(), c=F.center.copy()))
    rebuilt = mrpi_proof(RAKOVIC_A, RAKOVIC_W, rep)  # the set rebuilt from the report: the same bits
    assert len(calls) == n_first
    assert again.to_json() == first.to_json()
    assert {k: v for k, v in rebuilt.to_json()["details"].items() if k != "set"} == first.to_json()["details"]
    G = F.G.copy()
    G[0, 0] = np.nextafter(G[0, 0], 0.0)
    nudged = mrpi_proof(RAKOVIC_A, RAKOVIC_W, rep, F=Zonotope(G=G, c=F.center))
    assert len(calls) > n_first and nudged.proved
    shrunk = mrpi_proof(RAKOVIC_A, RAKOVIC_W, rep, F=Zonotope(G=0.9 * F.G, c=F.center))
    assert not shrunk.proved


def test_stored_ellipsoids_other_than_the_constructions_are_not_proved():
    """For an ellipsoidal W the shapes' round-off is bounded a priori for mrpi_outer's own
    computation, so only those shapes (bit for bit, also after a JSON round trip) are proved:
    shrunk ellipsoids are not RPI and must not be called proved."""
    import json

    from workbench.certificates.export import set_from_json, set_to_json
    from workbench.sets import Ellipsoid, MinkowskiSum

    A = np.array([[0.5, 0.2], [0.0, 0.6]])
    W = Ellipsoid(Q=np.diag([1.0, 0.5]), c=np.array([3.0, -1.0]))
    cert = certify("mrpi-eps", A, W)
    assert cert.verdict == "proved"
    back = set_from_json(json.loads(json.dumps(set_to_json(cert.set))), 2)
    assert mrpi_proof(A, W, cert.params, F=back).proved
    shrunk = MinkowskiSum([Ellipsoid(Q=0.01 * E.Q, c=E.center) for E in cert.set.sets], cert.set.offset)
    p = mrpi_proof(A, W, cert.params, F=shrunk)
    assert p.verdict == "undecided" and "not the shapes" in p.reason
