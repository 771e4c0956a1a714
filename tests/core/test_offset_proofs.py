"""Offsets in W: no `proved` ellipsoid that a 60-digit check refutes, at any centre/radius.

W = w_c + [−r, r] with |w_c|/r from 1 to 1e15, E = {x : (x − c)ᵀQ⁻¹(x − c) ≤ 1} from
``lmi-trace`` / ``lmi-logdet``. The independent check works in mpmath at 60 digits on the
stored floats converted exactly (a box's corners are lo/hi themselves): with Q = LLᵀ,
M = L⁻¹A L and, per corner v of W, b = L⁻¹(A c + v − c), the one-step growth is
γ² = max_v max_{‖z‖≤1} ‖Mz + b‖² (the successor gauge is convex in w, so a corner is worst).

* Upper bound (confirms): for any λ > λ_max(MᵀM), ‖Mz + b‖² ≤ λ + ‖b‖² + gᵀ(λI − MᵀM)⁻¹g with
  g = Mᵀb on ‖z‖ ≤ 1 (the S-procedure / trust-region dual: λ‖z‖² ≤ λ and the concave
  remainder is maximised in closed form), evaluated at the secular root found by bisection.
* Lower bound (refutes): the primal point z = (λI − MᵀM)⁻¹g, ‖z‖ ≤ 1, and a dense sampling
  of the unit circle / sphere.
"""

from __future__ import annotations

import itertools

import mpmath as mp
import numpy as np
import pytest

from workbench.certificates import certify
from workbench.certificates.exact import check_rpi
from workbench.sets import Box, Ellipsoid

mp.mp.dps = 60
OFFSETS = [10.0**k for k in range(16)]
SYSTEMS = {
    "2-state": (np.array([[0.9, 0.2], [-0.1, 0.7]]), np.array([0.1, 0.05]), np.array([1.0, -0.5])),
    "3-state": (np.array([[0.8, 0.1, 0.0], [-0.2, 0.6, 0.3], [0.05, 0.0, 0.5]]),
                np.array([0.02, 0.05, 0.01]), np.array([1.0, -0.7, 0.3])),
}


def _mpf(x: float) -> mp.mpf:
    return mp.mpf(float(x))  # exact: a double has 53 bits, 60 digits hold ~199


def growth_60(E: Ellipsoid, A: np.ndarray, W: Box, samples: int = 720) -> tuple[mp.mpf, mp.mpf]:
    """(lower, upper) bounds on the one-step growth γ of E under (A, W), in 60-digit arithmetic."""
    n = A.shape[0]
    Am = mp.matrix([[_mpf(v) for v in row] for row in A])
    Q = mp.matrix([[_mpf(v) for v in row] for row in E.Q])
    Q = (Q + Q.T) / 2
    c = mp.matrix([_mpf(v) for v in E.center])
    L = mp.cholesky(Q)
    Li = mp.inverse(L)
    M = Li * Am * L
    H = M.T * M
    h, V = mp.eigsy(H)
    hmax = max(h[i] for i in range(n))
    corners = [[_mpf(W.lo[i]) if s[i] < 0 else _mpf(W.hi[i]) for i in range(n)]
               for s in itertools.product((-1, 1), repeat=n)]
    rng = np.random.default_rng(0)
    dirs = rng.standard_normal((samples, n))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    lo_best, up_best = mp.mpf(0), mp.mpf(0)
    for v in corners:
        b = Li * (Am * c + mp.matrix(v) - c)
        g = M.T * b
        gt = V.T * g
        beta = (b.T * b)[0]

        def psi(lam):
            return mp.fsum(gt[i] ** 2 / (lam - h[i]) ** 2 for i in range(n))

        # bisection for the secular root ψ(λ) = 1 on (h_max, h_max + ‖g‖ + 1]
        a, z = hmax, hmax + mp.norm(g) + 1
        for _ in range(400):
            mid = (a + z) / 2
            if psi(mid) > 1:
                a = mid
            else:
                z = mid
        lam = z + mp.mpf(10) ** -50  # strictly above h_max: a valid dual point
        upper = lam + beta + mp.fsum(gt[i] ** 2 / (lam - h[i]) for i in range(n))
        zt = mp.matrix([gt[i] / (lam - h[i]) for i in range(n)])
        zp = V * zt
        nz = mp.norm(zp)
        if nz > 1:
            zp = zp / nz
        lower = mp.norm(M * zp + b) ** 2
        for d in dirs:  # dense boundary sampling (can only refute)
            zd = mp.matrix([_mpf(x) for x in d])
            lower = max(lower, mp.norm(M * zd + b) ** 2)
        lo_best, up_best = max(lo_best, lower), max(up_best, upper)
    return mp.sqrt(lo_best), mp.sqrt(up_best)


