"""The proved linearisation-residual bound: against dense sampling and a hand-derived bound.

Planar case (checkable by hand): rotation about z only (φ = θ = ω_x = ω_y = 0, F_z = τ_x = τ_y = 0,
r_off = 0, isotropic J). Then ψ̇ = ω_z, ω̇_z = τ_z/J are linear (the RK4 map reproduces them
exactly, so their residual is 0 up to rounding), and v̇ = R_z(ψ)F/m. Linearised at rest
(F = 0), v̇_lin = F/m, so with RK4 a positive-weight quadrature in time over the stage values,

    |r_vx| ≤ Ts·sup(|cos ψ − 1||F_x| + |sin ψ||F_y|)/m,   |r_vy| likewise with x ↔ y,

where every RK4 stage value of ψ satisfies |ψ| ≤ Ψ = |ψ|max + Ts(|ω|max + Ts|τ|max/J).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.intervals import Interval
from workbench.spacecraft.linearize import linearize
from workbench.spacecraft.plant import Plant
from workbench.spacecraft.residual import (proved_residual_bound, rk4_enclosure, residual,
    sampled_residual)


def _planar():
    plant = Plant(mass=500.0, J=100.0 * np.eye(3), r_off=np.zeros(3), substeps=20)
    model = linearize(plant, np.zeros(12), np.zeros(6), 2.0)
    x_hi = np.zeros(12)
    x_hi[[0, 1, 3, 4]] = [10.0, 10.0, 0.5, 0.5]
    x_hi[8], x_hi[11] = 0.2, 0.02       # ψ, ω_z
    u_hi = np.array([20.0, 20.0, 0.0, 0.0, 0.0, 1.0])
    return plant, model, -x_hi, x_hi, -u_hi, u_hi


@pytest.mark.slow
def test_planar_rigid_body_bound_against_sampling_and_the_hand_bound():
    plant, model, xl, xh, ul, uh = _planar()
    rb = proved_residual_bound(plant, model, xl, xh, ul, uh)
    dense = sampled_residual(plant, model, xl, xh, ul, uh, samples=20000, corners=4096, seed=3)
    # sound: no sample above the proof
    assert np.all(dense <= rb.bound)
    # hand bound on the velocity residual
    Ts, m, J = 2.0, 500.0, 100.0
    Psi = xh[8] + Ts * (xh[11] + Ts * uh[5] / J)
    hand_v = Ts * ((1 - math.cos(Psi)) * uh[0] + math.sin(Psi) * uh[1]) / m
    assert dense[3] <= hand_v and dense[4] <= hand_v          # the hand bound holds
    assert rb.bound[3] <= 1.5 * hand_v and rb.bound[4] <= 1.5 * hand_v  # the proof is as tight
    # not loose: within a factor 3 of what sampling finds on the nonlinear components
    assert rb.bound[3] <= 3.0 * dense[3] and rb.bound[4] <= 3.0 * dense[4]
    # the linear components (ψ, ω_z, the unused axes) have a residual at rounding level only
    assert np.all(rb.bound[[2, 5, 6, 7, 8, 9, 10, 11]] < 1e-8)


@pytest.mark.slow
def test_enclosure_contains_the_float_map_and_a_non_isotropic_plant():
    # point intervals: the enclosure of Φ contains Plant.step at random points (J not isotropic)
    plant = Plant(mass=400.0, J=np.array([[90.0, 1.0, 0.5], [1.0, 110.0, -2.0], [0.5, -2.0, 130.0]]),
                  r_off=np.array([0.01, -0.02, 0.03]), substeps=10)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = rng.uniform(-0.3, 0.3, 12)
        u = rng.uniform(-5, 5, 6)
        enc = rk4_enclosure(plant, [Interval(v) for v in np.r_[x, u]], 2.0)
        y = plant.step(x, u, 2.0)
        lo = np.array([float(e.lo) for e in enc])
        hi = np.array([float(e.hi) for e in enc])
        assert np.all(lo <= y + 1e-12 * (1 + abs(y))) and np.all(y - 1e-12 * (1 + abs(y)) <= hi)
        assert np.all(hi - lo < 1e-10)
    model = linearize(plant, np.zeros(12), np.zeros(6), 2.0)
    xh = np.r_[[1.0] * 3, [0.1] * 3, [0.05] * 3, [0.01] * 3]
    uh = np.r_[[5.0] * 3, [0.5] * 3]
    rb = proved_residual_bound(plant, model, -xh, xh, -uh, uh)
    assert np.all(sampled_residual(plant, model, -xh, xh, -uh, uh, samples=4000, corners=2000) <= rb.bound)


@pytest.mark.slow
def test_spacecraft_bound_is_sound_and_reports_its_looseness():
    from workbench.paper.nominal import nominal_model
    from workbench.paper.scenario import Scenario

    s = Scenario()
    plant, model = Plant.from_scenario(s), nominal_model(s)
    xh = np.r_[[200.0] * 3, [2.0] * 3, [0.05] * 3, [0.005] * 3]
    uh = np.r_[[10.0] * 3, [0.25] * 3]
    rb = proved_residual_bound(plant, model, -xh, xh, -uh, uh)
    smp = sampled_residual(plant, model, -xh, xh, -uh, uh, samples=8000, corners=4000)
    assert np.all(smp <= rb.bound)
    ratio = rb.bound[:9] / smp[:9]
    assert np.all(ratio < 4.0), ratio
    assert np.all(rb.bound[9:] < 1e-8)  # isotropic J: the rate dynamics are linear
    r = residual(plant, model, np.zeros((1, 12)), np.zeros((1, 6)))
    assert np.all(np.abs(r) < 1e-12)


def test_bound_refuses_a_pitch_interval_through_the_singularity():
    plant, model, xl, xh, ul, uh = _planar()
    xh = xh.copy()
    xh[7] = 1.6
    with pytest.raises(ValueError, match="pitch"):
        proved_residual_bound(plant, model, -xh, xh, ul, uh)


#: proved_residual_bound's r̄ (float.hex) for the two regions of ``test_bound_numbers_are_frozen``,
#: computed with the code before the interval arithmetic moved to ``workbench.intervals`` and the
#: right-hand side to ``workbench.spacecraft.dynamics`` (commit 658235b): the move changed no bit.
#: (Bits of np.sin/np.cos enter through the endpoints: on another libm they may differ by an ulp.)
_FROZEN_NON_ISOTROPIC = [
    "0x1.532c38ac0f448p-8", "0x1.4eb878dc12310p-8", "0x1.433ef36db9adbp-8", "0x1.8242322470c14p-8",
    "0x1.7d8f5a04b0e2cp-8", "0x1.705a4ea96866ap-8", "0x1.03f30f52485eap-8", "0x1.0551ca46f9ca7p-8",
    "0x1.1722762770d69p-8", "0x1.44f9aa8fa61b7p-12", "0x1.fa3e0c89258b1p-12", "0x1.09086d6a99ab9p-12"]
_FROZEN_ISOTROPIC = [
    "0x1.6adfa1b03cf59p-4", "0x1.559838f1e2dd1p-4", "0x1.238daaaf8110fp-4", "0x1.84ade35025156p-4",
    "0x1.6e0feed362060p-4", "0x1.3645340cf9afap-4", "0x1.bc93f746a1183p-6", "0x1.77ba487c1fab8p-6",
    "0x1.c0188199c21a9p-6", "0x1.716fcb5b538f9p-36", "0x1.716fcb5b538f9p-36", "0x1.716fcb5b538f9p-36"]


def test_bound_numbers_are_frozen():
    """r̄ bit for bit as before the refactor, on a non-isotropic J with offset (8 boxes, the
    attitude cut) and an isotropic J (8 boxes, the rate cut; asymmetric region)."""
    plant = Plant(mass=400.0, J=np.array([[90.0, 1.0, 0.5], [1.0, 110.0, -2.0], [0.5, -2.0, 130.0]]),
                  r_off=np.array([0.01, -0.02, 0.03]), substeps=4)
    model = linearize(plant, np.zeros(12), np.zeros(6), 2.0)
    xh = np.r_[[1.0] * 3, [0.1] * 3, [0.05] * 3, [0.01] * 3]
    uh = np.r_[[5.0] * 3, [0.5] * 3]
    rb = proved_residual_bound(plant, model, -xh, xh, -uh, uh, splits={"attitude": 2, "force": 1})
    assert rb.boxes == 8 and [v.hex() for v in rb.bound] == _FROZEN_NON_ISOTROPIC

    plant = Plant(mass=500.0, J=100.0 * np.eye(3), r_off=np.zeros(3), substeps=3)
    model = linearize(plant, np.zeros(12), np.zeros(6), 2.0)
    xh = np.r_[[10.0] * 3, [0.5] * 3, [0.2] * 3, [0.02] * 3]
    uh = np.r_[[20.0] * 3, [1.0] * 3]
    rb = proved_residual_bound(plant, model, -xh, 0.5 * xh, -uh, uh, splits={"attitude": 1, "rate": 2})
    assert rb.boxes == 8 and [v.hex() for v in rb.bound] == _FROZEN_ISOTROPIC
    # isotropic J: the rate dynamics are linear (the gyroscopic coefficients cancel exactly), so
    # the rate bound is the float allowance plus rounding only
    allowance = rb.params["float_allowance"]
    assert np.all(rb.bound[9:] >= allowance) and np.all(rb.bound[9:] - allowance < 1e-15)
