"""Switched-delay certificates: an independent exact check of every proved mode, JSR bounds,
zero exits under adversarial delays, the export records."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.certificates.switched import (jsr_lower_bound, switched_rpi_ellipsoid,
                                             zonotope_vertices)
from workbench.delay.lifted import lifted_error_modes
from workbench.sets import Zonotope

from exact_checks import ellipsoid_growth_bounds  # tests/exact_checks.py


def _small_lifted(seed: int, d_max: int):
    rng = np.random.default_rng(seed)
    A = np.array([[1.0, 1.0], [0.0, 1.0]])
    B = np.array([[0.5], [1.0]])
    K = np.array([[0.03, 0.25]]) * (1 + 0.05 * rng.standard_normal(2))
    modes, F = lifted_error_modes(A, B, K, d_max)
    return modes, Zonotope(G=F @ np.diag([0.1]))


@pytest.mark.parametrize("seed,d_max", [(0, 1), (1, 2)])
def test_every_proved_switched_certificate_passes_an_independent_exact_check_per_mode(seed, d_max):
    modes, W = _small_lifted(seed, d_max)
    cert = switched_rpi_ellipsoid(modes, W, d_max=d_max)
    assert cert.proved, cert.reason
    V = zonotope_vertices(W)
    for i, A in enumerate(modes):
        up, lo = ellipsoid_growth_bounds(cert.set.Q, A, V)
        assert up <= 1 + 1e-7, f"mode {i}: growth {up}"
        assert lo <= up + 1e-9
        assert cert.proof.parts[i].growth == pytest.approx(up, abs=1e-6)
        assert cert.api_proof.parts[i].proved
    # tight: shrinking the set by 2 % breaks it in some mode (the radius is minimal for the shape)
    worst = max(ellipsoid_growth_bounds(0.98 ** 2 * cert.set.Q, A, V)[1] for A in modes)
    assert worst > 1.0
    # arbitrary switching simulated from the origin never leaves E (it is a superset of the channel's)
    rng = np.random.default_rng(seed)
    Pinv = np.linalg.inv(cert.set.Q)
    eta = np.zeros((200, modes[0].shape[0]))
    for _ in range(200):
        s = rng.integers(0, len(modes), 200)
        w = V[rng.integers(0, len(V), 200)]
        eta = np.einsum("rij,rj->ri", np.array(modes)[s], eta) + w
        assert np.einsum("ri,ij,rj->r", eta, Pinv, eta).max() <= 1 + 1e-9


def test_jsr_lower_bound_is_exact_on_commuting_modes_and_blocks_the_sdp():
    # diagonal modes: JSR = max_i ρ(A_i), attained at length 1
    A1, A2 = np.diag([0.5, 0.9]), np.diag([0.95, 0.1])
    b = jsr_lower_bound([A1, A2], 4)
    assert b.value == pytest.approx(0.95) and b.switching == "arbitrary"
    # two stable modes whose product is unstable: no common quadratic Lyapunov function
    B1 = np.array([[0.0, 2.0], [0.0, 0.0]]) + 0.1 * np.eye(2)
    B2 = B1.T
    b = jsr_lower_bound([B1, B2], 4)
    assert b.value > 1 and max(abs(np.linalg.eigvals(B1))) < 1
    cert = switched_rpi_ellipsoid([B1, B2], Zonotope(G=np.eye(2)))
    assert cert.status == "no-certificate-exists" and cert.set is None and "no common quadratic" in cert.reason
    # constrained switching (σ' ≤ σ + 1) forbids 0 → 2: its bound never exceeds the arbitrary one
    modes, _ = _small_lifted(0, 2)
    assert jsr_lower_bound(modes, 5, d_max=2).value <= jsr_lower_bound(modes, 5).value + 1e-15


def test_switched_box_bound_is_rpi_for_every_mode_or_says_why_not():
    """Box iteration under arbitrary switching: |A_σ| s* + w̄ ≤ s* for every mode, checked here."""
    from workbench.certificates.switched import switched_box_bound
    from workbench.sets import Zonotope

    rng = np.random.default_rng(3)
    modes = [0.1 * rng.standard_normal((3, 3)) for _ in range(3)]
    W = Zonotope(G=0.1 * rng.standard_normal((3, 2)))
    b = switched_box_bound(modes, W)
    assert b.proved and b.rho_abs < 1
    s = b.set.radius
    wbar = np.abs(W.G).sum(axis=1)
    for A in modes:
        assert np.all(np.abs(A) @ s + wbar <= s * (1 + 1e-12))
    big = [np.array([[0.0, 1.1], [0.0, 0.0]]), np.array([[0.0, 0.0], [1.1, 0.0]])]  # each nilpotent
    b2 = switched_box_bound(big, Zonotope(G=np.eye(2)))
    assert not b2.proved and b2.set is None and "does not converge" in b2.reason


@pytest.mark.parametrize("d_max,schedule", [(1, "alternating"), (2, "random")])
def test_zero_exits_through_the_channel_on_a_double_integrator(d_max, schedule):
    """The tube law through the actuator channel itself (``simulation.linear``): with increments
    |Δv| ≤ 0.1 (the lifted W) the error state η never leaves the proved switched ellipsoid, on
    the largest delay jumps and on random (out-of-order) delays; increments 20 × larger do leave
    it, so the containment is not vacuous (the spacecraft's lifted Monte Carlo:
    tests/tools/test_paper_certified_delay.py)."""
    from workbench.delay.channel import delay_schedule
    from workbench.simulation.linear import tube_run_through_channel

    A, B = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[0.5], [1.0]])
    K = np.array([[0.03, 0.25]]) * (1 + 0.05 * np.random.default_rng(0).standard_normal(2))  # _small_lifted(0, ·)'s
    modes, F = lifted_error_modes(A, B, K, d_max)
    cert = switched_rpi_ellipsoid(modes, Zonotope(G=F @ np.diag([0.1])), d_max=d_max)
    assert cert.proved, cert.reason
    Pinv = np.linalg.inv(cert.set.Q)
    rng = np.random.default_rng(d_max)
    T, worst_out = 80, 0.0
    for run_index in range(10):
        delays = delay_schedule(schedule, T, d_max=d_max, seed=run_index)
        for scale, inside in ((0.1, True), (2.0, False)):
            dv = scale * rng.choice([-1.0, 1.0], (T, 1))  # vertices of the increment box: the worst case
            run = tube_run_through_channel(A, B, K, np.cumsum(dv, axis=0), delays, d_max)
            gauge = np.einsum("ki,ij,kj->k", run.eta, Pinv, run.eta)
            if inside:
                assert gauge.max() <= 1 + 1e-9, (run_index, gauge.max())
            else:
                worst_out = max(worst_out, gauge.max())
    assert worst_out > 1