def _W(radius: np.ndarray, direction: np.ndarray, t: float) -> Box:
    return Box.symmetric(radius, t * radius * direction)


@pytest.mark.parametrize("system", ["2-state", pytest.param("3-state", marks=pytest.mark.slow)])
@pytest.mark.parametrize("name", ["lmi-trace", "lmi-logdet"])
def test_offset_sweep_no_proved_ellipsoid_is_refuted_in_60_digits(name, system):
    A, r, direction = SYSTEMS[system]
    verdicts = {}
    for t in OFFSETS:
        W = _W(r, direction, t)
        cert = certify(name, A, W)
        verdicts[t] = (cert.verdict, cert.proof.verdict)
        if cert.proof.verdict == "proved":  # the proof's own verdict, before the sampled pass
            lower, upper = growth_60(cert.set, A, W, samples=16)
            assert lower <= 1, f"{name} {system} centre/radius {t:g}: proved, 60-digit growth >= {mp.nstr(lower, 15)}"
            assert upper <= 1, f"{name} {system} centre/radius {t:g}: proved, 60-digit bound {mp.nstr(upper, 15)}"
            assert float(upper) <= cert.proof.growth + 10 * cert.proof.margin
        else:
            assert cert.verdict != "proved"
    # small offsets stay proved (the offset is carried exactly, not charged as round-off)
    assert all(verdicts[t] == ("proved", "proved") for t in OFFSETS if t <= 1e8), verdicts


def _naive_fixed_point(A, w):
    return np.linalg.solve(np.eye(A.shape[0]) - A, w)


def test_a_tight_ellipsoid_at_every_offset_agrees_with_60_digits():
    """E shrunk until the centred growth is 1 − 1e-8, centred at the plain float solve of
    (I − A)c = w_c: at centre/radius ≥ 1e8 the residual A c + w_c − c (exact) moves the growth by
    more than the margin, and at 1e15 past 1 (the former float subtraction said `proved` there,
    growth 0.994 against 1.0038). The exact check must match the 60-digit growth to its margin:
    never proved above 1, never refuted below."""
    A, r, direction = SYSTEMS["2-state"]
    base = certify("lmi-trace", A, Box.symmetric(r), verify=False).set
    lo, hi = 0.5, 1.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if check_rpi(base.scaled(mid), A, Box.symmetric(r)).growth > 1 - 1e-8 else (lo, mid)
    Q = base.scaled(hi).Q
    verdicts = {}
    for t in OFFSETS:
        W = _W(r, direction, t)
        E = Ellipsoid(Q=Q, c=_naive_fixed_point(A, W.center))
        p = check_rpi(E, A, W)
        lower, upper = growth_60(E, A, W, samples=8)
        verdicts[t] = p.verdict
        if p.proved:
            assert upper <= 1, (t, p.growth, mp.nstr(upper, 15))
        if p.refuted:
            assert lower > 1, (t, p.growth_lower, mp.nstr(lower, 15))
        assert abs(float(upper) - p.growth) <= 10 * p.roundoff + 1e-12, (t, p.growth, mp.nstr(upper, 15))
    assert verdicts[1e15] == "refuted" and all(verdicts[t] == "proved" for t in OFFSETS if t <= 1e7)


def test_a_box_e_facet_test_carries_the_offset():
    """box-iteration at offsets: every proved box passes the exact rational facet test."""
    from fractions import Fraction as Fr

    A, r, direction = SYSTEMS["2-state"]
    for t in OFFSETS:
        W = _W(r, direction, t)
        cert = certify("box-iteration", A, W, verify=False)
        if cert.proof.verdict != "proved":
            continue
        E = cert.set
        lo, hi = [Fr(float(x)) for x in E.lo], [Fr(float(x)) for x in E.hi]
        wlo, whi = [Fr(float(x)) for x in W.lo], [Fr(float(x)) for x in W.hi]
        Af = [[Fr(float(x)) for x in row] for row in A]
        n = len(lo)
        for i in range(n):  # max/min of row i of A e + w over the boxes, exactly
            up = sum(max(Af[i][j] * lo[j], Af[i][j] * hi[j]) for j in range(n)) + whi[i]
            dn = sum(min(Af[i][j] * lo[j], Af[i][j] * hi[j]) for j in range(n)) + wlo[i]
            assert lo[i] <= dn and up <= hi[i], (t, i)
